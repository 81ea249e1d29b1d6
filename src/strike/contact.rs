//! The contact, as a camera sees it: the ball comes down on one track and
//! leaves on another. Where the outgoing track meets the incoming one is the
//! contact (its time on the camera's clock, and where the ball was), and the
//! outgoing track's start is the exit velocity in the camera's plane. Pure:
//! detections in, an estimate out. No rig reports a contact; this is how a
//! real one learns when and where it struck.

use serde::Serialize;

/// A detection: camera stamp, s; across the image and up, m (the camera's plane).
pub type Point = (f64, f64, f64);

/// Incoming detections used for the local fit of the fall, at most.
const INCOMING_POINTS: usize = 10;
/// A detection this far (m) from the incoming track's extrapolation has left it.
pub const LEFT_TRACK_M: f64 = 0.01;
/// The incoming track is extrapolated at most this far past its last point, s.
const MAX_EXTRAPOLATION_S: f64 = 0.08;

/// What the camera saw of a contact.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize)]
pub struct ObservedContact {
    /// Camera stamp of the contact (the camera's clock), s.
    pub t_camera_s: f64,
    /// The ball's height (above the launch point) and position across the
    /// image at the contact, m.
    pub height_m: f64,
    pub across_m: f64,
    /// The ball's speed down the incoming track at the contact, m/s (> 0 falling).
    pub fall_speed_mps: f64,
    /// The exit velocity in the camera's plane: across the image and up, m/s.
    pub exit_across_mps: f64,
    pub exit_up_mps: f64,
    /// Detections on the outgoing track.
    pub outgoing_points: usize,
    /// RMS of the outgoing points about their fitted track, m.
    pub outgoing_rms_m: f64,
}

/// A quadratic in time about `t0`: c0 + c1·τ + c2·τ².
#[derive(Debug, Clone, Copy)]
struct Quad {
    t0: f64,
    c: [f64; 3],
}

impl Quad {
    fn at(&self, t: f64) -> f64 {
        let d = t - self.t0;
        self.c[0] + self.c[1] * d + self.c[2] * d * d
    }
    fn rate(&self, t: f64) -> f64 {
        self.c[1] + 2.0 * self.c[2] * (t - self.t0)
    }
}

/// Least squares of y on [1, τ, τ²] (or [1, τ] when `linear`), τ = t − t0.
fn fit_poly(pts: &[(f64, f64)], t0: f64, linear: bool) -> Option<Quad> {
    let n = if linear { 2 } else { 3 };
    if pts.len() < n {
        return None;
    }
    let mut a = nalgebra::DMatrix::<f64>::zeros(pts.len(), n);
    let mut b = nalgebra::DVector::<f64>::zeros(pts.len());
    for (i, &(t, y)) in pts.iter().enumerate() {
        let d = t - t0;
        a[(i, 0)] = 1.0;
        a[(i, 1)] = d;
        if !linear {
            a[(i, 2)] = d * d;
        }
        b[i] = y;
    }
    let x = a.svd(true, true).solve(&b, 1e-12).ok()?;
    let mut c = [0.0; 3];
    for (k, ck) in c.iter_mut().enumerate().take(n) {
        *ck = x[k];
    }
    c.iter().all(|v| v.is_finite()).then_some(Quad { t0, c })
}

/// The incoming track near its end: a quadratic fall and a straight drift
/// across, fitted to its last points.
#[derive(Debug, Clone, Copy)]
pub struct IncomingTrack {
    up: Quad,
    across: Quad,
    last_t_s: f64,
}

impl IncomingTrack {
    /// From the incoming detections (in time order); none with fewer than 4.
    pub fn fit(points: &[Point]) -> Option<Self> {
        if points.len() < 4 {
            return None;
        }
        let from = points.len().saturating_sub(INCOMING_POINTS);
        let p = &points[from..];
        let t0 = p.last()?.0;
        let up: Vec<(f64, f64)> = p.iter().map(|q| (q.0, q.2)).collect();
        let across: Vec<(f64, f64)> = p.iter().map(|q| (q.0, q.1)).collect();
        Some(Self {
            up: fit_poly(&up, t0, false)?,
            across: fit_poly(&across, t0, true)?,
            last_t_s: t0,
        })
    }

