//! The strike's eyes on the simulated rig: the world's camera watching the
//! ball the rig flies (`sim::flight`), in the rig's simulated time.
//! Rendered frames go through the profile's detector and calibration (the
//! default), or — with `render` off — the true image centroid plus the
//! detector's measured noise goes through the same calibration (fast
//! Monte-Carlo). Only the camera reads the world; what leaves here is what
//! a camera and detector would give the host.

use crate::profile::Profile;
use crate::rig::BallEvent;
use crate::sim::camera::{BallTruth, Delivery, Scene, SimCamera};
use crate::sim::flight::{FlightSeen, SharedFlightLog};
use crate::sim::world::World;
use crate::strike::camera::StrikeCamera;
use crate::strike::sequence::Observation;
use crate::vision::calib::Calibration;
use crate::vision::detect::{AdaptiveConfig, BackgroundModel, Detector, DetectorConfig, RectPx};
use crate::vision::observe::FrameObserver;
use crate::vision::VisionError;
use opencv::core::Mat;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal, StandardNormal};
use serde::Serialize;
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// Keys the draw of a world's own mean detector error under `--no-render`.
const NO_RENDER_BIAS_KEY: &str = "sim:no_render_detector_bias";

/// Frames rendered ahead of the sequence, at most, s of flight after the
/// launch (the plan is made well before the ball falls back through the zone).
const RENDER_AHEAD_S: f64 = 2.5;

/// Frames of the empty scene the adaptive detector's background is learnt
/// from (once per run: the world's scene is the same for every launch; the
/// detector refreshes it from ball-free frames as it goes), as
/// `vision --sim` does.
const BACKGROUND_FRAMES: u64 = 15;

/// Pixels rendered beyond the detector's band on each side. The detector
/// (fixed or adaptive, [`Detector::detect`]) reads the frame only inside
/// its band: the threshold, the coarse rows, the labelling and the
/// contrast of a particle, and the background refresh of an empty frame
/// all stay in the band; a particle fixed in place is taken into the
/// background over its box grown by 2 px, and a particle's box is at least
/// 1 px inside the band (one touching the band's edge is refused), so that
/// reaches at most 1 px beyond it. Frames rendered over the band and this
/// margin give the detector exactly what full frames give it.
const RENDER_MARGIN_PX: i32 = 4;

/// The part of the frame the strike's detector reads (with the margin),
/// `None` for the whole frame.
fn render_region(cfg: &DetectorConfig) -> Option<RectPx> {
    cfg.roi.map(|r| RectPx {
        x: r.x.saturating_sub(RENDER_MARGIN_PX),
        y: r.y.saturating_sub(RENDER_MARGIN_PX),
        width: r.width.saturating_add(2 * RENDER_MARGIN_PX),
        height: r.height.saturating_add(2 * RENDER_MARGIN_PX),
    })
}

/// What a run's strike cameras keep from one launch to the next: the
/// adaptive detector's background, learnt once from the empty scene (the
/// world's scene is the same for every launch), and each render lane's
/// detector, restarted on that background for every launch — so no
/// launch's frames change the next one's detection (the run stays
/// deterministic) and the per-pixel buffers are not allocated anew.
#[derive(Default)]
pub struct DetectorCache {
    /// The camera's scene, drawn once: the same background, dirt and
    /// glints for every launch.
    scene: std::sync::OnceLock<Scene>,
    background: std::sync::OnceLock<BackgroundModel>,
    lanes: std::sync::Mutex<Vec<Option<Detector>>>,
    /// What the detector found against the world's truth, frame by frame.
    scores: std::sync::Mutex<DetectorScores>,
}

/// A detection further than this from the ball's true image centroid is
/// not the ball, px.
const NOT_THE_BALL_PX: f64 = 3.0;

/// The rendered detector against the world's truth, over a run's frames.
#[derive(Debug, Default, Clone)]
struct DetectorScores {
    /// Frames scored.
    frames: u64,
    /// Frames with the whole ball in view, within the detector's band.
    in_view: u64,
    /// Of those, the ball found (within [`NOT_THE_BALL_PX`]): its centroid
    /// error (detector − truth), px, across and down the image.
    errors_px: Vec<(f64, f64, u64)>,
    /// The ball's image velocity in those frames (px/s; zero when unknown).
    velocities_px_s: Vec<(f64, f64, f64, f64)>,
    /// The launch being scored (its frames' errors carry it).
    launch: u64,
    /// A detection with no part of the ball in the picture, or more than
    /// [`NOT_THE_BALL_PX`] from it with the whole ball in view.
    false_detections: u64,
    /// A detection with the ball partly in the picture (entering or
    /// leaving it): not scored.
    partial: u64,
}

/// The rendered detector's measured figures over a run (`sim strike`'s
/// `detector_measured`): what `--no-render`'s noise stands for.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DetectorFigures {
    /// Frames with the whole ball in view (within the band the detector
    /// reads), and those the ball was found in; and every frame scored.
    pub frames_scored: u64,
    pub frames_ball_in_view: u64,
    pub frames_found: u64,
    /// Detections with no part of the ball in the picture, or more than
    /// 3 px from its true image centroid.
    pub false_detections: u64,
    /// Detections of a ball partly in the picture (not scored).
    pub partial_detections: u64,
    /// Centroid error (detector − truth) across (u) and down (v) the
    /// image, px: mean and standard deviation of each, and the median of
    /// the error's length.
    pub centroid_bias_px: (f64, f64),
    pub centroid_sigma_px: (f64, f64),
    pub centroid_error_median_px: f64,
    /// The spread of the launches' own mean errors (launches with five
    /// frames found or more), and the frames' scatter about their
    /// launch's mean, px, across and down.
    pub launch_mean_sigma_px: (f64, f64),
    pub within_launch_sigma_px: (f64, f64),
    /// Those frames' scatter split into a core (σ from their median
    /// absolute deviation) and a tail (the share beyond four core σ, and
    /// its RMS), px, across and down.
    pub core_sigma_px: (f64, f64),
    pub tail_share: (f64, f64),
    pub tail_rms_px: (f64, f64),
    /// The part of the error that moves with the ball: the centroid is
    /// where the ball was this much after mid-exposure (an exposure
    /// weighted unevenly over its window, a streak shaded or cut), s; and
    /// the error's σ about its mean once that is taken out, px.
    pub time_shift_s: f64,
    pub after_time_shift_sigma_px: (f64, f64),
}

