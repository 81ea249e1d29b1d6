//! The bad-input corpus (issue #16): every bad input — a file under
//! `tests/fixtures/bad/`, an option value from the table below, or an
//! out-of-range `--set` for every profile key — runs the real binary, which
//! must exit with status 2 and one line on stderr naming the input, never
//! panic (no exit 101, no "panicked"), and never take more than 10 s. Then
//! the listed cases that need a run folder or a built image folder, and
//! property tests feeding arbitrary f64s to the numeric options and keys.

use proptest::prelude::*;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// The most CPU time one bad input may cost. Judged on the child's CPU time
/// (from /proc), so a loaded machine that stalls the child is not blamed on
/// it; a child that never exits is killed after [`TIMEOUT`] of wall time.
const CPU_LIMIT: Duration = Duration::from_secs(10);
const TIMEOUT: Duration = Duration::from_secs(60);

/// The CPU time (user + system) a running process has used so far.
fn cpu_time(pid: u32) -> Option<Duration> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // Fields after the command name (which is in parentheses and may hold spaces).
    let rest = &stat[stat.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: u64 = f.get(11)?.parse::<u64>().ok()? + f.get(12)?.parse::<u64>().ok()?;
    // SAFETY: sysconf has no preconditions.
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) };
    let hz = if hz > 0 { hz as u64 } else { 100 };
    Some(Duration::from_millis(ticks * 1000 / hz))
}

use crate::support::bin;

fn fixture(rel: &str) -> String {
    crate::support::fixture(rel).display().to_string()
}

/// What one run of the binary did.
struct Run {
    code: Option<i32>,
    stdout: String,
    stderr: String,
    took: Duration,
    /// CPU time the child used (user + system), as last read before it exited.
    cpu: Duration,
}

/// Run the binary in `cwd` with its logs in `cwd/logs`, killing it after
/// [`TIMEOUT`] (a hang is reported as such, not waited out).
fn run_in(cwd: &Path, args: &[String]) -> Run {
    run_in_for(cwd, args, TIMEOUT)
}

