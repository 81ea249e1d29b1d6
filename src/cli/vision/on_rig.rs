//! `calibrate latency|drag|launch-point` on a rig that is not simulated
//! (`--rig serial:PTY`) with its live camera (`--camera-dir`, `--device`):
//! the rig's launches and the camera's frames only, through
//! `strike::calibrate` (the simulated rig's runs are in `vision/mod.rs`).

use super::super::strike::{describe_input, live_input};
use super::super::{CmdResult, Ctx, Output};
use anyhow::{bail, Context};
use ballstriker::checklist::Step;
use ballstriker::rig::HostClock;
use ballstriker::strike::calibrate::{drag_from, latency_from, observe_launches, ObservedLaunch};
use ballstriker::strike::live_camera::{LiveInput, LiveStrikeCamera};
use ballstriker::vision::calib::resting::read_resting_ball;
use ballstriker::vision::source::{CameraSource, FrameSource, ImageFolderSource};
use clap::Args;
use serde_json::{json, Value};
use std::path::PathBuf;

/// The live camera a calibration on a real rig watches.
#[derive(Args, Debug, Clone, Default)]
pub struct LiveCameraArgs {
    /// On a rig that is not simulated: a folder another program writes the
    /// camera's frames into (e.g. `emulate --camera-dir`).
    #[arg(long, value_name = "DIR", conflicts_with = "device")]
    pub camera_dir: Option<PathBuf>,
    /// On a rig that is not simulated: a webcam (`/dev/videoN`, `camera:N`).
    #[arg(long, value_name = "DEV")]
    pub device: Option<String>,
}

impl LiveCameraArgs {
    /// The camera for `ctx`'s rig: none on the simulated rig (its camera
    /// is the world's), one required on any other.
    pub fn input(&self, ctx: &Ctx) -> anyhow::Result<Option<LiveInput>> {
        let live = live_input(&self.camera_dir, &self.device);
        match (&live, ctx.is_sim()) {
            (Some(_), true) => bail!(
                "--camera-dir and --device are for a rig that is not simulated; the simulated rig's camera is the world's"
            ),
            (None, false) => bail!(
                "calibrate on {}: a camera is needed: --camera-dir DIR (a folder another program writes frames into) or --device /dev/videoN (a webcam)",
                ctx.global.rig
            ),
            _ => Ok(live),
        }
    }
}

/// Fire `launches` balls on `ctx`'s rig and track them through `input`.
fn observe(ctx: &Ctx, launches: u32, input: LiveInput) -> anyhow::Result<Vec<ObservedLaunch>> {
    let p = &ctx.profile.profile;
    let what = describe_input(&input);
    let mut cam = LiveStrikeCamera::open_with(p, input, HostClock::new(|_| None), None)
        .with_context(|| what.clone())?;
    let mut rig = super::super::make_rig(ctx)?;
    cam.set_clock(rig.host_clock());
    let stop = || ballstriker::signals::pending().is_some();
    let mut progress = |done: u32, of: u32| tracing::info!("calibration launch {done} of {of}");
    let obs = observe_launches(p, rig.as_mut(), &mut cam, launches, &mut progress, &stop)
        .with_context(|| format!("on {} with {what}", ctx.global.rig))?;
    Ok(obs)
}

fn tracked(obs: &[ObservedLaunch]) -> Value {
    json!(obs
        .iter()
        .map(|l| json!({
            "launch_event_s": l.launch_event_s,
            "frames": l.frames,
            "detections": l.detections,
            "track_points": l.points.len(),
        }))
        .collect::<Vec<_>>())
}

pub fn latency(ctx: &Ctx, launches: u32, input: LiveInput, save: bool) -> CmdResult {
    let p = &ctx.profile.profile;
    let obs = observe(ctx, launches, input)?;
    let fit = latency_from(p, &obs)?;
    let mut out = json!({
        "rig": ctx.global.rig,
        "latency_s": fit.latency_s,
        "latency_sigma_s": fit.latency_sigma_s,
        "latency_ci95_s": [fit.latency_s - 1.96 * fit.latency_sigma_s, fit.latency_s + 1.96 * fit.latency_sigma_s],
        "launches": fit.launches_used,
        "points": fit.points_used,
        "per_launch_spread_s": fit.per_launch_spread_s,
        "residual_rms_m": fit.residual_rms_m,
        "profile_latency_s": p.camera.latency_s,
        "observed": tracked(&obs),
        "note": "the board's launch event to the frames' stamps less the capture: a launcher that fires late after its event, and any bias of the host's estimate of the device clock, read as latency (the strike wants their sum)",
    });
    if save {
        let ci = [
            fit.latency_s - 1.96 * fit.latency_sigma_s,
            fit.latency_s + 1.96 * fit.latency_sigma_s,
        ];
        out["saved"] = super::save_profile_values(
            ctx,
            Step::Latency,
            &[("camera.latency_s", fit.latency_s)],
            &[("camera.latency_s", ci)],
        )?;
    }
    let text = format!(
        "camera latency {:.2} ms ± {:.2} ms from {} of {launches} launches on {} (spread between launches {:.2} ms; profile says {:.2} ms){}",
        fit.latency_s * 1e3,
        fit.latency_sigma_s * 1e3,
        fit.launches_used,
        ctx.global.rig,
        fit.per_launch_spread_s * 1e3,
        p.camera.latency_s * 1e3,
        if save { "; saved camera.latency_s" } else { "" }
    );
    Ok(Output::new(out, text))
}

