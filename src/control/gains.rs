//! The gains the servo loop can swap in without stopping, as a profile
//! holds them.

use serde::{Deserialize, Serialize};

/// Gains the servo loop can swap in without stopping.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GainSet {
    pub pid: [crate::profile::Pid; 2],
    pub lqr_pan: crate::profile::LqrWeights,
    pub kalman_pan: crate::profile::KalmanWeights,
}

impl GainSet {
    pub fn from_profile(p: &crate::profile::Profile) -> Self {
        Self {
            pid: [p.control.pid_pan.clone(), p.control.pid_tilt.clone()],
            lqr_pan: p.control.lqr_pan.clone(),
            kalman_pan: p.control.kalman_pan.clone(),
        }
    }
}