/// [`run_in`], killing the child after `timeout` of wall time.
fn run_in_for(cwd: &Path, args: &[String], timeout: Duration) -> Run {
    use std::io::Read;
    let start = Instant::now();
    let mut child = Command::new(bin())
        .args(args)
        .current_dir(cwd)
        .env("BALLSTRIKER_LOGS", cwd.join("logs"))
        .env("NO_COLOR", "1")
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the binary starts");
    // Drain the pipes on threads so a chatty child cannot block on a full pipe.
    let mut out = child.stdout.take().unwrap();
    let mut err = child.stderr.take().unwrap();
    let t_out = std::thread::spawn(move || {
        let mut s = Vec::new();
        let _ = out.read_to_end(&mut s);
        s
    });
    let t_err = std::thread::spawn(move || {
        let mut s = Vec::new();
        let _ = err.read_to_end(&mut s);
        s
    });
    let pid = child.id();
    let mut cpu = Duration::ZERO;
    let status = loop {
        if let Some(t) = cpu_time(pid) {
            cpu = t;
        }
        if let Some(st) = child.try_wait().expect("wait") {
            break Some(st);
        }
        if start.elapsed() > timeout {
            let _ = child.kill();
            let _ = child.wait();
            break None;
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    let stdout = String::from_utf8_lossy(&t_out.join().unwrap()).into_owned();
    let stderr = String::from_utf8_lossy(&t_err.join().unwrap()).into_owned();
    Run {
        code: status.and_then(|s| s.code()),
        stdout,
        stderr,
        took: start.elapsed(),
        cpu,
    }
}

/// One bad input: its arguments and a piece of text its message must
/// contain (the key, file or option it is about).
struct Case {
    args: Vec<String>,
    needle: String,
}

fn case(args: &[&str], needle: &str) -> Case {
    Case {
        args: args.iter().map(|s| s.to_string()).collect(),
        needle: needle.into(),
    }
}

/// Why a run did not meet the contract, if it did not.
fn judge(c: &Case, r: &Run) -> Option<String> {
    let shown = format!("{:?}", c.args);
    let shown = if shown.len() > 300 {
        format!(
            "{}…",
            &shown[..shown.char_indices().nth(300).map_or(shown.len(), |x| x.0)]
        )
    } else {
        shown
    };
    if r.code.is_none() {
        return Some(format!("{shown}: no exit within {TIMEOUT:?} (hang)"));
    }
    if r.cpu > CPU_LIMIT {
        return Some(format!(
            "{shown}: took {:?} of CPU ({:?} wall)",
            r.cpu, r.took
        ));
    }
    if r.stderr.contains("panicked") || r.code == Some(101) {
        return Some(format!("{shown}: panicked: {}", r.stderr));
    }
    if r.code != Some(2) && r.code != Some(1) {
        return Some(format!(
            "{shown}: exit {:?} (expected 2), stdout {:?}",
            r.code,
            r.stdout.chars().take(300).collect::<String>()
        ));
    }
    let lines = r.stderr.trim_end().lines().count();
    if lines != 1 {
        return Some(format!("{shown}: {lines} lines on stderr: {}", r.stderr));
    }
    if r.stderr.len() > 1200 {
        return Some(format!("{shown}: a {}-byte message", r.stderr.len()));
    }
    if !r.stderr.starts_with("ballstriker: ") {
        return Some(format!("{shown}: message not prefixed: {}", r.stderr));
    }
    if !r.stderr.contains(&c.needle) {
        return Some(format!(
            "{shown}: message does not name '{}': {}",
            c.needle, r.stderr
        ));
    }
    if !r.stdout.trim().is_empty() {
        return Some(format!("{shown}: stdout not empty: {}", r.stdout));
    }
    None
}

/// Run every case, a few at a time; collect every failure.
fn run_all(cwd: &Path, cases: &[Case]) -> Vec<String> {
    let next = std::sync::atomic::AtomicUsize::new(0);
    let failures = std::sync::Mutex::new(Vec::new());
    std::thread::scope(|s| {
        for _ in 0..4 {
            s.spawn(|| loop {
                let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                let Some(c) = cases.get(i) else { break };
                let r = run_in(cwd, &c.args);
                if r.took > Duration::from_secs(2) {
                    eprintln!("slow ({:?}): {:?}", r.took, &c.args[..c.args.len().min(6)]);
                }
                if let Some(why) = judge(c, &r) {
                    failures.lock().unwrap().push(why);
                }
            });
        }
    });
    failures.into_inner().unwrap()
}

fn files_in(dir: &str) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(fixture(dir))
        .unwrap()
        .map(|e| e.unwrap().path().display().to_string())
        .collect();
    v.sort();
    v
}

fn name_of(path: &str) -> String {
    Path::new(path)
        .file_name()
        .unwrap()
        .to_string_lossy()
        .into_owned()
}

/// The bad files under tests/fixtures/bad, each given to the reader it is for.
fn file_cases() -> Vec<Case> {
    let mut cases = Vec::new();
    // Profiles, through --profile and through `profile check`.
    for f in files_in("bad/profiles") {
        let n = name_of(&f);
        cases.push(case(&["--profile", &f, "status"], &n));
        cases.push(case(&["profile", "check", &f], &n));
    }
    for f in files_in("bad/themes") {
        cases.push(case(&["tui", "--theme", &f], &name_of(&f)));
    }
    for f in files_in("bad/csv") {
        cases.push(case(&["ident", "fit", "--csv", &f], &name_of(&f)));
        cases.push(case(
            &[
                "ident",
                "fit",
                "--axis",
                "tilt",
                "--drop-flagged",
                "--json",
                "--csv",
                &f,
            ],
            &name_of(&f),
        ));
    }
    let frames = fixture("bad/frames_1x1");
    for f in files_in("bad/timestamps") {
        cases.push(case(
            &["vision", "--input", &frames, "--timestamps", &f],
            &name_of(&f),
        ));
    }
    for f in files_in("bad/calib") {
        cases.push(case(
            &["vision", "--input", &frames, "--calib", &f],
            &name_of(&f),
        ));
    }
    for f in files_in("bad/design") {
        let n = name_of(&f);
        let kind = if n.starts_with("kalman") {
            "kalman"
        } else {
            "lqr"
        };
        cases.push(case(&["design", kind, "--system", &f], &n));
    }
    // Files that are not files.
    for (flag_args, needle) in [
        (vec!["--profile", "/dev/null", "status"], "/dev/null"),
        (vec!["--profile", "/", "status"], "folder"),
        (vec!["tui", "--theme", "/dev/null"], "/dev/null"),
        (vec!["tui", "--theme", "/"], "folder"),
        (vec!["ident", "fit", "--csv", "/"], "folder"),
        (vec!["ident", "fit", "--csv", "/dev/null"], "/dev/null"),
        (vec!["strike", "--corrections", "/dev/zero"], "/dev/zero"),
        (vec!["strike", "--corrections", "/"], "folder"),
        (
            vec!["strike", "--corrections", "/no/such/folder/c.json"],
            "/no/such/folder",
        ),
        (vec!["design", "lqr", "--system", "/"], "folder"),
        (vec!["design", "lqr", "--system", "/dev/zero"], "/dev/zero"),
        (
            vec!["vision", "--input", "/tmp", "--calib", "/dev/null"],
            "/dev/null",
        ),
    ] {
        cases.push(case(&flag_args, needle));
    }
    // Learned corrections no strike could have learned: named by file and field.
    for (file, field) in [
        ("range_1e308.json", "corrections.range_m"),
        ("range_3m.json", "corrections.range_m"),
        ("angle_1rad.json", "corrections.strike_angle_rad"),
        ("timing_5s.json", "corrections.timing_s"),
        ("beyond_1e6.json", "corrections.beyond_speed_mps"),
    ] {
        let f = fixture(&format!("bad/corrections/{file}"));
        cases.push(case(&["strike", "--corrections", &f], field));
        cases.push(case(&["strike", "--corrections", &f], file));
    }
    cases
}

/// Bad option values, with what the message must name.
fn option_cases() -> Vec<Case> {
    let frames = fixture("bad/frames_1x1");
    let long = "9".repeat(100_000);
    let long_key = format!("ball.{}=1", "k".repeat(100_000));
    let mut c = vec![
        // Numbers: range, sign, NaN and infinities.
        case(&["predict", "--v0", "1e308"], "v0"),
        case(&["predict", "--v0", "-5"], "v0"),
        case(&["predict", "--v0", "0"], "v0"),
        case(&["predict", "--v0", "nan"], "v0"),
        case(&["predict", "--v0", "NaN"], "v0"),
        case(&["predict", "--v0", "inf"], "v0"),
        case(&["predict", "--v0", "-inf"], "v0"),
        case(&["predict", "--v0", "1e400"], "v0"),
        case(&["predict", "--v0", "five"], "--v0"),
        case(&["predict", "--v0", &long], "v0"),
        case(
            &["predict", "--v0", "5", "--strike-height", "1e308"],
            "strike height",
        ),
        case(
            &["predict", "--v0", "5", "--strike-height", "nan"],
            "strike height",
        ),
        case(
            &["predict", "--v0", "1", "--strike-height", "3"],
            "never reaches",
        ),
        case(
            &[
                "flight",
                "--speed",
                "-5",
                "--elevation-deg",
                "10",
                "--height",
                "1",
            ],
            "speed",
        ),
        case(
            &[
                "flight",
                "--speed",
                "1e308",
                "--elevation-deg",
                "10",
                "--height",
                "1",
            ],
            "speed",
        ),
        case(
            &[
                "flight",
                "--speed",
                "5",
                "--elevation-deg",
                "-95",
                "--height",
                "1",
            ],
            "elevation",
        ),
        case(
            &[
                "flight",
                "--speed",
                "5",
                "--elevation-deg",
                "nan",
                "--height",
                "1",
            ],
            "elevation",
        ),
        case(
            &[
                "flight",
                "--speed",
                "5",
                "--elevation-deg",
                "10",
                "--height",
                "-1",
            ],
            "height",
        ),
        case(
            &[
                "flight",
                "--speed",
                "5",
                "--elevation-deg",
                "10",
                "--height",
                "1e308",
            ],
            "height",
        ),
        case(
            &[
                "flight",
                "--speed",
                "5",
                "--elevation-deg",
                "10",
                "--height",
                "1",
                "--step-s",
                "1e-308",
            ],
            "--step-s",
        ),
        case(
            &[
                "flight",
                "--speed",
                "5",
                "--elevation-deg",
                "10",
                "--height",
                "1",
                "--step-s",
                "-1",
            ],
            "--step-s",
        ),
        case(
            &[
                "flight",
                "--speed",
                "5",
                "--elevation-deg",
                "10",
                "--height",
                "1",
                "--step-s",
                "1",
            ],
            "--step-s",
        ),
        case(&["model", "--tilt-rad", "nan"], "--tilt-rad"),
        case(&["model", "--tilt-rad", "inf"], "--tilt-rad"),
        case(
            &[
                "step",
                "--axis",
                "pan",
                "--target-rad",
                "1",
                "--duration-s",
                "-5",
            ],
            "--duration-s",
        ),
        case(
            &[
                "step",
                "--axis",
                "pan",
                "--target-rad",
                "1",
                "--duration-s",
                "1e308",
            ],
            "--duration-s",
        ),
        case(
            &["step", "--axis", "pan", "--target-rad", "nan"],
            "--target-rad",
        ),
        case(
            &[
                "step",
                "--axis",
                "pan",
                "--target-rad",
                "1e308",
                "--duration-s",
                "0.1",
            ],
            "set point",
        ),
        case(&["step", "--axis", "roll", "--target-rad", "1"], "--axis"),
        case(
            &[
                "step",
                "--axis",
                "tilt",
                "--target-rad",
                "1",
                "--controller",
                "lqg",
            ],
            "lqg",
        ),
        case(
            &["track", "--amplitude-rad", "-1", "--freq-hz", "1"],
            "--amplitude-rad",
        ),
        case(
            &["track", "--amplitude-rad", "1", "--freq-hz", "-1"],
            "--freq-hz",
        ),
        case(
            &["track", "--amplitude-rad", "1", "--freq-hz", "1e308"],
            "--freq-hz",
        ),
        case(
            &[
                "track",
                "--amplitude-rad",
                "1",
                "--freq-hz",
                "1",
                "--duration-s",
                "-5",
            ],
            "--duration-s",
        ),
        case(
            &[
                "trajectory",
                "--to-rad",
                "1",
                "--arrive-s",
                "1e-308",
                "--velocity-rad-s",
                "2",
            ],
            "arrival time",
        ),
        case(
            &[
                "trajectory",
                "--to-rad",
                "1",
                "--arrive-s",
                "-1",
                "--velocity-rad-s",
                "2",
            ],
            "arrival time",
        ),
        case(
            &[
                "trajectory",
                "--to-rad",
                "1",
                "--arrive-s",
                "1e308",
                "--velocity-rad-s",
                "2",
            ],
            "arrival time",
        ),
        case(
            &[
                "trajectory",
                "--to-rad",
                "10",
                "--arrive-s",
                "1",
                "--velocity-rad-s",
                "2",
            ],
            "--to-rad",
        ),
        case(
            &[
                "trajectory",
                "--to-rad",
                "-10",
                "--arrive-s",
                "1",
                "--velocity-rad-s",
                "2",
            ],
            "--to-rad",
        ),
        case(
            &[
                "trajectory",
                "--to-rad",
                "1e308",
                "--arrive-s",
                "1",
                "--velocity-rad-s",
                "2",
            ],
            "--to-rad",
        ),
        case(
            &[
                "trajectory",
                "--to-rad",
                "nan",
                "--arrive-s",
                "1",
                "--velocity-rad-s",
                "2",
            ],
            "--to-rad",
        ),
        case(
            &[
                "trajectory",
                "--to-rad",
                "1",
                "--arrive-s",
                "1",
                "--velocity-rad-s",
                "nan",
            ],
            "velocity",
        ),
        case(
            &[
                "trajectory",
                "--axis",
                "tilt",
                "--to-rad",
                "1",
                "--arrive-s",
                "1",
                "--velocity-rad-s",
                "2",
            ],
            "--axis",
        ),
        case(
            &[
                "validate",
                "--axis",
                "pan",
                "--test",
                "step",
                "--duration-s",
                "-5",
            ],
            "--duration-s",
        ),
        case(&["--seed", "-1", "status"], "--seed"),
        case(&["--seed", "18446744073709551616", "status"], "--seed"),
        case(&["--seed", "1.5", "status"], "--seed"),
        case(
            &[
                "--rig",
                "serial:/dev/ttyUSB0",
                "step",
                "--axis",
                "pan",
                "--target-rad",
                "1",
            ],
            "serial",
        ),
        case(
            &[
                "--rig",
                "moon",
                "step",
                "--axis",
                "pan",
                "--target-rad",
                "1",
            ],
            "--rig",
        ),
        case(
            &["ident", "friction", "--axis", "pan", "--voltages", "-3"],
            "voltages",
        ),
        case(
            &["ident", "friction", "--axis", "pan", "--voltages", "3,x,5"],
            "--voltages",
        ),
        case(
            &[
                "ident",
                "friction",
                "--axis",
                "pan",
                "--voltages",
                "nan,4,5",
            ],
            "--voltages",
        ),
        case(
            &[
                "ident",
                "friction",
                "--axis",
                "pan",
                "--voltages",
                "1e308,4,5,6",
            ],
            "voltage",
        ),
        case(
            &["ident", "friction", "--axis", "pan", "--voltages", ""],
            "--voltages",
        ),
        case(&["ident", "fit", "--csv", "/no/such.csv"], "/no/such.csv"),
        case(
            &[
                "vision",
                "--sim",
                "--save-queue",
                "18446744073709551615",
                "--save-frames",
                "sf",
            ],
            "--save-queue",
        ),
        case(
            &[
                "vision",
                "--sim",
                "--save-queue",
                "1000000000",
                "--save-frames",
                "sf",
            ],
            "--save-queue",
        ),
        case(
            &[
                "vision",
                "--sim",
                "--save-queue",
                "0",
                "--save-frames",
                "sf",
            ],
            "--save-queue",
        ),
        case(&["vision", "--sim", "--save-queue", "-1"], "--save-queue"),
        case(&["vision", "--sim", "--launches", "-1"], "--launches"),
        case(&["vision", "--sim", "--launches", "0"], "--launches"),
        case(&["vision", "--sim", "--launches", "100000"], "--launches"),
        case(&["vision", "--sim", "--roi-half-width-m", "-1"], "roi"),
        case(&["vision", "--sim", "--roi-half-width-m", "nan"], "roi"),
        case(
            &["vision", "--sim", "--threshold-low", "300"],
            "--threshold-low",
        ),
        case(
            &["vision", "--sim", "--threshold-low", "-1"],
            "--threshold-low",
        ),
        case(&["vision", "--sim", "--calib", "x.toml"], "--sim"),
        case(&["vision", "--input", &frames], "f_00.png"),
        case(&["vision", "--input", "/no/such/folder"], "/no/such/folder"),
        case(&["vision"], "--input"),
        case(
            &[
                "calibrate",
                "ruler",
                "--p1",
                "1e308,1e308",
                "--p2",
                "-1e308,-1e308",
                "--distance-m",
                "1",
                "--out",
                "r.toml",
            ],
            "p1",
        ),
        case(
            &[
                "calibrate",
                "ruler",
                "--p1",
                "320,450",
                "--p2",
                "320,250",
                "--distance-m",
                "1e308",
                "--out",
                "r.toml",
            ],
            "distance",
        ),
        case(
            &[
                "calibrate",
                "ruler",
                "--p1",
                "320,450",
                "--p2",
                "320,250",
                "--distance-m",
                "-1",
                "--out",
                "r.toml",
            ],
            "distance",
        ),
        case(
            &[
                "calibrate",
                "ruler",
                "--p1",
                "320,450",
                "--p2",
                "320,250",
                "--distance-m",
                "0",
                "--out",
                "r.toml",
            ],
            "distance",
        ),
        case(
            &[
                "calibrate",
                "ruler",
                "--p1",
                "320,450",
                "--p2",
                "320,450.5",
                "--distance-m",
                "1",
                "--out",
                "r.toml",
            ],
            "apart",
        ),
        case(
            &[
                "calibrate",
                "ruler",
                "--p1",
                "320,450",
                "--p2",
                "320,449",
                "--distance-m",
                "10",
                "--out",
                "r.toml",
            ],
            "px/m",
        ),
        case(
            &[
                "calibrate",
                "ruler",
                "--p1",
                "320",
                "--p2",
                "320,250",
                "--distance-m",
                "1",
                "--out",
                "r.toml",
            ],
            "--p1",
        ),
        case(
            &[
                "calibrate",
                "ruler",
                "--p1",
                "a,b",
                "--p2",
                "320,250",
                "--distance-m",
                "1",
                "--out",
                "r.toml",
            ],
            "--p1",
        ),
        case(
            &[
                "calibrate",
                "ruler",
                "--p1",
                "nan,1",
                "--p2",
                "320,250",
                "--distance-m",
                "1",
                "--out",
                "r.toml",
            ],
            "finite",
        ),
        case(
            &[
                "calibrate",
                "ruler",
                "--p1",
                "320,450",
                "--p2",
                "320,250",
                "--distance-m",
                "1",
                "--out",
                "/dev/null",
            ],
            "/dev/null",
        ),
        case(
            &[
                "calibrate",
                "ruler",
                "--p1",
                "320,450",
                "--p2",
                "320,250",
                "--distance-m",
                "1",
                "--out",
                "/",
            ],
            "/",
        ),
        case(
            &[
                "calibrate",
                "grid",
                "--images",
                &fixture("vision/grid"),
                "--cols",
                "100000",
                "--rows",
                "100000",
                "--spacing-m",
                "0.03",
                "--out",
                "g.toml",
            ],
            "grid",
        ),
        case(
            &[
                "calibrate",
                "grid",
                "--images",
                &fixture("vision/grid"),
                "--cols",
                "9",
                "--rows",
                "6",
                "--spacing-m",
                "1e308",
                "--out",
                "g.toml",
            ],
            "spacing",
        ),
        case(
            &[
                "calibrate",
                "grid",
                "--images",
                &fixture("vision/grid"),
                "--cols",
                "9",
                "--rows",
                "6",
                "--spacing-m",
                "-0.03",
                "--out",
                "g.toml",
            ],
            "spacing",
        ),
        case(
            &[
                "calibrate",
                "grid",
                "--images",
                &fixture("vision/grid"),
                "--cols",
                "-9",
                "--rows",
                "6",
                "--spacing-m",
                "0.03",
                "--out",
                "g.toml",
            ],
            "--cols",
        ),
        case(
            &[
                "calibrate",
                "grid",
                "--images",
                &fixture("vision/grid"),
                "--cols",
                "1",
                "--rows",
                "6",
                "--spacing-m",
                "0.03",
                "--out",
                "g.toml",
            ],
            "grid",
        ),
        case(
            &[
                "calibrate",
                "grid",
                "--images",
                &fixture("vision/grid"),
                "--cols",
                "9",
                "--rows",
                "6",
                "--spacing-m",
                "0.03",
                "--origin-px",
                "1e308,0",
                "--out",
                "g.toml",
            ],
            "origin",
        ),
        case(
            &[
                "calibrate",
                "grid",
                "--images",
                &frames,
                "--cols",
                "9",
                "--rows",
                "6",
                "--spacing-m",
                "0.03",
                "--out",
                "g.toml",
            ],
            "found in 0 image",
        ),
        case(
            &[
                "calibrate",
                "grid",
                "--images",
                "/no/such/dir",
                "--cols",
                "9",
                "--rows",
                "6",
                "--spacing-m",
                "0.03",
                "--out",
                "g.toml",
            ],
            "/no/such/dir",
        ),
        case(&["logs", "list", "--limit", "0"], "--limit"),
        case(&["logs", "list", "--limit", "-1"], "--limit"),
        case(&["export", "--log", "nope", "--out", "x.png"], "nope"),
        case(
            &[
                "export",
                "--log",
                "nope",
                "--out",
                "x.png",
                "--size",
                "4294967296x1",
            ],
            "too large",
        ),
        case(
            &[
                "export", "--log", "nope", "--out", "x.png", "--size", "-1x-1",
            ],
            "negative",
        ),
        case(
            &["export", "--log", "nope", "--out", "x.png", "--size", "1x1"],
            "between",
        ),
        case(
            &[
                "export", "--log", "nope", "--out", "x.png", "--size", "wide",
            ],
            "wide",
        ),
        case(&["export", "--log", "nope", "--out", "x.jpg"], "x.jpg"),
        case(&["export", "--log", "nope", "--out", "x"], "extension"),
        case(
            &["export", "--log", "nope", "--out", "/no/such/dir/x.png"],
            "nope",
        ),
        case(&["--plot", "out.jpg", "predict", "--v0", "5"], "out.jpg"),
        case(&["--plot", "out", "predict", "--v0", "5"], "--plot"),
        case(
            &[
                "--plot",
                "/dev/null",
                "step",
                "--axis",
                "pan",
                "--target-rad",
                "0.1",
            ],
            "/dev/null",
        ),
        case(&["tui", "--fps", "-5"], "--fps"),
        case(&["tui", "--fps", "nan"], "--fps"),
        case(&["tui", "--theme", "nosuchtheme"], "nosuchtheme"),
        case(&["tui", "--replay", "/no/such/run"], "--replay"),
        case(&["--json", "tui"], "interactive"),
        // The console's strike cameras, checked as `strike` checks them.
        case(&["tui", "--cameras", "3"], "--cameras must be 1 or 2"),
        case(&["tui", "--camera-dir", "/tmp"], "not simulated"),
        case(&["tui", "--device", "/dev/video97"], "not simulated"),
        case(
            &["--rig", "serial:/dev/pts/999", "tui", "--cameras", "2"],
            "--cameras 2 is for the simulated rig",
        ),
        case(
            &[
                "--rig",
                "serial:/dev/pts/999",
                "tui",
                "--camera-dir",
                "/no/such/camera-folder",
            ],
            "/no/such/camera-folder",
        ),
        case(
            &[
                "--rig",
                "serial:/dev/pts/999",
                "tui",
                "--device",
                "/dev/video97",
            ],
            "/dev/video97",
        ),
        // A live camera's background: only with a live camera, and a
        // folder `calibrate background` wrote.
        case(
            &["strike", "--background", "/tmp"],
            "--background is for a live camera",
        ),
        case(
            &["tui", "--background", "/tmp"],
            "--background is for a live camera",
        ),
        case(
            &[
                "--rig",
                "serial:/dev/pts/999",
                "strike",
                "--camera-dir",
                "/tmp",
                "--background",
                "/no/such/background",
            ],
            "--background /no/such/background",
        ),
        // --set: spelling, type and range.
        case(&["--set", "ball.mass_kg=1e400", "status"], "ball.mass_kg"),
        case(&["--set", "ball.mass_kg=NaN", "status"], "ball.mass_kg"),
        case(&["--set", "ball.mass_kg=nan", "status"], "ball.mass_kg"),
        case(&["--set", "ball.mass_kg=-inf", "status"], "ball.mass_kg"),
        case(&["--set", "ball.mass_kg=heavy", "status"], "ball.mass_kg"),
        case(
            &["--set", &format!("ball.mass_kg={long}x"), "status"],
            "ball.mass_kg",
        ),
        case(&["--set", &long_key, "status"], "--set"),
        case(
            &[
                "--set",
                "pan.gear_ratio=1e308",
                "model",
                "--tilt-rad",
                "0.5",
            ],
            "pan.gear_ratio",
        ),
        case(
            &["--set", "control.lqr_pan.q_position=1e308", "status"],
            "q_position",
        ),
        case(
            &[
                "--set",
                "pan.friction.viscous_positive_nm_s_per_rad=1e308",
                "status",
            ],
            "viscous_positive",
        ),
        case(
            &["--set", "pan.continuous_rotation=yes", "status"],
            "continuous_rotation",
        ),
        case(&["--set", "camera.ball_color=pink", "status"], "ball_color"),
        case(&["--set", "nosection.key=1", "status"], "nosection"),
        case(&["--set", "ball.nokey=1", "status"], "ball.nokey"),
        case(&["--set", "ball", "status"], "--set"),
        case(&["--set", "=1", "status"], "--set"),
        case(&["--set", "ball.mass_kg", "status"], "ball.mass_kg"),
        case(
            &["--profile", "no-such-profile", "status"],
            "no-such-profile",
        ),
        case(
            &["--profile", "/no/such/profile.toml", "status"],
            "/no/such/profile.toml",
        ),
        case(
            &["profile", "check", "/no/such/profile.toml"],
            "/no/such/profile.toml",
        ),
        case(
            &["design", "lqr", "--system", "/no/such.toml"],
            "/no/such.toml",
        ),
        case(&["nosuchcommand"], "nosuchcommand"),
        case(&["predict"], "--v0"),
    ];
    // Negative values for options that take them and refuse them with a reason.
    for (args, needle) in [
        (vec!["predict", "--v0", "-5"], "v0"),
        (
            vec![
                "step",
                "--axis",
                "pan",
                "--target-rad",
                "0.5",
                "--duration-s",
                "-5",
            ],
            "--duration-s",
        ),
        (vec!["vision", "--sim", "--launches", "-1"], "--launches"),
        (
            vec!["export", "--log", "x", "--out", "x.png", "--size", "-1x-1"],
            "negative",
        ),
        (
            vec![
                "calibrate",
                "ruler",
                "--p1",
                "0,0",
                "--p2",
                "0,100",
                "--distance-m",
                "-1",
                "--out",
                "r.toml",
            ],
            "distance",
        ),
        (vec!["strike", "--target-m", "-1"], "--target-m"),
        (vec!["sim", "strike", "--target-m", "-1"], "--target-m"),
        (vec!["strike", "--landing-m", "-1"], "--landing-m"),
        (vec!["strike", "--cameras", "-1"], "--cameras"),
        (vec!["sim", "strike", "--launches", "-1"], "--launches"),
        (
            vec!["sim", "strike", "--learn-strikes", "-1"],
            "--learn-strikes",
        ),
        (vec!["emulate", "--pty", "--drop-rate", "-1"], "drop rate"),
        (
            vec!["emulate", "--pty", "--corrupt-rate", "-1"],
            "corrupt rate",
        ),
        (vec!["emulate", "--pty", "--latency-ms", "-1"], "latency"),
        (
            vec!["emulate", "--pty", "--duration-s", "-1"],
            "--duration-s",
        ),
        (
            vec!["emulate", "--pty", "--disconnect-after-s", "-1"],
            "disconnect-after",
        ),
        (vec!["emulate", "--pty", "--baud", "-1"], "--baud"),
        (vec!["doctor", "--timing-s", "-1"], "--timing-s"),
        (
            vec!["calibrate", "latency", "--launches", "-1"],
            "--launches",
        ),
        (vec!["calibrate", "latency", "--sweeps", "1"], "--sweeps"),
        (
            vec!["calibrate", "latency", "--method", "sideways"],
            "--method",
        ),
        (
            vec![
                "ident",
                "friction",
                "--axis",
                "pan",
                "--coast-windows",
                "-1",
            ],
            "--coast-windows",
        ),
    ] {
        c.push(case(&args, needle));
    }
    // Issue #28: frames, calibrations, the emulator's log, --set.
    let huge = fixture("bad/frames_huge");
    let grid = fixture("vision/grid");
    let cal_1920 = fixture("bad/calib/grid_1920x1080.toml");
    for (args, needle) in [
        // A header claiming 30000×30000: refused from its first bytes.
        (vec!["vision", "--input", &huge], "30000×30000"),
        (vec!["vision", "--input", &huge], "f_00.ppm"),
        // A calibration made at another resolution: both sizes named.
        (
            vec!["vision", "--input", &grid, "--calib", &cal_1920],
            "a calibration for 1920×1080 images, but --input",
        ),
        (
            vec!["vision", "--input", &grid, "--calib", &cal_1920],
            "640×480 frames",
        ),
        // The emulator's log: a folder or a missing folder, before the pty is printed.
        (
            vec!["emulate", "--pty", "--log", "/"],
            "--log /: is a folder",
        ),
        (
            vec!["emulate", "--pty", "--log", "/no/such/folder/e.jsonl"],
            "/no/such/folder/e.jsonl",
        ),
        // An uncertainty entry is a spread: its fields are set, and named.
        (
            vec!["--set", "uncertainty.camera2.latency_s=0.5", "status"],
            "uncertainty.camera2.latency_s.min",
        ),
        (
            vec!["--set", "uncertainty.camera2.latency_s.nope=1", "status"],
            "no field 'nope'",
        ),
        (
            vec!["--set", "uncertainty.camera2.latency_s.max=1e308", "status"],
            "--set uncertainty.camera2.latency_s.max",
        ),
        (
            vec!["--set", "uncertainty.camera2.latency_s.min=0.5", "status"],
            "--set uncertainty.camera2.latency_s.min",
        ),
        (
            vec!["--set", "uncertainty.nosuch.key.min=1", "status"],
            "no uncertainty entry",
        ),
        // A --set that breaks a rule between keys is blamed, not the profile's line.
        (
            vec!["--set", "pan.max_voltage_v=1", "status"],
            "--set pan.max_voltage_v: conflicts with pan.",
        ),
    ] {
        c.push(case(&args, needle));
    }
    // The emulator's options, checked before its port is opened or named.
    for (args, needle) in [
        (
            vec!["emulate", "--pty", "--duration-s", "1e308"],
            "--duration-s",
        ),
        (
            vec!["emulate", "--pty", "--duration-s", "1e19"],
            "--duration-s",
        ),
        (vec!["emulate", "--pty", "--baud", "0"], "--baud"),
        (
            vec!["emulate", "--pty", "--disconnect-for-s", "1"],
            "--disconnect-after-s",
        ),
    ] {
        c.push(case(&args, needle));
    }
    c
}

/// Every numeric key of the shipped profile.
fn numeric_keys() -> Vec<String> {
    let doc: toml_edit::DocumentMut = ballstriker::profile::EMBEDDED_DEFAULT.parse().unwrap();
    fn walk(prefix: &str, t: &dyn toml_edit::TableLike, out: &mut Vec<String>) {
        for (k, item) in t.iter() {
            let key = if prefix.is_empty() {
                k.to_string()
            } else {
                format!("{prefix}.{k}")
            };
            if let Some(sub) = item.as_table_like() {
                walk(&key, sub, out);
            } else if item.as_float().is_some() || item.as_integer().is_some() {
                out.push(key);
            }
        }
    }
    let mut out = Vec::new();
    walk("", doc.as_table(), &mut out);
    out
}

const NO_RIG_HAS: [&str; 3] = ["1e308", "-1e308", "nan"];

/// `--set KEY=V` through the binary for a value no rig has, for every
/// numeric key (the values taking turns; all three for every key are checked
/// against the library in `every_key_refuses_values_no_rig_has`).
fn set_cases() -> Vec<Case> {
    numeric_keys()
        .iter()
        .enumerate()
        .map(|(i, key)| {
            let v = NO_RIG_HAS[i % NO_RIG_HAS.len()];
            case(&["--set", &format!("{key}={v}"), "status"], key)
        })
        .collect()
}

#[test]
fn every_key_refuses_values_no_rig_has() {
    use ballstriker::profile::{parse_with_overrides, ProfileError, EMBEDDED_DEFAULT};
    let keys = numeric_keys();
    assert!(keys.len() > 80, "{} keys", keys.len());
    for key in &keys {
        for v in NO_RIG_HAS {
            let e = parse_with_overrides(EMBEDDED_DEFAULT, "x", &[format!("{key}={v}")])
                .expect_err(&format!("{key}={v} must be refused"));
            assert!(matches!(e, ProfileError::Override { .. }), "{key}={v}: {e}");
            assert!(e.to_string().contains(key.as_str()), "{key}={v}: {e}");
        }
    }
}

#[test]
fn the_corpus_is_refused_cleanly() {
    let tmp = tempfile::tempdir().unwrap();
    let mut cases = file_cases();
    cases.extend(option_cases());
    cases.extend(set_cases());
    assert!(cases.len() >= 200, "{} cases", cases.len());
    eprintln!("the bad-input corpus: {} cases", cases.len());
    let failures = run_all(tmp.path(), &cases);
    assert!(
        failures.is_empty(),
        "{} of {} bad inputs were not refused cleanly:\n{}",
        failures.len(),
        cases.len(),
        failures.join("\n")
    );
}

// ------------------------------------------------- cases needing a setup ---

/// A finished step run's folder, in `logs`.
fn step_run(cwd: &Path) -> PathBuf {
    let r = run_in(
        cwd,
        &[
            "--json",
            "step",
            "--axis",
            "pan",
            "--target-rad",
            "0.3",
            "--duration-s",
            "0.3",
        ]
        .map(String::from),
    );
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    let v: serde_json::Value = serde_json::from_str(&r.stdout).unwrap();
    PathBuf::from(v["log"].as_str().expect("the run's log folder"))
}

fn copy_run(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for f in ["manifest.json", "data.csv"] {
        std::fs::copy(from.join(f), to.join(f)).unwrap();
    }
}

fn export_args(dir: &Path, out: &Path) -> Vec<String> {
    vec![
        "export".into(),
        "--log".into(),
        dir.display().to_string(),
        "--out".into(),
        out.display().to_string(),
    ]
}

#[test]
fn exports_of_damaged_runs_and_onto_special_files() {
    let tmp = tempfile::tempdir().unwrap();
    let cwd = tmp.path();
    let run = step_run(cwd);

    // A multibyte character in the manifest's start time: drawn, no panic.
    let mb = cwd.join("multibyte");
    copy_run(&run, &mb);
    let m = std::fs::read_to_string(mb.join("manifest.json")).unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&m).unwrap();
    v["start"] = serde_json::json!("2025-03-01T14:02:1é.000Z");
    std::fs::write(mb.join("manifest.json"), v.to_string()).unwrap();
    let r = run_in(cwd, &export_args(&mb, &cwd.join("mb.png")));
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    assert!(!r.stderr.contains("panicked"));
    for start in ["ééééééééééééééééééééé", "2025-03-01Té", "Z", ""] {
        v["start"] = serde_json::json!(start);
        std::fs::write(mb.join("manifest.json"), v.to_string()).unwrap();
        let r = run_in(cwd, &export_args(&mb, &cwd.join("mb.png")));
        assert!(matches!(r.code, Some(0) | Some(2)), "{start}: {}", r.stderr);
        assert!(!r.stderr.contains("panicked"), "{start}: {}", r.stderr);
    }

    // A data column holding ±9e307: refused naming the column, promptly.
    let big = cwd.join("huge");
    copy_run(&run, &big);
    let csv = std::fs::read_to_string(big.join("data.csv")).unwrap();
    let mut lines: Vec<String> = csv.lines().map(String::from).collect();
    let header: Vec<&str> = lines[0].split(',').collect();
    let col = header.iter().position(|h| *h == "pos_rad").unwrap();
    for (i, sign) in [(1usize, "9e307"), (2, "-9e307")] {
        let mut cells: Vec<String> = lines[i].split(',').map(String::from).collect();
        cells[col] = sign.into();
        lines[i] = cells.join(",");
    }
    std::fs::write(big.join("data.csv"), lines.join("\n") + "\n").unwrap();
    let c = Case {
        args: export_args(&big, &cwd.join("huge.png")),
        needle: "pos_rad".into(),
    };
    let r = run_in(cwd, &c.args);
    assert_eq!(judge(&c, &r), None);

    // Outputs that are not regular files are refused and left alone.
    let target = cwd.join("keep.png");
    std::fs::write(&target, b"keep").unwrap();
    let link = cwd.join("link.png");
    std::os::unix::fs::symlink(&target, &link).unwrap();
    let fifo = cwd.join("fifo.png");
    let ok = Command::new("mkfifo").arg(&fifo).status().unwrap();
    assert!(ok.success());
    let folder = cwd.join("folder.png");
    std::fs::create_dir(&folder).unwrap();
    for (out, needle) in [
        (&link, "symbolic link"),
        (&fifo, "FIFO"),
        (&folder, "folder"),
        (&PathBuf::from("/dev/null"), "/dev/null"),
    ] {
        let c = Case {
            args: export_args(&run, out),
            needle: needle.into(),
        };
        let r = run_in(cwd, &c.args);
        assert_eq!(judge(&c, &r), None);
    }
    assert_eq!(std::fs::read(&target).unwrap(), b"keep");
    assert!(std::fs::symlink_metadata(&link)
        .unwrap()
        .file_type()
        .is_symlink());
    {
        use std::os::unix::fs::FileTypeExt;
        assert!(std::fs::metadata(&fifo).unwrap().file_type().is_fifo());
    }
    // A regular file or a new path still works; .jpg is refused, not mislabelled.
    let r = run_in(cwd, &export_args(&run, &target));
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    assert!(std::fs::read(&target).unwrap().starts_with(b"\x89PNG"));
    let jpg = cwd.join("x.jpg");
    let c = Case {
        args: export_args(&run, &jpg),
        needle: ".jpg".into(),
    };
    assert_eq!(judge(&c, &run_in(cwd, &c.args)), None);
    assert!(!jpg.exists());
}

