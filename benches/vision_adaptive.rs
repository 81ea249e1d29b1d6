//! The adaptive detector (background, colour, noise threshold, a window that
//! follows the ball) against the plain threshold-and-components pipeline
//! (the report's fixed per-channel threshold, `connectedComponentsWithStats`,
//! shape tests), on the same frames: one simulated launch at the profile's
//! 640×480, every frame of it in turn (ball rising, falling, absent), on one
//! OpenCV thread. Each iteration is one frame; after the bench the median
//! of the detectors' own per-frame timings over the launch is printed too.
//! The two-camera case: the same launch seen by `[camera]` and `[camera2]`,
//! each with its own adaptive detector; each iteration is one frame pair
//! (one frame of each camera, detected one after the other).
use ballstriker::profile;
use ballstriker::sim::camera::simulate_launches;
use ballstriker::sim::eval::median;
use ballstriker::sim::world::World;
use ballstriker::vision::calib::Calibration;
use ballstriker::vision::detect::{AdaptiveConfig, BackgroundModel, Detector, DetectorConfig};
use criterion::{black_box, criterion_group, criterion_main, Criterion};
use opencv::core::Mat;
use std::time::{Duration, Instant};

fn run_frames(
    c: &mut Criterion,
    name: &str,
    det: &mut Detector,
    frames: &[Mat],
    cal: &Calibration,
) {
    let mut k = 0usize;
    c.bench_function(name, |b| {
        b.iter_custom(|iters| {
            let mut total = Duration::ZERO;
            for _ in 0..iters {
                let t0 = Instant::now();
                black_box(
                    det.detect_frame(black_box(&frames[k]), k as u64, cal)
                        .unwrap(),
                );
                total += t0.elapsed();
                k = (k + 1) % frames.len();
            }
            total
        })
    });
    // One more pass over the launch, from its first frame: the median of
    // the per-frame processing times the detector itself reports.
    let ms: Vec<f64> = frames
        .iter()
        .enumerate()
        .map(|(i, f)| {
            det.detect_frame(f, i as u64, cal)
                .unwrap()
                .stats
                .processing_ms
        })
        .collect();
    eprintln!(
        "{name}: median {:.4} ms/frame over {} frames",
        median(&ms),
        ms.len()
    );
}

fn benches(c: &mut Criterion) {
    opencv::core::set_num_threads(1).unwrap();
    let p = profile::parse(profile::EMBEDDED_DEFAULT, "bench")
        .unwrap()
        .profile;
    let sim = simulate_launches(&p, 1, 11).unwrap().remove(0);
    let n = sim.camera.view().config.frames;
    let frames: Vec<Mat> = (0..n).map(|i| sim.camera.render(i).unwrap().0).collect();
    let bg = BackgroundModel::learn(&sim.camera.empty_scene(15).unwrap()).unwrap();
    let cal = Calibration::from_profile(&p.camera).unwrap();
    let hw = DetectorConfig::default_roi_half_width_m(&p);
    let fixed = DetectorConfig::for_rig(&p, &cal, 640, 480, hw).unwrap();
    let adaptive =
        DetectorConfig::adaptive_for_rig(&p, &cal, 640, 480, hw, AdaptiveConfig::default())
            .unwrap();

    let mut a = Detector::new(adaptive).unwrap();
    a.set_background(bg).unwrap();
    a.warm_up(640, 480, &cal).unwrap();
    run_frames(c, "adaptive_follow_640x480_launch", &mut a, &frames, &cal);

    let mut f = Detector::new(DetectorConfig {
        roi: None,
        ..fixed.clone()
    })
    .unwrap();
    f.warm_up(640, 480, &cal).unwrap();
    run_frames(
        c,
        "fixed_threshold_components_640x480_full_frame_launch",
        &mut f,
        &frames,
        &cal,
    );

    two_cameras(c, &p, hw);

    let mut fb = Detector::new(fixed).unwrap();
    fb.warm_up(640, 480, &cal).unwrap();
    run_frames(
        c,
        "fixed_threshold_components_640x480_band_launch",
        &mut fb,
        &frames,
        &cal,
    );
}

fn two_cameras(c: &mut Criterion, p: &profile::Profile, hw: f64) {
    let p2 = p.second_view().expect("the default profile has [camera2]");
    let (one, two) = World::exact(p)
        .simulate_launch_pairs(1, 11)
        .unwrap()
        .remove(0);
    let n = one
        .camera
        .view()
        .config
        .frames
        .min(two.camera.view().config.frames);
    let frames: Vec<(Mat, Mat)> = (0..n)
        .map(|i| {
            (
                one.camera.render(i).unwrap().0,
                two.camera.render(i).unwrap().0,
            )
        })
        .collect();
    let mut dets = Vec::new();
    for (prof, sim) in [(p, &one), (&p2, &two)] {
        let cal = Calibration::from_profile(&prof.camera).unwrap();
        let cfg =
            DetectorConfig::adaptive_for_rig(prof, &cal, 640, 480, hw, AdaptiveConfig::default())
                .unwrap();
        let mut d = Detector::new(cfg).unwrap();
        d.set_background(BackgroundModel::learn(&sim.camera.empty_scene(15).unwrap()).unwrap())
            .unwrap();
        d.warm_up(640, 480, &cal).unwrap();
        dets.push((d, cal));
    }
    let mut k = 0usize;
    c.bench_function("adaptive_follow_two_cameras_640x480_frame_pair", |b| {
        b.iter_custom(|iters| {
            let mut total = Duration::ZERO;
            for _ in 0..iters {
                let t0 = Instant::now();
                let (f1, f2) = &frames[k];
                let (d1, c1) = &mut dets[0];
                black_box(d1.detect_frame(black_box(f1), k as u64, c1).unwrap());
                let (d2, c2) = &mut dets[1];
                black_box(d2.detect_frame(black_box(f2), k as u64, c2).unwrap());
                total += t0.elapsed();
                k = (k + 1) % frames.len();
            }
            total
        })
    });
    let ms: Vec<f64> = frames
        .iter()
        .enumerate()
        .map(|(i, (f1, f2))| {
            let (d1, c1) = &mut dets[0];
            let a = d1
                .detect_frame(f1, i as u64, c1)
                .unwrap()
                .stats
                .processing_ms;
            let (d2, c2) = &mut dets[1];
            a + d2
                .detect_frame(f2, i as u64, c2)
                .unwrap()
                .stats
                .processing_ms
        })
        .collect();
    eprintln!(
        "adaptive_follow_two_cameras_640x480_frame_pair: median {:.4} ms/pair over {} pairs",
        median(&ms),
        ms.len()
    );
}

criterion_group!(vision_adaptive_benches, benches);
criterion_main!(vision_adaptive_benches);
