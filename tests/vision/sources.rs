//! Frame sources: an image folder (sorted by name) with and without a
//! timestamps CSV, bad CSV rows named by line, unreadable paths, a video file
//! written and read back, and a camera that is not there.

use ballstriker::profile;
use ballstriker::vision::source::{
    open_input, read_timestamps, CameraRequest, CameraSource, FrameSource, ImageFolderSource,
};
use ballstriker::vision::VisionError;
use opencv::core::{Mat, Scalar, CV_8UC3};
use opencv::prelude::*;
use std::path::Path;

fn frame(level: f64) -> Mat {
    Mat::new_rows_cols_with_default(48, 64, CV_8UC3, Scalar::all(level)).unwrap()
}

fn write_png(path: &Path, level: f64) {
    ballstriker::vision::image_io::write(path, &frame(level)).unwrap();
}

/// Five frames whose names sort differently from their creation order; the
/// grey level tells which is which.
fn folder() -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    for (name, level) in [
        ("f_03.png", 30.0),
        ("f_00.png", 0.0),
        ("f_04.png", 40.0),
        ("f_01.png", 10.0),
        ("f_02.png", 20.0),
    ] {
        write_png(&dir.path().join(name), level);
    }
    std::fs::write(dir.path().join("notes.txt"), "not an image").unwrap();
    dir
}

fn level(m: &Mat) -> u8 {
    m.at_2d::<opencv::core::Vec3b>(0, 0).unwrap()[0]
}

#[test]
fn folder_is_read_in_name_order_at_the_profile_rate() {
    let dir = folder();
    let mut src = ImageFolderSource::open(dir.path(), None, 30.0).unwrap();
    assert_eq!(src.len(), 5);
    let mut seen = Vec::new();
    while let Some(f) = src.next_frame().unwrap() {
        assert!((f.t_s - f.index as f64 / 30.0).abs() < 1e-12);
        seen.push(level(&f.image));
    }
    assert_eq!(seen, vec![0, 10, 20, 30, 40]);
}

#[test]
fn folder_with_timestamps_csv() {
    let dir = folder();
    let csv = dir.path().join("ts.csv");
    std::fs::write(
        &csv,
        "frame,t_s\n0,10.000\n1,10.034\n2,10.066\n3,10.101\n4,10.133\n",
    )
    .unwrap();
    let mut src = ImageFolderSource::open(dir.path(), Some(&csv), 30.0).unwrap();
    let mut t = Vec::new();
    while let Some(f) = src.next_frame().unwrap() {
        t.push(f.t_s);
    }
    assert_eq!(t, vec![10.000, 10.034, 10.066, 10.101, 10.133]);
    // Rows in any order are fine.
    std::fs::write(
        &csv,
        "frame,t_s\n4,10.133\n0,10.000\n2,10.066\n1,10.034\n3,10.101\n",
    )
    .unwrap();
    let rows = read_timestamps(&csv).unwrap();
    assert_eq!((rows[0].frame, rows[0].t_s, rows[0].line), (0, 10.000, 3));
    assert_eq!((rows[4].frame, rows[4].t_s, rows[4].line), (4, 10.133, 2));
}

fn csv_error(body: &str) -> (u64, String) {
    let dir = folder();
    let csv = dir.path().join("ts.csv");
    std::fs::write(&csv, body).unwrap();
    match ImageFolderSource::open(dir.path(), Some(&csv), 30.0) {
        Err(e @ VisionError::Timestamps { .. }) => {
            let VisionError::Timestamps { line, .. } = &e else {
                unreachable!()
            };
            (*line, e.to_string())
        }
        Err(e @ VisionError::TimestampsMissing { .. }) => (0, e.to_string()),
        Err(e) => panic!("wrong error: {e}"),
        Ok(_) => panic!("accepted a bad CSV: {body:?}"),
    }
}

