//! The friction fit: per direction, joint torque against steady velocity by
//! ordinary least squares — Coulomb friction is the intercept, viscous the
//! slope — with R², standard errors, 95 % confidence intervals from the t
//! distribution, and flags for points in the stiction region or far off the line.

use serde::{Deserialize, Serialize};
use statrs::distribution::{ContinuousCDF, StudentsT};
use thiserror::Error;

#[derive(Debug, Error, Clone, PartialEq)]
pub enum FitError {
    #[error("{direction} direction: {n} usable point(s), at least 3 are needed")]
    TooFewPoints { direction: &'static str, n: usize },
    #[error("{direction} direction: all points have the same velocity, the slope is undefined")]
    Degenerate { direction: &'static str },
    #[error(
        "{direction} direction: point {} has {what} {value:e}, beyond ±{MAX_POINT_VALUE:e} (not a measurement; the fit would overflow)",
        .index + 1
    )]
    OutOfRange {
        direction: &'static str,
        index: usize,
        what: &'static str,
        value: f64,
    },
}

/// The largest magnitude of a point's torque (N·m) or velocity (rad/s) that
/// is fitted: far beyond any rig, and far from overflowing the sums of squares.
pub const MAX_POINT_VALUE: f64 = 1e6;

/// One measured point of a sweep.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FrictionPoint {
    pub voltage_v: f64,
    /// Joint torque that friction balanced (voltage × N·m/V, model-compensated
    /// for inertia and gravity when measured on the rig).
    pub torque_nm: f64,
    pub velocity_rad_s: f64,
}

/// Why a point is flagged.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Flag {
    /// At or below the break-away voltage: stiction, not sliding friction.
    Stiction,
    /// More than three residual standard deviations off the line.
    Outlier,
    /// The velocity had not settled when measured (informational: the model
    /// compensation keeps such points on the line, so `drop_flagged` keeps them).
    NotSteady,
    /// Flagged in the recording it was read from (a CSV's `flagged` column).
    Recorded,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FittedPoint {
    #[serde(flatten)]
    pub point: FrictionPoint,
    pub flags: Vec<Flag>,
    pub used: bool,
}

/// The fit of one direction.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DirectionFit {
    /// Coulomb friction magnitude, N·m (the intercept's magnitude).
    pub coulomb_nm: f64,
    /// Viscous coefficient, N·m·s/rad (the slope).
    pub viscous_nm_s_per_rad: f64,
    /// Signed intercept and slope of the fitted line torque = a + b·velocity.
    pub intercept_nm: f64,
    pub slope_nm_s_per_rad: f64,
    pub r_squared: f64,
    pub coulomb_se_nm: f64,
    pub viscous_se: f64,
    pub coulomb_ci95_nm: [f64; 2],
    pub viscous_ci95: [f64; 2],
    pub n_used: usize,
    pub points: Vec<FittedPoint>,
}

/// Ordinary least squares y = a + b·x with standard errors. Returns
/// (a, b, se_a, se_b, r², residual sd).
pub fn ols(x: &[f64], y: &[f64]) -> Option<(f64, f64, f64, f64, f64, f64)> {
    let n = x.len();
    if n < 3 || y.len() != n {
        return None;
    }
    let nf = n as f64;
    let mx = x.iter().sum::<f64>() / nf;
    let my = y.iter().sum::<f64>() / nf;
    let sxx: f64 = x.iter().map(|v| (v - mx).powi(2)).sum();
    if sxx <= 0.0 || !sxx.is_finite() {
        return None;
    }
    let sxy: f64 = x.iter().zip(y).map(|(a, b)| (a - mx) * (b - my)).sum();
    let b = sxy / sxx;
    let a = my - b * mx;
    let ssr: f64 = x
        .iter()
        .zip(y)
        .map(|(xi, yi)| (yi - a - b * xi).powi(2))
        .sum();
    let sst: f64 = y.iter().map(|v| (v - my).powi(2)).sum();
    let s2 = ssr / (nf - 2.0);
    let se_b = (s2 / sxx).sqrt();
    let se_a = (s2 * (1.0 / nf + mx * mx / sxx)).sqrt();
    let r2 = if sst > 0.0 { 1.0 - ssr / sst } else { 1.0 };
    Some((a, b, se_a, se_b, r2, s2.sqrt()))
}

