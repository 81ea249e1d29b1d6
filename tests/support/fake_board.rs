//! A fake board on a pty pair, driven by the test (`rig::fake_board`, and
//! the board cases of the bad-input corpus): it speaks the protocol
//! well enough for `ballstriker --rig serial:PTY step` to run (HelloAck,
//! an Ack for every command, a telemetry batch every 10 ms that follows the
//! set points), then, at a chosen moment, sends what a broken board would:
//! nothing (the link closed), batches whose count disagrees with their
//! samples, NaN torques, encoder counts at `i32::MAX`, an endless half
//! frame, or its frames as a UART at the wrong baud rate delivers them. A
//! bad HelloAck is sent from the start. Each case must end the host with a
//! clear error naming what it saw, within 10 s, with the right exit code
//! (1: the run failed; 2: the rig was refused before a run).

use ballstriker::rig::pty::{BytePort, FdPort, Pty};
use rigproto as proto;
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// What the board does after `after` (from its HelloAck).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Fault {
    /// Nothing: a healthy board (the harness's own check).
    None,
    /// Close its end of the pty.
    Close,
    /// Telemetry whose sample count byte says 255 (10 samples follow),
    /// with a good CRC.
    ShortBatch,
    /// NaN pan torques.
    NanTorque,
    /// Pan encoder counts of `i32::MAX`.
    ExtremeCounts,
    /// Bytes without a frame delimiter, forever.
    HalfFrame,
    /// Every frame as a 1 Mbaud host's UART receives a board at 115 200.
    WrongBaud,
    /// Every frame with its CRC off by one bit (line noise on every frame).
    BadCrc,
}

