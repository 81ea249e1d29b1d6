//! Command implementations. Each command returns an `Output` (a JSON object and
//! its human-readable text); `run` prints one or the other and maps errors to
//! exit status 2 with a one-line message.

pub mod checklist;
pub mod console_steps;
pub mod design;
pub mod device;
pub mod docs;
pub mod ident;
pub mod logs;
pub mod physics;
pub mod report;
pub mod report_strike;
pub mod report_vision;
pub mod servo;
pub mod sim_detector;
pub mod strike;
pub mod strike_emulator;
pub mod tui;
pub mod vision;

use crate::{Cli, Command, GlobalArgs, ProfileCmd};
use ballstriker::profile::{self, LoadedProfile};
use ballstriker::sim::world::{World, WorldSpec};
use serde_json::{json, Value};

/// What a command produced.
pub struct Output {
    pub json: Value,
    pub text: String,
    /// The exit status: 0, or 1 for a run that ran but failed (a trip).
    pub status: i32,
}

impl Output {
    pub fn new(json: Value, text: impl Into<String>) -> Self {
        Self {
            json,
            text: text.into(),
            status: 0,
        }
    }

    /// A typed report: its JSON and its text, from the same fields.
    pub fn report<R: report::Report>(r: &R) -> anyhow::Result<Self> {
        Ok(Self::new(serde_json::to_value(r)?, r.text()))
    }

    /// The same output, reported as a failed run (exit status 1).
    pub fn failed(mut self) -> Self {
        self.status = 1;
        self
    }
}

/// Shared state of one invocation: the global flags and the loaded profile.
pub struct Ctx {
    pub global: GlobalArgs,
    pub profile: LoadedProfile,
    /// The whole command line, for run manifests.
    pub command_line: Vec<String>,
    /// The simulated world, built on first use (`--world`, `--seed`).
    world: std::cell::OnceCell<std::sync::Arc<World>>,
}

impl Ctx {
    pub fn new(global: GlobalArgs, profile: LoadedProfile, command_line: Vec<String>) -> Self {
        Self {
            global,
            profile,
            command_line,
            world: std::cell::OnceCell::new(),
        }
    }

    pub fn seed(&self) -> u64 {
        self.global.seed.unwrap_or(self.profile.profile.sim.seed)
    }

    /// True when the commands run on the simulated rig.
    pub fn is_sim(&self) -> bool {
        matches!(self.global.rig.as_str(), "sim" | "simulated")
    }

    /// The simulated rig's world (`--world`), drawn for the run's seed. Only
    /// the simulated rig and camera are built from it; commands print its
    /// report and its truth beside their estimates.
    pub fn world(&self) -> anyhow::Result<std::sync::Arc<World>> {
        if let Some(w) = self.world.get() {
            return Ok(w.clone());
        }
        let w = std::sync::Arc::new(self.world_at(self.seed())?);
        Ok(self.world.get_or_init(|| w).clone())
    }

    /// The world `--world` and `--world-set` make, drawn for `seed`.
    pub fn world_at(&self, seed: u64) -> anyhow::Result<World> {
        let spec: WorldSpec = self.global.world.parse().unwrap_or(WorldSpec::Perturbed);
        let mut w = World::build(&self.profile, &spec, seed)
            .map_err(|e| anyhow::anyhow!("--world {}: {e}", self.global.world))?;
        for set in &self.global.world_set {
            let (key, value) = set
                .split_once('=')
                .ok_or_else(|| anyhow::anyhow!("--world-set {set}: expected KEY=VALUE"))?;
            let value: f64 = value
                .trim()
                .parse()
                .map_err(|_| anyhow::anyhow!("--world-set {set}: '{value}' is not a number"))?;
            w = w
                .with_effect(key.trim(), value)
                .map_err(|e| anyhow::anyhow!("--world-set {set}: {e}"))?;
        }
        Ok(w)
    }
}

pub type CmdResult = anyhow::Result<Output>;

