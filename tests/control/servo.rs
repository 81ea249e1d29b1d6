//! The servo loop's safety layer: every trip, the e-stop latch and re-arm,
//! the watchdog, and a property test that commanded torque never exceeds the
//! profile's limit whatever the gains and references.
use ballstriker::control::servo::{ServoConfig, ServoLoop};
use ballstriker::control::trajectory::Trajectory;
use ballstriker::profile::{self, Profile, EMBEDDED_DEFAULT};
use ballstriker::rig::{
    AxisId, AxisMode, Command, ControllerKind, GainSet, Rig, Telemetry, TripReason, VoltageProgram,
};
use ballstriker::sim::rig::{samples, SimOptions, SimRig};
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
        let lqg = ballstriker::sim::rig::design_lqg(&model, &p, &gains, 0.785);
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

#[test]
fn a_missed_period_still_runs_the_safety_checks() {
    use ballstriker::rig::{GainSet, TripReason};
    let p = ballstriker::profile::parse(ballstriker::profile::EMBEDDED_DEFAULT, "t")
        .unwrap()
        .profile;
    let gains = GainSet::from_profile(&p);
    let mut servo = ServoLoop::new(ServoConfig::from_profile(&p), &gains, None);
    servo.apply(&Command::Arm).unwrap();
    servo
        .apply(&Command::SetPoint {
            axis: AxisId::Tilt,
            position_rad: 0.5,
        })
        .unwrap();
    let per_rad = 4096.0 / std::f64::consts::TAU;
    let at = |rad: f64| (rad * per_rad).floor() as i64;
    let _ = servo.step(0.0, [0, at(0.5)]);
    // The host stalled; the held torque carries the tilt (at 50 rad/s,
    // under its velocity limit) past its position limit.
    let mut trip = None;
    for k in 1..200 {
        let pos = 0.5 + 0.05 * k as f64;
        if let Some(t) = servo.check_only(0.001 * k as f64, [0, at(pos)]) {
            trip = Some((t, pos));
            break;
        }
    }
    let (trip, pos) = trip.expect("a position beyond the limit trips during catch-up");
    assert_eq!(trip.reason, TripReason::PositionLimit);
    assert!(pos > p.tilt.position_max_rad && pos < p.tilt.position_max_rad + 0.1);
    assert!(!servo.armed());
}

/// One tilt move on a perturbed world: the step figures judged on the
/// measured (encoder) position.
#[derive(Debug, Clone, Copy)]
struct TiltMove {
    /// Last time a measured sample was outside ±2 mrad of the target, s
    /// from the set point (None: it never came within).
    settle_s: Option<f64>,
    /// As `settle_s`, on the 10 ms mean of the measured position.
    settle_mean_s: Option<f64>,
    /// After 1 s: the largest measured and 10 ms-mean errors, rad.
    hold_max_err_rad: f64,
    hold_max_mean_err_rad: f64,
    /// After 1 s: moves of the 10 ms-mean position by more than a count
    /// from where it was at 1 s (a limit cycle would show here).
    hold_excursions: usize,
    peak_torque_nm: f64,
    overshoot_rad: f64,
    trips: usize,
}

fn tilt_move(seed: u64, from_rad: f64, to_rad: f64, kind: ControllerKind) -> TiltMove {
    use ballstriker::sim::world::World;
    let loaded = profile::parse(EMBEDDED_DEFAULT, "test").unwrap();
    let world = World::perturbed(&loaded, seed).unwrap();
    let mut opts = SimOptions::simulated(seed);
    opts.start_rad = [0.0, from_rad];
    let mut rig = SimRig::with_world(&loaded.profile, &world, opts).unwrap();
    // Settle at the start first (the encoder offset moves the measured start).
    let mut tel = run(
        &mut rig,
        vec![
            Command::Arm,
            Command::SetPoint {
                axis: AxisId::Pan,
                position_rad: 0.0,
            },
            Command::SetController {
                axis: AxisId::Tilt,
                kind,
            },
            Command::SetPoint {
                axis: AxisId::Tilt,
                position_rad: from_rad,
            },
        ],
        1.0,
    );
    let t0 = rig.now_s();
    tel.extend(run(
        &mut rig,
        vec![Command::SetPoint {
            axis: AxisId::Tilt,
            position_rad: to_rad,
        }],
        4.0,
    ));
    let trips = trips_of(&tel).len();
    let s: Vec<_> = samples(&tel).filter(|x| x.t_s >= t0).collect();
    let t: Vec<f64> = s.iter().map(|x| x.t_s - t0).collect();
    let y: Vec<f64> = s.iter().map(|x| x.position_rad[1]).collect();
    let u: Vec<f64> = s.iter().map(|x| x.torque_nm[1]).collect();
    let mean: Vec<f64> = (0..y.len())
        .map(|k| {
            let a = k.saturating_sub(9);
            y[a..=k].iter().sum::<f64>() / (k + 1 - a) as f64
        })
        .collect();
    let band = 2e-3;
    let settle = |v: &[f64]| match v.iter().rposition(|y| (y - to_rad).abs() > band) {
        None => Some(0.0),
        Some(k) if k + 1 < v.len() => Some(t[k + 1]),
        Some(_) => None,
    };
    let k1 = t.iter().position(|&x| x >= 1.0).unwrap_or(t.len());
    let hold = &y[k1..];
    let hold_mean = &mean[k1..];
    let q = std::f64::consts::TAU / 4096.0;
    let at_1 = hold_mean.first().copied().unwrap_or(0.0);
    let excursions = hold_mean.iter().filter(|m| (*m - at_1).abs() > q).count();
    let dir = (to_rad - from_rad).signum();
    TiltMove {
        settle_s: settle(&y),
        settle_mean_s: settle(&mean),
        hold_max_err_rad: hold.iter().fold(0.0, |m, y| m.max((y - to_rad).abs())),
        hold_max_mean_err_rad: hold_mean.iter().fold(0.0, |m, y| m.max((y - to_rad).abs())),
        hold_excursions: excursions,
        peak_torque_nm: u.iter().fold(0.0, |m, v| m.max(v.abs())),
        overshoot_rad: y.iter().fold(0.0, |m, y| m.max((y - to_rad) * dir)),
        trips,
    }
}

