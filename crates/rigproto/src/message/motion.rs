//! What moves the rig: trajectory segments, open-loop voltage programs and
//! the launcher.

use super::*;

/// One quintic segment of an axis's reference:
/// p(τ) = Σᵢ cᵢ τⁱ rad, τ = (t − start) in seconds, clamped to [0, duration].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TrajectorySegment {
    pub axis: Axis,
    /// Clear the axis's queue first (else append behind the queued segments).
    pub replace: bool,
    pub start_time_us: u64,
    pub duration_us: u32,
    /// c0 rad, c1 rad/s, c2 rad/s², … c5 rad/s⁵.
    pub coefficients: [f32; 6],
}

/// An open-loop voltage program: the kick breaks stiction, then the hold
/// voltage stays until another command; safety limits stay live.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct VoltageProgram {
    pub axis: Axis,
    pub kick_voltage_v: f32,
    pub kick_duration_us: u32,
    pub hold_voltage_v: f32,
    /// Device time to start; 0 starts at the next period.
    pub start_time_us: u64,
}

/// Fire the launcher.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Launch {
    /// Device time to fire; 0 fires at the next period.
    pub fire_time_us: u64,
    /// Requested speed; NaN leaves it to the device.
    pub speed_mps: f32,
}
