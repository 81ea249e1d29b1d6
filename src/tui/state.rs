//! The whole console state: the global part (focus, help, the question or
//! text entry open, the status bar, the profile) and each pane's own state.
//! `ui::draw` renders from `&State`; only `App` changes it.

use super::action::PaneId;
use super::effect::{Confirm, Level, Message, TextInput};
use super::feeds::replay::ReplayStatus;
use super::keymap::Mode;
use super::panes::calibrate::CalibrateState;
use super::panes::encoders::EncodersState;
use super::panes::friction::FrictionState;
use super::panes::gains::GainsState;
use super::panes::strike::StrikeState;
use super::panes::vision::VisionState;
use super::panes::ViewCtx;
use crate::profile::{LoadedProfile, Profile};
use crate::rig::{Health, Sample, Trip};
use std::path::PathBuf;

pub use super::feeds::runlog::RunRef;

/// Everything the status bar shows.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct StatusInfo {
    pub rig_name: String,
    pub health: Health,
    pub armed: bool,
    /// A latched e-stop or trip (cleared when the loop reports it clear).
    pub latched: Option<Trip>,
    /// The rig worker said the rig is gone.
    pub rig_gone: Option<String>,
    pub profile_label: String,
    pub log_path: Option<PathBuf>,
    /// The console session's run log, when there is one (plots' captions).
    pub run: Option<RunRef>,
    /// Rig time of the newest sample.
    pub rig_t_s: f64,
    /// What each axis is doing, from the newest sample.
    pub modes: [crate::rig::AxisMode; 2],
}

impl StatusInfo {
    /// The newest sample's clock, modes and armed state; true when what the
    /// status bar shows changed (the rig clock in whole seconds).
    pub fn on_sample(&mut self, last: &Sample) -> bool {
        let mut visible = last.t_s.floor() != self.rig_t_s.floor();
        self.rig_t_s = last.t_s;
        visible |= self.modes != last.mode;
        self.modes = last.mode;
        visible |= self.armed != last.armed;
        self.armed = last.armed;
        visible
    }
}

/// The whole console state; panes render from `&State`.
#[derive(Debug, Clone)]
pub struct State {
    pub pane: PaneId,
    pub help: bool,
    /// The help overlay's first line shown (it scrolls on short terminals).
    pub help_scroll: usize,
    pub confirm: Option<Confirm>,
    pub input: Option<TextInput>,
    pub message: Option<Message>,
    pub status: StatusInfo,
    pub profile: Profile,
    pub profile_path: Option<PathBuf>,
    pub encoders: EncodersState,
    pub vision: VisionState,
    pub friction: FrictionState,
    pub gains: GainsState,
    pub strike: StrikeState,
    pub calibrate: CalibrateState,
    /// The profile file changed on disk since the console read it (another
    /// terminal's save): that file, until `Ctrl-r` reloads it.
    pub profile_changed: Option<PathBuf>,
    pub quit: bool,
    /// Exports started and not yet finished.
    pub exports_pending: usize,
    /// Set when the console plays a recorded session back.
    pub replay: Option<ReplayStatus>,
}

impl State {
    pub fn new(loaded: &LoadedProfile, rig_name: &str) -> Self {
        let p = loaded.profile.clone();
        Self {
            pane: PaneId::Encoders,
            help: false,
            help_scroll: 0,
            confirm: None,
            input: None,
            message: None,
            status: StatusInfo {
                rig_name: rig_name.to_string(),
                profile_label: format!("{} ({})", p.meta.name, loaded.source),
                ..Default::default()
            },
            profile_path: loaded.path.clone(),
            encoders: EncodersState {
                controller: [p.control.pan_controller, p.control.tilt_controller],
                ..EncodersState::default()
            },
            vision: VisionState::default(),
            friction: FrictionState::new(&p),
            gains: GainsState::new(&p),
            strike: StrikeState::new(&p),
            calibrate: CalibrateState::default(),
            profile_changed: None,
            profile: p,
            quit: false,
            exports_pending: 0,
            replay: None,
        }
    }

    /// What the keyboard is talking to.
    pub fn mode(&self) -> Mode {
        if self.confirm.is_some() {
            Mode::Confirm
        } else if self.input.is_some() {
            Mode::Input
        } else if self.help {
            Mode::Help
        } else {
            Mode::Normal(self.pane)
        }
    }

    pub fn estop_latched(&self) -> bool {
        self.status.latched.is_some()
    }

    /// Put a message on the status line.
    pub fn say(&mut self, level: Level, text: impl Into<String>) {
        self.message = Some(Message {
            text: text.into(),
            level,
        });
    }

    /// The Strike pane keeps its learned corrections in `path` (the CLI's
    /// `strike --corrections` file): loaded now, saved after each strike
    /// that changes them; what came of it on the message line.
    pub fn keep_strike_corrections_in(&mut self, path: PathBuf) {
        let said = self.strike.strikes.open_corrections(path, &self.profile);
        self.message = Some(said);
    }

    /// What the panes' views read beyond their own state.
    pub fn view_ctx(&self) -> ViewCtx<'_> {
        ViewCtx {
            input: self.input.as_ref(),
            profile: &self.profile,
            armed: self.status.armed,
            modes: self.status.modes,
            zone_height_m: self.strike.zone_height_m,
            controllers: self.encoders.controller,
        }
    }
}
