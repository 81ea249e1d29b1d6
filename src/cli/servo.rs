//! `step`, `track`, `trajectory`, `validate`: closed-loop runs on the current rig.

use super::{CmdResult, Ctx};
use ballstriker::rig::{AxisId, ControllerKind};
use clap::Args;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct StepArgs {
    #[arg(long)]
    pub axis: AxisId,
    #[arg(long, allow_hyphen_values = true)]
    pub target_rad: f64,
    #[arg(long, default_value = "pid")]
    pub controller: ControllerKind,
    #[arg(long, default_value_t = 3.0)]
    pub duration_s: f64,
    /// Write the run's samples to this CSV as well as to the run log.
    #[arg(long)]
    pub csv: Option<PathBuf>,
}

#[derive(Args, Debug)]
pub struct TrackArgs {
    #[arg(long, default_value = "pan")]
    pub axis: AxisId,
    #[arg(long)]
    pub amplitude_rad: f64,
    #[arg(long)]
    pub freq_hz: f64,
    #[arg(long, default_value = "lqg")]
    pub controller: ControllerKind,
    #[arg(long, default_value_t = 5.0)]
    pub duration_s: f64,
    #[arg(long)]
    pub csv: Option<PathBuf>,
}

#[derive(Args, Debug)]
pub struct TrajectoryArgs {
    #[arg(long, default_value = "pan")]
    pub axis: AxisId,
    #[arg(long, allow_hyphen_values = true)]
    pub to_rad: f64,
    #[arg(long)]
    pub arrive_s: f64,
    #[arg(long, allow_hyphen_values = true)]
    pub velocity_rad_s: f64,
    #[arg(long)]
    pub csv: Option<PathBuf>,
}

#[derive(Args, Debug)]
pub struct ValidateArgs {
    #[arg(long)]
    pub axis: AxisId,
    /// open-loop, step or sine.
    #[arg(long)]
    pub test: String,
    #[arg(long, default_value_t = 3.0)]
    pub duration_s: f64,
}

pub fn step(_ctx: &Ctx, _a: &StepArgs) -> CmdResult {
    anyhow::bail!("step: not built yet")
}
pub fn track(_ctx: &Ctx, _a: &TrackArgs) -> CmdResult {
    anyhow::bail!("track: not built yet")
}
pub fn trajectory(_ctx: &Ctx, _a: &TrajectoryArgs) -> CmdResult {
    anyhow::bail!("trajectory: not built yet")
}
pub fn validate(_ctx: &Ctx, _a: &ValidateArgs) -> CmdResult {
    anyhow::bail!("validate: not built yet")
}
