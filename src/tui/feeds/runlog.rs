//! The console session's run log (`logs/<date>-console-<id>/`): the encoder
//! samples at 100 Hz in the columns the `encoders` plot reads, and the rig's
//! events in the manifest's `extra.events` (`{"trip": ..}`, `{"ball": ..}`,
//! and `{"refused": reason, "t_s": ..}` stamped with the newest sample's
//! time), which `ballstriker tui --replay` plays back; and, once the session
//! strikes, every frame its strikes' sequences took (`frames.csv`, as
//! `strike` writes it). It is a telemetry tap on the rig worker, so it
//! records whatever the screen is doing.

use super::rig::TelemetryTap;
use crate::export::frames::{FrameLog, FRAMES_FILE};
use crate::export::{ExportError, ManifestInfo, RunLog, RunStatus};
use crate::rig::{Sample, Telemetry};
use crate::strike::sequence::Observation;
use serde_json::{json, Value};
use std::path::{Path, PathBuf};

/// Which run a console session is: its log's id and start time (RFC 3339).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RunRef {
    pub id: String,
    pub start: String,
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

    fn finish(&mut self, reason: &str) {
        if let Some(mut log) = self.log.take() {
            log.set_extra("events", Value::Array(std::mem::take(&mut self.events)));
            if self.frames.is_some() {
                log.set_extra("frames", FrameLog::describe(FRAMES_FILE));
            }
            if let Some(e) = &self.frames_error {
                log.set_extra("frames_error", json!(e));
            }
            log.set_result(json!({"samples_seen": self.seen, "ended": reason}));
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
