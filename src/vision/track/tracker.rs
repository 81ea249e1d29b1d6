//! The tracker: frame stamps and ball heights as they arrive, split into
//! launches and fitted.

use super::{fit_track, FitOptions, LaunchFit, TimestampModel, TrackPoint};
use crate::model::ball::BallModel;
use crate::vision::VisionError;

/// How many recent frames the tracker's frame clock is fitted to (about a
/// minute at 30 frames/s: long enough for a precise period, short enough
/// that a long session's refits stay cheap).
pub const CLOCK_WINDOW_FRAMES: usize = 2048;

/// Collects frame stamps and ball heights as they arrive, splits them into
/// launches (a gap of `gap_s` without the ball starts a new one) and fits them.
#[derive(Debug, Clone)]
pub struct Tracker {
    model: BallModel,
    opts: FitOptions,
    gap_s: f64,
    stamps: Vec<(u64, f64)>,
    tracks: Vec<Vec<TrackPoint>>,
    /// The camera's nominal frame period and its σ, s.
    period_prior: Option<(f64, f64)>,
    repeats: u64,
}

/// Frame `b` holds the picture of frame `a` before it again: the next
/// sequence number, the same height to the bit.
fn is_repeat(a: &TrackPoint, b: &TrackPoint) -> bool {
    b.index == a.index + 1 && b.height_m.to_bits() == a.height_m.to_bits()
}

impl Tracker {
    pub fn new(model: BallModel, opts: FitOptions) -> Self {
        Self {
            model,
            opts,
            gap_s: 0.8,
            stamps: Vec::new(),
            tracks: Vec::new(),
            period_prior: None,
            repeats: 0,
        }
    }

    /// Weigh the frame clock's period against the camera's nominal one
    /// ([`TimestampModel::with_period_prior`]).
    pub fn with_period_prior(mut self, nominal_s: f64, sigma_s: f64) -> Self {
        self.period_prior = Some((nominal_s, sigma_s));
        self
    }

    /// Change the gap that separates launches.
    pub fn with_gap_s(mut self, gap_s: f64) -> Self {
        if gap_s.is_finite() && gap_s > 0.0 {
            self.gap_s = gap_s;
        }
        self
    }

    /// Every frame, ball or not: feeds the frame clock (the last
    /// [`CLOCK_WINDOW_FRAMES`] frames are kept).
    pub fn observe_frame(&mut self, index: u64, t_s: f64) {
        if self.stamps.len() >= 2 * CLOCK_WINDOW_FRAMES {
            self.stamps.drain(..self.stamps.len() - CLOCK_WINDOW_FRAMES);
        }
        self.stamps.push((index, t_s));
    }

    /// A ball height seen in a frame stamped `t_s`, at a row exposed
    /// `row_delay_s` after the frame's middle row. False when it is the
    /// last frame's detection again to the bit (the driver handed the same
    /// picture twice under the next sequence number: a new picture's sensor
    /// noise never gives the same centroid), which is not taken.
    pub fn add_detection(&mut self, index: u64, t_s: f64, row_delay_s: f64, height_m: f64) -> bool {
        let p = TrackPoint {
            index,
            t_s,
            height_m,
            row_delay_s,
        };
        match self.tracks.last_mut() {
            Some(tr) if tr.last().is_some_and(|l| t_s - l.t_s <= self.gap_s) => {
                if tr.last().is_some_and(|l| is_repeat(l, &p)) {
                    self.repeats += 1;
                    return false;
                }
                tr.push(p)
            }
            _ => self.tracks.push(vec![p]),
        }
        true
    }

    /// Detections refused as a repeated picture.
    pub fn repeats(&self) -> u64 {
        self.repeats
    }

    pub fn clock(&self) -> Option<TimestampModel> {
        let from = self.stamps.len().saturating_sub(CLOCK_WINDOW_FRAMES);
        let clock = TimestampModel::fit(&self.stamps[from..])?;
        Some(match self.period_prior {
            Some((nominal_s, sigma_s)) => clock.with_period_prior(nominal_s, sigma_s),
            None => clock,
        })
    }

    pub fn tracks(&self) -> &[Vec<TrackPoint>] {
        &self.tracks
    }

    /// Fit the launch being tracked now (the last one).
    pub fn fit_current(&self) -> Option<Result<LaunchFit, VisionError>> {
        let tr = self.tracks.last()?;
        Some(fit_track(
            &self.model,
            tr,
            self.clock().as_ref(),
            &self.opts,
        ))
    }

    /// Fit every launch seen.
    pub fn fit_all(&self) -> Vec<Result<LaunchFit, VisionError>> {
        let clock = self.clock();
        self.tracks
            .iter()
            .map(|tr| fit_track(&self.model, tr, clock.as_ref(), &self.opts))
            .collect()
    }
}
