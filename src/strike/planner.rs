//! The strike planner: from what the camera measured (when the ball falls
//! through the strike zone, how fast, and where across the image) to the
//! paddle's strike angle, swing speed and face angle that send it to a
//! target distance — the inverse of the impact model and the drag flight,
//! within the pan's limits. Pure: the profile's models only (never the
//! simulated world's), no I/O.
//!
//! Geometry (pan frame, z up from the launch point): the launch point sits on
//! the paddle's circle at the strike angle `a`, L = r·r̂(a), with
//! r̂(θ) = (cos θ, sin θ, 0) and the swing direction t̂(θ) = (−sin θ, cos θ, 0).
//! The face centre is at r·r̂(θ₁), at the zone height; its normal leans up
//! from the swing direction by the tilt: n = t̂(θ₁)·cos θ₂ + ẑ·sin θ₂. The
//! target lies D along the floor from the launch point in the swing
//! direction t̂(a); a landing's range error is its distance from the
//! launch point minus D, its lateral error its offset along r̂(a).

use crate::model::ball::{flight_single_pass, BallModel};
use crate::model::impact::ImpactModel;
use crate::model::struck_flight::{self, Lift};
use crate::profile::{LineOfSight, Profile};
use nalgebra::Vector3;
use serde::Serialize;
use thiserror::Error;

/// The flight integration step the planner uses, s (4 ms: RK4 on a ~1 s
/// flight is then within a fraction of a millimetre of the 1 ms solution).
const PLAN_STEP_S: f64 = 0.004;
/// The least headroom (see [`TiltChoice::headroom`]) a face angle needs to
/// be chosen for its low sensitivity; without any that has it, the one with
/// the most headroom is chosen.
const MIN_HEADROOM: f64 = 0.1;
/// How many σ of the launch spread (speed, and offset along and across the
/// swing) a face angle must reach the target across to count as robust.
const ROBUST_SIGMAS: f64 = 2.0;
/// Face angles whose landing spread from the unseen offset is within
/// this fraction, plus `NEAR_SIGMA_ABS_M`, of the least are taken as
/// about as accurate, and a robust one among them is preferred.
const NEAR_SIGMA_REL: f64 = 0.0;
const NEAR_SIGMA_ABS_M: f64 = 0.003;
/// One σ of the second camera's reading of the offset along the first
/// camera's line of sight at the zone, m (`vision --sim --cameras 2` on the
/// default world measures an RMS error under 1 mm; twice that allows for
/// the launches a strike plans on before the ball's fall is seen).
pub const MEASURED_OFFSET_SIGMA_M: f64 = 0.002;
/// Face angles tried when choosing the tilt.
const TILT_GRID: usize = 46;

#[derive(Debug, Error, Clone, PartialEq, Serialize)]
pub enum PlanError {
    #[error("target {target_m:.2} m is out of reach: this rig reaches {min_m:.2} to {max_m:.2} m")]
    Unreachable {
        target_m: f64,
        min_m: f64,
        max_m: f64,
    },
    #[error("{0}")]
    BadInput(String),
    #[error("no swing speed sends the ball {target_m:.2} m with the face at {tilt_rad:.3} rad (reaches {min_m:.2} to {max_m:.2} m)")]
    NoSpeed {
        target_m: f64,
        tilt_rad: f64,
        min_m: f64,
        max_m: f64,
    },
}

/// What the planner knows of one falling ball at the strike-zone height,
/// relative to the launch point.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct BallAtZone {
    /// Downward speed through the zone, m/s.
    pub fall_speed_mps: f64,
    /// Offset along the swing direction t̂(a), m.
    pub swing_offset_m: f64,
    /// Offset along the paddle's radius r̂(a), m (0 when no camera sees it).
    pub radial_offset_m: f64,
    /// Horizontal drift velocity, along the swing and the radius, m/s.
    pub swing_velocity_mps: f64,
    pub radial_velocity_mps: f64,
}

impl BallAtZone {
    pub fn vertical(fall_speed_mps: f64) -> Self {
        Self {
            fall_speed_mps,
            swing_offset_m: 0.0,
            radial_offset_m: 0.0,
            swing_velocity_mps: 0.0,
            radial_velocity_mps: 0.0,
        }
    }

    /// The same ball with its offset and drift along a camera's line of
    /// sight `los` set (the radius or the swing).
    pub fn with_along(mut self, los: LineOfSight, offset_m: f64, velocity_mps: f64) -> Self {
        match los {
            LineOfSight::Radial => {
                self.radial_offset_m = offset_m;
                self.radial_velocity_mps = velocity_mps;
            }
            LineOfSight::Swing => {
                self.swing_offset_m = offset_m;
                self.swing_velocity_mps = velocity_mps;
            }
        }
        self
    }

    /// The same ball with its offset and drift across that line of sight
    /// set: what the camera's image shows sideways.
    pub fn with_across(self, los: LineOfSight, offset_m: f64, velocity_mps: f64) -> Self {
        let across = match los {
            LineOfSight::Radial => LineOfSight::Swing,
            LineOfSight::Swing => LineOfSight::Radial,
        };
        self.with_along(across, offset_m, velocity_mps)
    }
}

/// Learned corrections, added to every plan.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, serde::Deserialize)]
pub struct Corrections {
    /// Subtracted from the target distance, m (the landings' mean range error).
    pub range_m: f64,
    /// Added to the strike angle, rad (turns the face against the lateral error).
    pub strike_angle_rad: f64,
    /// Added to the predicted strike time, s (the mean timing error).
    pub timing_s: f64,
    /// One camera: the mean drift speed along its line of sight its tracks
    /// read, m/s. The launcher's mean lean that way is not what one camera
    /// can tell from a calibration error that reads every launch as
    /// leaning (a height scale ~1 % off reads as ~5 cm at the zone), so the
    /// mean is taken as the camera's own and each launch's reading is
    /// taken relative to it.
    #[serde(default)]
    pub beyond_speed_mps: f64,
    /// Launches that mean is over (it becomes a moving mean after
    /// `BEYOND_MEAN_WINDOW`).
    #[serde(default)]
    pub beyond_launches: u32,
}

