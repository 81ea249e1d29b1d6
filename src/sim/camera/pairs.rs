//! Two cameras watching the same launches: the second looks along the other
//! horizontal axis, so it sees the launch's other sideways component. Both
//! views share the flight's height (the vertical launch speed and time);
//! each has its own sideways drift, pose, lens, latency and frame phase.

use super::{simulate_launches_with, SimCamera, SimCameraConfig, SimLaunch, VerticalLaunch};
use crate::model::ball::BallModel;
use crate::profile::Profile;
use crate::vision::calib::PlaneCamera;
use crate::vision::VisionError;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use std::sync::Arc;

/// `n` launches seen by two cameras. The first camera's launches are
/// [`simulate_launches_with`]'s for `first`/`camera1` and `seed`, unchanged;
/// the second camera (`second`, the rig seen through `[camera2]`, and
/// `camera2`) sees the same flights with their other sideways component,
/// drawn from the launcher's angle spread on a stream of its own, from a
/// frame clock whose phase is drawn too (the cameras are not synchronised).
pub fn simulate_launch_pairs(
    first: &Profile,
    camera1: PlaneCamera,
    second: &Profile,
    camera2: PlaneCamera,
    n: u32,
    seed: u64,
) -> Result<Vec<(SimLaunch, SimLaunch)>, VisionError> {
    let firsts = simulate_launches_with(first, camera1, n, seed)?;
    let sigma = second.launcher.angle_sigma_rad.max(0.0);
    let angle = Normal::new(0.0, sigma).map_err(|e| VisionError::Config {
        field: "launcher.angle_sigma_rad",
        message: e.to_string(),
    })?;
    let mut out = Vec::with_capacity(firsts.len());
    for (i, one) in firsts.into_iter().enumerate() {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(2_000_000 + i as u64);
        let l1 = &one.launch;
        let v_vert = l1.vertical_speed_mps();
        let a2: f64 = angle.sample(&mut rng).clamp(-0.3, 0.3);
        // The same vertical speed; the sideways part along camera 2's x axis.
        let launch = Arc::new(VerticalLaunch::new(
            BallModel::from_profile(second),
            v_vert / a2.cos(),
            a2,
            l1.t_launch_s,
            l1.floor_below_m,
        )?);
        let rate = second.camera.frame_rate_hz;
        let phase_s = rng.random_range(0.0..1.0) / rate;
        let end_s = launch.landing_time_s() + 0.25;
        let frames = ((end_s - phase_s) * rate).ceil().max(1.0) as u64;
        let mut cfg = SimCameraConfig::from_profile(second, frames);
        cfg.first_frame_s = phase_s;
        let cam_seed =
            (seed ^ 0xC2C2_C2C2_0000_0000) ^ (i as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15);
        let camera = SimCamera::new(cfg, camera2, launch.clone(), cam_seed)?;
        out.push((one, SimLaunch { launch, camera }));
    }
    Ok(out)
}
