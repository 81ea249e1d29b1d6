//! The simulated world: the rig as it really is, which its profile only
//! approximates. A real rig differs from its profile (friction drifts,
//! masses were estimated from CAD, the camera's latency is unknown), and that
//! difference is what calibration exists to find; so the simulated rig's
//! plant, launcher, ball, paddle contact and camera are built from a `World`,
//! never from the profile the host's estimators, controllers and planners use.
//!
//! Keeping the truth out of their reach is structural: the world's physical
//! values live in a private field that only this module and the simulated
//! rig (`sim::rig`) can read. Everything else sees the world only through
//! what a lab would see of a real rig — a simulated rig ([`super::sim::SimRig`])
//! or a simulated camera ([`World::sim_camera`], [`World::simulate_launches`]) —
//! plus a [`WorldReport`] and a [`Truth`], which are records for scoring
//! estimates and for run manifests, not inputs to any estimator.
//!
//! Three kinds: `exact` (the world is the profile, for regression tests),
//! `perturbed` (each value the profile's `[uncertainty]` section declares is
//! drawn uniformly for the run's seed; each key has its own random stream, so
//! adding an entry does not change the others' draws), or a world file in the
//! profile's format, validated like a profile.
//!
//! Besides its values, a world has effects the host's models leave out
//! altogether ([`super::effects`]: the launcher's fire delay, spin at
//! launch, each ball's own drag and its Reynolds dependence, a draught,
//! Stribeck friction, backlash, the amplifiers' bandwidth): drawn for a
//! perturbed world, nominal (none) in an exact one and in a world file.
//! Its ball is integrated ([`super::ball`]) for the rig's plant and for the
//! launches its cameras watch alike.

use crate::profile::{self, LoadedProfile, Profile, ProfileError};
use crate::sim::camera::{BallTruth, Scene, SimCamera, SimCameraConfig, SimLaunch};
use crate::sim::effects::{EffectRow, Effects};
use crate::sim::launches::WorldLaunch;
use crate::vision::calib::PlaneCamera;
use crate::vision::VisionError;
use serde::Serialize;
use std::sync::Arc;
use thiserror::Error;

/// Which world to build.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum WorldSpec {
    Exact,
    Perturbed,
    /// A world file in the profile's format.
    File(String),
}

impl std::str::FromStr for WorldSpec {
    type Err = std::convert::Infallible;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Ok(match s {
            "exact" => WorldSpec::Exact,
            "perturbed" => WorldSpec::Perturbed,
            other => WorldSpec::File(other.to_string()),
        })
    }
}

/// The kind of a built world.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum WorldKind {
    Exact,
    Perturbed,
    File,
}

impl WorldKind {
    pub fn name(self) -> &'static str {
        match self {
            WorldKind::Exact => "exact",
            WorldKind::Perturbed => "perturbed",
            WorldKind::File => "file",
        }
    }
}

/// One value where the world and the profile may differ.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct WorldParameter {
    /// Dotted key, as in `--set`.
    pub key: String,
    pub profile: f64,
    pub world: f64,
}

/// What a run records of its world: kind, seed and the values drawn.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct WorldReport {
    pub seed: u64,
    pub kind: WorldKind,
    /// The world file, for `kind = file`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub source: Option<String>,
    pub parameters: Vec<WorldParameter>,
    /// The effects the host's models leave out: each with its world value,
    /// its nominal (exact-world) value, its declared range and its reason.
    pub effects: Vec<EffectRow>,
}

/// One axis's true friction (the world's), for scoring an identification.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FrictionTruth {
    pub coulomb_nm: f64,
    pub viscous_nm_s_per_rad: f64,
    pub breakaway_voltage_v: f64,
}

/// Both directions of one axis.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct AxisFrictionTruth {
    pub positive: FrictionTruth,
    pub negative: FrictionTruth,
}

