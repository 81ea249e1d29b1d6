//! Rig profiles: every physical and control parameter of one rig, loaded from
//! TOML, overridden per run with `--set`, and validated once so the rest of the
//! crate can trust them. Errors name the file, the line and the dotted key.

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};
use thiserror::Error;

/// The name of the profile used when none is given.
pub const DEFAULT_PROFILE: &str = "rpi-2006";

/// The profile built into the binary, so the simulated rig works from any directory.
pub const EMBEDDED_DEFAULT: &str = include_str!("../../profiles/rpi-2006.toml");

#[derive(Debug, Error, Clone, PartialEq)]
pub enum ProfileError {
    #[error("{file}: cannot read: {reason}")]
    Io { file: String, reason: String },
    #[error("{file}:{line}: TOML syntax: {message}")]
    Syntax {
        file: String,
        line: usize,
        message: String,
    },
    #[error("{file}:{line}: {key}: {message}")]
    Invalid {
        file: String,
        line: usize,
        key: String,
        message: String,
    },
    #[error("--set {key}: {message}")]
    Override { key: String, message: String },
    #[error("profile '{name}' not found (looked for {looked})")]
    NotFound { name: String, looked: String },
    #[error("profile {0}")]
    Path(crate::inputs::PathError),
}

mod edit;
mod inertia;
mod load;
mod schema;
#[cfg(test)]
mod tests;
mod validate;

pub use edit::{
    is_shipped, rig_profiles_dir, round_sig, write_atomic, Change, EditError, Edited, ProfileEdit,
};
pub use inertia::MassMatrixTerms;
pub use load::*;
pub use schema::*;
pub use validate::*;
