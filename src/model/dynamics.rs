//! The pan-tilt unit's nonlinear model (report eq. E1, appendix 6.10):
//! M(θ)θ̈ + C(θ, θ̇) + G(θ) + F(θ̇) = τ, with direction-dependent Coulomb and
//! viscous friction, stiction, amplifier saturation and encoder quantisation.
//! Pure: no threads, no I/O; the simulated rig steps it.

use crate::profile::{Axis, MassMatrixTerms, Profile};
use nalgebra::{Matrix2, Matrix4, Matrix4x2, Vector2, Vector4};

/// Friction of one joint, each direction its own Coulomb and viscous terms
/// (the loop crate's type: the controllers' feed-forward uses it too).
pub use rigloop::Friction as JointFriction;

/// How many times [`PanTiltModel::step`] halves a step to locate a joint's
/// velocity reversal: to 1/256 of a 1 ms servo period.
pub const ZERO_CROSSING_HALVINGS: u32 = 8;
/// The most RK4 steps one call of [`PanTiltModel::step`] takes (locating
/// two reversals to the finest halving takes about 40).
const MAX_STEPS_PER_PERIOD: u32 = 64;

/// A joint's friction as the profile gives it.
pub fn joint_friction(a: &Axis) -> JointFriction {
    JointFriction {
        coulomb_positive_nm: a.friction.coulomb_positive_nm,
        viscous_positive_nm_s_per_rad: a.friction.viscous_positive_nm_s_per_rad,
        coulomb_negative_nm: a.friction.coulomb_negative_nm,
        viscous_negative_nm_s_per_rad: a.friction.viscous_negative_nm_s_per_rad,
        stiction_nm: a.stiction_nm(),
    }
}

/// Coefficients of the mass matrix, gravity and coupling, precomputed from the
/// link parameters (MODEL.md). Depend on the tilt θ2 only.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PanTiltModel {
    /// M11 = m11_0 + m11_cc·c² + m11_sc·s·c
    pub m11_0: f64,
    pub m11_cc: f64,
    pub m11_sc: f64,
    /// M12 = m12_s·s + m12_c·c
    pub m12_s: f64,
    pub m12_c: f64,
    pub m22: f64,
    /// G2 = −(g_s·s + g_c·c)
    pub g_s: f64,
    pub g_c: f64,
    pub friction: [JointFriction; 2],
    /// Joint torque per amplifier volt, per axis.
    pub torque_per_volt_nm_per_v: [f64; 2],
    pub max_voltage_v: [f64; 2],
    pub rad_per_count: [f64; 2],
}

/// State of the pan-tilt unit: angles and rates, plus which joints are stuck.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct JointState {
    pub position_rad: [f64; 2],
    pub velocity_rad_s: [f64; 2],
    /// A joint held by stiction (at rest until the net torque breaks it free).
    pub stuck: [bool; 2],
}

impl JointState {
    pub fn at(pan_rad: f64, tilt_rad: f64) -> Self {
        Self {
            position_rad: [pan_rad, tilt_rad],
            velocity_rad_s: [0.0, 0.0],
            stuck: [true, true],
        }
    }
}

impl PanTiltModel {
    pub fn from_profile(p: &Profile) -> Self {
        let b = &p.link_b;
        let g = p.world.gravity_mps2;
        let (lb1, lb3) = (b.com_x_m, b.com_z_m);
        let mb = b.mass_kg;
        let MassMatrixTerms {
            m11_0,
            m11_cc,
            m11_sc,
            m12_s,
            m12_c,
            m22,
        } = MassMatrixTerms::from_profile(p);
        Self {
            m11_0,
            m11_cc,
            m11_sc,
            m12_s,
            m12_c,
            m22,
            g_s: mb * g * lb3,
            g_c: mb * g * lb1,
            friction: [joint_friction(&p.pan), joint_friction(&p.tilt)],
            torque_per_volt_nm_per_v: [
                p.pan.torque_per_volt_nm_per_v(),
                p.tilt.torque_per_volt_nm_per_v(),
            ],
            max_voltage_v: [p.pan.max_voltage_v, p.tilt.max_voltage_v],
            rad_per_count: [p.pan.rad_per_count(), p.tilt.rad_per_count()],
        }
    }

