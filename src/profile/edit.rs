//! The one profile editor: every writer of a profile file (the console's
//! gains and friction panes, `ident --save`, `calibrate ... --save`) sets
//! dotted keys through [`ProfileEdit`]. Values change in place with
//! `toml_edit`, so comments and layout survive; the result must load as a
//! profile before anything is written; an optional timestamped backup of
//! the old file is written beside it; the file is replaced atomically.
//!
//! [`ProfileEdit::save`] is how the commands and the console save: every
//! save keeps a backup, says each key's old and new value, can note where
//! the values came from in their comments, and never edits a shipped
//! profile (or the built-in copy) in place: the first save makes the rig's
//! own profile of the same name in [`rig_profiles_dir`], which a profile
//! name resolves to from then on.

use super::*;

#[derive(Debug, Error)]
pub enum EditError {
    #[error("{}: cannot read: {cause}", path.display())]
    Read {
        path: PathBuf,
        cause: std::io::Error,
    },
    #[error("{}: not valid TOML: {message}", path.display())]
    Syntax { path: PathBuf, message: String },
    #[error("{}: no key {key} to update (only existing keys are written)", path.display())]
    NoKey { path: PathBuf, key: String },
    #[error("{}: no table [{table}] for {key}", path.display())]
    NoTable {
        path: PathBuf,
        table: String,
        key: String,
    },
    #[error("{key}: {value} is not a finite number")]
    NotFinite { key: String, value: f64 },
    #[error("the saved profile would not load: {0}")]
    Invalid(#[from] ProfileError),
    #[error("{}: cannot write: {cause}", path.display())]
    Write {
        path: PathBuf,
        cause: std::io::Error,
    },
    #[error("no folder for the rig's own profile: set BALLSTRIKER_RIG_PROFILES or HOME (the shipped profile is never edited)")]
    NoRigDir,
}

/// A set of dotted keys to write into a profile.
#[derive(Debug, Clone, Default)]
pub struct ProfileEdit {
    values: Vec<(String, f64)>,
    /// Add a key missing from a table that exists (else refuse it).
    add_missing: bool,
    /// Keep the old file as `<file>.<YYYYMMDD-HHMMSS>.bak`.
    backup: bool,
    /// Round each value to this many significant digits.
    significant_digits: Option<i32>,
    /// Where the values came from, written as each one's comment.
    note: Option<String>,
}

/// One key a write changed.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Change {
    pub key: String,
    /// Its value before (none: the key was added).
    pub old: Option<f64>,
    pub new: f64,
}

/// What a write did.
#[derive(Debug, Clone, PartialEq)]
pub struct Edited {
    /// The file written.
    pub path: PathBuf,
    /// The old file's copy, when a backup was asked for.
    pub backup: Option<PathBuf>,
    pub changes: Vec<Change>,
    /// The shipped profile (or `<embedded>`) the rig's own profile was made
    /// from by this save, when it was.
    pub created_from: Option<String>,
}

impl Edited {
    /// The confirmation: the file, then each key's old and new value.
    pub fn describe(&self) -> String {
        let changes: Vec<String> = self
            .changes
            .iter()
            .map(|c| match c.old {
                Some(o) => format!("{} {} → {}", c.key, fmt_value(o), fmt_value(c.new)),
                None => format!("{} (new) {}", c.key, fmt_value(c.new)),
            })
            .collect();
        let mut s = format!("saved to {}: {}", self.path.display(), changes.join(", "));
        if let Some(from) = &self.created_from {
            s.push_str(&format!(" (the rig's own profile, made from {from})"));
        }
        if let Some(b) = &self.backup {
            s.push_str(&format!("; backup {}", b.display()));
        }
        s
    }

    /// As JSON for a command's output.
    pub fn to_json(&self) -> serde_json::Value {
        serde_json::json!({
            "profile": self.path.display().to_string(),
            "backup": self.backup.as_ref().map(|b| b.display().to_string()),
            "created_from": self.created_from,
            "changes": self.changes,
        })
    }
}

fn fmt_value(v: f64) -> String {
    let r = round_sig(v, 6);
    format!("{r}")
}

/// Where a technician's own rig profiles live: `$BALLSTRIKER_RIG_PROFILES`,
/// else `$XDG_CONFIG_HOME/ballstriker/profiles`, else
/// `~/.config/ballstriker/profiles`. A profile name resolves here first.
pub fn rig_profiles_dir() -> Option<PathBuf> {
    if let Some(d) = std::env::var_os("BALLSTRIKER_RIG_PROFILES").filter(|d| !d.is_empty()) {
        return Some(PathBuf::from(d));
    }
    // The library's own unit tests never touch the technician's folder.
    if cfg!(test) {
        return Some(std::env::temp_dir().join(format!(
            "ballstriker-unit-rig-profiles-{}",
            std::process::id()
        )));
    }
    if let Some(d) = std::env::var_os("XDG_CONFIG_HOME").filter(|d| !d.is_empty()) {
        return Some(PathBuf::from(d).join("ballstriker").join("profiles"));
    }
    std::env::var_os("HOME").filter(|d| !d.is_empty()).map(|h| {
        PathBuf::from(h)
            .join(".config")
            .join("ballstriker")
            .join("profiles")
    })
}

