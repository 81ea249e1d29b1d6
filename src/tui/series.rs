//! Live time series for the console's charts: struct-of-arrays ring buffers
//! (one `VecDeque` per channel, sharing one time column) with a retention
//! window, and min/max decimation so a chart draws a few hundred points
//! whatever the window holds without hiding spikes.

use crate::rig::Sample;
use std::collections::VecDeque;

/// The channels kept per axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Channel {
    /// Encoder position, rad.
    Position,
    /// The reference position, rad.
    ReferencePosition,
    /// Velocity differenced from the encoder, rad/s (coarse: one count per
    /// period is 1.53 rad/s at 1 kHz).
    VelocityMeasured,
    /// The servo loop's velocity estimate, rad/s.
    VelocityEstimated,
    /// The reference velocity, rad/s.
    VelocityReference,
    /// Commanded torque, N·m.
    Torque,
}

impl Channel {
    pub const COUNT: usize = 6;
    pub fn index(self) -> usize {
        self as usize
    }
}

/// Encoder records of both axes, newest last.
#[derive(Debug, Clone)]
pub struct AxisSeries {
    retention_s: f64,
    max_len: usize,
    t_s: VecDeque<f64>,
    /// `data[axis][channel]`.
    data: [[VecDeque<f32>; Channel::COUNT]; 2],
    last_position_rad: [Option<(f64, f64)>; 2],
    /// Coarser copies (min and max per block) for long windows.
    levels: Vec<Level>,
}

/// Per-block minimum and maximum of every channel, blocks `block_s` long and
/// aligned to multiples of it: a wide window draws from these instead of
/// every sample.
/// Running (min, max) of every channel of both axes.
type Extremes = [[(f32, f32); Channel::COUNT]; 2];

#[derive(Debug, Clone)]
struct Level {
    block_s: f64,
    /// Block start times.
    t_s: VecDeque<f64>,
    lo: [[VecDeque<f32>; Channel::COUNT]; 2],
    hi: [[VecDeque<f32>; Channel::COUNT]; 2],
    /// The block being filled: its index and running extremes.
    open: Option<(i64, Extremes)>,
}

impl Level {
    fn new(block_s: f64) -> Self {
        Self {
            block_s,
            t_s: VecDeque::new(),
            lo: Default::default(),
            hi: Default::default(),
            open: None,
        }
    }

    fn push(&mut self, t_s: f64, values: &[[f32; Channel::COUNT]; 2]) {
        let k = (t_s / self.block_s).floor() as i64;
        match &mut self.open {
            Some((open_k, acc)) if *open_k == k => {
                for (a, vals) in acc.iter_mut().zip(values) {
                    for (slot, v) in a.iter_mut().zip(vals) {
                        slot.0 = slot.0.min(*v);
                        slot.1 = slot.1.max(*v);
                    }
                }
            }
            _ => {
                self.close();
                let mut acc = [[(0.0f32, 0.0f32); Channel::COUNT]; 2];
                for (a, vals) in acc.iter_mut().zip(values) {
                    for (slot, v) in a.iter_mut().zip(vals) {
                        *slot = (*v, *v);
                    }
                }
                self.open = Some((k, acc));
            }
        }
    }

    fn close(&mut self) {
        if let Some((k, acc)) = self.open.take() {
            self.t_s.push_back(k as f64 * self.block_s);
            for ((lo, hi), a) in self.lo.iter_mut().zip(self.hi.iter_mut()).zip(acc.iter()) {
                for ((l, h), (min, max)) in lo.iter_mut().zip(hi.iter_mut()).zip(a.iter()) {
                    l.push_back(*min);
                    h.push_back(*max);
                }
            }
        }
    }

    fn pop_before(&mut self, t_s: f64) {
        while self.t_s.front().is_some_and(|t| *t + self.block_s < t_s) {
            self.t_s.pop_front();
            for col in self.lo.iter_mut().chain(self.hi.iter_mut()).flatten() {
                col.pop_front();
            }
        }
    }

    fn clear(&mut self) {
        *self = Level::new(self.block_s);
    }
}