pub struct FakeBoard {
    pub path: String,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl Drop for FakeBoard {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// The HelloAck the emulator would send for the default profile.
pub fn good_hello_ack() -> proto::HelloAck {
    let p = ballstriker::profile::load("rpi-2006", &[]).unwrap().profile;
    let safety = ballstriker::control::safety::safety_config(&p);
    let axes = [(&p.pan, 0usize), (&p.tilt, 1usize)].map(|(a, i)| proto::AxisLimits {
        counts_per_rev: a.encoder_counts_per_rev,
        torque_limit_nm: safety.axes[i].torque_limit_nm as f32,
        velocity_limit_rad_s: safety.axes[i].velocity_limit_rad_s as f32,
        position_min_rad: safety.axes[i].position_min_rad as f32,
        position_max_rad: safety.axes[i].position_max_rad as f32,
        torque_per_volt_nm_per_v: a.torque_per_volt_nm_per_v() as f32,
        max_voltage_v: a.max_voltage_v as f32,
    });
    proto::HelloAck {
        version: 1,
        device_min_version: 1,
        device_max_version: 1,
        capabilities: proto::Capabilities(
            proto::Capabilities::PID
                | proto::Capabilities::LQG_PAN
                | proto::Capabilities::TRAJECTORY
                | proto::Capabilities::VOLTAGE_PROGRAM
                | proto::Capabilities::LAUNCHER
                | proto::Capabilities::MODEL_TILT,
        ),
        device_time_us: 0,
        firmware_id: 0xFA4E,
        servo_period_us: (p.servo.period_s * 1e6).round() as u16,
        samples_per_batch: 10,
        segment_queue_depth: 8,
        watchdog_timeout_us: 20_000,
        device_max_frame_len: proto::MAX_FRAME_LEN as u16,
        axes,
    }
}

/// A frame on the wire, its raw bytes first passed through `patch` (the
/// CRC recomputed after: a proxy rewriting valid frames), its CRC then
/// flipped in one bit if `bad_crc`.
pub fn wire(
    msg: &proto::Message,
    seq: u16,
    patch: impl FnOnce(&mut [u8]),
    bad_crc: bool,
) -> Vec<u8> {
    let mut raw = [0u8; proto::MAX_FRAME_LEN];
    let n = proto::write_raw_frame(msg, seq, &mut raw).unwrap();
    let body = n - proto::CRC_LEN;
    patch(&mut raw[..body]);
    let crc = proto::crc16(&raw[..body]);
    raw[body..n].copy_from_slice(&crc.to_le_bytes());
    if bad_crc {
        raw[n - 1] ^= 0x10;
    }
    let mut out = cobs(&raw[..n]);
    out.push(0);
    out
}

/// COBS stuffing (`docs/protocol.md` §2), written out so the fake board
/// does not lean on the codec it tests.
fn cobs(raw: &[u8]) -> Vec<u8> {
    let mut out = vec![0u8];
    let mut code_at = 0;
    for &b in raw {
        if b == 0 {
            out[code_at] = (out.len() - code_at) as u8;
            code_at = out.len();
            out.push(0);
            continue;
        }
        out.push(b);
        if out.len() - code_at == 0xFF {
            out[code_at] = 0xFF;
            code_at = out.len();
            out.push(0);
        }
    }
    out[code_at] = (out.len() - code_at) as u8;
    out
}

/// What a UART at `host_baud` receives from a line driven at
/// `board_baud` (8N1 both): it starts a byte at each falling edge, samples
/// mid-bit at its own rate, delivers the byte (framing error or not) and
/// waits for the line to go idle before the next start bit.
pub fn at_wrong_baud(bytes: &[u8], board_baud: f64, host_baud: f64) -> Vec<u8> {
    let bits: Vec<bool> = bytes
        .iter()
        .flat_map(|b| {
            std::iter::once(false)
                .chain((0..8).map(move |i| (b >> i) & 1 == 1))
                .chain(std::iter::once(true))
        })
        .collect();
    let (tb, th) = (1.0 / board_baud, 1.0 / host_baud);
    let level = |t: f64| bits.get((t / tb) as usize).copied().unwrap_or(true);
    // The first time from `t` at which the line is at `high` (None: never).
    let next = |t: f64, high: bool| {
        let k0 = (t / tb) as usize;
        (k0..bits.len())
            .find(|&k| bits[k] == high)
            .map(|k| if k == k0 { t } else { k as f64 * tb })
    };
    let (mut out, mut t) = (Vec::new(), 0.0);
    // Idle (high) here: the next low is a start bit's falling edge.
    while let Some(start) = next(t, false) {
        let mut b = 0u8;
        for i in 0..8 {
            if level(start + th * (1.5 + i as f64)) {
                b |= 1 << i;
            }
        }
        out.push(b);
        // From the stop bit's middle, wait for the line to be idle.
        match next(start + th * 9.5, true) {
            Some(idle) => t = idle,
            None => break,
        }
    }
    out
}

struct Board {
    port: FdPort,
    ack: proto::HelloAck,
    fault: Fault,
    after: Duration,
    seq: u16,
    decoder: proto::LinkDecoder,
    start: Instant,
    acked_at: Option<Instant>,
    next_batch: Instant,
    sample_us: u64,
    armed: bool,
    setpoint_rad: [f64; 2],
}

impl Board {
    fn faulty(&self) -> bool {
        self.acked_at.is_some_and(|t| t.elapsed() >= self.after) && self.fault != Fault::None
    }

    fn send(&mut self, msg: &proto::Message, patch: impl FnOnce(&mut [u8])) {
        let bad_crc = self.faulty() && self.fault == Fault::BadCrc;
        let mut bytes = wire(msg, self.seq, patch, bad_crc);
        self.seq = self.seq.wrapping_add(1);
        if self.faulty() && self.fault == Fault::WrongBaud {
            bytes = at_wrong_baud(&bytes, 115_200.0, 1_000_000.0);
        }
        let _ = self.port.write_all_bytes(&bytes);
    }

    fn now_us(&self) -> u64 {
        self.start.elapsed().as_micros() as u64
    }

    fn on_frame(&mut self, r: proto::Received) {
        use proto::Message as M;
        let ack = |h: &proto::Header, t: u64| {
            M::Ack(proto::Ack {
                acked_seq: h.seq,
                acked_type: h.type_code,
                hold_us: 10,
                device_time_us: t,
            })
        };
        match r.message {
            M::Hello(_) => {
                self.seq = 0;
                let mut a = self.ack;
                a.device_time_us = self.now_us();
                self.send(&M::HelloAck(a), |_| {});
                if self.acked_at.is_none() {
                    self.acked_at = Some(Instant::now());
                    self.next_batch = Instant::now() + Duration::from_millis(10);
                    self.sample_us = self.now_us();
                }
            }
            M::Heartbeat(h) => {
                if h.echo {
                    let a = ack(&r.header, self.now_us());
                    self.send(&a, |_| {});
                }
            }
            other => {
                match other {
                    M::Arm => self.armed = true,
                    M::Disarm | M::EStop => self.armed = false,
                    M::SetPoint { axis, position_rad } => {
                        self.setpoint_rad[axis.index()] = position_rad.into()
                    }
                    _ => {}
                }
                let a = ack(&r.header, self.now_us());
                self.send(&a, |_| {});
            }
        }
    }

    fn batch(&mut self) {
        let mut b = proto::TelemetryBatch::new(self.sample_us + 10_000);
        for k in 0..10u64 {
            let mut s = proto::TelemetrySample {
                time_us: self.sample_us + k * 1000,
                ..Default::default()
            };
            for i in 0..2 {
                let cpr = f64::from(self.ack.axes[i].counts_per_rev.max(1));
                s.counts[i] = (self.setpoint_rad[i] / std::f64::consts::TAU * cpr).round() as i32;
                s.reference_rad[i] = self.setpoint_rad[i] as f32;
                s.mode[i] = if self.armed {
                    proto::AxisMode::Hold
                } else {
                    proto::AxisMode::Idle
                };
            }
            s.flags.armed = self.armed;
            if self.faulty() {
                match self.fault {
                    Fault::NanTorque => s.torque_nm[0] = f32::NAN,
                    Fault::ExtremeCounts => s.counts[0] = i32::MAX,
                    _ => {}
                }
            }
            let _ = b.push(s);
        }
        self.sample_us += 10_000;
        let short = self.faulty() && self.fault == Fault::ShortBatch;
        self.send(&proto::Message::Telemetry(b), |raw| {
            if short {
                // Header 6 bytes, then the batch: n is its byte 10.
                raw[proto::HEADER_LEN + 10] = 255;
            }
        });
    }

    fn run(mut self, stop: Arc<AtomicBool>, pty: Pty) {
        let mut pty = Some(pty);
        let mut buf = [0u8; 1024];
        while !stop.load(Ordering::Relaxed) {
            if self.faulty() && self.fault == Fault::Close {
                // Both of the board's ends go: the host's reads see a hang-up.
                drop(pty.take());
                return;
            }
            if let Ok(n) = self.port.read_timeout(&mut buf, Duration::from_millis(1)) {
                let mut rest = &buf[..n];
                while !rest.is_empty() {
                    let (used, out) = self.decoder.push(rest);
                    rest = &rest[used..];
                    if let Some(Ok(r)) = out {
                        if !(self.faulty() && self.fault == Fault::HalfFrame) {
                            self.on_frame(r);
                        }
                    }
                }
            }
            if self.acked_at.is_none() {
                continue;
            }
            if self.faulty() && self.fault == Fault::HalfFrame {
                let _ = self.port.write_all_bytes(&[0x55; 1024]);
                std::thread::sleep(Duration::from_millis(10));
                continue;
            }
            // Batches on a fixed schedule: a late wake-up sends the ones due.
            for _ in 0..10 {
                if Instant::now() < self.next_batch {
                    break;
                }
                self.batch();
                self.next_batch += Duration::from_millis(10);
            }
        }
    }
}

pub fn fake_board(ack: proto::HelloAck, fault: Fault, after: Duration) -> FakeBoard {
    let pty = Pty::open().unwrap();
    let path = pty.path().to_string();
    let board = Board {
        port: pty.master().unwrap(),
        ack,
        fault,
        after,
        seq: 0,
        decoder: proto::LinkDecoder::new(),
        start: Instant::now(),
        acked_at: None,
        next_batch: Instant::now(),
        sample_us: 0,
        armed: false,
        setpoint_rad: [0.0; 2],
    };
    let stop = Arc::new(AtomicBool::new(false));
    let s = stop.clone();
    let thread = std::thread::spawn(move || board.run(s, pty));
    FakeBoard {
        path,
        stop,
        thread: Some(thread),
    }
}

/// `ballstriker --rig serial:PTY step --axis pan --target-rad 0.1
/// --duration-s 0.5` against `board`: exit code, stdout + stderr, seconds.
/// A host still running after 10 s is killed and fails the test.
pub fn step_against(board: &FakeBoard, logs: &std::path::Path) -> (i32, String, f64) {
    let rig = format!("serial:{}", board.path);
    let started = Instant::now();
    let mut child = Command::new(super::bin())
        .env("BALLSTRIKER_LOGS", logs)
        .args([
            "--rig",
            &rig,
            "step",
            "--axis",
            "pan",
            "--target-rad",
            "0.1",
        ])
        .args(["--duration-s", "0.5"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    loop {
        if child.try_wait().unwrap().is_some() {
            break;
        }
        if started.elapsed() > Duration::from_secs(10) {
            let _ = child.kill();
            let out = child.wait_with_output().unwrap();
            panic!(
                "the host hung past 10 s: {}{}",
                String::from_utf8_lossy(&out.stdout),
                String::from_utf8_lossy(&out.stderr)
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let out = child.wait_with_output().unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    (
        out.status.code().unwrap_or(-1),
        text,
        started.elapsed().as_secs_f64(),
    )
}
