//! Every file the project writes, read back by the project's own reader:
//! each test makes the file with the command (or writer) that writes it and
//! hands it to the reader that reads it.

use crate::support::{bin, run_json_in};
use ballstriker::export::frames::{FRAMES_FILE, FRAME_COLUMNS};
use ballstriker::export::replay::Replay;
use ballstriker::export::runlog::{read_manifest, RunData};
use ballstriker::export::telemetry::{TELEMETRY_COLUMNS, TELEMETRY_FILE};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

fn log_dir(v: &Value) -> PathBuf {
    PathBuf::from(v["log"].as_str().unwrap_or_else(|| panic!("no log in {v}")))
}

/// `ballstriker export --log DIR --out OUT [--plot KIND]`, which must
/// succeed and write a PNG.
fn export_png(logs: &Path, dir: &Path, kind: Option<&str>) -> PathBuf {
    let out = logs.join(format!(
        "{}-{}.png",
        dir.file_name().unwrap().to_string_lossy(),
        kind.unwrap_or("default")
    ));
    let mut c = Command::new(bin());
    c.env("BALLSTRIKER_LOGS", logs)
        .args(["export", "--log"])
        .arg(dir)
        .arg("--out")
        .arg(&out);
    if let Some(k) = kind {
        c.args(["--plot", k]);
    }
    let o = c.output().unwrap();
    assert!(
        o.status.success(),
        "export {kind:?} of {}: {}",
        dir.display(),
        String::from_utf8_lossy(&o.stderr)
    );
    let bytes = std::fs::read(&out).unwrap();
    assert_eq!(&bytes[1..4], b"PNG", "{}", out.display());
    out
}

#[test]
fn a_sweeps_data_csv_is_fitted_again_by_ident_fit() {
    let tmp = tempfile::tempdir().unwrap();
    let logs = tmp.path();
    let sweep = run_json_in(Some(logs), &["ident", "friction", "--axis", "pan"]);
    let csv = log_dir(&sweep).join("data.csv");
    // The sweep's own file, as it wrote it (flags as `0.0`/`1.0`).
    let text = std::fs::read_to_string(&csv).unwrap();
    assert!(text.starts_with("voltage_v,"), "{text}");
    let fit = run_json_in(
        Some(logs),
        &[
            "ident",
            "fit",
            "--csv",
            csv.to_str().unwrap(),
            "--axis",
            "pan",
        ],
    );
    // The same points give the same fit.
    for dir in ["positive", "negative"] {
        for key in ["coulomb_nm", "viscous_nm_s_per_rad"] {
            let (a, b) = (
                sweep[dir][key].as_f64().unwrap(),
                fit[dir][key].as_f64().unwrap(),
            );
            assert!(
                (a - b).abs() <= 1e-9 * a.abs().max(1e-12),
                "{dir} {key}: sweep {a} vs ident fit of its CSV {b}"
            );
        }
    }
}

#[test]
fn a_profile_saved_by_a_sweep_passes_profile_check() {
    let tmp = tempfile::tempdir().unwrap();
    let profile = tmp.path().join("rig.toml");
    std::fs::write(&profile, ballstriker::profile::EMBEDDED_DEFAULT).unwrap();
    let logs = tmp.path().join("logs");
    let p = profile.to_str().unwrap();
    let saved = run_json_in(
        Some(&logs),
        &[
            "--profile",
            p,
            "ident",
            "friction",
            "--axis",
            "tilt",
            "--save",
        ],
    );
    assert!(saved["saved"].is_object(), "{saved}");
    let check = run_json_in(Some(&logs), &["profile", "check", p]);
    assert_eq!(check["ok"], Value::Bool(true), "{check}");
    // And the saved values are the ones the profile now holds.
    let loaded = ballstriker::profile::load(p, &[]).unwrap().profile;
    let c = saved["positive"]["coulomb_nm"].as_f64().unwrap();
    assert!(
        (loaded.tilt.friction.coulomb_positive_nm - c).abs() < 1e-6,
        "{} vs {c}",
        loaded.tilt.friction.coulomb_positive_nm
    );
}

