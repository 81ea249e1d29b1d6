//! The `vision` command through the binary: the simulated camera, an image
//! folder with timestamps (written from the simulated camera, so the truth is
//! known), frame saving, and the error paths (status 2, one line).

use assert_cmd::Command;
use ballstriker::profile;
use ballstriker::vision::sim_camera::simulate_launches;
use opencv::core::Vector;
use serde_json::Value;
use std::io::Write;

fn bin() -> Command {
    Command::cargo_bin("ballstriker").unwrap()
}

fn json_of(o: &std::process::Output) -> Value {
    assert!(
        o.status.success(),
        "status {:?}: {}",
        o.status,
        String::from_utf8_lossy(&o.stderr)
    );
    let text = String::from_utf8(o.stdout.clone()).unwrap();
    assert_eq!(
        text.trim_end().lines().count(),
        1,
        "one JSON object on one line"
    );
    serde_json::from_str(&text).unwrap()
}

#[test]
fn vision_sim_json() {
    let o = bin()
        .args([
            "vision",
            "--sim",
            "--launches",
            "2",
            "--seed",
            "4",
            "--json",
        ])
        .output()
        .unwrap();
    let j = json_of(&o);
    assert_eq!(j["sim"], Value::Bool(true));
    assert!(j["frames"].as_u64().unwrap() > 80);
    let dets = j["detections"].as_array().unwrap();
    assert!(dets.len() > 60);
    for key in [
        "frame", "t_s", "x_px", "y_px", "top_y_px", "x_m", "y_m", "area_px", "launch",
    ] {
        assert!(
            dets[0].get(key).is_some(),
            "detection lacks {key}: {}",
            dets[0]
        );
    }
    let launch = &j["launch"];
    for key in ["v0_mps", "v0_sigma_mps", "t_launch_s"] {
        assert!(
            launch[key].as_f64().is_some(),
            "launch lacks {key}: {launch}"
        );
    }
    let overall = &j["overall"];
    assert!(
        overall["detection_rate"].as_f64().unwrap() >= 0.99,
        "{overall}"
    );
    assert_eq!(overall["false_detections"].as_u64(), Some(0));
    assert!(overall["median_centroid_error_px"].as_f64().unwrap() < 0.5);
    assert!(overall["max_abs_v0_rel_error"].as_f64().unwrap() < 0.02);
    let per = j["per_launch"].as_array().unwrap();
    assert_eq!(per.len(), 2);
    for l in per {
        let (fit, truth) = (
            l["v0_fit_mps"].as_f64().unwrap(),
            l["v0_true_mps"].as_f64().unwrap(),
        );
        assert!(((fit - truth) / truth).abs() < 0.02);
    }
    assert!(j["ms_per_frame"]["median"].as_f64().unwrap() > 0.0);
    assert!(
        j["ms_per_frame"]["p99"].as_f64().unwrap() >= j["ms_per_frame"]["median"].as_f64().unwrap()
    );
    // Another seed, other launches.
    let o2 = bin()
        .args(["vision", "--sim", "--seed", "5", "--json"])
        .output()
        .unwrap();
    let j2 = json_of(&o2);
    assert_ne!(
        j2["per_launch"][0]["v0_true_mps"],
        j["per_launch"][0]["v0_true_mps"]
    );
}

