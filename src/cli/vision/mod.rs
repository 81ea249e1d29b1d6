//! `vision` and `calibrate`: the ball detector and camera calibration, headless.

mod adaptive;
mod args;
mod log;
pub mod on_rig;
mod paddle;
mod two;
mod view;

pub use args::{DetectorKind, VisionArgs};

use super::report_vision::{SimVisionReport, TwoCameraVisionReport};
use super::{parse_pair, CmdResult, Ctx, Output};
use adaptive::{adaptive_of, calibrate_background};
use anyhow::{bail, Context};
use args::roi_half_width_m;
use ballstriker::checklist::{Outcome, Step, StepRecord};
use ballstriker::sim::eval::{run_sim, SceneChange, SimRunOptions};
use ballstriker::sim::eval_two::run_sim_two;
use ballstriker::sim::launch_calib::{self, LaunchCalibError, LaunchSource};
use ballstriker::vision::calib::{calibrate_grid_folder, GridOptions, RulerCalibration};
use ballstriker::vision::worker::WorkerOptions;
use ballstriker::vision::Calibration;
use clap::Subcommand;
use serde_json::{json, Value};
use std::path::PathBuf;
use view::{prepare_view, ViewInput};

/// How `calibrate latency` measures.
#[derive(clap::ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum LatencyMethod {
    /// A marker on the paddle's face swung through the view, against the encoders.
    Paddle,
    /// The rig's launch events against the tracks' fitted launch times
    /// (reads the launcher's firing delay as latency too).
    Launches,
}

