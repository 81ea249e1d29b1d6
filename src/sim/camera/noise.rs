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
fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The key of one frame's sensor noise: two 32-bit halves.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct NoiseKey {
    k1: u32,
    k2: u32,
}

/// The key of frame `index`'s sensor noise for a camera seeded `seed`.
pub(super) fn frame_noise_key(seed: u64, index: u64) -> NoiseKey {
    // A domain tag so the key is not the seed's other uses.
    let camera = mix64(seed ^ 0x6E6F_6973_655F_6B65);
    let k = mix64(camera.wrapping_add(index.wrapping_add(1).wrapping_mul(GAMMA)));
    NoiseKey {
        k1: k as u32,
        k2: (k >> 32) as u32,
    }
}

/// Wellons' "lowbias32" integer hash: a bijection of u32 with very low bias.
#[inline(always)]
fn lowbias32(mut x: u32) -> u32 {
    x ^= x >> 16;
    x = x.wrapping_mul(0x7FEB_352D);
    x ^= x >> 15;
    x = x.wrapping_mul(0x846C_A68B);
    x ^ (x >> 16)
}

/// The quantile-table index of byte `q` (row-major, B, G, R interleaved)
/// of the frame keyed `key`: a counter-based generator (the byte's index
/// hashed with the frame's key, twice, so the key is 64 bits), so any
/// byte's noise is computed on its own, the same whichever other bytes
/// are rendered.
#[inline(always)]
pub(super) fn noise_index(key: NoiseKey, q: u32) -> usize {
    (lowbias32(lowbias32(q ^ key.k1) ^ key.k2) >> 16) as usize
}

/// A quantile table of the size [`noise_index`] indexes.
pub(super) type NoiseTable = [f32; 1 << NOISE_TABLE_BITS];

/// A grey level to a pixel byte, rounded to the nearest and clipped at 0
/// and 255 (NaN reads 0). Adding ½ and truncating, rather than `round()`:
/// the per-pixel libm call was a fifth of a frame's rendering time.
#[inline(always)]
pub(super) fn to_u8(v: f32) -> u8 {
    (v.clamp(0.0, 255.0) + 0.5) as u8
}

/// Bytes `q0..q0 + out.len()` of a frame: `bg` (the background of those
/// bytes) plus each byte's noise, rounded and clipped to bytes.
pub(super) fn noisy_bytes(out: &mut [u8], bg: &[f32], q0: u32, key: NoiseKey, table: &NoiseTable) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2 (checked just above).
            unsafe { avx2::noisy_bytes(out, bg, q0, key, table) };
            return;
        }
    }
    noisy_bytes_scalar(out, bg, q0, key, table);
}

fn noisy_bytes_scalar(out: &mut [u8], bg: &[f32], q0: u32, key: NoiseKey, table: &NoiseTable) {
    for ((o, &b), q) in out.iter_mut().zip(bg).zip(q0..) {
        *o = to_u8(b + table[noise_index(key, q)]);
    }
}

/// Eight bytes at a time: the same hash, table and rounding as the scalar
/// path, so a frame is the same byte for byte on any CPU.
#[cfg(target_arch = "x86_64")]
mod avx2 {
    use super::{noisy_bytes_scalar, NoiseKey, NoiseTable};
    use std::arch::x86_64::*;

    #[inline(always)]
    unsafe fn lowbias32(x: __m256i) -> __m256i {
        let x = _mm256_xor_si256(x, _mm256_srli_epi32(x, 16));
        let x = _mm256_mullo_epi32(x, _mm256_set1_epi32(0x7FEB_352D));
        let x = _mm256_xor_si256(x, _mm256_srli_epi32(x, 15));
        let x = _mm256_mullo_epi32(x, _mm256_set1_epi32(0x846C_A68Bu32 as i32));
        _mm256_xor_si256(x, _mm256_srli_epi32(x, 16))
    }

