//! Text entry in the console: a typed value is parsed, then handed to the
//! pane whose field it is; a rejection stays in the entry box and the
//! status line.

use super::App;
use crate::tui::action::{Action, PaneId};
use crate::tui::effect::{InputTarget, Level};
use crate::tui::panes::encoders::SetPointError;
use crate::tui::panes::friction::FrictionInputError;
use crate::tui::panes::gains::GainInputError;
use crate::tui::panes::strike::landing::landing_char;
use crate::tui::panes::strike::StrikeInputError;

/// Why a typed value is refused: it is not a number, or the pane whose
/// field it is refuses it (each pane's error names the field and bound).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum InputError {
    #[error("'{text}' is not a number")]
    NotANumber { text: String },
    #[error("{value} is not a finite number")]
    NotFinite { value: f64 },
    #[error(transparent)]
    SetPoint(#[from] SetPointError),
    #[error(transparent)]
    Friction(#[from] FrictionInputError),
    #[error(transparent)]
    Gains(#[from] GainInputError),
    #[error(transparent)]
    Strike(#[from] StrikeInputError),
}

/// The longest text an entry box takes.
const MAX_INPUT_CHARS: usize = 24;

impl App {
    /// A key while an entry box is open: type, erase, cancel or commit.
    pub(super) fn edit_input(&mut self, action: Action) {
        let s = &mut self.state;
        match action {
            Action::InputChar(c) => {
                if let Some(i) = &mut s.input {
                    if i.target == InputTarget::Landing && !landing_char(c) {
                        i.error = Some(format!("'{c}': the landing takes the range in metres, then optionally ',' and the lateral offset"));
                    } else {
                        if i.buffer.len() < MAX_INPUT_CHARS {
                            i.buffer.push(c);
                        }
                        i.error = None;
                    }
                }
            }
            Action::InputBackspace => {
                if let Some(i) = &mut s.input {
                    i.buffer.pop();
                    i.error = None;
                }
            }
            Action::InputCancel => {
                // Esc on the landing prompt skips the strike's landing.
                let landing = s.input.take().map(|i| i.target) == Some(InputTarget::Landing);
                let effects = if landing {
                    s.strike.skip_landing()
                } else {
                    Vec::new()
                };
                self.run(effects);
            }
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
        let result: Result<_, InputError> = if input.target == InputTarget::Landing {
            parse_landing(text).and_then(|l| s.strike.commit_landing(l).map_err(Into::into))
        } else {
            match text.parse::<f64>() {
                Ok(v) if !v.is_finite() => Err(InputError::NotFinite { value: v }),
                Err(_) => Err(InputError::NotANumber { text: text.into() }),
                Ok(v) => match input.target {
                    InputTarget::SetPoint(axis) => s
                        .encoders
                        .commit_set_point(axis, v, &s.profile, s.status.armed)
                        .map_err(Into::into),
                    InputTarget::Field(PaneId::Friction, i) => {
                        s.friction.commit(i, v).map_err(Into::into)
                    }
                    InputTarget::Field(PaneId::Gains, i) => s
                        .gains
                        .commit(i, v, &s.profile, &self.designer)
                        .map_err(Into::into),
                    InputTarget::Field(PaneId::Strike, i) => {
                        s.strike.commit(i, v, &s.profile).map_err(Into::into)
                    }
                    InputTarget::Field(_, _) => Ok(Vec::new()),
                    InputTarget::Landing => Ok(Vec::new()),
                },
            }
        };
        match result {
            Ok(effects) => {
                s.input = None;
                if matches!(input.target, InputTarget::SetPoint(_)) {
                    self.watch_steps(&effects);
                }
                self.run(effects);
            }
            Err(why) => {
                if let Some(i) = &mut s.input {
                    i.error = Some(why.to_string());
                }
                if let InputTarget::Field(PaneId::Gains, i) = input.target {
                    s.gains.note_rejected(i, &why);
                }
                s.say(Level::Error, format!("rejected: {why}"));
            }
        }
    }
}

/// The landing prompt's text: the range, and optionally `,` and the
/// lateral offset (`1.87` or `1.87,-0.12`), m.
fn parse_landing(text: &str) -> Result<crate::strike::sequence::TypedLanding, InputError> {
    let num = |t: &str| -> Result<f64, InputError> {
        match t.trim().parse::<f64>() {
            Ok(v) if !v.is_finite() => Err(InputError::NotFinite { value: v }),
            Ok(v) => Ok(v),
            Err(_) => Err(InputError::NotANumber { text: t.into() }),
        }
    };
    let (range, lateral) = match text.split_once(',') {
        Some((r, l)) => (num(r)?, Some(num(l)?)),
        None => (num(text)?, None),
    };
    Ok(crate::strike::sequence::TypedLanding {
        range_m: range,
        lateral_m: lateral,
    })
}
