//! The protocol's one test binary: round trips of every message, the golden
//! byte vectors printed in docs/protocol.md, the decoder's error handling and
//! resynchronisation, property tests over arbitrary byte streams (the fuzz
//! count is `FUZZ_STREAMS`), the byte budget of docs/protocol.md, and the
//! clock-sync accuracy on synthetic drift and latency.

use proptest::prelude::*;
use rigproto::clock::{wire_time_us, ClockSync};
use rigproto::DefaultClockSync;
use rigproto::*;

// ---------------------------------------------------------------- fixtures

fn sample(i: u32) -> TelemetrySample {
    TelemetrySample {
        time_us: 1_000_000 + u64::from(i) * 1000,
        counts: [1000 + i as i32, -200 - i as i32],
        torque_nm: [0.125 * i as f32, -0.5],
        velocity_est_rad_s: [1.5, -0.25 * i as f32],
        reference_rad: [0.75, -0.125],
        mode: [AxisMode::Track, AxisMode::Hold],
        controller: [ControllerKind::Lqg, ControllerKind::Pid],
        flags: SampleFlags {
            armed: true,
            fault_latched: false,
            torque_clamped: [i.is_multiple_of(2), false],
            launched: i == 3,
            overrun: false,
        },
    }
}

fn batch(n: u32) -> TelemetryBatch {
    let mut b = TelemetryBatch::new(1_000_000 + u64::from(n) * 1000 + 200);
    b.dropped_samples = 2;
    b.rx_errors = 0x0102;
    for i in 0..n {
        b.push(sample(i)).unwrap();
    }
    b
}

fn limits(scale: f32) -> AxisLimits {
    AxisLimits {
        counts_per_rev: 4096,
        torque_limit_nm: 2.0 * scale,
        velocity_limit_rad_s: 30.0,
        position_min_rad: -1.5 * scale,
        position_max_rad: 1.5 * scale,
        torque_per_volt_nm_per_v: 0.25,
        max_voltage_v: 12.0,
    }
}

fn lqg() -> LqgDesign {
    LqgDesign {
        inertia_kg_m2: 0.0123,
        viscous_model_nm_s_per_rad: 0.004,
        friction: Friction {
            coulomb_positive_nm: 0.05,
            viscous_positive_nm_s_per_rad: 0.003,
            coulomb_negative_nm: 0.06,
            viscous_negative_nm_s_per_rad: 0.005,
            stiction_nm: 0.08,
        },
        k: [12.5, 0.75],
        ad: [[1.0, 0.001, 4.0e-5], [0.0, 0.9997, 0.081], [0.0, 0.0, 1.0]],
        bd: [4.0e-5, 0.081, 0.0],
        m: [0.62, 140.0, 3.1],
        half_count_rad: 0.000767,
        reference_rest_rad_s: 1e-4,
        kick_margin: 1.2,
        kick_periods: 2,
    }
}

fn tilt_model() -> TiltModel {
    TiltModel {
        period_s: 0.001,
        inertia_kg_m2: 0.004,
        gravity_sin_nm: 0.25,
        gravity_cos_nm: -0.125,
        friction: Friction {
            coulomb_positive_nm: 0.05,
            viscous_positive_nm_s_per_rad: 0.003,
            coulomb_negative_nm: 0.06,
            viscous_negative_nm_s_per_rad: 0.005,
            stiction_nm: 0.08,
        },
        friction_smoothing_rad_s: 0.02,
        kp_nm_per_rad: 6.5,
        kd_nm_s_per_rad: 0.25,
        ki_nm_per_rad_s: 20.0,
        integral_dead_band_rad: 0.0008,
        integrator_limit_nm: 0.2,
        observer_l_position: 0.375,
        observer_l_velocity_per_s: 64.0,
        torque_budget_fraction: 0.8,
        min_move_s: 0.05,
    }
}

/// One message of every kind, in `MessageKind::ALL` order.
fn every_message() -> Vec<Message> {
    vec![
        Message::Hello(Hello {
            min_version: 1,
            max_version: 1,
            host_max_frame_len: MAX_FRAME_LEN as u16,
        }),
        Message::Arm,
        Message::Disarm,
        Message::EStop,
        Message::ClearFault,
        Message::SetController {
            axis: Axis::Pan,
            kind: ControllerKind::Lqg,
        },
        Message::SetGains {
            axis: Axis::Tilt,
            gains: PidGains {
                kp_nm_per_rad: 8.0,
                ki_nm_per_rad_s: 2.0,
                kd_nm_s_per_rad: 0.25,
                derivative_pole_rad_s: 200.0,
                integrator_limit_nm: 0.5,
            },
        },
        Message::SetLqg(lqg()),
        Message::SetPoint {
            axis: Axis::Tilt,
            position_rad: 0.5,
        },
        Message::TrajectorySegment(TrajectorySegment {
            axis: Axis::Pan,
            replace: true,
            start_time_us: 5_000_000,
            duration_us: 120_000,
            coefficients: [0.1, 0.0, 0.0, 57.87, -723.4, 2411.3],
        }),
        Message::VoltageProgram(VoltageProgram {
            axis: Axis::Pan,
            kick_voltage_v: 6.0,
            kick_duration_us: 2000,
            hold_voltage_v: 1.5,
            start_time_us: 0,
        }),
        Message::Idle { axis: Axis::Tilt },
        Message::Launch(Launch {
            fire_time_us: 7_250_000,
            speed_mps: f32::NAN,
        }),
        Message::Heartbeat(Heartbeat {
            host_time_us: 123_456_789,
            echo: true,
        }),
        Message::SetTiltModel(tilt_model()),
        Message::SetPanModel(TiltModel {
            gravity_sin_nm: 0.0,
            gravity_cos_nm: 0.0,
            inertia_kg_m2: 0.0105,
            ..tilt_model()
        }),
        Message::HelloAck(HelloAck {
            version: 1,
            device_min_version: 1,
            device_max_version: 1,
            capabilities: Capabilities(
                Capabilities::PID
                    | Capabilities::LQG_PAN
                    | Capabilities::TRAJECTORY
                    | Capabilities::VOLTAGE_PROGRAM
                    | Capabilities::LAUNCHER,
            ),
            device_time_us: 42,
            firmware_id: 0xB5_0001,
            servo_period_us: 1000,
            samples_per_batch: 10,
            segment_queue_depth: 8,
            watchdog_timeout_us: 20_000,
            device_max_frame_len: 256,
            axes: [limits(1.0), limits(0.5)],
        }),
        Message::Ack(Ack {
            acked_seq: 0xFFFF,
            acked_type: MessageKind::Arm.code(),
            hold_us: 730,
            device_time_us: 9_000_001,
        }),
        Message::Refusal(Refusal {
            refused_seq: 7,
            refused_type: MessageKind::SetPoint.code(),
            reason: RefusalReason::OutOfRange,
            detail: 2.5,
            device_time_us: 9_000_002,
        }),
        Message::Fault(Fault {
            kind: FaultKind::Watchdog,
            axis: None,
            value: 0.021,
            device_time_us: 9_000_003,
        }),
        Message::Telemetry(batch(10)),
    ]
}