/// The time shift τ that best explains the errors as the ball's image
/// velocity times τ (both axes at once, each about its mean), and the
/// errors' σ left once it is taken out: `(err_u, err_v, vel_u, vel_v)`.
fn time_shift(e: &[(f64, f64, f64, f64)]) -> (f64, (f64, f64)) {
    let n = e.len();
    if n < 3 {
        return (0.0, (0.0, 0.0));
    }
    let k = n as f64;
    let m = e.iter().fold([0.0; 4], |a, x| {
        [
            a[0] + x.0 / k,
            a[1] + x.1 / k,
            a[2] + x.2 / k,
            a[3] + x.3 / k,
        ]
    });
    let (mut svv, mut sev) = (0.0, 0.0);
    for x in e {
        let (du, dv) = (x.2 - m[2], x.3 - m[3]);
        svv += du * du + dv * dv;
        sev += (x.0 - m[0]) * du + (x.1 - m[1]) * dv;
    }
    let tau = if svv > 0.0 { sev / svv } else { 0.0 };
    let (mut ru, mut rv) = (0.0, 0.0);
    for x in e {
        ru += (x.0 - m[0] - tau * (x.2 - m[2])).powi(2);
        rv += (x.1 - m[1] - tau * (x.3 - m[3])).powi(2);
    }
    (tau, ((ru / (k - 1.0)).sqrt(), (rv / (k - 1.0)).sqrt()))
}

impl DetectorScores {
    /// Score one frame: `band`, the part of the frame the detector reads
    /// (a ball outside it is not one it could find).
    fn score(
        &mut self,
        truth: &crate::sim::camera::FrameTruth,
        band: Option<RectPx>,
        found: Option<(f64, f64)>,
    ) {
        // Clear of the band's outermost pixels, as of the frame's: the
        // detector refuses a particle touching its band's edge.
        let in_band = match (band, truth.extent_px) {
            (None, _) => true,
            (Some(b), Some((l, t, r, bot))) => {
                l >= f64::from(b.x) + 0.5
                    && r <= f64::from(b.x + b.width) - 1.5
                    && t >= f64::from(b.y) + 0.5
                    && bot <= f64::from(b.y + b.height) - 1.5
            }
            (Some(_), None) => false,
        };
        self.frames += 1;
        let centroid = truth.centroid_px.filter(|_| truth.fully_in_view && in_band);
        if centroid.is_some() {
            self.in_view += 1;
        }
        if let Some((x, y)) = found {
            match centroid {
                Some((u, v)) if (x - u).hypot(y - v) <= NOT_THE_BALL_PX => {
                    self.errors_px.push((x - u, y - v, self.launch));
                    let (vu, vv) = truth.velocity_px_s.unwrap_or((0.0, 0.0));
                    self.velocities_px_s.push((x - u, y - v, vu, vv));
                }
                None if !truth.absent => self.partial += 1,
                _ => self.false_detections += 1,
            }
        }
    }

