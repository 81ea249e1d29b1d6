//! A session replay's playback in the console: the replay keys, and the
//! playback's state copied into `State`.

use super::App;
use crate::tui::action::Action;
use crate::tui::effect::Level;
use crate::tui::feeds::replay::ReplayControl;
use crate::tui::feeds::rig::Request;
use crate::tui::keymap::Keymap;

/// What the console says when a replay reaches the end of its recording.
const END_OF_REPLAY: &str = "end of the recording: Home or 0 plays it again, , goes back 5 s";

impl App {
    /// The rig is a session replay played through `control`: the replay
    /// keys are bound and everything that would drive the rig is refused.
    pub fn with_replay(mut self, control: ReplayControl) -> Self {
        let st = control.status();
        self.keymap = Keymap::replay();
        let notes = control.notes();
        let s = &mut self.state;
        s.status.log_path = None;
        if s.vision.error.is_none() {
            s.vision.error = Some("replay: the session's camera was not recorded".into());
        }
        match notes.first() {
            Some(n) => s.say(Level::Warn, n.clone()),
            None => s.say(
                Level::Info,
                format!(
                    "replaying {} ({:.1} s, read-only): P pauses, [ ] speed, , . seek",
                    st.source, st.duration_s
                ),
            ),
        }
        s.replay = Some(st);
        s.encoders.in_replay = true;
        self.replay = Some(control);
        self.dirty = true;
        self
    }

    /// Copy the playback's state into `State`; true when it changed.
    pub(super) fn refresh_replay(&mut self) -> bool {
        let Some(c) = &self.replay else { return false };
        let now = c.status();
        let was = self.state.replay.replace(now.clone());
        let strikes_changed = self.show_recorded_strikes();
        // Friction ID as it was: the sweep's points so far, and its phase.
        let sweep_changed = self.show_recorded_sweep();
        if now.finished && !was.as_ref().is_some_and(|w| w.finished) {
            self.state.say(Level::Info, END_OF_REPLAY);
        }
        strikes_changed || sweep_changed || was.as_ref() != Some(&now)
    }

    /// The Strike pane as it was at the replay's position: its history,
    /// the strike in progress or the last (its state, plan, outcome or
    /// abort), a landing awaited, the learned corrections; true when the
    /// pane changed.
    fn show_recorded_strikes(&mut self) -> bool {
        use crate::tui::feeds::strike::StrikeUpdate;
        let Some(c) = &self.replay else { return false };
        let (at, first_feedback) = c.strike_pane_now();
        let st = &mut self.state.strike.strikes;
        let before = (
            st.history.clone(),
            st.live.clone(),
            st.pending_landing.clone(),
            st.feedback,
        );
        st.history = at.history;
        match &at.live {
            Some(step) => {
                st.live = Some(StrikeUpdate::from(step));
                st.pending_landing = step.awaiting_landing.then(|| step.record.clone());
                st.feedback = step.feedback;
            }
            None => {
                st.live = None;
                st.pending_landing = None;
                if let Some(fb) = first_feedback {
                    st.feedback = fb;
                }
            }
        }
        before
            != (
                st.history.clone(),
                st.live.clone(),
                st.pending_landing.clone(),
                st.feedback,
            )
    }

    /// The replay's sweep at its position onto the Friction pane; true when
    /// the pane changed.
    fn show_recorded_sweep(&mut self) -> bool {
        use crate::tui::feeds::sweep::{SweepPhase, SweepStatus};
        let Some(c) = &self.replay else { return false };
        let fit = c
            .fit_now()
            .and_then(|v| crate::tui::feeds::sweep::FrictionFit::from_json(&v));
        let f = &mut self.state.friction;
        let fit_changed = f.fit != fit;
        f.fit = fit;
        let Some((sweep, ended, total)) = c.sweep_now() else {
            let changed = !f.points.is_empty() || f.status.is_some();
            f.points.clear();
            f.status = None;
            return changed || fit_changed;
        };
        let phase = match (ended, sweep.ended.as_str()) {
            (false, _) => SweepPhase::Running,
            (true, "cancelled") => SweepPhase::Cancelled,
            (true, "failed") => SweepPhase::Failed,
            (true, _) => SweepPhase::Done,
        };
        let n = sweep.points.len();
        let status = SweepStatus {
            phase,
            axis: sweep.axis.parse().ok(),
            progress: if total > 0 {
                n as f64 / total as f64
            } else {
                0.0
            },
            label: format!("recorded: {n} of {total} points"),
            breakaway_v: [None, None],
            fit: if ended && phase == SweepPhase::Done {
                f.fit.clone()
            } else {
                None
            },
            message: None,
        };
        let changed = f.points != sweep.points || f.status.as_ref() != Some(&status);
        if changed {
            f.points = sweep.points;
            f.status = Some(status);
        }
        changed || fit_changed
    }

    /// Playback keys.
    pub(super) fn apply_replay(&mut self, action: Action) {
        let Some(c) = self.replay.clone() else {
            return;
        };
        match action {
            Action::ReplayTogglePause => c.toggle_pause(),
            Action::ReplaySlower => c.slower(),
            Action::ReplayFaster => c.faster(),
            Action::ReplaySeek(dt) => c.seek_by(dt),
            Action::ReplayRestart => c.restart(),
            _ => return,
        }
        let st = c.status();
        let text = match action {
            Action::ReplayTogglePause if st.paused => {
                format!("replay paused at {:.1} s", st.position_s)
            }
            Action::ReplayTogglePause => "replay playing".to_string(),
            Action::ReplaySlower | Action::ReplayFaster => format!("replay speed ×{}", st.speed),
            _ if st.finished => END_OF_REPLAY.to_string(),
            _ => format!("replay at {:.1} s of {:.1} s", st.position_s, st.duration_s),
        };
        self.state.say(Level::Info, text);
        // After the message: reaching the end says so instead.
        self.refresh_replay();
        if matches!(action, Action::ReplaySeek(_) | Action::ReplayRestart) {
            // The worker answers with the history at the new position, after
            // whatever it streamed before the seek.
            self.request(Request::ReplayRebuild {
                span_s: self.state.encoders.series.retention_s(),
            });
        }
    }
}
