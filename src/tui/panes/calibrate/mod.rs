//! Pane 6, Calibrate: the checklist (`checklist::status`) with each step's
//! state and why, the selected step's place (on the rig, on the host, or not
//! here and why), the running step's progress and time left, and its
//! result beside the profile's value with the difference and the 95 %
//! interval, waiting to be accepted (`s`, saved with a backup, one undo
//! `u`) or rejected (`x`). The app runs the steps and does the saves; the
//! pane keeps what it shows and asks for them with effects.

#[cfg(test)]
mod tests;
pub mod view;

pub use view::render;

use crate::checklist::{State as StepState, Step, StepStatus};
use crate::tui::action::Action;
use crate::tui::effect::{Confirm, Effect, Level};
use crate::tui::feeds::steps::{Place, StepResult};
use std::path::PathBuf;

/// A step running now.
#[derive(Debug, Clone, PartialEq)]
pub struct Running {
    pub step: Step,
    pub fraction: f64,
    pub elapsed_s: f64,
}

impl Running {
    /// Wall time left at the pace so far (none until a little is done).
    pub fn left_s(&self) -> Option<f64> {
        (self.fraction >= 0.02 && self.fraction < 1.0)
            .then(|| self.elapsed_s * (1.0 - self.fraction) / self.fraction)
    }
}

/// A finished step's result, waiting for `s` or `x`.
#[derive(Debug, Clone, PartialEq)]
pub struct Pending {
    pub step: Step,
    pub result: StepResult,
    /// Each value's key and the profile's value of it now (none: the
    /// profile has no such key, e.g. a named figure).
    pub saved: Vec<(String, Option<f64>)>,
}

impl Pending {
    /// The values accepting it writes: the keys the step names.
    pub fn writes(&self) -> Vec<(String, f64)> {
        self.result
            .values
            .iter()
            .filter(|(k, _)| self.step.writes_keys().contains(&k.as_str()))
            .cloned()
            .collect()
    }
}

/// What `u` puts back: the file and the values the last accept replaced.
#[derive(Debug, Clone, PartialEq)]
pub struct Undo {
    pub step: Step,
    pub path: PathBuf,
    pub previous: Vec<(String, f64)>,
}

#[derive(Debug, Clone, PartialEq, Default)]
pub struct CalibrateState {
    /// The checklist against the profile on disk.
    pub rows: Vec<StepStatus>,
    /// Where the records are kept (beside the profile).
    pub records: Option<PathBuf>,
    /// Why the checklist could not be read, if it could not.
    pub error: Option<String>,
    pub selected: usize,
    /// Where each step runs on this console's rig (empty: no step runs here).
    pub places: Vec<(Step, Place)>,
    pub running: Option<Running>,
    pub pending: Option<Pending>,
    pub undo: Option<Undo>,
    /// The last outcome, for the step panel.
    pub note: Option<(Level, String)>,
    /// A report being written, and the last one written.
    pub report_running: bool,
    pub report: Option<String>,
    /// The saved background against the camera's view, as last compared
    /// (none: not compared, no camera or no background saved), and whether
    /// a comparison is running.
    pub view: Option<crate::checklist::BackgroundView>,
    pub view_running: bool,
}

/// Why nothing runs in a console without a step runner.
pub const NO_RUNNER: &str = "this console runs no calibration steps (a replay, or no rig)";

impl CalibrateState {
    pub fn place(&self, step: Step) -> Place {
        self.places
            .iter()
            .find(|(s, _)| *s == step)
            .map(|(_, p)| p.clone())
            .unwrap_or_else(|| Place::Unavailable(NO_RUNNER.into()))
    }

    pub fn selected_step(&self) -> Step {
        Step::ALL[self.selected.min(Step::ALL.len() - 1)]
    }

    fn row(&self, step: Step) -> Option<&StepStatus> {
        self.rows.iter().find(|r| r.step == step)
    }

