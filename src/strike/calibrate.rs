//! Launch calibrations on any rig: fire balls with the rig's launcher,
//! track each through the rig's camera (the frames' host stamps on the
//! rig's clock), and fit the camera's latency and the ball's drag to the
//! tracks against the rig's own launch events (device time). Only what a
//! real rig reports is used: the `Launched` event, the camera's frames and
//! the encoders; the serial rig and the simulated one run the same code.
//!
//! What the latency confounds: the fit measures the time from the board's
//! launch event to the ball leaving the tube as seen by the camera, so a
//! launcher that fires late after its event (a solenoid's travel) reads as
//! camera latency, and so does any bias in the host's estimate of the
//! device clock. Both shift the strike's timing the same way the camera's
//! latency does, so the strike wants their sum; they cannot be told apart
//! from launches alone.

use super::camera::StrikeCamera;
use super::sequence::Observation;
use crate::model::ball::BallModel;
use crate::profile::Profile;
use crate::rig::{AxisId, BallEvent, Command, Rig, RigError, Telemetry};
use crate::vision::track::{
    fit_drag, fit_latency, DragFit, FitOptions, LatencyFit, TimedTrack, TimestampModel, TrackPoint,
    Tracker,
};
use crate::vision::VisionError;
use thiserror::Error;

/// The launches a calibration may use.
pub const LAUNCHES: std::ops::RangeInclusive<u32> = 2..=1000;
/// Tracks shorter than this are left out of the fits.
const MIN_TRACK_POINTS: usize = 5;
/// The rig's step while it waits or watches, s.
const STEP_S: f64 = 0.01;
/// How long the axes hold before each launch, s.
const SETTLE_S: f64 = 0.3;
/// A launch event must come this soon after the command, s.
const LAUNCH_EVENT_TIMEOUT_S: f64 = 2.0;
/// Heights below this are the tube's mouth or the floor, not the flight, m.
const MIN_HEIGHT_M: f64 = 0.02;

