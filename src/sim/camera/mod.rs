//! The simulated camera: renders the ball as the profile's webcam would see
//! it, so the whole vision pipeline can be run and scored against known truth.
//!
//! Pinhole camera `camera.distance_m` from the launch plane, looking at
//! `camera.center_height_m` above the launch point (any [`PlaneCamera`],
//! distortion included, can be used instead). Black background with a
//! lighting gradient, dirt specks (blue up to about 210, red and green under
//! 141, as the report measured), Gaussian sensor noise, a white or green ball
//! of the profile's diameter whose disc is integrated over sub-samples of the
//! exposure (motion blur), and frame timestamps with a steady period plus
//! latency and jitter. The ball's truth comes from a [`BallTruth`]: anything
//! giving its position in the launch plane at a time, and (for a launch
//! that leans towards or away from the camera) how far beyond that plane
//! it is: the ball is then drawn where it is, in perspective — nearer balls
//! larger and further from the image centre.
//!
//! Randomness is deterministic for a seed: the scene (dirt) from the seed,
//! each frame's jitter from its own ChaCha stream, so the truth of any frame
//! can be computed without rendering it, and each pixel's noise from a
//! counter-based generator keyed by the seed, the frame and the pixel, so
//! any region can be rendered on its own ([`SimCamera::render_region`]).

use crate::profile::{BallColor, Profile};
use crate::vision::calib::PlaneCamera;
use crate::vision::detect::RectPx;
use crate::vision::source::FrameSource;
use crate::vision::{Frame, VisionError};
use opencv::core::{Mat, Scalar, CV_8UC3};
use opencv::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use std::sync::Arc;

/// Where the ball is: its centre (x_m, height_m) in the launch plane at time
/// `t_s`, or `None` when it is not in the scene (in the tube, or landed).
pub trait BallTruth: Send + Sync {
    fn position_m(&self, t_s: f64) -> Option<(f64, f64)>;
    /// How far beyond the launch plane (away from the camera) the ball is
    /// at `t_s`, metres; negative nearer the camera.
    fn beyond_plane_m(&self, _t_s: f64) -> f64 {
        0.0
    }
    /// Rig time up to which the ball's path is known (a path the simulated
    /// rig is still flying is known only as far as rig time has passed).
    fn known_until_s(&self) -> f64 {
        f64::INFINITY
    }
    /// Wait at most `timeout` for the path to be known up to `t_s`; true once it is.
    fn wait_known(&self, _t_s: f64, _timeout: std::time::Duration) -> bool {
        true
    }
}

impl<F> BallTruth for F
where
    F: Fn(f64) -> Option<(f64, f64)> + Send + Sync,
{
    fn position_m(&self, t_s: f64) -> Option<(f64, f64)> {
        self(t_s)
    }
}

/// Everything the simulated camera needs besides its geometry.
#[derive(Debug, Clone)]
pub struct SimCameraConfig {
    pub width_px: u32,
    pub height_px: u32,
    pub frame_rate_hz: f64,
    pub exposure_s: f64,
    /// Sensor noise, grey levels (standard deviation, each channel).
    pub noise_sigma: f64,
    /// Capture-to-host delay added to every host timestamp.
    pub latency_s: f64,
    /// Standard deviation of the host timestamps' jitter.
    pub jitter_s: f64,
    pub dirt_specks: u32,
    pub ball_color: BallColor,
    pub ball_diameter_m: f64,
    /// Darkest background level, grey levels.
    pub background_level: f64,
    /// Extra brightness across the frame (a ramp towards the bottom right).
    pub gradient_level: f64,
    /// Mid-exposure time of frame 0, simulation clock.
    pub first_frame_s: f64,
    /// Frames the source delivers before it ends.
    pub frames: u64,
    /// Scene brightness (light and sensor gain): scales the background,
    /// dirt, glints and the ball before the sensor clips at 255. 1 = the
    /// profile's lab.
    pub gain: f64,
    /// Static glints: small bright specular spots on the background, up to
    /// the ball's size.
    pub glints: u32,
    /// Rolling shutter: the time the rows take to read out, top to bottom,
    /// s (0: a global shutter). Row `y` is exposed
    /// [`crate::profile::row_delay_s`] after the frame's middle row.
    pub readout_s: f64,
    /// What a real webcam's lamp, sensor, encoder and driver add (none by default).
    pub sensor: SensorEffects,
}

