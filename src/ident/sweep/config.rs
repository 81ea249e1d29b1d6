//! What a sweep is asked to do: its voltages, timings and windows.

use super::{voltage_cap_v, SweepError};
use crate::profile::Profile;
use crate::rig::AxisId;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// How to sweep one axis.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepConfig {
    pub axis: AxisId,
    /// Voltage magnitudes, swept in each direction in increasing order.
    pub voltages_v: Vec<f64>,
    pub kick_voltage_v: f64,
    pub kick_duration_s: f64,
    /// Least time at each voltage before the steadiness test.
    pub min_settle_s: f64,
    /// Measure anyway (the point is flagged not-steady) after this long.
    pub settle_timeout_s: f64,
    /// Steady when the inertial torque J·|a| is below this fraction of k·|V|.
    pub steady_fraction: f64,
    /// The averaging window (the tilt's runs on to a whole turn).
    pub window_s: f64,
    /// Where the other axis is held (pan sweep: the tilt), rad.
    pub hold_other_rad: f64,
    /// Tilt sweeps: keep the pan under its servo at `hold_other_rad` while
    /// the tilt spins, instead of letting it run free. The servo's work is
    /// in the energy balance (the applied torque from telemetry), and the
    /// held pan barely moves, so its kinetic energy and the friction losses
    /// charged for it stay small. (A pan sweep always holds the tilt.) On
    /// the report's rig it does not pay: the spinning paddle's product of
    /// inertia asks the pan for several N·m at tilt speeds of tens of rad/s,
    /// ten times its torque limit, so the pan's servo saturates and the pan
    /// still swings by about ±0.5 rad. Off by default.
    #[serde(default)]
    pub hold_other: bool,
    /// Time for the other axis to reach its hold before the sweep starts.
    pub prepare_s: f64,
    /// Break-away ramp rate, V/s.
    pub ramp_v_per_s: f64,
    /// Averaging windows per voltage: more than one samples the line along a
    /// spin-up (the model compensation keeps each on it).
    pub windows_per_voltage: usize,
    /// Stop a voltage's windows once the axis is this fast (keeps the other
    /// axis's coupled motion within its limits).
    pub velocity_cap_rad_s: f64,
    /// Bring the axis to rest between voltages (otherwise they follow as a staircase).
    pub stop_between_voltages: bool,
    /// Use the window's energy balance (needed when the other axis moves, as
    /// the pan does under a spinning tilt); otherwise compensate inertia and
    /// gravity directly, which is less noisy when the other axis is still.
    pub energy_balance: bool,
    /// Energy-balance sweeps: windows recorded coasting at zero voltage after
    /// each voltage's spin-up, one after another from the coast's start
    /// speed down to `coast_min_rad_s` in equal bands of speed (the last
    /// ends at the floor). Their kinetic-energy change has the opposite
    /// sign to a spin-up's at the same speed, which is what separates the
    /// inertia error from the friction line (see [`Sweep::inertia_correction`]).
    #[serde(default)]
    pub coast_windows: usize,
    /// A coast ends once the axis is slower than this (rad/s): below it the
    /// paddle's gravity dominates a turn.
    #[serde(default)]
    pub coast_min_rad_s: f64,
}

impl SweepConfig {
    /// Defaults for an axis of this profile. The tilt must go over the top
    /// against the paddle's gravity (0.42 N·m at worst), so its sweep starts
    /// near 8 V; the pan from just above its break-away.
    pub fn for_axis(axis: AxisId, p: &Profile) -> Self {
        let max = voltage_cap_v(axis, p);
        let voltages_v = match axis {
            AxisId::Pan => vec![3.0, 4.4, 5.8, 7.2, 8.6, 10.0],
            // The top voltage is the servo's cap (10.397 V for the report's rig).
            // Seven voltages, not three: each spin-up's windows are noisy
            // (mostly the window edges' kinetic energy at the highest
            // speeds), and the scatter of the fitted line averages down
            // with more spin-ups. On held-out seeds (6-25 perturbed, 1-10
            // exact) this takes the coefficients beyond 3 % / 5 % from 12
            // of 120 to 6, for about twice the rig time (100-115 s).
            AxisId::Tilt => vec![8.0, 8.4, 8.8, 9.2, 9.6, 10.0, max],
        };
        Self {
            axis,
            voltages_v: voltages_v.into_iter().filter(|v| *v <= max).collect(),
            kick_voltage_v: max,
            kick_duration_s: 0.002,
            min_settle_s: 0.6,
            settle_timeout_s: match axis {
                AxisId::Pan => 3.0,
                AxisId::Tilt => 0.4,
            },
            steady_fraction: 0.05,
            window_s: match axis {
                AxisId::Pan => 0.5,
                AxisId::Tilt => 0.4,
            },
            hold_other_rad: match axis {
                AxisId::Pan => PI / 2.0,
                AxisId::Tilt => 0.0,
            },
            hold_other: false,
            prepare_s: match axis {
                AxisId::Pan => 1.5,
                AxisId::Tilt => 3.0,
            },
            ramp_v_per_s: 2.0,
            windows_per_voltage: match axis {
                AxisId::Pan => 1,
                AxisId::Tilt => 6,
            },
            velocity_cap_rad_s: match axis {
                AxisId::Pan => f64::INFINITY,
                // The paddle's product of inertia shakes the pan by about
                // ±0.33 rad whatever the tilt's speed, so the pan's velocity
                // swings by about a third of the tilt's: 150 rad/s keeps it
                // well under the pan's limit.
                AxisId::Tilt => 150.0,
            },
            stop_between_voltages: axis == AxisId::Tilt,
            energy_balance: axis == AxisId::Tilt,
            coast_windows: match axis {
                AxisId::Pan => 0,
                AxisId::Tilt => 1,
            },
            coast_min_rad_s: 40.0,
        }
    }

    pub fn validate(&self, p: &Profile) -> Result<(), SweepError> {
        let max = voltage_cap_v(self.axis, p);
        if !(self.kick_voltage_v.is_finite() && self.kick_voltage_v.abs() <= max + 1e-9) {
            return Err(SweepError::AboveMax {
                axis: self.axis.name(),
                v: self.kick_voltage_v,
                max,
            });
        }
        for &v in &self.voltages_v {
            if !v.is_finite() || v == 0.0 {
                return Err(SweepError::BadVoltage(v));
            }
            if v.abs() > max {
                return Err(SweepError::AboveMax {
                    axis: self.axis.name(),
                    v,
                    max,
                });
            }
        }
        let windows = self.voltages_v.len() * self.windows_per_voltage.max(1);
        if windows < 3 {
            return Err(SweepError::TooFewVoltages(self.voltages_v.len()));
        }
        Ok(())
    }
}