/// The world's values that the simulated rig's estimates are scored against.
///
/// Friction is given as a voltage sweep can measure it: a sweep knows the
/// volts it applied and converts them with the profile's amplifier gain, so
/// it recovers the world's friction × (profile gain / world gain); that is
/// also the friction the servo's commanded torque has to overcome.
/// `*_friction_joint` is the world's friction at the joint itself.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Truth {
    pub pan_friction: AxisFrictionTruth,
    pub tilt_friction: AxisFrictionTruth,
    pub pan_friction_joint: AxisFrictionTruth,
    pub tilt_friction_joint: AxisFrictionTruth,
    /// The world ball's drag coefficient.
    pub drag_coefficient: f64,
    /// The drag coefficient that, with the profile's ball mass, gives the
    /// world's drag per unit mass: what a track fit can recover.
    pub drag_coefficient_at_profile_mass: f64,
    pub camera_latency_s: f64,
    /// The second camera's latency, when the rig has one.
    pub camera2_latency_s: Option<f64>,
    pub launcher_speed_mean_mps: f64,
    /// The launcher's mean delay from firing to the ball's exit, s: launch
    /// events and footage measure the camera's latency plus this.
    pub launcher_fire_delay_s: f64,
}

#[derive(Debug, Error, Clone, PartialEq)]
pub enum WorldError {
    #[error(transparent)]
    Profile(#[from] ProfileError),
    #[error("uncertainty.{key}: {message}")]
    Draw { key: String, message: String },
    #[error("{message}")]
    Effect { message: String },
}

/// The simulated world. Its physical values are private to the simulated
/// rig (see the module's introduction).
#[derive(Debug, Clone)]
pub struct World {
    kind: WorldKind,
    seed: u64,
    source: Option<String>,
    /// The world's physics, in the profile's shape. Read only by this module
    /// and `sim::rig`.
    physics: Profile,
    parameters: Vec<WorldParameter>,
    /// What the host's models leave out. Read only by this module and `sim::rig`.
    effects: Effects,
}

use crate::sim::effects::unit_draw;

/// A numeric value of a profile (as JSON) by dotted key.
pub fn value_at(p: &serde_json::Value, key: &str) -> Option<f64> {
    let mut v = p;
    for part in key.split('.') {
        v = v.get(part)?;
    }
    v.as_f64()
}

/// Every numeric leaf of a profile as (dotted key, value).
fn numeric_leaves(v: &serde_json::Value, prefix: &str, out: &mut Vec<(String, f64)>) {
    match v {
        serde_json::Value::Object(m) => {
            for (k, x) in m {
                if prefix.is_empty() && k == "uncertainty" {
                    continue;
                }
                let key = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                numeric_leaves(x, &key, out);
            }
        }
        serde_json::Value::Number(n) => {
            if let Some(x) = n.as_f64() {
                out.push((prefix.to_string(), x));
            }
        }
        _ => {}
    }
}

fn fmt_value(x: f64) -> String {
    // Display gives the shortest text that reads back to the same f64.
    let s = format!("{x}");
    if s.contains('.') || s.contains('e') || s.contains("inf") || s.contains("NaN") {
        s
    } else {
        format!("{s}.0")
    }
}

impl World {
    /// The world is the profile.
    pub fn exact(profile: &Profile) -> World {
        World {
            kind: WorldKind::Exact,
            seed: profile.sim.seed,
            source: None,
            physics: profile.clone(),
            parameters: Vec::new(),
            effects: Effects::nominal(profile.sim.seed),
        }
    }

    /// Build the world `spec` names for a loaded profile and seed.
    pub fn build(loaded: &LoadedProfile, spec: &WorldSpec, seed: u64) -> Result<World, WorldError> {
        match spec {
            WorldSpec::Exact => Ok(World {
                seed,
                effects: Effects::nominal(seed),
                ..World::exact(&loaded.profile)
            }),
            WorldSpec::Perturbed => World::perturbed(loaded, seed),
            WorldSpec::File(path) => World::from_file(&loaded.profile, path, seed),
        }
    }

