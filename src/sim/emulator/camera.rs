//! The emulator's camera (`emulate --camera-dir DIR`): after each launch
//! the board fires, the world's camera (its pose, scale, latency, noise:
//! `sim::camera`) watches the world's ball at its frame rate and at
//! wall-clock pace, and each frame goes into DIR as a binary PPM, written
//! under a hidden name and renamed into place no earlier than the frame's
//! capture time + the world's latency (device time). The world stays here:
//! the host sees only the files.

use crate::sim::camera::{BallTruth, Scene};
use crate::sim::flight::{FlightSeen, SharedFlightLog};
use crate::sim::score::TruthEvent;
use crate::sim::world::World;
use crossbeam_channel::Sender;
use serde_json::{json, Value};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// Frames from this long before the launch (the tube's mouth, no ball)…
const BEFORE_LAUNCH_S: f64 = 0.05;
/// …to this long after it at most (the struck ball is long gone by then).
const AFTER_LAUNCH_S: f64 = 2.5;
/// A paddle marker is watched for at most this long after an arming, s.
const MARKER_WATCH_S: f64 = 600.0;

/// The file a frame is renamed to (the number is the camera's frame index).
pub fn frame_name(index: u64) -> String {
    format!("f{index:010}.ppm")
}

/// An 8-bit BGR image as a binary PPM (P6, RGB).
pub fn encode_ppm(bgr: &[u8], width: usize, height: usize) -> Vec<u8> {
    let header = format!("P6\n{width} {height}\n255\n");
    let mut out = Vec::with_capacity(header.len() + bgr.len());
    out.extend_from_slice(header.as_bytes());
    for px in bgr.chunks_exact(3) {
        out.extend_from_slice(&[px[2], px[1], px[0]]);
    }
    out
}

/// A technician resting a ball on the tube's mouth before the run: the
/// world's camera sees it for `frames` frames, written into `dir` (named
/// `r<index>.ppm`, each under a hidden name and renamed into place) for a
/// launch-point calibration to read. The frames written.
pub fn write_resting_ball(
    dir: &Path,
    world: &World,
    frames: u64,
    seed: u64,
) -> Result<u64, String> {
    use crate::vision::source::FrameSource;
    use opencv::prelude::{MatTraitConst, MatTraitConstManual};
    let mut cam = world
        .resting_ball_camera(frames, seed)
        .map_err(|e| e.to_string())?;
    let mut n = 0u64;
    while let Some(f) = cam.next_frame().map_err(|e| e.to_string())? {
        let (w, h) = (f.image.cols() as usize, f.image.rows() as usize);
        let data = f.image.data_bytes().map_err(|e| e.to_string())?;
        let name = format!("r{:010}.ppm", f.index);
        let tmp = dir.join(format!(".{name}.part"));
        std::fs::write(&tmp, encode_ppm(data, w, h))
            .map_err(|e| format!("{}: {e}", tmp.display()))?;
        std::fs::rename(&tmp, dir.join(&name)).map_err(|e| format!("{}: {e}", tmp.display()))?;
        n += 1;
    }
    Ok(n)
}

/// The folder, under the camera's, that [`write_empty_scene`] fills.
pub const EMPTY_SCENE_DIR: &str = "empty-scene";

/// The technician clears the scene before the run (no ball, no hand in
/// view): the world's camera sees its empty scene — the launches' own
/// background, dirt and glints — for `frames` frames, written into
/// `dir/empty-scene/` (named `e<index>.ppm`, each under a hidden name and
/// renamed into place), for `calibrate background --input` to learn from.
/// The frames written.
pub fn write_empty_scene(dir: &Path, world: &World, frames: u64, seed: u64) -> Result<u64, String> {
    use opencv::prelude::{MatTraitConst, MatTraitConstManual};
    let out = dir.join(EMPTY_SCENE_DIR);
    std::fs::create_dir_all(&out).map_err(|e| format!("{}: {e}", out.display()))?;
    let none: Arc<dyn BallTruth> = Arc::new(|_t: f64| None);
    let cam = world
        .sim_camera_in_scene(
            none,
            frames,
            seed ^ EMPTY_SCENE_KEY,
            &world.camera_scene(seed),
        )
        .map_err(|e| e.to_string())?;
    let images = cam.empty_scene(frames).map_err(|e| e.to_string())?;
    for (i, image) in images.iter().enumerate() {
        let (w, h) = (image.cols() as usize, image.rows() as usize);
        let data = image.data_bytes().map_err(|e| e.to_string())?;
        let name = format!("e{i:010}.ppm");
        let tmp = out.join(format!(".{name}.part"));
        std::fs::write(&tmp, encode_ppm(data, w, h))
            .map_err(|e| format!("{}: {e}", tmp.display()))?;
        std::fs::rename(&tmp, out.join(&name)).map_err(|e| format!("{}: {e}", tmp.display()))?;
    }
    Ok(images.len() as u64)
}

