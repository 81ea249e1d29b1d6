//! The drag-model fit of one track by Levenberg–Marquardt: the first
//! guess, the outlier rounds, the covariance and the strike prediction.

use super::{median, TimestampModel};
use crate::model::ball::BallModel;
use crate::vision::VisionError;
use nalgebra::{Matrix2, Matrix4, Vector2, Vector4};
use serde::Serialize;

/// One measured ball height.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TrackPoint {
    pub index: u64,
    /// The frame's stamp as the source gave it.
    pub t_s: f64,
    pub height_m: f64,
    /// With a rolling shutter, how much after its frame's middle row the
    /// point's row was exposed, s ([`crate::profile::Camera::row_delay_s`]).
    pub row_delay_s: f64,
}

impl TrackPoint {
    /// When the ball was where the point has it: its frame's time on the
    /// steady frame clock (the stamp without one), plus its row's delay.
    pub fn time_on(&self, clock: Option<&TimestampModel>) -> f64 {
        clock.map_or(self.t_s, |c| c.time_s(self.index, self.t_s)) + self.row_delay_s
    }
}

/// Fit settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FitOptions {
    /// Reject points whose residual exceeds this many robust σ.
    pub outlier_sigma: f64,
    /// The robust σ never goes below this (the detector's own noise), metres.
    pub sigma_floor_m: f64,
    pub min_points: usize,
    pub max_rounds: usize,
    /// The strike zone's height above the launch point, for the prediction.
    pub strike_height_m: Option<f64>,
    /// Fit the ball's drift along the camera's line of sight from the
    /// perspective it puts into the track (one camera); `None`: the ball
    /// is taken to stay in the launch plane.
    pub perspective: Option<Perspective>,
}

/// A fitted line-of-sight drift further than this many of the launcher's σ
/// from the mean is refused (the track is not a launch the model fits).
pub const BEYOND_PLAUSIBLE_SIGMAS: f64 = 5.0;

/// Where the camera is, for the perspective term: a ball `b` metres
/// beyond the launch plane at height `h` is seen on the plane at
/// `center_height_m + (h − center_height_m)·D/(D + b)`, D = `distance_m`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Perspective {
    /// The camera's distance from the launch plane, m.
    pub distance_m: f64,
    /// The camera's height above the launch point, m.
    pub center_height_m: f64,
    /// The launcher's spread of sideways launch speed along the line of
    /// sight (one σ), m/s, about `beyond_speed_mean_mps`: the fit's prior
    /// on the drift, which the track's perspective sharpens.
    pub beyond_speed_sigma_mps: f64,
    pub beyond_speed_mean_mps: f64,
    /// One σ of a detection's height, m: the weight of the points against
    /// that prior (the detector's noise, not the fit's residual, which
    /// also holds the calibration's errors: those are the same for every
    /// launch, and a learned mean takes them out).
    pub point_sigma_m: f64,
    /// Balls differ in drag (seams, dents, wear): one σ of a ball's own
    /// drag about the profile's, relative. Fitted with the drift under that
    /// prior, since a ball of more drag bends its track much as a drift
    /// towards the camera does; 0 holds every ball to the profile's drag.
    pub drag_spread_sigma: f64,
}

/// The ball's drift along the camera's line of sight, from perspective.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct BeyondFit {
    /// Sideways launch speed away from the camera (towards it when
    /// negative), m/s; the drift decays with drag as the sideways drift does.
    pub speed_mps: f64,
    pub speed_sigma_mps: f64,
    /// This ball's drag against the profile's, relative (0 when held).
    pub drag_scale: f64,
}

impl BeyondFit {
    /// The drift beyond the launch plane `tau_s` after the launch and its
    /// rate, (m, m/s), for a launch at `v0_mps`.
    pub fn at(&self, m: &BallModel, v0_mps: f64, tau_s: f64) -> (f64, f64) {
        let (u, du) = drift_per_speed(m, v0_mps, tau_s);
        (self.speed_mps * u, self.speed_mps * du)
    }
}

