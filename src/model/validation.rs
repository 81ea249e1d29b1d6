//! The model against a rig's own record: how well the profile's pan-tilt
//! model predicts what the rig did next, from what the rig reports
//! (encoder positions, the loop's velocity estimate and the voltages it
//! applied), and which of the model's parameters would explain the
//! difference.
//!
//! A closed-loop comparison (the same commands through the same servo loop
//! on the model and on the rig) hides a model's error: the controller
//! corrects both towards the same reference, and what is left sits at the
//! encoder's floor on a rig that differs from its profile by several per
//! cent. This is an open-loop test instead. The record is cut into short
//! windows in which the axis moves; in each, the model starts from the
//! state that best fits the window's encoder readings (its position and
//! velocity at the start, found by Gauss-Newton) and is driven by the
//! voltages the loop applied, the other axis following its own record
//! (held there, as its loop holds it, rather than solved for). A
//! wrong inertia, torque constant or friction bends the predicted path away
//! from the readings in a way no starting state can take out; the right
//! model leaves only the encoder's quantisation and noise.
//!
//! [`explain`] then scales one model parameter at a time (the axis's
//! inertia, torque per volt, Coulomb and viscous friction) and reports the
//! scale that best fits, with the residual it leaves.

use super::dynamics::{JointState, PanTiltModel};
use rigloop::Sample;
use serde::Serialize;
use thiserror::Error;

#[derive(Debug, Error, PartialEq)]
pub enum ValidationError {
    #[error("the record has {got} samples; a prediction window needs {need}")]
    TooShort { got: usize, need: usize },
    #[error("no window of the record has the axis moving (over {min_motion_counts} counts in {window_s} s, from a speed of {min_speed_rad_s} rad/s): nothing to validate the dynamics on")]
    NoMotion {
        window_s: f64,
        min_motion_counts: f64,
        min_speed_rad_s: f64,
    },
    #[error("sample {index}: {field} is not finite")]
    NotFinite { index: usize, field: &'static str },
    #[error("the samples' median period is {0} s: their times do not increase")]
    Period(f64),
}

/// How the record is cut into windows.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PredictionOptions {
    /// Each window's length, s. A parameter's error bends the path by an
    /// amount that grows as the window's square, and the pan's open loop
    /// has no unstable mode to blow up over it: 0.3 s holds a pan step's
    /// whole acceleration and braking, where a few per cent of inertia or
    /// friction moves the path by more than the encoder's floor.
    pub window_s: f64,
    /// Between window starts, s.
    pub stride_s: f64,
    /// A window is kept when the axis moves at least this fast at its
    /// start (by the loop's estimate), rad/s ...
    pub min_speed_rad_s: f64,
    /// ... and its readings span at least this many counts.
    pub min_motion_counts: f64,
    /// At most this many windows, spread evenly over those that qualify
    /// (a long record's windows overlap and say much the same; each costs
    /// a fit, and [`explain`] fits them all again for each trial scale).
    pub max_windows: usize,
}

impl Default for PredictionOptions {
    fn default() -> Self {
        Self {
            window_s: 0.300,
            stride_s: 0.010,
            min_speed_rad_s: 0.5,
            min_motion_counts: 8.0,
            max_windows: 48,
        }
    }
}

/// The model's open-loop prediction error over a record.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PredictionResidual {
    /// RMS of the encoder readings less the fitted prediction, over every
    /// window's readings, rad.
    pub rms_rad: f64,
    /// What an exact model would leave: the encoder's quantisation and
    /// noise, rad (the fit of each window's start takes a little of it out,
    /// so an exact model lands somewhat under it).
    pub floor_rad: f64,
    /// What the residual holds beyond the floor, `√(rms² − floor²)` (0
    /// when it is under it): the model's own error, rad.
    pub model_error_rad: f64,
    pub windows: usize,
    pub window_s: f64,
}

/// One model parameter scaled to fit the record best.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ParameterFit {
    /// `inertia`, `torque_per_volt`, `coulomb` or `viscous`.
    pub parameter: &'static str,
    /// The best scale on the profile's value.
    pub scale: f64,
    /// The residual with the parameter so scaled, rad.
    pub rms_rad: f64,
}

/// The parameters [`explain`] scales, in its report's order.
pub const PARAMETERS: [&str; 4] = ["inertia", "torque_per_volt", "coulomb", "viscous"];