impl SimCameraConfig {
    pub fn from_profile(p: &Profile, frames: u64) -> Self {
        let c = &p.camera;
        Self {
            width_px: c.width_px,
            height_px: c.height_px,
            frame_rate_hz: c.frame_rate_hz,
            exposure_s: c.exposure_s,
            noise_sigma: c.noise_sigma,
            latency_s: c.latency_s,
            jitter_s: c.jitter_s,
            dirt_specks: c.dirt_specks,
            ball_color: c.ball_color,
            ball_diameter_m: p.ball.diameter_m,
            background_level: 10.0,
            gradient_level: 28.0,
            first_frame_s: 0.0,
            frames,
            gain: 1.0,
            glints: 0,
            readout_s: c.readout_s,
            sensor: SensorEffects::default(),
        }
    }

    /// A world's camera: its physics' `[camera]` and its `camera.*` effects.
    pub fn for_world(
        physics: &Profile,
        effects: &crate::sim::effects::Effects,
        frames: u64,
    ) -> Self {
        Self {
            sensor: SensorEffects::from_effects(effects),
            ..Self::from_profile(physics, frames)
        }
    }

    fn check(&self) -> Result<(), VisionError> {
        let bad =
            |field: &'static str, message: String| Err(VisionError::Config { field, message });
        if self.width_px == 0
            || self.height_px == 0
            || self.width_px > 8192
            || self.height_px > 8192
        {
            return bad(
                "camera.width_px",
                format!("{}×{} is not a usable size", self.width_px, self.height_px),
            );
        }
        if !(self.frame_rate_hz.is_finite() && self.frame_rate_hz > 0.0) {
            return bad(
                "camera.frame_rate_hz",
                format!("must be positive, got {}", self.frame_rate_hz),
            );
        }
        if !(self.exposure_s.is_finite()
            && self.exposure_s >= 0.0
            && self.exposure_s <= 1.0 / self.frame_rate_hz)
        {
            return bad(
                "camera.exposure_s",
                format!("must be within [0, frame period], got {}", self.exposure_s),
            );
        }
        if !(self.gain.is_finite() && self.gain > 0.0 && self.gain <= 10.0) {
            return bad("gain", format!("must be in (0, 10], got {}", self.gain));
        }
        if self.glints > 10_000 || self.dirt_specks > 100_000 {
            return bad(
                "camera.dirt_specks",
                format!(
                    "{} specks and {} glints is not a usable scene",
                    self.dirt_specks, self.glints
                ),
            );
        }
        for (f, v) in [
            ("camera.noise_sigma", self.noise_sigma),
            ("camera.jitter_s", self.jitter_s),
            ("ball.diameter_m", self.ball_diameter_m),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(f, format!("must be zero or positive, got {v}"));
            }
        }
        if !(self.latency_s.is_finite() && self.first_frame_s.is_finite()) {
            return bad("camera.latency_s", "must be finite".into());
        }
        if !(self.readout_s.is_finite()
            && self.readout_s >= 0.0
            && self.readout_s <= 1.0 / self.frame_rate_hz)
        {
            return bad(
                "camera.readout_s",
                format!("must be within [0, frame period], got {}", self.readout_s),
            );
        }
        self.sensor.check()
    }

    /// Ball radiance per channel (B, G, R), in grey levels before the sensor
    /// clips at 255: the ball is brighter than the sensor's range, so most of
    /// its pixels read 255, as the report's histograms show. The report's
    /// green ball also has most pixels above 150 in all three channels: a
    /// light green, saturated in green, a little darker in blue and red.
    /// An orange ball is bright in red, half that in green, dark in blue.
    /// All scaled by `gain`.
    pub fn ball_radiance_bgr(&self) -> [f32; 3] {
        let r = match self.ball_color {
            BallColor::White => [300.0, 300.0, 300.0],
            BallColor::Orange => [40.0, 150.0, 310.0],
            BallColor::Green => [240.0, 320.0, 250.0],
        };
        r.map(|c| (c * self.gain) as f32)
    }
}

/// The truth about one simulated frame.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct FrameTruth {
    pub index: u64,
    /// Mid-exposure time of the frame's middle row, simulation clock (of
    /// the picture it carries: a repeated frame carries the one before's).
    pub t_mid_s: f64,
    /// When the row the ball's centre is on was exposed (its mid-exposure):
    /// `t_mid_s` plus that row's rolling-shutter delay.
    pub t_row_s: f64,
    /// The host timestamp the frame carries (mid-exposure + latency +
    /// jitter, and a late stamp's delay).
    pub t_host_s: f64,
    /// What the driver did with the frame.
    pub delivery: Delivery,
    /// The ball's world position at `t_row_s`, when it is in the scene.
    pub position_m: Option<(f64, f64)>,
    /// Centroid of the blurred ball's image (mean of the disc centres over
    /// its row's exposure), pixels.
    pub centroid_px: Option<(f64, f64)>,
    /// The whole ball is in the picture during the whole exposure, clear of
    /// the outermost row and column of pixels.
    pub fully_in_view: bool,
    /// No part of the ball is in the picture at any time of the exposure.
    pub absent: bool,
    /// The box the blurred ball covers over its row's exposure, pixels
    /// (left, top, right, bottom), when it is in the scene.
    pub extent_px: Option<(f64, f64, f64, f64)>,
    /// How fast the ball's image moves over its row's exposure, px/s
    /// (across, down), when it is in the scene all through it.
    pub velocity_px_s: Option<(f64, f64)>,
}

