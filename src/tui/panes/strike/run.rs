//! The STRIKE action of pane 5: one key starts the library's strike
//! sequence in the rig worker (confirmed first while the face is not yet at
//! the strike's angle); the pane shows its state, plan and outcome, keeps
//! the history of strikes and the learned correction, and resets it; the
//! correction can be kept in a file between sessions (`open_corrections`).

use super::StrikeState;
use crate::export::session::StrikeStep;
use crate::profile::Profile;
use crate::strike::corrections_file;
use crate::strike::run::Feedback;
use crate::strike::sequence::StrikeRecord;
use crate::strike::Planner;
use crate::tui::effect::{Confirm, Effect, Level, Message};
use crate::tui::feeds::rig::Request;
use crate::tui::feeds::runlog::SessionRecord;
use crate::tui::feeds::strike::{StrikeCameras, StrikeOrder, StrikeUpdate, NO_CAMERA_HINT};
use std::path::PathBuf;

/// The strikes kept for the history and its plot.
pub const MAX_STRIKES: usize = 500;

/// The strike part of the pane's state.
#[derive(Debug, Clone, PartialEq)]
pub struct Strikes {
    /// The strike in progress (or the last one).
    pub live: Option<StrikeUpdate>,
    pub history: Vec<StrikeRecord>,
    pub feedback: Feedback,
    /// The face's angle now (the encoders' last sample).
    pub tilt_rad: Option<f64>,
    /// What this rig's strikes see with.
    pub cameras: StrikeCameras,
    /// The next strike uses both simulated cameras (`c` switches).
    pub two_cameras: bool,
    /// A finished strike waiting for its landing measured by hand (a rig
    /// that cannot see it); it joins the history once typed or skipped.
    pub pending_landing: Option<StrikeRecord>,
    /// Where the learned corrections are kept between sessions (none: not
    /// kept).
    pub corrections_file: Option<CorrectionsStore>,
}

/// The file the learned corrections are kept in, and how it went.
#[derive(Debug, Clone, PartialEq)]
pub struct CorrectionsStore {
    pub path: PathBuf,
    /// Why the file could not be read when the pane started: it is left
    /// as it is, never saved over.
    pub unreadable: Option<String>,
    /// Why the last save failed (the next change tries again).
    pub save_error: Option<String>,
}

impl Strikes {
    pub fn new(p: &Profile) -> Self {
        Self {
            live: None,
            history: Vec::new(),
            feedback: Feedback::for_profile(p),
            tilt_rad: None,
            // The console's default rig: the simulated one (the console
            // says otherwise for another rig).
            cameras: StrikeCameras::Simulated {
                second: p.camera2.is_some(),
            },
            two_cameras: false,
            pending_landing: None,
            corrections_file: None,
        }
    }

    /// Keep the learned corrections in `path` (the CLI's `strike` keeps
    /// its own there too): start from the ones it holds (none learned
    /// without a file yet), save them after each strike that changes them.
    /// A file that cannot be read is left as it is and never saved over:
    /// the corrections start from none. Returns what to say about it.
    pub fn open_corrections(&mut self, path: PathBuf, p: &Profile) -> Message {
        let said = |level, text| Message { text, level };
        let (unreadable, msg) = match corrections_file::load_feedback(&path, p) {
            Ok(fb) => {
                self.feedback = fb;
                let msg = match fb.strikes_learned {
                    0 if fb.forgotten_strikes > 0 => said(
                        Level::Warn,
                        format!(
                            "{}: {} strikes learnt on another rig (the profile has changed since) forgotten; the corrections start again",
                            path.display(),
                            fb.forgotten_strikes
                        ),
                    ),
                    0 => said(
                        Level::Info,
                        format!("learned strike corrections are kept in {}", path.display()),
                    ),
                    n => said(
                        Level::Info,
                        format!(
                            "learned strike corrections from {}: range {:+.1} cm ({n} strikes)",
                            path.display(),
                            fb.corrections.range_m * 100.0
                        ),
                    ),
                };
                (None, msg)
            }
            Err(e) => {
                self.feedback = Feedback::for_profile(p);
                let msg = said(
                    Level::Error,
                    format!("{e}: strike corrections start from none and are not saved over it"),
                );
                (Some(e.to_string()), msg)
            }
        };
        self.corrections_file = Some(CorrectionsStore {
            path,
            unreadable,
            save_error: None,
        });
        msg
    }

