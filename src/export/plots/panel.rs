//! Drawing one panel: thin its traces, place its legend where it hides the
//! least, draw the mesh, lines, dots, markers, notes and legend.

use super::*;

/// The chart a panel is drawn on.
type Chart<'a, DB> = ChartContext<
    'a,
    DB,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

/// A panel's pixel geometry: its ranges and its plotting area's size.
#[derive(Clone, Copy)]
struct Frame {
    x: (f64, f64),
    y: (f64, f64),
    /// The plotting area, pixels.
    size: (u32, u32),
}

/// The legend's font, spacing and size (none: the panel has no labels).
struct Legend {
    font: TextStyle<'static>,
    margin: u32,
    icon: u32,
    dim: Option<(f64, f64)>,
}

/// Draw one panel; returns the number of points drawn.
pub(super) fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    panel: &Panel,
    x: (f64, f64),
    y: (f64, f64),
    show_x_desc: bool,
    m: &Metrics,
) -> Result<usize, ExportError> {
    let x_area = if show_x_desc {
        m.tick_px * 1.6 + m.desc_px * 1.6
    } else {
        m.tick_px * 1.9
    };
    let build = |y_range: (f64, f64)| {
        ChartBuilder::on(area)
            .margin_top(m.px(10.0))
            .margin_right(m.px(36.0))
            .margin_left(m.px(14.0))
            .margin_bottom(m.px(4.0))
            .x_label_area_size(x_area as u32)
            .y_label_area_size(m.px(118.0))
            .build_cartesian_2d(x.0..x.1, y_range.0..y_range.1)
            .map_err(draw_err)
    };
    // A first layout gives the plotting area's size in pixels; nothing is drawn yet.
    let size = build(y)?.plotting_area().dim_in_pixel();
    let segments = thin_traces(panel, x, size.0);
    let legend = legend_size(panel, m);
    let (y, position) = place_legend(panel, &segments, Frame { x, y, size }, legend.dim);
    let frame = Frame { x, y, size };
    let mut chart = build(y)?;
    draw_mesh(&mut chart, panel, frame, show_x_desc, m)?;
    // Length of a legend sample line, inside the legend's icon column.
    let icon = (legend.icon as i32 * 3 / 4).max(8);
    draw_guides(&mut chart, panel, frame, icon, m)?;
    let mut drawn = draw_traces(&mut chart, panel, &segments, frame, icon, m)?;
    drawn += draw_markers(&mut chart, panel, icon, m)?;
    for note in &panel.notes {
        chart
            .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())
            .map_err(draw_err)?
            .label(note.as_str())
            .legend(|(x, y)| EmptyElement::at((x, y)));
    }
    if legend.dim.is_some() {
        chart
            .configure_series_labels()
            .position(position)
            .margin(legend.margin)
            .legend_area_size(legend.icon)
            .label_font(legend.font.clone())
            .background_style(WHITE.mix(0.88))
            .border_style(shape(GRID_BOLD, 1))
            .draw()
            .map_err(draw_err)?;
    }
    Ok(drawn)
}

/// The line traces thinned to min/max per pixel column (depends on the x
/// range and the width only); dots and crosses are thinned when drawn.
fn thin_traces(panel: &Panel, x: (f64, f64), width_px: u32) -> Vec<Vec<Vec<(f64, f64)>>> {
    panel
        .series
        .iter()
        .map(|s| match s.style {
            Style::Line | Style::Dashed => decimate::min_max_columns(&s.x, &s.y, x, width_px),
            Style::Dots | Style::Crosses => Vec::new(),
        })
        .collect()
}

/// The legend's size, to find it a corner where it hides the least.
fn legend_size(panel: &Panel, m: &Metrics) -> Legend {
    let font = TextStyle::from((FONT, m.legend_px).into_font()).color(&INK);
    let margin = m.px(10.0);
    let icon = m.px(34.0);
    let mut labels: Vec<&str> = Vec::new();
    labels.extend(panel.hlines.iter().filter_map(|h| h.label.as_deref()));
    labels.extend(panel.vlines.iter().map(|v| v.label.as_str()));
    labels.extend(panel.series.iter().map(|s| s.label.as_str()));
    labels.extend(panel.markers.iter().map(|mk| mk.label.as_str()));
    labels.extend(panel.notes.iter().map(String::as_str));
    let dim = if labels.is_empty() {
        None
    } else {
        let mut text = MultiLineText::<_, &str>::new((0, 0), &font);
        for l in &labels {
            text.push_line(*l);
        }
        let (tw, th) = text
            .estimate_dimension()
            .unwrap_or((300, 30 * labels.len() as i32));
        Some((
            tw as f64 + icon as f64 + 2.0 * margin as f64,
            th as f64 + 2.0 * margin as f64,
        ))
    };
    Legend {
        font,
        margin,
        icon,
        dim,
    }
}

