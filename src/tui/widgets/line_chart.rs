//! A line chart drawn in Braille dots that puts the same cells into the
//! buffer as ratatui's `Chart` with `Marker::Braille` / `GraphType::Line`
//! datasets, at a fraction of the cost: ratatui paints each dataset on a
//! canvas of its own (restyling the whole plot area, allocating a grid and
//! converting it to a string per dataset); here every dataset is painted
//! into one reused dot grid and only the cells it touched are written.
//!
//! The frame (block, axis lines, labels) is still ratatui's `Chart`, drawn
//! without datasets; the plot area and the legend follow its layout rules.
//! The tests compare whole buffers against ratatui's own rendering.

use ratatui::buffer::Buffer;
use ratatui::layout::{Constraint, Flex, Layout, Rect};
use ratatui::style::{Color, Style};
use ratatui::symbols::braille::{BLANK, DOTS};
use ratatui::text::Line;
use ratatui::widgets::{Axis, Block, Chart, Widget};

/// One line of the chart: its legend name, style and points (x, y).
#[derive(Debug, Clone, Copy)]
pub struct Series<'a> {
    pub name: &'a str,
    pub style: Style,
    pub points: &'a [(f64, f64)],
}

/// A chart's axis: bounds, the labels at its two ends, and its style.
#[derive(Debug, Clone)]
pub struct ChartAxis {
    pub bounds: [f64; 2],
    pub labels: [String; 2],
    pub style: Style,
}

impl ChartAxis {
    fn to_axis(&self) -> Axis<'static> {
        Axis::default()
            .style(self.style)
            .bounds(self.bounds)
            .labels(self.labels.clone())
    }
}

/// A Braille line chart with a top-left legend (hidden when it would take
/// more than `legend_max_percent` of the plot's width or height).
#[derive(Debug, Clone)]
pub struct LineChart<'a> {
    pub block: Block<'a>,
    pub style: Style,
    pub x: ChartAxis,
    pub y: ChartAxis,
    pub series: Vec<Series<'a>>,
    pub legend_max_percent: u16,
}

impl LineChart<'_> {
    /// The same chart as ratatui's widget (for the tests' comparison).
    pub fn to_ratatui(&self) -> Chart<'_> {
        use ratatui::symbols::Marker;
        use ratatui::widgets::{Dataset, GraphType, LegendPosition};
        let datasets = self
            .series
            .iter()
            .map(|s| {
                Dataset::default()
                    .name(s.name)
                    .marker(Marker::Braille)
                    .graph_type(GraphType::Line)
                    .style(s.style)
                    .data(s.points)
            })
            .collect();
        let pct = Constraint::Percentage(self.legend_max_percent);
        Chart::new(datasets)
            .block(self.block.clone())
            .style(self.style)
            .legend_position(Some(LegendPosition::TopLeft))
            .hidden_legend_constraints((pct, pct))
            .x_axis(self.x.to_axis())
            .y_axis(self.y.to_axis())
    }

    /// The plot area inside `inner` (the block's inside), by `Chart`'s rules
    /// for two labels on each axis and no axis titles.
    fn graph_area(&self, inner: Rect) -> Option<Rect> {
        if inner.height == 0 || inner.width == 0 {
            return None;
        }
        let mut x = inner.left();
        let mut y = inner.bottom() - 1;
        if y > inner.top() {
            y -= 1; // the x labels' row
        }
        // The y labels, or the part of the first x label (left-aligned)
        // left of the y axis, at most a third of the width.
        let width = |s: &String| Line::from(s.as_str()).width() as u16;
        let y_labels = self.y.labels.iter().map(width).max().unwrap_or(0);
        let first_x = width(&self.x.labels[0]).saturating_sub(1);
        x += y_labels.max(first_x).min(inner.width / 3);
        if y > inner.top() {
            y -= 1; // the x axis line
        }
        if x + 1 < inner.right() {
            x += 1; // the y axis line
        }
        let w = inner.right().saturating_sub(x);
        let h = y.saturating_sub(inner.top()).saturating_add(1);
        Some(Rect::new(x, inner.top(), w, h))
    }

    fn legend_area(&self, graph: Rect) -> Option<Rect> {
        let widths = self
            .series
            .iter()
            .map(|s| Line::from(s.name).width() as u16);
        let inner_width = widths.clone().max()?;
        let (w, h) = (inner_width + 2, widths.count() as u16 + 2);
        let pct = Constraint::Percentage(self.legend_max_percent);
        let [max_w] = Layout::horizontal([pct]).flex(Flex::Start).areas(graph);
        let [max_h] = Layout::vertical([pct]).flex(Flex::Start).areas(graph);
        (inner_width > 0 && w <= max_w.width && h <= max_h.height)
            .then(|| Rect::new(graph.left(), graph.top(), w, h))
    }
}

