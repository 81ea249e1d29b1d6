//! What a real webcam's sensor, lamp, encoder and driver do to a frame
//! that an ideal camera does not: lamp flicker integrated over each row's
//! exposure, the ball's shading, blooming, an exposure weighted unevenly
//! over its window, MJPEG with 4:2:0 chroma, dropped and repeated frames
//! and late stamps. The world's `camera.*` effects set them
//! ([`crate::sim::effects`]); all are off for an ideal camera. The rolling
//! shutter itself is the profile's `camera.readout_s`, which the host knows
//! and corrects for; these the host's models do not have.

use crate::sim::effects::Effects;
use crate::vision::VisionError;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The sensor's and driver's departures from an ideal camera (all zero:
/// none).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SensorEffects {
    /// MJPEG quality (libjpeg's 1–100), 4:2:0 chroma; 0: raw frames.
    pub jpeg_quality: u8,
    /// The lamp's flicker: frequency (twice the mains'), Hz, and depth
    /// (the light's swing about its mean, as a fraction); 0: steady light.
    pub flicker_hz: f64,
    pub flicker_depth: f64,
    /// The flicker's phase at time 0, rad.
    pub flicker_phase_rad: f64,
    /// Shares of frames the driver drops, and hands again (the previous
    /// frame's picture under the next sequence number and stamp).
    pub drop_rate: f64,
    pub duplicate_rate: f64,
    /// Share of frames stamped late, and the late stamps' mean delay, s
    /// (exponential).
    pub stamp_tail_rate: f64,
    pub stamp_tail_s: f64,
    /// The ball's lower side darker by up to this fraction (a lamp overhead).
    pub ball_shading: f64,
    /// Charge above full well spilled into the rows above and below, as a
    /// fraction of the excess each way.
    pub blooming: f64,
    /// The exposure's weight over its window: 1 − a at its start to 1 + a at its end.
    pub blur_asymmetry: f64,
}

/// What the driver does with one frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Delivery {
    /// Handed over as taken.
    Taken,
    /// Lost: its sequence number is skipped.
    Dropped,
    /// The previous frame's picture handed again under this frame's
    /// sequence number and stamp.
    Repeated,
}

/// Keys the driver's draws (drops, repeats, late stamps) apart from the
/// sensor noise and the stamps' jitter.
const DELIVERY_KEY: u64 = 0x6472_6976_6572;

impl SensorEffects {
    /// The world's `camera.*` effects (all nominal: none).
    pub fn from_effects(e: &Effects) -> Self {
        let flicker_drawn = e.get("camera.flicker_hz");
        // 50 or 60 Hz mains: the lamp flickers at 100 or 120 Hz.
        let flicker_hz = match flicker_drawn {
            f if f <= 0.0 => 0.0,
            f if f < 110.0 => 100.0,
            _ => 120.0,
        };
        let flicker_phase_rad = if flicker_hz > 0.0 {
            crate::sim::effects::keyed_rng(e.seed(), "camera:flicker_phase")
                .random_range(0.0..std::f64::consts::TAU)
        } else {
            0.0
        };
        Self {
            jpeg_quality: e.get("camera.jpeg_quality").round().clamp(0.0, 100.0) as u8,
            flicker_hz,
            flicker_depth: e.get("camera.flicker_depth"),
            flicker_phase_rad,
            drop_rate: e.get("camera.frame_drop_rate"),
            duplicate_rate: e.get("camera.frame_duplicate_rate"),
            stamp_tail_rate: e.get("camera.stamp_tail_rate"),
            stamp_tail_s: e.get("camera.stamp_tail_s"),
            ball_shading: e.get("camera.ball_shading"),
            blooming: e.get("camera.blooming"),
            blur_asymmetry: e.get("camera.blur_asymmetry"),
        }
    }

