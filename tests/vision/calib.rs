//! Dot-grid calibration on rendered images: a symmetric grid of dark dots on
//! a light sheet, seen by a camera with a known matrix and lens distortion in
//! several poses, written as PNGs. The calibration must recover the camera
//! (reprojection error < 0.5 px), and pixel → world through it must give the
//! sheet's true distances. Also the ruler and grid through the CLI.

use assert_cmd::Command;
use ballstriker::vision::calib::{
    calibrate_grid_folder, Calibration, GridOptions, Intrinsics, PlaneCamera,
};
use nalgebra::{Matrix3, Rotation3, Vector3};
use opencv::core::{Mat, Scalar, CV_8UC1};
use opencv::prelude::*;
use std::path::Path;

const COLS: u32 = 9;
const ROWS: u32 = 6;
const SPACING_M: f64 = 0.03;
const W: i32 = 640;
const H: i32 = 480;

fn true_intrinsics() -> Intrinsics {
    Intrinsics {
        fx_px: 690.0,
        fy_px: 686.0,
        cx_px: 322.5,
        cy_px: 236.0,
        distortion: [-0.21, 0.09, 0.0009, -0.0006, 0.0],
    }
}

/// A pose: rotation (axis-angle, radians) and the grid centre's position.
struct Pose {
    rot: [f64; 3],
    centre_m: [f64; 3],
}

fn plane_camera(k: &Intrinsics, pose: &Pose) -> PlaneCamera {
    let r = Rotation3::new(Vector3::new(pose.rot[0], pose.rot[1], pose.rot[2]));
    let r = r.matrix();
    // Grid coordinates (X, Y) with (0, 0) at the first dot; the centre is at
    // ((COLS-1)/2, (ROWS-1)/2)·spacing.
    let c = Vector3::new(
        f64::from(COLS - 1) / 2.0 * SPACING_M,
        f64::from(ROWS - 1) / 2.0 * SPACING_M,
        0.0,
    );
    let t = Vector3::new(pose.centre_m[0], pose.centre_m[1], pose.centre_m[2]) - r * c;
    let h = Matrix3::from_columns(&[r.column(0).into_owned(), r.column(1).into_owned(), t]);
    PlaneCamera {
        intrinsics: *k,
        plane_to_camera: [
            [h[(0, 0)], h[(0, 1)], h[(0, 2)]],
            [h[(1, 0)], h[(1, 1)], h[(1, 2)]],
            [h[(2, 0)], h[(2, 1)], h[(2, 2)]],
        ],
    }
}

/// Render the sheet: 3×3 supersampling, each sample undistorted and cast
/// onto the grid plane; then sensor noise (σ = 4 grey levels).
fn render(cam: &PlaneCamera) -> Mat {
    use rand::SeedableRng;
    use rand_distr::Distribution;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(cam.plane_to_camera[0][2].to_bits());
    let noise = rand_distr::Normal::new(0.0, 4.0).unwrap();
    let mut img = Mat::new_rows_cols_with_default(H, W, CV_8UC1, Scalar::all(0.0)).unwrap();
    let r_dot = 0.3 * SPACING_M;
    let margin = 1.2 * SPACING_M;
    let (xmax, ymax) = (
        f64::from(COLS - 1) * SPACING_M,
        f64::from(ROWS - 1) * SPACING_M,
    );
    let data = img.data_bytes_mut().unwrap();
    for v in 0..H {
        for u in 0..W {
            let mut acc = 0.0f64;
            for sy in 0..3 {
                for sx in 0..3 {
                    let uu = f64::from(u) + (f64::from(sx) - 1.0) / 3.0;
                    let vv = f64::from(v) + (f64::from(sy) - 1.0) / 3.0;
                    let level = match cam.unproject(uu, vv) {
                        Some((x, y))
                            if x > -margin
                                && x < xmax + margin
                                && y > -margin
                                && y < ymax + margin =>
                        {
                            let gx =
                                (x / SPACING_M).round().clamp(0.0, f64::from(COLS - 1)) * SPACING_M;
                            let gy =
                                (y / SPACING_M).round().clamp(0.0, f64::from(ROWS - 1)) * SPACING_M;
                            if (x - gx).hypot(y - gy) < r_dot {
                                25.0
                            } else {
                                235.0
                            }
                        }
                        _ => 60.0,
                    };
                    acc += level;
                }
            }
            let n: f64 = noise.sample(&mut rng);
            data[(v * W + u) as usize] = (acc / 9.0 + n).round().clamp(0.0, 255.0) as u8;
        }
    }
    img
}