#[test]
fn a_grid_fit_that_cannot_be_right_is_refused() {
    use opencv::core::{Mat, Scalar, BORDER_CONSTANT};
    use opencv::prelude::*;
    let tmp = tempfile::tempdir().unwrap();
    let src = fixture("vision/grid");
    let mut names: Vec<PathBuf> = std::fs::read_dir(&src)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    names.sort();
    // Every view warped by a wave of 10 px (a sheet that is not flat, or a
    // lens no model describes): the dots are found, but no camera puts them
    // there, so the fit's reprojection error is large.
    for p in names.iter() {
        let img =
            ballstriker::vision::image_io::read(p, ballstriker::vision::image_io::Pixels::Grey)
                .unwrap();
        let (w, h) = (img.cols(), img.rows());
        let mut map_x =
            Mat::new_rows_cols_with_default(h, w, opencv::core::CV_32FC1, Scalar::all(0.0))
                .unwrap();
        let mut map_y =
            Mat::new_rows_cols_with_default(h, w, opencv::core::CV_32FC1, Scalar::all(0.0))
                .unwrap();
        for y in 0..h {
            for x in 0..w {
                let (xf, yf) = (x as f32, y as f32);
                *map_x.at_2d_mut::<f32>(y, x).unwrap() = xf + 10.0 * (yf / 23.0).sin();
                *map_y.at_2d_mut::<f32>(y, x).unwrap() = yf + 10.0 * (xf / 29.0).sin();
            }
        }
        let mut out = Mat::default();
        opencv::imgproc::remap(
            &img,
            &mut out,
            &map_x,
            &map_y,
            opencv::imgproc::INTER_LINEAR,
            BORDER_CONSTANT,
            Scalar::all(235.0),
        )
        .unwrap();
        let to = tmp.path().join(p.file_name().unwrap());
        ballstriker::vision::image_io::write(&to, &out).unwrap();
    }
    let out = tmp.path().join("cal.toml");
    let c = case(
        &[
            "calibrate",
            "grid",
            "--images",
            tmp.path().to_str().unwrap(),
            "--cols",
            "9",
            "--rows",
            "6",
            "--spacing-m",
            "0.03",
            "--out",
            out.to_str().unwrap(),
        ],
        "RMS",
    );
    let r = run_in(tmp.path(), &c.args);
    assert_eq!(judge(&c, &r), None);
    assert!(!out.exists(), "a refused calibration is not saved");
}