/// What tells the empty scene's sensor noise from the launches'.
const EMPTY_SCENE_KEY: u64 = 0xE3E3_E3E3_0000_0001;

/// The camera's worker for one launch.
struct Watch {
    stop: Arc<AtomicBool>,
    thread: JoinHandle<()>,
}

/// Renders and writes the frames of each launch on its own thread; events
/// for the board's log go back on `log_tx`.
pub(super) struct EmulatorCamera {
    dir: PathBuf,
    world: Arc<World>,
    seed: u64,
    log_tx: Sender<Value>,
    watch: Option<Watch>,
    /// Cameras of earlier launches told to stop, not yet joined.
    stopped: Vec<Watch>,
    launches: u64,
    /// The scene every launch is seen against (the background, dirt and
    /// glints do not move between launches), drawn with the first.
    scene: Option<Arc<Scene>>,
    /// The rig's ball flights, which the camera draws.
    flights: SharedFlightLog,
    /// The next frame index to publish: one camera takes each frame once,
    /// so a launch's watch (which starts a little before the launch) never
    /// publishes a frame an earlier watch already did. Held while a frame
    /// is renamed into place.
    next_index: Arc<std::sync::Mutex<u64>>,
}

impl EmulatorCamera {
    pub(super) fn new(
        dir: &Path,
        world: &World,
        seed: u64,
        log_tx: Sender<Value>,
        flights: SharedFlightLog,
    ) -> Self {
        Self {
            dir: dir.into(),
            world: Arc::new(world.clone()),
            seed,
            log_tx,
            watch: None,
            stopped: Vec::new(),
            launches: 0,
            scene: None,
            flights,
            next_index: Arc::new(std::sync::Mutex::new(0)),
        }
    }

    /// The world's rig fired a ball at device time `ev.t_s`; `epoch` is
    /// the instant of device time 0.
    pub(super) fn on_launch(&mut self, ev: &TruthEvent, epoch: Instant) {
        let TruthEvent::Launched { t_s, .. } = *ev else {
            return;
        };
        self.start_watch(t_s, t_s + AFTER_LAUNCH_S, epoch);
    }

    /// A marker is fixed on the paddle (`emulate --paddle-marker`): watch
    /// it from device time `t_s` on (restarted on each arming, with the
    /// device clock's epoch as it then is), until a ball is launched.
    pub(super) fn watch_marker(&mut self, t_s: f64, epoch: Instant) {
        self.start_watch(t_s, t_s + MARKER_WATCH_S, epoch);
    }

    /// No ball launched yet: a paddle marker is still on.
    pub(super) fn marker_on(&self) -> bool {
        self.launches == 0
    }

    fn start_watch(&mut self, t_s: f64, end_s: f64, epoch: Instant) {
        self.stop_watch();
        self.launches += 1;
        let (dir, world, log) = (self.dir.clone(), self.world.clone(), self.log_tx.clone());
        let flights = self.flights.clone();
        let next_index = self.next_index.clone();
        let seed = self.seed ^ self.launches.wrapping_mul(0x9E37_79B9_7F4A_7C15);
        let scene = self
            .scene
            .get_or_insert_with(|| Arc::new(self.world.camera_scene(self.seed)))
            .clone();
        let stop = Arc::new(AtomicBool::new(false));
        let st = stop.clone();
        let spawned = std::thread::Builder::new()
            .name("emu-camera".into())
            .spawn(move || {
                // Not at the board's real-time priority, which it inherits
                // (`watch` lowers its own and its publisher's).
                if let Err(e) = watch(
                    &dir,
                    &world,
                    (seed, &scene),
                    (t_s, end_s, &flights),
                    (epoch, &next_index),
                    &log,
                    &st,
                ) {
                    let _ = log.send(json!({"event": "camera_error", "detail": e}));
                }
            });
        match spawned {
            Ok(thread) => self.watch = Some(Watch { stop, thread }),
            Err(e) => {
                let _ = self
                    .log_tx
                    .send(json!({"event": "camera_error", "detail": format!("cannot start: {e}")}));
            }
        }
    }