    /// The figures (the errors sorted first, so the sums do not depend on
    /// the order the render lanes scored their frames in).
    fn figures(&self) -> DetectorFigures {
        let mut e = self.errors_px.clone();
        e.sort_by(|a, b| {
            a.2.cmp(&b.2)
                .then(a.0.total_cmp(&b.0))
                .then(a.1.total_cmp(&b.1))
        });
        let n = e.len().max(1) as f64;
        let mean = |f: fn(&(f64, f64, u64)) -> f64| e.iter().map(f).sum::<f64>() / n;
        let (mu, mv) = (mean(|x| x.0), mean(|x| x.1));
        let sd = |f: fn(&(f64, f64, u64)) -> f64, m: f64| {
            (e.iter().map(|x| (f(x) - m).powi(2)).sum::<f64>() / (n - 1.0).max(1.0)).sqrt()
        };
        let mut len: Vec<f64> = e.iter().map(|x| x.0.hypot(x.1)).collect();
        len.sort_by(f64::total_cmp);
        // Each launch's own mean error, and the frames' scatter about it:
        // an error that holds through a launch (where its track lies in the
        // compression's blocks, the light's phase) is not one that each
        // frame draws anew, and a track fit feels the two differently.
        let mut launches: BTreeMap<u64, Vec<(f64, f64)>> = BTreeMap::new();
        for x in &e {
            launches.entry(x.2).or_default().push((x.0, x.1));
        }
        let kept: Vec<&Vec<(f64, f64)>> = launches.values().filter(|v| v.len() >= 5).collect();
        // The frames' deviations from their launch's mean.
        let (mut within, mut within_n) = ((0.0, 0.0), 0usize);
        let mut means = Vec::new();
        let mut dev: (Vec<f64>, Vec<f64>) = (Vec::new(), Vec::new());
        for v in &kept {
            let k = v.len() as f64;
            let m = (
                v.iter().map(|p| p.0).sum::<f64>() / k,
                v.iter().map(|p| p.1).sum::<f64>() / k,
            );
            for p in v.iter() {
                within.0 += (p.0 - m.0).powi(2);
                within.1 += (p.1 - m.1).powi(2);
                dev.0.push(p.0 - m.0);
                dev.1.push(p.1 - m.1);
            }
            within_n += v.len() - 1;
            means.push(m);
        }
        let within_sigma = (
            (within.0 / within_n.max(1) as f64).sqrt(),
            (within.1 / within_n.max(1) as f64).sqrt(),
        );
        // Those deviations as a core (σ from their median absolute
        // deviation) and a tail beyond four core σ.
        let core_and_tail = |d: &[f64]| -> (f64, f64, f64) {
            if d.is_empty() {
                return (0.0, 0.0, 0.0);
            }
            let mut a: Vec<f64> = d.iter().map(|x| x.abs()).collect();
            a.sort_by(f64::total_cmp);
            let core = 1.4826 * a[a.len() / 2];
            let tail: Vec<f64> = a.iter().copied().filter(|x| *x > 4.0 * core).collect();
            let share = tail.len() as f64 / a.len() as f64;
            let rms = if tail.is_empty() {
                0.0
            } else {
                (tail.iter().map(|x| x * x).sum::<f64>() / tail.len() as f64).sqrt()
            };
            (core, share, rms)
        };
        let (cu, su, tu) = core_and_tail(&dev.0);
        let (cv, sv, tv) = core_and_tail(&dev.1);
        let (shift_s, shifted_sigma) = time_shift(&self.velocities_px_s);
        let launch_sigma = if means.len() >= 2 {
            let k = means.len() as f64;
            let c = (
                means.iter().map(|m| m.0).sum::<f64>() / k,
                means.iter().map(|m| m.1).sum::<f64>() / k,
            );
            (
                (means.iter().map(|m| (m.0 - c.0).powi(2)).sum::<f64>() / (k - 1.0)).sqrt(),
                (means.iter().map(|m| (m.1 - c.1).powi(2)).sum::<f64>() / (k - 1.0)).sqrt(),
            )
        } else {
            (0.0, 0.0)
        };
        DetectorFigures {
            frames_scored: self.frames,
            frames_ball_in_view: self.in_view,
            frames_found: e.len() as u64,
            false_detections: self.false_detections,
            partial_detections: self.partial,
            centroid_bias_px: (mu, mv),
            centroid_sigma_px: (sd(|x| x.0, mu), sd(|x| x.1, mv)),
            centroid_error_median_px: len.get(len.len() / 2).copied().unwrap_or(f64::NAN),
            launch_mean_sigma_px: launch_sigma,
            within_launch_sigma_px: within_sigma,
            core_sigma_px: (cu, cv),
            tail_share: (su, sv),
            tail_rms_px: (tu, tv),
            time_shift_s: shift_s,
            after_time_shift_sigma_px: shifted_sigma,
        }
    }
}

/// `--no-render`'s detector ([`crate::profile::SimDetector`]) from the
/// rendered detector's figures over several worlds: the mean of their mean
/// errors and those means' spread (each world's camera has its own), the
/// time shift the errors move with the ball by and its spread over the
/// worlds, the spread of a launch's mean about its world's and one frame's
/// scatter once the time shift is taken out (each pooled over the frames),
/// and the shares of balls in view missed and of frames with a false
/// detection.
/// `None` without a world that found the ball in two frames.
pub fn pool_detector_figures(worlds: &[DetectorFigures]) -> Option<crate::profile::SimDetector> {
    let used: Vec<&DetectorFigures> = worlds.iter().filter(|f| f.frames_found > 1).collect();
    if used.is_empty() {
        return None;
    }
    let k = used.len() as f64;
    let mean = |f: fn(&DetectorFigures) -> f64| used.iter().map(|w| f(w)).sum::<f64>() / k;
    let spread = |f: fn(&DetectorFigures) -> f64, m: f64| {
        if used.len() < 2 {
            return 0.0;
        }
        (used.iter().map(|w| (f(w) - m).powi(2)).sum::<f64>() / (k - 1.0)).sqrt()
    };
    let bu = mean(|w| w.centroid_bias_px.0);
    let bv = mean(|w| w.centroid_bias_px.1);
    let ts = mean(|w| w.time_shift_s);
    let found: u64 = used.iter().map(|w| w.frames_found).sum();
    let pooled = |f: fn(&DetectorFigures) -> f64| {
        (used
            .iter()
            .map(|w| f(w).powi(2) * w.frames_found as f64)
            .sum::<f64>()
            / found as f64)
            .sqrt()
    };
    let in_view: u64 = worlds.iter().map(|w| w.frames_ball_in_view).sum();
    let frames: u64 = worlds.iter().map(|w| w.frames_scored).sum();
    let found_all: u64 = worlds.iter().map(|w| w.frames_found).sum();
    let false_all: u64 = worlds.iter().map(|w| w.false_detections).sum();
    Some(crate::profile::SimDetector {
        bias_u_px: bu,
        bias_v_px: bv,
        bias_spread_u_px: spread(|w| w.centroid_bias_px.0, bu),
        bias_spread_v_px: spread(|w| w.centroid_bias_px.1, bv),
        launch_sigma_u_px: pooled(|w| w.launch_mean_sigma_px.0),
        launch_sigma_v_px: pooled(|w| w.launch_mean_sigma_px.1),
        time_shift_s: ts,
        time_shift_spread_s: spread(|w| w.time_shift_s, ts),
        sigma_u_px: pooled(|w| w.after_time_shift_sigma_px.0),
        sigma_v_px: pooled(|w| w.after_time_shift_sigma_px.1),
        miss_rate: (1.0 - found_all as f64 / in_view.max(1) as f64).max(0.0),
        false_rate: false_all as f64 / frames.max(1) as f64,
    })
}

