//! `ident friction` and `ident fit`: friction identification.

use super::{CmdResult, Ctx};
use ballstriker::rig::AxisId;
use clap::Subcommand;
use std::path::PathBuf;

#[derive(Subcommand, Debug)]
pub enum IdentCmd {
    /// Run a voltage sweep on the rig and fit Coulomb and viscous friction.
    Friction {
        #[arg(long)]
        axis: AxisId,
        /// Comma-separated voltages (magnitudes; both signs are swept), e.g. 3,4,5.
        #[arg(long)]
        voltages: Option<String>,
        /// Write the coefficients into the profile (atomic, comments kept, backup made).
        #[arg(long)]
        save: bool,
        /// Also write the raw points to this CSV.
        #[arg(long)]
        csv: Option<PathBuf>,
        /// Leave flagged points out of the fit.
        #[arg(long)]
        drop_flagged: bool,
    },
    /// Fit friction from a recorded CSV (columns voltage_v, velocity_rad_s).
    Fit {
        #[arg(long)]
        csv: PathBuf,
        #[arg(long, default_value = "pan")]
        axis: AxisId,
        #[arg(long)]
        drop_flagged: bool,
    },
}

pub fn run(_ctx: &Ctx, _cmd: &IdentCmd) -> CmdResult {
    anyhow::bail!("ident: not built yet")
}
