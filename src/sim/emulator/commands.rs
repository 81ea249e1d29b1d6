//! Host messages handled: the Hello negotiation, each command by type,
//! the e-stop and trajectory segments queued per axis.

use super::{log_event, Device, FIRMWARE_ID, SAMPLES_PER_BATCH, SEGMENT_QUEUE_DEPTH};
use crate::control::trajectory::MAX_SEGMENTS;
use crate::rig::link::{axis_from_proto, controller_from_proto, trajectory_from_segments};
use crate::rig::{AxisId, Command, ControllerKind, Rig};
use rigproto as proto;
use serde_json::json;
use std::time::{Duration, Instant};

impl Device {
    fn hello(&mut self, h: &proto::Header, hello: &proto::Hello, at: Instant) {
        let v = proto::PROTOCOL_VERSION;
        let version = if hello.min_version <= v && v <= hello.max_version {
            v
        } else {
            0
        };
        if let (Some(after), Ok(mut cut)) = (self.opts.disconnect_after_s, self.cut.lock()) {
            if cut.start.is_none() {
                let s = at + Duration::from_secs_f64(after);
                cut.start = Some(s);
                cut.end = self
                    .opts
                    .disconnect_for_s
                    .map(|d| s + Duration::from_secs_f64(d));
            }
        }
        // A new session: disarmed, queues cleared; a latched fault stays.
        self.forward(h, Command::Disarm);
        self.armed = false;
        self.clear_queues();
        self.batch.clear();
        self.encoder = proto::FrameEncoder::new();
        self.negotiated = version != 0;
        let ack = proto::HelloAck {
            version,
            device_min_version: v,
            device_max_version: v,
            capabilities: proto::Capabilities(
                proto::Capabilities::PID
                    | proto::Capabilities::LQG_PAN
                    | proto::Capabilities::TRAJECTORY
                    | proto::Capabilities::VOLTAGE_PROGRAM
                    | proto::Capabilities::LAUNCHER
                    | proto::Capabilities::MODEL_TILT,
            ),
            device_time_us: self.clock.now_us(),
            firmware_id: FIRMWARE_ID,
            servo_period_us: (self.profile.servo.period_s * 1e6).round() as u16,
            samples_per_batch: SAMPLES_PER_BATCH as u8,
            segment_queue_depth: SEGMENT_QUEUE_DEPTH as u8,
            watchdog_timeout_us: (self.opts.watchdog_s * 1e6) as u32,
            device_max_frame_len: proto::MAX_FRAME_LEN as u16,
            axes: self.limits(),
        };
        log_event(
            &mut self.log,
            json!({"t_us": self.clock.now_us(), "event": "hello", "version": version,
                   "device_epoch_monotonic_us": self.clock.epoch_monotonic_us()}),
        );
        self.send(proto::Message::HelloAck(ack));
    }

