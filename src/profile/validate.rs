//! Physical sense of every value: each has the range a real rig can have,
//! so nothing downstream overflows into a wrong diagnosis.

use super::*;

pub(super) type Check = Result<(), (String, String)>;

/// A bound as it is shown in a message: plain for everyday magnitudes,
/// exponent form for very large or small ones.
pub(super) fn show(v: f64) -> String {
    crate::inputs::Num(v).to_string()
}

/// `v` must be finite and within [lo, hi] (`unit` names the unit in the message).
pub(super) fn in_range_unit(key: &str, v: f64, lo: f64, hi: f64, unit: &str) -> Check {
    if v.is_finite() && v >= lo && v <= hi {
        return Ok(());
    }
    let unit = if unit.is_empty() {
        String::new()
    } else {
        format!(" {unit}")
    };
    if v.is_finite() {
        Err((
            key.into(),
            format!(
                "must be within [{}, {}]{unit}, got {}",
                show(lo),
                show(hi),
                show(v)
            ),
        ))
    } else {
        Err((
            key.into(),
            format!(
                "must be a finite number within [{}, {}]{unit}, got {v}",
                show(lo),
                show(hi)
            ),
        ))
    }
}

pub(super) fn in_range(key: &str, v: f64, lo: f64, hi: f64) -> Check {
    in_range_unit(key, v, lo, hi, "")
}

/// A strictly positive value up to `hi`: zero is refused as well as the
/// negative (the lower bound shown is `lo`, the smallest physical value).
pub(super) fn positive_up_to(key: &str, v: f64, lo: f64, hi: f64, unit: &str) -> Check {
    in_range_unit(key, v, lo, hi, unit)
}

pub(super) fn check_axis(name: &str, a: &Axis) -> Check {
    let k = |f: &str| format!("{name}.{f}");
    positive_up_to(&k("gear_ratio"), a.gear_ratio, 0.01, 1e4, "")?;
    positive_up_to(
        &k("motor_torque_constant_nm_per_a"),
        a.motor_torque_constant_nm_per_a,
        1e-5,
        10.0,
        "N.m/A",
    )?;
    positive_up_to(
        &k("amplifier_gain_a_per_v"),
        a.amplifier_gain_a_per_v,
        1e-4,
        100.0,
        "A/V",
    )?;
    in_range_unit(
        &k("motor_inertia_kg_m2"),
        a.motor_inertia_kg_m2,
        0.0,
        1.0,
        "kg.m^2",
    )?;
    if !(4..=1 << 30).contains(&a.encoder_counts_per_rev) {
        return Err((
            k("encoder_counts_per_rev"),
            format!(
                "must be within [4, {}], got {}",
                1u32 << 30,
                a.encoder_counts_per_rev
            ),
        ));
    }
    positive_up_to(&k("max_voltage_v"), a.max_voltage_v, 0.01, 1000.0, "V")?;
    positive_up_to(&k("torque_limit_nm"), a.torque_limit_nm, 1e-6, 1e4, "N.m")?;
    positive_up_to(
        &k("velocity_limit_rad_s"),
        a.velocity_limit_rad_s,
        1e-3,
        1e4,
        "rad/s",
    )?;
    in_range_unit(&k("position_min_rad"), a.position_min_rad, -1e4, 1e4, "rad")?;
    in_range_unit(&k("position_max_rad"), a.position_max_rad, -1e4, 1e4, "rad")?;
    if a.position_min_rad >= 0.0 {
        return Err((
            k("position_min_rad"),
            format!(
                "must be negative (below the zero position), got {}",
                a.position_min_rad
            ),
        ));
    }
    if a.position_max_rad <= 0.0 {
        return Err((
            k("position_max_rad"),
            format!(
                "must be positive (above the zero position), got {}",
                a.position_max_rad
            ),
        ));
    }
    positive_up_to(
        &k("following_error_limit_rad"),
        a.following_error_limit_rad,
        1e-6,
        100.0,
        "rad",
    )?;
    let f = &a.friction;
    for (key, v, unit) in [
        ("friction.coulomb_positive_nm", f.coulomb_positive_nm, "N.m"),
        (
            "friction.viscous_positive_nm_s_per_rad",
            f.viscous_positive_nm_s_per_rad,
            "N.m.s/rad",
        ),
        ("friction.coulomb_negative_nm", f.coulomb_negative_nm, "N.m"),
        (
            "friction.viscous_negative_nm_s_per_rad",
            f.viscous_negative_nm_s_per_rad,
            "N.m.s/rad",
        ),
    ] {
        in_range_unit(&k(key), v, 0.0, 100.0, unit)?;
    }
    in_range_unit(
        &k("friction.breakaway_voltage_v"),
        f.breakaway_voltage_v,
        0.0,
        1000.0,
        "V",
    )?;
    if f.breakaway_voltage_v > a.max_voltage_v {
        return Err((
            k("friction.breakaway_voltage_v"),
            format!(
                "{} V is above max_voltage_v ({} V): the axis could never move",
                f.breakaway_voltage_v, a.max_voltage_v
            ),
        ));
    }
    let max_torque = a.max_voltage_v * a.torque_per_volt_nm_per_v();
    if a.torque_limit_nm > max_torque * 1.001 {
        return Err((
            k("torque_limit_nm"),
            format!(
                "{} N.m is more than the amplifier can give ({max_torque:.4} N.m at max_voltage_v)",
                a.torque_limit_nm
            ),
        ));
    }
    Ok(())
}

