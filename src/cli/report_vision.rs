//! Typed reports of `vision` (an input, `--sim`, `--sim --cameras 2`): the
//! JSON is the struct, the text is printed from its fields.

use super::report::Report;
use ballstriker::sim::eval::{LaunchScore, SimRunOptions, SimScore};
use ballstriker::sim::eval_two::{TwoViewLaunch, TwoViewScore};
use ballstriker::sim::launch_calib::LaunchPointReading;
use ballstriker::vision::camera::CameraGrant;
use ballstriker::vision::detect::RejectCounts;
use ballstriker::vision::track::{LaunchFit, TimestampModel};
use ballstriker::vision::Detection;
use serde::Serialize;

/// A fitted launch as the reports list it.
#[derive(Debug, Clone, Serialize)]
pub struct FitSummary {
    pub v0_mps: f64,
    pub v0_sigma_mps: f64,
    pub t_launch_s: f64,
    pub t_launch_sigma_s: f64,
    pub points_used: usize,
    pub outliers: Vec<u64>,
    pub residual_rms_m: f64,
    pub apex_height_m: f64,
    pub apex_time_s: f64,
    pub strike_time_s: Option<f64>,
    pub strike_time_sigma_s: Option<f64>,
    pub strike_speed_mps: Option<f64>,
    pub steady_clock: bool,
}

impl From<&LaunchFit> for FitSummary {
    fn from(f: &LaunchFit) -> Self {
        FitSummary {
            v0_mps: f.v0_mps,
            v0_sigma_mps: f.v0_sigma_mps,
            t_launch_s: f.t_launch_s,
            t_launch_sigma_s: f.t_launch_sigma_s,
            points_used: f.points_used,
            outliers: f.outliers.clone(),
            residual_rms_m: f.residual_rms_m,
            apex_height_m: f.apex_height_m,
            apex_time_s: f.apex_time_s,
            strike_time_s: f.strike.map(|s| s.time_s),
            strike_time_sigma_s: f.strike.map(|s| s.time_sigma_s),
            strike_speed_mps: f.strike.map(|s| s.speed_mps),
            steady_clock: f.steady_clock,
        }
    }
}

/// One track of a recording: its fit, or why it has none.
#[derive(Debug, Clone, Serialize)]
#[serde(untagged)]
pub enum TrackEntry {
    Fit(FitSummary),
    Error { error: String },
}

/// One detection as the reports list it (`launch` only for `--sim`).
#[derive(Debug, Clone, Serialize)]
pub struct DetectionSummary {
    pub frame: u64,
    pub t_s: f64,
    pub x_px: f64,
    pub y_px: f64,
    pub top_y_px: f64,
    pub x_m: f64,
    pub y_m: f64,
    pub area_px: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub launch: Option<u32>,
}

impl DetectionSummary {
    pub fn of(frame: u64, t_s: f64, d: &Detection, launch: Option<u32>) -> Self {
        DetectionSummary {
            frame,
            t_s,
            x_px: d.x_px,
            y_px: d.y_px,
            top_y_px: d.top_y_px,
            x_m: d.x_m,
            y_m: d.y_m,
            area_px: d.area_px,
            launch,
        }
    }
}

/// Per-frame processing time, milliseconds (non-finite serializes as null).
#[derive(Debug, Clone, Copy, Serialize)]
pub struct FrameMs {
    pub median: f64,
    pub p99: f64,
}

/// `vision --input/--device`: the detector over a recording or a camera.
#[derive(Debug, Clone, Serialize)]
pub struct VisionReport {
    pub source: String,
    pub calibration: &'static str,
    pub detector: &'static str,
    pub background: Option<String>,
    pub frames: u64,
    pub detections: Vec<DetectionSummary>,
    pub launch: Option<FitSummary>,
    pub tracks: Vec<TrackEntry>,
    pub ms_per_frame: FrameMs,
    pub cpu_ms_per_frame: FrameMs,
    pub particles: u64,
    pub rejected: RejectCounts,
    pub timestamps: Option<TimestampModel>,
    pub source_dropped_frames: u64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub camera: Option<CameraGrant>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub log: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub saved_frames: Option<u64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub dropped_frames: Option<u64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub save_error: Option<String>,
}

