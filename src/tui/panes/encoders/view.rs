//! Pane 1, Encoders: live charts of pan and tilt — position (measured and
//! reference), velocity (differenced, the loop's estimate, reference) and
//! torque — over a zoomable time window. Wide terminals show both axes side
//! by side; narrow ones show one (x switches) and drop charts that do not fit.

use super::super::ViewCtx;
use super::step_watch::pack;
use super::{EncodersState, READ_SERIES};
use crate::rig::{AxisId, AxisMode};
use crate::tui::series::{AxisSeries, Channel};
use crate::tui::theme::Theme;
use crate::tui::widgets::line_chart::{ChartAxis, LineChart, Series};
use crate::tui::widgets::{block, num, padded, union};
use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::style::Style;
use ratatui::text::{Line, Span};
use ratatui::widgets::Paragraph;
use ratatui::Frame;

/// A chart: its name, unit, and channels with their legend names.
type ChartSpec = (
    &'static str,
    &'static str,
    &'static [(Channel, &'static str)],
);

/// The three charts of an axis.
const CHARTS: [ChartSpec; 3] = [
    (
        "position",
        "rad",
        &[
            (Channel::Position, "measured"),
            (Channel::ReferencePosition, "reference"),
        ],
    ),
    (
        "velocity",
        "rad/s",
        &[
            (Channel::VelocityMeasured, "differenced"),
            (Channel::VelocityEstimated, "estimated"),
            (Channel::VelocityReference, "reference"),
        ],
    ),
    ("torque", "N·m", &[(Channel::Torque, "torque")]),
];

/// The y range chart `chart` of `axis` would autoscale to.
pub fn chart_bounds(
    series: &AxisSeries,
    axis: usize,
    chart: usize,
    t0: f64,
    t1: f64,
) -> Option<(f64, f64)> {
    let (_, _, chans) = CHARTS.get(chart)?;
    chans.iter().fold(None, |acc, (ch, _)| {
        union(acc, series.bounds(axis, *ch, t0, t1))
    })
}

/// Steps the charts' time span moves in, per window.
const SCROLL_STEPS: f64 = 5.0;

/// The charts' time span: a window as long as `span`, whose end moves on in
/// steps of a fifth of the window. Between steps only the newest cells of a
/// chart change; a chart scrolled every frame would redraw all its cells
/// (most of what the console writes to the terminal).
pub fn stepped_span((t0, t1): (f64, f64)) -> (f64, f64) {
    let w = t1 - t0;
    if !(w > 0.0 && t1.is_finite() && t0.is_finite()) {
        return (t0, t1);
    }
    let step = w / SCROLL_STEPS;
    let end = (t1 / step).ceil() * step;
    (end - w, end)
}

/// Autoscaled bounds rounded out to a grid of about a quarter of the span
/// (1, 2 or 5 × a power of ten), so they move only when the data crosses a
/// grid line, not with every sample.
pub fn on_grid(lo: f64, hi: f64) -> (f64, f64) {
    let span = hi - lo;
    if !(span > 0.0 && span.is_finite()) {
        return (lo, hi);
    }
    let rough = span / 4.0;
    let p = 10f64.powf(rough.log10().floor());
    let step = p * match rough / p {
        m if m <= 1.0 => 1.0,
        m if m <= 2.0 => 2.0,
        m if m <= 5.0 => 5.0,
        _ => 10.0,
    };
    ((lo / step).floor() * step, (hi / step).ceil() * step)
}

fn channel_style(theme: &Theme, ch: Channel) -> Style {
    match ch {
        Channel::Position | Channel::VelocityMeasured => theme.measured,
        Channel::VelocityEstimated => theme.estimated,
        Channel::ReferencePosition | Channel::VelocityReference => theme.reference,
        Channel::Torque => theme.torque,
    }
}

fn mode_name(m: AxisMode) -> &'static str {
    match m {
        AxisMode::Idle => "idle",
        AxisMode::Hold => "hold",
        AxisMode::Track => "track",
        AxisMode::Voltage => "voltage",
    }
}

