use super::*;
use crate::vision::detect::RectPx;

fn profile() -> Profile {
    crate::profile::parse(crate::profile::EMBEDDED_DEFAULT, "t")
        .unwrap()
        .profile
}

#[test]
fn deterministic_for_a_seed() {
    let p = profile();
    let a = simulate_launches(&p, 1, 7).unwrap();
    let b = simulate_launches(&p, 1, 7).unwrap();
    assert_eq!(a[0].launch.speed_mps, b[0].launch.speed_mps);
    let (ia, ta) = a[0].camera.render(12).unwrap();
    let (ib, tb) = b[0].camera.render(12).unwrap();
    assert_eq!(ta, tb);
    assert_eq!(ia.data_bytes().unwrap(), ib.data_bytes().unwrap());
    let c = simulate_launches(&p, 1, 8).unwrap();
    assert_ne!(a[0].launch.speed_mps, c[0].launch.speed_mps);
}

#[test]
fn background_respects_the_reports_histogram() {
    let mut p = profile();
    p.camera.dirt_specks = 200;
    let none: Arc<dyn BallTruth> = Arc::new(|_t: f64| None);
    let cam = SimCamera::from_profile(&p, none, 1, 3).unwrap();
    let (img, _) = cam.render(0).unwrap();
    let px = img.data_bytes().unwrap();
    let max = |c: usize| px.iter().skip(c).step_by(3).copied().max().unwrap();
    // Red and green stay under 141 (noise included); dirt lifts blue well above.
    assert!(max(1) < 141 && max(2) < 141, "g {} r {}", max(1), max(2));
    assert!(max(0) > 170, "blue {}", max(0));
}

#[test]
fn ball_is_drawn_where_the_truth_says() {
    let p = profile();
    let truth: Arc<dyn BallTruth> = Arc::new(|_t: f64| Some((0.1, 1.0)));
    let cam = SimCamera::from_profile(&p, truth, 1, 3).unwrap();
    let t = cam.view().truth_at(0);
    assert!(t.fully_in_view && !t.absent);
    let (u, v) = t.centroid_px.unwrap();
    let (img, _) = cam.render(0).unwrap();
    let px = img
        .at_2d::<opencv::core::Vec3b>(v.round() as i32, u.round() as i32)
        .unwrap();
    assert!(px[0] == 255 && px[1] == 255 && px[2] == 255, "{px:?}");
}

#[test]
fn host_stamps_carry_latency_and_jitter() {
    let p = profile();
    let none: Arc<dyn BallTruth> = Arc::new(|_t: f64| None);
    let cam = SimCamera::from_profile(&p, none, 300, 3).unwrap();
    let d: Vec<f64> = (0..300)
        .map(|i| {
            let t = cam.view().truth_at(i);
            t.t_host_s - t.t_mid_s
        })
        .collect();
    let mean = d.iter().sum::<f64>() / d.len() as f64;
    let sd = (d.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / d.len() as f64).sqrt();
    assert!((mean - p.camera.latency_s).abs() < 0.001, "mean {mean}");
    assert!((sd - p.camera.jitter_s).abs() < 0.0006, "sd {sd}");
}

#[test]
fn colour_gain_and_glints_are_rendered() {
    let p = profile();
    let camera = PlaneCamera::from_profile(&p.camera).unwrap();
    let truth: Arc<dyn BallTruth> = Arc::new(|_t: f64| Some((0.1, 1.0)));
    let mut cfg = SimCameraConfig::from_profile(&p, 1);
    cfg.ball_color = BallColor::Orange;
    cfg.gain = 0.5;
    cfg.noise_sigma = 0.0;
    cfg.dirt_specks = 0;
    let cam = SimCamera::new(cfg.clone(), camera, truth.clone(), 3).unwrap();
    let (u, v) = cam.view().truth_at(0).centroid_px.unwrap();
    let (img, _) = cam.render(0).unwrap();
    let px = *img
        .at_2d::<opencv::core::Vec3b>(v.round() as i32, u.round() as i32)
        .unwrap();
    // Orange at half gain: red 155, green 75, blue 20 — no channel clipped.
    assert!(
        px[2] > 140 && px[2] < 170 && px[1] > 60 && px[1] < 90 && px[0] < 40,
        "{px:?}"
    );
    // Half the light: the darkest background is half the profile's.
    let corner = *img.at_2d::<opencv::core::Vec3b>(0, 0).unwrap();
    assert!(corner[1] >= 4 && corner[1] <= 6, "{corner:?}");
    // Glints: near-white spots on a background with no dirt.
    let none: Arc<dyn BallTruth> = Arc::new(|_t: f64| None);
    cfg.gain = 1.0;
    cfg.glints = 30;
    let cam = SimCamera::new(cfg.clone(), camera, none, 3).unwrap();
    let (img, _) = cam.render(0).unwrap();
    let green_max = img
        .data_bytes()
        .unwrap()
        .iter()
        .skip(1)
        .step_by(3)
        .max()
        .copied();
    assert!(green_max.unwrap() > 200, "{green_max:?}");
    cfg.gain = 0.0;
    assert!(SimCamera::new(cfg, camera, truth, 3).is_err());
}

