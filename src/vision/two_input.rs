//! Two recordings (or cameras) of the same launches, each read through its
//! own worker on its own clock: each view's detections are split into
//! launches the way the tracker splits them (a gap without the ball starts
//! a new one), the launches with enough points to fit are paired in order,
//! and each pair is fitted together by [`fit_two_views`] into the 3-D path.

use super::track::{FitOptions, TimestampModel, TrackPoint};
use super::two_view::{fit_two_views, TwoViewFit, ViewTrack};
use super::worker::FrameResult;
use super::VisionError;
use crate::model::ball::BallModel;
use serde::Serialize;

/// One view's detections split into launches: a detection more than
/// `gap_s` after the previous one starts a new launch. Every launch gets
/// the view's frame clock and the camera's exposure (`exposure_s`).
pub fn view_tracks(
    results: &[FrameResult],
    clock: Option<TimestampModel>,
    exposure_s: f64,
    gap_s: f64,
) -> Vec<ViewTrack> {
    let mut tracks: Vec<ViewTrack> = Vec::new();
    let mut last_t_s: Option<f64> = None;
    for r in results {
        let Some(d) = &r.detection else {
            continue;
        };
        let same = last_t_s.is_some_and(|l| r.t_s - l <= gap_s);
        if !same {
            tracks.push(ViewTrack {
                points: Vec::new(),
                lateral_m: Vec::new(),
                clock,
                exposure_s,
            });
        }
        if let Some(tr) = tracks.last_mut() {
            tr.points.push(TrackPoint {
                index: r.index,
                t_s: r.t_s,
                height_m: d.y_m,
                row_delay_s: r.row_delay_s,
            });
            tr.lateral_m.push(d.x_m);
        }
        last_t_s = Some(r.t_s);
    }
    tracks
}

/// One launch seen by both views: the joint fit, or why there is none.
#[derive(Debug, Clone, Serialize)]
pub struct PairedLaunch {
    pub launch: u32,
    pub fit: Option<TwoViewFit>,
    pub fit_error: Option<String>,
    /// The ball's offset along the first camera's line of sight where it
    /// falls through the strike zone (the fitted sideways drift the second
    /// camera sees), m.
    pub depth_fit_m: Option<f64>,
}

/// Why two views' launches cannot be paired.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PairError {
    #[error("the first view has no launch with at least {min_points} detections")]
    NoLaunch { min_points: usize },
    #[error(
        "the first view saw {first} launches and the second {second} (with at least {min_points} detections each): the launches cannot be paired"
    )]
    Mismatch {
        first: usize,
        second: usize,
        min_points: usize,
    },
}

/// Pair the two views' launches in order (only those with at least
/// `opts.min_points` detections count: a stray detection is not a launch)
/// and fit each pair together; `strike_height_m` (in `opts`) gives the depth
/// at the strike zone.
pub fn fit_paired_views(
    model: &BallModel,
    first: &[ViewTrack],
    second: &[ViewTrack],
    opts: &FitOptions,
) -> Result<Vec<PairedLaunch>, PairError> {
    let min_points = opts.min_points.max(3);
    let keep = |v: &[ViewTrack]| -> Vec<ViewTrack> {
        v.iter()
            .filter(|t| t.points.len() >= min_points)
            .cloned()
            .collect()
    };
    let (a, b) = (keep(first), keep(second));
    if a.len() != b.len() {
        return Err(PairError::Mismatch {
            first: a.len(),
            second: b.len(),
            min_points,
        });
    }
    if a.is_empty() {
        return Err(PairError::NoLaunch { min_points });
    }
    Ok(a.iter()
        .zip(&b)
        .enumerate()
        .map(|(i, (va, vb))| {
            let mut l = PairedLaunch {
                launch: i as u32,
                fit: None,
                fit_error: None,
                depth_fit_m: None,
            };
            match fit_two_views(model, va, vb, opts) {
                Ok(f) => {
                    l.depth_fit_m = opts
                        .strike_height_m
                        .and_then(|zone| model.predict(f.v0_mps, zone).ok())
                        .map(|p| f.second_lateral.at(model, f.v0_mps, p.strike_time_s).0);
                    l.fit = Some(f);
                }
                Err(e) => l.fit_error = Some(e.to_string()),
            }
            l
        })
        .collect())
}

impl From<PairError> for VisionError {
    fn from(e: PairError) -> Self {
        VisionError::Fit(e.to_string())
    }
}