    /// Draw each uncertain value of the profile for `seed`.
    pub fn perturbed(loaded: &LoadedProfile, seed: u64) -> Result<World, WorldError> {
        let p = &loaded.profile;
        let nominal = serde_json::to_value(p).unwrap_or(serde_json::Value::Null);
        let mut overrides = Vec::new();
        let mut drawn: Vec<(String, f64)> = Vec::new();
        for (key, spec) in &p.uncertainty {
            let x0 = value_at(&nominal, key).ok_or_else(|| WorldError::Draw {
                key: key.clone(),
                message: "not a numeric key of the profile".into(),
            })?;
            // Centred on the rig's as-built value, which saved calibrations do not move.
            let x0 = spec.about.unwrap_or(x0);
            let u = unit_draw(seed, key);
            let x = if let Some(r) = spec.relative {
                x0 * (1.0 + r * u)
            } else if let Some(h) = spec.plus_minus {
                x0 + h * u
            } else {
                match (spec.min, spec.max) {
                    (Some(lo), Some(hi)) => lo + (hi - lo) * 0.5 * (u + 1.0),
                    _ => x0,
                }
            };
            drawn.push((key.clone(), x));
        }
        // Stiction stays above the moving friction (a drive breaks free above
        // its Coulomb level): raise a drawn break-away that fell below it.
        let lookup = |drawn: &[(String, f64)], key: &str| {
            drawn
                .iter()
                .find(|(k, _)| k == key)
                .map(|(_, x)| *x)
                .or_else(|| value_at(&nominal, key))
                .unwrap_or(0.0)
        };
        for axis in ["pan", "tilt"] {
            let gain = lookup(&drawn, &format!("{axis}.amplifier_gain_a_per_v"));
            let kt = lookup(&drawn, &format!("{axis}.motor_torque_constant_nm_per_a"));
            let n = lookup(&drawn, &format!("{axis}.gear_ratio"));
            let nm_per_v = gain * kt * n;
            let coulomb = lookup(&drawn, &format!("{axis}.friction.coulomb_positive_nm")).max(
                lookup(&drawn, &format!("{axis}.friction.coulomb_negative_nm")),
            );
            let bkey = format!("{axis}.friction.breakaway_voltage_v");
            let b = lookup(&drawn, &bkey);
            if nm_per_v > 0.0 && b * nm_per_v < 1.05 * coulomb {
                let raised = 1.05 * coulomb / nm_per_v;
                match drawn.iter_mut().find(|(k, _)| *k == bkey) {
                    Some(e) => e.1 = raised,
                    None => drawn.push((bkey, raised)),
                }
            }
        }
        for (key, x) in &drawn {
            overrides.push(format!("{key}={}", fmt_value(*x)));
        }
        // The servo's torque limit is the profile's (the plant never reads
        // the world's copy); keep the copy within what the world's weaker or
        // stronger amplifier can give, so the world validates as a rig.
        for axis in ["pan", "tilt"] {
            let nm_per_v = lookup(&drawn, &format!("{axis}.amplifier_gain_a_per_v"))
                * lookup(&drawn, &format!("{axis}.motor_torque_constant_nm_per_a"))
                * lookup(&drawn, &format!("{axis}.gear_ratio"));
            let max_nm = lookup(&drawn, &format!("{axis}.max_voltage_v")) * nm_per_v;
            let lkey = format!("{axis}.torque_limit_nm");
            if lookup(&drawn, &lkey) > max_nm {
                overrides.push(format!("{lkey}={}", fmt_value(max_nm)));
            }
        }
        let physics = profile::parse_with_overrides(&loaded.text, &loaded.source, &overrides)
            .map_err(|e| match e {
                ProfileError::Override { key, message } => WorldError::Draw {
                    key,
                    message: format!("the drawn value is not a valid rig: {message}"),
                },
                other => WorldError::Profile(other),
            })?
            .profile;
        let world_json = serde_json::to_value(&physics).unwrap_or(serde_json::Value::Null);
        let parameters = drawn
            .iter()
            .map(|(key, _)| WorldParameter {
                key: key.clone(),
                profile: value_at(&nominal, key).unwrap_or(f64::NAN),
                world: value_at(&world_json, key).unwrap_or(f64::NAN),
            })
            .collect();
        Ok(World {
            kind: WorldKind::Perturbed,
            seed,
            source: None,
            physics,
            parameters,
            effects: Effects::drawn(seed),
        })
    }

