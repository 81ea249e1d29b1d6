//! The board's own duties around the loop: frames out (acks, refusals,
//! faults, telemetry batches), commands forwarded, the loop's telemetry
//! drained and timed work (due segments, voltage programs, launches).

use super::{log_event, refusal_to_proto, Device, Outgoing, SAMPLES_PER_BATCH};
use crate::profile::Profile;
use crate::rig::link::{mode_to_proto, trip_reason_to_fault};
use crate::rig::{AxisId, Command, Rig, Sample, Telemetry, TripReason};
use crossbeam_channel::TrySendError;
use rigproto as proto;
use serde_json::json;
use std::time::{Duration, Instant};

impl Device {
    pub(super) fn limits(&self) -> [proto::AxisLimits; 2] {
        self.limits
    }

    pub(super) fn compute_limits(p: &Profile) -> [proto::AxisLimits; 2] {
        let safety = crate::control::safety::safety_config(p);
        [(&p.pan, 0usize), (&p.tilt, 1usize)].map(|(a, i)| proto::AxisLimits {
            counts_per_rev: a.encoder_counts_per_rev,
            torque_limit_nm: safety.axes[i].torque_limit_nm as f32,
            velocity_limit_rad_s: safety.axes[i].velocity_limit_rad_s as f32,
            position_min_rad: safety.axes[i].position_min_rad as f32,
            position_max_rad: safety.axes[i].position_max_rad as f32,
            torque_per_volt_nm_per_v: a.torque_per_volt_nm_per_v() as f32,
            max_voltage_v: a.max_voltage_v as f32,
        })
    }

    pub(super) fn link_cut(&self, t: Instant) -> bool {
        self.cut.lock().map(|c| c.cut_at(t)).unwrap_or(false)
    }

    /// Encode, inject faults, queue for the writer.
    pub(super) fn send(&mut self, msg: proto::Message) {
        let now = Instant::now();
        if self.link_cut(now) {
            // The UART still sends (the sequence moves on); the bytes go nowhere.
            let mut buf = [0u8; proto::MAX_ENCODED_LEN];
            let _ = self.encoder.encode(&msg, &mut buf);
            return;
        }
        let mut buf = [0u8; proto::MAX_ENCODED_LEN];
        let n = match self.encoder.encode(&msg, &mut buf) {
            Ok((_, n)) => n,
            Err(e) => {
                log_event(
                    &mut self.log,
                    json!({"t_us": self.clock.now_us(), "event": "encode_error", "detail": e.to_string()}),
                );
                return;
            }
        };
        self.stats.frames_sent += 1;
        let Some(bytes) = self.inject.apply(buf[..n].to_vec()) else {
            return;
        };
        let out = Outgoing {
            due: now + self.latency,
            bytes,
        };
        if let Err(TrySendError::Full(_)) = self.out_tx.try_send(out) {
            if let proto::Message::Telemetry(b) = msg {
                self.stats.telemetry_dropped_samples += b.samples().len() as u64;
                self.dropped_samples = self
                    .dropped_samples
                    .saturating_add(b.samples().len() as u16);
            }
        }
    }

    pub(super) fn ack(&mut self, h: &proto::Header, at: Instant) {
        let now = Instant::now();
        let ack = proto::Ack {
            acked_seq: h.seq,
            acked_type: h.type_code,
            hold_us: now.saturating_duration_since(at).as_micros() as u32,
            device_time_us: self.clock.now_us(),
        };
        self.send(proto::Message::Ack(ack));
    }

    pub(super) fn refuse(&mut self, h: &proto::Header, reason: proto::RefusalReason, detail: f32) {
        let r = proto::Refusal {
            refused_seq: h.seq,
            refused_type: h.type_code,
            reason,
            detail,
            device_time_us: self.clock.now_us(),
        };
        self.send(proto::Message::Refusal(r));
    }

    pub(super) fn forward(&mut self, h: &proto::Header, cmd: Command) {
        self.last_forwarded = Some((h.seq, h.type_code));
        if let Err(e) = self.rig.send(cmd) {
            log_event(
                &mut self.log,
                json!({"t_us": self.clock.now_us(), "event": "loop_error", "detail": e.to_string()}),
            );
        }
    }

    pub(super) fn require_armed(&mut self, h: &proto::Header) -> bool {
        if self.latched.is_some() {
            self.refuse(h, proto::RefusalReason::FaultLatched, f32::NAN);
            return false;
        }
        if !self.armed {
            self.refuse(h, proto::RefusalReason::NotArmed, f32::NAN);
            return false;
        }
        true
    }

    pub(super) fn clear_queues(&mut self) {
        for a in &mut self.axes {
            a.queue.clear();
            a.sent_window.clear();
        }
        self.pending_voltage.clear();
        self.pending_launch.clear();
    }

