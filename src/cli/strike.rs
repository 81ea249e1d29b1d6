//! `strike` (one strike on the current rig) and `sim strike` (Monte-Carlo
//! strikes on the simulated world).

use super::{maybe_plot, start_log, CmdResult, Ctx, Output};
use anyhow::{bail, Context};
use ballstriker::export::frames::{FrameLog, FRAMES_FILE};
use ballstriker::export::runlog::RunStatus;
use ballstriker::export::session::{strike_row, STRIKE_COLUMNS};
use ballstriker::export::telemetry::{TelemetryLog, TELEMETRY_FILE};
use ballstriker::sim::montecarlo::{monte_carlo, MonteCarloOptions};
use ballstriker::sim::score::{StrikeTruth, TapeMeasure};
use ballstriker::sim::strike_camera::{DualSimStrikeCamera, SimStrikeCamera, StrikeDetector};
use ballstriker::sim::world::World;
use ballstriker::strike::run::{run_strike, Feedback, StrikeDriver};
use ballstriker::strike::sequence::{AbortReason, TypedLanding};

/// One sample in ten of the 1 kHz loop: 100 Hz, as the other runs log.
const TELEMETRY_DECIMATION: u64 = 10;
use super::report_strike::{SimStrikeReport, StrikeFailure, StrikeOutcome, StrikeReport, Strikes};
use super::vision::DetectorKind;
use ballstriker::rig::HostClock;
use ballstriker::strike::camera::{Recorded, StrikeCamera};
use ballstriker::strike::corrections_file;
use ballstriker::strike::live_camera::{LiveInput, LiveStrikeCamera};
use ballstriker::strike::sequence::{Sequence, SequenceConfig};
use ballstriker::strike::{PlanError, Planner};
use clap::{Args, Subcommand};
use serde_json::json;
use std::path::{Path, PathBuf};
use std::sync::Arc;

#[derive(Args, Debug)]
pub struct StrikeArgs {
    /// Where the ball should land: metres from the launch point along the floor.
    #[arg(long, allow_negative_numbers = true)]
    pub target_m: Option<f64>,
    /// The landing as measured by hand: its range from the launch point
    /// along the target line, metres.
    #[arg(long, allow_negative_numbers = true)]
    pub landing_m: Option<f64>,
    /// The landing's offset across the target line as measured by hand
    /// (positive away from the pan axis), metres (with --landing-m).
    #[arg(long, allow_negative_numbers = true, requires = "landing_m")]
    pub lateral_m: Option<f64>,
    /// The learned corrections to use and update (JSON; default logs/strike-corrections.json).
    #[arg(long)]
    pub corrections: Option<PathBuf>,
    /// Start from no correction (the file is rewritten after the strike).
    #[arg(long)]
    pub reset_corrections: bool,
    /// A rig that is not simulated: the camera is a folder another program
    /// writes frames into (each new file in name order; `emulate --camera-dir`).
    #[arg(long, value_name = "DIR", conflicts_with = "device")]
    pub camera_dir: Option<PathBuf>,
    /// A rig that is not simulated: the camera is this webcam (/dev/videoN).
    #[arg(long, value_name = "DEVICE")]
    pub device: Option<String>,
    /// The simulated rig's cameras: 1 (the profile's [camera]) or 2 (also
    /// [camera2], whose reading of the radial offset the planner uses).
    #[arg(long, default_value_t = 1, allow_negative_numbers = true, value_parser = super::parse_u32)]
    pub cameras: u32,
    /// A live camera's background (a folder `calibrate background` wrote
    /// from its empty scene): the adaptive detector runs on it (any ball
    /// colour) instead of the report's fixed threshold.
    #[arg(long, value_name = "DIR")]
    pub background: Option<PathBuf>,
}

#[derive(Subcommand, Debug)]
pub enum SimCmd {
    /// Monte-Carlo strikes on the simulated world.
    Strike(SimStrikeArgs),
    /// Measure the rendered camera's detector over several worlds: what
    /// `sim strike --no-render` draws from (`[sim.detector]`).
    Detector(super::sim_detector::SimDetectorArgs),
}