#[derive(Subcommand, Debug)]
pub enum CalibrateCmd {
    /// The calibration checklist: each step's state (never, fresh, stale,
    /// failed) with its reason, from the records kept beside the profile.
    /// Given a camera, the saved background is compared with a few frames
    /// of its view now, and is stale when the view has changed.
    Status {
        /// Compare the saved background with the simulated world's camera
        /// (the simulated rig).
        #[arg(long, conflicts_with_all = ["camera_dir", "device"])]
        sim: bool,
        /// On a rig that is not simulated: compare the saved background with
        /// frames from this folder (another program writes the camera's
        /// frames into it).
        #[arg(long, value_name = "DIR", conflicts_with = "device")]
        camera_dir: Option<PathBuf>,
        /// On a rig that is not simulated: compare the saved background with
        /// this webcam's frames (`/dev/videoN`, `camera:N`).
        #[arg(long, value_name = "DEV")]
        device: Option<String>,
    },
    /// Run the checklist's steps in order (host check, background, camera
    /// scale, launch point, drag, latency, friction pan and tilt, controller
    /// check, test strikes), each on what the ones before it saved; stops at
    /// the first that fails, naming it (exit 1).
    All {
        /// Start at this step (see `calibrate status` for the names).
        #[arg(long, value_name = "STEP")]
        from: Option<String>,
        /// Only these steps, comma-separated.
        #[arg(long, value_name = "STEP,...")]
        only: Option<String>,
        /// Save each step's values into the profile (the rig's own, never a
        /// shipped one), each with a backup.
        #[arg(long)]
        save: bool,
        /// On a rig that is not simulated, the camera the launch point, drag
        /// and latency steps watch (the steps a technician does by hand —
        /// background, camera scale, test strikes — are listed, not run).
        #[command(flatten)]
        camera: on_rig::LiveCameraArgs,
    },
    /// The report for the lab book: `report.md` (each step's state and
    /// values with their intervals, beside the profile's) and each step's
    /// plots as PNGs, from the records kept beside the profile.
    Report {
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
    },
    /// Do the intervals cover the truth? On the simulated rig, each step
    /// with a truth (launch point, drag, latency, pan and tilt friction) run
    /// as `calibrate all` runs it, on each seed's world, and each value's
    /// 95 % interval set beside the world's value: covered seeds per key.
    /// Saves nothing.
    Coverage {
        /// Seeds: A-B (inclusive) or A,B,C.
        #[arg(long, default_value = "101-120", value_name = "A-B|A,B,...")]
        seeds: String,
        /// Only these steps, comma-separated (the steps they rest on still
        /// run first, unreported).
        #[arg(long, value_name = "STEP,...")]
        only: Option<String>,
        /// Launches of the drag and latency steps.
        #[arg(long, default_value_t = 10, allow_negative_numbers = true, value_parser = crate::cli::parse_u32)]
        launches: u32,
    },
    /// Two-point ruler: p1 is the launch point, p2 straight above it at D metres.
    Ruler {
        #[arg(long, allow_hyphen_values = true)]
        p1: String,
        #[arg(long, allow_hyphen_values = true)]
        p2: String,
        #[arg(long, allow_hyphen_values = true)]
        distance_m: f64,
        #[arg(long)]
        out: PathBuf,
    },
    /// Dot-grid calibration with lens distortion.
    Grid {
        #[arg(long)]
        images: PathBuf,
        #[arg(long, allow_negative_numbers = true, value_parser = crate::cli::parse_u32)]
        cols: u32,
        #[arg(long, allow_negative_numbers = true, value_parser = crate::cli::parse_u32)]
        rows: u32,
        #[arg(long, allow_hyphen_values = true)]
        spacing_m: f64,
        #[arg(long)]
        out: PathBuf,
        /// The launch point in the first image (X,Y pixels); default: the grid's first dot.
        #[arg(long, allow_hyphen_values = true)]
        origin_px: Option<String>,
    },
    /// The camera's latency: when each frame was really taken. By default
    /// from a marker on the paddle's face swung through the view, against
    /// the encoders (`--method paddle`; on a real rig, fix a ball to the
    /// face's centre first); or from the rig's launch events against the
    /// launch times fitted to the tracks (`--method launches`), which reads
    /// the launcher's delay after its event as latency too.
    Latency {
        #[arg(long, value_enum, default_value_t = LatencyMethod::Paddle)]
        method: LatencyMethod,
        /// Paddle sweeps (`--method paddle`), 2 s each.
        #[arg(long, default_value_t = 5, allow_negative_numbers = true, value_parser = crate::cli::parse_u32)]
        sweeps: u32,
        /// Launches (`--method launches`).
        #[arg(long, default_value_t = 10, allow_negative_numbers = true, value_parser = crate::cli::parse_u32)]
        launches: u32,
        /// Write camera.latency_s into the profile (atomic, comments kept).
        #[arg(long)]
        save: bool,
        #[command(flatten)]
        camera: on_rig::LiveCameraArgs,
    },
    /// Where the launch point really is in the camera's view: a ball resting
    /// on the tube's mouth, detected over several frames; corrects
    /// camera.center_height_m (a height error there shifts every predicted
    /// crossing by the time the ball takes to fall through it).
    LaunchPoint {
        #[arg(long, default_value_t = 30, allow_negative_numbers = true, value_parser = crate::cli::parse_u64)]
        frames: u64,
        /// Write camera.center_height_m into the profile (atomic, comments kept).
        #[arg(long)]
        save: bool,
        #[command(flatten)]
        camera: on_rig::LiveCameraArgs,
    },
    /// A background for the adaptive detector: frames with no ball in view
    /// (the per-pixel median and each pixel's noise), saved into a folder
    /// for `vision --background`, and recorded as the checklist's
    /// background step (the folder `calibrate status` compares with the
    /// camera's view).
    Background {
        /// A video, image folder or camera looking at the empty scene.
        #[arg(long, conflicts_with = "sim")]
        input: Option<String>,
        /// Timestamps CSV for an image folder (unused, accepted for symmetry).
        #[arg(long)]
        timestamps: Option<PathBuf>,
        /// The simulated rig's camera with no ball.
        #[arg(long)]
        sim: bool,
        /// Frames to read (they are spread evenly; at most 31 are kept).
        #[arg(long, default_value_t = 30, allow_negative_numbers = true, value_parser = crate::cli::parse_u64)]
        frames: u64,
        /// Folder to write background.png, noise.png and background.json into.
        #[arg(long)]
        out: PathBuf,
    },
    /// The ball's drag coefficient, from whole tracked flights.
    Drag {
        #[arg(long, default_value_t = 10, allow_negative_numbers = true, value_parser = crate::cli::parse_u32)]
        launches: u32,
        /// Write ball.drag_coefficient and camera.distance_m into the
        /// profile (atomic, comments kept), and camera.center_height_m in
        /// proportion to the distance when the launch point set it (the
        /// launch point carried to the new distance).
        #[arg(long)]
        save: bool,
        #[command(flatten)]
        camera: on_rig::LiveCameraArgs,
    },
}

