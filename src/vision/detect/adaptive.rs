//! The adaptive detector's models: a background learnt from frames without a
//! ball (per-pixel median and robust noise), the ball's colour as a direction
//! in BGR contrast space (given, or learnt from the first confident
//! detections), and the per-pixel threshold those two set.
//!
//! A pixel's evidence for the ball is its contrast against the background
//! projected on the ball's colour direction, s = ĉ·(I − B): a matched filter
//! in colour, so a green ball whose red channel never passes a fixed level
//! still stands out, and a static speck or glint (in B) gives nothing. A
//! pixel belongs to the mask when s exceeds `k_sigma` times its own measured
//! noise (never less than the frame's median noise) and `min_contrast`.

use super::super::VisionError;
use crate::profile::BallColor;
use opencv::core::{Mat, CV_8UC3};
use opencv::prelude::*;
use serde::Serialize;

/// Settings of the adaptive detector.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AdaptiveConfig {
    /// The ball's colour when known; `None`: start from white (any ball is
    /// brighter than a black background in every channel) and learn it.
    pub colour: Option<BallColor>,
    /// Threshold in units of each pixel's measured noise.
    pub k_sigma: f64,
    /// Least projected contrast a mask pixel needs, grey levels.
    pub min_contrast: f64,
    /// Detections averaged into the learnt colour.
    pub learn_colour_after: u32,
    /// Once the colour is known, a candidate whose mean contrast points more
    /// than this many degrees away from it is not the ball.
    pub max_colour_angle_deg: f64,
    /// Weight of a frame with nothing in it in the background's running
    /// mean (0 = never refresh).
    pub refresh_alpha: f64,
    /// A candidate that has not moved by more than `static_px` for this many
    /// frames is something fixed (a glint, a speck that arrived after the
    /// background was learnt): rejected and taken into the background.
    pub static_frames: u32,
    pub static_px: f64,
    /// Search where the ball's image track says it will be, after three
    /// detections in a row; the whole band when that misses.
    pub follow: bool,
    /// Frames learnt into the background from the stream itself when none
    /// was given (per-pixel median: a passing ball does not stick).
    pub bootstrap_frames: u32,
}

impl Default for AdaptiveConfig {
    fn default() -> Self {
        Self {
            colour: None,
            k_sigma: 5.0,
            min_contrast: 8.0,
            learn_colour_after: 5,
            max_colour_angle_deg: 35.0,
            refresh_alpha: 1.0 / 64.0,
            static_frames: 20,
            static_px: 0.75,
            follow: true,
            bootstrap_frames: 9,
        }
    }
}

/// The expected contrast direction of a ball of this colour, unit length
/// (B, G, R).
pub fn colour_direction(c: Option<BallColor>) -> [f32; 3] {
    let v = match c {
        None | Some(BallColor::White) => [1.0, 1.0, 1.0],
        Some(BallColor::Orange) => [0.15, 0.5, 1.0],
        Some(BallColor::Green) => [0.8, 1.0, 0.8],
    };
    normalise(v).unwrap_or([0.577, 0.577, 0.577])
}

pub(crate) fn normalise(v: [f32; 3]) -> Option<[f32; 3]> {
    let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    (n.is_finite() && n > 1e-6).then(|| v.map(|c| c / n))
}

/// What a background was learnt from, and its noise.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct BackgroundSummary {
    pub width_px: u32,
    pub height_px: u32,
    pub frames: u32,
    /// Median over pixels of each pixel's noise, grey levels.
    pub noise_median: f32,
    /// 99th percentile of the pixels' noise.
    pub noise_p99: f32,
    /// Brightest background pixel (largest channel), grey levels.
    pub max_level: f32,
}

/// A background: per-pixel BGR level and noise (standard deviation, grey
/// levels, the mean over channels).
#[derive(Debug, Clone)]
pub struct BackgroundModel {
    width: usize,
    height: usize,
    /// BGR, row-major.
    pub(crate) mean: Vec<f32>,
    pub(crate) noise: Vec<f32>,
    summary: BackgroundSummary,
}

fn frame_bytes(m: &Mat) -> Result<&[u8], VisionError> {
    if m.typ() != CV_8UC3 {
        return Err(VisionError::BadFrame {
            index: 0,
            message: format!("expected 8-bit BGR (CV_8UC3), got type {}", m.typ()),
        });
    }
    if !m.is_continuous() {
        return Err(VisionError::BadFrame {
            index: 0,
            message: "frame is not one continuous block".into(),
        });
    }
    Ok(m.data_bytes()?)
}

