//! The real webcam's pure parts: what is requested through OpenCV's capture
//! properties and what the camera granted (read back), the capture buffer
//! policy (a one-frame driver queue, or grab-drain where the backend keeps
//! its own depth), where each frame's time comes from (the driver's buffer
//! timestamp, or arrival minus the calibrated latency), why a device node
//! does not open (from the `errno` of an `open(2)` on it), and a V4L2 mode
//! listing through the VIDIOC_ENUM_FMT / ENUM_FRAMESIZES / ENUM_FRAMEINTERVALS
//! ioctls for `doctor`.

mod node;
#[cfg(test)]
mod tests;
mod v4l2;

pub use node::{camera_node, classify_errno, fault_error, probe_node, OpenFault};
pub use v4l2::{
    enumerate_modes, interval_rate_hz, ioc, modes_line, CameraModes, FormatModes, FrameSize,
    VIDIOC_ENUM_FMT, VIDIOC_ENUM_FRAMEINTERVALS, VIDIOC_ENUM_FRAMESIZES, VIDIOC_QUERYCAP,
};

use serde::{Deserialize, Serialize};

/// What is asked of a webcam (from the profile's `[camera]` section).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CameraRequest {
    pub width_px: u32,
    pub height_px: u32,
    pub frame_rate_hz: f64,
    /// A fixed exposure, or `None` to leave the camera's automatic one.
    pub exposure_s: Option<f64>,
    /// Four-character pixel format (`MJPG`, `YUYV`), or `None` for the camera's own.
    pub pixel_format: Option<String>,
    /// Frames the driver may queue (1: always the newest).
    pub buffer_frames: u32,
    /// How long to wait for a frame before giving up.
    pub timeout_s: f64,
    /// Capture-to-host latency, subtracted from arrival times when the
    /// driver gives no timestamp.
    pub latency_s: f64,
}

impl CameraRequest {
    /// The profile's requests (a timeout of 5 s for the first frame).
    pub fn from_profile(c: &crate::profile::Camera) -> Self {
        Self {
            width_px: c.width_px,
            height_px: c.height_px,
            frame_rate_hz: c.frame_rate_hz,
            exposure_s: c.request_fixed_exposure.then_some(c.exposure_s),
            pixel_format: match c.pixel_format.trim() {
                "" | "auto" => None,
                f => Some(f.to_ascii_uppercase()),
            },
            buffer_frames: c.buffer_frames.max(1),
            timeout_s: 5.0,
            latency_s: c.latency_s,
        }
    }
}

/// A pixel format as its four characters packed little-endian (V4L2 and OpenCV's FOURCC).
pub fn fourcc_code(s: &str) -> Option<u32> {
    let b = s.as_bytes();
    if b.len() != 4 || !b.iter().all(|c| c.is_ascii_graphic() || *c == b' ') {
        return None;
    }
    Some(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
}

/// A FOURCC code as its four characters (`None` for zero or non-printable).
pub fn fourcc_string(code: u32) -> Option<String> {
    let b = code.to_le_bytes();
    (code != 0 && b.iter().all(|c| c.is_ascii_graphic() || *c == b' '))
        .then(|| String::from_utf8_lossy(&b).trim_end().to_string())
}

/// V4L2's exposure unit through OpenCV's `CAP_PROP_EXPOSURE` on the V4L2
/// backend: `V4L2_CID_EXPOSURE_ABSOLUTE`, in 100 µs steps.
pub const V4L2_EXPOSURE_UNIT_S: f64 = 100e-6;

/// What one property was asked and what the camera reports back.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PropertyGrant {
    pub property: &'static str,
    pub requested: String,
    pub granted: String,
    /// Whether the camera gave what was asked (within rounding).
    pub matched: bool,
}

/// The camera's replies to the requests, read back after setting them
/// (`None`: the backend does not report that property).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Readback {
    pub width_px: Option<f64>,
    pub height_px: Option<f64>,
    pub frame_rate_hz: Option<f64>,
    /// `CAP_PROP_FOURCC`.
    pub fourcc: Option<f64>,
    /// `CAP_PROP_EXPOSURE` (V4L2 units of 100 µs).
    pub exposure_raw: Option<f64>,
    /// `CAP_PROP_BUFFERSIZE`.
    pub buffer_frames: Option<f64>,
    /// Whether `set(CAP_PROP_BUFFERSIZE, n)` was accepted.
    pub buffer_set_ok: bool,
}

