//! The vision pipeline on the simulated camera, scored against its truth:
//! detection rate, false detections, centroid error, launch speed; and a
//! background of dirt and a lighting gradient with no ball.

use ballstriker::profile::{self, BallColor, Profile};
use ballstriker::vision::calib::Calibration;
use ballstriker::vision::detect::{Detector, DetectorConfig};
use ballstriker::vision::eval::{run_sim, SimRunOptions};
use ballstriker::vision::sim_camera::{BallTruth, SimCamera};
use ballstriker::vision::worker::WorkerOptions;
use std::sync::Arc;

fn profile() -> Profile {
    profile::parse(profile::EMBEDDED_DEFAULT, "test")
        .unwrap()
        .profile
}

fn opts(p: &Profile, launches: u32, seed: u64) -> SimRunOptions {
    SimRunOptions {
        launches,
        seed,
        roi_half_width_m: DetectorConfig::default_roi_half_width_m(p),
        threshold_low: None,
        worker: WorkerOptions::default(),
    }
}

#[test]
fn simulated_launches_meet_the_targets_at_default_noise() {
    let p = profile();
    let s = run_sim(&p, &opts(&p, 4, 11)).unwrap();
    assert!(
        s.frames_in_view > 100,
        "{} frames in view",
        s.frames_in_view
    );
    assert!(s.frames_without_ball > 20);
    assert!(
        s.detection_rate >= 0.99,
        "detection rate {}",
        s.detection_rate
    );
    assert_eq!(s.false_detections, 0);
    assert!(
        s.median_centroid_error_px < 0.5,
        "centroid error {}",
        s.median_centroid_error_px
    );
    for l in &s.launches {
        let e = l
            .v0_rel_error
            .unwrap_or_else(|| panic!("launch {} has no fit: {:?}", l.launch, l.fit_error));
        assert!(e.abs() < 0.02, "launch {}: v0 error {e}", l.launch);
        let f = l.fit.as_ref().unwrap();
        // The fit's own uncertainty is honest: the error is within 5 σ.
        assert!(
            (f.v0_mps - l.v0_true_mps).abs() < 5.0 * f.v0_sigma_mps + 1e-3,
            "v0 {} ± {} vs {}",
            f.v0_mps,
            f.v0_sigma_mps,
            l.v0_true_mps
        );
        // The launch time, latency included, within a few milliseconds.
        let dt = l.t_launch_error_s.unwrap();
        assert!(dt.abs() < 0.004, "t_launch error {dt}");
        assert!(f.steady_clock, "the steady clock should be used");
        let strike = f.strike.expect("the strike zone is below the apex");
        assert!(strike.time_s > f.apex_time_s && strike.speed_mps > 0.0);
    }
}

#[test]
fn green_ball_and_more_noise_still_work() {
    let mut p = profile();
    p.camera.ball_color = BallColor::Green;
    p.camera.noise_sigma = 8.0;
    let s = run_sim(&p, &opts(&p, 2, 5)).unwrap();
    assert!(
        s.detection_rate >= 0.99,
        "detection rate {}",
        s.detection_rate
    );
    assert_eq!(s.false_detections, 0);
    assert!(
        s.median_centroid_error_px < 0.5,
        "{}",
        s.median_centroid_error_px
    );
    assert!(s.max_abs_v0_rel_error.unwrap() < 0.02);
}

fn empty_scene_frames(p: &Profile, frames: u64, seed: u64) -> Vec<opencv::core::Mat> {
    let none: Arc<dyn BallTruth> = Arc::new(|_t: f64| None);
    let cam = SimCamera::from_profile(p, none, frames, seed).unwrap();
    (0..frames).map(|i| cam.render(i).unwrap().0).collect()
}

#[test]
fn dirt_and_lighting_gradient_without_a_ball_give_no_detections() {
    let mut p = profile();
    p.camera.dirt_specks = 80;
    let cal = Calibration::from_profile(&p.camera).unwrap();
    let mut frames = Vec::new();
    for seed in 0..4 {
        frames.extend(empty_scene_frames(&p, 5, seed));
    }
    // A stronger gradient too.
    let mut cfg_cam = ballstriker::vision::SimCameraConfig::from_profile(&p, 5);
    cfg_cam.gradient_level = 70.0;
    let none: Arc<dyn BallTruth> = Arc::new(|_t: f64| None);
    let cam = SimCamera::new(
        cfg_cam,
        ballstriker::vision::PlaneCamera::from_profile(&p.camera).unwrap(),
        none,
        9,
    )
    .unwrap();
    frames.extend((0..5).map(|i| cam.render(i).unwrap().0));

    let base = DetectorConfig::for_rig(
        &p,
        &cal,
        640,
        480,
        DetectorConfig::default_roi_half_width_m(&p),
    )
    .unwrap();
    // The report's threshold, in the band and over the whole frame.
    for roi in [base.roi, None] {
        let mut d = Detector::new(DetectorConfig {
            roi,
            ..base.clone()
        })
        .unwrap();
        for f in &frames {
            let o = d.detect(f, &cal).unwrap();
            assert!(o.detection.is_none(), "false detection {:?}", o.detection);
        }
    }
    // A threshold low enough to let the dirt through (but not the default
    // gradient's background): the size and shape filters must then reject
    // every speck.
    let mut d = Detector::new(DetectorConfig {
        roi: None,
        lower_bgr: [65, 65, 65],
        ..base.clone()
    })
    .unwrap();
    let mut particles = 0;
    let frames = &frames[..20];
    for f in frames {
        let o = d.detect(f, &cal).unwrap();
        assert!(o.detection.is_none(), "false detection {:?}", o.detection);
        assert_eq!(o.stats.rejected.total(), o.stats.particles);
        particles += o.stats.particles;
    }
    assert!(
        particles >= 50 * frames.len() as u32,
        "only {particles} specks passed the low threshold"
    );
}

#[test]
fn same_seed_same_result() {
    let p = profile();
    let a = run_sim(&p, &opts(&p, 1, 3)).unwrap();
    let b = run_sim(&p, &opts(&p, 1, 3)).unwrap();
    assert_eq!(a.detections.len(), b.detections.len());
    for (x, y) in a.detections.iter().zip(&b.detections) {
        assert_eq!(x.detection.x_px, y.detection.x_px);
        assert_eq!(x.t_s, y.t_s);
    }
    assert_eq!(
        a.launches[0].fit.as_ref().map(|f| f.v0_mps),
        b.launches[0].fit.as_ref().map(|f| f.v0_mps)
    );
}
