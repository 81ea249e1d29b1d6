//! The console's side of a friction sweep: the plan the operator sets up, the
//! points and fit the pane shows, and `SweepRun`, which drives a sweep state
//! machine (the ident module's, behind the `SweepMachine` trait) from the rig
//! worker's telemetry.

use crate::ident::sweep::{Sweep, SweepConfig, SweepPoint, SweepStatus as IdentStatus};
use crate::profile::Profile;
use crate::rig::{AxisId, Command, Telemetry};

/// Why a console sweep cannot start, or ended without a fit.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SweepError {
    #[error("voltages must be finite")]
    VoltagesNotFinite,
    #[error("the lowest voltage must be positive, got {v_min_v} V")]
    LowestNotPositive { v_min_v: f64 },
    #[error("the highest voltage ({v_max_v} V) is below the lowest ({v_min_v} V)")]
    Inverted { v_min_v: f64, v_max_v: f64 },
    #[error(
        "{v_max_v} V is above what the {axis} servo applies ({limit_v:.3} V: the amplifier's \
         maximum or the torque limit over the torque constant, whichever is lower)"
    )]
    AboveAmplifier {
        v_max_v: f64,
        axis: &'static str,
        limit_v: f64,
    },
    #[error("3 to 50 voltage steps are needed for a fit, got {steps}")]
    Steps { steps: usize },
    /// The ident module refused the sweep's settings (its message).
    #[error("{0}")]
    Setup(String),
    /// The sweep ran but its points do not fit (the ident module's message).
    #[error("fit: {0}")]
    Fit(String),
    /// The sweep stopped before its end (why, as the sweep recorded it).
    #[error("{0}")]
    Aborted(String),
}

/// What the operator asked to sweep.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepPlan {
    pub axis: AxisId,
    /// Voltage magnitudes from `v_min_v` to `v_max_v` in `steps` steps; both
    /// signs are swept.
    pub v_min_v: f64,
    pub v_max_v: f64,
    pub steps: usize,
    pub profile: Box<Profile>,
}

impl SweepPlan {
    /// The voltage magnitudes, evenly spaced.
    pub fn voltages_v(&self) -> Vec<f64> {
        let n = self.steps.max(1);
        if n == 1 {
            return vec![self.v_max_v];
        }
        (0..n)
            .map(|i| self.v_min_v + (self.v_max_v - self.v_min_v) * i as f64 / (n - 1) as f64)
            .collect()
    }

    /// Why the plan cannot run, if it cannot.
    pub fn check(&self) -> Result<(), SweepError> {
        if !(self.v_min_v.is_finite() && self.v_max_v.is_finite()) {
            return Err(SweepError::VoltagesNotFinite);
        }
        if self.v_min_v <= 0.0 {
            return Err(SweepError::LowestNotPositive {
                v_min_v: self.v_min_v,
            });
        }
        if self.v_max_v < self.v_min_v {
            return Err(SweepError::Inverted {
                v_min_v: self.v_min_v,
                v_max_v: self.v_max_v,
            });
        }
        let cap_v = crate::ident::sweep::voltage_cap_v(self.axis, &self.profile);
        if self.v_max_v > cap_v {
            return Err(SweepError::AboveAmplifier {
                v_max_v: self.v_max_v,
                axis: self.axis.name(),
                limit_v: cap_v,
            });
        }
        if !(3..=50).contains(&self.steps) {
            return Err(SweepError::Steps { steps: self.steps });
        }
        Ok(())
    }
}

/// The fit for one direction: τ = Fc + Fv·ω (signs folded for the negative side).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DirectionFit {
    pub coulomb_nm: f64,
    pub viscous_nm_s_per_rad: f64,
    pub r_squared: f64,
    /// Half-widths of the 95 % confidence intervals.
    pub coulomb_ci95_nm: f64,
    pub viscous_ci95_nm_s_per_rad: f64,
}

/// Both directions' fits for one axis.
#[derive(Debug, Clone, PartialEq)]
pub struct FrictionFit {
    pub axis: AxisId,
    pub positive: Option<DirectionFit>,
    pub negative: Option<DirectionFit>,
    /// What the fit module has to say (e.g. points left out).
    pub note: Option<String>,
    /// Break-away voltages measured by the sweep (positive, negative).
    pub breakaway_v: [Option<f64>; 2],
    /// Whether the fit used each of the sweep's points, in their order
    /// (`ident::record::fitted_mask`).
    pub fitted: Option<Vec<bool>>,
}

impl DirectionFit {
    fn to_json(self) -> serde_json::Value {
        serde_json::json!({
            "coulomb_nm": self.coulomb_nm,
            "viscous_nm_s_per_rad": self.viscous_nm_s_per_rad,
            "r_squared": self.r_squared,
            "coulomb_ci95_nm": self.coulomb_ci95_nm,
            "viscous_ci95_nm_s_per_rad": self.viscous_ci95_nm_s_per_rad,
        })
    }

