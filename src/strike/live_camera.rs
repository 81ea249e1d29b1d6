//! The strike's eyes on a rig that is not simulated: a camera on the host
//! (a V4L2 webcam, or a *live folder* another process writes frames into)
//! while the servo loop runs on the device. Frames are detected on their
//! own thread with the profile's detector and calibration, stamped on the
//! host's CLOCK_MONOTONIC at arrival minus the profile's camera latency
//! (a webcam's driver stamp where it gives a plausible one), and carried
//! onto the rig's clock through the rig's [`HostClock`] (a serial rig's
//! estimate of its device clock) when the sequence asks for them.
//!
//! A live folder: each new complete file is taken in name order, stamped
//! at its arrival (the status-change time its rename into place set). The
//! writer writes each frame under a hidden or non-image name and renames
//! it into place, so a half-written file is never read; files already in
//! the folder when it is opened are not frames of this run. A frame's index
//! is the number its file name ends in (the camera's frame counter, so the
//! tracker's frame clock sees dropped frames as gaps), else its position.

use super::camera::StrikeCamera;
use super::sequence::Observation;
use crate::profile::Profile;
use crate::rig::{BallEvent, HostClock};
use crate::vision::calib::Calibration;
use crate::vision::camera::{monotonic_now_s, CameraRequest};
use crate::vision::detect::{AdaptiveConfig, BackgroundModel, Detector, DetectorConfig};
use crate::vision::frame_file::{read_frame, FrameRule};
use crate::vision::observe::FrameObserver;
use crate::vision::source::{CameraSource, FrameSource};
use crate::vision::{Frame, VisionError};
use crossbeam_channel::{unbounded, Receiver, Sender};
use std::collections::{HashSet, VecDeque};
use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

/// How often a live folder is listed for new files, s (a frame reaches the
/// detector up to this late; its stamp is its file's own arrival).
pub const FOLDER_POLL_S: f64 = 0.001;
/// Frames captured this long before the launch are kept (the tracker's
/// frame clock uses them; the ball is still in the tube).
const BEFORE_LAUNCH_S: f64 = 0.05;
/// Frames waiting for a launch are kept this long, s.
const PENDING_KEEP_S: f64 = 1.0;

/// Where a live strike camera's frames come from.
#[derive(Debug, Clone, PartialEq)]
pub enum LiveInput {
    /// A directory another process writes frames into.
    Folder(PathBuf),
    /// A V4L2 webcam (`/dev/videoN`, `camera:N`).
    Device(String),
}

impl LiveInput {
    pub fn describe(&self) -> String {
        match self {
            LiveInput::Folder(p) => format!("live folder {}", p.display()),
            LiveInput::Device(d) => format!("camera {d}"),
        }
    }
}

fn is_image_name(name: &str) -> bool {
    if name.starts_with('.') {
        return false;
    }
    let Some((_, ext)) = name.rsplit_once('.') else {
        return false;
    };
    ["png", "jpg", "jpeg", "bmp", "tif", "tiff", "ppm", "pgm"]
        .contains(&ext.to_ascii_lowercase().as_str())
}

/// The number a file name's stem ends in (`f0000123.ppm` → 123).
fn trailing_number(name: &str) -> Option<u64> {
    let stem = name.rsplit_once('.').map_or(name, |(s, _)| s);
    let digits = stem.len() - stem.trim_end_matches(|c: char| c.is_ascii_digit()).len();
    (digits > 0 && digits <= 18)
        .then(|| stem[stem.len() - digits..].parse().ok())
        .flatten()
}

/// How much earlier than its arrival a frame's own stamp may be and still
/// be taken as its time, s (an older one is a file copied in with its old
/// time kept, not a frame just written).
const MAX_STAMP_BEFORE_ARRIVAL_S: f64 = 0.5;
/// How much later than the arrival a frame's own stamp may be: the kernel
/// keeps a file's status-change time to its coarse clock (a scheduler
/// tick, up to 4 ms at 250 Hz, behind), where a stamp a writer sets is exact.
const MAX_STAMP_AFTER_ARRIVAL_S: f64 = 0.010;

