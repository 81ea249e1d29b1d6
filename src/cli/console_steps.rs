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
use std::path::Path;
use std::sync::Arc;

/// The launches the drag step uses (as `calibrate all`).
const LAUNCHES: u32 = 10;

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
            Step::TestStrikes => Place::Unavailable(
                "strike from pane 5 (S) and judge the landings there; `calibrate all --only test-strikes` records the step".into(),
            ),
        }
    }

    fn run(
        &self,
        step: Step,
        p: &Profile,
        rig: Option<&mut dyn Rig>,
        progress: &mut dyn FnMut(f64),
        stop: &dyn Fn() -> bool,
    ) -> anyhow::Result<StepResult> {
        match (step, rig) {
            (Step::Latency, Some(rig)) => self.paddle_latency(p, rig, progress, stop),
            (Step::Drag, Some(rig)) => self.launches(p, rig, progress, stop),
            (Step::FrictionPan, Some(rig)) => friction(AxisId::Pan, p, rig, progress, stop),
            (Step::FrictionTilt, Some(rig)) => friction(AxisId::Tilt, p, rig, progress, stop),
            (Step::ControllerCheck, Some(rig)) => controller_check(p, rig, progress, stop),
            (Step::LaunchPoint, None) => self.launch_point(),
            (Step::HostCheck | Step::Background | Step::CameraScale, None) => {
                let ctx = self.ctx()?;
                let json = match checklist::run_one(&ctx, step, false, &[])? {
                    checklist::StepRun::Ran(json) => json,
                    checklist::StepRun::ByHand(how) => anyhow::bail!("{how}"),
                };
                let mut r = StepResult::new(match step {
                    Step::HostCheck => "the host check passed".to_string(),
                    Step::Background => format!(
                        "background learnt from the simulated camera ({})",
                        json["out"].as_str().unwrap_or("")
                    ),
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

/// A friction sweep of `axis` on the console's rig.
fn friction(
    axis: AxisId,
    p: &Profile,
    rig: &mut dyn Rig,
    progress: &mut dyn FnMut(f64),
    stop: &dyn Fn() -> bool,
) -> anyhow::Result<StepResult> {
    use ballstriker::ident::save::FrictionUpdate;
    use ballstriker::ident::sweep::{run_sweep, Sweep, SweepConfig};
    let mut sweep = Sweep::new(SweepConfig::for_axis(axis, p), p)?;
    let run = run_sweep(
        rig,
        &mut sweep,
        |s| {
            progress(s.progress());
            !stop()
        },
        |_, _| {},
    );
    let _ = rig.send(Command::Disarm);
    run?;
    let fit = sweep.fit(false)?;
    let u = FrictionUpdate::from_fit(&fit, sweep.breakaway_v());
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
    Ok(r)
}

/// Grant the rig `dt_s` in small steps, keeping its samples.
fn hold_for(
    rig: &mut dyn Rig,
    dt_s: f64,
    stop: &dyn Fn() -> bool,
    samples: &mut Vec<ballstriker::rig::Sample>,
) -> anyhow::Result<()> {
    let end = rig.now_s() + dt_s;
    while rig.now_s() < end {
        if stop() {
            anyhow::bail!("stopped");
        }
        for t in rig.run_for(0.01)? {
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
/// all` sets (±2 mrad within 1 s, overshoot at most 5 %).
fn controller_check(
    p: &Profile,
    rig: &mut dyn Rig,
    progress: &mut dyn FnMut(f64),
    stop: &dyn Fn() -> bool,
) -> anyhow::Result<StepResult> {
    let out = steps_of_each_axis(p, rig, progress, stop);
    let _ = rig.send(Command::Disarm);
    out
}

fn steps_of_each_axis(
    p: &Profile,
    rig: &mut dyn Rig,
    progress: &mut dyn FnMut(f64),
    stop: &dyn Fn() -> bool,
) -> anyhow::Result<StepResult> {
    let mut r = StepResult::new("");
    let mut said = Vec::new();
    rig.send(Command::Arm)?;
    for (i, (axis, target)) in [(AxisId::Pan, 0.5), (AxisId::Tilt, 1.0)]
        .into_iter()
        .enumerate()
    {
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
        hold_for(rig, 1.0, stop, &mut ignored)?;
        let t0 = rig.now_s();
        rig.send(Command::SetPoint {
            axis,
            position_rad: target,
        })?;
        let mut samples = Vec::new();
        hold_for(rig, 1.5, stop, &mut samples)?;
        let j = axis.index();
        let kept: Vec<_> = samples.iter().filter(|s| s.t_s >= t0).collect();
        let t: Vec<f64> = kept.iter().map(|s| s.t_s - t0).collect();
        let y: Vec<f64> = kept.iter().map(|s| s.position_rad[j]).collect();
        let u: Vec<f64> = kept.iter().map(|s| s.torque_nm[j]).collect();
        let f = step_figures(&t, &y, &u, target);
        let settle = f.settling_2mrad_s.unwrap_or(f64::INFINITY);
        rig.send(Command::SetPoint {
            axis,
            position_rad: 0.0,
        })?;
        hold_for(rig, 1.0, stop, &mut ignored)?;
        progress((i + 1) as f64 / 2.0);
        if !(settle <= checklist::SETTLE_BY_S && f.overshoot_pct <= checklist::MAX_OVERSHOOT_PCT) {
            anyhow::bail!(
                "the {} step to {target} rad: within ±2 mrad after {settle:.3} s, overshoot {:.1} % (limits {} s, {} %)",
                axis.name(),
                f.overshoot_pct,
                checklist::SETTLE_BY_S,
                checklist::MAX_OVERSHOOT_PCT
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
    let (a, b, d) = (c.clone(), c.clone(), c);
    StepRunner::new(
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
    )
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
        };
        (c, rig)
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
        assert!(
            matches!(sim.place(Step::TestStrikes), Place::Unavailable(w) if w.contains("pane 5"))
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
}
