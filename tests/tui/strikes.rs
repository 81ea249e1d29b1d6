//! The console's strikes through the app: the landing prompt a rig that
//! cannot see its landings opens, and a strike with both simulated cameras.

use super::*;

/// A strike on a rig that cannot see its landings ends with the swing gone
/// by and no landing: the console asks for the measured distance on its
/// message line; only digits and '.' go in, a malformed or out-of-range
/// entry is refused with the prompt kept, Enter accepts and the strike is
/// learned from, Esc skips it (it teaches nothing).
#[test]
fn the_console_asks_for_a_landing_the_rig_cannot_see() {
    use ballstriker::strike::sequence::{Sequence, SequenceConfig, StrikeState as S};
    use ballstriker::tui::effect::InputTarget;
    use ballstriker::tui::feeds::strike::StrikeUpdate;
    let dir = tempfile::tempdir().unwrap();
    let loaded = loaded_in(dir.path());
    let p = loaded.profile.clone();
    let (req_tx, _req_rx) = unbounded();
    let (up_tx, _up_rx) = unbounded();
    let mut app = App::new(
        State::new(&loaded, "serial:/dev/pts/9"),
        req_tx,
        up_tx,
        lqg_designer(),
        recording_exporter(Arc::default()),
        dir.path().to_path_buf(),
    );
    let theme = Theme::builtin("dark").unwrap();
    let unseen = || {
        let seq = Sequence::new(
            &p,
            SequenceConfig::from_profile(&p),
            2.0,
            Default::default(),
        )
        .unwrap();
        let choice = *seq.tilt_choice();
        let mut record = seq.into_record();
        for (i, s) in [S::Swinging, S::Struck, S::Missed, S::Returning, S::Done]
            .into_iter()
            .enumerate()
        {
            record.states.push((s, 1.0 + i as f64));
        }
        Update::Strike(Box::new(StrikeUpdate {
            state: S::Done,
            choice,
            plan: None,
            record,
            finished: true,
            two_cameras: false,
        }))
    };
    let key =
        |app: &mut App, code: KeyCode| app.handle_key(&KeyEvent::new(code, KeyModifiers::NONE));
    let typed = |app: &mut App, text: &str| {
        for c in text.chars() {
            key(app, KeyCode::Char(c));
        }
    };
    app.apply(Action::FocusPane(PaneId::Strike));
    app.ingest(unseen());
    let input = app.state.input.clone().expect("the landing prompt opened");
    assert_eq!(input.target, InputTarget::Landing);
    let screen = render_state(&app, &theme, 160, 40);
    assert!(screen.contains("landing range[,lateral] (m):"), "{screen}");
    assert!(screen.contains("Esc skips"), "{screen}");
    // Letters and signs do not go in.
    typed(&mut app, "2a");
    let input = app.state.input.clone().unwrap();
    assert_eq!(input.buffer, "2");
    assert!(input.error.unwrap().contains("optionally ','"));
    // Malformed: refused, the prompt stays.
    typed(&mut app, ".1.5");
    key(&mut app, KeyCode::Enter);
    let input = app.state.input.clone().expect("the prompt stays");
    let why = input.error.unwrap();
    assert!(why.contains("not a number"));
    // Issue #27, item 6: the refusal is never cut on the message line
    // (the keys' hint gives way).
    for (w, hh) in [(80, 24), (120, 40), (200, 60)] {
        let screen = render_state(&app, &theme, w, hh);
        assert!(screen.contains(&format!("✗ {why}")), "{w}x{hh}: {screen}");
    }
    assert!(app.state.strike.strikes.history.is_empty());
    // Out of range: refused, the prompt stays.
    for _ in 0..8 {
        key(&mut app, KeyCode::Backspace);
    }
    typed(&mut app, "120");
    key(&mut app, KeyCode::Enter);
    let input = app.state.input.clone().expect("the prompt stays");
    assert!(
        input.error.as_deref().unwrap().contains("[0, 100] m"),
        "{input:?}"
    );
    assert!(message(&app).contains("rejected"), "{}", message(&app));
    // Accepted: scored, learned from, in the history.
    for _ in 0..3 {
        key(&mut app, KeyCode::Backspace);
    }
    typed(&mut app, "2.08");
    key(&mut app, KeyCode::Enter);
    assert!(app.state.input.is_none(), "{:?}", app.state.input);
    let h = &app.state.strike.strikes.history;
    assert_eq!(h.len(), 1);
    assert_eq!(h[0].landing_m, Some(2.08));
    assert!((h[0].error_m.unwrap() - 0.08).abs() < 1e-9);
    assert!(h[0].hit);
    assert_eq!(app.state.strike.strikes.feedback.strikes_learned, 1);
    let learned_m = app.state.strike.strikes.feedback.corrections.range_m;
    assert!((learned_m - crate::support::first_range_gain(&p) * 0.08).abs() < 1e-9);
    let screen = render_state(&app, &theme, 160, 40);
    assert!(screen.contains("2.080"), "{screen}");
    // The next one skipped: in the history, nothing learned.
    app.ingest(unseen());
    assert!(app.state.input.is_some());
    key(&mut app, KeyCode::Esc);
    assert!(app.state.input.is_none());
    assert_eq!(app.state.strike.strikes.history.len(), 2);
    assert_eq!(app.state.strike.strikes.history[1].landing_m, None);
    assert_eq!(app.state.strike.strikes.feedback.strikes_learned, 1);
    assert_eq!(
        app.state.strike.strikes.feedback.corrections.range_m,
        learned_m
    );
    assert!(
        message(&app).contains("teaches nothing"),
        "{}",
        message(&app)
    );
    // The help lists the prompt's keys and the camera switch.
    let help = app.keymap.help(PaneId::Strike);
    assert!(help
        .iter()
        .any(|(k, t)| k == "0-9 . Enter / Esc" && t.contains("Esc skips")));
    assert!(help.iter().any(|(k, t)| k == "c" && t.contains("two")));
}

