//! The physics commands through the real binary.
use assert_cmd::Command;
use serde_json::Value;

use crate::support::run_json;

#[test]
fn predict_reproduces_model_md() {
    let v = run_json(&[
        "predict",
        "--v0",
        "7.25",
        "--strike-height",
        "0.5",
        "--set",
        "ball.drag_coefficient=0.5",
    ]);
    assert!((v["apex_time_s"].as_f64().unwrap() - 0.60946).abs() < 1e-5);
    assert!((v["apex_height_m"].as_f64().unwrap() - 2.00061).abs() < 1e-5);
    assert!((v["strike_time_s"].as_f64().unwrap() - 1.18217).abs() < 1e-5);
    assert!((v["strike_speed_mps"].as_f64().unwrap() - 4.90349).abs() < 1e-5);
}

#[test]
fn predict_below_apex_fails_with_status_2() {
    let out = Command::cargo_bin("ballstriker")
        .unwrap()
        .args(["predict", "--v0", "1.0", "--strike-height", "0.5", "--json"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(err.contains("never reaches"), "{err}");
}

#[test]
fn flight_with_zero_drag_is_the_vacuum_range() {
    let v = run_json(&[
        "flight",
        "--speed",
        "6",
        "--elevation-deg",
        "30",
        "--height",
        "0.8",
        "--set",
        "ball.drag_coefficient=0",
    ]);
    let exact = ballstriker::model::ball::vacuum_range_m(6.0, 30.0, 0.8, 9.807);
    assert!((v["range_m"].as_f64().unwrap() - exact).abs() < 1e-9 * exact);
}

#[test]
fn model_gives_matrices_of_the_right_shape() {
    let v = run_json(&["model", "--tilt-rad", "0.7853981633974483"]);
    assert_eq!(v["mass_matrix"].as_array().unwrap().len(), 2);
    assert_eq!(v["a"].as_array().unwrap().len(), 4);
    assert_eq!(v["a"][0].as_array().unwrap().len(), 4);
    assert_eq!(v["b"].as_array().unwrap().len(), 4);
    assert_eq!(v["b"][0].as_array().unwrap().len(), 2);
    assert!((v["gravity_nm"][1].as_f64().unwrap() + 0.300).abs() < 0.002);
}

#[test]
fn bad_arguments_and_bad_profiles_exit_2() {
    for args in [
        vec!["predict"],
        vec!["predict", "--v0", "abc"],
        vec!["--set", "ball.mass_kg=-1", "predict", "--v0", "7"],
        vec!["--profile", "/nonexistent/x.toml", "predict", "--v0", "7"],
        vec![
            "flight",
            "--speed",
            "6",
            "--elevation-deg",
            "120",
            "--height",
            "1",
        ],
        vec!["profile", "check", "no-such-profile"],
    ] {
        let out = Command::cargo_bin("ballstriker")
            .unwrap()
            .args(&args)
            .output()
            .unwrap();
        assert_eq!(
            out.status.code(),
            Some(2),
            "{args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        assert!(!String::from_utf8_lossy(&out.stderr).contains("panicked"));
    }
}

#[test]
fn profile_show_and_check() {
    let v = run_json(&["profile", "show", "--set", "ball.mass_kg=0.003"]);
    assert_eq!(v["ball"]["mass_kg"].as_f64(), Some(0.003));
    let v = run_json(&["profile", "check", "rpi-2006"]);
    assert_eq!(v["ok"], Value::Bool(true));
}