pub fn run(cli: Cli) -> i32 {
    let Cli { global, command } = cli;
    // The CLI's own documentation needs no profile.
    if let Some(c @ (Command::Docs(_) | Command::Man | Command::Completions { .. })) = &command {
        return finish(false, self_docs(c));
    }
    // `profile check NAME` validates a profile other than --profile: handle it first.
    if let Some(Command::Profile(ProfileCmd::Check { name: Some(name) })) = &command {
        return finish(global.json, check_profile(name, &global.set));
    }
    let loaded = match profile::load(&global.profile, &global.set) {
        Ok(p) => p,
        Err(e) => return finish(global.json, Err(e.into())),
    };
    // The console sets up its own trace, into its run folder; the other
    // commands trace to stderr, only when asked.
    let console = matches!(command, None | Some(Command::Tui(_)));
    if let Some(level) = &global.log_level {
        let set = if console {
            ballstriker::logging::check_level(level)
        } else {
            ballstriker::logging::to_stderr(level)
        };
        if let Err(e) = set {
            return finish(global.json, Err(e.into()));
        }
    }
    let ctx = Ctx::new(global, loaded, std::env::args().collect());
    let json = ctx.global.json;
    // For run commands `--plot FILE` names the plot to write: refuse a name
    // it cannot be written under before the run, not after it.
    if let (Some(out), false) = (
        &ctx.global.plot,
        matches!(command, Some(Command::Export(_))),
    ) {
        if let Err(e) = ballstriker::export::plots::check_output_path(out) {
            return finish(json, Err(anyhow::Error::new(e).context("--plot")));
        }
    }
    let result = dispatch(&ctx, command);
    finish(json, result)
}

/// Run one command on `ctx` (the binary's `main`, and `calibrate all` for
/// each of its steps).
pub fn dispatch(ctx: &Ctx, command: Option<Command>) -> CmdResult {
    match command {
        None => tui::run(ctx, &tui::TuiArgs::default()),
        Some(Command::Tui(a)) => tui::run(ctx, &a),
        Some(Command::Profile(ProfileCmd::Check { name: None })) => {
            check_profile(&ctx.global.profile.clone(), &ctx.global.set)
        }
        Some(Command::Profile(ProfileCmd::Check { name: Some(n) })) => {
            check_profile(&n, &ctx.global.set)
        }
        Some(Command::Profile(ProfileCmd::Show)) => show_profile(ctx),
        Some(Command::Status) => physics::status(ctx),
        Some(Command::World) => world(ctx),
        Some(Command::Predict(a)) => physics::predict(ctx, &a),
        Some(Command::Flight(a)) => physics::flight(ctx, &a),
        Some(Command::Model(a)) => physics::model(ctx, &a),
        Some(Command::Design(c)) => design::run(ctx, &c),
        Some(Command::Step(a)) => servo::step(ctx, &a),
        Some(Command::Track(a)) => servo::track(ctx, &a),
        Some(Command::Trajectory(a)) => servo::trajectory(ctx, &a),
        Some(Command::Validate(a)) => servo::validate(ctx, &a),
        Some(Command::Ident(c)) => ident::run(ctx, &c),
        Some(Command::Vision(a)) => vision::run(ctx, &a),
        Some(Command::Calibrate(c)) => vision::calibrate(ctx, &c),
        Some(Command::Logs(c)) => logs::run(ctx, &c),
        Some(Command::Export(a)) => logs::export(ctx, &a),
        Some(Command::Emulate(a)) => device::emulate(ctx, &a),
        Some(Command::Ports(a)) => device::ports(ctx, &a),
        Some(Command::Doctor(a)) => device::doctor(ctx, &a),
        Some(Command::Strike(a)) => strike::strike(ctx, &a),
        Some(Command::Sim(c)) => strike::run(ctx, &c),
        Some(c @ (Command::Docs(_) | Command::Man | Command::Completions { .. })) => self_docs(&c),
    }
}

