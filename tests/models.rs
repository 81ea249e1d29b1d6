//! The physical models against their closed forms and invariants.
use ballstriker::model::ball::{flight, vacuum_range_m, BallModel, FlightOptions};
use ballstriker::model::dynamics::{JointState, PanTiltModel};
use ballstriker::profile::{self, EMBEDDED_DEFAULT};
use std::f64::consts::PI;

fn model() -> PanTiltModel {
    PanTiltModel::from_profile(&profile::parse(EMBEDDED_DEFAULT, "t").unwrap().profile)
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-300)
}

/// Integrate the vertical launch numerically (RK4, fine step) to compare with E9–E13.
fn integrate_vertical(m: &BallModel, v0: f64, height: f64) -> (f64, f64, f64, f64) {
    let h = 1e-5;
    let (mut y, mut v, mut t) = (0.0f64, v0, 0.0f64);
    let acc = |v: f64| -m.gravity_mps2 - m.k_per_m * v.abs() * v;
    let (mut ta, mut ya) = (0.0, 0.0);
    loop {
        let (y0, v0_) = (y, v);
        let k1 = (v, acc(v));
        let k2 = (v + 0.5 * h * k1.1, acc(v + 0.5 * h * k1.1));
        let k3 = (v + 0.5 * h * k2.1, acc(v + 0.5 * h * k2.1));
        let k4 = (v + h * k3.1, acc(v + h * k3.1));
        y += h / 6.0 * (k1.0 + 2.0 * k2.0 + 2.0 * k3.0 + k4.0);
        v += h / 6.0 * (k1.1 + 2.0 * k2.1 + 2.0 * k3.1 + k4.1);
        t += h;
        if v0_ > 0.0 && v <= 0.0 {
            let f = v0_ / (v0_ - v);
            ta = t - h + f * h;
            ya = y0.max(y);
        }
        if v < 0.0 && y <= height {
            let f = (y0 - height) / (y0 - y);
            let ts = t - h + f * h;
            let vs = v0_ + f * (v - v0_);
            return (ta, ya, ts, -vs);
        }
    }
}

#[test]
fn closed_forms_agree_with_numerical_integration() {
    for &(c, v0, hz) in &[(0.5, 7.25, 0.5), (0.45, 6.8, 0.5), (0.4, 5.0, 0.2)] {
        let m = BallModel::new(0.0027, 0.040, c, 1.2, 9.807);
        let p = m.predict(v0, hz).unwrap();
        let (ta, ya, ts, vs) = integrate_vertical(&m, v0, hz);
        assert!(rel(p.apex_time_s, ta) < 1e-6, "{} vs {ta}", p.apex_time_s);
        assert!(
            rel(p.apex_height_m, ya) < 1e-6,
            "{} vs {ya}",
            p.apex_height_m
        );
        assert!(
            rel(p.strike_time_s, ts) < 1e-6,
            "{} vs {ts}",
            p.strike_time_s
        );
        assert!(
            rel(p.strike_speed_mps, vs) < 1e-5,
            "{} vs {vs}",
            p.strike_speed_mps
        );
        // the state function is consistent with the prediction
        let (y, v) = m.vertical_state(v0, p.strike_time_s);
        assert!((y - hz).abs() < 1e-9 && rel(-v, p.strike_speed_mps) < 1e-9);
    }
}

#[test]
fn predict_matches_model_md_to_1e9() {
    // MODEL.md's worked example, recomputed from E9–E13 written out independently.
    let (m_kg, d, c, rho, g, v0, yh) = (
        0.0027f64, 0.040f64, 0.5f64, 1.2f64, 9.807f64, 7.25f64, 0.5f64,
    );
    let k = rho * c * (PI * d * d / 4.0) / (2.0 * m_kg);
    let vt = (g / k).sqrt();
    let ta = (v0 / vt).atan() / (g * k).sqrt();
    let ya = (1.0 + v0 * v0 / (vt * vt)).ln() / (2.0 * k);
    let tsz = ta + (k * (ya - yh)).exp().acosh() / (g * k).sqrt();
    let vsz = vt * (1.0 - (-2.0 * k * (ya - yh)).exp()).sqrt();
    let p = BallModel::new(m_kg, d, c, rho, g).predict(v0, yh).unwrap();
    assert!(rel(p.apex_time_s, ta) < 1e-9);
    assert!(rel(p.apex_height_m, ya) < 1e-9);
    assert!(rel(p.strike_time_s, tsz) < 1e-9);
    assert!(rel(p.strike_speed_mps, vsz) < 1e-9);
}

#[test]
fn never_reaching_the_zone_is_an_error() {
    let m = BallModel::new(0.0027, 0.040, 0.45, 1.2, 9.807);
    assert!(m.predict(2.0, 1.0).is_err());
    assert!(m.predict(-1.0, 0.5).is_err());
    assert!(m.predict(f64::NAN, 0.5).is_err());
}

