//! Text entry in the console: a typed value is parsed, then handed to the
//! pane whose field it is; a rejection stays in the entry box and the
//! status line.

use super::App;
use crate::tui::action::{Action, PaneId};
use crate::tui::effect::{InputTarget, Level};

/// The longest text an entry box takes.
const MAX_INPUT_CHARS: usize = 24;

impl App {
    /// A key while an entry box is open: type, erase, cancel or commit.
    pub(super) fn edit_input(&mut self, action: Action) {
        let s = &mut self.state;
        match action {
            Action::InputChar(c) => {
                if let Some(i) = &mut s.input {
                    if i.buffer.len() < MAX_INPUT_CHARS {
                        i.buffer.push(c);
                    }
                    i.error = None;
                }
            }
            Action::InputBackspace => {
                if let Some(i) = &mut s.input {
                    i.buffer.pop();
                    i.error = None;
                }
            }
            Action::InputCancel => s.input = None,
            Action::InputCommit => self.commit_input(),
            _ => {}
        }
    }

    fn commit_input(&mut self) {
        let Some(input) = self.state.input.clone() else {
            return;
        };
        let text = input.buffer.trim();
        let s = &mut self.state;
        let result = match text.parse::<f64>() {
            Ok(v) if !v.is_finite() => Err(format!("{v} is not a finite number")),
            Err(_) => Err(format!("'{text}' is not a number")),
            Ok(v) => match input.target {
                InputTarget::SetPoint(axis) => {
                    s.encoders
                        .commit_set_point(axis, v, &s.profile, s.status.armed)
                }
                InputTarget::Field(PaneId::Friction, i) => s.friction.commit(i, v),
                InputTarget::Field(PaneId::Gains, i) => {
                    s.gains.commit(i, v, &s.profile, &self.designer)
                }
                InputTarget::Field(PaneId::Strike, i) => s.strike.commit(i, v, &s.profile),
                InputTarget::Field(_, _) => Ok(Vec::new()),
            },
        };
        match result {
            Ok(effects) => {
                s.input = None;
                self.run(effects);
            }
            Err(why) => {
                if let Some(i) = &mut s.input {
                    i.error = Some(why.clone());
                }
                if let InputTarget::Field(PaneId::Gains, i) = input.target {
                    s.gains.note_rejected(i, &why);
                }
                s.say(Level::Error, format!("rejected: {why}"));
            }
        }
    }
}
