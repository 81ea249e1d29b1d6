//! The rig controller board's duties around its servo loop, as one pure
//! state machine: what a firmware runs between the UART and
//! `rigloop::ServoLoop`, and what the emulator (`ballstriker emulate`) runs
//! in front of its simulated plant. The semantics are those of
//! `docs/protocol.md` ("The board's duties"); this crate is their reference
//! implementation.
//!
//! A [`Board`] is fed, always with the device time in µs:
//!
//! * the host's bytes as they arrive ([`Board::receive_bytes`]: it decodes
//!   them itself and counts what it rejects), then once per receive pass
//!   [`Board::feed_watchdog`];
//! * what the loop produced: its samples ([`Board::on_samples`]), a trip
//!   ([`Board::on_trip`]), the launcher firing ([`Board::on_launched`]) and a
//!   command the loop refused ([`Board::on_loop_refused`]);
//! * a periodic [`Board::tick`] (every period or faster), for timed commands
//!   and the latched fault's repeats.
//!
//! It answers through the caller's [`BoardIo`]: encoded frames to send (acks,
//! refusals, faults, telemetry batches, HelloAck), commands for the loop and
//! the launcher ([`BoardCommand`]) and events worth a log line
//! ([`BoardEvent`]). Nothing allocates: the segment queues, the timed
//! commands and the telemetry batch are fixed arrays.
//!
//! The watchdog itself is the loop's (`rigloop::Safety`, checked every
//! period): the board sets its timeout once ([`Board::boot`]), feeds it with
//! every receive pass that brought a valid host frame while armed, and keeps
//! the committed motion on the loop (the due window of each axis's queued
//! segments) so a swing runs to its end while the host is silent.

#![no_std]
#![forbid(unsafe_code)]

pub mod convert;
mod fixed;

pub use fixed::FixedList;

use convert::{
    axis_from_proto, controller_from_proto, controller_to_proto, lqg_from_proto, mode_to_proto,
    tilt_model_from_proto, trajectory_from_segments, trip_reason_to_fault, us_from_s,
};
use rigloop::{
    AxisId, ControllerKind, LoopCommand, PidGains, Refusal as LoopRefusal, Sample, Trip,
    TripReason, VoltageProgram, MAX_SEGMENTS,
};
use rigproto as proto;
use rigproto::{Header, Message, RefusalReason};

/// Trajectory segments queued per axis (HelloAck's segment_queue_depth).
pub const SEGMENT_QUEUE_DEPTH: usize = 16;
/// Samples per telemetry frame (HelloAck's samples_per_batch).
pub const SAMPLES_PER_BATCH: usize = 10;
/// A latched fault's Fault frame is repeated this often, µs.
pub const FAULT_REPEAT_US: u64 = 1_000_000;
/// Voltage programs, and launches, waiting for their start time (each).
pub const TIMED_QUEUE_DEPTH: usize = 8;
/// A batch is stamped at most this long after its first sample, µs (the
/// field is a 16-bit offset from it).
pub const MAX_TX_OFFSET_US: u64 = u16::MAX as u64;

/// The board's fixed configuration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoardConfig {
    /// Each axis's limits, as HelloAck reports them; SetPoint is checked
    /// against the position range.
    pub limits: [proto::AxisLimits; 2],
    pub servo_period_us: u16,
    /// The watchdog the board promises in HelloAck: zero voltage within this
    /// of the host's last valid frame.
    pub watchdog_timeout_us: u32,
    /// The timeout set on the loop's own watchdog, s (the loop's unit). At
    /// most the promise, less the time a frame takes from its delimiter to
    /// the loop (a firmware applying frames at the next period: one period).
    pub loop_watchdog_s: f64,
    pub firmware_id: u32,
    pub capabilities: proto::Capabilities,
    /// The PID gains the loop starts with (SetGains replaces one axis's).
    pub pid_gains: [PidGains; 2],
    /// Whether each axis (pan, tilt) moves to the model-based controller
    /// when its parameters first arrive (the loop's configured start
    /// controller: `rigloop::LoopConfig::{pan,tilt}_controller`).
    pub starts_on_model: [bool; 2],
}

/// What the board asks of its loop (and of the launcher, which is not the
/// loop's).
// No allocation: the loop's command (a trajectory window at most) goes by
// value, as `rigloop::LoopCommand` itself does.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum BoardCommand {
    /// Apply to the loop at its next period.
    Loop(LoopCommand),
    /// Fire the launcher now (the speed: the device's default if none).
    Launch { speed_mps: Option<f64> },
}

