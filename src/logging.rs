//! Diagnostic logging through `tracing`: the console writes its trace into
//! its run folder (`trace.log`, never the terminal it draws on); the other
//! commands write to stderr, and only when `--log-level` asks. The library
//! emits events at state changes: arming, trips, the strike's states, the
//! sweep's phases, the serial link.

use std::fs::File;
use std::path::Path;
use std::sync::Mutex;
use thiserror::Error;
use tracing_subscriber::filter::{LevelFilter, Targets};
use tracing_subscriber::layer::SubscriberExt;
use tracing_subscriber::util::SubscriberInitExt;

/// The file a console session's trace goes to, in its run folder.
pub const TRACE_FILE: &str = "trace.log";

/// The levels `--log-level` takes.
pub const LEVELS: [&str; 6] = ["off", "error", "warn", "info", "debug", "trace"];

#[derive(Debug, Error)]
pub enum LoggingError {
    #[error("--log-level: '{0}' is not one of off, error, warn, info, debug, trace")]
    Level(String),
    #[error("{path}: cannot write the trace: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("the trace was already set up")]
    AlreadySet,
}

/// Check a `--log-level` value.
pub fn check_level(level: &str) -> Result<(), LoggingError> {
    if LEVELS.contains(&level) {
        Ok(())
    } else {
        Err(LoggingError::Level(level.into()))
    }
}

fn filter(level: &str) -> Result<Targets, LoggingError> {
    check_level(level)?;
    let level: LevelFilter = level
        .parse()
        .map_err(|_| LoggingError::Level(level.into()))?;
    // This crate at the asked level; dependencies only when they warn.
    Ok(if level == LevelFilter::OFF {
        Targets::new().with_default(LevelFilter::OFF)
    } else {
        Targets::new()
            .with_default(LevelFilter::WARN)
            .with_target("ballstriker", level)
    })
}

/// Send the trace to `path` (created, or appended to), plain text, one
/// event a line, each written as it happens (a killed process leaves a
/// readable file).
pub fn to_file(path: &Path, level: &str) -> Result<(), LoggingError> {
    let filter = filter(level)?;
    let file = File::options()
        .create(true)
        .append(true)
        .open(path)
        .map_err(|source| LoggingError::Io {
            path: path.display().to_string(),
            source,
        })?;
    tracing_subscriber::fmt()
        .with_ansi(false)
        .with_target(true)
        .with_writer(Mutex::new(file))
        .finish()
        .with(filter)
        .try_init()
        .map_err(|_| LoggingError::AlreadySet)
}

/// Send the trace to stderr (the non-console commands, when asked).
pub fn to_stderr(level: &str) -> Result<(), LoggingError> {
    let filter = filter(level)?;
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .finish()
        .with(filter)
        .try_init()
        .map_err(|_| LoggingError::AlreadySet)
}