pub(super) fn check_link(name: &str, l: &Link) -> Check {
    let k = |f: &str| format!("{name}.{f}");
    positive_up_to(&k("mass_kg"), l.mass_kg, 1e-6, 1000.0, "kg")?;
    for (f, v) in [
        ("com_x_m", l.com_x_m),
        ("com_y_m", l.com_y_m),
        ("com_z_m", l.com_z_m),
    ] {
        in_range_unit(&k(f), v, -10.0, 10.0, "m")?;
    }
    for (f, v) in [
        ("ixx_kg_m2", l.ixx_kg_m2),
        ("iyy_kg_m2", l.iyy_kg_m2),
        ("izz_kg_m2", l.izz_kg_m2),
    ] {
        positive_up_to(&k(f), v, 1e-9, 1000.0, "kg.m^2")?;
    }
    for (f, v) in [
        ("ixy_kg_m2", l.ixy_kg_m2),
        ("ixz_kg_m2", l.ixz_kg_m2),
        ("iyz_kg_m2", l.iyz_kg_m2),
    ] {
        in_range_unit(&k(f), v, -1000.0, 1000.0, "kg.m^2")?;
    }
    if l.inertia().cholesky().is_none() {
        // Blame the largest product of inertia (the usual culprit), else ixx.
        let products = [
            ("ixy_kg_m2", l.ixy_kg_m2),
            ("ixz_kg_m2", l.ixz_kg_m2),
            ("iyz_kg_m2", l.iyz_kg_m2),
        ];
        let key = products
            .iter()
            .filter(|(_, v)| *v != 0.0)
            .max_by(|a, b| a.1.abs().total_cmp(&b.1.abs()))
            .map_or("ixx_kg_m2", |(f, _)| f);
        return Err((
            k(key),
            "inertia tensor is not positive definite (check the products of inertia)".into(),
        ));
    }
    Ok(())
}

pub(super) fn check_pid(name: &str, p: &Pid) -> Check {
    let k = |f: &str| format!("{name}.{f}");
    in_range_unit(&k("kp_nm_per_rad"), p.kp_nm_per_rad, 0.0, 1e6, "N.m/rad")?;
    in_range_unit(
        &k("ki_nm_per_rad_s"),
        p.ki_nm_per_rad_s,
        0.0,
        1e6,
        "N.m/(rad.s)",
    )?;
    in_range_unit(
        &k("kd_nm_s_per_rad"),
        p.kd_nm_s_per_rad,
        0.0,
        1e6,
        "N.m.s/rad",
    )?;
    positive_up_to(
        &k("derivative_pole_rad_s"),
        p.derivative_pole_rad_s,
        1e-3,
        1e7,
        "rad/s",
    )?;
    in_range_unit(
        &k("integrator_limit_nm"),
        p.integrator_limit_nm,
        0.0,
        1e4,
        "N.m",
    )?;
    Ok(())
}

