//! Telemetry: per-period samples in batches, and their codec.

use super::*;
use crate::wire::{OutOfSpace, Reader, Writer};
use crate::{EncodeError, MessageError};

/// Per-period flags of a telemetry sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SampleFlags {
    pub armed: bool,
    pub fault_latched: bool,
    /// The controller asked for more than the torque limit this period.
    pub torque_clamped: [bool; 2],
    /// The launcher fired this period.
    pub launched: bool,
    /// This period started late (the previous one overran).
    pub overrun: bool,
}

impl SampleFlags {
    fn bits(self) -> u8 {
        (self.armed as u8)
            | (self.fault_latched as u8) << 1
            | (self.torque_clamped[0] as u8) << 2
            | (self.torque_clamped[1] as u8) << 3
            | (self.launched as u8) << 4
            | (self.overrun as u8) << 5
    }
    fn from_bits(b: u8) -> Self {
        Self {
            armed: b & 1 != 0,
            fault_latched: b & (1 << 1) != 0,
            torque_clamped: [b & (1 << 2) != 0, b & (1 << 3) != 0],
            launched: b & (1 << 4) != 0,
            overrun: b & (1 << 5) != 0,
        }
    }
}

/// One servo period's record.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TelemetrySample {
    /// Device time the encoders were read.
    pub time_us: u64,
    pub counts: [i32; 2],
    /// Torque commanded to the amplifiers after clamping.
    pub torque_nm: [f32; 2],
    pub velocity_est_rad_s: [f32; 2],
    /// The reference position the loop followed.
    pub reference_rad: [f32; 2],
    pub mode: [AxisMode; 2],
    pub controller: [ControllerKind; 2],
    pub flags: SampleFlags,
}

impl TelemetrySample {
    /// Bits 0–1 pan mode, 2–3 tilt mode, 4 pan on LQG, 5 tilt on LQG,
    /// 6 tilt on the model controller, 7 pan on the model controller.
    fn mode_bits(&self) -> u8 {
        let on = |c: ControllerKind, k: ControllerKind, bit: u8| u8::from(c == k) << bit;
        (self.mode[0] as u8)
            | (self.mode[1] as u8) << 2
            | on(self.controller[0], ControllerKind::Lqg, 4)
            | on(self.controller[1], ControllerKind::Lqg, 5)
            | on(self.controller[1], ControllerKind::Model, 6)
            | on(self.controller[0], ControllerKind::Model, 7)
    }
}

/// A batch of consecutive samples (the device sends one per
/// `samples_per_batch` periods). Fixed capacity, no allocation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TelemetryBatch {
    /// Device time this frame's first byte went to the UART (the clock-sync
    /// timestamp; within 65.535 ms after the first sample).
    pub tx_time_us: u64,
    /// Samples the device could not send since the previous batch (saturating).
    pub dropped_samples: u16,
    /// The device's count of frames from the host it rejected (bad
    /// stuffing, length or CRC), wrapping: the host's only news of commands
    /// lost on the way.
    pub rx_errors: u16,
    samples: [TelemetrySample; MAX_SAMPLES_PER_BATCH],
    count: u8,
}

impl Default for TelemetryBatch {
    fn default() -> Self {
        Self::new(0)
    }
}

/// The batch already holds [`MAX_SAMPLES_PER_BATCH`] samples.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BatchFull;

impl TelemetryBatch {
    pub fn new(tx_time_us: u64) -> Self {
        Self {
            tx_time_us,
            dropped_samples: 0,
            rx_errors: 0,
            samples: [TelemetrySample::default(); MAX_SAMPLES_PER_BATCH],
            count: 0,
        }
    }

    pub fn push(&mut self, s: TelemetrySample) -> Result<(), BatchFull> {
        let slot = self.samples.get_mut(self.count as usize).ok_or(BatchFull)?;
        *slot = s;
        self.count += 1;
        Ok(())
    }

    pub fn samples(&self) -> &[TelemetrySample] {
        &self.samples[..self.count as usize]
    }

    /// The base time the samples' offsets are relative to on the wire: the
    /// first sample's time, or the transmit time of an empty batch.
    pub fn base_time_us(&self) -> u64 {
        self.samples()
            .first()
            .map_or(self.tx_time_us, |s| s.time_us)
    }
}

