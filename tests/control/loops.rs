//! Closed loops on the full nonlinear pan-tilt model (coupling, gravity,
//! direction-dependent friction, stiction, encoder quantisation): the pan LQG
//! tracking a sinusoid while the tilt PID holds its set point, the report's
//! plain PID on the same task for comparison, a tilt step, and a property
//! test that no controller output exceeds its torque limit.
//!
//! The measured figures are printed; run with
//! `cargo test --test control_loops -- --nocapture` to see them.

use ballstriker::control::lqg::PanLqg;
use ballstriker::control::metrics::step_metrics;
use ballstriker::control::pid::{DerivativeOn, Pid};
use ballstriker::control::trajectory::{Quintic, Trajectory, TrajectoryPoint, MAX_SEGMENTS};
use ballstriker::model::dynamics::{JointState, PanTiltModel};
use ballstriker::profile::{self, Profile};
use proptest::prelude::*;
use std::f64::consts::FRAC_PI_4;

fn rig() -> (Profile, PanTiltModel) {
    let p = profile::parse(profile::EMBEDDED_DEFAULT, "test")
        .expect("embedded profile parses")
        .profile;
    let m = PanTiltModel::from_profile(&p);
    (p, m)
}

/// The encoder's reading of an axis, rad (whole counts, floored).
fn encoder_rad(model: &PanTiltModel, axis: usize, position_rad: f64) -> f64 {
    model.encoder_counts(axis, position_rad) as f64 * model.rad_per_count[axis]
}

const SINE: Trajectory = Trajectory::Sine {
    center_rad: 0.0,
    amplitude_rad: 0.5,
    freq_hz: 1.0,
    ramp_s: 0.5,
    duration_s: 5.0,
};

/// The pan's controller under test.
enum PanController {
    Lqg(Box<PanLqg>),
    Pid(Pid),
}

struct SineRun {
    rms_error_rad: f64,
    max_error_rad: f64,
    max_tilt_error_rad: f64,
    peak_torque_nm: f64,
}

/// Track SINE on the pan for its 5 s with the tilt held at its set point by
/// the tilt PID, measuring through the encoders.
fn run_sine(p: &Profile, model: &PanTiltModel, mut pan: PanController) -> SineRun {
    let period_s = p.servo.period_s;
    let tilt0 = FRAC_PI_4;
    let mut state = JointState::at(0.0, tilt0);
    let mut tilt = Pid::new(&p.control.pid_tilt.gains(), period_s);
    tilt.reset(encoder_rad(model, 1, tilt0));
    match &mut pan {
        PanController::Lqg(c) => c.reset(encoder_rad(model, 0, 0.0)),
        PanController::Pid(c) => c.reset(encoder_rad(model, 0, 0.0)),
    }
    let limits = [p.pan.torque_limit_nm, p.tilt.torque_limit_nm];
    let steps = (SINE.duration_s() / period_s).round() as usize;
    let (mut sum_sq, mut max_err, mut max_tilt_err, mut peak) = (0.0, 0.0_f64, 0.0_f64, 0.0_f64);
    for k in 0..steps {
        let t = k as f64 * period_s;
        let reference = SINE.sample(t);
        let pan_meas = encoder_rad(model, 0, state.position_rad[0]);
        let tilt_meas = encoder_rad(model, 1, state.position_rad[1]);
        let pan_torque = match &mut pan {
            PanController::Lqg(c) => c.update(pan_meas, reference, limits[0]),
            PanController::Pid(c) => c.update(reference.position_rad, pan_meas, limits[0]),
        };
        let tilt_torque = tilt.update(p.control.tilt_setpoint_rad, tilt_meas, limits[1]);
        peak = peak.max(pan_torque.abs());
        model.step(&mut state, [pan_torque, tilt_torque], period_s);
        let err = state.position_rad[0] - SINE.sample(t + period_s).position_rad;
        sum_sq += err * err;
        max_err = max_err.max(err.abs());
        max_tilt_err =
            max_tilt_err.max((state.position_rad[1] - p.control.tilt_setpoint_rad).abs());
    }
    SineRun {
        rms_error_rad: (sum_sq / steps as f64).sqrt(),
        max_error_rad: max_err,
        max_tilt_error_rad: max_tilt_err,
        peak_torque_nm: peak,
    }
}

