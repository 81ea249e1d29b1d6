//! Launches the world's cameras watch without a rig (`vision --sim`, the
//! launch calibrations, `World::launch_seen_by_camera`): the world's
//! launcher fires, and the ball is flown by the world's own integrator
//! ([`super::ball`], the plant's) in three dimensions — its fire delay,
//! spin, own drag and the draught included — and each camera sees that one
//! flight along its own axes. No closed form of the model's draws it, so a
//! fit is judged against a ball that is not its own formula.

use super::ball::{BallPhysics, BallState, ShotEffects};
use super::camera::{BallTruth, SimCamera, SimCameraConfig};
use super::effects::Effects;
use crate::profile::{LineOfSight, Profile};
use crate::vision::calib::PlaneCamera;
use crate::vision::VisionError;
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use std::sync::Arc;

/// Integration step of a world flight, s (the plant's servo period).
const DT_S: f64 = 1e-3;
/// The longest flight flown, s.
const MAX_FLIGHT_S: f64 = 10.0;

/// One shot as the launcher fires it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LaunchDraw {
    /// When the launcher fired (the rig's Launched event), s.
    pub t_fired_s: f64,
    pub speed_mps: f64,
    pub tilt_from_vertical_rad: f64,
    /// Direction of the lean, from the pan frame's x axis.
    pub azimuth_rad: f64,
    /// Which shot (keys its effects' draws).
    pub shot: u64,
    /// Added to the clock the draught's gusts run on (launches made apart).
    pub wind_clock_offset_s: f64,
}

/// One flight of the world's ball, in the pan frame's axes relative to the
/// launch point, sampled every millisecond from the ball's exit.
#[derive(Debug, Clone)]
pub struct WorldFlight {
    pub draw: LaunchDraw,
    /// When the ball left the tube (the firing plus the launcher's delay), s.
    pub exit_s: f64,
    /// Its velocity then, pan frame, m/s.
    pub exit_velocity_mps: Vector3<f64>,
    /// When it reached the floor, s.
    pub landing_s: f64,
    positions_m: Vec<Vector3<f64>>,
}

impl WorldFlight {
    /// Fly `draw` in the world whose physics is `w`, with its effects `e`.
    pub fn fly(w: &Profile, e: &Effects, draw: LaunchDraw) -> Result<Self, VisionError> {
        let bad = |field: &'static str, message: String| VisionError::Config { field, message };
        if !(draw.speed_mps.is_finite() && draw.speed_mps > 0.0) {
            return Err(bad(
                "launch speed",
                format!("must be positive, got {}", draw.speed_mps),
            ));
        }
        if !(draw.tilt_from_vertical_rad.is_finite()
            && draw.tilt_from_vertical_rad.abs() < 0.5
            && draw.azimuth_rad.is_finite()
            && draw.t_fired_s.is_finite())
        {
            return Err(bad(
                "launch",
                "the launch must be within 0.5 rad of vertical, its time and azimuth finite".into(),
            ));
        }
        let floor = w.launcher.height_above_floor_m.max(0.0);
        let shot = ShotEffects::draw(e, draw.shot);
        let phys = BallPhysics::of_world(w, e);
        let (st, ct) = draw.tilt_from_vertical_rad.sin_cos();
        let v = Vector3::new(st * draw.azimuth_rad.cos(), st * draw.azimuth_rad.sin(), ct)
            * draw.speed_mps;
        let mut b = BallState {
            position_m: Vector3::zeros(),
            velocity_mps: v,
            spin_rad_s: shot.spin_rad_s,
            drag_scale: shot.drag_scale,
        };
        let exit_s = draw.t_fired_s + shot.fire_delay_s;
        let mut positions_m = vec![b.position_m];
        let mut t = 0.0;
        while b.position_m.z > -floor {
            if t > MAX_FLIGHT_S {
                return Err(bad(
                    "launch",
                    format!("the ball did not come down within {MAX_FLIGHT_S} s"),
                ));
            }
            phys.step(exit_s + draw.wind_clock_offset_s + t, DT_S, &mut b);
            t += DT_S;
            positions_m.push(b.position_m);
        }
        // The landing between the last two samples.
        let n = positions_m.len();
        let (za, zb) = (positions_m[n - 2].z, positions_m[n - 1].z);
        let f = if za > zb {
            (za + floor) / (za - zb)
        } else {
            1.0
        };
        let landing_s = exit_s + ((n - 2) as f64 + f.clamp(0.0, 1.0)) * DT_S;
        Ok(Self {
            draw,
            exit_s,
            exit_velocity_mps: v,
            landing_s,
            positions_m,
        })
    }

