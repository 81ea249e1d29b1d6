//! Device frames to telemetry: samples in host units, acks, refusals,
//! faults, ball events, echoes and the clock estimate.

use super::{DeviceInfo, LinkThread};
use crate::rig::link::{fault_to_trip, mode_from_proto};
use crate::rig::{BallEvent, Command, LinkEvent, RigRefusal, Sample, Telemetry, Trip};
use rigproto as proto;
use std::time::Instant;

impl LinkThread {
    fn sample_from(&mut self, s: &proto::TelemetrySample, info: &DeviceInfo) -> Sample {
        let t_s = s.time_us as f64 * 1e-6;
        let dt = self.last_sample_us.map_or(1e-3, |(t, _)| {
            (s.time_us.saturating_sub(t)).max(1) as f64 * 1e-6
        });
        let mut out = Sample {
            t_s,
            counts: [s.counts[0] as i64, s.counts[1] as i64],
            mode: [mode_from_proto(s.mode[0]), mode_from_proto(s.mode[1])],
            armed: s.flags.armed,
            tripped: s.flags.fault_latched,
            ..Default::default()
        };
        for i in 0..2 {
            out.position_rad[i] = s.counts[i] as f64 * info.rad_per_count[i];
            out.velocity_est_rad_s[i] = s.velocity_est_rad_s[i] as f64;
            out.reference_rad[i] = s.reference_rad[i] as f64;
            out.torque_nm[i] = s.torque_nm[i] as f64;
            out.voltage_v[i] = out.torque_nm[i] / info.torque_per_volt[i];
            // The protocol carries the reference position only; its rate
            // is the difference of consecutive samples while tracking.
            out.reference_velocity_rad_s[i] = if out.mode[i] == crate::rig::AxisMode::Track {
                (out.reference_rad[i] - self.last_ref_rad[i]) / dt
            } else {
                0.0
            };
            self.last_ref_rad[i] = out.reference_rad[i];
        }
        out
    }

    /// A HelloAck: believed only if sane (`rigproto::check`); the session's
    /// limits and telemetry checks come from it. A refused one is said
    /// once, and the host goes on waiting (a later HelloAck may be sane).
    fn accept_hello_ack(&mut self, a: &proto::HelloAck) -> bool {
        let refused = if a.version == 0 {
            Some(
                RigRefusal::VersionMismatch {
                    device_min: a.device_min_version,
                    device_max: a.device_max_version,
                    host: proto::PROTOCOL_VERSION,
                }
                .to_string(),
            )
        } else {
            proto::check_hello_ack(a, proto::PROTOCOL_VERSION, proto::PROTOCOL_VERSION)
                .err()
                .map(|e| format!("the rig's {e}"))
        };
        if let Some(why) = refused {
            let first = self
                .shared
                .lock()
                .map(|mut s| s.hello_refused.replace(why.clone()).is_none())
                .unwrap_or(false);
            self.info = None;
            self.checker = None;
            if first {
                self.untrusted(why);
            }
            return false;
        }
        self.info = Some(DeviceInfo {
            rad_per_count: a
                .axes
                .map(|l| std::f64::consts::TAU / f64::from(l.counts_per_rev)),
            torque_per_volt: a.axes.map(|l| f64::from(l.torque_per_volt_nm_per_v)),
            servo_period_us: a.servo_period_us,
        });
        self.checker = Some(proto::TelemetryChecker::new(a));
        if let Ok(mut s) = self.shared.lock() {
            s.device = Some(*a);
        }
        self.link.up = true;
        true
    }

