//! `sim strike --rig emulator`: the Monte-Carlo over the serial path. An
//! emulator process (`emulate --pty --camera-dir DIR --log EVENTS`) is the
//! rig and its world; the host opens its pty as a serial rig, watches its
//! camera folder as a live camera, and strikes N times, carrying the
//! feedback from strike to strike. Each landing is typed as a technician
//! would measure it (the emulator's logged landing plus the tape's error);
//! each strike is scored from the emulator's event log. The world lives
//! only in the emulator's process.

use super::strike::SimStrikeArgs;
use super::vision::DetectorKind;
use super::{open_serial, start_log, CmdResult, Ctx};
use anyhow::{bail, Context};
use ballstriker::export::session::STRIKE_COLUMNS;
use ballstriker::rig::Rig;
use ballstriker::sim::montecarlo::{summarise, HostStall, MonteCarloOptions, ScoredStrike};
use ballstriker::sim::score::{StrikeTruth, TapeMeasure, TruthEvent};
use ballstriker::strike::camera::StrikeCamera;
use ballstriker::strike::live_camera::{LiveInput, LiveStrikeCamera};
use ballstriker::strike::run::{run_strike, Feedback, StrikeDriver};
use ballstriker::strike::sequence::{Sequence, SequenceConfig, StrikeState};
use ballstriker::strike::Planner;
use ballstriker::vision::detect::BackgroundModel;
use ballstriker::vision::source::ImageFolderSource;
use serde_json::{json, Value};
use std::io::{BufRead, BufReader, Read, Seek};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// The emulator process; killed when dropped.
struct Emulator {
    child: Child,
}

impl Drop for Emulator {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// The emulator's event log, read as it grows (whole lines only).
struct EventLog {
    path: PathBuf,
    offset: u64,
    partial: String,
}

impl EventLog {
    fn new(path: PathBuf) -> Self {
        Self {
            path,
            offset: 0,
            partial: String::new(),
        }
    }

    /// The lines written since the last read.
    fn read_new(&mut self) -> Vec<Value> {
        let Ok(mut f) = std::fs::File::open(&self.path) else {
            return Vec::new();
        };
        if f.seek(std::io::SeekFrom::Start(self.offset)).is_err() {
            return Vec::new();
        }
        let mut buf = String::new();
        let Ok(n) = f.read_to_string(&mut buf) else {
            return Vec::new();
        };
        self.offset += n as u64;
        self.partial.push_str(&buf);
        let mut out = Vec::new();
        while let Some(i) = self.partial.find('\n') {
            let line: String = self.partial.drain(..=i).collect();
            if let Ok(v) = serde_json::from_str::<Value>(line.trim()) {
                out.push(v);
            }
        }
        out
    }
}

/// Start `emulate --pty` on the run's world and seed, its camera writing
/// into `camera_dir` and its events into `events`; its pty's path.
fn spawn(
    ctx: &Ctx,
    a: &SimStrikeArgs,
    camera_dir: &Path,
    events: &Path,
) -> anyhow::Result<(Emulator, String)> {
    let exe = std::env::current_exe().context("finding this program to run the emulator")?;
    let mut cmd = Command::new(exe);
    cmd.args([
        "--profile",
        &ctx.global.profile,
        "--world",
        &ctx.global.world,
    ]);
    for s in &ctx.global.set {
        cmd.args(["--set", s]);
    }
    // The world's effects as set for this run: the emulator's world is the
    // one the scorer reports.
    for s in &ctx.global.world_set {
        cmd.args(["--world-set", s]);
    }
    cmd.args(["--seed", &ctx.seed().to_string(), "emulate", "--pty"])
        .arg("--camera-dir")
        .arg(camera_dir)
        .arg("--log")
        .arg(events)
        .args(["--watchdog-ms", &a.watchdog_ms.to_string()])
        .args(["--drop-rate", &a.drop_rate.to_string()])
        .args(["--corrupt-rate", &a.corrupt_rate.to_string()])
        .args(["--latency-ms", &a.latency_ms.to_string()]);
    if a.detector == DetectorKind::Adaptive {
        // The scene cleared before the run, for the adaptive detector's
        // background (as `calibrate background` learns it on a rig).
        cmd.args(["--empty-scene-frames", &BACKGROUND_FRAMES.to_string()]);
    }
    if a.calibrate {
        // A ball rests on the tube's mouth for the launch point's frames.
        // And a marker is on the paddle for the latency, until the first launch.
        cmd.args([
            "--resting-ball-frames",
            &CALIBRATION_REST_FRAMES.to_string(),
            "--paddle-marker",
        ]);
    }
    // The emulator dies with this process, however it ends (a SIGKILL
    // leaves no chance to kill it on the way out).
    {
        use std::os::unix::process::CommandExt;
        // SAFETY: prctl is async-signal-safe; nothing else runs in the child
        // between fork and exec.
        unsafe {
            cmd.pre_exec(|| {
                if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                Ok(())
            });
        }
    }
    cmd.stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit());
    let mut child = cmd.spawn().context("starting the emulator")?;
    let stdout = child.stdout.take().context("the emulator's output")?;
    let emu = Emulator { child };
    let mut line = String::new();
    BufReader::new(stdout)
        .read_line(&mut line)
        .context("reading the emulator's pty")?;
    let pty = line.trim().to_string();
    if !pty.starts_with('/') {
        bail!("the emulator did not print its pty (it said {line:?})");
    }
    Ok((emu, pty))
}