    /// The same model with no friction at all (for energy checks and linear design).
    pub fn frictionless(mut self) -> Self {
        self.friction = [JointFriction::ZERO; 2];
        self
    }

    pub fn mass_matrix(&self, tilt_rad: f64) -> Matrix2<f64> {
        MassMatrixTerms {
            m11_0: self.m11_0,
            m11_cc: self.m11_cc,
            m11_sc: self.m11_sc,
            m12_s: self.m12_s,
            m12_c: self.m12_c,
            m22: self.m22,
        }
        .at(tilt_rad)
    }

    /// ∂M11/∂θ2 and ∂M12/∂θ2.
    #[inline]
    fn mass_derivatives(&self, tilt_rad: f64) -> (f64, f64) {
        let (s, c) = tilt_rad.sin_cos();
        let dm11 = -2.0 * self.m11_cc * s * c + self.m11_sc * (c * c - s * s);
        let dm12 = self.m12_s * c - self.m12_c * s;
        (dm11, dm12)
    }

    /// Velocity coupling C(θ, θ̇) (centrifugal and Coriolis torques).
    pub fn coupling_nm(&self, tilt_rad: f64, velocity_rad_s: [f64; 2]) -> Vector2<f64> {
        let (dm11, dm12) = self.mass_derivatives(tilt_rad);
        let [w1, w2] = velocity_rad_s;
        Vector2::new(dm11 * w1 * w2 + dm12 * w2 * w2, -0.5 * dm11 * w1 * w1)
    }

    /// Gravity torque G(θ): zero on the vertical pan axis.
    pub fn gravity_nm(&self, tilt_rad: f64) -> Vector2<f64> {
        let (s, c) = tilt_rad.sin_cos();
        Vector2::new(0.0, -(self.g_s * s + self.g_c * c))
    }

    /// ∂G2/∂θ2.
    pub fn gravity_stiffness_nm_per_rad(&self, tilt_rad: f64) -> f64 {
        let (s, c) = tilt_rad.sin_cos();
        -(self.g_s * c - self.g_c * s)
    }

    /// Potential energy, zero with the paddle's centre of mass level with the tilt axis.
    pub fn potential_energy_j(&self, tilt_rad: f64) -> f64 {
        let (s, c) = tilt_rad.sin_cos();
        self.g_s * c - self.g_c * s
    }

    /// The energy split term by term, each the model's coefficient times its
    /// basis function: kinetic m11_0, m11_cc, m11_sc, m12_s, m12_c, m22, then
    /// potential g_s, g_c. They sum to [`Self::energy_j`]; an error in one
    /// coefficient scales only its own term.
    pub fn energy_terms_j(&self, tilt_rad: f64, velocity_rad_s: [f64; 2]) -> [f64; 8] {
        let (s, c) = tilt_rad.sin_cos();
        let [w1, w2] = velocity_rad_s;
        let half_w1_sq = 0.5 * w1 * w1;
        [
            self.m11_0 * half_w1_sq,
            self.m11_cc * half_w1_sq * c * c,
            self.m11_sc * half_w1_sq * s * c,
            self.m12_s * w1 * w2 * s,
            self.m12_c * w1 * w2 * c,
            self.m22 * 0.5 * w2 * w2,
            self.g_s * c,
            -self.g_c * s,
        ]
    }

    pub fn energy_j(&self, st: &JointState) -> f64 {
        let w = Vector2::new(st.velocity_rad_s[0], st.velocity_rad_s[1]);
        0.5 * (w.transpose() * self.mass_matrix(st.position_rad[1]) * w)[(0, 0)]
            + self.potential_energy_j(st.position_rad[1])
    }

    /// Amplifier: volts to joint torque, with the command saturated at the axis maximum.
    pub fn voltage_to_torque_nm(&self, axis: usize, voltage_v: f64) -> f64 {
        let v = voltage_v.clamp(-self.max_voltage_v[axis], self.max_voltage_v[axis]);
        v * self.torque_per_volt_nm_per_v[axis]
    }

    /// Encoder reading: whole counts (floor of the angle over one count).
    pub fn encoder_counts(&self, axis: usize, position_rad: f64) -> i64 {
        (position_rad / self.rad_per_count[axis]).floor() as i64
    }