pub(super) fn check_model_tilt(p: &Profile) -> Check {
    check_model("model_tilt", &p.control.model_tilt, p)?;
    check_model("model_pan", &p.control.model_pan, p)
}

fn check_model(section: &str, m: &super::schema::ModelTilt, p: &Profile) -> Check {
    let k = |f: &str| format!("control.{section}.{f}");
    let nyquist = std::f64::consts::PI / p.servo.period_s;
    positive_up_to(
        &k("natural_frequency_rad_s"),
        m.natural_frequency_rad_s,
        0.1,
        0.2 * nyquist,
        "rad/s",
    )?;
    positive_up_to(&k("damping_ratio"), m.damping_ratio, 0.05, 10.0, "")?;
    positive_up_to(
        &k("integral_time_s"),
        m.integral_time_s,
        10.0 * p.servo.period_s,
        1e3,
        "s",
    )?;
    in_range_unit(
        &k("integral_dead_band_rad"),
        m.integral_dead_band_rad,
        0.0,
        0.1,
        "rad",
    )?;
    in_range_unit(
        &k("integrator_limit_nm"),
        m.integrator_limit_nm,
        0.0,
        1e4,
        "N.m",
    )?;
    positive_up_to(
        &k("observer_bandwidth_rad_s"),
        m.observer_bandwidth_rad_s,
        0.1,
        0.5 * nyquist,
        "rad/s",
    )?;
    positive_up_to(
        &k("friction_smoothing_rad_s"),
        m.friction_smoothing_rad_s,
        1e-6,
        10.0,
        "rad/s",
    )?;
    positive_up_to(
        &k("torque_budget_fraction"),
        m.torque_budget_fraction,
        0.05,
        1.0,
        "",
    )?;
    in_range_unit(&k("min_move_s"), m.min_move_s, 0.0, 10.0, "s")?;
    Ok(())
}

/// Check every value for physical sense: each one has a range a real rig can
/// have (a gear ratio of 1e308 is not a rig), so nothing downstream
/// overflows into a wrong diagnosis. Returns the dotted key and why.
pub fn validate(p: &Profile) -> Check {
    check_world(p)?;
    check_servo(p)?;
    check_axis("pan", &p.pan)?;
    check_axis("tilt", &p.tilt)?;
    check_link("link_a", &p.link_a)?;
    check_link("link_b", &p.link_b)?;
    check_mass_matrix(p)?;
    check_control(p)?;
    check_ball(p)?;
    check_impact(p)?;
    check_paddle(p)?;
    check_launcher(p)?;
    check_strike(p)?;
    check_camera("camera", &p.camera)?;
    if let Some(c2) = &p.camera2 {
        check_camera("camera2", c2)?;
    }
    check_sim(p)?;
    check_uncertainty(p)?;
    Ok(())
}

/// `[world]`: gravity.
fn check_world(p: &Profile) -> Check {
    in_range_unit(
        "world.gravity_mps2",
        p.world.gravity_mps2,
        0.1,
        100.0,
        "m/s^2",
    )?;
    Ok(())
}

/// `[servo]`: the loop period.
fn check_servo(p: &Profile) -> Check {
    in_range_unit("servo.period_s", p.servo.period_s, 1e-5, 0.1, "s")?;
    Ok(())
}

/// The links together: the joint-space mass matrix must be positive
/// definite at every tilt.
fn check_mass_matrix(p: &Profile) -> Check {
    // The joint-space mass matrix must be positive definite at every tilt.
    let mass = MassMatrixTerms::from_profile(p);
    for i in 0..=360 {
        let th = (i as f64).to_radians();
        if mass.at(th).cholesky().is_none() {
            return Err((
                "link_b.ixx_kg_m2".into(),
                format!(
                    "the pan-tilt mass matrix is not positive definite at tilt {i} degrees; check link_b's inertia"
                ),
            ));
        }
    }
    Ok(())
}

