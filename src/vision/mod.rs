//! The vision subsystem: where frames come from (webcam, video file, image
//! folder, or a simulated camera that renders the ball as the rig's webcam
//! would see it), the ball detector (threshold, particles, filtering by size
//! and orientation), pixel-to-world calibration (two-point ruler, dot grid
//! with lens distortion, or the profile's camera geometry), the drag-model
//! track fit that gives the launch speed and launch time, frame saving for
//! review, and a worker thread that runs the whole pipeline for the console.

pub mod calib;
pub mod camera;
pub mod capture;
pub mod detect;
pub mod frame_file;
pub mod image_io;
pub mod observe;
pub mod saver;
pub mod source;
pub mod track;
pub mod two_input;
pub mod two_view;
pub mod worker;

use opencv::core::Mat;
use std::path::PathBuf;
use thiserror::Error;

/// One captured frame.
#[derive(Debug)]
pub struct Frame {
    /// The picture, 8-bit BGR (`CV_8UC3`).
    pub image: Mat,
    /// Capture timestamp, seconds (the source's clock: host clock for a
    /// camera, file time for a video or image folder, simulated host clock
    /// for the simulated camera).
    pub t_s: f64,
    /// Frame number from the start of the source (gaps mean lost frames).
    pub index: u64,
}

/// Everything that can go wrong in the vision subsystem.
#[derive(Debug, Error)]
pub enum VisionError {
    #[error("camera {device}: no such device")]
    CameraNotFound { device: String },
    #[error("camera {device}: permission denied (fix: add yourself to the video group, `sudo usermod -aG video $USER`, then log in again)")]
    CameraPermission { device: String },
    #[error("camera {device}: device busy: another program holds it (close it, or find it with `fuser {device}`)")]
    CameraBusy { device: String },
    #[error("camera {device}: cannot open: {reason}")]
    CameraOpen { device: String, reason: String },
    #[error("camera {device}: no frame within {timeout_s} s")]
    CameraTimeout { device: String, timeout_s: f64 },
    #[error("{}: no such file or folder", path.display())]
    NotFound { path: PathBuf },
    #[error("{}: cannot read: {reason}", path.display())]
    Unreadable { path: PathBuf, reason: String },
    /// A frame file refused before (or instead of) decoding: not a regular
    /// file, a header that cannot be right, the wrong size or depth for
    /// the camera.
    #[error("{}: {message}", path.display())]
    Frame { path: PathBuf, message: String },
    #[error("{}: no images in folder (looked for png, jpg, jpeg, bmp, tif, tiff, ppm, pgm)", path.display())]
    EmptyFolder { path: PathBuf },
    #[error("{}:{line}: {message}", path.display())]
    Timestamps {
        path: PathBuf,
        line: u64,
        message: String,
    },
    #[error("{}: {message}", path.display())]
    TimestampsMissing { path: PathBuf, message: String },
    #[error("frame {index}: {message}")]
    BadFrame { index: u64, message: String },
    #[error("{field}: {message}")]
    Config {
        field: &'static str,
        message: String,
    },
    #[error("calibration: {0}")]
    Calibration(String),
    #[error("{}: calibration file: {reason}", path.display())]
    CalibrationFile { path: PathBuf, reason: String },
    #[error("calibration '{name}' not found (looked for {looked})")]
    CalibrationNotFound { name: String, looked: String },
    #[error("track fit: {0}")]
    Fit(String),
    #[error("opencv: {0}")]
    OpenCv(String),
    #[error("{}: cannot write: {reason}", path.display())]
    Write { path: PathBuf, reason: String },
    /// The caller's progress report asked the run to stop.
    #[error("stopped after {done} of {of} launches")]
    Stopped { done: u32, of: u32 },
}

/// What a long run's progress report answers after each step: go on, or
/// stop there (`std::ops::ControlFlow::Break`).
pub type Progress<'a> = &'a mut dyn FnMut(u32, u32) -> std::ops::ControlFlow<()>;

/// A progress report that never stops the run.
pub fn never_stop(_done: u32, _of: u32) -> std::ops::ControlFlow<()> {
    std::ops::ControlFlow::Continue(())
}

impl From<opencv::Error> for VisionError {
    fn from(e: opencv::Error) -> Self {
        VisionError::OpenCv(e.message)
    }
}

pub use calib::{Calibration, Intrinsics, PlaneCamera};
pub use detect::{Detection, Detector, DetectorConfig, FrameStats};
pub use saver::FrameSaver;
pub use source::FrameSource;
pub use track::{LaunchFit, TimestampModel, Tracker};
pub use worker::{VisionWorker, WorkerMessage};