    fn device_sample(&mut self, s: &Sample) -> proto::TelemetrySample {
        let limits = self.limits();
        let clamp_i32 = |c: i64| c.clamp(i32::MIN as i64, i32::MAX as i64) as i32;
        // The launch flag goes on the first sample at or after the launch
        // (the loop's samples up to it may come after its event).
        let launched = self.launch_at_s.is_some_and(|t| s.t_s >= t - 1e-9);
        if launched {
            self.launch_at_s = None;
        }
        proto::TelemetrySample {
            time_us: crate::rig::link::us_from_s(s.t_s),
            counts: [clamp_i32(s.counts[0]), clamp_i32(s.counts[1])],
            torque_nm: [s.torque_nm[0] as f32, s.torque_nm[1] as f32],
            velocity_est_rad_s: [
                s.velocity_est_rad_s[0] as f32,
                s.velocity_est_rad_s[1] as f32,
            ],
            reference_rad: [s.reference_rad[0] as f32, s.reference_rad[1] as f32],
            mode: [mode_to_proto(s.mode[0]), mode_to_proto(s.mode[1])],
            controller: [0, 1]
                .map(|i| crate::rig::link::controller_to_proto(self.axes[i].controller)),
            flags: proto::SampleFlags {
                armed: s.armed,
                fault_latched: s.tripped || self.latched.is_some(),
                torque_clamped: [0, 1].map(|i| {
                    s.torque_nm[i].abs() >= limits[i].torque_limit_nm as f64 * (1.0 - 1e-6)
                }),
                launched,
                overrun: false,
            },
        }
    }

    /// Everything the loop streamed since the last tick.
    pub(super) fn drain_loop(&mut self) {
        let truth = self.rig.truth_events();
        while let Ok(ev) = truth.try_recv() {
            self.on_truth(&ev);
        }
        let rx = self.rig.telemetry().clone();
        while let Ok(t) = rx.try_recv() {
            match t {
                Telemetry::Samples(samples) => {
                    if let Some(last) = samples.last() {
                        self.clock
                            .observe(crate::rig::link::us_from_s(last.t_s), Instant::now());
                    }
                    for s in &samples {
                        let nonzero = s.voltage_v.iter().any(|v| *v != 0.0);
                        if self.last_voltage_nonzero && !nonzero {
                            log_event(
                                &mut self.log,
                                json!({"t_us": crate::rig::link::us_from_s(s.t_s), "event": "voltage_zero",
                                       "after_watchdog": self.zero_after_watchdog}),
                            );
                        }
                        if self.zero_after_watchdog && !nonzero {
                            self.zero_after_watchdog = false;
                        }
                        self.last_voltage_nonzero = nonzero;
                        let ds = self.device_sample(s);
                        self.batch.push(ds);
                        if self.batch.len() >= SAMPLES_PER_BATCH {
                            self.flush_batch();
                        }
                    }
                    for a in AxisId::ALL {
                        self.refresh_follow(a);
                    }
                }
                Telemetry::Trip(trip) => {
                    self.armed = false;
                    self.clear_queues();
                    if trip.reason == TripReason::Watchdog {
                        self.stats.watchdog_trips += 1;
                        self.zero_after_watchdog = true;
                        let t_us = crate::rig::link::us_from_s(trip.t_s);
                        log_event(
                            &mut self.log,
                            json!({"t_us": t_us, "event": "watchdog", "last_valid_us": self.last_valid_us,
                                   "silence_us": t_us.saturating_sub(self.last_valid_us)}),
                        );
                    }
                    let fault = proto::Fault {
                        kind: trip_reason_to_fault(trip.reason),
                        axis: trip.axis.map(crate::rig::link::axis_to_proto),
                        value: trip.value as f32,
                        device_time_us: crate::rig::link::us_from_s(trip.t_s),
                    };
                    if self.latched.is_none() || trip.reason == TripReason::EStop {
                        self.latched = Some(fault);
                    }
                    log_event(
                        &mut self.log,
                        json!({"t_us": fault.device_time_us, "event": "fault",
                               "kind": format!("{:?}", fault.kind), "value": fault.value}),
                    );
                    self.send_fault(fault);
                }
                // All the host learns of a ball: the launch flag in the next sample.
                Telemetry::Ball(crate::rig::BallEvent::Launched { t_s }) => {
                    self.launch_at_s = Some(t_s)
                }
                Telemetry::Reached { .. } | Telemetry::Link(_) => {}
                Telemetry::Refused { reason } => {
                    log_event(
                        &mut self.log,
                        json!({"t_us": self.clock.now_us(), "event": "loop_refused", "reason": reason.to_string()}),
                    );
                    if let Some((seq, type_code)) = self.last_forwarded {
                        let h = proto::Header {
                            version: proto::PROTOCOL_VERSION,
                            type_code,
                            seq,
                            payload_len: 0,
                        };
                        let why = refusal_to_proto(&reason);
                        self.refuse(&h, why, f32::NAN);
                    }
                }
            }
        }
    }

