//! Benches for the physical models: one pan-tilt model step, one flight solve.
use ballstriker::model::ball::{flight, BallModel, FlightOptions};
use ballstriker::model::dynamics::{JointState, PanTiltModel};
use ballstriker::profile;
use criterion::{black_box, criterion_group, criterion_main, Criterion};

fn benches(c: &mut Criterion) {
    let p = profile::parse(profile::EMBEDDED_DEFAULT, "bench")
        .unwrap()
        .profile;
    let m = PanTiltModel::from_profile(&p);
    let mut st = JointState::at(0.0, 0.5);
    st.velocity_rad_s = [3.0, 1.0];
    st.stuck = [false, false];
    c.bench_function("model_step_1ms", |b| {
        b.iter(|| {
            let mut s = st;
            m.step(&mut s, black_box([0.3, 0.2]), 0.001);
            s
        })
    });
    let bm = BallModel::from_profile(&p);
    c.bench_function("flight_solve_6mps_30deg", |b| {
        b.iter(|| flight(&bm, black_box(6.0), 30.0, 0.8, FlightOptions::default()).unwrap())
    });
}

criterion_group!(model_benches, benches);
criterion_main!(model_benches);
