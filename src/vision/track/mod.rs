//! Launch speed and launch time from a track of ball heights: not two-point
//! differencing (the report's method, at the mercy of a non-real-time host's
//! timestamps) but a nonlinear least-squares fit of the drag model (E9/E10,
//! `BallModel::vertical_state`) to the whole track, rising and falling parts
//! alike, by Levenberg–Marquardt.
//!
//! Unknowns: the launch speed v0 and the launch time t_launch (which also
//! absorbs the camera's latency). Frame times come from a timestamp model: a
//! straight line through (frame index, host stamp) — a steady frame period
//! plus an offset — used instead of the jittery stamps when the stamps'
//! residual against it is small. Outliers are rejected iteratively (residual
//! beyond 3 robust σ, from the median absolute deviation) and the
//! uncertainties come from the fit's covariance. The fit also predicts when
//! and how fast the ball falls through the strike zone (`BallModel::predict`).

mod fit;
mod joint;
#[cfg(test)]
mod tests;
mod tracker;

pub use fit::{
    drift_per_speed, drifts_per_speed, fit_heights, fit_track, with_drag_scale, BeyondFit,
    FitOptions, HeightFit, LaunchFit, Perspective, StrikePrediction, TrackPoint,
};
pub use joint::{fit_drag, fit_latency, DragFit, LatencyFit, TimedTrack};
pub use tracker::{Tracker, CLOCK_WINDOW_FRAMES};

use nalgebra::Matrix2;
use serde::Serialize;

/// A steady frame clock fitted to the host stamps: t = offset + index·period.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TimestampModel {
    pub period_s: f64,
    pub offset_s: f64,
    /// RMS of the stamps (hiccups excluded) about the line.
    pub residual_rms_s: f64,
    /// Stamps more than 4 robust σ off the line (host hiccups).
    pub hiccups: usize,
    pub frames: usize,
    /// True when the line is used for frame times instead of the stamps.
    pub steady: bool,
    /// Mean frame index and Σ(index − mean)² of the stamps used (for the
    /// line's uncertainty).
    pub mean_index: f64,
    pub index_sxx: f64,
    /// One σ of the camera's nominal period, when the period was weighed
    /// against it ([`TimestampModel::with_period_prior`]), s.
    pub period_prior_sigma_s: Option<f64>,
}

/// Stamps whose RMS residual is under this fraction of the period count as steady.
pub const STEADY_FRACTION: f64 = 0.25;

fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

fn line_fit(pts: &[(f64, f64)]) -> Option<(f64, f64)> {
    let n = pts.len() as f64;
    if pts.len() < 2 {
        return None;
    }
    let mx = pts.iter().map(|p| p.0).sum::<f64>() / n;
    let my = pts.iter().map(|p| p.1).sum::<f64>() / n;
    let sxx: f64 = pts.iter().map(|p| (p.0 - mx).powi(2)).sum();
    let sxy: f64 = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    if sxx <= 0.0 {
        return None;
    }
    let slope = sxy / sxx;
    Some((slope, my - slope * mx))
}

impl TimestampModel {
    /// Fit the frame clock to `(index, stamp)` pairs. `None` with fewer than
    /// three frames or a clock that does not go forward.
    pub fn fit(stamps: &[(u64, f64)]) -> Option<Self> {
        let pts: Vec<(f64, f64)> = stamps
            .iter()
            .filter(|s| s.1.is_finite())
            .map(|&(i, t)| (i as f64, t))
            .collect();
        if pts.len() < 3 {
            return None;
        }
        let (p1, o1) = line_fit(&pts)?;
        let mut abs_res: Vec<f64> = pts.iter().map(|p| (p.1 - o1 - p1 * p.0).abs()).collect();
        let sigma = 1.4826 * median(&mut abs_res);
        let keep: Vec<(f64, f64)> = pts
            .iter()
            .copied()
            .filter(|p| sigma <= 0.0 || (p.1 - o1 - p1 * p.0).abs() <= 4.0 * sigma)
            .collect();
        let keep = if keep.len() >= 3 { keep } else { pts.clone() };
        let (period, offset) = line_fit(&keep)?;
        if !(period.is_finite() && period > 0.0) {
            return None;
        }
        let rms = (keep
            .iter()
            .map(|p| (p.1 - offset - period * p.0).powi(2))
            .sum::<f64>()
            / keep.len() as f64)
            .sqrt();
        let hiccups = pts.len() - keep.len();
        let mean_index = keep.iter().map(|p| p.0).sum::<f64>() / keep.len() as f64;
        let index_sxx = keep.iter().map(|p| (p.0 - mean_index).powi(2)).sum::<f64>();
        Some(Self {
            mean_index,
            index_sxx,
            period_s: period,
            offset_s: offset,
            residual_rms_s: rms,
            hiccups,
            frames: pts.len(),
            steady: rms < STEADY_FRACTION * period && hiccups * 10 <= pts.len(),
            period_prior_sigma_s: None,
        })
    }