    /// The ball's position at `t_s` relative to the launch point (pan
    /// frame), none outside the flight.
    pub fn position_m(&self, t_s: f64) -> Option<Vector3<f64>> {
        if !(self.exit_s..=self.landing_s).contains(&t_s) {
            return None;
        }
        let x = (t_s - self.exit_s) / DT_S;
        let i = (x.floor() as usize).min(self.positions_m.len().saturating_sub(2));
        let a = self.positions_m.get(i)?;
        let b = self.positions_m.get(i + 1).unwrap_or(a);
        Some(a + (b - a) * (x - i as f64).clamp(0.0, 1.0))
    }

    /// When the ball fell down through `height_m` above the launch point
    /// (the first time, after its apex), s.
    pub fn falls_through_s(&self, height_m: f64) -> Option<f64> {
        let p = &self.positions_m;
        (1..p.len()).find_map(|i| {
            let (a, b) = (p[i - 1].z, p[i].z);
            (b < a && a > height_m && b <= height_m)
                .then(|| self.exit_s + ((i - 1) as f64 + (a - height_m) / (a - b)) * DT_S)
        })
    }
}

/// One world flight as one camera sees it: across its image, up, and
/// beyond its launch plane along its line of sight (as the strike's
/// camera sees the plant's flights, `sim::flight::FlightSeen`).
#[derive(Debug, Clone)]
pub struct WorldLaunch {
    pub flight: Arc<WorldFlight>,
    across: Vector3<f64>,
    beyond: Vector3<f64>,
    /// Launch speed, m/s.
    pub speed_mps: f64,
    /// The launch's angle from vertical across this camera's image.
    pub angle_rad: f64,
    /// When the ball truly left the launch point (what a track fit
    /// estimates), s.
    pub t_launch_s: f64,
    /// When the launcher fired (the rig's launch event), s.
    pub t_fired_s: f64,
}

/// The image's x axis and the line of sight away from the camera, pan
/// frame, for a camera of the world whose physics is `w`: looking along
/// the paddle's radius, x is the swing and away is in towards the pan
/// axis; looking along the swing, x is the radius and away is the swing.
pub fn camera_axes(w: &Profile) -> (Vector3<f64>, Vector3<f64>) {
    let a = w.strike.pan_strike_angle_rad;
    let radial = Vector3::new(a.cos(), a.sin(), 0.0);
    let swing = Vector3::new(-a.sin(), a.cos(), 0.0);
    match w.strike.camera_line_of_sight {
        LineOfSight::Radial => (swing, -radial),
        LineOfSight::Swing => (radial, swing),
    }
}

impl WorldLaunch {
    /// `flight` seen by the camera of the world whose physics is `w`.
    pub fn seen_by(flight: Arc<WorldFlight>, w: &Profile) -> Self {
        let (across, beyond) = camera_axes(w);
        let v = flight.exit_velocity_mps;
        Self {
            across,
            beyond,
            speed_mps: v.norm(),
            angle_rad: v.dot(&across).atan2(v.z),
            t_launch_s: flight.exit_s,
            t_fired_s: flight.draw.t_fired_s,
            flight,
        }
    }

    /// The vertical part of the launch speed: what the track fit estimates.
    pub fn vertical_speed_mps(&self) -> f64 {
        self.flight.exit_velocity_mps.z
    }

    /// Time when the ball reaches the floor, s.
    pub fn landing_time_s(&self) -> f64 {
        self.flight.landing_s
    }

    /// When the ball truly fell through `height_m` above the launch point, s.
    pub fn falls_through_s(&self, height_m: f64) -> Option<f64> {
        self.flight.falls_through_s(height_m)
    }
}

