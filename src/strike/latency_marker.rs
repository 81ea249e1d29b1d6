//! The camera's latency from the paddle swung through the view: a marker
//! (a ball fixed on the face's centre) moves across the image as the pan
//! follows a sine about the strike angle, and the encoders say where the
//! pan was at every period in device time. The frames' host stamps less
//! the latency must put the marker where the encoders had it; the latency
//! that does is the camera's, and nothing of the launcher is in it.
//!
//! Why not the launch alone ([`super::calibrate`]): the board's launch
//! event is the launcher firing, and the ball leaves the tube a delay later
//! (a solenoid's travel), which a launch-based fit cannot tell from the
//! camera's latency. Here the reference is the encoder.
//!
//! What this one confounds: the camera's stamp is taken as mid-exposure
//! plus latency (as the track fits take it), and the host's estimate of the
//! device clock; with a rolling shutter, the marker's row is taken to be
//! read the profile's `camera.readout_s` share of the way down the frame
//! (its error moves the latency by its share of the marker rows' delay),
//! and a streak's centroid is taken to be at mid-exposure (an exposure
//! weighted unevenly moves it). Both are in the interval. A marker off the face's centre, an encoder's zero and the
//! camera's scale and offset are fitted away (an offset and a scale across
//! the image), and a latency error moves the marker the opposite way on the
//! sine's two half-cycles, so it cannot be taken for either.
//!
//! Pure but for the rig and camera driven in [`observe_marker_sweeps`];
//! [`latency_from_marker`] is the fit.

use super::camera::StrikeCamera;
use super::sequence::Observation;
use crate::control::trajectory::{Quintic, Trajectory, MAX_SEGMENTS};
use crate::profile::{LineOfSight, Profile};
use crate::rig::{AxisId, BallEvent, Command, Rig, RigError, Telemetry};
use crate::vision::VisionError;
use nalgebra::Vector3;
use serde::Serialize;
use thiserror::Error;

/// The sweeps a calibration may use.
pub const SWEEPS: std::ops::RangeInclusive<u32> = 3..=100;
/// The rig's step while it sweeps, s.
const STEP_S: f64 = 0.01;
/// How long the pan takes to reach the sweep's centre, and back to rest, s.
const MOVE_S: f64 = 1.0;
/// The latencies searched, s.
const SEARCH_S: (f64, f64) = (-0.05, 0.30);
/// The coarse grid's step, s.
const GRID_S: f64 = 0.0005;
/// Detections this far above or below the marker's height are not it, m.
const HEIGHT_GATE_M: f64 = 0.15;
/// A sweep needs this many frames with the marker, moving.
const MIN_FRAMES: usize = 12;
/// The marker must cross at least this much of the image, m.
const MIN_SPAN_M: f64 = 0.03;
/// Stamps further than this many σ from the frame clock's line are left out.
const STAMP_CLIP_SIGMAS: f64 = 3.0;
/// One σ of what moves every sweep alike, and so is not in their spread, s:
/// the frame clock is taken at the camera's nominal period (a crystal's
/// 100 ppm is 0.2 ms over a 2 s sweep, end to end), and an encoder's zero
/// and the face's backlash put the marker off the model the same way each
/// time. [chosen] from those sizes; added to the interval in quadrature.
const SYSTEMATIC_SIGMA_S: f64 = 0.15e-3;
/// One σ of where in its exposure a moving marker's centroid is, as a
/// share of the exposure: a shutter's opening can weight the exposure
/// unevenly, so the streak's centroid is not at mid-exposure (a ramp from
/// 1 − a to 1 + a moves it a·E/6: a = 0.25 is E/24). [chosen] Added in
/// quadrature, as every sweep feels it alike.
const EXPOSURE_WEIGHT_SIGMA: f64 = 0.04;
/// One σ of the rolling shutter's readout, relative: a datasheet's line
/// time against the driver's timing mode (as the profile's `[uncertainty]`
/// for `camera.readout_s` says). [chosen] Times the marker rows' delay.
const READOUT_RELATIVE_SIGMA: f64 = 0.05;

