//! The tilt's model-based controller (issue #11, item 1): the tilt sets the
//! paddle's face angle before each launch, so it must reach a new angle and
//! hold it, against gravity and stick-slip friction, without hunting.
//!
//! * **Plan.** On a set point it plans, inside the loop and without
//!   allocating, a quintic from the present reference (or the estimated state)
//!   to the target, as short as the torque budget allows: the shortest
//!   duration for which the profile model's m22·a + G(θ) + F(v) stays within
//!   a fraction of the torque limit at every one of [`PLAN_SAMPLES`] points
//!   (bisection on the duration).
//! * **Track.** τ = m22·a_ref + G(θ_ref) + F̂(v_ref) + kp·e + kd·(v_ref − ω̂) +
//!   I, the feed-forward from the profile's model; kp, kd, ki place the error
//!   dynamics m22·ë + kd·ė + kp·e + ki∫e = 0 at (s² + 2ζωn·s + ωn²)(s + 1/Ti).
//! * **Observe.** θ̂, ω̂ from a discrete Luenberger observer driven by the
//!   torque actually applied minus the modelled gravity and friction (a
//!   resting joint whose net torque is within the break-away torque is
//!   modelled at rest), its two poles at e^(−ωo·T): ω̂ is not a difference of
//!   counts.
//! * **Integrate, but not hunt.** The integral works on θ̂'s error and is
//!   frozen while that error is within a dead band (half a count or so): a
//!   joint held by stiction inside the band stays put instead of winding the
//!   integral up until it slips past the target and back.
//!
//! The parameters come from the host (designed from the profile's model);
//! the loop reads no profile. `update` is plain
//! arithmetic on a few numbers; planning is a few thousand multiplications.

use crate::friction::Friction;
use crate::trajectory::{Quintic, TrajectoryPoint};

/// Points at which a candidate plan's torque is checked.
pub const PLAN_SAMPLES: usize = 48;
/// Bisection steps on the plan's duration (resolution (max − min)/2^n).
const PLAN_BISECTIONS: usize = 24;
/// The longest plan, s: a move that does not fit the budget even this slowly
/// (the holding torque alone exceeds it) is planned this long and left to
/// the feedback and the safety layer.
pub const PLAN_MAX_S: f64 = 10.0;

/// The controller's fixed parameters: the profile's model of the tilt and the
/// designed gains.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TiltModelConfig {
    pub period_s: f64,
    /// Tilt inertia M22, kg·m².
    pub inertia_kg_m2: f64,
    /// G2(θ) = −(g_s·sinθ + g_c·cosθ), N·m.
    pub gravity_sin_nm: f64,
    pub gravity_cos_nm: f64,
    pub friction: Friction,
    /// Below this reference or estimated speed the Coulomb term fades
    /// (tanh(v/v_s)), so its sign does not chatter at rest, rad/s.
    pub friction_smoothing_rad_s: f64,
    pub kp_nm_per_rad: f64,
    pub kd_nm_s_per_rad: f64,
    pub ki_nm_per_rad_s: f64,
    pub integral_dead_band_rad: f64,
    pub integrator_limit_nm: f64,
    /// Observer gains (current-estimator form).
    pub observer_l_position: f64,
    pub observer_l_velocity_per_s: f64,
    /// Fraction of the torque limit a plan may use.
    pub torque_budget_fraction: f64,
    pub min_move_s: f64,
}

