//! The simulated rig: deterministic for a seed, balls that fly as the model
//! predicts, and a paddle that really meets the ball.
use ballstriker::control::trajectory::{plan_strike, Limits};
use ballstriker::model::ball::BallModel;
use ballstriker::profile::{self, Profile, EMBEDDED_DEFAULT};
use ballstriker::rig::sim::{samples, SimOptions, SimRig};
use ballstriker::rig::{AxisId, BallEvent, Command, ControllerKind, Rig, Telemetry};

fn prof(sets: &[&str]) -> Profile {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    profile::parse_with_overrides(EMBEDDED_DEFAULT, "test", &sets)
        .unwrap()
        .profile
}

fn run(rig: &mut SimRig, cmds: Vec<Command>, secs: f64) -> Vec<Telemetry> {
    for c in cmds {
        rig.send(c).unwrap();
    }
    let mut out = Vec::new();
    let mut left = secs;
    while left > 1e-9 {
        let d = left.min(0.05);
        out.extend(rig.run_for(d).unwrap());
        left -= d;
    }
    out
}

fn balls(t: &[Telemetry]) -> Vec<BallEvent> {
    t.iter()
        .filter_map(|x| {
            if let Telemetry::Ball(b) = x {
                Some(*b)
            } else {
                None
            }
        })
        .collect()
}

#[test]
fn same_seed_same_run() {
    let p = prof(&[]);
    let script = || {
        vec![
            Command::Arm,
            Command::SetPoint {
                axis: AxisId::Tilt,
                position_rad: 0.785,
            },
            Command::SetController {
                axis: AxisId::Pan,
                kind: ControllerKind::Lqg,
            },
            Command::SetPoint {
                axis: AxisId::Pan,
                position_rad: 0.4,
            },
            Command::Launch { speed_mps: None },
        ]
    };
    let mut a = SimRig::new(&p, SimOptions::simulated(11)).unwrap();
    let mut b = SimRig::new(&p, SimOptions::simulated(11)).unwrap();
    let ta = run(&mut a, script(), 2.0);
    let tb = run(&mut b, script(), 2.0);
    assert_eq!(ta, tb);
    let mut c = SimRig::new(&p, SimOptions::simulated(12)).unwrap();
    let tc = run(&mut c, script(), 2.0);
    assert_ne!(ta, tc, "a different seed gives different noise");
    assert_eq!(samples(&ta).count(), 2000);
}

#[test]
fn vertical_launch_crosses_the_zone_when_predicted() {
    let p = prof(&["launcher.angle_sigma_rad=0"]);
    let mut rig = SimRig::new(&p, SimOptions::simulated(1)).unwrap();
    let tel = run(
        &mut rig,
        vec![Command::Launch {
            speed_mps: Some(7.0),
        }],
        3.0,
    );
    let ev = balls(&tel);
    let launched = ev
        .iter()
        .find_map(|e| {
            if let BallEvent::Launched { t_s, .. } = e {
                Some(*t_s)
            } else {
                None
            }
        })
        .unwrap();
    let (crossed, speed) = ev
        .iter()
        .find_map(|e| {
            if let BallEvent::CrossedZone { t_s, speed_mps } = e {
                Some((*t_s, *speed_mps))
            } else {
                None
            }
        })
        .unwrap();
    let pred = BallModel::from_profile(&p)
        .predict(7.0, p.strike.zone_height_m)
        .unwrap();
    assert!(
        (crossed - launched - pred.strike_time_s).abs() <= 0.0015,
        "{} vs {}",
        crossed - launched,
        pred.strike_time_s
    );
    assert!((speed - pred.strike_speed_mps).abs() < 0.02);
    assert!(ev.iter().any(|e| matches!(e, BallEvent::Landed { .. })));
}

#[test]
fn a_planned_swing_strikes_the_ball() {
    let p = prof(&["launcher.angle_sigma_rad=0"]);
    let mut rig = SimRig::new(&p, SimOptions::simulated(2)).unwrap();
    let start = -1.2;
    let tilt = p.control.tilt_setpoint_rad;
    run(
        &mut rig,
        vec![
            Command::Arm,
            Command::SetPoint {
                axis: AxisId::Tilt,
                position_rad: tilt,
            },
            Command::SetController {
                axis: AxisId::Pan,
                kind: ControllerKind::Lqg,
            },
            Command::SetPoint {
                axis: AxisId::Pan,
                position_rad: start,
            },
        ],
        3.0,
    );
    let v0 = 7.0;
    let pred = BallModel::from_profile(&p)
        .predict(v0, p.strike.zone_height_m)
        .unwrap();
    let lim = Limits {
        velocity_max_rad_s: p.control.trajectory.pan_velocity_max_rad_s,
        accel_max_rad_s2: p.control.trajectory.pan_accel_max_rad_s2,
    };
    let plan = plan_strike(start, 0.0, pred.strike_time_s, 5.0, &lim).unwrap();
    let tel = run(
        &mut rig,
        vec![
            Command::Launch {
                speed_mps: Some(v0),
            },
            Command::Follow {
                axis: AxisId::Pan,
                trajectory: Box::new(plan.trajectory),
            },
        ],
        4.0,
    );
    let ev = balls(&tel);
    let struck = ev.iter().find_map(|e| {
        if let BallEvent::Struck {
            t_s,
            paddle_speed_mps,
            ball_speed_mps,
        } = e
        {
            Some((*t_s, *paddle_speed_mps, *ball_speed_mps))
        } else {
            None
        }
    });
    let (t, paddle, ball) = struck.unwrap_or_else(|| panic!("no strike: {ev:?}"));
    assert!(paddle > 0.8 && ball > 1.0, "{paddle} {ball}");
    assert!(t > 0.5);
    let landed = ev
        .iter()
        .find_map(|e| {
            if let BallEvent::Landed { distance_m, .. } = e {
                Some(*distance_m)
            } else {
                None
            }
        })
        .expect("lands");
    assert!(landed > 0.3, "{landed}");
    assert!(
        !ev.iter()
            .any(|e| matches!(e, BallEvent::CrossedZone { .. })),
        "struck before it fell through"
    );
}