#[test]
fn flight_converges_and_matches_vacuum() {
    let m = BallModel::new(0.0027, 0.040, 0.45, 1.2, 9.807);
    for &(v, e, h) in &[
        (6.0, 30.0, 0.8),
        (8.0, 10.0, 0.8),
        (4.0, 60.0, 1.2),
        (5.0, -10.0, 1.0),
    ] {
        let a = flight(
            &m,
            v,
            e,
            h,
            FlightOptions {
                step_s: 1e-3,
                ..Default::default()
            },
        )
        .unwrap();
        let b = flight(
            &m,
            v,
            e,
            h,
            FlightOptions {
                step_s: 5e-4,
                ..Default::default()
            },
        )
        .unwrap();
        assert!(
            (a.range_m - b.range_m).abs() < 1e-6,
            "{} vs {}",
            a.range_m,
            b.range_m
        );
        assert!(a.range_error_bound_m < 1e-6);
    }
    let vac = BallModel::new(0.0027, 0.040, 0.0, 1.2, 9.807);
    for &(v, e, h) in &[(6.0, 30.0, 0.8), (3.0, 75.0, 0.1), (5.0, 0.0, 1.5)] {
        let r = flight(&vac, v, e, h, FlightOptions::default()).unwrap();
        let exact = vacuum_range_m(v, e, h, 9.807);
        assert!(rel(r.range_m, exact) < 1e-9, "{} vs {exact}", r.range_m);
    }
}

#[test]
fn drag_shortens_the_flight() {
    let m = BallModel::new(0.0027, 0.040, 0.45, 1.2, 9.807);
    let r = flight(&m, 6.0, 30.0, 0.8, FlightOptions::default()).unwrap();
    assert!(r.range_m < vacuum_range_m(6.0, 30.0, 0.8, 9.807));
    assert!(r.apex_height_m > 0.8);
}

#[test]
fn mass_matrix_is_spd_over_the_tilt_range() {
    let m = model();
    for i in 0..=720 {
        let th = -2.0 * PI + (i as f64) * PI / 180.0;
        let mm = m.mass_matrix(th);
        assert_eq!(mm[(0, 1)], mm[(1, 0)]);
        assert!(mm.cholesky().is_some(), "not SPD at {th}");
    }
}

#[test]
fn mass_matrix_matches_model_md_expressions() {
    let p = profile::parse(EMBEDDED_DEFAULT, "t").unwrap().profile;
    let m = PanTiltModel::from_profile(&p);
    let (a, b) = (&p.link_a, &p.link_b);
    let n = (2.6f64 / 0.506) * 6.3;
    let im = 9.2e-7;
    for &th in &[0.0, 0.3, PI / 4.0, 1.2, 2.5, -0.7] {
        let (s, c) = (th.sin(), th.cos());
        let m11 = a.izz_kg_m2
            + a.mass_kg * (a.com_x_m.powi(2) + a.com_y_m.powi(2))
            + im * n * n
            + b.ixx_kg_m2
            + b.mass_kg * (b.com_y_m.powi(2) + b.com_z_m.powi(2))
            + (b.izz_kg_m2 + b.mass_kg * b.com_x_m.powi(2)
                - b.ixx_kg_m2
                - b.mass_kg * b.com_z_m.powi(2))
                * c
                * c
            + (-2.0 * b.ixz_kg_m2 + 2.0 * b.mass_kg * b.com_x_m * b.com_z_m) * s * c;
        let m12 = (-b.ixy_kg_m2 + b.mass_kg * b.com_x_m * b.com_y_m) * s
            + (b.iyz_kg_m2 - b.mass_kg * b.com_y_m * b.com_z_m) * c;
        let m22 = b.iyy_kg_m2 + b.mass_kg * (b.com_x_m.powi(2) + b.com_z_m.powi(2)) + im * n * n;
        let mm = m.mass_matrix(th);
        assert!(
            (mm[(0, 0)] - m11).abs() < 1e-12
                && (mm[(0, 1)] - m12).abs() < 1e-12
                && (mm[(1, 1)] - m22).abs() < 1e-12,
            "{mm} vs {m11} {m12} {m22}"
        );
        let g2 = -b.mass_kg * 9.807 * (b.com_z_m * s + b.com_x_m * c);
        assert!((m.gravity_nm(th)[1] - g2).abs() < 1e-12);
    }
}