#[test]
fn strike_corrections_are_read_back_by_the_next_strike() {
    let tmp = tempfile::tempdir().unwrap();
    let logs = tmp.path();
    let file = logs.join("corrections.json");
    let f = file.to_str().unwrap();
    let strike = |extra: &[&str]| {
        let mut a = vec!["--world", "perturbed", "--seed", "5", "strike"];
        a.extend_from_slice(&["--target-m", "2.0", "--corrections", f]);
        a.extend_from_slice(extra);
        let out = Command::new(bin())
            .env("BALLSTRIKER_LOGS", logs)
            .args(&a)
            .arg("--json")
            .output()
            .unwrap();
        let v: Value = serde_json::from_slice(&out.stdout)
            .unwrap_or_else(|_| panic!("{}", String::from_utf8_lossy(&out.stderr)));
        v
    };
    let first = strike(&["--reset-corrections"]);
    assert!(file.is_file(), "{first}");
    let written: Value = serde_json::from_str(&std::fs::read_to_string(&file).unwrap()).unwrap();
    assert_eq!(
        written["corrections"], first["learned_corrections"],
        "{first}"
    );
    assert_eq!(written["strikes_learned"], Value::from(1));
    // The next strike plans with what the first learned.
    let second = strike(&[]);
    assert_eq!(
        second["corrections"], first["learned_corrections"],
        "{second}"
    );
}

#[test]
fn a_strike_runs_folder_reads_back_its_telemetry_frames_export_and_replay() {
    let tmp = tempfile::tempdir().unwrap();
    let logs = tmp.path();
    let corrections = logs.join("c.json");
    let v = run_json_in(
        Some(logs),
        &[
            "--seed",
            "5",
            "strike",
            "--target-m",
            "2.0",
            "--corrections",
            corrections.to_str().unwrap(),
        ],
    );
    let dir = log_dir(&v);
    let manifest = read_manifest(&dir).unwrap();
    // telemetry.csv: its columns, as many rows as the manifest says.
    let tel = RunData::load_file(&dir, TELEMETRY_FILE).unwrap();
    for c in TELEMETRY_COLUMNS {
        assert!(tel.column(c).is_some(), "telemetry.csv lacks {c}");
    }
    assert!(tel.rows() > 200, "{} telemetry rows", tel.rows());
    // frames.csv: its columns, and every frame the strike took.
    let frames = RunData::load_file(&dir, FRAMES_FILE).unwrap();
    for c in FRAME_COLUMNS {
        assert!(frames.column(c).is_some(), "frames.csv lacks {c}");
    }
    // Each detection's rolling-shutter delay, within half the readout;
    // none without a detection.
    let (h, delay) = (
        frames.column("h_m").unwrap(),
        frames.column("row_delay_s").unwrap(),
    );
    assert!(delay.iter().all(|d| d.abs() <= 0.0105), "{delay:?}");
    assert!(h.iter().zip(delay).all(|(h, d)| !h.is_nan() || *d == 0.0));
    assert!(
        h.iter().zip(delay).any(|(h, d)| !h.is_nan() && *d != 0.0),
        "no detection carries its row's delay"
    );
    assert_eq!(
        frames.rows() as u64,
        v["camera_frames"].as_u64().unwrap(),
        "{:?}",
        manifest.extra
    );
    // The run's own plot, and the telemetry plot of the same folder.
    export_png(logs, &dir, None);
    export_png(logs, &dir, Some("telemetry"));
    export_png(logs, &dir, Some("strikes"));
}