fn encode(msg: &Message, seq: u16) -> Vec<u8> {
    let mut out = [0u8; MAX_ENCODED_LEN];
    let n = encode_frame(msg, seq, &mut out).unwrap();
    out[..n].to_vec()
}

fn raw(msg: &Message, seq: u16) -> Vec<u8> {
    let mut out = [0u8; MAX_FRAME_LEN];
    let n = write_raw_frame(msg, seq, &mut out).unwrap();
    out[..n].to_vec()
}

fn hex(bytes: &[u8]) -> String {
    bytes
        .iter()
        .map(|b| format!("{b:02X}"))
        .collect::<Vec<_>>()
        .join(" ")
}

fn decode_all(dec: &mut LinkDecoder, bytes: &[u8]) -> Vec<Result<Received, LinkError>> {
    let mut out = Vec::new();
    dec.feed(bytes, |r| out.push(r));
    out
}

/// Equality through the bytes: NaN fields (a NaN launch speed) compare equal.
fn same(a: &Message, b: &Message) -> bool {
    raw(a, 0) == raw(b, 0)
}

// ----------------------------------------------------------- round trips

#[test]
fn every_kind_has_a_fixture_and_round_trips() {
    let msgs = every_message();
    let kinds: Vec<MessageKind> = msgs.iter().map(|m| m.kind()).collect();
    assert_eq!(
        kinds,
        MessageKind::ALL.to_vec(),
        "one fixture per kind, in order"
    );
    let mut dec = LinkDecoder::new();
    for (i, m) in msgs.iter().enumerate() {
        let seq = 0xFFF0u16.wrapping_add(i as u16); // crosses the wrap
        let bytes = encode(m, seq);
        assert_eq!(*bytes.last().unwrap(), 0, "ends with the delimiter");
        assert!(!bytes[..bytes.len() - 1].contains(&0), "no zero inside");
        assert!(bytes.len() <= MAX_ENCODED_LEN);
        if let Some(len) = m.kind().fixed_payload_len() {
            assert_eq!(m.payload_len(), len);
        }
        let got = decode_all(&mut dec, &bytes);
        assert_eq!(got.len(), 1, "{:?}", m.kind());
        let r = got[0].as_ref().unwrap();
        assert_eq!(r.header.seq, seq);
        assert_eq!(r.header.version, PROTOCOL_VERSION);
        assert_eq!(r.header.kind(), Some(m.kind()));
        assert!(same(&r.message, m), "{:?} round trip", m.kind());
        if m.kind() != MessageKind::Launch {
            assert_eq!(&r.message, m); // no NaN: exact equality too
        }
    }
    let c = dec.counters();
    assert_eq!(c.frames_ok, MessageKind::ALL.len() as u32);
    assert_eq!(
        (c.crc_errors, c.framing_errors, c.oversize, c.malformed),
        (0, 0, 0, 0)
    );
    // Hello (seq 0xFFF0) starts tracking, then every frame is in order
    // except HelloAck, which resets it again.
    assert_eq!(c.sequence_gaps, 0);
}

#[test]
fn telemetry_batches_of_every_size_round_trip() {
    let mut dec = LinkDecoder::new();
    for n in 0..=MAX_SAMPLES_PER_BATCH as u32 {
        let b = batch(n);
        let m = Message::Telemetry(b);
        assert_eq!(
            m.payload_len(),
            TELEMETRY_HEADER_LEN + n as usize * SAMPLE_LEN
        );
        let got = decode_all(&mut dec, &encode(&m, n as u16));
        let Ok(Received {
            message: Message::Telemetry(back),
            ..
        }) = got[0]
        else {
            panic!("{got:?}")
        };
        assert_eq!(back, b);
        assert_eq!(back.samples().len(), n as usize);
    }
    let mut full = batch(MAX_SAMPLES_PER_BATCH as u32);
    assert_eq!(full.push(sample(0)), Err(BatchFull));
}

#[test]
fn every_controller_kind_round_trips_in_set_controller_and_telemetry() {
    let mut dec = LinkDecoder::new();
    let kinds = [
        ControllerKind::Pid,
        ControllerKind::Lqg,
        ControllerKind::Model,
    ];
    for (k, kind) in kinds.into_iter().enumerate() {
        let m = Message::SetController {
            axis: Axis::Tilt,
            kind,
        };
        let got = decode_all(&mut dec, &encode(&m, k as u16));
        assert!(matches!(&got[0], Ok(r) if same(&r.message, &m)), "{got:?}");
        for pan in kinds {
            let mut b = TelemetryBatch::new(1_000_500);
            let mut smp = sample(0);
            smp.controller = [pan, kind];
            b.push(smp).unwrap();
            let got = decode_all(&mut dec, &encode(&Message::Telemetry(b), 7));
            let Ok(Received {
                message: Message::Telemetry(back),
                ..
            }) = got[0]
            else {
                panic!("{got:?}")
            };
            assert_eq!(back.samples()[0].controller, [pan, kind]);
        }
    }
}