#[derive(Debug, Error)]
pub enum MarkerError {
    #[error("--sweeps must be in 3..=100, got {0}")]
    Sweeps(u32),
    #[error("the rig: {0}")]
    Rig(#[from] RigError),
    #[error(transparent)]
    Vision(#[from] VisionError),
    #[error("sweep {sweep}: {reason}")]
    Sweep { sweep: u32, reason: String },
    #[error("sweep {sweep}: the rig tripped: {reason}")]
    Tripped { sweep: u32, reason: String },
    #[error("stopped after {done} of {of} sweeps")]
    Stopped { done: u32, of: u32 },
    #[error("{0}")]
    Fit(String),
}

/// The sweep the pan follows: a sine about the strike angle.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SweepShape {
    pub amplitude_rad: f64,
    pub freq_hz: f64,
    /// The sine's envelope rises over this, s.
    pub ramp_s: f64,
    pub duration_s: f64,
}

impl Default for SweepShape {
    fn default() -> Self {
        // ±0.3 rad at 0.2 m is ±6 cm across the image; 1.5 Hz is 0.57 m/s
        // at the centre, so 1 ms of latency is 0.57 mm (0.1 px at 3.5 m).
        // Two seconds fit the simulated camera's render-ahead window.
        Self {
            amplitude_rad: 0.3,
            freq_hz: 1.5,
            ramp_s: 0.3,
            duration_s: 2.0,
        }
    }
}

/// One encoder sample: rig (device) time, pan and tilt, rad.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct EncoderSample {
    pub t_s: f64,
    pub pan_rad: f64,
    pub tilt_rad: f64,
}

/// One frame with the marker: its index, host stamp on the rig's clock,
/// and where the marker was in the camera's plane (across, up), m.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MarkerFrame {
    pub index: u64,
    pub stamp_s: f64,
    pub across_m: f64,
    pub height_m: f64,
    /// The rolling shutter's delay at the marker's row, s: it was seen
    /// that much after its frame's middle row.
    pub row_delay_s: f64,
}

/// One sweep as the rig and its camera saw it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MarkerSweep {
    /// When the sine began, rig time.
    pub t0_s: f64,
    pub shape: SweepShape,
    pub samples: Vec<EncoderSample>,
    /// Every frame the camera handed over (index, stamp), marker or not.
    pub frame_stamps: Vec<(u64, f64)>,
    pub frames: Vec<MarkerFrame>,
}

/// Swing the pan `sweeps` times through the camera's view about the strike
/// angle, the tilt held where it is, and record the encoders and the
/// camera's detections. The rig is armed for it and disarmed after.
pub fn observe_marker_sweeps(
    p: &Profile,
    rig: &mut dyn Rig,
    camera: &mut dyn StrikeCamera,
    sweeps: u32,
    shape: SweepShape,
    progress: &mut dyn FnMut(u32, u32),
    stop: &dyn Fn() -> bool,
) -> Result<Vec<MarkerSweep>, MarkerError> {
    if !SWEEPS.contains(&sweeps) {
        return Err(MarkerError::Sweeps(sweeps));
    }
    let out = run_sweeps(p, rig, camera, sweeps, shape, progress, stop);
    let _ = rig.send(Command::Disarm);
    out
}

/// Sweeps the rig tripped in that are swept again, at most, per run.
const MAX_SWEEP_RETRIES: u32 = 2;

/// A move of the pan from `from` to `to` in `t` s, at rest at both ends.
fn glide(from_rad: f64, to_rad: f64, t_s: f64) -> Trajectory {
    let q = Quintic::join(0.0, t_s, [from_rad, 0.0, 0.0], [to_rad, 0.0, 0.0]);
    Trajectory::Piecewise {
        segments: [q; MAX_SEGMENTS],
        count: 1,
    }
}