/// The dots of a plot area, `(width * 2) × (height * 4)`, one byte per cell.
struct DotGrid {
    width: usize,
    cells: Vec<u8>,
}

impl DotGrid {
    fn paint(&mut self, x: usize, y: usize) {
        if let Some(c) = self.cells.get_mut(y / 4 * self.width + x / 2) {
            *c |= DOTS[y % 4][x % 2] as u8;
        }
    }
}

/// Canvas coordinates to dots, as ratatui's `Painter::get_point`.
struct Mapping {
    x_bounds: [f64; 2],
    y_bounds: [f64; 2],
    res: (f64, f64),
}

impl Mapping {
    fn point(&self, x: f64, y: f64) -> Option<(usize, usize)> {
        let [left, right] = self.x_bounds;
        let [bottom, top] = self.y_bounds;
        if x < left || x > right || y < bottom || y > top {
            return None;
        }
        let width = (right - left).abs();
        let height = (top - bottom).abs();
        if width == 0.0 || height == 0.0 {
            return None;
        }
        let px = ((x - left) * (self.res.0 - 1.0) / width) as usize;
        let py = ((top - y) * (self.res.1 - 1.0) / height) as usize;
        Some((px, py))
    }
}

/// A line between two dots, as ratatui's canvas `Line` (Bresenham).
fn line(g: &mut DotGrid, (x1, y1): (usize, usize), (x2, y2): (usize, usize)) {
    let (dx, dy) = (x1.abs_diff(x2), y1.abs_diff(y2));
    if dx == 0 {
        for y in y1.min(y2)..=y1.max(y2) {
            g.paint(x1, y);
        }
    } else if dy == 0 {
        for x in x1.min(x2)..=x1.max(x2) {
            g.paint(x, y1);
        }
    } else if dy < dx {
        let ((ax, ay), (bx, by)) = if x1 > x2 {
            ((x2, y2), (x1, y1))
        } else {
            ((x1, y1), (x2, y2))
        };
        let (dx, dy) = ((bx - ax) as isize, (by as isize - ay as isize).abs());
        let mut d = 2 * dy - dx;
        let mut y = ay;
        for x in ax..=bx {
            g.paint(x, y);
            if d > 0 {
                y = if ay > by {
                    y.saturating_sub(1)
                } else {
                    y.saturating_add(1)
                };
                d -= 2 * dx;
            }
            d += 2 * dy;
        }
    } else {
        let ((ax, ay), (bx, by)) = if y1 > y2 {
            ((x2, y2), (x1, y1))
        } else {
            ((x1, y1), (x2, y2))
        };
        let (dx, dy) = ((bx as isize - ax as isize).abs(), (by - ay) as isize);
        let mut d = 2 * dx - dy;
        let mut x = ax;
        for y in ay..=by {
            g.paint(x, y);
            if d > 0 {
                x = if ax > bx {
                    x.saturating_sub(1)
                } else {
                    x.saturating_add(1)
                };
                d -= 2 * dy;
            }
            d += 2 * dx;
        }
    }
}

