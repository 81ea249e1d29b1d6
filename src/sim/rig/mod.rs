//! The simulated rig, the embedded default: the servo loop and the plant model
//! (pan-tilt dynamics, encoders with noise, launcher, ball flight and paddle
//! contact) in one thread. In simulated time (the default) the thread runs in
//! lock-step with the host's grants, as fast as the CPU allows and
//! deterministic for a seed; at wall-clock pace it keeps absolute 1 kHz
//! deadlines, measures its period error, and counts and skips overruns.
//!
//! The plant side (dynamics, amplifiers, encoders, launcher, ball, paddle
//! contact) is built from the run's [`SimWorld`], which the profile only
//! approximates; the servo loop and its controllers are built from the
//! profile, as on a real rig. E-stops reach the loop through a flag that
//! cannot be full; trips, refusals and ball events wait in the loop's own
//! queue when the telemetry channel is full, so only samples are ever dropped.

mod pacing;
mod plant;
mod state;

use self::pacing::{run_lockstep, run_realtime};
use self::state::LoopState;
use crate::profile::Profile;
use crate::rig::{Command, Health, Rig, RigError, Sample, Telemetry};
use crate::sim::flight::{FlightLog, SharedFlightLog};
use crate::sim::score::TruthEvent;
use crate::sim::world::{Truth, World as SimWorld, WorldReport};
use crossbeam_channel::{bounded, Receiver, Sender, TrySendError};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// How to run the simulated rig.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimOptions {
    pub realtime: bool,
    pub seed: u64,
    /// Start pose (pan, tilt), rad.
    pub start_rad: [f64; 2],
    /// The loop starts with no pan LQG and no tilt model: the host hands
    /// them over (`Command::SetLqg`, `Command::SetTiltModel`), as it does to
    /// a board. Otherwise the rig designs them from its profile.
    pub designs_from_host: bool,
    /// A marker (a ball) is fixed on the paddle's face, at its centre: the
    /// world's cameras see it wherever the paddle is (the camera-latency
    /// calibration by the paddle swung through the view), until the first
    /// launch (the technician takes it off before launching).
    pub paddle_marker: bool,
    /// Added to the clock the draught's gusts run on, s: rigs started
    /// afresh for each launch (the Monte Carlo) meet the gusts as launches
    /// made apart do, each its own, rather than all the same moment of them.
    pub wind_clock_offset_s: f64,
    /// The launcher's first shot's number: each shot draws its own fire
    /// delay, spin and ball ([`crate::sim::ball::ShotEffects`]). Rigs
    /// started afresh for each launch (the Monte Carlo) number their shots
    /// on from the launch's, or every ball would be the world's first.
    pub first_shot: u64,
}

impl SimOptions {
    pub fn simulated(seed: u64) -> Self {
        Self {
            realtime: false,
            seed,
            start_rad: [0.0, 0.0],
            designs_from_host: false,
            paddle_marker: false,
            wind_clock_offset_s: 0.0,
            first_shot: 0,
        }
    }
    pub fn realtime(seed: u64) -> Self {
        Self {
            realtime: true,
            ..Self::simulated(seed)
        }
    }
}

/// Samples per telemetry batch (10 ms at 1 kHz).
pub const BATCH: usize = 10;
const TELEMETRY_CAPACITY: usize = 1024;
const COMMAND_CAPACITY: usize = 256;

enum Msg {
    Cmd(Command),
    /// Lock-step: run to this rig time. `alive`: the host is waiting on the
    /// grant, so the grant feeds the watchdog every period; a silent grant
    /// models a host that hung (its rig time passes with no heartbeat).
    /// Wall clock: a heartbeat.
    RunUntil {
        t_s: f64,
        alive: bool,
    },
    Shutdown,
}

pub use crate::rig::{design_lqg, try_design_lqg};

struct Shared {
    health: Health,
}