const TILT_MOVES: [(f64, f64); 6] = [
    (0.0, 0.785),
    (0.0, 1.0),
    (0.0, -1.0),
    (0.785, -0.2),
    (-0.5, 0.5),
    (0.3, 0.302),
];

/// Issue #11, item 1: the profile's default tilt controller (the model-based
/// one) settles within ±2 mrad in at most 1.0 s for moves within ±1 rad on
/// perturbed worlds, and holds for 3 s without a limit cycle; the report's
/// PID preset does not settle. Settling is judged on the 10 ms mean of the
/// measured position: a raw sample can leave the band on the encoder's
/// 0.3-count noise alone (the band is ±1.3 counts wide); the raw figure is
/// printed and bounded beside it. Run with `-- --nocapture` for the figures.
#[test]
fn tilt_default_settles_within_2_mrad_in_1_s_and_the_report_pid_does_not() {
    assert_eq!(prof().control.tilt_controller, ControllerKind::Model);
    let mut worst_settle = 0.0f64;
    let mut worst_raw = 0.0f64;
    let mut worst_raw_settle = 0.0f64;
    let mut worst_overshoot = 0.0f64;
    for seed in 1..=10u64 {
        for (a, b) in TILT_MOVES {
            let m = tilt_move(seed, a, b, ControllerKind::Model);
            eprintln!("model seed {seed} {a} -> {b}: {m:?}");
            let settle = m.settle_mean_s.expect("settles");
            assert!(settle <= 1.0, "seed {seed} {a} -> {b}: {m:?}");
            assert!(
                m.hold_max_mean_err_rad <= 2e-3,
                "seed {seed} {a} -> {b}: {m:?}"
            );
            // Noise only: a raw sample at most a count beyond the band.
            assert!(
                m.hold_max_err_rad <= 2e-3 + 1.6e-3,
                "seed {seed} {a} -> {b}: {m:?}"
            );
            assert_eq!(
                m.hold_excursions, 0,
                "limit cycle: seed {seed} {a} -> {b}: {m:?}"
            );
            assert_eq!(m.trips, 0, "seed {seed} {a} -> {b}: {m:?}");
            assert!(m.peak_torque_nm <= 0.727 + 1e-12);
            worst_settle = worst_settle.max(settle);
            worst_raw = worst_raw.max(m.hold_max_err_rad);
            worst_raw_settle = worst_raw_settle.max(m.settle_s.unwrap_or(f64::INFINITY));
            worst_overshoot = worst_overshoot.max(m.overshoot_rad);
        }
    }
    eprintln!(
        "model: worst settling (10 ms mean) {worst_settle:.3} s, on raw samples {worst_raw_settle:.3} s; worst raw error after 1 s {worst_raw:.4} rad; worst overshoot {worst_overshoot:.4} rad"
    );
    for seed in 1..=3u64 {
        let m = tilt_move(seed, 0.0, 0.785, ControllerKind::Pid);
        eprintln!("pid seed {seed} 0 -> 0.785: {m:?}");
        assert!(
            m.settle_mean_s.is_none_or(|t| t > 1.0),
            "the report's PID settled: seed {seed}: {m:?}"
        );
    }
}

