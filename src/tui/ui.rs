//! The frame around the panes: the tab bar, the focused pane, the message
//! line, the status bar (rig and health, servo rate and jitter, armed or
//! e-stop, profile, log file, the e-stop key), and the help and
//! confirmation pop-ups.

use super::action::PaneId;
use super::effect::Level;
use super::keymap::Keymap;
use super::panes;
use super::state::State;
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
    let cx = s.view_ctx();
    match s.pane {
        PaneId::Encoders => panes::encoders::render(f, pane, &s.encoders, &cx, theme),
        PaneId::Vision => panes::vision::render(f, pane, &s.vision, &cx, theme),
        PaneId::Friction => panes::friction::render(f, pane, &s.friction, &cx, theme),
        PaneId::Gains => panes::gains::render(f, pane, &s.gains, &cx, theme),
        PaneId::Strike => panes::strike::render(f, pane, &s.strike, &s.vision, &cx, theme),
        PaneId::Calibrate => panes::calibrate::render(f, pane, &s.calibrate, &cx, theme),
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
    // Full titles when they fit (apart when there is room, else side by
    // side: the tabs' own colours part them), numbers and initials otherwise.
    let full: usize = PaneId::ALL.iter().map(|p| p.title().len() + 4).sum();
    let help = "? help".len();
    let width = area.width as usize;
    let gap = if width >= full + PaneId::ALL.len() + help {
        " "
    } else {
        ""
    };
    let short = width < full + help;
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
        spans.push(Span::raw(if short { " " } else { gap }));
    }
    spans.push(Span::styled("? help", theme.key_hint));
    f.render_widget(Paragraph::new(Line::from(spans)).style(theme.base), area);
}

fn render_message(f: &mut Frame, area: Rect, s: &State, theme: &Theme) {
    let line = if let Some(inp) = &s.input {
        let (label, keys, style) = match inp.target {
            super::effect::InputTarget::Landing => (
                panes::strike::landing::LANDING_PROMPT,
                panes::strike::landing::LANDING_KEYS,
                theme.warn,
            ),
            _ => ("value: ", "Enter accepts, Esc cancels", theme.muted),
        };
        // The refusal before the keys' hint, and the hint dropped when the
        // line would not hold both: a refusal is never cut for a hint.
        let mut spans = vec![
            Span::styled(label, style),
            Span::styled(format!("{}▏", inp.buffer), theme.editing),
        ];
        if let Some(e) = &inp.error {
            spans.push(Span::styled(format!("  ✗ {e}"), theme.error));
        }
        let hint = Span::styled(format!("  {keys}"), theme.muted);
        let used: usize = spans.iter().map(|sp| sp.width()).sum();
        if inp.error.is_none() || used + hint.width() <= area.width as usize {
            spans.push(hint);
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
            "Tab/1-6 panes · ? keys · space e-stop · q quit",
            theme.muted,
        ))
    };
    f.render_widget(Paragraph::new(line).style(theme.base), area);
}

/// The status bar: its fields left to right, and when the terminal is too
/// narrow for all of them the least important are left out whole (never cut
/// in half). Below 110 columns the same facts are written shorter.
pub fn status_line<'a>(s: &State, theme: &Theme, width: u16) -> Line<'a> {
    let fields = status_fields(s, theme, width);
    let w = |f: &(u8, Vec<Span<'a>>)| f.1.iter().map(Span::width).sum::<usize>();
    let mut keep = vec![true; fields.len()];
    let mut total: usize = fields.iter().map(w).sum();
    // Leave out the least important first (the highest rank), the later of
    // equals first; the first field (armed or e-stop) always stays.
    while total > width as usize {
        let Some(i) = (1..fields.len())
            .filter(|&i| keep[i])
            .max_by_key(|&i| (fields[i].0, i))
        else {
            break;
        };
        keep[i] = false;
        total -= w(&fields[i]);
    }
    Line::from(
        fields
            .into_iter()
            .zip(keep)
            .filter(|(_, k)| *k)
            .flat_map(|((_, spans), _)| spans)
            .collect::<Vec<_>>(),
    )
}

/// Importance of the status bar's fields: 0 is kept longest.
const RANK_STATE: u8 = 0;
const RANK_ESTOP_KEY: u8 = 1;
const RANK_RIG: u8 = 2;
const RANK_LINK: u8 = 3;
const RANK_PROFILE: u8 = 4;
const RANK_SERVO: u8 = 5;
const RANK_CLOCK: u8 = 6;
const RANK_LOG: u8 = 7;

/// The status bar's fields in display order, each with its rank; a field
/// after the first carries its separator.
fn status_fields<'a>(s: &State, theme: &Theme, width: u16) -> Vec<(u8, Vec<Span<'a>>)> {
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
    let mut fields = vec![(RANK_STATE, spans)];
    if s.profile_changed.is_some() {
        fields.push((
            RANK_ESTOP_KEY,
            vec![Span::styled(
                if compact {
                    " profile changed: Ctrl-r "
                } else {
                    " profile changed on disk: Ctrl-r reloads "
                },
                theme.warn,
            )],
        ));
    }
    if s.replay.is_none() {
        fields.push((
            RANK_ESTOP_KEY,
            vec![Span::styled(
                if compact {
                    " space E-STOP "
                } else {
                    " space/! E-STOP "
                },
                theme.key_hint,
            )],
        ));
    }
    let sep = || Span::styled("│", theme.border);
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
            // Overruns: servo periods whose update ran a period or more
            // late (the voltage was held, the safety checks caught up).
            if compact {
                text.push_str(&format!(
                    "late {} lost {} ",
                    h.overruns, h.telemetry_dropped
                ));
            } else {
                text.push_str(&format!(
                    "late periods {} lost samples {} ",
                    h.overruns, h.telemetry_dropped
                ));
            }
        } else {
            text.push_str("ok ");
        }
        Span::styled(text, if degraded { theme.warn } else { theme.ok })
    };
    fields.push((RANK_RIG, vec![sep(), health]));
    if s.replay.is_none() {
        fields.push((
            RANK_SERVO,
            vec![sep(), servo_span(h, st.armed, theme, compact)],
        ));
        if let Some(l) = &h.link {
            fields.push((RANK_LINK, vec![sep(), link_span(l, theme, compact)]));
        }
    }
    fields.push((
        RANK_CLOCK,
        vec![
            sep(),
            Span::styled(format!(" t {:.0} s ", st.rig_t_s.floor()), theme.muted),
        ],
    ));
    let profile = if compact {
        s.profile.meta.name.clone()
    } else {
        format!("profile {}", st.profile_label)
    };
    fields.push((
        RANK_PROFILE,
        vec![sep(), Span::styled(format!(" {profile} "), theme.base)],
    ));
    // The whole path only on a wide terminal: the folder's name says which run.
    let log = match &st.log_path {
        Some(p) if width < 160 => p
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| p.display().to_string()),
        Some(p) => p.display().to_string(),
        None => "none".into(),
    };
    fields.push((
        RANK_LOG,
        vec![sep(), Span::styled(format!(" log {log} "), theme.muted)],
    ));
    fields
}

