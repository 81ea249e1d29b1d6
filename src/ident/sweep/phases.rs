//! The state machine's step: each telemetry sample goes to the method of the
//! phase the sweep is in.

use super::{Measure, Next, Phase, Sweep, SweepPoint, WindowAcc, COAST_TIMEOUT_S, ENERGY_TERMS};
use crate::ident::fit::{Flag, FrictionPoint};
use crate::rig::{AxisId, Command, Sample};
use std::f64::consts::TAU;

impl Sweep {
    /// One sample: safety checks common to every phase, the position
    /// history, then the phase's own step.
    pub(super) fn on_sample(&mut self, s: &Sample) -> Vec<Command> {
        let t = s.t_s;
        self.last_t_s = t;
        if !matches!(self.phase, Phase::NotStarted | Phase::Done | Phase::Aborted) {
            if s.armed && !s.tripped {
                self.seen_armed = true;
            } else if self.seen_armed {
                // A trip or disarm shows in the samples even if its message was lost.
                return self.cancel(if s.tripped {
                    "the rig tripped (seen in its telemetry)"
                } else {
                    "the rig disarmed (seen in its telemetry)"
                });
            }
        }
        let pos = s.counts[self.axis] as f64 * self.rad_per_count;
        self.history.push_back((t, pos));
        while self.history.len() > 400 {
            self.history.pop_front();
        }
        match self.phase {
            Phase::NotStarted | Phase::Done | Phase::Aborted => Vec::new(),
            Phase::Preparing { until_s } => self.on_preparing(t, until_s),
            Phase::Ramp {
                sign,
                start_s,
                start_rad,
            } => self.on_ramp(t, pos, sign, start_s, start_rad),
            Phase::Settle {
                sign,
                index,
                start_s,
            } => self.on_settle(t, pos, sign, index, start_s),
            Phase::Measure(m) => self.on_measure(s, pos, m),
            Phase::Stop {
                next,
                since_s,
                still_since_s,
                braking,
            } => self.on_stop(t, pos, next, since_s, still_since_s, braking),
        }
    }

    /// Waiting for the other axis to reach its hold.
    fn on_preparing(&mut self, t: f64, until_s: f64) -> Vec<Command> {
        if t < until_s {
            return Vec::new();
        }
        let mut cmds = Vec::new();
        if self.me() == AxisId::Tilt {
            cmds.push(Command::Idle { axis: AxisId::Tilt });
        }
        // Wait until the axis is still before the first break-away ramp.
        cmds.extend(self.begin_stop(t, Next::Ramp(1.0), false));
        cmds
    }

    /// A slow voltage ramp from rest until the axis moves: its break-away.
    fn on_ramp(
        &mut self,
        t: f64,
        pos: f64,
        sign: f64,
        start_s: f64,
        start_rad: f64,
    ) -> Vec<Command> {
        let moved = (pos - start_rad).abs() > 8.0 * self.rad_per_count;
        let v = (t - start_s) * self.cfg.ramp_v_per_s;
        if moved || v > self.max_voltage_v {
            if moved {
                self.breakaway_v[if sign > 0.0 { 0 } else { 1 }] = Some(self.voltage_now_v.abs());
            }
            let next = if sign > 0.0 {
                Next::Ramp(-1.0)
            } else {
                Next::Sweep(1.0)
            };
            return self.begin_stop(t, next, false);
        }
        // Host-side ramp: a new constant voltage each batch (no kick).
        if (v - self.voltage_now_v.abs()).abs() >= 0.01 {
            return vec![self.voltage_cmd(0.0, sign * v, 0.0)];
        }
        Vec::new()
    }

