//! Joint fits over several tracked launches: the ball's drag (and the
//! height scale) and the camera's latency.

use super::fit::height_at;
use super::{fit_heights, FitOptions, TimestampModel, TrackPoint};
use crate::model::ball::BallModel;
use crate::vision::VisionError;
use serde::Serialize;

/// The ball's drag fitted from whole tracked flights: one drag constant k
/// shared by every launch, each launch keeping its own v0 and launch time;
/// optionally also the calibration's height scale, with gravity as the ruler.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct DragFit {
    /// k = ρ·C·A / (2m), 1/m.
    pub k_per_m: f64,
    pub k_sigma_per_m: f64,
    /// Measured heights ÷ true heights (1 when not fitted).
    pub height_scale: f64,
    pub height_scale_sigma: f64,
    pub launches_used: usize,
    pub points_used: usize,
    pub residual_rms_m: f64,
}

/// Fit the drag constant (and, with `fit_scale`, the height scale) to
/// several tracks, frame times through each one's clock when given: heights
/// h = s·y(v0_i, t − t0_i; k). Gravity is known, so the curvature of every
/// track measures the height scale; drag bends the rise and the fall
/// differently, which separates it from the scale. Each track is first
/// fitted with `model`'s drag to reject its outliers; then all parameters
/// are fitted at once by Levenberg–Marquardt.
pub fn fit_drag(
    model: &BallModel,
    tracks: &[(Vec<TrackPoint>, Option<TimestampModel>)],
    opts: &FitOptions,
    fit_scale: bool,
) -> Result<DragFit, VisionError> {
    use nalgebra::DVector;
    let mut data: Vec<(Vec<f64>, Vec<f64>, f64, f64)> = Vec::new();
    for (points, clock) in tracks {
        let t: Vec<f64> = points.iter().map(|p| p.time_on(clock.as_ref())).collect();
        let h: Vec<f64> = points.iter().map(|p| p.height_m).collect();
        if let Ok((fit, sel)) = fit_heights(model, &t, &h, opts) {
            let (t, h): (Vec<f64>, Vec<f64>) = t
                .iter()
                .zip(&h)
                .zip(&sel)
                .filter(|(_, s)| **s)
                .map(|((t, h), _)| (*t, *h))
                .unzip();
            data.push((t, h, fit.v0_mps, fit.t_launch_s));
        }
    }
    if data.is_empty() {
        return Err(VisionError::Fit("no track could be fitted".into()));
    }
    let n_pts: usize = data.iter().map(|d| d.0.len()).sum();
    let base = 2;
    let n_par = base + 2 * data.len();
    let mut x = DVector::zeros(n_par);
    x[0] = model.k_per_m.max(1e-3);
    x[1] = 1.0;
    for (i, d) in data.iter().enumerate() {
        x[base + 2 * i] = d.2;
        x[base + 2 * i + 1] = d.3;
    }
    let residuals = |x: &DVector<f64>| -> DVector<f64> {
        let m = BallModel {
            k_per_m: x[0].max(0.0),
            ..*model
        };
        let scale = if fit_scale { x[1] } else { 1.0 };
        let mut r = DVector::zeros(n_pts);
        let mut k = 0;
        for (i, (t, h, _, _)) in data.iter().enumerate() {
            let (v0, t0) = (x[base + 2 * i], x[base + 2 * i + 1]);
            for (ti, hi) in t.iter().zip(h) {
                r[k] = hi - scale * height_at(&m, v0, ti - t0);
                k += 1;
            }
        }
        r
    };
    let (x, r, j) = dense_lm(x, &residuals);
    let rss = r.norm_squared();
    let dof = n_pts.saturating_sub(n_par).max(1) as f64;
    // Without the scale its column is zero: leave it out of the covariance.
    let keep: Vec<usize> = (0..n_par).filter(|&c| fit_scale || c != 1).collect();
    let j = j.select_columns(keep.iter());
    let cov = (j.transpose() * &j).try_inverse().ok_or_else(|| {
        VisionError::Fit("the tracks do not determine the drag (singular)".into())
    })? * (rss / dof);
    if !(x[0].is_finite() && x[0] > 0.0) {
        return Err(VisionError::Fit(format!("the drag fit gave k = {}", x[0])));
    }
    Ok(DragFit {
        k_per_m: x[0],
        k_sigma_per_m: cov[(0, 0)].max(0.0).sqrt(),
        height_scale: if fit_scale { x[1] } else { 1.0 },
        height_scale_sigma: if fit_scale {
            cov[(1, 1)].max(0.0).sqrt()
        } else {
            0.0
        },
        launches_used: data.len(),
        points_used: n_pts,
        residual_rms_m: (rss / n_pts.max(1) as f64).sqrt(),
    })
}

/// One tracked launch with the rig's own record of when it fired.
#[derive(Debug, Clone)]
pub struct TimedTrack {
    pub points: Vec<TrackPoint>,
    pub clock: Option<TimestampModel>,
    /// The launch event on the rig's clock.
    pub launch_event_s: f64,
}

/// The camera's latency, fitted to several launches at once.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LatencyFit {
    pub latency_s: f64,
    pub latency_sigma_s: f64,
    /// The spread of the launches' own latency estimates (each launch's
    /// fitted launch time less its event), s.
    pub per_launch_spread_s: f64,
    pub launches_used: usize,
    pub points_used: usize,
    pub residual_rms_m: f64,
}