/// The learned line-of-sight mean averages the last this many launches.
pub const BEYOND_MEAN_WINDOW: u32 = 200;

/// The model's outcome of one swing.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Outcome {
    /// Landing distance from the launch point, and its offset along the radius, m.
    pub range_m: f64,
    pub lateral_m: f64,
    /// The ball's speed and elevation just off the face.
    pub speed_mps: f64,
    pub elevation_deg: f64,
    /// The pan angle at contact, rad.
    pub strike_angle_rad: f64,
    /// The contact point's distance from the pan axis, m.
    pub contact_radius_m: f64,
    /// The ball's centre above the zone height at contact, m: the paddle
    /// arrives `contact_height_m / fall speed` before the ball crosses the zone.
    pub contact_height_m: f64,
    /// How far from the face's centre the ball touches it, m.
    pub face_offset_m: f64,
    /// The face met the ball square at the strike angle (its flight on the
    /// target line), not turned towards a ball beyond the face's room.
    pub met_square: bool,
}

/// A swing.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize)]
pub struct SwingPlan {
    pub tilt_rad: f64,
    /// Pan angle when the face meets the ball, rad.
    pub strike_angle_rad: f64,
    pub pan_speed_rad_s: f64,
    /// The contact point's speed, m/s.
    pub paddle_speed_mps: f64,
    /// The ball's centre above the zone at contact (the paddle arrives this
    /// high / fall speed before the zone crossing), m.
    pub contact_height_m: f64,
    pub face_offset_m: f64,
    /// The model's landing, from the launch point: along the swing and the radius.
    pub predicted_range_m: f64,
    pub predicted_lateral_m: f64,
    /// The model's ball speed and elevation just after the impact.
    pub launch_speed_mps: f64,
    pub launch_elevation_deg: f64,
    /// Met square at the strike angle (the face squared to the target),
    /// not turned towards the ball.
    #[serde(default)]
    pub met_square: bool,
}

/// The choice of face angle for a target, made before the launch.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize)]
pub struct TiltChoice {
    pub tilt_rad: f64,
    /// The nominal swing (the launcher's mean speed, a vertical launch).
    pub nominal: SwingPlan,
    /// Landing range change per metre of radial offset the camera cannot see.
    pub range_per_radial_m: f64,
    /// The expected range spread from that offset, m (one σ).
    pub range_sigma_from_radial_m: f64,
    /// The nominal swing speed's distance from the ends of the pan's range,
    /// as a fraction of it.
    pub headroom: f64,
    /// The target is within this face angle's reach for launches
    /// `ROBUST_SIGMAS` σ off the mean in speed and in offset along and
    /// across the swing.
    pub robust: bool,
}

/// The planner's fixed data, from the profile.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Planner {
    pub ball: BallModel,
    /// The struck ball's Magnus lift (the spin from the impact's tangential impulse).
    pub lift: Lift,
    pub impact: ImpactModel,
    pub paddle_radius_m: f64,
    pub face_radius_m: f64,
    pub ball_radius_m: f64,
    pub zone_height_m: f64,
    pub floor_below_launch_m: f64,
    pub strike_angle_rad: f64,
    pub tilt_range_rad: (f64, f64),
    pub pan_speed_range_rad_s: (f64, f64),
    /// The launcher's nominal vertical speed and spread (for the tilt choice).
    pub nominal_fall_speed_mps: f64,
    /// One σ of the radial offset at the zone (the launcher's angle spread), m.
    pub radial_sigma_m: f64,
    /// The fall speeds through the zone of launches ±`ROBUST_SIGMAS` σ off
    /// the launcher's mean speed, m/s (slow, fast).
    pub fall_speed_spread_mps: (f64, f64),
    /// One σ of the ball's offset at the zone along each horizontal axis
    /// from the launcher's angle spread, m (kept when a second camera
    /// measures the radial one: the reach must still cover it).
    pub launch_offset_sigma_m: f64,
    pub line_of_sight: LineOfSight,
    /// How far up or down the face (a fraction of its radius) a ball offset
    /// along the swing may at most be met square at the strike angle;
    /// beyond it the strike angle turns towards the ball.
    pub face_use: f64,
    /// Per ball, the face used square is what the offsets' uncertainty
    /// leaves: the contact is kept this many σ of the unseen offset (and
    /// of the seen one) inside the face's edge.
    pub face_edge_sigmas: f64,
    /// One σ of this ball's offset along the camera's line of sight (the
    /// unseen one), m: the launch spread until a reading says better.
    pub unseen_sigma_m: f64,
    /// What `unseen_sigma_m` starts each plan at, m: the launch spread, or
    /// with a second camera its reading's error.
    pub unseen_prior_sigma_m: f64,
}

/// One σ of the second camera's reading of the radial offset at the zone,
/// as the face's use sees it, m. It was 7.8 and 8.0 mm RMS against the
/// world's on seeds 1 and 2 when the reading left out the spin's lift
/// (`sim strike --cameras 2 --launches 200 --target-m 2.0 --json`,
/// `measured_offset_m` against `truth.radial_offset_m`); with the lift in
/// its fit it is 3.0 and 7.3 mm (`--calibrate`), seed 2's mostly a bias
/// (−7.1 mm: the second camera's own pose, which no step calibrates), so
/// the 8 mm stays. The face-angle choice keeps `MEASURED_OFFSET_SIGMA_M`.
pub const SECOND_READING_SIGMA_M: f64 = 0.008;

