//! Friction identification: the sweep on the simulated rig recovers the
//! profile's friction, the fit is ordinary least squares, bad CSVs are
//! rejected with their line, a cancelled sweep leaves zero voltage, and
//! `--save` keeps the profile's comments.
use assert_cmd::Command as Bin;
use ballstriker::ident::fit::{fit_direction, FrictionPoint};
use ballstriker::ident::save::{update_text, FrictionUpdate};
use ballstriker::ident::sweep::{run_sweep, Sweep, SweepConfig, SweepError};
use ballstriker::profile::{self, EMBEDDED_DEFAULT};
use ballstriker::rig::{AxisId, AxisMode, Command, Rig};
use ballstriker::sim::rig::{samples, SimOptions, SimRig};
use serde_json::Value;
use std::io::Write;

fn prof() -> ballstriker::profile::Profile {
    profile::parse(EMBEDDED_DEFAULT, "test").unwrap().profile
}

fn within(got: f64, want: f64, rel: f64) -> bool {
    ((got - want) / want).abs() <= rel
}

#[test]
fn sweep_recovers_profile_friction_both_axes() {
    let p = prof();
    for axis in [AxisId::Pan, AxisId::Tilt] {
        let mut rig = SimRig::new(&p, SimOptions::simulated(7)).unwrap();
        let mut sweep = Sweep::new(SweepConfig::for_axis(axis, &p), &p).unwrap();
        let t0 = rig.now_s();
        run_sweep(&mut rig, &mut sweep, |_| true, |_, _| {}).unwrap();
        let span = rig.now_s() - t0;
        // The tilt's seven voltages per direction take about twice the
        // pan's rig time.
        let most_s = match axis {
            AxisId::Pan => 60.0,
            AxisId::Tilt => 120.0,
        };
        assert!(span < most_s, "{axis:?} sweep took {span} s of rig time");
        let fit = sweep.fit(false).unwrap();
        let f = match axis {
            AxisId::Pan => &p.pan.friction,
            AxisId::Tilt => &p.tilt.friction,
        };
        let checks = [
            ("coulomb+", fit.positive.coulomb_nm, f.coulomb_positive_nm),
            (
                "viscous+",
                fit.positive.viscous_nm_s_per_rad,
                f.viscous_positive_nm_s_per_rad,
            ),
            ("coulomb-", fit.negative.coulomb_nm, f.coulomb_negative_nm),
            (
                "viscous-",
                fit.negative.viscous_nm_s_per_rad,
                f.viscous_negative_nm_s_per_rad,
            ),
        ];
        for (name, got, want) in checks {
            assert!(within(got, want, 0.05), "{axis:?} {name}: {got} vs {want}");
        }
        let b = sweep.breakaway_v();
        let want_b = match axis {
            AxisId::Pan => p.pan.friction.breakaway_voltage_v,
            AxisId::Tilt => p.tilt.friction.breakaway_voltage_v,
        };
        for v in b {
            let v = v.expect("break-away found");
            assert!(
                within(v, want_b, 0.15),
                "{axis:?} break-away {v} vs {want_b}"
            );
        }
    }
}

#[test]
fn fit_agrees_with_ols_computed_another_way() {
    // Points with noise; OLS by the normal equations solved with nalgebra's QR.
    let pts: Vec<FrictionPoint> = (0..9)
        .map(|i| {
            let v = 3.0 + 6.5 * i as f64;
            FrictionPoint {
                voltage_v: 3.0 + i as f64,
                torque_nm: 0.1339 + 0.0077 * v + 0.002 * ((i * 7 % 5) as f64 - 2.0),
                velocity_rad_s: v,
            }
        })
        .collect();
    let f = fit_direction(&pts, &[], true, 0.0, false).unwrap();
    let a = nalgebra::DMatrix::from_fn(pts.len(), 2, |r, c| {
        if c == 0 {
            1.0
        } else {
            pts[r].velocity_rad_s
        }
    });
    let y = nalgebra::DVector::from_iterator(pts.len(), pts.iter().map(|p| p.torque_nm));
    let x = a.clone().svd(true, true).solve(&y, 1e-14).unwrap();
    assert!(
        (f.intercept_nm - x[0]).abs() < 1e-9 * x[0].abs().max(1.0),
        "{} vs {}",
        f.intercept_nm,
        x[0]
    );
    assert!(
        (f.slope_nm_s_per_rad - x[1]).abs() < 1e-9,
        "{} vs {}",
        f.slope_nm_s_per_rad,
        x[1]
    );
    // R² the long way
    let my = y.mean();
    let ssr: f64 = (0..pts.len())
        .map(|i| (y[i] - x[0] - x[1] * pts[i].velocity_rad_s).powi(2))
        .sum();
    let sst: f64 = y.iter().map(|v| (v - my).powi(2)).sum();
    assert!((f.r_squared - (1.0 - ssr / sst)).abs() < 1e-9);
}

