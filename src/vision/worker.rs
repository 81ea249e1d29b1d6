//! The vision pipeline on its own thread, for the console and the CLI: frames
//! from a source → detector → tracker (drag-model fit) → optional frame
//! saver, one result per frame on a crossbeam channel (detection, stats, a
//! small thresholded preview bitmap, the current fit), stoppable at any time.

use super::calib::Calibration;
use super::camera::{CameraGrant, StampSource};
use super::detect::{
    BackgroundSummary, ColourModel, Detection, Detector, FrameStats, Preview, RectPx,
};
use super::observe::FrameObserver;
use super::saver::{FrameSaver, SaverStats};
use super::source::FrameSource;
use super::track::{FitOptions, LaunchFit, TimestampModel, Tracker};
use super::VisionError;
use crate::model::ball::BallModel;
use crossbeam_channel::{bounded, Receiver, SendTimeoutError, Sender};
use opencv::prelude::*;
use serde::Serialize;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

/// Worker settings.
#[derive(Debug, Clone)]
pub struct WorkerOptions {
    /// Preview width in cells (the frame is downsampled to fit).
    pub preview_width: u32,
    /// Results queued for the consumer before the worker waits.
    pub channel_capacity: usize,
    /// Save frames with the ball into this folder, queueing at most `save_queue` frames.
    pub save_frames: Option<PathBuf>,
    pub save_queue: usize,
    pub fit: FitOptions,
    /// Seconds without the ball that separate two launches.
    pub launch_gap_s: f64,
    /// The camera's rolling-shutter readout (the profile's
    /// `camera.readout_s`), s: each detection's time is its frame's plus its
    /// row's delay. 0: a global shutter.
    pub readout_s: f64,
}

impl WorkerOptions {
    /// The options for the camera the profile describes (its readout).
    pub fn for_camera(camera: &crate::profile::Camera) -> Self {
        Self {
            readout_s: camera.readout_s,
            ..Self::default()
        }
    }
}

impl Default for WorkerOptions {
    fn default() -> Self {
        Self {
            preview_width: 80,
            channel_capacity: 64,
            save_frames: None,
            save_queue: 16,
            fit: FitOptions::default(),
            launch_gap_s: 0.8,
            readout_s: 0.0,
        }
    }
}

/// The result of one frame.
#[derive(Debug, Clone, Serialize)]
pub struct FrameResult {
    pub index: u64,
    pub t_s: f64,
    pub detection: Option<Detection>,
    /// The rolling shutter's delay at the detection's row, s (0 without one).
    pub row_delay_s: f64,
    pub stats: FrameStats,
    pub preview: Preview,
    /// The fit of the launch being tracked, once it has enough points.
    pub fit: Option<LaunchFit>,
    /// The region the detector searched last in this frame (the window
    /// that follows the ball, the box the band's coarse pass found, or the band).
    pub searched_px: Option<RectPx>,
    /// The adaptive detector's colour and background (for a display).
    pub colour: Option<ColourModel>,
    pub background: Option<BackgroundSummary>,
    /// The adaptive detector's typical threshold, grey levels.
    pub threshold_grey: Option<f32>,
    /// Frames still needed to learn the background (adaptive detector).
    pub background_frames_missing: Option<u32>,
    /// The band the detector searches (its configured region of interest).
    pub roi_px: Option<RectPx>,
    /// A webcam's source of this frame's time (driver stamp, or arrival
    /// minus the calibrated latency); `None` for recordings.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub stamps: Option<StampSource>,
}

/// Why a track has no fit: the tracker's error as its message, so that the
/// summary can be cloned and sent between threads.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, thiserror::Error)]
#[serde(transparent)]
#[error("{message}")]
pub struct TrackFitError {
    pub message: String,
}

impl From<VisionError> for TrackFitError {
    fn from(e: VisionError) -> Self {
        TrackFitError {
            message: e.to_string(),
        }
    }
}

/// What the worker did, sent once at the end.
#[derive(Debug, Clone, Serialize)]
pub struct WorkerSummary {
    pub frames: u64,
    pub detections: u64,
    /// One per launch (track) seen: the fit, or why it failed.
    pub fits: Vec<Result<LaunchFit, TrackFitError>>,
    pub clock: Option<TimestampModel>,
    pub saver: Option<SaverStats>,
    /// Frames the source itself skipped (a camera outrunning the pipeline).
    pub source_dropped: u64,
    /// The worker was stopped before the source ended.
    pub stopped: bool,
    /// A webcam's granted settings at the end, with where its frames' times
    /// came from; `None` for recordings.
    pub camera: Option<CameraGrant>,
}

