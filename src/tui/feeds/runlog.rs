//! The console session's run log (`logs/<date>-console-<id>/`): the encoder
//! samples at 100 Hz in the columns the `encoders` plot reads, and the rig's
//! events in the manifest's `extra.events` (`{"trip": ..}`, `{"ball": ..}`,
//! and `{"refused": reason, "t_s": ..}` stamped with the newest sample's
//! time), which `ballstriker tui --replay` plays back; and, once the session
//! strikes, every frame its strikes' sequences took (`frames.csv`, as
//! `strike` writes it). It is a telemetry tap on the rig worker, so it
//! records whatever the screen is doing; what the panes conclude comes to
//! it as [`SessionRecord`]s: each strike as it joins the Strike pane's
//! history (`strikes.csv`) and each friction sweep that ends (`sweep-N.csv`,
//! its fit in the manifest's `extra.sweeps`, with its end time and the fit
//! as the pane showed it), as `export::session` lays them out for `export
//! --plot strikes | friction`; and every change of what the Strike pane
//! shows of a strike (`strike-steps.jsonl`), which a replay shows again.

use super::rig::TelemetryTap;
use super::sweep::SweepPhase;
use crate::export::frames::{FrameLog, FRAMES_FILE};
use crate::export::session::{
    self, StrikeStep, StrikeStepLog, TableLog, STRIKES_FILE, STRIKE_COLUMNS, STRIKE_STEPS_FILE,
    SWEEPS_KEY,
};
use crate::export::{ExportError, ManifestInfo, RunLog, RunStatus};
use crate::ident::record::SWEEP_COLUMNS;
use crate::rig::{AxisId, Sample, Telemetry};
use crate::strike::sequence::{Observation, StrikeRecord};
use serde_json::{json, Value};
use std::path::{Path, PathBuf};

/// Which run a console session is: its log's id and start time (RFC 3339).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RunRef {
    pub id: String,
    pub start: String,
}

/// What the console's panes add to the session's log beyond the rig's
/// telemetry.
#[derive(Debug, Clone, PartialEq)]
pub enum SessionRecord {
    /// A strike as it joins the Strike pane's history (scored with its
    /// typed landing, when the rig could not see it).
    Strike(Box<StrikeRecord>),
    /// A friction sweep that ended, as the Friction pane holds it.
    Sweep(Box<SweepRecord>),
    /// A change of what the Strike pane shows of a strike (its time not
    /// finite: the newest sample's), into `strike-steps.jsonl`.
    StrikeStep(Box<StrikeStep>),
}

/// One friction sweep as the session records it.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepRecord {
    pub axis: AxisId,
    pub phase: SweepPhase,
    /// Its points, as rows of `ident::record::SWEEP_COLUMNS`.
    pub rows: Vec<[f64; 9]>,
    /// Its fit as the `friction` plot reads it (empty without one).
    pub result: Value,
    /// Its fit as the pane shows it (`FrictionFit::to_json`; null without
    /// one), for a replay.
    pub fit: Value,
}

/// The CSV columns (the format replay reads back).
pub const COLUMNS: [&str; 12] = crate::export::replay::CONSOLE_COLUMNS;

/// Keep one sample in this many (1 kHz → 100 Hz).
pub const DECIMATION: u64 = 10;
const MAX_EVENTS: usize = 2000;

pub struct ConsoleLog {
    log: Option<RunLog>,
    /// The session's strikes' camera frames (`frames.csv`, created with
    /// the first strike's first frame).
    frames: Option<FrameLog>,
    frames_error: Option<String>,
    seen: u64,
    /// Rig time of the newest sample (refusals carry no time of their own).
    last_t_s: f64,
    events: Vec<Value>,
    error: Option<String>,
    /// The session's strikes (`strikes.csv`, created with the first).
    strikes: Option<TableLog>,
    strikes_error: Option<String>,
    /// The sweeps recorded, as the manifest lists them.
    sweeps: Vec<Value>,
    sweeps_error: Option<String>,
    /// What the Strike pane showed (`strike-steps.jsonl`, created with the
    /// first step).
    steps: Option<StrikeStepLog>,
    steps_error: Option<String>,
}

