//! Session replay in the console: a recorded console session (see
//! `runlog`) played back through the panes as if a rig were streaming it.
//!
//! `ReplayRig` stands in for the rig: each `run_for` hands the rig worker the
//! samples and recorded events that became due, and every command that would
//! drive hardware is refused ("replay is read-only"). `ReplayControl` is the
//! handle the keys use (pause, speed, seek); it shares the `Replay` with the
//! rig. After a seek the console asks the rig worker for the history at the
//! new position (`Request::ReplayRebuild`), so the rebuilt charts arrive on the
//! update channel after every sample streamed before the seek.

use crate::export::replay::{Replay, ReplayError};
use crate::rig::{Command, Health, Rig, RigError, Sample, Telemetry};
use crossbeam_channel::{unbounded, Receiver, Sender};
use std::path::Path;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

/// What the console says when asked to drive hardware during a replay.
pub const READ_ONLY: &str = "replay is read-only";

/// The most session time one `run_for` moves the wall clock on by (a stalled
/// worker thread resumes where it was rather than jumping ahead).
const MAX_WALL_STEP_S: f64 = 0.1;

/// What the status bar shows about playback.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayStatus {
    /// The run folder played.
    pub source: String,
    /// Seconds since the recording's first sample.
    pub position_s: f64,
    pub duration_s: f64,
    pub speed: f64,
    pub paused: bool,
    /// Every sample has been delivered.
    pub finished: bool,
}

impl ReplayStatus {
    /// `12.3/60.0 s ×2`.
    pub fn label(&self) -> String {
        format!(
            "{:.1}/{:.1} s ×{}",
            self.position_s, self.duration_s, self.speed
        )
    }
}

/// The shared playback: the keys' handle on the replay the rig plays.
#[derive(Debug, Clone)]
pub struct ReplayControl(Arc<Mutex<Replay>>);

/// The session time the panes are shown at: the playback's position, and
/// at the recording's end all that the session recorded (what its panes
/// concluded may come a few samples after the last one logged).
fn pane_t_s(r: &Replay) -> f64 {
    if r.position_s() >= r.end_s() {
        f64::INFINITY
    } else {
        r.position_s()
    }
}

impl ReplayControl {
    pub fn new(replay: Replay) -> Self {
        Self(Arc::new(Mutex::new(replay)))
    }

    /// Load a recorded session.
    pub fn load(dir: &Path) -> Result<Self, ReplayError> {
        Replay::load(dir).map(Self::new)
    }

