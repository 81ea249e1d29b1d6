//! The ball detector (report 2.8.2): inside a region of interest around the
//! flight path, threshold each channel (`inRange`, 150–255 on all three by
//! default), label the binary image's particles
//! (`connectedComponentsWithStats`), reject those whose size or shape cannot
//! be the ball (dirt is small or round-and-tiny; the ball is a disc of known
//! size, stretched by motion blur into a vertical streak), and pick the
//! best-scoring survivor. Gives its centroid and top in pixels and, through
//! the calibration, in metres, plus per-frame statistics (particles seen,
//! rejections by reason, processing time from threshold to pick).
//!
//! The detector owns its working images (mask, labels, stats, centroids) and
//! reuses them frame after frame.

use super::calib::Calibration;
use super::VisionError;
use crate::profile::Profile;
use opencv::core::{Mat, Rect, Scalar, CV_32S, CV_8UC3};
use opencv::prelude::*;
use serde::Serialize;
use std::time::Instant;

/// A rectangle in image pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct RectPx {
    pub x: i32,
    pub y: i32,
    pub width: i32,
    pub height: i32,
}

impl RectPx {
    fn clip(&self, w: i32, h: i32) -> Option<RectPx> {
        let x0 = self.x.clamp(0, w);
        let y0 = self.y.clamp(0, h);
        let x1 = (self.x.saturating_add(self.width)).clamp(0, w);
        let y1 = (self.y.saturating_add(self.height)).clamp(0, h);
        (x1 > x0 && y1 > y0).then_some(RectPx {
            x: x0,
            y: y0,
            width: x1 - x0,
            height: y1 - y0,
        })
    }
}

/// Detector settings. [`DetectorConfig::for_rig`] derives them from the
/// profile and the calibration.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DetectorConfig {
    /// Region of interest (the flight path); `None` = the whole frame.
    pub roi: Option<RectPx>,
    /// Per-channel threshold, B, G, R, inclusive.
    pub lower_bgr: [u8; 3],
    pub upper_bgr: [u8; 3],
    pub min_area_px: f64,
    pub max_area_px: f64,
    pub min_width_px: f64,
    pub max_width_px: f64,
    pub max_height_px: f64,
    /// Particles less elongated than this count as round (no orientation test).
    pub round_elongation: f64,
    /// An elongated particle must point within this many degrees of vertical.
    pub max_tilt_deg: f64,
    /// The ball's diameter in the image, pixels.
    pub expected_diameter_px: f64,
    /// A typical particle area for the ball (a little blur), pixels.
    pub expected_area_px: f64,
    /// The launch column's x in the image, for scoring.
    pub column_x_px: Option<f64>,
    /// Half width of the band around the column, pixels (scoring scale).
    pub column_half_width_px: f64,
}

impl DetectorConfig {
    /// A band wide enough for the launcher's spread: three standard
    /// deviations of the lateral drift at landing (the sideways speed
    /// v0·sin(angle) kept up for the whole flight, an upper bound with drag),
    /// plus two ball diameters, and at least 0.1 m.
    pub fn default_roi_half_width_m(profile: &Profile) -> f64 {
        let l = &profile.launcher;
        let model = crate::model::ball::BallModel::from_profile(profile);
        let v0 = l.speed_mean_mps.abs().max(0.5);
        let flight_s = model
            .predict(v0, -l.height_above_floor_m.max(0.0))
            .map(|p| p.strike_time_s)
            .unwrap_or(2.0 * v0 / profile.world.gravity_mps2.max(1.0));
        let drift = 3.0 * v0 * l.angle_sigma_rad.abs().min(0.5).sin() * flight_s;
        let w = drift + 2.0 * profile.ball.diameter_m;
        if w.is_finite() {
            w.max(0.1)
        } else {
            0.3
        }
    }

