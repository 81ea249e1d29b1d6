use super::*;
use crate::tui::panes::testkit;

#[test]
fn updates_fill_the_state_and_a_fit_is_handed_on() {
    let mut v = VisionState::default();
    assert!(v
        .ingest(VisionUpdate::Source("simulated camera".into()))
        .is_none());
    let fit = LaunchFit {
        v0_mps: 7.0,
        v0_sigma_mps: 0.2,
        launch_t_s: 0.5,
        points: 9,
    };
    assert_eq!(v.ingest(VisionUpdate::Fit(fit)), Some(fit));
    assert_eq!(v.fit, Some(fit));
    v.ingest(VisionUpdate::Error("camera lost".into()));
    assert_eq!(v.error.as_deref(), Some("camera lost"));
    v.ingest(VisionUpdate::TrackReset);
    assert!(v.fit.is_none() && v.track.is_empty());
}

#[test]
fn the_view_draws_the_detection_and_the_track() {
    let p = testkit::profile();
    let mut v = VisionState::default();
    v.ingest(VisionUpdate::Source("simulated camera".into()));
    let cx = testkit::ctx(&p);
    let screen = testkit::draw(160, 40, |f, a, t| render(f, a, &v, &cx, t));
    for want in ["detection", "simulated camera", "track"] {
        assert!(screen.contains(want), "{want} missing:\n{screen}");
    }
    testkit::draw(5, 2, |f, a, t| render(f, a, &v, &cx, t));
}

fn detector_view() -> DetectorView {
    DetectorView {
        background_frames: Some(9),
        background_frames_missing: 0,
        noise_median: 1.25,
        noise_p99: 2.5,
        background_max_level: 61.0,
        threshold_grey: Some(8.0),
        colour_contrast_bgr: [150.0, 160.0, 170.0],
        colour_direction_bgr: [0.56, 0.58, 0.6],
        colour_samples: 5,
        colour_settled: true,
        roi_px: Some(crate::tui::feeds::vision::PixelRect {
            x: 256,
            y: 0,
            width: 128,
            height: 480,
        }),
        searched_px: None,
        preview_cell_px: 10,
    }
}

fn with_detector() -> VisionState {
    let mut v = VisionState::default();
    v.ingest(VisionUpdate::Source("simulated camera".into()));
    v.ingest(VisionUpdate::Preview(Bitmap::new(64, 48)));
    v.ingest(VisionUpdate::Detector(detector_view()));
    v
}

#[test]
fn the_view_shows_the_adaptive_detector_at_both_sizes() {
    let p = testkit::profile();
    let cx = testkit::ctx(&p);
    let v = with_detector();
    let wide = testkit::draw(120, 40, |f, a, t| render(f, a, &v, &cx, t));
    for want in [
        "background",
        "9 fr, σ 1.2, p99 2.5",
        "threshold",
        "8.0 grey",
        "ball colour",
        "██ B150 G160 R170",
        "learnt from 5",
        "roi (px)",
        "x 256..384 y 0..480",
    ] {
        assert!(wide.contains(want), "{want} missing at 120x40:\n{wide}");
    }
    // The band is drawn on the preview.
    assert!(wide.contains('┊'), "no ROI on the preview:\n{wide}");
    let small = testkit::draw(80, 24, |f, a, t| render(f, a, &v, &cx, t));
    for want in ["bg 9 fr, noise 1.2", "thr 8.0 grey", "██", "learnt from 5"] {
        assert!(small.contains(want), "{want} missing at 80x24:\n{small}");
    }
    assert!(small.contains('┊'), "no ROI on the preview:\n{small}");
    // Before a background exists, it says how far learning is.
    let mut learning = with_detector();
    learning.detector = Some(DetectorView {
        background_frames: None,
        background_frames_missing: 4,
        threshold_grey: None,
        colour_samples: 0,
        colour_settled: false,
        ..detector_view()
    });
    let s = testkit::draw(120, 40, |f, a, t| render(f, a, &learning, &cx, t));
    assert!(s.contains("learning: 4 to go"), "{s}");
    assert!(s.contains("not learnt"), "{s}");
}

#[test]
fn the_swatch_is_the_learnt_colour_at_full_scale() {
    let d = DetectorView {
        colour_contrast_bgr: [20.0, 100.0, 50.0],
        colour_samples: 3,
        ..detector_view()
    };
    assert_eq!(d.swatch_rgb(), (128, 255, 51));
    let white = DetectorView {
        colour_samples: 0,
        colour_direction_bgr: [0.577, 0.577, 0.577],
        ..detector_view()
    };
    assert_eq!(white.swatch_rgb(), (255, 255, 255));
}

