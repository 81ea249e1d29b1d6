//! Keys to actions. The keymap is a table per pane plus a global one; the
//! same tables produce the `?` help, so a key's help text lives beside its
//! binding. The e-stop keys win in every mode, including text entry and
//! confirmation questions.

use super::action::{Action, PaneId};
use crossterm::event::{KeyCode, KeyEvent, KeyEventKind, KeyModifiers};

/// One key with its modifiers (Shift is folded into the character).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Key {
    pub code: KeyCode,
    pub ctrl: bool,
}

impl Key {
    pub const fn ch(c: char) -> Self {
        Self {
            code: KeyCode::Char(c),
            ctrl: false,
        }
    }
    pub const fn code(code: KeyCode) -> Self {
        Self { code, ctrl: false }
    }
    pub const fn ctrl(c: char) -> Self {
        Self {
            code: KeyCode::Char(c),
            ctrl: true,
        }
    }

    /// From a terminal key event (release and repeat events of terminals with
    /// the kitty protocol are ignored by the caller).
    pub fn from_event(ev: &KeyEvent) -> Self {
        let ctrl = ev.modifiers.contains(KeyModifiers::CONTROL);
        let code = match ev.code {
            KeyCode::Char(c) if ctrl => KeyCode::Char(c.to_ascii_lowercase()),
            other => other,
        };
        Self { code, ctrl }
    }

    /// How the key is written in help and hints.
    pub fn label(&self) -> String {
        let base = match self.code {
            KeyCode::Char(' ') => "space".to_string(),
            KeyCode::Char(c) => c.to_string(),
            KeyCode::Enter => "Enter".into(),
            KeyCode::Esc => "Esc".into(),
            KeyCode::Tab => "Tab".into(),
            KeyCode::BackTab => "Shift-Tab".into(),
            KeyCode::Backspace => "Backspace".into(),
            KeyCode::Up => "↑".into(),
            KeyCode::Down => "↓".into(),
            KeyCode::Left => "←".into(),
            KeyCode::Right => "→".into(),
            KeyCode::Home => "Home".into(),
            KeyCode::F(n) => format!("F{n}"),
            other => format!("{other:?}"),
        };
        if self.ctrl {
            format!("Ctrl-{base}")
        } else {
            base
        }
    }
}

/// Keys bound to one action, with its help text.
#[derive(Debug, Clone, PartialEq)]
pub struct Binding {
    pub keys: Vec<Key>,
    pub action: Action,
    pub help: &'static str,
}

fn bind(keys: &[Key], action: Action, help: &'static str) -> Binding {
    Binding {
        keys: keys.to_vec(),
        action,
        help,
    }
}

/// What the keyboard is talking to right now.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    Normal(PaneId),
    /// Typing a value into a field.
    Input,
    /// A yes/no question is open.
    Confirm,
    /// The help overlay is open.
    Help,
}

/// The e-stop keys: the same on every pane and in every mode.
pub const ESTOP_KEYS: [Key; 2] = [Key::ch(' '), Key::ch('!')];

#[derive(Debug, Clone)]
pub struct Keymap {
    pub global: Vec<Binding>,
    pub panes: Vec<(PaneId, Vec<Binding>)>,
}

