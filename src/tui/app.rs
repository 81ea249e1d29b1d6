//! The console and the one place its state changes: `App::apply(Action)` for
//! what the operator asks and `App::ingest(Update)` for what the rig and the
//! workers report. `App` keeps the global arms (quit, e-stop, arm and disarm,
//! focus, help, questions) and hands the rest to the pane that owns it; text
//! entry (`input`), exports (`export`), replay playback (`replay`) and the
//! Calibrate pane's steps (`checklist`) have their own modules. Panes answer with
//! [`Effect`]s, which only `App` carries out. Rig commands leave through the rig worker's request
//! channel; nothing here blocks or does terminal I/O.

use super::action::{Action, PaneId};
use super::effect::{Confirm, Effect, Level};
use super::feeds::export::Exporter;
use super::feeds::replay::{ReplayControl, READ_ONLY};
use super::feeds::rig::{Request, Update};
use super::feeds::steps::CalibCancel;
use super::keymap::Keymap;
use super::panes::gains::Designer;
use super::state::State;

pub mod checklist;
pub mod export;
mod ingest;
mod input;
mod replay;
use crate::rig::Command;
use crossbeam_channel::Sender;
use crossterm::event::KeyEvent;
use std::path::PathBuf;

/// The console: its state plus the channels to the rig worker and jobs.
pub struct App {
    pub state: State,
    pub keymap: Keymap,
    requests: Sender<Request>,
    last_heartbeat: Option<std::time::Instant>,
    /// For job threads (exports) to report back on the update channel.
    jobs: Sender<Update>,
    designer: Designer,
    exporter: Exporter,
    export_dir: PathBuf,
    /// The playback, when the rig is a session replay.
    replay: Option<ReplayControl>,
    /// Something changed since the last redraw.
    pub dirty: bool,
    /// The e-stop's own path to the rig's loop (the rig worker is told too,
    /// to stop a sweep or strike, but the latch does not wait for it).
    estop: Option<crate::rig::EStopSwitch>,
    /// Runs the Calibrate pane's steps (none: no step runs here).
    steps: Option<crate::tui::feeds::steps::StepRunner>,
    /// Stops the checklist step running now (the e-stop presses it).
    step_cancel: Option<CalibCancel>,
    /// The profile file and its text as the console last read or wrote it.
    watched: Option<(PathBuf, String)>,
    last_watch: Option<std::time::Instant>,
    /// The digest of the profile file's values when last seen (the strike
    /// corrections are forgotten when it changes).
    rig_file_digest: Option<u64>,
}

impl App {
    pub fn new(
        state: State,
        requests: Sender<Request>,
        jobs: Sender<Update>,
        designer: Designer,
        exporter: Exporter,
        export_dir: PathBuf,
    ) -> Self {
        let mut app = Self {
            state,
            keymap: Keymap::default(),
            requests,
            last_heartbeat: None,
            jobs,
            designer,
            exporter,
            export_dir,
            replay: None,
            dirty: true,
            estop: None,
            steps: None,
            step_cancel: None,
            watched: None,
            last_watch: None,
            rig_file_digest: None,
        };
        let s = &mut app.state;
        s.gains.redesign(&s.profile, &app.designer);
        app.refresh_checklist();
        app.rebaseline_profile();
        app
    }

    /// The Calibrate pane's steps run with `runner`.
    pub fn with_steps(mut self, runner: Option<crate::tui::feeds::steps::StepRunner>) -> Self {
        self.set_steps(runner);
        self
    }

    /// As `with_steps`, in place.
    pub fn set_steps(&mut self, runner: Option<crate::tui::feeds::steps::StepRunner>) {
        self.steps = runner;
        self.refresh_places();
        self.check_view();
    }

    /// The e-stop key (and a signal) press `switch` at once, before the
    /// request to the rig worker is queued.
    pub fn with_estop(mut self, switch: Option<crate::rig::EStopSwitch>) -> Self {
        self.estop = switch;
        self
    }

