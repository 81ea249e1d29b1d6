//! `step`, `track`, `trajectory`, `validate`: closed-loop runs on the current
//! rig, their metrics, run logs and plots.

pub(crate) mod stream;

use super::report::{
    Jitter, StepReport, StepTiming, TrackReport, TrackTiming, TripReport, ValidateReport,
};
use super::{make_rig, CmdResult, Ctx, Output};
use anyhow::{bail, Context};
use ballstriker::control::metrics::step_figures;
use ballstriker::control::trajectory::{plan_strike, Limits, Trajectory, TrajectoryError};
use ballstriker::rig::{
    AxisId, AxisMode, Command, ControllerKind, Rig, Sample, Trip, VoltageProgram,
};
use ballstriker::sim::rig::{SimOptions, SimRig};
use clap::Args;
use serde_json::{json, Value};
use std::path::PathBuf;
use stream::{run_phase, Batch, RowKind, Rows, RunStream, Zero};

#[derive(Args, Debug)]
pub struct StepArgs {
    #[arg(long)]
    pub axis: AxisId,
    #[arg(long, allow_hyphen_values = true)]
    pub target_rad: f64,
    /// pid, lqg (pan) or model; default: the profile's
    /// `control.pan_controller` or `control.tilt_controller`.
    #[arg(long)]
    pub controller: Option<ControllerKind>,
    #[arg(long, default_value_t = 3.0, allow_hyphen_values = true)]
    pub duration_s: f64,
    /// Write the run's samples to this CSV as well as to the run log.
    #[arg(long)]
    pub csv: Option<PathBuf>,
}

#[derive(Args, Debug)]
pub struct TrackArgs {
    #[arg(long, default_value = "pan")]
    pub axis: AxisId,
    #[arg(long, allow_hyphen_values = true)]
    pub amplitude_rad: f64,
    #[arg(long, allow_hyphen_values = true)]
    pub freq_hz: f64,
    #[arg(long, default_value = "lqg")]
    pub controller: ControllerKind,
    #[arg(long, default_value_t = 5.0, allow_hyphen_values = true)]
    pub duration_s: f64,
    #[arg(long)]
    pub csv: Option<PathBuf>,
}

#[derive(Args, Debug)]
pub struct TrajectoryArgs {
    #[arg(long, default_value = "pan")]
    pub axis: AxisId,
    #[arg(long, allow_hyphen_values = true)]
    pub to_rad: f64,
    #[arg(long, allow_hyphen_values = true)]
    pub arrive_s: f64,
    #[arg(long, allow_hyphen_values = true)]
    pub velocity_rad_s: f64,
    #[arg(long)]
    pub csv: Option<PathBuf>,
}

#[derive(Args, Debug)]
pub struct ValidateArgs {
    #[arg(long)]
    pub axis: AxisId,
    /// open-loop, step or sine.
    #[arg(long)]
    pub test: String,
    #[arg(long, default_value_t = 3.0, allow_hyphen_values = true)]
    pub duration_s: f64,
}

pub(crate) const RUN_COLUMNS: [&str; 6] = [
    "t_s",
    "ref_rad",
    "pos_rad",
    "vel_est_rad_s",
    "ref_vel_rad_s",
    "torque_nm",
];

const VALIDATION_COLUMNS: [&str; 5] = [
    "t_s",
    "rig_pos_rad",
    "model_pos_rad",
    "rig_vel_rad_s",
    "model_vel_rad_s",
];

fn check_duration(d: f64) -> anyhow::Result<()> {
    if !(d.is_finite() && d > 0.0 && d <= 600.0) {
        bail!(
            "--duration-s must be in (0, 600], got {}",
            ballstriker::inputs::Num(d)
        );
    }
    Ok(())
}

/// The commands and settling time that hold the other axis (the tilt at
/// its set point for pan runs; the pan at zero for tilt runs) before a run.
fn hold(ctx: &Ctx, axis: AxisId) -> (Vec<Command>, f64) {
    let tilt_sp = ctx.profile.profile.control.tilt_setpoint_rad;
    let mut cmds = vec![Command::Arm];
    match axis {
        AxisId::Pan => {
            cmds.push(Command::SetPoint {
                axis: AxisId::Tilt,
                position_rad: tilt_sp,
            });
            cmds.push(Command::SetPoint {
                axis: AxisId::Pan,
                position_rad: 0.0,
            });
        }
        AxisId::Tilt => {
            cmds.push(Command::SetPoint {
                axis: AxisId::Pan,
                position_rad: 0.0,
            });
        }
    }
    (cmds, if axis == AxisId::Pan { 2.5 } else { 0.2 })
}

