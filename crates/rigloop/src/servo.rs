//! The servo loop: controllers, estimators, the trajectory follower and the
//! safety layer as one step function called every period (1 kHz). `step`
//! neither allocates, locks nor does I/O; commands are applied between steps
//! by `apply`. The simulated rig runs it beside the plant model, the emulated
//! board behind the serial protocol, and a firmware on the board itself.

use crate::lqg::{LqgParams, PanLqg};
use crate::pid::{Pid, PidGains};
use crate::safety::{clamp_torque, AxisObservation, Safety, SafetyConfig};
use crate::tilt::{TiltController, TiltModelConfig};
use crate::trajectory::{Trajectory, TrajectoryPoint};
use crate::{AxisId, AxisMode, ControllerKind, Refusal, Sample, Trip, VoltageProgram};

/// The loop's fixed configuration: the rig's own constants and limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoopConfig {
    pub period_s: f64,
    pub torque_per_volt_nm_per_v: [f64; 2],
    pub max_voltage_v: [f64; 2],
    pub rad_per_count: [f64; 2],
    pub safety: SafetyConfig,
    /// The pan's controller when the loop starts (the model-based one only
    /// once its parameters are loaded).
    pub pan_controller: ControllerKind,
    /// The tilt's controller when the loop starts (the model-based one only
    /// once its parameters are loaded).
    pub tilt_controller: ControllerKind,
}

/// What the host asks of the loop, applied at the start of a period.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LoopCommand {
    /// Enable the amplifiers (refused while an e-stop or trip is latched).
    Arm,
    /// Zero torque, amplifiers off.
    Disarm,
    /// Latch an e-stop: zero torque until `Rearm`.
    EStop,
    /// Clear a latched e-stop or trip (the loop stays disarmed until `Arm`).
    Rearm,
    SetController {
        axis: AxisId,
        kind: ControllerKind,
    },
    /// Both axes' PID gains, swapped in without a bump.
    SetPidGains([PidGains; 2]),
    /// A newly designed pan LQG (none: the pan falls back to its PID).
    SetLqg(Option<LqgParams>),
    /// The tilt's model-based controller's parameters.
    SetTiltModel(TiltModelConfig),
    /// The pan's model-based controller's parameters (no gravity term).
    SetPanModel(TiltModelConfig),
    /// Hold the axis at a position, closed loop.
    SetPoint {
        axis: AxisId,
        position_rad: f64,
    },
    /// Follow a trajectory, closed loop; its time 0 is when the loop takes it.
    Follow {
        axis: AxisId,
        trajectory: Trajectory,
    },
    /// Follow a trajectory whose time 0 is loop time `t0_s`; re-sending it
    /// while the axis tracks is bumpless.
    FollowFrom {
        axis: AxisId,
        trajectory: Trajectory,
        t0_s: f64,
    },
    /// Open loop: kick, then constant voltage until another command.
    Voltage {
        axis: AxisId,
        program: VoltageProgram,
    },
    /// Stop driving the axis (zero torque, stays armed).
    Idle {
        axis: AxisId,
    },
    /// The host is alive (feeds the watchdog).
    Heartbeat,
    /// Set the host watchdog (0: none).
    SetWatchdog {
        timeout_s: f64,
    },
}

/// An alpha-beta tracker: position and velocity from quantised encoder counts,
/// for telemetry and the velocity limit on axes without a model-based observer.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct AlphaBeta {
    pub position_rad: f64,
    pub velocity_rad_s: f64,
    initialised: bool,
}

impl AlphaBeta {
    const ALPHA: f64 = 0.08;
    // β = α²/(2−α): the critically damped choice for a given α.
    const BETA: f64 = Self::ALPHA * Self::ALPHA / (2.0 - Self::ALPHA);

    #[inline]
    pub fn update(&mut self, measured_rad: f64, dt_s: f64) {
        if !self.initialised {
            self.position_rad = measured_rad;
            self.velocity_rad_s = 0.0;
            self.initialised = true;
            return;
        }
        let predicted = self.position_rad + self.velocity_rad_s * dt_s;
        let r = measured_rad - predicted;
        self.position_rad = predicted + Self::ALPHA * r;
        self.velocity_rad_s += Self::BETA * r / dt_s;
    }
}

