//! The real binary in a real terminal: tmux runs `ballstriker` (the console
//! on the simulated rig at wall-clock pace) in a shell, the test types keys
//! with `send-keys` and reads the screen with `capture-pane`. It visits every
//! pane, runs a short friction sweep, makes a launch test, exports a PNG and
//! quits, then checks the shell is back (the terminal was restored) and the
//! session's run log was written. Without tmux the tests fail: it is part of the set-up.

use std::path::{Path, PathBuf};
use std::process::Command;

use crate::support::emulator_on_a_pty;
use crate::support::tmux::Tmux;

/// Replace a field's value: open it, clear it, type, accept.
fn set_field(t: &Tmux, value: &str) {
    t.keys(&["Enter"]);
    for _ in 0..8 {
        t.keys(&["BSpace"]);
    }
    t.text(value);
    t.keys(&["Enter"]);
}

/// After `e`: wait for "exported PATH" (a path other than `previous`),
/// check the file is a PNG and return its path.
fn exported_png(t: &Tmux, dir: &Path, previous: Option<&Path>) -> PathBuf {
    // "exporting …" first, then "exported PATH" (or why not) when the job ends.
    let line_of = |s: &str| {
        s.lines()
            .find(|l| l.contains("exported ") || l.contains("export failed"))
            .map(|l| l.trim().to_string())
    };
    let fresh = |s: &str| {
        line_of(s).is_some_and(|l| {
            previous.is_none_or(|p| dir.join(l.trim_start_matches("exported ").trim()) != p)
        })
    };
    let s = t.wait_for_screen(fresh, 60);
    let line = line_of(&s).unwrap();
    assert!(line.starts_with("exported "), "{line}");
    let png = dir.join(line.trim_start_matches("exported ").trim());
    let bytes = std::fs::read(&png).unwrap_or_else(|e| panic!("{}: {e}", png.display()));
    assert_eq!(&bytes[1..4], b"PNG");
    png
}

fn run_dir(dir: &Path) -> PathBuf {
    std::fs::read_dir(dir.join("logs"))
        .expect("a logs folder")
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .find(|p| p.to_string_lossy().contains("-console-"))
        .expect("a console run log")
}