    /// At a voltage, waiting for a steady speed (or the timeout) before its
    /// first window.
    fn on_settle(
        &mut self,
        t: f64,
        pos: f64,
        sign: f64,
        index: usize,
        start_s: f64,
    ) -> Vec<Command> {
        let elapsed = t - start_s;
        if elapsed < self.cfg.min_settle_s {
            return Vec::new();
        }
        let steady = match (self.velocity_over(0.1), self.velocity_at_lag(0.1, 0.1)) {
            (Some(v1), Some(v0)) => {
                let accel = (v1 - v0) / 0.1;
                self.inertia_kg_m2 * accel.abs()
                    < self.cfg.steady_fraction * (self.torque_per_volt * self.voltage_now_v).abs()
            }
            _ => false,
        };
        if steady || elapsed >= self.cfg.settle_timeout_s {
            self.window = WindowAcc {
                t0_s: t,
                pos0_rad: pos,
                vel0_rad_s: self.velocity_over(0.02).unwrap_or(0.0),
                ..Default::default()
            };
            self.window_samples.clear();
            self.phase = Phase::Measure(Measure {
                sign,
                index,
                steady,
                start_s: t,
                window: 0,
                voltage_start_s: start_s,
                coasting: false,
                coast_from_rad_s: 0.0,
            });
        }
        Vec::new()
    }

    /// Inside a window (driven or coasting): accumulate the sample, and
    /// close the window when its end rule says so.
    fn on_measure(&mut self, s: &Sample, pos: f64, m: Measure) -> Vec<Command> {
        let t = s.t_s;
        let tilt_now = s.position_rad[1];
        self.window.gravity_sum_nm += self.model.gravity_nm(tilt_now)[self.axis];
        self.window.voltage_sum_v += s.voltage_v[self.axis];
        self.window.torque_sum_nm += s.torque_nm[self.axis];
        self.window.n += 1;
        self.window_samples.push([
            t,
            s.counts[0] as f64 * self.model.rad_per_count[0],
            s.counts[1] as f64 * self.model.rad_per_count[1],
            s.torque_nm[0],
            s.torque_nm[1],
        ]);
        let elapsed = t - m.start_s;
        let travel = pos - self.window.pos0_rad;
        let turns = (travel.abs() / TAU).floor() as i64;
        let whole_turns = self.me() == AxisId::Tilt;
        let mut end = false;
        if m.coasting {
            // Long windows down to the floor speed, in equal bands of speed:
            // the edges' kinetic-energy noise is small beside all that
            // friction dissipated (the balance ends each on a whole turn).
            let end_rad_s = self.coast_window_end_rad_s(m.coast_from_rad_s, m.window);
            end = self
                .velocity_over(0.02)
                .is_some_and(|v| v.abs() < end_rad_s)
                || elapsed >= COAST_TIMEOUT_S;
        } else if elapsed >= self.cfg.window_s {
            if !whole_turns {
                end = true;
            } else {
                match self.window.turns_at_window {
                    None => self.window.turns_at_window = Some(turns),
                    Some(n0) => end = turns > n0,
                }
                // A slow axis may not finish a turn: end at twice the window.
                end |= elapsed >= 4.0 * self.cfg.window_s;
            }
        }
        if !self.continuous {
            let (lo, hi) = self.position_limits_rad;
            let margin = 0.2 * (hi - lo);
            end |= pos < lo + margin || pos > hi - margin;
        }
        // Coasting, the axis only slows down.
        let too_fast = !m.coasting
            && self
                .velocity_over(0.02)
                .is_some_and(|v| v.abs() > self.cfg.velocity_cap_rad_s);
        if too_fast && elapsed < 0.5 * self.cfg.window_s {
            // Too short to be worth a point: move on.
            return self.end_voltage(t, pos, m.sign, m.index, m.voltage_start_s);
        }
        end |= too_fast;
        if !end {
            return Vec::new();
        }
        self.close_window(t, pos, travel, too_fast, m)
    }

