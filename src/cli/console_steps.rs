//! The console's Calibrate pane, the binary's side: how each checklist step
//! runs on the console's rig. A step that drives the rig (the launches of
//! drag and latency, the friction sweeps, the controller check) runs the
//! library's own calls (`strike::calibrate`, `ident::sweep::run_sweep`,
//! `control::metrics`) on the rig the console lends it, with the rig's
//! camera (the simulated world's, drawing the flights the console's rig
//! flies, or the live camera the console was given). A step that only
//! reads the camera or the host (host check, background, camera scale,
//! launch point) is the CLI's own command run in-process, exactly as
//! `calibrate all` runs it. Nothing here reads the simulated world's truth.

use super::{checklist, Ctx};
use anyhow::Context;
use ballstriker::checklist::Step;
use ballstriker::control::metrics::step_figures;
use ballstriker::profile::Profile;
use ballstriker::rig::{AxisId, Command, Rig, Telemetry};
use ballstriker::sim::flight::SharedFlightLog;
use ballstriker::sim::world::World;
use ballstriker::strike::calibrate::{drag_from, observe_launches};
use ballstriker::strike::camera::StrikeCamera;
use ballstriker::strike::live_camera::{LiveInput, LiveStrikeCamera};
use ballstriker::tui::feeds::steps::{Place, StepResult, StepRunner};
use ballstriker::tui::feeds::turn::{CameraTurn, TurnGuard, TURN_WAIT};
use serde_json::json;
use std::path::Path;
use std::sync::Arc;

/// The launches the drag step uses (as `calibrate all`).
const LAUNCHES: u32 = 10;
/// The run folders' telemetry: one sample in ten (as `ident friction` and
/// `step`).
const TELEMETRY_DECIMATION: u64 = crate::cli::servo::stream::TELEMETRY_DECIMATION;

/// What the console's rig has to run the steps with.
#[derive(Clone)]
pub struct ConsoleRig {
    pub global: crate::GlobalArgs,
    /// `--profile` for a step run as its CLI command.
    pub profile_arg: String,
    /// The simulated rig's world and the flights it flies.
    pub sim: Option<(Arc<World>, SharedFlightLog, u64)>,
    /// The live camera of a rig that is not simulated.
    pub live: Option<LiveInput>,
    /// On the simulated rig, the technician's hand on the paddle's marker
    /// (`SimRig::paddle_marker`): the latency step fixes one for its sweeps.
    pub marker: Option<Arc<std::sync::atomic::AtomicBool>>,
    /// Where the steps that drive the rig write their run folders (the
    /// console's session folder), as `ident friction` and `step` write
    /// theirs into the logs folder.
    pub runs_dir: std::path::PathBuf,
    /// A webcam the Vision pane's feed also shows: a step that reads the
    /// camera, and the background comparison, take their turn with it.
    pub turn: Option<CameraTurn>,
}

impl ConsoleRig {
    fn ctx(&self) -> anyhow::Result<Ctx> {
        let loaded = ballstriker::profile::load(&self.profile_arg, &self.global.set)?;
        Ok(Ctx::new(
            self.global.clone(),
            loaded,
            vec!["ballstriker".into(), "tui".into()],
        ))
    }

    /// The context a step's run folder is written with: its manifest's
    /// command line names the console and the step.
    fn ctx_for(&self, step: Step) -> anyhow::Result<Ctx> {
        let loaded = ballstriker::profile::load(&self.profile_arg, &self.global.set)?;
        Ok(Ctx::new(
            self.global.clone(),
            loaded,
            vec![
                "ballstriker".into(),
                "tui".into(),
                format!("(Calibrate: {})", step.name()),
            ],
        ))
    }

    fn place(&self, step: Step) -> Place {
        let sim = self.sim.is_some();
        let camera = sim || self.live.is_some();
        match step {
            Step::HostCheck => Place::Host,
            Step::Background | Step::CameraScale if !sim => Place::Unavailable(
                "on a real camera it is done by hand: see `calibrate status` for its command".into(),
            ),
            Step::Background | Step::CameraScale => Place::Host,
            Step::LaunchPoint | Step::Drag | Step::Latency if !camera => Place::Unavailable(
                "the rig has no camera here: start the console with --camera-dir or --device".into(),
            ),
            Step::LaunchPoint => Place::Host,
            Step::Drag | Step::Latency => Place::Rig,
            Step::FrictionPan | Step::FrictionTilt | Step::ControllerCheck => Place::Rig,
            // On the simulated rig as `calibrate all` runs them: a fresh
            // simulated rig of the same world, its landings the world's.
            Step::TestStrikes if sim => Place::Host,
            Step::TestStrikes => Place::Unavailable(
                "strike from pane 5 (S) and judge the landings there; `calibrate all --only test-strikes` records the step".into(),
            ),
        }
    }

    /// A turn with the webcam the Vision pane shows, for a step that reads
    /// the camera (none without a shared webcam).
    fn camera_turn(&self, step: Step) -> Option<TurnGuard> {
        let reads_camera = matches!(
            step,
            Step::Background | Step::CameraScale | Step::LaunchPoint | Step::Drag | Step::Latency
        );
        self.turn
            .as_ref()
            .filter(|_| reads_camera)
            .map(|t| t.take(TURN_WAIT))
    }