    pub(super) fn on_frame(
        &mut self,
        r: proto::Received,
        at: Instant,
        at_mono_us: u64,
        wire_len: usize,
    ) {
        use proto::Message as M;
        self.link.frames_received += 1;
        // Only a HelloAck or telemetry the host believes keeps the link up:
        // a board that answers commands but sends no usable data has lost
        // its link as surely as a silent one.
        let usable = match &r.message {
            M::HelloAck(a) => self.accept_hello_ack(a),
            M::Telemetry(b) => match self.checker.as_mut().map(|c| c.check_batch(b)) {
                Some(Ok(())) => true,
                Some(Err(e)) => {
                    self.rx_since.frames += 1;
                    self.untrusted(format!("{e} (batch seq {})", r.header.seq));
                    return;
                }
                None => false,
            },
            _ => false,
        };
        if !usable {
            self.rx_since.frames += 1;
        } else {
            self.rx_since = super::RxSince::default();
            self.last_rx = Some(at);
        }
        if let (true, Some(since)) = (usable, self.lost_since) {
            self.lost_since = None;
            self.link.up = true;
            let down_s = at.duration_since(since).as_secs_f64();
            self.emit(Telemetry::Link(LinkEvent::Restored { down_s }));
            // The session goes on: a device driven through the silence has
            // tripped its watchdog and says so in every sample (latched until
            // the user re-arms). Commands queued meanwhile are dropped: they
            // were meant for then. Whatever the device's state, it is
            // disarmed now: nothing the host asked for before the loss goes
            // on until the user arms again.
            self.outstanding = None;
            self.outgoing.clear();
            self.stream.iter_mut().for_each(|s| s.clear());
            self.queue_command(Command::Disarm);
        }
        match r.message {
            M::HelloAck(_) => {}
            M::Ack(a) => {
                if a.acked_type == proto::MessageKind::Heartbeat.code() {
                    if let Some(k) = self.echoes.iter().position(|(s, _)| *s == a.acked_seq) {
                        let (_, sent) = self.echoes[k];
                        self.echoes.drain(..=k);
                        let rtt_us = at.duration_since(sent).as_secs_f64() * 1e6;
                        self.link.round_trip_last_us = rtt_us;
                        self.link.round_trips += 1;
                        self.rtt_min_us = self.rtt_min_us.min(rtt_us);
                        self.rtts_us.push_back(rtt_us);
                        if self.rtts_us.len() > 256 {
                            self.rtts_us.pop_front();
                        }
                        // §9.3: the one-way floor is half the least round
                        // trip less the device's hold (no wire time on a pty).
                        let wire = if self.spec.is_pty() {
                            0.0
                        } else {
                            proto::clock::wire_time_us(22 + 26, self.spec.baud)
                        };
                        if self.rtts_us.len() >= 10 {
                            let floor = 0.5 * (self.rtt_min_us - a.hold_us as f64 - wire).max(0.0);
                            self.clock.set_latency_floor_us(floor);
                        }
                    }
                } else if self
                    .outstanding
                    .as_ref()
                    .is_some_and(|o| o.seq == a.acked_seq)
                {
                    self.outstanding = None;
                }
            }
            M::Refusal(f) => {
                let ours = self
                    .outstanding
                    .as_ref()
                    .filter(|o| o.seq == f.refused_seq)
                    .map(|o| o.attempts);
                if ours.is_some() {
                    self.outstanding = None;
                }
                // A re-sent segment whose first copy did arrive.
                let duplicate = ours.is_some_and(|n| n > 1)
                    && matches!(
                        f.reason,
                        proto::RefusalReason::OutOfOrder | proto::RefusalReason::StartInPast
                    );
                if !duplicate {
                    self.emit(Telemetry::Refused {
                        reason: RigRefusal::Device {
                            refused_type: f.refused_type,
                            reason: f.reason,
                            detail: f.detail,
                        },
                    });
                }
            }
            M::Fault(f) => {
                let key = (f.kind as u8, f.device_time_us);
                if self.latched != Some(key) {
                    self.latched = Some(key);
                    let trip: Trip = fault_to_trip(&f);
                    self.health.tripped = Some(trip);
                    self.emit(Telemetry::Trip(trip));
                }
            }
            M::Telemetry(b) => {
                let Some(info) = self.info else {
                    return;
                };
                let host_us = at_mono_us as f64
                    - if self.spec.is_pty() {
                        0.0
                    } else {
                        proto::clock::wire_time_us(wire_len, self.spec.baud)
                    };
                self.clock.add(b.tx_time_us, host_us.max(0.0) as u64);
                let rx_err = b.rx_errors;
                if let Some(prev) = self.device_rx_errors_last {
                    self.link.device_rx_errors += rx_err.wrapping_sub(prev) as u64;
                }
                self.device_rx_errors_last = Some(rx_err);
                self.dropped += b.dropped_samples as u64;
                let mut samples = Vec::with_capacity(b.samples().len());
                let mut launches = Vec::new();
                for s in b.samples() {
                    let smp = self.sample_from(s, &info);
                    self.last_sample_us = Some((s.time_us, at));
                    if s.flags.launched {
                        launches.push(smp.t_s);
                    }
                    samples.push(smp);
                }
                if let Some(last) = samples.last() {
                    self.health.t_s = last.t_s;
                    self.health.armed = last.armed;
                    self.health.steps = (last.t_s * 1e3).round() as u64;
                    if !last.tripped {
                        self.health.tripped = None;
                        self.latched = None;
                    }
                }
                self.emit(Telemetry::Samples(samples));
                for t_s in launches {
                    self.emit(Telemetry::Ball(BallEvent::Launched { t_s }));
                }
            }
            M::Hello(_)
            | M::Arm
            | M::Disarm
            | M::EStop
            | M::ClearFault
            | M::SetController { .. }
            | M::SetGains { .. }
            | M::SetLqg(_)
            | M::SetTiltModel(_)
            | M::SetPanModel(_)
            | M::SetPoint { .. }
            | M::TrajectorySegment(_)
            | M::VoltageProgram(_)
            | M::Idle { .. }
            | M::Launch(_)
            | M::Heartbeat(_) => {
                self.link.malformed += 1;
            }
        }
    }
}