    /// One frame that passed the link checks.
    pub(super) fn handle(&mut self, r: proto::Received, at: Instant) {
        use proto::Message as M;
        let h = r.header;
        if let M::EStop = r.message {
            self.estop(&h, at);
            return;
        }
        if let M::Hello(hello) = &r.message {
            self.hello(&h, hello, at);
            return;
        }
        if !self.negotiated {
            self.refuse(&h, proto::RefusalReason::NotNegotiated, f32::NAN);
            return;
        }
        match r.message {
            M::Arm => {
                if let Some(f) = self.latched {
                    self.refuse(&h, proto::RefusalReason::FaultLatched, f.kind as u8 as f32);
                    return;
                }
                self.forward(&h, Command::Arm);
                self.armed = true;
                self.ack(&h, at);
            }
            M::Disarm => {
                self.forward(&h, Command::Disarm);
                self.armed = false;
                self.clear_queues();
                self.ack(&h, at);
            }
            M::ClearFault => {
                self.forward(&h, Command::Rearm);
                self.latched = None;
                self.armed = false;
                self.clear_queues();
                self.ack(&h, at);
                log_event(
                    &mut self.log,
                    json!({"t_us": self.clock.now_us(), "event": "fault_cleared"}),
                );
            }
            M::SetController { axis, kind } => {
                let axis = axis_from_proto(axis);
                let kind = controller_from_proto(kind);
                if kind == ControllerKind::Lqg && axis != AxisId::Pan {
                    self.refuse(&h, proto::RefusalReason::Unsupported, f32::NAN);
                    return;
                }
                if kind == ControllerKind::Lqg && !self.lqg_loaded {
                    self.refuse(&h, proto::RefusalReason::NoLqgDesign, f32::NAN);
                    return;
                }
                if kind == ControllerKind::Model {
                    let (loaded, reason) = match axis {
                        AxisId::Pan => (self.pan_model_loaded, proto::RefusalReason::NoPanModel),
                        AxisId::Tilt => (self.tilt_model_loaded, proto::RefusalReason::NoTiltModel),
                    };
                    if !loaded {
                        self.refuse(&h, reason, f32::NAN);
                        return;
                    }
                }
                self.axes[axis.index()].controller = kind;
                self.forward(&h, Command::SetController { axis, kind });
                self.ack(&h, at);
            }
            M::SetGains { axis, gains } => {
                let g = [
                    gains.kp_nm_per_rad,
                    gains.ki_nm_per_rad_s,
                    gains.kd_nm_s_per_rad,
                    gains.derivative_pole_rad_s,
                    gains.integrator_limit_nm,
                ];
                if let Some(bad) = g.iter().find(|v| !v.is_finite()) {
                    self.refuse(&h, proto::RefusalReason::NotFinite, *bad);
                    return;
                }
                if let Some(bad) = g.iter().find(|v| **v < 0.0) {
                    self.refuse(&h, proto::RefusalReason::OutOfRange, *bad);
                    return;
                }
                let i = axis_from_proto(axis).index();
                let pid = &mut self.gains.pid[i];
                pid.kp_nm_per_rad = gains.kp_nm_per_rad as f64;
                pid.ki_nm_per_rad_s = gains.ki_nm_per_rad_s as f64;
                pid.kd_nm_s_per_rad = gains.kd_nm_s_per_rad as f64;
                pid.derivative_pole_rad_s = gains.derivative_pole_rad_s as f64;
                pid.integrator_limit_nm = gains.integrator_limit_nm as f64;
                let gs = Box::new(self.gains.clone());
                self.forward(&h, Command::SetGains(gs));
                self.ack(&h, at);
            }
            M::SetLqg(d) => {
                // The board's loop runs the host's design: it designs nothing.
                let params = crate::rig::link::lqg_from_proto(&d);
                if let Err(r) = params.check() {
                    let v = match r {
                        rigloop::Refusal::BadParameter { value, .. } => value as f32,
                        _ => f32::NAN,
                    };
                    self.refuse(&h, proto::RefusalReason::NotFinite, v);
                    return;
                }
                self.lqg_loaded = true;
                self.forward(&h, Command::SetLqg(Some(Box::new(params))));
                self.ack(&h, at);
            }
            M::SetTiltModel(t) | M::SetPanModel(t) => {
                let pan = matches!(r.message, M::SetPanModel(_));
                let cfg = crate::rig::link::tilt_model_from_proto(&t);
                if let Err(r) = cfg.check() {
                    let v = match r {
                        rigloop::Refusal::BadParameter { value, .. } => value as f32,
                        _ => f32::NAN,
                    };
                    let reason = if v.is_finite() {
                        proto::RefusalReason::OutOfRange
                    } else {
                        proto::RefusalReason::NotFinite
                    };
                    self.refuse(&h, reason, v);
                    return;
                }
                let (i, loaded, starts) = if pan {
                    (0, self.pan_model_loaded, self.pan_starts_on_model)
                } else {
                    (1, self.tilt_model_loaded, self.tilt_starts_on_model)
                };
                if !loaded && starts && self.axes[i].controller == ControllerKind::Pid {
                    // As the loop does (`rigloop::ServoLoop::set_tilt_model`).
                    self.axes[i].controller = ControllerKind::Model;
                }
                let cfg = Box::new(cfg);
                if pan {
                    self.pan_model_loaded = true;
                    self.forward(&h, Command::SetPanModel(cfg));
                } else {
                    self.tilt_model_loaded = true;
                    self.forward(&h, Command::SetTiltModel(cfg));
                }
                self.ack(&h, at);
            }
            M::SetPoint { axis, position_rad } => {
                if !self.require_armed(&h) {
                    return;
                }
                let a = axis_from_proto(axis);
                let lim = self.limits()[a.index()];
                if !position_rad.is_finite() {
                    self.refuse(&h, proto::RefusalReason::NotFinite, position_rad);
                    return;
                }
                if position_rad < lim.position_min_rad || position_rad > lim.position_max_rad {
                    self.refuse(&h, proto::RefusalReason::OutOfRange, position_rad);
                    return;
                }
                self.axes[a.index()].queue.clear();
                self.axes[a.index()].sent_window.clear();
                self.forward(
                    &h,
                    Command::SetPoint {
                        axis: a,
                        position_rad: position_rad as f64,
                    },
                );
                self.ack(&h, at);
            }
            M::TrajectorySegment(seg) => self.segment(&h, seg, at),
            M::VoltageProgram(vp) => {
                if !self.require_armed(&h) {
                    return;
                }
                let v = [vp.kick_voltage_v, vp.hold_voltage_v];
                if let Some(bad) = v.iter().find(|v| !v.is_finite()) {
                    self.refuse(&h, proto::RefusalReason::NotFinite, *bad);
                    return;
                }
                let a = axis_from_proto(vp.axis);
                let program = crate::rig::VoltageProgram {
                    kick_voltage_v: vp.kick_voltage_v as f64,
                    kick_duration_s: vp.kick_duration_us as f64 * 1e-6,
                    hold_voltage_v: vp.hold_voltage_v as f64,
                };
                self.axes[a.index()].queue.clear();
                self.axes[a.index()].sent_window.clear();
                if vp.start_time_us > self.clock.now_us() {
                    self.pending_voltage.push((vp.start_time_us, a, program));
                } else {
                    self.forward(&h, Command::Voltage { axis: a, program });
                }
                self.ack(&h, at);
            }
            M::Idle { axis } => {
                let a = axis_from_proto(axis);
                self.axes[a.index()].queue.clear();
                self.axes[a.index()].sent_window.clear();
                self.forward(&h, Command::Idle { axis: a });
                self.ack(&h, at);
            }
            M::Launch(l) => {
                if !self.require_armed(&h) {
                    return;
                }
                let speed = if l.speed_mps.is_nan() {
                    None
                } else if l.speed_mps.is_finite() && l.speed_mps > 0.0 {
                    Some(l.speed_mps as f64)
                } else {
                    self.refuse(&h, proto::RefusalReason::OutOfRange, l.speed_mps);
                    return;
                };
                if l.fire_time_us > self.clock.now_us() {
                    self.pending_launch.push((l.fire_time_us, speed));
                } else {
                    self.forward(&h, Command::Launch { speed_mps: speed });
                }
                self.ack(&h, at);
            }
            M::Heartbeat(hb) => {
                if hb.echo {
                    self.ack(&h, at);
                }
            }
            M::HelloAck(_) | M::Ack(_) | M::Refusal(_) | M::Fault(_) | M::Telemetry(_) => {
                self.refuse(&h, proto::RefusalReason::UnknownType, f32::NAN);
            }
            M::Hello(_) | M::EStop => {}
        }
    }

