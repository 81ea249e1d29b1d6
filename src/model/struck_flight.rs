//! The struck ball's flight in three dimensions: gravity, quadratic drag and
//! Magnus lift from the spin the paddle gives it. The planner's model, with
//! the profile's constants: a constant lift coefficient (`ball.lift_coefficient`)
//! and an exponential spin decay (`ball.spin_decay_per_s`). The spin comes
//! from the impact model's tangential impulse ([`spin_from_impulse`]).
//!
//! Frame: any with z up; the flight ends where the ball's centre comes down
//! to `floor_z_m`.

use super::ball::{BallError, BallModel};
use nalgebra::Vector3;

/// The model's Magnus lift: the acceleration is
/// `magnus_per_m · C_L · |v|² · (ω̂ × v̂)`, with `magnus_per_m = ρA/(2m)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lift {
    /// ρA/(2m), 1/m.
    pub magnus_per_m: f64,
    /// C_L, held constant whatever the spin rate (0: no lift).
    pub lift_coefficient: f64,
    /// dω/dt = −rate·ω, 1/s.
    pub spin_decay_per_s: f64,
}

impl Lift {
    pub fn from_profile(p: &crate::profile::Profile) -> Self {
        let r = p.ball.diameter_m / 2.0;
        let area_m2 = std::f64::consts::PI * r * r;
        Self {
            magnus_per_m: p.ball.air_density_kg_m3 * area_m2 / (2.0 * p.ball.mass_kg),
            lift_coefficient: p.ball.lift_coefficient,
            spin_decay_per_s: p.ball.spin_decay_per_s,
        }
    }

    /// No lift at all (the 2-D drag flight's ball).
    pub fn none() -> Self {
        Self {
            magnus_per_m: 0.0,
            lift_coefficient: 0.0,
            spin_decay_per_s: 0.0,
        }
    }
}

/// The spin a ball of radius `radius_m` gains when the face (unit normal
/// `normal`, pointing towards the ball) changes its velocity by `dv_mps`:
/// the tangential part of the impulse acts at the contact point, −R·n̂ from
/// the centre, on a thin shell (I = ⅔·m·R²): Δω = −(3 / 2R)·n̂ × Δv_t.
pub fn spin_from_impulse(
    normal: &Vector3<f64>,
    dv_mps: &Vector3<f64>,
    radius_m: f64,
) -> Vector3<f64> {
    let dv_t = dv_mps - normal * dv_mps.dot(normal);
    -normal.cross(&dv_t) * (1.5 / radius_m)
}

/// Where a struck ball lands.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Landing {
    /// The ball's centre where it comes down to the floor.
    pub position_m: Vector3<f64>,
    pub flight_time_s: f64,
}

