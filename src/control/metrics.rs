//! Step-response figures: rise time (10–90 %), settling time (2 % band),
//! overshoot, steady-state error and peak torque, from a sampled response.

use serde::Serialize;

#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct StepMetrics {
    /// 10 % to 90 % of the step; None if the response never reached 90 %.
    pub rise_time_s: Option<f64>,
    /// Time after which the response stays within 2 % of the step size of the
    /// target; None if it is still outside at the end.
    pub settling_time_s: Option<f64>,
    pub overshoot_pct: f64,
    /// Target minus the mean of the last 10 % of the response.
    pub steady_state_error_rad: f64,
    pub peak_torque_nm: f64,
}

/// `t_s` from the step's start, `y` the response, `u` the torque.
pub fn step_metrics(t_s: &[f64], y: &[f64], u: &[f64], y0: f64, target: f64) -> StepMetrics {
    let n = t_s.len().min(y.len());
    let step = target - y0;
    let peak_torque_nm = u.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    if n == 0 || step == 0.0 {
        return StepMetrics {
            rise_time_s: None,
            settling_time_s: None,
            overshoot_pct: 0.0,
            steady_state_error_rad: if n == 0 { 0.0 } else { target - y[n - 1] },
            peak_torque_nm,
        };
    }
    // Progress along the step, 0 at the start, 1 at the target.
    let frac = |k: usize| (y[k] - y0) / step;
    let cross = |level: f64| -> Option<f64> {
        (0..n).find(|&k| frac(k) >= level).map(|k| {
            if k == 0 {
                t_s[0]
            } else {
                let (f0, f1) = (frac(k - 1), frac(k));
                let a = if f1 != f0 {
                    (level - f0) / (f1 - f0)
                } else {
                    0.0
                };
                t_s[k - 1] + a * (t_s[k] - t_s[k - 1])
            }
        })
    };
    let rise_time_s = match (cross(0.1), cross(0.9)) {
        (Some(a), Some(b)) => Some(b - a),
        _ => None,
    };
    let band = 0.02 * step.abs();
    let last_out = (0..n).rev().find(|&k| (y[k] - target).abs() > band);
    let settling_time_s = match last_out {
        None => Some(t_s[0]),
        Some(k) if k + 1 < n => Some(t_s[k + 1]),
        Some(_) => None,
    };
    let max_frac = (0..n).map(frac).fold(f64::NEG_INFINITY, f64::max);
    let overshoot_pct = ((max_frac - 1.0) * 100.0).max(0.0);
    let tail = (n / 10).max(1);
    let mean_tail = y[n - tail..n].iter().sum::<f64>() / tail as f64;
    StepMetrics {
        rise_time_s,
        settling_time_s,
        overshoot_pct,
        steady_state_error_rad: target - mean_tail,
        peak_torque_nm,
    }
}

/// The time after which `y` stays within ±`band` of `target` (an absolute
/// band, as the tilt's ±2 mrad); None if it is outside at the end.
pub fn settling_time_within_s(t_s: &[f64], y: &[f64], target: f64, band: f64) -> Option<f64> {
    let n = t_s.len().min(y.len());
    match (0..n).rev().find(|&k| (y[k] - target).abs() > band) {
        None => t_s.first().copied(),
        Some(k) if k + 1 < n => Some(t_s[k + 1]),
        Some(_) => None,
    }
}

/// The absolute settling band `step` reports beside the 2 % one, rad: the
/// tilt's requirement, ±2 mrad (1.3 counts).
pub const SETTLE_BAND_RAD: f64 = 2e-3;

/// Everything `step` reports of a step response: the [`StepMetrics`] and
/// the time within ±[`SETTLE_BAND_RAD`]. The console's live step figures
/// and `step --json` are this one function.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct StepFigures {
    pub rise_time_s: Option<f64>,
    pub settling_time_s: Option<f64>,
    pub settling_2mrad_s: Option<f64>,
    pub overshoot_pct: f64,
    pub steady_state_error_rad: f64,
    pub peak_torque_nm: f64,
}

