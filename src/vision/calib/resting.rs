//! Where a camera's calibration puts the launch point: a ball resting on
//! the tube's mouth (its centre at the launch point), detected over several
//! frames through the profile's calibration and fixed detector. Any frame
//! source: a webcam, a folder of frames, the simulated world's camera.

use crate::profile::Profile;
use crate::vision::detect::{Detector, DetectorConfig};
use crate::vision::source::FrameSource;
use crate::vision::{Calibration, VisionError};

/// The frames a launch-point reading may use.
pub const FRAMES: std::ops::RangeInclusive<u64> = 3..=10_000;

/// A resting ball read through a camera's calibration.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct LaunchPointReading {
    /// The resting ball's median height and sideways offset as read, m
    /// (both 0 for a calibration that is right at the launch point).
    pub height_offset_m: f64,
    pub lateral_offset_m: f64,
    pub frames: u64,
    pub detected: u64,
    /// `camera.center_height_m` that puts the launch point at height 0,
    /// and the profile's.
    pub center_height_m: f64,
    /// Its 95 % interval, where the reading has one.
    pub center_height_ci95_m: Option<[f64; 2]>,
    pub profile_center_height_m: f64,
}

/// What the profile's camera scale is known to, as relative standard
/// deviations: the reading of a height through it carries these.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScaleTolerance {
    /// `camera.distance_m`'s.
    pub distance_rel_sigma: f64,
    /// The scale's from `camera.horizontal_fov_deg`'s (its tangent's).
    pub fov_rel_sigma: f64,
    /// The lens's radial distortion k₁ the profile's calibration leaves
    /// out: its root mean square about 0, and its range.
    pub lens_k1_rms: f64,
    pub lens_k1_range: [f64; 2],
}

/// Where the profile does not say how well its camera's scale is known:
/// what a ruler calibration leaves (1 % in distance, 1 % in focal length)
/// and a webcam lens's mild barrel distortion (k₁ in −0.08..0).
const DEFAULT_SCALE_TOLERANCE: (f64, f64, [f64; 2]) = (0.01, 0.01, [-0.08, 0.0]);

/// The profile's tolerances of its camera's scale, from its
/// `[uncertainty]` (the as-built spread it declares for the camera's
/// distance, field of view and lens; uniform draws), or the defaults.
pub fn scale_tolerance(profile: &Profile) -> ScaleTolerance {
    let u = &profile.uncertainty;
    // A uniform spread's standard deviation, relative to `x0`.
    let rel = |key: &str, x0: f64, default: f64| -> f64 {
        let Some(spec) = u.get(key) else {
            return default / 3f64.sqrt();
        };
        let x0 = spec.about.unwrap_or(x0).abs().max(f64::MIN_POSITIVE);
        if let Some(r) = spec.relative {
            r.abs() / 3f64.sqrt()
        } else if let Some(h) = spec.plus_minus {
            h.abs() / 3f64.sqrt() / x0
        } else if let (Some(lo), Some(hi)) = (spec.min, spec.max) {
            (hi - lo).abs() / 12f64.sqrt() / x0
        } else {
            0.0
        }
    };
    let half_fov = 0.5 * profile.camera.horizontal_fov_deg.to_radians();
    // d tan(θ) / tan(θ) = 2θ / sin(2θ) · dθ / θ.
    let tan_gain = if half_fov > 0.0 {
        2.0 * half_fov / (2.0 * half_fov).sin()
    } else {
        1.0
    };
    let (lo, hi) = match u.get("sim.lens_k1") {
        Some(spec) => match (spec.min, spec.max, spec.plus_minus) {
            (Some(lo), Some(hi), _) => (lo, hi),
            (_, _, Some(h)) => (spec.about.unwrap_or(0.0) - h, spec.about.unwrap_or(0.0) + h),
            _ => (spec.about.unwrap_or(0.0), spec.about.unwrap_or(0.0)),
        },
        None => (DEFAULT_SCALE_TOLERANCE.2[0], DEFAULT_SCALE_TOLERANCE.2[1]),
    };
    // A uniform k₁ in lo..hi: its mean square about 0.
    let lens_k1_rms = ((lo * lo + lo * hi + hi * hi) / 3.0).sqrt();
    ScaleTolerance {
        distance_rel_sigma: rel(
            "camera.distance_m",
            profile.camera.distance_m,
            DEFAULT_SCALE_TOLERANCE.0,
        ),
        fov_rel_sigma: tan_gain
            * rel(
                "camera.horizontal_fov_deg",
                profile.camera.horizontal_fov_deg,
                DEFAULT_SCALE_TOLERANCE.1,
            ),
        lens_k1_rms,
        lens_k1_range: [lo.min(hi), lo.max(hi)],
    }
}

