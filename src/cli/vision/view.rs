//! One input of `vision` (`--input`/`--device`, or `--input2` for the
//! second camera): opened through its camera's profile section, its
//! calibration and detector, read to its end by a worker; a webcam's run
//! logged as it goes.

use super::adaptive::adaptive_of;
use super::args::VisionArgs;
use super::log::{CameraLog, CAMERA_LOG_COLUMNS};
use crate::cli::report_vision::{DetectionSummary, FitSummary, FrameMs, TrackEntry, VisionReport};
use crate::cli::Ctx;
use anyhow::{bail, Context};
use ballstriker::model::ball::BallModel;
use ballstriker::profile::Profile;
use ballstriker::sim::eval::{median, percentile};
use ballstriker::vision::camera::CameraGrant;
use ballstriker::vision::detect::{BackgroundModel, DetectorConfig, RejectCounts};
use ballstriker::vision::source::{open_input, FrameSource};
use ballstriker::vision::track::{FitOptions, LaunchFit};
use ballstriker::vision::worker::{FrameResult, WorkerOptions, WorkerSummary};
use ballstriker::vision::{Calibration, Detector, VisionWorker};
use serde_json::json;
use std::path::PathBuf;

/// One input of `vision`, with the settings that are its own.
pub struct ViewInput {
    /// The flag that named it, for messages.
    pub flag: &'static str,
    pub input: String,
    pub timestamps: Option<PathBuf>,
    pub calib: Option<String>,
    pub background: Option<PathBuf>,
    pub save_frames: Option<PathBuf>,
    pub roi_half_width_m: Option<f64>,
}

/// An input opened, with its detector ready, not yet read.
pub struct PreparedView {
    source: Box<dyn FrameSource>,
    description: String,
    grant: Option<CameraGrant>,
    calib: Calibration,
    detector: Detector,
    adaptive: bool,
    background: Option<String>,
    camera_log: Option<CameraLog>,
    opts: WorkerOptions,
    model: BallModel,
}

/// Open `v` through profile `p`'s camera (`[camera]`, or `[camera2]` for
/// the second input), its calibration and detector; a webcam's run log is
/// started here.
pub fn prepare_view(
    ctx: &Ctx,
    a: &VisionArgs,
    p: &Profile,
    v: &ViewInput,
) -> anyhow::Result<PreparedView> {
    let roi_half_width_m = match v.roi_half_width_m {
        Some(w) => w,
        None => DetectorConfig::default_roi_half_width_m(p),
    };
    let input = v.input.as_str();
    let calib = match &v.calib {
        Some(c) => Calibration::load(c, None).with_context(|| {
            if v.flag == "--input2" {
                "--calib2"
            } else {
                "--calib"
            }
        })?,
        None => Calibration::from_profile(&p.camera)?,
    };
    let source = open_input(input, v.timestamps.as_deref(), &p.camera)?;
    // A calibration made at one resolution maps no other's pixels.
    if let (Some(name), Calibration::Camera(c), Some((fw, fh))) =
        (&v.calib, &calib, source.frame_size_px())
    {
        if (c.image_width_px, c.image_height_px) != (fw, fh) {
            let flag = if v.flag == "--input2" {
                "--calib2"
            } else {
                "--calib"
            };
            bail!(
                "{flag} {name}: a calibration for {}×{} images, but {} {input} has {fw}×{fh} frames",
                c.image_width_px,
                c.image_height_px,
                v.flag
            );
        }
    }
    let description = source.describe();
    let grant = source.camera_grant();
    // A webcam's run is logged: what it was asked and granted in the
    // manifest (where its frames' times come from once they arrive), the
    // detections as rows while it runs.
    let camera_log = match &grant {
        Some(g) => Some(CameraLog::new(
            crate::cli::start_log(
                ctx,
                "vision",
                &CAMERA_LOG_COLUMNS,
                json!({"camera": g, "device": input}),
            )?,
            g.clone(),
        )),
        None => None,
    };
    let (w, h) = match &calib {
        Calibration::Camera(c) => (c.image_width_px, c.image_height_px),
        Calibration::Ruler(_) => (p.camera.width_px, p.camera.height_px),
    };
    let adaptive = adaptive_of(a)?;
    let mut cfg = match &adaptive {
        Some(ad) => {
            DetectorConfig::adaptive_for_rig(p, &calib, w, h, roi_half_width_m, ad.clone())?
        }
        None => DetectorConfig::for_rig(p, &calib, w, h, roi_half_width_m)?,
    };
    if let Some(lo) = a.threshold_low {
        cfg.lower_bgr = [lo; 3];
    }
    let mut detector = Detector::new(cfg)?;
    let background = match (&adaptive, &v.background) {
        (_, Some(dir)) => {
            detector.set_background(BackgroundModel::load(dir).with_context(|| {
                if v.flag == "--input2" {
                    "--background2"
                } else {
                    "--background"
                }
            })?)?;
            Some(dir.display().to_string())
        }
        // A recording can be read twice: learn the background from all of
        // it first (a camera learns from its first frames instead).
        (Some(_), None) if !ballstriker::vision::source::is_camera(input) => {
            let mut first = open_input(input, v.timestamps.as_deref(), &p.camera)?;
            detector.set_background(BackgroundModel::learn_from_source(
                first.as_mut(),
                31,
                None,
            )?)?;
            Some("learnt from the input".to_string())
        }
        (Some(_), None) => Some("learnt from the first frames".to_string()),
        (None, None) => None,
    };
    let opts = WorkerOptions {
        save_frames: v.save_frames.clone(),
        save_queue: a.save_queue.max(1),
        fit: FitOptions {
            strike_height_m: Some(p.strike.zone_height_m),
            ..FitOptions::default()
        },
        ..WorkerOptions::for_camera(&p.camera)
    };
    Ok(PreparedView {
        source,
        description,
        grant,
        calib,
        detector,
        adaptive: adaptive.is_some(),
        background,
        camera_log,
        opts,
        model: BallModel::from_profile(p),
    })
}

