//! A recorded run read back: its manifest and its CSV columns by name.

use super::*;

/// A recorded run read back: the manifest and the CSV's columns by name.
#[derive(Debug, Clone)]
pub struct RunData {
    pub dir: PathBuf,
    pub manifest: Manifest,
    /// Column names from the CSV header, in file order.
    pub columns: Vec<String>,
    /// One vector per column, same order as `columns`, all the same length.
    pub values: Vec<Vec<f64>>,
    /// Things worth telling the user that are not errors (a skipped partial line...).
    pub notes: Vec<String>,
}

/// The largest run file (manifest or CSV) read back, bytes.
pub const MAX_RUN_FILE_BYTES: u64 = 1 << 30;

/// Byte length of the complete-lines prefix of `bytes` (everything up to and
/// including the last newline).
pub(crate) fn complete_prefix(bytes: &[u8]) -> usize {
    bytes
        .iter()
        .rposition(|&b| b == b'\n')
        .map(|i| i + 1)
        .unwrap_or(0)
}

impl RunData {
    /// Load a run folder. A bad manifest or CSV line is an error naming the
    /// file (and line); a partial last line, as a killed writer leaves, is
    /// skipped with a note.
    pub fn load(dir: &Path) -> Result<RunData, ExportError> {
        Self::load_file(dir, DATA_FILE)
    }

    /// Load a run folder's manifest with another of its CSV files (e.g. its
    /// raw telemetry, `export::telemetry::TELEMETRY_FILE`).
    pub fn load_file(dir: &Path, file: &str) -> Result<RunData, ExportError> {
        let manifest = read_manifest(dir)?;
        let path = dir.join(file);
        let CsvColumns {
            columns,
            values,
            mut notes,
        } = read_csv(&path)?;
        if file == DATA_FILE && columns != manifest.columns {
            notes.push(format!(
                "{}: columns differ from the manifest's ({})",
                path.display(),
                manifest.columns.join(",")
            ));
        }
        if manifest.status == RunState::Running {
            if let super::super::runs::Writer::Gone(reason) = super::super::runs::writer(&manifest)
            {
                notes.push(format!(
                    "{}: marked running, but {reason}: shown as interrupted (the file is left as it is)",
                    dir.join(MANIFEST_FILE).display()
                ));
            }
        }
        let rows = values.first().map(|c| c.len()).unwrap_or(0) as u64;
        // The manifest counts the rows of `data.csv`, not of the run's other files.
        if file == DATA_FILE && manifest.status != RunState::Running && rows < manifest.rows {
            notes.push(format!(
                "{}: {} rows read, the manifest says {}",
                path.display(),
                rows,
                manifest.rows
            ));
        }
        Ok(RunData {
            dir: dir.to_path_buf(),
            manifest,
            columns,
            values,
            notes,
        })
    }

    /// The state the run is shown in (its manifest's, or interrupted for a
    /// run marked running whose writer is gone: [`super::super::runs::shown_state`]).
    pub fn state(&self) -> RunState {
        super::super::runs::shown_state(&self.manifest)
    }

    /// Number of rows.
    pub fn rows(&self) -> usize {
        self.values.first().map(|c| c.len()).unwrap_or(0)
    }

    /// A column by name.
    pub fn column(&self, name: &str) -> Option<&[f64]> {
        self.columns
            .iter()
            .position(|c| c == name)
            .map(|i| self.values[i].as_slice())
    }

    /// All columns as (name, values) pairs, for the plot entry points.
    pub fn series(&self) -> Vec<(&str, &[f64])> {
        self.columns
            .iter()
            .zip(&self.values)
            .map(|(c, v)| (c.as_str(), v.as_slice()))
            .collect()
    }
}

/// A CSV file's columns read back: the header's names, one vector of
/// numbers per column, and notes (a partial last line skipped).
#[derive(Debug, Clone, PartialEq)]
pub struct CsvColumns {
    pub columns: Vec<String>,
    pub values: Vec<Vec<f64>>,
    pub notes: Vec<String>,
}

/// Read a CSV of numbers with a header line, as the run logs and the
/// exports write them. A bad line is an error naming the file, line and
/// column; a partial last line is skipped with a note.
pub fn read_csv(path: &Path) -> Result<CsvColumns, ExportError> {
    let bytes = crate::inputs::read_input_bytes(path, MAX_RUN_FILE_BYTES)?;
    let mut notes = Vec::new();
    let keep = complete_prefix(&bytes);
    let complete = &bytes[..keep];
    let complete_lines = complete.iter().filter(|&&b| b == b'\n').count() as u64;
    if bytes[keep..].iter().any(|b| !b.is_ascii_whitespace()) {
        notes.push(format!(
            "{}:{}: partial last line ignored (the run was stopped mid-write)",
            path.display(),
            complete_lines + 1
        ));
    }
    if complete.iter().all(|b| b.is_ascii_whitespace()) {
        return Err(ExportError::Csv {
            file: path.to_path_buf(),
            line: 1,
            message: "no header line".into(),
        });
    }
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(true)
        .flexible(true)
        .trim(csv::Trim::Headers)
        .from_reader(complete);
    let header = reader.headers().map_err(|e| ExportError::Csv {
        file: path.to_path_buf(),
        line: 1,
        message: e.to_string(),
    })?;
    let columns: Vec<String> = header.iter().map(|s| s.to_string()).collect();
    for (i, c) in columns.iter().enumerate() {
        if c.is_empty() || columns[..i].contains(c) {
            return Err(ExportError::Csv {
                file: path.to_path_buf(),
                line: 1,
                message: format!("bad header: column {} is empty or repeated", i + 1),
            });
        }
    }
    let mut values: Vec<Vec<f64>> = vec![Vec::new(); columns.len()];
    let mut record = csv::ByteRecord::new();
    loop {
        let more = reader.read_byte_record(&mut record).map_err(|e| {
            let line = e.position().map(|p| p.line()).unwrap_or(0);
            ExportError::Csv {
                file: path.to_path_buf(),
                line,
                message: e.to_string(),
            }
        })?;
        if !more {
            break;
        }
        let line = record.position().map(|p| p.line()).unwrap_or(0);
        if record.len() == 1 && record[0].trim_ascii().is_empty() {
            continue; // blank line
        }
        if record.len() != columns.len() {
            return Err(ExportError::Csv {
                file: path.to_path_buf(),
                line,
                message: format!("{} fields, the header has {}", record.len(), columns.len()),
            });
        }
        for (i, field) in record.iter().enumerate() {
            let field = field.trim_ascii();
            let v = std::str::from_utf8(field)
                .ok()
                .and_then(|f| f.parse::<f64>().ok())
                .ok_or_else(|| ExportError::Csv {
                    file: path.to_path_buf(),
                    line,
                    message: format!(
                        "column '{}': '{}' is not a number",
                        columns[i],
                        String::from_utf8_lossy(field)
                    ),
                })?;
            values[i].push(v);
        }
    }
    Ok(CsvColumns {
        columns,
        values,
        notes,
    })
}
