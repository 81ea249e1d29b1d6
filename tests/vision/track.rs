//! The drag-model track fit on synthetic tracks: host stamps with latency and
//! jitter, height noise, an outlier; v0 and t_launch must come back, the
//! outlier must be rejected, and the steady frame clock must beat the raw stamps.

use ballstriker::model::ball::BallModel;
use ballstriker::vision::track::{fit_track, FitOptions, TimestampModel, TrackPoint, Tracker};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

const PERIOD_S: f64 = 1.0 / 30.0;
const LATENCY_S: f64 = 0.030;

struct Synthetic {
    points: Vec<TrackPoint>,
    stamps: Vec<(u64, f64)>,
    outlier_index: u64,
}

/// Frames 0..70 at 30 Hz; the ball is launched at `t_launch_s` (true clock)
/// and seen until it falls below the launch point.
fn synthetic(
    m: &BallModel,
    v0: f64,
    t_launch_s: f64,
    jitter_s: f64,
    noise_m: f64,
    seed: u64,
) -> Synthetic {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let jitter = Normal::new(0.0, jitter_s).unwrap();
    let noise = Normal::new(0.0, noise_m).unwrap();
    let mut points = Vec::new();
    let mut stamps = Vec::new();
    for i in 0..70u64 {
        let t_true = i as f64 * PERIOD_S;
        let stamp = t_true + LATENCY_S + jitter.sample(&mut rng);
        stamps.push((i, stamp));
        let tau = t_true - t_launch_s;
        if tau > 0.0 {
            let (h, _) = m.vertical_state(v0, tau);
            if h > -0.1 {
                points.push(TrackPoint {
                    index: i,
                    t_s: stamp,
                    height_m: h + noise.sample(&mut rng),
                    row_delay_s: 0.0,
                });
            }
        }
    }
    // One wild detection (a reflection picked instead of the ball).
    let k = points.len() / 3;
    points[k].height_m += 0.35;
    let outlier_index = points[k].index;
    Synthetic {
        points,
        stamps,
        outlier_index,
    }
}

fn model() -> BallModel {
    BallModel::new(0.0027, 0.040, 0.45, 1.2, 9.807)
}

#[test]
fn recovers_v0_and_t_launch_with_jitter_and_an_outlier() {
    let m = model();
    let opts = FitOptions {
        strike_height_m: Some(0.5),
        ..FitOptions::default()
    };
    for (seed, (v0, tl)) in [(6.8, 0.21), (6.5, 0.15), (7.1, 0.27)]
        .into_iter()
        .enumerate()
    {
        let s = synthetic(&m, v0, tl, 0.003, 0.001, seed as u64);
        let clock = TimestampModel::fit(&s.stamps).unwrap();
        assert!(clock.steady);
        let f = fit_track(&m, &s.points, Some(&clock), &opts).unwrap();
        assert!(
            ((f.v0_mps - v0) / v0).abs() < 0.003,
            "v0 {} vs {v0}",
            f.v0_mps
        );
        // t_launch is on the host clock: it carries the latency.
        assert!(
            (f.t_launch_s - (tl + LATENCY_S)).abs() < 0.002,
            "t_launch {} vs {}",
            f.t_launch_s,
            tl + LATENCY_S
        );
        assert_eq!(
            f.outliers,
            vec![s.outlier_index],
            "outliers {:?}",
            f.outliers
        );
        assert_eq!(f.points_used, s.points.len() - 1);
        // Uncertainties are consistent with the errors.
        assert!(f.v0_sigma_mps > 0.0 && (f.v0_mps - v0).abs() < 5.0 * f.v0_sigma_mps);
        let dt = f.t_launch_s - tl - LATENCY_S;
        assert!(
            f.t_launch_sigma_s > 0.0 && dt.abs() < 5.0 * f.t_launch_sigma_s,
            "{dt} vs σ {}",
            f.t_launch_sigma_s
        );
        // The strike prediction agrees with the model at the true values.
        let truth = m.predict(v0, 0.5).unwrap();
        let st = f.strike.unwrap();
        assert!((st.time_s - (tl + LATENCY_S + truth.strike_time_s)).abs() < 0.005);
        assert!((st.speed_mps - truth.strike_speed_mps).abs() < 0.03);
    }
}

#[test]
fn steady_clock_beats_raw_stamps() {
    let m = model();
    let opts = FitOptions::default();
    let (mut err_clock, mut err_raw) = (0.0, 0.0);
    for seed in 0..20 {
        let s = synthetic(&m, 6.8, 0.2, 0.004, 0.0005, 100 + seed);
        let clock = TimestampModel::fit(&s.stamps).unwrap();
        let a = fit_track(&m, &s.points, Some(&clock), &opts).unwrap();
        let b = fit_track(&m, &s.points, None, &opts).unwrap();
        err_clock += (a.v0_mps - 6.8).abs();
        err_raw += (b.v0_mps - 6.8).abs();
    }
    assert!(err_clock < 0.7 * err_raw, "clock {err_clock} raw {err_raw}");
}

#[test]
fn rising_part_only_still_fits() {
    let m = model();
    let s = synthetic(&m, 6.8, 0.2, 0.003, 0.001, 42);
    let clock = TimestampModel::fit(&s.stamps).unwrap();
    let apex_t = 0.2 + m.apex_time_s(6.8);
    let rising: Vec<TrackPoint> = s
        .points
        .iter()
        .copied()
        .filter(|p| (p.index as f64) * PERIOD_S < apex_t - 0.1)
        .collect();
    assert!(rising.len() >= 8);
    let f = fit_track(&m, &rising, Some(&clock), &FitOptions::default()).unwrap();
    assert!(((f.v0_mps - 6.8) / 6.8).abs() < 0.01, "v0 {}", f.v0_mps);
}

#[test]
fn tracker_splits_launches_and_fits_each() {
    let m = model();
    let mut tr = Tracker::new(m, FitOptions::default());
    // Two launches 3 s apart on one clock.
    for (offset, v0) in [(0.0, 6.6), (3.0, 7.0)] {
        let base = (offset / PERIOD_S).round() as u64;
        for i in 0..60u64 {
            let t = (base + i) as f64 * PERIOD_S;
            tr.observe_frame(base + i, t);
            let tau = t - offset - 0.2;
            if tau > 0.0 {
                let (h, _) = m.vertical_state(v0, tau);
                if h > 0.0 {
                    tr.add_detection(base + i, t, 0.0, h);
                }
            }
        }
    }
    let fits = tr.fit_all();
    assert_eq!(fits.len(), 2);
    let v: Vec<f64> = fits.iter().map(|f| f.as_ref().unwrap().v0_mps).collect();
    assert!(
        (v[0] - 6.6).abs() < 1e-3 && (v[1] - 7.0).abs() < 1e-3,
        "{v:?}"
    );
    assert!((tr.fit_current().unwrap().unwrap().v0_mps - 7.0).abs() < 1e-3);
}
