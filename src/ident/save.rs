//! Writing identified friction back into a profile file: atomically, keeping
//! its comments and layout (toml_edit), with a timestamped backup of the old
//! file beside it. The result is re-validated before anything is written.

use super::fit::FrictionFit;
use crate::profile::{EditError, ProfileEdit};
use crate::rig::AxisId;
use std::path::Path;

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

impl FrictionUpdate {
    /// The edit writing this update into `[<axis>.friction]` (keys the table
    /// lacks are added; values to 6 significant digits).
    pub fn edit(&self, axis: AxisId) -> ProfileEdit {
        let key = |k: &str| format!("{}.friction.{k}", axis.name());
        let mut e = ProfileEdit::new()
            .add_missing()
            .round_to(6)
            .set(key("coulomb_positive_nm"), self.coulomb_positive_nm)
            .set(
                key("viscous_positive_nm_s_per_rad"),
                self.viscous_positive_nm_s_per_rad,
            )
            .set(key("coulomb_negative_nm"), self.coulomb_negative_nm)
            .set(
                key("viscous_negative_nm_s_per_rad"),
                self.viscous_negative_nm_s_per_rad,
            );
        if let Some(b) = self.breakaway_voltage_v {
            e = e.set(key("breakaway_voltage_v"), b);
        }
        e
    }
}

/// Update the text of a profile; pure (no I/O), for tests and for `save`.
pub fn update_text(
    text: &str,
    path: &str,
    axis: AxisId,
    u: &FrictionUpdate,
) -> Result<String, EditError> {
    u.edit(axis).apply(text, Path::new(path))
}

/// Save into the profile loaded from `path` (none: the built-in copy)
/// through [`ProfileEdit::save`]: a backup, each value's old and new, the
/// values' comments saying where they came from (`note`), and the rig's own
/// profile instead of a shipped one.
pub fn save(
    path: Option<&Path>,
    axis: AxisId,
    u: &FrictionUpdate,
    note: &str,
) -> Result<crate::profile::Edited, EditError> {
    u.edit(axis).noting(note).save(path)
}
