//! The emulator's camera (`emulate --camera-dir DIR`): after each launch
//! the board fires, the world's camera (its pose, scale, latency, noise:
//! `vision::sim_camera`) watches the world's ball at its frame rate and at
//! wall-clock pace, and each frame goes into DIR as a binary PPM, written
//! under a hidden name and renamed into place no earlier than the frame's
//! capture time + the world's latency (device time). The world stays here:
//! the host sees only the files.

use crate::rig::world::World;
use crate::rig::BallEvent;
use crate::vision::sim_camera::BallTruth;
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
    launches: u64,
}

impl EmulatorCamera {
    pub(super) fn new(dir: &Path, world: &World, seed: u64, log_tx: Sender<Value>) -> Self {
        Self {
            dir: dir.into(),
            world: Arc::new(world.clone()),
            seed,
            log_tx,
            watch: None,
            launches: 0,
        }
    }

    /// The world's rig fired a ball at device time `ev.t_s`; `epoch` is
    /// the instant of device time 0.
    pub(super) fn on_launch(&mut self, ev: &BallEvent, epoch: Instant) {
        let BallEvent::Launched {
            t_s,
            speed_mps,
            tilt_from_vertical_rad,
            azimuth_rad,
        } = *ev
        else {
            return;
        };
        self.stop_watch();
        self.launches += 1;
        let (dir, world, log) = (self.dir.clone(), self.world.clone(), self.log_tx.clone());
        let seed = self.seed ^ self.launches.wrapping_mul(0x9E37_79B9_7F4A_7C15);
        let stop = Arc::new(AtomicBool::new(false));
        let st = stop.clone();
        let spawned = std::thread::Builder::new()
            .name("emu-camera".into())
            .spawn(move || {
                // Not at the board's real-time priority, which it inherits.
                crate::rig::link::request_background_priority(10);
                let launch = (t_s, speed_mps, tilt_from_vertical_rad, azimuth_rad);
                if let Err(e) = watch(&dir, &world, seed, launch, epoch, &log, &st) {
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

    fn stop_watch(&mut self) {
        if let Some(w) = self.watch.take() {
            w.stop.store(true, Ordering::Relaxed);
            let _ = w.thread.join();
        }
    }
}

impl Drop for EmulatorCamera {
    fn drop(&mut self) {
        self.stop_watch();
    }
}

fn device_us(epoch: Instant, t: Instant) -> u64 {
    t.saturating_duration_since(epoch).as_micros() as u64
}

/// Render, write and publish one launch's frames.
fn watch(
    dir: &Path,
    world: &World,
    seed: u64,
    (t_s, speed_mps, tilt_rad, azimuth_rad): (f64, f64, f64, f64),
    epoch: Instant,
    log: &Sender<Value>,
    stop: &AtomicBool,
) -> Result<(), String> {
    let launch = world
        .launch_in_camera_plane(t_s, speed_mps, tilt_rad, azimuth_rad)
        .map_err(|e| e.to_string())?;
    let end_s = (launch.landing_time_s() + 0.1).min(t_s + AFTER_LAUNCH_S);
    let truth: Arc<dyn BallTruth> = Arc::new(launch);
    let cam = world
        .sim_camera(truth, u64::MAX, seed)
        .map_err(|e| e.to_string())?;
    let (period, first_s) = (cam.view().period_s(), cam.view().config.first_frame_s);
    let (w, h) = (
        cam.view().config.width_px as usize,
        cam.view().config.height_px as usize,
    );
    let first = ((t_s - BEFORE_LAUNCH_S - first_s) / period).ceil().max(0.0) as u64;
    let last = ((end_s - first_s) / period).floor().max(0.0) as u64;
    let (mut render_s, mut write_s, mut late, mut written) = (0.0, 0.0, 0u64, 0u64);
    let mut worst_late_us = 0u64;
    for index in first..=last {
        if stop.load(Ordering::Relaxed) {
            break;
        }
        let t0 = Instant::now();
        let (img, t_host_s) = cam.render(index).map_err(|e| e.to_string())?;
        let bytes = {
            use opencv::prelude::MatTraitConstManual;
            let data = img.data_bytes().map_err(|e| e.to_string())?;
            encode_ppm(data, w, h)
        };
        let t1 = Instant::now();
        let name = frame_name(index);
        let tmp = dir.join(format!(".{name}.part"));
        std::fs::write(&tmp, &bytes).map_err(|e| format!("{}: {e}", tmp.display()))?;
        let t2 = Instant::now();
        render_s += (t1 - t0).as_secs_f64();
        write_s += (t2 - t1).as_secs_f64();
        // Published no earlier than capture + the world's latency.
        let due = epoch + Duration::from_secs_f64(t_host_s.max(0.0));
        while Instant::now() < due {
            if stop.load(Ordering::Relaxed) {
                let _ = std::fs::remove_file(&tmp);
                return Ok(());
            }
            std::thread::sleep((due - Instant::now()).min(Duration::from_millis(5)));
        }
        std::fs::rename(&tmp, dir.join(&name)).map_err(|e| format!("{name}: {e}"))?;
        let now = Instant::now();
        let late_us = device_us(due, now);
        if late_us > 1_000 {
            late += 1;
        }
        worst_late_us = worst_late_us.max(late_us);
        written += 1;
        let _ = log.send(json!({
            "t_us": device_us(epoch, now), "event": "camera_frame", "index": index,
            "capture_us": (cam.view().t_mid_s(index) * 1e6).round() as u64,
            "due_us": (t_host_s * 1e6).round() as u64,
        }));
    }
    let n = written.max(1) as f64;
    let _ = log.send(json!({
        "t_us": device_us(epoch, Instant::now()), "event": "camera_done",
        "frames": written, "render_ms_mean": 1e3 * render_s / n,
        "write_ms_mean": 1e3 * write_s / n, "late_frames": late,
        "worst_late_us": worst_late_us,
    }));
    Ok(())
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
