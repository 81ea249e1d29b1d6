//! Plot exports: the job the console hands over (built from the focused
//! pane by `app::export`) and the exporter that renders it to a PNG on a job
//! thread.

use std::path::PathBuf;
use std::sync::Arc;

/// What the console needs to export a plot.
#[derive(Debug, Clone, PartialEq)]
pub struct ExportJob {
    /// The export module's plot kind.
    pub kind: String,
    pub title: String,
    /// Named columns of equal length.
    pub columns: Vec<(String, Vec<f64>)>,
    /// The run result the plot kind reads (e.g. the friction fit).
    pub result: serde_json::Value,
    /// The caption under the plot (`app::export::job_for` fills it in).
    pub caption: crate::export::Caption,
    pub path: PathBuf,
    /// Also write the columns, exactly the plotted rows, to this new CSV.
    pub csv: Option<PathBuf>,
}

/// Why an export job wrote no file (messages kept as text: the failure is
/// sent to the console as an update, which is cloned and compared).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ExportFailure {
    #[error("{}: {message}", dir.display())]
    CreateDir { dir: PathBuf, message: String },
    /// The export module could not draw or write the plot (its message).
    #[error("{0}")]
    Render(String),
}

/// Writes an export job's PNG (run on a job thread; returns the file written).
pub type Exporter = Arc<dyn Fn(&ExportJob) -> Result<PathBuf, ExportFailure> + Send + Sync>;

/// A file-name stamp a person can read: the local date and time
/// (`2026-12-24_11-26-15`, UTC when the local offset is unknown) and, after
/// the first export of a second, a counter.
pub fn export_stamp() -> String {
    use std::sync::atomic::{AtomicU32, Ordering};
    use std::sync::Mutex;
    static LAST: Mutex<String> = Mutex::new(String::new());
    static COUNTER: AtomicU32 = AtomicU32::new(0);
    let now = time::OffsetDateTime::now_local().unwrap_or_else(|_| time::OffsetDateTime::now_utc());
    let fmt = time::macros::format_description!("[year]-[month]-[day]_[hour]-[minute]-[second]");
    let stamp = now.format(&fmt).unwrap_or_else(|_| "export".into());
    let mut last = LAST.lock().unwrap_or_else(|e| e.into_inner());
    if *last == stamp {
        let n = COUNTER.fetch_add(1, Ordering::Relaxed) + 1;
        format!("{stamp}-{n}")
    } else {
        COUNTER.store(0, Ordering::Relaxed);
        last.clone_from(&stamp);
        stamp
    }
}

/// Size of exported plots, px.
pub const EXPORT_SIZE: (u32, u32) = (1600, 1000);

/// The exporter the console uses: the export module's renderer, to PNG.
pub fn png_exporter() -> Exporter {
    Arc::new(move |job: &ExportJob| {
        if let Some(dir) = job.path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|e| ExportFailure::CreateDir {
                dir: dir.to_path_buf(),
                message: e.to_string(),
            })?;
        }
        let cols: Vec<(&str, &[f64])> = job
            .columns
            .iter()
            .map(|(n, v)| (n.as_str(), v.as_slice()))
            .collect();
        let mut caption = job.caption.clone();
        caption.title = Some(job.title.clone());
        crate::export::render_series(
            &job.kind,
            &cols,
            &job.result,
            &caption,
            &job.path,
            EXPORT_SIZE,
        )
        .map_err(|e| ExportFailure::Render(e.to_string()))?;
        if let Some(csv) = &job.csv {
            let names: Vec<String> = job.columns.iter().map(|(n, _)| n.clone()).collect();
            let values: Vec<Vec<f64>> = job.columns.iter().map(|(_, v)| v.clone()).collect();
            crate::export::window::write_csv(csv, &names, &values)
                .map_err(|e| ExportFailure::Render(e.to_string()))?;
        }
        Ok(job.path.clone())
    })
}
