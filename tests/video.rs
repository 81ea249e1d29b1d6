//! Video files, written here with OpenCV's `VideoWriter` and read back
//! through the capture helper (`ballstriker-capture`, the one program that
//! links OpenCV's capture module). A test binary of its own: linking the
//! writer costs each of its processes a tenth of a second to start, which
//! the integration suite's hundreds of processes do not pay.

use assert_cmd::Command;
use ballstriker::profile;
use ballstriker::sim::camera::simulate_launches;
use ballstriker::vision::source::{open_input, FrameSource};
use opencv::core::{Mat, Scalar, CV_8UC3};
use opencv::prelude::*;
use serde_json::Value;
use std::path::Path;

fn frame(level: f64) -> Mat {
    Mat::new_rows_cols_with_default(48, 64, CV_8UC3, Scalar::all(level)).unwrap()
}

fn level(m: &Mat) -> u8 {
    m.at_2d::<opencv::core::Vec3b>(0, 0).unwrap()[0]
}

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
    serde_json::from_str(&String::from_utf8(o.stdout.clone()).unwrap()).unwrap()
}

/// `frames` written to `path` with the codec `cc` at `rate_hz`.
fn write_video(path: &Path, cc: [char; 4], rate_hz: f64, frames: impl IntoIterator<Item = Mat>) {
    let fourcc = opencv::videoio::VideoWriter::fourcc(cc[0], cc[1], cc[2], cc[3]).unwrap();
    let mut frames = frames.into_iter().peekable();
    let first = frames.peek().expect("a video of no frames");
    let size = opencv::core::Size::new(first.cols(), first.rows());
    let mut w =
        opencv::videoio::VideoWriter::new(path.to_str().unwrap(), fourcc, rate_hz, size, true)
            .unwrap();
    assert!(
        w.is_opened().unwrap(),
        "this OpenCV cannot write {cc:?} to {path:?}"
    );
    for f in frames {
        w.write(&f).unwrap();
    }
    w.release().unwrap();
}

/// Twelve frames of rising grey as an MJPG AVI at 25 fps.
fn write_avi(path: &Path) {
    write_video(
        path,
        ['M', 'J', 'P', 'G'],
        25.0,
        (0..12).map(|i| frame(f64::from(i) * 20.0)),
    );
}

/// A camera folder's reader and a video's share one frame stream: a
/// helper that cannot be found, or a file it cannot open, is a clear error
/// naming the file, and a video's last frame ends the source.
#[test]
fn a_missing_helper_or_a_file_that_is_not_a_video_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let clip = dir.path().join("clip.avi");
    write_avi(&clip);
    let o = bin()
        .env("BALLSTRIKER_CAPTURE", "/no/such/ballstriker-capture")
        .args(["vision", "--input"])
        .arg(&clip)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("clip.avi") && err.contains("cannot start /no/such/ballstriker-capture"),
        "{err}"
    );
    let junk = dir.path().join("junk.mp4");
    std::fs::write(&junk, b"not a video at all").unwrap();
    let o = bin()
        .args(["vision", "--input"])
        .arg(&junk)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("junk.mp4") && err.lines().count() == 1,
        "{err}"
    );
    // Past the end: the end again, not an error.
    let p = profile::parse(profile::EMBEDDED_DEFAULT, "t")
        .unwrap()
        .profile;
    let mut src = open_input(clip.to_str().unwrap(), None, &p.camera).unwrap();
    assert_eq!(src.frame_size_px(), Some((64, 48)));
    while src.next_frame().unwrap().is_some() {}
    assert!(src.next_frame().unwrap().is_none());
}