fn poses() -> Vec<Pose> {
    vec![
        // First: upright, facing the camera (this one defines the launch plane).
        Pose {
            rot: [0.0, 0.0, 0.0],
            centre_m: [0.0, 0.0, 0.52],
        },
        Pose {
            rot: [0.35, 0.0, 0.0],
            centre_m: [0.05, 0.06, 0.50],
        },
        Pose {
            rot: [-0.3, 0.25, 0.05],
            centre_m: [-0.06, -0.05, 0.48],
        },
        Pose {
            rot: [0.0, -0.4, 0.0],
            centre_m: [0.08, -0.04, 0.55],
        },
        Pose {
            rot: [0.2, 0.35, -0.1],
            centre_m: [-0.07, 0.05, 0.53],
        },
        Pose {
            rot: [-0.25, -0.3, 0.15],
            centre_m: [0.02, 0.07, 0.47],
        },
        Pose {
            rot: [0.1, 0.1, 0.3],
            centre_m: [0.0, 0.0, 0.45],
        },
    ]
}

fn write_images(dir: &Path) -> Vec<PlaneCamera> {
    let k = true_intrinsics();
    poses()
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let cam = plane_camera(&k, p);
            let img = render(&cam);
            let path = dir.join(format!("grid_{i:02}.png"));

            ballstriker::vision::image_io::write(&path, &img).unwrap();
            cam
        })
        .collect()
}

#[test]
fn grid_calibration_recovers_the_camera() {
    let dir = tempfile::tempdir().unwrap();
    let cams = write_images(dir.path());
    let opts = GridOptions {
        cols: COLS,
        rows: ROWS,
        spacing_m: SPACING_M,
        origin_px: None,
    };
    let rep = calibrate_grid_folder(dir.path(), &opts).unwrap();
    assert!(
        rep.rejected.is_empty(),
        "grid not found in {:?}",
        rep.rejected
    );
    assert!(
        rep.rms_reprojection_px < 0.5,
        "rms {}",
        rep.rms_reprojection_px
    );
    for (name, e) in &rep.per_image_rms_px {
        assert!(*e < 0.5, "{name}: {e}");
    }
    let Calibration::Camera(c) = &rep.calibration else {
        panic!("not a camera calibration")
    };
    let (k, t) = (c.camera.intrinsics, true_intrinsics());
    assert!((k.fx_px / t.fx_px - 1.0).abs() < 0.01, "fx {}", k.fx_px);
    assert!((k.fy_px / t.fy_px - 1.0).abs() < 0.01, "fy {}", k.fy_px);
    assert!(
        (k.cx_px - t.cx_px).abs() < 3.0 && (k.cy_px - t.cy_px).abs() < 3.0,
        "c {} {}",
        k.cx_px,
        k.cy_px
    );
    // The lens: compare where the two models put points across the image
    // (coefficients trade off against each other; the mapping must agree).
    let mut worst = 0.0f64;
    for &(x, y) in &[
        (-0.4, -0.3),
        (0.4, -0.3),
        (-0.4, 0.3),
        (0.4, 0.3),
        (0.0, 0.33),
        (0.2, 0.1),
    ] {
        let a = t.to_pixel(x, y);
        let b = k.to_pixel(x, y);
        worst = worst.max((a.0 - b.0).hypot(a.1 - b.1));
    }
    assert!(worst < 1.5, "distortion mapping differs by {worst} px");

    // Pixel → world on the launch plane (the first image's sheet): dots at
    // true positions must come back at their true distances from dot 0.
    let first = &cams[0];
    for &(c, r) in &[(0u32, 0u32), (8, 0), (0, 5), (8, 5), (4, 3)] {
        let (xg, yg) = (f64::from(c) * SPACING_M, f64::from(r) * SPACING_M);
        let (u, v) = first.project(xg, yg).unwrap();
        let (x, h) = rep.calibration.pixel_to_world(u, v).unwrap();
        // World: x right, height up; the sheet's rows run down the image.
        assert!((x - xg).abs() < 5e-4, "dot ({c},{r}): x {x} vs {xg}");
        assert!(
            (h + yg).abs() < 5e-4,
            "dot ({c},{r}): height {h} vs {}",
            -yg
        );
    }
    assert!(rep.px_per_m_at_origin > 1200.0 && rep.px_per_m_at_origin < 1450.0);

    // Saved and loaded, it maps the same.
    let path = dir.path().join("grid.toml");
    rep.calibration.save(&path).unwrap();
    let back = Calibration::load(path.to_str().unwrap(), None).unwrap();
    let (u, v) = first.project(0.12, 0.09).unwrap();
    let a = rep.calibration.pixel_to_world(u, v).unwrap();
    let b = back.pixel_to_world(u, v).unwrap();
    assert!((a.0 - b.0).abs() < 1e-9 && (a.1 - b.1).abs() < 1e-9);
}

