//! The messages of protocol version 1 and their payload layouts.
//!
//! Each message is a typed Rust value whose payload is written and read field
//! by field in the order of its table in `docs/protocol.md`, little-endian,
//! with no padding beyond the reserved bytes the tables name (written as zero,
//! ignored on receipt). Payload lengths are exact: a payload one byte short or
//! long is malformed, never guessed at. Decoding validates every enum field
//! and returns a typed error for anything it cannot represent, so the device
//! can answer with a precise [`RefusalReason`] and the host can count it.
//!
//! Physical values are `f32` (the rig's microcontroller has a single-precision
//! FPU, and an `f32` resolves ±π rad to 2·10⁻⁷ rad against an encoder count of
//! 1.5·10⁻³ rad) except the designed LQG matrices, which are sent rarely and
//! whose observer poles sit close to 1, so they travel as `f64` and the device
//! may round them. Times on the device clock are `u64` microseconds since the
//! device booted; durations are `u32` microseconds.
//!
//! One file per message family: `codes` (the wire codes and lengths),
//! `session` (hello), `control` (controller settings), `motion`
//! (trajectories, voltage programs, launches), `reports` (heartbeat, ack,
//! refusal, fault) and `telemetry`; here, the [`Message`] enum and its
//! payload codec.

use crate::wire::{OutOfSpace, Reader, Writer};
use crate::{EncodeError, MessageError};

mod codes;
mod control;
mod motion;
mod reports;
mod session;
mod telemetry;

pub use codes::*;
pub use control::*;
pub use motion::*;
pub use reports::*;
pub use session::*;
pub use telemetry::*;

/// Every message of protocol version 1.
// A telemetry batch is ~0.8 KiB inline: without an allocator there is nothing
// to box it into, and a receiver handles one message at a time.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Message {
    Hello(Hello),
    HelloAck(HelloAck),
    Arm,
    Disarm,
    EStop,
    /// Clear a latched fault or e-stop (the device stays disarmed until `Arm`).
    ClearFault,
    SetController {
        axis: Axis,
        kind: ControllerKind,
    },
    SetGains {
        axis: Axis,
        gains: PidGains,
    },
    SetLqg(LqgDesign),
    SetTiltModel(TiltModel),
    /// The pan's model-based controller: the tilt's layout, its gravity
    /// terms zero.
    SetPanModel(TiltModel),
    SetPoint {
        axis: Axis,
        position_rad: f32,
    },
    TrajectorySegment(TrajectorySegment),
    VoltageProgram(VoltageProgram),
    /// Stop driving the axis (zero torque, stays armed).
    Idle {
        axis: Axis,
    },
    Launch(Launch),
    Heartbeat(Heartbeat),
    Ack(Ack),
    Refusal(Refusal),
    Fault(Fault),
    Telemetry(TelemetryBatch),
}

impl From<OutOfSpace> for EncodeError {
    fn from(e: OutOfSpace) -> Self {
        EncodeError::BufferTooSmall {
            needed: e.needed,
            available: e.available,
        }
    }
}

impl Message {
    pub fn kind(&self) -> MessageKind {
        match self {
            Message::Hello(_) => MessageKind::Hello,
            Message::HelloAck(_) => MessageKind::HelloAck,
            Message::Arm => MessageKind::Arm,
            Message::Disarm => MessageKind::Disarm,
            Message::EStop => MessageKind::EStop,
            Message::ClearFault => MessageKind::ClearFault,
            Message::SetController { .. } => MessageKind::SetController,
            Message::SetGains { .. } => MessageKind::SetGains,
            Message::SetLqg(_) => MessageKind::SetLqg,
            Message::SetTiltModel(_) => MessageKind::SetTiltModel,
            Message::SetPanModel(_) => MessageKind::SetPanModel,
            Message::SetPoint { .. } => MessageKind::SetPoint,
            Message::TrajectorySegment(_) => MessageKind::TrajectorySegment,
            Message::VoltageProgram(_) => MessageKind::VoltageProgram,
            Message::Idle { .. } => MessageKind::Idle,
            Message::Launch(_) => MessageKind::Launch,
            Message::Heartbeat(_) => MessageKind::Heartbeat,
            Message::Ack(_) => MessageKind::Ack,
            Message::Refusal(_) => MessageKind::Refusal,
            Message::Fault(_) => MessageKind::Fault,
            Message::Telemetry(_) => MessageKind::Telemetry,
        }
    }

    /// The payload length this message encodes to.
    pub fn payload_len(&self) -> usize {
        match self {
            Message::Telemetry(b) => TELEMETRY_HEADER_LEN + b.samples().len() * SAMPLE_LEN,
            other => other.kind().fixed_payload_len().unwrap_or(0),
        }
    }

