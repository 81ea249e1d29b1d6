use super::*;
use crate::strike::sequence::TypedLanding;
use crate::strike::sequence::TypedLandingError;
use crate::tui::feeds::vision::TrackPoint;
use crate::tui::panes::testkit;
use crate::tui::panes::vision::VisionState;

fn fit(v0: f64) -> LaunchFit {
    LaunchFit {
        v0_mps: v0,
        v0_sigma_mps: 0.1,
        launch_t_s: 0.0,
        points: 12,
    }
}

#[test]
fn a_launch_needs_the_rig_armed_and_resets_the_track() {
    let p = testkit::profile();
    let mut st = StrikeState::new(&p);
    let fx = st.update(&Action::Launch, &p, false);
    assert!(matches!(fx.as_slice(), [Effect::Say(Level::Warn, _)]));
    let fx = st.update(&Action::Launch, &p, true);
    assert!(fx.contains(&Effect::ResetTrack));
    assert!(fx.contains(&Effect::Rig(Command::Launch { speed_mps: None })));
    assert_eq!(st.current.as_ref().unwrap().number, 1);
    let fx = st.update(&Action::Launch, &p, true);
    assert!(
        matches!(fx.as_slice(), [Effect::Say(Level::Warn, _)]),
        "in flight"
    );
}

#[test]
fn a_fit_predicts_and_the_crossing_closes_the_test() {
    let p = testkit::profile();
    let mut st = StrikeState::new(&p);
    st.update(&Action::Launch, &p, true);
    st.on_fit(fit(8.0), &p);
    let cur = st.current.as_ref().unwrap();
    assert!(cur.predicted_t_s.is_some(), "{:?}", cur.prediction_error);
    st.on_ball(BallEvent::Launched { t_s: 1.0 }, false, &p);
    // The camera sees the ball fall through the zone: the test ends with
    // the crossing it saw against the one its fit predicted.
    let launch_t = fit(8.0).launch_t_s;
    let zone = p.strike.zone_height_m;
    let mut fx = st.on_detection(TrackPoint {
        t_s: launch_t + 1.5,
        height_m: zone + 0.05,
    });
    assert!(fx.is_empty(), "{fx:?}");
    fx = st.on_detection(TrackPoint {
        t_s: launch_t + 1.52,
        height_m: zone - 0.05,
    });
    assert!(
        matches!(fx.as_slice(), [Effect::Say(Level::Info, _)]),
        "{fx:?}"
    );
    let done = &st.history[0];
    assert!((done.crossed_t_s.unwrap() - 1.51).abs() < 1e-9, "{done:?}");
    assert!(
        (done.crossed_speed_mps.unwrap() - 5.0).abs() < 1e-9,
        "{done:?}"
    );
    assert_eq!(st.history.len(), 1);
    st.update(&Action::ClearHistory, &p, true);
    assert!(st.history.is_empty());
}

#[test]
fn zone_heights_are_checked() {
    let p = testkit::profile();
    let mut st = StrikeState::new(&p);
    let e = st.commit(1, 0.0, &p).unwrap_err();
    assert!(matches!(e, StrikeInputError::ZoneHeight { max_m: 3.0, .. }));
    assert_eq!(
        e.to_string(),
        "must be within (0, 3] m above the launch point, got 0"
    );
    let e = st.commit(0, 25.0, &p).unwrap_err();
    assert!(matches!(
        e,
        StrikeInputError::TargetDistance { max_m: 20.0, .. }
    ));
    assert_eq!(e.to_string(), "must be within (0, 20] m, got 25");
    st.commit(1, 1.5, &p).unwrap();
    assert_eq!(st.zone_height_m, 1.5);
}