    /// Settings for the profile's ball seen through `calib`: a band
    /// `roi_half_width_m` either side of the launch column, and size bounds
    /// from the ball's diameter and the longest streak a launch up to 1.5×
    /// the launcher's mean speed leaves in one exposure.
    pub fn for_rig(
        profile: &Profile,
        calib: &Calibration,
        width_px: u32,
        height_px: u32,
        roi_half_width_m: f64,
    ) -> Result<Self, VisionError> {
        if !(roi_half_width_m.is_finite() && roi_half_width_m > 0.0) {
            return Err(VisionError::Config {
                field: "roi half width",
                message: format!("must be positive, got {roi_half_width_m}"),
            });
        }
        let s = calib.px_per_m_at(0.0, 0.0).ok_or_else(|| {
            VisionError::Calibration("the launch point does not project into the image".into())
        })?;
        let d = s * profile.ball.diameter_m;
        if !(d.is_finite() && d > 0.5) {
            return Err(VisionError::Config {
                field: "ball.diameter_m",
                message: format!("the ball is {d:.2} px across; too small to detect"),
            });
        }
        let exposure = profile.camera.exposure_s.max(0.0);
        let v_max = 1.5 * profile.launcher.speed_mean_mps.abs().max(1.0);
        let streak_max = v_max * exposure * s;
        let streak_typ = 0.5 * profile.launcher.speed_mean_mps.abs() * exposure * s;
        let disc = std::f64::consts::PI * d * d / 4.0;
        let (u0, _) = calib
            .world_to_pixel(0.0, 0.0)
            .ok_or_else(|| VisionError::Calibration("the launch point has no pixel".into()))?;
        // The column may lean in the image (a rolled camera): take its extent
        // from the launch point up to 3 m.
        let mut umin = u0;
        let mut umax = u0;
        for i in 1..=30 {
            if let Some((u, _)) = calib.world_to_pixel(0.0, f64::from(i) * 0.1) {
                umin = umin.min(u);
                umax = umax.max(u);
            }
        }
        let hw = (roi_half_width_m * s).max(3.0 * d);
        let x0 = (umin - hw).floor() as i32;
        let x1 = (umax + hw).ceil() as i32;
        Ok(Self {
            roi: Some(RectPx {
                x: x0,
                y: 0,
                width: x1 - x0,
                height: height_px as i32,
            })
            .and_then(|r| r.clip(width_px as i32, height_px as i32)),
            lower_bgr: [150, 150, 150],
            upper_bgr: [255, 255, 255],
            min_area_px: 0.3 * disc,
            max_area_px: 1.5 * (disc + d * streak_max) + 10.0,
            min_width_px: (0.4 * d).max(1.0),
            max_width_px: 1.6 * d + 2.0,
            max_height_px: 1.3 * (d + streak_max) + 2.0,
            round_elongation: 1.6,
            max_tilt_deg: 25.0,
            expected_diameter_px: d,
            expected_area_px: disc + d * streak_typ,
            column_x_px: Some(0.5 * (umin + umax)),
            column_half_width_px: hw,
        })
    }
}

/// Rejections in one frame, by reason.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct RejectCounts {
    pub too_small: u32,
    pub too_large: u32,
    pub too_narrow: u32,
    pub too_wide: u32,
    pub too_tall: u32,
    /// Elongated but not along the vertical.
    pub not_vertical: u32,
    /// Passed every test but another particle scored better.
    pub runner_up: u32,
    /// Its pixel did not map onto the launch plane.
    pub off_plane: u32,
    /// Touches the edge of the region of interest (or of the frame): partly
    /// outside what was thresholded, so its centroid would be biased.
    pub at_edge: u32,
}

impl RejectCounts {
    pub fn total(&self) -> u32 {
        self.too_small
            + self.too_large
            + self.too_narrow
            + self.too_wide
            + self.too_tall
            + self.not_vertical
            + self.runner_up
            + self.off_plane
            + self.at_edge
    }
    pub fn add(&mut self, o: &RejectCounts) {
        self.too_small += o.too_small;
        self.too_large += o.too_large;
        self.too_narrow += o.too_narrow;
        self.too_wide += o.too_wide;
        self.too_tall += o.too_tall;
        self.not_vertical += o.not_vertical;
        self.runner_up += o.runner_up;
        self.off_plane += o.off_plane;
        self.at_edge += o.at_edge;
    }
}

/// Statistics of one frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FrameStats {
    /// Particles (connected components) in the thresholded region.
    pub particles: u32,
    pub rejected: RejectCounts,
    /// Threshold → components → pick, milliseconds of wall time (no
    /// decoding, no drawing).
    pub processing_ms: f64,
    /// The same span in CPU time of the detecting thread: insensitive to the
    /// thread being preempted on a loaded machine (NaN where unsupported).
    pub processing_cpu_ms: f64,
}

