//! The sequence's states, abort reasons, settings, observations and record.

use super::*;

/// Where the sequence is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StrikeState {
    Idle,
    Armed,
    TiltSet,
    Launch,
    Tracking,
    Planned,
    Swinging,
    Struck,
    Landed,
    Missed,
    Returning,
    Done,
    Aborted,
}

impl StrikeState {
    pub fn name(self) -> &'static str {
        match self {
            StrikeState::Idle => "idle",
            StrikeState::Armed => "armed",
            StrikeState::TiltSet => "tilt set",
            StrikeState::Launch => "launch",
            StrikeState::Tracking => "tracking",
            StrikeState::Planned => "planned",
            StrikeState::Swinging => "swinging",
            StrikeState::Struck => "struck",
            StrikeState::Landed => "landed",
            StrikeState::Missed => "missed",
            StrikeState::Returning => "returning",
            StrikeState::Done => "done",
            StrikeState::Aborted => "aborted",
        }
    }
}

/// Why a strike stopped early.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind", content = "detail")]
pub enum AbortReason {
    /// The camera lost the ball (or never saw it).
    BallLost,
    /// The ball's track could not be fitted.
    NoFit(String),
    /// The ball falls outside the face's reach (its offset along the
    /// swing, or the radius the camera sees, is beyond the face).
    OutOfReach,
    /// No swing within the pan's limits meets the ball in time.
    PlanInfeasible(String),
    /// The plan would send the ball further across the target line than
    /// the profile's `strike.lateral_limit_m` allows.
    OffLine {
        lateral_m: f64,
        limit_m: f64,
    },
    /// The target is beyond what the rig reaches.
    Unreachable(String),
    EStop,
    Trip(String),
    LinkLost,
    /// A state outlived its timeout.
    Timeout(String),
    /// The operator (or a signal) stopped it.
    Interrupted,
    /// The rig refused a command.
    Refused(String),
}

impl AbortReason {
    /// The short name used to count aborts by reason.
    pub fn key(&self) -> &'static str {
        match self {
            AbortReason::BallLost => "ball_lost",
            AbortReason::NoFit(_) => "no_fit",
            AbortReason::OutOfReach => "out_of_reach",
            AbortReason::PlanInfeasible(_) => "plan_infeasible",
            AbortReason::OffLine { .. } => "off_line",
            AbortReason::Unreachable(_) => "unreachable",
            AbortReason::EStop => "estop",
            AbortReason::Trip(_) => "trip",
            AbortReason::LinkLost => "link_lost",
            AbortReason::Timeout(_) => "timeout",
            AbortReason::Interrupted => "interrupted",
            AbortReason::Refused(_) => "refused",
        }
    }
    pub fn describe(&self) -> String {
        match self {
            AbortReason::BallLost => "the camera lost the ball".into(),
            AbortReason::NoFit(e) => format!("no track fit: {e}"),
            AbortReason::OutOfReach => "the ball falls outside the paddle face's reach".into(),
            AbortReason::PlanInfeasible(e) => format!("no feasible swing: {e}"),
            AbortReason::OffLine { lateral_m, limit_m } => format!(
                "let go: the ball would land {:.0} cm off the target line (strike.lateral_limit_m {:.0} cm)",
                lateral_m * 100.0,
                limit_m * 100.0
            ),
            AbortReason::Unreachable(e) => e.clone(),
            AbortReason::EStop => "e-stop".into(),
            AbortReason::Trip(e) => format!("trip: {e}"),
            AbortReason::LinkLost => "the rig's link was lost".into(),
            AbortReason::Timeout(s) => format!("timed out in state {s}"),
            AbortReason::Interrupted => "interrupted".into(),
            AbortReason::Refused(e) => format!("the rig refused: {e}"),
        }
    }
}

