//! The Calibrate pane (issue #26, item 2) on the TestBackend: a step run
//! on the console's own rig (the rig worker lends it), its result beside
//! the profile's value, accepted into the profile with a backup and undone;
//! the e-stop cancelling a step; and a profile changed on disk by another
//! program offered for reloading, then reloaded.

use super::console::Harness;
use ballstriker::checklist::{Records, State as StepState, Step};
use ballstriker::rig::Command;
use ballstriker::tui::action::PaneId;
use ballstriker::tui::effect::Confirm;
use ballstriker::tui::feeds::steps::{Place, StepResult, StepRunner};
use crossterm::event::{KeyCode, KeyEvent, KeyModifiers};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// A runner whose latency and drag steps arm the lent rig, grant it rig
/// time and report progress, then give a fixed fit (the pane's plumbing is
/// under test here; the fits have their own tests). `ran_on_rig` is set
/// when the step was handed a rig.
fn runner(ran_on_rig: Arc<AtomicBool>) -> StepRunner {
    StepRunner::new(
        "fake",
        |step| match step {
            Step::Latency | Step::Drag => Place::Rig,
            Step::HostCheck => Place::Host,
            _ => Place::Unavailable("not in this test".into()),
        },
        move |step, _p, rig, progress, stop| {
            let Some(rig) = rig else {
                return Ok(StepResult::new("host ok"));
            };
            assert!(matches!(step, Step::Latency | Step::Drag), "{step:?}");
            ran_on_rig.store(true, Ordering::SeqCst);
            rig.send(Command::Arm).map_err(|e| e.to_string())?;
            for i in 0..5 {
                if stop() {
                    return Err("stopped".into());
                }
                rig.run_for(0.01).map_err(|e| e.to_string())?;
                progress(f64::from(i + 1) / 5.0);
            }
            Ok(match step {
                Step::Drag => StepResult::new("drag coefficient 0.4727")
                    .value("ball.drag_coefficient", 0.4727)
                    .ci("ball.drag_coefficient", [0.4692, 0.4762])
                    .value("camera.distance_m", 3.57),
                _ => StepResult::new("latency 22.60 ms")
                    .value("camera.latency_s", 0.0226)
                    .ci("camera.latency_s", [0.0221, 0.0231]),
            })
        },
        |dir| Ok(dir.join("report.md").display().to_string()),
    )
}

fn harness() -> (Harness, Arc<AtomicBool>, tempfile::TempDir) {
    let own = tempfile::tempdir().unwrap();
    std::env::set_var("BALLSTRIKER_RIG_PROFILES", own.path());
    let mut h = Harness::new();
    let ran = Arc::new(AtomicBool::new(false));
    h.app.set_steps(Some(runner(ran.clone())));
    h.keys("6");
    assert_eq!(h.app.state.pane, PaneId::Calibrate);
    (h, ran, own)
}

fn latency_in(path: &std::path::Path) -> f64 {
    ballstriker::profile::load(path.to_str().unwrap(), &[])
        .unwrap()
        .profile
        .camera
        .latency_s
}

