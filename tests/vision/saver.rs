//! The frame saver: a full queue drops (and counts) frames instead of
//! blocking the pipeline; saved PNGs carry the drawn detection.

use ballstriker::vision::detect::{Detection, RectPx};
use ballstriker::vision::saver::{FrameSaver, FrameSink};
use ballstriker::vision::VisionError;
use crossbeam_channel::{bounded, Receiver};
use opencv::core::{Mat, Scalar, Vec3b, CV_8UC3};
use opencv::prelude::*;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

fn detection() -> Detection {
    Detection {
        x_px: 100.0,
        y_px: 60.0,
        top_y_px: 51.0,
        bbox_px: RectPx {
            x: 96,
            y: 51,
            width: 8,
            height: 18,
        },
        area_px: 120.0,
        elongation: 2.2,
        tilt_deg: 0.5,
        streak_px: 10.0,
        score: -0.1,
        x_m: 0.0,
        y_m: 1.0,
        top_m: 1.05,
    }
}

fn image() -> Mat {
    Mat::new_rows_cols_with_default(120, 200, CV_8UC3, Scalar::all(10.0)).unwrap()
}

/// A sink that says when it has taken a frame, then cannot write until the
/// test opens its gate.
struct GatedSink {
    taken: crossbeam_channel::Sender<u64>,
    gate: Receiver<()>,
    written: Arc<AtomicU64>,
}

impl FrameSink for GatedSink {
    fn write(&mut self, index: u64, _image: Mat, _d: &Detection) -> Result<(), VisionError> {
        let _ = self.taken.send(index);
        // Blocks until the gate's sender is dropped.
        let _ = self.gate.recv();
        self.written.fetch_add(1, Ordering::SeqCst);
        Ok(())
    }
}

#[test]
fn a_full_queue_drops_frames_instead_of_blocking() {
    let (open, gate) = bounded::<()>(0);
    let (taken_tx, taken) = crossbeam_channel::unbounded::<u64>();
    let written = Arc::new(AtomicU64::new(0));
    let mut saver = FrameSaver::with_sink(
        GatedSink {
            taken: taken_tx,
            gate,
            written: Arc::clone(&written),
        },
        2,
    );
    // Rebound after the saver, so it is dropped first: a failing assertion
    // below then releases the writer instead of deadlocking the unwind
    // (the saver's drop joins its writer, which waits on this gate).
    let open = open;
    let img = image();
    let d = detection();
    // The writer takes the first frame and is stuck on it (wait until it
    // has, so the test does not depend on when its thread runs): the queue
    // then holds 2 more, and the rest are dropped at once (if `offer`
    // blocked, this test would hang).
    assert!(saver.offer(0, &img, &d));
    assert_eq!(
        taken.recv_timeout(std::time::Duration::from_secs(60)),
        Ok(0)
    );
    let accepted = 1 + (1..25).filter(|&i| saver.offer(i, &img, &d)).count() as u64;
    assert_eq!(accepted, 3);
    assert_eq!(saver.dropped(), 25 - accepted);
    // Handing over a frame without a copy drops the same way.
    assert!(!saver.offer_owned(99, img.clone(), &d));
    assert_eq!(saver.dropped(), 26 - accepted);
    assert_eq!(written.load(Ordering::SeqCst), 0);
    drop(open);
    let stats = saver.finish();
    assert_eq!(stats.offered, 26);
    assert_eq!(stats.saved, accepted);
    assert_eq!(stats.dropped, 26 - accepted);
    assert_eq!(stats.saved + stats.dropped, stats.offered);
    assert_eq!(written.load(Ordering::SeqCst), accepted);
}

#[test]
fn png_saver_writes_frames_with_the_detection_drawn() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("review");
    let mut saver = FrameSaver::spawn(&out, 8).unwrap();
    let img = image();
    for i in [3u64, 7] {
        assert!(saver.offer(i, &img, &detection()));
    }
    let stats = saver.finish();
    assert_eq!((stats.saved, stats.dropped, stats.errors), (2, 0, 0));
    let path = out.join("frame_000007.png");
    let back =
        ballstriker::vision::image_io::read(&path, ballstriker::vision::image_io::Pixels::Color)
            .unwrap();
    assert_eq!((back.cols(), back.rows()), (200, 120));
    // The rectangle (green) two pixels outside the particle's box.
    let edge = back.at_2d::<Vec3b>(49, 100).unwrap();
    assert_eq!((edge[0], edge[1], edge[2]), (0, 255, 0));
    // The centroid (red).
    let c = back.at_2d::<Vec3b>(60, 100).unwrap();
    assert_eq!((c[0], c[1], c[2]), (0, 0, 255));
    // The original frame was not drawn on.
    assert_eq!(img.at_2d::<Vec3b>(60, 100).unwrap()[1], 10);
    assert!(out.join("frame_000003.png").is_file());
}

#[test]
fn unwritable_folder_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("a_file");
    std::fs::write(&file, "x").unwrap();
    assert!(matches!(
        FrameSaver::spawn(&file.join("sub"), 4),
        Err(VisionError::Write { .. })
    ));
}
