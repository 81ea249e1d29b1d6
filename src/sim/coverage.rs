//! Do the calibrations' intervals cover the truth? Each checklist step with
//! a truth on the simulated rig (launch point, drag, latency, pan and tilt
//! friction) run the way `calibrate all` runs it there — each on the
//! profile the steps before it saved into — and each value's reported 95 %
//! interval set beside the world's value. Scoring only: the world's truth
//! is read here, after a step has run, never by the step.

use crate::checklist::Step;
use crate::ident::fit::{FitError, FrictionFit};
use crate::ident::sweep::{friction_from_fit, run_sweep, Sweep, SweepConfig, SweepError};
use crate::profile::{parse_with_overrides, LoadedProfile, ProfileError};
use crate::rig::{AxisId, RigError};
use crate::sim::launch_calib::{self, LaunchCalibError, LaunchSource};
use crate::sim::rig::{SimOptions, SimRig};
use crate::sim::world::{World, WorldError};
use crate::vision::VisionError;
use serde::Serialize;
use std::sync::Arc;
use thiserror::Error;

/// The steps with a truth on the simulated rig, in the checklist's order.
pub const STEPS: [Step; 5] = [
    Step::LaunchPoint,
    Step::Drag,
    Step::Latency,
    Step::FrictionPan,
    Step::FrictionTilt,
];

/// How many seeds of 20 must be covered (the bar: 18).
pub const MIN_COVERED_OF_20: usize = 18;

#[derive(Debug, Error)]
pub enum CoverageError {
    #[error("seed {seed}: {step}: {message}")]
    Step {
        seed: u64,
        step: &'static str,
        message: String,
    },
    #[error("{0} has no truth on the simulated rig (steps with one: launch-point, drag, latency, friction-pan, friction-tilt)")]
    NoTruth(&'static str),
    #[error("seeds: {0}")]
    Seeds(String),
}

/// How each step runs: `calibrate all`'s settings by default.
#[derive(Debug, Clone, PartialEq)]
pub struct CoverageOptions {
    /// Launches of the drag step.
    pub launches: u32,
    /// Paddle sweeps of the latency step.
    pub sweeps: u32,
    /// Frames of the launch point.
    pub frames: u64,
    /// The sweeps' voltages (magnitudes), when not the axis's own.
    pub pan_voltages_v: Option<Vec<f64>>,
    pub tilt_voltages_v: Option<Vec<f64>>,
}

impl Default for CoverageOptions {
    fn default() -> Self {
        Self {
            launches: 10,
            sweeps: 5,
            frames: 30,
            pan_voltages_v: None,
            tilt_voltages_v: None,
        }
    }
}

/// One value of one step on one seed.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CoverageRow {
    pub seed: u64,
    pub step: Step,
    pub key: &'static str,
    pub value: f64,
    /// The step's reported 95 % interval (`None`: it reports none).
    pub ci95: Option<[f64; 2]>,
    /// The world's value.
    pub truth: f64,
    pub covered: bool,
}

impl CoverageRow {
    fn new(
        seed: u64,
        step: Step,
        key: &'static str,
        value: f64,
        ci95: Option<[f64; 2]>,
        truth: f64,
    ) -> Self {
        let covered = ci95.is_some_and(|[lo, hi]| lo <= truth && truth <= hi);
        Self {
            seed,
            step,
            key,
            value,
            ci95,
            truth,
            covered,
        }
    }

    /// Half the interval's width (NaN without one).
    pub fn half_width(&self) -> f64 {
        self.ci95.map_or(f64::NAN, |[lo, hi]| 0.5 * (hi - lo))
    }
}

/// A key's figures over the seeds.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct KeySummary {
    pub step: Step,
    pub key: &'static str,
    pub seeds: usize,
    pub covered: usize,
    pub median_half_width: f64,
    /// The median |value − truth|.
    pub median_abs_error: f64,
    /// The worst |value − truth| over the half-width (above 1: not covered).
    pub worst_error_over_half_width: f64,
}

