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
    #[error(transparent)]
    Input(crate::inputs::PathError),
    #[error("{}: is a symbolic link to nothing; give the file it points to", path.display())]
    DanglingLink { path: PathBuf },
    #[error("{}: no such folder for the corrections file {}", dir.display(), path.display())]
    NoFolder { path: PathBuf, dir: PathBuf },
    #[error("{}: {key} is not a finite number (a σ also not negative)", path.display())]
    NotFinite { path: PathBuf, key: &'static str },
    #[error(
        "{}: corrections.{key} = {} {unit} is beyond what strikes learn (at most ±{max} {unit}); the file is not used",
        path.display(),
        crate::inputs::Num(*value)
    )]
    OutOfRange {
        path: PathBuf,
        key: &'static str,
        value: f64,
        max: f64,
        unit: &'static str,
    },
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
/// angle, whatever the file says); no file yet (nothing at the path, not
/// even a link): none learned. The file must be a regular file of at most
/// [`MAX_CORRECTIONS_FILE_BYTES`] holding corrections within what strikes
/// learn ([`super::run::CORRECTION_BOUNDS`]).
pub fn load_feedback(path: &Path, p: &Profile) -> Result<Feedback, CorrectionsFileError> {
    match std::fs::symlink_metadata(path) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Feedback::for_profile(p)),
        Err(cause) => {
            return Err(CorrectionsFileError::Read {
                path: path.to_path_buf(),
                cause,
            })
        }
        Ok(_) => {}
    }
    let text = crate::inputs::read_config_file(path, MAX_CORRECTIONS_FILE_BYTES).map_err(|e| {
        match e {
            // The path is there (a link) but what it points to is not.
            crate::inputs::PathError::NotFound { .. } => CorrectionsFileError::DanglingLink {
                path: path.to_path_buf(),
            },
            other => CorrectionsFileError::Input(other),
        }
    })?;
    let mut fb: Feedback =
        serde_json::from_str(&text).map_err(|e| CorrectionsFileError::NotCorrections {
            path: path.to_path_buf(),
            message: crate::inputs::clip_to(&e.to_string(), 200),
        })?;
    let c = fb.corrections;
    for (key, v) in [
        ("corrections.range_m", c.range_m),
        ("corrections.strike_angle_rad", c.strike_angle_rad),
        ("corrections.timing_s", c.timing_s),
        ("corrections.beyond_speed_mps", c.beyond_speed_mps),
    ] {
        if !v.is_finite() {
            return Err(CorrectionsFileError::NotFinite {
                path: path.to_path_buf(),
                key,
            });
        }
    }
    for b in super::run::CORRECTION_BOUNDS {
        let value = (b.get)(&c);
        if value.abs() > b.max {
            return Err(CorrectionsFileError::OutOfRange {
                path: path.to_path_buf(),
                key: b.key,
                value,
                max: b.max,
                unit: b.unit,
            });
        }
    }
    let fresh = Feedback::for_profile(p);
    if fb.rig_digest.is_some_and(|d| Some(d) != fresh.rig_digest) {
        // Learnt on another rig (its profile saved since, a calibration
        // redone): those strikes say nothing of this one.
        return Ok(Feedback {
            forgotten_strikes: fb.strikes_learned.max(1),
            ..fresh
        });
    }
    fb.gain = p.strike.feedback_gain;
    fb.strike_angle_rad = p.strike.pan_strike_angle_rad;
    fb.filter = fresh.filter;
    fb.rig_digest = fresh.rig_digest;
    fb.sigma = match (fresh.sigma, fb.sigma) {
        (None, _) => None,
        // A file of the fixed filter's, or one without them: the priors.
        (Some(prior), None) => Some(prior),
        (Some(_), Some(s)) => Some(s),
    };
    if let Some(s) = fb.sigma {
        for (key, v) in [
            ("sigma.range_m", s.range_m),
            ("sigma.strike_angle_rad", s.strike_angle_rad),
            ("sigma.timing_s", s.timing_s),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(CorrectionsFileError::NotFinite {
                    path: path.to_path_buf(),
                    key,
                });
            }
        }
    }
    Ok(fb)
}