fn pan_lqg(p: &Profile, model: &PanTiltModel) -> PanLqg {
    PanLqg::design(
        model,
        p.control.tilt_setpoint_rad,
        &p.control.lqr_pan,
        &p.control.kalman_pan,
        p.servo.period_s,
    )
    .expect("the profile's pan LQG designs")
}

#[test]
fn pan_lqg_tracks_a_sine_within_10_mrad_rms_and_beats_the_report_pid() {
    let (p, model) = rig();
    let lqg = pan_lqg(&p, &model);
    eprintln!("pan LQG gains: {:?}", lqg.gains());
    let lqg_run = run_sine(&p, &model, PanController::Lqg(Box::new(lqg)));
    // The report's pan PID: kp = 2, kd = 1, ki = 0.1 (the profile's pid_pan).
    assert_eq!(p.control.pid_pan.kp_nm_per_rad, 2.0);
    assert_eq!(p.control.pid_pan.kd_nm_s_per_rad, 1.0);
    assert_eq!(p.control.pid_pan.ki_nm_per_rad_s, 0.1);
    let pid_run = run_sine(
        &p,
        &model,
        PanController::Pid(Pid::new(&p.control.pid_pan.gains(), p.servo.period_s)),
    );
    let pid_err_run = run_sine(
        &p,
        &model,
        PanController::Pid(
            Pid::new(&p.control.pid_pan.gains(), p.servo.period_s)
                .with_derivative_on(DerivativeOn::Error),
        ),
    );
    for (name, r) in [
        ("LQG + friction/reference feed-forward", &lqg_run),
        ("PID kp=2 kd=1 ki=0.1, D on measurement", &pid_run),
        ("PID kp=2 kd=1 ki=0.1, D on error", &pid_err_run),
    ] {
        eprintln!(
            "sine 0.5 rad 1 Hz, 5 s: {name}: RMS error {:.6} rad, max {:.6} rad, peak torque {:.3} N·m, tilt max error {:.6} rad",
            r.rms_error_rad, r.max_error_rad, r.peak_torque_nm, r.max_tilt_error_rad
        );
    }
    assert!(
        lqg_run.rms_error_rad < 0.01,
        "LQG RMS {:.6} rad",
        lqg_run.rms_error_rad
    );
    assert!(lqg_run.rms_error_rad < pid_run.rms_error_rad);
    assert!(lqg_run.peak_torque_nm <= p.pan.torque_limit_nm);
}