pub fn render(f: &mut Frame, area: Rect, s: &EncodersState, cx: &ViewCtx, theme: &Theme) {
    if area.height == 0 || area.width == 0 {
        return;
    }
    let e = s;
    // The header's pieces, packed to the width (none cut on a narrow terminal).
    let mut chunks = vec![
        format!("window {} s", num(e.window_s(), 3)),
        format!("autoscale {}", if e.autoscale { "on" } else { "off" }),
        format!("step {} rad", num(e.step_size_rad(), 3)),
        format!("pan {}", format!("{:?}", e.controller[0]).to_uppercase()),
        format!("tilt {}", format!("{:?}", e.controller[1]).to_uppercase()),
    ];
    if e.paused {
        chunks.push(format!("PAUSED ({} samples not shown)", e.skipped));
    }
    let head_rows = pack(&chunks, area.width as usize);
    let [head, body] = Layout::vertical([
        Constraint::Length((head_rows.len() as u16).min(area.height)),
        Constraint::Min(0),
    ])
    .areas(area);
    let head_lines: Vec<Line> = head_rows
        .into_iter()
        .enumerate()
        .map(|(i, r)| {
            let style = if r.contains("PAUSED") {
                theme.warn
            } else if i == 0 {
                theme.accent
            } else {
                theme.muted
            };
            Line::from(Span::styled(r, style))
        })
        .collect();
    f.render_widget(Paragraph::new(head_lines), head);
    // The last step's figures and the previous step's, packed to the width.
    let width = body.width as usize;
    let mut step_rows: Vec<(String, Style)> = Vec::new();
    if let Some(c) = &e.steps.current {
        for r in super::step_watch::pack(&super::step_watch::record_chunks(c, "step"), width) {
            step_rows.push((r, theme.base));
        }
    }
    if let Some(p) = &e.steps.previous {
        for r in super::step_watch::pack(&super::step_watch::record_chunks(p, "prev"), width) {
            step_rows.push((r, theme.muted));
        }
    }
    let n = (step_rows.len() as u16).min(body.height / 2);
    let [steps_area, body] =
        Layout::vertical([Constraint::Length(n), Constraint::Min(0)]).areas(body);
    let lines: Vec<Line> = step_rows
        .into_iter()
        .map(|(r, st)| Line::from(Span::styled(r, st)))
        .collect();
    f.render_widget(Paragraph::new(lines), steps_area);
    if body.height == 0 {
        return;
    }
    let axes: Vec<AxisId> = if body.width >= 100 {
        vec![AxisId::Pan, AxisId::Tilt]
    } else {
        vec![e.axis]
    };
    let cols =
        Layout::horizontal(vec![Constraint::Ratio(1, axes.len() as u32); axes.len()]).split(body);
    for (axis, col) in axes.iter().zip(cols.iter()) {
        render_axis(f, *col, s, cx, theme, *axis);
    }
}