/// The pixels the panel's data covers (pixel coordinates of the plotting
/// area) with the y axis spanning `frame.y`.
fn occupied(panel: &Panel, segments: &[Vec<Vec<(f64, f64)>>], frame: Frame) -> Vec<(f64, f64)> {
    let Frame {
        x: (x0, x1),
        y: (ya, yb),
        size: (pw, ph),
    } = frame;
    let to_px = |(x, y): (f64, f64)| -> (f64, f64) {
        (
            (x - x0) / (x1 - x0) * pw as f64,
            (1.0 - (y - ya) / (yb - ya)) * ph as f64,
        )
    };
    let mut out = Vec::new();
    for (s, segs) in panel.series.iter().zip(segments) {
        match s.style {
            Style::Line | Style::Dashed => {
                for seg in segs {
                    out.push(to_px(seg[0]));
                    for w in seg.windows(2) {
                        sample_segment(to_px(w[0]), to_px(w[1]), &mut out);
                    }
                }
            }
            Style::Dots | Style::Crosses => {
                let pts = decimate::one_per_pixel(&s.x, &s.y, (x0, x1), (ya, yb), (pw, ph));
                out.extend(pts.into_iter().map(to_px));
            }
        }
    }
    out.extend(panel.markers.iter().map(|mk| to_px((mk.x, mk.y))));
    out
}

/// The legend's corner and the y range to draw with: when every corner hides
/// data, room is made above the data for the legend (if that leaves the data
/// at least half the height).
fn place_legend(
    panel: &Panel,
    segments: &[Vec<Vec<(f64, f64)>>],
    frame: Frame,
    legend: Option<(f64, f64)>,
) -> ((f64, f64), SeriesLabelPosition) {
    let Some(dim) = legend else {
        return (frame.y, SeriesLabelPosition::UpperRight);
    };
    let (y0, y1) = frame.y;
    let (pw, ph) = (frame.size.0 as f64, frame.size.1 as f64);
    let (pos, hidden) = best_corner(&occupied(panel, segments, frame), (pw, ph), dim);
    let f = (dim.1 + 10.0) / ph;
    if hidden > 0 && f <= 0.5 {
        let data_top = y1 - (y1 - y0) * 0.07 / 1.14;
        let top = (data_top - y0 * f) / (1.0 - f);
        let raised = Frame {
            y: (y0, top),
            ..frame
        };
        let (pos2, hidden2) = best_corner(&occupied(panel, segments, raised), (pw, ph), dim);
        if hidden2 < hidden {
            return ((y0, top), pos2);
        }
    }
    (frame.y, pos)
}

/// The grid, ticks and axis names.
fn draw_mesh<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart<'a, DB>,
    panel: &Panel,
    frame: Frame,
    show_x_desc: bool,
    m: &Metrics,
) -> Result<(), ExportError> {
    let ((x0, x1), (y0, y1), (pw, ph)) = (frame.x, frame.y, frame.size);
    let tick_font = (FONT, m.tick_px).into_font().color(&INK);
    let desc_font = (FONT, m.desc_px).into_font().color(&INK);
    let x_eps = (x1 - x0).abs() * 1e-9;
    let y_eps = (y1 - y0).abs() * 1e-9;
    let integer_x = panel.integer_x;
    let x_fmt = move |v: &f64| {
        if integer_x && (v - v.round()).abs() > 1e-6 {
            String::new()
        } else {
            sig(if v.abs() < x_eps { 0.0 } else { *v }, 4)
        }
    };
    let y_fmt = move |v: &f64| sig(if v.abs() < y_eps { 0.0 } else { *v }, 4);
    let y_ticks = ((ph as f64 / (m.tick_px * 2.2)) as usize).clamp(3, 12);
    let x_ticks = ((pw as f64 / (m.tick_px * 7.0)) as usize).clamp(3, 14);
    let mut mesh = chart.configure_mesh();
    mesh.label_style(tick_font)
        .axis_desc_style(desc_font)
        .bold_line_style(GRID_BOLD)
        .light_line_style(GRID_LIGHT)
        .max_light_lines(4)
        .axis_style(shape(INK, 1))
        .x_labels(x_ticks)
        .y_labels(y_ticks)
        .x_label_formatter(&x_fmt)
        .y_label_formatter(&y_fmt)
        .y_desc(panel.y_label.as_str());
    if show_x_desc {
        mesh.x_desc(panel.x_label.as_str());
    }
    mesh.draw().map_err(draw_err)
}

