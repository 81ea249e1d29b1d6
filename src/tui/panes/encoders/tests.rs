use super::*;
use crate::rig::{RigRefusal, Sample};
use crate::tui::panes::testkit;

fn sample(t: f64, pan: f64, torque: f64) -> Sample {
    Sample {
        t_s: t,
        position_rad: [pan, 0.0],
        reference_rad: [pan, 0.0],
        torque_nm: [torque, 0.0],
        armed: true,
        ..Default::default()
    }
}

#[test]
fn zoom_pause_and_axis_change_state_only() {
    let mut e = EncodersState::default();
    let w = e.window_s();
    assert!(e.update(&Action::ZoomIn, false).is_empty());
    assert!(e.window_s() < w);
    e.update(&Action::TogglePause, false);
    assert!(!e.push_samples(&[sample(0.0, 0.1, 0.0)]));
    assert_eq!(e.skipped, 1);
    e.update(&Action::TogglePause, false);
    assert_eq!(e.skipped, 0);
    e.update(&Action::ToggleAxis, false);
    assert_eq!(e.axis, AxisId::Tilt);
}

#[test]
fn a_step_needs_the_rig_armed_and_then_commands_a_set_point() {
    let mut e = EncodersState::default();
    e.push_samples(&[sample(0.0, 0.3, 0.5)]);
    let fx = e.update(&Action::Step(1.0), false);
    assert!(matches!(fx.as_slice(), [Effect::Say(Level::Warn, _)]));
    let fx = e.update(&Action::Step(1.0), true);
    let want = 0.3 + e.step_size_rad();
    assert!(
        fx.iter().any(|f| matches!(f,
        Effect::Rig(Command::SetPoint { axis: AxisId::Pan, position_rad })
            if (position_rad - want).abs() < 1e-6)),
        "{fx:?} want {want}"
    );
}

#[test]
fn set_points_outside_the_limits_are_refused() {
    let p = testkit::profile();
    let e = EncodersState::default();
    let far = p.pan.position_max_rad + 1.0;
    let err = e.commit_set_point(AxisId::Pan, far, &p, true).unwrap_err();
    assert!(matches!(
        err,
        SetPointError::OutsideLimits {
            axis: AxisId::Pan,
            ..
        }
    ));
    assert_eq!(
        err.to_string(),
        format!(
            "{far} rad is outside the pan limits [{}, {}] rad",
            p.pan.position_min_rad, p.pan.position_max_rad
        )
    );
    let err = e.commit_set_point(AxisId::Pan, 0.0, &p, false).unwrap_err();
    assert_eq!(err, SetPointError::NotArmed);
    assert_eq!(err.to_string(), "the rig is not armed (Esc, then A to arm)");
    let fx = e.commit_set_point(AxisId::Pan, 0.0, &p, true).unwrap();
    assert!(fx
        .iter()
        .any(|f| matches!(f, Effect::Rig(Command::SetPoint { .. }))));
}

#[test]
fn the_tilt_toggles_model_and_pid_and_a_refused_lqg_falls_back_to_pid() {
    let mut e = EncodersState::default();
    // The pan: model-based, then the report's PID, then the LQG.
    assert_eq!(e.controller[0], ControllerKind::Model);
    let fx = e.update(&Action::ToggleController, true);
    assert!(fx.contains(&Effect::Rig(Command::SetController {
        axis: AxisId::Pan,
        kind: ControllerKind::Pid
    })));
    let fx = e.update(&Action::ToggleController, true);
    assert!(fx.contains(&Effect::Rig(Command::SetController {
        axis: AxisId::Pan,
        kind: ControllerKind::Lqg
    })));
    // New gains whose LQG cannot be designed keep the LQG that runs.
    e.on_refused(&RigRefusal::GainsLqgDesign("r_torque = 0".into()));
    assert_eq!(e.controller[0], ControllerKind::Lqg);
    e.on_refused(&RigRefusal::LqgDesignFailed("r_torque = 0".into()));
    assert_eq!(e.controller[0], ControllerKind::Pid);
    e.update(&Action::ToggleAxis, true);
    assert_eq!(e.controller[1], ControllerKind::Model);
    let fx = e.update(&Action::ToggleController, true);
    assert!(fx.contains(&Effect::Rig(Command::SetController {
        axis: AxisId::Tilt,
        kind: ControllerKind::Pid
    })));
}