/// The residual of a frame against the camera's noiseless background, per
/// byte (B, G, R interleaved).
fn residuals(cam: &SimCamera, img: &Mat) -> Vec<f64> {
    img.data_bytes()
        .unwrap()
        .iter()
        .zip(cam.background.iter())
        .map(|(&v, &b)| f64::from(v) - f64::from(b))
        .collect()
}

fn mean_sd(v: &[f64]) -> (f64, f64) {
    let m = v.iter().sum::<f64>() / v.len() as f64;
    let var = v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / v.len() as f64;
    (m, var.sqrt())
}

fn correlation(a: &[f64], b: &[f64]) -> f64 {
    let (ma, sa) = mean_sd(a);
    let (mb, sb) = mean_sd(b);
    let c = a
        .iter()
        .zip(b)
        .map(|(x, y)| (x - ma) * (y - mb))
        .sum::<f64>()
        / a.len() as f64;
    c / (sa * sb)
}

#[test]
fn sensor_noise_is_independent_normal_with_the_profiles_sigma() {
    let mut p = profile();
    p.camera.dirt_specks = 0;
    let sigma = p.camera.noise_sigma;
    assert!(sigma >= 2.0, "the test needs visible noise, σ = {sigma}");
    let none: Arc<dyn BallTruth> = Arc::new(|_t: f64| None);
    let cam = SimCamera::from_profile(&p, none, 2, 5).unwrap();
    let r0 = residuals(&cam, &cam.render(0).unwrap().0);
    let r1 = residuals(&cam, &cam.render(1).unwrap().0);
    // Rounding to bytes adds a uniform ±½ (variance 1/12); the background
    // (≥ 9.5 grey levels) keeps the clipping at 0 out of the way.
    let expected_sd = (sigma * sigma + 1.0 / 12.0).sqrt();
    for r in [&r0, &r1] {
        let (m, sd) = mean_sd(r);
        assert!(m.abs() < 0.03, "mean {m}");
        assert!(
            (sd / expected_sd - 1.0).abs() < 0.01,
            "σ {sd}, expected {expected_sd}"
        );
        // Normal: about 68.3 % within one σ, 95.4 % within two.
        let within = |k: f64| r.iter().filter(|x| x.abs() <= k * sigma).count() as f64;
        let n = r.len() as f64;
        assert!(
            (within(1.0) / n - 0.683).abs() < 0.02,
            "{}",
            within(1.0) / n
        );
        assert!(
            (within(2.0) / n - 0.954).abs() < 0.01,
            "{}",
            within(2.0) / n
        );
    }
    // Independent across channels, neighbouring pixels and frames.
    let chan = |r: &[f64], c: usize| r.iter().skip(c).step_by(3).copied().collect::<Vec<_>>();
    let (b, g, red) = (chan(&r0, 0), chan(&r0, 1), chan(&r0, 2));
    let right: Vec<f64> = g[1..].to_vec();
    let w = p.camera.width_px as usize;
    let below: Vec<f64> = g[w..].to_vec();
    for (what, a, c) in [
        ("blue-green", &b[..], &g[..]),
        ("green-red", &g[..], &red[..]),
        ("pixel to its right", &g[..g.len() - 1], &right[..]),
        ("pixel below", &g[..g.len() - w], &below[..]),
        ("next frame", &r0[..], &r1[..]),
    ] {
        let rho = correlation(a, c);
        assert!(rho.abs() < 0.01, "{what}: correlation {rho}");
    }
    // No noise configured: the frame is the background, rounded.
    let quiet = cam.reconfigured(|c| c.noise_sigma = 0.0).unwrap();
    let (img, _) = quiet.render(0).unwrap();
    assert_eq!(
        img.data_bytes().unwrap(),
        quiet.noiseless_background().unwrap().data_bytes().unwrap()
    );
}

