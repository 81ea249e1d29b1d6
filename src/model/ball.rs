//! Ball flight with quadratic air drag (report 2.7, eqs. E9–E13): the closed
//! forms for the vertical launch, and the struck ball's 2-D flight integrated
//! numerically (RK4 with step doubling for an error estimate, and the landing
//! found by root finding inside the last step).

use crate::profile::Profile;
use thiserror::Error;

#[derive(Debug, Error, Clone, PartialEq)]
pub enum BallError {
    #[error("the ball never reaches {height_m} m (its apex is {apex_m:.6} m)")]
    NeverReaches { height_m: f64, apex_m: f64 },
    #[error("{field} must be {what}, got {}", crate::inputs::Num(*.value))]
    BadInput {
        field: &'static str,
        what: &'static str,
        value: f64,
    },
    #[error("the flight did not land within {max_time_s} s")]
    NoLanding { max_time_s: f64 },
    #[error("{what} overflowed (the inputs are beyond what the model can compute)")]
    NotFinite { what: &'static str },
}

/// The fastest ball the drag model is used for, m/s (below the speed of sound).
pub const MAX_SPEED_MPS: f64 = 300.0;
/// The largest height (above or below the launch point or floor) taken, m.
pub const MAX_HEIGHT_M: f64 = 1000.0;
/// The integration step range of [`flight`], s.
pub const FLIGHT_STEP_RANGE_S: (f64, f64) = (1e-5, 0.05);

/// The drag constants of one ball in one atmosphere.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BallModel {
    pub gravity_mps2: f64,
    /// k = ρ·C·A / (2m), in 1/m: drag deceleration is k·v².
    pub k_per_m: f64,
}

/// The vertical launch's key figures (heights up from the launch point).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct VerticalPrediction {
    pub apex_time_s: f64,
    pub apex_height_m: f64,
    pub strike_time_s: f64,
    pub strike_speed_mps: f64,
}

impl BallModel {
    pub fn new(
        mass_kg: f64,
        diameter_m: f64,
        drag_coefficient: f64,
        air_density_kg_m3: f64,
        gravity_mps2: f64,
    ) -> Self {
        let area = std::f64::consts::PI * diameter_m * diameter_m / 4.0;
        Self {
            gravity_mps2,
            k_per_m: air_density_kg_m3 * drag_coefficient * area / (2.0 * mass_kg),
        }
    }

    pub fn from_profile(p: &Profile) -> Self {
        Self::new(
            p.ball.mass_kg,
            p.ball.diameter_m,
            p.ball.drag_coefficient,
            p.ball.air_density_kg_m3,
            p.world.gravity_mps2,
        )
    }

    /// Terminal speed v_t = √(g/k) (infinite without drag).
    pub fn terminal_speed_mps(&self) -> f64 {
        (self.gravity_mps2 / self.k_per_m).sqrt()
    }

    fn sgk(&self) -> f64 {
        (self.gravity_mps2 * self.k_per_m).sqrt()
    }

    /// E11: time to the apex.
    pub fn apex_time_s(&self, v0_mps: f64) -> f64 {
        if self.k_per_m == 0.0 {
            return v0_mps / self.gravity_mps2;
        }
        (v0_mps / self.terminal_speed_mps()).atan() / self.sgk()
    }

    /// E13: apex height.
    pub fn apex_height_m(&self, v0_mps: f64) -> f64 {
        if self.k_per_m == 0.0 {
            return v0_mps * v0_mps / (2.0 * self.gravity_mps2);
        }
        let vt = self.terminal_speed_mps();
        (v0_mps * v0_mps / (vt * vt)).ln_1p() / (2.0 * self.k_per_m)
    }

    /// Height and upward velocity at time `t_s` after a vertical launch at `v0_mps`
    /// (E9 rising, E10 falling; heights up from the launch point).
    pub fn vertical_state(&self, v0_mps: f64, t_s: f64) -> (f64, f64) {
        let g = self.gravity_mps2;
        if self.k_per_m == 0.0 {
            return (v0_mps * t_s - 0.5 * g * t_s * t_s, v0_mps - g * t_s);
        }
        let k = self.k_per_m;
        let vt = self.terminal_speed_mps();
        let s = self.sgk();
        let ta = self.apex_time_s(v0_mps);
        if t_s <= ta {
            let phi = (v0_mps / vt).atan();
            let arg = phi - s * t_s;
            // y(t) = ln(cos(arg)/cos(phi)) / k
            let y = (arg.cos() / phi.cos()).ln() / k;
            (y, vt * arg.tan())
        } else {
            let tau = t_s - ta;
            let ya = self.apex_height_m(v0_mps);
            let x = s * tau;
            // ln(cosh x), stable for large x
            let lncosh = x.abs() + (-2.0 * x.abs()).exp().ln_1p() - std::f64::consts::LN_2;
            (ya - lncosh / k, -vt * x.tanh())
        }
    }

