//! Two cameras, one flight: each camera's track is fitted on its own clock
//! (its stamps carry its own, unknown latency, which its fitted launch time
//! absorbs), and the two fits are combined into the ball's 3-D path as time
//! since the launch: the height from the launch speed both fits measure,
//! and the sideways offset each camera sees across its image — for the
//! first camera the offset along the second's line of sight, for the
//! second the offset along the first's line of sight (the one the first
//! camera cannot see).
//!
//! Sideways, the ball drifts with the speed it left the tube with, slowed
//! by drag along its path: x(τ) = x₀ + vₓ·G(τ), G(τ) = ∫₀^τ exp(−k·s(u)) du
//! with s the path length (the vertical flight's, from the fitted launch
//! speed), so the drift is a linear least-squares fit in (x₀, vₓ) once the
//! height fit has given the launch time and speed. The camera's reading
//! adds its own errors: an offset (where its calibration puts the launch
//! point) and a share of the height (its roll mixes the height into the
//! sideways reading), so the reading is fitted as x₀ + vₓ·G(τ) + c·h(τ), and
//! the ball itself is at vₓ·G(τ) from the launch point (it leaves the tube
//! there, at τ = 0).

use super::track::{fit_track, FitOptions, LaunchFit, TimestampModel, TrackPoint};
use super::VisionError;
use crate::model::ball::BallModel;
use nalgebra::{Matrix4, Vector4};
use serde::Serialize;

/// One camera's detections of one launch.
#[derive(Debug, Clone, Default)]
pub struct ViewTrack {
    /// Frame index, stamp and height of each detection.
    pub points: Vec<TrackPoint>,
    /// The ball's position across the image (the camera plane's x), m, one
    /// per point.
    pub lateral_m: Vec<f64>,
    /// The camera's steady frame clock, when fitted.
    pub clock: Option<TimestampModel>,
    /// The camera's exposure, s: a frame whose mid-exposure is less than
    /// half of it after the launch began its exposure with the ball still in
    /// the tube, and its centroid is that of part of the streak.
    pub exposure_s: f64,
}

/// The sideways drift seen by one camera: its reading x₀ + vₓ·G(τ) + c·h(τ);
/// the ball's offset from the launch point is vₓ·G(τ).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LateralFit {
    pub x0_m: f64,
    /// The sideways speed the ball left the tube with, m/s.
    pub vx0_mps: f64,
    /// The height's share in the sideways reading (a camera's roll, rad).
    pub height_coupling: f64,
    /// The sideways push of the ball's spin (Magnus) per m/s of its
    /// vertical speed, 1/s: up one way, down the other.
    pub lift_per_s: f64,
    pub residual_rms_m: f64,
    pub points_used: usize,
}

/// Both cameras' fits of one launch.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TwoViewFit {
    /// The launch's vertical speed, from both views' heights at once (see
    /// [`joint_fit`]).
    pub v0_mps: f64,
    pub v0_sigma_mps: f64,
    /// The drag constant and each view's height scale that joint fit found.
    pub k_per_m: f64,
    pub height_scales: [f64; 2],
    /// Each view's points that joint fit used.
    pub joint_points_used: [usize; 2],
    /// Each view's launch time on its own clock, from the joint fit (the
    /// sideways fits' τ = 0).
    pub t_launch_s: [f64; 2],
    /// Each view's own height fit, on its own clock.
    pub first: LaunchFit,
    pub second: LaunchFit,
    /// The second camera's clock less the first's at the launch (their
    /// latency difference, plus any offset between their clocks): the
    /// difference of the joint fit's launch times, s.
    pub clock_offset_s: f64,
    pub first_lateral: LateralFit,
    pub second_lateral: LateralFit,
}

/// The drift integral G(τ) and the height h(τ) of a vertical flight at
/// launch speed `v0`, tabulated every `dt` s up to `tau_max`.
struct DriftTable {
    dt_s: f64,
    g: Vec<f64>,
    /// The sideways offset of a unit lift: the Magnus push of a ball
    /// spinning about a horizontal axis is, at the spin rates a launch
    /// gives, the vertical speed times a constant (κ, 1/s), so its offset
    /// is M(τ) = ∫₀^τ d(s) ∫₀^s v(r)/d(r) dr ds, d the drag's decay.
    m: Vec<f64>,
}

