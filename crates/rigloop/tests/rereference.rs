//! A freely turning axis left many turns out by an open-loop run (a
//! friction sweep) is held where it is by the next closed-loop command,
//! read as the same angle within its limits, instead of tripping.

use rigloop::*;

const CPR: f64 = 4096.0;

fn config(continuous: bool) -> LoopConfig {
    let lim = AxisLimits {
        torque_limit_nm: 0.7,
        velocity_limit_rad_s: 60.0,
        position_min_rad: -core::f64::consts::TAU,
        position_max_rad: core::f64::consts::TAU,
        continuous_rotation: continuous,
        following_error_limit_rad: 0.5,
    };
    LoopConfig {
        period_s: 0.001,
        torque_per_volt_nm_per_v: [0.06, 0.06],
        max_voltage_v: [12.0, 12.0],
        rad_per_count: [core::f64::consts::TAU / CPR; 2],
        safety: SafetyConfig {
            axes: [lim, lim],
            watchdog_timeout_s: 1.0,
        },
        pan_controller: ControllerKind::Pid,
        tilt_controller: ControllerKind::Pid,
    }
}

fn gains() -> [PidGains; 2] {
    let g = PidGains {
        kp_nm_per_rad: 2.0,
        ki_nm_per_rad_s: 0.0,
        kd_nm_s_per_rad: 0.05,
        derivative_pole_rad_s: 600.0,
        integrator_limit_nm: 0.1,
    };
    [g, g]
}

/// 23.67 turns out (148.7 rad), at rest; then SetPoint 0.3 rad for 0.2 s
/// with the encoder where the axis is. The loop's outputs per period.
fn run(continuous: bool) -> (ServoLoop, Vec<ServoStep>) {
    let mut lp = ServoLoop::new(config(continuous), &gains(), None, None);
    let raw = (148.7 / (core::f64::consts::TAU / CPR)).round() as i64;
    let mut t = 0.0;
    lp.step(t, [raw, 0]);
    lp.apply(&LoopCommand::Arm).unwrap();
    let _ = lp.apply(&LoopCommand::SetPoint {
        axis: AxisId::Pan,
        position_rad: 0.3,
    });
    let mut steps = Vec::new();
    for _ in 0..200 {
        t += 0.001;
        steps.push(lp.step(t, [raw, 0]));
    }
    (lp, steps)
}

#[test]
fn a_continuous_axis_far_out_is_held_as_its_nearest_equivalent() {
    let (lp, steps) = run(true);
    assert!(lp.latched().is_none(), "tripped: {:?}", lp.latched());
    let last = steps.last().unwrap().sample;
    let turns = lp.turn_offset_counts()[0] as f64 / CPR;
    assert_eq!(turns, 24.0, "148.7 rad is 23.67 turns: 24 nearer 0.3 rad");
    // The same physical angle, read within half a turn of the target.
    let read = last.position_rad[0];
    assert!(
        (read - (148.7 - 24.0 * core::f64::consts::TAU)).abs() < 2e-3,
        "{read}"
    );
    assert!((read - 0.3).abs() <= core::f64::consts::PI, "{read}");
    // Counts and position agree after the re-reference.
    assert!((last.counts[0] as f64 * core::f64::consts::TAU / CPR - read).abs() < 1e-9);
    assert!(steps.iter().all(|s| s.new_trip.is_none()));
}

#[test]
fn an_axis_with_stops_is_not_re_referenced() {
    let (lp, _) = run(false);
    assert_eq!(lp.turn_offset_counts(), [0, 0]);
    let trip = lp
        .latched()
        .expect("outside its limits, closed loop: a trip");
    assert_eq!(trip.reason, TripReason::PositionLimit);
}
