//! Calibrations from tracked launches: the camera's latency and the ball's
//! drag coefficient (with the height scale, gravity as the ruler), fitted to
//! launches of the simulated rig's world seen through the profile's
//! pipeline. The CLI's `calibrate latency|drag` and the console's Vision
//! pane both run these; what they save goes through `profile::ProfileEdit`.

use crate::model::ball::BallModel;
use crate::profile::Profile;
use crate::sim::eval::{run_sim_with_progress, SceneChange, SimRunOptions, SimScore};
use crate::sim::world::World;
use crate::vision::detect::DetectorConfig;
use crate::vision::track::{fit_drag, fit_latency, DragFit, FitOptions, LatencyFit, TimedTrack};
use crate::vision::worker::WorkerOptions;
use crate::vision::VisionError;
use std::sync::Arc;
use thiserror::Error;

/// The launches a calibration may use.
pub const LAUNCHES: std::ops::RangeInclusive<u32> = 2..=1000;

/// Why a calibration run needs the simulated rig in this build.
pub const NEEDS_SIM_RIG: &str = "calibration runs need the rig's launch events with tracked footage; on a real rig record them (see the README) — this build runs them on the simulated rig";

/// Tracks shorter than this are left out of the fits.
const MIN_TRACK_POINTS: usize = 5;

#[derive(Debug, Error)]
pub enum LaunchCalibError {
    #[error("--launches must be in 2..=1000, got {0}")]
    Launches(u32),
    #[error(transparent)]
    Vision(#[from] VisionError),
}

/// Which calibration.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LaunchCalibKind {
    Latency,
    Drag,
}

impl LaunchCalibKind {
    pub fn name(self) -> &'static str {
        match self {
            LaunchCalibKind::Latency => "camera latency",
            LaunchCalibKind::Drag => "drag coefficient",
        }
    }
}

/// Where the launches come from.
#[derive(Debug, Clone)]
pub struct LaunchSource {
    pub world: Arc<World>,
    pub seed: u64,
    pub launches: u32,
}

/// Tracked launches of `src.world` through the profile's pipeline (the
/// fixed detector), `progress(done, of)` after each.
pub fn tracked_launches(
    p: &Profile,
    src: &LaunchSource,
    progress: crate::vision::Progress<'_>,
) -> Result<SimScore, LaunchCalibError> {
    if !LAUNCHES.contains(&src.launches) {
        return Err(LaunchCalibError::Launches(src.launches));
    }
    let opts = SimRunOptions {
        launches: src.launches,
        seed: src.seed,
        world: Some(src.world.clone()),
        roi_half_width_m: DetectorConfig::default_roi_half_width_m(p),
        threshold_low: None,
        worker: WorkerOptions::for_camera(&p.camera),
        // The fixed detector: the adaptive one also finds the faint streak
        // of a ball that left the tube during the exposure, whose centroid
        // is not at mid-exposure, and whole-flight drag fits feel those
        // points (seed 1: 0.4695 instead of 0.4774 against the world's 0.4776).
        adaptive: None,
        background_frames: 0,
        scene: SceneChange::default(),
    };
    Ok(run_sim_with_progress(p, &opts, progress)?)
}

/// The camera latency from tracked launches with the rig's launch events.
#[derive(Debug, Clone, PartialEq)]
pub struct LatencyCalibration {
    pub fit: LatencyFit,
    pub profile_latency_s: f64,
    /// The world's camera latency (the truth on the simulated rig). Launch
    /// events measure it plus the launcher's mean delay from firing to exit
    /// (`Truth::launcher_fire_delay_s`): the two cannot be told apart from them.
    pub truth_latency_s: f64,
}

impl LatencyCalibration {
    /// The 95 % confidence interval of the latency.
    pub fn ci95(&self) -> [f64; 2] {
        let h = 1.96 * self.fit.latency_sigma_s;
        [self.fit.latency_s - h, self.fit.latency_s + h]
    }

    /// The profile values it would save.
    pub fn values(&self) -> Vec<(&'static str, f64)> {
        vec![("camera.latency_s", self.fit.latency_s)]
    }
}

pub fn calibrate_latency(
    p: &Profile,
    src: &LaunchSource,
    progress: crate::vision::Progress<'_>,
) -> Result<LatencyCalibration, LaunchCalibError> {
    let score = tracked_launches(p, src, progress)?;
    let tracks: Vec<TimedTrack> = score
        .launches
        .iter()
        .filter(|l| l.track.len() >= MIN_TRACK_POINTS)
        .map(|l| TimedTrack {
            points: l.track.clone(),
            clock: l.clock,
            // The rig's launch event: the firing, not the ball's exit.
            launch_event_s: l.t_fired_s,
        })
        .collect();
    let fit = fit_latency(&BallModel::from_profile(p), &tracks, &FitOptions::default())?;
    Ok(LatencyCalibration {
        fit,
        profile_latency_s: p.camera.latency_s,
        truth_latency_s: score.truth_latency_s,
    })
}

