//! The vision worker: per-frame results with preview and fit on a channel,
//! a summary at the end, and stopping a source that would run for ever.

use ballstriker::model::ball::BallModel;
use ballstriker::profile::{self, Profile};
use ballstriker::sim::camera::{simulate_launches, SimCamera};
use ballstriker::vision::calib::Calibration;
use ballstriker::vision::camera::{CameraGrant, CameraRequest, Readback, StampSource};
use ballstriker::vision::detect::{Detector, DetectorConfig};
use ballstriker::vision::source::FrameSource;
use ballstriker::vision::worker::{VisionWorker, WorkerMessage, WorkerOptions};
use ballstriker::vision::{Frame, VisionError};
use std::time::Duration;

fn profile() -> Profile {
    profile::parse(profile::EMBEDDED_DEFAULT, "t")
        .unwrap()
        .profile
}

fn detector(p: &Profile, cal: &Calibration) -> Detector {
    Detector::new(
        DetectorConfig::for_rig(
            p,
            cal,
            640,
            480,
            DetectorConfig::default_roi_half_width_m(p),
        )
        .unwrap(),
    )
    .unwrap()
}

#[test]
fn results_carry_detection_preview_and_fit() {
    let p = profile();
    let cal = Calibration::from_profile(&p.camera).unwrap();
    let sim = simulate_launches(&p, 1, 2).unwrap().remove(0);
    let frames = sim.camera.view().config.frames;
    let w = VisionWorker::spawn_with(
        Box::new(sim.camera),
        detector(&p, &cal),
        cal,
        BallModel::from_profile(&p),
        WorkerOptions::default(),
    )
    .unwrap();
    let (results, summary) = w.run_to_end().unwrap();
    assert_eq!(results.len() as u64, frames);
    assert_eq!(summary.frames, frames);
    assert!(!summary.stopped);
    let with_ball: Vec<_> = results.iter().filter(|r| r.detection.is_some()).collect();
    assert_eq!(summary.detections, with_ball.len() as u64);
    // The preview: 80 cells across, with the ball's cell set.
    let r = with_ball[with_ball.len() / 2];
    assert_eq!((r.preview.width, r.preview.height), (80, 60));
    let d = r.detection.unwrap();
    let cell = r.preview.cell_px as f64;
    let (cx, cy) = ((d.x_px / cell) as usize, (d.y_px / cell) as usize);
    assert_eq!(r.preview.bits[cy * 80 + cx], 1);
    // No fit before five detections; a fit once there are enough, close to the truth.
    assert!(with_ball[2].fit.is_none());
    let last = results
        .last()
        .unwrap()
        .fit
        .as_ref()
        .expect("a fit by the end");
    let truth = sim.launch.vertical_speed_mps();
    assert!(((last.v0_mps - truth) / truth).abs() < 0.01);
    assert_eq!(summary.fits.len(), 1);
    assert!(summary.clock.unwrap().steady);
}

#[test]
fn stop_ends_an_endless_source() {
    let p = profile();
    let cal = Calibration::from_profile(&p.camera).unwrap();
    let sim = simulate_launches(&p, 1, 2).unwrap().remove(0);
    let endless = SimCamera::from_profile(&p, sim.launch.clone(), u64::MAX, 4).unwrap();
    let w = VisionWorker::spawn_with(
        Box::new(endless),
        detector(&p, &cal),
        cal,
        BallModel::from_profile(&p),
        WorkerOptions {
            channel_capacity: 4,
            ..WorkerOptions::default()
        },
    )
    .unwrap();
    for _ in 0..5 {
        match w.receiver().recv_timeout(Duration::from_secs(30)).unwrap() {
            WorkerMessage::Frame(_) => {}
            other => panic!("expected a frame, got {other:?}"),
        }
    }
    w.stop();
    // Frames already queued, then the summary saying it was stopped.
    let mut n = 0;
    loop {
        match w.receiver().recv_timeout(Duration::from_secs(30)).unwrap() {
            WorkerMessage::Frame(_) => n += 1,
            WorkerMessage::Finished(s) => {
                assert!(s.stopped);
                break;
            }
            WorkerMessage::Failed(e) => panic!("{e}"),
        }
        assert!(n < 10, "the worker kept going after stop");
    }
    w.join();
}

