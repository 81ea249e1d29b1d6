use super::*;
use crate::tui::panes::testkit;

fn designer() -> Designer {
    lqg_designer()
}

#[test]
fn a_draft_is_applied_undone_and_resent() {
    let p = testkit::profile();
    let d = designer();
    let mut g = GainsState::new(&p);
    g.redesign(&p, &d);
    assert!(g.design.is_ok());
    let kp = g.field().get(&g.draft);
    g.commit(0, kp * 2.0, &p, &d).unwrap();
    assert!(g.draft_pending());
    let fx = g.update(&Action::ApplyGains, &p, &d);
    assert!(fx
        .iter()
        .any(|f| matches!(f, Effect::Rig(Command::SetGains(s)) if **s == g.applied)));
    assert!(!g.draft_pending());
    let fx = g.update(&Action::Undo, &p, &d);
    assert!(fx
        .iter()
        .any(|f| matches!(f, Effect::Rig(Command::SetGains(_)))));
    assert_eq!(GainField::Kp(0).get(&g.applied), kp);
}

#[test]
fn bad_values_are_rejected_and_noted() {
    let p = testkit::profile();
    let d = designer();
    let mut g = GainsState::new(&p);
    let e = g.commit(0, -1.0, &p, &d).unwrap_err();
    assert!(
        matches!(
            e,
            GainInputError::Rule {
                field: GainField::Kp(0),
                source: GainError::Negative { .. }
            }
        ),
        "{e:?}"
    );
    assert_eq!(e.to_string(), "must be zero or positive, got -1");
    let r_torque = GainField::ALL
        .iter()
        .position(|f| *f == GainField::LqrRTorque)
        .unwrap();
    let e = g.commit(r_torque, 0.0, &p, &d).unwrap_err();
    assert!(
        matches!(
            e,
            GainInputError::Rule {
                field: GainField::LqrRTorque,
                source: GainError::NotPositive { .. }
            }
        ),
        "{e:?}"
    );
    assert_eq!(e.to_string(), "must be positive, got 0");
    g.note_rejected(0, &"must be zero or positive");
    assert!(g.rejected.as_deref().unwrap().starts_with("kp:"));
    assert!(!g.draft_pending());
}

#[test]
fn save_asks_only_for_applied_changes() {
    let p = testkit::profile();
    let d = designer();
    let mut g = GainsState::new(&p);
    g.redesign(&p, &d);
    let fx = g.update(&Action::SaveGains, &p, &d);
    assert!(matches!(fx.as_slice(), [Effect::Say(Level::Info, _)]));
    let kp = GainField::Kp(0).get(&g.draft);
    g.commit(0, kp * 2.0 + 1.0, &p, &d).unwrap();
    let fx = g.update(&Action::SaveGains, &p, &d);
    assert!(matches!(fx.as_slice(), [Effect::Say(Level::Warn, _)]));
    g.update(&Action::ApplyGains, &p, &d);
    let fx = g.update(&Action::SaveGains, &p, &d);
    assert_eq!(fx, vec![Effect::Confirm(Confirm::SaveGains)]);
    // From the built-in copy: the rig's own profile is made (in this test
    // process's own folder), never the shipped one.
    let fx = g.save(None);
    assert!(
        matches!(fx.as_slice(), [Effect::Say(Level::Ok, t)] if t.contains("made from <embedded>")),
        "{fx:?}"
    );
}

#[test]
fn edit_opens_an_entry_for_the_selected_gain() {
    let p = testkit::profile();
    let d = designer();
    let mut g = GainsState::new(&p);
    g.update(&Action::SelectNext, &p, &d);
    let fx = g.update(&Action::Edit, &p, &d);
    assert!(matches!(fx.as_slice(),
        [Effect::Input(i)] if i.target == InputTarget::Field(PaneId::Gains, 1)));
}

#[test]
fn the_view_draws_the_table_and_the_design() {
    let p = testkit::profile();
    let mut g = GainsState::new(&p);
    g.redesign(&p, &designer());
    let cx = testkit::ctx(&p);
    let screen = testkit::draw(140, 36, |f, a, t| render(f, a, &g, &cx, t));
    for want in [
        "gains (Enter edits, a applies)",
        "design",
        "pan PID",
        "tilt PID",
        "kp",
    ] {
        assert!(screen.contains(want), "{want} missing:\n{screen}");
    }
    testkit::draw(10, 3, |f, a, t| render(f, a, &g, &cx, t));
}
