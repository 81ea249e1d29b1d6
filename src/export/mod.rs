//! Run logs and plot export. Every run (friction sweep, step, track,
//! validation, vision run, console session) records its samples in
//! `logs/<date>-<kind>-<id>/data.csv` beside a `manifest.json` saying what was
//! run, with which profile and gains, and how it ended ([`runlog`]). Recorded
//! runs, or series held in memory by the console, are drawn into report-ready
//! PNG or SVG plots ([`plots`]); long traces are thinned for drawing only
//! ([`decimate`]). A console session keeps its strikes and sweeps beside its
//! samples ([`session`]).

pub mod decimate;
pub mod frames;
pub mod plots;
pub mod replay;
pub mod runlog;
pub mod runs;
pub mod session;
pub mod strike_plot;
pub mod telemetry;
pub mod window;

pub use plots::{
    export_plot, parse_size, plot_kinds, render_rgb, render_series, Caption, PlotSummary,
    DEFAULT_SIZE,
};
pub use runlog::{
    default_logs_dir, list_runs, Manifest, ManifestInfo, RunData, RunLog, RunState, RunStatus,
    RunSummary,
};

use std::path::PathBuf;
use thiserror::Error;

/// Everything that can go wrong while logging a run or exporting a plot.
#[derive(Debug, Error)]
pub enum ExportError {
    #[error("{}: {cause}", path.display())]
    Io {
        path: PathBuf,
        cause: std::io::Error,
    },
    #[error(transparent)]
    Input(#[from] crate::inputs::PathError),
    #[error("{}:{line}: {message}", file.display())]
    Csv {
        file: PathBuf,
        line: u64,
        message: String,
    },
    #[error("{}: bad manifest: {message}", file.display())]
    Manifest { file: PathBuf, message: String },
    #[error("run kind '{kind}' is not valid: use lowercase letters, digits and '-'")]
    InvalidRunKind { kind: String },
    #[error("run columns: {message}")]
    InvalidColumns { message: String },
    #[error("row has {got} values but the run has {expected} columns")]
    RowWidth { expected: usize, got: usize },
    #[error("bad plot size '{given}': {reason} (expected WxH, e.g. 1600x1000)")]
    BadSize { given: String, reason: String },
    #[error("unknown plot kind '{kind}' (known: {known})")]
    UnknownPlotKind { kind: String, known: String },
    #[error("plot '{kind}' needs column '{column}' (the data has: {available})")]
    MissingColumn {
        kind: String,
        column: String,
        available: String,
    },
    #[error("column '{column}' has {len} values, expected {expected} like the others")]
    ColumnLength {
        column: String,
        len: usize,
        expected: usize,
    },
    #[error("column '{column}', data row {row}: {value:e} is too large to plot (values must be within ±{:e})", plots::MAX_PLOT_VALUE)]
    OutOfRange {
        column: String,
        row: usize,
        value: f64,
    },
    #[error("{}: {reason}", path.display())]
    BadOutput { path: PathBuf, reason: String },
    #[error("{}: the console session has no strikes to plot (its Strike pane made none)", dir.display())]
    NoStrikes { dir: PathBuf },
    #[error("{}: the console session ran no friction sweep to plot (r on the Friction pane runs one)", dir.display())]
    NoSweep { dir: PathBuf },
    #[error("window: {reason}")]
    BadWindow { reason: String },
    #[error("plot '{kind}': no finite samples to draw")]
    NoData { kind: String },
    #[error("cannot load the plot font: {message}")]
    Font { message: String },
    #[error("drawing failed: {message}")]
    Draw { message: String },
}

impl ExportError {
    pub(crate) fn io(path: impl Into<PathBuf>, cause: std::io::Error) -> Self {
        ExportError::Io {
            path: path.into(),
            cause,
        }
    }
}

/// Create `path` as a new CSV file (an existing one is refused, never
/// overwritten) holding the header row of `columns`.
pub(crate) fn create_csv(
    path: &std::path::Path,
    columns: &[&str],
) -> Result<std::fs::File, ExportError> {
    use std::io::Write;
    let mut file = std::fs::File::options()
        .write(true)
        .create_new(true)
        .open(path)
        .map_err(|e| ExportError::io(path, e))?;
    file.write_all(format!("{}\n", columns.join(",")).as_bytes())
        .map_err(|e| ExportError::io(path, e))?;
    Ok(file)
}
