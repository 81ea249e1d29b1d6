//! The strike sequence as a state machine: idle → armed → tilt set → launch
//! → tracking → planned → swinging → struck → landed (or missed) → paddle
//! back to rest. Pure: it takes the rig's telemetry, the camera's
//! observations and the clock, and answers with the commands to send; the
//! CLI, the Monte-Carlo runner and the console only drive it. Every state
//! has a timeout, and every abort carries its reason and disarms the rig
//! (zero torque).

use super::contact::{observe_contact, IncomingTrack, Point};
use super::planner::{BallAtZone, Corrections, PlanError, Planner, SwingPlan, TiltChoice};
use crate::control::trajectory::{plan_strike, Limits};
use crate::model::ball::BallModel;
use crate::profile::{LineOfSight, Profile};
use crate::rig::{AxisId, BallEvent, Command, ControllerKind, Sample, Telemetry, TripReason};
use crate::vision::calib::PlaneCamera;
use crate::vision::track::{FitOptions, LaunchFit, Perspective, Tracker};
use crate::vision::two_view::fit_lateral;
use serde::Serialize;
use std::time::Instant;

mod plan;
mod types;
pub use types::*;

/// The sequence.
pub struct Sequence {
    cfg: SequenceConfig,
    planner: Planner,
    limits: Limits,
    choice: TiltChoice,
    target_m: f64,
    corrections: Corrections,
    ball_model: BallModel,
    fit_opts: FitOptions,
    pan_rest_rad: f64,
    /// The pan's controller for the swing: the profile's `strike.swing_controller`.
    pan_controller: ControllerKind,
    state: StrikeState,
    entered_s: f64,
    settled_since_s: Option<f64>,
    last_sample: Option<Sample>,
    tracker: Option<Tracker>,
    /// (host stamp, lateral position) of every detection of this launch.
    lateral: Vec<(f64, f64)>,
    /// The second camera's heights, and its (frame, stamp, position
    /// across its image) of every detection, on its own clock.
    tracker2: Option<Tracker>,
    lateral2: Vec<(u64, f64, f64, f64)>,
    launch_cmd_s: f64,
    /// The paddle has been moved to a rest nearer this ball's strike angle.
    rest_moved: bool,
    /// The camera's nominal frame period and how well it is known, s.
    frame_period_s: f64,
    frame_period_sigma_s: f64,
    last_detection_s: Option<f64>,
    /// When the rig reports the ball launched (rig time), this launch.
    launched_s: Option<f64>,
    contact_s: f64,
    /// Every detection of this launch that counts (frame index, camera
    /// stamp, across, up): the incoming track, and after the swing the
    /// outgoing one.
    /// The detections (frame index, (stamp, across, height), row delay).
    points: Vec<(u64, Point, f64)>,
    /// Detections the plan was made on (the incoming track's surely).
    points_at_plan: usize,
    /// The strike zone's height above the launch point, m.
    zone_height_m: f64,
    gravity_mps2: f64,
    record: StrikeRecord,
}

/// How much earlier than `plan_lead_s` a swing that needs longer may be
/// planned, s.
const EARLY_PLAN_WINDOW_S: f64 = 0.15;
/// How long the paddle takes to move to a rest nearer a ball far along the
/// swing, s (done before the swing may be planned).
const REST_MOVE_S: f64 = 0.25;
/// The paddle moves to a rest nearer this ball's strike angle when the
/// swing from its rest would differ from the usual one by more than this, rad.
const REST_MOVE_MIN_RAD: f64 = 0.15;

/// The least slack, s, by which a frame may seem to precede the launch
/// and its detection still count (the profile's latency may be off by
/// this much).
const PRE_LAUNCH_SLACK_S: f64 = 0.03;

/// The noise of a track's heights the one-camera line-of-sight fit
/// assumes, px of image (it sets the weight of the launcher's spread
/// against the points, and the reading's σ): well above the detector's
/// centroid noise (~0.01 px, `sim strike`'s `detector_measured`), as what the
/// frame clock's line leaves of the stamps' jitter and the drag model's
/// error move the heights more than the centroid does.
const LINE_OF_SIGHT_POINT_SIGMA_PX: f64 = 0.15;