/// When a frame was written, CLOCK_MONOTONIC s: its modification time, as
/// its writer left it — a camera writer stamps each frame with the time it
/// was due, as a driver stamps its buffers, so a writer held up by a busy
/// machine does not make the frame look late — if that is at most
/// [`MAX_STAMP_BEFORE_ARRIVAL_S`] before it arrived complete in the folder
/// (and no more than [`MAX_STAMP_AFTER_ARRIVAL_S`] after);
/// else its arrival: its status-change time (set by the rename that put it
/// there, or its last write), which a host thread held up by a busy
/// machine does not delay. Never later than when it was listed (`listed_s`).
fn arrival_s(path: &Path, listed_s: f64, realtime_minus_monotonic_s: f64) -> f64 {
    use std::os::unix::fs::MetadataExt;
    let Ok(m) = std::fs::metadata(path) else {
        return listed_s;
    };
    let to_mono =
        |sec: i64, nsec: i64| sec as f64 + nsec as f64 * 1e-9 - realtime_minus_monotonic_s;
    let changed_s = to_mono(m.ctime(), m.ctime_nsec());
    let written_s = to_mono(m.mtime(), m.mtime_nsec());
    let arrived_s = Some(changed_s)
        .filter(|t| t.is_finite() && *t <= listed_s)
        .unwrap_or(listed_s);
    if written_s.is_finite()
        && written_s <= arrived_s + MAX_STAMP_AFTER_ARRIVAL_S
        && arrived_s - written_s <= MAX_STAMP_BEFORE_ARRIVAL_S
    {
        written_s.min(listed_s)
    } else {
        arrived_s
    }
}

/// A directory another process writes frames into, as a [`FrameSource`]:
/// each new complete image file in name order, stamped at its arrival
/// (CLOCK_MONOTONIC, s) minus the camera's latency. It ends (`Ok(None)`)
/// only when its stop flag is set.
pub struct LiveFolderSource {
    dir: PathBuf,
    seen: HashSet<OsString>,
    /// (file, its index, arrival stamp) listed but not yet read.
    queue: VecDeque<(PathBuf, u64, f64)>,
    next_index: u64,
    latency_s: f64,
    stop: Arc<AtomicBool>,
    /// Files listed that could not be read as an image (skipped).
    pub unreadable: Arc<AtomicU64>,
    /// Frames taken (read or skipped), oldest first, and how many of them
    /// stay in the folder (None: all).
    taken: VecDeque<PathBuf>,
    keep: Option<usize>,
    /// What a frame must be (the camera's size, 8-bit samples).
    rule: FrameRule,
}

impl LiveFolderSource {
    /// `dir` must be a directory; what it holds now is not taken.
    pub fn open(dir: &Path, latency_s: f64, stop: Arc<AtomicBool>) -> Result<Self, VisionError> {
        let meta = std::fs::metadata(dir).map_err(|e| match e.kind() {
            std::io::ErrorKind::NotFound => VisionError::NotFound { path: dir.into() },
            _ => VisionError::Unreadable {
                path: dir.into(),
                reason: e.to_string(),
            },
        })?;
        if !meta.is_dir() {
            return Err(VisionError::Unreadable {
                path: dir.into(),
                reason: "not a directory (a live camera folder is one another program writes frames into)".into(),
            });
        }
        let mut s = Self {
            dir: dir.into(),
            seen: HashSet::new(),
            queue: VecDeque::new(),
            next_index: 0,
            latency_s,
            stop,
            unreadable: Arc::new(AtomicU64::new(0)),
            taken: VecDeque::new(),
            keep: None,
            rule: FrameRule::default(),
        };
        for name in s.list()? {
            s.seen.insert(name);
        }
        Ok(s)
    }

    /// Hold the folder to the last `frames` taken from it: older ones are
    /// removed once read (0: each as soon as it is read).
    pub fn keeping(mut self, frames: usize) -> Self {
        self.keep = Some(frames);
        self
    }

    /// Hold each frame to `rule` (a live camera's: its profile's size and
    /// 8-bit samples), checked from its file's header before it is decoded.
    pub fn checking(mut self, rule: FrameRule) -> Self {
        self.rule = rule;
        self
    }

