//! The pan axis's LQG tracking controller (report section 2.5): LQR state
//! feedback on the position and velocity errors, a steady-state Kalman filter
//! estimating position, velocity and a slowly varying disturbance torque from
//! the quantised encoder, and feed-forward of the reference's inertia torque
//! and of the identified friction, with a break-away kick when the reference
//! leaves rest.
//!
//! The model is the linearised pan at a given tilt, J·θ̈ = τ − Fv·θ̇ + d, with
//! J = M11(tilt) and Coulomb friction cancelled by the feed-forward; it is
//! discretised at the servo period with a zero-order hold. The disturbance d
//! is a random-walk state of the observer: whatever the friction compensation
//! gets wrong (its coefficients, the direction-dependent viscous term, the
//! moment the axis actually reverses) is estimated and cancelled, which is the
//! controller's integral action. The observer is fed the torque actually
//! applied after saturation, so a saturated move cannot wind it up.
//!
//! `design` allocates (it solves two Riccati equations) and runs on the host;
//! `update`, the call the 1 kHz servo loop makes, is `rigloop::lqg::PanLqg`
//! and works on the designed numbers ([`LqgParams`]) only.

use super::kalman;
use super::lqr;
use super::riccati::RiccatiError;
use super::trajectory::TrajectoryPoint;
use crate::model::dynamics::PanTiltModel;
use crate::profile;
use nalgebra::{DMatrix, Matrix3, Matrix4, Vector3};
pub use rigloop::lqg::LqgParams;
use serde::Serialize;
use thiserror::Error;

/// Why a controller could not be designed.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ControlError {
    #[error("{name} = {}: must be {requirement}", crate::inputs::Num(*.value))]
    BadParameter {
        name: &'static str,
        value: f64,
        requirement: &'static str,
    },
    #[error("pan LQR design: {0}")]
    Lqr(RiccatiError),
    #[error("pan Kalman filter design: {0}")]
    Kalman(RiccatiError),
}

/// The designed gains, for display.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LqgGains {
    /// State feedback on (position error rad, velocity error rad/s), N·m per unit.
    pub k: [f64; 2],
    /// Predictor-form observer gain on (position, velocity, disturbance torque).
    pub l: [f64; 3],
    /// Update-form observer gain (the one `update` applies), same order.
    pub m: [f64; 3],
    /// The pan inertia M11 the design used, kg·m².
    pub inertia_kg_m2: f64,
}

/// Random walk of the disturbance state: its standard deviation grows by
/// this many process-torque sigmas per √s. [chosen] by simulation on the full
/// model (the 1 Hz sine of `tests/control/loops.rs`): 1 gives the lowest error
/// with the nominal friction (0.19 mrad RMS), 3 costs little there (0.23) and
/// follows a wrong friction model much better (0.46 instead of 0.76 mrad with
/// half the friction, 2.9 instead of 3.8 with double); beyond 10 the
/// encoder's quantisation starts to leak into the estimate.
const DISTURBANCE_SIGMAS_PER_SQRT_S: f64 = 3.0;
/// Below this reference speed the reference is at rest: no friction
/// feed-forward, and leaving it triggers the break-away kick.
const REFERENCE_REST_RAD_S: f64 = 1e-4;
/// The report breaks stiction with a 2 ms voltage spike.
const KICK_DURATION_S: f64 = 0.002;
/// The kick exceeds the break-away torque by this factor: at exactly the
/// break-away torque a joint stays stuck.
const KICK_MARGIN: f64 = 1.2;

/// The pan LQG controller with friction and reference feed-forward: the
/// loop's controller with the design's predictor-form gain kept for display.
#[derive(Debug, Clone, PartialEq)]
pub struct PanLqg {
    ctl: rigloop::PanLqg,
    /// Predictor-form observer gain (display only; the loop uses `m`).
    l: [f64; 3],
}

fn positive(name: &'static str, value: f64) -> Result<f64, ControlError> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(ControlError::BadParameter {
            name,
            value,
            requirement: "finite and positive",
        })
    }
}

fn non_negative(name: &'static str, value: f64) -> Result<f64, ControlError> {
    if value.is_finite() && value >= 0.0 {
        Ok(value)
    } else {
        Err(ControlError::BadParameter {
            name,
            value,
            requirement: "finite and not negative",
        })
    }
}