/// Events worth a log line, in the order they happened.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum BoardEvent {
    /// A Hello started a new session (version 0: none in common).
    Hello { t_us: u64, version: u8 },
    /// ClearFault cleared the latch.
    FaultCleared { t_us: u64 },
    /// The loop's watchdog tripped: the host's last valid frame arrived at
    /// `last_valid_us`.
    Watchdog {
        t_us: u64,
        last_valid_us: u64,
        silence_us: u64,
    },
    /// The loop tripped (the Fault report follows, if negotiated).
    Fault { fault: proto::Fault },
    /// A frame could not be encoded (not sent).
    EncodeError {
        t_us: u64,
        error: proto::EncodeError,
    },
}

/// The board's outputs, implemented by its caller (a firmware's UART and
/// loop, or the emulator's port and simulated rig). Each call happens in
/// order, synchronously.
pub trait BoardIo {
    /// Queue one encoded frame (COBS-stuffed, with its delimiter) for the
    /// host. False when the transmit queue is full and the frame was
    /// dropped: a dropped telemetry batch is counted in the next batch's
    /// dropped_samples.
    fn send(&mut self, frame: &[u8], message: &Message) -> bool;
    fn command(&mut self, command: BoardCommand);
    fn event(&mut self, event: BoardEvent);
}

/// What the board counted since boot.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct BoardCounters {
    /// Host frames that passed every check and decoded.
    pub frames_received: u64,
    /// Host frames rejected before decoding (stuffing, length, CRC, oversize).
    pub rx_errors: u64,
    pub watchdog_trips: u64,
    /// Samples dropped because the transmit queue was full.
    pub dropped_samples: u64,
}

#[derive(Debug, Clone, Copy, Default)]
struct AxisState {
    /// Segments queued, in start order; the first may be in force.
    queue: FixedList<proto::TrajectorySegment, SEGMENT_QUEUE_DEPTH>,
    /// Start times of the window last handed to the loop.
    sent_window: FixedList<u64, MAX_SEGMENTS>,
    controller: ControllerKind,
}

impl AxisState {
    fn clear_queue(&mut self) {
        self.queue.clear();
        self.sent_window.clear();
    }
}

#[derive(Debug, Clone, Copy)]
struct TimedVoltage {
    at_us: u64,
    axis: AxisId,
    program: VoltageProgram,
}

#[derive(Debug, Clone, Copy)]
struct TimedLaunch {
    at_us: u64,
    speed_mps: Option<f64>,
}

/// The board's state machine (see the crate's documentation).
#[derive(Debug, Clone)]
pub struct Board {
    cfg: BoardConfig,
    encoder: proto::FrameEncoder,
    decoder: proto::LinkDecoder,
    negotiated: bool,
    armed: bool,
    latched: Option<proto::Fault>,
    last_fault_sent_us: u64,
    last_valid_us: u64,
    /// A valid host frame arrived since the last [`Board::feed_watchdog`].
    heard: bool,
    axes: [AxisState; 2],
    /// (seq, type) of the last command forwarded to the loop, for relaying
    /// the loop's own refusals.
    last_forwarded: Option<(u16, u8)>,
    pending_voltage: FixedList<TimedVoltage, TIMED_QUEUE_DEPTH>,
    pending_launch: FixedList<TimedLaunch, TIMED_QUEUE_DEPTH>,
    /// A launch not yet flagged in a sample: its time, device µs.
    launch_at_us: Option<u64>,
    batch: proto::TelemetryBatch,
    dropped_samples: u16,
    gains: [PidGains; 2],
    lqg_loaded: bool,
    /// Each axis's model-based controller's parameters loaded (pan, tilt).
    model_loaded: [bool; 2],
    counters: BoardCounters,
}

/// The header a refusal of a command with no frame of its own carries.
fn bare_header(seq: u16, type_code: u8) -> Header {
    Header {
        version: proto::PROTOCOL_VERSION,
        type_code,
        seq,
        payload_len: 0,
    }
}

impl Board {
    pub fn new(cfg: BoardConfig) -> Self {
        Self {
            cfg,
            encoder: proto::FrameEncoder::new(),
            decoder: proto::LinkDecoder::new(),
            negotiated: false,
            armed: false,
            latched: None,
            last_fault_sent_us: 0,
            last_valid_us: 0,
            heard: false,
            axes: Default::default(),
            last_forwarded: None,
            pending_voltage: FixedList::new(),
            pending_launch: FixedList::new(),
            launch_at_us: None,
            batch: proto::TelemetryBatch::new(0),
            dropped_samples: 0,
            gains: cfg.pid_gains,
            lqg_loaded: false,
            model_loaded: [false; 2],
            counters: BoardCounters::default(),
        }
    }