fn render_axis(
    f: &mut Frame,
    area: Rect,
    s: &EncodersState,
    cx: &ViewCtx,
    theme: &Theme,
    axis: AxisId,
) {
    let e = s;
    let a = axis.index();
    let latest = |ch| e.series.latest(a, ch);
    let fmt = |v: Option<f64>, d: usize| v.map_or("—".to_string(), |v| format!("{v:.d$}"));
    let readout = Line::from(vec![
        Span::styled(format!("{} ", axis.name()), theme.title),
        Span::styled(
            format!(
                "{} rad ref {} · {} rad/s · {} N·m",
                fmt(latest(Channel::Position), 4),
                fmt(latest(Channel::ReferencePosition), 4),
                fmt(latest(Channel::VelocityEstimated), 2),
                fmt(latest(Channel::Torque), 3),
            ),
            theme.base,
        ),
        Span::styled(format!(" {}", mode_name(cx.modes[a])), theme.muted),
    ]);
    // One column short of the area: the axes side by side keep a gap.
    let width = (area.width as usize).saturating_sub(1).max(1);
    let mut extra: Vec<Line> = Vec::new();
    for (row, style) in cursor_rows(e, a, width) {
        extra.push(Line::from(Span::styled(row, style(theme))));
    }
    if e.stats_shown {
        for row in stats_rows(e, a, width) {
            extra.push(Line::from(Span::styled(row, theme.base)));
        }
    }
    // The readings and statistics first; the charts get what is left.
    let n_extra = (extra.len() as u16).min(area.height.saturating_sub(1));
    let [line, extra_area, charts] = Layout::vertical([
        Constraint::Length(1),
        Constraint::Length(n_extra),
        Constraint::Min(0),
    ])
    .areas(area);
    f.render_widget(Paragraph::new(readout), line);
    f.render_widget(Paragraph::new(extra), extra_area);
    // Each chart needs about 5 rows to say anything; drop the lower ones first.
    let n = match charts.height {
        h if h >= 24 => 3,
        h if h >= 10 => 2,
        h if h >= 4 => 1,
        _ => 0,
    };
    if n == 0 || charts.width < 8 {
        return;
    }
    let rows = Layout::vertical(vec![Constraint::Ratio(1, n as u32); n]).split(charts);
    let (t0, t1) = stepped_span(e.view_span());
    for (i, rect) in rows.iter().enumerate() {
        render_chart(f, *rect, s, theme, a, i, t0, t1);
    }
}

#[allow(clippy::too_many_arguments)]
fn render_chart(
    f: &mut Frame,
    area: Rect,
    s: &EncodersState,
    theme: &Theme,
    axis: usize,
    chart: usize,
    t0: f64,
    t1: f64,
) {
    let e = s;
    let (name, unit, chans) = CHARTS[chart];
    let buckets = (area.width as usize).saturating_sub(10).max(2);
    let data: Vec<Vec<(f64, f64)>> = chans
        .iter()
        .map(|(ch, _)| e.series.decimated(axis, *ch, t0, t1, buckets))
        .collect();
    // Min/max decimation keeps each bucket's extremes, so the decimated
    // points have the same range as the raw ones: no second pass needed.
    let data_range = data.iter().flatten().filter(|p| p.1.is_finite()).fold(
        None,
        |acc: Option<(f64, f64)>, p| {
            Some(acc.map_or((p.1, p.1), |(lo, hi)| (lo.min(p.1), hi.max(p.1))))
        },
    );
    let range = if e.autoscale {
        data_range
    } else {
        e.fixed_ranges[axis][chart].or(data_range)
    };
    let min_span = match chart {
        0 => 0.02,
        1 => 0.5,
        _ => 0.02,
    };
    let (lo, hi) = range.map_or((-1.0, 1.0), |(l, h)| {
        let (l, h) = padded(l, h, min_span);
        if e.autoscale {
            on_grid(l, h)
        } else {
            (l, h)
        }
    });
    let mut series: Vec<Series> = chans
        .iter()
        .zip(data.iter())
        .map(|((ch, label), pts)| Series {
            name: label,
            style: channel_style(theme, *ch),
            points: pts,
        })
        .collect();
    // The cursor and the marks: vertical lines across the chart.
    let marks = cursor_lines(e, lo, hi, t0, t1);
    for (name, pts) in &marks {
        series.push(Series {
            name,
            style: if *name == "cursor" {
                theme.warn
            } else {
                theme.accent
            },
            points: pts,
        });
    }
    let title = format!("{name} ({unit})");
    // The cells of ratatui's `Chart` with Braille line datasets, drawn in
    // one pass (see `widgets::line_chart`).
    let chart_widget = LineChart {
        block: block(theme, &title, false),
        style: theme.base,
        x: ChartAxis {
            bounds: [t0, t1.max(t0 + 1e-6)],
            labels: [format!("{t0:.1} s"), format!("{t1:.1} s")],
            style: theme.muted,
        },
        y: ChartAxis {
            bounds: [lo, hi],
            labels: [num(lo, 3), num(hi, 3)],
            style: theme.muted,
        },
        series,
        legend_max_percent: 60,
    };
    #[cfg(test)]
    if RATATUI_CHART.get() {
        return f.render_widget(chart_widget.to_ratatui(), area);
    }
    f.render_widget(&chart_widget, area);
}