/// Zero-order-hold discretisation of the augmented pan (θ, ω, d) with torque
/// input: the exponential of [[A, B], [0, 0]]·T gives Φ and Γ at once.
/// `None` when the numbers overflow (an inertia near zero, say).
fn discretise(
    inertia_kg_m2: f64,
    viscous_nm_s_per_rad: f64,
    period_s: f64,
) -> Option<(Matrix3<f64>, Vector3<f64>)> {
    let mut block = Matrix4::<f64>::zeros();
    block[(0, 1)] = 1.0;
    block[(1, 1)] = -viscous_nm_s_per_rad / inertia_kg_m2;
    block[(1, 2)] = 1.0 / inertia_kg_m2;
    block[(1, 3)] = 1.0 / inertia_kg_m2;
    let scaled = block * period_s;
    if !scaled.iter().all(|v| v.is_finite()) {
        return None;
    }
    let e = scaled.exp();
    e.iter().all(|v| v.is_finite()).then(|| {
        (
            e.fixed_view::<3, 3>(0, 0).into_owned(),
            e.fixed_view::<3, 1>(0, 3).into_owned(),
        )
    })
}

impl PanLqg {
    /// The pan LQG as the rig runs it, from a profile's model and a gain
    /// set: the set's LQR and Kalman weights at `tilt_rad`, one servo period
    /// `period_s`. The one constructor the simulated rig, its gain updates
    /// and the console's gains pane use.
    pub fn from_gains(
        model: &PanTiltModel,
        gains: &crate::control::gains::GainSet,
        tilt_rad: f64,
        period_s: f64,
    ) -> Result<PanLqg, ControlError> {
        Self::design(model, tilt_rad, &gains.lqr_pan, &gains.kalman_pan, period_s)
    }

