//! The board's duties, checked on the board alone and on the board in front
//! of the servo loop (`rigloop::ServoLoop`, encoders at rest): pure, device
//! time driven by the test, no threads and no wall clock.

extern crate std;

use super::*;
use rigloop::{AxisLimits as LoopAxisLimits, AxisMode, LoopConfig, SafetyConfig, ServoLoop};
use std::vec::Vec;

const PERIOD_US: u64 = 1000;

fn pid() -> PidGains {
    PidGains {
        kp_nm_per_rad: 5.0,
        ki_nm_per_rad_s: 1.0,
        kd_nm_s_per_rad: 0.1,
        derivative_pole_rad_s: 150.0,
        integrator_limit_nm: 0.2,
    }
}

fn config() -> BoardConfig {
    let axis = proto::AxisLimits {
        counts_per_rev: 4096,
        torque_limit_nm: 0.7,
        velocity_limit_rad_s: 20.0,
        position_min_rad: -2.0,
        position_max_rad: 2.0,
        torque_per_volt_nm_per_v: 0.06,
        max_voltage_v: 12.0,
    };
    BoardConfig {
        limits: [axis; 2],
        servo_period_us: 1000,
        watchdog_timeout_us: 20_000,
        loop_watchdog_s: 0.018,
        firmware_id: 0xB5E0_0001,
        capabilities: proto::Capabilities(
            proto::Capabilities::PID | proto::Capabilities::TRAJECTORY,
        ),
        pid_gains: [pid(); 2],
        starts_on_model: [false, false],
    }
}

fn servo_loop() -> ServoLoop {
    let axis = LoopAxisLimits {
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
        rad_per_count: [core::f64::consts::TAU / 4096.0; 2],
        safety: SafetyConfig {
            axes: [axis; 2],
            // The board sets it at boot; a loop left at 1 s would hide it.
            watchdog_timeout_s: 1.0,
        },
        pan_controller: rigloop::ControllerKind::Pid,
        tilt_controller: rigloop::ControllerKind::Pid,
    };
    ServoLoop::new(cfg, &[pid(); 2], None, None)
}

/// What the board asked for, in order.
#[derive(Default)]
struct Recorder {
    /// Each frame as the host would decode it.
    sent: Vec<proto::Received>,
    commands: Vec<BoardCommand>,
    events: Vec<BoardEvent>,
    /// The transmit queue takes frames (false: it is full).
    accept: bool,
    host_decoder: proto::LinkDecoder,
}

impl BoardIo for Recorder {
    fn send(&mut self, frame: &[u8], message: &Message) -> bool {
        if !self.accept {
            return false;
        }
        let mut decoded = None;
        self.host_decoder.feed(frame, |r| decoded = Some(r));
        let r = decoded.expect("one whole frame").expect("a valid frame");
        // (Debug, not ==: a refusal's detail may be NaN.)
        assert_eq!(
            std::format!("{:?}", r.message),
            std::format!("{message:?}"),
            "the frame is the message"
        );
        self.sent.push(r);
        true
    }
    fn command(&mut self, command: BoardCommand) {
        self.commands.push(command);
    }
    fn event(&mut self, event: BoardEvent) {
        self.events.push(event);
    }
}

/// A host, the board and the loop, one period at a time.
struct Rig {
    board: Board,
    lp: ServoLoop,
    io: Recorder,
    host: proto::FrameEncoder,
    /// Device time of the last period, µs.
    t_us: u64,
    /// The loop's commands since the start.
    applied: usize,
    launches: usize,
}

impl Rig {
    fn new() -> Self {
        let mut r = Rig {
            board: Board::new(config()),
            lp: servo_loop(),
            io: Recorder {
                accept: true,
                ..Default::default()
            },
            host: proto::FrameEncoder::new(),
            t_us: 0,
            applied: 0,
            launches: 0,
        };
        r.board.boot(&mut r.io);
        r.apply();
        r
    }

    /// Hand the loop what the board commanded (between periods, as a
    /// firmware does); relay its refusals.
    fn apply(&mut self) {
        while self.applied < self.io.commands.len() {
            let c = self.io.commands[self.applied];
            self.applied += 1;
            match c {
                BoardCommand::Loop(cmd) => {
                    let before = self.lp.latched();
                    let refused = self.lp.apply(&cmd).is_err();
                    // An e-stop latches at once: reported as the loop's trip.
                    if let (None, Some(trip)) = (before, self.lp.latched()) {
                        self.board.on_trip(&trip, self.t_us, &mut self.io);
                    }
                    if refused {
                        self.board.on_loop_refused(
                            RefusalReason::NotArmed,
                            self.t_us,
                            &mut self.io,
                        );
                    }
                }
                BoardCommand::Launch { .. } => {
                    self.launches += 1;
                    self.board.on_launched(self.t_us + PERIOD_US);
                }
            }
        }
    }

