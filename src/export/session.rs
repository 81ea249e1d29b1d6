//! What a console session's folder holds beside its `data.csv` (the encoder
//! samples): its strikes, in `strikes.csv` (the columns a `strike` run's
//! `data.csv` has), and each friction sweep it finished, in `sweep-N.csv`
//! (the columns an `ident friction` run's `data.csv` has) with its fit in
//! the manifest's `extra.sweeps`. The console's run log writes them with
//! [`TableLog`]; `export --plot strikes | friction` reads them back
//! ([`plot_data`]), so a console session plots as the CLI's runs do.
//! What the Strike pane showed of each strike as it went (its state, plan,
//! outcome or abort, the learned corrections) is kept step by step in
//! [`STRIKE_STEPS_FILE`], one JSON object a line ([`StrikeStep`]), which a
//! replay reads back ([`strike_steps`]) to show the pane as it was.

use super::runlog::RunData;
use super::ExportError;
use crate::strike::sequence::{AbortReason, StrikeRecord, StrikeState};
use crate::strike::{Corrections, SwingPlan, TiltChoice};
use serde::{Deserialize, Serialize};
use serde_json::{json, Value};
use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};

/// The run kind of a console session (`RunLog::create`).
pub const CONSOLE_KIND: &str = "console";

/// A console session's strikes.
pub const STRIKES_FILE: &str = "strikes.csv";

/// The manifest's `extra` key listing the session's sweeps.
pub const SWEEPS_KEY: &str = "sweeps";

/// The columns of a strike's row: a `strike` or `sim strike` run's
/// `data.csv` and a console session's [`STRIKES_FILE`].
pub const STRIKE_COLUMNS: [&str; 15] = [
    "strike",
    "hit",
    "landing_m",
    "error_m",
    "lateral_error_m",
    "timing_error_ms",
    "v0_est_mps",
    "contact_height_m",
    "pan_speed_rad_s",
    "tilt_rad",
    "plan_latency_ms",
    "correction_range_m",
    "target_m",
    "done_t_s",
    "met_square",
];

/// Strike number `i` (from 0) as a row of [`STRIKE_COLUMNS`]; what was not
/// measured is NaN.
pub fn strike_row(i: usize, r: &StrikeRecord) -> [f64; 15] {
    let o = |v: Option<f64>| v.unwrap_or(f64::NAN);
    [
        i as f64,
        if r.hit { 1.0 } else { 0.0 },
        o(r.landing_m),
        o(r.error_m),
        o(r.lateral_error_m),
        o(r.timing_error_s().map(|t| t * 1e3)),
        o(r.v0_est_mps),
        o(r.contact.map(|c| c.height_m)),
        o(r.pan_speed_rad_s),
        r.tilt_rad,
        o(r.plan_latency_ms),
        r.corrections.range_m,
        r.target_m,
        o(r.states.last().map(|(_, t)| *t)),
        o(r.plan.map(|p| if p.met_square { 1.0 } else { 0.0 })),
    ]
}

