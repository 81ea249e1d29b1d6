//! Run logs: one folder per run, `logs/<YYYYMMDD-HHMMSS>-<kind>-<id>/`, with
//! the samples in `data.csv` (one flushed line per row, so a killed process
//! leaves a readable file) and a `manifest.json` describing the run (profile,
//! gains, command line, times, how it ended, the result). The manifest is
//! written when the run starts (status "running") and rewritten atomically
//! when it ends, so even a killed run is listed.

pub use super::runs::{list_runs, RunSummary};
use super::ExportError;
use crate::profile::LoadedProfile;
use serde::{Deserialize, Serialize};
use serde_json::Value;
use sha2::{Digest, Sha256};
use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use time::format_description::BorrowedFormatItem;
use time::macros::format_description;
use time::OffsetDateTime;

/// The samples file in a run folder.
pub const DATA_FILE: &str = "data.csv";
/// The manifest file in a run folder.
pub const MANIFEST_FILE: &str = "manifest.json";
/// Environment variable overriding the logs folder.
pub const LOGS_ENV: &str = "BALLSTRIKER_LOGS";

const DIR_DATE: &[BorrowedFormatItem<'static>] =
    format_description!("[year][month][day]-[hour][minute][second]");
/// RFC 3339 in UTC with fixed millisecond precision, so times sort as text.
const RFC3339_MS: &[BorrowedFormatItem<'static>] =
    format_description!("[year]-[month]-[day]T[hour]:[minute]:[second].[subsecond digits:3]Z");

/// Today's date and the time, UTC (`2026-12-24 13:05 UTC`), for notes such
/// as a saved value's comment.
pub fn local_date() -> String {
    time::OffsetDateTime::now_utc()
        .format(format_description!(
            "[year]-[month]-[day] [hour]:[minute] UTC"
        ))
        .unwrap_or_else(|_| "an unknown date".into())
}

/// The logs folder: `$BALLSTRIKER_LOGS` when set and not empty, else `./logs`.
pub fn default_logs_dir() -> PathBuf {
    match std::env::var_os(LOGS_ENV) {
        Some(v) if !v.is_empty() => PathBuf::from(v),
        _ => PathBuf::from("logs"),
    }
}

/// Now, as a manifest writes times (RFC 3339, UTC, milliseconds).
pub fn now_rfc3339() -> String {
    OffsetDateTime::now_utc()
        .format(RFC3339_MS)
        .unwrap_or_else(|_| "1970-01-01T00:00:00.000Z".into())
}

mod manifest;
mod reader;
#[cfg(test)]
mod tests;
mod writer;

pub use manifest::*;
pub use reader::*;
pub use writer::*;