/// The dashed reference lines, horizontal and vertical.
fn draw_guides<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart<'a, DB>,
    panel: &Panel,
    frame: Frame,
    icon: i32,
    m: &Metrics,
) -> Result<(), ExportError> {
    let ((x0, x1), (y0, y1)) = (frame.x, frame.y);
    for hl in &panel.hlines {
        let style = shape(hl.color, m.px(1.5));
        let pts = vec![(x0, hl.y), (x1, hl.y)];
        let anno = chart
            .draw_series(DashedLineSeries::new(pts, m.px(10.0), m.px(7.0), style))
            .map_err(draw_err)?;
        if let Some(label) = &hl.label {
            line_legend(anno, label, style, true, icon);
        }
    }
    for vl in &panel.vlines {
        let style = shape(vl.color, m.px(2.0));
        let pts = vec![(vl.x, y0), (vl.x, y1)];
        let anno = chart
            .draw_series(DashedLineSeries::new(pts, m.px(12.0), m.px(6.0), style))
            .map_err(draw_err)?;
        line_legend(anno, &vl.label, style, true, icon);
    }
    Ok(())
}

/// The series: lines from their thinned segments, dots and crosses one per
/// pixel. Returns the points drawn.
fn draw_traces<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart<'a, DB>,
    panel: &Panel,
    segments: &[Vec<Vec<(f64, f64)>>],
    frame: Frame,
    icon: i32,
    m: &Metrics,
) -> Result<usize, ExportError> {
    let mut drawn = 0usize;
    for (s, segs) in panel.series.iter().zip(segments) {
        let color = s.color;
        match s.style {
            Style::Line | Style::Dashed => drawn += draw_line(chart, s, segs, icon, m)?,
            Style::Dots => {
                let pts = decimate::one_per_pixel(&s.x, &s.y, frame.x, frame.y, frame.size);
                drawn += pts.len();
                let r = m.px(3.2) as i32;
                let fill = color.mix(0.75).filled();
                chart
                    .draw_series(pts.iter().map(|p| Circle::new(*p, r, fill)))
                    .map_err(draw_err)?
                    .label(s.label.as_str())
                    .legend(move |(x, y)| Circle::new((x + icon / 2, y), r + 1, color.filled()));
            }
            Style::Crosses => {
                let pts = decimate::one_per_pixel(&s.x, &s.y, frame.x, frame.y, frame.size);
                drawn += pts.len();
                let r = m.px(4.5) as i32;
                let style = shape(color, m.px(1.8));
                chart
                    .draw_series(pts.iter().map(|p| Cross::new(*p, r, style)))
                    .map_err(draw_err)?
                    .label(s.label.as_str())
                    .legend(move |(x, y)| Cross::new((x + icon / 2, y), r, style));
            }
        }
    }
    Ok(drawn)
}

