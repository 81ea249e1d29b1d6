//! The console without a terminal: key sequences drive the state through the
//! keymap and `App::apply`, a fake rig (and a fake sweep machine) stand in for
//! the servo loop, and every pane is rendered into a ratatui `TestBackend`
//! whose text the tests read.

use ballstriker::ident::sweep::SweepPoint;
use ballstriker::profile::{self, LoadedProfile};
use ballstriker::rig::{
    AxisId, AxisMode, BallEvent, Command, Health, Rig, RigError, Sample, Telemetry, Trip,
    TripReason,
};
use ballstriker::tui::action::{Action, PaneId};
use ballstriker::tui::app::App;
use ballstriker::tui::effect::{Confirm, Level};
use ballstriker::tui::feeds::export::{ExportJob, Exporter};
use ballstriker::tui::feeds::rig::{Request, RigWorker, Update};
use ballstriker::tui::feeds::sweep::{
    DirectionFit, FrictionFit, MachineStep, SweepFactory, SweepMachine, SweepPhase, SweepPlan,
};
use ballstriker::tui::feeds::vision::{Bitmap, LaunchFit, TrackPoint, VisionStats, VisionUpdate};
use ballstriker::tui::panes::gains::lqg_designer;
use ballstriker::tui::series::Channel;
use ballstriker::tui::state::State;
use ballstriker::tui::theme::Theme;
use ballstriker::tui::ui;
use crossbeam_channel::{unbounded, Receiver, Sender};
use crossterm::event::{KeyCode, KeyEvent, KeyModifiers};
use ratatui::backend::TestBackend;
use ratatui::Terminal;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};

// ------------------------------------------------------------ test doubles

/// A rig that records commands and answers like a servo loop would: arming
/// is refused while latched, an e-stop latches and reports a trip, and every
/// `run_for` streams one sample with the current state.
struct FakeRig {
    sent: Arc<Mutex<Vec<Command>>>,
    tx: Sender<Telemetry>,
    rx: Receiver<Telemetry>,
    state: Arc<Mutex<FakeState>>,
}

#[derive(Default)]
struct FakeState {
    t_s: f64,
    armed: bool,
    latched: bool,
    position_rad: [f64; 2],
    reference_rad: [f64; 2],
    mode: [AxisMode; 2],
}

impl FakeRig {
    fn new() -> (Self, Arc<Mutex<Vec<Command>>>, Sender<Telemetry>) {
        let (tx, rx) = unbounded();
        let sent = Arc::new(Mutex::new(Vec::new()));
        (
            Self {
                sent: sent.clone(),
                tx: tx.clone(),
                rx,
                state: Arc::default(),
            },
            sent,
            tx,
        )
    }
}

impl Rig for FakeRig {
    fn name(&self) -> String {
        "fake".into()
    }
    fn is_realtime(&self) -> bool {
        false
    }
    fn send(&self, cmd: Command) -> Result<(), RigError> {
        let mut st = self.state.lock().unwrap();
        match &cmd {
            Command::Arm if st.latched => {
                let _ = self.tx.send(Telemetry::Refused {
                    reason: ballstriker::rig::RigRefusal::Loop(
                        ballstriker::rig::Refusal::ArmWhileLatched(Trip {
                            reason: TripReason::EStop,
                            axis: None,
                            t_s: st.t_s,
                            value: 0.0,
                        }),
                    ),
                });
            }
            Command::Arm => st.armed = true,
            Command::Disarm => st.armed = false,
            Command::EStop => {
                st.latched = true;
                st.armed = false;
                let _ = self.tx.send(Telemetry::Trip(Trip {
                    reason: TripReason::EStop,
                    axis: None,
                    t_s: st.t_s,
                    value: 0.0,
                }));
            }
            Command::Rearm => st.latched = false,
            Command::SetPoint { axis, position_rad } => {
                st.reference_rad[axis.index()] = *position_rad;
                st.position_rad[axis.index()] = *position_rad;
                st.mode[axis.index()] = AxisMode::Hold;
            }
            _ => {}
        }
        self.sent.lock().unwrap().push(cmd);
        Ok(())
    }
    fn telemetry(&self) -> &Receiver<Telemetry> {
        &self.rx
    }
    fn run_for(&mut self, _dt_s: f64) -> Result<Vec<Telemetry>, RigError> {
        {
            let mut st = self.state.lock().unwrap();
            st.t_s += 0.01;
            let s = Sample {
                t_s: st.t_s,
                position_rad: st.position_rad,
                reference_rad: st.reference_rad,
                velocity_est_rad_s: [0.1, -0.1],
                torque_nm: [0.05, 0.02],
                mode: st.mode,
                armed: st.armed,
                tripped: st.latched,
                ..Default::default()
            };
            let _ = self.tx.send(Telemetry::Samples(vec![s]));
        }
        Ok(self.rx.try_iter().collect())
    }
    fn health(&self) -> Health {
        let st = self.state.lock().unwrap();
        Health {
            t_s: st.t_s,
            armed: st.armed,
            servo_rate_hz: 1000.0,
            period_error_p99_us: 12.0,
            ..Default::default()
        }
    }
}

/// A sweep machine that makes one point per sample batch and finishes after `n`.
struct FakeMachine {
    axis: AxisId,
    n: usize,
    made: usize,
    cancelled: bool,
}

impl SweepMachine for FakeMachine {
    fn start(&mut self, _now_s: f64) -> Vec<Command> {
        vec![Command::Voltage {
            axis: self.axis,
            program: ballstriker::rig::VoltageProgram {
                kick_voltage_v: 10.0,
                kick_duration_s: 0.002,
                hold_voltage_v: 3.0,
            },
        }]
    }
    fn feed(&mut self, t: &Telemetry) -> MachineStep {
        let mut step = MachineStep::default();
        if self.cancelled || !matches!(t, Telemetry::Samples(_)) {
            return step;
        }
        self.made += 1;
        let v = self.made as f64;
        let sign = if self.made.is_multiple_of(2) {
            -1.0
        } else {
            1.0
        };
        step.new_points.push(SweepPoint::measured(
            sign * v,
            sign * 7.0 * v,
            sign * (0.13 + 0.0077 * 7.0 * v),
        ));
        step.progress = self.made as f64 / self.n as f64;
        step.label = format!("{:+.1} V: measuring", sign * v);
        if self.made >= self.n {
            let d = DirectionFit {
                coulomb_nm: 0.13,
                viscous_nm_s_per_rad: 0.0077,
                r_squared: 0.999,
                coulomb_ci95_nm: 0.002,
                viscous_ci95_nm_s_per_rad: 0.0003,
            };
            step.outcome = Some(Ok(FrictionFit {
                axis: self.axis,
                positive: Some(d),
                negative: Some(d),
                note: None,
                breakaway_v: [Some(2.4), Some(2.6)],
                fitted: None,
            }));
            step.commands.push(Command::Disarm);
        }
        step
    }
    fn cancel(&mut self) -> Vec<Command> {
        self.cancelled = true;
        vec![Command::Idle { axis: self.axis }, Command::Disarm]
    }
}

pub(super) fn fake_factory(n: usize) -> SweepFactory {
    Box::new(move |plan: &SweepPlan| {
        Ok(Box::new(FakeMachine {
            axis: plan.axis,
            n,
            made: 0,
            cancelled: false,
        }) as Box<dyn SweepMachine>)
    })
}

// ------------------------------------------------------------------ harness

pub(super) struct Harness {
    pub(super) app: App,
    worker: RigWorker,
    requests: Receiver<Request>,
    updates: Receiver<Update>,
    sent: Arc<Mutex<Vec<Command>>>,
    telemetry: Sender<Telemetry>,
    theme: Theme,
    _dir: tempfile::TempDir,
}

fn loaded_in(dir: &std::path::Path) -> LoadedProfile {
    let path = dir.join("rig.toml");
    std::fs::write(&path, profile::EMBEDDED_DEFAULT).unwrap();
    profile::load(path.to_str().unwrap(), &[]).unwrap()
}

fn recording_exporter(jobs: Arc<Mutex<Vec<ExportJob>>>) -> Exporter {
    Arc::new(move |job: &ExportJob| {
        jobs.lock().unwrap().push(job.clone());
        std::fs::write(&job.path, b"png")
            .map_err(|e| ballstriker::tui::feeds::export::ExportFailure::Render(e.to_string()))?;
        Ok(job.path.clone())
    })
}

impl Harness {
    pub(super) fn with(factory: SweepFactory, exporter: Option<Exporter>) -> Self {
        let dir = tempfile::tempdir().unwrap();
        let loaded = loaded_in(dir.path());
        let (rig, sent, telemetry) = FakeRig::new();
        let (req_tx, req_rx) = unbounded();
        let (up_tx, up_rx) = unbounded();
        let worker = RigWorker::new(Box::new(rig), up_tx.clone(), factory);
        let state = State::new(&loaded, "fake");
        let exporter =
            exporter.unwrap_or_else(|| recording_exporter(Arc::new(Mutex::new(Vec::new()))));
        let app = App::new(
            state,
            req_tx,
            up_tx,
            lqg_designer(),
            exporter,
            dir.path().join("exports"),
        );
        std::fs::create_dir_all(dir.path().join("exports")).unwrap();
        let mut h = Self {
            app,
            worker,
            requests: req_rx,
            updates: up_rx,
            sent,
            telemetry,
            theme: Theme::builtin("dark").unwrap(),
            _dir: dir,
        };
        h.pump();
        h
    }

    pub(super) fn new() -> Self {
        Self::with(fake_factory(6), None)
    }

    pub(super) fn press(&mut self, code: KeyCode) {
        self.app
            .handle_key(&KeyEvent::new(code, KeyModifiers::NONE));
    }

    /// Type keys: each character is a key press.
    pub(super) fn keys(&mut self, s: &str) {
        for c in s.chars() {
            self.press(KeyCode::Char(c));
        }
    }

    /// Let the worker serve requests and the rig stream once; feed the app.
    pub(super) fn pump(&mut self) {
        assert!(self.worker.step(&self.requests));
        while let Ok(u) = self.updates.try_recv() {
            self.app.ingest(u);
        }
    }

    pub(super) fn pump_n(&mut self, n: usize) {
        for _ in 0..n {
            self.pump();
        }
    }

    fn sent(&self) -> Vec<Command> {
        self.sent.lock().unwrap().clone()
    }

    fn clear_sent(&self) {
        self.sent.lock().unwrap().clear();
    }

    pub(super) fn render(&self, w: u16, h: u16) -> String {
        render_state(&self.app, &self.theme, w, h)
    }

    pub(super) fn message(&self) -> String {
        self.app
            .state
            .message
            .as_ref()
            .map(|m| m.text.clone())
            .unwrap_or_default()
    }

    pub(super) fn arm(&mut self) {
        self.keys("A");
        self.pump();
        assert!(self.app.state.status.armed, "{}", self.message());
    }
}

