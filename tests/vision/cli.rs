//! The `vision` command through the binary: the simulated camera, an image
//! folder with timestamps (written from the simulated camera, so the truth is
//! known), frame saving, and the error paths (status 2, one line).

use assert_cmd::Command;
use ballstriker::profile;
use ballstriker::sim::camera::simulate_launches;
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
    assert_eq!(j["detector"], "adaptive");
    // Most frames with the ball were found in the window that follows it.
    assert!(
        j["followed_frames"].as_u64().unwrap() > 50,
        "{}",
        j["followed_frames"]
    );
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
        ballstriker::vision::image_io::write(&path, &img).unwrap();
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

    // A background calibrated from frames of the empty scene, then used.
    let empty = dir.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    for (i, img) in sim.camera.empty_scene(12).unwrap().iter().enumerate() {
        let path = empty.join(format!("e_{i:04}.png"));
        ballstriker::vision::image_io::write(&path, img).unwrap();
    }
    let bg = dir.path().join("bg");
    let o = bin()
        // It records the background step beside the profile: not in the
        // technician's folder.
        .env("BALLSTRIKER_RIG_PROFILES", dir.path().join("rigs"))
        .args(["--json", "calibrate", "background", "--input"])
        .arg(&empty)
        .arg("--out")
        .arg(&bg)
        .output()
        .unwrap();
    let jb = json_of(&o);
    assert_eq!(jb["summary"]["frames"].as_u64(), Some(12));
    assert!(jb["recorded"]
        .as_str()
        .is_some_and(|r| r.starts_with(dir.path().join("rigs").to_str().unwrap())));
    let noise = jb["summary"]["noise_median"].as_f64().unwrap();
    // The profile's sensor noise is 4 grey levels.
    assert!((noise - p.camera.noise_sigma).abs() < 1.0, "noise {noise}");
    let o = bin()
        .args(["--json", "vision", "--input"])
        .arg(&frames)
        .arg("--timestamps")
        .arg(&csv_path)
        .arg("--background")
        .arg(&bg)
        .output()
        .unwrap();
    let jv = json_of(&o);
    assert_eq!(jv["detector"], "adaptive");
    let n_bg = jv["detections"].as_array().unwrap().len();
    assert!(
        n_bg >= in_view,
        "{n_bg} detections with the background, {in_view} in view"
    );
    let o = bin()
        .args(["--json", "vision", "--input"])
        .arg(&frames)
        .arg("--timestamps")
        .arg(&csv_path)
        .args(["--detector", "fixed"])
        .output()
        .unwrap();
    assert_eq!(json_of(&o)["detector"], "fixed");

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
    assert_fails(
        &["vision", "--device", "93", "--json"],
        "camera /dev/video93: no such device",
    );
    assert_fails(&["vision", "--device", "front"], "--device 'front'");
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
    assert_fails(&["vision", "--sim", "--cameras", "3"], "--cameras");
    assert_fails(&["vision", "--input", "/tmp", "--cameras", "2"], "--sim");
    assert_fails(&["vision", "--sim", "--roi-half-width-m", "-1"], "roi");
    assert_fails(&["vision", "--sim", "--background", "/tmp"], "--background");
    assert_fails(
        &[
            "vision",
            "--sim",
            "--detector",
            "fixed",
            "--ball-colour",
            "green",
        ],
        "--ball-colour",
    );
    let one = dir.path().join("one");
    std::fs::create_dir(&one).unwrap();
    let img = opencv::core::Mat::new_rows_cols_with_default(
        480,
        640,
        opencv::core::CV_8UC3,
        opencv::core::Scalar::all(0.0),
    )
    .unwrap();
    let f = one.join("f_00.png");
    ballstriker::vision::image_io::write(&f, &img).unwrap();
    assert_fails(
        &[
            "vision",
            "--input",
            one.to_str().unwrap(),
            "--background",
            "/no/such/bg",
        ],
        "/no/such/bg",
    );
    assert_fails(&["calibrate", "background", "--out", "/tmp/x"], "--input");
    assert_fails(
        &[
            "calibrate",
            "background",
            "--sim",
            "--frames",
            "2",
            "--out",
            "/tmp/x",
        ],
        "--frames",
    );
}

fn cal_json(profile_path: &std::path::Path, args: &[&str]) -> Value {
    let out = bin()
        .arg("--profile")
        .arg(profile_path)
        .args(["--seed", "2", "--json"])
        .args(args)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    json_of(&out)
}