    fn from_json(v: &serde_json::Value) -> Option<Self> {
        let f = |k: &str| v.get(k).and_then(serde_json::Value::as_f64);
        Some(Self {
            coulomb_nm: f("coulomb_nm")?,
            viscous_nm_s_per_rad: f("viscous_nm_s_per_rad")?,
            r_squared: f("r_squared")?,
            coulomb_ci95_nm: f("coulomb_ci95_nm").unwrap_or(f64::NAN),
            viscous_ci95_nm_s_per_rad: f("viscous_ci95_nm_s_per_rad").unwrap_or(f64::NAN),
        })
    }
}

impl FrictionFit {
    /// As a session's log keeps it (its sweep's entry in `extra.sweeps`).
    pub fn to_json(&self) -> serde_json::Value {
        serde_json::json!({
            "axis": self.axis.name(),
            "positive": self.positive.map(DirectionFit::to_json),
            "negative": self.negative.map(DirectionFit::to_json),
            "note": self.note,
            "breakaway_v": self.breakaway_v,
            "fitted": self.fitted,
        })
    }

    /// Read back from [`to_json`](Self::to_json)'s form; `None` when it is
    /// not one (no axis, or neither direction).
    pub fn from_json(v: &serde_json::Value) -> Option<Self> {
        let axis: AxisId = v.get("axis")?.as_str()?.parse().ok()?;
        let dir = |k: &str| v.get(k).and_then(DirectionFit::from_json);
        let (positive, negative) = (dir("positive"), dir("negative"));
        if positive.is_none() && negative.is_none() {
            return None;
        }
        let breakaway = |i: usize| {
            v.get("breakaway_v")
                .and_then(|b| b.get(i))
                .and_then(serde_json::Value::as_f64)
        };
        Some(Self {
            axis,
            positive,
            negative,
            note: v
                .get("note")
                .and_then(serde_json::Value::as_str)
                .map(str::to_string),
            breakaway_v: [breakaway(0), breakaway(1)],
            fitted: v.get("fitted").and_then(|f| {
                f.as_array()?
                    .iter()
                    .map(serde_json::Value::as_bool)
                    .collect::<Option<Vec<bool>>>()
            }),
        })
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SweepPhase {
    Running,
    Done,
    Cancelled,
    Failed,
}

/// A sweep's state as the pane shows it.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepStatus {
    pub phase: SweepPhase,
    pub axis: Option<AxisId>,
    /// 0 to 1.
    pub progress: f64,
    /// What it is doing now, e.g. "+4.0 V: settling".
    pub label: String,
    /// Break-away voltages measured so far (positive, negative): the points
    /// at or below them are recorded as flagged.
    pub breakaway_v: [Option<f64>; 2],
    pub fit: Option<FrictionFit>,
    pub message: Option<String>,
}

impl SweepStatus {
    pub fn failed(message: impl Into<String>) -> Self {
        Self {
            phase: SweepPhase::Failed,
            axis: None,
            progress: 0.0,
            label: String::new(),
            breakaway_v: [None; 2],
            fit: None,
            message: Some(message.into()),
        }
    }
}

/// One step of a sweep state machine.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MachineStep {
    pub commands: Vec<Command>,
    pub progress: f64,
    pub label: String,
    /// The sweep's own points, as it recorded them.
    pub new_points: Vec<SweepPoint>,
    pub breakaway_v: [Option<f64>; 2],
    /// Set once, when the sweep ends: the fit, or why there is none.
    pub outcome: Option<Result<FrictionFit, SweepError>>,
}

/// A friction sweep as a pure state machine driven by telemetry.
pub trait SweepMachine: Send {
    /// The opening commands; `now_s` is the rig's time.
    fn start(&mut self, now_s: f64) -> Vec<Command>;
    /// Every telemetry message the rig sends while the sweep runs.
    fn feed(&mut self, t: &Telemetry) -> MachineStep;
    /// Stop now; the commands leave the axis safe (idle).
    fn cancel(&mut self) -> Vec<Command>;
}

/// Makes the state machine for a plan.
pub type SweepFactory = Box<dyn Fn(&SweepPlan) -> Result<Box<dyn SweepMachine>, SweepError> + Send>;

/// What feeding telemetry to a running sweep produced.
#[derive(Debug, Default)]
pub struct RunStep {
    pub commands: Vec<Command>,
    pub new_points: Vec<SweepPoint>,
    /// The status the pane shows changed.
    pub changed: bool,
}

/// A running sweep: its machine and its status.
pub struct SweepRun {
    machine: Box<dyn SweepMachine>,
    status: SweepStatus,
}

impl SweepRun {
    /// Check the plan, make its machine and start it.
    pub fn start(
        plan: SweepPlan,
        factory: &SweepFactory,
        now_s: f64,
    ) -> Result<(Self, Vec<Command>), SweepError> {
        plan.check()?;
        let mut machine = factory(&plan)?;
        let cmds = machine.start(now_s);
        Ok((
            Self {
                machine,
                status: SweepStatus {
                    phase: SweepPhase::Running,
                    axis: Some(plan.axis),
                    progress: 0.0,
                    label: "starting".into(),
                    breakaway_v: [None; 2],
                    fit: None,
                    message: None,
                },
            },
            cmds,
        ))
    }

