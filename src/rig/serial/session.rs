//! The link thread's life: the port opened and reopened, Hello sent, frames
//! written, heartbeats and echoes, the link declared lost, health published
//! and the main loop.

use super::{
    open_port, HostCmd, LinkThread, ECHO_EVERY, HEARTBEAT_S, HELLO_RETRY_S, LOSS_TIMEOUT_S,
    REOPEN_RETRY_S,
};
use crate::rig::link::monotonic_us;
use crate::rig::{LinkEvent, LinkSeen, Telemetry};
use crossbeam_channel::TrySendError;
use rigproto as proto;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

/// How often the link thread publishes its health.
const HEALTH_PERIOD: Duration = Duration::from_millis(20);

impl LinkThread {
    pub(super) fn emit(&mut self, t: Telemetry) {
        if matches!(t, Telemetry::Link(_)) {
            // The health first: whoever reads a link event then reads a
            // health that already counts it (a run that failed on a lost
            // link reports the loss in its `link` figures).
            self.publish_health();
        }
        match self.tx.try_send(t) {
            Ok(()) => {}
            Err(TrySendError::Full(t)) => {
                if let Telemetry::Samples(s) = &t {
                    self.dropped += s.len() as u64;
                } else {
                    // Events are never dropped: wait for the reader.
                    let _ = self.tx.send_timeout(t, Duration::from_millis(50));
                }
            }
            Err(TrySendError::Disconnected(_)) => {}
        }
    }

    pub(super) fn write(&mut self, msg: &proto::Message) -> Option<u16> {
        let mut buf = [0u8; proto::MAX_ENCODED_LEN];
        let (seq, n) = self.encoder.encode(msg, &mut buf).ok()?;
        let port = self.port.as_mut()?;
        match port.write_all_bytes(&buf[..n]) {
            Ok(()) => {
                self.link.frames_sent += 1;
                Some(seq)
            }
            Err(e) => {
                self.port_failed(format!("write: {e}"));
                None
            }
        }
    }

    fn port_failed(&mut self, error: String) {
        self.port_error = Some(error);
        self.port = None;
        self.info = None;
        self.hello_sent = None;
        self.decoder.reset();
        self.clock.reset();
        if self.lost_since.is_none() {
            self.declare_lost(Instant::now());
        }
    }

    fn declare_lost(&mut self, now: Instant) {
        let silent_s = self
            .last_rx
            .map_or(0.0, |t| now.duration_since(t).as_secs_f64());
        self.lost_since = Some(now);
        self.link.up = false;
        self.link.losses += 1;
        self.link.last_loss_silent_s = silent_s;
        self.health.armed = false;
        let seen = self.seen();
        self.emit(Telemetry::Link(LinkEvent::Lost { silent_s, seen }));
    }

    /// What came from the port since the last usable frame.
    pub(super) fn seen(&self) -> LinkSeen {
        let r = &self.rx_since;
        if let Some(e) = &self.port_error {
            return LinkSeen::PortClosed { error: e.clone() };
        }
        if r.bytes == 0 {
            return LinkSeen::Silence;
        }
        // No delimiter at all, or one frame longer than any frame can be
        // still without its delimiter.
        if r.delimiters == 0 || r.since_delimiter > proto::MAX_ENCODED_LEN as u64 {
            return LinkSeen::EndlessFrame {
                bytes: r.since_delimiter,
            };
        }
        let bad = r.crc_errors + r.framing_errors + r.oversize;
        if r.frames > 0 && r.frames >= bad {
            return LinkSeen::NoTelemetry {
                frames: r.frames,
                untrusted: r.untrusted,
            };
        }
        if r.crc_errors > 0 && r.framing_errors == 0 && r.oversize == 0 {
            return LinkSeen::BadCrc {
                frames: r.crc_errors,
                bytes: r.bytes,
            };
        }
        LinkSeen::Garbage {
            bytes: r.bytes,
            crc_errors: r.crc_errors,
            framing_errors: r.framing_errors,
            oversize: r.oversize,
            baud: self.spec.baud,
        }
    }

