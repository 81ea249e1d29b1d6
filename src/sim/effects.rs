//! Effects of another shape: what a real rig does that the host's models
//! leave out altogether (not a value the profile has and gets slightly
//! wrong, which `[uncertainty]` covers, but a term the planner, the fits
//! and the controllers do not have). Each is drawn per seed from a declared
//! range with its reason, on a random stream of its own (so adding one does
//! not change the others' draws), and is zero — or its nominal value — in
//! an exact world, which stays the profile.
//!
//! The ranges are constants here, not a profile table: the profile is the
//! host's description of its rig, and these are terms the host's models do
//! not have, so a profile field for them would be a value no estimator may
//! read. A world file or `World::with_effect` sets one for a run.
//!
//! Adding an effect is one line in [`EFFECTS`] and reading it with
//! [`Effects::get`] where the world uses it.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use sha2::{Digest, Sha256};

/// Why a range is what it is (as the profile's comments give it).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Reason {
    Published,
    Measured,
    Chosen,
}

impl Reason {
    pub fn tag(self) -> &'static str {
        match self {
            Reason::Published => "[published]",
            Reason::Measured => "[measured]",
            Reason::Chosen => "[chosen]",
        }
    }
}

/// One effect's declared range: drawn uniformly in `[min, max]` for a
/// perturbed world, `nominal` in an exact one.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EffectRange {
    pub key: &'static str,
    pub nominal: f64,
    pub min: f64,
    pub max: f64,
    pub reason: Reason,
    pub why: &'static str,
}

const fn effect(
    key: &'static str,
    nominal: f64,
    (min, max): (f64, f64),
    reason: Reason,
    why: &'static str,
) -> EffectRange {
    EffectRange {
        key,
        nominal,
        min,
        max,
        reason,
        why,
    }
}

use Reason::{Chosen, Published};