#[test]
fn coupling_is_consistent_with_the_mass_matrix() {
    // Power balance: for the unforced, frictionless system dE/dt = 0, which holds
    // iff θ̇ᵀ(½Ṁθ̇ − C) = 0. Check it pointwise with Ṁ by finite differences.
    let m = model().frictionless();
    for &(th, w1, w2) in &[
        (0.3, 2.0, -1.0),
        (1.1, -3.0, 4.0),
        (2.9, 0.5, 0.25),
        (-0.8, 7.0, 2.0),
    ] {
        let h = 1e-6;
        let mdot = (m.mass_matrix(th + h) - m.mass_matrix(th - h)) / (2.0 * h) * w2;
        let w = nalgebra::Vector2::new(w1, w2);
        let c = m.coupling_nm(th, [w1, w2]);
        let lhs = (w.transpose() * (mdot * w * 0.5 - c))[(0, 0)];
        assert!(lhs.abs() < 1e-7, "power imbalance {lhs}");
    }
}

#[test]
fn unforced_frictionless_model_keeps_its_energy() {
    let m = model().frictionless();
    let mut st = JointState::at(0.0, 1.0);
    st.stuck = [false, false];
    st.velocity_rad_s = [3.0, -2.0];
    let e0 = m.energy_j(&st);
    // Energy relative to the scale of the motion (kinetic + potential swing).
    let scale = e0.abs().max(1e-3);
    let mut worst: f64 = 0.0;
    for _ in 0..10_000 {
        m.step(&mut st, [0.0, 0.0], 0.001);
        worst = worst.max((m.energy_j(&st) - e0).abs() / scale);
    }
    assert!(worst < 1e-6, "relative energy drift {worst}");
}

#[test]
fn linearisation_matches_finite_differences() {
    let m = model();
    let mf = m.frictionless();
    let th = PI / 4.0;
    let (a, b) = m.linearize(th);
    let mm = m.mass_matrix(th).try_inverse().unwrap();
    // ∂θ̈/∂θ2 at rest (friction cancelled) from gravity alone
    let h = 1e-6;
    let acc = |t2: f64| mf.mass_matrix(t2).try_inverse().unwrap() * (-mf.gravity_nm(t2));
    let d = (acc(th + h) - acc(th - h)) / (2.0 * h);
    // at equilibrium-free point the derivative includes ∂M⁻¹/∂θ·(−G); the
    // linearisation about rest keeps −M⁻¹∂G/∂θ only (E2–E5), so compare that term
    let dg = (mf.gravity_nm(th + h) - mf.gravity_nm(th - h)) / (2.0 * h);
    let expect = -mm * dg;
    assert!((a[(2, 1)] - expect[0]).abs() < 1e-6 && (a[(3, 1)] - expect[1]).abs() < 1e-6);
    assert!(d.norm() > 0.0);
    assert!((b[(2, 0)] - mm[(0, 0)]).abs() < 1e-12 && (b[(3, 1)] - mm[(1, 1)]).abs() < 1e-12);
    assert_eq!(a[(0, 2)], 1.0);
    assert_eq!(a[(1, 3)], 1.0);
}

#[test]
fn encoder_quantises_to_whole_counts() {
    let m = model();
    let q = 2.0 * PI / 4096.0;
    assert_eq!(m.encoder_counts(0, 0.0), 0);
    assert_eq!(m.encoder_counts(0, 0.999 * q), 0);
    assert_eq!(m.encoder_counts(0, 1.001 * q), 1);
    assert_eq!(m.encoder_counts(0, -0.5 * q), -1);
}

#[test]
fn amplifier_saturates() {
    let m = model();
    assert!((m.voltage_to_torque_nm(0, 1.0) - 0.0699225).abs() < 1e-6);
    assert!((m.voltage_to_torque_nm(0, 50.0) - 10.3 * 0.0699225).abs() < 1e-5);
    assert!((m.voltage_to_torque_nm(1, -50.0) + 10.4 * 0.0699225).abs() < 1e-5);
}

#[test]
fn closed_forms_agree_with_the_crates_own_flight_integration() {
    // A vertical launch from the floor through `flight`: its flight time is the
    // E11 + E12 time back to the launch height, its apex E13, its impact speed
    // the E12 speed at height zero.
    for &(c, v0) in &[(0.5, 7.25), (0.45, 6.8), (0.4, 4.0)] {
        let m = BallModel::new(0.0027, 0.040, c, 1.2, 9.807);
        let f = flight(
            &m,
            v0,
            90.0,
            0.0,
            FlightOptions {
                step_s: 2.5e-4,
                ..Default::default()
            },
        )
        .unwrap();
        let p = m.predict(v0, 0.0).unwrap();
        assert!(
            rel(f.flight_time_s, p.strike_time_s) < 1e-9,
            "{} vs {}",
            f.flight_time_s,
            p.strike_time_s
        );
        assert!(
            rel(f.apex_height_m, p.apex_height_m) < 1e-9,
            "{} vs {}",
            f.apex_height_m,
            p.apex_height_m
        );
        assert!(
            rel(f.impact_speed_mps, p.strike_speed_mps) < 1e-9,
            "{} vs {}",
            f.impact_speed_mps,
            p.strike_speed_mps
        );
    }
}