impl Sequence {
    /// A strike at `target_m`: the face angle is chosen now, before the
    /// launch. An unreachable target is refused with the reachable range.
    pub fn new(
        p: &Profile,
        cfg: SequenceConfig,
        target_m: f64,
        corrections: Corrections,
    ) -> Result<Self, PlanError> {
        let mut planner = Planner::from_profile(p)?;
        if cfg.second_camera {
            planner = planner.with_radial_measured();
        }
        // The learned correction may aim past what the rig reaches while
        // the target itself is within it: aim at the nearest reachable.
        let aim = target_m - corrections.range_m;
        let choice = match planner.choose_tilt(aim) {
            Err(PlanError::Unreachable { min_m, max_m, .. })
                if (min_m..=max_m).contains(&target_m) =>
            {
                let margin = 1e-3 * (max_m - min_m);
                planner.choose_tilt(aim.clamp(min_m + margin, max_m - margin))?
            }
            // The refusal names the target asked for, not the corrected aim.
            Err(PlanError::Unreachable { min_m, max_m, .. }) => {
                return Err(PlanError::Unreachable {
                    target_m,
                    min_m,
                    max_m,
                })
            }
            other => other?,
        };
        let limits = Limits {
            velocity_max_rad_s: p.control.trajectory.pan_velocity_max_rad_s,
            accel_max_rad_s2: p.control.trajectory.pan_accel_max_rad_s2,
        };
        let mut fit_opts = FitOptions {
            strike_height_m: Some(p.strike.zone_height_m),
            ..FitOptions::default()
        };
        fit_opts.min_points = cfg.min_points.max(3);
        if !cfg.second_camera {
            fit_opts.perspective = Some(Perspective {
                distance_m: p.camera.distance_m,
                center_height_m: p.camera.center_height_m,
                // One horizontal axis of a launch σ off vertical: σ/√2.
                beyond_speed_sigma_mps: p.launcher.speed_mean_mps
                    * (p.launcher.angle_sigma_rad / std::f64::consts::SQRT_2).sin(),
                beyond_speed_mean_mps: corrections.beyond_speed_mps,
                // The points' noise at the launch plane, as the fit assumes it.
                point_sigma_m: LINE_OF_SIGHT_POINT_SIGMA_PX * p.camera.distance_m
                    / PlaneCamera::from_profile(&p.camera).map_or(f64::NAN, |c| c.intrinsics.fy_px),
                drag_spread_sigma: p.ball.drag_spread_sigma,
            });
        }
        Ok(Self {
            cfg,
            planner,
            limits,
            choice,
            target_m,
            corrections,
            ball_model: BallModel::from_profile(p),
            fit_opts,
            pan_rest_rad: p.strike.pan_rest_rad,
            pan_controller: p.strike.swing_controller,
            rest_moved: false,
            frame_period_s: 1.0 / p.camera.frame_rate_hz,
            frame_period_sigma_s: p.camera.frame_rate_tolerance / p.camera.frame_rate_hz,
            state: StrikeState::Idle,
            entered_s: 0.0,
            settled_since_s: None,
            last_sample: None,
            tracker: None,
            lateral: Vec::new(),
            tracker2: None,
            lateral2: Vec::new(),
            launch_cmd_s: 0.0,
            last_detection_s: None,
            launched_s: None,
            contact_s: f64::NAN,
            points: Vec::new(),
            points_at_plan: 0,
            zone_height_m: p.strike.zone_height_m,
            gravity_mps2: p.world.gravity_mps2,
            record: StrikeRecord {
                target_m,
                hit: false,
                landing_m: None,
                error_m: None,
                lateral_error_m: None,
                predicted_strike_time_s: None,
                planned_contact_height_m: None,
                contact: None,
                contact_time_s: None,
                observed_ball_time_s: None,
                v0_est_mps: None,
                fit_residual_rms_m: None,
                fit_points: None,
                tilt_rad: choice.tilt_rad,
                pan_speed_rad_s: None,
                plan: None,
                plan_latency_ms: None,
                abort_reason: None,
                aborted_in: None,
                corrections,
                measured_offset_m: None,
                estimated_offset_m: None,
                estimated_offset_sigma_m: None,
                beyond_speed_fit_mps: None,
                rest_moved_rad: None,
                detections: 0,
                detections_second: 0,
                states: vec![(StrikeState::Idle, 0.0)],
                host_stalls: Vec::new(),
            },
        })
    }