/// `docs cli`, `man` and `completions SHELL`: text from the CLI's definition.
fn self_docs(command: &Command) -> CmdResult {
    let text = match command {
        Command::Docs(crate::DocsCmd::Cli) => docs::markdown(),
        Command::Man => docs::man_page()?,
        Command::Completions { shell } => {
            let shell = match shell.as_str() {
                "bash" => clap_complete::Shell::Bash,
                "zsh" => clap_complete::Shell::Zsh,
                "fish" => clap_complete::Shell::Fish,
                other => anyhow::bail!("completions: no shell {other:?} (bash, zsh or fish)"),
            };
            docs::completions(shell)
        }
        _ => anyhow::bail!("not a documentation command"),
    };
    Ok(Output::new(serde_json::Value::Null, text))
}

fn finish(json: bool, result: CmdResult) -> i32 {
    match result {
        Ok(out) => {
            // A reader that went away (`| head`) is not an error of the run.
            use std::io::Write;
            let mut stdout = std::io::stdout().lock();
            let _ = if json {
                writeln!(
                    stdout,
                    "{}",
                    serde_json::to_string(&out.json).unwrap_or_else(|_| "{}".into())
                )
            } else if !out.text.is_empty() {
                writeln!(stdout, "{}", out.text.trim_end())
            } else {
                Ok(())
            };
            // A run a signal stopped says so in its exit status too.
            match ballstriker::signals::pending() {
                Some(sig) if out.status == 0 => ballstriker::signals::exit_status(sig),
                _ => out.status,
            }
        }
        Err(e) => {
            let msg = format!("{e:#}").replace(['\n', '\r'], " ");
            // One readable line, however long the input the message echoes.
            eprintln!("ballstriker: {}", ballstriker::inputs::clip_to(&msg, 1000));
            // A run whose link failed ran and failed: 1, not bad input.
            if e.chain()
                .any(|c| c.downcast_ref::<ballstriker::rig::LinkFailure>().is_some())
            {
                1
            } else {
                2
            }
        }
    }
}

fn check_profile(name: &str, set: &[String]) -> CmdResult {
    let p = profile::load(name, set)?;
    Ok(Output::new(
        json!({"ok": true, "source": p.source, "name": p.profile.meta.name, "sha256": p.hash_hex()}),
        format!("{}: ok ({})", p.source, p.profile.meta.name),
    ))
}

fn world(ctx: &Ctx) -> CmdResult {
    let w = ctx.world()?;
    let report = w.report();
    let mut text = format!(
        "world: {} (seed {}){}\n",
        report.kind.name(),
        report.seed,
        report
            .source
            .as_deref()
            .map(|s| format!(", from {s}"))
            .unwrap_or_default()
    );
    if report.parameters.is_empty() {
        text.push_str("the world is the profile: no value differs\n");
    } else {
        let width = report
            .parameters
            .iter()
            .map(|p| p.key.len())
            .max()
            .unwrap_or(0);
        text.push_str(&format!(
            "{:<width$}  {:>14}  {:>14}  {:>8}\n",
            "key", "profile", "world", "change"
        ));
        for p in &report.parameters {
            let change = if p.profile != 0.0 {
                format!("{:+.1} %", 100.0 * (p.world - p.profile) / p.profile.abs())
            } else {
                format!("{:+.3e}", p.world - p.profile)
            };
            text.push_str(&format!(
                "{:<width$}  {:>14.6e}  {:>14.6e}  {:>8}\n",
                p.key, p.profile, p.world, change
            ));
        }
    }
    if !report.effects.is_empty() {
        let width = report
            .effects
            .iter()
            .map(|e| e.key.len())
            .max()
            .unwrap_or(0);
        text.push_str(&format!(
            "\neffects the models leave out:\n{:<width$}  {:>12}  {:>12}  {:>25}\n",
            "key", "nominal", "world", "range"
        ));
        for e in &report.effects {
            text.push_str(&format!(
                "{:<width$}  {:>12.4e}  {:>12.4e}  {:>25}  {}\n",
                e.key,
                e.nominal,
                e.world,
                format!("[{:.3e}, {:.3e}]", e.min, e.max),
                e.reason
            ));
        }
    }
    Ok(Output::new(serde_json::to_value(&report)?, text))
}