impl ConsoleLog {
    pub fn create(logs_dir: &Path, info: ManifestInfo) -> Result<Self, ExportError> {
        let log = RunLog::create(logs_dir, "console", &COLUMNS, info)?;
        Ok(Self {
            log: Some(log),
            frames: None,
            frames_error: None,
            seen: 0,
            last_t_s: 0.0,
            events: Vec::new(),
            error: None,
            strikes: None,
            strikes_error: None,
            sweeps: Vec::new(),
            sweeps_error: None,
            steps: None,
            steps_error: None,
        })
    }

    /// The session's run: its id and start time.
    pub fn run(&self) -> Option<RunRef> {
        self.log.as_ref().map(|l| RunRef {
            id: l.manifest().id.clone(),
            start: l.manifest().start.clone(),
        })
    }

    pub fn dir(&self) -> Option<PathBuf> {
        self.log.as_ref().map(|l| l.dir().to_path_buf())
    }

    /// A strike joins the history: its row in `strikes.csv`.
    fn strike(&mut self, r: &StrikeRecord) {
        let Some(log) = &mut self.log else { return };
        if self.strikes_error.is_some() {
            return;
        }
        if self.strikes.is_none() {
            match TableLog::create(log.dir(), STRIKES_FILE, &STRIKE_COLUMNS) {
                Ok(t) => self.strikes = Some(t),
                Err(e) => {
                    self.strikes_error = Some(e.to_string());
                    return;
                }
            }
        }
        let Some(t) = &mut self.strikes else { return };
        let n = t.rows() as usize;
        if let Err(e) = t.rows_batch(&[session::strike_row(n, r)]) {
            // Stop recording strikes, not the session; said at the end.
            self.strikes_error = Some(e.to_string());
            self.strikes = None;
            return;
        }
        log.set_extra("strikes", session::describe_strikes(t.rows()));
        // A session killed later still says what it struck.
        let _ = log.update_manifest();
    }

    /// A change on the Strike pane: a line of `strike-steps.jsonl`.
    fn strike_step(&mut self, step: &StrikeStep) {
        let Some(log) = &mut self.log else { return };
        if self.steps_error.is_some() {
            return;
        }
        if self.steps.is_none() {
            match StrikeStepLog::create(log.dir()) {
                Ok(t) => self.steps = Some(t),
                Err(e) => {
                    self.steps_error = Some(e.to_string());
                    return;
                }
            }
        }
        let Some(t) = &mut self.steps else { return };
        let mut step = step.clone();
        if !step.t_s.is_finite() {
            step.t_s = self.last_t_s;
        }
        if let Err(e) = t.step(&step) {
            self.steps_error = Some(e.to_string());
            self.steps = None;
            return;
        }
        log.set_extra(
            "strike_steps",
            json!({ "file": STRIKE_STEPS_FILE, "count": t.steps() }),
        );
        if step.joined {
            let _ = log.update_manifest();
        }
    }

    /// A sweep ended: its points in `sweep-N.csv`, its fit in the manifest.
    fn sweep(&mut self, s: &SweepRecord) {
        let Some(log) = &mut self.log else { return };
        if s.rows.is_empty() {
            return;
        }
        let file = session::sweep_file(self.sweeps.len() + 1);
        let written = TableLog::create(log.dir(), &file, &SWEEP_COLUMNS)
            .and_then(|mut t| t.rows_batch(&s.rows));
        if let Err(e) = written {
            self.sweeps_error = Some(e.to_string());
            return;
        }
        let ended = match s.phase {
            SweepPhase::Done => "done",
            SweepPhase::Cancelled => "cancelled",
            SweepPhase::Failed => "failed",
            SweepPhase::Running => "running",
        };
        let mut entry =
            session::describe_sweep(&file, s.axis.name(), ended, s.rows.len(), s.result.clone());
        entry[session::SWEEP_ENDED_T_KEY] = json!(self.last_t_s);
        if s.fit.is_object() {
            entry[session::SWEEP_FIT_KEY] = s.fit.clone();
        }
        self.sweeps.push(entry);
        log.set_extra(SWEEPS_KEY, Value::Array(self.sweeps.clone()));
        let _ = log.update_manifest();
    }
}