/// The board's loop (bare, its LQG and tilt model sent over the wire as
/// SetLqg, SetTiltModel and SetPanModel frames, encoded and decoded) and the simulated
/// rig's loop (built from the profile) are the same `rigloop::ServoLoop`:
/// for the same commands and plant they give bit-identical samples.
#[test]
fn the_board_loop_fed_over_the_wire_matches_the_simulated_rigs_loop_bit_for_bit() {
    use ballstriker::control::servo::loop_config;
    use ballstriker::model::dynamics::{JointState, PanTiltModel};
    use ballstriker::rig::link;
    let p = prof();
    let gains = GainSet::from_profile(&p);
    let model = PanTiltModel::from_profile(&p);
    let lqg = ballstriker::sim::rig::design_lqg(&model, &p, &gains, p.control.tilt_setpoint_rad)
        .expect("the profile's LQG designs");
    let tilt = ballstriker::control::tilt::design(&p);
    let pan = ballstriker::control::tilt::design_pan(&p);
    let mut sim = ServoLoop::new(ServoConfig::from_profile(&p), &gains, Some(lqg.clone()));
    let mut board = ServoLoop::bare(loop_config(&p), &gains);
    // Across the wire and back.
    let through_wire = |msg: rigproto::Message| -> rigproto::Message {
        let mut buf = [0u8; rigproto::MAX_ENCODED_LEN];
        let n = rigproto::encode_frame(&msg, 7, &mut buf).unwrap();
        let mut dec = rigproto::LinkDecoder::new();
        let mut got = None;
        dec.feed(&buf[..n], |r| got = Some(r.unwrap().message));
        got.unwrap()
    };
    let rigproto::Message::SetLqg(d) =
        through_wire(rigproto::Message::SetLqg(link::lqg_to_proto(lqg.params())))
    else {
        panic!("not SetLqg")
    };
    let rigproto::Message::SetTiltModel(t) = through_wire(rigproto::Message::SetTiltModel(
        link::tilt_model_to_proto(&tilt),
    )) else {
        panic!("not SetTiltModel")
    };
    let rigproto::Message::SetPanModel(pm) = through_wire(rigproto::Message::SetPanModel(
        link::tilt_model_to_proto(&pan),
    )) else {
        panic!("not SetPanModel")
    };
    board
        .apply(&Command::SetTiltModel(Box::new(
            link::tilt_model_from_proto(&t),
        )))
        .unwrap();
    board
        .apply(&Command::SetPanModel(Box::new(
            link::tilt_model_from_proto(&pm),
        )))
        .unwrap();
    assert_eq!(board.controller(AxisId::Pan), ControllerKind::Model);
    board
        .apply(&Command::SetLqg(Some(Box::new(link::lqg_from_proto(&d)))))
        .unwrap();
    assert_eq!(board.controller(AxisId::Tilt), sim.controller(AxisId::Tilt));
    let mut script = vec![
        (0, Command::Arm),
        (
            1,
            Command::SetController {
                axis: AxisId::Pan,
                kind: ControllerKind::Lqg,
            },
        ),
        (
            2,
            Command::SetPoint {
                axis: AxisId::Tilt,
                position_rad: 0.785,
            },
        ),
        (
            3,
            Command::SetPoint {
                axis: AxisId::Pan,
                position_rad: 0.5,
            },
        ),
        // The pan's model-based controller, planning from where the LQG left it.
        (
            1200,
            Command::SetController {
                axis: AxisId::Pan,
                kind: ControllerKind::Model,
            },
        ),
        (
            1300,
            Command::SetPoint {
                axis: AxisId::Pan,
                position_rad: -0.3,
            },
        ),
    ];
    // The host stays alive (the loop's watchdog).
    script.extend((1..5).map(|i| (i * 500, Command::Heartbeat)));
    let mut plants = [JointState::at(0.0, 0.0); 2];
    let dt = p.servo.period_s;
    let mut driven = 0;
    for k in 0..2500usize {
        let t_s = k as f64 * dt;
        for (at, cmd) in &script {
            if *at == k {
                assert_eq!(sim.apply(cmd), board.apply(cmd));
            }
        }
        let mut out = Vec::new();
        for (lp, st) in [&mut sim, &mut board].into_iter().zip(plants.iter_mut()) {
            let counts = [
                model.encoder_counts(0, st.position_rad[0]),
                model.encoder_counts(1, st.position_rad[1]),
            ];
            let s = lp.step(t_s, counts);
            model.step(st, s.sample.torque_nm, dt);
            out.push(s);
        }
        assert_eq!(out[0], out[1], "period {k}");
        driven += usize::from(out[0].sample.torque_nm.iter().any(|t| *t != 0.0));
    }
    // Both controllers really drove the model.
    assert!(driven > 100, "{driven} driven periods");
    assert_eq!(plants[0], plants[1]);
    // The pan's model-based controller took it to its second set point.
    assert!(
        (plants[0].position_rad[0] + 0.3).abs() < 5e-3,
        "{:?}",
        plants[0]
    );
}
