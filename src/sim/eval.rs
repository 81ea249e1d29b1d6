//! Scoring the pipeline on the simulated camera: every simulated launch goes
//! through the same worker (detector, tracker, fit) as real footage, and the
//! results are compared with the simulation's truth: detection rate among
//! frames with the ball wholly in view, detections in frames without it,
//! centroid error in pixels, and the launch speed and time errors.

use crate::model::ball::BallModel;
use crate::profile::Profile;
use crate::sim::camera::{simulate_launches, SimCameraConfig, SimLaunch};
use crate::sim::world::World;
use crate::vision::calib::Calibration;
use crate::vision::detect::{AdaptiveConfig, BackgroundModel, Detection, Detector, DetectorConfig};
use crate::vision::track::{FitOptions, LaunchFit};
use crate::vision::track::{TimestampModel, TrackPoint};
use crate::vision::worker::{FrameResult, VisionWorker, WorkerOptions};
use crate::vision::VisionError;
use serde::Serialize;
use std::sync::Arc;

/// Nearest-rank percentile (p in 0..=100) of unsorted values; NaN when empty.
pub fn percentile(values: &[f64], p: f64) -> f64 {
    let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    let rank = ((p / 100.0) * v.len() as f64).ceil() as usize;
    v[rank.clamp(1, v.len()) - 1]
}

/// Median (the mean of the middle two for an even count); NaN when empty.
pub fn median(values: &[f64]) -> f64 {
    let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// Settings of a simulated run.
#[derive(Debug, Clone)]
pub struct SimRunOptions {
    pub launches: u32,
    pub seed: u64,
    /// The simulated world whose launcher, ball and camera make the footage
    /// (its camera has its own latency, pose, scale and lens); `None`: the
    /// profile's own (an exact world). The pipeline itself always uses the
    /// profile's calibration and models.
    pub world: Option<Arc<World>>,
    pub roi_half_width_m: f64,
    /// Override the detector's per-channel lower threshold (fixed detector).
    pub threshold_low: Option<u8>,
    pub worker: WorkerOptions,
    /// The adaptive detector (`None`: the fixed per-channel threshold).
    pub adaptive: Option<AdaptiveConfig>,
    /// Frames of the empty scene the adaptive detector's background is
    /// learnt from before each launch (`calibrate background`); 0: it learns
    /// from the launch's own first frames.
    pub background_frames: u64,
    /// Render the footage at settings other than the profile's (the
    /// pipeline still knows only the profile).
    pub scene: SceneChange,
}

/// Changes to the simulated camera's rendering, each `None` = the profile's.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct SceneChange {
    pub ball_color: Option<crate::profile::BallColor>,
    pub gain: Option<f64>,
    pub exposure_s: Option<f64>,
    pub noise_sigma: Option<f64>,
    pub dirt_specks: Option<u32>,
    pub glints: Option<u32>,
    pub jitter_s: Option<f64>,
    pub gradient_level: Option<f64>,
}

impl SceneChange {
    pub fn apply(&self, c: &mut SimCameraConfig) {
        if let Some(v) = self.ball_color {
            c.ball_color = v;
        }
        if let Some(v) = self.gain {
            c.gain = v;
        }
        if let Some(v) = self.exposure_s {
            c.exposure_s = v;
        }
        if let Some(v) = self.noise_sigma {
            c.noise_sigma = v;
        }
        if let Some(v) = self.dirt_specks {
            c.dirt_specks = v;
        }
        if let Some(v) = self.glints {
            c.glints = v;
        }
        if let Some(v) = self.jitter_s {
            c.jitter_s = v;
        }
        if let Some(v) = self.gradient_level {
            c.gradient_level = v;
        }
    }
}

/// One detection, with the frame it came from.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct FrameDetection {
    pub launch: u32,
    pub frame: u64,
    pub t_s: f64,
    pub detection: Detection,
}

