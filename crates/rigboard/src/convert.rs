//! The translation between the servo loop's types (`rigloop`) and the
//! protocol's (`rigproto`), in one place so the board, the emulator and the
//! host cannot disagree about a unit, a sign or a rounding.

use rigloop::{AxisId, AxisMode, ControllerKind, Friction, LqgParams, TiltModelConfig, TripReason};
use rigloop::{Quintic, Trajectory, MAX_SEGMENTS};
use rigproto as proto;

pub fn axis_to_proto(a: AxisId) -> proto::Axis {
    match a {
        AxisId::Pan => proto::Axis::Pan,
        AxisId::Tilt => proto::Axis::Tilt,
    }
}

pub fn axis_from_proto(a: proto::Axis) -> AxisId {
    match a {
        proto::Axis::Pan => AxisId::Pan,
        proto::Axis::Tilt => AxisId::Tilt,
    }
}

pub fn mode_to_proto(m: AxisMode) -> proto::AxisMode {
    match m {
        AxisMode::Idle => proto::AxisMode::Idle,
        AxisMode::Hold => proto::AxisMode::Hold,
        AxisMode::Track => proto::AxisMode::Track,
        AxisMode::Voltage => proto::AxisMode::Voltage,
    }
}

pub fn mode_from_proto(m: proto::AxisMode) -> AxisMode {
    match m {
        proto::AxisMode::Idle => AxisMode::Idle,
        proto::AxisMode::Hold => AxisMode::Hold,
        proto::AxisMode::Track => AxisMode::Track,
        proto::AxisMode::Voltage => AxisMode::Voltage,
    }
}

pub fn controller_to_proto(c: ControllerKind) -> proto::ControllerKind {
    match c {
        ControllerKind::Pid => proto::ControllerKind::Pid,
        ControllerKind::Lqg => proto::ControllerKind::Lqg,
        ControllerKind::Model => proto::ControllerKind::Model,
    }
}

pub fn controller_from_proto(c: proto::ControllerKind) -> ControllerKind {
    match c {
        proto::ControllerKind::Pid => ControllerKind::Pid,
        proto::ControllerKind::Lqg => ControllerKind::Lqg,
        proto::ControllerKind::Model => ControllerKind::Model,
    }
}

pub fn trip_reason_to_fault(r: TripReason) -> proto::FaultKind {
    match r {
        TripReason::EStop => proto::FaultKind::EStop,
        TripReason::VelocityLimit => proto::FaultKind::VelocityLimit,
        TripReason::PositionLimit => proto::FaultKind::PositionLimit,
        TripReason::FollowingError => proto::FaultKind::FollowingError,
        TripReason::Watchdog => proto::FaultKind::Watchdog,
    }
}

/// Loop seconds as device µs, rounded to the nearest (0 for a negative or
/// non-finite time; saturating at `u64::MAX`).
pub fn us_from_s(t_s: f64) -> u64 {
    if t_s.is_finite() && t_s > 0.0 {
        // `as` saturates at u64::MAX.
        libm::round(t_s * 1e6) as u64
    } else {
        0
    }
}

pub fn friction_to_proto(f: &Friction) -> proto::Friction {
    proto::Friction {
        coulomb_positive_nm: f.coulomb_positive_nm,
        viscous_positive_nm_s_per_rad: f.viscous_positive_nm_s_per_rad,
        coulomb_negative_nm: f.coulomb_negative_nm,
        viscous_negative_nm_s_per_rad: f.viscous_negative_nm_s_per_rad,
        stiction_nm: f.stiction_nm,
    }
}

pub fn friction_from_proto(f: &proto::Friction) -> Friction {
    Friction {
        coulomb_positive_nm: f.coulomb_positive_nm,
        viscous_positive_nm_s_per_rad: f.viscous_positive_nm_s_per_rad,
        coulomb_negative_nm: f.coulomb_negative_nm,
        viscous_negative_nm_s_per_rad: f.viscous_negative_nm_s_per_rad,
        stiction_nm: f.stiction_nm,
    }
}