/// Frames of the resting ball for the launch point, and launches for the
/// drag, in `--calibrate`.
const CALIBRATION_REST_FRAMES: u64 = 30;
/// Frames of the empty scene the adaptive detector's background is learnt
/// from (as `calibrate background` takes by default).
const BACKGROUND_FRAMES: u64 = 31;
const CALIBRATION_LAUNCHES: u32 = 10;
/// Paddle sweeps for the latency in `--calibrate`.
const CALIBRATION_SWEEPS: u32 = 5;

/// `--calibrate`: over the link (each step on the profile the ones before
/// it corrected): the launch point from the resting ball's frames, the
/// latency by the paddle (its marker swung through the view before any
/// ball is launched), then the drag (and camera distance) from tracked
/// launches. `p` gets the values; the JSON
/// gives each beside the profile's and the world's (the scorer's truth).
fn calibrate_over_link(
    ctx: &Ctx,
    p: &mut ballstriker::profile::Profile,
    rig: &mut dyn Rig,
    camera_dir: &Path,
    background: Option<&BackgroundModel>,
) -> anyhow::Result<Value> {
    use ballstriker::strike::calibrate::{drag_from, observe_launches};
    use ballstriker::vision::calib::resting::read_resting_ball;
    let truth = ctx.world()?.report();
    let world = |key: &str| {
        truth
            .parameters
            .iter()
            .find(|q| q.key == key)
            .map(|q| q.world)
    };
    let before = p.clone();
    let mut rest = ImageFolderSource::open(camera_dir, None, p.camera.frame_rate_hz)?
        .last(CALIBRATION_REST_FRAMES as usize);
    let lp = read_resting_ball(p, &mut rest, CALIBRATION_REST_FRAMES)
        .context("--calibrate: the launch point")?;
    p.camera.center_height_m = lp.center_height_m;
    let stop = || ballstriker::signals::pending().is_some();
    let observe = |p: &ballstriker::profile::Profile, rig: &mut dyn Rig| {
        let mut cam = LiveStrikeCamera::open_with(
            p,
            LiveInput::Folder(camera_dir.to_path_buf()),
            rig.host_clock(),
            background.cloned(),
        )?;
        let obs = observe_launches(
            p,
            rig,
            &mut cam,
            CALIBRATION_LAUNCHES,
            &mut |_, _| {},
            &stop,
        )?;
        anyhow::Ok(obs)
    };
    let lat = {
        use ballstriker::strike::latency_marker::{
            latency_from_marker, observe_marker_sweeps, SweepShape,
        };
        let mut cam = LiveStrikeCamera::open_with(
            p,
            LiveInput::Folder(camera_dir.to_path_buf()),
            rig.host_clock(),
            background.cloned(),
        )?;
        let sweeps = observe_marker_sweeps(
            p,
            rig,
            &mut cam,
            CALIBRATION_SWEEPS,
            SweepShape::default(),
            &mut |_, _| {},
            &stop,
        )
        .context("--calibrate: the latency's paddle sweeps")?;
        latency_from_marker(p, &sweeps).context("--calibrate: the latency fit")?
    };
    p.camera.latency_s = lat.latency_s;
    let drag = drag_from(
        p,
        &observe(p, rig).context("--calibrate: the drag's launches")?,
    )
    .context("--calibrate: the drag fit")?;
    p.ball.drag_coefficient = drag.drag_coefficient;
    // The launch point, read at the old distance, carried to the new.
    p.camera.center_height_m = ballstriker::checklist::center_height_at(
        p.camera.center_height_m,
        p.camera.distance_m,
        drag.camera_distance_m,
    );
    p.camera.distance_m = drag.camera_distance_m;
    Ok(json!({
        "camera.center_height_m": {
            "value": p.camera.center_height_m, "read": lp.center_height_m,
            "profile": before.camera.center_height_m,
            "world": world("camera.center_height_m"), "frames": lp.frames, "detected": lp.detected,
        },
        "ball.drag_coefficient": {
            "value": drag.drag_coefficient, "ci95": drag.ci95(),
            "profile": before.ball.drag_coefficient, "world": world("ball.drag_coefficient"),
            "launches": drag.fit.launches_used,
        },
        "camera.distance_m": {
            "value": drag.camera_distance_m, "profile": before.camera.distance_m,
            "world": world("camera.distance_m"),
        },
        "camera.latency_s": {
            "value": lat.latency_s, "sigma": lat.latency_sigma_s, "ci95": lat.ci95_s,
            "profile": before.camera.latency_s, "world": world("camera.latency_s"),
            "error_s": world("camera.latency_s").map(|w| lat.latency_s - w),
            "method": "paddle", "sweeps": lat.sweeps_used,
        },
    }))
}

