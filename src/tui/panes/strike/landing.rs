//! The landing prompt of pane 5: a strike on a rig that cannot see its
//! landings ends with the swing gone by and no landing; the pane asks for
//! the distance measured by hand. An accepted one scores the strike as the
//! CLI's `strike --landing-m` does (the library's
//! [`StrikeRecord::score_typed_landing`]) before the strike is learned from
//! and joins the history; a skipped one leaves it unscored (it teaches
//! nothing).

use super::{StrikeInputError, StrikeState};
use crate::rig::Command;
use crate::strike::sequence::StrikeRecord;
use crate::tui::effect::{Effect, InputTarget, Level, TextInput};

/// What the prompt's entry box says it is for, and its keys.
pub const LANDING_PROMPT: &str = "landing range[,lateral] (m): ";
pub const LANDING_KEYS: &str =
    "Enter accepts, Esc skips (the strike then teaches nothing); the range from the launch point along the target line, then optionally ',' and the offset across it (+ away from the pan axis)";

/// May `c` be typed into the landing prompt?
pub fn landing_char(c: char) -> bool {
    c.is_ascii_digit() || matches!(c, '.' | ',' | '-')
}

impl StrikeState {
    /// The finished strike `r` awaits its landing: keep it aside and ask.
    /// The rig is disarmed first (the operator walks out to measure; the
    /// CLI's strike disarms at its end too).
    pub(super) fn ask_landing(&mut self, r: StrikeRecord) -> Vec<Effect> {
        let n = self.strikes.history.len() + 1;
        self.strikes.pending_landing = Some(r);
        vec![
            Effect::Rig(Command::Disarm),
            Effect::say(
                Level::Warn,
                format!(
                    "strike #{n}: measure the landing (disarmed): its range from the launch point along the target line, m, and optionally ',' and its offset across that line"
                ),
            ),
            Effect::Input(TextInput::new(InputTarget::Landing, "")),
        ]
    }

    /// The landing typed for the strike waiting for one. Refused (the
    /// prompt stays) when out of range; accepted, it scores the strike,
    /// which is learned from and joins the history.
    pub fn commit_landing(
        &mut self,
        landing: crate::strike::sequence::TypedLanding,
    ) -> Result<Vec<Effect>, StrikeInputError> {
        let landing_m = landing.range_m;
        let Some(mut r) = self.strikes.pending_landing.clone() else {
            return Ok(vec![Effect::say(Level::Warn, "no strike awaits a landing")]);
        };
        r.score_typed_landing(landing)?;
        self.strikes.pending_landing = None;
        let n = self.strikes.history.len() + 1;
        let msg = format!(
            "strike #{n}: landed {landing_m:.3} m ({:+.1} cm), learned from",
            r.error_m.unwrap_or(f64::NAN) * 100.0
        );
        if let Some(u) = &mut self.strikes.live {
            u.record = r.clone();
        }
        let mut out = vec![Effect::say(Level::Ok, msg)];
        out.extend(self.strikes.keep(r));
        out.extend(self.step_effect(true, None));
        Ok(out)
    }

    /// Esc: no landing for the waiting strike; it joins the history
    /// unscored and teaches nothing.
    pub fn skip_landing(&mut self) -> Vec<Effect> {
        let Some(r) = self.strikes.pending_landing.take() else {
            return Vec::new();
        };
        let n = self.strikes.history.len() + 1;
        let mut out = vec![Effect::say(
            Level::Info,
            format!("strike #{n}: no landing typed; it teaches nothing"),
        )];
        out.extend(self.strikes.keep(r));
        out.extend(self.step_effect(true, None));
        out
    }
}