/// `model` with parameter `name` of axis `axis` scaled by `scale`.
pub fn scaled(model: &PanTiltModel, axis: usize, name: &str, scale: f64) -> PanTiltModel {
    let mut m = *model;
    match name {
        "inertia" => {
            if axis == 0 {
                m.m11_0 *= scale;
                m.m11_cc *= scale;
                m.m11_sc *= scale;
            } else {
                m.m22 *= scale;
            }
        }
        "torque_per_volt" => m.torque_per_volt_nm_per_v[axis] *= scale,
        "coulomb" => {
            let f = &mut m.friction[axis];
            f.coulomb_positive_nm *= scale;
            f.coulomb_negative_nm *= scale;
            f.stiction_nm *= scale;
        }
        "viscous" => {
            let f = &mut m.friction[axis];
            f.viscous_positive_nm_s_per_rad *= scale;
            f.viscous_negative_nm_s_per_rad *= scale;
        }
        _ => {}
    }
    m
}

/// A checked record, cut into windows.
struct Windows<'a> {
    samples: &'a [Sample],
    axis: usize,
    dt_s: f64,
    len: usize,
    starts: Vec<usize>,
}

fn windows<'a>(
    model: &PanTiltModel,
    samples: &'a [Sample],
    axis: usize,
    opts: &PredictionOptions,
) -> Result<Windows<'a>, ValidationError> {
    let axis = axis.min(1);
    if samples.len() < 3 {
        return Err(ValidationError::TooShort {
            got: samples.len(),
            need: 3,
        });
    }
    for (index, s) in samples.iter().enumerate() {
        let fields = [
            ("t_s", s.t_s),
            ("position_rad", s.position_rad[0] + s.position_rad[1]),
            (
                "velocity_est_rad_s",
                s.velocity_est_rad_s[0] + s.velocity_est_rad_s[1],
            ),
            ("voltage_v", s.voltage_v[0] + s.voltage_v[1]),
        ];
        if let Some((field, _)) = fields.iter().find(|(_, v)| !v.is_finite()) {
            return Err(ValidationError::NotFinite { index, field });
        }
    }
    // The period: the median step (a lost telemetry frame leaves a gap,
    // and no window spans one).
    let mut steps: Vec<f64> = samples.windows(2).map(|w| w[1].t_s - w[0].t_s).collect();
    steps.sort_by(f64::total_cmp);
    let dt_s = steps[steps.len() / 2];
    if dt_s.is_nan() || dt_s <= 0.0 {
        return Err(ValidationError::Period(dt_s));
    }
    let steady: Vec<bool> = samples
        .windows(2)
        .map(|w| {
            let d = w[1].t_s - w[0].t_s;
            d > 0.5 * dt_s && d < 1.5 * dt_s
        })
        .collect();
    let len = ((opts.window_s / dt_s).round() as usize).max(2);
    if samples.len() <= len {
        return Err(ValidationError::TooShort {
            got: samples.len(),
            need: len + 1,
        });
    }
    let stride = ((opts.stride_s / dt_s).round() as usize).max(1);
    let q = model.rad_per_count[axis];
    let starts: Vec<usize> = (0..samples.len() - len)
        .step_by(stride)
        .filter(|&k| {
            let w = &samples[k..=k + len];
            let (lo, hi) = w.iter().fold((f64::MAX, f64::MIN), |(lo, hi), s| {
                (lo.min(s.position_rad[axis]), hi.max(s.position_rad[axis]))
            });
            samples[k].velocity_est_rad_s[axis].abs() >= opts.min_speed_rad_s
                && hi - lo >= opts.min_motion_counts * q
                && steady[k..k + len].iter().all(|s| *s)
        })
        .collect();
    let keep = opts.max_windows.max(1);
    let starts: Vec<usize> = if starts.len() > keep {
        (0..keep).map(|i| starts[i * starts.len() / keep]).collect()
    } else {
        starts
    };
    if starts.is_empty() {
        return Err(ValidationError::NoMotion {
            window_s: opts.window_s,
            min_motion_counts: opts.min_motion_counts,
            min_speed_rad_s: opts.min_speed_rad_s,
        });
    }
    Ok(Windows {
        samples,
        axis,
        dt_s,
        len,
        starts,
    })
}

