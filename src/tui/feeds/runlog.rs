//! The console session's run log (`logs/<date>-console-<id>/`): the encoder
//! samples at 100 Hz in the columns the `encoders` plot reads, and the rig's
//! events in the manifest's `extra.events` (`{"trip": ..}`, `{"ball": ..}`,
//! and `{"refused": reason, "t_s": ..}` stamped with the newest sample's
//! time), which `ballstriker tui --replay` plays back. It is a telemetry tap
//! on the rig worker, so it records whatever the screen is doing.

use super::rig::TelemetryTap;
use crate::export::{ExportError, ManifestInfo, RunLog, RunStatus};
use crate::rig::{Sample, Telemetry};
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

    fn row(s: &Sample) -> [f64; 12] {
        [
            s.t_s,
            s.position_rad[0],
            s.position_rad[1],
            s.velocity_est_rad_s[0],
            s.velocity_est_rad_s[1],
            s.reference_rad[0],
            s.reference_rad[1],
            s.torque_nm[0],
            s.torque_nm[1],
            s.voltage_v[0],
            s.voltage_v[1],
            f64::from(u8::from(s.armed)),
        ]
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
                if let Err(e) = log.row(&Self::row(s)) {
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

    fn finish(&mut self, reason: &str) {
        if let Some(mut log) = self.log.take() {
            log.set_extra("events", Value::Array(std::mem::take(&mut self.events)));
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