/// A session's strikes read back from its [`STRIKES_FILE`] (none without
/// one), each with the rig time it ended (`done_t_s`): the records as far
/// as the file keeps them (the columns above; the rest empty), for a
/// replay's Strike pane.
pub fn strike_records(dir: &Path) -> Result<Vec<(f64, StrikeRecord)>, ExportError> {
    let path = dir.join(STRIKES_FILE);
    if !path.is_file() {
        return Ok(Vec::new());
    }
    let csv = super::runlog::read_csv(&path)?;
    let col = |name: &str| -> Result<&Vec<f64>, ExportError> {
        csv.columns
            .iter()
            .position(|c| c == name)
            .map(|i| &csv.values[i])
            .ok_or_else(|| ExportError::MissingColumn {
                kind: "strikes".into(),
                column: name.into(),
                available: csv.columns.join(", "),
            })
    };
    let opt = |v: f64| v.is_finite().then_some(v);
    let done = col("done_t_s")?;
    let (hit, landing, err, lat) = (
        col("hit")?,
        col("landing_m")?,
        col("error_m")?,
        col("lateral_error_m")?,
    );
    let (v0e, pan, tilt, lat_ms, corr, target) = (
        col("v0_est_mps")?,
        col("pan_speed_rad_s")?,
        col("tilt_rad")?,
        col("plan_latency_ms")?,
        col("correction_range_m")?,
        col("target_m")?,
    );
    Ok((0..done.len())
        .map(|k| {
            let rec = StrikeRecord {
                target_m: target[k],
                hit: hit[k] != 0.0,
                landing_m: opt(landing[k]),
                error_m: opt(err[k]),
                lateral_error_m: opt(lat[k]),
                predicted_strike_time_s: None,
                planned_contact_height_m: None,
                contact: None,
                contact_time_s: None,
                observed_ball_time_s: None,
                v0_est_mps: opt(v0e[k]),
                fit_residual_rms_m: None,
                fit_points: None,
                tilt_rad: tilt[k],
                pan_speed_rad_s: opt(pan[k]),
                plan: None,
                plan_latency_ms: opt(lat_ms[k]),
                abort_reason: None,
                aborted_in: None,
                corrections: crate::strike::planner::Corrections {
                    range_m: corr[k],
                    ..Default::default()
                },
                measured_offset_m: None,
                estimated_offset_m: None,
                estimated_offset_sigma_m: None,
                beyond_speed_fit_mps: None,
                rest_moved_rad: None,
                detections: 0,
                detections_second: 0,
                states: Vec::new(),
                host_stalls: Vec::new(),
            };
            (done[k], rec)
        })
        .collect())
}

/// What the Strike pane showed of the session's strikes, a [`StrikeStep`]
/// a line.
pub const STRIKE_STEPS_FILE: &str = "strike-steps.jsonl";

/// One change of what the Strike pane shows of a strike: the strike's state
/// and everything the pane draws from it, from rig time `t_s` on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StrikeStep {
    /// Rig time from which the pane showed this (the state's entry, or the
    /// newest sample's time for a landing typed by hand), s.
    pub t_s: f64,
    pub state: StrikeState,
    /// The strike's sequence had ended.
    pub finished: bool,
    /// It used both simulated cameras.
    pub two_cameras: bool,
    /// The face angle chosen for it.
    pub choice: TiltChoice,
    pub plan: Option<SwingPlan>,
    /// The strike's record as the pane had it then.
    #[serde(with = "RecordDef")]
    pub record: StrikeRecord,
    /// It waited for a landing measured by hand.
    pub awaiting_landing: bool,
    /// With this step the strike joined the pane's history.
    pub joined: bool,
    /// The learned corrections the pane showed after it.
    pub feedback: crate::strike::run::Feedback,
}

/// [`StrikeRecord`] as a strike step keeps it: every field, as it is (the
/// abort reason with its kind and detail, the states as `[state, t_s]`).
#[derive(Serialize, Deserialize)]
#[serde(remote = "StrikeRecord")]
struct RecordDef {
    target_m: f64,
    hit: bool,
    landing_m: Option<f64>,
    error_m: Option<f64>,
    lateral_error_m: Option<f64>,
    predicted_strike_time_s: Option<f64>,
    planned_contact_height_m: Option<f64>,
    contact: Option<crate::strike::contact::ObservedContact>,
    contact_time_s: Option<f64>,
    /// Sessions recorded before it was kept have none.
    #[serde(default)]
    observed_ball_time_s: Option<f64>,
    v0_est_mps: Option<f64>,
    #[serde(default)]
    fit_residual_rms_m: Option<f64>,
    #[serde(default)]
    fit_points: Option<usize>,
    tilt_rad: f64,
    pan_speed_rad_s: Option<f64>,
    plan: Option<SwingPlan>,
    plan_latency_ms: Option<f64>,
    abort_reason: Option<AbortReason>,
    aborted_in: Option<StrikeState>,
    corrections: Corrections,
    measured_offset_m: Option<f64>,
    estimated_offset_m: Option<f64>,
    estimated_offset_sigma_m: Option<f64>,
    beyond_speed_fit_mps: Option<f64>,
    rest_moved_rad: Option<f64>,
    detections: usize,
    detections_second: usize,
    states: Vec<(StrikeState, f64)>,
    /// Absent from sessions written before strikes noted host stalls.
    #[serde(default)]
    host_stalls: Vec<crate::strike::sequence::SeenStall>,
}

