//! The adaptive detector's command-line side: `--detector`, `--ball-colour`,
//! and `calibrate background`.

use crate::cli::{CmdResult, Ctx, Output};
use anyhow::{bail, Context};
use ballstriker::checklist::{Outcome, Step, StepRecord};
use ballstriker::sim::BallTruth;
use ballstriker::vision::detect::{AdaptiveConfig, BackgroundModel};
use ballstriker::vision::source::open_input;
use ballstriker::vision::FrameSource;
use serde_json::json;
use std::path::Path;
use std::sync::Arc;

use super::args::{DetectorKind, VisionArgs};

/// The adaptive detector's settings from the command line, or `None` for
/// the fixed one.
pub fn adaptive_of(a: &VisionArgs) -> anyhow::Result<Option<AdaptiveConfig>> {
    match (a.detector, a.threshold_low) {
        (DetectorKind::Fixed, _) | (DetectorKind::Adaptive, Some(_)) => {
            if a.ball_colour.is_some() || a.background.is_some() {
                bail!("--ball-colour and --background are for the adaptive detector, not --detector fixed or --threshold-low");
            }
            Ok(None)
        }
        (DetectorKind::Adaptive, None) => Ok(Some(AdaptiveConfig {
            colour: a.ball_colour.map(Into::into),
            ..AdaptiveConfig::default()
        })),
    }
}

/// `calibrate background`: read `frames` frames of the empty scene, learn
/// the background, save it into `out`; with `record`, the checklist's
/// background step is recorded beside the profile with `out` as its folder
/// (what `calibrate status` compares with the camera's view).
pub fn calibrate_background(
    ctx: &Ctx,
    input: Option<&str>,
    timestamps: Option<&Path>,
    sim: bool,
    frames: u64,
    out: &Path,
    record: bool,
) -> CmdResult {
    if !(3..=10_000).contains(&frames) {
        bail!("--frames must be in 3..=10000, got {frames}");
    }
    // Where it goes, checked before the frames are read and learnt from.
    BackgroundModel::check_out(out).context("--out")?;
    let p = &ctx.profile.profile;
    let mut source: Box<dyn FrameSource> = match (input, sim) {
        (Some(i), false) => open_input(i, timestamps, &p.camera)?,
        (None, true) => {
            let none: Arc<dyn BallTruth> = Arc::new(|_t: f64| None);
            Box::new(ctx.world()?.sim_camera(none, frames, ctx.seed())?)
        }
        _ => bail!(
            "calibrate background needs --input PATH (the scene with no ball in view) or --sim"
        ),
    };
    let description = source.describe();
    let bg = BackgroundModel::learn_from_source(source.as_mut(), 31, Some(frames))
        .context("learning the background")?;
    bg.save(out)?;
    // The background is saved whatever becomes of its record: a record
    // that cannot be written is said, not a failure of the command.
    let (recorded, record_error) = if record {
        let rec = StepRecord::now(Step::Background, &ctx.global.rig, &ctx.profile, Outcome::Ok)
            .with_file(&out.display().to_string());
        match ballstriker::checklist::record(ctx.profile.path.as_deref(), rec) {
            Ok(p) => (Some(p.display().to_string()), None),
            Err(e) => {
                eprintln!("warning: the background step was not recorded: {e}");
                (None, Some(e.to_string()))
            }
        }
    } else {
        (None, None)
    };
    let s = bg.summary();
    Ok(Output::new(
        json!({
            "source": description,
            "out": out.display().to_string(),
            "summary": s,
            "recorded": recorded,
            "record_error": record_error,
        }),
        format!(
            "background from {} frames of {description}: {}×{}, noise median {:.2} grey levels (p99 {:.2}), brightest {:.0}; saved {}",
            s.frames,
            s.width_px,
            s.height_px,
            s.noise_median,
            s.noise_p99,
            s.max_level,
            out.display()
        ),
    ))
}
