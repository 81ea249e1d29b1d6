//! The strike history: each strike's landing error against its number (with
//! the learned range correction), and the landings scattered around the
//! target. Drawn from a strike run's rows (`strike`, `sim strike`, the
//! console's strike history).

use super::plots::palette::{BLUE, GRAY, ORANGE, RED};
use super::plots::{Columns, Figure, HLine, Panel, Style, VLine};
use super::ExportError;
use serde_json::Value;

pub(crate) fn build_strikes<'a>(
    c: &Columns<'a>,
    result: &Value,
) -> Result<Figure<'a>, ExportError> {
    // Strikes are numbered from 1, as the console's table numbers them (the
    // rows count from 0).
    let n: Vec<f64> = c.req("strike")?.iter().map(|k| k + 1.0).collect();
    let e = c.req("error_m")?;
    let hits = e.iter().filter(|v| v.is_finite()).count();
    let mut history = Panel::new("strike", "landing error (m)");
    history.pad_x = true;
    history.integer_x = true;
    // The target: from the rows when they have it (a change is marked), else
    // the run's result.
    let targets: Vec<f64> = c.get("target_m").map(|t| t.to_vec()).unwrap_or_default();
    for k in 1..targets.len() {
        if targets[k] != targets[k - 1] && targets[k].is_finite() {
            history.vlines.push(VLine {
                x: n[k] - 0.5,
                label: format!("target {:.2} m", targets[k]),
                color: GRAY,
            });
        }
    }
    let target_text = match (
        targets
            .iter()
            .copied()
            .filter(|t| t.is_finite())
            .reduce(f64::min),
        targets
            .iter()
            .copied()
            .filter(|t| t.is_finite())
            .reduce(f64::max),
        result.get("target_m").and_then(Value::as_f64),
    ) {
        (Some(a), Some(b), _) if a != b => format!(", targets {a:.2}–{b:.2} m"),
        (Some(a), _, _) => format!(", target {a:.2} m"),
        (None, _, Some(t)) => format!(", target {t:.2} m"),
        _ => String::new(),
    };
    history.hlines.push(HLine {
        y: 0.0,
        label: Some("target".into()),
        color: GRAY,
    });
    let count = n.len();
    history = history.series(
        &format!("range error ({hits} landed of {count})"),
        BLUE,
        Style::Dots,
        n.clone(),
        e,
    );
    if let Some(corr) = c.get("correction_range_m") {
        history = history.series(
            "learned range correction",
            ORANGE,
            Style::Line,
            n.clone(),
            corr,
        );
    }
    if let Some(learn) = result.get("learn_strikes").and_then(Value::as_f64) {
        history.vlines.push(VLine {
            x: learn + 0.5,
            label: "feedback settled".into(),
            color: GRAY,
        });
    }
    for (key, label) in [
        ("landing_error_rms_m", "range error RMS"),
        ("landing_error_rms_after_feedback_m", "after feedback"),
        ("lateral_error_rms_m", "lateral error RMS"),
    ] {
        if let Some(v) = result.get(key).and_then(Value::as_f64) {
            history = history.note(format!("{label} {:.1} cm", v * 100.0));
        }
    }
    let mut panels = vec![history];
    // The sideways panel only with a lateral error measured (a rig that
    // cannot see the landing has none: no panel on made-up axes).
    if let Some(lat) = c
        .get("lateral_error_m")
        .filter(|l| l.iter().zip(e).any(|(a, b)| a.is_finite() && b.is_finite()))
    {
        let mut scatter = Panel::new("lateral error (m)", "range error (m)");
        scatter.pad_x = true;
        scatter.hlines.push(HLine {
            y: 0.0,
            label: None,
            color: GRAY,
        });
        scatter = scatter.series("landings around the target", RED, Style::Crosses, lat, e);
        panels.push(scatter);
    }
    Ok(Figure {
        title: format!("Strikes: landing error and learned correction{target_text}"),
        panels,
        shared_x: false,
        points: count,
    })
}