    /// The host sends `msg`; it arrives now. Returns its sequence number.
    fn host_sends(&mut self, msg: Message) -> u16 {
        let mut buf = [0u8; proto::MAX_ENCODED_LEN];
        let (seq, n) = self.host.encode(&msg, &mut buf).unwrap();
        self.board
            .receive_bytes(&buf[..n], self.t_us, self.t_us, &mut self.io);
        self.board.feed_watchdog(&mut self.io);
        self.apply();
        seq
    }

    /// One servo period.
    fn period(&mut self) {
        self.t_us += PERIOD_US;
        let step = self.lp.step(self.t_us as f64 * 1e-6, [0, 0]);
        self.board
            .on_samples(&[step.sample], self.t_us, &mut self.io);
        if let Some(trip) = step.new_trip {
            self.board.on_trip(&trip, self.t_us, &mut self.io);
        }
        self.board.tick(self.t_us, &mut self.io);
        self.apply();
    }

    fn periods(&mut self, n: u64) {
        for _ in 0..n {
            self.period();
        }
    }

    /// Periods with the host heartbeating every 5 ms.
    fn periods_talking(&mut self, n: u64) {
        for k in 0..n {
            self.period();
            if k % 5 == 4 {
                self.host_sends(Message::Heartbeat(proto::Heartbeat::default()));
            }
        }
    }

    fn hello(&mut self) -> proto::HelloAck {
        self.host = proto::FrameEncoder::new();
        self.host_sends(Message::Hello(proto::Hello {
            min_version: 1,
            max_version: 1,
            host_max_frame_len: 608,
        }));
        match self.io.sent.last().map(|r| r.message) {
            Some(Message::HelloAck(a)) => a,
            other => panic!("no HelloAck: {other:?}"),
        }
    }

    fn arm_and_hold(&mut self) {
        self.hello();
        self.host_sends(Message::Arm);
        assert!(matches!(self.last_message(), Message::Ack(_)));
        self.host_sends(Message::SetPoint {
            axis: proto::Axis::Tilt,
            position_rad: 0.0,
        });
        assert!(matches!(self.last_message(), Message::Ack(_)));
    }

    fn last_message(&self) -> Message {
        self.io.sent.last().expect("a frame").message
    }

    fn refusal(&self) -> proto::Refusal {
        match self.last_message() {
            Message::Refusal(r) => r,
            other => panic!("not a refusal: {other:?}"),
        }
    }

    fn faults(&self) -> Vec<proto::Fault> {
        self.io
            .sent
            .iter()
            .filter_map(|r| match r.message {
                Message::Fault(f) => Some(f),
                _ => None,
            })
            .collect()
    }

    fn batches(&self) -> Vec<proto::TelemetryBatch> {
        self.io
            .sent
            .iter()
            .filter_map(|r| match r.message {
                Message::Telemetry(b) => Some(b),
                _ => None,
            })
            .collect()
    }

    /// A flat segment (the rig at rest stays on its reference) on the tilt.
    fn segment(&mut self, start_us: u64, duration_us: u32, replace: bool) -> Message {
        self.host_sends(Message::TrajectorySegment(proto::TrajectorySegment {
            axis: proto::Axis::Tilt,
            replace,
            start_time_us: start_us,
            duration_us,
            coefficients: [0.0; 6],
        }));
        self.last_message()
    }
}