/// Run the rig for `dt_s`, keeping every encoder sample in `samples`.
fn run_keep(
    rig: &mut dyn Rig,
    dt_s: f64,
    samples: &mut Vec<EncoderSample>,
    sweep: u32,
) -> Result<(), MarkerError> {
    for t in rig.run_for(dt_s)? {
        match t {
            Telemetry::Samples(s) => samples.extend(s.iter().map(|x| EncoderSample {
                t_s: x.t_s,
                pan_rad: x.position_rad[0],
                tilt_rad: x.position_rad[1],
            })),
            Telemetry::Refused { reason } => {
                return Err(MarkerError::Sweep {
                    sweep,
                    reason: format!("the rig refused: {reason}"),
                })
            }
            Telemetry::Trip(tr) => {
                return Err(MarkerError::Tripped {
                    sweep,
                    reason: tr.reason.describe().to_string(),
                })
            }
            _ => {}
        }
    }
    Ok(())
}

fn run_sweeps(
    p: &Profile,
    rig: &mut dyn Rig,
    camera: &mut dyn StrikeCamera,
    sweeps: u32,
    shape: SweepShape,
    progress: &mut dyn FnMut(u32, u32),
    stop: &dyn Fn() -> bool,
) -> Result<Vec<MarkerSweep>, MarkerError> {
    let centre = p.strike.pan_strike_angle_rad;
    let lead_s = rig.command_lead_s().max(0.0);
    let mut out = Vec::new();
    let mut obs: Vec<Observation> = Vec::new();
    // A sweep the rig tripped in (a host stall the board's watchdog
    // caught, say) is swept again from the start, a few times at most.
    let mut one = |i: u32| -> Result<MarkerSweep, MarkerError> {
        let n = i + 1;
        let stopped = || MarkerError::Stopped {
            done: i,
            of: sweeps,
        };
        rig.send(Command::Rearm)?;
        rig.send(Command::Arm)?;
        let mut samples = Vec::new();
        run_keep(rig, 0.05, &mut samples, n)?;
        let Some(at) = samples.last().copied() else {
            return Err(MarkerError::Sweep {
                sweep: n,
                reason: "no encoder samples from the rig in 50 ms".into(),
            });
        };
        rig.send(Command::SetPoint {
            axis: AxisId::Tilt,
            position_rad: at.tilt_rad,
        })?;
        // To the sweep's centre, then the sine.
        let t_glide = rig.now_s() + lead_s;
        rig.send(Command::FollowFrom {
            axis: AxisId::Pan,
            trajectory: Box::new(glide(at.pan_rad, centre, MOVE_S)),
            t0_s: t_glide,
        })?;
        while rig.now_s() < t_glide + MOVE_S + 0.2 {
            if stop() {
                return Err(stopped());
            }
            run_keep(rig, STEP_S, &mut samples, n)?;
        }
        samples.clear();
        let t0_s = rig.now_s() + lead_s + 0.1;
        rig.send(Command::FollowFrom {
            axis: AxisId::Pan,
            trajectory: Box::new(Trajectory::Sine {
                center_rad: centre,
                amplitude_rad: shape.amplitude_rad,
                freq_hz: shape.freq_hz,
                ramp_s: shape.ramp_s,
                duration_s: shape.duration_s,
            }),
            t0_s,
        })?;
        // The camera watches from the sine's start (as it would a launch).
        camera.on_launch(&BallEvent::Launched { t_s: t0_s })?;
        let mut frame_stamps = Vec::new();
        let mut frames = Vec::new();
        // The frames of the sweep's end reach the host a latency later.
        let end_s = t0_s + shape.duration_s + SEARCH_S.1 + 0.05;
        while rig.now_s() < end_s {
            if stop() {
                return Err(stopped());
            }
            run_keep(rig, STEP_S, &mut samples, n)?;
            obs.clear();
            camera.frames_until(rig.now_s(), &mut obs)?;
            for o in &obs {
                frame_stamps.push((o.index, o.t_s));
                if let Some((across_m, height_m)) = o.ball {
                    frames.push(MarkerFrame {
                        index: o.index,
                        stamp_s: o.t_s,
                        across_m,
                        height_m,
                        row_delay_s: o.row_delay_s,
                    });
                }
            }
        }
        camera.done();
        Ok(MarkerSweep {
            t0_s,
            shape,
            samples,
            frame_stamps,
            frames,
        })
    };
    let mut retries = 0;
    let mut i = 0;
    while i < sweeps {
        match one(i) {
            Ok(sweep) => {
                out.push(sweep);
                i += 1;
                progress(i, sweeps);
            }
            Err(MarkerError::Tripped { sweep, reason }) if retries < MAX_SWEEP_RETRIES => {
                retries += 1;
                tracing::warn!(
                    "latency sweep {sweep}: the rig tripped ({reason}); sweeping it again"
                );
            }
            Err(e) => return Err(e),
        }
    }
    // Back to rest.
    let mut tail = Vec::new();
    let t_back = rig.now_s() + lead_s;
    rig.send(Command::FollowFrom {
        axis: AxisId::Pan,
        trajectory: Box::new(glide(centre, p.strike.pan_rest_rad, MOVE_S)),
        t0_s: t_back,
    })?;
    while rig.now_s() < t_back + MOVE_S + 0.2 {
        run_keep(rig, STEP_S, &mut tail, sweeps)?;
    }
    Ok(out)
}