fn show_profile(ctx: &Ctx) -> CmdResult {
    let p = &ctx.profile;
    Ok(Output::new(
        serde_json::to_value(&p.profile)?,
        p.text.clone(),
    ))
}

/// A clap value parser for a whole number from 0 to `max`: a negative one
/// or one too large is named as such (not "invalid digit").
fn whole(s: &str, max: u64) -> Result<u64, String> {
    let t = s.trim();
    let digits = t.strip_prefix('+').unwrap_or(t);
    if let Some(rest) = t.strip_prefix('-') {
        if !rest.is_empty() && rest.bytes().all(|b| b.is_ascii_digit()) {
            return Err(format!(
                "must be a whole number from 0 to {max}, not negative"
            ));
        }
    }
    if digits.is_empty() || !digits.bytes().all(|b| b.is_ascii_digit()) {
        return Err(format!("must be a whole number from 0 to {max}"));
    }
    match digits.parse::<u64>() {
        Ok(v) if v <= max => Ok(v),
        _ => Err(format!("is too large (at most {max})")),
    }
}

pub fn parse_u64(s: &str) -> Result<u64, String> {
    whole(s, u64::MAX)
}

pub fn parse_u32(s: &str) -> Result<u32, String> {
    whole(s, u64::from(u32::MAX)).map(|v| v as u32)
}

pub fn parse_u8(s: &str) -> Result<u8, String> {
    whole(s, u64::from(u8::MAX)).map(|v| v as u8)
}

pub fn parse_usize(s: &str) -> Result<usize, String> {
    whole(s, usize::MAX as u64).map(|v| v as usize)
}

/// Parse "X,Y" into two numbers.
pub fn parse_pair(s: &str) -> Result<(f64, f64), String> {
    let (a, b) = s
        .split_once(',')
        .ok_or_else(|| format!("expected X,Y, got '{}'", ballstriker::inputs::clip(s)))?;
    let x = a
        .trim()
        .parse::<f64>()
        .map_err(|_| format!("'{}' is not a number", ballstriker::inputs::clip(a)))?;
    let y = b
        .trim()
        .parse::<f64>()
        .map_err(|_| format!("'{}' is not a number", ballstriker::inputs::clip(b)))?;
    Ok((x, y))
}

/// Open the rig named by `--rig`: the simulated rig (default), or a serial one.
pub fn make_rig(ctx: &Ctx) -> anyhow::Result<Box<dyn ballstriker::rig::Rig>> {
    let rig = ctx.global.rig.as_str();
    if rig == "sim" || rig == "simulated" {
        return Ok(Box::new(make_sim_rig(ctx)?));
    }
    if let Some(spec) = rig.strip_prefix("serial:") {
        return Ok(Box::new(open_serial(spec, &ctx.profile.profile)?));
    }
    anyhow::bail!("--rig {rig}: expected 'sim' or 'serial:PATH[@BAUD]'")
}

/// The simulated rig `--rig sim` opens (its truth for scoring and its
/// cameras are the world's: only the binary's edge wires them).
pub fn make_sim_rig(ctx: &Ctx) -> anyhow::Result<ballstriker::sim::rig::SimRig> {
    make_sim_rig_marked(ctx, false)
}

