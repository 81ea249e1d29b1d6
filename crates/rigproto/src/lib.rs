//! `rigproto`: the serial protocol between the ballstriker host and the rig's
//! controller board (issue #12), written once for both ends.
//!
//! The board runs the 1 kHz servo loop; the host sends it commands (arm,
//! gains, set points, quintic trajectory segments in device time, voltage
//! programs, launch, heartbeats) and receives batched telemetry, faults,
//! acknowledgements and refusals. The crate is `#![no_std]` and never
//! allocates, so the firmware can link the very code the host tests: every
//! buffer is the caller's or a fixed-size array inside a value.
//!
//! Layers, bottom up:
//! - [`wire`]: little-endian field writers/readers over byte slices;
//! - [`message`]: the typed messages and their payload layouts;
//! - [`frame`]: header, CRC-16/IBM-3740, COBS stuffing and the 0x00 delimiter;
//! - [`decoder`]: a streaming decoder with fixed memory, link counters and
//!   sequence-gap tracking;
//! - [`check`]: what a host believes of a board's HelloAck and telemetry;
//! - [`clock`]: device-to-host clock offset and drift from one-way timestamps.
//!
//! The byte-level specification, from which firmware can be written without
//! this crate, is `docs/protocol.md` at the repository root.

#![no_std]
#![forbid(unsafe_code)]

pub mod check;
pub mod clock;
pub mod decoder;
pub mod frame;
pub mod message;
pub mod wire;

pub use check::{check_hello_ack, Implausible, Rule, TelemetryChecker};
pub use clock::{ClockEstimate, ClockSync, DefaultClockSync};
pub use decoder::{FrameDecoder, LinkCounters, LinkDecoder, Received, SeqEvent, SequenceTracker};
pub use frame::{
    crc16, decode_message, encode_frame, parse_raw_frame, write_raw_frame, FrameEncoder, Header,
    CRC_LEN, HEADER_LEN, MAX_ENCODED_LEN, MAX_FRAME_LEN, PROTOCOL_VERSION,
};
pub use message::*;

use core::fmt;

/// Why a message could not be written.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EncodeError {
    /// The output buffer holds `available` bytes; the frame needs `needed`.
    BufferTooSmall { needed: usize, available: usize },
    /// A telemetry time does not fit the batch's 16-bit offset from its base
    /// (the first sample): it is before it or more than 65 535 µs after.
    TimeOutOfRange {
        field: &'static str,
        time_us: u64,
        base_time_us: u64,
    },
}

impl fmt::Display for EncodeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            EncodeError::BufferTooSmall { needed, available } => {
                write!(f, "buffer too small: need {needed} bytes, have {available}")
            }
            EncodeError::TimeOutOfRange {
                field,
                time_us,
                base_time_us,
            } => write!(
                f,
                "telemetry {field} {time_us} µs is not within 0..=65535 µs after the batch base {base_time_us} µs"
            ),
        }
    }
}

impl core::error::Error for EncodeError {}

/// Why a frame with a good CRC did not decode to a message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MessageError {
    /// The type byte names no message.
    UnknownType(u8),
    /// The payload is not the type's length.
    BadLength {
        kind: MessageKind,
        expected: usize,
        actual: usize,
    },
    /// An enum field holds an undefined value.
    BadField {
        kind: MessageKind,
        field: &'static str,
        value: u8,
    },
    /// The header's version is not [`PROTOCOL_VERSION`] (and the message is
    /// not Hello/HelloAck, which every version reads).
    UnsupportedVersion(u8),
}

impl fmt::Display for MessageError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            MessageError::UnknownType(t) => write!(f, "unknown message type 0x{t:02X}"),
            MessageError::BadLength {
                kind,
                expected,
                actual,
            } => write!(f, "{kind:?} payload is {actual} bytes, expected {expected}"),
            MessageError::BadField { kind, field, value } => {
                write!(f, "{kind:?} {field} has undefined value {value}")
            }
            MessageError::UnsupportedVersion(v) => {
                write!(
                    f,
                    "protocol version {v} is not supported (this end speaks {PROTOCOL_VERSION})"
                )
            }
        }
    }
}

impl core::error::Error for MessageError {}

/// Why an unstuffed frame was rejected before its payload was read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameError {
    /// The COBS stuffing was invalid (a code byte pointing past the frame).
    Stuffing,
    /// Shorter than a header and a CRC.
    TooShort { len: usize },
    /// The CRC in the frame is not the CRC of its header and payload.
    Crc { received: u16, computed: u16 },
    /// The header's payload length disagrees with the frame's.
    LengthMismatch { header_len: u16, actual: usize },
}

impl fmt::Display for FrameError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            FrameError::Stuffing => write!(f, "invalid COBS stuffing"),
            FrameError::TooShort { len } => {
                write!(f, "frame of {len} bytes is shorter than header and CRC")
            }
            FrameError::Crc { received, computed } => write!(
                f,
                "CRC mismatch: frame says 0x{received:04X}, bytes give 0x{computed:04X}"
            ),
            FrameError::LengthMismatch { header_len, actual } => write!(
                f,
                "header says {header_len} payload bytes, frame has {actual}"
            ),
        }
    }
}

impl core::error::Error for FrameError {}

/// What the streaming decoder reports for a frame it could not deliver.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LinkError {
    /// The frame's stuffed length `len` exceeded the decoder's buffer; it was
    /// dropped unread.
    Oversize { len: usize },
    /// Stuffing, length or CRC failed.
    Frame(FrameError),
    /// The frame was intact but its message was not understood; the header
    /// is given so the device can refuse it by sequence number.
    Message { header: Header, error: MessageError },
}

impl fmt::Display for LinkError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            LinkError::Oversize { len } => {
                write!(f, "oversize frame of {len} stuffed bytes dropped")
            }
            LinkError::Frame(e) => write!(f, "bad frame: {e}"),
            LinkError::Message { header, error } => {
                write!(f, "frame seq {}: {error}", header.seq)
            }
        }
    }
}

impl core::error::Error for LinkError {}
