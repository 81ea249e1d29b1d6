//! The rig worker: one thread that owns the `Rig`, drains its telemetry as it
//! arrives, runs the friction sweep's state machine against it, and forwards
//! what the console shows as `Update`s on a channel. The console's event loop
//! only sends `Request`s and reads `Update`s, so a slow redraw never delays
//! the sweep or lets the rig's telemetry queue fill up.
//!
//! The worker is an OS thread, never a tokio task: the rig's telemetry is a
//! crossbeam `Receiver` and `collect_for` blocks. The console's tokio event
//! loop reaches it through crossbeam channels (its updates are forwarded to
//! the loop's tokio channel by a small thread, `tui::spawn_forwarder`).

use super::sweep::{SweepFactory, SweepPlan, SweepRun, SweepStatus};
use crate::rig::{BallEvent, Command, Health, Rig, RigError, Sample, Telemetry, Trip};
use crossbeam_channel::{Receiver, Sender, TryRecvError};
use std::time::{Duration, Instant};

/// What the console asks of the rig worker.
#[derive(Debug, Clone, PartialEq)]
pub enum Request {
    Rig(Command),
    StartSweep(SweepPlan),
    CancelSweep,
    /// Strike at a target with the learned corrections and one or two
    /// cameras (the sequence arms the rig, sets the face, launches, plans
    /// and swings).
    StartStrike(super::strike::StrikeOrder),
    CancelStrike,
    /// What a pane concluded (a strike kept, a sweep ended), for the
    /// session's log.
    Record(super::runlog::SessionRecord),
    /// Replay: after a seek, send the recorded history of the last `span_s`
    /// before the new position (after every sample streamed before it).
    ReplayRebuild {
        span_s: f64,
    },
    Shutdown,
}

/// What the console is told.
#[derive(Debug, Clone, PartialEq)]
pub enum Update {
    Samples(Vec<Sample>),
    Trip(Trip),
    Ball(BallEvent),
    Refused(crate::rig::RigRefusal),
    /// A serial rig's link went silent, came back, or was reopened.
    Link(crate::rig::LinkEvent),
    Health(Health),
    /// A command could not be queued (the rig is gone or its queue is full).
    SendFailed(String),
    Sweep(SweepStatus),
    /// New sweep points since the last update.
    SweepPoints(Vec<crate::ident::sweep::SweepPoint>),
    Vision(super::vision::VisionUpdate),
    /// An export finished (the file written, or why not).
    Exported(Result<std::path::PathBuf, super::export::ExportFailure>),
    RigGone(String),
    /// Replay: the charts' contents after a seek (clear, then these).
    ReplayHistory(Vec<Sample>),
    /// The strike's state, plan and outcome.
    Strike(Box<super::strike::StrikeUpdate>),
    /// A strike could not start.
    StrikeRefused(String),
    /// A launch calibration's progress or result.
    Calibration(super::calibrate::CalibUpdate),
}

/// Optional side jobs fed from the worker's telemetry (e.g. the run log).
pub trait TelemetryTap: Send {
    fn samples(&mut self, samples: &[Sample]);
    fn event(&mut self, _t: &Telemetry) {}
    /// A strike's camera frames as its sequence takes them: which camera
    /// (1, or 2 for the second) and the frames.
    fn frames(&mut self, _camera: u8, _frames: &[crate::strike::sequence::Observation]) {}
    /// What the console's panes concluded (a strike, a sweep).
    fn record(&mut self, _r: &super::runlog::SessionRecord) {}
    fn finish(&mut self, _reason: &str) {}
}

/// The rig worker's state: usable as a thread (`spawn`) or stepped by hand in tests.
pub struct RigWorker {
    rig: Box<dyn Rig>,
    sweep: Option<SweepRun>,
    sweep_factory: SweepFactory,
    out: Sender<Update>,
    taps: Vec<Box<dyn TelemetryTap>>,
    last_health: Option<Instant>,
    health_period: Duration,
    /// Samples are forwarded in batches at most this often (fewer wake-ups
    /// of the event loop than one per telemetry message).
    flush_period: Duration,
    pending: Vec<Sample>,
    last_flush: Instant,
    gone: bool,
    /// The playback when the rig is a session replay.
    replay: Option<super::replay::ReplayControl>,
    strike: Option<super::strike::ConsoleStrike>,
    strike_factory: Option<super::strike::StrikeFactory>,
}