#[test]
fn tilt_pid_step_to_quarter_turn_settles() {
    let (p, model) = rig();
    let gains = &p.control.pid_tilt;
    // The report's tilt PID: kp = 10, kd = 5.5, ki = 6.
    assert_eq!(
        (
            gains.kp_nm_per_rad,
            gains.kd_nm_s_per_rad,
            gains.ki_nm_per_rad_s
        ),
        (10.0, 5.5, 6.0)
    );
    let period_s = p.servo.period_s;
    let target = FRAC_PI_4;
    let mut state = JointState::at(0.0, 0.0);
    let mut tilt = Pid::new(&gains.gains(), period_s);
    tilt.reset(encoder_rad(&model, 1, 0.0));
    // The pan holds still with its LQG (the tilt's motion couples into it).
    let mut pan = pan_lqg(&p, &model);
    pan.reset(encoder_rad(&model, 0, 0.0));
    let hold = TrajectoryPoint::default();
    let duration_s = 10.0;
    let steps = (duration_s / period_s).round() as usize;
    let mut time_s = Vec::with_capacity(steps);
    let mut tilt_rad = Vec::with_capacity(steps);
    let mut tilt_torque_nm = Vec::with_capacity(steps);
    let mut max_pan_err = 0.0_f64;
    for k in 0..steps {
        let pan_torque = pan.update(
            encoder_rad(&model, 0, state.position_rad[0]),
            hold,
            p.pan.torque_limit_nm,
        );
        let tilt_torque = tilt.update(
            target,
            encoder_rad(&model, 1, state.position_rad[1]),
            p.tilt.torque_limit_nm,
        );
        model.step(&mut state, [pan_torque, tilt_torque], period_s);
        time_s.push((k + 1) as f64 * period_s);
        tilt_rad.push(state.position_rad[1]);
        tilt_torque_nm.push(tilt_torque);
        max_pan_err = max_pan_err.max(state.position_rad[0].abs());
    }
    let m = step_metrics(&time_s, &tilt_rad, &tilt_torque_nm, 0.0, target);
    eprintln!(
        "tilt step 0 → π/4, kp=10 kd=5.5 ki=6 p=150: rise (10–90 %) {:?} s, settling (2 %) {:?} s, overshoot {:.2} %, steady-state error {:.6} rad, peak torque {:.3} N·m, pan held within {:.6} rad",
        m.rise_time_s,
        m.settling_time_s,
        m.overshoot_pct,
        m.steady_state_error_rad,
        m.peak_torque_nm,
        max_pan_err
    );
    assert!(m.rise_time_s.is_some(), "the tilt never reached 90 %");
    let settle = m.settling_time_s.expect("the tilt settles within 2 %");
    assert!(settle < duration_s - 1.0, "settled only at {settle} s");
    let final_error = tilt_rad.last().map_or(f64::NAN, |y| y - target);
    assert!(
        final_error.abs() < 0.02 * target,
        "final error {final_error}"
    );
}

/// The plant with its pan friction (Coulomb and viscous, both directions)
/// scaled, while the controller keeps the identified values.
fn with_pan_friction_scaled(model: &PanTiltModel, scale: f64) -> PanTiltModel {
    let mut plant = *model;
    let f = &mut plant.friction[0];
    f.coulomb_positive_nm *= scale;
    f.coulomb_negative_nm *= scale;
    f.viscous_positive_nm_s_per_rad *= scale;
    f.viscous_negative_nm_s_per_rad *= scale;
    plant
}

#[test]
fn wrong_friction_model_leaves_no_steady_error() {
    let (p, model) = rig();
    let period_s = p.servo.period_s;
    // From rest to 1 rad/s in 0.5 s, then 1 rad/s for 3 s.
    let mut segments = [Quintic::default(); MAX_SEGMENTS];
    segments[0] = Quintic::join(0.0, 0.5, [0.0, 0.0, 0.0], [0.25, 1.0, 0.0]);
    segments[1] = Quintic {
        t0_s: 0.5,
        duration_s: 3.0,
        c: [0.25, 1.0, 0.0, 0.0, 0.0, 0.0],
    };
    let ramp = Trajectory::Piecewise { segments, count: 2 };
    let k_position = pan_lqg(&p, &model).gains().k[0];
    for scale in [0.5, 2.0] {
        let plant = with_pan_friction_scaled(&model, scale);
        let mut pan = pan_lqg(&p, &model);
        let mut tilt = Pid::new(&p.control.pid_tilt.gains(), period_s);
        let mut state = JointState::at(0.0, FRAC_PI_4);
        pan.reset(encoder_rad(&plant, 0, 0.0));
        tilt.reset(encoder_rad(&plant, 1, FRAC_PI_4));
        let steps = (3.5 / period_s).round() as usize;
        let (mut sum, mut n) = (0.0, 0usize);
        for k in 0..steps {
            let t = k as f64 * period_s;
            let u_pan = pan.update(
                encoder_rad(&plant, 0, state.position_rad[0]),
                ramp.sample(t),
                p.pan.torque_limit_nm,
            );
            let u_tilt = tilt.update(
                p.control.tilt_setpoint_rad,
                encoder_rad(&plant, 1, state.position_rad[1]),
                p.tilt.torque_limit_nm,
            );
            plant.step(&mut state, [u_pan, u_tilt], period_s);
            if t >= 2.5 {
                sum += state.position_rad[0] - ramp.sample(t + period_s).position_rad;
                n += 1;
            }
        }
        let mean_error = sum / n as f64;
        // What proportional feedback alone would leave: the friction error over Kp.
        let coulomb_error_nm = (scale - 1.0).abs() * model.friction[0].coulomb_positive_nm;
        let proportional_only_rad = coulomb_error_nm / k_position;
        eprintln!(
            "plant friction x{scale}: 1 rad/s ramp, mean error over the last second {mean_error:.2e} rad (proportional feedback alone: {proportional_only_rad:.2e}); disturbance estimate {:.4} N·m",
            pan.disturbance_nm()
        );
        assert!(
            mean_error.abs() < 0.2 * proportional_only_rad,
            "mean error {mean_error:e} rad"
        );
        let run = run_sine(
            &p,
            &plant,
            PanController::Lqg(Box::new(pan_lqg(&p, &model))),
        );
        eprintln!(
            "plant friction x{scale}: sine RMS error {:.6} rad, max {:.6} rad",
            run.rms_error_rad, run.max_error_rad
        );
        assert!(run.rms_error_rad < 0.01);
    }
}