fn render_state(app: &App, theme: &Theme, w: u16, h: u16) -> String {
    let mut term = Terminal::new(TestBackend::new(w, h)).unwrap();
    term.draw(|f| ui::draw(f, &app.state, theme, &app.keymap))
        .unwrap();
    let buf = term.backend().buffer().clone();
    let mut out = String::new();
    for y in 0..buf.area.height {
        for x in 0..buf.area.width {
            out.push_str(buf[(x, y)].symbol());
        }
        out.push('\n');
    }
    out
}

// -------------------------------------------------------------------- tests

#[test]
fn encoders_pane_shows_both_axes_and_status_bar() {
    let mut h = Harness::new();
    h.pump_n(20);
    let screen = h.render(120, 40);
    for needle in [
        "1 Encoders",
        "position (rad)",
        "velocity (rad/s)",
        "torque (N·m)",
        "measured",
        "reference",
        "pan ",
        "tilt ",
        "window 5 s",
        "disarmed",
        "E-STOP",
        "fake",
        "servo idle",
        "profile rpi-2006",
    ] {
        assert!(screen.contains(needle), "missing {needle:?} in\n{screen}");
    }
    // Narrow: one axis at a time, x switches.
    let narrow = h.render(80, 24);
    assert!(
        narrow.contains("pan ") && !narrow.contains("tilt 0"),
        "{narrow}"
    );
    let status = narrow.lines().last().unwrap();
    assert!(
        status.contains("space E-STOP") && status.contains("rpi-2006"),
        "the short status bar keeps the e-stop key and the profile: {status}"
    );
    h.keys("x");
    let narrow = h.render(80, 24);
    assert!(narrow.contains("tilt "), "{narrow}");
}

#[test]
fn encoder_keys_zoom_pause_autoscale_and_set_points() {
    let mut h = Harness::new();
    h.pump_n(5);
    let w0 = h.app.state.encoders.window_s();
    h.keys("+");
    assert!(h.app.state.encoders.window_s() < w0);
    h.keys("--");
    assert!(h.app.state.encoders.window_s() > w0);
    h.keys("p");
    assert!(h.app.state.encoders.paused);
    let n = h.app.state.encoders.series.len();
    h.pump_n(3);
    assert_eq!(
        h.app.state.encoders.series.len(),
        n,
        "paused charts do not move"
    );
    assert!(h.render(120, 40).contains("PAUSED"));
    h.keys("p");
    h.keys("z");
    assert!(!h.app.state.encoders.autoscale);
    // A step while disarmed is refused in the console, not sent.
    h.keys("t");
    assert!(h.message().contains("arm"), "{}", h.message());
    h.arm();
    h.clear_sent();
    h.keys("t");
    h.pump();
    assert!(
        matches!(h.sent().as_slice(), [Command::SetPoint { axis: AxisId::Pan, position_rad }] if (*position_rad - 0.1).abs() < 1e-9),
        "{:?}",
        h.sent()
    );
    // Typed set point, with a rejected value first.
    h.keys("s");
    h.press(KeyCode::Backspace);
    h.press(KeyCode::Backspace);
    h.press(KeyCode::Backspace);
    h.press(KeyCode::Backspace);
    h.press(KeyCode::Backspace);
    h.keys("99");
    h.press(KeyCode::Enter);
    assert!(h.app.state.input.is_some(), "out of range stays open");
    assert!(h.message().contains("outside"), "{}", h.message());
    h.press(KeyCode::Backspace);
    h.press(KeyCode::Backspace);
    h.keys("-0.5");
    h.press(KeyCode::Enter);
    assert!(h.app.state.input.is_none());
    h.pump();
    assert!(h
        .sent()
        .iter()
        .any(|c| matches!(c, Command::SetPoint { position_rad, .. } if *position_rad == -0.5)));
    // The pan's model-based default, then the PID, then the LQG.
    h.keys("cc");
    h.pump();
    assert!(h.sent().iter().any(|c| matches!(
        c,
        Command::SetController {
            axis: AxisId::Pan,
            kind: ballstriker::rig::ControllerKind::Lqg
        }
    )));
    assert!(h.render(120, 40).contains("pan LQG"));
    // The tilt switches between its model-based controller (the
    // profile's default) and the report's PID, never to an LQG.
    h.clear_sent();
    h.keys("xc");
    h.pump();
    assert!(h.sent().iter().any(|c| matches!(
        c,
        Command::SetController {
            axis: AxisId::Tilt,
            kind: ballstriker::rig::ControllerKind::Pid
        }
    )));
    h.keys("c");
    h.pump();
    assert!(h.sent().iter().any(|c| matches!(
        c,
        Command::SetController {
            axis: AxisId::Tilt,
            kind: ballstriker::rig::ControllerKind::Model
        }
    )));
    assert!(!h.sent().iter().any(|c| matches!(
        c,
        Command::SetController {
            axis: AxisId::Tilt,
            kind: ballstriker::rig::ControllerKind::Lqg
        }
    )));
}

#[test]
fn gains_edit_apply_undo() {
    let mut h = Harness::new();
    h.keys("4");
    assert_eq!(h.app.state.pane, PaneId::Gains);
    // Select pan kp (the first field) and type 2.5.
    h.press(KeyCode::Enter);
    for _ in 0..5 {
        h.press(KeyCode::Backspace);
    }
    h.keys("2.5");
    h.press(KeyCode::Enter);
    let g = &h.app.state.gains;
    assert_eq!(g.draft.pid[0].kp_nm_per_rad, 2.5);
    assert_eq!(g.applied.pid[0].kp_nm_per_rad, 2.0, "not applied yet");
    let screen = h.render(120, 40);
    assert!(
        screen.contains("2.5") && screen.contains("a applies"),
        "{screen}"
    );
    h.clear_sent();
    h.keys("a");
    h.pump();
    let sent = h.sent();
    assert!(
        matches!(sent.as_slice(), [Command::SetGains(g)] if g.pid[0].kp_nm_per_rad == 2.5),
        "{sent:?}"
    );
    assert_eq!(h.app.state.gains.applied.pid[0].kp_nm_per_rad, 2.5);
    // The diff against the profile shows the change.
    h.keys("d");
    let screen = h.render(120, 40);
    assert!(screen.contains("control.pid_pan.kp_nm_per_rad"), "{screen}");
    // Undo the apply: the old gains go back to the loop.
    h.clear_sent();
    h.keys("u");
    h.pump();
    let sent = h.sent();
    assert!(
        matches!(sent.as_slice(), [Command::SetGains(g)] if g.pid[0].kp_nm_per_rad == 2.0),
        "{sent:?}"
    );
    assert_eq!(h.app.state.gains.applied.pid[0].kp_nm_per_rad, 2.0);
    assert_eq!(h.app.state.gains.draft.pid[0].kp_nm_per_rad, 2.5);
    // Undo the edit too.
    h.keys("u");
    assert_eq!(h.app.state.gains.draft.pid[0].kp_nm_per_rad, 2.0);
    assert!(!h.app.state.gains.draft_pending());
}

#[test]
fn gains_rejections_say_why() {
    let mut h = Harness::new();
    h.keys("4");
    let edit = |h: &mut Harness, text: &str| {
        h.press(KeyCode::Enter);
        for _ in 0..12 {
            h.press(KeyCode::Backspace);
        }
        h.keys(text);
        h.press(KeyCode::Enter);
    };
    edit(&mut h, "-1");
    assert!(
        h.message().contains("must be zero or positive"),
        "{}",
        h.message()
    );
    assert!(h.app.state.input.is_some());
    h.press(KeyCode::Esc);
    edit(&mut h, "abc");
    assert!(h.message().contains("not a number"), "{}", h.message());
    h.press(KeyCode::Esc);
    edit(&mut h, "inf");
    assert!(
        h.message().contains("not a finite number"),
        "{}",
        h.message()
    );
    h.press(KeyCode::Esc);
    // r torque = 0 is refused by its own rule.
    for _ in 0..12 {
        h.keys("j");
    }
    assert_eq!(h.app.state.gains.field().describe().1, "r torque");
    edit(&mut h, "0");
    assert!(h.message().contains("must be positive"), "{}", h.message());
    h.press(KeyCode::Esc);
    let screen = h.render(120, 40);
    assert!(screen.contains("rejected"), "{screen}");
    assert_eq!(h.app.state.gains.draft, h.app.state.gains.applied);
}

#[test]
fn gains_riccati_failure_is_a_rejection() {
    // A weight the design cannot use: an infinite-looking position weight
    // overflows the Riccati iteration. The designer's own error is shown.
    let mut h = Harness::new();
    h.keys("4");
    for _ in 0..10 {
        h.keys("j");
    }
    assert_eq!(h.app.state.gains.field().describe().1, "q position");
    let mut rejected = None;
    for v in ["1e300", "1e200", "1e150"] {
        h.press(KeyCode::Enter);
        for _ in 0..12 {
            h.press(KeyCode::Backspace);
        }
        h.keys(v);
        h.press(KeyCode::Enter);
        if h.app.state.input.is_some() {
            rejected = Some(h.message());
            h.press(KeyCode::Esc);
            break;
        }
    }
    let msg = rejected.expect("some huge weight must make the LQG design fail");
    assert!(msg.contains("LQG design failed"), "{msg}");
    assert_eq!(h.app.state.gains.draft.lqr_pan.q_position, 250000.0);
}

#[test]
fn gains_save_writes_the_profile_after_confirmation() {
    let mut h = Harness::new();
    let path = h.app.state.profile_path.clone().unwrap();
    h.keys("4jjjjj"); // tilt kp
    assert_eq!(h.app.state.gains.field().describe().1, "kp");
    h.press(KeyCode::Enter);
    for _ in 0..6 {
        h.press(KeyCode::Backspace);
    }
    h.keys("12");
    h.press(KeyCode::Enter);
    h.keys("s");
    assert!(h.message().contains("not applied"), "{}", h.message());
    h.keys("a");
    h.keys("s");
    assert_eq!(h.app.state.confirm, Some(Confirm::SaveGains));
    assert!(h.render(120, 40).contains("Write the live gains"));
    // Strikes learnt on the rig as it was.
    let fb = &mut h.app.state.strike.strikes.feedback;
    fb.corrections.range_m = 0.05;
    fb.strikes_learned = 3;
    h.keys("n");
    assert_eq!(
        std::fs::read_to_string(&path).unwrap(),
        profile::EMBEDDED_DEFAULT
    );
    assert_eq!(h.app.state.strike.strikes.feedback.strikes_learned, 3);
    h.keys("s");
    h.keys("y");
    assert!(h.message().contains("saved"), "{}", h.message());
    // The saved profile is another rig: those strikes are forgotten.
    let fb = &h.app.state.strike.strikes.feedback;
    assert_eq!((fb.strikes_learned, fb.corrections.range_m), (0, 0.0));
    assert!(
        h.message().contains("3 learned strikes forgotten"),
        "{}",
        h.message()
    );
    let text = std::fs::read_to_string(&path).unwrap();
    assert!(text.contains("kp_nm_per_rad = 12.0"), "{text}");
    // The changed value says where it came from now; the others keep theirs.
    let kp = text
        .lines()
        .find(|l| l.starts_with("kp_nm_per_rad = 12.0"))
        .unwrap();
    assert!(kp.contains("# [measured] gains set in the console"), "{kp}");
    assert!(!text.contains("# [report] kp2"), "{text}");
    assert!(text.contains("# [report] ki2"), "comments kept");
    let reloaded = profile::load(path.to_str().unwrap(), &[]).unwrap();
    assert_eq!(reloaded.profile.control.pid_tilt.kp_nm_per_rad, 12.0);
    assert!(h.app.state.gains.diff_rows().is_empty());
}