/// `sim strike --rig emulator`.
pub fn campaign(ctx: &Ctx, a: &SimStrikeArgs, target_m: f64) -> CmdResult {
    if a.cameras != 1 {
        bail!("--rig emulator: the emulator has one camera (--cameras 1)");
    }
    let started = Instant::now();
    let mut calibrated = ctx.profile.profile.clone();
    // The target is checked on the profile as given, before anything starts.
    Planner::from_profile(&calibrated)
        .and_then(|pl| pl.choose_tilt(target_m).map(|_| ()))
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let log = start_log(
        ctx,
        "strike",
        &STRIKE_COLUMNS,
        json!({"target_m": target_m, "launches": a.launches, "rig": "emulator"}),
    )?;
    let camera_dir = log.dir().join("camera");
    std::fs::create_dir_all(&camera_dir)
        .with_context(|| format!("creating {}", camera_dir.display()))?;
    let events_path = log.dir().join("emulator-events.jsonl");
    let (emu, pty) = spawn(ctx, a, &camera_dir, &events_path)?;
    // The adaptive detector's background, from the emulator's frames of
    // the cleared scene (the fixed detector needs none).
    let background = if a.detector == DetectorKind::Adaptive {
        let dir = camera_dir.join(ballstriker::sim::emulator::EMPTY_SCENE_DIR);
        let mut src = ImageFolderSource::open(&dir, None, calibrated.camera.frame_rate_hz)?;
        Some(
            BackgroundModel::learn_from_source(
                &mut src,
                BACKGROUND_FRAMES as usize,
                Some(BACKGROUND_FRAMES),
            )
            .context("the background from the emulator's empty scene")?,
        )
    } else {
        None
    };
    let mut rig: Box<dyn Rig> = Box::new(open_serial(&pty, &calibrated)?);
    let calibration = if a.calibrate {
        Some(calibrate_over_link(
            ctx,
            &mut calibrated,
            rig.as_mut(),
            &camera_dir,
            background.as_ref(),
        )?)
    } else {
        None
    };
    let p = &calibrated;
    let planner = Planner::from_profile(p).map_err(|e| anyhow::anyhow!("{e}"))?;
    let choice = planner
        .choose_tilt(target_m)
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let mut events = EventLog::new(events_path);
    let mut feedback = Feedback::for_profile(p);
    let mut strikes = Vec::new();
    let mut stalls = Vec::new();
    let mut frames = 0;
    let mut watchdog_trips = 0u32;
    let cfg = SequenceConfig {
        start_lead_s: rig.command_lead_s(),
        ..SequenceConfig::from_profile(p)
    };
    for i in 0..a.launches {
        if ballstriker::signals::pending().is_some() {
            break;
        }
        let seed = ctx.seed().wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ u64::from(i);
        let mut camera = LiveStrikeCamera::open_with(
            p,
            LiveInput::Folder(camera_dir.clone()),
            rig.host_clock(),
            background.clone(),
        )?;
        let corrections = if a.no_feedback {
            Default::default()
        } else {
            feedback.corrections
        };
        let seq =
            Sequence::new(p, cfg, target_m, corrections).map_err(|e| anyhow::anyhow!("{e}"))?;
        let start_dev_s = rig.now_s();
        let mut truth = StrikeTruth::default();
        let mut tape = TapeMeasure::new(p.strike.landing_tape_sigma_m, seed);
        let mut watchdog = false;
        let mut take_events = |truth: &mut StrikeTruth, watchdog: &mut bool| {
            for v in events.read_new() {
                if v["event"] == "watchdog" {
                    *watchdog = true;
                }
                if let Some(ev) = TruthEvent::from_log(&v) {
                    if ev.t_s() >= start_dev_s - 0.01 {
                        truth.take(&ev);
                    }
                }
            }
        };
        // The host's strike thread stalls once, at a random moment.
        let stall_at = a.host_stall_ms.map(|ms| {
            let u = (seed.wrapping_mul(0xD1B5_4A32_D192_ED03) >> 11) as f64 / (1u64 << 53) as f64;
            (u * 2.0, ms * 1e-3)
        });
        let wall0 = Instant::now();
        let stalled_at = std::cell::Cell::new(None::<f64>);
        let stop = || {
            if let Some((at_s, dur_s)) = stall_at {
                let t = wall0.elapsed().as_secs_f64();
                if stalled_at.get().is_none() && t >= at_s {
                    stalled_at.set(Some(t));
                    if a.host_stall_whole {
                        stall_whole_process(dur_s);
                    } else {
                        std::thread::sleep(Duration::from_secs_f64(dur_s));
                    }
                }
            }
            ballstriker::signals::pending().is_some()
        };
        let rec = {
            let mut landing = || {
                take_events(&mut truth, &mut watchdog);
                tape.measure(&truth)
            };
            run_strike(
                rig.as_mut(),
                &mut camera,
                StrikeDriver::new(seq),
                &mut landing,
                &stop,
            )?
        };
        frames += camera.frames();
        // The rest of the ball's flight (a strike that aborted early still
        // counts against the balls within reach).
        let until = Instant::now() + Duration::from_secs(3);
        loop {
            take_events(&mut truth, &mut watchdog);
            if truth.landing_range_m.is_some() || Instant::now() > until {
                break;
            }
            let _ = rig.run_for(0.05)?;
        }
        watchdog_trips += u32::from(watchdog);
        if let (Some(t), Some((_, dur_s))) = (stalled_at.get(), stall_at) {
            // The state the strike was in at the stall (rig time runs at
            // wall pace on a real rig).
            let at_dev_s = start_dev_s + t;
            // The state the strike itself saw the stall hit, if it saw it
            // (a stall is asked for at a wall time, and arrives a little
            // after), else the one it was in at that wall time.
            let seen = rec
                .host_stalls
                .iter()
                .max_by(|a, b| a.gap_ms.total_cmp(&b.gap_ms));
            let state = seen.map(|s| s.state).unwrap_or_else(|| {
                rec.states
                    .iter()
                    .rev()
                    .find(|(_, s)| *s <= at_dev_s)
                    .map_or(StrikeState::Idle, |(s, _)| *s)
            });
            stalls.push(HostStall {
                strike: strikes.len(),
                at_s: t,
                duration_ms: dur_s * 1e3,
                state: state.name(),
                after_commit: matches!(
                    state,
                    StrikeState::Planned | StrikeState::Swinging | StrikeState::Struck
                ),
                watchdog_tripped: watchdog,
                outcome: match (&rec.abort_reason, truth.struck) {
                    (Some(r), _) => format!("aborted: {}", r.describe()),
                    (None, true) => "struck".into(),
                    (None, false) => "missed".into(),
                },
                seen_by_strike_ms: HostStall::seen_in(&rec),
            });
        }
        if !a.no_feedback {
            feedback.learn(&rec);
        }
        // Disarmed between strikes, as `strike` leaves the rig: the next
        // strike's set-up (its camera, its face angle) takes the host
        // longer than the board's watchdog allows an armed rig. A trip is
        // cleared for the next strike, which arms again.
        let _ = rig.send(ballstriker::rig::Command::Disarm);
        if rec.abort_reason.is_some() {
            let _ = rig.send(ballstriker::rig::Command::Rearm);
        }
        strikes.push(ScoredStrike::new(rec, truth));
    }
    let _ = rig.send(ballstriker::rig::Command::Disarm);
    drop(rig);
    drop(emu);
    // The camera folder was the emulator's scratch (its frames are
    // hundreds of kilobytes each); the run keeps the event log.
    let _ = std::fs::remove_dir_all(&camera_dir);
    let opts = MonteCarloOptions {
        launches: a.launches,
        target_m,
        seed: ctx.seed(),
        render: true,
        detector: Default::default(),
        feedback: !a.no_feedback,
        learn_strikes: a.learn_strikes,
        cameras: 1,
        poison_truth: false,
        host_stall_ms: a.host_stall_ms,
    };
    let mut report = summarise(
        p,
        &opts,
        &planner,
        choice.tilt_rad,
        feedback,
        strikes,
        frames,
        started,
    );
    report.rig = "emulator".into();
    report.watchdog_trips = watchdog_trips;
    report.host_stalls = stalls;
    report.calibration = calibration;
    super::strike::finish_sim_strike(ctx, log, report, a.learn_strikes)
}

/// Stop this whole process for `dur_s` (every thread: the strike, the
/// link, the camera), as a machine too busy to run it would: a child stops
/// it and continues it. Returns once it runs again.
fn stall_whole_process(dur_s: f64) {
    let pid = std::process::id();
    let script = format!("kill -STOP {pid}; sleep {dur_s:.3}; kill -CONT {pid}");
    match std::process::Command::new("sh")
        .arg("-c")
        .arg(&script)
        .spawn()
    {
        // The stop arrives while this thread waits for the child; the
        // child ends once it has continued us.
        Ok(mut child) => {
            let _ = child.wait();
        }
        Err(e) => tracing::warn!("--host-stall-whole: cannot start the stalling child: {e}"),
    }
}