#[test]
fn b_relearns_the_background_through_the_control() {
    use crate::tui::action::{Action, PaneId};
    use crate::tui::keymap::{Keymap, Mode};
    use crossterm::event::{KeyCode, KeyEvent, KeyModifiers};
    let km = Keymap::default();
    let key = KeyEvent::new(KeyCode::Char('b'), KeyModifiers::NONE);
    assert_eq!(
        km.resolve(Mode::Normal(PaneId::Vision), &key),
        Some(Action::RelearnBackground)
    );
    assert!(km
        .help(PaneId::Vision)
        .iter()
        .any(|(k, h)| k == "b" && h.contains("re-learn the background")));
    // No live pipeline: a warning, nothing else.
    let mut v = with_detector();
    let fx = v.update(&Action::RelearnBackground, ready_gate());
    assert!(matches!(&fx[..], [Effect::Say(Level::Warn, _)]), "{fx:?}");
    // With one: the flag is raised for the worker and the track forgotten.
    let flag = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    v.control = Some(VisionControl::new(flag.clone()));
    v.track.push(TrackPoint {
        t_s: 1.0,
        height_m: 0.5,
    });
    let fx = v.update(&Action::RelearnBackground, ready_gate());
    assert!(matches!(&fx[..], [Effect::Say(Level::Info, _)]), "{fx:?}");
    assert!(flag.load(std::sync::atomic::Ordering::Relaxed));
    assert!(v.control.as_ref().unwrap().relearn_pending());
    assert!(v.track.is_empty());
}

fn ready_gate() -> CalibGate<'static> {
    CalibGate {
        unavailable: None,
        armed: true,
        latched: None,
    }
}

fn latency_result() -> LaunchCalibration {
    use crate::sim::launch_calib::LatencyCalibration;
    use crate::vision::track::LatencyFit;
    LaunchCalibration::Latency(LatencyCalibration {
        fit: LatencyFit {
            latency_s: 0.02101,
            latency_sigma_s: 0.00014,
            per_launch_spread_s: 0.00045,
            launches_used: 10,
            points_used: 360,
            residual_rms_m: 0.001,
        },
        profile_latency_s: 0.030,
        truth_latency_s: 0.02263,
    })
}

fn drag_result() -> LaunchCalibration {
    use crate::sim::launch_calib::DragCalibration;
    use crate::vision::track::DragFit;
    LaunchCalibration::Drag(DragCalibration {
        fit: DragFit {
            k_per_m: 0.1,
            k_sigma_per_m: 0.0004,
            height_scale: 1.0077,
            height_scale_sigma: 0.0002,
            launches_used: 10,
            points_used: 370,
            residual_rms_m: 0.00096,
        },
        drag_coefficient: 0.4727,
        drag_coefficient_sigma: 0.0018,
        drag_coefficient_ci95: [0.4692, 0.4762],
        camera_distance_m: 1.4888,
        camera_distance_ci95_m: [1.4885, 1.4891],
        profile_drag_coefficient: 0.45,
        truth_drag_coefficient: 0.4776,
        world_drag_coefficient: 0.4801,
    })
}

#[test]
fn l_and_c_start_a_calibration_and_are_refused_while_one_runs() {
    use crate::tui::action::{Action, PaneId};
    use crate::tui::keymap::{Keymap, Mode};
    use crossterm::event::{KeyCode, KeyEvent, KeyModifiers};
    let km = Keymap::default();
    let key = |c| KeyEvent::new(KeyCode::Char(c), KeyModifiers::SHIFT);
    let mode = Mode::Normal(PaneId::Vision);
    assert_eq!(km.resolve(mode, &key('L')), Some(Action::CalibrateLatency));
    assert_eq!(km.resolve(mode, &key('C')), Some(Action::CalibrateDrag));
    let plain = KeyEvent::new(KeyCode::Char('s'), KeyModifiers::NONE);
    assert_eq!(km.resolve(mode, &plain), Some(Action::SaveCalibration));
    let help = km.help(PaneId::Vision);
    for (k, want) in [
        ("L", "calibrate the camera latency"),
        ("C", "calibrate the drag"),
        ("s", "save the calibration"),
    ] {
        assert!(
            help.iter().any(|(hk, h)| hk == k && h.contains(want)),
            "{k}: {help:?}"
        );
    }
    // Elsewhere the keys keep their own meaning (D stays disarm).
    assert_eq!(km.resolve(mode, &key('D')), Some(Action::Disarm));

    let mut v = VisionState::default();
    let fx = v.update(&Action::CalibrateLatency, ready_gate());
    assert_eq!(fx, vec![Effect::Calibrate(LaunchCalibKind::Latency)]);
    // The app starts the job; a second one is refused while it runs.
    v.calibration_started(LaunchCalibKind::Latency, 10);
    v.on_calibration(CalibUpdate::Progress {
        kind: LaunchCalibKind::Latency,
        done: 3,
        of: 10,
    });
    for a in [Action::CalibrateLatency, Action::CalibrateDrag] {
        let fx = v.update(&a, ready_gate());
        match &fx[..] {
            [Effect::Say(Level::Warn, t)] => {
                assert!(t.contains("running (launch 4 of 10)"), "{t}")
            }
            other => panic!("not refused: {other:?}"),
        }
    }
    let fx = v.update(&Action::SaveCalibration, ready_gate());
    assert!(
        matches!(&fx[..], [Effect::Say(Level::Warn, t)] if t.contains("still running")),
        "{fx:?}"
    );
    // Finished: a new one may start.
    let said = v.on_calibration(CalibUpdate::Finished(
        LaunchCalibKind::Latency,
        Ok(latency_result()),
    ));
    assert!(
        matches!(&said, Some(Effect::Say(Level::Ok, t)) if t.contains("21.01 ms") && t.contains("s saves")),
        "{said:?}"
    );
    assert_eq!(
        v.update(&Action::CalibrateDrag, ready_gate()),
        vec![Effect::Calibrate(LaunchCalibKind::Drag)]
    );
}

