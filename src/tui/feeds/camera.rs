//! The console's vision feed: a camera's frames through the vision
//! module's worker (detector, tracker, fit), turned into the Vision pane's
//! updates. The simulated rig's camera feed is the world's
//! (`sim::console`); the console sees only the feed.

use super::rig::Update;
use super::vision::{
    Bitmap, DetectorView, LaunchFit, PixelRect, TrackPoint, VisionStats, VisionUpdate,
};
use crate::vision::detect::RectPx;
use crossbeam_channel::Sender;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// The vision pipeline over a frame source (the world's camera, a live
/// camera folder), as the console's vision feed.
pub struct WorkerFeed {
    worker: crate::vision::worker::VisionWorker,
    source_name: String,
    camera_stop: Arc<AtomicBool>,
    launch_gap_s: f64,
}

impl WorkerFeed {
    /// The profile's camera through the adaptive detector, as `vision`
    /// uses by default: it learns the background from the first frames
    /// (and again on request), the ball's colour from its first
    /// detections, and thresholds each pixel at k times its own noise.
    /// `camera_stop` stops the source.
    pub fn adaptive(
        p: &crate::profile::Profile,
        source: Box<dyn crate::vision::source::FrameSource + Send>,
        camera_stop: Arc<AtomicBool>,
    ) -> Result<Self, crate::vision::VisionError> {
        use crate::vision::detect::{AdaptiveConfig, Detector, DetectorConfig};
        let source_name = source.describe();
        let calib = crate::vision::calib::Calibration::from_profile(&p.camera)?;
        let cfg = DetectorConfig::adaptive_for_rig(
            p,
            &calib,
            p.camera.width_px,
            p.camera.height_px,
            0.3,
            AdaptiveConfig::default(),
        )?;
        let detector = Detector::new(cfg)?;
        let opts = crate::vision::worker::WorkerOptions {
            preview_width: 64,
            ..crate::vision::worker::WorkerOptions::for_camera(&p.camera)
        };
        let launch_gap_s = opts.launch_gap_s;
        let worker = crate::vision::worker::VisionWorker::spawn_with(
            source,
            detector,
            calib,
            crate::model::ball::BallModel::from_profile(p),
            opts,
        )?;
        Ok(Self {
            worker,
            source_name,
            camera_stop,
            launch_gap_s,
        })
    }

    /// A live camera folder (`--camera-dir`, a rig that is not simulated):
    /// its new frames, stamped at arrival less the camera's latency, the
    /// folder held to `camera.folder_keep_frames` of the frames taken.
    pub fn live_folder(
        p: &crate::profile::Profile,
        dir: &std::path::Path,
    ) -> Result<Self, crate::vision::VisionError> {
        let stop = Arc::new(AtomicBool::new(false));
        let source = crate::strike::live_camera::LiveFolderSource::open(
            dir,
            p.camera.latency_s,
            stop.clone(),
        )?
        .keeping(p.camera.folder_keep_frames as usize)
        .checking(crate::vision::frame_file::FrameRule::for_camera(&p.camera));
        Self::adaptive(p, Box::new(source), stop)
    }

    /// A webcam (`--device /dev/videoN`, a rig that is not simulated),
    /// held in turn with the strikes and the calibration steps (`turn`: a
    /// V4L2 camera streams to one reader at a time): the pane's frames
    /// pause while one of them has the camera. Its frames are stamped as
    /// the CLI's webcam source stamps them.
    pub fn live_device(
        p: &crate::profile::Profile,
        device: &str,
        turn: super::turn::CameraTurn,
    ) -> Result<Self, crate::vision::VisionError> {
        use crate::vision::camera::CameraRequest;
        use crate::vision::source::CameraSource;
        // A device that cannot be opened at all says so now, not as the
        // pane's first frame.
        crate::vision::camera::camera_node(device).ok_or_else(|| {
            crate::vision::VisionError::CameraNotFound {
                device: device.into(),
            }
        })?;
        let stop = Arc::new(AtomicBool::new(false));
        let req = CameraRequest::from_profile(&p.camera);
        let dev = device.to_string();
        let source = super::turn::TurnTakingSource::new(
            crate::strike::live_camera::LiveInput::Device(device.into()).describe(),
            turn,
            stop.clone(),
            move || {
                let s = CameraSource::open(&dev, req.clone())?;
                let epoch_s = s.epoch_monotonic_s();
                Ok((
                    Box::new(s) as Box<dyn crate::vision::source::FrameSource + Send>,
                    epoch_s,
                ))
            },
        );
        Self::adaptive(p, Box::new(source), stop)
    }

    /// The console's handle on the pipeline (re-learn the background).
    pub fn control(&self) -> super::vision::VisionControl {
        super::vision::VisionControl::new(self.worker.relearn_flag())
    }
}

