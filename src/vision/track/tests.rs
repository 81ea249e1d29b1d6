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

#[test]
fn a_period_prior_holds_a_short_jittery_clock_to_the_nominal_rate() {
    // 25 stamps with ±3 ms of jitter: alone they fix the period to ~0.25 %.
    let period = 1.0 / 30.0;
    let jitter = [2.9e-3, -1.7e-3, 0.4e-3, -3.1e-3, 2.2e-3, -0.6e-3, 1.1e-3];
    let stamps: Vec<(u64, f64)> = (0..25u64)
        .map(|i| {
            // An unlucky draw: the first few stamps late, the last few early.
            let lean = match i {
                0..=4 => 2.5e-3,
                20.. => -2.5e-3,
                _ => 0.0,
            };
            (
                i,
                0.1 + i as f64 * period + jitter[(i * 3 % 7) as usize] + lean,
            )
        })
        .collect();
    let alone = TimestampModel::fit(&stamps).unwrap();
    let held = alone.with_period_prior(period, 1e-4 * period);
    assert!((alone.period_s - period).abs() > 1e-3 * period * 0.05);
    assert!(
        (held.period_s - period).abs() < 0.2 * (alone.period_s - period).abs(),
        "{} vs {}",
        held.period_s,
        alone.period_s
    );
    assert!(held.period_sigma_s() < 0.1 * alone.period_sigma_s());
    // The line still runs through the stamps' centroid.
    let mid = held.mean_index;
    assert!(
        (held.offset_s + held.period_s * mid - (alone.offset_s + alone.period_s * mid)).abs()
            < 1e-12
    );
    // A prior that is no prior changes nothing.
    assert_eq!(alone.with_period_prior(period, f64::NAN), alone);
}

/// Heights a camera `d_m` from the launch plane, level with `hc_m`, sees
/// on that plane of a ball drifting beyond it at `vb_mps` (exact
/// perspective, drift decaying with drag).
fn seen_through_perspective(
    m: &BallModel,
    v0: f64,
    tl: f64,
    vb_mps: f64,
    d_m: f64,
    hc_m: f64,
    t: &[f64],
) -> Vec<f64> {
    t.iter()
        .map(|&ti| {
            let h = m.vertical_state(v0, ti - tl).0;
            let b = vb_mps * drift_per_speed(m, v0, ti - tl).0;
            hc_m + (h - hc_m) * d_m / (d_m + b)
        })
        .collect()
}

/// The tests' camera: 3.5 m from the launch plane, looking at 1.1 m,
/// with the launcher's drift prior about 0.
fn camera_3_5_m(point_sigma_m: f64, drag_spread_sigma: f64) -> Perspective {
    Perspective {
        distance_m: 3.5,
        center_height_m: 1.1,
        beyond_speed_sigma_mps: 0.048,
        beyond_speed_mean_mps: 0.0,
        point_sigma_m,
        drag_spread_sigma,
    }
}

/// Frames `0..` at times `t` with these heights.
fn track_points(t: &[f64], heights: Vec<f64>) -> Vec<TrackPoint> {
    t.iter()
        .zip(heights)
        .enumerate()
        .map(|(i, (&t_s, height_m))| TrackPoint {
            index: i as u64,
            t_s,
            height_m,
            row_delay_s: 0.0,
        })
        .collect()
}

#[test]
fn the_perspective_fit_reads_the_drift_along_the_line_of_sight() {
    let m = BallModel::new(0.0027, 0.040, 0.45, 1.2, 9.807);
    let (v0, tl) = (6.8, 0.213);
    // Up to 0.85 s: what the strike's plan has seen.
    let t: Vec<f64> = (7..32).map(|i| f64::from(i) / 30.0).collect();
    let persp = camera_3_5_m(0.0008, 0.0);
    let opts = FitOptions {
        perspective: Some(persp),
        ..FitOptions::default()
    };
    for vb in [-0.06, 0.04] {
        let points = track_points(&t, seen_through_perspective(&m, v0, tl, vb, 3.5, 1.1, &t));
        let f = fit_track(&m, &points, None, &opts).unwrap();
        let b = f.beyond.unwrap();
        // Noise-free points: the prior's pull is all that is left (a few %).
        assert!((b.speed_mps - vb).abs() < 0.1 * vb.abs(), "{b:?} for {vb}");
        assert!(
            b.speed_sigma_mps < 0.5 * persp.beyond_speed_sigma_mps,
            "{b:?}"
        );
        assert!((f.v0_mps - v0).abs() < 2e-3, "{}", f.v0_mps);
        // The in-plane fit, blind to it, reads v0 off.
        let plain = fit_track(&m, &points, None, &FitOptions::default()).unwrap();
        assert!(plain.beyond.is_none());
        assert!((plain.v0_mps - v0).abs() > (f.v0_mps - v0).abs());
    }
    // The prior's centre is where a track in the plane reads.
    let in_plane: Vec<TrackPoint> = t
        .iter()
        .enumerate()
        .map(|(i, &t_s)| TrackPoint {
            index: i as u64,
            t_s,
            height_m: m.vertical_state(v0, t_s - tl).0,
            row_delay_s: 0.0,
        })
        .collect();
    let f = fit_track(&m, &in_plane, None, &opts).unwrap();
    assert!(f.beyond.unwrap().speed_mps.abs() < 1e-4);
}