/// The score of one simulated launch.
#[derive(Debug, Clone, Serialize)]
pub struct LaunchScore {
    pub launch: u32,
    /// The vertical part of the launch speed (what the fit estimates).
    pub v0_true_mps: f64,
    pub angle_true_rad: f64,
    /// Launch time (the ball leaving the launch point) on the simulation
    /// clock, and as the frames' host clock sees it (plus the camera's latency).
    pub t_launch_true_s: f64,
    /// When the launcher fired: the launch event a rig reports (before the
    /// ball leaves by the launcher's delay).
    pub t_fired_s: f64,
    pub t_launch_true_host_s: f64,
    /// The track fit; in JSON its `v0_fit_mps`, `v0_sigma_mps` and
    /// `t_launch_fit_s` (null without a fit).
    #[serde(flatten, serialize_with = "fit_fields")]
    pub fit: Option<LaunchFit>,
    pub fit_error: Option<String>,
    pub v0_rel_error: Option<f64>,
    pub t_launch_error_s: Option<f64>,
    pub frames: u64,
    pub frames_in_view: u64,
    pub detected_in_view: u64,
    pub detection_rate: f64,
    pub frames_without_ball: u64,
    pub false_detections: u64,
    pub median_centroid_error_px: f64,
    pub max_centroid_error_px: f64,
    /// When the ball truly fell through the strike zone (simulation clock).
    pub strike_time_true_s: Option<f64>,
    /// The fit's prediction of it, on the rig's clock: the frames' clock less
    /// the profile's camera latency (what a planner would use).
    pub strike_time_predicted_s: Option<f64>,
    pub strike_time_error_s: Option<f64>,
    /// The camera's latency this launch implies: the fitted launch time (on
    /// the frames' clock) less the ball's true launch.
    pub latency_estimate_s: Option<f64>,
    /// The detections as a track (frame index, stamp, height), for
    /// calibrations that refit whole flights.
    #[serde(skip)]
    pub track: Vec<TrackPoint>,
    /// Each detection's position across the image, m (as `track`).
    #[serde(skip)]
    pub lateral_m: Vec<f64>,
    #[serde(skip)]
    pub clock: Option<TimestampModel>,
}

/// A launch's fit as its score's JSON gives it.
fn fit_fields<S: serde::Serializer>(f: &Option<LaunchFit>, s: S) -> Result<S::Ok, S::Error> {
    use serde::ser::SerializeMap;
    let mut m = s.serialize_map(Some(3))?;
    m.serialize_entry("v0_fit_mps", &f.as_ref().map(|f| f.v0_mps))?;
    m.serialize_entry("v0_sigma_mps", &f.as_ref().map(|f| f.v0_sigma_mps))?;
    m.serialize_entry("t_launch_fit_s", &f.as_ref().map(|f| f.t_launch_s))?;
    m.end()
}

/// The score of a whole simulated run.
#[derive(Debug, Clone, Serialize)]
pub struct SimScore {
    pub launches: Vec<LaunchScore>,
    pub frames: u64,
    pub frames_in_view: u64,
    pub detected_in_view: u64,
    pub detection_rate: f64,
    pub frames_without_ball: u64,
    pub false_detections: u64,
    pub median_centroid_error_px: f64,
    pub max_abs_v0_rel_error: Option<f64>,
    pub mean_abs_v0_rel_error: Option<f64>,
    pub ms_per_frame_median: f64,
    /// Frames whose ball was found in the window that follows it.
    pub followed_frames: u64,
    /// Median processing of those frames, and of the frames searched over
    /// the whole band, ms.
    pub followed_ms_median: f64,
    pub band_ms_median: f64,
    pub ms_per_frame_p99: f64,
    /// The same in the detecting thread's CPU time (preemption excluded).
    pub cpu_ms_per_frame_median: f64,
    pub cpu_ms_per_frame_p99: f64,
    pub detections: Vec<FrameDetection>,
    pub saved_frames: Option<u64>,
    pub dropped_frames: Option<u64>,
    /// RMS of the strike-zone crossing prediction's error (rig clock), ms.
    pub strike_time_error_rms_ms: Option<f64>,
    /// The world's camera latency (the truth), s.
    pub truth_latency_s: f64,
}

/// Run `opts.launches` simulated launches through the pipeline and score them.
pub fn run_sim(profile: &Profile, opts: &SimRunOptions) -> Result<SimScore, VisionError> {
    run_sim_with_progress(profile, opts, &mut crate::vision::never_stop)
}

/// [`run_sim`], telling `progress(done, of)` after each launch is scored.
pub fn run_sim_with_progress(
    profile: &Profile,
    opts: &SimRunOptions,
    progress: crate::vision::Progress<'_>,
) -> Result<SimScore, VisionError> {
    let sims = match &opts.world {
        Some(w) => w.simulate_launches(opts.launches, opts.seed)?,
        None => simulate_launches(profile, opts.launches, opts.seed)?,
    };
    let truth_latency_s = match &opts.world {
        Some(w) => w.truth(profile).camera_latency_s,
        None => profile.camera.latency_s,
    };
    score_launches_with_progress(profile, opts, sims, truth_latency_s, progress)
}

/// Run simulated launches (`sims`, one camera's view of each, whose true
/// latency is `truth_latency_s`) through `profile`'s pipeline and score them.
pub fn score_launches(
    profile: &Profile,
    opts: &SimRunOptions,
    sims: Vec<SimLaunch>,
    truth_latency_s: f64,
) -> Result<SimScore, VisionError> {
    score_launches_with_progress(
        profile,
        opts,
        sims,
        truth_latency_s,
        &mut crate::vision::never_stop,
    )
}

