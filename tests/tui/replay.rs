//! Session replay in the console: a recorded console session (written with
//! `RunLog` in the console's columns) played back through the rig worker and
//! the panes, driven by keys and read from a ratatui `TestBackend`; and the
//! command line's refusals of folders that cannot be played.

use ballstriker::export::runlog::{ManifestInfo, RunLog, RunStatus};
use ballstriker::profile::{self, LoadedProfile};
use ballstriker::rig::{AxisId, BallEvent, Rig, Trip, TripReason};
use ballstriker::tui::action::PaneId;
use ballstriker::tui::app::App;
use ballstriker::tui::feeds::export::{ExportJob, Exporter};
use ballstriker::tui::feeds::replay::{Pace, ReplayControl, ReplayRig};
use ballstriker::tui::feeds::rig::{Request, RigWorker, Update};
use ballstriker::tui::feeds::runlog::COLUMNS;
use ballstriker::tui::feeds::sweep::ident_factory;
use ballstriker::tui::panes::gains::lqg_designer;
use ballstriker::tui::series::Channel;
use ballstriker::tui::state::State;
use ballstriker::tui::theme::Theme;
use ballstriker::tui::ui;
use crossbeam_channel::{unbounded, Receiver};
use crossterm::event::{KeyCode, KeyEvent, KeyModifiers};
use ratatui::backend::TestBackend;
use ratatui::Terminal;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// The recording starts at this rig time.
const T0: f64 = 100.0;
/// Seconds recorded, at 100 Hz.
const LENGTH_S: f64 = 30.0;

/// A console session: the pan ramps at 0.1 rad/s from 0 (so its position
/// says where the playback is), the tilt holds 0.5 rad, the rig is armed from
/// 5 s to 20 s; a launch at 3 s crossing at 3.6 s, a refusal at 4 s, a tilt
/// trip at 10 s.
pub(super) fn record_session(logs: &Path) -> PathBuf {
    let mut log = RunLog::create(logs, "console", &COLUMNS, ManifestInfo::default()).unwrap();
    let n = (LENGTH_S * 100.0) as usize;
    for k in 0..=n {
        let e = k as f64 * 0.01;
        let armed = (5.0..20.0).contains(&e);
        log.row(&[
            T0 + e,
            0.1 * e,
            0.5,
            0.1,
            0.0,
            0.1 * e,
            0.5,
            if armed { 0.02 } else { 0.0 },
            0.0,
            0.0,
            0.0,
            f64::from(u8::from(armed)),
        ])
        .unwrap();
    }
    let trip = Trip {
        reason: TripReason::VelocityLimit,
        axis: Some(AxisId::Tilt),
        t_s: T0 + 10.0,
        value: 31.0,
    };
    let launched = BallEvent::Launched { t_s: T0 + 3.0 };
    log.set_extra(
        "events",
        serde_json::json!([
            {"ball": launched},
            {"refused": "arming while an e-stop is latched", "t_s": T0 + 4.0},
            {"trip": trip},
        ]),
    );
    log.finish(RunStatus::Completed).unwrap()
}

fn loaded_in(dir: &Path) -> LoadedProfile {
    let path = dir.join("rig.toml");
    std::fs::write(&path, profile::EMBEDDED_DEFAULT).unwrap();
    profile::load(path.to_str().unwrap(), &[]).unwrap()
}

/// The console over a replay, stepped by hand: every `pump` lets the rig
/// worker serve requests and play 0.1 s of wall time.
pub(super) struct Replayer {
    pub(super) app: App,
    worker: RigWorker,
    requests: Receiver<Request>,
    updates: Receiver<Update>,
    theme: Theme,
    dir: tempfile::TempDir,
}

const WALL_STEP_S: f64 = 0.1;

impl Replayer {
    pub(super) fn new() -> Self {
        let dir = tempfile::tempdir().unwrap();
        let session = record_session(&dir.path().join("logs"));
        Self::of(dir, &session)
    }

    /// A replay of the usual session whose exports go to `exporter`.
    pub(super) fn with_exporter(exporter: Exporter) -> Self {
        let dir = tempfile::tempdir().unwrap();
        let session = record_session(&dir.path().join("logs"));
        Self::of_with(dir, &session, exporter)
    }

    pub(super) fn of(dir: tempfile::TempDir, session: &Path) -> Self {
        let exporter: Exporter = Arc::new(|job: &ExportJob| Ok(job.path.clone()));
        Self::of_with(dir, session, exporter)
    }

