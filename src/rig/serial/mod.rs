//! The real rig behind a serial link (`--rig serial:PATH[@BAUD]`): the host
//! half of `docs/protocol.md` behind the same `Rig` trait as the simulated
//! rig, so every command and the console drive either.
//!
//! One link thread owns the port: it decodes frames into `Telemetry`,
//! heartbeats at 500 Hz (the device's 20 ms watchdog then tolerates eight
//! lost in a row), echoes one heartbeat in fifty for the round-trip time, declares the
//! link lost after `LOSS_TIMEOUT_S` without a frame (telemetry arrives every
//! 10 ms), and reopens the port when it fails. Commands go out one at a time
//! and wait for their Ack or Refusal, re-sent with a new sequence number when
//! the answer is late (the protocol's own rule, §10): on a lossy link an Arm
//! lost ahead of a SetPoint must not turn into a refused SetPoint. Trajectories
//! go out as quintic segments stamped in device time through the clock
//! estimate (`rigproto::ClockSync`), streamed a little ahead of their start
//! so the device's short queue never runs dry. A lost link trips the
//! device's watchdog (latched until the user re-arms); a reopened port says
//! Hello again, which disarms the device: either way the rig stays disarmed
//! until re-armed.

mod commands;
mod frames;
mod session;
mod validate;

pub use validate::check_against_profile;

use super::pty::{BytePort, FdPort, SerialPortIo};
use super::{Command, Health, LinkHealth, LinkSeen, Rig, RigError, Telemetry};
use crossbeam_channel::{bounded, Receiver, Sender, TrySendError};
use rigproto as proto;
use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// The protocol's baud rate (§1).
pub const DEFAULT_BAUD: u32 = 1_000_000;
/// No frame for this long: the link is lost (4 telemetry periods).
pub const LOSS_TIMEOUT_S: f64 = 0.040;
/// Heartbeat period (§7): 500 Hz, so that even at 10 % frame loss the
/// device's 20 ms watchdog needs eight heartbeats lost in a row to trip.
pub const HEARTBEAT_S: f64 = 0.002;
/// One heartbeat in this many asks for an echo (10 Hz).
const ECHO_EVERY: u32 = 50;
const HELLO_RETRY_S: f64 = 0.1;
/// A command unanswered for this long (or 3 round trips) is re-sent.
const ACK_TIMEOUT_S: f64 = 0.020;
const MAX_ATTEMPTS: u32 = 6;
/// Trajectory segments go out this far ahead of their start.
const SEGMENT_LOOKAHEAD_S: f64 = 0.12;
/// A trajectory starts this long after it is sent (§5: ≥ 20 ms ahead).
const FOLLOW_LEAD_S: f64 = 0.035;
const REOPEN_RETRY_S: f64 = 0.1;
const TELEMETRY_CAPACITY: usize = 4096;

/// Where the rig is: a port path and its baud rate.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SerialSpec {
    pub path: String,
    pub baud: u32,
}

impl std::str::FromStr for SerialSpec {
    type Err = RigError;
    /// "PATH" or "PATH@BAUD".
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let (path, baud) = match s.rsplit_once('@') {
            Some((p, b)) => (
                p,
                b.parse::<u32>()
                    .ok()
                    .filter(|b| *b > 0)
                    .ok_or_else(|| RigError::Other(format!("bad baud rate '{b}' in '{s}'")))?,
            ),
            None => (s, DEFAULT_BAUD),
        };
        if path.is_empty() {
            return Err(RigError::Other("serial rig: empty port path".into()));
        }
        Ok(SerialSpec {
            path: path.to_string(),
            baud,
        })
    }
}

impl SerialSpec {
    /// A pseudo-terminal has no UART: its frames take no wire time.
    fn is_pty(&self) -> bool {
        self.path.starts_with("/dev/pts/")
    }
}

fn open_port(spec: &SerialSpec) -> Result<Box<dyn BytePort>, RigError> {
    match SerialPortIo::open(&spec.path, spec.baud) {
        Ok(p) => Ok(Box::new(p)),
        // A tty the serialport crate cannot configure still works as a
        // raw file (some pty and adapter drivers refuse a baud or flag).
        Err(e) => FdPort::open_path(&spec.path)
            .map(|p| Box::new(p) as Box<dyn BytePort>)
            .map_err(|e2| RigError::Other(format!("{}: {e}; as a file: {e2}", spec.path))),
    }
}

