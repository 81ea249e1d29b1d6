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