#[test]
fn calibrations_close_the_gap_to_the_world() {
    // A copy of the profile to save into; the world (seed 2) is drawn about
    // the rig's as-built values, so saving does not move it.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("rig.toml");
    std::fs::write(&path, profile::EMBEDDED_DEFAULT).unwrap();
    let before = cal_json(&path, &["vision", "--sim", "--launches", "8"]);
    let world_before = cal_json(&path, &["world"]);
    let drag = cal_json(&path, &["calibrate", "drag", "--launches", "10", "--save"]);
    let (cd, truth) = (
        drag["drag_coefficient"].as_f64().unwrap(),
        drag["truth_drag_coefficient"].as_f64().unwrap(),
    );
    // The world's drag also changes with the Reynolds number, and its
    // balls spin and meet a draught, which the fit's model has none of:
    // seed 2 fits 0.4448 against the world's 0.4758 (−6.5 %; with every
    // effect off +1.6 %, with only the Reynolds dependence off −4.5 %).
    assert!(((cd - truth) / truth).abs() < 0.08, "drag {cd} vs {truth}");
    let lp = cal_json(&path, &["calibrate", "launch-point", "--save"]);
    assert!(lp["height_offset_m"].as_f64().unwrap().abs() < 0.03, "{lp}");
    let lat = cal_json(&path, &["calibrate", "latency", "--save"]);
    // By the paddle (the default): the camera's latency alone, not the
    // launcher's delay after its event with it.
    let (l, lt, fd) = (
        lat["latency_s"].as_f64().unwrap(),
        lat["truth_latency_s"].as_f64().unwrap(),
        lat["truth_fire_delay_s"].as_f64().unwrap(),
    );
    assert!(
        (l - lt).abs() < 0.001 && fd > 0.002,
        "latency {l} vs {lt} (fire delay {fd})"
    );
    assert!(lat["latency_sigma_s"].as_f64().unwrap() > 0.0);
    let saved = profile::load(path.to_str().unwrap(), &[]).unwrap().profile;
    assert!((saved.camera.latency_s - l).abs() < 1e-9);
    assert!((saved.ball.drag_coefficient - cd).abs() < 1e-9);
    assert!(std::fs::read_to_string(&path)
        .unwrap()
        .contains("# [published] ITTF"));
    let world_after = cal_json(&path, &["world"]);
    let world_values = |w: &Value| -> Vec<f64> {
        w["parameters"]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| p["world"].as_f64().unwrap())
            .collect()
    };
    assert_eq!(world_values(&world_before), world_values(&world_after));
    let after = cal_json(&path, &["vision", "--sim", "--launches", "8"]);
    let rms = |v: &Value| v["overall"]["strike_time_error_rms_ms"].as_f64().unwrap();
    // The calibrated latency carries the launcher's fire delay (launch
    // events cannot tell the two apart), so the crossing predicted on the
    // rig's clock is early by it: seed 2's 8.8 ms delay gives 10.5 ms RMS.
    let fire_delay_ms = 1e3 * lat["truth_fire_delay_s"].as_f64().unwrap();
    assert!(
        rms(&after) < 2.0 + fire_delay_ms,
        "crossing RMS after calibration {} ms (fire delay {fire_delay_ms} ms)",
        rms(&after)
    );
    // Which also makes it worse than before the calibration (3.6 ms ->
    // 10.5 ms at seed 2): by no more than the delay it folds in.
    assert!(
        rms(&after) < rms(&before) + fire_delay_ms,
        "{} -> {} (fire delay {fire_delay_ms} ms)",
        rms(&before),
        rms(&after)
    );
}