    fn request(&mut self, r: Request) {
        if self.requests.send(r).is_err() {
            self.state.say(
                Level::Error,
                "the rig worker has stopped; restart the console",
            );
        }
    }

    fn command(&mut self, c: Command) {
        if c == Command::EStop {
            if let Some(switch) = &self.estop {
                switch.press();
            }
            self.cancel_step();
        }
        self.request(Request::Rig(c));
    }

    /// Carry out what a pane asked for.
    fn run(&mut self, effects: Vec<Effect>) {
        for e in effects {
            match e {
                Effect::Rig(c) => self.command(c),
                Effect::Worker(r) => self.request(r),
                Effect::Confirm(c) => self.state.confirm = Some(c),
                Effect::Input(i) => self.state.input = Some(i),
                Effect::Say(level, text) => self.state.say(level, text),
                Effect::ResetTrack => self.state.vision.reset_track(),
                Effect::OpenStep(step) => self.open_step(step),
                Effect::RunStep(step) => self.start_step(step),
                Effect::AcceptStep => self.accept_step(),
                Effect::UndoStep => self.undo_step(),
                Effect::CancelStep => self.cancel_step(),
                Effect::CalibrationReport => self.write_report(),
            }
        }
    }

    /// The console's heartbeat to the rig, from the UI loop itself: a hung
    /// UI stops it, and the rig's watchdog trips (the rig worker's own
    /// waiting on telemetry does not count). Sent at most every 100 ms.
    pub fn heartbeat(&mut self, now: std::time::Instant) {
        let due = self
            .last_heartbeat
            .is_none_or(|t| now.duration_since(t) >= std::time::Duration::from_millis(100));
        if due {
            self.last_heartbeat = Some(now);
            let _ = self.requests.send(Request::Rig(Command::Heartbeat));
        }
    }

    /// A signal asked the console to stop (SIGTERM, a dropped SSH link's
    /// SIGHUP, or a `kill -INT`; Ctrl-C in the console is a key): e-stop
    /// the rig (zero torque, latched), disarm, and say so; the event loop
    /// quits once the rig's last telemetry has come in.
    pub fn on_signal(&mut self, signal: i32) {
        self.command(Command::EStop);
        self.command(Command::Disarm);
        self.state.say(
            Level::Error,
            format!("{}: e-stop, then quitting", crate::signals::name(signal)),
        );
        self.dirty = true;
    }

    /// A key from the terminal: mapped through the keymap, then applied.
    pub fn handle_key(&mut self, key: &KeyEvent) {
        if let Some(a) = self.keymap.resolve(self.state.mode(), key) {
            self.apply(a);
        }
    }