fn median(mut v: Vec<f64>) -> f64 {
    v.retain(|x| x.is_finite());
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// Each key's coverage, in the order the rows first name them.
pub fn summarize(rows: &[CoverageRow]) -> Vec<KeySummary> {
    let mut keys: Vec<(Step, &'static str)> = Vec::new();
    for r in rows {
        if !keys.contains(&(r.step, r.key)) {
            keys.push((r.step, r.key));
        }
    }
    keys.into_iter()
        .map(|(step, key)| {
            let of: Vec<&CoverageRow> = rows
                .iter()
                .filter(|r| r.step == step && r.key == key)
                .collect();
            KeySummary {
                step,
                key,
                seeds: of.len(),
                covered: of.iter().filter(|r| r.covered).count(),
                median_half_width: median(of.iter().map(|r| r.half_width()).collect()),
                median_abs_error: median(of.iter().map(|r| (r.value - r.truth).abs()).collect()),
                worst_error_over_half_width: of
                    .iter()
                    .map(|r| {
                        let h = r.half_width();
                        if h > 0.0 {
                            (r.value - r.truth).abs() / h
                        } else {
                            f64::INFINITY
                        }
                    })
                    .fold(0.0, f64::max),
            }
        })
        .collect()
}

/// Seeds as `A-B` (inclusive) or `A,B,C` (or both, comma-separated).
pub fn parse_seeds(s: &str) -> Result<Vec<u64>, CoverageError> {
    let bad = || {
        CoverageError::Seeds(format!(
            "'{}': expected A-B or A,B,C",
            crate::inputs::clip(s)
        ))
    };
    let mut out = Vec::new();
    for part in s.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        match part.split_once('-') {
            Some((a, b)) => {
                let a: u64 = a.trim().parse().map_err(|_| bad())?;
                let b: u64 = b.trim().parse().map_err(|_| bad())?;
                if b < a || b - a >= 1000 {
                    return Err(CoverageError::Seeds(format!(
                        "{a}-{b}: a range of 1 to 1000 seeds, low to high"
                    )));
                }
                out.extend(a..=b);
            }
            None => out.push(part.parse().map_err(|_| bad())?),
        }
    }
    if out.is_empty() || out.len() > 1000 {
        return Err(CoverageError::Seeds(format!(
            "{} seeds: 1 to 1000 are needed",
            out.len()
        )));
    }
    Ok(out)
}

fn step_err(seed: u64, step: Step) -> impl Fn(String) -> CoverageError {
    move |message| CoverageError::Step {
        seed,
        step: step.name(),
        message,
    }
}

/// The profile with `sets` saved into it (as a calibration's save would).
fn saved(cur: &LoadedProfile, sets: &[(&str, f64)]) -> Result<LoadedProfile, ProfileError> {
    let sets: Vec<String> = sets.iter().map(|(k, v)| format!("{k}={v:?}")).collect();
    let mut next = parse_with_overrides(&cur.text, &cur.source, &sets)?;
    next.path = cur.path.clone();
    Ok(next)
}

/// The world of `loaded` for `seed`, as each step's command builds it.
fn world_of(loaded: &LoadedProfile, seed: u64) -> Result<Arc<World>, WorldError> {
    Ok(Arc::new(World::perturbed(loaded, seed)?))
}

fn world_value(world: &World, key: &str) -> f64 {
    world
        .report()
        .parameters
        .iter()
        .find(|p| p.key == key)
        .map_or(f64::NAN, |p| p.world)
}

/// One axis's sweep as `ident friction --axis AXIS` runs it on a fresh
/// simulated rig (a tilt sweep charged with `pan`'s friction, identified
/// first in the same run); the fit and the sweep.
fn sweep_axis(
    loaded: &LoadedProfile,
    world: &World,
    seed: u64,
    axis: AxisId,
    voltages: Option<&[f64]>,
    pan: Option<(&FrictionFit, [Option<f64>; 2])>,
) -> Result<(FrictionFit, Sweep), String> {
    let p = &loaded.profile;
    let mut cfg = SweepConfig::for_axis(axis, p);
    if let Some(v) = voltages {
        cfg.voltages_v = v.to_vec();
    }
    let mut sweep = Sweep::new(cfg, p).map_err(|e: SweepError| e.to_string())?;
    if let Some((fit, breakaway)) = pan {
        sweep.set_other_axis_friction(friction_from_fit(
            fit,
            breakaway,
            p.pan.torque_per_volt_nm_per_v(),
        ));
        sweep.set_other_axis_friction_rel_sigma(crate::ident::sweep::relative_sigma(fit));
    }
    let mut rig = SimRig::with_world(p, world, SimOptions::simulated(seed))
        .map_err(|e: RigError| e.to_string())?;
    run_sweep(&mut rig, &mut sweep, |_| true, |_, _| {}).map_err(|e| e.to_string())?;
    let fit = sweep.fit(false).map_err(|e: FitError| e.to_string())?;
    Ok((fit, sweep))
}

fn friction_rows(
    seed: u64,
    step: Step,
    fit: &FrictionFit,
    truth: &crate::sim::world::AxisFrictionTruth,
) -> Vec<CoverageRow> {
    let prefix = if step == Step::FrictionPan {
        "pan"
    } else {
        "tilt"
    };
    let keys: [&'static str; 4] = if prefix == "pan" {
        [
            "pan.friction.coulomb_positive_nm",
            "pan.friction.viscous_positive_nm_s_per_rad",
            "pan.friction.coulomb_negative_nm",
            "pan.friction.viscous_negative_nm_s_per_rad",
        ]
    } else {
        [
            "tilt.friction.coulomb_positive_nm",
            "tilt.friction.viscous_positive_nm_s_per_rad",
            "tilt.friction.coulomb_negative_nm",
            "tilt.friction.viscous_negative_nm_s_per_rad",
        ]
    };
    let (pos, neg) = (&fit.positive, &fit.negative);
    vec![
        CoverageRow::new(
            seed,
            step,
            keys[0],
            pos.coulomb_nm,
            Some(pos.coulomb_ci95_nm),
            truth.positive.coulomb_nm,
        ),
        CoverageRow::new(
            seed,
            step,
            keys[1],
            pos.viscous_nm_s_per_rad,
            Some(pos.viscous_ci95),
            truth.positive.viscous_nm_s_per_rad,
        ),
        CoverageRow::new(
            seed,
            step,
            keys[2],
            neg.coulomb_nm,
            Some(neg.coulomb_ci95_nm),
            truth.negative.coulomb_nm,
        ),
        CoverageRow::new(
            seed,
            step,
            keys[3],
            neg.viscous_nm_s_per_rad,
            Some(neg.viscous_ci95),
            truth.negative.viscous_nm_s_per_rad,
        ),
    ]
}

/// Run `steps` (and the steps they rest on, whose rows are left out) on
/// `seed`'s world, starting from `loaded`; each value beside the world's.
pub fn run_seed(
    loaded: &LoadedProfile,
    seed: u64,
    steps: &[Step],
    opts: &CoverageOptions,
) -> Result<Vec<CoverageRow>, CoverageError> {
    run_steps(loaded, seed, steps, opts, None).map(|(rows, _)| rows)
}

/// The steps a strike campaign rests on, in the checklist's order: the
/// launch point, the drag (with the camera's distance, the launch point
/// carried to it) and the latency by the paddle.
pub const STRIKE_STEPS: [Step; 3] = [Step::LaunchPoint, Step::Drag, Step::Latency];

/// The profile as a lab's calibration leaves it before a strike campaign:
/// [`STRIKE_STEPS`] run as `calibrate all` runs them on `world` (the
/// simulated rig of `seed`), each saved into the profile the next one
/// runs on. Each step learns only from what the rig reports (frames,
/// encoders, launch events); the rows set each value beside the world's,
/// for the report.
pub fn calibrate_for_strikes(
    loaded: &LoadedProfile,
    world: Arc<World>,
    seed: u64,
    opts: &CoverageOptions,
) -> Result<(LoadedProfile, Vec<CoverageRow>), CoverageError> {
    run_steps(loaded, seed, &STRIKE_STEPS, opts, Some(world)).map(|(rows, cur)| (cur, rows))
}

/// [`run_seed`]'s steps, on `world` when given (else each step's command's
/// own world of the profile it runs on); the rows and the profile with
/// every value saved.
fn run_steps(
    loaded: &LoadedProfile,
    seed: u64,
    steps: &[Step],
    opts: &CoverageOptions,
    world: Option<Arc<World>>,
) -> Result<(Vec<CoverageRow>, LoadedProfile), CoverageError> {
    if let Some(s) = steps.iter().find(|s| !STEPS.contains(s)) {
        return Err(CoverageError::NoTruth(s.name()));
    }
    let world_of = |cur: &LoadedProfile, seed: u64| match &world {
        Some(w) => Ok(w.clone()),
        None => world_of(cur, seed),
    };
    let wants = |s: Step| steps.contains(&s);
    let mut rows = Vec::new();
    let mut cur = loaded.clone();
    let vision = wants(Step::LaunchPoint) || wants(Step::Drag) || wants(Step::Latency);
    if vision {
        let e = step_err(seed, Step::LaunchPoint);
        let world = world_of(&cur, seed).map_err(|x| e(x.to_string()))?;
        let r = launch_calib::read_launch_point(&cur.profile, &world, opts.frames, seed)
            .map_err(|x: VisionError| e(x.to_string()))?;
        if wants(Step::LaunchPoint) {
            rows.push(CoverageRow::new(
                seed,
                Step::LaunchPoint,
                "camera.center_height_m",
                r.center_height_m,
                r.center_height_ci95_m,
                world_value(&world, "camera.center_height_m"),
            ));
        }
        cur = saved(&cur, &[("camera.center_height_m", r.center_height_m)])
            .map_err(|x| e(x.to_string()))?;
    }
    if wants(Step::Drag) {
        let e = step_err(seed, Step::Drag);
        let world = world_of(&cur, seed).map_err(|x| e(x.to_string()))?;
        let src = LaunchSource {
            world: world.clone(),
            seed,
            launches: opts.launches,
        };
        let d = launch_calib::calibrate_drag(&cur.profile, &src, &mut crate::vision::never_stop)
            .map_err(|x: LaunchCalibError| e(x.to_string()))?;
        if wants(Step::Drag) {
            rows.push(CoverageRow::new(
                seed,
                Step::Drag,
                "ball.drag_coefficient",
                d.drag_coefficient,
                Some(d.ci95()),
                d.truth_drag_coefficient,
            ));
            rows.push(CoverageRow::new(
                seed,
                Step::Drag,
                "camera.distance_m",
                d.camera_distance_m,
                Some(d.camera_distance_ci95_m),
                world_value(&world, "camera.distance_m"),
            ));
        }
        // As the drag's save does: the launch point, read at the old
        // distance, carried to the new one.
        let carried = crate::checklist::center_height_at(
            cur.profile.camera.center_height_m,
            cur.profile.camera.distance_m,
            d.camera_distance_m,
        );
        let mut values = d.values();
        values.push(("camera.center_height_m", carried));
        cur = saved(&cur, &values).map_err(|x| e(x.to_string()))?;
    }
    if wants(Step::Latency) {
        // By the paddle, as `calibrate latency` runs it: a marker on the
        // face, swung through the world camera's view.
        use crate::strike::latency_marker::{
            latency_from_marker, observe_marker_sweeps, SweepShape,
        };
        let e = step_err(seed, Step::Latency);
        let world = world_of(&cur, seed).map_err(|x| e(x.to_string()))?;
        let p = &cur.profile;
        let mut rig = crate::sim::rig::SimRig::with_world(
            p,
            &world,
            crate::sim::rig::SimOptions {
                paddle_marker: true,
                ..crate::sim::rig::SimOptions::simulated(seed)
            },
        )
        .map_err(|x| e(x.to_string()))?;
        let mut cam = crate::sim::strike_camera::SimStrikeCamera::new(
            p,
            world.clone(),
            true,
            seed,
            rig.flights(),
        )
        .map_err(|x| e(x.to_string()))?;
        let sweeps = observe_marker_sweeps(
            p,
            &mut rig,
            &mut cam,
            opts.sweeps,
            SweepShape::default(),
            &mut |_, _| {},
            &|| false,
        )
        .map_err(|x| e(x.to_string()))?;
        let l = latency_from_marker(p, &sweeps).map_err(|x| e(x.to_string()))?;
        rows.push(CoverageRow::new(
            seed,
            Step::Latency,
            "camera.latency_s",
            l.latency_s,
            Some(l.ci95_s),
            world.truth(p).camera_latency_s,
        ));
        cur = saved(&cur, &[("camera.latency_s", l.latency_s)]).map_err(|x| e(x.to_string()))?;
    }
    if wants(Step::FrictionPan) || wants(Step::FrictionTilt) {
        // Both sweeps run on the profile as the launch steps left it (they
        // save no key a sweep reads); the tilt's charges the pan's losses
        // with a pan sweep of its own run, the same run as the pan step's
        // (the same profile, world and seed on a fresh rig).
        let e = step_err(seed, Step::FrictionPan);
        let world = world_of(&cur, seed).map_err(|x| e(x.to_string()))?;
        let truth = world.truth(&cur.profile);
        let (pan_fit, pan_sweep) = sweep_axis(
            &cur,
            &world,
            seed,
            AxisId::Pan,
            opts.pan_voltages_v.as_deref(),
            None,
        )
        .map_err(&e)?;
        if wants(Step::FrictionPan) {
            rows.extend(friction_rows(
                seed,
                Step::FrictionPan,
                &pan_fit,
                &truth.pan_friction,
            ));
        }
        if wants(Step::FrictionTilt) {
            let e = step_err(seed, Step::FrictionTilt);
            let (tilt_fit, _) = sweep_axis(
                &cur,
                &world,
                seed,
                AxisId::Tilt,
                opts.tilt_voltages_v.as_deref(),
                Some((&pan_fit, pan_sweep.breakaway_v())),
            )
            .map_err(&e)?;
            rows.extend(friction_rows(
                seed,
                Step::FrictionTilt,
                &tilt_fit,
                &truth.tilt_friction,
            ));
        }
    }
    Ok((rows, cur))
}