#[test]
fn vision_sim_with_two_cameras_reports_the_depth_and_v0() {
    let o = bin()
        .args(["vision", "--sim", "--cameras", "2", "--json"])
        .output()
        .unwrap();
    let j = json_of(&o);
    assert_eq!(j["cameras"], 2);
    let depth = j["depth_error_rms_m"].as_f64().unwrap();
    assert!(depth <= 0.005, "{depth}");
    let tv = &j["two_view"];
    // Within the two-view fit's bias on a flight that also moves along
    // the second camera's line of sight (−1.9 % at seed 1, see
    // vision::sim::two_cameras).
    let rel = tv["v0_rel_error"].as_f64().unwrap();
    assert!(rel.abs() <= 0.025, "{tv}");
    assert!(tv["v0_mps"].as_f64().unwrap() > 5.0);
    // Each camera's launch point was read first, from the resting ball in
    // every frame, a few mm off where the profile puts it.
    let lps = tv["launch_points"].as_array().unwrap();
    assert_eq!(lps.len(), 2);
    for lp in lps {
        assert_eq!(lp["detected"], lp["frames"], "{lp}");
        let h0 = lp["height_offset_m"].as_f64().unwrap();
        assert!(h0.abs() < 0.03, "{lp}");
        let c = lp["center_height_m"].as_f64().unwrap();
        let c0 = lp["profile_center_height_m"].as_f64().unwrap();
        assert!((c - (c0 - h0)).abs() < 1e-12, "{lp}");
    }
    // The first camera's report is the one-camera report, at the centre
    // height its launch point gave.
    let set = format!("camera.center_height_m={}", lps[0]["center_height_m"]);
    let one = bin()
        .args(["vision", "--sim", "--json", "--set", &set])
        .output()
        .unwrap();
    let one = json_of(&one);
    assert_eq!(one["per_launch"], j["per_launch"]);
    assert!(
        j["second_camera"]["overall"]["detection_rate"]
            .as_f64()
            .unwrap()
            > 0.9
    );
    // Seed 7 read the launch points 13.6 mm low and 16.3 mm high: taking
    // them where the profile puts them (and every detection) gave v0 0.63 %
    // low and the clock offset 2.3 ms off; 0.07 % and 0.1 ms with them read
    // and the clock offset from the joint fit's launch times.
    let o = bin()
        .args(["--seed", "7", "vision", "--sim", "--cameras", "2", "--json"])
        .output()
        .unwrap();
    let tv = &json_of(&o)["two_view"];
    // Within the two-view fit's bias on a flight that also moves along
    // the second camera's line of sight (−1.9 % at seed 1, see
    // vision::sim::two_cameras).
    let rel = tv["v0_rel_error"].as_f64().unwrap();
    assert!(rel.abs() <= 0.025, "{tv}");
    let l = &tv["per_launch"][0];
    let clock_error_s =
        l["clock_offset_fit_s"].as_f64().unwrap() - l["clock_offset_true_s"].as_f64().unwrap();
    assert!(clock_error_s.abs() < 1.5e-3, "{l}");
}

/// Write every frame of a simulated camera as PNGs in `dir`, with its
/// timestamps CSV; the number of frames.
fn write_clip(
    cam: &ballstriker::sim::SimCamera,
    dir: &std::path::Path,
) -> (std::path::PathBuf, u64) {
    std::fs::create_dir(dir).unwrap();
    let csv_path = dir.with_extension("csv");
    let mut csv = std::fs::File::create(&csv_path).unwrap();
    writeln!(csv, "frame,t_s").unwrap();
    let n = cam.view().config.frames;
    for i in 0..n {
        let (img, t) = cam.render(i).unwrap();
        let path = dir.join(format!("img_{i:04}.png"));
        ballstriker::vision::image_io::write(&path, &img).unwrap();
        writeln!(csv, "{i},{t:?}").unwrap();
    }
    (csv_path, n)
}

