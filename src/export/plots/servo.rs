//! Plots of servo runs: the encoders (and a run's raw telemetry), a step
//! response, a tracking run and a model validation.

use super::*;

pub(super) fn build_encoders<'a>(
    c: &Columns<'a>,
    _result: &Value,
) -> Result<Figure<'a>, ExportError> {
    let t = c.req("t_s")?;
    let mut pos = Panel::new(TIME, "position (rad)")
        .weight(2)
        .line("pan θ1", BLUE, t, c.req("pan_rad")?)
        .line("tilt θ2", ORANGE, t, c.req("tilt_rad")?);
    if let Some(r) = c.get("pan_ref_rad") {
        pos = pos.dashed("pan reference", NAVY, t, r);
    }
    if let Some(r) = c.get("tilt_ref_rad") {
        pos = pos.dashed("tilt reference", RUST, t, r);
    }
    let vel = Panel::new(TIME, "velocity (rad/s)")
        .line("pan ω1", BLUE, t, c.req("pan_vel_rad_s")?)
        .line("tilt ω2", ORANGE, t, c.req("tilt_vel_rad_s")?);
    // The marks on the position chart, whose legend has room for them.
    let mut panels = vec![pos, vel];
    marks(&mut panels[..1], _result);
    let pan_tq = c.get("pan_torque_nm");
    let tilt_tq = c.get("tilt_torque_nm");
    if pan_tq.is_some() || tilt_tq.is_some() {
        let mut tq = Panel::new(TIME, "torque (N·m)");
        if let Some(v) = pan_tq {
            tq = tq.line("pan τ1", BLUE, t, v);
        }
        if let Some(v) = tilt_tq {
            tq = tq.line("tilt τ2", ORANGE, t, v);
        }
        panels.push(tq);
    }
    Ok(Figure {
        title: "Encoders: pan and tilt".into(),
        panels,
        shared_x: true,
        points: 0,
    })
}

/// The result's `marks` (`[{"name": "A", "t_s": 1.5}, ...]`: the console's
/// time cursor and A/B marks) as labelled vertical lines on `panels`.
fn marks(panels: &mut [Panel<'_>], result: &Value) {
    let Some(list) = result.get("marks").and_then(|m| m.as_array()) else {
        return;
    };
    for m in list {
        let (Some(name), Some(t)) = (
            m.get("name").and_then(|v| v.as_str()),
            m.get("t_s").and_then(|v| v.as_f64()),
        ) else {
            continue;
        };
        for p in panels.iter_mut() {
            p.vlines.push(VLine {
                x: t,
                label: format!("{name} {t:.3} s"),
                color: if name == "cursor" { RED } else { GRAY },
            });
        }
    }
}

/// A run's raw telemetry (`telemetry.csv`): the encoders' figure, titled so.
pub(super) fn build_telemetry<'a>(
    c: &Columns<'a>,
    result: &Value,
) -> Result<Figure<'a>, ExportError> {
    let mut fig = build_encoders(c, result)?;
    fig.title = "Raw telemetry: the servo loop's samples".into();
    Ok(fig)
}

/// The time the reference steps: `step_time_s` from the result, else the first
/// sample where the reference leaves its initial value, else the first sample.
pub(super) fn step_index(t: &[f64], reference: &[f64], result: &Value) -> usize {
    if let Some(ts) = num(result, "step_time_s") {
        return t.iter().position(|&v| v >= ts).unwrap_or(0);
    }
    let r0 = reference.first().copied().unwrap_or(0.0);
    let tol = 1e-9 * r0.abs().max(1.0);
    reference
        .iter()
        .position(|&r| (r - r0).abs() > tol)
        .unwrap_or(0)
}

