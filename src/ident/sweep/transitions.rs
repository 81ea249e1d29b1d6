//! Moves between phases: from a voltage's spin-up to its coast, to the next
//! voltage, through a stop, to the end.

use super::{Measure, Next, Phase, Sweep, SweepStatus, WindowAcc};
use crate::rig::{AxisId, Command};

impl Sweep {
    /// A voltage's spin-up is over: coast (energy-balance sweeps, if the
    /// axis is fast enough), or go on to the next voltage.
    pub(super) fn end_voltage(
        &mut self,
        t: f64,
        pos: f64,
        sign: f64,
        index: usize,
        voltage_start_s: f64,
    ) -> Vec<Command> {
        let v = self.velocity_over(0.02).unwrap_or(0.0);
        if !self.cfg.energy_balance
            || self.cfg.coast_windows == 0
            || v.abs() < self.cfg.coast_min_rad_s
        {
            return self.next_voltage(t, sign, index);
        }
        self.window = WindowAcc {
            t0_s: t,
            pos0_rad: pos,
            vel0_rad_s: v,
            ..Default::default()
        };
        self.window_samples.clear();
        self.phase = Phase::Measure(Measure {
            sign,
            index,
            steady: false,
            start_s: t,
            window: 0,
            voltage_start_s,
            coasting: true,
            coast_from_rad_s: v.abs(),
        });
        vec![self.voltage_cmd(0.0, 0.0, 0.0)]
    }

    pub(super) fn next_voltage(&mut self, t: f64, sign: f64, index: usize) -> Vec<Command> {
        let next = index + 1;
        if next < self.cfg.voltages_v.len() {
            if self.cfg.stop_between_voltages {
                self.begin_stop(t, Next::Point(sign, next), true)
            } else {
                self.start_point(t, sign, next)
            }
        } else if sign > 0.0 {
            self.begin_stop(t, Next::Sweep(-1.0), true)
        } else {
            self.begin_stop(t, Next::Finish, true)
        }
    }

    pub(super) fn start_point(&mut self, t: f64, sign: f64, index: usize) -> Vec<Command> {
        let v = sign * self.cfg.voltages_v[index];
        self.phase = Phase::Settle {
            sign,
            index,
            start_s: t,
        };
        let mut cmds = Vec::new();
        if self.me() == AxisId::Tilt && !self.cfg.hold_other {
            // The pan runs free while the tilt spins (the energy balance
            // charges its friction losses from the pan's coefficients).
            cmds.push(Command::Idle { axis: AxisId::Pan });
        }
        cmds.push(self.voltage_cmd(sign * self.cfg.kick_voltage_v, v, self.cfg.kick_duration_s));
        cmds
    }

    pub(super) fn begin_stop(&mut self, t: f64, next: Next, brake: bool) -> Vec<Command> {
        let v = self.velocity_over(0.05).unwrap_or(0.0);
        let braking = brake && v.abs() > 0.5;
        self.phase = Phase::Stop {
            next,
            since_s: t,
            still_since_s: None,
            braking,
        };
        if braking {
            vec![self.voltage_cmd(0.0, -v.signum() * self.max_voltage_v, 0.0)]
        } else {
            vec![self.voltage_cmd(0.0, 0.0, 0.0)]
        }
    }

    pub(super) fn after_stop(&mut self, t: f64, pos: f64, next: Next) -> Vec<Command> {
        match next {
            Next::Ramp(sign) => {
                self.phase = Phase::Ramp {
                    sign,
                    start_s: t,
                    start_rad: pos,
                };
                vec![self.voltage_cmd(0.0, 0.0, 0.0)]
            }
            Next::Sweep(sign) => self.start_point(t, sign, 0),
            Next::Point(sign, index) => self.start_point(t, sign, index),
            Next::Finish => {
                self.phase = Phase::Done;
                self.status = SweepStatus::Done;
                self.voltage_now_v = 0.0;
                vec![
                    Command::Idle { axis: self.me() },
                    Command::Idle { axis: self.other() },
                    Command::Disarm,
                ]
            }
        }
    }
}
