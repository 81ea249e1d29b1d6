//! The link's liveness and the device's answers: heartbeats, acks,
//! refusals and faults.

use super::*;

/// The host is alive. Any valid frame feeds the watchdog; this one exists so
/// an otherwise idle host has something to send.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Heartbeat {
    /// The host clock when sent (for logs and round-trip measurement).
    pub host_time_us: u64,
    /// Ask the device to answer with an [`Ack`] (round-trip measurement).
    pub echo: bool,
}

/// The device applied the frame `acked_seq`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Ack {
    pub acked_seq: u16,
    /// The acknowledged frame's type byte.
    pub acked_type: u8,
    /// From the last byte of the acknowledged frame arriving to this Ack
    /// being queued, µs (lets the host subtract the device's share from a
    /// round trip).
    pub hold_us: u32,
    /// The device clock when the command took effect.
    pub device_time_us: u64,
}

/// The device refused the frame `refused_seq` and did nothing with it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Refusal {
    pub refused_seq: u16,
    /// The refused frame's type byte (may be a type the device does not know).
    pub refused_type: u8,
    pub reason: RefusalReason,
    /// The offending value or the limit it broke; NaN when there is none.
    pub detail: f32,
    pub device_time_us: u64,
}

/// The device tripped.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fault {
    pub kind: FaultKind,
    /// The axis it tripped on (none for the e-stop and the watchdog).
    pub axis: Option<Axis>,
    /// The value that crossed the limit (units by kind).
    pub value: f32,
    pub device_time_us: u64,
}