#[derive(Args, Debug)]
pub struct SimStrikeArgs {
    #[arg(long, default_value_t = 200, allow_negative_numbers = true, value_parser = super::parse_u32)]
    pub launches: u32,
    #[arg(long, allow_negative_numbers = true)]
    pub target_m: Option<f64>,
    /// Cameras: 1 (the profile's [camera]) or 2 (also [camera2], whose reading of the radial offset the planner uses).
    #[arg(long, default_value_t = 1, allow_negative_numbers = true, value_parser = super::parse_u32)]
    pub cameras: u32,
    /// Skip rendering and detection: the true image centroid plus the rendered detector's error as
    /// `sim detector` measured it (the profile's [sim.detector]: bias, noise, misses).
    #[arg(long)]
    pub no_render: bool,
    /// The detector rendered frames go through: `adaptive` (learnt background and colour, noise threshold, a window that follows the ball) or `fixed` (the report's per-channel threshold).
    #[arg(long, value_enum, default_value_t = DetectorKind::Adaptive)]
    pub detector: DetectorKind,
    /// Plan every strike without the learned corrections.
    #[arg(long)]
    pub no_feedback: bool,
    /// Strikes counted as the learning phase (not in the after-feedback RMS).
    #[arg(long, default_value_t = 20, allow_negative_numbers = true, value_parser = super::parse_u32)]
    pub learn_strikes: u32,
    /// Stall the host's strike thread this long (ms) at a random moment of
    /// each strike, with the board's 20 ms watchdog set: a swing committed
    /// to the rig runs to its end; a stall before the commit aborts the
    /// strike at zero torque.
    #[arg(long, value_name = "MS", allow_negative_numbers = true)]
    pub host_stall_ms: Option<f64>,
    /// With `--rig emulator` and `--host-stall-ms`: stall the whole host
    /// process (stopped and continued by a child, as a machine too busy to
    /// run it would), not only its strike thread: the link goes silent as
    /// well, so the board's watchdog acts on a stall before the commit.
    #[arg(long, requires = "host_stall_ms")]
    pub host_stall_whole: bool,
    /// With `--rig emulator`: the share of frames the emulator drops.
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub drop_rate: f64,
    /// With `--rig emulator`: the share of frames the emulator corrupts.
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub corrupt_rate: f64,
    /// With `--rig emulator`: the emulator's added link latency, ms.
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub latency_ms: f64,
    /// Calibrate first, as `calibrate all` does (the launch point, the drag
    /// and camera distance, the latency by the paddle), and strike on the
    /// profile it leaves; with `--rig emulator`, over the link.
    #[arg(long)]
    pub calibrate: bool,
    /// With `--rig emulator`: the board's host watchdog, ms (a board's is 20).
    #[arg(
        long,
        value_name = "MS",
        default_value_t = 20.0,
        allow_negative_numbers = true
    )]
    pub watchdog_ms: f64,
}

fn target(ctx: &Ctx, t: Option<f64>) -> anyhow::Result<f64> {
    let t = t.unwrap_or(ctx.profile.profile.strike.target_distance_m);
    if !(t.is_finite() && t > 0.0 && t <= 100.0) {
        bail!(
            "--target-m must be a distance in (0, 100] m, got {}",
            ballstriker::inputs::Num(t)
        );
    }
    Ok(t)
}

/// The corrections file: `--corrections FILE` (in a folder that exists) or
/// the default one in the logs folder.
fn corrections_path(a: &StrikeArgs) -> anyhow::Result<PathBuf> {
    match &a.corrections {
        Some(path) => {
            corrections_file::check_folder(path).context("--corrections")?;
            Ok(path.clone())
        }
        None => Ok(corrections_file::default_corrections_path()),
    }
}

fn load_feedback(
    path: &Path,
    p: &ballstriker::profile::Profile,
    reset: bool,
) -> anyhow::Result<Feedback> {
    if reset {
        // The file is replaced after the strike: it must be one that can be.
        ballstriker::inputs::check_output(path).context("--corrections")?;
        return Ok(Feedback::for_profile(p));
    }
    Ok(corrections_file::load_feedback(path, p)?)
}

fn unreachable_error(e: PlanError) -> anyhow::Error {
    anyhow::anyhow!("{e}")
}

fn signalled() -> bool {
    ballstriker::signals::pending().is_some()
}