/// One period's outcome.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ServoStep {
    pub sample: Sample,
    /// A trip that happened in this period (it is also latched).
    pub new_trip: Option<Trip>,
}

/// The whole loop state.
#[derive(Debug, Clone)]
pub struct ServoLoop {
    cfg: LoopConfig,
    safety: Safety,
    pid: [Pid; 2],
    lqg: Option<PanLqg>,
    /// Each axis's model-based controller, once loaded (pan, tilt).
    model: [Option<TiltController>; 2],
    controller: [ControllerKind; 2],
    mode: [AxisMode; 2],
    hold_rad: [f64; 2],
    trajectory: [Trajectory; 2],
    trajectory_t0_s: [f64; 2],
    program: [VoltageProgram; 2],
    program_t0_s: [f64; 2],
    armed: bool,
    tracker: [AlphaBeta; 2],
    last_position_rad: [f64; 2],
    /// Whole turns taken off each continuous axis's encoder count (see
    /// [`ServoLoop::turn_offset_counts`]).
    turn_offset_counts: [i64; 2],
    t_s: f64,
}

impl ServoLoop {
    pub fn new(
        cfg: LoopConfig,
        pid: &[PidGains; 2],
        lqg: Option<LqgParams>,
        tilt_model: Option<TiltModelConfig>,
    ) -> Self {
        Self::with_models(cfg, pid, lqg, [None, tilt_model])
    }

    /// The loop with both axes' model-based controllers (pan, tilt) as given.
    pub fn with_models(
        cfg: LoopConfig,
        pid: &[PidGains; 2],
        lqg: Option<LqgParams>,
        models: [Option<TiltModelConfig>; 2],
    ) -> Self {
        let start = |configured: ControllerKind, loaded: bool| {
            if configured == ControllerKind::Model && loaded {
                ControllerKind::Model
            } else {
                ControllerKind::Pid
            }
        };
        let controller = [
            start(cfg.pan_controller, models[0].is_some()),
            start(cfg.tilt_controller, models[1].is_some()),
        ];
        Self {
            cfg,
            safety: Safety::new(),
            pid: [
                Pid::new(&pid[0], cfg.period_s),
                Pid::new(&pid[1], cfg.period_s),
            ],
            lqg: lqg.map(PanLqg::new),
            model: models.map(|m| m.map(TiltController::new)),
            controller,
            mode: [AxisMode::Idle; 2],
            hold_rad: [0.0; 2],
            trajectory: [Trajectory::hold(0.0); 2],
            trajectory_t0_s: [0.0; 2],
            program: [VoltageProgram::default(); 2],
            program_t0_s: [0.0; 2],
            armed: false,
            tracker: [AlphaBeta::default(); 2],
            last_position_rad: [0.0; 2],
            turn_offset_counts: [0; 2],
            t_s: 0.0,
        }
    }

    pub fn config(&self) -> &LoopConfig {
        &self.cfg
    }
    pub fn armed(&self) -> bool {
        self.armed
    }
    pub fn latched(&self) -> Option<Trip> {
        self.safety.latched
    }
    pub fn mode(&self, axis: AxisId) -> AxisMode {
        self.mode[axis.index()]
    }
    pub fn controller(&self, axis: AxisId) -> ControllerKind {
        self.controller[axis.index()]
    }
    pub fn lqg(&self) -> Option<&PanLqg> {
        self.lqg.as_ref()
    }
    /// The tilt's model-based controller, once loaded (its observer runs
    /// every period).
    pub fn tilt_model(&self) -> Option<&TiltController> {
        self.model[1].as_ref()
    }
    /// The pan's model-based controller, once loaded.
    pub fn pan_model(&self) -> Option<&TiltController> {
        self.model[0].as_ref()
    }

