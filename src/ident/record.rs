//! How a friction sweep is recorded: the run log's columns and rows, and the
//! fit's part of the run result that the `friction` plot reads. The CLI's
//! `ident friction` and the console's Friction pane both record through
//! these, so their logs and plots agree for the same points.

use super::fit::{Flag, FrictionFit};
use super::sweep::SweepPoint;
use serde_json::{json, Value};

/// The run log's columns of a sweep, in row order.
pub const SWEEP_COLUMNS: [&str; 9] = [
    "voltage_v",
    "torque_nm",
    "velocity_rad_s",
    "flagged",
    "steady",
    "t_s",
    "window_s",
    "inertial_nm",
    "gravity_nm",
];

/// At or below the break-away voltage measured for its direction: stiction,
/// a point the fit flags.
pub fn stiction_region(voltage_v: f64, breakaway_v: [Option<f64>; 2]) -> bool {
    let b = if voltage_v >= 0.0 {
        breakaway_v[0]
    } else {
        breakaway_v[1]
    };
    b.is_some_and(|b| voltage_v.abs() <= b)
}

/// A point's row, as it is recorded (before any fit): `flagged` is 1 in the
/// stiction region (outliers are only known after the fit: see
/// [`fitted_mask`]); `steady` is 0 when the velocity had not settled.
pub fn sweep_row(p: &SweepPoint, breakaway_v: [Option<f64>; 2]) -> [f64; 9] {
    [
        p.point.voltage_v,
        p.point.torque_nm,
        p.point.velocity_rad_s,
        f64::from(u8::from(stiction_region(p.point.voltage_v, breakaway_v))),
        f64::from(u8::from(!p.flags.contains(&Flag::NotSteady))),
        p.t_s,
        p.window_s,
        p.inertial_nm,
        p.gravity_nm,
    ]
}

/// Whether the fit used each of the sweep's points, in the sweep's order
/// (the fit splits them by direction the same way, keeping their order).
/// `None` if the fit was not made from these points.
pub fn fitted_mask(points: &[SweepPoint], fit: &FrictionFit) -> Option<Vec<bool>> {
    let (mut pos, mut neg) = (fit.positive.points.iter(), fit.negative.points.iter());
    let mask = points
        .iter()
        .map(|p| {
            let q = &p.point;
            let positive = if q.velocity_rad_s != 0.0 {
                q.velocity_rad_s > 0.0
            } else {
                q.voltage_v > 0.0
            };
            let fp = if positive { pos.next() } else { neg.next() }?;
            (fp.point.voltage_v == q.voltage_v).then_some(fp.used)
        })
        .collect::<Option<Vec<bool>>>()?;
    (pos.next().is_none() && neg.next().is_none()).then_some(mask)
}

/// The run result's `fitted` entry: 1 for each point the fit used, 0 for each
/// it left out, in row order. The `friction` plot draws the points left out
/// apart from the others.
pub fn fitted_json(mask: &[bool]) -> Value {
    json!(mask.iter().map(|&u| u8::from(u)).collect::<Vec<_>>())
}

impl SweepPoint {
    /// A steady point with nothing else known about it (tests, benches,
    /// points read back from a recording).
    pub fn measured(voltage_v: f64, velocity_rad_s: f64, torque_nm: f64) -> Self {
        SweepPoint {
            point: super::fit::FrictionPoint {
                voltage_v,
                torque_nm,
                velocity_rad_s,
            },
            flags: Vec::new(),
            window_s: 0.0,
            turns: 0.0,
            inertial_nm: 0.0,
            gravity_nm: 0.0,
            other_loss_nm: 0.0,
            energy_terms_nm: [0.0; 8],
            t_s: 0.0,
        }
    }
}

/// The largest |voltage| (V) read from a recorded CSV.
pub const CSV_MAX_VOLTAGE_V: f64 = 1000.0;
/// The largest |velocity| (rad/s) read from a recorded CSV.
pub const CSV_MAX_VELOCITY_RAD_S: f64 = 1e5;

/// Why a recorded sweep CSV cannot be read. Each names the file and, past
/// the header, the line.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error(transparent)]
    Path(#[from] crate::inputs::PathError),
    #[error("{path}:1: {message}")]
    Header { path: String, message: String },
    #[error("{path}:{line}: {message}")]
    Row {
        path: String,
        line: u64,
        message: String,
    },
}