/// What the host keeps of the device's HelloAck.
#[derive(Debug, Clone, Copy)]
struct DeviceInfo {
    rad_per_count: [f64; 2],
    torque_per_volt: [f64; 2],
    servo_period_us: u16,
}

enum HostCmd {
    Cmd(Command),
}

/// A frame waiting for its Ack.
struct Outstanding {
    msg: proto::Message,
    seq: u16,
    sent: Instant,
    attempts: u32,
    /// A Telemetry::Refused text names it.
    what: &'static str,
}

struct Shared {
    health: Health,
    /// The link's latest estimate of the device clock (none before a fit).
    clock: Option<proto::ClockEstimate>,
    /// The HelloAck the host accepted (the session's limits).
    device: Option<proto::HelloAck>,
    /// Why the host refused the device's HelloAck, if it did.
    hello_refused: Option<String>,
    /// What came from the port since the last usable telemetry.
    seen: LinkSeen,
}

/// What came from the port since the last usable frame (a HelloAck or a
/// telemetry batch the host believed): what a lost link or an unanswered
/// Hello is diagnosed from.
#[derive(Debug, Clone, Copy, Default)]
struct RxSince {
    bytes: u64,
    /// Frame delimiters (0x00) among them.
    delimiters: u64,
    /// Bytes since the last delimiter (or the last usable frame).
    since_delimiter: u64,
    crc_errors: u64,
    framing_errors: u64,
    oversize: u64,
    /// Intact frames (other than usable telemetry) and unreadable ones.
    frames: u64,
    /// Frames refused as unreadable or implausible.
    untrusted: u64,
}

struct LinkThread {
    spec: SerialSpec,
    port: Option<Box<dyn BytePort>>,
    last_open_try: Option<Instant>,
    decoder: proto::LinkDecoder,
    encoder: proto::FrameEncoder,
    tx: Sender<Telemetry>,
    cmd_rx: Receiver<HostCmd>,
    estop: Arc<AtomicBool>,
    shared: Arc<Mutex<Shared>>,
    stop: Arc<AtomicBool>,
    info: Option<DeviceInfo>,
    hello_sent: Option<Instant>,
    last_rx: Option<Instant>,
    lost_since: Option<Instant>,
    last_heartbeat: Instant,
    heartbeats: u32,
    echoes: VecDeque<(u16, Instant)>,
    rtts_us: VecDeque<f64>,
    rtt_min_us: f64,
    outgoing: VecDeque<(proto::Message, &'static str)>,
    outstanding: Option<Outstanding>,
    /// Per axis: segments still to send.
    stream: [VecDeque<proto::TrajectorySegment>; 2],
    clock: proto::ClockSync<128>,
    last_sample_us: Option<(u64, Instant)>,
    last_ref_rad: [f64; 2],
    latched: Option<(u8, u64)>,
    /// The session's telemetry checks (from its HelloAck).
    checker: Option<proto::TelemetryChecker>,
    rx_since: RxSince,
    /// The port's failure, until it is reopened.
    port_error: Option<String>,
    /// When the host last said it does not believe the board (events are
    /// at most one a second; each refused frame is counted).
    last_untrusted: Option<Instant>,
    link: LinkHealth,
    device_rx_errors_last: Option<u16>,
    health: Health,
    last_health_push: Instant,
    dropped: u64,
}

/// A rig behind a serial port, speaking `docs/protocol.md`.
pub struct SerialRig {
    name: String,
    cmd_tx: Sender<HostCmd>,
    rx: Receiver<Telemetry>,
    shared: Arc<Mutex<Shared>>,
    estop: Arc<AtomicBool>,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
    /// What the host designs the board's controllers from (after
    /// `load_designs`): a new `SetGains` also sends the redesigned LQG.
    designer: Option<Designer>,
}

/// The profile's model and design point: the host designs, the board runs.
struct Designer {
    model: crate::model::dynamics::PanTiltModel,
    profile: crate::profile::Profile,
}

impl SerialRig {
    fn queue(&self, cmd: Command) -> Result<(), RigError> {
        match self.cmd_tx.try_send(HostCmd::Cmd(cmd)) {
            Ok(()) => Ok(()),
            Err(TrySendError::Full(_)) => Err(RigError::QueueFull),
            Err(TrySendError::Disconnected(_)) => Err(RigError::Disconnected),
        }
    }

