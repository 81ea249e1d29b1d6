//! Pane 5, Strike (for now the launch test): the target distance and
//! strike-zone height, the current launch's fit and predicted fall through
//! the zone, the moment the ball really crossed, and the history of tests.

use super::super::vision::VisionState;
use super::super::ViewCtx;
use super::{LaunchTest, StrikeField, StrikeState};
use crate::tui::action::PaneId;
use crate::tui::feeds::strike::StrikeCameras;
use crate::tui::theme::Theme;
use crate::tui::widgets::{block, num, opt};
use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::text::{Line, Span};
use ratatui::widgets::{Cell, Paragraph, Row, Table, Wrap};
use ratatui::Frame;

pub fn render(
    f: &mut Frame,
    area: Rect,
    s: &StrikeState,
    vision: &VisionState,
    cx: &ViewCtx,
    theme: &Theme,
) {
    if area.height == 0 || area.width == 0 {
        return;
    }
    let setup = setup_lines(s, cx, theme);
    let current = match &s.strikes.live {
        Some(_) => strike_lines(s, theme),
        None => current_lines(s, cx, theme),
    };
    let wrap = Wrap { trim: false };
    if area.width >= 100 {
        // The text and the track side by side, the history the whole width
        // below (its table needs about 80 columns): long lines wrap rather
        // than being cut.
        let [top, hist] =
            Layout::vertical([Constraint::Percentage(60), Constraint::Min(0)]).areas(area);
        let left_w = (area.width * 45 / 100).max(52);
        let [l, chart] =
            Layout::horizontal([Constraint::Length(left_w), Constraint::Min(0)]).areas(top);
        let [a, b] = Layout::vertical([
            Constraint::Length(wrapped_rows(&setup, l.width.saturating_sub(2)) + 2),
            Constraint::Min(0),
        ])
        .areas(l);
        f.render_widget(
            Paragraph::new(setup)
                .wrap(wrap)
                .block(block(theme, "launch test", false)),
            a,
        );
        f.render_widget(
            Paragraph::new(current)
                .wrap(wrap)
                .block(block(theme, current_title(s), false)),
            b,
        );
        super::super::vision::render_track(f, chart, vision, cx, theme);
        render_history(f, hist, s, theme);
    } else {
        let inner = area.width.saturating_sub(2);
        let [a, b, c] = Layout::vertical([
            Constraint::Length(wrapped_rows(&setup, inner) + 2),
            Constraint::Length(wrapped_rows(&current, inner) + 2),
            Constraint::Min(0),
        ])
        .areas(area);
        f.render_widget(
            Paragraph::new(setup)
                .wrap(wrap)
                .block(block(theme, "launch test", false)),
            a,
        );
        f.render_widget(
            Paragraph::new(current)
                .wrap(wrap)
                .block(block(theme, current_title(s), false)),
            b,
        );
        render_history(f, c, s, theme);
    }
}

/// Rows `lines` take wrapped at `width` columns (a word-wrapped line may
/// take one more row than its width alone says).
fn wrapped_rows(lines: &[Line], width: u16) -> u16 {
    let w = width.max(1) as usize;
    lines
        .iter()
        .map(|l| {
            let n = l.width();
            if n <= w {
                1
            } else {
                n.div_ceil(w) + 1
            }
        })
        .sum::<usize>()
        .min(u16::MAX as usize) as u16
}

fn setup_lines<'a>(s: &StrikeState, cx: &ViewCtx, theme: &Theme) -> Vec<Line<'a>> {
    let st = s;
    let mut lines: Vec<Line> = StrikeField::ALL
        .iter()
        .enumerate()
        .map(|(i, field)| {
            let v = match field {
                StrikeField::TargetDistance => st.target_distance_m,
                StrikeField::ZoneHeight => st.zone_height_m,
            };
            let editing = cx.editing(PaneId::Strike, i);
            let (text, style) = match editing {
                Some(inp) => (format!("{}▏", inp.buffer), theme.editing),
                None if i == st.selected && cx.input.is_none() => (num(v, 4), theme.selected),
                None => (num(v, 4), theme.base),
            };
            Line::from(vec![
                Span::styled(format!("{:<24}", field.label()), theme.muted),
                Span::styled(text, style),
            ])
        })
        .collect();
    lines.push(Line::from(if cx.armed {
        Span::styled("armed: l launches a test, S strikes", theme.warn)
    } else {
        Span::styled(
            "disarmed: A arms, then l launches; S strikes (it arms)",
            theme.muted,
        )
    }));
    lines.extend(cameras_lines(st, theme));
    lines.extend(corrections_lines(st, theme));
    if (st.zone_height_m - cx.profile.strike.zone_height_m).abs() > 1e-9 {
        lines.push(Line::from(Span::styled(
            format!(
                "the rig reports crossings at {} m (profile); compared there",
                num(cx.profile.strike.zone_height_m, 3)
            ),
            theme.muted,
        )));
    }
    lines
}