impl DriftTable {
    fn new(m: &BallModel, v0: f64, tau_max: f64) -> Self {
        let dt_s = 2e-3;
        let n = (tau_max.max(0.0) / dt_s).ceil() as usize + 2;
        let apex = m.apex_height_m(v0);
        let decay = |tau: f64| {
            let (h, v) = m.vertical_state(v0, tau);
            let path = if v >= 0.0 { h } else { 2.0 * apex - h };
            (-m.k_per_m * path).exp()
        };
        let mut g = Vec::with_capacity(n);
        let mut mm = Vec::with_capacity(n);
        let (mut acc, mut prev) = (0.0, decay(0.0));
        // The lift's speed integral ∫ v/d and its offset ∫ d·(∫ v/d).
        let (mut inner, mut outer) = (0.0, 0.0);
        let mut prev_q = v0 / prev;
        let mut prev_r = 0.0;
        g.push(0.0);
        mm.push(0.0);
        for i in 1..n {
            let tau = i as f64 * dt_s;
            let d = decay(tau);
            acc += 0.5 * (prev + d) * dt_s;
            let q = m.vertical_state(v0, tau).1 / d;
            inner += 0.5 * (prev_q + q) * dt_s;
            let r = d * inner;
            outer += 0.5 * (prev_r + r) * dt_s;
            (prev, prev_q, prev_r) = (d, q, r);
            g.push(acc);
            mm.push(outer);
        }
        Self { dt_s, g, m: mm }
    }

    /// M(τ) (0 before the launch) and its rate.
    fn lift_at(&self, tau: f64) -> (f64, f64) {
        Self::interp(&self.m, self.dt_s, tau)
    }

    /// G(τ) (0 before the launch) and its rate dG/dτ.
    fn at(&self, tau: f64) -> (f64, f64) {
        Self::interp(&self.g, self.dt_s, tau)
    }

    fn interp(v: &[f64], dt_s: f64, tau: f64) -> (f64, f64) {
        if tau <= 0.0 {
            return (0.0, 0.0);
        }
        let f = tau / dt_s;
        let last = v.len().saturating_sub(2);
        let i = (f.floor() as usize).min(last);
        let w = f - i as f64;
        let slope = (v[i + 1] - v[i]) / dt_s;
        (v[i] + w * (v[i + 1] - v[i]), slope)
    }
}

impl LateralFit {
    /// The ball's offset from the launch point across the image τ after
    /// the launch (the camera's reading errors taken out), and its rate.
    pub fn at(&self, m: &BallModel, v0_mps: f64, tau_s: f64) -> (f64, f64) {
        let t = DriftTable::new(m, v0_mps, tau_s + 0.01);
        let (g, dg) = t.at(tau_s);
        let (l, dl) = t.lift_at(tau_s);
        (
            self.vx0_mps * g + self.lift_per_s * l,
            self.vx0_mps * dg + self.lift_per_s * dl,
        )
    }
}

/// Points a sideways track needs before its fit takes the spin's lift.
const LIFT_MIN_POINTS: usize = 6;

/// One σ of the spin's lift before a track tells it, 1/s: [chosen] the
/// world's Magnus push is κ·v with κ ≈ 0.014 per rad/s of spin (the
/// profile's lift coefficient, 0.25, reached at a spin ratio of 0.1, on a
/// 40 mm, 2.7 g ball), and a ball pushed up a tube leaves it at under half
/// a turn a second (up to ~3 rad/s, so κ up to ~0.04).
const LIFT_PRIOR_SIGMA_PER_S: f64 = 0.05;

/// One σ of a sideways point about its track, m (a centroid's fraction of a
/// pixel at the zone's 5 mm a pixel), for the lift prior's weight.
const LIFT_POINT_SIGMA_M: f64 = 0.002;

