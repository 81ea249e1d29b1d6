//! The loop's plain types: axes, modes, controllers, trips, refusals and the
//! per-period sample. Shared with the host (which logs them), so they carry
//! `serde` derives behind the `serde` feature.

use core::fmt;

#[cfg(feature = "serde")]
use serde::{Deserialize, Serialize};

/// One of the two joints.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(Serialize, Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "lowercase"))]
pub enum AxisId {
    Pan,
    Tilt,
}

impl AxisId {
    pub const ALL: [AxisId; 2] = [AxisId::Pan, AxisId::Tilt];
    pub fn index(self) -> usize {
        match self {
            AxisId::Pan => 0,
            AxisId::Tilt => 1,
        }
    }
    pub fn name(self) -> &'static str {
        match self {
            AxisId::Pan => "pan",
            AxisId::Tilt => "tilt",
        }
    }
}

/// A name that is not one of the accepted ones.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ParseError {
    /// What was being parsed ("axis", "controller").
    pub what: &'static str,
    /// The accepted names, for the message.
    pub expected: &'static str,
}

impl fmt::Display for ParseError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "unknown {} (expected {})", self.what, self.expected)
    }
}

impl core::error::Error for ParseError {}

impl core::str::FromStr for AxisId {
    type Err = ParseError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "pan" => Ok(AxisId::Pan),
            "tilt" => Ok(AxisId::Tilt),
            _ => Err(ParseError {
                what: "axis",
                expected: "pan or tilt",
            }),
        }
    }
}

/// Which closed-loop controller drives an axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(Serialize, Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "lowercase"))]
pub enum ControllerKind {
    #[default]
    Pid,
    /// The pan's LQG ([`crate::lqg`]).
    Lqg,
    /// The tilt's model-based controller ([`crate::tilt`]).
    Model,
}

impl ControllerKind {
    pub fn name(self) -> &'static str {
        match self {
            ControllerKind::Pid => "pid",
            ControllerKind::Lqg => "lqg",
            ControllerKind::Model => "model",
        }
    }
}

impl core::str::FromStr for ControllerKind {
    type Err = ParseError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "pid" => Ok(ControllerKind::Pid),
            "lqg" => Ok(ControllerKind::Lqg),
            "model" => Ok(ControllerKind::Model),
            _ => Err(ParseError {
                what: "controller",
                expected: "pid, lqg or model",
            }),
        }
    }
}

/// An open-loop voltage program for one axis (friction sweeps): a short kick to
/// break stiction, then a constant voltage, both applied inside the servo loop
/// with its safety limits live.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(Serialize, Deserialize))]
pub struct VoltageProgram {
    pub kick_voltage_v: f64,
    pub kick_duration_s: f64,
    pub hold_voltage_v: f64,
}

/// What an axis is doing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(Serialize, Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "snake_case"))]
pub enum AxisMode {
    /// No torque.
    #[default]
    Idle,
    /// Closed loop to a fixed position.
    Hold,
    /// Closed loop along a trajectory.
    Track,
    /// Open-loop voltage.
    Voltage,
}

/// Why the servo loop tripped (any trip drives zero torque until re-armed).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(Serialize, Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "snake_case"))]
pub enum TripReason {
    EStop,
    VelocityLimit,
    PositionLimit,
    FollowingError,
    Watchdog,
}

impl TripReason {
    pub fn describe(self) -> &'static str {
        match self {
            TripReason::EStop => "e-stop",
            TripReason::VelocityLimit => "velocity limit",
            TripReason::PositionLimit => "position limit",
            TripReason::FollowingError => "following error",
            TripReason::Watchdog => "watchdog",
        }
    }
}

impl fmt::Display for TripReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.describe())
    }
}

/// A trip: why, on which axis (none for the e-stop), and when in rig time.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(Serialize, Deserialize))]
pub struct Trip {
    pub reason: TripReason,
    pub axis: Option<AxisId>,
    pub t_s: f64,
    /// The value that crossed the limit (rad/s, rad, or rad of error).
    pub value: f64,
}

/// Why the loop refused a command. `Display` gives the sentence a console
/// shows; a program matches on the variant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Refusal {
    /// Arm while a trip or e-stop is latched.
    ArmWhileLatched(Trip),
    /// A command that drives an axis while a trip or e-stop is latched.
    Latched(Trip),
    /// A command that drives an axis while disarmed.
    NotArmed,
    /// The LQG was asked for on the tilt.
    LqgPanOnly,
    /// The pan's LQG was selected before any design was loaded.
    NoLqgDesign,
    /// The tilt's model-based controller was selected before its
    /// parameters were loaded.
    NoTiltModel,
    /// The pan's model-based controller was selected before its parameters
    /// were loaded.
    NoPanModel,
    /// A set point outside the axis's position limits (or not finite).
    SetPointOutOfRange {
        axis: AxisId,
        position_rad: f64,
        min_rad: f64,
        max_rad: f64,
    },
    /// A trajectory start time that is not finite.
    StartTimeNotFinite,
    /// A voltage program with a value that is not finite.
    VoltageNotFinite,
    /// A watchdog timeout that is negative or not finite.
    BadWatchdog { timeout_s: f64 },
    /// A controller parameter handed to the loop that it cannot use.
    BadParameter {
        name: &'static str,
        value: f64,
        requirement: &'static str,
    },
}

impl fmt::Display for Refusal {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Refusal::ArmWhileLatched(t) => write!(
                f,
                "cannot arm: {} latched at {:.3} s; re-arm first",
                t.reason, t.t_s
            ),
            Refusal::Latched(t) => write!(f, "{} latched: re-arm and arm first", t.reason),
            Refusal::NotArmed => f.write_str("the rig is not armed"),
            Refusal::LqgPanOnly => f.write_str("LQG is designed for the pan axis only"),
            Refusal::NoLqgDesign => f.write_str("no pan LQG design is available"),
            Refusal::NoTiltModel => {
                f.write_str("no tilt model-based controller parameters are loaded")
            }
            Refusal::NoPanModel => {
                f.write_str("no pan model-based controller parameters are loaded")
            }
            Refusal::SetPointOutOfRange {
                axis,
                position_rad,
                min_rad,
                max_rad,
            } => write!(
                f,
                "{} set point {} rad is outside [{}, {}] rad",
                axis.name(),
                position_rad,
                min_rad,
                max_rad
            ),
            Refusal::StartTimeNotFinite => f.write_str("trajectory start time must be finite"),
            Refusal::VoltageNotFinite => f.write_str("voltage program values must be finite"),
            Refusal::BadWatchdog { timeout_s } => {
                write!(f, "watchdog timeout must be >= 0 s, got {timeout_s}")
            }
            Refusal::BadParameter {
                name,
                value,
                requirement,
            } => write!(f, "{name} = {value}: must be {requirement}"),
        }
    }
}

impl core::error::Error for Refusal {}

/// One servo period's record.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(Serialize, Deserialize))]
pub struct Sample {
    pub t_s: f64,
    pub counts: [i64; 2],
    /// Encoder position, rad.
    pub position_rad: [f64; 2],
    /// The loop's velocity estimate, rad/s.
    pub velocity_est_rad_s: [f64; 2],
    /// The reference the loop follows (position, velocity).
    pub reference_rad: [f64; 2],
    pub reference_velocity_rad_s: [f64; 2],
    pub torque_nm: [f64; 2],
    pub voltage_v: [f64; 2],
    pub mode: [AxisMode; 2],
    pub armed: bool,
    pub tripped: bool,
}