fn held(trips: &[Trip]) -> anyhow::Result<()> {
    if let Some(t) = trips.first() {
        bail!(
            "the rig tripped while preparing: {} at {:.3} s",
            t.reason.describe(),
            t.t_s
        );
    }
    Ok(())
}

/// Hold the other axis and let it settle, recorded in the run's telemetry.
fn prepare(ctx: &Ctx, rig: &mut dyn Rig, axis: AxisId, run: &mut RunStream) -> anyhow::Result<()> {
    let (cmds, d) = hold(ctx, axis);
    let mut rows = Rows::new(axis, RowKind::Run, Zero::Hold);
    held(&run.run(rig, cmds, d, &mut rows)?)
}

/// Run `cmds` on a rig without recording or signals (the model's run).
fn run_collect(
    rig: &mut dyn Rig,
    cmds: Vec<Command>,
    duration_s: f64,
) -> anyhow::Result<(Vec<Sample>, Vec<Trip>)> {
    let mut out = Vec::new();
    let trips = run_phase(rig, cmds, duration_s, false, |b| {
        let (Batch::Run(s) | Batch::Disarm(s)) = b;
        out.extend_from_slice(s);
        Ok(())
    })?;
    Ok((out, trips))
}

pub fn step(ctx: &Ctx, a: &StepArgs) -> CmdResult {
    check_duration(a.duration_s)?;
    if !a.target_rad.is_finite() {
        bail!("--target-rad must be finite");
    }
    let controller = a.controller.unwrap_or(match a.axis {
        AxisId::Pan => ctx.profile.profile.control.pan_controller,
        AxisId::Tilt => ctx.profile.profile.control.tilt_controller,
    });
    if controller == ControllerKind::Lqg && a.axis != AxisId::Pan {
        bail!("--controller lqg: the LQG is designed for the pan axis only");
    }
    let mut rig = make_rig(ctx)?;
    let mut run = RunStream::start(
        ctx,
        "step",
        &RUN_COLUMNS,
        json!({"axis": a.axis.name(), "controller": controller, "target_rad": a.target_rad}),
        a.csv.as_deref(),
    )?;
    if let Err(e) = prepare(ctx, rig.as_mut(), a.axis, &mut run) {
        return run.stopped(e);
    }
    let cmds = vec![
        Command::SetController {
            axis: a.axis,
            kind: controller,
        },
        Command::SetPoint {
            axis: a.axis,
            position_rad: a.target_rad,
        },
    ];
    // Time zero is the period the loop took the new set point, whatever the
    // host's timing (at wall-clock pace commands land when they land).
    let mut rows = Rows::new(a.axis, RowKind::Run, Zero::Reference(a.target_rad));
    let trips = match run.run(rig.as_mut(), cmds, a.duration_s, &mut rows) {
        Ok(t) => t,
        Err(e) => return run.stopped(e),
    };
    let i = a.axis.index();
    let (samples, start) = rows.logged();
    let t: Vec<f64> = samples.iter().map(|s| s.t_s - start).collect();
    let y: Vec<f64> = samples.iter().map(|s| s.position_rad[i]).collect();
    let u: Vec<f64> = samples.iter().map(|s| s.torque_nm[i]).collect();
    let m = step_figures(&t, &y, &u, a.target_rad);
    let health = rig.health();
    let mut report = StepReport {
        axis: a.axis.name(),
        controller,
        target_rad: a.target_rad,
        rise_time_s: m.rise_time_s,
        settling_time_s: m.settling_time_s,
        // The tilt's requirement: within ±2 mrad (1.3 counts) of the target.
        settling_2mrad_s: m.settling_2mrad_s,
        overshoot_pct: m.overshoot_pct,
        steady_state_error_rad: m.steady_state_error_rad,
        peak_torque_nm: m.peak_torque_nm,
        trips: TripReport::list(&trips),
        timing: rig.is_realtime().then(|| StepTiming::of(&health)),
        link: health.link,
        files: None,
    };
    report.files = Some(run.complete_report(ctx, "step", &report)?);
    Output::report(&report)
}

