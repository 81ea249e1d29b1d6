//! `e` in the console: the focused pane's data as the export module's plot
//! kinds expect it (encoders, step, friction, ball-track), and the exporter
//! that renders it to a PNG on a job thread.

use super::app::{ExportJob, Exporter, State};
use super::series::Channel;
use crate::model::ball::BallModel;
use crate::rig::AxisId;
use serde_json::json;
use std::path::PathBuf;
use std::sync::Arc;

/// The export for the focused pane, or why there is nothing to export.
pub fn job_for(s: &State, path: PathBuf) -> Result<ExportJob, String> {
    use super::action::PaneId;
    match s.pane {
        PaneId::Encoders => encoders_job(s, path),
        PaneId::Gains => step_job(s, s.encoders.axis, path),
        PaneId::Vision | PaneId::Strike => ball_track_job(s, path),
        PaneId::Friction => friction_job(s, path),
    }
}

fn encoders_job(s: &State, path: PathBuf) -> Result<ExportJob, String> {
    let e = &s.encoders;
    let (t0, t1) = e.view_span();
    let (t, v) = e.series.columns(t0, t1);
    if t.is_empty() {
        return Err("no encoder samples yet".into());
    }
    let col = |axis: usize, ch: Channel| v[axis][ch.index()].clone();
    Ok(ExportJob {
        kind: "encoders".into(),
        title: format!("encoders, last {} s", e.window_s()),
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
        result: json!({}),
        path,
    })
}

fn step_job(s: &State, axis: AxisId, path: PathBuf) -> Result<ExportJob, String> {
    let e = &s.encoders;
    let (t0, t1) = e.view_span();
    let (t, v) = e.series.columns(t0, t1);
    if t.is_empty() {
        return Err("no encoder samples yet".into());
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
        path,
    })
}

fn ball_track_job(s: &State, path: PathBuf) -> Result<ExportJob, String> {
    let track = &s.vision.track;
    if track.is_empty() {
        return Err("no ball track yet: launch one (l on the Strike pane)".into());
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
        path,
    })
}

fn friction_job(s: &State, path: PathBuf) -> Result<ExportJob, String> {
    let pts = &s.friction.points;
    if pts.is_empty() {
        return Err("no sweep points yet: run a sweep (r)".into());
    }
    let mut result = json!({});
    if let Some(fit) = &s.friction.fit {
        for (key, d) in [("positive", fit.positive), ("negative", fit.negative)] {
            if let Some(d) = d {
                result[key] = json!({
                    "coulomb_nm": d.coulomb_nm,
                    "viscous_nm_s_per_rad": d.viscous_nm_s_per_rad,
                    "r_squared": d.r_squared,
                });
            }
        }
    }
    Ok(ExportJob {
        kind: "friction".into(),
        title: format!(
            "friction sweep, {}",
            s.friction
                .status
                .as_ref()
                .and_then(|st| st.axis)
                .unwrap_or(s.friction.axis)
                .name()
        ),
        columns: vec![
            (
                "torque_nm".into(),
                pts.iter().map(|p| p.torque_nm).collect(),
            ),
            (
                "velocity_rad_s".into(),
                pts.iter().map(|p| p.velocity_rad_s).collect(),
            ),
            (
                "voltage_v".into(),
                pts.iter().map(|p| p.voltage_v).collect(),
            ),
            (
                "flagged".into(),
                pts.iter().map(|p| f64::from(u8::from(p.flagged))).collect(),
            ),
        ],
        result,
        path,
    })
}

/// Size of exported plots, px.
pub const EXPORT_SIZE: (u32, u32) = (1600, 1000);

/// The exporter the console uses: the export module's renderer, to PNG.
pub fn png_exporter(profile_name: String) -> Exporter {
    Arc::new(move |job: &ExportJob| {
        if let Some(dir) = job.path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
        }
        let cols: Vec<(&str, &[f64])> = job
            .columns
            .iter()
            .map(|(n, v)| (n.as_str(), v.as_slice()))
            .collect();
        let caption = crate::export::Caption {
            profile_name: profile_name.clone(),
            title: Some(job.title.clone()),
            ..Default::default()
        };
        crate::export::render_series(
            &job.kind,
            &cols,
            &job.result,
            &caption,
            &job.path,
            EXPORT_SIZE,
        )
        .map_err(|e| e.to_string())?;
        Ok(job.path.clone())
    })
}
