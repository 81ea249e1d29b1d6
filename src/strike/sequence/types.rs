//! The sequence's states, abort reasons, settings, observations and record.

use super::*;

/// Where the sequence is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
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
#[derive(Debug, Clone, PartialEq, Serialize)]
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
    /// A second camera (`[camera2]`) reads the offset along the first
    /// camera's line of sight; the plan uses it.
    pub second_camera: bool,
    /// The swing starts this long after the plan, s: the rig's
    /// `command_lead_s` (0 in-process; a serial rig's trajectory must reach
    /// the board before its start time).
    pub start_lead_s: f64,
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
            second_camera: false,
            start_lead_s: 0.0,
        }
    }
}

/// What the camera gave for one frame: its host stamp and, when the ball
/// was found, its position in the camera's plane (across the image and up).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Observation {
    pub index: u64,
    pub t_s: f64,
    pub ball: Option<(f64, f64)>,
}

/// The record of one strike.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StrikeRecord {
    pub target_m: f64,
    pub hit: bool,
    /// Distance from the launch point, m (typed in on a real rig).
    pub landing_m: Option<f64>,
    /// Range error along the target line and lateral error across it, m.
    pub error_m: Option<f64>,
    pub lateral_error_m: Option<f64>,
    /// When the plan said the face would meet the ball, rig time.
    pub predicted_strike_time_s: Option<f64>,
    /// When the rig says it did (the simulated rig), rig time.
    pub strike_time_s: Option<f64>,
    pub v0_est_mps: Option<f64>,
    /// The simulated rig's launch speed (its vertical part), for scoring.
    pub v0_true_mps: Option<f64>,
    pub tilt_rad: f64,
    pub pan_speed_rad_s: Option<f64>,
    pub plan: Option<SwingPlan>,
    /// Wall time from the frame that completed the fit to the plan, ms.
    pub plan_latency_ms: Option<f64>,
    pub abort_reason: Option<AbortReason>,
    /// The state the sequence was in when it aborted.
    pub aborted_in: Option<StrikeState>,
    /// The corrections the plan used.
    pub corrections: Corrections,
    /// Truth from the simulated rig: the ball's offsets at the zone, and
    /// where on the face it was met.
    pub radial_offset_m: Option<f64>,
    pub swing_offset_m: Option<f64>,
    pub face_offset_m: Option<f64>,
    /// The second camera's reading of the ball's offset along the first
    /// camera's line of sight at the zone, as the plan used it, m.
    pub measured_offset_m: Option<f64>,
    pub detections: usize,
    /// (state, rig time entered) for every state passed.
    pub states: Vec<(StrikeState, f64)>,
}

impl StrikeRecord {
    pub fn timing_error_s(&self) -> Option<f64> {
        Some(self.strike_time_s? - self.predicted_strike_time_s?)
    }
}
