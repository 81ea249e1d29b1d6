//! The console's camera on the simulated rig: the vision module's simulated
//! camera, paced by the rig's clock and shown the ball the rig launched, fed
//! through the vision module's worker (detector, tracker, fit); its results
//! become the Vision pane's updates.
//!
//! The rig worker's `LaunchRelay` tap shares two things with the camera: the
//! rig's time (so frame times are rig times) and the latest launch (so the
//! camera renders that ball). With no ball in flight the camera idles at a
//! few frames a second to keep an idle console cheap.

use super::rig::{TelemetryTap, Update};
use super::vision::{
    Bitmap, DetectorView, LaunchFit, PixelRect, TrackPoint, VisionControl, VisionStats,
    VisionUpdate,
};
use crate::model::ball::BallModel;
use crate::profile::Profile;
use crate::rig::{BallEvent, Sample, Telemetry};
use crate::sim::camera::{BallTruth, SimCamera, VerticalLaunch};
use crate::sim::world::World;
use crate::vision::calib::Calibration;
use crate::vision::detect::{AdaptiveConfig, Detector, DetectorConfig, RectPx};
use crate::vision::source::FrameSource;
use crate::vision::worker::{VisionWorker, WorkerMessage, WorkerOptions};
use crate::vision::{Frame, VisionError};
use crossbeam_channel::{RecvTimeoutError, Sender};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// A source of vision updates (the vision worker, adapted), started with the console.
pub trait VisionFeed: Send {
    /// Run until `stop` is set, sending updates on `out`. Runs on its own thread.
    fn run(self: Box<Self>, out: Sender<Update>, stop: Arc<AtomicBool>);
}

/// Frames per second while no ball is in flight: enough to show the camera
/// is alive; each rendered frame costs a few milliseconds of CPU, so an idle
/// console stays cheap.
pub const IDLE_FRAME_RATE_HZ: f64 = 2.0;
/// The camera keeps full rate this long after the ball lands.
const AFTER_LANDING_S: f64 = 0.5;

/// What the rig worker and the camera share.
#[derive(Default)]
pub struct Shared {
    rig_t_bits: AtomicU64,
    launch: Mutex<Option<VerticalLaunch>>,
}

impl Shared {
    pub fn rig_t_s(&self) -> f64 {
        f64::from_bits(self.rig_t_bits.load(Ordering::Relaxed))
    }
    fn set_rig_t_s(&self, t: f64) {
        self.rig_t_bits.store(t.to_bits(), Ordering::Relaxed);
    }
    /// Is a ball in the air (or just landed) at rig time `t_s`?
    pub fn active(&self, t_s: f64) -> bool {
        self.launch.lock().ok().is_some_and(|l| {
            l.as_ref().is_some_and(|l| {
                t_s >= l.t_launch_s - 0.1 && t_s <= l.landing_time_s() + AFTER_LANDING_S
            })
        })
    }
}

impl BallTruth for Shared {
    fn position_m(&self, t_s: f64) -> Option<(f64, f64)> {
        self.launch
            .lock()
            .ok()
            .and_then(|l| l.as_ref().and_then(|l| l.position_m(t_s)))
    }
}

/// The rig worker's tap that tells the camera the time and the launches.
pub struct LaunchRelay {
    shared: Arc<Shared>,
    /// The simulated world: its ball flies the launches the camera renders.
    world: Arc<World>,
}

impl LaunchRelay {
    pub fn new(shared: Arc<Shared>, world: Arc<World>) -> Self {
        Self { shared, world }
    }
}

impl TelemetryTap for LaunchRelay {
    fn samples(&mut self, samples: &[Sample]) {
        if let Some(s) = samples.last() {
            self.shared.set_rig_t_s(s.t_s);
        }
    }

    fn event(&mut self, t: &Telemetry) {
        if let Telemetry::Ball(BallEvent::Launched {
            t_s,
            speed_mps,
            tilt_from_vertical_rad,
            azimuth_rad,
        }) = t
        {
            let launch = self.world.launch_seen_by_camera(
                *t_s,
                *speed_mps,
                *tilt_from_vertical_rad,
                *azimuth_rad,
            );
            if let (Ok(l), Ok(mut slot)) = (launch, self.shared.launch.lock()) {
                *slot = Some(l);
            }
        }
    }
}

/// The simulated camera as a live source: frame `i` is taken when the rig's
/// clock passes its exposure, full rate while a ball flies, slow otherwise.
pub struct LiveSimCamera {
    camera: SimCamera,
    shared: Arc<Shared>,
    stop: Arc<AtomicBool>,
    period_s: f64,
    next_index: u64,
    dropped: u64,
}