#[test]
fn telemetry_times_outside_the_offset_range_are_refused_on_encode() {
    let mut b = TelemetryBatch::new(2_000_000);
    b.push(sample(0)).unwrap(); // 1 000 000 µs
    let err = encode_frame(&Message::Telemetry(b), 0, &mut [0u8; MAX_ENCODED_LEN]).unwrap_err();
    assert!(matches!(err, EncodeError::TimeOutOfRange { .. }), "{err}");
    let mut b = TelemetryBatch::new(1_000_000);
    b.push(sample(0)).unwrap();
    b.push(sample(100)).unwrap(); // 100 ms later: fits
    b.tx_time_us = 1_000_000 + 70_000; // beyond 65.535 ms
    assert!(encode_frame(&Message::Telemetry(b), 0, &mut [0u8; MAX_ENCODED_LEN]).is_err());
}

#[test]
fn small_output_buffers_are_an_error_not_a_panic() {
    for m in every_message() {
        let need = encode(&m, 1).len();
        for size in [0, 1, need / 2, need - 1] {
            let mut out = vec![0u8; size];
            let err = encode_frame(&m, 1, &mut out).unwrap_err();
            assert!(matches!(err, EncodeError::BufferTooSmall { .. }));
        }
    }
}

// ------------------------------------------------------- golden vectors

/// (name, message, sequence number, the bytes on the wire). These exact
/// strings are printed in docs/protocol.md, section "Golden vectors".
fn golden() -> Vec<(&'static str, Message, u16, &'static str)> {
    vec![
        (
            "Hello (min 1, max 1, host accepts 608-byte frames), seq 0",
            Message::Hello(Hello {
                min_version: 1,
                max_version: 1,
                host_max_frame_len: 608,
            }),
            0,
            "03 01 01 01 02 04 07 01 01 60 02 12 09 00",
        ),
        ("Arm, seq 1", Message::Arm, 1, "04 01 10 01 01 01 03 5E 39 00"),
        (
            "SetPoint tilt 0.5 rad, seq 2",
            Message::SetPoint {
                axis: Axis::Tilt,
                position_rad: 0.5,
            },
            2,
            "04 01 17 02 02 08 02 01 01 01 01 01 01 04 3F 79 C2 00",
        ),
        (
            "Heartbeat host 123456789 µs, echo, seq 0x1234",
            Message::Heartbeat(Heartbeat {
                host_time_us: 123_456_789,
                echo: true,
            }),
            0x1234,
            "06 01 1C 34 12 0C 05 15 CD 5B 07 01 01 01 02 01 01 01 03 4B 9A 00",
        ),
        (
            "SetTiltModel (fixture tilt_model()), seq 3",
            Message::SetTiltModel(tilt_model()),
            3,
            "04 01 1D 03 02 98 11 FC A9 F1 D2 4D 62 50 3F FC A9 F1 D2 4D 62 70 3F 01 01 01 01 01 03 D0 3F 01 01 01 01 01 33 C0 BF 9A 99 99 99 99 99 A9 3F FA 7E 6A BC 74 93 68 3F B8 1E 85 EB 51 B8 AE 3F 7B 14 AE 47 E1 7A 74 3F 7B 14 AE 47 E1 7A B4 3F 7B 14 AE 47 E1 7A 94 3F 01 01 01 01 01 03 1A 40 01 01 01 01 01 03 D0 3F 01 01 01 01 01 13 34 40 2D 43 1C EB E2 36 4A 3F 9A 99 99 99 99 99 C9 3F 01 01 01 01 01 03 D8 3F 01 01 01 01 01 15 50 40 9A 99 99 99 99 99 E9 3F 9A 99 99 99 99 99 A9 3F DD 08 00",
        ),
        (
            "Fault watchdog, no axis, 0.021 s, device 9000003 µs, seq 0xFFFF",
            Message::Fault(Fault {
                kind: FaultKind::Watchdog,
                axis: None,
                value: 0.021,
                device_time_us: 9_000_003,
            }),
            0xFFFF,
            "06 01 84 FF FF 10 03 05 FF 01 08 31 08 AC 3C 43 54 89 01 01 01 01 03 B5 77 00",
        ),
        (
            "Telemetry, 1 sample (fixture sample(0)), tx 1000200 µs, dropped 2, seq 5",
            {
                let mut b = TelemetryBatch::new(1_000_200);
                b.dropped_samples = 2;
                b.push(sample(0)).unwrap();
                Message::Telemetry(b)
            },
            5,
            "04 01 85 05 02 34 04 40 42 0F 01 01 01 01 02 C8 02 01 02 02 01 01 01 01 05 16 05 E8 03 01 05 38 FF FF FF 01 01 01 01 01 01 02 BF 01 03 C0 3F 01 01 02 80 01 03 40 3F 01 01 04 BE C8 83 00",
        ),
    ]
}

#[test]
fn golden_vectors() {
    let mut report = String::new();
    let mut mismatched = 0;
    for (name, msg, seq, expected) in golden() {
        let wire = hex(&encode(&msg, seq));
        report += &format!("{name}\n  raw:  {}\n  wire: {wire}\n", hex(&raw(&msg, seq)));
        if wire != expected {
            mismatched += 1;
        }
        // And they decode back.
        let mut dec = LinkDecoder::new();
        let got = decode_all(&mut dec, &encode(&msg, seq));
        assert!(same(&got[0].as_ref().unwrap().message, &msg));
    }
    println!("{report}");
    assert_eq!(mismatched, 0, "golden vectors changed:\n{report}");
}

#[test]
fn crc_is_crc16_ibm_3740() {
    assert_eq!(crc16(b"123456789"), 0x29B1);
    assert_eq!(crc16(b""), 0xFFFF);
}

// ------------------------------------------------- decoder error handling

