//! A strike's camera trace: every frame the strike sequence was handed, in
//! `frames.csv` beside the run's `data.csv` and `telemetry.csv`, one row per
//! frame (which camera, its index and host stamp, and where the detector put
//! the ball, `NaN` when it found none, as every run-log file marks a value
//! it does not have), each written to the OS as it comes,
//! so a killed strike still shows what the camera saw. The manifest names
//! the file and its columns ([`FrameLog::describe`]).

use super::ExportError;
use crate::strike::sequence::Observation;
use serde_json::{json, Value};
use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};

/// The file in a run's folder.
pub const FRAMES_FILE: &str = "frames.csv";

/// Its columns: the camera (1: `[camera]`, 2: `[camera2]`), the frame's
/// index and host stamp (the camera's clock, s), and the detection in the
/// camera's plane (across the image and up from the launch point, m), and
/// its row's rolling-shutter delay (s after the frame's middle row; 0
/// without a detection): a refit takes the detection at stamp + delay.
pub const FRAME_COLUMNS: [&str; 6] = ["camera", "index", "t_host_s", "x_m", "h_m", "row_delay_s"];

/// Writes a strike's `frames.csv`.
#[derive(Debug)]
pub struct FrameLog {
    path: PathBuf,
    file: File,
    rows: u64,
}

impl FrameLog {
    /// Create `run_dir/file` (a new file) with its header.
    pub fn create(run_dir: &Path, file: &str) -> Result<Self, ExportError> {
        let path = run_dir.join(file);
        let f = super::create_csv(&path, &FRAME_COLUMNS)?;
        Ok(Self {
            path,
            file: f,
            rows: 0,
        })
    }

    /// What the manifest says about the file.
    pub fn describe(file: &str) -> Value {
        json!({ "file": file, "columns": FRAME_COLUMNS })
    }

    /// Frames written so far.
    pub fn rows(&self) -> u64 {
        self.rows
    }

    /// One camera's frames, in one write.
    pub fn frames(&mut self, camera: u8, frames: &[Observation]) -> Result<(), ExportError> {
        if frames.is_empty() {
            return Ok(());
        }
        let mut text = String::new();
        for o in frames {
            let (x, h) = o.ball.unwrap_or((f64::NAN, f64::NAN));
            text.push_str(&format!(
                "{camera},{},{:?},{x:?},{h:?},{:?}\n",
                o.index, o.t_s, o.row_delay_s
            ));
            self.rows += 1;
        }
        self.file
            .write_all(text.as_bytes())
            .map_err(|e| ExportError::io(&self.path, e))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_are_written_as_they_come_with_nan_for_no_ball() {
        let dir = tempfile::tempdir().unwrap();
        let mut log = FrameLog::create(dir.path(), FRAMES_FILE).unwrap();
        let frames = [
            Observation {
                index: 7,
                t_s: 0.25,
                ball: Some((0.01, 0.5)),
                row_delay_s: 0.004,
            },
            Observation {
                index: 8,
                t_s: 0.2833,
                ball: None,
                row_delay_s: 0.0,
            },
        ];
        log.frames(1, &frames).unwrap();
        log.frames(2, &frames[..1]).unwrap();
        // Read back before the writer is dropped: nothing waits in a buffer.
        let text = std::fs::read_to_string(dir.path().join(FRAMES_FILE)).unwrap();
        assert_eq!(
            text,
            "camera,index,t_host_s,x_m,h_m,row_delay_s\n1,7,0.25,0.01,0.5,0.004\n1,8,0.2833,NaN,NaN,0.0\n2,7,0.25,0.01,0.5,0.004\n"
        );
        assert_eq!(log.rows(), 3);
        // A second log in the same folder is refused, not overwritten.
        assert!(FrameLog::create(dir.path(), FRAMES_FILE).is_err());
    }
}
