//! Byte pipes for the serial link: a pseudo-terminal pair for the emulator
//! (so the host opens a real tty path, exactly as it would a USB-serial
//! adapter, and no port is mocked), raw mode for any tty, and the one small
//! trait both ends read and write through.
//!
//! The emulator keeps the master end and also holds the slave open itself:
//! without that, every moment no host has the slave open makes the master
//! report hang-up (EIO), and a host reconnecting would race the emulator's
//! reads. With it, the pty lives as long as the emulator does, the way a
//! device's UART does.

use std::io;
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd, RawFd};
use std::time::Duration;
use thiserror::Error;

#[derive(Debug, Error)]
pub enum PtyError {
    #[error("{call} failed: {source}")]
    Sys {
        call: &'static str,
        source: io::Error,
    },
}

fn sys(call: &'static str) -> PtyError {
    PtyError::Sys {
        call,
        source: io::Error::last_os_error(),
    }
}

/// Put a tty into raw mode: no echo, no line editing, no signals, no
/// translation of CR/LF or of 0x00, 8 data bits, reads return what is there.
pub fn set_raw(fd: RawFd) -> Result<(), PtyError> {
    // SAFETY: termios is plain data; tcgetattr fills it for a valid fd.
    unsafe {
        let mut t: libc::termios = std::mem::zeroed();
        if libc::tcgetattr(fd, &mut t) != 0 {
            return Err(sys("tcgetattr"));
        }
        libc::cfmakeraw(&mut t);
        t.c_cc[libc::VMIN] = 1;
        t.c_cc[libc::VTIME] = 0;
        if libc::tcsetattr(fd, libc::TCSANOW, &t) != 0 {
            return Err(sys("tcsetattr"));
        }
    }
    Ok(())
}

/// A pseudo-terminal pair: the master (the emulated device's UART) and the
/// slave path the host opens.
pub struct Pty {
    master: OwnedFd,
    /// Held open so the pty never hangs up between host sessions.
    _slave: OwnedFd,
    path: String,
}

impl Pty {
    pub fn open() -> Result<Pty, PtyError> {
        // SAFETY: plain libc calls on the fd they return; every result is
        // checked before the fd is used, and each fd is owned exactly once.
        unsafe {
            let m = libc::posix_openpt(libc::O_RDWR | libc::O_NOCTTY | libc::O_CLOEXEC);
            if m < 0 {
                return Err(sys("posix_openpt"));
            }
            let master = OwnedFd::from_raw_fd(m);
            if libc::grantpt(m) != 0 {
                return Err(sys("grantpt"));
            }
            if libc::unlockpt(m) != 0 {
                return Err(sys("unlockpt"));
            }
            let mut buf = [0 as libc::c_char; 128];
            if libc::ptsname_r(m, buf.as_mut_ptr(), buf.len()) != 0 {
                return Err(sys("ptsname_r"));
            }
            let path = std::ffi::CStr::from_ptr(buf.as_ptr())
                .to_string_lossy()
                .into_owned();
            let s = libc::open(
                buf.as_ptr(),
                libc::O_RDWR | libc::O_NOCTTY | libc::O_CLOEXEC,
            );
            if s < 0 {
                return Err(sys("open (pty slave)"));
            }
            let slave = OwnedFd::from_raw_fd(s);
            set_raw(s)?;
            set_raw(m)?;
            Ok(Pty {
                master,
                _slave: slave,
                path,
            })
        }
    }

    /// The path the host opens (e.g. /dev/pts/7).
    pub fn path(&self) -> &str {
        &self.path
    }

    /// The master end as a byte pipe.
    pub fn master(&self) -> Result<FdPort, PtyError> {
        let fd = self.master.try_clone().map_err(|source| PtyError::Sys {
            call: "dup",
            source,
        })?;
        Ok(FdPort { fd })
    }
}

/// One end of a byte link, readable with a timeout.
pub trait BytePort: Send {
    /// Read what is available, waiting at most `timeout`; Ok(0) on timeout.
    fn read_timeout(&mut self, buf: &mut [u8], timeout: Duration) -> io::Result<usize>;
    fn write_all_bytes(&mut self, bytes: &[u8]) -> io::Result<()>;
    /// A second handle to the same port (one thread reads, another writes).
    fn try_clone_port(&self) -> io::Result<Box<dyn BytePort>>;
}

/// How long [`FdPort`]'s writes wait for room before giving up.
pub const WRITE_WAIT: Duration = Duration::from_millis(200);

/// A raw file descriptor (a pty master, or a tty opened as a file).
pub struct FdPort {
    fd: OwnedFd,
}

impl FdPort {
    /// Open a tty path as a file in raw mode (the fallback for ports the
    /// serialport crate cannot configure).
    pub fn open_path(path: &str) -> Result<FdPort, PtyError> {
        let c = std::ffi::CString::new(path).map_err(|_| PtyError::Sys {
            call: "open",
            source: io::Error::new(io::ErrorKind::InvalidInput, "path contains a NUL byte"),
        })?;
        // SAFETY: a checked open; the fd is owned once.
        let fd = unsafe {
            let fd = libc::open(c.as_ptr(), libc::O_RDWR | libc::O_NOCTTY | libc::O_CLOEXEC);
            if fd < 0 {
                return Err(sys("open"));
            }
            OwnedFd::from_raw_fd(fd)
        };
        set_raw(fd.as_raw_fd())?;
        Ok(FdPort { fd })
    }
}