    fn of_with(dir: tempfile::TempDir, session: &Path, exporter: Exporter) -> Self {
        let control = ReplayControl::load(session).unwrap();
        let rig = ReplayRig::new(control.clone(), Pace::Fixed(WALL_STEP_S));
        let name = rig.name();
        let (req_tx, req_rx) = unbounded();
        let (up_tx, up_rx) = unbounded();
        let mut worker = RigWorker::new(Box::new(rig), up_tx.clone(), ident_factory());
        worker.replay(control.clone());
        std::fs::create_dir_all(dir.path().join("exports")).unwrap();
        let app = App::new(
            State::new(&loaded_in(dir.path()), &name),
            req_tx,
            up_tx,
            lqg_designer(),
            exporter,
            dir.path().join("exports"),
        )
        .with_replay(control);
        Self {
            app,
            worker,
            requests: req_rx,
            updates: up_rx,
            theme: Theme::builtin("dark").unwrap(),
            dir,
        }
    }

    pub(super) fn pump(&mut self) {
        assert!(self.worker.step(&self.requests));
        while let Ok(u) = self.updates.try_recv() {
            self.app.ingest(u);
        }
    }

    /// Let the worker play without the console reading what it sent yet.
    fn step_worker(&mut self) {
        assert!(self.worker.step(&self.requests));
    }

    /// The pan readout the Encoders pane should show for the newest sample.
    fn pan_readout(&self) -> (f64, String) {
        let pan = self
            .app
            .state
            .encoders
            .series
            .latest(0, Channel::Position)
            .unwrap();
        (pan, format!("pan {pan:.4} rad"))
    }

    pub(super) fn pump_n(&mut self, n: usize) {
        for _ in 0..n {
            self.pump();
        }
    }

    pub(super) fn press(&mut self, code: KeyCode) {
        self.app
            .handle_key(&KeyEvent::new(code, KeyModifiers::NONE));
    }

    pub(super) fn keys(&mut self, s: &str) {
        for c in s.chars() {
            self.press(KeyCode::Char(c));
        }
    }

    fn position(&self) -> f64 {
        self.app.state.replay.as_ref().unwrap().position_s
    }

    fn speed(&self) -> f64 {
        self.app.state.replay.as_ref().unwrap().speed
    }

    pub(super) fn message(&self) -> String {
        self.app
            .state
            .message
            .as_ref()
            .map(|m| m.text.clone())
            .unwrap_or_default()
    }

    /// The charts' newest and oldest sample times, relative to the recording.
    fn chart_span(&self) -> (f64, f64) {
        let s = &self.app.state.encoders.series;
        let (t, cols) = s.columns(f64::NEG_INFINITY, f64::INFINITY);
        assert_eq!(cols[0][0].len(), t.len());
        (t[0] - T0, s.latest_t_s().unwrap() - T0)
    }

