//! Run logs: the manifest's contents, and a writer killed with SIGKILL
//! mid-run leaving a run that still loads and lists.

use crate::support::export as export_support;

use ballstriker::export::runlog::{read_manifest, DATA_FILE};
use ballstriker::export::{list_runs, RunData, RunLog, RunState, RunStatus};
use serde_json::json;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// Set in the child process: the logs folder to write an endless run into.
const WRITER_ENV: &str = "BALLSTRIKER_TEST_KILLED_WRITER_LOGS";
const WRITER_COLUMNS: &[&str] = &["i", "voltage_v", "torque_nm", "velocity_rad_s", "flagged"];

fn writer_row(i: u64) -> [f64; 5] {
    let v = (i % 2061) as f64 * 0.01 - 10.3;
    [
        i as f64,
        v,
        0.0699225 * v,
        (v * 7.3).sin() * 76.0,
        i.is_multiple_of(7) as u8 as f64,
    ]
}

/// Not a test (so ignored, and never counted as one): the child process of
/// `sigkilled_writer_leaves_a_readable_run`, which runs it by name with the
/// env var set. It writes rows as fast as it can until killed, and stops by
/// itself after a while so a failed parent cannot leave it filling the disk.
#[test]
#[ignore = "the child process of sigkilled_writer_leaves_a_readable_run"]
fn killed_writer_child() {
    let Some(logs) = std::env::var_os(WRITER_ENV) else {
        return;
    };
    let mut run = RunLog::create(
        Path::new(&logs),
        "friction",
        WRITER_COLUMNS,
        export_support::info(json!({})),
    )
    .unwrap();
    let start = Instant::now();
    for i in 0..5_000_000u64 {
        run.row(&writer_row(i)).unwrap();
        if start.elapsed() > Duration::from_secs(60) {
            break;
        }
    }
    // Only reached if nobody killed us.
    std::process::exit(3);
}

use crate::support::KillOnDrop;

fn data_lines(dir: &Path) -> usize {
    std::fs::read(dir.join(DATA_FILE))
        .map(|b| b.iter().filter(|&&c| c == b'\n').count())
        .unwrap_or(0)
}

fn only_run_dir(logs: &Path) -> Option<PathBuf> {
    std::fs::read_dir(logs)
        .ok()?
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .find(|p| p.join("manifest.json").exists())
}