/// `[control]`: set point, PID gains, controllers, LQR weights, Kalman
/// noise and the trajectory limits.
fn check_control(p: &Profile) -> Check {
    in_range_unit(
        "control.tilt_setpoint_rad",
        p.control.tilt_setpoint_rad,
        -100.0,
        100.0,
        "rad",
    )?;
    check_pid("control.pid_pan", &p.control.pid_pan)?;
    check_pid("control.pid_tilt", &p.control.pid_tilt)?;
    if p.control.tilt_controller == rigloop::ControllerKind::Lqg {
        return Err((
            "control.tilt_controller".into(),
            "the LQG is designed for the pan axis only: use \"model\" or \"pid\"".into(),
        ));
    }
    check_model_tilt(p)?;
    in_range(
        "control.lqr_pan.q_position",
        p.control.lqr_pan.q_position,
        0.0,
        1e12,
    )?;
    in_range(
        "control.lqr_pan.q_velocity",
        p.control.lqr_pan.q_velocity,
        0.0,
        1e12,
    )?;
    in_range(
        "control.lqr_pan.r_torque",
        p.control.lqr_pan.r_torque,
        1e-12,
        1e12,
    )?;
    positive_up_to(
        "control.kalman_pan.process_torque_sigma_nm",
        p.control.kalman_pan.process_torque_sigma_nm,
        1e-9,
        1e3,
        "N.m",
    )?;
    positive_up_to(
        "control.kalman_pan.measurement_sigma_rad",
        p.control.kalman_pan.measurement_sigma_rad,
        1e-12,
        1e3,
        "rad",
    )?;
    positive_up_to(
        "control.trajectory.pan_velocity_max_rad_s",
        p.control.trajectory.pan_velocity_max_rad_s,
        1e-3,
        1e4,
        "rad/s",
    )?;
    if p.control.trajectory.pan_velocity_max_rad_s > p.pan.velocity_limit_rad_s {
        return Err((
            "control.trajectory.pan_velocity_max_rad_s".into(),
            format!(
                "{} rad/s is above the pan's safety limit pan.velocity_limit_rad_s ({} rad/s)",
                p.control.trajectory.pan_velocity_max_rad_s, p.pan.velocity_limit_rad_s
            ),
        ));
    }
    positive_up_to(
        "control.trajectory.pan_accel_max_rad_s2",
        p.control.trajectory.pan_accel_max_rad_s2,
        1e-3,
        1e6,
        "rad/s^2",
    )?;
    Ok(())
}

/// `[ball]`.
fn check_ball(p: &Profile) -> Check {
    positive_up_to("ball.mass_kg", p.ball.mass_kg, 1e-4, 10.0, "kg")?;
    positive_up_to("ball.diameter_m", p.ball.diameter_m, 1e-3, 1.0, "m")?;
    in_range("ball.drag_coefficient", p.ball.drag_coefficient, 0.0, 10.0)?;
    in_range("ball.drag_spread_sigma", p.ball.drag_spread_sigma, 0.0, 0.5)?;
    in_range("ball.lift_coefficient", p.ball.lift_coefficient, 0.0, 1.0)?;
    in_range_unit(
        "ball.spin_decay_per_s",
        p.ball.spin_decay_per_s,
        0.0,
        100.0,
        "1/s",
    )?;
    in_range_unit(
        "ball.air_density_kg_m3",
        p.ball.air_density_kg_m3,
        0.0,
        100.0,
        "kg/m^3",
    )?;
    Ok(())
}

/// `[impact]`.
fn check_impact(p: &Profile) -> Check {
    in_range("impact.restitution", p.impact.restitution, 0.0, 1.0)?;
    in_range(
        "impact.tangential_friction",
        p.impact.tangential_friction,
        0.0,
        10.0,
    )?;
    Ok(())
}

/// `[paddle]`.
fn check_paddle(p: &Profile) -> Check {
    positive_up_to(
        "paddle.radius_from_pan_axis_m",
        p.paddle.radius_from_pan_axis_m,
        1e-3,
        10.0,
        "m",
    )?;
    positive_up_to(
        "paddle.face_radius_m",
        p.paddle.face_radius_m,
        1e-3,
        1.0,
        "m",
    )?;
    in_range_unit(
        "paddle.face_offset_from_tilt_axis_m",
        p.paddle.face_offset_from_tilt_axis_m,
        -1.0,
        1.0,
        "m",
    )?;
    Ok(())
}

