//! One region searched: the threshold (fixed levels, or against the
//! background), the labelled particles, their shape tests and the pick.

use super::adaptive::{self, BackgroundModel};
use super::{Detector, Search};
use crate::vision::calib::Calibration;
use crate::vision::detect::{Detection, RectPx, RejectCounts};
use crate::vision::VisionError;
use opencv::core::{Mat, Rect, Scalar, CV_32S};
use opencv::prelude::*;

enum Verdict {
    Reject(fn(&mut RejectCounts)),
    Candidate(Shape),
}

/// A candidate particle's measures.
struct Shape {
    elongation: f64,
    tilt_deg: f64,
    /// Contrast-weighted centroid in region coordinates (adaptive only).
    weighted_centroid: Option<(f64, f64)>,
    streak_px: f64,
    /// Mean contrast against the background, B, G, R (adaptive only).
    contrast_bgr: [f32; 3],
}

/// What the adaptive path lends the classifier.
struct AdaptCtx<'a> {
    frame: &'a [u8],
    frame_w: usize,
    roi: RectPx,
    bg: &'a BackgroundModel,
    proj_base: &'a [f32],
    dir: [f32; 3],
}

impl Detector {
    #[allow(clippy::too_many_arguments)]
    fn classify(
        &self,
        left: i32,
        top: i32,
        w: i32,
        h: i32,
        area: f64,
        label: i32,
        ctx: Option<&AdaptCtx>,
    ) -> Result<Verdict, VisionError> {
        let c = &self.config;
        if area < c.min_area_px {
            return Ok(Verdict::Reject(|r| r.too_small += 1));
        }
        if area > c.max_area_px {
            return Ok(Verdict::Reject(|r| r.too_large += 1));
        }
        if f64::from(w) < c.min_width_px {
            return Ok(Verdict::Reject(|r| r.too_narrow += 1));
        }
        if f64::from(w) > c.max_width_px {
            return Ok(Verdict::Reject(|r| r.too_wide += 1));
        }
        if f64::from(h) > c.max_height_px {
            return Ok(Verdict::Reject(|r| r.too_tall += 1));
        }
        // Second central moments of the particle's own pixels; with a
        // background, also its contrast-weighted centroid and mean contrast.
        let (mut n, mut sx, mut sy, mut sxx, mut syy, mut sxy) =
            (0f64, 0f64, 0f64, 0f64, 0f64, 0f64);
        let (mut wsum, mut wx, mut wy) = (0f64, 0f64, 0f64);
        let mut contrast = [0f32; 3];
        for y in top..top + h {
            let row = self.labels.at_row::<i32>(y)?;
            let Some(cells) = row.get(left as usize..(left + w) as usize) else {
                continue;
            };
            let fy = f64::from(y - top);
            for (dx, &l) in cells.iter().enumerate() {
                if l == label {
                    let fx = dx as f64;
                    n += 1.0;
                    sx += fx;
                    sy += fy;
                    sxx += fx * fx;
                    syy += fy * fy;
                    sxy += fx * fy;
                    if let Some(a) = ctx {
                        let (rx, ry) = (left as usize + dx, y as usize);
                        let q = (a.roi.y as usize + ry) * a.frame_w + a.roi.x as usize + rx;
                        let p = q * 3;
                        let mut s = -a.proj_base[q];
                        for (k, ck) in contrast.iter_mut().enumerate() {
                            let v = f32::from(a.frame[p + k]);
                            s += a.dir[k] * v;
                            *ck += v - a.bg.mean[p + k];
                        }
                        let wt = f64::from(s.max(0.0));
                        wsum += wt;
                        wx += wt * fx;
                        wy += wt * fy;
                    }
                }
            }
        }
        if n < 1.0 {
            return Ok(Verdict::Reject(|r| r.too_small += 1));
        }
        let (mx, my) = (sx / n, sy / n);
        // +1/12: each pixel is a unit square, not a point.
        let mu20 = sxx / n - mx * mx + 1.0 / 12.0;
        let mu02 = syy / n - my * my + 1.0 / 12.0;
        let mu11 = sxy / n - mx * my;
        let common = ((mu20 - mu02).powi(2) / 4.0 + mu11 * mu11).sqrt();
        let l1 = (mu20 + mu02) / 2.0 + common;
        let l2 = ((mu20 + mu02) / 2.0 - common).max(1e-9);
        let elongation = (l1 / l2).sqrt();
        // Major axis angle from the x axis, then from vertical.
        let theta = 0.5 * (2.0 * mu11).atan2(mu20 - mu02);
        let tilt_deg = (90.0 - theta.to_degrees().abs()).abs();
        if elongation >= c.round_elongation && tilt_deg > c.max_tilt_deg {
            return Ok(Verdict::Reject(|r| r.not_vertical += 1));
        }
        // The streak: the particle's extent along its major axis less its
        // extent across (the ball's own width), pixel centres to centres.
        let (ct, st) = (theta.cos(), theta.sin());
        let (mut pmin, mut pmax, mut qmin, mut qmax) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for y in top..top + h {
            let row = self.labels.at_row::<i32>(y)?;
            let Some(cells) = row.get(left as usize..(left + w) as usize) else {
                continue;
            };
            let fy = f64::from(y - top) - my;
            for (dx, &l) in cells.iter().enumerate() {
                if l == label {
                    let fx = dx as f64 - mx;
                    let p = fx * ct + fy * st;
                    let q = fy * ct - fx * st;
                    pmin = pmin.min(p);
                    pmax = pmax.max(p);
                    qmin = qmin.min(q);
                    qmax = qmax.max(q);
                }
            }
        }
        let streak_px = ((pmax - pmin) - (qmax - qmin)).max(0.0);
        let weighted_centroid =
            (wsum > 0.0).then(|| (f64::from(left) + wx / wsum, f64::from(top) + wy / wsum));
        Ok(Verdict::Candidate(Shape {
            elongation,
            tilt_deg,
            weighted_centroid,
            streak_px,
            contrast_bgr: contrast.map(|v| v / n as f32),
        }))
    }