/// The full least-squares fit of n points, from which the fit to all but
/// one point follows in O(1): with e the point's residual and h its leverage
/// 1/n + (x − x̄)²/Sxx, its deleted residual is e/(1 − h) and the others'
/// residual sum of squares SSR − e²/(1 − h).
struct LeaveOneOut {
    n: f64,
    mx: f64,
    sxx: f64,
    a: f64,
    b: f64,
    ssr: f64,
    /// Residuals below this are rounding, not scatter (relative to the data).
    floor: f64,
}

impl LeaveOneOut {
    fn new(x: &[f64], y: &[f64]) -> Option<Self> {
        let (a, b, _, _, _, sd) = ols(x, y)?;
        let n = x.len() as f64;
        let mx = x.iter().sum::<f64>() / n;
        let sxx: f64 = x.iter().map(|v| (v - mx).powi(2)).sum();
        let ssr = sd * sd * (n - 2.0);
        let y_scale = y.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
        (sxx.is_finite() && ssr.is_finite()).then_some(Self {
            n,
            mx,
            sxx,
            a,
            b,
            ssr,
            floor: 1e-12 * y_scale.max(f64::MIN_POSITIVE),
        })
    }

    /// Whether (x, y), one of the fitted points, is more than `k` standard
    /// deviations of the others' line off that line.
    fn is_outlier(&self, x: f64, y: f64, k: f64) -> bool {
        let one_minus_h = 1.0 - 1.0 / self.n - (x - self.mx).powi(2) / self.sxx;
        // The others all share one velocity: their line is undefined.
        if one_minus_h <= 1e-12 || self.n < 5.0 {
            return false;
        }
        let e = y - self.a - self.b * x;
        let deleted = e / one_minus_h;
        let ssr_others = (self.ssr - e * e / one_minus_h).max(0.0);
        let sd_others = (ssr_others / (self.n - 3.0)).sqrt();
        deleted.abs() > k * sd_others.max(self.floor)
    }
}

fn t975(dof: f64) -> f64 {
    StudentsT::new(0.0, 1.0, dof)
        .map(|t| t.inverse_cdf(0.975))
        .unwrap_or(f64::NAN)
}