    /// Where the incoming ball would be at `t_s` (across, up), m.
    pub fn at(&self, t_s: f64) -> (f64, f64) {
        (self.across.at(t_s), self.up.at(t_s))
    }

    /// Whether a detection lies on this track (within [`LEFT_TRACK_M`]),
    /// `None` when it is too far past the track's end to tell.
    pub fn holds(&self, p: &Point) -> Option<bool> {
        if p.0 - self.last_t_s > MAX_EXTRAPOLATION_S {
            return None;
        }
        let (x, h) = self.at(p.0);
        Some((p.1 - x).hypot(p.2 - h) <= LEFT_TRACK_M)
    }

    /// When the incoming ball passes down through height `h_m` after its
    /// apex (the camera's clock), s.
    pub fn time_at_height(&self, h_m: f64) -> Option<f64> {
        let [c0, c1, c2] = self.up.c;
        // c2·τ² + c1·τ + (c0 − h) = 0, on the falling side (rate < 0).
        let disc = c1 * c1 - 4.0 * c2 * (c0 - h_m);
        if disc < 0.0 || c2.abs() < 1e-12 {
            return None;
        }
        let r = disc.sqrt();
        [(-c1 + r) / (2.0 * c2), (-c1 - r) / (2.0 * c2)]
            .into_iter()
            .map(|tau| self.up.t0 + tau)
            .filter(|t| self.up.rate(*t) < 0.0)
            .min_by(|a, b| {
                (a - self.last_t_s)
                    .abs()
                    .total_cmp(&(b - self.last_t_s).abs())
            })
    }
}

