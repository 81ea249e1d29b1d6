//! `sim strike`: strikes on the simulated world, one per launch, carrying
//! the learned corrections from strike to strike, and scored against the
//! world's truth. The strikes themselves see only what a real rig reports
//! (telemetry, the camera's frames, the landing as a technician measures
//! it); the truth reaches only the scoring here.

use crate::profile::Profile;
use crate::rig::{Rig, Telemetry};
use crate::sim::rig::{SimOptions, SimRig};
use crate::sim::score::{StrikeTruth, TapeMeasure, TruthEvent};
use crate::sim::strike_camera::{
    DetectorFigures, DualSimStrikeCamera, SharedDetectorCache, SimStrikeCamera, StrikeDetector,
};
use crate::sim::world::World;
use crate::strike::camera::StrikeCamera;
use crate::strike::planner::{Corrections, Planner};
use crate::strike::run::{Feedback, StrikeDriver, StrikeError, WAIT_STEP_S};
use crate::strike::sequence::{AbortReason, Sequence, SequenceConfig, StrikeRecord};
use serde::Serialize;
use std::collections::BTreeMap;
use std::sync::Arc;
use std::time::Instant;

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
    /// A check of the observation contract (tests): every fact of the
    /// world's truth channel is replaced by NaN before the scorer takes it,
    /// but for the landing the technician measures (a lab's own reading).
    /// Nothing a strike plans or learns may change.
    pub poison_truth: bool,
    /// Stall the host this long at a random moment of each strike (its
    /// strike thread grants the rig time with no heartbeat), with the
    /// board's 20 ms watchdog set, ms.
    pub host_stall_ms: Option<f64>,
}

/// The watchdog a board keeps (the emulator's default), set for strikes
/// with injected host stalls, s.
pub const BOARD_WATCHDOG_S: f64 = 0.02;

/// Where in a strike an injected stall may fall: this long after its
/// start, at most (the face set, the launch, the tracking and the swing
/// all lie within it), s.
const STALL_WINDOW_S: f64 = 2.0;

/// One injected host stall and what it did.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct HostStall {
    /// Strike number (from 0), and when in it the stall began (rig time
    /// since the strike's start), s; how long it lasted, ms.
    pub strike: usize,
    pub at_s: f64,
    pub duration_ms: f64,
    /// The sequence's state when it began.
    pub state: &'static str,
    /// After the swing was committed to the rig (planned, swinging or later).
    pub after_commit: bool,
    /// The rig's watchdog tripped on it.
    pub watchdog_tripped: bool,
    /// How the strike ended: "struck", "aborted: REASON", "missed", ….
    pub outcome: String,
    /// The longest gap the strike itself saw on the rig's clock between
    /// two of its looks (`StrikeRecord::host_stalls`), ms; none if it saw
    /// none.
    pub seen_by_strike_ms: Option<f64>,
}

impl HostStall {
    /// The longest stall `rec` saw.
    pub fn seen_in(rec: &crate::strike::sequence::StrikeRecord) -> Option<f64> {
        rec.host_stalls
            .iter()
            .map(|s| s.gap_ms)
            .fold(None, |m: Option<f64>, g| Some(m.map_or(g, |m| m.max(g))))
    }
}

/// How [`strike_scored`] scores a strike.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ScoreOptions {
    /// See [`MonteCarloOptions::poison_truth`].
    pub poison_truth: bool,
    /// A host stall: when after the strike's start, and how long, s.
    pub stall: Option<(f64, f64)>,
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
    /// Where the strikes ran: "simulated" (in process) or "emulator".
    pub rig: String,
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
    /// The landings' distances from the target point (range and lateral
    /// together), RMS over the strikes after the learning ones, and the
    /// 95th percentile over all, m.
    pub landing_error_2d_rms_after_feedback_m: Option<f64>,
    pub landing_error_2d_p95_m: Option<f64>,
    /// The true contact against the plan's, RMS, ms.
    pub timing_error_rms_ms: Option<f64>,
    /// Strikes whose contact the camera saw (the ball leaving the face).
    pub contacts_observed: u32,
    /// The camera's contact (its stamp less the profile's latency) against
    /// the world's, ms: mean and standard deviation.
    pub contact_estimate_error_ms: Option<MeanSigma>,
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
    /// Strikes the rig's watchdog aborted.
    pub watchdog_trips: u32,
    /// Each injected host stall (`--host-stall-ms`), and what it did.
    pub host_stalls: Vec<HostStall>,
    /// The calibrations run over the link first (`--calibrate`): each
    /// value beside the profile's and the world's.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub calibration: Option<serde_json::Value>,
    /// Each strike's record and its truth (the commands report them one by one).
    #[serde(skip)]
    pub strikes: Vec<ScoredStrike>,
}

