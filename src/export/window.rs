//! A time window of a run and its statistics: the rows with `from_s ≤ t_s ≤
//! to_s`, and per series the mean, σ, RMS, min, max and peak-to-peak, for
//! the tracking error (reference − measured) too. `logs stats`, `export
//! --from-s/--to-s` and the console's window statistics are this code.

use super::{ExportError, RunData};
use serde::Serialize;
use std::io::Write;
use std::path::Path;

/// The time column every windowed run has.
pub const TIME_COLUMN: &str = "t_s";

/// A window in run time; either end open.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct Window {
    pub from_s: Option<f64>,
    pub to_s: Option<f64>,
}

impl Window {
    pub fn new(from_s: Option<f64>, to_s: Option<f64>) -> Result<Self, ExportError> {
        for (name, v) in [("--from-s", from_s), ("--to-s", to_s)] {
            if let Some(v) = v {
                if !v.is_finite() {
                    return Err(ExportError::BadWindow {
                        reason: format!("{name} {v} is not finite"),
                    });
                }
            }
        }
        if let (Some(a), Some(b)) = (from_s, to_s) {
            if a > b {
                return Err(ExportError::BadWindow {
                    reason: format!("--from-s {a} is after --to-s {b}"),
                });
            }
        }
        Ok(Self { from_s, to_s })
    }

    pub fn contains(&self, t_s: f64) -> bool {
        self.from_s.is_none_or(|a| t_s >= a) && self.to_s.is_none_or(|b| t_s <= b)
    }
}

/// One series' statistics over a window. σ is the population standard
/// deviation (over n, not n − 1); only finite values count.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SeriesStats {
    pub name: String,
    pub n: usize,
    pub mean: f64,
    pub std: f64,
    pub rms: f64,
    pub min: f64,
    pub max: f64,
    pub peak_to_peak: f64,
}

/// The statistics of `values` (NaN for each figure when none is finite).
pub fn series_stats(name: &str, values: impl IntoIterator<Item = f64>) -> SeriesStats {
    let v: Vec<f64> = values.into_iter().filter(|x| x.is_finite()).collect();
    let n = v.len();
    if n == 0 {
        return SeriesStats {
            name: name.into(),
            n,
            mean: f64::NAN,
            std: f64::NAN,
            rms: f64::NAN,
            min: f64::NAN,
            max: f64::NAN,
            peak_to_peak: f64::NAN,
        };
    }
    let mean = v.iter().sum::<f64>() / n as f64;
    let var = v.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / n as f64;
    let rms = (v.iter().map(|x| x * x).sum::<f64>() / n as f64).sqrt();
    let min = v.iter().copied().fold(f64::INFINITY, f64::min);
    let max = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    SeriesStats {
        name: name.into(),
        n,
        mean,
        std: var.sqrt(),
        rms,
        min,
        max,
        peak_to_peak: max - min,
    }
}

/// The tracking errors a run's columns give: `X_tracking_error_rad` =
/// `X_ref_rad − X_rad` for each axis of a telemetry or console log, and
/// `tracking_error_rad` = `ref_rad − pos_rad` for a step or track run.
pub fn tracking_errors<'a>(columns: &[(&'a str, &'a [f64])]) -> Vec<(String, Vec<f64>)> {
    let get = |n: &str| columns.iter().find(|(c, _)| *c == n).map(|(_, v)| *v);
    let mut out = Vec::new();
    for axis in ["pan", "tilt"] {
        if let (Some(r), Some(y)) = (get(&format!("{axis}_ref_rad")), get(&format!("{axis}_rad"))) {
            out.push((
                format!("{axis}_tracking_error_rad"),
                r.iter().zip(y).map(|(r, y)| r - y).collect(),
            ));
        }
    }
    if let (Some(r), Some(y)) = (get("ref_rad"), get("pos_rad")) {
        out.push((
            "tracking_error_rad".into(),
            r.iter().zip(y).map(|(r, y)| r - y).collect(),
        ));
    }
    out
}