    fn run(
        &self,
        step: Step,
        p: &Profile,
        rig: Option<&mut dyn Rig>,
        progress: &mut dyn FnMut(f64),
        stop: &dyn Fn() -> bool,
    ) -> anyhow::Result<StepResult> {
        let _turn = self.camera_turn(step);
        match (step, rig) {
            (Step::Latency, Some(rig)) => self.paddle_latency(p, rig, progress, stop),
            (Step::Drag, Some(rig)) => self.launches(p, rig, progress, stop),
            (Step::FrictionPan, Some(rig)) => {
                let ctx = self.ctx_for(step)?;
                friction(&ctx, &self.runs_dir, AxisId::Pan, p, rig, progress, stop)
            }
            (Step::FrictionTilt, Some(rig)) => {
                let ctx = self.ctx_for(step)?;
                friction(&ctx, &self.runs_dir, AxisId::Tilt, p, rig, progress, stop)
            }
            (Step::ControllerCheck, Some(rig)) => {
                let ctx = self.ctx_for(step)?;
                controller_check(&ctx, &self.runs_dir, p, rig, progress, stop)
            }
            (Step::LaunchPoint, None) => self.launch_point(),
            (Step::Background, None) => {
                // Learnt as `calibrate all` learns it, beside the records;
                // recorded (with its folder) when the result is accepted.
                let ctx = self.ctx()?;
                let dir = checklist::beside_records(&ctx, "background")?;
                let out = crate::cli::vision::sim_background_unrecorded(&ctx, &dir)?;
                let mut r = StepResult::new(format!(
                    "background learnt from the simulated camera ({})",
                    dir.display()
                ));
                r.files.push(dir.display().to_string());
                if let Some(n) = out.json["summary"]["noise_median"].as_f64() {
                    r = r.value("noise_median_grey_levels", n);
                }
                Ok(r)
            }
            (Step::TestStrikes, None) => {
                let ctx = self.ctx()?;
                let json = match checklist::run_one(&ctx, step, false, &[])? {
                    checklist::StepRun::Ran(json) => json,
                    checklist::StepRun::ByHand(how) => anyhow::bail!("{how}"),
                };
                let num = |k: &str| json[k].as_f64().unwrap_or(f64::NAN);
                let mut r = StepResult::new(format!(
                    "{} of {} test strikes struck at {:.1} m; landing RMS after feedback {:.1} cm (on a fresh simulated rig of this world)",
                    num("hits"),
                    num("launches"),
                    num("target_m"),
                    num("landing_error_rms_after_feedback_m") * 100.0
                ))
                .value("hit_rate", num("hit_rate"))
                .value(
                    "landing_error_rms_after_feedback_m",
                    num("landing_error_rms_after_feedback_m"),
                );
                if let Some(l) = json["log"].as_str() {
                    r.run_logs.push(l.to_string());
                }
                Ok(r)
            }
            (Step::HostCheck | Step::CameraScale, None) => {
                let ctx = self.ctx()?;
                let json = match checklist::run_one(&ctx, step, false, &[])? {
                    checklist::StepRun::Ran(json) => json,
                    checklist::StepRun::ByHand(how) => anyhow::bail!("{how}"),
                };
                let mut r = StepResult::new(match step {
                    Step::HostCheck => "the host check passed".to_string(),
                    _ => format!(
                        "ruler read off the simulated camera: {:.2} px/m",
                        json["px_per_m"].as_f64().unwrap_or(f64::NAN)
                    ),
                });
                if let Some(v) = json["px_per_m"].as_f64() {
                    r = r.value("px_per_m", v);
                }
                Ok(r)
            }
            (s, _) => anyhow::bail!("{} does not run that way here", s.name()),
        }
    }

    /// The saved background against this console's camera now (the
    /// simulated world's, or the live one): none without a camera or a
    /// background saved.
    fn view(&self) -> Option<ballstriker::checklist::BackgroundView> {
        use ballstriker::checklist::{records_path, BackgroundView, Records};
        let camera = match (&self.sim, &self.live) {
            (Some(_), _) => checklist::ViewCamera::Sim,
            (None, Some(live)) => checklist::ViewCamera::Live(live.clone()),
            (None, None) => return None,
        };
        let ctx = match self.ctx() {
            Ok(c) => c,
            Err(e) => return Some(BackgroundView::NoCamera(format!("{e:#}"))),
        };
        let records = records_path(ctx.profile.path.as_deref())
            .ok()
            .and_then(|p| Records::load(&p).ok())?;
        let _turn = self.turn.as_ref().map(|t| t.take(TURN_WAIT));
        checklist::background_view(&ctx, &records, &camera)
    }

    /// The resting ball at the launch point, as `calibrate launch-point`.
    fn launch_point(&self) -> anyhow::Result<StepResult> {
        let ctx = self.ctx()?;
        let mut args: Vec<String> = vec!["calibrate".into(), "launch-point".into()];
        match &self.live {
            Some(LiveInput::Folder(d)) => {
                args.push("--camera-dir".into());
                args.push(d.display().to_string());
            }
            Some(LiveInput::Device(d)) => {
                args.push("--device".into());
                args.push(d.clone());
            }
            None => {}
        }
        let out = checklist::run_step(&ctx, &args)?;
        let v = out.json["camera_center_height_m"]
            .as_f64()
            .context("the launch point gave no camera.center_height_m")?;
        let mut r = StepResult::new(out.text.clone()).value("camera.center_height_m", v);
        if let Some([lo, hi]) = out.json["camera_center_height_ci95_m"]
            .as_array()
            .and_then(|a| Some([a.first()?.as_f64()?, a.get(1)?.as_f64()?]))
        {
            r = r.ci("camera.center_height_m", [lo, hi]);
        }
        Ok(r)
    }

