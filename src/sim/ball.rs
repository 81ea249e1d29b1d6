//! The world's ball, integrated: one function for the simulated rig's plant
//! and for the launches the world's cameras watch without a rig (`vision
//! --sim`, the calibrations), so every camera draws a ball flown by the
//! same numerical integration, never a closed form of the model's.
//!
//! Gravity; drag on the velocity relative to the air, with the world's
//! coefficient, each ball's own spread and a Reynolds-number dependence;
//! the air's draught and gusts; Magnus lift from the ball's spin (C_L rising
//! with the spin rate and levelling off), the spin decaying slowly.

use super::effects::{Effects, Wind};
use crate::profile::Profile;
use nalgebra::Vector3;

/// The world ball's physics (all the world's, never the profile's).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BallPhysics {
    pub gravity_mps2: f64,
    /// k = ρ·Cd·A/(2m) of the world's ball, 1/m.
    pub k_per_m: f64,
    /// Magnus: a = magnus_per_m·C_L·|v|²·(ω̂ × v̂), magnus_per_m = ρA/(2m).
    pub magnus_per_m: f64,
    pub lift_coefficient: f64,
    pub diameter_m: f64,
    pub spin_decay_per_s: f64,
    /// Cd × (1 + slope·ln(|v_rel| / reference speed)), within ±25 %.
    pub reynolds_slope: f64,
    pub reynolds_reference_mps: f64,
    pub wind: Wind,
}

/// A ball's state in flight: position, velocity and spin, in one frame
/// with z up (the pan frame, or any frame with the same vertical).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BallState {
    pub position_m: Vector3<f64>,
    pub velocity_mps: Vector3<f64>,
    pub spin_rad_s: Vector3<f64>,
    /// This ball's drag relative to the world's (its own spread), 1 = the world's.
    pub drag_scale: f64,
}

impl BallPhysics {
    /// The ball of the world whose physics is `w`, with its effects `e`.
    pub fn of_world(w: &Profile, e: &Effects) -> Self {
        let radius_m = w.ball.diameter_m / 2.0;
        let area_m2 = std::f64::consts::PI * radius_m * radius_m;
        let model = crate::model::ball::BallModel::from_profile(w);
        Self {
            gravity_mps2: model.gravity_mps2,
            k_per_m: model.k_per_m,
            magnus_per_m: w.ball.air_density_kg_m3 * area_m2 / (2.0 * w.ball.mass_kg),
            lift_coefficient: w.sim.magnus_lift_coefficient,
            diameter_m: w.ball.diameter_m,
            spin_decay_per_s: w.sim.spin_decay_per_s,
            reynolds_slope: e.get("ball.drag_reynolds_slope"),
            reynolds_reference_mps: 5.0,
            wind: e.wind(),
        }
    }

    /// The acceleration at rig time `t_s` of a ball moving at `v` with `spin`.
    pub fn accel(
        &self,
        t_s: f64,
        drag_scale: f64,
        v: &Vector3<f64>,
        spin: &Vector3<f64>,
    ) -> Vector3<f64> {
        let rel = if self.wind.is_still() {
            *v
        } else {
            let [wx, wy] = self.wind.at(t_s);
            v - Vector3::new(wx, wy, 0.0)
        };
        let speed = rel.norm();
        let mut k = self.k_per_m * drag_scale;
        if self.reynolds_slope != 0.0 && speed > 1e-9 {
            let f = 1.0 + self.reynolds_slope * (speed / self.reynolds_reference_mps).ln();
            k *= f.clamp(0.75, 1.25);
        }
        let mut a = Vector3::new(0.0, 0.0, -self.gravity_mps2) - rel * (k * speed);
        let w = spin.norm();
        if w > 0.0 && speed > 1e-9 {
            // C_L rises with the spin rate S = rω/|v| and levels off (the
            // published range); the lift is along ω × v.
            let s = 0.5 * self.diameter_m * w / speed;
            let cl = self.lift_coefficient * (s / 0.1).min(1.0);
            if let Some(dir) = spin.cross(&rel).try_normalize(1e-12) {
                a += dir * (self.magnus_per_m * cl * speed * speed);
            }
        }
        a
    }

    /// One RK4 step of `dt` from rig time `t_s` (the spin held over the
    /// step, then decayed).
    pub fn step(&self, t_s: f64, dt: f64, b: &mut BallState) {
        let (p0, v0) = (b.position_m, b.velocity_mps);
        let w = b.spin_rad_s;
        let c = b.drag_scale;
        let h = t_s + dt / 2.0;
        let k1v = self.accel(t_s, c, &v0, &w);
        let k2v = self.accel(h, c, &(v0 + k1v * (dt / 2.0)), &w);
        let k3v = self.accel(h, c, &(v0 + k2v * (dt / 2.0)), &w);
        let k4v = self.accel(t_s + dt, c, &(v0 + k3v * dt), &w);
        b.spin_rad_s *= (-self.spin_decay_per_s * dt).exp();
        let k2p = v0 + k1v * (dt / 2.0);
        let k3p = v0 + k2v * (dt / 2.0);
        let k4p = v0 + k3v * dt;
        b.position_m = p0 + (v0 + k2p * 2.0 + k3p * 2.0 + k4p) * (dt / 6.0);
        b.velocity_mps = v0 + (k1v + k2v * 2.0 + k3v * 2.0 + k4v) * (dt / 6.0);
    }
}