impl RigWorker {
    pub fn new(rig: Box<dyn Rig>, out: Sender<Update>, sweep_factory: SweepFactory) -> Self {
        Self {
            rig,
            sweep: None,
            sweep_factory,
            out,
            taps: Vec::new(),
            last_health: None,
            health_period: Duration::from_millis(250),
            flush_period: Duration::from_millis(40),
            pending: Vec::new(),
            last_flush: Instant::now(),
            gone: false,
            replay: None,
            strike: None,
            strike_factory: None,
        }
    }

    /// Strikes on this rig are built by `factory` (a rig with a strike camera).
    pub fn strikes(&mut self, factory: super::strike::StrikeFactory) {
        self.strike_factory = Some(factory);
    }

    fn send_strike_update(&mut self) {
        if let Some(st) = &mut self.strike {
            if let Some(u) = st.update_if_changed() {
                let _ = self.out.send(Update::Strike(Box::new(u)));
            }
            if st.is_finished() {
                self.strike = None;
            }
        }
    }

    fn abort_strike(&mut self, reason: crate::strike::sequence::AbortReason) {
        let now = self.rig.now_s();
        if let Some(st) = &mut self.strike {
            let cmds = st.abort(reason, now);
            for c in cmds {
                self.send_rig(c);
            }
        }
        self.send_strike_update();
    }

    /// Between telemetry batches: the strike's frames and timeouts.
    fn poll_strike(&mut self) {
        let now = self.rig.now_s();
        let taps = &mut self.taps;
        let cmds = match &mut self.strike {
            Some(st) => st.poll(now, &mut |camera, frames| {
                for t in taps.iter_mut() {
                    t.frames(camera, frames);
                }
            }),
            None => return,
        };
        for c in cmds {
            self.send_rig(c);
        }
        self.send_strike_update();
    }

    /// The rig is a session replay played through `control`.
    pub fn replay(&mut self, control: super::replay::ReplayControl) {
        self.replay = Some(control);
    }

    /// Add a telemetry tap (the console's run log).
    pub fn tap(&mut self, tap: Box<dyn TelemetryTap>) {
        self.taps.push(tap);
    }

    /// The rig's e-stop path, for the console to press directly.
    pub fn estop_switch(&self) -> Option<crate::rig::EStopSwitch> {
        self.rig.estop_switch()
    }

    pub fn rig_name(&self) -> String {
        self.rig.name()
    }

    fn send_rig(&mut self, cmd: Command) {
        if let Err(e) = self.rig.send(cmd.clone()) {
            if matches!(e, RigError::Disconnected) {
                self.gone = true;
            }
            let _ = self.out.send(Update::SendFailed(format!("{cmd:?}: {e}")));
        }
    }

