//! `vision` and `calibrate`: the ball detector and camera calibration, headless.

use super::{parse_pair, CmdResult, Ctx, Output};
use anyhow::{bail, Context};
use ballstriker::model::ball::BallModel;
use ballstriker::vision::calib::{calibrate_grid_folder, GridOptions, RulerCalibration};
use ballstriker::vision::detect::{DetectorConfig, RejectCounts};
use ballstriker::vision::eval::{median, percentile, run_sim, SimRunOptions, SimScore};
use ballstriker::vision::source::open_input;
use ballstriker::vision::track::{FitOptions, LaunchFit};
use ballstriker::vision::worker::{WorkerOptions, WorkerSummary};
use ballstriker::vision::{Calibration, Detector, VisionWorker};
use clap::{Args, Subcommand};
use serde_json::{json, Value};
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct VisionArgs {
    /// A video file, a folder of images, or a camera (/dev/videoN).
    #[arg(long, conflicts_with = "sim")]
    pub input: Option<String>,
    /// Timestamps CSV (frame,t_s) for an image folder.
    #[arg(long)]
    pub timestamps: Option<PathBuf>,
    /// Calibration file (path or name).
    #[arg(long)]
    pub calib: Option<String>,
    /// Save frames where the ball was seen, with the detection drawn.
    #[arg(long)]
    pub save_frames: Option<PathBuf>,
    /// Use the simulated camera.
    #[arg(long)]
    pub sim: bool,
    /// Number of simulated launches.
    #[arg(long, default_value_t = 1)]
    pub launches: u32,
    /// Half width of the region of interest around the launch column, metres
    /// (default: three standard deviations of the launcher's sideways drift
    /// at landing plus two ball diameters).
    #[arg(long, allow_hyphen_values = true)]
    pub roi_half_width_m: Option<f64>,
    /// Lower threshold on every channel (default 150, the report's).
    #[arg(long)]
    pub threshold_low: Option<u8>,
    /// Frames the saver may queue before it drops.
    #[arg(long, default_value_t = 16)]
    pub save_queue: usize,
}

#[derive(Subcommand, Debug)]
pub enum CalibrateCmd {
    /// Two-point ruler: p1 is the launch point, p2 straight above it at D metres.
    Ruler {
        #[arg(long, allow_hyphen_values = true)]
        p1: String,
        #[arg(long, allow_hyphen_values = true)]
        p2: String,
        #[arg(long)]
        distance_m: f64,
        #[arg(long)]
        out: PathBuf,
    },
    /// Dot-grid calibration with lens distortion.
    Grid {
        #[arg(long)]
        images: PathBuf,
        #[arg(long)]
        cols: u32,
        #[arg(long)]
        rows: u32,
        #[arg(long)]
        spacing_m: f64,
        #[arg(long)]
        out: PathBuf,
        /// The launch point in the first image (X,Y pixels); default: the grid's first dot.
        #[arg(long, allow_hyphen_values = true)]
        origin_px: Option<String>,
    },
}

fn fit_json(f: &LaunchFit) -> Value {
    json!({
        "v0_mps": f.v0_mps,
        "v0_sigma_mps": f.v0_sigma_mps,
        "t_launch_s": f.t_launch_s,
        "t_launch_sigma_s": f.t_launch_sigma_s,
        "points_used": f.points_used,
        "outliers": f.outliers,
        "residual_rms_m": f.residual_rms_m,
        "apex_height_m": f.apex_height_m,
        "apex_time_s": f.apex_time_s,
        "strike_time_s": f.strike.map(|s| s.time_s),
        "strike_time_sigma_s": f.strike.map(|s| s.time_sigma_s),
        "strike_speed_mps": f.strike.map(|s| s.speed_mps),
        "steady_clock": f.steady_clock,
    })
}

fn detection_json(frame: u64, t_s: f64, d: &ballstriker::vision::Detection) -> Value {
    json!({
        "frame": frame,
        "t_s": t_s,
        "x_px": d.x_px,
        "y_px": d.y_px,
        "top_y_px": d.top_y_px,
        "x_m": d.x_m,
        "y_m": d.y_m,
        "area_px": d.area_px,
    })
}

fn opt_num(v: f64) -> Value {
    if v.is_finite() {
        json!(v)
    } else {
        Value::Null
    }
}

fn roi_half_width_m(ctx: &Ctx, a: &VisionArgs) -> anyhow::Result<f64> {
    match a.roi_half_width_m {
        Some(w) if !(w.is_finite() && w > 0.0) => {
            bail!("--roi-half-width-m must be positive, got {w}")
        }
        Some(w) => Ok(w),
        None => Ok(DetectorConfig::default_roi_half_width_m(
            &ctx.profile.profile,
        )),
    }
}