    /// The rig's profile was saved (or reloaded) and changed: the strikes
    /// learnt on it say nothing of the new one, so they are forgotten and
    /// the corrections start from the new profile's priors.
    /// Returns what to add to the message line (none when nothing was
    /// learnt), and what a failed save says.
    pub fn rig_changed(&mut self, p: &Profile) -> (Option<String>, Vec<Effect>) {
        let before = self.feedback;
        let learned = before.strikes_learned;
        self.feedback = Feedback::for_profile(p);
        let said = (learned > 0 || before.corrections != self.feedback.corrections).then(|| {
            format!("the profile changed: {learned} learned strikes forgotten, the strike corrections start again")
        });
        let mut out = Vec::new();
        if self.feedback != before {
            out.extend(self.save_corrections());
        }
        (said, out)
    }

    /// The corrections changed: into their file, if they are kept in one
    /// that was read. Says so only when it fails.
    fn save_corrections(&mut self) -> Option<Effect> {
        let store = self.corrections_file.as_mut()?;
        if store.unreadable.is_some() {
            return None;
        }
        match corrections_file::save_feedback(&store.path, &self.feedback) {
            Ok(()) => {
                store.save_error = None;
                None
            }
            Err(e) => {
                let text = format!("learned strike corrections not saved: {e}");
                store.save_error = Some(e.to_string());
                Some(Effect::say(Level::Error, text))
            }
        }
    }

    /// A finished strike: learned from, into the history (and the
    /// session's log).
    pub fn keep(&mut self, r: StrikeRecord) -> Vec<Effect> {
        let before = self.feedback;
        self.feedback.learn(&r);
        let mut out = vec![Effect::Worker(Request::Record(SessionRecord::Strike(
            Box::new(r.clone()),
        )))];
        if self.feedback != before {
            out.extend(self.save_corrections());
        }
        self.history.push(r);
        if self.history.len() > MAX_STRIKES {
            self.history.remove(0);
        }
        out
    }

    /// A strike runs (or its landing is still to be typed).
    pub fn running(&self) -> bool {
        self.live.as_ref().is_some_and(|u| !u.finished) || self.pending_landing.is_some()
    }

    /// Why this rig's strikes cannot use two cameras, if they cannot.
    pub fn two_cameras_refused(&self) -> Option<String> {
        match &self.cameras {
            StrikeCameras::Simulated { second: true } => None,
            StrikeCameras::Simulated { second: false } => {
                Some("two cameras: the profile has no [camera2] section".into())
            }
            StrikeCameras::Live(_) | StrikeCameras::Missing => Some(
                "two cameras are for the simulated rig (its world has the second camera); this rig has one live camera"
                    .into(),
            ),
        }
    }
}

impl StrikeState {
    /// `S`: strike at the pane's target. Confirmed first while the face is
    /// not at the angle the plan chooses (the rig will move it and fire).
    pub fn begin_strike(&mut self, p: &Profile) -> Vec<Effect> {
        if self.strikes.pending_landing.is_some() {
            return vec![Effect::say(
                Level::Warn,
                "the last strike's landing is still to be typed (Esc skips it)",
            )];
        }
        if self.strikes.running() {
            return vec![Effect::say(Level::Warn, "a strike is already running")];
        }
        if self.strikes.cameras == StrikeCameras::Missing {
            return vec![Effect::say(
                Level::Error,
                format!("this rig has no strike camera: {NO_CAMERA_HINT}"),
            )];
        }
        if self.current.as_ref().is_some_and(|c| !c.finished()) {
            return vec![Effect::say(Level::Warn, "a ball is still in flight")];
        }
        let aim = self.target_distance_m - self.strikes.feedback.corrections.range_m;
        let choice = match Planner::from_profile(p).and_then(|pl| pl.choose_tilt(aim)) {
            Ok(c) => c,
            Err(e) => return vec![Effect::say(Level::Error, e.to_string())],
        };
        let set = self
            .strikes
            .tilt_rad
            .is_some_and(|t| (t - choice.tilt_rad).abs() <= p.strike.tilt_ready_tolerance_rad);
        if !set {
            return vec![Effect::Confirm(Confirm::Strike)];
        }
        self.start_strike()
    }