    /// The world's ball: a launch is shown to the camera; all of it is the
    /// world's truth, logged for scoring only (the host learns only of the
    /// launch, from the sample's flag).
    fn on_truth(&mut self, ev: &crate::sim::score::TruthEvent) {
        use crate::sim::score::TruthEvent as B;
        let us = crate::rig::link::us_from_s;
        let e = match *ev {
            B::Launched {
                t_s,
                speed_mps,
                tilt_from_vertical_rad,
                azimuth_rad,
            } => {
                let epoch = self.clock.epoch;
                if let Some(c) = self.camera.as_mut() {
                    c.on_launch(ev, epoch);
                }
                json!({"t_us": us(t_s), "event": "ball_launched", "t_s": t_s, "speed_mps": speed_mps,
                       "tilt_from_vertical_rad": tilt_from_vertical_rad, "azimuth_rad": azimuth_rad})
            }
            B::CrossedZone {
                t_s,
                speed_mps,
                radial_offset_m,
                swing_offset_m,
            } => {
                json!({"t_us": us(t_s), "event": "ball_crossed_zone", "t_s": t_s, "speed_mps": speed_mps,
                        "radial_offset_m": radial_offset_m, "swing_offset_m": swing_offset_m})
            }
            B::Struck {
                t_s,
                paddle_speed_mps,
                ball_speed_mps,
                face_offset_m,
                height_m,
                radial_offset_m,
                swing_offset_m,
            } => json!({"t_us": us(t_s), "event": "ball_struck", "t_s": t_s,
                        "paddle_speed_mps": paddle_speed_mps, "ball_speed_mps": ball_speed_mps,
                        "face_offset_m": face_offset_m, "height_m": height_m,
                        "radial_offset_m": radial_offset_m, "swing_offset_m": swing_offset_m}),
            B::Landed {
                t_s,
                distance_m,
                range_m,
                lateral_m,
            } => {
                json!({"t_us": us(t_s), "event": "ball_landed", "t_s": t_s, "distance_m": distance_m,
                        "range_m": range_m, "lateral_m": lateral_m})
            }
        };
        log_event(&mut self.log, e);
    }

    fn send_fault(&mut self, f: proto::Fault) {
        if self.negotiated {
            self.send(proto::Message::Fault(f));
        }
        self.last_fault_sent = Instant::now();
    }

    fn flush_batch(&mut self) {
        let samples = std::mem::take(&mut self.batch);
        if !self.negotiated {
            return;
        }
        let mut b = proto::TelemetryBatch::new(0);
        for s in samples {
            let _ = b.push(s);
        }
        // A batch that waited (a stalled host machine) is stamped at most
        // 65.535 ms after its first sample: late-looking, so the host's
        // lower-envelope clock fit passes over it.
        let base = b.base_time_us();
        b.tx_time_us = self.clock.now_us().clamp(base, base + u16::MAX as u64);
        b.dropped_samples = std::mem::take(&mut self.dropped_samples);
        let c = self.decoder.counters();
        b.rx_errors = c
            .crc_errors
            .wrapping_add(c.framing_errors)
            .wrapping_add(c.oversize) as u16;
        self.send(proto::Message::Telemetry(b));
    }

    /// A latched fault is repeated once a second (§5).
    pub(super) fn repeat_fault(&mut self, now: Instant) {
        if let Some(f) = self.latched {
            if now.duration_since(self.last_fault_sent) >= Duration::from_secs(1) {
                self.send_fault(f);
            }
        }
    }

    pub(super) fn timed(&mut self) {
        let now = self.clock.now_us();
        let h = proto::Header {
            version: proto::PROTOCOL_VERSION,
            type_code: 0,
            seq: 0,
            payload_len: 0,
        };
        let due: Vec<_> = self
            .pending_voltage
            .iter()
            .filter(|p| p.0 <= now)
            .copied()
            .collect();
        self.pending_voltage.retain(|p| p.0 > now);
        for (_, axis, program) in due {
            self.forward(&h, Command::Voltage { axis, program });
        }
        let due: Vec<_> = self
            .pending_launch
            .iter()
            .filter(|p| p.0 <= now)
            .copied()
            .collect();
        self.pending_launch.retain(|p| p.0 > now);
        for (_, speed_mps) in due {
            self.forward(&h, Command::Launch { speed_mps });
        }
    }
}