    /// At power-up, before the loop's first period: set the loop's watchdog.
    pub fn boot(&mut self, io: &mut impl BoardIo) {
        io.command(BoardCommand::Loop(LoopCommand::SetWatchdog {
            timeout_s: self.cfg.loop_watchdog_s,
        }));
    }

    pub fn config(&self) -> &BoardConfig {
        &self.cfg
    }
    pub fn negotiated(&self) -> bool {
        self.negotiated
    }
    pub fn armed(&self) -> bool {
        self.armed
    }
    /// The fault latched (the first one, or the e-stop), until ClearFault.
    pub fn latched(&self) -> Option<proto::Fault> {
        self.latched
    }
    /// When the host's last valid frame arrived, device µs.
    pub fn last_valid_us(&self) -> u64 {
        self.last_valid_us
    }
    pub fn counters(&self) -> BoardCounters {
        self.counters
    }
    /// Segments queued on an axis.
    pub fn queued_segments(&self, axis: AxisId) -> usize {
        self.axes[axis.index()].queue.len()
    }
    /// The controller each sample reports for an axis.
    pub fn controller(&self, axis: AxisId) -> ControllerKind {
        self.axes[axis.index()].controller
    }
    /// The link decoder's counters (rx_errors in telemetry is their
    /// CRC + framing + oversize sum).
    pub fn link_counters(&self) -> proto::LinkCounters {
        *self.decoder.counters()
    }

    // ---- receiving -------------------------------------------------------

    /// Host bytes that arrived at `arrived_us` (a frame's delimiter), handled
    /// at `now_us`. Each frame is answered; a frame that fails its stuffing,
    /// length or CRC is only counted (its sequence number cannot be trusted).
    pub fn receive_bytes(
        &mut self,
        mut bytes: &[u8],
        arrived_us: u64,
        now_us: u64,
        io: &mut impl BoardIo,
    ) {
        while !bytes.is_empty() {
            let (used, outcome) = self.decoder.push(bytes);
            bytes = &bytes[used..];
            match outcome {
                Some(Ok(r)) => {
                    self.counters.frames_received += 1;
                    self.heard_from_host(arrived_us);
                    self.receive(&r, arrived_us, now_us, io);
                }
                Some(Err(proto::LinkError::Message { header, error })) => {
                    // Intact but not understood: the host is alive.
                    self.heard_from_host(arrived_us);
                    let reason = match error {
                        proto::MessageError::UnknownType(_) => RefusalReason::UnknownType,
                        proto::MessageError::UnsupportedVersion(_) => {
                            RefusalReason::VersionMismatch
                        }
                        _ => RefusalReason::Malformed,
                    };
                    self.refuse(&header, reason, f32::NAN, now_us, io);
                }
                Some(Err(_)) => self.counters.rx_errors += 1,
                None => {}
            }
        }
    }

    fn heard_from_host(&mut self, arrived_us: u64) {
        self.heard = true;
        self.last_valid_us = arrived_us;
    }

    /// After a receive pass: a valid host frame since the last call feeds the
    /// loop's watchdog while armed.
    pub fn feed_watchdog(&mut self, io: &mut impl BoardIo) {
        if self.heard && self.armed {
            io.command(BoardCommand::Loop(LoopCommand::Heartbeat));
        }
        self.heard = false;
    }

