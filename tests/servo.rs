//! The servo loop's safety layer: every trip, the e-stop latch and re-arm,
//! the watchdog, and a property test that commanded torque never exceeds the
//! profile's limit whatever the gains and references.
use ballstriker::control::servo::{ServoConfig, ServoLoop};
use ballstriker::control::trajectory::Trajectory;
use ballstriker::profile::{self, Profile, EMBEDDED_DEFAULT};
use ballstriker::rig::sim::{samples, SimOptions, SimRig};
use ballstriker::rig::{
    AxisId, AxisMode, Command, ControllerKind, GainSet, Rig, Telemetry, TripReason, VoltageProgram,
};
use proptest::prelude::*;

fn prof() -> Profile {
    profile::parse(EMBEDDED_DEFAULT, "test").unwrap().profile
}

fn prof_with(sets: &[&str]) -> Profile {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    profile::parse_with_overrides(EMBEDDED_DEFAULT, "test", &sets)
        .unwrap()
        .profile
}

fn trips_of(tel: &[Telemetry]) -> Vec<ballstriker::rig::Trip> {
    tel.iter()
        .filter_map(|t| {
            if let Telemetry::Trip(x) = t {
                Some(*x)
            } else {
                None
            }
        })
        .collect()
}

fn run(rig: &mut SimRig, cmds: Vec<Command>, secs: f64) -> Vec<Telemetry> {
    for c in cmds {
        rig.send(c).unwrap();
    }
    let mut all = Vec::new();
    let mut left = secs;
    while left > 1e-9 {
        let d = left.min(0.1);
        all.extend(rig.run_for(d).unwrap());
        left -= d;
    }
    all
}

fn assert_zero_after_trip(tel: &[Telemetry]) {
    let s: Vec<_> = samples(tel).collect();
    let k = s.iter().position(|x| x.tripped).expect("a tripped sample");
    for x in &s[k..] {
        assert_eq!(
            x.torque_nm,
            [0.0, 0.0],
            "torque after the trip at {}",
            x.t_s
        );
        assert!(!x.armed);
    }
}

#[test]
fn velocity_limit_trips_and_zeroes_torque() {
    let p = prof_with(&["pan.velocity_limit_rad_s=20"]);
    let mut rig = SimRig::new(&p, SimOptions::simulated(1)).unwrap();
    let v = VoltageProgram {
        kick_voltage_v: 8.0,
        kick_duration_s: 0.002,
        hold_voltage_v: 8.0,
    };
    let tel = run(
        &mut rig,
        vec![
            Command::Arm,
            Command::Voltage {
                axis: AxisId::Pan,
                program: v,
            },
        ],
        8.0,
    );
    let trips = trips_of(&tel);
    assert_eq!(trips.len(), 1, "{trips:?}");
    assert_eq!(trips[0].reason, TripReason::VelocityLimit);
    assert_eq!(trips[0].axis, Some(AxisId::Pan));
    assert!(trips[0].value.abs() > 20.0);
    assert_zero_after_trip(&tel);
}

#[test]
fn position_limit_trips_in_closed_loop_and_on_limited_axes() {
    // A pan limited to ±1 rad without continuous rotation: open-loop voltage runs into it.
    let p = prof_with(&[
        "pan.continuous_rotation=false",
        "pan.position_min_rad=-1.0",
        "pan.position_max_rad=1.0",
    ]);
    let mut rig = SimRig::new(&p, SimOptions::simulated(1)).unwrap();
    let v = VoltageProgram {
        kick_voltage_v: 4.0,
        kick_duration_s: 0.002,
        hold_voltage_v: 4.0,
    };
    let tel = run(
        &mut rig,
        vec![
            Command::Arm,
            Command::Voltage {
                axis: AxisId::Pan,
                program: v,
            },
        ],
        3.0,
    );
    let trips = trips_of(&tel);
    assert_eq!(
        trips.first().map(|t| t.reason),
        Some(TripReason::PositionLimit),
        "{trips:?}"
    );
    assert!(trips[0].value > 1.0);
    assert_zero_after_trip(&tel);
    // And a set point outside the limits is refused outright.
    let mut rig = SimRig::new(&p, SimOptions::simulated(1)).unwrap();
    let tel = run(
        &mut rig,
        vec![
            Command::Arm,
            Command::SetPoint {
                axis: AxisId::Pan,
                position_rad: 2.0,
            },
        ],
        0.01,
    );
    assert!(tel.iter().any(|t| matches!(t, Telemetry::Refused { .. })));
}

