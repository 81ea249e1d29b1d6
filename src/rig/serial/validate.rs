//! A board's HelloAck against the profile the host plans from. The codec's
//! own checks (`rigproto::check`) prove the HelloAck is sane; these prove
//! it is the rig the profile describes: a board whose encoder resolution,
//! servo period or limits differ would be driven by plans made for another
//! rig (positions scaled wrong, trajectories it refuses or trips on).

use crate::profile::Profile;
use rigproto as proto;
use thiserror::Error;

/// Relative tolerance for the limits a HelloAck carries as `f32`.
const REL_TOL: f64 = 1e-4;

/// A HelloAck field that disagrees with the profile.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("the rig's HelloAck says {axis}{field} = {board}, the profile says {profile}: the board is not the rig the profile describes (fix the profile or the board)")]
pub struct ProfileMismatch {
    /// "pan ", "tilt " or "" (for the whole board).
    pub axis: &'static str,
    pub field: &'static str,
    pub board: f64,
    pub profile: f64,
}

fn close(board: f64, profile: f64) -> bool {
    (board - profile).abs() <= REL_TOL * profile.abs().max(1e-9)
}

/// Check `ack` (already sane by `rigproto::check_hello_ack`) against `p`.
pub fn check_against_profile(ack: &proto::HelloAck, p: &Profile) -> Result<(), ProfileMismatch> {
    let period_us = (p.servo.period_s * 1e6).round();
    if f64::from(ack.servo_period_us) != period_us {
        return Err(ProfileMismatch {
            axis: "",
            field: "servo_period_us",
            board: ack.servo_period_us.into(),
            profile: period_us,
        });
    }
    let safety = crate::control::safety::safety_config(p);
    for (i, (name, axis)) in [("pan ", &p.pan), ("tilt ", &p.tilt)]
        .into_iter()
        .enumerate()
    {
        let l = &ack.axes[i];
        if l.counts_per_rev != axis.encoder_counts_per_rev {
            return Err(ProfileMismatch {
                axis: name,
                field: "counts_per_rev",
                board: l.counts_per_rev.into(),
                profile: axis.encoder_counts_per_rev.into(),
            });
        }
        let s = &safety.axes[i];
        let pairs = [
            ("torque_limit_nm", l.torque_limit_nm, s.torque_limit_nm),
            (
                "velocity_limit_rad_s",
                l.velocity_limit_rad_s,
                s.velocity_limit_rad_s,
            ),
            ("position_min_rad", l.position_min_rad, s.position_min_rad),
            ("position_max_rad", l.position_max_rad, s.position_max_rad),
            (
                "torque_per_volt_nm_per_v",
                l.torque_per_volt_nm_per_v,
                axis.torque_per_volt_nm_per_v(),
            ),
            ("max_voltage_v", l.max_voltage_v, axis.max_voltage_v),
        ];
        for (field, board, profile) in pairs {
            if !close(board.into(), profile) {
                return Err(ProfileMismatch {
                    axis: name,
                    field,
                    board: board.into(),
                    profile,
                });
            }
        }
    }
    Ok(())
}