#[test]
fn sweep_start_progress_and_finish() {
    let mut h = Harness::with(fake_factory(4), None);
    h.keys("3");
    h.keys("r");
    assert!(h.message().contains("arm"), "{}", h.message());
    h.arm();
    h.clear_sent();
    h.keys("r");
    assert!(h.app.state.friction.running());
    h.pump();
    assert!(h.sent().iter().any(|c| matches!(
        c,
        Command::Voltage {
            axis: AxisId::Pan,
            ..
        }
    )));
    h.pump_n(2);
    let st = h.app.state.friction.status.clone().unwrap();
    assert_eq!(st.phase, SweepPhase::Running);
    assert!(st.progress > 0.0 && st.progress < 1.0);
    assert!(!h.app.state.friction.points.is_empty());
    let screen = h.render(120, 40);
    assert!(screen.contains("running"), "{screen}");
    assert!(screen.contains("torque (N·m) vs velocity"), "{screen}");
    h.pump_n(4);
    let st = h.app.state.friction.status.clone().unwrap();
    assert_eq!(st.phase, SweepPhase::Done, "{st:?}");
    assert!(h.app.state.friction.fit.is_some());
    let screen = h.render(120, 40);
    for needle in ["0.13±0.002", "0.999", "0.1339", "done 100 %"] {
        assert!(screen.contains(needle), "missing {needle} in\n{screen}");
    }
    // Save asks first, then writes through the ident module (with a backup).
    let path = h.app.state.profile_path.clone().unwrap();
    h.keys("s");
    assert_eq!(h.app.state.confirm, Some(Confirm::SaveFriction));
    h.keys("y");
    assert!(h.message().contains("friction saved"), "{}", h.message());
    let p = profile::load(path.to_str().unwrap(), &[]).unwrap();
    assert_eq!(p.profile.pan.friction.coulomb_positive_nm, 0.13);
    assert_eq!(p.profile.pan.friction.breakaway_voltage_v, 2.6);
}

#[test]
fn sweep_cancel_idles_the_axis() {
    let mut h = Harness::with(fake_factory(100), None);
    h.keys("3");
    h.arm();
    h.keys("r");
    h.pump_n(3);
    assert!(h.app.state.friction.running());
    h.clear_sent();
    h.keys("c");
    h.pump();
    let st = h.app.state.friction.status.clone().unwrap();
    assert_eq!(st.phase, SweepPhase::Cancelled);
    assert!(
        h.sent().contains(&Command::Idle { axis: AxisId::Pan }),
        "{:?}",
        h.sent()
    );
    assert!(h.sent().contains(&Command::Disarm));
    assert!(h.render(120, 40).contains("cancelled"));
    // The plan can be edited again; the axis field toggles.
    h.press(KeyCode::Enter);
    assert_eq!(h.app.state.friction.axis, AxisId::Tilt);
}

#[test]
fn sweep_plan_is_validated_before_it_starts() {
    let mut h = Harness::new();
    h.keys("3");
    h.arm();
    h.keys("j");
    h.press(KeyCode::Enter); // lowest |V|
    for _ in 0..6 {
        h.press(KeyCode::Backspace);
    }
    h.keys("0");
    h.press(KeyCode::Enter);
    assert!(h.message().contains("must be positive"), "{}", h.message());
    h.press(KeyCode::Esc);
    h.keys("j");
    h.press(KeyCode::Enter); // highest |V|
    for _ in 0..6 {
        h.press(KeyCode::Backspace);
    }
    h.keys("50");
    h.press(KeyCode::Enter);
    h.keys("r");
    assert!(h.message().contains("above"), "{}", h.message());
    assert!(!h.app.state.friction.running());
}

#[test]
fn estop_works_everywhere_and_latches_until_rearmed() {
    let mut h = Harness::new();
    h.arm();
    h.keys("4");
    h.press(KeyCode::Enter); // typing into a gain
    assert!(h.app.state.input.is_some());
    h.clear_sent();
    h.keys(" ");
    h.pump();
    assert_eq!(h.sent().first(), Some(&Command::EStop));
    assert!(h.app.state.estop_latched());
    assert!(!h.app.state.status.armed);
    let screen = h.render(120, 40);
    assert!(screen.contains("E-STOP LATCHED"), "{screen}");
    h.press(KeyCode::Esc);
    // Arming is not even asked for while latched.
    h.clear_sent();
    h.keys("A");
    h.pump();
    assert!(!h.sent().contains(&Command::Arm));
    assert!(h.message().contains("R"), "{}", h.message());
    h.keys("R");
    h.pump_n(2);
    assert!(h.sent().contains(&Command::Rearm));
    assert!(!h.app.state.estop_latched());
    h.arm();
    // `!` is an e-stop key too, on any pane.
    h.keys("2!");
    h.pump();
    assert!(h.app.state.estop_latched());
}

#[test]
fn quit_asks_while_armed() {
    let mut h = Harness::new();
    h.keys("q");
    assert!(h.app.state.quit, "disarmed: quits at once");
    let mut h = Harness::new();
    h.arm();
    h.keys("q");
    assert!(!h.app.state.quit);
    assert_eq!(h.app.state.confirm, Some(Confirm::Quit));
    assert!(h.render(80, 24).contains("Disarm and quit?"));
    h.keys("n");
    assert!(!h.app.state.quit && h.app.state.confirm.is_none());
    h.clear_sent();
    h.keys("qy");
    assert!(h.app.state.quit);
    h.pump();
    assert!(h.sent().contains(&Command::Disarm));
}

#[test]
fn tabs_and_numbers_reach_every_pane() {
    let mut h = Harness::new();
    let mut seen = Vec::new();
    for _ in 0..PaneId::ALL.len() {
        seen.push(h.app.state.pane);
        h.press(KeyCode::Tab);
    }
    assert_eq!(seen, PaneId::ALL.to_vec());
    assert_eq!(h.app.state.pane, PaneId::Encoders);
    h.press(KeyCode::BackTab);
    assert_eq!(h.app.state.pane, PaneId::Calibrate);
    for (i, p) in PaneId::ALL.iter().enumerate() {
        h.keys(&format!("{}", i + 1));
        assert_eq!(h.app.state.pane, *p);
        let screen = h.render(120, 40);
        assert!(
            screen.contains(&format!("{} {}", i + 1, p.title())),
            "{screen}"
        );
    }
    // At 80 columns the six tabs keep their titles, and the help hint.
    let screen = h.render(80, 24);
    let tabs = screen.lines().next().unwrap_or("");
    assert!(
        tabs.contains("1 Encoders") && tabs.contains("6 Calibrate") && tabs.contains("? help"),
        "{tabs}"
    );
}

#[test]
fn help_lists_the_focused_panes_keys() {
    let mut h = Harness::new();
    h.keys("4?");
    assert!(h.app.state.help);
    let screen = h.render(120, 40);
    for needle in [
        "Gains — keys",
        "the guide: docs/guide.md",
        "apply the draft",
        "undo",
        "E-STOP",
        "everywhere",
    ] {
        assert!(screen.contains(needle), "missing {needle} in\n{screen}");
    }
    h.press(KeyCode::Esc);
    assert!(!h.app.state.help);
    h.keys("1?");
    assert!(h.render(120, 40).contains("pause / resume"));
}

pub(super) fn feed_vision(h: &mut Harness) {
    let mut bm = Bitmap::new(64, 48);
    for y in 10..14 {
        for x in 30..33 {
            bm.set(x, y, true);
        }
    }
    let ups = vec![
        VisionUpdate::Source("simulated camera".into()),
        VisionUpdate::Stats(VisionStats {
            frames: 321,
            frame_rate_hz: 30.0,
            processing_ms: 1.25,
            particles_seen: 3,
            particles_rejected: 2,
            last_detection_px: Some((320.5, 120.25)),
            last_detection_m: Some((0.01, 1.5)),
        }),
        VisionUpdate::Preview(bm),
        VisionUpdate::TrackReset,
    ];
    for u in ups {
        h.app.ingest(Update::Vision(u));
    }
    let model = ballstriker::model::ball::BallModel::from_profile(&h.app.state.profile);
    for i in 0..30 {
        let t = 0.1 + i as f64 / 30.0;
        h.app
            .ingest(Update::Vision(VisionUpdate::Detection(TrackPoint {
                t_s: 10.0 + t,
                height_m: model.vertical_state(6.8, t).0,
            })));
    }
    h.app.ingest(Update::Vision(VisionUpdate::Fit(LaunchFit {
        v0_mps: 6.8,
        v0_sigma_mps: 0.02,
        launch_t_s: 10.0,
        points: 30,
    })));
}

#[test]
fn vision_pane_shows_stats_fit_and_preview() {
    let mut h = Harness::new();
    h.keys("2");
    feed_vision(&mut h);
    let screen = h.render(120, 40);
    for needle in [
        "simulated camera",
        "321 at 30 fps",
        "1.25 ms/frame",
        "3 seen, 2 rejected",
        "320.5, 120.2",
        "h 1.500",
        "30 detections",
        "6.8 ± 0.02 m/s",
        "zone 0.5 m",
        "thresholded frame",
        "drag fit",
    ] {
        assert!(screen.contains(needle), "missing {needle:?} in\n{screen}");
    }
    assert!(
        screen.contains('█') || screen.contains('▀') || screen.contains('▄'),
        "the preview is drawn with half blocks\n{screen}"
    );
    // Narrow terminals stack the same information.
    let narrow = h.render(80, 24);
    assert!(narrow.contains("6.8 ± 0.02 m/s"), "{narrow}");
}

