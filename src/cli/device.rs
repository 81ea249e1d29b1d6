//! `emulate`, `ports`, `doctor`: the serial rig's device side and the host's
//! checks. `emulate` runs the rig's controller board, emulated, behind the
//! protocol on a pseudo-terminal or a port, so every command can be tried
//! over a real tty before the board exists; `ports` lists serial ports;
//! `doctor` says whether this host can drive a rig, and how to fix it if not.

use super::{CmdResult, Ctx, Output};
use anyhow::{bail, Context};
use ballstriker::rig::pty::{BytePort, Pty, SerialPortIo};
use ballstriker::sim::emulator::{self, EmulatorOptions};
use clap::Args;
use serde_json::{json, Value};
use std::io::Write;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

#[derive(Args, Debug)]
pub struct EmulateArgs {
    /// Open a pseudo-terminal pair and print the host end's path first.
    #[arg(long, conflicts_with = "port")]
    pub pty: bool,
    /// Serve on this serial port instead.
    #[arg(long, value_name = "PATH")]
    pub port: Option<String>,
    /// Baud rate for --port.
    #[arg(
        long,
        default_value_t = ballstriker::rig::serial::DEFAULT_BAUD,
        allow_negative_numbers = true,
        value_parser = super::parse_u32
    )]
    pub baud: u32,
    /// Probability each frame is lost, each direction.
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub drop_rate: f64,
    /// Probability each frame has a byte corrupted, each direction.
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub corrupt_rate: f64,
    /// Extra one-way latency, each direction, ms.
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub latency_ms: f64,
    /// Cut the link both ways this long after the host's first Hello.
    #[arg(long, value_name = "S", allow_negative_numbers = true)]
    pub disconnect_after_s: Option<f64>,
    /// ... for this long (default: for good); needs --disconnect-after-s.
    #[arg(long, value_name = "S", allow_negative_numbers = true)]
    pub disconnect_for_s: Option<f64>,
    /// The watchdog the board promises, ms: the voltage is zero within this
    /// of the host's last valid frame while armed. A real board's is 20;
    /// tests of other things on a busy machine give it more room.
    #[arg(
        long,
        value_name = "MS",
        default_value_t = 20.0,
        allow_negative_numbers = true
    )]
    pub watchdog_ms: f64,
    /// One JSON line per event (watchdog, voltage zeroed, faults, link), device time.
    #[arg(long, value_name = "FILE")]
    pub log: Option<PathBuf>,
    /// Stop after this long (default: until killed), at most a year.
    #[arg(long, value_name = "S", allow_negative_numbers = true)]
    pub duration_s: Option<f64>,
    /// The world's camera: after each launch, write its frames into this
    /// directory (PPM, renamed into place when due) for `strike --camera-dir`.
    #[arg(long, value_name = "DIR")]
    pub camera_dir: Option<PathBuf>,
    /// Before the run, a ball rests on the tube's mouth for this many of
    /// the camera's frames (written into --camera-dir as `r<N>.ppm`), for
    /// `calibrate launch-point --rig serial:PTY --camera-dir DIR`.
    #[arg(long, value_name = "N", requires = "camera_dir", allow_negative_numbers = true, value_parser = crate::cli::parse_u64)]
    pub resting_ball_frames: Option<u64>,
    /// Before the run, the scene is cleared: the camera sees its empty
    /// scene for this many frames (written into --camera-dir's
    /// `empty-scene/` folder as `e<N>.ppm`), for `calibrate background
    /// --input DIR/empty-scene` and the adaptive detector.
    #[arg(long, value_name = "N", requires = "camera_dir", allow_negative_numbers = true, value_parser = crate::cli::parse_u64)]
    pub empty_scene_frames: Option<u64>,
    /// A marker (a ball) is fixed on the paddle's face: the camera sees it
    /// wherever the paddle is, from each arming until a ball is launched,
    /// for `calibrate latency --rig serial:PTY --camera-dir DIR` (which
    /// swings the paddle through the view).
    #[arg(long, requires = "camera_dir")]
    pub paddle_marker: bool,
}

