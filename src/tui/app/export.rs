//! `e` in the console: the focused pane's data as the export module's plot
//! kinds expect it (encoders, step, friction, ball-track).

use crate::export::plots::{caption_gains, Caption};
use crate::model::ball::BallModel;
use crate::rig::AxisId;
use crate::tui::effect::Level;
use crate::tui::feeds::export::{export_stamp, ExportJob};
use crate::tui::feeds::rig::Update;
use crate::tui::series::Channel;
use crate::tui::state::State;
use serde_json::json;
use std::path::PathBuf;

/// Why the focused pane has nothing to export yet.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum NothingToExport {
    #[error("no encoder samples yet")]
    NoEncoderSamples,
    #[error("no ball track yet: launch one (l on the Strike pane)")]
    NoBallTrack,
    #[error("no sweep points yet: run a sweep (r)")]
    NoSweepPoints,
    #[error("the Calibrate pane's plots are in its report: r writes it")]
    CalibrationReport,
}

/// The export for the focused pane, or why there is nothing to export.
pub fn job_for(s: &State, path: PathBuf) -> Result<ExportJob, NothingToExport> {
    use crate::tui::action::PaneId;
    let mut job = match s.pane {
        PaneId::Encoders => encoders_job(s, path),
        PaneId::Gains => step_job(s, s.encoders.axis, path),
        PaneId::Strike if !s.strike.strikes.history.is_empty() => strikes_job(s, path),
        PaneId::Vision | PaneId::Strike => ball_track_job(s, path),
        PaneId::Friction => friction_job(s, path),
        PaneId::Calibrate => Err(NothingToExport::CalibrationReport),
    }?;
    job.caption = caption(s);
    if s.pane == PaneId::Encoders {
        job.caption.lines = stats_lines(s);
    }
    Ok(job)
}

/// The caption of the console's plots: the console session's run (its log's
/// id and start; now, and no id, without a log) and the gains in the loop.
pub fn caption(s: &State) -> Caption {
    let start = match &s.status.run {
        Some(r) => r.start.clone(),
        None => crate::export::runlog::now_rfc3339(),
    };
    let id = s.status.run.as_ref().map(|r| r.id.as_str()).unwrap_or("");
    let mut c = Caption::for_run(
        &s.profile.meta.name,
        caption_gains(&s.gains.applied),
        &start,
        id,
    );
    c.rig = s.status.rig_name.clone();
    c.profile_source = s
        .profile_path
        .as_ref()
        .map_or_else(|| "embedded".into(), |p| p.display().to_string());
    let [pan, tilt] = s.encoders.controller;
    c.controllers = format!("pan {}, tilt {}", pan.name(), tilt.name());
    c
}

/// The strike history: the same columns a strike run's log holds.
fn strikes_job(s: &State, path: PathBuf) -> Result<ExportJob, NothingToExport> {
    let h = &s.strike.strikes.history;
    let col = |f: &dyn Fn(&crate::strike::sequence::StrikeRecord) -> Option<f64>| {
        h.iter()
            .map(|r| f(r).unwrap_or(f64::NAN))
            .collect::<Vec<f64>>()
    };
    Ok(ExportJob {
        kind: "strikes".into(),
        title: format!("{} strikes", h.len()),
        columns: vec![
            ("strike".into(), (0..h.len()).map(|i| i as f64).collect()),
            ("error_m".into(), col(&|r| r.error_m)),
            ("target_m".into(), col(&|r| Some(r.target_m))),
            ("lateral_error_m".into(), col(&|r| r.lateral_error_m)),
            ("landing_m".into(), col(&|r| r.landing_m)),
            (
                "correction_range_m".into(),
                col(&|r| Some(r.corrections.range_m)),
            ),
            (
                "met_square".into(),
                col(&|r| r.plan.map(|p| if p.met_square { 1.0 } else { 0.0 })),
            ),
        ],
        // What the session's folder holds too: `export --plot strikes`
        // from it draws the same figure.
        result: json!({}),
        caption: Default::default(),
        path,
        csv: None,
    })
}

/// The visible window, or A to B when both marks are set: the encoders'
/// plot with the cursor and marks, the window's statistics in the caption,
/// and the same rows as a CSV beside the PNG.
fn encoders_job(s: &State, path: PathBuf) -> Result<ExportJob, NothingToExport> {
    let e = &s.encoders;
    let (t0, t1) = e.stats_span();
    let (t, v) = e.series.columns(t0, t1);
    if t.is_empty() {
        return Err(NothingToExport::NoEncoderSamples);
    }
    let col = |axis: usize, ch: Channel| v[axis][ch.index()].clone();
    let ab = matches!(e.cursor, Some(c) if c.a_s.is_some() && c.b_s.is_some());
    let marks: Vec<serde_json::Value> = e
        .cursor
        .map(|c| {
            [("cursor", Some(c.t_s)), ("A", c.a_s), ("B", c.b_s)]
                .into_iter()
                .filter_map(|(n, t)| t.map(|t| json!({"name": n, "t_s": t})))
                .collect()
        })
        .unwrap_or_default();
    let csv = path.with_extension("csv");
    Ok(ExportJob {
        kind: "encoders".into(),
        title: if ab {
            format!("encoders, A–B {t0:.3}–{t1:.3} s")
        } else {
            format!("encoders, {t0:.3}–{t1:.3} s (window {} s)", e.window_s())
        },
        columns: vec![
            ("t_s".into(), t),
            ("pan_rad".into(), col(0, Channel::Position)),
            ("tilt_rad".into(), col(1, Channel::Position)),
            ("pan_vel_rad_s".into(), col(0, Channel::VelocityEstimated)),
            ("tilt_vel_rad_s".into(), col(1, Channel::VelocityEstimated)),
            ("pan_ref_rad".into(), col(0, Channel::ReferencePosition)),
            ("tilt_ref_rad".into(), col(1, Channel::ReferencePosition)),
            ("pan_torque_nm".into(), col(0, Channel::Torque)),
            ("tilt_torque_nm".into(), col(1, Channel::Torque)),
        ],
        result: json!({ "marks": marks }),
        caption: Default::default(),
        path,
        csv: Some(csv),
    })
}

