//! The dot-grid calibration: OpenCV's `findCirclesGrid` and
//! `calibrateCamera`, the launch plane from the first image's grid pose.

use super::{
    Calibration, CameraCalibration, Intrinsics, PlaneCamera, GRID_SPACING_RANGE_M, MAX_GRID_RMS_PX,
    MAX_GRID_SIDE, MAX_PIXEL_COORD,
};
use crate::vision::VisionError;
use nalgebra::{Matrix3, Vector3};
use opencv::core::{Mat, Point2f, Point3f, Size, TermCriteria, Vector};
use opencv::prelude::*;
use std::path::Path;

/// Options for the dot-grid calibration.
#[derive(Debug, Clone, Copy)]
pub struct GridOptions {
    /// Dots per row.
    pub cols: u32,
    /// Dots per column.
    pub rows: u32,
    /// Centre-to-centre dot spacing, metres.
    pub spacing_m: f64,
    /// The launch point in the first image, pixels; default: the first dot.
    pub origin_px: Option<(f64, f64)>,
}

/// What a dot-grid calibration produced.
#[derive(Debug, Clone)]
pub struct GridReport {
    pub calibration: Calibration,
    /// OpenCV's RMS reprojection error over all dots, pixels.
    pub rms_reprojection_px: f64,
    /// RMS reprojection error per used image (recomputed with this module's
    /// projection, which also checks it against OpenCV's model).
    pub per_image_rms_px: Vec<(String, f64)>,
    /// Images where the grid was not found.
    pub rejected: Vec<String>,
    /// Scale at the origin, pixels per metre.
    pub px_per_m_at_origin: f64,
}

/// Find a symmetric dot grid (`cols` × `rows`) in an image; centres in
/// OpenCV's order (row by row).
pub fn find_dot_grid(
    image: &Mat,
    cols: u32,
    rows: u32,
) -> Result<Option<Vec<(f64, f64)>>, VisionError> {
    let mut gray = Mat::default();
    let src = if image.channels() == 3 {
        opencv::imgproc::cvt_color_def(image, &mut gray, opencv::imgproc::COLOR_BGR2GRAY)?;
        &gray
    } else {
        image
    };
    let mut centers: Vector<Point2f> = Vector::new();
    let size = Size::new(cols as i32, rows as i32);
    // Default flags (symmetric grid) and OpenCV's default blob detector:
    // dark dots on a light sheet.
    let found = opencv::calib3d::find_circles_grid_1_def(src, size, &mut centers)?;
    if !found || centers.len() != (cols * rows) as usize {
        return Ok(None);
    }
    Ok(Some(
        centers
            .iter()
            .map(|p| (f64::from(p.x), f64::from(p.y)))
            .collect(),
    ))
}

fn rodrigues(rvec: &Mat) -> Result<Matrix3<f64>, VisionError> {
    let mut r = Mat::default();
    opencv::calib3d::rodrigues_def(rvec, &mut r)?;
    let mut m = Matrix3::zeros();
    for i in 0..3 {
        for j in 0..3 {
            m[(i, j)] = *r.at_2d::<f64>(i as i32, j as i32)?;
        }
    }
    Ok(m)
}

fn mat3x1(v: &Mat) -> Result<Vector3<f64>, VisionError> {
    let d = v.data_typed::<f64>()?;
    if d.len() < 3 {
        return Err(VisionError::Calibration(
            "pose vector has fewer than 3 values".into(),
        ));
    }
    Ok(Vector3::new(d[0], d[1], d[2]))
}