    /// Decode a read's bytes, counting what they made, and act on each
    /// intact frame.
    fn take_bytes(&mut self, bytes: &[u8], at: Instant, at_mono: u64) {
        let mut frames = Vec::new();
        let mut rest = bytes;
        let mut frame_len = self.decoder.buffered();
        while !rest.is_empty() {
            let (used, outcome) = self.decoder.push(rest);
            let chunk = &rest[..used];
            frame_len += used;
            rest = &rest[used..];
            let zeros = chunk.iter().filter(|b| **b == 0).count();
            let tail = chunk
                .iter()
                .rposition(|b| *b == 0)
                .map(|p| chunk.len() - p - 1);
            frames.push((chunk.len(), (zeros, tail), outcome, frame_len));
            if frames.last().is_some_and(|f| f.2.is_some()) {
                frame_len = 0;
            }
        }
        for (n, (zeros, tail), outcome, len) in frames {
            self.rx_since.bytes += n as u64;
            self.rx_since.delimiters += zeros as u64;
            self.rx_since.since_delimiter = match tail {
                Some(t) => t as u64,
                None => self.rx_since.since_delimiter + n as u64,
            };
            match outcome {
                None => {}
                Some(Ok(r)) => self.on_frame(r, at, at_mono, len),
                Some(Err(e)) => self.on_bad_frame(e),
            }
        }
    }

    /// A frame that failed the link's checks: line noise is counted (the
    /// loss diagnosis names it); an intact frame the host cannot read is
    /// the board's fault, and not believed.
    fn on_bad_frame(&mut self, e: proto::LinkError) {
        match e {
            proto::LinkError::Oversize { .. } => self.rx_since.oversize += 1,
            proto::LinkError::Frame(proto::FrameError::Crc { .. }) => self.rx_since.crc_errors += 1,
            proto::LinkError::Frame(_) => self.rx_since.framing_errors += 1,
            proto::LinkError::Message { header, error } => {
                self.rx_since.frames += 1;
                let what = match (header.kind(), error) {
                    (
                        Some(proto::MessageKind::Telemetry),
                        proto::MessageError::BadField { .. }
                        | proto::MessageError::BadLength { .. },
                    ) => {
                        let bytes = usize::from(header.payload_len);
                        let room = bytes.saturating_sub(proto::TELEMETRY_HEADER_LEN);
                        format!(
                            "an unreadable frame (seq {}): {error}; its {bytes}-byte payload holds {} whole samples",
                            header.seq,
                            room / proto::SAMPLE_LEN
                        )
                    }
                    _ => format!("an unreadable frame (seq {}): {error}", header.seq),
                };
                self.untrusted(what);
            }
        }
    }

    /// The board said something the host does not believe: count it, and
    /// (at most once a second) disarm the rig and say so.
    pub(super) fn untrusted(&mut self, what: String) {
        self.rx_since.untrusted += 1;
        self.link.malformed += 1;
        let now = Instant::now();
        if self
            .last_untrusted
            .is_some_and(|t| now.duration_since(t) < Duration::from_secs(1))
        {
            return;
        }
        self.last_untrusted = Some(now);
        tracing::warn!(%what, "the rig sent what the host does not believe");
        if self.info.is_some() {
            self.outstanding = None;
            self.outgoing.clear();
            self.stream.iter_mut().for_each(|s| s.clear());
            self.queue_command(crate::rig::Command::Disarm);
        }
        self.emit(Telemetry::Link(LinkEvent::Untrusted { what }));
    }

    pub(super) fn send_hello(&mut self) {
        if let Some(p) = self.port.as_mut() {
            // Flush any partial frame at the device.
            let _ = p.write_all_bytes(&[0]);
        }
        self.encoder = proto::FrameEncoder::new();
        let hello = proto::Message::Hello(proto::Hello {
            min_version: proto::PROTOCOL_VERSION,
            max_version: proto::PROTOCOL_VERSION,
            host_max_frame_len: proto::MAX_FRAME_LEN as u16,
        });
        self.write(&hello);
        self.hello_sent = Some(Instant::now());
    }

    /// Device time now, µs, from the clock estimate (or the latest sample).
    pub(super) fn device_now_us(&self) -> Option<u64> {
        if let Some(e) = self.clock.estimate() {
            return Some(e.host_to_device_us(monotonic_us()));
        }
        self.last_sample_us
            .map(|(t, at)| t + at.elapsed().as_micros() as u64)
    }

    pub(super) fn rtt_p50_us(&self) -> f64 {
        let mut v: Vec<f64> = self.rtts_us.iter().copied().collect();
        if v.is_empty() {
            return 0.0;
        }
        v.sort_by(|a, b| a.total_cmp(b));
        v[v.len() / 2]
    }

    /// Publish the health every 20 ms, port or no port.
    fn publish_health_if_due(&mut self, now: Instant) {
        if now.duration_since(self.last_health_push) >= HEALTH_PERIOD {
            self.last_health_push = now;
            self.publish_health();
        }
    }

