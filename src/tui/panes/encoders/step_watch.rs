//! The Encoders pane's live step figures: a set point sent from the pane
//! (`t`/`T` or a typed one) is watched as `step` watches its run, from the
//! first sample whose reference is the new target, for as long as `step`'s
//! default run (3 s), and its figures are `control::metrics::step_figures`,
//! the same function `step --json` reports. The previous step stays beside
//! it, each with the controller and gains that made it.

use crate::control::metrics::{step_figures, StepFigures};
use crate::profile::Profile;
use crate::rig::{AxisId, ControllerKind, GainSet, Sample};

/// How long a step is watched: `step`'s default `--duration-s`.
pub const STEP_WATCH_S: f64 = 3.0;

/// One watched step.
#[derive(Debug, Clone, PartialEq)]
pub struct StepRecord {
    pub axis: AxisId,
    pub controller: ControllerKind,
    pub target_rad: f64,
    /// The controller's parameters when the step was sent.
    pub gains: String,
    /// Loop time of the first sample on the new target.
    pub start_t_s: Option<f64>,
    t_s: Vec<f64>,
    position_rad: Vec<f64>,
    torque_nm: Vec<f64>,
    /// The figures of the samples so far.
    pub figures: Option<StepFigures>,
    /// True once the whole watch window is in.
    pub complete: bool,
}

impl StepRecord {
    /// Where the step started from (its first sample), rad.
    pub fn from_rad(&self) -> Option<f64> {
        self.position_rad.first().copied()
    }
    /// Seconds of the step seen so far.
    pub fn seen_s(&self) -> f64 {
        self.t_s.last().copied().unwrap_or(0.0)
    }
}

/// The step being watched and the one before it.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StepWatch {
    pub current: Option<StepRecord>,
    pub previous: Option<StepRecord>,
}

/// The controller's parameters in a line: the PID's gains, the LQR
/// weights, or the model-based controller's designed gains.
pub fn gains_label(axis: AxisId, kind: ControllerKind, g: &GainSet, p: &Profile) -> String {
    use crate::tui::widgets::num;
    match kind {
        ControllerKind::Pid => {
            let pid = &g.pid[axis.index()];
            format!(
                "kp {} ki {} kd {}",
                num(pid.kp_nm_per_rad, 4),
                num(pid.ki_nm_per_rad_s, 4),
                num(pid.kd_nm_s_per_rad, 4)
            )
        }
        ControllerKind::Lqg => format!(
            "q {}/{} r {}",
            num(g.lqr_pan.q_position, 4),
            num(g.lqr_pan.q_velocity, 4),
            num(g.lqr_pan.r_torque, 4)
        ),
        ControllerKind::Model => {
            let c = match axis {
                AxisId::Pan => crate::control::tilt::design_pan(p),
                AxisId::Tilt => crate::control::tilt::design(p),
            };
            format!(
                "kp {} kd {} ki {}",
                num(c.kp_nm_per_rad, 4),
                num(c.kd_nm_s_per_rad, 4),
                num(c.ki_nm_per_rad_s, 4)
            )
        }
    }
}

impl StepWatch {
    /// A set point was sent: watch it; the step watched so far becomes the
    /// previous one (if it got as far as a figure).
    pub fn begin(
        &mut self,
        axis: AxisId,
        controller: ControllerKind,
        target_rad: f64,
        gains: String,
    ) {
        if let Some(c) = self.current.take() {
            if c.figures.is_some() {
                self.previous = Some(c);
            }
        }
        self.current = Some(StepRecord {
            axis,
            controller,
            target_rad,
            gains,
            start_t_s: None,
            t_s: Vec::new(),
            position_rad: Vec::new(),
            torque_nm: Vec::new(),
            figures: None,
            complete: false,
        });
    }

    /// New samples (every one the rig reports, paused or not); true when
    /// the figures changed.
    pub fn push(&mut self, batch: &[Sample]) -> bool {
        let Some(c) = self.current.as_mut() else {
            return false;
        };
        if c.complete {
            return false;
        }
        let i = c.axis.index();
        let mut added = false;
        for s in batch {
            if c.start_t_s.is_none() {
                // As `step`: time zero is the first period on the new target
                // (a serial rig reports the reference in single precision).
                let on_target =
                    (s.reference_rad[i] - c.target_rad).abs() <= 1e-6 * c.target_rad.abs().max(1.0);
                if !on_target {
                    continue;
                }
                c.start_t_s = Some(s.t_s);
            }
            let t = s.t_s - c.start_t_s.unwrap_or(s.t_s);
            if t >= STEP_WATCH_S {
                c.complete = true;
                break;
            }
            c.t_s.push(t);
            c.position_rad.push(s.position_rad[i]);
            c.torque_nm.push(s.torque_nm[i]);
            added = true;
        }
        if added || c.complete {
            c.figures = Some(step_figures(
                &c.t_s,
                &c.position_rad,
                &c.torque_nm,
                c.target_rad,
            ));
        }
        added
    }
}