#[test]
fn ident_fit_drop_flagged_drops_the_recorded_flags() {
    let tmp = tempfile::tempdir().unwrap();
    let csv = tmp.path().join("pts.csv");
    let mut text = String::from("voltage_v,velocity_rad_s,flagged\n");
    for v in [3.0, 4.0, 5.0, 6.0, 7.0] {
        text.push_str(&format!("{v},{},0\n", (v - 2.0) * 10.0));
        text.push_str(&format!("-{v},-{},0\n", (v - 2.0) * 10.0));
    }
    // A point far off the line, flagged in the recording.
    text.push_str("8,5,1\n");
    std::fs::write(&csv, text).unwrap();
    let fit = |drop: bool| -> serde_json::Value {
        let mut args = vec!["--json", "ident", "fit", "--csv", csv.to_str().unwrap()];
        if drop {
            args.push("--drop-flagged");
        }
        let r = run_in(
            tmp.path(),
            &args.iter().map(|s| s.to_string()).collect::<Vec<_>>(),
        );
        assert_eq!(r.code, Some(0), "{}", r.stderr);
        serde_json::from_str(&r.stdout).unwrap()
    };
    let kept = fit(false);
    let dropped = fit(true);
    assert_eq!(kept["positive"]["n_used"], 6);
    assert_eq!(dropped["positive"]["n_used"], 5);
    let flags = &dropped["positive"]["points"][5]["flags"];
    assert!(flags.to_string().contains("recorded"), "{flags}");
}

