//! Typed reports of `strike` and `sim strike`: the JSON is the struct, the
//! text is printed from its fields.

use super::report::Report;
use ballstriker::sim::montecarlo::{MonteCarloReport, ScoredStrike};
use ballstriker::strike::sequence::StrikeRecord;
use ballstriker::strike::Corrections;
use serde::Serialize;

/// How one strike ended, as its report says it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum StrikeOutcome {
    Aborted,
    /// Struck and landed (the landing measured).
    Hit,
    /// The camera saw the ball leave the face; nobody measured the landing.
    StruckUnmeasured,
    /// The swing went by; the camera could not tell whether the face met
    /// the ball, and nobody measured a landing.
    SwungUnmeasured,
    /// The camera saw the ball go past the face.
    Missed,
}

impl StrikeOutcome {
    pub fn of(r: &StrikeRecord) -> Self {
        if r.abort_reason.is_some() {
            StrikeOutcome::Aborted
        } else if r.landing_m.is_some() {
            StrikeOutcome::Hit
        } else if r.hit {
            StrikeOutcome::StruckUnmeasured
        } else if r.awaits_typed_landing() {
            StrikeOutcome::SwungUnmeasured
        } else {
            StrikeOutcome::Missed
        }
    }
}

/// `strike`: one strike on the current rig.
#[derive(Debug, Clone, Serialize)]
pub struct StrikeReport {
    /// How it ended: aborted, hit, struck_unmeasured (the camera saw the
    /// contact, no landing was measured), swung_unmeasured (neither the
    /// contact seen nor a landing measured), missed.
    pub outcome: StrikeOutcome,
    /// The strike's own record (its target, states and abort among it).
    #[serde(flatten)]
    pub record: StrikeRecord,
    pub learned_corrections: Corrections,
    /// One σ of each learned bias after this strike (none: the fixed filter).
    pub learned_sigma: Option<ballstriker::strike::run::BiasSigmas>,
    pub corrections_file: String,
    /// Strikes the corrections file held from another rig (its profile
    /// saved since), forgotten before this strike.
    #[serde(skip_serializing_if = "is_zero")]
    pub forgotten_strikes: u32,
    /// The simulated world's truth about the strike, for the report only
    /// (nothing above learned from it).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub truth: Option<ballstriker::sim::score::StrikeTruth>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub landing_typed_ignored: Option<&'static str>,
    /// The camera the strike saw through, and the frames it handed out.
    pub camera: String,
    pub camera_frames: u64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub log: Option<String>,
    /// The plot `--plot FILE` wrote, of the run's strikes.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub plot: Option<String>,
}

fn is_zero(n: &u32) -> bool {
    *n == 0
}

fn fmt_m(v: Option<f64>) -> String {
    v.map_or("-".into(), |x| format!("{x:.3} m"))
}

impl Report for StrikeReport {
    fn text(&self) -> String {
        let r = &self.record;
        let target_m = r.target_m;
        let head = match &r.abort_reason {
            Some(reason) => format!(
                "strike at {target_m:.2} m aborted in {}: {}",
                r.aborted_in.map_or("?", |s| s.name()),
                reason.describe()
            ),
            None => format!(
                "strike at {target_m:.2} m: {}; landing {} (error {}, lateral {}); tilt {:.3} rad, pan {} rad/s, plan {} ms; log {}",
                match self.outcome {
                    StrikeOutcome::StruckUnmeasured => "struck (the camera saw the ball leave the face), landing not measured (give --landing-m to score it)",
                    StrikeOutcome::SwungUnmeasured => "swung (the camera could not tell whether the face met the ball), landing not measured (give --landing-m to score it)",
                    StrikeOutcome::Missed => "missed",
                    _ => "hit",
                },
                fmt_m(r.landing_m),
                fmt_m(r.error_m),
                fmt_m(r.lateral_error_m),
                r.tilt_rad,
                r.pan_speed_rad_s.map_or("-".into(), |w| format!("{w:.3}")),
                r.plan_latency_ms.map_or("-".into(), |w| format!("{w:.3}")),
                self.log.as_deref().unwrap_or("-")
            ),
        };
        let c = &self.learned_corrections;
        let pm = ballstriker::strike::run::fmt_bias;
        let sig = self.learned_sigma;
        let mut out = format!(
            "{head}\nlearned: range {}, lateral {} at {target_m:.2} m, timing {}",
            pm(c.range_m, sig.map(|s| s.range_m), 100.0, "cm"),
            pm(
                c.strike_angle_rad * target_m,
                sig.map(|s| s.strike_angle_rad * target_m),
                100.0,
                "cm"
            ),
            pm(c.timing_s, sig.map(|s| s.timing_s), 1e3, "ms"),
        );
        if self.forgotten_strikes > 0 {
            out.push_str(&format!(
                "\n{} strikes learnt on another rig (its profile has changed since) were forgotten",
                self.forgotten_strikes
            ));
        }
        out
    }
}