/// FFmpeg (inside OpenCV's video reader) prints its own complaints about a
/// file it cannot parse; the command reports the failure itself, in one
/// line. Only panics get through (AV_LOG_PANIC = 0) unless the user set the
/// level. Called before any thread that could read the environment starts.
fn quiet_ffmpeg() {
    if std::env::var_os("OPENCV_FFMPEG_LOGLEVEL").is_none() {
        std::env::set_var("OPENCV_FFMPEG_LOGLEVEL", "0");
    }
}

pub fn run(ctx: &Ctx, a: &VisionArgs) -> CmdResult {
    let roi_half_width_m = roi_half_width_m(ctx, a)?;
    quiet_ffmpeg();
    if a.sim {
        if a.timestamps.is_some() || a.calib.is_some() {
            bail!("--sim uses the profile's camera: --timestamps and --calib do not apply");
        }
        return run_simulated(ctx, a, roi_half_width_m);
    }
    let Some(input) = a.input.as_deref() else {
        bail!("vision needs --input PATH (video, image folder or /dev/videoN) or --sim");
    };
    let p = &ctx.profile.profile;
    let calib = match &a.calib {
        Some(c) => Calibration::load(c, None).with_context(|| format!("--calib {c}"))?,
        None => Calibration::from_profile(&p.camera)?,
    };
    let source = open_input(input, a.timestamps.as_deref(), &p.camera)?;
    let description = source.describe();
    let (w, h) = match &calib {
        Calibration::Camera(c) => (c.image_width_px, c.image_height_px),
        Calibration::Ruler(_) => (p.camera.width_px, p.camera.height_px),
    };
    let mut cfg = DetectorConfig::for_rig(p, &calib, w, h, roi_half_width_m)?;
    if let Some(lo) = a.threshold_low {
        cfg.lower_bgr = [lo; 3];
    }
    let opts = WorkerOptions {
        save_frames: a.save_frames.clone(),
        save_queue: a.save_queue.max(1),
        fit: FitOptions {
            strike_height_m: Some(p.strike.zone_height_m),
            ..FitOptions::default()
        },
        ..WorkerOptions::default()
    };
    let worker = VisionWorker::spawn_with(
        source,
        Detector::new(cfg)?,
        calib.clone(),
        BallModel::from_profile(p),
        opts,
    )?;
    let (results, summary) = worker.run_to_end()?;
    let ms: Vec<f64> = results.iter().map(|r| r.stats.processing_ms).collect();
    let cpu_ms: Vec<f64> = results.iter().map(|r| r.stats.processing_cpu_ms).collect();
    let mut rejected = RejectCounts::default();
    let mut particles = 0u64;
    let mut detections = Vec::new();
    for r in &results {
        rejected.add(&r.stats.rejected);
        particles += u64::from(r.stats.particles);
        if let Some(d) = &r.detection {
            detections.push(detection_json(r.index, r.t_s, d));
        }
    }
    let best = best_fit(&summary);
    let mut out = json!({
        "source": description,
        "calibration": calib.kind(),
        "frames": summary.frames,
        "detections": detections,
        "launch": best.map(fit_json),
        "tracks": summary.fits.iter().map(|f| match f {
            Ok(f) => fit_json(f),
            Err(e) => json!({"error": e}),
        }).collect::<Vec<_>>(),
        "ms_per_frame": {"median": opt_num(median(&ms)), "p99": opt_num(percentile(&ms, 99.0))},
        "cpu_ms_per_frame": {"median": opt_num(median(&cpu_ms)), "p99": opt_num(percentile(&cpu_ms, 99.0))},
        "particles": particles,
        "rejected": rejected,
        "timestamps": summary.clock,
        "source_dropped_frames": summary.source_dropped,
    });
    if let Some(s) = &summary.saver {
        out["saved_frames"] = json!(s.saved);
        out["dropped_frames"] = json!(s.dropped);
        if let Some(e) = &s.first_error {
            out["save_error"] = json!(e);
        }
    }
    let mut text = format!(
        "{description}: {} frames, ball seen in {}\n",
        summary.frames,
        detections.len()
    );
    match best {
        Some(f) => text.push_str(&format!(
            "launch: v0 = {:.3} ± {:.3} m/s at t = {:.4} ± {:.4} s ({} points, {} outliers)\n",
            f.v0_mps,
            f.v0_sigma_mps,
            f.t_launch_s,
            f.t_launch_sigma_s,
            f.points_used,
            f.outliers.len()
        )),
        None => text.push_str("launch: no fit (too few detections)\n"),
    }
    text.push_str(&format!(
        "processing: median {:.3} ms/frame, p99 {:.3} ms (CPU time: median {:.3}, p99 {:.3})\n",
        median(&ms),
        percentile(&ms, 99.0),
        median(&cpu_ms),
        percentile(&cpu_ms, 99.0)
    ));
    if let Some(s) = &summary.saver {
        text.push_str(&format!(
            "saved {} frames, dropped {}\n",
            s.saved, s.dropped
        ));
    }
    Ok(Output::new(out, text))
}