/// Timeouts and tolerances of the sequence.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SequenceConfig {
    /// The tilt (and the pan at rest) within this of their set points…
    pub tilt_tolerance_rad: f64,
    pub pan_tolerance_rad: f64,
    /// …for this long counts as set.
    pub settle_hold_s: f64,
    pub tilt_timeout_s: f64,
    /// No ball seen this long after the launch: lost.
    pub first_sight_timeout_s: f64,
    /// No detection for this long while tracking: lost.
    pub gap_timeout_s: f64,
    pub tracking_timeout_s: f64,
    /// After the planned contact, wait this long for the strike.
    pub strike_window_s: f64,
    pub landing_timeout_s: f64,
    pub return_timeout_s: f64,
    /// Detections needed before a plan.
    pub min_points: usize,
    /// Plan when the predicted strike is this far away, s.
    pub plan_lead_s: f64,
    /// The camera's capture-to-host latency the profile states, s.
    pub camera_latency_s: f64,
    /// The second camera's (`[camera2] latency_s`; the first camera's
    /// without one), s.
    pub second_camera_latency_s: f64,
    /// A second camera (`[camera2]`) reads the offset along the first
    /// camera's line of sight; the plan uses it.
    pub second_camera: bool,
    /// The swing starts this long after the plan, s: the rig's
    /// `command_lead_s` (0 in-process; a serial rig's trajectory must reach
    /// the board before its start time).
    pub start_lead_s: f64,
    /// A ball the plan sends further than this across the target line is
    /// let go (`strike.lateral_limit_m`; 0: none is), m.
    pub lateral_limit_m: f64,
}

impl SequenceConfig {
    pub fn from_profile(p: &Profile) -> Self {
        Self {
            tilt_tolerance_rad: p.strike.tilt_ready_tolerance_rad,
            pan_tolerance_rad: 0.15,
            settle_hold_s: 0.05,
            tilt_timeout_s: 3.0,
            first_sight_timeout_s: 0.5,
            gap_timeout_s: 0.3,
            tracking_timeout_s: 4.0,
            strike_window_s: 0.15,
            landing_timeout_s: 5.0,
            return_timeout_s: 2.0,
            min_points: 6,
            plan_lead_s: p.strike.plan_lead_s,
            camera_latency_s: p.camera.latency_s,
            second_camera_latency_s: p
                .camera2
                .as_ref()
                .map_or(p.camera.latency_s, |c| c.latency_s),
            second_camera: false,
            start_lead_s: 0.0,
            lateral_limit_m: p.strike.lateral_limit_m,
        }
    }
}

/// What the camera gave for one frame: the vision pipeline's observation
/// (`vision::observe`), the one form in which a detection reaches the strike.
pub use crate::vision::observe::Observation;

/// The record of one strike.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StrikeRecord {
    pub target_m: f64,
    /// The rig saw the ball struck: the camera saw it leave the face, or
    /// a landing was typed in.
    pub hit: bool,
    /// How far from the launch point the ball landed, m, as measured by
    /// hand: the straight distance from the typed range along the target
    /// line and offset across it (the range alone when no offset was typed).
    pub landing_m: Option<f64>,
    /// Distance error (the landing's distance less the target's) and the
    /// lateral error across the target line (when it was measured), m.
    pub error_m: Option<f64>,
    pub lateral_error_m: Option<f64>,
    /// When the plan said the face would meet the ball, rig time.
    pub predicted_strike_time_s: Option<f64>,
    /// Where the plan meant the face to meet the ball: its height above
    /// the launch point in the camera's plane, m.
    pub planned_contact_height_m: Option<f64>,
    /// The contact as the camera saw it (the incoming and outgoing tracks).
    pub contact: Option<crate::strike::contact::ObservedContact>,
    /// The observed contact in rig time (its camera stamp less the
    /// profile's camera latency), s.
    pub contact_time_s: Option<f64>,
    /// When the camera saw the incoming ball pass the planned contact
    /// height (its incoming track, struck or not), rig time, s.
    pub observed_ball_time_s: Option<f64>,
    pub v0_est_mps: Option<f64>,
    /// The plan's track fit: its points' RMS about the fitted flight, m,
    /// and how many points it kept.
    pub fit_residual_rms_m: Option<f64>,
    pub fit_points: Option<usize>,
    pub tilt_rad: f64,
    pub pan_speed_rad_s: Option<f64>,
    pub plan: Option<SwingPlan>,
    /// Wall time from the frame that completed the fit to the plan, ms.
    pub plan_latency_ms: Option<f64>,
    /// Why it aborted: in JSON, `abort_reason` (the description) and
    /// `abort_kind` (the short name aborts are counted by).
    #[serde(flatten, serialize_with = "abort_fields")]
    pub abort_reason: Option<AbortReason>,
    /// The state the sequence was in when it aborted.
    pub aborted_in: Option<StrikeState>,
    /// The corrections the plan used.
    pub corrections: Corrections,
    /// The second camera's reading of the ball's offset along the first
    /// camera's line of sight at the zone, as the plan used it, m.
    pub measured_offset_m: Option<f64>,
    /// With one camera: its estimate of the ball's drift along its line of
    /// sight at the zone, from perspective (beyond its launch plane,
    /// weighed against the launcher's spread), and its remaining σ, m.
    pub estimated_offset_m: Option<f64>,
    pub estimated_offset_sigma_m: Option<f64>,
    /// The track fit's drift speed along the line of sight, before the
    /// learned mean is taken off, m/s (what that mean learns from).
    pub beyond_speed_fit_mps: Option<f64>,
    /// Where the paddle moved to wait for a ball far along the swing, rad.
    pub rest_moved_rad: Option<f64>,
    /// Detections the first camera's track took (after the launch, above
    /// the launch point), and the second camera's.
    pub detections: usize,
    pub detections_second: usize,
    /// (state, rig time entered) for every state passed; in JSON, a list
    /// of `{state, t_s}`.
    #[serde(serialize_with = "state_entries")]
    pub states: Vec<(StrikeState, f64)>,
    /// Gaps in the host's stepping of the sequence, seen on the rig's own
    /// clock (telemetry that came in a burst after the host stopped
    /// looking): a host stall, with the state it hit.
    pub host_stalls: Vec<SeenStall>,
}