impl Widget for &LineChart<'_> {
    fn render(self, area: Rect, buf: &mut Buffer) {
        let area = area.intersection(buf.area);
        if area.is_empty() {
            return;
        }
        let frame = Chart::new(Vec::new())
            .block(self.block.clone())
            .style(self.style)
            .x_axis(self.x.to_axis())
            .y_axis(self.y.to_axis());
        // The legend's background is the chart's style where the block
        // starts, as ratatui samples it before the labels go on. With a
        // border at the top left no label reaches that cell, and the frame
        // is drawn once; without, the block is drawn first to sample it.
        let inner = self.block.inner(area);
        let original_style = if inner.left() > area.left() && inner.top() > area.top() {
            frame.render(area, buf);
            buf[(area.left(), area.top())].style()
        } else {
            buf.set_style(area, self.style);
            (&self.block).render(area, buf);
            let style = buf[(area.left(), area.top())].style();
            frame.render(area, buf);
            style
        };
        let Some(graph) = self.graph_area(inner) else {
            return;
        };
        if !graph.is_empty() && !self.series.is_empty() {
            // ratatui's canvas sets the plot's background; the chart's
            // style has already set it when it has one (a pass over every
            // cell saved).
            if self.style.bg.is_none() {
                buf.set_style(graph, Style::default().bg(Color::Reset));
            }
            let (w, h) = (graph.width as usize, graph.height as usize);
            let mut grid = DotGrid {
                width: w,
                cells: vec![0; w * h],
            };
            let map = Mapping {
                x_bounds: self.x.bounds,
                y_bounds: self.y.bounds,
                res: (w as f64 * 2.0, h as f64 * 4.0),
            };
            for s in &self.series {
                grid.cells.fill(0);
                for &(x, y) in s.points {
                    if let Some((px, py)) = map.point(x, y) {
                        grid.paint(px, py);
                    }
                }
                for pair in s.points.windows(2) {
                    let (a, b) = (
                        map.point(pair[0].0, pair[0].1),
                        map.point(pair[1].0, pair[1].1),
                    );
                    if let (Some(a), Some(b)) = (a, b) {
                        line(&mut grid, a, b);
                    }
                }
                let fg = s.style.fg.unwrap_or(Color::Reset);
                for (i, dots) in grid.cells.iter().enumerate().filter(|(_, d)| **d != 0) {
                    let ch = char::from_u32(u32::from(BLANK) | u32::from(*dots)).unwrap_or(' ');
                    let pos = (graph.left() + (i % w) as u16, graph.top() + (i / w) as u16);
                    let cell = buf[pos].set_char(ch);
                    if fg != Color::Reset {
                        cell.set_fg(fg);
                    }
                }
            }
        }
        if let Some(legend) = self.legend_area(graph) {
            buf.set_style(legend, original_style);
            Block::bordered().render(legend, buf);
            for (i, s) in self.series.iter().enumerate() {
                Line::from(s.name).patch_style(s.style).render(
                    Rect::new(legend.x + 1, legend.y + 1 + i as u16, legend.width - 2, 1),
                    buf,
                );
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ratatui::style::Modifier;

    fn chart<'a>(points: &'a [Vec<(f64, f64)>], x: [f64; 2], y: [f64; 2]) -> LineChart<'a> {
        let names = ["measured", "reference", "estimated"];
        let colors = [Color::Cyan, Color::Yellow, Color::Reset];
        LineChart {
            block: Block::bordered().title("position (rad)"),
            style: Style::default().fg(Color::White).bg(Color::Black),
            x: ChartAxis {
                bounds: x,
                labels: [format!("{:.1} s", x[0]), format!("{:.1} s", x[1])],
                style: Style::default().fg(Color::Gray),
            },
            y: ChartAxis {
                bounds: y,
                labels: [format!("{:.3}", y[0]), format!("{:.3}", y[1])],
                style: Style::default().fg(Color::Gray),
            },
            series: points
                .iter()
                .enumerate()
                .map(|(i, p)| Series {
                    name: names[i % 3],
                    style: Style::default()
                        .fg(colors[i % 3])
                        .add_modifier(Modifier::BOLD),
                    points: p,
                })
                .collect(),
            legend_max_percent: 60,
        }
    }

    fn both(c: &LineChart, area: Rect) -> (Buffer, Buffer) {
        let mut mine = Buffer::empty(area);
        let mut theirs = Buffer::empty(area);
        c.render(area, &mut mine);
        c.to_ratatui().render(area, &mut theirs);
        (mine, theirs)
    }

    /// A deterministic wiggle with steep and flat parts, some points out of
    /// the y bounds.
    fn wave(n: usize, phase: f64, t0: f64, t1: f64) -> Vec<(f64, f64)> {
        (0..n)
            .map(|i| {
                let t = t0 + (t1 - t0) * i as f64 / (n - 1) as f64;
                let v = (3.0 * t + phase).sin() + 0.3 * (17.0 * t).cos();
                (t, if i % 37 == 5 { v * 2.0 } else { v })
            })
            .collect()
    }

    #[test]
    fn the_cells_are_ratatuis_own_at_many_sizes() {
        let data = vec![
            wave(180, 0.0, 0.0, 10.0),
            wave(181, 1.0, 0.0, 10.0),
            wave(7, 2.0, 2.0, 8.0),
        ];
        let mut sizes = 0;
        for (w, h) in [
            (100, 19),
            (98, 18),
            (200, 57),
            (60, 10),
            (24, 6),
            (12, 5),
            (9, 4),
            (3, 3),
            (40, 1),
            (1, 40),
            (0, 5),
        ] {
            for (x, y) in [([0.0, 10.0], [-1.5, 1.5]), ([1.0, 9.0], [-0.5, 0.6])] {
                let area = Rect::new(3, 2, w, h);
                let c = chart(&data, x, y);
                let (mine, theirs) = both(&c, area);
                assert_eq!(mine, theirs, "{w}×{h}, x {x:?}, y {y:?}");
                sizes += 1;
            }
        }
        assert_eq!(sizes, 22);
    }

    #[test]
    fn degenerate_bounds_and_empty_series_match_too() {
        let data = vec![vec![(1.0, 1.0)], Vec::new(), wave(50, 0.0, 0.0, 1.0)];
        for (x, y) in [
            ([1.0, 1.0], [0.0, 2.0]),
            ([0.0, 1.0], [1.0, 1.0]),
            ([0.0, 1.0], [5.0, 6.0]),
        ] {
            let c = chart(&data, x, y);
            let (mine, theirs) = both(&c, Rect::new(0, 0, 50, 16));
            assert_eq!(mine, theirs, "x {x:?}, y {y:?}");
        }
        // No borders and no background colour: the slow paths.
        let mut c = chart(&data, [0.0, 1.0], [-1.0, 1.0]);
        c.block = Block::default().title("bare");
        c.style = Style::default().fg(Color::White);
        for area in [Rect::new(0, 0, 50, 16), Rect::new(2, 1, 30, 8)] {
            let (mine, theirs) = both(&c, area);
            assert_eq!(mine, theirs, "borderless {area:?}");
        }
        // No series: the frame only, like ratatui's chart without datasets.
        let c = chart(&[], [0.0, 1.0], [0.0, 1.0]);
        let (mine, theirs) = both(&c, Rect::new(0, 0, 50, 16));
        assert_eq!(mine, theirs);
    }

    #[test]
    fn a_line_shows_in_the_plot() {
        let data = vec![vec![(0.0, 0.0), (10.0, 1.0)]];
        let c = chart(&data, [0.0, 10.0], [0.0, 1.0]);
        let area = Rect::new(0, 0, 60, 20);
        let (mine, _) = both(&c, area);
        let braille = mine
            .content()
            .iter()
            .filter(|c| {
                let ch = c.symbol().chars().next().unwrap_or(' ');
                ('\u{2801}'..='\u{28ff}').contains(&ch)
            })
            .count();
        assert!(braille > 20, "{braille} Braille cells");
    }
}
