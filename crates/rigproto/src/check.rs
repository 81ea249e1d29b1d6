//! What a receiver of device frames believes: the plausibility checks a host
//! applies to a board's `HelloAck` and `Telemetry` after decoding them.
//!
//! Decoding (`decoder`, `message`) proves a frame is intact and has the
//! type's layout; it says nothing about whether its numbers make sense. A
//! board with a firmware bug, a wrong build, or a proxy rewriting frames
//! with good CRCs can send a HelloAck with `counts_per_rev = 0` (every
//! position then divides by zero), NaN limits, a servo period of 0, or
//! telemetry with NaN torques and encoder counts that jump a million
//! turns in a millisecond. A host that takes those at face value reports
//! confident nonsense. These checks (`docs/protocol.md` §10.1) are the
//! host's edge: each failure names the message, the axis and the field,
//! the value and the rule it broke. No allocation, no `std`.

use crate::frame::{CRC_LEN, HEADER_LEN};
use crate::message::{
    Axis, AxisLimits, HelloAck, MessageKind, TelemetryBatch, TelemetrySample, MAX_SAMPLES_PER_BATCH,
};
use core::fmt;

/// The shortest servo period a HelloAck may give, µs (20 kHz).
pub const MIN_SERVO_PERIOD_US: u16 = 50;
/// The longest servo period a HelloAck may give, µs (10 Hz).
pub const MAX_SERVO_PERIOD_US: u16 = 50_000;
/// The longest board watchdog a HelloAck may give, µs (10 s).
pub const MAX_WATCHDOG_US: u32 = 10_000_000;
/// Encoder resolution a HelloAck may give, counts per revolution.
pub const COUNTS_PER_REV_RANGE: (u32, u32) = (4, 1 << 30);
/// A multi-turn count beyond this magnitude is in the outer half of the
/// 32-bit counter: about to wrap, or garbage.
pub const MAX_ABS_COUNTS: i32 = 1 << 30;
/// Telemetry velocities beyond this multiple of the axis's velocity limit
/// are not believed (the board trips a driven axis at 1×).
pub const VELOCITY_SLACK: f64 = 10.0;
/// Between two samples an encoder may move at most this multiple of the
/// velocity limit times the time between them, plus [`JUMP_SLACK_COUNTS`].
pub const JUMP_SLACK: f64 = 10.0;
/// Counts an encoder may move between two samples whatever the velocity.
pub const JUMP_SLACK_COUNTS: f64 = 4.0;

/// The rule a value broke.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Rule {
    /// NaN or infinite.
    NotFinite,
    /// Zero or negative where only a positive value makes sense.
    NotPositive,
    /// Outside `[min, max]`.
    OutOfRange { min: f64, max: f64 },
    /// A minimum not below its maximum (`max` is the maximum's value).
    NotBelow { max: f64 },
    /// A version the other end cannot speak: outside `[min, max]`.
    Version { min: u8, max: u8 },
    /// An encoder moved `jump_rad` in `dt_us`, faster than the axis can.
    Jump { jump_rad: f64, dt_us: u64 },
    /// A sample time earlier than (or equal to) the previous sample's.
    TimeBackwards { previous_us: u64 },
}

impl fmt::Display for Rule {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Rule::NotFinite => write!(f, "not a finite number"),
            Rule::NotPositive => write!(f, "must be positive"),
            Rule::OutOfRange { min, max } => write!(f, "outside [{min}, {max}]"),
            Rule::NotBelow { max } => write!(f, "not below the maximum {max}"),
            Rule::Version { min, max } => write!(f, "this host speaks versions {min}..={max}"),
            Rule::Jump { jump_rad, dt_us } => write!(
                f,
                "a jump of {jump_rad:.3e} rad in {dt_us} µs, faster than the axis can move"
            ),
            Rule::TimeBackwards { previous_us } => {
                write!(f, "not after the previous sample's {previous_us} µs")
            }
        }
    }
}

/// A device frame's field that the host does not believe.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Implausible {
    pub kind: MessageKind,
    /// The axis whose field it is (limits, counts, torques), if any.
    pub axis: Option<Axis>,
    /// The field's name as `docs/protocol.md` spells it.
    pub field: &'static str,
    /// Its value (integers as floats).
    pub value: f64,
    pub rule: Rule,
}