impl Windows<'_> {
    /// The model's path over the window from `k` for the axis's start
    /// `(position, velocity)`, the other axis following its record; written
    /// into `out` (the positions at samples k+1 ..= k+len).
    fn predict(&self, model: &PanTiltModel, k: usize, start: [f64; 2], out: &mut Vec<f64>) {
        let (a, o) = (self.axis, 1 - self.axis);
        // The other axis follows its record, held there by its own loop:
        // locked in the model's solve (by a stiction no torque breaks), so
        // its friction and its loop's noise do not move the axis under test
        // through the coupled solve; its recorded speed still enters the
        // Coriolis and centrifugal terms.
        let mut held = *model;
        held.friction[o].stiction_nm = 1e12;
        let mut st = JointState::at(0.0, 0.0);
        st.position_rad[a] = start[0];
        st.velocity_rad_s[a] = start[1];
        st.stuck[a] = false;
        out.clear();
        for j in 0..self.len {
            let s = &self.samples[k + j];
            let q_o = model.rad_per_count[o];
            st.position_rad[o] = s.position_rad[o] + 0.5 * q_o;
            st.velocity_rad_s[o] = s.velocity_est_rad_s[o];
            st.stuck[o] = true;
            let torque = [
                model.voltage_to_torque_nm(0, s.voltage_v[0]),
                model.voltage_to_torque_nm(1, s.voltage_v[1]),
            ];
            held.step(&mut st, torque, self.dt_s);
            out.push(st.position_rad[a]);
        }
    }

    /// The window's residuals for a start: the readings (each a count's
    /// floor, so the count's middle) less the prediction.
    fn residuals(&self, model: &PanTiltModel, k: usize, start: [f64; 2], buf: &mut Vec<f64>) {
        self.predict(model, k, start, buf);
        let half = 0.5 * model.rad_per_count[self.axis];
        for (j, p) in buf.iter_mut().enumerate() {
            *p = self.samples[k + 1 + j].position_rad[self.axis] + half - *p;
        }
    }

    /// Sum of squared residuals over window `k`, its start fitted.
    fn fitted_sse(&self, model: &PanTiltModel, k: usize) -> f64 {
        let a = self.axis;
        let half = 0.5 * model.rad_per_count[a];
        let s = &self.samples[k];
        let mut x = [s.position_rad[a] + half, s.velocity_est_rad_s[a]];
        let (mut r, mut rp, mut rv) = (Vec::new(), Vec::new(), Vec::new());
        let (dp, dv) = (1e-6, 1e-4);
        let sse = |r: &[f64]| r.iter().map(|e| e * e).sum::<f64>();
        self.residuals(model, k, x, &mut r);
        let mut best = sse(&r);
        for _ in 0..6 {
            self.residuals(model, k, [x[0] + dp, x[1]], &mut rp);
            self.residuals(model, k, [x[0], x[1] + dv], &mut rv);
            // J = −∂r/∂x; normal equations (JᵀJ) δ = Jᵀ r.
            let (mut a11, mut a12, mut a22, mut b1, mut b2) = (0.0, 0.0, 0.0, 0.0, 0.0);
            for j in 0..r.len() {
                let jp = (r[j] - rp[j]) / dp;
                let jv = (r[j] - rv[j]) / dv;
                a11 += jp * jp;
                a12 += jp * jv;
                a22 += jv * jv;
                b1 += jp * r[j];
                b2 += jv * r[j];
            }
            let det = a11 * a22 - a12 * a12;
            if det.abs() < 1e-300 || !det.is_finite() {
                break;
            }
            let step = [(a22 * b1 - a12 * b2) / det, (a11 * b2 - a12 * b1) / det];
            let trial = [x[0] + step[0], x[1] + step[1]];
            self.residuals(model, k, trial, &mut rp);
            let e = sse(&rp);
            if e.is_nan() || e >= best {
                break;
            }
            let gain = best - e;
            x = trial;
            best = e;
            std::mem::swap(&mut r, &mut rp);
            if gain < 1e-6 * best {
                break;
            }
        }
        best
    }

    fn rms(&self, model: &PanTiltModel) -> f64 {
        let sse: f64 = self.starts.iter().map(|&k| self.fitted_sse(model, k)).sum();
        (sse / (self.starts.len() * self.len) as f64).sqrt()
    }
}