/// The longest `emulate --duration-s`, s: a year.
pub const MAX_EMULATE_DURATION_S: f64 = 365.0 * 86_400.0;

pub fn emulate(ctx: &Ctx, a: &EmulateArgs) -> CmdResult {
    // Every option is checked before the port is opened or its path printed.
    if a.disconnect_for_s.is_some() && a.disconnect_after_s.is_none() {
        bail!("--disconnect-for-s needs --disconnect-after-s (when the link is cut)");
    }
    if a.baud == 0 {
        bail!("--baud must be a positive rate in bit/s, got 0");
    }
    let opts = EmulatorOptions {
        drop_rate: a.drop_rate,
        corrupt_rate: a.corrupt_rate,
        latency_s: a.latency_ms * 1e-3,
        disconnect_after_s: a.disconnect_after_s,
        disconnect_for_s: a.disconnect_for_s,
        watchdog_s: a.watchdog_ms * 1e-3,
        seed: ctx.seed(),
        paddle_marker: a.paddle_marker,
    };
    opts.check()?;
    if let Some(d) = a.duration_s {
        if !(d.is_finite() && d > 0.0 && d <= MAX_EMULATE_DURATION_S) {
            bail!(
                "--duration-s must be positive and at most a year ({MAX_EMULATE_DURATION_S} s), got {}",
                ballstriker::inputs::Num(d)
            );
        }
    }
    if let Some(dir) = &a.camera_dir {
        if !dir.is_dir() {
            bail!(
                "--camera-dir {}: not a directory (create it first)",
                dir.display()
            );
        }
    }
    // The log opened before the port's path is printed: a log that cannot
    // be opened leaves no pty a script would take as the board's.
    let log: Option<Box<dyn Write + Send>> = match &a.log {
        Some(p) => {
            check_log_path(p)?;
            Some(Box::new(
                std::fs::File::create(p).with_context(|| format!("--log {}", p.display()))?,
            ))
        }
        None => None,
    };
    let world = ctx.world()?;
    if let (Some(n), Some(dir)) = (a.empty_scene_frames, &a.camera_dir) {
        if !(3..=10_000).contains(&n) {
            bail!("--empty-scene-frames must be in 3..=10000, got {n}");
        }
        ballstriker::sim::emulator::write_empty_scene(dir, &world, n, ctx.seed())
            .map_err(|e| anyhow::anyhow!("--empty-scene-frames: {e}"))?;
    }
    if let (Some(n), Some(dir)) = (a.resting_ball_frames, &a.camera_dir) {
        if !(1..=10_000).contains(&n) {
            bail!("--resting-ball-frames must be in 1..=10000, got {n}");
        }
        ballstriker::sim::emulator::write_resting_ball(dir, &world, n, ctx.seed())
            .map_err(|e| anyhow::anyhow!("--resting-ball-frames: {e}"))?;
    }
    // Keep the pty alive for the whole run.
    let mut _pty = None;
    let (port, path): (Box<dyn BytePort>, String) = match (&a.port, a.pty) {
        (Some(p), _) => (
            Box::new(SerialPortIo::open(p, a.baud).with_context(|| format!("--port {p}"))?),
            p.clone(),
        ),
        (None, true) => {
            let pty = Pty::open().context("opening a pseudo-terminal")?;
            let master = pty.master()?;
            let path = pty.path().to_string();
            _pty = Some(pty);
            (Box::new(master), path)
        }
        (None, false) => bail!("give --pty or --port PATH"),
    };
    // The host end's path is the first line, for scripts and tests.
    {
        let mut out = std::io::stdout().lock();
        writeln!(out, "{path}")?;
        out.flush()?;
    }
    // Stop at the end of --duration-s, or on SIGINT/SIGTERM/SIGHUP (the
    // emulator then closes its log and reports its counters).
    let stop = Arc::new(AtomicBool::new(false));
    {
        let s = stop.clone();
        let until = a
            .duration_s
            .map(|d| Instant::now() + Duration::from_secs_f64(d));
        std::thread::spawn(move || loop {
            std::thread::sleep(Duration::from_millis(20));
            let due = until.is_some_and(|u| Instant::now() >= u);
            if due || ballstriker::signals::pending().is_some() {
                s.store(true, Ordering::Relaxed);
                return;
            }
        });
    }
    let stats = match emulator::run(
        &ctx.profile.profile,
        &world,
        opts,
        port,
        log,
        stop,
        a.camera_dir.as_deref(),
    ) {
        Ok(s) => s,
        // The board ran, and its log failed under it: a run that failed
        // (exit 1), said on stderr (stdout carries the pty's path).
        Err(e @ emulator::EmulatorError::LogWrite(_)) => {
            let shown = a
                .log
                .as_deref()
                .map_or("-".into(), |p| p.display().to_string());
            eprintln!("ballstriker: emulate: --log {shown}: {e}");
            return Ok(Output::new(
                json!({"port": path, "ok": false, "error": format!("--log {shown}: {e}")}),
                String::new(),
            )
            .failed());
        }
        Err(e) => return Err(e.into()),
    };
    Ok(Output::new(
        json!({"port": path, "stats": stats}),
        format!(
            "emulator on {path} stopped: {} frames in, {} rejected, {} out, {} watchdog trip(s)",
            stats.frames_received, stats.rx_errors, stats.frames_sent, stats.watchdog_trips
        ),
    ))
}

