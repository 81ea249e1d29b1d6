//! The detector itself: the fixed-threshold path (report 2.8.2) and the
//! adaptive one (background, colour, noise threshold, the window that
//! follows the ball), sharing the labelling, shape tests and pick.

use super::adaptive::{self, AdaptiveConfig, BackgroundModel, ColourModel};
use super::follow::Follower;
use super::{
    thread_cpu_time_s, DetectOutcome, Detection, DetectorConfig, FrameStats, Preview, RectPx,
    RejectCounts,
};
use crate::vision::calib::Calibration;
use crate::vision::VisionError;
use opencv::core::{Mat, Scalar, CV_8UC3};
use opencv::prelude::*;
use std::time::Instant;

mod bookkeeping;
mod search;

/// The adaptive detector's state: background, colour, per-pixel
/// thresholds, the followed track, the fixed-in-place watch.
struct AdaptiveState {
    cfg: AdaptiveConfig,
    background: Option<BackgroundModel>,
    thresholds: Vec<f32>,
    colour: ColourModel,
    /// ĉ·B and ĉ·B + threshold per pixel, for the current colour.
    proj_base: Vec<f32>,
    limit: Vec<f32>,
    /// Frames in a row with nothing in them (the refresh runs every fourth).
    empty_frames: u32,
    follower: Follower,
    bootstrap: Vec<Mat>,
    /// Where a candidate has sat still, and for how many frames.
    still_at: Option<(f64, f64)>,
    still_frames: u32,
}

impl AdaptiveState {
    /// Thresholds and projection from the background now in place (into
    /// the existing buffers), the colour as configured, no track.
    fn start_on_background(&mut self) {
        let Some(bg) = self.background.as_ref() else {
            return;
        };
        adaptive::thresholds_into(bg, &self.cfg, &mut self.thresholds);
        self.colour = ColourModel::new(self.cfg.colour);
        adaptive::projection_into(
            bg,
            &self.thresholds,
            self.colour.direction_bgr,
            &mut self.proj_base,
            &mut self.limit,
        );
        self.follower.reset();
        self.bootstrap.clear();
        self.still_at = None;
        self.still_frames = 0;
    }
}

/// The detector with its reusable working images.
pub struct Detector {
    config: DetectorConfig,
    lower: Scalar,
    upper: Scalar,
    mask: Mat,
    labels: Mat,
    stats: Mat,
    centroids: Mat,
    last_roi: Option<RectPx>,
    frame_size: (i32, i32),
    adaptive: Option<AdaptiveState>,
}

/// The best candidate of one searched region.
struct Search {
    best: Option<(f64, Detection, [f32; 3])>,
    particles: u32,
    rejected: RejectCounts,
}

impl Detector {
    pub fn new(config: DetectorConfig) -> Result<Self, VisionError> {
        if config
            .lower_bgr
            .iter()
            .zip(config.upper_bgr.iter())
            .any(|(l, u)| l > u)
        {
            return Err(VisionError::Config {
                field: "threshold",
                message: format!(
                    "lower {:?} must not exceed upper {:?}",
                    config.lower_bgr, config.upper_bgr
                ),
            });
        }
        if !(config.min_area_px <= config.max_area_px && config.min_width_px <= config.max_width_px)
        {
            return Err(VisionError::Config {
                field: "size bounds",
                message: "minimum above maximum".into(),
            });
        }
        if let Some(a) = &config.adaptive {
            for (field, v) in [
                ("adaptive.k_sigma", a.k_sigma),
                ("adaptive.min_contrast", a.min_contrast),
                ("adaptive.refresh_alpha", a.refresh_alpha),
                ("adaptive.static_px", a.static_px),
                ("adaptive.max_colour_angle_deg", a.max_colour_angle_deg),
            ] {
                if !(v.is_finite() && v >= 0.0) {
                    return Err(VisionError::Config {
                        field,
                        message: format!("must be finite and not negative, got {v}"),
                    });
                }
            }
            if a.refresh_alpha > 1.0 {
                return Err(VisionError::Config {
                    field: "adaptive.refresh_alpha",
                    message: format!("must be at most 1, got {}", a.refresh_alpha),
                });
            }
        }
        let sc = |c: [u8; 3]| Scalar::new(f64::from(c[0]), f64::from(c[1]), f64::from(c[2]), 0.0);
        let adaptive = config.adaptive.clone().map(|cfg| AdaptiveState {
            colour: ColourModel::new(cfg.colour),
            cfg,
            background: None,
            thresholds: Vec::new(),
            proj_base: Vec::new(),
            limit: Vec::new(),
            empty_frames: 0,
            follower: Follower::default(),
            bootstrap: Vec::new(),
            still_at: None,
            still_frames: 0,
        });
        Ok(Self {
            lower: sc(config.lower_bgr),
            upper: sc(config.upper_bgr),
            config,
            mask: Mat::default(),
            labels: Mat::default(),
            stats: Mat::default(),
            centroids: Mat::default(),
            last_roi: None,
            frame_size: (0, 0),
            adaptive,
        })
    }

