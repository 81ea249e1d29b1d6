//! The ball detector. Inside a region of interest around the flight path,
//! make a binary image of what may be the ball, label its particles
//! (`connectedComponentsWithStats`), reject those whose size or shape cannot
//! be the ball (dirt is small or round-and-tiny; the ball is a disc of known
//! size, stretched by motion blur into a vertical streak), and pick the
//! best-scoring survivor. Gives its centroid, top and streak length in pixels
//! and, through the calibration, in metres, plus per-frame statistics
//! (particles seen, rejections by reason, processing time).
//!
//! Two ways to make the binary image: the report's fixed per-channel
//! threshold (`inRange`, 150–255 on all three by default), or the adaptive
//! one of [`adaptive`] — contrast against a learnt background, projected on
//! the ball's (given or learnt) colour, above a multiple of each pixel's
//! measured noise — which also searches only where the ball's track says it
//! will be ([`follow`]) and takes things that never move into the
//! background. One [`Detector`] per camera: each owns its state.
//!
//! The detector owns its working images (mask, labels, stats, centroids) and
//! reuses them frame after frame.

pub mod adaptive;
pub mod follow;
pub mod view_check;

pub use adaptive::{AdaptiveConfig, BackgroundModel, BackgroundSummary, ColourModel};
pub use view_check::ViewComparison;

use super::calib::Calibration;
use super::VisionError;
use crate::profile::Profile;
use serde::Serialize;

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
    /// Threshold against a learnt background and colour instead of the
    /// fixed per-channel levels (`None`: the fixed levels).
    pub adaptive: Option<AdaptiveConfig>,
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
                message: format!(
                    "must be positive, got {}",
                    crate::inputs::Num(roi_half_width_m)
                ),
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
            adaptive: None,
        })
    }

    /// The adaptive detector for the profile's ball seen through `calib`:
    /// as [`DetectorConfig::for_rig`], but the streak may be as long as an
    /// exposure of the whole frame period (a lab's exposure is not known in
    /// advance), and the pixels are thresholded against a background.
    pub fn adaptive_for_rig(
        profile: &Profile,
        calib: &Calibration,
        width_px: u32,
        height_px: u32,
        roi_half_width_m: f64,
        adaptive: AdaptiveConfig,
    ) -> Result<Self, VisionError> {
        let mut p = profile.clone();
        let rate = p.camera.frame_rate_hz;
        if rate.is_finite() && rate > 0.0 {
            p.camera.exposure_s = p.camera.exposure_s.max(1.0 / rate);
        }
        let mut cfg = Self::for_rig(&p, calib, width_px, height_px, roi_half_width_m)?;
        // Scoring keeps the profile's typical streak.
        cfg.expected_area_px =
            Self::for_rig(profile, calib, width_px, height_px, roi_half_width_m)?.expected_area_px;
        cfg.adaptive = Some(adaptive);
        Ok(cfg)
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
    /// Its contrast is not the learnt (or given) colour of the ball.
    pub wrong_colour: u32,
    /// It sat still for many frames: a glint or speck, not a ball.
    pub fixed_in_place: u32,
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
            + self.wrong_colour
            + self.fixed_in_place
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
        self.wrong_colour += o.wrong_colour;
        self.fixed_in_place += o.fixed_in_place;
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
    /// Found in the window that follows the ball's track (not the band).
    pub followed: bool,
    /// The frame went into the background being learnt (no search).
    pub learning_background: bool,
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
    /// Length of the motion-blur streak (the centre's travel during the
    /// exposure), pixels: the particle's extent along its major axis less
    /// its extent across. A second measure of speed (÷ exposure time).
    pub streak_px: f64,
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

mod detector;
pub use detector::Detector;

#[cfg(test)]
mod tests;
