//! A run's `manifest.json`: what was run, with which profile and gains,
//! its times and how it ended.

use super::*;

/// What the caller knows about a run when it starts.
#[derive(Debug, Clone, Default)]
pub struct ManifestInfo {
    pub profile_name: String,
    pub profile_source: String,
    pub profile_sha256: String,
    /// The effective profile TOML (file plus `--set` overrides).
    pub profile_text: String,
    /// The controller gains in use (any JSON shape; drawn compactly in plot captions).
    pub gains: Value,
    pub command_line: Vec<String>,
    /// Anything else worth keeping (axis, amplitude, seed, camera...).
    pub extra: Value,
}

impl ManifestInfo {
    /// The profile part filled from a loaded profile; gains and extra empty.
    pub fn from_profile(profile: &LoadedProfile, command_line: Vec<String>) -> Self {
        Self {
            profile_name: profile.profile.meta.name.clone(),
            profile_source: profile.source.clone(),
            profile_sha256: profile.hash_hex(),
            profile_text: profile.text.clone(),
            gains: Value::Null,
            command_line,
            extra: Value::Null,
        }
    }
}

/// How a run ended, given to [`RunLog::finish`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum RunStatus {
    Completed,
    Aborted {
        reason: String,
    },
    Failed {
        reason: String,
    },
    /// A signal (SIGINT, SIGTERM, SIGHUP) stopped the run; the rig was
    /// stopped first and the rows up to then are kept.
    Interrupted {
        reason: String,
    },
}

/// A run's state as recorded in its manifest (`"status"`, plus `"reason"`).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "status", rename_all = "lowercase")]
pub enum RunState {
    /// Still running, or killed before it could say otherwise.
    Running,
    Completed,
    Aborted {
        reason: String,
    },
    Failed {
        reason: String,
    },
    Interrupted {
        reason: String,
    },
}

impl RunState {
    /// "running", "completed", "aborted" or "failed".
    pub fn label(&self) -> &'static str {
        match self {
            RunState::Running => "running",
            RunState::Completed => "completed",
            RunState::Aborted { .. } => "aborted",
            RunState::Failed { .. } => "failed",
            RunState::Interrupted { .. } => "interrupted",
        }
    }
    pub fn reason(&self) -> Option<&str> {
        match self {
            RunState::Aborted { reason }
            | RunState::Failed { reason }
            | RunState::Interrupted { reason } => Some(reason),
            _ => None,
        }
    }
}

impl From<RunStatus> for RunState {
    fn from(s: RunStatus) -> Self {
        match s {
            RunStatus::Completed => RunState::Completed,
            RunStatus::Aborted { reason } => RunState::Aborted { reason },
            RunStatus::Failed { reason } => RunState::Failed { reason },
            RunStatus::Interrupted { reason } => RunState::Interrupted { reason },
        }
    }
}

/// The profile a run used.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ManifestProfile {
    pub name: String,
    pub source: String,
    pub sha256: String,
    pub text: String,
}

/// The contents of `manifest.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    pub kind: String,
    pub id: String,
    pub ballstriker_version: String,
    #[serde(default)]
    pub command_line: Vec<String>,
    #[serde(default)]
    pub profile: ManifestProfile,
    #[serde(default)]
    pub gains: Value,
    /// RFC 3339, UTC.
    pub start: String,
    /// RFC 3339, UTC; absent while running.
    #[serde(default)]
    pub end: Option<String>,
    #[serde(flatten)]
    pub status: RunState,
    pub columns: Vec<String>,
    /// Rows written (final once the run has ended; 0 in the provisional manifest).
    #[serde(default)]
    pub rows: u64,
    #[serde(default)]
    pub result: Value,
    #[serde(default)]
    pub extra: Value,
    /// The process that wrote the run.
    #[serde(default)]
    pub pid: u32,
    /// That process's start, in clock ticks after boot (`/proc/<pid>/stat`
    /// field 22), so a later process given the same pid is not taken for it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pid_start_ticks: Option<u64>,
    /// The boot it ran in (`/proc/sys/kernel/random/boot_id`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub boot_id: Option<String>,
}

/// Read and parse a run's manifest.
pub fn read_manifest(dir: &Path) -> Result<Manifest, ExportError> {
    let path = dir.join(MANIFEST_FILE);
    let text = crate::inputs::read_config_file(&path, super::MAX_RUN_FILE_BYTES)?;
    serde_json::from_str(&text).map_err(|e| ExportError::Manifest {
        file: path,
        message: e.to_string(),
    })
}