impl BackgroundModel {
    /// Learn from frames without a ball: per-pixel median of each channel,
    /// noise from the median absolute deviation (×1.4826), at least 0.5 grey
    /// levels (8-bit quantisation). At most 31 frames are used (evenly
    /// spread); at least 3 are needed.
    pub fn learn(frames: &[Mat]) -> Result<Self, VisionError> {
        if frames.len() < 3 {
            return Err(VisionError::Config {
                field: "background",
                message: format!("needs at least 3 frames, got {}", frames.len()),
            });
        }
        let (w, h) = (frames[0].cols(), frames[0].rows());
        if w <= 0 || h <= 0 {
            return Err(VisionError::BadFrame {
                index: 0,
                message: format!("{w}×{h} is not a picture"),
            });
        }
        let step = frames.len().div_ceil(31);
        let used: Vec<&Mat> = frames.iter().step_by(step).collect();
        let mut data = Vec::with_capacity(used.len());
        for (i, f) in used.iter().enumerate() {
            if f.cols() != w || f.rows() != h {
                return Err(VisionError::BadFrame {
                    index: (i * step) as u64,
                    message: format!(
                        "{}×{} frame among {w}×{h} background frames",
                        f.cols(),
                        f.rows()
                    ),
                });
            }
            data.push(frame_bytes(f)?);
        }
        let n = (w as usize) * (h as usize);
        let mut mean = vec![0f32; n * 3];
        let mut noise = vec![0f32; n];
        let mut vals = vec![0u8; data.len()];
        let mut dev = vec![0f32; data.len()];
        let mid = data.len() / 2;
        for (p, nz) in noise.iter_mut().enumerate() {
            let mut s = 0f32;
            for c in 0..3 {
                let i = p * 3 + c;
                for (v, d) in vals.iter_mut().zip(&data) {
                    *v = d[i];
                }
                vals.sort_unstable();
                let med = f32::from(vals[mid]);
                for (d, v) in dev.iter_mut().zip(&vals) {
                    *d = (f32::from(*v) - med).abs();
                }
                dev.sort_unstable_by(|a, b| a.total_cmp(b));
                mean[i] = med;
                s += 1.4826 * dev[mid];
            }
            *nz = (s / 3.0).max(0.5);
        }
        Ok(Self::from_parts(
            w as usize,
            h as usize,
            mean,
            noise,
            used.len() as u32,
        ))
    }

    fn from_parts(
        width: usize,
        height: usize,
        mean: Vec<f32>,
        noise: Vec<f32>,
        frames: u32,
    ) -> Self {
        let mut sorted = noise.clone();
        sorted.sort_unstable_by(|a, b| a.total_cmp(b));
        let q = |p: f64| {
            sorted[((p * (sorted.len() - 1) as f64).round() as usize).min(sorted.len() - 1)]
        };
        let max_level = mean.iter().copied().fold(0f32, f32::max);
        let summary = BackgroundSummary {
            width_px: width as u32,
            height_px: height as u32,
            frames,
            noise_median: q(0.5),
            noise_p99: q(0.99),
            max_level,
        };
        Self {
            width,
            height,
            mean,
            noise,
            summary,
        }
    }

    pub fn summary(&self) -> BackgroundSummary {
        self.summary
    }

    /// Become a copy of `other`, reusing this model's buffers (the derived
    /// `clone_from` would allocate anew).
    pub(crate) fn assign_from(&mut self, other: &Self) {
        self.width = other.width;
        self.height = other.height;
        self.mean.clone_from(&other.mean);
        self.noise.clone_from(&other.noise);
        self.summary = other.summary;
    }

    pub fn size(&self) -> (i32, i32) {
        (self.width as i32, self.height as i32)
    }

    /// The background level as an 8-bit BGR image (for saving or showing).
    pub fn mean_image(&self) -> Result<Mat, VisionError> {
        let bytes: Vec<u8> = self
            .mean
            .iter()
            .map(|v| v.round().clamp(0.0, 255.0) as u8)
            .collect();
        let m = Mat::from_slice(&bytes)?;
        Ok(m.reshape(3, self.height as i32)?.try_clone()?)
    }

    /// Each pixel's noise, grey levels, row-major.
    pub fn noise(&self) -> &[f32] {
        &self.noise
    }