    /// Handle one request. Returns false on `Shutdown`.
    pub fn handle(&mut self, req: Request) -> bool {
        match req {
            Request::Rig(cmd) => {
                if matches!(
                    cmd,
                    Command::Arm | Command::Disarm | Command::EStop | Command::Rearm
                ) {
                    tracing::info!(command = ?cmd, "operator");
                }
                let estop = cmd == Command::EStop;
                let stop = matches!(cmd, Command::EStop | Command::Disarm);
                self.send_rig(cmd);
                if stop {
                    self.abort_sweep("stopped: e-stop or disarm");
                    use crate::strike::sequence::AbortReason;
                    self.abort_strike(if estop {
                        AbortReason::EStop
                    } else {
                        AbortReason::Interrupted
                    });
                }
            }
            Request::StartSweep(plan) => {
                // The latest request wins: a running sweep is cancelled first.
                if self.sweep.is_some() {
                    self.abort_sweep("replaced by a new sweep");
                }
                tracing::info!(plan = ?plan, "sweep started");
                match SweepRun::start(plan, &self.sweep_factory, self.rig.now_s()) {
                    Ok((run, cmds)) => {
                        for c in cmds {
                            self.send_rig(c);
                        }
                        let _ = self.out.send(Update::Sweep(run.status()));
                        self.sweep = Some(run);
                    }
                    Err(e) => {
                        let _ = self
                            .out
                            .send(Update::Sweep(SweepStatus::failed(e.to_string())));
                    }
                }
            }
            Request::CancelSweep => self.abort_sweep("cancelled"),
            Request::StartStrike(order) => {
                if self.strike.is_some() || self.sweep.is_some() {
                    let _ = self.out.send(Update::StrikeRefused(
                        "a strike or a sweep is already running".into(),
                    ));
                    return true;
                }
                let built = match &self.strike_factory {
                    Some(f) => f(order),
                    None => Err(super::strike::StrikeSetupError::NoStrikeCamera),
                };
                match built {
                    Ok(setup) => {
                        let (st, cmds) = super::strike::ConsoleStrike::start(
                            setup,
                            order.two_cameras,
                            self.rig.now_s(),
                        );
                        self.strike = Some(st);
                        for c in cmds {
                            self.send_rig(c);
                        }
                        self.send_strike_update();
                    }
                    Err(e) => {
                        tracing::warn!(reason = %e, "strike refused");
                        let _ = self.out.send(Update::StrikeRefused(e.to_string()));
                    }
                }
            }
            Request::CancelStrike => {
                self.abort_strike(crate::strike::sequence::AbortReason::Interrupted)
            }
            Request::Record(r) => {
                for t in &mut self.taps {
                    t.record(&r);
                }
            }
            Request::ReplayRebuild { span_s } => {
                if let Some(c) = self.replay.clone() {
                    // What was streamed before goes first; the history replaces it.
                    self.flush();
                    let _ = self.out.send(Update::ReplayHistory(c.history(span_s)));
                }
            }
            Request::Shutdown => {
                self.flush();
                self.abort_sweep("console closed");
                self.abort_strike(crate::strike::sequence::AbortReason::Interrupted);
                self.send_rig(Command::Disarm);
                for t in &mut self.taps {
                    t.finish("console closed");
                }
                return false;
            }
        }
        true
    }

    fn abort_sweep(&mut self, why: &str) {
        if let Some(mut run) = self.sweep.take() {
            tracing::info!(why, "sweep stopped");
            let cmds = run.cancel(why);
            for c in cmds {
                self.send_rig(c);
            }
            let _ = self.out.send(Update::Sweep(run.status()));
        }
    }

    /// Handle one telemetry message from the rig.
    pub fn telemetry(&mut self, t: Telemetry) {
        for tap in &mut self.taps {
            if let Telemetry::Samples(s) = &t {
                tap.samples(s);
            } else {
                tap.event(&t);
            }
        }
        if let Some(st) = &mut self.strike {
            let now = self.rig.now_s();
            let cmds = st.feed(&t, now).unwrap_or_else(|e| {
                st.abort(
                    crate::strike::sequence::AbortReason::NoFit(format!("the camera failed: {e}")),
                    now,
                )
            });
            for c in cmds {
                self.send_rig(c);
            }
            self.send_strike_update();
        }
        if let Some(run) = &mut self.sweep {
            let step = run.feed(&t);
            if !step.new_points.is_empty() {
                let _ = self.out.send(Update::SweepPoints(step.new_points));
            }
            if step.changed {
                let _ = self.out.send(Update::Sweep(run.status()));
            }
            if run.is_finished() {
                self.sweep = None;
            }
            for c in step.commands {
                self.send_rig(c);
            }
        }
        match t {
            Telemetry::Samples(samples) => {
                self.pending.extend_from_slice(&samples);
            }
            Telemetry::Trip(trip) => {
                tracing::warn!(
                    reason = trip.reason.describe(),
                    axis = ?trip.axis.map(|a| a.name()),
                    t_s = trip.t_s,
                    "trip"
                );
                self.flush();
                self.abort_sweep(&format!("the rig tripped: {}", trip.reason.describe()));
                let _ = self.out.send(Update::Trip(trip));
            }
            Telemetry::Ball(b) => {
                self.flush();
                let _ = self.out.send(Update::Ball(b));
            }
            Telemetry::Refused { reason } => {
                let _ = self.out.send(Update::Refused(reason));
            }
            Telemetry::Reached { .. } => {}
            Telemetry::Link(e) => {
                tracing::warn!(event = %e.describe(), "serial link");
                let _ = self.out.send(Update::Link(e));
            }
        }
    }

