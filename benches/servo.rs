//! One servo-loop period: pan LQG following a strike trajectory, tilt PID,
//! estimators and safety checks (the 1 kHz hot path; budget 5 µs).
use ballstriker::control::servo::{ServoConfig, ServoLoop};
use ballstriker::control::trajectory::{plan_strike, Limits};
use ballstriker::model::dynamics::PanTiltModel;
use ballstriker::profile;
use ballstriker::rig::{AxisId, Command, ControllerKind, GainSet};
use ballstriker::sim::rig::design_lqg;
use criterion::{black_box, criterion_group, criterion_main, Criterion};

fn benches(c: &mut Criterion) {
    let p = profile::parse(profile::EMBEDDED_DEFAULT, "bench")
        .unwrap()
        .profile;
    let gains = GainSet::from_profile(&p);
    let model = PanTiltModel::from_profile(&p);
    let lqg = design_lqg(&model, &p, &gains, p.control.tilt_setpoint_rad);
    let mut lp = ServoLoop::new(ServoConfig::from_profile(&p), &gains, lqg);
    lp.step(0.0, [0, 0]);
    lp.apply(&Command::Arm).unwrap();
    lp.apply(&Command::SetController {
        axis: AxisId::Pan,
        kind: ControllerKind::Lqg,
    })
    .unwrap();
    lp.apply(&Command::SetPoint {
        axis: AxisId::Tilt,
        position_rad: 0.785,
    })
    .unwrap();
    let plan = plan_strike(
        0.0,
        1.5,
        0.8,
        5.0,
        &Limits {
            velocity_max_rad_s: 7.877,
            accel_max_rad_s2: 60.0,
        },
    )
    .unwrap();
    lp.apply(&Command::Follow {
        axis: AxisId::Pan,
        trajectory: Box::new(plan.trajectory),
    })
    .unwrap();
    let mut k: u64 = 1;
    c.bench_function("servo_step_lqg_trajectory_safety", |b| {
        b.iter(|| {
            k += 1;
            let t = (k % 700) as f64 * 0.001;
            // counts that follow the trajectory, so the loop stays in its normal path
            let r = plan.trajectory.sample(t).position_rad;
            let counts = [(r / (std::f64::consts::TAU / 4096.0)) as i64, 512];
            if k.is_multiple_of(700) {
                lp.heartbeat();
            }
            black_box(lp.step(black_box(t), black_box(counts)))
        })
    });
    let mut st = ballstriker::model::dynamics::JointState::at(0.0, 0.785);
    c.bench_function("sim_period_plant_plus_loop", |b| {
        b.iter(|| {
            k += 1;
            let counts = [
                model.encoder_counts(0, st.position_rad[0]),
                model.encoder_counts(1, st.position_rad[1]),
            ];
            let out = lp.step((k % 700) as f64 * 0.001, counts);
            model.step(&mut st, out.sample.torque_nm, 0.001);
            black_box(st)
        })
    });
}

criterion_group!(servo_benches, benches);
criterion_main!(servo_benches);
