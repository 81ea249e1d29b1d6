//! Recording a run: the folder, the flushed CSV lines and the manifest
//! rewritten atomically when the run ends (or is dropped unfinished).

use super::*;

pub(super) fn valid_kind(kind: &str) -> bool {
    !kind.is_empty()
        && kind.len() <= 40
        && kind
            .bytes()
            .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'-')
        && !kind.starts_with('-')
}

pub(super) fn valid_column(name: &str) -> bool {
    !name.is_empty()
        && name
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'.' || b == b'-')
}

/// A short hex id, unique enough per logs folder (the folder is created
/// exclusively, so a collision just draws another).
pub(super) fn new_id() -> String {
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let mut h = Sha256::new();
    let nanos = OffsetDateTime::now_utc().unix_timestamp_nanos();
    h.update(nanos.to_le_bytes());
    h.update(std::process::id().to_le_bytes());
    h.update(COUNTER.fetch_add(1, Ordering::Relaxed).to_le_bytes());
    h.finalize()[..4]
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// A run being recorded. Rows go to `data.csv` as they come; [`RunLog::finish`]
/// writes the final manifest. Dropped without `finish` (an early `?` return or
/// a panic), it records the run as failed.
#[derive(Debug)]
pub struct RunLog {
    dir: PathBuf,
    csv_path: PathBuf,
    file: File,
    manifest: Manifest,
    line: String,
    finished: bool,
}

impl RunLog {
    /// Start a run: create `logs_dir/<date>-<kind>-<id>/`, write the CSV header
    /// and a provisional manifest (status "running").
    pub fn create(
        logs_dir: &Path,
        kind: &str,
        columns: &[&str],
        info: ManifestInfo,
    ) -> Result<RunLog, ExportError> {
        if !valid_kind(kind) {
            return Err(ExportError::InvalidRunKind { kind: kind.into() });
        }
        if columns.is_empty() {
            return Err(ExportError::InvalidColumns {
                message: "a run needs at least one column".into(),
            });
        }
        for (i, c) in columns.iter().enumerate() {
            if !valid_column(c) {
                return Err(ExportError::InvalidColumns {
                    message: format!(
                        "'{c}' is not a valid column name (letters, digits, '_', '.', '-')"
                    ),
                });
            }
            if columns[..i].contains(c) {
                return Err(ExportError::InvalidColumns {
                    message: format!("'{c}' appears twice"),
                });
            }
        }
        std::fs::create_dir_all(logs_dir).map_err(|e| ExportError::io(logs_dir, e))?;
        let started = OffsetDateTime::now_utc();
        let date = started
            .format(DIR_DATE)
            .unwrap_or_else(|_| "00000000-000000".into());
        let start = started
            .format(RFC3339_MS)
            .unwrap_or_else(|_| "1970-01-01T00:00:00.000Z".into());
        let mut attempt = 0;
        let (dir, id) = loop {
            let id = new_id();
            let dir = logs_dir.join(format!("{date}-{kind}-{id}"));
            match std::fs::create_dir(&dir) {
                Ok(()) => break (dir, id),
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists && attempt < 16 => {
                    attempt += 1;
                }
                Err(e) => return Err(ExportError::io(&dir, e)),
            }
        };
        let csv_path = dir.join(DATA_FILE);
        let file = crate::export::create_csv(&csv_path, columns)?;
        let manifest = Manifest {
            kind: kind.into(),
            id,
            ballstriker_version: env!("CARGO_PKG_VERSION").into(),
            command_line: info.command_line,
            profile: ManifestProfile {
                name: info.profile_name,
                source: info.profile_source,
                sha256: info.profile_sha256,
                text: info.profile_text,
            },
            gains: info.gains,
            start,
            end: None,
            status: RunState::Running,
            columns: columns.iter().map(|c| c.to_string()).collect(),
            rows: 0,
            result: Value::Null,
            extra: info.extra,
            pid: std::process::id(),
            pid_start_ticks: super::super::runs::process_start_ticks(std::process::id()),
            boot_id: super::super::runs::boot_id(),
        };
        let run = RunLog {
            dir,
            csv_path,
            file,
            manifest,
            line: String::with_capacity(32 * columns.len()),
            finished: false,
        };
        run.write_manifest()?;
        Ok(run)
    }

    /// The run's folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The run's short hex id.
    pub fn id(&self) -> &str {
        &self.manifest.id
    }

    /// Rows written so far.
    pub fn rows(&self) -> u64 {
        self.manifest.rows
    }

    /// The manifest as it stands (status "running" until `finish`).
    pub fn manifest(&self) -> &Manifest {
        &self.manifest
    }

    /// Append one row (one value per column) and hand it to the OS in a single
    /// write, so a killed process leaves only complete lines (plus at most one
    /// partial last line, which [`RunData::load`] skips). Values are written in
    /// Rust's shortest round-trip form; NaN and infinities as `NaN`, `inf`, `-inf`.
    pub fn row(&mut self, values: &[f64]) -> Result<(), ExportError> {
        if values.len() != self.manifest.columns.len() {
            return Err(ExportError::RowWidth {
                expected: self.manifest.columns.len(),
                got: values.len(),
            });
        }
        use std::fmt::Write as _;
        self.line.clear();
        for (i, v) in values.iter().enumerate() {
            if i > 0 {
                self.line.push(',');
            }
            // Debug keeps exponents for very large/small values ("1e-9") and
            // round-trips exactly.
            let _ = write!(self.line, "{v:?}");
        }
        self.line.push('\n');
        self.file
            .write_all(self.line.as_bytes())
            .map_err(|e| ExportError::io(&self.csv_path, e))?;
        self.manifest.rows += 1;
        Ok(())
    }

    /// Append a batch of rows and hand them to the OS in one write (a run
    /// streaming as it goes: one write per batch the rig delivers). Every
    /// row is checked first, so a bad one writes none of the batch.
    pub fn rows_batch<R: AsRef<[f64]>>(&mut self, rows: &[R]) -> Result<(), ExportError> {
        let width = self.manifest.columns.len();
        if let Some(bad) = rows.iter().find(|r| r.as_ref().len() != width) {
            return Err(ExportError::RowWidth {
                expected: width,
                got: bad.as_ref().len(),
            });
        }
        if rows.is_empty() {
            return Ok(());
        }
        use std::fmt::Write as _;
        self.line.clear();
        for r in rows {
            for (i, v) in r.as_ref().iter().enumerate() {
                if i > 0 {
                    self.line.push(',');
                }
                let _ = write!(self.line, "{v:?}");
            }
            self.line.push('\n');
        }
        self.file
            .write_all(self.line.as_bytes())
            .map_err(|e| ExportError::io(&self.csv_path, e))?;
        self.manifest.rows += rows.len() as u64;
        Ok(())
    }

    /// Record the run's result (e.g. the friction fit, step figures).
    pub fn set_result(&mut self, result: Value) {
        self.manifest.result = result;
    }

    /// Set one key of the manifest's `extra` object (turning it into an object if needed).
    pub fn set_extra(&mut self, key: &str, value: Value) {
        if !self.manifest.extra.is_object() {
            self.manifest.extra = Value::Object(Default::default());
        }
        if let Value::Object(m) = &mut self.manifest.extra {
            m.insert(key.to_string(), value);
        }
    }

    /// Rewrite the manifest (still status "running") with what is known now,
    /// atomically, so a run killed later still shows it: facts learnt only
    /// once the run is under way (a camera's timestamp source, from its
    /// first frame), and the rows written so far.
    pub fn update_manifest(&self) -> Result<(), ExportError> {
        self.write_manifest()
    }

    /// End the run: sync the CSV and write the final manifest atomically.
    /// Returns the run's folder.
    pub fn finish(mut self, status: RunStatus) -> Result<PathBuf, ExportError> {
        self.finished = true;
        self.close(status.into())?;
        Ok(self.dir.clone())
    }

    fn close(&mut self, state: RunState) -> Result<(), ExportError> {
        self.file
            .sync_data()
            .map_err(|e| ExportError::io(&self.csv_path, e))?;
        self.manifest.end = Some(now_rfc3339());
        self.manifest.status = state;
        self.write_manifest()
    }

    fn write_manifest(&self) -> Result<(), ExportError> {
        let path = self.dir.join(MANIFEST_FILE);
        let mut text =
            serde_json::to_string_pretty(&self.manifest).map_err(|e| ExportError::Manifest {
                file: path.clone(),
                message: e.to_string(),
            })?;
        text.push('\n');
        crate::profile::write_atomic(&path, &text).map_err(|e| ExportError::io(&path, e))
    }
}

impl Drop for RunLog {
    fn drop(&mut self) {
        if !self.finished {
            let reason = if std::thread::panicking() {
                "the process panicked during the run"
            } else {
                "the run ended without being finished (the command stopped on an error)"
            };
            // Best effort: a failure here has nowhere to go.
            let _ = self.close(RunState::Failed {
                reason: reason.into(),
            });
        }
    }
}