pub fn track(ctx: &Ctx, a: &TrackArgs) -> CmdResult {
    check_duration(a.duration_s)?;
    if a.axis != AxisId::Pan {
        bail!("--axis: tracking runs on the pan (the tilt only holds set points)");
    }
    if !(a.amplitude_rad.is_finite() && a.amplitude_rad > 0.0 && a.amplitude_rad <= 3.0) {
        bail!(
            "--amplitude-rad must be in (0, 3], got {}",
            ballstriker::inputs::Num(a.amplitude_rad)
        );
    }
    if !(a.freq_hz.is_finite() && a.freq_hz > 0.0 && a.freq_hz <= 20.0) {
        bail!(
            "--freq-hz must be in (0, 20], got {}",
            ballstriker::inputs::Num(a.freq_hz)
        );
    }
    let mut rig = make_rig(ctx)?;
    let mut run = RunStream::start(
        ctx,
        "track",
        &RUN_COLUMNS,
        json!({"axis": a.axis.name(), "controller": a.controller}),
        a.csv.as_deref(),
    )?;
    if let Err(e) = prepare(ctx, rig.as_mut(), a.axis, &mut run) {
        return run.stopped(e);
    }
    let start = rig.now_s();
    let traj = Trajectory::Sine {
        center_rad: 0.0,
        amplitude_rad: a.amplitude_rad,
        freq_hz: a.freq_hz,
        ramp_s: (0.5 / a.freq_hz).min(1.0),
        duration_s: a.duration_s,
    };
    let cmds = vec![
        Command::SetController {
            axis: a.axis,
            kind: a.controller,
        },
        Command::Follow {
            axis: a.axis,
            trajectory: Box::new(traj),
        },
    ];
    let mut rows = Rows::new(a.axis, RowKind::Run, Zero::At(start));
    let trips = match run.run(rig.as_mut(), cmds, a.duration_s, &mut rows) {
        Ok(t) => t,
        Err(e) => return run.stopped(e),
    };
    let samples = &rows.samples;
    let i = a.axis.index();
    // The error while tracking only: not the periods before the loop took
    // the trajectory, nor after a trip dropped the axis to idle.
    let errs: Vec<f64> = samples
        .iter()
        .filter(|s| s.mode[i] == AxisMode::Track)
        .map(|s| s.reference_rad[i] - s.position_rad[i])
        .collect();
    let n = errs.len().max(1) as f64;
    let rms = (errs.iter().map(|e| e * e).sum::<f64>() / n).sqrt();
    let max = errs.iter().fold(0.0f64, |m, e| m.max(e.abs()));
    let peak_torque = samples
        .iter()
        .fold(0.0f64, |m, s| m.max(s.torque_nm[i].abs()));
    let health = rig.health();
    let mut report = TrackReport {
        axis: a.axis.name(),
        controller: a.controller,
        amplitude_rad: a.amplitude_rad,
        freq_hz: a.freq_hz,
        ok: trips.is_empty() && !errs.is_empty(),
        rms_error_rad: rms,
        max_error_rad: max,
        tracking_samples: errs.len(),
        peak_torque_nm: peak_torque,
        trips: TripReport::list(&trips),
        timing: rig.is_realtime().then(|| TrackTiming {
            loop_period_jitter_us: Jitter::of(&health),
            overruns: health.overruns,
        }),
        link: health.link,
        files: None,
    };
    let tripped = !trips.is_empty();
    report.files = Some(run.complete_report(ctx, "track", &report)?);
    let out = Output::report(&report)?;
    // A run that tripped ran, but failed: its report, and exit status 1.
    Ok(if tripped { out.failed() } else { out })
}

