//! Safety checks of the servo loop: torque clamping, velocity and position
//! limits, following error, a watchdog on the host's heartbeat, and the e-stop
//! latch. Pure and allocation-free; the servo loop calls it every period, so
//! the limits hold whatever the UI or host does.

use crate::{AxisId, AxisMode, Trip, TripReason};

/// Per-axis limits (the host fills them from the profile).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisLimits {
    pub torque_limit_nm: f64,
    pub velocity_limit_rad_s: f64,
    pub position_min_rad: f64,
    pub position_max_rad: f64,
    pub continuous_rotation: bool,
    pub following_error_limit_rad: f64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SafetyConfig {
    pub axes: [AxisLimits; 2],
    /// A host that has not been heard from for this long while an axis is
    /// driven trips the loop (zero means no watchdog).
    pub watchdog_timeout_s: f64,
}

/// What the safety layer sees of one axis in one period.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisObservation {
    pub mode: AxisMode,
    pub position_rad: f64,
    pub velocity_rad_s: f64,
    pub reference_rad: f64,
    /// Loop time a committed motion of this axis runs to (a trajectory the
    /// board follows to its end on its own), or minus infinity: none.
    pub committed_until_s: f64,
}

/// The latch: once tripped, stays tripped until `rearm`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Safety {
    pub latched: Option<Trip>,
    last_heartbeat_s: f64,
}

impl Safety {
    pub fn new() -> Self {
        Self::default()
    }

    pub fn heartbeat(&mut self, t_s: f64) {
        self.last_heartbeat_s = t_s;
    }

    pub fn estop(&mut self, t_s: f64) -> Trip {
        let trip = Trip {
            reason: TripReason::EStop,
            axis: None,
            t_s,
            value: 0.0,
        };
        if self.latched.is_none() {
            self.latched = Some(trip);
        }
        trip
    }

    pub fn rearm(&mut self, t_s: f64) {
        self.latched = None;
        self.last_heartbeat_s = t_s;
    }

    /// Check every limit for this period. Returns a new trip (and latches it).
    #[inline]
    pub fn check(
        &mut self,
        cfg: &SafetyConfig,
        t_s: f64,
        axes: &[AxisObservation; 2],
    ) -> Option<Trip> {
        if self.latched.is_some() {
            return None;
        }
        let mut trip = None;
        let any_driven = axes.iter().any(|a| a.mode != AxisMode::Idle);
        // A committed motion runs to its end whatever the host does; the
        // host's silence counts again from its end (or the last heartbeat,
        // if later).
        let committed_s = axes
            .iter()
            .filter(|a| a.mode != AxisMode::Idle)
            .map(|a| a.committed_until_s)
            .fold(f64::NEG_INFINITY, f64::max);
        let silent_since_s = if committed_s > self.last_heartbeat_s {
            committed_s
        } else {
            self.last_heartbeat_s
        };
        if cfg.watchdog_timeout_s > 0.0
            && any_driven
            && t_s - silent_since_s > cfg.watchdog_timeout_s
        {
            trip = Some(Trip {
                reason: TripReason::Watchdog,
                axis: None,
                t_s,
                value: t_s - self.last_heartbeat_s,
            });
        }
        for (i, (o, lim)) in axes.iter().zip(cfg.axes.iter()).enumerate() {
            if trip.is_some() {
                break;
            }
            let axis = Some(AxisId::ALL[i]);
            if libm::fabs(o.velocity_rad_s) > lim.velocity_limit_rad_s {
                trip = Some(Trip {
                    reason: TripReason::VelocityLimit,
                    axis,
                    t_s,
                    value: o.velocity_rad_s,
                });
            } else if (o.mode == AxisMode::Hold
                || o.mode == AxisMode::Track
                || !lim.continuous_rotation)
                && o.mode != AxisMode::Idle
                && (o.position_rad < lim.position_min_rad || o.position_rad > lim.position_max_rad)
            {
                trip = Some(Trip {
                    reason: TripReason::PositionLimit,
                    axis,
                    t_s,
                    value: o.position_rad,
                });
            } else if o.mode == AxisMode::Track
                && libm::fabs(o.reference_rad - o.position_rad) > lim.following_error_limit_rad
            {
                trip = Some(Trip {
                    reason: TripReason::FollowingError,
                    axis,
                    t_s,
                    value: o.reference_rad - o.position_rad,
                });
            }
        }
        if trip.is_some() {
            self.latched = trip;
        }
        trip
    }
}

/// Clamp a torque to ±limit (NaN becomes zero: a broken controller output
/// must never reach the amplifier).
#[inline]
pub fn clamp_torque(torque_nm: f64, limit_nm: f64) -> f64 {
    if torque_nm.is_nan() {
        0.0
    } else {
        torque_nm.clamp(-limit_nm, limit_nm)
    }
}