/// A sideways launch speed's drift per m/s `tau_s` after the launch, and
/// its rate: ∫ exp(−k·path) dτ, the sideways speed decaying with the path
/// flown (trapezoids of at most 5 ms).
pub fn drift_per_speed(m: &BallModel, v0_mps: f64, tau_s: f64) -> (f64, f64) {
    let apex_m = m.apex_height_m(v0_mps);
    let decay = |tau: f64| {
        let (h, v) = m.vertical_state(v0_mps, tau);
        let path = if v >= 0.0 { h } else { 2.0 * apex_m - h };
        (-m.k_per_m * path).exp()
    };
    if !(tau_s.is_finite() && tau_s > 0.0) {
        return (0.0, 1.0);
    }
    let n = (tau_s / 0.005).ceil().max(1.0) as usize;
    let dt = tau_s / n as f64;
    let mut sum = 0.5 * (decay(0.0) + decay(tau_s));
    for i in 1..n {
        sum += decay(i as f64 * dt);
    }
    (sum * dt, decay(tau_s))
}

/// [`drift_per_speed`]'s drift for many times after one launch, in one
/// pass: the integral is carried from one time to the next on the same
/// 5 ms grid (times at or before the launch drift 0). A track's points
/// otherwise each integrate from the launch.
pub fn drifts_per_speed(m: &BallModel, v0_mps: f64, taus_s: &[f64]) -> Vec<f64> {
    const STEP_S: f64 = 0.005;
    let apex_m = m.apex_height_m(v0_mps);
    let decay = |tau: f64| {
        let (h, v) = m.vertical_state(v0_mps, tau);
        let path = if v >= 0.0 { h } else { 2.0 * apex_m - h };
        (-m.k_per_m * path).exp()
    };
    let mut order: Vec<usize> = (0..taus_s.len())
        .filter(|&i| taus_s[i].is_finite() && taus_s[i] > 0.0)
        .collect();
    order.sort_by(|&a, &b| taus_s[a].total_cmp(&taus_s[b]));
    let mut out = vec![0.0; taus_s.len()];
    // ∫₀^grid decay, and decay at the grid point.
    let (mut grid_s, mut acc, mut at_grid) = (0.0, 0.0, decay(0.0));
    for i in order {
        let tau = taus_s[i];
        while grid_s + STEP_S <= tau {
            let next = decay(grid_s + STEP_S);
            acc += 0.5 * (at_grid + next) * STEP_S;
            grid_s += STEP_S;
            at_grid = next;
        }
        out[i] = acc + 0.5 * (at_grid + decay(tau)) * (tau - grid_s);
    }
    out
}

impl Default for FitOptions {
    fn default() -> Self {
        Self {
            outlier_sigma: 3.0,
            sigma_floor_m: 0.002,
            min_points: 5,
            max_rounds: 10,
            strike_height_m: None,
            perspective: None,
        }
    }
}

/// When and how fast the fitted ball falls through the strike zone.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct StrikePrediction {
    pub height_m: f64,
    /// Same clock as the frame times.
    pub time_s: f64,
    pub time_sigma_s: f64,
    pub speed_mps: f64,
}

/// A fitted launch.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LaunchFit {
    pub v0_mps: f64,
    pub v0_sigma_mps: f64,
    /// Launch time on the frames' clock (it includes the camera's latency).
    pub t_launch_s: f64,
    pub t_launch_sigma_s: f64,
    /// Correlation of the v0 and t_launch estimates.
    pub correlation: f64,
    pub residual_rms_m: f64,
    pub points_used: usize,
    /// Frame indices rejected as outliers.
    pub outliers: Vec<u64>,
    pub apex_time_s: f64,
    pub apex_height_m: f64,
    pub strike: Option<StrikePrediction>,
    /// Whether the frame times came from the steady clock (true) or the raw stamps.
    pub steady_clock: bool,
    pub iterations: usize,
    /// The drift along the line of sight, when the fit was asked for it
    /// ([`FitOptions::perspective`]).
    pub beyond: Option<BeyondFit>,
}

pub(super) fn height_at(m: &BallModel, v0: f64, tau: f64) -> f64 {
    if tau < 0.0 {
        v0 * tau
    } else {
        m.vertical_state(v0, tau).0
    }
}