/// A failed strike, as its run log's result.
#[derive(Debug, Clone, Serialize)]
pub struct StrikeFailure {
    pub ok: bool,
    pub error: String,
}

/// The strikes of `sim strike`: every record in the command's JSON, their
/// count in the run log's result.
#[derive(Debug, Clone, Serialize)]
#[serde(untagged)]
pub enum Strikes {
    Records(Vec<ScoredStrike>),
    Count(usize),
}

/// `sim strike`: Monte-Carlo strikes on the simulated world.
#[derive(Debug, Clone, Serialize)]
pub struct SimStrikeReport {
    #[serde(flatten)]
    pub run: MonteCarloReport,
    pub strikes: Strikes,
    pub learn_strikes: u32,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub log: Option<String>,
    /// The plot `--plot FILE` wrote, of the run's strikes.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub plot: Option<String>,
}

impl Report for SimStrikeReport {
    fn text(&self) -> String {
        let r = &self.run;
        let cm = |v: Option<f64>| v.map_or("-".into(), |x| format!("{:.1} cm", x * 100.0));
        let latency = |k: &str| {
            r.plan_latency_ms
                .get(k)
                .copied()
                .flatten()
                .map_or("-".into(), |t| format!("{t:.3}"))
        };
        let detectors: String = r
            .detector_measured
            .iter()
            .map(|(cam, d)| {
                format!(
                    "\ndetector ({cam}): the ball found in {} of {} frames with it in view, {} false detections; \
                     centroid error σ {:.3} / {:.3} px (across / down), bias {:+.3} / {:+.3} px, median {:.3} px",
                    d.frames_found,
                    d.frames_ball_in_view,
                    d.false_detections,
                    d.centroid_sigma_px.0,
                    d.centroid_sigma_px.1,
                    d.centroid_bias_px.0,
                    d.centroid_bias_px.1,
                    d.centroid_error_median_px
                )
            })
            .collect();
        let summary = format!(
            "{} launches at {:.2} m ({}): {} hits ({:.1} %), reachable {} (hit rate {}), geometric bound {:.1} %\n\
             landing error RMS {} (after {} strikes of feedback {}), p95 {}, lateral RMS {}, timing RMS {} ms\n\
             plan latency median {} ms, p99 {} ms; aborts {:?}; tilt {:.3} rad; corrections {:?}; {:.1} s; log {}",
            r.launches,
            r.target_m,
            if r.rendered { "rendered" } else { "not rendered" },
            r.hits,
            100.0 * r.hit_rate,
            r.reachable,
            r.hit_rate_reachable
                .map_or("-".into(), |h| format!("{:.1} %", 100.0 * h)),
            100.0 * r.geometric_bound,
            cm(r.landing_error_rms_m),
            self.learn_strikes,
            cm(r.landing_error_rms_after_feedback_m),
            cm(r.landing_error_p95_m),
            cm(r.lateral_error_rms_m),
            r.timing_error_rms_ms
                .map_or("-".into(), |t| format!("{t:.2}")),
            latency("median"),
            latency("p99"),
            r.aborts,
            r.tilt_rad,
            r.corrections,
            r.wall_s,
            self.log.as_deref().unwrap_or("-")
        );
        summary + &detectors
    }
}