/// A ball of more drag than the profile's bends its track much as a drift
/// towards the camera does: held to the profile's drag, the fit reads the
/// one as the other; with the balls' drag spread as a prior it finds most
/// of the drag and leaves the drift near its truth, and the strike's
/// prediction uses the ball's own drag.
#[test]
fn a_ball_of_its_own_drag_is_not_read_as_a_drift() {
    let m = BallModel::new(0.0027, 0.040, 0.45, 1.2, 9.807);
    let heavy = with_drag_scale(&m, 0.03);
    let (v0, tl) = (6.8, 0.213);
    let t: Vec<f64> = (7..32).map(|i| f64::from(i) / 30.0).collect();
    let vb = 0.02;
    let points = track_points(
        &t,
        seen_through_perspective(&heavy, v0, tl, vb, 3.5, 1.1, &t),
    );
    let fit = |drag_spread_sigma: f64| {
        let opts = FitOptions {
            perspective: Some(camera_3_5_m(0.0003, drag_spread_sigma)),
            strike_height_m: Some(0.5),
            ..FitOptions::default()
        };
        fit_track(&m, &points, None, &opts).unwrap()
    };
    let held = fit(0.0);
    let free = fit(0.02);
    let (bh, bf) = (held.beyond.unwrap(), free.beyond.unwrap());
    assert_eq!(bh.drag_scale, 0.0);
    assert!(
        (bf.speed_mps - vb).abs() < 0.5 * (bh.speed_mps - vb).abs(),
        "held {bh:?}, free {bf:?}, truth {vb}"
    );
    assert!(bf.drag_scale > 0.015 && bf.drag_scale < 0.045, "{bf:?}");
    // The zone crossing of the ball that flew, against the two fits'.
    let truth = tl + heavy.predict(v0, 0.5).unwrap().strike_time_s;
    let err = |f: &LaunchFit| (f.strike.unwrap().time_s - truth).abs();
    assert!(
        err(&free) < 0.5 * err(&held),
        "{} {}",
        err(&free),
        err(&held)
    );
}

#[test]
fn an_implausible_line_of_sight_drift_is_refused() {
    let m = BallModel::new(0.0027, 0.040, 0.45, 1.2, 9.807);
    let (v0, tl) = (6.8, 0.213);
    let t: Vec<f64> = (7..32).map(|i| f64::from(i) / 30.0).collect();
    // A lean of 1.5 m/s along the line of sight: 30 σ of this launcher.
    let points = track_points(&t, seen_through_perspective(&m, v0, tl, 1.5, 3.5, 1.1, &t));
    let opts = FitOptions {
        perspective: Some(camera_3_5_m(1e-5, 0.0)),
        ..FitOptions::default()
    };
    let f = fit_track(&m, &points, None, &opts).unwrap();
    assert!(f.beyond.is_none(), "{:?}", f.beyond);
    let plain = fit_track(&m, &points, None, &FitOptions::default()).unwrap();
    assert_eq!(f.v0_mps, plain.v0_mps);
}

#[test]
fn drifts_in_one_pass_are_each_points_own() {
    let m = BallModel::new(0.0027, 0.040, 0.45, 1.2, 9.807);
    // Unsorted, repeated, on and off the 5 ms grid, before the launch.
    let taus = [
        1.2345,
        0.0,
        0.31,
        -0.2,
        0.005,
        1.2345,
        0.6666,
        f64::NAN,
        0.002,
    ];
    let many = drifts_per_speed(&m, 6.8, &taus);
    for (tau, got) in taus.iter().zip(&many) {
        let want = if tau.is_finite() {
            drift_per_speed(&m, 6.8, *tau).0
        } else {
            0.0
        };
        assert!(
            (got - want).abs() < 1e-6 * want.abs().max(1.0),
            "τ {tau}: {got} vs {want}"
        );
    }
    // Drag slows the drift: less than the dragless τ, not by half.
    assert!(many[0] > 0.5 * 1.2345 && many[0] < 1.2345, "{}", many[0]);
}

#[test]
fn a_repeated_picture_is_refused_and_each_point_keeps_its_rows_time() {
    let m = BallModel::new(0.0027, 0.040, 0.45, 1.2, 9.807);
    let mut tr = Tracker::new(m, FitOptions::default());
    let (v0, tl) = (6.8, 0.1);
    let readout_s = 0.02;
    let mut repeated = 0;
    for i in 0..30u64 {
        let t_frame = i as f64 / 30.0;
        tr.observe_frame(i, t_frame);
        if t_frame <= tl {
            continue;
        }
        // The ball's row moves down the image as it falls: its row's delay
        // follows its height (rows read top to bottom over the readout).
        let mut row_delay = 0.0;
        let mut h = 0.0;
        for _ in 0..5 {
            h = m.vertical_state(v0, t_frame + row_delay - tl).0;
            row_delay = crate::profile::row_delay_s(readout_s, 480, 480.0 * (1.0 - h / 2.4));
        }
        assert!(tr.add_detection(i, t_frame, row_delay, h));
        if i % 7 == 0 {
            // The driver hands the same picture again under the next number.
            repeated += 1;
            let again = tr.tracks().last().unwrap().last().copied().unwrap();
            assert!(!tr.add_detection(i + 1, t_frame + 1.0 / 30.0, again.row_delay_s, h));
        }
    }
    assert_eq!(tr.repeats(), repeated);
    let f = tr.fit_current().unwrap().unwrap();
    // Each point at its row's time: the launch is found to a fraction of a ms.
    assert!((f.t_launch_s - tl).abs() < 2e-4, "{}", f.t_launch_s);
    assert!((f.v0_mps - v0).abs() < 2e-3, "{}", f.v0_mps);
    // The same points at their frames' times are a track of another launch.
    let flat: Vec<TrackPoint> = tr.tracks()[0]
        .iter()
        .map(|p| TrackPoint {
            row_delay_s: 0.0,
            ..*p
        })
        .collect();
    let g = fit_track(&m, &flat, tr.clock().as_ref(), &FitOptions::default()).unwrap();
    assert!((g.t_launch_s - tl).abs() > 1e-3, "{}", g.t_launch_s);
}
