//! A webcam's `vision` run log: what the camera was asked and granted in the
//! manifest, the detections as rows while the run goes. Where the frames'
//! times come from (the driver's stamps, or arrival minus the calibrated
//! latency) is known only once frames arrive: the manifest is rewritten
//! (atomically, still "running") when the first frame says it, and again if
//! a later frame's source is one not seen before, so a killed run still
//! records it.

use ballstriker::export::runlog::{RunLog, RunStatus};
use ballstriker::vision::camera::{CameraGrant, StampSource};
use ballstriker::vision::worker::FrameResult;
use serde_json::json;
use std::path::PathBuf;

/// The rows of a webcam run's log: one per detection.
pub const CAMERA_LOG_COLUMNS: [&str; 6] = ["frame", "t_s", "x_px", "y_px", "x_m", "y_m"];

/// A webcam run being logged.
pub struct CameraLog {
    log: RunLog,
    grant: CameraGrant,
    /// Frames stamped by the driver, and at arrival minus the latency.
    driver_frames: u64,
    arrival_frames: u64,
    /// The first error writing the log (the run goes on; `finish` reports it).
    error: Option<anyhow::Error>,
}

impl CameraLog {
    /// Log into `log`, whose manifest's `extra.camera` is `grant` (its
    /// timestamps not yet known).
    pub fn new(log: RunLog, grant: CameraGrant) -> Self {
        Self {
            log,
            grant,
            driver_frames: 0,
            arrival_frames: 0,
            error: None,
        }
    }

    /// One frame's result: its detection as a row; the manifest rewritten
    /// when the frame's timestamp source is one not recorded yet.
    pub fn frame(&mut self, r: &FrameResult) {
        if self.error.is_none() {
            if let Err(e) = self.record(r) {
                self.error = Some(e);
            }
        }
    }

    fn record(&mut self, r: &FrameResult) -> anyhow::Result<()> {
        if let Some(d) = &r.detection {
            self.log
                .row(&[r.index as f64, r.t_s, d.x_px, d.y_px, d.x_m, d.y_m])?;
        }
        let Some(source) = r.stamps else {
            return Ok(());
        };
        let new_source = match source {
            StampSource::Driver => {
                self.driver_frames += 1;
                self.driver_frames == 1
            }
            StampSource::ArrivalMinusLatency => {
                self.arrival_frames += 1;
                self.arrival_frames == 1
            }
        };
        if new_source {
            self.grant.timestamps = Some(source);
            self.log
                .set_extra("camera", serde_json::to_value(&self.grant)?);
            self.log.set_extra("timestamp_frames", self.frame_counts());
            self.log.update_manifest()?;
        }
        Ok(())
    }

    fn frame_counts(&self) -> serde_json::Value {
        json!({
            "driver": self.driver_frames,
            "arrival_minus_latency": self.arrival_frames,
        })
    }