    pub(super) fn render(&self, w: u16, h: u16) -> String {
        let mut term = Terminal::new(TestBackend::new(w, h)).unwrap();
        term.draw(|f| ui::draw(f, &self.app.state, &self.theme, &self.app.keymap))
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

    fn status_bar(&self, w: u16, h: u16) -> String {
        self.render(w, h).lines().last().unwrap().to_string()
    }
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol
}

#[test]
fn plays_pauses_changes_speed_and_seeks_through_the_panes() {
    let mut r = Replayer::new();
    assert!(r.message().contains("replaying"), "{}", r.message());
    assert!(r.app.state.status.rig_name.starts_with("replay: "));
    r.pump_n(10);
    assert!(close(r.position(), 1.0, 1e-9), "{}", r.position());
    let (_, newest) = r.chart_span();
    assert!(close(newest, 1.0, 0.011), "{newest}");
    let screen = r.render(120, 40);
    let (pan, readout) = r.pan_readout();
    assert!(close(pan, 0.1, 0.0011), "{pan}");
    for needle in [
        "REPLAY 1.0/30.0 s ×1",
        " replay 2",
        "position (rad)",
        readout.as_str(),
    ] {
        assert!(screen.contains(needle), "missing {needle:?} in\n{screen}");
    }
    assert!(!screen.contains("PAUSED"), "{screen}");
    let wide = r.status_bar(250, 40);
    assert!(
        wide.contains("replay 2") && wide.contains("-console-") && wide.contains("log none"),
        "{wide}"
    );

    // P pauses the playback (not only the charts): nothing moves.
    r.keys("P");
    assert!(r.app.state.replay.as_ref().unwrap().paused);
    let n = r.app.state.encoders.series.len();
    r.pump_n(5);
    assert!(close(r.position(), 1.0, 1e-9));
    assert_eq!(r.app.state.encoders.series.len(), n);
    let status = r.status_bar(120, 40);
    assert!(
        status.contains("REPLAY 1.0/30.0 s ×1") && status.contains("PAUSED"),
        "{status}"
    );
    // The narrow status bar keeps where the playback is.
    let narrow = r.status_bar(80, 24);
    assert!(
        narrow.contains("REPLAY 1.0/30.0 s ×1") && narrow.contains("PAUSED"),
        "{narrow}"
    );
    r.keys("P");

    // ] doubles, [ halves.
    r.keys("]]");
    assert_eq!(r.speed(), 4.0);
    r.pump_n(5);
    assert!(close(r.position(), 3.0, 1e-9), "{}", r.position());
    r.keys("[");
    assert_eq!(r.speed(), 2.0);
    assert!(r.status_bar(120, 40).contains("×2"));

    // . jumps 5 s ahead; the charts are rebuilt from the recording there.
    r.keys(".");
    assert!(close(r.position(), 8.0, 1e-9), "{}", r.position());
    r.pump();
    let (oldest, newest) = r.chart_span();
    assert!(close(newest, 8.2, 0.011), "{newest}");
    assert!(oldest < 0.011, "the last 60 s are shown: {oldest}");
    let screen = r.render(120, 40);
    let (pan, readout) = r.pan_readout();
    assert!(close(pan, 0.82, 0.0011), "{pan}");
    assert!(screen.contains(&readout), "{screen}");
    assert!(screen.contains("REPLAY 8.2/30.0 s ×2"), "{screen}");

    // . twice (on Encoders the arrows move the time cursor), then , back while samples from before the seek are still
    // on their way: the charts end at the new position, nothing left over
    // from later on.
    r.keys(".");
    r.keys(".");
    assert!(close(r.position(), 18.2, 1e-9), "{}", r.position());
    r.step_worker(); // plays to 18.4; the console has not read it yet
    r.keys(",");
    assert!(close(r.position(), 13.4, 1e-9), "{}", r.position());
    r.pump();
    let (_, newest) = r.chart_span();
    assert!(close(newest, 13.6, 0.011), "{newest}");
    let (pan, readout) = r.pan_readout();
    assert!(close(pan, 1.36, 0.0011), "{pan}");
    assert!(r.render(120, 40).contains(&readout));

    // A zoomed-out chart still has the earlier part of the recording.
    r.keys("---");
    let (oldest, _) = r.chart_span();
    assert!(oldest < 0.011, "{oldest}");

    // Home (or 0) goes back to the start and the charts start over.
    r.press(KeyCode::Home);
    assert_eq!(r.position(), 0.0);
    r.pump();
    let (oldest, newest) = r.chart_span();
    assert!(
        oldest < 1e-9 && close(newest, 0.2, 0.011),
        "{oldest} {newest}"
    );
    r.keys("0");
    assert_eq!(r.position(), 0.0);

    // Past the end the playback stops and says so.
    for _ in 0..7 {
        r.keys(".");
    }
    r.pump();
    let st = r.app.state.replay.clone().unwrap();
    assert!(
        st.finished && close(st.position_s, LENGTH_S, 1e-9),
        "{st:?}"
    );
    assert!(
        r.message().contains("end of the recording"),
        "{}",
        r.message()
    );
    assert!(r.status_bar(120, 40).contains("END"));
    let (_, newest) = r.chart_span();
    assert!(close(newest, LENGTH_S, 1e-9), "{newest}");
}

#[test]
fn recorded_events_show_and_the_rig_keys_say_read_only() {
    let mut r = Replayer::new();
    r.keys("]]]"); // ×8: 0.8 s a pump
    r.pump_n(5); // 4 s: the launch (a replay has no camera: it ends there)
    let strike = &r.app.state.strike;
    assert_eq!(strike.history.len(), 1, "{strike:?}");
    assert!(strike.history[0].crossed_t_s.is_none(), "{strike:?}");
    assert!(strike.history[0].launched_t_s.is_some(), "{strike:?}");
    r.pump(); // 4.8 s: the recorded refusal
    assert!(
        r.message().contains("recorded refusal: arming while"),
        "{}",
        r.message()
    );
    r.pump_n(7); // 10.4 s: armed, then the trip
    assert!(
        r.app.state.status.armed,
        "the recording was armed at 10.4 s"
    );
    assert!(
        r.message()
            .contains("recorded TRIP: velocity limit on tilt at t=110.000 s"),
        "{}",
        r.message()
    );
    assert!(r.app.state.status.latched.is_none());
    let status = r.status_bar(120, 40);
    assert!(
        status.contains("rec armed") && !status.contains("E-STOP"),
        "{status}"
    );

    // Keys that would drive the rig answer instead of doing nothing.
    r.keys("P");
    for (keys, pane, why) in [
        (" ", PaneId::Encoders, "no rig to e-stop"),
        ("!", PaneId::Encoders, "no rig to e-stop"),
        ("A", PaneId::Encoders, "no rig to arm"),
        ("R", PaneId::Encoders, "no rig to arm"),
        ("t", PaneId::Encoders, "cannot be driven"),
        ("s", PaneId::Encoders, "cannot be driven"),
        ("r", PaneId::Friction, "no rig to sweep"),
        ("l", PaneId::Strike, "no launcher"),
    ] {
        r.app.state.pane = pane;
        r.keys(keys);
        assert!(
            r.message().starts_with("replay is read-only") && r.message().contains(why),
            "{keys:?}: {}",
            r.message()
        );
        assert!(r.app.state.input.is_none(), "{keys:?} opened a text entry");
        r.pump();
        // Nothing reached the rig (which would have refused it too).
        assert!(r.message().contains(why), "{keys:?}: {}", r.message());
    }
    assert!(r.app.state.friction.status.is_none());

    // The help lists the replay keys.
    r.app.state.pane = PaneId::Encoders;
    r.keys("?");
    let help = r.render(120, 50);
    for needle in [
        "replay: pause / play",
        "replay: double the speed",
        ", / ←",
        ". / →",
        "Home / 0",
        "read-only",
    ] {
        assert!(help.contains(needle), "missing {needle:?} in\n{help}");
    }
    r.keys("?");

    // Quitting does not ask, although the recording was armed; nothing was
    // logged besides the recording itself.
    r.keys("q");
    assert!(r.app.state.quit && r.app.state.confirm.is_none());
    let logs: Vec<_> = std::fs::read_dir(r.dir.path().join("logs"))
        .unwrap()
        .collect();
    assert_eq!(logs.len(), 1);
}

#[test]
fn a_seek_back_drops_a_launch_that_has_not_happened_yet() {
    let mut r = Replayer::new();
    r.keys("]]]");
    r.pump_n(5);
    assert_eq!(r.app.state.strike.history.len(), 1);
    r.press(KeyCode::Home);
    r.pump();
    assert!(r.app.state.strike.history.is_empty());
    assert!(r.app.state.strike.current.is_none());
}

// ------------------------------------------------------------- command line

fn run_cli(args: &[&str], cwd: &Path) -> (Option<i32>, String, Vec<u8>) {
    let out = assert_cmd::Command::cargo_bin("ballstriker")
        .unwrap()
        .args(args)
        .current_dir(cwd)
        .env("BALLSTRIKER_LOGS", cwd.join("logs"))
        .output()
        .unwrap();
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
        out.stdout,
    )
}