impl Default for Keymap {
    fn default() -> Self {
        use Action as A;
        let form = || {
            vec![
                bind(
                    &[Key::code(KeyCode::Up), Key::ch('k')],
                    A::SelectPrev,
                    "select the previous field",
                ),
                bind(
                    &[Key::code(KeyCode::Down), Key::ch('j')],
                    A::SelectNext,
                    "select the next field",
                ),
                bind(
                    &[Key::code(KeyCode::Enter)],
                    A::Edit,
                    "edit (or toggle) the selected field",
                ),
            ]
        };
        let mut global = vec![bind(
            &ESTOP_KEYS,
            A::EStop,
            "E-STOP: latch zero torque (until R)",
        )];
        for (i, p) in PaneId::ALL.iter().enumerate() {
            let c = char::from(b'1' + i as u8);
            global.push(Binding {
                keys: vec![Key::ch(c)],
                action: A::FocusPane(*p),
                help: match p {
                    PaneId::Encoders => "pane 1: encoders",
                    PaneId::Vision => "pane 2: vision",
                    PaneId::Friction => "pane 3: friction ID",
                    PaneId::Gains => "pane 4: gains",
                    PaneId::Strike => "pane 5: strike (launch test)",
                    PaneId::Calibrate => "pane 6: calibrate (the checklist)",
                },
            });
        }
        global.extend([
            bind(&[Key::code(KeyCode::Tab)], A::NextPane, "next pane"),
            bind(&[Key::code(KeyCode::BackTab)], A::PrevPane, "previous pane"),
            bind(&[Key::ch('A')], A::Arm, "arm the rig"),
            bind(&[Key::ch('D')], A::Disarm, "disarm the rig"),
            bind(
                &[Key::ch('R')],
                A::Rearm,
                "re-arm: clear a latched e-stop or trip",
            ),
            bind(&[Key::ch('e')], A::Export, "export this pane's plot (PNG)"),
            bind(
                &[Key::ctrl('r')],
                A::ReloadProfile,
                "reload the profile (when it changed on disk)",
            ),
            bind(&[Key::ch('?')], A::ToggleHelp, "this help"),
            bind(
                &[Key::ch('q'), Key::ctrl('c')],
                A::Quit,
                "quit (asks first while armed)",
            ),
        ]);
        let encoders = vec![
            bind(&[Key::ch('p')], A::TogglePause, "pause / resume the charts"),
            bind(
                &[Key::ch('+'), Key::ch('=')],
                A::ZoomIn,
                "shorter time window",
            ),
            bind(&[Key::ch('-')], A::ZoomOut, "longer time window"),
            bind(&[Key::ch('z')], A::ToggleAutoscale, "autoscale on / off"),
            bind(&[Key::ch('x')], A::ToggleAxis, "show the other axis"),
            bind(&[Key::ch('s')], A::BeginSetPoint, "type a set point (rad)"),
            bind(&[Key::ch('t')], A::Step(1.0), "step up by the step size"),
            bind(&[Key::ch('T')], A::Step(-1.0), "step down by the step size"),
            bind(&[Key::ch('>')], A::StepSizeUp, "larger step size"),
            bind(&[Key::ch('<')], A::StepSizeDown, "smaller step size"),
            bind(
                &[Key::ch('c')],
                A::ToggleController,
                "controller: pan model / PID / LQG, tilt model / PID",
            ),
            bind(&[Key::ch('i')], A::IdleAxis, "idle the axis (zero torque)"),
            bind(
                &[Key::ch('h')],
                A::HomeAxis,
                "home the axis: hold it at 0 rad, within one turn (after a sweep)",
            ),
            bind(
                &[Key::code(KeyCode::Left)],
                A::CursorStep(-1),
                "paused or replay: time cursor back one sample",
            ),
            bind(
                &[Key::code(KeyCode::Right)],
                A::CursorStep(1),
                "paused or replay: time cursor on one sample",
            ),
            bind(
                &[Key {
                    code: KeyCode::Left,
                    ctrl: true,
                }],
                A::CursorJump(-0.1),
                "time cursor back a tenth of the window",
            ),
            bind(
                &[Key {
                    code: KeyCode::Right,
                    ctrl: true,
                }],
                A::CursorJump(0.1),
                "time cursor on a tenth of the window",
            ),
            bind(&[Key::ch('a')], A::MarkA, "mark A at the cursor"),
            bind(&[Key::ch('b')], A::MarkB, "mark B at the cursor"),
            bind(&[Key::ch('m')], A::ClearMarks, "drop the cursor and marks"),
            bind(
                &[Key::ch('w')],
                A::ToggleStats,
                "window statistics (A–B, else the window)",
            ),
        ];
        let vision = vec![
            bind(
                &[Key::ch('l')],
                A::Launch,
                "launch a ball (rig must be armed)",
            ),
            bind(
                &[Key::ch('b')],
                A::RelearnBackground,
                "re-learn the background (keep the ball out of view)",
            ),
            bind(
                &[Key::ch('L')],
                A::CalibrateLatency,
                "the checklist's camera latency step, on pane 6 (asks first)",
            ),
            bind(
                &[Key::ch('C')],
                A::CalibrateDrag,
                "the checklist's drag step, on pane 6 (asks first)",
            ),
        ];
        let mut friction = form();
        friction.extend([
            bind(&[Key::ch('r')], A::StartSweep, "run the sweep"),
            bind(
                &[Key::ch('c'), Key::code(KeyCode::Esc)],
                A::CancelSweep,
                "cancel the sweep",
            ),
            bind(
                &[Key::ch('s')],
                A::SaveFriction,
                "save the fit to the profile",
            ),
        ]);
        let mut gains = form();
        gains.extend([
            bind(
                &[Key::ch('a')],
                A::ApplyGains,
                "apply the draft to the servo loop",
            ),
            bind(&[Key::ch('u')], A::Undo, "undo the last edit or apply"),
            bind(&[Key::ch('d')], A::ToggleDiff, "diff against the profile"),
            bind(
                &[Key::ch('v')],
                A::ToggleDesign,
                "design panel / table (a small terminal)",
            ),
            bind(
                &[Key::ch('r')],
                A::RevertDraft,
                "revert the draft to the live gains",
            ),
            bind(
                &[Key::ch('s')],
                A::SaveGains,
                "save the live gains to the profile",
            ),
        ]);
        let mut strike = form();
        strike.extend([
            bind(
                &[Key::ch('l')],
                A::Launch,
                "launch test (rig must be armed)",
            ),
            bind(
                &[Key::ch('S')],
                A::Strike,
                "STRIKE: set the face, launch, track, plan, swing",
            ),
            bind(
                &[Key::ch('c')],
                A::ToggleCameras,
                "strike with one camera / two (simulated rig with [camera2])",
            ),
            bind(
                &[Key::ch('z')],
                A::ResetCorrections,
                "reset the learned strike corrections",
            ),
            bind(
                &[Key::ch('C')],
                A::ClearHistory,
                "clear the launch and strike history",
            ),
        ]);
        let calibrate = vec![
            bind(
                &[Key::code(KeyCode::Up), Key::ch('k')],
                A::SelectPrev,
                "select the previous step",
            ),
            bind(
                &[Key::code(KeyCode::Down), Key::ch('j')],
                A::SelectNext,
                "select the next step",
            ),
            bind(
                &[Key::code(KeyCode::Enter)],
                A::RunStep,
                "run the selected step (asks first when it drives the rig)",
            ),
            bind(
                &[Key::ch('n')],
                A::RunNextStep,
                "run the next step that is stale, failed or never run",
            ),
            bind(
                &[Key::ch('s')],
                A::AcceptStep,
                "accept the result: save it into the profile (with a backup)",
            ),
            bind(
                &[Key::ch('x')],
                A::RejectStep,
                "reject the result (the profile is untouched)",
            ),
            bind(
                &[Key::ch('u')],
                A::UndoStep,
                "undo the last accepted result (its old values back)",
            ),
            bind(
                &[Key::ch('c'), Key::code(KeyCode::Esc)],
                A::CancelStep,
                "cancel the running step",
            ),
            bind(
                &[Key::ch('r')],
                A::CalibrationReport,
                "write the calibration report (report.md and plots)",
            ),
        ];
        Self {
            global,
            panes: vec![
                (PaneId::Encoders, encoders),
                (PaneId::Vision, vision),
                (PaneId::Friction, friction),
                (PaneId::Gains, gains),
                (PaneId::Strike, strike),
                (PaneId::Calibrate, calibrate),
            ],
        }
    }
}