    /// A world file in the profile's format (errors name its file, line and key).
    pub fn from_file(profile: &Profile, path: &str, seed: u64) -> Result<World, WorldError> {
        let loaded = profile::load(path, &[])?;
        let physics = loaded.profile;
        let a = serde_json::to_value(profile).unwrap_or(serde_json::Value::Null);
        let b = serde_json::to_value(&physics).unwrap_or(serde_json::Value::Null);
        let mut leaves = Vec::new();
        numeric_leaves(&a, "", &mut leaves);
        let parameters = leaves
            .into_iter()
            .filter_map(|(key, x0)| {
                let x = value_at(&b, &key)?;
                (x != x0).then_some(WorldParameter {
                    key,
                    profile: x0,
                    world: x,
                })
            })
            .collect();
        Ok(World {
            kind: WorldKind::File,
            seed,
            source: Some(loaded.source),
            physics,
            parameters,
            effects: Effects::nominal(seed),
        })
    }

    pub fn kind(&self) -> WorldKind {
        self.kind
    }

    pub fn seed(&self) -> u64 {
        self.seed
    }

    /// The draw: kind, seed and every value that differs (or may differ) from the profile.
    pub fn report(&self) -> WorldReport {
        WorldReport {
            seed: self.seed,
            kind: self.kind,
            source: self.source.clone(),
            parameters: self.parameters.clone(),
            effects: self.effects.rows(),
        }
    }

    /// The same world with one of its effects set (`world --json` lists
    /// them): an ablation, or an effect a world file's rig has.
    pub fn with_effect(mut self, key: &str, value: f64) -> Result<World, WorldError> {
        self.effects
            .set(key, value)
            .map_err(|message| WorldError::Effect { message })?;
        Ok(self)
    }

    /// The world's effects, for the simulated rig and the world's launches only.
    pub(crate) fn effects(&self) -> &Effects {
        &self.effects
    }

    /// The world's values that estimates are scored against.
    pub fn truth(&self, profile: &Profile) -> Truth {
        let w = &self.physics;
        let axis = |a: &crate::profile::Axis, scale: f64| AxisFrictionTruth {
            positive: FrictionTruth {
                coulomb_nm: a.friction.coulomb_positive_nm * scale,
                viscous_nm_s_per_rad: a.friction.viscous_positive_nm_s_per_rad * scale,
                breakaway_voltage_v: a.friction.breakaway_voltage_v,
            },
            negative: FrictionTruth {
                coulomb_nm: a.friction.coulomb_negative_nm * scale,
                viscous_nm_s_per_rad: a.friction.viscous_negative_nm_s_per_rad * scale,
                breakaway_voltage_v: a.friction.breakaway_voltage_v,
            },
        };
        let pan_scale = profile.pan.torque_per_volt_nm_per_v() / w.pan.torque_per_volt_nm_per_v();
        let tilt_scale =
            profile.tilt.torque_per_volt_nm_per_v() / w.tilt.torque_per_volt_nm_per_v();
        // k = ρ·Cd·A/(2m): the same k with the profile's mass, diameter and air.
        let area = |b: &crate::profile::Ball| std::f64::consts::PI * (b.diameter_m / 2.0).powi(2);
        let k_world = w.ball.air_density_kg_m3 * w.ball.drag_coefficient * area(&w.ball)
            / (2.0 * w.ball.mass_kg);
        let pb = &profile.ball;
        let cd_at_profile = k_world * 2.0 * pb.mass_kg / (pb.air_density_kg_m3 * area(pb));
        Truth {
            pan_friction: axis(&w.pan, pan_scale),
            tilt_friction: axis(&w.tilt, tilt_scale),
            pan_friction_joint: axis(&w.pan, 1.0),
            tilt_friction_joint: axis(&w.tilt, 1.0),
            drag_coefficient: w.ball.drag_coefficient,
            drag_coefficient_at_profile_mass: cd_at_profile,
            camera_latency_s: w.camera.latency_s,
            camera2_latency_s: w.camera2.as_ref().map(|c| c.latency_s),
            launcher_speed_mean_mps: w.launcher.speed_mean_mps,
            launcher_fire_delay_s: self.effects.get("launcher.fire_delay_s"),
        }
    }