#[test]
fn a_step_runs_folder_is_exported_and_replayed() {
    let tmp = tempfile::tempdir().unwrap();
    let logs = tmp.path();
    let v = run_json_in(
        Some(logs),
        &["step", "--axis", "tilt", "--target-rad", "0.5"],
    );
    let dir = log_dir(&v);
    export_png(logs, &dir, None);
    export_png(logs, &dir, Some("telemetry"));
    // `tui --replay DIR` reads the folder through `Replay::load`: the run's
    // raw telemetry plays back over the run's length.
    let data = RunData::load_file(&dir, TELEMETRY_FILE).unwrap();
    let replay = Replay::from_data(&data).unwrap();
    assert_eq!(replay.len(), data.rows());
    let t = data.column("t_s").unwrap();
    assert!((replay.duration_s() - (t[t.len() - 1] - t[0])).abs() < 1e-9);
}

// Console sessions
//
// A console session driven headless (the app on the TestBackend's side of
// the screen, its rig worker stepped over the exact world's simulated rig),
// its run folder written by the console's run log, then read back by
// `ballstriker export`.
mod console_sessions {
    use crate::support::bs;
    use ballstriker::export::plots::{render_series, Caption};
    use ballstriker::export::{ManifestInfo, RunData};
    use ballstriker::profile::{self, LoadedProfile};
    use ballstriker::rig::{Command, Health, Rig, RigError, Telemetry};
    use ballstriker::sim::rig::{SimOptions, SimRig};
    use ballstriker::sim::world::World;
    use ballstriker::tui::action::{Action, PaneId};
    use ballstriker::tui::app::App;
    use ballstriker::tui::effect::Confirm;
    use ballstriker::tui::feeds::rig::{Request, RigWorker, Update};
    use ballstriker::tui::feeds::runlog::ConsoleLog;
    use ballstriker::tui::panes::gains::lqg_designer;
    use ballstriker::tui::state::State;
    use crossbeam_channel::{unbounded, Receiver, Sender};
    use std::path::{Path, PathBuf};
    use std::sync::Arc;

    /// The simulated rig in simulated time: 50 ms a `run_for`, whatever the
    /// worker's non-blocking step asks for.
    struct SteppedSim(SimRig);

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

    /// The built-in profile, as a file in `dir`.
    fn loaded_in(dir: &Path) -> LoadedProfile {
        let path = dir.join("rig.toml");
        std::fs::write(&path, profile::EMBEDDED_DEFAULT).unwrap();
        profile::load(path.to_str().unwrap(), &[]).unwrap()
    }

    /// One console session: the app, its rig worker (sweeps and simulated
    /// strikes), and the session's run log in `logs`.
    struct Session {
        app: App,
        worker: RigWorker,
        requests_in: Sender<Request>,
        requests: Receiver<Request>,
        updates: Receiver<Update>,
        dir: PathBuf,
    }

    impl Session {
        fn new(loaded: &LoadedProfile, logs: &Path, seed: u64) -> Self {
            let state = State::new(loaded, "sim");
            Self::with_state(loaded, state, logs, seed)
        }