    pub fn state(&self) -> StrikeState {
        self.state
    }
    pub fn tilt_choice(&self) -> &TiltChoice {
        &self.choice
    }
    pub fn record(&self) -> &StrikeRecord {
        &self.record
    }
    pub fn into_record(self) -> StrikeRecord {
        self.record
    }
    pub fn is_finished(&self) -> bool {
        matches!(self.state, StrikeState::Done | StrikeState::Aborted)
    }
    /// Waiting for the landing to be typed in (no rig sees its landings).
    pub fn awaits_landing(&self) -> bool {
        self.state == StrikeState::Struck
    }

    /// The sequence still takes camera frames: while it tracks, and after
    /// the plan until the swing's contact has been looked for.
    pub fn wants_frames(&self) -> bool {
        matches!(
            self.state,
            StrikeState::Tracking | StrikeState::Planned | StrikeState::Swinging
        )
    }

    fn enter(&mut self, s: StrikeState, now_s: f64) {
        tracing::info!(state = s.name(), t_s = now_s, "strike");
        self.state = s;
        self.entered_s = now_s;
        self.settled_since_s = None;
        self.record.states.push((s, now_s));
    }

    /// Stop: the reason is kept, the rig disarmed (zero torque).
    /// The driver saw the host stall (kept in the record).
    pub fn note_host_stall(&mut self, stall: SeenStall) {
        self.record.host_stalls.push(stall);
    }

    pub fn abort(&mut self, reason: AbortReason, now_s: f64) -> Vec<Command> {
        if self.is_finished() {
            return Vec::new();
        }
        tracing::warn!(
            state = self.state.name(),
            reason = %reason.describe(),
            t_s = now_s,
            "strike aborted"
        );
        self.record.aborted_in = Some(self.state);
        self.record.abort_reason = Some(reason);
        self.enter(StrikeState::Aborted, now_s);
        vec![Command::Disarm]
    }

    /// Begin: arm, hold the pan at rest, set the face angle.
    pub fn start(&mut self, now_s: f64) -> Vec<Command> {
        if self.state != StrikeState::Idle {
            return Vec::new();
        }
        self.enter(StrikeState::Armed, now_s);
        let cmds = vec![
            Command::Arm,
            // The pan follows the swing on `strike.swing_controller`.
            Command::SetController {
                axis: AxisId::Pan,
                kind: self.pan_controller,
            },
            Command::SetPoint {
                axis: AxisId::Pan,
                position_rad: self.pan_rest_rad,
            },
            Command::SetPoint {
                axis: AxisId::Tilt,
                position_rad: self.choice.tilt_rad,
            },
        ];
        self.enter(StrikeState::TiltSet, now_s);
        cmds
    }

    /// The landing as measured by hand: its range along the target line
    /// from the launch point, and (when measured) its offset across it.
    pub fn landing_typed(&mut self, landing: TypedLanding, now_s: f64) -> Vec<Command> {
        if !matches!(self.state, StrikeState::Struck | StrikeState::Swinging) {
            return Vec::new();
        }
        self.record.set_typed_landing(landing);
        self.enter(StrikeState::Landed, now_s);
        self.go_home(now_s)
    }

    fn go_home(&mut self, now_s: f64) -> Vec<Command> {
        self.enter(StrikeState::Returning, now_s);
        vec![Command::SetPoint {
            axis: AxisId::Pan,
            position_rad: self.pan_rest_rad,
        }]
    }

    /// One piece of telemetry.
    pub fn on_telemetry(&mut self, t: &Telemetry, now_s: f64) -> Vec<Command> {
        match t {
            Telemetry::Samples(s) => {
                if let Some(last) = s.last() {
                    self.last_sample = Some(*last);
                }
                Vec::new()
            }
            Telemetry::Trip(tr) => {
                let reason = if tr.reason == TripReason::EStop {
                    AbortReason::EStop
                } else {
                    AbortReason::Trip(tr.reason.describe().to_string())
                };
                self.abort(reason, now_s)
            }
            Telemetry::Link(e) if e.is_failure() => self.abort(AbortReason::LinkLost, now_s),
            Telemetry::Refused { reason } if !self.is_finished() => {
                self.abort(AbortReason::Refused(reason.to_string()), now_s)
            }
            Telemetry::Ball(ev) => self.on_ball(ev, now_s),
            _ => Vec::new(),
        }
    }

    fn on_ball(&mut self, ev: &BallEvent, _now_s: f64) -> Vec<Command> {
        let BallEvent::Launched { t_s } = *ev;
        self.launched_s = Some(t_s);
        Vec::new()
    }