#[test]
fn a_step_runs_on_the_consoles_rig_and_is_accepted_then_undone() {
    let (mut h, ran, _own) = harness();
    let path = h.app.state.profile_path.clone().unwrap();
    let before = latency_in(&path);
    // Latency is the sixth step; it drives the rig, so it asks first.
    h.keys("jjjjj");
    assert_eq!(h.app.state.calibrate.selected_step(), Step::Latency);
    h.press(KeyCode::Enter);
    assert_eq!(h.app.state.confirm, Some(Confirm::RunStep(Step::Latency)));
    h.keys("y");
    assert_eq!(
        h.app.state.calibrate.running.as_ref().map(|r| r.step),
        Some(Step::Latency)
    );
    h.pump();
    assert!(ran.load(Ordering::SeqCst), "the step was not lent the rig");
    let c = &h.app.state.calibrate;
    assert!(c.running.is_none());
    let p = c.pending.as_ref().expect("a result to accept");
    assert_eq!(
        p.saved,
        vec![("camera.latency_s".to_string(), Some(before))]
    );
    let screen = h.render(120, 40);
    assert!(screen.contains("result of latency"), "{screen}");
    assert!(
        screen.contains("camera.latency_s 0.0226 (profile 0.03"),
        "{screen}"
    );
    // Accepted: saved with a backup, recorded fresh.
    h.keys("s");
    assert_eq!(latency_in(&path), 0.0226, "{}", h.message());
    assert!(
        h.message().contains("camera.latency_s 0.03 → 0.0226"),
        "{}",
        h.message()
    );
    let dir = path.parent().unwrap();
    let backups = std::fs::read_dir(dir)
        .unwrap()
        .filter(|e| {
            e.as_ref()
                .unwrap()
                .file_name()
                .to_string_lossy()
                .ends_with(".bak")
        })
        .count();
    assert_eq!(backups, 1);
    let records = Records::load(&dir.join("rig.calibration.json")).unwrap();
    let rec = records.latest(Step::Latency).unwrap();
    assert_eq!(rec.values["camera.latency_s"], 0.0226);
    assert_eq!(rec.previous["camera.latency_s"], before);
    assert_eq!(rec.rig, "fake");
    let row = |h: &Harness, s: Step| {
        h.app
            .state
            .calibrate
            .rows
            .iter()
            .find(|r| r.step == s)
            .unwrap()
            .state
            .clone()
    };
    assert_eq!(row(&h, Step::Latency), StepState::Fresh);
    // The console's own save is no change on disk to offer.
    assert!(!h
        .app
        .watch_profile(std::time::Instant::now() + std::time::Duration::from_secs(5)));
    // Undone: the old value back.
    h.keys("u");
    assert_eq!(latency_in(&path), before, "{}", h.message());
    // A host step runs on its thread; x rejects its result.
    h.keys("kkkkk");
    h.press(KeyCode::Enter);
    let t0 = std::time::Instant::now();
    while h.app.state.calibrate.pending.is_none() {
        assert!(t0.elapsed().as_secs() < 10, "the host step did not finish");
        std::thread::sleep(std::time::Duration::from_millis(5));
        h.pump();
    }
    h.keys("x");
    assert!(h.app.state.calibrate.pending.is_none());
    assert_eq!(row(&h, Step::HostCheck), StepState::Never);
}

/// A drag accepted with a new camera distance carries the launch point
/// (read at the old distance) with it: the centre height saved in the same
/// proportion, and the launch point recorded as carried, still fresh.
#[test]
fn an_accepted_drag_carries_the_launch_point_to_its_camera_distance() {
    use ballstriker::checklist::{Outcome, StepRecord};
    let (mut h, _ran, _own) = harness();
    let path = h.app.state.profile_path.clone().unwrap();
    let loaded = ballstriker::profile::load(path.to_str().unwrap(), &[]).unwrap();
    let (c0, d0) = (
        loaded.profile.camera.center_height_m,
        loaded.profile.camera.distance_m,
    );
    let lp = StepRecord::now(Step::LaunchPoint, "fake", &loaded, Outcome::Ok)
        .with_values([("camera.center_height_m", c0)]);
    ballstriker::checklist::record(Some(&path), lp).unwrap();
    h.keys("jjjj");
    assert_eq!(h.app.state.calibrate.selected_step(), Step::Drag);
    h.press(KeyCode::Enter);
    h.keys("y");
    h.pump();
    assert!(h.app.state.calibrate.pending.is_some(), "{}", h.message());
    h.keys("s");
    let cam = ballstriker::profile::load(path.to_str().unwrap(), &[])
        .unwrap()
        .profile
        .camera;
    assert_eq!(cam.distance_m, 3.57);
    assert!(
        (cam.center_height_m - c0 * 3.57 / d0).abs() < 1e-9,
        "{} {}",
        cam.center_height_m,
        h.message()
    );
    assert!(
        h.message().contains("launch point carried"),
        "{}",
        h.message()
    );
    let records = Records::load(&path.parent().unwrap().join("rig.calibration.json")).unwrap();
    let rec = records.latest(Step::LaunchPoint).unwrap();
    assert!(rec
        .carried
        .as_deref()
        .is_some_and(|c| c.contains("carried by drag")));
    let row = |s: Step| {
        h.app
            .state
            .calibrate
            .rows
            .iter()
            .find(|r| r.step == s)
            .unwrap()
            .clone()
    };
    assert_eq!(
        row(Step::LaunchPoint).state,
        StepState::Fresh,
        "{:?}",
        row(Step::LaunchPoint)
    );
    assert_eq!(
        row(Step::Drag).state,
        StepState::Fresh,
        "{:?}",
        row(Step::Drag)
    );
}