    fn lock(&self) -> MutexGuard<'_, Replay> {
        // The replay's state stays consistent whatever a panicking holder did.
        self.0.lock().unwrap_or_else(|p| p.into_inner())
    }

    pub fn status(&self) -> ReplayStatus {
        let r = self.lock();
        ReplayStatus {
            source: r.source.clone(),
            position_s: r.position_s() - r.start_s(),
            duration_s: r.duration_s(),
            speed: r.speed(),
            paused: r.paused(),
            finished: r.finished(),
        }
    }

    /// What loading noticed (skipped events, a partial last line).
    pub fn notes(&self) -> Vec<String> {
        self.lock().notes.clone()
    }

    pub fn toggle_pause(&self) {
        self.lock().toggle_pause();
    }
    pub fn faster(&self) {
        self.lock().faster();
    }
    pub fn slower(&self) {
        self.lock().slower();
    }
    /// Move the playback position by `dt_s` of session time.
    pub fn seek_by(&self, dt_s: f64) {
        self.lock().seek_by(dt_s);
    }
    /// Back to the first sample.
    pub fn restart(&self) {
        let mut r = self.lock();
        let t0 = r.start_s();
        r.seek(t0);
    }

    /// The recorded samples in the `span_s` before the playback position.
    pub fn history(&self, span_s: f64) -> Vec<Sample> {
        self.lock().history(span_s).to_vec()
    }

    /// The recorded sweep at the playback's position (see
    /// [`Replay::sweep_at`]) and its length in points.
    pub fn sweep_now(&self) -> Option<(crate::export::session::RecordedSweep, bool, usize)> {
        let r = self.lock();
        let t = pane_t_s(&r);
        let (s, ended) = r.sweep_at(t)?;
        let total = r
            .sweeps
            .iter()
            .find(|x| x.axis == s.axis && x.points.first() == s.points.first())
            .map_or(s.points.len(), |x| x.points.len());
        Some((s, ended, total))
    }

    /// The recorded strikes that had ended by the playback's position.
    pub fn strikes_now(&self) -> Vec<crate::strike::sequence::StrikeRecord> {
        let r = self.lock();
        r.strikes_until(r.position_s())
    }

    /// The Strike pane as it was at the playback's position (see
    /// [`Replay::strikes_at`]), and the learned corrections it showed
    /// before the session's first strike (none without strike steps).
    pub fn strike_pane_now(
        &self,
    ) -> (
        crate::export::replay::StrikesAt,
        Option<crate::strike::run::Feedback>,
    ) {
        let r = self.lock();
        let first = r
            .strike_steps
            .as_ref()
            .and_then(|s| s.first())
            .map(|s| s.feedback);
        (r.strikes_at(pane_t_s(&r)), first)
    }

    /// The fit Friction ID showed at the playback's position (see
    /// [`Replay::fit_at`]).
    pub fn fit_now(&self) -> Option<serde_json::Value> {
        let r = self.lock();
        r.fit_at(pane_t_s(&r)).cloned()
    }

    /// The profile the session ran with, parsed from its manifest (None: the
    /// run kept no profile text); an error says why it cannot be used.
    pub fn session_profile(
        &self,
    ) -> Option<Result<crate::profile::LoadedProfile, crate::profile::ProfileError>> {
        let r = self.lock();
        if r.profile_text.trim().is_empty() {
            return None;
        }
        let source = if r.profile_source.is_empty() {
            format!("the session's profile ({})", r.source)
        } else {
            r.profile_source.clone()
        };
        Some(crate::profile::parse(&r.profile_text, &source))
    }

    /// Session time of the playback position.
    pub fn session_t_s(&self) -> f64 {
        self.lock().position_s()
    }

    /// Play `wall_dt_s` of wall time: the samples and events that became due.
    fn play(&self, wall_dt_s: f64) -> Vec<Telemetry> {
        let mut r = self.lock();
        let p = r.play(wall_dt_s);
        let mut out = Vec::with_capacity(1 + p.events.len());
        // Events go out among the samples at their times, so a trip shows
        // after the samples that led to it.
        let mut from = 0;
        for e in p.events {
            let upto = from + p.samples[from..].partition_point(|s| s.t_s <= e.t_s);
            if upto > from {
                out.push(Telemetry::Samples(p.samples[from..upto].to_vec()));
            }
            from = upto;
            out.push(e.telemetry.clone());
        }
        if from < p.samples.len() {
            out.push(Telemetry::Samples(p.samples[from..].to_vec()));
        }
        out
    }
}

/// How a `ReplayRig` keeps time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Pace {
    /// `run_for(dt)` waits `dt` of wall time and plays the wall time that
    /// really passed since the last call (the console).
    WallClock,
    /// Every `run_for` plays this much wall time, whatever `dt` is and
    /// without waiting (tests, benchmarks).
    Fixed(f64),
}

/// A rig that plays a recorded session back and drives nothing.
pub struct ReplayRig {
    control: ReplayControl,
    name: String,
    pace: Pace,
    last: Option<Instant>,
    /// Refusals of `send`, reported by the next `run_for`.
    tx: Sender<Telemetry>,
    rx: Receiver<Telemetry>,
    delivered: u64,
}

impl ReplayRig {
    pub fn new(control: ReplayControl, pace: Pace) -> Self {
        let (tx, rx) = unbounded();
        let name = format!("replay: {}", control.status().source);
        Self {
            control,
            name,
            pace,
            last: None,
            tx,
            rx,
            delivered: 0,
        }
    }

    pub fn control(&self) -> &ReplayControl {
        &self.control
    }
}

impl Rig for ReplayRig {
    fn name(&self) -> String {
        self.name.clone()
    }

    fn is_realtime(&self) -> bool {
        true
    }

    /// Disarming and heartbeats are harmless (the console sends them on
    /// quit); anything that would drive the rig is refused.
    fn send(&self, cmd: Command) -> Result<(), RigError> {
        match cmd {
            Command::Disarm | Command::Heartbeat => Ok(()),
            _ => {
                // The receiver lives in `self`, so this cannot fail.
                let _ = self.tx.send(Telemetry::Refused {
                    reason: crate::rig::RigRefusal::ReadOnlyReplay,
                });
                Ok(())
            }
        }
    }

