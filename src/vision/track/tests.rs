use super::*;
use crate::model::ball::BallModel;

#[test]
fn timestamp_model_recovers_a_steady_clock() {
    let stamps: Vec<(u64, f64)> = (0..60)
        .map(|i| {
            (
                i,
                0.5 + i as f64 / 30.0 + if i % 2 == 0 { 0.002 } else { -0.002 },
            )
        })
        .collect();
    let c = TimestampModel::fit(&stamps).unwrap();
    assert!((c.period_s - 1.0 / 30.0).abs() < 1e-5);
    assert!((c.offset_s - 0.5).abs() < 1e-3);
    assert!(c.steady);
    // An erratic clock is not steady.
    let erratic: Vec<(u64, f64)> = (0..60)
        .map(|i| (i, (i as f64 / 30.0) + 0.03 * ((i * 7919 % 13) as f64 - 6.0)))
        .collect();
    assert!(!TimestampModel::fit(&erratic).unwrap().steady);
    assert!(TimestampModel::fit(&stamps[..2]).is_none());
}

#[test]
fn tracker_clock_uses_a_bounded_window() {
    let m = BallModel::new(0.0027, 0.040, 0.45, 1.2, 9.807);
    let mut tr = Tracker::new(m, FitOptions::default());
    // A clock that changes rate halfway: only the recent rate counts.
    for i in 0..6000u64 {
        let t = if i < 3000 {
            i as f64 / 25.0
        } else {
            120.0 + (i - 3000) as f64 / 30.0
        };
        tr.observe_frame(i, t);
    }
    let c = tr.clock().unwrap();
    assert_eq!(c.frames, CLOCK_WINDOW_FRAMES);
    assert!((c.period_s - 1.0 / 30.0).abs() < 1e-12);
}

#[test]
fn exact_track_is_recovered() {
    let m = BallModel::new(0.0027, 0.040, 0.45, 1.2, 9.807);
    let (v0, tl) = (6.8, 0.213);
    let t: Vec<f64> = (7..45).map(|i| f64::from(i) / 30.0).collect();
    let h: Vec<f64> = t
        .iter()
        .map(|&ti| m.vertical_state(v0, ti - tl).0)
        .collect();
    let (s, sel) = fit_heights(&m, &t, &h, &FitOptions::default()).unwrap();
    assert!((s.v0_mps - v0).abs() < 1e-7, "{}", s.v0_mps);
    assert!((s.t_launch_s - tl).abs() < 1e-8);
    assert!(sel.iter().all(|x| *x));
}

#[test]
fn too_few_points_is_an_error() {
    let m = BallModel::new(0.0027, 0.040, 0.45, 1.2, 9.807);
    assert!(fit_heights(&m, &[0.1, 0.2], &[0.5, 0.9], &FitOptions::default()).is_err());
    assert!(fit_heights(
        &m,
        &[0.1, 0.2, 0.3, 0.4, f64::NAN],
        &[0.5, 0.9, 1.0, 1.1, 1.2],
        &FitOptions::default()
    )
    .is_err());
}