    /// The first step that is not fresh and can run here.
    pub fn next_step(&self) -> Option<Step> {
        Step::ALL.into_iter().find(|s| {
            self.row(*s).is_some_and(|r| r.state != StepState::Fresh)
                && !matches!(self.place(*s), Place::Unavailable(_))
        })
    }

    pub fn update(&mut self, action: &Action) -> Vec<Effect> {
        let n = Step::ALL.len();
        match action {
            Action::SelectNext => super::step_selection(&mut self.selected, n, true),
            Action::SelectPrev => super::step_selection(&mut self.selected, n, false),
            Action::RunStep => return self.start(self.selected_step()),
            Action::RunNextStep => {
                return match self.next_step() {
                    Some(s) => {
                        self.selected = Step::ALL.iter().position(|x| *x == s).unwrap_or(0);
                        self.start(s)
                    }
                    None => vec![Effect::say(
                        Level::Info,
                        "every step that can run here is fresh",
                    )],
                };
            }
            Action::AcceptStep => {
                return match &self.pending {
                    Some(_) => vec![Effect::AcceptStep],
                    None => vec![Effect::say(Level::Warn, "no result to accept: run a step")],
                };
            }
            Action::RejectStep => {
                return match self.pending.take() {
                    Some(p) => {
                        let text = format!(
                            "{}: result rejected, the profile is untouched",
                            p.step.name()
                        );
                        self.note = Some((Level::Info, text.clone()));
                        vec![Effect::say(Level::Info, text)]
                    }
                    None => vec![Effect::say(Level::Warn, "no result to reject")],
                };
            }
            Action::UndoStep => {
                return match &self.undo {
                    Some(_) => vec![Effect::UndoStep],
                    None => vec![Effect::say(Level::Warn, "nothing to undo")],
                };
            }
            Action::CancelStep => {
                return match &self.running {
                    Some(_) => vec![Effect::CancelStep],
                    None => vec![Effect::say(Level::Info, "no step is running")],
                };
            }
            Action::CalibrationReport => {
                return if self.report_running {
                    vec![Effect::say(Level::Info, "the report is being written")]
                } else {
                    vec![Effect::CalibrationReport]
                };
            }
            _ => {}
        }
        Vec::new()
    }

    /// Select `step` and ask to run it, as `Enter` on it does (another
    /// pane's key for it).
    pub fn run(&mut self, step: Step) -> Vec<Effect> {
        self.selected = Step::ALL.iter().position(|x| *x == step).unwrap_or(0);
        self.start(step)
    }

    /// Ask to run `step`: refused while another runs or a result waits, or
    /// where it cannot run; asked first when it drives the rig.
    fn start(&mut self, step: Step) -> Vec<Effect> {
        if let Some(r) = &self.running {
            return vec![Effect::say(
                Level::Warn,
                format!("{} is running (Esc cancels it)", r.step.name()),
            )];
        }
        if let Some(p) = &self.pending {
            return vec![Effect::say(
                Level::Warn,
                format!(
                    "{}: accept (s) or reject (x) its result first",
                    p.step.name()
                ),
            )];
        }
        match self.place(step) {
            Place::Unavailable(why) => {
                let text = format!("{} cannot run here: {why}", step.name());
                self.note = Some((Level::Warn, text.clone()));
                vec![Effect::say(Level::Warn, text)]
            }
            Place::Rig => vec![Effect::Confirm(Confirm::RunStep(step))],
            Place::Host => vec![Effect::RunStep(step)],
        }
    }

    /// A step was started.
    pub fn started(&mut self, step: Step) {
        self.running = Some(Running {
            step,
            fraction: 0.0,
            elapsed_s: 0.0,
        });
        self.note = None;
    }

    pub fn progress(&mut self, step: Step, fraction: f64, elapsed_s: f64) {
        if let Some(r) = self.running.as_mut().filter(|r| r.step == step) {
            r.fraction = fraction;
            r.elapsed_s = elapsed_s;
        }
    }
}
