use super::*;
use std::path::Path;

fn req() -> CameraRequest {
    CameraRequest {
        width_px: 640,
        height_px: 480,
        frame_rate_hz: 30.0,
        exposure_s: Some(0.008),
        pixel_format: Some("MJPG".into()),
        buffer_frames: 1,
        timeout_s: 5.0,
        latency_s: 0.03,
    }
}

#[test]
fn ioctl_numbers_match_the_kernel_headers() {
    // From linux/videodev2.h as compiled on x86_64 / aarch64.
    assert_eq!(VIDIOC_QUERYCAP, 0x8068_5600);
    assert_eq!(VIDIOC_ENUM_FMT, 0xc040_5602);
    assert_eq!(VIDIOC_ENUM_FRAMESIZES, 0xc02c_564a);
    assert_eq!(VIDIOC_ENUM_FRAMEINTERVALS, 0xc034_564b);
}

#[test]
fn fourcc_round_trips() {
    let c = fourcc_code("MJPG").unwrap();
    assert_eq!(c, 0x4750_4A4D);
    assert_eq!(fourcc_string(c).as_deref(), Some("MJPG"));
    assert_eq!(fourcc_string(0), None);
    assert_eq!(fourcc_code("MJP"), None);
    assert_eq!(
        fourcc_string(fourcc_code("Y16 ").unwrap()).as_deref(),
        Some("Y16")
    );
}

#[test]
fn a_camera_that_grants_everything_matches() {
    let rb = Readback {
        width_px: Some(640.0),
        height_px: Some(480.0),
        frame_rate_hz: Some(30.0),
        fourcc: Some(f64::from(fourcc_code("MJPG").unwrap())),
        exposure_raw: Some(80.0),
        buffer_frames: Some(1.0),
        buffer_set_ok: true,
    };
    let g = CameraGrant::from_readback("/dev/video0", &req(), &rb);
    assert!(g.properties.iter().all(|p| p.matched), "{g:?}");
    assert_eq!(g.buffer, BufferPolicy::Shallow { frames: 1 });
    assert_eq!(g.frame_rate_hz, 30.0);
}

#[test]
fn a_camera_that_substitutes_is_reported_as_differing() {
    // A QuickCam that only does YUYV at 320x240, 15 Hz, no exposure control.
    let rb = Readback {
        width_px: Some(320.0),
        height_px: Some(240.0),
        frame_rate_hz: Some(15.0),
        fourcc: Some(f64::from(fourcc_code("YUYV").unwrap())),
        exposure_raw: Some(-1.0),
        buffer_frames: Some(4.0),
        buffer_set_ok: false,
    };
    let g = CameraGrant::from_readback("/dev/video0", &req(), &rb);
    let by = |n: &str| {
        g.properties
            .iter()
            .find(|p| p.property == n)
            .unwrap()
            .clone()
    };
    assert!(!by("width_px").matched);
    assert_eq!(by("width_px").granted, "320");
    assert_eq!(by("pixel_format").granted, "YUYV");
    assert_eq!(by("exposure_s").granted, "not reported");
    assert!(!by("exposure_s").matched);
    assert_eq!(g.frame_rate_hz, 15.0);
    assert_eq!(g.buffer, BufferPolicy::GrabDrain { max_drain: 3 });
    let t = g.text();
    assert!(t.contains("differs") && t.contains("grab-drain"), "{t}");
}

#[test]
fn buffer_policy_follows_the_readback() {
    assert_eq!(
        BufferPolicy::from_readback(1, true, Some(1.0)),
        BufferPolicy::Shallow { frames: 1 }
    );
    // Accepted, but the driver kept more: drain.
    assert_eq!(
        BufferPolicy::from_readback(1, true, Some(5.0)),
        BufferPolicy::GrabDrain { max_drain: 4 }
    );
    // Not reported at all: drain OpenCV's default depth.
    assert_eq!(
        BufferPolicy::from_readback(1, false, Some(0.0)),
        BufferPolicy::GrabDrain {
            max_drain: DEFAULT_DRAIN_FRAMES - 1
        }
    );
    let p = BufferPolicy::GrabDrain { max_drain: 3 };
    let period = 1.0 / 30.0;
    assert!(p.should_drain(0.001, period, 0), "a 1 ms grab was queued");
    assert!(
        !p.should_drain(0.030, period, 0),
        "a full-period grab is fresh"
    );
    assert!(!p.should_drain(0.001, period, 3), "bounded");
    assert!(!BufferPolicy::Shallow { frames: 1 }.should_drain(0.0, period, 0));
}