impl VisionFeed for WorkerFeed {
    fn run(self: Box<Self>, out: Sender<Update>, stop: Arc<AtomicBool>) {
        use crate::vision::worker::WorkerMessage;
        use crossbeam_channel::RecvTimeoutError;
        use std::sync::atomic::Ordering;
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

/// A source of vision updates (the vision worker, adapted), started with the console.
pub trait VisionFeed: Send {
    /// Run until `stop` is set, sending updates on `out`. Runs on its own thread.
    fn run(self: Box<Self>, out: Sender<Update>, stop: Arc<AtomicBool>);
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

#[cfg(test)]
mod tests {
    use super::*;

    /// A webcam given with `--device` feeds the Vision pane through the
    /// same pipeline as a live folder: it names the camera, and a camera
    /// that is not there says so on the pane (no webcam on the test host;
    /// the turn-taking with strikes and steps is `turn`'s tests).
    #[test]
    fn a_webcam_feeds_the_vision_pane_and_a_missing_one_says_so() {
        let loaded = crate::profile::parse(crate::profile::EMBEDDED_DEFAULT, "<embedded>").unwrap();
        let p = loaded.profile;
        assert!(matches!(
            WorkerFeed::live_device(&p, "not-a-camera", Default::default()),
            Err(crate::vision::VisionError::CameraNotFound { .. })
        ));
        let turn = super::super::turn::CameraTurn::default();
        let feed = WorkerFeed::live_device(&p, "/dev/video97", turn.clone()).unwrap();
        let (tx, rx) = crossbeam_channel::unbounded();
        let stop = Arc::new(AtomicBool::new(false));
        let st = stop.clone();
        let runner = std::thread::spawn(move || Box::new(feed).run(tx, st));
        let mut source = None;
        let mut error = None;
        let until = Instant::now() + Duration::from_secs(20);
        while Instant::now() < until && error.is_none() {
            if let Ok(Update::Vision(u)) = rx.recv_timeout(Duration::from_millis(100)) {
                match u {
                    VisionUpdate::Source(s) => source = Some(s),
                    VisionUpdate::Error(e) => error = Some(e),
                    _ => {}
                }
            }
        }
        stop.store(true, std::sync::atomic::Ordering::Relaxed);
        runner.join().unwrap();
        assert_eq!(source.as_deref(), Some("camera /dev/video97"));
        let error = error.expect("no error for a missing camera");
        assert!(error.contains("/dev/video97"), "{error}");
        // It let the camera go: a turn is not kept waiting.
        assert!(!turn.feed_open());
    }

    /// A live camera folder as the console's vision feed: it names the
    /// folder, takes the frames written into it after it opened, and stops
    /// when asked.
    #[test]
    fn a_live_folder_feeds_the_vision_pane() {
        let loaded = crate::profile::parse(crate::profile::EMBEDDED_DEFAULT, "<embedded>").unwrap();
        let p = loaded.profile;
        let dir = tempfile::tempdir().unwrap();
        let feed = WorkerFeed::live_folder(&p, dir.path()).unwrap();
        let (tx, rx) = crossbeam_channel::unbounded();
        let stop = Arc::new(AtomicBool::new(false));
        let st = stop.clone();
        let runner = std::thread::spawn(move || Box::new(feed).run(tx, st));
        let img = opencv::core::Mat::new_rows_cols_with_default(
            p.camera.height_px as i32,
            p.camera.width_px as i32,
            opencv::core::CV_8UC3,
            opencv::core::Scalar::all(10.0),
        )
        .unwrap();
        // Written then renamed into place, as a camera writer does: a frame
        // read while it is still being written is a lost frame, and the
        // pane needs all five.
        for i in 0..5 {
            let tmp = dir.path().join(format!(".f{i:07}.ppm.part.ppm"));
            crate::vision::image_io::write(&tmp, &img).unwrap();
            std::fs::rename(&tmp, dir.path().join(format!("f{i:07}.ppm"))).unwrap();
        }
        let mut source = None;
        let mut stats = false;
        let until = Instant::now() + Duration::from_secs(20);
        while Instant::now() < until && !(source.is_some() && stats) {
            if let Ok(Update::Vision(u)) = rx.recv_timeout(Duration::from_millis(100)) {
                match u {
                    VisionUpdate::Source(s) => source = Some(s),
                    VisionUpdate::Stats(_) | VisionUpdate::Preview(_) => stats = true,
                    _ => {}
                }
            }
        }
        stop.store(true, std::sync::atomic::Ordering::Relaxed);
        runner.join().unwrap();
        let source = source.expect("the feed names its source");
        assert!(source.contains("live folder"), "{source}");
        assert!(stats, "no frame reached the pane");
    }
}
