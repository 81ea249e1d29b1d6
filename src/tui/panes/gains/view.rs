//! Pane 4, Gains: the PID gains of both axes and the pan's LQR and Kalman
//! weights — draft, live and profile values side by side — the LQG gains the
//! draft's weights give, why a value was rejected, and the diff against the
//! profile.

use super::super::ViewCtx;
use super::{GainField, GainsState};
use crate::rig::{AxisId, ControllerKind};
use crate::tui::action::PaneId;
use crate::tui::effect::InputTarget;
use crate::tui::theme::Theme;
use crate::tui::widgets::{block, num};
use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::text::{Line, Span};
use ratatui::widgets::{Cell, Paragraph, Row, Table, TableState, Wrap};
use ratatui::Frame;

pub fn render(f: &mut Frame, area: Rect, s: &GainsState, cx: &ViewCtx, theme: &Theme) {
    if area.height == 0 || area.width == 0 {
        return;
    }
    let side = side_lines(s, cx, theme);
    // The table's rows, its header and its borders.
    let table_h = GainField::ALL.len() as u16 + 3;
    if area.width >= 100 && area.height >= table_h {
        let [l, r] = Layout::horizontal([Constraint::Min(60), Constraint::Length(44)]).areas(area);
        render_table(f, l, s, cx, theme, true);
        render_design(f, r, side, "design", theme);
        return;
    }
    let side_h = wrapped_rows(&side, area.width.saturating_sub(2)) + 2;
    if area.height >= table_h + side_h {
        let [l, r] =
            Layout::vertical([Constraint::Length(table_h), Constraint::Min(0)]).areas(area);
        render_table(f, l, s, cx, theme, area.width >= 64);
        render_design(f, r, side, "design", theme);
    } else if s.design_view {
        // Too small for both: the design panel alone, `v` back.
        render_design(f, area, side, "design (v: the table)", theme);
    } else {
        let [l, r] = Layout::vertical([Constraint::Min(0), Constraint::Length(3)]).areas(area);
        render_table(f, l, s, cx, theme, area.width >= 64);
        let summary = Line::from(vec![
            if s.draft_pending() {
                Span::styled("draft differs from live · ", theme.warn)
            } else {
                Span::styled("draft = live · ", theme.ok)
            },
            Span::styled("v shows the design panel", theme.key_hint),
        ]);
        f.render_widget(
            Paragraph::new(summary).block(block(theme, "design", false)),
            r,
        );
    }
}

/// Rows `lines` take wrapped at `width` columns (a word-wrapped line may
/// take a row more than its width alone says).
fn wrapped_rows(lines: &[Line], width: u16) -> u16 {
    let w = width.max(1) as usize;
    lines
        .iter()
        .map(|l| match l.width() {
            n if n <= w => 1,
            n => n.div_ceil(w) + 1,
        })
        .sum::<usize>()
        .min(u16::MAX as usize) as u16
}

/// The design panel, wrapped; when its lines do not fit, the last row says
/// how many are not shown.
fn render_design(f: &mut Frame, area: Rect, mut side: Vec<Line<'_>>, title: &str, theme: &Theme) {
    let inner_h = area.height.saturating_sub(2);
    let need = wrapped_rows(&side, area.width.saturating_sub(2));
    if need > inner_h && inner_h > 0 {
        // Keep whole lines that fit in all but the last row.
        let w = area.width.saturating_sub(2);
        let mut used = 0;
        let mut keep = 0;
        for l in &side {
            let r = wrapped_rows(std::slice::from_ref(l), w);
            if used + r > inner_h - 1 {
                break;
            }
            used += r;
            keep += 1;
        }
        let hidden = side.len() - keep;
        side.truncate(keep);
        side.push(Line::from(Span::styled(
            format!("… {hidden} more line(s): a taller terminal shows them"),
            theme.warn,
        )));
    }
    f.render_widget(
        Paragraph::new(side)
            .wrap(Wrap { trim: false })
            .block(block(theme, title, false)),
        area,
    );
}