/// Fly a ball from `position_m` at `velocity_mps` with `spin_rad_s` until
/// its centre comes down to `floor_z_m` (RK4 at `step_s`, the landing
/// found inside the last step by bisection on its length).
pub fn fly(
    ball: &BallModel,
    lift: &Lift,
    position_m: Vector3<f64>,
    velocity_mps: Vector3<f64>,
    spin_rad_s: Vector3<f64>,
    floor_z_m: f64,
    step_s: f64,
) -> Result<Landing, BallError> {
    let finite = position_m
        .iter()
        .chain(velocity_mps.iter())
        .chain(spin_rad_s.iter())
        .all(|x| x.is_finite());
    if !(finite && floor_z_m.is_finite() && step_s > 0.0 && step_s.is_finite()) {
        return Err(BallError::NotFinite {
            what: "struck flight",
        });
    }
    const MAX_TIME_S: f64 = 60.0;
    let mut s = State {
        p: position_m,
        v: velocity_mps,
        w: spin_rad_s,
    };
    if s.p.z <= floor_z_m {
        return Ok(Landing {
            position_m: s.p,
            flight_time_s: 0.0,
        });
    }
    let mut t = 0.0;
    let steps = (MAX_TIME_S / step_s).ceil() as usize;
    for _ in 0..steps {
        let n = s.step(ball, lift, step_s);
        if n.p.z <= floor_z_m {
            let (mut lo, mut hi) = (0.0, step_s);
            for _ in 0..50 {
                let mid = 0.5 * (lo + hi);
                if s.step(ball, lift, mid).p.z > floor_z_m {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            let h = 0.5 * (lo + hi);
            return Ok(Landing {
                position_m: s.step(ball, lift, h).p,
                flight_time_s: t + h,
            });
        }
        if !n.p.z.is_finite() {
            return Err(BallError::NotFinite {
                what: "struck flight",
            });
        }
        s = n;
        t += step_s;
    }
    Err(BallError::NoLanding {
        max_time_s: MAX_TIME_S,
    })
}

#[derive(Debug, Clone, Copy)]
struct State {
    p: Vector3<f64>,
    v: Vector3<f64>,
    w: Vector3<f64>,
}

impl State {
    fn accel(ball: &BallModel, lift: &Lift, v: &Vector3<f64>, w: &Vector3<f64>) -> Vector3<f64> {
        let speed = v.norm();
        let mut a = Vector3::new(0.0, 0.0, -ball.gravity_mps2) - v * (ball.k_per_m * speed);
        if lift.lift_coefficient != 0.0 && speed > 1e-9 {
            if let Some(dir) = w.cross(v).try_normalize(1e-12) {
                a += dir * (lift.magnus_per_m * lift.lift_coefficient * speed * speed);
            }
        }
        a
    }

    /// One RK4 step of `h` (the spin held over the step, then decayed).
    fn step(&self, ball: &BallModel, lift: &Lift, h: f64) -> Self {
        let (p0, v0, w) = (self.p, self.v, self.w);
        let k1v = Self::accel(ball, lift, &v0, &w);
        let k2v = Self::accel(ball, lift, &(v0 + k1v * (h / 2.0)), &w);
        let k3v = Self::accel(ball, lift, &(v0 + k2v * (h / 2.0)), &w);
        let k4v = Self::accel(ball, lift, &(v0 + k3v * h), &w);
        let k2p = v0 + k1v * (h / 2.0);
        let k3p = v0 + k2v * (h / 2.0);
        let k4p = v0 + k3v * h;
        Self {
            p: p0 + (v0 + k2p * 2.0 + k3p * 2.0 + k4p) * (h / 6.0),
            v: v0 + (k1v + k2v * 2.0 + k3v * 2.0 + k4v) * (h / 6.0),
            w: w * (-lift.spin_decay_per_s * h).exp(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::ball::flight_single_pass;

    fn ball() -> BallModel {
        BallModel::new(0.0027, 0.040, 0.45, 1.2, 9.807)
    }

    fn lift(cl: f64) -> Lift {
        let area = std::f64::consts::PI * 0.02 * 0.02;
        Lift {
            magnus_per_m: 1.2 * area / (2.0 * 0.0027),
            lift_coefficient: cl,
            spin_decay_per_s: 0.5,
        }
    }

    #[test]
    fn without_lift_it_is_the_two_dimensional_drag_flight() {
        let (speed, elev_deg, h) = (5.0_f64, 35.0_f64, 0.8);
        let e = elev_deg.to_radians();
        let l = fly(
            &ball(),
            &lift(0.0),
            Vector3::new(0.0, 0.0, h),
            Vector3::new(speed * e.cos(), 0.0, speed * e.sin()),
            Vector3::new(0.0, 300.0, 0.0),
            0.0,
            0.004,
        )
        .unwrap();
        let f = flight_single_pass(&ball(), speed, elev_deg, h, 0.004).unwrap();
        assert!((l.position_m.x - f.range_m).abs() < 1e-6, "{l:?} {f:?}");
        assert!(l.position_m.y.abs() < 1e-12 && l.position_m.z.abs() < 1e-9);
        assert!((l.flight_time_s - f.flight_time_s).abs() < 1e-6);
    }

    #[test]
    fn topspin_shortens_and_backspin_lengthens_the_flight() {
        let v = Vector3::new(4.0, 0.0, 3.0);
        let p = Vector3::new(0.0, 0.0, 0.8);
        let range = |w: Vector3<f64>| {
            fly(&ball(), &lift(0.25), p, v, w, 0.0, 0.004)
                .unwrap()
                .position_m
                .x
        };
        let none = range(Vector3::zeros());
        // Flying +x, a spin about +y is topspin (ω × v points down).
        let top = range(Vector3::new(0.0, 150.0, 0.0));
        let back = range(Vector3::new(0.0, -150.0, 0.0));
        assert!(
            top < none - 0.05 && back > none + 0.05,
            "{top} {none} {back}"
        );
        // Sidespin about z bends the flight sideways, not along.
        let side = fly(
            &ball(),
            &lift(0.25),
            p,
            v,
            Vector3::new(0.0, 0.0, 150.0),
            0.0,
            0.004,
        )
        .unwrap();
        assert!(side.position_m.y > 0.05, "{side:?}");
    }

    #[test]
    fn the_step_halved_moves_the_landing_by_well_under_a_millimetre() {
        let run = |h: f64| {
            fly(
                &ball(),
                &lift(0.3),
                Vector3::new(0.0, 0.0, 0.8),
                Vector3::new(4.0, 0.5, 3.0),
                Vector3::new(20.0, 150.0, -30.0),
                0.0,
                h,
            )
            .unwrap()
            .position_m
        };
        assert!((run(0.004) - run(0.0005)).norm() < 1e-4);
    }

    #[test]
    fn spin_follows_the_tangential_impulse_only() {
        let n = Vector3::z();
        // A push straight along the normal spins nothing.
        assert_eq!(
            spin_from_impulse(&n, &Vector3::new(0.0, 0.0, 3.0), 0.02),
            Vector3::zeros()
        );
        // A tangential +x change at the bottom of the ball (contact below)
        // spins it about −y: the bottom is pushed forwards.
        let w = spin_from_impulse(&n, &Vector3::new(1.0, 0.0, 3.0), 0.02);
        assert!((w - Vector3::new(0.0, -75.0, 0.0)).norm() < 1e-9, "{w}");
    }

    #[test]
    fn bad_input_is_an_error_not_a_landing() {
        let e = fly(
            &ball(),
            &lift(0.25),
            Vector3::new(0.0, 0.0, f64::NAN),
            Vector3::zeros(),
            Vector3::zeros(),
            0.0,
            0.004,
        );
        assert!(e.is_err());
    }
}
