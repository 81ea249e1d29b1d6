//! Does the camera still see the view its saved background was learnt
//! from? A few current frames of the empty scene, their per-pixel median
//! (which a passing ball or a flicker does not move), against the
//! background's level: the share of pixels whose level changed by more than
//! [`VIEW_CHANGE_GREY_LEVELS`] in any channel. Sensor noise moves almost no
//! pixel that far; a camera knocked by a pixel or two moves every edge, dirt
//! speck and glint, and an object put into the view moves all of its own.

use super::adaptive::BackgroundModel;
use crate::vision::VisionError;
use opencv::core::{Mat, CV_8UC3};
use opencv::prelude::*;
use serde::Serialize;

/// The thresholds, measured on the simulated camera (640×480, sensor noise
/// σ ≈ 4 grey levels; `measure_the_view_against_its_background`, recorded in
/// docs/measurements.md, "Background against the camera's view"):
///
/// - A pixel has changed when the median of [`VIEW_FRAMES`] current frames
///   differs from the background's level by more than
///   [`VIEW_CHANGE_GREY_LEVELS`] in any channel, or by more than
///   [`VIEW_CHANGE_NOISE_MULTIPLE`] times the background's median noise when
///   that is more (a noisier camera). The median of 5 frames has σ ≈ 0.56 of
///   a frame's, so 12 grey levels is ≈ 5 of its σ: with the view unchanged
///   at most 1 pixel in 307 200 went over it (40 noise seeds).
/// - The view differs when more than [`VIEW_CHANGED_FRACTION`] of the pixels
///   changed: 0.005 % (15 pixels of 640×480), 15 times the worst unchanged
///   view; a ball resting in view changes 0.019–0.020 % (4 times over: the
///   smallest object the detector would take for a ball), the camera moved
///   by 1 pixel 0.077–0.079 %, by 5 pixels 0.12 %, a scene with its dirt
///   and glints elsewhere 0.11 %.
pub const VIEW_CHANGE_GREY_LEVELS: f32 = 12.0;
/// See [`VIEW_CHANGE_GREY_LEVELS`].
pub const VIEW_CHANGE_NOISE_MULTIPLE: f32 = 3.0;
/// See [`VIEW_CHANGE_GREY_LEVELS`].
pub const VIEW_CHANGED_FRACTION: f64 = 0.000_05;

/// How many current frames are compared (their per-pixel median).
pub const VIEW_FRAMES: usize = 5;

/// What a comparison found.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ViewComparison {
    /// Frames compared.
    pub frames: u32,
    /// The share of pixels whose level changed by more than
    /// `grey_levels`, 0..=1.
    pub changed_fraction: f64,
    /// The change counted, grey levels.
    pub grey_levels: f32,
    /// The mean over pixels of the largest channel's change, grey levels.
    pub mean_change: f64,
}

impl ViewComparison {
    /// More of the view changed than noise changes.
    pub fn differs(&self) -> bool {
        self.changed_fraction > VIEW_CHANGED_FRACTION
    }

    /// "0.077 % of pixels changed by more than 12 grey levels (at most
    /// 0.005 % may)".
    pub fn describe(&self) -> String {
        format!(
            "{:.3} % of pixels changed by more than {:.0} grey levels (at most {} % may)",
            self.changed_fraction * 100.0,
            self.grey_levels,
            VIEW_CHANGED_FRACTION * 100.0,
        )
    }
}

fn bytes(m: &Mat, index: usize) -> Result<&[u8], VisionError> {
    if m.typ() != CV_8UC3 || !m.is_continuous() {
        return Err(VisionError::BadFrame {
            index: index as u64,
            message: format!(
                "expected one continuous 8-bit BGR (CV_8UC3) image, got type {}",
                m.typ()
            ),
        });
    }
    Ok(m.data_bytes()?)
}

