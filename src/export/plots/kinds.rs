//! The plot kinds: each is one entry in [`KINDS`] naming the columns it needs
//! and its builder; [`build_figure`] checks the columns and builds the figure.
//! Shared helpers for the builders (result numbers, RMS, max |x|) live here.

use super::*;

/// The columns handed to a plot kind, looked up by name.
pub struct Columns<'a> {
    kind: &'static str,
    cols: Vec<(&'a str, &'a [f64])>,
}

impl<'a> Columns<'a> {
    /// An optional column.
    pub fn get(&self, name: &str) -> Option<&'a [f64]> {
        self.cols.iter().find(|(n, _)| *n == name).map(|(_, v)| *v)
    }
    /// A required column (checked before the kind's builder runs, so this
    /// only fails if a kind forgets to declare one).
    pub fn req(&self, name: &str) -> Result<&'a [f64], ExportError> {
        self.get(name).ok_or_else(|| ExportError::MissingColumn {
            kind: self.kind.into(),
            column: name.into(),
            available: self.available(),
        })
    }
    fn available(&self) -> String {
        if self.cols.is_empty() {
            "no columns".into()
        } else {
            self.cols
                .iter()
                .map(|(n, _)| *n)
                .collect::<Vec<_>>()
                .join(", ")
        }
    }
}

/// Builds a kind's figure from its columns and the run's result.
pub type BuildFn = for<'a> fn(&Columns<'a>, &Value) -> Result<Figure<'a>, ExportError>;

/// One plot kind. Adding a kind is one entry in [`KINDS`] plus its builder.
pub struct PlotKind {
    pub name: &'static str,
    /// Other names accepted on the command line.
    pub aliases: &'static [&'static str],
    pub required: &'static [&'static str],
    pub optional: &'static [&'static str],
    /// The run kinds (as given to `RunLog::create`) this is the default plot of.
    pub default_for: &'static [&'static str],
    pub build: BuildFn,
}

/// The plot kinds.
pub static KINDS: &[PlotKind] = &[
    PlotKind {
        name: "encoders",
        aliases: &[],
        required: &[
            "t_s",
            "pan_rad",
            "tilt_rad",
            "pan_vel_rad_s",
            "tilt_vel_rad_s",
        ],
        optional: &[
            "pan_ref_rad",
            "tilt_ref_rad",
            "pan_torque_nm",
            "tilt_torque_nm",
        ],
        default_for: &["console"],
        build: build_encoders,
    },
    PlotKind {
        name: "telemetry",
        aliases: &["raw"],
        required: &[
            "t_s",
            "pan_rad",
            "tilt_rad",
            "pan_vel_rad_s",
            "tilt_vel_rad_s",
        ],
        optional: &[
            "pan_ref_rad",
            "tilt_ref_rad",
            "pan_torque_nm",
            "tilt_torque_nm",
        ],
        default_for: &[],
        build: build_telemetry,
    },
    PlotKind {
        name: "step",
        aliases: &[],
        required: &["t_s", "ref_rad", "pos_rad", "vel_est_rad_s", "torque_nm"],
        optional: &[],
        default_for: &["step"],
        build: build_step,
    },
    PlotKind {
        name: "track",
        aliases: &[],
        required: &["t_s", "ref_rad", "pos_rad"],
        optional: &["torque_nm"],
        default_for: &["track"],
        build: build_track,
    },
    PlotKind {
        name: "validation",
        aliases: &["validate"],
        required: &[
            "t_s",
            "rig_pos_rad",
            "model_pos_rad",
            "rig_vel_rad_s",
            "model_vel_rad_s",
        ],
        optional: &[],
        default_for: &["validation"],
        build: build_validation,
    },
    PlotKind {
        name: "friction",
        aliases: &[],
        required: &["torque_nm", "velocity_rad_s"],
        optional: &["voltage_v", "flagged"],
        default_for: &["sweep", "friction"],
        build: build_friction,
    },
    PlotKind {
        name: "strikes",
        aliases: &["strike"],
        required: &["strike", "error_m"],
        optional: &[
            "lateral_error_m",
            "correction_range_m",
            "target_m",
            "landing_m",
            "met_square",
        ],
        default_for: &["strike"],
        build: crate::export::strike_plot::build_strikes,
    },
    PlotKind {
        name: "ball-track",
        aliases: &["track-ball"],
        required: &["t_s", "y_m"],
        optional: &["fit_y_m"],
        default_for: &["vision"],
        build: build_ball_track,
    },
];

