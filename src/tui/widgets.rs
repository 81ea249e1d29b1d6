//! Small drawing helpers shared by the panes: the half-block bitmap, chart
//! ranges and labels, number formatting, and centred pop-up areas; the
//! Braille line chart is in [`line_chart`].

pub mod line_chart;

use super::feeds::vision::Bitmap;
use super::theme::Theme;
use ratatui::buffer::Buffer;
use ratatui::layout::Rect;
use ratatui::style::Style;
use ratatui::widgets::Widget;

/// Draws a bitmap two pixels per cell with half-block characters (▀ ▄ █),
/// scaled down to fit and centred, keeping its aspect ratio (a cell is about
/// twice as tall as wide, so a half-block pixel is about square).
pub struct HalfBlocks<'a> {
    pub bitmap: &'a Bitmap,
    pub style: Style,
}

impl Widget for HalfBlocks<'_> {
    fn render(self, area: Rect, buf: &mut Buffer) {
        let b = self.bitmap;
        if area.width == 0 || area.height == 0 || b.width == 0 || b.height == 0 {
            return;
        }
        let (w, h) = (area.width as f64, area.height as f64 * 2.0);
        let scale = (b.width as f64 / w).max(b.height as f64 / h).max(1e-9);
        let cols = ((b.width as f64 / scale).floor() as u16).clamp(1, area.width);
        let rows = ((b.height as f64 / scale / 2.0).ceil() as u16).clamp(1, area.height);
        let x_off = area.x + (area.width - cols) / 2;
        let y_off = area.y + (area.height - rows) / 2;
        let px = |i: u16| {
            (
                (i as f64 * scale) as usize,
                (((i + 1) as f64 * scale).ceil() as usize).max((i as f64 * scale) as usize + 1),
            )
        };
        for cy in 0..rows {
            let (top0, top1) = px(2 * cy);
            let (bot0, bot1) = px(2 * cy + 1);
            for cx in 0..cols {
                let (x0, x1) = px(cx);
                let top = b.any(x0, x1, top0, top1);
                let bottom = b.any(x0, x1, bot0, bot1);
                let ch = match (top, bottom) {
                    (true, true) => "█",
                    (true, false) => "▀",
                    (false, true) => "▄",
                    (false, false) => " ",
                };
                if let Some(cell) = buf.cell_mut((x_off + cx, y_off + cy)) {
                    cell.set_symbol(ch).set_style(self.style);
                }
            }
        }
    }
}

/// A y range that shows `lo..hi` with a margin, never empty.
pub fn padded(lo: f64, hi: f64, min_span: f64) -> (f64, f64) {
    if !(lo.is_finite() && hi.is_finite()) {
        return (-1.0, 1.0);
    }
    let span = (hi - lo).max(min_span);
    let mid = 0.5 * (lo + hi);
    (mid - 0.55 * span, mid + 0.55 * span)
}

/// Merge ranges (the range helper shared with the plots).
pub use crate::export::decimate::union;

/// A compact number: about `digits` significant digits, no trailing zeros.
pub fn num(v: f64, digits: usize) -> String {
    if !v.is_finite() {
        return "—".into();
    }
    if v == 0.0 {
        return "0".into();
    }
    let digits = digits.max(1);
    let mag = v.abs().log10().floor() as i32;
    let trim = |s: String| {
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        }
    };
    if !(-4..6).contains(&mag) {
        let s = format!("{:.*e}", digits - 1, v);
        return match s.split_once('e') {
            Some((m, e)) => format!("{}e{e}", trim(m.to_string())),
            None => s,
        };
    }
    let decimals = (digits as i32 - 1 - mag).max(0) as usize;
    trim(format!("{v:.decimals$}"))
}

/// A number or a dash.
pub fn opt(v: Option<f64>, digits: usize) -> String {
    v.map(|x| num(x, digits)).unwrap_or_else(|| "—".into())
}

/// A centred rectangle of at most `w`×`h` inside `area`.
pub fn centered(area: Rect, w: u16, h: u16) -> Rect {
    let w = w.min(area.width);
    let h = h.min(area.height);
    Rect {
        x: area.x + (area.width - w) / 2,
        y: area.y + (area.height - h) / 2,
        width: w,
        height: h,
    }
}

/// A block with the theme's borders and a title.
pub fn block<'a>(theme: &Theme, title: &'a str, focused: bool) -> ratatui::widgets::Block<'a> {
    use ratatui::widgets::{Block, Borders};
    Block::default()
        .borders(Borders::ALL)
        .border_style(if focused {
            theme.border_focused
        } else {
            theme.border
        })
        .title(ratatui::text::Span::styled(title, theme.title))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn half_blocks_draw_a_lit_pixel() {
        let mut bm = Bitmap::new(4, 4);
        bm.set(0, 0, true);
        bm.set(3, 3, true);
        let area = Rect::new(0, 0, 4, 2);
        let mut buf = Buffer::empty(area);
        HalfBlocks {
            bitmap: &bm,
            style: Style::default(),
        }
        .render(area, &mut buf);
        assert_eq!(buf[(0, 0)].symbol(), "▀");
        assert_eq!(buf[(3, 1)].symbol(), "▄");
        assert_eq!(buf[(1, 0)].symbol(), " ");
    }

    #[test]
    fn half_blocks_never_draw_outside() {
        let mut bm = Bitmap::new(640, 480);
        for i in 0..480 {
            bm.set(i, i, true);
        }
        for (w, h) in [(1, 1), (3, 1), (1, 7), (80, 20), (200, 60)] {
            let area = Rect::new(2, 3, w, h);
            let mut buf = Buffer::empty(Rect::new(0, 0, w + 4, h + 6));
            HalfBlocks {
                bitmap: &bm,
                style: Style::default(),
            }
            .render(area, &mut buf);
        }
    }

    #[test]
    fn numbers_are_compact() {
        assert_eq!(num(0.13390, 4), "0.1339");
        assert_eq!(num(250000.0, 3), "250000");
        assert_eq!(num(0.000443, 3), "0.000443");
        assert_eq!(num(1.5e-7, 2), "1.5e-7");
        assert_eq!(num(f64::NAN, 3), "—");
        assert_eq!(num(-2.0, 3), "-2");
    }

    #[test]
    fn half_blocks_survive_a_bitmap_shorter_than_its_size() {
        let bm = Bitmap {
            width: 10,
            height: 10,
            bits: vec![true; 7],
        };
        let area = Rect::new(0, 0, 5, 3);
        let mut buf = Buffer::empty(area);
        HalfBlocks {
            bitmap: &bm,
            style: Style::default(),
        }
        .render(area, &mut buf);
    }

    #[test]
    fn padded_ranges_are_never_empty() {
        let (a, b) = padded(1.0, 1.0, 0.1);
        assert!(b > a);
        assert_eq!(padded(f64::NAN, 1.0, 0.1), (-1.0, 1.0));
    }
}