    pub fn config(&self) -> &DetectorConfig {
        &self.config
    }

    /// Give the adaptive detector its background (from `calibrate
    /// background`, or frames known to be empty). Resets the learnt colour
    /// and the followed track. An error on a fixed-threshold detector.
    pub fn set_background(&mut self, bg: BackgroundModel) -> Result<(), VisionError> {
        let a = Self::adaptive_state(&mut self.adaptive)?;
        a.background = Some(bg);
        a.start_on_background();
        Ok(())
    }

    /// Start again on `bg` as [`Detector::set_background`] does, reusing
    /// this detector's per-pixel buffers (no allocation once they are the
    /// frame's size): a detector kept from one launch to the next, whose
    /// background refreshes, colour and track from the last launch are
    /// all forgotten.
    pub fn restart_on(&mut self, bg: &BackgroundModel) -> Result<(), VisionError> {
        let a = Self::adaptive_state(&mut self.adaptive)?;
        match a.background.as_mut() {
            Some(mine) => mine.assign_from(bg),
            None => a.background = Some(bg.clone()),
        }
        a.start_on_background();
        a.empty_frames = 0;
        self.last_roi = None;
        Ok(())
    }

    fn adaptive_state(a: &mut Option<AdaptiveState>) -> Result<&mut AdaptiveState, VisionError> {
        a.as_mut().ok_or_else(|| VisionError::Config {
            field: "background",
            message: "the fixed-threshold detector has no background model".into(),
        })
    }

    /// Forget the background (and the colour and track learnt against it):
    /// the adaptive detector learns a new one from the next frames, as it
    /// did at the start. Nothing on a fixed-threshold detector.
    pub fn relearn_background(&mut self) {
        if let Some(a) = self.adaptive.as_mut() {
            a.background = None;
            a.thresholds.clear();
            a.proj_base.clear();
            a.limit.clear();
            a.colour = ColourModel::new(a.cfg.colour);
            a.follower.reset();
            a.bootstrap.clear();
            a.still_at = None;
            a.still_frames = 0;
            a.empty_frames = 0;
        }
    }

    /// The adaptive detector's typical threshold, grey levels: k·σ at the
    /// background's median noise, at least the least contrast.
    pub fn typical_threshold_grey(&self) -> Option<f32> {
        let a = self.adaptive.as_ref()?;
        let bg = a.background.as_ref()?;
        let n = bg.summary().noise_median;
        Some((a.cfg.k_sigma as f32 * n).max(a.cfg.min_contrast as f32))
    }

    /// Frames the adaptive detector still needs before it has a background
    /// (0 once it has one; `None` for the fixed detector).
    pub fn background_frames_missing(&self) -> Option<u32> {
        let a = self.adaptive.as_ref()?;
        Some(if a.background.is_some() {
            0
        } else {
            a.cfg
                .bootstrap_frames
                .max(3)
                .saturating_sub(a.bootstrap.len() as u32)
        })
    }

    /// The background in use (adaptive detector, once learnt).
    pub fn background(&self) -> Option<&BackgroundModel> {
        self.adaptive.as_ref().and_then(|a| a.background.as_ref())
    }