/// The simulated rig, with a marker fixed on its paddle's face when
/// `paddle_marker` (the technician's part of `calibrate latency`).
pub fn make_sim_rig_marked(
    ctx: &Ctx,
    paddle_marker: bool,
) -> anyhow::Result<ballstriker::sim::rig::SimRig> {
    use ballstriker::sim::rig::{SimOptions, SimRig};
    {
        let opts = SimOptions {
            paddle_marker,
            ..if ctx.global.realtime {
                SimOptions::realtime(ctx.seed())
            } else {
                SimOptions::simulated(ctx.seed())
            }
        };
        let world = ctx.world()?;
        if opts.realtime {
            // Built from a helper thread at real-time priority (when
            // permitted) so the loop's thread inherits it, as the emulated
            // board's does; this thread keeps its own priority.
            let p = ctx.profile.profile.clone();
            let rig = std::thread::spawn(move || {
                ballstriker::rig::link::request_realtime_priority(20);
                SimRig::with_world(&p, &world, opts)
            })
            .join()
            .map_err(|_| anyhow::anyhow!("starting the simulated rig failed"))??;
            return Ok(rig);
        }
        Ok(SimRig::with_world(&ctx.profile.profile, &world, opts)?)
    }
}

/// Open `--rig serial:PATH[@BAUD]`, wait for the device to answer, and hand
/// it the controllers designed from `profile`.
pub fn open_serial(
    spec: &str,
    profile: &ballstriker::profile::Profile,
) -> anyhow::Result<ballstriker::rig::serial::SerialRig> {
    use ballstriker::rig::serial::{SerialRig, SerialSpec};
    let s: SerialSpec = spec
        .parse()
        .map_err(|e| anyhow::anyhow!("--rig serial:{spec}: {e}"))?;
    let mut rig = SerialRig::open(&s, std::time::Duration::from_secs(3))
        .map_err(|e| anyhow::anyhow!("--rig serial:{spec}: {e}"))?;
    rig.check_profile(profile)
        .map_err(|e| anyhow::anyhow!("--rig serial:{spec}: {e}"))?;
    rig.load_designs(profile)
        .map_err(|e| anyhow::anyhow!("--rig serial:{spec}: loading the controllers: {e}"))?;
    Ok(rig)
}

/// The gains in use, as JSON for manifests and plot captions.
pub fn gains_json(ctx: &Ctx) -> Value {
    ballstriker::export::plots::caption_gains(&ballstriker::rig::GainSet::from_profile(
        &ctx.profile.profile,
    ))
}

/// Start a run log in the logs folder.
pub fn start_log(
    ctx: &Ctx,
    kind: &str,
    columns: &[&str],
    extra: Value,
) -> anyhow::Result<ballstriker::export::runlog::RunLog> {
    start_log_in(
        &ballstriker::export::runlog::default_logs_dir(),
        ctx,
        kind,
        columns,
        extra,
    )
}

/// Start a run log in `logs_dir` (the console's steps: its session folder).
pub fn start_log_in(
    logs_dir: &std::path::Path,
    ctx: &Ctx,
    kind: &str,
    columns: &[&str],
    extra: Value,
) -> anyhow::Result<ballstriker::export::runlog::RunLog> {
    use ballstriker::export::runlog::{ManifestInfo, RunLog};
    let mut info = ManifestInfo::from_profile(&ctx.profile, ctx.command_line.clone());
    info.gains = gains_json(ctx);
    info.extra = extra;
    if ctx.is_sim() {
        let report = serde_json::to_value(ctx.world()?.report())?;
        if !info.extra.is_object() {
            info.extra = json!({});
        }
        if let Value::Object(m) = &mut info.extra {
            m.insert("world".into(), report);
        }
    }
    Ok(RunLog::create(logs_dir, kind, columns, info)?)
}

/// Export a finished run's plot when `--plot FILE` was given.
pub fn maybe_plot(
    ctx: &Ctx,
    run_dir: &std::path::Path,
    kind: &str,
) -> anyhow::Result<Option<String>> {
    use ballstriker::export::plots::export_plot;
    use ballstriker::export::runlog::RunData;
    let Some(out) = &ctx.global.plot else {
        return Ok(None);
    };
    let data = RunData::load(run_dir)?;
    export_plot(&data, kind, out, (1600, 1000))?;
    Ok(Some(out.display().to_string()))
}