/// Fixed-point steps of a turned strike's angle against the room its
/// contact leaves up the face (the room shrinks as the angle turns).
const TURNED_ROOM_STEPS: usize = 6;

/// One σ of a ball's offset across the camera's image at the zone, m: the
/// track reads it to a millimetre or two.
pub const SEEN_OFFSET_SIGMA_M: f64 = 0.002;

impl Planner {
    pub fn from_profile(p: &Profile) -> Result<Self, PlanError> {
        let ball = BallModel::from_profile(p);
        let r = p.paddle.radius_from_pan_axis_m;
        let v_max = p.control.trajectory.pan_velocity_max_rad_s;
        let w_min = p.strike.paddle_speed_min_mps / r;
        // Leave 5 % of the pan's velocity limit for the follower's error.
        let w_max = 0.95 * v_max;
        if w_max.partial_cmp(&w_min) != Some(std::cmp::Ordering::Greater) {
            return Err(PlanError::BadInput(format!(
                "the pan's velocity limit {v_max} rad/s is below the slowest swing {w_min:.3} rad/s"
            )));
        }
        let v0 = p.launcher.speed_mean_mps;
        let pred = ball
            .predict(v0, p.strike.zone_height_m)
            .map_err(|e| PlanError::BadInput(format!("the launcher's mean speed: {e}")))?;
        // The radial offset at the zone: the sideways launch speed (one σ per
        // axis of a launch σ off vertical is σ/√2) carried for the flight time.
        let radial_sigma_m =
            v0 * (p.launcher.angle_sigma_rad / std::f64::consts::SQRT_2).sin() * pred.strike_time_s;
        let dv = ROBUST_SIGMAS * p.launcher.speed_sigma_mps;
        let fall = |v: f64| {
            ball.predict(v, p.strike.zone_height_m)
                .map(|x| x.strike_speed_mps)
                .unwrap_or(pred.strike_speed_mps)
        };
        let fall_speed_spread_mps = (fall((v0 - dv).max(0.1)), fall(v0 + dv));
        Ok(Self {
            ball,
            lift: Lift::from_profile(p),
            impact: ImpactModel::from_profile(p),
            paddle_radius_m: r,
            face_radius_m: p.paddle.face_radius_m,
            ball_radius_m: p.ball.diameter_m / 2.0,
            zone_height_m: p.strike.zone_height_m,
            floor_below_launch_m: p.launcher.height_above_floor_m,
            strike_angle_rad: p.strike.pan_strike_angle_rad,
            tilt_range_rad: (p.strike.tilt_min_rad, p.strike.tilt_max_rad),
            pan_speed_range_rad_s: (w_min, w_max),
            nominal_fall_speed_mps: pred.strike_speed_mps,
            radial_sigma_m,
            fall_speed_spread_mps,
            launch_offset_sigma_m: radial_sigma_m,
            line_of_sight: p.strike.camera_line_of_sight,
            face_use: p.strike.face_square_fraction,
            face_edge_sigmas: p.strike.face_edge_sigmas,
            unseen_sigma_m: radial_sigma_m,
            unseen_prior_sigma_m: radial_sigma_m,
        })
    }

    /// With a second camera the offset along the first camera's line of
    /// sight is measured: what the face-angle choice guards against is
    /// that reading's error, not the launcher's spread.
    pub fn with_radial_measured(self) -> Self {
        Self {
            radial_sigma_m: MEASURED_OFFSET_SIGMA_M,
            unseen_sigma_m: SECOND_READING_SIGMA_M,
            unseen_prior_sigma_m: SECOND_READING_SIGMA_M,
            ..self
        }
    }

    fn frame(&self) -> (Vector3<f64>, Vector3<f64>, Vector3<f64>) {
        let a = self.strike_angle_rad;
        let r_hat = Vector3::new(a.cos(), a.sin(), 0.0);
        let t_hat = Vector3::new(-a.sin(), a.cos(), 0.0);
        (r_hat * self.paddle_radius_m, r_hat, t_hat)
    }

    /// How far up or down the face a ball at `ball_xy` may be met square at
    /// the strike angle `th1_rad`, m: the room the face's edge leaves once
    /// the ball's offset along the arm (where on the face it lands across)
    /// and `face_edge_sigmas` of each offset's uncertainty are taken from
    /// it, at most `face_use` of the face's radius. A ball met further up
    /// or down turns the strike angle towards it (and its flight with it);
    /// one met square flies along the target line.
    pub fn square_reach_m(&self, ball_xy: &Vector3<f64>, th1_rad: f64, sin_tilt: f64) -> f64 {
        let cap = self.face_use * self.face_radius_m;
        if cap <= 0.0 {
            return 0.0;
        }
        let r1 = Vector3::new(th1_rad.cos(), th1_rad.sin(), 0.0);
        let across_m = ball_xy.dot(&r1) - self.paddle_radius_m;
        let (sigma_across_m, sigma_up_m) = match self.line_of_sight {
            LineOfSight::Radial => (self.unseen_sigma_m, SEEN_OFFSET_SIGMA_M / sin_tilt),
            LineOfSight::Swing => (SEEN_OFFSET_SIGMA_M, self.unseen_sigma_m / sin_tilt),
        };
        let k = self.face_edge_sigmas;
        let across_extent_m = across_m.abs() + k * sigma_across_m;
        let room_m = (self.face_radius_m.powi(2) - across_extent_m.powi(2))
            .max(0.0)
            .sqrt()
            - k * sigma_up_m;
        room_m.clamp(0.0, cap)
    }

