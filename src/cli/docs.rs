//! The CLI's own documentation, from its clap definition: the first session
//! at the end of `--help`, one example under each command's `--help`, the
//! Markdown reference (`docs cli`, kept in `docs/cli.md`), the man page
//! (`man`) and shell completions (`completions SHELL`).

use crate::Cli;
use clap::{Arg, ArgAction, CommandFactory};
use std::fmt::Write as _;

/// What `ballstriker --help` ends with: the first session, command by command.
pub const FIRST_SESSION: &str = "\
Your first session (the whole walk: docs/guide.md; every flag: docs/cli.md):
  ballstriker                                   1. the console on the simulated rig (? for keys, q quits)
  ballstriker doctor                            2. check this host for a rig
  ballstriker --rig serial:/dev/ttyACM0 tui     3. the console on a rig's board (`ballstriker ports` lists them)
  ballstriker calibrate all --save              4. calibrate: every checklist step, saved into the rig's profile
  ballstriker calibrate status                     ... and what is fresh, stale or never done
  ballstriker strike --target-m 2.0             5. one strike at 2 m (add --landing-m R on a real rig)
  ballstriker logs list                         6. the runs, newest first; then a plot for the report:
  ballstriker export --log RUN --kind strikes --out strikes.png";

/// One example per command, by its path below `ballstriker`. Each is shown
/// under that command's `--help` and in docs/cli.md, and a test parses
/// every one against the CLI, so an example cannot name a flag that went.
pub const EXAMPLES: &[(&str, &str)] = &[
    ("profile", "ballstriker profile check rpi-2006"),
    ("profile check", "ballstriker profile check profiles/rpi-2006.toml"),
    (
        "profile show",
        "ballstriker --set ball.drag_coefficient=0.5 profile show",
    ),
    ("status", "ballstriker status --json"),
    ("world", "ballstriker --seed 3 world"),
    (
        "predict",
        "ballstriker predict --v0 7.25 --strike-height 0.5 --json",
    ),
    (
        "flight",
        "ballstriker flight --speed 6 --elevation-deg 30 --height 0.9",
    ),
    ("model", "ballstriker model --tilt-rad 0.785"),
    ("design", "ballstriker design lqr --system system.toml"),
    ("design lqr", "ballstriker design lqr --system system.toml --json"),
    ("design kalman", "ballstriker design kalman --system system.toml"),
    ("step", "ballstriker step --axis pan --target-rad 0.5 --json"),
    (
        "track",
        "ballstriker track --amplitude-rad 0.5 --freq-hz 1 --controller lqg",
    ),
    (
        "trajectory",
        "ballstriker trajectory --to-rad 1.2 --arrive-s 0.4 --velocity-rad-s 8",
    ),
    ("validate", "ballstriker validate --axis tilt --test step"),
    (
        "ident",
        "ballstriker ident friction --axis pan --plot pan-friction.png",
    ),
    (
        "ident friction",
        "ballstriker ident friction --axis tilt --save",
    ),
    ("ident fit", "ballstriker ident fit --csv points.csv --axis pan"),
    ("vision", "ballstriker vision --sim --launches 20 --json"),
    ("calibrate", "ballstriker calibrate all --save"),
    ("calibrate status", "ballstriker calibrate status"),
    (
        "calibrate all",
        "ballstriker calibrate all --from drag --save",
    ),
    ("calibrate report", "ballstriker calibrate report --out lab-book"),
    (
        "calibrate coverage",
        "ballstriker calibrate coverage --seeds 101-120 --only drag,friction-tilt",
    ),
    (
        "calibrate ruler",
        "ballstriker calibrate ruler --p1 320,80 --p2 320,400 --distance-m 1.0 --out ruler.toml",
    ),
    (
        "calibrate grid",
        "ballstriker calibrate grid --images grid/ --cols 7 --rows 5 --spacing-m 0.05 --out grid.toml",
    ),
    ("calibrate latency", "ballstriker calibrate latency --save"),
    (
        "calibrate launch-point",
        "ballstriker calibrate launch-point --save",
    ),
    (
        "calibrate background",
        "ballstriker calibrate background --sim --out background",
    ),
    ("calibrate drag", "ballstriker calibrate drag --launches 10 --save"),
    ("logs", "ballstriker logs list --limit 10"),
    ("logs list", "ballstriker logs list --limit 10"),
    (
        "logs stats",
        "ballstriker logs stats --log RUN --from-s 1 --to-s 2",
    ),
    (
        "export",
        "ballstriker export --log RUN --kind encoders --out encoders.png",
    ),
    ("tui", "ballstriker tui --theme light"),
    (
        "emulate",
        "ballstriker emulate --pty --camera-dir /tmp/cam --log /tmp/emu.jsonl",
    ),
    ("ports", "ballstriker ports --json"),
    ("doctor", "ballstriker doctor --timing-s 5"),
    ("strike", "ballstriker strike --target-m 2.0"),
    ("sim", "ballstriker sim strike --launches 40 --target-m 2.0"),
    ("sim detector", "ballstriker --seed 1 sim detector --worlds 5 --launches 40"),
    (
        "sim strike",
        "ballstriker sim strike --launches 200 --target-m 2.0 --cameras 2 --json",
    ),
    ("docs", "ballstriker docs cli > docs/cli.md"),
    ("docs cli", "ballstriker docs cli > docs/cli.md"),
    ("man", "ballstriker man > ballstriker.1"),
    ("completions", "ballstriker completions bash > ballstriker.bash"),
];