#[test]
fn the_view_draws_the_setup_the_launch_and_the_history() {
    let p = testkit::profile();
    let mut st = StrikeState::new(&p);
    st.update(&Action::Launch, &p, true);
    let v = VisionState::default();
    let cx = testkit::ctx(&p);
    let screen = testkit::draw(160, 40, |f, a, t| render(f, a, &st, &v, &cx, t));
    for want in ["launch test", "this launch", "history (C clears)", "#1"] {
        assert!(screen.contains(want), "{want} missing:\n{screen}");
    }
    testkit::draw(12, 4, |f, a, t| render(f, a, &st, &v, &cx, t));
}

/// A finished strike on a rig that cannot see the ball: the swing went by
/// (struck), no contact or landing came, the landing wait ran out.
fn unseen_strike(p: &Profile) -> crate::tui::feeds::strike::StrikeUpdate {
    use crate::strike::sequence::{Sequence, SequenceConfig, StrikeState as S};
    let seq = Sequence::new(
        p,
        SequenceConfig::from_profile(p),
        p.strike.target_distance_m,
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
    crate::tui::feeds::strike::StrikeUpdate {
        state: S::Done,
        choice,
        plan: None,
        record,
        finished: true,
        two_cameras: false,
    }
}

fn said(fx: &[Effect], level: Level, part: &str) -> bool {
    fx.iter()
        .any(|e| matches!(e, Effect::Say(l, t) if *l == level && t.contains(part)))
}

#[test]
fn a_launch_test_the_camera_lost_ends_and_the_next_one_starts() {
    let p = testkit::profile();
    let mut st = StrikeState::new(&p);
    st.update(&Action::Launch, &p, true);
    st.on_ball(BallEvent::Launched { t_s: 1.0 }, false, &p);
    // No crossing seen: a second launch at once is refused…
    let fx = st.update(&Action::Launch, &p, true);
    assert!(said(&fx, Level::Warn, "still in flight"), "{fx:?}");
    // …but once the first is older than the camera could take, it ended.
    let cur = st.current.as_mut().unwrap();
    cur.started = Some(
        std::time::Instant::now() - std::time::Duration::from_secs_f64(LAUNCH_TEST_LOST_S + 1.0),
    );
    let fx = st.update(&Action::Launch, &p, true);
    assert!(
        fx.iter()
            .any(|e| matches!(e, Effect::Rig(Command::Launch { .. }))),
        "{fx:?}"
    );
    assert_eq!(st.history.len(), 1);
    assert!(st.history[0].landed && st.history[0].crossed_t_s.is_none());
    assert_eq!(st.current.as_ref().unwrap().number, 2);
}

#[test]
fn an_unseen_landing_is_asked_for_and_scores_the_strike_as_the_cli_does() {
    let p = testkit::profile();
    let mut st = StrikeState::new(&p);
    let u = unseen_strike(&p);
    assert!(u.record.awaits_typed_landing());
    let target_m = u.record.target_m;
    let fx = st.on_strike(u);
    assert!(
        fx.iter().any(|e| matches!(e, Effect::Input(i)
            if i.target == InputTarget::Landing && i.buffer.is_empty())),
        "{fx:?}"
    );
    assert!(said(&fx, Level::Warn, "measure the landing"), "{fx:?}");
    assert_eq!(fx.first(), Some(&Effect::Rig(Command::Disarm)), "{fx:?}");
    // Not learned from, not in the history, until answered; no new strike.
    assert!(st.strikes.history.is_empty());
    assert_eq!(st.strikes.feedback.strikes_learned, 0);
    let fx = st.update(&Action::Strike, &p, true);
    assert!(said(&fx, Level::Warn, "still to be typed"), "{fx:?}");
    let v = VisionState::default();
    let cx = testkit::ctx(&p);
    let screen = testkit::draw(160, 40, |f, a, t| render(f, a, &st, &v, &cx, t));
    assert!(screen.contains("landing?"), "{screen}");
    assert!(screen.contains("#1"), "{screen}");
    // Out of range: refused, the strike still waits.
    for bad in [-0.5, 100.5, f64::NAN] {
        let e = st.commit_landing(TypedLanding::range(bad)).unwrap_err();
        assert!(
            matches!(
                e,
                StrikeInputError::Landing(TypedLandingError::OutOfRange { .. })
            ),
            "{e:?}"
        );
        assert!(st.strikes.pending_landing.is_some());
    }
    assert_eq!(
        st.commit_landing(TypedLanding::range(150.0))
            .unwrap_err()
            .to_string(),
        "the landing must be a distance in [0, 100] m, got 150"
    );
    // Accepted: the record, its error, the history and the corrections.
    let fx = st
        .commit_landing(TypedLanding::range(target_m + 0.12))
        .unwrap();
    assert!(said(&fx, Level::Ok, "+12.0 cm"), "{fx:?}");
    assert!(st.strikes.pending_landing.is_none());
    let r = &st.strikes.history[0];
    assert_eq!(st.strikes.history.len(), 1);
    assert!(r.hit);
    assert_eq!(r.landing_m, Some(target_m + 0.12));
    assert!((r.error_m.unwrap() - 0.12).abs() < 1e-12);
    assert_eq!(st.strikes.live.as_ref().unwrap().record, *r);
    // The same learning the CLI's --landing-m gives.
    let mut want = crate::strike::run::Feedback::for_profile(&p);
    want.learn(r);
    assert_eq!(st.strikes.feedback, want);
    assert_eq!(st.strikes.feedback.strikes_learned, 1);
    // The Bayesian filter's first step: the prior's variance (and a
    // strike's drift) against one strike's scatter and the tape's.
    let b = p.strike.feedback_range_m;
    let prior = b.prior.powi(2) + b.drift.powi(2);
    let k = prior / (prior + b.strike.powi(2) + p.strike.landing_tape_sigma_m.powi(2));
    assert!((st.strikes.feedback.corrections.range_m - k * 0.12).abs() < 1e-12);
    let sigma = st.strikes.feedback.sigma.unwrap().range_m;
    assert!((sigma - ((1.0 - k) * prior).sqrt()).abs() < 1e-12 && sigma < b.prior);
    // Nothing waits now.
    assert!(matches!(
        st.commit_landing(TypedLanding::range(2.0))
            .unwrap()
            .as_slice(),
        [Effect::Say(Level::Warn, _)]
    ));
    assert_eq!(st.strikes.history.len(), 1);
}

#[test]
fn a_skipped_landing_teaches_nothing() {
    let p = testkit::profile();
    let mut st = StrikeState::new(&p);
    st.on_strike(unseen_strike(&p));
    let fx = st.skip_landing();
    assert!(said(&fx, Level::Info, "teaches nothing"), "{fx:?}");
    assert_eq!(st.strikes.history.len(), 1);
    assert!(!st.strikes.history[0].hit);
    assert_eq!(st.strikes.history[0].landing_m, None);
    assert_eq!(st.strikes.feedback.strikes_learned, 0);
    assert_eq!(st.strikes.feedback.corrections, Default::default());
    assert!(st.skip_landing().is_empty(), "nothing left to skip");
    let v = VisionState::default();
    let cx = testkit::ctx(&p);
    let screen = testkit::draw(160, 40, |f, a, t| render(f, a, &st, &v, &cx, t));
    assert!(screen.contains("no landing"), "{screen}");
    // A strike whose ball the camera saw fall past the face (it never
    // entered `struck`) is never asked about.
    let mut seen = unseen_strike(&p);
    seen.record
        .states
        .retain(|(s, _)| *s != crate::strike::sequence::StrikeState::Struck);
    assert!(!seen.record.awaits_typed_landing());
    let fx = st.on_strike(seen);
    assert!(!fx.iter().any(|e| matches!(e, Effect::Input(_))), "{fx:?}");
    assert_eq!(st.strikes.history.len(), 2);
}

#[test]
fn two_cameras_only_on_the_simulated_rig_with_a_second_camera() {
    use crate::tui::feeds::rig::Request;
    use crate::tui::feeds::strike::StrikeCameras;
    let p = testkit::profile();
    assert!(p.camera2.is_some(), "the default profile has a [camera2]");
    let mut st = StrikeState::new(&p);
    assert!(!st.strikes.two_cameras, "one camera by default");
    let v = VisionState::default();
    let cx = testkit::ctx(&p);
    let screen = testkit::draw(160, 40, |f, a, t| render(f, a, &st, &v, &cx, t));
    assert!(screen.contains("one (c: two)"), "{screen}");
    let fx = st.update(&Action::ToggleCameras, &p, false);
    assert!(said(&fx, Level::Info, "two cameras"), "{fx:?}");
    assert!(st.strikes.two_cameras);
    let fx = st.start_strike();
    assert!(
        fx.iter()
            .any(|e| matches!(e, Effect::Worker(Request::StartStrike(o))
            if o.two_cameras && o.target_m == st.target_distance_m)),
        "{fx:?}"
    );
    let screen = testkit::draw(160, 40, |f, a, t| render(f, a, &st, &v, &cx, t));
    assert!(screen.contains("two, [camera2] too (c)"), "{screen}");
    // The strike's measured radial offset shows with two cameras.
    let mut u = unseen_strike(&p);
    u.two_cameras = true;
    u.finished = false;
    u.record.measured_offset_m = Some(0.034);
    st.on_strike(u);
    let screen = testkit::draw(160, 40, |f, a, t| render(f, a, &st, &v, &cx, t));
    assert!(screen.contains("radial (cam 2)"), "{screen}");
    assert!(screen.contains("+3.4 cm measured by [camera2]"), "{screen}");
    // Not while it runs; back to one afterwards.
    let fx = st.update(&Action::ToggleCameras, &p, false);
    assert!(said(&fx, Level::Warn, "a strike is running"), "{fx:?}");
    st.strikes.live = None;
    st.update(&Action::ToggleCameras, &p, false);
    assert!(!st.strikes.two_cameras);
    // Refused without a [camera2], and on a rig that is not simulated.
    st.strikes.cameras = StrikeCameras::Simulated { second: false };
    let fx = st.update(&Action::ToggleCameras, &p, false);
    assert!(said(&fx, Level::Warn, "no [camera2]"), "{fx:?}");
    assert!(!st.strikes.two_cameras);
    st.strikes.cameras = StrikeCameras::Live("live folder /tmp/cam".into());
    let fx = st.update(&Action::ToggleCameras, &p, false);
    assert!(said(&fx, Level::Warn, "for the simulated rig"), "{fx:?}");
    assert!(!st.strikes.two_cameras);
    let screen = testkit::draw(160, 40, |f, a, t| render(f, a, &st, &v, &cx, t));
    assert!(screen.contains("live folder /tmp/cam"), "{screen}");
}

#[test]
fn a_rig_without_a_strike_camera_says_how_to_give_one() {
    use crate::tui::feeds::strike::StrikeCameras;
    let p = testkit::profile();
    let mut st = StrikeState::new(&p);
    st.strikes.cameras = StrikeCameras::Missing;
    let fx = st.update(&Action::Strike, &p, true);
    assert!(said(&fx, Level::Error, "--camera-dir DIR"), "{fx:?}");
    assert!(said(&fx, Level::Error, "--device /dev/videoN"), "{fx:?}");
    assert!(!fx
        .iter()
        .any(|e| matches!(e, Effect::Worker(_) | Effect::Confirm(_))));
    let v = VisionState::default();
    let cx = testkit::ctx(&p);
    let screen = testkit::draw(160, 40, |f, a, t| render(f, a, &st, &v, &cx, t));
    assert!(
        screen.contains("start the console with --camera-dir DIR"),
        "{screen}"
    );
    assert!(screen.contains("or --device /dev/videoN"), "{screen}");
}