fn write_csv(text: &str) -> tempfile::NamedTempFile {
    let mut f = tempfile::NamedTempFile::new().unwrap();
    f.write_all(text.as_bytes()).unwrap();
    f
}

fn ident_fit(path: &std::path::Path) -> std::process::Output {
    Bin::cargo_bin("ballstriker")
        .unwrap()
        .args(["ident", "fit", "--axis", "pan", "--json", "--csv"])
        .arg(path)
        .output()
        .unwrap()
}

#[test]
fn ident_fit_on_csv_matches_torque_per_volt() {
    let k = (2.6f64 / 0.506) * 6.3 * 0.0216 * 0.1;
    let mut s = String::from("time_s,voltage_v,velocity_rad_s,comment\n");
    for (v, w) in [
        (3.0, 9.85),
        (5.0, 27.8),
        (7.0, 45.9),
        (9.0, 64.0),
        (-3.0, -8.3),
        (-5.0, -25.4),
        (-7.0, -42.4),
        (-9.0, -59.5),
    ] {
        s.push_str(&format!("0,{v},{w},x\n"));
    }
    let f = write_csv(&s);
    let out = ident_fit(f.path());
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let j: Value = serde_json::from_slice(&out.stdout).unwrap();
    // Recompute the positive fit by hand.
    let xs = [9.85, 27.8, 45.9, 64.0];
    let ys: Vec<f64> = [3.0, 5.0, 7.0, 9.0].iter().map(|v| v * k).collect();
    let mx = xs.iter().sum::<f64>() / 4.0;
    let my = ys.iter().sum::<f64>() / 4.0;
    let b = xs
        .iter()
        .zip(&ys)
        .map(|(x, y)| (x - mx) * (y - my))
        .sum::<f64>()
        / xs.iter().map(|x| (x - mx).powi(2)).sum::<f64>();
    let a = my - b * mx;
    let got_b = j["positive"]["viscous_nm_s_per_rad"].as_f64().unwrap();
    let got_a = j["positive"]["coulomb_nm"].as_f64().unwrap();
    assert!(
        (got_b - b).abs() < 1e-9 && (got_a - a).abs() < 1e-9,
        "{got_a} {got_b} vs {a} {b}"
    );
}