impl GridOptions {
    /// The grid must be 2..=[`MAX_GRID_SIDE`] dots each way with a spacing
    /// within [`GRID_SPACING_RANGE_M`]; checked before anything is allocated.
    pub fn check(&self) -> Result<(), VisionError> {
        if self.cols < 2 || self.rows < 2 {
            return Err(VisionError::Config {
                field: "grid",
                message: format!(
                    "a grid needs at least 2×2 dots, got {}×{}",
                    self.cols, self.rows
                ),
            });
        }
        if self.cols > MAX_GRID_SIDE || self.rows > MAX_GRID_SIDE {
            return Err(VisionError::Config {
                field: "grid",
                message: format!(
                    "at most {MAX_GRID_SIDE} dots each way, got {}×{}",
                    self.cols, self.rows
                ),
            });
        }
        let (lo, hi) = GRID_SPACING_RANGE_M;
        if !(self.spacing_m.is_finite() && self.spacing_m >= lo && self.spacing_m <= hi) {
            return Err(VisionError::Config {
                field: "spacing_m",
                message: format!(
                    "must be within [{lo}, {hi}] m, got {}",
                    crate::inputs::Num(self.spacing_m)
                ),
            });
        }
        if let Some((u, v)) = self.origin_px {
            if !(u.is_finite()
                && v.is_finite()
                && u.abs() <= MAX_PIXEL_COORD
                && v.abs() <= MAX_PIXEL_COORD)
            {
                return Err(VisionError::Config {
                    field: "origin_px",
                    message: format!(
                        "({}, {}) is not a pixel (within ±{MAX_PIXEL_COORD})",
                        crate::inputs::Num(u),
                        crate::inputs::Num(v)
                    ),
                });
            }
        }
        Ok(())
    }
}

