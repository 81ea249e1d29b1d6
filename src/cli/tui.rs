//! The interactive console: `ballstriker` with no command, or `ballstriker tui`.
//! Builds the rig (the simulated one at wall-clock pace), the simulated
//! camera's vision pipeline, the session's run log and the theme, then hands
//! them to the library's console. `--replay DIR` plays a recorded console
//! session back through the same panes instead (read-only, no run log).

use super::{CmdResult, Ctx, Output};
use anyhow::{bail, Context};
use ballstriker::export::{default_logs_dir, ManifestInfo};
use ballstriker::rig::{HostClock, Rig};
use ballstriker::sim::console::{sim_factory, LaunchRelay, Shared, SimVisionFeed};
use ballstriker::sim::rig::{SimOptions, SimRig};
use ballstriker::strike::live_camera::{LiveInput, LiveStrikeCamera};
use ballstriker::tui::feeds::export::png_exporter;
use ballstriker::tui::feeds::replay::{Pace, ReplayControl, ReplayRig};
use ballstriker::tui::feeds::rig::TelemetryTap;
use ballstriker::tui::feeds::runlog::ConsoleLog;
use ballstriker::tui::feeds::strike::{live_factory, StrikeCameras, StrikeFactory};
use ballstriker::tui::feeds::sweep::ident_factory;
use ballstriker::tui::panes::gains::lqg_designer;
use ballstriker::tui::state::State;
use ballstriker::tui::theme::{ColorDepth, Theme};
use ballstriker::tui::{self, ConsoleConfig, VisionFeed};
use clap::Args;
use serde_json::json;
use std::io::IsTerminal;
use std::path::PathBuf;
use std::sync::Arc;

#[derive(Args, Debug)]
pub struct TuiArgs {
    /// Colour theme: dark (default), light, mono (the default under NO_COLOR), or a path to a .toml file.
    #[arg(long)]
    pub theme: Option<String>,
    /// Play a recorded session back.
    #[arg(long)]
    pub replay: Option<PathBuf>,
    /// The most redraws per second (the screen is redrawn only when something changed).
    #[arg(long, value_name = "HZ", allow_hyphen_values = true)]
    pub fps: Option<f64>,
    /// Where `e` writes PNGs (default: the session's run-log folder).
    #[arg(long, value_name = "DIR")]
    pub export_dir: Option<PathBuf>,
    /// Do not write a run log for the session.
    #[arg(long)]
    pub no_log: bool,
    /// Run without the simulated camera (the Vision pane stays empty).
    #[arg(long)]
    pub no_camera: bool,
    /// The Strike pane's cameras on the simulated rig: 1 (the profile's
    /// [camera]) or 2 (also [camera2], whose reading of the radial offset
    /// the planner uses); `c` on the pane switches.
    #[arg(long, default_value_t = 1, allow_negative_numbers = true, value_parser = super::parse_u32)]
    pub cameras: u32,
    /// A rig that is not simulated: the strike camera is a folder another
    /// program writes frames into (each new file in name order; `emulate --camera-dir`).
    #[arg(long, value_name = "DIR", conflicts_with = "device")]
    pub camera_dir: Option<PathBuf>,
    /// A rig that is not simulated: the strike camera is this webcam (/dev/videoN).
    #[arg(long, value_name = "DEVICE")]
    pub device: Option<String>,
    /// The live strike camera's background (a folder `calibrate background`
    /// wrote from its empty scene): the adaptive detector runs on it.
    #[arg(long, value_name = "DIR")]
    pub background: Option<PathBuf>,
    /// The Strike pane's learned corrections, as `strike --corrections`
    /// keeps them (JSON; default logs/strike-corrections.json): loaded at
    /// the start, saved after each strike that changes them.
    #[arg(long, value_name = "FILE")]
    pub corrections: Option<PathBuf>,
}

