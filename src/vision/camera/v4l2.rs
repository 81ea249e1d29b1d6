//! A V4L2 mode listing through the VIDIOC_ENUM_FMT / ENUM_FRAMESIZES /
//! ENUM_FRAMEINTERVALS ioctls, for `doctor`.

use super::node::errno;
use super::{classify_errno, fmt_num, fourcc_string, OpenFault};
use serde::Serialize;
use std::path::Path;

// ------------------------------------------------------------ V4L2 modes ---

const IOC_WRITE: u32 = 1;
const IOC_READ: u32 = 2;

/// Linux's `_IOC(dir, type, nr, size)`.
pub const fn ioc(dir: u32, ty: u8, nr: u8, size: usize) -> u32 {
    (dir << 30) | ((size as u32) << 16) | ((ty as u32) << 8) | nr as u32
}

#[repr(C)]
struct V4l2Capability {
    driver: [u8; 16],
    card: [u8; 32],
    bus_info: [u8; 32],
    version: u32,
    capabilities: u32,
    device_caps: u32,
    reserved: [u32; 3],
}

#[repr(C)]
struct V4l2FmtDesc {
    index: u32,
    typ: u32,
    flags: u32,
    description: [u8; 32],
    pixelformat: u32,
    mbus_code: u32,
    reserved: [u32; 3],
}

#[repr(C)]
struct V4l2FrmSizeEnum {
    index: u32,
    pixel_format: u32,
    typ: u32,
    /// discrete: width, height; stepwise: min_w, max_w, step_w, min_h, max_h, step_h.
    u: [u32; 6],
    reserved: [u32; 2],
}

#[repr(C)]
struct V4l2FrmIvalEnum {
    index: u32,
    pixel_format: u32,
    width: u32,
    height: u32,
    typ: u32,
    /// discrete: numerator, denominator; stepwise: min, max, step fractions.
    u: [u32; 6],
    reserved: [u32; 2],
}

pub const VIDIOC_QUERYCAP: u32 = ioc(IOC_READ, b'V', 0, std::mem::size_of::<V4l2Capability>());
pub const VIDIOC_ENUM_FMT: u32 = ioc(
    IOC_READ | IOC_WRITE,
    b'V',
    2,
    std::mem::size_of::<V4l2FmtDesc>(),
);
pub const VIDIOC_ENUM_FRAMESIZES: u32 = ioc(
    IOC_READ | IOC_WRITE,
    b'V',
    74,
    std::mem::size_of::<V4l2FrmSizeEnum>(),
);
pub const VIDIOC_ENUM_FRAMEINTERVALS: u32 = ioc(
    IOC_READ | IOC_WRITE,
    b'V',
    75,
    std::mem::size_of::<V4l2FrmIvalEnum>(),
);
const V4L2_BUF_TYPE_VIDEO_CAPTURE: u32 = 1;
const V4L2_CAP_VIDEO_CAPTURE: u32 = 1;
const V4L2_CAP_DEVICE_CAPS: u32 = 0x8000_0000;
const V4L2_FRMSIZE_TYPE_DISCRETE: u32 = 1;
const V4L2_FRMIVAL_TYPE_DISCRETE: u32 = 1;

/// One frame size of a format, with its frame rates where discrete.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FrameSize {
    /// `640x480`, or `160-1920x120-1080` for a stepwise range.
    pub size: String,
    pub frame_rates_hz: Vec<f64>,
}

/// One pixel format a camera offers.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FormatModes {
    pub fourcc: String,
    pub description: String,
    pub sizes: Vec<FrameSize>,
}

/// A V4L2 node and what it offers.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CameraModes {
    pub node: String,
    pub card: String,
    /// Whether the node captures video (a webcam's second node is metadata).
    pub capture: bool,
    pub formats: Vec<FormatModes>,
}

fn c_str(b: &[u8]) -> String {
    let end = b.iter().position(|c| *c == 0).unwrap_or(b.len());
    String::from_utf8_lossy(&b[..end]).into_owned()
}