    /// A frame was taken: remove those past the ones to keep.
    fn took(&mut self, path: PathBuf) {
        let Some(keep) = self.keep else { return };
        self.taken.push_back(path);
        while self.taken.len() > keep {
            let Some(old) = self.taken.pop_front() else {
                break;
            };
            match std::fs::remove_file(&old) {
                Ok(()) => {
                    if let Some(name) = old.file_name() {
                        self.seen.remove(name);
                    }
                }
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
                Err(e) => {
                    tracing::warn!("live camera folder: cannot remove {}: {e}", old.display())
                }
            }
        }
    }

    fn list(&self) -> Result<Vec<OsString>, VisionError> {
        let rd = std::fs::read_dir(&self.dir).map_err(|e| VisionError::Unreadable {
            path: self.dir.clone(),
            reason: e.to_string(),
        })?;
        Ok(rd
            .flatten()
            .map(|e| e.file_name())
            .filter(|n| n.to_str().is_some_and(is_image_name))
            .collect())
    }

    /// List the folder once: new files go on the queue in name order,
    /// each stamped at its arrival (below).
    fn poll(&mut self) -> Result<(), VisionError> {
        let mut new: Vec<OsString> = self
            .list()?
            .into_iter()
            .filter(|n| !self.seen.contains(n))
            .collect();
        if new.is_empty() {
            return Ok(());
        }
        let listed_s = monotonic_now_s();
        let realtime_minus_monotonic_s = crate::vision::camera::realtime_minus_monotonic_s();
        new.sort();
        for name in new {
            let index = name
                .to_str()
                .and_then(trailing_number)
                .unwrap_or(self.next_index);
            self.next_index = index + 1;
            let path = self.dir.join(&name);
            let arrival_s = arrival_s(&path, listed_s, realtime_minus_monotonic_s);
            self.queue
                .push_back((path, index, arrival_s - self.latency_s));
            self.seen.insert(name);
        }
        Ok(())
    }
}

impl FrameSource for LiveFolderSource {
    fn next_frame(&mut self) -> Result<Option<Frame>, VisionError> {
        loop {
            if self.stop.load(Ordering::Relaxed) {
                return Ok(None);
            }
            while let Some((path, index, t_s)) = self.queue.pop_front() {
                // Never blocks: a FIFO or a device under a frame's name is
                // refused unopened, a header's size checked before decoding.
                let read = read_frame(&path, &self.rule);
                self.took(path.clone());
                match read {
                    Ok(image) => return Ok(Some(Frame { image, t_s, index })),
                    // Not a frame of this camera (a FIFO, a device, the
                    // wrong size or depth): the camera is not what the
                    // profile says, and the strike must not run on it.
                    Err(e @ VisionError::Frame { .. }) => return Err(e),
                    // Removed or not an image: a lost frame, not the end.
                    Err(e) => {
                        if self.unreadable.fetch_add(1, Ordering::Relaxed) == 0 {
                            tracing::warn!("live camera folder: skipping {}: {e}", path.display());
                        }
                    }
                }
            }
            self.poll()?;
            if self.queue.is_empty() {
                std::thread::sleep(Duration::from_secs_f64(FOLDER_POLL_S));
            }
        }
    }
    fn nominal_period_s(&self) -> Option<f64> {
        None
    }
    fn describe(&self) -> String {
        format!("live folder {}", self.dir.display())
    }
}

/// One detected frame, on the host's clock.
#[derive(Debug, Clone, Copy)]
struct LiveFrame {
    index: u64,
    /// Capture + the profile's latency (the arrival a webcam's frame has),
    /// CLOCK_MONOTONIC s: the stamp convention of [`Observation`].
    stamp_host_s: f64,
    ball: Option<(f64, f64)>,
    /// The rolling shutter's delay at the detection's row, s.
    row_delay_s: f64,
}

/// A host camera feeding the strike sequence on the rig's clock.
pub struct LiveStrikeCamera {
    rx: Receiver<Result<LiveFrame, VisionError>>,
    stop: Arc<AtomicBool>,
    worker: Option<JoinHandle<()>>,
    clock: HostClock,
    latency_s: f64,
    /// The launch being watched, rig time.
    launch_s: Option<f64>,
    /// Detected frames not yet handed out, in order.
    pending: VecDeque<LiveFrame>,
    frames: u64,
    done: bool,
    input: LiveInput,
    unreadable: Option<Arc<AtomicU64>>,
}