impl AxisSeries {
    /// Keep `retention_s` seconds, and never more than `max_len` records.
    pub fn new(retention_s: f64, max_len: usize) -> Self {
        Self {
            retention_s: if retention_s.is_finite() && retention_s > 0.0 {
                retention_s
            } else {
                1.0
            },
            max_len: max_len.max(2),
            t_s: VecDeque::new(),
            data: Default::default(),
            last_position_rad: [None, None],
            levels: vec![Level::new(0.01), Level::new(0.1)],
        }
    }

    pub fn len(&self) -> usize {
        self.t_s.len()
    }

    pub fn is_empty(&self) -> bool {
        self.t_s.is_empty()
    }

    pub fn retention_s(&self) -> f64 {
        self.retention_s
    }

    /// The newest record's time.
    pub fn latest_t_s(&self) -> Option<f64> {
        self.t_s.back().copied()
    }

    /// The newest value of a channel.
    pub fn latest(&self, axis: usize, ch: Channel) -> Option<f64> {
        self.data
            .get(axis)
            .and_then(|a| a[ch.index()].back())
            .map(|v| *v as f64)
    }

    /// Append one servo period's record (out-of-order records are dropped).
    pub fn push(&mut self, s: &Sample) {
        if !s.t_s.is_finite() {
            return;
        }
        if let Some(last) = self.t_s.back() {
            if s.t_s <= *last {
                if s.t_s < *last - self.retention_s {
                    // The rig's clock restarted: start over.
                    self.clear();
                } else {
                    return;
                }
            }
        }
        self.t_s.push_back(s.t_s);
        let mut all = [[0f32; Channel::COUNT]; 2];
        for (axis, vals) in all.iter_mut().enumerate() {
            let measured_velocity = match self.last_position_rad[axis] {
                Some((t0, p0)) if s.t_s > t0 => (s.position_rad[axis] - p0) / (s.t_s - t0),
                _ => s.velocity_est_rad_s[axis],
            };
            self.last_position_rad[axis] = Some((s.t_s, s.position_rad[axis]));
            let values = [
                s.position_rad[axis],
                s.reference_rad[axis],
                measured_velocity,
                s.velocity_est_rad_s[axis],
                s.reference_velocity_rad_s[axis],
                s.torque_nm[axis],
            ];
            for (ch, v) in values.iter().enumerate() {
                vals[ch] = *v as f32;
                self.data[axis][ch].push_back(*v as f32);
            }
        }
        for level in &mut self.levels {
            level.push(s.t_s, &all);
        }
        self.trim();
    }

    fn trim(&mut self) {
        let Some(newest) = self.t_s.back().copied() else {
            return;
        };
        while let Some(oldest) = self.t_s.front().copied() {
            if newest - oldest > self.retention_s || self.t_s.len() > self.max_len {
                self.t_s.pop_front();
                for axis in &mut self.data {
                    for ch in axis.iter_mut() {
                        ch.pop_front();
                    }
                }
            } else {
                break;
            }
        }
        if let Some(oldest) = self.t_s.front().copied() {
            for level in &mut self.levels {
                level.pop_before(oldest);
            }
        }
    }

    pub fn clear(&mut self) {
        for level in &mut self.levels {
            level.clear();
        }
        self.t_s.clear();
        for axis in &mut self.data {
            for ch in axis.iter_mut() {
                ch.clear();
            }
        }
        self.last_position_rad = [None, None];
    }

    /// The last record at or before `t_s` (a zero-order hold's sample).
    pub fn index_at_or_before(&self, t_s: f64) -> Option<usize> {
        self.t_s.partition_point(|t| *t <= t_s).checked_sub(1)
    }

    /// The time of record `i`.
    pub fn time(&self, i: usize) -> Option<f64> {
        self.t_s.get(i).copied()
    }

    /// The value of `ch` on `axis` at record `i`.
    pub fn value(&self, axis: usize, ch: Channel, i: usize) -> Option<f64> {
        self.data.get(axis)?[ch.index()].get(i).map(|v| *v as f64)
    }

    /// Index range of records with `t0_s <= t <= t1_s`.
    fn range(&self, t0_s: f64, t1_s: f64) -> std::ops::Range<usize> {
        let a = self.t_s.partition_point(|t| *t < t0_s);
        let b = self.t_s.partition_point(|t| *t <= t1_s);
        a..b.max(a)
    }

