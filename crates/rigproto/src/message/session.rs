//! The session's start: `Hello`, the device's `HelloAck` with its
//! capabilities and each axis's limits.

use crate::wire::{OutOfSpace, Reader, Writer};

/// Host → device, first message of a session: the versions the host speaks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Hello {
    pub min_version: u8,
    pub max_version: u8,
    /// The longest decoded frame (header + payload + CRC) the host accepts.
    pub host_max_frame_len: u16,
}

/// Capability bits in [`HelloAck`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Capabilities(pub u32);

impl Capabilities {
    pub const PID: u32 = 1 << 0;
    pub const LQG_PAN: u32 = 1 << 1;
    pub const TRAJECTORY: u32 = 1 << 2;
    pub const VOLTAGE_PROGRAM: u32 = 1 << 3;
    pub const LAUNCHER: u32 = 1 << 4;
    pub const HARDWARE_ESTOP: u32 = 1 << 5;
    /// The model-based tilt controller (its model and gains are the board's own).
    pub const MODEL_TILT: u32 = 1 << 6;

    pub fn has(self, bit: u32) -> bool {
        self.0 & bit == bit
    }
}

/// One axis's limits as the device enforces them.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct AxisLimits {
    pub counts_per_rev: u32,
    pub torque_limit_nm: f32,
    pub velocity_limit_rad_s: f32,
    pub position_min_rad: f32,
    pub position_max_rad: f32,
    pub torque_per_volt_nm_per_v: f32,
    pub max_voltage_v: f32,
}

/// Device → host answer to [`Hello`]: the chosen version (0: none in the
/// host's range), what the device can do, and its limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HelloAck {
    pub version: u8,
    pub device_min_version: u8,
    pub device_max_version: u8,
    pub capabilities: Capabilities,
    /// The device clock when the Ack was queued.
    pub device_time_us: u64,
    /// Opaque firmware build identifier.
    pub firmware_id: u32,
    pub servo_period_us: u16,
    pub samples_per_batch: u8,
    pub segment_queue_depth: u8,
    pub watchdog_timeout_us: u32,
    /// The longest decoded frame the device accepts.
    pub device_max_frame_len: u16,
    pub axes: [AxisLimits; 2],
}

pub(super) fn write_axis_limits(w: &mut Writer<'_>, a: &AxisLimits) -> Result<(), OutOfSpace> {
    w.u32(a.counts_per_rev)?;
    w.f32(a.torque_limit_nm)?;
    w.f32(a.velocity_limit_rad_s)?;
    w.f32(a.position_min_rad)?;
    w.f32(a.position_max_rad)?;
    w.f32(a.torque_per_volt_nm_per_v)?;
    w.f32(a.max_voltage_v)
}

pub(super) fn read_axis_limits(r: &mut Reader<'_>) -> Result<AxisLimits, OutOfSpace> {
    Ok(AxisLimits {
        counts_per_rev: r.u32()?,
        torque_limit_nm: r.f32()?,
        velocity_limit_rad_s: r.f32()?,
        position_min_rad: r.f32()?,
        position_max_rad: r.f32()?,
        torque_per_volt_nm_per_v: r.f32()?,
        max_voltage_v: r.f32()?,
    })
}
