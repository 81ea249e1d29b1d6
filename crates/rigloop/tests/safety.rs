//! The safety layer's promises, whatever the host sends and the encoders read:
//! no voltage beyond the axis's limits, and a latched e-stop stays latched
//! (zero voltage, arming refused) until a re-arm.

use proptest::prelude::*;
use rigloop::*;

fn limits(torque_limit_nm: f64) -> AxisLimits {
    AxisLimits {
        torque_limit_nm,
        velocity_limit_rad_s: 25.0,
        position_min_rad: -2.5,
        position_max_rad: 2.5,
        continuous_rotation: false,
        following_error_limit_rad: 0.4,
    }
}

fn config() -> LoopConfig {
    LoopConfig {
        period_s: 0.001,
        torque_per_volt_nm_per_v: [0.06, 0.0606],
        max_voltage_v: [12.0, 12.0],
        rad_per_count: [core::f64::consts::TAU / 4096.0; 2],
        safety: SafetyConfig {
            axes: [limits(0.72), limits(0.5)],
            watchdog_timeout_s: 1.0,
        },
        pan_controller: ControllerKind::Pid,
        tilt_controller: ControllerKind::Model,
    }
}

fn tilt_model() -> TiltModelConfig {
    TiltModelConfig {
        period_s: 0.001,
        inertia_kg_m2: 0.004,
        gravity_sin_nm: 0.08,
        gravity_cos_nm: 0.01,
        friction: Friction {
            coulomb_positive_nm: 0.02,
            viscous_positive_nm_s_per_rad: 0.003,
            coulomb_negative_nm: 0.025,
            viscous_negative_nm_s_per_rad: 0.004,
            stiction_nm: 0.03,
        },
        friction_smoothing_rad_s: 0.02,
        kp_nm_per_rad: 6.0,
        kd_nm_s_per_rad: 0.2,
        ki_nm_per_rad_s: 20.0,
        integral_dead_band_rad: 0.0008,
        integrator_limit_nm: 0.2,
        observer_l_position: 0.4,
        observer_l_velocity_per_s: 60.0,
        torque_budget_fraction: 0.8,
        min_move_s: 0.05,
    }
}

fn lqg() -> LqgParams {
    let t = 0.001;
    let j = 0.01;
    LqgParams {
        inertia_kg_m2: j,
        viscous_model_nm_s_per_rad: 0.002,
        friction: Friction {
            coulomb_positive_nm: 0.03,
            viscous_positive_nm_s_per_rad: 0.002,
            coulomb_negative_nm: 0.03,
            viscous_negative_nm_s_per_rad: 0.002,
            stiction_nm: 0.04,
        },
        k: [40.0, 1.5],
        ad: [
            [1.0, t, 0.5 * t * t / j],
            [0.0, 1.0, t / j],
            [0.0, 0.0, 1.0],
        ],
        bd: [0.5 * t * t / j, t / j, 0.0],
        m: [0.3, 20.0, 0.5],
        half_count_rad: 0.5 * core::f64::consts::TAU / 4096.0,
        reference_rest_rad_s: 1e-4,
        kick_margin: 1.2,
        kick_periods: 2,
    }
}

fn pid() -> [PidGains; 2] {
    [PidGains {
        kp_nm_per_rad: 30.0,
        ki_nm_per_rad_s: 10.0,
        kd_nm_s_per_rad: 0.8,
        derivative_pole_rad_s: 150.0,
        integrator_limit_nm: 0.3,
    }; 2]
}

fn axis() -> impl Strategy<Value = AxisId> {
    prop_oneof![Just(AxisId::Pan), Just(AxisId::Tilt)]
}

/// Any value, wild ones included.
fn value() -> impl Strategy<Value = f64> {
    prop_oneof![
        4 => -3.0..3.0f64,
        1 => -1e6..1e6f64,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(f64::NEG_INFINITY),
    ]
}

