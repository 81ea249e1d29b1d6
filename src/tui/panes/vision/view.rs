//! Pane 2, Vision: detection statistics, the launch fit (v0 ± σ and the
//! predicted strike-zone time), the ball's track against the fitted drag
//! curve, and a low-resolution preview of the thresholded frame drawn with
//! half-block characters.

use super::super::ViewCtx;
use super::VisionState;
use crate::model::ball::BallModel;
use crate::tui::feeds::vision::{Bitmap, DetectorView, PixelRect};
use crate::tui::theme::Theme;
use crate::tui::widgets::{block, num, opt, padded, HalfBlocks};
use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::style::{Color, Style};
use ratatui::symbols::Marker;
use ratatui::text::{Line, Span};
use ratatui::widgets::{Axis, Chart, Dataset, GraphType, LegendPosition, Paragraph};
use ratatui::Frame;

pub fn render(f: &mut Frame, area: Rect, s: &VisionState, cx: &ViewCtx, theme: &Theme) {
    if area.height == 0 || area.width == 0 {
        return;
    }
    let wide = area.width >= 90;
    let (left, right) = if wide {
        let [l, r] = Layout::horizontal([Constraint::Length(40), Constraint::Min(0)]).areas(area);
        (l, Some(r))
    } else {
        (area, None)
    };
    let text_rows = stats_lines(s, cx, theme);
    match right {
        Some(r) => {
            let p = Paragraph::new(text_rows).block(block(theme, "detection", false));
            f.render_widget(p, left);
            let [preview, chart] =
                Layout::vertical([Constraint::Percentage(45), Constraint::Min(0)]).areas(r);
            render_preview(f, preview, s, theme);
            render_track(f, chart, s, cx, theme);
        }
        None => {
            // The chart keeps at least half the height: when the statistics
            // would leave it less, they shrink to two lines without a box.
            let full = text_rows.len() as u16 + 2;
            let compact = left.height.saturating_sub(full) < left.height.div_ceil(2) + 4;
            let (p, need) = if compact {
                let lines = short_stats_lines(s, theme);
                let n = lines.len() as u16;
                (Paragraph::new(lines), n)
            } else {
                (
                    Paragraph::new(text_rows).block(block(theme, "detection", false)),
                    full,
                )
            };
            let [top, rest] =
                Layout::vertical([Constraint::Length(need), Constraint::Min(0)]).areas(left);
            f.render_widget(p, top);
            if rest.height >= 6 {
                let [chart, preview] =
                    Layout::vertical([Constraint::Min(0), Constraint::Length(rest.height / 3)])
                        .areas(rest);
                render_track(f, chart, s, cx, theme);
                render_preview(f, preview, s, theme);
            }
        }
    }
}

/// The detection statistics in two lines (small terminals).
fn short_stats_lines<'a>(s: &VisionState, theme: &Theme) -> Vec<Line<'a>> {
    let first = match &s.stats {
        Some(st) => format!(
            "{} frames at {} fps · {} ms/frame · track {}",
            st.frames,
            num(st.frame_rate_hz, 3),
            num(st.processing_ms, 3),
            s.track.len()
        ),
        None => format!(
            "{} · no frames yet",
            s.source.as_deref().unwrap_or("no camera")
        ),
    };
    let second = match (&s.error, s.fit) {
        (Some(e), _) => Span::styled(e.clone(), theme.error),
        (None, Some(fit)) => Span::styled(
            format!(
                "v0 {} ± {} m/s",
                num(fit.v0_mps, 4),
                num(fit.v0_sigma_mps, 2)
            ),
            theme.accent,
        ),
        (None, None) => Span::styled("v0: no fit yet", theme.muted),
    };
    let mut lines = vec![
        Line::from(Span::styled(first, theme.base)),
        Line::from(second),
    ];
    if let Some(d) = &s.detector {
        let mut third = vec![Span::styled("bg ", theme.muted)];
        third.push(Span::styled(background_text(d, true), theme.base));
        third.push(Span::styled(" · thr ", theme.muted));
        third.push(Span::styled(threshold_text(d), theme.base));
        third.push(Span::styled(" · ball ", theme.muted));
        third.extend(swatch_spans(d, theme, true));
        lines.push(Line::from(third));
    }
    lines
}

/// The background model in words.
fn background_text(d: &DetectorView, short: bool) -> String {
    match d.background_frames {
        Some(n) if short => format!("{n} fr, noise {:.1}", d.noise_median),
        Some(n) => format!("{n} fr, σ {:.1}, p99 {:.1}", d.noise_median, d.noise_p99),
        None => format!("learning: {} to go", d.background_frames_missing),
    }
}

fn threshold_text(d: &DetectorView) -> String {
    d.threshold_grey
        .map(|t| format!("{t:.1} grey"))
        .unwrap_or_else(|| "—".into())
}

/// Where the searched colour comes from.
fn colour_source(d: &DetectorView) -> String {
    if d.colour_samples > 0 {
        format!("learnt from {}", d.colour_samples)
    } else if d.colour_settled {
        "given".to_string()
    } else {
        "not learnt".to_string()
    }
}