impl PreparedView {
    /// Read the input to its end: the report, every frame's result and the
    /// worker's summary (a webcam's run log finished).
    pub fn run(self) -> anyhow::Result<(VisionReport, Vec<FrameResult>, WorkerSummary)> {
        let PreparedView {
            source,
            description,
            grant,
            calib,
            detector,
            adaptive,
            background,
            mut camera_log,
            opts,
            model,
        } = self;
        let worker = VisionWorker::spawn_with(source, detector, calib.clone(), model, opts)?;
        let (results, summary) = worker.run_to_end_with(&mut |r| {
            if let Some(log) = camera_log.as_mut() {
                log.frame(r);
            }
        })?;
        let ms: Vec<f64> = results.iter().map(|r| r.stats.processing_ms).collect();
        let cpu_ms: Vec<f64> = results.iter().map(|r| r.stats.processing_cpu_ms).collect();
        let mut rejected = RejectCounts::default();
        let mut particles = 0u64;
        let mut detections = Vec::new();
        for r in &results {
            rejected.add(&r.stats.rejected);
            particles += u64::from(r.stats.particles);
            if let Some(d) = &r.detection {
                detections.push(DetectionSummary::of(r.index, r.t_s, d, None));
            }
        }
        let mut report = VisionReport {
            source: description,
            calibration: calib.kind(),
            detector: if adaptive { "adaptive" } else { "fixed" },
            background,
            frames: summary.frames,
            detections,
            launch: best_fit(&summary).map(FitSummary::from),
            tracks: summary
                .fits
                .iter()
                .map(|f| match f {
                    Ok(f) => TrackEntry::Fit(f.into()),
                    Err(e) => TrackEntry::Error {
                        error: e.to_string(),
                    },
                })
                .collect(),
            ms_per_frame: FrameMs {
                median: median(&ms),
                p99: percentile(&ms, 99.0),
            },
            cpu_ms_per_frame: FrameMs {
                median: median(&cpu_ms),
                p99: percentile(&cpu_ms, 99.0),
            },
            particles,
            rejected,
            timestamps: summary.clock,
            source_dropped_frames: summary.source_dropped,
            camera: summary.camera.clone().or(grant),
            log: None,
            saved_frames: None,
            dropped_frames: None,
            save_error: None,
        };
        if let Some(log) = camera_log.take() {
            let result = serde_json::to_value(&report)?;
            let dir = log.finish(summary.camera.as_ref(), result)?;
            report.log = Some(dir.display().to_string());
        }
        if let Some(s) = &summary.saver {
            report.saved_frames = Some(s.saved);
            report.dropped_frames = Some(s.dropped);
            report.save_error = s.first_error.clone();
        }
        Ok((report, results, summary))
    }
}

fn best_fit(summary: &WorkerSummary) -> Option<&LaunchFit> {
    summary
        .fits
        .iter()
        .filter_map(|f| f.as_ref().ok())
        .max_by_key(|f| f.points_used)
}