    /// The model's outcome of one swing. The face meets the ball square
    /// at the strike angle plus `angle_offset_rad` (the face's direction
    /// there sets the flight's): the paddle arrives when the ball is at the
    /// height above the face centre where their surfaces touch,
    /// (ball − centre)·n = R, so a ball offset along the swing is met a
    /// little higher or lower on the face rather than at another angle.
    /// `None` when the face cannot meet the ball (its contact point would
    /// lie off the face) or the ball would not leave forwards.
    pub fn outcome(
        &self,
        at: &BallAtZone,
        tilt_rad: f64,
        pan_speed_rad_s: f64,
        angle_offset_rad: f64,
    ) -> Option<Outcome> {
        let (launch, r_hat, t_hat) = self.frame();
        let ball_xy = launch + r_hat * at.radial_offset_m + t_hat * at.swing_offset_m;
        let (s2, c2) = tilt_rad.sin_cos();
        if s2 <= 1e-6 {
            return None;
        }
        // (ball − centre)·n = R with the ball h above the zone:
        // (ball·t̂₁)·cos θ₂ + h·sin θ₂ = R; the contact then lies
        // u = (R·cos θ₂ − ball·t̂₁)/sin θ₂ up the face from its centre.
        let mut th1 = self.strike_angle_rad + angle_offset_rad;
        let along = |th: f64| ball_xy.dot(&Vector3::new(-th.sin(), th.cos(), 0.0));
        let u_of = |th: f64| (self.ball_radius_m * c2 - along(th)) / s2;
        let u_max = self.square_reach_m(&ball_xy, th1, s2);
        let u0 = u_of(th1);
        let met_square = u0.abs() <= u_max;
        if !met_square {
            // Too far along the swing to be met square: turn the strike
            // angle towards the ball until it is met within the face.
            // The room up the face is the one the edge leaves at the angle
            // the ball is met at: turned towards a ball far along the
            // swing, the arm meets it further out along its radius (the
            // ball lies off the paddle's circle), so less of the face is
            // left above and below; a few steps find the angle and room
            // that agree.
            let rho = ball_xy.xy().norm();
            let phi = ball_xy.y.atan2(ball_xy.x);
            let mut room_m = u_max;
            for _ in 0..TURNED_ROOM_STEPS {
                let q = (self.ball_radius_m * c2 - u0.signum() * room_m * s2) / rho;
                if q.abs() >= 1.0 {
                    return None;
                }
                th1 = phi - q.asin();
                let next_m = self.square_reach_m(&ball_xy, th1, s2).min(u_max);
                if (next_m - room_m).abs() < 1e-6 {
                    break;
                }
                room_m = next_m;
            }
        }
        let t1 = Vector3::new(-th1.sin(), th1.cos(), 0.0);
        let r1 = Vector3::new(th1.cos(), th1.sin(), 0.0);
        let n = t1 * c2 + Vector3::z() * s2;
        let h = (self.ball_radius_m - along(th1) * c2) / s2;
        let ball = ball_xy + Vector3::z() * h;
        let contact = ball - n * self.ball_radius_m;
        let centre = r1 * self.paddle_radius_m;
        // The face centre is at the zone height, z = 0 here.
        let rel = contact - centre;
        let face_offset_m = (rel - n * rel.dot(&n)).norm();
        if face_offset_m > self.face_radius_m {
            return None;
        }
        let v_paddle = Vector3::z().cross(&contact) * pan_speed_rad_s;
        let v_in = r_hat * at.radial_velocity_mps + t_hat * at.swing_velocity_mps
            - Vector3::z() * at.fall_speed_mps;
        let v_out = self.impact.outgoing_velocity(v_in, v_paddle, n)?;
        let hv = v_out.xy();
        let h_len = hv.norm();
        if h_len < 1e-9 {
            return None;
        }
        let speed = v_out.norm();
        let elev = v_out.z.atan2(h_len).to_degrees();
        let floor_z_m = -(self.zone_height_m + self.floor_below_launch_m);
        let land = if self.lift.lift_coefficient > 0.0 {
            // The spin the face's tangential impulse gives the ball, and
            // its Magnus lift on the way to the floor.
            let spin = struck_flight::spin_from_impulse(&n, &(v_out - v_in), self.ball_radius_m);
            let l = struck_flight::fly(
                &self.ball,
                &self.lift,
                ball,
                v_out,
                spin,
                floor_z_m,
                PLAN_STEP_S,
            )
            .ok()?;
            l.position_m.xy() - launch.xy()
        } else {
            let height = (h - floor_z_m).max(0.0);
            let f = flight_single_pass(&self.ball, speed, elev, height, PLAN_STEP_S).ok()?;
            ball.xy() + hv / h_len * f.range_m - launch.xy()
        };
        Some(Outcome {
            range_m: land.norm(),
            lateral_m: land.dot(&r_hat.xy()),
            speed_mps: speed,
            elevation_deg: elev,
            strike_angle_rad: th1,
            contact_radius_m: contact.xy().norm(),
            contact_height_m: h,
            face_offset_m,
            met_square,
        })
    }

    fn swing(
        &self,
        at: &BallAtZone,
        tilt_rad: f64,
        w: f64,
        angle_offset_rad: f64,
    ) -> Option<SwingPlan> {
        let o = self.outcome(at, tilt_rad, w, angle_offset_rad)?;
        Some(SwingPlan {
            tilt_rad,
            strike_angle_rad: o.strike_angle_rad,
            pan_speed_rad_s: w,
            paddle_speed_mps: w * o.contact_radius_m,
            contact_height_m: o.contact_height_m,
            face_offset_m: o.face_offset_m,
            predicted_range_m: o.range_m,
            predicted_lateral_m: o.lateral_m,
            launch_speed_mps: o.speed_mps,
            launch_elevation_deg: o.elevation_deg,
            met_square: o.met_square,
        })
    }