    /// Swap PID gains without stopping (the PID keeps its state: bumpless).
    pub fn set_pid_gains(&mut self, gains: &[PidGains; 2]) {
        self.pid[0].set_gains(&gains[0]);
        self.pid[1].set_gains(&gains[1]);
    }

    /// Swap in a newly designed pan LQG (or none). Its observer starts from
    /// the current position; with none the pan falls back to its PID.
    pub fn set_lqg(&mut self, lqg: Option<LqgParams>) {
        self.lqg = lqg.map(PanLqg::new);
        if let Some(l) = self.lqg.as_mut() {
            l.reset(self.last_position_rad[0]);
        }
        if self.lqg.is_none() {
            self.controller[0] = ControllerKind::Pid;
        }
    }

    /// Load the tilt's model-based controller's parameters. A controller
    /// already running keeps its estimate, integral and plan.
    pub fn set_tilt_model(&mut self, cfg: TiltModelConfig) {
        self.set_model(AxisId::Tilt, cfg);
    }

    /// Load the pan's model-based controller's parameters, as
    /// [`Self::set_tilt_model`] does the tilt's.
    pub fn set_pan_model(&mut self, cfg: TiltModelConfig) {
        self.set_model(AxisId::Pan, cfg);
    }

    fn set_model(&mut self, axis: AxisId, cfg: TiltModelConfig) {
        let i = axis.index();
        match self.model[i].as_mut() {
            Some(t) => t.set_config(cfg),
            None => {
                let mut m = TiltController::new(cfg);
                m.observe(self.last_position_rad[i]);
                self.model[i] = Some(m);
                // The first parameters put an idle axis on the configured
                // start controller (the host loads them before driving it).
                let configured = match axis {
                    AxisId::Pan => self.cfg.pan_controller,
                    AxisId::Tilt => self.cfg.tilt_controller,
                };
                if configured == ControllerKind::Model
                    && self.controller[i] == ControllerKind::Pid
                    && self.mode[i] == AxisMode::Idle
                {
                    self.controller[i] = ControllerKind::Model;
                }
            }
        }
    }

    /// Loop time axis `i`'s committed motion runs to: the end of the
    /// trajectory it follows (minus infinity when it follows none). Once a
    /// trajectory is on the loop it runs to its end on its own, so a host
    /// that stalls after committing a swing does not cut it short.
    pub fn committed_until_s(&self, i: usize) -> f64 {
        if self.mode[i] == AxisMode::Track {
            self.trajectory_t0_s[i] + self.trajectory[i].duration_s()
        } else {
            f64::NEG_INFINITY
        }
    }

    /// The host heard from: feeds the watchdog.
    pub fn heartbeat(&mut self) {
        self.safety.heartbeat(self.t_s);
    }

    /// Whole turns' worth of counts taken off each axis's encoder: the
    /// positions (and counts) the loop reports and controls are the raw
    /// count less this.
    pub fn turn_offset_counts(&self) -> [i64; 2] {
        self.turn_offset_counts
    }

    /// An axis that turns freely (`continuous_rotation`) and was left
    /// outside its position limits while open loop (a friction sweep spins
    /// it many turns) is re-referenced by whole turns before a closed-loop
    /// command takes it: the same physical angle, read as the equivalent
    /// nearest `toward_rad` (the command's target), so the limits (one turn
    /// either way) hold it there instead of tripping and the move is the
    /// shortest. Estimators move with it. An axis within its limits, or
    /// one whose equivalent would not be within them, is left as it is.
    fn rereference(&mut self, i: usize, toward_rad: f64) {
        let lim = &self.cfg.safety.axes[i];
        let at = self.last_position_rad[i];
        let rad_per_count = self.cfg.rad_per_count[i];
        if !lim.continuous_rotation
            || matches!(self.mode[i], AxisMode::Hold | AxisMode::Track)
            || (lim.position_min_rad..=lim.position_max_rad).contains(&at)
            || !(rad_per_count.is_finite() && rad_per_count > 0.0 && toward_rad.is_finite())
        {
            return;
        }
        let counts_per_rev = libm::round(core::f64::consts::TAU / rad_per_count);
        let turns = libm::round((at - toward_rad) / core::f64::consts::TAU);
        if turns == 0.0 || !turns.is_finite() || !(1.0..=1e12).contains(&counts_per_rev) {
            return;
        }
        let delta_counts = (turns * counts_per_rev) as i64;
        let delta_rad = delta_counts as f64 * rad_per_count;
        if !(lim.position_min_rad..=lim.position_max_rad).contains(&(at - delta_rad)) {
            return;
        }
        self.turn_offset_counts[i] = self.turn_offset_counts[i].saturating_add(delta_counts);
        self.last_position_rad[i] -= delta_rad;
        self.tracker[i].position_rad -= delta_rad;
        if let Some(m) = self.model[i].as_mut() {
            m.shift_position(delta_rad);
        }
        self.pid[i].reset(self.last_position_rad[i]);
        if i == 0 {
            if let Some(l) = self.lqg.as_mut() {
                l.reset(self.last_position_rad[0]);
            }
        }
    }

