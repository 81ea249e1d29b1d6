//! The friction sweep: a state machine on the host that sends the rig
//! open-loop voltage programs and reads its telemetry. The rig applies each
//! program inside its servo loop with its safety limits live; the sweep only
//! decides what to ask next. For each voltage: a short stiction kick, the
//! constant voltage, a wait until the velocity is steady (detected, with a
//! timeout), then an average over a window from encoder counts. Break-away
//! voltages come from slow ramps from rest.
//!
//! Each point is compensated with the model: the torque friction balanced is
//! k·V − J·Δω/T − mean G(θ) over the window, so a point that has not quite
//! settled still lies on the friction line; the tilt's window also ends on a
//! whole turn, so the paddle's gravity load averages out (and what remains is
//! subtracted). The other axis is held by its PID (the tilt at π/2 during a pan
//! sweep, the stable attitude under centrifugal load) or left idle (the pan
//! during a tilt sweep). Both axes are assumed free to rotate
//! (`continuous_rotation`); otherwise each point's travel is kept within the
//! position limits by shortening its window.
//!
//! Here: the types and the telemetry entry point; `config` the settings;
//! `phases` one method per phase of the state machine; `transitions` the
//! moves between phases; `energy` a window's energy balance; `correction`
//! the inertia correction and the fit; `run` the driver loop.

mod config;
mod correction;
mod energy;
mod phases;
mod run;
mod transitions;

pub use config::SweepConfig;
pub use correction::{friction_from_fit, relative_sigma};
pub use run::run_sweep;

use super::fit::{FitError, Flag, FrictionPoint};
use crate::model::dynamics::{JointFriction, PanTiltModel};
use crate::profile::Profile;
use crate::rig::{AxisId, Command, RigError, Telemetry, TripReason, VoltageProgram};
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;
use std::f64::consts::{PI, TAU};
use thiserror::Error;