#[test]
fn negotiation_answers_hello_and_refuses_everything_before_it() {
    let mut rig = Rig::new();
    rig.periods(3);
    let seq = rig.host_sends(Message::Arm);
    let r = rig.refusal();
    assert_eq!(
        (r.reason, r.refused_seq, r.refused_type),
        (RefusalReason::NotNegotiated, seq, 0x10)
    );
    assert!(!rig.board.armed());
    rig.periods(20);
    assert!(rig.batches().is_empty(), "no telemetry before negotiation");

    let ack = rig.hello();
    assert_eq!(ack.version, 1);
    assert_eq!(ack.samples_per_batch, SAMPLES_PER_BATCH as u8);
    assert_eq!(ack.segment_queue_depth, SEGMENT_QUEUE_DEPTH as u8);
    assert_eq!(ack.watchdog_timeout_us, 20_000);
    assert_eq!(ack.device_time_us, rig.t_us);
    assert_eq!(ack.axes, config().limits);
    // The device's sequence restarts at 0 with HelloAck.
    assert_eq!(rig.io.sent.last().unwrap().header.seq, 0);
    assert!(matches!(
        rig.io.events.last(),
        Some(BoardEvent::Hello { version: 1, .. })
    ));
    rig.periods(10);
    assert_eq!(rig.batches().len(), 1, "telemetry once negotiated");

    // No version in common: version 0, and nothing but Hello is taken.
    rig.host_sends(Message::Hello(proto::Hello {
        min_version: 2,
        max_version: 3,
        host_max_frame_len: 608,
    }));
    assert!(matches!(
        rig.last_message(),
        Message::HelloAck(proto::HelloAck { version: 0, .. })
    ));
    rig.host_sends(Message::Arm);
    assert_eq!(rig.refusal().reason, RefusalReason::NotNegotiated);
}

#[test]
fn each_command_is_acked_by_its_seq_with_hold_and_device_time() {
    let mut rig = Rig::new();
    rig.hello();
    rig.periods(5);
    // Arm arrives at 5 000 µs and is handled 250 µs later.
    let mut buf = [0u8; proto::MAX_ENCODED_LEN];
    let n = proto::encode_frame(&Message::Arm, 7, &mut buf).unwrap();
    rig.board
        .receive_bytes(&buf[..n], 5_000, 5_250, &mut rig.io);
    let Message::Ack(a) = rig.last_message() else {
        panic!("no Ack: {:?}", rig.last_message())
    };
    assert_eq!(
        (a.acked_seq, a.acked_type, a.hold_us, a.device_time_us),
        (7, 0x10, 250, 5_250)
    );
    assert!(rig.board.armed());
    assert_eq!(rig.board.last_valid_us(), 5_000);
    // The Arm went to the loop.
    assert_eq!(
        rig.io.commands.last(),
        Some(&BoardCommand::Loop(LoopCommand::Arm))
    );
    // A heartbeat is answered only when it asks for an echo.
    let before = rig.io.sent.len();
    rig.host_sends(Message::Heartbeat(proto::Heartbeat {
        host_time_us: 1,
        echo: false,
    }));
    assert_eq!(rig.io.sent.len(), before);
    let seq = rig.host_sends(Message::Heartbeat(proto::Heartbeat {
        host_time_us: 2,
        echo: true,
    }));
    assert!(
        matches!(rig.last_message(), Message::Ack(a) if a.acked_seq == seq && a.acked_type == 0x1C)
    );
}

#[test]
fn commands_that_need_the_rig_armed_are_refused_disarmed_or_latched() {
    let mut rig = Rig::new();
    rig.hello();
    let seq = rig.host_sends(Message::SetPoint {
        axis: proto::Axis::Pan,
        position_rad: 0.5,
    });
    let r = rig.refusal();
    assert_eq!(
        (r.reason, r.refused_seq, r.refused_type),
        (RefusalReason::NotArmed, seq, 0x17)
    );
    let commands = rig.io.commands.len();
    rig.host_sends(Message::Launch(proto::Launch {
        fire_time_us: 0,
        speed_mps: f32::NAN,
    }));
    assert_eq!(rig.refusal().reason, RefusalReason::NotArmed);
    assert_eq!(
        rig.io.commands.len(),
        commands,
        "a refused command has no effect"
    );

    rig.host_sends(Message::Arm);
    let seq = rig.host_sends(Message::EStop);
    // Acked, then the loop's trip reported.
    let n = rig.io.sent.len();
    assert!(
        matches!(rig.io.sent[n - 2].message, Message::Ack(a) if a.acked_seq == seq && a.acked_type == 0x12),
        "EStop is acked"
    );
    assert!(matches!(rig.last_message(), Message::Fault(f) if f.kind == proto::FaultKind::EStop));
    assert!(!rig.board.armed());
    assert_eq!(
        rig.board.latched().map(|f| f.kind),
        Some(proto::FaultKind::EStop)
    );
    rig.period();
    for msg in [
        Message::SetPoint {
            axis: proto::Axis::Pan,
            position_rad: 0.5,
        },
        Message::Arm,
    ] {
        rig.host_sends(msg);
        assert_eq!(rig.refusal().reason, RefusalReason::FaultLatched, "{msg:?}");
    }
    // ClearFault, then Arm, and the rig takes commands again.
    rig.host_sends(Message::ClearFault);
    assert!(rig.board.latched().is_none() && !rig.board.armed());
    rig.host_sends(Message::Arm);
    rig.host_sends(Message::SetPoint {
        axis: proto::Axis::Pan,
        position_rad: 0.5,
    });
    assert!(matches!(rig.last_message(), Message::Ack(_)));
    // Out of the axis's range: refused with the value.
    rig.host_sends(Message::SetPoint {
        axis: proto::Axis::Pan,
        position_rad: 2.5,
    });
    let r = rig.refusal();
    assert_eq!((r.reason, r.detail), (RefusalReason::OutOfRange, 2.5));
}

