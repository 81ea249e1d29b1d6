//! Benches for the vision pipeline: the detector on one 640×480 colour frame
//! (threshold → components → pick) in the flight-path band and over the whole
//! frame, on one OpenCV thread; the track fit; and the simulated camera's
//! render of a whole frame and of the detector's band.
use ballstriker::model::ball::BallModel;
use ballstriker::profile;
use ballstriker::sim::camera::{BallTruth, SimCamera};
use ballstriker::vision::calib::Calibration;
use ballstriker::vision::detect::{Detector, DetectorConfig, RectPx};
use ballstriker::vision::track::{fit_track, FitOptions, TrackPoint};
use criterion::{black_box, criterion_group, criterion_main, Criterion};
use opencv::core::Mat;
use std::sync::Arc;

fn benches(c: &mut Criterion) {
    // One core: no OpenCV worker threads.
    opencv::core::set_num_threads(1).unwrap();
    let p = profile::parse(profile::EMBEDDED_DEFAULT, "bench")
        .unwrap()
        .profile;
    let m = BallModel::from_profile(&p);
    // The ball rising fast at 0.4 m: a blurred vertical streak.
    let truth: Arc<dyn BallTruth> = Arc::new(move |t: f64| Some((0.0, 0.4 + 6.0 * t)));
    let cam = SimCamera::from_profile(&p, truth, 1, 1).unwrap();
    let (frame, _) = cam.render(0).unwrap();
    let cal = Calibration::from_profile(&p.camera).unwrap();
    let cfg = DetectorConfig::for_rig(
        &p,
        &cal,
        640,
        480,
        DetectorConfig::default_roi_half_width_m(&p),
    )
    .unwrap();
    let band_roi = cfg.roi.unwrap();

    let mut band = Detector::new(cfg.clone()).unwrap();
    assert!(band.detect(&frame, &cal).unwrap().detection.is_some());
    c.bench_function("detect_640x480_band", |b| {
        b.iter(|| band.detect(black_box(&frame), &cal).unwrap())
    });
    let mut full = Detector::new(DetectorConfig { roi: None, ..cfg }).unwrap();
    assert!(full.detect(&frame, &cal).unwrap().detection.is_some());
    c.bench_function("detect_640x480_full_frame", |b| {
        b.iter(|| full.detect(black_box(&frame), &cal).unwrap())
    });

    // A 40-point track, fitted with outlier rejection.
    let pts: Vec<TrackPoint> = (0..40)
        .map(|i| {
            let t = 0.25 + f64::from(i) / 30.0;
            TrackPoint {
                index: i as u64,
                t_s: t,
                height_m: m.vertical_state(6.8, t - 0.2).0
                    + 0.001 * ((i * 37 % 11) as f64 - 5.0) / 5.0,
                row_delay_s: 0.0,
            }
        })
        .collect();
    c.bench_function("fit_track_40_points", |b| {
        b.iter(|| fit_track(&m, black_box(&pts), None, &FitOptions::default()).unwrap())
    });

    // The simulated camera: a whole frame, and the strike's render of the
    // detector's band (plus its margin) into a kept frame buffer.
    let mut i = 0u64;
    c.bench_function("sim_render_640x480_full_frame", |b| {
        b.iter(|| {
            i += 1;
            cam.render(black_box(i)).unwrap()
        })
    });
    let region = RectPx {
        x: band_roi.x - 4,
        y: band_roi.y - 4,
        width: band_roi.width + 8,
        height: band_roi.height + 8,
    };
    let mut kept = Mat::default();
    c.bench_function("sim_render_640x480_detector_band_into", |b| {
        b.iter(|| {
            i += 1;
            cam.render_region_into(black_box(i), region, &mut kept)
                .unwrap()
        })
    });
}

criterion_group!(vision_benches, benches);
criterion_main!(vision_benches);