/// The simulated camera's geometry, truth and timing: enough to compute any
/// frame's truth without rendering it. Cheap to clone.
#[derive(Clone)]
pub struct SimView {
    pub config: SimCameraConfig,
    pub camera: PlaneCamera,
    pub truth: Arc<dyn BallTruth>,
    pub seed: u64,
}

#[derive(Clone, Copy)]
struct SubSample {
    u_px: f64,
    v_px: f64,
    r_px: f64,
}

impl SimView {
    fn frame_rng(&self, index: u64) -> ChaCha8Rng {
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
        rng.set_stream(index.wrapping_add(1));
        rng
    }

    pub fn period_s(&self) -> f64 {
        1.0 / self.config.frame_rate_hz
    }

    /// Mid-exposure time (simulation clock) of a frame's middle row.
    pub fn t_mid_s(&self, index: u64) -> f64 {
        self.config.first_frame_s + index as f64 * self.period_s()
    }

    /// What the driver did with frame `index`, and how late its stamp is, s.
    pub fn delivery(&self, index: u64) -> (Delivery, f64) {
        self.config.sensor.delivery(self.seed, index)
    }

    /// The frame whose picture frame `index` carries, given what the driver
    /// did with it: itself, or when the driver repeated it the one before's
    /// (itself perhaps a repeat).
    fn content_index(&self, index: u64, delivery: Delivery) -> u64 {
        if delivery != Delivery::Repeated {
            return index;
        }
        let mut i = index - 1;
        while i > 0 && self.delivery(i).0 == Delivery::Repeated {
            i -= 1;
        }
        i
    }

    /// Frame `index`'s host stamp, what the driver did with it, and the
    /// frame whose picture it carries: the driver's draw made once.
    fn stamp_and_content(&self, index: u64) -> (f64, Delivery, u64) {
        let (delivery, late_s) = self.delivery(index);
        let mut rng = self.frame_rng(index);
        let z: f64 = StandardNormal.sample(&mut rng);
        let t_host_s =
            self.t_mid_s(index) + self.config.latency_s + self.config.jitter_s * z + late_s;
        (t_host_s, delivery, self.content_index(index, delivery))
    }

    /// Frame `index`'s host stamp, s (as [`SimView::truth_at`] gives it,
    /// without drawing the frame's picture).
    pub fn host_stamp_s(&self, index: u64) -> f64 {
        self.stamp_and_content(index).0
    }

    /// How much after the frame's middle row row `y_px` is exposed, s.
    fn row_delay(&self, y_px: f64) -> f64 {
        crate::profile::row_delay_s(self.config.readout_s, self.config.height_px, y_px)
    }

    /// The ball's image at `t`, when it is in the scene.
    fn at(&self, t: f64) -> Option<SubSample> {
        let radius_m = 0.5 * self.config.ball_diameter_m;
        let (x, h) = self.truth.position_m(t)?;
        let beyond = self.truth.beyond_plane_m(t);
        let (u, v) = self.camera.project_beyond(x, h, beyond)?;
        let depth = self.camera.depth_beyond_m(x, h, beyond);
        Some(SubSample {
            u_px: u,
            v_px: v,
            r_px: self.camera.intrinsics.fx_px * radius_m / depth,
        })
    }

    /// The ball over the exposure of a row exposed `delay_s` after frame
    /// `index`'s middle row: `n` sub-samples evenly over it.
    fn sub_samples(&self, index: u64, delay_s: f64) -> (Vec<Option<SubSample>>, usize) {
        let t_mid = self.t_mid_s(index) + delay_s;
        let half = 0.5 * self.config.exposure_s;
        // Enough sub-samples that consecutive discs are ≤ 0.2 px apart.
        let a = self.at(t_mid - half);
        let b = self.at(t_mid + half);
        let len = match (&a, &b) {
            (Some(a), Some(b)) => (a.u_px - b.u_px).hypot(a.v_px - b.v_px),
            _ => 50.0,
        };
        let n = if self.config.exposure_s == 0.0 {
            1
        } else {
            ((len / 0.2).ceil() as usize + 2).clamp(8, 400)
        };
        let subs = (0..n)
            .map(|i| {
                let t = if n == 1 {
                    t_mid
                } else {
                    t_mid - half + (i as f64 + 0.5) / n as f64 * self.config.exposure_s
                };
                self.at(t)
            })
            .collect();
        (subs, n)
    }

