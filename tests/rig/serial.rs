//! The serial rig end to end over a real pseudo-terminal pair: the emulated
//! board (`ballstriker emulate --pty`, a child process) on the master end,
//! the host (`--rig serial:<path>`) on the slave end, no port mocked.
//! The tests take turns (a lock): each runs wall-clock loops that would
//! disturb the others' timing on a small machine.

use serde_json::Value;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::Mutex;
use std::time::Duration;

static TURN: Mutex<()> = Mutex::new(());

const SEED: &str = "11";

/// The board's watchdog for tests of something else (a plan, an e-stop, a
/// lost ball): this machine is shared, and a stall of the board's or the
/// host's thread past a real board's 20 ms would trip it as a stalled host
/// should, which is not what those tests are about. The watchdog's own
/// tests keep the real 20 ms; a host stall during a strike is the subject of
/// the serial campaign (`sim strike --rig emulator --host-stall-ms`).
const ROOMY_WATCHDOG: [&str; 2] = ["--watchdog-ms", "1000"];

/// One wall-clock rig at a time: each test runs an emulator and a host at
/// 1 kHz in real time, and on a 2-core machine two at once starve each other
/// into watchdog trips (the fake board's tests and corpus cases take the
/// same lock).
pub(super) fn serial_lock() -> std::sync::MutexGuard<'static, ()> {
    crate::support::wall_clock_lock()
}

use crate::support::bin;

struct Emulator {
    child: Child,
    path: String,
    log: PathBuf,
    /// Where its camera writes frames (`--camera-dir`), if it has one.
    camera: Option<PathBuf>,
    _dir: tempfile::TempDir,
}

impl Emulator {
    fn start(extra: &[&str]) -> Emulator {
        Self::start_with(extra, false)
    }

    /// An emulator with the world's camera writing into a fresh folder.
    fn with_camera(extra: &[&str]) -> Emulator {
        Self::start_with(extra, true)
    }

    fn start_with(extra: &[&str], camera: bool) -> Emulator {
        let dir = tempfile::tempdir().unwrap();
        let log = dir.path().join("emulator.jsonl");
        let camera = camera.then(|| {
            let c = dir.path().join("camera");
            std::fs::create_dir(&c).unwrap();
            c
        });
        let camera_args: Vec<&std::ffi::OsStr> = match &camera {
            Some(c) => vec!["--camera-dir".as_ref(), c.as_os_str()],
            None => Vec::new(),
        };
        let mut child = Command::new(bin())
            .args([
                "--seed",
                SEED,
                "--world",
                "perturbed",
                "emulate",
                "--pty",
                "--log",
            ])
            .arg(&log)
            .args(extra)
            .args(camera_args)
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .unwrap();
        let mut line = String::new();
        BufReader::new(child.stdout.take().unwrap())
            .read_line(&mut line)
            .unwrap();
        let path = line.trim().to_string();
        assert!(path.starts_with("/dev/"), "first line {line:?}");
        Emulator {
            child,
            path,
            log,
            camera,
            _dir: dir,
        }
    }

    fn rig(&self) -> String {
        format!("serial:{}", self.path)
    }

    fn events(&self) -> Vec<Value> {
        std::fs::read_to_string(&self.log)
            .unwrap_or_default()
            .lines()
            .filter_map(|l| serde_json::from_str(l).ok())
            .collect()
    }
}