/// The CLI's definition with the first session and the examples attached.
pub fn command() -> clap::Command {
    let mut cmd = Cli::command().after_help(FIRST_SESSION);
    for (path, example) in EXAMPLES {
        let names: Vec<&str> = path.split(' ').collect();
        cmd = with_example(cmd, &names, example);
    }
    cmd
}

fn with_example(cmd: clap::Command, path: &[&str], example: &str) -> clap::Command {
    match path {
        [] => cmd.after_help(format!("Example:\n  {example}")),
        [first, rest @ ..] => {
            // A path that names no command is left alone (the tests say so).
            if cmd.find_subcommand(first).is_none() {
                return cmd;
            }
            cmd.mut_subcommand(*first, |sub| with_example(sub, rest, example))
        }
    }
}

/// Every command below the top one, depth first, with its path.
fn walk(cmd: &clap::Command, prefix: &str, out: &mut Vec<(String, clap::Command)>) {
    for sub in cmd.get_subcommands() {
        if sub.get_name() == "help" {
            continue;
        }
        let path = if prefix.is_empty() {
            sub.get_name().to_string()
        } else {
            format!("{prefix} {}", sub.get_name())
        };
        out.push((path.clone(), sub.clone()));
        walk(sub, &path, out);
    }
}

/// Every command's path below `ballstriker` (for the tests).
#[cfg(test)]
pub fn command_paths() -> Vec<String> {
    let mut cmd = command();
    cmd.build();
    let mut all = Vec::new();
    walk(&cmd, "", &mut all);
    all.into_iter().map(|(p, _)| p).collect()
}

fn is_auto(arg: &Arg) -> bool {
    matches!(arg.get_id().as_str(), "help" | "version")
}

/// How an argument is written: `--name <VALUE>`, `-s, --name`, `<NAME>`.
fn arg_label(arg: &Arg) -> String {
    let values = || {
        arg.get_value_names()
            .map(|v| {
                v.iter()
                    .map(|n| format!("<{n}>"))
                    .collect::<Vec<_>>()
                    .join(" ")
            })
            .unwrap_or_else(|| format!("<{}>", arg.get_id().as_str().to_uppercase()))
    };
    if arg.is_positional() {
        let v = values();
        return if arg.is_required_set() {
            v
        } else {
            format!("[{}]", v.trim_start_matches('<').trim_end_matches('>'))
        };
    }
    let mut s = String::new();
    if let Some(c) = arg.get_short() {
        s.push_str(&format!("-{c}"));
        if arg.get_long().is_some() {
            s.push_str(", ");
        }
    }
    if let Some(l) = arg.get_long() {
        s.push_str(&format!("--{l}"));
    }
    if arg.get_action().takes_values() {
        s.push(' ');
        s.push_str(&values());
    }
    s
}

fn arg_help(arg: &Arg) -> String {
    let mut help = arg
        .get_long_help()
        .or(arg.get_help())
        .map(|h| h.to_string())
        .unwrap_or_default()
        .replace('\n', " ");
    let mut notes = Vec::new();
    if arg.is_required_set() && !arg.is_positional() {
        notes.push("required".to_string());
    }
    if matches!(arg.get_action(), ArgAction::Append) {
        notes.push("repeatable".to_string());
    }
    let defaults: Vec<String> = arg
        .get_default_values()
        .iter()
        .map(|v| v.to_string_lossy().into_owned())
        .collect();
    if !defaults.is_empty() && arg.get_action().takes_values() {
        notes.push(format!("default: `{}`", defaults.join(",")));
    }
    let possible: Vec<String> = arg
        .get_possible_values()
        .iter()
        .filter(|p| !p.is_hide_set())
        .map(|p| format!("`{}`", p.get_name()))
        .collect();
    if !possible.is_empty() && arg.get_action().takes_values() {
        notes.push(format!("one of {}", possible.join(", ")));
    }
    if !notes.is_empty() {
        if !help.is_empty() && !help.ends_with('.') {
            help.push('.');
        }
        if !help.is_empty() {
            help.push(' ');
        }
        let _ = write!(help, "({})", notes.join("; "));
    }
    help
}