impl LiveStrikeCamera {
    /// Open `input` and start detecting on its own thread. `clock`: the
    /// rig's host-to-rig mapping (`Rig::host_clock`).
    pub fn open(p: &Profile, input: LiveInput, clock: HostClock) -> Result<Self, VisionError> {
        Self::open_with(p, input, clock, None)
    }

    /// As [`LiveStrikeCamera::open`]; with `background` (from `calibrate
    /// background` of this camera's empty scene) the adaptive detector runs
    /// on it (learnt colour, noise threshold, a window that follows the
    /// ball: any ball colour), else the report's fixed threshold.
    pub fn open_with(
        p: &Profile,
        input: LiveInput,
        clock: HostClock,
        background: Option<BackgroundModel>,
    ) -> Result<Self, VisionError> {
        let calib = Calibration::from_profile(&p.camera)?;
        let (w, h) = (p.camera.width_px, p.camera.height_px);
        let roi = DetectorConfig::default_roi_half_width_m(p);
        let detector = match background {
            Some(bg) => {
                let cfg = DetectorConfig::adaptive_for_rig(
                    p,
                    &calib,
                    w,
                    h,
                    roi,
                    AdaptiveConfig::default(),
                )?;
                let mut d = Detector::new(cfg)?;
                d.set_background(bg)?;
                d
            }
            None => Detector::new(DetectorConfig::for_rig(p, &calib, w, h, roi)?)?,
        };
        let latency_s = p.camera.latency_s;
        let stop = Arc::new(AtomicBool::new(false));
        let mut unreadable = None;
        // Each source's stamps as CLOCK_MONOTONIC seconds of the capture.
        let (source, epoch_s): (Box<dyn FrameSource>, f64) = match &input {
            LiveInput::Folder(dir) => {
                let s = LiveFolderSource::open(dir, latency_s, stop.clone())?
                    .keeping(p.camera.folder_keep_frames as usize)
                    .checking(FrameRule::for_camera(&p.camera));
                unreadable = Some(s.unreadable.clone());
                (Box::new(s), 0.0)
            }
            LiveInput::Device(dev) => {
                let s = CameraSource::open(dev, CameraRequest::from_profile(&p.camera))?;
                let e = s.epoch_monotonic_s();
                (Box::new(s), e)
            }
        };
        let (tx, rx) = unbounded();
        let worker = {
            let stop = stop.clone();
            let camera = p.camera.clone();
            std::thread::Builder::new()
                .name("strike-camera".into())
                .spawn(move || detect_loop(source, detector, calib, epoch_s, &camera, tx, stop))
                .map_err(|e| VisionError::Config {
                    field: "camera",
                    message: format!("cannot start the camera's thread: {e}"),
                })?
        };
        Ok(Self {
            rx,
            stop,
            worker: Some(worker),
            clock,
            latency_s,
            launch_s: None,
            pending: VecDeque::new(),
            frames: 0,
            done: false,
            input,
            unreadable,
        })
    }

    pub fn describe(&self) -> String {
        self.input.describe()
    }

    /// Use the rig's clock (a camera opened before its rig).
    pub fn set_clock(&mut self, clock: HostClock) {
        self.clock = clock;
    }

    /// Files of a live folder that could not be read (skipped as lost frames).
    pub fn unreadable_frames(&self) -> u64 {
        self.unreadable
            .as_ref()
            .map_or(0, |u| u.load(Ordering::Relaxed))
    }

    /// Take what the thread detected (its error, if it stopped on one).
    fn drain(&mut self) -> Result<(), VisionError> {
        loop {
            match self.rx.try_recv() {
                Ok(Ok(f)) => self.pending.push_back(f),
                Ok(Err(e)) => return Err(e),
                Err(_) => return Ok(()),
            }
        }
    }
}

