//! Driving the sequence: one strike on any rig with a camera, and the
//! learned corrections across strikes. (The Monte-Carlo run on the
//! simulated world, `sim strike`, is `sim::montecarlo`.)

use super::camera::StrikeCamera;
use super::planner::{Corrections, PlanError, BEYOND_MEAN_WINDOW};
use super::sequence::{AbortReason, Sequence, StrikeRecord, StrikeState, TypedLanding};
use crate::rig::{BallEvent, Command, Rig, RigError, Telemetry};
use crate::vision::VisionError;
use serde::Serialize;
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
/// Rig time between two of the driver's looks beyond its step that it
/// records as a host stall (the board's watchdog is 20 ms; the link keeps
/// the board fed meanwhile, so this is about the strike, not the board), s.
pub const HOST_STALL_NOTED_S: f64 = 0.05;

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

/// Learned corrections and how they move. Two are equal when what their
/// file keeps is (the filter's model is the profile's, not the file's).
#[derive(Debug, Clone, Copy, Serialize, serde::Deserialize)]
pub struct Feedback {
    pub corrections: Corrections,
    /// With the fixed filter: the share of each error taken in.
    pub gain: f64,
    pub strikes_learned: u32,
    /// The profile's strike angle (where an uncorrected square strike meets the ball).
    #[serde(default)]
    pub strike_angle_rad: f64,
    /// One σ of each learned bias, as the Bayesian filter has it now
    /// (none: the fixed filter, which keeps no uncertainty; a file
    /// without them starts from the profile's priors).
    #[serde(default)]
    pub sigma: Option<BiasSigmas>,
    /// Which rig the corrections were learnt on: a digest of its profile
    /// ([`rig_digest`]). A file learnt on another (a profile saved since, a
    /// calibration redone) is forgotten when it is read.
    #[serde(default)]
    pub rig_digest: Option<u64>,
    /// What the filter assumes of each bias (the profile's, never saved).
    #[serde(skip)]
    pub filter: FilterModel,
    /// When read from a file learnt on another rig: how many strikes
    /// were forgotten (never saved).
    #[serde(skip)]
    pub forgotten_strikes: u32,
}

impl PartialEq for Feedback {
    fn eq(&self, o: &Self) -> bool {
        self.corrections == o.corrections
            && self.gain == o.gain
            && self.strikes_learned == o.strikes_learned
            && self.strike_angle_rad == o.strike_angle_rad
            && self.sigma == o.sigma
            && self.rig_digest == o.rig_digest
    }
}

/// One σ of each learned bias.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize)]
pub struct BiasSigmas {
    pub range_m: f64,
    pub strike_angle_rad: f64,
    pub timing_s: f64,
}

/// What the feedback assumes of the biases it learns (the profile's
/// `strike.feedback_*`), and the tape's error on a typed landing.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FilterModel {
    pub kind: crate::profile::FeedbackFilterKind,
    pub range_m: crate::profile::BiasPrior,
    pub angle_rad: crate::profile::BiasPrior,
    pub timing_s: crate::profile::BiasPrior,
    pub tape_sigma_m: f64,
}

impl FilterModel {
    pub fn from_profile(p: &crate::profile::Profile) -> Self {
        let s = &p.strike;
        Self {
            kind: s.feedback_filter,
            range_m: s.feedback_range_m,
            angle_rad: s.feedback_angle_rad,
            timing_s: s.feedback_timing_s,
            tape_sigma_m: s.landing_tape_sigma_m,
        }
    }

    /// Each bias's σ before any strike (none with the fixed filter).
    pub fn priors(&self) -> Option<BiasSigmas> {
        (self.kind == crate::profile::FeedbackFilterKind::Bayes).then_some(BiasSigmas {
            range_m: self.range_m.prior,
            strike_angle_rad: self.angle_rad.prior,
            timing_s: self.timing_s.prior,
        })
    }
}

/// A learned bias as shown: `v`·`scale` with its σ when the filter keeps
/// one ("+1.2 ± 0.8 cm"), else the value alone.
pub fn fmt_bias(v: f64, sigma: Option<f64>, scale: f64, unit: &str) -> String {
    match sigma {
        Some(s) => format!("{:+.1} ± {:.1} {unit}", v * scale, s * scale),
        None => format!("{:+.1} {unit}", v * scale),
    }
}