    fn publish_health(&mut self) {
        let c = *self.decoder.counters();
        self.link.crc_errors = c.crc_errors as u64;
        self.link.framing_errors = (c.framing_errors as u64) + c.oversize as u64;
        self.link.malformed = self.link.malformed.max(c.malformed as u64);
        self.link.sequence_gaps = c.sequence_gaps as u64;
        self.link.frames_lost = c.frames_lost as u64;
        if !self.rtts_us.is_empty() {
            self.link.round_trip_min_us = self.rtt_min_us;
            self.link.round_trip_p50_us = self.rtt_p50_us();
            self.link.round_trip_max_us = self.rtts_us.iter().fold(0.0, |m: f64, v| m.max(*v));
        }
        if let Some(e) = self.clock.estimate() {
            let now = monotonic_us();
            let d = e.host_to_device_us(now);
            self.link.clock_offset_us = e.offset_us(d);
            self.link.clock_drift_ppm = e.drift_ppm();
            self.link.sync_error_us = e.error_us(now);
        }
        self.health.telemetry_dropped = self.dropped;
        self.health.link = Some(self.link);
        if let Some(i) = &self.info {
            self.health.servo_rate_hz = 1e6 / i.servo_period_us.max(1) as f64;
        }
        let clock = self.clock.estimate();
        let seen = self.seen();
        if let Ok(mut s) = self.shared.lock() {
            s.health = self.health;
            s.clock = clock;
            s.seen = seen;
        }
    }

    pub(super) fn run(mut self) {
        let mut buf = [0u8; 4096];
        while !self.stop.load(Ordering::Relaxed) {
            let now = Instant::now();
            if self.port.is_none()
                && self
                    .last_open_try
                    .is_none_or(|t| now.duration_since(t).as_secs_f64() >= REOPEN_RETRY_S)
            {
                self.last_open_try = Some(now);
                if let Ok(p) = open_port(&self.spec) {
                    let reopened = self.link.frames_sent > 0;
                    self.port = Some(p);
                    self.port_error = None;
                    self.decoder.reset();
                    self.send_hello();
                    if reopened {
                        self.emit(Telemetry::Link(LinkEvent::Reopened));
                    }
                }
            }
            if self.estop.swap(false, Ordering::AcqRel) {
                // The e-stop jumps the queue, twice in case one is lost.
                self.outgoing.clear();
                self.outstanding = None;
                self.stream.iter_mut().for_each(|s| s.clear());
                self.write(&proto::Message::EStop);
                self.write(&proto::Message::EStop);
            }
            let Some(port) = self.port.as_mut() else {
                // No port (it failed; reopened every REOPEN_RETRY_S): the
                // health still goes out, so the link shows as lost.
                self.publish_health_if_due(now);
                std::thread::sleep(Duration::from_millis(5));
                continue;
            };
            match port.read_timeout(&mut buf, Duration::from_millis(1)) {
                Ok(n) if n > 0 => {
                    let at = Instant::now();
                    let at_mono = monotonic_us();
                    self.take_bytes(&buf[..n], at, at_mono);
                }
                Ok(_) => {}
                Err(e) => self.port_failed(format!("read: {e}")),
            }
            while let Ok(HostCmd::Cmd(c)) = self.cmd_rx.try_recv() {
                self.queue_command(c);
            }
            let now = Instant::now();
            if self.info.is_none()
                && self.port.is_some()
                && self
                    .hello_sent
                    .is_none_or(|t| now.duration_since(t).as_secs_f64() >= HELLO_RETRY_S)
            {
                self.send_hello();
            }
            if self.info.is_some()
                && now.duration_since(self.last_heartbeat).as_secs_f64() >= HEARTBEAT_S
            {
                if self.heartbeats > 0 {
                    let gap_us = now.duration_since(self.last_heartbeat).as_secs_f64() * 1e6;
                    self.link.heartbeat_gap_max_us = self.link.heartbeat_gap_max_us.max(gap_us);
                }
                self.last_heartbeat = now;
                self.heartbeats = self.heartbeats.wrapping_add(1);
                let echo = self.heartbeats.is_multiple_of(ECHO_EVERY);
                let hb = proto::Message::Heartbeat(proto::Heartbeat {
                    host_time_us: monotonic_us(),
                    echo,
                });
                if let Some(seq) = self.write(&hb) {
                    if echo {
                        self.echoes.push_back((seq, now));
                        if self.echoes.len() > 16 {
                            self.echoes.pop_front();
                        }
                    }
                }
            }
            if self.lost_since.is_none()
                && self
                    .last_rx
                    .is_some_and(|t| now.duration_since(t).as_secs_f64() > LOSS_TIMEOUT_S)
            {
                self.declare_lost(now);
            }
            self.stream_segments();
            self.pump_commands(now);
            self.publish_health_if_due(now);
        }
        // Leave the rig safe: disarm on the way out.
        self.write(&proto::Message::Disarm);
    }
}