fn detect_loop(
    mut source: Box<dyn FrameSource>,
    detector: Detector,
    calib: Calibration,
    epoch_s: f64,
    camera: &crate::profile::Camera,
    tx: Sender<Result<LiveFrame, VisionError>>,
    stop: Arc<AtomicBool>,
) {
    let latency_s = camera.latency_s;
    let mut observer = FrameObserver::new(detector, calib, camera.readout_s);
    while !stop.load(Ordering::Relaxed) {
        let out = match source.next_frame() {
            Ok(Some(f)) => observer.observe(&f.image, f.index, f.t_s).map(|seen| {
                let o = seen.observation;
                LiveFrame {
                    index: o.index,
                    stamp_host_s: epoch_s + o.t_s + latency_s,
                    ball: o.ball,
                    row_delay_s: o.row_delay_s,
                }
            }),
            Ok(None) => return,
            Err(e) => Err(e),
        };
        let failed = out.is_err();
        if tx.send(out).is_err() || failed {
            return;
        }
    }
}

impl StrikeCamera for LiveStrikeCamera {
    fn on_launch(&mut self, ev: &BallEvent) -> Result<(), VisionError> {
        let BallEvent::Launched { t_s } = *ev;
        self.launch_s = Some(t_s);
        self.done = false;
        Ok(())
    }

    fn frames_until(&mut self, now_s: f64, out: &mut Vec<Observation>) -> Result<(), VisionError> {
        self.drain()?;
        while let Some(f) = self.pending.front().copied() {
            // No clock estimate yet: the frames wait for one.
            let Some(t_s) = self.clock.host_to_rig_s(f.stamp_host_s) else {
                return Ok(());
            };
            let Some(launch_s) = self.launch_s.filter(|_| !self.done) else {
                // Nothing to watch yet: keep a while for a launch reported late.
                if t_s < now_s - PENDING_KEEP_S {
                    self.pending.pop_front();
                    continue;
                }
                return Ok(());
            };
            if t_s - self.latency_s < launch_s - BEFORE_LAUNCH_S {
                self.pending.pop_front();
                continue;
            }
            if t_s > now_s {
                return Ok(());
            }
            self.pending.pop_front();
            self.frames += 1;
            out.push(Observation {
                index: f.index,
                t_s,
                ball: f.ball,
                row_delay_s: f.row_delay_s,
            });
        }
        Ok(())
    }

    fn done(&mut self) {
        self.done = true;
        self.pending.clear();
    }

    fn frames(&self) -> u64 {
        self.frames
    }
}

impl Drop for LiveStrikeCamera {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        // A worker blocked on its source sees the flag at its next frame.
        while self.rx.try_recv().is_ok() {}
        if let Some(w) = self.worker.take() {
            let _ = w.join();
        }
    }
}

#[cfg(test)]
mod tests {
    /// A frame's own stamp (its modification time) is its time when it
    /// is a little before its arrival; a stamp far older, or later than
    /// the arrival, is not believed, and the arrival is taken.
    #[test]
    fn a_frames_own_stamp_is_its_time_when_it_is_believable() {
        use std::time::{Duration, SystemTime};
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("f0000000001.ppm");
        std::fs::write(&path, b"P6\n1 1\n255\n\0\0\0").unwrap();
        let listed_s = super::monotonic_now_s() + 1e-3;
        let offset_s = crate::vision::camera::realtime_minus_monotonic_s();
        let stamp = |ago: Duration| {
            std::fs::File::options()
                .write(true)
                .open(&path)
                .unwrap()
                .set_modified(SystemTime::now() - ago)
                .unwrap();
        };
        let arrival = super::arrival_s(&path, listed_s, offset_s);
        assert!(
            arrival <= listed_s && listed_s - arrival < 0.5,
            "{arrival} {listed_s}"
        );
        stamp(Duration::from_millis(40));
        let t = super::arrival_s(&path, listed_s, offset_s);
        assert!(
            ((listed_s - t) - 0.040).abs() < 0.02,
            "stamped 40 ms ago, read {} ms before the listing",
            (listed_s - t) * 1e3
        );
        stamp(Duration::from_secs(10));
        let t = super::arrival_s(&path, listed_s, offset_s);
        assert!(listed_s - t < 0.5, "a 10 s old stamp was believed");
    }

    use super::*;