    /// The colour searched for (adaptive detector).
    pub fn colour(&self) -> Option<ColourModel> {
        self.adaptive.as_ref().map(|a| a.colour)
    }

    /// The region the last frame was searched in.
    pub fn last_roi(&self) -> Option<RectPx> {
        self.last_roi
    }

    /// Run the detector once on a blank frame of this size with one blob in
    /// it, so that the first real frame does not pay for first-use
    /// allocations inside OpenCV (the working images are then reused). The
    /// adaptive detector's state (background, colour, track) is untouched.
    pub fn warm_up(
        &mut self,
        width_px: i32,
        height_px: i32,
        calib: &Calibration,
    ) -> Result<(), VisionError> {
        if width_px <= 0 || height_px <= 0 {
            return Ok(());
        }
        let mut blank =
            Mat::new_rows_cols_with_default(height_px, width_px, CV_8UC3, Scalar::all(0.0))?;
        let roi = self
            .config
            .roi
            .and_then(|r| r.clip(width_px, height_px))
            .unwrap_or(RectPx {
                x: 0,
                y: 0,
                width: width_px,
                height: height_px,
            });
        let c = opencv::core::Point::new(roi.x + roi.width / 2, roi.y + roi.height / 2);
        opencv::imgproc::circle(
            &mut blank,
            c,
            3,
            Scalar::all(255.0),
            -1,
            opencv::imgproc::LINE_8,
            0,
        )?;
        let has_bg = self
            .background()
            .is_some_and(|b| b.size() == (width_px, height_px));
        if self.adaptive.is_none() || has_bg {
            self.search(&blank, roi, calib, false)?;
        }
        Ok(())
    }

    fn band(&self, w: i32, h: i32) -> Result<RectPx, VisionError> {
        let full = RectPx {
            x: 0,
            y: 0,
            width: w,
            height: h,
        };
        match self.config.roi {
            Some(r) => r.clip(w, h).ok_or_else(|| VisionError::Config {
                field: "roi",
                message: format!(
                    "the detector's region ({}×{} px at x {}, y {}) lies outside the {w}×{h} frame",
                    r.width, r.height, r.x, r.y
                ),
            }),
            None => Ok(full),
        }
    }

    /// Find the ball in one 8-bit BGR frame, searching the whole band. The
    /// adaptive detector learns from it (background refresh, colour) but
    /// does not follow the ball: use [`Detector::detect_frame`] for that.
    pub fn detect(
        &mut self,
        image: &Mat,
        calib: &Calibration,
    ) -> Result<DetectOutcome, VisionError> {
        self.detect_inner(image, None, calib)
    }

    /// Find the ball in frame `index` of a stream: as [`Detector::detect`],
    /// and the adaptive detector searches where the ball's image track says
    /// it will be (the band when it is not found there).
    pub fn detect_frame(
        &mut self,
        image: &Mat,
        index: u64,
        calib: &Calibration,
    ) -> Result<DetectOutcome, VisionError> {
        self.detect_inner(image, Some(index), calib)
    }