/// `--cameras N` on a rig (`sim`: the simulated one): true for two, which
/// only the simulated rig with a `[camera2]` has.
pub(super) fn two_cameras(
    n: u32,
    sim: bool,
    p: &ballstriker::profile::Profile,
) -> anyhow::Result<bool> {
    Ok(match n {
        1 => false,
        2 if !sim => bail!(
            "--cameras 2 is for the simulated rig (its world has the second camera); a rig that is not simulated has one live camera"
        ),
        2 if p.camera2.is_none() => bail!("--cameras 2: the profile has no [camera2]"),
        2 => true,
        n => bail!("--cameras must be 1 or 2, got {n}"),
    })
}

/// The live camera `--camera-dir DIR` or `--device DEV` names, if either.
pub(super) fn live_input(
    camera_dir: &Option<PathBuf>,
    device: &Option<String>,
) -> Option<LiveInput> {
    match (camera_dir, device) {
        (Some(d), _) => Some(LiveInput::Folder(d.clone())),
        (None, Some(dev)) => Some(LiveInput::Device(dev.clone())),
        (None, None) => None,
    }
}

/// `--background DIR` for a live camera: loaded now, so a bad folder says
/// so before anything opens.
pub(super) fn live_background(
    dir: &Option<PathBuf>,
    live: bool,
) -> anyhow::Result<Option<ballstriker::vision::detect::BackgroundModel>> {
    match dir {
        None => Ok(None),
        Some(_) if !live => bail!(
            "--background is for a live camera (--camera-dir or --device); the simulated rig learns its camera's background from the empty scene"
        ),
        Some(d) => Ok(Some(
            ballstriker::vision::detect::BackgroundModel::load(d)
                .with_context(|| format!("--background {}", d.display()))?,
        )),
    }
}

/// The option a live camera was given with, for its errors.
pub(super) fn describe_input(input: &LiveInput) -> String {
    match input {
        LiveInput::Folder(d) => format!("--camera-dir {}", d.display()),
        LiveInput::Device(d) => format!("--device {d}"),
    }
}