#[test]
fn the_estop_cancels_a_step_and_nothing_is_saved() {
    let (mut h, _ran, _own) = harness();
    let path = h.app.state.profile_path.clone().unwrap();
    let before = std::fs::read_to_string(&path).unwrap();
    h.keys("jjjjj");
    h.press(KeyCode::Enter);
    h.keys("y");
    // The e-stop before the worker lends the rig: the step never moves it.
    h.keys(" ");
    h.pump();
    let c = &h.app.state.calibrate;
    assert!(c.running.is_none() && c.pending.is_none());
    assert!(
        c.note
            .as_ref()
            .is_some_and(|(_, t)| t.contains("cancelled")),
        "{:?}",
        c.note
    );
    assert_eq!(std::fs::read_to_string(&path).unwrap(), before);
    // Enter on a step that cannot run here says why.
    h.keys("j");
    h.press(KeyCode::Enter);
    assert!(
        h.message().contains("cannot run here: not in this test"),
        "{}",
        h.message()
    );
}

/// Vision's `L` is the checklist's latency step and `C` its drag step: the
/// key opens pane 6 on the step, asks as pane 6's `Enter` does, and the step
/// runs on the console's rig (the rig worker lends it); its result waits in
/// pane 6 for `s` (saved as pane 6 saves) or `x`, a second key meanwhile is
/// refused as pane 6 refuses it, and the e-stop cancels the step.
#[test]
fn l_and_c_on_the_vision_pane_run_the_checklists_steps_on_the_consoles_rig() {
    let (mut h, ran, _own) = harness();
    let path = h.app.state.profile_path.clone().unwrap();
    let before = latency_in(&path);
    h.keys("2");
    assert_eq!(h.app.state.pane, PaneId::Vision);
    h.keys("L");
    assert_eq!(h.app.state.pane, PaneId::Calibrate);
    assert_eq!(h.app.state.calibrate.selected_step(), Step::Latency);
    // It drives the rig: asked first, nothing started yet.
    assert_eq!(h.app.state.confirm, Some(Confirm::RunStep(Step::Latency)));
    assert!(h.app.state.calibrate.running.is_none());
    assert!(!ran.load(Ordering::SeqCst));
    h.keys("y");
    assert_eq!(
        h.app.state.calibrate.running.as_ref().map(|r| r.step),
        Some(Step::Latency)
    );
    h.pump();
    assert!(ran.load(Ordering::SeqCst), "the step was not lent the rig");
    let c = &h.app.state.calibrate;
    assert!(c.running.is_none());
    let p = c.pending.as_ref().expect("a result to accept");
    assert_eq!(p.step, Step::Latency);
    assert_eq!(
        p.saved,
        vec![("camera.latency_s".to_string(), Some(before))]
    );
    // While the result waits, C is refused as pane 6 refuses a new step.
    h.keys("2");
    h.keys("C");
    assert_eq!(h.app.state.pane, PaneId::Calibrate);
    assert!(h.app.state.confirm.is_none());
    assert!(
        h.message().contains("latency: accept (s) or reject (x)"),
        "{}",
        h.message()
    );
    // s on pane 6 saves it.
    h.keys("s");
    assert_eq!(latency_in(&path), 0.0226, "{}", h.message());
    // C: the drag step, asked, started, then cancelled by the e-stop before
    // the worker lends it the rig; nothing saved.
    ran.store(false, Ordering::SeqCst);
    let saved = std::fs::read_to_string(&path).unwrap();
    h.keys("2");
    h.keys("C");
    assert_eq!(h.app.state.calibrate.selected_step(), Step::Drag);
    assert_eq!(h.app.state.confirm, Some(Confirm::RunStep(Step::Drag)));
    h.keys("y");
    assert_eq!(
        h.app.state.calibrate.running.as_ref().map(|r| r.step),
        Some(Step::Drag)
    );
    h.keys(" ");
    h.pump();
    let c = &h.app.state.calibrate;
    assert!(c.running.is_none() && c.pending.is_none());
    assert!(
        c.note
            .as_ref()
            .is_some_and(|(_, t)| t.contains("drag: cancelled")),
        "{:?}",
        c.note
    );
    assert!(!ran.load(Ordering::SeqCst));
    assert_eq!(std::fs::read_to_string(&path).unwrap(), saved);
}

