//! The interactive console.

use super::{CmdResult, Ctx};
use clap::Args;
use std::path::PathBuf;

#[derive(Args, Debug, Default)]
pub struct TuiArgs {
    /// Colour theme: a name in themes/ or a path.
    #[arg(long)]
    pub theme: Option<String>,
    /// Play a recorded session back.
    #[arg(long)]
    pub replay: Option<PathBuf>,
}

pub fn run(ctx: &Ctx, _a: &TuiArgs) -> CmdResult {
    super::physics::status(ctx)
}
