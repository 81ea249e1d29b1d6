//! The camera model: pinhole intrinsics with lens distortion, and the
//! launch plane's pose in front of the camera.

use crate::profile::Camera;
use crate::vision::VisionError;
use nalgebra::{Matrix3, Vector3};
use opencv::core::Mat;
use serde::{Deserialize, Serialize};

/// Pinhole intrinsics with OpenCV's five-coefficient distortion model
/// (k1, k2, p1, p2, k3). Pixel centres are at integer coordinates.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Intrinsics {
    pub fx_px: f64,
    pub fy_px: f64,
    pub cx_px: f64,
    pub cy_px: f64,
    /// k1, k2, p1, p2, k3.
    pub distortion: [f64; 5],
}

impl Intrinsics {
    /// Apply lens distortion to normalised image coordinates.
    pub fn distort(&self, xn: f64, yn: f64) -> (f64, f64) {
        let [k1, k2, p1, p2, k3] = self.distortion;
        let r2 = xn * xn + yn * yn;
        let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
        (
            xn * radial + 2.0 * p1 * xn * yn + p2 * (r2 + 2.0 * xn * xn),
            yn * radial + p1 * (r2 + 2.0 * yn * yn) + 2.0 * p2 * xn * yn,
        )
    }

    /// Invert [`Intrinsics::distort`] by Newton's method (analytic Jacobian).
    /// Returns `None` if it does not converge (far outside the lens's field).
    pub fn undistort(&self, xd: f64, yd: f64) -> Option<(f64, f64)> {
        let [k1, k2, p1, p2, k3] = self.distortion;
        if self.distortion.iter().all(|c| *c == 0.0) {
            return Some((xd, yd));
        }
        let (mut x, mut y) = (xd, yd);
        for _ in 0..50 {
            let r2 = x * x + y * y;
            let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
            let d_radial = 2.0 * (k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2));
            let fx = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x) - xd;
            let fy = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y - yd;
            if fx.abs() < 1e-14 && fy.abs() < 1e-14 {
                return Some((x, y));
            }
            let j00 = radial + x * x * d_radial + 2.0 * p1 * y + 6.0 * p2 * x;
            let j01 = x * y * d_radial + 2.0 * p1 * x + 2.0 * p2 * y;
            let j10 = x * y * d_radial + 2.0 * p1 * x + 2.0 * p2 * y;
            let j11 = radial + y * y * d_radial + 6.0 * p1 * y + 2.0 * p2 * x;
            let det = j00 * j11 - j01 * j10;
            if !det.is_finite() || det.abs() < 1e-12 {
                return None;
            }
            x -= (j11 * fx - j01 * fy) / det;
            y -= (-j10 * fx + j00 * fy) / det;
            if !(x.is_finite() && y.is_finite()) {
                return None;
            }
        }
        None
    }

    /// Normalised (undistorted) coordinates → pixel.
    pub fn to_pixel(&self, xn: f64, yn: f64) -> (f64, f64) {
        let (xd, yd) = self.distort(xn, yn);
        (self.fx_px * xd + self.cx_px, self.fy_px * yd + self.cy_px)
    }

    /// Pixel → normalised (undistorted) coordinates.
    pub fn from_pixel(&self, u_px: f64, v_px: f64) -> Option<(f64, f64)> {
        self.undistort(
            (u_px - self.cx_px) / self.fx_px,
            (v_px - self.cy_px) / self.fy_px,
        )
    }

    /// The camera matrix as an OpenCV `Mat` (3×3, f64).
    pub fn camera_matrix(&self) -> Result<Mat, VisionError> {
        Ok(Mat::from_slice_2d(&[
            [self.fx_px, 0.0, self.cx_px],
            [0.0, self.fy_px, self.cy_px],
            [0.0, 0.0, 1.0],
        ])?)
    }
}

/// A camera looking at the launch plane: intrinsics plus the map from world
/// plane coordinates (x_m, height_m, 1) to camera coordinates in metres
/// (x right, y down, z forward), i.e. `[r1 r2 t]` of the plane's pose.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PlaneCamera {
    pub intrinsics: Intrinsics,
    /// Row-major 3×3.
    pub plane_to_camera: [[f64; 3]; 3],
}

