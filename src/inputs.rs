//! Small guards shared by every reader of user input: echo an offending value
//! at a readable length, read a configuration file only when it is a regular
//! file of sensible size, and write an output only onto a regular file or a
//! new path (never through a symlink, onto a FIFO or a device).

use std::path::Path;
use thiserror::Error;

/// The most characters of a user's value repeated in a message.
pub const ECHO_CHARS: usize = 40;

/// The largest configuration file (profile, theme, system, calibration) read, bytes.
pub const MAX_CONFIG_BYTES: u64 = 4 << 20;

/// `s` as it is echoed in a message: at most [`ECHO_CHARS`] characters, cut
/// on a character boundary, with "…(N chars)" when it was cut.
pub fn clip(s: &str) -> String {
    clip_to(s, ECHO_CHARS)
}

/// `s` cut to at most `max_chars` characters (see [`clip`]).
pub fn clip_to(s: &str, max_chars: usize) -> String {
    let mut it = s.char_indices();
    match it.nth(max_chars) {
        None => s.to_string(),
        Some((cut, _)) => format!("{}…({} chars)", &s[..cut], s.chars().count()),
    }
}

/// A number as it is echoed in a message: plain for everyday magnitudes,
/// exponent form beyond (so 1e308 is not printed as 309 digits).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Num(pub f64);

impl std::fmt::Display for Num {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let v = self.0;
        let a = v.abs();
        if v == 0.0 || !v.is_finite() || (1e-4..1e15).contains(&a) {
            write!(f, "{v}")
        } else {
            write!(f, "{v:e}")
        }
    }
}

/// Why a path cannot be used.
#[derive(Debug, Error, Clone, PartialEq, Eq)]
pub enum PathError {
    #[error("{path}: no such file")]
    NotFound { path: String },
    #[error("{path}: is a folder, not a file")]
    IsDir { path: String },
    #[error("{path}: is not a regular file ({what})")]
    NotRegular { path: String, what: &'static str },
    #[error("{path}: is a symbolic link; give the file it points to")]
    Symlink { path: String },
    #[error("{path}: {bytes} bytes is too large (at most {limit} bytes)")]
    TooLarge {
        path: String,
        bytes: u64,
        limit: u64,
    },
    #[error("{path}: cannot read: {reason}")]
    Io { path: String, reason: String },
}

impl PathError {
    /// The message without the path (for errors that name the path themselves).
    pub fn reason(&self) -> String {
        match self {
            PathError::NotFound { .. } => "no such file".into(),
            PathError::IsDir { .. } => "is a folder, not a file".into(),
            PathError::NotRegular { what, .. } => format!("is not a regular file ({what})"),
            PathError::Symlink { .. } => "is a symbolic link; give the file it points to".into(),
            PathError::TooLarge { bytes, limit, .. } => {
                format!("{bytes} bytes is too large (at most {limit} bytes)")
            }
            PathError::Io { reason, .. } => format!("cannot read: {reason}"),
        }
    }
}

fn kind_of(ft: &std::fs::FileType) -> &'static str {
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        if ft.is_fifo() {
            return "a FIFO";
        }
        if ft.is_char_device() {
            return "a character device";
        }
        if ft.is_block_device() {
            return "a block device";
        }
        if ft.is_socket() {
            return "a socket";
        }
    }
    let _ = ft;
    "not a plain file"
}

/// Read a configuration file as text: it must exist, be a regular file (a
/// symlink to one is fine) and be at most [`MAX_CONFIG_BYTES`] long.
pub fn read_config(path: &Path) -> Result<String, PathError> {
    read_config_file(path, MAX_CONFIG_BYTES)
}

/// Read an input file whole, as text: it must exist and be a regular file
/// (a symlink to one is fine; a FIFO, a device or a folder is refused
/// before it is opened, so nothing blocks or reads without end) of at most
/// `limit_bytes`. A larger file is refused from its size, unread; one that
/// grows past the limit while it is read is refused after `limit_bytes + 1`.
pub fn read_config_file(path: &Path, limit_bytes: u64) -> Result<String, PathError> {
    let bytes = read_input_bytes(path, limit_bytes)?;
    String::from_utf8(bytes).map_err(|e| PathError::Io {
        path: path.display().to_string(),
        reason: format!("not UTF-8 text (byte {})", e.utf8_error().valid_up_to() + 1),
    })
}