/// The simulated rig. Dropping it stops its thread.
pub struct SimRig {
    tx: Sender<Msg>,
    rx: Receiver<Telemetry>,
    shared: Arc<Mutex<Shared>>,
    estop: Arc<AtomicBool>,
    world: WorldReport,
    truth: Truth,
    /// The world's facts about each ball, for the scorer.
    truth_rx: Receiver<TruthEvent>,
    flights: SharedFlightLog,
    /// Whether a marker is fixed on the paddle (the technician's hand).
    marker: Arc<AtomicBool>,
    realtime: bool,
    granted_s: f64,
    period_s: f64,
    thread: Option<JoinHandle<()>>,
}

impl SimRig {
    /// A simulated rig whose world is exactly its profile (regression tests).
    pub fn new(p: &Profile, opts: SimOptions) -> Result<SimRig, RigError> {
        Self::with_world(p, &SimWorld::exact(p), opts)
    }

    /// A simulated rig whose plant, launcher, ball and contact are `world`'s,
    /// driven by a servo loop built from the profile `p`.
    pub fn with_world(p: &Profile, world: &SimWorld, opts: SimOptions) -> Result<SimRig, RigError> {
        let (tx, cmd_rx) = bounded::<Msg>(COMMAND_CAPACITY);
        let (tel_tx, rx) = bounded::<Telemetry>(TELEMETRY_CAPACITY);
        let shared = Arc::new(Mutex::new(Shared {
            health: Health::default(),
        }));
        let estop = Arc::new(AtomicBool::new(false));
        let (truth_tx, truth_rx) = crossbeam_channel::unbounded();
        let flights = FlightLog::shared();
        let state = LoopState::new(p, world, &opts, truth_tx, flights.clone());
        let marker = state.plant.marker.clone();
        let sh = shared.clone();
        let flag = estop.clone();
        let realtime = opts.realtime;
        let thread = std::thread::Builder::new()
            .name("servo-sim".into())
            .spawn(move || {
                if realtime {
                    run_realtime(state, cmd_rx, tel_tx, sh, flag)
                } else {
                    run_lockstep(state, cmd_rx, tel_tx, sh, flag)
                }
            })
            .map_err(|e| RigError::Other(format!("cannot start the servo thread: {e}")))?;
        Ok(SimRig {
            tx,
            rx,
            shared,
            estop,
            world: world.report(),
            truth: world.truth(p),
            truth_rx,
            flights,
            marker,
            realtime,
            granted_s: 0.0,
            period_s: p.servo.period_s,
            thread: Some(thread),
        })
    }

    /// The simulated world this rig runs in, for run manifests.
    pub fn world(&self) -> WorldReport {
        self.world.clone()
    }

    /// The world's true values, for scoring estimates beside them (never
    /// an input to an estimator).
    pub fn truth(&self) -> Truth {
        self.truth
    }

    /// The world's facts about each ball as they happen (true launch, zone
    /// crossing, contact, landing): the scorer's channel, apart from the
    /// telemetry a real rig would send.
    pub fn truth_events(&self) -> Receiver<TruthEvent> {
        self.truth_rx.clone()
    }

    /// The plant's ball flights, which the world's cameras draw.
    pub fn flights(&self) -> SharedFlightLog {
        self.flights.clone()
    }

    /// The technician's hand on the paddle's marker: store `true` to fix a
    /// marker on the face (the world's cameras then draw it wherever the
    /// paddle is, while no ball flies), `false` to take it off. A launch
    /// takes it off. The world's, not the rig's: no command reaches the loop.
    pub fn paddle_marker(&self) -> Arc<AtomicBool> {
        self.marker.clone()
    }

    /// Lock-step only: let rig time pass with no heartbeat from the host, as
    /// if the host had hung (the loop's watchdog trips after its limit).
    pub fn run_silent_for(&mut self, dt_s: f64) -> Result<Vec<Telemetry>, RigError> {
        if self.realtime {
            return Err(RigError::Other(
                "run_silent_for is for simulated time; at wall-clock pace just stop calling".into(),
            ));
        }
        self.grant(dt_s, false)
    }