/// The learned corrections the next strike starts from, when they are
/// kept in a file, and what went wrong with it.
fn corrections_lines<'a>(s: &StrikeState, theme: &Theme) -> Vec<Line<'a>> {
    let Some(store) = &s.strikes.corrections_file else {
        return Vec::new();
    };
    let line = |text: String, style| {
        Line::from(vec![
            Span::styled(format!("{:<24}", "corrections"), theme.muted),
            Span::styled(text, style),
        ])
    };
    let fb = &s.strikes.feedback;
    let learned = format!(
        "range {}, {} learned",
        cm(Some(fb.corrections.range_m)),
        fb.strikes_learned
    );
    match (&store.unreadable, &store.save_error) {
        (Some(e), _) => vec![
            line("unreadable: not saved over".into(), theme.error),
            Line::from(Span::styled(format!("  {e}"), theme.error)),
        ],
        (None, Some(e)) => vec![
            line(learned, theme.error),
            Line::from(Span::styled(format!("  not saved: {e}"), theme.error)),
        ],
        (None, None) => vec![line(learned, theme.base)],
    }
}

/// Which camera the strikes use, and how to change it.
fn cameras_lines<'a>(s: &StrikeState, theme: &Theme) -> Vec<Line<'a>> {
    let line = |text: String, style| {
        Line::from(vec![
            Span::styled(format!("{:<24}", "strike cameras"), theme.muted),
            Span::styled(text, style),
        ])
    };
    match &s.strikes.cameras {
        StrikeCameras::Simulated { second } => vec![match (s.strikes.two_cameras, second) {
            (true, _) => line("two, [camera2] too (c)".into(), theme.accent),
            (false, true) => line("one (c: two)".into(), theme.base),
            (false, false) => line("one (no [camera2])".into(), theme.base),
        }],
        StrikeCameras::Live(name) => vec![
            line("live".into(), theme.base),
            Line::from(Span::styled(format!("  {name}"), theme.base)),
        ],
        StrikeCameras::Missing => vec![
            line("none given".into(), theme.warn),
            Line::from(Span::styled(
                "  start the console with --camera-dir DIR",
                theme.warn,
            )),
            Line::from(Span::styled("  or --device /dev/videoN", theme.warn)),
        ],
    }
}

fn phase(t: &LaunchTest) -> &'static str {
    if t.crossed_t_s.is_some() {
        "crossed the zone"
    } else if t.landed {
        "landed"
    } else if t.fit.is_some() {
        "tracking, fitted"
    } else if t.launched_t_s.is_some() {
        "in flight, tracking"
    } else {
        "launching"
    }
}

fn current_lines<'a>(s: &StrikeState, cx: &ViewCtx, theme: &Theme) -> Vec<Line<'a>> {
    let kv = |k: &str, v: String, style| {
        Line::from(vec![
            Span::styled(format!("{k:<22}"), theme.muted),
            Span::styled(v, style),
        ])
    };
    let Some(t) = s.current.as_ref() else {
        return vec![Line::from(Span::styled("no launch yet", theme.muted))];
    };
    let mut lines = vec![kv(&format!("#{}", t.number), phase(t).into(), theme.title)];
    lines.push(kv(
        "fit v0",
        t.fit
            .map(|f| {
                format!(
                    "{} ± {} m/s ({} pts)",
                    num(f.v0_mps, 4),
                    num(f.v0_sigma_mps, 2),
                    f.points
                )
            })
            .unwrap_or_else(|| "—".into()),
        theme.accent,
    ));
    // The live prediction at the height set here.
    if let Some(f) = t.fit {
        let model = crate::model::ball::BallModel::from_profile(cx.profile);
        match model.predict(f.v0_mps, s.zone_height_m) {
            Ok(p) => lines.push(kv(
                &format!("zone {} m", num(s.zone_height_m, 3)),
                format!(
                    "{} s, {} m/s",
                    num(p.strike_time_s, 4),
                    num(p.strike_speed_mps, 3)
                ),
                theme.accent,
            )),
            Err(e) => lines.push(kv("zone", e.to_string(), theme.warn)),
        }
    }
    lines.push(kv(
        "predicted (rig zone)",
        format!(
            "{} s, {} m/s",
            opt(t.predicted_t_s, 4),
            opt(t.predicted_speed_mps, 3)
        ),
        theme.base,
    ));
    lines.push(kv(
        "crossed",
        format!(
            "{} s, {} m/s",
            opt(t.crossed_t_s, 4),
            opt(t.crossed_speed_mps, 3)
        ),
        theme.base,
    ));
    if let Some(e) = t.time_error_ms() {
        let style = if e.abs() <= 10.0 {
            theme.ok
        } else {
            theme.warn
        };
        lines.push(kv("prediction error", format!("{e:+.1} ms"), style));
    }
    if let Some(e) = &t.prediction_error {
        lines.push(Line::from(Span::styled(e.clone(), theme.warn)));
    }
    if let Some(v) = t.rig_speed_mps {
        lines.push(kv(
            "rig fired at",
            format!("{} m/s", num(v, 4)),
            theme.muted,
        ));
    }
    lines
}