#[test]
fn console_end_to_end_in_tmux() {
    let dir = tempfile::tempdir().unwrap();
    let profile = dir.path().join("rig.toml");
    std::fs::write(&profile, ballstriker::profile::EMBEDDED_DEFAULT).unwrap();
    let t = Tmux::start(dir.path(), 120, 40);
    t.wait_for("e2e$", 30);
    let exe = env!("CARGO_BIN_EXE_ballstriker");
    t.text(&format!("{exe} --profile {}", profile.display()));
    t.keys(&["Enter"]);
    let s = t.wait_for("1 Encoders", 60);
    assert!(s.contains("position (rad)"), "{s}");
    t.wait_for("servo ", 30);

    // Every pane, by number and by Tab.
    t.keys(&["2"]);
    t.wait_for("thresholded frame", 30);
    t.keys(&["Tab"]);
    t.wait_for("fit (95 % CI) vs profile", 30);
    t.keys(&["Tab"]);
    t.wait_for("gains (Enter edits", 30);
    t.keys(&["5"]);
    t.wait_for("launch test", 30);
    // One strike camera by default; c switches to both (the default
    // profile has a [camera2]) and back.
    t.wait_for("one (c: two)", 30);
    t.keys(&["c"]);
    t.wait_for("two, [camera2] too (c)", 30);
    t.keys(&["c"]);
    t.wait_for("one (c: two)", 30);
    t.keys(&["BTab"]);
    t.wait_for("gains (Enter edits", 30);
    t.keys(&["?"]);
    t.wait_for("Gains — keys", 30);
    t.keys(&["Escape"]);
    t.keys(&["1"]);
    t.wait_for("velocity (rad/s)", 30);

    // Smaller terminals: the console redraws to fit, down to 20×5.
    t.resize(80, 24);
    // Until the console has redrawn, tmux shows the old frame cut to the new
    // size: wait for the new frame's bottom line (the e-stop key) as well.
    t.wait_for_screen(
        |s| s.lines().count() <= 24 && s.contains("1 Encoders") && s.contains("E-STOP"),
        30,
    );
    t.resize(20, 5);
    t.wait_for_screen(|s| s.lines().count() <= 5 && s.contains("disarmed"), 30);
    t.resize(120, 40);
    t.wait_for_screen(|s| s.contains("torque (N·m)") && s.lines().count() > 30, 30);

    // A short friction sweep on the pan: 4 to 8 V, three steps each way.
    t.keys(&["3"]);
    t.wait_for("lowest |V|", 30);
    t.keys(&["A"]);
    t.wait_for("ARMED", 30);
    t.keys(&["j"]);
    set_field(&t, "4");
    t.keys(&["j"]);
    set_field(&t, "8");
    t.keys(&["j"]);
    set_field(&t, "3");
    let s = t.wait_for("3 (both signs)", 30);
    assert!(s.contains("4 V") && s.contains("8 V"), "{s}");
    t.keys(&["r"]);
    t.wait_for("running", 30);
    let s = t.wait_for("done 100 %", 150);
    assert!(s.contains("R²"), "{s}");

    // Export the friction plot.
    t.keys(&["e"]);
    let friction_png = exported_png(&t, dir.path(), None);
    // At 80×24 the plan and the fit shrink and the chart keeps the body's
    // larger part.
    t.resize(80, 24);
    // A capture can land mid-redraw: wait for the whole frame, status
    // line included.
    let s = t.wait_for_screen(
        |s| {
            s.lines().count() <= 24
                && s.contains("torque (N·m) vs velocity")
                && s.lines()
                    .rfind(|l| !l.trim().is_empty())
                    .is_some_and(|l| l.contains("rpi-2006"))
        },
        30,
    );
    assert!(s.contains("sweep pan") && s.contains("fit + Fc"), "{s}");
    let status = s.lines().rfind(|l| !l.trim().is_empty()).unwrap_or("");
    assert!(
        status.contains("E-STOP") && status.contains("rpi-2006"),
        "{status}"
    );
    t.resize(120, 40);
    t.wait_for_screen(|s| s.lines().count() > 30 && s.contains("lowest |V|"), 30);

    // A launch test: arm (the sweep disarms at its end), launch, wait for the crossing.
    t.keys(&["5"]);
    t.wait_for("launch test", 30);
    t.keys(&["A"]);
    t.wait_for("armed: l launches", 30);
    t.keys(&["l"]);
    let s = t.wait_for("crossed the zone", 30);
    assert!(
        s.contains("prediction error") || s.contains("no prediction"),
        "{s}"
    );

    // Export this pane's plot.
    t.keys(&["e"]);
    exported_png(&t, dir.path(), Some(&friction_png));

    // Quit: armed, so it asks first; then the shell is back.
    t.keys(&["q"]);
    t.wait_for("Disarm and quit?", 30);
    t.keys(&["y"]);
    let s = t.wait_for("console closed", 30);
    assert!(
        !s.contains("1 Encoders"),
        "the UI is gone after quitting:\n{s}"
    );
    t.wait_for("e2e$", 30);

    // The session's run log was finished.
    let run = run_dir(dir.path());
    let manifest = std::fs::read_to_string(run.join("manifest.json")).unwrap();
    assert!(manifest.contains("\"status\": \"completed\""), "{manifest}");
    assert!(manifest.contains("\"kind\": \"console\""), "{manifest}");
    let csv = std::fs::read_to_string(run.join("data.csv")).unwrap();
    assert!(csv.lines().count() > 100, "the log holds samples");
    assert!(csv.starts_with("t_s,pan_rad,tilt_rad"), "{}", &csv[..60]);
    // Its diagnostic trace went into the run folder, not onto the screen.
    let trace = std::fs::read_to_string(run.join("trace.log")).unwrap();
    assert!(trace.contains("console session started"), "{trace}");
    assert!(
        trace.contains("operator") && trace.contains("Arm"),
        "{trace}"
    );
}

/// The console's process (the ballstriker under the tmux shell).
fn console_pid(dir: &Path) -> Option<u32> {
    let exe = env!("CARGO_BIN_EXE_ballstriker");
    let out = Command::new("pgrep")
        .args([
            "-f",
            &format!("^{exe} --profile {}", dir.join("rig.toml").display()),
        ])
        .output()
        .ok()?;
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .next()?
        .trim()
        .parse()
        .ok()
}