#[test]
fn launch_test_compares_prediction_with_the_crossing() {
    let mut h = Harness::new();
    h.keys("5l");
    assert!(h.message().contains("arm"), "{}", h.message());
    h.arm();
    h.clear_sent();
    // Set the target distance first.
    h.press(KeyCode::Enter);
    for _ in 0..6 {
        h.press(KeyCode::Backspace);
    }
    h.keys("2.5");
    h.press(KeyCode::Enter);
    assert_eq!(h.app.state.strike.target_distance_m, 2.5);
    h.keys("l");
    h.pump();
    assert!(h.sent().contains(&Command::Launch { speed_mps: None }));
    h.app
        .ingest(Update::Ball(BallEvent::Launched { t_s: 10.0 }));
    feed_vision(&mut h);
    let model = ballstriker::model::ball::BallModel::from_profile(&h.app.state.profile);
    let truth = model.predict(6.8, 0.5).unwrap();
    let cur = h.app.state.strike.current.clone().unwrap();
    assert!((cur.predicted_t_s.unwrap() - truth.strike_time_s).abs() < 1e-9);
    // The camera sees it cross 3 ms later than predicted (two detections
    // 10 ms either side of the crossing, on the camera's clock).
    let launch_t = cur.fit.unwrap().launch_t_s;
    let crossing = launch_t + truth.strike_time_s + 0.003;
    for (dt, dh) in [(-0.01, 0.01), (0.01, -0.01)] {
        h.app
            .ingest(Update::Vision(VisionUpdate::Detection(TrackPoint {
                t_s: crossing + dt,
                height_m: 0.5 + dh * truth.strike_speed_mps / 0.01 * 0.01,
            })));
    }
    let last = h.app.state.strike.history.last().unwrap().clone();
    assert!((last.time_error_ms().unwrap() + 3.0).abs() < 1e-6);
    assert_eq!(last.target_distance_m, 2.5);
    let screen = h.render(120, 40);
    for needle in [
        "prediction error",
        "-3.0 ms",
        "history",
        "6.8±0.02",
        "crossed the zone",
    ] {
        assert!(screen.contains(needle), "missing {needle:?} in\n{screen}");
    }
    // A zone height the rig does not report at is noted.
    h.keys("j");
    h.press(KeyCode::Enter);
    for _ in 0..6 {
        h.press(KeyCode::Backspace);
    }
    h.keys("0.7");
    h.press(KeyCode::Enter);
    assert!(h.render(120, 40).contains("reports crossings at 0.5 m"));
    h.keys("C");
    assert!(h.app.state.strike.history.is_empty());
}

#[test]
fn export_sends_the_focused_panes_plot() {
    let jobs = Arc::new(Mutex::new(Vec::new()));
    let mut h = Harness::with(fake_factory(3), Some(recording_exporter(jobs.clone())));
    h.keys("2e");
    assert!(h.message().contains("nothing to export"), "{}", h.message());
    h.pump_n(10);
    h.keys("1e");
    // The job runs on its own thread and reports on the update channel.
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(10);
    while h.app.state.exports_pending > 0 && std::time::Instant::now() < deadline {
        if let Ok(u) = h.updates.recv_timeout(std::time::Duration::from_millis(50)) {
            h.app.ingest(u);
        }
    }
    let msg = h.message();
    assert!(
        msg.starts_with("exported ") && msg.ends_with(".png"),
        "{msg}"
    );
    let path = PathBuf::from(msg.trim_start_matches("exported "));
    assert!(path.exists());
    let jobs = jobs.lock().unwrap();
    assert_eq!(jobs[0].kind, "encoders");
    let t = &jobs[0].columns.iter().find(|(n, _)| n == "t_s").unwrap().1;
    assert!(t.len() >= 10);
    assert_eq!(h.app.state.message.as_ref().unwrap().level, Level::Ok);
}

#[test]
fn real_png_export_of_the_encoders() {
    let dir = tempfile::tempdir().unwrap();
    let mut h = Harness::with(
        fake_factory(3),
        Some(ballstriker::tui::feeds::export::png_exporter()),
    );
    h.pump_n(50);
    let path = dir.path().join("enc.png");
    let job = ballstriker::tui::app::export::job_for(&h.app.state, path.clone()).unwrap();
    let out = (ballstriker::tui::feeds::export::png_exporter())(&job).unwrap();
    assert_eq!(out, path);
    let bytes = std::fs::read(&path).unwrap();
    assert_eq!(&bytes[1..4], b"PNG");
    h.keys("p");
}

#[test]
fn every_pane_survives_every_size() {
    let mut h = Harness::with(fake_factory(3), None);
    h.arm();
    h.keys("3r");
    h.pump_n(5);
    feed_vision(&mut h);
    h.app.apply(Action::FocusPane(PaneId::Strike));
    h.arm();
    h.keys("l");
    h.pump();
    let sizes = [
        (1, 1),
        (2, 1),
        (1, 3),
        (5, 2),
        (20, 5),
        (30, 8),
        (40, 10),
        (60, 15),
        (80, 24),
        (99, 30),
        (100, 30),
        (120, 40),
        (200, 60),
        (255, 4),
        (3, 120),
    ];
    let themes: Vec<Theme> = ["dark", "light", "mono"]
        .iter()
        .map(|n| Theme::builtin(n).unwrap())
        .collect();
    for pane in PaneId::ALL {
        h.app.apply(Action::FocusPane(pane));
        for overlay in 0..4 {
            h.app.state.help = overlay == 1;
            h.app.state.confirm = (overlay == 2).then_some(Confirm::Quit);
            if overlay == 3 {
                h.app.apply(Action::Edit);
                if h.app.state.input.is_none() {
                    h.app.apply(Action::BeginSetPoint);
                }
            } else {
                h.app.state.input = None;
            }
            for (w, ht) in sizes {
                for t in &themes {
                    let screen = render_state(&h.app, t, w, ht);
                    assert_eq!(screen.lines().count(), ht as usize);
                }
            }
        }
    }
    // The status bar keeps the e-stop hint even at 20 columns.
    h.app.state.help = false;
    h.app.state.confirm = None;
    h.app.state.input = None;
    let tiny = render_state(&h.app, &themes[0], 30, 5);
    assert!(tiny.contains("ARMED") && tiny.contains("E-STOP"), "{tiny}");
    let line = render_state(&h.app, &themes[0], 30, 2);
    assert!(
        line.starts_with(" ARMED"),
        "too small for panes: the status line\n{line}"
    );
}

#[test]
fn worker_stops_the_sweep_on_estop() {
    let mut h = Harness::with(fake_factory(100), None);
    h.keys("3");
    h.arm();
    h.keys("r");
    h.pump_n(2);
    h.keys(" ");
    h.pump_n(2);
    let st = h.app.state.friction.status.clone().unwrap();
    assert_eq!(st.phase, SweepPhase::Cancelled, "{st:?}");
    assert!(h.app.state.estop_latched());
    // A trip from the rig itself is shown with its reason.
    h.telemetry
        .send(Telemetry::Trip(Trip {
            reason: TripReason::VelocityLimit,
            axis: Some(AxisId::Tilt),
            t_s: 1.0,
            value: 800.0,
        }))
        .unwrap();
    h.pump();
    assert!(
        h.message().contains("velocity limit on tilt"),
        "{}",
        h.message()
    );
    // It says how to recover, in words.
    assert!(
        h.message()
            .contains("R clears, A arms; the axis was driven too fast"),
        "{}",
        h.message()
    );
    h.telemetry
        .send(Telemetry::Trip(Trip {
            reason: TripReason::PositionLimit,
            axis: Some(AxisId::Pan),
            t_s: 2.0,
            value: 148.7,
        }))
        .unwrap();
    h.pump();
    assert!(h.message().contains("h on Encoders"), "{}", h.message());
}

/// The built-in copy is never edited: the first save makes the rig's own
/// profile (in the rig profiles folder), and says so with the old and new
/// values.
#[test]
fn a_save_from_the_embedded_profile_makes_the_rigs_own_profile() {
    let rigs = tempfile::tempdir().unwrap();
    // This test's own process (nextest runs each test in its own).
    std::env::set_var("BALLSTRIKER_RIG_PROFILES", rigs.path());
    let loaded = profile::parse(profile::EMBEDDED_DEFAULT, "<embedded>").unwrap();
    let (req_tx, _req_rx) = unbounded();
    let (up_tx, _up_rx) = unbounded();
    let mut app = App::new(
        State::new(&loaded, "fake"),
        req_tx,
        up_tx,
        lqg_designer(),
        recording_exporter(Arc::default()),
        PathBuf::from("."),
    );
    app.apply(Action::FocusPane(PaneId::Gains));
    app.apply(Action::Edit);
    app.apply(Action::InputChar('1'));
    app.apply(Action::InputCommit);
    app.apply(Action::ApplyGains);
    app.apply(Action::SaveGains);
    app.apply(Action::Confirm(true));
    let msg = app.state.message.unwrap().text;
    let own = rigs.path().join("rpi-2006.toml");
    assert!(msg.contains(&own.display().to_string()), "{msg}");
    assert!(
        msg.contains("→") && msg.contains("made from <embedded>"),
        "{msg}"
    );
    let text = std::fs::read_to_string(&own).unwrap();
    assert!(
        text.contains("# [measured] gains set in the console"),
        "{text}"
    );
    // A profile name resolves to the rig's own profile from then on.
    let again = profile::load("rpi-2006", &[]).unwrap();
    assert_eq!(again.path.as_deref(), Some(own.as_path()));
}

/// The simulated rig in simulated time, advanced a slice per `run_for` call
/// whatever the caller asks, so the worker's non-blocking `step` drives it.
struct SteppedSim(ballstriker::sim::rig::SimRig);

impl Rig for SteppedSim {
    fn name(&self) -> String {
        self.0.name()
    }
    fn is_realtime(&self) -> bool {
        false
    }
    fn send(&self, cmd: Command) -> Result<(), RigError> {
        self.0.send(cmd)
    }
    fn telemetry(&self) -> &Receiver<Telemetry> {
        self.0.telemetry()
    }
    fn run_for(&mut self, _dt_s: f64) -> Result<Vec<Telemetry>, RigError> {
        self.0.run_for(0.05)
    }
    fn health(&self) -> Health {
        self.0.health()
    }
    fn now_s(&self) -> f64 {
        self.0.now_s()
    }
}