fn md_args(out: &mut String, args: &[&Arg]) {
    for arg in args {
        let help = arg_help(arg);
        let _ = writeln!(out, "- `{}`: {}", arg_label(arg), md_escape(&help));
    }
}

/// Table cells and list items: a `|` or a `<` outside code must not be read as markup.
fn md_escape(s: &str) -> String {
    let mut out = String::new();
    let mut in_code = false;
    for c in s.chars() {
        match c {
            '`' => {
                in_code = !in_code;
                out.push(c);
            }
            '<' if !in_code => out.push_str("&lt;"),
            '*' | '_' if !in_code => {
                out.push('\\');
                out.push(c);
            }
            _ => out.push(c),
        }
    }
    out
}

fn about(cmd: &clap::Command) -> String {
    cmd.get_long_about()
        .or(cmd.get_about())
        .map(|a| a.to_string())
        .unwrap_or_default()
}

/// `docs/cli.md`: every command and flag, from the clap definition.
pub fn markdown() -> String {
    let mut cmd = command();
    cmd.build();
    let mut out = String::new();
    out.push_str(
        "# The ballstriker CLI\n\n\
         <!-- Generated from the CLI's definition: do not edit. -->\n\
         Generated from the CLI's own definition; do not edit it by hand. After changing a\n\
         command or a flag, regenerate it with\n\n\
         ```sh\ncargo run --locked -- docs cli > docs/cli.md\n```\n\n\
         (a test, `docs::cli_md_matches_the_cli`, fails while it differs). The same definition gives\n\
         `ballstriker --help`, `ballstriker man` and `ballstriker completions bash|zsh|fish`.\n\
         How to use the commands together: [guide.md](guide.md); exit statuses, signals and what a\n\
         run keeps: [design.md](design.md#what-every-command-shares).\n\n",
    );
    let _ = writeln!(out, "## `ballstriker`\n");
    let _ = writeln!(out, "{}\n", md_escape(&about(&cmd)));
    let _ = writeln!(
        out,
        "```text\n{}\n```\n",
        cmd.render_usage().to_string().trim()
    );
    out.push_str("Global flags, accepted by every command:\n\n");
    let globals: Vec<&Arg> = cmd.get_arguments().filter(|a| !is_auto(a)).collect();
    md_args(&mut out, &globals);
    if let Some(after) = cmd.get_after_help() {
        let _ = writeln!(out, "\n```text\n{}\n```", after.to_string().trim_end());
    }
    out.push_str("\n## Commands\n\n");
    let mut all = Vec::new();
    walk(&cmd, "", &mut all);
    for (path, sub) in &all {
        let _ = writeln!(
            out,
            "- [`{path}`](#{}): {}",
            anchor(path),
            md_escape(
                sub.get_about()
                    .map(|a| a.to_string())
                    .unwrap_or_default()
                    .as_str()
            )
        );
    }
    for (path, sub) in &all {
        let level = if path.contains(' ') { "###" } else { "##" };
        let _ = writeln!(out, "\n{level} `ballstriker {path}`\n");
        let a = about(sub);
        if !a.is_empty() {
            let _ = writeln!(out, "{}\n", md_escape(&a));
        }
        let usage = sub.clone().render_usage().to_string();
        let _ = writeln!(
            out,
            "```text\n{}\n```",
            usage.trim().trim_start_matches("Usage: ")
        );
        let own: Vec<&Arg> = sub
            .get_arguments()
            .filter(|a| !is_auto(a) && !a.is_global_set())
            .collect();
        if !own.is_empty() {
            out.push('\n');
            md_args(&mut out, &own);
        }
        let subs: Vec<&clap::Command> = sub
            .get_subcommands()
            .filter(|s| s.get_name() != "help")
            .collect();
        if !subs.is_empty() {
            out.push_str("\nCommands: ");
            let names: Vec<String> = subs
                .iter()
                .map(|s| {
                    let p = format!("{path} {}", s.get_name());
                    format!("[`{}`](#{})", s.get_name(), anchor(&p))
                })
                .collect();
            out.push_str(&names.join(", "));
            out.push('\n');
        }
        if let Some(after) = sub.get_after_help() {
            let _ = writeln!(out, "\n```text\n{}\n```", after.to_string().trim_end());
        }
    }
    out
}

/// The GitHub-style anchor of a `ballstriker PATH` heading.
fn anchor(path: &str) -> String {
    format!("ballstriker-{}", path.replace(' ', "-"))
}