    /// Points of `ch` on `axis` within `[t0_s, t1_s]`, decimated to at most
    /// about `2 * buckets` points: each bucket keeps its minimum and maximum,
    /// in time order. Buckets are fixed in absolute time, so a scrolling
    /// chart's envelope does not shimmer from frame to frame.
    pub fn decimated(
        &self,
        axis: usize,
        ch: Channel,
        t0_s: f64,
        t1_s: f64,
        buckets: usize,
    ) -> Vec<(f64, f64)> {
        let Some(col) = self.data.get(axis).map(|a| &a[ch.index()]) else {
            return Vec::new();
        };
        let bucket_s = (t1_s - t0_s) / buckets.max(1) as f64;
        // The coarsest level whose blocks are at most half a bucket; the
        // newest (still open) block comes from the raw samples.
        if let Some(level) = self
            .levels
            .iter()
            .rev()
            .find(|l| 2.0 * l.block_s <= bucket_s && !l.t_s.is_empty())
        {
            let a = level.t_s.partition_point(|t| *t < t0_s);
            let b = level.t_s.partition_point(|t| *t <= t1_s).max(a);
            let (lo, hi) = (&level.lo[axis][ch.index()], &level.hi[axis][ch.index()]);
            let half = 0.5 * level.block_s;
            let closed_until = level.t_s.get(b.wrapping_sub(1)).map(|t| t + level.block_s);
            let blocks = level
                .t_s
                .range(a..b)
                .zip(lo.range(a..b).zip(hi.range(a..b)))
                .flat_map(|(t, (l, h))| [(t + half, *l as f64), (t + half, *h as f64)]);
            let raw_from = closed_until.unwrap_or(t0_s).max(t0_s);
            let r = self.range(raw_from, t1_s);
            let raw = self
                .t_s
                .range(r.clone())
                .zip(col.range(r))
                .filter(move |(t, _)| closed_until.is_none_or(|c| **t >= c))
                .map(|(t, v)| (*t, *v as f64));
            return decimate_min_max(blocks.chain(raw), bucket_s);
        }
        let r = self.range(t0_s, t1_s);
        let points = self
            .t_s
            .range(r.clone())
            .zip(col.range(r))
            .map(|(t, v)| (*t, *v as f64));
        decimate_min_max(points, bucket_s)
    }

    /// Minimum and maximum of `ch` on `axis` within `[t0_s, t1_s]`.
    pub fn bounds(&self, axis: usize, ch: Channel, t0_s: f64, t1_s: f64) -> Option<(f64, f64)> {
        let col = &self.data.get(axis)?[ch.index()];
        let r = self.range(t0_s, t1_s);
        crate::export::decimate::finite_range(r.map(|i| col[i] as f64))
    }
}

impl AxisSeries {
    /// Every record within `[t0_s, t1_s]` (for exports): the times, and
    /// `values[axis][channel]`.
    pub fn columns(&self, t0_s: f64, t1_s: f64) -> (Vec<f64>, [[Vec<f64>; Channel::COUNT]; 2]) {
        let r = self.range(t0_s, t1_s);
        let t: Vec<f64> = r.clone().map(|i| self.t_s[i]).collect();
        let mut out: [[Vec<f64>; Channel::COUNT]; 2] = Default::default();
        for (axis, chans) in out.iter_mut().enumerate() {
            for (ch, col) in chans.iter_mut().enumerate() {
                *col = r.clone().map(|i| self.data[axis][ch][i] as f64).collect();
            }
        }
        (t, out)
    }
}