fn message(app: &App) -> String {
    app.state
        .message
        .as_ref()
        .map(|m| m.text.clone())
        .unwrap_or_default()
}

/// `c` on the Strike pane: the next strike on the simulated rig uses both
/// of the world's cameras (as `sim strike --cameras 2`), and the plan's
/// radial offset is the second camera's measurement, shown on the pane.
#[test]
fn a_console_strike_with_two_cameras_plans_from_the_second_cameras_offset() {
    let dir = tempfile::tempdir().unwrap();
    let loaded = loaded_in(dir.path());
    let (mut worker, req_tx, req_rx, up_tx, up_rx) = sim_strike_worker(&loaded, 3);
    // The session's run log, as the console keeps it.
    let session = ballstriker::tui::feeds::runlog::ConsoleLog::create(
        &dir.path().join("logs"),
        ballstriker::export::ManifestInfo::default(),
    )
    .unwrap();
    let session_dir = session.dir().unwrap();
    worker.tap(Box::new(session));
    let mut app = App::new(
        State::new(&loaded, "sim"),
        req_tx,
        up_tx,
        lqg_designer(),
        recording_exporter(Arc::default()),
        dir.path().to_path_buf(),
    );
    app.apply(Action::FocusPane(PaneId::Strike));
    app.handle_key(&KeyEvent::new(KeyCode::Char('c'), KeyModifiers::NONE));
    assert!(app.state.strike.strikes.two_cameras, "{}", message(&app));
    // A ball the second camera measures outside the face's reach is not
    // swung at (`sim strike --cameras 2` counts ~1 in 8): strike again.
    let mut done = None;
    for attempt in 1..=4 {
        app.apply(Action::Strike);
        app.apply(Action::Confirm(true));
        let mut rig_s = 0.0;
        let live = loop {
            assert!(worker.step(&req_rx));
            while let Ok(u) = up_rx.try_recv() {
                app.ingest(u);
            }
            rig_s += 0.05;
            match &app.state.strike.strikes.live {
                Some(u) if u.finished => break u.clone(),
                _ => {}
            }
            assert!(rig_s < 30.0, "no end to the strike");
        };
        assert!(live.two_cameras);
        let r = &live.record;
        assert!(r.measured_offset_m.is_some(), "{r:?}");
        assert_eq!(app.state.strike.strikes.history.len(), attempt);
        match &r.abort_reason {
            None => {
                done = Some(live);
                break;
            }
            Some(ballstriker::strike::sequence::AbortReason::OutOfReach) => {
                eprintln!(
                    "strike {attempt}: out of reach at {:?} m",
                    r.measured_offset_m
                )
            }
            Some(other) => panic!("strike {attempt}: {other:?}: {r:?}"),
        }
    }
    let u = done.expect("a strike within reach in four");
    let r = &u.record;
    let measured = r
        .measured_offset_m
        .expect("the second camera's radial reading");
    // The console sees no truth (its strike was struck: the ball was
    // within the face's reach, which the reading must say too).
    eprintln!("radial offset: measured {measured:+.4} m");
    assert!(
        measured.abs() < 0.075 + 0.02,
        "a struck ball read {measured} m off the face's line"
    );
    // Every frame the strikes' sequences took, both cameras', is in the
    // session's log as the strikes went.
    let frames = std::fs::read_to_string(session_dir.join("frames.csv")).unwrap();
    for cam in ["1", "2"] {
        let found = frames
            .lines()
            .skip(1)
            .filter(|l| l.starts_with(&format!("{cam},")) && !l.ends_with(",NaN,NaN"))
            .count();
        assert!(found >= 6, "camera {cam}: {found} detections in {frames}");
    }
    let screen = render_state(&app, &Theme::builtin("dark").unwrap(), 160, 40);
    assert!(screen.contains("radial (cam 2)"), "{screen}");
    assert!(screen.contains("measured by [camera2]"), "{screen}");
    assert!(screen.contains("two, [camera2] too (c)"), "{screen}");
}