fn current_title(s: &StrikeState) -> &'static str {
    if s.strikes.live.is_some() {
        "strike"
    } else {
        "this launch"
    }
}

fn cm(v: Option<f64>) -> String {
    v.map_or("—".into(), |x| format!("{:+.1} cm", x * 100.0))
}

/// The strike in progress (or the last): its state, plan and outcome, and
/// the learned correction.
fn strike_lines<'a>(s: &StrikeState, theme: &Theme) -> Vec<Line<'a>> {
    let kv = |k: &str, v: String, style| {
        Line::from(vec![
            Span::styled(format!("{k:<16}"), theme.muted),
            Span::styled(v, style),
        ])
    };
    let Some(u) = &s.strikes.live else {
        return Vec::new();
    };
    let r = &u.record;
    let state_style = match (&r.abort_reason, u.finished) {
        (Some(_), _) => theme.error,
        (None, true) if r.hit => theme.ok,
        (None, true) if r.awaits_typed_landing() => theme.warn,
        (None, true) => theme.warn,
        _ => theme.accent,
    };
    let mut lines = vec![kv(
        &format!(
            "#{}",
            s.strikes.history.len()
                + usize::from(!u.finished || s.strikes.pending_landing.is_some())
        ),
        u.state.name().to_string(),
        state_style,
    )];
    lines.push(kv(
        "face angle",
        format!(
            "{} rad (range ±{:.1} cm per cm unseen)",
            num(u.choice.tilt_rad, 3),
            (u.choice.range_per_radial_m * 0.01 * 100.0).abs()
        ),
        theme.base,
    ));
    match &u.plan {
        Some(p) => {
            lines.push(kv(
                "plan",
                format!(
                    "pan {} rad/s at {} rad, paddle {} m/s",
                    num(p.pan_speed_rad_s, 3),
                    num(p.strike_angle_rad, 3),
                    num(p.paddle_speed_mps, 3)
                ),
                theme.accent,
            ));
            lines.push(kv(
                "predicted",
                format!(
                    "contact at {} s, lands {} m",
                    r.predicted_strike_time_s
                        .map_or("—".into(), |t| format!("{t:.3}")),
                    num(p.predicted_range_m, 3)
                ),
                theme.base,
            ));
        }
        None => lines.push(kv("plan", "—".into(), theme.muted)),
    }
    if u.two_cameras {
        lines.push(kv(
            "radial (cam 2)",
            match r.measured_offset_m {
                Some(m) => format!("{} measured by [camera2]", cm(Some(m))),
                None => "— (no plan yet)".into(),
            },
            theme.accent,
        ));
    } else if let Some(e) = r.estimated_offset_m {
        lines.push(kv(
            "line of sight",
            format!(
                "{} ± {} beyond the launch plane (perspective)",
                cm(Some(e)),
                r.estimated_offset_sigma_m
                    .map_or("—".into(), |x| format!("{:.1} cm", x * 100.0))
            ),
            theme.accent,
        ));
    }
    if let Some(a) = &r.abort_reason {
        lines.push(kv("aborted", a.describe(), theme.error));
    } else if s.strikes.pending_landing.is_some() {
        lines.push(kv(
            "landing?",
            "unseen: type the measured distance (m) below, Esc skips".into(),
            theme.warn,
        ));
    } else if u.finished && r.awaits_typed_landing() {
        lines.push(kv(
            "outcome",
            "no landing typed: teaches nothing".into(),
            theme.warn,
        ));
    } else if u.finished {
        lines.push(kv(
            "outcome",
            if r.hit {
                format!(
                    "landed {} m: {}, lateral {}, {} from the target point",
                    opt(r.landing_m, 3),
                    cm(r.error_m),
                    cm(r.lateral_error_m),
                    r.error_2d_m()
                        .map_or("—".into(), |x| format!("{:.1} cm", x * 100.0))
                )
            } else {
                "missed".into()
            },
            state_style,
        ));
    }
    let fb = &s.strikes.feedback;
    let c = fb.corrections;
    let sig = fb.sigma;
    let pm = crate::strike::run::fmt_bias;
    let (lat, lat_sigma) = fb.lateral_bias_m(s.target_distance_m);
    lines.push(kv(
        "learned",
        format!(
            "range {}, lateral {}",
            pm(c.range_m, sig.map(|x| x.range_m), 100.0, "cm"),
            pm(lat, lat_sigma, 100.0, "cm"),
        ),
        theme.muted,
    ));
    lines.push(kv(
        "",
        format!(
            "timing {}, line of sight {:+.3} m/s ({} strikes; z resets)",
            pm(c.timing_s, sig.map(|x| x.timing_s), 1e3, "ms"),
            c.beyond_speed_mps,
            fb.strikes_learned
        ),
        theme.muted,
    ));
    lines
}

