//! The interactive console: `ballstriker` with no command, or `ballstriker tui`.
//! Builds the rig (the simulated one at wall-clock pace), the simulated
//! camera's vision pipeline, the session's run log and the theme, then hands
//! them to the library's console. `--replay DIR` plays a recorded console
//! session back through the same panes instead (read-only, no run log).

use super::{CmdResult, Ctx, Output};
use anyhow::{bail, Context};
use ballstriker::export::{default_logs_dir, ManifestInfo};
use ballstriker::rig::sim::{SimOptions, SimRig};
use ballstriker::rig::Rig;
use ballstriker::tui::app::{lqg_designer, State};
use ballstriker::tui::export::png_exporter;
use ballstriker::tui::friction::ident_factory;
use ballstriker::tui::live_vision::{LaunchRelay, Shared, SimVisionFeed};
use ballstriker::tui::replay::{Pace, ReplayControl, ReplayRig};
use ballstriker::tui::runlog::ConsoleLog;
use ballstriker::tui::theme::{ColorDepth, Theme};
use ballstriker::tui::worker::TelemetryTap;
use ballstriker::tui::{self, ConsoleConfig, VisionFeed};
use clap::Args;
use serde_json::json;
use std::io::IsTerminal;
use std::path::PathBuf;
use std::sync::Arc;

#[derive(Args, Debug, Default)]
pub struct TuiArgs {
    /// Colour theme: dark (default), light, mono (the default under NO_COLOR), or a path to a .toml file.
    #[arg(long)]
    pub theme: Option<String>,
    /// Play a recorded session back.
    #[arg(long)]
    pub replay: Option<PathBuf>,
    /// The most redraws per second (the screen is redrawn only when something changed).
    #[arg(long, value_name = "HZ")]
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
}

/// The default redraw cap.
const DEFAULT_FPS: f64 = 20.0;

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
    let fps = a.fps.unwrap_or(DEFAULT_FPS);
    if !(fps.is_finite() && (1.0..=60.0).contains(&fps)) {
        bail!("--fps must be between 1 and 60, got {fps}");
    }
    let theme_name = a
        .theme
        .clone()
        .unwrap_or_else(|| Theme::default_name(std::env::var("NO_COLOR").ok().as_deref()).into());
    let theme = Theme::load(&theme_name)?.for_depth(ColorDepth::detect());
    if let Some(control) = replay {
        return run_replay(ctx, a, control, theme, fps);
    }
    match ctx.global.rig.as_str() {
        "sim" => {}
        other if other.starts_with("serial:") => {
            bail!("--rig {other}: serial rigs are not supported by this build yet (use --rig sim)")
        }
        other => bail!("--rig {other}: expected sim or serial:PATH"),
    }
    if !std::io::stdout().is_terminal() {
        bail!("the console needs a terminal on stdout (use the other commands for scripts)");
    }
    let p = &ctx.profile.profile;
    // The console runs the simulated rig at wall-clock pace (checked above).
    let rig: Box<dyn Rig> = Box::new(
        SimRig::new(p, SimOptions::realtime(ctx.seed())).context("starting the simulated rig")?,
    );
    let mut state = State::new(&ctx.profile, &rig.name());
    let mut taps: Vec<Box<dyn TelemetryTap>> = Vec::new();
    let mut log_dir = None;
    if !a.no_log {
        let mut info = ManifestInfo::from_profile(&ctx.profile, ctx.command_line.clone());
        info.gains = serde_json::to_value(ballstriker::rig::GainSet::from_profile(p))?;
        info.extra = json!({"rig": rig.name(), "seed": ctx.seed()});
        match ConsoleLog::create(&default_logs_dir(), info) {
            Ok(log) => {
                log_dir = log.dir();
                state.status.log_path = log_dir.clone();
                taps.push(Box::new(log));
            }
            Err(e) => {
                state.status.log_path = None;
                state.message = Some(ballstriker::tui::app::Message {
                    text: format!("no run log: {e}"),
                    level: ballstriker::tui::app::Level::Warn,
                });
            }
        }
    }
    let mut vision: Option<Box<dyn VisionFeed>> = None;
    if ctx.global.rig == "sim" && !a.no_camera {
        let shared = Arc::new(Shared::default());
        taps.push(Box::new(LaunchRelay::new(shared.clone(), p)));
        match SimVisionFeed::new(p, shared, ctx.seed()) {
            Ok(v) => vision = Some(Box::new(v)),
            Err(e) => state.vision.error = Some(format!("no camera: {e}")),
        }
    }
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
        exporter: png_exporter(p.meta.name.clone()),
        export_dir,
        vision,
        taps,
        redraw_hz: fps,
        replay: None,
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
    let state = State::new(&ctx.profile, &rig.name());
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
        exporter: png_exporter(ctx.profile.profile.meta.name.clone()),
        export_dir,
        vision: None,
        taps: Vec::new(),
        redraw_hz: fps,
        replay: Some(control),
    })?;
    Ok(Output::new(
        json!({"ok": true, "replayed": source}),
        format!("replay of {source} closed"),
    ))
}
