//! Scoring the two-camera pipeline on the simulated world: each camera's
//! launch point is read first (a ball resting on the tube's mouth, as
//! `calibrate launch-point` reads it), then each camera's footage of the
//! same launches goes through its own worker (the profile's detector and
//! calibration for that camera, at the centre height that reading gives),
//! the two tracks are combined
//! by [`fit_two_views`], and the result is scored against the world's
//! truth: the launch speed, and the ball's offset along the first camera's
//! line of sight (its depth, which only the second camera sees) where it
//! falls through the strike zone and at every frame.

use crate::model::ball::BallModel;
use crate::profile::Profile;
use crate::sim::camera::BallTruth;
use crate::sim::eval::{score_launches, LaunchScore, SimRunOptions, SimScore};
use crate::sim::launch_calib::{read_launch_point, LaunchPointReading};
use crate::sim::world::World;
use crate::vision::track::FitOptions;
use crate::vision::two_view::{fit_two_views, TwoViewFit, ViewTrack};
use crate::vision::VisionError;
use serde::Serialize;
use std::sync::Arc;

/// One launch seen by both cameras.
#[derive(Debug, Clone, Serialize)]
pub struct TwoViewLaunch {
    pub launch: u32,
    pub v0_true_mps: f64,
    /// The two views' joint fit; in JSON its `v0_mps`, `v0_sigma_mps` and
    /// each camera's sideways fit (null without a fit).
    #[serde(flatten, serialize_with = "two_view_fields")]
    pub fit: Option<TwoViewFit>,
    pub fit_error: Option<String>,
    pub v0_rel_error: Option<f64>,
    /// The ball's offset along the first camera's line of sight where it
    /// falls through the strike zone: the world's, and as estimated.
    pub depth_true_m: Option<f64>,
    pub depth_fit_m: Option<f64>,
    pub depth_error_m: Option<f64>,
    /// RMS over the second camera's detections of the estimated depth
    /// against the world's at each frame's mid-exposure, m.
    pub depth_error_rms_frames_m: Option<f64>,
    /// The second camera's latency less the first's: the world's, and the
    /// fits' launch times' difference.
    pub clock_offset_true_s: f64,
    pub clock_offset_fit_s: Option<f64>,
}

/// A launch's joint fit as its JSON gives it.
fn two_view_fields<S: serde::Serializer>(f: &Option<TwoViewFit>, s: S) -> Result<S::Ok, S::Error> {
    use serde::ser::SerializeMap;
    let mut m = s.serialize_map(Some(4))?;
    m.serialize_entry("v0_mps", &f.as_ref().map(|f| f.v0_mps))?;
    m.serialize_entry("v0_sigma_mps", &f.as_ref().map(|f| f.v0_sigma_mps))?;
    m.serialize_entry("first_lateral", &f.as_ref().map(|f| f.first_lateral))?;
    m.serialize_entry("second_lateral", &f.as_ref().map(|f| f.second_lateral))?;
    m.end()
}

/// Frames of the resting ball each camera's launch point is read from.
pub const LAUNCH_POINT_FRAMES: u64 = 30;

/// The two-camera run.
#[derive(Debug, Clone, Serialize)]
pub struct TwoViewScore {
    /// Each camera's launch point, read before the launches; the run's
    /// calibrations use the `center_height_m` they give.
    pub launch_points: [LaunchPointReading; 2],
    /// Each camera's own score, as `vision --sim` gives it for one camera.
    pub first: SimScore,
    pub second: SimScore,
    pub launches: Vec<TwoViewLaunch>,
    /// RMS over the launches of the depth error at the strike zone, m.
    pub depth_error_rms_m: Option<f64>,
    /// RMS over every second-camera detection of every launch, m.
    pub depth_error_rms_frames_m: Option<f64>,
    pub max_abs_v0_rel_error: Option<f64>,
    pub mean_abs_v0_rel_error: Option<f64>,
}

