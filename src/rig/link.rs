//! The translation between the rig's own types (`Command`, `Sample`, `Trip`,
//! `Trajectory`) and the serial protocol's messages (`rigproto`), in one
//! place so the host (`SerialRig`) and the emulated device (`emulator`)
//! cannot disagree about a unit, a sign or a rounding.
//!
//! Trajectories are the one non-trivial piece: the protocol carries only
//! quintic segments stamped in device time, so a piecewise quintic goes
//! across as its own segments and any other reference (the tracking sine) is
//! cut into short quintic Hermite pieces that match its position, velocity
//! and acceleration at both ends of each piece (so the reference and its
//! feed-forward stay continuous; the error inside a 20 ms piece of a 2 Hz,
//! 1 rad sine is below 10⁻⁷ rad).
//!
//! The conversions the board needs too (axes, modes, controllers, faults,
//! device µs, the LQG and model-based designs, segments back into a
//! trajectory) live in the board's crate, `rigboard::convert`, and are
//! re-exported here.

use super::{AxisId, Trip, TripReason};
use crate::control::trajectory::{Quintic, Trajectory, MAX_SEGMENTS};
use rigproto as proto;

pub use rigboard::convert::{
    axis_from_proto, axis_to_proto, controller_from_proto, controller_to_proto, lqg_from_proto,
    lqg_to_proto, mode_from_proto, mode_to_proto, tilt_model_from_proto, tilt_model_to_proto,
    trajectory_from_segments, trip_reason_to_fault, us_from_s,
};

/// Length of the pieces a non-piecewise trajectory is cut into.
pub const SEGMENT_PIECE_S: f64 = 0.02;

/// A device fault as the host's `Trip`. The kinds the simulated loop has no
/// reason for (overrun, encoder, amplifier) become e-stops: all of them stop
/// the rig the same way, and the refusal text names the real kind.
pub fn fault_to_trip(f: &proto::Fault) -> Trip {
    let reason = match f.kind {
        proto::FaultKind::EStop => TripReason::EStop,
        proto::FaultKind::VelocityLimit => TripReason::VelocityLimit,
        proto::FaultKind::PositionLimit => TripReason::PositionLimit,
        proto::FaultKind::FollowingError => TripReason::FollowingError,
        proto::FaultKind::Watchdog => TripReason::Watchdog,
        proto::FaultKind::LoopOverrun
        | proto::FaultKind::EncoderError
        | proto::FaultKind::AmplifierFault => TripReason::EStop,
    };
    Trip {
        reason,
        axis: f.axis.map(axis_from_proto),
        t_s: f.device_time_us as f64 * 1e-6,
        value: f.value as f64,
    }
}

/// CLOCK_MONOTONIC now, µs: the clock both ends of a pty share, so a test
/// can check the host's clock estimate against the emulator's truth.
pub fn monotonic_us() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes one timespec.
    unsafe {
        libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts);
    }
    ts.tv_sec as u64 * 1_000_000 + ts.tv_nsec as u64 / 1_000
}

/// Ask for real-time (SCHED_FIFO) priority for the calling thread, and the
/// threads it then starts, which inherit it. The link's deadlines (2 ms
/// heartbeats, a 20 ms watchdog) are real-time ones, and on a busy host a
/// thread at normal priority can wait tens of ms for a core. These threads
/// sleep nearly all the time, so the priority costs other work little; and
/// the kernel's RT throttling caps them anyway. Best effort: false when not
/// permitted (no CAP_SYS_NICE or RLIMIT_RTPRIO), and nothing changes.
pub fn request_realtime_priority(priority: i32) -> bool {
    #[cfg(target_os = "linux")]
    {
        let param = libc::sched_param {
            sched_priority: priority,
        };
        // SAFETY: sets the calling thread's policy from a valid parameter.
        unsafe { libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &param) == 0 }
    }
    #[cfg(not(target_os = "linux"))]
    {
        let _ = priority;
        false
    }
}

/// Move the calling thread to the ordinary scheduler at a low priority
/// (nice `nice`): for bulk work spawned from a real-time thread (which it
/// would otherwise inherit), so that it never holds up the loop or the link.
pub fn request_background_priority(nice: i32) -> bool {
    #[cfg(target_os = "linux")]
    {
        let param = libc::sched_param { sched_priority: 0 };
        // SAFETY: sets the calling thread's policy from a valid parameter;
        // setpriority on the thread's own id changes only its nice value.
        unsafe {
            let policy =
                libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_OTHER, &param) == 0;
            let tid = libc::syscall(libc::SYS_gettid) as libc::id_t;
            policy && libc::setpriority(libc::PRIO_PROCESS, tid, nice) == 0
        }
    }
    #[cfg(not(target_os = "linux"))]
    {
        let _ = nice;
        false
    }
}