#[test]
fn adaptive_results_carry_the_window_colour_and_background() {
    use ballstriker::vision::detect::{AdaptiveConfig, BackgroundModel};
    let p = profile();
    let cal = Calibration::from_profile(&p.camera).unwrap();
    let sim = simulate_launches(&p, 1, 2).unwrap().remove(0);
    let cfg = DetectorConfig::adaptive_for_rig(
        &p,
        &cal,
        640,
        480,
        DetectorConfig::default_roi_half_width_m(&p),
        AdaptiveConfig::default(),
    )
    .unwrap();
    let band = cfg.roi.unwrap();
    let mut det = Detector::new(cfg).unwrap();
    det.set_background(BackgroundModel::learn(&sim.camera.empty_scene(9).unwrap()).unwrap())
        .unwrap();
    let w = VisionWorker::spawn_with(
        Box::new(sim.camera),
        det,
        cal,
        BallModel::from_profile(&p),
        WorkerOptions::default(),
    )
    .unwrap();
    let (results, _) = w.run_to_end().unwrap();
    let followed: Vec<_> = results.iter().filter(|r| r.stats.followed).collect();
    assert!(followed.len() > 20, "{} followed", followed.len());
    for r in &followed {
        let s = r.searched_px.unwrap();
        assert!(s.width * s.height * 10 < band.width * band.height, "{s:?}");
        let d = r.detection.unwrap();
        assert!(
            d.x_px >= f64::from(s.x) && d.x_px <= f64::from(s.x + s.width),
            "{d:?} outside {s:?}"
        );
    }
    let last = results.last().unwrap();
    assert!(last.colour.unwrap().settled);
    let bg = last.background.unwrap();
    assert_eq!((bg.width_px, bg.height_px, bg.frames), (640, 480, 9));
    // The profile's sensor noise, measured.
    assert!((f64::from(bg.noise_median) - p.camera.noise_sigma).abs() < 1.0);
}

/// The simulated camera dressed as a webcam: a grant, and each frame's
/// timestamp source known only once the frame has been taken (as a
/// `CameraSource` learns it from the capture thread).
struct StampedCamera {
    inner: SimCamera,
    taken: u64,
    grant: CameraGrant,
}

impl FrameSource for StampedCamera {
    fn next_frame(&mut self) -> Result<Option<Frame>, VisionError> {
        let f = self.inner.next_frame()?;
        if f.is_some() {
            self.taken += 1;
        }
        Ok(f)
    }
    fn nominal_period_s(&self) -> Option<f64> {
        self.inner.nominal_period_s()
    }
    fn describe(&self) -> String {
        "camera /dev/video0 (simulated)".into()
    }
    fn stamp_source(&self) -> Option<StampSource> {
        // The driver's stamps from the third frame on.
        match self.taken {
            0 => None,
            1 | 2 => Some(StampSource::ArrivalMinusLatency),
            _ => Some(StampSource::Driver),
        }
    }
    fn camera_grant(&self) -> Option<CameraGrant> {
        let mut g = self.grant.clone();
        g.timestamps = self.stamp_source();
        Some(g)
    }
}

#[test]
fn a_cameras_timestamp_source_reaches_each_result_and_the_summary() {
    let p = profile();
    let cal = Calibration::from_profile(&p.camera).unwrap();
    let sim = simulate_launches(&p, 1, 3).unwrap().remove(0);
    let req = CameraRequest::from_profile(&p.camera);
    let source = StampedCamera {
        inner: sim.camera,
        taken: 0,
        grant: CameraGrant::from_readback("/dev/video0", &req, &Readback::default()),
    };
    let w = VisionWorker::spawn_with(
        Box::new(source),
        detector(&p, &cal),
        cal,
        BallModel::from_profile(&p),
        WorkerOptions::default(),
    )
    .unwrap();
    let mut seen = Vec::new();
    let (results, summary) = w.run_to_end_with(&mut |r| seen.push(r.stamps)).unwrap();
    assert_eq!(seen.len(), results.len());
    assert_eq!(seen[0], Some(StampSource::ArrivalMinusLatency));
    assert_eq!(seen[1], Some(StampSource::ArrivalMinusLatency));
    assert!(seen[2..].iter().all(|s| *s == Some(StampSource::Driver)));
    assert_eq!(
        summary.camera.and_then(|g| g.timestamps),
        Some(StampSource::Driver)
    );
    // A recording has neither.
    let sim = simulate_launches(&p, 1, 3).unwrap().remove(0);
    let cal = Calibration::from_profile(&p.camera).unwrap();
    let w = VisionWorker::spawn(
        Box::new(sim.camera),
        detector(&p, &cal),
        cal,
        BallModel::from_profile(&p),
    )
    .unwrap();
    let (results, summary) = w.run_to_end().unwrap();
    assert!(results.iter().all(|r| r.stamps.is_none()));
    assert!(summary.camera.is_none());
}