fn pid_gains() -> impl Strategy<Value = profile::Pid> {
    (
        0.0..1e4f64,
        0.0..1e4f64,
        0.0..1e3f64,
        0.0..1e5f64,
        0.0..10.0f64,
    )
        .prop_map(|(kp, ki, kd, pole, ilim)| profile::Pid {
            kp_nm_per_rad: kp,
            ki_nm_per_rad_s: ki,
            kd_nm_s_per_rad: kd,
            derivative_pole_rad_s: pole,
            integrator_limit_nm: ilim,
        })
}

fn finite() -> impl Strategy<Value = f64> {
    prop_oneof![-10.0..10.0f64, -1e6..1e6f64, prop::num::f64::NORMAL]
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 128,
        // Integration tests have no lib.rs beside them for the regression file.
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    #[test]
    fn pid_output_never_exceeds_the_limit(
        gains in pid_gains(),
        new_gains in pid_gains(),
        limit in 0.0..5.0f64,
        samples in prop::collection::vec((finite(), finite()), 1..200),
    ) {
        let mut pid = Pid::new(&gains.gains(), 0.001);
        for (i, (reference, measured)) in samples.iter().enumerate() {
            if i == samples.len() / 2 {
                pid.set_gains(&new_gains.gains());
            }
            let u = pid.update(*reference, *measured, limit);
            prop_assert!(u.abs() <= limit, "{u} beyond ±{limit}");
        }
    }

    #[test]
    fn pan_lqg_output_never_exceeds_the_limit(
        q_position in 1e-3..1e8f64,
        q_velocity in 0.0..1e5f64,
        r_torque in 1e-4..1e3f64,
        sigma_torque in 1e-4..1.0f64,
        sigma_meas in 1e-6..1e-2f64,
        tilt in -3.2..3.2f64,
        limit in 0.0..5.0f64,
        samples in prop::collection::vec((finite(), finite(), finite(), finite()), 1..200),
    ) {
        let (p, model) = rig();
        let lqr = profile::LqrWeights { q_position, q_velocity, r_torque };
        let kalman = profile::KalmanWeights {
            process_torque_sigma_nm: sigma_torque,
            measurement_sigma_rad: sigma_meas,
        };
        let mut c = PanLqg::design(&model, tilt, &lqr, &kalman, p.servo.period_s)
            .map_err(|e| TestCaseError::fail(format!("design failed: {e}")))?;
        c.reset(0.0);
        for (measured, position_rad, velocity_rad_s, accel_rad_s2) in samples {
            let reference = TrajectoryPoint { position_rad, velocity_rad_s, accel_rad_s2 };
            let u = c.update(measured, reference, limit);
            prop_assert!(u.abs() <= limit, "{u} beyond ±{limit}");
        }
    }
}