    #[test]
    fn names_and_indices() {
        assert!(is_image_name("f0000123.ppm"));
        assert!(!is_image_name(".f0000123.ppm"));
        assert!(!is_image_name("f0000123.ppm.tmp"));
        assert!(!is_image_name("notes"));
        assert_eq!(trailing_number("f0000123.ppm"), Some(123));
        assert_eq!(trailing_number("frame.png"), None);
        assert_eq!(trailing_number("cam2-7.pgm"), Some(7));
    }

    /// A 6×4 grey frame, for folder tests that need only files that decode.
    fn small_image() -> opencv::core::Mat {
        opencv::core::Mat::new_rows_cols_with_default(
            4,
            6,
            opencv::core::CV_8UC3,
            opencv::core::Scalar::all(90.0),
        )
        .unwrap()
    }

    #[test]
    fn a_live_folder_is_held_to_the_frames_it_keeps() {
        let dir = tempfile::tempdir().unwrap();
        let img = small_image();
        let write = |name: &str| {
            let path = dir.path().join(name);
            crate::vision::image_io::write(&path, &img).unwrap();
        };
        // There before it opened: never taken, never removed.
        write("f0000000.ppm");
        let stop = Arc::new(AtomicBool::new(false));
        let mut src = LiveFolderSource::open(dir.path(), 0.0, stop)
            .unwrap()
            .keeping(2);
        for i in 1..=5 {
            write(&format!("f{i:07}.ppm"));
        }
        for want in 1..=5 {
            assert_eq!(src.next_frame().unwrap().unwrap().index, want);
        }
        let mut left: Vec<String> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        left.sort();
        assert_eq!(left, ["f0000000.ppm", "f0000004.ppm", "f0000005.ppm"]);
    }

    #[test]
    fn a_live_folder_takes_new_complete_files_in_name_order() {
        let dir = tempfile::tempdir().unwrap();
        let img = small_image();
        let write = |name: &str| {
            let tmp = dir.path().join(format!(".{name}.part"));
            crate::vision::image_io::write(&tmp.with_extension("ppm"), &img).unwrap();
            std::fs::rename(tmp.with_extension("ppm"), dir.path().join(name)).unwrap();
        };
        write("f0000001.ppm");
        let stop = Arc::new(AtomicBool::new(false));
        let mut src = LiveFolderSource::open(dir.path(), 0.03, stop.clone()).unwrap();
        // A file the writer has not renamed yet is not a frame.
        std::fs::write(dir.path().join(".f0000009.ppm.part"), b"P6\n").unwrap();
        write("f0000005.ppm");
        write("f0000004.ppm");
        let t0 = monotonic_now_s();
        let a = src.next_frame().unwrap().unwrap();
        let b = src.next_frame().unwrap().unwrap();
        assert_eq!((a.index, b.index), (4, 5));
        assert_eq!(opencv::prelude::MatTraitConst::cols(&a.image), 6);
        // Stamped at arrival minus the latency.
        assert!((a.t_s - (t0 - 0.03)).abs() < 0.5, "{} vs {}", a.t_s, t0);
        // Garbage under an image name is skipped, counted, not the end.
        std::fs::write(dir.path().join("f0000006.ppm"), b"not an image").unwrap();
        write("f0000007.ppm");
        let c = src.next_frame().unwrap().unwrap();
        assert_eq!(c.index, 7);
        assert_eq!(src.unreadable.load(Ordering::Relaxed), 1);
        stop.store(true, Ordering::Relaxed);
        assert!(src.next_frame().unwrap().is_none());
        let missing = LiveFolderSource::open(&dir.path().join("nope"), 0.0, stop);
        assert!(matches!(missing, Err(VisionError::NotFound { .. })));
    }

    fn write_frame(dir: &Path, name: &str, p: &Profile) {
        let img = opencv::core::Mat::new_rows_cols_with_default(
            p.camera.height_px as i32,
            p.camera.width_px as i32,
            opencv::core::CV_8UC3,
            opencv::core::Scalar::all(60.0),
        )
        .unwrap();
        let tmp = dir.join(format!(".{name}"));
        crate::vision::image_io::write(&tmp, &img).unwrap();
        std::fs::rename(tmp, dir.join(name)).unwrap();
    }

