//! Pane 6's view: the checklist on the left (or on top), the selected
//! step on the right (or below): where it runs, its state and why, the
//! running step's progress and time left, and a result beside the
//! profile's values.

use super::{CalibrateState, Pending};
use crate::checklist::{State as StepState, Step};
use crate::tui::effect::Level;
use crate::tui::feeds::steps::Place;
use crate::tui::panes::ViewCtx;
use crate::tui::theme::Theme;
use crate::tui::widgets::block;
use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::style::Style;
use ratatui::text::{Line, Span};
use ratatui::widgets::{Paragraph, Wrap};
use ratatui::Frame;

/// The checklist's hint of its keys (its block's title).
pub const CHECKLIST_TITLE: &str = "checklist · Enter run · n next · r report";
/// The step panel's hint of its keys.
pub const STEP_TITLE: &str = "step · s accept · x reject · u undo";

pub fn render(f: &mut Frame, area: Rect, s: &CalibrateState, _cx: &ViewCtx, theme: &Theme) {
    if area.height == 0 || area.width == 0 {
        return;
    }
    let rows_h = Step::ALL.len() as u16 + 2;
    let (list_r, step_r) = if area.width >= 110 {
        let [l, r] =
            Layout::horizontal([Constraint::Percentage(55), Constraint::Min(0)]).areas(area);
        (l, r)
    } else {
        let [l, r] = Layout::vertical([Constraint::Length(rows_h), Constraint::Min(0)]).areas(area);
        (l, r)
    };
    let inner_w = list_r.width.saturating_sub(2) as usize;
    f.render_widget(
        Paragraph::new(checklist_lines(s, inner_w, theme)).block(block(
            theme,
            CHECKLIST_TITLE,
            true,
        )),
        list_r,
    );
    f.render_widget(
        Paragraph::new(step_lines(
            s,
            step_r.width.saturating_sub(2) as usize,
            theme,
        ))
        .wrap(Wrap { trim: true })
        .block(block(theme, STEP_TITLE, false)),
        step_r,
    );
}

/// `text` in at most `w` columns, ending in `…` when it is cut.
pub fn fit(text: &str, w: usize) -> String {
    if text.chars().count() <= w {
        return text.to_string();
    }
    let mut out: String = text.chars().take(w.saturating_sub(1)).collect();
    out.push('…');
    out
}

pub fn state_word(state: &StepState) -> &'static str {
    match state {
        StepState::Never => "never",
        StepState::Fresh => "fresh",
        StepState::Stale => "stale",
        StepState::Failed => "FAILED",
    }
}

fn state_style(state: &StepState, theme: &Theme) -> Style {
    match state {
        StepState::Never => theme.muted,
        StepState::Fresh => theme.ok,
        StepState::Stale => theme.warn,
        StepState::Failed => theme.error,
    }
}

fn checklist_lines<'a>(s: &CalibrateState, w: usize, theme: &Theme) -> Vec<Line<'a>> {
    if let Some(e) = &s.error {
        return vec![Line::from(Span::styled(fit(e, w), theme.error))];
    }
    let title_w = if w >= 60 { 34 } else { 22 };
    s.rows
        .iter()
        .enumerate()
        .map(|(i, r)| {
            let selected = i == s.selected;
            let running = s.running.as_ref().is_some_and(|x| x.step == r.step);
            let mark = if running {
                "▶"
            } else if selected {
                ">"
            } else {
                " "
            };
            let head = format!("{mark}{:>2} ", i + 1);
            let title = fit(r.title, title_w);
            let title = format!("{title:<title_w$} ");
            let state = format!("{:<7}", state_word(&r.state));
            let used = head.chars().count() + title.chars().count() + state.chars().count();
            let reason = fit(&r.reason, w.saturating_sub(used));
            let base = if selected { theme.selected } else { theme.base };
            Line::from(vec![
                Span::styled(head, base),
                Span::styled(title, base),
                Span::styled(state, state_style(&r.state, theme)),
                Span::styled(reason, theme.muted),
            ])
        })
        .collect()
}

/// A value as the profile writes it (6 significant digits).
fn g(v: f64) -> String {
    format!("{}", crate::profile::round_sig(v, 6))
}