/// [`read_config_file`] as bytes, for files that are not all text (a run's
/// CSV cut mid-character by a killed writer).
pub fn read_input_bytes(path: &Path, limit_bytes: u64) -> Result<Vec<u8>, PathError> {
    let mut file = InputFile::open(path)?;
    if file.len_bytes() > limit_bytes {
        return Err(file.too_large(file.len_bytes(), limit_bytes));
    }
    let mut bytes = Vec::with_capacity(usize::try_from(file.len_bytes()).unwrap_or(0));
    file.read_rest(&mut bytes, limit_bytes)?;
    Ok(bytes)
}

/// An input file opened by the one opener every reader of user input goes
/// through: checked to be a regular file before it is opened (a FIFO, a
/// device, a socket or a folder is refused unopened), opened without
/// blocking (`O_NONBLOCK`: a path swapped for a FIFO after the check does
/// not hang the open), and checked again on the descriptor opened. Reads
/// are bounded by the caller's limit.
pub struct InputFile {
    file: std::fs::File,
    len_bytes: u64,
    read_bytes: u64,
    shown: String,
}

impl InputFile {
    pub fn open(path: &Path) -> Result<Self, PathError> {
        check_input(path)?;
        let shown = path.display().to_string();
        let io = |e: std::io::Error| PathError::Io {
            path: shown.clone(),
            reason: e.to_string(),
        };
        let mut opts = std::fs::OpenOptions::new();
        opts.read(true);
        #[cfg(unix)]
        {
            use std::os::unix::fs::OpenOptionsExt;
            opts.custom_flags(libc::O_NONBLOCK);
        }
        let file = opts.open(path).map_err(io)?;
        // The file opened, not only the path looked at: still a regular file.
        let md = file.metadata().map_err(io)?;
        if !md.is_file() {
            return Err(PathError::NotRegular {
                path: shown,
                what: kind_of(&md.file_type()),
            });
        }
        Ok(Self {
            file,
            len_bytes: md.len(),
            read_bytes: 0,
            shown,
        })
    }

    /// The file's length when it was opened, bytes.
    pub fn len_bytes(&self) -> u64 {
        self.len_bytes
    }

    /// The path, as messages show it.
    pub fn shown(&self) -> &str {
        &self.shown
    }

    fn too_large(&self, bytes: u64, limit: u64) -> PathError {
        PathError::TooLarge {
            path: self.shown.clone(),
            bytes,
            limit,
        }
    }

    fn io(&self, e: std::io::Error) -> PathError {
        PathError::Io {
            path: self.shown.clone(),
            reason: e.to_string(),
        }
    }

    /// Append up to `max_bytes` more of the file to `buf` (fewer at its
    /// end): a header to look at before the rest is read.
    pub fn read_head(&mut self, buf: &mut Vec<u8>, max_bytes: u64) -> Result<(), PathError> {
        use std::io::Read;
        let before = buf.len();
        (&mut self.file)
            .take(max_bytes)
            .read_to_end(buf)
            .map_err(|e| self.io(e))?;
        self.read_bytes += (buf.len() - before) as u64;
        Ok(())
    }

    /// Append the rest of the file to `buf`; refused once the whole file
    /// (what was read before included) passes `limit_bytes`.
    pub fn read_rest(&mut self, buf: &mut Vec<u8>, limit_bytes: u64) -> Result<(), PathError> {
        use std::io::Read;
        let left = limit_bytes.saturating_sub(self.read_bytes);
        let before = buf.len();
        (&mut self.file)
            .take(left.saturating_add(1))
            .read_to_end(buf)
            .map_err(|e| self.io(e))?;
        self.read_bytes += (buf.len() - before) as u64;
        if self.read_bytes > limit_bytes {
            return Err(self.too_large(self.read_bytes.max(self.len_bytes), limit_bytes));
        }
        Ok(())
    }
}

/// Check that `path` is an existing regular file (a symlink to one is fine)
/// before it is opened for reading data.
pub fn check_input(path: &Path) -> Result<(), PathError> {
    let shown = path.display().to_string();
    let md = std::fs::metadata(path).map_err(|e| match e.kind() {
        std::io::ErrorKind::NotFound => PathError::NotFound {
            path: shown.clone(),
        },
        _ => PathError::Io {
            path: shown.clone(),
            reason: e.to_string(),
        },
    })?;
    if md.is_dir() {
        Err(PathError::IsDir { path: shown })
    } else if !md.is_file() {
        Err(PathError::NotRegular {
            path: shown,
            what: kind_of(&md.file_type()),
        })
    } else {
        Ok(())
    }
}