/// Messages from the worker.
#[derive(Debug)]
pub enum WorkerMessage {
    Frame(Box<FrameResult>),
    Finished(Box<WorkerSummary>),
    Failed(VisionError),
}

/// A running pipeline.
pub struct VisionWorker {
    rx: Receiver<WorkerMessage>,
    stop: Arc<AtomicBool>,
    relearn: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

fn send(tx: &Sender<WorkerMessage>, stop: &AtomicBool, mut msg: WorkerMessage) -> bool {
    loop {
        match tx.send_timeout(msg, Duration::from_millis(50)) {
            Ok(()) => return true,
            Err(SendTimeoutError::Timeout(m)) => {
                if stop.load(Ordering::Relaxed) {
                    return false;
                }
                msg = m;
            }
            Err(SendTimeoutError::Disconnected(_)) => return false,
        }
    }
}

impl VisionWorker {
    /// Start the pipeline on its own thread with the default options.
    pub fn spawn(
        source: Box<dyn FrameSource>,
        detector: Detector,
        calibration: Calibration,
        model: BallModel,
    ) -> Result<Self, VisionError> {
        Self::spawn_with(
            source,
            detector,
            calibration,
            model,
            WorkerOptions::default(),
        )
    }

    /// Start the pipeline on its own thread.
    pub fn spawn_with(
        source: Box<dyn FrameSource>,
        detector: Detector,
        calibration: Calibration,
        model: BallModel,
        opts: WorkerOptions,
    ) -> Result<Self, VisionError> {
        let saver = match &opts.save_frames {
            Some(dir) => Some(FrameSaver::spawn(dir, opts.save_queue)?),
            None => None,
        };
        let (tx, rx) = bounded(opts.channel_capacity.max(1));
        let stop = Arc::new(AtomicBool::new(false));
        let st = Arc::clone(&stop);
        let relearn = Arc::new(AtomicBool::new(false));
        let rl = Arc::clone(&relearn);
        let thread = std::thread::Builder::new()
            .name("vision-worker".into())
            .spawn(move || {
                run(
                    source,
                    detector,
                    calibration,
                    model,
                    opts,
                    saver,
                    tx,
                    [st, rl],
                )
            })
            .map_err(|e| VisionError::Config {
                field: "worker",
                message: format!("cannot start the worker thread: {e}"),
            })?;
        Ok(Self {
            rx,
            stop,
            relearn,
            thread: Some(thread),
        })
    }

    /// Per-frame results, then one `Finished` (or `Failed`).
    pub fn receiver(&self) -> &Receiver<WorkerMessage> {
        &self.rx
    }

    /// The flag that asks the worker to re-learn the detector's background
    /// before its next frame (set it from any thread).
    pub fn relearn_flag(&self) -> Arc<AtomicBool> {
        Arc::clone(&self.relearn)
    }

    /// Ask the worker to stop after the current frame.
    pub fn stop(&self) {
        self.stop.store(true, Ordering::Relaxed);
    }

    /// Consume every message until the source ends: all per-frame results
    /// and the summary, or the first error.
    pub fn run_to_end(self) -> Result<(Vec<FrameResult>, WorkerSummary), VisionError> {
        self.run_to_end_with(&mut |_| {})
    }

    /// [`VisionWorker::run_to_end`], handing each frame's result to
    /// `on_frame` as it arrives (to log a camera's run while it goes).
    pub fn run_to_end_with(
        self,
        on_frame: &mut dyn FnMut(&FrameResult),
    ) -> Result<(Vec<FrameResult>, WorkerSummary), VisionError> {
        let mut frames = Vec::new();
        loop {
            match self.rx.recv() {
                Ok(WorkerMessage::Frame(f)) => {
                    on_frame(&f);
                    frames.push(*f);
                }
                Ok(WorkerMessage::Finished(s)) => return Ok((frames, *s)),
                Ok(WorkerMessage::Failed(e)) => return Err(e),
                Err(_) => {
                    return Err(VisionError::Config {
                        field: "worker",
                        message: "the worker ended without a summary".into(),
                    })
                }
            }
        }
    }