/// A [`DetectorCache`] shared by a run's strike cameras.
pub type SharedDetectorCache = Arc<DetectorCache>;

impl DetectorCache {
    /// Lane `lane`'s detector for a new launch.
    fn take(&self, lane: usize, cfg: &DetectorConfig) -> Result<Detector, VisionError> {
        let kept = self
            .lanes
            .lock()
            .ok()
            .and_then(|mut l| l.get_mut(lane).and_then(Option::take));
        let mut det = match kept {
            Some(d) => d,
            None => Detector::new(cfg.clone())?,
        };
        if let Some(bg) = self.background.get() {
            det.restart_on(bg)?;
        }
        Ok(det)
    }

    /// The rendered detector's figures against the world's truth so far
    /// (`None` before any frame was rendered).
    pub fn figures(&self) -> Option<DetectorFigures> {
        let s = self.scores.lock().ok()?;
        (s.in_view > 0 || s.false_detections > 0).then(|| s.figures())
    }

    /// The frames scored from now on are the next launch's.
    fn next_launch(&self) {
        if let Ok(mut s) = self.scores.lock() {
            s.launch += 1;
        }
    }

    /// A lane's detector back, for the next launch.
    fn give_back(&self, lane: usize, det: Detector) {
        if let Ok(mut l) = self.lanes.lock() {
            if l.len() <= lane {
                l.resize_with(lane + 1, || None);
            }
            l[lane] = Some(det);
        }
    }
}

/// Which detector a rendered strike runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum StrikeDetector {
    /// The adaptive detector (learnt background, learnt colour, noise
    /// threshold, a window that follows the ball), as `vision` runs by default.
    #[default]
    Adaptive,
    /// The report's fixed per-channel threshold.
    Fixed,
}

/// A launch's frames rendered and detected on two worker threads (each
/// with its own detector, taking every other frame), ahead of the
/// sequence, which takes them in order as the rig's clock passes their
/// host stamps. Only the region the detectors read is rendered.
struct RenderPipeline {
    rx: crossbeam_channel::Receiver<Result<Rendered, VisionError>>,
    stop: Arc<AtomicBool>,
    workers: Vec<std::thread::JoinHandle<()>>,
    /// Frames rendered but not yet handed out, by index.
    ready: BTreeMap<u64, Rendered>,
}

/// One rendered frame's observation, and the detection's centroid in
/// pixels (to score against the truth).
type Rendered = (Observation, Option<(f64, f64)>);

impl RenderPipeline {
    /// `cache`: where each lane's detector goes back when it stops;
    /// `region`: the part of each frame rendered (`None`: all of it).
    fn start(
        camera: Arc<SimCamera>,
        detectors: Vec<Detector>,
        cache: Option<SharedDetectorCache>,
        calib: &Calibration,
        host_camera: &crate::profile::Camera,
        region: Option<RectPx>,
        (first, last): (u64, u64),
    ) -> Self {
        // A few frames of look-ahead: the workers wait for the sequence
        // rather than render frames it will never ask for.
        let (tx, rx) = crossbeam_channel::bounded(2);
        let stop = Arc::new(AtomicBool::new(false));
        let lanes = detectors.len() as u64;
        let workers = detectors
            .into_iter()
            .enumerate()
            .map(|(lane, det)| {
                let (camera, tx, stop, cache) =
                    (camera.clone(), tx.clone(), stop.clone(), cache.clone());
                // The host's own readout time: the world's is not known to it.
                let mut observer = FrameObserver::new(det, calib.clone(), host_camera.readout_s);
                std::thread::spawn(move || {
                    let region = region.unwrap_or_else(|| camera.full_frame());
                    // One frame buffer per lane: only the region is drawn
                    // anew, the rest keeps the background it was filled with.
                    let mut image = Mat::default();
                    let mut index = first + lane as u64;
                    while index <= last && !stop.load(Ordering::Relaxed) {
                        // A frame the driver dropped never arrives.
                        if camera.view().delivery(index).0 == Delivery::Dropped {
                            index += lanes;
                            continue;
                        }
                        // The rig must have flown the ball past this
                        // frame's exposure before it can be drawn.
                        let end_s = camera.exposure_end_s(index);
                        if !camera.truth().wait_known(end_s, Duration::from_millis(20)) {
                            continue;
                        }
                        let frame = camera.render_region_into(index, region, &mut image);
                        let out = frame.and_then(|t_s| {
                            let seen = observer.observe(&image, index, t_s)?;
                            let px = seen.outcome.detection.map(|d| (d.x_px, d.y_px));
                            Ok((seen.observation, px))
                        });
                        let failed = out.is_err();
                        if tx.send(out).is_err() || failed {
                            break;
                        }
                        index += lanes;
                    }
                    if let Some(cache) = cache {
                        cache.give_back(lane, observer.into_detector());
                    }
                })
            })
            .collect();
        Self {
            rx,
            stop,
            workers,
            ready: BTreeMap::new(),
        }
    }