/// The session's [`STRIKE_STEPS_FILE`], a step a line, each handed to the
/// OS in one write as it comes (a session killed mid-way keeps its steps).
#[derive(Debug)]
pub struct StrikeStepLog {
    path: PathBuf,
    file: File,
    steps: u64,
}

impl StrikeStepLog {
    /// Create `run_dir/`[`STRIKE_STEPS_FILE`] (a new file: an existing one
    /// is refused).
    pub fn create(run_dir: &Path) -> Result<Self, ExportError> {
        let path = run_dir.join(STRIKE_STEPS_FILE);
        let file = File::options()
            .write(true)
            .create_new(true)
            .open(&path)
            .map_err(|e| ExportError::io(&path, e))?;
        Ok(Self {
            path,
            file,
            steps: 0,
        })
    }

    /// Steps written so far.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// Append one step as a line.
    pub fn step(&mut self, step: &StrikeStep) -> Result<(), ExportError> {
        let mut line = serde_json::to_string(step).map_err(|e| ExportError::Csv {
            file: self.path.clone(),
            line: self.steps + 1,
            message: e.to_string(),
        })?;
        line.push('\n');
        self.file
            .write_all(line.as_bytes())
            .map_err(|e| ExportError::io(&self.path, e))?;
        self.steps += 1;
        Ok(())
    }
}

/// A session's strike steps as read back, and the notes on lines skipped.
#[derive(Debug, Clone, PartialEq)]
pub struct StrikeSteps {
    pub steps: Vec<StrikeStep>,
    pub skipped: Vec<String>,
}

/// A session's strike steps read back from its [`STRIKE_STEPS_FILE`], in
/// time order (`None` without one: an older session, replayed from its
/// `strikes.csv`), and what was skipped: a line that is not a step (e.g. a
/// session killed while writing its last) is left out with a note naming
/// the file and line.
pub fn strike_steps(dir: &Path) -> Result<Option<StrikeSteps>, ExportError> {
    let path = dir.join(STRIKE_STEPS_FILE);
    let bytes = match crate::inputs::read_input_bytes(&path, super::runlog::MAX_RUN_FILE_BYTES) {
        Ok(b) => b,
        Err(crate::inputs::PathError::NotFound { .. }) => return Ok(None),
        Err(e) => return Err(e.into()),
    };
    let text = String::from_utf8_lossy(&bytes);
    let mut steps = Vec::new();
    let mut skipped = Vec::new();
    for (i, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        match serde_json::from_str::<StrikeStep>(line) {
            Ok(s) if s.t_s.is_finite() => steps.push(s),
            Ok(s) => skipped.push(format!("line {}: t_s {} is not finite", i + 1, s.t_s)),
            Err(e) => skipped.push(format!("line {}: {e}", i + 1)),
        }
    }
    let mut notes = Vec::new();
    if !skipped.is_empty() {
        notes.push(format!(
            "{}: {} strike step(s) skipped: {}",
            path.display(),
            skipped.len(),
            skipped
                .iter()
                .take(3)
                .map(String::as_str)
                .collect::<Vec<_>>()
                .join("; ")
        ));
    }
    // Stable: steps of the same time keep their order.
    steps.sort_by(|a, b| a.t_s.total_cmp(&b.t_s));
    Ok(Some(StrikeSteps {
        steps,
        skipped: notes,
    }))
}

/// The file of the session's `n`th sweep (from 1).
pub fn sweep_file(n: usize) -> String {
    format!("sweep-{n}.csv")
}

/// One CSV table beside a run's `data.csv`: a new file with its header,
/// each row (or batch) handed to the OS in one write as it comes.
#[derive(Debug)]
pub struct TableLog {
    path: PathBuf,
    file: File,
    width: usize,
    rows: u64,
}

impl TableLog {
    /// Create `run_dir/file` (a new file: an existing one is refused).
    pub fn create(run_dir: &Path, file: &str, columns: &[&str]) -> Result<Self, ExportError> {
        let path = run_dir.join(file);
        let f = super::create_csv(&path, columns)?;
        Ok(Self {
            path,
            file: f,
            width: columns.len(),
            rows: 0,
        })
    }

    /// Rows written so far.
    pub fn rows(&self) -> u64 {
        self.rows
    }