fn command() -> impl Strategy<Value = LoopCommand> {
    prop_oneof![
        Just(LoopCommand::Arm),
        Just(LoopCommand::Disarm),
        Just(LoopCommand::Heartbeat),
        (
            axis(),
            prop_oneof![
                Just(ControllerKind::Pid),
                Just(ControllerKind::Lqg),
                Just(ControllerKind::Model)
            ]
        )
            .prop_map(|(axis, kind)| LoopCommand::SetController { axis, kind }),
        (axis(), value())
            .prop_map(|(axis, position_rad)| LoopCommand::SetPoint { axis, position_rad }),
        (axis(), value(), value(), value()).prop_map(|(axis, c, a, f)| LoopCommand::Follow {
            axis,
            trajectory: Trajectory::Sine {
                center_rad: c,
                amplitude_rad: a,
                freq_hz: f,
                ramp_s: 0.1,
                duration_s: 5.0,
            },
        }),
        (axis(), value(), value(), value()).prop_map(|(axis, k, d, v)| LoopCommand::Voltage {
            axis,
            program: VoltageProgram {
                kick_voltage_v: k * 100.0,
                kick_duration_s: d,
                hold_voltage_v: v * 100.0,
            },
        }),
        axis().prop_map(|axis| LoopCommand::Idle { axis }),
    ]
}

/// A period's encoder reading: near the last one, or anywhere.
fn counts() -> impl Strategy<Value = [i64; 2]> {
    prop_oneof![
        4 => [-1500i64..1500, -1500i64..1500],
        1 => [any::<i64>(), any::<i64>()],
    ]
}

fn voltage_limit(cfg: &LoopConfig, i: usize) -> f64 {
    cfg.max_voltage_v[i].min(cfg.safety.axes[i].torque_limit_nm / cfg.torque_per_volt_nm_per_v[i])
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    #[test]
    fn voltages_never_exceed_the_limits(
        script in prop::collection::vec((prop::option::of(command()), counts(), 1usize..20), 1..40),
    ) {
        let cfg = config();
        let mut lp = ServoLoop::new(cfg, &pid(), Some(lqg()), Some(tilt_model()));
        let mut t_s = 0.0;
        for (cmd, c, periods) in script {
            if let Some(cmd) = cmd {
                let _ = lp.apply(&cmd);
            }
            for _ in 0..periods {
                let s = lp.step(t_s, c).sample;
                for i in 0..2 {
                    let v = s.voltage_v[i];
                    prop_assert!(v.is_finite() && v.abs() <= voltage_limit(&cfg, i) * (1.0 + 1e-12),
                        "axis {i}: {v} V");
                    prop_assert!(s.torque_nm[i].abs() <= cfg.safety.axes[i].torque_limit_nm * (1.0 + 1e-12));
                }
                t_s += cfg.period_s;
            }
        }
    }

    #[test]
    fn an_estop_alone_latches_as_an_estop(c in counts()) {
        let mut lp = ServoLoop::new(config(), &pid(), Some(lqg()), Some(tilt_model()));
        let _ = lp.step(0.0, c);
        lp.apply(&LoopCommand::EStop).unwrap();
        prop_assert_eq!(lp.latched().map(|t| t.reason), Some(TripReason::EStop));
        prop_assert_eq!(lp.apply(&LoopCommand::Arm), Err(Refusal::ArmWhileLatched(lp.latched().unwrap())));
    }

    #[test]
    fn a_latched_estop_stays_latched(
        before in prop::collection::vec(command(), 0..10),
        after in prop::collection::vec((command(), counts()), 1..60),
    ) {
        let cfg = config();
        let mut lp = ServoLoop::new(cfg, &pid(), Some(lqg()), Some(tilt_model()));
        let _ = lp.apply(&LoopCommand::Arm);
        for c in &before {
            let _ = lp.apply(c);
        }
        let _ = lp.step(0.0, [0, 0]);
        prop_assert!(lp.apply(&LoopCommand::EStop).is_ok());
        // The e-stop latches (or a trip already latched stays, with its time).
        let latched = lp.latched();
        prop_assert!(latched.is_some());
        let mut t_s = 0.001;
        for (cmd, c) in after {
            let r = lp.apply(&cmd);
            if cmd == LoopCommand::Arm {
                prop_assert_eq!(r, Err(Refusal::ArmWhileLatched(latched.unwrap())));
            }
            let s = lp.step(t_s, c).sample;
            prop_assert_eq!(s.voltage_v, [0.0; 2]);
            prop_assert_eq!(s.torque_nm, [0.0; 2]);
            prop_assert!(s.tripped && !s.armed);
            prop_assert_eq!(lp.latched(), latched);
            t_s += cfg.period_s;
        }
        // Only a re-arm clears it; arming then works.
        prop_assert!(lp.apply(&LoopCommand::Rearm).is_ok());
        prop_assert!(lp.latched().is_none());
        prop_assert!(lp.apply(&LoopCommand::Arm).is_ok());
    }
}

