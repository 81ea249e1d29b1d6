//! The plan from a fitted track: the second camera's reading, the
//! lateral line and the swing.

use super::*;
use crate::vision::track::{drift_per_speed, BeyondFit};

/// How far beyond a ball's reach the aim may be and the ball still be
/// struck, to land as near the aim as it goes, m.
const NEAREST_AIM_M: f64 = 0.25;

/// A ball the second camera reads beyond the face's reach is still met, as
/// near its reading as the face reaches, when the reach is within this many
/// σ of the reading; further out, it is out of reach.
const SECOND_READING_REACH_SIGMAS: f64 = 3.0;

/// The largest share w of a reading (0..1) at which the face still meets
/// the ball, `meets(w)`: the whole reading when it meets there, or when the
/// face meets no share of it (the caller's plan then says why).
fn nearest_share(meets: impl Fn(f64) -> bool) -> f64 {
    if meets(1.0) || !meets(0.0) {
        return 1.0;
    }
    let (mut lo, mut hi) = (0.0, 1.0);
    for _ in 0..12 {
        let mid = 0.5 * (lo + hi);
        if meets(mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    lo
}

impl Sequence {
    /// The model's outcome of meeting the ball `at` at this launch's face
    /// angle, at the slowest swing and the learnt strike angle: `None` when
    /// the face cannot meet it at all.
    fn slowest_outcome(&self, at: &BallAtZone) -> Option<crate::strike::planner::Outcome> {
        self.planner.outcome(
            at,
            self.choice.tilt_rad,
            self.planner.pan_speed_range_rad_s.0,
            self.corrections.strike_angle_rad,
        )
    }

    /// The second camera's reading τ after the launch: the ball's offset
    /// across its image and its rate, from its own track's launch time and
    /// the first camera's launch speed (`None` until its track fits).
    pub(super) fn second_reading(&self, v0_mps: f64, tau_s: f64) -> Option<(f64, f64)> {
        let tracker = self.tracker2.as_ref()?;
        let fit = tracker.fit_current()?.ok()?;
        let clock = tracker.clock();
        let (taus, xs): (Vec<f64>, Vec<f64>) = self
            .lateral2
            .iter()
            .map(|&(i, t, d, x)| {
                let t = clock.as_ref().map_or(t, |c| c.time_s(i, t)) + d;
                (t - fit.t_launch_s, x)
            })
            .unzip();
        let l = fit_lateral(&self.ball_model, v0_mps, &taus, &xs).ok()?;
        Some(l.at(&self.ball_model, v0_mps, tau_s))
    }

    /// The ball at the zone as the camera sees it: falling at
    /// `fall_speed_mps`, and where its detections put it across the image
    /// (the offset along whichever axis is not its line of sight).
    fn seen_at_zone(&self, t_zone_s: f64, fall_speed_mps: f64) -> BallAtZone {
        let (x_m, v_mps) = self.lateral_at(t_zone_s + self.cfg.camera_latency_s);
        BallAtZone::vertical(fall_speed_mps).with_across(self.planner.line_of_sight, x_m, v_mps)
    }

    pub(super) fn lateral_at(&self, t_host_s: f64) -> (f64, f64) {
        // Least squares line through the detections' lateral positions.
        let n = self.lateral.len() as f64;
        if n < 2.0 {
            return (self.lateral.first().map_or(0.0, |p| p.1), 0.0);
        }
        let mt = self.lateral.iter().map(|p| p.0).sum::<f64>() / n;
        let mx = self.lateral.iter().map(|p| p.1).sum::<f64>() / n;
        let (mut sxx, mut sxy) = (0.0, 0.0);
        for (t, x) in &self.lateral {
            sxx += (t - mt) * (t - mt);
            sxy += (t - mt) * (x - mx);
        }
        let v = if sxx > 0.0 { sxy / sxx } else { 0.0 };
        (mx + v * (t_host_s - mt), v)
    }

    /// A ball far along the swing is met at a strike angle turned towards
    /// it, further from (or nearer to) the paddle's rest than the usual
    /// swing: the pan, within its acceleration limit, may then not get
    /// there in time, or not reach the swing's speed in so short a move.
    /// While the ball is still high, the paddle moves to a rest as far
    /// behind that angle as the usual rest is behind the strike angle, so
    /// every swing is the usual one. Once a launch.
    pub(super) fn move_rest(
        &mut self,
        t_zone_s: f64,
        fall_speed_mps: f64,
        now_s: f64,
    ) -> Vec<Command> {
        self.rest_moved = true;
        let at = self.seen_at_zone(t_zone_s, fall_speed_mps);
        let Some(o) = self.slowest_outcome(&at) else {
            return Vec::new();
        };
        let Some(from_rad) = self.last_sample.map(|s| s.position_rad[0]) else {
            return Vec::new();
        };
        let usual_rad = self.planner.strike_angle_rad - self.pan_rest_rad;
        if (o.strike_angle_rad - from_rad - usual_rad).abs() <= REST_MOVE_MIN_RAD {
            return Vec::new();
        }
        let to_rad = o.strike_angle_rad - usual_rad;
        let t0_s = now_s + self.cfg.start_lead_s.max(0.0);
        match plan_strike(from_rad, to_rad, REST_MOVE_S, 0.0, &self.limits) {
            Ok(m) => {
                self.record.rest_moved_rad = Some(to_rad);
                vec![Command::FollowFrom {
                    axis: AxisId::Pan,
                    trajectory: Box::new(m.trajectory),
                    t0_s,
                }]
            }
            Err(_) => Vec::new(),
        }
    }

    /// Plan the swing from this fit and start it, or abort. With
    /// `unless_feasible_at_s` a look ahead: the swing starts now only if,
    /// planned then (the next frame), it could no longer be flown within
    /// the pan's limits (a ball far along the swing turns the strike
    /// angle, and the pan has further to go); otherwise nothing happens
    /// and nothing is recorded (no abort either: the plan at the usual
    /// lead decides).
    pub(super) fn plan(
        &mut self,
        fit: &LaunchFit,
        t_zone_s: f64,
        fall_speed_mps: f64,
        now_s: f64,
        started: Instant,
        unless_feasible_at_s: Option<f64>,
    ) -> Vec<Command> {
        let kept = unless_feasible_at_s.map(|_| self.record.clone());
        // The ball's own drag, where the track told it: it flies the struck
        // ball's way to the target too.
        self.planner.ball = crate::vision::track::with_drag_scale(
            &self.ball_model,
            fit.beyond.map_or(0.0, |b| b.drag_scale),
        );
        self.record.v0_est_mps = Some(fit.v0_mps);
        self.record.fit_residual_rms_m = Some(fit.residual_rms_m);
        self.record.fit_points = Some(fit.points_used);

        let mut at = self.seen_at_zone(t_zone_s, fall_speed_mps);
        let tau_zone = fit.strike.map(|s| s.time_s - fit.t_launch_s);
        let unread = at;
        // The unseen offset's σ, for how much of the face a ball may be met
        // square on: the launch spread (or the second camera's reading's)
        // until this track's reading says better.
        self.planner.unseen_sigma_m = self.planner.unseen_prior_sigma_m;
        let second = tau_zone.and_then(|tau| self.second_reading(fit.v0_mps, tau));
        if let (None, Some(b), Some(tau)) = (second, fit.beyond, tau_zone) {
            // One camera: the drift along its line of sight, from the
            // perspective in the track (the fit weighs it against the
            // launcher's spread about the learned mean), taken relative to
            // that mean. The mean of n readings is itself uncertain by
            // σ/√n, so the reading is trusted by n/(n + 1): not at all
            // before the first (a calibration error can read as a 10 cm
            // lean), nearly fully after a few.
            self.record.beyond_speed_fit_mps = Some(b.speed_mps);
            let n = f64::from(self.corrections.beyond_launches);
            let trust = n / (n + 1.0);
            let relative = BeyondFit {
                speed_mps: trust * (b.speed_mps - self.corrections.beyond_speed_mps),
                ..b
            };
            let (d, vd) = relative.at(&self.ball_model, fit.v0_mps, tau);
            let (u, _) = drift_per_speed(&self.ball_model, fit.v0_mps, tau);
            let spread = self
                .fit_opts
                .perspective
                .map_or(0.0, |c| c.beyond_speed_sigma_mps);
            self.record.estimated_offset_m = Some(d);
            let sigma_m = u
                * (b.speed_sigma_mps.powi(2) + spread.powi(2) / n.max(1e-9))
                    .sqrt()
                    .min(spread);
            self.record.estimated_offset_sigma_m = Some(sigma_m);
            if sigma_m.is_finite() && sigma_m > 0.0 {
                self.planner.unseen_sigma_m =
                    sigma_m.max(crate::strike::planner::SEEN_OFFSET_SIGMA_M);
            }
            // A ball read just beyond the face's reach may well be within
            // it (the reading's σ is ~1 cm): it is met as near its reading
            // as the face reaches.
            let los = self.planner.line_of_sight;
            // Beyond the plane is in towards the pan axis.
            let sign = match los {
                LineOfSight::Radial => -1.0,
                LineOfSight::Swing => 1.0,
            };
            let read = |w: f64| at.with_along(los, sign * w * d, sign * w * vd);
            let meets = |w: f64| {
                let a = read(w);
                self.slowest_outcome(&a).is_some()
            };
            let w = nearest_share(meets);
            at = read(w);
        }
        if let Some((d, vd)) = second {
            self.record.measured_offset_m = Some(d);
            // As the one camera's reading: a ball read just beyond the
            // face's reach (the reading is a few millimetres off) is met as
            // near its reading as the face reaches; one read further out
            // than the reading's error could put it is out of reach.
            let los = self.planner.line_of_sight;
            let read = |w: f64| at.with_along(los, w * d, w * vd);
            let meets = |w: f64| self.slowest_outcome(&read(w)).is_some();
            let w = nearest_share(meets);
            let beyond_m = (1.0 - w) * d.abs();
            let w = if beyond_m > SECOND_READING_REACH_SIGMAS * self.planner.unseen_prior_sigma_m {
                1.0
            } else {
                w
            };
            at = read(w);
        }
        let aim = self.target_m - self.corrections.range_m;
        let solved = self
            .planner
            .solve_speed(
                &at,
                self.choice.tilt_rad,
                aim,
                self.corrections.strike_angle_rad,
            )
            .or_else(|e| {
                // No swing speed sends a ball met where the second camera
                // reads it to the target, yet the face meets it: swing as
                // one camera would (the reading's offset unassumed) rather
                // than let a ball within reach go by.
                let meets = self.slowest_outcome(&at).is_some();
                if self.record.measured_offset_m.is_some() && meets {
                    self.planner.solve_speed(
                        &unread,
                        self.choice.tilt_rad,
                        aim,
                        self.corrections.strike_angle_rad,
                    )
                } else {
                    Err(e)
                }
            })
            .or_else(|e| match e {
                // A ball whose reach (at this face angle) just misses the
                // aim is sent as near it as it goes: a landing a few
                // centimetres off beats a ball let by.
                PlanError::NoSpeed { min_m, max_m, .. }
                    if min_m.is_finite()
                        && max_m.is_finite()
                        && min_m < max_m
                        && (aim - aim.clamp(min_m, max_m)).abs() <= NEAREST_AIM_M =>
                {
                    let margin = 1e-3 * (max_m - min_m);
                    self.planner.solve_speed(
                        &at,
                        self.choice.tilt_rad,
                        aim.clamp(min_m + margin, max_m - margin),
                        self.corrections.strike_angle_rad,
                    )
                }
                other => Err(other),
            });
        let plan = match solved {
            Ok(p) => p,
            Err(e) => {
                let reason = if self.slowest_outcome(&at).is_none() {
                    AbortReason::OutOfReach
                } else {
                    AbortReason::PlanInfeasible(e.to_string())
                };
                if let Some(k) = kept {
                    self.record = k;
                    return Vec::new();
                }
                return self.abort(reason, now_s);
            }
        };
        // A ball that would fly too far off the line is let go, as the
        // profile asks: its strike would only spoil the landing figures.
        let limit_m = self.cfg.lateral_limit_m;
        if limit_m > 0.0 && plan.predicted_lateral_m.abs() > limit_m {
            if let Some(k) = kept {
                self.record = k;
                return Vec::new();
            }
            return self.abort(
                AbortReason::OffLine {
                    lateral_m: plan.predicted_lateral_m,
                    limit_m,
                },
                now_s,
            );
        }
        // The paddle arrives when the ball is `contact_height` above the zone.
        let contact_s =
            t_zone_s - plan.contact_height_m / fall_speed_mps + self.corrections.timing_s;
        let start_rad = self
            .last_sample
            .map_or(self.pan_rest_rad, |s| s.position_rad[0]);
        // The trajectory's time 0 (later than now on a rig whose commands
        // take a while to reach its loop).
        let t0_s = now_s + self.cfg.start_lead_s.max(0.0);
        let fly = |t0: f64| {
            plan_strike(
                start_rad,
                plan.strike_angle_rad,
                contact_s - t0,
                plan.pan_speed_rad_s,
                &self.limits,
            )
        };
        if let (Some(k), Some(next_s)) = (&kept, unless_feasible_at_s) {
            if fly(next_s + self.cfg.start_lead_s.max(0.0)).is_ok() || fly(t0_s).is_err() {
                self.record = k.clone();
                return Vec::new();
            }
        }
        let traj = match fly(t0_s) {
            // The way back to rest goes with the swing: once committed, the
            // rig runs both to the end on its own.
            Ok(t) => t.returning_to(self.pan_rest_rad, &self.limits),
            Err(e) => {
                // A contact already past: the fit (from few points, a lost
                // track) put the ball's fall earlier than it is.
                let left_s = contact_s - t0_s;
                let why = if left_s <= 0.0 {
                    format!(
                        "the fit ({} detections, v0 {:.2} m/s) puts the contact {:.0} ms ago",
                        self.record.detections,
                        fit.v0_mps,
                        -left_s * 1e3
                    )
                } else {
                    e.to_string()
                };
                return self.abort(AbortReason::PlanInfeasible(why), now_s);
            }
        };
        self.record.plan_latency_ms = Some(started.elapsed().as_secs_f64() * 1e3);
        self.record.plan = Some(plan);
        self.record.pan_speed_rad_s = Some(plan.pan_speed_rad_s);
        self.record.predicted_strike_time_s = Some(contact_s);
        // Where the face is to meet the ball, in the camera's plane (the
        // zone is the track fit's strike height there).
        self.record.planned_contact_height_m = Some(self.zone_height_m + plan.contact_height_m);
        self.contact_s = contact_s;
        self.points_at_plan = self.points.len();
        self.enter(StrikeState::Planned, now_s);
        self.enter(StrikeState::Swinging, now_s);
        vec![Command::FollowFrom {
            axis: AxisId::Pan,
            trajectory: Box::new(traj.trajectory),
            t0_s,
        }]
    }
}

#[cfg(test)]
mod tests {
    use super::nearest_share;

    #[test]
    fn the_nearest_share_is_the_edge_of_what_the_face_meets() {
        let w = nearest_share(|w| w <= 0.37);
        assert!(w <= 0.37 && 0.37 - w < 1.0 / 4096.0, "{w}");
        // Met in full: the whole reading. Met at no share: the whole reading
        // too (the plan then refuses it with its reason).
        assert_eq!(nearest_share(|_| true), 1.0);
        assert_eq!(nearest_share(|_| false), 1.0);
    }
}