/// `ballstriker` with no command: the flags' defaults.
impl Default for TuiArgs {
    fn default() -> Self {
        Self {
            theme: None,
            replay: None,
            fps: None,
            export_dir: None,
            no_log: false,
            no_camera: false,
            cameras: 1,
            camera_dir: None,
            device: None,
            background: None,
            corrections: None,
        }
    }
}

/// The strike camera the console was given, checked against the rig (as
/// the CLI's `strike` checks its own): `--camera-dir`/`--device` only on a
/// rig that is not simulated, `--cameras 2` only on the simulated one with
/// a `[camera2]`. Returns the live input and whether two cameras are asked.
fn strike_cameras(
    a: &TuiArgs,
    sim: bool,
    p: &ballstriker::profile::Profile,
) -> anyhow::Result<(Option<LiveInput>, bool)> {
    let two = super::strike::two_cameras(a.cameras, sim, p)?;
    let live = super::strike::live_input(&a.camera_dir, &a.device);
    if live.is_some() && sim {
        bail!(
            "--camera-dir and --device are for a rig that is not simulated; the simulated rig's camera is the world's"
        );
    }
    Ok((live, two))
}

/// The default redraw cap.
const DEFAULT_FPS: f64 = 20.0;
/// The session folder's subfolder the Calibrate pane's run folders go into.
const STEP_RUNS_DIR: &str = "calibration-runs";