impl BallTruth for WorldLaunch {
    fn position_m(&self, t_s: f64) -> Option<(f64, f64)> {
        let d = self.flight.position_m(t_s)?;
        Some((d.dot(&self.across), d.z))
    }

    fn beyond_plane_m(&self, t_s: f64) -> f64 {
        self.flight
            .position_m(t_s)
            .map_or(0.0, |d| d.dot(&self.beyond))
    }
}

/// One simulated launch: its truth and the camera that watches it.
pub struct SimLaunch {
    pub launch: Arc<WorldLaunch>,
    pub camera: SimCamera,
}

/// The `i`-th of a run's launches as the launcher of the world `w` fires
/// them: when (0.10–0.30 s into its footage), how fast and which way.
fn draw_launch(w: &Profile, seed: u64, i: u32) -> Result<LaunchDraw, VisionError> {
    let l = &w.launcher;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(1_000_000 + u64::from(i));
    let t_fired_s = rng.random_range(0.10..0.30);
    let speed_mps = Normal::new(l.speed_mean_mps, l.speed_sigma_mps.max(0.0))
        .map_err(|e| VisionError::Config {
            field: "launcher.speed_sigma_mps",
            message: e.to_string(),
        })?
        .sample(&mut rng)
        .max(0.5);
    let tilt: f64 = Normal::new(0.0, l.angle_sigma_rad.max(0.0))
        .map_err(|e| VisionError::Config {
            field: "launcher.angle_sigma_rad",
            message: e.to_string(),
        })?
        .sample(&mut rng);
    Ok(LaunchDraw {
        t_fired_s,
        speed_mps,
        tilt_from_vertical_rad: tilt.abs().min(0.3),
        azimuth_rad: rng.random_range(0.0..std::f64::consts::TAU),
        shot: u64::from(i),
        // The launches as if made 7.3 s apart: each meets its own gusts.
        wind_clock_offset_s: 7.3 * f64::from(i),
    })
}

/// `n` launches as the profile's launcher and camera make them (an exact
/// world), deterministic for `seed`. Each runs from a little before the
/// launch until the ball has left the picture.
pub fn simulate_launches(
    profile: &Profile,
    n: u32,
    seed: u64,
) -> Result<Vec<SimLaunch>, VisionError> {
    simulate_launches_with(
        profile,
        &Effects::nominal(seed),
        PlaneCamera::from_profile(&profile.camera)?,
        n,
        seed,
    )
}

/// `n` launches of the world whose physics is `w` (with its effects `e`),
/// seen through `camera` (the world's camera, whose pose and lens differ
/// from the profile's).
pub fn simulate_launches_with(
    w: &Profile,
    e: &Effects,
    camera: PlaneCamera,
    n: u32,
    seed: u64,
) -> Result<Vec<SimLaunch>, VisionError> {
    let mut out = Vec::with_capacity(n as usize);
    for i in 0..n {
        let flight = Arc::new(WorldFlight::fly(w, e, draw_launch(w, seed, i)?)?);
        let launch = Arc::new(WorldLaunch::seen_by(flight, w));
        let end_s = launch.landing_time_s() + 0.25;
        let frames = (end_s * w.camera.frame_rate_hz).ceil().max(1.0) as u64;
        let cam_seed = seed ^ (u64::from(i) + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15);
        let camera = SimCamera::new(
            SimCameraConfig::for_world(w, e, frames),
            camera,
            launch.clone(),
            cam_seed,
        )?;
        out.push(SimLaunch { launch, camera });
    }
    Ok(out)
}