/// The figures of a step from `y[0]` to `target`: `t_s` from the step's
/// start, `y` the measured position, `u` the torque.
pub fn step_figures(t_s: &[f64], y: &[f64], u: &[f64], target: f64) -> StepFigures {
    let y0 = y.first().copied().unwrap_or(0.0);
    let m = step_metrics(t_s, y, u, y0, target);
    StepFigures {
        rise_time_s: m.rise_time_s,
        settling_time_s: m.settling_time_s,
        settling_2mrad_s: settling_time_within_s(t_s, y, target, SETTLE_BAND_RAD),
        overshoot_pct: m.overshoot_pct,
        steady_state_error_rad: m.steady_state_error_rad,
        peak_torque_nm: m.peak_torque_nm,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn first_order_response() {
        // y = 1 - exp(-t/τ): rise time τ·ln 9, 2 % settling τ·ln 50, no overshoot.
        let tau = 0.2;
        let t: Vec<f64> = (0..5000).map(|k| k as f64 * 0.001).collect();
        let y: Vec<f64> = t.iter().map(|t| 1.0 - (-t / tau).exp()).collect();
        let m = step_metrics(&t, &y, &[0.5, -0.7], 0.0, 1.0);
        assert!((m.rise_time_s.unwrap() - tau * 9f64.ln()).abs() < 2e-3);
        assert!((m.settling_time_s.unwrap() - tau * 50f64.ln()).abs() < 2e-3);
        assert_eq!(m.overshoot_pct, 0.0);
        assert_eq!(m.peak_torque_nm, 0.7);
    }

    #[test]
    fn figures_are_the_metrics_and_the_absolute_band() {
        let t: Vec<f64> = (0..2000).map(|k| k as f64 * 0.001).collect();
        let y: Vec<f64> = t.iter().map(|t| 0.5 * (1.0 - (-t / 0.1).exp())).collect();
        let f = step_figures(&t, &y, &[0.3], 0.5);
        let m = step_metrics(&t, &y, &[0.3], 0.0, 0.5);
        assert_eq!(f.rise_time_s, m.rise_time_s);
        assert_eq!(f.settling_time_s, m.settling_time_s);
        assert_eq!(f.overshoot_pct, m.overshoot_pct);
        assert_eq!(f.peak_torque_nm, 0.3);
        // 0.5·e^(−t/0.1) ≤ 2e-3 from t = 0.1·ln 250.
        let expect = 0.1 * 250f64.ln();
        assert!((f.settling_2mrad_s.unwrap() - expect).abs() < 2e-3, "{f:?}");
    }

    #[test]
    fn absolute_band_settling() {
        let t = [0.0, 1.0, 2.0, 3.0];
        assert_eq!(
            settling_time_within_s(&t, &[0.0, 0.9, 1.1, 1.0], 1.0, 0.05),
            Some(3.0)
        );
        assert_eq!(
            settling_time_within_s(&t, &[0.0, 0.9, 1.0, 1.2], 1.0, 0.05),
            None
        );
        assert_eq!(settling_time_within_s(&t, &[1.0; 4], 1.0, 0.05), Some(0.0));
    }

    #[test]
    fn overshoot_is_measured() {
        let t: Vec<f64> = (0..3000).map(|k| k as f64 * 0.001).collect();
        let (z, wn) = (0.3f64, 10.0f64);
        let wd = wn * (1.0 - z * z).sqrt();
        let y: Vec<f64> = t
            .iter()
            .map(|&t| {
                1.0 - (-z * wn * t).exp()
                    * ((wd * t).cos() + z / (1.0 - z * z).sqrt() * (wd * t).sin())
            })
            .collect();
        let m = step_metrics(&t, &y, &[], 0.0, 1.0);
        let expect = 100.0 * (-z * std::f64::consts::PI / (1.0 - z * z).sqrt()).exp();
        assert!(
            (m.overshoot_pct - expect).abs() < 0.1,
            "{} vs {expect}",
            m.overshoot_pct
        );
    }
}