    fn enter_closed_loop(&mut self, i: usize) {
        let measured = self.last_position_rad[i];
        if !matches!(self.mode[i], AxisMode::Hold | AxisMode::Track) {
            self.pid[i].reset(measured);
            if i == 0 {
                if let Some(l) = self.lqg.as_mut() {
                    l.reset(measured);
                }
            }
            if let Some(t) = self.model[i].as_mut() {
                t.reset_integral();
            }
        }
    }

    /// Where an axis's reference is now: on its plan or trajectory while the
    /// model controller drives it closed loop, else the estimated state.
    fn model_reference_now(&self, i: usize, tilt: &TiltController) -> TrajectoryPoint {
        let live = self.armed && self.safety.latched.is_none();
        match (live, self.controller[i], self.mode[i]) {
            (true, ControllerKind::Model, AxisMode::Hold) => tilt.plan_point(self.t_s),
            (true, ControllerKind::Model, AxisMode::Track) => {
                self.trajectory[i].sample(self.t_s - self.trajectory_t0_s[i])
            }
            _ => tilt.estimated_point(),
        }
    }

    /// Plan axis `i`'s model-controller move to `target_rad` from `from`.
    fn plan_model(&mut self, i: usize, from: TrajectoryPoint, target_rad: f64) {
        let limit = self.cfg.safety.axes[i].torque_limit_nm;
        let t_s = self.t_s;
        if let Some(t) = self.model[i].as_mut() {
            t.plan_move(t_s, from, target_rad, limit);
        }
    }