fn render_table(
    f: &mut Frame,
    area: Rect,
    s: &GainsState,
    cx: &ViewCtx,
    theme: &Theme,
    full: bool,
) {
    let g = s;
    let rows: Vec<Row> = GainField::ALL
        .iter()
        .enumerate()
        .map(|(i, field)| {
            let (group, name, unit) = field.describe();
            let draft = field.get(&g.draft);
            let live = field.get(&g.applied);
            let prof = field.get(&g.profile);
            let editing = cx.editing(PaneId::Gains, i);
            let draft_cell = match editing {
                Some(inp) => Cell::from(format!("{}▏", inp.buffer)).style(theme.editing),
                None if draft != live => Cell::from(num(draft, 5)).style(theme.warn),
                None => Cell::from(num(draft, 5)),
            };
            let live_cell = if live != prof {
                Cell::from(num(live, 5)).style(theme.accent)
            } else {
                Cell::from(num(live, 5))
            };
            let style = if i == g.selected && cx.input.is_none() {
                theme.selected
            } else {
                theme.base
            };
            // A PID the axis does not run now is the preset: marked so.
            let preset = match field {
                GainField::Kp(a)
                | GainField::Ki(a)
                | GainField::Kd(a)
                | GainField::DerivativePole(a)
                | GainField::IntegratorLimit(a) => {
                    cx.controllers[(*a).min(1)] != ControllerKind::Pid
                }
                _ => cx.controllers[0] != ControllerKind::Lqg,
            };
            let group_cell = if preset {
                Cell::from(format!("{group}*")).style(theme.muted)
            } else {
                Cell::from(group).style(theme.accent)
            };
            let mut cells = vec![group_cell, Cell::from(name), draft_cell, live_cell];
            if full {
                cells.push(Cell::from(num(prof, 5)).style(theme.muted));
                cells.push(Cell::from(unit).style(theme.muted));
            }
            Row::new(cells).style(style)
        })
        .collect();
    let mut widths = vec![
        Constraint::Length(10),
        Constraint::Length(16),
        Constraint::Length(10),
        Constraint::Length(10),
    ];
    let mut header = vec!["", "", "draft", "live"];
    if full {
        widths.push(Constraint::Length(10));
        widths.push(Constraint::Min(6));
        header.extend(["profile", "unit"]);
    }
    let table = Table::new(rows, widths)
        .header(Row::new(header).style(theme.title))
        .block(block(theme, "gains (Enter edits, a applies)", false))
        .style(theme.base);
    let mut ts = TableState::default().with_selected(Some(g.selected));
    f.render_stateful_widget(table, area, &mut ts);
}

/// What each axis runs now, with its parameters: the model-based
/// controller's designed gains, or where the table's rows are.
fn running_lines<'a>(cx: &ViewCtx, theme: &Theme) -> Vec<Line<'a>> {
    let mut lines = vec![Line::from(Span::styled("running now:", theme.title))];
    for axis in AxisId::ALL {
        let kind = cx.controllers[axis.index()];
        let text = match kind {
            ControllerKind::Model => {
                let c = match axis {
                    AxisId::Pan => crate::control::tilt::design_pan(cx.profile),
                    AxisId::Tilt => crate::control::tilt::design(cx.profile),
                };
                format!(
                    "model kp {} kd {} ki {}",
                    num(c.kp_nm_per_rad, 4),
                    num(c.kd_nm_s_per_rad, 4),
                    num(c.ki_nm_per_rad_s, 4)
                )
            }
            ControllerKind::Pid => "PID: the table's rows".into(),
            ControllerKind::Lqg => "LQG: the LQR and Kalman rows".into(),
        };
        lines.push(Line::from(vec![
            Span::styled(format!("  {:<5}", axis.name()), theme.muted),
            Span::styled(text, theme.accent),
        ]));
    }
    lines.push(Line::from(Span::styled(
        "  * a preset the axis does not run now",
        theme.muted,
    )));
    lines
}

fn side_lines<'a>(s: &GainsState, cx: &ViewCtx, theme: &Theme) -> Vec<Line<'a>> {
    let g = s;
    let mut lines = running_lines(cx, theme);
    match &g.design {
        Ok(d) => {
            lines.push(Line::from(Span::styled(
                "pan LQG from the draft:",
                theme.muted,
            )));
            for (name, v) in &d.values {
                lines.push(Line::from(vec![
                    Span::styled(format!("  {name:<18}"), theme.muted),
                    Span::styled(num(*v, 5), theme.accent),
                ]));
            }
        }
        Err(e) => lines.push(Line::from(Span::styled(
            format!("LQG design fails: {e}"),
            theme.error,
        ))),
    }
    if let Some(r) = &g.rejected {
        lines.push(Line::from(Span::styled(
            format!("rejected: {r}"),
            theme.error,
        )));
    }
    if let Some(inp) = cx
        .input
        .filter(|i| matches!(i.target, InputTarget::Field(PaneId::Gains, _)))
    {
        if let Some(e) = &inp.error {
            lines.push(Line::from(Span::styled(format!("✗ {e}"), theme.error)));
        }
    }
    lines.push(Line::from(if g.draft_pending() {
        Span::styled("draft differs from live: a applies, r reverts", theme.warn)
    } else {
        Span::styled("draft = live", theme.ok)
    }));
    lines.push(Line::from(Span::styled(
        format!("undo steps: {}", g.undo.len()),
        theme.muted,
    )));
    let diff = g.diff_rows();
    if g.diff {
        lines.push(Line::from(Span::styled("live vs profile:", theme.title)));
        if diff.is_empty() {
            lines.push(Line::from(Span::styled("  no differences", theme.muted)));
        }
        for (field, prof, live) in diff {
            let (table, key) = field.profile_key();
            lines.push(Line::from(vec![
                Span::styled(format!("  {table}.{key}: "), theme.muted),
                Span::styled(format!("{} → {}", num(prof, 5), num(live, 5)), theme.accent),
            ]));
        }
    } else if !diff.is_empty() {
        lines.push(Line::from(Span::styled(
            format!(
                "{} live value(s) differ from the profile (d shows, s saves)",
                diff.len()
            ),
            theme.warn,
        )));
    }
    lines
}