pub fn run(ctx: &Ctx, a: &TuiArgs) -> CmdResult {
    if ctx.global.json {
        bail!("the console is interactive; --json is for the other commands");
    }
    // A recording that cannot be played is refused before anything else is
    // set up (and without needing a terminal).
    let replay = match &a.replay {
        Some(dir) => Some(
            ReplayControl::load(dir)
                .with_context(|| format!("--replay {}: cannot play it back", dir.display()))?,
        ),
        None => None,
    };
    if let Some(path) = &a.corrections {
        ballstriker::strike::corrections_file::check_folder(path).context("--corrections")?;
    }
    let fps = a.fps.unwrap_or(DEFAULT_FPS);
    if !(fps.is_finite() && (1.0..=60.0).contains(&fps)) {
        bail!(
            "--fps must be between 1 and 60, got {}",
            ballstriker::inputs::Num(fps)
        );
    }
    let theme_name = a
        .theme
        .clone()
        .unwrap_or_else(|| Theme::default_name(std::env::var("NO_COLOR").ok().as_deref()).into());
    let theme = Theme::load(&theme_name)?.for_depth(ColorDepth::detect());
    if let Some(control) = replay {
        return run_replay(ctx, a, control, theme, fps);
    }
    let serial = match ctx.global.rig.as_str() {
        "sim" => None,
        other if other.starts_with("serial:") => Some(other["serial:".len()..].to_string()),
        other => bail!("--rig {other}: expected sim or serial:PATH[@BAUD]"),
    };
    let p = &ctx.profile.profile;
    let (live, two_cameras) = strike_cameras(a, serial.is_none(), p)?;
    let step_camera = live.clone();
    let background = super::strike::live_background(&a.background, live.is_some())?;
    // A live camera is opened once now, so a missing one says so before the
    // rig is opened (each strike opens it afresh).
    let live_name = match &live {
        Some(input) => Some(
            LiveStrikeCamera::open(p, input.clone(), HostClock::new(|_| None))
                .with_context(|| super::strike::describe_input(input))?
                .describe(),
        ),
        None => None,
    };
    if !std::io::stdout().is_terminal() {
        bail!("the console needs a terminal on stdout (use the other commands for scripts)");
    }
    // The console runs the simulated rig at wall-clock pace, or the serial one.
    let world = ctx.world()?;
    let mut sim_wiring = None;
    let mut sim_marker = None;
    let rig: Box<dyn Rig> = match &serial {
        Some(spec) => Box::new(super::open_serial(spec, p)?),
        None => {
            let sim = SimRig::with_world(p, &world, SimOptions::realtime(ctx.seed()))
                .context("starting the simulated rig")?;
            // The world's side of the simulated rig: the ball its cameras
            // draw, and its truth for the technician who measures landings.
            sim_wiring = Some((sim.flights(), sim.truth_events()));
            sim_marker = Some(sim.paddle_marker());
            Box::new(sim)
        }
    };
    let mut state = State::new(&ctx.profile, &rig.name());
    state.strike.strikes.cameras = match (&serial, &live_name) {
        (None, _) => StrikeCameras::Simulated {
            second: p.camera2.is_some(),
        },
        (Some(_), Some(name)) => StrikeCameras::Live(name.clone()),
        (Some(_), None) => StrikeCameras::Missing,
    };
    state.strike.strikes.two_cameras = two_cameras;
    state.keep_strike_corrections_in(
        a.corrections
            .clone()
            .unwrap_or_else(ballstriker::strike::corrections_file::default_corrections_path),
    );
    let mut taps: Vec<Box<dyn TelemetryTap>> = Vec::new();
    let mut log_dir = None;
    if !a.no_log {
        let mut info = ManifestInfo::from_profile(&ctx.profile, ctx.command_line.clone());
        info.gains = serde_json::to_value(ballstriker::rig::GainSet::from_profile(p))?;
        info.extra = json!({"rig": rig.name(), "seed": ctx.seed(), "world": world.report()});
        match ConsoleLog::create(&default_logs_dir(), info) {
            Ok(log) => {
                log_dir = log.dir();
                state.status.log_path = log_dir.clone();
                state.status.run = log.run();
                taps.push(Box::new(log));
            }
            Err(e) => {
                state.status.log_path = None;
                state.message = Some(ballstriker::tui::effect::Message {
                    text: format!("no run log: {e}"),
                    level: ballstriker::tui::effect::Level::Warn,
                });
            }
        }
    }
    // The session's diagnostic trace goes into its run folder, never to
    // the terminal the console draws on.
    if let Some(dir) = &log_dir {
        let level = ctx.global.log_level.as_deref().unwrap_or("info");
        let path = dir.join(ballstriker::logging::TRACE_FILE);
        if let Err(e) = ballstriker::logging::to_file(&path, level) {
            state.message = Some(ballstriker::tui::effect::Message {
                text: format!("no trace log: {e}"),
                level: ballstriker::tui::effect::Level::Warn,
            });
        }
        tracing::info!(rig = %rig.name(), seed = ctx.seed(), "console session started");
    }
    let mut vision: Option<Box<dyn VisionFeed>> = None;
    if let (Some((flights, _)), false) = (&sim_wiring, a.no_camera) {
        let shared = Arc::new(Shared::new(&world, flights.clone()));
        taps.push(Box::new(LaunchRelay::new(shared.clone())));
        match SimVisionFeed::new(p, &world, shared, ctx.seed()) {
            Ok(v) => {
                state.vision.control = Some(v.control());
                vision = Some(Box::new(v));
            }
            Err(e) => state.vision.error = Some(format!("no camera: {e}")),
        }
    }
    // A rig that is not simulated, with a camera folder or a webcam: the
    // Vision pane shows that live camera. A webcam streams to one reader at
    // a time, so the pane's feed holds it in turn with the strikes and the
    // calibration steps.
    let mut turn = None;
    if let (Some(_), Some(input), false) = (&serial, &live, a.no_camera) {
        let feed = match input {
            LiveInput::Folder(dir) => {
                ballstriker::tui::feeds::camera::WorkerFeed::live_folder(p, dir)
            }
            LiveInput::Device(dev) => {
                let t = ballstriker::tui::feeds::turn::CameraTurn::default();
                turn = Some(t.clone());
                ballstriker::tui::feeds::camera::WorkerFeed::live_device(p, dev, t)
            }
        };
        match feed {
            Ok(v) => {
                state.vision.control = Some(v.control());
                vision = Some(Box::new(v));
            }
            Err(e) => state.vision.error = Some(format!("no camera: {e}")),
        }
    }
    // Strikes need a camera on the rig's clock: the simulated world's, or
    // the live one given for a rig that is not simulated.
    let strikes: Option<StrikeFactory> = match (&serial, live) {
        (None, _) => sim_wiring.as_ref().map(|(flights, truth)| {
            sim_factory(
                p.clone(),
                world.clone(),
                ctx.seed(),
                flights.clone(),
                truth.clone(),
            )
        }),
        (Some(_), Some(input)) => Some(live_factory(
            p.clone(),
            input,
            rig.host_clock(),
            rig.command_lead_s(),
            background,
            turn.clone(),
        )),
        (Some(_), None) => None,
    };
    // The Calibrate pane's steps, on this console's rig and its camera.
    let steps = Some(super::console_steps::runner(
        ctx.global.rig.clone(),
        super::console_steps::ConsoleRig {
            global: ctx.global.clone(),
            profile_arg: super::checklist::profile_arg(ctx),
            sim: sim_wiring
                .as_ref()
                .map(|(flights, _)| (world.clone(), flights.clone(), ctx.seed())),
            live: step_camera,
            marker: sim_marker,
            // The steps' run folders go into the session's folder (without
            // a session log, into the logs folder as the CLI's runs).
            runs_dir: log_dir
                .as_ref()
                .map_or_else(default_logs_dir, |d| d.join(STEP_RUNS_DIR)),
            turn,
        },
    ));
    let export_dir = a
        .export_dir
        .clone()
        .or_else(|| log_dir.clone())
        .unwrap_or_else(|| default_logs_dir().join("exports"));
    tui::run(ConsoleConfig {
        state,
        theme,
        rig,
        sweep_factory: ident_factory(),
        designer: lqg_designer(),
        exporter: png_exporter(),
        export_dir,
        vision,
        taps,
        redraw_hz: fps,
        replay: None,
        strikes,
        steps,
    })?;
    let text = match &log_dir {
        Some(d) => format!("console closed; run log {}", d.display()),
        None => "console closed".to_string(),
    };
    Ok(Output::new(
        json!({"ok": true, "log": log_dir.map(|d| d.display().to_string())}),
        text,
    ))
}