/// The encoder's floor: a count's quantisation (uniform, q²/12) and its
/// noise (`noise_counts` σ, in counts).
pub fn encoder_floor_rad(model: &PanTiltModel, axis: usize, noise_counts: f64) -> f64 {
    let q = model.rad_per_count[axis.min(1)];
    (q * q / 12.0 + (noise_counts * q).powi(2)).sqrt()
}

/// How well `model` predicts the record's axis `axis` (0 pan, 1 tilt).
pub fn prediction_residual(
    model: &PanTiltModel,
    samples: &[Sample],
    axis: usize,
    noise_counts: f64,
    opts: &PredictionOptions,
) -> Result<PredictionResidual, ValidationError> {
    let w = windows(model, samples, axis, opts)?;
    let rms_rad = w.rms(model);
    let floor_rad = encoder_floor_rad(model, axis, noise_counts);
    Ok(PredictionResidual {
        rms_rad,
        floor_rad,
        model_error_rad: (rms_rad * rms_rad - floor_rad * floor_rad).max(0.0).sqrt(),
        windows: w.starts.len(),
        window_s: w.len as f64 * w.dt_s,
    })
}

/// Each of [`PARAMETERS`] scaled alone to fit the record best (a golden
/// section over 0.5–1.5 of the profile's value, to within 0.001), best fit
/// first.
pub fn explain(
    model: &PanTiltModel,
    samples: &[Sample],
    axis: usize,
    opts: &PredictionOptions,
) -> Result<Vec<ParameterFit>, ValidationError> {
    let w = windows(model, samples, axis, opts)?;
    let mut fits: Vec<ParameterFit> = PARAMETERS
        .iter()
        .map(|&name| {
            let f = |s: f64| w.rms(&scaled(model, w.axis, name, s));
            let (scale, rms_rad) = golden_min(f, 0.5, 1.5, 14);
            ParameterFit {
                parameter: name,
                scale,
                rms_rad,
            }
        })
        .collect();
    fits.sort_by(|a, b| a.rms_rad.total_cmp(&b.rms_rad));
    Ok(fits)
}

