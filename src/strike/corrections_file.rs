//! The learned corrections kept between strikes: the [`Feedback`] as JSON in
//! a file (`<logs>/strike-corrections.json` unless told otherwise), which the
//! CLI's `strike` and the console's Strike pane both start from and rewrite
//! atomically (a temporary file in the same folder, renamed over it) after
//! each strike they learn from.

use super::run::Feedback;
use crate::profile::Profile;
use std::path::{Path, PathBuf};

/// The file's name in the logs folder.
pub const CORRECTIONS_FILE: &str = "strike-corrections.json";

/// `<logs dir>/strike-corrections.json` (the logs dir: `./logs` or
/// `$BALLSTRIKER_LOGS`).
pub fn default_corrections_path() -> PathBuf {
    crate::export::runlog::default_logs_dir().join(CORRECTIONS_FILE)
}

/// Why a corrections file cannot be read or written. Each names the file.
#[derive(Debug, thiserror::Error)]
pub enum CorrectionsFileError {
    #[error("{}: cannot read: {cause}", path.display())]
    Read {
        path: PathBuf,
        cause: std::io::Error,
    },
    #[error("{}: not a corrections file: {message}", path.display())]
    NotCorrections { path: PathBuf, message: String },
    #[error("{}: corrections.{key} is not a finite number", path.display())]
    NotFinite { path: PathBuf, key: &'static str },
    #[error("{}: cannot create: {cause}", path.display())]
    CreateDir {
        path: PathBuf,
        cause: std::io::Error,
    },
    #[error("{}: cannot write: {cause}", path.display())]
    Write {
        path: PathBuf,
        cause: std::io::Error,
    },
}

/// The largest corrections file read (a few hundred bytes is usual).
pub const MAX_CORRECTIONS_FILE_BYTES: u64 = 1 << 20;

/// The corrections in `path` for profile `p` (its feedback gain and strike
/// angle, whatever the file says); no file yet: none learned.
pub fn load_feedback(path: &Path, p: &Profile) -> Result<Feedback, CorrectionsFileError> {
    let read_err = |cause| CorrectionsFileError::Read {
        path: path.to_path_buf(),
        cause,
    };
    let text = match std::fs::metadata(path) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Feedback::for_profile(p)),
        Err(e) => return Err(read_err(e)),
        Ok(m) if m.len() > MAX_CORRECTIONS_FILE_BYTES => {
            return Err(CorrectionsFileError::NotCorrections {
                path: path.to_path_buf(),
                message: format!(
                    "{} bytes, more than a corrections file holds (at most {MAX_CORRECTIONS_FILE_BYTES})",
                    m.len()
                ),
            })
        }
        Ok(_) => std::fs::read_to_string(path).map_err(read_err)?,
    };
    let mut fb: Feedback =
        serde_json::from_str(&text).map_err(|e| CorrectionsFileError::NotCorrections {
            path: path.to_path_buf(),
            message: crate::inputs::clip_to(&e.to_string(), 200),
        })?;
    let c = fb.corrections;
    for (key, v) in [
        ("range_m", c.range_m),
        ("strike_angle_rad", c.strike_angle_rad),
        ("timing_s", c.timing_s),
        ("beyond_speed_mps", c.beyond_speed_mps),
    ] {
        if !v.is_finite() {
            return Err(CorrectionsFileError::NotFinite {
                path: path.to_path_buf(),
                key,
            });
        }
    }
    fb.gain = p.strike.feedback_gain;
    fb.strike_angle_rad = p.strike.pan_strike_angle_rad;
    Ok(fb)
}

/// Write `fb` to `path` atomically (its folder created if need be): a
/// reader sees the old file or the new one, never part of either.
pub fn save_feedback(path: &Path, fb: &Feedback) -> Result<(), CorrectionsFileError> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|cause| CorrectionsFileError::CreateDir {
            path: dir.to_path_buf(),
            cause,
        })?;
    }
    let write_err = |cause| CorrectionsFileError::Write {
        path: path.to_path_buf(),
        cause,
    };
    let text = serde_json::to_string_pretty(fb).map_err(|e| write_err(e.into()))?;
    crate::profile::write_atomic(path, &text).map_err(write_err)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn profile() -> Profile {
        crate::profile::parse(crate::profile::EMBEDDED_DEFAULT, "<embedded>")
            .unwrap()
            .profile
    }

    #[test]
    fn saved_corrections_load_back_and_a_missing_file_is_none_learned() {
        let dir = tempfile::tempdir().unwrap();
        let p = profile();
        let path = dir.path().join("sub").join(CORRECTIONS_FILE);
        assert_eq!(load_feedback(&path, &p).unwrap(), Feedback::for_profile(&p));
        let mut fb = Feedback::for_profile(&p);
        fb.corrections.range_m = 0.031;
        fb.corrections.timing_s = -0.002;
        fb.strikes_learned = 4;
        save_feedback(&path, &fb).unwrap();
        assert_eq!(load_feedback(&path, &p).unwrap(), fb);
        // Only the file: no temporary left beside it.
        let names: Vec<_> = std::fs::read_dir(path.parent().unwrap())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, [CORRECTIONS_FILE]);
    }

    #[test]
    fn a_bad_file_is_an_error_naming_it() {
        let dir = tempfile::tempdir().unwrap();
        let p = profile();
        let path = dir.path().join(CORRECTIONS_FILE);
        for (text, says) in [
            ("{not json", "not a corrections file"),
            ("[1, 2]", "not a corrections file"),
            (
                r#"{"corrections": {"range_m": 1e999, "strike_angle_rad": 0, "timing_s": 0}, "gain": 0.3, "strikes_learned": 1}"#,
                "not a corrections file",
            ),
        ] {
            std::fs::write(&path, text).unwrap();
            let e = load_feedback(&path, &p).unwrap_err().to_string();
            assert!(e.starts_with(&path.display().to_string()), "{e}");
            assert!(e.contains(says), "{text}: {e}");
        }
        // A folder where the file should be: unreadable, said so.
        let folder = dir.path().join("folder.json");
        std::fs::create_dir(&folder).unwrap();
        let e = load_feedback(&folder, &p).unwrap_err();
        assert!(matches!(e, CorrectionsFileError::Read { .. }), "{e}");
    }
}