    /// One camera frame.
    pub fn on_observation(&mut self, o: &Observation, now_s: f64) -> Vec<Command> {
        if matches!(self.state, StrikeState::Planned | StrikeState::Swinging) {
            // After the plan: the rest of the fall, and the ball leaving the face.
            if let Some((x_m, h_m)) = o.ball {
                let repeat = self
                    .points
                    .last()
                    .is_some_and(|(i, p, _)| *i + 1 == o.index && (p.1, p.2) == (x_m, h_m));
                if h_m >= 0.02 && !self.before_launch(o.t_s) && !repeat {
                    self.points
                        .push((o.index, (o.t_s, x_m, h_m), o.row_delay_s));
                }
            }
            return Vec::new();
        }
        if self.state != StrikeState::Tracking {
            return Vec::new();
        }
        let before_launch = self.before_launch(o.t_s);
        let Some(tracker) = self.tracker.as_mut() else {
            return Vec::new();
        };
        tracker.observe_frame(o.index, o.t_s);
        let Some((x_m, h_m)) = o.ball else {
            return Vec::new();
        };
        // Only the ball above the launch point counts (the tube's mouth
        // and the floor are not the flight), and only after the launch.
        if h_m < 0.02 || before_launch {
            return Vec::new();
        }
        if !tracker.add_detection(o.index, o.t_s, o.row_delay_s, h_m) {
            // The driver's repeat of the frame before: nothing new.
            return Vec::new();
        }
        self.lateral.push((o.t_s + o.row_delay_s, x_m));
        self.points
            .push((o.index, (o.t_s, x_m, h_m), o.row_delay_s));
        self.last_detection_s = Some(now_s);
        self.record.detections += 1;
        if self.record.detections < self.cfg.min_points {
            return Vec::new();
        }
        let started = Instant::now();
        let fit = match tracker.fit_current() {
            Some(Ok(f)) => f,
            Some(Err(_)) | None => return Vec::new(),
        };
        let Some(strike) = fit.strike else {
            return Vec::new();
        };
        // The fit's clock is the camera's stamps: the latency it adds is
        // taken back to get rig time.
        let t_zone = strike.time_s - self.cfg.camera_latency_s;
        let lead_s = t_zone - now_s;
        // On a rig whose commands take a while to reach its loop, the swing
        // starts that much after the plan: the plan comes that much earlier,
        // so the swing has the time the profile's lead gives it. (Planned
        // at the profile's lead alone, the swing over the serial link had
        // 60 ms less: harder, and the landing RMS on seed 4 went from 0.9
        // to 12.9 cm in process with the same lead.)
        let plan_lead_s = self.cfg.plan_lead_s + self.cfg.start_lead_s.max(0.0);
        if lead_s > plan_lead_s + EARLY_PLAN_WINDOW_S + REST_MOVE_S
            && lead_s <= plan_lead_s + EARLY_PLAN_WINDOW_S + REST_MOVE_S + 0.2
            && !self.rest_moved
        {
            return self.move_rest(t_zone, strike.speed_mps, now_s);
        }
        if lead_s > plan_lead_s {
            // Early only if waiting a frame would leave the pan too little
            // time for this swing.
            if lead_s <= plan_lead_s + EARLY_PLAN_WINDOW_S {
                let next_s = now_s + self.frame_period_s;
                return self.plan(&fit, t_zone, strike.speed_mps, now_s, started, Some(next_s));
            }
            return Vec::new();
        }
        self.plan(&fit, t_zone, strike.speed_mps, now_s, started, None)
    }

    /// Whether a frame stamped `t_stamp_s` (the camera's host stamp) was
    /// taken before the rig fired: its detection is no ball in flight (a
    /// glint, noise the detector took for the ball) and, early in a track,
    /// would pull the fit far off. One frame period (at least
    /// [`PRE_LAUNCH_SLACK_S`]) of slack covers the latency's error. Unknown
    /// until the rig reports the launch.
    fn before_launch(&self, t_stamp_s: f64) -> bool {
        self.taken_before_launch(t_stamp_s, self.cfg.camera_latency_s)
    }

    /// [`Self::before_launch`] for a camera with latency `latency_s`.
    fn taken_before_launch(&self, t_stamp_s: f64, latency_s: f64) -> bool {
        self.launched_s.is_some_and(|l| {
            t_stamp_s - latency_s < l - self.frame_period_s.max(PRE_LAUNCH_SLACK_S)
        })
    }