/// `emulate --log PATH`: a file (new or replaced) or a character device
/// (`/dev/null`); a folder, a FIFO (its open would wait for a reader), a
/// socket or a block device is refused before anything starts.
fn check_log_path(p: &std::path::Path) -> anyhow::Result<()> {
    use std::os::unix::fs::FileTypeExt;
    let md = match std::fs::metadata(p) {
        Ok(md) => md,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
        Err(e) => bail!("--log {}: {e}", p.display()),
    };
    let ft = md.file_type();
    let what = if ft.is_dir() {
        "a folder"
    } else if ft.is_fifo() {
        "a FIFO"
    } else if ft.is_socket() {
        "a socket"
    } else if ft.is_block_device() {
        "a block device"
    } else {
        return Ok(());
    };
    bail!(
        "--log {}: is {what}, not a file the event log can be written to",
        p.display()
    )
}

#[derive(Args, Debug)]
pub struct PortsArgs {}

fn port_json(p: &serialport::SerialPortInfo) -> Value {
    use serialport::SerialPortType as T;
    let kind = match &p.port_type {
        T::UsbPort(u) => {
            json!({"type": "usb", "vid": format!("{:04x}", u.vid), "pid": format!("{:04x}", u.pid),
            "serial_number": u.serial_number, "manufacturer": u.manufacturer, "product": u.product})
        }
        T::PciPort => json!({"type": "pci"}),
        T::BluetoothPort => json!({"type": "bluetooth"}),
        T::Unknown => json!({"type": "unknown"}),
    };
    json!({"path": p.port_name, "kind": kind, "access": access_ok(&p.port_name)})
}

fn access_ok(path: &str) -> bool {
    let Ok(c) = std::ffi::CString::new(path) else {
        return false;
    };
    // SAFETY: access() reads a NUL-terminated path.
    unsafe { libc::access(c.as_ptr(), libc::R_OK | libc::W_OK) == 0 }
}

