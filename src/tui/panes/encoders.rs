//! Pane 1, Encoders: live charts of pan and tilt — position (measured and
//! reference), velocity (differenced, the loop's estimate, reference) and
//! torque — over a zoomable time window. Wide terminals show both axes side
//! by side; narrow ones show one (x switches) and drop charts that do not fit.

use crate::rig::{AxisId, AxisMode};
use crate::tui::app::State;
use crate::tui::series::{AxisSeries, Channel};
use crate::tui::theme::Theme;
use crate::tui::widgets::{block, num, padded, union};
use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::style::Style;
use ratatui::symbols::Marker;
use ratatui::text::{Line, Span};
use ratatui::widgets::{Axis, Chart, Dataset, GraphType, LegendPosition, Paragraph};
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

pub fn render(f: &mut Frame, area: Rect, s: &State, theme: &Theme) {
    if area.height == 0 || area.width == 0 {
        return;
    }
    let e = &s.encoders;
    let [head, body] = Layout::vertical([Constraint::Length(1), Constraint::Min(0)]).areas(area);
    let mut spans = vec![
        Span::styled(format!("window {} s", num(e.window_s(), 3)), theme.accent),
        Span::styled(
            format!(
                " · autoscale {} · step {} rad · pan {} · tilt {}",
                if e.autoscale { "on" } else { "off" },
                num(e.step_size_rad(), 3),
                format!("{:?}", e.controller[0]).to_uppercase(),
                format!("{:?}", e.controller[1]).to_uppercase()
            ),
            theme.muted,
        ),
    ];
    if e.paused {
        spans.push(Span::styled(
            format!("  PAUSED ({} samples not shown)", e.skipped),
            theme.warn,
        ));
    }
    f.render_widget(Paragraph::new(Line::from(spans)), head);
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
        render_axis(f, *col, s, theme, *axis);
    }
}

fn render_axis(f: &mut Frame, area: Rect, s: &State, theme: &Theme, axis: AxisId) {
    let e = &s.encoders;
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
        Span::styled(format!(" {}", mode_name(s.status.modes[a])), theme.muted),
    ]);
    let [line, charts] = Layout::vertical([Constraint::Length(1), Constraint::Min(0)]).areas(area);
    f.render_widget(Paragraph::new(readout), line);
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
    let (t0, t1) = e.view_span();
    for (i, rect) in rows.iter().enumerate() {
        render_chart(f, *rect, s, theme, a, i, t0, t1);
    }
}

#[allow(clippy::too_many_arguments)]
fn render_chart(
    f: &mut Frame,
    area: Rect,
    s: &State,
    theme: &Theme,
    axis: usize,
    chart: usize,
    t0: f64,
    t1: f64,
) {
    let e = &s.encoders;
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
    let (lo, hi) = range.map_or((-1.0, 1.0), |(l, h)| padded(l, h, min_span));
    let datasets: Vec<Dataset> = chans
        .iter()
        .zip(data.iter())
        .map(|((ch, label), pts)| {
            Dataset::default()
                .name(*label)
                .marker(Marker::Braille)
                .graph_type(GraphType::Line)
                .style(channel_style(theme, *ch))
                .data(pts)
        })
        .collect();
    let title = format!("{name} ({unit})");
    let chart_widget = Chart::new(datasets)
        .block(block(theme, &title, false))
        .style(theme.base)
        .legend_position(Some(LegendPosition::TopLeft))
        .hidden_legend_constraints((Constraint::Percentage(60), Constraint::Percentage(60)))
        .x_axis(
            Axis::default()
                .style(theme.muted)
                .bounds([t0, t1.max(t0 + 1e-6)])
                .labels([format!("{t0:.1} s"), format!("{t1:.1} s")]),
        )
        .y_axis(
            Axis::default()
                .style(theme.muted)
                .bounds([lo, hi])
                .labels([num(lo, 3), num(hi, 3)]),
        );
    f.render_widget(chart_widget, area);
}