    /// End the run: the camera's final grant (`final_grant`, where the
    /// source gave one), the frame counts per timestamp source and the
    /// result into the manifest. Returns the run's folder.
    pub fn finish(
        mut self,
        final_grant: Option<&CameraGrant>,
        result: serde_json::Value,
    ) -> anyhow::Result<PathBuf> {
        if let Some(e) = self.error.take() {
            return Err(e.context(format!("run log {}", self.log.dir().display())));
        }
        if let Some(g) = final_grant {
            self.grant = g.clone();
        }
        self.log
            .set_extra("camera", serde_json::to_value(&self.grant)?);
        self.log.set_extra("timestamp_frames", self.frame_counts());
        self.log.set_result(result);
        Ok(self.log.finish(RunStatus::Completed)?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ballstriker::export::runlog::{read_manifest, ManifestInfo, RunState};
    use ballstriker::vision::camera::{CameraRequest, Readback};
    use ballstriker::vision::detect::{Detection, FrameStats, Preview, RectPx, RejectCounts};

    fn frame(index: u64, stamps: Option<StampSource>, ball: bool) -> FrameResult {
        FrameResult {
            index,
            t_s: index as f64 / 30.0,
            row_delay_s: 0.0,
            detection: ball.then(|| Detection {
                x_px: 320.0,
                y_px: 400.0 - index as f64,
                top_y_px: 395.0 - index as f64,
                x_m: 0.001,
                y_m: 0.01 * index as f64,
                bbox_px: RectPx {
                    x: 315,
                    y: 395 - index as i32,
                    width: 10,
                    height: 10,
                },
                area_px: 100.0,
                elongation: 1.0,
                tilt_deg: 0.0,
                streak_px: 0.0,
                score: 1.0,
                top_m: 0.01 * index as f64 + 0.02,
            }),
            stats: FrameStats {
                particles: 1,
                rejected: RejectCounts::default(),
                processing_ms: 1.0,
                processing_cpu_ms: 1.0,
                followed: false,
                learning_background: false,
            },
            preview: Preview {
                width: 0,
                height: 0,
                cell_px: 1,
                bits: Vec::new(),
            },
            fit: None,
            searched_px: None,
            colour: None,
            background: None,
            threshold_grey: None,
            background_frames_missing: None,
            roi_px: None,
            stamps,
        }
    }

    fn grant() -> CameraGrant {
        let req = CameraRequest {
            width_px: 640,
            height_px: 480,
            frame_rate_hz: 30.0,
            exposure_s: None,
            pixel_format: None,
            buffer_frames: 1,
            timeout_s: 5.0,
            latency_s: 0.03,
        };
        let rb = Readback {
            width_px: Some(640.0),
            height_px: Some(480.0),
            frame_rate_hz: Some(30.0),
            buffer_frames: Some(1.0),
            buffer_set_ok: true,
            ..Readback::default()
        };
        CameraGrant::from_readback("/dev/video0", &req, &rb)
    }

    #[test]
    fn the_manifest_names_the_timestamp_source_once_the_first_frame_has_it() {
        let tmp = tempfile::tempdir().unwrap();
        let g = grant();
        assert_eq!(g.timestamps, None);
        let log = RunLog::create(
            tmp.path(),
            "vision",
            &CAMERA_LOG_COLUMNS,
            ManifestInfo {
                extra: json!({"camera": g, "device": "/dev/video0"}),
                ..ManifestInfo::default()
            },
        )
        .unwrap();
        let dir = log.dir().to_path_buf();
        let mut cam = CameraLog::new(log, g);
        // Before any frame: not known.
        let m = read_manifest(&dir).unwrap();
        assert!(m.extra["camera"]["timestamps"].is_null());
        // The first frame (no ball yet) says where its time came from: the
        // manifest on disk, still "running", records it at once.
        cam.frame(&frame(0, Some(StampSource::ArrivalMinusLatency), false));
        let m = read_manifest(&dir).unwrap();
        assert_eq!(m.status, RunState::Running);
        assert_eq!(m.extra["camera"]["timestamps"], "arrival_minus_latency");
        assert_eq!(m.extra["device"], "/dev/video0");
        for i in 1..5 {
            cam.frame(&frame(i, Some(StampSource::ArrivalMinusLatency), true));
        }
        // A frame stamped by the driver is a source not seen before: rewritten.
        cam.frame(&frame(5, Some(StampSource::Driver), true));
        let m = read_manifest(&dir).unwrap();
        assert_eq!(m.extra["camera"]["timestamps"], "driver");
        assert_eq!(
            m.extra["timestamp_frames"],
            json!({"driver": 1, "arrival_minus_latency": 5})
        );
        // The rows went out as the frames came (one per detection).
        let data = std::fs::read_to_string(dir.join("data.csv")).unwrap();
        assert_eq!(data.lines().count(), 1 + 5, "{data}");
        let mut last = grant();
        last.timestamps = Some(StampSource::Driver);
        let out = cam.finish(Some(&last), json!({"frames": 6})).unwrap();
        let m = read_manifest(&out).unwrap();
        assert_eq!(m.status, RunState::Completed);
        assert_eq!(m.extra["camera"]["timestamps"], "driver");
        assert_eq!(m.rows, 5);
        assert_eq!(m.result["frames"], 6);
    }
}