fn opt_num(v: f64) -> Value {
    if v.is_finite() {
        json!(v)
    } else {
        Value::Null
    }
}

/// FFmpeg (inside OpenCV's video reader) prints its own complaints about a
/// file it cannot parse; the command reports the failure itself, in one
/// line. Only panics get through (AV_LOG_PANIC = 0) unless the user set the
/// level. Called before any thread that could read the environment starts.
fn quiet_ffmpeg() {
    if std::env::var_os("OPENCV_FFMPEG_LOGLEVEL").is_none() {
        std::env::set_var("OPENCV_FFMPEG_LOGLEVEL", "0");
    }
}

pub fn run(ctx: &Ctx, a: &VisionArgs) -> CmdResult {
    let roi_half_width_m = roi_half_width_m(ctx, a)?;
    let max_queue = ballstriker::vision::saver::MAX_SAVE_QUEUE;
    if !(1..=max_queue).contains(&a.save_queue) {
        bail!(
            "--save-queue must be 1..={max_queue} frames (each queued frame is a whole image in memory), got {}",
            a.save_queue
        );
    }
    quiet_ffmpeg();
    if a.sim {
        if a.timestamps.is_some() || a.calib.is_some() {
            bail!("--sim uses the profile's camera: --timestamps and --calib do not apply");
        }
        if a.timestamps2.is_some() || a.calib2.is_some() || a.background2.is_some() {
            bail!("--sim uses the profile's cameras: --timestamps2, --calib2 and --background2 do not apply");
        }
        if a.background.is_some() {
            bail!("--sim learns its background from the simulated scene with no ball: --background does not apply");
        }
        return run_simulated(ctx, a, roi_half_width_m);
    }
    let device_input = match a.device.as_deref() {
        Some(d) => Some(
            ballstriker::vision::camera::camera_node(d)
                .map(|(_, node)| node.display().to_string())
                .with_context(|| {
                    format!(
                        "--device '{}' is not a camera index or /dev/videoN",
                        ballstriker::inputs::clip(d)
                    )
                })?,
        ),
        None => None,
    };
    let Some(input) = a.input.as_deref().or(device_input.as_deref()) else {
        if a.input2.is_some() {
            bail!(
                "--input2 is the second camera: it needs --input PATH or --device N for the first"
            );
        }
        bail!(
            "vision needs --input PATH (video, image folder or /dev/videoN), --device N or --sim"
        );
    };
    let first = ViewInput {
        flag: if a.input.is_some() {
            "--input"
        } else {
            "--device"
        },
        input: input.to_string(),
        timestamps: a.timestamps.clone(),
        calib: a.calib.clone(),
        background: a.background.clone(),
        save_frames: a.save_frames.clone(),
        roi_half_width_m: a.roi_half_width_m,
    };
    match (a.cameras, &a.input2) {
        (1, None) => {}
        (1 | 2, Some(input2)) => {
            let second = ViewInput {
                flag: "--input2",
                input: input2.clone(),
                timestamps: a.timestamps2.clone(),
                calib: a.calib2.clone(),
                background: a.background2.clone(),
                save_frames: a.save_frames.as_ref().map(|d| d.join("camera2")),
                roi_half_width_m: a.roi_half_width_m,
            };
            return two::run_two(ctx, a, first, second);
        }
        (2, None) => bail!(
            "--cameras 2 needs the second camera's footage: --input2 PATH|/dev/videoN (or --sim for the simulated rig's two cameras)"
        ),
        (n, _) => bail!("--cameras must be 1 or 2, got {n}"),
    }
    for (flag, set) in [
        ("--timestamps2", a.timestamps2.is_some()),
        ("--calib2", a.calib2.is_some()),
        ("--background2", a.background2.is_some()),
    ] {
        if set {
            bail!("{flag} is for the second camera: it needs --input2");
        }
    }
    let (report, _, _) = prepare_view(ctx, a, &ctx.profile.profile, &first)?.run()?;
    Output::report(&report)
}