#[test]
fn a_signal_to_the_armed_console_e_stops_restores_the_terminal_and_logs_it() {
    for signal in ["HUP", "TERM", "INT"] {
        let dir = tempfile::tempdir().unwrap();
        let profile = dir.path().join("rig.toml");
        std::fs::write(&profile, ballstriker::profile::EMBEDDED_DEFAULT).unwrap();
        let t = Tmux::start(dir.path(), 120, 40);
        t.wait_for("e2e$", 30);
        let exe = env!("CARGO_BIN_EXE_ballstriker");
        t.text(&format!(
            "{exe} --profile {}; echo exit=$?",
            profile.display()
        ));
        t.keys(&["Enter"]);
        t.wait_for("1 Encoders", 30);
        t.keys(&["A"]);
        t.wait_for("ARMED", 30);
        let pid = console_pid(dir.path()).expect("the console's pid");
        let ok = Command::new("kill")
            .args([&format!("-{signal}"), &pid.to_string()])
            .status()
            .unwrap()
            .success();
        assert!(ok);
        // The shell is back: the terminal was restored, with the signal's status.
        let want = match signal {
            "HUP" => "exit=129",
            "INT" => "exit=130",
            _ => "exit=143",
        };
        t.wait_for(want, 30);
        let run = run_dir(dir.path());
        let manifest: serde_json::Value =
            serde_json::from_slice(&std::fs::read(run.join("manifest.json")).unwrap()).unwrap();
        assert_eq!(manifest["status"], "interrupted", "{signal}: {manifest}");
        assert!(manifest["end"].is_string(), "{manifest}");
        let data = std::fs::read_to_string(run.join("data.csv")).unwrap();
        let header: Vec<&str> = data.lines().next().unwrap().split(',').collect();
        let last: Vec<f64> = data
            .lines()
            .last()
            .unwrap()
            .split(',')
            .map(|v| v.parse().unwrap())
            .collect();
        let col = |name: &str| last[header.iter().position(|h| *h == name).unwrap()];
        assert_eq!(col("armed"), 0.0, "{signal}: the last row is disarmed");
        assert_eq!(col("pan_torque_nm"), 0.0);
        assert_eq!(col("tilt_torque_nm"), 0.0);
    }
}

/// The console on a serial rig: `emulate --pty` as the board, the console
/// on `--rig serial:PTY`. The status bar shows the link (frames, round
/// trip), the rig arms over the link, and when the board goes away the
/// console says the link is lost and still quits cleanly.
#[test]
fn the_console_drives_a_serial_rig_over_a_pty() {
    let dir = tempfile::tempdir().unwrap();
    let profile = dir.path().join("rig.toml");
    std::fs::write(&profile, ballstriker::profile::EMBEDDED_DEFAULT).unwrap();
    let exe = env!("CARGO_BIN_EXE_ballstriker");
    let (mut emu, pty) = emulator_on_a_pty(
        &["--seed", "11"],
        &["--watchdog-ms".as_ref(), "1000".as_ref()],
    );
    let t = Tmux::start(dir.path(), 200, 50);
    t.wait_for("e2e$", 30);
    t.text(&format!(
        "{exe} --profile {} --rig serial:{pty}; echo exit=$?",
        profile.display()
    ));
    t.keys(&["Enter"]);
    t.wait_for("1 Encoders", 60);
    // The link's counters in the status bar, frames flowing.
    let s = t.wait_for_screen(|s| s.contains(" link tx ") && s.contains(" rtt "), 30);
    assert!(!s.contains("LINK LOST"), "{s}");
    // No strike camera was given: the Strike pane says how to give one.
    t.keys(&["5"]);
    t.wait_for("start the console with --camera-dir DIR", 30);
    t.keys(&["S"]);
    t.wait_for("no strike camera: start the console with --camera-dir", 30);
    t.keys(&["1"]);
    t.keys(&["A"]);
    t.wait_for("ARMED", 30);
    // The board goes away: the console says so.
    let _ = emu.kill();
    let _ = emu.wait();
    let s = t.wait_for("LINK LOST", 30);
    // Said as news about the link, not as a refused command.
    assert!(
        s.contains("link lost") && !s.contains("refused: link"),
        "{s}"
    );
    // It still quits, asking first if it thinks the rig may be armed.
    t.keys(&["q"]);
    let s = t.wait_for_screen(
        |s| s.contains("Disarm and quit?") || s.contains("console closed"),
        30,
    );
    if s.contains("Disarm and quit?") {
        t.keys(&["y"]);
    }
    t.wait_for("console closed", 30);
    t.wait_for("exit=", 30);
}