    /// Record the window just ended as a point, then start the next window
    /// of this voltage or move on.
    fn close_window(
        &mut self,
        t: f64,
        pos: f64,
        travel: f64,
        too_fast: bool,
        m: Measure,
    ) -> Vec<Command> {
        let dt = t - self.window.t0_s;
        let v_mean = travel / dt.max(1e-9);
        let v_end = self.velocity_over(0.02).unwrap_or(v_mean);
        // What the loop applied (its telemetry), not what was asked.
        let n_avg = self.window.n.max(1) as f64;
        let volts = self.window.voltage_sum_v / n_avg;
        let applied_nm = self.window.torque_sum_nm / n_avg;
        let (v_mean, torque, inertial, gravity, other_loss, terms) = match self.energy_point() {
            Some(e) => (
                e.velocity_rad_s,
                e.torque_nm,
                e.kinetic_nm,
                e.potential_nm,
                e.other_loss_nm,
                e.terms_nm,
            ),
            None => {
                let inertial = self.inertia_kg_m2 * (v_end - self.window.vel0_rad_s) / dt.max(1e-9);
                let gravity = self.window.gravity_sum_nm / n_avg;
                (
                    v_mean,
                    applied_nm - inertial - gravity,
                    inertial,
                    gravity,
                    0.0,
                    [0.0; ENERGY_TERMS],
                )
            }
        };
        self.window_samples.clear();
        let mut flags = Vec::new();
        if !m.steady {
            flags.push(Flag::NotSteady);
        }
        self.points.push(SweepPoint {
            point: FrictionPoint {
                voltage_v: volts,
                torque_nm: torque,
                velocity_rad_s: v_mean,
            },
            flags,
            window_s: dt,
            turns: travel.abs() / TAU,
            inertial_nm: inertial,
            gravity_nm: gravity,
            other_loss_nm: other_loss,
            energy_terms_nm: terms,
            t_s: t,
        });
        let (more, windows) = if m.coasting {
            let fast_enough = v_end.abs() >= self.cfg.coast_min_rad_s;
            (
                m.window + 1 < self.cfg.coast_windows && fast_enough,
                self.cfg.coast_windows,
            )
        } else {
            (
                !too_fast && t - m.voltage_start_s < 30.0,
                self.cfg.windows_per_voltage.max(1),
            )
        };
        let more = more && m.window + 1 < windows;
        if more {
            self.window = WindowAcc {
                t0_s: t,
                pos0_rad: pos,
                vel0_rad_s: v_end,
                ..Default::default()
            };
            self.phase = Phase::Measure(Measure {
                start_s: t,
                window: m.window + 1,
                ..m
            });
            return Vec::new();
        }
        if m.coasting {
            self.next_voltage(t, m.sign, m.index)
        } else {
            self.end_voltage(t, pos, m.sign, m.index, m.voltage_start_s)
        }
    }

    /// The speed (a magnitude, rad/s) at which coast window `window` ends,
    /// for a coast that began at `from_rad_s`: the span down to
    /// `coast_min_rad_s` cut into `coast_windows` equal bands of speed, so
    /// the last window ends at the floor.
    pub(super) fn coast_window_end_rad_s(&self, from_rad_s: f64, window: usize) -> f64 {
        let floor = self.cfg.coast_min_rad_s;
        let n = self.cfg.coast_windows.max(1);
        let left = n.saturating_sub(window + 1) as f64;
        floor + (from_rad_s - floor).max(0.0) * left / n as f64
    }

    /// Bringing the axis to rest (braking first if asked), then on to `next`.
    fn on_stop(
        &mut self,
        t: f64,
        pos: f64,
        next: Next,
        since_s: f64,
        still_since_s: Option<f64>,
        braking: bool,
    ) -> Vec<Command> {
        let v = self.velocity_over(0.05).unwrap_or(0.0);
        let mut cmds = Vec::new();
        let mut braking = braking;
        // Brake actively against the motion, then let friction hold it.
        if braking && (v.abs() < 0.5 || t - since_s > 8.0) {
            braking = false;
            cmds.push(self.voltage_cmd(0.0, 0.0, 0.0));
        }
        let still = v.abs() < 0.05;
        let still_since = match (still, still_since_s) {
            (true, None) => Some(t),
            (true, s) => s,
            (false, _) => None,
        };
        let settled = still_since.is_some_and(|s0| t - s0 >= 0.2);
        if !braking && (settled || t - since_s > 10.0) {
            cmds.extend(self.after_stop(t, pos, next));
        } else {
            self.phase = Phase::Stop {
                next,
                since_s,
                still_since_s: still_since,
                braking,
            };
        }
        cmds
    }
}
