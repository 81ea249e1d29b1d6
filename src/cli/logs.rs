//! `logs list`, `logs stats` and `export`: list the recorded runs in the
//! logs folder, a run's statistics over a time window, and export a recorded
//! run's plot (of a window, with its rows as CSV) to PNG or SVG.

use super::{CmdResult, Ctx, Output};
use anyhow::{bail, Context};
use ballstriker::export::{self, plots, RunData};
use clap::{Args, Subcommand};
use serde_json::json;
use std::path::{Path, PathBuf};

#[derive(Subcommand, Debug)]
pub enum LogsCmd {
    /// List recorded runs in the logs folder (./logs, or $BALLSTRIKER_LOGS), newest first.
    List {
        /// Show at most this many runs.
        #[arg(long, allow_negative_numbers = true, value_parser = super::parse_usize)]
        limit: Option<usize>,
    },
    /// Statistics of a run's series over a time window: mean, σ, RMS, min,
    /// max and peak-to-peak per column, and of the tracking error.
    Stats {
        /// The run's folder (a path, or a folder name in the logs folder).
        #[arg(long)]
        log: PathBuf,
        /// The window's start, s of run time (default: the first row).
        #[arg(long, allow_hyphen_values = true)]
        from_s: Option<f64>,
        /// The window's end, s of run time (default: the last row).
        #[arg(long, allow_hyphen_values = true)]
        to_s: Option<f64>,
    },
}

/// `export --log DIR --plot KIND --out FILE [--size WxH]`. The `--plot KIND`
/// spelling arrives through the global `--plot` flag (for other commands it
/// names a plot file), so it is read from `ctx.global.plot`; `--kind` is the
/// same thing without the overloading.
#[derive(Args, Debug)]
pub struct ExportArgs {
    /// The run's folder (a path, or a folder name in the logs folder).
    #[arg(long)]
    pub log: PathBuf,
    /// The plot kind: encoders, step, track, validation, friction, strikes, ball-track
    /// (also accepted as `--plot KIND`; default: the usual plot for the run's kind).
    #[arg(long)]
    pub kind: Option<String>,
    /// Output file: .png or .svg (a new path or a regular file).
    #[arg(long)]
    pub out: PathBuf,
    /// Size in pixels, WxH.
    #[arg(long, default_value = "1600x1000", allow_hyphen_values = true)]
    pub size: String,
    /// Export only the rows from this run time, s.
    #[arg(long, allow_hyphen_values = true)]
    pub from_s: Option<f64>,
    /// Export only the rows up to this run time, s.
    #[arg(long, allow_hyphen_values = true)]
    pub to_s: Option<f64>,
    /// Also write the exported rows (exactly those plotted) to this new CSV.
    #[arg(long)]
    pub csv: Option<PathBuf>,
}

pub fn run(_ctx: &Ctx, c: &LogsCmd) -> CmdResult {
    match c {
        LogsCmd::List { limit } => list(&export::default_logs_dir(), *limit),
        LogsCmd::Stats { log, from_s, to_s } => stats(log, *from_s, *to_s),
    }
}

fn stats(log: &Path, from_s: Option<f64>, to_s: Option<f64>) -> CmdResult {
    use export::window::{columns_stats, slice, Window};
    let w = Window::new(from_s, to_s)?;
    let dir = resolve_run_dir(log, &export::default_logs_dir())?;
    let data = RunData::load(&dir)?;
    let part = slice(&data, &w)?;
    let stats = columns_stats(&part.series());
    let t = part.column(export::window::TIME_COLUMN).unwrap_or(&[]);
    let (t0, t1) = (
        t.first().copied().unwrap_or(f64::NAN),
        t.last().copied().unwrap_or(f64::NAN),
    );
    let mut text = format!(
        "{} ({}): {} rows, t {} to {} s\n{:<26} {:>7} {:>12} {:>12} {:>12} {:>12} {:>12} {:>12}\n",
        dir.display(),
        data.manifest.kind,
        part.rows(),
        t0,
        t1,
        "SERIES",
        "N",
        "MEAN",
        "SIGMA",
        "RMS",
        "MIN",
        "MAX",
        "P-P"
    );
    for s in &stats {
        text.push_str(&format!(
            "{:<26} {:>7} {:>12.6e} {:>12.6e} {:>12.6e} {:>12.6e} {:>12.6e} {:>12.6e}\n",
            s.name, s.n, s.mean, s.std, s.rms, s.min, s.max, s.peak_to_peak
        ));
    }
    for n in &data.notes {
        text.push_str(&format!("note: {n}\n"));
    }
    Ok(Output::new(
        json!({
            "run": dir,
            "kind": data.manifest.kind,
            "window": w,
            "rows": part.rows(),
            "first_t_s": t0,
            "last_t_s": t1,
            "series": stats,
            "notes": data.notes,
        }),
        text,
    ))
}