/// Play a recorded session back: the replay stands in for the rig, there is
/// no camera, and no run log is written.
fn run_replay(ctx: &Ctx, a: &TuiArgs, control: ReplayControl, theme: Theme, fps: f64) -> CmdResult {
    if !std::io::stdout().is_terminal() {
        bail!("the console needs a terminal on stdout (use `ballstriker export` to plot a run)");
    }
    let source = control.status().source;
    let rig: Box<dyn Rig> = Box::new(ReplayRig::new(control.clone(), Pace::WallClock));
    // The panes show the profile the session ran with, not today's.
    let (profile, warning) = match control.session_profile() {
        Some(Ok(p)) => (p, None),
        Some(Err(e)) => (
            ctx.profile.clone(),
            Some(format!(
                "the session's profile does not load ({e}): showing {}",
                ctx.profile.source
            )),
        ),
        None => (ctx.profile.clone(), None),
    };
    let mut state = State::new(&profile, &rig.name());
    if let Some(w) = warning {
        state.message = Some(ballstriker::tui::effect::Message {
            text: w,
            level: ballstriker::tui::effect::Level::Warn,
        });
    }
    let export_dir = a
        .export_dir
        .clone()
        .unwrap_or_else(|| default_logs_dir().join("exports"));
    tui::run(ConsoleConfig {
        state,
        theme,
        rig,
        sweep_factory: ident_factory(),
        designer: lqg_designer(),
        exporter: png_exporter(),
        export_dir,
        vision: None,
        taps: Vec::new(),
        redraw_hz: fps,
        replay: Some(control),
        strikes: None,
        steps: None,
    })?;
    Ok(Output::new(
        json!({"ok": true, "replayed": source}),
        format!("replay of {source} closed"),
    ))
}