/// [`height_at`], its derivative with respect to v0 and the velocity
/// (its derivative with respect to time), in one evaluation.
fn height_partials_at(m: &BallModel, v0: f64, tau: f64) -> (f64, f64, f64) {
    if tau < 0.0 {
        (v0 * tau, tau, v0)
    } else {
        let (h, v, dh_dv0) = m.vertical_state_dv0(v0, tau);
        (h, dh_dv0, v)
    }
}

struct Solution {
    p: Vector2<f64>,
    jtj: Matrix2<f64>,
    rss: f64,
    iterations: usize,
}

/// Residuals h_i − y(v0, t_i − t_launch) and their Jacobian over `sel`.
fn residuals(
    m: &BallModel,
    t: &[f64],
    h: &[f64],
    sel: &[bool],
    p: &Vector2<f64>,
) -> (f64, Matrix2<f64>, Vector2<f64>) {
    let (v0, tl) = (p[0], p[1]);
    let mut rss = 0.0;
    let mut jtj = Matrix2::zeros();
    let mut jtr = Vector2::zeros();
    for i in 0..t.len() {
        if !sel[i] {
            continue;
        }
        let (y, dy_dv0, v) = height_partials_at(m, v0, t[i] - tl);
        let r = h[i] - y;
        let j = Vector2::new(-dy_dv0, v);
        rss += r * r;
        jtj += j * j.transpose();
        jtr += j * r;
    }
    (rss, jtj, jtr)
}

fn rss_only(m: &BallModel, t: &[f64], h: &[f64], sel: &[bool], p: &Vector2<f64>) -> f64 {
    (0..t.len())
        .filter(|&i| sel[i])
        .map(|i| (h[i] - height_at(m, p[0], t[i] - p[1])).powi(2))
        .sum()
}

fn levenberg_marquardt(
    m: &BallModel,
    t: &[f64],
    h: &[f64],
    sel: &[bool],
    p0: Vector2<f64>,
) -> Result<Solution, VisionError> {
    let mut p = p0;
    let (mut rss, mut jtj, mut jtr) = residuals(m, t, h, sel, &p);
    let mut lambda = 1e-3;
    let mut iterations = 0;
    for it in 0..200 {
        iterations = it + 1;
        let mut damped = jtj;
        for k in 0..2 {
            damped[(k, k)] += lambda * jtj[(k, k)].max(1e-12);
        }
        let Some(step) = damped.lu().solve(&(-jtr)) else {
            lambda *= 10.0;
            continue;
        };
        let mut cand = p + step;
        cand[0] = cand[0].max(0.05);
        let c_rss = rss_only(m, t, h, sel, &cand);
        if c_rss.is_finite() && c_rss <= rss {
            let small = (cand - p).abs();
            p = cand;
            let r = residuals(m, t, h, sel, &p);
            rss = r.0;
            jtj = r.1;
            jtr = r.2;
            lambda = (lambda / 3.0).max(1e-12);
            if small[0] < 1e-10 * p[0].abs().max(1.0) && small[1] < 1e-12 {
                break;
            }
        } else {
            lambda *= 4.0;
            if lambda > 1e12 {
                break;
            }
        }
    }
    if !(rss.is_finite() && p.iter().all(|v| v.is_finite())) {
        return Err(VisionError::Fit("the fit diverged".into()));
    }
    Ok(Solution {
        p,
        jtj,
        rss,
        iterations,
    })
}

