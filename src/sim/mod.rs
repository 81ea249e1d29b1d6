//! The simulated world: what the rig and its cameras really are on a given
//! seed (the truth a real lab never sees), the cameras that render it, and
//! the scorers that judge the vision and its calibrations against it. It
//! stands below the rig (the simulated rig and the emulator run in a world)
//! and above the vision it renders frames for.

pub mod ball;
pub mod camera;
pub mod console;
pub mod coverage; // the calibrations' intervals against the world's truth
pub mod effects;
pub mod emulator;
pub mod eval;
pub mod eval_two;
pub mod flight;
pub mod launch_calib;
pub mod launches;
pub mod montecarlo;
pub mod rig;
pub mod score;
pub mod strike_camera;
pub mod world;

pub use camera::{BallTruth, SimCamera, SimCameraConfig, WorldLaunch};
