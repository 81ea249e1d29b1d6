//! Frame sources behind one trait: a V4L2 webcam (through OpenCV
//! `VideoCapture` in the capture helper, with a reader thread where the
//! newest frame wins so the pipeline never works on a stale frame, stamped
//! at capture), a video file (decoded in the same helper), and a folder of
//! images (sorted by name) with an optional timestamps CSV.
//! The simulated camera (`sim_camera`) implements the same trait.

use super::{Frame, VisionError};
use opencv::core::Mat;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

/// Something that produces frames, one at a time.
pub trait FrameSource: Send {
    /// The next frame, `Ok(None)` at the end of the source.
    fn next_frame(&mut self) -> Result<Option<Frame>, VisionError>;
    /// The source's nominal frame period, when it has one.
    fn nominal_period_s(&self) -> Option<f64>;
    /// A short description for messages and the console.
    fn describe(&self) -> String;
    /// Frames the source itself had to drop (a camera whose consumer was
    /// slower than the camera); zero for file sources.
    fn dropped_frames(&self) -> u64 {
        0
    }
    /// The size of the source's frames, px, when it is known before one is
    /// read (a folder's first file's header, a video's stream).
    fn frame_size_px(&self) -> Option<(u32, u32)> {
        None
    }
    /// What frame `index` was read from, for messages (a folder's file name).
    fn frame_label(&self, _index: u64) -> Option<String> {
        None
    }
    /// A webcam's granted settings (what it was asked and what it read back).
    fn camera_grant(&self) -> Option<super::camera::CameraGrant> {
        None
    }
    /// A webcam's source of the latest frame's time (the driver's stamp, or
    /// arrival minus the calibrated latency); `None` for other sources and
    /// before the first frame.
    fn stamp_source(&self) -> Option<super::camera::StampSource> {
        None
    }
}

const IMAGE_EXTENSIONS: [&str; 8] = ["png", "jpg", "jpeg", "bmp", "tif", "tiff", "ppm", "pgm"];

fn io_error(path: &Path, e: std::io::Error) -> VisionError {
    if e.kind() == std::io::ErrorKind::NotFound {
        VisionError::NotFound { path: path.into() }
    } else {
        VisionError::Unreadable {
            path: path.into(),
            reason: e.to_string(),
        }
    }
}

/// The image files of a folder, sorted by name.
pub fn list_images(dir: &Path) -> Result<Vec<PathBuf>, VisionError> {
    let rd = std::fs::read_dir(dir).map_err(|e| io_error(dir, e))?;
    let mut files = Vec::new();
    for entry in rd {
        let entry = entry.map_err(|e| io_error(dir, e))?;
        let p = entry.path();
        let is_image = p
            .extension()
            .and_then(|e| e.to_str())
            .is_some_and(|e| IMAGE_EXTENSIONS.contains(&e.to_ascii_lowercase().as_str()));
        if is_image && p.is_file() {
            files.push(p);
        }
    }
    if files.is_empty() {
        return Err(VisionError::EmptyFolder { path: dir.into() });
    }
    files.sort_by(|a, b| a.file_name().cmp(&b.file_name()));
    Ok(files)
}

/// Read an image file as 8-bit BGR, its header checked before it is
/// decoded (footage read offline: any size a camera has; see
/// [`super::frame_file::read_frame`]).
pub fn read_image(path: &Path) -> Result<Mat, VisionError> {
    super::frame_file::read_frame(path, &super::frame_file::FrameRule::default())
}

/// The largest |frame time| in a timestamps CSV, s (a Unix time in seconds fits).
pub const MAX_TIMESTAMP_S: f64 = 1e10;
/// The shortest interval between two frames' times, s (a 1 MHz camera).
pub const MIN_FRAME_INTERVAL_S: f64 = 1e-6;

/// One row of a timestamps CSV.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TimestampRow {
    pub frame: u64,
    pub t_s: f64,
    /// Line in the file (the header is line 1).
    pub line: u64,
}

/// The largest timestamps CSV read, bytes (a few million frames).
pub const MAX_TIMESTAMPS_BYTES: u64 = 128 << 20;