/// The minimum of `f` over `[lo, hi]` by golden-section search, with the
/// function's value there.
fn golden_min(f: impl Fn(f64) -> f64, mut lo: f64, mut hi: f64, iterations: usize) -> (f64, f64) {
    let g = 0.5 * (5f64.sqrt() - 1.0);
    let mut x1 = hi - g * (hi - lo);
    let mut x2 = lo + g * (hi - lo);
    let (mut f1, mut f2) = (f(x1), f(x2));
    for _ in 0..iterations {
        if f1 < f2 {
            hi = x2;
            x2 = x1;
            f2 = f1;
            x1 = hi - g * (hi - lo);
            f1 = f(x1);
        } else {
            lo = x1;
            x1 = x2;
            f1 = f2;
            x2 = lo + g * (hi - lo);
            f2 = f(x2);
        }
    }
    if f1 < f2 {
        (x1, f1)
    } else {
        (x2, f2)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn profile() -> crate::profile::Profile {
        crate::profile::parse(crate::profile::EMBEDDED_DEFAULT, "t")
            .unwrap()
            .profile
    }

    /// A record of the model itself, driven by a bang-bang voltage, read by
    /// a quantised encoder (no noise), the tilt held where it is (as its
    /// loop would hold it) by a brake.
    fn record(model: &PanTiltModel, n: usize) -> Vec<Sample> {
        let mut braked = *model;
        braked.friction[1].stiction_nm = 1e12;
        let model = &braked;
        let mut st = JointState::at(0.0, 0.3);
        st.stuck = [false, true];
        let dt = 0.001;
        let mut out = Vec::with_capacity(n);
        for k in 0..n {
            let t = k as f64 * dt;
            let v_pan = if (t * 2.0).fract() < 0.5 { 6.0 } else { -6.0 };
            let q = model.rad_per_count;
            let counts = [
                model.encoder_counts(0, st.position_rad[0]),
                model.encoder_counts(1, st.position_rad[1]),
            ];
            let gravity = -model.gravity_nm(st.position_rad[1])[1];
            let v_tilt = (-gravity / model.torque_per_volt_nm_per_v[1]).clamp(-10.0, 10.0);
            out.push(Sample {
                t_s: t,
                counts,
                position_rad: [counts[0] as f64 * q[0], counts[1] as f64 * q[1]],
                velocity_est_rad_s: st.velocity_rad_s,
                voltage_v: [v_pan, v_tilt],
                ..Sample::default()
            });
            let torque = [
                model.voltage_to_torque_nm(0, v_pan),
                model.voltage_to_torque_nm(1, v_tilt),
            ];
            model.step(&mut st, torque, dt);
        }
        out
    }

    #[test]
    fn the_right_model_sits_at_the_floor_and_a_wrong_one_above_it() {
        let model = PanTiltModel::from_profile(&profile());
        let samples = record(&model, 1500);
        let opts = PredictionOptions::default();
        let exact = prediction_residual(&model, &samples, 0, 0.0, &opts).unwrap();
        assert!(exact.windows > 20, "{exact:?}");
        assert!(exact.rms_rad <= exact.floor_rad * 1.1, "{exact:?}");
        let heavy = scaled(&model, 0, "inertia", 1.08);
        let wrong = prediction_residual(&heavy, &samples, 0, 0.0, &opts).unwrap();
        assert!(wrong.rms_rad > 2.0 * exact.rms_rad, "{wrong:?} {exact:?}");
    }

    #[test]
    fn the_explanation_names_the_parameter_that_was_changed() {
        let truth = PanTiltModel::from_profile(&profile());
        let samples = record(&scaled(&truth, 0, "torque_per_volt", 0.9), 1500);
        let fits = explain(&truth, &samples, 0, &PredictionOptions::default()).unwrap();
        // Torque per volt and inertia trade against each other over a
        // window: the first fit's scale brings the acceleration back.
        let best = &fits[0];
        assert!(
            (best.parameter == "torque_per_volt" && (best.scale - 0.9).abs() < 0.02)
                || (best.parameter == "inertia" && (best.scale - 1.0 / 0.9).abs() < 0.03),
            "{fits:?}"
        );
        let before = prediction_residual(&truth, &samples, 0, 0.0, &PredictionOptions::default())
            .unwrap()
            .rms_rad;
        assert!(best.rms_rad < 0.5 * before, "{best:?} against {before}");
    }

    #[test]
    fn a_record_without_motion_or_with_a_gap_is_refused() {
        let model = PanTiltModel::from_profile(&profile());
        let mut still = record(&model, 1000);
        for s in &mut still {
            s.voltage_v = [0.0; 2];
            s.velocity_est_rad_s = [0.0; 2];
        }
        assert!(matches!(
            prediction_residual(&model, &still, 0, 0.0, &PredictionOptions::default()),
            Err(ValidationError::NoMotion { .. })
        ));
        // A lost frame's gap: no window spans it (every window counted).
        let opts = PredictionOptions {
            max_windows: usize::MAX,
            ..PredictionOptions::default()
        };
        let whole = prediction_residual(&model, &record(&model, 1000), 0, 0.0, &opts).unwrap();
        let mut gap = record(&model, 1000);
        gap.remove(500);
        let gapped = prediction_residual(&model, &gap, 0, 0.0, &opts).unwrap();
        assert!(gapped.windows < whole.windows, "{gapped:?} {whole:?}");
        assert!(gapped.rms_rad <= gapped.floor_rad * 1.1, "{gapped:?}");
        let few = PredictionOptions {
            max_windows: 5,
            ..opts
        };
        let capped = prediction_residual(&model, &record(&model, 1000), 0, 0.0, &few).unwrap();
        assert_eq!(capped.windows, 5, "{capped:?} of {whole:?}");
        assert!(capped.rms_rad <= capped.floor_rad * 1.1, "{capped:?}");
        let mut frozen = record(&model, 200);
        for s in &mut frozen {
            s.t_s = 1.0;
        }
        assert!(matches!(
            prediction_residual(&model, &frozen, 0, 0.0, &opts),
            Err(ValidationError::Period(_))
        ));
        let mut nan = record(&model, 1000);
        nan[5].voltage_v[0] = f64::NAN;
        assert_eq!(
            prediction_residual(&model, &nan, 0, 0.0, &PredictionOptions::default()),
            Err(ValidationError::NotFinite {
                index: 5,
                field: "voltage_v"
            })
        );
    }
}
