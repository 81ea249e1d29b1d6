//! Helpers shared by the suite's areas: the binary, its JSON, a child killed
//! on drop, an emulator on a pty, and tmux for the console in a real terminal.
#![allow(dead_code)]

pub mod export;
pub mod fake_board;
pub mod tmux;

use serde_json::Value;
use std::ffi::OsStr;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

/// The binary under test.
pub fn bin() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_ballstriker"))
}

/// The binary, as an `assert_cmd` command.
pub fn bs() -> assert_cmd::Command {
    assert_cmd::Command::new(bin())
}

/// A file under `tests/fixtures`.
pub fn fixture(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(rel)
}

/// Run the binary with `args` and `--json` (logs in `logs`, if given), assert
/// it succeeded and return the one JSON value it printed.
pub fn run_json_in(logs: Option<&Path>, args: &[&str]) -> Value {
    let mut c = Command::new(bin());
    if let Some(l) = logs {
        c.env("BALLSTRIKER_LOGS", l);
    }
    let out = c
        .args(args)
        .arg("--json")
        .output()
        .expect("the binary runs");
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let s = String::from_utf8(out.stdout).expect("UTF-8 on stdout");
    assert_eq!(s.trim().lines().count(), 1, "exactly one JSON line: {s}");
    serde_json::from_str(&s).expect("one JSON value on stdout")
}

/// [`run_json_in`] with its logs in a fresh folder that is removed after.
pub fn run_json(args: &[&str]) -> Value {
    let logs = tempfile::tempdir().unwrap();
    run_json_in(Some(logs.path()), args)
}

/// A child process killed when the test ends, passed or not (a failed
/// assertion would otherwise leave it running).
pub struct KillOnDrop(pub Child);

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

impl std::ops::Deref for KillOnDrop {
    type Target = Child;
    fn deref(&self) -> &Child {
        &self.0
    }
}

impl std::ops::DerefMut for KillOnDrop {
    fn deref_mut(&mut self) -> &mut Child {
        &mut self.0
    }
}

/// `ballstriker ARGS… emulate --pty EXTRA…` (ARGS are the global options),
/// and the pty it serves on (the first line it prints).
pub fn emulator_on_a_pty(global: &[&str], extra: &[&OsStr]) -> (KillOnDrop, String) {
    let mut emu = Command::new(bin())
        .args(global)
        .args(["emulate", "--pty"])
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("the emulator starts");
    let mut line = String::new();
    BufReader::new(emu.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    let pty = line.trim().to_string();
    let emu = KillOnDrop(emu);
    assert!(pty.starts_with("/dev/"), "first line {line:?}");
    (emu, pty)
}

/// One wall-clock rig (an emulator or a fake board and a host at 1 kHz) at
/// a time: on a 2-core machine two at once starve each other.
pub fn wall_clock_lock() -> std::sync::MutexGuard<'static, ()> {
    static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());
    ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner())
}

/// The Bayesian feedback's first step on the range bias under profile `p`:
/// the prior's variance (and a strike's drift) against one strike's
/// scatter and the tape's (what a first landing error is multiplied by).
pub fn first_range_gain(p: &ballstriker::profile::Profile) -> f64 {
    let b = p.strike.feedback_range_m;
    let prior = b.prior.powi(2) + b.drift.powi(2);
    prior / (prior + b.strike.powi(2) + p.strike.landing_tape_sigma_m.powi(2))
}

/// The embedded profile, as the CLI reads it with no `--profile`.
pub fn embedded_profile() -> ballstriker::profile::Profile {
    ballstriker::profile::parse(ballstriker::profile::EMBEDDED_DEFAULT, "<embedded>")
        .unwrap()
        .profile
}