/// One strike as the rig saw it, beside what the world knows of it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ScoredStrike {
    #[serde(flatten)]
    pub record: StrikeRecord,
    pub truth: StrikeTruth,
    /// The world's landing's distance from the target point (on the
    /// target line, `target_m` from the launch point), m: struck balls.
    pub landing_error_2d_m: Option<f64>,
}

impl ScoredStrike {
    /// A strike's record beside its truth.
    pub fn new(record: StrikeRecord, truth: StrikeTruth) -> Self {
        let landing_error_2d_m =
            match (truth.struck, truth.landing_range_m, truth.landing_lateral_m) {
                (true, Some(r), Some(l)) => Some((r - record.target_m).hypot(l)),
                _ => None,
            };
        Self {
            record,
            truth,
            landing_error_2d_m,
        }
    }

    /// The world's landing distance less the target, m (struck balls).
    pub fn error_m(&self) -> Option<f64> {
        self.truth
            .landing_distance_m
            .filter(|_| self.truth.struck)
            .map(|r| r - self.record.target_m)
    }
    /// The true contact against the plan's, s.
    pub fn timing_error_s(&self) -> Option<f64> {
        Some(self.truth.contact_time_s? - self.record.predicted_strike_time_s?)
    }
    /// The observed contact against the true one (rig time), s.
    pub fn contact_estimate_error_s(&self) -> Option<f64> {
        Some(self.record.contact_time_s? - self.truth.contact_time_s?)
    }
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
    let mut stalls = Vec::new();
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
        // Each launch on its own rig, as if made 7.3 s after the last (as
        // the world's own launches are): each meets its own gusts. With
        // every rig's clock at 0, every launch met the same moment of the
        // draught, which the line-of-sight mean then learnt away.
        let options = SimOptions {
            wind_clock_offset_s: 7.3 * f64::from(i),
            // Its own shot of the launcher: its own fire delay, spin and
            // ball. (Every fresh rig's first shot was the world's first:
            // the same spin every launch, a line-of-sight lean the mean
            // then learnt away, as with the gusts.)
            first_shot: u64::from(i),
            ..SimOptions::simulated(seed)
        };
        let mut rig = SimRig::with_world(p, &world, options)?;
        let flights = rig.flights();
        let mut camera: Box<dyn StrikeCamera> = if two {
            Box::new(
                DualSimStrikeCamera::with_detector(
                    p,
                    world.clone(),
                    o.render.then_some(o.detector),
                    seed,
                    flights,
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
                    flights,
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
        let mut tape = TapeMeasure::new(p.strike.landing_tape_sigma_m, seed);
        let stall = o.host_stall_ms.map(|ms| {
            // Its own stream: the strikes' other draws do not move.
            let u = (seed.wrapping_mul(0xD1B5_4A32_D192_ED03) >> 11) as f64 / (1u64 << 53) as f64;
            (u * STALL_WINDOW_S, ms * 1e-3)
        });
        if stall.is_some() {
            rig.send(crate::rig::Command::SetWatchdog {
                timeout_s: BOARD_WATCHDOG_S,
            })?;
        }
        let so = ScoreOptions {
            poison_truth: o.poison_truth,
            stall,
        };
        let (rec, truth, stalled) =
            strike_scored(&mut rig, camera.as_mut(), seq, &mut tape, so, stop)?;
        if let Some(mut h) = stalled {
            h.strike = strikes.len();
            stalls.push(h);
        }
        frames += camera.frames();
        if o.feedback {
            feedback.learn(&rec);
        }
        strikes.push(ScoredStrike::new(rec, truth));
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
    report.watchdog_trips = report
        .strikes
        .iter()
        .filter(|s| {
            matches!(&s.record.abort_reason, Some(AbortReason::Trip(t)) if t.contains("watchdog"))
        })
        .count() as u32;
    report.host_stalls = stalls;
    Ok(report)
}

/// One strike on a simulated rig, scored: the sequence runs on the rig's
/// telemetry and the camera's frames; the world's truth is collected
/// beside it, and once a struck ball is down the technician's tape
/// measures the landing, which is typed in as on a real rig. A strike
/// aborted before its ball fell through the zone (a ball read as beyond
/// the face, a swing that could not be planned) still counts against the
/// hit rate if the ball was within reach, so the disarmed rig is run on
/// until the world's ball crosses the zone (or 5 s of rig time pass).
///
/// With a stall in `so`, the host's strike thread stops that far into
/// the strike for that long: rig time passes with no heartbeat.
pub fn strike_scored(
    rig: &mut SimRig,
    camera: &mut dyn StrikeCamera,
    seq: Sequence,
    tape: &mut TapeMeasure,
    so: ScoreOptions,
    stop: &dyn Fn() -> bool,
) -> Result<(StrikeRecord, StrikeTruth, Option<HostStall>), StrikeError> {
    let poison = so.poison_truth;
    let start_s = rig.now_s();
    let mut stall = so.stall;
    let mut stalled: Option<HostStall> = None;
    let take = |truth: &mut StrikeTruth, ev: TruthEvent| {
        truth.take(&if poison { ev.poisoned() } else { ev })
    };
    let truth_rx = rig.truth_events();
    let mut truth = StrikeTruth::default();
    let mut d = StrikeDriver::new(seq);
    let mut typed = None;
    loop {
        if stop() {
            d.abort(rig, AbortReason::Interrupted)?;
        }
        let landing = if d.seq.awaits_landing() { typed } else { None };
        if let Some((at_s, dur_s)) = stall.filter(|(at, _)| rig.now_s() - start_s >= *at) {
            stall = None;
            let state = d.seq.state();
            let after_commit = matches!(
                state,
                crate::strike::sequence::StrikeState::Planned
                    | crate::strike::sequence::StrikeState::Swinging
                    | crate::strike::sequence::StrikeState::Struck
            );
            // The host hangs: its telemetry waits for it (handed to the
            // sequence when it wakes, as a serial link's buffer would).
            let mut tel = rig.run_silent_for(dur_s)?;
            let tripped = tel.iter().any(|t| {
                matches!(t, Telemetry::Trip(tr) if tr.reason == crate::rig::TripReason::Watchdog)
            });
            let now = rig.now_s();
            for t in tel.drain(..) {
                for c in crate::strike::run::feed_telemetry(&mut d.seq, camera, &t, now)? {
                    rig.send(c)?;
                }
            }
            stalled = Some(HostStall {
                strike: 0,
                at_s,
                duration_ms: dur_s * 1e3,
                state: state.name(),
                after_commit,
                watchdog_tripped: tripped,
                outcome: String::new(),
                seen_by_strike_ms: None,
            });
        }
        let done = d.step(rig, camera, landing)?;
        while let Ok(ev) = truth_rx.try_recv() {
            take(&mut truth, ev);
        }
        if typed.is_none() {
            typed = tape.measure(&truth);
        }
        if done {
            break;
        }
    }
    let rec = d.seq.into_record();
    if let Some(h) = stalled.as_mut() {
        h.seen_by_strike_ms = HostStall::seen_in(&rec);
        h.outcome = match (&rec.abort_reason, truth.struck) {
            (Some(r), _) => format!("aborted: {}", r.describe()),
            (None, true) => "struck".into(),
            (None, false) => "missed".into(),
        };
    }
    if truth.radial_offset_m.is_none() && rec.abort_reason.is_some() {
        for _ in 0..250 {
            rig.run_for(WAIT_STEP_S)?;
            while let Ok(ev) = truth_rx.try_recv() {
                take(&mut truth, ev);
            }
            if truth.radial_offset_m.is_some() {
                break;
            }
        }
    }
    Ok((rec, truth, stalled))
}

/// The figures of a run's scored strikes (`sim strike`'s, in process or
/// over the emulator).
#[allow(clippy::too_many_arguments)]
pub fn summarise(
    p: &Profile,
    o: &MonteCarloOptions,
    planner: &Planner,
    tilt_rad: f64,
    feedback: Feedback,
    strikes: Vec<ScoredStrike>,
    frames: u64,
    started: Instant,
) -> MonteCarloReport {
    let n = strikes.len() as u32;
    // Scored against the world: the paddle met the ball.
    let hits = strikes.iter().filter(|s| s.truth.struck).count() as u32;
    // The face sweeps an annulus of its radius about the paddle's circle:
    // a ball is within reach when its distance from the pan axis is.
    let (reach, r) = (p.paddle.face_radius_m, p.paddle.radius_from_pan_axis_m);
    let reachable_of = |s: &ScoredStrike| match (s.truth.radial_offset_m, s.truth.swing_offset_m) {
        (Some(dr), Some(ds)) => ((r + dr).hypot(ds) - r).abs() <= reach,
        _ => false,
    };
    let reachable = strikes.iter().filter(|s| reachable_of(s)).count() as u32;
    let hits_reachable = strikes
        .iter()
        .filter(|s| s.truth.struck && reachable_of(s))
        .count() as u32;
    let errors: Vec<f64> = strikes.iter().filter_map(|s| s.error_m()).collect();
    let after: Vec<f64> = strikes
        .iter()
        .skip(o.learn_strikes as usize)
        .filter_map(|s| s.error_m())
        .collect();
    let abs: Vec<f64> = errors.iter().map(|e| e.abs()).collect();
    let errors_2d: Vec<f64> = strikes
        .iter()
        .filter_map(|s| s.landing_error_2d_m)
        .collect();
    let after_2d: Vec<f64> = strikes
        .iter()
        .skip(o.learn_strikes as usize)
        .filter_map(|s| s.landing_error_2d_m)
        .collect();
    let lateral: Vec<f64> = strikes
        .iter()
        .filter(|s| s.truth.struck)
        .filter_map(|s| s.truth.landing_lateral_m)
        .collect();
    let timing: Vec<f64> = strikes
        .iter()
        .filter_map(|s| s.timing_error_s().map(|t| t * 1e3))
        .collect();
    let contact_errors: Vec<f64> = strikes
        .iter()
        .filter_map(|s| s.contact_estimate_error_s().map(|t| t * 1e3))
        .collect();
    let seen = strikes
        .iter()
        .filter(|s| s.record.contact.is_some())
        .count() as u32;
    let latency: Vec<f64> = strikes
        .iter()
        .filter_map(|s| s.record.plan_latency_ms)
        .collect();
    let mut aborts = BTreeMap::new();
    for s in &strikes {
        if let Some(r) = &s.record.abort_reason {
            *aborts.entry(r.key()).or_insert(0) += 1;
        }
        if s.record.abort_reason.is_none() && !s.truth.struck {
            *aborts.entry("missed").or_insert(0) += 1;
        }
    }
    let mut plan_latency_ms = BTreeMap::new();
    plan_latency_ms.insert("median", percentile(&latency, 0.5));
    plan_latency_ms.insert("p99", percentile(&latency, 0.99));
    MonteCarloReport {
        rig: "simulated".into(),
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
        landing_error_2d_rms_after_feedback_m: rms(&after_2d),
        landing_error_2d_p95_m: percentile(&errors_2d, 0.95),
        timing_error_rms_ms: rms(&timing),
        contacts_observed: seen,
        contact_estimate_error_ms: MeanSigma::of(&contact_errors),
        plan_latency_ms,
        aborts,
        tilt_rad,
        reachable_range_m: planner.reachable_m(),
        corrections: feedback.corrections,
        frames,
        detector_measured: BTreeMap::new(),
        wall_s: started.elapsed().as_secs_f64(),
        watchdog_trips: 0,
        host_stalls: Vec::new(),
        calibration: None,
        strikes,
    }
}

/// A mean and a standard deviation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MeanSigma {
    pub mean: f64,
    pub sigma: f64,
    pub n: usize,
}

impl MeanSigma {
    pub fn of(v: &[f64]) -> Option<Self> {
        if v.is_empty() {
            return None;
        }
        let n = v.len() as f64;
        let mean = v.iter().sum::<f64>() / n;
        let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0).max(1.0);
        Some(Self {
            mean,
            sigma: var.sqrt(),
            n: v.len(),
        })
    }
}