    /// Every observation `cam` hands out by rig time `now_s`, after
    /// waiting for its thread to detect what was written.
    fn take(cam: &mut LiveStrikeCamera, now_s: f64) -> Vec<Observation> {
        std::thread::sleep(Duration::from_millis(400));
        let mut out = Vec::new();
        cam.frames_until(now_s, &mut out).unwrap();
        out
    }

    #[test]
    fn frames_reach_the_rig_clock_after_the_launch_only() {
        let p = crate::profile::load("profiles/rpi-2006.toml", &[])
            .unwrap()
            .profile;
        let dir = tempfile::tempdir().unwrap();
        // Rig time is the host's less 1000 s, once the rig's clock is known.
        let offset_s = 1000.0;
        let rig_now = move || monotonic_now_s() - offset_s;
        let mut cam = LiveStrikeCamera::open(
            &p,
            LiveInput::Folder(dir.path().into()),
            HostClock::new(|_| None),
        )
        .unwrap();
        write_frame(dir.path(), "f0000000010.ppm", &p);
        // No clock yet, no launch: nothing is handed out.
        assert!(take(&mut cam, f64::INFINITY).is_empty());
        cam.set_clock(HostClock::new(move |h| Some(h - offset_s)));
        assert!(take(&mut cam, f64::INFINITY).is_empty());
        // A launch now: the frame before it is not of this launch.
        let launch_s = rig_now();
        cam.on_launch(&BallEvent::Launched { t_s: launch_s })
            .unwrap();
        assert!(take(&mut cam, rig_now()).is_empty());
        write_frame(dir.path(), "f0000000020.ppm", &p);
        write_frame(dir.path(), "f0000000021.ppm", &p);
        let written_s = rig_now();
        // Not before their stamps…
        assert!(take(&mut cam, launch_s - 1.0).is_empty());
        // …then in order, stamped at arrival on the rig's clock.
        let got = take(&mut cam, rig_now());
        assert_eq!(got.iter().map(|o| o.index).collect::<Vec<_>>(), [20, 21]);
        for o in &got {
            assert!(o.t_s >= launch_s && o.t_s <= written_s + 0.1, "{o:?}");
            assert!(o.ball.is_none());
        }
        assert_eq!(cam.frames(), 2);
    }

    /// What the strike's camera says once a file appears in its folder:
    /// the error its thread stopped on (waiting up to 10 s for it).
    fn camera_error_after(p: &Profile, make: impl Fn(&Path)) -> (VisionError, Duration) {
        let dir = tempfile::tempdir().unwrap();
        let mut cam = LiveStrikeCamera::open(
            p,
            LiveInput::Folder(dir.path().into()),
            HostClock::new(Some),
        )
        .unwrap();
        cam.on_launch(&BallEvent::Launched {
            t_s: monotonic_now_s(),
        })
        .unwrap();
        make(dir.path());
        let t0 = std::time::Instant::now();
        let mut out = Vec::new();
        let e = loop {
            if let Err(e) = cam.frames_until(f64::INFINITY, &mut out) {
                break e;
            }
            assert!(t0.elapsed() < Duration::from_secs(10), "no error: {out:?}");
            std::thread::sleep(Duration::from_millis(20));
        };
        // Dropping the camera joins its thread: it must not be blocked.
        let t1 = std::time::Instant::now();
        drop(cam);
        (e, t1.elapsed())
    }

