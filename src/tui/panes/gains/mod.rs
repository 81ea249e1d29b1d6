//! Pane 4, Gains: the draft, live and profile gain sets, undo, the pan LQG
//! design of the draft, and saving the live gains into the profile file.

pub mod view;

use super::super::action::{Action, PaneId};
use super::super::effect::{Confirm, Effect, InputTarget, Level, TextInput};
use super::step_selection;
use crate::profile::Profile;
use crate::rig::{Command, GainSet};
use std::path::Path;
use std::sync::Arc;

pub use view::render;

/// One editable gain or weight.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GainField {
    Kp(usize),
    Ki(usize),
    Kd(usize),
    DerivativePole(usize),
    IntegratorLimit(usize),
    LqrQPosition,
    LqrQVelocity,
    LqrRTorque,
    KalmanProcess,
    KalmanMeasurement,
}

impl GainField {
    pub const ALL: [GainField; 15] = [
        GainField::Kp(0),
        GainField::Ki(0),
        GainField::Kd(0),
        GainField::DerivativePole(0),
        GainField::IntegratorLimit(0),
        GainField::Kp(1),
        GainField::Ki(1),
        GainField::Kd(1),
        GainField::DerivativePole(1),
        GainField::IntegratorLimit(1),
        GainField::LqrQPosition,
        GainField::LqrQVelocity,
        GainField::LqrRTorque,
        GainField::KalmanProcess,
        GainField::KalmanMeasurement,
    ];

    /// Group heading, name and unit.
    pub fn describe(self) -> (&'static str, &'static str, &'static str) {
        let axis = |i: usize| if i == 0 { "pan PID" } else { "tilt PID" };
        match self {
            GainField::Kp(i) => (axis(i), "kp", "N·m/rad"),
            GainField::Ki(i) => (axis(i), "ki", "N·m/(rad·s)"),
            GainField::Kd(i) => (axis(i), "kd", "N·m·s/rad"),
            GainField::DerivativePole(i) => (axis(i), "derivative pole", "rad/s"),
            GainField::IntegratorLimit(i) => (axis(i), "integrator limit", "N·m"),
            GainField::LqrQPosition => ("pan LQR", "q position", ""),
            GainField::LqrQVelocity => ("pan LQR", "q velocity", ""),
            GainField::LqrRTorque => ("pan LQR", "r torque", ""),
            GainField::KalmanProcess => ("pan Kalman", "process σ", "N·m"),
            GainField::KalmanMeasurement => ("pan Kalman", "measurement σ", "rad"),
        }
    }

    /// Where the value lives in a profile: table path and key.
    pub fn profile_key(self) -> (&'static str, &'static str) {
        let pid = |i: usize| {
            if i == 0 {
                "control.pid_pan"
            } else {
                "control.pid_tilt"
            }
        };
        match self {
            GainField::Kp(i) => (pid(i), "kp_nm_per_rad"),
            GainField::Ki(i) => (pid(i), "ki_nm_per_rad_s"),
            GainField::Kd(i) => (pid(i), "kd_nm_s_per_rad"),
            GainField::DerivativePole(i) => (pid(i), "derivative_pole_rad_s"),
            GainField::IntegratorLimit(i) => (pid(i), "integrator_limit_nm"),
            GainField::LqrQPosition => ("control.lqr_pan", "q_position"),
            GainField::LqrQVelocity => ("control.lqr_pan", "q_velocity"),
            GainField::LqrRTorque => ("control.lqr_pan", "r_torque"),
            GainField::KalmanProcess => ("control.kalman_pan", "process_torque_sigma_nm"),
            GainField::KalmanMeasurement => ("control.kalman_pan", "measurement_sigma_rad"),
        }
    }