#[test]
fn bad_timestamp_rows_are_errors_naming_the_line() {
    let (line, msg) = csv_error("frame,t_s\n0,0.0\n1,0.033\n2,zero\n3,0.1\n4,0.13\n");
    assert_eq!(line, 4, "{msg}");
    assert!(msg.contains(":4:") && msg.contains("zero"), "{msg}");

    let (line, msg) = csv_error("frame,t_s\n0,0.0\n-1,0.033\n");
    assert_eq!(line, 3, "{msg}");

    let (line, msg) = csv_error("frame,t_s\n0,0.0\n1,0.033,7\n");
    assert_eq!(line, 3, "{msg}");
    assert!(msg.contains("2 fields"), "{msg}");

    // Header required.
    let (line, msg) = csv_error("0,0.0\n1,0.033\n2,0.066\n3,0.1\n4,0.13\n");
    assert_eq!(line, 1, "{msg}");
    assert!(msg.contains("header"), "{msg}");

    // Time going backwards names the later row.
    let (line, msg) = csv_error("frame,t_s\n0,0.0\n1,0.033\n2,0.020\n3,0.1\n4,0.13\n");
    assert_eq!(line, 4, "{msg}");

    // The same frame twice.
    let (line, msg) = csv_error("frame,t_s\n0,0.0\n1,0.033\n1,0.05\n");
    assert_eq!(line, 4, "{msg}");
    assert!(msg.contains("twice"), "{msg}");

    // A frame the folder does not have, and a frame without a time.
    let (line, msg) = csv_error("frame,t_s\n0,0.0\n1,0.03\n2,0.06\n3,0.1\n4,0.13\n9,0.3\n");
    assert_eq!(line, 7, "{msg}");
    assert!(msg.contains("frame 9"), "{msg}");
    let (_, msg) = csv_error("frame,t_s\n0,0.0\n1,0.03\n2,0.06\n4,0.13\n");
    assert!(msg.contains("no row for frame 3"), "{msg}");
}

#[test]
fn unreadable_paths_are_errors() {
    let p = profile::parse(profile::EMBEDDED_DEFAULT, "t")
        .unwrap()
        .profile;
    let missing = open_input("/no/such/place/frames", None, &p.camera);
    assert!(matches!(missing, Err(VisionError::NotFound { .. })));

    let empty = tempfile::tempdir().unwrap();
    let r = open_input(empty.path().to_str().unwrap(), None, &p.camera);
    assert!(matches!(r, Err(VisionError::EmptyFolder { .. })));

    // A file that is not a video.
    let junk = empty.path().join("clip.avi");
    std::fs::write(&junk, b"this is not a video at all").unwrap();
    let r = open_input(junk.to_str().unwrap(), None, &p.camera);
    assert!(
        matches!(r, Err(VisionError::Unreadable { .. })),
        "{:?}",
        r.err()
    );

    // An image file OpenCV cannot decode: the error names it when it is read.
    let dir = folder();
    std::fs::write(dir.path().join("f_02.png"), b"garbage").unwrap();
    let mut src = ImageFolderSource::open(dir.path(), None, 30.0).unwrap();
    assert!(src.next_frame().unwrap().is_some());
    assert!(src.next_frame().unwrap().is_some());
    match src.next_frame() {
        Err(e @ VisionError::Unreadable { .. }) => {
            assert!(e.to_string().contains("f_02.png"), "{e}")
        }
        other => panic!("expected an unreadable image, got {other:?}"),
    }

    // A timestamps CSV that is not there.
    let r = ImageFolderSource::open(folder().path(), Some(Path::new("/no/such/ts.csv")), 30.0);
    assert!(matches!(r, Err(VisionError::NotFound { .. })));
}

#[test]
fn a_missing_camera_is_a_typed_error() {
    let req = CameraRequest {
        width_px: 640,
        height_px: 480,
        frame_rate_hz: 30.0,
        exposure_s: None,
        pixel_format: Some("MJPG".into()),
        buffer_frames: 1,
        timeout_s: 1.0,
        latency_s: 0.03,
    };
    for dev in ["/dev/video97", "camera:97", "/dev/videoX"] {
        match CameraSource::open(dev, req.clone()) {
            Err(e @ VisionError::CameraNotFound { .. }) => assert!(e.to_string().contains(dev)),
            Err(e) => panic!("{dev}: wrong error {e}"),
            Ok(_) => panic!("{dev}: opened a camera that is not there"),
        }
    }
    let p = profile::parse(profile::EMBEDDED_DEFAULT, "t")
        .unwrap()
        .profile;
    assert!(matches!(
        open_input("/dev/video97", None, &p.camera),
        Err(VisionError::CameraNotFound { .. })
    ));
}
