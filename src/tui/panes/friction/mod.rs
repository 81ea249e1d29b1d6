//! Pane 3, Friction ID: the sweep plan (axis, voltage range, steps), the
//! running sweep's progress and points, the fit, and saving it.

pub mod view;

use super::super::action::{Action, PaneId};
use super::super::effect::{Confirm, Effect, InputTarget, Level, TextInput};
use super::super::feeds::rig::Request;
use super::super::feeds::runlog::{SessionRecord, SweepRecord};
use super::super::feeds::sweep::{FrictionFit, SweepPhase, SweepPlan, SweepStatus};
use super::step_selection;
use crate::ident::record;
use crate::ident::sweep::SweepPoint;
use crate::profile::Profile;
use crate::rig::AxisId;
use std::path::Path;

pub use view::render;

/// The steps a sweep may take.
pub const SWEEP_STEPS: std::ops::RangeInclusive<usize> = 3..=50;

/// Why a typed sweep setting is refused.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum FrictionInputError {
    /// A sweep voltage (`field`) must be above zero.
    #[error("must be positive, got {value_v}")]
    NotPositive { field: FrictionField, value_v: f64 },
    #[error("a whole number from {min} to {max}, got {value}")]
    Steps { value: f64, min: usize, max: usize },
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrictionField {
    Axis,
    MinVoltage,
    MaxVoltage,
    Steps,
}

