//! `vision` and `calibrate`: the ball detector and camera calibration, headless.

use super::{CmdResult, Ctx};
use clap::{Args, Subcommand};
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct VisionArgs {
    /// A video file, a folder of images, or a camera (/dev/videoN).
    #[arg(long, conflicts_with = "sim")]
    pub input: Option<String>,
    /// Timestamps CSV (frame,t_s) for an image folder.
    #[arg(long)]
    pub timestamps: Option<PathBuf>,
    /// Calibration file (path or name).
    #[arg(long)]
    pub calib: Option<String>,
    /// Save frames where the ball was seen, with the detection drawn.
    #[arg(long)]
    pub save_frames: Option<PathBuf>,
    /// Use the simulated camera.
    #[arg(long)]
    pub sim: bool,
    /// Number of simulated launches.
    #[arg(long, default_value_t = 1)]
    pub launches: u32,
}

#[derive(Subcommand, Debug)]
pub enum CalibrateCmd {
    /// Two-point ruler: p1 is the launch point, p2 straight above it at D metres.
    Ruler {
        #[arg(long, allow_hyphen_values = true)]
        p1: String,
        #[arg(long, allow_hyphen_values = true)]
        p2: String,
        #[arg(long)]
        distance_m: f64,
        #[arg(long)]
        out: PathBuf,
    },
    /// Dot-grid calibration with lens distortion.
    Grid {
        #[arg(long)]
        images: PathBuf,
        #[arg(long)]
        cols: u32,
        #[arg(long)]
        rows: u32,
        #[arg(long)]
        spacing_m: f64,
        #[arg(long)]
        out: PathBuf,
    },
}

pub fn run(_ctx: &Ctx, _a: &VisionArgs) -> CmdResult {
    anyhow::bail!("vision: not built yet")
}
pub fn calibrate(_ctx: &Ctx, _c: &CalibrateCmd) -> CmdResult {
    anyhow::bail!("calibrate: not built yet")
}