    /// One frame that passed the link checks (decoded by
    /// [`Board::receive_bytes`]).
    fn receive(&mut self, r: &proto::Received, at: u64, now: u64, io: &mut impl BoardIo) {
        let h = r.header;
        match r.message {
            Message::EStop => return self.estop(&h, at, now, io),
            Message::Hello(hello) => return self.hello(&h, &hello, now, io),
            _ => {}
        }
        if !self.negotiated {
            return self.refuse(&h, RefusalReason::NotNegotiated, f32::NAN, now, io);
        }
        match r.message {
            Message::Arm => {
                if let Some(f) = self.latched {
                    return self.refuse(
                        &h,
                        RefusalReason::FaultLatched,
                        f.kind as u8 as f32,
                        now,
                        io,
                    );
                }
                self.forward(&h, LoopCommand::Arm, io);
                self.armed = true;
                self.ack(&h, at, now, io);
            }
            Message::Disarm => {
                self.forward(&h, LoopCommand::Disarm, io);
                self.armed = false;
                self.clear_queues();
                self.ack(&h, at, now, io);
            }
            Message::ClearFault => {
                self.forward(&h, LoopCommand::Rearm, io);
                self.latched = None;
                self.armed = false;
                self.clear_queues();
                self.ack(&h, at, now, io);
                io.event(BoardEvent::FaultCleared { t_us: now });
            }
            Message::SetController { axis, kind } => {
                let axis = axis_from_proto(axis);
                let kind = controller_from_proto(kind);
                if kind == ControllerKind::Lqg && axis != AxisId::Pan {
                    return self.refuse(&h, RefusalReason::Unsupported, f32::NAN, now, io);
                }
                if kind == ControllerKind::Lqg && !self.lqg_loaded {
                    return self.refuse(&h, RefusalReason::NoLqgDesign, f32::NAN, now, io);
                }
                if kind == ControllerKind::Model && !self.model_loaded[axis.index()] {
                    let reason = match axis {
                        AxisId::Pan => RefusalReason::NoPanModel,
                        AxisId::Tilt => RefusalReason::NoTiltModel,
                    };
                    return self.refuse(&h, reason, f32::NAN, now, io);
                }
                self.axes[axis.index()].controller = kind;
                self.forward(&h, LoopCommand::SetController { axis, kind }, io);
                self.ack(&h, at, now, io);
            }
            Message::SetGains { axis, gains } => {
                let g = [
                    gains.kp_nm_per_rad,
                    gains.ki_nm_per_rad_s,
                    gains.kd_nm_s_per_rad,
                    gains.derivative_pole_rad_s,
                    gains.integrator_limit_nm,
                ];
                if let Some(bad) = g.iter().find(|v| !v.is_finite()) {
                    return self.refuse(&h, RefusalReason::NotFinite, *bad, now, io);
                }
                if let Some(bad) = g.iter().find(|v| **v < 0.0) {
                    return self.refuse(&h, RefusalReason::OutOfRange, *bad, now, io);
                }
                self.gains[axis_from_proto(axis).index()] = PidGains {
                    kp_nm_per_rad: gains.kp_nm_per_rad as f64,
                    ki_nm_per_rad_s: gains.ki_nm_per_rad_s as f64,
                    kd_nm_s_per_rad: gains.kd_nm_s_per_rad as f64,
                    derivative_pole_rad_s: gains.derivative_pole_rad_s as f64,
                    integrator_limit_nm: gains.integrator_limit_nm as f64,
                };
                self.forward(&h, LoopCommand::SetPidGains(self.gains), io);
                self.ack(&h, at, now, io);
            }
            Message::SetLqg(d) => {
                // The board runs the host's design: it designs nothing.
                let params = lqg_from_proto(&d);
                if let Err(r) = params.check() {
                    return self.refuse(&h, RefusalReason::NotFinite, bad_value(&r), now, io);
                }
                self.lqg_loaded = true;
                self.forward(&h, LoopCommand::SetLqg(Some(params)), io);
                self.ack(&h, at, now, io);
            }
            Message::SetTiltModel(t) | Message::SetPanModel(t) => {
                let axis = if matches!(r.message, Message::SetPanModel(_)) {
                    AxisId::Pan
                } else {
                    AxisId::Tilt
                };
                let cfg = tilt_model_from_proto(&t);
                if let Err(r) = cfg.check() {
                    let v = bad_value(&r);
                    let reason = if v.is_finite() {
                        RefusalReason::OutOfRange
                    } else {
                        RefusalReason::NotFinite
                    };
                    return self.refuse(&h, reason, v, now, io);
                }
                let i = axis.index();
                if !self.model_loaded[i]
                    && self.cfg.starts_on_model[i]
                    && self.axes[i].controller == ControllerKind::Pid
                {
                    // As the loop does (`rigloop::ServoLoop::set_tilt_model`).
                    self.axes[i].controller = ControllerKind::Model;
                }
                self.model_loaded[i] = true;
                let cmd = match axis {
                    AxisId::Pan => LoopCommand::SetPanModel(cfg),
                    AxisId::Tilt => LoopCommand::SetTiltModel(cfg),
                };
                self.forward(&h, cmd, io);
                self.ack(&h, at, now, io);
            }
            Message::SetPoint { axis, position_rad } => {
                if !self.require_armed(&h, now, io) {
                    return;
                }
                let a = axis_from_proto(axis);
                let lim = self.cfg.limits[a.index()];
                if !position_rad.is_finite() {
                    return self.refuse(&h, RefusalReason::NotFinite, position_rad, now, io);
                }
                if position_rad < lim.position_min_rad || position_rad > lim.position_max_rad {
                    return self.refuse(&h, RefusalReason::OutOfRange, position_rad, now, io);
                }
                self.axes[a.index()].clear_queue();
                let cmd = LoopCommand::SetPoint {
                    axis: a,
                    position_rad: position_rad as f64,
                };
                self.forward(&h, cmd, io);
                self.ack(&h, at, now, io);
            }
            Message::TrajectorySegment(seg) => self.segment(&h, seg, at, now, io),
            Message::VoltageProgram(vp) => {
                if !self.require_armed(&h, now, io) {
                    return;
                }
                let v = [vp.kick_voltage_v, vp.hold_voltage_v];
                if let Some(bad) = v.iter().find(|v| !v.is_finite()) {
                    return self.refuse(&h, RefusalReason::NotFinite, *bad, now, io);
                }
                let timed = vp.start_time_us > now;
                if timed && self.pending_voltage.is_full() {
                    let depth = TIMED_QUEUE_DEPTH as f32;
                    return self.refuse(&h, RefusalReason::QueueFull, depth, now, io);
                }
                let axis = axis_from_proto(vp.axis);
                let program = VoltageProgram {
                    kick_voltage_v: vp.kick_voltage_v as f64,
                    kick_duration_s: vp.kick_duration_us as f64 * 1e-6,
                    hold_voltage_v: vp.hold_voltage_v as f64,
                };
                self.axes[axis.index()].clear_queue();
                if timed {
                    let _ = self.pending_voltage.push(TimedVoltage {
                        at_us: vp.start_time_us,
                        axis,
                        program,
                    });
                } else {
                    self.forward(&h, LoopCommand::Voltage { axis, program }, io);
                }
                self.ack(&h, at, now, io);
            }
            Message::Idle { axis } => {
                let a = axis_from_proto(axis);
                self.axes[a.index()].clear_queue();
                self.forward(&h, LoopCommand::Idle { axis: a }, io);
                self.ack(&h, at, now, io);
            }
            Message::Launch(l) => {
                if !self.require_armed(&h, now, io) {
                    return;
                }
                let speed_mps = if l.speed_mps.is_nan() {
                    None
                } else if l.speed_mps.is_finite() && l.speed_mps > 0.0 {
                    Some(l.speed_mps as f64)
                } else {
                    return self.refuse(&h, RefusalReason::OutOfRange, l.speed_mps, now, io);
                };
                if l.fire_time_us > now {
                    if self.pending_launch.is_full() {
                        let depth = TIMED_QUEUE_DEPTH as f32;
                        return self.refuse(&h, RefusalReason::QueueFull, depth, now, io);
                    }
                    let _ = self.pending_launch.push(TimedLaunch {
                        at_us: l.fire_time_us,
                        speed_mps,
                    });
                } else {
                    self.last_forwarded = Some((h.seq, h.type_code));
                    io.command(BoardCommand::Launch { speed_mps });
                }
                self.ack(&h, at, now, io);
            }
            Message::Heartbeat(hb) => {
                if hb.echo {
                    self.ack(&h, at, now, io);
                }
            }
            Message::HelloAck(_)
            | Message::Ack(_)
            | Message::Refusal(_)
            | Message::Fault(_)
            | Message::Telemetry(_) => {
                self.refuse(&h, RefusalReason::UnknownType, f32::NAN, now, io);
            }
            Message::Hello(_) | Message::EStop => {}
        }
    }