/// The 95 % interval of a launch point read as `center_height_m`, from the
/// resting ball's heights `hs`. The reading puts the launch point at 0 in
/// the profile's scale, which is only known to its tolerance: a scale s
/// off reads the camera's height above the launch point s times too large,
/// and the lens's distortion (which the profile's calibration leaves out)
/// moves it by k₁·(c/d)² of it. Both are larger than the frames' scatter
/// (the median's standard error), and all three are added in quadrature.
pub fn center_height_ci95_m(profile: &Profile, center_height_m: f64, hs: &[f64]) -> [f64; 2] {
    let n = hs.iter().filter(|h| h.is_finite()).count();
    let m = median(hs);
    let mad = median(&hs.iter().map(|h| (h - m).abs()).collect::<Vec<_>>());
    // The median's standard error: 1.2533 σ/√n, σ ≈ 1.4826 MAD.
    let stat = if n > 0 && mad.is_finite() {
        1.2533 * 1.4826 * mad / (n as f64).sqrt()
    } else {
        0.0
    };
    let tol = scale_tolerance(profile);
    let c = center_height_m.abs();
    let scale = c * tol.distance_rel_sigma.hypot(tol.fov_rel_sigma);
    let r2 = (c / profile.camera.distance_m.abs().max(f64::MIN_POSITIVE)).powi(2);
    let lens = c * r2 * tol.lens_k1_rms;
    let h = 1.96 * (stat * stat + scale * scale + lens * lens).sqrt();
    [center_height_m - h, center_height_m + h]
}

/// The median of the finite values (NaN for none).
fn median(values: &[f64]) -> f64 {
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

/// Read the launch point through `profile`'s camera (its `[camera]`, so
/// pass [`Profile::second_view`] for `[camera2]`) from up to `frames`
/// frames of `source` looking at a ball resting on the tube's mouth.
pub fn read_resting_ball(
    profile: &Profile,
    source: &mut dyn FrameSource,
    frames: u64,
) -> Result<LaunchPointReading, VisionError> {
    if !FRAMES.contains(&frames) {
        return Err(VisionError::Config {
            field: "frames",
            message: format!("the launch point needs 3..=10000 frames, got {frames}"),
        });
    }
    let calib = Calibration::from_profile(&profile.camera)?;
    let cfg = DetectorConfig::for_rig(
        profile,
        &calib,
        profile.camera.width_px,
        profile.camera.height_px,
        DetectorConfig::default_roi_half_width_m(profile),
    )?;
    let mut detector = Detector::new(cfg)?;
    let (mut xs, mut hs) = (Vec::new(), Vec::new());
    let mut read = 0u64;
    while read < frames {
        let Some(frame) = source.next_frame()? else {
            break;
        };
        read += 1;
        if let Some(d) = detector.detect(&frame.image, &calib)?.detection {
            xs.push(d.x_m);
            hs.push(d.y_m);
        }
    }
    if read == 0 {
        return Err(VisionError::Calibration(format!(
            "no frames from {} for the resting ball",
            source.describe()
        )));
    }
    if (hs.len() as u64) * 2 < read {
        return Err(VisionError::Calibration(format!(
            "the resting ball was found in only {} of {read} frames from {}; is it on the tube's mouth and in view?",
            hs.len(),
            source.describe()
        )));
    }
    // The ball's centre is at the launch point: heights read h0 too high
    // mean the camera looks h0 lower than the profile says.
    let h0 = median(&hs);
    let ci = center_height_ci95_m(profile, profile.camera.center_height_m - h0, &hs);
    Ok(LaunchPointReading {
        height_offset_m: h0,
        lateral_offset_m: median(&xs),
        frames: read,
        detected: hs.len() as u64,
        center_height_m: profile.camera.center_height_m - h0,
        center_height_ci95_m: Some(ci),
        profile_center_height_m: profile.camera.center_height_m,
    })
}
