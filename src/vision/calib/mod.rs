//! Pixel ↔ world calibration for the launch plane. World coordinates are
//! metres in the vertical plane of the launch: `x_m` to the right as the
//! camera sees it, `height_m` up from the launch point (the origin).
//!
//! Three ways to get one: the report's two-point ruler (launch point and a
//! point straight above it at a known distance: scale and the image's
//! vertical), a symmetric dot grid seen in several poses (OpenCV
//! `findCirclesGrid` + `calibrateCamera`: intrinsics, lens distortion, and
//! the launch plane from the first image's grid pose), or the profile's
//! camera geometry (the simulated camera's true projection). Calibrations
//! are saved as TOML (or JSON for a `.json` path) and loaded by path or by
//! name from a `calibrations/` folder.

mod grid;
mod plane;
pub mod resting;
mod ruler;
#[cfg(test)]
mod tests;

pub use grid::{calibrate_grid, calibrate_grid_folder, find_dot_grid, GridOptions, GridReport};
pub use plane::{Intrinsics, PlaneCamera};
pub use ruler::RulerCalibration;

use super::VisionError;
use crate::profile::Camera;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The longest ruler, m.
pub const MAX_RULER_DISTANCE_M: f64 = 100.0;
/// The largest pixel coordinate taken (far outside any sensor).
pub const MAX_PIXEL_COORD: f64 = 1e5;
/// The scale range a calibration may have, px/m: below 1 px/m the ball
/// (40 mm) is a small fraction of a pixel; above 1e6 a metre spans more than
/// any sensor.
pub const MIN_PX_PER_M: f64 = 1.0;
pub const MAX_PX_PER_M: f64 = 1e6;
/// The most dots along one side of a calibration grid.
pub const MAX_GRID_SIDE: u32 = 100;
/// The dot spacing range of a calibration grid, m.
pub const GRID_SPACING_RANGE_M: (f64, f64) = (1e-4, 1.0);
/// The largest RMS reprojection error of an accepted grid calibration, px:
/// beyond it the dots were not where the model puts them (a wrong grid size,
/// a moved camera, a blurred or warped sheet).
pub const MAX_GRID_RMS_PX: f64 = 2.0;

/// A full camera calibration (from a dot grid or the profile).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CameraCalibration {
    /// "grid" or "profile".
    pub source: String,
    pub image_width_px: u32,
    pub image_height_px: u32,
    pub camera: PlaneCamera,
    /// RMS reprojection error of the grid calibration, pixels.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rms_reprojection_px: Option<f64>,
    #[serde(default)]
    pub images_used: u32,
}

/// A saved calibration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Calibration {
    Ruler(RulerCalibration),
    Camera(CameraCalibration),
}

impl Calibration {
    /// The profile camera's true projection (what the simulated camera renders).
    pub fn from_profile(cam: &Camera) -> Result<Self, VisionError> {
        Ok(Calibration::Camera(CameraCalibration {
            source: "profile".into(),
            image_width_px: cam.width_px,
            image_height_px: cam.height_px,
            camera: PlaneCamera::from_profile(cam)?,
            rms_reprojection_px: None,
            images_used: 0,
        }))
    }

