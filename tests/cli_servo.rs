//! The closed-loop commands through the real binary, on the simulated rig.
use assert_cmd::Command;
use serde_json::Value;

fn run_json(args: &[&str]) -> Value {
    let logs = tempfile::tempdir().unwrap();
    let out = Command::cargo_bin("ballstriker")
        .unwrap()
        .env("BALLSTRIKER_LOGS", logs.path())
        .args(args)
        .arg("--json")
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn step_reports_its_metrics() {
    let v = run_json(&[
        "step",
        "--axis",
        "tilt",
        "--target-rad",
        "0.7853981634",
        "--duration-s",
        "8",
    ]);
    for k in [
        "rise_time_s",
        "settling_time_s",
        "overshoot_pct",
        "steady_state_error_rad",
        "peak_torque_nm",
    ] {
        assert!(v[k].is_number(), "{k}: {v}");
    }
    assert!(v["rise_time_s"].as_f64().unwrap() > 0.2 && v["rise_time_s"].as_f64().unwrap() < 3.0);
    assert!(v["peak_torque_nm"].as_f64().unwrap() <= 0.727 + 1e-9);
    assert_eq!(v["trips"].as_array().unwrap().len(), 0);
    assert!(
        v.get("loop_period_jitter_us").is_none(),
        "simulated time has no jitter"
    );
}

#[test]
fn lqg_tracks_the_sine_and_pid_does_not() {
    let lqg = run_json(&[
        "track",
        "--amplitude-rad",
        "0.5",
        "--freq-hz",
        "1",
        "--controller",
        "lqg",
    ]);
    assert!(lqg["rms_error_rad"].as_f64().unwrap() < 0.01, "{lqg}");
    let pid = run_json(&[
        "--set",
        "pan.following_error_limit_rad=5",
        "track",
        "--amplitude-rad",
        "0.5",
        "--freq-hz",
        "1",
        "--controller",
        "pid",
    ]);
    assert!(
        pid["rms_error_rad"].as_f64().unwrap() > 10.0 * lqg["rms_error_rad"].as_f64().unwrap(),
        "{pid}"
    );
}

#[test]
fn trajectory_feasible_and_refused() {
    let ok = run_json(&[
        "trajectory",
        "--to-rad",
        "1.5",
        "--arrive-s",
        "0.6",
        "--velocity-rad-s",
        "5",
    ]);
    assert_eq!(ok["feasible"], Value::Bool(true));
    assert!(ok["peak_velocity_rad_s"].as_f64().unwrap() <= 7.877);
    assert!(ok["peak_accel_rad_s2"].as_f64().unwrap() <= 60.0);
    let no = run_json(&[
        "trajectory",
        "--to-rad",
        "3",
        "--arrive-s",
        "0.2",
        "--velocity-rad-s",
        "5",
    ]);
    assert_eq!(no["feasible"], Value::Bool(false));
    assert!(no["reason"].as_str().unwrap().contains("exceeds"));
    let t = no["nearest_feasible_arrive_s"].as_f64().unwrap();
    let again = run_json(&[
        "trajectory",
        "--to-rad",
        "3",
        "--arrive-s",
        &t.to_string(),
        "--velocity-rad-s",
        "5",
    ]);
    assert_eq!(again["feasible"], Value::Bool(true));
    let too_fast = run_json(&[
        "trajectory",
        "--to-rad",
        "1",
        "--arrive-s",
        "1",
        "--velocity-rad-s",
        "9",
    ]);
    assert_eq!(too_fast["feasible"], Value::Bool(false));
}

#[test]
fn validation_on_the_simulated_rig_agrees() {
    for (axis, test) in [("pan", "sine"), ("pan", "step"), ("tilt", "step")] {
        let v = run_json(&["validate", "--axis", axis, "--test", test]);
        assert!(
            v["position_rms_rad"].as_f64().unwrap() < 0.01,
            "{axis} {test}: {v}"
        );
    }
}

#[test]
fn bad_servo_arguments_exit_2() {
    for args in [
        vec!["step", "--axis", "roll", "--target-rad", "1"],
        vec![
            "step",
            "--axis",
            "tilt",
            "--target-rad",
            "1",
            "--controller",
            "lqg",
        ],
        vec!["step", "--axis", "pan", "--target-rad", "9"],
        vec!["track", "--amplitude-rad", "-1", "--freq-hz", "1"],
        vec!["validate", "--axis", "pan", "--test", "wobble"],
        vec![
            "--rig",
            "serial:/dev/ttyUSB9",
            "step",
            "--axis",
            "pan",
            "--target-rad",
            "0.1",
        ],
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
    }
}
