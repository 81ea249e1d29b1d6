//! The servo loop, host side. The per-period step (encoders, estimators,
//! controllers, safety) is `rigloop::ServoLoop`, the same no_std code a
//! board runs; this module configures it from a profile (the rig turns its
//! commands into the loop's).

use crate::control::gains::GainSet;
use crate::control::lqg::PanLqg;
use crate::control::safety::safety_config;
use crate::control::tilt::TiltModelConfig;
use crate::profile::Profile;
pub use rigloop::servo::{AlphaBeta, LoopCommand, LoopConfig, ServoStep};
use rigloop::{PidGains, Refusal, Trip};

/// The loop's configuration and the designs it starts with, from the profile.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ServoConfig {
    /// The rig's constants and limits.
    pub loop_cfg: LoopConfig,
    /// The tilt's model-based controller, designed from the profile.
    pub tilt_model: TiltModelConfig,
    /// The pan's model-based controller, designed from the profile.
    pub pan_model: TiltModelConfig,
}

impl ServoConfig {
    pub fn from_profile(p: &Profile) -> Self {
        Self {
            loop_cfg: loop_config(p),
            tilt_model: crate::control::tilt::design(p),
            pan_model: crate::control::tilt::design_pan(p),
        }
    }
}

/// The rig's own constants and limits, from the profile (no controller
/// design: those travel separately).
pub fn loop_config(p: &Profile) -> LoopConfig {
    LoopConfig {
        period_s: p.servo.period_s,
        torque_per_volt_nm_per_v: [
            p.pan.torque_per_volt_nm_per_v(),
            p.tilt.torque_per_volt_nm_per_v(),
        ],
        max_voltage_v: [p.pan.max_voltage_v, p.tilt.max_voltage_v],
        rad_per_count: [p.pan.rad_per_count(), p.tilt.rad_per_count()],
        safety: safety_config(p),
        pan_controller: p.control.pan_controller,
        tilt_controller: p.control.tilt_controller,
    }
}

/// Both axes' PID gains in the loop's form.
pub fn pid_gains(g: &GainSet) -> [PidGains; 2] {
    [g.pid[0].gains(), g.pid[1].gains()]
}

/// The loop with the rig's commands: `rigloop::ServoLoop` underneath (its
/// accessors through `Deref`).
#[derive(Debug, Clone)]
pub struct ServoLoop {
    inner: rigloop::ServoLoop,
}

impl std::ops::Deref for ServoLoop {
    type Target = rigloop::ServoLoop;
    fn deref(&self) -> &Self::Target {
        &self.inner
    }
}

impl ServoLoop {
    /// The loop as a profile configures it: its PIDs, the pan LQG if one was
    /// designed, both axes' model-based controllers.
    pub fn new(cfg: ServoConfig, gains: &GainSet, lqg: Option<PanLqg>) -> Self {
        Self {
            inner: rigloop::ServoLoop::with_models(
                cfg.loop_cfg,
                &pid_gains(gains),
                lqg.map(|l| *l.params()),
                [Some(cfg.pan_model), Some(cfg.tilt_model)],
            ),
        }
    }

    /// A loop that knows only the rig's constants and limits and the PID
    /// gains: the LQG and the tilt model arrive later, as a board's do.
    pub fn bare(cfg: LoopConfig, gains: &GainSet) -> Self {
        Self {
            inner: rigloop::ServoLoop::new(cfg, &pid_gains(gains), None, None),
        }
    }

    pub fn set_pid_gains(&mut self, gains: &GainSet) {
        self.inner.set_pid_gains(&pid_gains(gains));
    }

    pub fn set_lqg(&mut self, lqg: Option<&PanLqg>) {
        self.inner.set_lqg(lqg.map(|l| *l.params()));
    }

    pub fn heartbeat(&mut self) {
        self.inner.heartbeat();
    }

    /// Apply a command (the loop's own, or a rig command in the loop's
    /// form) at the current loop time.
    pub fn apply(&mut self, cmd: impl Into<LoopCommand>) -> Result<(), Refusal> {
        self.inner.apply(&cmd.into())
    }

    #[inline]
    pub fn check_only(&mut self, t_s: f64, counts: [i64; 2]) -> Option<Trip> {
        self.inner.check_only(t_s, counts)
    }

    #[inline]
    pub fn step(&mut self, t_s: f64, counts: [i64; 2]) -> ServoStep {
        self.inner.step(t_s, counts)
    }
}