    /// Rebuild from a saved level image and noise (row-major, one per pixel).
    pub fn from_saved(mean_bgr: &Mat, noise: Vec<f32>, frames: u32) -> Result<Self, VisionError> {
        let bytes = frame_bytes(mean_bgr)?;
        let (w, h) = (mean_bgr.cols() as usize, mean_bgr.rows() as usize);
        if noise.len() != w * h || w == 0 || h == 0 {
            return Err(VisionError::Config {
                field: "background",
                message: format!("{} noise values for a {w}×{h} image", noise.len()),
            });
        }
        if noise.iter().any(|v| !(v.is_finite() && *v >= 0.0)) {
            return Err(VisionError::Config {
                field: "background",
                message: "noise values must be finite and non-negative".into(),
            });
        }
        let mean = bytes.iter().map(|&b| f32::from(b)).collect();
        let noise = noise.into_iter().map(|v| v.max(0.5)).collect();
        Ok(Self::from_parts(w, h, mean, noise, frames))
    }

    /// Blend the pixels of `rect` (frame coordinates, inside the model) of
    /// `frame` into the level with weight `alpha`.
    pub(crate) fn refresh(
        &mut self,
        frame: &[u8],
        x0: usize,
        y0: usize,
        w: usize,
        h: usize,
        alpha: f32,
    ) {
        let stride = self.width * 3;
        for y in y0..(y0 + h).min(self.height) {
            let a = y * stride + x0 * 3;
            let b = y * stride + ((x0 + w).min(self.width)) * 3;
            for (m, &f) in self.mean[a..b].iter_mut().zip(&frame[a..b]) {
                *m += alpha * (f32::from(f) - *m);
            }
        }
    }
}

/// The colour the detector searches for, and how it learns it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ColourModel {
    /// Unit contrast direction, B, G, R.
    pub direction_bgr: [f32; 3],
    /// Mean contrast of the learnt detections, grey levels (zero until learnt).
    pub contrast_bgr: [f32; 3],
    /// Detections averaged so far.
    pub samples: u32,
    /// Given by the user or learnt: candidates are then checked against it.
    pub settled: bool,
}

impl ColourModel {
    pub fn new(given: Option<BallColor>) -> Self {
        Self {
            direction_bgr: colour_direction(given),
            contrast_bgr: [0.0; 3],
            samples: 0,
            settled: given.is_some(),
        }
    }

    /// Add one confident detection's mean contrast; after `after` of them
    /// the direction is their mean's.
    pub(crate) fn learn(&mut self, contrast: [f32; 3], after: u32) {
        if self.samples >= after.max(1) {
            return;
        }
        let n = self.samples as f32;
        for (m, c) in self.contrast_bgr.iter_mut().zip(contrast) {
            *m = (*m * n + c) / (n + 1.0);
        }
        self.samples += 1;
        if self.samples >= after.max(1) {
            if let Some(d) = normalise(self.contrast_bgr) {
                self.direction_bgr = d;
                self.settled = true;
            }
        }
    }

    /// Cosine between a contrast and the direction.
    pub(crate) fn cosine(&self, contrast: [f32; 3]) -> f32 {
        match normalise(contrast) {
            Some(u) => u.iter().zip(&self.direction_bgr).map(|(a, b)| a * b).sum(),
            None => -1.0,
        }
    }
}

/// Per-pixel threshold for a background: `k_sigma`·max(noise, median noise),
/// at least `min_contrast`.
pub(crate) fn thresholds(bg: &BackgroundModel, cfg: &AdaptiveConfig) -> Vec<f32> {
    let mut out = Vec::new();
    thresholds_into(bg, cfg, &mut out);
    out
}

/// [`thresholds`] into `out`, reusing its allocation.
pub(crate) fn thresholds_into(bg: &BackgroundModel, cfg: &AdaptiveConfig, out: &mut Vec<f32>) {
    let floor = bg.summary.noise_median;
    let k = cfg.k_sigma as f32;
    let min = cfg.min_contrast as f32;
    out.clear();
    out.extend(bg.noise.iter().map(|&n| (k * n.max(floor)).max(min)));
}