    fn estop(&mut self, h: &proto::Header, at: Instant) {
        let _ = self.rig.send(Command::EStop);
        self.armed = false;
        self.clear_queues();
        if self.latched.is_none() {
            self.latched = Some(proto::Fault {
                kind: proto::FaultKind::EStop,
                axis: None,
                value: 0.0,
                device_time_us: self.clock.now_us(),
            });
        }
        self.ack(h, at);
    }

    fn segment(&mut self, h: &proto::Header, seg: proto::TrajectorySegment, at: Instant) {
        if !self.require_armed(h) {
            return;
        }
        if seg.coefficients.iter().any(|c| !c.is_finite()) {
            self.refuse(h, proto::RefusalReason::NotFinite, f32::NAN);
            return;
        }
        let now = self.clock.now_us();
        if seg.start_time_us < now {
            let late_s = (now - seg.start_time_us) as f32 * 1e-6;
            self.refuse(h, proto::RefusalReason::StartInPast, late_s);
            return;
        }
        let ax = &mut self.axes[axis_from_proto(seg.axis).index()];
        if seg.replace {
            // The segment being followed stays until the new one starts.
            ax.queue.retain(|s| {
                s.start_time_us <= now && now < s.start_time_us.saturating_add(s.duration_us as u64)
            });
        } else if ax.queue.back().is_some_and(|last| {
            seg.start_time_us < last.start_time_us.saturating_add(last.duration_us as u64)
        }) {
            self.refuse(h, proto::RefusalReason::OutOfOrder, f32::NAN);
            return;
        }
        let ax = &mut self.axes[axis_from_proto(seg.axis).index()];
        if ax.queue.len() >= SEGMENT_QUEUE_DEPTH {
            self.refuse(
                h,
                proto::RefusalReason::QueueFull,
                SEGMENT_QUEUE_DEPTH as f32,
            );
            return;
        }
        ax.queue.push_back(seg);
        self.last_forwarded = Some((h.seq, h.type_code));
        self.refresh_follow(axis_from_proto(seg.axis));
        self.ack(h, at);
    }

    /// Hand the loop the segments it needs next: the one in force and the
    /// following ones, at most the loop's `MAX_SEGMENTS`, re-sent whenever
    /// that window moves (the loop tracks on without a bump).
    pub(super) fn refresh_follow(&mut self, axis: AxisId) {
        let now = self.clock.now_us();
        let ax = &mut self.axes[axis.index()];
        while ax.queue.len() > 1 {
            let s = ax.queue[0];
            if s.start_time_us.saturating_add(s.duration_us as u64) <= now {
                ax.queue.pop_front();
            } else {
                break;
            }
        }
        let window: Vec<proto::TrajectorySegment> =
            ax.queue.iter().take(MAX_SEGMENTS).copied().collect();
        let starts: Vec<u64> = window.iter().map(|s| s.start_time_us).collect();
        if starts.is_empty() || starts == ax.sent_window {
            return;
        }
        ax.sent_window = starts;
        if let Some((trajectory, t0_s)) = trajectory_from_segments(&window) {
            let _ = self.rig.send(Command::FollowFrom {
                axis,
                trajectory: Box::new(trajectory),
                t0_s,
            });
        }
    }
}