#[derive(Debug, Error)]
pub enum LaunchCalibError {
    #[error("--launches must be in 2..=1000, got {0}")]
    Launches(u32),
    #[error("launch {launch}: {reason}")]
    Launch { launch: u32, reason: String },
    #[error("the rig: {0}")]
    Rig(#[from] RigError),
    #[error(transparent)]
    Vision(#[from] VisionError),
    #[error("stopped after {done} of {of} launches")]
    Stopped { done: u32, of: u32 },
}

/// One launch as the rig and its camera saw it.
#[derive(Debug, Clone)]
pub struct ObservedLaunch {
    /// The board's launch event, rig (device) time.
    pub launch_event_s: f64,
    pub points: Vec<TrackPoint>,
    pub clock: Option<TimestampModel>,
    /// Frames the camera handed over for this launch, and those with the ball.
    pub frames: u64,
    pub detections: u64,
}

impl ObservedLaunch {
    fn timed(&self) -> TimedTrack {
        TimedTrack {
            points: self.points.clone(),
            clock: self.clock,
            launch_event_s: self.launch_event_s,
        }
    }
}

/// How long to watch after a launch event: the profile's fastest ball up
/// and down (no drag: an upper bound), and a margin.
fn watch_s(p: &Profile) -> f64 {
    let v_max = p.launcher.speed_mean_mps + 3.0 * p.launcher.speed_sigma_mps;
    (2.0 * v_max / p.world.gravity_mps2 + 0.3).clamp(0.5, 5.0)
}

/// Fire `launches` balls on `rig` and track each through `camera`. The rig
/// is armed and both axes held where they are (the paddle out of the
/// ball's way at the strike's rest angle) for each launch, and disarmed
/// after the last. `progress(done, of)` after each launch; `stop()` true
/// stops between steps (the rig disarmed).
pub fn observe_launches(
    p: &Profile,
    rig: &mut dyn Rig,
    camera: &mut dyn StrikeCamera,
    launches: u32,
    progress: &mut dyn FnMut(u32, u32),
    stop: &dyn Fn() -> bool,
) -> Result<Vec<ObservedLaunch>, LaunchCalibError> {
    if !LAUNCHES.contains(&launches) {
        return Err(LaunchCalibError::Launches(launches));
    }
    let out = run_launches(p, rig, camera, launches, progress, stop);
    let _ = rig.send(Command::Disarm);
    out
}

/// Launch events that may be lost (and their launches made again) in one
/// run: more means a link too poor to calibrate over.
const MAX_LOST_LAUNCH_EVENTS: u32 = 3;

fn run_launches(
    p: &Profile,
    rig: &mut dyn Rig,
    camera: &mut dyn StrikeCamera,
    launches: u32,
    progress: &mut dyn FnMut(u32, u32),
    stop: &dyn Fn() -> bool,
) -> Result<Vec<ObservedLaunch>, LaunchCalibError> {
    let model = BallModel::from_profile(p);
    let period_s = 1.0 / p.camera.frame_rate_hz;
    let period_sigma_s = p.camera.frame_rate_tolerance / p.camera.frame_rate_hz;
    let mut out = Vec::new();
    let mut obs: Vec<Observation> = Vec::new();
    let tilt_rad = latest_tilt_rad(rig)?;
    // Launches whose launch event never came (its telemetry lost on the
    // link): the ball flew untimed, so it is let fall and launched again.
    let mut lost = 0u32;
    let mut i = 0u32;
    while i < launches {
        let failed = |reason: String| LaunchCalibError::Launch {
            launch: i + 1,
            reason,
        };
        // Clear a trip of the last launch (a host stall, say), then arm and
        // hold the paddle at rest.
        rig.send(Command::Rearm)?;
        rig.send(Command::Arm)?;
        rig.send(Command::SetPoint {
            axis: AxisId::Pan,
            position_rad: p.strike.pan_rest_rad,
        })?;
        rig.send(Command::SetPoint {
            axis: AxisId::Tilt,
            position_rad: tilt_rad,
        })?;
        let settle_end = rig.now_s() + SETTLE_S;
        while rig.now_s() < settle_end {
            if stop() {
                return Err(LaunchCalibError::Stopped {
                    done: i,
                    of: launches,
                });
            }
            rig.run_for(STEP_S)?;
        }
        rig.send(Command::Launch { speed_mps: None })?;
        let asked_s = rig.now_s();
        let mut tracker = Tracker::new(model, FitOptions::default())
            .with_gap_s(10.0)
            .with_period_prior(period_s, period_sigma_s);
        let mut event_s = None;
        let (mut frames, mut detections) = (0u64, 0u64);
        let mut apex_seen = false;
        let mut top_m = f64::NEG_INFINITY;
        loop {
            if stop() {
                return Err(LaunchCalibError::Stopped {
                    done: i,
                    of: launches,
                });
            }
            let tel = rig.run_for(STEP_S)?;
            let now = rig.now_s();
            for t in &tel {
                match t {
                    Telemetry::Ball(ev @ BallEvent::Launched { t_s }) if event_s.is_none() => {
                        event_s = Some(*t_s);
                        camera.on_launch(ev)?;
                    }
                    Telemetry::Refused { reason } => {
                        return Err(failed(format!("the rig refused: {reason}")));
                    }
                    _ => {}
                }
            }
            let Some(launch_s) = event_s else {
                if now - asked_s > LAUNCH_EVENT_TIMEOUT_S {
                    break;
                }
                continue;
            };
            obs.clear();
            camera.frames_until(now, &mut obs)?;
            for o in &obs {
                frames += 1;
                tracker.observe_frame(o.index, o.t_s);
                let Some((_, h_m)) = o.ball else { continue };
                if h_m < MIN_HEIGHT_M || o.t_s < launch_s {
                    continue;
                }
                detections += 1;
                if !tracker.add_detection(o.index, o.t_s, o.row_delay_s, h_m) {
                    continue;
                }
                if h_m > top_m {
                    top_m = h_m;
                } else if h_m < top_m - 0.05 {
                    apex_seen = true;
                }
            }
            // Down again (the last detections low after the apex), or the
            // longest flight is over.
            let landed = apex_seen
                && obs
                    .iter()
                    .rev()
                    .find_map(|o| o.ball)
                    .is_some_and(|(_, h)| h < 0.1);
            if landed || now - launch_s > watch_s(p) {
                break;
            }
        }
        camera.done();
        let Some(launch_event_s) = event_s else {
            if lost >= MAX_LOST_LAUNCH_EVENTS {
                return Err(failed(format!(
                    "no launch event from the rig {LAUNCH_EVENT_TIMEOUT_S} s after the command \
                     ({} launches' events lost)",
                    lost + 1
                )));
            }
            lost += 1;
            tracing::warn!(
                "launch {}: no launch event from the rig; launching again",
                i + 1
            );
            rig.send(Command::Disarm)?;
            continue;
        };
        let points = tracker.tracks().last().cloned().unwrap_or_default();
        out.push(ObservedLaunch {
            launch_event_s,
            clock: tracker.clock(),
            points,
            frames,
            detections,
        });
        // The ball is down; disarm while the next is loaded.
        rig.send(Command::Disarm)?;
        i += 1;
        progress(i, launches);
    }
    Ok(out)
}

/// Where the tilt is now (its last encoder sample), rad.
fn latest_tilt_rad(rig: &mut dyn Rig) -> Result<f64, LaunchCalibError> {
    let mut tilt = None;
    for _ in 0..50 {
        for t in rig.run_for(STEP_S)? {
            if let Telemetry::Samples(s) = t {
                if let Some(last) = s.last() {
                    tilt = Some(last.position_rad[1]);
                }
            }
        }
        if let Some(t) = tilt.filter(|t: &f64| t.is_finite()) {
            return Ok(t);
        }
    }
    Err(LaunchCalibError::Launch {
        launch: 1,
        reason: "no encoder samples from the rig in 0.5 s".into(),
    })
}

fn usable(launches: &[ObservedLaunch]) -> Vec<&ObservedLaunch> {
    launches
        .iter()
        .filter(|l| l.points.len() >= MIN_TRACK_POINTS)
        .collect()
}

/// The camera's latency (launch event to the frames' stamps less the
/// capture) fitted to observed launches.
pub fn latency_from(p: &Profile, launches: &[ObservedLaunch]) -> Result<LatencyFit, VisionError> {
    let tracks: Vec<TimedTrack> = usable(launches).iter().map(|l| l.timed()).collect();
    fit_latency(&BallModel::from_profile(p), &tracks, &FitOptions::default())
}

/// The drag coefficient and the camera distance from observed launches.
#[derive(Debug, Clone, PartialEq)]
pub struct DragEstimate {
    pub fit: DragFit,
    pub drag_coefficient: f64,
    /// The coefficient's σ (the fit's, the launches' jackknife and the
    /// model-mismatch floor; the lens's shift is in the interval only).
    pub drag_coefficient_sigma: f64,
    /// Its 95 % interval: ±1.96 σ, spread by the shift the lens's
    /// tolerated distortion makes in it.
    pub drag_coefficient_ci95: [f64; 2],
    /// Heights read s times too large: the camera is s times further (for
    /// the same lens) than the profile says, to first order.
    pub camera_distance_m: f64,
    /// The camera distance's 95 % interval.
    pub camera_distance_ci95_m: [f64; 2],
}

impl DragEstimate {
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

/// The drag fitted to whole observed flights, with the height scale.
pub fn drag_from(p: &Profile, launches: &[ObservedLaunch]) -> Result<DragEstimate, VisionError> {
    let tracks: Vec<_> = usable(launches)
        .iter()
        .map(|l| (l.points.clone(), l.clock))
        .collect();
    let fit = fit_drag(
        &BallModel::from_profile(p),
        &tracks,
        &FitOptions::default(),
        true,
    )?;
    Ok(drag_estimate(p, fit, &tracks))
}

/// The whole-flight fit's model leaves out what moves a real ball off a
/// constant-drag flight in the camera's plane: the drag curve's rise with
/// the Reynolds number (published: ~10 % over a decade), each ball's own
/// drag, its spin's lift, and a draught that drifts it towards or away
/// from the camera (which reads as a height scale changing along the
/// flight). What varies from launch to launch the launches' jackknife
/// sees; what all the launches share (the draught, the drag curve) it
/// cannot. These floors are that shared part, as relative standard
/// deviations: on the simulated rig's seeds 1–5 (whose worlds draw all of
/// those effects, 10 launches each) the RMS relative error less the RMS
/// of the jackknife's σ (and, for the distance, the field of view's
/// tolerance), in quadrature: the coefficient's RMS error 5.09 % against
/// 2.65 % from the jackknife, the distance's 0.74 % against 0.70 %
/// (docs/measurements.md, "Do the intervals cover the truth?").
pub const DRAG_MODEL_MISMATCH_REL: f64 = 0.043;
pub const DISTANCE_MODEL_MISMATCH_REL: f64 = 0.0023;
/// The floors are estimated from 5 seeds: a 95 % interval that holds a
/// standard deviation estimated from 5 values takes Student's t quantile
/// at 4 degrees of freedom, not the normal's 1.96.
const FLOOR_T975: f64 = 2.776;

/// A drag fit as the profile's coefficient: k = ρ·C·A/(2m), so
/// C = 2·m·k/(ρ·A) with the profile's ball. The coefficient's σ is the
/// larger of the fit's and the launches' jackknife's, with
/// [`DRAG_MODEL_MISMATCH_REL`] in quadrature (weighted by its t quantile
/// over 1.96), and its interval is spread by the lens's shift. The camera
/// distance follows from the height scale, which gravity measures for the
/// distance and the field of view together: the distance alone carries the
/// profile's field-of-view tolerance besides the scale's σ and
/// [`DISTANCE_MODEL_MISMATCH_REL`].
pub fn drag_estimate(
    p: &Profile,
    fit: DragFit,
    tracks: &[(Vec<TrackPoint>, Option<TimestampModel>)],
) -> DragEstimate {
    let area = std::f64::consts::PI * (p.ball.diameter_m / 2.0).powi(2);
    let per_k = 2.0 * p.ball.mass_kg / (p.ball.air_density_kg_m3 * area);
    let cd = fit.k_per_m * per_k;
    // Each launch's residuals are correlated along its track: the pooled
    // fit's σ counts its points as independent, the launches' jackknife
    // counts each launch once (the larger of the two is kept).
    let (k_se, s_se) = jackknife_se(p, tracks).unwrap_or((0.0, 0.0));
    let k_sigma = fit.k_sigma_per_m.max(k_se);
    let s_sigma = fit.height_scale_sigma.max(s_se);
    // σ with the floor in it, the floor weighted by its own quantile.
    let floor_weight = FLOOR_T975 / 1.96;
    let cd_sigma = (k_sigma * per_k).hypot(floor_weight * DRAG_MODEL_MISMATCH_REL * cd);
    let d = p.camera.distance_m / fit.height_scale;
    let tol = crate::vision::calib::resting::scale_tolerance(p);
    let d_rel = (s_sigma / fit.height_scale.abs().max(f64::MIN_POSITIVE))
        .hypot(tol.fov_rel_sigma)
        .hypot(floor_weight * DISTANCE_MODEL_MISMATCH_REL);
    let dh = 1.96 * d_rel * d.abs();
    // The lens: the world's barrel distortion, which the profile's pinhole
    // leaves out, bends the heights far from the image's centre, and the
    // fit reads the bend as drag and scale. Refitted with the heights
    // undistorted at each end of the lens's tolerated k₁, the shifts
    // (with 0 where the range holds no distortion) spread the interval.
    let (mut cd_shift, mut d_shift) = ([0.0f64, 0.0f64], [0.0f64, 0.0f64]);
    let [k_lo, k_hi] = tol.lens_k1_range;
    if k_lo > 0.0 || k_hi < 0.0 {
        cd_shift = [f64::INFINITY, f64::NEG_INFINITY];
        d_shift = [f64::INFINITY, f64::NEG_INFINITY];
    }
    let model = BallModel::from_profile(p);
    for k1 in [k_lo, k_hi] {
        if k1 == 0.0 {
            continue;
        }
        let undone = undistorted(p, tracks, k1);
        if let Ok(f) = fit_drag(&model, &undone, &FitOptions::default(), true) {
            let dc = f.k_per_m * per_k - cd;
            let dd = p.camera.distance_m / f.height_scale - d;
            cd_shift = [cd_shift[0].min(dc), cd_shift[1].max(dc)];
            d_shift = [d_shift[0].min(dd), d_shift[1].max(dd)];
        }
    }
    let finite = |v: [f64; 2]| if v[0] <= v[1] { v } else { [0.0, 0.0] };
    let (cd_shift, d_shift) = (finite(cd_shift), finite(d_shift));
    let ch = 1.96 * cd_sigma;
    DragEstimate {
        drag_coefficient: cd,
        drag_coefficient_sigma: cd_sigma,
        drag_coefficient_ci95: [cd + cd_shift[0] - ch, cd + cd_shift[1] + ch],
        camera_distance_m: d,
        camera_distance_ci95_m: [d + d_shift[0] - dh, d + d_shift[1] + dh],
        fit,
    }
}

/// The leave-one-launch-out jackknife's standard errors of the drag
/// constant and the height scale, or `None` with fewer than 3 launches
/// (or a refit failing).
fn jackknife_se(
    p: &Profile,
    tracks: &[(Vec<TrackPoint>, Option<TimestampModel>)],
) -> Option<(f64, f64)> {
    let n = tracks.len();
    if n < 3 {
        return None;
    }
    let model = BallModel::from_profile(p);
    let mut ks = Vec::with_capacity(n);
    let mut ss = Vec::with_capacity(n);
    for i in 0..n {
        let rest: Vec<_> = tracks
            .iter()
            .enumerate()
            .filter(|(j, _)| *j != i)
            .map(|(_, t)| t.clone())
            .collect();
        let f = fit_drag(&model, &rest, &FitOptions::default(), true).ok()?;
        ks.push(f.k_per_m);
        ss.push(f.height_scale);
    }
    let se = |v: &[f64]| {
        let m = v.iter().sum::<f64>() / n as f64;
        ((n as f64 - 1.0) / n as f64 * v.iter().map(|x| (x - m).powi(2)).sum::<f64>()).sqrt()
    };
    let (k, s) = (se(&ks), se(&ss));
    (k.is_finite() && s.is_finite()).then_some((k, s))
}

/// `tracks` with each height undistorted for a lens of radial distortion
/// `k1` about the profile's image centre (`camera.center_height_m`, at
/// `camera.distance_m`): a normalized offset y read as y(1 + k₁y²).
fn undistorted(
    p: &Profile,
    tracks: &[(Vec<TrackPoint>, Option<TimestampModel>)],
    k1: f64,
) -> Vec<(Vec<TrackPoint>, Option<TimestampModel>)> {
    let (c, d) = (p.camera.center_height_m, p.camera.distance_m);
    tracks
        .iter()
        .map(|(points, clock)| {
            let points = points
                .iter()
                .map(|q| {
                    let y = (c - q.height_m) / d;
                    TrackPoint {
                        height_m: c - d * y / (1.0 + k1 * y * y),
                        ..*q
                    }
                })
                .collect();
            (points, *clock)
        })
        .collect()
}
