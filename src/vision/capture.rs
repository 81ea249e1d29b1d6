//! Video files and webcams read in their own process, `ballstriker-capture`.
//!
//! OpenCV's capture module links over two hundred libraries (FFmpeg,
//! GStreamer and what they pull in): a tenth of a second for every process
//! that links it to start, and a decoder's crash or stray output taken
//! inside the console. So the capture runs in a helper process built beside
//! `ballstriker`, which this side starts and reads frames from over a pipe.
//! The helper's side (the capture loop, with its grab-drain policy and each
//! frame's arrival stamp taken on CLOCK_MONOTONIC as it is grabbed) is
//! `src/bin/ballstriker-capture.rs`; this module holds the wire format
//! both sides share and the sources that read it.
//!
//! The stream, on the helper's stdout, is records, each a tag byte then:
//! - `O`: a little-endian u32 length and that much JSON, [`OpenReply`]: what
//!   opened (a video's rate and size, a camera's readback) or why not. Always
//!   first.
//! - `F`: a frame: rows, cols (u32), OpenCV type (i32), the backend's stamp
//!   in ms (f64, `CAP_PROP_POS_MSEC`; NaN when it gives none), the arrival on
//!   CLOCK_MONOTONIC in s (f64), frames grab-drain skipped before it (u32),
//!   the pixel bytes' length (u64), then the pixels, row by row.
//! - `E`: the end: a u32 length and that much UTF-8, empty at a clean end
//!   (the video's last frame, the camera's last delivery), else why.
//!
//! A stream that ends without `E` is a helper that died; its exit status is
//! given in the error.

use super::camera::{CameraRequest, Readback};
use super::frame_file::MAX_FRAME_PIXELS;
use opencv::core::Mat;
use opencv::prelude::*;
use serde::{Deserialize, Serialize};
use std::io::{self, Read, Write};
use std::path::PathBuf;
use std::process::{Child, ChildStdout, Command, Stdio};

/// The helper's file name, beside the `ballstriker` binary.
pub const HELPER_NAME: &str = "ballstriker-capture";
/// An environment variable naming the helper's path, over the one beside
/// the binary.
pub const HELPER_ENV: &str = "BALLSTRIKER_CAPTURE";

/// What the helper says once it has tried to open its source.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OpenReply {
    /// A video file: its container's rate and size as OpenCV reads them
    /// (0 or negative when it does not say).
    Video {
        fps: f64,
        width_px: f64,
        height_px: f64,
    },
    /// A webcam: what it read back after the requests were set.
    Camera { readback: Readback },
    /// OpenCV raised an error opening it.
    Error { message: String },
    /// OpenCV opened nothing and said nothing.
    NotOpened,
}

/// How the helper is asked to open its source (its command line).
#[derive(Debug, Clone, PartialEq)]
pub enum HelperRequest {
    Video {
        path: PathBuf,
    },
    Camera {
        device: String,
        index: i32,
        request: CameraRequest,
    },
}

impl HelperRequest {
    /// The helper's arguments for this request.
    pub fn args(&self) -> Vec<std::ffi::OsString> {
        match self {
            HelperRequest::Video { path } => vec!["video".into(), path.clone().into_os_string()],
            HelperRequest::Camera {
                device,
                index,
                request,
            } => vec![
                "camera".into(),
                device.into(),
                index.to_string().into(),
                serde_json::to_string(request).unwrap_or_default().into(),
            ],
        }
    }

    /// Parse the helper's arguments (after its name).
    pub fn parse(args: &[std::ffi::OsString]) -> Result<Self, String> {
        let usage = format!(
            "usage: {HELPER_NAME} video PATH | {HELPER_NAME} camera DEVICE INDEX REQUEST_JSON (started by ballstriker, not by hand)"
        );
        let s = |a: &std::ffi::OsString| a.to_str().map(str::to_owned).ok_or_else(|| usage.clone());
        match args.first().and_then(|a| a.to_str()) {
            Some("video") if args.len() == 2 => Ok(HelperRequest::Video {
                path: PathBuf::from(&args[1]),
            }),
            Some("camera") if args.len() == 4 => Ok(HelperRequest::Camera {
                device: s(&args[1])?,
                index: s(&args[2])?
                    .parse()
                    .map_err(|e| format!("INDEX: {e}; {usage}"))?,
                request: serde_json::from_str(&s(&args[3])?)
                    .map_err(|e| format!("REQUEST_JSON: {e}; {usage}"))?,
            }),
            _ => Err(usage),
        }
    }
}