pub(super) fn encode_telemetry(w: &mut Writer<'_>, b: &TelemetryBatch) -> Result<(), EncodeError> {
    let base = b.base_time_us();
    let offset = |t: u64, field: &'static str| -> Result<u16, EncodeError> {
        t.checked_sub(base)
            .and_then(|d| u16::try_from(d).ok())
            .ok_or(EncodeError::TimeOutOfRange {
                field,
                time_us: t,
                base_time_us: base,
            })
    };
    let tx_offset = offset(b.tx_time_us, "tx_time_us")?;
    // Check every offset before writing, so a failed encode writes nothing useful.
    for s in b.samples() {
        offset(s.time_us, "sample time_us")?;
    }
    w.u64(base)?;
    w.u16(tx_offset)?;
    w.u8(b.samples().len() as u8)?;
    w.zeros(1)?;
    w.u16(b.dropped_samples)?;
    w.u16(b.rx_errors)?;
    for s in b.samples() {
        w.u16(offset(s.time_us, "sample time_us")?)?;
        w.u8(s.mode_bits())?;
        w.u8(s.flags.bits())?;
        for v in s.counts {
            w.i32(v)?;
        }
        for v in s
            .torque_nm
            .iter()
            .chain(s.velocity_est_rad_s.iter())
            .chain(s.reference_rad.iter())
        {
            w.f32(*v)?;
        }
    }
    Ok(())
}

pub(super) fn decode_telemetry(payload: &[u8]) -> Result<TelemetryBatch, MessageError> {
    let kind = MessageKind::Telemetry;
    let bad_len = |expected: usize| MessageError::BadLength {
        kind,
        expected,
        actual: payload.len(),
    };
    let mut r = Reader::new(payload);
    let short = |_: OutOfSpace| bad_len(TELEMETRY_HEADER_LEN);
    let base = r.u64().map_err(short)?;
    let tx_offset = r.u16().map_err(short)?;
    let count = r.u8().map_err(short)?;
    r.skip(1).map_err(short)?;
    let dropped_samples = r.u16().map_err(short)?;
    let rx_errors = r.u16().map_err(short)?;
    if count as usize > MAX_SAMPLES_PER_BATCH {
        return Err(MessageError::BadField {
            kind,
            field: "sample count",
            value: count,
        });
    }
    let expected = TELEMETRY_HEADER_LEN + count as usize * SAMPLE_LEN;
    if payload.len() != expected {
        return Err(bad_len(expected));
    }
    let short = |_: OutOfSpace| bad_len(expected);
    let mut batch = TelemetryBatch::new(base.wrapping_add(u64::from(tx_offset)));
    batch.dropped_samples = dropped_samples;
    batch.rx_errors = rx_errors;
    for _ in 0..count {
        let time_offset = r.u16().map_err(short)?;
        let mode_bits = r.u8().map_err(short)?;
        let flags = SampleFlags::from_bits(r.u8().map_err(short)?);
        let mut s = TelemetrySample {
            time_us: base.wrapping_add(u64::from(time_offset)),
            mode: [
                AxisMode::from_code(mode_bits),
                AxisMode::from_code(mode_bits >> 2),
            ],
            controller: [
                controller_from_bits(mode_bits & (1 << 4) != 0, mode_bits & (1 << 7) != 0),
                controller_from_bits(mode_bits & (1 << 5) != 0, mode_bits & (1 << 6) != 0),
            ],
            flags,
            ..TelemetrySample::default()
        };
        for v in s.counts.iter_mut() {
            *v = r.i32().map_err(short)?;
        }
        for v in s
            .torque_nm
            .iter_mut()
            .chain(s.velocity_est_rad_s.iter_mut())
            .chain(s.reference_rad.iter_mut())
        {
            *v = r.f32().map_err(short)?;
        }
        // Cannot fail: count ≤ MAX_SAMPLES_PER_BATCH was checked above.
        batch.push(s).map_err(|_| MessageError::BadField {
            kind,
            field: "sample count",
            value: count,
        })?;
    }
    Ok(batch)
}