    pub fn kind(&self) -> &'static str {
        match self {
            Calibration::Ruler(_) => "ruler",
            Calibration::Camera(c) if c.source == "grid" => "grid",
            Calibration::Camera(c) if c.source == "profile" => "profile",
            Calibration::Camera(_) => "camera",
        }
    }

    /// Pixel → world (x_m, height_m).
    pub fn pixel_to_world(&self, u_px: f64, v_px: f64) -> Option<(f64, f64)> {
        match self {
            Calibration::Ruler(r) => Some(r.pixel_to_world(u_px, v_px)),
            Calibration::Camera(c) => c.camera.unproject(u_px, v_px),
        }
    }

    /// World (x_m, height_m) → pixel.
    pub fn world_to_pixel(&self, x_m: f64, height_m: f64) -> Option<(f64, f64)> {
        match self {
            Calibration::Ruler(r) => Some(r.world_to_pixel(x_m, height_m)),
            Calibration::Camera(c) => c.camera.project(x_m, height_m),
        }
    }

    /// Local image scale (pixels per metre, vertically) at a world point.
    pub fn px_per_m_at(&self, x_m: f64, height_m: f64) -> Option<f64> {
        let step = 0.01;
        let a = self.world_to_pixel(x_m, height_m)?;
        let b = self.world_to_pixel(x_m, height_m + step)?;
        let s = (b.0 - a.0).hypot(b.1 - a.1) / step;
        (s.is_finite() && s > 0.0).then_some(s)
    }

    /// Write to `path`: JSON if it ends in `.json`, TOML otherwise.
    pub fn save(&self, path: &Path) -> Result<(), VisionError> {
        crate::inputs::check_output(path).map_err(|e| VisionError::Write {
            path: path.into(),
            reason: e.reason(),
        })?;
        let is_json = path
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("json"));
        let text = if is_json {
            serde_json::to_string_pretty(self).map_err(|e| VisionError::CalibrationFile {
                path: path.into(),
                reason: e.to_string(),
            })?
        } else {
            toml::to_string(self).map_err(|e| VisionError::CalibrationFile {
                path: path.into(),
                reason: e.to_string(),
            })?
        };
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|e| VisionError::Write {
                path: dir.into(),
                reason: e.to_string(),
            })?;
        }
        std::fs::write(path, text).map_err(|e| VisionError::Write {
            path: path.into(),
            reason: e.to_string(),
        })
    }

    /// Read one calibration file (TOML, or JSON for `.json`).
    pub fn load_file(path: &Path) -> Result<Self, VisionError> {
        let text = crate::inputs::read_config(path).map_err(|e| match e {
            crate::inputs::PathError::NotFound { .. } => {
                VisionError::NotFound { path: path.into() }
            }
            other => VisionError::Unreadable {
                path: path.into(),
                reason: other.reason(),
            },
        })?;
        let is_json = path
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("json"));
        let cal: Calibration = if is_json {
            serde_json::from_str(&text).map_err(|e| VisionError::CalibrationFile {
                path: path.into(),
                reason: e.to_string(),
            })?
        } else {
            toml::from_str(&text).map_err(|e| VisionError::CalibrationFile {
                path: path.into(),
                reason: e.message().to_string(),
            })?
        };
        cal.check().map_err(|e| VisionError::CalibrationFile {
            path: path.into(),
            reason: e.to_string(),
        })?;
        Ok(cal)
    }

    /// Load by path, or by name from `calibrations/NAME.toml` (or `.json`)
    /// under the current directory or `dir` when given.
    pub fn load(name_or_path: &str, dir: Option<&Path>) -> Result<Self, VisionError> {
        let p = Path::new(name_or_path);
        let looks_like_path = name_or_path.contains('/')
            || name_or_path.contains('\\')
            || name_or_path.ends_with(".toml")
            || name_or_path.ends_with(".json");
        if looks_like_path || p.is_file() {
            return Self::load_file(p);
        }
        let base = dir
            .map(Path::to_path_buf)
            .unwrap_or_else(|| PathBuf::from("calibrations"));
        let candidates = [
            base.join(format!("{name_or_path}.toml")),
            base.join(format!("{name_or_path}.json")),
        ];
        for c in &candidates {
            if c.is_file() {
                return Self::load_file(c);
            }
        }
        Err(VisionError::CalibrationNotFound {
            name: name_or_path.into(),
            looked: candidates
                .iter()
                .map(|c| c.display().to_string())
                .collect::<Vec<_>>()
                .join(", "),
        })
    }

    /// Sanity checks on a loaded calibration.
    fn check(&self) -> Result<(), CalibrationCheckError> {
        match self {
            Calibration::Ruler(r) => {
                let again = RulerCalibration::new(
                    (r.p1_px[0], r.p1_px[1]),
                    (r.p2_px[0], r.p2_px[1]),
                    r.distance_m,
                )
                .map_err(|e| CalibrationCheckError::RulerPoints(e.to_string()))?;
                if (again.px_per_m - r.px_per_m).abs() > 1e-6 * again.px_per_m {
                    return Err(CalibrationCheckError::ScaleMismatch {
                        px_per_m: r.px_per_m,
                        from_points_px_per_m: again.px_per_m,
                    });
                }
                Ok(())
            }
            Calibration::Camera(c) => {
                let i = &c.camera.intrinsics;
                let finite = [i.fx_px, i.fy_px, i.cx_px, i.cy_px]
                    .iter()
                    .chain(i.distortion.iter())
                    .chain(c.camera.plane_to_camera.iter().flatten())
                    .all(|v| v.is_finite());
                if !finite || i.fx_px <= 0.0 || i.fy_px <= 0.0 {
                    return Err(CalibrationCheckError::Intrinsics);
                }
                if c.camera.h().try_inverse().is_none() {
                    return Err(CalibrationCheckError::SingularPlane);
                }
                Ok(())
            }
        }
    }
}

/// Why a loaded calibration fails its sanity checks.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
enum CalibrationCheckError {
    /// The ruler's points do not make a ruler (the reason from `RulerCalibration::new`).
    #[error("{0}")]
    RulerPoints(String),
    #[error("px_per_m {px_per_m} does not match the ruler points ({from_points_px_per_m})")]
    ScaleMismatch {
        px_per_m: f64,
        from_points_px_per_m: f64,
    },
    #[error("camera intrinsics must be finite with positive focal lengths")]
    Intrinsics,
    #[error("plane_to_camera is singular")]
    SingularPlane,
}