/// A digest of the rig's profile, every value in it: corrections learnt
/// under one digest are forgotten under another.
pub fn rig_digest(p: &crate::profile::Profile) -> u64 {
    use sha2::{Digest, Sha256};
    let text = serde_json::to_string(p).unwrap_or_default();
    let d = Sha256::digest(text.as_bytes());
    u64::from_le_bytes(d[..8].try_into().unwrap_or([0; 8]))
}

/// One scalar Kalman step: the bias's estimate `c` with σ `sigma` drifts
/// by `drift` (one σ), then takes in `innovation` (the observed error
/// less the estimate) of one strike whose own scatter is `noise` (σ).
/// Returns the gain used.
fn kalman_step(
    c: &mut f64,
    sigma: &mut f64,
    innovation: f64,
    noise: f64,
    drift: f64,
    max: f64,
) -> f64 {
    let p = *sigma * *sigma + drift * drift;
    let total = p + noise * noise;
    // A model of no uncertainty at all (a feedback read without its
    // profile's) learns nothing rather than NaN.
    let k = if total > 0.0 { p / total } else { 0.0 };
    *c = (*c + k * innovation).clamp(-max, max);
    *sigma = ((1.0 - k) * p).sqrt();
    k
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
    /// The fixed filter with gain `gain` (the Bayesian one needs a profile's priors).
    pub fn new(gain: f64) -> Self {
        Self {
            corrections: Corrections::default(),
            gain,
            strikes_learned: 0,
            strike_angle_rad: 0.0,
            sigma: None,
            rig_digest: None,
            filter: FilterModel {
                kind: crate::profile::FeedbackFilterKind::Fixed,
                ..FilterModel::default()
            },
            forgotten_strikes: 0,
        }
    }

    /// Nothing learnt yet, on the rig of profile `p`.
    pub fn for_profile(p: &crate::profile::Profile) -> Self {
        let filter = FilterModel::from_profile(p);
        Self {
            strike_angle_rad: p.strike.pan_strike_angle_rad,
            sigma: filter.priors(),
            rig_digest: Some(rig_digest(p)),
            filter,
            ..Self::new(p.strike.feedback_gain)
        }
    }

    /// Forget every strike: the corrections back to none, each σ to its prior.
    pub fn reset(&mut self) {
        self.corrections = Corrections::default();
        self.strikes_learned = 0;
        self.sigma = self.filter.priors();
    }

    /// The learned lateral bias at `target_m` and its σ (none with the
    /// fixed filter), m: the strike-angle correction's lateral at the target.
    pub fn lateral_bias_m(&self, target_m: f64) -> (f64, Option<f64>) {
        (
            self.corrections.strike_angle_rad * target_m,
            self.sigma.map(|s| s.strike_angle_rad * target_m),
        )
    }

    /// Take `innovation` into one bias: a Kalman step with the Bayesian
    /// filter, a fixed share with the fixed one.
    fn take(&mut self, which: Bias, innovation: f64, extra_noise: f64) {
        let (c, max) = match which {
            Bias::Range => (&mut self.corrections.range_m, MAX_RANGE_CORRECTION_M),
            Bias::Angle => (
                &mut self.corrections.strike_angle_rad,
                MAX_ANGLE_CORRECTION_RAD,
            ),
            Bias::Timing => (&mut self.corrections.timing_s, MAX_TIMING_CORRECTION_S),
        };
        match self.sigma.as_mut() {
            Some(sig) => {
                let (sigma, b) = match which {
                    Bias::Range => (&mut sig.range_m, self.filter.range_m),
                    Bias::Angle => (&mut sig.strike_angle_rad, self.filter.angle_rad),
                    Bias::Timing => (&mut sig.timing_s, self.filter.timing_s),
                };
                let noise = b.strike.hypot(extra_noise);
                kalman_step(c, sigma, innovation, noise, b.drift, max);
            }
            None => *c = (*c + self.gain * innovation).clamp(-max, max),
        }
    }

    /// Take a finished strike's errors into the corrections: the range
    /// error off the aim, the lateral error turned into a strike-angle
    /// change (a face turned by δ sends the ball δ·D across at D), the
    /// timing error (the observed contact's, or for a ball with no contact
    /// seen its incoming track's: [`StrikeRecord::timing_error_s`]) onto the
    /// predicted contact. Each error is what a real rig reports:
    /// the typed landing and the camera's track.
    pub fn learn(&mut self, r: &StrikeRecord) {
        // The line-of-sight mean learns from every fitted track, struck or not.
        if let Some(b) = r.beyond_speed_fit_mps.filter(|b| b.is_finite()) {
            let c = &mut self.corrections;
            let n = (c.beyond_launches + 1).min(BEYOND_MEAN_WINDOW);
            c.beyond_speed_mps = (c.beyond_speed_mps + (b - c.beyond_speed_mps) / f64::from(n))
                .clamp(-MAX_BEYOND_SPEED_MPS, MAX_BEYOND_SPEED_MPS);
            c.beyond_launches = c.beyond_launches.saturating_add(1);
        }
        // The contact's timing as the camera saw it, struck or not.
        if let Some(dt) = r.timing_error_s() {
            if dt.is_finite() && dt.abs() < 0.05 {
                self.take(Bias::Timing, dt, 0.0);
            }
        }
        let Some(e) = r.error_m else {
            return;
        };
        if !r.hit || !e.is_finite() || e.abs() > r.target_m {
            return;
        }
        let tape_m = self.filter.tape_sigma_m;
        self.take(Bias::Range, e, tape_m);
        // The strike-angle correction acts only on balls met square at the
        // strike angle (others are met where the face reaches them), so it
        // learns only from those.
        let square = r.plan.is_some_and(|p| {
            (p.strike_angle_rad - r.corrections.strike_angle_rad - self.strike_angle_rad).abs()
                < 1e-9
        });
        if let (Some(lat), true) = (r.lateral_error_m, square) {
            if lat.is_finite() && r.target_m > 0.0 {
                self.take(Bias::Angle, lat / r.target_m, tape_m / r.target_m);
            }
        }
        self.strikes_learned += 1;
    }
}

