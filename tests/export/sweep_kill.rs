//! A running friction sweep killed with SIGKILL leaves a run log whose CSV
//! reads back without error (rows are appended and flushed as they come).
use ballstriker::export::runlog::RunData;
use std::time::{Duration, Instant};

#[test]
fn killed_sweep_leaves_a_readable_csv() {
    let logs = tempfile::tempdir().unwrap();
    let bin = assert_cmd::cargo::cargo_bin("ballstriker");
    let mut child = std::process::Command::new(bin)
        .env("BALLSTRIKER_LOGS", logs.path())
        .args([
            "--realtime",
            "ident",
            "friction",
            "--axis",
            "pan",
            "--voltages",
            "3,4,5,6",
        ])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // Wait for the run folder and at least two recorded points, then kill.
    let deadline = Instant::now() + Duration::from_secs(60);
    let dir = loop {
        assert!(Instant::now() < deadline, "no points recorded in time");
        std::thread::sleep(Duration::from_millis(200));
        let Some(entry) = std::fs::read_dir(logs.path()).unwrap().flatten().next() else {
            continue;
        };
        let csv = std::fs::read_to_string(entry.path().join("data.csv")).unwrap_or_default();
        if csv.lines().count() >= 3 {
            break entry.path();
        }
    };
    child.kill().unwrap(); // SIGKILL on Unix
    child.wait().unwrap();
    let data = RunData::load(&dir).expect("the CSV of a killed run reads back");
    assert!(data.rows() >= 2);
    let v = data.column("velocity_rad_s").unwrap();
    assert!(v.iter().all(|x| x.is_finite()));
    let manifest = std::fs::read_to_string(dir.join("manifest.json")).unwrap();
    let m: serde_json::Value = serde_json::from_str(&manifest).expect("the manifest is whole JSON");
    assert_eq!(m["status"], "running", "killed before it could finish");
}