/// roff text: backslashes and hyphens escaped, no line starting with a control character.
fn roff(s: &str) -> String {
    let t = s.replace('\\', "\\\\").replace('-', "\\-");
    t.lines()
        .map(|l| {
            if l.starts_with('.') || l.starts_with('\'') {
                format!("\\&{l}")
            } else {
                l.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// The man page, ballstriker(1): the top command by clap_mangen, then every
/// command with its flags and its example.
pub fn man_page() -> std::io::Result<String> {
    let mut cmd = command();
    cmd.build();
    let man = clap_mangen::Man::new(cmd.clone())
        .source(format!("ballstriker {}", env!("CARGO_PKG_VERSION")))
        .manual("ballstriker manual");
    let mut buf: Vec<u8> = Vec::new();
    man.render_title(&mut buf)?;
    man.render_name_section(&mut buf)?;
    man.render_synopsis_section(&mut buf)?;
    man.render_description_section(&mut buf)?;
    man.render_options_section(&mut buf)?;
    man.render_subcommands_section(&mut buf)?;
    man.render_extra_section(&mut buf)?;
    let mut out = String::from_utf8_lossy(&buf).into_owned();
    out.push_str(".SH COMMANDS\n");
    let mut all = Vec::new();
    walk(&cmd, "", &mut all);
    for (path, sub) in &all {
        let _ = writeln!(out, ".SS \"ballstriker {}\"", roff(path));
        let a = about(sub);
        if !a.is_empty() {
            let _ = writeln!(out, "{}", roff(&a));
        }
        for arg in sub
            .get_arguments()
            .filter(|a| !is_auto(a) && !a.is_global_set())
        {
            let _ = writeln!(
                out,
                ".TP\n\\fB{}\\fR\n{}",
                roff(&arg_label(arg)),
                roff(&arg_help(arg))
            );
        }
        if let Some(after) = sub.get_after_help() {
            let _ = writeln!(out, ".PP\n.nf\n{}\n.fi", roff(after.to_string().trim_end()));
        }
    }
    out.push_str(
        ".SH FILES\n\
         .TP\n\\fIprofiles/\\fR\nThe shipped rig profiles (\\fB\\-\\-profile NAME\\fR).\n\
         .TP\n\\fI~/.config/ballstriker/profiles/\\fR\n\
         The rig's own profiles, which every save writes (\\fBBALLSTRIKER_RIG_PROFILES\\fR when set).\n\
         .TP\n\\fIlogs/\\fR\nOne folder per run: data.csv, manifest.json, telemetry.csv.\n\
         .SH SEE ALSO\n\
         docs/guide.md (the technician's guide), docs/console.md (the console's keys),\n\
         docs/cli.md (this reference in Markdown), docs/protocol.md (the serial protocol).\n",
    );
    Ok(out)
}

/// A completion script for `shell`, from the same definition.
pub fn completions(shell: clap_complete::Shell) -> String {
    let mut cmd = command();
    let mut buf: Vec<u8> = Vec::new();
    clap_complete::generate(shell, &mut cmd, "ballstriker", &mut buf);
    String::from_utf8_lossy(&buf).into_owned()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_command_has_one_example_and_every_example_a_command() {
        let paths = command_paths();
        for p in &paths {
            let n = EXAMPLES.iter().filter(|(e, _)| e == p).count();
            assert_eq!(
                n, 1,
                "`ballstriker {p}` has {n} examples in EXAMPLES (want one)"
            );
        }
        for (p, _) in EXAMPLES {
            assert!(
                paths.iter().any(|q| q == p),
                "EXAMPLES names `{p}`, which is no command"
            );
        }
    }

    #[test]
    fn every_example_parses() {
        for (path, example) in EXAMPLES {
            let argv: Vec<&str> = example
                .split(" > ")
                .next()
                .unwrap_or_default()
                .split_whitespace()
                .collect();
            assert_eq!(argv[0], "ballstriker", "{path}: {example}");
            if let Err(e) = command().try_get_matches_from(&argv) {
                panic!("the example of `{path}` does not parse: {example}\n{e}");
            }
        }
    }

    #[test]
    fn help_ends_with_the_first_session_and_subcommands_show_their_example() {
        let help = command().render_long_help().to_string();
        assert!(help
            .trim_end()
            .ends_with(FIRST_SESSION.lines().last().unwrap_or("")));
        let mut cmd = command();
        let strike = cmd
            .find_subcommand_mut("strike")
            .map(|c| c.render_long_help().to_string())
            .unwrap_or_default();
        assert!(
            strike.contains("Example:\n  ballstriker strike --target-m 2.0"),
            "{strike}"
        );
    }

    #[test]
    fn the_definition_is_consistent() {
        command().debug_assert();
    }
}