/// Fit the sideways drift of one view: `tau` the points' times since the
/// launch, `x` their offsets across the image, `v0` the launch's vertical
/// speed. Least squares on (x₀, vₓ, c), points beyond 3 robust σ rejected.
pub fn fit_lateral(
    m: &BallModel,
    v0_mps: f64,
    tau_s: &[f64],
    x_m: &[f64],
) -> Result<LateralFit, VisionError> {
    if tau_s.len() != x_m.len() || tau_s.len() < 4 {
        return Err(VisionError::Fit(format!(
            "the sideways fit needs at least 4 points, got {}",
            tau_s.len().min(x_m.len())
        )));
    }
    let tau_max = tau_s.iter().copied().fold(0.0, f64::max);
    let table = DriftTable::new(m, v0_mps, tau_max);
    let rows: Vec<Vector4<f64>> = tau_s
        .iter()
        .map(|&t| {
            let h = if t > 0.0 {
                m.vertical_state(v0_mps, t).0
            } else {
                0.0
            };
            Vector4::new(1.0, table.at(t).0, h, table.lift_at(t).0)
        })
        .collect();
    // The lift is left out of a track too short to tell it from the drift,
    // and held to its prior where the track barely tells it (a short track
    // still on its way up): its weight is the points' scatter over the
    // lift's σ, squared.
    let lift_prior = if rows.len() >= LIFT_MIN_POINTS {
        (LIFT_POINT_SIGMA_M / LIFT_PRIOR_SIGMA_PER_S).powi(2)
    } else {
        1e12
    };
    let mut keep = vec![true; rows.len()];
    let mut sol = Vector4::zeros();
    for _ in 0..5 {
        let mut a = Matrix4::zeros();
        a[(3, 3)] = lift_prior;
        let mut b = Vector4::zeros();
        for ((r, x), k) in rows.iter().zip(x_m).zip(&keep) {
            if *k {
                a += r * r.transpose();
                b += r * *x;
            }
        }
        sol = a.try_inverse().ok_or_else(|| {
            VisionError::Fit("the sideways track does not determine the drift (singular)".into())
        })? * b;
        let res: Vec<f64> = rows.iter().zip(x_m).map(|(r, x)| x - r.dot(&sol)).collect();
        let mut abs: Vec<f64> = res
            .iter()
            .zip(&keep)
            .filter(|(_, k)| **k)
            .map(|(e, _)| e.abs())
            .collect();
        abs.sort_by(f64::total_cmp);
        let sigma = (1.4826 * abs[abs.len() / 2]).max(2e-4);
        let next: Vec<bool> = res.iter().map(|e| e.abs() <= 3.0 * sigma).collect();
        if next == keep || next.iter().filter(|k| **k).count() < 4 {
            break;
        }
        keep = next;
    }
    let (mut rss, mut used) = (0.0, 0);
    for ((r, x), k) in rows.iter().zip(x_m).zip(&keep) {
        if *k {
            rss += (x - r.dot(&sol)).powi(2);
            used += 1;
        }
    }
    Ok(LateralFit {
        x0_m: sol[0],
        vx0_mps: sol[1],
        height_coupling: sol[2],
        lift_per_s: sol[3],
        residual_rms_m: (rss / used.max(1) as f64).sqrt(),
        points_used: used,
    })
}

/// One view's times since its launch at `t_launch_s` on its clock.
fn taus(view: &ViewTrack, t_launch_s: f64) -> Vec<f64> {
    view.points
        .iter()
        .map(|p| p.time_on(view.clock.as_ref()) - t_launch_s)
        .collect()
}