    /// Joint accelerations for given torques and friction torques.
    #[inline]
    fn accel(&self, tilt: f64, vel: [f64; 2], drive: Vector2<f64>) -> Option<Vector2<f64>> {
        let rhs = drive - self.coupling_nm(tilt, vel) - self.gravity_nm(tilt);
        self.mass_matrix(tilt).try_inverse().map(|mi| mi * rhs)
    }

    /// Derivative of the state for moving joints in fixed directions `dir`
    /// (the friction branch is held over one step so RK4 sees a smooth field);
    /// joints with `locked` set are held at zero velocity.
    #[inline]
    fn derivative(
        &self,
        x: &Vector4<f64>,
        torque: &Vector2<f64>,
        dir: [f64; 2],
        locked: [bool; 2],
    ) -> Vector4<f64> {
        let tilt = x[1];
        let vel = [x[2], x[3]];
        let mut fr = Vector2::zeros();
        for i in 0..2 {
            if !locked[i] {
                fr[i] = self.friction[i].moving_nm(dir[i], vel[i]);
            }
        }
        let acc = match (locked[0], locked[1]) {
            (false, false) => self
                .accel(tilt, vel, torque - fr)
                .unwrap_or_else(Vector2::zeros),
            (true, true) => Vector2::zeros(),
            (lock0, _) => {
                // One joint locked: the other moves with its own diagonal inertia.
                let j = if lock0 { 1 } else { 0 };
                let m = self.mass_matrix(tilt);
                let rhs =
                    torque[j] - fr[j] - self.coupling_nm(tilt, vel)[j] - self.gravity_nm(tilt)[j];
                let mut a = Vector2::zeros();
                a[j] = rhs / m[(j, j)];
                a
            }
        };
        Vector4::new(x[2], x[3], acc[0], acc[1])
    }

    /// Friction torque a resting joint `i` must supply to stay at rest while the
    /// other joint moves (or rests too), for the break-away test.
    fn holding_torque(
        &self,
        st: &JointState,
        torque: &Vector2<f64>,
        i: usize,
        other_locked: bool,
    ) -> f64 {
        let tilt = st.position_rad[1];
        let vel = st.velocity_rad_s;
        let c = self.coupling_nm(tilt, vel);
        let g = self.gravity_nm(tilt);
        let j = 1 - i;
        let m = self.mass_matrix(tilt);
        let aj = if other_locked {
            0.0
        } else {
            let dir = if vel[j] != 0.0 { vel[j].signum() } else { 1.0 };
            (torque[j] - self.friction[j].moving_nm(dir, vel[j]) - c[j] - g[j]) / m[(j, j)]
        };
        torque[i] - c[i] - g[i] - m[(i, j)] * aj
    }

    /// Advance the state by `dt_s` with joint torques held constant (zero-order
    /// hold, as a servo loop applies them). Classical RK4 on the smooth branch;
    /// stiction is decided at step boundaries (Karnopp). A step in which a
    /// moving joint's velocity crosses zero is redone as two half steps, down
    /// to 1/2^[`ZERO_CROSSING_HALVINGS`] of it, so the reversal is located
    /// within a small fraction of the step: otherwise the joint would carry
    /// its old friction branch past zero for up to a whole step and then have
    /// its overshoot clipped to rest, which adds or removes energy that no
    /// torque accounts for (a free pan shaken by the spinning tilt reverses
    /// twice a turn, and the clipped overshoot, through the coupling
    /// M12·ω1·ω2, was tenths of a joule per reversal at tens of rad/s).
    pub fn step(&self, st: &mut JointState, torque_nm: [f64; 2], dt_s: f64) {
        let mut budget = MAX_STEPS_PER_PERIOD;
        self.step_locating_reversals(st, torque_nm, dt_s, ZERO_CROSSING_HALVINGS, &mut budget);
    }