/// `[launcher]`.
fn check_launcher(p: &Profile) -> Check {
    positive_up_to(
        "launcher.speed_mean_mps",
        p.launcher.speed_mean_mps,
        0.01,
        100.0,
        "m/s",
    )?;
    in_range_unit(
        "launcher.speed_sigma_mps",
        p.launcher.speed_sigma_mps,
        0.0,
        10.0,
        "m/s",
    )?;
    in_range_unit(
        "launcher.angle_sigma_rad",
        p.launcher.angle_sigma_rad,
        0.0,
        1.0,
        "rad",
    )?;
    in_range_unit(
        "launcher.height_above_floor_m",
        p.launcher.height_above_floor_m,
        0.0,
        100.0,
        "m",
    )?;
    Ok(())
}

/// `[strike]`.
fn check_strike(p: &Profile) -> Check {
    positive_up_to(
        "strike.zone_height_m",
        p.strike.zone_height_m,
        1e-3,
        100.0,
        "m",
    )?;
    in_range_unit(
        "strike.pan_strike_angle_rad",
        p.strike.pan_strike_angle_rad,
        -100.0,
        100.0,
        "rad",
    )?;
    positive_up_to(
        "strike.target_distance_m",
        p.strike.target_distance_m,
        1e-3,
        1000.0,
        "m",
    )?;
    let st = &p.strike;
    in_range_unit("strike.pan_rest_rad", st.pan_rest_rad, -6.3, 6.3, "rad")?;
    in_range_unit("strike.tilt_min_rad", st.tilt_min_rad, 0.0, 1.5, "rad")?;
    in_range_unit("strike.tilt_max_rad", st.tilt_max_rad, 0.0, 1.5, "rad")?;
    if st.tilt_max_rad <= st.tilt_min_rad {
        return Err((
            "strike.tilt_max_rad".into(),
            format!(
                "must be above strike.tilt_min_rad ({}), got {}",
                st.tilt_min_rad, st.tilt_max_rad
            ),
        ));
    }
    in_range_unit(
        "strike.paddle_speed_min_mps",
        st.paddle_speed_min_mps,
        0.0,
        100.0,
        "m/s",
    )?;
    positive_up_to("strike.plan_lead_s", st.plan_lead_s, 0.05, 5.0, "s")?;
    in_range_unit("strike.feedback_gain", st.feedback_gain, 0.0, 1.0, "")?;
    for (key, b, max, unit) in [
        ("strike.feedback_range_m", &st.feedback_range_m, 1.0, "m"),
        (
            "strike.feedback_angle_rad",
            &st.feedback_angle_rad,
            0.5,
            "rad",
        ),
        ("strike.feedback_timing_s", &st.feedback_timing_s, 0.1, "s"),
    ] {
        positive_up_to(&format!("{key}.prior"), b.prior, 1e-6, max, unit)?;
        positive_up_to(&format!("{key}.strike"), b.strike, 1e-6, max, unit)?;
        in_range_unit(&format!("{key}.drift"), b.drift, 0.0, max, unit)?;
    }
    in_range_unit(
        "strike.landing_tape_sigma_m",
        st.landing_tape_sigma_m,
        0.0,
        0.5,
        "m",
    )?;
    in_range_unit(
        "strike.face_square_fraction",
        st.face_square_fraction,
        0.0,
        0.95,
        "",
    )?;
    in_range_unit("strike.face_edge_sigmas", st.face_edge_sigmas, 0.0, 5.0, "")?;
    in_range_unit("strike.lateral_limit_m", st.lateral_limit_m, 0.0, 10.0, "m")?;
    positive_up_to(
        "strike.tilt_ready_tolerance_rad",
        st.tilt_ready_tolerance_rad,
        1e-4,
        0.5,
        "rad",
    )?;
    Ok(())
}