pub(super) fn build_step<'a>(c: &Columns<'a>, result: &Value) -> Result<Figure<'a>, ExportError> {
    let t = c.req("t_s")?;
    let r = c.req("ref_rad")?;
    let p = c.req("pos_rad")?;
    let mut pos = Panel::new(TIME, "position (rad)")
        .weight(2)
        .dashed("reference", INK, t, r)
        .line("position", BLUE, t, p);
    let i0 = step_index(t, r, result).min(t.len().saturating_sub(1));
    if let Some(rise) = num(result, "rise_time_s") {
        pos = pos.note(format!("rise time {} s", sig(rise, 3)));
    }
    if let Some(settle) = num(result, "settling_time_s") {
        pos.vlines.push(VLine {
            x: t[i0] + settle,
            label: format!("settled: settling time {} s", sig(settle, 3)),
            color: GREEN,
        });
    }
    if let Some(over) = num(result, "overshoot_pct").filter(|o| *o <= 0.0) {
        pos = pos.note(format!(
            "overshoot {} % (no peak past the target)",
            sig(over, 3)
        ));
    } else if let Some(over) = num(result, "overshoot_pct") {
        // The peak in the direction of the step: from the reference before
        // the step (or the starting position when it steps at the first
        // sample) towards the final reference.
        let start = if i0 > 0 {
            r[i0 - 1]
        } else {
            p.first().copied().unwrap_or(0.0)
        };
        let target = r.last().copied().unwrap_or(start);
        let dir = if target >= start { 1.0 } else { -1.0 };
        let peak = (i0..p.len())
            .filter(|&i| p[i].is_finite() && t[i].is_finite())
            .max_by(|&a, &b| (dir * p[a]).total_cmp(&(dir * p[b])));
        match peak {
            Some(i) => pos.markers.push(Marker {
                x: t[i],
                y: p[i],
                label: format!("peak: overshoot {} %", sig(over, 3)),
                color: RED,
            }),
            None => pos = pos.note(format!("overshoot {} %", sig(over, 3))),
        }
    }
    let vel = Panel::new(TIME, "velocity (rad/s)").line(
        "velocity estimate",
        GREEN,
        t,
        c.req("vel_est_rad_s")?,
    );
    let tq = Panel::new(TIME, "torque (N·m)").line("torque", RED, t, c.req("torque_nm")?);
    Ok(Figure {
        title: "Step response".into(),
        panels: vec![pos, vel, tq],
        shared_x: true,
        points: 0,
    })
}

pub(super) fn build_track<'a>(c: &Columns<'a>, result: &Value) -> Result<Figure<'a>, ExportError> {
    let t = c.req("t_s")?;
    let r = c.req("ref_rad")?;
    let p = c.req("pos_rad")?;
    let pos = Panel::new(TIME, "position (rad)")
        .weight(2)
        .dashed("reference", INK, t, r)
        .line("position", BLUE, t, p);
    let err: Vec<f64> = r.iter().zip(p).map(|(r, p)| r - p).collect();
    let mut figures = Vec::new();
    if let Some(v) = rms(err.iter().copied()) {
        figures.push(format!("RMS {} rad", sig(v, 3)));
    }
    if let Some(v) = max_abs(err.iter().copied()) {
        figures.push(format!("max |e| {} rad", sig(v, 3)));
    }
    if let Some(v) = num(result, "phase_lag_s") {
        figures.push(format!("lag {} s", sig(v, 3)));
    }
    let mut e = Panel::new(TIME, "tracking error (rad)");
    if !figures.is_empty() {
        e = e.note(figures.join(", "));
    }
    e.hlines.push(HLine {
        y: 0.0,
        label: None,
        color: GRAY,
    });
    let e = e.series("error = reference − position", PURPLE, Style::Line, t, err);
    let mut panels = vec![pos, e];
    if let Some(tq) = c.get("torque_nm") {
        panels.push(Panel::new(TIME, "torque (N·m)").line("torque", RED, t, tq));
    }
    Ok(Figure {
        title: "Sinusoid tracking".into(),
        panels,
        shared_x: true,
        points: 0,
    })
}

pub(super) fn build_validation<'a>(
    c: &Columns<'a>,
    _result: &Value,
) -> Result<Figure<'a>, ExportError> {
    let t = c.req("t_s")?;
    let (rp, mp) = (c.req("rig_pos_rad")?, c.req("model_pos_rad")?);
    let (rv, mv) = (c.req("rig_vel_rad_s")?, c.req("model_vel_rad_s")?);
    let mut pos = Panel::new(TIME, "position (rad)")
        .weight(2)
        .line("rig", BLUE, t, rp)
        .dashed("model", ORANGE, t, mp);
    if let Some(v) = rms(rp.iter().zip(mp).map(|(a, b)| a - b)) {
        pos = pos.note(format!("RMS rig − model {} rad", sig(v, 3)));
    }
    let mut vel = Panel::new(TIME, "velocity (rad/s)")
        .line("rig", BLUE, t, rv)
        .dashed("model", ORANGE, t, mv);
    if let Some(v) = rms(rv.iter().zip(mv).map(|(a, b)| a - b)) {
        vel = vel.note(format!("RMS rig − model {} rad/s", sig(v, 3)));
    }
    Ok(Figure {
        title: "Model validation: rig against model".into(),
        panels: vec![pos, vel],
        shared_x: true,
        points: 0,
    })
}
