//! Saving values the console tuned (gains, friction) back into the profile
//! file: the keys are changed in place with `toml_edit` so comments and layout
//! survive, the result is validated as a profile before anything is written,
//! and the file is replaced atomically.

use std::path::{Path, PathBuf};
use thiserror::Error;

#[derive(Debug, Error)]
pub enum SaveError {
    #[error("{}: cannot read: {cause}", path.display())]
    Read {
        path: PathBuf,
        cause: std::io::Error,
    },
    #[error("{}: not valid TOML: {message}", path.display())]
    Syntax { path: PathBuf, message: String },
    #[error("{}: no key {key} to update (only existing keys are written)", path.display())]
    NoKey { path: PathBuf, key: String },
    #[error("{key}: {value} is not a finite number")]
    NotFinite { key: String, value: f64 },
    #[error("the saved profile would not load: {0}")]
    Invalid(#[from] crate::profile::ProfileError),
    #[error("{}: cannot write: {cause}", path.display())]
    Write {
        path: PathBuf,
        cause: std::io::Error,
    },
}

/// Replace `dotted.key = value` for each pair in the TOML text, keeping each
/// value's comment and spacing. Every key must exist already.
pub fn set_values(text: &str, path: &Path, values: &[(String, f64)]) -> Result<String, SaveError> {
    let mut doc: toml_edit::DocumentMut =
        text.parse()
            .map_err(|e: toml_edit::TomlError| SaveError::Syntax {
                path: path.to_path_buf(),
                message: e.message().trim().to_string(),
            })?;
    for (key, value) in values {
        if !value.is_finite() {
            return Err(SaveError::NotFinite {
                key: key.clone(),
                value: *value,
            });
        }
        let no_key = || SaveError::NoKey {
            path: path.to_path_buf(),
            key: key.clone(),
        };
        let parts: Vec<&str> = key.split('.').collect();
        let (leaf, tables) = parts.split_last().ok_or_else(no_key)?;
        let mut item: &mut toml_edit::Item = doc.as_item_mut();
        for t in tables {
            item = item
                .as_table_like_mut()
                .and_then(|tl| tl.get_mut(t))
                .ok_or_else(no_key)?;
        }
        let slot = item
            .as_table_like_mut()
            .and_then(|tl| tl.get_mut(leaf))
            .ok_or_else(no_key)?;
        let old = slot.as_value().ok_or_else(no_key)?;
        let decor = old.decor().clone();
        let mut new = toml_edit::Value::from(*value);
        *new.decor_mut() = decor;
        *slot = toml_edit::Item::Value(new);
    }
    Ok(doc.to_string())
}

/// Update the profile file at `path` with `values`, validated and atomically.
pub fn write_values(path: &Path, values: &[(String, f64)]) -> Result<(), SaveError> {
    let text = std::fs::read_to_string(path).map_err(|cause| SaveError::Read {
        path: path.to_path_buf(),
        cause,
    })?;
    let new_text = set_values(&text, path, values)?;
    crate::profile::parse(&new_text, &path.display().to_string())?;
    crate::profile::write_atomic(path, &new_text).map_err(|cause| SaveError::Write {
        path: path.to_path_buf(),
        cause,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keeps_comments_and_changes_only_the_value() {
        let text = "[control.pid_pan]\nkp_nm_per_rad = 2.0                # [report] kp1\nki = 1\n";
        let out = set_values(
            text,
            Path::new("p.toml"),
            &[("control.pid_pan.kp_nm_per_rad".into(), 2.5)],
        )
        .unwrap();
        assert_eq!(
            out,
            "[control.pid_pan]\nkp_nm_per_rad = 2.5                # [report] kp1\nki = 1\n"
        );
    }

    #[test]
    fn unknown_key_and_nan_are_refused() {
        let text = "[a]\nb = 1.0\n";
        let e = set_values(text, Path::new("p.toml"), &[("a.c".into(), 1.0)]).unwrap_err();
        assert!(e.to_string().contains("no key a.c"), "{e}");
        let e = set_values(text, Path::new("p.toml"), &[("a.b".into(), f64::NAN)]).unwrap_err();
        assert!(matches!(e, SaveError::NotFinite { .. }));
    }

    #[test]
    fn write_validates_before_touching_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p.toml");
        std::fs::write(&path, crate::profile::EMBEDDED_DEFAULT).unwrap();
        // A negative Coulomb term is not a valid profile: nothing is written.
        let e =
            write_values(&path, &[("pan.friction.coulomb_positive_nm".into(), -1.0)]).unwrap_err();
        assert!(matches!(e, SaveError::Invalid(_)), "{e}");
        assert_eq!(
            std::fs::read_to_string(&path).unwrap(),
            crate::profile::EMBEDDED_DEFAULT
        );
        write_values(&path, &[("control.pid_tilt.kp_nm_per_rad".into(), 12.0)]).unwrap();
        let p = crate::profile::load(path.to_str().unwrap(), &[]).unwrap();
        assert_eq!(p.profile.control.pid_tilt.kp_nm_per_rad, 12.0);
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(
            text.contains("kp_nm_per_rad = 12.0               # [report] kp2"),
            "{text}"
        );
    }
}
