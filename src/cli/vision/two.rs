//! `vision --input A --input2 B`: two recordings or cameras of the same
//! launches, seen through the profile's `[camera]` and `[camera2]`. Each
//! view is read, detected and fitted on its own clock (both at once, as two
//! cameras deliver their frames together); then the launches are paired and
//! fitted together into the 3-D path, reported the way `vision --sim
//! --cameras 2` reports it, without the truth only the simulated world has.

use super::args::VisionArgs;
use super::view::{prepare_view, ViewInput};
use crate::cli::report::Report;
use crate::cli::report_vision::VisionReport;
use crate::cli::{CmdResult, Ctx, Output};
use anyhow::{anyhow, Context};
use ballstriker::model::ball::BallModel;
use ballstriker::vision::track::FitOptions;
use ballstriker::vision::two_input::{fit_paired_views, view_tracks, PairedLaunch};
use ballstriker::vision::two_view::LateralFit;
use ballstriker::vision::worker::WorkerOptions;
use serde::Serialize;

/// One launch seen by both inputs, fitted together.
#[derive(Debug, Clone, Serialize)]
pub struct TwoInputLaunchReport {
    pub launch: u32,
    pub v0_mps: Option<f64>,
    pub v0_sigma_mps: Option<f64>,
    /// The ball's offset along the first camera's line of sight at the
    /// strike zone, m.
    pub depth_fit_m: Option<f64>,
    /// The second input's clock less the first's at the launch, s.
    pub clock_offset_fit_s: Option<f64>,
    /// Each view's own launch speed, on its own clock.
    pub first_v0_mps: Option<f64>,
    pub second_v0_mps: Option<f64>,
    pub first_lateral: Option<LateralFit>,
    pub second_lateral: Option<LateralFit>,
    pub fit_error: Option<String>,
}

impl From<&PairedLaunch> for TwoInputLaunchReport {
    fn from(l: &PairedLaunch) -> Self {
        let f = l.fit.as_ref();
        TwoInputLaunchReport {
            launch: l.launch,
            v0_mps: f.map(|f| f.v0_mps),
            v0_sigma_mps: f.map(|f| f.v0_sigma_mps),
            depth_fit_m: l.depth_fit_m,
            clock_offset_fit_s: f.map(|f| f.clock_offset_s),
            first_v0_mps: f.map(|f| f.first.v0_mps),
            second_v0_mps: f.map(|f| f.second.v0_mps),
            first_lateral: f.map(|f| f.first_lateral),
            second_lateral: f.map(|f| f.second_lateral),
            fit_error: l.fit_error.clone(),
        }
    }
}

/// The two inputs fitted together, over the launches (`v0_mps` and
/// `depth_fit_m`: the first launch's).
#[derive(Debug, Clone, Serialize)]
pub struct TwoInputSummary {
    pub v0_mps: Option<f64>,
    pub v0_sigma_mps: Option<f64>,
    pub depth_fit_m: Option<f64>,
    pub per_launch: Vec<TwoInputLaunchReport>,
}

/// `vision --input A --input2 B`: the first input's report as for one input,
/// the second's, and the two views fitted together.
#[derive(Debug, Clone, Serialize)]
pub struct TwoInputVisionReport {
    #[serde(flatten)]
    pub first: VisionReport,
    pub cameras: u32,
    pub second_camera: VisionReport,
    pub two_view: TwoInputSummary,
}

impl TwoInputVisionReport {
    pub fn of(first: VisionReport, second: VisionReport, paired: &[PairedLaunch]) -> Self {
        let per_launch: Vec<TwoInputLaunchReport> =
            paired.iter().map(TwoInputLaunchReport::from).collect();
        let l0 = per_launch.first();
        TwoInputVisionReport {
            first,
            cameras: 2,
            second_camera: second,
            two_view: TwoInputSummary {
                v0_mps: l0.and_then(|l| l.v0_mps),
                v0_sigma_mps: l0.and_then(|l| l.v0_sigma_mps),
                depth_fit_m: l0.and_then(|l| l.depth_fit_m),
                per_launch,
            },
        }
    }
}

impl Report for TwoInputVisionReport {
    fn text(&self) -> String {
        let mut t = String::from("camera 1:\n");
        t.push_str(&self.first.text());
        t.push_str("camera 2:\n");
        t.push_str(&self.second_camera.text());
        for l in &self.two_view.per_launch {
            match (l.v0_mps, l.v0_sigma_mps, l.clock_offset_fit_s) {
                (Some(v0), Some(sigma), Some(offset_s)) => t.push_str(&format!(
                    "launch {}: two views: v0 {v0:.3} ± {sigma:.3} m/s, depth at the zone {}, clock offset {:.1} ms\n",
                    l.launch,
                    l.depth_fit_m
                        .map_or("-".into(), |d| format!("{:.1} mm", 1e3 * d)),
                    1e3 * offset_s,
                )),
                _ => t.push_str(&format!(
                    "launch {}: two views: no fit ({})\n",
                    l.launch,
                    l.fit_error.as_deref().unwrap_or("?")
                )),
            }
        }
        t
    }
}

/// Run both inputs and fit their launches together.
pub fn run_two(ctx: &Ctx, a: &VisionArgs, first: ViewInput, second: ViewInput) -> CmdResult {
    let p = &ctx.profile.profile;
    let p2 = p.second_view().ok_or_else(|| {
        anyhow!("--input2: the profile has no [camera2] section for the second camera")
    })?;
    let name = |v: &ViewInput| format!("{} {}", v.flag, ballstriker::inputs::clip(&v.input));
    let (name1, name2) = (name(&first), name(&second));
    let v1 = prepare_view(ctx, a, p, &first).with_context(|| name1.clone())?;
    let v2 = prepare_view(ctx, a, &p2, &second).with_context(|| name2.clone())?;
    // Both at once: two cameras deliver their frames together.
    let (r1, r2) = std::thread::scope(|s| {
        let h = s.spawn(|| v2.run());
        let r1 = v1.run();
        (r1, h.join())
    });
    let (rep1, res1, sum1) = r1.with_context(|| name1.clone())?;
    let (rep2, res2, sum2) = r2
        .map_err(|_| anyhow!("the second input's reader panicked"))?
        .with_context(|| name2.clone())?;
    let model = BallModel::from_profile(p);
    let fit = FitOptions {
        strike_height_m: Some(p.strike.zone_height_m),
        ..FitOptions::default()
    };
    let gap_s = WorkerOptions::default().launch_gap_s;
    let t1 = view_tracks(&res1, sum1.clock, p.camera.exposure_s, gap_s);
    let t2 = view_tracks(&res2, sum2.clock, p2.camera.exposure_s, gap_s);
    let paired =
        fit_paired_views(&model, &t1, &t2, &fit).with_context(|| format!("{name1} and {name2}"))?;
    Output::report(&TwoInputVisionReport::of(rep1, rep2, &paired))
}
