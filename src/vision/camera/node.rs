//! Why a camera device node does not open, from the `errno` of an
//! `open(2)` on it.

use crate::vision::VisionError;
use std::path::Path;

/// Why a camera device node does not open.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OpenFault {
    NotFound,
    PermissionDenied,
    Busy,
    Other(i32),
}

/// Classify an `errno` from `open(2)` / `VIDIOC_STREAMON` on a video node.
pub fn classify_errno(errno: i32) -> OpenFault {
    match errno {
        libc::ENOENT | libc::ENODEV | libc::ENXIO => OpenFault::NotFound,
        libc::EACCES | libc::EPERM => OpenFault::PermissionDenied,
        libc::EBUSY => OpenFault::Busy,
        e => OpenFault::Other(e),
    }
}

/// The typed error for a fault on `device`.
pub fn fault_error(device: &str, fault: OpenFault) -> VisionError {
    match fault {
        OpenFault::NotFound => VisionError::CameraNotFound {
            device: device.into(),
        },
        OpenFault::PermissionDenied => VisionError::CameraPermission {
            device: device.into(),
        },
        OpenFault::Busy => VisionError::CameraBusy {
            device: device.into(),
        },
        OpenFault::Other(e) => VisionError::CameraOpen {
            device: device.into(),
            reason: std::io::Error::from_raw_os_error(e).to_string(),
        },
    }
}

/// Check a device node before OpenCV opens it: it exists, `access()` says
/// this user may read and write it, and `open(2)` succeeds (a node another
/// process holds exclusively fails with EBUSY).
pub fn probe_node(node: &Path) -> Result<(), OpenFault> {
    use std::os::unix::ffi::OsStrExt;
    let Ok(c) = std::ffi::CString::new(node.as_os_str().as_bytes()) else {
        return Err(OpenFault::NotFound);
    };
    // SAFETY: access() and open() read a NUL-terminated path; the
    // descriptor is closed before returning.
    unsafe {
        if libc::access(c.as_ptr(), libc::F_OK) != 0 {
            return Err(classify_errno(errno()));
        }
        if libc::access(c.as_ptr(), libc::R_OK | libc::W_OK) != 0 {
            return Err(classify_errno(errno()));
        }
        let fd = libc::open(
            c.as_ptr(),
            libc::O_RDWR | libc::O_NONBLOCK | libc::O_CLOEXEC,
        );
        if fd < 0 {
            return Err(classify_errno(errno()));
        }
        libc::close(fd);
    }
    Ok(())
}

pub(super) fn errno() -> i32 {
    std::io::Error::last_os_error().raw_os_error().unwrap_or(0)
}

/// The device node of a camera named `/dev/videoN` or `camera:N`, and N.
pub fn camera_node(device: &str) -> Option<(i32, std::path::PathBuf)> {
    let n: i32 = device
        .strip_prefix("/dev/video")
        .or_else(|| device.strip_prefix("camera:"))
        .unwrap_or(device)
        .parse()
        .ok()
        .filter(|n| *n >= 0)?;
    Some((n, format!("/dev/video{n}").into()))
}