    /// Frame `index`, waiting for the workers to render it.
    fn take(&mut self, index: u64) -> Result<Option<Rendered>, VisionError> {
        loop {
            if let Some(o) = self.ready.remove(&index) {
                return Ok(Some(o));
            }
            match self.rx.recv() {
                Ok(Ok(o)) => {
                    self.ready.insert(o.0.index, o);
                }
                Ok(Err(e)) => return Err(e),
                // Every worker finished: the frame is past the last one.
                Err(_) => return Ok(None),
            }
        }
    }
}

impl Drop for RenderPipeline {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        // Take what the workers still send until every one has stopped.
        while self.rx.recv().is_ok() {}
        for w in self.workers.drain(..) {
            let _ = w.join();
        }
    }
}

/// The simulated world's camera in lock-step with a simulated rig.
pub struct SimStrikeCamera {
    world: Arc<World>,
    calib: Calibration,
    /// The camera as the host's profile has it (its rolling shutter's
    /// readout sets each detection's row time).
    host_camera: crate::profile::Camera,
    /// `--no-render`: the last frame's detection and its row delay (a
    /// repeated frame hands it again).
    last_seen: Option<((f64, f64), f64)>,
    /// The detector settings (`None`: no rendering).
    detector: Option<DetectorConfig>,
    /// The adaptive detector's background (learnt from the world camera's
    /// empty scene on the first launch) and the lanes' detectors, shared
    /// with the run's other launches ([`SimStrikeCamera::sharing_cache`]).
    cache: SharedDetectorCache,
    /// `--no-render`'s stand-in for the detector (the profile's
    /// `[sim.detector]`, as `sim detector` measured it): a frame's centroid
    /// noise across and down the image, and the world's own mean error
    /// (drawn for the camera's scene on its first launch).
    no_render: crate::profile::SimDetector,
    noise: (Normal<f64>, Normal<f64>),
    world_bias_px: Option<(f64, f64)>,
    /// `--no-render`: this launch's own mean error about its world's.
    launch_bias_px: (f64, f64),
    /// `--no-render`: the world's time shift of the centroid along the ball's motion, s.
    world_time_shift_s: f64,
    rng: ChaCha8Rng,
    /// Keys the launch's sensor noise and stamps' jitter.
    seed: u64,
    /// Places the scene's dirt and glints (the world's seed: one scene
    /// for every launch).
    scene_seed: u64,
    camera: Option<Arc<SimCamera>>,
    /// The rig's ball flights, which the camera draws.
    flights: SharedFlightLog,
    pipeline: Option<RenderPipeline>,
    next_index: u64,
    /// Frames rendered (or scored, without rendering) and handed out.
    pub frames: u64,
}

impl SimStrikeCamera {
    /// `render`: draw the frames and run the profile's adaptive detector
    /// on them.
    pub fn new(
        p: &Profile,
        world: Arc<World>,
        render: bool,
        seed: u64,
        flights: SharedFlightLog,
    ) -> Result<Self, VisionError> {
        let detector = render.then_some(StrikeDetector::Adaptive);
        Self::with_detector(p, world, detector, seed, flights)
    }

    /// `detector`: render the frames and run this detector on them (`None`:
    /// no rendering, the true centroid plus the detector's measured noise);
    /// `flights`: the simulated rig's ([`crate::sim::rig::SimRig::flights`]).
    pub fn with_detector(
        p: &Profile,
        world: Arc<World>,
        detector: Option<StrikeDetector>,
        seed: u64,
        flights: SharedFlightLog,
    ) -> Result<Self, VisionError> {
        let calib = Calibration::from_profile(&p.camera)?;
        let detector = if let Some(kind) = detector {
            let (w, h) = (p.camera.width_px, p.camera.height_px);
            let roi = DetectorConfig::default_roi_half_width_m(p);
            let cfg = match kind {
                StrikeDetector::Adaptive => DetectorConfig::adaptive_for_rig(
                    p,
                    &calib,
                    w,
                    h,
                    roi,
                    AdaptiveConfig::default(),
                )?,
                StrikeDetector::Fixed => DetectorConfig::for_rig(p, &calib, w, h, roi)?,
            };
            // Refuse a bad configuration now, not on a worker.
            Detector::new(cfg.clone())?;
            Some(cfg)
        } else {
            None
        };
        Ok(Self {
            scene_seed: world.seed(),
            world,
            calib,
            host_camera: p.camera.clone(),
            last_seen: None,
            detector,
            cache: SharedDetectorCache::default(),
            no_render: p.sim.detector,
            noise: (
                no_render_normal(p.sim.detector.sigma_u_px)?,
                no_render_normal(p.sim.detector.sigma_v_px)?,
            ),
            world_bias_px: None,
            launch_bias_px: (0.0, 0.0),
            world_time_shift_s: 0.0,
            rng: ChaCha8Rng::seed_from_u64(seed ^ 0x5354_5249_4b45),
            seed,
            camera: None,
            flights,
            pipeline: None,
            next_index: 0,
            frames: 0,
        })
    }

    /// Learn the background into (or take it from) `cache`, and keep the
    /// lanes' detectors there: a run's launches see the same scene, so it
    /// is learnt once.
    pub fn sharing_cache(mut self, cache: &SharedDetectorCache) -> Self {
        self.cache = cache.clone();
        self
    }

    /// Stop rendering ahead (the sequence has what it needs).
    pub fn stop(&mut self) {
        self.pipeline = None;
    }
}

/// A normal of σ `sigma_px` for `--no-render`'s centroid noise.
fn no_render_normal(sigma_px: f64) -> Result<Normal<f64>, VisionError> {
    Normal::new(0.0, sigma_px).map_err(|e| VisionError::Config {
        field: "sim.detector",
        message: format!("σ {sigma_px} px: {e}"),
    })
}