/// A step's figures as short pieces a line can be packed from without
/// cutting any: what was stepped, the controller and gains, each figure.
pub fn record_chunks(r: &StepRecord, label: &str) -> Vec<String> {
    let opt_s = |v: Option<f64>| v.map_or("—".to_string(), |v| format!("{v:.3} s"));
    let from = r.from_rad().map_or("—".to_string(), |v| format!("{v:.3}"));
    let mut out = vec![
        format!("{label} {} {from}→{:.3} rad", r.axis.name(), r.target_rad),
        format!("{} {}", r.controller.name().to_uppercase(), r.gains),
    ];
    match &r.figures {
        None => out.push("waiting for the loop to take it".into()),
        Some(f) => {
            out.push(format!("rise {}", opt_s(f.rise_time_s)));
            out.push(format!("overshoot {:.2} %", f.overshoot_pct));
            out.push(format!("settling {} (2 %)", opt_s(f.settling_time_s)));
            out.push(format!("{} (±2 mrad)", opt_s(f.settling_2mrad_s)));
            out.push(format!("sse {:.3} mrad", f.steady_state_error_rad * 1e3));
            out.push(format!("peak {:.3} N·m", f.peak_torque_nm));
            if !r.complete {
                out.push(format!("live, {:.1} of {STEP_WATCH_S} s", r.seen_s()));
            }
        }
    }
    out
}

/// Terminal columns of `s`.
pub fn text_width(s: &str) -> usize {
    ratatui::text::Span::raw(s).width()
}

/// Pack `chunks` into rows at most `width` columns wide, joined by " · ";
/// a chunk wider than a row gets a row of its own (and is cut only there).
pub fn pack(chunks: &[String], width: usize) -> Vec<String> {
    let mut rows: Vec<String> = Vec::new();
    for c in chunks {
        match rows.last_mut() {
            Some(row) if text_width(row) + 3 + text_width(c) <= width => {
                row.push_str(" · ");
                row.push_str(c);
            }
            _ => rows.push(if rows.is_empty() {
                c.clone()
            } else {
                format!("  {c}")
            }),
        }
    }
    rows
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rig::AxisMode;

    fn sample(t_s: f64, pos: f64, reference: f64, torque: f64) -> Sample {
        Sample {
            t_s,
            counts: [0, 0],
            position_rad: [pos, 0.0],
            velocity_est_rad_s: [0.0; 2],
            reference_rad: [reference, 0.0],
            reference_velocity_rad_s: [0.0; 2],
            torque_nm: [torque, 0.0],
            voltage_v: [0.0; 2],
            mode: [AxisMode::Hold; 2],
            armed: true,
            tripped: false,
        }
    }

    #[test]
    fn a_step_is_watched_from_its_target_for_three_seconds() {
        let mut w = StepWatch::default();
        w.begin(AxisId::Pan, ControllerKind::Model, 0.5, "kp 1".into());
        // Before the loop takes the set point: not part of the step.
        assert!(!w.push(&[sample(10.0, 0.0, 0.0, 0.0)]));
        let batch: Vec<Sample> = (0..4000)
            .map(|k| {
                let t = k as f64 * 0.001;
                let y = 0.5 * (1.0 - (-t / 0.05).exp());
                sample(10.001 + t, y, 0.5, 0.7 * (-t / 0.05).exp())
            })
            .collect();
        assert!(w.push(&batch));
        let c = w.current.as_ref().unwrap();
        assert!(c.complete);
        assert_eq!(c.start_t_s, Some(10.001));
        assert!(c.seen_s() < STEP_WATCH_S);
        // The figures are `step_figures` of the same 3 s.
        let t: Vec<f64> = (0..3000).map(|k| k as f64 * 0.001).collect();
        let y: Vec<f64> = t.iter().map(|t| 0.5 * (1.0 - (-t / 0.05).exp())).collect();
        let u: Vec<f64> = t.iter().map(|t| 0.7 * (-t / 0.05).exp()).collect();
        let f = c.figures.unwrap();
        let expect = step_figures(&t, &y, &u, 0.5);
        assert!((f.rise_time_s.unwrap() - expect.rise_time_s.unwrap()).abs() < 1e-9);
        assert!((f.settling_2mrad_s.unwrap() - expect.settling_2mrad_s.unwrap()).abs() < 1e-9);
        assert_eq!(f.peak_torque_nm, 0.7);
        // The next step keeps this one as the previous.
        w.begin(AxisId::Pan, ControllerKind::Pid, 0.0, "kp 2".into());
        assert_eq!(w.previous.as_ref().unwrap().gains, "kp 1");
        assert!(w.current.as_ref().unwrap().figures.is_none());
        // A step that never reached its target does not displace it.
        w.begin(AxisId::Pan, ControllerKind::Pid, 0.2, "kp 3".into());
        assert_eq!(w.previous.as_ref().unwrap().gains, "kp 1");
    }

    #[test]
    fn packed_rows_fit_and_keep_every_chunk() {
        let chunks: Vec<String> = ["step pan 0.000→0.500 rad", "MODEL kp 65.9", "rise 0.164 s"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        for w in [30, 45, 80, 200] {
            let rows = pack(&chunks, w);
            assert!(rows.iter().all(|r| text_width(r) <= w), "{w}: {rows:?}");
            let joined = rows.join(" · ");
            assert!(chunks.iter().all(|c| joined.contains(c.as_str())));
        }
        assert_eq!(pack(&chunks, 200).len(), 1);
    }
}
