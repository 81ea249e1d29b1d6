//! The vision pipeline on the simulated camera, scored against its truth:
//! detection rate, false detections, centroid error, launch speed; and a
//! background of dirt and a lighting gradient with no ball.

use ballstriker::profile::{self, BallColor, Profile};
use ballstriker::sim::camera::{BallTruth, SimCamera};
use ballstriker::sim::eval::{run_sim, SceneChange, SimRunOptions};
use ballstriker::vision::calib::Calibration;
use ballstriker::vision::detect::{AdaptiveConfig, Detector, DetectorConfig};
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
        world: None,
        roi_half_width_m: DetectorConfig::default_roi_half_width_m(p),
        threshold_low: None,
        worker: WorkerOptions::for_camera(&p.camera),
        adaptive: None,
        background_frames: 0,
        scene: SceneChange::default(),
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
    let mut cfg_cam = ballstriker::sim::SimCameraConfig::from_profile(&p, 5);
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

/// A rendered condition the detector was never tuned on: the profile's
/// camera distance (the pipeline knows it, as a calibration would) and
/// scene settings only the renderer knows.
struct Condition {
    name: &'static str,
    distance_m: f64,
    scene: SceneChange,
}

fn conditions() -> Vec<Condition> {
    use ballstriker::profile::BallColor::{Green, Orange, White};
    vec![
        Condition {
            // Wide (the profile's 3.5 m), a little dimmer, more dirt, glints,
            // noisier sensor, twice the timestamp jitter.
            name: "white, wide, gain 0.8, 60 specks, 12 glints, noise 5, jitter 6 ms",
            distance_m: 3.5,
            scene: SceneChange {
                ball_color: Some(White),
                gain: Some(0.8),
                dirt_specks: Some(60),
                glints: Some(12),
                noise_sigma: Some(5.0),
                jitter_s: Some(0.006),
                ..SceneChange::default()
            },
        },
        Condition {
            name: "orange, close 1.8 m, gain 0.55, exposure 16 ms, 10 glints",
            distance_m: 1.8,
            scene: SceneChange {
                ball_color: Some(Orange),
                gain: Some(0.55),
                exposure_s: Some(0.016),
                glints: Some(10),
                dirt_specks: Some(40),
                ..SceneChange::default()
            },
        },
        Condition {
            // The case, dimmer: a green ball seen close, blurred.
            name: "green, close 2.0 m, gain 0.5, exposure 20 ms, noise 6, 8 glints",
            distance_m: 2.0,
            scene: SceneChange {
                ball_color: Some(Green),
                gain: Some(0.5),
                exposure_s: Some(0.020),
                noise_sigma: Some(6.0),
                glints: Some(8),
                ..SceneChange::default()
            },
        },
        Condition {
            name: "white, wide, gradient 70, 150 specks, 20 glints, jitter 8 ms",
            distance_m: 3.5,
            scene: SceneChange {
                gradient_level: Some(70.0),
                dirt_specks: Some(150),
                glints: Some(20),
                jitter_s: Some(0.008),
                ..SceneChange::default()
            },
        },
    ]
}

#[test]
fn adaptive_detector_holds_on_scenes_it_was_never_tuned_on() {
    for c in conditions() {
        let mut p = profile();
        p.camera.distance_m = c.distance_m;
        let mut o = opts(&p, 2, 21);
        o.adaptive = Some(AdaptiveConfig::default());
        o.background_frames = 15;
        o.scene = c.scene.clone();
        let s = run_sim(&p, &o).unwrap();
        eprintln!(
            "{}: detected {}/{} in view ({:.4}), {} false in {} empty, median centroid error {:.3} px, max |v0 error| {:?}, followed {} frames",
            c.name,
            s.detected_in_view,
            s.frames_in_view,
            s.detection_rate,
            s.false_detections,
            s.frames_without_ball,
            s.median_centroid_error_px,
            s.max_abs_v0_rel_error,
            s.followed_frames,
        );
        assert!(
            s.frames_in_view >= 30,
            "{}: {} in view",
            c.name,
            s.frames_in_view
        );
        assert!(s.frames_without_ball > 10, "{}", c.name);
        assert!(
            s.detection_rate >= 0.99,
            "{}: rate {}",
            c.name,
            s.detection_rate
        );
        assert_eq!(s.false_detections, 0, "{}", c.name);
        assert!(
            s.median_centroid_error_px < 0.5,
            "{}: centroid error {}",
            c.name,
            s.median_centroid_error_px
        );
        // The window did the work once the ball was found.
        assert!(s.followed_frames * 2 > s.detected_in_view, "{}", c.name);
    }
}