#[test]
fn every_single_bit_error_is_detected() {
    for m in every_message() {
        let r = raw(&m, 9);
        for byte in 0..r.len() {
            for bit in 0..8 {
                let mut bad = r.clone();
                bad[byte] ^= 1 << bit;
                assert!(
                    parse_raw_frame(&bad).is_err(),
                    "{:?} byte {byte} bit {bit}",
                    m.kind()
                );
            }
        }
    }
}

#[test]
fn crc_errors_are_counted_and_the_next_frame_decodes() {
    let good = encode(&Message::Arm, 1);
    let mut raw_bad = raw(&Message::Disarm, 2);
    let last = raw_bad.len() - 1;
    raw_bad[last] ^= 0x40; // corrupt the CRC
    let mut stuffed = vec![0u8; MAX_ENCODED_LEN];
    let n = cobs::try_encode(&raw_bad, &mut stuffed).unwrap();
    stuffed.truncate(n);
    stuffed.push(0);
    let mut dec = LinkDecoder::new();
    let got = decode_all(&mut dec, &[stuffed, good].concat());
    assert!(matches!(
        got[0],
        Err(LinkError::Frame(FrameError::Crc { .. }))
    ));
    assert!(matches!(
        got[1],
        Ok(Received {
            message: Message::Arm,
            ..
        })
    ));
    assert_eq!(dec.counters().crc_errors, 1);
    assert_eq!(dec.counters().frames_ok, 1);
}

/// Stuff an arbitrary unstuffed frame body, with a correct CRC appended.
fn stuffed_with_crc(body: &[u8]) -> Vec<u8> {
    let mut frame = body.to_vec();
    frame.extend_from_slice(&crc16(body).to_le_bytes());
    let mut out = vec![0u8; frame.len() + frame.len() / 254 + 2];
    let n = cobs::try_encode(&frame, &mut out).unwrap();
    out.truncate(n);
    out.push(0);
    out
}

#[test]
fn malformed_payloads_are_typed_errors() {
    let mut dec = LinkDecoder::new();
    type Check = fn(&LinkError) -> bool;
    let cases: Vec<(Vec<u8>, Check)> = vec![
        // Unknown type 0x7F.
        (vec![1, 0x7F, 0, 0, 0, 0], |e| {
            matches!(
                e,
                LinkError::Message {
                    error: MessageError::UnknownType(0x7F),
                    ..
                }
            )
        }),
        // SetPoint with a 3-byte payload.
        (vec![1, 0x17, 1, 0, 3, 0, 1, 0, 0], |e| {
            matches!(
                e,
                LinkError::Message {
                    error: MessageError::BadLength {
                        expected: 8,
                        actual: 3,
                        ..
                    },
                    ..
                }
            )
        }),
        // Idle on axis 2.
        (vec![1, 0x1A, 2, 0, 1, 0, 2], |e| {
            matches!(
                e,
                LinkError::Message {
                    error: MessageError::BadField { field: "axis", .. },
                    ..
                }
            )
        }),
        // Arm from protocol version 2.
        (vec![2, 0x10, 3, 0, 0, 0], |e| {
            matches!(
                e,
                LinkError::Message {
                    error: MessageError::UnsupportedVersion(2),
                    ..
                }
            )
        }),
        // Header says 4 payload bytes, frame has 0.
        (vec![1, 0x10, 4, 0, 4, 0], |e| {
            matches!(
                e,
                LinkError::Frame(FrameError::LengthMismatch {
                    header_len: 4,
                    actual: 0
                })
            )
        }),
        // Telemetry claiming 17 samples.
        (
            {
                let mut v = vec![1, 0x85, 5, 0, 16, 0];
                v.extend_from_slice(&[0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 17, 0, 0, 0, 0, 0]);
                v
            },
            |e| {
                matches!(
                    e,
                    LinkError::Message {
                        error: MessageError::BadField {
                            field: "sample count",
                            ..
                        },
                        ..
                    }
                )
            },
        ),
    ];
    for (body, check) in &cases {
        let got = decode_all(&mut dec, &stuffed_with_crc(body));
        assert_eq!(got.len(), 1);
        let e = got[0].as_ref().unwrap_err();
        assert!(check(e), "{body:?}: {e}");
        // Display works without std.
        assert!(!format!("{e}").is_empty());
    }
    let c = dec.counters();
    assert_eq!(c.malformed, 5);
    assert_eq!(c.framing_errors, 1);
    // A Hello from a newer version still decodes (negotiation must work).
    let got = decode_all(
        &mut dec,
        &stuffed_with_crc(&[9, 0x01, 0, 0, 4, 0, 1, 9, 0, 2]),
    );
    assert!(matches!(
        got[0],
        Ok(Received {
            message: Message::Hello(Hello { max_version: 9, .. }),
            ..
        })
    ));
}

#[test]
fn short_and_badly_stuffed_frames_are_framing_errors() {
    let mut dec = LinkDecoder::new();
    // A lone code byte, a code pointing past the end, a 5-byte frame.
    let got = decode_all(
        &mut dec,
        &[
            0x05, 0x01, 0x00, 0x02, 0x07, 0x00, 0x06, 1, 2, 3, 4, 5, 0x00,
        ],
    );
    assert_eq!(got.len(), 3);
    assert!(
        got.iter().all(|g| matches!(g, Err(LinkError::Frame(_)))),
        "{got:?}"
    );
    assert_eq!(dec.counters().framing_errors, 3);
    assert_eq!(dec.counters().frames_ok, 0);
}

#[test]
fn oversize_frames_are_dropped_counted_and_followed() {
    let mut dec: FrameDecoder<64> = FrameDecoder::new();
    let big = encode(&Message::Telemetry(batch(10)), 1);
    let small = encode(&Message::Arm, 2);
    let mut got = Vec::new();
    dec.feed(&[big.clone(), small.clone(), big, small].concat(), |r| {
        got.push(r)
    });
    assert_eq!(got.len(), 4);
    assert!(matches!(got[0], Err(LinkError::Oversize { len }) if len > 64));
    assert!(matches!(
        got[1],
        Ok(Received {
            message: Message::Arm,
            ..
        })
    ));
    assert_eq!(dec.counters().oversize, 2);
    assert_eq!(dec.counters().frames_ok, 2);
    assert!(dec.buffered() <= dec.capacity());
}