impl TiltModelConfig {
    /// The first parameter the loop cannot use, if any: every value must be
    /// finite, the period and inertia positive, gains and limits not negative.
    pub fn check(&self) -> Result<(), crate::Refusal> {
        let bad = |name, value, requirement| crate::Refusal::BadParameter {
            name,
            value,
            requirement,
        };
        for (name, v) in [
            ("tilt model period_s", self.period_s),
            ("tilt model inertia_kg_m2", self.inertia_kg_m2),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(bad(name, v, "finite and positive"));
            }
        }
        for (name, v) in [
            ("tilt model gravity_sin_nm", self.gravity_sin_nm),
            ("tilt model gravity_cos_nm", self.gravity_cos_nm),
        ] {
            if !v.is_finite() {
                return Err(bad(name, v, "finite"));
            }
        }
        for (name, v) in [
            (
                "tilt model friction_smoothing_rad_s",
                self.friction_smoothing_rad_s,
            ),
            ("tilt model kp_nm_per_rad", self.kp_nm_per_rad),
            ("tilt model kd_nm_s_per_rad", self.kd_nm_s_per_rad),
            ("tilt model ki_nm_per_rad_s", self.ki_nm_per_rad_s),
            (
                "tilt model integral_dead_band_rad",
                self.integral_dead_band_rad,
            ),
            ("tilt model integrator_limit_nm", self.integrator_limit_nm),
            ("tilt model observer_l_position", self.observer_l_position),
            (
                "tilt model observer_l_velocity_per_s",
                self.observer_l_velocity_per_s,
            ),
            (
                "tilt model torque_budget_fraction",
                self.torque_budget_fraction,
            ),
            ("tilt model min_move_s", self.min_move_s),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(bad(name, v, "finite and not negative"));
            }
        }
        if !self.friction.is_valid() {
            return Err(bad(
                "tilt model friction",
                self.friction.stiction_nm,
                "finite and not negative",
            ));
        }
        Ok(())
    }

    /// The model's gravity torque G2(θ), N·m.
    #[inline]
    pub fn gravity_nm(&self, tilt_rad: f64) -> f64 {
        let (s, c) = (libm::sin(tilt_rad), libm::cos(tilt_rad));
        -(self.gravity_sin_nm * s + self.gravity_cos_nm * c)
    }

    /// The model's kinetic friction at `velocity_rad_s`, its Coulomb term
    /// smoothed through zero.
    #[inline]
    pub fn friction_nm(&self, velocity_rad_s: f64) -> f64 {
        let f = &self.friction;
        let vs = self.friction_smoothing_rad_s.max(1e-9);
        let s = libm::tanh(velocity_rad_s / vs);
        if velocity_rad_s >= 0.0 {
            f.coulomb_positive_nm * s + f.viscous_positive_nm_s_per_rad * velocity_rad_s
        } else {
            f.coulomb_negative_nm * s + f.viscous_negative_nm_s_per_rad * velocity_rad_s
        }
    }

    /// The model's torque to follow `p`: m22·a + G(θ) + F(v).
    #[inline]
    pub fn inverse_dynamics_nm(&self, p: &TrajectoryPoint) -> f64 {
        self.inertia_kg_m2 * p.accel_rad_s2
            + self.gravity_nm(p.position_rad)
            + self.friction_nm(p.velocity_rad_s)
    }

    /// Whether `q` keeps the model's torque within `budget_nm` at every sample.
    pub fn fits(&self, q: &Quintic, budget_nm: f64) -> bool {
        (0..PLAN_SAMPLES).all(|k| {
            let t = q.t0_s + q.duration_s * k as f64 / (PLAN_SAMPLES - 1) as f64;
            let tau = self.inverse_dynamics_nm(&q.eval(t));
            tau.is_finite() && tau.abs() <= budget_nm
        })
    }

    /// The quickest quintic from `from` (position, velocity, acceleration) at
    /// `t0_s` to rest at `target_rad` whose model torque stays within the
    /// budget fraction of `torque_limit_nm`. No allocation.
    pub fn plan(
        &self,
        t0_s: f64,
        from: TrajectoryPoint,
        target_rad: f64,
        torque_limit_nm: f64,
    ) -> Quintic {
        let budget = self.torque_budget_fraction * torque_limit_nm.abs();
        let p0 = [from.position_rad, from.velocity_rad_s, from.accel_rad_s2];
        let p1 = [target_rad, 0.0, 0.0];
        let join = |t: f64| Quintic::join(t0_s, t, p0, p1);
        let lo_s = self.min_move_s.max(self.period_s);
        if self.fits(&join(lo_s), budget) {
            return join(lo_s);
        }
        if !self.fits(&join(PLAN_MAX_S), budget) {
            return join(PLAN_MAX_S);
        }
        let (mut lo, mut hi) = (lo_s, PLAN_MAX_S);
        for _ in 0..PLAN_BISECTIONS {
            // Bisect on a log scale: the feasible duration of a move grows
            // like the square root of its size.
            let mid = libm::sqrt(lo * hi);
            if self.fits(&join(mid), budget) {
                hi = mid;
            } else {
                lo = mid;
            }
        }
        join(hi)
    }
}

/// The controller's state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TiltController {
    cfg: TiltModelConfig,
    position_est_rad: f64,
    velocity_est_rad_s: f64,
    /// The torque applied in the last period (what the amplifier produced).
    applied_nm: f64,
    integral_nm: f64,
    initialised: bool,
    plan: Quintic,
}

impl TiltController {
    pub fn new(cfg: TiltModelConfig) -> Self {
        Self {
            cfg,
            position_est_rad: 0.0,
            velocity_est_rad_s: 0.0,
            applied_nm: 0.0,
            integral_nm: 0.0,
            initialised: false,
            plan: Quintic::default(),
        }
    }

    pub fn config(&self) -> &TiltModelConfig {
        &self.cfg
    }

    /// New parameters; the estimate, integral and plan carry on.
    pub fn set_config(&mut self, cfg: TiltModelConfig) {
        self.cfg = cfg;
    }

    /// (θ̂, ω̂), rad and rad/s.
    pub fn estimate(&self) -> (f64, f64) {
        (self.position_est_rad, self.velocity_est_rad_s)
    }

    pub fn integral_nm(&self) -> f64 {
        self.integral_nm
    }

    /// The present plan (its end is held after `t0_s + duration_s`).
    pub fn plan(&self) -> &Quintic {
        &self.plan
    }