impl Report for VisionReport {
    fn text(&self) -> String {
        let mut text = format!(
            "{}: {} frames, ball seen in {}\n",
            self.source,
            self.frames,
            self.detections.len()
        );
        if let Some(g) = &self.camera {
            text.push_str(&g.text());
            text.push('\n');
        }
        match &self.launch {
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
            self.ms_per_frame.median,
            self.ms_per_frame.p99,
            self.cpu_ms_per_frame.median,
            self.cpu_ms_per_frame.p99
        ));
        if let (Some(saved), Some(dropped)) = (self.saved_frames, self.dropped_frames) {
            text.push_str(&format!("saved {saved} frames, dropped {dropped}\n"));
        }
        text
    }
}

/// `vision --sim`'s totals over the launches.
#[derive(Debug, Clone, Serialize)]
pub struct SimOverall {
    pub detection_rate: f64,
    pub frames_in_view: u64,
    pub detected_in_view: u64,
    pub frames_without_ball: u64,
    pub false_detections: u64,
    pub median_centroid_error_px: f64,
    pub max_abs_v0_rel_error: Option<f64>,
    pub mean_abs_v0_rel_error: Option<f64>,
    pub strike_time_error_rms_ms: Option<f64>,
}

/// `vision --sim`: the score of the simulated launches.
#[derive(Debug, Clone, Serialize)]
pub struct SimVisionReport {
    pub sim: bool,
    pub detector: &'static str,
    pub seed: u64,
    pub launches: u32,
    pub frames: u64,
    pub detections: Vec<DetectionSummary>,
    pub launch: Option<FitSummary>,
    pub per_launch: Vec<LaunchScore>,
    pub overall: SimOverall,
    pub truth_latency_s: f64,
    pub ms_per_frame: FrameMs,
    pub cpu_ms_per_frame: FrameMs,
    pub followed_frames: u64,
    pub followed_ms_median: f64,
    pub band_ms_median: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub saved_frames: Option<u64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub dropped_frames: Option<u64>,
}

impl SimVisionReport {
    pub fn of(s: &SimScore, opts: &SimRunOptions) -> Self {
        let (saved_frames, dropped_frames) = match (s.saved_frames, s.dropped_frames) {
            (Some(a), Some(b)) => (Some(a), Some(b)),
            _ => (None, None),
        };
        SimVisionReport {
            sim: true,
            detector: if opts.adaptive.is_some() {
                "adaptive"
            } else {
                "fixed"
            },
            seed: opts.seed,
            launches: opts.launches,
            frames: s.frames,
            detections: s
                .detections
                .iter()
                .map(|d| DetectionSummary::of(d.frame, d.t_s, &d.detection, Some(d.launch)))
                .collect(),
            launch: s
                .launches
                .first()
                .and_then(|l| l.fit.as_ref())
                .map(FitSummary::from),
            per_launch: s.launches.clone(),
            overall: SimOverall {
                detection_rate: s.detection_rate,
                frames_in_view: s.frames_in_view,
                detected_in_view: s.detected_in_view,
                frames_without_ball: s.frames_without_ball,
                false_detections: s.false_detections,
                median_centroid_error_px: s.median_centroid_error_px,
                max_abs_v0_rel_error: s.max_abs_v0_rel_error,
                mean_abs_v0_rel_error: s.mean_abs_v0_rel_error,
                strike_time_error_rms_ms: s.strike_time_error_rms_ms,
            },
            truth_latency_s: s.truth_latency_s,
            ms_per_frame: FrameMs {
                median: s.ms_per_frame_median,
                p99: s.ms_per_frame_p99,
            },
            cpu_ms_per_frame: FrameMs {
                median: s.cpu_ms_per_frame_median,
                p99: s.cpu_ms_per_frame_p99,
            },
            followed_frames: s.followed_frames,
            followed_ms_median: s.followed_ms_median,
            band_ms_median: s.band_ms_median,
            saved_frames,
            dropped_frames,
        }
    }
}

