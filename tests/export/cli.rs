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
