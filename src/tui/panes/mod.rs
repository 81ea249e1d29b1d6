//! The six panes, one folder each: the pane's state, its update (actions in,
//! [`Effect`](super::effect::Effect)s out) and its view. A pane knows nothing
//! of the `App` or of the other panes' state: what it needs from outside
//! comes in as arguments, what it wants done goes out as effects. Views adapt
//! to the space they get (side by side when wide, stacked or trimmed when
//! narrow) and never panic at any size.

use super::action::PaneId;
use super::effect::{InputTarget, TextInput};
use crate::profile::Profile;
use crate::rig::AxisMode;

pub mod calibrate;
pub mod encoders;
pub mod friction;
pub mod gains;
pub mod strike;
pub mod vision;

/// What a pane's view may read beyond its own state.
#[derive(Debug, Clone, Copy)]
pub struct ViewCtx<'a> {
    /// The text entry open now, if any.
    pub input: Option<&'a TextInput>,
    pub profile: &'a Profile,
    pub armed: bool,
    /// What each axis is doing, from the newest sample.
    pub modes: [AxisMode; 2],
    /// The strike zone's height the operator set (the Strike pane's).
    pub zone_height_m: f64,
    /// The controller each axis runs (as the Encoders pane last set it).
    pub controllers: [crate::rig::ControllerKind; 2],
}

/// Step a selection `sel` of `n` rows down or up, wrapping.
pub fn step_selection(sel: &mut usize, n: usize, down: bool) {
    *sel = if down {
        (*sel + 1) % n
    } else {
        (*sel + n - 1) % n
    };
}

impl<'a> ViewCtx<'a> {
    /// The text entry when it is for field `index` of `pane`.
    pub fn editing(&self, pane: PaneId, index: usize) -> Option<&'a TextInput> {
        self.input
            .filter(|i| i.target == InputTarget::Field(pane, index))
    }
}

/// Helpers for the panes' own tests: the embedded profile and a view drawn
/// into a ratatui `TestBackend`, read back as text.
#[cfg(test)]
pub(crate) mod testkit {
    use super::ViewCtx;
    use crate::profile::Profile;
    use crate::tui::theme::Theme;
    use ratatui::backend::TestBackend;
    use ratatui::layout::Rect;
    use ratatui::{Frame, Terminal};

    pub fn profile() -> Profile {
        crate::profile::parse_with_overrides(crate::profile::EMBEDDED_DEFAULT, "embedded", &[])
            .unwrap()
            .profile
    }

    pub fn ctx(p: &Profile) -> ViewCtx<'_> {
        ViewCtx {
            input: None,
            profile: p,
            armed: false,
            modes: Default::default(),
            zone_height_m: p.strike.zone_height_m,
            controllers: [p.control.pan_controller, p.control.tilt_controller],
        }
    }

    /// Draw with `render` at `w`×`h` and return the screen's text, row by row.
    pub fn draw(w: u16, h: u16, render: impl FnOnce(&mut Frame, Rect, &Theme)) -> String {
        let theme = Theme::builtin("dark").unwrap();
        let mut term = Terminal::new(TestBackend::new(w, h)).unwrap();
        term.draw(|f| render(f, f.area(), &theme)).unwrap();
        let buf = term.backend().buffer().clone();
        (0..h)
            .map(|y| {
                (0..w)
                    .map(|x| buf[(x, y)].symbol().to_string())
                    .collect::<String>()
            })
            .collect::<Vec<_>>()
            .join("\n")
    }
}