fn best_fit(summary: &WorkerSummary) -> Option<&LaunchFit> {
    summary
        .fits
        .iter()
        .filter_map(|f| f.as_ref().ok())
        .max_by_key(|f| f.points_used)
}

fn run_simulated(ctx: &Ctx, a: &VisionArgs, roi_half_width_m: f64) -> CmdResult {
    if a.launches == 0 || a.launches > 1000 {
        bail!("--launches must be in 1..=1000, got {}", a.launches);
    }
    let p = &ctx.profile.profile;
    let opts = SimRunOptions {
        launches: a.launches,
        seed: ctx.seed(),
        roi_half_width_m,
        threshold_low: a.threshold_low,
        worker: WorkerOptions {
            save_frames: a.save_frames.clone(),
            save_queue: a.save_queue.max(1),
            ..WorkerOptions::default()
        },
    };
    let score = run_sim(p, &opts)?;
    Ok(Output::new(sim_json(&score, &opts), sim_text(&score)))
}

fn sim_json(s: &SimScore, opts: &SimRunOptions) -> Value {
    let per_launch: Vec<Value> = s
        .launches
        .iter()
        .map(|l| {
            json!({
                "launch": l.launch,
                "v0_true_mps": l.v0_true_mps,
                "v0_fit_mps": l.fit.as_ref().map(|f| f.v0_mps),
                "v0_sigma_mps": l.fit.as_ref().map(|f| f.v0_sigma_mps),
                "v0_rel_error": l.v0_rel_error,
                "t_launch_true_host_s": l.t_launch_true_host_s,
                "t_launch_fit_s": l.fit.as_ref().map(|f| f.t_launch_s),
                "t_launch_error_s": l.t_launch_error_s,
                "fit_error": l.fit_error,
                "frames": l.frames,
                "frames_in_view": l.frames_in_view,
                "detected_in_view": l.detected_in_view,
                "detection_rate": opt_num(l.detection_rate),
                "frames_without_ball": l.frames_without_ball,
                "false_detections": l.false_detections,
                "median_centroid_error_px": opt_num(l.median_centroid_error_px),
                "max_centroid_error_px": opt_num(l.max_centroid_error_px),
            })
        })
        .collect();
    let detections: Vec<Value> = s
        .detections
        .iter()
        .map(|d| {
            let mut v = detection_json(d.frame, d.t_s, &d.detection);
            v["launch"] = json!(d.launch);
            v
        })
        .collect();
    let mut out = json!({
        "sim": true,
        "seed": opts.seed,
        "launches": opts.launches,
        "frames": s.frames,
        "detections": detections,
        "launch": s.launches.first().and_then(|l| l.fit.as_ref()).map(fit_json),
        "per_launch": per_launch,
        "overall": {
            "detection_rate": opt_num(s.detection_rate),
            "frames_in_view": s.frames_in_view,
            "detected_in_view": s.detected_in_view,
            "frames_without_ball": s.frames_without_ball,
            "false_detections": s.false_detections,
            "median_centroid_error_px": opt_num(s.median_centroid_error_px),
            "max_abs_v0_rel_error": s.max_abs_v0_rel_error,
            "mean_abs_v0_rel_error": s.mean_abs_v0_rel_error,
        },
        "ms_per_frame": {"median": opt_num(s.ms_per_frame_median), "p99": opt_num(s.ms_per_frame_p99)},
        "cpu_ms_per_frame": {"median": opt_num(s.cpu_ms_per_frame_median), "p99": opt_num(s.cpu_ms_per_frame_p99)},
    });
    if let (Some(saved), Some(dropped)) = (s.saved_frames, s.dropped_frames) {
        out["saved_frames"] = json!(saved);
        out["dropped_frames"] = json!(dropped);
    }
    out
}

