//! Driving the sequence: one strike on any rig with a camera, the learned
//! corrections across strikes, and the Monte-Carlo run on the simulated
//! world (`sim strike`).

use super::camera::{
    DetectorFigures, DualSimStrikeCamera, SharedDetectorCache, SimStrikeCamera, StrikeCamera,
    StrikeDetector,
};
use super::planner::{Corrections, PlanError, Planner, BEYOND_MEAN_WINDOW};
use super::sequence::{AbortReason, Sequence, SequenceConfig, StrikeRecord, StrikeState};
use crate::profile::Profile;
use crate::rig::{BallEvent, Command, Rig, RigError, Telemetry};
use crate::sim::rig::{SimOptions, SimRig};
use crate::sim::world::World;
use crate::vision::VisionError;
use serde::Serialize;
use std::collections::BTreeMap;
use std::sync::Arc;
use std::time::Instant;
use thiserror::Error;

/// Rig time advanced between the sequence's looks at the world while it
/// tracks and swings (a plan is made within this of its frame), s…
pub const DRIVE_STEP_S: f64 = 0.004;
/// …and while it waits (the face settling, the ball in flight after the
/// strike, the paddle going home).
pub const WAIT_STEP_S: f64 = 0.02;
/// The longest one strike may take, rig time, s (every state's timeouts
/// together stay well inside it).
pub const STRIKE_DEADLINE_S: f64 = 20.0;