/// One line or dashed series from its segments; returns the vertices drawn.
fn draw_line<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart<'a, DB>,
    s: &Series,
    segs: &[Vec<(f64, f64)>],
    icon: i32,
    m: &Metrics,
) -> Result<usize, ExportError> {
    let style = shape(s.color, m.px(2.2));
    let dashed = s.style == Style::Dashed;
    let mut labelled = false;
    let mut drawn = 0;
    for seg in segs {
        drawn += seg.len();
        let anno = if dashed {
            chart
                .draw_series(DashedLineSeries::new(
                    seg.iter().copied(),
                    m.px(12.0),
                    m.px(7.0),
                    style,
                ))
                .map_err(draw_err)?
        } else if m.target == Target::Svg {
            chart
                .draw_series(LineSeries::new(seg.iter().copied(), style))
                .map_err(draw_err)?
        } else {
            // One element per segment: a thick polyline's miter
            // joins spike and leave holes where a noisy trace turns
            // back on itself every pixel.
            let pieces: Vec<PathElement<(f64, f64)>> = if seg.len() == 1 {
                vec![PathElement::new(vec![seg[0], seg[0]], style)]
            } else {
                seg.windows(2)
                    .map(|w| PathElement::new(vec![w[0], w[1]], style))
                    .collect()
            };
            chart.draw_series(pieces).map_err(draw_err)?
        };
        if !labelled {
            labelled = true;
            line_legend(anno, &s.label, style, dashed, icon);
        }
    }
    if !labelled {
        // Nothing finite to draw: keep the legend entry.
        let anno = chart
            .draw_series(LineSeries::new(Vec::<(f64, f64)>::new(), style))
            .map_err(draw_err)?;
        line_legend(anno, &s.label, style, dashed, icon);
    }
    Ok(drawn)
}

/// The markers (filled rings); returns how many.
fn draw_markers<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart<'a, DB>,
    panel: &Panel,
    icon: i32,
    m: &Metrics,
) -> Result<usize, ExportError> {
    for mk in &panel.markers {
        let r = m.px(9.0) as i32;
        let color = mk.color;
        let ring = shape(INK, m.px(2.0));
        chart
            .draw_series(std::iter::once(
                EmptyElement::at((mk.x, mk.y))
                    + Circle::new((0, 0), r, color.filled())
                    + Circle::new((0, 0), r, ring),
            ))
            .map_err(draw_err)?
            .label(mk.label.as_str())
            .legend(move |(x, y)| {
                EmptyElement::at((x + icon / 2, y))
                    + Circle::new((0, 0), r - 2, color.filled())
                    + Circle::new((0, 0), r - 2, ring)
            });
    }
    Ok(panel.markers.len())
}

pub(super) fn line_legend<'a, DB: DrawingBackend + 'a>(
    anno: &mut plotters::chart::SeriesAnno<'a, DB>,
    label: &str,
    style: ShapeStyle,
    dashed: bool,
    len: i32,
) {
    anno.label(label);
    if dashed {
        let (a, b) = (len * 3 / 8, len * 5 / 8);
        anno.legend(move |(x, y)| {
            EmptyElement::at((x, y))
                + PathElement::new(vec![(0, 0), (a, 0)], style)
                + PathElement::new(vec![(b, 0), (len, 0)], style)
        });
    } else {
        anno.legend(move |(x, y)| PathElement::new(vec![(x, y), (x + len, y)], style));
    }
}

/// Add points along a segment (pixel coordinates) so long lines count as
/// occupying the space they cross.
pub(super) fn sample_segment(a: (f64, f64), b: (f64, f64), out: &mut Vec<(f64, f64)>) {
    let len = ((b.0 - a.0).powi(2) + (b.1 - a.1).powi(2)).sqrt();
    let steps = (len / 8.0).ceil().clamp(1.0, 400.0) as usize;
    for k in 0..=steps {
        let f = k as f64 / steps as f64;
        out.push((a.0 + (b.0 - a.0) * f, a.1 + (b.1 - a.1) * f));
    }
}

/// The legend corner hiding the fewest drawn points, and how many it hides
/// (ties: upper right, upper left, lower right, lower left).
pub(super) fn best_corner(
    occupied: &[(f64, f64)],
    (pw, ph): (f64, f64),
    (lw, lh): (f64, f64),
) -> (SeriesLabelPosition, usize) {
    let pad = 5.0;
    let candidates = [
        (SeriesLabelPosition::UpperRight, pw - lw - pad, pad),
        (SeriesLabelPosition::UpperLeft, pad, pad),
        (
            SeriesLabelPosition::LowerRight,
            pw - lw - pad,
            ph - lh - pad,
        ),
        (SeriesLabelPosition::LowerLeft, pad, ph - lh - pad),
    ];
    let mut best = (SeriesLabelPosition::UpperRight, usize::MAX);
    for (pos, x, y) in candidates {
        let count = occupied
            .iter()
            .filter(|(px, py)| *px >= x && *px <= x + lw && *py >= y && *py <= y + lh)
            .count();
        if count < best.1 {
            best = (pos, count);
        }
    }
    best
}