/// A first guess from a parabola through the points (apex → v0 by E13).
fn initial_guess(m: &BallModel, t: &[f64], h: &[f64], sel: &[bool]) -> Vector2<f64> {
    let pts: Vec<(f64, f64)> = (0..t.len())
        .filter(|&i| sel[i])
        .map(|i| (t[i], h[i]))
        .collect();
    let from_apex = |t_apex: f64, h_apex: f64| {
        let v0 = if m.k_per_m > 0.0 {
            let vt = m.terminal_speed_mps();
            vt * ((2.0 * m.k_per_m * h_apex).exp_m1()).max(0.0).sqrt()
        } else {
            (2.0 * m.gravity_mps2 * h_apex.max(0.0)).sqrt()
        }
        .clamp(0.5, 50.0);
        Vector2::new(v0, t_apex - m.apex_time_s(v0))
    };
    // Least squares h = a + b·τ + c·τ², τ about the mean time.
    let n = pts.len() as f64;
    let tm = pts.iter().map(|p| p.0).sum::<f64>() / n.max(1.0);
    let mut ata = nalgebra::Matrix3::<f64>::zeros();
    let mut atb = nalgebra::Vector3::<f64>::zeros();
    for &(ti, hi) in &pts {
        let x = ti - tm;
        let row = nalgebra::Vector3::new(1.0, x, x * x);
        ata += row * row.transpose();
        atb += row * hi;
    }
    if let Some(c) = ata.lu().solve(&atb) {
        if c[2] < -0.5 {
            let x_apex = -c[1] / (2.0 * c[2]);
            let h_apex = c[0] + c[1] * x_apex + c[2] * x_apex * x_apex;
            if h_apex > 0.0 && h_apex.is_finite() {
                return from_apex(tm + x_apex, h_apex);
            }
        }
    }
    let (t_hi, h_hi) =
        pts.iter().copied().fold(
            (tm, f64::NEG_INFINITY),
            |a, b| if b.1 > a.1 { b } else { a },
        );
    from_apex(t_hi, h_hi.max(0.05))
}

/// Fit the drag model to `(time, height)` points.
pub fn fit_heights(
    m: &BallModel,
    t: &[f64],
    h: &[f64],
    opts: &FitOptions,
) -> Result<(HeightFit, Vec<bool>), VisionError> {
    let n = t.len();
    if n != h.len() {
        return Err(VisionError::Fit(
            "times and heights differ in length".into(),
        ));
    }
    let min_points = opts.min_points.max(3);
    if n < min_points {
        return Err(VisionError::Fit(format!(
            "{n} points; at least {min_points} are needed"
        )));
    }
    if t.iter().chain(h.iter()).any(|v| !v.is_finite()) {
        return Err(VisionError::Fit("times and heights must be finite".into()));
    }
    let mut sel = vec![true; n];
    let mut sol = levenberg_marquardt(m, t, h, &sel, initial_guess(m, t, h, &sel))?;
    let mut total_iterations = sol.iterations;
    for _ in 0..opts.max_rounds {
        let res: Vec<f64> = (0..n)
            .map(|i| h[i] - height_at(m, sol.p[0], t[i] - sol.p[1]))
            .collect();
        let mut abs_in: Vec<f64> = (0..n).filter(|&i| sel[i]).map(|i| res[i].abs()).collect();
        let sigma = (1.4826 * median(&mut abs_in)).max(opts.sigma_floor_m);
        let new_sel: Vec<bool> = res
            .iter()
            .map(|r| r.abs() <= opts.outlier_sigma * sigma)
            .collect();
        if new_sel.iter().filter(|s| **s).count() < min_points || new_sel == sel {
            break;
        }
        sel = new_sel;
        // Restart from a fresh guess on the cleaned points as well as from the
        // current solution; keep the better.
        let a = levenberg_marquardt(m, t, h, &sel, sol.p)?;
        let b = levenberg_marquardt(m, t, h, &sel, initial_guess(m, t, h, &sel))?;
        total_iterations += a.iterations + b.iterations;
        sol = if b.rss < a.rss { b } else { a };
    }
    Ok((
        HeightFit {
            v0_mps: sol.p[0],
            t_launch_s: sol.p[1],
            jtj: sol.jtj,
            rss: sol.rss,
            iterations: total_iterations,
        },
        sel,
    ))
}

/// The bare result of [`fit_heights`].
#[derive(Debug, Clone, Copy)]
pub struct HeightFit {
    pub v0_mps: f64,
    pub t_launch_s: f64,
    jtj: Matrix2<f64>,
    rss: f64,
    pub iterations: usize,
}

/// `m` for a ball whose drag is `1 + scale` times the profile's.
pub fn with_drag_scale(m: &BallModel, scale: f64) -> BallModel {
    BallModel {
        k_per_m: m.k_per_m * (1.0 + scale),
        ..*m
    }
}

