//! How every command and the console reach a rig: the `Rig` trait, the
//! commands it takes, and the telemetry it streams. The servo loop runs on the
//! rig side (beside the plant in `SimRig`, or on the device behind a serial
//! link); the host only asks, stamps and reads.

pub mod link;
pub mod pty;
pub mod serial;

use crate::control::servo::LoopCommand;
use crate::control::trajectory::Trajectory;
use crossbeam_channel::Receiver;
use serde::{Deserialize, Serialize};
use thiserror::Error;

// The loop's own types (axes, modes, controllers, trips, refusals, samples)
// come from the loop crate, which a board's firmware shares.
pub use rigloop::{
    AxisId, AxisMode, ControllerKind, Refusal, Sample, Trip, TripReason, VoltageProgram,
};

pub use crate::control::gains::GainSet;

/// Commands to the rig. Each is applied by the servo loop at the start of a period.
#[derive(Debug, Clone, PartialEq)]
pub enum Command {
    /// Enable the amplifiers (refused while an e-stop or trip is latched).
    Arm,
    /// Zero torque, amplifiers off.
    Disarm,
    /// Latch an e-stop: zero torque until `Rearm`.
    EStop,
    /// Clear a latched e-stop or trip (the rig stays disarmed until `Arm`).
    Rearm,
    SetController {
        axis: AxisId,
        kind: ControllerKind,
    },
    SetGains(Box<GainSet>),
    /// Load a pan LQG designed on the host (none: the pan falls back to PID).
    SetLqg(Option<Box<crate::control::lqg::LqgParams>>),
    /// Load the tilt's model-based controller's parameters.
    SetTiltModel(Box<crate::control::tilt::TiltModelConfig>),
    /// Load the pan's model-based controller's parameters.
    SetPanModel(Box<crate::control::tilt::TiltModelConfig>),
    /// Hold the axis at a position, closed loop.
    SetPoint {
        axis: AxisId,
        position_rad: f64,
    },
    /// Follow a trajectory, closed loop; its time 0 is when the loop takes it.
    Follow {
        axis: AxisId,
        trajectory: Box<Trajectory>,
    },
    /// Follow a trajectory whose time 0 is rig time `t0_s` (a start stamped
    /// in device time, as a serial rig's trajectory segments are); until then
    /// the reference is the trajectory's start. Re-sending it while the axis
    /// tracks is bumpless (the controller keeps its state).
    FollowFrom {
        axis: AxisId,
        trajectory: Box<Trajectory>,
        t0_s: f64,
    },
    /// Open loop: kick, then constant voltage until another command.
    Voltage {
        axis: AxisId,
        program: VoltageProgram,
    },
    /// Stop driving the axis (zero torque, stays armed).
    Idle {
        axis: AxisId,
    },
    /// Fire the launcher (the speed is drawn from the profile's spread, or given).
    Launch {
        speed_mps: Option<f64>,
    },
    /// The host is alive (feeds the loop's watchdog).
    Heartbeat,
    /// Set the loop's host watchdog (0: none). A serial rig's board trips
    /// after 20 ms of silence where the in-process rig allows a second.
    SetWatchdog {
        timeout_s: f64,
    },
}

/// The loop's form of a rig command. The launcher is not the loop's (a
/// launch is only a sign of life to it); `SetGains` swaps the PID gains
/// (the rig redesigns the LQG around the loop, which allocates).
impl From<&Command> for LoopCommand {
    fn from(cmd: &Command) -> LoopCommand {
        match cmd {
            Command::Arm => LoopCommand::Arm,
            Command::Disarm => LoopCommand::Disarm,
            Command::EStop => LoopCommand::EStop,
            Command::Rearm => LoopCommand::Rearm,
            Command::SetController { axis, kind } => LoopCommand::SetController {
                axis: *axis,
                kind: *kind,
            },
            Command::SetGains(g) => LoopCommand::SetPidGains(crate::control::servo::pid_gains(g)),
            Command::SetPoint { axis, position_rad } => LoopCommand::SetPoint {
                axis: *axis,
                position_rad: *position_rad,
            },
            Command::Follow { axis, trajectory } => LoopCommand::Follow {
                axis: *axis,
                trajectory: **trajectory,
            },
            Command::FollowFrom {
                axis,
                trajectory,
                t0_s,
            } => LoopCommand::FollowFrom {
                axis: *axis,
                trajectory: **trajectory,
                t0_s: *t0_s,
            },
            Command::Voltage { axis, program } => LoopCommand::Voltage {
                axis: *axis,
                program: *program,
            },
            Command::Idle { axis } => LoopCommand::Idle { axis: *axis },
            Command::Launch { .. } | Command::Heartbeat => LoopCommand::Heartbeat,
            Command::SetWatchdog { timeout_s } => LoopCommand::SetWatchdog {
                timeout_s: *timeout_s,
            },
            Command::SetLqg(params) => LoopCommand::SetLqg(params.as_deref().copied()),
            Command::SetTiltModel(cfg) => LoopCommand::SetTiltModel(**cfg),
            Command::SetPanModel(cfg) => LoopCommand::SetPanModel(**cfg),
        }
    }
}

