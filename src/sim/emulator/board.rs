//! The board's std shell: `rigboard::BoardIo` on the emulator's port
//! (encoded frames through the fault injector to the writer thread), its
//! simulated rig (the board's loop commands as `Command`s) and its JSON
//! event log; and the loop's telemetry drained into the board.

use super::camera::EmulatorCamera;
use super::clock::DeviceClock;
use super::faults::{Injector, LinkCut};
use super::wire::{log_event, EventLog, Outgoing};
use super::{refusal_to_proto, Device, EmulatorOptions, EmulatorStats};
use crate::control::servo::LoopCommand;
use crate::profile::Profile;
use crate::rig::link::us_from_s;
use crate::rig::{Command, GainSet, Rig, Telemetry};
use crate::sim::rig::SimRig;
use crossbeam_channel::{Sender, TrySendError};
use rigboard::{BoardCommand, BoardEvent, BoardIo};
use rigproto as proto;
use serde_json::json;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Everything around the board: the plant, the port, the clock, the log.
pub(super) struct Shell {
    pub(super) rig: SimRig,
    /// The gain set the rig's `SetGains` carries (the board's PID gains in
    /// the profile's LQR and Kalman weights, which the board does not use).
    pub(super) gains: GainSet,
    pub(super) clock: DeviceClock,
    pub(super) out_tx: Sender<Outgoing>,
    pub(super) inject: Injector,
    pub(super) latency: Duration,
    pub(super) cut: Arc<Mutex<LinkCut>>,
    pub(super) opts: EmulatorOptions,
    pub(super) log: EventLog,
    pub(super) stats: EmulatorStats,
    pub(super) last_voltage_nonzero: bool,
    pub(super) zero_after_watchdog: bool,
    /// When the frame being handled arrived (a Hello starts the cut's clock).
    pub(super) arrived_at: Instant,
    /// `--camera-dir`: the world's camera writing each launch's frames.
    pub(super) camera: Option<EmulatorCamera>,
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

impl Shell {
    pub(super) fn link_cut(&self, t: Instant) -> bool {
        self.cut.lock().map(|c| c.cut_at(t)).unwrap_or(false)
    }

    /// The board's loop command as the simulated rig's.
    fn rig_command(&mut self, cmd: LoopCommand) -> Command {
        match cmd {
            LoopCommand::Arm => Command::Arm,
            LoopCommand::Disarm => Command::Disarm,
            LoopCommand::EStop => Command::EStop,
            LoopCommand::Rearm => Command::Rearm,
            LoopCommand::SetController { axis, kind } => Command::SetController { axis, kind },
            LoopCommand::SetPidGains(g) => {
                for (pid, g) in self.gains.pid.iter_mut().zip(g) {
                    pid.kp_nm_per_rad = g.kp_nm_per_rad;
                    pid.ki_nm_per_rad_s = g.ki_nm_per_rad_s;
                    pid.kd_nm_s_per_rad = g.kd_nm_s_per_rad;
                    pid.derivative_pole_rad_s = g.derivative_pole_rad_s;
                    pid.integrator_limit_nm = g.integrator_limit_nm;
                }
                Command::SetGains(Box::new(self.gains.clone()))
            }
            LoopCommand::SetLqg(p) => Command::SetLqg(p.map(Box::new)),
            LoopCommand::SetTiltModel(c) => Command::SetTiltModel(Box::new(c)),
            LoopCommand::SetPanModel(c) => Command::SetPanModel(Box::new(c)),
            LoopCommand::SetPoint { axis, position_rad } => {
                Command::SetPoint { axis, position_rad }
            }
            LoopCommand::Follow { axis, trajectory } => Command::Follow {
                axis,
                trajectory: Box::new(trajectory),
            },
            LoopCommand::FollowFrom {
                axis,
                trajectory,
                t0_s,
            } => Command::FollowFrom {
                axis,
                trajectory: Box::new(trajectory),
                t0_s,
            },
            LoopCommand::Voltage { axis, program } => Command::Voltage { axis, program },
            LoopCommand::Idle { axis } => Command::Idle { axis },
            LoopCommand::Heartbeat => Command::Heartbeat,
            LoopCommand::SetWatchdog { timeout_s } => Command::SetWatchdog { timeout_s },
        }
    }
}

impl BoardIo for Shell {
    /// Inject faults and queue for the writer.
    fn send(&mut self, frame: &[u8], message: &proto::Message) -> bool {
        let now = Instant::now();
        if self.link_cut(now) {
            // The UART still sends (the sequence moved on); the bytes go nowhere.
            return true;
        }
        self.stats.frames_sent += 1;
        let Some(bytes) = self.inject.apply(frame.to_vec()) else {
            return true;
        };
        let out = Outgoing {
            due: now + self.latency,
            bytes,
        };
        if let Err(TrySendError::Full(_)) = self.out_tx.try_send(out) {
            if let proto::Message::Telemetry(b) = message {
                self.stats.telemetry_dropped_samples += b.samples().len() as u64;
            }
            return false;
        }
        true
    }

