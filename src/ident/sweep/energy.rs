//! A window's energy balance: what the swept axis's friction dissipated,
//! whatever the speed did over the window.

use super::{Sweep, ENERGY_TERMS, H, KINETIC_TERMS, M};
use std::f64::consts::TAU;

impl Sweep {
    /// The energy balance over the window: the swept motor's work k·V·Δθ, plus
    /// the other motor's work, less the change in kinetic and potential energy
    /// (the model's mass matrix and gravity) and the other axis's friction
    /// losses (the profile's friction), is what this axis's friction
    /// dissipated. For F = Fc + Fv·ω of one sign, that is Fc·Δθ + Fv·∫ω²dt,
    /// so (∫ω²dt/Δθ, dissipation/Δθ) lies exactly on the friction line
    /// however the speed varied — through gravity's pull over a turn, a
    /// spin-up, or the other axis's coupled motion.
    pub(super) fn energy_point(&self) -> Option<EnergyPoint> {
        let w = &self.window_samples;
        let n = w.len();
        if n < 2 * (H + M) + 10 || !self.cfg.energy_balance {
            return None;
        }
        let me = 1 + self.axis;
        let other = 1 + (1 - self.axis);
        let vel =
            |k: usize, col: usize| (w[k + 2][col] - w[k - 2][col]) / (w[k + 2][0] - w[k - 2][0]);
        // Edge velocities over ±H samples (wider smooths the pan's wobble away).
        let vel_wide =
            |k: usize, col: usize| (w[k + H][col] - w[k - H][col]) / (w[k + H][0] - w[k - H][0]);
        // Energies are averaged over M samples centred on each edge: the
        // encoder's noise in a single velocity estimate is what limits a window.
        let (a, mut b) = (H + M / 2, n - H - 1 - M / 2);
        // End the balance on the last whole turn of this axis within the
        // window: over whole turns gravity does no net work, so an error in
        // the model's gravity (mass, centre of mass, encoder zero) cancels.
        let me_col = 1 + self.axis;
        let travel = (w[b][me_col] - w[a][me_col]).abs();
        let turns = (travel / TAU).floor();
        if turns >= 1.0 {
            let target = turns * TAU;
            if let Some(k) = (a + M..=b).find(|&k| (w[k][me_col] - w[a][me_col]).abs() >= target) {
                b = k;
            }
        }
        let block = |c: usize| {
            let mut e = [0.0; ENERGY_TERMS];
            for (k, row) in w.iter().enumerate().skip(c - M / 2).take(M) {
                let t = self
                    .model
                    .energy_terms_j(row[2], [vel_wide(k, 1), vel_wide(k, 2)]);
                for (acc, x) in e.iter_mut().zip(t) {
                    *acc += x;
                }
            }
            e.map(|x| x / M as f64)
        };
        let (terms_a, terms_b) = (block(a), block(b));
        let kinetic = |t: &[f64; ENERGY_TERMS]| t[..KINETIC_TERMS].iter().sum::<f64>();
        let potential = |t: &[f64; ENERGY_TERMS]| t[KINETIC_TERMS..].iter().sum::<f64>();
        let (ke_a, pe_a) = (kinetic(&terms_a), potential(&terms_a));
        let (ke_b, pe_b) = (kinetic(&terms_b), potential(&terms_b));
        let dtheta = w[b][me] - w[a][me];
        if dtheta.abs() < 1e-6 {
            return None;
        }
        let other_axis = &self.other_friction;
        let (mut work_me, mut work_other, mut loss_other, mut s2) = (0.0, 0.0, 0.0, 0.0);
        for k in a..b {
            let d_other = w[k + 1][other] - w[k][other];
            work_other += w[k][2 + other] * d_other;
            // The applied torque, period by period (telemetry), not k·V asked.
            work_me += w[k][2 + me] * (w[k + 1][me] - w[k][me]);
            let v_other = vel(k.max(2), other);
            // Below a deadband the other axis is taken to be at rest (encoder
            // noise must not count as motion).
            if v_other.abs() > 0.5 {
                loss_other += other_axis.torque_nm(v_other) * d_other;
            }
            s2 += vel(k.max(2), me) * (w[k + 1][me] - w[k][me]);
        }
        let dissipated = work_me + work_other - (ke_b - ke_a) - (pe_b - pe_a) - loss_other;
        Some(EnergyPoint {
            velocity_rad_s: s2 / dtheta,
            torque_nm: dissipated / dtheta,
            kinetic_nm: (ke_b - ke_a) / dtheta,
            potential_nm: (pe_b - pe_a) / dtheta,
            other_loss_nm: loss_other / dtheta,
            terms_nm: std::array::from_fn(|i| (terms_b[i] - terms_a[i]) / dtheta),
        })
    }
}

pub(super) struct EnergyPoint {
    pub(super) velocity_rad_s: f64,
    pub(super) torque_nm: f64,
    pub(super) kinetic_nm: f64,
    pub(super) potential_nm: f64,
    pub(super) other_loss_nm: f64,
    pub(super) terms_nm: [f64; ENERGY_TERMS],
}