impl Report for SimVisionReport {
    fn text(&self) -> String {
        let mut t = String::new();
        for l in &self.per_launch {
            let fit = match (
                l.fit.as_ref().map(|f| f.v0_mps),
                l.fit.as_ref().map(|f| f.v0_sigma_mps),
            ) {
                (Some(v0), Some(sigma)) => format!(
                    "{v0:.3} ± {sigma:.3} m/s ({:+.3} %)",
                    100.0 * l.v0_rel_error.unwrap_or(f64::NAN)
                ),
                _ => format!("none ({})", l.fit_error.as_deref().unwrap_or("?")),
            };
            t.push_str(&format!(
                "launch {}: v0 true {:.3} m/s, fit {fit} ; detected {}/{} in view, {} false in {} empty frames, centroid error median {:.3} px\n",
                l.launch,
                l.v0_true_mps,
                l.detected_in_view,
                l.frames_in_view,
                l.false_detections,
                l.frames_without_ball,
                l.median_centroid_error_px
            ));
        }
        let o = &self.overall;
        t.push_str(&format!(
            "overall: detection rate {:.2} %, {} false detections, centroid error median {:.3} px, |v0 error| max {} ; processing median {:.3} ms/frame, p99 {:.3} ms (CPU time: median {:.3}, p99 {:.3})\n",
            100.0 * o.detection_rate,
            o.false_detections,
            o.median_centroid_error_px,
            o.max_abs_v0_rel_error
                .map(|e| format!("{:.3} %", 100.0 * e))
                .unwrap_or_else(|| "-".into()),
            self.ms_per_frame.median,
            self.ms_per_frame.p99,
            self.cpu_ms_per_frame.median,
            self.cpu_ms_per_frame.p99
        ));
        if let (Some(saved), Some(dropped)) = (self.saved_frames, self.dropped_frames) {
            t.push_str(&format!("saved {saved} frames, dropped {dropped}\n"));
        }
        t
    }
}

/// The second camera's part of `vision --sim --cameras 2`.
#[derive(Debug, Clone, Serialize)]
pub struct SecondCameraReport {
    pub launch: Option<FitSummary>,
    pub per_launch: Vec<LaunchScore>,
    pub overall: SimOverall,
    pub truth_latency_s: f64,
    pub ms_per_frame: FrameMs,
}

/// The two views fitted together, over the launches.
#[derive(Debug, Clone, Serialize)]
pub struct TwoViewSummary {
    /// Each camera's launch point, read before the launches (the run's
    /// calibrations use the `center_height_m` they give).
    pub launch_points: [LaunchPointReading; 2],
    pub v0_mps: Option<f64>,
    pub v0_true_mps: Option<f64>,
    pub v0_rel_error: Option<f64>,
    pub max_abs_v0_rel_error: Option<f64>,
    pub mean_abs_v0_rel_error: Option<f64>,
    pub depth_error_rms_m: Option<f64>,
    pub depth_error_rms_frames_m: Option<f64>,
    pub per_launch: Vec<TwoViewLaunch>,
}

/// `vision --sim --cameras 2`: the first camera's report as for one
/// camera, the second camera's, and the two views fitted together.
#[derive(Debug, Clone, Serialize)]
pub struct TwoCameraVisionReport {
    #[serde(flatten)]
    pub first: SimVisionReport,
    pub cameras: u32,
    pub second_camera: SecondCameraReport,
    pub two_view: TwoViewSummary,
    pub depth_error_rms_m: Option<f64>,
    /// The second camera's whole report, for the text.
    #[serde(skip)]
    pub second: SimVisionReport,
}