/// Every effect the world has, with its declared range.
pub const EFFECTS: &[EffectRange] = &[
    effect("launcher.fire_delay_s", 0.0, (0.003, 0.012), Chosen,
        "firing to exit: a latch's release and the spring's stroke take a few ms; the rig's Launched event stays at the firing"),
    effect("launcher.fire_delay_sigma_s", 0.0, (0.0003, 0.0015), Chosen,
        "the fire delay's shot-to-shot spread (standard deviation)"),
    effect("ball.launch_spin_rad_s", 0.0, (0.5, 3.0), Chosen,
        "a ball pushed up a smooth tube by a plunger leaves it turning slowly (under half a turn a second), about a random horizontal axis (each shot's rate uniform in 0..2x this); Magnus acts on the way up and down. No measurement at hand; the strike is sensitive to it: at a mean of 4 rad/s seed 101's struck share falls to 91 %"),
    effect("ball.drag_coefficient_spread", 0.0, (0.01, 0.04), Chosen,
        "ball to ball: seams, dents and wear spread the drag coefficient by a few percent (standard deviation, relative)"),
    effect("ball.drag_reynolds_slope", 0.0, (0.02, 0.08), Published,
        "a sphere's drag coefficient rises by ~10 % from Re 5e3 to 5e4 (the standard drag curve): Cd x (1 + slope x ln(Re / Re at 5 m/s)), within +-25 %"),
    effect("air.wind_mps", 0.0, (0.02, 0.15), Published,
        "a lab's draught: indoor air speeds of 0.05-0.2 m/s (comfort standards), horizontal, in a direction drawn for the seed"),
    effect("air.gust_mps", 0.0, (0.0, 0.08), Chosen,
        "the draught's gusts: amplitude of slow swings (periods 2-12 s) about its mean, in both horizontal directions"),
    effect("pan.friction.stribeck_velocity_rad_s", 0.0, (0.02, 0.2), Chosen,
        "friction falls from stiction to the Coulomb level over this speed (exp(-(v/vs)^2)), not at once as the model's Karnopp switch"),
    effect("tilt.friction.stribeck_velocity_rad_s", 0.0, (0.02, 0.2), Chosen,
        "as pan.friction.stribeck_velocity_rad_s"),
    effect("tilt.backlash_rad", 0.0, (0.002, 0.008), Chosen,
        "play between the motor (and its encoder) and the paddle: the face sits on the side of the gap its load (gravity and the swing's centrifugal torque) presses it to"),
    effect("pan.amplifier_time_constant_s", 0.0, (0.0003, 0.0016), Chosen,
        "the amplifier's current loop: a 100-500 Hz bandwidth (first order) between the command and the torque"),
    effect("tilt.amplifier_time_constant_s", 0.0, (0.0003, 0.0016), Chosen,
        "as pan.amplifier_time_constant_s"),
    effect("camera.jpeg_quality", 0.0, (60.0, 90.0), Published,
        "the webcam's own MJPEG encoder (the profile asks for MJPG): libjpeg quality 60-90 with 4:2:0 chroma, as webcams ship; 0 is raw frames. Blocks of 16 px around the ball are compressed: those of the empty background away from it only quantise its noise"),
    effect("camera.flicker_hz", 0.0, (100.0, 120.0), Published,
        "the lamp on 50 or 60 Hz mains flickers at twice that: the draw is taken to the nearer of 100 and 120 Hz"),
    effect("camera.flicker_depth", 0.0, (0.05, 0.3), Chosen,
        "the lamp's light swings by this fraction about its mean (an LED driver's ripple to a fluorescent tube's); each row integrates it over its own exposure, so frames differ in brightness and a rolling shutter bands them"),
    effect("camera.frame_drop_rate", 0.0, (0.002, 0.02), Chosen,
        "frames lost on the USB link or by the driver: the frame sequence numbers skip"),
    effect("camera.frame_duplicate_rate", 0.0, (0.001, 0.01), Chosen,
        "the driver hands the previous frame's picture again, under the next sequence number and stamp"),
    effect("camera.stamp_tail_rate", 0.0, (0.005, 0.03), Chosen,
        "the stamp jitter's tail: this share of frames is stamped late by a host hiccup (one-sided: a stamp is never early)"),
    effect("camera.stamp_tail_s", 0.0, (0.004, 0.015), Chosen,
        "the late stamps' mean delay (exponential)"),
    effect("camera.ball_shading", 0.0, (0.15, 0.45), Chosen,
        "the lamp overhead: the ball's lower side darker by up to this fraction (Lambertian), so where it does not saturate (its edge, a green ball, a dim lamp) its image is lopsided upwards"),
    effect("camera.blooming", 0.0, (0.02, 0.12), Chosen,
        "charge above a pixel's full well spills into the rows above and below: this fraction of the excess each way"),
    effect("camera.blur_asymmetry", 0.0, (0.1, 0.4), Chosen,
        "the exposure's weight ramps over its window, from 1-a at its start to 1+a at its end (the shutter's opening): a streak brighter at its late end"),
];

/// Uniform in [-1, 1) from a stream of its own for (seed, key).
pub(crate) fn unit_draw(seed: u64, key: &str) -> f64 {
    keyed_rng(seed, key).random_range(-1.0..1.0)
}

/// A random stream of its own for (seed, key).
pub(crate) fn keyed_rng(seed: u64, key: &str) -> ChaCha8Rng {
    let digest = Sha256::digest(key.as_bytes());
    let mut k = [0u8; 8];
    k.copy_from_slice(&digest[..8]);
    ChaCha8Rng::seed_from_u64(seed ^ u64::from_le_bytes(k))
}

/// One row of `world --json`'s `effects`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EffectRow {
    pub key: String,
    pub world: f64,
    /// The value in an exact world (the profile's models have none of it).
    pub nominal: f64,
    pub min: f64,
    pub max: f64,
    pub reason: String,
}