/// CPU time consumed by the calling thread, seconds (NaN where unsupported).
pub fn thread_cpu_time_s() -> f64 {
    #[cfg(target_os = "linux")]
    {
        let mut ts = libc::timespec {
            tv_sec: 0,
            tv_nsec: 0,
        };
        // SAFETY: clock_gettime only writes the timespec we pass it.
        let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
        if rc == 0 {
            return ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9;
        }
        f64::NAN
    }
    #[cfg(not(target_os = "linux"))]
    {
        f64::NAN
    }
}

/// The ball in one frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Detection {
    /// Centroid, pixels.
    pub x_px: f64,
    pub y_px: f64,
    /// Top row of the particle, pixels.
    pub top_y_px: f64,
    pub bbox_px: RectPx,
    pub area_px: f64,
    /// √(λ_major/λ_minor) of the particle's second moments.
    pub elongation: f64,
    /// Major axis angle from vertical, degrees.
    pub tilt_deg: f64,
    pub score: f64,
    /// Centroid in the launch plane: metres right of the launch point and up from it.
    pub x_m: f64,
    pub y_m: f64,
    /// Height of the particle's top, metres.
    pub top_m: f64,
}

/// What one frame gave.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct DetectOutcome {
    pub detection: Option<Detection>,
    pub stats: FrameStats,
}

/// A thresholded, downsampled picture of the region of interest for a
/// terminal preview: one byte per cell, 1 where any pixel passed the
/// threshold, row-major.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Preview {
    pub width: u32,
    pub height: u32,
    /// Image pixels per preview cell, each way.
    pub cell_px: u32,
    pub bits: Vec<u8>,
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
}

