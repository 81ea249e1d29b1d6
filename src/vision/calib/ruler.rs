//! The report's two-point ruler.

use super::{MAX_PIXEL_COORD, MAX_PX_PER_M, MAX_RULER_DISTANCE_M, MIN_PX_PER_M};
use crate::vision::VisionError;
use serde::{Deserialize, Serialize};

/// The report's two-point ruler: p1 is the launch point, p2 a point straight
/// above it at `distance_m`. Gives a uniform scale and the image's vertical.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RulerCalibration {
    pub p1_px: [f64; 2],
    pub p2_px: [f64; 2],
    pub distance_m: f64,
    pub px_per_m: f64,
    /// Unit vector (image coordinates, y down) pointing up in the world.
    pub up: [f64; 2],
}

impl RulerCalibration {
    pub fn new(p1_px: (f64, f64), p2_px: (f64, f64), distance_m: f64) -> Result<Self, VisionError> {
        let all = [p1_px.0, p1_px.1, p2_px.0, p2_px.1, distance_m];
        if all.iter().any(|v| !v.is_finite()) {
            return Err(VisionError::Calibration(
                "ruler points and distance must be finite".into(),
            ));
        }
        if !(distance_m > 0.0 && distance_m <= MAX_RULER_DISTANCE_M) {
            return Err(VisionError::Calibration(format!(
                "ruler distance must be within (0, {MAX_RULER_DISTANCE_M}] m, got {} m",
                crate::inputs::Num(distance_m)
            )));
        }
        for (name, (u, v)) in [("p1", p1_px), ("p2", p2_px)] {
            if u.abs() > MAX_PIXEL_COORD || v.abs() > MAX_PIXEL_COORD {
                return Err(VisionError::Calibration(format!(
                    "ruler point {name} ({}, {}) is beyond ±{MAX_PIXEL_COORD} px: not a pixel of any camera",
                    crate::inputs::Num(u),
                    crate::inputs::Num(v)
                )));
            }
        }
        let (dx, dy) = (p2_px.0 - p1_px.0, p2_px.1 - p1_px.1);
        let len = dx.hypot(dy);
        if len < 1.0 {
            return Err(VisionError::Calibration(format!(
                "ruler points are {len:.3} px apart; they must be distinct (at least 1 px)"
            )));
        }
        let px_per_m = len / distance_m;
        if !(MIN_PX_PER_M..=MAX_PX_PER_M).contains(&px_per_m) {
            return Err(VisionError::Calibration(format!(
                "the ruler gives {px_per_m:.4e} px/m, outside [{MIN_PX_PER_M}, {MAX_PX_PER_M:e}] px/m: check the points and --distance-m"
            )));
        }
        Ok(Self {
            p1_px: [p1_px.0, p1_px.1],
            p2_px: [p2_px.0, p2_px.1],
            distance_m,
            px_per_m,
            up: [dx / len, dy / len],
        })
    }

    /// Unit vector (image coordinates) pointing right in the world: `up`
    /// turned a quarter turn clockwise on screen.
    pub fn right(&self) -> [f64; 2] {
        [-self.up[1], self.up[0]]
    }

    pub fn pixel_to_world(&self, u_px: f64, v_px: f64) -> (f64, f64) {
        let (du, dv) = (u_px - self.p1_px[0], v_px - self.p1_px[1]);
        let r = self.right();
        (
            (du * r[0] + dv * r[1]) / self.px_per_m,
            (du * self.up[0] + dv * self.up[1]) / self.px_per_m,
        )
    }

    pub fn world_to_pixel(&self, x_m: f64, height_m: f64) -> (f64, f64) {
        let r = self.right();
        let s = self.px_per_m;
        (
            self.p1_px[0] + s * (x_m * r[0] + height_m * self.up[0]),
            self.p1_px[1] + s * (x_m * r[1] + height_m * self.up[1]),
        )
    }
}