    fn telemetry(&self) -> &Receiver<Telemetry> {
        &self.rx
    }

    fn run_for(&mut self, dt_s: f64) -> Result<Vec<Telemetry>, RigError> {
        let wall_s = match self.pace {
            Pace::Fixed(step) => step,
            Pace::WallClock => {
                if dt_s.is_finite() && dt_s > 0.0 {
                    std::thread::sleep(Duration::from_secs_f64(dt_s.min(1.0)));
                }
                let now = Instant::now();
                let passed = self
                    .last
                    .map_or(0.0, |t| now.duration_since(t).as_secs_f64());
                self.last = Some(now);
                passed.min(MAX_WALL_STEP_S)
            }
        };
        let mut out: Vec<Telemetry> = self.rx.try_iter().collect();
        let played = self.control.play(wall_s);
        for t in &played {
            if let Telemetry::Samples(s) = t {
                self.delivered += s.len() as u64;
            }
        }
        out.extend(played);
        Ok(out)
    }

    fn health(&self) -> Health {
        Health {
            t_s: self.control.session_t_s(),
            steps: self.delivered,
            ..Default::default()
        }
    }
}

/// What a replay says when asked for an action that would drive the rig.
pub fn refusal(action: &crate::tui::action::Action) -> &'static str {
    use crate::tui::action::Action;
    match action {
        Action::EStop => "no rig to e-stop",
        Action::Arm | Action::Disarm | Action::Rearm => "no rig to arm or disarm",
        Action::StartSweep => "no rig to sweep",
        Action::ApplyGains => "no servo loop to apply gains to",
        Action::Launch => "no launcher",
        _ => "the recording cannot be driven",
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::export::runlog::{ManifestInfo, RunLog, RunStatus};
    use crate::rig::{Trip, TripReason};

    fn session(dir: &Path) -> std::path::PathBuf {
        let cols = super::super::runlog::COLUMNS;
        let mut log = RunLog::create(dir, "console", &cols, ManifestInfo::default()).unwrap();
        for k in 0..201 {
            let mut row = [0.0; 12];
            row[0] = 5.0 + k as f64 * 0.01;
            row[1] = k as f64 * 0.001;
            log.row(&row).unwrap();
        }
        let trip = Trip {
            reason: TripReason::EStop,
            axis: None,
            t_s: 5.5,
            value: 0.0,
        };
        log.set_extra("events", serde_json::json!([{ "trip": trip }]));
        log.finish(RunStatus::Completed).unwrap()
    }

    #[test]
    fn plays_samples_and_events_in_order_and_refuses_commands() {
        let tmp = tempfile::tempdir().unwrap();
        let control = ReplayControl::load(&session(tmp.path())).unwrap();
        let mut rig = ReplayRig::new(control.clone(), Pace::Fixed(1.0));
        assert!(rig.name().starts_with("replay: "));
        rig.send(Command::Arm).unwrap();
        rig.send(Command::Disarm).unwrap();
        let out = rig.run_for(0.0).unwrap();
        assert_eq!(
            out[0],
            Telemetry::Refused {
                reason: crate::rig::RigRefusal::ReadOnlyReplay
            }
        );
        // Samples up to the trip, the trip, then the rest; one refusal only.
        assert!(matches!(&out[1], Telemetry::Samples(s) if s.last().unwrap().t_s <= 5.5));
        assert!(matches!(out[2], Telemetry::Trip(_)));
        assert!(matches!(&out[3], Telemetry::Samples(s) if s[0].t_s > 5.5));
        assert_eq!(out.len(), 4);
        assert!((rig.health().t_s - 6.0).abs() < 1e-9);
        assert_eq!(rig.health().steps, 101);
        let st = control.status();
        assert!((st.position_s - 1.0).abs() < 1e-9 && st.duration_s > 1.99);
        assert_eq!(st.label(), "1.0/2.0 s ×1");
        control.toggle_pause();
        assert!(rig.run_for(0.0).unwrap().is_empty());
        control.toggle_pause();
        control.restart();
        assert_eq!(control.status().position_s, 0.0);
        assert!(control.history(10.0).len() <= 1);
    }
}