/// The world's effects: one value per [`EFFECTS`] entry.
#[derive(Debug, Clone, PartialEq)]
pub struct Effects {
    values: Vec<f64>,
    /// Keys the per-shot draws (and the wind's phases) for the world's seed.
    seed: u64,
    exact: bool,
}

impl Effects {
    /// Every effect at its nominal value (an exact world).
    pub fn nominal(seed: u64) -> Self {
        Self {
            values: EFFECTS.iter().map(|e| e.nominal).collect(),
            seed,
            exact: true,
        }
    }

    /// Each effect drawn for `seed` from its range, on a stream of its own.
    pub fn drawn(seed: u64) -> Self {
        Self {
            values: EFFECTS
                .iter()
                .map(|e| {
                    let u = unit_draw(seed, &format!("effect:{}", e.key));
                    e.min + (e.max - e.min) * 0.5 * (u + 1.0)
                })
                .collect(),
            seed,
            exact: false,
        }
    }

    /// All at their nominal values (nothing the models leave out).
    pub fn is_nominal(&self) -> bool {
        self.exact
            || EFFECTS
                .iter()
                .zip(&self.values)
                .all(|(e, v)| *v == e.nominal)
    }

    /// The value of `key` (its nominal value for a key not in [`EFFECTS`]).
    pub fn get(&self, key: &str) -> f64 {
        EFFECTS
            .iter()
            .position(|e| e.key == key)
            .map_or(0.0, |i| self.values[i])
    }

    /// Set `key` to `value` (an ablation, or a world file's choice).
    pub fn set(&mut self, key: &str, value: f64) -> Result<(), String> {
        let i = EFFECTS.iter().position(|e| e.key == key).ok_or_else(|| {
            format!(
                "'{key}' is not one of the world's effects ({})",
                EFFECTS.iter().map(|e| e.key).collect::<Vec<_>>().join(", ")
            )
        })?;
        if !(value.is_finite() && value >= 0.0) {
            return Err(format!("{key}: must be zero or positive, got {value}"));
        }
        self.values[i] = value;
        self.exact = false;
        Ok(())
    }

    pub fn seed(&self) -> u64 {
        self.seed
    }

    /// A per-shot stream for `key`'s `shot`-th draw.
    pub fn shot_rng(&self, key: &str, shot: u64) -> ChaCha8Rng {
        let mut r = keyed_rng(self.seed, &format!("shot:{key}"));
        r.set_stream(shot);
        r
    }

    /// The rows `world --json` lists.
    pub fn rows(&self) -> Vec<EffectRow> {
        EFFECTS
            .iter()
            .zip(&self.values)
            .map(|(e, v)| EffectRow {
                key: e.key.to_string(),
                world: *v,
                nominal: e.nominal,
                min: e.min,
                max: e.max,
                reason: format!("{} {}", e.reason.tag(), e.why),
            })
            .collect()
    }

    /// The air's horizontal velocity at time `t_s`, m/s (pan frame x, y).
    pub fn wind(&self) -> Wind {
        let mean = self.get("air.wind_mps");
        let gust = self.get("air.gust_mps");
        if mean == 0.0 && gust == 0.0 {
            return Wind::still();
        }
        let mut r = keyed_rng(self.seed, "wind:phases");
        let dir = r.random_range(0.0..std::f64::consts::TAU);
        let mut swings = [(0.0, 0.0, 0.0); 3];
        for s in &mut swings {
            let period = r.random_range(2.0..12.0);
            *s = (
                std::f64::consts::TAU / period,
                r.random_range(0.0..std::f64::consts::TAU),
                r.random_range(0.0..std::f64::consts::TAU),
            );
        }
        Wind {
            mean_mps: [mean * dir.cos(), mean * dir.sin()],
            gust_mps: gust,
            swings,
        }
    }
}