impl SimStrikeCamera {
    /// `--no-render`: what the measured detector would give for a frame,
    /// and its row's delay: the true centroid with the world's mean error
    /// and a frame's noise, missed now and then; where the ball is not
    /// wholly in view, now and then a detection that is not the ball.
    fn no_render_detection(
        &mut self,
        truth: &crate::sim::camera::FrameTruth,
    ) -> Option<((f64, f64), f64)> {
        use rand::Rng;
        let d = self.no_render;
        let (bu, bv) = self.world_bias_px.unwrap_or((0.0, 0.0));
        let (bu, bv) = (bu + self.launch_bias_px.0, bv + self.launch_bias_px.1);
        let in_view = truth.centroid_px.filter(|_| truth.fully_in_view);
        let (u, v) = match in_view {
            Some(_) if d.miss_rate > 0.0 && self.rng.random::<f64>() < d.miss_rate => return None,
            Some((u, v)) => {
                let (vu, vv) = truth.velocity_px_s.unwrap_or((0.0, 0.0));
                let tau = self.world_time_shift_s;
                (
                    u + bu + tau * vu + self.noise.0.sample(&mut self.rng),
                    v + bv + tau * vv + self.noise.1.sample(&mut self.rng),
                )
            }
            None if d.false_rate > 0.0 && self.rng.random::<f64>() < d.false_rate => {
                let c = &self.host_camera;
                (
                    self.rng.random_range(0.0..f64::from(c.width_px)),
                    self.rng.random_range(0.0..f64::from(c.height_px)),
                )
            }
            None => return None,
        };
        let ball = self.calib.pixel_to_world(u, v)?;
        Some((ball, self.host_camera.row_delay_s(v)))
    }
}

impl StrikeCamera for SimStrikeCamera {
    fn on_launch(&mut self, ev: &BallEvent) -> Result<(), VisionError> {
        let BallEvent::Launched { t_s } = *ev;
        let Some(id) = self.flights.flight_at(t_s) else {
            return Err(VisionError::Config {
                field: "camera",
                message: format!("the simulated rig flew no ball at {t_s:.3} s"),
            });
        };
        let truth: Arc<dyn BallTruth> = Arc::new(FlightSeen::new(
            self.flights.clone(),
            id,
            self.world.physics(),
        ));
        let scene = self
            .cache
            .scene
            .get_or_init(|| self.world.camera_scene(self.scene_seed));
        let camera = Arc::new(
            self.world
                .sim_camera_in_scene(truth, u64::MAX, self.seed, scene)?,
        );
        let period = camera.view().period_s();
        let first = camera.view().config.first_frame_s;
        self.next_index = ((t_s - 0.05 - first) / period).floor().max(0.0) as u64;
        let last = ((t_s + RENDER_AHEAD_S - first) / period).ceil().max(0.0) as u64;
        self.pipeline = None;
        if let Some(cfg) = &self.detector {
            let adaptive = cfg.adaptive.is_some();
            if adaptive && self.cache.background.get().is_none() {
                let learnt = BackgroundModel::learn(&camera.empty_scene(BACKGROUND_FRAMES)?)?;
                // Another camera sharing the cache may have set it meanwhile:
                // the same scene, so either is right.
                let _ = self.cache.background.set(learnt);
            }
            // The adaptive detectors are kept from launch to launch (and
            // restarted on the learnt background); the fixed one has no
            // per-pixel state worth keeping.
            let detectors = (0..2)
                .map(|lane| {
                    if adaptive {
                        self.cache.take(lane, cfg)
                    } else {
                        Detector::new(cfg.clone())
                    }
                })
                .collect::<Result<Vec<_>, VisionError>>()?;
            self.pipeline = Some(RenderPipeline::start(
                camera.clone(),
                detectors,
                adaptive.then(|| self.cache.clone()),
                &self.calib,
                &self.host_camera,
                render_region(cfg),
                (self.next_index, last),
            ));
        }
        self.last_seen = None;
        self.cache.next_launch();
        {
            let d = &self.no_render;
            let z: (f64, f64) = (
                StandardNormal.sample(&mut self.rng),
                StandardNormal.sample(&mut self.rng),
            );
            self.launch_bias_px = (d.launch_sigma_u_px * z.0, d.launch_sigma_v_px * z.1);
        }
        if self.world_bias_px.is_none() {
            let d = &self.no_render;
            let mut r = crate::sim::effects::keyed_rng(self.scene_seed, NO_RENDER_BIAS_KEY);
            let z: (f64, f64) = (StandardNormal.sample(&mut r), StandardNormal.sample(&mut r));
            self.world_bias_px = Some((
                d.bias_u_px + d.bias_spread_u_px * z.0,
                d.bias_v_px + d.bias_spread_v_px * z.1,
            ));
            let z: f64 = StandardNormal.sample(&mut r);
            self.world_time_shift_s = d.time_shift_s + d.time_shift_spread_s * z;
        }
        self.camera = Some(camera);
        Ok(())
    }

