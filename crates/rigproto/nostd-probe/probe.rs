//! A freestanding user of rigproto and rigloop: encodes, decodes and runs
//! the clock estimator, and runs the servo loop with every controller, so
//! the linker keeps every layer (see Cargo.toml for why).

#![no_std]

use rigproto::{encode_frame, ClockSync, LinkDecoder, Message, MAX_ENCODED_LEN};

#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {
    loop {}
}

/// Encode an Arm frame, decode it back and feed the clock estimator;
/// returns the number of frames decoded (1).
#[no_mangle]
pub extern "C" fn rigproto_probe(seq: u16) -> u32 {
    let mut buf = [0u8; MAX_ENCODED_LEN];
    let n = encode_frame(&Message::Arm, seq, &mut buf).unwrap_or(0);
    let mut dec = LinkDecoder::new();
    let mut ok = 0;
    dec.feed(&buf[..n], |r| ok += u32::from(r.is_ok()));
    let mut sync: ClockSync<8> = ClockSync::new(1000);
    for k in 0..5u64 {
        sync.add(k * 1000, 77 + k * 1000);
    }
    let d = sync.estimate().map_or(0, |e| e.host_to_device_us(2077));
    ok + u32::from(d == 2000) - 1
}

/// Run the servo loop: arm, hold the tilt on its model-based controller and
/// the pan on a PID, then an e-stop; returns the number of periods whose
/// voltages stayed within the limits (100) when the e-stop held them at zero.
#[no_mangle]
pub extern "C" fn rigloop_probe(counts_pan: i64, counts_tilt: i64) -> u32 {
    use rigloop::*;
    let axis = AxisLimits {
        torque_limit_nm: 0.7,
        velocity_limit_rad_s: 20.0,
        position_min_rad: -2.0,
        position_max_rad: 2.0,
        continuous_rotation: false,
        following_error_limit_rad: 0.5,
    };
    let cfg = LoopConfig {
        period_s: 0.001,
        torque_per_volt_nm_per_v: [0.06; 2],
        max_voltage_v: [12.0; 2],
        rad_per_count: [0.0015; 2],
        safety: SafetyConfig {
            axes: [axis; 2],
            watchdog_timeout_s: 1.0,
        },
        pan_controller: ControllerKind::Pid,
        tilt_controller: ControllerKind::Model,
    };
    let gains = PidGains {
        kp_nm_per_rad: 5.0,
        ki_nm_per_rad_s: 1.0,
        kd_nm_s_per_rad: 0.1,
        derivative_pole_rad_s: 150.0,
        integrator_limit_nm: 0.2,
    };
    let tilt = TiltModelConfig {
        period_s: 0.001,
        inertia_kg_m2: 0.003,
        gravity_sin_nm: 0.1,
        gravity_cos_nm: 0.0,
        friction: Friction::ZERO,
        friction_smoothing_rad_s: 0.01,
        kp_nm_per_rad: 4.0,
        kd_nm_s_per_rad: 0.2,
        ki_nm_per_rad_s: 10.0,
        integral_dead_band_rad: 0.001,
        integrator_limit_nm: 0.2,
        observer_l_position: 0.5,
        observer_l_velocity_per_s: 50.0,
        torque_budget_fraction: 0.8,
        min_move_s: 0.05,
    };
    let mut lp = ServoLoop::new(cfg, &[gains; 2], Some(LqgParams::default()), Some(tilt));
    let _ = lp.apply(&LoopCommand::Arm);
    let _ = lp.apply(&LoopCommand::SetPoint {
        axis: AxisId::Tilt,
        position_rad: 0.5,
    });
    let mut ok = 0;
    for k in 0..100 {
        let s = lp.step(k as f64 * 0.001, [counts_pan, counts_tilt]).sample;
        ok += u32::from(s.voltage_v.iter().all(|v| v.abs() <= 12.0));
    }
    let _ = lp.apply(&LoopCommand::EStop);
    let s = lp.step(0.1, [counts_pan, counts_tilt]).sample;
    if s.voltage_v == [0.0; 2] {
        ok
    } else {
        0
    }
}