        fn with_state(loaded: &LoadedProfile, mut state: State, logs: &Path, seed: u64) -> Self {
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
                p.clone(),
                world,
                seed,
                flights,
                truth,
            ));
            let mut info = ManifestInfo::from_profile(loaded, vec!["ballstriker".into()]);
            info.gains = serde_json::to_value(ballstriker::rig::GainSet::from_profile(&p)).unwrap();
            let log = ConsoleLog::create(logs, info).unwrap();
            let dir = log.dir().unwrap();
            state.status.log_path = Some(dir.clone());
            state.status.run = log.run();
            worker.tap(Box::new(log));
            let app = App::new(
                state,
                req_tx.clone(),
                up_tx,
                lqg_designer(),
                ballstriker::tui::feeds::export::png_exporter(),
                dir.clone(),
            );
            let mut s = Self {
                app,
                worker,
                requests_in: req_tx,
                requests: req_rx,
                updates: up_rx,
                dir,
            };
            s.pump();
            s
        }

        fn pump(&mut self) {
            assert!(self.worker.step(&self.requests));
            while let Ok(u) = self.updates.try_recv() {
                self.app.ingest(u);
            }
        }

        /// S on the Strike pane (confirmed), until the strike joins the history.
        fn strike(&mut self) {
            let before = self.app.state.strike.strikes.history.len();
            self.app.apply(Action::FocusPane(PaneId::Strike));
            self.app.apply(Action::Strike);
            if self.app.state.confirm == Some(Confirm::Strike) {
                self.app.apply(Action::Confirm(true));
            }
            let mut rig_s = 0.0;
            while self.app.state.strike.strikes.history.len() == before {
                self.pump();
                rig_s += 0.05;
                assert!(rig_s < 30.0, "no end to the strike");
            }
        }

        /// A short sweep of the pan (three voltages each way) on the Friction pane.
        fn sweep(&mut self) {
            self.app.apply(Action::Arm);
            self.pump();
            assert!(self.app.state.status.armed);
            self.app.apply(Action::FocusPane(PaneId::Friction));
            let f = &mut self.app.state.friction;
            (f.v_min_v, f.v_max_v, f.steps) = (4.0, 8.0, 3);
            self.app.apply(Action::StartSweep);
            let mut rig_s = 0.0;
            while self.app.state.friction.running() {
                self.pump();
                rig_s += 0.05;
                assert!(rig_s < 120.0, "no end to the sweep");
            }
        }

        /// Quit: the worker serves what is queued, then shuts down and the
        /// run log is finished. Returns the app (what the screen held).
        fn close(mut self) -> App {
            self.app.apply(Action::Disarm);
            self.requests_in.send(Request::Shutdown).unwrap();
            while self.worker.step(&self.requests) {}
            self.app
        }
    }

    /// `ballstriker export --log DIR --plot KIND --out OUT` (800x500).
    fn export(logs: &Path, dir: &Path, kind: &str, out: &Path) -> std::process::Output {
        bs().env("BALLSTRIKER_LOGS", logs)
            .args(["export", "--log"])
            .arg(dir)
            .args(["--plot", kind, "--size", "800x500", "--json", "--out"])
            .arg(out)
            .output()
            .unwrap()
    }

    /// The console's own export of its focused pane, drawn to SVG with the
    /// session's caption: what `export` must draw from the session's folder.
    fn console_svg(app: &App, dir: &Path, out: &Path) -> String {
        let job = ballstriker::tui::app::export::job_for(&app.state, out.into()).unwrap();
        let cols: Vec<(&str, &[f64])> = job
            .columns
            .iter()
            .map(|(n, v)| (n.as_str(), v.as_slice()))
            .collect();
        let caption = Caption::from_manifest(&RunData::load(dir).unwrap().manifest);
        render_series(&job.kind, &cols, &job.result, &caption, out, (800, 500)).unwrap();
        std::fs::read_to_string(out).unwrap()
    }

    fn stderr(o: &std::process::Output) -> String {
        String::from_utf8_lossy(&o.stderr).into_owned()
    }

    /// A console session that struck: `export --plot strikes` draws its
    /// strikes from its folder, the same plot the Strike pane's `e` draws;
    /// it ran no sweep, and `--plot friction` says so.
    #[test]
    fn a_console_sessions_strikes_export_from_its_folder() {
        let tmp = tempfile::tempdir().unwrap();
        let logs = tmp.path().join("logs");
        let loaded = loaded_in(tmp.path());
        let mut s = Session::new(&loaded, &logs, 2);
        s.strike();
        s.strike();
        let dir = s.dir.clone();
        let app = s.close();
        let history = &app.state.strike.strikes.history;
        assert_eq!(history.len(), 2);
        assert!(history.iter().any(|r| r.error_m.is_some()), "{history:?}");
        let out = tmp.path().join("cli.svg");
        let o = export(&logs, &dir, "strikes", &out);
        assert!(o.status.success(), "{}", stderr(&o));
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        assert_eq!(v["kind"], "strikes", "{v}");
        assert_eq!(v["points"], 2, "{v}");
        assert_eq!(v["notes"], serde_json::json!([]), "{v}");
        let cli = std::fs::read_to_string(&out).unwrap();
        let console = console_svg(&app, &dir, &tmp.path().join("console.svg"));
        assert!(
            cli == console,
            "the folder's strikes plot differs from the console's"
        );
        // No sweep in this session.
        let o = export(&logs, &dir, "friction", &tmp.path().join("f.png"));
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        let err = stderr(&o);
        assert!(
            err.contains(&dir.display().to_string()) && err.contains("no friction sweep"),
            "{err}"
        );
    }

    /// A console session that swept the pan: `export --plot friction` draws
    /// the sweep's points and fit from its folder, as the Friction pane's
    /// `e` draws them; it made no strike, and `--plot strikes` says so,
    /// naming the folder, with exit status 2.
    #[test]
    fn a_console_sessions_sweep_exports_from_its_folder_and_no_strikes_is_said() {
        let tmp = tempfile::tempdir().unwrap();
        let logs = tmp.path().join("logs");
        let loaded = loaded_in(tmp.path());
        let mut s = Session::new(&loaded, &logs, 3);
        s.sweep();
        let dir = s.dir.clone();
        let app = s.close();
        assert_eq!(app.state.friction.points.len(), 6);
        assert!(app.state.friction.fit.is_some());
        let out = tmp.path().join("cli.svg");
        let o = export(&logs, &dir, "friction", &out);
        assert!(o.status.success(), "{}", stderr(&o));
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        assert_eq!(v["kind"], "friction", "{v}");
        assert_eq!(v["points"], 6, "{v}");
        let cli = std::fs::read_to_string(&out).unwrap();
        let console = console_svg(&app, &dir, &tmp.path().join("console.svg"));
        assert!(
            cli == console,
            "the folder's friction plot differs from the console's"
        );
        let o = export(&logs, &dir, "strikes", &tmp.path().join("s.png"));
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        let err = stderr(&o);
        assert!(
            err.contains(&dir.display().to_string()) && err.contains("no strikes"),
            "{err}"
        );
        assert_eq!(err.trim().lines().count(), 1, "{err}");
    }

    fn screen(app: &App, w: u16, h: u16) -> String {
        use ratatui::{backend::TestBackend, Terminal};
        let theme = ballstriker::tui::theme::Theme::builtin("dark").unwrap();
        let mut term = Terminal::new(TestBackend::new(w, h)).unwrap();
        term.draw(|f| ballstriker::tui::ui::draw(f, &app.state, &theme, &app.keymap))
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

    /// The corrections a console session learns are kept in the logs
    /// folder's `strike-corrections.json` (written atomically: no temporary
    /// is left); the next session starts from them, shows them and strikes
    /// with them, and the CLI's `strike --corrections FILE` starts from them.
    #[test]
    fn a_console_sessions_learned_corrections_carry_to_the_next_session_and_the_cli() {
        use ballstriker::strike::run::Feedback;
        let tmp = tempfile::tempdir().unwrap();
        let logs = tmp.path().join("logs");
        let loaded = loaded_in(tmp.path());
        let file = logs.join("strike-corrections.json");
        let mut state = State::new(&loaded, "sim");
        state.keep_strike_corrections_in(file.clone());
        let mut s = Session::with_state(&loaded, state, &logs, 2);
        s.strike();
        let app = s.close();
        let learned = app.state.strike.strikes.feedback;
        assert_eq!(learned.strikes_learned, 1, "{learned:?}");
        assert!(learned.corrections.range_m != 0.0, "{learned:?}");
        let text = std::fs::read_to_string(&file).expect("the corrections file is written");
        let saved: Feedback = serde_json::from_str(&text).unwrap();
        assert_eq!(saved, learned);
        let strays: Vec<_> = std::fs::read_dir(&logs)
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.is_file() && *p != file)
            .collect();
        assert!(strays.is_empty(), "{strays:?}");
        // The next session: the pane starts from them and shows them.
        let mut state = State::new(&loaded, "sim");
        state.keep_strike_corrections_in(file.clone());
        assert_eq!(state.strike.strikes.feedback, learned);
        let (req_tx, req_rx) = unbounded();
        let (up_tx, _up_rx) = unbounded();
        let mut app = App::new(
            state,
            req_tx,
            up_tx,
            lqg_designer(),
            ballstriker::tui::feeds::export::png_exporter(),
            tmp.path().to_path_buf(),
        );
        app.apply(Action::FocusPane(PaneId::Strike));
        let shown = format!(
            "range {:+.1} cm, 1 learned",
            learned.corrections.range_m * 100.0
        );
        let scr = screen(&app, 160, 40);
        assert!(scr.contains(&shown), "{shown} not on\n{scr}");
        // ... and its strike is planned with them.
        app.apply(Action::Strike);
        if app.state.confirm == Some(Confirm::Strike) {
            app.apply(Action::Confirm(true));
        }
        let order = req_rx
            .try_iter()
            .find_map(|r| match r {
                Request::StartStrike(o) => Some(o),
                _ => None,
            })
            .expect("a strike was asked for");
        assert_eq!(order.corrections, learned.corrections);
        // The CLI's strike starts from the same file.
        let o = bs()
            .env("BALLSTRIKER_LOGS", &logs)
            .args([
                "--world",
                "exact",
                "--seed",
                "5",
                "strike",
                "--json",
                "--corrections",
            ])
            .arg(&file)
            .output()
            .unwrap();
        let v: serde_json::Value =
            serde_json::from_slice(&o.stdout).unwrap_or_else(|_| panic!("{}", stderr(&o)));
        assert_eq!(v["corrections_file"], file.display().to_string(), "{v}");
        assert_eq!(
            v["corrections"],
            serde_json::to_value(learned.corrections).unwrap(),
            "{v}"
        );
    }

    /// A corrections file the console cannot read does not stop it: the
    /// pane starts from none, says why on the message line and on the pane,
    /// and a strike it learns from does not save over the file.
    #[test]
    fn an_unreadable_corrections_file_is_said_and_not_saved_over() {
        let tmp = tempfile::tempdir().unwrap();
        let logs = tmp.path().join("logs");
        std::fs::create_dir_all(&logs).unwrap();
        let loaded = loaded_in(tmp.path());
        let file = logs.join("strike-corrections.json");
        let corrupt = "{\"corrections\": {\"range_m\": 0.0";
        std::fs::write(&file, corrupt).unwrap();
        let mut state = State::new(&loaded, "sim");
        state.keep_strike_corrections_in(file.clone());
        let msg = state.message.clone().unwrap();
        assert_eq!(msg.level, ballstriker::tui::effect::Level::Error);
        assert!(
            msg.text.contains(&file.display().to_string())
                && msg.text.contains("not a corrections file")
                && msg.text.contains("not saved over"),
            "{}",
            msg.text
        );
        let mut s = Session::with_state(&loaded, state, &logs, 2);
        s.app.apply(Action::FocusPane(PaneId::Strike));
        let scr = screen(&s.app, 160, 40);
        assert!(
            scr.contains("corrections             unreadable: not saved over"),
            "{scr}"
        );
        s.strike();
        let app = s.close();
        assert_eq!(app.state.strike.strikes.feedback.strikes_learned, 1);
        assert_eq!(std::fs::read_to_string(&file).unwrap(), corrupt);
    }

    /// Issue #27, item 5: a console session that struck twice and swept
    /// keeps what its Strike pane showed step by step (`strike-steps.jsonl`,
    /// read back by the project's reader into the very records the pane
    /// held) and its sweep's fit; its replay shows on the TestBackend, at
    /// each step's time and not before, the strike in progress (its state
    /// and plan), how each ended, the learned corrections, and Friction ID
    /// with no fit mid-way through the sweep and its fit once it ended.
    #[test]
    fn a_console_sessions_strikes_and_sweep_replay_on_their_panes_at_their_times() {
        use ballstriker::export::session::{recorded_sweeps, strike_steps, STRIKE_STEPS_FILE};
        use ballstriker::strike::sequence::StrikeState as Seq;
        use ballstriker::tui::feeds::replay::ReplayControl;
        use ballstriker::tui::feeds::sweep::FrictionFit;
        let tmp = tempfile::tempdir().unwrap();
        let logs = tmp.path().join("logs");
        let loaded = loaded_in(tmp.path());
        let mut s = Session::new(&loaded, &logs, 2);
        s.strike();
        s.strike();
        s.sweep();
        let dir = s.dir.clone();
        let live = s.close();
        let history = live.state.strike.strikes.history.clone();
        assert_eq!(history.len(), 2);
        // The steps read back: the records that joined the history are the
        // pane's own, and the learned corrections are the pane's last.
        let read = strike_steps(&dir).unwrap().expect("strike steps kept");
        let (steps, skipped) = (read.steps, read.skipped);
        assert!(skipped.is_empty(), "{skipped:?}");
        let joined: Vec<_> = steps
            .iter()
            .filter(|s| s.joined)
            .map(|s| s.record.clone())
            .collect();
        assert_eq!(joined, history);
        let last = steps.last().unwrap();
        assert_eq!(last.feedback, live.state.strike.strikes.feedback);
        assert_eq!(
            last.plan,
            live.state.strike.strikes.live.as_ref().unwrap().plan
        );
        let m = RunData::load(&dir).unwrap().manifest;
        assert_eq!(
            m.extra["strike_steps"]["count"].as_u64(),
            Some(steps.len() as u64)
        );
        // A session killed while writing a step: that line is skipped and
        // named, the others read as before (on a copy of the folder).
        let killed = tmp.path().join("killed");
        std::fs::create_dir_all(&killed).unwrap();
        let text = std::fs::read_to_string(dir.join(STRIKE_STEPS_FILE)).unwrap();
        let partial = &text.lines().last().unwrap()[..40];
        std::fs::write(killed.join(STRIKE_STEPS_FILE), format!("{text}{partial}")).unwrap();
        let back = strike_steps(&killed).unwrap().unwrap();
        assert_eq!(back.steps, steps);
        assert_eq!(back.skipped.len(), 1, "{:?}", back.skipped);
        assert!(
            back.skipped[0].contains(&format!("line {}", steps.len() + 1)),
            "{:?}",
            back.skipped
        );
        let sweeps = recorded_sweeps(&RunData::load(&dir).unwrap()).unwrap();
        assert_eq!(sweeps.len(), 1);
        let fit = FrictionFit::from_json(sweeps[0].fit.as_ref().expect("the sweep's fit kept"));
        assert_eq!(fit, live.state.friction.fit);

        // The replay, seeked by its keys' actions, drawn on the TestBackend.
        let control = ReplayControl::load(&dir).unwrap();
        assert!(control.notes().is_empty(), "{:?}", control.notes());
        let (req_tx, _req_rx) = unbounded();
        let (up_tx, _up_rx) = unbounded();
        let mut app = App::new(
            State::new(&loaded, "replay"),
            req_tx,
            up_tx,
            lqg_designer(),
            ballstriker::tui::feeds::export::png_exporter(),
            tmp.path().to_path_buf(),
        )
        .with_replay(control.clone());
        app.apply(Action::ReplayTogglePause);
        app.apply(Action::ReplayRestart);
        let start = control.session_t_s();
        let end = start + control.status().duration_s;
        let at = |app: &mut App, t: f64| {
            let t = t.min(end);
            app.apply(Action::ReplayRestart);
            app.apply(Action::ReplaySeek(t - start));
            assert!((control.session_t_s() - t).abs() < 1e-9);
        };
        app.apply(Action::FocusPane(PaneId::Strike));
        // The first strike swinging: its state and plan, nothing before.
        let swing = steps
            .iter()
            .find(|s| s.state == Seq::Swinging)
            .expect("a swing step");
        let plan = swing.plan.expect("a swing has its plan");
        at(&mut app, swing.t_s - 1e-3);
        let before = app.state.strike.strikes.live.clone().map(|u| u.state);
        assert_ne!(before, Some(Seq::Swinging));
        at(&mut app, swing.t_s);
        let st = &app.state.strike.strikes;
        assert_eq!(st.live.as_ref().map(|u| u.state), Some(Seq::Swinging));
        assert!(st.history.is_empty());
        let pan = format!(
            "pan {} rad/s",
            ballstriker::tui::widgets::num(plan.pan_speed_rad_s, 3)
        );
        for (w, h) in [(80, 24), (120, 40), (200, 60)] {
            let scr = screen(&app, w, h);
            assert!(scr.contains("swinging"), "{w}x{h}\n{scr}");
            assert!(scr.contains(&pan), "{pan} at {w}x{h}\n{scr}");
        }
        // Each strike's end: its outcome, the history and the corrections
        // as the pane had them then.
        let ends: Vec<usize> = (0..steps.len()).filter(|&i| steps[i].joined).collect();
        for (k, &i) in ends.iter().enumerate() {
            let step = &steps[i];
            at(&mut app, step.t_s);
            let st = &app.state.strike.strikes;
            assert_eq!(st.history, history[..=k].to_vec());
            assert_eq!(st.feedback, step.feedback);
            let scr = screen(&app, 200, 60);
            assert!(
                scr.contains(&format!("({} strikes;", step.feedback.strikes_learned)),
                "{scr}"
            );
            // The next strike may start at the same time: its first step
            // is then what the pane shows.
            if steps.get(i + 1).is_some_and(|n| n.t_s == step.t_s) {
                continue;
            }
            let u = st.live.as_ref().unwrap();
            assert!(u.finished && u.record == history[k], "{:?}", u.state);
            let r = &history[k];
            let outcome = match (&r.abort_reason, r.hit) {
                (Some(a), _) => a.describe(),
                (None, true) => format!(
                    "landed {} m",
                    ballstriker::tui::widgets::opt(r.landing_m, 3)
                ),
                (None, false) => "missed".into(),
            };
            assert!(scr.contains(&outcome), "{outcome}\n{scr}");
        }
        // Friction ID mid-way through the sweep: its points so far, no fit;
        // once it ended, its fit.
        app.apply(Action::FocusPane(PaneId::Friction));
        let pts = &sweeps[0].points;
        at(&mut app, pts[2].t_s);
        let f = &app.state.friction;
        assert_eq!(f.points.len(), 3);
        assert!(f.fit.is_none());
        let c = live
            .state
            .friction
            .fit
            .as_ref()
            .unwrap()
            .positive
            .unwrap()
            .coulomb_nm;
        let coulomb = ballstriker::tui::widgets::num(c, 4);
        assert!(!screen(&app, 200, 60).contains(&coulomb));
        at(&mut app, sweeps[0].end_s().unwrap());
        let f = &app.state.friction;
        assert_eq!(f.points.len(), pts.len());
        assert_eq!(f.fit, live.state.friction.fit);
        let scr = screen(&app, 200, 60);
        assert!(scr.contains(&coulomb), "{coulomb}\n{scr}");
    }
}