/// Parse a timestamps CSV: header `frame,t_s`, then one row per frame.
/// Every error names its line. Frames must be unique and their times
/// increase with the frame number. Rows come back sorted by frame.
pub fn read_timestamps(path: &Path) -> Result<Vec<TimestampRow>, VisionError> {
    let text =
        crate::inputs::read_config_file(path, MAX_TIMESTAMPS_BYTES).map_err(|e| match e {
            crate::inputs::PathError::NotFound { .. } => {
                VisionError::NotFound { path: path.into() }
            }
            other => VisionError::Unreadable {
                path: path.into(),
                reason: other.reason(),
            },
        })?;
    let err = |line: u64, message: String| VisionError::Timestamps {
        path: path.into(),
        line,
        message,
    };
    let mut rdr = csv::ReaderBuilder::new()
        .has_headers(true)
        .trim(csv::Trim::All)
        .flexible(true)
        .from_reader(text.as_bytes());
    let headers = rdr.headers().map_err(|e| err(1, e.to_string()))?.clone();
    let names: Vec<&str> = headers.iter().collect();
    if names != ["frame", "t_s"] {
        return Err(err(
            1,
            format!("header must be 'frame,t_s', got '{}'", names.join(",")),
        ));
    }
    let mut rows: Vec<(u64, f64, u64)> = Vec::new();
    for rec in rdr.records() {
        let rec = rec.map_err(|e| {
            let line = e.position().map(|p| p.line()).unwrap_or(0);
            err(line, e.to_string())
        })?;
        let line = rec.position().map(|p| p.line()).unwrap_or(0);
        if rec.iter().all(|f| f.is_empty()) {
            continue;
        }
        if rec.len() != 2 {
            return Err(err(
                line,
                format!("expected 2 fields (frame,t_s), got {}", rec.len()),
            ));
        }
        let frame: u64 = rec[0].parse().map_err(|_| {
            err(
                line,
                format!(
                    "frame '{}' is not a non-negative integer",
                    crate::inputs::clip(&rec[0])
                ),
            )
        })?;
        let t_s: f64 = rec[1].parse().map_err(|_| {
            err(
                line,
                format!("t_s '{}' is not a number", crate::inputs::clip(&rec[1])),
            )
        })?;
        if !t_s.is_finite() {
            return Err(err(
                line,
                format!("t_s '{}' is not finite", crate::inputs::clip(&rec[1])),
            ));
        }
        if t_s.abs() > MAX_TIMESTAMP_S {
            return Err(err(
                line,
                format!(
                    "t_s {} is out of range (a frame time is within ±{MAX_TIMESTAMP_S:e} s)",
                    crate::inputs::clip(&rec[1])
                ),
            ));
        }
        rows.push((frame, t_s, line));
    }
    if rows.is_empty() {
        return Err(err(1, "no rows after the header".into()));
    }
    let mut sorted = rows.clone();
    sorted.sort_by_key(|r| r.0);
    for w in sorted.windows(2) {
        if w[0].0 == w[1].0 {
            return Err(err(
                w[1].2.max(w[0].2),
                format!(
                    "frame {} appears twice (lines {} and {})",
                    w[0].0, w[0].2, w[1].2
                ),
            ));
        }
        if w[1].1 - w[0].1 < MIN_FRAME_INTERVAL_S && w[1].1 > w[0].1 {
            return Err(err(
                w[1].2,
                format!(
                    "t_s {} of frame {} is only {:e} s after frame {}'s {} (frames are at least {MIN_FRAME_INTERVAL_S:e} s apart)",
                    w[1].1,
                    w[1].0,
                    w[1].1 - w[0].1,
                    w[0].0,
                    w[0].1
                ),
            ));
        }
        if w[1].1 <= w[0].1 {
            return Err(err(
                w[1].2,
                format!(
                    "t_s {} of frame {} is not after frame {}'s {}",
                    w[1].1, w[1].0, w[0].0, w[0].1
                ),
            ));
        }
    }
    Ok(sorted
        .into_iter()
        .map(|(frame, t_s, line)| TimestampRow { frame, t_s, line })
        .collect())
}

/// A folder of images, sorted by name; timestamps from a CSV, or spaced at
/// `frame_rate_hz` without one.
pub struct ImageFolderSource {
    dir: PathBuf,
    files: Vec<PathBuf>,
    times_s: Vec<f64>,
    next: usize,
    period_s: f64,
}