    fn grant(&mut self, dt_s: f64, alive: bool) -> Result<Vec<Telemetry>, RigError> {
        if !(dt_s.is_finite() && dt_s >= 0.0) {
            return Err(RigError::Other(format!("run_for: bad duration {dt_s}")));
        }
        let mut out = Vec::new();
        // Grant time on the period grid, then collect until it is reached.
        let steps = (dt_s / self.period_s).round();
        self.granted_s += steps * self.period_s;
        self.tx
            .send(Msg::RunUntil {
                t_s: self.granted_s,
                alive,
            })
            .map_err(|_| RigError::Disconnected)?;
        loop {
            match self.rx.recv() {
                Ok(Telemetry::Reached { t_s }) if t_s + 0.5 * self.period_s >= self.granted_s => {
                    break
                }
                Ok(Telemetry::Reached { .. }) => {}
                Ok(t) => out.push(t),
                Err(_) => return Err(RigError::Disconnected),
            }
        }
        Ok(out)
    }
}

impl Drop for SimRig {
    fn drop(&mut self) {
        self.flights.close();
        let _ = self.tx.try_send(Msg::Shutdown);
        // Unblock a lock-step thread waiting to send telemetry.
        while self.rx.try_recv().is_ok() {}
        if let Some(t) = self.thread.take() {
            // Keep draining until the thread has seen the shutdown.
            while !t.is_finished() {
                while self.rx.try_recv().is_ok() {}
                std::thread::sleep(Duration::from_millis(1));
            }
            let _ = t.join();
        }
    }
}

impl Rig for SimRig {
    fn name(&self) -> String {
        if self.realtime {
            "simulated (wall clock)".into()
        } else {
            "simulated".into()
        }
    }

    fn is_realtime(&self) -> bool {
        self.realtime
    }

    fn estop_switch(&self) -> Option<crate::rig::EStopSwitch> {
        Some(crate::rig::EStopSwitch::new(self.estop.clone()))
    }

    fn send(&self, cmd: Command) -> Result<(), RigError> {
        if cmd == Command::EStop {
            // Its own path: a flag the loop reads every period, never full.
            self.estop.store(true, Ordering::Release);
            return Ok(());
        }
        match self.tx.try_send(Msg::Cmd(cmd)) {
            Ok(()) => Ok(()),
            Err(TrySendError::Full(_)) => Err(RigError::QueueFull),
            Err(TrySendError::Disconnected(_)) => Err(RigError::Disconnected),
        }
    }

    fn telemetry(&self) -> &Receiver<Telemetry> {
        &self.rx
    }

    fn run_for(&mut self, dt_s: f64) -> Result<Vec<Telemetry>, RigError> {
        self.wait(dt_s, true)
    }

    fn collect_for(&mut self, dt_s: f64) -> Result<Vec<Telemetry>, RigError> {
        self.wait(dt_s, false)
    }

    fn health(&self) -> Health {
        self.shared.lock().map(|s| s.health).unwrap_or_default()
    }
}

impl SimRig {
    /// Let `dt_s` of rig time pass, collecting telemetry; at wall-clock pace
    /// `beat` says whether the wait also feeds the watchdog.
    fn wait(&mut self, dt_s: f64, beat: bool) -> Result<Vec<Telemetry>, RigError> {
        if !(dt_s.is_finite() && dt_s >= 0.0) {
            return Err(RigError::Other(format!("run_for: bad duration {dt_s}")));
        }
        if !self.realtime {
            return self.grant(dt_s, true);
        }
        // A heartbeat at once and then every 100 ms, when the wait is one.
        let tx = &self.tx;
        let mut last_beat: Option<Instant> = None;
        crate::rig::collect_wall_clock(&self.rx, dt_s, |now| {
            if beat && last_beat.is_none_or(|t| now.duration_since(t) > Duration::from_millis(100))
            {
                let _ = tx.try_send(Msg::RunUntil {
                    t_s: 0.0,
                    alive: true,
                });
                last_beat = Some(now);
            }
        })
    }
}

/// Flatten the samples out of a telemetry list.
pub fn samples(t: &[Telemetry]) -> impl Iterator<Item = &Sample> {
    t.iter().flat_map(|m| match m {
        Telemetry::Samples(s) => s.as_slice(),
        _ => &[],
    })
}
