//! Thinning long traces for drawing. A 100 000-sample trace drawn into a
//! 1500-pixel-wide plot puts ~70 samples in each pixel column; drawing only the
//! first, lowest, highest and last sample of each column (in their original
//! order) gives the same picture from at most four points per column. Scatter
//! plots keep one point per pixel cell. This only affects what is drawn: the
//! recorded CSV is never thinned.

/// The lowest and highest finite value, if any.
pub fn finite_range(values: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    values
        .filter(|v| v.is_finite())
        .fold(None, |acc, v| match acc {
            None => Some((v, v)),
            Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
        })
}

/// The smallest range holding both (either may be empty).
pub fn union(a: Option<(f64, f64)>, b: Option<(f64, f64)>) -> Option<(f64, f64)> {
    match (a, b) {
        (Some(a), Some(b)) => Some((a.0.min(b.0), a.1.max(b.1))),
        (a, None) => a,
        (None, b) => b,
    }
}

/// What the min/max decimator keeps of each bucket.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Keep {
    /// The lowest and highest point (the console's time buckets).
    MinMax,
    /// The first, lowest, highest and last point (the plots' pixel columns:
    /// a polyline through them enters and leaves each column where it did).
    EndsAndMinMax,
}

/// What a non-finite point does.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Gaps {
    /// It is skipped; the trace goes on.
    Skip,
    /// It ends the polyline; the next finite point starts a new one.
    Split,
}

/// The one min/max decimator, shared by the console's charts and the
/// plots: consecutive points whose `bucket` key is the same collapse to the
/// points `keep` says, in their original order (a point that is both the
/// lowest and the first is kept once). Returns the polylines (one unless
/// `gaps` splits them).
pub fn min_max_buckets(
    points: impl Iterator<Item = (f64, f64)>,
    mut bucket: impl FnMut(f64) -> i64,
    keep: Keep,
    gaps: Gaps,
) -> Vec<Vec<(f64, f64)>> {
    /// The open bucket: its key and the (index, point) of first, min, max, last.
    type Open = (i64, [(usize, (f64, f64)); 4]);
    let flush = |open: &mut Option<Open>, out: &mut Vec<(f64, f64)>| {
        if let Some((_, [first, lo, hi, last])) = open.take() {
            // In index order, each index once (no allocation: this runs per
            // bucket for every chart of every frame).
            let mut picked = [first, lo, hi, last];
            let picked = match keep {
                Keep::MinMax => &mut picked[1..3],
                Keep::EndsAndMinMax => &mut picked[..],
            };
            picked.sort_unstable_by_key(|(i, _)| *i);
            let mut prev = None;
            for &(i, p) in picked.iter() {
                if prev != Some(i) {
                    out.push(p);
                    prev = Some(i);
                }
            }
        }
    };
    let mut lines: Vec<Vec<(f64, f64)>> = Vec::new();
    let mut current: Vec<(f64, f64)> = Vec::new();
    let mut open: Option<Open> = None;
    for (i, p) in points.enumerate() {
        if !p.0.is_finite() || !p.1.is_finite() {
            if gaps == Gaps::Split {
                flush(&mut open, &mut current);
                if !current.is_empty() {
                    lines.push(std::mem::take(&mut current));
                }
            }
            continue;
        }
        let key = bucket(p.0);
        match &mut open {
            Some((k, [_, lo, hi, last])) if *k == key => {
                if p.1 < lo.1 .1 {
                    *lo = (i, p);
                }
                if p.1 > hi.1 .1 {
                    *hi = (i, p);
                }
                *last = (i, p);
            }
            _ => {
                flush(&mut open, &mut current);
                open = Some((key, [(i, p); 4]));
            }
        }
    }
    flush(&mut open, &mut current);
    if !current.is_empty() {
        lines.push(current);
    }
    lines
}

/// Split a polyline at non-finite samples and reduce each piece to the first,
/// min, max and last sample of every run of consecutive samples falling in one
/// pixel column. `x_range` maps to `columns` pixel columns; samples outside it
/// get columns of their own beyond the edges. The very first and last finite
/// samples are always kept.
pub fn min_max_columns(
    x: &[f64],
    y: &[f64],
    x_range: (f64, f64),
    columns: u32,
) -> Vec<Vec<(f64, f64)>> {
    let x0 = x_range.0;
    let scale = pixel_scale(x_range, columns);
    min_max_buckets(
        x.iter().copied().zip(y.iter().copied()),
        |xv| ((xv - x0) * scale).floor() as i64,
        Keep::EndsAndMinMax,
        Gaps::Split,
    )
}

/// Keep the first finite point in each pixel cell of a `width` × `height`
/// grid over `x_range` × `y_range` (for scatter plots).
pub fn one_per_pixel(
    x: &[f64],
    y: &[f64],
    x_range: (f64, f64),
    y_range: (f64, f64),
    (width, height): (u32, u32),
) -> Vec<(f64, f64)> {
    let n = x.len().min(y.len());
    let sx = pixel_scale(x_range, width);
    let sy = pixel_scale(y_range, height);
    let mut seen = std::collections::HashSet::with_capacity(n.min(1 << 16));
    let mut out = Vec::new();
    for i in 0..n {
        let (xv, yv) = (x[i], y[i]);
        if !xv.is_finite() || !yv.is_finite() {
            continue;
        }
        let cx = ((xv - x_range.0) * sx).floor() as i64;
        let cy = ((yv - y_range.0) * sy).floor() as i64;
        if seen.insert((cx, cy)) {
            out.push((xv, yv));
        }
    }
    out
}

