//! The port's two threads: host bytes split into frames (with faults
//! injected) and board frames written once due; and the JSON event log.

use super::faults::{Injector, LinkCut};
use crate::rig::pty::BytePort;
use crossbeam_channel::{Receiver, Sender};
use rigproto as proto;
use std::io::Write;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Bytes to write once due.
pub(super) struct Outgoing {
    pub(super) due: Instant,
    pub(super) bytes: Vec<u8>,
}

/// A chunk of host bytes up to and including a 0x00 delimiter.
pub(super) struct Incoming {
    pub(super) at: Instant,
    pub(super) bytes: Vec<u8>,
}

/// The emulator's event log (`--log`): one JSON line per event, flushed
/// as written. The first write that fails is kept (the log is not written
/// again) and the emulator stops on it: a log that silently lost its
/// events would tell the test reading it that nothing happened.
pub(super) struct EventLog {
    w: Option<Box<dyn Write + Send>>,
    /// Why the log could not be written, once it could not.
    pub(super) error: Option<String>,
}

impl EventLog {
    pub(super) fn new(w: Option<Box<dyn Write + Send>>) -> Self {
        Self { w, error: None }
    }
}

pub(super) fn log_event(log: &mut EventLog, v: serde_json::Value) {
    if let Some(w) = log.w.as_mut() {
        if let Err(e) = writeln!(w, "{v}").and_then(|()| w.flush()) {
            log.error = Some(e.to_string());
            log.w = None;
        }
    }
}

/// Split host bytes at each 0x00 and inject faults per frame.
pub(super) fn reader_thread(
    mut port: Box<dyn BytePort>,
    tx: Sender<Incoming>,
    mut inject: Injector,
    cut: Arc<std::sync::Mutex<LinkCut>>,
    stop: Arc<AtomicBool>,
) -> Injector {
    let mut buf = [0u8; 4096];
    let mut frame: Vec<u8> = Vec::with_capacity(proto::MAX_ENCODED_LEN);
    while !stop.load(Ordering::Relaxed) {
        let n = match port.read_timeout(&mut buf, Duration::from_millis(5)) {
            Ok(n) => n,
            Err(_) => {
                std::thread::sleep(Duration::from_millis(10));
                continue;
            }
        };
        if n == 0 {
            continue;
        }
        let at = Instant::now();
        let is_cut = cut.lock().map(|c| c.cut_at(at)).unwrap_or(false);
        for &b in &buf[..n] {
            if frame.len() < 4 * proto::MAX_ENCODED_LEN {
                frame.push(b);
            }
            if b == 0 {
                let f = std::mem::take(&mut frame);
                if is_cut {
                    continue;
                }
                if let Some(bytes) = inject.apply(f) {
                    if tx.send(Incoming { at, bytes }).is_err() {
                        return inject;
                    }
                }
            }
        }
    }
    inject
}

pub(super) fn writer_thread(
    mut port: Box<dyn BytePort>,
    rx: Receiver<Outgoing>,
    stop: Arc<AtomicBool>,
) {
    while !stop.load(Ordering::Relaxed) {
        let Ok(o) = rx.recv_timeout(Duration::from_millis(20)) else {
            continue;
        };
        let now = Instant::now();
        if o.due > now {
            std::thread::sleep(o.due - now);
        }
        // A host that is not reading loses bytes, as over a real UART: the
        // write gives up when the port takes nothing, and what queued
        // meanwhile is dropped too (it would reach a later host stale).
        if port.write_all_bytes(&o.bytes).is_err() {
            while rx.try_recv().is_ok() {}
        }
    }
}