/// Frames of the empty simulated scene a background is learnt from.
const SIM_BACKGROUND_FRAMES: u64 = 15;

fn run_simulated(ctx: &Ctx, a: &VisionArgs, roi_half_width_m: f64) -> CmdResult {
    if a.launches == 0 || a.launches > 1000 {
        bail!("--launches must be in 1..=1000, got {}", a.launches);
    }
    let p = &ctx.profile.profile;
    let opts = SimRunOptions {
        launches: a.launches,
        seed: ctx.seed(),
        world: Some(ctx.world()?),
        roi_half_width_m,
        threshold_low: a.threshold_low,
        worker: WorkerOptions {
            save_frames: a.save_frames.clone(),
            save_queue: a.save_queue.max(1),
            ..WorkerOptions::for_camera(&p.camera)
        },
        adaptive: adaptive_of(a)?,
        background_frames: SIM_BACKGROUND_FRAMES,
        scene: SceneChange::default(),
    };
    match a.cameras {
        1 => {}
        2 => {
            let score = run_sim_two(p, &opts)?;
            return Output::report(&TwoCameraVisionReport::of(&score, &opts));
        }
        n => bail!("--cameras must be 1 or 2, got {n}"),
    }
    let score = run_sim(p, &opts)?;
    Output::report(&SimVisionReport::of(&score, &opts))
}

/// Where the calibration launches come from: the simulated rig's world.
fn launch_source(ctx: &Ctx, launches: u32) -> anyhow::Result<LaunchSource> {
    if !launch_calib::LAUNCHES.contains(&launches) {
        bail!("{}", LaunchCalibError::Launches(launches));
    }
    if !ctx.is_sim() {
        bail!("--rig {}: {}", ctx.global.rig, launch_calib::NEEDS_SIM_RIG);
    }
    Ok(LaunchSource {
        world: ctx.world()?,
        seed: ctx.seed(),
        launches,
    })
}

