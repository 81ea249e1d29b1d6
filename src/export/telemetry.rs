//! A run's raw telemetry: the servo loop's samples from the run's first
//! period, in `telemetry.csv` beside the run's `data.csv`, one row per
//! `decimation` samples, each batch handed to the OS in one write as it
//! comes, so a killed run shows what the rig did up to the kill. The rate is
//! stated in the manifest (`extra.telemetry`, see [`TelemetryLog::describe`]),
//! which is written when the run starts. `export --plot telemetry` draws it.

use super::ExportError;
use crate::rig::{Sample, Telemetry};
use serde_json::{json, Value};
use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};

/// The file in a run's folder.
pub const TELEMETRY_FILE: &str = "telemetry.csv";

/// One servo sample as a CSV row's columns (the `encoders` plot's names, so
/// the same figure draws them): `telemetry.csv` and a console session's
/// `data.csv` both write these, through [`sample_row`].
pub const SAMPLE_COLUMNS: [&str; 12] = [
    "t_s",
    "pan_rad",
    "tilt_rad",
    "pan_vel_rad_s",
    "tilt_vel_rad_s",
    "pan_ref_rad",
    "tilt_ref_rad",
    "pan_torque_nm",
    "tilt_torque_nm",
    "pan_voltage_v",
    "tilt_voltage_v",
    "armed",
];

/// `telemetry.csv`'s columns.
pub const TELEMETRY_COLUMNS: [&str; 12] = SAMPLE_COLUMNS;

/// One servo sample in [`SAMPLE_COLUMNS`]' order (`armed` is 1 or 0).
pub fn sample_row(s: &Sample) -> [f64; 12] {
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

/// Writes a run's `telemetry.csv`.
#[derive(Debug)]
pub struct TelemetryLog {
    path: PathBuf,
    file: File,
    decimation: u64,
    seen: u64,
    rows: u64,
    line: String,
}

impl TelemetryLog {
    /// Create `run_dir/file` (a new file; [`TELEMETRY_FILE`] is the one
    /// `export --plot telemetry` draws) with its header; keep one sample in
    /// `decimation` (1: every sample).
    pub fn create(run_dir: &Path, file: &str, decimation: u64) -> Result<Self, ExportError> {
        let path = run_dir.join(file);
        let file = super::create_csv(&path, &TELEMETRY_COLUMNS)?;
        Ok(Self {
            path,
            file,
            decimation: decimation.max(1),
            seen: 0,
            rows: 0,
            line: String::new(),
        })
    }

    /// What the manifest says about a file: its name, the rate of its rows
    /// for a loop at `servo_rate_hz`, and the decimation.
    pub fn describe(file: &str, servo_rate_hz: f64, decimation: u64) -> Value {
        let d = decimation.max(1);
        json!({
            "file": file,
            "columns": TELEMETRY_COLUMNS,
            "servo_rate_hz": servo_rate_hz,
            "decimation": d,
            "rate_hz": servo_rate_hz / d as f64,
        })
    }

    /// Rows written so far.
    pub fn rows(&self) -> u64 {
        self.rows
    }

    /// Record a batch of samples (one write to the OS).
    pub fn samples(&mut self, samples: &[Sample]) -> Result<(), ExportError> {
        use std::fmt::Write as _;
        self.line.clear();
        for s in samples {
            if self.seen.is_multiple_of(self.decimation) {
                let row = sample_row(s);
                for (i, v) in row.iter().enumerate() {
                    if i > 0 {
                        self.line.push(',');
                    }
                    let _ = write!(self.line, "{v:?}");
                }
                self.line.push('\n');
                self.rows += 1;
            }
            self.seen += 1;
        }
        if self.line.is_empty() {
            return Ok(());
        }
        self.file
            .write_all(self.line.as_bytes())
            .map_err(|e| ExportError::io(&self.path, e))
    }

    /// Record a telemetry message (samples; events are in the run's own data).
    pub fn telemetry(&mut self, t: &Telemetry) -> Result<(), ExportError> {
        match t {
            Telemetry::Samples(s) => self.samples(s),
            _ => Ok(()),
        }
    }
}