impl PlaneCamera {
    /// The profile's camera: `distance_m` from the launch plane, looking
    /// horizontally at `center_height_m` above the launch point, pinhole with
    /// `horizontal_fov_deg` across `width_px`, no distortion.
    pub fn from_profile(cam: &Camera) -> Result<Self, VisionError> {
        let w = f64::from(cam.width_px);
        let h = f64::from(cam.height_px);
        let fov = cam.horizontal_fov_deg.to_radians();
        if !(fov > 0.0 && fov < std::f64::consts::PI) {
            return Err(VisionError::Config {
                field: "camera.horizontal_fov_deg",
                message: format!("must be in (0, 180), got {}", cam.horizontal_fov_deg),
            });
        }
        if !(cam.distance_m.is_finite() && cam.distance_m > 0.0) {
            return Err(VisionError::Config {
                field: "camera.distance_m",
                message: format!("must be positive, got {}", cam.distance_m),
            });
        }
        if cam.width_px == 0 || cam.height_px == 0 {
            return Err(VisionError::Config {
                field: "camera.width_px",
                message: "image size must be positive".into(),
            });
        }
        let f = (w / 2.0) / (fov / 2.0).tan();
        Ok(Self {
            intrinsics: Intrinsics {
                fx_px: f,
                fy_px: f,
                cx_px: (w - 1.0) / 2.0,
                cy_px: (h - 1.0) / 2.0,
                distortion: [0.0; 5],
            },
            plane_to_camera: [
                [1.0, 0.0, 0.0],
                [0.0, -1.0, cam.center_height_m],
                [0.0, 0.0, cam.distance_m],
            ],
        })
    }

    pub(super) fn h(&self) -> Matrix3<f64> {
        let m = &self.plane_to_camera;
        Matrix3::new(
            m[0][0], m[0][1], m[0][2], m[1][0], m[1][1], m[1][2], m[2][0], m[2][1], m[2][2],
        )
    }

    /// Camera coordinates (metres) of a world plane point.
    pub fn camera_point(&self, x_m: f64, height_m: f64) -> Vector3<f64> {
        self.h() * Vector3::new(x_m, height_m, 1.0)
    }

    /// World plane point → pixel; `None` behind the camera.
    pub fn project(&self, x_m: f64, height_m: f64) -> Option<(f64, f64)> {
        let p = self.camera_point(x_m, height_m);
        if p.z <= 1e-9 {
            return None;
        }
        Some(self.intrinsics.to_pixel(p.x / p.z, p.y / p.z))
    }

    /// Pixel → world plane point (through undistortion).
    pub fn unproject(&self, u_px: f64, v_px: f64) -> Option<(f64, f64)> {
        let (xn, yn) = self.intrinsics.from_pixel(u_px, v_px)?;
        let inv = self.h().try_inverse()?;
        let q = inv * Vector3::new(xn, yn, 1.0);
        if q.z.abs() < 1e-15 {
            return None;
        }
        let (x, h) = (q.x / q.z, q.y / q.z);
        (x.is_finite() && h.is_finite()).then_some((x, h))
    }

    /// Depth (metres along the optical axis) of a world plane point.
    pub fn depth_m(&self, x_m: f64, height_m: f64) -> f64 {
        self.camera_point(x_m, height_m).z
    }

    /// The plane's unit normal in camera coordinates, pointing away from
    /// the camera.
    fn away_normal(&self) -> Vector3<f64> {
        let h = self.h();
        let n = h
            .column(0)
            .cross(&h.column(1))
            .try_normalize(1e-12)
            .unwrap_or_else(Vector3::z);
        if n.dot(&h.column(2)) < 0.0 {
            -n
        } else {
            n
        }
    }

    /// Camera coordinates (metres) of a point `beyond_m` behind the plane
    /// point (x_m, height_m), away from the camera (nearer when negative).
    pub fn camera_point_beyond(&self, x_m: f64, height_m: f64, beyond_m: f64) -> Vector3<f64> {
        self.camera_point(x_m, height_m) + self.away_normal() * beyond_m
    }

    /// A point off the plane → pixel, in perspective; `None` behind the camera.
    pub fn project_beyond(&self, x_m: f64, height_m: f64, beyond_m: f64) -> Option<(f64, f64)> {
        if beyond_m == 0.0 {
            return self.project(x_m, height_m);
        }
        let p = self.camera_point_beyond(x_m, height_m, beyond_m);
        if p.z <= 1e-9 {
            return None;
        }
        Some(self.intrinsics.to_pixel(p.x / p.z, p.y / p.z))
    }

    /// Depth (metres along the optical axis) of a point off the plane.
    pub fn depth_beyond_m(&self, x_m: f64, height_m: f64, beyond_m: f64) -> f64 {
        self.camera_point_beyond(x_m, height_m, beyond_m).z
    }
}
