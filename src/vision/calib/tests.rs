use super::*;

#[test]
fn ruler_maths_upright() {
    // Launch point at (320, 450), a point 1 m above it at (320, 250): 200 px/m.
    let r = RulerCalibration::new((320.0, 450.0), (320.0, 250.0), 1.0).unwrap();
    assert!((r.px_per_m - 200.0).abs() < 1e-12);
    let (x, h) = r.pixel_to_world(340.0, 350.0);
    assert!((x - 0.1).abs() < 1e-12, "x {x}");
    assert!((h - 0.5).abs() < 1e-12, "h {h}");
    let (u, v) = r.world_to_pixel(0.1, 0.5);
    assert!((u - 340.0).abs() < 1e-9 && (v - 350.0).abs() < 1e-9);
}

#[test]
fn ruler_maths_rotated_camera() {
    // Camera rolled so that "up" points up and to the right at 30°.
    let a = 30f64.to_radians();
    let p1 = (100.0, 400.0);
    let p2 = (100.0 + 300.0 * a.sin(), 400.0 - 300.0 * a.cos());
    let r = RulerCalibration::new(p1, p2, 1.5).unwrap();
    assert!((r.px_per_m - 200.0).abs() < 1e-9);
    assert!((r.pixel_to_world(p2.0, p2.1).1 - 1.5).abs() < 1e-12);
    // A point 0.2 m to the right of the launch point, along the roll.
    let (u, v) = (p1.0 + 40.0 * a.cos(), p1.1 + 40.0 * a.sin());
    let (x, h) = r.pixel_to_world(u, v);
    assert!((x - 0.2).abs() < 1e-12 && h.abs() < 1e-12, "{x} {h}");
}

#[test]
fn ruler_rejects_bad_input() {
    assert!(RulerCalibration::new((1.0, 1.0), (1.0, 1.2), 1.0).is_err());
    assert!(RulerCalibration::new((1.0, 1.0), (1.0, 100.0), 0.0).is_err());
    assert!(RulerCalibration::new((1.0, f64::NAN), (1.0, 100.0), 1.0).is_err());
}

#[test]
fn profile_camera_projects_launch_point_near_bottom_centre() {
    let p = crate::profile::parse(crate::profile::EMBEDDED_DEFAULT, "t")
        .unwrap()
        .profile;
    let cam = PlaneCamera::from_profile(&p.camera).unwrap();
    let (u, v) = cam.project(0.0, 0.0).unwrap();
    assert!((u - 319.5).abs() < 1e-9);
    assert!(v > 0.8 * 480.0 && v < 480.0, "v {v}");
    let (x, h) = cam.unproject(u + 10.0, v - 100.0).unwrap();
    let back = cam.project(x, h).unwrap();
    assert!((back.0 - u - 10.0).abs() < 1e-9 && (back.1 - v + 100.0).abs() < 1e-9);
}

#[test]
fn undistort_inverts_distort() {
    let i = Intrinsics {
        fx_px: 700.0,
        fy_px: 705.0,
        cx_px: 320.0,
        cy_px: 240.0,
        distortion: [-0.25, 0.08, 0.001, -0.0007, 0.0],
    };
    for &(x, y) in &[(0.0, 0.0), (0.3, -0.2), (-0.45, 0.33), (0.1, 0.4)] {
        let (xd, yd) = i.distort(x, y);
        let (xu, yu) = i.undistort(xd, yd).unwrap();
        assert!((xu - x).abs() < 1e-10 && (yu - y).abs() < 1e-10);
    }
}

fn assert_close(a: &Calibration, b: &Calibration) {
    fn walk(a: &serde_json::Value, b: &serde_json::Value) -> bool {
        use serde_json::Value as V;
        match (a, b) {
            (V::Number(x), V::Number(y)) => {
                let (x, y) = (x.as_f64().unwrap(), y.as_f64().unwrap());
                (x - y).abs() <= 1e-12 * x.abs().max(1.0)
            }
            (V::Array(x), V::Array(y)) => {
                x.len() == y.len() && x.iter().zip(y).all(|(p, q)| walk(p, q))
            }
            (V::Object(x), V::Object(y)) => {
                x.len() == y.len() && x.iter().all(|(k, v)| y.get(k).is_some_and(|w| walk(v, w)))
            }
            _ => a == b,
        }
    }
    let (va, vb) = (
        serde_json::to_value(a).unwrap(),
        serde_json::to_value(b).unwrap(),
    );
    assert!(walk(&va, &vb), "{va} != {vb}");
}

#[test]
fn save_and_load_round_trip_toml_and_json() {
    let dir = tempfile::tempdir().unwrap();
    let p = crate::profile::parse(crate::profile::EMBEDDED_DEFAULT, "t")
        .unwrap()
        .profile;
    let cams = [
        Calibration::Ruler(RulerCalibration::new((320.0, 450.0), (322.0, 250.0), 1.0).unwrap()),
        Calibration::from_profile(&p.camera).unwrap(),
    ];
    for (i, c) in cams.iter().enumerate() {
        for ext in ["toml", "json"] {
            let path = dir.path().join(format!("c{i}.{ext}"));
            c.save(&path).unwrap();
            assert_close(&Calibration::load(path.to_str().unwrap(), None).unwrap(), c);
        }
    }
    // By name from a calibrations folder.
    let named = dir.path().join("calibrations");
    cams[0].save(&named.join("bench.toml")).unwrap();
    assert_close(&Calibration::load("bench", Some(&named)).unwrap(), &cams[0]);
    assert!(matches!(
        Calibration::load("nope", Some(&named)),
        Err(VisionError::CalibrationNotFound { .. })
    ));
}

#[test]
fn a_point_beyond_the_plane_is_seen_smaller_and_nearer_the_centre() {
    let p = crate::profile::parse(crate::profile::EMBEDDED_DEFAULT, "<embedded>")
        .unwrap()
        .profile;
    let cam = PlaneCamera::from_profile(&p.camera).unwrap();
    let (x, h) = (0.3, 2.0);
    let on = cam.project(x, h).unwrap();
    assert_eq!(cam.project_beyond(x, h, 0.0), Some(on));
    let centre = cam.project(0.0, 1.1).unwrap();
    let far = cam.project_beyond(x, h, 0.1).unwrap();
    let near = cam.project_beyond(x, h, -0.1).unwrap();
    let dist = |p: (f64, f64)| (p.0 - centre.0).hypot(p.1 - centre.1);
    // 10 cm beyond a plane 3.5 m away: 3.5/3.6 of the offset from the centre.
    assert!((dist(far) / dist(on) - 3.5 / 3.6).abs() < 1e-9);
    assert!((dist(near) / dist(on) - 3.5 / 3.4).abs() < 1e-9);
    assert!((cam.depth_beyond_m(x, h, 0.1) - 3.6).abs() < 1e-12);
}