/// A format's list as one line: `MJPG 640x480@30,15 320x240@30; YUYV ...`.
pub fn modes_line(formats: &[FormatModes]) -> String {
    formats
        .iter()
        .map(|f| {
            let sizes: Vec<String> = f
                .sizes
                .iter()
                .map(|s| {
                    if s.frame_rates_hz.is_empty() {
                        s.size.clone()
                    } else {
                        let r: Vec<String> = s.frame_rates_hz.iter().map(|r| fmt_num(*r)).collect();
                        format!("{}@{}", s.size, r.join(","))
                    }
                })
                .collect();
            format!("{} {}", f.fourcc, sizes.join(" "))
        })
        .collect::<Vec<_>>()
        .join("; ")
}

/// The frame rate of a discrete interval numerator/denominator, Hz.
pub fn interval_rate_hz(numerator: u32, denominator: u32) -> Option<f64> {
    (numerator > 0).then(|| f64::from(denominator) / f64::from(numerator))
}

/// Enumerate a V4L2 node's formats, sizes and rates through its ioctls.
pub fn enumerate_modes(node: &Path) -> Result<CameraModes, OpenFault> {
    use std::os::unix::ffi::OsStrExt;
    let c = std::ffi::CString::new(node.as_os_str().as_bytes()).map_err(|_| OpenFault::NotFound)?;
    // SAFETY: the ioctls write into the #[repr(C)] structs sized as the
    // kernel's (the request numbers encode the sizes); the descriptor is
    // closed on every path.
    unsafe {
        let fd = libc::open(
            c.as_ptr(),
            libc::O_RDWR | libc::O_NONBLOCK | libc::O_CLOEXEC,
        );
        if fd < 0 {
            return Err(classify_errno(errno()));
        }
        let mut cap: V4l2Capability = std::mem::zeroed();
        let mut modes = CameraModes {
            node: node.display().to_string(),
            card: String::new(),
            capture: false,
            formats: Vec::new(),
        };
        if libc::ioctl(fd, VIDIOC_QUERYCAP as _, &mut cap) == 0 {
            modes.card = c_str(&cap.card);
            let caps = if cap.capabilities & V4L2_CAP_DEVICE_CAPS != 0 {
                cap.device_caps
            } else {
                cap.capabilities
            };
            modes.capture = caps & V4L2_CAP_VIDEO_CAPTURE != 0;
        }
        for fi in 0..64u32 {
            let mut fd_desc: V4l2FmtDesc = std::mem::zeroed();
            fd_desc.index = fi;
            fd_desc.typ = V4L2_BUF_TYPE_VIDEO_CAPTURE;
            if libc::ioctl(fd, VIDIOC_ENUM_FMT as _, &mut fd_desc) != 0 {
                break;
            }
            let mut f = FormatModes {
                fourcc: fourcc_string(fd_desc.pixelformat).unwrap_or_else(|| "?".into()),
                description: c_str(&fd_desc.description),
                sizes: Vec::new(),
            };
            for si in 0..64u32 {
                let mut fs: V4l2FrmSizeEnum = std::mem::zeroed();
                fs.index = si;
                fs.pixel_format = fd_desc.pixelformat;
                if libc::ioctl(fd, VIDIOC_ENUM_FRAMESIZES as _, &mut fs) != 0 {
                    break;
                }
                if fs.typ != V4L2_FRMSIZE_TYPE_DISCRETE {
                    f.sizes.push(FrameSize {
                        size: format!("{}-{}x{}-{}", fs.u[0], fs.u[1], fs.u[3], fs.u[4]),
                        frame_rates_hz: Vec::new(),
                    });
                    break;
                }
                let (w, h) = (fs.u[0], fs.u[1]);
                let mut rates = Vec::new();
                for ii in 0..32u32 {
                    let mut iv: V4l2FrmIvalEnum = std::mem::zeroed();
                    iv.index = ii;
                    iv.pixel_format = fd_desc.pixelformat;
                    iv.width = w;
                    iv.height = h;
                    if libc::ioctl(fd, VIDIOC_ENUM_FRAMEINTERVALS as _, &mut iv) != 0
                        || iv.typ != V4L2_FRMIVAL_TYPE_DISCRETE
                    {
                        break;
                    }
                    if let Some(r) = interval_rate_hz(iv.u[0], iv.u[1]) {
                        rates.push(r);
                    }
                }
                f.sizes.push(FrameSize {
                    size: format!("{w}x{h}"),
                    frame_rates_hz: rates,
                });
            }
            modes.formats.push(f);
        }
        libc::close(fd);
        Ok(modes)
    }
}
