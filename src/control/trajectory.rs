//! Trajectory generation (report eq. E8): from rest to a position and velocity
//! at a given time, with continuous acceleration, within velocity and
//! acceleration limits, then a braking segment back to rest. Plans are made
//! on the host (allocation allowed); a plan is a small `Copy` value the servo
//! loop samples every period without allocating.

use serde::Serialize;
use thiserror::Error;

pub use rigloop::trajectory::{Quintic, Trajectory, TrajectoryPoint, MAX_SEGMENTS};

/// Velocity and acceleration limits for planning.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Limits {
    pub velocity_max_rad_s: f64,
    pub accel_max_rad_s2: f64,
}

#[derive(Debug, Error, Clone, PartialEq, Serialize)]
pub enum TrajectoryError {
    #[error("{reason}")]
    Infeasible {
        reason: String,
        /// The arrival time nearest the one asked for that would be feasible, if any.
        nearest_feasible_arrive_s: Option<f64>,
    },
    #[error("{0}")]
    BadInput(String),
}

/// Why one candidate move breaks the limits.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
enum LimitBreach {
    #[error("the move's velocity or acceleration overflows")]
    Overflow,
    #[error("peak velocity {peak_rad_s:.3} rad/s exceeds the limit {limit_rad_s:.3} rad/s")]
    Velocity { peak_rad_s: f64, limit_rad_s: f64 },
    #[error(
        "peak acceleration {peak_rad_s2:.3} rad/s^2 exceeds the limit {limit_rad_s2:.3} rad/s^2"
    )]
    Acceleration { peak_rad_s2: f64, limit_rad_s2: f64 },
}

/// The shortest arrival time planned for, s (one servo period at 1 kHz).
pub const MIN_ARRIVE_S: f64 = 1e-3;
/// The longest arrival time planned for, s.
pub const MAX_ARRIVE_S: f64 = 600.0;

/// A planned strike move with its figures.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StrikePlan {
    pub trajectory: Trajectory,
    pub peak_velocity_rad_s: f64,
    pub peak_accel_rad_s2: f64,
    /// When the braking segment ends (the axis is at rest again).
    pub rest_s: f64,
    pub rest_position_rad: f64,
}

impl StrikePlan {
    /// The same swing with the way back to `home_rad` after it: a
    /// minimum-jerk segment from where the swing stops, within half the
    /// limits (with a fifth to spare). The loop then runs the whole
    /// motion to its end on its own: a host that stalls after committing a
    /// swing still finds the paddle back at rest. Unchanged when the
    /// trajectory has no segment left.
    pub fn returning_to(mut self, home_rad: f64, lim: &Limits) -> Self {
        let Trajectory::Piecewise { segments, count } = &mut self.trajectory else {
            return self;
        };
        // A last segment of no length only holds its point (as the end of
        // any trajectory is held): the way back takes its place.
        if *count > 1 && segments[*count - 1].duration_s == 0.0 {
            *count -= 1;
        }
        if *count >= MAX_SEGMENTS || !home_rad.is_finite() {
            return self;
        }
        let d = (home_rad - self.rest_position_rad).abs();
        // A quintic rest-to-rest move peaks at 1.875·d/T in velocity and
        // 5.774·d/T² in acceleration.
        // At half the limits: the paddle has just met the ball, and the
        // way home is no race (a loop lagging a hard return trips on its
        // following error).
        let t = (1.875 * d / (0.5 * lim.velocity_max_rad_s))
            .max((5.774 * d / (0.5 * lim.accel_max_rad_s2)).sqrt())
            .max(0.05)
            * 1.2;
        segments[*count] = Quintic::join(
            self.rest_s,
            t,
            [self.rest_position_rad, 0.0, 0.0],
            [home_rad, 0.0, 0.0],
        );
        *count += 1;
        self.rest_s += t;
        self.rest_position_rad = home_rad;
        self
    }
}

fn peaks(segs: &[Quintic]) -> (f64, f64) {
    let mut vmax: f64 = 0.0;
    let mut amax: f64 = 0.0;
    for s in segs {
        let n = 2000;
        for i in 0..=n {
            let t = s.t0_s + s.duration_s * i as f64 / n as f64;
            let p = s.eval(t);
            if !(p.velocity_rad_s.is_finite() && p.accel_rad_s2.is_finite()) {
                return (f64::INFINITY, f64::INFINITY);
            }
            vmax = vmax.max(p.velocity_rad_s.abs());
            amax = amax.max(p.accel_rad_s2.abs());
        }
    }
    (vmax, amax)
}