#[test]
fn begin_set_point_opens_an_entry_at_the_reference() {
    let mut e = EncodersState::default();
    e.push_samples(&[sample(0.0, 0.25, 0.0)]);
    let fx = e.update(&Action::BeginSetPoint, true);
    assert_eq!(
        fx,
        vec![Effect::Input(TextInput::new(
            InputTarget::SetPoint(AxisId::Pan),
            "0.250"
        ))]
    );
}

#[test]
fn the_view_draws_both_axes_and_the_window() {
    let p = testkit::profile();
    let mut e = EncodersState::default();
    let batch: Vec<Sample> = (0..100)
        .map(|i| sample(i as f64 * 0.01, 0.1, 0.0))
        .collect();
    e.push_samples(&batch);
    let cx = testkit::ctx(&p);
    let screen = testkit::draw(160, 40, |f, a, t| render(f, a, &e, &cx, t));
    for want in ["pan", "tilt", "position", "velocity", "torque", "window"] {
        assert!(screen.contains(want), "{want} missing:\n{screen}");
    }
    // Tiny areas draw nothing and do not panic.
    testkit::draw(3, 2, |f, a, t| render(f, a, &e, &cx, t));
}

/// The pane's charts put exactly the cells into the buffer that ratatui's
/// `Chart` would (text, colours and modifiers), for a busy minute of
/// samples in every window, autoscaled and fixed, wide and narrow.
#[test]
fn the_charts_draw_what_ratatuis_chart_draws() {
    use ratatui::backend::TestBackend;
    use ratatui::Terminal;
    let p = testkit::profile();
    let mut e = EncodersState::default();
    let w = std::f64::consts::TAU * 0.5;
    let batch: Vec<Sample> = (0..60_000)
        .map(|i| {
            let t = i as f64 * 0.001;
            Sample {
                t_s: t,
                position_rad: [0.5 * (w * t).sin(), 0.78 + 0.01 * (3.0 * t).cos()],
                velocity_est_rad_s: [0.5 * w * (w * t).cos(), -0.03 * (3.0 * t).sin()],
                reference_rad: [0.5 * (w * t).sin(), 0.785],
                torque_nm: [0.1 * (w * t).cos() + 0.02 * (40.0 * t).sin(), 0.3],
                armed: true,
                ..Default::default()
            }
        })
        .collect();
    e.push_samples(&batch);
    let cx = testkit::ctx(&p);
    let theme = crate::tui::theme::Theme::builtin("dark").unwrap();
    let draw = |e: &EncodersState, w: u16, h: u16, theirs: bool| {
        super::view::RATATUI_CHART.set(theirs);
        let mut term = Terminal::new(TestBackend::new(w, h)).unwrap();
        term.draw(|f| render(f, f.area(), e, &cx, &theme)).unwrap();
        super::view::RATATUI_CHART.set(false);
        term.backend().buffer().clone()
    };
    let mut compared = 0;
    for window in 0..WINDOWS_S.len() {
        e.window_index = window;
        for autoscale in [true, false] {
            e.autoscale = autoscale;
            e.fixed_ranges[0][1] = Some((-0.2, 0.2));
            for (w, h) in [(200, 60), (120, 40), (80, 24)] {
                let (mine, theirs) = (draw(&e, w, h, false), draw(&e, w, h, true));
                assert_eq!(
                    mine, theirs,
                    "window {window}, autoscale {autoscale}, {w}×{h}"
                );
                compared += 1;
            }
        }
    }
    assert_eq!(compared, WINDOWS_S.len() * 6);
}

#[test]
fn home_holds_the_axis_at_zero_when_armed_and_says_why_not_when_not() {
    let mut e = EncodersState::default();
    let fx = e.update(&Action::HomeAxis, true);
    assert!(fx.contains(&Effect::Rig(Command::SetPoint {
        axis: AxisId::Pan,
        position_rad: 0.0
    })));
    let fx = e.update(&Action::HomeAxis, false);
    assert!(fx.iter().all(|f| !matches!(f, Effect::Rig(_))), "{fx:?}");
}