/// One frame as the helper sends it.
#[derive(Debug)]
pub struct FrameRecord {
    pub image: Mat,
    /// The backend's stamp, ms (`CAP_PROP_POS_MSEC`), NaN when none.
    pub stamp_ms: f64,
    /// When the helper had it, CLOCK_MONOTONIC s.
    pub arrival_monotonic_s: f64,
    /// Stale frames grab-drain skipped before this one.
    pub drained: u32,
}

/// A record of the stream.
#[derive(Debug)]
pub enum Record {
    Open(OpenReply),
    Frame(FrameRecord),
    /// The end: `None` a clean one, else why.
    End(Option<String>),
}

fn write_text(w: &mut impl Write, tag: u8, text: &str) -> io::Result<()> {
    let len = u32::try_from(text.len()).unwrap_or(u32::MAX);
    w.write_all(&[tag])?;
    w.write_all(&len.to_le_bytes())?;
    w.write_all(&text.as_bytes()[..len as usize])?;
    w.flush()
}

/// Write the open reply.
pub fn write_open(w: &mut impl Write, reply: &OpenReply) -> io::Result<()> {
    let json = serde_json::to_string(reply).map_err(io::Error::other)?;
    write_text(w, b'O', &json)
}

/// Write the end (`None`: a clean one).
pub fn write_end(w: &mut impl Write, why: Option<&str>) -> io::Result<()> {
    write_text(w, b'E', why.unwrap_or(""))
}

/// Write one frame (its pixels copied row by row when it is not continuous).
pub fn write_frame(
    w: &mut impl Write,
    image: &impl MatTraitConst,
    stamp_ms: f64,
    arrival_monotonic_s: f64,
    drained: u32,
) -> io::Result<()> {
    let owned;
    let bytes = if image.is_continuous() {
        image.data_bytes()
    } else {
        owned = image.try_clone().map_err(io::Error::other)?;
        owned.data_bytes()
    }
    .map_err(io::Error::other)?;
    let mut head = Vec::with_capacity(41);
    head.push(b'F');
    head.extend_from_slice(&(image.rows() as u32).to_le_bytes());
    head.extend_from_slice(&(image.cols() as u32).to_le_bytes());
    head.extend_from_slice(&image.typ().to_le_bytes());
    head.extend_from_slice(&stamp_ms.to_le_bytes());
    head.extend_from_slice(&arrival_monotonic_s.to_le_bytes());
    head.extend_from_slice(&drained.to_le_bytes());
    head.extend_from_slice(&(bytes.len() as u64).to_le_bytes());
    w.write_all(&head)?;
    w.write_all(bytes)?;
    w.flush()
}

fn corrupt(what: String) -> io::Error {
    io::Error::new(io::ErrorKind::InvalidData, what)
}

fn take<const N: usize>(r: &mut impl Read) -> io::Result<[u8; N]> {
    let mut b = [0u8; N];
    r.read_exact(&mut b)?;
    Ok(b)
}

fn read_text(r: &mut impl Read) -> io::Result<String> {
    let len = u32::from_le_bytes(take(r)?);
    if len > 1 << 20 {
        return Err(corrupt(format!("a {len}-byte message")));
    }
    let mut buf = vec![0u8; len as usize];
    r.read_exact(&mut buf)?;
    String::from_utf8(buf).map_err(|e| corrupt(e.to_string()))
}

