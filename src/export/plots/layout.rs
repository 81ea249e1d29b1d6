//! A figure's layout on a drawing area: font sizes for the output size,
//! the title and caption bands, the panels stacked by weight and their
//! shared or own axis ranges.

use super::*;

/// What is being drawn on: thick polylines are split into segments on
/// bitmaps (see `draw_panel`); SVG viewers join them properly.
#[derive(Clone, Copy, PartialEq, Eq)]
pub(super) enum Target {
    Bitmap,
    Svg,
}

/// Font sizes and spacings for one output size.
pub(super) struct Metrics {
    pub(super) target: Target,
    pub(super) s: f64,
    pub(super) title_px: f64,
    pub(super) desc_px: f64,
    pub(super) tick_px: f64,
    pub(super) legend_px: f64,
    pub(super) caption_px: f64,
}

impl Metrics {
    pub(super) fn new((w, h): (u32, u32), target: Target) -> Self {
        let s = (w as f64 / 1600.0).min(h as f64 / 1000.0).clamp(0.3, 5.0);
        let f = |px: f64| (px * s).max(9.0);
        Metrics {
            target,
            s,
            title_px: f(34.0),
            desc_px: f(23.0),
            tick_px: f(18.0),
            legend_px: f(19.0),
            caption_px: f(18.0),
        }
    }
    pub(super) fn px(&self, v: f64) -> u32 {
        (v * self.s).round().max(1.0) as u32
    }
}

use super::super::decimate::{finite_range, union};

pub(super) fn panel_x_range(p: &Panel) -> Option<(f64, f64)> {
    let mut r = None;
    for s in &p.series {
        // Only x values with a finite y are drawn.
        let xs =
            s.x.iter()
                .zip(s.y.iter())
                .filter(|(_, y)| y.is_finite())
                .map(|(x, _)| *x);
        r = union(r, finite_range(xs));
    }
    r = union(r, finite_range(p.markers.iter().map(|m| m.x)));
    union(r, finite_range(p.vlines.iter().map(|v| v.x)))
}

pub(super) fn panel_y_range(p: &Panel, x: (f64, f64)) -> Option<(f64, f64)> {
    let mut r = None;
    for s in &p.series {
        let ys =
            s.x.iter()
                .zip(s.y.iter())
                .filter(|(xv, _)| **xv >= x.0 && **xv <= x.1)
                .map(|(_, y)| *y);
        r = union(r, finite_range(ys));
    }
    r = union(r, finite_range(p.markers.iter().map(|m| m.y)));
    union(r, finite_range(p.hlines.iter().map(|h| h.y)))
}

/// Widen an empty or degenerate range, then pad it by `frac` each side.
pub(super) fn padded((lo, hi): (f64, f64), frac: f64) -> (f64, f64) {
    let span = hi - lo;
    if span <= 0.0 || !span.is_finite() {
        let d = if lo == 0.0 { 1.0 } else { lo.abs() * 0.1 };
        return (lo - d, hi + d);
    }
    (lo - span * frac, hi + span * frac)
}

pub(super) fn truncate_to_width<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    text: &str,
    style: &TextStyle,
    max_px: u32,
) -> String {
    let fits = |t: &str| {
        area.estimate_text_size(t, style)
            .map(|(w, _)| w <= max_px)
            .unwrap_or(true)
    };
    if fits(text) {
        return text.to_string();
    }
    let chars: Vec<char> = text.chars().collect();
    let (mut lo, mut hi) = (0usize, chars.len());
    while lo < hi {
        let mid = (lo + hi).div_ceil(2);
        let candidate: String = chars[..mid].iter().collect::<String>() + "…";
        if fits(&candidate) {
            lo = mid;
        } else {
            hi = mid - 1;
        }
    }
    chars[..lo].iter().collect::<String>() + "…"
}

