//! The rig's controller board, emulated: the protocol of `docs/protocol.md`
//! in front of a wall-clock `SimRig` (the same servo loop and simulated
//! world every other command uses), on a pseudo-terminal or a real port.
//!
//! Why a wrapper and not a second loop: the servo loop, the safety layer and
//! the plant already run at 1 kHz in `SimRig`, and the board's own duties
//! (negotiate, acknowledge or refuse each command by sequence number, queue
//! trajectory segments stamped in device time, batch telemetry, repeat a
//! latched fault, feed the watchdog) are `rigboard::Board`, the no_std state
//! machine a firmware runs. This module is only its std shell: the port's
//! threads, the device clock, fault injection, the JSON event log, the camera
//! folder and the `SimRig` plant ([`board`] implements `rigboard::BoardIo`
//! for them). The **watchdog** runs inside the loop (`Command::SetWatchdog`,
//! set by the board at boot), where it is checked every period whatever this
//! thread's scheduling, fed by each valid host frame, and set a little short
//! (`WATCHDOG_TRIP_S`) so the zero voltage is on the amplifiers within the
//! 20 ms the board promises.
//!
//! Faults are injected in both directions, seeded: whole frames dropped,
//! bytes corrupted, a fixed extra latency, and a disconnection (the link goes
//! dead both ways for a while, as a pulled cable). Every event worth checking
//! goes to the log as one JSON line with its device time.
//!
//! Device time is the `SimRig`'s own time (its samples' `t_s`, µs); other
//! stamps (acks, faults, frame arrivals) read the same clock through an
//! epoch kept at the least `arrival − sample time` seen, so they agree with
//! the samples to the loop's send latency.

mod board;
mod camera;
mod clock;
mod faults;
mod wire;

pub use camera::{write_empty_scene, write_resting_ball, EMPTY_SCENE_DIR};

use self::board::Shell;
use self::clock::DeviceClock;
use self::faults::{Injector, LinkCut};
use self::wire::{log_event, reader_thread, writer_thread, EventLog, Incoming, Outgoing};
use crate::profile::Profile;
use crate::rig::pty::BytePort;
use crate::rig::{ControllerKind, GainSet};
use crate::sim::rig::{SimOptions, SimRig};
use crate::sim::world::World;
use crossbeam_channel::bounded;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rigproto as proto;
use serde_json::json;
use std::collections::VecDeque;
use std::io::Write;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};
use thiserror::Error;

/// The watchdog the board promises (HelloAck) by default: voltage zero
/// within this of the host's last valid frame.
pub const WATCHDOG_S: f64 = 0.020;
/// How much sooner than its promise the loop's own watchdog trips (see
/// [`WATCHDOG_TRIP_S`]).
pub const WATCHDOG_MARGIN_S: f64 = WATCHDOG_S - WATCHDOG_TRIP_S;
/// The loop's own watchdog, fed with each valid host frame: a frame reaches
/// the loop at its next period (≤ 1 ms) after this board's tick (≤ 0.5 ms),
/// and the loop zeroes the voltage in the period it trips, so tripping at
/// 18 ms keeps the zero inside `WATCHDOG_S` of the frame's arrival.
pub const WATCHDOG_TRIP_S: f64 = 0.018;
/// Segments queued per axis (the board's).
pub const SEGMENT_QUEUE_DEPTH: usize = rigboard::SEGMENT_QUEUE_DEPTH;
/// Samples per telemetry frame (the board's).
pub const SAMPLES_PER_BATCH: usize = rigboard::SAMPLES_PER_BATCH;
const FIRMWARE_ID: u32 = 0xB5E0_0001;