impl BackgroundModel {
    /// Compare `frames` (8-bit BGR, the background's size; at least one)
    /// of the view now with this background.
    pub fn compare_view(&self, frames: &[Mat]) -> Result<ViewComparison, VisionError> {
        let (w, h) = self.size();
        if frames.is_empty() {
            return Err(VisionError::Config {
                field: "view",
                message: "no frames to compare with the background".into(),
            });
        }
        let mut data = Vec::with_capacity(frames.len());
        for (i, f) in frames.iter().enumerate() {
            if f.cols() != w || f.rows() != h {
                return Err(VisionError::BadFrame {
                    index: i as u64,
                    message: format!(
                        "the camera's frames are {}×{}, the saved background {w}×{h}",
                        f.cols(),
                        f.rows()
                    ),
                });
            }
            data.push(bytes(f, i)?);
        }
        let limit =
            VIEW_CHANGE_GREY_LEVELS.max(VIEW_CHANGE_NOISE_MULTIPLE * self.summary().noise_median);
        let n = (w as usize) * (h as usize);
        let mid = data.len() / 2;
        let mut vals = vec![0u8; data.len()];
        let (mut changed, mut total) = (0usize, 0f64);
        for p in 0..n {
            let mut worst = 0f32;
            for c in 0..3 {
                let i = p * 3 + c;
                for (v, d) in vals.iter_mut().zip(&data) {
                    *v = d[i];
                }
                vals.sort_unstable();
                let d = (f32::from(vals[mid]) - self.mean[i]).abs();
                worst = worst.max(d);
            }
            total += f64::from(worst);
            if worst > limit {
                changed += 1;
            }
        }
        Ok(ViewComparison {
            frames: data.len() as u32,
            changed_fraction: changed as f64 / n.max(1) as f64,
            grey_levels: limit,
            mean_change: total / n.max(1) as f64,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::world::World;
    use crate::sim::BallTruth;
    use crate::vision::FrameSource;
    use std::sync::Arc;

    fn world() -> World {
        let l = crate::profile::parse(crate::profile::EMBEDDED_DEFAULT, "t").unwrap();
        World::perturbed(&l, 4).unwrap()
    }

    /// `n` frames of the world's camera: its scene drawn for `scene`, its
    /// noise for `noise`, the ball where `ball` puts it.
    fn frames(w: &World, scene: u64, noise: u64, n: u64, ball: Option<(f64, f64)>) -> Vec<Mat> {
        let truth: Arc<dyn BallTruth> = Arc::new(move |_t: f64| ball);
        let mut cam = w
            .sim_camera_in_scene(truth, n, noise, &w.camera_scene(scene))
            .unwrap();
        let mut out = Vec::new();
        while let Some(f) = cam.next_frame().unwrap() {
            out.push(f.image);
        }
        out
    }

    /// Each frame moved `dx` pixels to the right (the left column repeated).
    fn shifted(frames: &[Mat], dx: i32) -> Vec<Mat> {
        frames
            .iter()
            .map(|f| {
                let m =
                    Mat::from_slice_2d(&[[1.0f64, 0.0, f64::from(dx)], [0.0, 1.0, 0.0]]).unwrap();
                let mut out = Mat::default();
                opencv::imgproc::warp_affine(
                    f,
                    &mut out,
                    &m,
                    f.size().unwrap(),
                    opencv::imgproc::INTER_NEAREST,
                    opencv::core::BORDER_REPLICATE,
                    opencv::core::Scalar::default(),
                )
                .unwrap();
                out
            })
            .collect()
    }

    /// The measurements the thresholds were chosen from (printed; run with
    /// `--run-ignored only --no-capture`).
    #[test]
    #[ignore]
    fn measure_the_view_against_its_background() {
        let w = world();
        let bg = BackgroundModel::learn(&frames(&w, 7, 7, 31, None)).unwrap();
        eprintln!("summary {:?}", bg.summary());
        let report = |name: &str, f: &[Mat]| {
            let c = bg.compare_view(f).unwrap();
            eprintln!(
                "{name}: {:.5} % mean {:.3}",
                c.changed_fraction * 100.0,
                c.mean_change
            );
        };
        let mut worst = 0f64;
        for s in 8..48 {
            let c = bg.compare_view(&frames(&w, 7, s, 5, None)).unwrap();
            worst = worst.max(c.changed_fraction);
        }
        eprintln!(
            "same view, 40 noise seeds: worst {:.5} % ({} px)",
            worst * 100.0,
            worst * 307200.0
        );
        let bg2 = BackgroundModel::learn(&frames(&w, 9, 9, 31, None)).unwrap();
        let c = bg2
            .compare_view(&shifted(&frames(&w, 9, 30, 5, None), 0))
            .unwrap();
        eprintln!("scene 9 same: {:.5} %", c.changed_fraction * 100.0);
        let c = bg2
            .compare_view(&shifted(&frames(&w, 9, 30, 5, None), 1))
            .unwrap();
        eprintln!("scene 9 shift 1: {:.5} %", c.changed_fraction * 100.0);
        let c = bg2
            .compare_view(&frames(&w, 9, 30, 5, Some((0.0, 0.3))))
            .unwrap();
        eprintln!("scene 9 ball: {:.5} %", c.changed_fraction * 100.0);
        let now = frames(&w, 7, 20, 5, None);
        for dx in [1, 2, 5] {
            report(&format!("shift {dx}"), &shifted(&now, dx));
        }
        report("ball", &frames(&w, 7, 21, 5, Some((0.0, 0.0))));
        report("ball 1m", &frames(&w, 7, 21, 5, Some((0.0, 1.0))));
        report("other scene", &frames(&w, 8, 22, 5, None));
    }

    #[test]
    fn the_same_view_matches_and_a_moved_camera_or_a_ball_in_view_does_not() {
        let w = world();
        let bg = BackgroundModel::learn(&frames(&w, 7, 7, 31, None)).unwrap();
        for noise in [8, 9, 10] {
            let c = bg.compare_view(&frames(&w, 7, noise, 5, None)).unwrap();
            assert!(
                !c.differs(),
                "the same view, noise seed {noise}: {}",
                c.describe()
            );
            assert_eq!(c.frames, 5);
        }
        let now = frames(&w, 7, 20, 5, None);
        let moved = bg.compare_view(&shifted(&now, 1)).unwrap();
        assert!(moved.differs(), "{}", moved.describe());
        assert!(
            moved.changed_fraction > 5.0 * VIEW_CHANGED_FRACTION,
            "{}",
            moved.describe()
        );
        let ball = bg
            .compare_view(&frames(&w, 7, 21, 5, Some((0.0, 0.0))))
            .unwrap();
        assert!(ball.differs(), "{}", ball.describe());
        let elsewhere = bg.compare_view(&frames(&w, 8, 22, 5, None)).unwrap();
        assert!(elsewhere.differs(), "{}", elsewhere.describe());
        let said = moved.describe();
        assert!(
            said.contains("% of pixels changed by more than 12 grey levels"),
            "{said}"
        );
        // Frames of another size are no view of it.
        let small =
            Mat::new_rows_cols_with_default(240, 320, CV_8UC3, opencv::core::Scalar::all(0.0))
                .unwrap();
        let e = bg.compare_view(&[small]).unwrap_err().to_string();
        assert!(e.contains("320×240, the saved background 640×480"), "{e}");
        assert!(bg.compare_view(&[]).is_err());
    }
}