    /// The row the ball's centre is on, as its rolling-shutter delay: the
    /// row read when the ball is on it (a few fixed-point steps), and the
    /// ball's sub-samples over that row's exposure.
    fn centre_row(&self, index: u64) -> (f64, Vec<Option<SubSample>>, usize) {
        let mut delay = 0.0;
        let (mut subs, mut n) = self.sub_samples(index, delay);
        if self.config.readout_s == 0.0 {
            return (delay, subs, n);
        }
        for _ in 0..4 {
            let present: Vec<&SubSample> = subs.iter().flatten().collect();
            if present.is_empty() {
                break;
            }
            let v = present.iter().map(|s| s.v_px).sum::<f64>() / present.len() as f64;
            let next = self.row_delay(v);
            if (next - delay).abs() < 1e-7 {
                break;
            }
            delay = next;
            (subs, n) = self.sub_samples(index, delay);
        }
        (delay, subs, n)
    }

    /// The truth of one frame.
    pub fn truth_at(&self, index: u64) -> FrameTruth {
        let (t_host_s, delivery, content) = self.stamp_and_content(index);
        let t_mid_s = self.t_mid_s(content);
        let (delay, subs, n) = self.centre_row(content);
        let (w, h) = (
            f64::from(self.config.width_px),
            f64::from(self.config.height_px),
        );
        let overlaps = |s: &SubSample| {
            s.u_px + s.r_px > -0.5
                && s.u_px - s.r_px < w - 0.5
                && s.v_px + s.r_px > -0.5
                && s.v_px - s.r_px < h - 0.5
        };
        let mut sum = (0.0, 0.0);
        let mut count = 0usize;
        let mut fully = true;
        let mut any_overlap = false;
        let mut extent = (
            f64::INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
        );
        for s in &subs {
            match s {
                Some(s) => {
                    extent.0 = extent.0.min(s.u_px - s.r_px);
                    extent.1 = extent.1.min(s.v_px - s.r_px);
                    extent.2 = extent.2.max(s.u_px + s.r_px);
                    extent.3 = extent.3.max(s.v_px + s.r_px);
                    sum.0 += s.u_px;
                    sum.1 += s.v_px;
                    count += 1;
                    // Clear of the outermost pixel rows and columns: a
                    // particle touching the border cannot be told from one
                    // the border cuts, so the detector refuses those.
                    let inside = s.u_px - s.r_px >= 0.5
                        && s.u_px + s.r_px <= w - 1.5
                        && s.v_px - s.r_px >= 0.5
                        && s.v_px + s.r_px <= h - 1.5;
                    fully &= inside;
                    any_overlap |= overlaps(s);
                }
                None => fully = false,
            }
        }
        // With a rolling shutter the first and last rows see the ball at
        // other times: it is absent only if it is in none of them.
        if self.config.readout_s > 0.0 && !any_overlap {
            let r = self.config.readout_s;
            any_overlap = [-0.5 * r, 0.5 * r].iter().any(|&d| {
                self.sub_samples(content, d)
                    .0
                    .iter()
                    .flatten()
                    .any(overlaps)
            });
        }
        FrameTruth {
            index,
            t_mid_s,
            t_row_s: t_mid_s + delay,
            t_host_s,
            delivery,
            position_m: self.truth.position_m(t_mid_s + delay),
            centroid_px: (count > 0).then(|| (sum.0 / count as f64, sum.1 / count as f64)),
            fully_in_view: fully && count == n,
            absent: !any_overlap,
            extent_px: (count > 0).then_some(extent),
            velocity_px_s: match (subs.first(), subs.last()) {
                (Some(Some(a)), Some(Some(b))) if n > 1 && self.config.exposure_s > 0.0 => {
                    let dt = self.config.exposure_s * (n as f64 - 1.0) / n as f64;
                    Some(((b.u_px - a.u_px) / dt, (b.v_px - a.v_px) / dt))
                }
                _ => None,
            },
        }
    }
}

pub(crate) const NOISE_TABLE_BITS: u32 = 16;

/// The simulated camera as a [`FrameSource`].
/// What a camera looks at when no ball is in view: the background's
/// gradient, dirt and glints (as f32 BGR and rounded to bytes), drawn once
/// for a scene seed and shared by every launch the camera watches.
#[derive(Clone)]
pub struct Scene {
    background: Arc<[f32]>,
    background_u8: Arc<[u8]>,
}

impl Scene {
    /// The scene `config` describes, its dirt and glints placed by `seed`.
    pub fn render(config: &SimCameraConfig, seed: u64) -> Self {
        let background: Arc<[f32]> = SimCamera::render_background(config, seed).into();
        let background_u8 = background.iter().map(|&v| to_u8(v)).collect();
        Self {
            background,
            background_u8,
        }
    }
}