    pub fn get(self, g: &GainSet) -> f64 {
        match self {
            GainField::Kp(i) => g.pid[i.min(1)].kp_nm_per_rad,
            GainField::Ki(i) => g.pid[i.min(1)].ki_nm_per_rad_s,
            GainField::Kd(i) => g.pid[i.min(1)].kd_nm_s_per_rad,
            GainField::DerivativePole(i) => g.pid[i.min(1)].derivative_pole_rad_s,
            GainField::IntegratorLimit(i) => g.pid[i.min(1)].integrator_limit_nm,
            GainField::LqrQPosition => g.lqr_pan.q_position,
            GainField::LqrQVelocity => g.lqr_pan.q_velocity,
            GainField::LqrRTorque => g.lqr_pan.r_torque,
            GainField::KalmanProcess => g.kalman_pan.process_torque_sigma_nm,
            GainField::KalmanMeasurement => g.kalman_pan.measurement_sigma_rad,
        }
    }

    pub fn set(self, g: &mut GainSet, v: f64) {
        match self {
            GainField::Kp(i) => g.pid[i.min(1)].kp_nm_per_rad = v,
            GainField::Ki(i) => g.pid[i.min(1)].ki_nm_per_rad_s = v,
            GainField::Kd(i) => g.pid[i.min(1)].kd_nm_s_per_rad = v,
            GainField::DerivativePole(i) => g.pid[i.min(1)].derivative_pole_rad_s = v,
            GainField::IntegratorLimit(i) => g.pid[i.min(1)].integrator_limit_nm = v,
            GainField::LqrQPosition => g.lqr_pan.q_position = v,
            GainField::LqrQVelocity => g.lqr_pan.q_velocity = v,
            GainField::LqrRTorque => g.lqr_pan.r_torque = v,
            GainField::KalmanProcess => g.kalman_pan.process_torque_sigma_nm = v,
            GainField::KalmanMeasurement => g.kalman_pan.measurement_sigma_rad = v,
        }
    }

    /// The value's own rule (the design check comes after).
    pub fn check(self, v: f64) -> Result<(), GainError> {
        if !v.is_finite() {
            return Err(GainError::NotFinite { value: v });
        }
        let strictly = matches!(
            self,
            GainField::DerivativePole(_)
                | GainField::LqrRTorque
                | GainField::KalmanProcess
                | GainField::KalmanMeasurement
        );
        if strictly && v <= 0.0 {
            return Err(GainError::NotPositive { value: v });
        }
        if v < 0.0 {
            return Err(GainError::Negative { value: v });
        }
        Ok(())
    }

    /// Is this a weight of the pan LQG design (so a change needs a new Riccati solution)?
    pub fn is_lqg(self) -> bool {
        matches!(
            self,
            GainField::LqrQPosition
                | GainField::LqrQVelocity
                | GainField::LqrRTorque
                | GainField::KalmanProcess
                | GainField::KalmanMeasurement
        )
    }
}

/// Why a typed gain is refused by its own rule.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum GainError {
    #[error("{value} is not a finite number")]
    NotFinite { value: f64 },
    #[error("must be positive, got {value}")]
    NotPositive { value: f64 },
    #[error("must be zero or positive, got {value}")]
    Negative { value: f64 },
}

/// Why a typed gain or weight is refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GainInputError {
    /// The field's own bound.
    #[error("{source}")]
    Rule { field: GainField, source: GainError },
    /// A weight for which the Riccati equations no longer solve.
    #[error("LQG design failed: {source}")]
    LqgDesign {
        field: GainField,
        source: DesignError,
    },
}

/// Why the draft has no LQG design.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DesignError {
    #[error("not designed yet")]
    NotDesigned,
    /// The Riccati equations do not solve for these weights (the control
    /// module's message).
    #[error("{0}")]
    Failed(String),
}

/// The gains an LQG design produced, for display.
#[derive(Debug, Clone, PartialEq)]
pub struct DesignSummary {
    /// Named values, e.g. ("K position", 250.0).
    pub values: Vec<(String, f64)>,
}

/// Designs the pan LQG for a gain set: the resulting gains, or why it failed.
pub type Designer =
    Arc<dyn Fn(&Profile, &GainSet) -> Result<DesignSummary, DesignError> + Send + Sync>;