#[derive(Debug, Clone, Copy)]
enum Bias {
    Range,
    Angle,
    Timing,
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
    if !seq.wants_frames() {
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
    if !seq.wants_frames() {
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
    /// Rig time at the last look, s.
    last_now_s: Option<f64>,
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
            last_now_s: None,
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
    /// `landing`: the landing as measured by hand, once it is.
    pub fn step(
        &mut self,
        rig: &mut dyn Rig,
        camera: &mut dyn StrikeCamera,
        landing: Option<TypedLanding>,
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
        // On a rig whose time runs on its own (serial), a host that stopped
        // looking sees the time it lost; in-process, time waits for it.
        if let Some(last) = self.last_now_s {
            let gap_s = now - last;
            if gap_s > step + HOST_STALL_NOTED_S {
                let state = seq.state();
                tracing::warn!(
                    state = state.name(),
                    gap_ms = gap_s * 1e3,
                    "the host stalled during a strike"
                );
                seq.note_host_stall(super::sequence::SeenStall {
                    state,
                    from_s: last,
                    gap_ms: gap_s * 1e3,
                });
            }
        }
        self.last_now_s = Some(now);
        for t in &tel {
            if let Some(tap) = self.tap.as_mut() {
                tap(t);
            }
            self.cmds.extend(feed_telemetry(seq, camera, t, now)?);
        }
        self.cmds
            .extend(feed_frames(seq, camera, &mut self.obs, now)?);
        if seq.awaits_landing() {
            if let Some(l) = landing {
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

/// Run one strike to its end on `rig` with `camera`. `landing`: asked
/// every step for the landing as measured by hand (none until it is).
/// `stop`: asked every step; true (a signal, the operator) aborts the strike.
pub fn run_strike(
    rig: &mut dyn Rig,
    camera: &mut dyn StrikeCamera,
    mut d: StrikeDriver,
    landing: &mut dyn FnMut() -> Option<TypedLanding>,
    stop: &dyn Fn() -> bool,
) -> Result<StrikeRecord, StrikeError> {
    loop {
        if stop() {
            d.abort(rig, AbortReason::Interrupted)?;
        }
        let typed = if d.seq.awaits_landing() {
            landing()
        } else {
            None
        };
        if d.step(rig, camera, typed)? {
            return Ok(d.seq.into_record());
        }
    }
}