    /// Write the payload (no header, no CRC) into `out`; returns its length.
    pub fn encode_payload(&self, out: &mut [u8]) -> Result<usize, EncodeError> {
        let mut w = Writer::new(out);
        match self {
            Message::Hello(h) => {
                w.u8(h.min_version)?;
                w.u8(h.max_version)?;
                w.u16(h.host_max_frame_len)?;
            }
            Message::HelloAck(a) => {
                w.u8(a.version)?;
                w.u8(a.device_min_version)?;
                w.u8(a.device_max_version)?;
                w.zeros(1)?;
                w.u32(a.capabilities.0)?;
                w.u64(a.device_time_us)?;
                w.u32(a.firmware_id)?;
                w.u16(a.servo_period_us)?;
                w.u8(a.samples_per_batch)?;
                w.u8(a.segment_queue_depth)?;
                w.u32(a.watchdog_timeout_us)?;
                w.u16(a.device_max_frame_len)?;
                w.zeros(2)?;
                for axis in &a.axes {
                    write_axis_limits(&mut w, axis)?;
                }
            }
            Message::Arm | Message::Disarm | Message::EStop | Message::ClearFault => {}
            Message::SetController { axis, kind } => {
                w.u8(*axis as u8)?;
                w.u8(*kind as u8)?;
            }
            Message::SetGains { axis, gains } => {
                w.u8(*axis as u8)?;
                w.zeros(3)?;
                w.f32(gains.kp_nm_per_rad)?;
                w.f32(gains.ki_nm_per_rad_s)?;
                w.f32(gains.kd_nm_s_per_rad)?;
                w.f32(gains.derivative_pole_rad_s)?;
                w.f32(gains.integrator_limit_nm)?;
            }
            Message::SetLqg(d) => {
                w.f64(d.inertia_kg_m2)?;
                w.f64(d.viscous_model_nm_s_per_rad)?;
                w.f64(d.friction.coulomb_positive_nm)?;
                w.f64(d.friction.viscous_positive_nm_s_per_rad)?;
                w.f64(d.friction.coulomb_negative_nm)?;
                w.f64(d.friction.viscous_negative_nm_s_per_rad)?;
                w.f64(d.friction.stiction_nm)?;
                for v in d.k {
                    w.f64(v)?;
                }
                for row in d.ad {
                    for v in row {
                        w.f64(v)?;
                    }
                }
                for v in d.bd.iter().chain(d.m.iter()) {
                    w.f64(*v)?;
                }
                w.f64(d.half_count_rad)?;
                w.f64(d.reference_rest_rad_s)?;
                w.f64(d.kick_margin)?;
                w.u32(d.kick_periods)?;
            }
            Message::SetTiltModel(t) | Message::SetPanModel(t) => {
                for v in t.to_array() {
                    w.f64(v)?;
                }
            }
            Message::SetPoint { axis, position_rad } => {
                w.u8(*axis as u8)?;
                w.zeros(3)?;
                w.f32(*position_rad)?;
            }
            Message::TrajectorySegment(s) => {
                w.u8(s.axis as u8)?;
                w.u8(s.replace as u8)?;
                w.zeros(2)?;
                w.u32(s.duration_us)?;
                w.u64(s.start_time_us)?;
                for c in s.coefficients {
                    w.f32(c)?;
                }
            }
            Message::VoltageProgram(p) => {
                w.u8(p.axis as u8)?;
                w.zeros(3)?;
                w.u32(p.kick_duration_us)?;
                w.f32(p.kick_voltage_v)?;
                w.f32(p.hold_voltage_v)?;
                w.u64(p.start_time_us)?;
            }
            Message::Idle { axis } => w.u8(*axis as u8)?,
            Message::Launch(l) => {
                w.u64(l.fire_time_us)?;
                w.f32(l.speed_mps)?;
            }
            Message::Heartbeat(h) => {
                w.u64(h.host_time_us)?;
                w.u8(h.echo as u8)?;
                w.zeros(3)?;
            }
            Message::Ack(a) => {
                w.u16(a.acked_seq)?;
                w.u8(a.acked_type)?;
                w.zeros(1)?;
                w.u32(a.hold_us)?;
                w.u64(a.device_time_us)?;
            }
            Message::Refusal(r) => {
                w.u16(r.refused_seq)?;
                w.u8(r.refused_type)?;
                w.u8(r.reason as u8)?;
                w.f32(r.detail)?;
                w.u64(r.device_time_us)?;
            }
            Message::Fault(f) => {
                w.u8(f.kind as u8)?;
                w.u8(f.axis.map_or(Axis::NONE_CODE, |a| a as u8))?;
                w.zeros(2)?;
                w.f32(f.value)?;
                w.u64(f.device_time_us)?;
            }
            Message::Telemetry(b) => encode_telemetry(&mut w, b)?,
        }
        Ok(w.len())
    }