#[test]
fn a_region_render_is_the_full_render_inside_the_region() {
    let p = profile();
    // The ball rising fast through the middle: a blurred streak that the
    // region below cuts in two.
    let truth: Arc<dyn BallTruth> = Arc::new(|t: f64| Some((0.0, 1.0 + 6.0 * t)));
    let cam = SimCamera::from_profile(&p, truth, 3, 11).unwrap();
    let (u, v) = cam.view().truth_at(1).centroid_px.unwrap();
    let region = RectPx {
        x: u as i32 - 40,
        y: v as i32,
        width: 80,
        height: 200,
    };
    let (w, h) = (p.camera.width_px as usize, p.camera.height_px as usize);
    let bg = cam.noiseless_background().unwrap();
    let bg = bg.data_bytes().unwrap();
    let mut kept = Mat::default();
    for index in 0..3 {
        let (full, t_full) = cam.render(index).unwrap();
        let (part, t_part) = cam.render_region(index, region).unwrap();
        let t_into = cam.render_region_into(index, region, &mut kept).unwrap();
        assert_eq!(t_full, t_part);
        assert_eq!(t_full, t_into);
        let (f, r, k) = (
            full.data_bytes().unwrap(),
            part.data_bytes().unwrap(),
            kept.data_bytes().unwrap(),
        );
        assert_eq!(r, k, "frame {index}: into a kept buffer");
        let mut inside = 0;
        let mut ball = 0;
        for y in 0..h {
            for x in 0..w {
                let i = (y * w + x) * 3;
                let within = (region.x as usize..(region.x + region.width) as usize).contains(&x)
                    && (region.y as usize..(region.y + region.height) as usize).contains(&y);
                let want = if within { &f[i..i + 3] } else { &bg[i..i + 3] };
                assert_eq!(&r[i..i + 3], want, "frame {index} pixel ({x}, {y})");
                inside += usize::from(within);
                ball += usize::from(within && r[i + 1] > 150);
            }
        }
        assert_eq!(inside, 80 * 200);
        if index == 1 {
            assert!(ball > 10, "the ball's part in the region: {ball} px");
        }
    }
    // A region partly outside the frame is clipped; one wholly outside
    // leaves the background.
    let (full, _) = cam.render(0).unwrap();
    let (all, _) = cam
        .render_region(
            0,
            RectPx {
                x: -10,
                y: -10,
                width: 10_000,
                height: 10_000,
            },
        )
        .unwrap();
    assert_eq!(full.data_bytes().unwrap(), all.data_bytes().unwrap());
    let (none, _) = cam
        .render_region(
            0,
            RectPx {
                x: 700,
                y: 0,
                width: 10,
                height: 10,
            },
        )
        .unwrap();
    assert_eq!(none.data_bytes().unwrap(), bg);
}

/// A ball rising at `speed_mps` through the middle of the view.
fn rising(speed_mps: f64) -> Arc<dyn BallTruth> {
    Arc::new(move |t: f64| Some((0.05, 0.2 + speed_mps * t)))
}

/// The bright pixels' centroid of a rendered frame (its row and column).
fn bright_centroid(img: &Mat) -> (f64, f64) {
    let (w, h) = (img.cols() as usize, img.rows() as usize);
    let px = img.data_bytes().unwrap();
    let (mut su, mut sv, mut n) = (0.0, 0.0, 0.0);
    for y in 0..h {
        for x in 0..w {
            let g = f64::from(px[(y * w + x) * 3 + 1]);
            if g > 60.0 {
                su += x as f64 * g;
                sv += y as f64 * g;
                n += g;
            }
        }
    }
    (su / n, sv / n)
}

#[test]
fn a_rolling_shutter_draws_each_row_at_its_own_time() {
    let mut p = profile();
    p.camera.noise_sigma = 0.0;
    p.camera.dirt_specks = 0;
    p.camera.readout_s = 0.02;
    let camera = PlaneCamera::from_profile(&p.camera).unwrap();
    let cfg = SimCameraConfig::from_profile(&p, 40);
    let cam = SimCamera::new(cfg.clone(), camera, rising(4.0), 3).unwrap();
    let mut rows_seen = Vec::new();
    for index in [3u64, 6, 9] {
        let t = cam.view().truth_at(index);
        let (u, v) = t.centroid_px.unwrap();
        // The truth's time is its row's: the frame's middle row's plus the
        // row's delay, and the ball is where the truth says at that time.
        let delay = p.camera.row_delay_s(v);
        assert!((t.t_row_s - t.t_mid_s - delay).abs() < 1e-6, "{t:?}");
        let (x, h) = t.position_m.unwrap();
        assert!((h - (0.2 + 4.0 * t.t_row_s)).abs() < 1e-9 && x == 0.05);
        // The drawn ball is there, not where it was at the middle row's time.
        let (img, _) = cam.render(index).unwrap();
        let (cu, cv) = bright_centroid(&img);
        assert!(
            (cu - u).abs() < 0.2 && (cv - v).abs() < 0.5,
            "{cu},{cv} vs {u},{v}"
        );
        let global = cam.view().clone();
        let mut g = global.clone();
        g.config.readout_s = 0.0;
        let (_, v_global) = g.truth_at(index).centroid_px.unwrap();
        rows_seen.push((v, v_global, delay));
    }
    // Rising through rows below the middle the ball is read late (higher,
    // so a smaller row); the correction is milliseconds, pixels of travel.
    assert!(
        rows_seen.iter().any(|r| (r.0 - r.1).abs() > 2.0),
        "{rows_seen:?}"
    );
    for (v, vg, d) in rows_seen {
        assert!((v < vg) == (d > 0.0), "{v} {vg} {d}");
    }
}