/// A number as the shipped profile writes it (`2.0`, not `2`).
fn fmt_num(v: f64) -> String {
    if v.fract() == 0.0 {
        format!("{v:.1}")
    } else {
        format!("{v}")
    }
}

#[test]
fn a_profile_changed_on_disk_is_offered_and_reloaded() {
    let (mut h, _ran, _own) = harness();
    let path = h.app.state.profile_path.clone().unwrap();
    let t0 = std::time::Instant::now();
    h.app.watch_profile(t0);
    assert!(h.app.state.profile_changed.is_none());
    // Another terminal's save.
    let text = std::fs::read_to_string(&path).unwrap();
    let edited = text.replacen("latency_s = 0.030", "latency_s = 0.025", 1);
    assert_ne!(edited, text);
    let target_before = h.app.state.strike.target_distance_m;
    let edited = edited.replacen(
        &format!("target_distance_m = {}", fmt_num(target_before)),
        "target_distance_m = 1.75",
        1,
    );
    assert!(
        edited.contains("target_distance_m = 1.75"),
        "the profile's target line"
    );
    ballstriker::profile::write_atomic(&path, &edited).unwrap();
    assert!(h.app.watch_profile(t0 + std::time::Duration::from_secs(2)));
    assert_eq!(h.app.state.profile_changed.as_ref(), Some(&path));
    assert!(h
        .render(120, 40)
        .contains("profile changed on disk: Ctrl-r reloads"));
    assert!(h.message().contains("Ctrl-r"), "{}", h.message());
    assert_eq!(h.app.state.profile.camera.latency_s, 0.030);
    h.app
        .handle_key(&KeyEvent::new(KeyCode::Char('r'), KeyModifiers::CONTROL));
    assert_eq!(h.app.state.profile.camera.latency_s, 0.025);
    // The Strike pane's target is the profile's again.
    assert_eq!(h.app.state.strike.target_distance_m, 1.75);
    assert!(h.app.state.profile_changed.is_none());
    assert!(h.message().starts_with("reloaded"), "{}", h.message());
    // Once reloaded, the same text is no change.
    assert!(!h.app.watch_profile(t0 + std::time::Duration::from_secs(4)));
}