fn strike_segments(
    start_rad: f64,
    to_rad: f64,
    arrive_s: f64,
    v_rad_s: f64,
    lim: &Limits,
) -> [Quintic; 2] {
    let strike = Quintic::join(0.0, arrive_s, [start_rad, 0.0, 0.0], [to_rad, v_rad_s, 0.0]);
    // Braking: the velocity falls along a quintic smoothstep, peak deceleration
    // 1.875·|v|/T, so T = 1.875·|v|/a_max; it covers v·T/2.
    let tb = (1.875 * v_rad_s.abs() / lim.accel_max_rad_s2).max(1e-3);
    let brake = Quintic::join(
        arrive_s,
        tb,
        [to_rad, v_rad_s, 0.0],
        [to_rad + v_rad_s * tb / 2.0, 0.0, 0.0],
    );
    [strike, brake]
}

fn check(
    start_rad: f64,
    to_rad: f64,
    arrive_s: f64,
    v_rad_s: f64,
    lim: &Limits,
) -> Result<StrikePlan, LimitBreach> {
    let segs = strike_segments(start_rad, to_rad, arrive_s, v_rad_s, lim);
    let (pv, pa) = peaks(&segs);
    // NaN compares false with every limit: an overflowed plan is refused
    // explicitly rather than passing the checks below.
    if !(pv.is_finite() && pa.is_finite()) {
        return Err(LimitBreach::Overflow);
    }
    if pv > lim.velocity_max_rad_s * (1.0 + 1e-9) {
        return Err(LimitBreach::Velocity {
            peak_rad_s: pv,
            limit_rad_s: lim.velocity_max_rad_s,
        });
    }
    if pa > lim.accel_max_rad_s2 * (1.0 + 1e-9) {
        return Err(LimitBreach::Acceleration {
            peak_rad_s2: pa,
            limit_rad_s2: lim.accel_max_rad_s2,
        });
    }
    let rest_s = segs[1].t0_s + segs[1].duration_s;
    let rest_position_rad = segs[1].eval(rest_s).position_rad;
    let mut all = [Quintic::default(); MAX_SEGMENTS];
    all[0] = segs[0];
    all[1] = segs[1];
    all[2] = Quintic {
        t0_s: rest_s,
        duration_s: 0.0,
        c: [rest_position_rad, 0.0, 0.0, 0.0, 0.0, 0.0],
    };
    Ok(StrikePlan {
        trajectory: Trajectory::Piecewise {
            segments: all,
            count: 3,
        },
        peak_velocity_rad_s: pv,
        peak_accel_rad_s2: pa,
        rest_s,
        rest_position_rad,
    })
}