/// Calibrate from named images of a symmetric dot grid. The first image in
/// which the grid is found defines the launch plane.
pub fn calibrate_grid(
    images: &[(String, Mat)],
    opts: &GridOptions,
) -> Result<GridReport, VisionError> {
    opts.check()?;
    let Some((_, first)) = images.first() else {
        return Err(VisionError::Calibration("no images".into()));
    };
    let size = first.size()?;
    let s = opts.spacing_m;
    let object: Vector<Point3f> = (0..opts.rows)
        .flat_map(|r| (0..opts.cols).map(move |c| (c, r)))
        .map(|(c, r)| Point3f::new((f64::from(c) * s) as f32, (f64::from(r) * s) as f32, 0.0))
        .collect();
    let mut object_points: Vector<Vector<Point3f>> = Vector::new();
    let mut image_points: Vector<Vector<Point2f>> = Vector::new();
    let mut used: Vec<(String, Vec<(f64, f64)>)> = Vec::new();
    let mut rejected = Vec::new();
    for (name, img) in images {
        if img.size()? != size {
            return Err(VisionError::Calibration(format!(
                "{name}: size {}×{} differs from the first image's {}×{}",
                img.cols(),
                img.rows(),
                size.width,
                size.height
            )));
        }
        match find_dot_grid(img, opts.cols, opts.rows)? {
            Some(c) => {
                image_points.push(
                    c.iter()
                        .map(|&(x, y)| Point2f::new(x as f32, y as f32))
                        .collect(),
                );
                object_points.push(object.clone());
                used.push((name.clone(), c));
            }
            None => rejected.push(name.clone()),
        }
    }
    if used.len() < 3 {
        return Err(VisionError::Calibration(format!(
            "the {}×{} dot grid was found in {} image(s); at least 3 poses are needed (not found in: {})",
            opts.cols,
            opts.rows,
            used.len(),
            if rejected.is_empty() { "-".to_string() } else { rejected.join(", ") }
        )));
    }
    let mut k = Mat::default();
    let mut dist = Mat::default();
    let mut rvecs: Vector<Mat> = Vector::new();
    let mut tvecs: Vector<Mat> = Vector::new();
    let criteria = TermCriteria::new(
        opencv::core::TermCriteria_COUNT + opencv::core::TermCriteria_EPS,
        200,
        1e-12,
    )?;
    let rms = opencv::calib3d::calibrate_camera(
        &object_points,
        &image_points,
        size,
        &mut k,
        &mut dist,
        &mut rvecs,
        &mut tvecs,
        0,
        criteria,
    )?;
    if !(rms.is_finite() && rms <= MAX_GRID_RMS_PX) {
        return Err(VisionError::Calibration(format!(
            "the fit's RMS reprojection error is {rms:.3} px (at most {MAX_GRID_RMS_PX} px is accepted): \
             check --cols/--rows and --spacing-m against the sheet, and that the camera did not move"
        )));
    }
    let dist_v = dist.data_typed::<f64>()?;
    let mut distortion = [0.0; 5];
    for (d, v) in distortion.iter_mut().zip(dist_v.iter()) {
        *d = *v;
    }
    let intr = Intrinsics {
        fx_px: *k.at_2d::<f64>(0, 0)?,
        fy_px: *k.at_2d::<f64>(1, 1)?,
        cx_px: *k.at_2d::<f64>(0, 2)?,
        cy_px: *k.at_2d::<f64>(1, 2)?,
        distortion,
    };
    // Per-image RMS with this module's projection.
    let mut per_image = Vec::new();
    for (i, (name, pts)) in used.iter().enumerate() {
        let r = rodrigues(&rvecs.get(i)?)?;
        let t = mat3x1(&tvecs.get(i)?)?;
        let mut ss = 0.0;
        for (j, &(u, v)) in pts.iter().enumerate() {
            let o = object.get(j)?;
            let p = r * Vector3::new(f64::from(o.x), f64::from(o.y), 0.0) + t;
            let (pu, pv) = intr.to_pixel(p.x / p.z, p.y / p.z);
            ss += (pu - u).powi(2) + (pv - v).powi(2);
        }
        per_image.push((name.clone(), (ss / pts.len() as f64).sqrt()));
    }
    // The launch plane from the first image's grid pose.
    let r = rodrigues(&rvecs.get(0)?)?;
    let t = mat3x1(&tvecs.get(0)?)?;
    let grid_h = Matrix3::from_columns(&[r.column(0).into_owned(), r.column(1).into_owned(), t]);
    let grid_cam = PlaneCamera {
        intrinsics: intr,
        plane_to_camera: to_rows(&grid_h),
    };
    let (x0, y0) = match opts.origin_px {
        Some((u, v)) => grid_cam.unproject(u, v).ok_or_else(|| {
            VisionError::Calibration(format!(
                "origin pixel ({u}, {v}) does not map onto the grid plane"
            ))
        })?,
        None => (0.0, 0.0),
    };
    // World axes: "up" is the grid axis (either sign) pointing most upwards in
    // the image; "right" the perpendicular one pointing right.
    let base = grid_cam
        .project(x0, y0)
        .ok_or_else(|| VisionError::Calibration("grid origin is behind the camera".into()))?;
    let dir = |ax: f64, ay: f64| -> Option<(f64, f64)> {
        let p = grid_cam.project(x0 + ax * s, y0 + ay * s)?;
        let (du, dv) = (p.0 - base.0, p.1 - base.1);
        let n = du.hypot(dv);
        (n > 0.0).then_some((du / n, dv / n))
    };
    let axes = [(1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0)];
    let mut up = (0.0, -1.0);
    let mut best = f64::INFINITY;
    for &(ax, ay) in &axes {
        if let Some((_, dv)) = dir(ax, ay) {
            if dv < best {
                best = dv;
                up = (ax, ay);
            }
        }
    }
    let mut right = (up.1.abs(), up.0.abs()); // the perpendicular axis
    if dir(right.0, right.1).is_some_and(|(du, _)| du < 0.0) {
        right = (-right.0, -right.1);
    }
    // (x, h) → grid plane (X, Y) = origin + x·right + h·up.
    let a = Matrix3::new(right.0, up.0, x0, right.1, up.1, y0, 0.0, 0.0, 1.0);
    let camera = PlaneCamera {
        intrinsics: intr,
        plane_to_camera: to_rows(&(grid_h * a)),
    };
    let calibration = Calibration::Camera(CameraCalibration {
        source: "grid".into(),
        image_width_px: size.width as u32,
        image_height_px: size.height as u32,
        camera,
        rms_reprojection_px: Some(rms),
        images_used: used.len() as u32,
    });
    let px_per_m_at_origin = calibration.px_per_m_at(0.0, 0.0).unwrap_or(f64::NAN);
    Ok(GridReport {
        calibration,
        rms_reprojection_px: rms,
        per_image_rms_px: per_image,
        rejected,
        px_per_m_at_origin,
    })
}

/// Calibrate from every image in a folder (sorted by name).
pub fn calibrate_grid_folder(dir: &Path, opts: &GridOptions) -> Result<GridReport, VisionError> {
    opts.check()?;
    let files = crate::vision::source::list_images(dir)?;
    let mut images = Vec::with_capacity(files.len());
    for f in files {
        let img = crate::vision::source::read_image(&f)?;
        let name = f
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| f.display().to_string());
        images.push((name, img));
    }
    calibrate_grid(&images, opts)
}

fn to_rows(m: &Matrix3<f64>) -> [[f64; 3]; 3] {
    [
        [m[(0, 0)], m[(0, 1)], m[(0, 2)]],
        [m[(1, 0)], m[(1, 1)], m[(1, 2)]],
        [m[(2, 0)], m[(2, 1)], m[(2, 2)]],
    ]
}