#[test]
fn a_calibration_on_a_disarmed_latched_or_unable_rig_says_why() {
    use crate::rig::{Trip, TripReason};
    use crate::tui::action::Action;
    let mut v = VisionState::default();
    let said = |fx: Vec<Effect>| match &fx[..] {
        [Effect::Say(Level::Warn, t)] => t.clone(),
        other => panic!("not refused: {other:?}"),
    };
    let disarmed = CalibGate {
        armed: false,
        ..ready_gate()
    };
    let t = said(v.update(&Action::CalibrateLatency, disarmed));
    assert!(t.contains("disarmed") && t.contains("A arms"), "{t}");
    let trip = Trip {
        reason: TripReason::EStop,
        axis: None,
        t_s: 1.0,
        value: 0.0,
    };
    let latched = CalibGate {
        latched: Some(&trip),
        ..ready_gate()
    };
    let t = said(v.update(&Action::CalibrateDrag, latched));
    assert!(t.contains("e-stopped") && t.contains("R clears"), "{t}");
    let unable = CalibGate {
        unavailable: Some(crate::sim::launch_calib::NEEDS_SIM_RIG),
        ..ready_gate()
    };
    let t = said(v.update(&Action::CalibrateLatency, unable));
    assert!(t.contains("simulated rig"), "{t}");
    assert!(v.calibration.is_none());
}

#[test]
fn progress_and_results_render_at_both_sizes() {
    let p = testkit::profile();
    let cx = testkit::ctx(&p);
    let mut v = with_detector();
    v.calibration_started(LaunchCalibKind::Drag, 10);
    v.on_calibration(CalibUpdate::Progress {
        kind: LaunchCalibKind::Drag,
        done: 2,
        of: 10,
    });
    for (w, h) in [(80, 24), (120, 40)] {
        let s = testkit::draw(w, h, |f, a, t| render(f, a, &v, &cx, t));
        assert!(s.contains("drag: launch 3 of 10"), "{w}x{h}:\n{s}");
    }
    v.on_calibration(CalibUpdate::Finished(
        LaunchCalibKind::Latency,
        Ok(latency_result()),
    ));
    let small = testkit::draw(80, 24, |f, a, t| render(f, a, &v, &cx, t));
    assert!(
        small.contains("latency 21.01 ± 0.14 ms · truth 22.63 · profile 30.00 · s saves"),
        "{small}"
    );
    let wide = testkit::draw(120, 40, |f, a, t| render(f, a, &v, &cx, t));
    for want in [
        "21.01 ± 0.14 ms",
        "world truth",
        "22.63 ms",
        "30.00 ms",
        "s saves it",
    ] {
        assert!(wide.contains(want), "{want} missing at 120x40:\n{wide}");
    }
    v.on_calibration(CalibUpdate::Finished(
        LaunchCalibKind::Drag,
        Ok(drag_result()),
    ));
    let small = testkit::draw(80, 24, |f, a, t| render(f, a, &v, &cx, t));
    assert!(
        small.contains("Cd 0.4727 (CI 0.4692–0.4762) · truth 0.4776 · profile 0.4500"),
        "{small}"
    );
    let wide = testkit::draw(120, 40, |f, a, t| render(f, a, &v, &cx, t));
    for want in [
        "0.4727 (10 launches)",
        "0.4692–0.4762",
        "0.4776",
        "1.4888 m",
    ] {
        assert!(wide.contains(want), "{want} missing at 120x40:\n{wide}");
    }
    v.on_calibration(CalibUpdate::Finished(
        LaunchCalibKind::Drag,
        Err(CalibError::Failed("track fit: too few points".into())),
    ));
    let small = testkit::draw(80, 24, |f, a, t| render(f, a, &v, &cx, t));
    assert!(
        small.contains("drag calibration failed: track fit"),
        "{small}"
    );
}