    #[test]
    fn fifos_devices_and_frames_of_another_size_stop_the_camera_naming_the_file() {
        let p = crate::profile::load("profiles/rpi-2006.toml", &[])
            .unwrap()
            .profile;
        let fifo = |d: &Path| {
            let c = std::ffi::CString::new(d.join("g0000000001.ppm").to_str().unwrap()).unwrap();
            // SAFETY: mkfifo reads a NUL-terminated path.
            assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o644) }, 0);
        };
        let zero = |d: &Path| {
            std::os::unix::fs::symlink("/dev/zero", d.join("g0000000001.ppm")).unwrap();
        };
        let sized = |d: &Path, w: i32, h: i32| {
            let img = opencv::core::Mat::new_rows_cols_with_default(
                h,
                w,
                opencv::core::CV_8UC3,
                opencv::core::Scalar::all(250.0),
            )
            .unwrap();
            let tmp = d.join(".g0000000001.ppm");
            crate::vision::image_io::write(&tmp, &img).unwrap();
            std::fs::rename(tmp, d.join("g0000000001.ppm")).unwrap();
        };
        let small = |d: &Path| sized(d, 320, 240);
        let large = |d: &Path| {
            std::fs::write(d.join("g0000000001.ppm"), b"P6\n4000 3000\n255\n\x01").unwrap();
        };
        let tiny = |d: &Path| sized(d, 1, 1);
        let huge = |d: &Path| {
            std::fs::write(d.join("g0000000001.ppm"), b"P6\n30000 30000\n255\n\x01").unwrap();
        };
        for (what, make, needle) in [
            ("a FIFO", &fifo as &dyn Fn(&Path), "FIFO"),
            ("a link to /dev/zero", &zero, "character device"),
            ("a 1x1 frame", &tiny, "1×1"),
            ("a 30000x30000 header", &huge, "30000×30000"),
            ("a 320x240 frame", &small, "a 320×240 frame"),
            ("a 4000x3000 header", &large, "a 4000×3000 frame"),
        ] {
            let (e, drop_took) = camera_error_after(&p, make);
            assert!(matches!(e, VisionError::Frame { .. }), "{what}: {e}");
            let msg = e.to_string();
            assert!(msg.contains("g0000000001.ppm"), "{what}: {msg}");
            assert!(msg.contains(needle), "{what}: {msg}");
            assert!(
                !msg.contains("RectPx") && !msg.contains('\n'),
                "{what}: {msg}"
            );
            assert!(
                drop_took < Duration::from_secs(2),
                "{what}: drop took {drop_took:?}"
            );
        }
    }

    /// An orange ball's frames from the world's camera, written into a
    /// live folder: the fixed threshold finds none of them; with a
    /// background of the empty scene the adaptive detector finds the ball.
    #[test]
    fn with_a_background_the_live_camera_finds_an_orange_ball() {
        let mut p = crate::profile::load("profiles/rpi-2006.toml", &[])
            .unwrap()
            .profile;
        p.camera.ball_color = crate::profile::BallColor::Orange;
        let world = crate::sim::world::World::exact(&p);
        let launch = world.launch_seen_by_camera(0.2, 6.8, 0.0, 0.0).unwrap();
        let camera = world.sim_camera(Arc::new(launch), 40, 3).unwrap();
        let background = BackgroundModel::learn(&camera.empty_scene(15).unwrap()).unwrap();
        let offset_s = 1000.0;
        let found = |background: Option<BackgroundModel>| {
            let dir = tempfile::tempdir().unwrap();
            let mut cam = LiveStrikeCamera::open_with(
                &p,
                LiveInput::Folder(dir.path().into()),
                HostClock::new(move |h| Some(h - offset_s)),
                background,
            )
            .unwrap();
            cam.on_launch(&BallEvent::Launched {
                t_s: monotonic_now_s() - offset_s,
            })
            .unwrap();
            // The rising ball's frames (0.25 s to 0.85 s of the flight).
            for i in 13..31u64 {
                let (img, _) = camera.render(i).unwrap();
                let name = format!("f{i:010}.ppm");
                let tmp = dir.path().join(format!(".{name}"));
                crate::vision::image_io::write(&tmp, &img).unwrap();
                std::fs::rename(tmp, dir.path().join(name)).unwrap();
            }
            // The camera's thread reads and detects them as they come.
            let deadline = std::time::Instant::now() + Duration::from_secs(20);
            let mut got = Vec::new();
            while got.len() < 18 && std::time::Instant::now() < deadline {
                got.extend(take(&mut cam, monotonic_now_s() - offset_s + 1.0));
            }
            assert_eq!(got.len(), 18);
            got.iter().filter(|o| o.ball.is_some()).count()
        };
        assert_eq!(found(None), 0);
        let adaptive = found(Some(background));
        assert!(adaptive >= 16, "found in {adaptive} of 18 frames");
    }
}
