//! Every file the project writes, read back by the project's own reader:
//! each test makes the file with the command (or writer) that writes it and
//! hands it to the reader that reads it.

use crate::support::{bin, run_json_in};
use ballstriker::export::frames::{FRAMES_FILE, FRAME_COLUMNS};
use ballstriker::export::replay::Replay;
use ballstriker::export::runlog::{read_manifest, RunData};
use ballstriker::export::telemetry::{TELEMETRY_COLUMNS, TELEMETRY_FILE};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

fn log_dir(v: &Value) -> PathBuf {
    PathBuf::from(v["log"].as_str().unwrap_or_else(|| panic!("no log in {v}")))
}

/// `ballstriker export --log DIR --out OUT [--plot KIND]`, which must
/// succeed and write a PNG.
fn export_png(logs: &Path, dir: &Path, kind: Option<&str>) -> PathBuf {
    let out = logs.join(format!(
        "{}-{}.png",
        dir.file_name().unwrap().to_string_lossy(),
        kind.unwrap_or("default")
    ));
    let mut c = Command::new(bin());
    c.env("BALLSTRIKER_LOGS", logs)
        .args(["export", "--log"])
        .arg(dir)
        .arg("--out")
        .arg(&out);
    if let Some(k) = kind {
        c.args(["--plot", k]);
    }
    let o = c.output().unwrap();
    assert!(
        o.status.success(),
        "export {kind:?} of {}: {}",
        dir.display(),
        String::from_utf8_lossy(&o.stderr)
    );
    let bytes = std::fs::read(&out).unwrap();
    assert_eq!(&bytes[1..4], b"PNG", "{}", out.display());
    out
}

#[test]
fn a_sweeps_data_csv_is_fitted_again_by_ident_fit() {
    let tmp = tempfile::tempdir().unwrap();
    let logs = tmp.path();
    let sweep = run_json_in(Some(logs), &["ident", "friction", "--axis", "pan"]);
    let csv = log_dir(&sweep).join("data.csv");
    // The sweep's own file, as it wrote it (flags as `0.0`/`1.0`).
    let text = std::fs::read_to_string(&csv).unwrap();
    assert!(text.starts_with("voltage_v,"), "{text}");
    let fit = run_json_in(
        Some(logs),
        &["ident", "fit", "--csv", csv.to_str().unwrap(), "--axis", "pan"],
    );
    // The same points give the same fit.
    for dir in ["positive", "negative"] {
        for key in ["coulomb_nm", "viscous_nm_s_per_rad"] {
            let (a, b) = (
                sweep[dir][key].as_f64().unwrap(),
                fit[dir][key].as_f64().unwrap(),
            );
            assert!(
                (a - b).abs() <= 1e-9 * a.abs().max(1e-12),
                "{dir} {key}: sweep {a} vs ident fit of its CSV {b}"
            );
        }
    }
}

#[test]
fn a_profile_saved_by_a_sweep_passes_profile_check() {
    let tmp = tempfile::tempdir().unwrap();
    let profile = tmp.path().join("rig.toml");
    std::fs::write(&profile, ballstriker::profile::EMBEDDED_DEFAULT).unwrap();
    let logs = tmp.path().join("logs");
    let p = profile.to_str().unwrap();
    let saved = run_json_in(
        Some(&logs),
        &["--profile", p, "ident", "friction", "--axis", "tilt", "--save"],
    );
    assert!(saved["saved"].is_object(), "{saved}");
    let check = run_json_in(Some(&logs), &["profile", "check", p]);
    assert_eq!(check["ok"], Value::Bool(true), "{check}");
    // And the saved values are the ones the profile now holds.
    let loaded = ballstriker::profile::load(p, &[]).unwrap().profile;
    let c = saved["positive"]["coulomb_nm"].as_f64().unwrap();
    assert!(
        (loaded.tilt.friction.coulomb_positive_nm - c).abs() < 1e-6,
        "{} vs {c}",
        loaded.tilt.friction.coulomb_positive_nm
    );
}