/// A strike from the console on a serial rig: `emulate --pty --camera-dir`
/// as the board and its camera, the console given the same folder
/// (`tui --camera-dir`). The strike runs on the live camera's frames; the
/// rig cannot see the landing, so the pane asks for it: a letter and an
/// out-of-range distance are refused with the prompt kept, a good one is
/// accepted and scores the strike, which the history and the learned
/// correction show.
#[test]
#[ignore = "waits for the observation-contract issue (a swing that outlives a host stall): \
            a stall of the host's or the board's thread past the link's 40 ms loss timeout \
            aborts the strike before the prompt; it did in 1 of 3 suite runs with both cores busy"]
fn a_console_strike_on_a_serial_rig_asks_for_the_landing() {
    let dir = tempfile::tempdir().unwrap();
    let profile = dir.path().join("rig.toml");
    std::fs::write(&profile, ballstriker::profile::EMBEDDED_DEFAULT).unwrap();
    let camera = dir.path().join("camera");
    std::fs::create_dir(&camera).unwrap();
    let exe = env!("CARGO_BIN_EXE_ballstriker");
    let (mut emu, pty) = emulator_on_a_pty(
        &["--seed", "11"],
        &[
            "--watchdog-ms".as_ref(),
            "1000".as_ref(),
            "--camera-dir".as_ref(),
            camera.as_os_str(),
        ],
    );
    let t = Tmux::start(dir.path(), 200, 50);
    t.wait_for("e2e$", 30);
    t.text(&format!(
        "BALLSTRIKER_LOGS={} {exe} --profile {} --rig serial:{pty} tui --camera-dir {}; echo exit=$?",
        dir.path().join("logs").display(),
        profile.display(),
        camera.display()
    ));
    t.keys(&["Enter"]);
    t.wait_for("1 Encoders", 60);
    t.wait_for_screen(|s| s.contains(" link tx ") && s.contains(" rtt "), 30);
    t.keys(&["5"]);
    t.wait_for("live folder", 30);
    // Two cameras are for the simulated rig.
    t.keys(&["c"]);
    t.wait_for("two cameras are for the simulated rig", 30);
    // One strike, no retry: an abort fails the test, with the screen.
    t.keys(&["S"]);
    let s = t.wait_for_screen(|s| s.contains("Strike?") || s.contains("strike #"), 30);
    if s.contains("Strike?") {
        t.keys(&["y"]);
    }
    // An abort shows as the message "strike aborted" (which the next
    // message replaces) and in the pane's state line ("#1  aborted").
    let s = t.wait_for_screen(
        |s| {
            s.contains("measured landing (m):")
                || s.contains("strike aborted")
                || s.lines()
                    .any(|l| l.contains("#1 ") && l.contains(" aborted"))
        },
        90,
    );
    assert!(
        s.contains("measured landing (m):"),
        "the strike did not reach the landing prompt:\n{s}"
    );
    let s = t.screen();
    assert!(s.contains("Esc skips"), "{s}");
    assert!(s.contains("landing?"), "{s}");
    // A letter does not go in; an out-of-range distance is refused, the prompt stays.
    t.text("x");
    t.wait_for("the landing takes digits and '.'", 30);
    t.text("250");
    t.keys(&["Enter"]);
    let s = t.wait_for("must be a distance in [0, 100] m, got 250", 30);
    assert!(s.contains("measured landing (m): 250"), "{s}");
    t.keys(&["BSpace", "BSpace", "BSpace"]);
    t.text("2.05");
    t.keys(&["Enter"]);
    let s = t.wait_for("landed 2.050 m", 30);
    assert!(
        !s.contains("measured landing (m):"),
        "the prompt closed: {s}"
    );
    // The strike's record, the history and the learned correction.
    assert!(s.contains("landed 2.05 m"), "{s}");
    // Learned from: the range correction moved off zero.
    assert!(
        s.lines().any(|l| l.contains("learned")
            && l.contains("range +")
            && !l.contains("range +0.0 cm")),
        "{s}"
    );
    assert!(
        s.lines()
            .any(|l| l.contains("hit") && l.contains("2.05") && l.contains("+5.0 cm")),
        "{s}"
    );
    t.keys(&["q"]);
    let s = t.wait_for_screen(
        |s| s.contains("Disarm and quit?") || s.contains("console closed"),
        30,
    );
    if s.contains("Disarm and quit?") {
        t.keys(&["y"]);
    }
    t.wait_for("exit=0", 30);
    let _ = emu.kill();
    let _ = emu.wait();
}