fn coefficients(q: &Quintic) -> [f32; 6] {
    q.c.map(|c| c as f32)
}

/// The protocol segments of `traj` for `axis`, its time 0 at device time
/// `start_us`. The first segment replaces whatever the axis had queued.
pub fn trajectory_segments(
    axis: AxisId,
    traj: &Trajectory,
    start_us: u64,
) -> Vec<proto::TrajectorySegment> {
    let mk = |t0_s: f64, q: &Quintic| proto::TrajectorySegment {
        axis: axis_to_proto(axis),
        replace: false,
        start_time_us: start_us.saturating_add(us_from_s(t0_s)),
        duration_us: us_from_s(q.duration_s).min(u32::MAX as u64) as u32,
        coefficients: coefficients(q),
    };
    let mut out = Vec::new();
    match traj {
        Trajectory::Piecewise { segments, count } => {
            let n = (*count).clamp(1, MAX_SEGMENTS);
            for q in &segments[..n] {
                out.push(mk(q.t0_s, q));
            }
        }
        Trajectory::Sine { .. } => {
            let end = traj.duration_s().max(0.0);
            let pieces = (end / SEGMENT_PIECE_S).ceil().max(1.0) as usize;
            let h = end / pieces as f64;
            for k in 0..pieces {
                let t0 = k as f64 * h;
                let a = traj.sample(t0);
                let b = traj.sample(t0 + h);
                let q = Quintic::join(
                    t0,
                    h,
                    [a.position_rad, a.velocity_rad_s, a.accel_rad_s2],
                    [b.position_rad, b.velocity_rad_s, b.accel_rad_s2],
                );
                out.push(mk(t0, &q));
            }
        }
    }
    // Start and duration are rounded to µs each: a piece rounded long
    // would overlap the next one's start by a microsecond, which the board
    // refuses (OutOfOrder). Consecutive pieces end where the next starts.
    for k in 1..out.len() {
        let (prev_start, next_start) = (out[k - 1].start_time_us, out[k].start_time_us);
        let prev_end = prev_start.saturating_add(out[k - 1].duration_us as u64);
        if next_start >= prev_start && prev_end > next_start && prev_end - next_start <= 2 {
            out[k - 1].duration_us = (next_start - prev_start) as u32;
        }
    }
    if let Some(first) = out.first_mut() {
        first.replace = true;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn piecewise_segments_never_overlap_after_rounding() {
        // Pieces whose start and length each round up a microsecond.
        let mut all = [Quintic::default(); MAX_SEGMENTS];
        all[0] = Quintic {
            t0_s: 0.0,
            duration_s: 0.200_000_6,
            c: [0.0; 6],
        };
        all[1] = Quintic {
            t0_s: 0.200_000_6,
            duration_s: 0.100_000_6,
            c: [0.0; 6],
        };
        all[2] = Quintic {
            t0_s: 0.300_001_2,
            duration_s: 0.0,
            c: [0.0; 6],
        };
        let traj = Trajectory::Piecewise {
            segments: all,
            count: 3,
        };
        let segs = trajectory_segments(AxisId::Pan, &traj, 5_000_000);
        assert_eq!(segs.len(), 3);
        for w in segs.windows(2) {
            assert_eq!(
                w[0].start_time_us + w[0].duration_us as u64,
                w[1].start_time_us,
                "{w:?}"
            );
        }
        assert_eq!(segs[2].start_time_us, 5_300_001);
    }

    #[test]
    fn sine_pieces_match_the_sine() {
        let traj = Trajectory::Sine {
            center_rad: 0.0,
            amplitude_rad: 1.0,
            freq_hz: 2.0,
            ramp_s: 0.25,
            duration_s: 1.0,
        };
        let segs = trajectory_segments(AxisId::Pan, &traj, 1_000_000);
        assert_eq!(segs.len(), 50);
        assert!(segs[0].replace && !segs[1].replace);
        let mut worst: f64 = 0.0;
        for w in segs.windows(3) {
            let (t, t0) = trajectory_from_segments(w).unwrap();
            for k in 0..60 {
                let dev_s = t0 + k as f64 * 1e-3;
                let p = t.sample(dev_s - t0).position_rad;
                let r = traj.sample(dev_s - 1.0).position_rad;
                // The sine stops dead at its end (velocity jumps to zero);
                // the last piece joins it smoothly instead: compare before it.
                if dev_s - 1.0 < traj.duration_s() - 0.02 {
                    worst = worst.max((p - r).abs());
                }
            }
        }
        // f32 coefficients bound it, not the Hermite fit.
        assert!(worst < 2e-6, "worst {worst}");
    }
}
