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
        // Every term of the balance is averaged over the same M pairs of
        // edges (a + j, b + j), |j| ≤ M/2, as the energies are: the balance
        // holds exactly for each pair, so it holds for their mean. (Summing
        // work and losses between the centres instead would set them against
        // energies averaged over other spans: with the pan swinging twice a
        // turn the energy is far from linear over a block.)
        let (lo, hi) = (a - M / 2, b + M / 2);
        let other_axis = &self.other_friction;
        // Running sums from `lo`: work of this motor, of the other, the other
        // axis's friction losses, ∫ω²dt of this axis (each period's chord
        // velocity times its travel), and its travel.
        let mut running = vec![[0.0; 5]; hi - lo + 1];
        for k in lo..hi {
            let d_me = w[k + 1][me] - w[k][me];
            let d_other = w[k + 1][other] - w[k][other];
            let dt_s = w[k + 1][0] - w[k][0];
            let v_other = vel(k.max(2), other);
            // Below a deadband the other axis is taken to be at rest (encoder
            // noise must not count as motion). The friction branch follows
            // the smoothed velocity; the viscous term the period's own chord
            // (a central difference over ±2 periods shrinks the pan's swing,
            // twice a turn, by a few per cent at the tilt's top speeds).
            let loss = if v_other.abs() > 0.5 && dt_s > 0.0 {
                other_axis.moving_nm(v_other.signum(), d_other / dt_s) * d_other
            } else {
                0.0
            };
            let r = running[k - lo];
            running[k + 1 - lo] = [
                // The applied torque, period by period (telemetry), not k·V asked.
                r[0] + w[k][2 + me] * d_me,
                r[1] + w[k][2 + other] * d_other,
                r[2] + loss,
                r[3] + if dt_s > 0.0 { d_me * d_me / dt_s } else { 0.0 },
                r[4] + d_me,
            ];
        }
        let block_mean = |c: usize, i: usize| {
            running[c - M / 2 - lo..=c + M / 2 - lo]
                .iter()
                .map(|r| r[i])
                .sum::<f64>()
                / M as f64
        };
        let change = |i: usize| block_mean(b, i) - block_mean(a, i);
        let dtheta = change(4);
        if dtheta.abs() < 1e-6 {
            return None;
        }
        let (work_me, work_other, loss_other, s2) = (change(0), change(1), change(2), change(3));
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

#[cfg(test)]
mod tests {
    use super::super::{Sweep, SweepConfig};
    use crate::model::dynamics::{JointState, PanTiltModel};
    use crate::profile;
    use crate::rig::AxisId;

    /// The balance of a window of the model's own motion (exact positions,
    /// no encoder): the tilt spun up at a constant torque, the pan idle and
    /// swinging under it. Returns the point's error from the tilt's friction
    /// line at its velocity, as a fraction of the Coulomb friction.
    fn window_error(tilt_torque_nm: f64, start_rad_s: f64) -> f64 {
        let p = profile::parse(profile::EMBEDDED_DEFAULT, "x")
            .unwrap()
            .profile;
        let model = PanTiltModel::from_profile(&p);
        let mut sweep = Sweep::new(SweepConfig::for_axis(AxisId::Tilt, &p), &p).unwrap();
        let mut st = JointState::at(0.0, std::f64::consts::PI);
        st.velocity_rad_s = [0.0, start_rad_s];
        st.stuck = [false, false];
        let dt_s = 1e-3;
        let torque = [0.0, tilt_torque_nm];
        // Let the pan's swing under the spinning tilt build up first.
        for _ in 0..300 {
            model.step(&mut st, torque, dt_s);
        }
        for k in 0..450 {
            let [pan, tilt] = st.position_rad;
            sweep
                .window_samples
                .push([k as f64 * dt_s, pan, tilt, torque[0], torque[1]]);
            model.step(&mut st, torque, dt_s);
        }
        let e = sweep.energy_point().expect("a long enough window");
        let f = model.friction[1];
        let line = f.coulomb_positive_nm + f.viscous_positive_nm_s_per_rad * e.velocity_rad_s;
        (e.torque_nm - line) / f.coulomb_positive_nm
    }

    /// The pan swings twice a turn, so the energy is far from linear over
    /// the block each edge is averaged on, and a central difference over
    /// ±2 periods shrinks the swing's speed. Work and losses averaged over
    /// the same pairs of edges as the energies, and the pan's viscous loss
    /// and ∫ω² from each period's own chord, keep windows of spin-ups and
    /// coasts from 30 to 130 rad/s within 0.47 % rms of Coulomb of the line
    /// (summed between the block centres with the smoothed velocities: 0.65 %
    /// rms, up to 1.8 %, the fastest windows the furthest off).
    #[test]
    fn windows_of_spin_ups_and_coasts_land_on_the_friction_line() {
        let mut errors = Vec::new();
        for torque_nm in [0.0, 0.56, 0.63, 0.7] {
            for start_rad_s in [30.0, 50.0, 70.0, 90.0, 110.0, 130.0] {
                errors.push(window_error(torque_nm, start_rad_s));
            }
        }
        let rms = (errors.iter().map(|e| e * e).sum::<f64>() / errors.len() as f64).sqrt();
        let worst = errors.iter().fold(0.0_f64, |m, e| m.max(e.abs()));
        assert!(
            rms < 0.0055,
            "rms {:.3} % of Coulomb: {errors:?}",
            100.0 * rms
        );
        assert!(worst < 0.012, "worst {:.3} % of Coulomb", 100.0 * worst);
    }
}