/// A console on the shipped profile: another terminal's first save makes
/// the rig's own profile (the shipped one is never edited); the console
/// notices that file and reloads from it, as a profile name resolves.
#[test]
fn a_first_save_elsewhere_into_the_shipped_profile_is_offered_from_the_rigs_own_file() {
    let (mut h, _ran, own) = harness();
    let shipped = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("profiles/rpi-2006.toml");
    assert!(ballstriker::profile::is_shipped(&shipped));
    h.app.state.profile_path = Some(shipped.clone());
    h.app.rebaseline_profile();
    let t0 = std::time::Instant::now();
    assert!(!h.app.watch_profile(t0));
    // The other terminal's `calibrate launch-point --save`.
    ballstriker::profile::ProfileEdit::new()
        .set("camera.center_height_m", 1.104)
        .save(Some(&shipped))
        .unwrap();
    let own_file = own.path().join("rpi-2006.toml");
    assert!(own_file.exists());
    assert!(h.app.watch_profile(t0 + std::time::Duration::from_secs(2)));
    assert_eq!(h.app.state.profile_changed.as_ref(), Some(&own_file));
    h.app
        .handle_key(&KeyEvent::new(KeyCode::Char('r'), KeyModifiers::CONTROL));
    assert_eq!(h.app.state.profile_path.as_ref(), Some(&own_file));
    assert_eq!(h.app.state.profile.camera.center_height_m, 1.104);
    assert_eq!(
        std::fs::read_to_string(&shipped).unwrap(),
        ballstriker::profile::EMBEDDED_DEFAULT,
        "the shipped profile was edited"
    );
}

/// The console's camera compared with the saved background: a view that
/// differs marks the background stale with the reason (said on the status
/// line, shown in its row); one that matches leaves it fresh; a console
/// without a camera compares nothing.
#[test]
fn a_view_that_no_longer_matches_the_saved_background_makes_it_stale() {
    use ballstriker::checklist::{BackgroundView, Outcome, StepRecord};
    let (mut h, ran, own) = harness();
    let path = h.app.state.profile_path.clone().unwrap();
    let loaded = ballstriker::profile::load(path.to_str().unwrap(), &[]).unwrap();
    let bg = own.path().join("bg");
    let rec = StepRecord::now(Step::Background, "fake", &loaded, Outcome::Ok)
        .with_file(bg.to_str().unwrap());
    ballstriker::checklist::record(Some(&path), rec).unwrap();
    let background = |h: &Harness| {
        let r = h
            .app
            .state
            .calibrate
            .rows
            .iter()
            .find(|r| r.step == Step::Background)
            .unwrap();
        (r.state.clone(), r.reason.clone())
    };
    // No camera: nothing compared, the record's state.
    h.app.refresh_checklist();
    assert_eq!(background(&h).0, StepState::Fresh);
    assert!(!h.app.state.calibrate.view_running);
    // A camera whose view matches, then one whose view differs.
    let asked = Arc::new(std::sync::Mutex::new(Vec::new()));
    for differs in [false, true] {
        let seen = asked.clone();
        h.app.set_steps(Some(runner(ran.clone()).with_view(move || {
            seen.lock().unwrap().push(differs);
            Some(BackgroundView::Compared {
                differs,
                found: format!(
                    "{} % of pixels changed by more than 12 grey levels",
                    if differs { "0.115" } else { "0.000" }
                ),
            })
        })));
        let t0 = std::time::Instant::now();
        while h.app.state.calibrate.view_running {
            assert!(t0.elapsed().as_secs() < 10, "the comparison did not finish");
            std::thread::sleep(std::time::Duration::from_millis(5));
            h.pump();
        }
        let (state, why) = background(&h);
        if differs {
            assert_eq!(state, StepState::Stale);
            assert_eq!(
                why,
                "the view differs from the saved background: 0.115 % of pixels changed by more than 12 grey levels"
            );
            assert!(
                h.message().contains("background: the view differs"),
                "{}",
                h.message()
            );
            assert!(h
                .render(160, 40)
                .contains("the view differs from the saved"));
        } else {
            assert_eq!(state, StepState::Fresh, "{why}");
        }
    }
    assert_eq!(*asked.lock().unwrap(), vec![false, true]);
    // Opening the pane again compares again.
    h.keys("1");
    h.keys("6");
    let t0 = std::time::Instant::now();
    while asked.lock().unwrap().len() < 3 {
        assert!(
            t0.elapsed().as_secs() < 10,
            "no comparison on opening the pane"
        );
        std::thread::sleep(std::time::Duration::from_millis(5));
        h.pump();
    }
}