/// The heights the camera sees on the launch plane of a ball launched at
/// `p = (v0, t_launch, beyond speed, drag scale)`: perspective about the
/// camera's height, the drift per m/s `u` precomputed per point.
fn seen_height(m: &BallModel, c: &Perspective, p: &Vector4<f64>, t: f64, u: f64) -> f64 {
    let h = height_at(&with_drag_scale(m, p[3]), p[0], t - p[1]);
    c.center_height_m + (h - c.center_height_m) * c.distance_m / (c.distance_m + p[2] * u)
}

/// The step the drag scale's derivative is taken over.
const DRAG_SCALE_STEP: f64 = 1e-4;

/// Refine `(v0, t_launch)` jointly with the drift along the line of sight
/// and the ball's own drag (Levenberg–Marquardt on the selected points,
/// from the in-plane fit), each held by a prior: the drift to the
/// launcher's spread, the drag to the balls' (`drag_spread_sigma`; held at
/// the profile's when 0). A prior is one more residual, the parameter in
/// units of its σ times the points' own σ (`point_sigma_m`). Returns the
/// parameters, JᵀJ and the residual sum of squares of the points alone.
fn fit_beyond(
    m: &BallModel,
    c: &Perspective,
    t: &[f64],
    h: &[f64],
    sel: &[bool],
    u: &[f64],
    start: Vector2<f64>,
) -> Option<(Vector4<f64>, Matrix4<f64>, f64)> {
    let prior_gain = c.point_sigma_m.max(1e-6) / c.beyond_speed_sigma_mps.max(1e-9);
    let mean = c.beyond_speed_mean_mps;
    // A drag held (σ 0) keeps a zero derivative and a unit prior: its step
    // is always 0.
    let free_drag = c.drag_spread_sigma > 0.0;
    let drag_gain = if free_drag {
        c.point_sigma_m.max(1e-6) / c.drag_spread_sigma
    } else {
        1.0
    };
    let idx: Vec<usize> = (0..t.len()).filter(|&i| sel[i]).collect();
    let eval = |p: &Vector4<f64>| -> (f64, Matrix4<f64>, Vector4<f64>) {
        let mut rss = 0.0;
        let mut jtj = Matrix4::zeros();
        let mut jtr = Vector4::zeros();
        let ball = with_drag_scale(m, p[3]);
        let (up, down) = (
            with_drag_scale(m, p[3] + DRAG_SCALE_STEP),
            with_drag_scale(m, p[3] - DRAG_SCALE_STEP),
        );
        for &i in &idx {
            // seen = hc + (h − hc)·s with s = D / (D + b·u); ∂h/∂t_launch
            // is −v.
            let scale = c.distance_m / (c.distance_m + p[2] * u[i]);
            let tau = t[i] - p[1];
            let (h0, dh_dv0, v) = height_partials_at(&ball, p[0], tau);
            let dh_ds = if free_drag {
                (height_at(&up, p[0], tau) - height_at(&down, p[0], tau)) / (2.0 * DRAG_SCALE_STEP)
            } else {
                0.0
            };
            let r = h[i] - (c.center_height_m + (h0 - c.center_height_m) * scale);
            let j = Vector4::new(
                -dh_dv0 * scale,
                v * scale,
                (h0 - c.center_height_m) * scale * scale * u[i] / c.distance_m,
                -dh_ds * scale,
            );
            rss += r * r;
            jtj += j * j.transpose();
            jtr += j * r;
        }
        // The priors: residual −gain·(x − its mean), model derivative gain.
        let jp = Vector4::new(0.0, 0.0, prior_gain, 0.0);
        jtj += jp * jp.transpose();
        jtr += jp * (-prior_gain * (p[2] - mean));
        let jd = Vector4::new(0.0, 0.0, 0.0, drag_gain);
        jtj += jd * jd.transpose();
        jtr += jd * (-drag_gain * p[3]);
        (rss, jtj, jtr)
    };
    let objective = |rss: f64, p: &Vector4<f64>| {
        rss + (prior_gain * (p[2] - mean)).powi(2) + (drag_gain * p[3]).powi(2)
    };
    let mut p = Vector4::new(start[0], start[1], mean, 0.0);
    let (mut rss, mut jtj, mut jtr) = eval(&p);
    let mut lambda = 1e-3;
    for _ in 0..100 {
        let mut damped = jtj;
        for k in 0..4 {
            damped[(k, k)] += lambda * jtj[(k, k)].max(1e-12);
        }
        let Some(step) = damped.lu().solve(&(-jtr)) else {
            lambda *= 10.0;
            continue;
        };
        let cand = p + step;
        let (c_rss, c_jtj, c_jtr) = eval(&cand);
        if c_rss.is_finite() && objective(c_rss, &cand) <= objective(rss, &p) {
            let done = step[0].abs() < 1e-10 * p[0].abs().max(1.0)
                && step[1].abs() < 1e-12
                && step[2].abs() < 1e-9
                && step[3].abs() < 1e-9;
            (p, rss, jtj, jtr) = (cand, c_rss, c_jtj, c_jtr);
            lambda = (lambda / 3.0).max(1e-12);
            if done {
                break;
            }
        } else {
            lambda *= 4.0;
            if lambda > 1e12 {
                break;
            }
        }
    }
    (rss.is_finite() && p.iter().all(|v| v.is_finite())).then_some((p, jtj, rss))
}

