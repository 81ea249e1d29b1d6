//! The host against a fake board (`support::fake_board`): each broken
//! board's case must end the host with a clear error naming what it saw,
//! within 10 s, with the right exit code (1: the run failed; 2: the rig
//! was refused before a run), and never as "the rig refused".

use crate::support::fake_board::{
    at_wrong_baud, fake_board, good_hello_ack, step_against, wire, Fault,
};
use rigproto as proto;
use std::time::Duration;

/// Run a step against a board with `fault` after `after`; assert the exit
/// code and that the output names every one of `words`.
fn expect(ack: proto::HelloAck, fault: Fault, after_s: f64, code: i32, words: &[&str]) -> String {
    let _one = crate::support::wall_clock_lock();
    let logs = tempfile::tempdir().unwrap();
    let board = fake_board(ack, fault, Duration::from_secs_f64(after_s));
    let (got, text, took_s) = step_against(&board, logs.path());
    eprintln!("{fault:?}: exit {got} after {took_s:.2} s: {text}");
    assert_eq!(got, code, "{fault:?}: exit {got}, expected {code}: {text}");
    for w in words {
        assert!(text.contains(w), "{fault:?}: {w:?} not in {text:?}");
    }
    assert!(
        !text.contains("the rig refused"),
        "{fault:?}: a link failure blamed on the rig: {text}"
    );
    assert!(!text.contains("panicked"), "{fault:?}: {text}");
    text
}

#[test]
fn a_healthy_fake_board_runs_the_step() {
    let text = expect(
        good_hello_ack(),
        Fault::None,
        0.0,
        0,
        &["pan step to 0.1000 rad"],
    );
    assert!(text.contains("0 trip(s)"), "{text}");
}

#[test]
fn a_link_closed_during_the_run_fails_it_naming_the_closed_port() {
    expect(
        good_hello_ack(),
        Fault::Close,
        1.0,
        1,
        &["step: failed", "link lost", "the port closed"],
    );
}

#[test]
fn a_batch_whose_count_disagrees_with_its_samples_fails_the_run() {
    expect(
        good_hello_ack(),
        Fault::ShortBatch,
        0.5,
        1,
        &[
            "step: failed",
            "does not believe",
            "sample count has undefined value 255",
            "holds 10 whole samples",
        ],
    );
}

#[test]
fn nan_torques_fail_the_run_naming_the_field() {
    expect(
        good_hello_ack(),
        Fault::NanTorque,
        0.5,
        1,
        &[
            "step: failed",
            "Telemetry pan torque_nm = NaN: not a finite number",
        ],
    );
}

#[test]
fn extreme_encoder_counts_fail_the_run_naming_the_field() {
    expect(
        good_hello_ack(),
        Fault::ExtremeCounts,
        0.5,
        1,
        &["step: failed", "Telemetry pan counts = 2147483647"],
    );
}

#[test]
fn an_endless_half_frame_fails_the_run_as_such() {
    expect(
        good_hello_ack(),
        Fault::HalfFrame,
        0.5,
        1,
        &["step: failed", "link lost", "an endless half frame"],
    );
}

#[test]
fn frames_at_a_wrong_baud_rate_fail_the_run_as_garbage() {
    expect(
        good_hello_ack(),
        Fault::WrongBaud,
        0.5,
        1,
        &["step: failed", "link lost", "garbage", "wrong baud rate"],
    );
}

#[test]
fn frames_with_bad_crcs_fail_the_run_naming_the_crc() {
    expect(
        good_hello_ack(),
        Fault::BadCrc,
        0.5,
        1,
        &["step: failed", "link lost", "bad CRC"],
    );
}

#[test]
fn a_board_at_a_wrong_baud_rate_from_the_start_is_named_as_such() {
    expect(
        good_hello_ack(),
        Fault::WrongBaud,
        0.0,
        2,
        &["no usable answer from a rig", "garbage", "wrong baud rate"],
    );
}

#[test]
fn a_bad_hello_ack_is_refused_naming_the_field() {
    type Edit = fn(&mut proto::HelloAck);
    let cases: [(Edit, &str); 8] = [
        (
            |a| a.axes[0].counts_per_rev = 0,
            "HelloAck pan counts_per_rev = 0",
        ),
        (
            |a| a.axes[1].torque_limit_nm = f32::NAN,
            "HelloAck tilt torque_limit_nm = NaN: not a finite number",
        ),
        (
            |a| a.axes[0].velocity_limit_rad_s = f32::INFINITY,
            "HelloAck pan velocity_limit_rad_s = inf",
        ),
        (|a| a.servo_period_us = 0, "HelloAck servo_period_us = 0"),
        (
            |a| {
                a.axes[0].position_min_rad = 1.0;
                a.axes[0].position_max_rad = -1.0;
            },
            "HelloAck pan position_min_rad = 1: not below the maximum -1",
        ),
        (
            |a| {
                a.version = 7;
                a.device_max_version = 7;
            },
            "HelloAck version = 7: this host speaks versions 1..=1",
        ),
        (
            |a| a.samples_per_batch = 0,
            "HelloAck samples_per_batch = 0",
        ),
        // Sane, but not the profile's rig.
        (
            |a| a.axes[0].counts_per_rev = 2048,
            "HelloAck says pan counts_per_rev = 2048, the profile says 4096",
        ),
    ];
    for (edit, words) in cases {
        let mut ack = good_hello_ack();
        edit(&mut ack);
        let text = expect(ack, Fault::None, 0.0, 2, &[words]);
        assert!(!text.contains("no usable answer"), "{text}");
    }
}

#[test]
fn the_wrong_baud_model_garbles_frames_into_bytes_the_decoder_refuses() {
    let f = wire(&proto::Message::Arm, 1, |_| {}, false);
    let mut buf = [0u8; proto::MAX_ENCODED_LEN];
    let n = proto::encode_frame(&proto::Message::Arm, 1, &mut buf).unwrap();
    assert_eq!(f, &buf[..n], "the fake board's framing is the codec's");
    assert_eq!(
        at_wrong_baud(&f, 1e6, 1e6),
        f,
        "same baud: the bytes as sent"
    );
    let g = at_wrong_baud(&f, 115_200.0, 1_000_000.0);
    assert_ne!(g, f);
    let mut dec = proto::LinkDecoder::new();
    let mut ok = 0;
    dec.feed(&g, |r| ok += usize::from(r.is_ok()));
    assert_eq!(ok, 0, "a garbled frame decoded");
}