pub struct SimCamera {
    view: SimView,
    /// Background (gradient + dirt) as f32 BGR, row-major.
    background: Arc<[f32]>,
    /// The background rounded to bytes: the frame outside a rendered region.
    background_u8: Arc<[u8]>,
    /// Quantiles of N(0, noise_sigma): a uniform 16-bit index gives a normal sample.
    noise: Arc<[f32]>,
    next: u64,
}

fn disc_coverage(d_px: f64, r_px: f64) -> f64 {
    (r_px + 0.5 - d_px).clamp(0.0, 1.0)
}

impl SimCamera {
    pub fn new(
        config: SimCameraConfig,
        camera: PlaneCamera,
        truth: Arc<dyn BallTruth>,
        seed: u64,
    ) -> Result<Self, VisionError> {
        config.check()?;
        let scene = Scene::render(&config, seed);
        Self::in_scene(config, camera, truth, seed, &scene)
    }

    /// As [`SimCamera::new`], in a scene drawn before ([`Scene::render`]:
    /// the same background, dirt and glints for every launch the camera
    /// watches); `seed` keys the sensor noise and the stamps' jitter.
    pub fn in_scene(
        config: SimCameraConfig,
        camera: PlaneCamera,
        truth: Arc<dyn BallTruth>,
        seed: u64,
        scene: &Scene,
    ) -> Result<Self, VisionError> {
        config.check()?;
        let n = config.width_px as usize * config.height_px as usize * 3;
        if scene.background.len() != n {
            return Err(VisionError::Config {
                field: "camera",
                message: format!(
                    "the scene was drawn for another frame size ({} values, {}x{} needs {n})",
                    scene.background.len(),
                    config.width_px,
                    config.height_px
                ),
            });
        }
        let noise = noise_table(config.noise_sigma)?;
        Ok(Self {
            view: SimView {
                config,
                camera,
                truth,
                seed,
            },
            background: scene.background.clone(),
            background_u8: scene.background_u8.clone(),
            noise,
            next: 0,
        })
    }

    /// The profile's camera watching one launch.
    pub fn from_profile(
        profile: &Profile,
        truth: Arc<dyn BallTruth>,
        frames: u64,
        seed: u64,
    ) -> Result<Self, VisionError> {
        Self::new(
            SimCameraConfig::from_profile(profile, frames),
            PlaneCamera::from_profile(&profile.camera)?,
            truth,
            seed,
        )
    }

    fn render_background(cfg: &SimCameraConfig, seed: u64) -> Vec<f32> {
        let (w, h) = (cfg.width_px as usize, cfg.height_px as usize);
        let mut bg = vec![0f32; w * h * 3];
        // A lighting ramp, slightly warmer in blue like the report's background.
        let tint = [1.15f64, 1.0, 0.95];
        for y in 0..h {
            for x in 0..w {
                let ramp = 0.65 * y as f64 / h as f64 + 0.35 * x as f64 / w as f64;
                let level = (cfg.background_level + cfg.gradient_level * ramp) * cfg.gain;
                let i = (y * w + x) * 3;
                for c in 0..3 {
                    bg[i + c] = (level * tint[c]) as f32;
                }
            }
        }
        // Dirt: small specks, blue up to ~210, red and green under 141.
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(0);
        for _ in 0..cfg.dirt_specks {
            let cx = rng.random_range(0.0..w as f64);
            let cy = rng.random_range(0.0..h as f64);
            let r = rng.random_range(0.4..1.6);
            let colour = [
                rng.random_range(150.0..210.0) * cfg.gain,
                rng.random_range(60.0..122.0) * cfg.gain,
                rng.random_range(60.0..122.0) * cfg.gain,
            ];
            Self::splat(&mut bg, w, h, cx, cy, r, colour);
        }
        // Glints: near-white spots from sub-pixel up to the ball's size
        // (radius 0.6–3.5 px), their own stream so adding them leaves the
        // dirt where it was.
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(u64::MAX);
        for _ in 0..cfg.glints {
            let cx = rng.random_range(0.0..w as f64);
            let cy = rng.random_range(0.0..h as f64);
            let r = rng.random_range(0.6..3.5);
            let level = rng.random_range(200.0..420.0) * cfg.gain;
            let colour = [level * 0.97, level, level * 0.95];
            Self::splat(&mut bg, w, h, cx, cy, r, colour);
        }
        bg
    }