    /// The world as its second camera sees it (`[camera2]` as its camera,
    /// with that camera's own drawn pose, scale, lens and latency), or
    /// `None` when the rig has no second camera.
    pub fn second_view(&self) -> Option<World> {
        Some(World {
            physics: self.physics.second_view()?,
            ..self.clone()
        })
    }

    /// `n` launches seen by both cameras: each launch as
    /// [`World::simulate_launches`] makes it (so the first camera's footage
    /// is the same), and the second camera's view of the same flight.
    pub fn simulate_launch_pairs(
        &self,
        n: u32,
        seed: u64,
    ) -> Result<Vec<(SimLaunch, SimLaunch)>, VisionError> {
        let second = self.second_view().ok_or_else(|| VisionError::Config {
            field: "camera2",
            message: "the world has no second camera ([camera2])".into(),
        })?;
        crate::sim::launches::simulate_launch_pairs(
            &self.physics,
            &self.effects,
            self.plane_camera()?,
            &second.physics,
            second.plane_camera()?,
            n,
            seed,
        )
    }

    /// The world's physics, for the simulated rig only.
    pub(crate) fn physics(&self) -> &Profile {
        &self.physics
    }

    /// The world's camera geometry: its pose, focal length, roll and lens.
    fn plane_camera(&self) -> Result<PlaneCamera, VisionError> {
        let mut cam = PlaneCamera::from_profile(&self.physics.camera)?;
        cam.intrinsics.distortion[0] = self.physics.sim.lens_k1;
        let roll = self.physics.sim.camera_roll_rad;
        if roll != 0.0 {
            let (s, c) = roll.sin_cos();
            let m = cam.plane_to_camera;
            let mut r = [[0.0; 3]; 3];
            for j in 0..3 {
                r[0][j] = c * m[0][j] - s * m[1][j];
                r[1][j] = s * m[0][j] + c * m[1][j];
                r[2][j] = m[2][j];
            }
            cam.plane_to_camera = r;
        }
        Ok(cam)
    }

    /// The world's camera watching `truth` for `frames` frames, in a scene
    /// of its own drawn for `seed`.
    pub fn sim_camera(
        &self,
        truth: Arc<dyn BallTruth>,
        frames: u64,
        seed: u64,
    ) -> Result<SimCamera, VisionError> {
        self.sim_camera_in_scene(truth, frames, seed, &self.camera_scene(seed))
    }

    /// The world's camera's scene (its background, dirt and glints), drawn
    /// for `scene_seed`: the same for every launch it watches.
    pub fn camera_scene(&self, scene_seed: u64) -> Scene {
        Scene::render(&SimCameraConfig::from_profile(&self.physics, 1), scene_seed)
    }

    /// As [`World::sim_camera`], in a scene drawn before
    /// ([`World::camera_scene`]); `seed` keys the sensor noise and jitter.
    pub fn sim_camera_in_scene(
        &self,
        truth: Arc<dyn BallTruth>,
        frames: u64,
        seed: u64,
        scene: &Scene,
    ) -> Result<SimCamera, VisionError> {
        SimCamera::in_scene(
            SimCameraConfig::for_world(&self.physics, &self.effects, frames),
            self.plane_camera()?,
            truth,
            seed,
            scene,
        )
    }