/// One strike on the current rig.
pub fn strike(ctx: &Ctx, a: &StrikeArgs) -> CmdResult {
    let p = &ctx.profile.profile;
    let target_m = target(ctx, a.target_m)?;
    if let Some(l) = a.landing_m {
        ballstriker::strike::sequence::check_typed_landing(l)
            .map_err(|e| anyhow::anyhow!("--landing-m {e}"))?;
    }
    if let Some(l) = a.lateral_m {
        ballstriker::strike::sequence::check_typed_lateral(l)
            .map_err(|e| anyhow::anyhow!("--lateral-m: {e}"))?;
    }
    let two = two_cameras(a.cameras, ctx.is_sim(), p)?;
    let path = corrections_path(a)?;
    let mut fb = load_feedback(&path, p, a.reset_corrections)?;
    let base_cfg = SequenceConfig {
        second_camera: two,
        ..SequenceConfig::from_profile(p)
    };
    // Refuse an unreachable target before anything opens.
    Sequence::new(p, base_cfg, target_m, fb.corrections).map_err(unreachable_error)?;
    let live = live_input(&a.camera_dir, &a.device);
    let background = live_background(&a.background, live.is_some())?;
    // The camera first (a missing one says so before the rig is opened),
    // on the rig's clock once the rig is.
    let mut sim_truth = None;
    let (mut rig, mut camera, camera_name): (_, Box<dyn StrikeCamera>, String) = match live {
        Some(_) if ctx.is_sim() => bail!(
            "--camera-dir and --device are for a rig that is not simulated; the simulated rig's camera is the world's"
        ),
        None if !ctx.is_sim() => bail!(
            "strike on {}: a camera is needed: --camera-dir DIR (a folder another program writes frames into, e.g. `emulate --camera-dir`) or --device /dev/videoN (a webcam)",
            ctx.global.rig
        ),
        None => {
            let world: Arc<World> = ctx.world()?;
            let sim = super::make_sim_rig(ctx)?;
            let flights = sim.flights();
            sim_truth = Some(sim.truth_events());
            let rig: Box<dyn ballstriker::rig::Rig> = Box::new(sim);
            if two {
                let cam = DualSimStrikeCamera::new(p, world, true, ctx.seed(), flights)?;
                (rig, Box::new(cam), "the simulated world's two cameras".to_string())
            } else {
                let cam = SimStrikeCamera::new(p, world, true, ctx.seed(), flights)?;
                (rig, Box::new(cam), "the simulated world's camera".to_string())
            }
        }
        Some(input) => {
            let what = describe_input(&input);
            let mut cam =
                LiveStrikeCamera::open_with(p, input, HostClock::new(|_| None), background)
                    .with_context(|| what.clone())?;
            let rig = super::make_rig(ctx)?;
            cam.set_clock(rig.host_clock());
            let name = cam.describe();
            (rig, Box::new(cam), name)
        }
    };
    // A rig that is not simulated does not see its landings: without
    // --landing-m none will come, so the strike does not wait for one.
    let landing_unmeasured = !ctx.is_sim() && a.landing_m.is_none();
    let cfg = SequenceConfig {
        start_lead_s: rig.command_lead_s(),
        landing_timeout_s: if landing_unmeasured {
            0.0
        } else {
            base_cfg.landing_timeout_s
        },
        ..base_cfg
    };
    let seq = Sequence::new(p, cfg, target_m, fb.corrections).map_err(unreachable_error)?;
    let servo_rate_hz = 1.0 / p.servo.period_s;
    let mut log = start_log(
        ctx,
        "strike",
        &STRIKE_COLUMNS,
        json!({
            "target_m": target_m,
            "telemetry": [TelemetryLog::describe(TELEMETRY_FILE, servo_rate_hz, TELEMETRY_DECIMATION)],
            "frames": FrameLog::describe(FRAMES_FILE),
        }),
    )?;
    // The loop's samples from the first period, written as they come, so a
    // killed strike still shows what the rig did.
    let mut raw = TelemetryLog::create(log.dir(), TELEMETRY_FILE, TELEMETRY_DECIMATION)?;
    let raw_error = Arc::new(std::sync::Mutex::new(None::<String>));
    let raw_err = raw_error.clone();
    let driver = StrikeDriver::new(seq).with_tap(Box::new(move |t| {
        if let Err(e) = raw.telemetry(t) {
            if let Ok(mut slot) = raw_err.lock() {
                slot.get_or_insert(e.to_string());
            }
        }
    }));
    // The landing as measured by hand: on the simulated rig the lab's
    // technician measures it (the world's landing and the tape's error);
    // on another, it is what --landing-m and --lateral-m say.
    let typed = a.landing_m.map(|range_m| TypedLanding {
        range_m,
        lateral_m: a.lateral_m,
    });
    let mut tape = TapeMeasure::new(p.strike.landing_tape_sigma_m, ctx.seed());
    let seen = std::cell::RefCell::new(StrikeTruth::default());
    let drain = || {
        if let Some(rx) = &sim_truth {
            for ev in rx.try_iter() {
                seen.borrow_mut().take(&ev);
            }
        }
    };
    let mut landing = || match &sim_truth {
        Some(_) => {
            drain();
            tape.measure(&seen.borrow())
        }
        None => typed,
    };
    // Every frame the sequence takes, written as it comes.
    let mut frames_log = FrameLog::create(log.dir(), FRAMES_FILE)?;
    let mut frames_error = None::<String>;
    let outcome = {
        let mut recorded = Recorded::new(
            camera.as_mut(),
            Box::new(|cam, frames| {
                if let Err(e) = frames_log.frames(cam, frames) {
                    frames_error.get_or_insert(e.to_string());
                }
            }),
        );
        run_strike(
            rig.as_mut(),
            &mut recorded,
            driver,
            &mut landing,
            &signalled,
        )
    };
    if let Some(e) = raw_error.lock().ok().and_then(|s| s.clone()) {
        log.set_extra("telemetry_error", json!(e));
    }
    if let Some(e) = frames_error {
        log.set_extra("frames_error", json!(e));
    }
    let _ = rig.send(ballstriker::rig::Command::Disarm);
    drain();
    let world_truth = sim_truth.is_some().then(|| *seen.borrow());
    let rec = match outcome {
        Ok(r) => r,
        // A signal that stopped the rig's link or camera mid-strike is an
        // interruption, not the rig's failure.
        Err(e) if ballstriker::signals::pending().is_some() => {
            let sig = ballstriker::signals::pending().unwrap_or(libc::SIGINT);
            let reason = format!("interrupted by {} ({e})", ballstriker::signals::name(sig));
            log.set_result(json!({"ok": false, "interrupted": ballstriker::signals::name(sig), "error": e.to_string()}));
            let dir = log.finish(RunStatus::Interrupted {
                reason: reason.clone(),
            })?;
            let mut o = Output::new(
                json!({"ok": false, "interrupted": ballstriker::signals::name(sig), "error": e.to_string(), "log": dir.display().to_string()}),
                format!("strike: {reason}; log {}", dir.display()),
            );
            o.status = ballstriker::signals::exit_status(sig);
            return Ok(o);
        }
        Err(e) => {
            let reason = format!("strike: {e}");
            log.set_result(serde_json::to_value(StrikeFailure {
                ok: false,
                error: reason.clone(),
            })?);
            log.finish(RunStatus::Failed {
                reason: reason.clone(),
            })?;
            bail!("{reason}");
        }
    };
    log.row(&strike_row(0, &rec))?;
    fb.learn(&rec);
    corrections_file::save_feedback(&path, &fb)?;
    let mut report = StrikeReport {
        outcome: StrikeOutcome::of(&rec),
        record: rec.clone(),
        learned_corrections: fb.corrections,
        learned_sigma: fb.sigma,
        corrections_file: path.display().to_string(),
        forgotten_strikes: fb.forgotten_strikes,
        landing_typed_ignored: (ctx.is_sim() && a.landing_m.is_some()).then_some(
            "on the simulated rig the lab's technician measures the landing; --landing-m is for a real rig",
        ),
        camera: camera_name,
        camera_frames: camera.frames(),
        truth: world_truth,
        log: None,
        plot: None,
    };
    log.set_result(serde_json::to_value(&report)?);
    // A signal aborts the strike (zero torque, disarmed) as an interruption:
    // the manifest says so and the exit status is 128 + the signal.
    let interrupted = match &rec.abort_reason {
        Some(AbortReason::Interrupted) => {
            Some(ballstriker::signals::pending().unwrap_or(libc::SIGINT))
        }
        _ => None,
    };
    let status = match (&rec.abort_reason, interrupted) {
        (_, Some(sig)) => RunStatus::Interrupted {
            reason: format!("interrupted by {}", ballstriker::signals::name(sig)),
        },
        (Some(r), None) => RunStatus::Failed {
            reason: r.describe(),
        },
        (None, None) => RunStatus::Completed,
    };
    let dir = log.finish(status)?;
    report.log = Some(dir.display().to_string());
    report.plot = maybe_plot(ctx, &dir, "strikes")?;
    let mut o = Output::report(&report)?;
    o.status = match interrupted {
        Some(sig) => ballstriker::signals::exit_status(sig),
        None => strike_status(&rec),
    };
    Ok(o)
}

