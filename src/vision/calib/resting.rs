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
    Ok(LaunchPointReading {
        height_offset_m: h0,
        lateral_offset_m: median(&xs),
        frames: read,
        detected: hs.len() as u64,
        center_height_m: profile.camera.center_height_m - h0,
        center_height_ci95_m: None,
        profile_center_height_m: profile.camera.center_height_m,
    })
}