    /// The camera's latency by the paddle on the console's rig, as
    /// `calibrate latency`: a marker on the face (fixed here on the
    /// simulated rig, and taken off after; on a real one the technician's)
    /// swung through the camera's view, against the encoders.
    fn paddle_latency(
        &self,
        p: &Profile,
        rig: &mut dyn Rig,
        progress: &mut dyn FnMut(f64),
        stop: &dyn Fn() -> bool,
    ) -> anyhow::Result<StepResult> {
        use ballstriker::strike::latency_marker::{
            latency_from_marker, observe_marker_sweeps, SweepShape,
        };
        use std::sync::atomic::Ordering;
        const SWEEPS: u32 = 5;
        let mut cam = self.camera(p, rig)?;
        /// Takes the simulated marker off however the step ends.
        struct Off<'a>(Option<&'a std::sync::atomic::AtomicBool>);
        impl Drop for Off<'_> {
            fn drop(&mut self) {
                if let Some(m) = self.0 {
                    m.store(false, Ordering::Relaxed);
                }
            }
        }
        let marker = self.marker.as_deref().filter(|_| self.sim.is_some());
        if let Some(m) = marker {
            m.store(true, Ordering::Relaxed);
        }
        let _off = Off(marker);
        let mut each = |done: u32, of: u32| progress(f64::from(done) / f64::from(of));
        let sweeps = observe_marker_sweeps(
            p,
            rig,
            cam.as_mut(),
            SWEEPS,
            SweepShape::default(),
            &mut each,
            stop,
        )?;
        let fit = latency_from_marker(p, &sweeps)?;
        Ok(StepResult::new(format!(
            "camera latency {:.2} ms (95 % {:.2} to {:.2}) from {} paddle sweeps through the view",
            fit.latency_s * 1e3,
            fit.ci95_s[0] * 1e3,
            fit.ci95_s[1] * 1e3,
            fit.sweeps_used
        ))
        .value("camera.latency_s", fit.latency_s)
        .ci("camera.latency_s", fit.ci95_s))
    }

    /// The console's camera for a step on its rig.
    fn camera(&self, p: &Profile, rig: &mut dyn Rig) -> anyhow::Result<Box<dyn StrikeCamera>> {
        Ok(match (&self.sim, &self.live) {
            (Some((world, flights, seed)), _) => {
                Box::new(ballstriker::sim::strike_camera::SimStrikeCamera::new(
                    p,
                    world.clone(),
                    true,
                    *seed,
                    flights.clone(),
                )?)
            }
            (None, Some(input)) => Box::new(LiveStrikeCamera::open_with(
                p,
                input.clone(),
                rig.host_clock(),
                None,
            )?),
            (None, None) => anyhow::bail!("no camera on this rig"),
        })
    }

    /// Launches on the console's rig, tracked through its camera.
    fn launches(
        &self,
        p: &Profile,
        rig: &mut dyn Rig,
        progress: &mut dyn FnMut(f64),
        stop: &dyn Fn() -> bool,
    ) -> anyhow::Result<StepResult> {
        let mut cam = self.camera(p, rig)?;
        let mut each = |done: u32, of: u32| progress(f64::from(done) / f64::from(of));
        let obs = observe_launches(p, rig, cam.as_mut(), LAUNCHES, &mut each, stop)?;
        let used = obs.iter().filter(|o| o.points.len() >= 5).count();
        let d = drag_from(p, &obs)?;
        let s = d.fit.height_scale;
        let mut r = StepResult::new(format!(
            "drag coefficient {:.4} and height scale {s:.4} from {used} of {LAUNCHES} launches",
            d.drag_coefficient
        ));
        for (k, v) in d.values() {
            r = r.value(k, v);
        }
        r = r.ci("ball.drag_coefficient", d.ci95());
        r = r.ci("camera.distance_m", d.camera_distance_ci95_m);
        Ok(r)
    }
}