#[test]
fn following_error_trips() {
    // The report's pan PID cannot follow a fast sine: the following error trips it.
    let p = prof();
    let mut rig = SimRig::new(&p, SimOptions::simulated(1)).unwrap();
    let sine = Trajectory::Sine {
        center_rad: 0.0,
        amplitude_rad: 1.0,
        freq_hz: 2.0,
        ramp_s: 0.1,
        duration_s: 5.0,
    };
    let tel = run(
        &mut rig,
        vec![
            Command::Arm,
            Command::SetPoint {
                axis: AxisId::Tilt,
                position_rad: 0.785,
            },
            Command::Follow {
                axis: AxisId::Pan,
                trajectory: Box::new(sine),
            },
        ],
        5.0,
    );
    let trips = trips_of(&tel);
    assert_eq!(
        trips.first().map(|t| t.reason),
        Some(TripReason::FollowingError),
        "{trips:?}"
    );
    assert!(trips[0].value.abs() > p.pan.following_error_limit_rad);
    assert_zero_after_trip(&tel);
}

#[test]
fn estop_latches_until_rearm() {
    let p = prof();
    let mut rig = SimRig::new(&p, SimOptions::simulated(1)).unwrap();
    let tel = run(
        &mut rig,
        vec![
            Command::Arm,
            Command::SetPoint {
                axis: AxisId::Tilt,
                position_rad: 0.5,
            },
        ],
        0.5,
    );
    assert!(samples(&tel).last().unwrap().armed);
    let tel = run(&mut rig, vec![Command::EStop], 0.2);
    let last = *samples(&tel).last().unwrap();
    assert!(last.tripped && !last.armed && last.torque_nm == [0.0, 0.0]);
    // Arming is refused while latched, and stays refused: the latch holds.
    let tel = run(
        &mut rig,
        vec![
            Command::Arm,
            Command::SetPoint {
                axis: AxisId::Tilt,
                position_rad: 0.5,
            },
        ],
        0.2,
    );
    let refused = tel
        .iter()
        .filter(|t| matches!(t, Telemetry::Refused { .. }))
        .count();
    assert_eq!(refused, 2, "{tel:?}");
    assert!(samples(&tel).all(|s| s.tripped && s.torque_nm == [0.0, 0.0]));
    assert_eq!(
        rig.health().tripped.map(|t| t.reason),
        Some(TripReason::EStop)
    );
    // Re-arm clears the latch but leaves the rig disarmed until Arm.
    let tel = run(&mut rig, vec![Command::Rearm], 0.05);
    let last = *samples(&tel).last().unwrap();
    assert!(!last.tripped && !last.armed);
    let tel = run(
        &mut rig,
        vec![
            Command::Arm,
            Command::SetPoint {
                axis: AxisId::Tilt,
                position_rad: 0.5,
            },
        ],
        0.2,
    );
    assert!(!tel.iter().any(|t| matches!(t, Telemetry::Refused { .. })));
    assert!(samples(&tel).last().unwrap().armed);
}

#[test]
fn watchdog_trips_without_a_host() {
    let p = prof();
    let mut lp = ServoLoop::new(
        ServoConfig::from_profile(&p),
        &GainSet::from_profile(&p),
        None,
    );
    lp.step(0.0, [0, 0]);
    lp.apply(&Command::Arm).unwrap();
    lp.apply(&Command::SetPoint {
        axis: AxisId::Tilt,
        position_rad: 0.1,
    })
    .unwrap();
    let mut trip = None;
    for k in 1..3000 {
        let out = lp.step(k as f64 * 0.001, [0, 0]);
        if let Some(t) = out.new_trip {
            trip = Some(t);
            assert_eq!(out.sample.torque_nm, [0.0, 0.0]);
            break;
        }
        if k < 900 && k % 100 == 0 {
            lp.heartbeat();
        }
    }
    let t = trip.expect("the watchdog trips");
    assert_eq!(t.reason, TripReason::Watchdog);
    assert!(t.t_s > 1.7 && t.t_s < 2.0, "{}", t.t_s);
}