/// Fit both views of one launch and combine them.
pub fn fit_two_views(
    m: &BallModel,
    first: &ViewTrack,
    second: &ViewTrack,
    opts: &FitOptions,
) -> Result<TwoViewFit, VisionError> {
    let f1 = fit_track(m, &first.points, first.clock.as_ref(), opts)
        .map_err(|e| VisionError::Fit(format!("first camera: {e}")))?;
    let f2 = fit_track(m, &second.points, second.clock.as_ref(), opts)
        .map_err(|e| VisionError::Fit(format!("second camera: {e}")))?;
    let j = joint_fit(m, first, &f1, second, &f2)?;
    let (v0, v0_sigma) = (j.v0_mps, j.v0_sigma_mps);
    let l1 = fit_lateral(m, v0, &taus(first, j.t_launch_s[0]), &first.lateral_m)
        .map_err(|e| VisionError::Fit(format!("first camera: {e}")))?;
    let l2 = fit_lateral(m, v0, &taus(second, j.t_launch_s[1]), &second.lateral_m)
        .map_err(|e| VisionError::Fit(format!("second camera: {e}")))?;
    Ok(TwoViewFit {
        v0_mps: v0,
        v0_sigma_mps: v0_sigma,
        k_per_m: j.k_per_m,
        height_scales: j.height_scales,
        joint_points_used: j.points_used,
        clock_offset_s: j.t_launch_s[1] - j.t_launch_s[0],
        t_launch_s: j.t_launch_s,
        first: f1,
        second: f2,
        first_lateral: l1,
        second_lateral: l2,
    })
}

impl TwoViewFit {
    /// The ball τ after the launch: its offset across the first camera's
    /// image, across the second's (along the first's line of sight), and
    /// its height, m.
    pub fn position_at(&self, m: &BallModel, tau_s: f64) -> [f64; 3] {
        let h = if tau_s > 0.0 {
            m.vertical_state(self.v0_mps, tau_s).0
        } else {
            0.0
        };
        [
            self.first_lateral.at(m, self.v0_mps, tau_s).0,
            self.second_lateral.at(m, self.v0_mps, tau_s).0,
            h,
        ]
    }
}

struct JointFit {
    v0_mps: f64,
    v0_sigma_mps: f64,
    k_per_m: f64,
    height_scales: [f64; 2],
    t_launch_s: [f64; 2],
    points_used: [usize; 2],
}

/// The joint fit leaves out points beyond this many robust σ of its own
/// residuals (each view's σ on its own): a detection of a ball partly out of
/// the picture, or a stray one.
const JOINT_OUTLIER_SIGMA: f64 = 6.0;
/// The joint fit's robust σ never goes below this, m.
const JOINT_SIGMA_FLOOR_M: f64 = 2e-4;