#[test]
fn garbage_then_delimiter_resynchronises() {
    let mut dec = LinkDecoder::new();
    let garbage: Vec<u8> = (1..=200u8).collect();
    let stream = [garbage, vec![0], encode(&Message::EStop, 3)].concat();
    let got = decode_all(&mut dec, &stream);
    assert_eq!(got.len(), 2, "one garbage frame, then the e-stop");
    assert!(got[0].is_err());
    assert!(matches!(
        got[1],
        Ok(Received {
            message: Message::EStop,
            ..
        })
    ));
}

#[test]
fn byte_at_a_time_equals_all_at_once() {
    let stream: Vec<u8> = every_message()
        .iter()
        .enumerate()
        .flat_map(|(i, m)| encode(m, i as u16))
        .collect();
    let mut a = LinkDecoder::new();
    let whole = decode_all(&mut a, &stream);
    let mut b = LinkDecoder::new();
    let mut single = Vec::new();
    for byte in &stream {
        b.feed(core::slice::from_ref(byte), |r| single.push(r));
    }
    assert_eq!(whole.len(), single.len());
    assert_eq!(a.counters(), b.counters());
    for (x, y) in whole.iter().zip(&single) {
        assert!(same(
            &x.as_ref().unwrap().message,
            &y.as_ref().unwrap().message
        ));
    }
}

#[test]
fn sequence_gaps_and_rewinds_are_counted() {
    let mut dec = LinkDecoder::new();
    let mut events = Vec::new();
    for seq in [10u16, 11, 14, 15, 15, 3, 4, 0xFFFF, 0, 2] {
        dec.feed(
            &encode(&Message::Heartbeat(Heartbeat::default()), seq),
            |r| events.push(r.unwrap().seq),
        );
    }
    assert_eq!(
        events,
        vec![
            SeqEvent::First,
            SeqEvent::InOrder,
            SeqEvent::Gap { missed: 2 },
            SeqEvent::InOrder,
            SeqEvent::Rewind,
            SeqEvent::Rewind,
            SeqEvent::InOrder,
            SeqEvent::Rewind, // 0xFFFF is 6 behind 5, not 65530 ahead
            SeqEvent::InOrder,
            SeqEvent::Gap { missed: 1 },
        ]
    );
    let c = dec.counters();
    assert_eq!(
        (c.sequence_gaps, c.frames_lost, c.sequence_rewinds),
        (2, 3, 3)
    );
    // Hello starts a new session: no rewind counted.
    dec.feed(&encode(&every_message()[0], 0), |r| {
        assert_eq!(r.unwrap().seq, SeqEvent::First)
    });
    let mut t = SequenceTracker::new();
    assert_eq!(t.observe(0xFFFF), SeqEvent::First);
    assert_eq!(t.observe(0), SeqEvent::InOrder);
}

#[test]
fn frame_encoder_numbers_frames_and_wraps() {
    let mut enc = FrameEncoder::new();
    let mut out = [0u8; MAX_ENCODED_LEN];
    for expected in 0..3u16 {
        assert_eq!(enc.encode(&Message::Arm, &mut out).unwrap().0, expected);
    }
    // A failed encode does not use up a number.
    assert!(enc.encode(&Message::Arm, &mut [0u8; 2]).is_err());
    assert_eq!(enc.next_seq(), 3);
}

// ------------------------------------------------------ property tests

/// Arbitrary byte streams fed to the decoder (the "fuzz count").
const FUZZ_STREAMS: u32 = 100_000;

/// The decoder's size does not depend on what it is fed: it is the buffer
/// plus a few words, fixed at compile time.
#[test]
fn decoder_memory_is_fixed() {
    let size = core::mem::size_of::<LinkDecoder>();
    assert!(size <= MAX_ENCODED_LEN + 128, "{size}");
    let small = core::mem::size_of::<FrameDecoder<64>>();
    assert!(small <= 64 + 128, "{small}");
    // Only the buffer differs (up to alignment padding).
    assert!((size - small).abs_diff(MAX_ENCODED_LEN - 64) < 8);
}

fn arb_message() -> impl Strategy<Value = Message> {
    let f = any::<f32>();
    prop_oneof![
        (0u8..2, any::<f32>()).prop_map(|(a, p)| Message::SetPoint {
            axis: Axis::from_code(a).unwrap(),
            position_rad: p
        }),
        (
            0u8..2,
            any::<bool>(),
            any::<u64>(),
            any::<u32>(),
            prop::array::uniform6(f)
        )
            .prop_map(|(a, replace, start_time_us, duration_us, coefficients)| {
                Message::TrajectorySegment(TrajectorySegment {
                    axis: Axis::from_code(a).unwrap(),
                    replace,
                    start_time_us,
                    duration_us,
                    coefficients,
                })
            }),
        (any::<u64>(), any::<bool>())
            .prop_map(|(host_time_us, echo)| Message::Heartbeat(Heartbeat { host_time_us, echo })),
        (
            any::<u64>(),
            any::<u16>(),
            prop::collection::vec(
                (
                    any::<u16>(),
                    any::<[i32; 2]>(),
                    any::<[f32; 6]>(),
                    any::<u8>()
                ),
                0..=MAX_SAMPLES_PER_BATCH
            )
        )
            .prop_map(|(base, tx, samples)| {
                let base = base / 2;
                let mut b = TelemetryBatch::new(base + u64::from(tx));
                for (k, (dt, counts, f, bits)) in samples.iter().enumerate() {
                    // First sample at the base so every offset fits.
                    let time_us = if k == 0 { base } else { base + u64::from(*dt) };
                    b.push(TelemetrySample {
                        time_us,
                        counts: *counts,
                        torque_nm: [f[0], f[1]],
                        velocity_est_rad_s: [f[2], f[3]],
                        reference_rad: [f[4], f[5]],
                        mode: [AxisMode::from_code(*bits), AxisMode::from_code(bits >> 2)],
                        controller: [ControllerKind::Pid, ControllerKind::Lqg],
                        flags: SampleFlags {
                            armed: bits & 1 != 0,
                            ..Default::default()
                        },
                    })
                    .unwrap();
                }
                Message::Telemetry(b)
            }),
        (any::<u8>(), any::<u8>(), any::<f32>(), any::<u64>()).prop_map(|(k, a, value, t)| {
            Message::Fault(Fault {
                kind: FaultKind::from_code(1 + k % 8).unwrap(),
                axis: Axis::from_code(a % 3),
                value,
                device_time_us: t,
            })
        }),
        Just(Message::Arm),
        Just(Message::EStop),
    ]
}

