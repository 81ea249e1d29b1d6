use super::*;
use crate::tui::panes::testkit;

#[test]
fn selection_wraps_and_editing_the_axis_toggles_it_with_its_defaults() {
    let p = testkit::profile();
    let mut fr = FrictionState::new(&p);
    fr.update(&Action::SelectPrev, &p, false);
    assert_eq!(fr.field(), FrictionField::Steps);
    fr.update(&Action::SelectNext, &p, false);
    assert_eq!(fr.field(), FrictionField::Axis);
    assert!(fr.update(&Action::Edit, &p, false).is_empty());
    assert_eq!(fr.axis, AxisId::Tilt);
    let (lo, hi, n) = FrictionState::default_range(&p, AxisId::Tilt);
    assert_eq!((fr.v_min_v, fr.v_max_v, fr.steps), (lo, hi, n));
}

#[test]
fn each_axis_default_plan_is_within_the_servo_cap_and_the_sweep_takes_it() {
    use crate::tui::feeds::sweep::{IdentMachine, SweepError, SweepPlan};
    let p = testkit::profile();
    for axis in [AxisId::Pan, AxisId::Tilt] {
        let (lo, hi, steps) = FrictionState::default_range(&p, axis);
        let cap_v = crate::ident::sweep::voltage_cap_v(axis, &p);
        let ident_top_v = *crate::ident::sweep::SweepConfig::for_axis(axis, &p)
            .voltages_v
            .last()
            .unwrap();
        assert!(
            hi <= cap_v && hi > ident_top_v - 0.011,
            "{axis:?}: {hi} V, ident's top {ident_top_v} V, cap {cap_v} V"
        );
        let plan = |v_max_v| SweepPlan {
            axis,
            v_min_v: lo,
            v_max_v,
            steps,
            profile: Box::new(p.clone()),
        };
        plan(hi).check().unwrap();
        // What the worker builds from it is accepted by the ident module.
        assert!(IdentMachine::new(&plan(hi)).is_ok(), "{axis:?}");
        // Above the cap (the amplifier's maximum may be higher) is refused
        // by the pane, naming the cap.
        let e = plan(cap_v + 0.01).check().unwrap_err();
        assert!(matches!(e, SweepError::AboveAmplifier { .. }), "{e}");
        assert!(e.to_string().contains(&format!("{cap_v:.3} V")), "{e}");
    }
}

#[test]
fn editing_a_voltage_opens_an_entry_and_commits_are_checked() {
    let p = testkit::profile();
    let mut fr = FrictionState::new(&p);
    fr.update(&Action::SelectNext, &p, false);
    let fx = fr.update(&Action::Edit, &p, false);
    assert!(matches!(fx.as_slice(),
        [Effect::Input(i)] if i.target == InputTarget::Field(PaneId::Friction, 1)));
    let e = fr.commit(1, -1.0).unwrap_err();
    assert_eq!(
        e,
        FrictionInputError::NotPositive {
            field: FrictionField::MinVoltage,
            value_v: -1.0
        }
    );
    assert_eq!(e.to_string(), "must be positive, got -1");
    let e = fr.commit(2, 0.0).unwrap_err();
    assert!(matches!(
        e,
        FrictionInputError::NotPositive {
            field: FrictionField::MaxVoltage,
            ..
        }
    ));
    assert_eq!(
        fr.commit(3, 2.5).unwrap_err().to_string(),
        "a whole number from 3 to 50, got 2.5"
    );
    assert!(matches!(
        fr.commit(3, 60.0),
        Err(FrictionInputError::Steps {
            min: 3,
            max: 50,
            ..
        })
    ));
    fr.commit(1, 0.75).unwrap();
    fr.commit(3, 7.0).unwrap();
    assert_eq!((fr.v_min_v, fr.steps), (0.75, 7));
}

#[test]
fn a_sweep_needs_the_rig_armed_then_asks_the_worker() {
    let p = testkit::profile();
    let mut fr = FrictionState::new(&p);
    let fx = fr.update(&Action::StartSweep, &p, false);
    assert!(matches!(fx.as_slice(), [Effect::Say(Level::Warn, _)]));
    let fx = fr.update(&Action::StartSweep, &p, true);
    assert!(fx
        .iter()
        .any(|f| matches!(f, Effect::Worker(Request::StartSweep(_)))));
    assert!(fr.running());
    let fx = fr.update(&Action::Edit, &p, true);
    assert!(matches!(fx.as_slice(), [Effect::Say(Level::Warn, _)]));
    let fx = fr.update(&Action::CancelSweep, &p, true);
    assert!(fx.contains(&Effect::Worker(Request::CancelSweep)));
}

#[test]
fn saving_asks_only_with_a_fit() {
    let p = testkit::profile();
    let mut fr = FrictionState::new(&p);
    let fx = fr.update(&Action::SaveFriction, &p, true);
    assert!(matches!(fx.as_slice(), [Effect::Say(Level::Warn, _)]));
    fr.fit = Some(FrictionFit {
        axis: AxisId::Pan,
        positive: None,
        negative: None,
        note: None,
        breakaway_v: [None, None],
        fitted: None,
    });
    let fx = fr.update(&Action::SaveFriction, &p, true);
    assert_eq!(fx, vec![Effect::Confirm(Confirm::SaveFriction)]);
    // A fit without both directions saves nothing.
    let mut prof = p.clone();
    let fx = fr.save(None, &mut prof);
    assert!(matches!(fx.as_slice(), [Effect::Say(Level::Warn, _)]));
}

#[test]
fn the_view_draws_the_plan_and_the_fit_table() {
    let p = testkit::profile();
    let fr = FrictionState::new(&p);
    let cx = testkit::ctx(&p);
    let screen = testkit::draw(140, 36, |f, a, t| render(f, a, &fr, &cx, t));
    for want in [
        "sweep",
        "lowest |V|",
        "steps",
        "fit (95 % CI) vs profile",
        "torque",
    ] {
        assert!(screen.contains(want), "{want} missing:\n{screen}");
    }
    testkit::draw(20, 5, |f, a, t| render(f, a, &fr, &cx, t));
}