/// What a rig reports of its balls: only that its launcher fired, in rig
/// (device) time. A real rig sees nothing else of a ball; the camera
/// tracks it, and a technician measures where it landed. (The simulated
/// world's truth about each ball goes to its scorer, `sim::score`.)
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum BallEvent {
    /// The launcher fired at rig time `t_s`.
    Launched { t_s: f64 },
}

impl BallEvent {
    /// When it happened, rig time.
    pub fn t_s(&self) -> f64 {
        match *self {
            BallEvent::Launched { t_s } => t_s,
        }
    }
}

/// What the rig streams back.
#[derive(Debug, Clone, PartialEq)]
pub enum Telemetry {
    Samples(Vec<Sample>),
    Trip(Trip),
    Ball(BallEvent),
    /// A command was refused (e.g. arming while an e-stop is latched).
    Refused {
        reason: RigRefusal,
    },
    /// Simulated time reached the host's grant (lock-step mode only).
    Reached {
        t_s: f64,
    },
    /// A serial rig's link went silent, came back, or was reopened.
    Link(LinkEvent),
}

/// Why a rig refused a command: the loop's own refusal, or one from around
/// it (the launcher, the host-side LQG design, the serial link, the board).
/// `Display` gives the console's sentence; programs match on the variant.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum RigRefusal {
    #[error("{0}")]
    Loop(Refusal),
    #[error("launch speed must be positive, got {speed_mps}")]
    LaunchSpeed { speed_mps: f64 },
    #[error("gains refused: LQG design failed: {0}")]
    GainsLqgDesign(String),
    #[error("no pan LQG: its design failed: {0}")]
    LqgDesignFailed(String),
    #[error("trajectory: no device time yet (no telemetry)")]
    NoDeviceTime,
    #[error("the rig speaks protocol {device_min}..{device_max}, this host {host}")]
    VersionMismatch {
        device_min: u8,
        device_max: u8,
        host: u8,
    },
    /// The board's Refusal frame: the refused message type and the reason.
    #[error("the rig refused {}: {reason:?}{}", refused_type_name(*.refused_type), detail_text(*.detail))]
    Device {
        refused_type: u8,
        reason: rigproto::RefusalReason,
        detail: f32,
    },
    /// A recorded run being replayed takes no commands.
    #[error("replay is read-only")]
    ReadOnlyReplay,
    /// A refusal read back from a run log: only its text survives.
    #[error("{0}")]
    Recorded(String),
}

fn refused_type_name(code: u8) -> String {
    rigproto::MessageKind::from_code(code)
        .map_or_else(|| format!("type 0x{code:02X}"), |k| format!("{k:?}"))
}

fn detail_text(detail: f32) -> String {
    if detail.is_nan() {
        String::new()
    } else {
        format!(" ({detail})")
    }
}

impl RigRefusal {
    /// The pan's LQG is not available (none designed, its design failed,
    /// or the board has none): a console falls back to the PID.
    pub fn lqg_unavailable(&self) -> bool {
        matches!(
            self,
            RigRefusal::Loop(Refusal::NoLqgDesign | Refusal::LqgPanOnly)
                | RigRefusal::LqgDesignFailed(_)
                | RigRefusal::Device {
                    reason: rigproto::RefusalReason::NoLqgDesign,
                    ..
                }
        )
    }
}

impl From<Refusal> for RigRefusal {
    fn from(r: Refusal) -> Self {
        RigRefusal::Loop(r)
    }
}

/// What happened to a serial rig's link.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LinkEvent {
    /// No usable telemetry from the device for `silent_s` (detected
    /// `silent_s` after the last batch arrived); `seen` is what arrived
    /// meanwhile. The device's watchdog disarms it.
    Lost {
        silent_s: f64,
        #[serde(default)]
        seen: LinkSeen,
    },
    /// Frames arrive again; the rig stays disarmed until re-armed.
    Restored { down_s: f64 },
    /// The port itself failed and was reopened.
    Reopened,
    /// The board sent a frame the host does not believe (a field out of
    /// range, NaN, an encoder jump, a frame it cannot read): the host
    /// dropped it and disarmed the rig.
    Untrusted { what: String },
    /// A command went unanswered (no Ack or Refusal) through every re-send.
    NoAnswer { what: String, attempts: u32 },
}