/// How far `,` / `.` (and ← / →) move a replay, seconds.
pub const REPLAY_SEEK_S: f64 = 5.0;

impl Keymap {
    /// The keys of a session replay: the usual ones plus playback control
    /// (everywhere), with the keys that would drive the rig saying they
    /// do nothing here.
    pub fn replay() -> Self {
        use Action as A;
        let mut km = Self::default();
        let mut global = vec![
            bind(
                &[Key::ch('P')],
                A::ReplayTogglePause,
                "replay: pause / play",
            ),
            bind(&[Key::ch('[')], A::ReplaySlower, "replay: half the speed"),
            bind(&[Key::ch(']')], A::ReplayFaster, "replay: double the speed"),
            bind(
                &[Key::ch(','), Key::code(KeyCode::Left)],
                A::ReplaySeek(-REPLAY_SEEK_S),
                "replay: back 5 s (on Encoders ← moves the time cursor)",
            ),
            bind(
                &[Key::ch('.'), Key::code(KeyCode::Right)],
                A::ReplaySeek(REPLAY_SEEK_S),
                "replay: forward 5 s (on Encoders → moves the time cursor)",
            ),
            bind(
                &[Key::code(KeyCode::Home), Key::ch('0')],
                A::ReplayRestart,
                "replay: back to the start",
            ),
        ];
        for mut b in std::mem::take(&mut km.global) {
            b.help = match b.action {
                A::EStop => "e-stop: none in a replay (read-only)",
                A::Arm | A::Disarm | A::Rearm => "arming: none in a replay (read-only)",
                A::Quit => "quit",
                _ => b.help,
            };
            global.push(b);
        }
        km.global = global;
        for (_, bindings) in &mut km.panes {
            for b in bindings.iter_mut() {
                if b.action.drives_rig() {
                    b.help = "drives the rig: not in a replay (read-only)";
                }
            }
        }
        km
    }