impl LiveSimCamera {
    pub fn new(
        world: &World,
        shared: Arc<Shared>,
        stop: Arc<AtomicBool>,
        seed: u64,
    ) -> Result<Self, VisionError> {
        let truth: Arc<dyn BallTruth> = shared.clone();
        let camera = world.sim_camera(truth, u64::MAX, seed)?;
        Ok(Self {
            period_s: camera.view().period_s(),
            camera,
            shared,
            stop,
            next_index: 0,
            dropped: 0,
        })
    }
}

impl FrameSource for LiveSimCamera {
    fn next_frame(&mut self) -> Result<Option<Frame>, VisionError> {
        let idle_step = ((1.0 / IDLE_FRAME_RATE_HZ) / self.period_s)
            .round()
            .max(1.0) as u64;
        loop {
            if self.stop.load(Ordering::Relaxed) {
                return Ok(None);
            }
            let now = self.shared.rig_t_s();
            let first = self.camera.view().config.first_frame_s;
            // The newest frame whose exposure has ended.
            let half_exposure = 0.5 * self.camera.view().config.exposure_s;
            let newest = ((now - half_exposure - first) / self.period_s).floor();
            if newest < 0.0 {
                std::thread::sleep(Duration::from_millis(5));
                continue;
            }
            let newest = newest as u64;
            let active = self.shared.active(now);
            let want = if active {
                self.next_index
            } else {
                self.next_index.div_ceil(idle_step) * idle_step
            };
            if want > newest {
                let wait_s =
                    (want as f64 * self.period_s + first + half_exposure - now).clamp(0.0005, 0.25);
                std::thread::sleep(Duration::from_secs_f64(wait_s));
                continue;
            }
            // Fell behind: skip to the newest frame.
            let index = if active && newest > want {
                self.dropped += newest - want;
                newest
            } else {
                want.max(if active { newest } else { want })
            };
            let (image, t_s) = self.camera.render(index)?;
            self.next_index = index + 1;
            return Ok(Some(Frame { image, t_s, index }));
        }
    }

    fn nominal_period_s(&self) -> Option<f64> {
        Some(self.period_s)
    }

    fn describe(&self) -> String {
        format!("simulated camera ({})", self.camera.describe())
    }

    fn dropped_frames(&self) -> u64 {
        self.dropped
    }
}

/// The vision pipeline on the simulated camera, as the console's vision feed.
pub struct SimVisionFeed {
    worker: VisionWorker,
    source_name: String,
    camera_stop: Arc<AtomicBool>,
    launch_gap_s: f64,
}

impl SimVisionFeed {
    /// Build the pipeline for the profile's camera; `shared` comes from the
    /// rig worker's `LaunchRelay`.
    pub fn new(
        p: &Profile,
        world: &World,
        shared: Arc<Shared>,
        seed: u64,
    ) -> Result<Self, VisionError> {
        let camera_stop = Arc::new(AtomicBool::new(false));
        let source = LiveSimCamera::new(world, shared, camera_stop.clone(), seed)?;
        let source_name = source.describe();
        let calib = Calibration::from_profile(&p.camera)?;
        // The adaptive detector, as `vision` uses by default: it learns the
        // background from the first frames (and again on request), the
        // ball's colour from its first detections, and thresholds each pixel
        // at k times its own noise.
        let cfg = DetectorConfig::adaptive_for_rig(
            p,
            &calib,
            p.camera.width_px,
            p.camera.height_px,
            0.3,
            AdaptiveConfig::default(),
        )?;
        let detector = Detector::new(cfg)?;
        let opts = WorkerOptions {
            preview_width: 64,
            ..WorkerOptions::default()
        };
        let launch_gap_s = opts.launch_gap_s;
        let worker = VisionWorker::spawn_with(
            Box::new(source),
            detector,
            calib,
            BallModel::from_profile(p),
            opts,
        )?;
        Ok(Self {
            worker,
            source_name,
            camera_stop,
            launch_gap_s,
        })
    }
}

impl SimVisionFeed {
    /// The console's handle on the pipeline (re-learn the background).
    pub fn control(&self) -> VisionControl {
        VisionControl::new(self.worker.relearn_flag())
    }
}

impl VisionFeed for SimVisionFeed {
    fn run(self: Box<Self>, out: Sender<Update>, stop: Arc<AtomicBool>) {
        let _ = out.send(Update::Vision(VisionUpdate::Source(
            self.source_name.clone(),
        )));
        let mut adapter = FrameAdapter::new(self.launch_gap_s);
        loop {
            if stop.load(Ordering::Relaxed) {
                break;
            }
            match self
                .worker
                .receiver()
                .recv_timeout(Duration::from_millis(100))
            {
                Ok(WorkerMessage::Frame(f)) => {
                    for u in adapter.frame(&f, Instant::now()) {
                        if out.send(Update::Vision(u)).is_err() {
                            break;
                        }
                    }
                }
                Ok(WorkerMessage::Finished(_)) => break,
                Ok(WorkerMessage::Failed(e)) => {
                    let _ = out.send(Update::Vision(VisionUpdate::Error(e.to_string())));
                    break;
                }
                Err(RecvTimeoutError::Timeout) => {}
                Err(RecvTimeoutError::Disconnected) => break,
            }
        }
        self.camera_stop.store(true, Ordering::Relaxed);
        self.worker.join();
    }
}