/// A slow draught with gusts: a mean horizontal velocity plus three slow
/// sinusoidal swings (each in a direction of its own).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Wind {
    mean_mps: [f64; 2],
    gust_mps: f64,
    /// (angular frequency rad/s, phase rad, direction rad).
    swings: [(f64, f64, f64); 3],
}

impl Wind {
    pub fn still() -> Self {
        Self {
            mean_mps: [0.0; 2],
            gust_mps: 0.0,
            swings: [(0.0, 0.0, 0.0); 3],
        }
    }

    pub fn is_still(&self) -> bool {
        self.mean_mps == [0.0; 2] && self.gust_mps == 0.0
    }

    /// The air's velocity at `t_s`, m/s (x, y horizontal; no vertical part).
    pub fn at(&self, t_s: f64) -> [f64; 2] {
        let mut w = self.mean_mps;
        if self.gust_mps != 0.0 {
            for (omega, phase, dir) in self.swings {
                let g = self.gust_mps / 3f64.sqrt() * (omega * t_s + phase).sin();
                w[0] += g * dir.cos();
                w[1] += g * dir.sin();
            }
        }
        w
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draws_stay_in_their_ranges_and_each_key_has_its_own_stream() {
        for seed in 1..30 {
            let e = Effects::drawn(seed);
            for (r, v) in EFFECTS.iter().zip(&e.values) {
                assert!(*v >= r.min && *v <= r.max, "{} = {v}", r.key);
            }
        }
        // A key's draw depends on the seed and its own key only.
        let a = Effects::drawn(7);
        let u = unit_draw(7, "effect:air.wind_mps");
        let r = EFFECTS.iter().find(|e| e.key == "air.wind_mps").unwrap();
        assert_eq!(
            a.get("air.wind_mps"),
            r.min + (r.max - r.min) * 0.5 * (u + 1.0)
        );
        assert_ne!(a.get("air.wind_mps"), Effects::drawn(8).get("air.wind_mps"));
    }

    #[test]
    fn nominal_effects_are_zero_and_at_least_eight_differ_when_drawn() {
        let n = Effects::nominal(1);
        assert!(n.is_nominal());
        assert!(n.rows().iter().all(|r| r.world == 0.0));
        assert!(n.wind().is_still());
        let d = Effects::drawn(1);
        assert!(d.rows().iter().filter(|r| r.world != r.nominal).count() >= 8);
        for key in [
            "launcher.fire_delay_s",
            "ball.launch_spin_rad_s",
            "ball.drag_coefficient_spread",
            "air.wind_mps",
            "pan.friction.stribeck_velocity_rad_s",
            "tilt.backlash_rad",
        ] {
            assert!(d.get(key) > 0.0, "{key}");
        }
        assert!(d.rows().iter().all(|r| r.reason.starts_with('[')));
    }

    #[test]
    fn the_wind_swings_about_its_mean_and_setting_a_key_is_checked() {
        let mut e = Effects::drawn(3);
        e.set("air.wind_mps", 0.1).unwrap();
        e.set("air.gust_mps", 0.05).unwrap();
        let w = e.wind();
        let speeds: Vec<f64> = (0..200)
            .map(|i| {
                let [x, y] = w.at(i as f64 * 0.1);
                x.hypot(y)
            })
            .collect();
        let lo = speeds.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = speeds.iter().copied().fold(0.0, f64::max);
        assert!(lo > 0.1 - 0.05 * 3f64.sqrt() - 1e-9 && hi < 0.1 + 0.05 * 3f64.sqrt() + 1e-9);
        assert!(hi - lo > 0.01, "{lo}..{hi}");
        assert!(e.set("air.nope", 1.0).unwrap_err().contains("air.wind_mps"));
        assert!(e.set("air.wind_mps", -1.0).is_err());
        e.set("air.wind_mps", 0.0).unwrap();
        e.set("air.gust_mps", 0.0).unwrap();
        assert!(e.wind().is_still());
    }
}
