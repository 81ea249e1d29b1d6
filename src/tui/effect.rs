//! What the panes hand back to the console: effects (gitui's queue, typed),
//! the status-line message levels, yes/no questions and text entries. A leaf
//! module: the panes and the app both use it, it uses neither.

use super::action::PaneId;
use super::feeds::rig::Request;
use crate::rig::{AxisId, Command};

/// How serious a status-line message is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Level {
    Info,
    Ok,
    Warn,
    Error,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Message {
    pub text: String,
    pub level: Level,
}

/// A yes/no question the console is waiting on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Confirm {
    Quit,
    SaveGains,
    SaveFriction,
    Strike,
    /// Run a checklist step that arms and moves the rig.
    RunStep(crate::checklist::Step),
}

impl Confirm {
    pub fn question(self) -> &'static str {
        match self {
            Confirm::Quit => "The rig is armed. Disarm and quit?",
            Confirm::SaveGains => "Write the live gains into the profile file?",
            Confirm::SaveFriction => "Write the fitted friction into the profile file?",
            Confirm::Strike => {
                "The rig will arm, move the face to the strike's angle and launch a ball. Strike?"
            }
            Confirm::RunStep(step) => {
                use crate::checklist::Step;
                match step {
                    Step::LaunchPoint | Step::Drag | Step::Latency => {
                        "The rig will arm, hold the paddle at rest and launch balls. Run the step?"
                    }
                    Step::FrictionPan => {
                        "The rig will arm and drive the pan with voltages (it spins freely). Run the pan sweep?"
                    }
                    Step::FrictionTilt => {
                        "The rig will arm and drive the tilt with voltages. Run the tilt sweep?"
                    }
                    Step::ControllerCheck => {
                        "The rig will arm and step each axis (pan 0.5 rad, tilt 1 rad). Run the check?"
                    }
                    _ => "The rig will arm and move. Run the step?",
                }
            }
        }
    }
}

/// Which value a text entry is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InputTarget {
    /// The Encoders pane's set point for an axis.
    SetPoint(AxisId),
    /// A pane's editable field, by its index in the pane's field list.
    Field(PaneId, usize),
    /// The Strike pane's landing measured by hand (a rig that cannot see it).
    Landing,
}

/// A value being typed.
#[derive(Debug, Clone, PartialEq)]
pub struct TextInput {
    pub target: InputTarget,
    pub buffer: String,
    /// Why the last commit was rejected.
    pub error: Option<String>,
}

impl TextInput {
    /// An entry for `target` starting from `value`.
    pub fn new(target: InputTarget, value: impl std::fmt::Display) -> Self {
        Self {
            target,
            buffer: value.to_string(),
            error: None,
        }
    }
}

/// What a pane's update asks the console to do.
#[derive(Debug, Clone, PartialEq)]
pub enum Effect {
    /// A command to the rig, through the rig worker.
    Rig(Command),
    /// A request to the rig worker (sweeps, replay history).
    Worker(Request),
    /// Ask the operator yes or no.
    Confirm(Confirm),
    /// Open a text entry.
    Input(TextInput),
    /// Show a message on the status line.
    Say(Level, String),
    /// Forget the camera's track and fit (a new launch starts).
    ResetTrack,
    /// Open the Calibrate pane on a checklist step and start it there (as
    /// its `Enter` does).
    OpenStep(crate::checklist::Step),
    /// Run a checklist step (the pane checked it may, and asked).
    RunStep(crate::checklist::Step),
    /// Save the Calibrate pane's result into the profile.
    AcceptStep,
    /// Put back what the last accepted result replaced.
    UndoStep,
    /// Stop the running checklist step.
    CancelStep,
    /// Write the calibration report.
    CalibrationReport,
}

impl Effect {
    pub fn say(level: Level, text: impl Into<String>) -> Self {
        Effect::Say(level, text.into())
    }
}