pub fn trajectory(ctx: &Ctx, a: &TrajectoryArgs) -> CmdResult {
    if a.axis != AxisId::Pan {
        bail!("--axis: strike trajectories are planned for the pan");
    }
    let lim = Limits {
        velocity_max_rad_s: ctx
            .profile
            .profile
            .control
            .trajectory
            .pan_velocity_max_rad_s,
        accel_max_rad_s2: ctx.profile.profile.control.trajectory.pan_accel_max_rad_s2,
    };
    // The same position limits `step` enforces: a plan that ends (or brakes)
    // beyond them is not feasible on this rig.
    let (pmin, pmax) = (
        ctx.profile.profile.pan.position_min_rad,
        ctx.profile.profile.pan.position_max_rad,
    );
    if !(a.to_rad.is_finite() && a.to_rad >= pmin && a.to_rad <= pmax) {
        bail!(
            "--to-rad {}: outside the pan's position limits [{pmin}, {pmax}] rad",
            ballstriker::inputs::Num(a.to_rad)
        );
    }
    match plan_strike(0.0, a.to_rad, a.arrive_s, a.velocity_rad_s, &lim) {
        Ok(plan) if !(pmin..=pmax).contains(&plan.rest_position_rad) => Ok(Output::new(
            json!({
                "feasible": false,
                "reason": format!(
                    "braking after the strike ends at {:.4} rad, outside the pan's position limits [{pmin}, {pmax}] rad",
                    plan.rest_position_rad
                ),
                "nearest_feasible_arrive_s": Value::Null,
                "peak_velocity_rad_s": Value::Null,
                "peak_accel_rad_s2": Value::Null,
                "limits": lim,
            }),
            format!(
                "refused: braking after the strike ends at {:.4} rad, outside the pan's position limits [{pmin}, {pmax}] rad",
                plan.rest_position_rad
            ),
        )),
        Ok(plan) => {
            if let Some(path) = &a.csv {
                let mut w = csv::Writer::from_path(path)
                    .with_context(|| format!("{}: cannot write", path.display()))?;
                w.write_record(["t_s", "position_rad", "velocity_rad_s", "accel_rad_s2"])?;
                let n = ((plan.rest_s + 0.1) / 0.001).ceil() as usize;
                for k in 0..=n {
                    let t = k as f64 * 0.001;
                    let p = plan.trajectory.sample(t);
                    w.write_record(
                        [t, p.position_rad, p.velocity_rad_s, p.accel_rad_s2]
                            .iter()
                            .map(|v| v.to_string()),
                    )?;
                }
                w.flush()?;
            }
            Ok(Output::new(
                json!({
                    "feasible": true,
                    "reason": Value::Null,
                    "peak_velocity_rad_s": plan.peak_velocity_rad_s,
                    "peak_accel_rad_s2": plan.peak_accel_rad_s2,
                    "rest_s": plan.rest_s,
                    "rest_position_rad": plan.rest_position_rad,
                    "limits": lim,
                }),
                format!(
                    "feasible: peak {:.3} rad/s, {:.2} rad/s^2; back at rest at {:.3} s, {:.4} rad",
                    plan.peak_velocity_rad_s,
                    plan.peak_accel_rad_s2,
                    plan.rest_s,
                    plan.rest_position_rad
                ),
            ))
        }
        Err(TrajectoryError::Infeasible {
            reason,
            nearest_feasible_arrive_s,
        }) => Ok(Output::new(
            json!({
                "feasible": false,
                "reason": reason,
                "nearest_feasible_arrive_s": nearest_feasible_arrive_s,
                "peak_velocity_rad_s": Value::Null,
                "peak_accel_rad_s2": Value::Null,
                "limits": lim,
            }),
            format!("refused: {reason}"),
        )),
        Err(e) => Err(e.into()),
    }
}