    /// A launch the rig fired (`Launched`'s fields) at `t_launch_s`, as
    /// the world's camera sees it: flown by the world's ball (its shot
    /// `shot`'s effects: fire delay, spin, drag) and seen across the image,
    /// up, and beyond the launch plane (drawn in perspective).
    pub fn launch_seen_by_camera(
        &self,
        t_launch_s: f64,
        speed_mps: f64,
        tilt_from_vertical_rad: f64,
        azimuth_rad: f64,
    ) -> Result<WorldLaunch, VisionError> {
        let flight = crate::sim::launches::WorldFlight::fly(
            &self.physics,
            &self.effects,
            crate::sim::launches::LaunchDraw {
                t_fired_s: t_launch_s,
                speed_mps,
                tilt_from_vertical_rad,
                azimuth_rad,
                shot: 0,
                wind_clock_offset_s: 0.0,
            },
        )?;
        Ok(WorldLaunch::seen_by(Arc::new(flight), &self.physics))
    }

    /// The world's camera looking at a ball resting on the launch tube's
    /// mouth (centre at the launch point): what a launch-point calibration sees.
    pub fn resting_ball_camera(&self, frames: u64, seed: u64) -> Result<SimCamera, VisionError> {
        let at_launch_point: Arc<dyn BallTruth> =
            Arc::new(|_t: f64| -> Option<(f64, f64)> { Some((0.0, 0.0)) });
        self.sim_camera(at_launch_point, frames, seed)
    }

    /// `n` launches as the world's launcher, ball and camera make them.
    pub fn simulate_launches(&self, n: u32, seed: u64) -> Result<Vec<SimLaunch>, VisionError> {
        let camera = self.plane_camera()?;
        crate::sim::launches::simulate_launches_with(&self.physics, &self.effects, camera, n, seed)
    }
}

/// Shared ownership for a rig and its camera.
pub type SharedWorld = Arc<World>;

#[cfg(test)]
mod tests {
    use super::*;

    fn loaded() -> LoadedProfile {
        profile::parse(profile::EMBEDDED_DEFAULT, "<embedded>").unwrap()
    }

    #[test]
    fn perturbed_is_deterministic_per_seed_and_differs_between_seeds() {
        let l = loaded();
        let a = World::perturbed(&l, 1).unwrap().report();
        let b = World::perturbed(&l, 1).unwrap().report();
        let c = World::perturbed(&l, 2).unwrap().report();
        assert_eq!(a, b);
        assert_ne!(a.parameters, c.parameters);
        assert!(a.parameters.len() >= 30);
    }

    #[test]
    fn draws_stay_within_their_declared_uncertainty() {
        let l = loaded();
        for seed in 1..20 {
            let w = World::perturbed(&l, seed).unwrap();
            for prm in w.report().parameters {
                let spec = l.profile.uncertainty[&prm.key];
                if prm.key.ends_with("breakaway_voltage_v") {
                    continue; // may be raised above the Coulomb level
                }
                if let Some(r) = spec.relative {
                    assert!(
                        (prm.world - prm.profile).abs() <= r * prm.profile.abs() + 1e-12,
                        "{prm:?}"
                    );
                }
                if let (Some(lo), Some(hi)) = (spec.min, spec.max) {
                    assert!(prm.world >= lo && prm.world <= hi, "{prm:?}");
                }
            }
            let t = w.truth(&l.profile);
            assert!((0.020..=0.060).contains(&t.camera_latency_s));
            assert!((0.40..=0.50).contains(&t.drag_coefficient));
        }
    }

    #[test]
    fn exact_world_is_the_profile() {
        let l = loaded();
        let w = World::exact(&l.profile);
        assert_eq!(w.physics(), &l.profile);
        assert!(w.report().parameters.is_empty());
        assert!(w.effects().is_nominal());
        assert!(w.report().effects.iter().all(|e| e.world == e.nominal));
        let t = w.truth(&l.profile);
        assert!(
            (t.drag_coefficient_at_profile_mass - l.profile.ball.drag_coefficient).abs() < 1e-12
        );
    }

    #[test]
    fn stiction_stays_above_coulomb_in_every_draw() {
        let l = loaded();
        for seed in 1..50 {
            let w = World::perturbed(&l, seed).unwrap();
            for a in [&w.physics().pan, &w.physics().tilt] {
                let f = &a.friction;
                assert!(
                    a.stiction_nm() >= f.coulomb_positive_nm.max(f.coulomb_negative_nm),
                    "seed {seed}"
                );
            }
        }
    }
}