/// What each shot draws of the world's effects: the delay from firing to
/// the ball's exit, its spin at launch and its own drag.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShotEffects {
    pub fire_delay_s: f64,
    pub spin_rad_s: Vector3<f64>,
    pub drag_scale: f64,
}

impl ShotEffects {
    /// None of them (an exact world).
    pub const NONE: ShotEffects = ShotEffects {
        fire_delay_s: 0.0,
        spin_rad_s: Vector3::new(0.0, 0.0, 0.0),
        drag_scale: 1.0,
    };

    /// Shot `shot`'s draws, each on a stream of its own (the launcher's
    /// speed and angle draws are untouched).
    pub fn draw(e: &Effects, shot: u64) -> Self {
        use rand::Rng;
        use rand_distr::{Distribution, StandardNormal};
        if e.is_nominal() {
            return Self::NONE;
        }
        let z = |key: &str| -> f64 { StandardNormal.sample(&mut e.shot_rng(key, shot)) };
        let delay = e.get("launcher.fire_delay_s");
        let fire_delay_s = if delay > 0.0 {
            (delay + e.get("launcher.fire_delay_sigma_s") * z("launcher.fire_delay_s")).max(0.0)
        } else {
            0.0
        };
        let spin = e.get("ball.launch_spin_rad_s");
        let spin_rad_s = if spin > 0.0 {
            let mut r = e.shot_rng("ball.launch_spin_rad_s", shot);
            let rate = r.random_range(0.0..2.0 * spin);
            let axis = r.random_range(0.0..std::f64::consts::TAU);
            Vector3::new(axis.cos(), axis.sin(), 0.0) * rate
        } else {
            Vector3::zeros()
        };
        let spread = e.get("ball.drag_coefficient_spread");
        let drag_scale = if spread > 0.0 {
            (1.0 + spread * z("ball.drag_coefficient_spread")).clamp(0.8, 1.2)
        } else {
            1.0
        };
        Self {
            fire_delay_s,
            spin_rad_s,
            drag_scale,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn world() -> Profile {
        crate::profile::parse(crate::profile::EMBEDDED_DEFAULT, "t")
            .unwrap()
            .profile
    }

    /// Flown straight up with no effects, the integrated ball matches the
    /// model's closed forms (E9–E13): the same physics, another method.
    #[test]
    fn with_no_effects_the_integration_agrees_with_the_closed_forms() {
        let p = world();
        let phys = BallPhysics::of_world(&p, &Effects::nominal(1));
        let model = crate::model::ball::BallModel::from_profile(&p);
        let mut b = BallState {
            position_m: Vector3::zeros(),
            velocity_mps: Vector3::new(0.0, 0.0, 7.0),
            spin_rad_s: Vector3::zeros(),
            drag_scale: 1.0,
        };
        let dt = 1e-3;
        for i in 0..1000 {
            phys.step(i as f64 * dt, dt, &mut b);
        }
        let (h, v) = model.vertical_state(7.0, 1.0);
        assert!(
            (b.position_m.z - h).abs() < 1e-6,
            "{} vs {h}",
            b.position_m.z
        );
        assert!((b.velocity_mps.z - v).abs() < 1e-6);
    }

    /// Spin, wind, the Reynolds dependence and a ball's own drag each move
    /// the flight away from the model's.
    #[test]
    fn each_ball_effect_moves_the_flight() {
        let p = world();
        let fly = |e: &Effects, shot: ShotEffects| {
            let phys = BallPhysics::of_world(&p, e);
            let mut b = BallState {
                position_m: Vector3::zeros(),
                velocity_mps: Vector3::new(0.0, 0.0, 7.0),
                spin_rad_s: shot.spin_rad_s,
                drag_scale: shot.drag_scale,
            };
            for i in 0..1000 {
                phys.step(i as f64 * 1e-3, 1e-3, &mut b);
            }
            b.position_m
        };
        let none = fly(&Effects::nominal(1), ShotEffects::NONE);
        let only = |key: &str, v: f64| {
            let mut e = Effects::nominal(1);
            e.set(key, v).unwrap();
            e
        };
        let spun = ShotEffects {
            spin_rad_s: Vector3::new(20.0, 0.0, 0.0),
            ..ShotEffects::NONE
        };
        let d = fly(&Effects::nominal(1), spun) - none;
        assert!(d.y.abs() > 0.01, "spin: {d:?}");
        let d = fly(&only("air.wind_mps", 0.1), ShotEffects::NONE) - none;
        assert!(d.xy().norm() > 0.005, "wind: {d:?}");
        let d = fly(&only("ball.drag_reynolds_slope", 0.05), ShotEffects::NONE) - none;
        assert!(d.z.abs() > 1e-4, "Re: {d:?}");
        let heavy = ShotEffects {
            drag_scale: 1.03,
            ..ShotEffects::NONE
        };
        let d = fly(&Effects::nominal(1), heavy) - none;
        assert!(d.z < -1e-3, "drag spread: {d:?}");
    }

    #[test]
    fn shot_draws_are_deterministic_and_none_in_an_exact_world() {
        let e = Effects::drawn(5);
        assert_eq!(ShotEffects::draw(&e, 3), ShotEffects::draw(&e, 3));
        assert_ne!(ShotEffects::draw(&e, 3), ShotEffects::draw(&e, 4));
        let s = ShotEffects::draw(&e, 3);
        assert!(s.fire_delay_s > 0.0 && s.spin_rad_s.z == 0.0 && s.drag_scale != 1.0);
        assert_eq!(
            ShotEffects::draw(&Effects::nominal(5), 3),
            ShotEffects::NONE
        );
    }
}