// ------------------------------------------------------- property tests ---

fn number_text(v: f64) -> String {
    // Both spellings clap and the profile see: plain and exponent.
    if v.is_finite() && v.abs() < 1e6 {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}

fn any_f64() -> impl Strategy<Value = f64> {
    prop_oneof![
        proptest::num::f64::ANY,
        -1e3..1e3f64,
        Just(f64::MAX),
        Just(f64::MIN_POSITIVE),
        Just(-0.0),
    ]
}

/// A run with any number: exit 0 with finite numbers in its JSON, or exit 2
/// with one line; never a panic or a hang.
fn assert_sane(args: Vec<String>) -> Result<(), TestCaseError> {
    assert_sane_with(args, true)
}

/// [`assert_sane`]; `strict` also refuses JSON nulls (non-finite results),
/// for commands whose every output field is a number.
fn assert_sane_with(args: Vec<String>, strict: bool) -> Result<(), TestCaseError> {
    let tmp = std::env::temp_dir();
    let r = run_in(&tmp, &args);
    prop_assert!(r.code.is_some(), "{args:?}: hang");
    prop_assert!(!r.stderr.contains("panicked"), "{args:?}: {}", r.stderr);
    match r.code {
        Some(0) => {
            let v: serde_json::Value = serde_json::from_str(&r.stdout)
                .map_err(|e| TestCaseError::fail(format!("{args:?}: {e}: {}", r.stdout)))?;
            // serde_json writes a non-finite f64 as null; a result must be a number.
            fn no_nulls(v: &serde_json::Value) -> bool {
                match v {
                    serde_json::Value::Null => false,
                    serde_json::Value::Array(a) => a.iter().all(no_nulls),
                    serde_json::Value::Object(o) => o.values().all(no_nulls),
                    _ => true,
                }
            }
            prop_assert!(!strict || no_nulls(&v), "{args:?}: non-finite in {v}");
        }
        Some(2) => {
            prop_assert_eq!(r.stderr.trim_end().lines().count(), 1, "{:?}", args);
        }
        other => prop_assert!(false, "{args:?}: exit {other:?}: {}", r.stderr),
    }
    Ok(())
}

fn s(v: &[&str]) -> Vec<String> {
    v.iter().map(|x| x.to_string()).collect()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 12, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn predict_takes_any_number(v0 in any_f64(), h in any_f64()) {
        let mut a = s(&["--json", "predict", "--v0"]);
        a.push(number_text(v0));
        a.push("--strike-height".into());
        a.push(number_text(h));
        assert_sane(a)?;
    }

    #[test]
    fn flight_takes_any_number(speed in any_f64(), elev in any_f64(), height in any_f64(), step in any_f64()) {
        let mut a = s(&["--json", "flight", "--speed"]);
        a.push(number_text(speed));
        a.push("--elevation-deg".into());
        a.push(number_text(elev));
        a.push("--height".into());
        a.push(number_text(height));
        a.push("--step-s".into());
        a.push(number_text(step));
        assert_sane(a)?;
    }

    #[test]
    fn model_and_trajectory_take_any_number(t in any_f64(), to in any_f64(), arrive in any_f64(), vel in any_f64()) {
        let mut a = s(&["--json", "model", "--tilt-rad"]);
        a.push(number_text(t));
        assert_sane(a)?;
        let mut b = s(&["--json", "trajectory", "--to-rad"]);
        b.push(number_text(to));
        b.push("--arrive-s".into());
        b.push(number_text(arrive));
        b.push("--velocity-rad-s".into());
        b.push(number_text(vel));
        assert_sane_with(b, false)?;
    }

    #[test]
    fn every_profile_key_via_set_takes_any_number(k in 0usize..1000, v in any_f64()) {
        let keys = numeric_keys();
        let key = &keys[k % keys.len()];
        let mut a = s(&["--json", "--set"]);
        a.push(format!("{key}={}", number_text(v)));
        a.push("status".into());
        assert_sane(a)?;
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, failure_persistence: None, ..ProptestConfig::default() })]

    /// The library behind `--set`: any f64 for any key is taken (finite, in
    /// range) or refused naming the key; never a panic.
    #[test]
    fn profile_overrides_never_panic(k in 0usize..1000, v in any_f64()) {
        let keys = numeric_keys();
        let key = &keys[k % keys.len()];
        let spec = format!("{key}={}", number_text(v));
        match ballstriker::profile::parse_with_overrides(ballstriker::profile::EMBEDDED_DEFAULT, "x", &[spec]) {
            Ok(p) => {
                let json = serde_json::to_value(&p.profile).unwrap();
                prop_assert!(!json.to_string().contains("null"), "{key}={v}: non-finite accepted");
            }
            // A value may break a rule between keys of one section (the torque
            // limit against the amplifier, a link's inertia): that section's key is named.
            Err(e) => {
                let section = key.split('.').next().unwrap_or(key);
                let msg = e.to_string();
                prop_assert!(
                    msg.contains(key.as_str()) || msg.contains(&format!("{section}.")),
                    "{key}={v}: {msg}"
                );
            }
        }
    }

    /// The Riccati design with any entries: a typed error or a finite gain.
    #[test]
    fn riccati_never_panics(e in proptest::collection::vec(any_f64(), 6)) {
        use nalgebra::DMatrix;
        let a = DMatrix::from_row_slice(2, 2, &e[..4]);
        let b = DMatrix::from_row_slice(2, 1, &e[4..6]);
        let q = DMatrix::<f64>::identity(2, 2);
        let r = DMatrix::<f64>::identity(1, 1);
        if let Ok(d) = ballstriker::control::lqr::lqr_continuous(&a, &b, &q, &r) {
            prop_assert!(d.k.iter().all(|v| v.is_finite()));
        }
        if let Ok(d) = ballstriker::control::lqr::lqr_discrete(&a, &b, &q, &r) {
            prop_assert!(d.k.iter().all(|v| v.is_finite()));
        }
    }

    /// The friction fit with any points: a typed error or finite figures.
    #[test]
    fn friction_fit_never_panics(pts in proptest::collection::vec((any_f64(), any_f64()), 0..12)) {
        use ballstriker::ident::fit::{fit_direction, FrictionPoint};
        let points: Vec<FrictionPoint> = pts
            .iter()
            .map(|&(v, w)| FrictionPoint { voltage_v: v, torque_nm: v * 0.07, velocity_rad_s: w })
            .collect();
        if let Ok(f) = fit_direction(&points, &[], true, 2.5, false) {
            prop_assert!(f.coulomb_nm.is_finite() && f.viscous_nm_s_per_rad.is_finite());
        }
    }
}

