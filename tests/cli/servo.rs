//! The closed-loop commands through the real binary, on the simulated rig.
use assert_cmd::Command;
use serde_json::Value;

use crate::support::run_json;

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
    // The tilt's default, model-based controller: rise ~0.18 s, within
    // ±2 mrad well inside 1 s.
    assert!(v["rise_time_s"].as_f64().unwrap() > 0.05 && v["rise_time_s"].as_f64().unwrap() < 3.0);
    assert!(v["settling_2mrad_s"].as_f64().unwrap() < 1.0, "{v}");
    assert!(v["peak_torque_nm"].as_f64().unwrap() <= 0.727 + 1e-9);
    assert_eq!(v["trips"].as_array().unwrap().len(), 0);
    assert!(
        v.get("loop_period_jitter_us").is_none(),
        "simulated time has no jitter"
    );
}

/// Issue #27, item 0: the pan's default controller (the model-based one)
/// settles a 0.5 rad step within ±2 mrad in at most 1 s with at most 5 %
/// overshoot on the perturbed world, seeds 1-5; the report's PID, kept as
/// the `pid` preset, sticks short and never comes within the band.
#[test]
fn pan_default_settles_a_half_radian_step_and_the_report_pid_does_not() {
    for seed in 1..=5 {
        let seed = seed.to_string();
        let v = run_json(&[
            "step",
            "--axis",
            "pan",
            "--target-rad",
            "0.5",
            "--seed",
            &seed,
        ]);
        assert_eq!(v["controller"], "model", "{v}");
        let settle = v["settling_2mrad_s"].as_f64();
        assert!(settle.is_some_and(|t| t <= 1.0), "seed {seed}: {v}");
        assert!(
            v["overshoot_pct"].as_f64().unwrap() <= 5.0,
            "seed {seed}: {v}"
        );
        assert!(v["peak_torque_nm"].as_f64().unwrap() <= 0.72 + 1e-9);
        assert_eq!(v["trips"].as_array().unwrap().len(), 0, "{v}");
    }
    let pid = run_json(&[
        "step",
        "--axis",
        "pan",
        "--target-rad",
        "0.5",
        "--seed",
        "2",
        "--controller",
        "pid",
    ]);
    assert_eq!(pid["controller"], "pid");
    assert!(pid["settling_2mrad_s"].is_null(), "{pid}");
    assert!(
        pid["steady_state_error_rad"].as_f64().unwrap() > 0.01,
        "{pid}"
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

/// Issue #24, item 5: the open-loop prediction tells a world that is not
/// the profile from one that is. On the exact world the residual sits at
/// the encoder's floor; on the perturbed one (same seed) its model error
/// is more than twice the exact world's, and validate names a parameter.
#[test]
fn validation_tells_a_perturbed_world_from_the_exact_one() {
    let run = |world: &str| {
        run_json(&[
            "--seed", "1", "--world", world, "validate", "--axis", "pan", "--test", "step",
        ])
    };
    let (exact, perturbed) = (run("exact"), run("perturbed"));
    let ratio = |v: &Value| v["prediction_over_floor"].as_f64().unwrap();
    let error = |v: &Value| v["prediction"]["model_error_rad"].as_f64().unwrap();
    assert!(ratio(&exact) < 1.2, "{exact}");
    assert!(ratio(&perturbed) > 1.2, "{perturbed}");
    assert!(
        error(&exact) < 0.5 * error(&perturbed),
        "{exact} {perturbed}"
    );
    let fits = perturbed["explained_by"].as_array().unwrap();
    assert_eq!(fits.len(), 4, "{perturbed}");
    let best = fits[0]["rms_rad"].as_f64().unwrap();
    assert!(
        best < perturbed["prediction"]["rms_rad"].as_f64().unwrap(),
        "{perturbed}"
    );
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

fn run_raw(args: &[&str], logs: &std::path::Path) -> std::process::Output {
    Command::cargo_bin("ballstriker")
        .unwrap()
        .env("BALLSTRIKER_LOGS", logs)
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn a_tracking_run_that_trips_reports_ok_false_and_exits_1() {
    let logs = tempfile::tempdir().unwrap();
    // The report's pan PID lags the sine by up to ~0.5 rad, right at the
    // default limit (whether it trips there depends on the tilt's hold): a
    // 0.3 rad limit makes the trip certain.
    let out = run_raw(
        &[
            "--set",
            "pan.following_error_limit_rad=0.3",
            "track",
            "--amplitude-rad",
            "0.5",
            "--freq-hz",
            "1",
            "--controller",
            "pid",
            "--json",
        ],
        logs.path(),
    );
    assert_eq!(
        out.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["ok"], Value::Bool(false));
    assert!(!v["trips"].as_array().unwrap().is_empty());
    // The error is taken over the tracking samples only: after the trip the
    // axis idles and its error would otherwise grow without bound.
    assert!(v["tracking_samples"].as_u64().unwrap() < 5000, "{v}");
    let ok = run_json(&["track", "--amplitude-rad", "0.5", "--freq-hz", "1"]);
    assert_eq!(ok["ok"], Value::Bool(true));
}

#[test]
fn the_world_is_drawn_reported_and_recorded() {
    let v = run_json(&["--seed", "4", "world"]);
    assert_eq!(v["kind"], "perturbed");
    assert_eq!(v["seed"], 4);
    let params = v["parameters"].as_array().unwrap();
    let keys: Vec<&str> = params.iter().map(|p| p["key"].as_str().unwrap()).collect();
    for k in [
        "pan.friction.coulomb_positive_nm",
        "ball.drag_coefficient",
        "camera.latency_s",
        "link_b.mass_kg",
    ] {
        assert!(keys.contains(&k), "{k} missing from {keys:?}");
    }
    for p in params {
        assert!(p["profile"].is_number() && p["world"].is_number(), "{p}");
    }
    let again = run_json(&["--seed", "4", "world"]);
    assert_eq!(v, again, "the same seed draws the same world");
    let exact = run_json(&["--world", "exact", "world"]);
    assert!(exact["parameters"].as_array().unwrap().is_empty());
    // Every command on the simulated rig records its world in the manifest.
    let logs = tempfile::tempdir().unwrap();
    let out = run_raw(
        &[
            "--seed",
            "4",
            "step",
            "--axis",
            "pan",
            "--target-rad",
            "0.2",
            "--duration-s",
            "1",
        ],
        logs.path(),
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let run = std::fs::read_dir(logs.path())
        .unwrap()
        .next()
        .unwrap()
        .unwrap()
        .path();
    let manifest: Value =
        serde_json::from_slice(&std::fs::read(run.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(manifest["extra"]["world"], v, "{manifest}");
}

#[test]
fn a_bad_world_file_names_its_file_line_and_key() {
    let dir = tempfile::tempdir().unwrap();
    let text = ballstriker::profile::EMBEDDED_DEFAULT.replace(
        "mass_kg = 0.0027            # [published]",
        "mass_kg = -0.0027            # [published]",
    );
    assert_ne!(text, ballstriker::profile::EMBEDDED_DEFAULT);
    let path = dir.path().join("bad-world.toml");
    std::fs::write(&path, text).unwrap();
    let logs = tempfile::tempdir().unwrap();
    let out = run_raw(&["--world", path.to_str().unwrap(), "world"], logs.path());
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("bad-world.toml:") && err.contains("ball.mass_kg"),
        "{err}"
    );
    assert_eq!(err.trim().lines().count(), 1, "{err}");
}

/// Rows of `file` logged so far by the one run in `logs` (0 before it starts).
fn logged_rows(logs: &std::path::Path, file: &str) -> usize {
    let Some(run) = std::fs::read_dir(logs)
        .ok()
        .and_then(|mut d| d.next())
        .and_then(|e| e.ok())
    else {
        return 0;
    };
    std::fs::read_to_string(run.path().join(file))
        .map(|t| t.lines().count().saturating_sub(1))
        .unwrap_or(0)
}

/// Start a wall-clock run, signal it after `after_s`, and read what it left.
fn signalled(
    args: &[&str],
    signal: &str,
    after_s: f64,
    min_data_rows: usize,
) -> (Option<i32>, Value, Value) {
    let logs = tempfile::tempdir().unwrap();
    let exe = assert_cmd::cargo::cargo_bin("ballstriker");
    let child = std::process::Command::new(exe)
        .env("BALLSTRIKER_LOGS", logs.path())
        .args(args)
        .arg("--json")
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Signal once the run has been going `after_s` and has logged rows: a
    // loaded machine can take seconds just to start the binary.
    let start = std::time::Instant::now();
    std::thread::sleep(std::time::Duration::from_secs_f64(after_s));
    while start.elapsed() < std::time::Duration::from_secs(60)
        && (logged_rows(logs.path(), "telemetry.csv") < 100
            || logged_rows(logs.path(), "data.csv") < min_data_rows)
    {
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    let ok = std::process::Command::new("kill")
        .args([&format!("-{signal}"), &child.id().to_string()])
        .status()
        .unwrap()
        .success();
    assert!(ok);
    let out = child.wait_with_output().unwrap();
    let v: Value = serde_json::from_slice(&out.stdout).unwrap_or(Value::Null);
    let run = std::fs::read_dir(logs.path())
        .unwrap()
        .next()
        .unwrap()
        .unwrap()
        .path();
    let manifest: Value =
        serde_json::from_slice(&std::fs::read(run.join("manifest.json")).unwrap()).unwrap();
    (out.status.code(), v, manifest)
}

#[test]
fn signals_stop_a_wall_clock_run_at_zero_torque_and_log_it() {
    for (signal, status) in [("INT", 130), ("TERM", 143), ("HUP", 129)] {
        let (code, v, manifest) = signalled(
            &[
                "--realtime",
                "step",
                "--axis",
                "pan",
                "--target-rad",
                "0.3",
                "--duration-s",
                "20",
            ],
            signal,
            3.5,
            120,
        );
        assert_eq!(code, Some(status), "{signal}: {v}");
        assert_eq!(v["ok"], Value::Bool(false));
        assert_eq!(v["last_armed"], Value::Bool(false), "{v}");
        assert_eq!(v["last_torque_nm"], serde_json::json!([0.0, 0.0]), "{v}");
        assert!(v["rows"].as_u64().unwrap() > 100, "{v}");
        assert_eq!(manifest["status"], "interrupted", "{manifest}");
        assert!(manifest["end"].is_string());
    }
    let (code, v, manifest) = signalled(
        &["--realtime", "ident", "friction", "--axis", "pan"],
        "TERM",
        4.0,
        0,
    );
    assert_eq!(code, Some(143), "{v}");
    assert_eq!(manifest["status"], "interrupted", "{manifest}");
}

#[test]
fn strike_reports_one_strike_and_learns_from_it() {
    let logs = tempfile::tempdir().unwrap();
    let strike = |extra: &[&str]| {
        let out = Command::cargo_bin("ballstriker")
            .unwrap()
            .env("BALLSTRIKER_LOGS", logs.path())
            .args(["--world", "exact", "--seed", "5"])
            .args(["strike", "--target-m", "2.0", "--json"])
            .args(extra)
            .output()
            .unwrap();
        let v: Value = serde_json::from_slice(&out.stdout).unwrap_or(Value::Null);
        (
            out.status.code(),
            v,
            String::from_utf8_lossy(&out.stderr).to_string(),
        )
    };
    let (code, v, err) = strike(&[]);
    assert!(v.is_object(), "{err}");
    for k in [
        "hit",
        "landing_m",
        "error_m",
        "lateral_error_m",
        "predicted_strike_time_s",
        "planned_contact_height_m",
        "contact",
        "contact_time_s",
        "v0_est_mps",
        "tilt_rad",
        "pan_speed_rad_s",
        "plan_latency_ms",
        "abort_reason",
    ] {
        assert!(v.get(k).is_some(), "{k} missing: {v}");
    }
    assert!(v["abort_reason"].is_null(), "{v}");
    // The run's raw telemetry: the loop's samples at 100 Hz from the start.
    let raw = std::fs::read_to_string(
        std::path::Path::new(v["log"].as_str().unwrap()).join("telemetry.csv"),
    )
    .unwrap();
    assert!(
        raw.lines().count() > 200,
        "{} telemetry rows",
        raw.lines().count()
    );
    // The camera's trace: every frame the sequence took, the ball's
    // detections among them, up to the plan and beyond.
    let frames = |v: &Value| {
        let text = std::fs::read_to_string(
            std::path::Path::new(v["log"].as_str().unwrap()).join("frames.csv"),
        )
        .unwrap();
        let mut lines = text.lines();
        assert_eq!(
            lines.next(),
            Some("camera,index,t_host_s,x_m,h_m,row_delay_s")
        );
        lines
            .map(|l| {
                let f: Vec<&str> = l.split(',').collect();
                assert_eq!(f.len(), 6, "{l}");
                (
                    f[0].to_string(),
                    f[4].parse::<f64>().ok().filter(|h| h.is_finite()),
                )
            })
            .collect::<Vec<_>>()
    };
    let seen = frames(&v);
    let found = seen.iter().filter(|(c, h)| c == "1" && h.is_some()).count();
    assert!(found >= 6, "{found} detections in {seen:?}");
    assert!(seen.iter().all(|(c, _)| c == "1"), "{seen:?}");
    // Seed 5's ball falls within the face's reach: it is hit.
    assert_eq!(v["hit"], Value::Bool(true), "{v}");
    assert_eq!(code, Some(0));
    let v0 = v["v0_est_mps"].as_f64().unwrap();
    // The world's truth is in the report beside the record (not in it).
    assert!(v.get("v0_true_mps").is_none(), "{v}");
    let truth = v["truth"]["v0_true_mps"].as_f64().unwrap();
    assert!((v0 - truth).abs() < 0.01 * truth, "{v0} vs {truth}");
    // The corrections were saved; the next strike starts from them.
    let saved: Value = serde_json::from_str(
        &std::fs::read_to_string(logs.path().join("strike-corrections.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(saved["strikes_learned"], 1);
    let e = v["error_m"].as_f64().unwrap();
    let learned = saved["corrections"]["range_m"].as_f64().unwrap();
    let k = crate::support::first_range_gain(&crate::support::embedded_profile());
    assert!((learned - k * e).abs() < 1e-9, "{learned} vs {e}");
    assert!(
        saved["sigma"]["range_m"].as_f64().unwrap() < 0.06,
        "{saved}"
    );
    let (_, again, _) = strike(&[]);
    assert_eq!(again["corrections"], saved["corrections"], "{again}");
    let (_, reset, _) = strike(&["--reset-corrections"]);
    assert_eq!(reset["corrections"]["range_m"], 0.0);
    // One camera cannot read the offset along its line of sight; with the
    // second the plan uses its reading.
    assert!(reset["measured_offset_m"].is_null(), "{reset}");
    let (code, two, err) = strike(&["--cameras", "2", "--reset-corrections"]);
    assert_eq!(code, Some(0), "{err}");
    assert_eq!(two["hit"], Value::Bool(true), "{two}");
    assert!(two["measured_offset_m"].is_f64(), "{two}");
    let seen = frames(&two);
    for cam in ["1", "2"] {
        let found = seen.iter().filter(|(c, h)| c == cam && h.is_some()).count();
        assert!(found >= 6, "camera {cam}: {found} detections in {seen:?}");
    }
    let (code, _, err) = strike(&["--cameras", "3"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("--cameras must be 1 or 2"), "{err}");
}

#[test]
fn an_unreachable_strike_target_exits_2_naming_the_range() {
    for args in [
        vec!["strike", "--target-m", "9"],
        vec!["sim", "strike", "--launches", "3", "--target-m", "9"],
    ] {
        let out = Command::cargo_bin("ballstriker")
            .unwrap()
            .args(&args)
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains("reaches") && err.contains(" to "), "{err}");
        assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    }
}

#[test]
fn sim_strike_reports_the_monte_carlo() {
    let v = run_json(&[
        "sim",
        "strike",
        "--launches",
        "6",
        "--target-m",
        "1.5",
        "--no-render",
        "--learn-strikes",
        "2",
    ]);
    for k in [
        "launches",
        "hits",
        "hit_rate",
        "reachable",
        "hit_rate_reachable",
        "landing_error_rms_m",
        "landing_error_rms_after_feedback_m",
        "landing_error_p95_m",
        "lateral_error_rms_m",
        "landing_error_2d_rms_after_feedback_m",
        "landing_error_2d_p95_m",
        "timing_error_rms_ms",
        "plan_latency_ms",
        "aborts",
        "wall_s",
        "strikes",
        "geometric_bound",
    ] {
        assert!(v.get(k).is_some(), "{k} missing: {v}");
    }
    assert_eq!(v["launches"], 6);
    // Without rendering no detector runs.
    assert!(v["detector"].is_null(), "{}", v["detector"]);
    assert_eq!(v["rendered"], false);
    assert_eq!(v["strikes"].as_array().unwrap().len(), 6);
    assert!(v["plan_latency_ms"]["median"].is_number());
    let g = v["geometric_bound"].as_f64().unwrap();
    assert!(g > 0.5 && g < 1.0, "{g}");
    // Each struck ball's 2-D error is its landing's distance from the
    // target point, from the world's range and lateral landing; the RMS
    // after the learning strikes is of those.
    let mut after = Vec::new();
    for (i, s) in v["strikes"].as_array().unwrap().iter().enumerate() {
        let t = &s["truth"];
        match (
            t["struck"].as_bool(),
            t["landing_range_m"].as_f64(),
            t["landing_lateral_m"].as_f64(),
        ) {
            (Some(true), Some(r), Some(l)) => {
                let e = s["landing_error_2d_m"].as_f64().unwrap();
                assert!((e - (r - 1.5).hypot(l)).abs() < 1e-9, "{s}");
                if i >= 2 {
                    after.push(e);
                }
            }
            _ => assert!(s["landing_error_2d_m"].is_null(), "{s}"),
        }
    }
    if !after.is_empty() {
        let rms = (after.iter().map(|e| e * e).sum::<f64>() / after.len() as f64).sqrt();
        let got = v["landing_error_2d_rms_after_feedback_m"].as_f64().unwrap();
        assert!((got - rms).abs() < 1e-9, "{got} vs {rms}");
    }
}

/// `strike.lateral_limit_m` lets go the balls the plan would send further
/// across the target line than it: each is an `off_line` abort that says
/// how far, and no strike is planned beyond it.
#[test]
fn a_lateral_limit_lets_go_the_balls_the_face_cannot_square() {
    let v = run_json(&[
        "sim",
        "strike",
        "--launches",
        "30",
        "--target-m",
        "2.0",
        "--no-render",
        "--set",
        "strike.lateral_limit_m=0.1",
    ]);
    let strikes = v["strikes"].as_array().unwrap();
    let mut let_go = 0;
    for s in strikes {
        if s["abort_kind"] == "off_line" {
            let_go += 1;
            let why = s["abort_reason"].to_string();
            assert!(
                why.contains("off the target line") && why.contains("10 cm"),
                "{why}"
            );
        } else if let Some(l) = s["plan"]["predicted_lateral_m"].as_f64() {
            assert!(l.abs() <= 0.1, "{s}");
        }
    }
    assert_eq!(
        v["aborts"]["off_line"].as_u64(),
        Some(let_go),
        "{}",
        v["aborts"]
    );
    assert!(let_go > 0, "no ball let go in 30 launches: {}", v["aborts"]);
    // Refused out of its range, naming the key.
    let out = Command::cargo_bin("ballstriker")
        .unwrap()
        .args(["sim", "strike", "--launches", "1", "--no-render"])
        .args(["--set", "strike.lateral_limit_m=-1"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("strike.lateral_limit_m"), "{err}");
}

#[test]
fn log_level_traces_to_stderr_and_refuses_unknown_levels() {
    let out = Command::cargo_bin("ballstriker")
        .unwrap()
        .args(["--log-level", "loud", "predict", "--v0", "6"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--log-level") && err.contains("loud"), "{err}");
    let logs = tempfile::tempdir().unwrap();
    let out = Command::cargo_bin("ballstriker")
        .unwrap()
        .env("BALLSTRIKER_LOGS", logs.path())
        .args(["--log-level", "info", "--json", "sim", "strike"])
        .args(["--launches", "1", "--no-render"])
        .output()
        .unwrap();
    assert!(out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("strike") && err.contains("tracking"), "{err}");
    // stdout stays one JSON object.
    let _: Value = serde_json::from_slice(&out.stdout).unwrap();
    // Without the flag, nothing is traced.
    let out = Command::cargo_bin("ballstriker")
        .unwrap()
        .env("BALLSTRIKER_LOGS", logs.path())
        .args(["--json", "sim", "strike", "--launches", "1", "--no-render"])
        .output()
        .unwrap();
    assert!(
        out.stderr.is_empty(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn strike_runs_write_the_plot_asked_for() {
    let logs = tempfile::tempdir().unwrap();
    for (name, args) in [
        (
            "one.png",
            vec![
                "--world",
                "exact",
                "--seed",
                "5",
                "strike",
                "--target-m",
                "2.0",
            ],
        ),
        (
            "many.svg",
            vec!["sim", "strike", "--launches", "2", "--no-render"],
        ),
    ] {
        let plot = logs.path().join(name);
        let out = Command::cargo_bin("ballstriker")
            .unwrap()
            .env("BALLSTRIKER_LOGS", logs.path().join("logs"))
            .arg("--plot")
            .arg(&plot)
            .arg("--json")
            .args(&args)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "{args:?}: {err}");
        let v: Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(v["plot"], plot.display().to_string(), "{args:?}: {v}");
        let len = std::fs::metadata(&plot).map_or(0, |m| m.len());
        assert!(len > 0, "{args:?}: no plot written");
    }
}

/// `sim strike --calibrate` in process: the launch point, drag and latency
/// run first on the world's rig, and the report gives each value beside
/// the profile's and the world's.
#[test]
fn sim_strike_calibrates_first_in_process() {
    let v = run_json(&[
        "--seed",
        "104",
        "sim",
        "strike",
        "--launches",
        "1",
        "--no-render",
        "--calibrate",
    ]);
    let cal = &v["calibration"];
    for key in [
        "camera.center_height_m",
        "camera.distance_m",
        "camera.latency_s",
        "ball.drag_coefficient",
    ] {
        let row = &cal[key];
        for f in ["value", "profile", "world", "error"] {
            assert!(row[f].is_number(), "{key}.{f}: {cal}");
        }
    }
    let lat = &cal["camera.latency_s"];
    assert!(lat["error"].as_f64().unwrap().abs() < 0.003, "{lat}");
    assert!(
        (lat["profile"].as_f64().unwrap() - lat["world"].as_f64().unwrap()).abs() > 0.003,
        "the profile already had the world's latency: {lat}"
    );
    assert_eq!(v["launches"].as_u64(), Some(1), "{v}");
}