enum Verdict {
    Reject(fn(&mut RejectCounts)),
    Candidate { elongation: f64, tilt_deg: f64 },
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
        let sc = |c: [u8; 3]| Scalar::new(f64::from(c[0]), f64::from(c[1]), f64::from(c[2]), 0.0);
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
        })
    }

    pub fn config(&self) -> &DetectorConfig {
        &self.config
    }

    fn classify(
        &self,
        left: i32,
        top: i32,
        w: i32,
        h: i32,
        area: f64,
        label: i32,
    ) -> Result<Verdict, VisionError> {
        let c = &self.config;
        if area < c.min_area_px {
            return Ok(Verdict::Reject(|r| r.too_small += 1));
        }
        if area > c.max_area_px {
            return Ok(Verdict::Reject(|r| r.too_large += 1));
        }
        if f64::from(w) < c.min_width_px {
            return Ok(Verdict::Reject(|r| r.too_narrow += 1));
        }
        if f64::from(w) > c.max_width_px {
            return Ok(Verdict::Reject(|r| r.too_wide += 1));
        }
        if f64::from(h) > c.max_height_px {
            return Ok(Verdict::Reject(|r| r.too_tall += 1));
        }
        // Second central moments of the particle's own pixels.
        let (mut n, mut sx, mut sy, mut sxx, mut syy, mut sxy) =
            (0f64, 0f64, 0f64, 0f64, 0f64, 0f64);
        for y in top..top + h {
            let row = self.labels.at_row::<i32>(y)?;
            let Some(cells) = row.get(left as usize..(left + w) as usize) else {
                continue;
            };
            let fy = f64::from(y - top);
            for (dx, &l) in cells.iter().enumerate() {
                if l == label {
                    let fx = dx as f64;
                    n += 1.0;
                    sx += fx;
                    sy += fy;
                    sxx += fx * fx;
                    syy += fy * fy;
                    sxy += fx * fy;
                }
            }
        }
        if n < 1.0 {
            return Ok(Verdict::Reject(|r| r.too_small += 1));
        }
        let (mx, my) = (sx / n, sy / n);
        // +1/12: each pixel is a unit square, not a point.
        let mu20 = sxx / n - mx * mx + 1.0 / 12.0;
        let mu02 = syy / n - my * my + 1.0 / 12.0;
        let mu11 = sxy / n - mx * my;
        let common = ((mu20 - mu02).powi(2) / 4.0 + mu11 * mu11).sqrt();
        let l1 = (mu20 + mu02) / 2.0 + common;
        let l2 = ((mu20 + mu02) / 2.0 - common).max(1e-9);
        let elongation = (l1 / l2).sqrt();
        // Major axis angle from the x axis, then from vertical.
        let theta = 0.5 * (2.0 * mu11).atan2(mu20 - mu02);
        let tilt_deg = (90.0 - theta.to_degrees().abs()).abs();
        if elongation >= c.round_elongation && tilt_deg > c.max_tilt_deg {
            return Ok(Verdict::Reject(|r| r.not_vertical += 1));
        }
        Ok(Verdict::Candidate {
            elongation,
            tilt_deg,
        })
    }

    /// Run the detector once on a blank frame of this size with one blob in
    /// it, so that the first real frame does not pay for first-use
    /// allocations inside OpenCV (the working images are then reused).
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
        self.detect(&blank, calib)?;
        Ok(())
    }

    /// Find the ball in one 8-bit BGR frame.
    pub fn detect(
        &mut self,
        image: &Mat,
        calib: &Calibration,
    ) -> Result<DetectOutcome, VisionError> {
        if image.typ() != CV_8UC3 {
            return Err(VisionError::BadFrame {
                index: 0,
                message: format!("expected 8-bit BGR (CV_8UC3), got type {}", image.typ()),
            });
        }
        let (w, h) = (image.cols(), image.rows());
        let full = RectPx {
            x: 0,
            y: 0,
            width: w,
            height: h,
        };
        let roi = match self.config.roi {
            Some(r) => r.clip(w, h).ok_or_else(|| VisionError::Config {
                field: "roi",
                message: format!("{r:?} lies outside the {w}×{h} frame"),
            })?,
            None => full,
        };
        self.last_roi = Some(roi);
        self.frame_size = (w, h);
        let t0 = Instant::now();
        let cpu0 = thread_cpu_time_s();
        {
            let sub = image.roi(Rect::new(roi.x, roi.y, roi.width, roi.height))?;
            opencv::core::in_range(&sub, &self.lower, &self.upper, &mut self.mask)?;
        }
        // Label only the box around the pixels that passed: usually just the
        // ball, so the labelling touches a few hundred pixels, not the band.
        let bb = opencv::imgproc::bounding_rect(&self.mask)?;
        if self.labels.rows() != roi.height
            || self.labels.cols() != roi.width
            || self.labels.typ() != CV_32S
        {
            self.labels =
                Mat::new_rows_cols_with_default(roi.height, roi.width, CV_32S, Scalar::all(0.0))?;
        }
        let n = if bb.width > 0 && bb.height > 0 {
            let sub = self.mask.roi(bb)?;
            // The labels go into the same box of a band-sized buffer, so
            // nothing is allocated frame after frame.
            let mut labels = self.labels.roi_mut(bb)?;
            opencv::imgproc::connected_components_with_stats_with_algorithm(
                &sub,
                &mut labels,
                &mut self.stats,
                &mut self.centroids,
                8,
                CV_32S,
                opencv::imgproc::CCL_BBDT,
            )?
        } else {
            1
        };
        // Offset of the labelled box in the frame.
        let (ox, oy) = (roi.x + bb.x, roi.y + bb.y);
        let mut rejected = RejectCounts::default();
        let mut best: Option<(f64, Detection)> = None;
        let c = &self.config;
        for i in 1..n {
            let st = self.stats.at_row::<i32>(i)?;
            let (left, top, bw, bh, area) = (st[0], st[1], st[2], st[3], f64::from(st[4]));
            // A particle cut by the edge of the region (or frame), in region
            // coordinates.
            let (rx0, ry0) = (left + bb.x, top + bb.y);
            if rx0 <= 0 || ry0 <= 0 || rx0 + bw >= roi.width || ry0 + bh >= roi.height {
                rejected.at_edge += 1;
                continue;
            }
            let verdict = self.classify(rx0, ry0, bw, bh, area, i)?;
            let (elongation, tilt_deg) = match verdict {
                Verdict::Reject(f) => {
                    f(&mut rejected);
                    continue;
                }
                Verdict::Candidate {
                    elongation,
                    tilt_deg,
                } => (elongation, tilt_deg),
            };
            let cen = self.centroids.at_row::<f64>(i)?;
            let x_px = cen[0] + f64::from(ox);
            let y_px = cen[1] + f64::from(oy);
            let top_y_px = f64::from(top + oy);
            let (Some((x_m, y_m)), Some((_, top_m))) = (
                calib.pixel_to_world(x_px, y_px),
                calib.pixel_to_world(x_px, top_y_px),
            ) else {
                rejected.off_plane += 1;
                continue;
            };
            let area_term = (area / c.expected_area_px.max(1.0)).ln().powi(2);
            let col_term = c
                .column_x_px
                .map(|cx| ((x_px - cx) / c.column_half_width_px.max(1.0)).powi(2))
                .unwrap_or(0.0);
            let tilt_term = if elongation >= c.round_elongation {
                (tilt_deg / c.max_tilt_deg.max(1.0)).powi(2)
            } else {
                0.0
            };
            let score = -(area_term + col_term + 0.5 * tilt_term);
            let det = Detection {
                x_px,
                y_px,
                top_y_px,
                bbox_px: RectPx {
                    x: left + ox,
                    y: top + oy,
                    width: bw,
                    height: bh,
                },
                area_px: area,
                elongation,
                tilt_deg,
                score,
                x_m,
                y_m,
                top_m,
            };
            match &best {
                Some((s, _)) if *s >= score => rejected.runner_up += 1,
                Some(_) => {
                    rejected.runner_up += 1;
                    best = Some((score, det));
                }
                None => best = Some((score, det)),
            }
        }
        let processing_ms = t0.elapsed().as_secs_f64() * 1e3;
        let processing_cpu_ms = (thread_cpu_time_s() - cpu0) * 1e3;
        Ok(DetectOutcome {
            detection: best.map(|(_, d)| d),
            stats: FrameStats {
                particles: (n - 1).max(0) as u32,
                rejected,
                processing_ms,
                processing_cpu_ms,
            },
        })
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

#[cfg(test)]
mod tests {
    use super::*;
    use opencv::core::Point;

    fn setup() -> (Profile, Calibration, DetectorConfig) {
        let p = crate::profile::parse(crate::profile::EMBEDDED_DEFAULT, "t")
            .unwrap()
            .profile;
        let cal = Calibration::from_profile(&p.camera).unwrap();
        let cfg = DetectorConfig::for_rig(&p, &cal, 640, 480, 0.2).unwrap();
        (p, cal, cfg)
    }

    fn black() -> Mat {
        Mat::new_rows_cols_with_default(480, 640, CV_8UC3, Scalar::all(12.0)).unwrap()
    }

    #[test]
    fn finds_a_vertical_streak_and_rejects_a_horizontal_one() {
        let (_, cal, cfg) = setup();
        let cx = cfg.column_x_px.unwrap().round() as i32;
        let mut img = black();
        // A vertical streak 8 px wide, 18 px tall: the ball at launch speed.
        opencv::imgproc::rectangle(
            &mut img,
            Rect::new(cx - 4, 200, 8, 18),
            Scalar::all(255.0),
            -1,
            8,
            0,
        )
        .unwrap();
        let mut d = Detector::new(cfg.clone()).unwrap();
        let out = d.detect(&img, &cal).unwrap();
        let det = out.detection.expect("found");
        assert!((det.x_px - (cx as f64 - 0.5)).abs() < 1e-9, "{}", det.x_px);
        assert!((det.y_px - 208.5).abs() < 1e-9);
        assert_eq!(det.top_y_px, 200.0);
        assert!(det.y_m > 0.0);
        // Same streak lying on its side: wrong orientation.
        let mut img = black();
        opencv::imgproc::rectangle(
            &mut img,
            Rect::new(cx - 9, 200, 18, 7),
            Scalar::all(255.0),
            -1,
            8,
            0,
        )
        .unwrap();
        let out = d.detect(&img, &cal).unwrap();
        assert!(out.detection.is_none());
        assert_eq!(out.stats.particles, 1);
        assert_eq!(out.stats.rejected.total(), 1);
    }

    #[test]
    fn rejects_small_dirt_and_counts_reasons() {
        let (_, cal, cfg) = setup();
        let cx = cfg.column_x_px.unwrap().round() as i32;
        let mut img = black();
        for k in 0..5 {
            opencv::imgproc::circle(
                &mut img,
                Point::new(cx - 20 + 10 * k, 100),
                1,
                Scalar::all(255.0),
                -1,
                8,
                0,
            )
            .unwrap();
        }
        // A big blob (a hand in the picture).
        opencv::imgproc::circle(
            &mut img,
            Point::new(cx, 300),
            30,
            Scalar::all(255.0),
            -1,
            8,
            0,
        )
        .unwrap();
        let mut d = Detector::new(cfg).unwrap();
        let out = d.detect(&img, &cal).unwrap();
        assert!(out.detection.is_none());
        assert_eq!(out.stats.particles, 6);
        assert_eq!(out.stats.rejected.too_small, 5);
        assert_eq!(out.stats.rejected.too_large, 1);
    }

    #[test]
    fn outside_the_roi_is_ignored_and_the_preview_marks_the_ball() {
        let (_, cal, cfg) = setup();
        let mut img = black();
        opencv::imgproc::rectangle(
            &mut img,
            Rect::new(20, 200, 8, 18),
            Scalar::all(255.0),
            -1,
            8,
            0,
        )
        .unwrap();
        let cx = cfg.column_x_px.unwrap().round() as i32;
        opencv::imgproc::circle(
            &mut img,
            Point::new(cx, 100),
            4,
            Scalar::all(255.0),
            -1,
            8,
            0,
        )
        .unwrap();
        let mut d = Detector::new(cfg).unwrap();
        let out = d.detect(&img, &cal).unwrap();
        let det = out.detection.unwrap();
        assert!((det.y_px - 100.0).abs() < 0.5 && out.stats.particles == 1);
        let p = d.preview(80).unwrap();
        assert_eq!((p.width, p.height, p.cell_px), (80, 60, 8));
        let set = p.bits.iter().filter(|b| **b == 1).count();
        assert!((1..=9).contains(&set), "{set} cells set");
        assert_eq!(p.bits[(100 / 8) * 80 + (cx as usize) / 8], 1);
        // The streak outside the band is not in the preview.
        assert_eq!(p.bits[(208 / 8) * 80 + 24 / 8], 0);
    }

    #[test]
    fn particles_cut_by_the_frame_or_band_edge_are_rejected() {
        let (_, cal, cfg) = setup();
        let roi = cfg.roi.unwrap();
        let cx = cfg.column_x_px.unwrap().round() as i32;
        let mut d = Detector::new(cfg).unwrap();
        // Leaving the picture at the bottom.
        let mut img = black();
        opencv::imgproc::circle(
            &mut img,
            Point::new(cx, 478),
            4,
            Scalar::all(255.0),
            -1,
            8,
            0,
        )
        .unwrap();
        let out = d.detect(&img, &cal).unwrap();
        assert!(out.detection.is_none());
        assert_eq!(out.stats.rejected.at_edge, 1);
        // Half outside the band on the right.
        let mut img = black();
        let x = roi.x + roi.width - 2;
        opencv::imgproc::circle(
            &mut img,
            Point::new(x, 200),
            4,
            Scalar::all(255.0),
            -1,
            8,
            0,
        )
        .unwrap();
        let out = d.detect(&img, &cal).unwrap();
        assert!(out.detection.is_none());
        assert_eq!(out.stats.rejected.at_edge, 1);
    }

    #[test]
    fn default_band_covers_the_launchers_spread() {
        let (mut p, _, _) = setup();
        let w = DetectorConfig::default_roi_half_width_m(&p);
        // 3 × 6.8 m/s × sin(0.01) × ~1.3 s flight + 2 × 40 mm.
        assert!(w > 0.3 && w < 0.4, "{w}");
        p.launcher.angle_sigma_rad = 0.03;
        assert!(DetectorConfig::default_roi_half_width_m(&p) > 2.5 * w - 0.2);
        p.launcher.angle_sigma_rad = 0.0;
        assert!((DetectorConfig::default_roi_half_width_m(&p) - 0.1).abs() < 1e-12);
    }

    #[test]
    fn wrong_frame_type_is_an_error() {
        let (_, cal, cfg) = setup();
        let gray =
            Mat::new_rows_cols_with_default(480, 640, opencv::core::CV_8UC1, Scalar::all(0.0))
                .unwrap();
        let mut d = Detector::new(cfg).unwrap();
        assert!(matches!(
            d.detect(&gray, &cal),
            Err(VisionError::BadFrame { .. })
        ));
    }
}