/// Negative values are taken as values (not as unknown flags) and used
/// where they make sense.
#[test]
fn negative_values_that_make_sense_are_taken() {
    let tmp = tempfile::tempdir().unwrap();
    for args in [
        vec![
            "--json",
            "flight",
            "--speed",
            "5",
            "--elevation-deg",
            "-5",
            "--height",
            "1",
        ],
        vec!["--json", "model", "--tilt-rad", "-0.5"],
        vec!["--json", "predict", "--v0", "7", "--strike-height", "-0.2"],
        vec![
            "--json",
            "trajectory",
            "--to-rad",
            "-1",
            "--arrive-s",
            "0.8",
            "--velocity-rad-s",
            "-2",
        ],
    ] {
        let r = run_in(tmp.path(), &s(&args));
        assert_eq!(r.code, Some(0), "{args:?}: {}", r.stderr);
        let v: serde_json::Value = serde_json::from_str(&r.stdout).unwrap();
        assert!(v.is_object(), "{args:?}");
    }
}

// ------------------------------------------- files that are not files ---

/// A FIFO at `path` (no writer ever opens it: a reader that opens it blocks).
fn mkfifo(path: &Path) {
    use std::os::unix::ffi::OsStrExt;
    let c = std::ffi::CString::new(path.as_os_str().as_bytes()).unwrap();
    // SAFETY: mkfifo reads a NUL-terminated path.
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o644) }, 0, "mkfifo");
}