/// A corrections file named by the user must be in a folder that exists
/// (it is not created for it: a typo would otherwise start a new file).
pub fn check_folder(path: &Path) -> Result<(), CorrectionsFileError> {
    match path.parent().filter(|d| !d.as_os_str().is_empty()) {
        Some(dir) if !dir.is_dir() => Err(CorrectionsFileError::NoFolder {
            path: path.to_path_buf(),
            dir: dir.to_path_buf(),
        }),
        _ => Ok(()),
    }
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

    /// Corrections learnt on one profile are forgotten under another (a
    /// save, a calibration redone), kept under the same, and a file of the
    /// fixed filter's (no σ) starts the Bayesian one from its priors.
    #[test]
    fn strikes_learnt_on_another_rig_are_forgotten_and_sigmas_load_back() {
        let dir = tempfile::tempdir().unwrap();
        let p = profile();
        let path = dir.path().join(CORRECTIONS_FILE);
        let mut fb = Feedback::for_profile(&p);
        fb.corrections.range_m = 0.04;
        fb.strikes_learned = 5;
        fb.sigma = Some(super::super::run::BiasSigmas {
            range_m: 0.02,
            strike_angle_rad: 0.01,
            timing_s: 0.002,
        });
        save_feedback(&path, &fb).unwrap();
        let same = load_feedback(&path, &p).unwrap();
        assert_eq!(same, fb);
        assert_eq!(same.forgotten_strikes, 0);
        // The drag calibrated again: another rig.
        let mut q = p.clone();
        q.ball.drag_coefficient = 0.47;
        let other = load_feedback(&path, &q).unwrap();
        assert_eq!(other.forgotten_strikes, 5);
        assert_eq!(other.corrections, Default::default());
        assert_eq!(other.strikes_learned, 0);
        assert_eq!(other.sigma, Feedback::for_profile(&q).sigma);
        // A file with neither σ nor digest (written before either).
        let old = r#"{"corrections": {"range_m": 0.02, "strike_angle_rad": 0, "timing_s": 0.001}, "gain": 0.3, "strikes_learned": 3}"#;
        std::fs::write(&path, old).unwrap();
        let fb = load_feedback(&path, &p).unwrap();
        assert_eq!(fb.corrections.range_m, 0.02);
        assert_eq!(fb.sigma, Feedback::for_profile(&p).sigma);
        assert_eq!(fb.rig_digest, Feedback::for_profile(&p).rig_digest);
        // A negative σ is refused, naming it.
        let bad = r#"{"corrections": {"range_m": 0, "strike_angle_rad": 0, "timing_s": 0}, "gain": 0.3, "strikes_learned": 1, "sigma": {"range_m": -0.01, "strike_angle_rad": 0.01, "timing_s": 0.001}}"#;
        std::fs::write(&path, bad).unwrap();
        let e = load_feedback(&path, &p).unwrap_err().to_string();
        assert!(e.contains("sigma.range_m"), "{e}");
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
        assert!(matches!(e, CorrectionsFileError::Input(_)), "{e}");
        assert!(e.to_string().contains("folder"), "{e}");
        // Values no strike learns: refused naming the field.
        for (field, v) in [
            ("range_m", "3.0"),
            ("strike_angle_rad", "0.5"),
            ("timing_s", "-1"),
        ] {
            let mut c = serde_json::json!({"range_m": 0, "strike_angle_rad": 0, "timing_s": 0});
            c[field] = serde_json::from_str(v).unwrap();
            let text = serde_json::json!({"corrections": c, "gain": 0.3, "strikes_learned": 1});
            std::fs::write(&path, text.to_string()).unwrap();
            let e = load_feedback(&path, &p).unwrap_err();
            assert!(matches!(e, CorrectionsFileError::OutOfRange { .. }), "{e}");
            assert!(
                e.to_string().contains(&format!("corrections.{field}")),
                "{e}"
            );
        }
        // A folder that is not there.
        let e = check_folder(&dir.path().join("nope").join(CORRECTIONS_FILE)).unwrap_err();
        assert!(
            e.to_string()
                .starts_with(&dir.path().join("nope").display().to_string()),
            "{e}"
        );
        assert!(check_folder(&path).is_ok());
        assert!(check_folder(Path::new(CORRECTIONS_FILE)).is_ok());
    }
}