/// Issue #27, item 1 in a real terminal: a step from Encoders shows its
/// figures (those of `step --json`, computed by the same function: the
/// TestBackend test compares them) while the watch runs, then complete.
#[test]
fn a_step_on_encoders_shows_its_figures_in_tmux() {
    let dir = tempfile::tempdir().unwrap();
    let profile = dir.path().join("rig.toml");
    std::fs::write(&profile, ballstriker::profile::EMBEDDED_DEFAULT).unwrap();
    let t = Tmux::start(dir.path(), 200, 60);
    t.wait_for("e2e$", 30);
    let exe = env!("CARGO_BIN_EXE_ballstriker");
    t.text(&format!(
        "{exe} --profile {} tui --no-camera",
        profile.display()
    ));
    t.keys(&["Enter"]);
    t.wait_for("1 Encoders", 60);
    t.keys(&["A"]);
    t.wait_for("ARMED", 30);
    // 0.1 → 0.2 → 0.5 rad steps, then t.
    t.keys(&[">", ">"]);
    t.wait_for("step 0.5 rad", 30);
    t.keys(&["t"]);
    let s = t.wait_for("(±2 mrad)", 30);
    assert!(s.contains("step pan") && s.contains("MODEL kp"), "{s}");
    // The whole 3 s watched: the figures stop saying "live".
    let s = t.wait_for_screen(|s| s.contains("(±2 mrad)") && !s.contains("live, "), 60);
    assert!(s.contains("overshoot "), "{s}");
    t.keys(&["q"]);
}

/// Issue #26, item 3's done-when, in a real terminal: a pan friction sweep
/// on pane 3 (`A`, `r`, the default plan; the pan spins freely through
/// many turns), then straight away a strike on pane 5 strikes (no
/// `position limit on pan`). About two minutes of wall time (the sweep at
/// wall-clock pace), so it is run by hand:
/// `cargo nextest run --cargo-profile test --run-ignored only -E 'test(/a_pan_sweep_then_a_strike/)'`.
#[test]
#[ignore = "about two minutes of wall time (a whole pan sweep at wall-clock pace): run by hand"]
fn a_pan_sweep_then_a_strike_strikes_in_tmux() {
    let dir = tempfile::tempdir().unwrap();
    let profile = dir.path().join("rig.toml");
    std::fs::write(&profile, ballstriker::profile::EMBEDDED_DEFAULT).unwrap();
    let t = Tmux::start(dir.path(), 120, 40);
    t.wait_for("e2e$", 30);
    let exe = env!("CARGO_BIN_EXE_ballstriker");
    t.text(&format!(
        "{exe} --profile {} tui --no-camera",
        profile.display()
    ));
    t.keys(&["Enter"]);
    t.wait_for("1 Encoders", 60);
    t.keys(&["3"]);
    t.wait_for("lowest |V|", 30);
    t.keys(&["A"]);
    t.wait_for("ARMED", 30);
    t.keys(&["r"]);
    t.wait_for("running", 30);
    let s = t.wait_for("done 100 %", 300);
    assert!(s.contains("R²"), "{s}");
    // Straight away: a strike.
    t.keys(&["5"]);
    t.wait_for("launch test", 30);
    t.keys(&["S"]);
    t.wait_for("Strike?", 30);
    t.keys(&["y"]);
    let s = t.wait_for_screen(
        |s| s.contains("strike: landed") || s.contains("TRIP") || s.contains("no strike"),
        120,
    );
    assert!(!s.contains("TRIP") && !s.contains("position limit"), "{s}");
    assert!(
        s.lines().any(|l| l.contains("1 ") && l.contains(" hit ")),
        "the strike did not strike:\n{s}"
    );
    t.keys(&["q"]);
    t.wait_for("Disarm and quit?", 30);
    t.keys(&["y"]);
    t.wait_for("console closed", 30);
}