/// A reading a backend gives for a property it does not know is 0 or −1.
fn known(v: Option<f64>) -> Option<f64> {
    v.filter(|x| x.is_finite() && *x > 0.0)
}

/// How the newest frame is kept newest.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(tag = "policy", rename_all = "snake_case")]
pub enum BufferPolicy {
    /// The driver queues at most `frames` (`CAP_PROP_BUFFERSIZE` accepted).
    Shallow { frames: u32 },
    /// The backend keeps a deeper queue: a grab that returns much sooner
    /// than a frame period took a queued (stale) frame, so grab again, up to
    /// `max_drain` times, before retrieving.
    GrabDrain { max_drain: u32 },
}

/// Grab-drain's bound when the backend does not say its depth (V4L2's
/// default queue in OpenCV is 4 buffers).
pub const DEFAULT_DRAIN_FRAMES: u32 = 4;

impl BufferPolicy {
    /// From what the camera said after `set(CAP_PROP_BUFFERSIZE, requested)`.
    pub fn from_readback(requested: u32, set_ok: bool, readback: Option<f64>) -> Self {
        let requested = requested.max(1);
        match known(readback) {
            Some(n) if set_ok && n.round() as u32 <= requested => Self::Shallow {
                frames: n.round() as u32,
            },
            Some(n) => Self::GrabDrain {
                max_drain: (n.round() as u32).saturating_sub(1).clamp(1, 64),
            },
            None => Self::GrabDrain {
                max_drain: DEFAULT_DRAIN_FRAMES - 1,
            },
        }
    }

    /// Whether to grab again: the last grab returned within a quarter
    /// period, so it took a frame the driver already had queued.
    pub fn should_drain(&self, grab_s: f64, period_s: f64, drained: u32) -> bool {
        match *self {
            Self::Shallow { .. } => false,
            Self::GrabDrain { max_drain } => drained < max_drain && grab_s < 0.25 * period_s,
        }
    }
}

/// Where the frames' times come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum StampSource {
    /// The driver's buffer timestamp (`CAP_PROP_POS_MSEC`, CLOCK_MONOTONIC).
    Driver,
    /// Arrival on the host minus the calibrated latency.
    ArrivalMinusLatency,
}

/// The largest gap between a driver timestamp and the frame's arrival that
/// is believed, s (beyond it the stamp is from another clock).
pub const MAX_DRIVER_AGE_S: f64 = 1.0;

/// One frame's time on the source's clock (seconds since it opened): the
/// driver's stamp (ms on CLOCK_MONOTONIC, converted with the clock's value
/// when the source opened) when it is plausible — not after the arrival and
/// at most [`MAX_DRIVER_AGE_S`] before it — else arrival minus latency.
pub fn frame_time_s(
    driver_ms: Option<f64>,
    arrival_s: f64,
    epoch_monotonic_s: f64,
    latency_s: f64,
) -> (f64, StampSource) {
    if let Some(ms) = driver_ms.filter(|m| m.is_finite() && *m > 0.0) {
        let t = ms * 1e-3 - epoch_monotonic_s;
        let age = arrival_s - t;
        if (0.0..=MAX_DRIVER_AGE_S).contains(&age) {
            return (t, StampSource::Driver);
        }
    }
    (arrival_s - latency_s, StampSource::ArrivalMinusLatency)
}

/// Reads of the clock pair in [`realtime_minus_monotonic_s`]: the one
/// bracketed most tightly is kept.
const CLOCK_PAIR_READS: usize = 5;

/// CLOCK_REALTIME less CLOCK_MONOTONIC now, s: what turns a file's time
/// (kept in CLOCK_REALTIME) into the monotonic clock frames are stamped on.
///
/// The two clocks cannot be read at once. A thread preempted between the
/// two reads (a busy machine, a camera writer beside it) would put the
/// whole preemption, milliseconds, into the difference and so into every
/// stamp converted with it. So the realtime read is bracketed by two
/// monotonic reads, a few times, and the tightest bracket's midpoint is
/// used: its error is at most half that bracket (microseconds).
pub fn realtime_minus_monotonic_s() -> f64 {
    let mut best = (f64::INFINITY, 0.0);
    for _ in 0..CLOCK_PAIR_READS {
        let before_s = monotonic_now_s();
        let real_s = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0.0, |d| d.as_secs_f64());
        let after_s = monotonic_now_s();
        let bracket_s = after_s - before_s;
        if bracket_s < best.0 {
            best = (bracket_s, real_s - 0.5 * (before_s + after_s));
        }
    }
    best.1
}