    /// Paint a disc of `colour` (anti-aliased by coverage) into `bg`.
    fn splat(bg: &mut [f32], w: usize, h: usize, cx: f64, cy: f64, r: f64, colour: [f64; 3]) {
        {
            let (x0, x1) = (
                (cx - r - 1.0).floor().max(0.0) as usize,
                ((cx + r + 1.0).ceil() as usize).min(w - 1),
            );
            let (y0, y1) = (
                (cy - r - 1.0).floor().max(0.0) as usize,
                ((cy + r + 1.0).ceil() as usize).min(h - 1),
            );
            for y in y0..=y1 {
                for x in x0..=x1 {
                    let d = (x as f64 - cx).hypot(y as f64 - cy);
                    let a = disc_coverage(d, r) as f32;
                    if a > 0.0 {
                        let i = (y * w + x) * 3;
                        for c in 0..3 {
                            bg[i + c] = bg[i + c] * (1.0 - a) + colour[c] as f32 * a;
                        }
                    }
                }
            }
        }
    }

    pub fn view(&self) -> &SimView {
        &self.view
    }

    /// The ball this camera draws.
    pub fn truth(&self) -> &Arc<dyn BallTruth> {
        &self.view.truth
    }

    /// When frame `index`'s exposure ends, simulation clock.
    /// (its last row's, with a rolling shutter).
    pub fn exposure_end_s(&self, index: u64) -> f64 {
        let c = &self.view.config;
        self.view.t_mid_s(index) + 0.5 * c.exposure_s + 0.5 * c.readout_s
    }

    /// The same camera (geometry, truth, seed) with its settings changed.
    pub fn reconfigured(
        self,
        change: impl FnOnce(&mut SimCameraConfig),
    ) -> Result<Self, VisionError> {
        let mut config = self.view.config.clone();
        change(&mut config);
        Self::new(config, self.view.camera, self.view.truth, self.view.seed)
    }

    /// `frames` frames of the same scene (background, dirt, glints, light)
    /// with no ball, their noise independent of this camera's frames: what
    /// `calibrate background` sees with the ball taken away.
    pub fn empty_scene(&self, frames: u64) -> Result<Vec<Mat>, VisionError> {
        let none: Arc<dyn BallTruth> = Arc::new(|_t: f64| None);
        let cam = Self::new(
            SimCameraConfig {
                frames,
                ..self.view.config.clone()
            },
            self.view.camera,
            none,
            self.view.seed,
        )?;
        (0..frames)
            .map(|i| cam.render((1 << 40) + i).map(|(m, _)| m))
            .collect()
    }

    /// The whole frame, as a region.
    pub fn full_frame(&self) -> RectPx {
        RectPx {
            x: 0,
            y: 0,
            width: self.view.config.width_px as i32,
            height: self.view.config.height_px as i32,
        }
    }

    /// Render frame `index` (8-bit BGR) and its host timestamp.
    pub fn render(&self, index: u64) -> Result<(Mat, f64), VisionError> {
        let mut img = Mat::default();
        let t_host = self.render_region_into(index, self.full_frame(), &mut img)?;
        Ok((img, t_host))
    }

    /// Render frame `index` only inside `region` (clipped to the frame),
    /// and its host timestamp. Inside the region every pixel is exactly what
    /// [`SimCamera::render`] gives (each pixel's noise is drawn on its own,
    /// whatever else is rendered); outside it the frame holds the noiseless
    /// background. For a consumer that reads only that region: the strike's
    /// detector reads its band.
    pub fn render_region(&self, index: u64, region: RectPx) -> Result<(Mat, f64), VisionError> {
        let mut img = self.noiseless_background()?;
        let t_host = self.render_region_into(index, region, &mut img)?;
        Ok((img, t_host))
    }

    /// The background without noise, ball or anything else that changes
    /// from frame to frame, 8-bit BGR.
    pub fn noiseless_background(&self) -> Result<Mat, VisionError> {
        let cfg = &self.view.config;
        let mut m = Mat::new_rows_cols_with_default(
            cfg.height_px as i32,
            cfg.width_px as i32,
            CV_8UC3,
            Scalar::all(0.0),
        )?;
        m.data_bytes_mut()?.copy_from_slice(&self.background_u8);
        Ok(m)
    }