#[test]
fn two_recorded_inputs_fit_together_as_the_simulated_two_camera_run_does() {
    use ballstriker::sim::world::{World, WorldSpec};
    let seed = 7u64;
    let lp = profile::parse(profile::EMBEDDED_DEFAULT, "t").unwrap();
    let world = World::build(&lp, &WorldSpec::Perturbed, seed).unwrap();
    let pairs = world.simulate_launch_pairs(1, seed).unwrap();
    let (one, two) = &pairs[0];
    let tmp = tempfile::tempdir().unwrap();
    let (dir1, dir2) = (tmp.path().join("cam1"), tmp.path().join("cam2"));
    let (csv1, _) = write_clip(&one.camera, &dir1);
    let (csv2, n2) = write_clip(&two.camera, &dir2);
    let seed_arg = seed.to_string();
    let sim = json_of(
        &bin()
            .args([
                "--json",
                "--seed",
                &seed_arg,
                "vision",
                "--sim",
                "--cameras",
                "2",
            ])
            .output()
            .unwrap(),
    );
    // The recording is read with the launch points the simulated run read
    // (on a rig: `calibrate launch-point` for each camera).
    let lps = &sim["two_view"]["launch_points"];
    let set1 = format!("camera.center_height_m={}", lps[0]["center_height_m"]);
    let set2 = format!("camera2.center_height_m={}", lps[1]["center_height_m"]);
    let o = bin()
        .args([
            "--json", "--seed", &seed_arg, "--set", &set1, "--set", &set2,
        ])
        .args(["vision", "--input"])
        .arg(&dir1)
        .arg("--timestamps")
        .arg(&csv1)
        .arg("--input2")
        .arg(&dir2)
        .arg("--timestamps2")
        .arg(&csv2)
        .output()
        .unwrap();
    let j = json_of(&o);
    assert_eq!(j["cameras"], 2);
    assert!(
        j["source"].as_str().unwrap().contains("cam1"),
        "{}",
        j["source"]
    );
    assert!(j["second_camera"]["source"]
        .as_str()
        .unwrap()
        .contains("cam2"));
    assert_eq!(j["second_camera"]["frames"], n2);
    let (l, s) = (
        &j["two_view"]["per_launch"][0],
        &sim["two_view"]["per_launch"][0],
    );
    assert!(l["fit_error"].is_null(), "{l}");
    let f = |v: &Value, k: &str| v[k].as_f64().unwrap_or_else(|| panic!("{k}: {v}"));
    // The same frames, each view on its own clock: the same joint fit,
    // within what the backgrounds (learnt from the recording here, from the
    // empty scene in the simulated run) move the detections by (seed 7:
    // 2e-5 of v0, 3 µm of depth, 2.2 µs of clock offset; allowed 2e-4,
    // 0.2 mm, 0.2 ms).
    let (v0, v0_sim) = (f(l, "v0_mps"), f(s, "v0_mps"));
    assert!(((v0 - v0_sim) / v0_sim).abs() < 2e-4, "v0 {v0} vs {v0_sim}");
    let (d, d_sim) = (f(l, "depth_fit_m"), f(s, "depth_fit_m"));
    assert!((d - d_sim).abs() < 2e-4, "depth {d} vs {d_sim}");
    let (c, c_sim) = (f(l, "clock_offset_fit_s"), f(s, "clock_offset_fit_s"));
    eprintln!(
        "two inputs: v0 {v0} m/s (simulated run {v0_sim}), depth {d} m ({d_sim}), clock offset {c} s ({c_sim})"
    );
    assert!((c - c_sim).abs() < 2e-4, "clock offset {c} vs {c_sim}");
    // And close to the world's truth, as the simulated run is.
    assert!((v0 - f(s, "v0_true_mps")).abs() / f(s, "v0_true_mps") < 0.01);
    assert_eq!(j["two_view"]["v0_mps"], l["v0_mps"]);

    // Errors name the input they are about.
    let missing = tmp.path().join("nowhere");
    let o = bin()
        .args(["vision", "--input"])
        .arg(&dir1)
        .arg("--input2")
        .arg(&missing)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("--input2") && err.contains("nowhere"), "{err}");
    // A timestamps file with more frames than the folder has images.
    let long_csv = tmp.path().join("long.csv");
    let mut text = std::fs::read_to_string(&csv2).unwrap();
    text.push_str(&format!("{n2},99.0\n"));
    std::fs::write(&long_csv, text).unwrap();
    let o = bin()
        .args(["vision", "--input"])
        .arg(&dir1)
        .arg("--timestamps")
        .arg(&csv1)
        .arg("--input2")
        .arg(&dir2)
        .arg("--timestamps2")
        .arg(&long_csv)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("--input2") && err.contains("long.csv") && err.contains("beyond"),
        "{err}"
    );
    // A second view with no launch in it: nothing to pair.
    let empty = tmp.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    for (i, img) in two.camera.empty_scene(12).unwrap().iter().enumerate() {
        let path = empty.join(format!("e_{i:03}.png"));
        ballstriker::vision::image_io::write(&path, img).unwrap();
    }
    let o = bin()
        .args(["vision", "--input"])
        .arg(&dir1)
        .arg("--input2")
        .arg(&empty)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("--input2") && err.contains("cannot be paired"),
        "{err}"
    );
    assert_fails(&["vision", "--input2", "/tmp"], "--input2");
    assert_fails(&["vision", "--sim", "--input2", "/tmp"], "--input2");
    assert_fails(
        &["vision", "--input", "/tmp", "--timestamps2", "x.csv"],
        "--timestamps2",
    );
}