/// A host stall as the strike saw it: rig time went on `gap_ms` between
/// two of its looks at the rig, where it expected one step.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize)]
pub struct SeenStall {
    pub state: StrikeState,
    /// Rig time of the look before the gap, s.
    pub from_s: f64,
    pub gap_ms: f64,
}

impl SeenStall {
    /// Whether the swing was already on the rig (committed) when it hit.
    pub fn after_commit(&self) -> bool {
        matches!(
            self.state,
            StrikeState::Planned | StrikeState::Swinging | StrikeState::Struck
        )
    }
}

/// An abort reason as the record's JSON gives it: its description and its
/// short name (both null without an abort).
fn abort_fields<S: serde::Serializer>(a: &Option<AbortReason>, s: S) -> Result<S::Ok, S::Error> {
    use serde::ser::SerializeMap;
    let mut m = s.serialize_map(Some(2))?;
    m.serialize_entry("abort_reason", &a.as_ref().map(AbortReason::describe))?;
    m.serialize_entry("abort_kind", &a.as_ref().map(AbortReason::key))?;
    m.end()
}

/// The states passed as the record's JSON gives them: `{state, t_s}` each.
fn state_entries<S: serde::Serializer>(
    states: &[(StrikeState, f64)],
    s: S,
) -> Result<S::Ok, S::Error> {
    #[derive(Serialize)]
    struct Entry {
        state: StrikeState,
        t_s: f64,
    }
    s.collect_seq(states.iter().map(|&(state, t_s)| Entry { state, t_s }))
}

/// The farthest landing a hand-measured distance may name, m.
pub const MAX_TYPED_LANDING_M: f64 = 100.0;

/// Why a hand-measured landing is refused.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum TypedLandingError {
    #[error("must be a distance in [0, {max_m}] m, got {}", crate::inputs::Num(*value_m))]
    OutOfRange { value_m: f64, max_m: f64 },
    #[error("the lateral offset must be within ±{max_m} m, got {}", crate::inputs::Num(*value_m))]
    LateralOutOfRange { value_m: f64, max_m: f64 },
    #[error("this strike has no unseen landing to score (it aborted, was scored already, or its rig sees its landings)")]
    NothingToScore,
}

/// A hand-measured landing distance, checked: finite, within
/// [0, [`MAX_TYPED_LANDING_M`]] m.
pub fn check_typed_landing(landing_m: f64) -> Result<f64, TypedLandingError> {
    if landing_m.is_finite() && (0.0..=MAX_TYPED_LANDING_M).contains(&landing_m) {
        Ok(landing_m)
    } else {
        Err(TypedLandingError::OutOfRange {
            value_m: landing_m,
            max_m: MAX_TYPED_LANDING_M,
        })
    }
}

/// A landing as a technician measures it with a tape: the range along
/// the target line from the launch point, and optionally the offset across
/// that line (positive along the paddle's radius at the strike angle), m.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TypedLanding {
    pub range_m: f64,
    pub lateral_m: Option<f64>,
}