/// A strike's exit status: 1 when it aborted or the camera saw the ball
/// go past the face; 0 when it was struck, and when only a landing nobody
/// measured could have told (the report says so).
fn strike_status(rec: &ballstriker::strike::sequence::StrikeRecord) -> i32 {
    match StrikeOutcome::of(rec) {
        StrikeOutcome::Aborted | StrikeOutcome::Missed => 1,
        StrikeOutcome::Hit | StrikeOutcome::StruckUnmeasured | StrikeOutcome::SwungUnmeasured => 0,
    }
}

pub fn run(ctx: &Ctx, c: &SimCmd) -> CmdResult {
    match c {
        SimCmd::Strike(a) => sim_strike(ctx, a),
        SimCmd::Detector(a) => super::sim_detector::sim_detector(ctx, a),
    }
}

fn sim_strike(ctx: &Ctx, a: &SimStrikeArgs) -> CmdResult {
    let p = &ctx.profile.profile;
    let target_m = target(ctx, a.target_m)?;
    if a.launches == 0 || a.launches > 100_000 {
        bail!("--launches must be 1..100000, got {}", a.launches);
    }
    match a.cameras {
        1 => {}
        2 if p.camera2.is_some() => {}
        2 => bail!("--cameras 2: the profile has no [camera2] section (the second camera's pose, scale and latency)"),
        n => bail!("--cameras must be 1 or 2, got {n}"),
    }
    if let Some(ms) = a.host_stall_ms {
        if !(ms.is_finite() && (0.0..=10_000.0).contains(&ms)) {
            bail!("--host-stall-ms must be within [0, 10000] ms, got {ms}");
        }
    }
    if a.host_stall_whole && ctx.global.rig != "emulator" {
        bail!("--host-stall-whole: only with --rig emulator (in process, a stalled host stops the simulated rig's time with it)");
    }
    if ctx.global.rig == "emulator" {
        return super::strike_emulator::campaign(ctx, a, target_m);
    }
    if a.drop_rate != 0.0 || a.corrupt_rate != 0.0 || a.latency_ms != 0.0 {
        bail!("--drop-rate, --corrupt-rate and --latency-ms are the emulator's link faults (--rig emulator)");
    }
    if !ctx.is_sim() {
        bail!("sim strike runs on the simulated rig (--rig sim) or an emulator it starts (--rig emulator)");
    }
    let world = ctx.world()?;
    // `--calibrate`: the launch point, drag and latency first, on this
    // world's rig, as `calibrate all` runs them; the strikes then plan on
    // the profile they leave.
    let calibrated = if a.calibrate {
        let (loaded, rows) = ballstriker::sim::coverage::calibrate_for_strikes(
            &ctx.profile,
            world.clone(),
            ctx.seed(),
            &Default::default(),
        )?;
        Some((loaded, calibration_json(p, &rows)))
    } else {
        None
    };
    let p = calibrated.as_ref().map_or(p, |(l, _)| &l.profile);
    let mut planner = Planner::from_profile(p).map_err(unreachable_error)?;
    if a.cameras == 2 {
        planner = planner.with_radial_measured();
    }
    planner.choose_tilt(target_m).map_err(unreachable_error)?;
    let opts = MonteCarloOptions {
        launches: a.launches,
        target_m,
        seed: ctx.seed(),
        render: !a.no_render,
        detector: match a.detector {
            DetectorKind::Adaptive => StrikeDetector::Adaptive,
            DetectorKind::Fixed => StrikeDetector::Fixed,
        },
        feedback: !a.no_feedback,
        learn_strikes: a.learn_strikes,
        cameras: a.cameras,
        poison_truth: false,
        host_stall_ms: a.host_stall_ms,
    };
    let mut report = monte_carlo(p, world, &opts, &signalled)?;
    report.calibration = calibrated.map(|(_, v)| v);
    let log = start_log(
        ctx,
        "strike",
        &STRIKE_COLUMNS,
        json!({"target_m": target_m, "launches": a.launches, "rendered": opts.render, "cameras": a.cameras}),
    )?;
    finish_sim_strike(ctx, log, report, a.learn_strikes)
}