    fn frames_until(&mut self, now_s: f64, out: &mut Vec<Observation>) -> Result<(), VisionError> {
        let Some(camera) = self.camera.clone() else {
            return Ok(());
        };
        loop {
            let index = self.next_index;
            // Not before its stamp, nor before the rig has flown the ball
            // past its exposure (a stamp early by its jitter).
            if camera.exposure_end_s(index) > camera.truth().known_until_s() {
                return Ok(());
            }
            let truth = camera.view().truth_at(index);
            if truth.delivery == Delivery::Dropped {
                // Never delivered: the host sees its sequence number skipped.
                self.next_index += 1;
                continue;
            }
            if truth.t_host_s > now_s {
                return Ok(());
            }
            let obs = match self.pipeline.as_mut() {
                Some(pipe) => match pipe.take(index)? {
                    Some((o, found_px)) => {
                        // Scored as the sequence takes them (not as the
                        // lanes render them: they render ahead, and how
                        // far varies), so the figures are the run's.
                        if let Ok(mut s) = self.cache.scores.lock() {
                            s.score(&truth, self.detector.as_ref().and_then(|c| c.roi), found_px);
                        }
                        o
                    }
                    None => return Ok(()),
                },
                None if self.detector.is_some() => return Ok(()),
                None => {
                    let seen = if truth.delivery == Delivery::Repeated {
                        // The previous picture, so the previous detection.
                        self.last_seen
                    } else {
                        self.no_render_detection(&truth)
                    };
                    self.last_seen = seen;
                    Observation {
                        index,
                        t_s: truth.t_host_s,
                        ball: seen.map(|s| s.0),
                        row_delay_s: seen.map_or(0.0, |s| s.1),
                    }
                }
            };
            self.next_index += 1;
            self.frames += 1;
            out.push(obs);
        }
    }

    fn done(&mut self) {
        self.stop();
    }

    fn frames(&self) -> u64 {
        self.frames
    }
}

/// What tells the second camera's noise and scene from the first's.
const SECOND_CAMERA_KEY: u64 = 0xC2C2_C2C2_C2C2;

/// Both of the simulated world's cameras: `[camera]` and `[camera2]`, each
/// rendered (or scored) through its own calibration and detector on its own
/// clock, each on its own two worker threads.
pub struct DualSimStrikeCamera {
    pub first: SimStrikeCamera,
    pub second: SimStrikeCamera,
}

impl DualSimStrikeCamera {
    /// The profile and world must both have a second camera.
    pub fn new(
        p: &Profile,
        world: Arc<World>,
        render: bool,
        seed: u64,
        flights: SharedFlightLog,
    ) -> Result<Self, VisionError> {
        Self::with_detector(
            p,
            world,
            render.then_some(StrikeDetector::Adaptive),
            seed,
            flights,
        )
    }

    /// As [`SimStrikeCamera::with_detector`], for both cameras.
    pub fn with_detector(
        p: &Profile,
        world: Arc<World>,
        detector: Option<StrikeDetector>,
        seed: u64,
        flights: SharedFlightLog,
    ) -> Result<Self, VisionError> {
        let missing = |what: &str| VisionError::Config {
            field: "camera2",
            message: format!("two cameras need a [camera2] section in the {what}"),
        };
        let p2 = p.second_view().ok_or_else(|| missing("profile"))?;
        let w2 = world.second_view().ok_or_else(|| missing("world"))?;
        let mut second = SimStrikeCamera::with_detector(
            &p2,
            Arc::new(w2),
            detector,
            seed ^ SECOND_CAMERA_KEY,
            flights.clone(),
        )?;
        // Its own background, not the first camera's.
        second.scene_seed ^= SECOND_CAMERA_KEY;
        Ok(Self {
            first: SimStrikeCamera::with_detector(p, world, detector, seed, flights)?,
            second,
        })
    }
}

impl DualSimStrikeCamera {
    /// As [`SimStrikeCamera::sharing_cache`], one cache per camera.
    pub fn sharing_caches(self, first: &SharedDetectorCache, second: &SharedDetectorCache) -> Self {
        Self {
            first: self.first.sharing_cache(first),
            second: self.second.sharing_cache(second),
        }
    }
}

