//! Thinning long traces for drawing. A 100 000-sample trace drawn into a
//! 1500-pixel-wide plot puts ~70 samples in each pixel column; drawing only the
//! first, lowest, highest and last sample of each column (in their original
//! order) gives the same picture from at most four points per column. Scatter
//! plots keep one point per pixel cell. This only affects what is drawn: the
//! recorded CSV is never thinned.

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
    let n = x.len().min(y.len());
    let (x0, x1) = x_range;
    let span = x1 - x0;
    let scale = if span > 0.0 && span.is_finite() {
        columns.max(1) as f64 / span
    } else {
        0.0
    };
    let column_of = |xv: f64| -> i64 { ((xv - x0) * scale).floor() as i64 };

    let mut segments: Vec<Vec<(f64, f64)>> = Vec::new();
    let mut current: Vec<(f64, f64)> = Vec::new();
    // The open bucket: its column and the indices of first, min, max, last.
    let mut bucket: Option<(i64, usize, usize, usize, usize)> = None;

    let flush = |bucket: &mut Option<(i64, usize, usize, usize, usize)>,
                 out: &mut Vec<(f64, f64)>| {
        if let Some((_, first, lo, hi, last)) = bucket.take() {
            let mut idx = [first, lo, hi, last];
            idx.sort_unstable();
            let mut prev = usize::MAX;
            for i in idx {
                if i != prev {
                    out.push((x[i], y[i]));
                    prev = i;
                }
            }
        }
    };

    for i in 0..n {
        let (xv, yv) = (x[i], y[i]);
        if !xv.is_finite() || !yv.is_finite() {
            flush(&mut bucket, &mut current);
            if !current.is_empty() {
                segments.push(std::mem::take(&mut current));
            }
            continue;
        }
        let col = column_of(xv);
        match &mut bucket {
            Some((c, _, lo, hi, last)) if *c == col => {
                if yv < y[*lo] {
                    *lo = i;
                }
                if yv > y[*hi] {
                    *hi = i;
                }
                *last = i;
            }
            _ => {
                flush(&mut bucket, &mut current);
                bucket = Some((col, i, i, i, i));
            }
        }
    }
    flush(&mut bucket, &mut current);
    if !current.is_empty() {
        segments.push(current);
    }
    segments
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