impl ImageFolderSource {
    pub fn open(
        dir: &Path,
        timestamps: Option<&Path>,
        frame_rate_hz: f64,
    ) -> Result<Self, VisionError> {
        if !dir.exists() {
            return Err(VisionError::NotFound { path: dir.into() });
        }
        if !(frame_rate_hz.is_finite() && frame_rate_hz > 0.0) {
            return Err(VisionError::Config {
                field: "camera.frame_rate_hz",
                message: format!("must be positive, got {frame_rate_hz}"),
            });
        }
        let files = list_images(dir)?;
        let period_s = 1.0 / frame_rate_hz;
        let times_s = match timestamps {
            None => (0..files.len()).map(|i| i as f64 * period_s).collect(),
            Some(csv_path) => {
                let rows = read_timestamps(csv_path)?;
                let mut times = vec![f64::NAN; files.len()];
                for row in &rows {
                    let slot = usize::try_from(row.frame)
                        .ok()
                        .and_then(|i| times.get_mut(i));
                    match slot {
                        Some(s) => *s = row.t_s,
                        None => {
                            return Err(VisionError::Timestamps {
                                path: csv_path.into(),
                                line: row.line,
                                message: format!(
                                "frame {} is beyond the folder's {} images (frames count from 0)",
                                row.frame,
                                files.len()
                            ),
                            })
                        }
                    }
                }
                if let Some(i) = times.iter().position(|t| t.is_nan()) {
                    return Err(VisionError::TimestampsMissing {
                        path: csv_path.into(),
                        message: format!("no row for frame {i} ({})", files[i].display()),
                    });
                }
                times
            }
        };
        Ok(Self {
            dir: dir.into(),
            files,
            times_s,
            next: 0,
            period_s,
        })
    }

    pub fn len(&self) -> usize {
        self.files.len()
    }

    /// Only the last `n` images (the newest of a camera's numbered frames).
    pub fn last(mut self, n: usize) -> Self {
        self.next = self.files.len().saturating_sub(n);
        self
    }

    pub fn is_empty(&self) -> bool {
        self.files.is_empty()
    }
}

impl FrameSource for ImageFolderSource {
    fn next_frame(&mut self) -> Result<Option<Frame>, VisionError> {
        let i = self.next;
        let Some(path) = self.files.get(i) else {
            return Ok(None);
        };
        let image = read_image(path)?;
        self.next += 1;
        Ok(Some(Frame {
            image,
            t_s: self.times_s[i],
            index: i as u64,
        }))
    }
    fn nominal_period_s(&self) -> Option<f64> {
        Some(self.period_s)
    }
    fn frame_size_px(&self) -> Option<(u32, u32)> {
        let h = super::frame_file::read_header(self.files.first()?).ok()?;
        Some((h.width_px, h.height_px))
    }
    fn frame_label(&self, index: u64) -> Option<String> {
        let i = usize::try_from(index).ok()?;
        self.files.get(i).map(|f| f.display().to_string())
    }
    fn describe(&self) -> String {
        format!(
            "image folder {} ({} images)",
            self.dir.display(),
            self.files.len()
        )
    }
}

/// A video file, decoded by OpenCV in the capture helper
/// ([`super::capture`]); frame times are the container's timestamps
/// (`CAP_PROP_POS_MSEC`, so a variable-rate recording keeps its real
/// spacing), or index / the file's frame rate (or the fallback rate) where
/// the container gives none or they do not go forward.
pub struct VideoFileSource {
    path: PathBuf,
    helper: Helper,
    index: u64,
    period_s: f64,
    size_px: Option<(u32, u32)>,
    /// The last frame's time, for the going-forward check.
    last_t_s: Option<f64>,
    ended: bool,
    /// Frames whose container timestamp was missing or went backwards.
    pub stamp_fallbacks: u64,
}