/// `[sim]`: the simulated rig's imperfections.
fn check_sim(p: &Profile) -> Check {
    in_range(
        "sim.encoder_noise_counts",
        p.sim.encoder_noise_counts,
        0.0,
        1000.0,
    )?;
    in_range(
        "sim.encoder_offset_pan_rad",
        p.sim.encoder_offset_pan_rad,
        -0.5,
        0.5,
    )?;
    in_range(
        "sim.encoder_offset_tilt_rad",
        p.sim.encoder_offset_tilt_rad,
        -0.5,
        0.5,
    )?;
    in_range("sim.lens_k1", p.sim.lens_k1, -1.0, 1.0)?;
    in_range("sim.camera_roll_rad", p.sim.camera_roll_rad, -0.2, 0.2)?;
    in_range("sim.camera2_lens_k1", p.sim.camera2_lens_k1, -1.0, 1.0)?;
    let d = &p.sim.detector;
    for (key, v, lo, hi) in [
        ("sim.detector.bias_u_px", d.bias_u_px, -10.0, 10.0),
        ("sim.detector.bias_v_px", d.bias_v_px, -10.0, 10.0),
        (
            "sim.detector.bias_spread_u_px",
            d.bias_spread_u_px,
            0.0,
            10.0,
        ),
        (
            "sim.detector.bias_spread_v_px",
            d.bias_spread_v_px,
            0.0,
            10.0,
        ),
        ("sim.detector.time_shift_s", d.time_shift_s, -0.1, 0.1),
        (
            "sim.detector.time_shift_spread_s",
            d.time_shift_spread_s,
            0.0,
            0.1,
        ),
        (
            "sim.detector.launch_sigma_u_px",
            d.launch_sigma_u_px,
            0.0,
            10.0,
        ),
        (
            "sim.detector.launch_sigma_v_px",
            d.launch_sigma_v_px,
            0.0,
            10.0,
        ),
        ("sim.detector.sigma_u_px", d.sigma_u_px, 0.0, 10.0),
        ("sim.detector.sigma_v_px", d.sigma_v_px, 0.0, 10.0),
        ("sim.detector.miss_rate", d.miss_rate, 0.0, 0.5),
        ("sim.detector.false_rate", d.false_rate, 0.0, 0.5),
    ] {
        in_range_unit(key, v, lo, hi, "")?;
    }
    in_range("sim.camera2_roll_rad", p.sim.camera2_roll_rad, -0.2, 0.2)?;
    in_range(
        "sim.magnus_lift_coefficient",
        p.sim.magnus_lift_coefficient,
        0.0,
        1.0,
    )?;
    in_range("sim.spin_decay_per_s", p.sim.spin_decay_per_s, 0.0, 100.0)?;
    Ok(())
}

/// One camera's section (`[camera]` or `[camera2]`).
fn check_camera(name: &str, c: &Camera) -> Check {
    let k = |f: &str| format!("{name}.{f}");
    if c.width_px < 16 || c.width_px > 8192 {
        return Err((
            k("width_px"),
            format!("must be 16..8192, got {}", c.width_px),
        ));
    }
    if c.height_px < 16 || c.height_px > 8192 {
        return Err((
            k("height_px"),
            format!("must be 16..8192, got {}", c.height_px),
        ));
    }
    in_range_unit(&k("frame_rate_hz"), c.frame_rate_hz, 1.0, 1000.0, "Hz")?;
    in_range_unit(
        &k("horizontal_fov_deg"),
        c.horizontal_fov_deg,
        1.0,
        170.0,
        "degrees",
    )?;
    in_range_unit(
        &k("exposure_s"),
        c.exposure_s,
        0.0,
        1.0 / c.frame_rate_hz,
        "s (one frame period)",
    )?;
    positive_up_to(&k("distance_m"), c.distance_m, 0.01, 1000.0, "m")?;
    in_range_unit(
        &k("center_height_m"),
        c.center_height_m,
        -1000.0,
        1000.0,
        "m",
    )?;
    in_range(&k("noise_sigma"), c.noise_sigma, 0.0, 255.0)?;
    in_range_unit(&k("latency_s"), c.latency_s, 0.0, 10.0, "s")?;
    in_range_unit(&k("jitter_s"), c.jitter_s, 0.0, 1.0, "s")?;
    in_range_unit(
        &k("readout_s"),
        c.readout_s,
        0.0,
        1.0 / c.frame_rate_hz,
        "s (one frame period)",
    )?;
    if !(c.frame_rate_tolerance.is_finite()
        && c.frame_rate_tolerance > 0.0
        && c.frame_rate_tolerance <= 0.1)
    {
        return Err((
            k("frame_rate_tolerance"),
            format!(
                "must be in (0, 0.1] (relative), got {}",
                crate::inputs::Num(c.frame_rate_tolerance)
            ),
        ));
    }
    let fmt_ok = c.pixel_format == "auto"
        || (c.pixel_format.len() == 4
            && c.pixel_format
                .bytes()
                .all(|b| b.is_ascii_graphic() || b == b' '));
    if !fmt_ok {
        return Err((
            k("pixel_format"),
            format!(
                "must be a four-character code (\"MJPG\", \"YUYV\") or \"auto\", got \"{}\"",
                crate::inputs::clip(&c.pixel_format)
            ),
        ));
    }
    if !(1..=32).contains(&c.buffer_frames) {
        return Err((
            k("buffer_frames"),
            format!("must be 1..32, got {}", c.buffer_frames),
        ));
    }
    if c.folder_keep_frames > 1_000_000 {
        return Err((
            k("folder_keep_frames"),
            format!("must be 0..1000000, got {}", c.folder_keep_frames),
        ));
    }
    if c.dirt_specks > 100_000 {
        return Err((
            k("dirt_specks"),
            format!("must be 0..100000, got {}", c.dirt_specks),
        ));
    }
    Ok(())
}