/// Fit one direction. `positive` selects the sign convention for Coulomb
/// (+Fc for positive velocity, −Fc for negative). Points at or below
/// `breakaway_v` in magnitude are flagged as stiction; points more than 3
/// residual SDs off a first fit are flagged as outliers. Flagged points are
/// left out only when `drop_flagged` is set (stiction points always count as
/// flagged; not-steady flags come in through `extra_flags`).
pub fn fit_direction(
    points: &[FrictionPoint],
    extra_flags: &[Vec<Flag>],
    positive: bool,
    breakaway_v: f64,
    drop_flagged: bool,
) -> Result<DirectionFit, FitError> {
    let direction = if positive { "positive" } else { "negative" };
    for (index, p) in points.iter().enumerate() {
        for (what, value) in [
            ("torque_nm", p.torque_nm),
            ("velocity_rad_s", p.velocity_rad_s),
        ] {
            if !(value.is_finite() && value.abs() <= MAX_POINT_VALUE) {
                return Err(FitError::OutOfRange {
                    direction,
                    index,
                    what,
                    value,
                });
            }
        }
    }
    let mut fitted: Vec<FittedPoint> = points
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let mut flags = extra_flags.get(i).cloned().unwrap_or_default();
            if p.voltage_v.abs() <= breakaway_v {
                flags.push(Flag::Stiction);
            }
            FittedPoint {
                point: *p,
                flags,
                used: true,
            }
        })
        .collect();
    // First pass: everything (or the unflagged points) to find outliers.
    let pass =
        |fitted: &[FittedPoint], only_used: bool| -> Option<(f64, f64, f64, f64, f64, f64)> {
            let (x, y): (Vec<f64>, Vec<f64>) = fitted
                .iter()
                .filter(|p| !only_used || p.used)
                .map(|p| (p.point.velocity_rad_s, p.point.torque_nm))
                .unzip();
            ols(&x, &y)
        };
    if drop_flagged {
        for p in fitted.iter_mut() {
            p.used = !p
                .flags
                .iter()
                .any(|f| matches!(f, Flag::Stiction | Flag::Outlier | Flag::Recorded));
        }
    }
    let n_used = fitted.iter().filter(|p| p.used).count();
    if n_used < 3 {
        return Err(FitError::TooFewPoints {
            direction,
            n: n_used,
        });
    }
    pass(&fitted, true).ok_or(FitError::Degenerate { direction })?;
    // Outliers by deleted residuals: each point against the line fitted to the
    // others (a point's own pull on the line would otherwise mask it; with few
    // points a residual can never reach 3 SDs of a fit that includes it).
    // The leave-one-out fits come from the full fit in closed form (the
    // leverage h of each point), so this is linear in the number of points.
    if n_used > 4 {
        let mut outlier = vec![false; fitted.len()];
        let (x, y): (Vec<f64>, Vec<f64>) = fitted
            .iter()
            .filter(|p| p.used)
            .map(|p| (p.point.velocity_rad_s, p.point.torque_nm))
            .unzip();
        if let Some(loo) = LeaveOneOut::new(&x, &y) {
            for (i, p) in fitted.iter().enumerate() {
                if p.used {
                    outlier[i] = loo.is_outlier(p.point.velocity_rad_s, p.point.torque_nm, 4.0);
                }
            }
        }
        for (p, o) in fitted.iter_mut().zip(outlier) {
            if o {
                p.flags.push(Flag::Outlier);
                if drop_flagged {
                    p.used = false;
                }
            }
        }
    }
    let n_used = fitted.iter().filter(|p| p.used).count();
    if n_used < 3 {
        return Err(FitError::TooFewPoints {
            direction,
            n: n_used,
        });
    }
    let (a, b, se_a, se_b, r2, _) =
        pass(&fitted, true).ok_or(FitError::Degenerate { direction })?;
    // Windows of one voltage's spin-up share its errors (the spin-up's
    // start, the amplifier's lag, the paddle's backlash), so their
    // residuals are correlated and the classical errors, which count each
    // window as independent, are too small: the cluster-robust errors
    // count each spin-up once, and the t quantile its spin-ups.
    let used: Vec<FrictionPoint> = fitted.iter().filter(|p| p.used).map(|p| p.point).collect();
    let (se_a, se_b, dof) = match cluster_robust_se(&used, a, b) {
        Some((ca, cb, g)) => (
            se_a.max(ca),
            se_b.max(cb),
            (g as f64 - 1.0).min(n_used as f64 - 2.0),
        ),
        None => (se_a, se_b, n_used as f64 - 2.0),
    };
    let t = t975(dof);
    let sign = if positive { 1.0 } else { -1.0 };
    let coulomb = sign * a;
    let c_lo = coulomb - t * se_a;
    let c_hi = coulomb + t * se_a;
    Ok(DirectionFit {
        coulomb_nm: coulomb,
        viscous_nm_s_per_rad: b,
        intercept_nm: a,
        slope_nm_s_per_rad: b,
        r_squared: r2,
        coulomb_se_nm: se_a,
        viscous_se: se_b,
        coulomb_ci95_nm: [c_lo, c_hi],
        viscous_ci95: [b - t * se_b, b + t * se_b],
        n_used,
        points: fitted,
    })
}

/// Points of one spin-up: consecutive points at the same voltage (to 1 mV).
fn clusters(points: &[FrictionPoint]) -> Vec<std::ops::Range<usize>> {
    let key = |p: &FrictionPoint| (p.voltage_v * 1e3).round();
    let mut out: Vec<std::ops::Range<usize>> = Vec::new();
    for (i, p) in points.iter().enumerate() {
        match out.last_mut() {
            Some(r) if key(&points[r.end - 1]) == key(p) => r.end = i + 1,
            _ => out.push(i..i + 1),
        }
    }
    out
}