/// The profiles shipped with ballstriker: its own `profiles/` folder.
fn shipped_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("profiles")
}

/// True for a profile shipped with ballstriker (a file in its `profiles/`).
pub fn is_shipped(path: &Path) -> bool {
    let (Ok(file), Ok(dir)) = (path.canonicalize(), shipped_dir().canonicalize()) else {
        return false;
    };
    file.parent() == Some(dir.as_path())
}

impl ProfileEdit {
    pub fn new() -> Self {
        Self::default()
    }

    /// Set `key` (dotted, e.g. `control.pid_pan.kp_nm_per_rad`) to `value`.
    pub fn set(mut self, key: impl Into<String>, value: f64) -> Self {
        self.values.push((key.into(), value));
        self
    }

    /// Set every pair.
    pub fn set_all<K: Into<String>>(mut self, values: impl IntoIterator<Item = (K, f64)>) -> Self {
        self.values
            .extend(values.into_iter().map(|(k, v)| (k.into(), v)));
        self
    }

    /// A key missing from an existing table is added rather than refused.
    pub fn add_missing(mut self) -> Self {
        self.add_missing = true;
        self
    }

    /// Keep a timestamped copy of the old file beside it.
    pub fn with_backup(mut self) -> Self {
        self.backup = true;
        self
    }

    /// Round values to `digits` significant digits before writing.
    pub fn round_to(mut self, digits: i32) -> Self {
        self.significant_digits = Some(digits);
        self
    }

    /// Write `note` (where the values came from: the step, the date, the
    /// run) as each saved value's comment, `# [measured] <note>`, in place
    /// of the one it had (which said where the old value came from).
    pub fn noting(mut self, note: impl Into<String>) -> Self {
        self.note = Some(note.into().replace(['\n', '\r'], " "));
        self
    }

    /// The keys and values this edit sets.
    pub fn values(&self) -> &[(String, f64)] {
        &self.values
    }

    /// The edited TOML text, validated as a profile; pure (no I/O).
    pub fn apply(&self, text: &str, path: &Path) -> Result<String, EditError> {
        self.apply_changes(text, path).map(|(t, _)| t)
    }

    /// As [`Self::apply`], with each key's old and new value.
    pub fn apply_changes(
        &self,
        text: &str,
        path: &Path,
    ) -> Result<(String, Vec<Change>), EditError> {
        let mut doc: toml_edit::DocumentMut =
            text.parse()
                .map_err(|e: toml_edit::TomlError| EditError::Syntax {
                    path: path.to_path_buf(),
                    message: e.message().trim().to_string(),
                })?;
        let mut changes = Vec::new();
        for (key, value) in &self.values {
            let value = match self.significant_digits {
                Some(d) => round_sig(*value, d),
                None => *value,
            };
            let old = self.set_one(&mut doc, path, key, value)?;
            changes.push(Change {
                key: key.clone(),
                old,
                new: value,
            });
        }
        let out = doc.to_string();
        parse(&out, &path.display().to_string())?;
        Ok((out, changes))
    }

    pub(super) fn set_one(
        &self,
        doc: &mut toml_edit::DocumentMut,
        path: &Path,
        key: &str,
        value: f64,
    ) -> Result<Option<f64>, EditError> {
        if !value.is_finite() {
            return Err(EditError::NotFinite {
                key: key.into(),
                value,
            });
        }
        let no_key = || EditError::NoKey {
            path: path.to_path_buf(),
            key: key.into(),
        };
        let parts: Vec<&str> = key.split('.').collect();
        let (leaf, tables) = parts.split_last().ok_or_else(no_key)?;
        let mut item: &mut toml_edit::Item = doc.as_item_mut();
        for t in tables {
            item = item
                .as_table_like_mut()
                .and_then(|tl| tl.get_mut(t))
                .ok_or_else(|| EditError::NoTable {
                    path: path.to_path_buf(),
                    table: tables.join("."),
                    key: key.into(),
                })?;
        }
        let table = item.as_table_like_mut().ok_or_else(no_key)?;
        let comment = self.note.as_ref().map(|n| format!("  # [measured] {n}"));
        let old_value = match table.get_mut(leaf) {
            Some(slot) => {
                let old = slot.as_value().ok_or_else(no_key)?;
                let was = old
                    .as_float()
                    .or_else(|| old.as_integer().map(|i| i as f64));
                let mut decor = old.decor().clone();
                // Only a changed value says where it came from now; one
                // written back unchanged keeps its comment.
                if let (Some(c), false) = (&comment, was == Some(value)) {
                    decor.set_suffix(c.as_str());
                }
                let mut new = toml_edit::Value::from(value);
                *new.decor_mut() = decor;
                *slot = toml_edit::Item::Value(new);
                was
            }
            None if self.add_missing => {
                let mut new = toml_edit::Value::from(value);
                if let Some(c) = &comment {
                    new.decor_mut().set_suffix(c.as_str());
                }
                table.insert(leaf, toml_edit::Item::Value(new));
                None
            }
            None => return Err(no_key()),
        };
        Ok(old_value)
    }