/// A piece of a hostile stream: noise, zeros, valid frames, and valid
/// frames corrupted or cut short, so every decoder path is reached.
fn arb_piece() -> impl Strategy<Value = Vec<u8>> {
    prop_oneof![
        3 => prop::collection::vec(any::<u8>(), 0..300),
        1 => prop::collection::vec(Just(0u8), 1..4),
        2 => (arb_message(), any::<u16>()).prop_map(|(m, seq)| encode(&m, seq)),
        2 => (arb_message(), any::<u16>(), any::<prop::sample::Index>(), 1u8..=255)
            .prop_map(|(m, seq, at, x)| {
                let mut f = encode(&m, seq);
                let i = at.index(f.len());
                f[i] ^= x;
                f
            }),
        1 => (arb_message(), any::<prop::sample::Index>()).prop_map(|(m, at)| {
            let mut f = encode(&m, 0);
            f.truncate(at.index(f.len()));
            f
        }),
    ]
}

/// Any stream at all: no panic, the buffer never holds more than its
/// capacity, every delimiter that ends a non-empty frame yields exactly one
/// outcome, and each outcome is counted once. Runs `FUZZ_STREAMS` streams.
#[test]
fn any_byte_stream_is_survived() {
    use proptest::test_runner::{Config, TestRunner};
    let mut runner = TestRunner::new(Config {
        cases: FUZZ_STREAMS,
        failure_persistence: None,
        ..Config::default()
    });
    let streams = core::cell::Cell::new(0u32);
    let bytes = core::cell::Cell::new(0usize);
    let strategy = (
        prop::collection::vec(arb_piece(), 0..8).prop_map(|p| p.concat()),
        1usize..64,
    );
    runner
        .run(&strategy, |(stream, chunk)| {
            streams.set(streams.get() + 1);
            bytes.set(bytes.get() + stream.len());
            // Smaller than a full telemetry frame, so oversize happens too.
            let mut dec: FrameDecoder<300> = FrameDecoder::new();
            let mut outcomes = 0u32;
            for piece in stream.chunks(chunk) {
                dec.feed(piece, |_| outcomes += 1);
                prop_assert!(dec.buffered() <= dec.capacity());
            }
            let c = *dec.counters();
            prop_assert_eq!(
                outcomes,
                c.frames_ok + c.crc_errors + c.framing_errors + c.oversize + c.malformed
            );
            let mut ends = 0u32;
            let mut run = 0usize;
            for &b in &stream {
                if b == 0 {
                    ends += u32::from(run > 0);
                    run = 0;
                } else {
                    run += 1;
                }
            }
            prop_assert_eq!(outcomes, ends);
            Ok(())
        })
        .unwrap();
    assert_eq!(streams.get(), FUZZ_STREAMS);
    println!("fuzz: {} streams, {} bytes fed", streams.get(), bytes.get());
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 4_000, failure_persistence: None, ..ProptestConfig::default() })]

    /// Valid frames after random garbage and one delimiter all come out, in
    /// order and intact, however the bytes are split into reads.
    #[test]
    fn frames_after_garbage_are_recovered(
        garbage in prop::collection::vec(any::<u8>(), 0..700),
        msgs in prop::collection::vec(arb_message(), 1..6),
        chunk in 1usize..200,
    ) {
        let mut stream = garbage;
        stream.push(0);
        for (i, m) in msgs.iter().enumerate() {
            stream.extend(encode(m, i as u16));
        }
        let mut dec = LinkDecoder::new();
        let mut got = Vec::new();
        for piece in stream.chunks(chunk) {
            dec.feed(piece, |r| if let Ok(r) = r { got.push(r) });
        }
        // Garbage can itself contain a valid frame only with a 1-in-65536
        // CRC coincidence; take the last ones.
        prop_assert!(got.len() >= msgs.len());
        let tail = &got[got.len() - msgs.len()..];
        for (r, m) in tail.iter().zip(&msgs) {
            prop_assert!(same(&r.message, m));
        }
    }

    /// Encoding then decoding arbitrary field values gives the same bytes back.
    #[test]
    fn arbitrary_messages_round_trip(m in arb_message(), seq in any::<u16>()) {
        let mut dec = LinkDecoder::new();
        let got = decode_all(&mut dec, &encode(&m, seq));
        prop_assert_eq!(got.len(), 1);
        let r = got[0].as_ref().unwrap();
        prop_assert_eq!(r.header.seq, seq);
        prop_assert!(same(&r.message, &m));
    }
}

// ----------------------------------------------------------- byte budget