    fn detect_inner(
        &mut self,
        image: &Mat,
        index: Option<u64>,
        calib: &Calibration,
    ) -> Result<DetectOutcome, VisionError> {
        if image.typ() != CV_8UC3 {
            return Err(VisionError::BadFrame {
                index: index.unwrap_or(0),
                message: format!("expected 8-bit BGR (CV_8UC3), got type {}", image.typ()),
            });
        }
        let (w, h) = (image.cols(), image.rows());
        let band = self.band(w, h)?;
        self.frame_size = (w, h);
        let t0 = Instant::now();
        let cpu0 = thread_cpu_time_s();
        let timing = |t0: Instant, cpu0: f64| {
            (
                t0.elapsed().as_secs_f64() * 1e3,
                (thread_cpu_time_s() - cpu0) * 1e3,
            )
        };
        let Some(a) = self.adaptive.as_mut() else {
            let s = self.search(image, band, calib, true)?;
            let (processing_ms, processing_cpu_ms) = timing(t0, cpu0);
            return Ok(s.outcome(processing_ms, processing_cpu_ms, false, false));
        };
        // No background yet (or one of another size): learn one from the
        // stream's first frames.
        if let Some(b) = a.background.as_ref().filter(|b| b.size() != (w, h)) {
            let (bw, bh) = b.size();
            return Err(VisionError::BadFrame {
                index: index.unwrap_or(0),
                message: format!("the frame is {w}×{h} but the background is {bw}×{bh}"),
            });
        }
        if a.background.is_none() {
            if a.bootstrap
                .first()
                .is_some_and(|f| (f.cols(), f.rows()) != (w, h))
            {
                a.bootstrap.clear();
            }
            a.bootstrap.push(image.try_clone()?);
            if a.bootstrap.len() as u32 >= a.cfg.bootstrap_frames.max(3) {
                let frames = std::mem::take(&mut a.bootstrap);
                let bg = BackgroundModel::learn(&frames)?;
                self.set_background(bg)?;
            }
            self.last_roi = None;
            let (processing_ms, processing_cpu_ms) = timing(t0, cpu0);
            return Ok(DetectOutcome {
                detection: None,
                stats: FrameStats {
                    particles: 0,
                    rejected: RejectCounts::default(),
                    processing_ms,
                    processing_cpu_ms,
                    followed: false,
                    learning_background: true,
                },
            });
        }
        let d = self.config.expected_diameter_px;
        let window = match (index, a.cfg.follow) {
            (Some(i), true) => a.follower.window(i, d, band),
            _ => None,
        };
        let mut followed = false;
        let mut found = None;
        let mut first_try = None;
        if let Some(win) = window {
            let s = self.search(image, win, calib, true)?;
            if s.best.is_some() {
                followed = true;
                found = Some(s);
            } else {
                first_try = Some(s);
            }
        }
        let mut s = match found {
            Some(s) => s,
            None => {
                let mut s = self.search(image, band, calib, true)?;
                if let Some(f) = first_try {
                    s.particles += f.particles;
                    s.rejected.add(&f.rejected);
                }
                s
            }
        };
        self.after_search(image, index, &mut s)?;
        let (processing_ms, processing_cpu_ms) = timing(t0, cpu0);
        Ok(s.outcome(processing_ms, processing_cpu_ms, followed, false))
    }

    /// The last frame's thresholded region, downsampled so the whole frame
    /// fits `max_width` cells across (outside the region is empty).
    pub fn preview(&self, max_width: u32) -> Result<Preview, VisionError> {
        let (w, h) = self.frame_size;
        let Some(roi) = self.last_roi.filter(|_| w > 0 && h > 0) else {
            return Ok(Preview {
                width: 0,
                height: 0,
                cell_px: 1,
                bits: Vec::new(),
            });
        };
        let cell = ((w as u32).div_ceil(max_width.max(1))).max(1);
        let pw = (w as u32).div_ceil(cell);
        let ph = (h as u32).div_ceil(cell);
        let mut bits = vec![0u8; (pw * ph) as usize];
        for y in 0..self.mask.rows() {
            let row = self.mask.at_row::<u8>(y)?;
            let py = ((y + roi.y) as u32 / cell) as usize;
            for (x, &v) in row.iter().enumerate() {
                if v != 0 {
                    let px = ((x as i32 + roi.x) as u32 / cell) as usize;
                    if let Some(b) = bits.get_mut(py * pw as usize + px) {
                        *b = 1;
                    }
                }
            }
        }
        Ok(Preview {
            width: pw,
            height: ph,
            cell_px: cell,
            bits,
        })
    }
}

impl Search {
    fn outcome(
        self,
        processing_ms: f64,
        processing_cpu_ms: f64,
        followed: bool,
        learning_background: bool,
    ) -> DetectOutcome {
        DetectOutcome {
            detection: self.best.map(|(_, d, _)| d),
            stats: FrameStats {
                particles: self.particles,
                rejected: self.rejected,
                processing_ms,
                processing_cpu_ms,
                followed,
                learning_background,
            },
        }
    }
}
