//! The strike: the planner (what the camera measured → how to swing), the
//! sequence (arm, set the face, launch, track, plan, swing, land, return)
//! and the learned corrections across strikes (kept in a file between
//! them: [`corrections_file`]).

pub mod calibrate;
pub mod camera;
pub mod contact;
pub mod corrections_file;
pub mod latency_marker;
pub mod live_camera;
pub mod planner;
pub mod run;
pub mod sequence;

pub use planner::{
    BallAtZone, Corrections, PlanError, Planner, SwingPlan, TiltChoice, BEYOND_MEAN_WINDOW,
};