#[derive(Debug, Clone, PartialEq)]
pub struct GainsState {
    pub selected: usize,
    /// Being edited, not yet in the loop.
    pub draft: GainSet,
    /// Sent to the servo loop last.
    pub applied: GainSet,
    /// The profile's (what saving compares against).
    pub profile: GainSet,
    /// Snapshots (draft, applied) before each change, newest last.
    pub undo: Vec<(GainSet, GainSet)>,
    pub diff: bool,
    /// On a terminal too small for the table and the design panel both,
    /// the design panel is shown instead of the table (`v`).
    pub design_view: bool,
    /// The draft's LQG design.
    pub design: Result<DesignSummary, DesignError>,
    /// The last rejected value and why.
    pub rejected: Option<String>,
}

impl GainsState {
    pub fn field(&self) -> GainField {
        GainField::ALL[self.selected.min(GainField::ALL.len() - 1)]
    }
    pub fn draft_pending(&self) -> bool {
        self.draft != self.applied
    }
    /// Fields whose live value differs from the profile's: (field, profile, live).
    pub fn diff_rows(&self) -> Vec<(GainField, f64, f64)> {
        GainField::ALL
            .iter()
            .filter_map(|f| {
                let (a, b) = (f.get(&self.profile), f.get(&self.applied));
                (a != b).then_some((*f, a, b))
            })
            .collect()
    }

    /// The profile's gains, live and drafted (not designed yet).
    pub fn new(p: &Profile) -> Self {
        let gains = GainSet::from_profile(p);
        Self {
            selected: 0,
            draft: gains.clone(),
            applied: gains.clone(),
            profile: gains,
            undo: Vec::new(),
            diff: false,
            design_view: false,
            design: Err(DesignError::NotDesigned),
            rejected: None,
        }
    }

    /// Design the draft's LQG again.
    pub fn redesign(&mut self, p: &Profile, designer: &Designer) {
        self.design = designer(p, &self.draft);
    }

    /// Apply one of this pane's actions.
    pub fn update(&mut self, action: &Action, p: &Profile, designer: &Designer) -> Vec<Effect> {
        match action {
            Action::SelectPrev | Action::SelectNext => step_selection(
                &mut self.selected,
                GainField::ALL.len(),
                *action == Action::SelectNext,
            ),
            Action::Edit => {
                let target = InputTarget::Field(PaneId::Gains, self.selected.min(14));
                let value = self.field().get(&self.draft);
                return vec![Effect::Input(TextInput::new(target, value))];
            }
            Action::ApplyGains => return self.apply(),
            Action::Undo => return self.undo(p, designer),
            Action::ToggleDiff => self.diff = !self.diff,
            Action::ToggleDesign => self.design_view = !self.design_view,
            Action::RevertDraft if self.draft_pending() => {
                self.undo.push((self.draft.clone(), self.applied.clone()));
                self.draft = self.applied.clone();
                self.rejected = None;
                self.redesign(p, designer);
            }
            Action::SaveGains => {
                let said = if self.draft_pending() {
                    Effect::say(
                        Level::Warn,
                        "the draft is not applied: apply (a) or revert (r) it first; save writes the live gains",
                    )
                } else if self.applied == self.profile {
                    Effect::say(
                        Level::Info,
                        "the live gains are the profile's: nothing to save",
                    )
                } else {
                    Effect::Confirm(Confirm::SaveGains)
                };
                return vec![said];
            }
            _ => {}
        }
        Vec::new()
    }

    /// A typed value for field `index` into the draft.
    pub fn commit(
        &mut self,
        index: usize,
        v: f64,
        p: &Profile,
        designer: &Designer,
    ) -> Result<Vec<Effect>, GainInputError> {
        let f = GainField::ALL[index.min(GainField::ALL.len() - 1)];
        f.check(v)
            .map_err(|source| GainInputError::Rule { field: f, source })?;
        let mut trial = self.draft.clone();
        f.set(&mut trial, v);
        if f.is_lqg() {
            // A weight is only accepted when the Riccati equations still solve.
            let design = designer(p, &trial)
                .map_err(|source| GainInputError::LqgDesign { field: f, source })?;
            self.design = Ok(design);
        }
        if trial != self.draft {
            self.undo.push((self.draft.clone(), self.applied.clone()));
            self.draft = trial;
        }
        self.rejected = None;
        Ok(vec![Effect::say(
            Level::Info,
            format!("{} = {v} (draft: a applies)", f.describe().1),
        )])
    }

