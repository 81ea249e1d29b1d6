//! `calibrate latency` by the paddle (the default method): a marker fixed
//! on the face, the pan swung through the camera's view, the frames' stamps
//! against the encoders (`strike::latency_marker`). On the simulated rig
//! the marker is fixed by the command (the world's camera sees it); on a
//! rig that is not, the technician fixes one (a ball taped to the face's
//! centre) and the live camera watches.

use super::super::strike::describe_input;
use super::super::{CmdResult, Ctx, Output};
use anyhow::Context;
use ballstriker::checklist::Step;
use ballstriker::rig::HostClock;
use ballstriker::sim::strike_camera::SimStrikeCamera;
use ballstriker::strike::camera::StrikeCamera;
use ballstriker::strike::latency_marker::{
    latency_from_marker, observe_marker_sweeps, MarkerLatencyFit, MarkerSweep, SweepShape,
};
use ballstriker::strike::live_camera::{LiveInput, LiveStrikeCamera};
use serde_json::json;

/// Swing the paddle `sweeps` times through the view of `ctx`'s camera
/// (the live one on a rig that is not simulated) and fit the latency.
fn observe(
    ctx: &Ctx,
    sweeps: u32,
    live: Option<LiveInput>,
) -> anyhow::Result<(Vec<MarkerSweep>, String)> {
    let p = &ctx.profile.profile;
    let stop = || ballstriker::signals::pending().is_some();
    let mut progress = |done: u32, of: u32| tracing::info!("latency sweep {done} of {of}");
    let shape = SweepShape::default();
    match live {
        Some(input) => {
            let what = describe_input(&input);
            let mut cam = LiveStrikeCamera::open_with(p, input, HostClock::new(|_| None), None)
                .with_context(|| what.clone())?;
            let mut rig = super::super::make_rig(ctx)?;
            cam.set_clock(rig.host_clock());
            let sw = observe_marker_sweeps(
                p,
                rig.as_mut(),
                &mut cam,
                sweeps,
                shape,
                &mut progress,
                &stop,
            )
            .with_context(|| format!("on {} with {what}", ctx.global.rig))?;
            Ok((sw, what))
        }
        None => {
            let mut rig = super::super::make_sim_rig_marked(ctx, true)?;
            let mut cam: Box<dyn StrikeCamera> = Box::new(SimStrikeCamera::new(
                p,
                ctx.world()?,
                true,
                ctx.seed(),
                rig.flights(),
            )?);
            let sw = observe_marker_sweeps(
                p,
                &mut rig,
                cam.as_mut(),
                sweeps,
                shape,
                &mut progress,
                &stop,
            )?;
            Ok((sw, "the simulated world's camera".into()))
        }
    }
}

fn fit_json(fit: &MarkerLatencyFit) -> serde_json::Value {
    json!({
        "latency_s": fit.latency_s,
        "latency_sigma_s": fit.latency_sigma_s,
        "latency_ci95_s": fit.ci95_s,
        "per_sweep_latency_s": fit.per_sweep_latency_s,
        "sweeps": fit.sweeps_used,
        "frames": fit.frames_used,
        "residual_rms_m": fit.residual_rms_m,
        "scale": fit.scale,
        "offset_m": fit.offset_m,
    })
}

pub fn latency(ctx: &Ctx, sweeps: u32, live: Option<LiveInput>, save: bool) -> CmdResult {
    let p = &ctx.profile.profile;
    let is_sim = live.is_none();
    let (sw, what) = observe(ctx, sweeps, live)?;
    let fit = latency_from_marker(p, &sw).with_context(|| format!("with {what}"))?;
    let mut out = fit_json(&fit);
    out["method"] = json!("paddle");
    out["rig"] = json!(ctx.global.rig);
    out["camera"] = json!(what);
    out["profile_latency_s"] = json!(p.camera.latency_s);
    out["note"] = json!("a marker on the paddle's face swung through the view: the frames' stamps against the encoders' device time (no launcher in it)");
    if is_sim {
        // The world's truth, for the reader of the report only.
        let world = ctx.world()?;
        let truth = world.truth(p);
        out["truth_latency_s"] = json!(truth.camera_latency_s);
        out["truth_fire_delay_s"] = json!(truth.launcher_fire_delay_s);
    }
    if save {
        out["saved"] = super::save_profile_values(
            ctx,
            Step::Latency,
            &[("camera.latency_s", fit.latency_s)],
            &[("camera.latency_s", fit.ci95_s)],
        )?;
    }
    let text = format!(
        "camera latency {:.2} ms (95 % {:.2} to {:.2} ms) from {} paddle sweeps through the view of {what} on {} (per sweep {}; profile says {:.2} ms){}",
        fit.latency_s * 1e3,
        fit.ci95_s[0] * 1e3,
        fit.ci95_s[1] * 1e3,
        fit.sweeps_used,
        ctx.global.rig,
        fit.per_sweep_latency_s
            .iter()
            .map(|l| format!("{:.2}", l * 1e3))
            .collect::<Vec<_>>()
            .join(", "),
        p.camera.latency_s * 1e3,
        if save { "; saved camera.latency_s" } else { "" }
    );
    Ok(Output::new(out, text))
}
