//! Pane 3, Friction ID: the sweep plan (axis, voltage range, steps), a
//! progress gauge, a live scatter of torque against velocity with both fitted
//! lines, and the fitted coefficients with their 95 % intervals and R² beside
//! the profile's values.

use crate::rig::AxisId;
use crate::tui::app::{FrictionField, InputTarget, State};
use crate::tui::friction::{DirectionFit, SweepPhase};
use crate::tui::theme::Theme;
use crate::tui::widgets::{block, num, padded};
use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::symbols::Marker;
use ratatui::text::{Line, Span};
use ratatui::widgets::{Axis, Chart, Dataset, Gauge, GraphType, LegendPosition, Paragraph};
use ratatui::Frame;

pub fn render(f: &mut Frame, area: Rect, s: &State, theme: &Theme) {
    if area.height == 0 || area.width == 0 {
        return;
    }
    let form = form_lines(s, theme);
    let table = coefficient_lines(s, theme);
    if area.width >= 90 {
        let [left, right] =
            Layout::horizontal([Constraint::Length(46), Constraint::Min(0)]).areas(area);
        let [form_r, gauge_r, table_r] = Layout::vertical([
            Constraint::Length(form.len() as u16 + 2),
            Constraint::Length(3),
            Constraint::Min(0),
        ])
        .areas(left);
        f.render_widget(
            Paragraph::new(form).block(block(theme, "sweep", false)),
            form_r,
        );
        render_gauge(f, gauge_r, s, theme);
        f.render_widget(
            Paragraph::new(table).block(block(theme, "fit (95 % CI) vs profile", false)),
            table_r,
        );
        render_scatter(f, right, s, theme);
    } else {
        // Narrow: the plan and gauge on one band, the table, then the chart if room.
        let [form_r, gauge_r, table_r, chart_r] = Layout::vertical([
            Constraint::Length(form.len() as u16 + 2),
            Constraint::Length(1),
            Constraint::Length(table.len() as u16 + 2),
            Constraint::Min(0),
        ])
        .areas(area);
        f.render_widget(
            Paragraph::new(form).block(block(theme, "sweep", false)),
            form_r,
        );
        render_gauge(f, gauge_r, s, theme);
        f.render_widget(
            Paragraph::new(table).block(block(theme, "fit (95 % CI) vs profile", false)),
            table_r,
        );
        render_scatter(f, chart_r, s, theme);
    }
}

fn form_lines<'a>(s: &State, theme: &Theme) -> Vec<Line<'a>> {
    let fr = &s.friction;
    FrictionField::ALL
        .iter()
        .enumerate()
        .map(|(i, field)| {
            let value = match field {
                FrictionField::Axis => fr.axis.name().to_string(),
                FrictionField::MinVoltage => format!("{} V", num(fr.v_min_v, 4)),
                FrictionField::MaxVoltage => format!("{} V", num(fr.v_max_v, 4)),
                FrictionField::Steps => format!("{} (both signs)", fr.steps),
            };
            let editing = s
                .input
                .as_ref()
                .filter(|inp| inp.target == InputTarget::Friction(*field));
            let (text, style) = match editing {
                Some(inp) => (format!("{}▏", inp.buffer), theme.editing),
                None if i == fr.selected && s.input.is_none() => (value, theme.selected),
                None => (value, theme.base),
            };
            Line::from(vec![
                Span::styled(format!("{:<14}", field.label()), theme.muted),
                Span::styled(text, style),
            ])
        })
        .collect()
}

fn render_gauge(f: &mut Frame, area: Rect, s: &State, theme: &Theme) {
    if area.height == 0 {
        return;
    }
    let (ratio, label) = match &s.friction.status {
        Some(st) => {
            let phase = match st.phase {
                SweepPhase::Running => "running",
                SweepPhase::Done => "done",
                SweepPhase::Cancelled => "cancelled",
                SweepPhase::Failed => "failed",
            };
            let detail = if st.phase == SweepPhase::Running {
                st.label.clone()
            } else {
                st.message.clone().unwrap_or_default()
            };
            (
                st.progress,
                format!("{phase} {:.0} % {detail}", st.progress * 100.0),
            )
        }
        None => (0.0, "idle: r runs the sweep (armed)".to_string()),
    };
    let mut g = Gauge::default()
        .gauge_style(theme.gauge)
        .ratio(ratio.clamp(0.0, 1.0))
        .label(Span::styled(label, theme.title));
    if area.height >= 3 {
        g = g.block(block(theme, "progress", false));
    }
    f.render_widget(g, area);
}