impl TelemetryTap for ConsoleLog {
    fn samples(&mut self, samples: &[Sample]) {
        let Some(log) = &mut self.log else { return };
        if let Some(last) = samples.last() {
            self.last_t_s = last.t_s;
        }
        for s in samples {
            if self.seen.is_multiple_of(DECIMATION) {
                if let Err(e) = log.row(&crate::export::telemetry::sample_row(s)) {
                    // Stop logging rather than fail the console; say why at the end.
                    self.error = Some(e.to_string());
                    self.log = None;
                    return;
                }
            }
            self.seen += 1;
        }
    }

    fn event(&mut self, t: &Telemetry) {
        if self.events.len() >= MAX_EVENTS {
            return;
        }
        let v = match t {
            Telemetry::Trip(trip) => json!({"trip": trip}),
            Telemetry::Ball(b) => json!({"ball": b}),
            Telemetry::Refused { reason } => {
                json!({"refused": reason.to_string(), "t_s": self.last_t_s})
            }
            _ => return,
        };
        self.events.push(v);
    }

    fn frames(&mut self, camera: u8, frames: &[Observation]) {
        if frames.is_empty() || self.frames_error.is_some() {
            return;
        }
        let Some(log) = &self.log else { return };
        if self.frames.is_none() {
            match FrameLog::create(log.dir(), FRAMES_FILE) {
                Ok(f) => self.frames = Some(f),
                Err(e) => {
                    self.frames_error = Some(e.to_string());
                    return;
                }
            }
        }
        if let Some(f) = &mut self.frames {
            if let Err(e) = f.frames(camera, frames) {
                // Stop recording frames, not the session; said at the end.
                self.frames_error = Some(e.to_string());
                self.frames = None;
            }
        }
    }

    fn record(&mut self, r: &SessionRecord) {
        match r {
            SessionRecord::Strike(rec) => self.strike(rec),
            SessionRecord::Sweep(s) => self.sweep(s),
            SessionRecord::StrikeStep(s) => self.strike_step(s),
        }
    }

    fn finish(&mut self, reason: &str) {
        if let Some(mut log) = self.log.take() {
            log.set_extra("events", Value::Array(std::mem::take(&mut self.events)));
            if self.frames.is_some() {
                log.set_extra("frames", FrameLog::describe(FRAMES_FILE));
            }
            if let Some(e) = &self.frames_error {
                log.set_extra("frames_error", json!(e));
            }
            for (key, e) in [
                ("strikes_error", &self.strikes_error),
                ("sweeps_error", &self.sweeps_error),
                ("strike_steps_error", &self.steps_error),
            ] {
                if let Some(e) = e {
                    log.set_extra(key, json!(e));
                }
            }
            let strikes = self.strikes.as_ref().map_or(0, |t| t.rows());
            log.set_result(json!({
                "samples_seen": self.seen,
                "ended": reason,
                "strikes": strikes,
                "sweeps": self.sweeps.len(),
            }));
            let status = match (&self.error, crate::signals::pending()) {
                (Some(e), _) => RunStatus::Failed { reason: e.clone() },
                (None, Some(sig)) => RunStatus::Interrupted {
                    reason: format!(
                        "{}: the console e-stopped the rig and quit",
                        crate::signals::name(sig)
                    ),
                },
                (None, None) => RunStatus::Completed,
            };
            let _ = log.finish(status);
        }
    }
}