impl FrictionField {
    pub const ALL: [FrictionField; 4] = [
        FrictionField::Axis,
        FrictionField::MinVoltage,
        FrictionField::MaxVoltage,
        FrictionField::Steps,
    ];
    pub fn label(self) -> &'static str {
        match self {
            FrictionField::Axis => "axis",
            FrictionField::MinVoltage => "lowest |V|",
            FrictionField::MaxVoltage => "highest |V|",
            FrictionField::Steps => "steps",
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct FrictionState {
    pub axis: AxisId,
    pub v_min_v: f64,
    pub v_max_v: f64,
    pub steps: usize,
    pub selected: usize,
    pub status: Option<SweepStatus>,
    /// The sweep's points as it recorded them.
    pub points: Vec<SweepPoint>,
    /// The fit shown (the last finished sweep's).
    pub fit: Option<FrictionFit>,
    pub saved: bool,
}

fn round2(v: f64) -> f64 {
    (v * 100.0).round() / 100.0
}

/// Rounded down to the hundredth: a voltage shown to two places that the
/// servo's cap still allows.
fn floor2(v: f64) -> f64 {
    (v * 100.0 + 1e-9).floor() / 100.0
}

impl FrictionState {
    /// The pan's default plan from the profile.
    pub fn new(p: &Profile) -> Self {
        let (lo, hi, steps) = Self::default_range(p, AxisId::Pan);
        Self {
            axis: AxisId::Pan,
            v_min_v: lo,
            v_max_v: hi,
            steps,
            selected: 0,
            status: None,
            points: Vec::new(),
            fit: None,
            saved: false,
        }
    }
    pub fn running(&self) -> bool {
        self.status
            .as_ref()
            .is_some_and(|s| s.phase == SweepPhase::Running)
    }
    pub fn field(&self) -> FrictionField {
        FrictionField::ALL[self.selected.min(FrictionField::ALL.len() - 1)]
    }
    /// The ident module's default plan for an axis: (lowest, highest, steps).
    pub fn default_range(p: &Profile, axis: AxisId) -> (f64, f64, usize) {
        let cfg = crate::ident::sweep::SweepConfig::for_axis(axis, p);
        let lo = cfg.voltages_v.first().copied().unwrap_or(1.0);
        let hi = cfg.voltages_v.last().copied().unwrap_or(lo);
        // The top voltage is often the servo's cap (e.g. 10.397 V for the
        // tilt): rounding it up would ask for more than the loop applies.
        (round2(lo), floor2(hi), cfg.voltages_v.len().max(3))
    }

    /// The break-away voltages the running or last sweep measured.
    pub fn breakaway_v(&self) -> [Option<f64>; 2] {
        match (&self.fit, &self.status) {
            (Some(f), _) => f.breakaway_v,
            (None, Some(st)) => st.breakaway_v,
            (None, None) => [None; 2],
        }
    }

    /// The points as a run log records them (`ident::record`): the columns
    /// the `friction` plot kind reads, for the pane's chart and its export.
    pub fn plot_columns(&self) -> Vec<(String, Vec<f64>)> {
        let rows = self.rows(self.breakaway_v());
        record::SWEEP_COLUMNS
            .iter()
            .enumerate()
            .map(|(i, name)| (name.to_string(), rows.iter().map(|r| r[i]).collect()))
            .collect()
    }

    /// The points as rows of `record::SWEEP_COLUMNS`, flagged by `breakaway_v`.
    fn rows(&self, breakaway_v: [Option<f64>; 2]) -> Vec<[f64; 9]> {
        self.points
            .iter()
            .map(|p| record::sweep_row(p, breakaway_v))
            .collect()
    }

    /// The fit as the run result the `friction` plot kind reads.
    pub fn plot_result(&self) -> serde_json::Value {
        self.result_of(self.fit.as_ref())
    }

    /// `fit` (of these points) as the `friction` plot kind reads it.
    fn result_of(&self, fit: Option<&FrictionFit>) -> serde_json::Value {
        let mut result = serde_json::json!({});
        let Some(fit) = fit else {
            return result;
        };
        for (key, d) in [("positive", fit.positive), ("negative", fit.negative)] {
            if let Some(d) = d {
                result[key] = serde_json::json!({
                    "coulomb_nm": d.coulomb_nm,
                    "viscous_nm_s_per_rad": d.viscous_nm_s_per_rad,
                    "r_squared": d.r_squared,
                });
            }
        }
        if let Some(mask) = fit.fitted.as_ref().filter(|m| m.len() == self.points.len()) {
            result["fitted"] = record::fitted_json(mask);
        }
        result
    }

    /// Apply one of this pane's actions.
    pub fn update(&mut self, action: &Action, profile: &Profile, armed: bool) -> Vec<Effect> {
        match action {
            Action::SelectPrev | Action::SelectNext => step_selection(
                &mut self.selected,
                FrictionField::ALL.len(),
                *action == Action::SelectNext,
            ),
            Action::Edit => return self.begin_edit(profile),
            Action::StartSweep => return self.start_sweep(profile, armed),
            Action::CancelSweep if self.running() => {
                return vec![
                    Effect::say(Level::Info, "cancelling the sweep"),
                    Effect::Worker(Request::CancelSweep),
                ];
            }
            Action::SaveFriction if self.fit.is_some() => {
                return vec![Effect::Confirm(Confirm::SaveFriction)];
            }
            Action::SaveFriction => {
                return vec![Effect::say(
                    Level::Warn,
                    "no fit to save: run a sweep first (r)",
                )];
            }
            _ => {}
        }
        Vec::new()
    }

    fn begin_edit(&mut self, profile: &Profile) -> Vec<Effect> {
        if self.running() {
            return vec![Effect::say(
                Level::Warn,
                "a sweep is running: cancel it (c) to change the plan",
            )];
        }
        let value = match self.field() {
            FrictionField::Axis => {
                self.axis = match self.axis {
                    AxisId::Pan => AxisId::Tilt,
                    AxisId::Tilt => AxisId::Pan,
                };
                (self.v_min_v, self.v_max_v, self.steps) =
                    FrictionState::default_range(profile, self.axis);
                return Vec::new();
            }
            FrictionField::MinVoltage => self.v_min_v,
            FrictionField::MaxVoltage => self.v_max_v,
            FrictionField::Steps => self.steps as f64,
        };
        let target = InputTarget::Field(PaneId::Friction, self.selected.min(3));
        vec![Effect::Input(TextInput::new(target, value))]
    }

    /// A typed value for field `index`.
    pub fn commit(&mut self, index: usize, v: f64) -> Result<Vec<Effect>, FrictionInputError> {
        let field = FrictionField::ALL.get(index).copied();
        match field {
            Some(f @ (FrictionField::MinVoltage | FrictionField::MaxVoltage)) => {
                if v <= 0.0 {
                    return Err(FrictionInputError::NotPositive {
                        field: f,
                        value_v: v,
                    });
                }
                if f == FrictionField::MinVoltage {
                    self.v_min_v = v;
                } else {
                    self.v_max_v = v;
                }
            }
            Some(FrictionField::Steps) => {
                let (min, max) = (*SWEEP_STEPS.start(), *SWEEP_STEPS.end());
                if v.fract() != 0.0 || !(min as f64..=max as f64).contains(&v) {
                    return Err(FrictionInputError::Steps { value: v, min, max });
                }
                self.steps = v as usize;
            }
            Some(FrictionField::Axis) | None => {}
        }
        Ok(Vec::new())
    }

    fn start_sweep(&mut self, profile: &Profile, armed: bool) -> Vec<Effect> {
        if self.running() {
            return vec![Effect::say(
                Level::Warn,
                "a sweep is already running (c cancels it)",
            )];
        }
        if !armed {
            return vec![Effect::say(
                Level::Warn,
                "arm the rig first (A): the sweep drives the motor",
            )];
        }
        let plan = SweepPlan {
            axis: self.axis,
            v_min_v: self.v_min_v,
            v_max_v: self.v_max_v,
            steps: self.steps,
            profile: Box::new(profile.clone()),
        };
        if let Err(e) = plan.check() {
            return vec![Effect::say(Level::Error, format!("sweep not started: {e}"))];
        }
        self.points.clear();
        self.saved = false;
        self.status = Some(SweepStatus {
            phase: SweepPhase::Running,
            axis: Some(plan.axis),
            progress: 0.0,
            label: "starting".into(),
            breakaway_v: [None; 2],
            fit: None,
            message: None,
        });
        let text = format!(
            "sweeping {} from {} to {} V in {} steps",
            plan.axis.name(),
            plan.v_min_v,
            plan.v_max_v,
            plan.steps
        );
        vec![
            Effect::say(Level::Info, text),
            Effect::Worker(Request::StartSweep(plan)),
        ]
    }

    /// The sweep runner's report.
    pub fn on_sweep(&mut self, st: SweepStatus) -> Vec<Effect> {
        let said = match st.phase {
            SweepPhase::Done => {
                self.fit = st.fit.clone();
                Some(Effect::say(
                    Level::Ok,
                    "sweep done: fit ready (s saves it to the profile)",
                ))
            }
            SweepPhase::Cancelled => Some(Effect::say(
                Level::Warn,
                format!(
                    "sweep cancelled: {}",
                    st.message.as_deref().unwrap_or("by request")
                ),
            )),
            SweepPhase::Failed => Some(Effect::say(
                Level::Error,
                format!(
                    "sweep failed: {}",
                    st.message.as_deref().unwrap_or("no reason given")
                ),
            )),
            SweepPhase::Running => None,
        };
        let mut out: Vec<Effect> = said.into_iter().collect();
        if st.phase != SweepPhase::Running && !self.points.is_empty() {
            // The sweep as the pane holds it, for the session's log: its
            // fit only if it finished (a stopped one has none of its own).
            let fit = st.fit.as_ref().filter(|_| st.phase == SweepPhase::Done);
            let breakaway_v = fit.map_or(st.breakaway_v, |f| f.breakaway_v);
            out.push(Effect::Worker(Request::Record(SessionRecord::Sweep(
                Box::new(SweepRecord {
                    axis: st.axis.unwrap_or(self.axis),
                    phase: st.phase,
                    rows: self.rows(breakaway_v),
                    result: self.result_of(fit),
                    fit: fit.map_or(serde_json::Value::Null, FrictionFit::to_json),
                }),
            ))));
        }
        self.status = Some(st);
        out
    }

    /// Write the fit into the profile file at `path` (the operator said yes)
    /// and into the in-memory `profile`.
    pub fn save(&mut self, path: Option<&Path>, profile: &mut Profile) -> Vec<Effect> {
        let Some(fit) = self.fit.clone() else {
            return Vec::new();
        };
        let (Some(pos), Some(neg)) = (fit.positive, fit.negative) else {
            return vec![Effect::say(
                Level::Warn,
                "the fit lacks a direction: nothing saved",
            )];
        };
        let update = crate::ident::save::FrictionUpdate {
            coulomb_positive_nm: pos.coulomb_nm,
            viscous_positive_nm_s_per_rad: pos.viscous_nm_s_per_rad,
            coulomb_negative_nm: neg.coulomb_nm,
            viscous_negative_nm_s_per_rad: neg.viscous_nm_s_per_rad,
            breakaway_voltage_v: match fit.breakaway_v {
                [Some(a), Some(c)] => Some(a.max(c)),
                [Some(a), None] | [None, Some(a)] => Some(a),
                [None, None] => None,
            },
        };
        let note = format!(
            "{} friction sweep in the console, {}",
            fit.axis.name(),
            crate::export::runlog::local_date()
        );
        match crate::ident::save::save(path, fit.axis, &update, &note) {
            Ok(edited) => {
                self.saved = true;
                update_profile_friction(profile, &fit);
                vec![Effect::say(
                    Level::Ok,
                    format!("friction {}", edited.describe()),
                )]
            }
            Err(e) => vec![Effect::say(Level::Error, format!("not saved: {e}"))],
        }
    }
}

/// Put a fit's coefficients into the in-memory profile (after a save).
fn update_profile_friction(p: &mut Profile, fit: &FrictionFit) {
    let f = match fit.axis {
        AxisId::Pan => &mut p.pan.friction,
        AxisId::Tilt => &mut p.tilt.friction,
    };
    if let Some(d) = fit.positive {
        f.coulomb_positive_nm = d.coulomb_nm;
        f.viscous_positive_nm_s_per_rad = d.viscous_nm_s_per_rad;
    }
    if let Some(d) = fit.negative {
        f.coulomb_negative_nm = d.coulomb_nm;
        f.viscous_negative_nm_s_per_rad = d.viscous_nm_s_per_rad;
    }
}

#[cfg(test)]
mod tests;