    /// Read a payload of type `type_code`. The payload must have exactly the
    /// type's length; every enum field must hold a defined value.
    pub fn decode_payload(type_code: u8, payload: &[u8]) -> Result<Message, MessageError> {
        let kind = MessageKind::from_code(type_code).ok_or(MessageError::UnknownType(type_code))?;
        if let Some(expected) = kind.fixed_payload_len() {
            if payload.len() != expected {
                return Err(MessageError::BadLength {
                    kind,
                    expected,
                    actual: payload.len(),
                });
            }
        }
        let mut r = Reader::new(payload);
        // Lengths were checked above, so running short here cannot happen;
        // the mapping keeps it an error rather than a panic all the same.
        let short = |_: OutOfSpace| MessageError::BadLength {
            kind,
            expected: kind.fixed_payload_len().unwrap_or(0),
            actual: payload.len(),
        };
        let axis = |code: u8| {
            Axis::from_code(code).ok_or(MessageError::BadField {
                kind,
                field: "axis",
                value: code,
            })
        };
        let msg = match kind {
            MessageKind::Hello => Message::Hello(Hello {
                min_version: r.u8().map_err(short)?,
                max_version: r.u8().map_err(short)?,
                host_max_frame_len: r.u16().map_err(short)?,
            }),
            MessageKind::HelloAck => {
                let version = r.u8().map_err(short)?;
                let device_min_version = r.u8().map_err(short)?;
                let device_max_version = r.u8().map_err(short)?;
                r.skip(1).map_err(short)?;
                let capabilities = Capabilities(r.u32().map_err(short)?);
                let device_time_us = r.u64().map_err(short)?;
                let firmware_id = r.u32().map_err(short)?;
                let servo_period_us = r.u16().map_err(short)?;
                let samples_per_batch = r.u8().map_err(short)?;
                let segment_queue_depth = r.u8().map_err(short)?;
                let watchdog_timeout_us = r.u32().map_err(short)?;
                let device_max_frame_len = r.u16().map_err(short)?;
                r.skip(2).map_err(short)?;
                let pan = read_axis_limits(&mut r).map_err(short)?;
                let tilt = read_axis_limits(&mut r).map_err(short)?;
                Message::HelloAck(HelloAck {
                    version,
                    device_min_version,
                    device_max_version,
                    capabilities,
                    device_time_us,
                    firmware_id,
                    servo_period_us,
                    samples_per_batch,
                    segment_queue_depth,
                    watchdog_timeout_us,
                    device_max_frame_len,
                    axes: [pan, tilt],
                })
            }
            MessageKind::Arm => Message::Arm,
            MessageKind::Disarm => Message::Disarm,
            MessageKind::EStop => Message::EStop,
            MessageKind::ClearFault => Message::ClearFault,
            MessageKind::SetController => {
                let a = axis(r.u8().map_err(short)?)?;
                let code = r.u8().map_err(short)?;
                let kind_field = ControllerKind::from_code(code).ok_or(MessageError::BadField {
                    kind,
                    field: "controller",
                    value: code,
                })?;
                Message::SetController {
                    axis: a,
                    kind: kind_field,
                }
            }
            MessageKind::SetGains => {
                let a = axis(r.u8().map_err(short)?)?;
                r.skip(3).map_err(short)?;
                Message::SetGains {
                    axis: a,
                    gains: PidGains {
                        kp_nm_per_rad: r.f32().map_err(short)?,
                        ki_nm_per_rad_s: r.f32().map_err(short)?,
                        kd_nm_s_per_rad: r.f32().map_err(short)?,
                        derivative_pole_rad_s: r.f32().map_err(short)?,
                        integrator_limit_nm: r.f32().map_err(short)?,
                    },
                }
            }
            MessageKind::SetLqg => {
                let mut d = LqgDesign {
                    inertia_kg_m2: r.f64().map_err(short)?,
                    viscous_model_nm_s_per_rad: r.f64().map_err(short)?,
                    ..LqgDesign::default()
                };
                d.friction = Friction {
                    coulomb_positive_nm: r.f64().map_err(short)?,
                    viscous_positive_nm_s_per_rad: r.f64().map_err(short)?,
                    coulomb_negative_nm: r.f64().map_err(short)?,
                    viscous_negative_nm_s_per_rad: r.f64().map_err(short)?,
                    stiction_nm: r.f64().map_err(short)?,
                };
                for v in d.k.iter_mut() {
                    *v = r.f64().map_err(short)?;
                }
                for row in d.ad.iter_mut() {
                    for v in row.iter_mut() {
                        *v = r.f64().map_err(short)?;
                    }
                }
                for v in d.bd.iter_mut().chain(d.m.iter_mut()) {
                    *v = r.f64().map_err(short)?;
                }
                d.half_count_rad = r.f64().map_err(short)?;
                d.reference_rest_rad_s = r.f64().map_err(short)?;
                d.kick_margin = r.f64().map_err(short)?;
                d.kick_periods = r.u32().map_err(short)?;
                Message::SetLqg(d)
            }
            MessageKind::SetTiltModel => {
                let mut v = [0.0; 19];
                for x in v.iter_mut() {
                    *x = r.f64().map_err(short)?;
                }
                Message::SetTiltModel(TiltModel::from_array(v))
            }
            MessageKind::SetPanModel => {
                let mut v = [0.0; 19];
                for x in v.iter_mut() {
                    *x = r.f64().map_err(short)?;
                }
                Message::SetPanModel(TiltModel::from_array(v))
            }
            MessageKind::SetPoint => {
                let a = axis(r.u8().map_err(short)?)?;
                r.skip(3).map_err(short)?;
                Message::SetPoint {
                    axis: a,
                    position_rad: r.f32().map_err(short)?,
                }
            }
            MessageKind::TrajectorySegment => {
                let a = axis(r.u8().map_err(short)?)?;
                let flags = r.u8().map_err(short)?;
                r.skip(2).map_err(short)?;
                let duration_us = r.u32().map_err(short)?;
                let start_time_us = r.u64().map_err(short)?;
                let mut coefficients = [0.0f32; 6];
                for c in coefficients.iter_mut() {
                    *c = r.f32().map_err(short)?;
                }
                Message::TrajectorySegment(TrajectorySegment {
                    axis: a,
                    replace: flags & 1 != 0,
                    start_time_us,
                    duration_us,
                    coefficients,
                })
            }
            MessageKind::VoltageProgram => {
                let a = axis(r.u8().map_err(short)?)?;
                r.skip(3).map_err(short)?;
                Message::VoltageProgram(VoltageProgram {
                    axis: a,
                    kick_duration_us: r.u32().map_err(short)?,
                    kick_voltage_v: r.f32().map_err(short)?,
                    hold_voltage_v: r.f32().map_err(short)?,
                    start_time_us: r.u64().map_err(short)?,
                })
            }
            MessageKind::Idle => Message::Idle {
                axis: axis(r.u8().map_err(short)?)?,
            },
            MessageKind::Launch => Message::Launch(Launch {
                fire_time_us: r.u64().map_err(short)?,
                speed_mps: r.f32().map_err(short)?,
            }),
            MessageKind::Heartbeat => {
                let host_time_us = r.u64().map_err(short)?;
                let flags = r.u8().map_err(short)?;
                Message::Heartbeat(Heartbeat {
                    host_time_us,
                    echo: flags & 1 != 0,
                })
            }
            MessageKind::Ack => {
                let acked_seq = r.u16().map_err(short)?;
                let acked_type = r.u8().map_err(short)?;
                r.skip(1).map_err(short)?;
                Message::Ack(Ack {
                    acked_seq,
                    acked_type,
                    hold_us: r.u32().map_err(short)?,
                    device_time_us: r.u64().map_err(short)?,
                })
            }
            MessageKind::Refusal => {
                let refused_seq = r.u16().map_err(short)?;
                let refused_type = r.u8().map_err(short)?;
                let code = r.u8().map_err(short)?;
                let reason = RefusalReason::from_code(code).ok_or(MessageError::BadField {
                    kind,
                    field: "reason",
                    value: code,
                })?;
                Message::Refusal(Refusal {
                    refused_seq,
                    refused_type,
                    reason,
                    detail: r.f32().map_err(short)?,
                    device_time_us: r.u64().map_err(short)?,
                })
            }
            MessageKind::Fault => {
                let code = r.u8().map_err(short)?;
                let fault_kind = FaultKind::from_code(code).ok_or(MessageError::BadField {
                    kind,
                    field: "fault kind",
                    value: code,
                })?;
                let axis_code = r.u8().map_err(short)?;
                let fault_axis = if axis_code == Axis::NONE_CODE {
                    None
                } else {
                    Some(axis(axis_code)?)
                };
                r.skip(2).map_err(short)?;
                Message::Fault(Fault {
                    kind: fault_kind,
                    axis: fault_axis,
                    value: r.f32().map_err(short)?,
                    device_time_us: r.u64().map_err(short)?,
                })
            }
            MessageKind::Telemetry => Message::Telemetry(decode_telemetry(payload)?),
        };
        Ok(msg)
    }
}
