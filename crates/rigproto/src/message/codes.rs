//! The wire codes: axes, axis modes, controllers, fault and refusal
//! reasons, and the message type byte with each type's payload length.

/// One of the two joints (wire value in brackets).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Axis {
    /// 0
    #[default]
    Pan = 0,
    /// 1
    Tilt = 1,
}

impl Axis {
    pub const ALL: [Axis; 2] = [Axis::Pan, Axis::Tilt];
    /// The wire value for "no axis" in a [`Fault`].
    pub const NONE_CODE: u8 = 0xFF;

    pub fn index(self) -> usize {
        self as usize
    }
    pub fn from_code(code: u8) -> Option<Self> {
        match code {
            0 => Some(Axis::Pan),
            1 => Some(Axis::Tilt),
            _ => None,
        }
    }
}

/// What an axis is doing, two bits per axis in a telemetry sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum AxisMode {
    /// 0: no torque.
    #[default]
    Idle = 0,
    /// 1: closed loop to a fixed position.
    Hold = 1,
    /// 2: closed loop along trajectory segments.
    Track = 2,
    /// 3: open-loop voltage program.
    Voltage = 3,
}

impl AxisMode {
    pub fn from_code(code: u8) -> Self {
        match code & 0b11 {
            0 => AxisMode::Idle,
            1 => AxisMode::Hold,
            2 => AxisMode::Track,
            _ => AxisMode::Voltage,
        }
    }
}

/// Which closed-loop controller drives an axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ControllerKind {
    /// 0
    #[default]
    Pid = 0,
    /// 1 (pan only)
    Lqg = 1,
    /// 2: the model-based controller (tilt only).
    Model = 2,
}

impl ControllerKind {
    pub fn from_code(code: u8) -> Option<Self> {
        match code {
            0 => Some(ControllerKind::Pid),
            1 => Some(ControllerKind::Lqg),
            2 => Some(ControllerKind::Model),
            _ => None,
        }
    }
}

/// An axis's controller from its LQG and model bits (PID when neither).
pub(super) fn controller_from_bits(lqg: bool, model: bool) -> ControllerKind {
    if model {
        ControllerKind::Model
    } else if lqg {
        ControllerKind::Lqg
    } else {
        ControllerKind::Pid
    }
}

/// Why the device tripped. Any fault zeroes both amplifiers, disarms and
/// latches until `ClearFault`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum FaultKind {
    /// 1: e-stop by command (value 0) or by the hardware input (value 1).
    EStop = 1,
    /// 2: |velocity estimate| above the limit; value = velocity, rad/s.
    VelocityLimit = 2,
    /// 3: position outside [min, max]; value = position, rad.
    PositionLimit = 3,
    /// 4: |reference − position| above the limit while tracking; value = error, rad.
    FollowingError = 4,
    /// 5: no valid frame from the host for the watchdog timeout; value = silence, s.
    Watchdog = 5,
    /// 6: a servo period overran into the next one; value = lateness, s.
    LoopOverrun = 6,
    /// 7: the encoder interface reported an error; value = device-specific code.
    EncoderError = 7,
    /// 8: an amplifier reported a fault (over-current, over-temperature); value = device code.
    AmplifierFault = 8,
}

impl FaultKind {
    pub fn from_code(code: u8) -> Option<Self> {
        Some(match code {
            1 => FaultKind::EStop,
            2 => FaultKind::VelocityLimit,
            3 => FaultKind::PositionLimit,
            4 => FaultKind::FollowingError,
            5 => FaultKind::Watchdog,
            6 => FaultKind::LoopOverrun,
            7 => FaultKind::EncoderError,
            8 => FaultKind::AmplifierFault,
            _ => return None,
        })
    }
}

/// Why the device refused a command (it then did nothing with it).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum RefusalReason {
    /// 1: the command needs the rig armed.
    NotArmed = 1,
    /// 2: a fault is latched: `ClearFault`, then `Arm`.
    FaultLatched = 2,
    /// 3: a value is outside the device's limits; detail = the value.
    OutOfRange = 3,
    /// 4: a value is NaN or infinite.
    NotFinite = 4,
    /// 5: the device lacks the capability (e.g. LQG on the tilt axis).
    Unsupported = 5,
    /// 6: LQG selected before any `SetLqg`.
    NoLqgDesign = 6,
    /// 7: the axis's segment queue is full.
    QueueFull = 7,
    /// 8: a start time is already in the past; detail = how late, s.
    StartInPast = 8,
    /// 9: a segment starts before the previous queued one ends.
    OutOfOrder = 9,
    /// 10: the frame's header version is not the negotiated one.
    VersionMismatch = 10,
    /// 11: no version negotiated yet (send Hello first).
    NotNegotiated = 11,
    /// 12: the payload length or a field value is invalid.
    Malformed = 12,
    /// 13: the message type is unknown, or not one a host may send.
    UnknownType = 13,
    /// 14: the model-based tilt controller selected before any SetTiltModel.
    NoTiltModel = 14,
    /// 15: the model-based pan controller selected before any SetPanModel.
    NoPanModel = 15,
}