impl LinkEvent {
    pub fn describe(&self) -> String {
        match self {
            LinkEvent::Lost { silent_s, seen } => {
                format!(
                    "link lost: no usable telemetry from the rig for {:.0} ms; seen: {}",
                    silent_s * 1e3,
                    seen.describe()
                )
            }
            LinkEvent::Restored { down_s } => format!(
                "link restored after {:.2} s; the rig stays disarmed until re-armed",
                down_s
            ),
            LinkEvent::Reopened => "serial port reopened".into(),
            LinkEvent::Untrusted { what } => {
                format!("the rig sent what the host does not believe, so it disarmed the rig: {what}")
            }
            LinkEvent::NoAnswer { what, attempts } => format!(
                "link failure: no answer (Ack or Refusal) from the rig to {what} after {attempts} tries"
            ),
        }
    }

    /// The link failed (lost, untrusted or unanswered): a run on it has
    /// failed, whatever happens next.
    pub fn is_failure(&self) -> bool {
        matches!(
            self,
            LinkEvent::Lost { .. } | LinkEvent::Untrusted { .. } | LinkEvent::NoAnswer { .. }
        )
    }
}

/// What came from the port while no usable telemetry did: the diagnosis a
/// lost link or an unanswered Hello names.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum LinkSeen {
    /// Not a byte.
    #[default]
    Silence,
    /// The port failed, or its other end closed.
    PortClosed { error: String },
    /// Bytes, but not one frame delimiter (0x00) among them.
    EndlessFrame { bytes: u64 },
    /// Frames that failed their CRC, and nothing else.
    BadCrc { frames: u64, bytes: u64 },
    /// Bytes that made no valid frame: bad stuffing, lengths, CRCs.
    Garbage {
        bytes: u64,
        crc_errors: u64,
        framing_errors: u64,
        oversize: u64,
        baud: u32,
    },
    /// Intact frames, but no telemetry the host could use (only Acks,
    /// Refusals or Faults, or telemetry it did not believe).
    NoTelemetry { frames: u64, untrusted: u64 },
}

impl LinkSeen {
    pub fn describe(&self) -> String {
        match self {
            LinkSeen::Silence => "silence, not a byte".into(),
            LinkSeen::PortClosed { error } => format!("the port closed ({error})"),
            LinkSeen::EndlessFrame { bytes } => format!(
                "an endless half frame: {bytes} bytes with no frame delimiter (0x00): not this protocol, or a wrong baud rate"
            ),
            LinkSeen::BadCrc { frames, bytes } => format!(
                "bad CRC: {frames} frames ({bytes} bytes) failed their CRC: line noise or a wrong baud rate"
            ),
            LinkSeen::Garbage {
                bytes,
                crc_errors,
                framing_errors,
                oversize,
                baud,
            } => format!(
                "garbage: {bytes} bytes that made no valid frame ({crc_errors} bad CRC, {framing_errors} bad framing, {oversize} oversize): a wrong baud rate? (this host runs the port at {baud} baud)"
            ),
            LinkSeen::NoTelemetry { frames, untrusted } => format!(
                "{frames} intact frames but no telemetry the host could use ({untrusted} not believed: implausible or unreadable)"
            ),
        }
    }
}

/// A run on a serial rig failed because its link did: lost, unanswered, or
/// the board sent what the host does not believe. Not a refusal and not
/// bad input: the binary exits 1.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("{} ({:.3} s into the phase)", .event.describe(), .run_s)]
pub struct LinkFailure {
    pub event: LinkEvent,
    /// Seconds of the run (its phase) done when the failure arrived.
    pub run_s: f64,
    /// The link's counters then.
    pub link: Option<LinkHealth>,
}