    /// Stop the last launch's camera without waiting for it: this runs on
    /// the board's thread, which must not block (its watchdog and link
    /// would starve); the stopped threads are joined later, once finished.
    fn stop_watch(&mut self) {
        if let Some(w) = self.watch.take() {
            w.stop.store(true, Ordering::Relaxed);
            self.stopped.push(w);
        }
        let (done, running): (Vec<_>, Vec<_>) =
            self.stopped.drain(..).partition(|w| w.thread.is_finished());
        self.stopped = running;
        for w in done {
            let _ = w.thread.join();
        }
    }
}

impl Drop for EmulatorCamera {
    fn drop(&mut self) {
        self.stop_watch();
        for w in self.stopped.drain(..) {
            let _ = w.thread.join();
        }
    }
}

/// The wall-clock time of a past instant `t`. The two clocks cannot be
/// read at once, and a thread preempted between the reads (this one runs at
/// background priority beside the render workers) would move the stamp by
/// the whole preemption, milliseconds. So the wall clock is read between two
/// monotonic reads, a few times, and the tightest bracket's midpoint is the
/// pair used: the stamp is then good to half that bracket.
pub fn system_time_of(t: Instant) -> std::time::SystemTime {
    let read = || {
        let before = Instant::now();
        let wall = std::time::SystemTime::now();
        let bracket = Instant::now().saturating_duration_since(before);
        (bracket, before + bracket / 2, wall)
    };
    let (_, mid, wall) = (1..5)
        .map(|_| read())
        .fold(read(), |best, r| if r.0 < best.0 { r } else { best });
    if t <= mid {
        wall.checked_sub(mid - t).unwrap_or(wall)
    } else {
        wall.checked_add(t - mid).unwrap_or(wall)
    }
}

fn device_us(epoch: Instant, t: Instant) -> u64 {
    t.saturating_duration_since(epoch).as_micros() as u64
}

/// Frames rendered and written ahead of their publication, at most.
const RENDER_AHEAD_FRAMES: usize = 8;
/// Render workers per launch.
const RENDER_WORKERS: u64 = 2;

/// A frame written under its hidden name, waiting for its time.
struct Rendered {
    index: u64,
    tmp: PathBuf,
    /// Capture (mid-exposure) and capture + the world's latency, device s.
    t_mid_s: f64,
    t_host_s: f64,
    /// The world's ball at mid-exposure (across the image, up from the
    /// launch point, beyond the launch plane), m: for the scorer.
    ball_m: Option<[f64; 3]>,
    /// The driver dropped it: nothing is written, its number is skipped.
    dropped: bool,
}