impl fmt::Display for Implausible {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{:?} ", self.kind)?;
        match self.axis {
            Some(Axis::Pan) => write!(f, "pan ")?,
            Some(Axis::Tilt) => write!(f, "tilt ")?,
            None => {}
        }
        write!(f, "{} = {}: {}", self.field, self.value, self.rule)
    }
}

impl core::error::Error for Implausible {}

fn bad(
    kind: MessageKind,
    axis: Option<Axis>,
    field: &'static str,
    value: f64,
    rule: Rule,
) -> Implausible {
    Implausible {
        kind,
        axis,
        field,
        value,
        rule,
    }
}

fn positive(
    kind: MessageKind,
    axis: Option<Axis>,
    field: &'static str,
    v: f32,
) -> Result<(), Implausible> {
    let v = f64::from(v);
    if !v.is_finite() {
        return Err(bad(kind, axis, field, v, Rule::NotFinite));
    }
    if v <= 0.0 {
        return Err(bad(kind, axis, field, v, Rule::NotPositive));
    }
    Ok(())
}

fn finite(
    kind: MessageKind,
    axis: Option<Axis>,
    field: &'static str,
    v: f32,
) -> Result<(), Implausible> {
    let v = f64::from(v);
    if v.is_finite() {
        Ok(())
    } else {
        Err(bad(kind, axis, field, v, Rule::NotFinite))
    }
}

fn within<T: Into<f64> + PartialOrd + Copy>(
    kind: MessageKind,
    axis: Option<Axis>,
    field: &'static str,
    v: T,
    min: T,
    max: T,
) -> Result<(), Implausible> {
    if v < min || v > max {
        return Err(bad(
            kind,
            axis,
            field,
            v.into(),
            Rule::OutOfRange {
                min: min.into(),
                max: max.into(),
            },
        ));
    }
    Ok(())
}

/// One axis's limits: sane on their own.
pub fn check_axis_limits(axis: Axis, l: &AxisLimits) -> Result<(), Implausible> {
    let k = MessageKind::HelloAck;
    let a = Some(axis);
    let (lo, hi) = COUNTS_PER_REV_RANGE;
    within(k, a, "counts_per_rev", l.counts_per_rev, lo, hi)?;
    positive(k, a, "torque_limit_nm", l.torque_limit_nm)?;
    positive(k, a, "velocity_limit_rad_s", l.velocity_limit_rad_s)?;
    finite(k, a, "position_min_rad", l.position_min_rad)?;
    finite(k, a, "position_max_rad", l.position_max_rad)?;
    if l.position_min_rad >= l.position_max_rad {
        return Err(bad(
            k,
            a,
            "position_min_rad",
            l.position_min_rad.into(),
            Rule::NotBelow {
                max: l.position_max_rad.into(),
            },
        ));
    }
    positive(k, a, "torque_per_volt_nm_per_v", l.torque_per_volt_nm_per_v)?;
    positive(k, a, "max_voltage_v", l.max_voltage_v)?;
    Ok(())
}

/// A HelloAck answering a Hello for versions `host_min..=host_max`: its
/// chosen version one both ends speak, its timing and frame sizes usable,
/// each axis's limits sane. (Version 0, "no version in common", is the
/// negotiation's own answer and is refused before this by the caller.)
pub fn check_hello_ack(a: &HelloAck, host_min: u8, host_max: u8) -> Result<(), Implausible> {
    let k = MessageKind::HelloAck;
    let version = |field, v: u8, min: u8, max: u8| {
        if v < min || v > max {
            Err(bad(k, None, field, v.into(), Rule::Version { min, max }))
        } else {
            Ok(())
        }
    };
    version("version", a.version, host_min, host_max)?;
    if a.device_min_version > a.device_max_version {
        return Err(bad(
            k,
            None,
            "device_min_version",
            a.device_min_version.into(),
            Rule::NotBelow {
                max: a.device_max_version.into(),
            },
        ));
    }
    within(
        k,
        None,
        "version",
        a.version,
        a.device_min_version,
        a.device_max_version,
    )?;
    within(
        k,
        None,
        "servo_period_us",
        a.servo_period_us,
        MIN_SERVO_PERIOD_US,
        MAX_SERVO_PERIOD_US,
    )?;
    within(
        k,
        None,
        "samples_per_batch",
        a.samples_per_batch,
        1,
        MAX_SAMPLES_PER_BATCH as u8,
    )?;
    within(
        k,
        None,
        "watchdog_timeout_us",
        a.watchdog_timeout_us,
        1,
        MAX_WATCHDOG_US,
    )?;
    // The host's largest command (SetLqg) must fit the device's buffer.
    let largest_command =
        HEADER_LEN + CRC_LEN + MessageKind::SetLqg.fixed_payload_len().unwrap_or(0);
    within(
        k,
        None,
        "device_max_frame_len",
        a.device_max_frame_len,
        largest_command as u16,
        u16::MAX,
    )?;
    for axis in Axis::ALL {
        check_axis_limits(axis, &a.axes[axis.index()])?;
    }
    Ok(())
}