/// A friction sweep of `axis` on the console's rig, recorded as `ident
/// friction` records it: a `sweep` run folder in `runs_dir` (its points in
/// `data.csv`, the servo loop's samples in `telemetry.csv`, the fit as the
/// manifest's result), whose folder the step's record keeps for the report.
fn friction(
    ctx: &Ctx,
    runs_dir: &Path,
    axis: AxisId,
    p: &Profile,
    rig: &mut dyn Rig,
    progress: &mut dyn FnMut(f64),
    stop: &dyn Fn() -> bool,
) -> anyhow::Result<StepResult> {
    use crate::cli::report::FrictionReport;
    use ballstriker::export::runlog::RunStatus;
    use ballstriker::export::telemetry::{TelemetryLog, TELEMETRY_FILE};
    use ballstriker::ident::record;
    use ballstriker::ident::save::FrictionUpdate;
    use ballstriker::ident::sweep::{run_sweep, Sweep, SweepConfig};
    let cfg = SweepConfig::for_axis(axis, p);
    let mut sweep = Sweep::new(cfg.clone(), p)?;
    let servo_rate_hz = 1.0 / p.servo.period_s;
    let mut extra = json!({
        "axis": axis.name(),
        "voltages_v": cfg.voltages_v,
        "realtime": rig.is_realtime(),
        "seed": ctx.seed(),
        "telemetry": [TelemetryLog::describe(TELEMETRY_FILE, servo_rate_hz, TELEMETRY_DECIMATION)],
        "console_step": if axis == AxisId::Pan { Step::FrictionPan.name() } else { Step::FrictionTilt.name() },
    });
    if axis == AxisId::Tilt {
        // The tilt's energy balance charges the pan's losses with the
        // profile's pan friction (no pan sweep first in the console).
        extra["pan_friction"] = json!("profile");
    }
    let mut log = super::start_log_in(runs_dir, ctx, "sweep", &record::SWEEP_COLUMNS, extra)?;
    let mut raw = TelemetryLog::create(log.dir(), TELEMETRY_FILE, TELEMETRY_DECIMATION)?;
    let wall = std::time::Instant::now();
    let t0 = rig.now_s();
    let mut logged = 0usize;
    let mut log_err: Option<anyhow::Error> = None;
    let run = run_sweep(
        rig,
        &mut sweep,
        |s| {
            progress(s.progress());
            !stop()
        },
        |s, t| {
            if let Err(e) = raw.telemetry(t) {
                log_err.get_or_insert(e.into());
            }
            while logged < s.points().len() {
                let row = record::sweep_row(&s.points()[logged], s.breakaway_v());
                if let Err(e) = log.row(&row) {
                    log_err.get_or_insert(e.into());
                }
                logged += 1;
            }
        },
    );
    let _ = rig.send(Command::Disarm);
    let rig_s = rig.now_s() - t0;
    let wall_s = wall.elapsed().as_secs_f64();
    if let Some(e) = log_err {
        let _ = log.finish(RunStatus::Failed {
            reason: format!("{e:#}"),
        });
        return Err(e);
    }
    if let Err(e) = run {
        let status = if stop() {
            RunStatus::Interrupted {
                reason: "stopped from the console: the sweep ended at zero voltage, disarmed"
                    .into(),
            }
        } else {
            RunStatus::Aborted {
                reason: e.to_string(),
            }
        };
        let _ = log.finish(status);
        return Err(e.into());
    }
    let fit = match sweep.fit(false) {
        Ok(f) => f,
        Err(e) => {
            let _ = log.finish(RunStatus::Failed {
                reason: e.to_string(),
            });
            return Err(e.into());
        }
    };
    let ba = sweep.breakaway_v();
    let u = FrictionUpdate::from_fit(&fit, ba);
    let report = FrictionReport::of_sweep(
        axis,
        &fit,
        ba,
        sweep.points(),
        (rig_s, wall_s),
        match axis {
            AxisId::Pan => p.pan.friction.clone(),
            AxisId::Tilt => p.tilt.friction.clone(),
        },
    );
    log.set_result(serde_json::to_value(&report)?);
    let dir = log.finish(RunStatus::Completed)?;
    let k = |name: &str| format!("{}.friction.{name}", axis.name());
    let mut r = StepResult::new(format!(
        "{} friction: Coulomb +{:.4} / −{:.4} N·m, viscous +{:.5} / −{:.5} N·m·s/rad",
        axis.name(),
        u.coulomb_positive_nm,
        u.coulomb_negative_nm,
        u.viscous_positive_nm_s_per_rad,
        u.viscous_negative_nm_s_per_rad
    ));
    for (name, v, ci) in [
        (
            "coulomb_positive_nm",
            u.coulomb_positive_nm,
            fit.positive.coulomb_ci95_nm,
        ),
        (
            "viscous_positive_nm_s_per_rad",
            u.viscous_positive_nm_s_per_rad,
            fit.positive.viscous_ci95,
        ),
        (
            "coulomb_negative_nm",
            u.coulomb_negative_nm,
            fit.negative.coulomb_ci95_nm,
        ),
        (
            "viscous_negative_nm_s_per_rad",
            u.viscous_negative_nm_s_per_rad,
            fit.negative.viscous_ci95,
        ),
    ] {
        r = r.value(&k(name), v).ci(&k(name), ci);
    }
    r.run_logs.push(dir.display().to_string());
    Ok(r)
}

/// Grant the rig `dt_s` in small steps, keeping its samples (and handing
/// each batch to `raw`, the run's telemetry, when it has one).
fn hold_for(
    rig: &mut dyn Rig,
    dt_s: f64,
    stop: &dyn Fn() -> bool,
    samples: &mut Vec<ballstriker::rig::Sample>,
    mut raw: Option<&mut ballstriker::export::telemetry::TelemetryLog>,
) -> anyhow::Result<()> {
    let end = rig.now_s() + dt_s;
    while rig.now_s() < end {
        if stop() {
            anyhow::bail!("stopped");
        }
        for t in rig.run_for(0.01)? {
            if let Some(raw) = raw.as_deref_mut() {
                raw.telemetry(&t)?;
            }
            match t {
                Telemetry::Samples(s) => samples.extend(s),
                Telemetry::Trip(trip) => {
                    anyhow::bail!("the rig tripped: {}", trip.reason.describe())
                }
                _ => {}
            }
        }
    }
    Ok(())
}

/// A step of each axis on the console's rig, within the limits `calibrate
/// all` sets (±2 mrad within 1 s, overshoot at most 5 %), each recorded as
/// `step --axis A` records it: a `step` run folder in `runs_dir`.
fn controller_check(
    ctx: &Ctx,
    runs_dir: &Path,
    p: &Profile,
    rig: &mut dyn Rig,
    progress: &mut dyn FnMut(f64),
    stop: &dyn Fn() -> bool,
) -> anyhow::Result<StepResult> {
    let out = steps_of_each_axis(ctx, runs_dir, p, rig, progress, stop);
    let _ = rig.send(Command::Disarm);
    out
}