/// The servo loop's rate and jitter; idle while disarmed (it measures
/// neither then).
fn servo_span<'a>(h: &crate::rig::Health, armed: bool, theme: &Theme, compact: bool) -> Span<'a> {
    if !armed {
        return Span::styled(" servo idle ", theme.muted);
    }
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

/// A serial rig's link: up or lost, frames, errors, round trip, sync error.
fn link_span<'a>(l: &crate::rig::LinkHealth, theme: &Theme, compact: bool) -> Span<'a> {
    let errors = l.crc_errors + l.framing_errors + l.sequence_gaps + l.device_rx_errors;
    let state = if l.up { "link" } else { "LINK LOST" };
    let text = if compact {
        format!(
            " {state} err {errors} rtt {} µs ",
            num(l.round_trip_p50_us, 3)
        )
    } else {
        format!(
            " {state} tx {} rx {} crc {} gaps {} dev-rx-err {} rtt {} µs sync ±{} µs ",
            l.frames_sent,
            l.frames_received,
            l.crc_errors,
            l.sequence_gaps,
            l.device_rx_errors,
            num(l.round_trip_p50_us, 3),
            num(l.sync_error_us, 2)
        )
    };
    let style = if !l.up { theme.warn } else { theme.base };
    Span::styled(text, style)
}

fn render_status(f: &mut Frame, area: Rect, s: &State, theme: &Theme) {
    f.render_widget(
        Paragraph::new(status_line(s, theme, area.width)).style(theme.base),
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
        format!("{} — keys · the guide: docs/guide.md", s.pane.title()),
        theme.title,
    ))];
    let n_pane = keymap.pane_help(s.pane).len();
    // A description too long for the terminal wraps under itself.
    let text_w = (area.width as usize).saturating_sub(4 + key_w + 4).max(12);
    for (i, (k, h)) in entries.iter().enumerate() {
        if i == n_pane {
            lines.push(Line::from(Span::styled("everywhere", theme.title)));
        }
        for (j, part) in wrap_words(h, text_w).into_iter().enumerate() {
            let key = if j == 0 { k.as_str() } else { "" };
            lines.push(Line::from(vec![
                Span::styled(format!("  {key:<key_w$}  "), theme.key_hint),
                Span::styled(part, theme.base),
            ]));
        }
    }
    let w = lines
        .iter()
        .map(|l| l.width() as u16)
        .max()
        .unwrap_or(20)
        .max(36)
        .saturating_add(4);
    // A terminal too short for every line shows a window of them, with
    // where it is and how to scroll in the last line.
    let room = (area.height as usize).saturating_sub(2).max(3);
    let total = lines.len();
    if total + 1 > room {
        let body = room - 2;
        let max_first = total.saturating_sub(body + 1);
        let first = 1 + s.help_scroll.min(max_first);
        let last = (first + body).min(total);
        let mut shown = vec![lines[0].clone()];
        shown.extend(lines[first..last].iter().cloned());
        shown.push(Line::from(Span::styled(
            format!(
                "↑↓ PgUp PgDn scroll: {first}–{} of {} · ? closes",
                last - 1,
                total - 1
            ),
            theme.key_hint,
        )));
        lines = shown;
    } else {
        lines.push(Line::from(Span::styled("? or Esc closes", theme.muted)));
    }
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

/// `text` in lines of at most `width` columns, broken between words (a
/// word longer than that on a line of its own).
pub fn wrap_words(text: &str, width: usize) -> Vec<String> {
    let mut out = Vec::new();
    let mut line = String::new();
    for word in text.split(' ') {
        let (lw, ww) = (line.chars().count(), word.chars().count());
        if !line.is_empty() && lw + 1 + ww > width {
            out.push(std::mem::take(&mut line));
        }
        if !line.is_empty() {
            line.push(' ');
        }
        line.push_str(word);
    }
    out.push(line);
    out
}