    /// As [`SimCamera::render_region`], into `frame`, returning the host
    /// timestamp: a frame buffer kept from one render to the next is not
    /// allocated or filled again. When `frame` is not an 8-bit BGR picture
    /// of this camera's size it is first made one, holding the noiseless
    /// background; otherwise only the region is written, and the pixels
    /// outside it keep what they held (the background, in a buffer only
    /// ever rendered into by this camera).
    pub fn render_region_into(
        &self,
        index: u64,
        region: RectPx,
        frame: &mut Mat,
    ) -> Result<f64, VisionError> {
        let cfg = &self.view.config;
        let sensor = cfg.sensor;
        let (w, h) = (cfg.width_px as usize, cfg.height_px as usize);
        // A repeated frame carries the picture before it, noise and all.
        let (t_host, _, content) = self.view.stamp_and_content(index);
        let t_mid = self.view.t_mid_s(content);
        let (mut x0, mut y0, mut x1, mut y1) = clip_region(region, w, h);
        if sensor.jpeg_quality > 0 && x1 > x0 && y1 > y0 {
            // Whole MCUs, so a region compresses as the whole frame does.
            (x0, x1) = sensor::to_mcu_grid(x0, x1, w);
            (y0, y1) = sensor::to_mcu_grid(y0, y1, h);
        }
        let usable = frame.typ() == CV_8UC3
            && frame.is_continuous()
            && (frame.cols() as usize, frame.rows() as usize) == (w, h);
        if !usable {
            *frame = self.noiseless_background()?;
        }
        let img = frame;
        let noise: &NoiseTable = self
            .noise
            .as_ref()
            .try_into()
            .map_err(|_| VisionError::Fit("the noise table has the wrong length".into()))?;
        // Each row's light: the lamp's flicker over that row's exposure.
        let half_exposure = 0.5 * cfg.exposure_s;
        let light = |y: usize| -> f32 {
            let t0 = t_mid + self.view.row_delay(y as f64) - half_exposure;
            sensor.light(t0, cfg.exposure_s) as f32
        };
        let flickers = sensor.flicker_hz > 0.0 && sensor.flicker_depth > 0.0;
        // Each byte's noise on its own: its index in the frame hashed with
        // the frame's key (w·h·3 < 2³²: the size is checked).
        let key = frame_noise_key(self.view.seed, content);
        {
            let out = img.data_bytes_mut()?;
            let mut lit = Vec::new();
            for y in y0..y1 {
                let (q0, q1) = ((y * w + x0) * 3, (y * w + x1) * 3);
                let bg = &self.background[q0..q1];
                let bg = if flickers {
                    let g = light(y);
                    lit.clear();
                    lit.extend(bg.iter().map(|b| b * g));
                    &lit[..]
                } else {
                    bg
                };
                noisy_bytes(&mut out[q0..q1], bg, q0 as u32, key, noise);
            }
        }
        if x1 <= x0 || y1 <= y0 {
            return Ok(t_host);
        }
        // Where the ball may be over the whole readout: its box.
        let r = cfg.readout_s;
        let mut bx0 = f64::INFINITY;
        let mut bx1 = f64::NEG_INFINITY;
        let mut by0 = f64::INFINITY;
        let mut by1 = f64::NEG_INFINITY;
        let spans: Vec<f64> = if r > 0.0 {
            (0..9).map(|i| r * (i as f64 / 8.0 - 0.5)).collect()
        } else {
            vec![0.0]
        };
        for &d in &spans {
            for e in [-half_exposure, 0.0, half_exposure] {
                if let Some(s) = self.view.at(t_mid + d + e) {
                    bx0 = bx0.min(s.u_px - s.r_px - 1.0);
                    bx1 = bx1.max(s.u_px + s.r_px + 1.0);
                    // A row more each way for the charge that blooms.
                    by0 = by0.min(s.v_px - s.r_px - 2.0);
                    by1 = by1.max(s.v_px + s.r_px + 2.0);
                }
            }
        }
        // The ball's box within the rendered region (inclusive).
        let xa = bx0.floor().max(x0 as f64);
        let ya = by0.floor().max(y0 as f64);
        let xb = bx1.ceil().min(x1 as f64 - 1.0);
        let yb = by1.ceil().min(y1 as f64 - 1.0);
        if !(xb >= 0.0 && yb >= 0.0 && xa <= xb && ya <= yb) {
            return Ok(t_host);
        }
        let (xa, ya, xb, yb) = (xa as usize, ya as usize, xb as usize, yb as usize);
        let (bw, bh) = (xb - xa + 1, yb - ya + 1);
        let radiance = cfg.ball_radiance_bgr();
        // The box's values before the sensor clips: the lit background and
        // its noise, then the ball over it.
        let mut vals = vec![0f32; bw * bh * 3];
        for y in ya..=yb {
            let g = light(y);
            for x in xa..=xb {
                let q = (y * w + x) * 3;
                let o = ((y - ya) * bw + (x - xa)) * 3;
                for c in 0..3 {
                    let nz = noise[noise_index(key, (q + c) as u32)];
                    vals[o + c] = self.background[q + c] * g + nz;
                }
            }
        }
        let mut any = false;
        for y in ya..=yb {
            let (subs, n) = self
                .view
                .sub_samples(content, self.view.row_delay(y as f64));
            let yf = y as f64;
            let near: Vec<(SubSample, f64)> = subs
                .iter()
                .enumerate()
                .filter_map(|(i, s)| {
                    s.filter(|s| (yf - s.v_px).abs() <= s.r_px + 1.0)
                        .map(|s| (s, sensor.exposure_weight(i, n)))
                })
                .collect();
            if near.is_empty() {
                continue;
            }
            let (mut ua, mut ub) = (f64::INFINITY, f64::NEG_INFINITY);
            for (s, _) in &near {
                ua = ua.min(s.u_px - s.r_px - 1.0);
                ub = ub.max(s.u_px + s.r_px + 1.0);
            }
            let ua = (ua.floor().max(xa as f64)) as usize;
            let ub = ub.ceil().min(xb as f64);
            if ub < ua as f64 {
                continue;
            }
            let g = light(y);
            for x in ua..=ub as usize {
                let (mut cov, mut lit) = (0.0, 0.0);
                for (s, wt) in &near {
                    let d = (x as f64 - s.u_px).hypot(yf - s.v_px);
                    let k = disc_coverage(d, s.r_px);
                    if k > 0.0 {
                        cov += wt * k;
                        lit += wt * k * sensor.shade((yf - s.v_px) / s.r_px);
                    }
                }
                let a = (cov / n as f64) as f32;
                if a <= 0.0 {
                    continue;
                }
                any = true;
                let shade = (lit / cov) as f32;
                let q = (y * w + x) * 3;
                let o = ((y - ya) * bw + (x - xa)) * 3;
                for c in 0..3 {
                    let nz = noise[noise_index(key, (q + c) as u32)];
                    vals[o + c] =
                        self.background[q + c] * g * (1.0 - a) + radiance[c] * g * shade * a + nz;
                }
            }
        }
        if !any {
            return Ok(t_host);
        }
        sensor::bloom(&mut vals, bw, bh, sensor.blooming);
        let out = img.data_bytes_mut()?;
        for y in ya..=yb {
            for x in xa..=xb {
                let q = (y * w + x) * 3;
                let o = ((y - ya) * bw + (x - xa)) * 3;
                for c in 0..3 {
                    out[q + c] = to_u8(vals[o + c]);
                }
            }
        }
        if sensor.jpeg_quality > 0 {
            // The blocks around the ball, one block further each way,
            // within the (whole-block) region.
            let (ja, jb) = sensor::to_mcu_grid(
                xa.saturating_sub(sensor::MCU_PX),
                xb + 1 + sensor::MCU_PX,
                w,
            );
            let (ka, kb) = sensor::to_mcu_grid(
                ya.saturating_sub(sensor::MCU_PX),
                yb + 1 + sensor::MCU_PX,
                h,
            );
            let rect = (ja.max(x0), ka.max(y0), jb.min(x1), kb.min(y1));
            sensor::jpeg_round_trip(out, w, rect, sensor.jpeg_quality)?;
        }
        Ok(t_host)
    }
}