/// A serial link's counters and clock sync, for status bars and reports.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct LinkHealth {
    /// False while the link is lost (no frame for the loss timeout).
    pub up: bool,
    pub frames_sent: u64,
    pub frames_received: u64,
    pub crc_errors: u64,
    /// Bad stuffing, short frames, length mismatches, oversize frames.
    pub framing_errors: u64,
    pub malformed: u64,
    pub sequence_gaps: u64,
    pub frames_lost: u64,
    /// Host frames the device rejected (its own count, from telemetry).
    pub device_rx_errors: u64,
    /// Times the link was lost.
    pub losses: u64,
    /// At the last loss: the silence when it was declared, seconds (the
    /// detection time, measured from the last frame's arrival).
    pub last_loss_silent_s: f64,
    /// The longest gap between two heartbeats sent, microseconds (a host
    /// stall shows here before the device's watchdog trips on it).
    pub heartbeat_gap_max_us: f64,
    /// Round trip of echoed heartbeats (send to Ack arrival), microseconds.
    pub round_trip_last_us: f64,
    pub round_trip_min_us: f64,
    pub round_trip_p50_us: f64,
    pub round_trip_max_us: f64,
    pub round_trips: u64,
    /// Host time − device time now (CLOCK_MONOTONIC µs − device µs), and drift.
    pub clock_offset_us: f64,
    pub clock_drift_ppm: f64,
    /// The clock estimator's 1σ error figure now, microseconds (0: no fit yet).
    pub sync_error_us: f64,
}

/// The rig's health, for status bars.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct Health {
    pub t_s: f64,
    pub armed: bool,
    pub tripped: Option<Trip>,
    pub steps: u64,
    pub telemetry_dropped: u64,
    /// Real-time mode: measured period error statistics, microseconds.
    pub period_error_p50_us: f64,
    pub period_error_p99_us: f64,
    pub period_error_max_us: f64,
    pub overruns: u64,
    /// Loop updates actually run per second (overruns skip updates).
    pub servo_rate_hz: f64,
    /// Real-time mode: mean spacing of the deadlines the loop ran on
    /// (wall time between the first and last update over the number of
    /// periods between them, skipped ones included): shows drift, microseconds.
    pub mean_period_us: f64,
    /// Real-time mode: loop periods skipped after overruns.
    pub skipped_periods: u64,
    /// A serial rig's link (none for the simulated rig).
    pub link: Option<LinkHealth>,
}

#[derive(Debug, Error, Clone, PartialEq)]
pub enum RigError {
    #[error("the rig is gone (its loop stopped)")]
    Disconnected,
    #[error("the rig's command queue is full")]
    QueueFull,
    #[error("{0}")]
    Refused(String),
    #[error("rig: {0}")]
    Other(String),
    /// A serial rig answered with something the host does not believe
    /// (its HelloAck, checked against the protocol and the profile).
    #[error("{0}")]
    Untrusted(String),
    /// A serial rig gave no usable answer to Hello: `seen` is what came
    /// (the message leaves the port's path to the caller, who names it).
    #[error("no usable answer from a rig within {timeout_s:.1} s: {}{}", .seen.describe(), if matches!(.seen, LinkSeen::Silence) { " (is the device or `ballstriker emulate` running?)" } else { "" })]
    NoRig {
        path: String,
        timeout_s: f64,
        seen: LinkSeen,
    },
}

/// The e-stop's own path into a rig's loop: a latch flag the loop (or the
/// serial link's writer) reads every period, never behind queued commands.
/// Cloned by the console so the e-stop key reaches the rig at once, whatever
/// its worker thread is doing.
#[derive(Debug, Clone)]
pub struct EStopSwitch(std::sync::Arc<std::sync::atomic::AtomicBool>);

impl EStopSwitch {
    /// A switch on the loop's e-stop flag.
    pub fn new(flag: std::sync::Arc<std::sync::atomic::AtomicBool>) -> Self {
        Self(flag)
    }

    /// Latch the e-stop (zero torque until `Rearm`).
    pub fn press(&self) {
        self.0.store(true, std::sync::atomic::Ordering::Release);
    }
}

/// Host instants to rig time: how a sensor on the host (a webcam, a folder
/// another process writes frames into) stamps in the rig's clock. Host
/// instants are CLOCK_MONOTONIC seconds, except on the simulated rig,
/// whose mapping is the identity on its simulated clock (its host-side
/// stamps are simulated time already). Cloned onto a camera's thread.
#[derive(Clone)]
pub struct HostClock(std::sync::Arc<dyn Fn(f64) -> Option<f64> + Send + Sync>);

impl HostClock {
    /// The stamps are rig time already.
    pub fn identity() -> Self {
        Self(std::sync::Arc::new(Some))
    }

    /// A mapping from a function: `None` while it cannot say (a serial
    /// rig before its clock estimate has a fit).
    pub fn new(f: impl Fn(f64) -> Option<f64> + Send + Sync + 'static) -> Self {
        Self(std::sync::Arc::new(f))
    }

    /// The rig time of host instant `host_s`.
    pub fn host_to_rig_s(&self, host_s: f64) -> Option<f64> {
        (self.0)(host_s).filter(|t| t.is_finite())
    }
}