#[derive(Debug, Error, Clone, PartialEq)]
pub enum SweepError {
    #[error("voltage {0} V is not a usable sweep voltage (must be finite and non-zero)")]
    BadVoltage(f64),
    #[error("voltage {} V is above what the {axis} servo will apply ({max:.3} V: the lower of max_voltage_v and torque_limit_nm / k)", crate::inputs::Num(*.v))]
    AboveMax {
        axis: &'static str,
        v: f64,
        max: f64,
    },
    #[error("at least 3 voltages per direction are needed, got {0}")]
    TooFewVoltages(usize),
    #[error("sweep aborted: {0}")]
    Aborted(String),
    #[error(transparent)]
    Rig(#[from] RigError),
    #[error(transparent)]
    Fit(#[from] FitError),
}

/// The most voltage the servo loop will apply to an axis: the amplifier's
/// maximum, or less where the torque limit clamps first.
pub fn voltage_cap_v(axis: AxisId, p: &Profile) -> f64 {
    let a = match axis {
        AxisId::Pan => &p.pan,
        AxisId::Tilt => &p.tilt,
    };
    a.max_voltage_v
        .min(a.torque_limit_nm / a.torque_per_volt_nm_per_v())
}

/// A recorded point with what the sweep knows about it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepPoint {
    pub point: FrictionPoint,
    pub flags: Vec<Flag>,
    pub window_s: f64,
    pub turns: f64,
    /// Torque terms subtracted by the model: inertia × acceleration, mean gravity.
    pub inertial_nm: f64,
    pub gravity_nm: f64,
    /// The other axis's friction losses charged against this window (the
    /// tilt's energy balance), per radian of this axis: what an error in the
    /// other axis's friction moves this point by, proportionally.
    #[serde(default)]
    pub other_loss_nm: f64,
    /// The window's change in each of the model's energy terms, per radian
    /// of this axis (kinetic m11_0, m11_cc, m11_sc, m12_s, m12_c, m22, then
    /// potential g_s, g_c; zero without an energy balance): what the
    /// inertia and gravity corrections are fitted on.
    #[serde(default)]
    pub energy_terms_nm: [f64; ENERGY_TERMS],
    pub t_s: f64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Phase {
    NotStarted,
    Preparing {
        until_s: f64,
    },
    Ramp {
        sign: f64,
        start_s: f64,
        start_rad: f64,
    },
    Settle {
        sign: f64,
        index: usize,
        start_s: f64,
    },
    Measure(Measure),
    /// Stopping the axis before the next part; `next` says what follows.
    Stop {
        next: Next,
        since_s: f64,
        still_since_s: Option<f64>,
        braking: bool,
    },
    Done,
    Aborted,
}

/// A window being measured: which voltage, which of its windows.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Measure {
    sign: f64,
    index: usize,
    steady: bool,
    start_s: f64,
    window: usize,
    voltage_start_s: f64,
    /// At zero voltage after the voltage's spin-up.
    coasting: bool,
    /// Coasting: the speed the coast began at, rad/s (a magnitude), from
    /// which its windows' end speeds follow ([`Sweep::coast_window_end_rad_s`]).
    coast_from_rad_s: f64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Next {
    Ramp(f64),
    Sweep(f64),
    Point(f64, usize),
    Finish,
}

/// Where the sweep is.
#[derive(Debug, Clone, PartialEq)]
pub enum SweepStatus {
    Running,
    Done,
    Aborted(String),
}

/// The sweep state machine. Feed it every telemetry message; send the
/// commands it returns.
#[derive(Debug, Clone)]
pub struct Sweep {
    cfg: SweepConfig,
    phase: Phase,
    status: SweepStatus,
    axis: usize,
    torque_per_volt: f64,
    max_voltage_v: f64,
    inertia_kg_m2: f64,
    model: PanTiltModel,
    rad_per_count: f64,
    continuous: bool,
    position_limits_rad: (f64, f64),
    history: VecDeque<(f64, f64)>,
    window: WindowAcc,
    /// The current window's samples: t, θ1, θ2 (from counts), τ1, τ2.
    window_samples: Vec<[f64; 5]>,
    voltage_now_v: f64,
    last_t_s: f64,
    start_t_s: f64,
    points: Vec<SweepPoint>,
    breakaway_v: [Option<f64>; 2],
    /// The other axis's friction, for the energy balance (the profile's
    /// unless an identification is given).
    other_friction: JointFriction,
    /// The relative standard error of `other_friction` (0: taken as exact).
    other_friction_rel_sigma: f64,
    /// The relative standard deviation of the profile's mass properties
    /// (its `[uncertainty]`), which the inertial compensation rests on.
    inertia_rel_sigma: f64,
    /// Set once a sample shows the rig armed: from then on a sample showing it
    /// disarmed or tripped aborts the sweep.
    seen_armed: bool,
}

#[derive(Debug, Clone, Copy, Default)]
struct WindowAcc {
    t0_s: f64,
    pos0_rad: f64,
    vel0_rad_s: f64,
    gravity_sum_nm: f64,
    /// What the loop actually applied to the swept axis, summed over the window.
    voltage_sum_v: f64,
    torque_sum_nm: f64,
    n: usize,
    turns_at_window: Option<i64>,
}

impl Sweep {
    pub fn new(cfg: SweepConfig, p: &Profile) -> Result<Self, SweepError> {
        cfg.validate(p)?;
        let model = PanTiltModel::from_profile(p);
        let (axis, ax) = match cfg.axis {
            AxisId::Pan => (0, &p.pan),
            AxisId::Tilt => (1, &p.tilt),
        };
        let inertia_kg_m2 = match cfg.axis {
            AxisId::Pan => model.mass_matrix(cfg.hold_other_rad)[(0, 0)],
            AxisId::Tilt => model.mass_matrix(0.0)[(1, 1)],
        };
        let mut voltages = cfg.voltages_v.iter().map(|v| v.abs()).collect::<Vec<_>>();
        voltages.sort_by(|a, b| a.total_cmp(b));
        let cfg = SweepConfig {
            voltages_v: voltages,
            ..cfg
        };
        Ok(Self {
            axis,
            torque_per_volt: ax.torque_per_volt_nm_per_v(),
            max_voltage_v: ax.max_voltage_v,
            inertia_kg_m2,
            rad_per_count: ax.rad_per_count(),
            continuous: ax.continuous_rotation,
            position_limits_rad: (ax.position_min_rad, ax.position_max_rad),
            cfg,
            phase: Phase::NotStarted,
            status: SweepStatus::Running,
            history: VecDeque::with_capacity(512),
            window: WindowAcc::default(),
            window_samples: Vec::with_capacity(4096),
            voltage_now_v: 0.0,
            last_t_s: 0.0,
            start_t_s: 0.0,
            points: Vec::new(),
            breakaway_v: [None, None],
            other_friction: model.friction[1 - axis],
            other_friction_rel_sigma: 0.0,
            inertia_rel_sigma: correction::mass_properties_rel_sigma(p),
            seen_armed: false,
            model,
        })
    }

    /// Charge the other axis's losses with these coefficients (an
    /// identification) instead of the profile's.
    pub fn set_other_axis_friction(&mut self, friction: JointFriction) {
        self.other_friction = friction;
    }

    /// The relative standard error of the other axis's friction charged
    /// (see [`relative_sigma`]): the fit's intervals carry it.
    pub fn set_other_axis_friction_rel_sigma(&mut self, rel_sigma: f64) {
        self.other_friction_rel_sigma = if rel_sigma.is_finite() {
            rel_sigma.abs()
        } else {
            0.0
        };
    }

    pub fn config(&self) -> &SweepConfig {
        &self.cfg
    }
    pub fn status(&self) -> &SweepStatus {
        &self.status
    }
    pub fn points(&self) -> &[SweepPoint] {
        &self.points
    }
    /// Measured break-away voltages (positive, negative magnitudes).
    pub fn breakaway_v(&self) -> [Option<f64>; 2] {
        self.breakaway_v
    }
    /// The voltage the sweep is asking for now.
    pub fn voltage_v(&self) -> f64 {
        self.voltage_now_v
    }
    /// Rig time the sweep has run for.
    pub fn elapsed_s(&self) -> f64 {
        self.last_t_s - self.start_t_s
    }
    /// 0..1.
    pub fn progress(&self) -> f64 {
        let per_voltage = self.cfg.windows_per_voltage.max(1)
            + if self.cfg.energy_balance {
                self.cfg.coast_windows
            } else {
                0
            };
        let total = 2 * self.cfg.voltages_v.len() * per_voltage + 2;
        let done = self.points.len() + self.breakaway_v.iter().filter(|b| b.is_some()).count();
        match self.phase {
            Phase::Done => 1.0,
            _ => (done as f64 / total as f64).min(0.99),
        }
    }
    /// A one-line description of the current step, for progress displays.
    pub fn describe(&self) -> String {
        match self.phase {
            Phase::NotStarted => "not started".into(),
            Phase::Preparing { .. } => "moving the other axis to its hold".into(),
            Phase::Ramp { sign, .. } => format!(
                "break-away ramp {}: {:+.2} V",
                sgn(sign),
                self.voltage_now_v
            ),
            Phase::Settle { .. } => format!("{:+.2} V: settling", self.voltage_now_v),
            Phase::Measure(Measure { coasting: true, .. }) => "coasting at 0 V: measuring".into(),
            Phase::Measure(_) => format!("{:+.2} V: measuring", self.voltage_now_v),
            Phase::Stop { .. } => "stopping".into(),
            Phase::Done => "done".into(),
            Phase::Aborted => "aborted".into(),
        }
    }

    fn other(&self) -> AxisId {
        AxisId::ALL[1 - self.axis]
    }
    fn me(&self) -> AxisId {
        AxisId::ALL[self.axis]
    }

    fn voltage_cmd(&mut self, kick_v: f64, hold_v: f64, kick_s: f64) -> Command {
        self.voltage_now_v = hold_v;
        Command::Voltage {
            axis: self.me(),
            program: VoltageProgram {
                kick_voltage_v: kick_v,
                kick_duration_s: kick_s,
                hold_voltage_v: hold_v,
            },
        }
    }

    /// The opening commands: arm, put the other axis where it belongs.
    pub fn start(&mut self, now_s: f64) -> Vec<Command> {
        self.start_t_s = now_s;
        self.last_t_s = now_s;
        self.phase = Phase::Preparing {
            until_s: now_s + self.cfg.prepare_s,
        };
        // Arm only: a latched e-stop or trip stays latched (the rig refuses to
        // arm, and the refusal aborts the sweep); clearing it is the operator's call.
        let mut cmds = vec![Command::Arm];
        match self.me() {
            AxisId::Pan => cmds.push(Command::SetPoint {
                axis: AxisId::Tilt,
                position_rad: self.cfg.hold_other_rad,
            }),
            AxisId::Tilt => {
                cmds.push(Command::SetPoint {
                    axis: AxisId::Pan,
                    position_rad: self.cfg.hold_other_rad,
                });
                // Hang the paddle (the stable rest) for the break-away ramps.
                cmds.push(Command::SetPoint {
                    axis: AxisId::Tilt,
                    position_rad: nearest_hanging(0.0),
                });
            }
        }
        cmds
    }

    /// Stop: zero voltage on the swept axis, everything idle, disarmed.
    pub fn cancel(&mut self, reason: &str) -> Vec<Command> {
        if matches!(self.phase, Phase::Done | Phase::Aborted) {
            return Vec::new();
        }
        self.phase = Phase::Aborted;
        self.status = SweepStatus::Aborted(reason.to_string());
        self.voltage_now_v = 0.0;
        vec![
            Command::Voltage {
                axis: self.me(),
                program: VoltageProgram {
                    kick_voltage_v: 0.0,
                    kick_duration_s: 0.0,
                    hold_voltage_v: 0.0,
                },
            },
            Command::Idle { axis: self.me() },
            Command::Idle { axis: self.other() },
            Command::Disarm,
        ]
    }

    /// Feed one telemetry message; returns the commands to send.
    pub fn on_telemetry(&mut self, t: &Telemetry) -> Vec<Command> {
        match t {
            Telemetry::Samples(s) => {
                let mut cmds = Vec::new();
                for sample in s {
                    cmds.extend(self.on_sample(sample));
                    if matches!(self.phase, Phase::Done | Phase::Aborted) {
                        break;
                    }
                }
                cmds
            }
            Telemetry::Trip(trip) => {
                let why = match trip.reason {
                    TripReason::EStop => "e-stop".to_string(),
                    r => format!("the rig tripped: {}", r.describe()),
                };
                self.cancel(&why)
            }
            Telemetry::Refused { reason } => {
                if matches!(self.phase, Phase::Done | Phase::Aborted | Phase::NotStarted) {
                    Vec::new()
                } else {
                    self.cancel(&format!("the rig refused a command: {reason}"))
                }
            }
            Telemetry::Link(e) if e.is_failure() => {
                if matches!(self.phase, Phase::Done | Phase::Aborted | Phase::NotStarted) {
                    Vec::new()
                } else {
                    self.cancel(&e.describe())
                }
            }
            _ => Vec::new(),
        }
    }

    /// Velocity from encoder positions over the last `span_s` (None if too little history).
    fn velocity_over(&self, span_s: f64) -> Option<f64> {
        let &(t1, p1) = self.history.back()?;
        let target = t1 - span_s;
        let &(t0, p0) = self
            .history
            .iter()
            .rev()
            .find(|(t, _)| *t <= target + 1e-9)?;
        if t1 - t0 <= 0.0 {
            return None;
        }
        Some((p1 - p0) / (t1 - t0))
    }

    fn velocity_at_lag(&self, span_s: f64, lag_s: f64) -> Option<f64> {
        let &(t_end, _) = self.history.back()?;
        let t1 = t_end - lag_s;
        let t0 = t1 - span_s;
        let (_, p1) = *self.history.iter().rev().find(|(t, _)| *t <= t1 + 1e-9)?;
        let (ta, p0) = *self.history.iter().rev().find(|(t, _)| *t <= t0 + 1e-9)?;
        if t1 - ta <= 0.0 {
            return None;
        }
        Some((p1 - p0) / (t1 - ta))
    }
}

/// The model's energy terms ([`PanTiltModel::energy_terms_j`]): six kinetic,
/// then two potential.
const ENERGY_TERMS: usize = 8;
const KINETIC_TERMS: usize = 6;

/// The longest coasting window, s of rig time.
const COAST_TIMEOUT_S: f64 = 10.0;

/// Half-width, in samples, of the velocity estimate at a window's edges.
const H: usize = 2;
/// Samples averaged for the energy at each edge (odd).
const M: usize = 21;

fn sgn(s: f64) -> &'static str {
    if s > 0.0 {
        "+"
    } else {
        "-"
    }
}

/// The hanging (stable) tilt angle nearest `tilt_rad`: π modulo 2π.
fn nearest_hanging(tilt_rad: f64) -> f64 {
    let k = ((tilt_rad - PI) / TAU).round();
    PI + k * TAU
}