    /// Apply a host command at the current loop time. A refusal says why.
    pub fn apply(&mut self, cmd: &LoopCommand) -> Result<(), Refusal> {
        // Every host command shows the host is alive; the two a board
        // issues to its own loop do not.
        if !matches!(
            cmd,
            LoopCommand::FollowFrom { .. } | LoopCommand::SetWatchdog { .. }
        ) {
            self.safety.heartbeat(self.t_s);
        }
        match cmd {
            LoopCommand::Arm => {
                if let Some(t) = self.safety.latched {
                    return Err(Refusal::ArmWhileLatched(t));
                }
                self.armed = true;
            }
            LoopCommand::Disarm => {
                self.armed = false;
                self.mode = [AxisMode::Idle; 2];
            }
            LoopCommand::EStop => {
                self.safety.estop(self.t_s);
                self.armed = false;
                self.mode = [AxisMode::Idle; 2];
            }
            LoopCommand::Rearm => {
                self.safety.rearm(self.t_s);
                self.armed = false;
                self.mode = [AxisMode::Idle; 2];
            }
            LoopCommand::SetController { axis, kind } => {
                let i = axis.index();
                if *kind == ControllerKind::Lqg {
                    if *axis != AxisId::Pan {
                        return Err(Refusal::LqgPanOnly);
                    }
                    if self.lqg.is_none() {
                        return Err(Refusal::NoLqgDesign);
                    }
                }
                if *kind == ControllerKind::Model && self.model[i].is_none() {
                    return Err(match axis {
                        AxisId::Pan => Refusal::NoPanModel,
                        AxisId::Tilt => Refusal::NoTiltModel,
                    });
                }
                if self.controller[i] != *kind {
                    self.controller[i] = *kind;
                    // Start the new controller from the present state.
                    let measured = self.last_position_rad[i];
                    self.pid[i].reset(measured);
                    if i == 0 {
                        if let Some(l) = self.lqg.as_mut() {
                            l.reset(measured);
                        }
                    }
                    if let Some(t) = self.model[i].as_mut() {
                        t.reset_integral();
                        if *kind == ControllerKind::Model {
                            // A hold in progress continues as a planned move
                            // from the estimated state.
                            let from = t.estimated_point();
                            let target_rad = self.hold_rad[i];
                            self.plan_model(i, from, target_rad);
                        }
                    }
                }
            }
            LoopCommand::SetPidGains(g) => self.set_pid_gains(g),
            LoopCommand::SetLqg(params) => {
                if let Some(p) = params {
                    p.check()?;
                }
                self.set_lqg(*params);
            }
            LoopCommand::SetTiltModel(cfg) => {
                cfg.check()?;
                self.set_tilt_model(*cfg);
            }
            LoopCommand::SetPanModel(cfg) => {
                cfg.check()?;
                self.set_pan_model(*cfg);
            }
            LoopCommand::SetPoint { axis, position_rad } => {
                let i = axis.index();
                self.require_armed()?;
                self.rereference(i, *position_rad);
                let lim = &self.cfg.safety.axes[i];
                if !position_rad.is_finite()
                    || *position_rad < lim.position_min_rad
                    || *position_rad > lim.position_max_rad
                {
                    return Err(Refusal::SetPointOutOfRange {
                        axis: *axis,
                        position_rad: *position_rad,
                        min_rad: lim.position_min_rad,
                        max_rad: lim.position_max_rad,
                    });
                }
                if self.controller[i] == ControllerKind::Model {
                    if let Some(from) = self.model[i]
                        .as_ref()
                        .map(|t| self.model_reference_now(i, t))
                    {
                        self.plan_model(i, from, *position_rad);
                    }
                }
                self.enter_closed_loop(i);
                self.hold_rad[i] = *position_rad;
                self.mode[i] = AxisMode::Hold;
            }
            LoopCommand::Follow { axis, trajectory } => {
                let i = axis.index();
                self.require_armed()?;
                self.rereference(i, trajectory.sample(0.0).position_rad);
                self.enter_closed_loop(i);
                self.trajectory[i] = *trajectory;
                self.trajectory_t0_s[i] = self.t_s;
                self.mode[i] = AxisMode::Track;
            }
            LoopCommand::FollowFrom {
                axis,
                trajectory,
                t0_s,
            } => {
                let i = axis.index();
                self.require_armed()?;
                if !t0_s.is_finite() {
                    return Err(Refusal::StartTimeNotFinite);
                }
                self.rereference(i, trajectory.sample(0.0).position_rad);
                self.enter_closed_loop(i);
                self.trajectory[i] = *trajectory;
                self.trajectory_t0_s[i] = *t0_s;
                self.mode[i] = AxisMode::Track;
            }
            LoopCommand::Voltage { axis, program } => {
                let i = axis.index();
                self.require_armed()?;
                if !(program.kick_voltage_v.is_finite()
                    && program.hold_voltage_v.is_finite()
                    && program.kick_duration_s.is_finite())
                {
                    return Err(Refusal::VoltageNotFinite);
                }
                self.program[i] = *program;
                self.program_t0_s[i] = self.t_s;
                self.mode[i] = AxisMode::Voltage;
            }
            LoopCommand::Idle { axis } => {
                self.mode[axis.index()] = AxisMode::Idle;
            }
            LoopCommand::SetWatchdog { timeout_s } => {
                if !(timeout_s.is_finite() && *timeout_s >= 0.0) {
                    return Err(Refusal::BadWatchdog {
                        timeout_s: *timeout_s,
                    });
                }
                self.cfg.safety.watchdog_timeout_s = *timeout_s;
            }
            LoopCommand::Heartbeat => {}
        }
        Ok(())
    }