    /// Refuse values no camera could have, naming the effect.
    pub fn check(&self) -> Result<(), VisionError> {
        let bad =
            |field: &'static str, message: String| Err(VisionError::Config { field, message });
        for (field, v, hi) in [
            ("camera.flicker_hz", self.flicker_hz, 10_000.0),
            ("camera.flicker_depth", self.flicker_depth, 1.0),
            ("camera.frame_drop_rate", self.drop_rate, 0.5),
            ("camera.frame_duplicate_rate", self.duplicate_rate, 0.5),
            ("camera.stamp_tail_rate", self.stamp_tail_rate, 1.0),
            ("camera.stamp_tail_s", self.stamp_tail_s, 1.0),
            ("camera.ball_shading", self.ball_shading, 1.0),
            ("camera.blooming", self.blooming, 0.5),
            ("camera.blur_asymmetry", self.blur_asymmetry, 1.0),
        ] {
            if !(v.is_finite() && (0.0..=hi).contains(&v)) {
                return bad(field, format!("must be in [0, {hi}], got {v}"));
            }
        }
        if !self.flicker_phase_rad.is_finite() {
            return bad("camera.flicker_hz", "its phase must be finite".into());
        }
        if self.jpeg_quality > 100 {
            return bad(
                "camera.jpeg_quality",
                format!("must be 0 (raw) or 1-100, got {}", self.jpeg_quality),
            );
        }
        Ok(())
    }

    /// The lamp's light, as a multiple of its mean, averaged over an
    /// exposure from `t0_s` lasting `exposure_s`.
    pub fn light(&self, t0_s: f64, exposure_s: f64) -> f64 {
        if self.flicker_hz <= 0.0 || self.flicker_depth == 0.0 {
            return 1.0;
        }
        let w = std::f64::consts::TAU * self.flicker_hz;
        let p = self.flicker_phase_rad;
        let swing = if exposure_s > 0.0 {
            ((w * t0_s + p).cos() - (w * (t0_s + exposure_s) + p).cos()) / (w * exposure_s)
        } else {
            (w * t0_s + p).sin()
        };
        1.0 + self.flicker_depth * swing
    }

    /// What the driver did with frame `index` of a camera seeded `seed`,
    /// and how late its stamp is, s (0 unless the stamp's tail caught it).
    pub fn delivery(&self, seed: u64, index: u64) -> (Delivery, f64) {
        if self.drop_rate == 0.0 && self.duplicate_rate == 0.0 && self.stamp_tail_rate == 0.0 {
            return (Delivery::Taken, 0.0);
        }
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ DELIVERY_KEY);
        rng.set_stream(index);
        let u: f64 = rng.random();
        let what = if u < self.drop_rate {
            Delivery::Dropped
        } else if u < self.drop_rate + self.duplicate_rate && index > 0 {
            Delivery::Repeated
        } else {
            Delivery::Taken
        };
        let late = if rng.random::<f64>() < self.stamp_tail_rate {
            // Exponential with the tail's mean.
            -self.stamp_tail_s * (1.0 - rng.random::<f64>()).ln()
        } else {
            0.0
        };
        (what, late)
    }

    /// The weight of sub-sample `i` of `n` over the exposure (mean 1).
    pub fn exposure_weight(&self, i: usize, n: usize) -> f64 {
        if n < 2 || self.blur_asymmetry == 0.0 {
            return 1.0;
        }
        1.0 + self.blur_asymmetry * (2.0 * (i as f64 + 0.5) / n as f64 - 1.0)
    }

    /// The ball's brightness at `dy` of its radius below its centre
    /// (−1 its top, +1 its bottom), as a multiple of its full brightness.
    pub fn shade(&self, dy: f64) -> f64 {
        if self.ball_shading == 0.0 {
            return 1.0;
        }
        1.0 - self.ball_shading * 0.5 * (dy.clamp(-1.0, 1.0) + 1.0)
    }
}

/// Spill the charge above full well (255) into the rows above and below:
/// `fraction` of each value's excess each way, within a `w`×`h` box of
/// BGR values (row-major). The values are not clipped here.
pub fn bloom(values: &mut [f32], w: usize, h: usize, fraction: f64) {
    if fraction == 0.0 || w == 0 || h == 0 {
        return;
    }
    let f = fraction as f32;
    let src = values.to_vec();
    for y in 0..h {
        for x in 0..w {
            for c in 0..3 {
                let excess = src[(y * w + x) * 3 + c] - 255.0;
                if excess <= 0.0 {
                    continue;
                }
                if y > 0 {
                    values[((y - 1) * w + x) * 3 + c] += f * excess;
                }
                if y + 1 < h {
                    values[((y + 1) * w + x) * 3 + c] += f * excess;
                }
            }
        }
    }
}