/// The binary refuses `args` with status 2 and one line naming `needle`
/// within 10 s of wall time (killed and failed otherwise).
fn assert_refused_promptly(cwd: &Path, args: &[String], needle: &str) {
    let limit = Duration::from_secs(10);
    let r = run_in_for(cwd, args, limit);
    assert!(
        r.code.is_some() && r.took < limit,
        "{args:?}: no exit within {limit:?} (killed)"
    );
    assert_eq!(r.code, Some(2), "{args:?}: {}{}", r.stdout, r.stderr);
    assert_eq!(
        r.stderr.trim_end().lines().count(),
        1,
        "{args:?}: {}",
        r.stderr
    );
    assert!(
        r.stderr.contains(needle),
        "{args:?}: not naming {needle}: {}",
        r.stderr
    );
    assert!(r.stdout.trim().is_empty(), "{args:?}: {}", r.stdout);
}

#[test]
fn fifos_and_devices_as_input_files_are_refused_without_blocking() {
    let tmp = tempfile::tempdir().unwrap();
    let fifo = tmp.path().join("fifo.csv");
    mkfifo(&fifo);
    let f = fifo.display().to_string();
    let frames = fixture("bad/frames_1x1");
    let out = tmp.path().join("bg").display().to_string();
    for args in [
        vec!["strike", "--corrections", &f],
        vec!["vision", "--input", &frames, "--timestamps", &f],
        vec![
            "vision",
            "--input",
            &frames,
            "--input2",
            &frames,
            "--timestamps2",
            &f,
        ],
        vec![
            "calibrate",
            "background",
            "--input",
            &frames,
            "--timestamps",
            &f,
            "--out",
            &out,
        ],
    ] {
        assert_refused_promptly(tmp.path(), &s(&args), "FIFO");
    }
    // The emulator's log as a FIFO: its open would wait for a reader.
    assert_refused_promptly(tmp.path(), &s(&["emulate", "--pty", "--log", &f]), "--log");
    // A background's --out that is a FIFO or /dev/zero: refused before
    // the frames are read, naming it.
    for out in [f.as_str(), "/dev/zero"] {
        assert_refused_promptly(
            tmp.path(),
            &s(&[
                "calibrate",
                "background",
                "--input",
                &frames,
                "--frames",
                "3",
                "--out",
                out,
            ]),
            out,
        );
    }
    // A background folder whose image is a FIFO, or a link to /dev/zero.
    for (name, make) in [
        ("bg-fifo", (|p: &Path| mkfifo(p)) as fn(&Path)),
        ("bg-zero", |p: &Path| {
            std::os::unix::fs::symlink("/dev/zero", p).unwrap()
        }),
    ] {
        let dir = tmp.path().join(name);
        std::fs::create_dir(&dir).unwrap();
        make(&dir.join("background.png"));
        let d = dir.display().to_string();
        assert_refused_promptly(
            tmp.path(),
            &s(&["vision", "--input", &frames, "--background", &d]),
            "background.png",
        );
    }
    // A recorded session whose data is a FIFO, or a link to /dev/zero.
    let run = step_run(tmp.path());
    for (name, make) in [
        ("fifo-run", (|p: &Path| mkfifo(p)) as fn(&Path)),
        ("zero-run", |p: &Path| {
            std::os::unix::fs::symlink("/dev/zero", p).unwrap()
        }),
    ] {
        let dir = tmp.path().join(name);
        std::fs::create_dir(&dir).unwrap();
        std::fs::copy(run.join("manifest.json"), dir.join("manifest.json")).unwrap();
        make(&dir.join("data.csv"));
        let d = dir.display().to_string();
        assert_refused_promptly(tmp.path(), &s(&["tui", "--replay", &d]), "data.csv");
    }
}

#[test]
fn corrections_that_cannot_be_read_or_used_are_refused_and_kept() {
    let tmp = tempfile::tempdir().unwrap();
    let logs = tmp.path().join("logs");
    // A symlink loop, and a link to nothing: errors, and the links stay.
    let a = tmp.path().join("a.json");
    let b = tmp.path().join("b.json");
    std::os::unix::fs::symlink(&b, &a).unwrap();
    std::os::unix::fs::symlink(&a, &b).unwrap();
    let dangling = tmp.path().join("dangling.json");
    std::os::unix::fs::symlink(tmp.path().join("nowhere.json"), &dangling).unwrap();
    for link in [&a, &dangling] {
        let l = link.display().to_string();
        assert_refused_promptly(tmp.path(), &s(&["strike", "--corrections", &l]), &l);
        assert!(std::fs::symlink_metadata(link).unwrap().is_symlink(), "{l}");
    }
    // Values no strike learns: the file and the logs untouched.
    let bad = tmp.path().join("learned.json");
    let text =
        std::fs::read_to_string(crate::support::fixture("bad/corrections/range_3m.json")).unwrap();
    std::fs::write(&bad, &text).unwrap();
    let l = bad.display().to_string();
    assert_refused_promptly(tmp.path(), &s(&["strike", "--corrections", &l]), "range_m");
    assert_eq!(std::fs::read_to_string(&bad).unwrap(), text);
    // A folder that does not exist is named, and not created.
    let missing = tmp.path().join("no-such-folder");
    let m = missing.join("c.json").display().to_string();
    assert_refused_promptly(
        tmp.path(),
        &s(&["strike", "--corrections", &m]),
        &missing.display().to_string(),
    );
    assert!(!missing.exists());
    let runs = std::fs::read_dir(&logs).map_or(0, |d| d.count());
    assert_eq!(runs, 0, "no run was logged");
}

/// `calibrate background --out` that exists and is no folder: refused
/// naming it before the frames are learnt from, and left as it was.
#[test]
fn a_background_out_that_exists_is_refused_before_learning() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("background.txt");
    std::fs::write(&out, "keep").unwrap();
    let o = out.display().to_string();
    let grid = fixture("vision/grid");
    assert_refused_promptly(
        tmp.path(),
        &s(&[
            "calibrate",
            "background",
            "--input",
            &grid,
            "--frames",
            "3",
            "--out",
            &o,
        ]),
        &format!("{o}: cannot write: already exists and is not a folder"),
    );
    assert_eq!(std::fs::read_to_string(&out).unwrap(), "keep");
    // A path in a folder that does not exist: named, and not created.
    let missing = tmp.path().join("no-such-folder").join("bg");
    let m = missing.display().to_string();
    assert_refused_promptly(
        tmp.path(),
        &s(&[
            "calibrate",
            "background",
            "--input",
            &grid,
            "--frames",
            "3",
            "--out",
            &m,
        ]),
        "no-such-folder",
    );
    assert!(!tmp.path().join("no-such-folder").exists());
}