    /// The range this face angle reaches across the pan's speeds.
    pub fn range_span_m(&self, at: &BallAtZone, tilt_rad: f64) -> Option<(f64, f64)> {
        let (w0, w1) = self.pan_speed_range_rad_s;
        let a = self.outcome(at, tilt_rad, w0, 0.0)?.range_m;
        let b = self.outcome(at, tilt_rad, w1, 0.0)?.range_m;
        Some((a.min(b), a.max(b)))
    }

    /// The swing speed that sends the ball `target_m` with the face at
    /// `tilt_rad` (the range grows with the speed: regula falsi, Illinois).
    ///
    /// A ball met square up or down the face that no swing speed sends to
    /// the target is met at the face's centre instead, its strike angle
    /// turned towards it: off the target line, but struck.
    pub fn solve_speed(
        &self,
        at: &BallAtZone,
        tilt_rad: f64,
        target_m: f64,
        angle_offset_rad: f64,
    ) -> Result<SwingPlan, PlanError> {
        let squared = self.solve_speed_as_met(at, tilt_rad, target_m, angle_offset_rad);
        match squared {
            Err(PlanError::NoSpeed { .. }) if self.face_use > 0.0 => Planner {
                face_use: 0.0,
                ..*self
            }
            .solve_speed_as_met(at, tilt_rad, target_m, angle_offset_rad)
            .or(squared),
            other => other,
        }
    }

    fn solve_speed_as_met(
        &self,
        at: &BallAtZone,
        tilt_rad: f64,
        target_m: f64,
        angle_offset_rad: f64,
    ) -> Result<SwingPlan, PlanError> {
        if !(target_m.is_finite() && target_m > 0.0) {
            return Err(PlanError::BadInput(format!(
                "the target must be a positive distance, got {}",
                crate::inputs::Num(target_m)
            )));
        }
        if !(at.fall_speed_mps.is_finite() && at.fall_speed_mps > 0.0) {
            return Err(PlanError::BadInput(format!(
                "the ball's fall speed must be positive, got {}",
                crate::inputs::Num(at.fall_speed_mps)
            )));
        }
        let (mut w0, mut w1) = self.pan_speed_range_rad_s;
        let err = |w: f64| {
            self.outcome(at, tilt_rad, w, angle_offset_rad)
                .map(|o| o.range_m - target_m)
        };
        let no_speed = |lo: Option<f64>, hi: Option<f64>| PlanError::NoSpeed {
            target_m,
            tilt_rad,
            min_m: lo.map_or(f64::NAN, |e| e + target_m),
            max_m: hi.map_or(f64::NAN, |e| e + target_m),
        };
        let (Some(mut f0), Some(mut f1)) = (err(w0), err(w1)) else {
            return Err(no_speed(err(w0), err(w1)));
        };
        if f0 > 0.0 || f1 < 0.0 {
            return Err(no_speed(Some(f0), Some(f1)));
        }
        let mut side = 0;
        for _ in 0..40 {
            let w = if f1 != f0 {
                w1 - f1 * (w1 - w0) / (f1 - f0)
            } else {
                0.5 * (w0 + w1)
            };
            let Some(f) = err(w) else {
                return Err(no_speed(Some(f0), Some(f1)));
            };
            if f.abs() < 2e-4 || (w1 - w0).abs() < 1e-7 {
                return self
                    .swing(at, tilt_rad, w, angle_offset_rad)
                    .ok_or_else(|| no_speed(Some(f0), Some(f1)));
            }
            if f < 0.0 {
                w0 = w;
                f0 = f;
                if side == -1 {
                    f1 /= 2.0;
                }
                side = -1;
            } else {
                w1 = w;
                f1 = f;
                if side == 1 {
                    f0 /= 2.0;
                }
                side = 1;
            }
        }
        let w = 0.5 * (w0 + w1);
        self.swing(at, tilt_rad, w, angle_offset_rad)
            .ok_or_else(|| no_speed(Some(f0), Some(f1)))
    }

