//! The `vision` command's arguments, on their own so that every part of the
//! command reads them without reading one another.

use crate::cli::Ctx;
use anyhow::bail;
use ballstriker::vision::detect::DetectorConfig;
use clap::Args;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct VisionArgs {
    /// A video file, a folder of images, or a camera (/dev/videoN).
    #[arg(long, conflicts_with = "sim")]
    pub input: Option<String>,
    /// The second camera's footage (the profile's [camera2]): a video file,
    /// a folder of images or a camera, as --input; the two views are fitted
    /// each on its own clock and then together into the 3-D path.
    #[arg(long, conflicts_with = "sim")]
    pub input2: Option<String>,
    /// Timestamps CSV (frame,t_s) for an image folder given to --input2.
    #[arg(long)]
    pub timestamps2: Option<PathBuf>,
    /// Calibration file (path or name) of the second camera.
    #[arg(long)]
    pub calib2: Option<String>,
    /// A background saved by `calibrate background` for the second camera.
    #[arg(long)]
    pub background2: Option<PathBuf>,
    /// A webcam by index or node (7, /dev/video7): the same as --input /dev/video7.
    #[arg(long, conflicts_with_all = ["sim", "input"])]
    pub device: Option<String>,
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
    #[arg(long, default_value_t = 1, allow_negative_numbers = true, value_parser = crate::cli::parse_u32)]
    pub launches: u32,
    /// Cameras watching the simulated launches: 1 (the profile's [camera]) or
    /// 2 ([camera] and [camera2], fitted together into the 3-D path).
    #[arg(long, default_value_t = 1, allow_negative_numbers = true, value_parser = crate::cli::parse_u32)]
    pub cameras: u32,
    /// Half width of the region of interest around the launch column, metres
    /// (default: three standard deviations of the launcher's sideways drift
    /// at landing plus two ball diameters).
    #[arg(long, allow_hyphen_values = true)]
    pub roi_half_width_m: Option<f64>,
    /// The fixed per-channel detector with this lower threshold on every
    /// channel (the report's is 150) instead of the adaptive detector.
    #[arg(long, allow_negative_numbers = true, value_parser = crate::cli::parse_u8)]
    pub threshold_low: Option<u8>,
    /// `adaptive` (background, learnt colour, noise threshold, a window
    /// that follows the ball) or `fixed` (the report's per-channel threshold).
    #[arg(long, value_enum, default_value_t = DetectorKind::Adaptive)]
    pub detector: DetectorKind,
    /// The ball's colour, when known (default: learnt from the first detections).
    #[arg(long, value_enum)]
    pub ball_colour: Option<ColourArg>,
    /// A background saved by `calibrate background` (adaptive detector;
    /// default: learnt from the footage's first frames, or for --sim from
    /// the empty scene).
    #[arg(long)]
    pub background: Option<PathBuf>,
    /// Frames the saver may queue before it drops.
    #[arg(long, default_value_t = 16, allow_negative_numbers = true, value_parser = crate::cli::parse_usize)]
    pub save_queue: usize,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum DetectorKind {
    Adaptive,
    Fixed,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum ColourArg {
    White,
    Orange,
    Green,
}

impl From<ColourArg> for ballstriker::profile::BallColor {
    fn from(c: ColourArg) -> Self {
        match c {
            ColourArg::White => Self::White,
            ColourArg::Orange => Self::Orange,
            ColourArg::Green => Self::Green,
        }
    }
}

pub fn roi_half_width_m(ctx: &Ctx, a: &VisionArgs) -> anyhow::Result<f64> {
    match a.roi_half_width_m {
        Some(w) if !(w.is_finite() && w > 0.0) => {
            bail!(
                "--roi-half-width-m must be positive, got {}",
                ballstriker::inputs::Num(w)
            )
        }
        Some(w) => Ok(w),
        None => Ok(DetectorConfig::default_roi_half_width_m(
            &ctx.profile.profile,
        )),
    }
}