/// Render and write one launch's frames on two workers, up to
/// [`RENDER_AHEAD_FRAMES`] ahead; a publisher thread renames each into
/// place when it is due, so a slow render does not make a frame late.
fn watch(
    dir: &Path,
    world: &World,
    (seed, scene): (u64, &Scene),
    (t_s, end_s, flights): (f64, f64, &SharedFlightLog),
    (epoch, next_index): (Instant, &Arc<std::sync::Mutex<u64>>),
    log: &Sender<Value>,
    stop: &Arc<AtomicBool>,
) -> Result<(), String> {
    let id = flights
        .flight_at(t_s)
        .ok_or_else(|| format!("the rig flew no ball at {t_s:.3} s"))?;
    let truth: Arc<dyn BallTruth> = Arc::new(FlightSeen::new(flights.clone(), id, world.physics()));
    let cam = world
        .sim_camera_in_scene(truth, u64::MAX, seed, scene)
        .map_err(|e| e.to_string())?;
    let (period, first_s) = (cam.view().period_s(), cam.view().config.first_frame_s);
    let (w, h) = (
        cam.view().config.width_px as usize,
        cam.view().config.height_px as usize,
    );
    let first = ((t_s - BEFORE_LAUNCH_S - first_s) / period).ceil().max(0.0) as u64;
    // Frames the last watch already published are not taken again.
    let first = first.max(next_index.lock().map_or(0, |n| *n));
    let last = ((end_s - first_s) / period).floor().max(0.0) as u64;
    let (tx, rx) = crossbeam_channel::bounded::<Result<Rendered, String>>(RENDER_AHEAD_FRAMES);
    let publisher = {
        let (dir, log, stop) = (dir.to_path_buf(), log.clone(), stop.clone());
        let next_index = next_index.clone();
        std::thread::Builder::new()
            .name("emu-camera-publish".into())
            .spawn(move || {
                crate::rig::link::request_background_priority(0);
                publish(&dir, rx, (first, &next_index), epoch, &log, &stop)
            })
            .map_err(|e| format!("cannot start the publisher: {e}"))?
    };
    // Two render workers (every other frame each), at the ordinary
    // priority: the board's loop and link stay above them.
    let cam = Arc::new(cam);
    let workers: Vec<_> = (0..RENDER_WORKERS)
        .map(|lane| {
            let (cam, tx, stop, dir) = (cam.clone(), tx.clone(), stop.clone(), dir.to_path_buf());
            let flights = flights.clone();
            std::thread::Builder::new()
                .name("emu-camera-render".into())
                .spawn(move || {
                    crate::rig::link::request_background_priority(0);
                    let (mut render_s, mut write_s, mut n) = (0.0, 0.0, 0u64);
                    let mut index = first + lane;
                    while index <= last && !stop.load(Ordering::Relaxed) {
                        // Not before the rig has flown the ball past the
                        // frame's exposure (it is published a latency later).
                        if !cam
                            .truth()
                            .wait_known(cam.exposure_end_s(index), Duration::from_millis(5))
                        {
                            continue;
                        }
                        // The ball is down: a frame past its landing shows nothing.
                        if flights
                            .ended_s(id)
                            .is_some_and(|e| cam.view().t_mid_s(index) > e + 0.1)
                        {
                            break;
                        }
                        if cam.view().delivery(index).0 == crate::sim::camera::Delivery::Dropped {
                            let skipped = Rendered {
                                index,
                                tmp: PathBuf::new(),
                                t_mid_s: cam.view().t_mid_s(index),
                                t_host_s: cam.view().host_stamp_s(index),
                                ball_m: None,
                                dropped: true,
                            };
                            if tx.send(Ok(skipped)).is_err() {
                                break;
                            }
                            index += RENDER_WORKERS;
                            continue;
                        }
                        let t0 = Instant::now();
                        let out = cam.render(index).map_err(|e| e.to_string()).and_then(
                            |(img, t_host_s)| {
                                use opencv::prelude::MatTraitConstManual;
                                let data = img.data_bytes().map_err(|e| e.to_string())?;
                                Ok((encode_ppm(data, w, h), t_host_s))
                            },
                        );
                        let t1 = Instant::now();
                        let out = out.and_then(|(bytes, t_host_s)| {
                            let tmp = dir.join(format!(".{}.part", frame_name(index)));
                            std::fs::write(&tmp, &bytes)
                                .map_err(|e| format!("{}: {e}", tmp.display()))?;
                            let t_mid_s = cam.view().t_mid_s(index);
                            let truth = cam.truth();
                            Ok(Rendered {
                                index,
                                tmp,
                                t_mid_s,
                                t_host_s,
                                ball_m: truth
                                    .position_m(t_mid_s)
                                    .map(|(a, u)| [a, u, truth.beyond_plane_m(t_mid_s)]),
                                dropped: false,
                            })
                        });
                        render_s += (t1 - t0).as_secs_f64();
                        write_s += t1.elapsed().as_secs_f64();
                        n += 1;
                        let failed = out.is_err();
                        if tx.send(out).is_err() || failed {
                            break;
                        }
                        index += RENDER_WORKERS;
                    }
                    (render_s, write_s, n)
                })
        })
        .collect::<Result<_, _>>()
        .map_err(|e| format!("cannot start a render worker: {e}"))?;
    drop(tx);
    let (mut render_s, mut write_s, mut rendered) = (0.0, 0.0, 0u64);
    for w in workers {
        if let Ok((r, wr, n)) = w.join() {
            render_s += r;
            write_s += wr;
            rendered += n;
        }
    }
    let (published, late, worst_late_us, failed) = publisher.join().unwrap_or((0, 0, 0, None));
    let n = rendered.max(1) as f64;
    let _ = log.send(json!({
        "t_us": device_us(epoch, Instant::now()), "event": "camera_done",
        "frames": published, "render_ms_mean": 1e3 * render_s / n,
        "write_ms_mean": 1e3 * write_s / n, "late_frames": late,
        "worst_late_us": worst_late_us,
    }));
    failed.map_or(Ok(()), Err)
}