impl BytePort for FdPort {
    fn read_timeout(&mut self, buf: &mut [u8], timeout: Duration) -> io::Result<usize> {
        let mut p = libc::pollfd {
            fd: self.fd.as_raw_fd(),
            events: libc::POLLIN,
            revents: 0,
        };
        let ms = timeout.as_millis().min(i32::MAX as u128) as i32;
        // SAFETY: one valid pollfd.
        let r = unsafe { libc::poll(&mut p, 1, ms) };
        if r < 0 {
            let e = io::Error::last_os_error();
            if e.kind() == io::ErrorKind::Interrupted {
                return Ok(0);
            }
            return Err(e);
        }
        if r == 0 {
            return Ok(0);
        }
        // SAFETY: reading into a live buffer of its own length.
        let n = unsafe { libc::read(self.fd.as_raw_fd(), buf.as_mut_ptr().cast(), buf.len()) };
        if n < 0 {
            let e = io::Error::last_os_error();
            if matches!(
                e.kind(),
                io::ErrorKind::Interrupted | io::ErrorKind::WouldBlock
            ) {
                return Ok(0);
            }
            return Err(e);
        }
        Ok(n as usize)
    }

    /// Waits at most [`WRITE_WAIT`] for room at each step: a pty whose
    /// other end is held open but not read (the emulator keeps its slave
    /// open between host sessions) fills and would block a plain write for
    /// ever; it times out instead (`TimedOut`), the rest unwritten.
    fn write_all_bytes(&mut self, mut bytes: &[u8]) -> io::Result<()> {
        while !bytes.is_empty() {
            let mut p = libc::pollfd {
                fd: self.fd.as_raw_fd(),
                events: libc::POLLOUT,
                revents: 0,
            };
            let ms = WRITE_WAIT.as_millis() as i32;
            // SAFETY: one valid pollfd.
            let r = unsafe { libc::poll(&mut p, 1, ms) };
            if r < 0 {
                let e = io::Error::last_os_error();
                if e.kind() == io::ErrorKind::Interrupted {
                    continue;
                }
                return Err(e);
            }
            if r == 0 || p.revents & libc::POLLOUT == 0 {
                return Err(io::Error::new(
                    io::ErrorKind::TimedOut,
                    format!(
                        "the port took no bytes for {} ms ({} unwritten): the other end is not reading",
                        ms,
                        bytes.len()
                    ),
                ));
            }
            // SAFETY: writing from a live slice of its own length.
            let n = unsafe { libc::write(self.fd.as_raw_fd(), bytes.as_ptr().cast(), bytes.len()) };
            if n < 0 {
                let e = io::Error::last_os_error();
                if e.kind() == io::ErrorKind::Interrupted {
                    continue;
                }
                return Err(e);
            }
            bytes = &bytes[n as usize..];
        }
        Ok(())
    }

    fn try_clone_port(&self) -> io::Result<Box<dyn BytePort>> {
        Ok(Box::new(FdPort {
            fd: self.fd.try_clone()?,
        }))
    }
}

/// A port opened through the `serialport` crate (real adapters, and ptys).
pub struct SerialPortIo {
    port: Box<dyn serialport::SerialPort>,
}

impl SerialPortIo {
    pub fn open(path: &str, baud: u32) -> serialport::Result<SerialPortIo> {
        let port = serialport::new(path, baud)
            .timeout(Duration::from_millis(5))
            .open()?;
        Ok(SerialPortIo { port })
    }
}

impl BytePort for SerialPortIo {
    fn read_timeout(&mut self, buf: &mut [u8], timeout: Duration) -> io::Result<usize> {
        let _ = self.port.set_timeout(timeout);
        match self.port.read(buf) {
            Ok(n) => Ok(n),
            Err(e) if e.kind() == io::ErrorKind::TimedOut => Ok(0),
            Err(e) if e.kind() == io::ErrorKind::Interrupted => Ok(0),
            Err(e) => Err(e),
        }
    }

    fn write_all_bytes(&mut self, bytes: &[u8]) -> io::Result<()> {
        use std::io::Write;
        self.port.write_all(bytes)?;
        Ok(())
    }

    fn try_clone_port(&self) -> io::Result<Box<dyn BytePort>> {
        let port = self.port.try_clone().map_err(io::Error::other)?;
        Ok(Box::new(SerialPortIo { port }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The emulator holds its pty's slave open between host sessions:
    /// with no host reading, the pty fills, and a write must give up
    /// rather than block the emulator's writer (and its shutdown) for ever.
    #[test]
    fn a_write_to_a_pty_nobody_reads_times_out_instead_of_blocking() {
        let pty = Pty::open().unwrap();
        let mut m = pty.master().unwrap();
        let chunk = [0x55u8; 1024];
        let mut written = 0usize;
        let err = loop {
            match m.write_all_bytes(&chunk) {
                Ok(()) => written += chunk.len(),
                Err(e) => break e,
            }
            assert!(written < 64 << 20, "64 MiB went into a pty nobody reads");
        };
        assert_eq!(err.kind(), io::ErrorKind::TimedOut, "{err}");
        assert!(err.to_string().contains("not reading"), "{err}");
        assert!(written > 0, "not even the first kilobyte went in");
    }
}
