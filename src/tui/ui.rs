//! The frame around the panes: the tab bar, the focused pane, the message
//! line, the status bar (rig and health, servo rate and jitter, armed or
//! e-stop, profile, log file, the e-stop key), and the help and
//! confirmation pop-ups.

use super::action::PaneId;
use super::app::{Level, State};
use super::keymap::Keymap;
use super::panes;
use super::theme::Theme;
use super::widgets::{centered, num};
use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::text::{Line, Span};
use ratatui::widgets::{Block, Borders, Clear, Paragraph, Wrap};
use ratatui::Frame;

/// Draw the whole console.
pub fn draw(f: &mut Frame, s: &State, theme: &Theme, keymap: &Keymap) {
    let area = f.area();
    f.render_widget(Block::default().style(theme.base), area);
    if area.height == 0 || area.width == 0 {
        return;
    }
    if area.height < 4 {
        // Too small for panes: keep the one line that matters.
        let [status] = Layout::vertical([Constraint::Length(1)]).areas(area);
        render_status(f, status, s, theme);
        return;
    }
    let [tabs, pane, message, status] = Layout::vertical([
        Constraint::Length(1),
        Constraint::Min(0),
        Constraint::Length(1),
        Constraint::Length(1),
    ])
    .areas(area);
    render_tabs(f, tabs, s, theme);
    match s.pane {
        PaneId::Encoders => panes::encoders::render(f, pane, s, theme),
        PaneId::Vision => panes::vision::render(f, pane, s, theme),
        PaneId::Friction => panes::friction::render(f, pane, s, theme),
        PaneId::Gains => panes::gains::render(f, pane, s, theme),
        PaneId::Strike => panes::strike::render(f, pane, s, theme),
    }
    render_message(f, message, s, theme);
    render_status(f, status, s, theme);
    if s.help {
        render_help(f, pane, s, theme, keymap);
    }
    if let Some(c) = s.confirm {
        let w = (c.question().chars().count() as u16 + 6).max(30);
        let r = centered(area, w, 5);
        f.render_widget(Clear, r);
        let p = Paragraph::new(vec![
            Line::from(Span::styled(c.question(), theme.title)),
            Line::from(vec![
                Span::styled("y", theme.key_hint),
                Span::styled(" yes   ", theme.base),
                Span::styled("n", theme.key_hint),
                Span::styled(" no", theme.base),
            ]),
        ])
        .wrap(Wrap { trim: true })
        .style(theme.base)
        .block(
            Block::default()
                .borders(Borders::ALL)
                .border_style(theme.warn)
                .title(Span::styled("confirm", theme.warn)),
        );
        f.render_widget(p, r);
    }
}

fn render_tabs(f: &mut Frame, area: Rect, s: &State, theme: &Theme) {
    let mut spans = Vec::new();
    // Full titles when they fit, numbers and initials otherwise.
    let full: usize = PaneId::ALL.iter().map(|p| p.title().len() + 4).sum();
    let short = (area.width as usize) < full + 8;
    for (i, p) in PaneId::ALL.iter().enumerate() {
        let label = if short {
            format!(" {}{} ", i + 1, &p.title()[..1])
        } else {
            format!(" {} {} ", i + 1, p.title())
        };
        let style = if *p == s.pane {
            theme.tab_active
        } else {
            theme.tab
        };
        spans.push(Span::styled(label, style));
        spans.push(Span::raw(" "));
    }
    spans.push(Span::styled("? help", theme.key_hint));
    f.render_widget(Paragraph::new(Line::from(spans)).style(theme.base), area);
}

fn render_message(f: &mut Frame, area: Rect, s: &State, theme: &Theme) {
    let line = if let Some(inp) = &s.input {
        let mut spans = vec![
            Span::styled("value: ", theme.muted),
            Span::styled(format!("{}▏", inp.buffer), theme.editing),
            Span::styled("  Enter accepts, Esc cancels", theme.muted),
        ];
        if let Some(e) = &inp.error {
            spans.push(Span::styled(format!("  ✗ {e}"), theme.error));
        }
        Line::from(spans)
    } else if let Some(m) = &s.message {
        let style = match m.level {
            Level::Info => theme.base,
            Level::Ok => theme.ok,
            Level::Warn => theme.warn,
            Level::Error => theme.error,
        };
        Line::from(Span::styled(m.text.clone(), style))
    } else if s.replay.is_some() {
        Line::from(Span::styled(
            "replay (read-only) · P pause · [ ] speed · , . seek 5 s · Home start · ? keys · q quit",
            theme.muted,
        ))
    } else {
        Line::from(Span::styled(
            "Tab/1-5 panes · ? keys · space e-stop · q quit",
            theme.muted,
        ))
    };
    f.render_widget(Paragraph::new(line).style(theme.base), area);
}