#[test]
fn a_segment_sent_again_is_acknowledged_and_queued_once() {
    let mut rig = Rig::new();
    rig.arm_and_hold();
    let start = rig.t_us + 50_000;
    for replace in [true, false] {
        let at = start + u64::from(!replace) * 10_000;
        let first = rig.segment(at, 10_000, replace);
        assert!(matches!(first, Message::Ack(_)), "{first:?}");
        let queued = rig.board.queued_segments(AxisId::Tilt);
        // Its Ack was late, so the host sends the same segment again.
        let again = rig.segment(at, 10_000, replace);
        assert!(matches!(again, Message::Ack(_)), "re-sent: {again:?}");
        assert_eq!(rig.board.queued_segments(AxisId::Tilt), queued);
    }
    assert_eq!(rig.board.queued_segments(AxisId::Tilt), 2);
    // A different segment at the same start still overlaps: out of order.
    rig.segment(start + 10_000, 20_000, false);
    assert_eq!(rig.refusal().reason, RefusalReason::OutOfOrder);
}

#[test]
fn segment_queue_holds_sixteen_per_axis_then_refuses_queue_full() {
    let mut rig = Rig::new();
    rig.arm_and_hold();
    let start = rig.t_us + 50_000;
    for k in 0..SEGMENT_QUEUE_DEPTH as u64 {
        let m = rig.segment(start + k * 10_000, 10_000, false);
        assert!(matches!(m, Message::Ack(_)), "segment {k}: {m:?}");
    }
    assert_eq!(rig.board.queued_segments(AxisId::Tilt), SEGMENT_QUEUE_DEPTH);
    rig.segment(start + 16 * 10_000, 10_000, false);
    let r = rig.refusal();
    assert_eq!((r.reason, r.detail), (RefusalReason::QueueFull, 16.0));
    assert_eq!(rig.board.queued_segments(AxisId::Tilt), SEGMENT_QUEUE_DEPTH);
    // Overlapping the last queued one: out of order.
    rig.segment(start + 15 * 10_000 + 5_000, 10_000, false);
    // (The queue is full, but order is checked first.)
    assert_eq!(rig.refusal().reason, RefusalReason::OutOfOrder);
    // The pan's queue is its own.
    rig.host_sends(Message::TrajectorySegment(proto::TrajectorySegment {
        axis: proto::Axis::Pan,
        replace: false,
        start_time_us: start,
        duration_us: 10_000,
        coefficients: [0.0; 6],
    }));
    assert!(matches!(rig.last_message(), Message::Ack(_)));
    // Replace drops what is pending, and the queue takes segments again.
    assert!(matches!(rig.segment(start, 10_000, true), Message::Ack(_)));
    assert_eq!(rig.board.queued_segments(AxisId::Tilt), 1);
}

#[test]
fn segment_starting_in_the_past_is_refused_with_its_lateness() {
    let mut rig = Rig::new();
    rig.arm_and_hold();
    rig.periods_talking(100);
    let now = rig.t_us;
    rig.segment(now - 2_500, 10_000, true);
    let r = rig.refusal();
    assert_eq!(r.reason, RefusalReason::StartInPast);
    assert!((r.detail - 0.0025).abs() < 1e-7, "lateness {} s", r.detail);
    assert_eq!(rig.board.queued_segments(AxisId::Tilt), 0);
    // Starting now is not late.
    assert!(matches!(rig.segment(now, 10_000, true), Message::Ack(_)));
}

/// Periods until the first Fault frame, or `limit`.
fn periods_to_fault(rig: &mut Rig, limit: u64) -> Option<(u64, proto::Fault)> {
    let t0 = rig.t_us;
    for _ in 0..limit {
        rig.period();
        if let Some(f) = rig.faults().first() {
            return Some((rig.t_us - t0, *f));
        }
    }
    None
}

