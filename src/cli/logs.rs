//! `logs list` and `export`: list the recorded runs in the logs folder, and
//! export a recorded run's plot to PNG or SVG.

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
}

pub fn run(_ctx: &Ctx, c: &LogsCmd) -> CmdResult {
    match c {
        LogsCmd::List { limit } => list(&export::default_logs_dir(), *limit),
    }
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
    let dir = resolve_run_dir(&a.log, &export::default_logs_dir())?;
    let data = RunData::load(&dir)?;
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
            "status": state.label(),
            "reason": state.reason(),
            "notes": notes,
        }),
        text,
    ))
}
