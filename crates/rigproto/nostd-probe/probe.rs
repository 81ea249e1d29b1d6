//! A freestanding user of rigproto, rigloop and rigboard: encodes, decodes
//! and runs the clock estimator, runs the servo loop with every controller,
//! and runs the board in front of it, so the linker keeps every layer (see
//! Cargo.toml for why).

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

/// The board's outputs, counted.
struct Counts {
    frames: u32,
    commands: u32,
}

impl rigboard::BoardIo for Counts {
    fn send(&mut self, _frame: &[u8], _message: &Message) -> bool {
        self.frames += 1;
        true
    }
    fn command(&mut self, _command: rigboard::BoardCommand) {
        self.commands += 1;
    }
    fn event(&mut self, _event: rigboard::BoardEvent) {}
}

/// Run the board: boot, a Hello, an Arm, ten samples of the loop and a tick;
/// returns the frames it sent (HelloAck, Ack, one telemetry batch: 3).
#[no_mangle]
pub extern "C" fn rigboard_probe(t_us: u64) -> u32 {
    use rigboard::{Board, BoardCommand, BoardConfig};
    use rigloop::*;
    let limits = rigproto::AxisLimits {
        counts_per_rev: 4096,
        torque_limit_nm: 0.7,
        velocity_limit_rad_s: 20.0,
        position_min_rad: -2.0,
        position_max_rad: 2.0,
        torque_per_volt_nm_per_v: 0.06,
        max_voltage_v: 12.0,
    };
    let gains = PidGains {
        kp_nm_per_rad: 5.0,
        ki_nm_per_rad_s: 1.0,
        kd_nm_s_per_rad: 0.1,
        derivative_pole_rad_s: 150.0,
        integrator_limit_nm: 0.2,
    };
    let mut board = Board::new(BoardConfig {
        limits: [limits; 2],
        servo_period_us: 1000,
        watchdog_timeout_us: 20_000,
        loop_watchdog_s: 0.019,
        firmware_id: 1,
        capabilities: rigproto::Capabilities(rigproto::Capabilities::PID),
        pid_gains: [gains; 2],
        starts_on_model: [false; 2],
    });
    let mut io = Counts {
        frames: 0,
        commands: 0,
    };
    board.boot(&mut io);
    let mut buf = [0u8; MAX_ENCODED_LEN];
    let hello = Message::Hello(rigproto::Hello {
        min_version: 1,
        max_version: 1,
        host_max_frame_len: 608,
    });
    for (seq, msg) in [(0, hello), (1, Message::Arm)] {
        let n = encode_frame(&msg, seq, &mut buf).unwrap_or(0);
        board.receive_bytes(&buf[..n], t_us, t_us, &mut io);
    }
    board.feed_watchdog(&mut io);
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
            watchdog_timeout_s: 0.019,
        },
        pan_controller: ControllerKind::Pid,
        tilt_controller: ControllerKind::Pid,
    };
    let mut lp = ServoLoop::new(cfg, &[gains; 2], None, None);
    let _ = lp.apply(&LoopCommand::Arm);
    for k in 1..=10u64 {
        let now = t_us + k * 1000;
        let s = lp.step(now as f64 * 1e-6, [0, 0]).sample;
        board.on_samples(&[s], now, &mut io);
        board.tick(now, &mut io);
    }
    let _ = BoardCommand::Launch { speed_mps: None };
    if io.commands >= 3 {
        io.frames
    } else {
        0
    }
}