    /// The period weighed against the camera's nominal one (`nominal_s`,
    /// known to `sigma_s`: a webcam's frame clock comes from its crystal),
    /// the line kept through its stamps' centroid. A short run of jittery
    /// stamps fixes its period poorly; the nominal period holds it.
    pub fn with_period_prior(mut self, nominal_s: f64, sigma_s: f64) -> Self {
        if !(nominal_s.is_finite() && nominal_s > 0.0 && sigma_s.is_finite() && sigma_s > 0.0) {
            return self;
        }
        let fitted_var = self.fitted_period_variance();
        let prior_var = sigma_s * sigma_s;
        let period = if fitted_var.is_finite() && fitted_var > 0.0 {
            (self.period_s / fitted_var + nominal_s / prior_var)
                / (1.0 / fitted_var + 1.0 / prior_var)
        } else {
            nominal_s
        };
        let centre_s = self.offset_s + self.period_s * self.mean_index;
        self.period_s = period;
        self.offset_s = centre_s - period * self.mean_index;
        self.period_prior_sigma_s = Some(sigma_s);
        self
    }

    /// σ² of the residuals, corrected for the line's two parameters.
    fn residual_variance(&self) -> (f64, f64) {
        let n = (self.frames - self.hiccups).max(3) as f64;
        (self.residual_rms_s.powi(2) * n / (n - 2.0), n)
    }

    /// The period's variance from the stamps alone.
    fn fitted_period_variance(&self) -> f64 {
        let (s2, _) = self.residual_variance();
        if self.index_sxx > 0.0 {
            s2 / self.index_sxx
        } else {
            f64::INFINITY
        }
    }

    /// Covariance of (the clock's time at frame `index`, its period), from
    /// the line fit: σ²·[[1/n + (i − ī)²/Sxx, (i − ī)/Sxx], [(i − ī)/Sxx, 1/Sxx]].
    pub fn covariance_at(&self, index: f64) -> Matrix2<f64> {
        let (s2, n) = self.residual_variance();
        let fitted = self.fitted_period_variance();
        let var_p = match self.period_prior_sigma_s {
            Some(ps) => 1.0 / (1.0 / fitted + 1.0 / (ps * ps)),
            None if self.index_sxx > 0.0 => fitted,
            None => return Matrix2::new(s2 / n, 0.0, 0.0, 0.0),
        };
        let di = index - self.mean_index;
        Matrix2::new(s2 / n + di * di * var_p, di * var_p, di * var_p, var_p)
    }

    /// Standard error of the steady clock's time at a frame index.
    pub fn time_sigma_s(&self, index: f64) -> f64 {
        self.covariance_at(index)[(0, 0)].max(0.0).sqrt()
    }

    /// Standard error of the fitted period.
    pub fn period_sigma_s(&self) -> f64 {
        self.covariance_at(self.mean_index)[(1, 1)].max(0.0).sqrt()
    }

    /// The time to use for a frame: the steady clock when it is steady, the
    /// stamp otherwise.
    pub fn time_s(&self, index: u64, stamp_s: f64) -> f64 {
        if self.steady {
            self.offset_s + index as f64 * self.period_s
        } else {
            stamp_s
        }
    }
}