/// CLOCK_MONOTONIC now, s (the clock V4L2 stamps buffers with).
pub fn monotonic_now_s() -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes one timespec.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
}

/// What the camera granted, as reported by `vision` and its run manifest.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CameraGrant {
    pub device: String,
    pub properties: Vec<PropertyGrant>,
    pub buffer: BufferPolicy,
    /// The frame rate frames are stamped and paced at (the granted one, or
    /// the requested one if the camera does not say).
    pub frame_rate_hz: f64,
    /// Timestamps: filled in from the first frame.
    pub timestamps: Option<StampSource>,
}

fn fmt_num(v: f64) -> String {
    if (v - v.round()).abs() < 1e-9 {
        format!("{}", v.round() as i64)
    } else {
        format!("{v:.3}")
    }
}

impl CameraGrant {
    /// Compare the requests with what the camera read back.
    pub fn from_readback(device: &str, req: &CameraRequest, rb: &Readback) -> Self {
        let unknown = || "not reported".to_string();
        let num = |property: &'static str, asked: f64, got: Option<f64>, tol: f64| {
            let got = known(got);
            PropertyGrant {
                property,
                requested: fmt_num(asked),
                granted: got.map(fmt_num).unwrap_or_else(unknown),
                matched: got.is_some_and(|g| (g - asked).abs() <= tol),
            }
        };
        let mut properties = vec![
            num("width_px", f64::from(req.width_px), rb.width_px, 0.5),
            num("height_px", f64::from(req.height_px), rb.height_px, 0.5),
            num(
                "frame_rate_hz",
                req.frame_rate_hz,
                rb.frame_rate_hz,
                0.01 * req.frame_rate_hz,
            ),
        ];
        if let Some(f) = &req.pixel_format {
            let got = known(rb.fourcc).and_then(|c| fourcc_string(c as u32));
            properties.push(PropertyGrant {
                property: "pixel_format",
                requested: f.clone(),
                granted: got.clone().unwrap_or_else(unknown),
                matched: got.as_deref() == Some(f.as_str()),
            });
        }
        if let Some(e) = req.exposure_s {
            let got = known(rb.exposure_raw).map(|r| r * V4L2_EXPOSURE_UNIT_S);
            properties.push(PropertyGrant {
                property: "exposure_s",
                requested: format!("{e:.4}"),
                granted: got.map(|g| format!("{g:.4}")).unwrap_or_else(unknown),
                matched: got.is_some_and(|g| (g - e).abs() <= V4L2_EXPOSURE_UNIT_S),
            });
        }
        let buffer =
            BufferPolicy::from_readback(req.buffer_frames, rb.buffer_set_ok, rb.buffer_frames);
        properties.push(num(
            "buffer_frames",
            f64::from(req.buffer_frames),
            rb.buffer_frames,
            0.5,
        ));
        let frame_rate_hz = known(rb.frame_rate_hz)
            .filter(|f| *f < 10_000.0)
            .unwrap_or(req.frame_rate_hz);
        Self {
            device: device.into(),
            properties,
            buffer,
            frame_rate_hz,
            timestamps: None,
        }
    }

    /// One line per property, for the text output.
    pub fn text(&self) -> String {
        let mut s = format!("camera {} granted:", self.device);
        for p in &self.properties {
            s.push_str(&format!(
                "\n  {:<14} requested {:<8} granted {}{}",
                p.property,
                p.requested,
                p.granted,
                if p.matched { "" } else { "  (differs)" }
            ));
        }
        s.push_str(&format!(
            "\n  buffer         {}",
            match self.buffer {
                BufferPolicy::Shallow { frames } =>
                    format!("driver queue of {frames} (newest frame)"),
                BufferPolicy::GrabDrain { max_drain } => format!(
                    "backend keeps its own queue: grab-drain up to {max_drain} stale frames"
                ),
            }
        ));
        s.push_str(&format!(
            "\n  timestamps     {}",
            match self.timestamps {
                Some(StampSource::Driver) => "the driver's buffer timestamps",
                Some(StampSource::ArrivalMinusLatency) => "arrival minus camera.latency_s",
                None => "the driver's buffer timestamps where given, else arrival minus camera.latency_s",
            }
        ));
        s
    }
}