    /// Append rows (one value per column each), in one write; a row of the
    /// wrong width writes none of them.
    pub fn rows_batch<R: AsRef<[f64]>>(&mut self, rows: &[R]) -> Result<(), ExportError> {
        use std::fmt::Write as _;
        if let Some(bad) = rows.iter().find(|r| r.as_ref().len() != self.width) {
            return Err(ExportError::RowWidth {
                expected: self.width,
                got: bad.as_ref().len(),
            });
        }
        let mut text = String::new();
        for r in rows {
            for (i, v) in r.as_ref().iter().enumerate() {
                if i > 0 {
                    text.push(',');
                }
                // The run log's form: shortest round-trip, NaN as `NaN`.
                let _ = write!(text, "{v:?}");
            }
            text.push('\n');
        }
        if text.is_empty() {
            return Ok(());
        }
        self.file
            .write_all(text.as_bytes())
            .map_err(|e| ExportError::io(&self.path, e))?;
        self.rows += rows.len() as u64;
        Ok(())
    }
}

/// What the manifest says about a session's strikes file.
pub fn describe_strikes(count: u64) -> Value {
    json!({ "file": STRIKES_FILE, "columns": STRIKE_COLUMNS, "count": count })
}

/// What the manifest's `extra.sweeps` says about one sweep: its file, axis,
/// how it ended (`done`, `cancelled`, `failed`), its points and the fit as
/// the `friction` plot reads it.
pub fn describe_sweep(file: &str, axis: &str, ended: &str, points: usize, result: Value) -> Value {
    json!({ "file": file, "axis": axis, "ended": ended, "points": points, "result": result })
}

/// The keys of a sweep's entry in `extra.sweeps` besides
/// [`describe_sweep`]'s: the rig time it ended, and its fit as the
/// Friction pane showed it (the console's own form, read back by the
/// console's replay).
pub const SWEEP_ENDED_T_KEY: &str = "ended_t_s";
pub const SWEEP_FIT_KEY: &str = "fit";

/// One of a session's sweeps read back for a replay: its axis, how it
/// ended, and its points (each with the rig time it was measured); when
/// recorded, the rig time it ended and its fit as the pane showed it.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordedSweep {
    pub axis: String,
    pub ended: String,
    pub points: Vec<crate::ident::sweep::SweepPoint>,
    pub ended_t_s: Option<f64>,
    pub fit: Option<Value>,
}

impl RecordedSweep {
    /// When it ended: as recorded, else at its last point.
    pub fn end_s(&self) -> Option<f64> {
        self.ended_t_s.or_else(|| self.points.last().map(|p| p.t_s))
    }
}

/// A session's sweeps, as its manifest lists them (`extra.sweeps`), each
/// read back from its `sweep-N.csv`.
pub fn recorded_sweeps(data: &RunData) -> Result<Vec<RecordedSweep>, ExportError> {
    use crate::ident::fit::{Flag, FrictionPoint};
    let Some(list) = data
        .manifest
        .extra
        .get(SWEEPS_KEY)
        .and_then(Value::as_array)
    else {
        return Ok(Vec::new());
    };
    let mut out = Vec::new();
    for entry in list {
        let text = |k: &str| {
            entry
                .get(k)
                .and_then(Value::as_str)
                .unwrap_or("")
                .to_string()
        };
        let file = text("file");
        if file.is_empty() {
            continue;
        }
        let csv = super::runlog::read_csv(&data.dir.join(&file))?;
        let col = |name: &str| {
            csv.columns
                .iter()
                .position(|c| c == name)
                .map(|i| csv.values[i].as_slice())
        };
        let need = |name: &str| {
            col(name).ok_or_else(|| ExportError::MissingColumn {
                kind: "sweep".into(),
                column: name.into(),
                available: csv.columns.join(", "),
            })
        };
        let (v, tq, w, t) = (
            need("voltage_v")?,
            need("torque_nm")?,
            need("velocity_rad_s")?,
            need("t_s")?,
        );
        let zero = vec![0.0; t.len()];
        let flagged = col("flagged").unwrap_or(&zero);
        let window = col("window_s").unwrap_or(&zero);
        let inertial = col("inertial_nm").unwrap_or(&zero);
        let gravity = col("gravity_nm").unwrap_or(&zero);
        let points = (0..t.len())
            .map(|k| crate::ident::sweep::SweepPoint {
                point: FrictionPoint {
                    voltage_v: v[k],
                    torque_nm: tq[k],
                    velocity_rad_s: w[k],
                },
                flags: if flagged[k] != 0.0 {
                    vec![Flag::Recorded]
                } else {
                    Vec::new()
                },
                window_s: window[k],
                turns: 0.0,
                inertial_nm: inertial[k],
                gravity_nm: gravity[k],
                other_loss_nm: 0.0,
                energy_terms_nm: Default::default(),
                t_s: t[k],
            })
            .collect();
        out.push(RecordedSweep {
            axis: text("axis"),
            ended: text("ended"),
            points,
            ended_t_s: entry
                .get(SWEEP_ENDED_T_KEY)
                .and_then(Value::as_f64)
                .filter(|t| t.is_finite()),
            fit: entry.get(SWEEP_FIT_KEY).filter(|v| v.is_object()).cloned(),
        });
    }
    Ok(out)
}