#[test]
fn cli_refuses_what_cannot_be_played_with_one_line() {
    let tmp = tempfile::tempdir().unwrap();
    let cwd = tmp.path();

    let (code, err, out) = run_cli(&["tui", "--replay", "/nonexistent"], cwd);
    assert_eq!(code, Some(2), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(
        err.contains("--replay /nonexistent") && err.contains("manifest.json"),
        "{err}"
    );
    assert!(out.is_empty());

    // A friction sweep's run folder has other columns.
    let mut sweep = RunLog::create(
        &cwd.join("runs"),
        "sweep",
        &["t_s", "voltage_v", "velocity_rad_s"],
        ManifestInfo::default(),
    )
    .unwrap();
    sweep.row(&[0.0, 1.0, 2.0]).unwrap();
    let sweep = sweep.finish(RunStatus::Completed).unwrap();
    let (code, err, _) = run_cli(&["tui", "--replay", sweep.to_str().unwrap()], cwd);
    assert_eq!(code, Some(2), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(
        err.contains("not a console session (a 'sweep' run)") && err.contains("'pan_rad'"),
        "{err}"
    );

    // A malformed line names the file and the line.
    let session = record_session(&cwd.join("runs"));
    let csv = session.join("data.csv");
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    lines[3] = lines[3].replacen("100.02", "1o0.02", 1);
    std::fs::write(&csv, lines.join("\n") + "\n").unwrap();
    let (code, err, _) = run_cli(&["tui", "--replay", session.to_str().unwrap()], cwd);
    assert_eq!(code, Some(2), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains("data.csv:4:"), "{err}");

    // A good recording gets as far as wanting a terminal (none here).
    let good = record_session(&cwd.join("runs"));
    let (code, err, _) = run_cli(&["tui", "--replay", good.to_str().unwrap()], cwd);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("needs a terminal"), "{err}");
    assert!(!cwd.join("logs").exists(), "a replay writes no run log");
}

/// Issue #27, item 2 in a replay: on Encoders the arrows move the time
/// cursor over the replayed charts (no pause needed), A and B mark, the
/// reading holds the previous sample, and it all shows at 80×24 and 200×60.
#[test]
fn the_time_cursor_and_marks_work_in_a_replay() {
    let mut r = Replayer::new();
    r.pump_n(20);
    r.keys("P");
    let latest = r.app.state.encoders.series.latest_t_s().unwrap();
    r.press(KeyCode::Left);
    let c = r.app.state.encoders.cursor.expect("a cursor in a replay");
    assert!(close(c.t_s, latest - 0.01, 1e-9), "{c:?} {latest}");
    r.keys("b");
    for _ in 0..50 {
        r.press(KeyCode::Left);
    }
    r.keys("a");
    let c = r.app.state.encoders.cursor.unwrap();
    let (a, b) = (c.a_s.unwrap(), c.b_s.unwrap());
    assert!(close(b - a, 0.5, 1e-6), "{c:?}");
    // The pan ramps at 0.1 rad/s: B − A reads 0.05 rad.
    let e = &r.app.state.encoders;
    let (_, va) = e.read_at(0, a).unwrap();
    let (_, vb) = e.read_at(0, b).unwrap();
    assert!(close(vb[0] - va[0], 0.05, 1e-5), "{va:?} {vb:?}");
    r.keys("w");
    for (w, h) in [(80, 24), (200, 60)] {
        let screen = r.render(w, h);
        assert!(screen.contains("Δt 0.500 s"), "{w}x{h}: {screen}");
        assert!(screen.contains("Δpos 0.05 rad"), "{w}x{h}: {screen}");
        assert!(screen.contains("stats A–B"), "{w}x{h}: {screen}");
    }
}

/// Issue #27, item 5: a replayed session's Strike pane shows the strikes
/// that had ended by the playback's position (with their target), forgets
/// them on a seek back, and the replay carries the session's own profile.
#[test]
fn a_replay_shows_the_strikes_as_they_were_and_the_sessions_profile() {
    use ballstriker::export::session::{TableLog, STRIKES_FILE, STRIKE_COLUMNS};
    let dir = tempfile::tempdir().unwrap();
    let logs = dir.path().join("logs");
    let session = record_session(&logs);
    let mut t = TableLog::create(&session, STRIKES_FILE, &STRIKE_COLUMNS).unwrap();
    // Strike 1 ends at 6 s (target 2 m, 4.5 cm long), strike 2 at 12 s
    // (target 1.5 m, missed).
    let row = |k: f64, hit: f64, err: f64, target: f64, done: f64| {
        let mut r = vec![f64::NAN; STRIKE_COLUMNS.len()];
        for (i, c) in STRIKE_COLUMNS.iter().enumerate() {
            r[i] = match *c {
                "strike" => k,
                "hit" => hit,
                "landing_m" => target + err,
                "error_m" => err,
                "tilt_rad" => 1.04,
                "correction_range_m" => 0.0,
                "target_m" => target,
                "done_t_s" => T0 + done,
                _ => f64::NAN,
            };
        }
        r
    };
    t.rows_batch(&[
        row(0.0, 1.0, 0.045, 2.0, 6.0),
        row(1.0, 0.0, f64::NAN, 1.5, 12.0),
    ])
    .unwrap();
    let mut r = Replayer::of(dir, &session);
    r.keys("5");
    r.pump_n(10);
    assert!(r.app.state.strike.strikes.history.is_empty());
    // Forward to 8 s: the first strike has happened.
    r.keys("..");
    r.pump();
    let h = &r.app.state.strike.strikes.history;
    assert_eq!(h.len(), 1, "at {}", r.position());
    assert_eq!(h[0].error_m, Some(0.045));
    for (w, hh) in [(80, 24), (120, 40), (200, 60)] {
        let screen = r.render(w, hh);
        assert!(screen.contains("+4.5 cm"), "{w}x{hh}: {screen}");
        assert!(screen.contains("2.00"), "{w}x{hh}: {screen}");
    }
    r.keys(".");
    r.pump();
    assert_eq!(r.app.state.strike.strikes.history.len(), 2);
    assert!(r.render(120, 40).contains("missed"));
    // Back to the start: none yet.
    r.press(KeyCode::Home);
    r.pump();
    assert!(r.app.state.strike.strikes.history.is_empty());
}

#[test]
fn a_replay_carries_the_profile_the_session_ran_with() {
    let dir = tempfile::tempdir().unwrap();
    let text =
        profile::EMBEDDED_DEFAULT.replace("target_distance_m = 2.0 ", "target_distance_m = 3.25 ");
    assert_ne!(text, profile::EMBEDDED_DEFAULT);
    let info = ManifestInfo {
        profile_name: "rpi-2006".into(),
        profile_source: "/lab/profiles/rig-b.toml".into(),
        profile_text: text,
        ..Default::default()
    };
    let mut log = RunLog::create(dir.path(), "console", &COLUMNS, info).unwrap();
    for k in 0..10 {
        let mut row = vec![0.0; COLUMNS.len()];
        row[0] = k as f64 * 0.01;
        log.row(&row).unwrap();
    }
    let session = log.finish(RunStatus::Completed).unwrap();
    let control = ReplayControl::load(&session).unwrap();
    let p = control.session_profile().expect("a profile").unwrap();
    assert_eq!(p.profile.strike.target_distance_m, 3.25);
    assert_eq!(p.source, "/lab/profiles/rig-b.toml");
    // A session without one replays with the console's.
    let plain = record_session(&dir.path().join("more"));
    assert!(ReplayControl::load(&plain)
        .unwrap()
        .session_profile()
        .is_none());
}

/// Issue #27, item 5: in the middle of a recorded sweep, Friction ID shows
/// the points measured so far and the sweep running; after it, all of them
/// and how it ended.
#[test]
fn a_replay_shows_a_sweep_as_it_was() {
    use ballstriker::export::session::{describe_sweep, sweep_file, TableLog, SWEEPS_KEY};
    use ballstriker::ident::record::SWEEP_COLUMNS;
    let dir = tempfile::tempdir().unwrap();
    let session = record_session(&dir.path().join("logs"));
    // Six points, one a second from 2 s.
    let file = sweep_file(1);
    let mut t = TableLog::create(&session, &file, &SWEEP_COLUMNS).unwrap();
    let rows: Vec<Vec<f64>> = (0..6)
        .map(|k| {
            SWEEP_COLUMNS
                .iter()
                .map(|c| match *c {
                    "voltage_v" => 3.0 + k as f64,
                    "torque_nm" => 0.2 + 0.05 * k as f64,
                    "velocity_rad_s" => 5.0 * k as f64,
                    "t_s" => T0 + 2.0 + k as f64,
                    "window_s" => 0.5,
                    _ => 0.0,
                })
                .collect()
        })
        .collect();
    t.rows_batch(&rows).unwrap();
    let manifest = session.join("manifest.json");
    let mut m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&manifest).unwrap()).unwrap();
    m["extra"][SWEEPS_KEY] = serde_json::json!([describe_sweep(
        &file,
        "pan",
        "done",
        6,
        serde_json::json!({})
    )]);
    std::fs::write(&manifest, serde_json::to_string(&m).unwrap()).unwrap();
    let mut r = Replayer::of(dir, &session);
    r.keys("3");
    r.pump_n(5);
    assert!(r.app.state.friction.points.is_empty());
    // 5 s: four points measured, the sweep running.
    r.keys(".");
    r.pump();
    let f = &r.app.state.friction;
    assert_eq!(f.points.len(), 4, "at {}", r.position());
    let st = f.status.clone().unwrap();
    assert_eq!(
        st.phase,
        ballstriker::tui::feeds::sweep::SweepPhase::Running
    );
    for (w, hh) in [(80, 24), (200, 60)] {
        let screen = r.render(w, hh);
        assert!(screen.contains("4 of 6 points"), "{w}x{hh}: {screen}");
    }
    // 10 s: all six, done.
    r.keys(".");
    r.pump();
    let f = &r.app.state.friction;
    assert_eq!(f.points.len(), 6);
    assert_eq!(
        f.status.as_ref().unwrap().phase,
        ballstriker::tui::feeds::sweep::SweepPhase::Done
    );
}
