//! Saving the frames in which the ball was seen, for review (report 2.8.2's
//! open item), without slowing the pipeline: frames go through a bounded
//! channel to a worker thread that draws the detection (rectangle and
//! centroid) and writes a PNG. When the queue is full the frame is dropped
//! and counted; the pipeline never waits.

use super::detect::Detection;
use super::VisionError;
use crossbeam_channel::{bounded, Sender, TrySendError};
use opencv::core::{Mat, Point, Rect, Scalar};
use opencv::prelude::*;
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::thread::JoinHandle;

/// Where saved frames go. The PNG writer is [`PngSink`]; tests and other
/// callers may provide their own.
pub trait FrameSink: Send + 'static {
    fn write(&mut self, index: u64, image: Mat, detection: &Detection) -> Result<(), VisionError>;
}

/// Draw a detection onto a frame: a green rectangle around the particle and
/// a red dot with a cross at its centroid.
pub fn draw_detection(image: &mut Mat, d: &Detection) -> Result<(), VisionError> {
    let b = d.bbox_px;
    opencv::imgproc::rectangle(
        image,
        Rect::new(b.x - 2, b.y - 2, b.width + 4, b.height + 4),
        Scalar::new(0.0, 255.0, 0.0, 0.0),
        1,
        opencv::imgproc::LINE_8,
        0,
    )?;
    let c = Point::new(d.x_px.round() as i32, d.y_px.round() as i32);
    opencv::imgproc::circle(
        image,
        c,
        1,
        Scalar::new(0.0, 0.0, 255.0, 0.0),
        -1,
        opencv::imgproc::LINE_8,
        0,
    )?;
    for (dx, dy) in [(1, 0), (0, 1)] {
        opencv::imgproc::line(
            image,
            Point::new(c.x - 5 * dx, c.y - 5 * dy),
            Point::new(c.x + 5 * dx, c.y + 5 * dy),
            Scalar::new(0.0, 0.0, 255.0, 0.0),
            1,
            opencv::imgproc::LINE_8,
            0,
        )?;
    }
    Ok(())
}

/// Draws the detection and writes `frame_NNNNNN.png` into a folder.
pub struct PngSink {
    dir: PathBuf,
}

impl PngSink {
    pub fn new(dir: &Path) -> Result<Self, VisionError> {
        std::fs::create_dir_all(dir).map_err(|e| VisionError::Write {
            path: dir.into(),
            reason: e.to_string(),
        })?;
        Ok(Self { dir: dir.into() })
    }
}

impl FrameSink for PngSink {
    fn write(
        &mut self,
        index: u64,
        mut image: Mat,
        detection: &Detection,
    ) -> Result<(), VisionError> {
        draw_detection(&mut image, detection)?;
        let path = self.dir.join(format!("frame_{index:06}.png"));
        super::image_io::write(&path, &image).map_err(|reason| VisionError::Write { path, reason })
    }
}

/// Counts at the end of a saving session.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize)]
pub struct SaverStats {
    pub offered: u64,
    pub saved: u64,
    pub dropped: u64,
    pub errors: u64,
    pub first_error: Option<String>,
}

struct Job {
    index: u64,
    image: Mat,
    detection: Detection,
}

#[derive(Default)]
struct SinkTally {
    saved: u64,
    errors: u64,
    first_error: Option<String>,
}

/// The most frames the saver may queue: a queued frame is a whole image
/// (about 1 MB at 640×480), and the queue's slots are allocated up front.
pub const MAX_SAVE_QUEUE: usize = 1024;

/// The saver: a bounded queue in front of a writer thread.
pub struct FrameSaver {
    tx: Option<Sender<Job>>,
    worker: Option<JoinHandle<SinkTally>>,
    offered: u64,
    dropped: u64,
}

impl FrameSaver {
    /// Save PNGs into `dir` (created if needed), queueing at most `capacity` frames.
    /// The queue holds 1 to [`MAX_SAVE_QUEUE`] frames.
    pub fn spawn(dir: &Path, capacity: usize) -> Result<Self, VisionError> {
        if !(1..=MAX_SAVE_QUEUE).contains(&capacity) {
            return Err(VisionError::Config {
                field: "save queue",
                message: format!(
                    "must be 1..={MAX_SAVE_QUEUE} frames (each queued frame is a full image in memory), got {capacity}"
                ),
            });
        }
        Ok(Self::with_sink(PngSink::new(dir)?, capacity))
    }

    /// Save through any sink (the capacity is clamped to 1..=[`MAX_SAVE_QUEUE`]).
    pub fn with_sink<S: FrameSink>(mut sink: S, capacity: usize) -> Self {
        let (tx, rx) = bounded::<Job>(capacity.clamp(1, MAX_SAVE_QUEUE));
        let worker = std::thread::Builder::new()
            .name("vision-saver".into())
            .spawn(move || {
                let mut tally = SinkTally::default();
                for job in rx {
                    match sink.write(job.index, job.image, &job.detection) {
                        Ok(()) => tally.saved += 1,
                        Err(e) => {
                            tally.errors += 1;
                            tally.first_error.get_or_insert_with(|| e.to_string());
                        }
                    }
                }
                tally
            })
            .ok();
        Self {
            tx: Some(tx),
            worker,
            offered: 0,
            dropped: 0,
        }
    }

    /// Offer a frame for saving. Never blocks: returns false (and counts a
    /// drop) when the queue is full. The frame is copied only when there is room.
    pub fn offer(&mut self, index: u64, image: &Mat, detection: &Detection) -> bool {
        self.offered += 1;
        let Some(tx) = self.tx.as_ref().filter(|_| self.worker.is_some()) else {
            self.dropped += 1;
            return false;
        };
        if tx.is_full() {
            self.dropped += 1;
            return false;
        }
        let Ok(copy) = image.try_clone() else {
            self.dropped += 1;
            return false;
        };
        match tx.try_send(Job {
            index,
            image: copy,
            detection: *detection,
        }) {
            Ok(()) => true,
            Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) => {
                self.dropped += 1;
                false
            }
        }
    }

    /// Like [`FrameSaver::offer`], for a frame the caller no longer needs:
    /// no copy at all.
    pub fn offer_owned(&mut self, index: u64, image: Mat, detection: &Detection) -> bool {
        self.offered += 1;
        let sent = match self.tx.as_ref().filter(|_| self.worker.is_some()) {
            Some(tx) => tx
                .try_send(Job {
                    index,
                    image,
                    detection: *detection,
                })
                .is_ok(),
            None => false,
        };
        if !sent {
            self.dropped += 1;
        }
        sent
    }

    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    pub fn offered(&self) -> u64 {
        self.offered
    }

    /// Close the queue, wait for the writer to finish what was queued.
    pub fn finish(mut self) -> SaverStats {
        self.tx = None;
        let tally = self
            .worker
            .take()
            .and_then(|w| w.join().ok())
            .unwrap_or_default();
        SaverStats {
            offered: self.offered,
            saved: tally.saved,
            dropped: self.dropped,
            errors: tally.errors,
            first_error: tally.first_error,
        }
    }
}

impl Drop for FrameSaver {
    fn drop(&mut self) {
        self.tx = None;
        if let Some(w) = self.worker.take() {
            let _ = w.join();
        }
    }
}