/// The progress bar's text: `[████░░░░] 42 % · 12 s · about 16 s left`.
pub fn progress_text(fraction: f64, elapsed_s: f64, left_s: Option<f64>, bar_w: usize) -> String {
    let filled = ((fraction.clamp(0.0, 1.0) * bar_w as f64).round() as usize).min(bar_w);
    let bar: String = "█".repeat(filled) + &"░".repeat(bar_w - filled);
    let left = match left_s {
        Some(l) => format!(" · about {l:.0} s left"),
        None => " · time left: soon known".to_string(),
    };
    format!(
        "[{bar}] {:.0} % · {elapsed_s:.0} s{left}",
        fraction.clamp(0.0, 1.0) * 100.0
    )
}

/// A result's values beside the profile's: `key new (profile old, Δ d) 95 % lo – hi`.
pub fn value_lines(p: &Pending) -> Vec<String> {
    p.result
        .values
        .iter()
        .map(|(k, v)| {
            let saved = p.saved.iter().find(|(sk, _)| sk == k).and_then(|(_, o)| *o);
            let mut t = format!("{k} {}", g(*v));
            if let Some(o) = saved {
                let d = crate::profile::round_sig(v - o, 6);
                t.push_str(&format!(" (profile {}, Δ {d:+})", g(o)));
            }
            if let Some([lo, hi]) = p.result.ci95.get(k) {
                t.push_str(&format!(" 95 % {} – {}", g(*lo), g(*hi)));
            }
            if !p.step.writes_keys().contains(&k.as_str()) {
                t.push_str(" (not saved)");
            }
            t
        })
        .collect()
}

fn step_lines<'a>(s: &CalibrateState, w: usize, theme: &Theme) -> Vec<Line<'a>> {
    let step = s.selected_step();
    // What is happening first (a short terminal keeps it), then the step.
    let mut out = vec![Line::from(vec![
        Span::styled(format!("{} ", step.title()), theme.title),
        Span::styled(step.command().to_string(), theme.muted),
    ])];
    if let Some(r) = &s.running {
        let bar_w = w.saturating_sub(46).clamp(6, 24);
        out.push(Line::from(vec![
            Span::styled(format!("{} ", r.step.name()), theme.accent),
            Span::styled(
                progress_text(r.fraction, r.elapsed_s, r.left_s(), bar_w),
                theme.accent,
            ),
        ]));
    }
    if let Some(p) = &s.pending {
        out.push(Line::from(Span::styled(
            format!("result of {}: {}", p.step.name(), p.result.summary),
            theme.ok,
        )));
        for v in value_lines(p) {
            out.push(Line::from(Span::styled(v, theme.base)));
        }
        out.push(Line::from(Span::styled(
            if p.writes().is_empty() {
                "s records it as done · x rejects it"
            } else {
                "s saves it into the profile (backup kept) · x rejects it"
            },
            theme.key_hint,
        )));
    }
    if let Some((level, text)) = &s.note {
        let style = match level {
            Level::Info => theme.base,
            Level::Ok => theme.ok,
            Level::Warn => theme.warn,
            Level::Error => theme.error,
        };
        out.push(Line::from(Span::styled(text.clone(), style)));
    }
    match s.place(step) {
        Place::Rig => out.push(Line::from(Span::styled(
            "runs on this console's rig: it arms and moves it (asks first)",
            theme.base,
        ))),
        Place::Host => out.push(Line::from(Span::styled(
            "runs on this host (the camera or the host's timing)",
            theme.base,
        ))),
        Place::Unavailable(why) => out.push(Line::from(Span::styled(
            format!("not here: {why}"),
            theme.warn,
        ))),
    }
    if let Some(r) = s.rows.iter().find(|r| r.step == step) {
        out.push(Line::from(vec![
            Span::styled(
                format!("{}: ", state_word(&r.state)),
                state_style(&r.state, theme),
            ),
            Span::styled(r.reason.clone(), theme.muted),
        ]));
    }
    if s.report_running {
        out.push(Line::from(Span::styled(
            "writing the calibration report …",
            theme.muted,
        )));
    } else if let Some(r) = &s.report {
        out.push(Line::from(Span::styled(
            format!("report: {r}"),
            theme.muted,
        )));
    }
    if let Some(u) = &s.undo {
        out.push(Line::from(Span::styled(
            format!("u puts back what {} replaced", u.step.name()),
            theme.key_hint,
        )));
    }
    out
}
