//! Report plots of recorded runs. Each plot kind is one entry in [`KINDS`]: the
//! columns it needs and a function turning those columns (and the run's
//! result) into a [`Figure`], a backend-free description of stacked panels,
//! series, markers and notes. One renderer draws any figure with plotters to
//! PNG (bitmap backend) or SVG, with a title, axis labels with units, a
//! legend, a grid and a caption naming the profile, gains, date and run.
//! Traces are thinned per pixel column before drawing (see [`super::decimate`]).
//!
//! Layout: `figure` (the backend-free description), `kinds` (the registry
//! and `build_figure`) with the builders by subject (`servo`, `friction`,
//! `ball`), `caption` (captions and number formatting), `layout` (the
//! figure's bands and panel stack), `panel` (one panel's drawing), `output`
//! (atomic writes); this file holds the entry points (`export_plot`,
//! `render_series`, `render_rgb`) and sizes.

use super::decimate;
use super::runlog::{Manifest, RunData};
use super::ExportError;
use plotters::coord::Shift;
use plotters::element::MultiLineText;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use serde::Serialize;
use serde_json::Value;
use std::borrow::Cow;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// The default plot size in pixels (width, height).
pub const DEFAULT_SIZE: (u32, u32) = (1600, 1000);
const MIN_SIZE: (u32, u32) = (320, 200);
const MAX_SIDE_PX: u32 = 8192;

const FONT: &str = "sans-serif";
static FONT_BYTES: &[u8] = include_bytes!("../../../assets/fonts/DejaVuSans.ttf");

/// Register the shipped DejaVu Sans as plotters' "sans-serif", once, so text
/// renders on machines without system fonts.
fn ensure_font() -> Result<(), ExportError> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let usable = *REGISTERED.get_or_init(|| {
        plotters::style::register_font(FONT, FontStyle::Normal, FONT_BYTES).is_ok()
    });
    if usable {
        Ok(())
    } else {
        Err(ExportError::Font {
            message: "assets/fonts/DejaVuSans.ttf is not a usable font".to_string(),
        })
    }
}

/// Series colours (colour-blind-friendly "tab10" shades).
pub mod palette {
    use plotters::style::RGBColor;
    pub const BLUE: RGBColor = RGBColor(31, 119, 180);
    pub const ORANGE: RGBColor = RGBColor(255, 127, 14);
    pub const GREEN: RGBColor = RGBColor(44, 160, 44);
    pub const RED: RGBColor = RGBColor(214, 39, 40);
    pub const PURPLE: RGBColor = RGBColor(148, 103, 189);
    pub const BROWN: RGBColor = RGBColor(140, 86, 75);
    pub const GRAY: RGBColor = RGBColor(127, 127, 127);
    pub const INK: RGBColor = RGBColor(30, 30, 30);
    pub const NAVY: RGBColor = RGBColor(18, 52, 110);
    pub const RUST: RGBColor = RGBColor(160, 70, 0);
}
use palette::{BLUE, GRAY, GREEN, INK, NAVY, ORANGE, PURPLE, RED, RUST};

const GRID_LIGHT: RGBColor = RGBColor(236, 236, 236);
const GRID_BOLD: RGBColor = RGBColor(205, 205, 205);
const CAPTION_INK: RGBColor = RGBColor(80, 80, 80);

mod ball;
mod caption;
mod figure;
mod friction;
mod kinds;
mod layout;
mod output;
mod panel;
mod servo;
#[cfg(test)]
mod tests;

use ball::*;
pub use caption::*;
pub use figure::*;
pub use friction::*;
pub use kinds::*;
use layout::*;
use output::*;
use panel::*;
use servo::*;

/// What an export drew.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct PlotSummary {
    pub kind: String,
    pub width: u32,
    pub height: u32,
    /// Samples (rows) plotted.
    pub points: usize,
    /// Vertices and dots actually drawn after thinning.
    pub drawn_points: usize,
    /// Where it was written (None for in-memory renders).
    pub out: Option<PathBuf>,
    /// What is worth telling about the data drawn when it came from
    /// another of the run's files (which of a session's sweeps, a skipped
    /// partial line...).
    pub notes: Vec<String>,
}

/// Parse "WxH" (also "W×H"), e.g. "1600x1000".
pub fn parse_size(s: &str) -> Result<(u32, u32), ExportError> {
    let bad = |reason: String| ExportError::BadSize {
        given: crate::inputs::clip(s),
        reason,
    };
    let t = s.trim();
    let (w, h) = t
        .split_once(['x', 'X', '×'])
        .ok_or_else(|| bad("no 'x' between width and height".into()))?;
    let parse = |part: &str, what: &str| -> Result<u32, ExportError> {
        let part = part.trim();
        let digits = part.strip_prefix('+').unwrap_or(part);
        if let Some(rest) = part.strip_prefix('-') {
            if !rest.is_empty() && rest.bytes().all(|b| b.is_ascii_digit()) {
                return Err(bad(format!("{what} {part} is negative")));
            }
        }
        if !digits.is_empty() && digits.bytes().all(|b| b.is_ascii_digit()) {
            return digits.parse::<u32>().map_err(|_| {
                bad(format!(
                    "{what} {} is too large (at most {MAX_SIDE_PX} pixels)",
                    crate::inputs::clip(part)
                ))
            });
        }
        Err(bad(format!(
            "{what} '{}' is not a whole number",
            crate::inputs::clip(part)
        )))
    };
    let (w, h) = (parse(w, "width")?, parse(h, "height")?);
    check_size((w, h)).map_err(|e| match e {
        ExportError::BadSize { reason, .. } => bad(reason),
        other => other,
    })?;
    Ok((w, h))
}