    fn hello(&mut self, h: &Header, hello: &proto::Hello, now: u64, io: &mut impl BoardIo) {
        let v = proto::PROTOCOL_VERSION;
        let version = if hello.min_version <= v && v <= hello.max_version {
            v
        } else {
            0
        };
        io.event(BoardEvent::Hello { t_us: now, version });
        // A new session: disarmed, queues cleared; a latched fault stays.
        self.forward(h, LoopCommand::Disarm, io);
        self.armed = false;
        self.clear_queues();
        self.batch = proto::TelemetryBatch::new(0);
        self.encoder = proto::FrameEncoder::new();
        self.negotiated = version != 0;
        let ack = proto::HelloAck {
            version,
            device_min_version: v,
            device_max_version: v,
            capabilities: self.cfg.capabilities,
            device_time_us: now,
            firmware_id: self.cfg.firmware_id,
            servo_period_us: self.cfg.servo_period_us,
            samples_per_batch: SAMPLES_PER_BATCH as u8,
            segment_queue_depth: SEGMENT_QUEUE_DEPTH as u8,
            watchdog_timeout_us: self.cfg.watchdog_timeout_us,
            device_max_frame_len: proto::MAX_FRAME_LEN as u16,
            axes: self.cfg.limits,
        };
        self.send(&Message::HelloAck(ack), now, io);
    }