/// The cluster-robust (sandwich) standard errors of the line a + b·x fitted
/// to `points`, clusters being [`clusters`], with the small-sample factor
/// G/(G − 1)·(n − 1)/(n − 2); (se_a, se_b, G). `None` when every point is
/// its own cluster (nothing is shared) or there are fewer than 3 clusters.
fn cluster_robust_se(points: &[FrictionPoint], a: f64, b: f64) -> Option<(f64, f64, usize)> {
    let groups = clusters(points);
    let (g, n) = (groups.len(), points.len());
    if g == n || g < 3 || n < 3 {
        return None;
    }
    let (mut s0, mut s1, mut s2) = (0.0, 0.0, 0.0);
    for p in points {
        s0 += 1.0;
        s1 += p.velocity_rad_s;
        s2 += p.velocity_rad_s * p.velocity_rad_s;
    }
    let det = s0 * s2 - s1 * s1;
    if det.abs() <= f64::EPSILON * s0 * s2 {
        return None;
    }
    // (X'X)⁻¹ of rows [1, x].
    let inv = [[s2 / det, -s1 / det], [-s1 / det, s0 / det]];
    let mut meat = [[0.0; 2]; 2];
    for r in groups {
        let (mut u0, mut u1) = (0.0, 0.0);
        for p in &points[r] {
            let e = p.torque_nm - a - b * p.velocity_rad_s;
            u0 += e;
            u1 += e * p.velocity_rad_s;
        }
        meat[0][0] += u0 * u0;
        meat[0][1] += u0 * u1;
        meat[1][1] += u1 * u1;
    }
    meat[1][0] = meat[0][1];
    let mut v = [[0.0; 2]; 2];
    for i in 0..2 {
        for j in 0..2 {
            v[i][j] = (0..2)
                .flat_map(|k| (0..2).map(move |l| (k, l)))
                .map(|(k, l)| inv[i][k] * meat[k][l] * inv[l][j])
                .sum();
        }
    }
    let (gf, nf) = (g as f64, n as f64);
    let c = gf / (gf - 1.0) * (nf - 1.0) / (nf - 2.0);
    let (va, vb) = (c * v[0][0], c * v[1][1]);
    (va.is_finite() && vb.is_finite() && va >= 0.0 && vb >= 0.0).then(|| (va.sqrt(), vb.sqrt(), g))
}

/// Both directions' fits of one axis.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrictionFit {
    pub positive: DirectionFit,
    pub negative: DirectionFit,
}