/// The names of the plot kinds.
pub fn plot_kinds() -> &'static [&'static str] {
    static NAMES: OnceLock<Vec<&'static str>> = OnceLock::new();
    NAMES.get_or_init(|| KINDS.iter().map(|k| k.name).collect())
}

/// A plot kind by name or alias.
pub fn find_kind(name: &str) -> Result<&'static PlotKind, ExportError> {
    KINDS
        .iter()
        .find(|k| k.name == name || k.aliases.contains(&name))
        .ok_or_else(|| ExportError::UnknownPlotKind {
            kind: name.into(),
            known: plot_kinds().join(", "),
        })
}

/// The plot normally drawn for a run kind, if there is one.
pub fn default_plot_for(run_kind: &str) -> Option<&'static str> {
    KINDS
        .iter()
        .find(|k| k.default_for.contains(&run_kind) || k.name == run_kind)
        .map(|k| k.name)
}

/// Check the columns a kind needs and build its figure.
pub fn build_figure<'a>(
    kind: &str,
    columns: &[(&'a str, &'a [f64])],
    result: &Value,
) -> Result<Figure<'a>, ExportError> {
    let k = find_kind(kind)?;
    let cols = Columns {
        kind: k.name,
        cols: columns.to_vec(),
    };
    let mut rows: Option<(&str, usize)> = None;
    for name in k.required {
        cols.req(name)?;
    }
    for name in k.required.iter().chain(k.optional) {
        if let Some(v) = cols.get(name) {
            match rows {
                None => rows = Some((name, v.len())),
                Some((_, n)) if n != v.len() => {
                    return Err(ExportError::ColumnLength {
                        column: (*name).into(),
                        len: v.len(),
                        expected: n,
                    })
                }
                _ => {}
            }
        }
    }
    let rows = rows.map(|(_, n)| n).unwrap_or(0);
    if rows == 0 {
        return Err(ExportError::NoData {
            kind: k.name.into(),
        });
    }
    // A value near the f64 limit makes an axis range overflow (±9e307 spans
    // inf): refuse it, naming the column and row, rather than draw nonsense.
    for name in k.required.iter().chain(k.optional) {
        if let Some(v) = cols.get(name) {
            check_plottable(name, v)?;
        }
    }
    let mut fig = (k.build)(&cols, result)?;
    fig.points = rows;
    for panel in &fig.panels {
        for s in &panel.series {
            check_plottable(&s.label, &s.x)?;
            check_plottable(&s.label, &s.y)?;
        }
    }
    let any_finite = fig.panels.iter().flat_map(|p| &p.series).any(|s| {
        s.x.iter()
            .zip(s.y.iter())
            .any(|(x, y)| x.is_finite() && y.is_finite())
    });
    if !any_finite {
        return Err(ExportError::NoData {
            kind: k.name.into(),
        });
    }
    Ok(fig)
}

/// The largest magnitude drawn: axis spans and tick steps stay finite.
pub const MAX_PLOT_VALUE: f64 = 1e100;

pub(super) fn check_plottable(column: &str, values: &[f64]) -> Result<(), ExportError> {
    match values
        .iter()
        .position(|v| v.is_finite() && v.abs() > MAX_PLOT_VALUE)
    {
        Some(i) => Err(ExportError::OutOfRange {
            column: crate::inputs::clip(column),
            row: i + 1,
            value: values[i],
        }),
        None => Ok(()),
    }
}

pub(super) fn num(result: &Value, key: &str) -> Option<f64> {
    result
        .get(key)
        .and_then(Value::as_f64)
        .filter(|v| v.is_finite())
}

pub(super) fn rms(values: impl Iterator<Item = f64>) -> Option<f64> {
    let (mut sum, mut n) = (0.0, 0usize);
    for v in values.filter(|v| v.is_finite()) {
        sum += v * v;
        n += 1;
    }
    (n > 0).then(|| (sum / n as f64).sqrt())
}

pub(super) fn max_abs(values: impl Iterator<Item = f64>) -> Option<f64> {
    values
        .filter(|v| v.is_finite())
        .map(f64::abs)
        .fold(None, |m, v| Some(m.map_or(v, |m: f64| m.max(v))))
}

pub(super) const TIME: &str = "time t (s)";
