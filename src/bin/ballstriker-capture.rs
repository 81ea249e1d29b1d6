//! `ballstriker-capture`: the capture helper. `ballstriker` starts it to
//! read a video file or a V4L2 webcam through OpenCV's capture module, which
//! only this process links; it writes the frames to its stdout in the
//! stream `ballstriker::vision::capture` documents, and ends when the
//! source does or its reader goes away (a write to a closed pipe).

use ballstriker::vision::camera::fourcc_code;
use ballstriker::vision::camera::{monotonic_now_s, CameraGrant, Readback, V4L2_EXPOSURE_UNIT_S};
use ballstriker::vision::capture::{write_end, write_frame, write_open, HelperRequest, OpenReply};
use opencv::core::Mat;
use opencv::prelude::*;
use opencv::videoio::{self, VideoCapture};
use std::io::Write;
use std::path::Path;
use std::time::Instant;

fn main() {
    // OpenCV's backends print probing warnings to stderr; what went wrong
    // reaches ballstriker through the stream instead.
    let _ = opencv::core::set_log_level(opencv::core::LogLevel::LOG_LEVEL_SILENT);
    let args: Vec<std::ffi::OsString> = std::env::args_os().skip(1).collect();
    let req = match HelperRequest::parse(&args) {
        Ok(r) => r,
        Err(usage) => {
            eprintln!("{usage}");
            std::process::exit(2);
        }
    };
    let stdout = std::io::stdout();
    let mut out = std::io::BufWriter::with_capacity(1 << 20, stdout.lock());
    // A write error is a reader gone: nothing is left to tell.
    let _ = match req {
        HelperRequest::Video { path } => video(&path, &mut out),
        HelperRequest::Camera {
            device,
            index,
            request,
        } => camera(&device, index, &request, &mut out),
    };
    let _ = out.flush();
}

fn video(path: &Path, out: &mut impl Write) -> std::io::Result<()> {
    let name = path.to_string_lossy();
    // FFmpeg when OpenCV has it: the GStreamer backend prints GLib
    // criticals to stderr when it is handed a file it cannot parse.
    let api = match videoio::has_backend(videoio::VideoCaptureAPIs::CAP_FFMPEG) {
        Ok(true) => videoio::CAP_FFMPEG,
        _ => videoio::CAP_ANY,
    };
    let mut cap = match VideoCapture::from_file(&name, api) {
        Ok(c) => c,
        Err(e) => return write_open(out, &OpenReply::Error { message: e.message }),
    };
    if !cap.is_opened().unwrap_or(false) {
        return write_open(out, &OpenReply::NotOpened);
    }
    let prop = |cap: &VideoCapture, p| cap.get(p).unwrap_or(f64::NAN);
    write_open(
        out,
        &OpenReply::Video {
            fps: prop(&cap, videoio::CAP_PROP_FPS),
            width_px: prop(&cap, videoio::CAP_PROP_FRAME_WIDTH),
            height_px: prop(&cap, videoio::CAP_PROP_FRAME_HEIGHT),
        },
    )?;
    loop {
        let mut image = Mat::default();
        match cap.read(&mut image) {
            Ok(true) if !image.empty() => {}
            Ok(_) => return write_end(out, None),
            Err(e) => return write_end(out, Some(&e.message)),
        }
        // The container's time of the frame just read.
        let ms = prop(&cap, videoio::CAP_PROP_POS_MSEC);
        write_frame(out, &image, ms, monotonic_now_s(), 0)?;
    }
}

fn camera(
    device: &str,
    index: i32,
    req: &ballstriker::vision::camera::CameraRequest,
    out: &mut impl Write,
) -> std::io::Result<()> {
    let mut cap = match VideoCapture::new(index, videoio::CAP_V4L2) {
        Ok(c) => c,
        Err(e) => return write_open(out, &OpenReply::Error { message: e.message }),
    };
    if !cap.is_opened().unwrap_or(false) {
        return write_open(out, &OpenReply::NotOpened);
    }
    // The requests; a camera that does not offer one keeps its own, and
    // the readback says what it granted.
    if let Some(code) = req.pixel_format.as_deref().and_then(fourcc_code) {
        let _ = cap.set(videoio::CAP_PROP_FOURCC, f64::from(code));
    }
    let _ = cap.set(videoio::CAP_PROP_FRAME_WIDTH, f64::from(req.width_px));
    let _ = cap.set(videoio::CAP_PROP_FRAME_HEIGHT, f64::from(req.height_px));
    let _ = cap.set(videoio::CAP_PROP_FPS, req.frame_rate_hz);
    if let Some(e) = req.exposure_s {
        // V4L2_EXPOSURE_MANUAL = 1, then the absolute exposure in 100 µs.
        let _ = cap.set(videoio::CAP_PROP_AUTO_EXPOSURE, 1.0);
        let _ = cap.set(videoio::CAP_PROP_EXPOSURE, e / V4L2_EXPOSURE_UNIT_S);
    }
    let buffer_set_ok = cap
        .set(videoio::CAP_PROP_BUFFERSIZE, f64::from(req.buffer_frames))
        .unwrap_or(false);
    let prop = |cap: &VideoCapture, p| cap.get(p).ok();
    let rb = Readback {
        width_px: prop(&cap, videoio::CAP_PROP_FRAME_WIDTH),
        height_px: prop(&cap, videoio::CAP_PROP_FRAME_HEIGHT),
        frame_rate_hz: prop(&cap, videoio::CAP_PROP_FPS),
        fourcc: prop(&cap, videoio::CAP_PROP_FOURCC),
        exposure_raw: prop(&cap, videoio::CAP_PROP_EXPOSURE),
        buffer_frames: prop(&cap, videoio::CAP_PROP_BUFFERSIZE),
        buffer_set_ok,
    };
    write_open(out, &OpenReply::Camera { readback: rb })?;
    let grant = CameraGrant::from_readback(device, req, &rb);
    let (policy, period_s) = (grant.buffer, 1.0 / grant.frame_rate_hz);
    loop {
        let mut drained = 0u32;
        let mut grabbed;
        loop {
            let start = Instant::now();
            grabbed = cap.grab();
            let grab_s = start.elapsed().as_secs_f64();
            if !matches!(grabbed, Ok(true)) || !policy.should_drain(grab_s, period_s, drained) {
                break;
            }
            drained += 1;
        }
        let arrival_monotonic_s = monotonic_now_s();
        let driver_ms = cap.get(videoio::CAP_PROP_POS_MSEC).unwrap_or(f64::NAN);
        let mut image = Mat::default();
        let ok = match grabbed {
            Ok(true) => cap.retrieve(&mut image, 0).unwrap_or(false) && !image.empty(),
            Ok(false) => false,
            Err(e) => return write_end(out, Some(&e.message)),
        };
        if !ok {
            return write_end(out, None);
        }
        write_frame(out, &image, driver_ms, arrival_monotonic_s, drained)?;
    }
}