#[test]
fn watchdog_trips_a_holding_rig_whose_host_is_silent_for_20_ms() {
    // A host that keeps talking every 5 ms is never tripped.
    let mut rig = Rig::new();
    rig.arm_and_hold();
    for _ in 0..40 {
        rig.periods(5);
        rig.host_sends(Message::Heartbeat(proto::Heartbeat::default()));
    }
    assert!(rig.faults().is_empty(), "{:?}", rig.faults());

    // Silent: tripped after the loop's 18 ms, inside the promised 20 ms.
    let last_frame_us = rig.t_us;
    let (after_us, f) = periods_to_fault(&mut rig, 100).expect("a watchdog trip");
    assert_eq!(f.kind, proto::FaultKind::Watchdog);
    assert!(
        (18_000..=20_000).contains(&after_us),
        "tripped {after_us} µs after the host's last frame"
    );
    assert!(
        (f.value - after_us as f32 * 1e-6).abs() < 1e-6,
        "value {} s",
        f.value
    );
    assert!(!rig.board.armed());
    assert_eq!(rig.board.counters().watchdog_trips, 1);
    assert!(rig.io.events.iter().any(|e| matches!(e,
        BoardEvent::Watchdog { last_valid_us, silence_us, .. }
            if *last_valid_us == last_frame_us && *silence_us == after_us)));
    // Its samples show zero voltage from the period that tripped.
    assert!(
        rig.lp
            .step(rig.t_us as f64 * 1e-6 + 1e-3, [0, 0])
            .sample
            .voltage_v
            == [0.0; 2]
    );
}

#[test]
fn frames_the_board_rejects_do_not_feed_the_watchdog() {
    let mut rig = Rig::new();
    rig.arm_and_hold();
    let t0 = rig.t_us;
    for _ in 0..30 {
        rig.period();
        // Line noise: a CRC-bad frame every period.
        rig.board.receive_bytes(
            &[0x05, 0x01, 0x10, 0x01, 0x01, 0x00],
            rig.t_us,
            rig.t_us,
            &mut rig.io,
        );
        rig.board.feed_watchdog(&mut rig.io);
        rig.apply();
    }
    let f = rig.faults();
    assert_eq!(f.first().map(|f| f.kind), Some(proto::FaultKind::Watchdog));
    assert!(f[0].device_time_us - t0 <= 20_000);
    assert_eq!(rig.board.counters().rx_errors, 30);
}

/// Arm, hold, then commit a swing of five 20 ms segments starting 30 ms
/// ahead (more than the loop takes at once: the board keeps it fed), and
/// fall silent. Returns the swing's end, device µs.
fn commit_swing(rig: &mut Rig) -> u64 {
    rig.arm_and_hold();
    let start = rig.t_us + 30_000;
    for k in 0..5 {
        let m = rig.segment(start + k * 20_000, 20_000, k == 0);
        assert!(matches!(m, Message::Ack(_)), "{m:?}");
    }
    start + 100_000
}

#[test]
fn no_watchdog_trip_while_a_committed_swing_runs() {
    let mut rig = Rig::new();
    let end_us = commit_swing(&mut rig);
    let mut tracked = 0;
    while rig.t_us < end_us {
        rig.period();
        assert!(
            rig.faults().is_empty(),
            "tripped at {} µs, the swing ends at {end_us}",
            rig.t_us
        );
        tracked += u32::from(rig.lp.mode(AxisId::Tilt) == AxisMode::Track);
    }
    // The loop followed the whole swing, on segments the board handed it.
    assert!(tracked >= 100, "tracked {tracked} periods");
    assert!(rig.board.armed());
}

#[test]
fn watchdog_trips_again_once_the_committed_swing_ends() {
    let mut rig = Rig::new();
    let end_us = commit_swing(&mut rig);
    let (_, f) = periods_to_fault(&mut rig, 400).expect("a trip after the swing");
    assert_eq!(f.kind, proto::FaultKind::Watchdog);
    let after_end = f.device_time_us as i64 - end_us as i64;
    assert!(
        (18_000..=20_000).contains(&after_end),
        "tripped {after_end} µs after the swing ended"
    );
}

