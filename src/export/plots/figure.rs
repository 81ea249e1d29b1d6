//! A plot described without a backend: stacked panels of series, markers,
//! reference lines and notes ([`Figure`]), built by the plot kinds and drawn
//! by `layout` and `panel`.

use super::*;

/// How a series is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Style {
    Line,
    Dashed,
    Dots,
    Crosses,
}

/// One trace or scatter of a panel.
#[derive(Debug, Clone)]
pub struct Series<'a> {
    pub label: String,
    pub color: RGBColor,
    pub style: Style,
    pub x: Cow<'a, [f64]>,
    pub y: Cow<'a, [f64]>,
}

/// A labelled point (e.g. the predicted strike).
#[derive(Debug, Clone)]
pub struct Marker {
    pub x: f64,
    pub y: f64,
    pub label: String,
    pub color: RGBColor,
}

/// A labelled vertical line (e.g. the settling instant).
#[derive(Debug, Clone)]
pub struct VLine {
    pub x: f64,
    pub label: String,
    pub color: RGBColor,
}

/// A horizontal reference line; unlabelled ones stay out of the legend.
#[derive(Debug, Clone)]
pub struct HLine {
    pub y: f64,
    pub label: Option<String>,
    pub color: RGBColor,
}

/// One chart of a figure; panels are stacked top to bottom.
#[derive(Debug, Clone)]
pub struct Panel<'a> {
    pub x_label: String,
    pub y_label: String,
    pub series: Vec<Series<'a>>,
    pub markers: Vec<Marker>,
    pub vlines: Vec<VLine>,
    pub hlines: Vec<HLine>,
    /// Text-only legend lines (figures from the run's result).
    pub notes: Vec<String>,
    /// Relative height.
    pub weight: u32,
    /// Pad the x range (scatter plots); time axes are drawn edge to edge.
    pub pad_x: bool,
    /// The x axis counts things (strikes): only whole numbers are labelled.
    pub integer_x: bool,
}

impl<'a> Panel<'a> {
    pub fn new(x_label: &str, y_label: &str) -> Self {
        Panel {
            x_label: x_label.into(),
            y_label: y_label.into(),
            series: Vec::new(),
            markers: Vec::new(),
            vlines: Vec::new(),
            hlines: Vec::new(),
            notes: Vec::new(),
            weight: 1,
            pad_x: false,
            integer_x: false,
        }
    }
    pub fn weight(mut self, w: u32) -> Self {
        self.weight = w.max(1);
        self
    }
    pub fn series(
        mut self,
        label: &str,
        color: RGBColor,
        style: Style,
        x: impl Into<Cow<'a, [f64]>>,
        y: impl Into<Cow<'a, [f64]>>,
    ) -> Self {
        self.series.push(Series {
            label: label.into(),
            color,
            style,
            x: x.into(),
            y: y.into(),
        });
        self
    }
    pub fn line(self, label: &str, color: RGBColor, x: &'a [f64], y: &'a [f64]) -> Self {
        self.series(label, color, Style::Line, x, y)
    }
    pub fn dashed(self, label: &str, color: RGBColor, x: &'a [f64], y: &'a [f64]) -> Self {
        self.series(label, color, Style::Dashed, x, y)
    }
    pub fn note(mut self, text: impl Into<String>) -> Self {
        self.notes.push(text.into());
        self
    }
}

/// A whole plot: a title and stacked panels.
#[derive(Debug, Clone)]
pub struct Figure<'a> {
    pub title: String,
    pub panels: Vec<Panel<'a>>,
    /// Panels share one x range (time); only the bottom one names the x axis.
    pub shared_x: bool,
    /// Samples (rows) the figure was made from.
    pub points: usize,
}