/// Plan E8: from rest at `start_rad` to `to_rad` moving at `velocity_rad_s`
/// exactly `arrive_s` seconds later, acceleration zero there, then brake to rest.
pub fn plan_strike(
    start_rad: f64,
    to_rad: f64,
    arrive_s: f64,
    velocity_rad_s: f64,
    lim: &Limits,
) -> Result<StrikePlan, TrajectoryError> {
    for (name, v) in [
        ("start", start_rad),
        ("to", to_rad),
        ("arrive", arrive_s),
        ("velocity", velocity_rad_s),
    ] {
        if !v.is_finite() {
            return Err(TrajectoryError::BadInput(format!("{name} must be finite")));
        }
    }
    if !(lim.velocity_max_rad_s > 0.0 && lim.accel_max_rad_s2 > 0.0) {
        return Err(TrajectoryError::BadInput("limits must be positive".into()));
    }
    if !(MIN_ARRIVE_S..=MAX_ARRIVE_S).contains(&arrive_s) {
        return Err(TrajectoryError::BadInput(format!(
            "arrival time must be within [{MIN_ARRIVE_S}, {MAX_ARRIVE_S}] s (at least one servo period), got {}",
            crate::inputs::Num(arrive_s)
        )));
    }
    if velocity_rad_s.abs() > lim.velocity_max_rad_s {
        return Err(TrajectoryError::Infeasible {
            reason: format!(
                "the strike velocity {:.3} rad/s is above the limit {:.3} rad/s",
                velocity_rad_s.abs(),
                lim.velocity_max_rad_s
            ),
            nearest_feasible_arrive_s: None,
        });
    }
    match check(start_rad, to_rad, arrive_s, velocity_rad_s, lim) {
        Ok(p) => Ok(p),
        Err(reason) => {
            // Scan arrival times for the nearest feasible one.
            let mut best: Option<f64> = None;
            let mut t = 0.01;
            while t <= 20.0 {
                if check(start_rad, to_rad, t, velocity_rad_s, lim).is_ok()
                    && best.is_none_or(|b| (t - arrive_s).abs() < (b - arrive_s).abs())
                {
                    best = Some(t);
                }
                t += if t < 1.0 { 0.005 } else { 0.02 };
            }
            let reason = match best {
                Some(b) => format!("{reason}; nearest feasible arrival {b:.3} s"),
                None => format!("{reason}; no arrival time up to 20 s is feasible"),
            };
            Err(TrajectoryError::Infeasible {
                reason,
                nearest_feasible_arrive_s: best,
            })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const LIM: Limits = Limits {
        velocity_max_rad_s: 7.877,
        accel_max_rad_s2: 60.0,
    };

    #[test]
    fn strike_meets_its_boundary_conditions() {
        let p = plan_strike(0.0, 1.5, 0.6, 5.0, &LIM).unwrap();
        let a = p.trajectory.sample(0.0);
        assert!(
            a.position_rad.abs() < 1e-12
                && a.velocity_rad_s.abs() < 1e-12
                && a.accel_rad_s2.abs() < 1e-12
        );
        let b = p.trajectory.sample(0.6);
        assert!((b.position_rad - 1.5).abs() < 1e-9, "{b:?}");
        assert!((b.velocity_rad_s - 5.0).abs() < 1e-9);
        // acceleration continuous through the junction
        let l = p.trajectory.sample(0.6 - 1e-7);
        let r = p.trajectory.sample(0.6 + 1e-7);
        assert!((l.accel_rad_s2 - r.accel_rad_s2).abs() < 1e-3);
        let end = p.trajectory.sample(p.rest_s + 1.0);
        assert!(end.velocity_rad_s.abs() < 1e-9);
        assert!(p.peak_velocity_rad_s <= LIM.velocity_max_rad_s);
    }

    #[test]
    fn a_swing_returning_home_ends_at_rest_there_within_the_limits() {
        let p = plan_strike(-1.0, 0.0, 0.6, 5.0, &LIM).unwrap();
        let stop = p.rest_position_rad;
        let r = p.returning_to(-1.0, &LIM);
        // The swing itself is unchanged.
        for t in [0.0, 0.3, 0.6, p.rest_s - 1e-6] {
            assert_eq!(r.trajectory.sample(t), p.trajectory.sample(t));
        }
        assert!(r.rest_s > p.rest_s);
        let end = r.trajectory.sample(r.rest_s + 0.5);
        assert!((end.position_rad + 1.0).abs() < 1e-9 && end.velocity_rad_s.abs() < 1e-9);
        let mut t = p.rest_s;
        while t < r.rest_s {
            let s = r.trajectory.sample(t);
            assert!(s.velocity_rad_s.abs() <= LIM.velocity_max_rad_s);
            assert!(
                s.accel_rad_s2.abs() <= LIM.accel_max_rad_s2 + 1e-9,
                "{s:?} from {stop}"
            );
            t += 1e-3;
        }
    }

    #[test]
    fn too_fast_is_refused_with_nearest_time() {
        let e = plan_strike(0.0, 3.0, 0.2, 5.0, &LIM).unwrap_err();
        match e {
            TrajectoryError::Infeasible {
                nearest_feasible_arrive_s,
                reason,
            } => {
                let t = nearest_feasible_arrive_s.expect("some time works");
                assert!(t > 0.2, "{reason}");
                assert!(plan_strike(0.0, 3.0, t, 5.0, &LIM).is_ok());
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn sine_starts_at_rest() {
        let s = Trajectory::Sine {
            center_rad: 0.0,
            amplitude_rad: 0.5,
            freq_hz: 1.0,
            ramp_s: 0.5,
            duration_s: 5.0,
        };
        let p = s.sample(0.0);
        assert_eq!(p.velocity_rad_s, 0.0);
        // derivative consistency
        let h = 1e-6;
        let t = 0.3;
        let num = (s.sample(t + h).position_rad - s.sample(t - h).position_rad) / (2.0 * h);
        assert!((num - s.sample(t).velocity_rad_s).abs() < 1e-6);
    }
}