#[test]
fn vision_on_an_image_folder_with_timestamps_and_saving() {
    let p = profile::parse(profile::EMBEDDED_DEFAULT, "t")
        .unwrap()
        .profile;
    let sims = simulate_launches(&p, 1, 21).unwrap();
    let sim = &sims[0];
    let dir = tempfile::tempdir().unwrap();
    let frames = dir.path().join("frames");
    std::fs::create_dir(&frames).unwrap();
    let csv_path = dir.path().join("stamps.csv");
    let mut csv = std::fs::File::create(&csv_path).unwrap();
    writeln!(csv, "frame,t_s").unwrap();
    let n = sim.camera.view().config.frames;
    for i in 0..n {
        let (img, t) = sim.camera.render(i).unwrap();
        let path = frames.join(format!("img_{i:04}.png"));
        assert!(opencv::imgcodecs::imwrite(path.to_str().unwrap(), &img, &Vector::new()).unwrap());
        writeln!(csv, "{i},{t:.6}").unwrap();
    }
    drop(csv);
    let review = dir.path().join("review");
    let o = bin()
        .args(["--json", "vision", "--input"])
        .arg(&frames)
        .arg("--timestamps")
        .arg(&csv_path)
        .arg("--save-frames")
        .arg(&review)
        .args(["--save-queue", "1000"])
        .output()
        .unwrap();
    let j = json_of(&o);
    assert_eq!(j["frames"].as_u64(), Some(n));
    let dets = j["detections"].as_array().unwrap();
    let in_view = (0..n)
        .filter(|&i| sim.camera.view().truth_at(i).fully_in_view)
        .count();
    assert!(
        dets.len() >= in_view,
        "{} detections, {in_view} frames in view",
        dets.len()
    );
    let v0 = j["launch"]["v0_mps"].as_f64().unwrap();
    let truth = sim.launch.vertical_speed_mps();
    assert!(((v0 - truth) / truth).abs() < 0.02, "v0 {v0} vs {truth}");
    assert!(j["launch"]["v0_sigma_mps"].as_f64().unwrap() > 0.0);
    // Heights go up then down; the first detection is near the launch point.
    let y: Vec<f64> = dets.iter().map(|d| d["y_m"].as_f64().unwrap()).collect();
    assert!(y[0] < 0.3 && y.iter().copied().fold(0.0, f64::max) > 1.5);
    // Every detection saved with a queue this deep.
    assert_eq!(j["saved_frames"].as_u64(), Some(dets.len() as u64));
    assert_eq!(j["dropped_frames"].as_u64(), Some(0));
    let saved = std::fs::read_dir(&review).unwrap().count();
    assert_eq!(saved, dets.len());

    // The same folder through a ruler calibration made to match the camera.
    let cal = ballstriker::vision::Calibration::from_profile(&p.camera).unwrap();
    let (u0, v0px) = cal.world_to_pixel(0.0, 0.0).unwrap();
    let (_, v1px) = cal.world_to_pixel(0.0, 1.0).unwrap();
    let ruler = dir.path().join("ruler.toml");
    let o = bin()
        .args([
            "calibrate",
            "ruler",
            "--p1",
            &format!("{u0},{v0px}"),
            "--p2",
            &format!("{u0},{v1px}"),
            "--distance-m",
            "1",
            "--out",
        ])
        .arg(&ruler)
        .output()
        .unwrap();
    assert!(o.status.success());
    let o = bin()
        .args(["--json", "vision", "--input"])
        .arg(&frames)
        .arg("--timestamps")
        .arg(&csv_path)
        .arg("--calib")
        .arg(&ruler)
        .output()
        .unwrap();
    let j2 = json_of(&o);
    assert_eq!(j2["calibration"], "ruler");
    let v0r = j2["launch"]["v0_mps"].as_f64().unwrap();
    assert!(
        (v0r - v0).abs() < 1e-6 * v0,
        "ruler {v0r} vs profile camera {v0}"
    );
}

fn assert_fails(args: &[&str], needle: &str) {
    let o = bin().args(args).output().unwrap();
    assert_eq!(o.status.code(), Some(2), "{args:?}");
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(err.trim_end().lines().count(), 1, "{args:?}: {err}");
    assert!(err.contains(needle), "{args:?}: {err}");
    assert!(o.stdout.is_empty());
}

#[test]
fn vision_errors_exit_with_status_2() {
    assert_fails(
        &["vision", "--input", "/no/such/clip.avi", "--json"],
        "no such file",
    );
    assert_fails(&["vision", "--input", "/dev/video93"], "no such device");
    assert_fails(&["vision"], "--input");
    assert_fails(
        &[
            "vision",
            "--input",
            "/tmp",
            "--calib",
            "no_such_calibration",
        ],
        "not found",
    );
    let dir = tempfile::tempdir().unwrap();
    let junk = dir.path().join("clip.mp4");
    std::fs::write(&junk, "not a video").unwrap();
    assert_fails(
        &["vision", "--input", junk.to_str().unwrap()],
        "cannot read",
    );
    assert_fails(&["vision", "--sim", "--launches", "0"], "--launches");
    assert_fails(&["vision", "--sim", "--roi-half-width-m", "-1"], "roi");
}
