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
    /// Run a calibration step with the rig lent to it (on this thread).
    Job(super::steps::RigJob),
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
    /// A checklist step's progress or result.
    Step(super::steps::StepUpdate),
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
    /// A calibration step waiting to be lent the rig.
    job: Option<super::steps::RigJob>,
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
            job: None,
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
            Request::Job(job) => {
                let busy = if self.strike.is_some() || self.sweep.is_some() {
                    Some("a strike or a sweep is running")
                } else if self.job.is_some() {
                    Some("a calibration step is running")
                } else if self.replay.is_some() {
                    Some("a replay has no rig to run it on")
                } else {
                    None
                };
                match busy {
                    Some(why) => {
                        if let Some(f) = job.take() {
                            f(Err(why.to_string()));
                        }
                    }
                    None => self.job = Some(job),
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
        if !self.run_job(requests) {
            return false;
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
            if !self.run_job(&requests) {
                return;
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

    /// Run the waiting calibration step, if any, with the rig lent to it:
    /// the requests that come meanwhile are served by the lent rig (the
    /// stopping ones go through, the others wait or are refused). False
    /// when the console closed meanwhile.
    fn run_job(&mut self, requests: &Receiver<Request>) -> bool {
        let Some(job) = self.job.take() else {
            return true;
        };
        let Some(work) = job.take() else {
            return true;
        };
        self.flush();
        let mut lent = JobRig {
            rig: self.rig.as_mut(),
            taps: &mut self.taps,
            out: &self.out,
            requests,
            cancel: &job.cancel,
            pending: Vec::new(),
            last_flush: Instant::now(),
            last_health: Instant::now(),
            deferred: Vec::new(),
            closing: false,
            gone: false,
        };
        work(Ok(&mut lent));
        let JobRig {
            pending,
            deferred,
            closing,
            gone,
            ..
        } = lent;
        self.pending.extend(pending);
        self.gone |= gone;
        self.flush();
        for r in deferred {
            if !self.handle(r) {
                return false;
            }
        }
        if closing {
            self.handle(Request::Shutdown);
            return false;
        }
        true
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

/// The console's rig lent to a calibration step on the worker's thread:
/// what the rig streams still reaches the taps (the run log) and the
/// console, and the requests that come meanwhile are served between the
/// step's grants of rig time: the e-stop, disarm, re-arm and heartbeats go
/// to the rig; a new sweep, strike or step is refused; the rest wait for
/// the step's end. Once the step is cancelled (the e-stop) the lent rig
/// takes only stopping commands, so the step cannot clear the latch.
struct JobRig<'a> {
    rig: &'a mut dyn Rig,
    taps: &'a mut Vec<Box<dyn TelemetryTap>>,
    out: &'a Sender<Update>,
    requests: &'a Receiver<Request>,
    cancel: &'a super::steps::CalibCancel,
    pending: Vec<Sample>,
    last_flush: Instant,
    last_health: Instant,
    deferred: Vec<Request>,
    closing: bool,
    gone: bool,
}

impl JobRig<'_> {
    fn stopped(&self) -> bool {
        self.closing || self.cancel.is_cancelled()
    }

    fn serve(&mut self) {
        while let Ok(r) = self.requests.try_recv() {
            match r {
                Request::Rig(c) => {
                    let stopping = matches!(c, Command::EStop | Command::Disarm);
                    if stopping {
                        // The step ends: nothing it sends after this moves the rig.
                        self.cancel.cancel();
                    }
                    if stopping || matches!(c, Command::Heartbeat | Command::Rearm) {
                        if let Err(e) = self.rig.send(c.clone()) {
                            let _ = self.out.send(Update::SendFailed(format!("{c:?}: {e}")));
                        }
                    } else {
                        let _ = self.out.send(Update::SendFailed(format!(
                            "{c:?}: not sent, a calibration step is running (Esc on Calibrate cancels it)"
                        )));
                    }
                }
                Request::StartSweep(_) => {
                    let _ = self.out.send(Update::Sweep(SweepStatus::failed(
                        "a calibration step is running",
                    )));
                }
                Request::StartStrike(_) => {
                    let _ = self.out.send(Update::StrikeRefused(
                        "a calibration step is running".into(),
                    ));
                }
                Request::Job(j) => {
                    if let Some(f) = j.take() {
                        f(Err("a calibration step is running".into()));
                    }
                }
                Request::Shutdown => {
                    self.closing = true;
                    self.cancel.cancel();
                    let _ = self.rig.send(Command::Disarm);
                }
                Request::CancelSweep | Request::CancelStrike => {}
                other => self.deferred.push(other),
            }
        }
    }

    fn observe(&mut self, batch: &[Telemetry]) {
        for t in batch {
            for tap in self.taps.iter_mut() {
                if let Telemetry::Samples(s) = t {
                    tap.samples(s);
                } else {
                    tap.event(t);
                }
            }
            match t {
                Telemetry::Samples(s) => self.pending.extend_from_slice(s),
                Telemetry::Trip(trip) => {
                    self.flush();
                    let _ = self.out.send(Update::Trip(*trip));
                }
                Telemetry::Ball(b) => {
                    self.flush();
                    let _ = self.out.send(Update::Ball(*b));
                }
                Telemetry::Refused { reason } => {
                    let _ = self.out.send(Update::Refused(reason.clone()));
                }
                Telemetry::Link(e) => {
                    let _ = self.out.send(Update::Link(e.clone()));
                }
                Telemetry::Reached { .. } => {}
            }
        }
        let now = Instant::now();
        if now.duration_since(self.last_flush) >= Duration::from_millis(40) {
            self.flush();
        }
        if now.duration_since(self.last_health) >= Duration::from_millis(250) {
            self.last_health = now;
            let _ = self.out.send(Update::Health(self.rig.health()));
        }
    }

    fn flush(&mut self) {
        if !self.pending.is_empty() {
            let _ = self
                .out
                .send(Update::Samples(std::mem::take(&mut self.pending)));
        }
        self.last_flush = Instant::now();
    }

    fn grant(&mut self, dt_s: f64, collect: bool) -> Result<Vec<Telemetry>, RigError> {
        self.serve();
        if self.closing {
            return Err(RigError::Other("the console is closing".into()));
        }
        let batch = if collect {
            self.rig.collect_for(dt_s)
        } else {
            self.rig.run_for(dt_s)
        };
        let batch = match batch {
            Ok(b) => b,
            Err(e) => {
                if matches!(e, RigError::Disconnected) {
                    self.gone = true;
                }
                return Err(e);
            }
        };
        self.observe(&batch);
        Ok(batch)
    }
}

impl Rig for JobRig<'_> {
    fn name(&self) -> String {
        self.rig.name()
    }
    fn is_realtime(&self) -> bool {
        self.rig.is_realtime()
    }
    fn send(&self, cmd: Command) -> Result<(), RigError> {
        let stopping = matches!(
            cmd,
            Command::EStop | Command::Disarm | Command::Heartbeat | Command::Idle { .. }
        );
        if self.stopped() && !stopping {
            return Err(RigError::Other("cancelled by e-stop".into()));
        }
        self.rig.send(cmd)
    }
    fn telemetry(&self) -> &Receiver<Telemetry> {
        self.rig.telemetry()
    }
    fn estop_switch(&self) -> Option<crate::rig::EStopSwitch> {
        self.rig.estop_switch()
    }
    fn run_for(&mut self, dt_s: f64) -> Result<Vec<Telemetry>, RigError> {
        self.grant(dt_s, false)
    }
    fn collect_for(&mut self, dt_s: f64) -> Result<Vec<Telemetry>, RigError> {
        self.grant(dt_s, true)
    }
    fn health(&self) -> Health {
        self.rig.health()
    }
    fn now_s(&self) -> f64 {
        self.rig.now_s()
    }
    fn host_clock(&self) -> crate::rig::HostClock {
        self.rig.host_clock()
    }
    fn command_lead_s(&self) -> f64 {
        self.rig.command_lead_s()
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tui::feeds::steps::{CalibCancel, RigJob};
    use std::sync::{Arc, Mutex};

    /// A rig that records what it is sent and streams a sample per grant.
    struct Recorder {
        sent: Arc<Mutex<Vec<Command>>>,
        rx: Receiver<Telemetry>,
        t_s: Mutex<f64>,
    }

    impl Rig for Recorder {
        fn name(&self) -> String {
            "recorder".into()
        }
        fn is_realtime(&self) -> bool {
            false
        }
        fn send(&self, cmd: Command) -> Result<(), RigError> {
            self.sent.lock().unwrap().push(cmd);
            Ok(())
        }
        fn telemetry(&self) -> &Receiver<Telemetry> {
            &self.rx
        }
        fn run_for(&mut self, dt_s: f64) -> Result<Vec<Telemetry>, RigError> {
            let mut t = self.t_s.lock().unwrap();
            *t += dt_s;
            Ok(vec![Telemetry::Samples(vec![Sample {
                t_s: *t,
                ..Default::default()
            }])])
        }
        fn health(&self) -> Health {
            Health {
                t_s: *self.t_s.lock().unwrap(),
                ..Default::default()
            }
        }
    }

    /// The operator's keys while a step has the rig: a set point is not
    /// sent (and says why), the e-stop goes through at once and cancels
    /// the step, and the step can then move nothing (no re-arm, no arm);
    /// the samples it streamed reach the console meanwhile.
    #[test]
    fn a_lent_rig_serves_the_estop_and_refuses_the_rest() {
        let sent = Arc::new(Mutex::new(Vec::new()));
        let (_tx, rx) = crossbeam_channel::unbounded();
        let rig = Recorder {
            sent: sent.clone(),
            rx,
            t_s: Mutex::new(0.0),
        };
        let (out_tx, out_rx) = crossbeam_channel::unbounded();
        let mut worker = RigWorker::new(
            Box::new(rig),
            out_tx,
            crate::tui::feeds::sweep::ident_factory(),
        );
        let (req_tx, req_rx) = crossbeam_channel::unbounded();
        let cancel = CalibCancel::default();
        let outcome = Arc::new(Mutex::new(None));
        let (o, keys, c) = (outcome.clone(), req_tx.clone(), cancel.clone());
        let job = RigJob::new(cancel.clone(), move |rig| {
            let rig = rig.unwrap();
            rig.send(Command::Arm).unwrap();
            let mut grants = 0;
            while !c.is_cancelled() && grants < 1000 {
                if grants == 5 {
                    // The operator's keys, mid-step.
                    keys.send(Request::Rig(Command::SetPoint {
                        axis: crate::rig::AxisId::Pan,
                        position_rad: 1.0,
                    }))
                    .unwrap();
                    keys.send(Request::Rig(Command::EStop)).unwrap();
                }
                rig.run_for(0.01).unwrap();
                grants += 1;
            }
            let after = (rig.send(Command::Rearm), rig.send(Command::Arm));
            *o.lock().unwrap() = Some((grants, after.0.is_err() && after.1.is_err()));
        });
        req_tx.send(Request::Job(job)).unwrap();
        assert!(worker.step(&req_rx));
        let (grants, refused) = outcome.lock().unwrap().take().expect("the job ran");
        assert_eq!(grants, 6, "the e-stop was served at the next grant");
        assert!(refused, "a cancelled step could still re-arm or arm");
        assert!(cancel.is_cancelled());
        let sent = sent.lock().unwrap().clone();
        assert!(sent.contains(&Command::EStop), "{sent:?}");
        assert!(
            !sent.iter().any(|c| matches!(c, Command::SetPoint { .. })),
            "{sent:?}"
        );
        assert!(!sent.contains(&Command::Rearm), "{sent:?}");
        let updates: Vec<Update> = out_rx.try_iter().collect();
        assert!(updates.iter().any(|u| matches!(u, Update::Samples(_))));
        assert!(updates.iter().any(
            |u| matches!(u, Update::SendFailed(t) if t.contains("a calibration step is running"))
        ));
        // A second job while none runs is lent the rig again; one refused
        // (a replay) is told why.
        let told = Arc::new(Mutex::new(None));
        let t = told.clone();
        worker.replay = None;
        worker.sweep = None;
        let job = RigJob::new(CalibCancel::default(), move |rig| {
            *t.lock().unwrap() = Some(rig.is_ok());
        });
        req_tx.send(Request::Job(job)).unwrap();
        assert!(worker.step(&req_rx));
        assert_eq!(*told.lock().unwrap(), Some(true));
    }
}