/// Read the next record; `Ok(None)` where the stream ends between records.
/// A stream cut inside a record, an unknown tag, or a frame whose sizes
/// do not agree is `InvalidData` or `UnexpectedEof`.
pub fn read_record(r: &mut impl Read) -> io::Result<Option<Record>> {
    let mut tag = [0u8; 1];
    loop {
        match r.read(&mut tag) {
            Ok(0) => return Ok(None),
            Ok(_) => break,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
            Err(e) => return Err(e),
        }
    }
    match tag[0] {
        b'O' => {
            let text = read_text(r)?;
            serde_json::from_str(&text)
                .map(|o| Some(Record::Open(o)))
                .map_err(|e| corrupt(format!("open reply: {e}")))
        }
        b'E' => {
            let text = read_text(r)?;
            Ok(Some(Record::End((!text.is_empty()).then_some(text))))
        }
        b'F' => {
            let rows = u32::from_le_bytes(take(r)?);
            let cols = u32::from_le_bytes(take(r)?);
            let typ = i32::from_le_bytes(take(r)?);
            let stamp_ms = f64::from_le_bytes(take(r)?);
            let arrival_monotonic_s = f64::from_le_bytes(take(r)?);
            let drained = u32::from_le_bytes(take(r)?);
            let len = u64::from_le_bytes(take(r)?);
            let elem_bytes: u64 = match typ {
                t if t == opencv::core::CV_8UC1 => 1,
                t if t == opencv::core::CV_8UC3 => 3,
                t if t == opencv::core::CV_8UC4 => 4,
                t if t == opencv::core::CV_16UC1 => 2,
                t => return Err(corrupt(format!("a frame of OpenCV type {t}"))),
            };
            let pixels = u64::from(rows) * u64::from(cols);
            if rows == 0 || cols == 0 || pixels > MAX_FRAME_PIXELS {
                return Err(corrupt(format!("a {cols}×{rows} frame")));
            }
            if len != pixels * elem_bytes {
                return Err(corrupt(format!(
                    "a {cols}×{rows} frame of {len} bytes (its type holds {})",
                    pixels * elem_bytes
                )));
            }
            let mut bytes = vec![0u8; len as usize];
            r.read_exact(&mut bytes)?;
            let image =
                super::image_io::mat_from_bytes(rows, cols, typ, &bytes).map_err(corrupt)?;
            Ok(Some(Record::Frame(FrameRecord {
                image,
                stamp_ms,
                arrival_monotonic_s,
                drained,
            })))
        }
        t => Err(corrupt(format!("a record tagged {t:#04x}"))),
    }
}

/// Where the helper is: `$BALLSTRIKER_CAPTURE`, else beside this program,
/// else one folder up (a test binary runs from `target/*/deps`).
pub fn helper_path() -> Result<PathBuf, String> {
    if let Some(p) = std::env::var_os(HELPER_ENV) {
        return Ok(p.into());
    }
    let exe = std::env::current_exe().map_err(|e| format!("cannot find this program: {e}"))?;
    let dir = exe
        .parent()
        .map(std::path::Path::to_path_buf)
        .unwrap_or_default();
    for d in [Some(dir.as_path()), dir.parent()].into_iter().flatten() {
        let c = d.join(HELPER_NAME);
        if c.is_file() {
            return Ok(c);
        }
    }
    Err(format!(
        "the capture helper {HELPER_NAME} is not beside {} (`make install` puts both in place; or set {HELPER_ENV})",
        exe.display()
    ))
}

/// A running helper and its stream.
pub struct Helper {
    child: ChildGuard,
    stream: HelperStream,
}

/// The helper's process, killed and reaped when dropped.
pub struct ChildGuard(Child);

impl Drop for ChildGuard {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// The helper's stream of records.
pub struct HelperStream {
    out: io::BufReader<ChildStdout>,
}

impl HelperStream {
    /// The next record; a stream that ends without its end record, or is
    /// corrupt, is an error.
    pub fn next_record(&mut self) -> Result<Record, String> {
        match read_record(&mut self.out) {
            Ok(Some(r)) => Ok(r),
            Ok(None) => Err("the capture helper ended early".into()),
            Err(e) => Err(format!("the capture helper's stream broke: {e}")),
        }
    }
}

impl Helper {
    /// Start the helper for `req` and read its open reply.
    pub fn start(req: &HelperRequest) -> Result<(Self, OpenReply), String> {
        let path = helper_path()?;
        let mut child = Command::new(&path)
            .args(req.args())
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .map_err(|e| format!("cannot start {}: {e}", path.display()))?;
        let stdout = child.stdout.take();
        let child = ChildGuard(child);
        let Some(stdout) = stdout else {
            return Err("no pipe from the capture helper".into());
        };
        let mut h = Helper {
            child,
            stream: HelperStream {
                out: io::BufReader::with_capacity(1 << 20, stdout),
            },
        };
        match h.next_record() {
            Ok(Record::Open(o)) => Ok((h, o)),
            Ok(other) => Err(format!(
                "the capture helper began with {other:?}, not its open reply"
            )),
            Err(e) => Err(e),
        }
    }

    /// The next record. A stream that ends without its end record, or is
    /// corrupt, is an error naming the helper's exit status.
    pub fn next_record(&mut self) -> Result<Record, String> {
        self.stream.next_record().map_err(|e| {
            let _ = self.child.0.kill();
            match self.child.0.wait() {
                Ok(s) => format!("{e} ({s})"),
                Err(w) => format!("{e} (its status unknown: {w})"),
            }
        })
    }