impl VideoFileSource {
    pub fn open(path: &Path, fallback_rate_hz: f64) -> Result<Self, VisionError> {
        if !path.exists() {
            return Err(VisionError::NotFound { path: path.into() });
        }
        if path.is_dir() {
            return Err(VisionError::Unreadable {
                path: path.into(),
                reason: "is a folder, not a video".into(),
            });
        }
        std::fs::File::open(path).map_err(|e| io_error(path, e))?;
        if path.to_str().is_none() {
            return Err(VisionError::Unreadable {
                path: path.into(),
                reason: "path is not valid UTF-8".into(),
            });
        }
        let unreadable = |reason: String| VisionError::Unreadable {
            path: path.into(),
            reason,
        };
        let (helper, reply) =
            Helper::start(&HelperRequest::Video { path: path.into() }).map_err(unreadable)?;
        let (fps, w, h) = match reply {
            OpenReply::Video {
                fps,
                width_px,
                height_px,
            } => (fps, width_px, height_px),
            OpenReply::NotOpened => return Err(unreadable("not a video OpenCV can open".into())),
            OpenReply::Error { message } => return Err(VisionError::OpenCv(message)),
            other => return Err(unreadable(format!("the capture helper opened {other:?}"))),
        };
        let rate = if fps.is_finite() && fps > 0.0 && fps < 10_000.0 {
            fps
        } else {
            fallback_rate_hz
        };
        if !(rate.is_finite() && rate > 0.0) {
            return Err(VisionError::Config {
                field: "camera.frame_rate_hz",
                message: format!("must be positive, got {rate}"),
            });
        }
        Ok(Self {
            path: path.into(),
            helper,
            index: 0,
            period_s: 1.0 / rate,
            size_px: (w >= 1.0 && h >= 1.0 && w < 1e6 && h < 1e6).then_some((w as u32, h as u32)),
            last_t_s: None,
            ended: false,
            stamp_fallbacks: 0,
        })
    }
}

impl FrameSource for VideoFileSource {
    fn next_frame(&mut self) -> Result<Option<Frame>, VisionError> {
        if self.ended {
            return Ok(None);
        }
        let record = self
            .helper
            .next_record()
            .map_err(|reason| VisionError::Unreadable {
                path: self.path.clone(),
                reason,
            });
        let f = match record {
            Ok(Record::Frame(f)) => f,
            Ok(Record::End(why)) => {
                self.ended = true;
                if let Some(m) = why {
                    return Err(VisionError::OpenCv(m));
                }
                if self.index == 0 {
                    return Err(VisionError::Unreadable {
                        path: self.path.clone(),
                        reason: "no frame could be decoded".into(),
                    });
                }
                return Ok(None);
            }
            Ok(other) => {
                self.ended = true;
                return Err(VisionError::Unreadable {
                    path: self.path.clone(),
                    reason: format!("the capture helper sent {other:?} mid-stream"),
                });
            }
            Err(e) => {
                self.ended = true;
                return Err(e);
            }
        };
        let i = self.index;
        self.index += 1;
        // The container's time of the frame just read.
        let stamp = f.stamp_ms * 1e-3;
        let t_s = if stamp.is_finite()
            && stamp >= 0.0
            && self.last_t_s.is_none_or(|l| stamp > l)
            && (i == 0 || stamp > 0.0)
        {
            stamp
        } else {
            self.stamp_fallbacks += 1;
            let nominal = i as f64 * self.period_s;
            match self.last_t_s {
                Some(l) if nominal <= l => l + self.period_s,
                _ => nominal,
            }
        };
        self.last_t_s = Some(t_s);
        Ok(Some(Frame {
            image: f.image,
            t_s,
            index: i,
        }))
    }
    fn nominal_period_s(&self) -> Option<f64> {
        Some(self.period_s)
    }
    fn describe(&self) -> String {
        format!("video {}", self.path.display())
    }
    fn frame_size_px(&self) -> Option<(u32, u32)> {
        self.size_px
    }
}

pub use super::camera::CameraRequest;
use super::camera::{
    camera_node, enumerate_modes, fault_error, frame_time_s, monotonic_now_s, probe_node,
    CameraGrant, StampSource,
};
use super::capture::{ChildGuard, Helper, HelperRequest, HelperStream, OpenReply, Record};

struct Slot {
    frame: Option<Frame>,
    ended: Option<VisionError>,
    /// Where the latest frame's time came from.
    stamps: Option<StampSource>,
}

struct Shared {
    slot: Mutex<Slot>,
    ready: Condvar,
    stop: AtomicBool,
    overwritten: AtomicU64,
    /// Stale frames grab-drain skipped.
    drained: AtomicU64,
}

/// A V4L2 webcam, captured by OpenCV in the capture helper
/// ([`super::capture`]). The profile's requests (size, rate, pixel format,
/// exposure, a one-frame driver queue) are set through OpenCV's capture
/// properties and read back (`grant`). The helper grabs frames as fast as
/// the camera gives them (grab-draining a backend's deeper queue) and
/// stamps each at arrival; a reader thread here keeps only the newest: a
/// consumer that falls behind skips frames (counted) rather than processing
/// stale ones. Each frame's time is the driver's buffer time where it gives
/// one, else arrival minus the calibrated latency (seconds since the source
/// opened, host monotonic clock).
pub struct CameraSource {
    device: String,
    shared: Arc<Shared>,
    thread: Option<std::thread::JoinHandle<()>>,
    /// The helper: dropped (killed) to end the reader thread's stream.
    helper: Option<ChildGuard>,
    period_s: f64,
    timeout: Duration,
    grant: CameraGrant,
    epoch_monotonic_s: f64,
}