#[test]
fn timestamps_prefer_a_plausible_driver_stamp() {
    let epoch = 1000.0;
    // Driver says the frame was exposed at monotonic 1002.480 s; it
    // arrived 2.5 s after the epoch: 20 ms old.
    let (t, s) = frame_time_s(Some(1_002_480.0), 2.5, epoch, 0.03);
    assert_eq!(s, StampSource::Driver);
    assert!((t - 2.48).abs() < 1e-9);
    // No stamp (or 0 before the first capture): arrival minus latency.
    let (t, s) = frame_time_s(Some(0.0), 2.5, epoch, 0.03);
    assert_eq!(s, StampSource::ArrivalMinusLatency);
    assert!((t - 2.47).abs() < 1e-9);
    assert_eq!(
        frame_time_s(None, 2.5, epoch, 0.03).1,
        StampSource::ArrivalMinusLatency
    );
    // A stamp from the future or another clock (wall time) is not believed.
    assert_eq!(
        frame_time_s(Some(1_003_000.0), 2.5, epoch, 0.03).1,
        StampSource::ArrivalMinusLatency
    );
    assert_eq!(
        frame_time_s(Some(1.7e12), 2.5, epoch, 0.03).1,
        StampSource::ArrivalMinusLatency
    );
}

#[test]
fn open_errors_are_classified_from_errno() {
    assert_eq!(classify_errno(libc::ENOENT), OpenFault::NotFound);
    assert_eq!(classify_errno(libc::ENODEV), OpenFault::NotFound);
    assert_eq!(classify_errno(libc::EACCES), OpenFault::PermissionDenied);
    assert_eq!(classify_errno(libc::EPERM), OpenFault::PermissionDenied);
    assert_eq!(classify_errno(libc::EBUSY), OpenFault::Busy);
    assert_eq!(classify_errno(libc::EIO), OpenFault::Other(libc::EIO));
    let e = fault_error("/dev/video0", OpenFault::PermissionDenied).to_string();
    assert!(e.contains("video") && e.contains("usermod"), "{e}");
    let e = fault_error("/dev/video0", OpenFault::Busy).to_string();
    assert!(e.contains("busy"), "{e}");
}

#[test]
fn probing_a_missing_node_says_not_found() {
    assert_eq!(
        probe_node(Path::new("/dev/video-none-here-77")),
        Err(OpenFault::NotFound)
    );
    // A node this user may not read or write (root may open anything).
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } != 0 {
        use std::os::unix::fs::PermissionsExt;
        let f = tempfile::NamedTempFile::new().unwrap();
        std::fs::set_permissions(f.path(), std::fs::Permissions::from_mode(0o000)).unwrap();
        assert_eq!(probe_node(f.path()), Err(OpenFault::PermissionDenied));
    }
}

#[test]
fn camera_names_parse() {
    assert_eq!(
        camera_node("7").unwrap().1,
        std::path::PathBuf::from("/dev/video7")
    );
    assert_eq!(camera_node("/dev/video2").unwrap().0, 2);
    assert_eq!(camera_node("camera:0").unwrap().0, 0);
    assert!(camera_node("-1").is_none());
    assert!(camera_node("/dev/videoX").is_none());
}

#[test]
fn modes_format_as_one_line() {
    let f = vec![FormatModes {
        fourcc: "MJPG".into(),
        description: "Motion-JPEG".into(),
        sizes: vec![FrameSize {
            size: "640x480".into(),
            frame_rates_hz: vec![30.0, 15.0],
        }],
    }];
    assert_eq!(modes_line(&f), "MJPG 640x480@30,15");
    assert_eq!(interval_rate_hz(1, 30), Some(30.0));
    assert_eq!(interval_rate_hz(0, 30), None);
}

/// The clock pair is read between two monotonic reads: whatever the
/// machine does between calls, the offsets agree to well under a
/// millisecond (a naive pair read would carry any preemption between its
/// two reads), and they agree with a file's time set from the wall clock.
#[test]
fn the_realtime_offset_is_bracketed_and_steady() {
    let offsets: Vec<f64> = (0..200)
        .map(|_| super::realtime_minus_monotonic_s())
        .collect();
    let (lo, hi) = offsets
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &o| {
            (a.min(o), b.max(o))
        });
    assert!(hi - lo < 2e-4, "offsets spread {} ms", (hi - lo) * 1e3);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("f");
    std::fs::write(&path, b"x").unwrap();
    let mono_s = super::monotonic_now_s();
    let m = std::fs::metadata(&path).unwrap();
    use std::os::unix::fs::MetadataExt;
    let written_mono_s =
        m.mtime() as f64 + m.mtime_nsec() as f64 * 1e-9 - super::realtime_minus_monotonic_s();
    // The kernel keeps a file's time to its coarse clock (a tick behind).
    assert!(
        (-0.02..=0.001).contains(&(written_mono_s - mono_s)),
        "a file written now reads {} ms off",
        (written_mono_s - mono_s) * 1e3
    );
}