/// Read (voltage, velocity, torque) points from a CSV with a header: a
/// sweep's own `data.csv` (columns [`SWEEP_COLUMNS`]) or any CSV with
/// `voltage_v` and `velocity_rad_s` columns. Without a `torque_nm` column the
/// torque is `torque_per_volt`·V. The optional `flagged` column is 0 or 1 in
/// any number form (`1`, `1.0`: the run log writes `1.0`); a flagged point is
/// [`Flag::Recorded`]. Errors name the line and echo the offending field at a
/// readable length.
pub fn read_sweep_csv(
    path: &std::path::Path,
    torque_per_volt: f64,
) -> Result<Vec<(super::fit::FrictionPoint, Vec<Flag>)>, RecordError> {
    use crate::inputs::{clip, clip_to};
    let shown = path.display().to_string();
    crate::inputs::check_input(path)?;
    let file = std::fs::File::open(path).map_err(|e| crate::inputs::PathError::Io {
        path: shown.clone(),
        reason: e.to_string(),
    })?;
    let mut rdr = csv::ReaderBuilder::new()
        .has_headers(true)
        .trim(csv::Trim::All)
        .from_reader(std::io::BufReader::new(file));
    let headers = rdr
        .headers()
        .map_err(|e| RecordError::Header {
            path: shown.clone(),
            message: format!("cannot read the header: {}", clip_to(&e.to_string(), 200)),
        })?
        .clone();
    let col = |name: &str| headers.iter().position(|h| h == name);
    let (Some(vi), Some(wi)) = (col("voltage_v"), col("velocity_rad_s")) else {
        return Err(RecordError::Header {
            path: shown,
            message: format!(
                "the header must have columns voltage_v and velocity_rad_s (found: {})",
                clip_to(&headers.iter().collect::<Vec<_>>().join(", "), 200)
            ),
        });
    };
    let ti = col("torque_nm");
    let fi = col("flagged");
    let mut out = Vec::new();
    let mut rec = csv::StringRecord::new();
    loop {
        match rdr.read_record(&mut rec) {
            Ok(true) => {}
            Ok(false) => break,
            Err(e) => {
                return Err(RecordError::Row {
                    path: shown,
                    line: e.position().map(|p| p.line()).unwrap_or(0),
                    message: clip_to(&e.to_string(), 200),
                })
            }
        }
        let line = rec.position().map(|p| p.line()).unwrap_or(0);
        let row_err = |message: String| RecordError::Row {
            path: shown.clone(),
            line,
            message,
        };
        let get = |i: usize, name: &str, max: f64, unit: &str| -> Result<f64, RecordError> {
            let cell = rec.get(i).unwrap_or("");
            let v = cell
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| row_err(format!("{name} '{}' is not a number", clip(cell))))?;
            if v.abs() > max {
                return Err(row_err(format!(
                    "{name} {} is out of range (at most ±{max} {unit})",
                    clip(cell)
                )));
            }
            Ok(v)
        };
        let v = get(vi, "voltage_v", CSV_MAX_VOLTAGE_V, "V")?;
        let w = get(wi, "velocity_rad_s", CSV_MAX_VELOCITY_RAD_S, "rad/s")?;
        // A sweep's own CSV records the torque friction balanced (its model
        // compensation included): fit that, not k·V.
        let torque_nm = match ti {
            Some(i) => get(i, "torque_nm", CSV_MAX_VOLTAGE_V, "N.m")?,
            None => v * torque_per_volt,
        };
        let mut flags = Vec::new();
        if let Some(fi) = fi {
            let cell = rec.get(fi).unwrap_or("");
            match cell.parse::<f64>() {
                _ if cell.is_empty() => {}
                Ok(0.0) => {}
                Ok(1.0) => flags.push(Flag::Recorded),
                _ => return Err(row_err(format!("flagged '{}' must be 0 or 1", clip(cell)))),
            }
        }
        out.push((
            super::fit::FrictionPoint {
                voltage_v: v,
                torque_nm,
                velocity_rad_s: w,
            },
            flags,
        ));
    }
    Ok(out)
}