/// Where the marker is across the camera's image (from the launch point)
/// for the pan and tilt at `pan_rad`, `tilt_rad`, by the profile's
/// geometry: the face's centre, a ball's radius out along its normal.
pub fn marker_across_m(p: &Profile, pan_rad: f64, tilt_rad: f64) -> f64 {
    let a = p.strike.pan_strike_angle_rad;
    let r = p.paddle.radius_from_pan_axis_m;
    let radial_a = Vector3::new(a.cos(), a.sin(), 0.0);
    let swing_a = Vector3::new(-a.sin(), a.cos(), 0.0);
    let centre = Vector3::new(r * pan_rad.cos(), r * pan_rad.sin(), 0.0);
    let tangent = Vector3::new(-pan_rad.sin(), pan_rad.cos(), 0.0);
    let normal = tangent * tilt_rad.cos() + Vector3::z() * tilt_rad.sin();
    let d = centre + normal * (p.ball.diameter_m / 2.0) - radial_a * r;
    match p.strike.camera_line_of_sight {
        LineOfSight::Radial => d.dot(&swing_a),
        LineOfSight::Swing => d.dot(&radial_a),
    }
}

/// The fit's result.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MarkerLatencyFit {
    pub latency_s: f64,
    /// One σ, and the 95 % interval (Student's t over the sweeps, and the
    /// error every sweep shares).
    pub latency_sigma_s: f64,
    pub ci95_s: [f64; 2],
    /// Each sweep's own latency, s.
    pub per_sweep_latency_s: Vec<f64>,
    pub sweeps_used: usize,
    pub frames_used: usize,
    /// The marker's residual about the fit, RMS, m.
    pub residual_rms_m: f64,
    /// The fitted scale (the camera's against the profile's geometry) and
    /// offset across the image, m.
    pub scale: f64,
    pub offset_m: f64,
}

/// The pan and tilt at rig time `t_s`, linear between samples.
fn encoders_at(samples: &[EncoderSample], t_s: f64) -> Option<(f64, f64)> {
    let k = samples.partition_point(|s| s.t_s <= t_s);
    if k == 0 || k >= samples.len() {
        return None;
    }
    let (a, b) = (samples[k - 1], samples[k]);
    let w = if b.t_s > a.t_s {
        (t_s - a.t_s) / (b.t_s - a.t_s)
    } else {
        0.0
    };
    Some((
        a.pan_rad + w * (b.pan_rad - a.pan_rad),
        a.tilt_rad + w * (b.tilt_rad - a.tilt_rad),
    ))
}

/// The frames' stamps replaced by the frame clock's: a line through
/// (index, stamp) of every frame of the sweep at the camera's nominal
/// period (a webcam's crystal), its offset the clipped mean of the stamps'.
fn frame_clock(stamps: &[(u64, f64)], period_s: f64) -> Option<(u64, f64)> {
    let i0 = stamps.first()?.0;
    let offs: Vec<f64> = stamps
        .iter()
        .map(|(i, t)| t - period_s * (i - i0) as f64)
        .collect();
    let mut mean = offs.iter().sum::<f64>() / offs.len() as f64;
    for _ in 0..3 {
        let sd = (offs.iter().map(|o| (o - mean).powi(2)).sum::<f64>() / offs.len() as f64).sqrt();
        let kept: Vec<f64> = offs
            .iter()
            .copied()
            .filter(|o| (o - mean).abs() <= STAMP_CLIP_SIGMAS * sd.max(1e-6))
            .collect();
        if kept.is_empty() {
            break;
        }
        mean = kept.iter().sum::<f64>() / kept.len() as f64;
    }
    Some((i0, mean))
}

