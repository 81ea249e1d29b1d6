use super::*;
use crate::checklist::{Outcome, Records, StepRecord};
use crate::tui::effect::Confirm;
use crate::tui::panes::testkit;

fn loaded() -> crate::profile::LoadedProfile {
    crate::profile::parse(crate::profile::EMBEDDED_DEFAULT, "t").unwrap()
}

/// Every step fresh but `stale`, each placed by `place`.
fn state(stale: &[Step], place: impl Fn(Step) -> Place) -> CalibrateState {
    let l = loaded();
    let mut recs = Records::default();
    for (i, step) in Step::ALL.into_iter().enumerate() {
        if stale.contains(&step) {
            continue;
        }
        let mut r = StepRecord::now(step, "sim", &l, Outcome::Ok);
        r.ran_at_unix_s = 1000.0 + i as f64;
        recs.push(r);
    }
    CalibrateState {
        rows: crate::checklist::status(&l, &recs, 2000.0),
        places: Step::ALL.iter().map(|s| (*s, place(*s))).collect(),
        ..Default::default()
    }
}

#[test]
fn n_runs_the_first_step_not_fresh_that_can_run_here_and_a_rig_step_asks_first() {
    let place = |s: Step| match s {
        Step::Drag => Place::Unavailable("no camera".into()),
        Step::FrictionPan => Place::Rig,
        _ => Place::Host,
    };
    let mut s = state(&[Step::Drag, Step::FrictionPan], place);
    // Drag is never run but cannot run here: the pan sweep is next.
    let e = s.update(&Action::RunNextStep);
    assert_eq!(
        e,
        vec![Effect::Confirm(Confirm::RunStep(Step::FrictionPan))]
    );
    assert_eq!(s.selected_step(), Step::FrictionPan);
    // Enter on drag says why not, and nothing runs.
    s.selected = 4;
    assert_eq!(s.selected_step(), Step::Drag);
    let e = s.update(&Action::RunStep);
    assert!(
        matches!(&e[..], [Effect::Say(Level::Warn, t)] if t.contains("drag cannot run here: no camera")),
        "{e:?}"
    );
    // A host step runs without asking.
    s.selected = 0;
    assert_eq!(
        s.update(&Action::RunStep),
        vec![Effect::RunStep(Step::HostCheck)]
    );
    // While a step runs, or a result waits, no other starts.
    s.started(Step::HostCheck);
    assert!(matches!(
        &s.update(&Action::RunStep)[..],
        [Effect::Say(Level::Warn, _)]
    ));
    assert_eq!(s.update(&Action::CancelStep), vec![Effect::CancelStep]);
    s.running = None;
    s.pending = Some(Pending {
        step: Step::HostCheck,
        result: StepResult::new("ok"),
        saved: vec![],
    });
    let e = s.update(&Action::RunNextStep);
    assert!(
        matches!(&e[..], [Effect::Say(Level::Warn, t)] if t.contains("accept (s) or reject (x)")),
        "{e:?}"
    );
    // Everything fresh: n says so.
    let mut all = state(&[], |_| Place::Host);
    assert!(
        matches!(&all.update(&Action::RunNextStep)[..], [Effect::Say(Level::Info, t)] if t.contains("fresh"))
    );
}

#[test]
fn accept_reject_and_undo_need_something_to_act_on() {
    let mut s = state(&[], |_| Place::Host);
    assert!(matches!(
        &s.update(&Action::AcceptStep)[..],
        [Effect::Say(Level::Warn, _)]
    ));
    assert!(matches!(
        &s.update(&Action::UndoStep)[..],
        [Effect::Say(Level::Warn, _)]
    ));
    s.pending = Some(Pending {
        step: Step::Latency,
        result: StepResult::new("fit").value("camera.latency_s", 0.0226),
        saved: vec![("camera.latency_s".into(), Some(0.03))],
    });
    assert_eq!(s.update(&Action::AcceptStep), vec![Effect::AcceptStep]);
    let e = s.update(&Action::RejectStep);
    assert!(s.pending.is_none());
    assert!(matches!(&e[..], [Effect::Say(Level::Info, t)] if t.contains("untouched")));
}

#[test]
fn progress_says_the_time_left_and_a_result_shows_beside_the_profile() {
    let r = Running {
        step: Step::Drag,
        fraction: 0.25,
        elapsed_s: 10.0,
    };
    assert_eq!(r.left_s(), Some(30.0));
    let t = view::progress_text(0.25, 10.0, r.left_s(), 8);
    assert!(
        t.contains("[██░░░░░░] 25 %") && t.contains("about 30 s left"),
        "{t}"
    );
    let p = Pending {
        step: Step::Drag,
        result: StepResult::new("fit")
            .value("ball.drag_coefficient", 0.52)
            .ci("ball.drag_coefficient", [0.5, 0.54])
            .value("camera.distance_m", 3.45),
        saved: vec![
            ("ball.drag_coefficient".into(), Some(0.47)),
            ("camera.distance_m".into(), Some(3.5)),
        ],
    };
    let lines = view::value_lines(&p);
    assert_eq!(
        lines[0],
        "ball.drag_coefficient 0.52 (profile 0.47, Δ +0.05) 95 % 0.5 – 0.54"
    );
    assert!(lines[1].starts_with("camera.distance_m 3.45 (profile 3.5, Δ -0.05)"));
    assert_eq!(p.writes().len(), 2);
    // Drawn at 80×24, the rows and the result show.
    let mut s = state(&[Step::Drag], |_| Place::Host);
    s.selected = 4;
    s.pending = Some(p);
    let p = testkit::profile();
    let screen = testkit::draw(80, 21, |f, a, th| render(f, a, &s, &testkit::ctx(&p), th));
    assert!(screen.contains("never"), "{screen}");
    assert!(screen.contains("result of drag"), "{screen}");
    assert!(screen.contains("Δ +0.05"), "{screen}");
}