impl RefusalReason {
    pub fn from_code(code: u8) -> Option<Self> {
        Some(match code {
            1 => RefusalReason::NotArmed,
            2 => RefusalReason::FaultLatched,
            3 => RefusalReason::OutOfRange,
            4 => RefusalReason::NotFinite,
            5 => RefusalReason::Unsupported,
            6 => RefusalReason::NoLqgDesign,
            7 => RefusalReason::QueueFull,
            8 => RefusalReason::StartInPast,
            9 => RefusalReason::OutOfOrder,
            10 => RefusalReason::VersionMismatch,
            11 => RefusalReason::NotNegotiated,
            12 => RefusalReason::Malformed,
            13 => RefusalReason::UnknownType,
            14 => RefusalReason::NoTiltModel,
            15 => RefusalReason::NoPanModel,
            _ => return None,
        })
    }
}

/// The message type byte of the header. Host-to-device types are below 0x80,
/// device-to-host types have the top bit set.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum MessageKind {
    Hello = 0x01,
    Arm = 0x10,
    Disarm = 0x11,
    EStop = 0x12,
    ClearFault = 0x13,
    SetController = 0x14,
    SetGains = 0x15,
    SetLqg = 0x16,
    SetPoint = 0x17,
    TrajectorySegment = 0x18,
    VoltageProgram = 0x19,
    Idle = 0x1A,
    Launch = 0x1B,
    Heartbeat = 0x1C,
    SetTiltModel = 0x1D,
    SetPanModel = 0x1E,
    HelloAck = 0x81,
    Ack = 0x82,
    Refusal = 0x83,
    Fault = 0x84,
    Telemetry = 0x85,
}

impl MessageKind {
    pub const ALL: [MessageKind; 21] = [
        MessageKind::Hello,
        MessageKind::Arm,
        MessageKind::Disarm,
        MessageKind::EStop,
        MessageKind::ClearFault,
        MessageKind::SetController,
        MessageKind::SetGains,
        MessageKind::SetLqg,
        MessageKind::SetPoint,
        MessageKind::TrajectorySegment,
        MessageKind::VoltageProgram,
        MessageKind::Idle,
        MessageKind::Launch,
        MessageKind::Heartbeat,
        MessageKind::SetTiltModel,
        MessageKind::SetPanModel,
        MessageKind::HelloAck,
        MessageKind::Ack,
        MessageKind::Refusal,
        MessageKind::Fault,
        MessageKind::Telemetry,
    ];

    pub fn code(self) -> u8 {
        self as u8
    }

    pub fn from_code(code: u8) -> Option<Self> {
        MessageKind::ALL.iter().copied().find(|k| k.code() == code)
    }

    /// True for messages the device sends.
    pub fn from_device(self) -> bool {
        self.code() & 0x80 != 0
    }

    /// The payload length of a fixed-size message (all but `Telemetry`).
    pub fn fixed_payload_len(self) -> Option<usize> {
        Some(match self {
            MessageKind::Hello => HELLO_LEN,
            MessageKind::Arm
            | MessageKind::Disarm
            | MessageKind::EStop
            | MessageKind::ClearFault => 0,
            MessageKind::SetController => 2,
            MessageKind::SetGains => 24,
            MessageKind::SetLqg => LQG_LEN,
            MessageKind::SetPoint => 8,
            MessageKind::TrajectorySegment => 40,
            MessageKind::VoltageProgram => 24,
            MessageKind::Idle => 1,
            MessageKind::Launch => 12,
            MessageKind::Heartbeat => 12,
            MessageKind::SetTiltModel | MessageKind::SetPanModel => TILT_MODEL_LEN,
            MessageKind::HelloAck => HELLO_ACK_LEN,
            MessageKind::Ack => 16,
            MessageKind::Refusal => 16,
            MessageKind::Fault => 16,
            MessageKind::Telemetry => return None,
        })
    }
}

pub(super) const HELLO_LEN: usize = 4;
pub(super) const HELLO_ACK_LEN: usize = 32 + 2 * AXIS_LIMITS_LEN;
pub(super) const AXIS_LIMITS_LEN: usize = 28;
pub(super) const LQG_LEN: usize = 220;
pub(super) const TILT_MODEL_LEN: usize = 19 * 8;

/// Bytes of the telemetry batch header before the samples.
pub const TELEMETRY_HEADER_LEN: usize = 16;
/// Bytes per telemetry sample.
pub const SAMPLE_LEN: usize = 36;
/// The most samples one telemetry frame may carry.
pub const MAX_SAMPLES_PER_BATCH: usize = 16;
/// The longest payload of any message (a full telemetry batch).
pub const MAX_PAYLOAD_LEN: usize = TELEMETRY_HEADER_LEN + MAX_SAMPLES_PER_BATCH * SAMPLE_LEN;