/// The status bar's spans, most important first (a narrow terminal cuts the
/// tail). Below 110 columns the same facts are written shorter.
pub fn status_spans<'a>(s: &State, theme: &Theme, width: u16) -> Vec<Span<'a>> {
    let st = &s.status;
    let h = &st.health;
    let compact = width < 110;
    let mut spans = Vec::new();
    if let Some(r) = &s.replay {
        // A replay has no live rig: where the playback is comes first, and
        // the armed state shown is the recording's.
        spans.push(Span::styled(
            format!(" REPLAY {} ", r.label()),
            theme.accent,
        ));
        if r.paused {
            spans.push(Span::styled(" PAUSED ", theme.warn));
        } else if r.finished {
            spans.push(Span::styled(" END ", theme.muted));
        }
        spans.push(Span::styled(
            if st.armed {
                " rec armed "
            } else {
                " rec disarmed "
            },
            theme.muted,
        ));
        if width >= 150 {
            spans.push(Span::styled(
                " P pause · [ ] speed · , . seek ",
                theme.key_hint,
            ));
        }
    } else if let Some(t) = st.latched {
        spans.push(Span::styled(
            if compact {
                " E-STOP LATCHED (R) ".to_string()
            } else {
                format!(" E-STOP LATCHED ({}) R clears ", t.reason.describe())
            },
            theme.estop,
        ));
    } else if st.armed {
        spans.push(Span::styled(" ARMED ", theme.warn));
    } else {
        spans.push(Span::styled(" disarmed ", theme.muted));
    }
    if s.replay.is_none() {
        spans.push(Span::styled(
            if compact {
                " space E-STOP "
            } else {
                " space/! E-STOP "
            },
            theme.key_hint,
        ));
    }
    let sep = || Span::styled("│", theme.border);
    spans.push(sep());
    let rig = if let Some(r) = &s.replay {
        // The run folder's name says which recording; its path is long.
        let name = std::path::Path::new(&r.source)
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| r.source.clone());
        format!("replay {name}")
    } else if compact {
        st.rig_name
            .split_whitespace()
            .next()
            .unwrap_or("rig")
            .to_string()
    } else {
        st.rig_name.clone()
    };
    let health = if let Some(why) = &st.rig_gone {
        Span::styled(format!(" {rig} LOST: {why} "), theme.error)
    } else {
        let degraded = h.overruns > 0 || h.telemetry_dropped > 0;
        let mut text = format!(" {rig} ");
        if degraded {
            if compact {
                text.push_str(&format!("ovr {} drop {} ", h.overruns, h.telemetry_dropped));
            } else {
                text.push_str(&format!(
                    "overruns {} drops {} ",
                    h.overruns, h.telemetry_dropped
                ));
            }
        } else {
            text.push_str("ok ");
        }
        Span::styled(text, if degraded { theme.warn } else { theme.ok })
    };
    spans.push(health);
    if s.replay.is_none() {
        spans.push(sep());
        spans.push(servo_span(h, theme, compact));
    }
    spans.push(sep());
    spans.push(Span::styled(
        format!(" t {:.0} s ", st.rig_t_s.floor()),
        theme.muted,
    ));
    spans.push(sep());
    let profile = if compact {
        s.profile.meta.name.clone()
    } else {
        format!("profile {}", st.profile_label)
    };
    spans.push(Span::styled(format!(" {profile} "), theme.base));
    spans.push(sep());
    let log = match &st.log_path {
        Some(p) if compact => p
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| p.display().to_string()),
        Some(p) => p.display().to_string(),
        None => "none".into(),
    };
    spans.push(Span::styled(format!(" log {log} "), theme.muted));
    spans
}

/// The servo loop's rate and jitter.
fn servo_span<'a>(h: &crate::rig::Health, theme: &Theme, compact: bool) -> Span<'a> {
    Span::styled(
        if compact {
            format!(
                " {} Hz p99 {} µs ",
                num(h.servo_rate_hz, 4),
                num(h.period_error_p99_us, 3)
            )
        } else {
            format!(
                " servo {} Hz jitter p99 {} µs max {} µs ",
                num(h.servo_rate_hz, 4),
                num(h.period_error_p99_us, 3),
                num(h.period_error_max_us, 3)
            )
        },
        theme.base,
    )
}

fn render_status(f: &mut Frame, area: Rect, s: &State, theme: &Theme) {
    f.render_widget(
        Paragraph::new(Line::from(status_spans(s, theme, area.width))).style(theme.base),
        area,
    );
}

fn render_help(f: &mut Frame, area: Rect, s: &State, theme: &Theme, keymap: &Keymap) {
    let entries = keymap.help(s.pane);
    let key_w = entries
        .iter()
        .map(|(k, _)| k.chars().count())
        .max()
        .unwrap_or(4);
    let mut lines = vec![Line::from(Span::styled(
        format!("{} — keys", s.pane.title()),
        theme.title,
    ))];
    let n_pane = keymap.pane(s.pane).len();
    for (i, (k, h)) in entries.iter().enumerate() {
        if i == n_pane {
            lines.push(Line::from(Span::styled("everywhere", theme.title)));
        }
        lines.push(Line::from(vec![
            Span::styled(format!("  {k:<key_w$}  "), theme.key_hint),
            Span::styled(*h, theme.base),
        ]));
    }
    lines.push(Line::from(Span::styled("? or Esc closes", theme.muted)));
    let w = lines
        .iter()
        .map(|l| l.width() as u16)
        .max()
        .unwrap_or(20)
        .saturating_add(4);
    let r = centered(area, w, lines.len() as u16 + 2);
    f.render_widget(Clear, r);
    f.render_widget(
        Paragraph::new(lines).style(theme.base).block(
            Block::default()
                .borders(Borders::ALL)
                .border_style(theme.border_focused)
                .title(Span::styled("help", theme.title)),
        ),
        r,
    );
}