fn sim_text(s: &SimScore) -> String {
    let mut t = String::new();
    for l in &s.launches {
        t.push_str(&format!(
            "launch {}: v0 true {:.3} m/s, fit {} ; detected {}/{} in view, {} false in {} empty frames, centroid error median {:.3} px\n",
            l.launch,
            l.v0_true_mps,
            l.fit
                .as_ref()
                .map(|f| format!("{:.3} ± {:.3} m/s ({:+.3} %)", f.v0_mps, f.v0_sigma_mps, 100.0 * l.v0_rel_error.unwrap_or(f64::NAN)))
                .unwrap_or_else(|| format!("none ({})", l.fit_error.as_deref().unwrap_or("?"))),
            l.detected_in_view,
            l.frames_in_view,
            l.false_detections,
            l.frames_without_ball,
            l.median_centroid_error_px
        ));
    }
    t.push_str(&format!(
        "overall: detection rate {:.2} %, {} false detections, centroid error median {:.3} px, |v0 error| max {} ; processing median {:.3} ms/frame, p99 {:.3} ms (CPU time: median {:.3}, p99 {:.3})\n",
        100.0 * s.detection_rate,
        s.false_detections,
        s.median_centroid_error_px,
        s.max_abs_v0_rel_error
            .map(|e| format!("{:.3} %", 100.0 * e))
            .unwrap_or_else(|| "-".into()),
        s.ms_per_frame_median,
        s.ms_per_frame_p99,
        s.cpu_ms_per_frame_median,
        s.cpu_ms_per_frame_p99
    ));
    if let (Some(saved), Some(dropped)) = (s.saved_frames, s.dropped_frames) {
        t.push_str(&format!("saved {saved} frames, dropped {dropped}\n"));
    }
    t
}

pub fn calibrate(_ctx: &Ctx, c: &CalibrateCmd) -> CmdResult {
    match c {
        CalibrateCmd::Ruler {
            p1,
            p2,
            distance_m,
            out,
        } => {
            let p1 = parse_pair(p1).map_err(|e| anyhow::anyhow!("--p1: {e}"))?;
            let p2 = parse_pair(p2).map_err(|e| anyhow::anyhow!("--p2: {e}"))?;
            let r = RulerCalibration::new(p1, p2, *distance_m)?;
            let cal = Calibration::Ruler(r);
            cal.save(out)?;
            let tilt_deg = r.up[0].atan2(-r.up[1]).to_degrees();
            Ok(Output::new(
                json!({
                    "kind": "ruler",
                    "out": out.display().to_string(),
                    "px_per_m": r.px_per_m,
                    "up": r.up,
                    "vertical_tilt_deg": tilt_deg,
                    "origin_px": r.p1_px,
                }),
                format!(
                    "ruler: {:.3} px/m, image vertical tilted {:.2}° ; saved {}",
                    r.px_per_m,
                    tilt_deg,
                    out.display()
                ),
            ))
        }
        CalibrateCmd::Grid {
            images,
            cols,
            rows,
            spacing_m,
            out,
            origin_px,
        } => {
            let origin_px = match origin_px {
                Some(s) => Some(parse_pair(s).map_err(|e| anyhow::anyhow!("--origin-px: {e}"))?),
                None => None,
            };
            let opts = GridOptions {
                cols: *cols,
                rows: *rows,
                spacing_m: *spacing_m,
                origin_px,
            };
            let rep = calibrate_grid_folder(images, &opts)?;
            rep.calibration.save(out)?;
            let Calibration::Camera(cc) = &rep.calibration else {
                bail!("grid calibration produced no camera model");
            };
            let i = cc.camera.intrinsics;
            Ok(Output::new(
                json!({
                    "kind": "grid",
                    "out": out.display().to_string(),
                    "rms_reprojection_px": rep.rms_reprojection_px,
                    "images_used": cc.images_used,
                    "images_rejected": rep.rejected,
                    "per_image_rms_px": rep.per_image_rms_px.iter().map(|(n, e)| json!({"image": n, "rms_px": e})).collect::<Vec<_>>(),
                    "fx_px": i.fx_px, "fy_px": i.fy_px, "cx_px": i.cx_px, "cy_px": i.cy_px,
                    "distortion": i.distortion,
                    "px_per_m_at_origin": opt_num(rep.px_per_m_at_origin),
                    "origin": if origin_px.is_some() { "origin_px" } else { "first grid dot" },
                }),
                format!(
                    "grid: {} images used ({} rejected), RMS reprojection {:.4} px, f = ({:.2}, {:.2}) px, c = ({:.2}, {:.2}) px, distortion {:?} ; saved {}",
                    cc.images_used,
                    rep.rejected.len(),
                    rep.rms_reprojection_px,
                    i.fx_px,
                    i.fy_px,
                    i.cx_px,
                    i.cy_px,
                    i.distortion,
                    out.display()
                ),
            ))
        }
    }
}