/// Both views' heights at once: one launch speed and one drag constant
/// shared, each view with its own launch time on its own clock and its own
/// height scale, h = s·y(v0, τ − t₀; k). Gravity is the ruler: the tracks'
/// curvature measures each camera's scale (a calibration's ~1 % in scale
/// otherwise goes straight into v0), and drag bends the rise and the fall
/// differently, which separates it from the scale. The heights must be
/// measured from the launch point (a calibration whose launch point reads
/// δ high gives v0 about δ/(2·apex) too high or low, since the track's
/// shape cannot tell a height offset from a different launch: see
/// `read_launch_point`). Frames exposed partly before the launch (the ball
/// still in the tube) are left out, as are points beyond
/// [`JOINT_OUTLIER_SIGMA`] of the fit, refitted until the set settles.
/// (Measured on the default world's seeds 1-30, one launch each, with the
/// launch points read: |v0 error| max 0.19 %, against 0.63 % before, which
/// had the launch point where the profile puts it and took each view's own
/// fit's inliers, the first frame's partial streak among them.)
fn joint_fit(
    m: &BallModel,
    first: &ViewTrack,
    f1: &LaunchFit,
    second: &ViewTrack,
    f2: &LaunchFit,
) -> Result<JointFit, VisionError> {
    let all: Vec<(Vec<f64>, Vec<f64>)> = [first, second]
        .iter()
        .map(|v| {
            v.points
                .iter()
                .map(|p| (p.time_on(v.clock.as_ref()), p.height_m))
                .unzip()
        })
        .collect();
    let exposures = [first.exposure_s, second.exposure_s];
    // Start from each view's own fit's inliers.
    let mut keep: Vec<Vec<bool>> = [(first, f1), (second, f2)]
        .iter()
        .map(|(v, f)| {
            v.points
                .iter()
                .map(|p| !f.outliers.contains(&p.index))
                .collect()
        })
        .collect();
    let mut start = [
        0.5 * (f1.v0_mps + f2.v0_mps),
        m.k_per_m,
        f1.t_launch_s,
        1.0,
        f2.t_launch_s,
        1.0,
    ];
    let mut fit = None;
    for _ in 0..6 {
        let data: Vec<(Vec<f64>, Vec<f64>)> = all
            .iter()
            .zip(&keep)
            .map(|((t, h), k)| {
                t.iter()
                    .zip(h)
                    .zip(k)
                    .filter(|(_, k)| **k)
                    .map(|((t, h), _)| (*t, *h))
                    .unzip()
            })
            .collect();
        if data.iter().any(|d| d.0.len() < 4) {
            return Err(VisionError::Fit(
                "the two views' joint fit has fewer than 4 points in a view".into(),
            ));
        }
        let (x, j) = joint_lm(m, &data, start)?;
        start = x;
        let next: Vec<Vec<bool>> = all
            .iter()
            .enumerate()
            .map(|(v, (t, h))| {
                let (t0, sc) = (x[2 + 2 * v], x[3 + 2 * v]);
                let mm = BallModel {
                    k_per_m: x[1].max(0.0),
                    ..*m
                };
                let res: Vec<f64> = t
                    .iter()
                    .zip(h)
                    .map(|(ti, hi)| hi - sc * joint_height(&mm, x[0], ti - t0))
                    .collect();
                let mut abs: Vec<f64> = res
                    .iter()
                    .zip(&keep[v])
                    .filter(|(_, k)| **k)
                    .map(|(e, _)| e.abs())
                    .collect();
                abs.sort_by(f64::total_cmp);
                let sigma = (1.4826 * abs[abs.len() / 2]).max(JOINT_SIGMA_FLOOR_M);
                t.iter()
                    .zip(&res)
                    .map(|(ti, e)| {
                        ti - t0 >= 0.5 * exposures[v] && e.abs() <= JOINT_OUTLIER_SIGMA * sigma
                    })
                    .collect()
            })
            .collect();
        let settled = next == keep;
        fit = Some(j);
        if settled {
            break;
        }
        keep = next;
    }
    fit.ok_or_else(|| VisionError::Fit("the two views' joint fit did not run".into()))
}

/// The height of a vertical flight τ after the launch (rising at v0 before
/// it, so that a launch time past a point still has a slope there).
fn joint_height(m: &BallModel, v0_mps: f64, tau_s: f64) -> f64 {
    if tau_s < 0.0 {
        v0_mps * tau_s
    } else {
        m.vertical_state(v0_mps, tau_s).0
    }
}