fn render_strike_history(f: &mut Frame, area: Rect, s: &StrikeState, theme: &Theme) {
    let rows: Vec<Row> = s
        .strikes
        .history
        .iter()
        .enumerate()
        .rev()
        .map(|(i, r)| {
            let outcome = match (&r.abort_reason, r.hit) {
                (Some(a), _) => Cell::from(a.key()).style(theme.error),
                (None, false) if r.awaits_typed_landing() => {
                    Cell::from("no landing").style(theme.muted)
                }
                (None, true) => Cell::from("hit").style(theme.ok),
                (None, false) => Cell::from("missed").style(theme.warn),
            };
            Row::new(vec![
                Cell::from(format!("{}", i + 1)),
                Cell::from(format!("{:.2}", r.target_m)),
                outcome,
                Cell::from(opt(r.landing_m, 3)),
                Cell::from(cm(r.error_m)),
                Cell::from(cm(r.lateral_error_m)),
                Cell::from(
                    r.error_2d_m()
                        .map_or("—".into(), |x| format!("{:.1} cm", x * 100.0)),
                ),
                Cell::from(num(r.tilt_rad, 3)),
                Cell::from(opt(r.pan_speed_rad_s, 3)),
                Cell::from(cm(Some(r.corrections.range_m))),
            ])
        })
        .collect();
    let widths = [
        Constraint::Length(4),
        Constraint::Length(6),
        Constraint::Length(12),
        Constraint::Length(7),
        Constraint::Length(9),
        Constraint::Length(9),
        Constraint::Length(8),
        Constraint::Length(6),
        Constraint::Length(7),
        Constraint::Length(9),
    ];
    let table = Table::new(rows, widths)
        .header(
            Row::new([
                "#", "target", "outcome", "land m", "error", "lateral", "2-D", "tilt", "pan",
                "learned",
            ])
            .style(theme.title),
        )
        .block(block(theme, "strikes (e exports, C clears)", false))
        .style(theme.base);
    f.render_widget(table, area);
}

fn render_history(f: &mut Frame, area: Rect, s: &StrikeState, theme: &Theme) {
    if area.height < 3 {
        return;
    }
    if !s.strikes.history.is_empty() {
        return render_strike_history(f, area, s, theme);
    }
    let rows: Vec<Row> = s
        .history
        .iter()
        .rev()
        .map(|t| {
            let err = t.time_error_ms();
            let err_cell = match err {
                Some(e) => Cell::from(format!("{e:+.1}")).style(if e.abs() <= 10.0 {
                    theme.ok
                } else {
                    theme.warn
                }),
                None => Cell::from("—"),
            };
            Row::new(vec![
                Cell::from(format!("{}", t.number)),
                Cell::from(
                    t.fit
                        .map(|f| format!("{}±{}", num(f.v0_mps, 4), num(f.v0_sigma_mps, 2)))
                        .unwrap_or_else(|| "—".into()),
                ),
                Cell::from(opt(t.predicted_t_s, 4)),
                Cell::from(opt(t.crossed_t_s, 4)),
                err_cell,
                Cell::from(opt(t.predicted_speed_mps, 3)),
                Cell::from(opt(t.crossed_speed_mps, 3)),
            ])
        })
        .collect();
    let widths = [
        Constraint::Length(3),
        Constraint::Length(13),
        Constraint::Length(8),
        Constraint::Length(8),
        Constraint::Length(8),
        Constraint::Length(7),
        Constraint::Length(7),
    ];
    let table = Table::new(rows, widths)
        .header(
            Row::new([
                "#", "v0 m/s", "pred s", "real s", "Δ ms", "pred v", "real v",
            ])
            .style(theme.title),
        )
        .block(block(theme, "history (C clears)", false))
        .style(theme.base);
    f.render_widget(table, area);
}