/// Blocks of this many pixels make one JPEG MCU with 4:2:0 chroma.
pub const MCU_PX: usize = 16;

/// Compress and decompress the rectangle (`x0..x1`, `y0..y1`) of a
/// `w`-wide BGR frame in place, as a webcam's MJPEG encoder at `quality`
/// with 4:2:0 chroma would leave it. The rectangle should lie on the
/// 16-pixel MCU grid: each MCU is coded on its own, so such a rectangle
/// comes out as it would from the whole frame (but for the decoder's
/// chroma smoothing across its outer edge).
pub fn jpeg_round_trip(
    frame: &mut [u8],
    w: usize,
    (x0, y0, x1, y1): (usize, usize, usize, usize),
    quality: u8,
) -> Result<(), VisionError> {
    if quality == 0 || x1 <= x0 || y1 <= y0 {
        return Ok(());
    }
    let (cw, ch) = (x1 - x0, y1 - y0);
    let mut crop = Vec::with_capacity(cw * ch * 3);
    for y in y0..y1 {
        crop.extend_from_slice(&frame[(y * w + x0) * 3..(y * w + x1) * 3]);
    }
    let fail = |e: String| VisionError::Config {
        field: "camera.jpeg_quality",
        message: format!("the simulated MJPEG encoder failed: {e}"),
    };
    let mut coded = Vec::new();
    let mut enc = jpeg_encoder::Encoder::new(&mut coded, quality.clamp(1, 100));
    enc.set_sampling_factor(jpeg_encoder::SamplingFactor::R_4_2_0);
    enc.encode(
        &crop,
        u16::try_from(cw).map_err(|e| fail(e.to_string()))?,
        u16::try_from(ch).map_err(|e| fail(e.to_string()))?,
        jpeg_encoder::ColorType::Bgr,
    )
    .map_err(|e| fail(e.to_string()))?;
    let rgb = jpeg_decoder::Decoder::new(&coded[..])
        .decode()
        .map_err(|e| fail(e.to_string()))?;
    if rgb.len() != crop.len() {
        return Err(fail(format!(
            "{} bytes decoded for {} taken",
            rgb.len(),
            crop.len()
        )));
    }
    for (row, y) in rgb.chunks_exact(cw * 3).zip(y0..y1) {
        let out = &mut frame[(y * w + x0) * 3..(y * w + x1) * 3];
        for (o, px) in out.chunks_exact_mut(3).zip(row.chunks_exact(3)) {
            o.copy_from_slice(&[px[2], px[1], px[0]]);
        }
    }
    Ok(())
}

