//! The device clock: the loop's sample times on the board's own epoch.

use crate::rig::link::monotonic_us;
use std::time::{Duration, Instant};

/// The device clock: µs since an epoch tied to the loop's sample times.
pub(super) struct DeviceClock {
    pub(super) epoch: Instant,
    pub(super) observed: bool,
}

impl DeviceClock {
    pub(super) fn us_at(&self, t: Instant) -> u64 {
        t.saturating_duration_since(self.epoch).as_micros() as u64
    }
    pub(super) fn now_us(&self) -> u64 {
        self.us_at(Instant::now())
    }
    /// A batch whose last sample is `t_us` arrived at `at`: the epoch is no
    /// later than `at − t_us`.
    pub(super) fn observe(&mut self, t_us: u64, at: Instant) {
        if let Some(e) = at.checked_sub(Duration::from_micros(t_us)) {
            if e < self.epoch || !self.observed {
                self.epoch = e;
                self.observed = true;
            }
        }
    }
    /// The epoch on CLOCK_MONOTONIC, µs.
    pub(super) fn epoch_monotonic_us(&self) -> u64 {
        monotonic_us().saturating_sub(self.epoch.elapsed().as_micros() as u64)
    }
}