/// The contact from the incoming track and the outgoing detections (at
/// least 2, in time order): the outgoing track is a ballistic arc with
/// gravity and drag (`gravity_mps2`, `k_per_m`), fitted to the points;
/// the contact is where it meets the incoming track, between the incoming
/// track's last point and the first outgoing one.
pub fn observe_contact(
    incoming: &IncomingTrack,
    outgoing: &[Point],
    gravity_mps2: f64,
    k_per_m: f64,
) -> Option<ObservedContact> {
    if outgoing.len() < 2 {
        return None;
    }
    let t0 = outgoing[0].0;
    // The arc: x = x0 + vx·τ + ½ax·τ², h = h0 + vz·τ + ½az·τ², with the
    // drag's deceleration taken at the fitted velocity (two passes).
    let (mut ax, mut az) = (0.0, -gravity_mps2);
    let mut fit = None;
    for _ in 0..3 {
        let xs: Vec<(f64, f64)> = outgoing
            .iter()
            .map(|p| (p.0, p.1 - 0.5 * ax * (p.0 - t0).powi(2)))
            .collect();
        let hs: Vec<(f64, f64)> = outgoing
            .iter()
            .map(|p| (p.0, p.2 - 0.5 * az * (p.0 - t0).powi(2)))
            .collect();
        let x = fit_poly(&xs, t0, true)?;
        let h = fit_poly(&hs, t0, true)?;
        let (vx, vz) = (x.c[1], h.c[1]);
        let speed = vx.hypot(vz);
        ax = -k_per_m * speed * vx;
        az = -gravity_mps2 - k_per_m * speed * vz;
        fit = Some((x, h, ax, az));
    }
    let (x, h, ax, az) = fit?;
    let out_at = |t: f64| {
        let d = t - t0;
        (
            x.c[0] + x.c[1] * d + 0.5 * ax * d * d,
            h.c[0] + h.c[1] * d + 0.5 * az * d * d,
        )
    };
    let gap = |t: f64| {
        let (xi, hi) = incoming.at(t);
        let (xo, ho) = out_at(t);
        (xi - xo).hypot(hi - ho)
    };
    // The meeting: the least distance between the tracks over the interval
    // the contact must lie in (golden-section search).
    let (mut a, mut b) = (incoming.last_t_s.min(t0) - 0.005, t0);
    let g = 0.5 * (5f64.sqrt() - 1.0);
    for _ in 0..80 {
        let c = b - g * (b - a);
        let d = a + g * (b - a);
        if gap(c) < gap(d) {
            b = d;
        } else {
            a = c;
        }
    }
    let t_c = 0.5 * (a + b);
    let (xi, hi) = incoming.at(t_c);
    let rms = (outgoing
        .iter()
        .map(|p| {
            let (xo, ho) = out_at(p.0);
            (p.1 - xo).powi(2) + (p.2 - ho).powi(2)
        })
        .sum::<f64>()
        / outgoing.len() as f64)
        .sqrt();
    let d = t_c - t0;
    let v = (x.c[1] + ax * d, h.c[1] + az * d);
    let r = ObservedContact {
        t_camera_s: t_c,
        height_m: hi,
        across_m: xi,
        fall_speed_mps: -incoming.up.rate(t_c),
        exit_across_mps: v.0,
        exit_up_mps: v.1,
        outgoing_points: outgoing.len(),
        outgoing_rms_m: rms,
    };
    // The tracks must meet (within a few centimetres), or this is no contact.
    (gap(t_c) < 0.03 && r.fall_speed_mps > 0.0).then_some(r)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A ball falling at 3 m/s met at t = 1.0 s, 0.55 m up, leaving at
    /// (2.5, 2.5) m/s; frames every 1/30 s, the first at `phase`.
    fn track(phase: f64, noise_m: f64) -> (Vec<Point>, Vec<Point>) {
        let (g, k) = (9.81, 0.1);
        let tc = 1.0;
        let mut rng = 12345u64;
        let mut n = || {
            rng = rng
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((rng >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 2.0 * noise_m
        };
        let (mut inc, mut out) = (Vec::new(), Vec::new());
        for i in 0..40 {
            let t = 0.5 + phase + i as f64 / 30.0;
            if t < tc {
                let d = t - tc;
                inc.push((t, 0.002 * d + n(), 0.55 - 3.0 * d - 0.5 * g * d * d + n()));
            } else if t < tc + 0.15 {
                // Integrate the outgoing arc with drag, 0.1 ms steps.
                let (mut x, mut h, mut vx, mut vz) = (0.0, 0.55, 2.5, 2.5);
                let mut s = tc;
                while s < t {
                    let dt = (t - s).min(1e-4);
                    let sp = f64::hypot(vx, vz);
                    vx += -k * sp * vx * dt;
                    vz += (-g - k * sp * vz) * dt;
                    x += vx * dt;
                    h += vz * dt;
                    s += dt;
                }
                out.push((t, x + n(), h + n()));
            }
        }
        (inc, out)
    }

    #[test]
    fn the_contact_is_found_where_the_tracks_meet_whatever_the_frame_phase() {
        for phase in [0.0, 0.007, 0.015, 0.026, 0.033] {
            let (inc, out) = track(phase, 0.0005);
            let incoming = IncomingTrack::fit(&inc).unwrap();
            for p in &out {
                if let Some(on) = incoming.holds(p) {
                    assert!(!on || p.0 - 1.0 < 0.003, "{p:?} read as incoming");
                }
            }
            let c = observe_contact(&incoming, &out, 9.81, 0.1).unwrap();
            assert!((c.t_camera_s - 1.0).abs() < 1.5e-3, "phase {phase}: {c:?}");
            assert!((c.height_m - 0.55).abs() < 4e-3, "{c:?}");
            assert!((c.fall_speed_mps - 3.0).abs() < 0.1, "{c:?}");
            assert!((c.exit_across_mps - 2.5).abs() < 0.15, "{c:?}");
            assert!((c.exit_up_mps - 2.5).abs() < 0.15, "{c:?}");
        }
    }

    #[test]
    fn one_outgoing_point_or_tracks_that_never_meet_give_no_contact() {
        let (inc, out) = track(0.01, 0.0);
        let incoming = IncomingTrack::fit(&inc).unwrap();
        assert!(observe_contact(&incoming, &out[..1], 9.81, 0.1).is_none());
        let far: Vec<Point> = out.iter().map(|p| (p.0, p.1 + 0.5, p.2)).collect();
        assert!(observe_contact(&incoming, &far, 9.81, 0.1).is_none());
    }

    #[test]
    fn the_incoming_track_gives_when_the_ball_passed_a_height() {
        let (inc, _) = track(0.0, 0.0);
        let incoming = IncomingTrack::fit(&inc).unwrap();
        let t = incoming.time_at_height(0.55).unwrap();
        assert!((t - 1.0).abs() < 1e-3, "{t}");
    }
}
