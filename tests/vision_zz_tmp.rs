use ballstriker::profile;
use ballstriker::vision::eval::{run_sim, SimRunOptions};
use ballstriker::vision::worker::WorkerOptions;
#[test]
fn tmp_bias() {
    let mut p = profile::parse(profile::EMBEDDED_DEFAULT, "t").unwrap().profile;
    if std::env::var("GREEN").is_ok() { p.camera.ball_color = profile::BallColor::Green; }
    if let Ok(n) = std::env::var("NOISE") { p.camera.noise_sigma = n.parse().unwrap(); }
    let seed = std::env::var("SEED").map(|s| s.parse().unwrap()).unwrap_or(11);
    let s = run_sim(&p, &SimRunOptions { launches: 8, seed, roi_half_width_m: 0.2, threshold_low: None, worker: WorkerOptions::default() }).unwrap();
    for l in &s.launches {
        let f = l.fit.as_ref().unwrap();
        eprintln!("L{} rate {:.3} err {:+.5} sig {:.5} ratio {:+.1} dt {:+.5} sigt {:.5} out {:?} used {}", l.launch, l.detection_rate, f.v0_mps - l.v0_true_mps, f.v0_sigma_mps, (f.v0_mps - l.v0_true_mps)/f.v0_sigma_mps, l.t_launch_error_s.unwrap(), f.t_launch_sigma_s, f.outliers, f.points_used);
    }
    eprintln!("rate {} cent {}", s.detection_rate, s.median_centroid_error_px);
}
#[test]
fn tmp_resid() {
    use ballstriker::vision::*;
    let p = profile::parse(profile::EMBEDDED_DEFAULT, "t").unwrap().profile;
    let cal = Calibration::from_profile(&p.camera).unwrap();
    let cfg = DetectorConfig::for_rig(&p, &cal, 640, 480, 0.2).unwrap();
    let mut d = Detector::new(cfg).unwrap();
    let sims = sim_camera::simulate_launches(&p, 8, 11).unwrap();
    let s = &sims[2];
    let v = s.camera.view();
    let m = s.launch.model;
    for i in 0..v.config.frames {
        let t = v.truth_at(i);
        let (f, _) = s.camera.render(i).unwrap();
        if let Some(det) = d.detect(&f, &cal).unwrap().detection {
            let tau = t.t_mid_s - s.launch.t_launch_s;
            let h = m.vertical_state(s.launch.vertical_speed_mps(), tau).0;
            eprintln!("R{i} tau {tau:+.4} h {h:.4} meas {:.4} res {:+.5} inview {}", det.y_m, det.y_m - h, t.fully_in_view);
        }
    }
}