    /// The plan's reference at `t_s`.
    #[inline]
    pub fn plan_point(&self, t_s: f64) -> TrajectoryPoint {
        self.plan.eval(t_s)
    }

    /// The axis was re-referenced by `delta_rad` (whole turns): the same
    /// physical state, read `delta_rad` lower.
    pub fn shift_position(&mut self, delta_rad: f64) {
        self.position_est_rad -= delta_rad;
    }

    /// Forget the integral (a new closed-loop run starts from the present state).
    pub fn reset_integral(&mut self) {
        self.integral_nm = 0.0;
    }

    /// Plan a move to `target_rad` from `from` at `t_s`.
    pub fn plan_move(
        &mut self,
        t_s: f64,
        from: TrajectoryPoint,
        target_rad: f64,
        torque_limit_nm: f64,
    ) {
        self.plan = self.cfg.plan(t_s, from, target_rad, torque_limit_nm);
    }

    /// The estimated state as a starting point at rest acceleration.
    pub fn estimated_point(&self) -> TrajectoryPoint {
        TrajectoryPoint {
            position_rad: self.position_est_rad,
            velocity_rad_s: self.velocity_est_rad_s,
            accel_rad_s2: 0.0,
        }
    }

    /// Record the torque the loop finally applied this period (after its
    /// clamps; zero when idle), for the observer's next prediction.
    #[inline]
    pub fn set_applied(&mut self, torque_nm: f64) {
        self.applied_nm = if torque_nm.is_finite() {
            torque_nm
        } else {
            0.0
        };
    }

    /// The observer: predict over one period with the applied torque, then
    /// correct with this period's encoder reading. Runs every period,
    /// whichever controller drives the tilt, so a switch is bumpless.
    #[inline]
    pub fn observe(&mut self, measured_rad: f64) {
        if !measured_rad.is_finite() {
            return;
        }
        if !self.initialised {
            self.position_est_rad = measured_rad;
            self.velocity_est_rad_s = 0.0;
            self.initialised = true;
            return;
        }
        let c = &self.cfg;
        let t = c.period_s;
        let w = self.velocity_est_rad_s;
        let net = self.applied_nm - c.gravity_nm(self.position_est_rad);
        let at_rest = w.abs() < c.friction_smoothing_rad_s;
        let (p_pred, w_pred) = if at_rest && net.abs() <= c.friction.stiction_nm {
            // Held by stiction: the model says the joint stays put.
            (self.position_est_rad, 0.0)
        } else {
            let f = if at_rest {
                // Breaking away: kinetic friction opposes the net torque.
                if net >= 0.0 {
                    c.friction.coulomb_positive_nm
                } else {
                    -c.friction.coulomb_negative_nm
                }
            } else {
                c.friction_nm(w)
            };
            let accel = (net - f) / c.inertia_kg_m2;
            (
                self.position_est_rad + w * t + 0.5 * accel * t * t,
                w + accel * t,
            )
        };
        let innovation = measured_rad - p_pred;
        let p = p_pred + c.observer_l_position * innovation;
        let v = w_pred + c.observer_l_velocity_per_s * innovation;
        if p.is_finite() && v.is_finite() {
            self.position_est_rad = p;
            self.velocity_est_rad_s = v;
        } else {
            self.position_est_rad = measured_rad;
            self.velocity_est_rad_s = 0.0;
        }
    }

    /// The torque for this period to follow `reference`, within ±`limit_nm`.
    #[inline]
    pub fn update(&mut self, reference: TrajectoryPoint, limit_nm: f64) -> f64 {
        let c = &self.cfg;
        let limit = if limit_nm.is_nan() {
            0.0
        } else {
            limit_nm.abs()
        };
        if !(reference.position_rad.is_finite()
            && reference.velocity_rad_s.is_finite()
            && reference.accel_rad_s2.is_finite())
        {
            return 0.0;
        }
        let e = reference.position_rad - self.position_est_rad;
        let de = reference.velocity_rad_s - self.velocity_est_rad_s;
        let feed_forward = c.inverse_dynamics_nm(&reference);
        let pd = c.kp_nm_per_rad * e + c.kd_nm_s_per_rad * de;
        let i_limit = c.integrator_limit_nm.min(limit);
        let held = self.integral_nm.clamp(-i_limit, i_limit);
        let candidate = if e.abs() > c.integral_dead_band_rad {
            (held + c.ki_nm_per_rad_s * c.period_s * e).clamp(-i_limit, i_limit)
        } else {
            held
        };
        let unsaturated = feed_forward + pd + candidate;
        // Conditional integration, as the PID: no winding while pinned at the
        // limit in the direction the error pushes.
        let winding_up = unsaturated.abs() > limit && e * (unsaturated - feed_forward) > 0.0;
        self.integral_nm = if winding_up || !candidate.is_finite() {
            held
        } else {
            candidate
        };
        let out = feed_forward + pd + self.integral_nm;
        if out.is_nan() {
            0.0
        } else {
            out.clamp(-limit, limit)
        }
    }
}