pub fn ports(_ctx: &Ctx, _a: &PortsArgs) -> CmdResult {
    let ports = serialport::available_ports().unwrap_or_default();
    let list: Vec<Value> = ports.iter().map(port_json).collect();
    let mut text = String::new();
    if ports.is_empty() {
        text.push_str("no serial ports found\n");
    }
    for (p, j) in ports.iter().zip(&list) {
        text.push_str(&format!(
            "{}  {}{}\n",
            p.port_name,
            j["kind"]["type"].as_str().unwrap_or("?"),
            if j["access"].as_bool() == Some(true) {
                ""
            } else {
                "  (no read/write access)"
            }
        ));
    }
    Ok(Output::new(json!({"ports": list}), text))
}

#[derive(Args, Debug)]
pub struct DoctorArgs {
    /// How long the 1 kHz timing test runs, seconds.
    #[arg(long, default_value_t = 2.0, allow_negative_numbers = true)]
    pub timing_s: f64,
}

struct Check {
    name: &'static str,
    status: &'static str,
    detail: String,
    fix: Option<String>,
}

impl Check {
    fn json(&self) -> Value {
        json!({"check": self.name, "status": self.status, "detail": self.detail, "fix": self.fix})
    }
}

fn check_ports() -> Vec<Check> {
    let mut out = Vec::new();
    let ports = serialport::available_ports().unwrap_or_default();
    if ports.is_empty() {
        out.push(Check {
            name: "serial ports",
            status: "warn",
            detail: "no serial ports found".into(),
            fix: Some("plug in the rig's USB-serial adapter (check `dmesg | tail`), or run `ballstriker emulate --pty` and use --rig serial:<its path>".into()),
        });
    }
    for p in &ports {
        let ok = access_ok(&p.port_name);
        out.push(Check {
            name: "serial port access",
            status: if ok { "pass" } else { "fail" },
            detail: format!("{}: {}", p.port_name, if ok { "read/write" } else { "no read/write access" }),
            fix: (!ok).then(|| "add yourself to the port's group (`sudo usermod -aG dialout $USER`, then log in again)".into()),
        });
    }
    // USB-serial latency timers (§1 of docs/protocol.md).
    if let Ok(dir) = std::fs::read_dir("/sys/bus/usb-serial/devices") {
        for e in dir.flatten() {
            let f = e.path().join("latency_timer");
            if let Ok(v) = std::fs::read_to_string(&f) {
                let ms: u32 = v.trim().parse().unwrap_or(0);
                out.push(Check {
                    name: "usb-serial latency timer",
                    status: if ms <= 1 { "pass" } else { "warn" },
                    detail: format!("{}: {ms} ms", e.file_name().to_string_lossy()),
                    fix: (ms > 1).then(|| format!("echo 1 | sudo tee {}", f.display())),
                });
            }
        }
    }
    out
}

fn check_cameras() -> (Check, Value) {
    use ballstriker::vision::camera::{enumerate_modes, modes_line, probe_node, OpenFault};
    let mut cams: Vec<String> = std::fs::read_dir("/dev")
        .map(|d| {
            d.flatten()
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .filter(|n| n.starts_with("video"))
                .map(|n| format!("/dev/{n}"))
                .collect()
        })
        .unwrap_or_default();
    cams.sort();
    if cams.is_empty() {
        return (
            Check {
                name: "cameras",
                status: "warn",
                detail: "no /dev/video* devices".into(),
                fix: Some(
                    "plug in the webcam and check `dmesg | tail` for uvcvideo (vision also runs on files and the simulated camera)".into(),
                ),
            },
            json!([]),
        );
    }
    let mut lines = Vec::new();
    let mut list = Vec::new();
    let mut denied = false;
    let mut busy = false;
    for c in &cams {
        let node = std::path::Path::new(c);
        let fault = probe_node(node).err();
        denied |= fault == Some(OpenFault::PermissionDenied);
        busy |= fault == Some(OpenFault::Busy);
        let modes = if fault.is_none() {
            enumerate_modes(node).ok()
        } else {
            None
        };
        let line = match (&fault, &modes) {
            (Some(OpenFault::PermissionDenied), _) => format!("{c}: permission denied"),
            (Some(OpenFault::Busy), _) => format!("{c}: busy (another program holds it)"),
            (Some(f), _) => format!("{c}: cannot open ({f:?})"),
            (None, Some(m)) if !m.capture => format!("{c}: {} (not a capture node)", m.card),
            (None, Some(m)) if m.formats.is_empty() => {
                format!("{c}: {} (no formats listed)", m.card)
            }
            (None, Some(m)) => format!("{c}: {}: {}", m.card, modes_line(&m.formats)),
            (None, None) => format!("{c}: modes not readable"),
        };
        lines.push(line);
        list.push(json!({"node": c, "fault": fault.map(|f| format!("{f:?}")), "modes": modes}));
    }
    let check = Check {
        name: "cameras",
        status: if denied || busy { "fail" } else { "pass" },
        detail: lines.join("; "),
        fix: if denied {
            Some("add yourself to the video group (`sudo usermod -aG video $USER`, then log in again)".into())
        } else if busy {
            Some("close the program using the camera (`fuser /dev/video*` names it)".into())
        } else {
            None
        },
    };
    (check, Value::Array(list))
}