    /// One frame of the second camera (on its own clock): its heights
    /// give its launch time, its positions across the image the offset the
    /// first camera cannot see.
    pub fn on_second_observation(&mut self, o: &Observation, _now_s: f64) {
        if self.state != StrikeState::Tracking {
            return;
        }
        let before_launch = self.taken_before_launch(o.t_s, self.cfg.second_camera_latency_s);
        let Some(tracker) = self.tracker2.as_mut() else {
            return;
        };
        tracker.observe_frame(o.index, o.t_s);
        let Some((x_m, h_m)) = o.ball else {
            return;
        };
        // As for the first camera: neither the tube's mouth nor a detection
        // in a frame taken before the launch is the ball in flight.
        if h_m < 0.02 || before_launch {
            return;
        }
        if !tracker.add_detection(o.index, o.t_s, o.row_delay_s, h_m) {
            return;
        }
        self.lateral2.push((o.index, o.t_s, o.row_delay_s, x_m));
        self.record.detections_second += 1;
    }

    /// The clock: settling, launching, timeouts.
    pub fn tick(&mut self, now_s: f64) -> Vec<Command> {
        let age = now_s - self.entered_s;
        match self.state {
            StrikeState::TiltSet => {
                let set = self.last_sample.is_some_and(|s| {
                    (s.position_rad[1] - self.choice.tilt_rad).abs() <= self.cfg.tilt_tolerance_rad
                        && (s.position_rad[0] - self.pan_rest_rad).abs()
                            <= self.cfg.pan_tolerance_rad
                        && s.armed
                });
                if set {
                    let since = *self.settled_since_s.get_or_insert(now_s);
                    if now_s - since >= self.cfg.settle_hold_s {
                        self.enter(StrikeState::Launch, now_s);
                        self.launch_cmd_s = now_s;
                        self.tracker = Some(
                            Tracker::new(self.ball_model, self.fit_opts)
                                .with_gap_s(10.0)
                                .with_period_prior(self.frame_period_s, self.frame_period_sigma_s),
                        );
                        self.lateral.clear();
                        self.points.clear();
                        self.points_at_plan = 0;
                        self.launched_s = None;
                        self.tracker2 = self
                            .cfg
                            .second_camera
                            .then(|| Tracker::new(self.ball_model, self.fit_opts).with_gap_s(10.0));
                        self.lateral2.clear();
                        self.enter(StrikeState::Tracking, now_s);
                        return vec![Command::Launch { speed_mps: None }];
                    }
                } else {
                    self.settled_since_s = None;
                }
                if age > self.cfg.tilt_timeout_s {
                    let (tilt_err, pan_err) = self.last_sample.map_or((f64::NAN, f64::NAN), |s| {
                        (
                            s.position_rad[1] - self.choice.tilt_rad,
                            s.position_rad[0] - self.pan_rest_rad,
                        )
                    });
                    return self.abort(
                        AbortReason::Timeout(format!(
                            "tilt set (the face is {:.1} mrad from {:.3} rad, the pan {:.1} mrad from rest)",
                            tilt_err * 1e3,
                            self.choice.tilt_rad,
                            pan_err * 1e3
                        )),
                        now_s,
                    );
                }
                Vec::new()
            }
            StrikeState::Tracking => {
                let lost = match self.last_detection_s {
                    None => now_s - self.launch_cmd_s > self.cfg.first_sight_timeout_s,
                    Some(t) => now_s - t > self.cfg.gap_timeout_s,
                };
                if lost {
                    return self.abort(AbortReason::BallLost, now_s);
                }
                if age > self.cfg.tracking_timeout_s {
                    return self.abort(AbortReason::Timeout("tracking".into()), now_s);
                }
                Vec::new()
            }
            StrikeState::Swinging => {
                // The frames of the contact and after it reach the host a
                // camera latency late.
                if now_s > self.contact_s + self.cfg.strike_window_s + self.cfg.camera_latency_s {
                    return self.resolve_contact(now_s);
                }
                Vec::new()
            }
            StrikeState::Struck => {
                if age > self.cfg.landing_timeout_s {
                    self.enter(StrikeState::Missed, now_s);
                    return self.go_home(now_s);
                }
                Vec::new()
            }
            StrikeState::Returning => {
                let home = self.last_sample.is_some_and(|s| {
                    (s.position_rad[0] - self.pan_rest_rad).abs() <= self.cfg.pan_tolerance_rad
                });
                if home || age > self.cfg.return_timeout_s {
                    self.enter(StrikeState::Done, now_s);
                }
                Vec::new()
            }
            _ => Vec::new(),
        }
    }
}