/// Checks a session's telemetry against the limits its HelloAck gave,
/// sample after sample: every number finite, encoder counts within the
/// counter's safe half and moving no faster than the axis can, velocity
/// estimates within [`VELOCITY_SLACK`] × the limit, torques within the
/// torque limit (they are reported after clamping), times increasing,
/// batches no longer than `samples_per_batch`. Holds the previous sample,
/// so make one per session (a new HelloAck starts afresh).
#[derive(Debug, Clone, Copy)]
pub struct TelemetryChecker {
    limits: [AxisLimits; 2],
    samples_per_batch: u8,
    last: Option<(u64, [i32; 2])>,
}

impl TelemetryChecker {
    /// For a session whose HelloAck passed [`check_hello_ack`].
    pub fn new(ack: &HelloAck) -> Self {
        Self {
            limits: ack.axes,
            samples_per_batch: ack.samples_per_batch,
            last: None,
        }
    }

    /// Check a batch; on success its last sample becomes the reference for
    /// the next. A refused batch leaves the reference as it was.
    pub fn check_batch(&mut self, b: &TelemetryBatch) -> Result<(), Implausible> {
        let k = MessageKind::Telemetry;
        let n = b.samples().len();
        if n > usize::from(self.samples_per_batch) {
            return Err(bad(
                k,
                None,
                "n",
                n as f64,
                Rule::OutOfRange {
                    min: 0.0,
                    max: self.samples_per_batch.into(),
                },
            ));
        }
        let mut last = self.last;
        for s in b.samples() {
            self.check_sample(s, last)?;
            last = Some((s.time_us, s.counts));
        }
        self.last = last;
        Ok(())
    }

    fn check_sample(
        &self,
        s: &TelemetrySample,
        last: Option<(u64, [i32; 2])>,
    ) -> Result<(), Implausible> {
        let k = MessageKind::Telemetry;
        if let Some((t, _)) = last {
            if s.time_us <= t {
                return Err(bad(
                    k,
                    None,
                    "time_us",
                    s.time_us as f64,
                    Rule::TimeBackwards { previous_us: t },
                ));
            }
        }
        for axis in Axis::ALL {
            let i = axis.index();
            let a = Some(axis);
            let l = &self.limits[i];
            finite(k, a, "torque_nm", s.torque_nm[i])?;
            finite(k, a, "velocity_est_rad_s", s.velocity_est_rad_s[i])?;
            finite(k, a, "reference_rad", s.reference_rad[i])?;
            let counts = s.counts[i];
            within(k, a, "counts", counts, -MAX_ABS_COUNTS, MAX_ABS_COUNTS)?;
            let torque_max = f64::from(l.torque_limit_nm) * (1.0 + 1e-6) + 1e-9;
            within(
                k,
                a,
                "torque_nm",
                f64::from(s.torque_nm[i]),
                -torque_max,
                torque_max,
            )?;
            let v_max = f64::from(l.velocity_limit_rad_s) * VELOCITY_SLACK;
            within(
                k,
                a,
                "velocity_est_rad_s",
                f64::from(s.velocity_est_rad_s[i]),
                -v_max,
                v_max,
            )?;
            if let Some((t, c)) = last {
                let rad_per_count = core::f64::consts::TAU / f64::from(l.counts_per_rev.max(1));
                let dt_us = s.time_us.saturating_sub(t);
                let moved = (i64::from(counts) - i64::from(c[i])).unsigned_abs() as f64;
                let allowed = f64::from(l.velocity_limit_rad_s) * JUMP_SLACK * dt_us as f64 * 1e-6
                    / rad_per_count
                    + JUMP_SLACK_COUNTS;
                if moved > allowed {
                    return Err(bad(
                        k,
                        a,
                        "counts",
                        counts.into(),
                        Rule::Jump {
                            jump_rad: moved * rad_per_count,
                            dt_us,
                        },
                    ));
                }
            }
        }
        Ok(())
    }
}
