//! `design lqr` and `design kalman`: Riccati-based gain design from a system file.

use super::{CmdResult, Ctx};
use clap::Subcommand;
use std::path::PathBuf;

#[derive(Subcommand, Debug)]
pub enum DesignCmd {
    /// LQR gains from a TOML file with a, b, q, r (and dt for a discrete design).
    Lqr {
        #[arg(long)]
        system: PathBuf,
    },
    /// Steady-state Kalman gains from a TOML file with a, c, w, v (and dt for discrete).
    Kalman {
        #[arg(long)]
        system: PathBuf,
    },
}

pub fn run(_ctx: &Ctx, _cmd: &DesignCmd) -> CmdResult {
    anyhow::bail!("design: not built yet")
}