/// The largest magnitude an uncertainty entry's number may have.
pub const MAX_UNCERTAINTY_ABS: f64 = 1e9;

/// Each uncertainty entry names a numeric profile key and gives exactly one
/// finite, non-negative width (or an ordered range).
pub(super) fn check_uncertainty(p: &Profile) -> Check {
    let value = serde_json::to_value(p).unwrap_or(serde_json::Value::Null);
    for (key, spec) in &p.uncertainty {
        let ukey = format!("uncertainty.{key}");
        let mut v = &value;
        for part in key.split('.') {
            v = v.get(part).unwrap_or(&serde_json::Value::Null);
        }
        if !v.is_f64() || key.starts_with("uncertainty.") {
            return Err((
                ukey,
                format!("'{key}' is not a numeric (floating-point) key of the profile"),
            ));
        }
        // No profile value is near 1e9; a spread beyond it is no rig's.
        for (field, v) in [
            ("about", spec.about),
            ("relative", spec.relative),
            ("plus_minus", spec.plus_minus),
            ("min", spec.min),
            ("max", spec.max),
        ] {
            if let Some(v) = v.filter(|v| !(v.is_finite() && v.abs() <= MAX_UNCERTAINTY_ABS)) {
                return Err((
                    format!("{ukey}.{field}"),
                    format!(
                        "{} is beyond any profile value (within ±{MAX_UNCERTAINTY_ABS:e})",
                        crate::inputs::Num(v)
                    ),
                ));
            }
        }
        let given = [
            spec.relative.is_some(),
            spec.plus_minus.is_some(),
            spec.min.is_some() || spec.max.is_some(),
        ];
        if given.iter().filter(|g| **g).count() != 1 {
            return Err((
                ukey,
                "give exactly one of relative, plus_minus, or min and max".into(),
            ));
        }
        if let Some(r) = spec.relative {
            in_range(&ukey, r, 0.0, 0.9)?;
        }
        if let Some(a) = spec.about {
            if !a.is_finite() {
                return Err((ukey, format!("about must be finite, got {a}")));
            }
            if spec.relative.is_none() && spec.plus_minus.is_none() {
                return Err((
                    ukey,
                    "about goes with relative or plus_minus (a min/max range is absolute)".into(),
                ));
            }
        }
        if let Some(h) = spec.plus_minus {
            if !(h.is_finite() && h >= 0.0) {
                return Err((ukey, format!("plus_minus must be finite and ≥ 0, got {h}")));
            }
        }
        if spec.min.is_some() || spec.max.is_some() {
            match (spec.min, spec.max) {
                (Some(lo), Some(hi)) if lo.is_finite() && hi.is_finite() && lo <= hi => {}
                _ => {
                    return Err((
                        ukey,
                        "min and max must both be given, finite, with min ≤ max".into(),
                    ))
                }
            }
        }
    }
    Ok(())
}