fn check_opencv() -> Check {
    match opencv::core::get_version_string() {
        Ok(v) => {
            let major: u32 = v
                .split('.')
                .next()
                .and_then(|m| m.parse().ok())
                .unwrap_or(0);
            Check {
                name: "opencv",
                status: if major >= 4 { "pass" } else { "warn" },
                detail: format!("OpenCV {v}"),
                fix: (major < 4).then(|| "install OpenCV 4 (libopencv-dev)".into()),
            }
        }
        Err(e) => Check {
            name: "opencv",
            status: "fail",
            detail: format!("cannot read the version: {e}"),
            fix: Some("install OpenCV 4 (libopencv-dev) and rebuild".into()),
        },
    }
}

/// Period error of a thread keeping absolute 1 kHz deadlines, as the
/// simulated rig's wall-clock loop does (sleep, then spin the last 60 µs).
fn check_timing(seconds: f64) -> (Check, Value) {
    let period = Duration::from_millis(1);
    let n = (seconds.clamp(0.2, 30.0) * 1000.0) as u32;
    let handle = std::thread::spawn(move || {
        #[cfg(target_os = "linux")]
        // SAFETY: prctl with plain integer arguments.
        unsafe {
            libc::prctl(libc::PR_SET_TIMERSLACK, 1000 as libc::c_ulong, 0, 0, 0);
        }
        let mut errs = Vec::with_capacity(n as usize);
        let t0 = Instant::now();
        for k in 1..=n {
            let deadline = t0 + period * k;
            let now = Instant::now();
            let spin = Duration::from_micros(60);
            if deadline > now + spin {
                std::thread::sleep(deadline - now - spin);
            }
            while Instant::now() < deadline {
                std::hint::spin_loop();
            }
            errs.push(Instant::now().duration_since(deadline).as_secs_f64() * 1e6);
        }
        errs
    });
    let mut errs = handle.join().unwrap_or_default();
    errs.sort_by(|a, b| a.total_cmp(b));
    let q = |p: f64| {
        errs.get(((errs.len() as f64 - 1.0) * p).round() as usize)
            .copied()
            .unwrap_or(0.0)
    };
    let (p50, p99, max) = (q(0.5), q(0.99), errs.last().copied().unwrap_or(0.0));
    let status = if p99 < 100.0 && max < 2000.0 {
        "pass"
    } else if max < 10_000.0 {
        "warn"
    } else {
        "fail"
    };
    (
        Check {
            name: "1 kHz thread",
            status,
            detail: format!("period error p50 {p50:.0} µs, p99 {p99:.0} µs, max {max:.0} µs over {n} periods"),
            fix: (status != "pass").then(|| "the servo loop runs on the device, but the simulated rig and the 2 ms heartbeats need a quiet host: close other loads, use the performance CPU governor, or a PREEMPT_RT kernel; stalls near 20 ms trip the device's watchdog".into()),
        },
        json!({"p50_us": p50, "p99_us": p99, "max_us": max, "periods": n}),
    )
}