#[test]
fn real_sweep_on_the_simulated_rig_fits_the_profiles_friction() {
    use ballstriker::sim::rig::{SimOptions, SimRig};
    let dir = tempfile::tempdir().unwrap();
    let loaded = loaded_in(dir.path());
    let rig = SimRig::new(&loaded.profile, SimOptions::simulated(3)).unwrap();
    let (req_tx, req_rx) = unbounded();
    let (up_tx, up_rx) = unbounded();
    let mut worker = RigWorker::new(
        Box::new(SteppedSim(rig)),
        up_tx.clone(),
        ballstriker::tui::feeds::sweep::ident_factory(),
    );
    let mut app = App::new(
        State::new(&loaded, "sim"),
        req_tx,
        up_tx,
        lqg_designer(),
        recording_exporter(Arc::default()),
        dir.path().to_path_buf(),
    );
    let pump = |app: &mut App, worker: &mut RigWorker| {
        assert!(worker.step(&req_rx));
        while let Ok(u) = up_rx.try_recv() {
            app.ingest(u);
        }
    };
    app.apply(Action::Arm);
    pump(&mut app, &mut worker);
    assert!(app.state.status.armed);
    app.apply(Action::FocusPane(PaneId::Friction));
    // A short plan: three voltages each way.
    app.state.friction.v_min_v = 4.0;
    app.state.friction.v_max_v = 8.0;
    app.state.friction.steps = 3;
    app.apply(Action::StartSweep);
    let mut rig_s = 0.0;
    while app.state.friction.running() && rig_s < 120.0 {
        pump(&mut app, &mut worker);
        rig_s += 0.05;
    }
    let st = app.state.friction.status.clone().unwrap();
    assert_eq!(st.phase, SweepPhase::Done, "{st:?} after {rig_s} s");
    assert!(rig_s > 5.0, "a sweep takes rig time: {rig_s} s");
    eprintln!(
        "sweep took {rig_s:.2} s of rig time; fit {:?}",
        app.state.friction.fit
    );
    assert_eq!(app.state.friction.points.len(), 6);
    let fit = app.state.friction.fit.clone().unwrap();
    let pos = fit.positive.unwrap();
    let p = &loaded.profile.pan.friction;
    assert!(
        (pos.coulomb_nm - p.coulomb_positive_nm).abs() < 0.03,
        "{pos:?} vs {p:?}"
    );
    assert!(pos.r_squared > 0.9, "{pos:?}");
    let screen = render_state(&app, &Theme::builtin("dark").unwrap(), 120, 40);
    assert!(screen.contains("done 100 %"), "{screen}");
}

#[test]
fn theme_files_load_and_malformed_ones_name_file_line_and_key() {
    let dir = tempfile::tempdir().unwrap();
    let good = dir.path().join("custom.toml");
    let mut text = ballstriker::tui::theme::BUILTIN[0]
        .1
        .replace("name = \"dark\"", "name = \"custom\"");
    std::fs::write(&good, &text).unwrap();
    let t = Theme::load(good.to_str().unwrap()).unwrap();
    assert_eq!(t.name, "custom");
    // A bad colour: the error names the file, the line and the key.
    text = text.replace("tilt = \"#f0883e\"", "tilt = \"#f0883\"");
    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, &text).unwrap();
    let line = text.lines().position(|l| l.starts_with("tilt =")).unwrap() + 1;
    let err = Theme::load(bad.to_str().unwrap()).unwrap_err().to_string();
    assert!(
        err.starts_with(&format!("{}:{line}: style.tilt:", bad.display())),
        "{err}"
    );
    assert!(err.contains("#rrggbb"), "{err}");
    // A missing file, an unknown name.
    let err = Theme::load("/no/such/theme.toml").unwrap_err().to_string();
    assert!(err.contains("no such file"), "{err}");
    let err = Theme::load("neon").unwrap_err().to_string();
    assert!(err.contains("dark, light, mono"), "{err}");
    // Every built-in theme has every key and survives the 256-colour fallback.
    for name in ["dark", "light", "mono"] {
        let t = Theme::builtin(name)
            .unwrap()
            .for_depth(ballstriker::tui::theme::ColorDepth::Ansi256);
        assert!(!matches!(t.base.fg, Some(ratatui::style::Color::Rgb(..))));
    }
}

/// A rig whose loop dies: its `run_for` panics.
struct PanickingRig(FakeRig);

impl Rig for PanickingRig {
    fn name(&self) -> String {
        "doomed".into()
    }
    fn is_realtime(&self) -> bool {
        true
    }
    fn send(&self, cmd: Command) -> Result<(), RigError> {
        self.0.send(cmd)
    }
    fn telemetry(&self) -> &Receiver<Telemetry> {
        self.0.telemetry()
    }
    fn run_for(&mut self, _dt_s: f64) -> Result<Vec<Telemetry>, RigError> {
        panic!("simulated failure inside the rig");
    }
    fn health(&self) -> Health {
        self.0.health()
    }
}

#[test]
fn a_dead_rig_worker_is_reported_not_hidden() {
    let (rig, _sent, _tx) = FakeRig::new();
    let (req_tx, req_rx) = unbounded();
    let (up_tx, up_rx) = unbounded();
    let worker = RigWorker::new(Box::new(PanickingRig(rig)), up_tx, fake_factory(3));
    let handle = worker.spawn(req_rx).unwrap();
    assert!(handle.join().is_err(), "the worker thread panicked");
    let gone = up_rx
        .try_iter()
        .find_map(|u| match u {
            Update::RigGone(why) => Some(why),
            _ => None,
        })
        .expect("a RigGone update");
    assert!(gone.contains("internal error"), "{gone}");
    let dir = tempfile::tempdir().unwrap();
    let loaded = loaded_in(dir.path());
    let (jobs_tx, _jobs_rx) = unbounded();
    let mut app = App::new(
        State::new(&loaded, "doomed"),
        req_tx,
        jobs_tx,
        lqg_designer(),
        recording_exporter(Arc::default()),
        dir.path().to_path_buf(),
    );
    app.ingest(Update::RigGone(gone));
    let screen = render_state(&app, &Theme::builtin("dark").unwrap(), 120, 40);
    assert!(screen.contains("LOST"), "{screen}");
    app.apply(Action::Arm);
    assert!(app.state.message.unwrap().text.contains("stopped"));
}

mod random_sessions {
    use super::*;
    use proptest::prelude::*;

    fn key_strategy() -> impl Strategy<Value = KeyCode> {
        prop_oneof![
            proptest::sample::select(
                "0123456789.-+=eAaDdRrsStTlLjkcCpzxiu?q!<> nyE"
                    .chars()
                    .collect::<Vec<_>>()
            )
            .prop_map(KeyCode::Char),
            Just(KeyCode::Enter),
            Just(KeyCode::Esc),
            Just(KeyCode::Tab),
            Just(KeyCode::BackTab),
            Just(KeyCode::Backspace),
            Just(KeyCode::Up),
            Just(KeyCode::Down),
        ]
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

        /// Any key sequence, any terminal size: no panic, and the e-stop is
        /// always one key away.
        #[test]
        fn any_keys_any_size(
            keys in proptest::collection::vec(key_strategy(), 0..60),
            w in 1u16..220,
            h in 1u16..70,
        ) {
            let mut harness = Harness::with(fake_factory(3), None);
            for (i, k) in keys.iter().enumerate() {
                harness.press(*k);
                if i % 5 == 0 {
                    harness.pump();
                }
                if harness.app.state.quit {
                    break;
                }
            }
            let screen = harness.render(w, h);
            prop_assert_eq!(screen.lines().count(), h as usize);
            harness.clear_sent();
            harness.press(KeyCode::Char(' '));
            harness.pump();
            prop_assert!(harness.sent().contains(&Command::EStop) || harness.app.state.quit);
        }
    }
}

#[test]
fn cli_refuses_bad_console_options_with_one_line() {
    use assert_cmd::Command as Cmd;
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, "name = \"x\"\n[style]\nbase = \"#zz0000\"\n").unwrap();
    let out = Cmd::cargo_bin("ballstriker")
        .unwrap()
        .args(["tui", "--theme", bad.to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("bad.toml:3: style.base:"), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    for (args, needle) in [
        (vec!["tui", "--fps", "0"], "--fps must be between 1 and 60"),
        (vec!["tui", "--rig", "bogus"], "expected sim or serial:PATH"),
        (vec!["tui", "--json"], "interactive"),
        // No terminal on stdout here: said plainly, nothing drawn.
        (vec!["tui", "--no-log"], "needs a terminal"),
    ] {
        let out = Cmd::cargo_bin("ballstriker")
            .unwrap()
            .args(&args)
            .current_dir(dir.path())
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(needle), "{args:?}: {err}");
        assert!(out.stdout.is_empty(), "{args:?}");
    }
}

/// The series a figure draws: each series' label and points, panel by panel.
fn figure_series(fig: &ballstriker::export::plots::Figure) -> Vec<(String, Vec<f64>, Vec<f64>)> {
    fig.panels
        .iter()
        .flat_map(|p| &p.series)
        .map(|s| (s.label.clone(), s.x.to_vec(), s.y.to_vec()))
        .collect()
}

