//! Synthetic recorded runs for the export tests and bench: one per plot kind,
//! written through `RunLog` exactly as the rig commands write them.
#![allow(dead_code)]

use ballstriker::export::{ManifestInfo, RunLog, RunStatus};
use serde_json::{json, Value};
use std::path::{Path, PathBuf};

pub fn info(extra: Value) -> ManifestInfo {
    ManifestInfo {
        profile_name: "rpi-2006".into(),
        profile_source: "<embedded>".into(),
        profile_sha256: "5e1f".repeat(16),
        profile_text: "[meta]\nname = \"rpi-2006\"\n".into(),
        gains: json!({"kp_nm_per_rad": 1.8, "ki_nm_per_rad_s": 0.4, "kd_nm_s_per_rad": 0.06}),
        command_line: vec!["ballstriker".into(), "test".into()],
        extra,
    }
}

/// Write rows through a RunLog and finish it.
pub fn record(
    logs: &Path,
    kind: &str,
    columns: &[&str],
    rows: &[Vec<f64>],
    result: Value,
) -> PathBuf {
    let mut run = RunLog::create(logs, kind, columns, info(json!({"synthetic": true}))).unwrap();
    for r in rows {
        run.row(r).unwrap();
    }
    run.set_result(result);
    run.finish(RunStatus::Completed).unwrap()
}

/// A damped second-order step (ζ = 0.45, ωn = 18 rad/s) from 0 to 1 rad at 0.2 s.
pub fn step_rows(n: usize) -> (Vec<Vec<f64>>, Value) {
    let dt = 2.0 / n as f64;
    let (zeta, wn) = (0.45f64, 18.0f64);
    let wd = wn * (1.0 - zeta * zeta).sqrt();
    let phi = (zeta / (1.0 - zeta * zeta).sqrt()).atan();
    let mut rows = Vec::with_capacity(n);
    let mut prev = 0.0;
    let (mut peak, mut t10, mut t90, mut settle) = (0.0f64, None, None, 0.0);
    for i in 0..n {
        let t = i as f64 * dt;
        let (r, p) = if t < 0.2 {
            (0.0, 0.0)
        } else {
            let tau = t - 0.2;
            let y = 1.0
                - (-zeta * wn * tau).exp() / (1.0 - zeta * zeta).sqrt()
                    * (wd * tau + (std::f64::consts::FRAC_PI_2 - phi)).sin();
            (1.0, y)
        };
        let v = if i == 0 { 0.0 } else { (p - prev) / dt };
        prev = p;
        let torque = (2.0 * (r - p) - 0.05 * v).clamp(-0.72, 0.72);
        rows.push(vec![t, r, p, v, torque]);
        if t >= 0.2 {
            peak = peak.max(p);
            if t10.is_none() && p >= 0.1 {
                t10 = Some(t);
            }
            if t90.is_none() && p >= 0.9 {
                t90 = Some(t);
            }
            if (p - 1.0).abs() > 0.02 {
                settle = t - 0.2 + dt;
            }
        }
    }
    let result = json!({
        "rise_time_s": t90.unwrap() - t10.unwrap(),
        "settling_time_s": settle,
        "overshoot_pct": (peak - 1.0) * 100.0,
    });
    (rows, result)
}

pub const STEP_COLUMNS: &[&str] = &["t_s", "ref_rad", "pos_rad", "vel_est_rad_s", "torque_nm"];

/// 1 Hz sinusoid tracking with 25 ms lag and 4 % amplitude loss.
pub fn track_rows(n: usize) -> Vec<Vec<f64>> {
    (0..n)
        .map(|i| {
            let t = i as f64 * 0.001;
            let w = std::f64::consts::TAU;
            let r = 0.5 * (w * t).sin();
            let p = 0.48 * (w * (t - 0.025)).sin();
            let v = 0.48 * w * (w * (t - 0.025)).cos();
            vec![t, r, p, v, 1.5 * (r - p) + 0.01 * v]
        })
        .collect()
}

