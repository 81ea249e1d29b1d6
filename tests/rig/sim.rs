//! The simulated rig: deterministic for a seed, balls that fly as the model
//! predicts, and a paddle that really meets the ball.
use ballstriker::control::trajectory::{plan_strike, Limits};
use ballstriker::model::ball::BallModel;
use ballstriker::profile::{self, Profile, EMBEDDED_DEFAULT};
use ballstriker::rig::{AxisId, Command, ControllerKind, Rig, Telemetry};
use ballstriker::sim::rig::{samples, SimOptions, SimRig};
use ballstriker::sim::score::TruthEvent;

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

/// The world's facts about the balls so far (the scorer's channel: the
/// telemetry carries only the launches).
fn truths(rig: &SimRig) -> Vec<TruthEvent> {
    rig.truth_events().try_iter().collect()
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
    let _ = run(
        &mut rig,
        vec![Command::Launch {
            speed_mps: Some(7.0),
        }],
        3.0,
    );
    let ev = truths(&rig);
    let launched = ev
        .iter()
        .find_map(|e| {
            if let TruthEvent::Launched { t_s, .. } = e {
                Some(*t_s)
            } else {
                None
            }
        })
        .unwrap();
    let (crossed, speed) = ev
        .iter()
        .find_map(|e| {
            if let TruthEvent::CrossedZone { t_s, speed_mps, .. } = e {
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
    assert!(ev.iter().any(|e| matches!(e, TruthEvent::Landed { .. })));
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
    let _ = run(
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
    let ev = truths(&rig);
    let struck = ev.iter().find_map(|e| {
        if let TruthEvent::Struck {
            t_s,
            paddle_speed_mps,
            ball_speed_mps,
            ..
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
            if let TruthEvent::Landed { distance_m, .. } = e {
                Some(*distance_m)
            } else {
                None
            }
        })
        .expect("lands");
    assert!(landed > 0.3, "{landed}");
    assert!(
        !ev.iter()
            .any(|e| matches!(e, TruthEvent::CrossedZone { .. })),
        "struck before it fell through"
    );
}

// ---------------------------------------------------------------- the world ---

fn loaded() -> profile::LoadedProfile {
    profile::parse(EMBEDDED_DEFAULT, "<embedded>").unwrap()
}

fn hold_script() -> Vec<Command> {
    vec![
        Command::Arm,
        Command::SetPoint {
            axis: AxisId::Tilt,
            position_rad: 0.785,
        },
        Command::SetPoint {
            axis: AxisId::Pan,
            position_rad: 0.4,
        },
    ]
}

#[test]
fn an_exact_world_rig_is_the_profile_rig() {
    use ballstriker::sim::world::World;
    let l = loaded();
    let mut a = SimRig::new(&l.profile, SimOptions::simulated(5)).unwrap();
    let mut b = SimRig::with_world(
        &l.profile,
        &World::exact(&l.profile),
        SimOptions::simulated(5),
    )
    .unwrap();
    let ta = run(&mut a, hold_script(), 1.0);
    let tb = run(&mut b, hold_script(), 1.0);
    let sa: Vec<_> = samples(&ta).copied().collect();
    let sb: Vec<_> = samples(&tb).copied().collect();
    assert_eq!(sa, sb);
}

#[test]
fn a_perturbed_world_moves_differently_from_the_profile() {
    use ballstriker::sim::world::World;
    let l = loaded();
    let world = World::perturbed(&l, 3).unwrap();
    assert!(world.report().parameters.len() >= 30);
    let mut exact = SimRig::new(&l.profile, SimOptions::simulated(5)).unwrap();
    let mut real = SimRig::with_world(&l.profile, &world, SimOptions::simulated(5)).unwrap();
    let volts = || {
        vec![
            Command::Arm,
            Command::Voltage {
                axis: AxisId::Pan,
                program: ballstriker::rig::VoltageProgram {
                    kick_voltage_v: 6.0,
                    kick_duration_s: 0.0,
                    hold_voltage_v: 6.0,
                },
            },
        ]
    };
    let te = run(&mut exact, volts(), 2.0);
    let tr = run(&mut real, volts(), 2.0);
    let end = |t: &[Telemetry]| samples(t).last().unwrap().position_rad[0];
    let (pe, pr) = (end(&te), end(&tr));
    assert!(
        (pe - pr).abs() > 0.05,
        "the world's friction and amplifier differ: {pe} vs {pr}"
    );
    // The rig reports its world and the truth, for manifests and scoring.
    assert_eq!(real.world(), world.report());
    let truth = real.truth();
    assert_eq!(truth, world.truth(&l.profile));
}

#[test]
fn the_estop_path_is_never_full() {
    let p = prof(&[]);
    let mut rig = SimRig::new(&p, SimOptions::simulated(1)).unwrap();
    for c in hold_script() {
        rig.send(c).unwrap();
    }
    // Fill the command queue until it refuses.
    let mut full = false;
    for _ in 0..10_000 {
        if rig.send(Command::Heartbeat).is_err() {
            full = true;
            break;
        }
    }
    assert!(full, "the command queue never filled");
    rig.send(Command::EStop)
        .expect("an e-stop is accepted even with the command queue full");
    let t = rig.run_for(0.05).unwrap();
    let tripped = t.iter().any(
        |m| matches!(m, Telemetry::Trip(tr) if tr.reason == ballstriker::rig::TripReason::EStop),
    );
    assert!(tripped, "the e-stop's trip is reported");
    let last = samples(&t).last().unwrap();
    assert!(last.tripped && !last.armed);
    assert_eq!(last.torque_nm, [0.0, 0.0]);
}

#[test]
fn a_silent_host_trips_the_watchdog_in_simulated_time() {
    let p = prof(&[]);
    let mut rig = SimRig::new(&p, SimOptions::simulated(1)).unwrap();
    run(&mut rig, hold_script(), 0.5);
    // Grants that the host waits on keep it alive however long they are.
    let t = rig.run_for(3.0).unwrap();
    assert!(!t.iter().any(|m| matches!(m, Telemetry::Trip(_))));
    // A host that hangs: rig time passes with no heartbeat.
    let t = rig.run_silent_for(1.5).unwrap();
    let trip = t
        .iter()
        .find_map(|m| match m {
            Telemetry::Trip(tr) => Some(*tr),
            _ => None,
        })
        .expect("the watchdog trips");
    assert_eq!(trip.reason, ballstriker::rig::TripReason::Watchdog);
    let last = samples(&t).last().unwrap();
    assert_eq!(last.torque_nm, [0.0, 0.0]);
}

/// A committed motion outlives a silent host: with the board's 20 ms
/// watchdog, a trajectory the loop follows runs to its end however long
/// the host is silent; the watchdog counts again from the motion's end.
#[test]
fn a_committed_motion_outlives_a_silent_host_and_the_watchdog_counts_from_its_end() {
    use ballstriker::control::trajectory::{plan_strike, Limits};
    let p = prof(&[]);
    let mut rig = SimRig::new(&p, SimOptions::simulated(1)).unwrap();
    let mut script = hold_script();
    // The pan on its LQG, as a strike swings it.
    script.push(Command::SetController {
        axis: AxisId::Pan,
        kind: ControllerKind::Lqg,
    });
    script.push(Command::SetWatchdog { timeout_s: 0.02 });
    run(&mut rig, script, 0.5);
    let lim = Limits {
        velocity_max_rad_s: p.control.trajectory.pan_velocity_max_rad_s,
        accel_max_rad_s2: p.control.trajectory.pan_accel_max_rad_s2,
    };
    // From the pan's hold at 0.4 rad through 1.0 rad and back.
    let plan = plan_strike(0.4, 1.0, 0.6, 1.5, &lim)
        .unwrap()
        .returning_to(0.4, &lim);
    let end_s = plan.rest_s;
    rig.send(Command::Follow {
        axis: AxisId::Pan,
        trajectory: Box::new(plan.trajectory),
    })
    .unwrap();
    // Silent for the whole motion but 10 ms: no trip, and the paddle is home.
    let t = rig.run_silent_for(end_s + 0.01).unwrap();
    let trips: Vec<_> = t
        .iter()
        .filter(|m| matches!(m, Telemetry::Trip(_)))
        .collect();
    assert!(trips.is_empty(), "tripped during the motion: {trips:?}");
    let last = *samples(&t).last().unwrap();
    assert!(
        last.armed && (last.reference_rad[0] - 0.4).abs() < 1e-9,
        "{last:?}"
    );
    // Home.
    assert!((last.position_rad[0] - 0.4).abs() < 0.02, "{last:?}");
    assert!(
        samples(&t).any(|s| s.position_rad[0] > 0.9),
        "the swing ran"
    );
    // Silent on past the motion's end: the watchdog trips 20 ms after it.
    let t = rig.run_silent_for(0.05).unwrap();
    let trip = t
        .iter()
        .find_map(|m| match m {
            Telemetry::Trip(tr) => Some(*tr),
            _ => None,
        })
        .expect("the watchdog trips once the motion has ended");
    assert_eq!(trip.reason, ballstriker::rig::TripReason::Watchdog);
    assert_eq!(samples(&t).last().unwrap().torque_nm, [0.0, 0.0]);
}

#[test]
fn struck_balls_spin_and_magnus_lift_bends_their_flight() {
    // The same strike with and without Magnus lift lands elsewhere.
    let land = |cl: f64| -> f64 {
        let p = prof(&[&format!("sim.magnus_lift_coefficient={cl}")]);
        let mut rig = SimRig::new(&p, SimOptions::simulated(4)).unwrap();
        let mut t = run(
            &mut rig,
            vec![
                Command::Arm,
                Command::SetPoint {
                    axis: AxisId::Tilt,
                    position_rad: 0.6,
                },
            ],
            1.0,
        );
        rig.send(Command::Launch {
            speed_mps: Some(6.8),
        })
        .unwrap();
        t.extend(run(&mut rig, vec![], 4.0));
        truths(&rig)
            .iter()
            .find_map(|b| match b {
                TruthEvent::Landed { distance_m, .. } => Some(*distance_m),
                _ => None,
            })
            .unwrap_or(f64::NAN)
    };
    let (a, b) = (land(0.0), land(0.3));
    assert!(a.is_finite() && b.is_finite(), "landed: {a} {b}");
    assert!(
        (a - b).abs() > 1e-3,
        "a spinning ball with lift lands elsewhere than one without: {a} vs {b}"
    );
}

#[test]
fn a_paddle_at_rest_over_the_tube_does_not_catch_the_rising_ball() {
    // The paddle parks at the strike angle with its face edge-on above the
    // launch tube; a ball rising into the face's disc from beyond its rim
    // passes (the rim is not modelled), whichever way it drifts.
    use ballstriker::sim::world::World;
    let l = loaded();
    for seed in 1..=8 {
        let w = World::perturbed(&l, seed).unwrap();
        let mut rig = SimRig::with_world(&l.profile, &w, SimOptions::simulated(seed)).unwrap();
        let _ = run(&mut rig, vec![], 0.3);
        rig.send(Command::Launch { speed_mps: None }).unwrap();
        let _ = run(&mut rig, vec![], 3.0);
        let b = truths(&rig);
        assert!(
            !b.iter().any(|e| matches!(e, TruthEvent::Struck { .. })),
            "seed {seed}: {b:?}"
        );
        assert!(
            b.iter()
                .any(|e| matches!(e, TruthEvent::CrossedZone { .. })),
            "seed {seed}: {b:?}"
        );
    }
}

// ---------------------------------------------------------------- strike ---

mod strike {
    use super::prof;
    use ballstriker::rig::{BallEvent, Command, LinkEvent, Rig, Telemetry};
    use ballstriker::sim::montecarlo::{monte_carlo, MonteCarloOptions};
    use ballstriker::sim::rig::{samples, SimOptions, SimRig};
    use ballstriker::sim::score::{StrikeTruth, TapeMeasure};
    use ballstriker::sim::strike_camera::SimStrikeCamera;
    use ballstriker::sim::world::World;
    use ballstriker::strike::camera::StrikeCamera;
    use ballstriker::strike::run::StrikeDriver;
    use ballstriker::strike::sequence::{
        AbortReason, Observation, Sequence, SequenceConfig, StrikeState,
    };
    use ballstriker::strike::{Corrections, PlanError};
    use ballstriker::vision::VisionError;
    use std::sync::Arc;

    fn setup(
        sets: &[&str],
        seed: u64,
    ) -> (
        ballstriker::profile::Profile,
        SimRig,
        SimStrikeCamera,
        StrikeDriver,
    ) {
        let p = prof(sets);
        let world = Arc::new(World::exact(&p));
        let rig = SimRig::with_world(&p, &world, SimOptions::simulated(seed)).unwrap();
        let cam = SimStrikeCamera::new(&p, world, false, seed, rig.flights()).unwrap();
        let seq = Sequence::new(
            &p,
            SequenceConfig::from_profile(&p),
            2.0,
            Corrections::default(),
        )
        .unwrap();
        (p, rig, cam, StrikeDriver::new(seq))
    }

    /// The record of a strike not yet started: the base the feedback tests
    /// fill in.
    fn empty_record(
        p: &ballstriker::profile::Profile,
    ) -> ballstriker::strike::sequence::StrikeRecord {
        Sequence::new(
            p,
            SequenceConfig::from_profile(p),
            2.0,
            Corrections::default(),
        )
        .unwrap()
        .into_record()
    }

    /// The line-of-sight mean learns from every fitted track, struck or
    /// not (a mean of the readings, then a moving one), and a reset clears it.
    #[test]
    fn the_line_of_sight_mean_is_the_readings_mean_and_resets() {
        use ballstriker::strike::run::Feedback;
        use ballstriker::strike::BEYOND_MEAN_WINDOW;
        let p = prof(&[]);
        let empty = empty_record(&p);
        let mut fb = Feedback::for_profile(&p);
        let readings = [0.12, 0.10, 0.14, 0.11];
        for b in readings {
            let r = ballstriker::strike::sequence::StrikeRecord {
                beyond_speed_fit_mps: Some(b),
                ..empty.clone()
            };
            fb.learn(&r);
        }
        let mean = readings.iter().sum::<f64>() / readings.len() as f64;
        assert!((fb.corrections.beyond_speed_mps - mean).abs() < 1e-12);
        assert_eq!(fb.corrections.beyond_launches, 4);
        // Unstruck: the range and timing corrections did not move.
        assert_eq!(fb.corrections.range_m, 0.0);
        // Past the window it moves by 1/window of each reading's difference.
        fb.corrections.beyond_launches = BEYOND_MEAN_WINDOW;
        let before = fb.corrections.beyond_speed_mps;
        fb.learn(&ballstriker::strike::sequence::StrikeRecord {
            beyond_speed_fit_mps: Some(before + 1.0),
            ..empty.clone()
        });
        assert!(
            (fb.corrections.beyond_speed_mps - before - 1.0 / f64::from(BEYOND_MEAN_WINDOW)).abs()
                < 1e-12
        );
        fb.reset();
        assert_eq!(fb.corrections.beyond_speed_mps, 0.0);
        assert_eq!(fb.corrections.beyond_launches, 0);
    }

    #[test]
    fn the_timing_correction_learns_the_observed_contact_or_the_balls_own_time_and_settles() {
        use ballstriker::strike::run::Feedback;
        // The fixed filter: a fixed share of each error.
        let p = prof(&["strike.feedback_filter=\"fixed\""]);
        let empty = empty_record(&p);
        let mut fb = Feedback::for_profile(&p);
        let g = p.strike.feedback_gain;
        // The ball passes the planned height 6 ms later than every plan puts
        // it (a drag the profile has wrong), and the face, a little lower
        // than the camera's frame puts it, meets it 4 ms after that: the
        // camera sees the contact at 10 ms. The plan's time carries the
        // correction learnt so far.
        let (late_s, contact_s) = (0.006, 0.010);
        for k in 0..30 {
            let predicted_s = 10.0 + fb.corrections.timing_s;
            let r = ballstriker::strike::sequence::StrikeRecord {
                predicted_strike_time_s: Some(predicted_s),
                observed_ball_time_s: Some(10.0 + late_s),
                contact_time_s: Some(10.0 + contact_s),
                hit: true,
                error_m: Some(0.01),
                corrections: fb.corrections,
                ..empty.clone()
            };
            let before = fb.corrections.timing_s;
            fb.learn(&r);
            let moved = fb.corrections.timing_s - before;
            assert!(
                (moved - g * (contact_s - before)).abs() < 1e-12,
                "strike {k}: moved {moved}"
            );
        }
        // It settles on the contact instead of walking past it.
        assert!((fb.corrections.timing_s - contact_s).abs() < 1e-4);
        // A ball that went by the face (no contact seen): its incoming
        // track still says when it came.
        let before = fb.corrections.timing_s;
        fb.learn(&ballstriker::strike::sequence::StrikeRecord {
            predicted_strike_time_s: Some(10.0 + before),
            observed_ball_time_s: Some(10.0 + late_s),
            corrections: fb.corrections,
            ..empty.clone()
        });
        let moved = fb.corrections.timing_s - before;
        assert!(
            (moved - g * (late_s - before)).abs() < 1e-12,
            "moved {moved}"
        );
        // No incoming track (the camera lost the ball): nothing learnt.
        let before = fb.corrections.timing_s;
        fb.learn(&ballstriker::strike::sequence::StrikeRecord {
            predicted_strike_time_s: Some(10.0),
            observed_ball_time_s: None,
            ..empty.clone()
        });
        assert_eq!(fb.corrections.timing_s, before);
    }

    /// The Bayesian filter on a ball 6 ms late with 4 ms of scatter: its
    /// first step takes most of the error (the prior is wide against one
    /// strike), its σ shrinks with each strike to its drift's floor, and
    /// it settles on the ball's error within its σ.
    #[test]
    fn the_bayesian_timing_estimate_settles_with_its_sigma() {
        use ballstriker::strike::run::Feedback;
        use rand::SeedableRng;
        use rand_distr::Distribution;
        let p = prof(&[]);
        let empty = empty_record(&p);
        let b = p.strike.feedback_timing_s;
        let late_s = 0.006;
        let noise = rand_distr::Normal::new(0.0, b.strike).unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let mut settled = Vec::new();
        for seed in 0..20u64 {
            let mut fb = Feedback::for_profile(&p);
            let mut last_sigma = fb.sigma.unwrap().timing_s;
            assert_eq!(last_sigma, b.prior);
            for k in 0..12 {
                let observed = 10.0 + late_s + noise.sample(&mut rng);
                let predicted_s = 10.0 + fb.corrections.timing_s;
                let before = fb.corrections.timing_s;
                fb.learn(&ballstriker::strike::sequence::StrikeRecord {
                    predicted_strike_time_s: Some(predicted_s),
                    observed_ball_time_s: Some(observed),
                    corrections: fb.corrections,
                    ..empty.clone()
                });
                let sigma = fb.sigma.unwrap().timing_s;
                let prior = last_sigma.powi(2) + b.drift.powi(2);
                let gain = prior / (prior + b.strike.powi(2));
                let moved = fb.corrections.timing_s - before;
                assert!(
                    (moved - gain * (observed - predicted_s)).abs() < 1e-12,
                    "seed {seed} strike {k}"
                );
                assert!(sigma < last_sigma, "seed {seed} strike {k}: σ {sigma}");
                if k == 0 {
                    assert!(gain > 0.9, "the first strike's gain {gain}");
                }
                last_sigma = sigma;
            }
            assert!(last_sigma > b.drift && last_sigma < b.strike / 2.0);
            settled.push((fb.corrections.timing_s - late_s) / last_sigma);
        }
        // The σ it reports is the spread it has: the z-scores' RMS near 1.
        let rms = (settled.iter().map(|z| z * z).sum::<f64>() / settled.len() as f64).sqrt();
        assert!((0.6..1.5).contains(&rms), "z RMS {rms}: {settled:?}");
    }

    /// Step the strike to its end, the landing measured by an exact tape
    /// once the world has it; what the world knew of the strike.
    fn drive(rig: &mut SimRig, cam: &mut dyn StrikeCamera, d: &mut StrikeDriver) -> StrikeTruth {
        let rx = rig.truth_events();
        let mut truth = StrikeTruth::default();
        let mut tape = TapeMeasure::new(0.0, 0);
        loop {
            let landing = tape.measure(&truth);
            let done = d.step(rig, cam, landing).unwrap();
            for ev in rx.try_iter() {
                truth.take(&ev);
            }
            if done {
                return truth;
            }
        }
    }

    /// After the sequence has finished, the rig holds zero torque, disarmed.
    fn assert_zero_torque(rig: &mut SimRig) {
        let tel = rig.run_for(0.05).unwrap();
        let s: Vec<_> = samples(&tel).collect();
        assert!(!s.is_empty());
        for x in s {
            assert_eq!(x.torque_nm, [0.0, 0.0], "{x:?}");
            assert!(!x.armed);
        }
    }

    fn run_until(
        rig: &mut SimRig,
        cam: &mut dyn StrikeCamera,
        d: &mut StrikeDriver,
        state: StrikeState,
    ) {
        for _ in 0..20_000 {
            if d.seq.state() == state || d.step(rig, cam, None).unwrap() {
                return;
            }
        }
        panic!("never reached {state:?}");
    }

    #[test]
    fn strikes_on_the_exact_world_meet_every_ball_within_reach() {
        let mut reachable = 0;
        for seed in 1..=6 {
            let (p, mut rig, mut cam, mut d) = setup(&[], seed);
            let truth = drive(&mut rig, &mut cam, &mut d);
            let r = d.seq.record();
            assert_eq!(r.abort_reason, None, "{r:?}");
            let radial = truth
                .radial_offset_m
                .expect("the rig reports the ball's offset");
            if radial.abs() > p.paddle.face_radius_m {
                // Beyond the face's radius: no swing can meet it.
                assert!(!r.hit, "{r:?}");
                continue;
            }
            reachable += 1;
            assert!(r.hit, "seed {seed}: {r:?}");
            let names: Vec<_> = r.states.iter().map(|s| s.0).collect();
            for s in [
                StrikeState::Armed,
                StrikeState::TiltSet,
                StrikeState::Launch,
                StrikeState::Tracking,
                StrikeState::Planned,
                StrikeState::Swinging,
                StrikeState::Struck,
                StrikeState::Landed,
                StrikeState::Returning,
                StrikeState::Done,
            ] {
                assert!(names.contains(&s), "{s:?} missing from {names:?}");
            }
            // The one camera cannot see the radial offset, which moves the
            // contact along the paddle's radius (about 2-3 m of range per
            // metre); the exact world's Magnus lift, which the planner leaves
            // out (about -12 cm here), is the feedback's job.
            let bound = 0.2 + 3.5 * radial.abs();
            assert!(r.error_m.unwrap().abs() < bound, "{r:?}");
            assert!(r.plan_latency_ms.unwrap() < 50.0);
            let t = r.timing_error_s().unwrap();
            assert!(t.abs() < 0.01, "timing error {t} s");
        }
        assert!(reachable >= 3, "only {reachable} of 6 balls within reach");
    }

    /// A camera that never finds the ball.
    struct Blind(u64);
    impl StrikeCamera for Blind {
        fn on_launch(&mut self, _ev: &BallEvent) -> Result<(), VisionError> {
            Ok(())
        }
        fn frames_until(
            &mut self,
            now_s: f64,
            out: &mut Vec<Observation>,
        ) -> Result<(), VisionError> {
            while (self.0 as f64) / 30.0 <= now_s {
                out.push(Observation {
                    index: self.0,
                    t_s: self.0 as f64 / 30.0,
                    ball: None,
                    row_delay_s: 0.0,
                });
                self.0 += 1;
            }
            Ok(())
        }
    }

    /// A simulated camera with a false detection at `at` in the first
    /// frame one of its cameras gives (`which`: 1 the first, 2 the second,
    /// 0 neither; taken ~50 ms before the launch): a glint the detector
    /// took for the ball.
    struct Glint<C> {
        cam: C,
        which: u8,
        at: (f64, f64),
        given: bool,
    }
    impl<C> Glint<C> {
        fn new(cam: C, which: u8, at: (f64, f64)) -> Self {
            Self {
                cam,
                which,
                at,
                given: false,
            }
        }
        fn mark(&mut self, which: u8, frames: &mut [Observation]) {
            if which == self.which && !self.given {
                if let Some(first) = frames.first_mut() {
                    first.ball = Some(self.at);
                    self.given = true;
                }
            }
        }
    }
    impl<C: StrikeCamera> StrikeCamera for Glint<C> {
        fn on_launch(&mut self, ev: &BallEvent) -> Result<(), VisionError> {
            self.cam.on_launch(ev)
        }
        fn frames_until(
            &mut self,
            now_s: f64,
            out: &mut Vec<Observation>,
        ) -> Result<(), VisionError> {
            let from = out.len();
            self.cam.frames_until(now_s, out)?;
            self.mark(1, &mut out[from..]);
            Ok(())
        }
        fn second_frames_until(
            &mut self,
            now_s: f64,
            out: &mut Vec<Observation>,
        ) -> Result<(), VisionError> {
            let from = out.len();
            self.cam.second_frames_until(now_s, out)?;
            self.mark(2, &mut out[from..]);
            Ok(())
        }
    }

    #[test]
    fn a_detection_before_the_launch_is_not_the_ball() {
        for seed in [4, 5] {
            let (_p, mut rig, cam, mut d) = setup(&[], seed);
            let mut glint = Glint::new(cam, 1, (0.044, 1.79));
            let truth = drive(&mut rig, &mut glint, &mut d);
            assert!(glint.given, "no frame was given");
            let r = d.seq.record();
            // Taken into the track, the glint's early height pulls the
            // launch speed 10-40 % low and the plan is refused as too late.
            let (est, truth) = (r.v0_est_mps.unwrap(), truth.v0_true_mps.unwrap());
            assert!(((est - truth) / truth).abs() < 0.01, "seed {seed}: {r:?}");
            assert!(
                !matches!(r.abort_reason, Some(AbortReason::PlanInfeasible(_))),
                "seed {seed}: {r:?}"
            );
        }
    }

    #[test]
    fn a_second_camera_detection_before_the_launch_is_not_the_ball() {
        use ballstriker::sim::strike_camera::DualSimStrikeCamera;
        let strike = |seed: u64, glint: bool| {
            let p = prof(&[]);
            let world = Arc::new(World::exact(&p));
            let mut rig = SimRig::with_world(&p, &world, SimOptions::simulated(seed)).unwrap();
            let cam = DualSimStrikeCamera::new(&p, world, false, seed, rig.flights()).unwrap();
            let cfg = SequenceConfig {
                second_camera: true,
                ..SequenceConfig::from_profile(&p)
            };
            let seq = Sequence::new(&p, cfg, 2.0, Corrections::default()).unwrap();
            let mut d = StrikeDriver::new(seq);
            // Far across the second camera's image.
            let mut cam = Glint::new(cam, if glint { 2 } else { 0 }, (0.12, 1.79));
            drive(&mut rig, &mut cam, &mut d);
            assert_eq!(cam.given, glint, "no second-camera frame was given");
            d.seq.record().clone()
        };
        for seed in [4, 5] {
            let (clean, glinted) = (strike(seed, false), strike(seed, true));
            assert!(clean.detections_second >= 6, "{clean:?}");
            // The glint's frame, taken before the launch, is not in the
            // second camera's track, and the reading is the same.
            assert_eq!(
                clean.detections_second, glinted.detections_second,
                "seed {seed}"
            );
            assert_eq!(
                clean.measured_offset_m, glinted.measured_offset_m,
                "seed {seed}"
            );
            assert!(clean.measured_offset_m.is_some(), "{clean:?}");
        }
    }

    #[test]
    fn a_lost_ball_aborts_with_zero_torque() {
        let (_p, mut rig, _cam, mut d) = setup(&[], 4);
        let mut blind = Blind(0);
        drive(&mut rig, &mut blind, &mut d);
        let r = d.seq.record();
        assert_eq!(r.abort_reason, Some(AbortReason::BallLost));
        assert_eq!(r.aborted_in, Some(StrikeState::Tracking));
        assert_zero_torque(&mut rig);
    }

    #[test]
    fn an_estop_mid_swing_aborts_with_zero_torque() {
        let (_p, mut rig, mut cam, mut d) = setup(&[], 5);
        run_until(&mut rig, &mut cam, &mut d, StrikeState::Swinging);
        assert_eq!(d.seq.state(), StrikeState::Swinging);
        rig.send(Command::EStop).unwrap();
        drive(&mut rig, &mut cam, &mut d);
        let r = d.seq.record();
        assert_eq!(r.abort_reason, Some(AbortReason::EStop), "{r:?}");
        assert_eq!(r.aborted_in, Some(StrikeState::Swinging));
        assert_zero_torque(&mut rig);
    }

    #[test]
    fn a_trip_mid_swing_aborts_with_its_reason() {
        // A following-error limit the swing cannot keep trips it.
        let (_p, mut rig, mut cam, mut d) = setup(&["pan.following_error_limit_rad=0.002"], 6);
        drive(&mut rig, &mut cam, &mut d);
        let r = d.seq.record();
        match &r.abort_reason {
            Some(AbortReason::Trip(why)) => assert!(why.contains("following"), "{why}"),
            other => panic!("{other:?}"),
        }
        assert_zero_torque(&mut rig);
    }

    #[test]
    fn a_lost_link_aborts_and_disarms() {
        let (_p, mut rig, mut cam, mut d) = setup(&[], 7);
        run_until(&mut rig, &mut cam, &mut d, StrikeState::Tracking);
        let now = rig.now_s();
        let cmds = d.seq.on_telemetry(
            &Telemetry::Link(LinkEvent::Lost {
                silent_s: 0.05,
                seen: Default::default(),
            }),
            now,
        );
        assert_eq!(cmds, vec![Command::Disarm]);
        for c in cmds {
            rig.send(c).unwrap();
        }
        let r = d.seq.record();
        assert_eq!(r.abort_reason, Some(AbortReason::LinkLost));
        assert_eq!(r.aborted_in, Some(StrikeState::Tracking));
        assert_zero_torque(&mut rig);
    }

    #[test]
    fn an_unreachable_target_is_refused_with_the_range() {
        let p = prof(&[]);
        let e = Sequence::new(
            &p,
            SequenceConfig::from_profile(&p),
            25.0,
            Corrections::default(),
        )
        .err()
        .expect("refused");
        match &e {
            PlanError::Unreachable { min_m, max_m, .. } => {
                assert!(*min_m > 0.0 && *max_m > *min_m && *max_m < 25.0)
            }
            other => panic!("{other:?}"),
        }
        assert!(e.to_string().contains("reaches"), "{e}");
        // With a learned range correction the refusal still names the
        // target asked for, not the corrected aim.
        let learned = Corrections {
            range_m: -0.06,
            ..Corrections::default()
        };
        let e = Sequence::new(&p, SequenceConfig::from_profile(&p), 3.5, learned)
            .err()
            .expect("refused");
        assert!(
            matches!(e, PlanError::Unreachable { target_m, .. } if target_m == 3.5),
            "{e:?}"
        );
        assert!(e.to_string().contains("target 3.50 m"), "{e}");
    }

    #[test]
    fn monte_carlo_is_deterministic_for_a_seed() {
        let p = prof(&[]);
        let world = Arc::new(World::exact(&p));
        let o = MonteCarloOptions {
            launches: 4,
            target_m: 2.0,
            seed: 11,
            render: false,
            detector: Default::default(),
            feedback: true,
            learn_strikes: 1,
            cameras: 1,
            poison_truth: false,
            host_stall_ms: None,
        };
        let a = monte_carlo(&p, world.clone(), &o, &|| false).unwrap();
        let b = monte_carlo(&p, world, &o, &|| false).unwrap();
        let key = |r: &ballstriker::sim::montecarlo::MonteCarloReport| {
            r.strikes
                .iter()
                .map(|s| {
                    (
                        s.record.hit,
                        s.record.error_m,
                        s.record.lateral_error_m,
                        s.record.plan.map(|p| p.pan_speed_rad_s),
                    )
                })
                .collect::<Vec<_>>()
        };
        assert_eq!(key(&a), key(&b));
        assert_eq!(a.corrections, b.corrections);
        assert!(a.hits >= 2, "{:?}", key(&a));
    }

    /// The default profile's perturbed world (seed 1).
    fn perturbed_world() -> Arc<World> {
        let loaded =
            ballstriker::profile::parse(ballstriker::profile::EMBEDDED_DEFAULT, "test").unwrap();
        Arc::new(World::perturbed(&loaded, 1).unwrap())
    }

    fn mc(cameras: u32, launches: u32, seed: u64) -> MonteCarloOptions {
        MonteCarloOptions {
            launches,
            target_m: 2.0,
            seed,
            render: false,
            detector: Default::default(),
            feedback: true,
            learn_strikes: 10,
            cameras,
            poison_truth: false,
            host_stall_ms: None,
        }
    }

    /// The observation contract: with every fact of the world's truth
    /// poisoned (NaN) but the landings the technician measures, every
    /// plan, observed contact and learned correction of a run is
    /// bit-identical, rendered or not, one camera or two. Only the scores change.
    #[test]
    fn poisoned_truth_changes_no_plan_and_no_correction() {
        let p = prof(&[]);
        let world = perturbed_world();
        for (cameras, render) in [(1, false), (2, false), (1, true)] {
            let o = MonteCarloOptions {
                render,
                ..mc(cameras, if render { 6 } else { 16 }, 4)
            };
            let clean = monte_carlo(&p, world.clone(), &o, &|| false).unwrap();
            let poisoned = monte_carlo(
                &p,
                world.clone(),
                &MonteCarloOptions {
                    poison_truth: true,
                    ..o
                },
                &|| false,
            )
            .unwrap();
            let seen = |r: &ballstriker::sim::montecarlo::MonteCarloReport| {
                r.strikes
                    .iter()
                    .map(|s| {
                        // Every field the strike itself wrote, as JSON
                        // (NaN-safe: a bit-identical run prints the same),
                        // but the wall time its plan took.
                        let mut r = s.record.clone();
                        r.plan_latency_ms = None;
                        serde_json::to_string(&r).unwrap()
                    })
                    .collect::<Vec<_>>()
            };
            assert_eq!(seen(&clean), seen(&poisoned), "cameras {cameras}");
            assert_eq!(
                serde_json::to_string(&clean.corrections).unwrap(),
                serde_json::to_string(&poisoned.corrections).unwrap()
            );
            // The poison did reach the scores (or the test proves nothing).
            assert!(clean.timing_error_rms_ms.is_some_and(f64::is_finite));
            assert!(
                poisoned.timing_error_rms_ms.is_none_or(f64::is_nan),
                "{:?}",
                poisoned.timing_error_rms_ms
            );
        }
    }

    /// Host stalls of 150 ms at random moments of each strike, with the
    /// board's 20 ms watchdog: a stall after the swing is committed never
    /// trips it (the swing and the way home run on), and every stall
    /// before the commit that trips it aborts its strike with the reason,
    /// at zero torque.
    #[test]
    fn host_stalls_abort_cleanly_before_the_commit_and_not_after() {
        let p = prof(&[]);
        let world = perturbed_world();
        let o = MonteCarloOptions {
            host_stall_ms: Some(150.0),
            ..mc(1, 30, 3)
        };
        let r = monte_carlo(&p, world, &o, &|| false).unwrap();
        assert_eq!(r.host_stalls.len(), 30);
        let after: Vec<_> = r.host_stalls.iter().filter(|h| h.after_commit).collect();
        let before: Vec<_> = r.host_stalls.iter().filter(|h| !h.after_commit).collect();
        assert!(after.len() >= 5 && before.len() >= 5, "{:?}", r.host_stalls);
        for h in &after {
            assert!(!h.watchdog_tripped, "{h:?}");
            assert!(!h.outcome.starts_with("aborted"), "{h:?}");
        }
        assert!(after.iter().filter(|h| h.outcome == "struck").count() * 2 >= after.len());
        let tripped: Vec<_> = before.iter().filter(|h| h.watchdog_tripped).collect();
        assert!(!tripped.is_empty());
        for h in &tripped {
            assert_eq!(h.outcome, "aborted: trip: watchdog", "{h:?}");
        }
        assert_eq!(r.watchdog_trips as usize, tripped.len());
        // The strike saw each stall it outlived itself, on the rig's clock
        // (what a serial rig's telemetry shows a host that stopped looking);
        // one the watchdog ended, it did not look at again.
        for h in r.host_stalls.iter().filter(|h| !h.watchdog_tripped) {
            let seen = h.seen_by_strike_ms.unwrap_or(0.0);
            assert!((150.0..200.0).contains(&seen), "{h:?}");
        }
        for s in &r.strikes {
            for st in &s.record.host_stalls {
                assert!(st.gap_ms >= 150.0 && st.from_s.is_finite(), "{st:?}");
            }
        }
    }

    /// The contact the camera sees (the outgoing track meeting the incoming
    /// one) against the world's: on the exact world the profile's camera
    /// latency is the world's, so the estimate is unbiased to a millisecond.
    #[test]
    fn the_observed_contact_matches_the_worlds() {
        let p = prof(&[]);
        let world = Arc::new(World::exact(&p));
        let r = monte_carlo(&p, world, &mc(1, 30, 6), &|| false).unwrap();
        let struck = r.strikes.iter().filter(|s| s.truth.struck).count() as u32;
        assert!(struck >= 20, "{struck} struck");
        assert!(
            r.contacts_observed + 1 >= struck,
            "{} of {struck} contacts seen",
            r.contacts_observed
        );
        let e = r.contact_estimate_error_ms.unwrap();
        eprintln!("contact estimate against the world's: {e:?}");
        assert!(e.mean.abs() < 1.0 && e.sigma < 2.0, "{e:?}");
        for s in &r.strikes {
            if let (Some(c), Some(h)) = (s.record.contact, s.truth.contact_height_m) {
                // Within what a millisecond's timing and the ball's
                // distance off the camera's plane leave.
                assert!((c.height_m - h).abs() < 0.02, "{c:?} vs {h}");
                // A struck ball leaves the face: away along the swing, upwards.
                assert!(
                    c.exit_up_mps > 0.5 && c.exit_across_mps.abs() > 0.5,
                    "{c:?}"
                );
            }
        }
        // A ball the paddle missed is never seen leaving a face.
        for s in r.strikes.iter().filter(|s| !s.truth.struck) {
            assert!(s.record.contact.is_none(), "{:?}", s.record);
        }
    }

    /// A rig whose commands take a while to reach its loop (the serial
    /// link's lead) starts the swing that much after the plan: the plan
    /// comes that much earlier, so the swing keeps the profile's time and
    /// the landing its accuracy.
    #[test]
    fn a_command_lead_moves_the_plan_earlier_and_keeps_the_swings_time() {
        let p = prof(&[]);
        let world = Arc::new(World::exact(&p));
        let lead_s = 0.06;
        let mut swing_s = Vec::new();
        for start_lead_s in [0.0, lead_s] {
            let mut rig = SimRig::with_world(&p, &world, SimOptions::simulated(1)).unwrap();
            let mut cam = SimStrikeCamera::new(&p, world.clone(), false, 1, rig.flights()).unwrap();
            let cfg = SequenceConfig {
                start_lead_s,
                ..SequenceConfig::from_profile(&p)
            };
            let seq = Sequence::new(&p, cfg, 2.0, Corrections::default()).unwrap();
            let mut d = StrikeDriver::new(seq);
            let truth = drive(&mut rig, &mut cam, &mut d);
            let r = d.seq.record();
            assert!(truth.struck, "lead {start_lead_s}: {r:?}");
            let planned_s = r
                .states
                .iter()
                .find(|(s, _)| *s == StrikeState::Planned)
                .map(|(_, t)| *t)
                .unwrap();
            let lead = r.predicted_strike_time_s.unwrap() - planned_s;
            // The plan's lead is the profile's plus the command lead (less
            // at most a frame: it plans on the frame that crosses it).
            let want = p.strike.plan_lead_s + start_lead_s;
            assert!(
                lead > want - 1.0 / p.camera.frame_rate_hz - 0.02 && lead < want + 0.1,
                "lead {start_lead_s}: planned {lead:.3} s ahead, want about {want:.3}"
            );
            swing_s.push(lead - start_lead_s);
            assert!(
                r.error_m.unwrap().abs() < 0.25,
                "lead {start_lead_s}: {r:?}"
            );
        }
        // The swing itself (from its start to the contact) is as long.
        assert!(
            (swing_s[0] - swing_s[1]).abs() < 1.0 / p.camera.frame_rate_hz + 0.005,
            "swings of {swing_s:?} s"
        );
    }

    /// A rig whose link lost the launch event of the first launch (its
    /// telemetry batch dropped): the calibration lets that ball fall
    /// untimed and launches again, rather than failing the whole run.
    #[test]
    fn a_calibration_launch_whose_event_was_lost_is_made_again() {
        use ballstriker::rig::{Health, RigError};
        use ballstriker::strike::calibrate::observe_launches;
        /// The simulated rig, less its first launch event.
        struct LosesFirstLaunch {
            rig: SimRig,
            lost: u32,
        }
        impl Rig for LosesFirstLaunch {
            fn name(&self) -> String {
                self.rig.name()
            }
            fn is_realtime(&self) -> bool {
                false
            }
            fn send(&self, cmd: Command) -> Result<(), RigError> {
                self.rig.send(cmd)
            }
            fn telemetry(&self) -> &crossbeam_channel::Receiver<Telemetry> {
                self.rig.telemetry()
            }
            fn run_for(&mut self, dt_s: f64) -> Result<Vec<Telemetry>, RigError> {
                let mut tel = self.rig.run_for(dt_s)?;
                if self.lost == 0 {
                    let before = tel.len();
                    tel.retain(|t| !matches!(t, Telemetry::Ball(BallEvent::Launched { .. })));
                    self.lost = u32::from(tel.len() < before);
                }
                Ok(tel)
            }
            fn health(&self) -> Health {
                self.rig.health()
            }
        }
        let p = prof(&[]);
        let world = Arc::new(World::exact(&p));
        let sim = SimRig::with_world(&p, &world, SimOptions::simulated(2)).unwrap();
        let mut cam = SimStrikeCamera::new(&p, world, false, 2, sim.flights()).unwrap();
        let mut rig = LosesFirstLaunch { rig: sim, lost: 0 };
        let obs = observe_launches(&p, &mut rig, &mut cam, 3, &mut |_, _| {}, &|| false).unwrap();
        assert_eq!(rig.lost, 1, "no launch event was lost");
        assert_eq!(obs.len(), 3);
        for o in &obs {
            assert!(o.points.len() >= 10, "{} points", o.points.len());
        }
    }

    /// A landing typed with its lateral offset reaches the record and the
    /// feedback: the distance error is the straight distance's, and a
    /// square strike's lateral error turns the learned strike angle.
    #[test]
    fn a_typed_lateral_value_reaches_the_feedback() {
        use ballstriker::strike::run::Feedback;
        use ballstriker::strike::sequence::TypedLanding;
        let (p, mut rig, mut cam, mut d) = setup(&[], 1);
        let typed = TypedLanding {
            range_m: 1.9,
            lateral_m: Some(0.3),
        };
        let mut given = false;
        while !d
            .step(&mut rig, &mut cam, d.seq.awaits_landing().then_some(typed))
            .unwrap()
        {
            given |= d.seq.awaits_landing();
        }
        assert!(
            given,
            "the strike never awaited its landing: {:?}",
            d.seq.record()
        );
        let mut r = d.seq.record().clone();
        assert_eq!(r.lateral_error_m, Some(0.3), "{r:?}");
        let distance = 1.9f64.hypot(0.3);
        assert!((r.landing_m.unwrap() - distance).abs() < 1e-12, "{r:?}");
        assert!((r.error_m.unwrap() - (distance - 2.0)).abs() < 1e-12);
        // Met square at the strike angle: the lateral error is learned.
        if let Some(plan) = r.plan.as_mut() {
            plan.strike_angle_rad = p.strike.pan_strike_angle_rad;
        }
        let mut fb = Feedback::for_profile(&p);
        fb.learn(&r);
        // The Bayesian filter's first step on the strike angle: the prior
        // against one strike's scatter and the tape's, as angles at 2 m.
        let b = p.strike.feedback_angle_rad;
        let prior = b.prior.powi(2) + b.drift.powi(2);
        let tape = p.strike.landing_tape_sigma_m / 2.0;
        let k = prior / (prior + b.strike.powi(2) + tape.powi(2));
        let want = k * 0.3 / 2.0;
        assert!(
            (fb.corrections.strike_angle_rad - want).abs() < 1e-12,
            "{:?}",
            fb.corrections
        );
        let (lat, sigma) = fb.lateral_bias_m(2.0);
        assert!((lat - k * 0.3).abs() < 1e-12);
        assert!(sigma.unwrap() < 2.0 * b.prior);
        // The fixed filter takes its gain's share.
        let fixed = prof(&["strike.feedback_filter=\"fixed\""]);
        let mut fb = Feedback::for_profile(&fixed);
        fb.learn(&r);
        let want = fixed.strike.feedback_gain * 0.3 / 2.0;
        assert!((fb.corrections.strike_angle_rad - want).abs() < 1e-12);
        assert_eq!(fb.sigma, None);
    }

    #[test]
    fn two_cameras_beat_one_on_the_same_seed() {
        let p = prof(&[]);
        let world = perturbed_world();
        let one = monte_carlo(&p, world.clone(), &mc(1, 40, 3), &|| false).unwrap();
        let two = monte_carlo(&p, world, &mc(2, 40, 3), &|| false).unwrap();
        assert_eq!((one.cameras, two.cameras), (1, 2));
        let (e1, e2) = (
            one.landing_error_rms_after_feedback_m.unwrap(),
            two.landing_error_rms_after_feedback_m.unwrap(),
        );
        assert!(e2 < 0.6 * e1, "two cameras {e2} m, one {e1} m");
        assert!(e2 <= 0.04, "{e2}");
        // Within a few reachable balls: each shot's spin, its ball's drag
        // and the draught decide a marginal strike either way. Seed 3, 40
        // launches, each its own shot: two cameras struck 31 of 35, one all
        // of its reachable balls (the one-camera fit reads each ball's own
        // drag; the two-camera plan does not yet). With every launch the
        // world's first shot it was 34 of 36 against all. With the face
        // squared to the target (balls met up or down the face, nearer its
        // edge) two cameras struck 29 of 35: the room left on the face
        // allows for the readings' error but not for the timing's, which
        // moves the contact up or down the face too.
        let (h1, h2) = (
            one.hit_rate_reachable.unwrap(),
            two.hit_rate_reachable.unwrap(),
        );
        assert!(h2 >= h1 - 0.2, "struck: two cameras {h2}, one {h1}");
        // The plan used the second camera's reading, and it was close:
        // its track, extrapolated to the zone, meets each shot's spin
        // bending it (seed 3: RMS 6.9 mm, the worst 17 mm; a
        // one-camera reading errs by some 20 mm).
        let errors: Vec<f64> = two
            .strikes
            .iter()
            .filter_map(|s| Some(s.record.measured_offset_m? - s.truth.radial_offset_m?))
            .collect();
        let n = errors.len();
        assert!(n >= 30, "{n} readings");
        let rms = (errors.iter().map(|e| e * e).sum::<f64>() / n as f64).sqrt();
        assert!(rms < 0.01, "reading error RMS {rms} m");
        assert!(errors.iter().all(|e| e.abs() < 0.025), "{errors:?}");
        assert!(one
            .strikes
            .iter()
            .all(|s| s.record.measured_offset_m.is_none()));
    }

    /// One camera reads the ball's drift along its line of sight from the
    /// perspective in its track: the readings (relative to their learned
    /// mean) follow the world's radial offsets (beyond the plane is in
    /// towards the pan axis), and balls far along the swing are waited
    /// for from a rest moved behind their turned strike angle.
    #[test]
    fn one_camera_reads_the_line_of_sight_from_perspective() {
        let p = prof(&[]);
        let r = monte_carlo(&p, perturbed_world(), &mc(1, 60, 1), &|| false).unwrap();
        let pairs: Vec<(f64, f64)> = r.strikes[20..]
            .iter()
            .filter_map(|s| Some((s.record.estimated_offset_m?, s.truth.radial_offset_m?)))
            .collect();
        assert!(pairs.len() >= 35, "{} readings", pairs.len());
        let rms = |v: &mut dyn Iterator<Item = f64>| {
            let (n, s) = v.fold((0.0, 0.0), |(n, s), x| (n + 1.0, s + x * x));
            (s / n).sqrt()
        };
        let spread = rms(&mut pairs.iter().map(|p| p.1));
        let error = rms(&mut pairs.iter().map(|p| p.0 + p.1));
        assert!(
            error < 0.5 * spread,
            "reading error {error} m, spread {spread} m"
        );
        assert!(r
            .strikes
            .iter()
            .all(|s| s.record.measured_offset_m.is_none()));
        // The learned mean holds the world camera's calibration error
        // (its scale reads every launch as leaning): well beyond what 60
        // launches' spread would leave in a mean (about 0.015 m/s). The
        // webcam's own biases (the ball's shading lifts its centroid) move
        // it too: −0.044 m/s on this world, −0.08 before the camera had them.
        assert!(
            r.corrections.beyond_speed_mps.abs() > 0.03,
            "{:?}",
            r.corrections
        );
        // The rest moves for the balls whose strike angle turns well away
        // from the usual one: those far along the swing (how far depends
        // on the swing's speed too), never for a ball near the line.
        let (moved, stayed): (Vec<_>, Vec<_>) = r
            .strikes
            .iter()
            .filter_map(|s| {
                Some((
                    s.record.rest_moved_rad.is_some(),
                    s.truth.swing_offset_m?.abs(),
                ))
            })
            .partition(|s| s.0);
        assert!(!moved.is_empty() && !stayed.is_empty());
        // The move is decided on an early reading along the swing, which
        // each shot's spin bends by some mm: of the 26 moved on seed 1, one
        // ended 5.5 mm from the line, the others 14 mm or more.
        let near: Vec<f64> = moved.iter().map(|m| m.1).filter(|o| *o <= 0.01).collect();
        assert!(near.len() <= 1, "moved for balls near the line: {near:?}");
        let mean = |v: &[(bool, f64)]| v.iter().map(|s| s.1).sum::<f64>() / v.len() as f64;
        assert!(
            mean(&moved) > 2.0 * mean(&stayed),
            "moved {} m, stayed {} m",
            mean(&moved),
            mean(&stayed)
        );
    }

    #[test]
    fn two_camera_monte_carlo_is_deterministic_for_a_seed() {
        let p = prof(&[]);
        let world = perturbed_world();
        let a = monte_carlo(&p, world.clone(), &mc(2, 4, 11), &|| false).unwrap();
        let b = monte_carlo(&p, world, &mc(2, 4, 11), &|| false).unwrap();
        let key = |r: &ballstriker::sim::montecarlo::MonteCarloReport| {
            r.strikes
                .iter()
                .map(|s| (s.record.hit, s.record.error_m, s.record.measured_offset_m))
                .collect::<Vec<_>>()
        };
        assert_eq!(key(&a), key(&b));
        assert!(a
            .strikes
            .iter()
            .any(|s| s.record.measured_offset_m.is_some()));
    }

    #[test]
    fn rendered_strikes_run_the_adaptive_detector_which_finds_an_orange_ball() {
        use ballstriker::sim::strike_camera::StrikeDetector;
        // An orange ball's blue channel never passes the report's fixed
        // 150-per-channel threshold: that detector loses every launch.
        let p = prof(&["camera.ball_color=orange"]);
        let world = Arc::new(World::exact(&p));
        let o = |detector| MonteCarloOptions {
            launches: 2,
            target_m: 2.0,
            seed: 5,
            render: true,
            detector,
            feedback: true,
            learn_strikes: 1,
            cameras: 1,
            poison_truth: false,
            host_stall_ms: None,
        };
        let fixed = monte_carlo(&p, world.clone(), &o(StrikeDetector::Fixed), &|| false).unwrap();
        assert_eq!(
            fixed.aborts.get("ball_lost"),
            Some(&2),
            "{:?}",
            fixed.aborts
        );
        let a = monte_carlo(&p, world.clone(), &o(StrikeDetector::Adaptive), &|| false).unwrap();
        assert_eq!(a.detector, Some(StrikeDetector::Adaptive));
        assert!(!a.aborts.contains_key("ball_lost"), "{:?}", a.aborts);
        assert!(
            a.strikes.iter().all(|s| s.record.detections >= 15),
            "{:?}",
            a.aborts
        );
        assert!(a.hits >= 1, "{:?}", a.aborts);
        // The detectors kept from launch to launch are restarted on the
        // learnt background: the same seed gives the same strikes.
        let b = monte_carlo(&p, world, &o(StrikeDetector::Adaptive), &|| false).unwrap();
        let key = |r: &ballstriker::sim::montecarlo::MonteCarloReport| {
            r.strikes
                .iter()
                .map(|s| {
                    (
                        s.record.hit,
                        s.record.detections,
                        s.record.error_m,
                        s.record.v0_est_mps,
                    )
                })
                .collect::<Vec<_>>()
        };
        assert_eq!(key(&a), key(&b));
    }

    #[test]
    fn two_cameras_without_camera2_are_refused() {
        let mut p = prof(&[]);
        p.camera2 = None;
        let world = Arc::new(World::exact(&p));
        let e = monte_carlo(&p, world, &mc(2, 1, 1), &|| false).unwrap_err();
        assert!(e.to_string().contains("[camera2]"), "{e}");
    }
}

/// A pan friction sweep spins the pan many turns (it turns freely); the
/// strike straight after it on the same rig strikes: the loop takes the
/// pan as the same angle within its limits, where it used to trip
/// `position limit on pan` at once.
#[test]
fn a_strike_straight_after_a_pan_friction_sweep_strikes() {
    use ballstriker::ident::sweep::{run_sweep, Sweep, SweepConfig};
    use ballstriker::sim::montecarlo::{strike_scored, ScoreOptions};
    use ballstriker::sim::score::TapeMeasure;
    use ballstriker::sim::strike_camera::SimStrikeCamera;
    use ballstriker::sim::world::{World, WorldSpec};
    use ballstriker::strike::sequence::{Sequence, SequenceConfig};
    let loaded = profile::parse(EMBEDDED_DEFAULT, "test").unwrap();
    let p = loaded.profile.clone();
    let world = std::sync::Arc::new(World::build(&loaded, &WorldSpec::Exact, 3).unwrap());
    let mut rig = SimRig::with_world(&p, &world, SimOptions::simulated(3)).unwrap();
    let mut cfg = SweepConfig::for_axis(AxisId::Pan, &p);
    cfg.voltages_v.truncate(3);
    let mut sweep = Sweep::new(cfg, &p).unwrap();
    let mut last_pan_rad = 0.0;
    run_sweep(
        &mut rig,
        &mut sweep,
        |_| true,
        |_, t| {
            if let Telemetry::Samples(s) = t {
                if let Some(x) = s.last() {
                    last_pan_rad = x.position_rad[0];
                }
            }
        },
    )
    .unwrap();
    assert!(
        last_pan_rad.abs() > 2.0 * std::f64::consts::TAU,
        "the sweep turned the pan {last_pan_rad} rad: not the case under test"
    );
    // Three strikes, each as the console's `Enter` on the Strike pane runs
    // one: none may trip, and the balls within the face's reach are struck.
    let mut struck = 0;
    for k in 0..3u64 {
        let flights = rig.flights();
        let mut camera = SimStrikeCamera::new(&p, world.clone(), false, 3 + k, flights).unwrap();
        let seq = Sequence::new(
            &p,
            SequenceConfig::from_profile(&p),
            2.0,
            Default::default(),
        )
        .unwrap();
        let mut tape = TapeMeasure::new(p.strike.landing_tape_sigma_m, 3 + k);
        let so = ScoreOptions {
            poison_truth: false,
            stall: None,
        };
        let (rec, truth, _) =
            strike_scored(&mut rig, &mut camera, seq, &mut tape, so, &|| false).unwrap();
        assert!(
            rec.abort_reason.is_none(),
            "strike {k} aborted: {:?}",
            rec.abort_reason
        );
        assert!(
            rec.states.iter().any(|(s, _)| s.name() == "swinging"),
            "strike {k} never swung: {:?}",
            rec.states
        );
        struck += u32::from(truth.struck);
        eprintln!(
            "strike {k}: struck {} swing offset {:?}",
            truth.struck, truth.swing_offset_m
        );
    }
    assert!(struck >= 2, "{struck} of 3 struck");
}