/// `[a, b)` widened outwards to the MCU grid, within `[0, len)`.
pub fn to_mcu_grid(a: usize, b: usize, len: usize) -> (usize, usize) {
    let a = a / MCU_PX * MCU_PX;
    let b = b.div_ceil(MCU_PX) * MCU_PX;
    (a.min(len), b.min(len))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flicker_averages_over_the_exposure_and_steady_light_is_one() {
        let none = SensorEffects::default();
        assert_eq!(none.light(0.3, 0.008), 1.0);
        let f = SensorEffects {
            flicker_hz: 100.0,
            flicker_depth: 0.3,
            ..Default::default()
        };
        // A whole flicker period averages out.
        assert!((f.light(0.1234, 0.01) - 1.0).abs() < 1e-12);
        // An instant sees the full swing; 8 ms of 10 sees under a quarter of it.
        let inst: Vec<f64> = (0..400).map(|i| f.light(i as f64 * 2.5e-5, 0.0)).collect();
        let max = inst.iter().cloned().fold(f64::MIN, f64::max);
        assert!((max - 1.3).abs() < 1e-3, "{max}");
        let long: Vec<f64> = (0..400)
            .map(|i| f.light(i as f64 * 2.5e-5, 0.008))
            .collect();
        let max = long.iter().cloned().fold(f64::MIN, f64::max);
        let expect = 0.3 * (0.8 * std::f64::consts::PI).sin() / (0.8 * std::f64::consts::PI);
        assert!((max - 1.0 - expect).abs() < 1e-3, "{max} {expect}");
    }

    #[test]
    fn drops_repeats_and_late_stamps_come_at_their_rates() {
        let e = SensorEffects {
            drop_rate: 0.02,
            duplicate_rate: 0.01,
            stamp_tail_rate: 0.05,
            stamp_tail_s: 0.01,
            ..Default::default()
        };
        let n = 100_000;
        let (mut drops, mut reps, mut late, mut sum) = (0, 0, 0, 0.0);
        for i in 0..n {
            let (d, l) = e.delivery(7, i);
            drops += usize::from(d == Delivery::Dropped);
            reps += usize::from(d == Delivery::Repeated);
            if l > 0.0 {
                late += 1;
                sum += l;
            }
            assert!(l >= 0.0);
        }
        let share = |k: usize| k as f64 / n as f64;
        assert!((share(drops) - 0.02).abs() < 0.002, "{drops}");
        assert!((share(reps) - 0.01).abs() < 0.0015, "{reps}");
        assert!((share(late) - 0.05).abs() < 0.003, "{late}");
        assert!((sum / late as f64 - 0.01).abs() < 0.001);
        // The same camera seed gives the same frames their fates.
        assert_eq!(e.delivery(7, 123), e.delivery(7, 123));
        assert_eq!(
            SensorEffects::default().delivery(7, 5),
            (Delivery::Taken, 0.0)
        );
    }

    #[test]
    fn bloom_spills_only_the_excess_up_and_down() {
        // A 1-wide, 3-tall box: the middle pixel 355 (100 over), the others dark.
        let mut v = vec![10.0f32, 10.0, 10.0, 355.0, 355.0, 100.0, 10.0, 10.0, 10.0];
        bloom(&mut v, 1, 3, 0.1);
        assert_eq!(&v[0..3], &[20.0, 20.0, 10.0]);
        assert_eq!(&v[3..6], &[355.0, 355.0, 100.0]);
        assert_eq!(&v[6..9], &[20.0, 20.0, 10.0]);
    }

    #[test]
    fn jpeg_keeps_a_flat_block_and_rings_at_a_hard_edge() {
        let (w, h) = (32usize, 32usize);
        let mut frame = vec![0u8; w * h * 3];
        // A bright square on black, off the block grid.
        for y in 9..21 {
            for x in 11..23 {
                frame[(y * w + x) * 3..(y * w + x) * 3 + 3].copy_from_slice(&[250, 250, 250]);
            }
        }
        let before = frame.clone();
        jpeg_round_trip(&mut frame, w, (0, 0, w, h), 70).unwrap();
        let changed = frame.iter().zip(&before).filter(|(a, b)| a != b).count();
        assert!(changed > 50, "{changed}");
        // The square's middle stays bright, the far corner dark.
        assert!(frame[(15 * w + 17) * 3] > 200);
        assert!(frame[(31 * w + 31) * 3] < 20);
        // Quality 0 is the raw frame.
        let mut raw = before.clone();
        jpeg_round_trip(&mut raw, w, (0, 0, w, h), 0).unwrap();
        assert_eq!(raw, before);
        assert_eq!(to_mcu_grid(17, 40, 640), (16, 48));
        assert_eq!(to_mcu_grid(630, 641, 640), (624, 640));
    }

    #[test]
    fn shading_darkens_the_lower_side_and_the_weights_average_one() {
        let s = SensorEffects {
            ball_shading: 0.4,
            blur_asymmetry: 0.3,
            ..Default::default()
        };
        assert_eq!(s.shade(-1.0), 1.0);
        assert!((s.shade(1.0) - 0.6).abs() < 1e-12);
        let mean = (0..10).map(|i| s.exposure_weight(i, 10)).sum::<f64>() / 10.0;
        assert!((mean - 1.0).abs() < 1e-12);
        assert!(s.exposure_weight(9, 10) > s.exposure_weight(0, 10));
    }
}