/// Turns the vision worker's per-frame results into pane updates: every
/// detection and fit, statistics and the preview at most `ui_hz` times a second.
pub struct FrameAdapter {
    launch_gap_s: f64,
    last_detection_t_s: Option<f64>,
    last_frame_t_s: Option<f64>,
    fps: f64,
    frames: u64,
    last_ui: Option<Instant>,
    ui_period: Duration,
    last_fit: Option<LaunchFit>,
    last_detection: Option<((f64, f64), (f64, f64))>,
}

impl FrameAdapter {
    pub fn new(launch_gap_s: f64) -> Self {
        Self {
            launch_gap_s,
            last_detection_t_s: None,
            last_frame_t_s: None,
            fps: 0.0,
            frames: 0,
            last_ui: None,
            ui_period: Duration::from_millis(100),
            last_fit: None,
            last_detection: None,
        }
    }

    pub fn frame(
        &mut self,
        f: &crate::vision::worker::FrameResult,
        now: Instant,
    ) -> Vec<VisionUpdate> {
        let mut out = Vec::new();
        self.frames += 1;
        if let Some(t0) = self.last_frame_t_s {
            let dt = f.t_s - t0;
            if dt > 0.0 && dt.is_finite() {
                let inst = 1.0 / dt;
                self.fps = if self.fps == 0.0 {
                    inst
                } else {
                    0.8 * self.fps + 0.2 * inst
                };
            }
        }
        self.last_frame_t_s = Some(f.t_s);
        if let Some(d) = &f.detection {
            let new_track = self
                .last_detection_t_s
                .is_none_or(|t| f.t_s - t > self.launch_gap_s);
            if new_track {
                out.push(VisionUpdate::TrackReset);
                self.last_fit = None;
            }
            self.last_detection_t_s = Some(f.t_s);
            self.last_detection = Some(((d.x_px, d.y_px), (d.x_m, d.y_m)));
            out.push(VisionUpdate::Detection(TrackPoint {
                t_s: f.t_s,
                height_m: d.y_m,
            }));
        }
        if let Some(fit) = &f.fit {
            let view = LaunchFit {
                v0_mps: fit.v0_mps,
                v0_sigma_mps: fit.v0_sigma_mps,
                launch_t_s: fit.t_launch_s,
                points: fit.points_used,
            };
            if self.last_fit != Some(view) {
                self.last_fit = Some(view);
                out.push(VisionUpdate::Fit(view));
            }
        }
        let due = self
            .last_ui
            .is_none_or(|t| now.duration_since(t) >= self.ui_period);
        if due || f.detection.is_some() {
            self.last_ui = Some(now);
            out.push(VisionUpdate::Stats(VisionStats {
                frames: self.frames,
                frame_rate_hz: self.fps,
                processing_ms: f.stats.processing_ms,
                particles_seen: f.stats.particles,
                particles_rejected: f.stats.rejected.total(),
                last_detection_px: self.last_detection.map(|d| d.0),
                last_detection_m: self.last_detection.map(|d| d.1),
            }));
            if let Some(view) = detector_view(f) {
                out.push(VisionUpdate::Detector(view));
            }
            let p = &f.preview;
            if p.width > 0 && p.height > 0 {
                out.push(VisionUpdate::Preview(Bitmap {
                    width: p.width as usize,
                    height: p.height as usize,
                    bits: p.bits.iter().map(|b| *b != 0).collect(),
                }));
            }
        }
        out
    }
}

fn rect(r: RectPx) -> PixelRect {
    PixelRect {
        x: r.x,
        y: r.y,
        width: r.width,
        height: r.height,
    }
}

/// The adaptive detector's state in one frame's result (none for the fixed detector).
pub fn detector_view(f: &crate::vision::worker::FrameResult) -> Option<DetectorView> {
    let colour = f.colour?;
    let bg = f.background;
    Some(DetectorView {
        background_frames: bg.map(|b| b.frames),
        background_frames_missing: f.background_frames_missing.unwrap_or(0),
        noise_median: bg.map_or(0.0, |b| b.noise_median),
        noise_p99: bg.map_or(0.0, |b| b.noise_p99),
        background_max_level: bg.map_or(0.0, |b| b.max_level),
        threshold_grey: f.threshold_grey,
        colour_contrast_bgr: colour.contrast_bgr,
        colour_direction_bgr: colour.direction_bgr,
        colour_samples: colour.samples,
        colour_settled: colour.settled,
        roi_px: f.roi_px.map(rect),
        searched_px: f.searched_px.map(rect),
        preview_cell_px: f.preview.cell_px.max(1),
    })
}
