//! Controller settings the host sends: PID gains, the pan LQG design (with
//! its friction model) and the tilt's model-based controller.

/// PID gains for one axis, the fields of the host's `profile::Pid`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PidGains {
    pub kp_nm_per_rad: f32,
    pub ki_nm_per_rad_s: f32,
    pub kd_nm_s_per_rad: f32,
    pub derivative_pole_rad_s: f32,
    pub integrator_limit_nm: f32,
}

/// The pan joint's friction model, as the LQG feed-forward uses it.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Friction {
    pub coulomb_positive_nm: f64,
    pub viscous_positive_nm_s_per_rad: f64,
    pub coulomb_negative_nm: f64,
    pub viscous_negative_nm_s_per_rad: f64,
    pub stiction_nm: f64,
}

/// A pan LQG controller designed on the host (the Riccati solutions need a
/// linear-algebra library the device need not have): everything the device's
/// per-period update uses.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LqgDesign {
    pub inertia_kg_m2: f64,
    pub viscous_model_nm_s_per_rad: f64,
    pub friction: Friction,
    /// State feedback on (position error, velocity error).
    pub k: [f64; 2],
    /// Observer model on (position, velocity, disturbance torque), row-major.
    pub ad: [[f64; 3]; 3],
    /// Its torque input column.
    pub bd: [f64; 3],
    /// Update-form observer gain.
    pub m: [f64; 3],
    /// Half an encoder count, added to each reading.
    pub half_count_rad: f64,
    /// Below this reference speed the reference is at rest.
    pub reference_rest_rad_s: f64,
    /// Break-away kick = this × stiction.
    pub kick_margin: f64,
    /// Length of the break-away kick, servo periods.
    pub kick_periods: u32,
}

/// The tilt's model-based controller, designed on the host from its model
/// of the tilt: everything the device's plan, observer and control law use.
/// All values f64, in this order on the wire.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TiltModel {
    pub period_s: f64,
    /// Tilt inertia M22, kg·m².
    pub inertia_kg_m2: f64,
    /// Gravity G2(θ) = −(g_s·sin θ + g_c·cos θ), N·m.
    pub gravity_sin_nm: f64,
    pub gravity_cos_nm: f64,
    pub friction: Friction,
    /// The Coulomb term's smoothing speed, rad/s.
    pub friction_smoothing_rad_s: f64,
    pub kp_nm_per_rad: f64,
    pub kd_nm_s_per_rad: f64,
    pub ki_nm_per_rad_s: f64,
    pub integral_dead_band_rad: f64,
    pub integrator_limit_nm: f64,
    /// Observer gains (current-estimator form).
    pub observer_l_position: f64,
    pub observer_l_velocity_per_s: f64,
    /// Fraction of the torque limit a planned move may use.
    pub torque_budget_fraction: f64,
    pub min_move_s: f64,
}

impl TiltModel {
    /// The fields in wire order.
    pub fn to_array(&self) -> [f64; 19] {
        let f = &self.friction;
        [
            self.period_s,
            self.inertia_kg_m2,
            self.gravity_sin_nm,
            self.gravity_cos_nm,
            f.coulomb_positive_nm,
            f.viscous_positive_nm_s_per_rad,
            f.coulomb_negative_nm,
            f.viscous_negative_nm_s_per_rad,
            f.stiction_nm,
            self.friction_smoothing_rad_s,
            self.kp_nm_per_rad,
            self.kd_nm_s_per_rad,
            self.ki_nm_per_rad_s,
            self.integral_dead_band_rad,
            self.integrator_limit_nm,
            self.observer_l_position,
            self.observer_l_velocity_per_s,
            self.torque_budget_fraction,
            self.min_move_s,
        ]
    }

    /// From the fields in wire order.
    pub fn from_array(v: [f64; 19]) -> Self {
        Self {
            period_s: v[0],
            inertia_kg_m2: v[1],
            gravity_sin_nm: v[2],
            gravity_cos_nm: v[3],
            friction: Friction {
                coulomb_positive_nm: v[4],
                viscous_positive_nm_s_per_rad: v[5],
                coulomb_negative_nm: v[6],
                viscous_negative_nm_s_per_rad: v[7],
                stiction_nm: v[8],
            },
            friction_smoothing_rad_s: v[9],
            kp_nm_per_rad: v[10],
            kd_nm_s_per_rad: v[11],
            ki_nm_per_rad_s: v[12],
            integral_dead_band_rad: v[13],
            integrator_limit_nm: v[14],
            observer_l_position: v[15],
            observer_l_velocity_per_s: v[16],
            torque_budget_fraction: v[17],
            min_move_s: v[18],
        }
    }
}