    /// Edit the profile file at `path`: read, apply, validate, back up (when
    /// asked), then replace it atomically. A refused edit leaves the file
    /// untouched.
    pub fn write(&self, path: &Path) -> Result<Edited, EditError> {
        let text = std::fs::read_to_string(path).map_err(|cause| EditError::Read {
            path: path.to_path_buf(),
            cause,
        })?;
        let (new_text, changes) = self.apply_changes(&text, path)?;
        let backup = if self.backup {
            let b = backup_path(path);
            write_atomic(&b, &text).map_err(|cause| EditError::Write {
                path: b.clone(),
                cause,
            })?;
            Some(b)
        } else {
            None
        };
        write_atomic(path, &new_text).map_err(|cause| EditError::Write {
            path: path.to_path_buf(),
            cause,
        })?;
        Ok(Edited {
            path: path.to_path_buf(),
            backup,
            changes,
            created_from: None,
        })
    }

    /// Save into the profile loaded from `path` (none: the built-in copy),
    /// keeping a backup. A shipped profile or the built-in copy
    /// is never edited: the rig's own profile `<rig dir>/<name>.toml` is
    /// made from it by the first save (its header says from what) and
    /// edited from then on, and a profile name resolves to it after.
    pub fn save(&self, path: Option<&Path>) -> Result<Edited, EditError> {
        let path = match path {
            Some(p) if !is_shipped(p) => return self.clone().with_backup().write(p),
            p => p,
        };
        let name = path
            .and_then(|p| p.file_stem())
            .and_then(|s| s.to_str())
            .unwrap_or(DEFAULT_PROFILE)
            .to_string();
        let Some(dir) = rig_profiles_dir() else {
            return Err(EditError::NoRigDir);
        };
        let own = dir.join(format!("{name}.toml"));
        if own.exists() {
            return self.clone().with_backup().write(&own);
        }
        let (from, text) = match path {
            Some(p) => (
                p.display().to_string(),
                std::fs::read_to_string(p).map_err(|cause| EditError::Read {
                    path: p.to_path_buf(),
                    cause,
                })?,
            ),
            None => ("<embedded>".to_string(), EMBEDDED_DEFAULT.to_string()),
        };
        let (new_text, changes) = self.apply_changes(&text, &own)?;
        std::fs::create_dir_all(&dir).map_err(|cause| EditError::Write {
            path: dir.clone(),
            cause,
        })?;
        let header = format!(
            "# This rig's own profile, made from {from} by the first save into it\n# ({}); the shipped profile is never edited. `--profile {name}` reads this file.\n",
            time::OffsetDateTime::now_utc()
                .format(&time::format_description::well_known::Rfc3339)
                .unwrap_or_default()
        );
        write_atomic(&own, &format!("{header}{new_text}")).map_err(|cause| EditError::Write {
            path: own.clone(),
            cause,
        })?;
        Ok(Edited {
            path: own,
            backup: None,
            changes,
            created_from: Some(from),
        })
    }
}

/// `<file>.<YYYYMMDD-HHMMSS>.bak` beside `path`.
fn backup_path(path: &Path) -> PathBuf {
    let stamp = time::OffsetDateTime::now_utc()
        .format(time::macros::format_description!(
            "[year][month][day]-[hour][minute][second]"
        ))
        .unwrap_or_else(|_| "backup".into());
    PathBuf::from(format!("{}.{stamp}.bak", path.display()))
}

/// `v` to `digits` significant digits (zero and non-finite unchanged).
pub fn round_sig(v: f64, digits: i32) -> f64 {
    if v == 0.0 || !v.is_finite() {
        return v;
    }
    let mag = v.abs().log10().floor() as i32;
    let f = 10f64.powi(digits - 1 - mag);
    (v * f).round() / f
}

/// Write `text` to `path` atomically: a temporary file in the same folder,
/// flushed to disk, then renamed over the target.
pub fn write_atomic(path: &Path, text: &str) -> std::io::Result<()> {
    use std::io::Write;
    let dir = path
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let mut tmp = tempfile::NamedTempFile::new_in(dir)?;
    tmp.write_all(text.as_bytes())?;
    tmp.as_file().sync_all()?;
    tmp.persist(path).map_err(|e| e.error)?;
    Ok(())
}