#[test]
fn refusals_name_their_cause() {
    let mut lp = ServoLoop::new(config(), &pid(), None, None);
    let sp = LoopCommand::SetPoint {
        axis: AxisId::Tilt,
        position_rad: 0.5,
    };
    assert_eq!(lp.apply(&sp), Err(Refusal::NotArmed));
    let lqg_on = LoopCommand::SetController {
        axis: AxisId::Pan,
        kind: ControllerKind::Lqg,
    };
    assert_eq!(lp.apply(&lqg_on), Err(Refusal::NoLqgDesign));
    let model_on = LoopCommand::SetController {
        axis: AxisId::Tilt,
        kind: ControllerKind::Model,
    };
    assert_eq!(lp.apply(&model_on), Err(Refusal::NoTiltModel));
    let pan_model_on = LoopCommand::SetController {
        axis: AxisId::Pan,
        kind: ControllerKind::Model,
    };
    assert_eq!(lp.apply(&pan_model_on), Err(Refusal::NoPanModel));
    // Loaded over the "wire", both are accepted; the tilt moves to the
    // configured start controller.
    assert!(lp.apply(&LoopCommand::SetLqg(Some(lqg()))).is_ok());
    assert!(lp.apply(&LoopCommand::SetTiltModel(tilt_model())).is_ok());
    assert_eq!(lp.controller(AxisId::Tilt), ControllerKind::Model);
    assert!(lp.apply(&lqg_on).is_ok());
    // The pan's model (this loop starts the pan on PID: it stays there).
    let pan_model = TiltModelConfig {
        gravity_sin_nm: 0.0,
        gravity_cos_nm: 0.0,
        ..tilt_model()
    };
    assert!(lp.apply(&LoopCommand::SetPanModel(pan_model)).is_ok());
    assert_eq!(lp.controller(AxisId::Pan), ControllerKind::Lqg);
    assert!(lp.apply(&pan_model_on).is_ok());
    assert_eq!(lp.controller(AxisId::Pan), ControllerKind::Model);
    assert!(lp.apply(&lqg_on).is_ok());
    let mut bad = tilt_model();
    bad.inertia_kg_m2 = f64::NAN;
    assert!(matches!(
        lp.apply(&LoopCommand::SetTiltModel(bad)),
        Err(Refusal::BadParameter {
            name: "tilt model inertia_kg_m2",
            ..
        })
    ));
    lp.apply(&LoopCommand::Arm).unwrap();
    let far = LoopCommand::SetPoint {
        axis: AxisId::Pan,
        position_rad: 9.0,
    };
    let e = lp.apply(&far).unwrap_err();
    assert!(matches!(
        e,
        Refusal::SetPointOutOfRange {
            axis: AxisId::Pan,
            ..
        }
    ));
}
