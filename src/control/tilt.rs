//! The tilt's model-based controller, host side: its design from the
//! profile's model and `[control.model_tilt]`. The controller itself (plan,
//! track, observe) runs in the loop crate (`rigloop::tilt`).

pub use rigloop::tilt::{TiltController, TiltModelConfig, PLAN_MAX_S, PLAN_SAMPLES};

use crate::model::dynamics::PanTiltModel;
use crate::profile::Profile;

/// Design from the profile: its model and `[control.model_tilt]`.
pub fn design(p: &Profile) -> TiltModelConfig {
    let m = PanTiltModel::from_profile(p);
    design_for(
        p,
        &p.control.model_tilt,
        m.m22,
        (m.g_s, m.g_c),
        m.friction[1],
    )
}

/// The same controller on the pan, from `[control.model_pan]`: no gravity
/// (the pan axis is vertical), the pan's inertia M11 at the tilt set point
/// (where the pan moves while the tilt holds), the pan's friction.
pub fn design_pan(p: &Profile) -> TiltModelConfig {
    let m = PanTiltModel::from_profile(p);
    let j = m.mass_matrix(p.control.tilt_setpoint_rad)[(0, 0)];
    design_for(p, &p.control.model_pan, j, (0.0, 0.0), m.friction[0])
}

fn design_for(
    p: &Profile,
    d: &crate::profile::ModelTilt,
    j: f64,
    (gravity_sin_nm, gravity_cos_nm): (f64, f64),
    friction: rigloop::Friction,
) -> TiltModelConfig {
    let wn = d.natural_frequency_rad_s;
    let z = d.damping_ratio;
    let wi = 1.0 / d.integral_time_s;
    let t = p.servo.period_s;
    let r = (-d.observer_bandwidth_rad_s * t).exp();
    TiltModelConfig {
        period_s: t,
        inertia_kg_m2: j,
        gravity_sin_nm,
        gravity_cos_nm,
        friction,
        friction_smoothing_rad_s: d.friction_smoothing_rad_s,
        kp_nm_per_rad: j * (wn * wn + 2.0 * z * wn * wi),
        kd_nm_s_per_rad: j * (2.0 * z * wn + wi),
        ki_nm_per_rad_s: j * wn * wn * wi,
        integral_dead_band_rad: d.integral_dead_band_rad,
        integrator_limit_nm: d.integrator_limit_nm,
        observer_l_position: 1.0 - r * r,
        observer_l_velocity_per_s: (1.0 - r) * (1.0 - r) / t,
        torque_budget_fraction: d.torque_budget_fraction,
        min_move_s: d.min_move_s,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::trajectory::{Quintic, TrajectoryPoint};
    use crate::profile;

    fn cfg() -> TiltModelConfig {
        let p = profile::parse(profile::EMBEDDED_DEFAULT, "x")
            .unwrap()
            .profile;
        design(&p)
    }

    #[test]
    fn gains_place_the_error_poles() {
        let c = cfg();
        let p = profile::parse(profile::EMBEDDED_DEFAULT, "x")
            .unwrap()
            .profile;
        let d = &p.control.model_tilt;
        // m22·s³ + kd·s² + kp·s + ki = m22·(s² + 2ζωn s + ωn²)(s + 1/Ti): check at s = −1/Ti.
        let s = -1.0 / d.integral_time_s;
        let poly = c.inertia_kg_m2 * s * s * s
            + c.kd_nm_s_per_rad * s * s
            + c.kp_nm_per_rad * s
            + c.ki_nm_per_rad_s;
        assert!(poly.abs() < 1e-9 * c.ki_nm_per_rad_s, "{poly}");
    }

    #[test]
    fn plan_fits_the_budget_and_is_nearly_the_shortest() {
        let c = cfg();
        let limit = 0.727;
        for (a, b) in [
            (0.0, 0.785),
            (0.0, 1.0),
            (0.0, -1.0),
            (0.785, -0.2),
            (1.0, -1.0),
        ] {
            let from = TrajectoryPoint {
                position_rad: a,
                ..Default::default()
            };
            let q = c.plan(2.0, from, b, limit);
            assert!(q.duration_s < PLAN_MAX_S);
            let budget = c.torque_budget_fraction * limit;
            assert!(c.fits(&q, budget));
            let shorter = Quintic::join(2.0, q.duration_s * 0.99, [a, 0.0, 0.0], [b, 0.0, 0.0]);
            assert!(!c.fits(&shorter, budget), "{a} -> {b}: {} s", q.duration_s);
            let end = q.eval(2.0 + q.duration_s + 1.0);
            assert!((end.position_rad - b).abs() < 1e-9, "{end:?}");
            assert!(end.velocity_rad_s.abs() < 1e-9, "{end:?}");
        }
    }

    #[test]
    fn observer_follows_a_free_fall_of_the_model() {
        // The observer's own model, integrated finely, as the plant: the
        // estimate converges and its velocity is not a count difference.
        let c = cfg();
        let mut ctl = TiltController::new(c);
        let (mut th, mut w) = (0.5f64, 0.0f64);
        let q = 2.0 * std::f64::consts::PI / 4096.0;
        let torque = 0.0;
        for _ in 0..300 {
            let counts = (th / q).floor();
            ctl.observe(counts * q);
            ctl.set_applied(torque);
            for _ in 0..10 {
                let a = (torque - c.gravity_nm(th) - c.friction_nm(w)) / c.inertia_kg_m2;
                th += w * 1e-4 + 0.5 * a * 1e-8;
                w += a * 1e-4;
            }
        }
        let (pe, ve) = ctl.estimate();
        assert!((pe - th).abs() < 4.0 * q, "{pe} vs {th}");
        assert!((ve - w).abs() < 0.05 * w.abs().max(1.0), "{ve} vs {w}");
    }

    #[test]
    fn non_finite_reference_gives_zero() {
        let mut ctl = TiltController::new(cfg());
        ctl.observe(0.0);
        let r = TrajectoryPoint {
            position_rad: f64::NAN,
            ..Default::default()
        };
        assert_eq!(ctl.update(r, 0.7), 0.0);
        assert!(ctl
            .update(TrajectoryPoint::default(), f64::INFINITY)
            .is_finite());
    }
}
