use super::*;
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
    st.on_ball(
        BallEvent::Launched {
            t_s: 1.0,
            speed_mps: 8.0,
            tilt_from_vertical_rad: 0.0,
            azimuth_rad: 0.0,
        },
        false,
        &p,
    );
    let fx = st.on_ball(
        BallEvent::Landed {
            t_s: 3.0,
            distance_m: 5.0,
            range_m: 5.0,
            lateral_m: 0.0,
        },
        false,
        &p,
    );
    assert!(matches!(fx.as_slice(), [Effect::Say(Level::Info, _)]));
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