/// Whether an input string names a camera (`/dev/videoN` or `camera:N`).
pub fn is_camera(input: &str) -> bool {
    input.starts_with("/dev/video") || input.starts_with("camera:")
}

impl CameraSource {
    pub fn open(device: &str, req: CameraRequest) -> Result<Self, VisionError> {
        let (index, node) = camera_node(device).ok_or_else(|| VisionError::CameraNotFound {
            device: device.into(),
        })?;
        // Missing, permission (access()), busy (an exclusive holder): from
        // the node itself, before OpenCV hides the errno.
        probe_node(&node).map_err(|f| fault_error(device, f))?;
        let open_err = |reason: String| VisionError::CameraOpen {
            device: device.into(),
            reason,
        };
        let (helper, reply) = Helper::start(&HelperRequest::Camera {
            device: device.into(),
            index,
            request: req.clone(),
        })
        .map_err(open_err)?;
        let rb = match reply {
            OpenReply::Camera { readback } => readback,
            OpenReply::Error { message } => return Err(open_err(message)),
            // The node opens, but the driver would not set up capture: not a
            // capture node (a webcam's second node carries metadata), or
            // another program is streaming from it (VIDIOC_REQBUFS: EBUSY).
            OpenReply::NotOpened => {
                return Err(match enumerate_modes(&node) {
                    Ok(m) if !m.capture => VisionError::CameraOpen {
                        device: device.into(),
                        reason: "not a video capture node (a webcam's second node carries metadata; try the one before it)".into(),
                    },
                    _ => VisionError::CameraBusy {
                        device: device.into(),
                    },
                })
            }
            other => return Err(open_err(format!("the capture helper opened {other:?}"))),
        };
        let grant = CameraGrant::from_readback(device, &req, &rb);
        let period_s = 1.0 / grant.frame_rate_hz;
        let shared = Arc::new(Shared {
            slot: Mutex::new(Slot {
                frame: None,
                ended: None,
                stamps: None,
            }),
            ready: Condvar::new(),
            stop: AtomicBool::new(false),
            overwritten: AtomicU64::new(0),
            drained: AtomicU64::new(0),
        });
        let sh = Arc::clone(&shared);
        let dev = device.to_string();
        let latency_s = req.latency_s;
        let epoch_monotonic_s = monotonic_now_s();
        let (process, stream) = helper.split();
        let thread = std::thread::Builder::new()
            .name("vision-capture".into())
            .spawn(move || read_loop(stream, sh, dev, latency_s, epoch_monotonic_s))
            .map_err(|e| VisionError::CameraOpen {
                device: device.into(),
                reason: format!("cannot start the capture thread: {e}"),
            })?;
        Ok(Self {
            device: device.into(),
            shared,
            thread: Some(thread),
            helper: Some(process),
            period_s,
            timeout: Duration::from_secs_f64(req.timeout_s.clamp(0.1, 600.0)),
            grant,
            epoch_monotonic_s,
        })
    }

    /// CLOCK_MONOTONIC at the source's time 0, s (its frames' `t_s` are
    /// seconds since then).
    pub fn epoch_monotonic_s(&self) -> f64 {
        self.epoch_monotonic_s
    }

    /// What the camera granted, with where the frames' times come from
    /// once a frame has arrived.
    pub fn grant(&self) -> CameraGrant {
        let mut g = self.grant.clone();
        if let Ok(slot) = self.shared.slot.lock() {
            g.timestamps = slot.stamps;
        }
        g
    }

    /// Stale frames grab-drain skipped so far.
    pub fn drained_frames(&self) -> u64 {
        self.shared.drained.load(Ordering::Relaxed)
    }
}