/// The statistics of every series of `columns` but the time, then of the
/// tracking errors.
pub fn columns_stats(columns: &[(&str, &[f64])]) -> Vec<SeriesStats> {
    let mut out: Vec<SeriesStats> = columns
        .iter()
        .filter(|(n, _)| *n != TIME_COLUMN)
        .map(|(n, v)| series_stats(n, v.iter().copied()))
        .collect();
    out.extend(
        tracking_errors(columns)
            .into_iter()
            .map(|(n, v)| series_stats(&n, v)),
    );
    out
}

/// The run's rows within `w`, every column kept: a run of the same manifest
/// holding only those rows. The run needs a `t_s` column; an empty window is
/// an error saying the run's time span.
pub fn slice(data: &RunData, w: &Window) -> Result<RunData, ExportError> {
    let t = data
        .column(TIME_COLUMN)
        .ok_or_else(|| ExportError::MissingColumn {
            kind: "window".into(),
            column: TIME_COLUMN.into(),
            available: data.columns.join(", "),
        })?;
    let keep: Vec<usize> = (0..t.len()).filter(|&k| w.contains(t[k])).collect();
    if keep.is_empty() {
        let span = match (t.first(), t.last()) {
            (Some(a), Some(b)) => format!("its t_s runs from {a} to {b} s"),
            _ => "it has no rows".into(),
        };
        return Err(ExportError::BadWindow {
            reason: format!(
                "{}: no row in the window [{}, {}] s ({span})",
                data.dir.display(),
                w.from_s.map_or("start".into(), |v| v.to_string()),
                w.to_s.map_or("end".into(), |v| v.to_string()),
            ),
        });
    }
    let values = data
        .values
        .iter()
        .map(|col| keep.iter().map(|&k| col[k]).collect())
        .collect();
    Ok(RunData {
        values,
        ..data.clone()
    })
}

/// Write `columns` as a new CSV (an existing file is refused), each value
/// in Rust's shortest round-trip form, so reading it back gives the same
/// numbers.
pub fn write_csv(path: &Path, names: &[String], values: &[Vec<f64>]) -> Result<(), ExportError> {
    let refs: Vec<&str> = names.iter().map(|s| s.as_str()).collect();
    let file = super::create_csv(path, &refs)?;
    let mut w = std::io::BufWriter::new(file);
    let rows = values.first().map_or(0, |c| c.len());
    let mut line = String::new();
    for k in 0..rows {
        line.clear();
        for (i, col) in values.iter().enumerate() {
            if i > 0 {
                line.push(',');
            }
            line.push_str(&col[k].to_string());
        }
        line.push('\n');
        w.write_all(line.as_bytes())
            .map_err(|e| ExportError::io(path, e))?;
    }
    w.flush().map_err(|e| ExportError::io(path, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn statistics_of_a_known_series() {
        let s = series_stats("x", [1.0, 2.0, 3.0, 4.0, f64::NAN]);
        assert_eq!(s.n, 4);
        assert_eq!(s.mean, 2.5);
        assert!((s.std - 1.25f64.sqrt()).abs() < 1e-15);
        assert!((s.rms - 7.5f64.sqrt()).abs() < 1e-15);
        assert_eq!((s.min, s.max, s.peak_to_peak), (1.0, 4.0, 3.0));
        assert!(series_stats("e", []).mean.is_nan());
    }

    #[test]
    fn windows_are_checked() {
        assert!(Window::new(Some(2.0), Some(1.0)).is_err());
        assert!(Window::new(Some(f64::NAN), None).is_err());
        let w = Window::new(Some(1.0), Some(2.0)).unwrap();
        assert!(w.contains(1.0) && w.contains(2.0) && !w.contains(2.0001));
        assert!(Window::default().contains(-1e9));
    }

    #[test]
    fn tracking_error_is_reference_minus_measured() {
        let r = [1.0, 1.0];
        let y = [0.5, 1.5];
        let e = tracking_errors(&[("pan_ref_rad", &r), ("pan_rad", &y)]);
        assert_eq!(
            e,
            vec![("pan_tracking_error_rad".to_string(), vec![0.5, -0.5])]
        );
    }
}