    /// Obeyed in any state, even before Hello.
    fn estop(&mut self, h: &Header, at: u64, now: u64, io: &mut impl BoardIo) {
        io.command(BoardCommand::Loop(LoopCommand::EStop));
        self.armed = false;
        self.clear_queues();
        if self.latched.is_none() {
            self.latched = Some(proto::Fault {
                kind: proto::FaultKind::EStop,
                axis: None,
                value: 0.0,
                device_time_us: now,
            });
        }
        self.ack(h, at, now, io);
    }

    fn segment(
        &mut self,
        h: &Header,
        seg: proto::TrajectorySegment,
        at: u64,
        now: u64,
        io: &mut impl BoardIo,
    ) {
        if !self.require_armed(h, now, io) {
            return;
        }
        if seg.coefficients.iter().any(|c| !c.is_finite()) {
            return self.refuse(h, RefusalReason::NotFinite, f32::NAN, now, io);
        }
        if seg.start_time_us < now {
            let late_s = (now - seg.start_time_us) as f32 * 1e-6;
            return self.refuse(h, RefusalReason::StartInPast, late_s, now, io);
        }
        let axis = axis_from_proto(seg.axis);
        let ax = &mut self.axes[axis.index()];
        // A segment the host sent again because its Ack was late (the host
        // keeps one command outstanding, so a re-sent segment is the last
        // one queued): already taken, so acknowledged again, not queued twice.
        if ax.queue.last().is_some_and(|last| last == seg) {
            self.ack(h, at, now, io);
            return;
        }
        if seg.replace {
            // The segment being followed stays until the new one starts.
            ax.queue
                .retain(|s| s.start_time_us <= now && now < segment_end_us(s));
        } else if ax
            .queue
            .last()
            .is_some_and(|last| seg.start_time_us < segment_end_us(&last))
        {
            return self.refuse(h, RefusalReason::OutOfOrder, f32::NAN, now, io);
        }
        let ax = &mut self.axes[axis.index()];
        if ax.queue.push(seg).is_err() {
            let depth = SEGMENT_QUEUE_DEPTH as f32;
            return self.refuse(h, RefusalReason::QueueFull, depth, now, io);
        }
        self.last_forwarded = Some((h.seq, h.type_code));
        self.refresh_follow(axis, now, io);
        self.ack(h, at, now, io);
    }

    /// Hand the loop the segments it needs next: the one in force and the
    /// following ones, at most the loop's `MAX_SEGMENTS`, re-sent whenever
    /// that window moves (the loop tracks on without a bump). This is what
    /// keeps a committed motion going to its end with the host silent.
    fn refresh_follow(&mut self, axis: AxisId, now: u64, io: &mut impl BoardIo) {
        let ax = &mut self.axes[axis.index()];
        while ax.queue.len() > 1 && ax.queue.first().is_some_and(|s| segment_end_us(&s) <= now) {
            ax.queue.pop_front();
        }
        let mut window = [proto::TrajectorySegment::default(); MAX_SEGMENTS];
        let mut n = 0;
        for (w, s) in window.iter_mut().zip(ax.queue.iter()) {
            *w = s;
            n += 1;
        }
        let window = &window[..n];
        let same = ax.sent_window.len() == n
            && ax
                .sent_window
                .iter()
                .zip(window.iter())
                .all(|(a, s)| a == s.start_time_us);
        if n == 0 || same {
            return;
        }
        ax.sent_window.clear();
        for s in window {
            let _ = ax.sent_window.push(s.start_time_us);
        }
        if let Some((trajectory, t0_s)) = trajectory_from_segments(window) {
            io.command(BoardCommand::Loop(LoopCommand::FollowFrom {
                axis,
                trajectory,
                t0_s,
            }));
        }
    }

    // ---- what the loop produced -----------------------------------------