/// [`score_launches`], telling `progress(done, of)` after each launch; a
/// `Break` from it stops the run there ([`VisionError::Stopped`]).
pub fn score_launches_with_progress(
    profile: &Profile,
    opts: &SimRunOptions,
    sims: Vec<SimLaunch>,
    truth_latency_s: f64,
    progress: crate::vision::Progress<'_>,
) -> Result<SimScore, VisionError> {
    let of = sims.len() as u32;
    let calib = Calibration::from_profile(&profile.camera)?;
    let model = BallModel::from_profile(profile);
    let (w, h) = (profile.camera.width_px, profile.camera.height_px);
    let mut cfg = match &opts.adaptive {
        Some(a) => DetectorConfig::adaptive_for_rig(
            profile,
            &calib,
            w,
            h,
            opts.roi_half_width_m,
            a.clone(),
        )?,
        None => DetectorConfig::for_rig(profile, &calib, w, h, opts.roi_half_width_m)?,
    };
    if let Some(lo) = opts.threshold_low {
        cfg.lower_bgr = [lo; 3];
    }
    let mut launches = Vec::new();
    let mut all_ms = Vec::new();
    let (mut followed_ms, mut band_ms) = (Vec::new(), Vec::new());
    let mut all_cpu_ms = Vec::new();
    let mut all_err = Vec::new();
    let mut detections = Vec::new();
    let (mut saved, mut dropped) = (None::<u64>, None::<u64>);
    for (i, sim) in sims.into_iter().enumerate() {
        let camera = if opts.scene == SceneChange::default() {
            sim.camera
        } else {
            sim.camera.reconfigured(|c| opts.scene.apply(c))?
        };
        let view = camera.view().clone();
        let mut detector = Detector::new(cfg.clone())?;
        if opts.adaptive.is_some() && opts.background_frames > 0 {
            detector.set_background(BackgroundModel::learn(
                &camera.empty_scene(opts.background_frames)?,
            )?)?;
        }
        let mut wopts = opts.worker.clone();
        wopts.fit = FitOptions {
            strike_height_m: Some(profile.strike.zone_height_m),
            ..wopts.fit
        };
        if let Some(dir) = &opts.worker.save_frames {
            wopts.save_frames = Some(dir.join(format!("launch_{i:03}")));
        }
        let worker =
            VisionWorker::spawn_with(Box::new(camera), detector, calib.clone(), model, wopts)?;
        let (results, summary) = worker.run_to_end()?;
        if let Some(s) = &summary.saver {
            *saved.get_or_insert(0) += s.saved;
            *dropped.get_or_insert(0) += s.dropped;
        }
        let mut score = score_launch(i as u32, &results, &view, &sim.launch, truth_latency_s);
        score.clock = summary.clock;
        score.track = results
            .iter()
            .filter_map(|r| {
                r.detection.map(|d| TrackPoint {
                    index: r.index,
                    t_s: r.t_s,
                    height_m: d.y_m,
                    row_delay_s: r.row_delay_s,
                })
            })
            .collect();
        score.lateral_m = results
            .iter()
            .filter_map(|r| r.detection.map(|d| d.x_m))
            .collect();
        // The world's own crossing: its integrated ball's, not a prediction.
        score.strike_time_true_s = sim.launch.falls_through_s(profile.strike.zone_height_m);
        let best = summary
            .fits
            .iter()
            .filter_map(|f| f.as_ref().ok())
            .max_by_key(|f| f.points_used)
            .cloned();
        match best {
            Some(f) => {
                score.v0_rel_error = Some((f.v0_mps - score.v0_true_mps) / score.v0_true_mps);
                score.t_launch_error_s = Some(f.t_launch_s - score.t_launch_true_host_s);
                score.latency_estimate_s = Some(f.t_launch_s - score.t_launch_true_s);
                score.strike_time_predicted_s =
                    f.strike.map(|s| s.time_s - profile.camera.latency_s);
                if let (Some(p), Some(t)) =
                    (score.strike_time_predicted_s, score.strike_time_true_s)
                {
                    score.strike_time_error_s = Some(p - t);
                }
                score.fit = Some(f);
            }
            None => {
                score.fit_error = Some(
                    summary
                        .fits
                        .iter()
                        .find_map(|f| f.as_ref().err().map(|e| e.to_string()))
                        .unwrap_or_else(|| "no track".into()),
                );
            }
        }
        for r in &results {
            if r.stats.followed {
                followed_ms.push(r.stats.processing_ms);
            } else {
                band_ms.push(r.stats.processing_ms);
            }
            all_ms.push(r.stats.processing_ms);
            all_cpu_ms.push(r.stats.processing_cpu_ms);
            if let Some(d) = r.detection {
                let t = view.truth_at(r.index);
                if t.fully_in_view {
                    if let Some((u, v)) = t.centroid_px {
                        all_err.push((d.x_px - u).hypot(d.y_px - v));
                    }
                }
                detections.push(FrameDetection {
                    launch: i as u32,
                    frame: r.index,
                    t_s: r.t_s,
                    detection: d,
                });
            }
        }
        launches.push(score);
        let done = launches.len() as u32;
        if progress(done, of).is_break() {
            return Err(VisionError::Stopped { done, of });
        }
    }
    let sum = |f: fn(&LaunchScore) -> u64| launches.iter().map(f).sum::<u64>();
    let frames = sum(|l| l.frames);
    let frames_in_view = sum(|l| l.frames_in_view);
    let detected_in_view = sum(|l| l.detected_in_view);
    let frames_without_ball = sum(|l| l.frames_without_ball);
    let false_detections = sum(|l| l.false_detections);
    let strike_errs: Vec<f64> = launches
        .iter()
        .filter_map(|l| l.strike_time_error_s)
        .collect();
    let strike_time_error_rms_ms = (!strike_errs.is_empty()).then(|| {
        1e3 * (strike_errs.iter().map(|e| e * e).sum::<f64>() / strike_errs.len() as f64).sqrt()
    });
    let rel: Vec<f64> = launches
        .iter()
        .filter_map(|l| l.v0_rel_error)
        .map(f64::abs)
        .collect();
    Ok(SimScore {
        frames,
        frames_in_view,
        detected_in_view,
        detection_rate: if frames_in_view > 0 {
            detected_in_view as f64 / frames_in_view as f64
        } else {
            f64::NAN
        },
        frames_without_ball,
        false_detections,
        median_centroid_error_px: median(&all_err),
        max_abs_v0_rel_error: rel.iter().copied().reduce(f64::max),
        mean_abs_v0_rel_error: (!rel.is_empty())
            .then(|| rel.iter().sum::<f64>() / rel.len() as f64),
        ms_per_frame_median: median(&all_ms),
        followed_frames: followed_ms.len() as u64,
        followed_ms_median: median(&followed_ms),
        band_ms_median: median(&band_ms),
        ms_per_frame_p99: percentile(&all_ms, 99.0),
        cpu_ms_per_frame_median: median(&all_cpu_ms),
        cpu_ms_per_frame_p99: percentile(&all_cpu_ms, 99.0),
        launches,
        detections,
        saved_frames: saved,
        dropped_frames: dropped,
        strike_time_error_rms_ms,
        truth_latency_s,
    })
}

