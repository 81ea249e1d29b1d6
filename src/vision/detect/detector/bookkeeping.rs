//! The adaptive detector's work around the search: the fixed-in-place
//! watch, the followed track, colour learning, the background refresh, and
//! the coarse pass over a large region.

use super::{adaptive, Detector, Search};
use crate::vision::detect::RectPx;
use crate::vision::VisionError;
use opencv::core::Mat;
use opencv::prelude::*;

impl Detector {
    /// The adaptive detector's bookkeeping once a frame has been searched:
    /// the fixed-in-place watch, the followed track, colour learning, and
    /// the background refresh on frames with nothing in them.
    pub(super) fn after_search(
        &mut self,
        image: &Mat,
        index: Option<u64>,
        s: &mut Search,
    ) -> Result<(), VisionError> {
        let band = self.band(image.cols(), image.rows())?;
        let Some(a) = self.adaptive.as_mut() else {
            return Ok(());
        };
        let frame = image.data_bytes()?;
        if let Some((_, det, contrast)) = &s.best {
            let moved = a
                .still_at
                .is_none_or(|(x, y)| (det.x_px - x).hypot(det.y_px - y) > a.cfg.static_px);
            if moved {
                a.still_at = Some((det.x_px, det.y_px));
                a.still_frames = 1;
            } else {
                a.still_frames += 1;
            }
            if a.cfg.static_frames > 0 && a.still_frames >= a.cfg.static_frames {
                // Something fixed: into the background with it.
                let b = det.bbox_px;
                let r = RectPx {
                    x: b.x - 2,
                    y: b.y - 2,
                    width: b.width + 4,
                    height: b.height + 4,
                }
                .clip(image.cols(), image.rows());
                if let (Some(r), Some(bg)) = (r, a.background.as_mut()) {
                    bg.refresh(
                        frame,
                        r.x as usize,
                        r.y as usize,
                        r.width as usize,
                        r.height as usize,
                        1.0,
                    );
                    let fresh = adaptive::thresholds(bg, &a.cfg);
                    a.thresholds = fresh;
                }
                s.rejected.fixed_in_place += 1;
                s.best = None;
                a.still_at = None;
                a.still_frames = 0;
                a.follower.reset();
                return Ok(());
            }
            if let Some(i) = index {
                a.follower.observe(i, det.x_px, det.y_px);
            }
            let strong = det.area_px
                >= 0.5
                    * self
                        .config
                        .expected_area_px
                        .min(std::f64::consts::PI * self.config.expected_diameter_px.powi(2) / 4.0);
            a.empty_frames = 0;
            if strong && !a.colour.settled {
                a.colour.learn(*contrast, a.cfg.learn_colour_after);
                if a.colour.settled {
                    if let Some(bg) = a.background.as_ref() {
                        adaptive::projection_into(
                            bg,
                            &a.thresholds,
                            a.colour.direction_bgr,
                            &mut a.proj_base,
                            &mut a.limit,
                        );
                    }
                }
            }
        } else {
            a.still_at = None;
            a.still_frames = 0;
            a.empty_frames += 1;
            // Every fourth empty frame in a row, four steps at once.
            if a.cfg.refresh_alpha > 0.0 && s.particles == 0 && a.empty_frames.is_multiple_of(4) {
                if let Some(bg) = a.background.as_mut() {
                    let alpha = (4.0 * a.cfg.refresh_alpha).min(1.0) as f32;
                    let (x0, y0) = (band.x as usize, band.y as usize);
                    let (bw, bh) = (band.width as usize, band.height as usize);
                    bg.refresh(frame, x0, y0, bw, bh, alpha);
                    let dir = a.colour.direction_bgr;
                    for y in y0..y0 + bh {
                        for x in x0..x0 + bw {
                            let q = y * image.cols() as usize + x;
                            let m = &bg.mean[q * 3..q * 3 + 3];
                            let b = dir[0] * m[0] + dir[1] * m[1] + dir[2] * m[2];
                            a.proj_base[q] = b;
                            a.limit[q] = b + a.thresholds[q];
                        }
                    }
                }
            }
        }
        Ok(())
    }

    /// The adaptive detector's coarse pass over a large region: `None` when
    /// it does not apply (fixed detector, small region), `Some(None)` when
    /// no sampled row has a pixel over the threshold, else the box around
    /// the hits, grown by the largest particle's size, within `roi`.
    pub(super) fn coarse_box(
        &self,
        image: &Mat,
        roi: RectPx,
    ) -> Result<Option<Option<RectPx>>, VisionError> {
        let Some(a) = self.adaptive.as_ref().filter(|a| a.background.is_some()) else {
            return Ok(None);
        };
        let c = &self.config;
        let step = (0.4 * c.expected_diameter_px).floor().max(1.0) as usize;
        if step < 2 || roi.width * roi.height < 16_384 {
            return Ok(None);
        }
        let hits = adaptive::coarse_hits(
            image.data_bytes()?,
            image.cols() as usize,
            &a.limit,
            a.colour.direction_bgr,
            (
                roi.x as usize,
                roi.y as usize,
                roi.width as usize,
                roi.height as usize,
            ),
            step,
        );
        let Some((x0, y0, x1, y1)) = hits else {
            return Ok(Some(None));
        };
        let mx = (c.max_width_px + 2.0).ceil() as i32;
        let my = (c.max_height_px + step as f64 + 2.0).ceil() as i32;
        let (x0, y0) = ((x0 as i32 - mx).max(roi.x), (y0 as i32 - my).max(roi.y));
        let x1 = (x1 as i32 + 1 + mx).min(roi.x + roi.width);
        let y1 = (y1 as i32 + 1 + my).min(roi.y + roi.height);
        Ok(Some(Some(RectPx {
            x: x0,
            y: y0,
            width: x1 - x0,
            height: y1 - y0,
        })))
    }
}