    /// As [`super::noisy_bytes_scalar`].
    ///
    /// # Safety
    /// The CPU must support AVX2.
    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn noisy_bytes(
        out: &mut [u8],
        bg: &[f32],
        q0: u32,
        key: NoiseKey,
        table: &NoiseTable,
    ) {
        let n = out.len().min(bg.len());
        let lanes = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
        let (k1, k2) = (
            _mm256_set1_epi32(key.k1 as i32),
            _mm256_set1_epi32(key.k2 as i32),
        );
        let (zero, top, half) = (
            _mm256_setzero_ps(),
            _mm256_set1_ps(255.0),
            _mm256_set1_ps(0.5),
        );
        let mut k = 0;
        while k + 8 <= n {
            let q = _mm256_add_epi32(_mm256_set1_epi32(q0.wrapping_add(k as u32) as i32), lanes);
            let h = lowbias32(_mm256_xor_si256(lowbias32(_mm256_xor_si256(q, k1)), k2));
            let idx = _mm256_srli_epi32(h, 16);
            // Eight scalar loads: faster than a gather on some CPUs.
            let mut ix = [0u32; 8];
            _mm256_storeu_si256(ix.as_mut_ptr().cast(), idx);
            let nz = ix.map(|i| table[(i & 0xFFFF) as usize]);
            let noise = _mm256_loadu_ps(nz.as_ptr());
            // SAFETY: k + 8 ≤ n ≤ bg.len().
            let b = _mm256_loadu_ps(bg.as_ptr().add(k));
            // clamp(0, 255) + ½, truncated: to_u8 (max returns 0 for NaN).
            let v = _mm256_add_ps(
                _mm256_min_ps(_mm256_max_ps(_mm256_add_ps(b, noise), zero), top),
                half,
            );
            let i = _mm256_cvttps_epi32(v);
            // 0..=255 already: pack to u16 then u8 (each 128-bit half holds four).
            let w = _mm256_packus_epi32(i, i);
            let bytes = _mm256_packus_epi16(w, w);
            let lo = _mm_cvtsi128_si32(_mm256_castsi256_si128(bytes)) as u32;
            let hi = _mm_cvtsi128_si32(_mm256_extracti128_si256::<1>(bytes)) as u32;
            let eight = (u64::from(hi) << 32 | u64::from(lo)).to_le_bytes();
            out[k..k + 8].copy_from_slice(&eight);
            k += 8;
        }
        noisy_bytes_scalar(
            &mut out[k..n],
            &bg[k..n],
            q0.wrapping_add(k as u32),
            key,
            table,
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_vector_path_gives_the_scalar_paths_bytes() {
        let table = noise_table(4.0).unwrap();
        let table: &NoiseTable = table.as_ref().try_into().unwrap();
        // Levels across and beyond the byte range, and a NaN.
        let bg: Vec<f32> = (0..1000)
            .map(|i| match i % 97 {
                13 => f32::NAN,
                k => (k as f32 - 20.0) * 3.1,
            })
            .collect();
        for (seed, index) in [(1u64, 0u64), (7, 12), (u64::MAX, 1 << 40)] {
            let key = frame_noise_key(seed, index);
            for (start, len) in [(0usize, 1000usize), (3, 7), (5, 100), (1, 0), (17, 983)] {
                let q0 = 1_000_003 + start as u32;
                let bg = &bg[start..start + len];
                let mut fast = vec![0u8; len];
                let mut slow = vec![1u8; len];
                noisy_bytes(&mut fast, bg, q0, key, table);
                noisy_bytes_scalar(&mut slow, bg, q0, key, table);
                assert_eq!(fast, slow, "seed {seed} frame {index} bytes {start}+{len}");
            }
        }
        // Each byte's noise is its own: a run split in two gives the same.
        let key = frame_noise_key(3, 4);
        let mut whole = vec![0u8; 1000];
        noisy_bytes(&mut whole, &bg, 0, key, table);
        let mut parts = vec![0u8; 1000];
        let (a, b) = parts.split_at_mut(333);
        noisy_bytes(a, &bg[..333], 0, key, table);
        noisy_bytes(b, &bg[333..], 333, key, table);
        assert_eq!(whole, parts);
    }
}