    /// Threshold `roi` of `image` (fixed levels, or against the background),
    /// label its particles, and pick the best candidate. `commit`: remember
    /// the region for the preview.
    pub(super) fn search(
        &mut self,
        image: &Mat,
        roi: RectPx,
        calib: &Calibration,
        commit: bool,
    ) -> Result<Search, VisionError> {
        // A large region (the band) is first scanned on every few rows: the
        // ball spans several, so only the box around the rows' hits needs
        // the full search — a frame without the ball reads a fraction of
        // the band.
        let roi = match self.coarse_box(image, roi)? {
            Some(Some(r)) => r,
            Some(None) => {
                if commit {
                    self.last_roi = Some(roi);
                }
                self.mask = Mat::new_rows_cols_with_default(
                    roi.height,
                    roi.width,
                    opencv::core::CV_8U,
                    Scalar::all(0.0),
                )?;
                return Ok(Search {
                    best: None,
                    particles: 0,
                    rejected: RejectCounts::default(),
                });
            }
            None => roi,
        };
        if commit {
            self.last_roi = Some(roi);
        }
        match self.adaptive.as_mut() {
            Some(a) if a.background.is_some() => {
                if self.mask.rows() != roi.height
                    || self.mask.cols() != roi.width
                    || self.mask.typ() != opencv::core::CV_8U
                {
                    self.mask = Mat::new_rows_cols_with_default(
                        roi.height,
                        roi.width,
                        opencv::core::CV_8U,
                        Scalar::all(0.0),
                    )?;
                }
                adaptive::build_mask(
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
                    &mut self.mask,
                )?;
            }
            _ => {
                let sub = image.roi(Rect::new(roi.x, roi.y, roi.width, roi.height))?;
                opencv::core::in_range(&sub, &self.lower, &self.upper, &mut self.mask)?;
            }
        }
        // Label only the box around the pixels that passed: usually just the
        // ball, so the labelling touches a few hundred pixels, not the band.
        let bb = opencv::imgproc::bounding_rect(&self.mask)?;
        if self.labels.rows() < roi.height
            || self.labels.cols() < roi.width
            || self.labels.typ() != CV_32S
        {
            self.labels =
                Mat::new_rows_cols_with_default(roi.height, roi.width, CV_32S, Scalar::all(0.0))?;
        }
        let n = if bb.width > 0 && bb.height > 0 {
            let sub = self.mask.roi(bb)?;
            // The labels go into the same box of a band-sized buffer, so
            // nothing is allocated frame after frame.
            let mut labels = self.labels.roi_mut(bb)?;
            opencv::imgproc::connected_components_with_stats_with_algorithm(
                &sub,
                &mut labels,
                &mut self.stats,
                &mut self.centroids,
                8,
                CV_32S,
                opencv::imgproc::CCL_BBDT,
            )?
        } else {
            1
        };
        // Offset of the labelled box in the frame.
        let (ox, oy) = (roi.x + bb.x, roi.y + bb.y);
        let mut rejected = RejectCounts::default();
        let mut best: Option<(f64, Detection, [f32; 3])> = None;
        let frame_bytes = if self.adaptive.is_some() {
            Some(image.data_bytes()?)
        } else {
            None
        };
        let ctx = match (&self.adaptive, frame_bytes) {
            (Some(a), Some(frame)) => a.background.as_ref().map(|bg| AdaptCtx {
                frame,
                frame_w: image.cols() as usize,
                roi,
                bg,
                proj_base: &a.proj_base,
                dir: a.colour.direction_bgr,
            }),
            _ => None,
        };
        let colour = self.adaptive.as_ref().map(|a| {
            (
                a.colour,
                (a.cfg.max_colour_angle_deg.to_radians().cos()) as f32,
            )
        });
        let c = &self.config;
        for i in 1..n {
            let st = self.stats.at_row::<i32>(i)?;
            let (left, top, bw, bh, area) = (st[0], st[1], st[2], st[3], f64::from(st[4]));
            // A particle cut by the edge of the region (or frame), in region
            // coordinates.
            let (rx0, ry0) = (left + bb.x, top + bb.y);
            if rx0 <= 0 || ry0 <= 0 || rx0 + bw >= roi.width || ry0 + bh >= roi.height {
                rejected.at_edge += 1;
                continue;
            }
            let shape = match self.classify(rx0, ry0, bw, bh, area, i, ctx.as_ref())? {
                Verdict::Reject(f) => {
                    f(&mut rejected);
                    continue;
                }
                Verdict::Candidate(s) => s,
            };
            if let (Some((model, min_cos)), Some(_)) = (colour, ctx.as_ref()) {
                if model.settled && model.cosine(shape.contrast_bgr) < min_cos {
                    rejected.wrong_colour += 1;
                    continue;
                }
            }
            let (x_px, y_px) = match shape.weighted_centroid {
                Some((x, y)) => (x + f64::from(roi.x), y + f64::from(roi.y)),
                None => {
                    let cen = self.centroids.at_row::<f64>(i)?;
                    (cen[0] + f64::from(ox), cen[1] + f64::from(oy))
                }
            };
            let top_y_px = f64::from(top + oy);
            let (Some((x_m, y_m)), Some((_, top_m))) = (
                calib.pixel_to_world(x_px, y_px),
                calib.pixel_to_world(x_px, top_y_px),
            ) else {
                rejected.off_plane += 1;
                continue;
            };
            let area_term = (area / c.expected_area_px.max(1.0)).ln().powi(2);
            let col_term = c
                .column_x_px
                .map(|cx| ((x_px - cx) / c.column_half_width_px.max(1.0)).powi(2))
                .unwrap_or(0.0);
            let tilt_term = if shape.elongation >= c.round_elongation {
                (shape.tilt_deg / c.max_tilt_deg.max(1.0)).powi(2)
            } else {
                0.0
            };
            let score = -(area_term + col_term + 0.5 * tilt_term);
            let det = Detection {
                x_px,
                y_px,
                top_y_px,
                bbox_px: RectPx {
                    x: left + ox,
                    y: top + oy,
                    width: bw,
                    height: bh,
                },
                area_px: area,
                elongation: shape.elongation,
                tilt_deg: shape.tilt_deg,
                streak_px: shape.streak_px,
                score,
                x_m,
                y_m,
                top_m,
            };
            match &best {
                Some((s, _, _)) if *s >= score => rejected.runner_up += 1,
                Some(_) => {
                    rejected.runner_up += 1;
                    best = Some((score, det, shape.contrast_bgr));
                }
                None => best = Some((score, det, shape.contrast_bgr)),
            }
        }
        Ok(Search {
            best,
            particles: (n - 1).max(0) as u32,
            rejected,
        })
    }
}