    /// Stop and wait for the thread.
    pub fn join(mut self) {
        self.stop();
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for VisionWorker {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

#[allow(clippy::too_many_arguments)]
fn run(
    mut source: Box<dyn FrameSource>,
    detector: Detector,
    calibration: Calibration,
    model: BallModel,
    opts: WorkerOptions,
    mut saver: Option<FrameSaver>,
    tx: Sender<WorkerMessage>,
    [stop, relearn]: [Arc<AtomicBool>; 2],
) {
    let mut tracker = Tracker::new(model, opts.fit).with_gap_s(opts.launch_gap_s);
    let mut frames = 0u64;
    let mut detections = 0u64;
    let mut fit: Option<LaunchFit> = None;
    let mut stopped = false;
    let mut observer = FrameObserver::new(detector, calibration, opts.readout_s).following();
    loop {
        if stop.load(Ordering::Relaxed) {
            stopped = true;
            break;
        }
        let mut frame = match source.next_frame() {
            Ok(Some(f)) => f,
            Ok(None) => break,
            Err(e) => {
                let _ = send(&tx, &stop, WorkerMessage::Failed(e));
                return;
            }
        };
        frames += 1;
        if relearn.swap(false, Ordering::Relaxed) {
            observer.detector_mut().relearn_background();
        }
        if frames == 1 {
            // First-use allocations happen here, not in the first timed frame.
            let _ = observer.warm_up(frame.image.cols(), frame.image.rows());
        }
        tracker.observe_frame(frame.index, frame.t_s);
        let seen = match observer.observe(&frame.image, frame.index, frame.t_s) {
            Ok(o) => o,
            Err(e) => {
                // Name the frame (and its file, for a folder) the detector refused.
                let label = source.frame_label(frame.index);
                let e = match (e, label) {
                    (VisionError::BadFrame { message, .. }, Some(label)) => VisionError::BadFrame {
                        index: frame.index,
                        message: format!("{label}: {message}"),
                    },
                    (VisionError::BadFrame { message, .. }, None) => VisionError::BadFrame {
                        index: frame.index,
                        message,
                    },
                    (e @ VisionError::Config { .. }, Some(label)) => VisionError::BadFrame {
                        index: frame.index,
                        message: format!("{label}: {e}"),
                    },
                    (e, _) => e,
                };
                let _ = send(&tx, &stop, WorkerMessage::Failed(e));
                return;
            }
        };
        let (outcome, row_delay_s) = (seen.outcome, seen.observation.row_delay_s);
        let detector = observer.detector();
        if let Some(d) = &outcome.detection {
            detections += 1;
            let new_track = tracker
                .tracks()
                .last()
                .and_then(|t| t.last())
                .is_none_or(|l| frame.t_s - l.t_s > opts.launch_gap_s);
            if new_track {
                fit = None;
            }
            tracker.add_detection(frame.index, frame.t_s, row_delay_s, d.y_m);
            if let Some(Ok(f)) = tracker.fit_current() {
                fit = Some(f);
            }
            if let Some(s) = saver.as_mut() {
                // The frame is not needed after this: hand it over uncopied.
                s.offer_owned(frame.index, std::mem::take(&mut frame.image), d);
            }
        }
        let preview = detector.preview(opts.preview_width).unwrap_or(Preview {
            width: 0,
            height: 0,
            cell_px: 1,
            bits: Vec::new(),
        });
        let result = FrameResult {
            index: frame.index,
            t_s: frame.t_s,
            detection: outcome.detection,
            row_delay_s,
            stats: outcome.stats,
            preview,
            fit: fit.clone(),
            searched_px: detector.last_roi(),
            colour: detector.colour(),
            background: detector.background().map(|b| b.summary()),
            threshold_grey: detector.typical_threshold_grey(),
            background_frames_missing: detector.background_frames_missing(),
            roi_px: detector.config().roi,
            stamps: source.stamp_source(),
        };
        if !send(&tx, &stop, WorkerMessage::Frame(Box::new(result))) {
            stopped = true;
            break;
        }
    }
    let summary = WorkerSummary {
        frames,
        detections,
        fits: tracker
            .fit_all()
            .into_iter()
            .map(|r| r.map_err(TrackFitError::from))
            .collect(),
        clock: tracker.clock(),
        saver: saver.map(FrameSaver::finish),
        source_dropped: source.dropped_frames(),
        stopped,
        camera: source.camera_grant(),
    };
    let _ = send(&tx, &stop, WorkerMessage::Finished(Box::new(summary)));
}