#[test]
fn dropped_frames_never_arrive_and_repeats_carry_the_picture_before() {
    let p = profile();
    let camera = PlaneCamera::from_profile(&p.camera).unwrap();
    let mut cfg = SimCameraConfig::from_profile(&p, 400);
    cfg.sensor.drop_rate = 0.05;
    cfg.sensor.duplicate_rate = 0.05;
    let mut cam = SimCamera::new(cfg, camera, rising(0.5), 11).unwrap();
    let view = cam.view().clone();
    let mut last: Option<Frame> = None;
    let (mut skipped, mut repeats) = (0, 0);
    while let Some(f) = cam.next_frame().unwrap() {
        let (delivery, _) = view.delivery(f.index);
        assert_ne!(delivery, Delivery::Dropped, "frame {} arrived", f.index);
        if let Some(prev) = &last {
            skipped += f.index - prev.index - 1;
            let same = f.image.data_bytes().unwrap() == prev.image.data_bytes().unwrap();
            if delivery == Delivery::Repeated && f.index == prev.index + 1 {
                // The same picture (noise and all) under a later stamp.
                assert!(same && f.t_s > prev.t_s, "frame {}", f.index);
                repeats += 1;
            } else {
                assert!(!same, "frame {}", f.index);
            }
        }
        last = Some(f);
    }
    assert!((8..40).contains(&skipped), "{skipped} skipped");
    assert!(repeats >= 5, "{repeats} repeats");
}

#[test]
fn a_webcams_sensor_and_encoder_change_the_ball_not_the_scene() {
    let mut p = profile();
    p.camera.readout_s = 0.0;
    let camera = PlaneCamera::from_profile(&p.camera).unwrap();
    let still: Arc<dyn BallTruth> = Arc::new(|_t: f64| Some((0.05, 1.0)));
    let ideal = SimCamera::new(
        SimCameraConfig::from_profile(&p, 2),
        camera,
        still.clone(),
        5,
    )
    .unwrap();
    let (a, _) = ideal.render(1).unwrap();
    let real = ideal
        .reconfigured(|c| {
            c.sensor.jpeg_quality = 70;
            c.sensor.ball_shading = 0.4;
            c.sensor.blooming = 0.1;
        })
        .unwrap();
    let (b, _) = real.render(1).unwrap();
    let (pa, pb) = (a.data_bytes().unwrap(), b.data_bytes().unwrap());
    let w = p.camera.width_px as usize;
    let (u, v) = real.view().truth_at(1).centroid_px.unwrap();
    let (mut near, mut far) = (0, 0);
    for (i, (x, y)) in pa.iter().zip(pb).enumerate() {
        if x != y {
            let (px, py) = ((i / 3) % w, (i / 3) / w);
            if (px as f64 - u).abs() < 40.0 && (py as f64 - v).abs() < 40.0 {
                near += 1;
            } else {
                far += 1;
            }
        }
    }
    // Only the blocks around the ball are coded; the rest is the raw frame.
    assert!(near > 100 && far == 0, "{near} near, {far} far");
    // Shading lifts the bright pixels' centroid above the ball's centre.
    let (_, va) = bright_centroid(&a);
    let (_, vb) = bright_centroid(&b);
    assert!(vb < va - 0.05, "{vb} vs {va}");
}

#[test]
fn an_exact_worlds_camera_has_none_of_the_effects_and_a_perturbed_one_has_them() {
    let loaded = crate::profile::parse(crate::profile::EMBEDDED_DEFAULT, "t").unwrap();
    let e = crate::sim::effects::Effects::nominal(1);
    assert_eq!(SensorEffects::from_effects(&e), SensorEffects::default());
    let w = crate::sim::world::World::perturbed(&loaded, 1).unwrap();
    let rows = w.report().effects;
    for key in [
        "camera.jpeg_quality",
        "camera.flicker_hz",
        "camera.frame_drop_rate",
        "camera.frame_duplicate_rate",
        "camera.stamp_tail_rate",
        "camera.ball_shading",
        "camera.blooming",
        "camera.blur_asymmetry",
    ] {
        let r = rows.iter().find(|r| r.key == key).unwrap();
        assert!(r.world > 0.0 && r.nominal == 0.0, "{r:?}");
    }
    let s = SensorEffects::from_effects(w.effects());
    assert!(s.flicker_hz == 100.0 || s.flicker_hz == 120.0, "{s:?}");
    assert!((60..=90).contains(&s.jpeg_quality), "{s:?}");
}