fn rms(v: &[f64]) -> Option<f64> {
    (!v.is_empty()).then(|| (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt())
}

fn view_track(s: &LaunchScore, exposure_s: f64) -> ViewTrack {
    ViewTrack {
        points: s.track.clone(),
        lateral_m: s.lateral_m.clone(),
        clock: s.clock,
        exposure_s,
    }
}

/// Run `opts.launches` launches seen by both cameras of `opts.world` (the
/// profile's exact world when `None`) and score the two-view fit.
pub fn run_sim_two(profile: &Profile, opts: &SimRunOptions) -> Result<TwoViewScore, VisionError> {
    let mut second_profile = profile.second_view().ok_or_else(|| VisionError::Config {
        field: "camera2",
        message: "two cameras need a [camera2] section in the profile".into(),
    })?;
    let world = match &opts.world {
        Some(w) => w.clone(),
        None => Arc::new(World::exact(profile)),
    };
    let second_world = world.second_view().ok_or_else(|| VisionError::Config {
        field: "camera2",
        message: "the simulated world has no second camera".into(),
    })?;
    // Each camera's launch point first (a ball resting on the tube's mouth):
    // the fit takes the ball to leave from height 0, and a camera aimed or
    // scaled ~1 % off reads the launch point up to ~2 cm away from it,
    // which the track's shape cannot tell from a different launch speed.
    let launch_points = [
        read_launch_point(profile, &world, LAUNCH_POINT_FRAMES, opts.seed)?,
        read_launch_point(
            &second_profile,
            &second_world,
            LAUNCH_POINT_FRAMES,
            opts.seed,
        )?,
    ];
    let mut first_profile = profile.clone();
    first_profile.camera.center_height_m = launch_points[0].center_height_m;
    second_profile.camera.center_height_m = launch_points[1].center_height_m;
    let profile = &first_profile;
    let truth = world.truth(profile);
    let latency2 = truth.camera2_latency_s.ok_or_else(|| VisionError::Config {
        field: "camera2",
        message: "the simulated world has no second camera".into(),
    })?;
    let pairs = world.simulate_launch_pairs(opts.launches, opts.seed)?;
    let (ones, twos): (Vec<_>, Vec<_>) = pairs.into_iter().unzip();
    let truths2: Vec<_> = twos.iter().map(|s| s.launch.clone()).collect();
    let views2: Vec<_> = twos.iter().map(|s| s.camera.view().clone()).collect();
    let first = score_launches(profile, opts, ones, truth.camera_latency_s)?;
    let mut opts2 = opts.clone();
    if let Some(dir) = &opts.worker.save_frames {
        opts2.worker.save_frames = Some(dir.join("camera2"));
    }
    let second = score_launches(&second_profile, &opts2, twos, latency2)?;
    let model = BallModel::from_profile(profile);
    let fit_opts = FitOptions {
        strike_height_m: Some(profile.strike.zone_height_m),
        ..opts.worker.fit
    };
    let zone = profile.strike.zone_height_m;
    let mut launches = Vec::new();
    for (i, (a, b)) in first.launches.iter().zip(&second.launches).enumerate() {
        let t2 = &truths2[i];
        // The world's ball falls through the zone at its own time.
        let t_zone_true = t2.falls_through_s(zone);
        let depth_true_m = t_zone_true.and_then(|t| t2.position_m(t)).map(|p| p.0);
        let mut l = TwoViewLaunch {
            launch: i as u32,
            v0_true_mps: a.v0_true_mps,
            fit: None,
            fit_error: None,
            v0_rel_error: None,
            depth_true_m,
            depth_fit_m: None,
            depth_error_m: None,
            depth_error_rms_frames_m: None,
            clock_offset_true_s: latency2 - truth.camera_latency_s,
            clock_offset_fit_s: None,
        };
        let (va, vb) = (
            view_track(a, profile.camera.exposure_s),
            view_track(b, second_profile.camera.exposure_s),
        );
        match fit_two_views(&model, &va, &vb, &fit_opts) {
            Ok(f) => {
                l.v0_rel_error = Some((f.v0_mps - a.v0_true_mps) / a.v0_true_mps);
                l.clock_offset_fit_s = Some(f.clock_offset_s);
                if let Ok(p) = model.predict(f.v0_mps, zone) {
                    let d = f.second_lateral.at(&model, f.v0_mps, p.strike_time_s).0;
                    l.depth_fit_m = Some(d);
                    l.depth_error_m = depth_true_m.map(|t| d - t);
                }
                let errs: Vec<f64> = vb
                    .points
                    .iter()
                    .filter_map(|pt| {
                        let t = pt.time_on(vb.clock.as_ref());
                        let truth = views2[i].truth_at(pt.index).position_m?;
                        let est = f.second_lateral.at(&model, f.v0_mps, t - f.t_launch_s[1]).0;
                        Some(est - truth.0)
                    })
                    .collect();
                l.depth_error_rms_frames_m = rms(&errs);
                l.fit = Some(f);
            }
            Err(e) => l.fit_error = Some(e.to_string()),
        }
        launches.push(l);
    }
    let depth: Vec<f64> = launches.iter().filter_map(|l| l.depth_error_m).collect();
    let frames: Vec<f64> = launches
        .iter()
        .filter_map(|l| l.depth_error_rms_frames_m)
        .collect();
    let rel: Vec<f64> = launches
        .iter()
        .filter_map(|l| l.v0_rel_error.map(f64::abs))
        .collect();
    Ok(TwoViewScore {
        launch_points,
        first,
        second,
        depth_error_rms_m: rms(&depth),
        depth_error_rms_frames_m: rms(&frames),
        max_abs_v0_rel_error: rel.iter().copied().reduce(f64::max),
        mean_abs_v0_rel_error: (!rel.is_empty())
            .then(|| rel.iter().sum::<f64>() / rel.len() as f64),
        launches,
    })
}