impl Drop for Emulator {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn try_json(logs: &Path, args: &[&str]) -> Result<Value, String> {
    let out = Command::new(bin())
        .env("BALLSTRIKER_LOGS", logs)
        // What a command records or saves beside the rig's own profile
        // stays in the test's folder.
        .env("BALLSTRIKER_RIG_PROFILES", logs.join("rig-profiles"))
        .args(["--seed", SEED, "--world", "perturbed", "--json"])
        .args(args)
        .output()
        .unwrap();
    if !out.status.success() {
        return Err(format!(
            "{args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        ));
    }
    Ok(serde_json::from_slice(&out.stdout).unwrap())
}

fn run_json(logs: &Path, args: &[&str]) -> Value {
    try_json(logs, args).unwrap_or_else(|e| panic!("{e}"))
}

/// Run `args` against a fresh emulator, once. A trip fails the test like
/// any other failure: no retry hides one. The plan tests that use it give
/// the board [`ROOMY_WATCHDOG`]: a stall of the emulator's own board thread
/// (which a real board's firmware never has) starves its loop of the host's
/// heartbeats, and one of 16 ms on a busy machine tripped a real 20 ms
/// watchdog with the host's frames arriving on time.
fn over_emulator(
    logs: &Path,
    emu_args: &[&str],
    args: impl Fn(&str) -> Vec<String>,
) -> (Value, Emulator) {
    let emu = Emulator::start(emu_args);
    let a = args(&emu.rig());
    let a: Vec<&str> = a.iter().map(|s| s.as_str()).collect();
    match try_json(logs, &a) {
        Ok(v) => (v, emu),
        Err(e) => {
            let stalls: Vec<Value> = emu
                .events()
                .into_iter()
                .filter(|e| e["event"] == "stall" || e["event"] == "watchdog")
                .collect();
            panic!("{e}; the emulator's stall and watchdog events: {stalls:?}")
        }
    }
}

const STEP: [&str; 5] = ["step", "--axis", "tilt", "--target-rad", "0.785"];
const STEP_SIM_TIME: [&str; 7] = [
    "--rig",
    "sim",
    "step",
    "--axis",
    "tilt",
    "--target-rad",
    "0.785",
];

/// Every step metric within 5 % (the peak torque 8 %; the steady-state
/// error: or two counts).
fn compare_steps(serial: &Value, sim: &Value) -> Result<(), String> {
    for key in [
        "rise_time_s",
        "settling_time_s",
        "overshoot_pct",
        "peak_torque_nm",
    ] {
        let (a, b) = match (serial[key].as_f64(), sim[key].as_f64()) {
            (Some(a), Some(b)) => (a, b),
            (None, None) => {
                eprintln!("{key}: none on either rig");
                continue;
            }
            (a, b) => return Err(format!("{key}: serial {a:?} vs sim {b:?}")),
        };
        eprintln!("{key}: serial {a} sim {b} ({:.2} %)", 100.0 * rel(a, b));
        // The peak torque is one sample of the step's first milliseconds,
        // which the wall-clock loop meets a little differently each run:
        // over a pty it read 0.688-0.727 N·m against the lockstep 0.727 in
        // five runs (0-5.3 % low), the others within 2 %.
        let bound = if key == "peak_torque_nm" { 0.08 } else { 0.05 };
        if rel(a, b) > bound {
            return Err(format!("{key}: serial {a} vs sim {b}"));
        }
    }
    let (a, b) = (
        serial["steady_state_error_rad"]
            .as_f64()
            .unwrap_or(f64::NAN),
        sim["steady_state_error_rad"].as_f64().unwrap_or(f64::NAN),
    );
    eprintln!("steady_state_error_rad: serial {a} sim {b}");
    // Within 5 %, or within two encoder counts (1.5 mrad each).
    if !(rel(a, b) <= 0.05 || (a - b).abs() < 3.1e-3) {
        return Err(format!("steady-state error: serial {a} vs sim {b}"));
    }
    Ok(())
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-12)
}

#[test]
fn step_over_a_pty_matches_the_simulated_rig() {
    let _one = serial_lock();
    let _turn = TURN.lock().unwrap_or_else(|e| e.into_inner());
    let logs = tempfile::tempdir().unwrap();
    // One run over the pty, against the same rig in simulated time
    // (deterministic for the seed). No retry: the emulator's stalls and the
    // run's trips are printed with a difference.
    let (serial, emu) = over_emulator(logs.path(), &ROOMY_WATCHDOG, |rig| {
        let mut a = vec!["--rig".to_string(), rig.to_string()];
        a.extend(STEP.iter().map(|s| s.to_string()));
        a
    });
    let stalls: Vec<Value> = emu
        .events()
        .into_iter()
        .filter(|e| {
            (e["event"] == "stall" && e["gap_us"].as_u64().unwrap_or(0) >= 10_000)
                || e["event"] == "watchdog"
        })
        .collect();
    drop(emu);
    let lockstep = run_json(logs.path(), &STEP_SIM_TIME);
    if let Err(e) = compare_steps(&serial, &lockstep) {
        panic!(
            "{e} (stalls seen: {stalls:?}; serial trips {})",
            serial["trips"]
        );
    }
    let link = &serial["link"];
    eprintln!("link: {link}");
    assert!(link["round_trips"].as_u64().unwrap() > 5, "{link}");
    assert!(link["crc_errors"].as_u64().unwrap() == 0, "{link}");
    assert_eq!(serial["trips"].as_array().unwrap().len(), 0);
}

#[test]
fn track_and_friction_ident_run_over_a_pty() {
    let _one = serial_lock();
    let _turn = TURN.lock().unwrap_or_else(|e| e.into_inner());
    let logs = tempfile::tempdir().unwrap();
    let (t, emu) = over_emulator(logs.path(), &ROOMY_WATCHDOG, |rig| {
        [
            "--rig",
            rig,
            "track",
            "--amplitude-rad",
            "0.3",
            "--freq-hz",
            "1",
            "--duration-s",
            "2",
        ]
        .map(String::from)
        .to_vec()
    });
    eprintln!("track: {t}");
    assert_eq!(t["trips"].as_array().unwrap().len(), 0, "{t}");
    let rms = t["rms_error_rad"].as_f64().unwrap();
    assert!(rms < 0.05, "tracking RMS {rms}");
    // The clock estimate against the truth: both ends read CLOCK_MONOTONIC.
    let truth = emu
        .events()
        .iter()
        .rev()
        .find_map(|e| e["device_epoch_monotonic_us"].as_f64())
        .unwrap();
    let est = t["link"]["clock_offset_us"].as_f64().unwrap();
    eprintln!(
        "clock offset: estimate {est} µs, truth {truth} µs, error {:.0} µs, 1σ figure {} µs",
        est - truth,
        t["link"]["sync_error_us"]
    );
    assert!(
        (est - truth).abs() < 2000.0,
        "sync error {} µs",
        est - truth
    );
    drop(emu);
    let (f, _emu) = over_emulator(logs.path(), &ROOMY_WATCHDOG, |rig| {
        [
            "--rig",
            rig,
            "ident",
            "friction",
            "--axis",
            "pan",
            "--voltages",
            "3,4,5",
        ]
        .map(String::from)
        .to_vec()
    });
    for dir in ["positive", "negative"] {
        let c = f[dir]["coulomb_nm"].as_f64().unwrap();
        eprintln!(
            "friction {dir}: coulomb {c} N.m, viscous {}",
            f[dir]["viscous_nm_s_per_rad"]
        );
        assert!(c > 0.0 && c < 1.0, "{f}");
    }
}

#[test]
fn lossy_link_step_completes_and_counts_errors() {
    let _one = serial_lock();
    let _turn = TURN.lock().unwrap_or_else(|e| e.into_inner());
    let logs = tempfile::tempdir().unwrap();
    let (v, _emu) = over_emulator(
        logs.path(),
        &[
            ROOMY_WATCHDOG[0],
            ROOMY_WATCHDOG[1],
            "--drop-rate",
            "0.05",
            "--corrupt-rate",
            "0.05",
        ],
        |rig| {
            let mut a = vec!["--rig".to_string(), rig.to_string()];
            a.extend(STEP.iter().map(|s| s.to_string()));
            a
        },
    );
    let link = &v["link"];
    eprintln!("lossy step: {v}");
    assert!(v["rise_time_s"].as_f64().is_some(), "{v}");
    assert!(link["crc_errors"].as_u64().unwrap() > 0, "{link}");
    assert!(link["sequence_gaps"].as_u64().unwrap() > 0, "{link}");
    assert!(link["device_rx_errors"].as_u64().unwrap() > 0, "{link}");
}

#[test]
fn disconnect_zeroes_voltage_within_20_ms_and_the_host_sees_it_within_50_ms() {
    let _one = serial_lock();
    let _turn = TURN.lock().unwrap_or_else(|e| e.into_inner());
    let logs = tempfile::tempdir().unwrap();
    let emu = Emulator::start(&["--disconnect-after-s", "1"]);
    let rig = emu.rig();
    let mut args = vec!["--rig", rig.as_str()];
    args.extend(STEP);
    // The run whose link dropped failed, and says so (exit 1, not 0 with
    // metrics from no data; not 2, "the rig refused").
    let (code, v, stderr) = run_status(logs.path(), &args);
    assert_eq!(code, 1, "{v} {stderr}");
    assert_eq!(v["ok"], false, "{v}");
    let failed = v["failed"].as_str().unwrap_or_default();
    assert!(failed.contains("link lost"), "{v}");
    assert!(!failed.contains("refused"), "{v}");
    std::thread::sleep(Duration::from_millis(100));
    let events = emu.events();
    let wd = events
        .iter()
        .find(|e| e["event"] == "watchdog")
        .unwrap_or_else(|| panic!("no watchdog event in {events:?}"));
    let last_valid = wd["last_valid_us"].as_u64().unwrap();
    let zero = events
        .iter()
        .find(|e| e["event"] == "voltage_zero" && e["t_us"].as_u64().unwrap() >= last_valid)
        .unwrap_or_else(|| panic!("no zero voltage after the last valid frame: {events:?}"));
    let dt_us = zero["t_us"].as_u64().unwrap() - last_valid;
    eprintln!("watchdog: {wd}; voltage zero {dt_us} µs after the last valid frame");
    assert!(
        dt_us <= 20_000,
        "voltage zero {dt_us} µs after the last valid frame"
    );
    let link = &v["link"];
    eprintln!("host link: {link}");
    assert!(link["losses"].as_u64().unwrap() >= 1, "{link}");
    let silent = link["last_loss_silent_s"].as_f64().unwrap();
    assert!(silent <= 0.050, "loss declared after {silent} s");
    assert!(!link["up"].as_bool().unwrap());
}

#[test]
fn ports_and_doctor_answer() {
    let _one = serial_lock();
    let _turn = TURN.lock().unwrap_or_else(|e| e.into_inner());
    let logs = tempfile::tempdir().unwrap();
    let p = run_json(logs.path(), &["ports"]);
    assert!(p["ports"].is_array());
    let d = run_json(logs.path(), &["doctor", "--timing-s", "0.5"]);
    eprintln!("doctor: {d}");
    let checks = d["checks"].as_array().unwrap();
    for name in ["cameras", "opencv", "1 kHz thread", "terminal colours"] {
        assert!(checks.iter().any(|c| c["check"] == name), "{name} missing");
    }
    assert!(checks
        .iter()
        .all(|c| ["pass", "warn", "fail"].contains(&c["status"].as_str().unwrap())));
    // Every /dev/video* node is listed (with its modes where readable); no
    // camera at all is a warning with a fix.
    let cams = d["cameras"].as_array().unwrap();
    let nodes = std::fs::read_dir("/dev")
        .unwrap()
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().starts_with("video"))
        .count();
    assert_eq!(cams.len(), nodes, "{cams:?}");
    let cam_check = checks.iter().find(|c| c["check"] == "cameras").unwrap();
    if nodes == 0 {
        assert_eq!(cam_check["status"], "warn");
        assert!(cam_check["fix"].as_str().unwrap().contains("webcam"));
    }
}

/// Run `args`: the exit status, the JSON report (if one was printed) and stderr.
fn run_status(logs: &Path, args: &[&str]) -> (i32, Value, String) {
    let out = Command::new(bin())
        .env("BALLSTRIKER_LOGS", logs)
        // What a command records or saves beside the rig's own profile
        // stays in the test's folder.
        .env("BALLSTRIKER_RIG_PROFILES", logs.join("rig-profiles"))
        .args(["--seed", SEED, "--world", "perturbed", "--json"])
        .args(args)
        .output()
        .unwrap();
    let v = serde_json::from_slice(&out.stdout).unwrap_or(Value::Null);
    (
        out.status.code().unwrap_or(-1),
        v,
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn strike_over_a_pty_plans_from_the_emulators_camera() {
    let _one = serial_lock();
    let _turn = TURN.lock().unwrap_or_else(|e| e.into_inner());
    let logs = tempfile::tempdir().unwrap();
    {
        let emu = Emulator::with_camera(&ROOMY_WATCHDOG);
        let rig = emu.rig();
        let cam = emu.camera.clone().unwrap();
        let corrections = logs.path().join("corrections.json");
        // The landing is typed on a real rig; the world's own is in the
        // emulator's log, scored below.
        let (status, v, err) = run_status(
            logs.path(),
            &[
                "--rig",
                &rig,
                "strike",
                "--target-m",
                "2.0",
                "--landing-m",
                "2.0",
                "--camera-dir",
                cam.to_str().unwrap(),
                "--corrections",
                corrections.to_str().unwrap(),
                "--reset-corrections",
            ],
        );
        std::thread::sleep(Duration::from_millis(300));
        let events = emu.events();
        let stalls: Vec<&Value> = events
            .iter()
            .filter(|e| e["event"] == "stall" || e["event"] == "watchdog")
            .collect();
        assert_eq!(
            status, 0,
            "strike over serial: {v} {err}; stalls {stalls:?}"
        );
        assert!(v["abort_reason"].is_null(), "{v}");
        let states: Vec<&str> = v["states"]
            .as_array()
            .unwrap()
            .iter()
            .map(|s| s["state"].as_str().unwrap())
            .collect();
        let at = |name: &str| {
            states
                .iter()
                .position(|s| *s == name)
                .unwrap_or_else(|| panic!("no {name} in {states:?}"))
        };
        assert!(
            at("tracking") < at("planned") && at("planned") < at("swinging"),
            "{states:?}"
        );
        assert!(at("swinging") < at("struck") && at("struck") < at("done"));
        // The plan was made from the emulator's frames: the launch speed
        // the track fit against the world's.
        let frames_written = events
            .iter()
            .filter(|e| e["event"] == "camera_frame")
            .count();
        let handed = v["camera_frames"].as_u64().unwrap();
        assert!(handed >= 6 && handed as usize <= frames_written, "{v}");
        assert!(v["detections"].as_u64().unwrap() >= 6, "{v}");
        let launched = events
            .iter()
            .find(|e| e["event"] == "ball_launched")
            .expect("the world's launch in the emulator's log");
        let v0_true = launched["speed_mps"].as_f64().unwrap()
            * launched["tilt_from_vertical_rad"].as_f64().unwrap().cos();
        let v0_est = v["v0_est_mps"].as_f64().unwrap();
        eprintln!("launch speed: estimate {v0_est:.3} m/s, world {v0_true:.3} m/s");
        assert!(
            (v0_est - v0_true).abs() < 0.03 * v0_true,
            "{v0_est} vs {v0_true}"
        );
        // The predicted contact (device time) against the world's.
        let struck = events
            .iter()
            .find(|e| e["event"] == "ball_struck")
            .unwrap_or_else(|| panic!("the world's ball was not struck: {v}"));
        let predicted = v["predicted_strike_time_s"].as_f64().unwrap();
        let contact = struck["t_s"].as_f64().unwrap();
        let landed = events
            .iter()
            .find(|e| e["event"] == "ball_landed")
            .expect("the world's landing in the emulator's log");
        let landing_error = landed["distance_m"].as_f64().unwrap() - 2.0;
        eprintln!(
            "contact: predicted {predicted:.4} s, world {contact:.4} s, error {:.1} ms; \
             landing {:.3} m (error {landing_error:+.3} m); {handed} frames of {frames_written} written",
            (predicted - contact) * 1e3,
            landed["distance_m"]
        );
        // The emulator publishes each frame when it is due; on a loaded
        // machine its render workers fall behind and frames land late,
        // stamped late by the host as a late webcam frame would be. The
        // bound allows the latest of the flight's frames before the plan.
        let planned_us = v["states"]
            .as_array()
            .unwrap()
            .iter()
            .find(|s| s["state"] == "planned")
            .unwrap()["t_s"]
            .as_f64()
            .unwrap()
            * 1e6;
        let launch_us = launched["t_us"].as_f64().unwrap();
        let late_s = events
            .iter()
            .filter(|e| e["event"] == "camera_frame")
            .filter(|e| {
                let capture = e["capture_us"].as_f64().unwrap();
                capture >= launch_us && e["t_us"].as_f64().unwrap() <= planned_us
            })
            .map(|e| (e["t_us"].as_f64().unwrap() - e["due_us"].as_f64().unwrap()) * 1e-6)
            .fold(0.0, f64::max);
        eprintln!(
            "latest flight frame before the plan: {:.1} ms late",
            late_s * 1e3
        );
        assert!(
            (predicted - contact).abs() < 0.015 + late_s,
            "predicted {predicted} vs contact {contact} (frames up to {late_s} s late)"
        );
        assert!(landing_error.abs() < 0.5, "landing error {landing_error} m");
    }
}

#[test]
fn strike_over_a_pty_needs_a_camera_and_names_a_missing_one() {
    let _one = serial_lock();
    let logs = tempfile::tempdir().unwrap();
    // No emulator needed: the options are checked before the port is opened.
    let (status, _, err) = run_status(
        logs.path(),
        &[
            "--rig",
            "serial:/dev/pts/999",
            "strike",
            "--target-m",
            "2.0",
        ],
    );
    assert_eq!(status, 2, "{err}");
    assert!(
        err.contains("--camera-dir") && err.contains("--device"),
        "{err}"
    );
    let (status, _, err) = run_status(
        logs.path(),
        &[
            "--rig",
            "serial:/dev/pts/999",
            "strike",
            "--target-m",
            "2.0",
            "--device",
            "/dev/video97",
        ],
    );
    assert_eq!(status, 2, "{err}");
    assert!(err.contains("/dev/video97"), "{err}");
    let missing = logs.path().join("no-such-folder");
    let (status, _, err) = run_status(
        logs.path(),
        &[
            "--rig",
            "serial:/dev/pts/999",
            "strike",
            "--camera-dir",
            missing.to_str().unwrap(),
        ],
    );
    assert_eq!(status, 2, "{err}");
    assert!(err.contains("no-such-folder"), "{err}");
}

/// One strike in this process over a real pty (the emulator a child
/// process), its camera the live folder `camera_dir`; `estop_in`: press the
/// e-stop once the sequence reaches that state. The record, and the
/// samples from 20 ms after it ended (the Disarm's or the e-stop's way to
/// the board and one loop period) to 0.3 s after.
fn strike_in_process(
    emu: &Emulator,
    camera_dir: &Path,
    estop_in: Option<ballstriker::strike::sequence::StrikeState>,
) -> (
    ballstriker::strike::sequence::StrikeRecord,
    Vec<ballstriker::rig::Sample>,
) {
    use ballstriker::rig::serial::{SerialRig, SerialSpec};
    use ballstriker::rig::{Rig, Telemetry};
    use ballstriker::strike::live_camera::{LiveInput, LiveStrikeCamera};
    use ballstriker::strike::run::StrikeDriver;
    use ballstriker::strike::sequence::{Sequence, SequenceConfig};
    let p = ballstriker::profile::load("profiles/rpi-2006.toml", &[])
        .unwrap()
        .profile;
    let spec: SerialSpec = emu.path.parse().unwrap();
    let mut rig = SerialRig::open(&spec, Duration::from_secs(3)).unwrap();
    rig.load_designs(&p).unwrap();
    let mut cam = LiveStrikeCamera::open(
        &p,
        LiveInput::Folder(camera_dir.to_path_buf()),
        rig.host_clock(),
    )
    .unwrap();
    let cfg = SequenceConfig {
        start_lead_s: rig.command_lead_s(),
        ..SequenceConfig::from_profile(&p)
    };
    let seq = Sequence::new(&p, cfg, 2.0, Default::default()).unwrap();
    let mut d = StrikeDriver::new(seq);
    let mut pressed = false;
    loop {
        if !pressed && estop_in.is_some_and(|s| d.seq.state() == s) {
            rig.estop_switch().unwrap().press();
            pressed = true;
        }
        match d.step(
            &mut rig,
            &mut cam,
            Some(ballstriker::strike::sequence::TypedLanding::range(2.0)),
        ) {
            Ok(true) => break,
            Ok(false) => {}
            Err(_) => break,
        }
    }
    let rec = d.seq.into_record();
    let end_s = rec.states.last().map_or(0.0, |s| s.1);
    let mut after = Vec::new();
    for t in rig.run_for(0.3).unwrap() {
        if let Telemetry::Samples(s) = t {
            after.extend(s.into_iter().filter(|s| s.t_s >= end_s + 0.020));
        }
    }
    (rec, after)
}

/// `run` once on a fresh emulator with a camera (no retry: a trip fails the
/// test that did not expect one).
fn in_process(
    run: impl Fn(
        &Emulator,
    ) -> (
        ballstriker::strike::sequence::StrikeRecord,
        Vec<ballstriker::rig::Sample>,
    ),
) -> (
    ballstriker::strike::sequence::StrikeRecord,
    Vec<ballstriker::rig::Sample>,
    Emulator,
) {
    let emu = Emulator::with_camera(&ROOMY_WATCHDOG);
    let (rec, after) = run(&emu);
    (rec, after, emu)
}

#[test]
fn a_camera_folder_that_stays_empty_loses_the_ball_at_zero_torque() {
    use ballstriker::strike::sequence::{AbortReason, StrikeState};
    let _one = serial_lock();
    let _turn = TURN.lock().unwrap_or_else(|e| e.into_inner());
    let empty = tempfile::tempdir().unwrap();
    let (rec, after, emu) = in_process(|emu| strike_in_process(emu, empty.path(), None));
    assert_eq!(rec.abort_reason, Some(AbortReason::BallLost), "{rec:?}");
    assert_eq!(rec.aborted_in, Some(StrikeState::Tracking));
    assert_eq!(rec.detections, 0);
    // The emulator's camera did write the launch, elsewhere.
    std::thread::sleep(Duration::from_millis(200));
    assert!(emu.events().iter().any(|e| e["event"] == "ball_launched"));
    assert!(!after.is_empty());
    for s in &after {
        assert!(!s.armed, "{s:?}");
        assert_eq!(s.torque_nm, [0.0, 0.0], "{s:?}");
    }
}

#[test]
fn the_estop_stops_a_swing_over_a_pty() {
    use ballstriker::strike::sequence::{AbortReason, StrikeState};
    let _one = serial_lock();
    let _turn = TURN.lock().unwrap_or_else(|e| e.into_inner());
    let (rec, after, _emu) = in_process(|emu| {
        strike_in_process(
            emu,
            emu.camera.as_deref().unwrap(),
            Some(StrikeState::Swinging),
        )
    });
    assert_eq!(rec.abort_reason, Some(AbortReason::EStop), "{rec:?}");
    assert_eq!(rec.aborted_in, Some(StrikeState::Swinging));
    assert!(rec.plan.is_some());
    assert!(!after.is_empty());
    for s in &after {
        assert!(!s.armed && s.tripped, "{s:?}");
        assert_eq!(s.torque_nm, [0.0, 0.0], "{s:?}");
    }
}

/// `emulate` without `--duration-s` stops on SIGTERM (as a service manager
/// or a terminal's close sends it), rather than running until killed.
#[test]
fn the_emulator_stops_on_sigterm() {
    let mut emu = Emulator::start(&[]);
    let pid = emu.child.id().to_string();
    let ok = Command::new("kill")
        .args(["-TERM", &pid])
        .status()
        .unwrap()
        .success();
    assert!(ok, "kill -TERM {pid}");
    let started = std::time::Instant::now();
    loop {
        if emu.child.try_wait().unwrap().is_some() {
            break;
        }
        assert!(
            started.elapsed() < std::time::Duration::from_secs(10),
            "the emulator still runs 10 s after SIGTERM"
        );
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
}

/// A host that connects and leaves: the emulator keeps its pty's slave open
/// for the next host and goes on sending telemetry, which fills the pty;
/// its writer must drop it rather than block, or SIGTERM never ends the run.
#[test]
fn the_emulator_stops_on_sigterm_after_its_host_has_gone() {
    use ballstriker::rig::serial::{SerialRig, SerialSpec};
    use ballstriker::rig::Rig;
    let _one = serial_lock();
    let _turn = TURN.lock().unwrap_or_else(|e| e.into_inner());
    let mut emu = Emulator::start(&[]);
    let spec: SerialSpec = emu.path.parse().unwrap();
    let mut rig = SerialRig::open(&spec, Duration::from_secs(10)).unwrap();
    let _ = rig.run_for(0.2).unwrap();
    drop(rig);
    // Long enough for the telemetry to fill the pty's buffer.
    std::thread::sleep(Duration::from_secs(3));
    let pid = emu.child.id().to_string();
    assert!(Command::new("kill")
        .args(["-TERM", &pid])
        .status()
        .unwrap()
        .success());
    let started = std::time::Instant::now();
    while emu.child.try_wait().unwrap().is_none() {
        assert!(
            started.elapsed() < Duration::from_secs(10),
            "the emulator still runs 10 s after SIGTERM, its host gone"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// The emulator cuts the link for 0.5 s: the host reports the loss, then the
/// link's return, and the rig, disarmed by the board's watchdog, stays
/// disarmed (its fault latched) until it is re-armed.
#[test]
fn after_a_cut_the_link_returns_and_the_rig_stays_disarmed_until_re_armed() {
    use ballstriker::rig::serial::{SerialRig, SerialSpec};
    use ballstriker::rig::{Command, LinkEvent, Rig, Telemetry};
    let _one = serial_lock();
    let _turn = TURN.lock().unwrap_or_else(|e| e.into_inner());
    let emu = Emulator::start(&["--disconnect-after-s", "1", "--disconnect-for-s", "0.5"]);
    let spec: SerialSpec = emu.path.parse().unwrap();
    let mut rig = SerialRig::open(&spec, Duration::from_secs(10)).unwrap();
    rig.send(Command::Arm).unwrap();
    let (mut lost, mut restored) = (None, None);
    let mut armed_before_cut = false;
    let mut after_return = Vec::new();
    let started = std::time::Instant::now();
    while started.elapsed() < Duration::from_secs(10) {
        for t in rig.run_for(0.05).unwrap() {
            match t {
                Telemetry::Link(LinkEvent::Lost { silent_s, .. }) => lost = Some(silent_s),
                Telemetry::Link(LinkEvent::Restored { down_s }) => restored = Some(down_s),
                Telemetry::Samples(s) if lost.is_none() => {
                    armed_before_cut |= s.iter().any(|x| x.armed)
                }
                Telemetry::Samples(s) if restored.is_some() => after_return.extend(s),
                _ => {}
            }
        }
        if after_return.len() > 200 {
            break;
        }
    }
    assert!(armed_before_cut, "the rig never armed before the cut");
    let silent = lost.expect("no link loss reported");
    assert!(silent <= 0.050, "loss declared after {silent} s");
    let down = restored.expect("the link never came back");
    assert!((0.3..3.0).contains(&down), "down for {down} s");
    assert!(
        after_return.len() > 200,
        "{} samples after the return",
        after_return.len()
    );
    // The host disarms the rig when the link returns (one round trip for
    // that to reach the board); from then on, disarmed and no torque.
    let back_s = after_return[0].t_s;
    let bad: Vec<_> = after_return
        .iter()
        .filter(|s| s.t_s > back_s + 0.1 && (s.armed || s.torque_nm != [0.0, 0.0]))
        .map(|s| (s.t_s, s.armed, s.tripped, s.torque_nm))
        .collect();
    assert!(
        bad.is_empty(),
        "armed or torque after the return without a re-arm ({} of {}): {:?}",
        bad.len(),
        after_return.len(),
        &bad[..bad.len().min(5)]
    );
    // An explicit re-arm clears the latched fault and arms again.
    rig.send(Command::Rearm).unwrap();
    rig.send(Command::Arm).unwrap();
    let mut armed_again = false;
    let t0 = std::time::Instant::now();
    while !armed_again && t0.elapsed() < Duration::from_secs(5) {
        for t in rig.run_for(0.05).unwrap() {
            if let Telemetry::Samples(s) = t {
                armed_again |= s.iter().any(|x| x.armed && !x.tripped);
            }
        }
    }
    assert!(armed_again, "not armed after Rearm + Arm");
}

/// `sim strike --rig emulator`: the Monte-Carlo over the serial path. It
/// starts its own emulator on a pty with a camera folder, strikes through
/// it carrying the feedback, types each landing from the emulator's log
/// (plus the tape's error) and scores every strike from that log.
#[test]
fn sim_strike_over_the_emulator_scores_each_strike_from_its_log() {
    let logs = tempfile::tempdir().unwrap();
    let out = std::process::Command::new(bin())
        .current_dir(logs.path())
        .args([
            "--json",
            "--rig",
            "emulator",
            "--seed",
            "2",
            // The world's effects as set reach the emulator's world.
            "--world-set",
            "launcher.fire_delay_s=0.011",
            "sim",
            "strike",
            "--launches",
            "2",
            "--target-m",
            "2.0",
            "--watchdog-ms",
            "1000",
        ])
        .output()
        .unwrap();
    let v: Value = serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|e| panic!("{e}: {}", String::from_utf8_lossy(&out.stderr)));
    assert_eq!(v["rig"], "emulator", "{v}");
    assert_eq!(v["launches"], 2, "{v}");
    let strikes = v["strikes"].as_array().unwrap();
    assert_eq!(strikes.len(), 2);
    // Scored from the emulator's log: its truth beside each record.
    let struck: Vec<&Value> = strikes
        .iter()
        .filter(|s| s["truth"]["struck"] == Value::Bool(true))
        .collect();
    assert!(!struck.is_empty(), "{v}");
    for s in &struck {
        // The landing was typed (the world's, with the tape's error) and
        // the camera saw the contact.
        let typed = s["landing_m"].as_f64().unwrap_or_else(|| panic!("{s}"));
        let world = s["truth"]["landing_distance_m"]
            .as_f64()
            .unwrap_or_else(|| panic!("{s}"));
        assert!((typed - world).abs() < 0.06, "{s}");
        assert!(s["contact"].is_object(), "{s}");
    }
    assert!(v["hits"].as_u64().unwrap() >= 1, "{v}");
    assert_eq!(v["watchdog_trips"], 0, "{v}");
    let dir = logs.path().join(v["log"].as_str().unwrap());
    let events = std::fs::read_to_string(dir.join("emulator-events.jsonl"))
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
    assert!(
        !dir.join("camera").exists(),
        "the emulator's frames are removed"
    );
    // One camera takes each frame once: the second launch's watch (which
    // starts a little before its launch) never publishes again a frame the
    // first one did, with its own stamp.
    let mut published = std::collections::BTreeMap::new();
    let (mut booted, mut with_ball) = (None, 0);
    for line in events.lines() {
        let Ok(e) = serde_json::from_str::<Value>(line) else {
            continue;
        };
        if e["event"] == "camera_frame" {
            *published.entry(e["index"].as_u64().unwrap()).or_insert(0) += 1;
            // The scorer's view of the ball in each frame it is out of
            // the tube in.
            if e["ball_m"].as_array().is_some_and(|b| b.len() == 3) {
                with_ball += 1;
            }
        }
        if e["event"] == "boot" {
            booted = Some(e);
        }
    }
    assert!(with_ball > 40, "{with_ball} frames with the ball's truth");
    let boot = booted.expect("the emulator logs its boot");
    assert_eq!(
        boot["world_effects"]["launcher.fire_delay_s"], 0.011,
        "{boot}"
    );
    assert!(published.len() > 40, "{} frames", published.len());
    let twice: Vec<_> = published.iter().filter(|(_, n)| **n > 1).collect();
    assert!(
        twice.is_empty(),
        "frames published more than once: {twice:?}"
    );
}

/// `--host-stall-whole`: the whole host process stopped for 150 ms once
/// in each strike (the link silent too), against the board's real 20 ms
/// watchdog. A stall the strike saw hit before its swing was committed
/// trips the board and aborts the strike with that reason; one after the
/// commit never trips it (the board runs the swing and its way home).
#[test]
fn a_whole_host_stall_trips_the_board_before_the_commit_and_not_after() {
    let _one = serial_lock();
    let _turn = TURN.lock().unwrap_or_else(|e| e.into_inner());
    let logs = tempfile::tempdir().unwrap();
    let out = std::process::Command::new(bin())
        .current_dir(logs.path())
        .args([
            "--json",
            "--rig",
            "emulator",
            "--seed",
            "1",
            "sim",
            "strike",
            "--launches",
            "4",
            "--target-m",
            "2.0",
            "--host-stall-ms",
            "150",
            "--host-stall-whole",
        ])
        .output()
        .unwrap();
    let v: Value = serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|e| panic!("{e}: {}", String::from_utf8_lossy(&out.stderr)));
    let stalls = v["host_stalls"].as_array().unwrap();
    assert_eq!(stalls.len(), 4, "{v}");
    let mut seen = 0;
    for h in stalls {
        // The strike saw it on the rig's clock, unless it ended in it.
        if let Some(g) = h["seen_by_strike_ms"].as_f64() {
            // A difference of rig times in 10 ms batches: 100 ms can read
            // 99.999… in floating point.
            assert!(g >= 99.0, "{h}");
            seen += 1;
        }
        let outcome = h["outcome"].as_str().unwrap();
        if h["after_commit"] == Value::Bool(true) {
            assert_eq!(h["watchdog_tripped"], false, "{h}");
            assert!(!outcome.starts_with("aborted"), "{h}");
        } else if h["watchdog_tripped"] == Value::Bool(true) {
            assert_eq!(outcome, "aborted: trip: watchdog", "{h}");
        }
    }
    assert!(seen >= 2, "{v}");
    assert!(
        stalls
            .iter()
            .any(|h| h["after_commit"] == Value::Bool(false) && h["watchdog_tripped"] == true),
        "no stall before a commit tripped the board: {stalls:?}"
    );
}

/// A serial strike with no `--landing-m`: nobody measured the landing, so
/// the strike does not wait for one; the report says what the camera saw
/// (struck, or a swing it could not judge) and that the landing was not
/// measured, with exit 0 — not "missed" and exit 1 after a 5 s wait.
#[test]
fn a_serial_strike_without_a_landing_says_the_landing_was_not_measured() {
    let _one = serial_lock();
    let _turn = TURN.lock().unwrap_or_else(|e| e.into_inner());
    let logs = tempfile::tempdir().unwrap();
    let emu = Emulator::with_camera(&ROOMY_WATCHDOG);
    let cam = emu.camera.clone().unwrap();
    let corrections = logs.path().join("corrections.json");
    let (status, v, err) = run_status(
        logs.path(),
        &[
            "--rig",
            &emu.rig(),
            "strike",
            "--target-m",
            "2.0",
            "--camera-dir",
            cam.to_str().unwrap(),
            "--corrections",
            corrections.to_str().unwrap(),
            "--reset-corrections",
        ],
    );
    assert!(v["abort_reason"].is_null(), "{v} {err}");
    let outcome = v["outcome"].as_str().unwrap_or("");
    assert!(
        outcome == "struck_unmeasured" || outcome == "swung_unmeasured",
        "{v}"
    );
    assert_eq!(status, 0, "{v} {err}");
    assert!(v["landing_m"].is_null(), "{v}");
    // No wait for a landing that cannot come: from the strike's end of
    // contact to done within the return's own timeout.
    let t = |name: &str| {
        v["states"]
            .as_array()
            .unwrap()
            .iter()
            .find(|s| s["state"] == name)
            .and_then(|s| s["t_s"].as_f64())
            .unwrap_or_else(|| panic!("no {name} in {v}"))
    };
    assert!(t("done") - t("struck") < 2.5, "{v}");
}

/// A FIFO named like a frame appearing in a serial strike's camera folder:
/// the camera thread does not block on it, the strike stops at zero
/// torque naming it (bad input, exit 2) and the process exits.
#[test]
fn a_fifo_in_a_serial_strikes_camera_folder_stops_it_naming_the_fifo() {
    use std::io::Read;
    let _one = serial_lock();
    let _turn = TURN.lock().unwrap_or_else(|e| e.into_inner());
    let logs = tempfile::tempdir().unwrap();
    let emu = Emulator::with_camera(&ROOMY_WATCHDOG);
    let cam = emu.camera.clone().unwrap();
    let corrections = logs.path().join("corrections.json");
    let mut child = Command::new(bin())
        .env("BALLSTRIKER_LOGS", logs.path())
        .args(["--seed", SEED, "--world", "perturbed", "--rig", &emu.rig()])
        .args(["strike", "--target-m", "2.0", "--camera-dir"])
        .arg(&cam)
        .arg("--corrections")
        .arg(&corrections)
        .arg("--reset-corrections")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // The run folder is made once the camera and the rig are open.
    let t0 = std::time::Instant::now();
    while !std::fs::read_dir(logs.path())
        .map(|d| d.flatten().any(|e| e.path().join("manifest.json").exists()))
        .unwrap_or(false)
    {
        assert!(t0.elapsed() < Duration::from_secs(20), "no run folder");
        std::thread::sleep(Duration::from_millis(10));
    }
    let fifo = cam.join("g0000000001.ppm");
    let c = std::ffi::CString::new(fifo.to_str().unwrap()).unwrap();
    // SAFETY: mkfifo reads a NUL-terminated path.
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o644) }, 0);
    let t1 = std::time::Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if t1.elapsed() > Duration::from_secs(15) {
            let _ = child.kill();
            panic!("the strike did not exit within 15 s of the FIFO");
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let mut err = String::new();
    child
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut err)
        .unwrap();
    assert_eq!(status.code(), Some(2), "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    assert!(
        err.contains("g0000000001.ppm") && err.contains("FIFO"),
        "{err}"
    );
}

/// SIGINT during a serial strike: the strike aborts as interrupted (the
/// rig disarmed), the manifest says `interrupted`, the exit status is 130.
#[test]
fn a_signal_during_a_serial_strike_exits_128_plus_n_and_is_recorded_as_interrupted() {
    let _one = serial_lock();
    let _turn = TURN.lock().unwrap_or_else(|e| e.into_inner());
    let logs = tempfile::tempdir().unwrap();
    let emu = Emulator::with_camera(&ROOMY_WATCHDOG);
    let cam = emu.camera.clone().unwrap();
    let corrections = logs.path().join("corrections.json");
    let mut child = Command::new(bin())
        .env("BALLSTRIKER_LOGS", logs.path())
        .args([
            "--seed",
            SEED,
            "--world",
            "perturbed",
            "--json",
            "--rig",
            &emu.rig(),
        ])
        .args(["strike", "--target-m", "2.0", "--camera-dir"])
        .arg(&cam)
        .arg("--corrections")
        .arg(&corrections)
        .arg("--reset-corrections")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let t0 = std::time::Instant::now();
    let manifest = loop {
        let found = std::fs::read_dir(logs.path()).ok().and_then(|d| {
            d.flatten()
                .map(|e| e.path().join("manifest.json"))
                .find(|m| m.exists())
        });
        if let Some(m) = found {
            break m;
        }
        assert!(t0.elapsed() < Duration::from_secs(20), "no run folder");
        std::thread::sleep(Duration::from_millis(10));
    };
    // SAFETY: kill sends a signal to the child this test started.
    assert_eq!(unsafe { libc::kill(child.id() as i32, libc::SIGINT) }, 0);
    let t1 = std::time::Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if t1.elapsed() > Duration::from_secs(10) {
            let _ = child.kill();
            panic!("no exit within 10 s of SIGINT");
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(status.code(), Some(128 + libc::SIGINT), "{stderr}");
    let m: Value = serde_json::from_str(&std::fs::read_to_string(&manifest).unwrap()).unwrap();
    assert_eq!(m["status"], "interrupted", "{m}");
    assert!(m["reason"].as_str().unwrap_or("").contains("SIGINT"), "{m}");
}

/// The launch calibrations over the serial rig, from what it reports: the
/// launch point from the resting ball's frames in the camera folder, then
/// the latency from launches the board fires (its launch events in device
/// time) and the frames the host stamps. The result is the world's latency
/// within what a loaded machine's late frames can move it (its figures on
/// quiet seeds are in the measurements); the profile's 30 ms is not it.
#[test]
fn calibration_over_a_pty_finds_the_worlds_latency() {
    let _turn = serial_lock();
    let logs = tempfile::tempdir().unwrap();
    let emu = Emulator::with_camera(&[
        ROOMY_WATCHDOG[0],
        ROOMY_WATCHDOG[1],
        "--resting-ball-frames",
        "30",
    ]);
    let rig = emu.rig();
    let cam = emu.camera.clone().unwrap();
    let cam = cam.to_str().unwrap();
    let world = run_json(logs.path(), &["world"]);
    let truth = |key: &str| {
        world["parameters"]
            .as_array()
            .unwrap()
            .iter()
            .find(|p| p["key"] == key)
            .and_then(|p| p["world"].as_f64())
            .unwrap()
    };
    // The checklist over the serial rig: the launch point watched through
    // the given camera; the background, a step done by hand on a real
    // camera, listed with how, not run.
    let all = run_json(
        logs.path(),
        &[
            "--rig",
            &rig,
            "calibrate",
            "all",
            "--only",
            "background,launch-point",
            "--camera-dir",
            cam,
        ],
    );
    let steps = all["steps"].as_array().unwrap();
    assert_eq!(steps[0]["step"], "background", "{all}");
    assert_eq!(steps[0]["outcome"], "by_hand", "{all}");
    assert!(
        steps[0]["reason"]
            .as_str()
            .unwrap()
            .contains("calibrate background"),
        "{all}"
    );
    assert_eq!(steps[1]["outcome"], "ok", "{all}");
    let lp = &steps[1]["result"];
    assert_eq!(lp["detected"], 30, "{lp}");
    // The same reading as the in-process rig's camera gives on this world.
    let sim = run_json(
        logs.path(),
        &["calibrate", "launch-point", "--frames", "30"],
    );
    let (a, b) = (
        lp["camera_center_height_m"].as_f64().unwrap(),
        sim["camera_center_height_m"].as_f64().unwrap(),
    );
    assert!((a - b).abs() < 1e-3, "serial {a} m, in-process {b} m");
    let lat = run_json(
        logs.path(),
        &[
            "--rig",
            &rig,
            "calibrate",
            "latency",
            "--method",
            "launches",
            "--launches",
            "3",
            "--camera-dir",
            cam,
        ],
    );
    assert_eq!(lat["launches"], 3, "{lat}");
    // Launch events measure the camera's latency plus the launcher's
    // delay from firing to the ball's exit.
    let fire_delay_s = world["effects"]
        .as_array()
        .unwrap()
        .iter()
        .find(|e| e["key"] == "launcher.fire_delay_s")
        .and_then(|e| e["world"].as_f64())
        .unwrap();
    let (got, want) = (
        lat["latency_s"].as_f64().unwrap(),
        truth("camera.latency_s") + fire_delay_s,
    );
    let profile = lat["profile_latency_s"].as_f64().unwrap();
    // Nearer the world than the profile is, unless the world's latency and
    // fire delay add up to within the tolerance of the profile's value
    // (seed 1: 30.5 ms against the profile's 30 ms).
    let apart = (profile - want).abs() >= 0.012;
    assert!(
        (got - want).abs() < 0.012 && (!apart || (got - want).abs() < (profile - want).abs()),
        "latency {got} s over serial, the world's {want} s (with the fire delay), the profile's {profile} s"
    );
    // Each launch was fired by the board and tracked by the host.
    for l in lat["observed"].as_array().unwrap() {
        assert!(l["track_points"].as_u64().unwrap() >= 5, "{l}");
    }
    let launched: Vec<f64> = emu
        .events()
        .iter()
        .filter(|e| e["event"] == "ball_launched")
        .filter_map(|e| e["t_s"].as_f64())
        .collect();
    assert_eq!(launched.len(), 3, "the board's launches");
    // The host's launch event is the board's, to the servo period: the
    // board flags the first sample at or after the launch.
    for (l, t) in lat["observed"].as_array().unwrap().iter().zip(&launched) {
        let seen = l["launch_event_s"].as_f64().unwrap();
        assert!(
            (seen - t).abs() < 0.0015,
            "launch at {t} s, the host saw {seen} s"
        );
    }
}

/// The camera latency by the paddle over the link: the emulator's paddle
/// carries a marker its camera draws, the host swings the pan through the
/// view and fits the frames' stamps against the encoders' device time. The
/// launcher's delay is not in it: the world's latency alone is found (seed
/// 11's launcher delay is several ms, which the launch method reads as
/// latency).
#[test]
fn calibration_by_the_paddle_over_a_pty_finds_the_worlds_latency_without_the_launchers_delay() {
    let _turn = serial_lock();
    let logs = tempfile::tempdir().unwrap();
    let emu = Emulator::with_camera(&[ROOMY_WATCHDOG[0], ROOMY_WATCHDOG[1], "--paddle-marker"]);
    let rig = emu.rig();
    let cam = emu.camera.clone().unwrap();
    let world = run_json(logs.path(), &["world"]);
    let want = world["parameters"]
        .as_array()
        .unwrap()
        .iter()
        .find(|p| p["key"] == "camera.latency_s")
        .and_then(|p| p["world"].as_f64())
        .unwrap();
    let fire_delay_s = world["effects"]
        .as_array()
        .unwrap()
        .iter()
        .find(|e| e["key"] == "launcher.fire_delay_s")
        .and_then(|e| e["world"].as_f64())
        .unwrap();
    assert!(
        fire_delay_s > 0.002,
        "a world whose launcher delay would show: {fire_delay_s}"
    );
    let lat = run_json(
        logs.path(),
        &[
            "--rig",
            &rig,
            "calibrate",
            "latency",
            "--sweeps",
            "3",
            "--camera-dir",
            cam.to_str().unwrap(),
        ],
    );
    assert_eq!(lat["method"], "paddle", "{lat}");
    assert_eq!(lat["sweeps"], 3, "{lat}");
    let got = lat["latency_s"].as_f64().unwrap();
    assert!(
        (got - want).abs() < 0.0015,
        "latency {got} s by the paddle over serial, the world's {want} s (its launcher delay {fire_delay_s} s)"
    );
    let ci: Vec<f64> = lat["latency_ci95_s"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert!(ci[0] < got && got < ci[1] && ci[1] - ci[0] < 0.006, "{lat}");
    // No ball was launched: the reference was the encoders.
    assert!(
        !emu.events().iter().any(|e| e["event"] == "ball_launched"),
        "the paddle's calibration launched a ball"
    );
}

/// A calibration on a rig that is not simulated needs its camera.
#[test]
fn calibration_over_serial_needs_a_camera() {
    let logs = tempfile::tempdir().unwrap();
    let (code, _, err) = run_status(
        logs.path(),
        &["--rig", "serial:/dev/null", "calibrate", "latency"],
    );
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("--camera-dir") && err.contains("--device"),
        "{err}"
    );
}

/// The children of process `pid` (from /proc).
fn children_of(pid: u32) -> Vec<u32> {
    std::fs::read_dir("/proc")
        .unwrap()
        .flatten()
        .filter_map(|e| e.file_name().to_str()?.parse::<u32>().ok())
        .filter(|p| {
            std::fs::read_to_string(format!("/proc/{p}/stat"))
                .ok()
                .and_then(|s| {
                    let after = s.rsplit_once(')')?.1.to_string();
                    after.split_whitespace().nth(1)?.parse::<u32>().ok()
                })
                == Some(pid)
        })
        .collect()
}

/// `sim strike --rig emulator` killed outright (SIGKILL, no chance to clean
/// up) takes its emulator with it: no board is left running on a pty.
#[test]
fn a_killed_serial_campaign_takes_its_emulator_with_it() {
    let _turn = serial_lock();
    let logs = tempfile::tempdir().unwrap();
    let mut host = Command::new(bin())
        .env("BALLSTRIKER_LOGS", logs.path())
        .args([
            "--seed",
            SEED,
            "sim",
            "strike",
            "--rig",
            "emulator",
            "--launches",
            "50",
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let deadline = std::time::Instant::now() + Duration::from_secs(20);
    let emulator = loop {
        if let Some(c) = children_of(host.id()).first() {
            break *c;
        }
        assert!(std::time::Instant::now() < deadline, "no emulator started");
        std::thread::sleep(Duration::from_millis(50));
    };
    std::thread::sleep(Duration::from_millis(500));
    host.kill().unwrap();
    host.wait().unwrap();
    let gone = std::time::Instant::now() + Duration::from_secs(10);
    while std::path::Path::new(&format!("/proc/{emulator}")).exists() {
        let zombie = std::fs::read_to_string(format!("/proc/{emulator}/stat"))
            .map(|s| {
                s.rsplit_once(')')
                    .is_some_and(|(_, r)| r.trim_start().starts_with('Z'))
            })
            .unwrap_or(true);
        if zombie {
            break;
        }
        if std::time::Instant::now() > gone {
            let _ = Command::new("kill").arg(emulator.to_string()).status();
            panic!("the emulator {emulator} outlived its host by 10 s");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}