pub const ENCODER_COLUMNS: &[&str] = &[
    "t_s",
    "pan_rad",
    "tilt_rad",
    "pan_vel_rad_s",
    "tilt_vel_rad_s",
    "pan_ref_rad",
    "tilt_ref_rad",
    "pan_torque_nm",
    "tilt_torque_nm",
];

pub fn encoder_rows(n: usize) -> Vec<Vec<f64>> {
    (0..n)
        .map(|i| {
            let t = i as f64 * 0.001;
            let pan_ref = if t < 0.5 { 0.0 } else { 1.2 };
            let tilt_ref = 0.6;
            let e = (-(t - 0.5).max(0.0) * 8.0).exp();
            let pan = if t < 0.5 { 0.0 } else { 1.2 * (1.0 - e) };
            let pan_v = if t < 0.5 { 0.0 } else { 9.6 * e };
            let tilt = 0.6 + 0.02 * (t * 30.0).sin();
            let tilt_v = 0.6 * (t * 30.0).cos();
            vec![
                t,
                pan,
                tilt,
                pan_v,
                tilt_v,
                pan_ref,
                tilt_ref,
                0.7 * e * (t >= 0.5) as i32 as f64,
                0.05 * (t * 30.0).sin(),
            ]
        })
        .collect()
}

pub const VALIDATION_COLUMNS: &[&str] = &[
    "t_s",
    "rig_pos_rad",
    "model_pos_rad",
    "rig_vel_rad_s",
    "model_vel_rad_s",
];

pub fn validation_rows(n: usize) -> Vec<Vec<f64>> {
    (0..n)
        .map(|i| {
            let t = i as f64 * 0.002;
            let model_v = 20.0 * (1.0 - (-t * 3.0).exp());
            let rig_v = 19.0 * (1.0 - (-t * 2.7).exp()) + 0.3 * (t * 90.0).sin();
            let model_p = 20.0 * (t - (1.0 - (-t * 3.0).exp()) / 3.0);
            let rig_p = 19.0 * (t - (1.0 - (-t * 2.7).exp()) / 2.7);
            vec![t, rig_p, model_p, rig_v, model_v]
        })
        .collect()
}

pub const FRICTION_COLUMNS: &[&str] = &["voltage_v", "torque_nm", "velocity_rad_s", "flagged"];

/// A voltage sweep on the pan: torque = 0.0699 N·m/V × V, steady velocity
/// from the profile's friction model; the lowest voltages are flagged.
pub fn friction_rows() -> (Vec<Vec<f64>>, Value) {
    let k = 0.0699225;
    let (cp, bp, cn, bn) = (0.1339, 0.0077, 0.1414, 0.0082);
    let mut rows = Vec::new();
    let mut v = -10.3f64;
    let mut i = 0;
    while v <= 10.31 {
        let tq = k * v;
        let vel = if tq > cp {
            (tq - cp) / bp
        } else if tq < -cn {
            (tq + cn) / bn
        } else {
            0.0
        };
        let wobble = 0.004 * ((i as f64) * 1.7).sin();
        let flagged = if v.abs() < 3.0 { 1.0 } else { 0.0 };
        rows.push(vec![v, tq + wobble, vel, flagged]);
        v += 0.1;
        i += 1;
    }
    let result = json!({
        "positive": {"coulomb_nm": cp, "viscous_nm_s_per_rad": bp},
        "negative": {"coulomb_nm": cn, "viscous_nm_s_per_rad": bn},
    });
    (rows, result)
}

pub const BALL_COLUMNS: &[&str] = &["t_s", "y_m", "fit_y_m"];