/// Run the binary at `seed` with its own rig profiles and logs folders (a
/// save from the shipped profile must not reach the technician's folder):
/// the exit code, the JSON and stderr.
fn isolated(
    rigs: &std::path::Path,
    logs: &std::path::Path,
    seed: &str,
    args: &[&str],
) -> (Option<i32>, Value, String) {
    let out = bin()
        .env("BALLSTRIKER_RIG_PROFILES", rigs)
        .env("BALLSTRIKER_LOGS", logs)
        .args(["--seed", seed, "--json"])
        .args(args)
        .output()
        .unwrap();
    (
        out.status.code(),
        serde_json::from_slice::<Value>(&out.stdout).unwrap_or(Value::Null),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// A save never edits the shipped profile: the first makes the rig's own
/// profile of the same name (and says so, with each key's old and new
/// value), a profile name resolves to it from then on, and the next save
/// edits it with a backup of what it held.
#[test]
fn saves_make_the_rigs_own_profile_and_never_touch_the_shipped_one() {
    let rigs = tempfile::tempdir().unwrap();
    let logs = tempfile::tempdir().unwrap();
    let shipped = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("profiles/rpi-2006.toml");
    let before = std::fs::read(&shipped).unwrap();
    let run = |args: &[&str]| {
        let (code, v, err) = isolated(rigs.path(), logs.path(), "2", args);
        assert_eq!(code, Some(0), "{args:?}: {err}");
        (v, err)
    };
    // A fresh profile: every step listed, never run, with a reason.
    let (st, _) = run(&["calibrate", "status"]);
    let steps = st["steps"].as_array().unwrap();
    let names: Vec<&str> = steps.iter().map(|s| s["step"].as_str().unwrap()).collect();
    assert_eq!(
        names,
        [
            "host-check",
            "background",
            "camera-scale",
            "launch-point",
            "drag",
            "latency",
            "friction-pan",
            "friction-tilt",
            "controller-check",
            "test-strikes"
        ]
    );
    assert!(steps
        .iter()
        .all(|s| s["state"] == "never" && !s["reason"].as_str().unwrap().is_empty()));
    let (first, said) = run(&["calibrate", "launch-point", "--save"]);
    let own = rigs.path().join("rpi-2006.toml");
    assert_eq!(
        first["saved"]["profile"],
        own.display().to_string(),
        "{first}"
    );
    assert!(first["saved"]["created_from"]
        .as_str()
        .unwrap()
        .ends_with("profiles/rpi-2006.toml"));
    let change = &first["saved"]["changes"][0];
    assert_eq!(change["key"], "camera.center_height_m");
    assert_eq!(change["old"], 1.1);
    assert_eq!(change["new"], first["camera_center_height_m"]);
    assert!(said.contains("camera.center_height_m 1.1 →"), "{said}");
    assert_eq!(
        std::fs::read(&shipped).unwrap(),
        before,
        "the shipped profile changed"
    );
    let text = std::fs::read_to_string(&own).unwrap();
    let line = text
        .lines()
        .find(|l| l.starts_with("center_height_m"))
        .unwrap();
    assert!(
        line.contains("# [measured] calibrate launch-point on sim,"),
        "{line}"
    );
    // The next run by name reads the rig's own profile; its save backs it up.
    let (second, _) = run(&["calibrate", "drag", "--launches", "4", "--save"]);
    assert_eq!(second["saved"]["profile"], own.display().to_string());
    let backup = second["saved"]["backup"].as_str().unwrap();
    assert_eq!(std::fs::read_to_string(backup).unwrap(), text);
    // The drag's new camera distance carried the launch point with it.
    let now = ballstriker::profile::load(own.to_str().unwrap(), &[]).unwrap();
    let d = &second["saved"]["carried"]["camera.distance_m"];
    let ratio = d[1].as_f64().unwrap() / d[0].as_f64().unwrap();
    let read = first["camera_center_height_m"].as_f64().unwrap();
    assert!(
        (now.profile.camera.center_height_m - read * ratio).abs() < 1e-9,
        "{} against {read} × {ratio}",
        now.profile.camera.center_height_m
    );
    assert_eq!(
        std::fs::read(&shipped).unwrap(),
        before,
        "the shipped profile changed"
    );
}

/// `calibrate all --save` on the simulated rig runs every step of the
/// checklist, each giving its values, and leaves every step fresh; a step
/// that fails stops it, names the step and the reason, exits 1 and saves
/// nothing from that step.
#[test]
fn calibrate_all_runs_the_checklist_and_stops_at_a_failure() {
    let rigs = tempfile::tempdir().unwrap();
    let logs = tempfile::tempdir().unwrap();
    let run = |args: &[&str]| isolated(rigs.path(), logs.path(), "4", args);
    let (code, all, err) = run(&["calibrate", "all", "--save"]);
    assert_eq!(code, Some(0), "{all} {err}");
    let steps = all["steps"].as_array().unwrap();
    assert_eq!(steps.len(), 10, "{all}");
    assert!(steps.iter().all(|s| s["outcome"] == "ok"), "{all}");
    let latency = steps.iter().find(|s| s["step"] == "latency").unwrap();
    assert_eq!(latency["result"]["profile_latency_s"], 0.03);
    assert!(
        latency["result"]["saved"]["changes"][0]["new"].is_number(),
        "{latency}"
    );
    let (_, st, _) = run(&["calibrate", "status"]);
    let rows = st["steps"].as_array().unwrap();
    assert!(rows.iter().all(|r| r["state"] == "fresh"), "{st}");
    // The drag moved the camera's distance, and carried the launch point
    // (read at the old distance) with it: saved, recorded, still fresh.
    let drag = steps.iter().find(|s| s["step"] == "drag").unwrap();
    let carried = &drag["result"]["saved"]["carried"];
    let pair = |k: &str| {
        let v = carried[k].as_array().unwrap_or_else(|| panic!("{drag}"));
        (v[0].as_f64().unwrap(), v[1].as_f64().unwrap())
    };
    let ((d0, d1), (c0, c1)) = (pair("camera.distance_m"), pair("camera.center_height_m"));
    assert!(d0 != d1 && (c1 - c0 * d1 / d0).abs() < 1e-12, "{carried}");
    let saved =
        ballstriker::profile::load(rigs.path().join("rpi-2006.toml").to_str().unwrap(), &[])
            .unwrap()
            .profile
            .camera;
    assert_eq!((saved.distance_m, saved.center_height_m), (d1, c1));
    let lp = rows.iter().find(|r| r["step"] == "launch-point").unwrap();
    assert!(
        lp["reason"].as_str().unwrap().contains("carried by drag"),
        "{lp}"
    );
    // The lab book's report: every step's row, the values old beside new,
    // and the runs' plots, each a PNG that decodes at its size.
    let rep = tempfile::tempdir().unwrap();
    let dir = rep.path().join("report");
    let (code, r, err) = run(&["calibrate", "report", "--out", dir.to_str().unwrap()]);
    assert_eq!(code, Some(0), "{r} {err}");
    let md = std::fs::read_to_string(dir.join("report.md")).unwrap();
    for step in [
        "host check",
        "camera latency",
        "pan friction",
        "test strikes",
    ] {
        assert!(md.contains(&format!("| {step} | fresh (pass)")), "{md}");
    }
    assert!(
        md.contains("| latency | `camera.latency_s` | 0.030000 |"),
        "{md}"
    );
    let plots = r["plots"].as_array().unwrap();
    assert!(plots.len() >= 5, "{r}");
    for p in plots {
        let img = ballstriker::vision::image_io::read(
            std::path::Path::new(p.as_str().unwrap()),
            ballstriker::vision::image_io::Pixels::Color,
        )
        .unwrap();
        use opencv::prelude::MatTraitConst;
        assert_eq!((img.cols(), img.rows()), (1600, 1000), "{p}");
    }
    // A camera looking along the swing (the simulated world's with it):
    // the drag still fits, but the paddle's sweep goes towards the camera
    // rather than across its image, so the latency fails, and the run
    // stops there, names it, and saves nothing of it.
    let own = rigs.path().join("rpi-2006.toml");
    let latency_before = ballstriker::profile::load(own.to_str().unwrap(), &[])
        .unwrap()
        .profile
        .camera
        .latency_s;
    let (code, all, err) = run(&[
        "--set",
        "strike.camera_line_of_sight=swing",
        "calibrate",
        "all",
        "--only",
        "drag,latency",
        "--save",
    ]);
    assert_eq!(code, Some(1), "{all} {err}");
    let failed = all["failed"]["step"].as_str().unwrap().to_string();
    let steps = all["steps"].as_array().unwrap();
    assert_eq!(
        steps.last().unwrap()["step"],
        failed.as_str(),
        "stopped at the first failure"
    );
    assert!(steps[..steps.len() - 1]
        .iter()
        .all(|s| s["outcome"] == "ok"));
    assert_eq!(failed, "latency", "{all}");
    assert!(
        all["failed"]["reason"]
            .as_str()
            .unwrap()
            .contains("does not see the sweep"),
        "{all}"
    );
    assert!(err.contains(&format!("stopped at {failed}")) || all["failed"].is_object());
    let latency_after = ballstriker::profile::load(own.to_str().unwrap(), &[])
        .unwrap()
        .profile
        .camera
        .latency_s;
    assert_eq!(latency_after, latency_before, "the failed step saved");
    let (_, st, _) = run(&["calibrate", "status"]);
    let row = st["steps"]
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["step"] == failed.as_str())
        .unwrap()
        .clone();
    assert_eq!(row["state"], "failed", "{row}");
}

/// `n` frames of the simulated world's camera at `seed` (its scene and its
/// noise), each moved `dx` pixels to the right, written as PNGs into `dir`.
fn write_view(dir: &std::path::Path, seed: u64, n: u64, dx: i32) {
    use ballstriker::vision::FrameSource;
    use opencv::prelude::*;
    let l = ballstriker::profile::parse(ballstriker::profile::EMBEDDED_DEFAULT, "t").unwrap();
    let w = ballstriker::sim::world::World::perturbed(&l, seed).unwrap();
    let none: std::sync::Arc<dyn ballstriker::sim::BallTruth> = std::sync::Arc::new(|_t: f64| None);
    let mut cam = w.sim_camera(none, n, seed).unwrap();
    std::fs::create_dir_all(dir).unwrap();
    let mut i = 0;
    while let Some(f) = cam.next_frame().unwrap() {
        let m = Mat::from_slice_2d(&[[1.0f64, 0.0, f64::from(dx)], [0.0, 1.0, 0.0]]).unwrap();
        let mut out = Mat::default();
        opencv::imgproc::warp_affine(
            &f.image,
            &mut out,
            &m,
            f.image.size().unwrap(),
            opencv::imgproc::INTER_NEAREST,
            opencv::core::BORDER_REPLICATE,
            opencv::core::Scalar::default(),
        )
        .unwrap();
        let path = dir.join(format!("frame-{i:04}.png"));
        ballstriker::vision::image_io::write(&path, &out).unwrap();
        i += 1;
    }
}

/// `calibrate status` given a camera compares the saved background (the
/// folder its record keeps) with a few frames of the view now: the same
/// view stays fresh; another scene, or the camera moved by two pixels, is
/// stale with the share of pixels changed. Without a camera it says
/// nothing of the view and opens none.
#[test]
fn calibrate_status_compares_the_saved_background_with_the_cameras_view() {
    let rigs = tempfile::tempdir().unwrap();
    let logs = tempfile::tempdir().unwrap();
    let run = |seed: &str, args: &[&str]| {
        let (code, v, err) = isolated(rigs.path(), logs.path(), seed, args);
        assert_eq!(code, Some(0), "{args:?}: {err}");
        v
    };
    let background = |v: &Value| {
        let row = v["steps"]
            .as_array()
            .unwrap()
            .iter()
            .find(|s| s["step"] == "background")
            .unwrap()
            .clone();
        (
            row["state"].as_str().unwrap().to_string(),
            row["reason"].as_str().unwrap().to_string(),
        )
    };
    // The simulated rig: the background learnt by the checklist's step.
    run("2", &["calibrate", "all", "--only", "background"]);
    let plain = run("2", &["calibrate", "status"]);
    assert!(plain.get("view").is_none(), "{plain}");
    assert_eq!(background(&plain).0, "fresh");
    let same = run("2", &["calibrate", "status", "--sim"]);
    assert_eq!(same["view"]["view"], "compared", "{same}");
    assert_eq!(same["view"]["detail"]["differs"], false, "{same}");
    assert_eq!(background(&same), background(&plain));
    // Another seed's scene: its dirt and glints elsewhere.
    let other = run("3", &["calibrate", "status", "--sim"]);
    let (state, why) = background(&other);
    assert_eq!(state, "stale", "{other}");
    assert!(
        why.starts_with("the view differs from the saved background: ")
            && why.contains("% of pixels changed by more than 12 grey levels"),
        "{why}"
    );
    // Only the background: the other steps are as they were.
    let fresh = |v: &Value| {
        v["steps"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|s| s["state"] == "fresh")
            .count()
    };
    assert_eq!(fresh(&other), fresh(&plain) - 1);
    // A real rig's camera folder: learnt from it by hand, then compared.
    let frames = rigs.path().join("frames");
    write_view(&frames, 4, 9, 0);
    let bg = rigs.path().join("bg");
    let serial = ["--rig", "serial:/dev/null"];
    let learnt = run(
        "2",
        &[
            &serial[..],
            &[
                "calibrate",
                "background",
                "--input",
                frames.to_str().unwrap(),
                "--out",
                bg.to_str().unwrap(),
            ],
        ]
        .concat(),
    );
    assert!(learnt["recorded"].is_string(), "{learnt}");
    let status = |dir: &std::path::Path| {
        run(
            "2",
            &[
                &serial[..],
                &["calibrate", "status", "--camera-dir", dir.to_str().unwrap()],
            ]
            .concat(),
        )
    };
    let (state, why) = background(&status(&frames));
    assert_eq!(state, "fresh", "{why}");
    let moved = rigs.path().join("moved");
    write_view(&moved, 4, 5, 2);
    let (state, why) = background(&status(&moved));
    assert_eq!(state, "stale");
    assert!(
        why.starts_with("the view differs from the saved background"),
        "{why}"
    );
    // The saved background gone: no background of this view.
    std::fs::remove_dir_all(&bg).unwrap();
    let (state, why) = background(&status(&frames));
    assert_eq!(state, "stale");
    assert!(
        why.contains("does not compare with the camera's view"),
        "{why}"
    );
    // A camera for the wrong rig is refused.
    let (code, _, err) = isolated(
        rigs.path(),
        logs.path(),
        "2",
        &[
            "calibrate",
            "status",
            "--camera-dir",
            frames.to_str().unwrap(),
        ],
    );
    assert_ne!(code, Some(0), "{err}");
    assert!(err.contains("--sim"), "{err}");
}

/// `sim detector` measures the rendered detector over worlds, pools what
/// `--no-render` draws from, and `--save` writes it into the rig's own
/// profile, where the profile's reader finds the same values.
#[test]
fn sim_detector_measures_the_rendered_detector_and_saves_what_no_render_draws() {
    let rigs = tempfile::tempdir().unwrap();
    let logs = tempfile::tempdir().unwrap();
    let (code, v, err) = isolated(
        rigs.path(),
        logs.path(),
        "3",
        &[
            "sim",
            "detector",
            "--worlds",
            "2",
            "--launches",
            "3",
            "--save",
        ],
    );
    assert_eq!(code, Some(0), "{err}");
    let d = &v["detector"];
    let worlds = v["worlds"].as_array().unwrap();
    assert_eq!(worlds.len(), 2);
    assert_eq!(worlds[0]["seed"], 3);
    assert_eq!(worlds[1]["seed"], 4);
    for w in worlds {
        assert!(w["figures"]["frames_found"].as_u64().unwrap() > 20, "{w}");
    }
    // A webcam's detector: tenths of a pixel, the shading's lift upwards.
    let sigma_v = d["sigma_v_px"].as_f64().unwrap();
    assert!((0.02..1.0).contains(&sigma_v), "{d}");
    assert!(d["bias_v_px"].as_f64().unwrap() < -0.05, "{d}");
    let own = rigs.path().join("rpi-2006.toml");
    assert_eq!(v["saved_to"], own.display().to_string());
    let saved = profile::load(&own.display().to_string(), &[])
        .unwrap()
        .profile;
    let s = saved.sim.detector;
    for (key, got) in [
        ("bias_u_px", s.bias_u_px),
        ("bias_v_px", s.bias_v_px),
        ("bias_spread_v_px", s.bias_spread_v_px),
        ("sigma_u_px", s.sigma_u_px),
        ("sigma_v_px", s.sigma_v_px),
        ("miss_rate", s.miss_rate),
    ] {
        assert!(
            (got - d[key].as_f64().unwrap()).abs() < 1e-9,
            "{key}: {got} vs {d}"
        );
    }
    // Bad arguments are refused, naming the flag.
    let (code, _, err) = isolated(
        rigs.path(),
        logs.path(),
        "3",
        &["sim", "detector", "--worlds", "0"],
    );
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("--worlds"), "{err}");
}