pub fn drag(ctx: &Ctx, launches: u32, input: LiveInput, save: bool) -> CmdResult {
    let p = &ctx.profile.profile;
    let obs = observe(ctx, launches, input)?;
    let d = drag_from(p, &obs)?;
    let [lo, hi] = d.ci95();
    let mut out = json!({
        "rig": ctx.global.rig,
        "drag_coefficient": d.drag_coefficient,
        "drag_coefficient_ci95": [lo, hi],
        "drag_coefficient_sigma": d.drag_coefficient_sigma,
        "k_per_m": d.fit.k_per_m,
        "height_scale": d.fit.height_scale,
        "height_scale_sigma": d.fit.height_scale_sigma,
        "camera_distance_m": d.camera_distance_m,
        "camera_distance_ci95_m": d.camera_distance_ci95_m,
        "launches": d.fit.launches_used,
        "points": d.fit.points_used,
        "residual_rms_m": d.fit.residual_rms_m,
        "profile_drag_coefficient": p.ball.drag_coefficient,
        "observed": tracked(&obs),
    });
    if save {
        out["saved"] = super::save_profile_values(
            ctx,
            Step::Drag,
            &d.values(),
            &[
                ("ball.drag_coefficient", [lo, hi]),
                ("camera.distance_m", d.camera_distance_ci95_m),
            ],
        )?;
    }
    let text = format!(
        "drag coefficient {:.4} (95 % CI {lo:.4}–{hi:.4}) and height scale {:.4} ± {:.4} from {} of {launches} launches on {}; profile says {:.4}{}",
        d.drag_coefficient,
        d.fit.height_scale,
        d.fit.height_scale_sigma,
        d.fit.launches_used,
        ctx.global.rig,
        p.ball.drag_coefficient,
        if save { "; saved ball.drag_coefficient and camera.distance_m" } else { "" }
    );
    Ok(Output::new(out, text))
}

/// A ball resting on the tube's mouth, seen by the live camera: the last
/// `frames` frames of a camera folder, or `frames` new ones from a webcam.
pub fn launch_point(ctx: &Ctx, frames: u64, input: LiveInput, save: bool) -> CmdResult {
    let p = &ctx.profile.profile;
    let what = describe_input(&input);
    let mut source: Box<dyn FrameSource> = match &input {
        LiveInput::Folder(dir) => Box::new(
            ImageFolderSource::open(dir, None, p.camera.frame_rate_hz)
                .with_context(|| what.clone())?
                .last(frames as usize),
        ),
        LiveInput::Device(dev) => Box::new(
            CameraSource::open(
                dev,
                ballstriker::vision::camera::CameraRequest::from_profile(&p.camera),
            )
            .with_context(|| what.clone())?,
        ),
    };
    let r = read_resting_ball(p, source.as_mut(), frames).with_context(|| what.clone())?;
    let mut out = json!({
        "rig": ctx.global.rig,
        "height_offset_m": r.height_offset_m,
        "lateral_offset_m": r.lateral_offset_m,
        "frames": r.frames,
        "detected": r.detected,
        "camera_center_height_m": r.center_height_m,
        "camera_center_height_ci95_m": r.center_height_ci95_m,
        "profile_center_height_m": r.profile_center_height_m,
    });
    if save {
        let ci: Vec<(&'static str, [f64; 2])> = r
            .center_height_ci95_m
            .map(|ci| ("camera.center_height_m", ci))
            .into_iter()
            .collect();
        out["saved"] = super::save_profile_values(
            ctx,
            Step::LaunchPoint,
            &[("camera.center_height_m", r.center_height_m)],
            &ci,
        )?;
    }
    let text = format!(
        "launch point reads {:+.1} mm high ({} of {} frames from {what}): camera.center_height_m {:.4} m (profile {:.4} m){}",
        r.height_offset_m * 1e3,
        r.detected,
        r.frames,
        r.center_height_m,
        r.profile_center_height_m,
        if save { "; saved" } else { "" }
    );
    Ok(Output::new(out, text))
}