impl TwoCameraVisionReport {
    pub fn of(s: &TwoViewScore, opts: &SimRunOptions) -> Self {
        let first = SimVisionReport::of(&s.first, opts);
        let second = SimVisionReport::of(&s.second, opts);
        let per_launch: Vec<TwoViewLaunch> = s.launches.clone();
        let l0 = per_launch.first();
        TwoCameraVisionReport {
            cameras: 2,
            second_camera: SecondCameraReport {
                launch: second.launch.clone(),
                per_launch: second.per_launch.clone(),
                overall: second.overall.clone(),
                truth_latency_s: second.truth_latency_s,
                ms_per_frame: second.ms_per_frame,
            },
            two_view: TwoViewSummary {
                launch_points: s.launch_points,
                v0_mps: l0.and_then(|l| l.fit.as_ref().map(|f| f.v0_mps)),
                v0_true_mps: l0.map(|l| l.v0_true_mps),
                v0_rel_error: l0.and_then(|l| l.v0_rel_error),
                max_abs_v0_rel_error: s.max_abs_v0_rel_error,
                mean_abs_v0_rel_error: s.mean_abs_v0_rel_error,
                depth_error_rms_m: s.depth_error_rms_m,
                depth_error_rms_frames_m: s.depth_error_rms_frames_m,
                per_launch,
            },
            depth_error_rms_m: s.depth_error_rms_m,
            first,
            second,
        }
    }
}

impl Report for TwoCameraVisionReport {
    fn text(&self) -> String {
        let mut t = String::new();
        for (i, lp) in self.two_view.launch_points.iter().enumerate() {
            t.push_str(&format!(
                "camera {}: launch point reads {:+.1} mm high ({} of {} frames): center height {:.4} m (profile {:.4} m)\n",
                i + 1,
                1e3 * lp.height_offset_m,
                lp.detected,
                lp.frames,
                lp.center_height_m,
                lp.profile_center_height_m,
            ));
        }
        t.push_str("camera 1:\n");
        t.push_str(&self.first.text());
        t.push_str("camera 2:\n");
        t.push_str(&self.second.text());
        for l in &self.two_view.per_launch {
            match (l.fit.as_ref().map(|f| f.v0_mps), l.fit.as_ref().map(|f| f.v0_sigma_mps), l.clock_offset_fit_s) {
                (Some(v0), Some(sigma), Some(offset_s)) => t.push_str(&format!(
                    "launch {}: two views: v0 {v0:.3} ± {sigma:.3} m/s (true {:.3}, {:+.3} %), depth at the zone {} (error {}), clock offset {:.1} ms (true {:.1} ms)\n",
                    l.launch,
                    l.v0_true_mps,
                    100.0 * l.v0_rel_error.unwrap_or(f64::NAN),
                    l.depth_fit_m.map_or("-".into(), |d| format!("{:.1} mm", 1e3 * d)),
                    l.depth_error_m.map_or("-".into(), |d| format!("{:+.2} mm", 1e3 * d)),
                    1e3 * offset_s,
                    1e3 * l.clock_offset_true_s,
                )),
                _ => t.push_str(&format!(
                    "launch {}: two views: no fit ({})\n",
                    l.launch,
                    l.fit_error.as_deref().unwrap_or("?")
                )),
            }
        }
        let tv = &self.two_view;
        t.push_str(&format!(
            "two views: depth error RMS {} at the strike zone, {} over the frames; |v0 error| max {}\n",
            tv.depth_error_rms_m
                .map_or("-".into(), |d| format!("{:.2} mm", 1e3 * d)),
            tv.depth_error_rms_frames_m
                .map_or("-".into(), |d| format!("{:.2} mm", 1e3 * d)),
            tv.max_abs_v0_rel_error
                .map_or("-".into(), |e| format!("{:.3} %", 100.0 * e)),
        ));
        t
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_track_without_a_fit_is_reported_by_its_error_alone() {
        let e = TrackEntry::Error {
            error: "track fit: too few points".into(),
        };
        assert_eq!(
            serde_json::to_value(&e).unwrap(),
            serde_json::json!({"error": "track fit: too few points"})
        );
    }

    #[test]
    fn non_finite_times_serialize_as_null() {
        let m = FrameMs {
            median: f64::NAN,
            p99: 2.5,
        };
        assert_eq!(
            serde_json::to_value(m).unwrap(),
            serde_json::json!({"median": null, "p99": 2.5})
        );
    }
}