/// A colour swatch and the learnt contrast (B, G, R), or where it comes from.
fn swatch_spans<'a>(d: &DetectorView, theme: &Theme, short: bool) -> Vec<Span<'a>> {
    let (r, g, b) = d.swatch_rgb();
    let c = d.colour_contrast_bgr;
    let values = if short {
        format!(" {}", colour_source(d))
    } else {
        format!(" B{:.0} G{:.0} R{:.0}", c[0], c[1], c[2])
    };
    vec![
        Span::styled("██", Style::default().fg(Color::Rgb(r, g, b))),
        Span::styled(values, theme.base),
    ]
}

fn rect_text(r: Option<PixelRect>) -> String {
    r.map(|r| format!("x {}..{} y {}..{}", r.x, r.x + r.width, r.y, r.y + r.height))
        .unwrap_or_else(|| "whole frame".into())
}

fn stats_lines<'a>(s: &VisionState, cx: &ViewCtx, theme: &Theme) -> Vec<Line<'a>> {
    let v = s;
    let kv = |k: &str, val: String| {
        Line::from(vec![
            Span::styled(format!("{k:<16}"), theme.muted),
            Span::styled(val, theme.base),
        ])
    };
    let mut lines = vec![kv(
        "source",
        v.source.clone().unwrap_or_else(|| "no camera".into()),
    )];
    match &v.stats {
        Some(st) => {
            lines.push(kv(
                "frames",
                format!("{} at {} fps", st.frames, num(st.frame_rate_hz, 3)),
            ));
            lines.push(kv(
                "processing",
                format!("{} ms/frame", num(st.processing_ms, 3)),
            ));
            lines.push(kv(
                "particles",
                format!(
                    "{} seen, {} rejected",
                    st.particles_seen, st.particles_rejected
                ),
            ));
            lines.push(kv(
                "last (px)",
                st.last_detection_px
                    .map(|(x, y)| format!("{x:.1}, {y:.1}"))
                    .unwrap_or_else(|| "—".into()),
            ));
            lines.push(kv(
                "last (m)",
                st.last_detection_m
                    .map(|(x, y)| format!("x {x:.3}  h {y:.3}"))
                    .unwrap_or_else(|| "—".into()),
            ));
        }
        None => lines.push(kv("frames", "none yet".into())),
    }
    lines.push(kv("track", format!("{} detections", v.track.len())));
    match v.fit {
        Some(fit) => {
            lines.push(Line::from(vec![
                Span::styled(format!("{:<16}", "v0"), theme.muted),
                Span::styled(
                    format!("{} ± {} m/s", num(fit.v0_mps, 4), num(fit.v0_sigma_mps, 2)),
                    theme.accent,
                ),
            ]));
            let zone = cx.zone_height_m;
            let pred = BallModel::from_profile(cx.profile).predict(fit.v0_mps, zone);
            match pred {
                Ok(p) => {
                    // Two lines: the panel is 40 columns wide.
                    lines.push(kv(
                        &format!("zone {} m", num(zone, 3)),
                        format!("{} s after launch", num(p.strike_time_s, 4)),
                    ));
                    lines.push(kv(
                        "zone speed",
                        format!("{} m/s", num(p.strike_speed_mps, 3)),
                    ));
                    lines.push(kv("apex", format!("{} m", num(p.apex_height_m, 3))));
                }
                Err(e) => lines.push(Line::from(Span::styled(e.to_string(), theme.warn))),
            }
        }
        None => lines.push(kv("v0", "no fit yet".into())),
    }
    if let Some(d) = &v.detector {
        lines.push(kv("background", background_text(d, false)));
        lines.push(kv("threshold", threshold_text(d)));
        let mut colour = vec![Span::styled(format!("{:<16}", "ball colour"), theme.muted)];
        colour.extend(swatch_spans(d, theme, false));
        lines.push(Line::from(colour));
        lines.push(kv("colour from", colour_source(d)));
        lines.push(kv("roi (px)", rect_text(d.roi_px)));
    }
    if let Some(e) = &v.error {
        lines.push(Line::from(Span::styled(e.clone(), theme.error)));
    }
    lines
}

fn render_preview(f: &mut Frame, area: Rect, s: &VisionState, theme: &Theme) {
    let b = block(theme, "thresholded frame", false);
    let inner = b.inner(area);
    f.render_widget(b, area);
    match &s.preview {
        Some(bm) => {
            f.render_widget(
                HalfBlocks {
                    bitmap: bm,
                    style: theme.on_base(theme.preview),
                },
                inner,
            );
            if let Some(d) = &s.detector {
                let cell = d.preview_cell_px.max(1) as i32;
                let to_bitmap = |r: PixelRect| {
                    (
                        r.x / cell,
                        r.y / cell,
                        (r.x + r.width) / cell,
                        (r.y + r.height) / cell,
                    )
                };
                if let Some(r) = d.roi_px {
                    overlay_rect(f.buffer_mut(), inner, bm, to_bitmap(r), theme.reference);
                }
            }
        }
        None => f.render_widget(
            Paragraph::new(Span::styled("no frame yet", theme.muted)),
            inner,
        ),
    }
}