    /// A typed value for field `index` was rejected.
    pub fn note_rejected(&mut self, index: usize, why: &dyn std::fmt::Display) {
        let f = GainField::ALL[index.min(GainField::ALL.len() - 1)];
        self.rejected = Some(format!("{}: {why}", f.describe().1));
    }

    fn apply(&mut self) -> Vec<Effect> {
        if !self.draft_pending() {
            return vec![Effect::say(Level::Info, "the draft is already live")];
        }
        if let Err(e) = &self.design {
            let msg = format!("not applied: the draft's LQG design fails: {e}");
            return vec![Effect::say(Level::Error, msg)];
        }
        self.undo.push((self.draft.clone(), self.applied.clone()));
        self.applied = self.draft.clone();
        vec![
            Effect::say(Level::Ok, "gains applied to the servo loop"),
            Effect::Rig(Command::SetGains(Box::new(self.applied.clone()))),
        ]
    }

    fn undo(&mut self, p: &Profile, designer: &Designer) -> Vec<Effect> {
        let Some((draft, applied)) = self.undo.pop() else {
            return vec![Effect::say(Level::Info, "nothing to undo")];
        };
        let resend = applied != self.applied;
        self.draft = draft;
        self.applied = applied;
        self.rejected = None;
        self.redesign(p, designer);
        if resend {
            vec![
                Effect::say(Level::Ok, "undone: previous gains re-applied"),
                Effect::Rig(Command::SetGains(Box::new(self.applied.clone()))),
            ]
        } else {
            vec![Effect::say(Level::Info, "undone")]
        }
    }

    /// Write the live gains into the profile file at `path` (comments kept,
    /// atomic; the operator said yes).
    pub fn save(&mut self, path: Option<&Path>) -> Vec<Effect> {
        let values: Vec<(String, f64)> = GainField::ALL
            .iter()
            .map(|f| {
                let (table, key) = f.profile_key();
                (format!("{table}.{key}"), f.get(&self.applied))
            })
            .collect();
        match crate::profile::ProfileEdit::new()
            .set_all(values)
            .noting(format!(
                "gains set in the console, {}",
                crate::export::runlog::local_date()
            ))
            .save(path)
        {
            Ok(edited) => {
                self.profile = self.applied.clone();
                vec![Effect::say(
                    Level::Ok,
                    format!("gains {}", edited.describe()),
                )]
            }
            Err(e) => vec![Effect::say(Level::Error, format!("not saved: {e}"))],
        }
    }
}

/// The console's LQG designer: the control module's pan LQG at the profile's
/// tilt set point, its gains for display.
pub fn lqg_designer() -> Designer {
    Arc::new(|p: &Profile, g: &GainSet| {
        let model = crate::model::dynamics::PanTiltModel::from_profile(p);
        let lqg = crate::control::lqg::PanLqg::from_gains(
            &model,
            g,
            p.control.tilt_setpoint_rad,
            p.servo.period_s,
        )
        .map_err(|e| DesignError::Failed(e.to_string()))?;
        let k = lqg.gains();
        Ok(DesignSummary {
            values: vec![
                ("K pos (N·m/rad)".into(), k.k[0]),
                ("K vel (N·m·s/rad)".into(), k.k[1]),
                ("L pos".into(), k.m[0]),
                ("L vel".into(), k.m[1]),
                ("L dist".into(), k.m[2]),
                ("J (kg·m²)".into(), k.inertia_kg_m2),
            ],
        })
    })
}

#[cfg(test)]
mod tests;