    /// The encoder counts less the whole turns re-referenced away.
    #[inline]
    fn counts_less_turns(&self, counts: [i64; 2]) -> [i64; 2] {
        [
            counts[0].saturating_sub(self.turn_offset_counts[0]),
            counts[1].saturating_sub(self.turn_offset_counts[1]),
        ]
    }

    fn require_armed(&self) -> Result<(), Refusal> {
        if let Some(t) = self.safety.latched {
            return Err(Refusal::Latched(t));
        }
        if !self.armed {
            return Err(Refusal::NotArmed);
        }
        Ok(())
    }
    /// A period whose control update was missed (the host stalled): read the
    /// encoders and run the safety checks only, so a limit crossed while the
    /// torque was held still trips. On a trip the loop disarms and its
    /// torque is zero from then on. No allocation.
    #[inline]
    pub fn check_only(&mut self, t_s: f64, counts: [i64; 2]) -> Option<Trip> {
        let counts = self.counts_less_turns(counts);
        self.t_s = t_s;
        let dt = self.cfg.period_s;
        let mut obs = [AxisObservation {
            mode: AxisMode::Idle,
            position_rad: 0.0,
            velocity_rad_s: 0.0,
            reference_rad: 0.0,
            committed_until_s: f64::NEG_INFINITY,
        }; 2];
        let active = self.armed && self.safety.latched.is_none();
        for i in 0..2 {
            let position = counts[i] as f64 * self.cfg.rad_per_count[i];
            self.tracker[i].update(position, dt);
            self.last_position_rad[i] = position;
            // The amplifier holds the last torque: the observer runs on.
            if let Some(t) = self.model[i].as_mut() {
                t.observe(position);
            }
            let reference = match self.mode[i] {
                AxisMode::Hold => self.hold_rad[i],
                AxisMode::Track => {
                    self.trajectory[i]
                        .sample(t_s - self.trajectory_t0_s[i])
                        .position_rad
                }
                _ => position,
            };
            obs[i] = AxisObservation {
                mode: if active { self.mode[i] } else { AxisMode::Idle },
                position_rad: position,
                velocity_rad_s: self.tracker[i].velocity_rad_s,
                reference_rad: reference,
                committed_until_s: self.committed_until_s(i),
            };
        }
        // The host's commands of these periods are still queued (the loop
        // reads them after catching up), so its silence cannot be judged
        // here: the next full step judges it. Every limit is checked.
        let mut cfg = self.cfg.safety;
        cfg.watchdog_timeout_s = 0.0;
        let trip = self.safety.check(&cfg, t_s, &obs);
        if trip.is_some() {
            self.armed = false;
            self.mode = [AxisMode::Idle; 2];
            for t in self.model.iter_mut().flatten() {
                t.set_applied(0.0);
            }
        }
        trip
    }