    /// The confirmed (or already set) strike: to the rig worker.
    pub fn start_strike(&mut self) -> Vec<Effect> {
        vec![
            Effect::ResetTrack,
            Effect::say(
                Level::Info,
                format!(
                    "strike #{} at {:.2} m",
                    self.strikes.history.len() + 1,
                    self.target_distance_m
                ),
            ),
            Effect::Worker(Request::StartStrike(StrikeOrder {
                target_m: self.target_distance_m,
                corrections: self.strikes.feedback.corrections,
                two_cameras: self.strikes.two_cameras,
            })),
        ]
    }

    /// `c`: the next strikes with one camera or two (the simulated rig
    /// with a `[camera2]` only).
    pub fn toggle_cameras(&mut self) -> Vec<Effect> {
        if self.strikes.running() {
            return vec![Effect::say(
                Level::Warn,
                "a strike is running: its cameras stay",
            )];
        }
        if !self.strikes.two_cameras {
            if let Some(why) = self.strikes.two_cameras_refused() {
                return vec![Effect::say(Level::Warn, why)];
            }
        }
        self.strikes.two_cameras = !self.strikes.two_cameras;
        let text = if self.strikes.two_cameras {
            "strikes use two cameras: [camera] and [camera2] (its radial reading in the plan)"
        } else {
            "strikes use one camera: [camera]"
        };
        vec![Effect::say(Level::Info, text)]
    }

    /// `z`: forget the learned correction.
    pub fn reset_corrections(&mut self) -> Vec<Effect> {
        let before = self.strikes.feedback;
        self.strikes.feedback.reset();
        let mut out = vec![Effect::say(Level::Info, "learned strike corrections reset")];
        if self.strikes.feedback != before {
            out.extend(self.strikes.save_corrections());
        }
        out
    }

    /// What the pane shows of the strike now, for the session's log (its
    /// `strike-steps.jsonl`, which a replay shows again): from rig time
    /// `t_s` (none: the newest sample's); `joined` when the strike has
    /// just joined the history.
    pub(super) fn step_effect(&self, joined: bool, t_s: Option<f64>) -> Option<Effect> {
        let u = self.strikes.live.as_ref()?;
        let step = StrikeStep {
            t_s: t_s.unwrap_or(f64::NAN),
            state: u.state,
            finished: u.finished,
            two_cameras: u.two_cameras,
            choice: u.choice,
            plan: u.plan,
            record: u.record.clone(),
            awaiting_landing: self.strikes.pending_landing.is_some(),
            joined,
            feedback: self.strikes.feedback,
        };
        Some(Effect::Worker(Request::Record(SessionRecord::StrikeStep(
            Box::new(step),
        ))))
    }

    /// The rig worker reports the strike.
    pub fn on_strike(&mut self, u: StrikeUpdate) -> Vec<Effect> {
        let mut out = Vec::new();
        // The time the strike entered the state shown.
        let t_s = u.record.states.last().map(|(_, t)| *t);
        if u.finished && u.record.awaits_typed_landing() {
            // A rig that cannot see the landing: asked for before the
            // strike is learned from and joins the history.
            let r = u.record.clone();
            self.strikes.live = Some(u);
            let mut out = self.ask_landing(r);
            out.extend(self.step_effect(false, t_s));
            return out;
        }
        let joined = u.finished;
        if u.finished {
            let r = &u.record;
            let text = match &r.abort_reason {
                Some(a) => (
                    Level::Error,
                    format!(
                        "strike aborted in {}: {}",
                        r.aborted_in.map_or("?", |s| s.name()),
                        a.describe()
                    ),
                ),
                None if r.hit => (
                    Level::Ok,
                    format!(
                        "strike: landed {} m ({:+.1} cm, lateral {:+.1} cm)",
                        r.landing_m.map_or("?".into(), |l| format!("{l:.3}")),
                        r.error_m.unwrap_or(f64::NAN) * 100.0,
                        r.lateral_error_m.unwrap_or(f64::NAN) * 100.0
                    ),
                ),
                None => (Level::Warn, "strike: the paddle missed the ball".into()),
            };
            out.push(Effect::say(text.0, text.1));
            out.extend(self.strikes.keep(r.clone()));
        }
        self.strikes.live = Some(u);
        out.extend(self.step_effect(joined, t_s));
        out
    }
}