#[test]
fn sigkilled_writer_leaves_a_readable_run() {
    let tmp = tempfile::tempdir().unwrap();
    let logs = tmp.path().join("logs");
    let exe = std::env::current_exe().unwrap();
    let child = Command::new(exe)
        .args([
            "--exact",
            "export::runlog::killed_writer_child",
            "--ignored",
            "--nocapture",
            "--test-threads=1",
        ])
        .env(WRITER_ENV, &logs)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut child = KillOnDrop(child);

    // Let it write a good number of rows, then kill it mid-stream.
    let deadline = Instant::now() + Duration::from_secs(60);
    let dir = loop {
        assert!(Instant::now() < deadline, "the writer never got going");
        assert!(
            child.0.try_wait().unwrap().is_none(),
            "the writer exited early"
        );
        if let Some(dir) = only_run_dir(&logs) {
            if data_lines(&dir) > 20_000 {
                break dir;
            }
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    child.0.kill().unwrap(); // SIGKILL on Unix: no destructor, no final manifest
    let status = child.0.wait().unwrap();
    assert!(!status.success());

    let data = RunData::load(&dir).unwrap();
    assert!(data.rows() >= 20_000, "{} rows", data.rows());
    assert_eq!(data.columns, WRITER_COLUMNS);
    // Every row read back is a complete, correct row, in order.
    let idx = data.column("i").unwrap();
    let torque = data.column("torque_nm").unwrap();
    for (k, (&i, &tq)) in idx.iter().zip(torque).enumerate() {
        assert_eq!(i, k as f64);
        assert_eq!(tq, writer_row(k as u64)[2]);
    }
    // The provisional manifest is still there: the run lists as "running".
    assert_eq!(data.manifest.status, RunState::Running);
    assert_eq!(data.manifest.kind, "friction");
    let runs = list_runs(&logs).unwrap();
    assert_eq!(runs.len(), 1);
    // The writer is gone, so the listing says so (Linux can tell).
    let expect = if Path::new("/proc/self").exists() {
        "interrupted"
    } else {
        "running"
    };
    assert_eq!(runs[0].status, expect);
    assert_eq!(runs[0].rows, data.rows() as u64);

    // A torn last line (a crash inside a write) is skipped with a note.
    use std::io::Write;
    let mut f = std::fs::OpenOptions::new()
        .append(true)
        .open(dir.join(DATA_FILE))
        .unwrap();
    f.write_all(b"123456,1.5,0.1").unwrap();
    drop(f);
    let again = RunData::load(&dir).unwrap();
    assert_eq!(again.rows(), data.rows());
    assert!(
        again.notes.iter().any(|n| n.contains("partial last line")),
        "{:?}",
        again.notes
    );
}

#[test]
fn manifest_records_the_run() {
    let tmp = tempfile::tempdir().unwrap();
    let mut run = RunLog::create(
        tmp.path(),
        "step",
        &["t_s", "pos_rad"],
        export_support::info(json!({"axis": "pan"})),
    )
    .unwrap();
    let name = run.dir().file_name().unwrap().to_string_lossy().to_string();
    // <YYYYMMDD-HHMMSS>-step-<8 hex>
    let parts: Vec<&str> = name.splitn(4, '-').collect();
    assert_eq!(parts.len(), 4, "{name}");
    assert!(
        parts[0].len() == 8 && parts[0].bytes().all(|b| b.is_ascii_digit()),
        "{name}"
    );
    assert!(
        parts[1].len() == 6 && parts[1].bytes().all(|b| b.is_ascii_digit()),
        "{name}"
    );
    assert_eq!(parts[2], "step");
    assert!(
        parts[3].len() == 8 && parts[3].bytes().all(|b| b.is_ascii_hexdigit()),
        "{name}"
    );
    assert_eq!(parts[3], run.id());

    for i in 0..10 {
        run.row(&[i as f64 * 0.01, (i * i) as f64]).unwrap();
    }
    run.set_result(json!({"rise_time_s": 0.12, "overshoot_pct": 4.0}));
    run.set_extra("amplitude_rad", json!(1.0));
    let dir = run
        .finish(RunStatus::Aborted {
            reason: "operator stop".into(),
        })
        .unwrap();

    let text = std::fs::read_to_string(dir.join("manifest.json")).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(v["kind"], "step");
    assert_eq!(v["ballstriker_version"], env!("CARGO_PKG_VERSION"));
    assert_eq!(v["command_line"], json!(["ballstriker", "test"]));
    assert_eq!(v["profile"]["name"], "rpi-2006");
    assert_eq!(v["profile"]["source"], "<embedded>");
    assert_eq!(v["profile"]["sha256"].as_str().unwrap().len(), 64);
    assert!(v["profile"]["text"].as_str().unwrap().contains("[meta]"));
    assert_eq!(v["gains"]["kp_nm_per_rad"], 1.8);
    assert_eq!(v["status"], "aborted");
    assert_eq!(v["reason"], "operator stop");
    assert_eq!(v["columns"], json!(["t_s", "pos_rad"]));
    assert_eq!(v["rows"], 10);
    assert_eq!(v["result"]["rise_time_s"], 0.12);
    assert_eq!(v["extra"]["axis"], "pan");
    assert_eq!(v["extra"]["amplitude_rad"], 1.0);
    let (start, end) = (v["start"].as_str().unwrap(), v["end"].as_str().unwrap());
    for t in [start, end] {
        // RFC 3339 UTC, millisecond precision: 2025-03-01T14:02:11.123Z
        assert_eq!(t.len(), 24, "{t}");
        assert_eq!(
            (&t[4..5], &t[10..11], &t[19..20], &t[23..]),
            ("-", "T", ".", "Z"),
            "{t}"
        );
    }
    assert!(end >= start);
    // The date in the folder name is the start time.
    assert_eq!(&name[..8], start[..10].replace('-', ""));
    // No temp files left behind by the atomic writes.
    let files: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into())
        .collect();
    assert_eq!(files.len(), 2, "{files:?}");
    assert_eq!(
        read_manifest(&dir).unwrap().status.reason(),
        Some("operator stop")
    );
}

#[test]
fn ids_are_unique_within_a_second() {
    let tmp = tempfile::tempdir().unwrap();
    let mut seen = std::collections::HashSet::new();
    for _ in 0..50 {
        let run = RunLog::create(
            tmp.path(),
            "track",
            &["t_s"],
            export_support::info(json!({})),
        )
        .unwrap();
        assert!(seen.insert(run.dir().to_path_buf()));
        run.finish(RunStatus::Completed).unwrap();
    }
    assert_eq!(list_runs(tmp.path()).unwrap().len(), 50);
}

/// `logs list` and `export` through the binary: a manifest left "running"
/// whose pid is alive but another process (this test's, with a start time
/// that is not its own) and one whose pid is dead are both interrupted; the
/// manifests are not rewritten.
#[test]
fn a_running_manifest_with_a_reused_or_dead_pid_is_interrupted() {
    if !Path::new("/proc/self/stat").exists() {
        return; // nothing to tell a writer by
    }
    let tmp = tempfile::tempdir().unwrap();
    let logs = tmp.path().join("logs");
    let (rows, result) = export_support::step_rows(200);
    let done = export_support::record(&logs, "step", export_support::STEP_COLUMNS, &rows, result);
    let text = std::fs::read_to_string(done.join("manifest.json")).unwrap();
    let mut m: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert!(
        m["pid_start_ticks"].is_u64() && m["boot_id"].is_string(),
        "{m}"
    );
    m["status"] = json!("running");
    m.as_object_mut().unwrap().remove("end");
    m.as_object_mut().unwrap().remove("reason");
    let mut child = Command::new("true").spawn().unwrap();
    let dead_pid = child.id();
    child.wait().unwrap();
    let mut dirs = Vec::new();
    for (name, pid, ticks) in [
        ("reused", std::process::id(), 1u64),
        ("dead", dead_pid, m["pid_start_ticks"].as_u64().unwrap()),
    ] {
        let dir = logs.join(name);
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::copy(done.join(DATA_FILE), dir.join(DATA_FILE)).unwrap();
        m["pid"] = json!(pid);
        m["pid_start_ticks"] = json!(ticks);
        std::fs::write(dir.join("manifest.json"), m.to_string()).unwrap();
        dirs.push(dir);
    }
    let bin = assert_cmd::cargo::cargo_bin("ballstriker");
    let out = Command::new(&bin)
        .env("BALLSTRIKER_LOGS", &logs)
        .args(["--json", "logs", "list"])
        .output()
        .unwrap();
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for r in v["runs"].as_array().unwrap() {
        let name = r["dir"].as_str().unwrap();
        let want = if name.ends_with("reused") || name.ends_with("dead") {
            "interrupted"
        } else {
            "completed"
        };
        assert_eq!(r["status"], want, "{r}");
    }
    for dir in &dirs {
        let png = tmp.path().join("p.png");
        let out = Command::new(&bin)
            .args(["--json", "export", "--log", dir.to_str().unwrap()])
            .args(["--out", png.to_str().unwrap()])
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(v["status"], "interrupted", "{v}");
        assert!(v["reason"].as_str().unwrap().contains("killed"), "{v}");
        // Judged so, not rewritten.
        assert_eq!(read_manifest(dir).unwrap().status, RunState::Running);
    }
}

#[test]
fn a_manifest_updated_mid_run_survives_the_process_dying() {
    let tmp = tempfile::tempdir().unwrap();
    let mut run = RunLog::create(
        tmp.path(),
        "vision",
        &["frame", "t_s"],
        export_support::info(json!({"camera": {"device": "/dev/video0", "timestamps": null}})),
    )
    .unwrap();
    let dir = run.dir().to_path_buf();
    assert!(read_manifest(&dir).unwrap().extra["camera"]["timestamps"].is_null());
    run.row(&[0.0, 0.1]).unwrap();
    run.set_extra(
        "camera",
        json!({"device": "/dev/video0", "timestamps": "driver"}),
    );
    // Set but not yet written: the file still has the old value.
    assert!(read_manifest(&dir).unwrap().extra["camera"]["timestamps"].is_null());
    run.update_manifest().unwrap();
    run.row(&[1.0, 0.133]).unwrap();
    // The process dies here: no finish, no drop.
    std::mem::forget(run);
    let m = read_manifest(&dir).unwrap();
    assert_eq!(m.status, RunState::Running);
    assert_eq!(m.end, None);
    assert_eq!(m.extra["camera"]["timestamps"], "driver");
    assert_eq!(m.rows, 1);
    assert_eq!(data_lines(&dir), 1 + 2);
    // Nothing but the two files (the atomic write's temp file is gone).
    assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 2);
}