/// A host-designed pan LQG as SetLqg carries it (every value f64: exact).
pub fn lqg_to_proto(p: &LqgParams) -> proto::LqgDesign {
    proto::LqgDesign {
        inertia_kg_m2: p.inertia_kg_m2,
        viscous_model_nm_s_per_rad: p.viscous_model_nm_s_per_rad,
        friction: friction_to_proto(&p.friction),
        k: p.k,
        ad: p.ad,
        bd: p.bd,
        m: p.m,
        half_count_rad: p.half_count_rad,
        reference_rest_rad_s: p.reference_rest_rad_s,
        kick_margin: p.kick_margin,
        kick_periods: p.kick_periods,
    }
}

pub fn lqg_from_proto(d: &proto::LqgDesign) -> LqgParams {
    LqgParams {
        inertia_kg_m2: d.inertia_kg_m2,
        viscous_model_nm_s_per_rad: d.viscous_model_nm_s_per_rad,
        friction: friction_from_proto(&d.friction),
        k: d.k,
        ad: d.ad,
        bd: d.bd,
        m: d.m,
        half_count_rad: d.half_count_rad,
        reference_rest_rad_s: d.reference_rest_rad_s,
        kick_margin: d.kick_margin,
        kick_periods: d.kick_periods,
    }
}

/// A model-based controller as SetTiltModel / SetPanModel carry it (exact).
pub fn tilt_model_to_proto(c: &TiltModelConfig) -> proto::TiltModel {
    proto::TiltModel {
        period_s: c.period_s,
        inertia_kg_m2: c.inertia_kg_m2,
        gravity_sin_nm: c.gravity_sin_nm,
        gravity_cos_nm: c.gravity_cos_nm,
        friction: friction_to_proto(&c.friction),
        friction_smoothing_rad_s: c.friction_smoothing_rad_s,
        kp_nm_per_rad: c.kp_nm_per_rad,
        kd_nm_s_per_rad: c.kd_nm_s_per_rad,
        ki_nm_per_rad_s: c.ki_nm_per_rad_s,
        integral_dead_band_rad: c.integral_dead_band_rad,
        integrator_limit_nm: c.integrator_limit_nm,
        observer_l_position: c.observer_l_position,
        observer_l_velocity_per_s: c.observer_l_velocity_per_s,
        torque_budget_fraction: c.torque_budget_fraction,
        min_move_s: c.min_move_s,
    }
}

pub fn tilt_model_from_proto(t: &proto::TiltModel) -> TiltModelConfig {
    TiltModelConfig {
        period_s: t.period_s,
        inertia_kg_m2: t.inertia_kg_m2,
        gravity_sin_nm: t.gravity_sin_nm,
        gravity_cos_nm: t.gravity_cos_nm,
        friction: friction_from_proto(&t.friction),
        friction_smoothing_rad_s: t.friction_smoothing_rad_s,
        kp_nm_per_rad: t.kp_nm_per_rad,
        kd_nm_s_per_rad: t.kd_nm_s_per_rad,
        ki_nm_per_rad_s: t.ki_nm_per_rad_s,
        integral_dead_band_rad: t.integral_dead_band_rad,
        integrator_limit_nm: t.integrator_limit_nm,
        observer_l_position: t.observer_l_position,
        observer_l_velocity_per_s: t.observer_l_velocity_per_s,
        torque_budget_fraction: t.torque_budget_fraction,
        min_move_s: t.min_move_s,
    }
}

/// Rebuild a trajectory from up to `MAX_SEGMENTS` queued segments (in start
/// order): returns it with its time 0 as device seconds.
pub fn trajectory_from_segments(segs: &[proto::TrajectorySegment]) -> Option<(Trajectory, f64)> {
    let first = segs.first()?;
    let t0_us = first.start_time_us;
    let mut qs = [Quintic::default(); MAX_SEGMENTS];
    let n = segs.len().min(MAX_SEGMENTS);
    for (q, s) in qs.iter_mut().zip(segs.iter().take(n)) {
        *q = Quintic {
            t0_s: s.start_time_us.saturating_sub(t0_us) as f64 * 1e-6,
            duration_s: s.duration_us as f64 * 1e-6,
            c: s.coefficients.map(|c| c as f64),
        };
    }
    Some((
        Trajectory::Piecewise {
            segments: qs,
            count: n,
        },
        t0_us as f64 * 1e-6,
    ))
}