/// One sweep's points: (frame-clock time, marker across), those moving.
fn sweep_points(p: &Profile, s: &MarkerSweep) -> Vec<(f64, f64)> {
    let period_s = 1.0 / p.camera.frame_rate_hz;
    let Some((i0, t0)) = frame_clock(&s.frame_stamps, period_s) else {
        return Vec::new();
    };
    // The marker's height: the median of the detections'.
    let mut hs: Vec<f64> = s.frames.iter().map(|f| f.height_m).collect();
    hs.sort_by(f64::total_cmp);
    let Some(h_mid) = hs.get(hs.len() / 2).copied() else {
        return Vec::new();
    };
    let (start, end) = (s.t0_s, s.t0_s + s.shape.duration_s);
    s.frames
        .iter()
        .filter(|f| (f.height_m - h_mid).abs() <= HEIGHT_GATE_M)
        .map(|f| {
            let t = t0 + period_s * (f.index as f64 - i0 as f64) + f.row_delay_s;
            (t, f.across_m)
        })
        // Frames of the sine itself (whatever the latency), its ramp past.
        .filter(|(t, _)| *t >= start + s.shape.ramp_s && *t <= end + SEARCH_S.1)
        .collect()
}

/// Least squares of x on [g, 1]: scale, offset and the residual sum.
fn fit_line(g: &[f64], x: &[f64]) -> Option<(f64, f64, f64)> {
    let n = g.len() as f64;
    let (mg, mx) = (g.iter().sum::<f64>() / n, x.iter().sum::<f64>() / n);
    let sgg: f64 = g.iter().map(|v| (v - mg).powi(2)).sum();
    if sgg <= 0.0 {
        return None;
    }
    let sgx: f64 = g.iter().zip(x).map(|(a, b)| (a - mg) * (b - mx)).sum();
    let s = sgx / sgg;
    let o = mx - s * mg;
    let sse = g
        .iter()
        .zip(x)
        .map(|(a, b)| (b - (s * a + o)).powi(2))
        .sum();
    Some((s, o, sse))
}

/// The residual sum at latency `l` (with its best scale and offset), and
/// the points that the encoders cover.
fn sse_at(
    p: &Profile,
    s: &MarkerSweep,
    pts: &[(f64, f64)],
    l: f64,
) -> Option<(f64, f64, f64, usize)> {
    let (mut g, mut x) = (Vec::with_capacity(pts.len()), Vec::with_capacity(pts.len()));
    for (t, xv) in pts {
        if let Some((pan, tilt)) = encoders_at(&s.samples, t - l) {
            g.push(marker_across_m(p, pan, tilt));
            x.push(*xv);
        }
    }
    if g.len() < MIN_FRAMES {
        return None;
    }
    let (sc, o, sse) = fit_line(&g, &x)?;
    Some((sse, sc, o, g.len()))
}