    /// [`Self::vertical_state`] and the height's derivative with respect to
    /// the launch speed, (m, m/s, m per m/s). On either side of the apex
    /// ∂y/∂v0 = (v0 − v)/(k·(vt² + v0²)) (from y = ln(cos(φ − s·t)/cos φ)/k
    /// rising and y_apex − ln cosh(s·(t − t_apex))/k falling, φ = atan(v0/vt));
    /// without drag, t.
    pub fn vertical_state_dv0(&self, v0_mps: f64, t_s: f64) -> (f64, f64, f64) {
        let (y, v) = self.vertical_state(v0_mps, t_s);
        let dy_dv0 = if self.k_per_m == 0.0 {
            t_s
        } else {
            let vt = self.terminal_speed_mps();
            (v0_mps - v) / (self.k_per_m * (vt * vt + v0_mps * v0_mps))
        };
        (y, v, dy_dv0)
    }

    /// E12 and the speed there: when (falling) and how fast the ball passes `height_m`.
    pub fn predict(&self, v0_mps: f64, height_m: f64) -> Result<VerticalPrediction, BallError> {
        if !(v0_mps.is_finite() && v0_mps > 0.0 && v0_mps <= MAX_SPEED_MPS) {
            return Err(BallError::BadInput {
                field: "v0",
                what:
                    "a positive speed up to 300 m/s (the drag model holds below the speed of sound)",
                value: v0_mps,
            });
        }
        if !(height_m.is_finite() && height_m.abs() <= MAX_HEIGHT_M) {
            return Err(BallError::BadInput {
                field: "strike height",
                what: "within [-1000, 1000] m",
                value: height_m,
            });
        }
        let ta = self.apex_time_s(v0_mps);
        let ya = self.apex_height_m(v0_mps);
        if height_m > ya {
            return Err(BallError::NeverReaches {
                height_m,
                apex_m: ya,
            });
        }
        let drop = ya - height_m;
        let (t, v) = if self.k_per_m == 0.0 {
            let g = self.gravity_mps2;
            (ta + (2.0 * drop / g).sqrt(), (2.0 * g * drop).sqrt())
        } else {
            let k = self.k_per_m;
            let vt = self.terminal_speed_mps();
            (
                ta + (k * drop).exp().acosh() / self.sgk(),
                vt * (-(-2.0 * k * drop).exp_m1()).sqrt(),
            )
        };
        if ![ta, ya, t, v].iter().all(|x| x.is_finite()) {
            return Err(BallError::NotFinite {
                what: "the vertical launch prediction",
            });
        }
        Ok(VerticalPrediction {
            apex_time_s: ta,
            apex_height_m: ya,
            strike_time_s: t,
            strike_speed_mps: v,
        })
    }

    /// Acceleration of a ball moving at (vx, vy) in the vertical plane.
    #[inline]
    pub fn accel_2d(&self, vx: f64, vy: f64) -> (f64, f64) {
        let sp = (vx * vx + vy * vy).sqrt();
        (
            -self.k_per_m * sp * vx,
            -self.gravity_mps2 - self.k_per_m * sp * vy,
        )
    }