impl StrikeCamera for DualSimStrikeCamera {
    fn on_launch(&mut self, ev: &BallEvent) -> Result<(), VisionError> {
        self.first.on_launch(ev)?;
        self.second.on_launch(ev)
    }
    fn frames_until(&mut self, now_s: f64, out: &mut Vec<Observation>) -> Result<(), VisionError> {
        self.first.frames_until(now_s, out)
    }
    fn second_frames_until(
        &mut self,
        now_s: f64,
        out: &mut Vec<Observation>,
    ) -> Result<(), VisionError> {
        self.second.frames_until(now_s, out)
    }
    fn done(&mut self) {
        self.first.stop();
        self.second.stop();
    }
    fn frames(&self) -> u64 {
        self.first.frames + self.second.frames
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vision::detect::DetectOutcome;

    /// What the detector found and saw in a frame, without the timings.
    fn found(o: &DetectOutcome) -> impl PartialEq + std::fmt::Debug {
        (
            o.detection,
            o.stats.particles,
            o.stats.rejected,
            o.stats.followed,
            o.stats.learning_background,
        )
    }

    fn figures(bias: (f64, f64), sigma: (f64, f64), found: u64, in_view: u64) -> DetectorFigures {
        DetectorFigures {
            frames_scored: 2 * in_view,
            frames_ball_in_view: in_view,
            frames_found: found,
            false_detections: 1,
            partial_detections: 0,
            centroid_bias_px: bias,
            centroid_sigma_px: sigma,
            centroid_error_median_px: 0.1,
            launch_mean_sigma_px: (0.5 * sigma.0, 0.5 * sigma.1),
            within_launch_sigma_px: sigma,
            core_sigma_px: sigma,
            tail_share: (0.0, 0.0),
            tail_rms_px: (0.0, 0.0),
            time_shift_s: 0.001,
            after_time_shift_sigma_px: sigma,
        }
    }

    #[test]
    fn worlds_pool_into_a_mean_a_spread_of_means_and_a_frames_scatter() {
        let d = pool_detector_figures(&[
            figures((0.0, -0.2), (0.1, 0.3), 100, 100),
            figures((0.02, -0.4), (0.1, 0.1), 300, 400),
        ])
        .unwrap();
        assert!((d.bias_u_px - 0.01).abs() < 1e-12 && (d.bias_v_px + 0.3).abs() < 1e-12);
        // Two means 0.2 apart: a sample σ of 0.2/√2.
        assert!((d.bias_spread_v_px - 0.2 / 2f64.sqrt()).abs() < 1e-12);
        // Each world's σ weighed by its frames: √((0.09·100 + 0.01·300)/400).
        assert!(
            (d.sigma_v_px - (12.0f64 / 400.0).sqrt()).abs() < 1e-12,
            "{d:?}"
        );
        assert!((d.sigma_u_px - 0.1).abs() < 1e-12);
        assert!((d.time_shift_s - 0.001).abs() < 1e-12 && d.time_shift_spread_s == 0.0);
        assert!((d.launch_sigma_v_px - 0.5 * (12.0f64 / 400.0).sqrt()).abs() < 1e-12);
        assert!((d.miss_rate - 100.0 / 500.0).abs() < 1e-12);
        assert!((d.false_rate - 2.0 / 1000.0).abs() < 1e-12);
        assert!(pool_detector_figures(&[figures((0.0, 0.0), (0.1, 0.1), 0, 50)]).is_none());
    }

    #[test]
    fn no_render_draws_the_worlds_own_mean_error_and_a_frames_noise() {
        let loaded = crate::profile::parse(crate::profile::EMBEDDED_DEFAULT, "t").unwrap();
        let mut p = loaded.profile.clone();
        p.sim.detector = crate::profile::SimDetector {
            bias_u_px: 0.5,
            bias_v_px: -1.0,
            sigma_u_px: 0.2,
            sigma_v_px: 0.2,
            miss_rate: 0.25,
            ..Default::default()
        };
        let world = Arc::new(World::exact(&p));
        let mut cam = SimStrikeCamera::with_detector(
            &p,
            world,
            None,
            1,
            crate::sim::flight::FlightLog::shared(),
        )
        .unwrap();
        cam.world_bias_px = Some((0.5, -1.0));
        let launches = World::exact(&p).simulate_launches(1, 4).unwrap();
        let view = launches[0].camera.view().clone();
        let (mut du, mut dv, mut found, mut in_view) = (0.0, 0.0, 0, 0);
        for index in 0..view.config.frames {
            let truth = view.truth_at(index);
            let seen = cam.no_render_detection(&truth);
            match truth.centroid_px.filter(|_| truth.fully_in_view) {
                Some((u, v)) => {
                    in_view += 1;
                    if let Some(((x, h), _)) = seen {
                        let (su, sv) = cam.calib.world_to_pixel(x, h).unwrap();
                        du += su - u;
                        dv += sv - v;
                        found += 1;
                    }
                }
                None => assert!(seen.is_none(), "frame {index}"),
            }
        }
        let share = f64::from(found) / f64::from(in_view);
        assert!((0.6..0.9).contains(&share), "{found} of {in_view}");
        let n = f64::from(found);
        assert!(
            (du / n - 0.5).abs() < 0.1 && (dv / n + 1.0).abs() < 0.1,
            "{} {}",
            du / n,
            dv / n
        );
    }

    #[test]
    fn the_detector_finds_the_same_in_region_renders_as_in_full_frames() {
        let loaded = crate::profile::parse(crate::profile::EMBEDDED_DEFAULT, "t").unwrap();
        let p = loaded.profile.clone();
        let world = World::perturbed(&loaded, 3).unwrap();
        let launches = world.simulate_launches(2, 9).unwrap();
        for kind in [StrikeDetector::Adaptive, StrikeDetector::Fixed] {
            let strike = SimStrikeCamera::with_detector(
                &p,
                Arc::new(world.clone()),
                Some(kind),
                1,
                crate::sim::flight::FlightLog::shared(),
            )
            .unwrap();
            let cfg = strike.detector.clone().unwrap();
            let region = render_region(&cfg).unwrap();
            let band = cfg.roi.unwrap();
            // Less than the whole frame, or the test proves nothing.
            assert!(band.width < p.camera.width_px as i32 / 2, "{band:?}");
            for launch in &launches {
                let camera = &launch.camera;
                let mut full_det = Detector::new(cfg.clone()).unwrap();
                let mut region_det = Detector::new(cfg.clone()).unwrap();
                if kind == StrikeDetector::Adaptive {
                    let bg =
                        BackgroundModel::learn(&camera.empty_scene(BACKGROUND_FRAMES).unwrap())
                            .unwrap();
                    full_det.set_background(bg.clone()).unwrap();
                    region_det.set_background(bg).unwrap();
                }
                let calib = &strike.calib;
                let mut kept = Mat::default();
                let mut detected = 0;
                for index in 0..camera.view().config.frames {
                    let (full, t_full) = camera.render(index).unwrap();
                    let t_region = camera.render_region_into(index, region, &mut kept).unwrap();
                    assert_eq!(t_full, t_region);
                    let a = full_det.detect(&full, calib).unwrap();
                    let b = region_det.detect(&kept, calib).unwrap();
                    assert_eq!(found(&a), found(&b), "{kind:?} frame {index}");
                    detected += usize::from(a.detection.is_some());
                }
                assert!(detected >= 20, "{kind:?}: {detected} detections");
            }
        }
    }
}