/// The window's statistics as caption lines: one per axis and series.
pub fn stats_lines(s: &State) -> Vec<String> {
    use crate::tui::widgets::num;
    let e = &s.encoders;
    let mut out = Vec::new();
    for axis in AxisId::ALL {
        for st in e.window_stats(axis.index()) {
            out.push(format!(
                "{} {}: n {}  mean {}  σ {}  rms {}  min {}  max {}  p-p {}",
                axis.name(),
                st.name,
                st.n,
                num(st.mean, 4),
                num(st.std, 4),
                num(st.rms, 4),
                num(st.min, 4),
                num(st.max, 4),
                num(st.peak_to_peak, 4)
            ));
        }
    }
    out
}

fn step_job(s: &State, axis: AxisId, path: PathBuf) -> Result<ExportJob, NothingToExport> {
    let e = &s.encoders;
    let (t0, t1) = e.view_span();
    let (t, v) = e.series.columns(t0, t1);
    if t.is_empty() {
        return Err(NothingToExport::NoEncoderSamples);
    }
    let a = axis.index();
    Ok(ExportJob {
        kind: "step".into(),
        title: format!("{} response with the live gains", axis.name()),
        columns: vec![
            ("t_s".into(), t),
            (
                "ref_rad".into(),
                v[a][Channel::ReferencePosition.index()].clone(),
            ),
            ("pos_rad".into(), v[a][Channel::Position.index()].clone()),
            (
                "vel_est_rad_s".into(),
                v[a][Channel::VelocityEstimated.index()].clone(),
            ),
            ("torque_nm".into(), v[a][Channel::Torque.index()].clone()),
        ],
        result: json!({ "axis": axis.name() }),
        caption: Default::default(),
        path,
        csv: None,
    })
}

fn ball_track_job(s: &State, path: PathBuf) -> Result<ExportJob, NothingToExport> {
    let track = &s.vision.track;
    if track.is_empty() {
        return Err(NothingToExport::NoBallTrack);
    }
    let model = BallModel::from_profile(&s.profile);
    let t: Vec<f64> = track.iter().map(|p| p.t_s).collect();
    let y: Vec<f64> = track.iter().map(|p| p.height_m).collect();
    let mut columns = vec![("t_s".to_string(), t.clone()), ("y_m".to_string(), y)];
    let mut result = json!({});
    if let Some(f) = s.vision.fit {
        let fit_y: Vec<f64> = t
            .iter()
            .map(|ti| {
                model
                    .vertical_state(f.v0_mps, (ti - f.launch_t_s).max(0.0))
                    .0
            })
            .collect();
        columns.push(("fit_y_m".into(), fit_y));
        result = json!({ "v0_mps": f.v0_mps, "v0_sigma_mps": f.v0_sigma_mps });
    }
    Ok(ExportJob {
        kind: "ball-track".into(),
        title: "ball track and drag fit".into(),
        columns,
        result,
        caption: Default::default(),
        path,
        csv: None,
    })
}

fn friction_job(s: &State, path: PathBuf) -> Result<ExportJob, NothingToExport> {
    let fr = &s.friction;
    if fr.points.is_empty() {
        return Err(NothingToExport::NoSweepPoints);
    }
    Ok(ExportJob {
        kind: "friction".into(),
        title: format!(
            "friction sweep, {}",
            fr.status
                .as_ref()
                .and_then(|st| st.axis)
                .unwrap_or(fr.axis)
                .name()
        ),
        columns: fr.plot_columns(),
        result: fr.plot_result(),
        caption: Default::default(),
        path,
        csv: None,
    })
}

impl super::App {
    /// `e`: the focused pane's export, written by a job thread.
    pub(super) fn export(&mut self) {
        let s = &mut self.state;
        let path = self
            .export_dir
            .join(format!("{}-{}.png", s.pane.slug(), export_stamp()));
        let job = match job_for(s, path) {
            Ok(j) => j,
            Err(e) => return s.say(Level::Warn, format!("nothing to export: {e}")),
        };
        s.exports_pending += 1;
        s.say(Level::Info, format!("exporting {} …", job.path.display()));
        let exporter = self.exporter.clone();
        let tx = self.jobs.clone();
        let spawned = std::thread::Builder::new()
            .name("export".into())
            .spawn(move || {
                let r = exporter(&job);
                let _ = tx.send(Update::Exported(r));
            });
        if let Err(e) = spawned {
            self.state.exports_pending -= 1;
            self.state
                .say(Level::Error, format!("cannot start the export: {e}"));
        }
    }
}