/// Min/max decimation of time-ordered points into buckets `bucket_s` long
/// (aligned to multiples of `bucket_s`): each bucket gives its lowest and
/// highest point, in time order. Non-finite values are skipped. The shared
/// decimator ([`crate::export::decimate::min_max_buckets`]) with time buckets.
pub fn decimate_min_max(
    points: impl Iterator<Item = (f64, f64)>,
    bucket_s: f64,
) -> Vec<(f64, f64)> {
    use crate::export::decimate::{min_max_buckets, Gaps, Keep};
    if !(bucket_s.is_finite() && bucket_s > 0.0) {
        return points
            .filter(|p| p.0.is_finite() && p.1.is_finite())
            .collect();
    }
    min_max_buckets(
        points,
        |t_s| {
            // floor(), without the libm call per point.
            let q = t_s / bucket_s;
            let k = q as i64;
            if (k as f64) > q {
                k - 1
            } else {
                k
            }
        },
        Keep::MinMax,
        Gaps::Skip,
    )
    .into_iter()
    .flatten()
    .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(t: f64, p: f64) -> Sample {
        Sample {
            t_s: t,
            position_rad: [p, -p],
            velocity_est_rad_s: [1.0, -1.0],
            torque_nm: [0.1, 0.2],
            ..Default::default()
        }
    }

    #[test]
    fn retention_window_drops_old_records() {
        let mut s = AxisSeries::new(1.0, 100_000);
        for i in 0..3000 {
            s.push(&sample(i as f64 * 0.001, i as f64 * 0.001));
        }
        assert!(s.len() <= 1001 && s.len() >= 999, "{}", s.len());
        assert!((s.latest(0, Channel::Position).unwrap() - 2.999).abs() < 1e-3);
        assert_eq!(s.latest(1, Channel::Torque).unwrap() as f32, 0.2);
    }

    #[test]
    fn max_len_caps_memory() {
        let mut s = AxisSeries::new(100.0, 50);
        for i in 0..500 {
            s.push(&sample(i as f64, 0.0));
        }
        assert_eq!(s.len(), 50);
    }

    #[test]
    fn differenced_velocity() {
        let mut s = AxisSeries::new(10.0, 1000);
        s.push(&sample(0.0, 0.0));
        s.push(&sample(0.001, 0.002));
        let v = s.latest(0, Channel::VelocityMeasured).unwrap();
        assert!((v - 2.0).abs() < 1e-3, "{v}");
    }

    #[test]
    fn decimation_keeps_extremes() {
        let n = 10_000;
        let pts: Vec<(f64, f64)> = (0..n)
            .map(|i| (i as f64, if i == 4321 { 100.0 } else { 0.0 }))
            .collect();
        let d = decimate_min_max(pts.iter().copied(), n as f64 / 50.0);
        assert!(d.len() <= 102, "{}", d.len());
        assert!(d.iter().any(|p| p.1 == 100.0));
        assert!(d.windows(2).all(|w| w[0].0 <= w[1].0));
    }

    #[test]
    fn wide_windows_draw_from_the_block_levels_with_the_same_extremes() {
        let mut s = AxisSeries::new(60.0, 100_000);
        for i in 0..60_000 {
            let t = i as f64 * 0.001;
            let mut smp = sample(t, (t * 0.7).sin());
            if i == 31_234 {
                smp.torque_nm[0] = 9.0;
            }
            s.push(&smp);
        }
        let (t0, t1) = (0.0, 59.999);
        let wide = s.decimated(0, Channel::Torque, t0, t1, 200);
        assert!(wide.len() <= 402, "{}", wide.len());
        assert!(
            wide.iter().any(|p| p.1 == 9.0),
            "a one-sample spike survives"
        );
        let pos = s.decimated(0, Channel::Position, t0, t1, 200);
        let (lo, hi) = pos
            .iter()
            .fold((f64::MAX, f64::MIN), |a, p| (a.0.min(p.1), a.1.max(p.1)));
        let raw = s.bounds(0, Channel::Position, t0, t1).unwrap();
        assert!((lo - raw.0).abs() < 1e-6 && (hi - raw.1).abs() < 1e-6);
        assert!(pos.windows(2).all(|w| w[0].0 <= w[1].0), "time order");
        // The newest samples (in the open block) are drawn too.
        assert!(pos.last().unwrap().0 > 59.99, "{:?}", pos.last());
    }

    #[test]
    fn out_of_order_and_nan_are_ignored() {
        let mut s = AxisSeries::new(10.0, 1000);
        s.push(&sample(1.0, 0.0));
        s.push(&sample(0.5, 0.0));
        s.push(&sample(f64::NAN, 0.0));
        assert_eq!(s.len(), 1);
        assert_eq!(s.bounds(0, Channel::Position, 0.0, 2.0), Some((0.0, 0.0)));
        assert_eq!(s.bounds(0, Channel::Position, 5.0, 6.0), None);
    }
}