/// One sweep's latency: a grid over the search range, then a parabola
/// through the best point and its neighbours.
fn sweep_latency(
    p: &Profile,
    s: &MarkerSweep,
    n: usize,
) -> Result<(f64, f64, f64, f64, usize), MarkerError> {
    let failed = |reason: String| MarkerError::Fit(format!("sweep {n}: {reason}"));
    let pts = sweep_points(p, s);
    if pts.len() < MIN_FRAMES {
        return Err(failed(format!(
            "the camera saw the marker in {} frames of the sweep (at least {MIN_FRAMES} are needed): is a marker fixed on the face, and the face in the camera's view?",
            pts.len()
        )));
    }
    let span = pts.iter().map(|p| p.1).fold(f64::NEG_INFINITY, f64::max)
        - pts.iter().map(|p| p.1).fold(f64::INFINITY, f64::min);
    if span < MIN_SPAN_M {
        return Err(failed(format!(
            "the marker crossed {:.1} cm of the image (at least {:.0} cm are needed): a camera looking along the swing does not see the sweep",
            span * 100.0,
            MIN_SPAN_M * 100.0
        )));
    }
    let steps = ((SEARCH_S.1 - SEARCH_S.0) / GRID_S).round() as usize;
    let grid: Vec<(f64, f64)> = (0..=steps)
        .filter_map(|k| {
            let l = SEARCH_S.0 + k as f64 * GRID_S;
            sse_at(p, s, &pts, l).map(|(sse, ..)| (l, sse))
        })
        .collect();
    let best = grid
        .iter()
        .enumerate()
        .min_by(|a, b| a.1 .1.total_cmp(&b.1 .1))
        .map(|(k, _)| k)
        .ok_or_else(|| failed("the encoders do not cover the frames".into()))?;
    let mut l = grid[best].0;
    if best > 0 && best + 1 < grid.len() {
        let (y0, y1, y2) = (grid[best - 1].1, grid[best].1, grid[best + 1].1);
        let den = y0 - 2.0 * y1 + y2;
        if den > 0.0 {
            l += 0.5 * GRID_S * (y0 - y2) / den;
        }
    }
    let (sse, scale, offset, used) = sse_at(p, s, &pts, l)
        .ok_or_else(|| failed("the encoders do not cover the frames".into()))?;
    Ok((l, sse, scale, offset, used))
}

/// The two-sided 97.5 % point of Student's t with `dof` degrees of freedom.
fn t975(dof: usize) -> f64 {
    const T: [f64; 10] = [
        12.71, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228,
    ];
    match dof {
        0 => f64::INFINITY,
        d if d <= T.len() => T[d - 1],
        d if d <= 20 => 2.086 + (2.228 - 2.086) * (20 - d) as f64 / 10.0,
        d if d <= 30 => 2.042 + (2.086 - 2.042) * (30 - d) as f64 / 10.0,
        _ => 1.96,
    }
}