    pub fn pane(&self, pane: PaneId) -> &[Binding] {
        self.panes
            .iter()
            .find(|(p, _)| *p == pane)
            .map(|(_, b)| b.as_slice())
            .unwrap_or(&[])
    }

    /// The action for a key event in `mode`, if any.
    pub fn resolve(&self, mode: Mode, ev: &KeyEvent) -> Option<Action> {
        if ev.kind == KeyEventKind::Release {
            return None;
        }
        let key = Key::from_event(ev);
        if ESTOP_KEYS.contains(&key) {
            return Some(Action::EStop);
        }
        let find = |bs: &[Binding]| {
            bs.iter()
                .find(|b| b.keys.contains(&key))
                .map(|b| b.action.clone())
        };
        match mode {
            Mode::Input => match key.code {
                KeyCode::Enter => Some(Action::InputCommit),
                KeyCode::Esc => Some(Action::InputCancel),
                KeyCode::Backspace => Some(Action::InputBackspace),
                KeyCode::Char('c') if key.ctrl => Some(Action::InputCancel),
                KeyCode::Char(c)
                    if !key.ctrl && (c.is_ascii_alphanumeric() || "+-.".contains(c)) =>
                {
                    Some(Action::InputChar(c))
                }
                _ => None,
            },
            Mode::Confirm => match key.code {
                KeyCode::Char('y') | KeyCode::Char('Y') | KeyCode::Enter => {
                    Some(Action::Confirm(true))
                }
                KeyCode::Char('n') | KeyCode::Char('N') | KeyCode::Esc => {
                    Some(Action::Confirm(false))
                }
                KeyCode::Char('c') if key.ctrl => Some(Action::Confirm(false)),
                _ => None,
            },
            Mode::Help => match key.code {
                KeyCode::Char('?') | KeyCode::Esc | KeyCode::Enter | KeyCode::Char('q') => {
                    Some(Action::ToggleHelp)
                }
                KeyCode::Up | KeyCode::Char('k') => Some(Action::HelpScroll(-1)),
                KeyCode::Down | KeyCode::Char('j') => Some(Action::HelpScroll(1)),
                KeyCode::PageUp => Some(Action::HelpScroll(-10)),
                KeyCode::PageDown | KeyCode::Char(' ') => Some(Action::HelpScroll(10)),
                _ => None,
            },
            Mode::Normal(pane) => find(self.pane(pane)).or_else(|| find(&self.global)),
        }
    }