/// A ball seen this far below the face's planned contact height, still on
/// its incoming track, went past the face, m.
const PASSED_BELOW_M: f64 = 0.05;

impl Sequence {
    /// After the swing: what the camera saw of the contact. The ball left
    /// its incoming track (struck: where and when the tracks meet), or it
    /// fell on past the face (missed), or the camera could not tell (the
    /// landing, typed in, decides).
    fn resolve_contact(&mut self, now_s: f64) -> Vec<Command> {
        let points = self.frame_clock_points();
        let (incoming, outgoing) = self.split_tracks(&points);
        let planned = self.record.planned_contact_height_m;
        self.record.observed_ball_time_s = incoming
            .as_ref()
            .zip(planned)
            .and_then(|(track, h)| track.time_at_height(h))
            .map(|t| t - self.cfg.camera_latency_s);
        if let Some(track) = incoming.as_ref() {
            if outgoing.len() >= 2 {
                let contact =
                    observe_contact(track, &outgoing, self.gravity_mps2, self.ball_model.k_per_m);
                if let Some(c) = contact {
                    self.record.hit = true;
                    self.record.contact = Some(c);
                    self.record.contact_time_s = Some(c.t_camera_s - self.cfg.camera_latency_s);
                    self.enter(StrikeState::Struck, now_s);
                    return Vec::new();
                }
            }
            let lowest = points.iter().map(|p| p.2).fold(f64::INFINITY, f64::min);
            if outgoing.is_empty() && planned.is_some_and(|h| lowest < h - PASSED_BELOW_M) {
                self.enter(StrikeState::Missed, now_s);
                return self.go_home(now_s);
            }
        }
        self.enter(StrikeState::Struck, now_s);
        Vec::new()
    }

    /// The detections split at the first that leaves the incoming track:
    /// the incoming track fitted to those before it, and those after it
    /// that are past the incoming track's last point (the outgoing track).
    fn split_tracks(&self, points: &[Point]) -> (Option<IncomingTrack>, Vec<Point>) {
        let sure = self.points_at_plan.min(points.len());
        let mut n_in = sure;
        let mut track = IncomingTrack::fit(&points[..n_in]);
        while n_in < points.len() {
            let Some(t) = track.as_ref() else { break };
            if t.holds(&points[n_in]) != Some(true) {
                break;
            }
            n_in += 1;
            track = IncomingTrack::fit(&points[..n_in]).or(track);
        }
        (track, points[n_in..].to_vec())
    }

    /// The detections on the camera's frame clock, each at its row's time:
    /// each stamp replaced by the tracker's frame clock (every frame's stamp,
    /// the late ones left out), or before it has one by the straight line
    /// through (frame index, stamp) of the detections (a camera's frames
    /// are evenly spaced; its host stamps jitter by milliseconds, which at
    /// the ball's speed is centimetres).
    fn frame_clock_points(&self) -> Vec<Point> {
        let clock = self
            .tracker
            .as_ref()
            .and_then(|t| t.clock())
            .filter(|c| c.steady);
        if let Some(c) = clock {
            return self
                .points
                .iter()
                .map(|(i, p, d)| (c.time_s(*i, p.0) + d, p.1, p.2))
                .collect();
        }
        let n = self.points.len() as f64;
        if self.points.len() < 3 {
            return self
                .points
                .iter()
                .map(|(_, p, d)| (p.0 + d, p.1, p.2))
                .collect();
        }
        let i0 = self.points[0].0;
        let xs: Vec<f64> = self.points.iter().map(|(i, ..)| (i - i0) as f64).collect();
        let mx = xs.iter().sum::<f64>() / n;
        let my = self.points.iter().map(|(_, p, _)| p.0).sum::<f64>() / n;
        let sxx: f64 = xs.iter().map(|x| (x - mx).powi(2)).sum();
        let sxy: f64 = xs
            .iter()
            .zip(&self.points)
            .map(|(x, (_, p, _))| (x - mx) * (p.0 - my))
            .sum();
        let slope = if sxx > 0.0 {
            sxy / sxx
        } else {
            self.frame_period_s
        };
        self.points
            .iter()
            .zip(&xs)
            .map(|((_, p, d), x)| (my + slope * (x - mx) + d, p.1, p.2))
            .collect()
    }
}