#[test]
fn commands_need_arming() {
    let p = prof();
    let mut lp = ServoLoop::new(
        ServoConfig::from_profile(&p),
        &GainSet::from_profile(&p),
        None,
    );
    assert!(lp
        .apply(&Command::SetPoint {
            axis: AxisId::Pan,
            position_rad: 0.1
        })
        .is_err());
    assert!(lp
        .apply(&Command::SetController {
            axis: AxisId::Pan,
            kind: ControllerKind::Lqg
        })
        .is_err());
    assert!(lp
        .apply(&Command::SetController {
            axis: AxisId::Tilt,
            kind: ControllerKind::Lqg
        })
        .is_err());
    let out = lp.step(0.0, [0, 0]);
    assert_eq!(out.sample.mode, [AxisMode::Idle, AxisMode::Idle]);
}

fn arb_pid() -> impl Strategy<Value = ballstriker::profile::Pid> {
    (
        0.0..1e4f64,
        0.0..1e4f64,
        0.0..1e3f64,
        1.0..1e4f64,
        0.0..10.0f64,
    )
        .prop_map(|(kp, ki, kd, pole, il)| ballstriker::profile::Pid {
            kp_nm_per_rad: kp,
            ki_nm_per_rad_s: ki,
            kd_nm_s_per_rad: kd,
            derivative_pole_rad_s: pole,
            integrator_limit_nm: il,
        })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    #[test]
    fn commanded_torque_never_exceeds_the_limit(
        pid_pan in arb_pid(),
        pid_tilt in arb_pid(),
        q in 1.0..1e8f64,
        r in 1e-4..1e3f64,
        targets in prop::collection::vec((-6.0..6.0f64, -6.0..6.0f64), 1..6),
        amp in 0.01..3.0f64,
        freq in 0.1..10.0f64,
        counts in prop::collection::vec((-20000i64..20000, -20000i64..20000), 200),
        use_lqg in any::<bool>(),
        volts in -50.0..50.0f64,
    ) {
        let p = prof();
        let mut gains = GainSet::from_profile(&p);
        gains.pid = [pid_pan, pid_tilt];
        gains.lqr_pan.q_position = q;
        gains.lqr_pan.r_torque = r;
        let model = ballstriker::model::dynamics::PanTiltModel::from_profile(&p);
        let lqg = ballstriker::rig::sim::design_lqg(&model, &p, &gains, 0.785);
        let mut lp = ServoLoop::new(ServoConfig::from_profile(&p), &gains, lqg);
        lp.step(0.0, [0, 0]);
        lp.apply(&Command::Arm).unwrap();
        if use_lqg {
            let _ = lp.apply(&Command::SetController { axis: AxisId::Pan, kind: ControllerKind::Lqg });
        }
        let limits = [p.pan.torque_limit_nm, p.tilt.torque_limit_nm];
        for (k, c) in counts.iter().enumerate() {
            if k % 40 == 0 {
                let (a, b) = targets[(k / 40) % targets.len()];
                let _ = lp.apply(&Command::SetPoint { axis: AxisId::Tilt, position_rad: b });
                if k % 80 == 0 {
                    let _ = lp.apply(&Command::SetPoint { axis: AxisId::Pan, position_rad: a });
                } else {
                    let sine = Trajectory::Sine { center_rad: a, amplitude_rad: amp, freq_hz: freq, ramp_s: 0.0, duration_s: 1.0 };
                    let _ = lp.apply(&Command::Follow { axis: AxisId::Pan, trajectory: Box::new(sine) });
                }
                if k == 120 {
                    let _ = lp.apply(&Command::Voltage { axis: AxisId::Tilt, program: VoltageProgram { kick_voltage_v: volts * 3.0, kick_duration_s: 0.01, hold_voltage_v: volts } });
                }
            }
            lp.heartbeat();
            let out = lp.step(k as f64 * 0.001, [c.0, c.1]);
            for (i, (tau, lim)) in out.sample.torque_nm.iter().zip(limits).enumerate() {
                prop_assert!(tau.abs() <= lim + 1e-12, "axis {i}: {tau} > {lim}");
                prop_assert!(tau.is_finite());
            }
        }
    }
}