/// The figures of docs/protocol.md, "Byte budget".
#[test]
fn byte_budget_at_1_mbaud() {
    const BAUD: u32 = 1_000_000;
    let bytes_per_s = f64::from(BAUD) / 10.0; // 8N1
    assert_eq!(SAMPLE_LEN, 36);
    assert_eq!(HEADER_LEN + CRC_LEN, 8);
    let tele = Message::Telemetry(batch(10));
    assert_eq!(tele.payload_len(), 16 + 360);
    let raw_len = raw(&tele, 0).len();
    assert_eq!(raw_len, 384);
    // Worst-case COBS overhead (the crate's bound) plus the delimiter.
    let worst = cobs::max_encoding_length(raw_len) + 1;
    assert_eq!(worst, 387);
    assert!(encode(&tele, 0).len() <= worst);
    let tele_bps = worst as f64 * 100.0; // 10 samples/frame, 1 kHz
    assert_eq!(tele_bps, 38_700.0);
    let device_load = tele_bps / bytes_per_s;
    // Host → device: 200 Hz heartbeats, 12-byte payload.
    let hb = cobs::max_encoding_length(raw(&Message::Heartbeat(Heartbeat::default()), 0).len()) + 1;
    assert_eq!(hb, 22);
    println!(
        "device→host telemetry {tele_bps} B/s of {bytes_per_s} B/s = {:.1} %; host→device heartbeats {} B/s",
        device_load * 100.0,
        hb * 200
    );
    assert!(device_load < 0.40);
    assert_eq!(MAX_FRAME_LEN, 600);
    assert_eq!(MAX_ENCODED_LEN, 600 + 3 + 1);
    // The frame's own wire time, for clock sync.
    assert!((wire_time_us(worst, BAUD) - 3870.0).abs() < 1e-9);
}

// ------------------------------------------------------------ clock sync

/// xorshift64*: a deterministic generator for the synthetic link.
struct Rng(u64);
impl Rng {
    fn next_u64(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    fn exponential(&mut self, mean: f64) -> f64 {
        -mean * (1.0 - self.uniform()).ln()
    }
}

/// A device clock `drift_ppm` off the host's feeding 100 telemetry frames
/// per second over a link with a 150 µs floor, USB 1 ms polling (uniform
/// 0–1000 µs), an exponential 200 µs tail and, on 3 % of frames, a 1–30 ms
/// host stall, into the default estimator (128 bins of 250 ms). From 33 s on
/// (a full window), once a second, the host-to-device conversion of "now"
/// and of 0.5 s ahead is checked against the truth. Returns the |errors|, µs,
/// the estimated 1σ at each check, and the last fitted drift, ppm.
fn run_sync(drift_ppm: f64, seed: u64, seconds: u64) -> (Vec<f64>, Vec<f64>, f64) {
    const FLOOR_US: f64 = 150.0;
    let mut rng = Rng(seed);
    let rate = 1.0 + drift_ppm * 1e-6; // host µs per device µs
    let host_origin = 7_000_000_000.0f64; // the host booted long before
    let device_origin = 3_000_000u64;
    let true_host = |device_us: u64| host_origin + (device_us - device_origin) as f64 * rate;
    let mut sync = DefaultClockSync::new(250_000);
    sync.set_latency_floor_us(FLOOR_US);
    let frame_wire_us = wire_time_us(387, 1_000_000);
    let mut errors = Vec::new();
    let mut sigmas = Vec::new();
    let mut last_drift = 0.0;
    for k in 0..seconds * 100 {
        let device_tx = device_origin + k * 10_000 + (rng.uniform() * 50.0) as u64;
        let mut delay = FLOOR_US + rng.uniform() * 1000.0 + rng.exponential(200.0);
        if rng.uniform() < 0.03 {
            delay += 1000.0 + rng.uniform() * 29_000.0;
        }
        let host_rx = true_host(device_tx) + frame_wire_us + delay;
        // The host subtracts the frame's own wire time.
        sync.add(device_tx, (host_rx - frame_wire_us).round() as u64);
        if k >= 3300 && k % 100 == 0 {
            let est = sync.estimate().expect("estimate");
            last_drift = est.drift_ppm();
            for ahead_us in [0u64, 500_000] {
                let d = device_tx + ahead_us;
                let h = true_host(d).round() as u64;
                let err = est.host_to_device_us(h) as f64 - d as f64;
                errors.push(err.abs());
                let back = est.device_to_host_us(d) as f64 - true_host(d);
                assert!((back + err).abs() < 2.0, "the two conversions agree");
                sigmas.push(est.error_us(h));
            }
        }
    }
    (errors, sigmas, last_drift)
}

fn quantile(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * q).round() as usize]
}

/// Measured with `cargo test -p rigproto -- --nocapture clock_sync` (3 seeds
/// × drift +100, −100 and 0 ppm, 120 s each, 1566 checks): |error| median
/// 14 µs, 95th percentile 40 µs, worst 55 µs; fitted drift within 1.6 ppm;
/// the estimator's own 1σ figure has a median of 11.5 µs.
/// These figures are quoted in docs/protocol.md.
#[test]
fn clock_sync_tracks_drift_under_random_latency() {
    let mut all = Vec::new();
    let mut all_sigma = Vec::new();
    for drift in [100.0, -100.0, 0.0] {
        for seed in 1..=3u64 {
            let (mut errors, mut sigmas, fitted) =
                run_sync(drift, seed * 7919 + (drift as i64 + 1000) as u64, 120);
            println!(
                "clock sync drift {drift:+} ppm seed {seed}: |error| median {:.1} µs, worst {:.1} µs, \
                 median 1σ estimate {:.1} µs, fitted drift {fitted:+.2} ppm",
                quantile(&mut errors, 0.5),
                quantile(&mut errors, 1.0),
                quantile(&mut sigmas, 0.5),
            );
            assert!((fitted - drift).abs() < 3.0, "drift {fitted} vs {drift}");
            all.extend(errors);
            all_sigma.extend(sigmas);
        }
    }
    let (n, median, p95, worst) = (
        all.len(),
        quantile(&mut all, 0.5),
        quantile(&mut all, 0.95),
        quantile(&mut all, 1.0),
    );
    println!(
        "clock sync over {n} checks: |error| median {median:.1} µs, p95 {p95:.1} µs, worst {worst:.1} µs; \
         median 1σ estimate {:.1} µs",
        quantile(&mut all_sigma, 0.5)
    );
    assert!(median < 20.0 && p95 < 60.0 && worst < 100.0);
}