/// The background's projection on the colour direction, ĉ·B, and the
/// level a pixel's ĉ·I must exceed, ĉ·B + threshold: per pixel, so that the
/// mask costs one dot product and one comparison per pixel. Written into
/// `base` and `limit`, reusing their allocations.
pub(crate) fn projection_into(
    bg: &BackgroundModel,
    thr: &[f32],
    dir: [f32; 3],
    base: &mut Vec<f32>,
    limit: &mut Vec<f32>,
) {
    base.clear();
    base.extend(
        bg.mean
            .chunks_exact(3)
            .map(|m| dir[0] * m[0] + dir[1] * m[1] + dir[2] * m[2]),
    );
    limit.clear();
    limit.extend(base.iter().zip(thr).map(|(b, t)| b + t));
}

/// The mask of one region (frame coordinates x0..x0+w, y0..y0+h): writes
/// 255/0 into `mask` (w×h, CV_8U). Returns the number of pixels set.
pub(crate) fn build_mask(
    frame: &[u8],
    frame_w: usize,
    limit: &[f32],
    dir: [f32; 3],
    (x0, y0, w, h): (usize, usize, usize, usize),
    mask: &mut Mat,
) -> Result<u32, VisionError> {
    let mut set = 0u32;
    for ry in 0..h {
        let row = &mut mask.at_row_mut::<u8>(ry as i32)?[..w];
        let base = (y0 + ry) * frame_w + x0;
        let f = &frame[base * 3..(base + w) * 3];
        let l = &limit[base..base + w];
        for ((o, px), &lim) in row.iter_mut().zip(f.chunks_exact(3)).zip(l) {
            let s =
                dir[0] * f32::from(px[0]) + dir[1] * f32::from(px[1]) + dir[2] * f32::from(px[2]);
            let on = s > lim;
            *o = u8::from(on) * 255;
            set += u32::from(on);
        }
    }
    Ok(set)
}

/// Every `step`-th row of a region: the box (x0, y0, x1, y1, inclusive,
/// frame coordinates) around the pixels over their limit, or `None`.
pub(crate) fn coarse_hits(
    frame: &[u8],
    frame_w: usize,
    limit: &[f32],
    dir: [f32; 3],
    (x0, y0, w, h): (usize, usize, usize, usize),
    step: usize,
) -> Option<(usize, usize, usize, usize)> {
    let mut bb: Option<(usize, usize, usize, usize)> = None;
    // Start half a step in, so the rows sample the region evenly.
    for y in (y0 + step / 2..y0 + h).step_by(step.max(1)) {
        let base = y * frame_w + x0;
        let f = &frame[base * 3..(base + w) * 3];
        let l = &limit[base..base + w];
        for (x, (px, &lim)) in f.chunks_exact(3).zip(l).enumerate() {
            let s =
                dir[0] * f32::from(px[0]) + dir[1] * f32::from(px[1]) + dir[2] * f32::from(px[2]);
            if s > lim {
                let x = x0 + x;
                bb = Some(match bb {
                    None => (x, y, x, y),
                    Some((a, b, c, d)) => (a.min(x), b.min(y), c.max(x), d.max(y)),
                });
            }
        }
    }
    bb
}

/// Files of a saved background, in its folder.
pub const BACKGROUND_IMAGE: &str = "background.png";
pub const NOISE_IMAGE: &str = "noise.png";
pub const SUMMARY_FILE: &str = "background.json";