#[derive(Debug, Error)]
pub enum EmulatorError {
    #[error("emulator: {0}")]
    Rig(#[from] crate::rig::RigError),
    #[error("emulator port: {0}")]
    Io(#[from] std::io::Error),
    #[error("emulator: bad option: {0}")]
    BadOption(String),
    /// The event log could not be written (the emulator stopped on it).
    #[error("cannot write the event log: {0}; the emulator stopped")]
    LogWrite(String),
}

/// Fault injection and timing of the emulated link.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EmulatorOptions {
    /// Probability that a frame is lost, each direction.
    pub drop_rate: f64,
    /// Probability that a frame has a byte corrupted, each direction.
    pub corrupt_rate: f64,
    /// Extra one-way latency, each direction, seconds.
    pub latency_s: f64,
    /// Cut the link (both ways) this long after the host's first Hello.
    pub disconnect_after_s: Option<f64>,
    /// ... for this long (None: for good).
    pub disconnect_for_s: Option<f64>,
    /// The watchdog the board promises, s ([`WATCHDOG_S`] by default). A
    /// test of something other than the watchdog on a shared, busy host
    /// gives it more room than a real board's 20 ms.
    pub watchdog_s: f64,
    pub seed: u64,
    /// A marker is fixed on the paddle's face, which the camera sees (for
    /// the camera-latency calibration by the paddle).
    pub paddle_marker: bool,
}

impl Default for EmulatorOptions {
    fn default() -> Self {
        Self {
            drop_rate: 0.0,
            corrupt_rate: 0.0,
            latency_s: 0.0,
            disconnect_after_s: None,
            disconnect_for_s: None,
            watchdog_s: WATCHDOG_S,
            seed: 1,
            paddle_marker: false,
        }
    }
}

impl EmulatorOptions {
    pub fn check(&self) -> Result<(), EmulatorError> {
        for (name, p) in [
            ("drop rate", self.drop_rate),
            ("corrupt rate", self.corrupt_rate),
        ] {
            if !(p.is_finite() && (0.0..=1.0).contains(&p)) {
                return Err(EmulatorError::BadOption(format!(
                    "{name} must be in [0, 1], got {p}"
                )));
            }
        }
        if !(self.latency_s.is_finite() && (0.0..=1.0).contains(&self.latency_s)) {
            return Err(EmulatorError::BadOption(format!(
                "latency must be in [0, 1000] ms, got {} ms",
                self.latency_s * 1e3
            )));
        }
        if !(self.watchdog_s.is_finite() && (0.005..=10.0).contains(&self.watchdog_s)) {
            return Err(EmulatorError::BadOption(format!(
                "the watchdog must be 5 to 10 000 ms, got {} ms",
                crate::inputs::Num(self.watchdog_s * 1e3)
            )));
        }
        for (name, v) in [
            ("disconnect-after", self.disconnect_after_s),
            ("disconnect-for", self.disconnect_for_s),
        ] {
            if let Some(v) = v {
                if !(v.is_finite() && (0.0..=1e6).contains(&v)) {
                    return Err(EmulatorError::BadOption(format!(
                        "{name} must be 0 to 10⁶ s, got {v}"
                    )));
                }
            }
        }
        Ok(())
    }
}

/// What the emulator counted by the time it stopped.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct EmulatorStats {
    pub frames_received: u64,
    pub rx_errors: u64,
    pub frames_sent: u64,
    pub frames_dropped_injected: u64,
    pub frames_corrupted_injected: u64,
    pub watchdog_trips: u64,
    pub telemetry_dropped_samples: u64,
}

/// The board (`rigboard`) and its std shell, borrowed apart so the board
/// can answer through the shell.
struct Device {
    board: rigboard::Board,
    shell: Shell,
}

/// The board's configuration from the profile and the options.
fn board_config(
    profile: &Profile,
    opts: &EmulatorOptions,
    loop_watchdog_s: f64,
) -> rigboard::BoardConfig {
    let gains = GainSet::from_profile(profile);
    rigboard::BoardConfig {
        limits: board::compute_limits(profile),
        servo_period_us: (profile.servo.period_s * 1e6).round() as u16,
        watchdog_timeout_us: (opts.watchdog_s * 1e6) as u32,
        loop_watchdog_s,
        firmware_id: FIRMWARE_ID,
        capabilities: proto::Capabilities(
            proto::Capabilities::PID
                | proto::Capabilities::LQG_PAN
                | proto::Capabilities::TRAJECTORY
                | proto::Capabilities::VOLTAGE_PROGRAM
                | proto::Capabilities::LAUNCHER
                | proto::Capabilities::MODEL_TILT,
        ),
        pid_gains: [gains.pid[0].gains(), gains.pid[1].gains()],
        // The loop starts on PID; an axis moves to the model-based
        // controller when the host loads its parameters (if that is the
        // board's configured start controller).
        starts_on_model: [
            profile.control.pan_controller == ControllerKind::Model,
            profile.control.tilt_controller == ControllerKind::Model,
        ],
    }
}