/// `n` launches seen by two cameras: the first camera's are
/// [`simulate_launches_with`]'s for `first`/`camera1` and `seed`; the
/// second camera (`second`, the world seen through `[camera2]`, and
/// `camera2`) sees the same flights along its own axes, from a frame clock
/// whose phase is drawn (the cameras are not synchronised).
pub fn simulate_launch_pairs(
    first: &Profile,
    e: &Effects,
    camera1: PlaneCamera,
    second: &Profile,
    camera2: PlaneCamera,
    n: u32,
    seed: u64,
) -> Result<Vec<(SimLaunch, SimLaunch)>, VisionError> {
    let firsts = simulate_launches_with(first, e, camera1, n, seed)?;
    let mut out = Vec::with_capacity(firsts.len());
    for (i, one) in firsts.into_iter().enumerate() {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(2_000_000 + i as u64);
        let launch = Arc::new(WorldLaunch::seen_by(one.launch.flight.clone(), second));
        let rate = second.camera.frame_rate_hz;
        let phase_s = rng.random_range(0.0..1.0) / rate;
        let end_s = launch.landing_time_s() + 0.25;
        let frames = ((end_s - phase_s) * rate).ceil().max(1.0) as u64;
        let mut cfg = SimCameraConfig::for_world(second, e, frames);
        cfg.first_frame_s = phase_s;
        let cam_seed =
            (seed ^ 0xC2C2_C2C2_0000_0000) ^ (i as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15);
        let camera = SimCamera::new(cfg, camera2, launch.clone(), cam_seed)?;
        out.push((one, SimLaunch { launch, camera }));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn profile() -> Profile {
        crate::profile::parse(crate::profile::EMBEDDED_DEFAULT, "t")
            .unwrap()
            .profile
    }

    /// The world's launches fly the plant's integrator: with no effects a
    /// vertical one crosses the zone when the model's closed form says (the
    /// same physics), and with the world's effects it does not.
    #[test]
    fn a_world_flight_is_the_integrated_ball() {
        let p = profile();
        let draw = LaunchDraw {
            t_fired_s: 0.2,
            speed_mps: 6.8,
            tilt_from_vertical_rad: 0.0,
            azimuth_rad: 0.0,
            shot: 0,
            wind_clock_offset_s: 0.0,
        };
        let f = WorldFlight::fly(&p, &Effects::nominal(1), draw).unwrap();
        let model = crate::model::ball::BallModel::from_profile(&p);
        let zone = p.strike.zone_height_m;
        let closed = 0.2 + model.predict(6.8, zone).unwrap().strike_time_s;
        let t = f.falls_through_s(zone).unwrap();
        assert!((t - closed).abs() < 1e-5, "{t} vs {closed}");
        assert!(f.position_m(0.199).is_none() && f.position_m(f.landing_s + 0.01).is_none());
        let mut e = Effects::drawn(1);
        e.set("launcher.fire_delay_s", 0.008).unwrap();
        let g = WorldFlight::fly(&p, &e, draw).unwrap();
        assert!(g.exit_s > 0.2 + 0.004, "{}", g.exit_s);
        let tg = g.falls_through_s(zone).unwrap();
        assert!((tg - closed).abs() > 1e-3, "{tg} vs {closed}");
        // Spin and the draught carry it sideways.
        let side = g
            .position_m(g.falls_through_s(zone).unwrap())
            .unwrap()
            .xy()
            .norm();
        assert!(side > 1e-3, "{side}");
    }

    /// Both cameras of a pair see one flight: the same heights at the same
    /// times, each along its own axis across the image.
    #[test]
    fn a_pair_sees_one_flight_along_two_axes() {
        let loaded = crate::profile::parse(crate::profile::EMBEDDED_DEFAULT, "t").unwrap();
        let world = crate::sim::world::World::perturbed(&loaded, 4).unwrap();
        let pairs = world.simulate_launch_pairs(2, 9).unwrap();
        for (a, b) in &pairs {
            assert!(Arc::ptr_eq(&a.launch.flight, &b.launch.flight));
            let t = a.launch.t_launch_s + 0.4;
            let (xa, ha) = a.launch.position_m(t).unwrap();
            let (xb, hb) = b.launch.position_m(t).unwrap();
            assert_eq!(ha, hb);
            // One camera's x axis is the other's line of sight.
            assert!((xa.abs() - b.launch.beyond_plane_m(t).abs()).abs() < 1e-12);
            assert!((xb.abs() - a.launch.beyond_plane_m(t).abs()).abs() < 1e-12);
            assert!(a.launch.t_fired_s < a.launch.t_launch_s);
        }
    }
}
