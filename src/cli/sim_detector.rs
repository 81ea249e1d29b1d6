//! `sim detector`: the rendered detector's error measured over several
//! simulated worlds, pooled into what `--no-render` draws from (the
//! profile's `[sim.detector]`), and saved there with `--save`.

use super::{CmdResult, Ctx, Output};
use anyhow::{bail, Context};
use ballstriker::profile::SimDetector;
use ballstriker::sim::montecarlo::{monte_carlo, MonteCarloOptions};
use ballstriker::sim::strike_camera::{pool_detector_figures, DetectorFigures, StrikeDetector};
use clap::Args;
use serde_json::json;
use std::sync::Arc;

#[derive(Args, Debug)]
pub struct SimDetectorArgs {
    /// Worlds measured: seeds S, S+1, … (S is --seed).
    #[arg(long, default_value_t = 5, allow_negative_numbers = true, value_parser = super::parse_u32)]
    pub worlds: u32,
    /// Rendered launches struck in each world.
    #[arg(long, default_value_t = 40, allow_negative_numbers = true, value_parser = super::parse_u32)]
    pub launches: u32,
    /// Where the strikes aim, m (default: the profile's target).
    #[arg(long, allow_negative_numbers = true)]
    pub target_m: Option<f64>,
    /// Write the pooled figures into the profile's [sim.detector] (the
    /// rig's own profile; a backup of the old one is kept).
    #[arg(long)]
    pub save: bool,
}

/// The `[sim.detector]` keys, in the order [`values`] gives them.
const KEYS: [&str; 12] = [
    "sim.detector.bias_u_px",
    "sim.detector.bias_v_px",
    "sim.detector.bias_spread_u_px",
    "sim.detector.bias_spread_v_px",
    "sim.detector.time_shift_s",
    "sim.detector.time_shift_spread_s",
    "sim.detector.launch_sigma_u_px",
    "sim.detector.launch_sigma_v_px",
    "sim.detector.sigma_u_px",
    "sim.detector.sigma_v_px",
    "sim.detector.miss_rate",
    "sim.detector.false_rate",
];

fn values(d: &SimDetector) -> [f64; 12] {
    [
        d.bias_u_px,
        d.bias_v_px,
        d.bias_spread_u_px,
        d.bias_spread_v_px,
        d.time_shift_s,
        d.time_shift_spread_s,
        d.launch_sigma_u_px,
        d.launch_sigma_v_px,
        d.sigma_u_px,
        d.sigma_v_px,
        d.miss_rate,
        d.false_rate,
    ]
}

pub fn sim_detector(ctx: &Ctx, a: &SimDetectorArgs) -> CmdResult {
    if !ctx.is_sim() {
        bail!("sim detector renders the simulated world's camera (--rig sim)");
    }
    if !(1..=100).contains(&a.worlds) {
        bail!("--worlds must be in 1..=100, got {}", a.worlds);
    }
    if !(2..=10_000).contains(&a.launches) {
        bail!("--launches must be in 2..=10000, got {}", a.launches);
    }
    let p = &ctx.profile.profile;
    let target_m = match a.target_m {
        Some(t) if t.is_finite() && t > 0.0 => t,
        Some(t) => bail!("--target-m must be a positive distance, got {t}"),
        None => p.strike.target_distance_m,
    };
    let mut rows = Vec::new();
    let mut figures: Vec<DetectorFigures> = Vec::new();
    for k in 0..u64::from(a.worlds) {
        let seed = ctx.seed().wrapping_add(k);
        let world = Arc::new(ctx.world_at(seed)?);
        let opts = MonteCarloOptions {
            launches: a.launches,
            target_m,
            seed,
            render: true,
            detector: StrikeDetector::Adaptive,
            feedback: true,
            learn_strikes: 20,
            cameras: 1,
            poison_truth: false,
            host_stall_ms: None,
        };
        let report =
            monte_carlo(p, world, &opts, &|| false).with_context(|| format!("world {seed}"))?;
        let f = report
            .detector_measured
            .get("camera")
            .cloned()
            .with_context(|| format!("world {seed}: the camera scored no frame"))?;
        eprintln!(
            "world {seed}: {} of {} frames with the ball found, bias {:+.3} {:+.3} px, σ {:.3} {:.3} px",
            f.frames_found,
            f.frames_ball_in_view,
            f.centroid_bias_px.0,
            f.centroid_bias_px.1,
            f.centroid_sigma_px.0,
            f.centroid_sigma_px.1
        );
        rows.push(json!({"seed": seed, "figures": f}));
        figures.push(f);
    }
    let pooled = pool_detector_figures(&figures)
        .context("no world's camera found the ball in two frames")?;
    let mut text = format!(
        "the rendered detector over {} worlds (seeds {}–{}), {} launches each:\n",
        a.worlds,
        ctx.seed(),
        ctx.seed().wrapping_add(u64::from(a.worlds) - 1),
        a.launches
    );
    for (k, v) in KEYS.iter().zip(values(&pooled)) {
        text += &format!("  {k} = {v:.6}\n");
    }
    let mut saved = serde_json::Value::Null;
    if a.save {
        let edited = ballstriker::profile::ProfileEdit::new()
            .set_all(KEYS.iter().copied().zip(values(&pooled)))
            .noting(format!(
                "sim detector over seeds {}..{}, {}",
                ctx.seed(),
                ctx.seed().wrapping_add(u64::from(a.worlds) - 1),
                ballstriker::export::runlog::local_date()
            ))
            .save(ctx.profile.path.as_deref())?;
        text += &edited.describe();
        saved = json!(edited.path.display().to_string());
    }
    Ok(Output::new(
        json!({"detector": pooled, "worlds": rows, "saved_to": saved}),
        text,
    ))
}