/// Run the emulated board on `port` until `stop` is set. `camera_dir`:
/// where the world's camera writes each launch's frames (none: no camera).
pub fn run(
    profile: &Profile,
    world: &World,
    opts: EmulatorOptions,
    port: Box<dyn BytePort>,
    log: Option<Box<dyn Write + Send>>,
    stop: Arc<AtomicBool>,
    camera_dir: Option<&std::path::Path>,
) -> Result<EmulatorStats, EmulatorError> {
    opts.check()?;
    let log = EventLog::new(log);
    if let Some(dir) = camera_dir {
        if !dir.is_dir() {
            return Err(EmulatorError::BadOption(format!(
                "--camera-dir {}: not a directory",
                dir.display()
            )));
        }
    }
    let (camera_log_tx, camera_log_rx) = crossbeam_channel::unbounded::<serde_json::Value>();
    // Before the loop's thread starts, so that it inherits the priority.
    let realtime_priority = crate::rig::link::request_realtime_priority(20);
    let rig = SimRig::with_world(
        profile,
        world,
        SimOptions {
            designs_from_host: true,
            paddle_marker: opts.paddle_marker,
            ..SimOptions::realtime(opts.seed)
        },
    )?;
    // The camera draws the ball the rig flies.
    let camera = camera_dir
        .map(|d| camera::EmulatorCamera::new(d, world, opts.seed, camera_log_tx, rig.flights()));
    let watchdog_trip_s = opts.watchdog_s - WATCHDOG_MARGIN_S;
    let reader_port = port.try_clone_port()?;
    let cut = Arc::new(std::sync::Mutex::new(LinkCut {
        start: None,
        end: None,
    }));
    let (in_tx, in_rx) = bounded::<Incoming>(1024);
    let (out_tx, out_rx) = bounded::<Outgoing>(256);
    let mut d = Device {
        board: rigboard::Board::new(board_config(profile, &opts, watchdog_trip_s)),
        shell: Shell {
            rig,
            gains: GainSet::from_profile(profile),
            // The loop's first period is one period after its thread
            // starts; the first batch's arrival then pins the epoch
            // (`DeviceClock::observe`).
            clock: DeviceClock {
                epoch: Instant::now(),
                observed: false,
            },
            out_tx,
            inject: Injector {
                rng: ChaCha8Rng::seed_from_u64(opts.seed ^ 0x5EED_0002),
                drop_rate: opts.drop_rate,
                corrupt_rate: opts.corrupt_rate,
                dropped: 0,
                corrupted: 0,
            },
            latency: Duration::from_secs_f64(opts.latency_s),
            cut: cut.clone(),
            opts,
            log,
            stats: EmulatorStats::default(),
            last_voltage_nonzero: false,
            zero_after_watchdog: false,
            arrived_at: Instant::now(),
            camera,
        },
    };
    // The board sets the loop's watchdog.
    d.board.boot(&mut d.shell);
    let host_inject = Injector {
        rng: ChaCha8Rng::seed_from_u64(opts.seed ^ 0x5EED_0001),
        drop_rate: opts.drop_rate,
        corrupt_rate: opts.corrupt_rate,
        dropped: 0,
        corrupted: 0,
    };
    let reader = {
        let (cut, stop) = (cut.clone(), stop.clone());
        std::thread::Builder::new()
            .name("emu-rx".into())
            .spawn(move || reader_thread(reader_port, in_tx, host_inject, cut, stop))?
    };
    let writer = {
        let stop = stop.clone();
        std::thread::Builder::new()
            .name("emu-tx".into())
            .spawn(move || writer_thread(port, out_rx, stop))?
    };
    // The world it runs (its effects' values): the log says which world
    // its truth is of.
    let world_effects: serde_json::Map<String, serde_json::Value> = world
        .report()
        .effects
        .iter()
        .map(|e| (e.key.clone(), json!(e.world)))
        .collect();
    log_event(
        &mut d.shell.log,
        json!({"t_us": 0, "event": "boot", "seed": opts.seed, "drop_rate": opts.drop_rate,
               "world_effects": world_effects,
               "corrupt_rate": opts.corrupt_rate, "latency_ms": opts.latency_s * 1e3,
               "realtime_priority": realtime_priority,
               "watchdog_us": (opts.watchdog_s * 1e6) as u64, "watchdog_trip_us": (watchdog_trip_s * 1e6) as u64}),
    );
    let mut waiting: VecDeque<Incoming> = VecDeque::new();
    let mut was_cut = false;
    let mut was_armed = false;
    let mut last_clock_log = Instant::now();
    let mut last_tick = Instant::now();
    while !stop.load(Ordering::Relaxed) && d.shell.log.error.is_none() {
        let now = Instant::now();
        let gap = now.duration_since(last_tick);
        last_tick = now;
        if gap > Duration::from_millis(5) {
            // This board's own thread was held up (a busy host machine).
            log_event(
                &mut d.shell.log,
                json!({"t_us": d.shell.clock.us_at(now), "event": "stall", "gap_us": gap.as_micros() as u64}),
            );
        }
        while let Ok(i) = in_rx.try_recv() {
            waiting.push_back(i);
        }
        // Host frames reach the board after the injected latency.
        while waiting
            .front()
            .is_some_and(|i| i.at + d.shell.latency <= now)
        {
            let Some(inc) = waiting.pop_front() else {
                break;
            };
            let at = inc.at + d.shell.latency;
            d.shell.arrived_at = at;
            let arrived_us = d.shell.clock.us_at(at);
            let now_us = d.shell.clock.now_us();
            d.board
                .receive_bytes(&inc.bytes, arrived_us, now_us, &mut d.shell);
        }
        let cut_now = d.shell.link_cut(now);
        if cut_now != was_cut {
            was_cut = cut_now;
            log_event(
                &mut d.shell.log,
                json!({"t_us": d.shell.clock.us_at(now), "event": if cut_now { "link_cut" } else { "link_restored" },
                       "last_valid_us": d.board.last_valid_us()}),
            );
        }
        // Valid host frames this tick: feed the loop's watchdog.
        d.board.feed_watchdog(&mut d.shell);
        board::drain_loop(&mut d);
        // A paddle marker is watched from each arming, on the device
        // clock's epoch as it is by then.
        let armed = d.board.armed();
        if opts.paddle_marker && armed && !was_armed {
            let (t_s, epoch) = (d.shell.clock.now_us() as f64 * 1e-6, d.shell.clock.epoch);
            if let Some(c) = d.shell.camera.as_mut().filter(|c| c.marker_on()) {
                c.watch_marker(t_s, epoch);
            }
        }
        was_armed = armed;
        while let Ok(e) = camera_log_rx.try_recv() {
            log_event(&mut d.shell.log, e);
        }
        let now_us = d.shell.clock.now_us();
        d.board.tick(now_us, &mut d.shell);
        if last_clock_log.elapsed() >= Duration::from_secs(1) {
            last_clock_log = Instant::now();
            let e = d.shell.clock.epoch_monotonic_us();
            log_event(
                &mut d.shell.log,
                json!({"t_us": d.shell.clock.now_us(), "event": "clock", "device_epoch_monotonic_us": e}),
            );
        }
        std::thread::sleep(Duration::from_micros(400));
    }
    // Stopped by the log's failure: the port's threads stop too.
    stop.store(true, Ordering::Relaxed);
    d.shell.camera = None;
    while let Ok(e) = camera_log_rx.try_recv() {
        log_event(&mut d.shell.log, e);
    }
    let _ = writer.join();
    let injected_rx = reader.join().ok();
    let mut stats = d.shell.stats;
    let counted = d.board.counters();
    stats.frames_received = counted.frames_received;
    stats.rx_errors = counted.rx_errors;
    stats.watchdog_trips = counted.watchdog_trips;
    stats.frames_dropped_injected =
        d.shell.inject.dropped + injected_rx.as_ref().map_or(0, |i| i.dropped);
    stats.frames_corrupted_injected =
        d.shell.inject.corrupted + injected_rx.as_ref().map_or(0, |i| i.corrupted);
    log_event(
        &mut d.shell.log,
        json!({"t_us": d.shell.clock.now_us(), "event": "stop", "stats": stats}),
    );
    if let Some(e) = d.shell.log.error.take() {
        // The host sees the link go silent, as after a board's reset.
        return Err(EmulatorError::LogWrite(e));
    }
    Ok(stats)
}

/// The protocol's reason for a refusal of the board's loop.
fn refusal_to_proto(r: &crate::rig::RigRefusal) -> proto::RefusalReason {
    use crate::rig::{Refusal as L, RigRefusal as R};
    use proto::RefusalReason as P;
    match r {
        R::Loop(L::ArmWhileLatched(_) | L::Latched(_)) => P::FaultLatched,
        R::Loop(L::NotArmed) => P::NotArmed,
        R::Loop(L::NoLqgDesign) | R::LqgDesignFailed(_) => P::NoLqgDesign,
        R::Loop(L::NoTiltModel) => P::NoTiltModel,
        R::Loop(L::NoPanModel) => P::NoPanModel,
        R::Loop(L::LqgPanOnly) => P::Unsupported,
        R::Loop(L::StartTimeNotFinite | L::VoltageNotFinite) => P::NotFinite,
        _ => P::OutOfRange,
    }
}