    fn step_locating_reversals(
        &self,
        st: &mut JointState,
        torque_nm: [f64; 2],
        dt_s: f64,
        halvings_left: u32,
        budget: &mut u32,
    ) {
        let before = *st;
        *budget = budget.saturating_sub(1);
        let reversed = self.step_once(st, torque_nm, dt_s);
        // A joint that reverses in every part of the step (chattering at
        // rest) stops the halving once the budget is spent.
        if reversed && halvings_left > 0 && *budget >= 2 {
            *st = before;
            let half = 0.5 * dt_s;
            for _ in 0..2 {
                self.step_locating_reversals(st, torque_nm, half, halvings_left - 1, budget);
            }
        }
    }

    /// One RK4 step on the friction branch the joints start it on; true if a
    /// moving joint's velocity crossed zero (it was brought to rest).
    fn step_once(&self, st: &mut JointState, torque_nm: [f64; 2], dt_s: f64) -> bool {
        let mut reversed = false;
        let tau = Vector2::new(torque_nm[0], torque_nm[1]);
        // Decide which joints are locked by stiction for this step.
        let mut locked = [false; 2];
        let mut dir = [1.0; 2];
        for i in 0..2 {
            if self.friction[i] == JointFriction::ZERO {
                st.stuck[i] = false;
            }
            if st.stuck[i] {
                let hold = self.holding_torque(st, &tau, i, st.stuck[1 - i]);
                if hold.abs() <= self.friction[i].stiction_nm {
                    locked[i] = true;
                } else {
                    st.stuck[i] = false;
                    dir[i] = hold.signum();
                }
            } else if st.velocity_rad_s[i] != 0.0 {
                dir[i] = st.velocity_rad_s[i].signum();
            }
        }
        let x = Vector4::new(
            st.position_rad[0],
            st.position_rad[1],
            st.velocity_rad_s[0],
            st.velocity_rad_s[1],
        );
        let k1 = self.derivative(&x, &tau, dir, locked);
        let k2 = self.derivative(&(x + k1 * (0.5 * dt_s)), &tau, dir, locked);
        let k3 = self.derivative(&(x + k2 * (0.5 * dt_s)), &tau, dir, locked);
        let k4 = self.derivative(&(x + k3 * dt_s), &tau, dir, locked);
        let xn = x + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (dt_s / 6.0);
        st.position_rad = [xn[0], xn[1]];
        st.velocity_rad_s = [xn[2], xn[3]];
        for i in 0..2 {
            if locked[i] {
                st.velocity_rad_s[i] = 0.0;
                continue;
            }
            // A moving joint whose velocity crossed zero comes to rest; whether
            // it breaks free again is decided at the next step.
            let has_friction = !(self.friction[i] == JointFriction::ZERO);
            if has_friction && (st.velocity_rad_s[i] * dir[i] < 0.0) {
                st.velocity_rad_s[i] = 0.0;
                st.stuck[i] = true;
                reversed = true;
            }
        }
        reversed
    }