#[test]
fn video_file_round_trip() {
    let p = profile::parse(profile::EMBEDDED_DEFAULT, "t")
        .unwrap()
        .profile;
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("clip.avi");
    write_avi(&path);
    let mut src = open_input(path.to_str().unwrap(), None, &p.camera).unwrap();
    assert!((src.nominal_period_s().unwrap() - 0.04).abs() < 1e-9);
    let mut n = 0;
    while let Some(f) = src.next_frame().unwrap() {
        assert_eq!(f.index, n);
        assert!((f.t_s - n as f64 * 0.04).abs() < 1e-9);
        assert_eq!((f.image.cols(), f.image.rows()), (64, 48));
        // JPEG is lossy, but a flat grey survives within a few levels.
        assert!((i32::from(level(&f.image)) - (n as i32) * 20).abs() <= 4);
        n += 1;
    }
    assert_eq!(n, 12);
    // Timestamps are for image folders only.
    assert!(open_input(path.to_str().unwrap(), Some(Path::new("ts.csv")), &p.camera).is_err());
}

#[test]
fn video_frame_times_come_from_the_container() {
    use ballstriker::vision::source::VideoFileSource;
    let dir = tempfile::tempdir().unwrap();
    for (name, cc, rate) in [
        ("clip.mp4", ['m', 'p', '4', 'v'], 30.0),
        ("clip.avi", ['M', 'J', 'P', 'G'], 12.5),
    ] {
        let path = dir.path().join(name);
        write_video(&path, cc, rate, (0..10).map(|i| frame(f64::from(i) * 20.0)));
        // A fallback rate far from the file's: the times must not come from it.
        let mut src = VideoFileSource::open(&path, 1000.0).unwrap();
        let mut times = Vec::new();
        while let Some(f) = src.next_frame().unwrap() {
            times.push(f.t_s);
        }
        assert_eq!(times.len(), 10, "{name}");
        assert_eq!(src.stamp_fallbacks, 0, "{name}: {times:?}");
        for (i, t) in times.iter().enumerate() {
            assert!(
                (t - i as f64 / rate).abs() < 1e-3,
                "{name}: frame {i} at {t}"
            );
        }
    }
}

#[test]
fn vision_on_an_mp4_learns_its_background_and_takes_the_containers_times() {
    let p = profile::parse(profile::EMBEDDED_DEFAULT, "t")
        .unwrap()
        .profile;
    let sims = simulate_launches(&p, 1, 33).unwrap();
    let sim = &sims[0];
    let dir = tempfile::tempdir().unwrap();
    let clip = dir.path().join("launch.mp4");
    let n = sim.camera.view().config.frames;
    write_video(
        &clip,
        ['m', 'p', '4', 'v'],
        p.camera.frame_rate_hz,
        (0..n).map(|i| sim.camera.render(i).unwrap().0),
    );
    let o = bin()
        .args(["--json", "vision", "--input"])
        .arg(&clip)
        .output()
        .unwrap();
    let j = json_of(&o);
    assert_eq!(j["detector"], "adaptive");
    assert_eq!(j["background"], "learnt from the input");
    assert_eq!(j["frames"].as_u64(), Some(n));
    let dets = j["detections"].as_array().unwrap();
    let in_view: Vec<u64> = (0..n)
        .filter(|&i| sim.camera.view().truth_at(i).fully_in_view)
        .collect();
    let missed: Vec<u64> = in_view
        .iter()
        .copied()
        .filter(|&i| !dets.iter().any(|d| d["frame"].as_u64() == Some(i)))
        .collect();
    // A lossy codec, no background taken with the ball away: still nearly
    // every frame with the ball wholly in view (over seeds 1–7 and 33, at
    // most 2 of 37 missed).
    assert!(
        in_view.len() >= 30 && missed.len() <= 2,
        "missed {missed:?} of {} in view",
        in_view.len()
    );
    // Frame times are the container's: frame k at k / 30 s.
    for d in dets {
        let k = d["frame"].as_f64().unwrap();
        let t = d["t_s"].as_f64().unwrap();
        assert!(
            (t - k / p.camera.frame_rate_hz).abs() < 1e-3,
            "frame {k} at {t}"
        );
    }
    let v0 = j["launch"]["v0_mps"].as_f64().unwrap();
    let truth = sim.launch.vertical_speed_mps();
    assert!(((v0 - truth) / truth).abs() < 0.02, "v0 {v0} vs {truth}");
}