impl TypedLanding {
    pub fn range(range_m: f64) -> Self {
        Self {
            range_m,
            lateral_m: None,
        }
    }
}

/// The farthest a hand-measured lateral offset may be, m.
pub const MAX_TYPED_LATERAL_M: f64 = 10.0;

/// A hand-measured lateral offset, checked: finite, within ±[`MAX_TYPED_LATERAL_M`].
pub fn check_typed_lateral(lateral_m: f64) -> Result<f64, TypedLandingError> {
    if lateral_m.is_finite() && lateral_m.abs() <= MAX_TYPED_LATERAL_M {
        Ok(lateral_m)
    } else {
        Err(TypedLandingError::LateralOutOfRange {
            value_m: lateral_m,
            max_m: MAX_TYPED_LATERAL_M,
        })
    }
}

impl StrikeRecord {
    /// How late the contact came against the plan, from what the camera
    /// saw (positive: late, so the next plan waits longer): the observed
    /// contact (where the outgoing track leaves the incoming one) less when
    /// the plan, with its timing correction, put it; for a ball the camera
    /// saw no contact of, when its incoming track passed the height the
    /// plan meant to meet it at.
    ///
    /// The contact's own time, because the face may not be where the
    /// camera's frame puts it: a camera whose scale or pose is a little
    /// off reads the face's height a few millimetres wrong, the ball falls
    /// that much further (or less) before the face meets it, and the
    /// contact comes a few milliseconds after the ball passed the planned
    /// height (5 ms on seed 101 with the camera calibrated). The contact
    /// time follows the ball's fall, not the face's sweep, so it is the
    /// plan's time, which the correction moves, that this error settles.
    /// Not the height the face met the ball at: the face is a disc swept
    /// across the ball's fall, so that height hardly moves with the
    /// correction, and a correction learnt from it walks without settling.
    /// Both times are on the camera's clock, so an error in its latency
    /// cancels here (and is `calibrate latency`'s to find).
    pub fn timing_error_s(&self) -> Option<f64> {
        let predicted = self.predicted_strike_time_s?;
        let seen = self.contact_time_s.or(self.observed_ball_time_s)?;
        Some(seen - predicted)
    }

    /// How far from the target point the ball landed, m, from the landing
    /// as typed: the range along the target line and the lateral offset
    /// (none without a lateral; the range alone is `error_m`).
    pub fn error_2d_m(&self) -> Option<f64> {
        let (d, lat) = (self.landing_m?, self.lateral_error_m?);
        let range_m = (d * d - lat * lat).max(0.0).sqrt();
        Some((range_m - self.target_m).hypot(lat))
    }

    /// The swing went by and the ball was not seen to pass the face (a
    /// ball the camera saw fall past it never enters `Struck`), nothing
    /// aborted, and no landing was typed: only a landing measured by hand
    /// can score this strike.
    pub fn awaits_typed_landing(&self) -> bool {
        self.abort_reason.is_none()
            && self.landing_m.is_none()
            && self.states.iter().any(|(s, _)| *s == StrikeState::Struck)
    }

    /// Take a landing measured by hand (a landing means the paddle met the
    /// ball). What [`Sequence::landing_typed`] does during a strike.
    pub(super) fn set_typed_landing(&mut self, landing: TypedLanding) {
        let distance_m = landing
            .lateral_m
            .map_or(landing.range_m, |l| landing.range_m.hypot(l));
        self.landing_m = Some(distance_m);
        self.error_m = Some(distance_m - self.target_m);
        self.lateral_error_m = landing.lateral_m;
        self.hit = true;
    }

    /// Score a finished strike that [awaits a typed
    /// landing](Self::awaits_typed_landing) with the landing measured by
    /// hand, checked as [`check_typed_landing`] and [`check_typed_lateral`]
    /// do; the record then holds what the same landing given during the
    /// strike would have put there.
    pub fn score_typed_landing(&mut self, landing: TypedLanding) -> Result<(), TypedLandingError> {
        let range_m = check_typed_landing(landing.range_m)?;
        let lateral_m = landing.lateral_m.map(check_typed_lateral).transpose()?;
        if !self.awaits_typed_landing() {
            return Err(TypedLandingError::NothingToScore);
        }
        self.set_typed_landing(TypedLanding { range_m, lateral_m });
        Ok(())
    }
}