/// Split points by the sign of their velocity (the voltage's sign where the
/// axis did not move) and fit each direction.
pub fn fit_both(
    points: &[(FrictionPoint, Vec<Flag>)],
    breakaway_v: [f64; 2],
    drop_flagged: bool,
) -> Result<FrictionFit, FitError> {
    let dir_of = |p: &FrictionPoint| {
        if p.velocity_rad_s != 0.0 {
            p.velocity_rad_s > 0.0
        } else {
            p.voltage_v > 0.0
        }
    };
    let split = |pos: bool| -> (Vec<FrictionPoint>, Vec<Vec<Flag>>) {
        points
            .iter()
            .filter(|(p, _)| dir_of(p) == pos)
            .map(|(p, f)| (*p, f.clone()))
            .unzip()
    };
    let (pp, pf) = split(true);
    let (np, nf) = split(false);
    Ok(FrictionFit {
        positive: fit_direction(&pp, &pf, true, breakaway_v[0], drop_flagged)?,
        negative: fit_direction(&np, &nf, false, breakaway_v[1], drop_flagged)?,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exact_line_is_recovered() {
        let pts: Vec<FrictionPoint> = (1..=6)
            .map(|i| {
                let v = i as f64 * 5.0;
                FrictionPoint {
                    voltage_v: 3.0 + i as f64,
                    torque_nm: 0.1339 + 0.0077 * v,
                    velocity_rad_s: v,
                }
            })
            .collect();
        let f = fit_direction(&pts, &[], true, 2.5, false).unwrap();
        assert!((f.coulomb_nm - 0.1339).abs() < 1e-12);
        assert!((f.viscous_nm_s_per_rad - 0.0077).abs() < 1e-12);
        assert!((f.r_squared - 1.0).abs() < 1e-12);
    }

    #[test]
    fn negative_direction_reports_coulomb_magnitude() {
        let pts: Vec<FrictionPoint> = (1..=5)
            .map(|i| {
                let v = -(i as f64) * 4.0;
                FrictionPoint {
                    voltage_v: -3.0 - i as f64,
                    torque_nm: -0.1414 + 0.0082 * v + if i % 2 == 0 { 1e-4 } else { -1e-4 },
                    velocity_rad_s: v,
                }
            })
            .collect();
        let f = fit_direction(&pts, &[], false, 2.5, false).unwrap();
        assert!((f.coulomb_nm - 0.1414).abs() < 1e-3);
        assert!(f.coulomb_ci95_nm[0] < f.coulomb_nm && f.coulomb_nm < f.coulomb_ci95_nm[1]);
    }

    #[test]
    fn outlier_is_flagged_and_dropped_on_request() {
        let mut pts: Vec<FrictionPoint> = (1..=8)
            .map(|i| {
                let v = i as f64 * 5.0;
                FrictionPoint {
                    voltage_v: 3.0 + i as f64,
                    torque_nm: 0.13 + 0.008 * v + (i as f64 * 1.7).sin() * 1e-4,
                    velocity_rad_s: v,
                }
            })
            .collect();
        pts[4].torque_nm += 0.05;
        let kept = fit_direction(&pts, &[], true, 2.5, false).unwrap();
        assert!(kept.points[4].flags.contains(&Flag::Outlier));
        assert_eq!(kept.n_used, 8);
        let dropped = fit_direction(&pts, &[], true, 2.5, true).unwrap();
        assert_eq!(dropped.n_used, 7);
        assert!((dropped.viscous_nm_s_per_rad - 0.008).abs() < 1e-4);
    }

    /// The closed-form leave-one-out test flags exactly what refitting
    /// without each point flags.
    #[test]
    fn leave_one_out_matches_refitting() {
        let mut seed = 12345u64;
        let mut rnd = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((seed >> 11) as f64 / (1u64 << 53) as f64) - 0.5
        };
        for trial in 0..40 {
            let n = 5 + trial % 20;
            let x: Vec<f64> = (0..n).map(|i| i as f64 * 3.0 + rnd()).collect();
            let mut y: Vec<f64> = x.iter().map(|v| 0.13 + 0.008 * v + 1e-3 * rnd()).collect();
            y[trial % n] += 0.02 * (trial % 3) as f64;
            let loo = LeaveOneOut::new(&x, &y).unwrap();
            for i in 0..n {
                let (xo, yo): (Vec<f64>, Vec<f64>) =
                    (0..n).filter(|&j| j != i).map(|j| (x[j], y[j])).unzip();
                let (a, b, _, _, _, sd) = ols(&xo, &yo).unwrap();
                let r = y[i] - a - b * x[i];
                let brute = sd > 0.0 && (r / sd).abs() > 4.0;
                assert_eq!(
                    loo.is_outlier(x[i], y[i], 4.0),
                    brute,
                    "trial {trial} point {i}"
                );
            }
        }
    }

    #[test]
    fn huge_points_are_refused_not_called_degenerate() {
        let mut pts: Vec<FrictionPoint> = (1..=6)
            .map(|i| FrictionPoint {
                voltage_v: 3.0 + i as f64,
                torque_nm: 0.2 + 0.01 * i as f64,
                velocity_rad_s: 5.0 * i as f64,
            })
            .collect();
        pts.push(FrictionPoint {
            voltage_v: 1e308,
            torque_nm: 1e308,
            velocity_rad_s: 1e308,
        });
        assert!(matches!(
            fit_direction(&pts, &[], true, 2.5, false),
            Err(FitError::OutOfRange { index: 6, .. })
        ));
    }

    #[test]
    fn too_few_points_is_an_error() {
        let pts = [FrictionPoint {
            voltage_v: 3.0,
            torque_nm: 0.2,
            velocity_rad_s: 5.0,
        }];
        assert!(matches!(
            fit_direction(&pts, &[], true, 2.5, false),
            Err(FitError::TooFewPoints { .. })
        ));
    }
}