    /// The loop's samples since the last call, in order: batched into
    /// telemetry (sent at `now_us` once `SAMPLES_PER_BATCH` are in); then
    /// each axis's segment window moves on.
    pub fn on_samples(&mut self, samples: &[Sample], now_us: u64, io: &mut impl BoardIo) {
        for s in samples {
            let ds = self.device_sample(s);
            let _ = self.batch.push(ds);
            if self.batch.samples().len() >= SAMPLES_PER_BATCH {
                self.flush_batch(now_us, io);
            }
        }
        for a in AxisId::ALL {
            self.refresh_follow(a, now_us, io);
        }
    }

    /// The launcher fired at device time `t_us`: the first sample at or
    /// after it carries the launched flag.
    pub fn on_launched(&mut self, t_us: u64) {
        self.launch_at_us = Some(t_us);
    }

    /// The loop tripped: disarmed, queues cleared, the fault latched (the
    /// first one; an e-stop replaces it) and reported.
    pub fn on_trip(&mut self, trip: &Trip, now_us: u64, io: &mut impl BoardIo) {
        self.armed = false;
        self.clear_queues();
        let t_us = us_from_s(trip.t_s);
        if trip.reason == TripReason::Watchdog {
            self.counters.watchdog_trips += 1;
            io.event(BoardEvent::Watchdog {
                t_us,
                last_valid_us: self.last_valid_us,
                silence_us: t_us.saturating_sub(self.last_valid_us),
            });
        }
        let fault = proto::Fault {
            kind: trip_reason_to_fault(trip.reason),
            axis: trip.axis.map(convert::axis_to_proto),
            value: trip.value as f32,
            device_time_us: t_us,
        };
        if self.latched.is_none() || trip.reason == TripReason::EStop {
            self.latched = Some(fault);
        }
        io.event(BoardEvent::Fault { fault });
        self.send_fault(fault, now_us, io);
    }

    /// The loop refused a command the board forwarded (rare: the board
    /// checks arming, latches, ranges and finiteness first): relayed as a
    /// Refusal against the last command forwarded.
    pub fn on_loop_refused(&mut self, reason: RefusalReason, now_us: u64, io: &mut impl BoardIo) {
        if let Some((seq, type_code)) = self.last_forwarded {
            self.refuse(&bare_header(seq, type_code), reason, f32::NAN, now_us, io);
        }
    }

    /// Timed work at `now_us`: the latched fault repeated once a second,
    /// then the voltage programs and launches whose time has come.
    pub fn tick(&mut self, now_us: u64, io: &mut impl BoardIo) {
        if let Some(f) = self.latched {
            if now_us.saturating_sub(self.last_fault_sent_us) >= FAULT_REPEAT_US {
                self.send_fault(f, now_us, io);
            }
        }
        // Forwarded with no frame of their own (seq 0, type 0).
        let h = bare_header(0, 0);
        for p in self.pending_voltage.iter().filter(|p| p.at_us <= now_us) {
            let cmd = LoopCommand::Voltage {
                axis: p.axis,
                program: p.program,
            };
            self.last_forwarded = Some((h.seq, h.type_code));
            io.command(BoardCommand::Loop(cmd));
        }
        self.pending_voltage.retain(|p| p.at_us > now_us);
        for p in self.pending_launch.iter().filter(|p| p.at_us <= now_us) {
            self.last_forwarded = Some((h.seq, h.type_code));
            io.command(BoardCommand::Launch {
                speed_mps: p.speed_mps,
            });
        }
        self.pending_launch.retain(|p| p.at_us > now_us);
    }

    // ---- sending ----------------------------------------------------------

    fn send(&mut self, msg: &Message, now: u64, io: &mut impl BoardIo) {
        let mut buf = [0u8; proto::MAX_ENCODED_LEN];
        let n = match self.encoder.encode(msg, &mut buf) {
            Ok((_, n)) => n,
            Err(error) => {
                io.event(BoardEvent::EncodeError { t_us: now, error });
                return;
            }
        };
        if !io.send(&buf[..n], msg) {
            if let Message::Telemetry(b) = msg {
                let n = b.samples().len();
                self.counters.dropped_samples += n as u64;
                self.dropped_samples = self.dropped_samples.saturating_add(n as u16);
            }
        }
    }

    fn ack(&mut self, h: &Header, at: u64, now: u64, io: &mut impl BoardIo) {
        let ack = proto::Ack {
            acked_seq: h.seq,
            acked_type: h.type_code,
            hold_us: now.saturating_sub(at) as u32,
            device_time_us: now,
        };
        self.send(&Message::Ack(ack), now, io);
    }

