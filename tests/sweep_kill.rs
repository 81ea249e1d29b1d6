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