/// Draw a rectangle given in bitmap cells over a `HalfBlocks` rendering of
/// `bm` in `area` (the same scaling and centring), on empty cells only so
/// the thresholded pixels stay visible.
fn overlay_rect(
    buf: &mut ratatui::buffer::Buffer,
    area: Rect,
    bm: &Bitmap,
    (x0, y0, x1, y1): (i32, i32, i32, i32),
    style: Style,
) {
    if area.width == 0 || area.height == 0 || bm.width == 0 || bm.height == 0 {
        return;
    }
    let (w, h) = (area.width as f64, area.height as f64 * 2.0);
    let scale = (bm.width as f64 / w).max(bm.height as f64 / h).max(1e-9);
    let cols = ((bm.width as f64 / scale).floor() as u16).clamp(1, area.width);
    let rows = ((bm.height as f64 / scale / 2.0).ceil() as u16).clamp(1, area.height);
    let x_off = area.x + (area.width - cols) / 2;
    let y_off = area.y + (area.height - rows) / 2;
    let col = |bx: i32| {
        let c = (bx.max(0) as f64 / scale).floor() as u16;
        x_off + c.min(cols - 1)
    };
    let row = |by: i32| {
        let r = (by.max(0) as f64 / scale / 2.0).floor() as u16;
        y_off + r.min(rows - 1)
    };
    let (c0, c1, r0, r1) = (col(x0), col(x1), row(y0), row(y1));
    let mut put = |x: u16, y: u16, ch: &str| {
        if let Some(cell) = buf.cell_mut((x, y)) {
            if cell.symbol() == " " {
                cell.set_symbol(ch).set_style(style);
            }
        }
    };
    for y in r0..=r1 {
        put(c0, y, "┊");
        put(c1, y, "┊");
    }
    for x in c0..=c1 {
        put(x, r0, "┈");
        put(x, r1, "┈");
    }
}

/// The track (height against time since the fitted launch) and the drag
/// curve of the fitted v0.
pub fn render_track(f: &mut Frame, area: Rect, s: &VisionState, cx: &ViewCtx, theme: &Theme) {
    if area.height < 4 || area.width < 10 {
        return;
    }
    let v = s;
    let t_ref = v
        .fit
        .map(|f| f.launch_t_s)
        .or_else(|| v.track.first().map(|p| p.t_s))
        .unwrap_or(0.0);
    let pts: Vec<(f64, f64)> = v
        .track
        .iter()
        .map(|p| (p.t_s - t_ref, p.height_m))
        .filter(|(t, y)| t.is_finite() && y.is_finite())
        .collect();
    let model = BallModel::from_profile(cx.profile);
    let mut t_max = pts.iter().map(|p| p.0).fold(0.5f64, f64::max);
    let mut curve = Vec::new();
    if let Some(fit) = v.fit {
        if let Ok(p) = model.predict(fit.v0_mps, 0.0) {
            t_max = t_max.max(p.strike_time_s);
        }
        let n = 120;
        for i in 0..=n {
            let t = t_max * i as f64 / n as f64;
            let (y, _) = model.vertical_state(fit.v0_mps, t);
            if y >= -0.05 {
                curve.push((t, y));
            }
        }
    }
    let zone = cx.zone_height_m;
    let zone_line = vec![(0.0, zone), (t_max, zone)];
    let y_hi = pts
        .iter()
        .chain(curve.iter())
        .map(|p| p.1)
        .fold(zone, f64::max);
    let (_, hi) = padded(0.0, y_hi, 0.5);
    // Drawn last so the curve does not hide them.
    let datasets = vec![
        Dataset::default()
            .name("drag fit")
            .marker(Marker::Braille)
            .graph_type(GraphType::Line)
            .style(theme.fit_positive)
            .data(&curve),
        Dataset::default()
            .name("strike zone")
            .marker(Marker::Braille)
            .graph_type(GraphType::Line)
            .style(theme.reference)
            .data(&zone_line),
        Dataset::default()
            .name("detections")
            .marker(Marker::Dot)
            .graph_type(GraphType::Scatter)
            .style(theme.points)
            .data(&pts),
    ];
    let chart = Chart::new(datasets)
        .block(block(
            theme,
            "track: height (m) vs time since launch (s)",
            false,
        ))
        .style(theme.base)
        .legend_position(Some(LegendPosition::TopRight))
        .hidden_legend_constraints((Constraint::Percentage(50), Constraint::Percentage(50)))
        .x_axis(
            Axis::default()
                .style(theme.muted)
                .bounds([0.0, t_max])
                .labels(["0".to_string(), format!("{} s", num(t_max, 3))]),
        )
        .y_axis(
            Axis::default()
                .style(theme.muted)
                .bounds([0.0, hi])
                .labels(["0".to_string(), opt(Some(hi), 3)]),
        );
    f.render_widget(chart, area);
}