    /// One servo period: read the encoders, run estimators, controllers and
    /// safety, and return the torques to apply (in the sample). No allocation.
    #[inline]
    pub fn step(&mut self, t_s: f64, counts: [i64; 2]) -> ServoStep {
        let counts = self.counts_less_turns(counts);
        self.t_s = t_s;
        let dt = self.cfg.period_s;
        let mut position = [0.0; 2];
        for i in 0..2 {
            position[i] = counts[i] as f64 * self.cfg.rad_per_count[i];
            self.tracker[i].update(position[i], dt);
        }
        for (m, p) in self.model.iter_mut().zip(position) {
            if let Some(t) = m.as_mut() {
                t.observe(p);
            }
        }
        self.last_position_rad = position;
        let mut torque = [0.0; 2];
        let mut voltage_cmd: [Option<f64>; 2] = [None, None];
        let mut reference = [TrajectoryPoint::default(); 2];
        let on_model =
            [0, 1].map(|i| self.controller[i] == ControllerKind::Model && self.model[i].is_some());
        let mut velocity_est = [0, 1].map(|i| match (&self.model[i], on_model[i]) {
            (Some(t), true) => t.estimate().1,
            _ => self.tracker[i].velocity_rad_s,
        });
        let active = self.armed && self.safety.latched.is_none();
        for i in 0..2 {
            let limit = self.cfg.safety.axes[i].torque_limit_nm;
            reference[i] = match self.mode[i] {
                AxisMode::Hold => TrajectoryPoint {
                    position_rad: self.hold_rad[i],
                    ..Default::default()
                },
                AxisMode::Track => self.trajectory[i].sample(t_s - self.trajectory_t0_s[i]),
                _ => TrajectoryPoint {
                    position_rad: position[i],
                    ..Default::default()
                },
            };
            if !active {
                continue;
            }
            match self.mode[i] {
                AxisMode::Idle => {}
                AxisMode::Hold | AxisMode::Track => {
                    let use_lqg = i == 0 && self.controller[0] == ControllerKind::Lqg;
                    let use_model = on_model[i];
                    let hold = self.mode[i] == AxisMode::Hold;
                    torque[i] = match (
                        use_lqg,
                        self.lqg.as_mut(),
                        use_model,
                        self.model[i].as_mut(),
                    ) {
                        (true, Some(l), _, _) => {
                            let u = l.update(position[i], reference[i], limit);
                            velocity_est[i] = l.estimate().1;
                            u
                        }
                        (_, _, true, Some(t)) => {
                            // In Hold the model controller follows its own
                            // plan to the set point; in Track the host's
                            // trajectory. The sample reports the set point.
                            let r = if hold {
                                t.plan_point(t_s)
                            } else {
                                reference[i]
                            };
                            t.update(r, limit)
                        }
                        _ => self.pid[i].update(reference[i].position_rad, position[i], limit),
                    };
                }
                AxisMode::Voltage => {
                    let p = &self.program[i];
                    let v = if t_s - self.program_t0_s[i] < p.kick_duration_s {
                        p.kick_voltage_v
                    } else {
                        p.hold_voltage_v
                    };
                    voltage_cmd[i] = Some(v);
                }
            }
        }
        let obs = [0, 1].map(|i| AxisObservation {
            mode: if active { self.mode[i] } else { AxisMode::Idle },
            position_rad: position[i],
            velocity_rad_s: velocity_est[i],
            reference_rad: reference[i].position_rad,
            committed_until_s: self.committed_until_s(i),
        });
        let new_trip = self.safety.check(&self.cfg.safety, t_s, &obs);
        if new_trip.is_some() {
            self.armed = false;
            self.mode = [AxisMode::Idle; 2];
        }
        let mut voltage = [0.0; 2];
        let live = self.armed && self.safety.latched.is_none();
        for i in 0..2 {
            if !live || self.mode[i] == AxisMode::Idle {
                torque[i] = 0.0;
                voltage[i] = 0.0;
                continue;
            }
            let k = self.cfg.torque_per_volt_nm_per_v[i];
            let limit = self.cfg.safety.axes[i].torque_limit_nm;
            let vmax = self.cfg.max_voltage_v[i].min(limit / k);
            let v = match voltage_cmd[i] {
                Some(v) => v,
                None => clamp_torque(torque[i], limit) / k,
            };
            let v = if v.is_nan() {
                0.0
            } else {
                v.clamp(-vmax, vmax)
            };
            voltage[i] = v;
            torque[i] = v * k;
        }
        for (m, u) in self.model.iter_mut().zip(torque) {
            if let Some(t) = m.as_mut() {
                t.set_applied(u);
            }
        }
        ServoStep {
            sample: Sample {
                t_s,
                counts,
                position_rad: position,
                velocity_est_rad_s: velocity_est,
                reference_rad: [reference[0].position_rad, reference[1].position_rad],
                reference_velocity_rad_s: [
                    reference[0].velocity_rad_s,
                    reference[1].velocity_rad_s,
                ],
                torque_nm: torque,
                voltage_v: voltage,
                mode: self.mode,
                armed: self.armed,
                tripped: self.safety.latched.is_some(),
            },
            new_trip,
        }
    }
}