/// The drag coefficient and the camera distance from whole-flight fits.
#[derive(Debug, Clone, PartialEq)]
pub struct DragCalibration {
    pub fit: DragFit,
    pub drag_coefficient: f64,
    pub drag_coefficient_sigma: f64,
    /// Its 95 % interval (see `strike::calibrate::DragEstimate`).
    pub drag_coefficient_ci95: [f64; 2],
    /// Heights read s times too large: the camera is s times further (for
    /// the same lens) than the profile says, to first order.
    pub camera_distance_m: f64,
    /// The camera distance's 95 % interval.
    pub camera_distance_ci95_m: [f64; 2],
    pub profile_drag_coefficient: f64,
    /// The world's drag per unit mass as a coefficient at the profile's
    /// ball mass (what a track fit recovers).
    pub truth_drag_coefficient: f64,
    /// The world ball's own coefficient.
    pub world_drag_coefficient: f64,
}

impl DragCalibration {
    /// The 95 % confidence interval of the coefficient.
    pub fn ci95(&self) -> [f64; 2] {
        self.drag_coefficient_ci95
    }

    /// The profile values it would save.
    pub fn values(&self) -> Vec<(&'static str, f64)> {
        vec![
            ("ball.drag_coefficient", self.drag_coefficient),
            ("camera.distance_m", self.camera_distance_m),
        ]
    }
}

pub fn calibrate_drag(
    p: &Profile,
    src: &LaunchSource,
    progress: crate::vision::Progress<'_>,
) -> Result<DragCalibration, LaunchCalibError> {
    let score = tracked_launches(p, src, progress)?;
    let model = BallModel::from_profile(p);
    let tracks: Vec<_> = score
        .launches
        .iter()
        .filter(|l| l.track.len() >= MIN_TRACK_POINTS)
        .map(|l| (l.track.clone(), l.clock))
        .collect();
    let fit = fit_drag(&model, &tracks, &FitOptions::default(), true)?;
    // The profile's coefficient and camera distance, as on any rig.
    let est = crate::strike::calibrate::drag_estimate(p, fit, &tracks);
    let truth = src.world.truth(p);
    Ok(DragCalibration {
        drag_coefficient: est.drag_coefficient,
        drag_coefficient_sigma: est.drag_coefficient_sigma,
        drag_coefficient_ci95: est.drag_coefficient_ci95,
        camera_distance_m: est.camera_distance_m,
        camera_distance_ci95_m: est.camera_distance_ci95_m,
        profile_drag_coefficient: p.ball.drag_coefficient,
        truth_drag_coefficient: truth.drag_coefficient_at_profile_mass,
        world_drag_coefficient: truth.drag_coefficient,
        fit: est.fit,
    })
}

/// Either calibration's result.
#[derive(Debug, Clone, PartialEq)]
pub enum LaunchCalibration {
    Latency(LatencyCalibration),
    Drag(DragCalibration),
}

impl LaunchCalibration {
    pub fn kind(&self) -> LaunchCalibKind {
        match self {
            LaunchCalibration::Latency(_) => LaunchCalibKind::Latency,
            LaunchCalibration::Drag(_) => LaunchCalibKind::Drag,
        }
    }

    pub fn values(&self) -> Vec<(&'static str, f64)> {
        match self {
            LaunchCalibration::Latency(l) => l.values(),
            LaunchCalibration::Drag(d) => d.values(),
        }
    }

    /// Put the calibrated values into an in-memory profile (after they were
    /// written to its file).
    pub fn apply_to(&self, p: &mut Profile) {
        match self {
            LaunchCalibration::Latency(l) => p.camera.latency_s = l.fit.latency_s,
            LaunchCalibration::Drag(d) => {
                p.ball.drag_coefficient = d.drag_coefficient;
                p.camera.distance_m = d.camera_distance_m;
            }
        }
    }
}

/// Run one calibration of `kind`.
pub fn calibrate(
    kind: LaunchCalibKind,
    p: &Profile,
    src: &LaunchSource,
    progress: crate::vision::Progress<'_>,
) -> Result<LaunchCalibration, LaunchCalibError> {
    Ok(match kind {
        LaunchCalibKind::Latency => {
            LaunchCalibration::Latency(calibrate_latency(p, src, progress)?)
        }
        LaunchCalibKind::Drag => LaunchCalibration::Drag(calibrate_drag(p, src, progress)?),
    })
}

pub use crate::vision::calib::resting::LaunchPointReading;

/// Read the launch point through `profile`'s camera (its `[camera]`, so pass
/// [`Profile::second_view`] for `[camera2]`) on `world`'s camera looking at
/// a ball resting on the tube's mouth (`world` seen the same way).
pub fn read_launch_point(
    profile: &Profile,
    world: &World,
    frames: u64,
    seed: u64,
) -> Result<LaunchPointReading, VisionError> {
    if !crate::vision::calib::resting::FRAMES.contains(&frames) {
        return Err(VisionError::Config {
            field: "frames",
            message: format!("the launch point needs 3..=10000 frames, got {frames}"),
        });
    }
    let mut camera = world.resting_ball_camera(frames, seed)?;
    crate::vision::calib::resting::read_resting_ball(profile, &mut camera, frames)
}