    #[inline]
    fn rk4(&self, s: [f64; 4], h: f64) -> [f64; 4] {
        let f = |s: [f64; 4]| {
            let (ax, ay) = self.accel_2d(s[2], s[3]);
            [s[2], s[3], ax, ay]
        };
        let add = |a: [f64; 4], b: [f64; 4], k: f64| {
            [
                a[0] + b[0] * k,
                a[1] + b[1] * k,
                a[2] + b[2] * k,
                a[3] + b[3] * k,
            ]
        };
        let k1 = f(s);
        let k2 = f(add(s, k1, h / 2.0));
        let k3 = f(add(s, k2, h / 2.0));
        let k4 = f(add(s, k3, h));
        let mut out = s;
        for i in 0..4 {
            out[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
        out
    }
}

/// Result of a struck ball's flight to the floor.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct FlightResult {
    pub range_m: f64,
    pub flight_time_s: f64,
    /// Apex above the floor.
    pub apex_height_m: f64,
    pub impact_speed_mps: f64,
    /// Estimated integration error in range (step doubling), metres.
    pub range_error_bound_m: f64,
}

/// Options for the 2-D flight integration.
#[derive(Debug, Clone, Copy)]
pub struct FlightOptions {
    pub step_s: f64,
    pub max_time_s: f64,
}

impl Default for FlightOptions {
    fn default() -> Self {
        Self {
            step_s: 1e-3,
            max_time_s: 60.0,
        }
    }
}

/// The 2-D flight of a ball leaving at `height_m` above the floor with `speed_mps`
/// at `elevation_deg` above horizontal, until it lands on the floor.
pub fn flight(
    model: &BallModel,
    speed_mps: f64,
    elevation_deg: f64,
    height_m: f64,
    opts: FlightOptions,
) -> Result<FlightResult, BallError> {
    if !(opts.step_s >= FLIGHT_STEP_RANGE_S.0 && opts.step_s <= FLIGHT_STEP_RANGE_S.1) {
        return Err(BallError::BadInput {
            field: "step",
            what: "within [1e-5, 0.05] s",
            value: opts.step_s,
        });
    }
    if !(opts.max_time_s.is_finite() && opts.max_time_s > 0.0 && opts.max_time_s <= 3600.0) {
        return Err(BallError::BadInput {
            field: "max time",
            what: "within (0, 3600] s",
            value: opts.max_time_s,
        });
    }
    if !(speed_mps.is_finite() && (0.0..=MAX_SPEED_MPS).contains(&speed_mps)) {
        return Err(BallError::BadInput {
            field: "speed",
            what: "within [0, 300] m/s (the drag model holds below the speed of sound)",
            value: speed_mps,
        });
    }
    if !(elevation_deg.is_finite() && (-90.0..=90.0).contains(&elevation_deg)) {
        return Err(BallError::BadInput {
            field: "elevation",
            what: "within [-90, 90] degrees",
            value: elevation_deg,
        });
    }
    if !(height_m.is_finite() && (0.0..=MAX_HEIGHT_M).contains(&height_m)) {
        return Err(BallError::BadInput {
            field: "height",
            what: "within [0, 1000] m",
            value: height_m,
        });
    }
    let fine = integrate_flight(
        model,
        speed_mps,
        elevation_deg,
        height_m,
        opts.step_s,
        opts.max_time_s,
    )?;
    let coarse = integrate_flight(
        model,
        speed_mps,
        elevation_deg,
        height_m,
        opts.step_s * 2.0,
        opts.max_time_s,
    )?;
    // RK4: the error of the fine solution is about (fine − coarse)/15.
    let bound = ((fine.range_m - coarse.range_m) / 15.0).abs();
    Ok(FlightResult {
        range_error_bound_m: bound,
        ..fine
    })
}

/// One integration pass at `step_s` (no step-doubling error bound): for
/// planners that solve many flights and need each in tens of microseconds.
/// Inputs as [`flight`]; the caller validates them.
pub fn flight_single_pass(
    model: &BallModel,
    speed_mps: f64,
    elevation_deg: f64,
    height_m: f64,
    step_s: f64,
) -> Result<FlightResult, BallError> {
    if !(speed_mps.is_finite()
        && elevation_deg.is_finite()
        && height_m.is_finite()
        && height_m >= 0.0
        && step_s > 0.0)
    {
        return Err(BallError::NotFinite { what: "flight" });
    }
    integrate_flight(model, speed_mps, elevation_deg, height_m, step_s, 60.0)
}

fn integrate_flight(
    model: &BallModel,
    speed_mps: f64,
    elevation_deg: f64,
    height_m: f64,
    h: f64,
    max_time_s: f64,
) -> Result<FlightResult, BallError> {
    let e = elevation_deg.to_radians();
    let mut s = [0.0, height_m, speed_mps * e.cos(), speed_mps * e.sin()];
    let mut t = 0.0;
    let mut apex = height_m;
    if height_m == 0.0 && s[3] <= 0.0 {
        return Ok(FlightResult {
            range_m: 0.0,
            flight_time_s: 0.0,
            apex_height_m: 0.0,
            impact_speed_mps: speed_mps,
            range_error_bound_m: 0.0,
        });
    }
    let max_steps = (max_time_s / h).ceil() as usize;
    for _ in 0..max_steps {
        let n = model.rk4(s, h);
        if n[3] < 0.0 && s[3] >= 0.0 {
            // Apex inside this step: find where vy = 0 by bisection on the sub-step.
            let (mut lo, mut hi) = (0.0, h);
            for _ in 0..60 {
                let mid = 0.5 * (lo + hi);
                if model.rk4(s, mid)[3] > 0.0 {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            apex = apex.max(model.rk4(s, 0.5 * (lo + hi))[1]);
        }
        apex = apex.max(n[1]);
        if n[1] <= 0.0 {
            // Landing inside this step: secant/bisection on the sub-step length.
            let (mut lo, mut hi) = (0.0, h);
            let (mut ylo, mut yhi) = (s[1], n[1]);
            let mut tl = h;
            for _ in 0..100 {
                let mut mid = lo + (hi - lo) * ylo / (ylo - yhi);
                if !(mid > lo && mid < hi) {
                    mid = 0.5 * (lo + hi);
                }
                let y = model.rk4(s, mid)[1];
                tl = mid;
                if y > 0.0 {
                    lo = mid;
                    ylo = y;
                } else {
                    hi = mid;
                    yhi = y;
                }
                if hi - lo < 1e-15 || y.abs() < 1e-15 {
                    break;
                }
            }
            let f = model.rk4(s, tl);
            return Ok(FlightResult {
                range_m: f[0],
                flight_time_s: t + tl,
                apex_height_m: apex,
                impact_speed_mps: (f[2] * f[2] + f[3] * f[3]).sqrt(),
                range_error_bound_m: 0.0,
            });
        }
        s = n;
        t += h;
    }
    Err(BallError::NoLanding { max_time_s })
}

/// Vacuum range of a projectile from height `h` (for checks).
pub fn vacuum_range_m(speed_mps: f64, elevation_deg: f64, height_m: f64, g: f64) -> f64 {
    let e = elevation_deg.to_radians();
    let (vx, vy) = (speed_mps * e.cos(), speed_mps * e.sin());
    let t = (vy + (vy * vy + 2.0 * g * height_m).sqrt()) / g;
    vx * t
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_heights_launch_speed_derivative_matches_central_differences() {
        // Without drag and with the report's, on both sides of the apex.
        for cd in [0.0, 0.5] {
            let m = BallModel::new(0.0027, 0.040, cd, 1.2, 9.807);
            for v0 in [2.0, 6.8, 9.0] {
                for t in [0.01, 0.3, 0.69, 0.7, 1.1, 1.6] {
                    let (y, v, d) = m.vertical_state_dv0(v0, t);
                    let (y0, v0s) = m.vertical_state(v0, t);
                    assert_eq!((y, v), (y0, v0s));
                    let h = 1e-6;
                    let num =
                        (m.vertical_state(v0 + h, t).0 - m.vertical_state(v0 - h, t).0) / (2.0 * h);
                    assert!(
                        (d - num).abs() < 1e-6 * num.abs().max(1.0),
                        "cd {cd} v0 {v0} t {t}: {d} vs {num}"
                    );
                }
            }
        }
    }

    #[test]
    fn model_md_worked_example() {
        let m = BallModel::new(0.0027, 0.040, 0.5, 1.2, 9.807);
        assert!((m.terminal_speed_mps() - 8.381).abs() < 1e-3);
        let p = m.predict(7.25, 0.5).unwrap();
        assert!((p.apex_time_s - 0.60946).abs() < 1e-5);
        assert!((p.apex_height_m - 2.00061).abs() < 1e-5);
        assert!((p.strike_time_s - 1.18217).abs() < 1e-5);
        assert!((p.strike_speed_mps - 4.90349).abs() < 1e-5);
    }

    #[test]
    fn vertical_state_is_continuous_at_apex() {
        let m = BallModel::new(0.0027, 0.040, 0.45, 1.2, 9.807);
        let ta = m.apex_time_s(7.0);
        let (y1, v1) = m.vertical_state(7.0, ta - 1e-9);
        let (y2, v2) = m.vertical_state(7.0, ta + 1e-9);
        assert!((y1 - y2).abs() < 1e-8 && (v1 - v2).abs() < 1e-6);
    }
}
