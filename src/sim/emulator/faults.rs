//! Faults injected on the link: a cut cable and seeded frame drops and
//! byte corruption.

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use std::time::Instant;

/// Is the cable in? Shared by the three threads.
pub(super) struct LinkCut {
    pub(super) start: Option<Instant>,
    pub(super) end: Option<Instant>,
}

impl LinkCut {
    pub(super) fn cut_at(&self, t: Instant) -> bool {
        match self.start {
            Some(s) if t >= s => self.end.is_none_or(|e| t < e),
            _ => false,
        }
    }
}

pub(super) struct Injector {
    pub(super) rng: ChaCha8Rng,
    pub(super) drop_rate: f64,
    pub(super) corrupt_rate: f64,
    pub(super) dropped: u64,
    pub(super) corrupted: u64,
}

impl Injector {
    /// Apply the faults to one encoded frame; None if it is lost.
    pub(super) fn apply(&mut self, mut frame: Vec<u8>) -> Option<Vec<u8>> {
        if self.drop_rate > 0.0 && self.rng.random_bool(self.drop_rate) {
            self.dropped += 1;
            return None;
        }
        if self.corrupt_rate > 0.0 && self.rng.random_bool(self.corrupt_rate) && frame.len() > 1 {
            // One byte of the frame (never its delimiter) hit by noise.
            let i = self.rng.random_range(0..frame.len() - 1);
            let x: u8 = self.rng.random_range(1..=255);
            frame[i] ^= x;
            self.corrupted += 1;
        }
        Some(frame)
    }
}