/// A vertical launch at 5.5 m/s with quadratic drag, seen at 60 frames/s.
pub fn ball_rows() -> (Vec<Vec<f64>>, Value) {
    // k = ρ·Cd·A / (2m) for a 40 mm, 2.7 g ball, Cd 0.5, air 1.2 kg/m³.
    let (g, k) = (
        9.81,
        1.2 * 0.5 * std::f64::consts::PI * 0.02 * 0.02 / (2.0 * 0.0027),
    );
    let simulate = |v0: f64, until: f64| {
        let (mut y, mut v, mut t) = (0.0f64, v0, 0.0);
        let dt = 1e-4;
        let mut out = Vec::new();
        let mut next = 0.0;
        while t <= until {
            if t >= next {
                out.push((t, y));
                next += 1.0 / 60.0;
            }
            let a = -g - k * v * v.abs();
            v += a * dt;
            y += v * dt;
            t += dt;
        }
        out
    };
    let truth = simulate(5.5, 1.1);
    let fit = simulate(5.46, 1.1);
    let rows = truth
        .iter()
        .zip(&fit)
        .enumerate()
        .map(|(i, ((t, y), (_, yf)))| {
            let noise = 0.006 * ((i as f64) * 2.3).sin();
            // A missed detection shows as NaN.
            let y = if i == 20 { f64::NAN } else { y + noise };
            vec![0.05 + t, y, *yf]
        })
        .collect();
    let result =
        json!({"v0_mps": 5.46, "t_launch_s": 0.05, "strike_time_s": 1.02, "strike_height_m": 0.3});
    (rows, result)
}

/// One recorded run per plot kind: (plot kind, run folder).
pub const STRIKE_COLUMNS: &[&str] = &[
    "strike",
    "hit",
    "error_m",
    "lateral_error_m",
    "correction_range_m",
];

/// 60 strikes: a 12 cm range bias the learned correction takes out at 30 %
/// a strike, ±3 cm of scatter, every seventh ball missed.
pub fn strike_rows() -> (Vec<Vec<f64>>, Value) {
    let mut corr = 0.0;
    let mut rows = Vec::new();
    for i in 0..60 {
        let scatter = 0.03 * ((i as f64) * 1.7).sin();
        let missed = i % 7 == 3;
        let e = 0.12 - corr + scatter;
        let (e, lat) = if missed {
            (f64::NAN, f64::NAN)
        } else {
            (e, 0.05 * ((i as f64) * 0.9).cos())
        };
        rows.push(vec![i as f64, if missed { 0.0 } else { 1.0 }, e, lat, corr]);
        if !missed {
            corr += 0.3 * e;
        }
    }
    (
        rows,
        json!({"learn_strikes": 20, "landing_error_rms_m": 0.05}),
    )
}

pub fn all_runs(logs: &Path) -> Vec<(&'static str, PathBuf)> {
    let (step, step_result) = step_rows(2000);
    let (friction, friction_result) = friction_rows();
    let (ball, ball_result) = ball_rows();
    let (strikes, strikes_result) = strike_rows();
    vec![
        (
            "encoders",
            record(
                logs,
                "console",
                ENCODER_COLUMNS,
                &encoder_rows(3000),
                Value::Null,
            ),
        ),
        (
            "step",
            record(logs, "step", STEP_COLUMNS, &step, step_result),
        ),
        (
            "track",
            record(
                logs,
                "track",
                STEP_COLUMNS,
                &track_rows(4000),
                json!({"phase_lag_s": 0.025}),
            ),
        ),
        (
            "validation",
            record(
                logs,
                "validation",
                VALIDATION_COLUMNS,
                &validation_rows(2500),
                Value::Null,
            ),
        ),
        (
            "friction",
            record(
                logs,
                "friction",
                FRICTION_COLUMNS,
                &friction,
                friction_result,
            ),
        ),
        (
            "ball-track",
            record(logs, "vision", BALL_COLUMNS, &ball, ball_result),
        ),
        (
            "strikes",
            record(logs, "strike", STRIKE_COLUMNS, &strikes, strikes_result),
        ),
    ]
}