    /// Linearisation about rest at tilt `tilt_rad` (report E2–E5), state
    /// (θ1, θ2, θ̇1, θ̇2), input (τ1, τ2); Coulomb friction cancelled, viscous
    /// kept (the positive-direction coefficients, as in the report's
    /// initialisation file).
    pub fn linearize(&self, tilt_rad: f64) -> (Matrix4<f64>, Matrix4x2<f64>) {
        let m = self.mass_matrix(tilt_rad);
        let mi = m.try_inverse().unwrap_or_else(Matrix2::zeros);
        let dg = Matrix2::new(0.0, 0.0, 0.0, self.gravity_stiffness_nm_per_rad(tilt_rad));
        let fv = Matrix2::new(
            self.friction[0].viscous_positive_nm_s_per_rad,
            0.0,
            0.0,
            self.friction[1].viscous_positive_nm_s_per_rad,
        );
        let a21 = -mi * dg;
        let a22 = -mi * fv;
        let mut a = Matrix4::zeros();
        a[(0, 2)] = 1.0;
        a[(1, 3)] = 1.0;
        a.fixed_view_mut::<2, 2>(2, 0).copy_from(&a21);
        a.fixed_view_mut::<2, 2>(2, 2).copy_from(&a22);
        let mut b = Matrix4x2::zeros();
        b.fixed_view_mut::<2, 2>(2, 0).copy_from(&mi);
        (a, b)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::profile;

    fn model() -> PanTiltModel {
        let p = profile::parse(profile::EMBEDDED_DEFAULT, "x")
            .unwrap()
            .profile;
        PanTiltModel::from_profile(&p)
    }

    #[test]
    fn energy_terms_sum_to_the_energy_and_scale_alone() {
        let m = model();
        for (tilt, w) in [(0.3, [1.5, -20.0]), (2.9, [-4.0, 60.0]), (-1.2, [0.7, 0.0])] {
            let st = JointState {
                position_rad: [0.0, tilt],
                velocity_rad_s: w,
                stuck: [false; 2],
            };
            let terms = m.energy_terms_j(tilt, w);
            let sum: f64 = terms.iter().sum();
            assert!(
                (sum - m.energy_j(&st)).abs() < 1e-12 * (1.0 + sum.abs()),
                "{sum}"
            );
            // Doubling m22 changes only its own term, by exactly itself.
            let mut m2 = m;
            m2.m22 *= 2.0;
            let d: Vec<f64> = m2
                .energy_terms_j(tilt, w)
                .iter()
                .zip(terms)
                .map(|(a, b)| a - b)
                .collect();
            assert!((d[5] - terms[5]).abs() <= 1e-12 * terms[5].abs(), "{d:?}");
            assert!(d.iter().enumerate().all(|(i, x)| i == 5 || *x == 0.0));
        }
    }

    #[test]
    fn gravity_at_quarter_turn_matches_model_md() {
        let g = model().gravity_nm(std::f64::consts::FRAC_PI_4);
        assert!((g[1] + 0.300).abs() < 0.002, "{}", g[1]);
    }

    /// The total energy (kinetic and potential) of a tilt spinning freely with
    /// the pan idle and shaken by it, after `duration_s` in steps of `dt_s`.
    fn free_spin_energy_j(m: &PanTiltModel, halvings: u32, dt_s: f64, duration_s: f64) -> f64 {
        let mut st = JointState::at(0.0, 0.3);
        st.velocity_rad_s = [0.0, 80.0];
        st.stuck = [false, false];
        let steps = (duration_s / dt_s).round() as usize;
        for _ in 0..steps {
            let mut budget = MAX_STEPS_PER_PERIOD;
            m.step_locating_reversals(&mut st, [0.0, 0.0], dt_s, halvings, &mut budget);
        }
        m.energy_j(&st)
    }

    /// The pan reverses twice a turn of the tilt; at 1 ms steps the energy
    /// left after 0.4 s agrees with 10 µs steps once the reversals are
    /// located (it did not when each reversal was clipped at the step's end).
    #[test]
    fn reversals_are_located_so_energy_matches_fine_steps() {
        let m = model();
        let fine = free_spin_energy_j(&m, 0, 1e-5, 0.4);
        let coarse = free_spin_energy_j(&m, ZERO_CROSSING_HALVINGS, 1e-3, 0.4);
        let unlocated = free_spin_energy_j(&m, 0, 1e-3, 0.4);
        let start = {
            let mut st = JointState::at(0.0, 0.3);
            st.velocity_rad_s = [0.0, 80.0];
            m.energy_j(&st)
        };
        let lost = start - fine;
        assert!(lost > 0.0);
        // (Clipped at the step's end: 3.6 % of the energy lost; located: 0.01 %.)
        assert!(
            (coarse - fine).abs() < 0.002 * lost,
            "{coarse} vs {fine} (lost {lost})"
        );
        assert!(
            (unlocated - fine).abs() > 0.01 * lost,
            "{unlocated} vs {fine}"
        );
    }

    #[test]
    fn stiction_holds_below_breakaway() {
        let m = model();
        // Pan: 2.0 V is below its 2.5 V break-away.
        let mut st = JointState::at(0.0, std::f64::consts::PI);
        for _ in 0..1000 {
            m.step(&mut st, [m.voltage_to_torque_nm(0, 2.0), 0.0], 0.001);
        }
        assert_eq!(st.position_rad[0], 0.0);
        let mut st = JointState::at(0.0, std::f64::consts::PI);
        for _ in 0..1000 {
            m.step(&mut st, [m.voltage_to_torque_nm(0, 3.0), 0.0], 0.001);
        }
        assert!(st.velocity_rad_s[0] > 0.5);
    }
}