#[test]
fn strike_corrections_are_read_back_by_the_next_strike() {
    let tmp = tempfile::tempdir().unwrap();
    let logs = tmp.path();
    let file = logs.join("corrections.json");
    let f = file.to_str().unwrap();
    let strike = |extra: &[&str]| {
        let mut a = vec!["--world", "perturbed", "--seed", "5", "strike"];
        a.extend_from_slice(&["--target-m", "2.0", "--corrections", f]);
        a.extend_from_slice(extra);
        let out = Command::new(bin())
            .env("BALLSTRIKER_LOGS", logs)
            .args(&a)
            .arg("--json")
            .output()
            .unwrap();
        let v: Value = serde_json::from_slice(&out.stdout)
            .unwrap_or_else(|_| panic!("{}", String::from_utf8_lossy(&out.stderr)));
        v
    };
    let first = strike(&["--reset-corrections"]);
    assert!(file.is_file(), "{first}");
    let written: Value = serde_json::from_str(&std::fs::read_to_string(&file).unwrap()).unwrap();
    assert_eq!(written["corrections"], first["learned_corrections"], "{first}");
    assert_eq!(written["strikes_learned"], Value::from(1));
    // The next strike plans with what the first learned.
    let second = strike(&[]);
    assert_eq!(second["corrections"], first["learned_corrections"], "{second}");
}

#[test]
fn a_strike_runs_folder_reads_back_its_telemetry_frames_export_and_replay() {
    let tmp = tempfile::tempdir().unwrap();
    let logs = tmp.path();
    let corrections = logs.join("c.json");
    let v = run_json_in(
        Some(logs),
        &[
            "--seed",
            "5",
            "strike",
            "--target-m",
            "2.0",
            "--corrections",
            corrections.to_str().unwrap(),
        ],
    );
    let dir = log_dir(&v);
    let manifest = read_manifest(&dir).unwrap();
    // telemetry.csv: its columns, as many rows as the manifest says.
    let tel = RunData::load_file(&dir, TELEMETRY_FILE).unwrap();
    for c in TELEMETRY_COLUMNS {
        assert!(tel.column(c).is_some(), "telemetry.csv lacks {c}");
    }
    assert!(tel.rows() > 200, "{} telemetry rows", tel.rows());
    // frames.csv: its columns, and every frame the strike took.
    let frames = RunData::load_file(&dir, FRAMES_FILE).unwrap();
    for c in FRAME_COLUMNS {
        assert!(frames.column(c).is_some(), "frames.csv lacks {c}");
    }
    assert_eq!(
        frames.rows() as u64,
        v["camera_frames"].as_u64().unwrap(),
        "{:?}",
        manifest.extra
    );
    // The run's own plot, and the telemetry plot of the same folder.
    export_png(logs, &dir, None);
    export_png(logs, &dir, Some("telemetry"));
    export_png(logs, &dir, Some("strikes"));
}

#[test]
fn a_step_runs_folder_is_exported_and_replayed() {
    let tmp = tempfile::tempdir().unwrap();
    let logs = tmp.path();
    let v = run_json_in(
        Some(logs),
        &["step", "--axis", "tilt", "--target-rad", "0.5"],
    );
    let dir = log_dir(&v);
    export_png(logs, &dir, None);
    export_png(logs, &dir, Some("telemetry"));
    // `tui --replay DIR` reads the folder through `Replay::load`: the run's
    // raw telemetry plays back over the run's length.
    let data = RunData::load_file(&dir, TELEMETRY_FILE).unwrap();
    let replay = Replay::from_data(&data).unwrap();
    assert_eq!(replay.len(), data.rows());
    let t = data.column("t_s").unwrap();
    assert!((replay.duration_s() - (t[t.len() - 1] - t[0])).abs() < 1e-9);
}