/// Write calibrated values into the profile file (validated, atomic,
/// comments kept); what was saved, for the command's JSON.
fn save_profile_values(
    ctx: &Ctx,
    step: Step,
    values: &[(&'static str, f64)],
    ci95: &[(&'static str, [f64; 2])],
) -> anyhow::Result<Value> {
    let note = format!(
        "calibrate {} on {}, {}",
        step.name(),
        ctx.global.rig,
        ballstriker::export::runlog::local_date()
    );
    // A new camera distance carries the launch point measured at the old.
    let records_before = ballstriker::checklist::records_path(ctx.profile.path.as_deref())
        .ok()
        .and_then(|p| ballstriker::checklist::Records::load(&p).ok())
        .unwrap_or_default();
    let carry = ballstriker::checklist::Carry::for_save(
        step,
        &ctx.profile,
        &records_before,
        values.iter().copied(),
    );
    let edited = ballstriker::profile::ProfileEdit::new()
        .set_all(
            values
                .iter()
                .copied()
                .chain(carry.as_ref().map(|c| c.value())),
        )
        .noting(note)
        .save(ctx.profile.path.as_deref())?;
    eprintln!("{}", edited.describe());
    // The step's record beside the profile, against the file as saved.
    let saved = ballstriker::profile::load(&edited.path.display().to_string(), &[])?;
    if let Some(c) = &carry {
        eprintln!("{}", c.describe());
        ballstriker::checklist::record(
            Some(&edited.path),
            c.record(&ctx.global.rig, &saved, step),
        )?;
    }
    let mut rec = StepRecord::now(step, &ctx.global.rig, &saved, Outcome::Ok)
        .with_values(values.iter().copied());
    for (k, ci) in ci95 {
        rec = rec.with_ci95(k, *ci);
    }
    for c in &edited.changes {
        if let Some(o) = c.old {
            rec.previous.insert(c.key.clone(), o);
        }
    }
    let records = ballstriker::checklist::record(Some(&edited.path), rec)?;
    let saved_values: serde_json::Map<String, Value> = values
        .iter()
        .map(|(k, v)| (k.to_string(), json!(v)))
        .collect();
    let mut out = edited.to_json();
    out["values"] = Value::Object(saved_values);
    out["records"] = json!(records.display().to_string());
    if let Some(c) = &carry {
        out["carried"] = json!({
            "step": Step::LaunchPoint.name(),
            "camera.distance_m": c.distance_m,
            "camera.center_height_m": c.center_height_m,
        });
    }
    Ok(out)
}

fn calibrate_latency(ctx: &Ctx, launches: u32, save: bool) -> CmdResult {
    let src = launch_source(ctx, launches)?;
    let p = &ctx.profile.profile;
    let cal = launch_calib::calibrate_latency(p, &src, &mut ballstriker::vision::never_stop)?;
    let fit = cal.fit;
    let mut out = json!({
        "latency_s": fit.latency_s,
        "latency_sigma_s": fit.latency_sigma_s,
        "launches": fit.launches_used,
        "points": fit.points_used,
        "per_launch_spread_s": fit.per_launch_spread_s,
        "residual_rms_m": fit.residual_rms_m,
        "profile_latency_s": cal.profile_latency_s,
        "truth_latency_s": cal.truth_latency_s,
        "truth_fire_delay_s": src.world.truth(p).launcher_fire_delay_s,
    });
    if save {
        let ci = [
            fit.latency_s - 1.96 * fit.latency_sigma_s,
            fit.latency_s + 1.96 * fit.latency_sigma_s,
        ];
        out["saved"] = save_profile_values(
            ctx,
            Step::Latency,
            &cal.values(),
            &[("camera.latency_s", ci)],
        )?;
    }
    let text = format!(
        "camera latency {:.2} ms ± {:.2} ms from {} launches (spread between launches {:.2} ms; profile says {:.2} ms; simulated world's truth {:.2} ms){}",
        fit.latency_s * 1e3,
        fit.latency_sigma_s * 1e3,
        fit.launches_used,
        fit.per_launch_spread_s * 1e3,
        cal.profile_latency_s * 1e3,
        cal.truth_latency_s * 1e3,
        if save { "; saved camera.latency_s" } else { "" }
    );
    Ok(Output::new(out, text))
}

fn calibrate_launch_point(ctx: &Ctx, frames: u64, save: bool) -> CmdResult {
    if !(3..=10_000).contains(&frames) {
        bail!("--frames must be in 3..=10000, got {frames}");
    }
    if !ctx.is_sim() {
        bail!(
            "--rig {}: on a real rig, rest a ball on the tube's mouth and run `vision --input CAMERA` on it (see the README); this build runs it on the simulated rig",
            ctx.global.rig
        );
    }
    let p = &ctx.profile.profile;
    let r = launch_calib::read_launch_point(p, ctx.world()?.as_ref(), frames, ctx.seed())?;
    let (h0, center_height_m) = (r.height_offset_m, r.center_height_m);
    let mut out = json!({
        "height_offset_m": h0,
        "lateral_offset_m": r.lateral_offset_m,
        "frames": frames,
        "detected": r.detected,
        "camera_center_height_m": center_height_m,
        "camera_center_height_ci95_m": r.center_height_ci95_m,
        "profile_center_height_m": p.camera.center_height_m,
    });
    if save {
        let ci: Vec<(&'static str, [f64; 2])> = r
            .center_height_ci95_m
            .map(|ci| ("camera.center_height_m", ci))
            .into_iter()
            .collect();
        out["saved"] = save_profile_values(
            ctx,
            Step::LaunchPoint,
            &[("camera.center_height_m", center_height_m)],
            &ci,
        )?;
    }
    let text = format!(
        "launch point reads {:+.1} mm high ({} of {frames} frames): camera.center_height_m {:.4} m (profile {:.4} m){}",
        h0 * 1e3,
        r.detected,
        center_height_m,
        p.camera.center_height_m,
        if save { "; saved" } else { "" }
    );
    Ok(Output::new(out, text))
}

fn calibrate_drag(ctx: &Ctx, launches: u32, save: bool) -> CmdResult {
    let src = launch_source(ctx, launches)?;
    let p = &ctx.profile.profile;
    let cal = launch_calib::calibrate_drag(p, &src, &mut ballstriker::vision::never_stop)?;
    let fit = &cal.fit;
    let (cd, cd_sigma) = (cal.drag_coefficient, cal.drag_coefficient_sigma);
    let mut out = json!({
        "drag_coefficient": cd,
        "drag_coefficient_ci95": cal.ci95(),
        "drag_coefficient_sigma": cd_sigma,
        "k_per_m": fit.k_per_m,
        "height_scale": fit.height_scale,
        "height_scale_sigma": fit.height_scale_sigma,
        "launches": fit.launches_used,
        "points": fit.points_used,
        "residual_rms_m": fit.residual_rms_m,
        "profile_drag_coefficient": p.ball.drag_coefficient,
    });
    // Calibration runs are on the simulated rig: its world's truth.
    out["truth_drag_coefficient"] = json!(cal.truth_drag_coefficient);
    out["truth_note"] = json!("the world's drag per unit mass, as a coefficient at the profile's ball mass (what a track fit recovers); the world ball's own coefficient is world_drag_coefficient");
    out["world_drag_coefficient"] = json!(cal.world_drag_coefficient);
    out["camera_distance_m"] = json!(cal.camera_distance_m);
    out["camera_distance_ci95_m"] = json!(cal.camera_distance_ci95_m);
    if save {
        out["saved"] = save_profile_values(
            ctx,
            Step::Drag,
            &cal.values(),
            &[
                ("ball.drag_coefficient", cal.ci95()),
                ("camera.distance_m", cal.camera_distance_ci95_m),
            ],
        )?;
    }
    let text = format!(
        "drag coefficient {cd:.4} (95 % CI {:.4}–{:.4}) and height scale {:.4} ± {:.4} (gravity as the ruler) from {} launches, {} points, residual {:.2} mm; profile says {:.4}; simulated world's truth {:.4}{}",
        cal.ci95()[0],
        cal.ci95()[1],
        fit.height_scale,
        fit.height_scale_sigma,
        fit.launches_used,
        fit.points_used,
        fit.residual_rms_m * 1e3,
        p.ball.drag_coefficient,
        cal.truth_drag_coefficient,
        if save { "; saved ball.drag_coefficient and camera.distance_m (and the launch point carried, when it set the height)" } else { "" }
    );
    Ok(Output::new(out, text))
}

/// A step run before one it rests on is fresh: which should come first,
/// and why (said on stderr and in the JSON, the step still runs).
fn order_warning(ctx: &Ctx, step: Step) -> Option<String> {
    use ballstriker::checklist::{records_path, should_come_first, status, Records};
    let path = records_path(ctx.profile.path.as_deref()).ok()?;
    let records = Records::load(&path).ok()?;
    let now = time::OffsetDateTime::now_utc().unix_timestamp_nanos() as f64 * 1e-9;
    let why = should_come_first(&status(&ctx.profile, &records, now), step)?;
    eprintln!("warning: {why}");
    Some(why)
}

/// The background step as the console runs it: learnt from the simulated
/// camera into `out`, not recorded (the console records it when accepted).
pub(crate) fn sim_background_unrecorded(ctx: &Ctx, out: &std::path::Path) -> CmdResult {
    calibrate_background(ctx, None, None, true, 30, out, false)
}

/// The camera `calibrate status` compares the saved background with, if
/// one is given: the world's (`--sim`, the simulated rig) or a real one.
fn status_camera(
    ctx: &Ctx,
    sim: bool,
    camera_dir: &Option<PathBuf>,
    device: &Option<String>,
) -> anyhow::Result<Option<super::checklist::ViewCamera>> {
    use super::checklist::ViewCamera;
    let live = super::strike::live_input(camera_dir, device);
    match (sim, live, ctx.is_sim()) {
        (false, None, _) => Ok(None),
        (true, _, true) => Ok(Some(ViewCamera::Sim)),
        (true, _, false) => bail!(
            "--sim: the simulated rig's camera; on {} give its camera (--camera-dir DIR or --device DEV)",
            ctx.global.rig
        ),
        (false, Some(_), true) => bail!(
            "--camera-dir and --device are for a rig that is not simulated; the simulated rig's camera is the world's (--sim)"
        ),
        (false, Some(live), false) => Ok(Some(ViewCamera::Live(live))),
    }
}

/// `calibrate status`.
fn calibrate_status(ctx: &Ctx, camera: Option<super::checklist::ViewCamera>) -> CmdResult {
    use ballstriker::checklist::{apply_background_view, records_path, status, Records};
    let path = records_path(ctx.profile.path.as_deref())?;
    let records = Records::load(&path)?;
    let now = time::OffsetDateTime::now_utc().unix_timestamp_nanos() as f64 * 1e-9;
    let mut rows = status(&ctx.profile, &records, now);
    let view = camera
        .as_ref()
        .and_then(|c| super::checklist::background_view(ctx, &records, c));
    if let Some(v) = &view {
        apply_background_view(&mut rows, v);
    }
    let mut text = format!(
        "calibration of {} (records {}):\n",
        ctx.profile.source,
        path.display()
    );
    for (i, r) in rows.iter().enumerate() {
        let state = serde_json::to_value(&r.state)
            .ok()
            .and_then(|v| v.as_str().map(str::to_string))
            .unwrap_or_default();
        text.push_str(&format!(
            "{:>2}. {:<34} {:<6} {}\n",
            i + 1,
            r.title,
            state,
            r.reason
        ));
    }
    match (&camera, &view) {
        (Some(_), None) => text.push_str(
            "view: no saved background recorded to compare with the camera's (`calibrate background --out DIR`)\n",
        ),
        (_, Some(ballstriker::checklist::BackgroundView::Compared { found, differs })) => {
            text.push_str(&format!(
                "view: {} the saved background: {found}\n",
                if *differs { "differs from" } else { "matches" }
            ))
        }
        (_, Some(ballstriker::checklist::BackgroundView::NoCamera(why))) => text.push_str(&format!(
            "view: the camera gave no frames to compare ({why}); the background's state is by its records only\n"
        )),
        _ => {}
    }
    if let Some(next) = rows
        .iter()
        .find(|r| r.state != ballstriker::checklist::State::Fresh)
    {
        text.push_str(&format!("next: {} ({})", next.step.name(), next.command));
    } else {
        text.push_str("every step is fresh");
    }
    let mut out = json!({
        "profile": ctx.profile.source,
        "records": path.display().to_string(),
        "steps": rows,
    });
    if camera.is_some() {
        // Null: no background recorded to compare.
        out["view"] = json!(view);
    }
    Ok(Output::new(out, text))
}

pub fn calibrate(ctx: &Ctx, c: &CalibrateCmd) -> CmdResult {
    match c {
        CalibrateCmd::Status {
            sim,
            camera_dir,
            device,
        } => {
            let camera = status_camera(ctx, *sim, camera_dir, device)?;
            calibrate_status(ctx, camera)
        }
        CalibrateCmd::Report { out } => super::checklist::report(ctx, out),
        CalibrateCmd::Coverage {
            seeds,
            only,
            launches,
        } => super::checklist::coverage(ctx, seeds, only.as_deref(), *launches),
        CalibrateCmd::All {
            from,
            only,
            save,
            camera,
        } => {
            // Checked once here (a camera on the simulated rig, or none on
            // a real one), then handed to each step that watches launches.
            let live = camera.input(ctx)?;
            let camera_args: Vec<String> = match (&camera.camera_dir, &camera.device) {
                (Some(d), _) => vec!["--camera-dir".into(), d.display().to_string()],
                (None, Some(d)) => vec!["--device".into(), d.clone()],
                (None, None) => Vec::new(),
            };
            debug_assert_eq!(live.is_some(), !camera_args.is_empty());
            super::checklist::all(ctx, from.as_deref(), only.as_deref(), *save, &camera_args)
        }
        CalibrateCmd::Latency {
            method,
            sweeps,
            launches,
            save,
            camera,
        } => {
            let live = camera.input(ctx)?;
            let warning = order_warning(ctx, Step::Latency);
            let mut out = match (method, live) {
                (LatencyMethod::Paddle, live) => paddle::latency(ctx, *sweeps, live, *save),
                (LatencyMethod::Launches, Some(live)) => {
                    on_rig::latency(ctx, *launches, live, *save)
                }
                (LatencyMethod::Launches, None) => calibrate_latency(ctx, *launches, *save),
            }?;
            out.json["order_warning"] = json!(warning);
            Ok(out)
        }
        CalibrateCmd::Drag {
            launches,
            save,
            camera,
        } => {
            let live = camera.input(ctx)?;
            let warning = order_warning(ctx, Step::Drag);
            let mut out = match live {
                Some(live) => on_rig::drag(ctx, *launches, live, *save),
                None => calibrate_drag(ctx, *launches, *save),
            }?;
            out.json["order_warning"] = json!(warning);
            Ok(out)
        }
        CalibrateCmd::Background {
            input,
            timestamps,
            sim,
            frames,
            out,
        } => calibrate_background(
            ctx,
            input.as_deref(),
            timestamps.as_deref(),
            *sim,
            *frames,
            out,
            true,
        ),
        CalibrateCmd::LaunchPoint {
            frames,
            save,
            camera,
        } => match camera.input(ctx)? {
            Some(live) => {
                if !(3..=10_000).contains(frames) {
                    bail!("--frames must be in 3..=10000, got {frames}");
                }
                on_rig::launch_point(ctx, *frames, live, *save)
            }
            None => calibrate_launch_point(ctx, *frames, *save),
        },
        CalibrateCmd::Ruler {
            p1,
            p2,
            distance_m,
            out,
        } => {
            let p1 = parse_pair(p1).map_err(|e| anyhow::anyhow!("--p1: {e}"))?;
            let p2 = parse_pair(p2).map_err(|e| anyhow::anyhow!("--p2: {e}"))?;
            let r = RulerCalibration::new(p1, p2, *distance_m)?;
            let cal = Calibration::Ruler(r);
            cal.save(out)?;
            let tilt_deg = r.up[0].atan2(-r.up[1]).to_degrees();
            Ok(Output::new(
                json!({
                    "kind": "ruler",
                    "out": out.display().to_string(),
                    "px_per_m": r.px_per_m,
                    "up": r.up,
                    "vertical_tilt_deg": tilt_deg,
                    "origin_px": r.p1_px,
                }),
                format!(
                    "ruler: {:.3} px/m, image vertical tilted {:.2}° ; saved {}",
                    r.px_per_m,
                    tilt_deg,
                    out.display()
                ),
            ))
        }
        CalibrateCmd::Grid {
            images,
            cols,
            rows,
            spacing_m,
            out,
            origin_px,
        } => {
            let origin_px = match origin_px {
                Some(s) => Some(parse_pair(s).map_err(|e| anyhow::anyhow!("--origin-px: {e}"))?),
                None => None,
            };
            let opts = GridOptions {
                cols: *cols,
                rows: *rows,
                spacing_m: *spacing_m,
                origin_px,
            };
            let rep = calibrate_grid_folder(images, &opts)?;
            rep.calibration.save(out)?;
            let Calibration::Camera(cc) = &rep.calibration else {
                bail!("grid calibration produced no camera model");
            };
            let i = cc.camera.intrinsics;
            Ok(Output::new(
                json!({
                    "kind": "grid",
                    "out": out.display().to_string(),
                    "rms_reprojection_px": rep.rms_reprojection_px,
                    "images_used": cc.images_used,
                    "images_rejected": rep.rejected,
                    "per_image_rms_px": rep.per_image_rms_px.iter().map(|(n, e)| json!({"image": n, "rms_px": e})).collect::<Vec<_>>(),
                    "fx_px": i.fx_px, "fy_px": i.fy_px, "cx_px": i.cx_px, "cy_px": i.cy_px,
                    "distortion": i.distortion,
                    "px_per_m_at_origin": opt_num(rep.px_per_m_at_origin),
                    "origin": if origin_px.is_some() { "origin_px" } else { "first grid dot" },
                }),
                format!(
                    "grid: {} images used ({} rejected), RMS reprojection {:.4} px, f = ({:.2}, {:.2}) px, c = ({:.2}, {:.2}) px, distortion {:?} ; saved {}",
                    cc.images_used,
                    rep.rejected.len(),
                    rep.rms_reprojection_px,
                    i.fx_px,
                    i.fy_px,
                    i.cx_px,
                    i.cy_px,
                    i.distortion,
                    out.display()
                ),
            ))
        }
    }
}