/// Fit the camera's latency L to several launches whose launch events the
/// rig recorded: heights h = y(v0_i, t − event_i − L), one L shared by
/// every launch, each launch with its own v0; Levenberg–Marquardt on all
/// parameters at once; outliers are those each track's own fit rejects.
///
/// A height offset in the camera's calibration (where it puts the launch
/// point) would be a third unknown, but it is not separable from L by
/// dynamics alone — in a parabola a height shift trades against a time
/// shift, and the launcher's 2 % speed spread gives too little leverage
/// (tried: ±6 ms and ±4 cm from 10 launches) — so it is left to the
/// geometric calibration (the ruler's launch point); what it leaves shows
/// up in L as an effective latency that keeps predicted crossings honest
/// near the launch point's height.
pub fn fit_latency(
    model: &BallModel,
    tracks: &[TimedTrack],
    opts: &FitOptions,
) -> Result<LatencyFit, VisionError> {
    use nalgebra::DVector;
    struct Data {
        t: Vec<f64>,
        h: Vec<f64>,
        event_s: f64,
        v0: f64,
        l0: f64,
    }
    let mut data = Vec::new();
    for tr in tracks {
        let (t, h): (Vec<f64>, Vec<f64>) = tr
            .points
            .iter()
            .map(|p| (p.time_on(tr.clock.as_ref()), p.height_m))
            .unzip();
        if let Ok((fit, sel)) = fit_heights(model, &t, &h, opts) {
            let (t, h) = t
                .iter()
                .zip(&h)
                .zip(&sel)
                .filter(|(_, s)| **s)
                .map(|((t, h), _)| (*t, *h))
                .unzip();
            data.push(Data {
                t,
                h,
                event_s: tr.launch_event_s,
                v0: fit.v0_mps,
                l0: fit.t_launch_s - tr.launch_event_s,
            });
        }
    }
    if data.len() < 2 {
        return Err(VisionError::Fit(format!(
            "{} launch(es) could be fitted; at least 2 are needed",
            data.len()
        )));
    }
    let n_par = 1 + data.len();
    let n_pts: usize = data.iter().map(|d| d.t.len()).sum();
    let mut x = DVector::zeros(n_par);
    x[0] = data.iter().map(|d| d.l0).sum::<f64>() / data.len() as f64;
    for (i, d) in data.iter().enumerate() {
        x[1 + i] = d.v0;
    }
    let residuals = |x: &DVector<f64>| -> DVector<f64> {
        let mut r = DVector::zeros(n_pts);
        let mut k = 0;
        for (i, d) in data.iter().enumerate() {
            for (t, h) in d.t.iter().zip(&d.h) {
                r[k] = h - height_at(model, x[1 + i], t - d.event_s - x[0]);
                k += 1;
            }
        }
        r
    };
    let (x, r, j) = dense_lm(x, &residuals);
    let rss = r.norm_squared();
    let dof = n_pts.saturating_sub(n_par).max(1) as f64;
    let cov = (j.transpose() * &j).try_inverse().ok_or_else(|| {
        VisionError::Fit("the launches do not determine the latency (singular)".into())
    })? * (rss / dof);
    let mean_l0 = data.iter().map(|d| d.l0).sum::<f64>() / data.len() as f64;
    let spread = (data.iter().map(|d| (d.l0 - mean_l0).powi(2)).sum::<f64>()
        / (data.len() as f64 - 1.0).max(1.0))
    .sqrt();
    Ok(LatencyFit {
        latency_s: x[0],
        latency_sigma_s: cov[(0, 0)].max(0.0).sqrt(),
        per_launch_spread_s: spread,
        launches_used: data.len(),
        points_used: n_pts,
        residual_rms_m: (rss / n_pts.max(1) as f64).sqrt(),
    })
}

/// Dense Levenberg–Marquardt with a forward-difference Jacobian, for the
/// calibrations' joint fits (a few dozen parameters). Returns the solution,
/// its residuals and the Jacobian there.
fn dense_lm(
    x0: nalgebra::DVector<f64>,
    residuals: &dyn Fn(&nalgebra::DVector<f64>) -> nalgebra::DVector<f64>,
) -> (
    nalgebra::DVector<f64>,
    nalgebra::DVector<f64>,
    nalgebra::DMatrix<f64>,
) {
    use nalgebra::DMatrix;
    let n_par = x0.len();
    let jacobian = |x: &nalgebra::DVector<f64>, r0: &nalgebra::DVector<f64>| -> DMatrix<f64> {
        let mut j = DMatrix::zeros(r0.len(), n_par);
        for c in 0..n_par {
            let step = 1e-7 * x[c].abs().max(1e-3);
            let mut xp = x.clone();
            xp[c] += step;
            let rp = residuals(&xp);
            j.set_column(c, &((&rp - r0) / step));
        }
        j
    };
    let mut x = x0;
    let mut r = residuals(&x);
    let mut rss = r.norm_squared();
    let mut lambda = 1e-3;
    for _ in 0..100 {
        let j = jacobian(&x, &r);
        let jtj = j.transpose() * &j;
        let jtr = j.transpose() * &r;
        let mut improved = false;
        for _ in 0..20 {
            let mut a = jtj.clone();
            for d in 0..n_par {
                a[(d, d)] *= 1.0 + lambda;
            }
            let Some(step) = a.lu().solve(&(-&jtr)) else {
                lambda *= 10.0;
                continue;
            };
            let xn = &x + &step;
            let rn = residuals(&xn);
            let rssn = rn.norm_squared();
            if rssn.is_finite() && rssn < rss {
                let done = (rss - rssn) < 1e-12 * rss.max(1e-30);
                x = xn;
                r = rn;
                rss = rssn;
                lambda = (lambda / 10.0).max(1e-12);
                improved = !done;
                break;
            }
            lambda *= 10.0;
        }
        if !improved {
            break;
        }
    }
    let j = jacobian(&x, &r);
    (x, r, j)
}