fn score_launch(
    launch: u32,
    results: &[FrameResult],
    view: &crate::sim::camera::SimView,
    truth: &crate::sim::camera::WorldLaunch,
    latency_s: f64,
) -> LaunchScore {
    let mut frames_in_view = 0;
    let mut detected_in_view = 0;
    let mut frames_without_ball = 0;
    let mut false_detections = 0;
    let mut errs = Vec::new();
    for r in results {
        let t = view.truth_at(r.index);
        if t.fully_in_view {
            frames_in_view += 1;
            if let Some(d) = r.detection {
                detected_in_view += 1;
                if let Some((u, v)) = t.centroid_px {
                    errs.push((d.x_px - u).hypot(d.y_px - v));
                }
            }
        } else if t.absent {
            frames_without_ball += 1;
            if r.detection.is_some() {
                false_detections += 1;
            }
        }
    }
    LaunchScore {
        launch,
        v0_true_mps: truth.vertical_speed_mps(),
        angle_true_rad: truth.angle_rad,
        t_launch_true_s: truth.t_launch_s,
        t_fired_s: truth.t_fired_s,
        t_launch_true_host_s: truth.t_launch_s + latency_s,
        fit: None,
        fit_error: None,
        v0_rel_error: None,
        t_launch_error_s: None,
        frames: results.len() as u64,
        frames_in_view,
        detected_in_view,
        detection_rate: if frames_in_view > 0 {
            detected_in_view as f64 / frames_in_view as f64
        } else {
            f64::NAN
        },
        frames_without_ball,
        false_detections,
        median_centroid_error_px: median(&errs),
        max_centroid_error_px: errs.iter().copied().fold(f64::NAN, f64::max),
        strike_time_true_s: None,
        strike_time_predicted_s: None,
        strike_time_error_s: None,
        latency_estimate_s: None,
        track: Vec::new(),
        lateral_m: Vec::new(),
        clock: None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles() {
        let v: Vec<f64> = (1..=100).map(f64::from).collect();
        assert_eq!(percentile(&v, 99.0), 99.0);
        assert_eq!(percentile(&v, 100.0), 100.0);
        assert_eq!(median(&v), 50.5);
        assert!(median(&[]).is_nan());
    }
}