#[test]
fn friction_export_from_the_console_draws_what_the_cli_draws() {
    use ballstriker::export::plots::{build_figure, render_rgb, Caption};
    use ballstriker::export::runlog::RunData;
    // The CLI's sweep, plot and run log.
    let logs = tempfile::tempdir().unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_ballstriker"))
        .args(["--world", "exact", "--seed", "2", "ident", "friction"])
        .args(["--axis", "pan", "--voltages", "2,4,6,8", "--drop-flagged"])
        .env("BALLSTRIKER_LOGS", logs.path())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let dir = std::fs::read_dir(logs.path())
        .unwrap()
        .next()
        .unwrap()
        .unwrap()
        .path();
    let run = RunData::load(&dir).unwrap();
    let cli = build_figure("friction", &run.series(), &run.manifest.result).unwrap();
    // The same points as the console's sweep reports them, and its fit.
    let col = |n: &str| {
        run.series()
            .iter()
            .find(|(c, _)| *c == n)
            .unwrap()
            .1
            .to_vec()
    };
    let (v, tq, w, steady) = (
        col("voltage_v"),
        col("torque_nm"),
        col("velocity_rad_s"),
        col("steady"),
    );
    let (t, win, inertial, gravity) = (
        col("t_s"),
        col("window_s"),
        col("inertial_nm"),
        col("gravity_nm"),
    );
    let points: Vec<SweepPoint> = (0..v.len())
        .map(|i| {
            let mut p = SweepPoint::measured(v[i], w[i], tq[i]);
            if steady[i] == 0.0 {
                p.flags.push(ballstriker::ident::fit::Flag::NotSteady);
            }
            (p.t_s, p.window_s, p.inertial_nm, p.gravity_nm) =
                (t[i], win[i], inertial[i], gravity[i]);
            p
        })
        .collect();
    assert!(
        points.iter().filter(|p| !p.flags.is_empty()).count() >= 4,
        "the case of the issue: most points not steady (informational flags)"
    );
    let r = &run.manifest.result;
    let dir_fit = |k: &str| DirectionFit {
        coulomb_nm: r[k]["coulomb_nm"].as_f64().unwrap(),
        viscous_nm_s_per_rad: r[k]["viscous_nm_s_per_rad"].as_f64().unwrap(),
        r_squared: r[k]["r_squared"].as_f64().unwrap(),
        coulomb_ci95_nm: 0.0,
        viscous_ci95_nm_s_per_rad: 0.0,
    };
    let fitted: Vec<bool> = r["fitted"]
        .as_array()
        .unwrap()
        .iter()
        .map(|u| u.as_u64() == Some(1))
        .collect();
    assert!(
        fitted.contains(&false),
        "a stiction point is left out: {fitted:?}"
    );
    let breakaway = [
        r["breakaway_voltage_v"]["positive"].as_f64(),
        r["breakaway_voltage_v"]["negative"].as_f64(),
    ];
    let mut h = Harness::new();
    h.keys("3");
    h.app.ingest(Update::SweepPoints(points));
    h.app
        .ingest(Update::Sweep(ballstriker::tui::feeds::sweep::SweepStatus {
            phase: SweepPhase::Done,
            axis: Some(AxisId::Pan),
            progress: 1.0,
            label: String::new(),
            breakaway_v: breakaway,
            fit: Some(FrictionFit {
                axis: AxisId::Pan,
                positive: Some(dir_fit("positive")),
                negative: Some(dir_fit("negative")),
                note: None,
                breakaway_v: breakaway,
                fitted: Some(fitted),
            }),
            message: None,
        }));
    // The console's caption names its session's run as the CLI's names its run.
    let no_log = ballstriker::tui::app::export::job_for(&h.app.state, "f.png".into()).unwrap();
    let text = no_log.caption.text();
    assert!(
        text.starts_with("profile rpi-2006 (")
            && text.contains("  ·  rig fake  ·  pan model, tilt model  ·  20")
            && text.contains("UTC")
            && text.contains(" pan_kp=2 "),
        "{text}"
    );
    h.app.state.status.run = Some(ballstriker::tui::state::RunRef {
        id: run.manifest.id.clone(),
        start: run.manifest.start.clone(),
    });
    let job = ballstriker::tui::app::export::job_for(&h.app.state, "f.png".into()).unwrap();
    // The same run named the same way (the console adds its rig and
    // controllers, which this fake rig's session has and the CLI's run not).
    let cli_caption = Caption::from_manifest(&run.manifest);
    for (a, b) in [
        (&job.caption.profile_name, &cli_caption.profile_name),
        (&job.caption.date, &cli_caption.date),
        (&job.caption.run_id, &cli_caption.run_id),
    ] {
        assert_eq!(a, b);
    }
    assert_eq!(job.caption.gains, cli_caption.gains);
    let cols: Vec<(&str, &[f64])> = job
        .columns
        .iter()
        .map(|(n, v)| (n.as_str(), v.as_slice()))
        .collect();
    let console = build_figure(&job.kind, &cols, &job.result).unwrap();
    let (a, b) = (figure_series(&cli), figure_series(&console));
    assert_eq!(a.len(), b.len(), "{a:?}\n{b:?}");
    for (sa, sb) in a.iter().zip(&b) {
        assert_eq!(sa, sb, "series differ");
    }
    assert!(
        a.iter().any(|(l, ..)| l.starts_with("fit ω > 0")) && a[0].0.starts_with("samples ("),
        "{a:?}"
    );
    // And the pixels: the same PNG.
    let caption = Caption::from_manifest(&run.manifest);
    let (px_cli, _) = render_rgb("friction", &run.series(), r, &caption, (800, 500)).unwrap();
    let (px_console, _) = render_rgb(&job.kind, &cols, &job.result, &caption, (800, 500)).unwrap();
    assert!(px_cli == px_console, "the rendered plots differ");
    // The pane shows the same split: the fitted points, the left-out ones apart.
    let screen = h.render(120, 40);
    assert!(screen.contains("not fitted"), "{screen}");
}

#[test]
fn the_status_bar_leaves_fields_out_whole_and_says_idle_when_disarmed() {
    let mut h = Harness::new();
    h.app.state.status.log_path = Some(PathBuf::from(
        "/home/technician/ballstriker/logs/20261216-104000-console-3e406884",
    ));
    h.app.state.status.health.servo_rate_hz = 1000.0;
    h.app.state.status.health.overruns = 3;
    let last = |h: &Harness, w: u16| h.render(w, 24).lines().last().unwrap().to_string();
    // Disarmed: the loop measures no rate or jitter, so it says so.
    let wide = last(&h, 200);
    assert!(
        wide.contains("servo idle") && !wide.contains(" Hz"),
        "{wide}"
    );
    h.arm();
    h.app.state.status.health.armed = true;
    h.app.state.status.health.servo_rate_hz = 1000.0;
    let wide = last(&h, 255);
    for want in [
        "ARMED",
        "E-STOP",
        "servo 1000 Hz",
        "profile rpi-2006",
        // Overruns said as what they are.
        "late periods 3 lost samples 0",
        " t 0 s",
        "logs/20261216-104000-console-3e406884 ",
    ] {
        assert!(
            wide.contains(want),
            "{want} missing at 200 columns:\n{wide}"
        );
    }
    for w in [80u16, 120] {
        let line = last(&h, w);
        assert!(line.contains("ARMED") && line.contains("E-STOP"), "{line}");
        // Every field shown is whole: the log's folder name, the profile's
        // name, the servo's figures.
        if line.contains(" log ") || line.contains("20261216") {
            assert!(
                line.contains("20261216-104000-console-3e406884 "),
                "{w}:\n{line}"
            );
        }
        if line.contains("rpi") {
            assert!(line.contains(" rpi-2006 "), "{w}:\n{line}");
        }
        // " Hz" with its space: the servo field, not a temp folder name.
        if line.contains(" Hz") {
            assert!(
                line.contains("p99 ") && line.trim_end().ends_with(|c: char| c != '│'),
                "{w}:\n{line}"
            );
        }
        let width = line.chars().count();
        assert_eq!(width, w as usize);
        // What fitted is the most important: the profile before the clock and log.
        assert!(
            line.contains("rpi-2006"),
            "{w}: the profile is dropped late:\n{line}"
        );
    }
}

/// The rows of the box whose top border carries `title` (borders included).
fn box_rows(screen: &str, title: &str) -> Option<usize> {
    let rows: Vec<Vec<char>> = screen.lines().map(|l| l.chars().collect()).collect();
    let (top, line) = screen
        .lines()
        .enumerate()
        .find(|(_, l)| l.contains(title))?;
    let at = line.find(title)?;
    let col = line[..at]
        .chars()
        .collect::<Vec<_>>()
        .iter()
        .rposition(|c| *c == '┌')?;
    let bottom = (top + 1..rows.len()).find(|&r| rows[r].get(col) == Some(&'└'))?;
    Some(bottom - top + 1)
}

#[test]
fn at_80x24_each_panes_chart_keeps_half_the_body() {
    let (w, ht) = (80u16, 24u16);
    let half_body = (ht as usize - 3).div_ceil(2);
    let mut h = Harness::with(fake_factory(12), None);
    // Friction: during the sweep, and once the fit table has grown.
    h.keys("3");
    h.arm();
    h.keys("r");
    h.pump_n(3);
    assert!(h.app.state.friction.running());
    let chart = "torque (N·m) vs velocity";
    let screen = h.render(w, ht);
    let rows = box_rows(&screen, chart).unwrap_or(0);
    assert!(rows >= half_body, "{rows} rows during the sweep:\n{screen}");
    h.pump_n(12);
    assert!(h.app.state.friction.fit.is_some());
    let screen = h.render(w, ht);
    let rows = box_rows(&screen, chart).unwrap_or(0);
    assert!(rows >= half_body, "{rows} rows with the fit:\n{screen}");
    assert!(screen.contains("Fc 0.13±"), "the fit in short:\n{screen}");
    assert!(
        screen.contains("sweep pan"),
        "the plan on one line:\n{screen}"
    );
    // Vision: the track chart, and a preview of several rows.
    feed_vision(&mut h);
    h.keys("2");
    let screen = h.render(w, ht);
    let rows = box_rows(&screen, "track: height").unwrap_or(0);
    assert!(rows >= half_body, "{rows} rows of track:\n{screen}");
    let preview = box_rows(&screen, "thresholded frame").unwrap_or(0);
    assert!(preview >= 5, "{preview} rows of preview:\n{screen}");
    assert!(screen.contains("321 frames at 30 fps"), "{screen}");
    // Encoders: its charts share the body.
    h.keys("1");
    let screen = h.render(w, ht);
    let rows = box_rows(&screen, "position (rad)").unwrap_or(0)
        + box_rows(&screen, "velocity (rad/s)").unwrap_or(0);
    assert!(rows >= half_body, "{rows} rows of charts:\n{screen}");
}

/// Bytes a real crossterm backend writes per second on `pane` at 120×40,
/// 20 redraws a second with 1 kHz samples streaming (a 0.5 Hz sine on the pan).
fn terminal_bytes_per_s(pane: PaneId) -> f64 {
    use ratatui::backend::CrosstermBackend;
    let loaded = profile::parse(profile::EMBEDDED_DEFAULT, "<embedded>").unwrap();
    let mut state = State::new(&loaded, "simulated (wall clock)");
    state.pane = pane;
    state.status.armed = true;
    let sample = |t: f64| {
        let w = std::f64::consts::TAU * 0.5;
        Sample {
            t_s: t,
            counts: [0, 0],
            position_rad: [0.5 * (w * t).sin(), 0.78 + 0.01 * (3.0 * t).cos()],
            velocity_est_rad_s: [0.5 * w * (w * t).cos(), -0.03 * (3.0 * t).sin()],
            reference_rad: [0.5 * (w * t).sin(), 0.785],
            reference_velocity_rad_s: [0.5 * w * (w * t).cos(), 0.0],
            torque_nm: [0.1 * (w * t).cos(), 0.3],
            voltage_v: [1.0, 4.0],
            mode: [AxisMode::Track, AxisMode::Hold],
            armed: true,
            tripped: false,
        }
    };
    let push = |state: &mut State, k: &mut u64, n: u64| {
        for _ in 0..n {
            state.encoders.series.push(&sample(*k as f64 * 0.001));
            *k += 1;
        }
    };
    let mut k = 0u64;
    push(&mut state, &mut k, 20_000);
    let theme = Theme::builtin("dark").unwrap();
    let keymap = ballstriker::tui::keymap::Keymap::default();
    /// Counts the bytes written.
    struct Counting(Arc<Mutex<usize>>);
    impl std::io::Write for Counting {
        fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
            *self.0.lock().unwrap() += buf.len();
            Ok(buf.len())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }
    let written = Arc::new(Mutex::new(0usize));
    let mut term = Terminal::new(CrosstermBackend::new(Counting(written.clone()))).unwrap();
    term.resize(ratatui::layout::Rect::new(0, 0, 120, 40))
        .unwrap();
    term.draw(|f| ui::draw(f, &state, &theme, &keymap)).unwrap();
    let start = *written.lock().unwrap();
    // 10 s of rig time, a frame every 50 ms.
    for _ in 0..200 {
        push(&mut state, &mut k, 50);
        state.status.rig_t_s = k as f64 * 0.001;
        term.draw(|f| ui::draw(f, &state, &theme, &keymap)).unwrap();
    }
    let end = *written.lock().unwrap();
    (end - start) as f64 / 10.0
}

#[test]
fn the_busiest_pane_writes_at_most_20_kb_a_second() {
    for pane in PaneId::ALL {
        let bytes = terminal_bytes_per_s(pane);
        eprintln!("{}: {bytes:.0} B/s at 120x40, 20 frames/s", pane.slug());
        assert!(
            bytes <= 20_000.0,
            "{}: {bytes:.0} B/s at 120x40 and 20 frames/s",
            pane.slug()
        );
    }
}