/// A tilt sweep killed in its break-away ramps has no points yet, but its raw
/// telemetry, flushed as it comes, shows what the rig did up to the kill,
/// and `export --plot telemetry` draws it.
#[test]
fn killed_tilt_sweep_keeps_its_raw_telemetry() {
    use ballstriker::export::telemetry::TELEMETRY_FILE;
    let logs = tempfile::tempdir().unwrap();
    let bin = assert_cmd::cargo::cargo_bin("ballstriker");
    let mut child = std::process::Command::new(&bin)
        .env("BALLSTRIKER_LOGS", logs.path())
        .args(["--realtime", "ident", "friction", "--axis", "tilt"])
        .args(["--pan-friction", "profile"])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let started = Instant::now();
    let dir = loop {
        assert!(started.elapsed() < Duration::from_secs(60), "no run folder");
        std::thread::sleep(Duration::from_millis(100));
        if let Some(entry) = std::fs::read_dir(logs.path()).unwrap().flatten().next() {
            break entry.path();
        }
    };
    // Killed 6 s in, as in the issue: still ramping to find the break-away.
    std::thread::sleep(Duration::from_secs(6).saturating_sub(started.elapsed()));
    child.kill().unwrap(); // SIGKILL on Unix
    child.wait().unwrap();
    let data = RunData::load(&dir).expect("the points' CSV reads back");
    let m = &data.manifest;
    assert_eq!(m.status.label(), "running", "killed before it could finish");
    let tel = &m.extra["telemetry"][0];
    assert_eq!(tel["file"], TELEMETRY_FILE);
    let rate_hz = tel["rate_hz"].as_f64().unwrap();
    assert_eq!(rate_hz, 100.0, "{tel}");
    let raw = RunData::load_file(&dir, TELEMETRY_FILE).expect("the raw telemetry reads back");
    let t = raw.column("t_s").unwrap();
    // From the first period, one row per 10 ms of rig time, up to the kill.
    assert!(t[0] < 0.02, "from the start: {}", t[0]);
    assert!(
        raw.rows() as f64 >= 3.0 * rate_hz,
        "{} rows for a run killed at 6 s",
        raw.rows()
    );
    // (A wall-clock loop skips the periods it overran: gaps, never repeats.)
    assert!(
        t.windows(2).all(|w| w[1] - w[0] > 0.0099),
        "one row per 10 ms"
    );
    let v = raw.column("tilt_voltage_v").unwrap();
    assert!(v.iter().any(|x| x.abs() > 0.1), "the ramps are in it");
    let tilt = raw.column("tilt_rad").unwrap();
    assert!(tilt.iter().all(|x| x.is_finite()));
    // And it plots.
    let png = dir.join("raw.png");
    let out = std::process::Command::new(&bin)
        .args([
            "export",
            "--log",
            dir.to_str().unwrap(),
            "--plot",
            "telemetry",
        ])
        .args(["--out", png.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(&std::fs::read(&png).unwrap()[1..4], b"PNG");
}

/// A wall-clock step killed partway (once it has logged rows) into a 5 s run has its run folder from
/// the start (the manifest's start is the real start), the step's rows and
/// the raw telemetry streamed up to the kill, and the telemetry plots.
#[test]
fn killed_step_keeps_its_rows_and_telemetry() {
    use ballstriker::export::telemetry::TELEMETRY_FILE;
    let logs = tempfile::tempdir().unwrap();
    let bin = assert_cmd::cargo::cargo_bin("ballstriker");
    let before = ballstriker::export::runlog::now_rfc3339();
    let mut child = std::process::Command::new(&bin)
        .env("BALLSTRIKER_LOGS", logs.path())
        .args([
            "--realtime",
            "step",
            "--axis",
            "tilt",
            "--target-rad",
            "1.0",
        ])
        .args(["--duration-s", "5"])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let started = Instant::now();
    let dir = loop {
        assert!(started.elapsed() < Duration::from_secs(60), "no run folder");
        std::thread::sleep(Duration::from_millis(20));
        if let Some(entry) = std::fs::read_dir(logs.path()).unwrap().flatten().next() {
            break entry.path();
        }
    };
    // Kill once the run has logged a few hundred rows (on a loaded host the
    // child may take a while to start; a fixed delay could kill it before
    // its first row), well before its 5 s end.
    loop {
        assert!(
            started.elapsed() < Duration::from_secs(60),
            "no rows logged"
        );
        std::thread::sleep(Duration::from_millis(50));
        if RunData::load(&dir).is_ok_and(|d| d.rows() > 700) {
            break;
        }
    }
    child.kill().unwrap(); // SIGKILL on Unix
    child.wait().unwrap();
    let killed = ballstriker::export::runlog::now_rfc3339();
    let data = RunData::load(&dir).expect("the step's rows read back");
    let m = &data.manifest;
    assert_eq!(m.status.label(), "running", "killed before it could finish");
    assert!(m.end.is_none());
    // Written when the run began, not when it ended (it never did).
    assert!(m.start >= before && m.start < killed, "{}", m.start);
    assert_eq!(m.extra["telemetry"][0]["file"], TELEMETRY_FILE);
    assert_eq!(m.extra["telemetry"][0]["rate_hz"], 100.0);
    // The tilt holds the pan 0.2 s, then steps: about a second of rows at
    // 1 kHz from the period that took the set point, up to the kill.
    let t = data.column("t_s").unwrap();
    assert!(data.rows() > 300, "{} rows", data.rows());
    assert_eq!(t[0], 0.0);
    assert!(*t.last().unwrap() < 4.9, "{}", t.last().unwrap());
    let reference = data.column("ref_rad").unwrap();
    assert!(reference.iter().all(|&r| (r - 1.0).abs() < 1e-6));
    let pos = data.column("pos_rad").unwrap();
    assert!(
        pos.last().unwrap() - pos[0] > 0.05,
        "the step moved the tilt: {} -> {}",
        pos[0],
        pos.last().unwrap()
    );
    let raw = RunData::load_file(&dir, TELEMETRY_FILE).expect("the raw telemetry reads back");
    let rt = raw.column("t_s").unwrap();
    assert!(rt[0] < 0.02, "from the first period: {}", rt[0]);
    assert!(raw.rows() > 50, "{} rows", raw.rows());
    assert!(
        rt.windows(2).all(|w| w[1] - w[0] > 0.0099),
        "one row per 10 ms"
    );
    let tilt_ref = raw.column("tilt_ref_rad").unwrap();
    assert!(
        tilt_ref.iter().any(|&r| (r - 1.0).abs() < 1e-6),
        "the step is in it"
    );
    // And it plots.
    let png = dir.join("raw.png");
    let out = std::process::Command::new(&bin)
        .args(["export", "--log", dir.to_str().unwrap()])
        .args(["--plot", "telemetry", "--out", png.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(&std::fs::read(&png).unwrap()[1..4], b"PNG");
}