/// Draw a figure onto a drawing area; returns the number of points drawn.
pub(super) fn draw_figure<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    fig: &Figure,
    caption: &Caption,
    target: Target,
) -> Result<usize, ExportError> {
    let (w, h) = root.dim_in_pixel();
    let m = Metrics::new((w, h), target);
    root.fill(&WHITE).map_err(draw_err)?;

    // Title band, body, caption band.
    let title_h = (m.title_px * 1.9) as u32;
    let line_h = m.caption_px * 1.3;
    let caption_h = (m.caption_px * 2.4 + line_h * caption.lines.len() as f64) as u32;
    let (title_area, rest) = root.split_vertically(title_h);
    let rest_h = rest.dim_in_pixel().1;
    let (body, caption_area) = rest.split_vertically(rest_h.saturating_sub(caption_h));

    let title = caption.title.clone().unwrap_or_else(|| fig.title.clone());
    let title_style = TextStyle::from((FONT, m.title_px).into_font())
        .color(&INK)
        .pos(Pos::new(HPos::Center, VPos::Center));
    title_area
        .draw(&Text::new(
            title,
            (w as i32 / 2, title_h as i32 / 2 + m.px(4.0) as i32),
            title_style,
        ))
        .map_err(draw_err)?;

    let margin = m.px(24.0);
    let cap_style = TextStyle::from((FONT, m.caption_px).into_font())
        .color(&CAPTION_INK)
        .pos(Pos::new(HPos::Left, VPos::Center));
    let cap_text = truncate_to_width(
        &caption_area,
        &caption.text(),
        &cap_style,
        w.saturating_sub(2 * margin),
    );
    caption_area
        .draw(&PathElement::new(
            vec![(margin as i32, 1), ((w - margin) as i32, 1)],
            GRID_BOLD,
        ))
        .map_err(draw_err)?;
    let first_y = (m.caption_px * 1.2) as i32 + 1;
    caption_area
        .draw(&Text::new(
            cap_text,
            (margin as i32, first_y),
            cap_style.clone(),
        ))
        .map_err(draw_err)?;
    for (k, line) in caption.lines.iter().enumerate() {
        let text = truncate_to_width(
            &caption_area,
            line,
            &cap_style,
            w.saturating_sub(2 * margin),
        );
        let y = first_y + (line_h * (k + 1) as f64) as i32;
        caption_area
            .draw(&Text::new(text, (margin as i32, y), cap_style.clone()))
            .map_err(draw_err)?;
    }

    // Panels stacked by weight.
    let body_h = body.dim_in_pixel().1;
    let total: u32 = fig
        .panels
        .iter()
        .map(|p| p.weight.max(1))
        .sum::<u32>()
        .max(1);
    let mut acc = 0u32;
    let mut breaks = Vec::new();
    for p in fig.panels.iter().take(fig.panels.len().saturating_sub(1)) {
        acc += p.weight.max(1);
        breaks.push((body_h as u64 * acc as u64 / total as u64) as i32);
    }
    let areas = body.split_by_breakpoints(Vec::<i32>::new(), breaks);

    let shared = if fig.shared_x {
        fig.panels
            .iter()
            .fold(None, |acc, p| union(acc, panel_x_range(p)))
    } else {
        None
    };
    let mut drawn = 0;
    let last = fig.panels.len().saturating_sub(1);
    for (i, (panel, area)) in fig.panels.iter().zip(&areas).enumerate() {
        let x_range = shared
            .or_else(|| panel_x_range(panel))
            .unwrap_or((0.0, 1.0));
        let x_range = if panel.pad_x {
            padded(x_range, 0.03)
        } else {
            padded(x_range, 0.0)
        };
        let y_range = padded(panel_y_range(panel, x_range).unwrap_or((0.0, 1.0)), 0.07);
        let show_x_desc = !fig.shared_x || i == last;
        drawn += draw_panel(area, panel, x_range, y_range, show_x_desc, &m)?;
    }
    Ok(drawn)
}

pub(super) fn shape(color: RGBColor, width: u32) -> ShapeStyle {
    ShapeStyle {
        color: color.to_rgba(),
        filled: false,
        stroke_width: width,
    }
}