#[test]
fn the_confirmed_save_writes_through_the_editor_keeping_comments() {
    use crate::tui::action::Action;
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("rig.toml");
    let original = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("profiles/rpi-2006.toml"),
    )
    .unwrap();
    std::fs::write(&path, &original).unwrap();
    let mut profile = crate::profile::load(path.to_str().unwrap(), &[])
        .unwrap()
        .profile;
    let mut v = VisionState::default();
    // Nothing to save yet.
    let fx = v.update(&Action::SaveCalibration, ready_gate());
    assert!(matches!(&fx[..], [Effect::Say(Level::Info, _)]), "{fx:?}");
    v.on_calibration(CalibUpdate::Finished(
        LaunchCalibKind::Drag,
        Ok(drag_result()),
    ));
    // s asks first.
    assert_eq!(
        v.update(&Action::SaveCalibration, ready_gate()),
        vec![Effect::Confirm(Confirm::SaveCalibration(
            LaunchCalibKind::Drag
        ))]
    );
    // (A save from the built-in copy makes the rig's own profile: the
    // console test `a_save_from_the_embedded_profile_makes_the_rigs_own_profile`.)
    // Yes: written, comments kept, the live profile updated.
    let fx = v.save_calibration(Some(&path), &mut profile);
    assert!(
        matches!(&fx[..], [Effect::Say(Level::Ok, t)] if t.contains("ball.drag_coefficient")),
        "{fx:?}"
    );
    let written = std::fs::read_to_string(&path).unwrap();
    let comments = |s: &str| {
        s.lines()
            .filter(|l| l.trim_start().starts_with('#'))
            .count()
    };
    assert!(comments(&original) > 0);
    assert_eq!(comments(&written), comments(&original));
    let reloaded = crate::profile::load(path.to_str().unwrap(), &[])
        .unwrap()
        .profile;
    assert_eq!(reloaded.ball.drag_coefficient, 0.4727);
    assert_eq!(reloaded.camera.distance_m, 1.4888);
    assert_eq!(reloaded.camera.latency_s, profile.camera.latency_s);
    assert_eq!(profile.ball.drag_coefficient, 0.4727);
    assert!(matches!(
        v.calibration,
        Some(CalibJob::Done { saved: true, .. })
    ));
    let fx = v.update(&Action::SaveCalibration, ready_gate());
    assert!(
        matches!(&fx[..], [Effect::Say(Level::Info, t)] if t.contains("already")),
        "{fx:?}"
    );
    let wide = testkit::draw(120, 40, |f, a, t| {
        render(f, a, &v, &testkit::ctx(&profile), t)
    });
    assert!(wide.contains("saved to the profile"), "{wide}");
}

/// A calibration the e-stop cancelled says so in the pane (both layouts)
/// and on the status line, and a new one may start.
#[test]
fn a_cancelled_calibration_says_cancelled_by_estop() {
    use crate::tui::action::Action;
    let p = testkit::profile();
    let cx = testkit::ctx(&p);
    let mut v = VisionState::default();
    assert_eq!(
        v.update(&Action::CalibrateLatency, ready_gate()),
        vec![Effect::Calibrate(LaunchCalibKind::Latency)]
    );
    v.calibration_started(LaunchCalibKind::Latency, 10);
    v.on_calibration(CalibUpdate::Progress {
        kind: LaunchCalibKind::Latency,
        done: 2,
        of: 10,
    });
    let said = v.on_calibration(CalibUpdate::Finished(
        LaunchCalibKind::Latency,
        Err(CalibError::Cancelled),
    ));
    assert_eq!(
        said,
        Some(Effect::Say(
            Level::Warn,
            "camera latency calibration cancelled by e-stop".into()
        ))
    );
    assert_eq!(
        v.calibration,
        Some(CalibJob::Cancelled {
            kind: LaunchCalibKind::Latency
        })
    );
    assert!(!v.calibrating());
    for (w, h) in [(80, 24), (120, 40)] {
        let s = testkit::draw(w, h, |f, a, t| render(f, a, &v, &cx, t));
        assert!(s.contains("cancelled by e-stop"), "{w}x{h}:\n{s}");
    }
    // Nothing to save, and a new run may start.
    let fx = v.update(&Action::SaveCalibration, ready_gate());
    assert!(matches!(&fx[..], [Effect::Say(Level::Info, _)]), "{fx:?}");
    assert_eq!(
        v.update(&Action::CalibrateDrag, ready_gate()),
        vec![Effect::Calibrate(LaunchCalibKind::Drag)]
    );
}
