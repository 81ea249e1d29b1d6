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