#[test]
fn bad_csvs_are_rejected_with_the_line() {
    let cases = [
        ("voltage_v,speed\n3,4\n", ":1:", "velocity_rad_s"),
        (
            "voltage_v,velocity_rad_s\n3,10\n4,abc\n5,30\n",
            ":3:",
            "abc",
        ),
        (
            "voltage_v,velocity_rad_s\n3,10\n4,20\n-3,-10\n-4,-20\n-5,-30\n",
            "",
            "positive",
        ),
        ("voltage_v,velocity_rad_s\n3,10\n4,20,99\n", ":3:", ""),
    ];
    for (text, line, word) in cases {
        let f = write_csv(text);
        let out = ident_fit(f.path());
        assert_eq!(out.status.code(), Some(2), "{text}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(line), "{err} (want {line})");
        assert!(err.contains(word), "{err} (want {word})");
        assert_eq!(err.trim().lines().count(), 1);
    }
    let out = ident_fit(std::path::Path::new("/nonexistent/points.csv"));
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn each_coast_records_as_many_windows_as_asked() {
    // A coast is cut into `coast_windows` bands of speed down to its floor:
    // every coast after a spin-up records that many points, each slower than
    // the last (a window that ran to the floor left no speed for a second).
    let p = prof();
    for n in [2, 3] {
        let mut cfg = SweepConfig::for_axis(AxisId::Tilt, &p);
        cfg.coast_windows = n;
        let voltages = cfg.voltages_v.len();
        let mut rig = SimRig::new(&p, SimOptions::simulated(7)).unwrap();
        let mut sweep = Sweep::new(cfg, &p).unwrap();
        run_sweep(&mut rig, &mut sweep, |_| true, |_, _| {}).unwrap();
        // Consecutive points at zero voltage are one coast's windows.
        let mut coasts: Vec<Vec<f64>> = Vec::new();
        let mut in_coast = false;
        for pt in sweep.points() {
            let coasting = pt.point.voltage_v.abs() < 1.0;
            if coasting && !in_coast {
                coasts.push(Vec::new());
            }
            if coasting {
                coasts.last_mut().unwrap().push(pt.point.velocity_rad_s);
            }
            in_coast = coasting;
        }
        assert_eq!(coasts.len(), 2 * voltages, "n = {n}: {coasts:?}");
        for c in &coasts {
            assert_eq!(c.len(), n, "n = {n}: a coast recorded {c:?}");
            assert!(
                c.windows(2).all(|w| w[1].abs() < w[0].abs()),
                "n = {n}: {c:?}"
            );
            assert!(c.iter().all(|v| v.abs() > 40.0), "n = {n}: {c:?}");
        }
        sweep.fit(false).unwrap();
    }
}

#[test]
fn a_tilt_sweep_holds_the_pan_with_its_servo_when_asked() {
    // While the tilt is driven open loop, the pan is idle by default and in
    // closed-loop hold with `hold_other`; the sweep runs to its end either way.
    let p = prof();
    for hold in [false, true] {
        let mut cfg = SweepConfig::for_axis(AxisId::Tilt, &p);
        cfg.hold_other = hold;
        let mut rig = SimRig::new(&p, SimOptions::simulated(7)).unwrap();
        let mut sweep = Sweep::new(cfg, &p).unwrap();
        let (mut driven, mut pan_modes) = (0usize, std::collections::BTreeSet::new());
        run_sweep(
            &mut rig,
            &mut sweep,
            |_| true,
            |_, t| {
                if let ballstriker::rig::Telemetry::Samples(s) = t {
                    for x in s {
                        if x.mode[1] == AxisMode::Voltage && x.voltage_v[1].abs() > 5.0 {
                            driven += 1;
                            pan_modes.insert(format!("{:?}", x.mode[0]));
                        }
                    }
                }
            },
        )
        .unwrap();
        assert!(driven > 1000, "{driven} driven samples");
        let want = if hold { AxisMode::Hold } else { AxisMode::Idle };
        assert_eq!(
            pan_modes.into_iter().collect::<Vec<_>>(),
            vec![format!("{want:?}")],
            "hold = {hold}"
        );
        sweep.fit(false).unwrap();
    }
}

#[test]
fn cancelling_mid_sweep_leaves_zero_voltage() {
    let p = prof();
    let mut rig = SimRig::new(&p, SimOptions::simulated(3)).unwrap();
    let mut sweep = Sweep::new(SweepConfig::for_axis(AxisId::Pan, &p), &p).unwrap();
    let r = run_sweep(&mut rig, &mut sweep, |s| s.points().len() < 2, |_, _| {});
    assert!(matches!(r, Err(SweepError::Aborted(_))), "{r:?}");
    let tel = rig.run_for(0.05).unwrap();
    let last = samples(&tel).last().copied().expect("samples");
    assert_eq!(last.voltage_v, [0.0, 0.0]);
    assert_eq!(last.torque_nm, [0.0, 0.0]);
    assert_eq!(last.mode, [AxisMode::Idle, AxisMode::Idle]);
    assert!(!last.armed);
}

#[test]
fn estop_mid_sweep_aborts_with_zero_voltage() {
    let p = prof();
    // Start a sweep, let it run 9 s, then e-stop.
    let mut rig = SimRig::new(&p, SimOptions::simulated(4)).unwrap();
    let mut sweep = Sweep::new(SweepConfig::for_axis(AxisId::Pan, &p), &p).unwrap();
    for c in sweep.start(rig.now_s()) {
        rig.send(c).unwrap();
    }
    let mut aborted = false;
    for k in 0..1500 {
        if k == 900 {
            rig.send(Command::EStop).unwrap();
        }
        for t in rig.run_for(0.01).unwrap() {
            for c in sweep.on_telemetry(&t) {
                rig.send(c).unwrap();
            }
        }
        if matches!(
            sweep.status(),
            ballstriker::ident::sweep::SweepStatus::Aborted(_)
        ) {
            aborted = true;
        }
        if aborted && k > 905 {
            break;
        }
    }
    let tel = rig.run_for(0.02).unwrap();
    let last = samples(&tel).last().copied().unwrap();
    assert_eq!(last.voltage_v, [0.0, 0.0]);
    assert!(last.tripped, "the e-stop stays latched");
    // Re-arming is refused until Rearm.
    rig.send(Command::Arm).unwrap();
    let tel = rig.run_for(0.01).unwrap();
    assert!(tel
        .iter()
        .any(|t| matches!(t, ballstriker::rig::Telemetry::Refused { .. })));
}

#[test]
fn save_keeps_comments_and_layout() {
    let u = FrictionUpdate {
        coulomb_positive_nm: 0.1351,
        viscous_positive_nm_s_per_rad: 0.00771,
        coulomb_negative_nm: 0.1402,
        viscous_negative_nm_s_per_rad: 0.00819,
        breakaway_voltage_v: Some(2.55),
    };
    let out = update_text(EMBEDDED_DEFAULT, "rpi-2006.toml", AxisId::Pan, &u).unwrap();
    let before: Vec<&str> = EMBEDDED_DEFAULT.lines().collect();
    let after: Vec<&str> = out.lines().collect();
    assert_eq!(before.len(), after.len(), "no lines added or removed");
    let changed: Vec<(usize, &&str)> = after
        .iter()
        .enumerate()
        .filter(|(i, l)| before[*i] != **l)
        .collect();
    assert_eq!(changed.len(), 5, "{changed:?}");
    for (i, l) in &changed {
        // the trailing comment on each changed line survives
        let old_comment = before[*i].split_once('#').map(|x| x.1.trim());
        assert_eq!(
            l.split_once('#').map(|x| x.1.trim()),
            old_comment,
            "line {i}: {l}"
        );
    }
    assert!(out.contains("coulomb_positive_nm = 0.1351"));
    assert!(out.contains("# The report contradicts itself here"));
    let p = profile::parse(&out, "x").unwrap().profile;
    assert_eq!(p.pan.friction.viscous_negative_nm_s_per_rad, 0.00819);
    assert_eq!(p.tilt.friction, prof().tilt.friction);
}

#[test]
fn cli_save_writes_atomically_with_backup() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("rig.toml");
    std::fs::write(&path, EMBEDDED_DEFAULT).unwrap();
    let logs = dir.path().join("logs");
    let out = Bin::cargo_bin("ballstriker")
        .unwrap()
        .env("BALLSTRIKER_LOGS", &logs)
        .args(["--profile"])
        .arg(&path)
        .args(["ident", "friction", "--axis", "pan", "--save", "--json"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let j: Value = serde_json::from_slice(&out.stdout).unwrap();
    let backup = j["saved"]["backup"].as_str().unwrap();
    assert_eq!(std::fs::read_to_string(backup).unwrap(), EMBEDDED_DEFAULT);
    let new = std::fs::read_to_string(&path).unwrap();
    assert_ne!(new, EMBEDDED_DEFAULT);
    // A saved value's comment says where it came from now, not where the
    // old value did; the keys it did not save keep theirs.
    let line = new
        .lines()
        .find(|l| l.trim_start().starts_with("coulomb_positive_nm"))
        .unwrap();
    assert!(
        line.contains("# [measured] ident friction --axis pan on sim,"),
        "{line}"
    );
    assert!(!new.contains("# [report] table 2.1, Fc1"), "{new}");
    assert!(
        new.contains("# [report]"),
        "the other keys keep their comments"
    );
    let changes = j["saved"]["changes"].as_array();
    assert!(changes.is_none() || !changes.unwrap().is_empty());
    profile::parse(&new, "saved").unwrap();
    // Identified against the simulated world, which the profile only
    // approximates: compare with the world's own friction.
    let c = j["positive"]["coulomb_nm"].as_f64().unwrap();
    let truth = j["truth"]["positive"]["coulomb_nm"].as_f64().unwrap();
    assert!(within(c, truth, 0.03), "{c} vs the world's {truth}");
    // the run log exists with its CSV of points
    let log = j["log"].as_str().unwrap();
    let csv = std::fs::read_to_string(std::path::Path::new(log).join("data.csv")).unwrap();
    assert!(csv.lines().count() >= 13, "{csv}");
}

#[test]
fn a_sweep_does_not_clear_a_latched_estop() {
    let p = prof();
    let mut rig = SimRig::new(&p, SimOptions::simulated(5)).unwrap();
    rig.send(Command::EStop).unwrap();
    rig.run_for(0.01).unwrap();
    let mut sweep = Sweep::new(SweepConfig::for_axis(AxisId::Pan, &p), &p).unwrap();
    let r = run_sweep(&mut rig, &mut sweep, |_| true, |_, _| {});
    match r {
        Err(SweepError::Aborted(why)) => assert!(why.contains("refused"), "{why}"),
        other => panic!("{other:?}"),
    }
    let tel = rig.run_for(0.02).unwrap();
    assert!(samples(&tel).all(|s| s.tripped && s.torque_nm == [0.0, 0.0]));
}

#[test]
fn ident_fit_fits_a_recorded_torque_column() {
    // A sweep's own CSV records the compensated torque: the fit must use it,
    // not recompute k·V (here the two differ by a constant 0.02 N·m).
    let k = (2.6f64 / 0.506) * 6.3 * 0.0216 * 0.1;
    let mut s = String::from("voltage_v,torque_nm,velocity_rad_s\n");
    for (v, w) in [(3.0, 10.0), (5.0, 28.0), (7.0, 46.0), (9.0, 64.0)] {
        s.push_str(&format!("{v},{},{w}\n", v * k - 0.02));
        s.push_str(&format!("{},{},{}\n", -v, -v * k + 0.02, -w));
    }
    let f = write_csv(&s);
    let out = ident_fit(f.path());
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let j: Value = serde_json::from_slice(&out.stdout).unwrap();
    let xs = [10.0, 28.0, 46.0, 64.0];
    let ys: Vec<f64> = [3.0, 5.0, 7.0, 9.0].iter().map(|v| v * k - 0.02).collect();
    let mx = xs.iter().sum::<f64>() / 4.0;
    let my = ys.iter().sum::<f64>() / 4.0;
    let b = xs
        .iter()
        .zip(&ys)
        .map(|(x, y)| (x - mx) * (y - my))
        .sum::<f64>()
        / xs.iter().map(|x| (x - mx).powi(2)).sum::<f64>();
    let a = my - b * mx;
    let got_a = j["positive"]["coulomb_nm"].as_f64().unwrap();
    assert!(
        (got_a - a).abs() < 1e-9,
        "{got_a} vs {a} (k·V would give {})",
        a + 0.02
    );
}

#[test]
fn a_sweep_above_the_servos_voltage_cap_is_refused() {
    // The tilt's torque limit (0.727 N·m) caps it at 10.397 V, below its 10.4 V maximum.
    let p = prof();
    let mut cfg = SweepConfig::for_axis(AxisId::Tilt, &p);
    cfg.voltages_v = vec![8.0, 9.0, 10.4];
    match Sweep::new(cfg, &p) {
        Err(SweepError::AboveMax { v, max, .. }) => {
            assert_eq!(v, 10.4);
            assert!((max - 0.727 / p.tilt.torque_per_volt_nm_per_v()).abs() < 1e-9);
        }
        other => panic!("expected a refusal, got {other:?}"),
    }
    // The default plan stays within the cap.
    assert!(Sweep::new(SweepConfig::for_axis(AxisId::Tilt, &p), &p).is_ok());
}

#[test]
fn a_sweep_aborts_on_a_tripped_sample_without_a_trip_message() {
    use ballstriker::rig::{Sample, Telemetry};
    let p = prof();
    let mut sweep = Sweep::new(SweepConfig::for_axis(AxisId::Pan, &p), &p).unwrap();
    let _ = sweep.start(0.0);
    let sample = |t: f64, armed: bool, tripped: bool| Sample {
        t_s: t,
        armed,
        tripped,
        ..Default::default()
    };
    let ok: Vec<Sample> = (0..10)
        .map(|i| sample(i as f64 * 1e-3, true, false))
        .collect();
    let _ = sweep.on_telemetry(&Telemetry::Samples(ok));
    assert!(matches!(
        sweep.status(),
        ballstriker::ident::sweep::SweepStatus::Running
    ));
    // The trip's own message was lost; the samples still show it.
    let cmds = sweep.on_telemetry(&Telemetry::Samples(vec![sample(0.011, false, true)]));
    assert!(
        matches!(sweep.status(), ballstriker::ident::sweep::SweepStatus::Aborted(r) if r.contains("tripped")),
        "{:?}",
        sweep.status()
    );
    assert!(cmds.contains(&Command::Disarm));
}

use crate::support::run_json as ident_json;

#[test]
fn friction_on_the_perturbed_world_is_recovered_beside_its_truth() {
    // Seeds 1-5, both axes, both directions: Coulomb within 3 % and viscous
    // within 5 % of the world's. (Seeds 2 and 3 missed 3 % on the tilt's
    // Coulomb before the sweep coasted after each spin-up, -6.6 % and -3.1 %;
    // seed 1's tilt positive Coulomb was at -3.0 % and seed 5's positive
    // viscous at +4.4 % until the plant located the free pan's reversals and
    // the energy balance averaged every term over the same pairs of edges.)
    let (coulomb_tol, viscous_tol) = (0.03, 0.05);
    for seed in ["1", "2", "3", "4", "5"] {
        for axis in ["pan", "tilt"] {
            friction_within(seed, axis, coulomb_tol, viscous_tol);
        }
    }
}

/// One `ident friction` run on the perturbed world: every coefficient within
/// its bound of the world's, and for the tilt its coasting windows and the
/// pan friction it charged reported.
fn friction_within(seed: &str, axis: &str, coulomb_tol: f64, viscous_tol: f64) {
    let v = ident_json(&["--seed", seed, "ident", "friction", "--axis", axis]);
    for dir in ["positive", "negative"] {
        let (est, truth) = (&v[dir], &v["truth"][dir]);
        for (key, tol) in [
            ("coulomb_nm", coulomb_tol),
            ("viscous_nm_s_per_rad", viscous_tol),
        ] {
            let (e, t) = (est[key].as_f64().unwrap(), truth[key].as_f64().unwrap());
            assert!(
                within(e, t, tol),
                "seed {seed} {axis} {dir} {key}: {e} vs truth {t}"
            );
        }
    }
    if axis == "tilt" {
        // The coasting windows (zero voltage, still turning fast), one
        // per voltage, are among the points in both directions.
        for dir in ["positive", "negative"] {
            let coasting = v[dir]["points"]
                .as_array()
                .unwrap()
                .iter()
                .filter(|p| {
                    p["voltage_v"].as_f64().unwrap().abs() < 1.0
                        && p["velocity_rad_s"].as_f64().unwrap().abs() > 30.0
                })
                .count();
            assert!(coasting >= 2, "{dir}: {coasting} coasting points");
        }
        let pf = &v["pan_friction"];
        assert!(pf["source"].as_str().unwrap().contains("this run"), "{pf}");
        let s = pf["sensitivity"]["plus_10_percent"]["positive"]["coulomb_rel_change"]
            .as_f64()
            .unwrap();
        assert!(s.abs() > 1e-4 && s.abs() < 0.2, "sensitivity {s}");
    }
}

#[test]
fn sweep_overrides_that_cannot_run_are_refused_by_name() {
    for (flag, value) in [
        ("--windows-per-voltage", "0"),
        ("--velocity-cap-rad-s", "-5"),
        ("--velocity-cap-rad-s", "nan"),
    ] {
        let logs = tempfile::tempdir().unwrap();
        let out = Bin::cargo_bin("ballstriker")
            .unwrap()
            .env("BALLSTRIKER_LOGS", logs.path())
            .args(["ident", "friction", "--axis", "tilt", flag, value])
            .output()
            .unwrap();
        assert!(!out.status.success(), "{flag} {value} was accepted");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(flag), "{flag} {value}: {err}");
    }
}