#[derive(Debug, Error)]
pub enum StrikeError {
    #[error(transparent)]
    Plan(#[from] PlanError),
    #[error(transparent)]
    Rig(#[from] RigError),
    #[error(transparent)]
    Vision(#[from] VisionError),
    #[error("{0}")]
    BadInput(String),
}

/// Learned corrections and how they move.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize)]
pub struct Feedback {
    pub corrections: Corrections,
    pub gain: f64,
    pub strikes_learned: u32,
    /// The profile's strike angle (where an uncorrected square strike meets the ball).
    #[serde(default)]
    pub strike_angle_rad: f64,
}

/// The learned strike-angle correction stays within this, rad.
pub const MAX_ANGLE_CORRECTION_RAD: f64 = 0.1;
/// The learned range correction stays within this, m (it learns only from
/// landings within the target's distance of it; a metre off is a rig to
/// recalibrate, not one to correct).
pub const MAX_RANGE_CORRECTION_M: f64 = 1.0;
/// The learned timing correction stays within this, s (it learns only
/// from timing errors under 50 ms).
pub const MAX_TIMING_CORRECTION_S: f64 = 0.1;
/// The learned line-of-sight drift speed stays within this, m/s (a ball
/// drifting sideways as fast as it is launched is no reading).
pub const MAX_BEYOND_SPEED_MPS: f64 = 5.0;

/// One learned correction's bound: its key in the corrections, the most
/// either way, its unit.
pub struct CorrectionBound {
    pub key: &'static str,
    pub max: f64,
    pub unit: &'static str,
    pub get: fn(&Corrections) -> f64,
}

/// What the feedback keeps each correction within (a corrections file
/// beyond them was not learned by a strike, and is refused).
pub const CORRECTION_BOUNDS: [CorrectionBound; 4] = [
    CorrectionBound {
        key: "range_m",
        max: MAX_RANGE_CORRECTION_M,
        unit: "m",
        get: |c| c.range_m,
    },
    CorrectionBound {
        key: "strike_angle_rad",
        max: MAX_ANGLE_CORRECTION_RAD,
        unit: "rad",
        get: |c| c.strike_angle_rad,
    },
    CorrectionBound {
        key: "timing_s",
        max: MAX_TIMING_CORRECTION_S,
        unit: "s",
        get: |c| c.timing_s,
    },
    CorrectionBound {
        key: "beyond_speed_mps",
        max: MAX_BEYOND_SPEED_MPS,
        unit: "m/s",
        get: |c| c.beyond_speed_mps,
    },
];

impl Feedback {
    pub fn new(gain: f64) -> Self {
        Self {
            corrections: Corrections::default(),
            gain,
            strikes_learned: 0,
            strike_angle_rad: 0.0,
        }
    }

    /// For a profile whose strike angle is not zero.
    pub fn for_profile(p: &crate::profile::Profile) -> Self {
        Self {
            strike_angle_rad: p.strike.pan_strike_angle_rad,
            ..Self::new(p.strike.feedback_gain)
        }
    }

    pub fn reset(&mut self) {
        self.corrections = Corrections::default();
        self.strikes_learned = 0;
    }

    /// Take a finished strike's errors into the corrections: the mean
    /// range error off the aim, the lateral error turned into a strike-angle
    /// change (a face turned by δ sends the ball δ·D across at D), the
    /// timing error onto the predicted contact.
    pub fn learn(&mut self, r: &StrikeRecord) {
        // The line-of-sight mean learns from every fitted track, struck or not.
        if let Some(b) = r.beyond_speed_fit_mps.filter(|b| b.is_finite()) {
            let c = &mut self.corrections;
            let n = (c.beyond_launches + 1).min(BEYOND_MEAN_WINDOW);
            c.beyond_speed_mps = (c.beyond_speed_mps + (b - c.beyond_speed_mps) / f64::from(n))
                .clamp(-MAX_BEYOND_SPEED_MPS, MAX_BEYOND_SPEED_MPS);
            c.beyond_launches = c.beyond_launches.saturating_add(1);
        }
        let Some(e) = r.error_m else {
            return;
        };
        if !r.hit || !e.is_finite() || e.abs() > r.target_m {
            return;
        }
        let g = self.gain;
        let c = &mut self.corrections;
        c.range_m = (c.range_m + g * e).clamp(-MAX_RANGE_CORRECTION_M, MAX_RANGE_CORRECTION_M);
        // The strike-angle correction acts only on balls met square at the
        // strike angle (others are met where the face reaches them), so it
        // learns only from those.
        let square = r.plan.is_some_and(|p| {
            (p.strike_angle_rad - r.corrections.strike_angle_rad - self.strike_angle_rad).abs()
                < 1e-9
        });
        if let (Some(lat), true) = (r.lateral_error_m, square) {
            if lat.is_finite() && r.target_m > 0.0 {
                c.strike_angle_rad = (c.strike_angle_rad + g * lat / r.target_m)
                    .clamp(-MAX_ANGLE_CORRECTION_RAD, MAX_ANGLE_CORRECTION_RAD);
            }
        }
        if let Some(dt) = r.timing_error_s() {
            if dt.is_finite() && dt.abs() < 0.05 {
                c.timing_s =
                    (c.timing_s + g * dt).clamp(-MAX_TIMING_CORRECTION_S, MAX_TIMING_CORRECTION_S);
            }
        }
        self.strikes_learned += 1;
    }
}

/// One telemetry message to the sequence; a launch also to the camera,
/// which starts watching it.
pub fn feed_telemetry(
    seq: &mut Sequence,
    camera: &mut dyn StrikeCamera,
    t: &Telemetry,
    now_s: f64,
) -> Result<Vec<Command>, VisionError> {
    if let Telemetry::Ball(ev @ BallEvent::Launched { .. }) = t {
        camera.on_launch(ev)?;
    }
    Ok(seq.on_telemetry(t, now_s))
}

/// While the sequence tracks: the camera's frames up to `now_s` (`obs` is
/// the reused buffer), and the camera told once it has what it needs.
pub fn feed_frames(
    seq: &mut Sequence,
    camera: &mut dyn StrikeCamera,
    obs: &mut Vec<super::sequence::Observation>,
    now_s: f64,
) -> Result<Vec<Command>, VisionError> {
    let mut cmds = Vec::new();
    if seq.state() != StrikeState::Tracking {
        return Ok(cmds);
    }
    // The second camera's frames first: a plan made on the first
    // camera's frame then has every radial reading up to now.
    obs.clear();
    camera.second_frames_until(now_s, obs)?;
    for o in obs.iter() {
        seq.on_second_observation(o, now_s);
    }
    obs.clear();
    camera.frames_until(now_s, obs)?;
    for o in obs.iter() {
        cmds.extend(seq.on_observation(o, now_s));
    }
    if seq.state() != StrikeState::Tracking {
        camera.done();
    }
    Ok(cmds)
}

/// Steps a [`Sequence`] on a rig with a camera: the CLI runs it to the
/// end, the console one step per frame of its own loop.
pub struct StrikeDriver {
    pub seq: Sequence,
    cmds: Vec<Command>,
    obs: Vec<super::sequence::Observation>,
    t0_s: f64,
    started: bool,
    /// Sees every telemetry message (the run's raw telemetry log).
    tap: Option<TelemetryTap>,
}

/// Something that sees every telemetry message of a strike.
pub type TelemetryTap = Box<dyn FnMut(&Telemetry) + Send>;

impl StrikeDriver {
    pub fn new(seq: Sequence) -> Self {
        Self {
            seq,
            cmds: Vec::new(),
            obs: Vec::new(),
            t0_s: 0.0,
            started: false,
            tap: None,
        }
    }

    /// Hand every telemetry message to `tap` as well.
    pub fn with_tap(mut self, tap: TelemetryTap) -> Self {
        self.tap = Some(tap);
        self
    }

    /// One step: send what the sequence asked for, advance the rig, feed
    /// the sequence its telemetry and frames. Returns true once finished.
    /// `landing_m`: the distance typed in for a rig that cannot see it.
    pub fn step(
        &mut self,
        rig: &mut dyn Rig,
        camera: &mut dyn StrikeCamera,
        landing_m: Option<f64>,
    ) -> Result<bool, StrikeError> {
        let seq = &mut self.seq;
        if !self.started {
            self.started = true;
            self.t0_s = rig.now_s();
            self.cmds = seq.start(self.t0_s);
        }
        for c in self.cmds.drain(..) {
            rig.send(c)?;
        }
        if seq.is_finished() {
            return Ok(true);
        }
        let step = match seq.state() {
            StrikeState::Tracking | StrikeState::Planned | StrikeState::Swinging => DRIVE_STEP_S,
            _ => WAIT_STEP_S,
        };
        let tel = match rig.run_for(step) {
            Ok(t) => t,
            Err(e) => {
                let now = rig.now_s();
                seq.abort(AbortReason::LinkLost, now);
                let _ = rig.send(Command::Disarm);
                return Err(e.into());
            }
        };
        let now = rig.now_s();
        for t in &tel {
            if let Some(tap) = self.tap.as_mut() {
                tap(t);
            }
            self.cmds.extend(feed_telemetry(seq, camera, t, now)?);
        }
        self.cmds
            .extend(feed_frames(seq, camera, &mut self.obs, now)?);
        if seq.awaits_landing() {
            if let Some(l) = landing_m {
                self.cmds.extend(seq.landing_typed(l, now));
            }
        }
        self.cmds.extend(seq.tick(now));
        if now - self.t0_s > STRIKE_DEADLINE_S {
            self.cmds.extend(seq.abort(
                AbortReason::Timeout(format!("the whole strike ({STRIKE_DEADLINE_S} s)")),
                now,
            ));
        }
        Ok(false)
    }

    /// Stop now: the reason is kept and the rig disarmed.
    pub fn abort(&mut self, rig: &mut dyn Rig, reason: AbortReason) -> Result<(), StrikeError> {
        let now = rig.now_s();
        for c in self.seq.abort(reason, now) {
            rig.send(c)?;
        }
        Ok(())
    }
}

/// Run one strike to its end on `rig` with `camera`. `landing_m`: the
/// distance typed in for a rig that cannot see the landing. `stop`: asked
/// every step; true (a signal, the operator) aborts the strike.
pub fn run_strike(
    rig: &mut dyn Rig,
    camera: &mut dyn StrikeCamera,
    mut d: StrikeDriver,
    landing_m: Option<f64>,
    stop: &dyn Fn() -> bool,
) -> Result<StrikeRecord, StrikeError> {
    loop {
        if stop() {
            d.abort(rig, AbortReason::Interrupted)?;
        }
        if d.step(rig, camera, landing_m)? {
            return Ok(d.seq.into_record());
        }
    }
}

/// `sim strike` settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MonteCarloOptions {
    pub launches: u32,
    pub target_m: f64,
    pub seed: u64,
    pub render: bool,
    /// The detector rendered frames go through.
    pub detector: StrikeDetector,
    pub feedback: bool,
    /// Strikes before this index are the learning phase.
    pub learn_strikes: u32,
    /// 1: the profile's camera; 2: also `[camera2]`, whose radial reading
    /// the planner uses.
    pub cameras: u32,
}

fn rms(v: &[f64]) -> Option<f64> {
    (!v.is_empty()).then(|| (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt())
}

/// The value at rank round((n − 1)·q) of the sorted values (`q` in 0..=1;
/// the figures the README quotes); None when empty.
fn percentile(v: &[f64], q: f64) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let k = ((s.len() - 1) as f64 * q).round() as usize;
    Some(s[k.min(s.len() - 1)])
}

/// The Monte-Carlo's figures.
#[derive(Debug, Clone, Serialize)]
pub struct MonteCarloReport {
    pub launches: u32,
    pub target_m: f64,
    pub cameras: u32,
    pub rendered: bool,
    /// The detector the rendered frames went through (none without rendering).
    pub detector: Option<StrikeDetector>,
    pub feedback: bool,
    pub hits: u32,
    pub hit_rate: f64,
    /// Launches whose ball passed within the face's reach (its distance
    /// from the pan axis at the zone within the face's radius of the
    /// paddle's circle): the world's truth.
    pub reachable: u32,
    pub hit_rate_reachable: Option<f64>,
    /// The planner's geometric bound from the profile's launch spread.
    pub geometric_bound: f64,
    pub landing_error_rms_m: Option<f64>,
    pub landing_error_rms_after_feedback_m: Option<f64>,
    pub landing_error_p95_m: Option<f64>,
    pub lateral_error_rms_m: Option<f64>,
    pub timing_error_rms_ms: Option<f64>,
    pub plan_latency_ms: BTreeMap<&'static str, Option<f64>>,
    pub aborts: BTreeMap<&'static str, u32>,
    pub tilt_rad: f64,
    pub reachable_range_m: Option<(f64, f64)>,
    pub corrections: Corrections,
    pub frames: u64,
    /// The rendered detector against the world's truth, per camera
    /// (`camera`, `camera2`); empty without rendering.
    pub detector_measured: BTreeMap<&'static str, DetectorFigures>,
    pub wall_s: f64,
    /// Each strike's record (the commands report them one by one).
    #[serde(skip)]
    pub strikes: Vec<StrikeRecord>,
}

/// One strike per launch on a fresh simulated rig of `world` (each with
/// its own seed, so each launch is its own draw of the launcher), in
/// sequence so that each plan uses what the strikes before it taught.
pub fn monte_carlo(
    p: &Profile,
    world: Arc<World>,
    o: &MonteCarloOptions,
    stop: &dyn Fn() -> bool,
) -> Result<MonteCarloReport, StrikeError> {
    if o.launches == 0 {
        return Err(StrikeError::BadInput(
            "--launches must be at least 1".into(),
        ));
    }
    let two = match o.cameras {
        1 => false,
        2 if p.camera2.is_some() => true,
        2 => {
            return Err(StrikeError::BadInput(
                "--cameras 2: the profile has no [camera2]".into(),
            ))
        }
        n => {
            return Err(StrikeError::BadInput(format!(
                "--cameras must be 1 or 2, got {n}"
            )))
        }
    };
    let started = Instant::now();
    let mut planner = Planner::from_profile(p)?;
    if two {
        planner = planner.with_radial_measured();
    }
    // Refuse an unreachable target before any launch.
    let choice = planner.choose_tilt(o.target_m)?;
    let mut feedback = Feedback::for_profile(p);
    let cfg = SequenceConfig {
        second_camera: two,
        ..SequenceConfig::from_profile(p)
    };
    let mut strikes = Vec::with_capacity(o.launches as usize);
    let mut frames = 0;
    let caches = [
        SharedDetectorCache::default(),
        SharedDetectorCache::default(),
    ];
    for i in 0..o.launches {
        if stop() {
            break;
        }
        let seed = o
            .seed
            .wrapping_mul(0x9E37_79B9_7F4A_7C15)
            .wrapping_add(u64::from(i) + 1);
        let mut rig = SimRig::with_world(p, &world, SimOptions::simulated(seed))?;
        let mut camera: Box<dyn StrikeCamera> = if two {
            Box::new(
                DualSimStrikeCamera::with_detector(
                    p,
                    world.clone(),
                    o.render.then_some(o.detector),
                    seed,
                )?
                .sharing_caches(&caches[0], &caches[1]),
            )
        } else {
            Box::new(
                SimStrikeCamera::with_detector(
                    p,
                    world.clone(),
                    o.render.then_some(o.detector),
                    seed,
                )?
                .sharing_cache(&caches[0]),
            )
        };
        let corrections = if o.feedback {
            feedback.corrections
        } else {
            Corrections::default()
        };
        let seq = Sequence::new(p, cfg, o.target_m, corrections)?;
        let mut rec = run_strike(
            &mut rig,
            camera.as_mut(),
            StrikeDriver::new(seq),
            None,
            stop,
        )?;
        if rec.radial_offset_m.is_none() && rec.abort_reason.is_some() {
            zone_truth(&mut rig, &mut rec)?;
        }
        frames += camera.frames();
        if o.feedback {
            feedback.learn(&rec);
        }
        strikes.push(rec);
    }
    let mut report = summarise(
        p,
        o,
        &planner,
        choice.tilt_rad,
        feedback,
        strikes,
        frames,
        started,
    );
    for (name, cache) in ["camera", "camera2"].into_iter().zip(&caches) {
        if let Some(f) = cache.figures() {
            report.detector_measured.insert(name, f);
        }
    }
    Ok(report)
}

/// Scoring only: a strike aborted before its ball fell through the zone
/// (a ball read as beyond the face, a swing that could not be planned)
/// still counts against the hit rate if the ball was within reach, so the
/// disarmed rig is run on until the world's ball crosses the zone (or 5 s
/// of rig time pass) and its offsets there are recorded.
fn zone_truth(rig: &mut SimRig, rec: &mut StrikeRecord) -> Result<(), StrikeError> {
    for _ in 0..250 {
        for t in rig.run_for(WAIT_STEP_S)? {
            if let Telemetry::Ball(BallEvent::CrossedZone {
                radial_offset_m,
                swing_offset_m,
                ..
            }) = t
            {
                rec.radial_offset_m = Some(radial_offset_m);
                rec.swing_offset_m = Some(swing_offset_m);
                return Ok(());
            }
        }
    }
    Ok(())
}

#[allow(clippy::too_many_arguments)]
fn summarise(
    p: &Profile,
    o: &MonteCarloOptions,
    planner: &Planner,
    tilt_rad: f64,
    feedback: Feedback,
    strikes: Vec<StrikeRecord>,
    frames: u64,
    started: Instant,
) -> MonteCarloReport {
    let n = strikes.len() as u32;
    let hits = strikes.iter().filter(|s| s.hit).count() as u32;
    // The face sweeps an annulus of its radius about the paddle's circle:
    // a ball is within reach when its distance from the pan axis is.
    let (reach, r) = (p.paddle.face_radius_m, p.paddle.radius_from_pan_axis_m);
    let reachable_of = |s: &StrikeRecord| match (s.radial_offset_m, s.swing_offset_m) {
        (Some(dr), Some(ds)) => ((r + dr).hypot(ds) - r).abs() <= reach,
        _ => false,
    };
    let reachable = strikes.iter().filter(|s| reachable_of(s)).count() as u32;
    let hits_reachable = strikes.iter().filter(|s| s.hit && reachable_of(s)).count() as u32;
    let errors: Vec<f64> = strikes.iter().filter_map(|s| s.error_m).collect();
    let after: Vec<f64> = strikes
        .iter()
        .skip(o.learn_strikes as usize)
        .filter_map(|s| s.error_m)
        .collect();
    let abs: Vec<f64> = errors.iter().map(|e| e.abs()).collect();
    let lateral: Vec<f64> = strikes.iter().filter_map(|s| s.lateral_error_m).collect();
    let timing: Vec<f64> = strikes
        .iter()
        .filter_map(|s| s.timing_error_s().map(|t| t * 1e3))
        .collect();
    let latency: Vec<f64> = strikes.iter().filter_map(|s| s.plan_latency_ms).collect();
    let mut aborts = BTreeMap::new();
    for s in &strikes {
        if let Some(r) = &s.abort_reason {
            *aborts.entry(r.key()).or_insert(0) += 1;
        }
        if s.abort_reason.is_none() && !s.hit {
            *aborts.entry("missed").or_insert(0) += 1;
        }
    }
    let mut plan_latency_ms = BTreeMap::new();
    plan_latency_ms.insert("median", percentile(&latency, 0.5));
    plan_latency_ms.insert("p99", percentile(&latency, 0.99));
    MonteCarloReport {
        launches: n,
        target_m: o.target_m,
        cameras: o.cameras,
        rendered: o.render,
        detector: o.render.then_some(o.detector),
        feedback: o.feedback,
        hits,
        hit_rate: if n > 0 {
            f64::from(hits) / f64::from(n)
        } else {
            0.0
        },
        reachable,
        hit_rate_reachable: (reachable > 0)
            .then(|| f64::from(hits_reachable) / f64::from(reachable)),
        geometric_bound: planner.geometric_bound(),
        landing_error_rms_m: rms(&errors),
        landing_error_rms_after_feedback_m: rms(&after),
        landing_error_p95_m: percentile(&abs, 0.95),
        lateral_error_rms_m: rms(&lateral),
        timing_error_rms_ms: rms(&timing),
        plan_latency_ms,
        aborts,
        tilt_rad,
        reachable_range_m: planner.reachable_m(),
        corrections: feedback.corrections,
        frames,
        detector_measured: BTreeMap::new(),
        wall_s: started.elapsed().as_secs_f64(),
        strikes,
    }
}
