//! Host commands to frames: each command translated, trajectories streamed
//! as segments ahead of their start, and one frame at a time sent and
//! re-sent until its Ack or Refusal.

use super::{
    LinkThread, Outstanding, ACK_TIMEOUT_S, FOLLOW_LEAD_S, MAX_ATTEMPTS, SEGMENT_LOOKAHEAD_S,
};
use crate::rig::link::{axis_to_proto, controller_to_proto, trajectory_segments, us_from_s};
use crate::rig::{AxisId, Command, LinkEvent, RigRefusal, Telemetry};
use rigproto as proto;
use std::collections::VecDeque;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

impl LinkThread {
    /// Translate a command into frames (or, for trajectories, a stream).
    pub(super) fn queue_command(&mut self, c: Command) {
        use proto::Message as M;
        let clear_stream = |axis: AxisId, s: &mut [VecDeque<proto::TrajectorySegment>; 2]| {
            s[axis.index()].clear();
        };
        match c {
            Command::Arm => self.outgoing.push_back((M::Arm, "arm")),
            Command::Disarm => {
                self.stream.iter_mut().for_each(|s| s.clear());
                self.outgoing.push_back((M::Disarm, "disarm"));
            }
            Command::EStop => self.estop.store(true, Ordering::Release),
            Command::Rearm => {
                self.stream.iter_mut().for_each(|s| s.clear());
                self.outgoing.push_back((M::ClearFault, "re-arm"));
            }
            Command::SetController { axis, kind } => self.outgoing.push_back((
                M::SetController {
                    axis: axis_to_proto(axis),
                    kind: controller_to_proto(kind),
                },
                "controller",
            )),
            Command::SetGains(g) => {
                for a in AxisId::ALL {
                    let p = &g.pid[a.index()];
                    self.outgoing.push_back((
                        M::SetGains {
                            axis: axis_to_proto(a),
                            gains: proto::PidGains {
                                kp_nm_per_rad: p.kp_nm_per_rad as f32,
                                ki_nm_per_rad_s: p.ki_nm_per_rad_s as f32,
                                kd_nm_s_per_rad: p.kd_nm_s_per_rad as f32,
                                derivative_pole_rad_s: p.derivative_pole_rad_s as f32,
                                integrator_limit_nm: p.integrator_limit_nm as f32,
                            },
                        },
                        "gains",
                    ));
                }
            }
            Command::SetPoint { axis, position_rad } => {
                clear_stream(axis, &mut self.stream);
                self.outgoing.push_back((
                    M::SetPoint {
                        axis: axis_to_proto(axis),
                        position_rad: position_rad as f32,
                    },
                    "set point",
                ));
            }
            Command::Follow { axis, trajectory } => {
                let lead_us = us_from_s(FOLLOW_LEAD_S) + 2 * self.rtt_p50_us() as u64;
                let Some(now) = self.device_now_us() else {
                    self.emit(Telemetry::Refused {
                        reason: RigRefusal::NoDeviceTime,
                    });
                    return;
                };
                self.stream[axis.index()] =
                    trajectory_segments(axis, &trajectory, now + lead_us).into();
            }
            Command::FollowFrom {
                axis,
                trajectory,
                t0_s,
            } => {
                self.stream[axis.index()] =
                    trajectory_segments(axis, &trajectory, us_from_s(t0_s)).into();
            }
            Command::Voltage { axis, program } => {
                clear_stream(axis, &mut self.stream);
                self.outgoing.push_back((
                    M::VoltageProgram(proto::VoltageProgram {
                        axis: axis_to_proto(axis),
                        kick_voltage_v: program.kick_voltage_v as f32,
                        kick_duration_us: us_from_s(program.kick_duration_s).min(u32::MAX as u64)
                            as u32,
                        hold_voltage_v: program.hold_voltage_v as f32,
                        start_time_us: 0,
                    }),
                    "voltage program",
                ));
            }
            Command::Idle { axis } => {
                clear_stream(axis, &mut self.stream);
                self.outgoing.push_back((
                    M::Idle {
                        axis: axis_to_proto(axis),
                    },
                    "idle",
                ));
            }
            Command::Launch { speed_mps } => self.outgoing.push_back((
                M::Launch(proto::Launch {
                    fire_time_us: 0,
                    speed_mps: speed_mps.map_or(f32::NAN, |s| s as f32),
                }),
                "launch",
            )),
            // The link thread heartbeats on its own; the board's watchdog
            // is its own (HelloAck gives it).
            Command::Heartbeat | Command::SetWatchdog { .. } => {}
            Command::SetLqg(Some(params)) => self.outgoing.push_back((
                M::SetLqg(crate::rig::link::lqg_to_proto(&params)),
                "LQG design",
            )),
            // The board has no message to forget a design: the host's own
            // record of it is dropped, and selecting LQG then goes by the
            // board's answer.
            Command::SetLqg(None) => {}
            Command::SetTiltModel(cfg) => self.outgoing.push_back((
                M::SetTiltModel(crate::rig::link::tilt_model_to_proto(&cfg)),
                "tilt model",
            )),
            Command::SetPanModel(cfg) => self.outgoing.push_back((
                M::SetPanModel(crate::rig::link::tilt_model_to_proto(&cfg)),
                "pan model",
            )),
        }
    }

    /// Move due trajectory segments into the command queue.
    pub(super) fn stream_segments(&mut self) {
        let Some(now) = self.device_now_us() else {
            return;
        };
        let horizon = now + us_from_s(SEGMENT_LOOKAHEAD_S);
        for i in 0..2 {
            while self.stream[i]
                .front()
                .is_some_and(|s| s.start_time_us <= horizon)
            {
                if let Some(s) = self.stream[i].pop_front() {
                    self.outgoing
                        .push_back((proto::Message::TrajectorySegment(s), "trajectory segment"));
                }
            }
        }
    }

    pub(super) fn pump_commands(&mut self, now: Instant) {
        if self.info.is_none() {
            return;
        }
        let timeout = Duration::from_secs_f64(ACK_TIMEOUT_S.max(3.0 * self.rtt_p50_us() * 1e-6));
        if let Some(o) = &self.outstanding {
            if now.duration_since(o.sent) < timeout {
                return;
            }
            if o.attempts >= MAX_ATTEMPTS {
                let what = o.what;
                self.outstanding = None;
                // Not a refusal: the link failed to carry it.
                self.emit(Telemetry::Link(LinkEvent::NoAnswer {
                    what: what.to_string(),
                    attempts: MAX_ATTEMPTS,
                }));
                return;
            }
            let (msg, attempts, what) = (o.msg, o.attempts, o.what);
            if let Some(seq) = self.write(&msg) {
                self.outstanding = Some(Outstanding {
                    msg,
                    seq,
                    sent: now,
                    attempts: attempts + 1,
                    what,
                });
            }
            return;
        }
        if let Some((msg, what)) = self.outgoing.pop_front() {
            if let Some(seq) = self.write(&msg) {
                self.outstanding = Some(Outstanding {
                    msg,
                    seq,
                    sent: now,
                    attempts: 1,
                    what,
                });
            }
        }
    }
}