    /// Forward the samples collected since the last flush.
    pub fn flush(&mut self) {
        if !self.pending.is_empty() {
            let batch = std::mem::take(&mut self.pending);
            let _ = self.out.send(Update::Samples(batch));
        }
        self.last_flush = Instant::now();
    }

    fn maybe_flush(&mut self, now: Instant) {
        if now.duration_since(self.last_flush) >= self.flush_period {
            self.flush();
        }
    }

    /// Send a health report when one is due.
    pub fn maybe_health(&mut self, now: Instant) {
        if self
            .last_health
            .is_none_or(|t| now.duration_since(t) >= self.health_period)
        {
            self.last_health = Some(now);
            let _ = self.out.send(Update::Health(self.rig.health()));
        }
    }

    /// Process everything pending without blocking (used by tests and by `run`).
    pub fn step(&mut self, requests: &Receiver<Request>) -> bool {
        while let Ok(r) = requests.try_recv() {
            if !self.handle(r) {
                return false;
            }
        }
        match self.rig.run_for(0.0) {
            Ok(batch) => {
                for t in batch {
                    self.telemetry(t);
                }
            }
            Err(RigError::Disconnected) => self.gone = true,
            Err(e) => {
                let _ = self.out.send(Update::SendFailed(e.to_string()));
            }
        }
        self.poll_strike();
        self.flush();
        self.maybe_health(Instant::now());
        true
    }

    /// The worker thread's loop: serve requests, then let the rig run a few
    /// milliseconds and forward what it streamed. Waiting here is not a
    /// heartbeat (`collect_for`): the console's heartbeats come from its UI
    /// loop, so a hung UI trips the rig's watchdog.
    pub fn run(mut self, requests: Receiver<Request>) {
        let slice_s = 0.005;
        loop {
            loop {
                match requests.try_recv() {
                    Ok(r) => {
                        if !self.handle(r) {
                            return;
                        }
                    }
                    Err(TryRecvError::Empty) => break,
                    Err(TryRecvError::Disconnected) => {
                        self.handle(Request::Shutdown);
                        return;
                    }
                }
            }
            if self.gone {
                let _ = self
                    .out
                    .send(Update::RigGone("the rig's loop stopped".into()));
                // Keep serving requests so Shutdown still ends the thread.
                match requests.recv() {
                    Ok(Request::Shutdown) | Err(_) => return,
                    Ok(_) => continue,
                }
            }
            match self.rig.collect_for(slice_s) {
                Ok(batch) => {
                    for t in batch {
                        self.telemetry(t);
                    }
                }
                Err(RigError::Disconnected) => self.gone = true,
                Err(e) => {
                    let _ = self.out.send(Update::SendFailed(e.to_string()));
                    std::thread::sleep(Duration::from_secs_f64(slice_s));
                }
            }
            self.poll_strike();
            let now = Instant::now();
            self.maybe_flush(now);
            self.maybe_health(now);
        }
    }

    /// Run the worker on its own thread.
    pub fn spawn(
        self,
        requests: Receiver<Request>,
    ) -> std::io::Result<std::thread::JoinHandle<()>> {
        let farewell = Farewell(self.out.clone());
        std::thread::Builder::new()
            .name("rig-worker".into())
            .spawn(move || {
                let _farewell = farewell;
                self.run(requests)
            })
    }
}

/// Tells the console when the worker thread dies of a panic (the console
/// keeps running and says the rig is lost, rather than freezing silently).
struct Farewell(Sender<Update>);

impl Drop for Farewell {
    fn drop(&mut self) {
        if std::thread::panicking() {
            let _ = self.0.send(Update::RigGone(
                "the rig worker stopped on an internal error".into(),
            ));
        }
    }
}

impl super::calibrate::CalibSink for crossbeam_channel::Sender<Update> {
    fn report(&self, update: super::calibrate::CalibUpdate) {
        let _ = self.send(Update::Calibration(update));
    }
}