impl BackgroundModel {
    /// Save into `dir` (created): the level as an 8-bit BGR PNG, the noise
    /// as a 16-bit grey PNG in 1/256 grey levels, and the summary as JSON.
    /// Check that a background can be saved into `dir` (before the frames
    /// are read and learnt from): a folder, or a path that does not exist
    /// yet, in a folder that does.
    pub fn check_out(dir: &std::path::Path) -> Result<(), VisionError> {
        let werr = |reason: String| VisionError::Write {
            path: dir.into(),
            reason,
        };
        match std::fs::symlink_metadata(dir) {
            Ok(md) if md.is_dir() => Ok(()),
            Ok(_) => Err(werr(
                "already exists and is not a folder (a background is saved as a folder of files)"
                    .into(),
            )),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                match dir.parent().filter(|p| !p.as_os_str().is_empty()) {
                    Some(parent) if !parent.is_dir() => Err(werr(format!(
                        "its folder {} does not exist",
                        parent.display()
                    ))),
                    _ => Ok(()),
                }
            }
            Err(e) => Err(werr(e.to_string())),
        }
    }

    pub fn save(&self, dir: &std::path::Path) -> Result<(), VisionError> {
        let werr = |path: std::path::PathBuf, reason: String| VisionError::Write { path, reason };
        Self::check_out(dir)?;
        std::fs::create_dir_all(dir).map_err(|e| werr(dir.into(), e.to_string()))?;
        let write = |name: &str, m: &Mat| -> Result<(), VisionError> {
            let path = dir.join(name);
            crate::vision::image_io::write(&path, m).map_err(|e| werr(path.clone(), e))
        };
        write(BACKGROUND_IMAGE, &self.mean_image()?)?;
        let q: Vec<u16> = self
            .noise
            .iter()
            .map(|v| (v * 256.0).round().clamp(0.0, 65535.0) as u16)
            .collect();
        let noise = Mat::from_slice(&q)?
            .reshape(1, self.height as i32)?
            .try_clone()?;
        write(NOISE_IMAGE, &noise)?;
        let path = dir.join(SUMMARY_FILE);
        let json = serde_json::to_string_pretty(&self.summary)
            .map_err(|e| werr(path.clone(), e.to_string()))?;
        std::fs::write(&path, json + "\n").map_err(|e| werr(path, e.to_string()))
    }

    /// Load what [`BackgroundModel::save`] wrote.
    pub fn load(dir: &std::path::Path) -> Result<Self, VisionError> {
        if !dir.is_dir() {
            return Err(VisionError::NotFound { path: dir.into() });
        }
        // Through the frame reader: a FIFO or a device under the name is
        // refused unopened, the header checked before decoding.
        let read =
            |name: &str, pixels: crate::vision::image_io::Pixels| -> Result<Mat, VisionError> {
                crate::vision::frame_file::read_image_file(
                    &dir.join(name),
                    &crate::vision::frame_file::FrameRule::default(),
                    pixels,
                )
            };
        let mean = read(BACKGROUND_IMAGE, crate::vision::image_io::Pixels::Color)?;
        let noise = read(NOISE_IMAGE, crate::vision::image_io::Pixels::Unchanged)?;
        let bad = |reason: String| VisionError::Unreadable {
            path: dir.join(NOISE_IMAGE),
            reason,
        };
        if noise.typ() != opencv::core::CV_16UC1 {
            return Err(bad(format!(
                "expected a 16-bit grey image, got type {}",
                noise.typ()
            )));
        }
        if noise.cols() != mean.cols() || noise.rows() != mean.rows() {
            return Err(bad(format!(
                "{}×{}, but the background is {}×{}",
                noise.cols(),
                noise.rows(),
                mean.cols(),
                mean.rows()
            )));
        }
        let mut values = Vec::with_capacity((noise.cols() * noise.rows()) as usize);
        for y in 0..noise.rows() {
            values.extend(
                noise
                    .at_row::<u16>(y)?
                    .iter()
                    .map(|&v| f32::from(v) / 256.0),
            );
        }
        let frames = crate::inputs::read_config_file(&dir.join(SUMMARY_FILE), 1 << 20)
            .ok()
            .and_then(|s| serde_json::from_str::<serde_json::Value>(&s).ok())
            .and_then(|v| v["frames"].as_u64())
            .unwrap_or(0) as u32;
        Self::from_saved(&mean, values, frames)
    }
}

impl BackgroundModel {
    /// Learn from a whole recording that may have the ball in it (a video
    /// or folder read once before detecting): frames kept evenly spread over
    /// it (at most `2 × max_frames` held at once), then the per-pixel
    /// median, which a ball passing through — in a few frames at any pixel —
    /// does not move. `frames` caps how many are read (`None`: all).
    pub fn learn_from_source(
        source: &mut dyn crate::vision::FrameSource,
        max_frames: usize,
        frames: Option<u64>,
    ) -> Result<Self, VisionError> {
        let max = max_frames.clamp(3, 31);
        let mut kept: Vec<Mat> = Vec::new();
        let mut stride = 1u64;
        let mut read = 0u64;
        while frames.is_none_or(|n| read < n) {
            let Some(f) = source.next_frame()? else {
                break;
            };
            if read.is_multiple_of(stride) {
                kept.push(f.image);
                if kept.len() >= 2 * max {
                    // Keep every other one, and take every other one from now on.
                    kept = kept.into_iter().step_by(2).collect();
                    stride *= 2;
                }
            }
            read += 1;
        }
        Self::learn(&kept)
    }
}