fn coefficient_lines<'a>(s: &State, theme: &Theme) -> Vec<Line<'a>> {
    let fit = s.friction.fit.as_ref();
    let axis = fit.map(|f| f.axis).unwrap_or(s.friction.axis);
    let pf = match axis {
        AxisId::Pan => &s.profile.pan.friction,
        AxisId::Tilt => &s.profile.tilt.friction,
    };
    let mut lines = vec![Line::from(Span::styled(
        format!("{:<4} {:<20} {:<9} {}", axis.name(), "fit", "R²", "profile"),
        theme.muted,
    ))];
    let row = |dir: &str, d: Option<DirectionFit>, prof_c: f64, prof_v: f64| {
        let (c, v, r2) = match d {
            Some(d) => (
                format!("{}±{}", num(d.coulomb_nm, 4), num(d.coulomb_ci95_nm, 2)),
                format!(
                    "{}±{}",
                    num(d.viscous_nm_s_per_rad, 3),
                    num(d.viscous_ci95_nm_s_per_rad, 2)
                ),
                num(d.r_squared, 4),
            ),
            None => ("—".into(), "—".into(), "—".into()),
        };
        vec![
            Line::from(vec![
                Span::styled(format!("{dir} Fc "), theme.muted),
                Span::styled(format!("{c:<20}"), theme.accent),
                Span::styled(format!("{r2:<9}"), theme.base),
                Span::styled(num(prof_c, 4), theme.muted),
            ]),
            Line::from(vec![
                Span::styled(format!("{dir} Fv "), theme.muted),
                Span::styled(format!("{v:<20}"), theme.accent),
                Span::styled(format!("{:<9}", ""), theme.base),
                Span::styled(num(prof_v, 4), theme.muted),
            ]),
        ]
    };
    lines.extend(row(
        "+",
        fit.and_then(|f| f.positive),
        pf.coulomb_positive_nm,
        pf.viscous_positive_nm_s_per_rad,
    ));
    lines.extend(row(
        "−",
        fit.and_then(|f| f.negative),
        pf.coulomb_negative_nm,
        pf.viscous_negative_nm_s_per_rad,
    ));
    lines.push(Line::from(Span::styled(
        "Fc N·m, Fv N·m·s/rad",
        theme.muted,
    )));
    if let Some(note) = fit.and_then(|f| f.note.clone()) {
        lines.push(Line::from(Span::styled(note, theme.muted)));
    }
    if s.friction.saved {
        lines.push(Line::from(Span::styled("saved to the profile", theme.ok)));
    } else if fit.is_some() {
        lines.push(Line::from(Span::styled(
            "s saves (asks first)",
            theme.key_hint,
        )));
    }
    lines
}

fn render_scatter(f: &mut Frame, area: Rect, s: &State, theme: &Theme) {
    if area.height < 5 || area.width < 12 {
        return;
    }
    let pts = &s.friction.points;
    let kept: Vec<(f64, f64)> = pts
        .iter()
        .filter(|p| !p.flagged)
        .map(|p| (p.velocity_rad_s, p.torque_nm))
        .filter(|(x, y)| x.is_finite() && y.is_finite())
        .collect();
    let flagged: Vec<(f64, f64)> = pts
        .iter()
        .filter(|p| p.flagged)
        .map(|p| (p.velocity_rad_s, p.torque_nm))
        .filter(|(x, y)| x.is_finite() && y.is_finite())
        .collect();
    let all = kept.iter().chain(flagged.iter());
    let (mut x_lo, mut x_hi, mut y_lo, mut y_hi) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    for (x, y) in all {
        x_lo = x_lo.min(*x);
        x_hi = x_hi.max(*x);
        y_lo = y_lo.min(*y);
        y_hi = y_hi.max(*y);
    }
    let (x_lo, x_hi) = padded(x_lo, x_hi, 2.0);
    let (y_lo, y_hi) = padded(y_lo, y_hi, 0.2);
    let mut pos_line = Vec::new();
    let mut neg_line = Vec::new();
    if let Some(fit) = &s.friction.fit {
        if let Some(d) = fit.positive {
            pos_line = vec![
                (0.0, d.coulomb_nm),
                (x_hi, d.coulomb_nm + d.viscous_nm_s_per_rad * x_hi),
            ];
        }
        if let Some(d) = fit.negative {
            neg_line = vec![
                (x_lo, -d.coulomb_nm + d.viscous_nm_s_per_rad * x_lo),
                (0.0, -d.coulomb_nm),
            ];
        }
    }
    // Points last so the fitted lines do not hide them.
    let datasets = vec![
        Dataset::default()
            .name("fit +")
            .marker(Marker::Braille)
            .graph_type(GraphType::Line)
            .style(theme.fit_positive)
            .data(&pos_line),
        Dataset::default()
            .name("fit −")
            .marker(Marker::Braille)
            .graph_type(GraphType::Line)
            .style(theme.fit_negative)
            .data(&neg_line),
        Dataset::default()
            .name("flagged")
            .marker(Marker::Block)
            .graph_type(GraphType::Scatter)
            .style(theme.warn)
            .data(&flagged),
        Dataset::default()
            .name("points")
            .marker(Marker::Dot)
            .graph_type(GraphType::Scatter)
            .style(theme.points)
            .data(&kept),
    ];
    let chart = Chart::new(datasets)
        .block(block(theme, "torque (N·m) vs velocity (rad/s)", false))
        .style(theme.base)
        .legend_position(Some(LegendPosition::TopLeft))
        .hidden_legend_constraints((Constraint::Percentage(50), Constraint::Percentage(50)))
        .x_axis(
            Axis::default()
                .style(theme.muted)
                .bounds([x_lo, x_hi])
                .labels([num(x_lo, 3), "0".into(), num(x_hi, 3)]),
        )
        .y_axis(
            Axis::default()
                .style(theme.muted)
                .bounds([y_lo, y_hi])
                .labels([num(y_lo, 3), num(y_hi, 3)]),
        );
    f.render_widget(chart, area);
}