/// The data a plot of a console session is drawn from: for `strikes` its
/// strikes file, for `friction` its last finished sweep (its last sweep if
/// none finished) with that sweep's fit as the result; `None` for the other
/// kinds (the session's own data) and the other runs. A session without
/// what the plot needs is an error naming its folder.
pub fn plot_data(data: &RunData, kind: &str) -> Result<Option<RunData>, ExportError> {
    if data.manifest.kind != CONSOLE_KIND {
        return Ok(None);
    }
    match kind {
        "strikes" => strikes_data(&data.dir).map(Some),
        "friction" => sweep_data(data).map(Some),
        _ => Ok(None),
    }
}

fn strikes_data(dir: &Path) -> Result<RunData, ExportError> {
    // The file, not the manifest, says whether there are strikes: a session
    // killed mid-way wrote its rows as they came.
    let path = dir.join(STRIKES_FILE);
    let has_rows = match crate::inputs::read_input_bytes(&path, super::runlog::MAX_RUN_FILE_BYTES) {
        Ok(b) => b.iter().filter(|&&c| c == b'\n').count() > 1,
        Err(crate::inputs::PathError::NotFound { .. }) => false,
        Err(e) => return Err(e.into()),
    };
    if !has_rows {
        return Err(ExportError::NoStrikes {
            dir: dir.to_path_buf(),
        });
    }
    RunData::load_file(dir, STRIKES_FILE)
}

fn sweep_data(data: &RunData) -> Result<RunData, ExportError> {
    let dir = &data.dir;
    let bad = |message: String| ExportError::Manifest {
        file: dir.join(super::runlog::MANIFEST_FILE),
        message,
    };
    let sweeps: &[Value] = match data.manifest.extra.get(SWEEPS_KEY) {
        None => &[],
        Some(Value::Array(a)) => a,
        Some(_) => return Err(bad(format!("extra.{SWEEPS_KEY} is not a list"))),
    };
    let chosen = sweeps
        .iter()
        .rposition(|s| s.get("ended").and_then(Value::as_str) == Some("done"))
        .or_else(|| sweeps.len().checked_sub(1));
    let Some(i) = chosen else {
        return Err(ExportError::NoSweep { dir: dir.clone() });
    };
    let entry = &sweeps[i];
    let file = entry
        .get("file")
        .and_then(Value::as_str)
        // A plain file name in the folder, nothing else.
        .filter(|f| !f.is_empty() && Path::new(f).file_name() == Some(std::ffi::OsStr::new(f)))
        .ok_or_else(|| bad(format!("extra.{SWEEPS_KEY}[{i}].file is not a file name")))?;
    let mut run = RunData::load_file(dir, file)?;
    run.manifest.result = entry.get("result").cloned().unwrap_or(json!({}));
    if sweeps.len() > 1 {
        let axis = entry.get("axis").and_then(Value::as_str).unwrap_or("?");
        let ended = entry.get("ended").and_then(Value::as_str).unwrap_or("?");
        run.notes.push(format!(
            "the session ran {} sweeps: drawn is sweep {} ({file}, {axis}, {ended})",
            sweeps.len(),
            i + 1
        ));
    }
    Ok(run)
}