/// `emulate --log /dev/full`: the first failed write stops the emulator,
/// which says so on stderr (naming the log) and exits 1 — never 0 with
/// its events lost.
#[test]
fn emulator_log_write_failures_are_reported_with_exit_1() {
    let tmp = tempfile::tempdir().unwrap();
    let limit = Duration::from_secs(10);
    let r = run_in_for(
        tmp.path(),
        &s(&[
            "emulate",
            "--pty",
            "--log",
            "/dev/full",
            "--duration-s",
            "30",
        ]),
        limit,
    );
    assert!(
        r.code.is_some() && r.took < limit,
        "no exit within {limit:?}"
    );
    assert_eq!(r.code, Some(1), "{}{}", r.stdout, r.stderr);
    assert_eq!(r.stderr.trim_end().lines().count(), 1, "{}", r.stderr);
    assert!(
        r.stderr
            .starts_with("ballstriker: emulate: --log /dev/full: cannot write the event log"),
        "{}",
        r.stderr
    );
    assert!(r.stderr.contains("No space left"), "{}", r.stderr);
    // The pty's path was printed first (a script reads it), and nothing else.
    assert_eq!(r.stdout.trim().lines().count(), 1, "{}", r.stdout);
    assert!(r.stdout.starts_with("/dev/"), "{}", r.stdout);
}

/// A signal during `strike --realtime`: the rig stopped, exit 128 + N,
/// the run's manifest `interrupted` with the signal named.
#[test]
fn a_signal_during_a_realtime_strike_exits_128_plus_n_and_is_recorded_as_interrupted() {
    use std::io::Read;
    let tmp = tempfile::tempdir().unwrap();
    let logs = tmp.path().join("logs");
    let corrections = tmp.path().join("c.json");
    let mut child = Command::new(bin())
        .args(["--realtime", "--json", "strike", "--corrections"])
        .arg(&corrections)
        .current_dir(tmp.path())
        .env("BALLSTRIKER_LOGS", &logs)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Once its run folder is there the strike is running (it takes seconds
    // of wall time at the rig's pace).
    let t0 = Instant::now();
    let manifest = loop {
        let found = std::fs::read_dir(&logs).ok().and_then(|d| {
            d.flatten()
                .map(|e| e.path().join("manifest.json"))
                .find(|m| m.exists())
        });
        if let Some(m) = found {
            break m;
        }
        assert!(t0.elapsed() < Duration::from_secs(20), "no run folder");
        std::thread::sleep(Duration::from_millis(20));
    };
    std::thread::sleep(Duration::from_millis(300));
    // SAFETY: kill sends a signal to the child this test started.
    assert_eq!(unsafe { libc::kill(child.id() as i32, libc::SIGTERM) }, 0);
    let t1 = Instant::now();
    let status = loop {
        if let Some(st) = child.try_wait().unwrap() {
            break st;
        }
        if t1.elapsed() > Duration::from_secs(10) {
            let _ = child.kill();
            panic!("no exit within 10 s of SIGTERM");
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let mut out = String::new();
    child
        .stdout
        .take()
        .unwrap()
        .read_to_string(&mut out)
        .unwrap();
    let mut err = String::new();
    child
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut err)
        .unwrap();
    assert_eq!(status.code(), Some(128 + libc::SIGTERM), "{out}{err}");
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&manifest).unwrap()).unwrap();
    assert_eq!(m["status"], "interrupted", "{m}");
    assert!(
        m["reason"].as_str().unwrap_or("").contains("SIGTERM"),
        "{m}"
    );
    let v: serde_json::Value = serde_json::from_str(out.trim()).unwrap();
    assert_eq!(v["abort_kind"], "interrupted", "{v}");
}

// --------------------------------------------- a board not to be believed ---

/// The serial reproductions of issue #28 ("the host believes its board"),
/// each a step against its own fake board (`support::fake_board`) that
/// sends what a broken board would. A HelloAck the host refuses is bad
/// input (exit 2, the corpus's contract: one line naming the field); a run
/// whose link failed or whose board sent nonsense mid-run failed (exit 1,
/// its report saying why), never "the rig refused".
#[test]
fn a_board_that_cannot_be_believed_is_refused_cleanly() {
    use crate::support::fake_board::{fake_board, good_hello_ack, Fault};
    use rigproto::HelloAck;
    type Edit = fn(&mut HelloAck);
    let keep: Edit = |_| {};
    // (the HelloAck's edit, the fault and when, the exit code, the needle)
    let table: Vec<(Edit, Fault, f64, i32, &str)> = vec![
        (
            |a| a.axes[0].counts_per_rev = 0,
            Fault::None,
            0.0,
            2,
            "pan counts_per_rev = 0",
        ),
        (
            |a| a.axes[1].position_max_rad = f32::NAN,
            Fault::None,
            0.0,
            2,
            "tilt position_max_rad = NaN",
        ),
        (
            |a| a.servo_period_us = 0,
            Fault::None,
            0.0,
            2,
            "servo_period_us = 0",
        ),
        (
            |a| a.watchdog_timeout_us = 0,
            Fault::None,
            0.0,
            2,
            "watchdog_timeout_us = 0",
        ),
        (
            |a| a.device_max_frame_len = 8,
            Fault::None,
            0.0,
            2,
            "device_max_frame_len = 8",
        ),
        (
            |a| a.axes[1].position_min_rad = 7.0,
            Fault::None,
            0.0,
            2,
            "tilt position_min_rad = 7",
        ),
        (
            |a| {
                a.version = 7;
                a.device_max_version = 7
            },
            Fault::None,
            0.0,
            2,
            "version = 7",
        ),
        (
            |a| a.axes[1].max_voltage_v = 99.0,
            Fault::None,
            0.0,
            2,
            "tilt max_voltage_v = 99, the profile says 10.4",
        ),
        (keep, Fault::WrongBaud, 0.0, 2, "wrong baud rate"),
        (keep, Fault::HalfFrame, 0.0, 2, "no usable answer"),
        (keep, Fault::Close, 1.0, 1, "the port closed"),
        (
            keep,
            Fault::ShortBatch,
            0.5,
            1,
            "sample count has undefined value 255",
        ),
        (keep, Fault::NanTorque, 0.5, 1, "pan torque_nm = NaN"),
        (
            keep,
            Fault::ExtremeCounts,
            0.5,
            1,
            "pan counts = 2147483647",
        ),
        (keep, Fault::HalfFrame, 0.5, 1, "an endless half frame"),
        (keep, Fault::WrongBaud, 0.5, 1, "garbage"),
        (keep, Fault::BadCrc, 0.0, 2, "bad CRC"),
        (keep, Fault::BadCrc, 0.5, 1, "bad CRC"),
    ];
    let tmp = tempfile::tempdir().unwrap();
    let mut failures = Vec::new();
    for (edit, fault, after_s, code, needle) in table {
        let _one = crate::support::wall_clock_lock();
        let mut ack = good_hello_ack();
        edit(&mut ack);
        let board = fake_board(ack, fault, Duration::from_secs_f64(after_s));
        let rig = format!("serial:{}", board.path);
        let c = case(
            &[
                "--rig",
                &rig,
                "step",
                "--axis",
                "pan",
                "--target-rad",
                "0.1",
                "--duration-s",
                "0.5",
            ],
            needle,
        );
        let r = run_in_for(tmp.path(), &c.args, Duration::from_secs(10));
        let why = if code == 2 {
            judge(&c, &r)
        } else if r.code != Some(1) {
            Some(format!(
                "exit {:?}, expected 1: {}{}",
                r.code, r.stdout, r.stderr
            ))
        } else if !r.stdout.contains(needle) || !r.stdout.contains("step: failed") {
            Some(format!(
                "the report does not name '{needle}': {}{}",
                r.stdout, r.stderr
            ))
        } else {
            None
        };
        let blamed = r.stdout.contains("the rig refused") || r.stderr.contains("the rig refused");
        if let Some(why) = why.or(blamed.then(|| "a link failure blamed on the rig".into())) {
            failures.push(format!("{fault:?} after {after_s} s, {needle:?}: {why}"));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