/// Fit a track: frame times through `clock` (when given), outliers
/// rejected, uncertainties from the covariance, the strike predicted.
pub fn fit_track(
    m: &BallModel,
    points: &[TrackPoint],
    clock: Option<&TimestampModel>,
    opts: &FitOptions,
) -> Result<LaunchFit, VisionError> {
    let t: Vec<f64> = points.iter().map(|p| p.time_on(clock)).collect();
    let h: Vec<f64> = points.iter().map(|p| p.height_m).collect();
    let (sol, sel) = fit_heights(m, &t, &h, opts)?;
    let used = sel.iter().filter(|s| **s).count();
    let dof = used.saturating_sub(2).max(1) as f64;
    let s2 = sol.rss / dof;
    let cov = sol.jtj.try_inverse().map(|c| c * s2).ok_or_else(|| {
        VisionError::Fit("the track does not determine v0 and t_launch (singular)".into())
    })?;
    let (mut v0, mut tl) = (sol.v0_mps, sol.t_launch_s);
    let mut cov = cov;
    let mut rss = sol.rss;
    let mut beyond = None;
    // With enough points past the apex for the perspective's signature,
    // the drift along the line of sight is fitted with v0 and t_launch.
    let mut sel = sel;
    let mut used = used;
    if let Some(c) = opts.perspective.filter(|_| used > 3) {
        // The in-plane fit's outlier rounds judged the points by a model
        // blind to perspective (whose signature grows to several mm late
        // in the track): the points are judged again by this one, from all.
        let mut sel3 = vec![true; t.len()];
        // The drift per m/s hardly depends on v0 and t_launch within the
        // fit's range: taken at the in-plane fit's.
        let taus: Vec<f64> = t.iter().map(|ti| ti - tl).collect();
        let u = drifts_per_speed(m, v0, &taus);
        let mut found = fit_beyond(m, &c, &t, &h, &sel3, &u, Vector2::new(v0, tl));
        for _ in 0..opts.max_rounds {
            let Some((p, _, _)) = found else { break };
            let res: Vec<f64> = t
                .iter()
                .zip(&h)
                .zip(&u)
                .map(|((&ti, &hi), &ui)| hi - seen_height(m, &c, &p, ti, ui))
                .collect();
            let mut abs_in: Vec<f64> = (0..t.len())
                .filter(|&i| sel3[i])
                .map(|i| res[i].abs())
                .collect();
            let sigma = (1.4826 * median(&mut abs_in)).max(opts.sigma_floor_m);
            let next: Vec<bool> = res
                .iter()
                .map(|r| r.abs() <= opts.outlier_sigma * sigma)
                .collect();
            if next == sel3 || next.iter().filter(|s| **s).count() < opts.min_points.max(4) {
                break;
            }
            sel3 = next;
            found = fit_beyond(m, &c, &t, &h, &sel3, &u, Vector2::new(v0, tl));
        }
        if let Some((p, jtj, b_rss)) = found {
            // The covariance from the points' stated σ (the prior is in
            // JᵀJ in the same units).
            // A drift beyond 5 σ of the launcher's spread is no launch of
            // this launcher: a track the model does not fit (a lost ball,
            // a wrong point). The in-plane fit stands.
            let plausible = (p[2] - c.beyond_speed_mean_mps).abs()
                <= BEYOND_PLAUSIBLE_SIGMAS * c.beyond_speed_sigma_mps;
            let c3 = jtj
                .try_inverse()
                .map(|j| j * c.point_sigma_m.powi(2))
                .filter(|_| plausible);
            if let Some(c3) = c3 {
                v0 = p[0];
                tl = p[1];
                rss = b_rss;
                cov = c3.fixed_view::<2, 2>(0, 0).into_owned();
                used = sel3.iter().filter(|s| **s).count();
                sel = sel3;
                beyond = Some(BeyondFit {
                    speed_mps: p[2],
                    speed_sigma_mps: c3[(2, 2)].max(0.0).sqrt(),
                    drag_scale: p[3],
                });
            }
        }
    }
    // On the steady clock, the clock line's own error moves every frame time
    // (an offset error shifts them all; a period error stretches them about
    // the track): propagate both into (v0, t_launch).
    let clock_cov = match clock {
        Some(c) if c.steady => {
            let mid = points.iter().map(|p| p.index as f64).sum::<f64>() / points.len() as f64;
            let cc = c.covariance_at(mid);
            let dp = cc[(1, 1)].sqrt().max(1e-9);
            let idx: Vec<f64> = points.iter().map(|p| p.index as f64 - mid).collect();
            let shifted = |sign: f64| -> Result<Vector2<f64>, VisionError> {
                let ts: Vec<f64> = t
                    .iter()
                    .zip(&idx)
                    .map(|(ti, di)| ti + sign * dp * di)
                    .collect();
                Ok(levenberg_marquardt(m, &ts, &h, &sel, Vector2::new(v0, tl))?.p)
            };
            let d = (shifted(1.0)? - shifted(-1.0)?) / (2.0 * dp);
            let g = Matrix2::new(0.0, d[0], 1.0, d[1]);
            g * cc * g.transpose()
        }
        _ => Matrix2::zeros(),
    };
    let total = cov + clock_cov;
    let v0_sigma = total[(0, 0)].max(0.0).sqrt();
    let tl_sigma = total[(1, 1)].max(0.0).sqrt();
    let correlation = if total[(0, 0)] > 0.0 && total[(1, 1)] > 0.0 {
        total[(0, 1)] / (total[(0, 0)] * total[(1, 1)]).sqrt()
    } else {
        0.0
    };
    // The ball's own drag, where the fit found it.
    let ball = with_drag_scale(m, beyond.map_or(0.0, |b| b.drag_scale));
    let m = &ball;
    let strike = match opts.strike_height_m {
        Some(zone) => match m.predict(v0, zone) {
            Ok(p) => {
                let dv = 1e-6 * v0.max(1.0);
                let dt_dv0 = match (m.predict(v0 + dv, zone), m.predict(v0 - dv, zone)) {
                    (Ok(a), Ok(b)) => (a.strike_time_s - b.strike_time_s) / (2.0 * dv),
                    _ => 0.0,
                };
                let g = Vector2::new(dt_dv0, 1.0);
                let var = (g.transpose() * total * g)[(0, 0)];
                Some(StrikePrediction {
                    height_m: zone,
                    time_s: tl + p.strike_time_s,
                    time_sigma_s: var.max(0.0).sqrt(),
                    speed_mps: p.strike_speed_mps,
                })
            }
            Err(_) => None,
        },
        None => None,
    };
    Ok(LaunchFit {
        v0_mps: v0,
        v0_sigma_mps: v0_sigma,
        t_launch_s: tl,
        t_launch_sigma_s: tl_sigma,
        correlation,
        residual_rms_m: (rss / used.max(1) as f64).sqrt(),
        points_used: used,
        outliers: points
            .iter()
            .zip(sel.iter())
            .filter(|(_, s)| !**s)
            .map(|(p, _)| p.index)
            .collect(),
        apex_time_s: tl + m.apex_time_s(v0),
        apex_height_m: m.apex_height_m(v0),
        strike,
        steady_clock: clock.is_some_and(|c| c.steady),
        iterations: sol.iterations,
        beyond,
    })
}