/// One axis's step, recorded into `log` (rows from the period the loop took
/// the new set point, as `step`), and its figures.
fn one_step(
    p: &Profile,
    rig: &mut dyn Rig,
    axis: AxisId,
    target: f64,
    stop: &dyn Fn() -> bool,
    log: &mut ballstriker::export::runlog::RunLog,
    raw: &mut ballstriker::export::telemetry::TelemetryLog,
) -> anyhow::Result<ballstriker::control::metrics::StepFigures> {
    let kind = match axis {
        AxisId::Pan => p.control.pan_controller,
        AxisId::Tilt => p.control.tilt_controller,
    };
    rig.send(Command::SetController { axis, kind })?;
    let (other, other_rad) = match axis {
        AxisId::Pan => (AxisId::Tilt, p.control.tilt_setpoint_rad),
        AxisId::Tilt => (AxisId::Pan, 0.0),
    };
    rig.send(Command::SetPoint {
        axis: other,
        position_rad: other_rad,
    })?;
    rig.send(Command::SetPoint {
        axis,
        position_rad: 0.0,
    })?;
    let mut ignored = Vec::new();
    hold_for(rig, 1.0, stop, &mut ignored, Some(raw))?;
    let sent_s = rig.now_s();
    rig.send(Command::SetPoint {
        axis,
        position_rad: target,
    })?;
    let mut samples = Vec::new();
    hold_for(rig, 1.5, stop, &mut samples, Some(raw))?;
    let j = axis.index();
    // Time zero: the period the loop took the new set point (a serial rig
    // reports the reference in single precision), else when it was sent.
    let took = |s: &&ballstriker::rig::Sample| {
        (s.reference_rad[j] - target).abs() <= 1e-6 * target.abs().max(1.0)
    };
    let t0 = samples.iter().find(took).map_or(sent_s, |s| s.t_s);
    let kept: Vec<_> = samples.iter().filter(|s| s.t_s >= t0).collect();
    let rows: Vec<[f64; 6]> = kept
        .iter()
        .map(|s| {
            [
                s.t_s - t0,
                s.reference_rad[j],
                s.position_rad[j],
                s.velocity_est_rad_s[j],
                s.reference_velocity_rad_s[j],
                s.torque_nm[j],
            ]
        })
        .collect();
    log.rows_batch(&rows)?;
    let t: Vec<f64> = rows.iter().map(|r| r[0]).collect();
    let y: Vec<f64> = rows.iter().map(|r| r[2]).collect();
    let u: Vec<f64> = rows.iter().map(|r| r[5]).collect();
    let f = step_figures(&t, &y, &u, target);
    rig.send(Command::SetPoint {
        axis,
        position_rad: 0.0,
    })?;
    hold_for(rig, 1.0, stop, &mut ignored, Some(raw))?;
    Ok(f)
}

fn steps_of_each_axis(
    ctx: &Ctx,
    runs_dir: &Path,
    p: &Profile,
    rig: &mut dyn Rig,
    progress: &mut dyn FnMut(f64),
    stop: &dyn Fn() -> bool,
) -> anyhow::Result<StepResult> {
    use crate::cli::report::{StepReport, StepTiming};
    use ballstriker::export::runlog::RunStatus;
    use ballstriker::export::telemetry::{TelemetryLog, TELEMETRY_FILE};
    let mut r = StepResult::new("");
    let mut said = Vec::new();
    rig.send(Command::Arm)?;
    for (i, (axis, target)) in [(AxisId::Pan, 0.5), (AxisId::Tilt, 1.0)]
        .into_iter()
        .enumerate()
    {
        let controller = match axis {
            AxisId::Pan => p.control.pan_controller,
            AxisId::Tilt => p.control.tilt_controller,
        };
        let servo_rate_hz = 1.0 / p.servo.period_s;
        let extra = json!({
            "axis": axis.name(),
            "controller": controller,
            "target_rad": target,
            "realtime": rig.is_realtime(),
            "seed": ctx.seed(),
            "telemetry": [TelemetryLog::describe(TELEMETRY_FILE, servo_rate_hz, TELEMETRY_DECIMATION)],
            "console_step": Step::ControllerCheck.name(),
        });
        let mut log = super::start_log_in(
            runs_dir,
            ctx,
            "step",
            &crate::cli::servo::RUN_COLUMNS,
            extra,
        )?;
        let mut raw = TelemetryLog::create(log.dir(), TELEMETRY_FILE, TELEMETRY_DECIMATION)?;
        let f = match one_step(p, rig, axis, target, stop, &mut log, &mut raw) {
            Ok(f) => f,
            Err(e) => {
                let status = if stop() {
                    RunStatus::Interrupted {
                        reason: "stopped from the console: the rig was disarmed".into(),
                    }
                } else {
                    RunStatus::Failed {
                        reason: format!("{e:#}"),
                    }
                };
                let _ = log.finish(status);
                return Err(e);
            }
        };
        let health = rig.health();
        let report = StepReport {
            axis: axis.name(),
            controller,
            target_rad: target,
            rise_time_s: f.rise_time_s,
            settling_time_s: f.settling_time_s,
            settling_2mrad_s: f.settling_2mrad_s,
            overshoot_pct: f.overshoot_pct,
            steady_state_error_rad: f.steady_state_error_rad,
            peak_torque_nm: f.peak_torque_nm,
            trips: Vec::new(),
            timing: rig.is_realtime().then(|| StepTiming::of(&health)),
            link: health.link,
            files: None,
        };
        log.set_result(serde_json::to_value(&report)?);
        let dir = log.finish(RunStatus::Completed)?;
        r.run_logs.push(dir.display().to_string());
        let settle = f.settling_2mrad_s.unwrap_or(f64::INFINITY);
        progress((i + 1) as f64 / 2.0);
        if !(settle <= checklist::SETTLE_BY_S && f.overshoot_pct <= checklist::MAX_OVERSHOOT_PCT) {
            anyhow::bail!(
                "the {} step to {target} rad: within ±2 mrad after {settle:.3} s, overshoot {:.1} % (limits {} s, {} %; run {})",
                axis.name(),
                f.overshoot_pct,
                checklist::SETTLE_BY_S,
                checklist::MAX_OVERSHOOT_PCT,
                dir.display()
            );
        }
        r = r
            .value(&format!("{}_settling_2mrad_s", axis.name()), settle)
            .value(&format!("{}_overshoot_pct", axis.name()), f.overshoot_pct);
        said.push(format!(
            "{} within ±2 mrad after {settle:.3} s, overshoot {:.1} %",
            axis.name(),
            f.overshoot_pct
        ));
    }
    r.summary = said.join("; ");
    Ok(r)
}