#[test]
fn clock_sync_needs_three_bins_and_restarts_with_the_device() {
    let mut s: ClockSync<8> = ClockSync::new(1000);
    assert!(s.estimate().is_none());
    for k in 0..4u64 {
        s.add(k * 1000, 50_000 + k * 1000);
    }
    assert_eq!(s.bins(), 3);
    let e = s.estimate().unwrap();
    assert_eq!(e.host_to_device_us(52_000), 2000);
    assert!(e.drift_ppm().abs() < 1e-9);
    // The device rebooted: its clock went backwards.
    s.add(10, 99_000);
    assert_eq!(s.bins(), 0);
    assert!(s.estimate().is_none());
    // The ring keeps only the last N bins.
    for k in 0..100u64 {
        s.add(k * 1000, 7 + k * 1000);
    }
    assert_eq!(s.bins(), 8);
}

// ------------------------------------------- what a host believes (check)

fn sane_ack() -> HelloAck {
    let Some(Message::HelloAck(a)) = every_message()
        .into_iter()
        .find(|m| matches!(m, Message::HelloAck(_)))
    else {
        panic!("no HelloAck fixture");
    };
    a
}

#[test]
fn a_sane_hello_ack_is_believed_and_each_insane_field_is_named() {
    assert_eq!(check_hello_ack(&sane_ack(), 1, 1), Ok(()));
    type Edit = fn(&mut HelloAck);
    let cases: [(Edit, Option<Axis>, &str); 12] = [
        (|a| a.version = 7, None, "version"),
        (|a| a.device_min_version = 2, None, "device_min_version"),
        (|a| a.servo_period_us = 0, None, "servo_period_us"),
        (|a| a.samples_per_batch = 17, None, "samples_per_batch"),
        (|a| a.watchdog_timeout_us = 0, None, "watchdog_timeout_us"),
        (
            |a| a.device_max_frame_len = 100,
            None,
            "device_max_frame_len",
        ),
        (
            |a| a.axes[0].counts_per_rev = 0,
            Some(Axis::Pan),
            "counts_per_rev",
        ),
        (
            |a| a.axes[1].torque_limit_nm = f32::NAN,
            Some(Axis::Tilt),
            "torque_limit_nm",
        ),
        (
            |a| a.axes[0].velocity_limit_rad_s = -1.0,
            Some(Axis::Pan),
            "velocity_limit_rad_s",
        ),
        (
            |a| a.axes[1].position_min_rad = 5.0,
            Some(Axis::Tilt),
            "position_min_rad",
        ),
        (
            |a| a.axes[0].torque_per_volt_nm_per_v = 0.0,
            Some(Axis::Pan),
            "torque_per_volt_nm_per_v",
        ),
        (
            |a| a.axes[1].max_voltage_v = f32::INFINITY,
            Some(Axis::Tilt),
            "max_voltage_v",
        ),
    ];
    for (edit, axis, field) in cases {
        let mut a = sane_ack();
        edit(&mut a);
        let e = check_hello_ack(&a, 1, 1).expect_err(field);
        assert_eq!(
            (e.kind, e.axis, e.field),
            (MessageKind::HelloAck, axis, field),
            "{e}"
        );
    }
}

#[test]
fn telemetry_is_believed_only_when_finite_in_range_and_continuous() {
    let ack = sane_ack();
    let mut c = TelemetryChecker::new(&ack);
    assert_eq!(c.check_batch(&batch(10)), Ok(()));
    // The next batch carries on from the first.
    let next = |edit: fn(&mut TelemetrySample)| {
        let mut b = TelemetryBatch::new(1_020_200);
        for i in 10..20 {
            let mut s = sample(i);
            s.torque_nm[0] = 0.125;
            if i == 15 {
                edit(&mut s);
            }
            b.push(s).unwrap();
        }
        b
    };
    assert_eq!(c.clone().check_batch(&next(|_| {})), Ok(()));
    type Edit = fn(&mut TelemetrySample);
    let cases: [(Edit, Option<Axis>, &str); 7] = [
        (|s| s.torque_nm[0] = f32::NAN, Some(Axis::Pan), "torque_nm"),
        (|s| s.torque_nm[1] = 2.5, Some(Axis::Tilt), "torque_nm"),
        (
            |s| s.velocity_est_rad_s[1] = f32::INFINITY,
            Some(Axis::Tilt),
            "velocity_est_rad_s",
        ),
        (
            |s| s.velocity_est_rad_s[0] = 301.0,
            Some(Axis::Pan),
            "velocity_est_rad_s",
        ),
        (
            |s| s.reference_rad[0] = f32::NAN,
            Some(Axis::Pan),
            "reference_rad",
        ),
        (|s| s.counts[0] = i32::MAX, Some(Axis::Pan), "counts"),
        (|s| s.counts[1] += 2000, Some(Axis::Tilt), "counts"),
    ];
    for (edit, axis, field) in cases {
        let e = c.clone().check_batch(&next(edit)).expect_err(field);
        assert_eq!(
            (e.kind, e.axis, e.field),
            (MessageKind::Telemetry, axis, field),
            "{e}"
        );
    }
    // A sample no later than the one before it.
    let e = c.clone().check_batch(&batch(10)).expect_err("time");
    assert_eq!(e.field, "time_us", "{e}");
    assert!(matches!(e.rule, Rule::TimeBackwards { .. }), "{e}");
    // More samples than the HelloAck's batch size.
    let mut small = ack;
    small.samples_per_batch = 4;
    let e = TelemetryChecker::new(&small)
        .check_batch(&batch(5))
        .expect_err("n");
    assert_eq!(e.field, "n", "{e}");
    // A refused batch leaves the reference where it was.
    let mut c2 = c;
    assert!(c2
        .check_batch(&next(|s| s.torque_nm[0] = f32::NAN))
        .is_err());
    assert_eq!(c2.check_batch(&next(|_| {})), Ok(()));
}