/// Levenberg-Marquardt on (v0, k, t₀₁, s₁, t₀₂, s₂) for the views' (time,
/// height) points `data`, from `start`.
fn joint_lm(
    m: &BallModel,
    data: &[(Vec<f64>, Vec<f64>)],
    start: [f64; 6],
) -> Result<([f64; 6], JointFit), VisionError> {
    let fit_k = true;
    use nalgebra::{DMatrix, DVector};
    let n: usize = data.iter().map(|d| d.0.len()).sum();
    let np = 6;
    let mut x = DVector::from_column_slice(&start);
    let res = |x: &DVector<f64>| -> DVector<f64> {
        let mm = BallModel {
            k_per_m: if fit_k { x[1].max(0.0) } else { m.k_per_m },
            ..*m
        };
        let mut r = DVector::zeros(n);
        let mut k = 0;
        for (j, (t, h)) in data.iter().enumerate() {
            let (t0, sc) = (x[2 + 2 * j], x[3 + 2 * j]);
            for (ti, hi) in t.iter().zip(h) {
                r[k] = hi - sc * joint_height(&mm, x[0], ti - t0);
                k += 1;
            }
        }
        r
    };
    let jac = |x: &DVector<f64>, r0: &DVector<f64>| -> DMatrix<f64> {
        let mut j = DMatrix::zeros(n, np);
        for c in 0..np {
            if c == 1 && !fit_k {
                continue;
            }
            let h = 1e-7 * x[c].abs().max(1e-3);
            let mut xp = x.clone();
            xp[c] += h;
            let rp = res(&xp);
            j.set_column(c, &((rp - r0) / h));
        }
        j
    };
    let mut lambda = 1e-3;
    let mut r = res(&x);
    let mut rss = r.norm_squared();
    for _ in 0..50 {
        let j = jac(&x, &r);
        let mut a = j.transpose() * &j;
        let g = j.transpose() * &r;
        for c in 0..np {
            a[(c, c)] *= 1.0 + lambda;
            if a[(c, c)] == 0.0 {
                a[(c, c)] = 1.0;
            }
        }
        let Some(step) = a.lu().solve(&(-g)) else {
            break;
        };
        let xn = &x + &step;
        let rn = res(&xn);
        let rssn = rn.norm_squared();
        if rssn < rss {
            let done = (rss - rssn) < 1e-12 * rss.max(1e-30);
            x = xn;
            r = rn;
            rss = rssn;
            lambda = (lambda * 0.3).max(1e-12);
            if done {
                break;
            }
        } else {
            lambda *= 10.0;
            if lambda > 1e12 {
                break;
            }
        }
    }
    let j = jac(&x, &r);
    let mut a = j.transpose() * &j;
    if !fit_k {
        a[(1, 1)] = 1.0;
    }
    let cov = a
        .try_inverse()
        .ok_or_else(|| VisionError::Fit("the two views do not determine v0 (singular)".into()))?
        * (rss / (n.saturating_sub(np).max(1)) as f64);
    if !(x[0].is_finite() && x[0] > 0.0 && x[1].is_finite() && x[1] >= 0.0) {
        return Err(VisionError::Fit(format!(
            "the two views' joint fit gave v0 = {}, k = {}",
            x[0], x[1]
        )));
    }
    Ok((
        [x[0], x[1], x[2], x[3], x[4], x[5]],
        JointFit {
            v0_mps: x[0],
            v0_sigma_mps: cov[(0, 0)].max(0.0).sqrt(),
            k_per_m: x[1],
            height_scales: [x[3], x[5]],
            t_launch_s: [x[2], x[4]],
            points_used: [data[0].0.len(), data[1].0.len()],
        },
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A view of a launch at `v0` (launch at `t_launch_s` on its clock, its
    /// first frame's mid-exposure `first_tau_s` after it, 30 Hz) whose
    /// calibration reads heights `scale` times too large; each frame's
    /// height is the mean over its exposure of the part the ball was out of
    /// the tube for (the centroid of its streak), plus a small wobble.
    fn view(
        m: &BallModel,
        v0: f64,
        t_launch_s: f64,
        first_tau_s: f64,
        scale: f64,
        exposure_s: f64,
    ) -> ViewTrack {
        let period = 1.0 / 30.0;
        let mut points = Vec::new();
        let mut lateral_m = Vec::new();
        for i in 0..60u64 {
            let tau = first_tau_s + i as f64 * period;
            let samples: Vec<f64> = (0..64)
                .map(|k| tau - 0.5 * exposure_s + (k as f64 + 0.5) / 64.0 * exposure_s)
                .filter(|t| *t >= 0.0)
                .map(|t| m.vertical_state(v0, t).0)
                .collect();
            let h = samples.iter().sum::<f64>() / samples.len() as f64;
            if h < -0.05 {
                break;
            }
            let wobble = 1e-3 * ((i as f64) * 1.7).sin();
            points.push(TrackPoint {
                index: i,
                t_s: t_launch_s + tau,
                height_m: scale * h + wobble,
                row_delay_s: 0.0,
            });
            lateral_m.push(0.002 * tau);
        }
        ViewTrack {
            points,
            lateral_m,
            clock: None,
            exposure_s,
        }
    }

    #[test]
    fn the_joint_fit_leaves_out_frames_exposed_before_the_launch() {
        let m = BallModel::new(0.0027, 0.040, 0.45, 1.2, 9.807);
        let v0 = 6.7;
        let exposure = 0.008;
        // The first camera's first frame began its exposure 1 ms before
        // the ball left the tube: its streak's centroid is ~3 mm above
        // where the ball was at mid-exposure, within the heights' scatter.
        let a = view(&m, v0, 0.3, 0.003, 1.01, exposure);
        let b = view(&m, v0, 0.55, 0.0175, 0.99, exposure);
        let fit = fit_two_views(&m, &a, &b, &FitOptions::default()).unwrap();
        let rel = (fit.v0_mps - v0) / v0;
        assert!(rel.abs() < 5e-4, "v0 {} ({rel:+e})", fit.v0_mps);
        assert_eq!(
            fit.joint_points_used,
            [a.points.len() - 1, b.points.len()],
            "{fit:?}"
        );
        assert!((fit.height_scales[0] - 1.01).abs() < 1e-3, "{fit:?}");
        assert!((fit.height_scales[1] - 0.99).abs() < 1e-3, "{fit:?}");
        // Taken as a whole frame, the partial streak pulls v0 off.
        let whole = ViewTrack {
            exposure_s: 0.0,
            ..a.clone()
        };
        let biased = fit_two_views(&m, &whole, &b, &FitOptions::default()).unwrap();
        let rel_biased = (biased.v0_mps - v0) / v0;
        assert_eq!(biased.joint_points_used[0], a.points.len());
        assert!(
            rel_biased.abs() > 2.0 * rel.abs(),
            "{rel_biased:+e} vs {rel:+e}"
        );
    }

    /// A ball spinning about a horizontal axis is pushed sideways by its
    /// vertical speed (Magnus, at a launch's spin rates): one way up, the
    /// other down. Integrated with the drag on its sideways speed, the
    /// sideways fit finds that push and reads the ball where it will be
    /// 0.2 s past its last point; the drift alone would be centimetres off.
    #[test]
    fn the_sideways_fit_takes_the_spins_lift() {
        let m = BallModel::new(0.0027, 0.040, 0.45, 1.2, 9.807);
        let (v0, vx0, kappa) = (6.7, 0.05, 0.04);
        let dt = 1e-4;
        let (mut t, mut x, mut vx) = (0.0, 0.0, vx0);
        let (mut taus, mut xs) = (Vec::new(), Vec::new());
        let mut next_frame = 0.01;
        let last_point_s = 1.0;
        let mut truth_later = None;
        while t < last_point_s + 0.2 {
            let (_, vz) = m.vertical_state(v0, t);
            let speed = vz.hypot(vx);
            let ax = kappa * vz - m.k_per_m * speed * vx;
            x += vx * dt;
            vx += ax * dt;
            t += dt;
            if t >= next_frame && t <= last_point_s {
                taus.push(t);
                // A camera 2 mm off the launch point, rolled 3 mrad.
                xs.push(x + 0.002 + 0.003 * m.vertical_state(v0, t).0);
                next_frame += 1.0 / 30.0;
            }
            if truth_later.is_none() && t >= last_point_s + 0.2 {
                truth_later = Some(x);
            }
        }
        let truth_later = truth_later.unwrap_or(x);
        let fit = fit_lateral(&m, v0, &taus, &xs).unwrap();
        assert!((fit.lift_per_s - kappa).abs() < 0.1 * kappa, "{fit:?}");
        let (read, _) = fit.at(&m, v0, last_point_s + 0.2);
        assert!(
            (read - truth_later).abs() < 1e-3,
            "read {read} against {truth_later}"
        );
        let drift_only = LateralFit {
            lift_per_s: 0.0,
            ..fit
        };
        let (off, _) = drift_only.at(&m, v0, last_point_s + 0.2);
        assert!(
            (off - truth_later).abs() > 5e-3,
            "the lift moves it only {}",
            off - truth_later
        );
        // A track too short to tell the lift from the drift leaves it out.
        let short = fit_lateral(
            &m,
            v0,
            &taus[..LIFT_MIN_POINTS - 1],
            &xs[..LIFT_MIN_POINTS - 1],
        )
        .unwrap();
        assert!(short.lift_per_s.abs() < 1e-9, "{short:?}");
    }
}