fn pixel_scale((lo, hi): (f64, f64), pixels: u32) -> f64 {
    let span = hi - lo;
    if span > 0.0 && span.is_finite() {
        pixels.max(1) as f64 / span
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn one_decimator_two_policies() {
        // Bucket 0: 5, 1, 9, 4; a gap; bucket 1: 2, 8.
        let pts = [
            (0.1, 5.0),
            (0.2, 1.0),
            (0.3, 9.0),
            (0.4, 4.0),
            (0.5, f64::NAN),
            (1.1, 2.0),
            (1.2, 8.0),
        ];
        let key = |x: f64| x.floor() as i64;
        let console = min_max_buckets(pts.iter().copied(), key, Keep::MinMax, Gaps::Skip);
        assert_eq!(
            console,
            vec![vec![(0.2, 1.0), (0.3, 9.0), (1.1, 2.0), (1.2, 8.0)]]
        );
        let plots = min_max_buckets(pts.iter().copied(), key, Keep::EndsAndMinMax, Gaps::Split);
        assert_eq!(
            plots,
            vec![
                vec![(0.1, 5.0), (0.2, 1.0), (0.3, 9.0), (0.4, 4.0)],
                vec![(1.1, 2.0), (1.2, 8.0)]
            ]
        );
        assert_eq!(
            finite_range([3.0, f64::NAN, -1.0].into_iter()),
            Some((-1.0, 3.0))
        );
        assert_eq!(
            union(Some((0.0, 1.0)), Some((-2.0, 0.5))),
            Some((-2.0, 1.0))
        );
        assert_eq!(union(None, Some((1.0, 2.0))), Some((1.0, 2.0)));
        assert_eq!(finite_range(std::iter::empty()), None);
    }

    #[test]
    fn keeps_first_last_and_extremes() {
        let x: Vec<f64> = (0..10_000).map(|i| i as f64 / 10_000.0).collect();
        let y: Vec<f64> = x.iter().map(|t| (t * 40.0).sin()).collect();
        let segs = min_max_columns(&x, &y, (0.0, 1.0), 100);
        assert_eq!(segs.len(), 1);
        let s = &segs[0];
        assert!(s.len() <= 400, "{}", s.len());
        assert_eq!(s[0], (x[0], y[0]));
        assert_eq!(*s.last().unwrap(), (x[9999], y[9999]));
        let max = s.iter().map(|p| p.1).fold(f64::MIN, f64::max);
        let true_max = y.iter().cloned().fold(f64::MIN, f64::max);
        assert_eq!(max, true_max);
    }

    #[test]
    fn splits_at_nan() {
        let x = [0.0, 1.0, 2.0, 3.0, 4.0];
        let y = [0.0, 1.0, f64::NAN, 3.0, 4.0];
        let segs = min_max_columns(&x, &y, (0.0, 4.0), 1000);
        assert_eq!(
            segs,
            vec![vec![(0.0, 0.0), (1.0, 1.0)], vec![(3.0, 3.0), (4.0, 4.0)]]
        );
    }

    #[test]
    fn degenerate_range_keeps_extremes() {
        let x = [1.0; 5];
        let y = [3.0, 1.0, 5.0, 2.0, 4.0];
        let segs = min_max_columns(&x, &y, (1.0, 1.0), 10);
        assert_eq!(
            segs,
            vec![vec![(1.0, 3.0), (1.0, 1.0), (1.0, 5.0), (1.0, 4.0)]]
        );
    }

    #[test]
    fn scatter_keeps_one_per_cell() {
        let x = [0.0, 0.001, 0.5, 0.501, 1.0];
        let y = [0.0, 0.001, 0.5, 0.9, 1.0];
        let p = one_per_pixel(&x, &y, (0.0, 1.0), (0.0, 1.0), (10, 10));
        assert_eq!(p, vec![(0.0, 0.0), (0.5, 0.5), (0.501, 0.9), (1.0, 1.0)]);
    }

    proptest! {
        #[test]
        fn every_column_keeps_its_min_and_max(
            ys in proptest::collection::vec(-1e3f64..1e3, 1..2000),
            columns in 1u32..300,
        ) {
            let n = ys.len();
            let x: Vec<f64> = (0..n).map(|i| i as f64).collect();
            let hi = (n - 1) as f64;
            let segs = min_max_columns(&x, &ys, (0.0, hi), columns);
            prop_assert_eq!(segs.len(), 1);
            let out = &segs[0];
            prop_assert!(out.len() <= 4 * (columns as usize + 1));
            prop_assert_eq!(out[0], (x[0], ys[0]));
            prop_assert_eq!(*out.last().unwrap(), (x[n - 1], ys[n - 1]));
            // x stays in order.
            prop_assert!(out.windows(2).all(|w| w[0].0 < w[1].0));
            let scale = if hi > 0.0 { columns as f64 / hi } else { 0.0 };
            let col = |xv: f64| (xv * scale).floor() as i64;
            let mut c = 0usize;
            while c < n {
                let k = col(x[c]);
                let mut e = c;
                while e < n && col(x[e]) == k { e += 1; }
                let lo = ys[c..e].iter().cloned().fold(f64::INFINITY, f64::min);
                let hi_y = ys[c..e].iter().cloned().fold(f64::NEG_INFINITY, f64::max);
                let kept: Vec<f64> = out.iter().filter(|p| col(p.0) == k).map(|p| p.1).collect();
                prop_assert!(kept.contains(&lo));
                prop_assert!(kept.contains(&hi_y));
                c = e;
            }
        }
    }
}