#[test]
fn telemetry_goes_in_batches_of_ten_and_counts_what_was_dropped() {
    let mut rig = Rig::new();
    rig.hello();
    rig.periods(10);
    let b = rig.batches();
    assert_eq!(b.len(), 1);
    assert_eq!(b[0].samples().len(), SAMPLES_PER_BATCH);
    assert_eq!(b[0].dropped_samples, 0);
    assert_eq!(b[0].tx_time_us, rig.t_us);
    assert_eq!(b[0].base_time_us(), rig.t_us - 9 * PERIOD_US);
    // The UART queue is full for one batch: it is dropped and counted.
    rig.io.accept = false;
    rig.periods(10);
    rig.io.accept = true;
    // Line noise meanwhile: two rejected frames.
    rig.board.receive_bytes(
        &[0x03, 0x01, 0x10, 0x00, 0x05, 0x00],
        rig.t_us,
        rig.t_us,
        &mut rig.io,
    );
    rig.periods(10);
    let b = rig.batches();
    assert_eq!(b.len(), 2);
    assert_eq!(b[1].samples().len(), SAMPLES_PER_BATCH);
    assert_eq!(b[1].dropped_samples, 10);
    assert_eq!(b[1].rx_errors, 2);
    assert_eq!(rig.board.counters().dropped_samples, 10);
    // The next batch starts counting afresh.
    rig.periods(10);
    assert_eq!(rig.batches()[2].dropped_samples, 0);
}

#[test]
fn a_batch_sent_late_is_stamped_at_most_65535_us_after_its_first_sample() {
    let mut board = Board::new(config());
    let mut io = Recorder {
        accept: true,
        ..Default::default()
    };
    let mut enc = proto::FrameEncoder::new();
    let mut buf = [0u8; proto::MAX_ENCODED_LEN];
    let hello = Message::Hello(proto::Hello {
        min_version: 1,
        max_version: 1,
        host_max_frame_len: 608,
    });
    let (_, n) = enc.encode(&hello, &mut buf).unwrap();
    board.receive_bytes(&buf[..n], 0, 0, &mut io);
    let mut lp = servo_loop();
    let samples: Vec<Sample> = (1..=10)
        .map(|k| lp.step(k as f64 * 1e-3, [0, 0]).sample)
        .collect();
    // Handed over 200 ms late (a stalled board).
    board.on_samples(&samples, 210_000, &mut io);
    let Some(Message::Telemetry(b)) = io.sent.last().map(|r| r.message) else {
        panic!("no batch")
    };
    assert_eq!(b.base_time_us(), 1_000);
    assert_eq!(b.tx_time_us, 1_000 + 65_535);
}

#[test]
fn a_latched_fault_is_repeated_once_a_second() {
    let mut rig = Rig::new();
    rig.arm_and_hold();
    rig.host_sends(Message::EStop);
    // The loop latches the e-stop as it takes it; its trip is reported.
    let first = rig.faults();
    assert_eq!(first.len(), 1, "the loop's trip is reported");
    assert_eq!(first[0].kind, proto::FaultKind::EStop);
    let t_first = rig.t_us;
    // Keep the host talking (it does not matter to a latched board).
    while rig.t_us < t_first + FAULT_REPEAT_US - PERIOD_US {
        rig.periods_talking(1);
    }
    assert_eq!(rig.faults().len(), 1, "not before a second");
    rig.period();
    let f = rig.faults();
    assert_eq!(f.len(), 2, "repeated at {} µs", rig.t_us - t_first);
    assert_eq!(f[1], f[0], "the same fault");
    rig.periods(1000);
    assert_eq!(rig.faults().len(), 3);
    // Cleared: no more repeats.
    rig.host_sends(Message::ClearFault);
    rig.periods(2000);
    assert_eq!(rig.faults().len(), 3);
}

#[test]
fn timed_launch_fires_at_its_time_and_flags_the_sample() {
    let mut rig = Rig::new();
    rig.arm_and_hold();
    let fire = rig.t_us + 5_000;
    rig.host_sends(Message::Launch(proto::Launch {
        fire_time_us: fire,
        speed_mps: f32::NAN,
    }));
    assert!(matches!(rig.last_message(), Message::Ack(_)));
    rig.periods(4);
    assert_eq!(rig.launches, 0);
    rig.period();
    assert_eq!(rig.launches, 1);
    rig.periods(10);
    let flagged: Vec<u64> = rig
        .batches()
        .iter()
        .flat_map(|b| b.samples().to_vec())
        .filter(|s| s.flags.launched)
        .map(|s| s.time_us)
        .collect();
    assert_eq!(flagged, [fire + PERIOD_US]);
}