    fn command(&mut self, command: BoardCommand) {
        let cmd = match command {
            BoardCommand::Loop(c) => self.rig_command(c),
            BoardCommand::Launch { speed_mps } => Command::Launch { speed_mps },
        };
        if let Err(e) = self.rig.send(cmd) {
            log_event(
                &mut self.log,
                json!({"t_us": self.clock.now_us(), "event": "loop_error", "detail": e.to_string()}),
            );
        }
    }

    fn event(&mut self, event: BoardEvent) {
        match event {
            BoardEvent::Hello { t_us, version } => {
                // The injected disconnection counts from the first Hello.
                if let (Some(after), Ok(mut cut)) = (self.opts.disconnect_after_s, self.cut.lock())
                {
                    if cut.start.is_none() {
                        let s = self.arrived_at + Duration::from_secs_f64(after);
                        cut.start = Some(s);
                        cut.end = self
                            .opts
                            .disconnect_for_s
                            .map(|d| s + Duration::from_secs_f64(d));
                    }
                }
                log_event(
                    &mut self.log,
                    json!({"t_us": t_us, "event": "hello", "version": version,
                           "device_epoch_monotonic_us": self.clock.epoch_monotonic_us()}),
                );
            }
            BoardEvent::FaultCleared { t_us } => {
                log_event(
                    &mut self.log,
                    json!({"t_us": t_us, "event": "fault_cleared"}),
                );
            }
            BoardEvent::Watchdog {
                t_us,
                last_valid_us,
                silence_us,
            } => {
                self.zero_after_watchdog = true;
                log_event(
                    &mut self.log,
                    json!({"t_us": t_us, "event": "watchdog", "last_valid_us": last_valid_us,
                           "silence_us": silence_us}),
                );
            }
            BoardEvent::Fault { fault } => {
                log_event(
                    &mut self.log,
                    json!({"t_us": fault.device_time_us, "event": "fault",
                           "kind": format!("{:?}", fault.kind), "value": fault.value}),
                );
            }
            BoardEvent::EncodeError { t_us, error } => {
                log_event(
                    &mut self.log,
                    json!({"t_us": t_us, "event": "encode_error", "detail": error.to_string()}),
                );
            }
        }
    }
}

/// Everything the loop streamed since the last tick, into the board.
pub(super) fn drain_loop(d: &mut Device) {
    let truth = d.shell.rig.truth_events().clone();
    while let Ok(ev) = truth.try_recv() {
        on_truth(&mut d.shell, &ev);
    }
    let rx = d.shell.rig.telemetry().clone();
    while let Ok(t) = rx.try_recv() {
        let now_us = d.shell.clock.now_us();
        match t {
            Telemetry::Samples(samples) => {
                if let Some(last) = samples.last() {
                    d.shell.clock.observe(us_from_s(last.t_s), Instant::now());
                }
                let shell = &mut d.shell;
                for s in &samples {
                    let nonzero = s.voltage_v.iter().any(|v| *v != 0.0);
                    if shell.last_voltage_nonzero && !nonzero {
                        log_event(
                            &mut shell.log,
                            json!({"t_us": us_from_s(s.t_s), "event": "voltage_zero",
                                   "after_watchdog": shell.zero_after_watchdog}),
                        );
                    }
                    if shell.zero_after_watchdog && !nonzero {
                        shell.zero_after_watchdog = false;
                    }
                    shell.last_voltage_nonzero = nonzero;
                }
                let now_us = d.shell.clock.now_us();
                d.board.on_samples(&samples, now_us, &mut d.shell);
            }
            Telemetry::Trip(trip) => d.board.on_trip(&trip, now_us, &mut d.shell),
            // All the host learns of a ball: the launch flag in the next sample.
            Telemetry::Ball(crate::rig::BallEvent::Launched { t_s }) => {
                d.board.on_launched(us_from_s(t_s))
            }
            Telemetry::Reached { .. } | Telemetry::Link(_) => {}
            Telemetry::Refused { reason } => {
                log_event(
                    &mut d.shell.log,
                    json!({"t_us": now_us, "event": "loop_refused", "reason": reason.to_string()}),
                );
                d.board
                    .on_loop_refused(refusal_to_proto(&reason), now_us, &mut d.shell);
            }
        }
    }
}

/// The world's ball: a launch is shown to the camera; all of it is the
/// world's truth, logged for scoring only (the host learns only of the
/// launch, from the sample's flag).
fn on_truth(shell: &mut Shell, ev: &crate::sim::score::TruthEvent) {
    use crate::sim::score::TruthEvent as B;
    let us = us_from_s;
    let e = match *ev {
        B::Launched {
            t_s,
            speed_mps,
            tilt_from_vertical_rad,
            azimuth_rad,
        } => {
            let epoch = shell.clock.epoch;
            if let Some(c) = shell.camera.as_mut() {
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
            pan_velocity_rad_s,
            tilt_velocity_rad_s,
        } => json!({"t_us": us(t_s), "event": "ball_struck", "t_s": t_s,
                    "paddle_speed_mps": paddle_speed_mps, "ball_speed_mps": ball_speed_mps,
                    "face_offset_m": face_offset_m, "height_m": height_m,
                    "radial_offset_m": radial_offset_m, "swing_offset_m": swing_offset_m,
                    "pan_velocity_rad_s": pan_velocity_rad_s,
                    "tilt_velocity_rad_s": tilt_velocity_rad_s}),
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
    log_event(&mut shell.log, e);
}