    /// Help lines for a pane's own keys (and its prompts').
    pub fn pane_help(&self, pane: PaneId) -> Vec<(String, &'static str)> {
        let mut lines: Vec<(String, &'static str)> =
            self.pane(pane).iter().map(help_line).collect();
        if pane == PaneId::Strike {
            lines.push((
                "0-9 . Enter / Esc".into(),
                "landing prompt (a rig that cannot see it): metres; Enter accepts, Esc skips",
            ));
        }
        lines
    }

    /// Help lines for a pane: its own keys, then the global ones.
    pub fn help(&self, pane: PaneId) -> Vec<(String, &'static str)> {
        let mut lines = self.pane_help(pane);
        lines.extend(self.global.iter().map(help_line));
        lines
    }
}

fn help_line(b: &Binding) -> (String, &'static str) {
    let keys: Vec<String> = b.keys.iter().map(Key::label).collect();
    (keys.join(" / "), b.help)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ev(code: KeyCode) -> KeyEvent {
        KeyEvent::new(code, KeyModifiers::NONE)
    }

    #[test]
    fn estop_wins_in_every_mode() {
        let km = Keymap::default();
        for mode in [
            Mode::Normal(PaneId::Gains),
            Mode::Input,
            Mode::Confirm,
            Mode::Help,
        ] {
            assert_eq!(
                km.resolve(mode, &ev(KeyCode::Char(' '))),
                Some(Action::EStop),
                "{mode:?}"
            );
        }
    }

    #[test]
    fn pane_keys_shadow_global_and_number_keys_focus() {
        let km = Keymap::default();
        let m = Mode::Normal(PaneId::Gains);
        assert_eq!(
            km.resolve(m, &ev(KeyCode::Char('a'))),
            Some(Action::ApplyGains)
        );
        assert_eq!(
            km.resolve(m, &ev(KeyCode::Char('3'))),
            Some(Action::FocusPane(PaneId::Friction))
        );
        assert_eq!(km.resolve(m, &ev(KeyCode::BackTab)), Some(Action::PrevPane));
        let ctrl_c = KeyEvent::new(KeyCode::Char('c'), KeyModifiers::CONTROL);
        assert_eq!(km.resolve(m, &ctrl_c), Some(Action::Quit));
        assert_eq!(
            km.resolve(Mode::Input, &ev(KeyCode::Char('3'))),
            Some(Action::InputChar('3'))
        );
    }

    #[test]
    fn no_key_is_bound_twice_in_one_pane() {
        let km = Keymap::default();
        for (pane, bindings) in &km.panes {
            let mut seen: Vec<Key> = Vec::new();
            for b in bindings.iter().chain(km.global.iter()) {
                for k in &b.keys {
                    // A pane key may shadow a global key on purpose, but never
                    // the e-stop, and never another key of the same table.
                    assert!(!ESTOP_KEYS.contains(k) || b.action == Action::EStop);
                    if bindings.iter().any(|x| std::ptr::eq(x, b)) {
                        assert!(!seen.contains(k), "{pane:?}: {k:?} bound twice");
                        seen.push(*k);
                    }
                }
            }
        }
    }

    #[test]
    fn calibrate_keys_resolve_and_reload_is_global() {
        let km = Keymap::default();
        let m = Mode::Normal(PaneId::Calibrate);
        let r = |c| km.resolve(m, &ev(c));
        assert_eq!(r(KeyCode::Enter), Some(Action::RunStep));
        assert_eq!(r(KeyCode::Char('n')), Some(Action::RunNextStep));
        assert_eq!(r(KeyCode::Char('s')), Some(Action::AcceptStep));
        assert_eq!(r(KeyCode::Char('x')), Some(Action::RejectStep));
        assert_eq!(r(KeyCode::Char('u')), Some(Action::UndoStep));
        assert_eq!(r(KeyCode::Esc), Some(Action::CancelStep));
        assert_eq!(r(KeyCode::Char('r')), Some(Action::CalibrationReport));
        assert_eq!(
            r(KeyCode::Char('6')),
            Some(Action::FocusPane(PaneId::Calibrate))
        );
        let ctrl_r = KeyEvent::new(KeyCode::Char('r'), KeyModifiers::CONTROL);
        for pane in PaneId::ALL {
            assert_eq!(
                km.resolve(Mode::Normal(pane), &ctrl_r),
                Some(Action::ReloadProfile)
            );
        }
        let help = km.help(PaneId::Calibrate);
        assert!(help
            .iter()
            .any(|(k, t)| k == "Enter" && t.contains("run the selected step")));
        assert!(help
            .iter()
            .any(|(k, t)| k == "Ctrl-r" && t.contains("reload the profile")));
    }

    #[test]
    fn help_lists_pane_then_global_keys() {
        let km = Keymap::default();
        let h = km.help(PaneId::Encoders);
        assert_eq!(h[0].0, "p");
        assert!(h
            .iter()
            .any(|(k, t)| k == "space / !" && t.contains("E-STOP")));
        assert!(h.iter().any(|(k, _)| k == "q / Ctrl-c"));
    }

    #[test]
    fn replay_keys_are_global_unshadowed_and_in_help() {
        let km = Keymap::replay();
        for pane in PaneId::ALL {
            let m = Mode::Normal(pane);
            let r = |c| km.resolve(m, &ev(c));
            assert_eq!(r(KeyCode::Char('P')), Some(Action::ReplayTogglePause));
            assert_eq!(r(KeyCode::Char('[')), Some(Action::ReplaySlower));
            assert_eq!(r(KeyCode::Char(']')), Some(Action::ReplayFaster));
            assert_eq!(r(KeyCode::Char(',')), Some(Action::ReplaySeek(-5.0)));
            // On Encoders the arrows move the time cursor (`,` `.` seek).
            let right = if pane == PaneId::Encoders {
                Action::CursorStep(1)
            } else {
                Action::ReplaySeek(5.0)
            };
            assert_eq!(r(KeyCode::Right), Some(right));
            assert_eq!(r(KeyCode::Char('.')), Some(Action::ReplaySeek(5.0)));
            assert_eq!(r(KeyCode::Home), Some(Action::ReplayRestart));
            assert_eq!(r(KeyCode::Char('0')), Some(Action::ReplayRestart));
            // The e-stop keys still resolve (the console answers "read-only").
            assert_eq!(r(KeyCode::Char(' ')), Some(Action::EStop));
            let help = km.help(pane);
            assert!(help
                .iter()
                .any(|(k, t)| k == "Home / 0" && t.contains("start")));
            assert!(help
                .iter()
                .any(|(k, t)| k == ", / ←" && t.contains("back 5 s")));
        }
        // The live console does not have them.
        let live = Keymap::default();
        assert_eq!(
            live.resolve(Mode::Normal(PaneId::Encoders), &ev(KeyCode::Char('P'))),
            None
        );
        // Typing a value still types '.' and '0'.
        assert_eq!(
            km.resolve(Mode::Input, &ev(KeyCode::Char('.'))),
            Some(Action::InputChar('.'))
        );
    }
}