/// `--calibrate`'s values for the report: each key's value and interval
/// beside the profile's before it and the world's (the scorer's truth).
fn calibration_json(
    before: &ballstriker::profile::Profile,
    rows: &[ballstriker::sim::coverage::CoverageRow],
) -> serde_json::Value {
    let doc = serde_json::to_value(before).unwrap_or_default();
    let profile_value = |key: &str| ballstriker::sim::world::value_at(&doc, key);
    let map: serde_json::Map<String, serde_json::Value> = rows
        .iter()
        .map(|r| {
            (
                r.key.to_string(),
                json!({
                    "step": r.step.name(), "value": r.value, "ci95": r.ci95,
                    "profile": profile_value(r.key), "world": r.truth,
                    "error": r.value - r.truth, "covered": r.covered,
                }),
            )
        })
        .collect();
    serde_json::Value::Object(map)
}

/// A `sim strike` run's end, in process or over the emulator: a row per
/// strike in its log, the report as its result, the run folder closed
/// (interrupted by a signal or completed), the plot asked for, and the
/// report with every strike printed.
pub(super) fn finish_sim_strike(
    ctx: &Ctx,
    mut log: ballstriker::export::runlog::RunLog,
    report: ballstriker::sim::montecarlo::MonteCarloReport,
    learn_strikes: u32,
) -> CmdResult {
    for (i, r) in report.strikes.iter().enumerate() {
        log.row(&strike_row(i, &r.record))?;
    }
    let records = report.strikes.clone();
    let mut out = SimStrikeReport {
        run: report,
        strikes: Strikes::Count(records.len()),
        learn_strikes,
        log: None,
        plot: None,
    };
    log.set_result(serde_json::to_value(&out)?);
    let interrupted = ballstriker::signals::pending();
    let dir = log.finish(match interrupted {
        Some(sig) => RunStatus::Interrupted {
            reason: format!("interrupted by {}", ballstriker::signals::name(sig)),
        },
        None => RunStatus::Completed,
    })?;
    out.strikes = Strikes::Records(records);
    out.log = Some(dir.display().to_string());
    out.plot = maybe_plot(ctx, &dir, "strikes")?;
    Output::report(&out)
}