/// The camera's latency from the sweeps: each sweep's own, then their
/// mean, with its σ and 95 % interval from their spread (the sweeps'
/// scatter is what a repeat of the calibration would see; Student's t over
/// them) and what no spread shows ([`SYSTEMATIC_SIGMA_S`]).
pub fn latency_from_marker(
    p: &Profile,
    sweeps: &[MarkerSweep],
) -> Result<MarkerLatencyFit, MarkerError> {
    let mut per = Vec::new();
    let (mut sse_sum, mut used, mut scale, mut offset) = (0.0, 0usize, 0.0, 0.0);
    let mut first_error = None;
    for (k, s) in sweeps.iter().enumerate() {
        match sweep_latency(p, s, k + 1) {
            Ok((l, sse, sc, o, n)) => {
                per.push(l);
                sse_sum += sse;
                used += n;
                scale += sc;
                offset += o;
            }
            Err(e) => {
                first_error.get_or_insert(e);
            }
        }
    }
    if per.len() < 2 {
        return Err(first_error.unwrap_or_else(|| {
            MarkerError::Fit(format!(
                "{} sweeps fitted; at least 2 are needed",
                per.len()
            ))
        }));
    }
    let n = per.len() as f64;
    let mean = per.iter().sum::<f64>() / n;
    let sd = (per.iter().map(|l| (l - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
    let spread = sd / n.sqrt();
    // What moves every sweep alike: the frame clock and the encoders
    // ([`SYSTEMATIC_SIGMA_S`]), where in its exposure the marker's
    // centroid is, and the readout's error times the marker's rows' delay.
    let frames: Vec<&MarkerFrame> = sweeps.iter().flat_map(|s| &s.frames).collect();
    let row_delay_s =
        frames.iter().map(|f| f.row_delay_s.abs()).sum::<f64>() / frames.len().max(1) as f64;
    let systematic = SYSTEMATIC_SIGMA_S
        .hypot(EXPOSURE_WEIGHT_SIGMA * p.camera.exposure_s)
        .hypot(READOUT_RELATIVE_SIGMA * row_delay_s);
    let sigma = spread.hypot(systematic);
    let h = (t975(per.len() - 1) * spread).hypot(1.96 * systematic);
    Ok(MarkerLatencyFit {
        latency_s: mean,
        latency_sigma_s: sigma,
        ci95_s: [mean - h, mean + h],
        sweeps_used: per.len(),
        frames_used: used,
        residual_rms_m: (sse_sum / used.max(1) as f64).sqrt(),
        scale: scale / n,
        offset_m: offset / n,
        per_sweep_latency_s: per,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A sweep drawn from the profile's own geometry, `latency_s` late,
    /// with a scale, an offset and stamp jitter.
    fn synthetic(p: &Profile, latency_s: f64, jitter_s: f64, seed: u64) -> MarkerSweep {
        use rand::SeedableRng;
        use rand_distr::{Distribution, Normal};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let jit = Normal::new(0.0, jitter_s.max(1e-12)).unwrap();
        let shape = SweepShape::default();
        let traj = Trajectory::Sine {
            center_rad: p.strike.pan_strike_angle_rad,
            amplitude_rad: shape.amplitude_rad,
            freq_hz: shape.freq_hz,
            ramp_s: shape.ramp_s,
            duration_s: shape.duration_s,
        };
        let t0_s = 1.0;
        let tilt = 0.9;
        let samples: Vec<EncoderSample> = (0..4000)
            .map(|k| {
                let t = k as f64 * 1e-3;
                EncoderSample {
                    t_s: t,
                    pan_rad: traj.sample((t - t0_s).max(0.0)).position_rad,
                    tilt_rad: tilt,
                }
            })
            .collect();
        let period = 1.0 / p.camera.frame_rate_hz;
        let (mut stamps, mut frames) = (Vec::new(), Vec::new());
        for i in 0..100u64 {
            let t_mid = 0.9 + i as f64 * period;
            let stamp = t_mid + latency_s + jit.sample(&mut rng);
            stamps.push((i, stamp));
            let pan = traj.sample((t_mid - t0_s).max(0.0)).position_rad;
            frames.push(MarkerFrame {
                index: i,
                stamp_s: stamp,
                across_m: 1.02 * marker_across_m(p, pan, tilt) + 0.004,
                height_m: 0.5,
                row_delay_s: 0.0,
            });
        }
        MarkerSweep {
            t0_s,
            shape,
            samples,
            frame_stamps: stamps,
            frames,
        }
    }

    #[test]
    fn the_fit_finds_the_latency_the_frames_were_stamped_with() {
        let p = crate::profile::parse(crate::profile::EMBEDDED_DEFAULT, "x")
            .unwrap()
            .profile;
        for latency_s in [0.012, 0.030, 0.057] {
            let sweeps: Vec<_> = (0..4).map(|k| synthetic(&p, latency_s, 0.003, k)).collect();
            let f = latency_from_marker(&p, &sweeps).unwrap();
            assert!((f.latency_s - latency_s).abs() < 1e-3, "{latency_s}: {f:?}");
            assert!(
                f.ci95_s[0] <= latency_s && latency_s <= f.ci95_s[1],
                "{f:?}"
            );
            assert!((f.scale - 1.02).abs() < 0.01, "{f:?}");
        }
    }

    #[test]
    fn no_marker_in_view_is_an_error_that_says_so() {
        let p = crate::profile::parse(crate::profile::EMBEDDED_DEFAULT, "x")
            .unwrap()
            .profile;
        let mut s = synthetic(&p, 0.03, 0.0, 1);
        s.frames.clear();
        let e = latency_from_marker(&p, &[s.clone(), s])
            .unwrap_err()
            .to_string();
        assert!(e.contains("marker"), "{e}");
    }

    #[test]
    fn the_marker_moves_across_the_image_with_the_pan() {
        let p = crate::profile::parse(crate::profile::EMBEDDED_DEFAULT, "x")
            .unwrap()
            .profile;
        let a = p.strike.pan_strike_angle_rad;
        let d = marker_across_m(&p, a + 0.1, 0.9) - marker_across_m(&p, a - 0.1, 0.9);
        // About r·0.2 rad.
        assert!(
            (d.abs() - 0.2 * p.paddle.radius_from_pan_axis_m).abs() < 0.01,
            "{d}"
        );
    }
}
