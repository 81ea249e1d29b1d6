//! What the operator asked for, apart from how it was typed: raw terminal
//! events go through the keymap and come out as an `Action`, and only
//! `App::apply` turns actions into state changes and rig commands.

/// The console's panes, in tab order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PaneId {
    Encoders,
    Vision,
    Friction,
    Gains,
    Strike,
    /// The calibration checklist.
    Calibrate,
}

impl PaneId {
    pub const ALL: [PaneId; 6] = [
        PaneId::Encoders,
        PaneId::Vision,
        PaneId::Friction,
        PaneId::Gains,
        PaneId::Strike,
        PaneId::Calibrate,
    ];

    pub fn index(self) -> usize {
        self as usize
    }

    pub fn title(self) -> &'static str {
        match self {
            PaneId::Encoders => "Encoders",
            PaneId::Vision => "Vision",
            PaneId::Friction => "Friction ID",
            PaneId::Gains => "Gains",
            PaneId::Strike => "Strike",
            PaneId::Calibrate => "Calibrate",
        }
    }

    /// The short name used in file names (exports).
    pub fn slug(self) -> &'static str {
        match self {
            PaneId::Encoders => "encoders",
            PaneId::Vision => "vision",
            PaneId::Friction => "friction",
            PaneId::Gains => "gains",
            PaneId::Strike => "strike",
            PaneId::Calibrate => "calibrate",
        }
    }

    pub fn next(self) -> Self {
        Self::ALL[(self.index() + 1) % Self::ALL.len()]
    }

    pub fn prev(self) -> Self {
        Self::ALL[(self.index() + Self::ALL.len() - 1) % Self::ALL.len()]
    }
}

/// Everything the operator can ask for.
#[derive(Debug, Clone, PartialEq)]
pub enum Action {
    // ---- everywhere
    /// Quit (asks first while the rig is armed).
    Quit,
    FocusPane(PaneId),
    NextPane,
    PrevPane,
    ToggleHelp,
    /// Scroll the help overlay by this many lines.
    HelpScroll(i32),
    /// Ask the servo loop to latch an e-stop.
    EStop,
    Arm,
    Disarm,
    /// Clear a latched e-stop or trip (the rig stays disarmed).
    Rearm,
    /// Export the focused pane's plot as a PNG.
    Export,
    /// Answer to a confirmation question.
    Confirm(bool),
    // ---- forms (every pane's editable fields)
    SelectPrev,
    SelectNext,
    /// Edit (or toggle) the selected field.
    Edit,
    // ---- text entry
    InputChar(char),
    InputBackspace,
    InputCommit,
    InputCancel,
    // ---- encoders
    TogglePause,
    ZoomIn,
    ZoomOut,
    ToggleAutoscale,
    /// Show the other axis (narrow terminals show one at a time).
    ToggleAxis,
    /// Type a set point for the shown axis.
    BeginSetPoint,
    /// A step of the step size from the current reference, + or −.
    Step(f64),
    StepSizeUp,
    StepSizeDown,
    /// Switch the shown axis between PID and LQG.
    ToggleController,
    /// Stop driving the shown axis (zero torque, stays armed).
    IdleAxis,
    /// Hold the shown axis at 0 rad: a freely turning axis a sweep left
    /// many turns out is taken as its nearest equivalent angle (the loop
    /// re-references it by whole turns), so it stays within its limits.
    HomeAxis,
    /// Move the time cursor by this many samples (paused or replay).
    CursorStep(i32),
    /// Move the time cursor by this fraction of the window.
    CursorJump(f64),
    /// Put mark A (or B) at the cursor.
    MarkA,
    MarkB,
    /// Drop the cursor and its marks.
    ClearMarks,
    /// Show / hide the window statistics.
    ToggleStats,
    // ---- vision
    /// The adaptive detector learns a new background from the next frames.
    RelearnBackground,
    /// The checklist's camera latency step, on the Calibrate pane.
    CalibrateLatency,
    /// The checklist's drag step (the ball's drag coefficient and the
    /// camera's distance), on the Calibrate pane.
    CalibrateDrag,
    // ---- friction
    StartSweep,
    CancelSweep,
    SaveFriction,
    // ---- gains
    ApplyGains,
    Undo,
    ToggleDiff,
    /// On a terminal too small for both: the design panel or the table.
    ToggleDesign,
    RevertDraft,
    SaveGains,
    // ---- strike
    Launch,
    /// The strike sequence at the pane's target.
    Strike,
    /// Strike with one camera or two (the simulated rig with a `[camera2]`).
    ToggleCameras,
    /// Forget the learned strike corrections.
    ResetCorrections,
    ClearHistory,
    // ---- calibrate (the checklist)
    /// Run the selected step.
    RunStep,
    /// Run the first step that is not fresh.
    RunNextStep,
    /// Save the step's result into the profile (with a backup).
    AcceptStep,
    /// Drop the step's result (the profile untouched).
    RejectStep,
    /// Put back the values the last accepted step replaced.
    UndoStep,
    /// Stop the running step.
    CancelStep,
    /// Write the calibration report (`calibrate report`) into the session's folder.
    CalibrationReport,
    // ---- everywhere: the profile changed on disk
    /// Reload the profile file another program changed.
    ReloadProfile,
    // ---- replay (a recorded session played back)
    ReplayTogglePause,
    ReplaySlower,
    ReplayFaster,
    /// Move the playback position by this many seconds of session time.
    ReplaySeek(f64),
    /// Back to the recording's start.
    ReplayRestart,
}

impl Action {
    /// The pane a pane-specific action belongs to; `None` for the global
    /// ones and for those meant for the focused pane (selection, editing).
    pub fn owner(&self) -> Option<PaneId> {
        use Action::*;
        match self {
            TogglePause | ZoomIn | ZoomOut | ToggleAutoscale | ToggleAxis | BeginSetPoint
            | Step(_) | StepSizeUp | StepSizeDown | ToggleController | IdleAxis | HomeAxis
            | CursorStep(_) | CursorJump(_) | MarkA | MarkB | ClearMarks | ToggleStats => {
                Some(PaneId::Encoders)
            }
            RelearnBackground | CalibrateLatency | CalibrateDrag => Some(PaneId::Vision),
            StartSweep | CancelSweep | SaveFriction => Some(PaneId::Friction),
            ApplyGains | Undo | ToggleDiff | ToggleDesign | RevertDraft | SaveGains => {
                Some(PaneId::Gains)
            }
            Launch | Strike | ToggleCameras | ResetCorrections | ClearHistory => {
                Some(PaneId::Strike)
            }
            RunStep | RunNextStep | AcceptStep | RejectStep | UndoStep | CancelStep
            | CalibrationReport => Some(PaneId::Calibrate),
            _ => None,
        }
    }

    /// Would this drive the rig (so a replay, which has none, refuses it)?
    pub fn drives_rig(&self) -> bool {
        matches!(
            self,
            Action::EStop
                | Action::Arm
                | Action::Disarm
                | Action::Rearm
                | Action::BeginSetPoint
                | Action::Step(_)
                | Action::ToggleController
                | Action::IdleAxis
                | Action::HomeAxis
                | Action::StartSweep
                | Action::CalibrateLatency
                | Action::CalibrateDrag
                | Action::ApplyGains
                | Action::Launch
                | Action::Strike
                | Action::RunStep
                | Action::RunNextStep
        )
    }
}