pub fn validate(ctx: &Ctx, a: &ValidateArgs) -> CmdResult {
    use ballstriker::model::dynamics::PanTiltModel;
    use ballstriker::model::validation::{explain, prediction_residual, PredictionOptions};
    check_duration(a.duration_s)?;
    let p = &ctx.profile.profile;
    let i = a.axis.index();
    let cmds = match a.test.as_str() {
        "open-loop" => {
            // A constant voltage well above break-away (the report's constant-torque test).
            let v = match a.axis {
                AxisId::Pan => 3.5,
                AxisId::Tilt => 2.5,
            };
            vec![Command::Voltage {
                axis: a.axis,
                program: VoltageProgram {
                    kick_voltage_v: v,
                    kick_duration_s: 0.0,
                    hold_voltage_v: v,
                },
            }]
        }
        "step" => {
            let target = match a.axis {
                AxisId::Pan => 0.5,
                AxisId::Tilt => p.control.tilt_setpoint_rad + 0.3,
            };
            vec![Command::SetPoint {
                axis: a.axis,
                position_rad: target,
            }]
        }
        "sine" => {
            if a.axis != AxisId::Pan {
                bail!("--test sine runs on the pan");
            }
            vec![
                Command::SetController {
                    axis: AxisId::Pan,
                    kind: ControllerKind::Lqg,
                },
                Command::Follow {
                    axis: AxisId::Pan,
                    trajectory: Box::new(Trajectory::Sine {
                        center_rad: 0.0,
                        amplitude_rad: 0.5,
                        freq_hz: 1.0,
                        ramp_s: 0.5,
                        duration_s: a.duration_s,
                    }),
                },
            ]
        }
        other => bail!("--test {other}: expected open-loop, step or sine"),
    };
    // The model first (it moves nothing): the same profile's plant in
    // simulated time with an ideal encoder (still quantised, no noise),
    // driven by the same commands through the same servo loop, so
    // closed-loop tests compare like with like, and the rig's rows pair
    // with it as they come.
    let mut ideal = p.clone();
    ideal.sim.encoder_noise_counts = 0.0;
    let mut model_rig = SimRig::new(&ideal, SimOptions::simulated(ctx.seed()))?;
    let (hold_cmds, hold_s) = hold(ctx, a.axis);
    held(&run_collect(&mut model_rig, hold_cmds, hold_s)?.1)?;
    let (model_samples, _) = run_collect(&mut model_rig, cmds.clone(), a.duration_s)?;
    let mut rig = make_rig(ctx)?;
    let mut run = RunStream::start(
        ctx,
        "validation",
        &VALIDATION_COLUMNS,
        json!({"axis": a.axis.name(), "test": a.test}),
        None,
    )?;
    if let Err(e) = prepare(ctx, rig.as_mut(), a.axis, &mut run) {
        return run.stopped(e);
    }
    let start = rig.now_s();
    let kind = RowKind::Validation {
        model: model_samples.clone(),
    };
    let mut rows = Rows::new(a.axis, kind, Zero::At(start));
    let trips = match run.run(rig.as_mut(), cmds, a.duration_s, &mut rows) {
        Ok(t) => t,
        Err(e) => return run.stopped(e),
    };
    if rows.samples.is_empty() {
        bail!("the rig returned no samples");
    }
    let n = rows.samples.len().min(model_samples.len());
    let samples = &rows.samples[..n];
    let model_pos: Vec<f64> = model_samples[..n]
        .iter()
        .map(|s| s.position_rad[i])
        .collect();
    let model_vel: Vec<f64> = model_samples[..n]
        .iter()
        .map(|s| s.velocity_est_rad_s[i])
        .collect();
    let rig_pos: Vec<f64> = samples.iter().map(|s| s.position_rad[i]).collect();
    let rig_vel: Vec<f64> = samples.iter().map(|s| s.velocity_est_rad_s[i]).collect();
    let stats = |a: &[f64], b: &[f64]| {
        let n = a.len().max(1) as f64;
        let rms = (a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum::<f64>() / n).sqrt();
        let peak = a
            .iter()
            .zip(b)
            .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
        (rms, peak)
    };
    let (pr, pp) = stats(&rig_pos, &model_pos);
    let (vr, vp) = stats(&rig_vel, &model_vel);
    // The model's open-loop prediction of the rig's own record: the rig's
    // samples only. Not on the open-loop test: it spins the axis up to
    // about 10 rad/s, where the prediction leaves 5× (pan) and 40× (tilt)
    // the encoder's floor on the profile's own (exact) world, so it would
    // call the profile's own rig different. Why is not yet known.
    let model = PanTiltModel::from_profile(p);
    let opts = PredictionOptions::default();
    let (prediction, prediction_refused, explained_by) = if a.test == "open-loop" {
        (
            None,
            Some("judged on the step and sine tests only: on the open-loop test's spin-up the prediction departs from the profile's own world".to_string()),
            Vec::new(),
        )
    } else {
        match prediction_residual(&model, &rows.samples, i, p.sim.encoder_noise_counts, &opts)
            .and_then(|r| Ok((r, explain(&model, &rows.samples, i, &opts)?)))
        {
            Ok((r, fits)) => (Some(r), None, fits),
            Err(e) => (None, Some(e.to_string()), Vec::new()),
        }
    };
    let mut report = ValidateReport {
        axis: a.axis.name(),
        test: a.test.clone(),
        rig: rig.name(),
        position_rms_rad: pr,
        position_peak_rad: pp,
        velocity_rms_rad_s: vr,
        velocity_peak_rad_s: vp,
        prediction_over_floor: prediction.as_ref().map(|r| r.rms_rad / r.floor_rad),
        prediction,
        prediction_refused,
        explained_by,
        trips: TripReport::list(&trips),
        files: None,
    };
    report.files = Some(run.complete_report(ctx, "validation", &report)?);
    Output::report(&report)
}
