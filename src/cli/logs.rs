//! `logs list` and `export`: run logs and plot export.

use super::{CmdResult, Ctx};
use clap::{Args, Subcommand};
use std::path::PathBuf;

#[derive(Subcommand, Debug)]
pub enum LogsCmd {
    /// List recorded runs in logs/.
    List,
}

#[derive(Args, Debug)]
pub struct ExportArgs {
    /// The run's folder in logs/.
    #[arg(long)]
    pub log: PathBuf,
    /// The plot kind (e.g. step, track, friction, track-ball, encoders, validation).
    #[arg(long)]
    pub plot: String,
    /// Output file: .png or .svg.
    #[arg(long)]
    pub out: PathBuf,
    /// Size in pixels, WxH.
    #[arg(long, default_value = "1600x1000")]
    pub size: String,
}

pub fn run(_ctx: &Ctx, _c: &LogsCmd) -> CmdResult {
    anyhow::bail!("logs: not built yet")
}
pub fn export(_ctx: &Ctx, _a: &ExportArgs) -> CmdResult {
    anyhow::bail!("export: not built yet")
}