#[cfg(test)]
thread_local! {
    /// Draw the charts with ratatui's own `Chart` (the tests compare).
    pub(super) static RATATUI_CHART: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Vertical lines at the cursor and the marks within the chart's span.
fn cursor_lines(
    e: &EncodersState,
    lo: f64,
    hi: f64,
    t0: f64,
    t1: f64,
) -> Vec<(&'static str, Vec<(f64, f64)>)> {
    let Some(c) = e.cursor else {
        return Vec::new();
    };
    [("cursor", Some(c.t_s)), ("A", c.a_s), ("B", c.b_s)]
        .into_iter()
        .filter_map(|(n, t)| {
            t.filter(|t| (t0..=t1).contains(t))
                .map(|t| (n, vec![(t, lo), (t, hi)]))
        })
        .collect()
}

type RowStyle = fn(&Theme) -> Style;

/// The cursor's reading of every series (the sample at or before it), and
/// with both marks set, A, B and the deltas B − A: rows packed to `width`.
pub fn cursor_rows(e: &EncodersState, axis: usize, width: usize) -> Vec<(String, RowStyle)> {
    let Some(c) = e.cursor else {
        return Vec::new();
    };
    let mut out: Vec<(String, RowStyle)> = Vec::new();
    let names = READ_SERIES
        .iter()
        .map(|(_, n, u)| (*n, *u))
        .chain([("err", "rad")]);
    let reading = |label: &str, t: f64| -> Vec<String> {
        match e.read_at(axis, t) {
            None => vec![format!("{label} {t:.3} s: no sample")],
            Some((ts, v)) => {
                let mut chunks = vec![format!("{label} {ts:.3} s")];
                chunks.extend(
                    names
                        .clone()
                        .zip(v)
                        .map(|((n, u), x)| format!("{n} {} {u}", num(x, 4))),
                );
                chunks
            }
        }
    };
    for r in pack(&reading("cursor", c.t_s), width) {
        out.push((r, |t: &Theme| t.warn));
    }
    if let (Some(a), Some(b)) = (c.a_s, c.b_s) {
        if let (Some((ta, va)), Some((tb, vb))) = (e.read_at(axis, a), e.read_at(axis, b)) {
            let mut chunks = vec![format!("A {ta:.3} s · B {tb:.3} s · Δt {:.3} s", tb - ta)];
            chunks.extend(
                names
                    .clone()
                    .zip(va.iter().zip(vb))
                    .map(|((n, u), (x, y))| format!("Δ{n} {} {u}", num(y - x, 4))),
            );
            for r in pack(&chunks, width) {
                out.push((r, |t: &Theme| t.accent));
            }
        }
    } else {
        let set = |m: Option<f64>| m.map_or("—".to_string(), |t| format!("{t:.3} s"));
        out.push((
            format!("A {} · B {} (a, b set them)", set(c.a_s), set(c.b_s)),
            |t: &Theme| t.muted,
        ));
    }
    out
}

/// The window statistics of `axis` (A–B, else the visible window), one
/// series a row (packed to `width`).
pub fn stats_rows(e: &EncodersState, axis: usize, width: usize) -> Vec<String> {
    let (t0, t1) = e.stats_span();
    let span = if matches!(e.cursor, Some(c) if c.a_s.is_some() && c.b_s.is_some()) {
        "A–B"
    } else {
        "window"
    };
    let mut out = vec![format!(
        "stats {span} {t0:.3}–{t1:.3} s (μ σ rms min max p-p)"
    )];
    for st in e.window_stats(axis) {
        let chunks = vec![
            format!("{} n {}", st.name, st.n),
            format!("μ {}", num(st.mean, 4)),
            format!("σ {}", num(st.std, 4)),
            format!("rms {}", num(st.rms, 4)),
            format!("min {}", num(st.min, 4)),
            format!("max {}", num(st.max, 4)),
            format!("p-p {}", num(st.peak_to_peak, 4)),
        ];
        out.extend(pack(&chunks, width));
    }
    out
}