    fn refuse(
        &mut self,
        h: &Header,
        reason: RefusalReason,
        detail: f32,
        now: u64,
        io: &mut impl BoardIo,
    ) {
        let r = proto::Refusal {
            refused_seq: h.seq,
            refused_type: h.type_code,
            reason,
            detail,
            device_time_us: now,
        };
        self.send(&Message::Refusal(r), now, io);
    }

    fn send_fault(&mut self, f: proto::Fault, now: u64, io: &mut impl BoardIo) {
        if self.negotiated {
            self.send(&Message::Fault(f), now, io);
        }
        self.last_fault_sent_us = now;
    }

    fn flush_batch(&mut self, now: u64, io: &mut impl BoardIo) {
        let mut b = core::mem::replace(&mut self.batch, proto::TelemetryBatch::new(0));
        if !self.negotiated {
            return;
        }
        // A batch that waited (a stalled board) is stamped at most
        // 65.535 ms after its first sample: late-looking, so the host's
        // lower-envelope clock fit passes over it.
        let base = b.base_time_us();
        b.tx_time_us = now.clamp(base, base + MAX_TX_OFFSET_US);
        b.dropped_samples = core::mem::take(&mut self.dropped_samples);
        let c = self.decoder.counters();
        b.rx_errors = c
            .crc_errors
            .wrapping_add(c.framing_errors)
            .wrapping_add(c.oversize) as u16;
        self.send(&Message::Telemetry(b), now, io);
    }

    // ---- helpers ----------------------------------------------------------

    fn forward(&mut self, h: &Header, cmd: LoopCommand, io: &mut impl BoardIo) {
        self.last_forwarded = Some((h.seq, h.type_code));
        io.command(BoardCommand::Loop(cmd));
    }

    fn require_armed(&mut self, h: &Header, now: u64, io: &mut impl BoardIo) -> bool {
        if self.latched.is_some() {
            self.refuse(h, RefusalReason::FaultLatched, f32::NAN, now, io);
            return false;
        }
        if !self.armed {
            self.refuse(h, RefusalReason::NotArmed, f32::NAN, now, io);
            return false;
        }
        true
    }

    fn clear_queues(&mut self) {
        for a in &mut self.axes {
            a.clear_queue();
        }
        self.pending_voltage.clear();
        self.pending_launch.clear();
    }

    fn device_sample(&mut self, s: &Sample) -> proto::TelemetrySample {
        let limits = self.cfg.limits;
        let clamp_i32 = |c: i64| c.clamp(i32::MIN as i64, i32::MAX as i64) as i32;
        let time_us = us_from_s(s.t_s);
        // The launch flag goes on the first sample at or after the launch
        // (the loop's samples up to it may come after its event).
        let launched = self.launch_at_us.is_some_and(|t| time_us >= t);
        if launched {
            self.launch_at_us = None;
        }
        proto::TelemetrySample {
            time_us,
            counts: [clamp_i32(s.counts[0]), clamp_i32(s.counts[1])],
            torque_nm: [s.torque_nm[0] as f32, s.torque_nm[1] as f32],
            velocity_est_rad_s: [
                s.velocity_est_rad_s[0] as f32,
                s.velocity_est_rad_s[1] as f32,
            ],
            reference_rad: [s.reference_rad[0] as f32, s.reference_rad[1] as f32],
            mode: [mode_to_proto(s.mode[0]), mode_to_proto(s.mode[1])],
            controller: [0, 1].map(|i| controller_to_proto(self.axes[i].controller)),
            flags: proto::SampleFlags {
                armed: s.armed,
                fault_latched: s.tripped || self.latched.is_some(),
                torque_clamped: [0, 1].map(|i| {
                    libm::fabs(s.torque_nm[i]) >= limits[i].torque_limit_nm as f64 * (1.0 - 1e-6)
                }),
                launched,
                overrun: false,
            },
        }
    }
}

fn segment_end_us(s: &proto::TrajectorySegment) -> u64 {
    s.start_time_us.saturating_add(s.duration_us as u64)
}

/// The offending value of a parameter refusal (NaN if none).
fn bad_value(r: &LoopRefusal) -> f32 {
    match r {
        LoopRefusal::BadParameter { value, .. } => *value as f32,
        _ => f32::NAN,
    }
}

#[cfg(test)]
mod tests;