/// Rename each rendered frame into place once due (capture + the world's
/// latency, device time), in frame order from `first`. Frames published,
/// late ones (> 1 ms), the latest (µs), and a worker's error.
fn publish(
    dir: &Path,
    rx: crossbeam_channel::Receiver<Result<Rendered, String>>,
    (first, next_index): (u64, &std::sync::Mutex<u64>),
    epoch: Instant,
    log: &Sender<Value>,
    stop: &AtomicBool,
) -> (u64, u64, u64, Option<String>) {
    let (mut published, mut late, mut worst_late_us) = (0u64, 0u64, 0u64);
    let mut ready = std::collections::BTreeMap::new();
    let mut expect = first;
    let mut failed = None;
    loop {
        while failed.is_none() && !ready.contains_key(&expect) {
            match rx.recv() {
                Ok(Ok(f)) => {
                    ready.insert(f.index, f);
                }
                Ok(Err(e)) => failed = Some(e),
                Err(_) => break,
            }
        }
        // The expected frame, or (its worker gone) the next one there is.
        let Some(f) = ready
            .remove(&expect)
            .or_else(|| ready.pop_first().map(|(_, f)| f))
        else {
            break;
        };
        expect = f.index + 1;
        if f.dropped {
            continue;
        }
        let due = epoch + Duration::from_secs_f64(f.t_host_s.max(0.0));
        while !stop.load(Ordering::Relaxed) && Instant::now() < due {
            std::thread::sleep((due - Instant::now()).min(Duration::from_millis(5)));
        }
        if stop.load(Ordering::Relaxed) {
            let _ = std::fs::remove_file(&f.tmp);
            continue;
        }
        let name = frame_name(f.index);
        // Stamped with the time it was due, as a camera driver stamps its
        // buffers: a publication held up by a busy machine is late in the
        // folder, not in its stamp.
        let stamp = system_time_of(due);
        if let Err(e) = std::fs::File::options()
            .write(true)
            .open(&f.tmp)
            .and_then(|file| file.set_modified(stamp))
        {
            let _ = log.send(
                json!({"event": "camera_error", "detail": format!("{name}: cannot stamp: {e}")}),
            );
        }
        {
            // One publication per frame: a frame another watch has
            // published (or passed) is dropped here.
            let Ok(mut next) = next_index.lock() else {
                let _ = std::fs::remove_file(&f.tmp);
                continue;
            };
            if f.index < *next {
                drop(next);
                let _ = std::fs::remove_file(&f.tmp);
                continue;
            }
            if let Err(e) = std::fs::rename(&f.tmp, dir.join(&name)) {
                let _ =
                    log.send(json!({"event": "camera_error", "detail": format!("{name}: {e}")}));
                continue;
            }
            *next = f.index + 1;
        }
        let now = Instant::now();
        let late_us = device_us(due, now);
        if late_us > 1_000 {
            late += 1;
        }
        worst_late_us = worst_late_us.max(late_us);
        published += 1;
        let _ = log.send(json!({
            "t_us": device_us(epoch, now), "event": "camera_frame", "index": f.index,
            "capture_us": (f.t_mid_s * 1e6).round() as u64,
            "due_us": (f.t_host_s * 1e6).round() as u64,
            "ball_m": f.ball_m,
        }));
    }
    // Frames a stop left behind.
    for f in ready.into_values() {
        let _ = std::fs::remove_file(&f.tmp);
    }
    (published, late, worst_late_us, failed)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ppm_is_rgb_with_its_header() {
        let bgr = [1u8, 2, 3, 4, 5, 6];
        let p = encode_ppm(&bgr, 2, 1);
        assert_eq!(&p[..11], b"P6\n2 1\n255\n");
        assert_eq!(&p[11..], &[3, 2, 1, 6, 5, 4]);
        assert_eq!(frame_name(42), "f0000000042.ppm");
    }
}
