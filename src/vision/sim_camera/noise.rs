//! The sensor noise's quantile table, shared between cameras.

use super::NOISE_TABLE_BITS;
use crate::vision::VisionError;
use std::sync::Arc;

/// The quantiles of N(0, `sigma`) a uniform 16-bit index picks from,
/// computed once per σ (65 536 inverse CDFs took ~7 ms, paid by every
/// camera of every launch of a Monte-Carlo run) and shared.
pub(super) fn noise_table(sigma: f64) -> Result<Arc<[f32]>, VisionError> {
    use std::sync::{Mutex, OnceLock};
    type Tables = Mutex<Vec<(u64, Arc<[f32]>)>>;
    static TABLES: OnceLock<Tables> = OnceLock::new();
    let tables = TABLES.get_or_init(|| Mutex::new(Vec::new()));
    let key = sigma.to_bits();
    if let Some((_, t)) = tables
        .lock()
        .map_err(|_| VisionError::Fit("the noise table cache was poisoned".into()))?
        .iter()
        .find(|(k, _)| *k == key)
    {
        return Ok(t.clone());
    }
    let n = 1usize << NOISE_TABLE_BITS;
    let table: Arc<[f32]> = if sigma > 0.0 {
        let normal =
            statrs::distribution::Normal::new(0.0, sigma).map_err(|e| VisionError::Config {
                field: "camera.noise_sigma",
                message: e.to_string(),
            })?;
        use statrs::distribution::ContinuousCDF;
        (0..n)
            .map(|i| normal.inverse_cdf((i as f64 + 0.5) / n as f64) as f32)
            .collect()
    } else {
        vec![0.0; n].into()
    };
    let mut t = tables
        .lock()
        .map_err(|_| VisionError::Fit("the noise table cache was poisoned".into()))?;
    // A handful of σ at most in one process (the profile's and the
    // scene changes a test renders).
    if t.len() >= 16 {
        t.remove(0);
    }
    t.push((key, table.clone()));
    Ok(table)
}

/// SplitMix64's increment (2⁶⁴/φ, odd).
const GAMMA: u64 = 0x9E37_79B9_7F4A_7C15;

/// SplitMix64's output function (Stafford's "mix13"): a bijection of u64
/// whose every output bit depends on every input bit.
#[inline(always)]
fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The key of frame `index`'s sensor noise for a camera seeded `seed`.
pub(super) fn frame_noise_key(seed: u64, index: u64) -> u64 {
    // A domain tag so the key is not the seed's other uses.
    let camera = mix64(seed ^ 0x6E6F_6973_655F_6B65);
    mix64(camera.wrapping_add(index.wrapping_add(1).wrapping_mul(GAMMA)))
}

/// 64 random bits for pixel `pixel` (row-major index) of the frame whose
/// noise key is `key`: the `pixel`-th output of SplitMix64 started at
/// `key`, a counter-based generator — any pixel's noise is computed on its
/// own, the same whichever other pixels are rendered. Three 16-bit fields
/// index the quantile table, one per channel.
#[inline(always)]
pub(super) fn pixel_noise_bits(key: u64, pixel: u64) -> u64 {
    mix64(key.wrapping_add(pixel.wrapping_add(1).wrapping_mul(GAMMA)))
}
