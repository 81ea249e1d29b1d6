//! Writing identified friction back into a profile file: atomically, keeping
//! its comments and layout (toml_edit), with a timestamped backup of the old
//! file beside it. The result is re-validated before anything is written.

use super::fit::FrictionFit;
use crate::profile::{self, write_atomic};
use crate::rig::AxisId;
use std::path::{Path, PathBuf};
use thiserror::Error;

#[derive(Debug, Error)]
pub enum SaveError {
    #[error("{path}: {reason}")]
    Io { path: String, reason: String },
    #[error("{path}: not a valid profile after the update: {reason}")]
    Invalid { path: String, reason: String },
    #[error("{path}: no [{section}] table to update")]
    Missing { path: String, section: String },
}

/// Values to write into `[<axis>.friction]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrictionUpdate {
    pub coulomb_positive_nm: f64,
    pub viscous_positive_nm_s_per_rad: f64,
    pub coulomb_negative_nm: f64,
    pub viscous_negative_nm_s_per_rad: f64,
    pub breakaway_voltage_v: Option<f64>,
}

impl FrictionUpdate {
    pub fn from_fit(fit: &FrictionFit, breakaway_v: [Option<f64>; 2]) -> Self {
        let b = match breakaway_v {
            [Some(a), Some(b)] => Some(a.max(b)),
            [Some(a), None] | [None, Some(a)] => Some(a),
            [None, None] => None,
        };
        Self {
            coulomb_positive_nm: fit.positive.coulomb_nm,
            viscous_positive_nm_s_per_rad: fit.positive.viscous_nm_s_per_rad,
            coulomb_negative_nm: fit.negative.coulomb_nm,
            viscous_negative_nm_s_per_rad: fit.negative.viscous_nm_s_per_rad,
            breakaway_voltage_v: b,
        }
    }
}

fn round_sig(v: f64, digits: i32) -> f64 {
    if v == 0.0 || !v.is_finite() {
        return v;
    }
    let mag = v.abs().log10().floor() as i32;
    let f = 10f64.powi(digits - 1 - mag);
    (v * f).round() / f
}

/// Update the text of a profile; pure (no I/O), for tests and for `save`.
pub fn update_text(
    text: &str,
    path: &str,
    axis: AxisId,
    u: &FrictionUpdate,
) -> Result<String, SaveError> {
    let mut doc: toml_edit::DocumentMut =
        text.parse()
            .map_err(|e: toml_edit::TomlError| SaveError::Invalid {
                path: path.into(),
                reason: e.message().to_string(),
            })?;
    let section = format!("{}.friction", axis.name());
    let table = doc
        .get_mut(axis.name())
        .and_then(|t| t.get_mut("friction"))
        .and_then(|t| t.as_table_like_mut())
        .ok_or_else(|| SaveError::Missing {
            path: path.into(),
            section: section.clone(),
        })?;
    let mut set = |key: &str, v: f64| {
        if let Some(item) = table.get_mut(key) {
            let decor = item.as_value().map(|v| v.decor().clone());
            let mut nv = toml_edit::Value::from(round_sig(v, 6));
            if let Some(d) = decor {
                *nv.decor_mut() = d;
            }
            *item = toml_edit::Item::Value(nv);
        } else {
            table.insert(key, toml_edit::value(round_sig(v, 6)));
        }
    };
    set("coulomb_positive_nm", u.coulomb_positive_nm);
    set(
        "viscous_positive_nm_s_per_rad",
        u.viscous_positive_nm_s_per_rad,
    );
    set("coulomb_negative_nm", u.coulomb_negative_nm);
    set(
        "viscous_negative_nm_s_per_rad",
        u.viscous_negative_nm_s_per_rad,
    );
    if let Some(b) = u.breakaway_voltage_v {
        set("breakaway_voltage_v", b);
    }
    let out = doc.to_string();
    profile::parse(&out, path).map_err(|e| SaveError::Invalid {
        path: path.into(),
        reason: e.to_string(),
    })?;
    Ok(out)
}

/// Save into the profile at `path`: backup first, then an atomic replace.
/// Returns the backup's path.
pub fn save(path: &Path, axis: AxisId, u: &FrictionUpdate) -> Result<PathBuf, SaveError> {
    let shown = path.display().to_string();
    let io = |e: std::io::Error| SaveError::Io {
        path: shown.clone(),
        reason: e.to_string(),
    };
    let text = std::fs::read_to_string(path).map_err(io)?;
    let new_text = update_text(&text, &shown, axis, u)?;
    let stamp = time::OffsetDateTime::now_utc()
        .format(time::macros::format_description!(
            "[year][month][day]-[hour][minute][second]"
        ))
        .unwrap_or_else(|_| "backup".into());
    let backup = PathBuf::from(format!("{}.{stamp}.bak", path.display()));
    write_atomic(&backup, &text).map_err(io)?;
    write_atomic(path, &new_text).map_err(io)?;
    Ok(backup)
}