    /// Apply one action: the global ones here, the rest by their pane.
    pub fn apply(&mut self, action: Action) {
        self.dirty = true;
        if self.replay.is_some() && action.drives_rig() {
            let what = super::feeds::replay::refusal(&action);
            self.state.say(Level::Warn, format!("{READ_ONLY}: {what}"));
            return;
        }
        let s = &mut self.state;
        match action {
            Action::Quit => {
                // A replay's "armed" is the recording's: nothing to disarm.
                if s.status.armed && s.replay.is_none() {
                    s.confirm = Some(Confirm::Quit);
                } else {
                    self.command(Command::Disarm);
                    self.state.quit = true;
                }
            }
            Action::Confirm(yes) => {
                let Some(c) = s.confirm.take() else { return };
                if !yes {
                    return s.say(Level::Info, "cancelled");
                }
                let path = s.profile_path.clone();
                let effects = match c {
                    Confirm::Quit => {
                        s.quit = true;
                        vec![Effect::Rig(Command::Disarm)]
                    }
                    Confirm::SaveGains => s.gains.save(path.as_deref()),
                    Confirm::SaveFriction => s.friction.save(path.as_deref(), &mut s.profile),
                    Confirm::Strike => s.strike.start_strike(),
                    Confirm::RunStep(step) => vec![Effect::RunStep(step)],
                };
                let saves = matches!(c, Confirm::SaveGains | Confirm::SaveFriction);
                self.run(effects);
                if saves {
                    // The console's own save is not a change on disk to offer.
                    self.rebaseline_profile();
                    self.refresh_checklist();
                }
            }
            Action::FocusPane(p) => {
                s.pane = p;
                s.help = false;
                if p == PaneId::Calibrate {
                    // The camera's view may have changed since it was last
                    // compared with the saved background.
                    self.check_view();
                }
            }
            Action::NextPane => s.pane = s.pane.next(),
            Action::PrevPane => s.pane = s.pane.prev(),
            Action::ToggleHelp => {
                s.help = !s.help;
                s.help_scroll = 0;
            }
            Action::HelpScroll(n) => {
                s.help_scroll = (s.help_scroll as i64 + n as i64).max(0) as usize;
            }
            Action::EStop => {
                // The latch lives in the servo loop; the console only asks.
                s.say(
                    Level::Error,
                    "E-STOP requested: R clears the latch, then A arms",
                );
                self.command(Command::EStop);
            }
            Action::Arm => match s.status.latched {
                Some(t) => s.say(
                    Level::Warn,
                    format!(
                        "latched ({}): press R to clear it first",
                        t.reason.describe()
                    ),
                ),
                None => {
                    s.say(Level::Info, "arming");
                    self.command(Command::Arm);
                }
            },
            Action::Disarm => {
                s.say(Level::Info, "disarming");
                self.command(Command::Disarm);
            }
            Action::Rearm => {
                s.say(
                    Level::Info,
                    "clearing the latch (the rig stays disarmed: A arms)",
                );
                self.command(Command::Rearm);
            }
            Action::Export => self.export(),
            Action::ReloadProfile => self.reload_profile(),
            Action::InputChar(_)
            | Action::InputBackspace
            | Action::InputCancel
            | Action::InputCommit => self.edit_input(action),
            Action::ReplayTogglePause
            | Action::ReplaySlower
            | Action::ReplayFaster
            | Action::ReplaySeek(_)
            | Action::ReplayRestart => self.apply_replay(action),
            _ => {
                let effects = self.route(&action);
                if action.owner().unwrap_or(self.state.pane) == PaneId::Encoders {
                    self.watch_steps(&effects);
                }
                self.run(effects);
            }
        }
    }

    /// Set points the Encoders pane sends are watched as steps, each with
    /// the controller and the live gains that make it.
    fn watch_steps(&mut self, effects: &[Effect]) {
        let s = &mut self.state;
        for e in effects {
            if let Effect::Rig(Command::SetPoint { axis, position_rad }) = e {
                let kind = s.encoders.controller[axis.index()];
                let gains = crate::tui::panes::encoders::step_watch::gains_label(
                    *axis,
                    kind,
                    &s.gains.applied,
                    &s.profile,
                );
                s.encoders.steps.begin(*axis, kind, *position_rad, gains);
            }
        }
    }

    /// A pane's action, to the pane that owns it (selection and editing go
    /// to the focused pane).
    fn route(&mut self, action: &Action) -> Vec<Effect> {
        let s = &mut self.state;
        let armed = s.status.armed;
        let (p, d) = (&s.profile, &self.designer);
        match action.owner().unwrap_or(s.pane) {
            PaneId::Encoders => s.encoders.update(action, armed),
            PaneId::Vision => s.vision.update(action),
            PaneId::Friction => s.friction.update(action, p, armed),
            PaneId::Gains => s.gains.update(action, p, d),
            PaneId::Strike => s.strike.update(action, p, armed),
            PaneId::Calibrate => s.calibrate.update(action),
        }
    }
}