    fn tilt_grid(&self) -> impl Iterator<Item = f64> + '_ {
        let (lo, hi) = self.tilt_range_rad;
        (0..TILT_GRID).map(move |i| lo + (hi - lo) * i as f64 / (TILT_GRID - 1) as f64)
    }

    /// The distances this rig reaches with a vertical launch at the
    /// launcher's mean speed, over every allowed face angle and swing speed.
    pub fn reachable_m(&self) -> Option<(f64, f64)> {
        let at = BallAtZone::vertical(self.nominal_fall_speed_mps);
        let mut out: Option<(f64, f64)> = None;
        for tilt in self.tilt_grid() {
            if let Some((a, b)) = self.range_span_m(&at, tilt) {
                out = Some(match out {
                    None => (a, b),
                    Some((lo, hi)) => (lo.min(a), hi.max(b)),
                });
            }
        }
        out
    }

    /// Whether `target_m` is within this face angle's reach for every
    /// corner of the launch spread: slow and fast, offset either way along
    /// the swing and across it.
    fn reaches_across_spread(&self, tilt_rad: f64, target_m: f64) -> bool {
        // Met at the face's centre: a squared ball that cannot be sent
        // there is met so (`solve_speed`).
        let centred = Planner {
            face_use: 0.0,
            ..*self
        };
        let (slow, fast) = self.fall_speed_spread_mps;
        let o = ROBUST_SIGMAS * self.launch_offset_sigma_m;
        // Across the swing only as far as half the face's radius: beyond
        // the face no swing meets the ball at all (the geometric bound).
        let r = o.min(0.5 * self.face_radius_m);
        for fall_speed_mps in [slow, fast] {
            for swing_offset_m in [-o, o] {
                for radial_offset_m in [-r, r] {
                    let at = BallAtZone {
                        fall_speed_mps,
                        swing_offset_m,
                        radial_offset_m,
                        ..BallAtZone::vertical(fall_speed_mps)
                    };
                    match centred.range_span_m(&at, tilt_rad) {
                        Some((lo, hi)) if lo <= target_m && target_m <= hi => {}
                        _ => return false,
                    }
                }
            }
        }
        true
    }

    /// Choose the face angle for `target_m` before the launch: of the
    /// angles that reach it for launches off the mean (2 σ faster or slower,
    /// offset either way: robust) and with some headroom in swing speed,
    /// the one
    /// whose landing moves least with the
    /// radial offset the camera cannot see (it moves the contact point
    /// along the paddle's radius, and so the paddle's speed there). With a
    /// second camera the offset is measured and the choice is the same rule
    /// with what remains unmeasured.
    pub fn choose_tilt(&self, target_m: f64) -> Result<TiltChoice, PlanError> {
        // The face angle is chosen for balls met at the face's centre: its
        // reach across the launch spread is the face's whole radius, and a
        // ball met square up or down the face is a choice made per ball.
        Planner {
            face_use: 0.0,
            ..*self
        }
        .choose_tilt_met_at_centre(target_m)
    }

    fn choose_tilt_met_at_centre(&self, target_m: f64) -> Result<TiltChoice, PlanError> {
        let at = BallAtZone::vertical(self.nominal_fall_speed_mps);
        let mut candidates: Vec<TiltChoice> = Vec::with_capacity(TILT_GRID);
        let d = 0.005;
        for tilt in self.tilt_grid() {
            let Ok(plan) = self.solve_speed(&at, tilt, target_m, 0.0) else {
                continue;
            };
            let w = plan.pan_speed_rad_s;
            let plus = BallAtZone {
                radial_offset_m: d,
                ..at
            };
            let minus = BallAtZone {
                radial_offset_m: -d,
                ..at
            };
            let (Some(p), Some(m)) = (
                self.outcome(&plus, tilt, w, 0.0),
                self.outcome(&minus, tilt, w, 0.0),
            ) else {
                continue;
            };
            let slope = (p.range_m - m.range_m) / (2.0 * d);
            let sigma = (slope * self.radial_sigma_m).abs();
            // Headroom: how far the nominal swing speed is from either end
            // of the pan's range (a fraction of it), so a faster or slower
            // launch, or the learned correction, can still be met.
            let (w0, w1) = self.pan_speed_range_rad_s;
            let headroom = ((w - w0).min(w1 - w) / (w1 - w0)).max(0.0);
            // Whether it reaches across the launch spread is asked below,
            // of the few angles it can decide between (16 flights each).
            let c = TiltChoice {
                robust: false,
                tilt_rad: tilt,
                nominal: plan,
                range_per_radial_m: slope,
                range_sigma_from_radial_m: sigma,
                headroom,
            };
            candidates.push(c);
        }
        // Of the angles with headroom, those whose spread from the unseen
        // offset is near the least are about as accurate; among them a
        // robust one is preferred, then the least spread. Without any
        // angle with headroom, the one with the most.
        let with_headroom = |c: &&TiltChoice| c.headroom >= MIN_HEADROOM;
        let least = candidates
            .iter()
            .filter(with_headroom)
            .map(|c| c.range_sigma_from_radial_m)
            .min_by(f64::total_cmp);
        let best = match least {
            Some(s) => {
                let near = |c: &&TiltChoice| {
                    c.range_sigma_from_radial_m <= s * (1.0 + NEAR_SIGMA_REL) + NEAR_SIGMA_ABS_M
                };
                let mut near: Vec<TiltChoice> = candidates
                    .iter()
                    .filter(with_headroom)
                    .filter(near)
                    .copied()
                    .collect();
                for c in &mut near {
                    c.robust = self.reaches_across_spread(c.tilt_rad, target_m);
                }
                near.into_iter().min_by(|a, b| {
                    b.robust.cmp(&a.robust).then(
                        a.range_sigma_from_radial_m
                            .total_cmp(&b.range_sigma_from_radial_m),
                    )
                })
            }
            None => candidates
                .iter()
                .max_by(|a, b| a.headroom.total_cmp(&b.headroom))
                .copied()
                .map(|c| TiltChoice {
                    robust: self.reaches_across_spread(c.tilt_rad, target_m),
                    ..c
                }),
        };
        best.ok_or_else(|| {
            let (min_m, max_m) = self.reachable_m().unwrap_or((f64::NAN, f64::NAN));
            PlanError::Unreachable {
                target_m,
                min_m,
                max_m,
            }
        })
    }

    /// The fraction of launches whose ball passes within the face's reach
    /// at all: the face can be swung to any offset along the swing, but its
    /// radius is fixed, so the ball's radial offset at the zone must be
    /// within the face's radius. From the launcher's angle spread (a
    /// Gaussian radial offset of σ = `radial_sigma_m`).
    pub fn geometric_bound(&self) -> f64 {
        if self.radial_sigma_m <= 0.0 {
            return 1.0;
        }
        erf(self.face_radius_m / (self.radial_sigma_m * std::f64::consts::SQRT_2))
    }
}

/// The error function (Abramowitz and Stegun 7.1.26, |error| < 1.5e-7).
pub fn erf(x: f64) -> f64 {
    let s = x.signum();
    let x = x.abs();
    let t = 1.0 / (1.0 + 0.327_591_1 * x);
    let y = 1.0
        - (((((1.061_405_429 * t - 1.453_152_027) * t) + 1.421_413_741) * t - 0.284_496_736) * t
            + 0.254_829_592)
            * t
            * (-x * x).exp();
    s * y
}

