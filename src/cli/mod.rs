//! Command implementations. Each command returns an `Output` (a JSON object and
//! its human-readable text); `run` prints one or the other and maps errors to
//! exit status 2 with a one-line message.

pub mod design;
pub mod ident;
pub mod logs;
pub mod physics;
pub mod servo;
pub mod tui;
pub mod vision;

use crate::{Cli, Command, GlobalArgs, ProfileCmd};
use ballstriker::profile::{self, LoadedProfile};
use serde_json::{json, Value};

/// What a command produced.
pub struct Output {
    pub json: Value,
    pub text: String,
}

impl Output {
    pub fn new(json: Value, text: impl Into<String>) -> Self {
        Self {
            json,
            text: text.into(),
        }
    }
}

/// Shared state of one invocation: the global flags and the loaded profile.
pub struct Ctx {
    pub global: GlobalArgs,
    pub profile: LoadedProfile,
    /// The whole command line, for run manifests.
    pub command_line: Vec<String>,
}

impl Ctx {
    pub fn seed(&self) -> u64 {
        self.global.seed.unwrap_or(self.profile.profile.sim.seed)
    }
}

pub type CmdResult = anyhow::Result<Output>;

pub fn run(cli: Cli) -> i32 {
    let Cli { global, command } = cli;
    // `profile check NAME` validates a profile other than --profile: handle it first.
    if let Some(Command::Profile(ProfileCmd::Check { name: Some(name) })) = &command {
        return finish(global.json, check_profile(name, &global.set));
    }
    let loaded = match profile::load(&global.profile, &global.set) {
        Ok(p) => p,
        Err(e) => return finish(global.json, Err(e.into())),
    };
    let ctx = Ctx {
        global,
        profile: loaded,
        command_line: std::env::args().collect(),
    };
    let json = ctx.global.json;
    let result = match command {
        None => tui::run(&ctx, &tui::TuiArgs::default()),
        Some(Command::Tui(a)) => tui::run(&ctx, &a),
        Some(Command::Profile(ProfileCmd::Check { name: None })) => {
            check_profile(&ctx.global.profile.clone(), &ctx.global.set)
        }
        Some(Command::Profile(ProfileCmd::Check { name: Some(_) })) => {
            unreachable!("handled above")
        }
        Some(Command::Profile(ProfileCmd::Show)) => show_profile(&ctx),
        Some(Command::Status) => physics::status(&ctx),
        Some(Command::Predict(a)) => physics::predict(&ctx, &a),
        Some(Command::Flight(a)) => physics::flight(&ctx, &a),
        Some(Command::Model(a)) => physics::model(&ctx, &a),
        Some(Command::Design(c)) => design::run(&ctx, &c),
        Some(Command::Step(a)) => servo::step(&ctx, &a),
        Some(Command::Track(a)) => servo::track(&ctx, &a),
        Some(Command::Trajectory(a)) => servo::trajectory(&ctx, &a),
        Some(Command::Validate(a)) => servo::validate(&ctx, &a),
        Some(Command::Ident(c)) => ident::run(&ctx, &c),
        Some(Command::Vision(a)) => vision::run(&ctx, &a),
        Some(Command::Calibrate(c)) => vision::calibrate(&ctx, &c),
        Some(Command::Logs(c)) => logs::run(&ctx, &c),
        Some(Command::Export(a)) => logs::export(&ctx, &a),
    };
    finish(json, result)
}

fn finish(json: bool, result: CmdResult) -> i32 {
    match result {
        Ok(out) => {
            if json {
                println!(
                    "{}",
                    serde_json::to_string(&out.json).unwrap_or_else(|_| "{}".into())
                );
            } else if !out.text.is_empty() {
                println!("{}", out.text.trim_end());
            }
            0
        }
        Err(e) => {
            let msg = format!("{e:#}").replace('\n', " ");
            eprintln!("ballstriker: {msg}");
            2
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

fn show_profile(ctx: &Ctx) -> CmdResult {
    let p = &ctx.profile;
    Ok(Output::new(
        serde_json::to_value(&p.profile)?,
        p.text.clone(),
    ))
}

/// Parse "X,Y" into two numbers.
pub fn parse_pair(s: &str) -> Result<(f64, f64), String> {
    let (a, b) = s
        .split_once(',')
        .ok_or_else(|| format!("expected X,Y, got '{s}'"))?;
    let x = a
        .trim()
        .parse::<f64>()
        .map_err(|_| format!("'{a}' is not a number"))?;
    let y = b
        .trim()
        .parse::<f64>()
        .map_err(|_| format!("'{b}' is not a number"))?;
    Ok((x, y))
}

/// Open the rig named by `--rig`: the simulated rig (default), or a serial one.
pub fn make_rig(ctx: &Ctx) -> anyhow::Result<Box<dyn ballstriker::rig::Rig>> {
    use ballstriker::rig::sim::{SimOptions, SimRig};
    let rig = ctx.global.rig.as_str();
    if rig == "sim" || rig == "simulated" {
        let opts = if ctx.global.realtime {
            SimOptions::realtime(ctx.seed())
        } else {
            SimOptions::simulated(ctx.seed())
        };
        return Ok(Box::new(SimRig::new(&ctx.profile.profile, opts)?));
    }
    if let Some(path) = rig.strip_prefix("serial:") {
        anyhow::bail!("--rig serial:{path}: the serial rig is not available in this build yet (use --rig sim)");
    }
    anyhow::bail!("--rig {rig}: expected 'sim' or 'serial:PATH'")
}

/// The gains in use, as JSON for manifests and plot captions.
pub fn gains_json(ctx: &Ctx) -> Value {
    let c = &ctx.profile.profile.control;
    json!({
        "pan_kp": c.pid_pan.kp_nm_per_rad, "pan_ki": c.pid_pan.ki_nm_per_rad_s, "pan_kd": c.pid_pan.kd_nm_s_per_rad,
        "tilt_kp": c.pid_tilt.kp_nm_per_rad, "tilt_ki": c.pid_tilt.ki_nm_per_rad_s, "tilt_kd": c.pid_tilt.kd_nm_s_per_rad,
        "lqr_q_pos": c.lqr_pan.q_position, "lqr_q_vel": c.lqr_pan.q_velocity, "lqr_r": c.lqr_pan.r_torque,
    })
}

/// Start a run log in the logs folder.
pub fn start_log(
    ctx: &Ctx,
    kind: &str,
    columns: &[&str],
    extra: Value,
) -> anyhow::Result<ballstriker::export::runlog::RunLog> {
    use ballstriker::export::runlog::{default_logs_dir, ManifestInfo, RunLog};
    let mut info = ManifestInfo::from_profile(&ctx.profile, ctx.command_line.clone());
    info.gains = gains_json(ctx);
    info.extra = extra;
    Ok(RunLog::create(&default_logs_dir(), kind, columns, info)?)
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