/// Check that `path` may be written (replaced) as an output file: it must
/// not exist yet, or be a regular file. A symlink, a folder, a FIFO, a
/// socket or a device is refused, so an export never replaces one.
pub fn check_output(path: &Path) -> Result<(), PathError> {
    let shown = path.display().to_string();
    match std::fs::symlink_metadata(path) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
        Err(e) => Err(PathError::Io {
            path: shown,
            reason: e.to_string(),
        }),
        Ok(md) => {
            let ft = md.file_type();
            if ft.is_symlink() {
                Err(PathError::Symlink { path: shown })
            } else if ft.is_dir() {
                Err(PathError::IsDir { path: shown })
            } else if !ft.is_file() {
                Err(PathError::NotRegular {
                    path: shown,
                    what: kind_of(&ft),
                })
            } else {
                Ok(())
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_echo_compactly() {
        assert_eq!(Num(1e308).to_string(), "1e308");
        assert_eq!(Num(-1e-308).to_string(), "-1e-308");
        assert_eq!(Num(2.5).to_string(), "2.5");
        assert_eq!(Num(f64::NAN).to_string(), "NaN");
    }

    #[test]
    fn clip_cuts_on_char_boundaries() {
        assert_eq!(clip("short"), "short");
        let long = "é".repeat(100);
        let c = clip(&long);
        assert!(c.starts_with(&"é".repeat(ECHO_CHARS)));
        assert!(c.ends_with("…(100 chars)"), "{c}");
    }

    #[test]
    fn config_must_be_a_regular_file() {
        let dir = tempfile::tempdir().unwrap();
        assert!(matches!(
            read_config(dir.path()),
            Err(PathError::IsDir { .. })
        ));
        assert!(matches!(
            read_config(Path::new("/dev/null")),
            Err(PathError::NotRegular { .. })
        ));
        assert!(matches!(
            read_config(&dir.path().join("nope.toml")),
            Err(PathError::NotFound { .. })
        ));
        let f = dir.path().join("a.toml");
        std::fs::write(&f, "x = 1").unwrap();
        assert_eq!(read_config(&f).unwrap(), "x = 1");
        // Larger than the limit: refused from its size.
        assert!(matches!(
            read_config_file(&f, 4),
            Err(PathError::TooLarge {
                bytes: 5,
                limit: 4,
                ..
            })
        ));
        assert_eq!(read_input_bytes(&f, 5).unwrap(), b"x = 1");
        std::fs::write(&f, [b'a', 0xff]).unwrap();
        assert!(matches!(
            read_config_file(&f, 10),
            Err(PathError::Io { .. })
        ));
    }

    #[cfg(unix)]
    #[test]
    fn fifos_and_devices_are_refused_unopened() {
        let dir = tempfile::tempdir().unwrap();
        let fifo = dir.path().join("fifo");
        let c = std::ffi::CString::new(fifo.to_str().unwrap()).unwrap();
        // SAFETY: mkfifo reads a NUL-terminated path.
        assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o644) }, 0);
        let e = read_config_file(&fifo, 10).unwrap_err();
        assert!(e.to_string().contains("a FIFO"), "{e}");
        let e = read_input_bytes(Path::new("/dev/zero"), 10).unwrap_err();
        assert!(e.to_string().contains("character device"), "{e}");
        let link = dir.path().join("zero");
        std::os::unix::fs::symlink("/dev/zero", &link).unwrap();
        assert!(matches!(
            read_input_bytes(&link, 10),
            Err(PathError::NotRegular { .. })
        ));
    }

    #[test]
    fn outputs_are_new_paths_or_regular_files() {
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("a.png");
        assert!(check_output(&f).is_ok());
        std::fs::write(&f, "x").unwrap();
        assert!(check_output(&f).is_ok());
        assert!(check_output(dir.path()).is_err());
        assert!(check_output(Path::new("/dev/null")).is_err());
        #[cfg(unix)]
        {
            let l = dir.path().join("link.png");
            std::os::unix::fs::symlink(&f, &l).unwrap();
            assert!(matches!(check_output(&l), Err(PathError::Symlink { .. })));
        }
    }
}