fn check_size((w, h): (u32, u32)) -> Result<(), ExportError> {
    if w < MIN_SIZE.0 || h < MIN_SIZE.1 || w > MAX_SIDE_PX || h > MAX_SIDE_PX {
        return Err(ExportError::BadSize {
            given: format!("{w}x{h}"),
            reason: format!(
                "must be between {}x{} and {MAX_SIDE_PX}x{MAX_SIDE_PX} pixels",
                MIN_SIZE.0, MIN_SIZE.1
            ),
        });
    }
    Ok(())
}

/// The two formats a plot is written in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlotFormat {
    Png,
    Svg,
}

/// Check a plot's output path before anything is drawn: its extension must
/// be `.png` or `.svg` (PNG bytes are never written under another name), and
/// it must be a new path or a regular file (never a symlink, folder, FIFO or
/// device, which the atomic rename would replace).
pub fn check_output_path(out: &Path) -> Result<PlotFormat, ExportError> {
    let bad = |reason: String| ExportError::BadOutput {
        path: out.to_path_buf(),
        reason,
    };
    let ext = out.extension().and_then(|e| e.to_str()).unwrap_or("");
    let format = if ext.eq_ignore_ascii_case("png") {
        PlotFormat::Png
    } else if ext.eq_ignore_ascii_case("svg") {
        PlotFormat::Svg
    } else if ext.is_empty() {
        return Err(bad("no extension: name the file .png or .svg".into()));
    } else {
        return Err(bad(format!(
            "'.{}' is not a plot format this writes: name the file .png or .svg",
            crate::inputs::clip(ext)
        )));
    };
    crate::inputs::check_output(out).map_err(|e| bad(e.reason()))?;
    Ok(format)
}

/// Export a recorded run's plot to `out` (`.svg` → SVG, `.png` → PNG).
pub fn export_plot(
    data: &RunData,
    kind: &str,
    out: &Path,
    size: (u32, u32),
) -> Result<PlotSummary, ExportError> {
    let caption = Caption::from_manifest(&data.manifest);
    let name = find_kind(kind)?.name;
    // The raw telemetry lives in its own file beside the run's data, and
    // so do a console session's strikes and sweeps.
    let other = if name == "telemetry" {
        Some(RunData::load_file(
            &data.dir,
            crate::export::telemetry::TELEMETRY_FILE,
        )?)
    } else {
        crate::export::session::plot_data(data, name)?
    };
    let data = other.as_ref().unwrap_or(data);
    let mut summary = render_series(
        kind,
        &data.series(),
        &data.manifest.result,
        &caption,
        out,
        size,
    )?;
    if other.is_some() {
        summary.notes = data.notes.clone();
    }
    Ok(summary)
}

/// Export a plot from columns held in memory (the console's live data): the
/// same figure as [`export_plot`] without a CSV on disk.
pub fn render_series(
    kind: &str,
    columns: &[(&str, &[f64])],
    result: &Value,
    caption: &Caption,
    out: &Path,
    size: (u32, u32),
) -> Result<PlotSummary, ExportError> {
    let is_svg = check_output_path(out)? == PlotFormat::Svg;
    let mut summary = if is_svg {
        check_size(size)?;
        ensure_font()?;
        let fig = build_figure(kind, columns, result)?;
        let mut svg = String::new();
        let drawn = {
            let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
            let drawn = draw_figure(&root, &fig, caption, Target::Svg)?;
            root.present().map_err(draw_err)?;
            drawn
        };
        write_atomic_bytes(out, svg.as_bytes())?;
        summary(kind, size, &fig, drawn)
    } else {
        let (rgb, summary) = render_rgb(kind, columns, result, caption, size)?;
        write_png(out, &rgb, size)?;
        summary
    };
    summary.out = Some(out.to_path_buf());
    Ok(summary)
}

/// Render a plot into an RGB buffer (3 bytes per pixel, rows top to bottom):
/// the exact pixels a PNG export writes.
pub fn render_rgb(
    kind: &str,
    columns: &[(&str, &[f64])],
    result: &Value,
    caption: &Caption,
    size: (u32, u32),
) -> Result<(Vec<u8>, PlotSummary), ExportError> {
    check_size(size)?;
    ensure_font()?;
    let fig = build_figure(kind, columns, result)?;
    let mut buf = vec![0u8; size.0 as usize * size.1 as usize * 3];
    let drawn = {
        let backend = BitMapBackend::with_buffer(&mut buf, size);
        let root = backend.into_drawing_area();
        let drawn = draw_figure(&root, &fig, caption, Target::Bitmap)?;
        root.present().map_err(draw_err)?;
        drawn
    };
    let s = summary(kind, size, &fig, drawn);
    Ok((buf, s))
}

fn summary(kind: &str, size: (u32, u32), fig: &Figure, drawn: usize) -> PlotSummary {
    let name = find_kind(kind).map(|k| k.name).unwrap_or(kind);
    PlotSummary {
        kind: name.into(),
        width: size.0,
        height: size.1,
        points: fig.points,
        drawn_points: drawn,
        out: None,
        notes: Vec::new(),
    }
}
