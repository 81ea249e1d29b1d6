//! The vision pipeline's one step from a frame to what the rest of the
//! program may use of it: the detector finds the ball, the calibration puts
//! it on the camera's plane in metres, and the camera's rolling shutter
//! gives the ball's row its own time. The console's worker, the strike's
//! cameras (live and simulated) and the calibrations that track launches
//! all take their observations from [`FrameObserver::observe`]; a
//! detection crosses from vision to the strike only as an [`Observation`].

use super::calib::Calibration;
use super::detect::{DetectOutcome, Detector};
use super::VisionError;
use opencv::core::Mat;
use opencv::prelude::*;
use serde::Serialize;

/// What the camera gave for one frame: its stamp and, when the ball was
/// found, its position in the camera's plane (across the image and up).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Observation {
    pub index: u64,
    pub t_s: f64,
    pub ball: Option<(f64, f64)>,
    /// With a rolling shutter, how much after the frame's middle row the
    /// row of the ball's centroid was exposed (the profile's
    /// `camera.readout_s`, [`crate::profile::row_delay_s`]), s: the
    /// detection's time is its frame's plus this. 0 without a detection.
    pub row_delay_s: f64,
}

/// One frame observed: the observation and the detector's own outcome (its
/// pixels and statistics, for panes, scores and saved frames).
#[derive(Debug, Clone)]
pub struct Observed {
    pub observation: Observation,
    pub outcome: DetectOutcome,
}

/// A detector with its calibration and the camera's readout time.
pub struct FrameObserver {
    detector: Detector,
    calibration: Calibration,
    readout_s: f64,
    follow: bool,
}

impl FrameObserver {
    /// Each frame searched on its own (the whole band): frames taken out of
    /// order, or by several observers in turn, as the strike's are.
    pub fn new(detector: Detector, calibration: Calibration, readout_s: f64) -> Self {
        Self {
            detector,
            calibration,
            readout_s,
            follow: false,
        }
    }

    /// A stream's frames in order: the adaptive detector searches where the
    /// ball's image track says it will be ([`Detector::detect_frame`]).
    pub fn following(mut self) -> Self {
        self.follow = true;
        self
    }

    /// Frame `index`, stamped `t_s`, observed.
    pub fn observe(&mut self, image: &Mat, index: u64, t_s: f64) -> Result<Observed, VisionError> {
        let outcome = if self.follow {
            self.detector
                .detect_frame(image, index, &self.calibration)?
        } else {
            self.detector.detect(image, &self.calibration)?
        };
        let rows = u32::try_from(image.rows()).unwrap_or(0);
        let (ball, row_delay_s) = outcome.detection.as_ref().map_or((None, 0.0), |d| {
            (
                Some((d.x_m, d.y_m)),
                crate::profile::row_delay_s(self.readout_s, rows, d.y_px),
            )
        });
        Ok(Observed {
            observation: Observation {
                index,
                t_s,
                ball,
                row_delay_s,
            },
            outcome,
        })
    }

    /// The detector's first-use allocations for `width_px`×`height_px`
    /// frames, made before the first timed frame.
    pub fn warm_up(&mut self, width_px: i32, height_px: i32) -> Result<(), VisionError> {
        self.detector
            .warm_up(width_px, height_px, &self.calibration)
    }

    pub fn detector(&self) -> &Detector {
        &self.detector
    }

    pub fn detector_mut(&mut self) -> &mut Detector {
        &mut self.detector
    }

    pub fn calibration(&self) -> &Calibration {
        &self.calibration
    }

    /// The detector back (to keep what it learnt for the next launch).
    pub fn into_detector(self) -> Detector {
        self.detector
    }
}