/// The reader thread: each frame from the helper, stamped, into the slot
/// (the newest wins), until the helper's stream ends or the source stops.
fn read_loop(
    mut helper: HelperStream,
    sh: Arc<Shared>,
    device: String,
    latency_s: f64,
    epoch_monotonic_s: f64,
) {
    let mut index = 0u64;
    while !sh.stop.load(Ordering::Relaxed) {
        let record = helper.next_record();
        let Ok(mut slot) = sh.slot.lock() else {
            return;
        };
        let f = match record {
            Ok(Record::Frame(f)) => f,
            other => {
                if sh.stop.load(Ordering::Relaxed) {
                    return;
                }
                slot.ended = Some(if index == 0 {
                    // Opened, but not one frame: another program is streaming.
                    VisionError::CameraBusy {
                        device: device.clone(),
                    }
                } else {
                    VisionError::CameraOpen {
                        device: device.clone(),
                        reason: match other {
                            Ok(Record::End(Some(why))) => {
                                format!("the camera stopped delivering frames: {why}")
                            }
                            Err(why) => format!("the camera stopped delivering frames: {why}"),
                            _ => "the camera stopped delivering frames".into(),
                        },
                    }
                });
                sh.ready.notify_all();
                return;
            }
        };
        sh.drained
            .fetch_add(u64::from(f.drained), Ordering::Relaxed);
        let arrival_s = f.arrival_monotonic_s - epoch_monotonic_s;
        let driver_ms = f.stamp_ms.is_finite().then_some(f.stamp_ms);
        let (t_s, stamps) = frame_time_s(driver_ms, arrival_s, epoch_monotonic_s, latency_s);
        if slot.frame.is_some() {
            sh.overwritten.fetch_add(1, Ordering::Relaxed);
        }
        slot.frame = Some(Frame {
            image: f.image,
            t_s,
            index,
        });
        slot.stamps = Some(stamps);
        index += 1;
        sh.ready.notify_all();
    }
}

impl FrameSource for CameraSource {
    fn next_frame(&mut self) -> Result<Option<Frame>, VisionError> {
        let deadline = Instant::now() + self.timeout;
        let mut slot = self
            .shared
            .slot
            .lock()
            .map_err(|_| VisionError::CameraOpen {
                device: self.device.clone(),
                reason: "capture thread panicked".into(),
            })?;
        loop {
            if let Some(f) = slot.frame.take() {
                return Ok(Some(f));
            }
            if let Some(e) = slot.ended.take() {
                return Err(e);
            }
            let now = Instant::now();
            if now >= deadline {
                return Err(VisionError::CameraTimeout {
                    device: self.device.clone(),
                    timeout_s: self.timeout.as_secs_f64(),
                });
            }
            let (s, _) = self
                .shared
                .ready
                .wait_timeout(slot, deadline - now)
                .map_err(|_| VisionError::CameraOpen {
                    device: self.device.clone(),
                    reason: "capture thread panicked".into(),
                })?;
            slot = s;
        }
    }
    fn nominal_period_s(&self) -> Option<f64> {
        Some(self.period_s)
    }
    fn describe(&self) -> String {
        format!("camera {}", self.device)
    }
    fn camera_grant(&self) -> Option<CameraGrant> {
        Some(self.grant())
    }
    fn stamp_source(&self) -> Option<StampSource> {
        self.shared.slot.lock().ok().and_then(|s| s.stamps)
    }
    fn dropped_frames(&self) -> u64 {
        self.shared.overwritten.load(Ordering::Relaxed)
    }
}

impl Drop for CameraSource {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::Relaxed);
        // Ending the helper ends its stream, so the reader thread's read
        // returns and it sees the stop.
        drop(self.helper.take());
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// Open `--input`: a camera (`/dev/videoN`, `camera:N`), a folder of images
/// (with an optional timestamps CSV), or a video file.
pub fn open_input(
    input: &str,
    timestamps: Option<&Path>,
    camera: &crate::profile::Camera,
) -> Result<Box<dyn FrameSource>, VisionError> {
    if is_camera(input) {
        if timestamps.is_some() {
            return Err(VisionError::Config {
                field: "--timestamps",
                message: "a camera stamps its own frames".into(),
            });
        }
        let req = CameraRequest::from_profile(camera);
        return Ok(Box::new(CameraSource::open(input, req)?));
    }
    let path = Path::new(input);
    if !path.exists() {
        return Err(VisionError::NotFound { path: path.into() });
    }
    if path.is_dir() {
        return Ok(Box::new(ImageFolderSource::open(
            path,
            timestamps,
            camera.frame_rate_hz,
        )?));
    }
    if timestamps.is_some() {
        return Err(VisionError::Config {
            field: "--timestamps",
            message: "timestamps are for an image folder; a video has its own frame rate".into(),
        });
    }
    Ok(Box::new(VideoFileSource::open(path, camera.frame_rate_hz)?))
}