    /// Hand the board everything its loop needs to run the model-based tilt
    /// controllers and the pan LQG, designed here from the profile: the
    /// board designs nothing and reads no profile. Sends SetTiltModel,
    /// SetPanModel and
    /// (if the LQG can be designed) SetLqg; a later `SetGains` redesigns the
    /// LQG with the new weights and sends it too.
    pub fn load_designs(&mut self, p: &crate::profile::Profile) -> Result<(), RigError> {
        let model = crate::model::dynamics::PanTiltModel::from_profile(p);
        self.send(Command::SetTiltModel(Box::new(
            crate::control::tilt::design(p),
        )))?;
        self.send(Command::SetPanModel(Box::new(
            crate::control::tilt::design_pan(p),
        )))?;
        let gains = super::GainSet::from_profile(p);
        let lqg = super::try_design_lqg(&model, p, &gains, p.control.tilt_setpoint_rad);
        self.designer = Some(Designer {
            model,
            profile: p.clone(),
        });
        match lqg {
            Ok(l) => self.send(Command::SetLqg(Some(Box::new(*l.params())))),
            // The board then refuses LQG (NoLqgDesign); the PID still runs.
            Err(e) => {
                tracing::warn!("pan LQG design failed, none sent to the rig: {e}");
                Ok(())
            }
        }
    }