    /// Design the controller for the pan at `tilt_rad`. The LQR weighs
    /// (position error, velocity error, torque) with `lqr`; the observer's
    /// process noise is a torque of `process_torque_sigma_nm` held over each
    /// period, its measurement noise `measurement_sigma_rad`.
    pub fn design(
        model: &PanTiltModel,
        tilt_rad: f64,
        lqr: &profile::LqrWeights,
        kalman: &profile::KalmanWeights,
        period_s: f64,
    ) -> Result<PanLqg, ControlError> {
        if !tilt_rad.is_finite() {
            return Err(ControlError::BadParameter {
                name: "tilt_rad",
                value: tilt_rad,
                requirement: "finite",
            });
        }
        let period_s = positive("period_s", period_s)?;
        let inertia_kg_m2 = positive("pan inertia M11", model.mass_matrix(tilt_rad)[(0, 0)])?;
        let friction = model.friction[0];
        let viscous = non_negative(
            "pan viscous friction",
            0.5 * (friction.viscous_positive_nm_s_per_rad + friction.viscous_negative_nm_s_per_rad),
        )?;
        let q_position = non_negative("lqr.q_position", lqr.q_position)?;
        let q_velocity = non_negative("lqr.q_velocity", lqr.q_velocity)?;
        let r_torque = positive("lqr.r_torque", lqr.r_torque)?;
        let sigma_torque = positive(
            "kalman.process_torque_sigma_nm",
            kalman.process_torque_sigma_nm,
        )?;
        let sigma_meas = positive("kalman.measurement_sigma_rad", kalman.measurement_sigma_rad)?;

        let rad_per_count = positive("pan encoder rad per count", model.rad_per_count[0])?;
        let (ad, bd) =
            discretise(inertia_kg_m2, viscous, period_s).ok_or(ControlError::BadParameter {
                // Both set the rate that overflowed: name the pair, not one of them.
                name: "pan viscous friction / inertia M11 (1/s)",
                value: viscous / inertia_kg_m2,
                requirement: "small enough for the servo period's discretisation not to overflow",
            })?;

        let a2 = DMatrix::from_fn(2, 2, |i, j| ad[(i, j)]);
        let b2 = DMatrix::from_fn(2, 1, |i, _| bd[i]);
        let q = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![q_position, q_velocity]));
        let r = DMatrix::from_element(1, 1, r_torque);
        let reg = lqr::lqr_discrete(&a2, &b2, &q, &r).map_err(ControlError::Lqr)?;

        let a3 = DMatrix::from_fn(3, 3, |i, j| ad[(i, j)]);
        let c3 = DMatrix::from_row_slice(1, 3, &[1.0, 0.0, 0.0]);
        let sigma_d = sigma_torque * DISTURBANCE_SIGMAS_PER_SQRT_S * period_s.sqrt();
        let mut w = DMatrix::from_fn(3, 3, |i, j| sigma_torque * sigma_torque * bd[i] * bd[j]);
        w[(2, 2)] += sigma_d * sigma_d;
        let v = DMatrix::from_element(1, 1, sigma_meas * sigma_meas);
        let est = kalman::kalman_discrete(&a3, &c3, &w, &v).map_err(ControlError::Kalman)?;

        let kick_periods = (KICK_DURATION_S / period_s).round().clamp(1.0, 1e6) as u32;
        let params = LqgParams {
            inertia_kg_m2,
            viscous_model_nm_s_per_rad: viscous,
            friction,
            k: [reg.k[(0, 0)], reg.k[(0, 1)]],
            ad: [0, 1, 2].map(|r| [ad[(r, 0)], ad[(r, 1)], ad[(r, 2)]]),
            bd: [bd[0], bd[1], bd[2]],
            m: [est.m[(0, 0)], est.m[(1, 0)], est.m[(2, 0)]],
            half_count_rad: 0.5 * rad_per_count,
            reference_rest_rad_s: REFERENCE_REST_RAD_S,
            kick_margin: KICK_MARGIN,
            kick_periods,
        };
        Ok(PanLqg {
            ctl: rigloop::PanLqg::new(params),
            l: [est.l[(0, 0)], est.l[(1, 0)], est.l[(2, 0)]],
        })
    }

    /// The designed numbers the loop runs (and SetLqg carries).
    pub fn params(&self) -> &LqgParams {
        self.ctl.params()
    }

    /// Start again from rest at the encoder reading `measured_rad`, with no
    /// disturbance estimate.
    pub fn reset(&mut self, measured_rad: f64) {
        self.ctl.reset(measured_rad);
    }

    #[cfg(test)]
    fn friction_feedforward_nm(&mut self, velocity_rad_s: f64) -> f64 {
        self.ctl.friction_feedforward_nm(velocity_rad_s)
    }

    /// One servo period (see `rigloop::lqg::PanLqg::update`).
    pub fn update(&mut self, measured_rad: f64, reference: TrajectoryPoint, limit_nm: f64) -> f64 {
        self.ctl.update(measured_rad, reference, limit_nm)
    }

    /// The filtered (a-posteriori) position, rad, and velocity, rad/s.
    pub fn estimate(&self) -> (f64, f64) {
        self.ctl.estimate()
    }

    /// The estimated disturbance torque the controller is cancelling, N·m.
    pub fn disturbance_nm(&self) -> f64 {
        self.ctl.disturbance_nm()
    }

    /// The gains, for display and logs.
    pub fn gains(&self) -> LqgGains {
        let p = self.ctl.params();
        LqgGains {
            k: p.k,
            l: self.l,
            m: p.m,
            inertia_kg_m2: p.inertia_kg_m2,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn setup() -> (PanTiltModel, profile::Profile) {
        let p = profile::parse(profile::EMBEDDED_DEFAULT, "test")
            .unwrap()
            .profile;
        (PanTiltModel::from_profile(&p), p)
    }

    #[test]
    fn zoh_matches_the_double_integrator_with_damping() {
        let (ad, bd) = discretise(0.01, 0.0, 0.001).unwrap();
        // Frictionless: θ += Tω + T²/(2J)(τ + d), ω += T/J(τ + d).
        assert!((ad[(0, 1)] - 0.001).abs() < 1e-15);
        assert!((ad[(0, 2)] - 0.5e-6 / 0.01).abs() < 1e-15);
        assert!((bd[0] - 0.5e-6 / 0.01).abs() < 1e-15);
        assert!((bd[1] - 0.1).abs() < 1e-13);
        assert_eq!(ad[(2, 2)], 1.0);
        let (ad, _) = discretise(0.01, 0.005, 0.001).unwrap();
        assert!(discretise(1e-320, 0.0, 0.001).is_none());
        assert!((ad[(1, 1)] - (-0.5f64 * 0.001 / 1.0).exp()).abs() < 1e-15);
    }

    #[test]
    fn design_gives_a_stable_loop_and_observer() {
        let (model, p) = setup();
        let c = PanLqg::design(
            &model,
            p.control.tilt_setpoint_rad,
            &p.control.lqr_pan,
            &p.control.kalman_pan,
            p.servo.period_s,
        )
        .unwrap();
        let g = c.gains();
        assert!(g.k[0] > 0.0 && g.k[1] > 0.0, "{g:?}");
        let j = model.mass_matrix(p.control.tilt_setpoint_rad)[(0, 0)];
        assert_eq!(g.inertia_kg_m2, j);
    }

    #[test]
    fn bad_parameters_are_named() {
        let (model, p) = setup();
        let mut lqr = p.control.lqr_pan.clone();
        lqr.r_torque = 0.0;
        let e = PanLqg::design(&model, 0.7, &lqr, &p.control.kalman_pan, 0.001).unwrap_err();
        assert!(matches!(
            e,
            ControlError::BadParameter {
                name: "lqr.r_torque",
                ..
            }
        ));
        let e = PanLqg::design(
            &model,
            f64::NAN,
            &p.control.lqr_pan,
            &p.control.kalman_pan,
            0.001,
        )
        .unwrap_err();
        assert!(matches!(
            e,
            ControlError::BadParameter {
                name: "tilt_rad",
                ..
            }
        ));
        // No position weight: the position mode is not detectable.
        let mut lqr = p.control.lqr_pan.clone();
        lqr.q_position = 0.0;
        let e = PanLqg::design(&model, 0.7, &lqr, &p.control.kalman_pan, 0.001).unwrap_err();
        assert!(
            matches!(e, ControlError::Lqr(RiccatiError::NotDetectable { .. })),
            "{e}"
        );
    }

    #[test]
    fn leaving_rest_kicks_for_two_milliseconds_then_cancels_kinetic_friction() {
        let (model, p) = setup();
        let mut c = PanLqg::design(
            &model,
            0.785,
            &p.control.lqr_pan,
            &p.control.kalman_pan,
            0.001,
        )
        .unwrap();
        let f = model.friction[0];
        assert_eq!(c.friction_feedforward_nm(0.0), 0.0);
        let v = 0.5;
        let kick = KICK_MARGIN * f.stiction_nm + f.viscous_positive_nm_s_per_rad * v;
        assert!((c.friction_feedforward_nm(v) - kick).abs() < 1e-15);
        assert!((c.friction_feedforward_nm(v) - kick).abs() < 1e-15);
        assert!((c.friction_feedforward_nm(v) - f.torque_nm(v)).abs() < 1e-15);
        // Reversing while moving is no start from rest: no kick.
        assert!((c.friction_feedforward_nm(-v) - f.torque_nm(-v)).abs() < 1e-15);
        // Back to rest, then away in the negative direction: kick again.
        assert_eq!(c.friction_feedforward_nm(0.0), 0.0);
        let kick = -KICK_MARGIN * f.stiction_nm - f.viscous_negative_nm_s_per_rad * v;
        assert!((c.friction_feedforward_nm(-v) - kick).abs() < 1e-15);
    }

    #[test]
    fn holds_still_at_rest_without_torque() {
        let (model, p) = setup();
        let mut c = PanLqg::design(
            &model,
            0.785,
            &p.control.lqr_pan,
            &p.control.kalman_pan,
            0.001,
        )
        .unwrap();
        let half_count = 0.5 * model.rad_per_count[0];
        c.reset(0.25);
        let at = TrajectoryPoint {
            position_rad: 0.25 + half_count,
            ..Default::default()
        };
        for _ in 0..100 {
            let t = c.update(0.25, at, 0.72);
            assert!(t.abs() < 1e-12);
        }
        assert_eq!(c.estimate(), (0.25 + half_count, 0.0));
    }
}