#[cfg(test)]
mod tests {
    use super::*;

    fn planner() -> Planner {
        let p = crate::profile::parse(crate::profile::EMBEDDED_DEFAULT, "t")
            .unwrap()
            .profile;
        Planner::from_profile(&p).unwrap()
    }

    #[test]
    fn with_a_second_camera_the_face_angle_reaches_across_the_launch_spread() {
        // With the offset measured, many face angles are about as
        // accurate; the one chosen must still reach the target for a
        // launch 2 σ off the mean (the slowest-swing angles do not: a fast
        // ball then needs a swing slower than the pan's slowest).
        let p = planner().with_radial_measured();
        for target_m in [1.0, 1.08, 1.5, 2.0] {
            let c = p.choose_tilt(target_m).unwrap();
            assert!(c.robust, "{target_m} m: {c:?}");
            assert!(p.reaches_across_spread(c.tilt_rad, target_m));
            // The slowest-swing angle that reaches the nominal ball is not robust.
            let at = BallAtZone::vertical(p.nominal_fall_speed_mps);
            let slowest = p
                .tilt_grid()
                .filter(|&t| p.solve_speed(&at, t, target_m, 0.0).is_ok())
                .min_by(|&a, &b| {
                    let w = |t| {
                        p.solve_speed(&at, t, target_m, 0.0)
                            .unwrap()
                            .pan_speed_rad_s
                    };
                    w(a).total_cmp(&w(b))
                })
                .unwrap();
            assert!(
                !p.reaches_across_spread(slowest, target_m),
                "{target_m} m at {slowest}"
            );
        }
        // One camera: the unseen offset's spread decides (unchanged rule).
        let one = planner();
        let c = one.choose_tilt(2.0).unwrap();
        assert!(c.headroom >= MIN_HEADROOM, "{c:?}");
    }

    /// The struck ball's spin (the impact's tangential impulse) and its
    /// Magnus lift are in the plan: at the profile's face angle the face
    /// gives the ball topspin, whose lift shortens the flight, so the
    /// swing is faster than a plan without lift; and without lift the
    /// plan is the 2-D drag flight's.
    #[test]
    fn the_plan_flies_the_struck_ball_with_its_spin_and_lift() {
        // The ball's offsets known: met square at the strike angle.
        let pl = Planner {
            unseen_sigma_m: 0.0,
            ..planner()
        };
        assert!(pl.lift.lift_coefficient > 0.0);
        let at = BallAtZone::vertical(pl.nominal_fall_speed_mps);
        let tilt = pl.choose_tilt(2.0).unwrap().tilt_rad;
        let with = pl.solve_speed(&at, tilt, 2.0, 0.0).unwrap();
        let none = Planner {
            lift: Lift::none(),
            ..pl
        };
        let without = none.solve_speed(&at, tilt, 2.0, 0.0).unwrap();
        assert!((with.predicted_range_m - 2.0).abs() < 1e-3, "{with:?}");
        assert!(
            with.pan_speed_rad_s > without.pan_speed_rad_s * 1.02,
            "{with:?} {without:?}"
        );
        // The same swing without lift flies further: by the lift's share.
        let o = none.outcome(&at, tilt, with.pan_speed_rad_s, 0.0).unwrap();
        assert!(o.range_m > 2.03 && o.range_m < 2.5, "{o:?}");
        // Re-flown by hand from the face: the impact's spin, then the flight.
        let (launch, _, _) = pl.frame();
        let (s2, c2) = tilt.sin_cos();
        let n = Vector3::new(0.0, c2, s2);
        let h = pl.ball_radius_m / s2;
        let ball = launch + Vector3::z() * h;
        let contact = ball - n * pl.ball_radius_m;
        let v_paddle = Vector3::z().cross(&contact) * with.pan_speed_rad_s;
        let v_in = -Vector3::z() * at.fall_speed_mps;
        let v_out = pl.impact.outgoing_velocity(v_in, v_paddle, n).unwrap();
        let spin = struck_flight::spin_from_impulse(&n, &(v_out - v_in), pl.ball_radius_m);
        assert!(spin.cross(&v_out).z < 0.0, "topspin: {spin}");
        let floor = -(pl.zone_height_m + pl.floor_below_launch_m);
        let l = struck_flight::fly(&pl.ball, &pl.lift, ball, v_out, spin, floor, 1e-4).unwrap();
        let d = (l.position_m.xy() - launch.xy()).norm();
        assert!((d - with.predicted_range_m).abs() < 2e-3, "{d} {with:?}");
    }

    #[test]
    fn solved_speed_lands_on_the_target() {
        let pl = planner();
        let at = BallAtZone::vertical(pl.nominal_fall_speed_mps);
        let c = pl.choose_tilt(2.0).unwrap();
        assert!(c.headroom >= MIN_HEADROOM, "{c:?}");
        let s = pl.solve_speed(&at, c.tilt_rad, 2.0, 0.0).unwrap();
        assert!((s.predicted_range_m - 2.0).abs() < 1e-3, "{s:?}");
        // Met at the face's centre, a little before the ball's surface
        // reaches the strike angle: the flight turns off the target line by
        // that angle.
        assert!(s.face_offset_m < 1e-3, "{s:?}");
        assert!(
            s.strike_angle_rad < 0.0 && s.strike_angle_rad > -0.15,
            "{s:?}"
        );
        let (w0, w1) = pl.pan_speed_range_rad_s;
        assert!(s.pan_speed_rad_s > w0 && s.pan_speed_rad_s < w1);
    }