#[test]
fn grid_origin_can_be_the_launch_point() {
    let dir = tempfile::tempdir().unwrap();
    let cams = write_images(dir.path());
    // The launch point: 4.5 spacings along, at the bottom row of dots.
    let (xl, yl) = (4.5 * SPACING_M, 5.0 * SPACING_M);
    let (u0, v0) = cams[0].project(xl, yl).unwrap();
    let opts = GridOptions {
        cols: COLS,
        rows: ROWS,
        spacing_m: SPACING_M,
        origin_px: Some((u0, v0)),
    };
    let rep = calibrate_grid_folder(dir.path(), &opts).unwrap();
    let (x, h) = rep.calibration.pixel_to_world(u0, v0).unwrap();
    assert!(x.abs() < 1e-6 && h.abs() < 1e-6);
    // The top row of dots is 5 spacings above the launch point.
    let (u, v) = cams[0].project(xl, 0.0).unwrap();
    let (x, h) = rep.calibration.pixel_to_world(u, v).unwrap();
    assert!(
        x.abs() < 5e-4 && (h - 5.0 * SPACING_M).abs() < 5e-4,
        "{x} {h}"
    );
}

#[test]
fn too_few_grid_images_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let k = true_intrinsics();
    let img = render(&plane_camera(&k, &poses()[0]));
    ballstriker::vision::image_io::write(&dir.path().join("a.png"), &img).unwrap();
    let blank = Mat::new_rows_cols_with_default(H, W, CV_8UC1, Scalar::all(200.0)).unwrap();
    ballstriker::vision::image_io::write(&dir.path().join("b.png"), &blank).unwrap();
    let opts = GridOptions {
        cols: COLS,
        rows: ROWS,
        spacing_m: SPACING_M,
        origin_px: None,
    };
    let e = calibrate_grid_folder(dir.path(), &opts)
        .unwrap_err()
        .to_string();
    assert!(e.contains("found in 1 image") && e.contains("b.png"), "{e}");
}

#[test]
fn cli_calibrate_grid_and_ruler() {
    let dir = tempfile::tempdir().unwrap();
    write_images(dir.path());
    let out = dir.path().join("calibrations").join("bench.toml");
    let o = Command::cargo_bin("ballstriker")
        .unwrap()
        .args(["--json", "calibrate", "grid", "--images"])
        .arg(dir.path())
        .args(["--cols", "9", "--rows", "6", "--spacing-m", "0.03", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(j["rms_reprojection_px"].as_f64().unwrap() < 0.5, "{j}");
    assert_eq!(j["images_used"].as_u64(), Some(7));
    // Loaded by name from the calibrations folder next to the working directory.
    let cal = Calibration::load("bench", Some(&dir.path().join("calibrations"))).unwrap();
    assert_eq!(cal.kind(), "grid");

    // The ruler: launch point and a point 1 m straight above it.
    let ruler = dir.path().join("ruler.json");
    let o = Command::cargo_bin("ballstriker")
        .unwrap()
        .args([
            "--json",
            "calibrate",
            "ruler",
            "--p1",
            "320,455",
            "--p2",
            "320,255",
            "--distance-m",
            "1.0",
            "--out",
        ])
        .arg(&ruler)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!((j["px_per_m"].as_f64().unwrap() - 200.0).abs() < 1e-9);
    let cal = Calibration::load(ruler.to_str().unwrap(), None).unwrap();
    let (x, h) = cal.pixel_to_world(340.0, 355.0).unwrap();
    assert!((x - 0.1).abs() < 1e-12 && (h - 0.5).abs() < 1e-12);

    // Bad input: status 2 and one line.
    let o = Command::cargo_bin("ballstriker")
        .unwrap()
        .args([
            "calibrate",
            "ruler",
            "--p1",
            "320,455",
            "--p2",
            "320,455",
            "--distance-m",
            "1.0",
            "--out",
        ])
        .arg(&ruler)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    let o = Command::cargo_bin("ballstriker")
        .unwrap()
        .args([
            "calibrate",
            "ruler",
            "--p1",
            "320;455",
            "--p2",
            "320,255",
            "--distance-m",
            "1.0",
            "--out",
        ])
        .arg(&ruler)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--p1"));
}

/// Regenerate `tests/fixtures/vision/grid/` (the rendered sheet in the seven
/// poses above): `cargo test --test vision_calib -- --ignored write_grid_fixtures`.
#[test]
#[ignore]
fn write_grid_fixtures() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/vision/grid");
    std::fs::create_dir_all(&dir).unwrap();
    write_images(&dir);
}

#[test]
fn grid_fixtures_calibrate() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/vision/grid");
    let opts = GridOptions {
        cols: COLS,
        rows: ROWS,
        spacing_m: SPACING_M,
        origin_px: None,
    };
    let rep = calibrate_grid_folder(&dir, &opts).unwrap();
    assert_eq!(rep.per_image_rms_px.len(), 7);
    assert!(
        rep.rms_reprojection_px < 0.5,
        "rms {}",
        rep.rms_reprojection_px
    );
}