fn check_realtime_priority() -> Check {
    let ok = std::thread::spawn(|| ballstriker::rig::link::request_realtime_priority(1))
        .join()
        .unwrap_or(false);
    Check {
        name: "real-time priority",
        status: if ok { "pass" } else { "warn" },
        detail: if ok {
            "SCHED_FIFO available: the link thread and the emulator run at real-time priority".into()
        } else {
            "SCHED_FIFO not permitted: the link thread runs at normal priority".into()
        },
        fix: (!ok).then(|| "allow it (`ulimit -r 20`, or an rtprio entry in /etc/security/limits.conf) so a busy host cannot delay heartbeats past the 20 ms watchdog".into()),
    }
}

fn check_terminal() -> Vec<Check> {
    use std::io::IsTerminal;
    let mut out = Vec::new();
    if !std::io::stdout().is_terminal() {
        out.push(Check {
            name: "terminal",
            status: "warn",
            detail: "stdout is not a terminal (the console needs one; commands do not)".into(),
            fix: Some("run the console from a terminal".into()),
        });
    } else {
        match crossterm::terminal::size() {
            Ok((w, h)) => out.push(Check {
                name: "terminal size",
                status: if w >= 100 && h >= 30 { "pass" } else { "warn" },
                detail: format!("{w}×{h}"),
                fix: (w < 100 || h < 30)
                    .then(|| "enlarge the window to at least 100×30 for every pane".into()),
            }),
            Err(e) => out.push(Check {
                name: "terminal size",
                status: "warn",
                detail: format!("unknown: {e}"),
                fix: None,
            }),
        }
    }
    let depth = ballstriker::tui::theme::ColorDepth::detect();
    let no_color = std::env::var_os("NO_COLOR").is_some();
    let truecolor = depth == ballstriker::tui::theme::ColorDepth::TrueColor;
    out.push(Check {
        name: "terminal colours",
        status: if truecolor && !no_color {
            "pass"
        } else {
            "warn"
        },
        detail: format!(
            "{}{}",
            if truecolor {
                "24-bit colour"
            } else {
                "256 colours (COLORTERM is not truecolor)"
            },
            if no_color {
                "; NO_COLOR is set (mono theme)"
            } else {
                ""
            }
        ),
        fix: (!truecolor).then(|| "export COLORTERM=truecolor if the terminal supports it".into()),
    });
    out
}

pub fn doctor(_ctx: &Ctx, a: &DoctorArgs) -> CmdResult {
    if !(a.timing_s.is_finite() && a.timing_s > 0.0) {
        bail!("--timing-s must be positive");
    }
    let mut checks = check_ports();
    let (cameras, cameras_json) = check_cameras();
    checks.push(cameras);
    checks.push(check_opencv());
    let (timing, timing_json) = check_timing(a.timing_s);
    checks.push(timing);
    checks.push(check_realtime_priority());
    checks.extend(check_terminal());
    let worst = if checks.iter().any(|c| c.status == "fail") {
        "fail"
    } else if checks.iter().any(|c| c.status == "warn") {
        "warn"
    } else {
        "pass"
    };
    let mut text = String::new();
    for c in &checks {
        text.push_str(&format!("[{:4}] {}: {}\n", c.status, c.name, c.detail));
        if let Some(f) = &c.fix {
            text.push_str(&format!("       fix: {f}\n"));
        }
    }
    text.push_str(&format!("overall: {worst}\n"));
    Ok(Output::new(
        json!({"overall": worst, "checks": checks.iter().map(Check::json).collect::<Vec<_>>(), "timing": timing_json, "cameras": cameras_json}),
        text,
    ))
}