    /// Open the port and wait (up to `timeout`) for the device's HelloAck.
    pub fn open(spec: &SerialSpec, timeout: Duration) -> Result<SerialRig, RigError> {
        let port = open_port(spec)?;
        let (tx, rx) = bounded(TELEMETRY_CAPACITY);
        let (cmd_tx, cmd_rx) = bounded(4096);
        let shared = Arc::new(Mutex::new(Shared {
            health: Health::default(),
            clock: None,
            device: None,
            hello_refused: None,
            seen: LinkSeen::Silence,
        }));
        let estop = Arc::new(AtomicBool::new(false));
        let stop = Arc::new(AtomicBool::new(false));
        let mut lt = LinkThread {
            spec: spec.clone(),
            port: Some(port),
            last_open_try: Some(Instant::now()),
            decoder: proto::LinkDecoder::new(),
            encoder: proto::FrameEncoder::new(),
            tx,
            cmd_rx,
            estop: estop.clone(),
            shared: shared.clone(),
            stop: stop.clone(),
            info: None,
            hello_sent: None,
            last_rx: None,
            lost_since: None,
            last_heartbeat: Instant::now(),
            heartbeats: 0,
            echoes: VecDeque::new(),
            rtts_us: VecDeque::new(),
            rtt_min_us: f64::INFINITY,
            outgoing: VecDeque::new(),
            outstanding: None,
            stream: [VecDeque::new(), VecDeque::new()],
            clock: proto::ClockSync::new(100_000),
            last_sample_us: None,
            last_ref_rad: [0.0; 2],
            latched: None,
            checker: None,
            rx_since: RxSince::default(),
            port_error: None,
            last_untrusted: None,
            link: LinkHealth::default(),
            device_rx_errors_last: None,
            health: Health::default(),
            last_health_push: Instant::now(),
            dropped: 0,
        };
        lt.send_hello();
        let thread = std::thread::Builder::new()
            .name("serial-link".into())
            .spawn(move || {
                super::link::request_realtime_priority(10);
                lt.run()
            })
            .map_err(|e| RigError::Other(format!("cannot start the link thread: {e}")))?;
        let rig = SerialRig {
            name: format!("serial:{}", spec.path),
            cmd_tx,
            rx,
            shared,
            estop,
            stop,
            thread: Some(thread),
            designer: None,
        };
        // Ready once telemetry flows (HelloAck seen and a first batch in).
        // A HelloAck the host refuses ends the wait at once, naming the
        // field; no answer names what came instead.
        let end = Instant::now() + timeout;
        loop {
            let (h, refused, seen) = match rig.shared.lock() {
                Ok(s) => (s.health, s.hello_refused.clone(), s.seen.clone()),
                Err(_) => (Health::default(), None, LinkSeen::Silence),
            };
            if let Some(why) = refused {
                return Err(RigError::Untrusted(why));
            }
            if h.link.is_some_and(|l| l.up && l.frames_received > 1) {
                break;
            }
            if Instant::now() >= end {
                return Err(RigError::NoRig {
                    path: spec.path.clone(),
                    timeout_s: timeout.as_secs_f64(),
                    seen,
                });
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        Ok(rig)
    }
}

impl SerialRig {
    /// The HelloAck the host accepted: the board's limits and timing.
    pub fn device(&self) -> Option<proto::HelloAck> {
        self.shared.lock().ok().and_then(|s| s.device)
    }

    /// Refuse a board whose HelloAck disagrees with the profile the host
    /// plans from (encoder resolution, servo period, limits): the error
    /// names the field and both values.
    pub fn check_profile(&self, p: &crate::profile::Profile) -> Result<(), RigError> {
        let ack = self
            .device()
            .ok_or_else(|| RigError::Other(format!("{}: no HelloAck yet", self.name)))?;
        check_against_profile(&ack, p).map_err(|e| RigError::Untrusted(e.to_string()))
    }
}

impl Drop for SerialRig {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        while self.rx.try_recv().is_ok() {}
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Rig for SerialRig {
    fn name(&self) -> String {
        self.name.clone()
    }

    fn is_realtime(&self) -> bool {
        true
    }

    fn estop_switch(&self) -> Option<super::EStopSwitch> {
        Some(super::EStopSwitch::new(self.estop.clone()))
    }

    fn send(&self, cmd: Command) -> Result<(), RigError> {
        if cmd == Command::EStop {
            self.estop.store(true, Ordering::Release);
            return Ok(());
        }
        let redesign = match (&cmd, &self.designer) {
            (Command::SetGains(g), Some(d)) => Some(
                super::try_design_lqg(&d.model, &d.profile, g, d.profile.control.tilt_setpoint_rad)
                    .map_err(|e| {
                        RigError::Refused(format!("gains refused: LQG design failed: {e}"))
                    })?,
            ),
            _ => None,
        };
        self.queue(cmd)?;
        match redesign {
            Some(l) => self.queue(Command::SetLqg(Some(Box::new(*l.params())))),
            None => Ok(()),
        }
    }

    fn telemetry(&self) -> &Receiver<Telemetry> {
        &self.rx
    }

    fn run_for(&mut self, dt_s: f64) -> Result<Vec<Telemetry>, RigError> {
        super::collect_wall_clock(&self.rx, dt_s, |_| {})
    }

    fn health(&self) -> Health {
        self.shared.lock().map(|s| s.health).unwrap_or_default()
    }

    /// CLOCK_MONOTONIC seconds to device seconds, through the link's clock
    /// estimate (republished every 20 ms).
    fn host_clock(&self) -> super::HostClock {
        let shared = self.shared.clone();
        super::HostClock::new(move |host_s| {
            let e = shared.lock().ok()?.clock?;
            if !(host_s.is_finite() && host_s >= 0.0) {
                return None;
            }
            Some(e.host_to_device_us((host_s * 1e6).round() as u64) as f64 * 1e-6)
        })
    }

    /// The trajectory's own lead (§5) plus the age of the latest sample
    /// (`now_s` is its time: up to one 10 ms batch and its way here).
    fn command_lead_s(&self) -> f64 {
        FOLLOW_LEAD_S + COMMAND_LEAD_MARGIN_S
    }
}

/// What `command_lead_s` adds to the trajectory's own lead: a telemetry
/// batch's span and a few acknowledged commands ahead in the queue, s.
const COMMAND_LEAD_MARGIN_S: f64 = 0.025;