#[test]
fn the_fixed_threshold_loses_the_dim_green_ball_the_adaptive_one_finds() {
    let c = conditions().remove(2);
    let mut p = profile();
    p.camera.distance_m = c.distance_m;
    let mut o = opts(&p, 1, 4);
    o.scene = c.scene;
    let fixed = run_sim(&p, &o).unwrap();
    o.adaptive = Some(AdaptiveConfig::default());
    o.background_frames = 15;
    let adaptive = run_sim(&p, &o).unwrap();
    assert!(
        fixed.detection_rate < 0.5,
        "fixed threshold: rate {}",
        fixed.detection_rate
    );
    assert!(
        adaptive.detection_rate >= 0.99,
        "{}",
        adaptive.detection_rate
    );
}

#[test]
fn a_given_ball_colour_works_as_well_as_a_learnt_one() {
    let c = conditions().remove(1);
    let mut p = profile();
    p.camera.distance_m = c.distance_m;
    let mut o = opts(&p, 1, 8);
    o.scene = c.scene;
    o.adaptive = Some(AdaptiveConfig {
        colour: Some(ballstriker::profile::BallColor::Orange),
        ..AdaptiveConfig::default()
    });
    o.background_frames = 15;
    let s = run_sim(&p, &o).unwrap();
    assert!(s.detection_rate >= 0.99, "{}", s.detection_rate);
    assert_eq!(s.false_detections, 0);
    assert!(s.median_centroid_error_px < 0.5);
}

mod two_cameras {
    use super::*;
    use ballstriker::sim::eval_two::run_sim_two;
    use ballstriker::sim::world::World;

    fn perturbed(launches: u32, seed: u64) -> (Profile, SimRunOptions) {
        let loaded = profile::parse(profile::EMBEDDED_DEFAULT, "test").unwrap();
        let p = loaded.profile.clone();
        let mut o = opts(&p, launches, seed);
        o.world = Some(Arc::new(World::perturbed(&loaded, seed).unwrap()));
        o.adaptive = Some(AdaptiveConfig::default());
        o.background_frames = 15;
        (p, o)
    }

    #[test]
    fn two_views_on_the_default_world_meet_the_depth_and_speed_bounds() {
        let (p, o) = perturbed(3, 1);
        let s = run_sim_two(&p, &o).unwrap();
        assert_eq!(s.launches.len(), 3);
        for l in &s.launches {
            assert!(l.fit.is_some(), "{:?}", l.fit_error);
            // The second camera's clock runs at its own latency.
            let off = l.clock_offset_fit_s.unwrap();
            assert!((off - l.clock_offset_true_s).abs() < 0.005, "{l:?}");
        }
        let depth = s.depth_error_rms_m.unwrap();
        assert!(depth <= 0.005, "depth error RMS {depth} m");
        assert!(s.depth_error_rms_frames_m.unwrap() <= 0.005);
        // The world's launcher leans each launch in three dimensions, so
        // the second camera sees the flight move along its own line of
        // sight too (camera 1's x axis), which the two-view fit does not
        // correct: −1.7 % on the exact world, −1.9 % here (seed 1, 3
        // launches). The earlier pair model gave camera 2 an in-plane launch.
        let v0 = s.max_abs_v0_rel_error.unwrap();
        assert!(v0 <= 0.025, "|v0 error| {v0}");
        // The launches do drift along the first camera's line of sight,
        // by far more than the error.
        let spread = s
            .launches
            .iter()
            .filter_map(|l| l.depth_true_m)
            .fold(0.0, |a: f64, d| a.max(d.abs()));
        assert!(spread > 4.0 * depth, "{spread}");
    }

    #[test]
    fn the_first_camera_is_scored_as_with_one_camera_and_runs_repeat() {
        let (p, o) = perturbed(1, 4);
        let a = run_sim_two(&p, &o).unwrap();
        let b = run_sim_two(&p, &o).unwrap();
        // At the centre height its launch point gave.
        let mut p1 = p.clone();
        p1.camera.center_height_m = a.launch_points[0].center_height_m;
        assert_ne!(p1.camera.center_height_m, p.camera.center_height_m);
        let one = run_sim(&p1, &o).unwrap();
        let fit_of = |s: &ballstriker::sim::eval::SimScore| {
            s.launches[0].fit.as_ref().map(|f| (f.v0_mps, f.t_launch_s))
        };
        assert_eq!(fit_of(&one), fit_of(&a.first));
        let depths = |s: &ballstriker::sim::eval_two::TwoViewScore| {
            s.launches
                .iter()
                .map(|l| l.depth_error_m)
                .collect::<Vec<_>>()
        };
        assert_eq!(depths(&a), depths(&b));
        assert_eq!(
            a.launches[0].fit.as_ref().map(|f| f.v0_mps),
            b.launches[0].fit.as_ref().map(|f| f.v0_mps)
        );
    }

    #[test]
    fn a_profile_without_camera2_is_refused() {
        let (mut p, o) = perturbed(1, 1);
        p.camera2 = None;
        let e = run_sim_two(&p, &o).unwrap_err();
        assert!(e.to_string().contains("camera2"), "{e}");
    }
}