/// The console's step runner on its rig.
pub fn runner(rig_name: String, c: ConsoleRig) -> StepRunner {
    let camera = c.sim.is_some() || c.live.is_some();
    let (a, b, d, e) = (c.clone(), c.clone(), c.clone(), c);
    let r = StepRunner::new(
        rig_name,
        move |step| a.place(step),
        move |step, p, rig, progress, stop| {
            b.run(step, p, rig, progress, stop)
                .map_err(|e| format!("{e:#}").replace(['\n', '\r'], " "))
        },
        move |dir: &Path| {
            let ctx = d.ctx().map_err(|e| format!("{e:#}"))?;
            let out = checklist::report(&ctx, dir).map_err(|e| format!("{e:#}"))?;
            Ok(out.json["report"]
                .as_str()
                .unwrap_or("report.md")
                .to_string())
        },
    );
    if camera {
        r.with_view(move || e.view())
    } else {
        r
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    fn console_rig(
        sim: bool,
        live: Option<LiveInput>,
    ) -> (ConsoleRig, ballstriker::sim::rig::SimRig) {
        let global = crate::Cli::try_parse_from(["ballstriker"]).unwrap().global;
        let loaded =
            ballstriker::profile::parse(ballstriker::profile::EMBEDDED_DEFAULT, "t").unwrap();
        let world = Arc::new(World::perturbed(&loaded, 4).unwrap());
        let rig = ballstriker::sim::rig::SimRig::with_world(
            &loaded.profile,
            &world,
            ballstriker::sim::rig::SimOptions::simulated(4),
        )
        .unwrap();
        let c = ConsoleRig {
            global,
            profile_arg: "rpi-2006".into(),
            sim: sim.then(|| (world, rig.flights(), 4)),
            live,
            marker: sim.then(|| rig.paddle_marker()),
            runs_dir: std::env::temp_dir().join("ballstriker-console-steps-unused"),
            turn: None,
        };
        (c, rig)
    }

    /// The run folder `dir` as the report reads it: its manifest's kind and
    /// status, and its rows.
    fn run_folder(dir: &str) -> ballstriker::export::runlog::RunData {
        ballstriker::export::runlog::RunData::load(Path::new(dir)).unwrap()
    }

    /// Where each step runs: the simulated rig runs all but the test
    /// strikes; a rig without a camera says which steps need one and why.
    #[test]
    fn each_step_says_where_it_runs_on_the_consoles_rig() {
        let (sim, _) = console_rig(true, None);
        let places: Vec<Place> = Step::ALL.iter().map(|s| sim.place(*s)).collect();
        assert_eq!(places[0], Place::Host);
        assert_eq!(sim.place(Step::Drag), Place::Rig);
        assert_eq!(sim.place(Step::FrictionTilt), Place::Rig);
        assert_eq!(sim.place(Step::TestStrikes), Place::Host);
        let (serial, _) = console_rig(false, Some(LiveInput::Folder("/nowhere".into())));
        assert!(
            matches!(serial.place(Step::TestStrikes), Place::Unavailable(w) if w.contains("pane 5"))
        );
        let (bare, _) = console_rig(false, None);
        for s in [Step::LaunchPoint, Step::Drag, Step::Latency] {
            assert!(
                matches!(bare.place(s), Place::Unavailable(ref w) if w.contains("--camera-dir")),
                "{s:?}"
            );
        }
        assert!(matches!(
            bare.place(Step::Background),
            Place::Unavailable(_)
        ));
        assert_eq!(bare.place(Step::FrictionPan), Place::Rig);
        let (folder, _) = console_rig(false, Some(LiveInput::Folder("/nowhere".into())));
        assert_eq!(folder.place(Step::Latency), Place::Rig);
        assert_eq!(folder.place(Step::LaunchPoint), Place::Host);
    }

    /// The test strikes run from the console on the simulated rig (as
    /// `calibrate all` runs them) and leave their run for the report.
    #[test]
    fn the_test_strikes_run_from_the_console_on_the_simulated_rig() {
        let (c, _rig) = console_rig(true, None);
        let p = ballstriker::profile::parse(ballstriker::profile::EMBEDDED_DEFAULT, "t")
            .unwrap()
            .profile;
        let r = c
            .run(Step::TestStrikes, &p, None, &mut |_| {}, &|| false)
            .unwrap();
        let v = |k: &str| r.values.iter().find(|(n, _)| n == k).unwrap().1;
        assert!(v("hit_rate") >= checklist::MIN_STRUCK, "{r:?}");
        assert!(r.summary.contains("test strikes struck"), "{r:?}");
        assert_eq!(r.run_logs.len(), 1, "{r:?}");
        assert!(
            std::path::Path::new(&r.run_logs[0])
                .join("manifest.json")
                .is_file(),
            "{r:?}"
        );
    }

    /// The latency step on the console's simulated rig fixes the paddle's
    /// marker for its sweeps, finds the world's latency (not the launch
    /// method's sum with the launcher's delay), and takes the marker off.
    #[test]
    fn the_latency_step_sweeps_the_paddle_with_a_marker_and_takes_it_off() {
        let (c, mut rig) = console_rig(true, None);
        let loaded =
            ballstriker::profile::parse(ballstriker::profile::EMBEDDED_DEFAULT, "t").unwrap();
        let p = loaded.profile.clone();
        let truth = World::perturbed(&loaded, 4).unwrap().truth(&p);
        let mut seen = Vec::new();
        let r = c
            .run(
                Step::Latency,
                &p,
                Some(&mut rig),
                &mut |f| seen.push(f),
                &|| false,
            )
            .unwrap();
        assert_eq!(seen.len(), 5, "{seen:?}");
        let l = r
            .values
            .iter()
            .find(|(k, _)| k == "camera.latency_s")
            .unwrap()
            .1;
        assert!(
            (l - truth.camera_latency_s).abs() < 1e-3 && truth.launcher_fire_delay_s > 2e-3,
            "{l} against the world's {} (fire delay {})",
            truth.camera_latency_s,
            truth.launcher_fire_delay_s
        );
        assert!(
            !rig.paddle_marker()
                .load(std::sync::atomic::Ordering::Relaxed),
            "the marker was left on"
        );
    }

    /// The controller check on a simulated rig (simulated time): both axes
    /// step within the limits, and a stop ends it at once.
    #[test]
    fn the_controller_check_steps_both_axes_on_the_rig_it_is_lent() {
        let (c, mut rig) = console_rig(true, None);
        let p = ballstriker::profile::parse(ballstriker::profile::EMBEDDED_DEFAULT, "t")
            .unwrap()
            .profile;
        let mut seen = Vec::new();
        let r = c
            .run(
                Step::ControllerCheck,
                &p,
                Some(&mut rig),
                &mut |f| seen.push(f),
                &|| false,
            )
            .unwrap();
        assert_eq!(seen, vec![0.5, 1.0]);
        let v = |k: &str| r.values.iter().find(|(n, _)| n == k).unwrap().1;
        assert!(v("pan_settling_2mrad_s") <= checklist::SETTLE_BY_S, "{r:?}");
        assert!(
            v("tilt_overshoot_pct") <= checklist::MAX_OVERSHOOT_PCT,
            "{r:?}"
        );
        let e = c
            .run(
                Step::ControllerCheck,
                &p,
                Some(&mut rig),
                &mut |_| {},
                &|| true,
            )
            .unwrap_err();
        assert!(e.to_string().contains("stopped"), "{e}");
    }

    /// The pan sweep run through the console's step runner (on the rig the
    /// worker lends it) leaves a `sweep` run folder in the session's folder,
    /// as `ident friction` does; accepted, the step's record keeps it, and
    /// the report the console writes (`r` on pane 6) draws its friction plot
    /// into a PNG that reads back at the report's size.
    #[test]
    fn a_friction_step_in_the_console_leaves_a_run_folder_the_report_plots() {
        use ballstriker::checklist::{Outcome, Records, StepRecord};
        use ballstriker::tui::feeds::rig::Update;
        use ballstriker::tui::feeds::steps::CalibCancel;
        use ballstriker::tui::feeds::steps::StepUpdate;
        let own = tempfile::tempdir().unwrap();
        std::env::set_var("BALLSTRIKER_RIG_PROFILES", own.path());
        let session = tempfile::tempdir().unwrap();
        let (mut c, mut rig) = console_rig(true, None);
        c.runs_dir = session.path().join("calibration-runs");
        let loaded =
            ballstriker::profile::parse(ballstriker::profile::EMBEDDED_DEFAULT, "t").unwrap();
        let steps = runner("sim".into(), c);
        let (tx, rx) = crossbeam_channel::unbounded();
        steps.run_blocking(
            Step::FrictionPan,
            &loaded.profile,
            Some(&mut rig),
            &tx,
            &CalibCancel::default(),
        );
        let result = rx
            .try_iter()
            .find_map(|u| match u {
                Update::Step(StepUpdate::Finished(Step::FrictionPan, r)) => Some(r),
                _ => None,
            })
            .expect("the step finished")
            .unwrap();
        assert_eq!(result.run_logs.len(), 1, "{result:?}");
        let log = &result.run_logs[0];
        assert!(
            Path::new(log).starts_with(session.path().join("calibration-runs")),
            "{log}"
        );
        let data = run_folder(log);
        assert_eq!(data.manifest.kind, "sweep");
        assert_eq!(
            data.state(),
            ballstriker::export::runlog::RunState::Completed
        );
        assert!(data.rows() > 10, "{} points", data.rows());
        assert!(data.column("torque_nm").is_some() && data.column("velocity_rad_s").is_some());
        assert!(Path::new(log).join("telemetry.csv").is_file());
        let fitted = data.manifest.result["positive"]["coulomb_nm"]
            .as_f64()
            .unwrap();
        let (_, v) = result
            .values
            .iter()
            .find(|(k, _)| k == "pan.friction.coulomb_positive_nm")
            .unwrap();
        assert_eq!(fitted, *v);
        // Accepted as the pane accepts it: the record keeps the run folder.
        let mut rec = StepRecord::now(Step::FrictionPan, "sim", &loaded, Outcome::Ok)
            .with_values(result.values.iter().map(|(k, v)| (k.as_str(), *v)));
        for l in &result.run_logs {
            rec = rec.with_run_log(l);
        }
        let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("profiles/rpi-2006.toml");
        let at = ballstriker::checklist::record(Some(&shipped), rec).unwrap();
        assert!(at.starts_with(own.path()), "{}", at.display());
        assert_eq!(
            Records::load(&at)
                .unwrap()
                .latest(Step::FrictionPan)
                .unwrap()
                .run_logs,
            result.run_logs
        );
        // The console's report.
        let out = session.path().join("report");
        steps.spawn_report(out.clone(), tx.clone()).unwrap();
        let written = rx
            .recv_timeout(std::time::Duration::from_secs(60))
            .map(|u| match u {
                Update::Step(StepUpdate::Report(r)) => r,
                other => panic!("{other:?}"),
            })
            .unwrap()
            .unwrap();
        assert_eq!(Path::new(&written), out.join("report.md"));
        let md = std::fs::read_to_string(&written).unwrap();
        assert!(md.contains("(friction-pan-1.png)"), "{md}");
        let png = out.join("friction-pan-1.png");
        let image = ballstriker::vision::frame_file::read_image_file(
            &png,
            &ballstriker::vision::frame_file::FrameRule::default(),
            ballstriker::vision::image_io::Pixels::Color,
        )
        .unwrap();
        use opencv::prelude::MatTraitConst;
        assert_eq!((image.cols(), image.rows()), (1600, 1000));
    }

    /// The controller check leaves one `step` run folder per axis, each
    /// with the run's rows from the set point's period and its figures as
    /// the result, and the step plot draws from each.
    #[test]
    fn the_controller_check_leaves_a_step_run_folder_per_axis() {
        let session = tempfile::tempdir().unwrap();
        let (mut c, mut rig) = console_rig(true, None);
        c.runs_dir = session.path().to_path_buf();
        let p = ballstriker::profile::parse(ballstriker::profile::EMBEDDED_DEFAULT, "t")
            .unwrap()
            .profile;
        let r = c
            .run(
                Step::ControllerCheck,
                &p,
                Some(&mut rig),
                &mut |_| {},
                &|| false,
            )
            .unwrap();
        assert_eq!(r.run_logs.len(), 2, "{r:?}");
        for (log, (axis, target)) in r.run_logs.iter().zip([("pan", 0.5), ("tilt", 1.0)]) {
            let data = run_folder(log);
            assert_eq!(data.manifest.kind, "step");
            assert_eq!(data.manifest.result["axis"], axis);
            assert_eq!(data.manifest.result["target_rad"], target);
            let t = data.column("t_s").unwrap();
            assert_eq!(t[0], 0.0);
            assert!(t.last().unwrap() > &1.4, "{:?}", t.last());
            assert_eq!(data.column("ref_rad").unwrap()[0], target);
            let png = session.path().join(format!("{axis}.png"));
            ballstriker::export::plots::export_plot(&data, "step", &png, (800, 500)).unwrap();
            assert!(png.is_file());
        }
    }

    /// The console's background step learns the simulated camera's view
    /// beside the records, and its result names the folder (kept in the
    /// record when accepted); the console's comparison finds the same view
    /// matching, and a console on another seed (another scene) differing.
    #[test]
    fn the_consoles_background_is_compared_with_its_camera() {
        use ballstriker::checklist::{BackgroundView, Outcome, StepRecord};
        let own = tempfile::tempdir().unwrap();
        std::env::set_var("BALLSTRIKER_RIG_PROFILES", own.path());
        let (c, _rig) = console_rig(true, None);
        let p = ballstriker::profile::parse(ballstriker::profile::EMBEDDED_DEFAULT, "t")
            .unwrap()
            .profile;
        assert_eq!(c.view(), None, "no background saved yet");
        let r = c
            .run(Step::Background, &p, None, &mut |_| {}, &|| false)
            .unwrap();
        assert_eq!(r.files.len(), 1, "{r:?}");
        assert!(Path::new(&r.files[0]).join("background.png").is_file());
        let loaded = ballstriker::profile::load("rpi-2006", &[]).unwrap();
        let mut rec = StepRecord::now(Step::Background, "sim", &loaded, Outcome::Ok);
        for f in &r.files {
            rec = rec.with_file(f);
        }
        ballstriker::checklist::record(loaded.path.as_deref(), rec).unwrap();
        match c.view() {
            Some(BackgroundView::Compared { differs: false, .. }) => {}
            other => panic!("the same view: {other:?}"),
        }
        let mut elsewhere = c.clone();
        elsewhere.global.seed = Some(c.global.seed.unwrap_or(loaded.profile.sim.seed) + 1);
        match elsewhere.view() {
            Some(BackgroundView::Compared {
                differs: true,
                found,
            }) => assert!(found.contains("% of pixels changed"), "{found}"),
            other => panic!("another scene: {other:?}"),
        }
    }
}
