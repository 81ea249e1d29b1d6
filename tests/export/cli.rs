//! `ballstriker logs list` and `ballstriker export` through the binary, with
//! the logs folder pointed at a temp dir by BALLSTRIKER_LOGS.

use crate::support::export as export_support;

use assert_cmd::Command;
use predicates::prelude::*;
use serde_json::Value;
use std::path::Path;

fn bs(logs: &Path) -> Command {
    let mut c = Command::cargo_bin("ballstriker").unwrap();
    c.env("BALLSTRIKER_LOGS", logs)
        .current_dir(logs.parent().unwrap());
    c
}

fn json_out(c: &mut Command) -> Value {
    let out = c.assert().success().get_output().stdout.clone();
    let text = String::from_utf8(out).unwrap();
    assert_eq!(
        text.trim_end().lines().count(),
        1,
        "exactly one JSON line: {text}"
    );
    serde_json::from_str(&text).unwrap()
}

#[test]
fn logs_list_is_newest_first() {
    let tmp = tempfile::tempdir().unwrap();
    let logs = tmp.path().join("logs");
    let v = json_out(bs(&logs).args(["logs", "list", "--json"]));
    assert_eq!(v["runs"], serde_json::json!([]));
    bs(&logs)
        .args(["logs", "list"])
        .assert()
        .success()
        .stdout(predicate::str::contains("no runs"));

    let (rows, result) = export_support::step_rows(300);
    let first = export_support::record(&logs, "step", export_support::STEP_COLUMNS, &rows, result);
    std::thread::sleep(std::time::Duration::from_millis(20));
    let (f_rows, f_result) = export_support::friction_rows();
    let second = export_support::record(
        &logs,
        "friction",
        export_support::FRICTION_COLUMNS,
        &f_rows,
        f_result,
    );

    let v = json_out(bs(&logs).args(["logs", "list", "--json"]));
    let runs = v["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 2);
    assert_eq!(runs[0]["kind"], "friction");
    assert_eq!(Path::new(runs[0]["dir"].as_str().unwrap()), second);
    assert_eq!(runs[0]["rows"], f_rows.len());
    assert_eq!(runs[0]["status"], "completed");
    assert_eq!(runs[1]["kind"], "step");
    assert_eq!(Path::new(runs[1]["dir"].as_str().unwrap()), first);
    assert_eq!(runs[1]["rows"], 300);
    assert!(runs[0]["start"].as_str().unwrap() > runs[1]["start"].as_str().unwrap());

    let text = bs(&logs)
        .args(["logs", "list"])
        .assert()
        .success()
        .get_output()
        .stdout
        .clone();
    let text = String::from_utf8(text).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert!(
        lines[0].contains("KIND") && lines[0].contains("STATUS"),
        "{text}"
    );
    assert!(
        lines[1].contains("friction") && lines[2].contains("step"),
        "{text}"
    );

    let v = json_out(bs(&logs).args(["logs", "list", "--limit", "1", "--json"]));
    assert_eq!(v["runs"].as_array().unwrap().len(), 1);
    assert_eq!(v["total"], 2);
}

#[test]
fn export_writes_the_plot() {
    let tmp = tempfile::tempdir().unwrap();
    let logs = tmp.path().join("logs");
    let (rows, result) = export_support::step_rows(1500);
    let dir = export_support::record(&logs, "step", export_support::STEP_COLUMNS, &rows, result);
    let out = tmp.path().join("step.png");
    let v = json_out(
        bs(&logs)
            .args(["export", "--log"])
            .arg(&dir)
            .args(["--plot", "step", "--out"])
            .arg(&out)
            .args(["--size", "1200x800", "--json"]),
    );
    assert_eq!(Path::new(v["out"].as_str().unwrap()), out);
    assert_eq!(v["width"], 1200);
    assert_eq!(v["height"], 800);
    assert_eq!(v["kind"], "step");
    assert_eq!(v["points"], 1500);
    let png = std::fs::read(&out).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    assert_eq!(u32::from_be_bytes(png[16..20].try_into().unwrap()), 1200);
    assert_eq!(u32::from_be_bytes(png[20..24].try_into().unwrap()), 800);

    // The folder name alone is looked up in the logs folder; the plot
    // defaults to the run kind's; SVG by extension; default size.
    let name = dir.file_name().unwrap().to_str().unwrap().to_string();
    let svg = tmp.path().join("step.svg");
    bs(&logs)
        .args(["export", "--log", &name, "--out"])
        .arg(&svg)
        .assert()
        .success()
        .stdout(predicate::str::contains("1600x1000").and(predicate::str::contains("step plot")));
    assert!(std::fs::read_to_string(&svg)
        .unwrap()
        .starts_with("<svg width=\"1600\" height=\"1000\""));

    // --kind is the same as --plot KIND (the track plot reads step columns).
    let track = tmp.path().join("track.png");
    let v = json_out(
        bs(&logs)
            .args(["export", "--log", &name, "--kind", "track", "--out"])
            .arg(&track)
            .arg("--json"),
    );
    assert_eq!(v["kind"], "track");
    assert!(track.exists());
}

#[test]
fn export_errors_exit_2_with_one_line() {
    let tmp = tempfile::tempdir().unwrap();
    let logs = tmp.path().join("logs");
    let (rows, result) = export_support::step_rows(100);
    let dir = export_support::record(&logs, "step", export_support::STEP_COLUMNS, &rows, result);
    let out = tmp.path().join("x.png");

    let one_line = |s: &str| s.trim_end().lines().count() == 1;
    let check = |args: Vec<String>, needle: &str| {
        let a = bs(&logs)
            .args(&args)
            .assert()
            .code(2)
            .stdout(predicate::str::is_empty());
        let err = String::from_utf8(a.get_output().stderr.clone()).unwrap();
        assert!(one_line(&err), "{args:?}: {err}");
        assert!(err.starts_with("ballstriker: "), "{err}");
        assert!(
            err.contains(needle),
            "{args:?}: expected '{needle}' in {err}"
        );
        assert!(!err.contains("panicked"), "{err}");
    };
    let d = dir.display().to_string();
    let o = out.display().to_string();
    let s = |v: &[&str]| v.iter().map(|x| x.to_string()).collect::<Vec<_>>();
    check(
        s(&[
            "export",
            "--log",
            "no-such-run",
            "--plot",
            "step",
            "--out",
            &o,
        ]),
        "no-such-run",
    );
    check(
        s(&["export", "--log", &d, "--plot", "bode", "--out", &o]),
        "unknown plot kind 'bode'",
    );
    check(
        s(&["export", "--log", &d, "--plot", "friction", "--out", &o]),
        "needs column",
    );
    check(
        s(&[
            "export", "--log", &d, "--plot", "step", "--out", &o, "--size", "wide",
        ]),
        "bad plot size 'wide'",
    );
    check(
        s(&[
            "export",
            "--log",
            &d,
            "--plot",
            "step",
            "--out",
            "/nonexistent-dir/x.png",
        ]),
        "/nonexistent-dir",
    );
    check(
        s(&[
            "export", "--log", &d, "--plot", "step", "--kind", "track", "--out", &o,
        ]),
        "disagree",
    );
    // A folder that is not a run.
    let plain = tmp.path().join("plain");
    std::fs::create_dir(&plain).unwrap();
    check(
        s(&[
            "export",
            "--log",
            &plain.display().to_string(),
            "--plot",
            "step",
            "--out",
            &o,
        ]),
        "not a run folder",
    );
    // A corrupt CSV names the file and line.
    std::fs::write(
        dir.join("data.csv"),
        "t_s,ref_rad,pos_rad,vel_est_rad_s,torque_nm\n0,0,0,0,0\n1,x,0,0,0\n",
    )
    .unwrap();
    check(
        s(&["export", "--log", &d, "--plot", "step", "--out", &o]),
        "data.csv:3:",
    );
    assert!(!out.exists());
}

/// The run's CSV read by hand (not with the project's reader): header and
/// rows of numbers.
fn csv_by_hand(path: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header: Vec<String> = lines
        .next()
        .unwrap()
        .split(',')
        .map(|s| s.trim().to_string())
        .collect();
    let rows = lines
        .filter(|l| !l.trim().is_empty())
        .map(|l| l.split(',').map(|v| v.trim().parse().unwrap()).collect())
        .collect();
    (header, rows)
}

/// mean, σ (population), RMS, min, max, peak-to-peak, computed plainly.
fn plain_stats(v: &[f64]) -> [f64; 6] {
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let sd = (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt();
    let rms = (v.iter().map(|x| x * x).sum::<f64>() / n).sqrt();
    let min = v.iter().cloned().fold(f64::INFINITY, f64::min);
    let max = v.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    [mean, sd, rms, min, max, max - min]
}

/// Issue #27, item 7: `logs stats` over a window of a step run agrees to
/// 1e-9 with the statistics computed here from the run's CSV, for every
/// column and the tracking error; `export --from-s/--to-s --csv` writes
/// exactly the window's rows (read back with the project's reader) beside
/// the PNG; bad windows are refused with the reason.
#[test]
fn logs_stats_and_windowed_export_agree_with_the_runs_csv() {
    let tmp = tempfile::tempdir().unwrap();
    let logs = tmp.path().join("logs");
    let run = json_out(bs(&logs).args([
        "step",
        "--axis",
        "pan",
        "--target-rad",
        "0.5",
        "--duration-s",
        "1",
        "--json",
    ]));
    let dir = std::path::PathBuf::from(run["log"].as_str().unwrap());
    let (header, rows) = csv_by_hand(&dir.join("data.csv"));
    let (a, b) = (0.1, 0.4);
    let ti = header.iter().position(|h| h == "t_s").unwrap();
    let inside: Vec<&Vec<f64>> = rows.iter().filter(|r| r[ti] >= a && r[ti] <= b).collect();
    assert!(inside.len() > 100 && inside.len() < rows.len());
    let v = json_out(bs(&logs).args([
        "logs",
        "stats",
        "--log",
        dir.to_str().unwrap(),
        "--from-s",
        "0.1",
        "--to-s",
        "0.4",
        "--json",
    ]));
    assert_eq!(v["rows"].as_u64().unwrap() as usize, inside.len());
    let series = v["series"].as_array().unwrap();
    let col = |name: &str| -> Vec<f64> {
        let i = header.iter().position(|h| h == name).unwrap();
        inside.iter().map(|r| r[i]).collect()
    };
    let mut expected: Vec<(String, Vec<f64>)> = header
        .iter()
        .filter(|h| *h != "t_s")
        .map(|h| (h.clone(), col(h)))
        .collect();
    let err: Vec<f64> = col("ref_rad")
        .iter()
        .zip(col("pos_rad"))
        .map(|(r, y)| r - y)
        .collect();
    expected.push(("tracking_error_rad".into(), err));
    assert_eq!(series.len(), expected.len(), "{v}");
    for (name, vals) in &expected {
        let s = series
            .iter()
            .find(|s| s["name"] == name.as_str())
            .unwrap_or_else(|| panic!("{name} missing: {v}"));
        let want = plain_stats(vals);
        for (k, w) in ["mean", "std", "rms", "min", "max", "peak_to_peak"]
            .iter()
            .zip(want)
        {
            let got = s[*k].as_f64().unwrap();
            assert!((got - w).abs() <= 1e-9, "{name}.{k}: {got} vs {w}");
        }
        assert_eq!(s["n"].as_u64().unwrap() as usize, vals.len());
    }
    // The text table names every series.
    bs(&logs)
        .args(["logs", "stats", "--log", dir.to_str().unwrap()])
        .assert()
        .success()
        .stdout(predicate::str::contains("tracking_error_rad"));
    // The windowed export: a PNG and exactly the window's rows as CSV.
    let png = tmp.path().join("w.png");
    let csv = tmp.path().join("w.csv");
    let e = json_out(bs(&logs).args([
        "export",
        "--log",
        dir.to_str().unwrap(),
        "--plot",
        "step",
        "--from-s",
        "0.1",
        "--to-s",
        "0.4",
        "--csv",
        csv.to_str().unwrap(),
        "--out",
        png.to_str().unwrap(),
        "--json",
    ]));
    assert_eq!(e["rows"].as_u64().unwrap() as usize, inside.len());
    assert!(std::fs::metadata(&png).unwrap().len() > 1000);
    let back = ballstriker::export::runlog::read_csv(&csv).unwrap();
    assert_eq!(back.columns, header);
    let got_rows: Vec<Vec<f64>> = (0..back.values[0].len())
        .map(|k| back.values.iter().map(|c| c[k]).collect())
        .collect();
    let want_rows: Vec<Vec<f64>> = inside.iter().map(|r| (*r).clone()).collect();
    assert_eq!(got_rows, want_rows);
    // Never overwritten; bad windows say why.
    bs(&logs)
        .args([
            "export",
            "--log",
            dir.to_str().unwrap(),
            "--plot",
            "step",
            "--csv",
            csv.to_str().unwrap(),
            "--out",
            tmp.path().join("x.png").to_str().unwrap(),
        ])
        .assert()
        .failure()
        .stderr(predicate::str::contains("exists"));
    bs(&logs)
        .args([
            "logs",
            "stats",
            "--log",
            dir.to_str().unwrap(),
            "--from-s",
            "0.5",
            "--to-s",
            "0.2",
        ])
        .assert()
        .failure()
        .stderr(predicate::str::contains("--from-s 0.5 is after --to-s 0.2"));
    bs(&logs)
        .args([
            "logs",
            "stats",
            "--log",
            dir.to_str().unwrap(),
            "--from-s",
            "50",
        ])
        .assert()
        .failure()
        .stderr(predicate::str::contains("no row in the window"));
}

/// `logs stats` on a console session's log: the per-axis tracking errors.
#[test]
fn logs_stats_reads_a_console_session() {
    use ballstriker::export::runlog::{ManifestInfo, RunLog, RunStatus};
    let tmp = tempfile::tempdir().unwrap();
    let logs = tmp.path().join("logs");
    let cols = ballstriker::tui::feeds::runlog::COLUMNS;
    let mut log = RunLog::create(&logs, "console", &cols, ManifestInfo::default()).unwrap();
    for k in 0..100 {
        let t = 10.0 + k as f64 * 0.01;
        let mut row = vec![0.0; cols.len()];
        row[0] = t;
        for (i, c) in cols.iter().enumerate() {
            match *c {
                "pan_rad" => row[i] = 0.001 * k as f64,
                "pan_ref_rad" => row[i] = 0.1,
                _ => {}
            }
        }
        log.row(&row).unwrap();
    }
    let dir = log.finish(RunStatus::Completed).unwrap();
    let v = json_out(bs(&logs).args([
        "logs",
        "stats",
        "--log",
        dir.to_str().unwrap(),
        "--from-s",
        "10.5",
        "--json",
    ]));
    assert_eq!(v["rows"], 50);
    let e = v["series"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["name"] == "pan_tracking_error_rad")
        .unwrap()
        .clone();
    // 0.1 − 0.001·k for k = 50..99.
    assert!(
        (e["mean"].as_f64().unwrap() - (0.1 - 0.0745)).abs() < 1e-12,
        "{e}"
    );
    assert!((e["max"].as_f64().unwrap() - 0.05).abs() < 1e-12, "{e}");
}

/// Issue #27, item 6: a run's plot footer names the rig, the profile's
/// source and the controller that ran, beside the profile, date and run.
#[test]
fn a_runs_caption_names_rig_profile_source_and_controller() {
    let tmp = tempfile::tempdir().unwrap();
    let logs = tmp.path().join("logs");
    let run = json_out(bs(&logs).args([
        "step",
        "--axis",
        "tilt",
        "--target-rad",
        "0.3",
        "--duration-s",
        "0.5",
        "--json",
    ]));
    let dir = std::path::PathBuf::from(run["log"].as_str().unwrap());
    let m = ballstriker::export::runlog::read_manifest(&dir).unwrap();
    let text = ballstriker::export::Caption::from_manifest(&m).text();
    assert!(text.contains("rig sim"), "{text}");
    assert!(text.contains("tilt model"), "{text}");
    assert!(
        text.contains(&format!("profile rpi-2006 ({})", m.profile.source)),
        "{text}"
    );
}