    pub fn status(&self) -> SweepStatus {
        self.status.clone()
    }

    pub fn is_finished(&self) -> bool {
        self.status.phase != SweepPhase::Running
    }

    pub fn feed(&mut self, t: &Telemetry) -> RunStep {
        if self.is_finished() {
            return RunStep::default();
        }
        let step = self.machine.feed(t);
        let progress = if step.progress.is_finite() {
            step.progress.clamp(0.0, 1.0)
        } else {
            self.status.progress
        };
        let mut changed = (progress - self.status.progress).abs() >= 0.005
            || step.label != self.status.label
            || !step.new_points.is_empty()
            || step.breakaway_v != self.status.breakaway_v;
        self.status.progress = progress;
        self.status.breakaway_v = step.breakaway_v;
        self.status.label = step.label;
        if let Some(outcome) = step.outcome {
            changed = true;
            match outcome {
                Ok(fit) => {
                    self.status.phase = SweepPhase::Done;
                    self.status.progress = 1.0;
                    self.status.fit = Some(fit);
                }
                Err(e) => {
                    self.status.phase = SweepPhase::Failed;
                    self.status.message = Some(e.to_string());
                }
            }
        }
        RunStep {
            commands: step.commands,
            new_points: step.new_points,
            changed,
        }
    }

    pub fn cancel(&mut self, why: &str) -> Vec<Command> {
        if self.is_finished() {
            return Vec::new();
        }
        self.status.phase = SweepPhase::Cancelled;
        self.status.message = Some(why.to_string());
        self.machine.cancel()
    }
}

/// The ident module's sweep as a `SweepMachine`.
pub struct IdentMachine {
    sweep: Sweep,
    reported: usize,
    finished: bool,
}

impl IdentMachine {
    /// The ident module's defaults for the axis, with the plan's voltages.
    pub fn new(plan: &SweepPlan) -> Result<Self, SweepError> {
        let mut cfg = SweepConfig::for_axis(plan.axis, &plan.profile);
        cfg.voltages_v = plan.voltages_v();
        let sweep = Sweep::new(cfg, &plan.profile).map_err(|e| SweepError::Setup(e.to_string()))?;
        Ok(Self {
            sweep,
            reported: 0,
            finished: false,
        })
    }

    fn fit_view(&self) -> Result<FrictionFit, SweepError> {
        let fit = self
            .sweep
            .fit(true)
            .map_err(|e| SweepError::Fit(e.to_string()))?;
        let view = |d: &crate::ident::fit::DirectionFit| DirectionFit {
            coulomb_nm: d.coulomb_nm,
            viscous_nm_s_per_rad: d.viscous_nm_s_per_rad,
            r_squared: d.r_squared,
            coulomb_ci95_nm: 0.5 * (d.coulomb_ci95_nm[1] - d.coulomb_ci95_nm[0]).abs(),
            viscous_ci95_nm_s_per_rad: 0.5 * (d.viscous_ci95[1] - d.viscous_ci95[0]).abs(),
        };
        let used = fit.positive.n_used + fit.negative.n_used;
        let total = self.sweep.points().len();
        Ok(FrictionFit {
            axis: self.sweep.config().axis,
            positive: Some(view(&fit.positive)),
            negative: Some(view(&fit.negative)),
            note: (used < total)
                .then(|| format!("{} of {total} points fitted (flagged ones left out)", used)),
            breakaway_v: self.sweep.breakaway_v(),
            fitted: crate::ident::record::fitted_mask(self.sweep.points(), &fit),
        })
    }
}

/// The factory the console uses: the ident module's sweep.
pub fn ident_factory() -> SweepFactory {
    Box::new(|plan: &SweepPlan| {
        IdentMachine::new(plan).map(|m| Box::new(m) as Box<dyn SweepMachine>)
    })
}

impl SweepMachine for IdentMachine {
    fn start(&mut self, now_s: f64) -> Vec<Command> {
        self.sweep.start(now_s)
    }

    fn feed(&mut self, t: &Telemetry) -> MachineStep {
        let commands = self.sweep.on_telemetry(t);
        let pts = self.sweep.points();
        let new_points = pts[self.reported.min(pts.len())..].to_vec();
        self.reported = pts.len();
        let outcome = if self.finished {
            None
        } else {
            match self.sweep.status() {
                IdentStatus::Running => None,
                IdentStatus::Done => {
                    self.finished = true;
                    Some(self.fit_view())
                }
                IdentStatus::Aborted(why) => {
                    self.finished = true;
                    Some(Err(SweepError::Aborted(why.clone())))
                }
            }
        };
        MachineStep {
            commands,
            progress: self.sweep.progress(),
            label: self.sweep.describe(),
            new_points,
            breakaway_v: self.sweep.breakaway_v(),
            outcome,
        }
    }

    fn cancel(&mut self) -> Vec<Command> {
        self.finished = true;
        self.sweep.cancel("cancelled from the console")
    }
}