impl std::fmt::Debug for HostClock {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("HostClock")
    }
}

/// A rig: simulated in-process, or a real one behind a serial link.
pub trait Rig: Send {
    /// A short name for status bars: "simulated", "serial:/dev/ttyUSB0".
    fn name(&self) -> String;
    /// True when the rig runs at wall-clock pace.
    fn is_realtime(&self) -> bool;
    /// Queue a command for the servo loop.
    fn send(&self, cmd: Command) -> Result<(), RigError>;
    /// The telemetry stream.
    fn telemetry(&self) -> &Receiver<Telemetry>;
    /// The e-stop's own path, where the rig has one (`send(Command::EStop)`
    /// uses it too); none: e-stop through `send`.
    fn estop_switch(&self) -> Option<EStopSwitch> {
        None
    }
    /// Let rig time advance by `dt_s` and collect what it streamed meanwhile.
    /// In simulated time this runs the loop that far as fast as it can; at
    /// wall-clock pace it waits that long. Each call (like any command) is
    /// also the host's heartbeat: a rig driving an axis trips its watchdog
    /// when the host is silent for a second, so a host that only reads
    /// `telemetry()` must send `Command::Heartbeat` at least every 0.5 s.
    fn run_for(&mut self, dt_s: f64) -> Result<Vec<Telemetry>, RigError>;
    /// As `run_for`, but not a heartbeat where the rig can tell the two
    /// apart (at wall-clock pace): for a host thread that only collects
    /// telemetry while another sends the heartbeats. In simulated time rig
    /// time passes only on the host's grants, so this is `run_for`.
    fn collect_for(&mut self, dt_s: f64) -> Result<Vec<Telemetry>, RigError> {
        self.run_for(dt_s)
    }
    /// The latest health report.
    fn health(&self) -> Health;
    /// Rig time of the last report, seconds.
    fn now_s(&self) -> f64 {
        self.health().t_s
    }
    /// Host instants to this rig's clock (the identity by default: the
    /// simulated rig's host-side stamps are its simulated time).
    fn host_clock(&self) -> HostClock {
        HostClock::identity()
    }
    /// How far ahead of the rig's `now_s` a timed command (a trajectory
    /// stamped to start at a rig time) must start to reach the loop before
    /// its start, s: 0 in-process; a serial rig's telemetry and its
    /// one-at-a-time acknowledged commands need tens of milliseconds.
    fn command_lead_s(&self) -> f64 {
        0.0
    }
}

/// Design the pan LQG at a tilt (allocates; runs between loop steps).
pub fn design_lqg(
    model: &crate::model::dynamics::PanTiltModel,
    p: &crate::profile::Profile,
    gains: &GainSet,
    tilt_rad: f64,
) -> Option<crate::control::lqg::PanLqg> {
    try_design_lqg(model, p, gains, tilt_rad).ok()
}

/// As `design_lqg`, keeping the reason a design failed.
pub fn try_design_lqg(
    model: &crate::model::dynamics::PanTiltModel,
    p: &crate::profile::Profile,
    gains: &GainSet,
    tilt_rad: f64,
) -> Result<crate::control::lqg::PanLqg, crate::control::lqg::ControlError> {
    crate::control::lqg::PanLqg::from_gains(model, gains, tilt_rad, p.servo.period_s)
}

/// Collect a rig's telemetry for `dt_s` of wall time (then whatever is
/// already queued), calling `tick` at least every 50 ms (a heartbeat, say).
/// Shared by the wall-clock rigs' `run_for`.
pub(crate) fn collect_wall_clock(
    rx: &Receiver<Telemetry>,
    dt_s: f64,
    mut tick: impl FnMut(std::time::Instant),
) -> Result<Vec<Telemetry>, RigError> {
    use std::time::{Duration, Instant};
    if !(dt_s.is_finite() && dt_s >= 0.0) {
        return Err(RigError::Other(format!("run_for: bad duration {dt_s}")));
    }
    let end = Instant::now() + Duration::from_secs_f64(dt_s);
    let mut out = Vec::new();
    loop {
        let now = Instant::now();
        if now >= end {
            break;
        }
        tick(now);
        match rx.recv_timeout((end - now).min(Duration::from_millis(50))) {
            Ok(t) => out.push(t),
            Err(crossbeam_channel::RecvTimeoutError::Timeout) => {}
            Err(crossbeam_channel::RecvTimeoutError::Disconnected) => {
                return Err(RigError::Disconnected)
            }
        }
    }
    while let Ok(t) = rx.try_recv() {
        out.push(t);
    }
    Ok(out)
}