fn list(logs_dir: &Path, limit: Option<usize>) -> CmdResult {
    if limit == Some(0) {
        bail!("--limit must be at least 1 (it is the most runs to show)");
    }
    let mut runs = export::list_runs(logs_dir)?;
    let total = runs.len();
    if let Some(n) = limit {
        runs.truncate(n);
    }
    let mut text = String::new();
    if runs.is_empty() {
        let why = if logs_dir.is_dir() {
            ""
        } else {
            " (the folder does not exist yet)"
        };
        text.push_str(&format!("no runs in {}{why}\n", logs_dir.display()));
    } else {
        text.push_str(&format!(
            "{:<24} {:<11} {:<10} {:>8}  {}\n",
            "START (UTC)", "KIND", "STATUS", "ROWS", "DIR"
        ));
        for r in &runs {
            let start = r.start.get(..19).unwrap_or(&r.start).replace('T', " ");
            text.push_str(&format!(
                "{:<24} {:<11} {:<10} {:>8}  {}\n",
                start,
                r.kind,
                r.status,
                r.rows,
                r.dir.display()
            ));
        }
        if runs.len() < total {
            text.push_str(&format!("({} of {total} runs shown)\n", runs.len()));
        }
    }
    Ok(Output::new(
        json!({ "logs_dir": logs_dir, "total": total, "runs": runs }),
        text,
    ))
}

/// A run folder given as a path, or as a folder name inside the logs folder.
fn resolve_run_dir(given: &Path, logs_dir: &Path) -> anyhow::Result<PathBuf> {
    if given.join(export::runlog::MANIFEST_FILE).is_file() {
        return Ok(given.to_path_buf());
    }
    let in_logs = logs_dir.join(given);
    if given.is_relative() && in_logs.join(export::runlog::MANIFEST_FILE).is_file() {
        return Ok(in_logs);
    }
    if given.is_dir() {
        bail!(
            "{}: not a run folder (no {})",
            given.display(),
            export::runlog::MANIFEST_FILE
        );
    }
    bail!(
        "run folder '{}' not found (looked in . and {})",
        given.display(),
        logs_dir.display()
    )
}

pub fn export(ctx: &Ctx, a: &ExportArgs) -> CmdResult {
    let size = export::parse_size(&a.size)?;
    plots::check_output_path(&a.out).context("--out")?;
    let from_plot_flag = ctx
        .global
        .plot
        .as_ref()
        .map(|p| p.to_string_lossy().into_owned());
    let asked = match (&a.kind, from_plot_flag) {
        (Some(k), Some(p)) if *k != p => {
            bail!("--kind {k} and --plot {p} disagree: give the plot kind once")
        }
        (Some(k), _) => Some(k.clone()),
        (None, p) => p,
    };
    let window = export::window::Window::new(a.from_s, a.to_s)?;
    if let Some(csv) = &a.csv {
        if csv.exists() {
            bail!(
                "--csv {}: the file exists (exports never overwrite)",
                csv.display()
            );
        }
    }
    let dir = resolve_run_dir(&a.log, &export::default_logs_dir())?;
    let full = RunData::load(&dir)?;
    let windowed = a.from_s.is_some() || a.to_s.is_some() || a.csv.is_some();
    let data = if windowed {
        export::window::slice(&full, &window)?
    } else {
        full
    };
    let kind = match &asked {
        Some(k) => plots::find_kind(k)?.name,
        None => plots::default_plot_for(&data.manifest.kind).with_context(|| {
            format!(
                "run kind '{}' has no default plot: pass --plot KIND ({})",
                data.manifest.kind,
                export::plot_kinds().join(", ")
            )
        })?,
    };
    let summary = export::export_plot(&data, kind, &a.out, size)?;
    if let Some(csv) = &a.csv {
        export::window::write_csv(csv, &data.columns, &data.values)?;
    }
    let mut text = format!(
        "wrote {} ({}x{}, {} plot, {} points)\n",
        a.out.display(),
        summary.width,
        summary.height,
        summary.kind,
        summary.points
    );
    let state = data.state();
    let notes: Vec<&String> = data.notes.iter().chain(&summary.notes).collect();
    for n in &notes {
        text.push_str(&format!("note: {n}\n"));
    }
    Ok(Output::new(
        json!({
            "out": a.out,
            "width": summary.width,
            "height": summary.height,
            "kind": summary.kind,
            "points": summary.points,
            "drawn_points": summary.drawn_points,
            "run": dir,
            "rows": data.rows(),
            "csv": a.csv,
            "status": state.label(),
            "reason": state.reason(),
            "notes": notes,
        }),
        text,
    ))
}
