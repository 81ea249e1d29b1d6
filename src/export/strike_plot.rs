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
        panels.push(scatter_panel(c, result, lat, e, &targets));
    }
    Ok(Figure {
        title: format!("Strikes: landing error and learned correction{target_text}"),
        panels,
        shared_x: false,
        points: count,
    })
}

/// The landings around the target point: across the target line against
/// along it (the range along the line from the landing's distance and its
/// lateral offset, when the rows have them), each marked by the
/// face-squaring choice (met square, on the line; or the face turned to a
/// ball beyond its room), with the 2-D error's RMS.
fn scatter_panel<'a>(
    c: &Columns<'a>,
    result: &Value,
    lat: &'a [f64],
    e: &'a [f64],
    targets: &[f64],
) -> Panel<'a> {
    let n = lat.len();
    let target_of = |k: usize| {
        targets
            .get(k)
            .copied()
            .filter(|t| t.is_finite())
            .or_else(|| result.get("target_m").and_then(Value::as_f64))
    };
    // Along the line: √(d² − lat²) − target; without the distance, the
    // distance error stands in.
    let along: Vec<f64> = match c.get("landing_m") {
        Some(d) => (0..n)
            .map(|k| match target_of(k) {
                Some(t) if d[k].is_finite() && lat[k].is_finite() => {
                    (d[k] * d[k] - lat[k] * lat[k]).max(0.0).sqrt() - t
                }
                _ => e[k],
            })
            .collect(),
        None => e.to_vec(),
    };
    let square = c.get("met_square");
    let mut panel = Panel::new(
        "across the target line (m)",
        "along it, past the target (m)",
    );
    panel.pad_x = true;
    panel.hlines.push(HLine {
        y: 0.0,
        label: None,
        color: GRAY,
    });
    panel.vlines.push(VLine {
        x: 0.0,
        label: "target".into(),
        color: GRAY,
    });
    let pick = |want: Option<bool>| {
        let (mut x, mut y) = (Vec::new(), Vec::new());
        for k in 0..n {
            let s = square
                .and_then(|q| q.get(k))
                .copied()
                .filter(|v| v.is_finite());
            let is = s.map(|v| v != 0.0);
            if want.is_none() || is == want {
                x.push(lat[k]);
                y.push(along[k]);
            }
        }
        (x, y)
    };
    let landed = |x: &[f64], y: &[f64]| {
        x.iter()
            .zip(y)
            .filter(|(a, b)| a.is_finite() && b.is_finite())
            .count()
    };
    match square.filter(|q| q.iter().any(|v| v.is_finite())) {
        Some(_) => {
            for (want, label, color) in [
                (Some(true), "met square (on the line)", BLUE),
                (Some(false), "face turned to the ball", RED),
            ] {
                let (x, y) = pick(want);
                if landed(&x, &y) > 0 {
                    let label = format!("{label}: {}", landed(&x, &y));
                    panel = panel.series(&label, color, Style::Crosses, x, y);
                }
            }
        }
        None => {
            let (x, y) = pick(None);
            panel = panel.series("landings around the target", RED, Style::Crosses, x, y);
        }
    }
    let d2: Vec<f64> = (0..n)
        .filter(|&k| lat[k].is_finite() && along[k].is_finite())
        .map(|k| lat[k].hypot(along[k]))
        .collect();
    if !d2.is_empty() {
        let rms = (d2.iter().map(|v| v * v).sum::<f64>() / d2.len() as f64).sqrt();
        panel = panel.note(format!("2-D error RMS {:.1} cm", rms * 100.0));
    }
    let f = |k: &str| result.get(k).and_then(Value::as_f64);
    if let (Some(frac), Some(k)) = (f("face_square_fraction"), f("face_edge_sigmas")) {
        let limit = match f("lateral_limit_m") {
            Some(l) if l > 0.0 => format!("; balls sent over {l:.2} m across let go"),
            _ => String::new(),
        };
        panel = panel.note(format!(
            "face squared up to {:.0} % of its radius, {k:.1} σ inside its edge{limit}",
            frac * 100.0
        ));
    }
    panel
}

#[cfg(test)]
mod tests {
    use crate::export::plots::build_figure;
    use serde_json::json;

    /// The landings scattered around the target point: along the line from
    /// each landing's distance and lateral, split by the face-squaring
    /// choice, with the 2-D RMS and the choice's settings noted.
    #[test]
    fn the_scatter_is_around_the_target_point_marked_by_the_face_squaring_choice() {
        let strike = [0.0, 1.0, 2.0, 3.0];
        let lat = [0.0, 0.3, -0.4, f64::NAN];
        let target = [2.0; 4];
        // Distances: on the line 5 cm long; 0.3 across at 2.0 along; 0.4
        // across 10 cm short; a miss.
        let landing = [2.05, 2.0f64.hypot(0.3), 1.9f64.hypot(0.4), f64::NAN];
        let error: Vec<f64> = landing.iter().map(|d| d - 2.0).collect();
        let square = [1.0, 0.0, 0.0, f64::NAN];
        let cols: Vec<(&str, &[f64])> = vec![
            ("strike", &strike),
            ("error_m", &error),
            ("lateral_error_m", &lat),
            ("target_m", &target),
            ("landing_m", &landing),
            ("met_square", &square),
        ];
        let result =
            json!({"face_square_fraction": 0.9, "face_edge_sigmas": 2.0, "lateral_limit_m": 0.0});
        let fig = build_figure("strikes", &cols, &result).unwrap();
        let p = &fig.panels[1];
        let labels: Vec<&str> = p.series.iter().map(|s| s.label.as_str()).collect();
        assert_eq!(
            labels,
            ["met square (on the line): 1", "face turned to the ball: 2"]
        );
        assert!((p.series[0].y[0] - 0.05).abs() < 1e-12);
        let turned = &p.series[1];
        assert_eq!(turned.x.to_vec(), vec![0.3, -0.4]);
        assert!(turned.y[0].abs() < 1e-12 && (turned.y[1] + 0.1).abs() < 1e-12);
        let rms = ((0.05f64.powi(2) + 0.3f64.powi(2) + 0.1f64.hypot(0.4).powi(2)) / 3.0).sqrt();
        let want = format!("2-D error RMS {:.1} cm", rms * 100.0);
        assert!(p.notes.contains(&want), "{:?}", p.notes);
        assert!(
            p.notes.iter().any(|n| n.contains("90 % of its radius")),
            "{:?}",
            p.notes
        );
        // Rows without the choice (an older log): one series of all.
        let fig = build_figure("strikes", &cols[..5], &json!({})).unwrap();
        assert_eq!(fig.panels[1].series.len(), 1);
        assert_eq!(fig.panels[1].series[0].x.len(), 4);
    }
}
