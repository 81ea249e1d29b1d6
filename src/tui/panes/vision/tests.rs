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
    let fx = v.update(&Action::RelearnBackground);
    assert!(matches!(&fx[..], [Effect::Say(Level::Warn, _)]), "{fx:?}");
    // With one: the flag is raised for the worker and the track forgotten.
    let flag = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    v.control = Some(VisionControl::new(flag.clone()));
    v.track.push(TrackPoint {
        t_s: 1.0,
        height_m: 0.5,
    });
    let fx = v.update(&Action::RelearnBackground);
    assert!(matches!(&fx[..], [Effect::Say(Level::Info, _)]), "{fx:?}");
    assert!(flag.load(std::sync::atomic::Ordering::Relaxed));
    assert!(v.control.as_ref().unwrap().relearn_pending());
    assert!(v.track.is_empty());
}

/// `L` and `C` are the checklist's latency and drag steps: the pane asks
/// the console to open the Calibrate pane on them (which runs them on the
/// console's rig), and keeps no calibration of its own; `s` is no Vision key.
#[test]
fn l_and_c_open_the_checklists_latency_and_drag_steps() {
    use crate::tui::action::{Action, PaneId};
    use crate::tui::keymap::{Keymap, Mode};
    use crossterm::event::{KeyCode, KeyEvent, KeyModifiers};
    let km = Keymap::default();
    let key = |c| KeyEvent::new(KeyCode::Char(c), KeyModifiers::SHIFT);
    let mode = Mode::Normal(PaneId::Vision);
    assert_eq!(km.resolve(mode, &key('L')), Some(Action::CalibrateLatency));
    assert_eq!(km.resolve(mode, &key('C')), Some(Action::CalibrateDrag));
    let help = km.help(PaneId::Vision);
    for (k, want) in [("L", "latency step"), ("C", "drag step")] {
        assert!(
            help.iter()
                .any(|(hk, h)| hk == k && h.contains(want) && h.contains("pane 6")),
            "{k}: {help:?}"
        );
    }
    assert!(!help.iter().any(|(k, _)| k == "s"), "{help:?}");
    // Elsewhere the keys keep their own meaning (D stays disarm).
    assert_eq!(km.resolve(mode, &key('D')), Some(Action::Disarm));

    let mut v = VisionState::default();
    assert_eq!(
        v.update(&Action::CalibrateLatency),
        vec![Effect::OpenStep(Step::Latency)]
    );
    assert_eq!(
        v.update(&Action::CalibrateDrag),
        vec![Effect::OpenStep(Step::Drag)]
    );
}