    #[test]
    fn met_square_at_the_strike_angle_the_flight_stays_on_the_target_line() {
        let mut pl = planner();
        pl.face_use = 0.6;
        pl.face_edge_sigmas = 0.0;
        let at = BallAtZone::vertical(pl.nominal_fall_speed_mps);
        let c = pl.choose_tilt(2.0).unwrap();
        let s = pl.solve_speed(&at, c.tilt_rad, 2.0, 0.0).unwrap();
        assert_eq!(s.strike_angle_rad, 0.0);
        // The contact point sits R·cos θ₂ behind the strike angle's radius,
        // so the swing gives the ball a few millimetres of sideways drift.
        assert!(s.predicted_lateral_m.abs() < 0.01, "{s:?}");
        // A ball 3 cm ahead along the swing: still square, met lower on
        // the face, still sent to the target.
        let ahead = BallAtZone {
            swing_offset_m: 0.03,
            ..at
        };
        let t = pl.solve_speed(&ahead, c.tilt_rad, 2.0, 0.0).unwrap();
        assert_eq!(t.strike_angle_rad, 0.0);
        assert!(t.contact_height_m < s.contact_height_m - 0.01, "{t:?}");
        assert!((t.predicted_range_m - 2.0).abs() < 1e-3);
        assert!(t.predicted_lateral_m.abs() < 0.05, "{t:?}");
    }

    #[test]
    fn the_face_is_used_square_as_far_as_the_offsets_uncertainty_leaves() {
        let mut pl = planner();
        pl.face_use = 0.9;
        pl.face_edge_sigmas = 2.0;
        let s2 = 1.04f64.sin();
        let on_arm = |across_m: f64| Vector3::new(pl.paddle_radius_m + across_m, 0.0, 0.0);
        // A ball on the arm's line, its unseen offset known to 2 mm: nearly
        // the cap; known to 3 cm, the 6 cm kept from the edge leaves 4.5 cm.
        pl.unseen_sigma_m = 0.002;
        let sure = pl.square_reach_m(&on_arm(0.0), 0.0, s2);
        assert!((sure - 0.9 * pl.face_radius_m).abs() < 1e-12, "{sure}");
        pl.unseen_sigma_m = 0.03;
        let unsure = pl.square_reach_m(&on_arm(0.0), 0.0, s2);
        let want = (0.075f64.powi(2) - 0.06f64.powi(2)).sqrt() - 2.0 * 0.002 / s2;
        assert!((unsure - want).abs() < 1e-9, "{unsure} vs {want}");
        // A ball seen 2 cm out along the arm leaves less; one whose
        // uncertainty reaches past the edge, none: it is met at its centre.
        assert!(pl.square_reach_m(&on_arm(0.02), 0.0, s2) < unsure);
        pl.unseen_sigma_m = 0.04;
        assert_eq!(pl.square_reach_m(&on_arm(0.0), 0.0, s2), 0.0);
        // More σ kept from the edge, less face used: the trade against
        // balls lost at the edge.
        pl.unseen_sigma_m = 0.02;
        pl.face_edge_sigmas = 1.0;
        let bold = pl.square_reach_m(&on_arm(0.0), 0.0, s2);
        pl.face_edge_sigmas = 3.0;
        assert!(pl.square_reach_m(&on_arm(0.0), 0.0, s2) < bold);
        // Squared, the ball 3 cm ahead flies on the target line; met at its
        // centre (no face used square), it flies off it.
        let at = BallAtZone {
            swing_offset_m: 0.03,
            ..BallAtZone::vertical(pl.nominal_fall_speed_mps)
        };
        pl.unseen_sigma_m = 0.01;
        let c = pl.choose_tilt(2.0).unwrap();
        let squared = pl.solve_speed(&at, c.tilt_rad, 2.0, 0.0).unwrap();
        pl.face_use = 0.0;
        let turned = pl.solve_speed(&at, c.tilt_rad, 2.0, 0.0).unwrap();
        assert!(squared.predicted_lateral_m.abs() < 0.05, "{squared:?}");
        assert!(turned.predicted_lateral_m.abs() > 0.15, "{turned:?}");
    }

    #[test]
    fn unreachable_targets_are_refused_with_the_range() {
        let pl = planner();
        let (lo, hi) = pl.reachable_m().unwrap();
        assert!(lo < 2.0 && hi > 2.0, "{lo} {hi}");
        match pl.choose_tilt(hi + 1.0) {
            Err(PlanError::Unreachable { min_m, max_m, .. }) => {
                assert!((min_m - lo).abs() < 1e-9 && (max_m - hi).abs() < 1e-9)
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn a_swing_offset_turns_the_strike_angle_not_the_range() {
        let pl = planner();
        let c = pl.choose_tilt(2.0).unwrap();
        let at = BallAtZone {
            swing_offset_m: 0.03,
            ..BallAtZone::vertical(pl.nominal_fall_speed_mps)
        };
        let s = pl.solve_speed(&at, c.tilt_rad, 2.0, 0.0).unwrap();
        // Met at the face's centre where the ball is: 3 cm along a 0.2 m
        // radius turns the strike angle by about 0.15 rad, and the range
        // is still the target's.
        let turn = s.strike_angle_rad - c.nominal.strike_angle_rad;
        assert!((turn - 0.15).abs() < 0.02, "{s:?}");
        assert!(s.face_offset_m < 0.01, "{s:?}");
        assert!((s.predicted_range_m - 2.0).abs() < 1e-3);
    }

    #[test]
    fn erf_matches_known_values() {
        assert!((erf(1.0) - 0.842_700_79).abs() < 2e-7);
        assert!((erf(-0.5) + 0.520_499_88).abs() < 2e-7);
        assert!(erf(0.0).abs() < 1e-8);
    }
}