/// `region` clipped to a `w`×`h` frame: columns x0..x1, rows y0..y1
/// (empty when it lies outside).
fn clip_region(r: RectPx, w: usize, h: usize) -> (usize, usize, usize, usize) {
    let clip = |a: i32, len: usize| (a.max(0) as usize).min(len);
    let x0 = clip(r.x, w);
    let y0 = clip(r.y, h);
    let x1 = clip(r.x.saturating_add(r.width.max(0)), w).max(x0);
    let y1 = clip(r.y.saturating_add(r.height.max(0)), h).max(y0);
    (x0, y0, x1, y1)
}

impl FrameSource for SimCamera {
    fn next_frame(&mut self) -> Result<Option<Frame>, VisionError> {
        if self.next >= self.view.config.frames {
            return Ok(None);
        }
        // A frame the driver dropped never arrives: its sequence number is skipped.
        while self.next < self.view.config.frames
            && self.view.delivery(self.next).0 == Delivery::Dropped
        {
            self.next += 1;
        }
        if self.next >= self.view.config.frames {
            return Ok(None);
        }
        let index = self.next;
        let (image, t_s) = self.render(index)?;
        self.next += 1;
        Ok(Some(Frame { image, t_s, index }))
    }
    fn nominal_period_s(&self) -> Option<f64> {
        Some(self.view.period_s())
    }
    fn describe(&self) -> String {
        format!(
            "simulated camera {}×{} at {} Hz",
            self.view.config.width_px, self.view.config.height_px, self.view.config.frame_rate_hz
        )
    }
}

mod noise;
pub mod sensor;
pub use crate::sim::launches::{
    simulate_launch_pairs, simulate_launches, simulate_launches_with, SimLaunch, WorldLaunch,
};
use noise::{frame_noise_key, noise_index, noise_table, noisy_bytes, to_u8, NoiseTable};
pub use sensor::{Delivery, SensorEffects};

#[cfg(test)]
mod tests;