/// A rig worker over the exact world's simulated rig (stepped, `seed`)
/// with the console's simulated strikes, and the channels the app talks
/// to it through: (worker, requests in, requests out, updates in, updates out).
fn sim_strike_worker(
    loaded: &LoadedProfile,
    seed: u64,
) -> (
    RigWorker,
    Sender<Request>,
    Receiver<Request>,
    Sender<Update>,
    Receiver<Update>,
) {
    use ballstriker::sim::rig::{SimOptions, SimRig};
    use ballstriker::sim::world::World;
    let p = loaded.profile.clone();
    let world = Arc::new(World::exact(&p));
    let rig = SimRig::with_world(&p, &world, SimOptions::simulated(seed)).unwrap();
    let (flights, truth) = (rig.flights(), rig.truth_events());
    let (req_tx, req_rx) = unbounded();
    let (up_tx, up_rx) = unbounded();
    let mut worker = RigWorker::new(
        Box::new(SteppedSim(rig)),
        up_tx.clone(),
        ballstriker::tui::feeds::sweep::ident_factory(),
    );
    worker.strikes(ballstriker::sim::console::sim_factory(
        p, world, seed, flights, truth,
    ));
    (worker, req_tx, req_rx, up_tx, up_rx)
}

#[test]
fn strike_from_the_console_runs_the_sequence_and_keeps_its_history() {
    let dir = tempfile::tempdir().unwrap();
    let loaded = loaded_in(dir.path());
    let (mut worker, req_tx, req_rx, up_tx, up_rx) = sim_strike_worker(&loaded, 2);
    let jobs = Arc::new(Mutex::new(Vec::new()));
    let mut app = App::new(
        State::new(&loaded, "sim"),
        req_tx,
        up_tx,
        lqg_designer(),
        recording_exporter(jobs.clone()),
        dir.path().to_path_buf(),
    );
    let pump = |app: &mut App, worker: &mut RigWorker| {
        assert!(worker.step(&req_rx));
        while let Ok(u) = up_rx.try_recv() {
            app.ingest(u);
        }
    };
    pump(&mut app, &mut worker);
    app.apply(Action::FocusPane(PaneId::Strike));
    // The face is not at the strike's angle yet: S asks first.
    app.apply(Action::Strike);
    assert_eq!(app.state.confirm, Some(Confirm::Strike));
    app.apply(Action::Confirm(true));
    let mut rig_s = 0.0;
    let mut states = Vec::new();
    loop {
        pump(&mut app, &mut worker);
        rig_s += 0.05;
        if let Some(u) = &app.state.strike.strikes.live {
            if states.last() != Some(&u.state) {
                states.push(u.state);
            }
            if u.finished {
                break;
            }
        }
        assert!(rig_s < 30.0, "no end to the strike: {states:?}");
    }
    let h = &app.state.strike.strikes.history;
    assert_eq!(h.len(), 1, "{states:?}");
    let r = &h[0];
    assert_eq!(r.abort_reason, None, "{r:?}");
    assert!(r.hit, "{r:?}");
    use ballstriker::strike::sequence::StrikeState as S;
    for s in [S::Tracking, S::Swinging, S::Done] {
        assert!(states.contains(&s), "{s:?} not seen in {states:?}");
    }
    // The correction was learned from it, and shows.
    assert_eq!(app.state.strike.strikes.feedback.strikes_learned, 1);
    let screen = render_state(&app, &Theme::builtin("dark").unwrap(), 120, 40);
    assert!(screen.contains("learned"), "{screen}");
    assert!(screen.contains("strikes (e exports"), "{screen}");
    // Issue #27, item 6: no line of the pane is cut at any of the sizes;
    // the table has the target; the contact time has its milliseconds.
    for (w, hh) in [(80, 24), (120, 40), (200, 60)] {
        let screen = render_state(&app, &Theme::builtin("dark").unwrap(), w, hh);
        let flat: String = screen
            .lines()
            .map(|l| l.trim_matches(|c: char| c == '│' || c.is_whitespace()))
            .collect::<Vec<_>>()
            .join(" ");
        for needle in ["per cm unseen)", "z resets)", "target"] {
            assert!(
                flat.contains(needle),
                "{w}x{hh}: {needle} missing in\n{screen}"
            );
        }
        assert!(!flat.contains("±+"), "{w}x{hh}: {screen}");
        let t = r.predicted_strike_time_s.unwrap();
        assert!(
            flat.contains(&format!("contact at {t:.3} s")),
            "{w}x{hh}: {screen}"
        );
    }
    // e exports the strike history.
    app.apply(Action::Export);
    for _ in 0..50 {
        pump(&mut app, &mut worker);
        if !jobs.lock().unwrap().is_empty() {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let jobs = jobs.lock().unwrap();
    let job = jobs.last().unwrap();
    assert_eq!(job.kind, "strikes");
    // With each strike's face-squaring choice, for the scatter around the target.
    let col = |n: &str| {
        job.columns
            .iter()
            .find(|(c, _)| c == n)
            .map(|(_, v)| v.clone())
    };
    let square = col("met_square").expect("the face-squaring column");
    let plans = app.state.strike.strikes.history.iter().map(|r| r.plan);
    for (v, plan) in square.iter().zip(plans) {
        match plan {
            Some(p) => assert_eq!(*v, if p.met_square { 1.0 } else { 0.0 }),
            None => assert!(v.is_nan()),
        }
    }
    assert!(col("landing_m").is_some());
    // z forgets the correction.
    drop(jobs);
    app.apply(Action::ResetCorrections);
    assert_eq!(app.state.strike.strikes.feedback.strikes_learned, 0);
}

#[test]
fn the_estop_key_latches_the_rig_before_the_worker_serves_anything() {
    use ballstriker::sim::rig::{SimOptions, SimRig};
    let dir = tempfile::tempdir().unwrap();
    let loaded = loaded_in(dir.path());
    let mut rig = SimRig::new(&loaded.profile, SimOptions::simulated(5)).unwrap();
    let switch = rig
        .estop_switch()
        .expect("the simulated rig has an e-stop path");
    // No worker serves these requests: the e-stop must not need one.
    let (req_tx, req_rx) = unbounded();
    let (up_tx, _up_rx) = unbounded();
    let mut app = App::new(
        State::new(&loaded, "sim"),
        req_tx,
        up_tx,
        lqg_designer(),
        recording_exporter(Arc::default()),
        PathBuf::from("."),
    )
    .with_estop(Some(switch));
    for _ in 0..50 {
        app.apply(Action::Arm);
    }
    app.handle_key(&KeyEvent::new(KeyCode::Char(' '), KeyModifiers::NONE));
    let mut tripped = None;
    for _ in 0..5 {
        for t in rig.run_for(0.01).unwrap() {
            if let Telemetry::Trip(trip) = t {
                tripped = Some(trip);
            }
        }
    }
    let trip = tripped.expect("the rig latched its e-stop");
    assert_eq!(trip.reason, TripReason::EStop);
    // The worker is still told (to stop a sweep or strike), after what was queued.
    let queued: Vec<Request> = req_rx.try_iter().collect();
    assert_eq!(queued.last(), Some(&Request::Rig(Command::EStop)));
    assert!(queued.len() > 50, "{}", queued.len());
}

// The Strike pane's cameras and landing prompt through the app.
#[path = "strikes.rs"]
mod strikes;

/// The world effects that make an axis's rest depend on its history.
const STEP_WORLD_OFF: [&str; 4] = [
    "pan.friction.stribeck_velocity_rad_s",
    "tilt.friction.stribeck_velocity_rad_s",
    "pan.amplifier_time_constant_s",
    "tilt.amplifier_time_constant_s",
];

/// Issue #27, item 1: a step from Encoders (`t`) on the simulated rig shows
/// its figures in the pane, the previous step's beside it with the gains of
/// each, and they are `step --json`'s on the same rig, profile and seed (the
/// CLI's own run, through the binary) within the encoder's resolution.
#[test]
fn a_step_from_encoders_shows_the_figures_step_json_reports() {
    use ballstriker::sim::rig::{SimOptions, SimRig};
    use ballstriker::sim::world::World;
    let seed = 2u64;
    let dir = tempfile::tempdir().unwrap();
    let loaded = loaded_in(dir.path());
    // Stribeck friction and the amplifiers' lag make where an axis comes
    // to rest depend on its history, so the console's step and the CLI's
    // (which bring the axes to rest their own ways) would start from
    // different rests; the figures are compared on the world without them.
    let mut world = World::perturbed(&loaded, seed).unwrap();
    for key in STEP_WORLD_OFF {
        world = world.with_effect(key, 0.0).unwrap();
    }
    let rig = SimRig::with_world(&loaded.profile, &world, SimOptions::simulated(seed)).unwrap();
    let (req_tx, req_rx) = unbounded();
    let (up_tx, up_rx) = unbounded();
    let mut worker = RigWorker::new(
        Box::new(SteppedSim(rig)),
        up_tx.clone(),
        ballstriker::tui::feeds::sweep::ident_factory(),
    );
    let mut app = App::new(
        State::new(&loaded, "sim"),
        req_tx.clone(),
        up_tx,
        lqg_designer(),
        recording_exporter(Arc::default()),
        dir.path().to_path_buf(),
    );
    let pump = |app: &mut App, worker: &mut RigWorker, s: f64| {
        for _ in 0..(s / 0.05).round() as usize {
            assert!(worker.step(&req_rx));
            while let Ok(u) = up_rx.try_recv() {
                app.ingest(u);
            }
        }
    };
    app.apply(Action::Arm);
    pump(&mut app, &mut worker, 0.05);
    assert!(app.state.status.armed);
    // As `step` prepares: the tilt at its set point, the pan held at 0.
    for (axis, position_rad) in [
        (AxisId::Tilt, loaded.profile.control.tilt_setpoint_rad),
        (AxisId::Pan, 0.0),
    ] {
        req_tx
            .send(Request::Rig(Command::SetPoint { axis, position_rad }))
            .unwrap();
    }
    pump(&mut app, &mut worker, 2.5);
    // 0.1 → 0.2 → 0.5 rad steps, then `t`.
    app.apply(Action::StepSizeUp);
    app.apply(Action::StepSizeUp);
    app.apply(Action::Step(1.0));
    pump(&mut app, &mut worker, 3.2);
    let rec = app.state.encoders.steps.current.clone().expect("a step");
    assert!(rec.complete, "{rec:?}");
    assert_eq!(rec.target_rad, 0.5);
    let f = rec.figures.unwrap();
    let screen = render_state(&app, &Theme::builtin("dark").unwrap(), 200, 60);
    assert!(screen.contains("step pan"), "{screen}");
    assert!(screen.contains("MODEL kp"), "{screen}");
    assert!(
        screen.contains(&format!("overshoot {:.2} %", f.overshoot_pct)),
        "{screen}"
    );
    // The CLI's step on the same rig, profile and seed.
    let mut args: Vec<String> = [
        "step",
        "--axis",
        "pan",
        "--target-rad",
        "0.5",
        "--seed",
        &seed.to_string(),
    ]
    .map(String::from)
    .to_vec();
    for key in STEP_WORLD_OFF {
        args.extend(["--world-set".to_string(), format!("{key}=0")]);
    }
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let v = crate::support::run_json(&args);
    let count = std::f64::consts::TAU / 4096.0;
    let close = |a: Option<f64>, key: &str, tol: f64| {
        let b = v[key].as_f64();
        assert!(
            matches!((a, b), (Some(a), Some(b)) if (a - b).abs() <= tol),
            "{key}: console {a:?}, step --json {b:?}"
        );
    };
    // Times: within the time the axis takes to move a count near there.
    close(f.rise_time_s, "rise_time_s", 0.005);
    close(f.settling_time_s, "settling_time_s", 0.01);
    close(f.settling_2mrad_s, "settling_2mrad_s", 0.02);
    close(Some(f.overshoot_pct), "overshoot_pct", 100.0 * count / 0.5);
    close(
        Some(f.steady_state_error_rad),
        "steady_state_error_rad",
        count,
    );
    close(Some(f.peak_torque_nm), "peak_torque_nm", 0.01);
    // A second step, back: the first stays beside it, with its gains.
    app.apply(Action::Step(-1.0));
    pump(&mut app, &mut worker, 1.0);
    let prev = app.state.encoders.steps.previous.clone().expect("previous");
    assert_eq!(prev.target_rad, 0.5);
    for (w, h) in [(80, 24), (120, 40), (200, 60)] {
        let screen = render_state(&app, &Theme::builtin("dark").unwrap(), w, h);
        assert!(screen.contains("prev pan"), "{w}x{h}: {screen}");
        assert!(screen.contains("→0.000 rad"), "{w}x{h}: {screen}");
        assert!(screen.contains("→0.500 rad"), "{w}x{h}: {screen}");
    }
}

fn ctrl_press(h: &mut Harness, code: KeyCode) {
    h.app
        .handle_key(&KeyEvent::new(code, KeyModifiers::CONTROL));
}

/// Issue #27, items 2 and 3: paused, the arrows move a time cursor by a
/// sample (Ctrl by a tenth of the window); it reads every series holding
/// the previous sample; `a`/`b` mark A and B with the deltas; `w` shows the
/// window's statistics (A–B once both are set), the library's; all of it at
/// 80×24 and 200×60, and the keys are in `?`.
#[test]
fn cursor_marks_and_window_statistics_on_a_paused_chart() {
    let mut h = Harness::new();
    h.arm();
    h.pump_n(20);
    h.keys("t");
    h.pump_n(30);
    // Live: the cursor asks for a pause.
    h.press(KeyCode::Left);
    assert!(h.message().contains("pause"), "{}", h.message());
    assert!(h.app.state.encoders.cursor.is_none());
    h.keys("p");
    let e = &h.app.state.encoders;
    let latest = e.series.latest_t_s().unwrap();
    h.press(KeyCode::Left);
    h.press(KeyCode::Left);
    let c = h.app.state.encoders.cursor.unwrap();
    assert!((c.t_s - (latest - 0.02)).abs() < 1e-9, "{c:?} {latest}");
    // A zero-order hold: between samples the reading is the earlier one's.
    let e = &h.app.state.encoders;
    let (ts, v) = e.read_at(0, c.t_s + 0.004).unwrap();
    assert_eq!(ts, c.t_s);
    assert!((v[0] - 0.1).abs() < 1e-6, "{v:?}");
    h.keys("b");
    // Back across the step (at 0.1 s the window is 5 s: a tenth is 0.5 s).
    ctrl_press(&mut h, KeyCode::Left);
    let c = h.app.state.encoders.cursor.unwrap();
    assert!(c.t_s < latest - 0.3, "{c:?}");
    h.keys("a");
    let c = h.app.state.encoders.cursor.unwrap();
    let (a, b) = (c.a_s.unwrap(), c.b_s.unwrap());
    assert!(a < b);
    h.keys("w");
    let e = &h.app.state.encoders;
    assert_eq!(e.stats_span(), (a, b));
    let st = e.window_stats(0);
    // The same as the library on the same rows.
    let (_, cols) = e.series.columns(a, b);
    let pos = &cols[0][Channel::Position.index()];
    let lib = ballstriker::export::window::series_stats("pos", pos.iter().copied());
    assert_eq!(st[0], lib);
    assert!(
        st[0].peak_to_peak > 0.09,
        "the step is inside A–B: {:?}",
        st[0]
    );
    for (w, hh) in [(80, 24), (200, 60)] {
        let screen = h.render(w, hh);
        assert!(screen.contains("cursor "), "{w}x{hh}: {screen}");
        assert!(screen.contains("Δt "), "{w}x{hh}: {screen}");
        assert!(screen.contains("stats A–B"), "{w}x{hh}: {screen}");
        assert!(screen.contains("track err"), "{w}x{hh}: {screen}");
        assert!(screen.contains("p-p"), "{w}x{hh}: {screen}");
        // The header is packed to the width, not cut.
        assert!(screen.contains("samples not shown)"), "{w}x{hh}: {screen}");
    }
    h.keys("?");
    let help = h.render(200, 60);
    assert!(help.contains("mark A at the cursor"), "{help}");
    assert!(help.contains("time cursor back one sample"), "{help}");
    h.keys("?");
    // Live again: the cursor goes.
    h.keys("p");
    assert!(h.app.state.encoders.cursor.is_none());
}

/// Issue #27, item 4: `e` on Encoders exports the visible window, or A–B
/// once both marks are set: a PNG with the cursor and marks and the
/// window's statistics in its caption, and a CSV beside it of exactly the
/// rows plotted (read back with the project's CSV reader). The file names
/// say the kind and the local date and time.
#[test]
fn encoders_export_writes_the_window_or_a_to_b_as_png_and_csv() {
    let dir = tempfile::tempdir().unwrap();
    let mut h = Harness::with(
        fake_factory(3),
        Some(ballstriker::tui::feeds::export::png_exporter()),
    );
    h.arm();
    h.pump_n(30);
    h.keys("t");
    h.pump_n(30);
    h.keys("p");
    for _ in 0..5 {
        h.press(KeyCode::Left);
    }
    h.keys("b");
    for _ in 0..30 {
        h.press(KeyCode::Left);
    }
    h.keys("a");
    let c = h.app.state.encoders.cursor.unwrap();
    let (a, b) = (c.a_s.unwrap(), c.b_s.unwrap());
    let path = dir.path().join("enc.png");
    let job = ballstriker::tui::app::export::job_for(&h.app.state, path.clone()).unwrap();
    assert!(job.title.contains("A–B"), "{}", job.title);
    let footer = job.caption.text();
    assert!(footer.contains("rig fake"), "{footer}");
    assert!(footer.contains("pan model, tilt model"), "{footer}");
    assert!(footer.contains("profile rpi-2006 ("), "{footer}");
    assert_eq!(job.result["marks"].as_array().unwrap().len(), 3);
    assert!(
        job.caption
            .lines
            .iter()
            .any(|l| l.starts_with("pan track err: n 31")),
        "{:?}",
        job.caption.lines
    );
    (ballstriker::tui::feeds::export::png_exporter())(&job).unwrap();
    assert_eq!(&std::fs::read(&path).unwrap()[1..4], b"PNG");
    let csv = job.csv.clone().unwrap();
    assert_eq!(csv, dir.path().join("enc.csv"));
    let back = ballstriker::export::runlog::read_csv(&csv).unwrap();
    let (t, _) = h.app.state.encoders.series.columns(a, b);
    assert_eq!(back.values[0], t, "exactly the rows from A to B");
    assert_eq!(back.values[0].len(), 31);
    assert!(back.columns.contains(&"pan_ref_rad".to_string()));
    // Without both marks: the visible window.
    h.keys("m");
    let job =
        ballstriker::tui::app::export::job_for(&h.app.state, dir.path().join("w.png")).unwrap();
    let (t0, t1) = h.app.state.encoders.stats_span();
    let (t, _) = h.app.state.encoders.series.columns(t0, t1);
    assert_eq!(job.columns[0].1, t);
    // The key: a readable name, the PNG and its CSV in the export folder.
    h.keys("e");
    let name = h.message();
    assert!(name.contains("encoders-20"), "{name}");
    let stamp = ballstriker::tui::feeds::export::export_stamp();
    assert!(
        stamp.len() >= 19 && stamp.as_bytes()[4] == b'-' && stamp.as_bytes()[10] == b'_',
        "{stamp}"
    );
}

/// Issue #27, item 6: at 80×24 the `?` overlay cannot show every key: it
/// says where it is and scrolls with ↓ to the last global keys (A, D, R, e, q).
#[test]
fn help_scrolls_on_a_short_terminal() {
    let mut h = Harness::new();
    h.keys("?");
    let screen = h.render(80, 24);
    assert!(screen.contains("scroll"), "{screen}");
    assert!(screen.contains("Encoders — keys"), "{screen}");
    for _ in 0..40 {
        h.press(KeyCode::Down);
    }
    let screen = h.render(80, 24);
    for needle in [
        "arm the rig",
        "disarm the rig",
        "re-arm",
        "export this pane",
        "quit",
    ] {
        assert!(screen.contains(needle), "missing {needle} in\n{screen}");
    }
    // Every line of the overlay fits the width.
    assert!(!screen.contains("…"), "{screen}");
    // A tall terminal needs no scrolling.
    h.press(KeyCode::Esc);
    h.keys("?");
    let tall = h.render(200, 60);
    assert!(!tall.contains("PgDn scroll"), "{tall}");
    assert!(tall.contains("quit"), "{tall}");
}

/// Issue #27, item 6: Gains shows what each axis runs now: the model-based
/// controllers' designed gains, and the PID rows marked as presets while
/// the axes run their model-based controllers.
#[test]
fn gains_shows_the_active_controllers_parameters() {
    let mut h = Harness::new();
    h.keys("4");
    let p = &h.app.state.profile;
    let pan = ballstriker::control::tilt::design_pan(p);
    let screen = h.render(200, 60);
    assert!(screen.contains("running now:"), "{screen}");
    assert!(
        screen.contains(&format!(
            "model kp {}",
            ballstriker::tui::widgets::num(pan.kp_nm_per_rad, 4)
        )),
        "{screen}"
    );
    assert!(screen.contains("tilt PID*"), "{screen}");
    assert!(screen.contains("pan PID*"), "{screen}");
    // The pan on its PID: its rows are no longer a preset.
    h.keys("1c4");
    let screen = h.render(200, 60);
    assert!(screen.contains("PID: the table's rows"), "{screen}");
    assert!(!screen.contains("pan PID*"), "{screen}");
    assert!(screen.contains("tilt PID*"), "{screen}");
}