    /// The process and the stream apart: a reader thread takes the stream,
    /// and the owner ends the stream by dropping the process.
    pub fn split(self) -> (ChildGuard, HelperStream) {
        (self.child, self.stream)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use opencv::core::{Scalar, CV_8UC3};

    fn image() -> Mat {
        let mut m = Mat::new_rows_cols_with_default(3, 4, CV_8UC3, Scalar::all(0.0)).unwrap();
        for (i, b) in m.data_bytes_mut().unwrap().iter_mut().enumerate() {
            *b = i as u8;
        }
        m
    }

    #[test]
    fn records_read_back_as_written() {
        let mut buf = Vec::new();
        let reply = OpenReply::Video {
            fps: 25.0,
            width_px: 4.0,
            height_px: 3.0,
        };
        write_open(&mut buf, &reply).unwrap();
        write_frame(&mut buf, &image(), 40.0, 12.5, 2).unwrap();
        write_frame(&mut buf, &image(), f64::NAN, 12.6, 0).unwrap();
        write_end(&mut buf, Some("the decoder gave up")).unwrap();
        write_end(&mut buf, None).unwrap();
        let mut r = buf.as_slice();
        assert!(matches!(read_record(&mut r).unwrap(), Some(Record::Open(o)) if o == reply));
        match read_record(&mut r).unwrap() {
            Some(Record::Frame(f)) => {
                assert_eq!(
                    (f.image.rows(), f.image.cols(), f.image.typ()),
                    (3, 4, CV_8UC3)
                );
                assert_eq!(f.image.data_bytes().unwrap(), image().data_bytes().unwrap());
                assert_eq!(
                    (f.stamp_ms, f.arrival_monotonic_s, f.drained),
                    (40.0, 12.5, 2)
                );
            }
            other => panic!("{other:?}"),
        }
        assert!(
            matches!(read_record(&mut r).unwrap(), Some(Record::Frame(f)) if f.stamp_ms.is_nan())
        );
        assert!(
            matches!(read_record(&mut r).unwrap(), Some(Record::End(Some(m))) if m == "the decoder gave up")
        );
        assert!(matches!(
            read_record(&mut r).unwrap(),
            Some(Record::End(None))
        ));
        assert!(read_record(&mut r).unwrap().is_none());
    }

    #[test]
    fn a_cut_or_corrupt_stream_is_an_error_not_a_frame() {
        let mut buf = Vec::new();
        write_frame(&mut buf, &image(), 1.0, 1.0, 0).unwrap();
        // Cut inside the pixels.
        let cut = &buf[..buf.len() - 5];
        let e = read_record(&mut &cut[..]).unwrap_err();
        assert_eq!(e.kind(), io::ErrorKind::UnexpectedEof);
        // A length that does not agree with the frame's size.
        let mut bad = buf.clone();
        bad[33] ^= 1;
        let e = read_record(&mut bad.as_slice()).unwrap_err();
        assert!(e.to_string().contains("4×3 frame of"), "{e}");
        // A frame claiming more pixels than any camera's.
        let mut huge = buf.clone();
        huge[1..5].copy_from_slice(&100_000u32.to_le_bytes());
        huge[5..9].copy_from_slice(&100_000u32.to_le_bytes());
        assert!(read_record(&mut huge.as_slice()).is_err());
        // An unknown tag.
        let e = read_record(&mut &b"Zxyz"[..]).unwrap_err();
        assert!(e.to_string().contains("0x5a"), "{e}");
    }

    #[test]
    fn requests_go_through_the_command_line_whole() {
        let cam = HelperRequest::Camera {
            device: "/dev/video2".into(),
            index: 2,
            request: CameraRequest {
                width_px: 640,
                height_px: 480,
                frame_rate_hz: 30.0,
                exposure_s: Some(0.004),
                pixel_format: Some("MJPG".into()),
                buffer_frames: 1,
                timeout_s: 5.0,
                latency_s: 0.03,
            },
        };
        assert_eq!(HelperRequest::parse(&cam.args()).unwrap(), cam);
        let v = HelperRequest::Video {
            path: "/tmp/a clip.mp4".into(),
        };
        assert_eq!(HelperRequest::parse(&v.args()).unwrap(), v);
        assert!(HelperRequest::parse(&["camera".into(), "x".into()])
            .unwrap_err()
            .starts_with("usage:"));
    }
}
