//! Image files read as frames: opened through the one input opener
//! ([`crate::inputs::InputFile`]: a FIFO, a device or a folder under an
//! image's name is refused unopened, never blocking), the header read and
//! checked before anything is decoded (its format, and its size against the
//! camera's profile when a live camera reads it: a header claiming
//! 30000×30000 is refused from its first bytes), the read bounded by what
//! that size can take, and the decoding done from memory
//! ([`super::image_io`]) with its errors turned into one line of ours.

pub use super::image_io::Pixels;
use super::VisionError;
use crate::inputs::{InputFile, PathError};
use opencv::core::Mat;
use opencv::prelude::*;
use std::path::Path;

/// The most bytes read before the header is judged (a JPEG's EXIF block
/// comes before its frame header).
pub const HEAD_BYTES: u64 = 256 << 10;
/// The longest side of a frame read, px, and the most pixels (a sensor's
/// largest still is well inside both).
pub const MAX_FRAME_SIDE_PX: u32 = 16_384;
pub const MAX_FRAME_PIXELS: u64 = 64 << 20;
/// The largest TIFF read whole to find an image directory that comes
/// after its pixels, bytes.
const MAX_TIFF_BYTES: u64 = 64 << 20;
/// Bytes a frame's file may hold beyond its raw pixels (headers,
/// metadata, a compressor's worst case).
const SLACK_BYTES: u64 = 1 << 20;

/// The image formats a frame may come in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameFormat {
    Pbm,
    Pgm,
    Ppm,
    Png,
    Jpeg,
    Bmp,
    Tiff,
}

impl FrameFormat {
    pub fn name(self) -> &'static str {
        match self {
            FrameFormat::Pbm => "PBM",
            FrameFormat::Pgm => "PGM",
            FrameFormat::Ppm => "PPM",
            FrameFormat::Png => "PNG",
            FrameFormat::Jpeg => "JPEG",
            FrameFormat::Bmp => "BMP",
            FrameFormat::Tiff => "TIFF",
        }
    }
}

/// What an image file's header says, before any pixel is decoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FrameHeader {
    pub format: FrameFormat,
    pub width_px: u32,
    pub height_px: u32,
    /// Bits per sample (8 for a camera's frame; 16 for a PNG or PNM of
    /// more depth; 1 for a bitmap).
    pub bits_per_sample: u32,
}

/// Why a header was not taken.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum HeaderError {
    /// No image format's signature: not an image at all.
    NotAnImage,
    /// An image format's signature, but a header that is cut short or
    /// cannot be right.
    Bad(String),
}

fn be16(b: &[u8], i: usize) -> Option<u32> {
    Some(u32::from(u16::from_be_bytes([*b.get(i)?, *b.get(i + 1)?])))
}

fn be32(b: &[u8], i: usize) -> Option<u32> {
    Some(u32::from_be_bytes([
        *b.get(i)?,
        *b.get(i + 1)?,
        *b.get(i + 2)?,
        *b.get(i + 3)?,
    ]))
}

fn le16(b: &[u8], i: usize) -> Option<u32> {
    Some(u32::from(u16::from_le_bytes([*b.get(i)?, *b.get(i + 1)?])))
}

fn le32(b: &[u8], i: usize) -> Option<u32> {
    Some(u32::from_le_bytes([
        *b.get(i)?,
        *b.get(i + 1)?,
        *b.get(i + 2)?,
        *b.get(i + 3)?,
    ]))
}

fn cut(what: &str) -> HeaderError {
    HeaderError::Bad(format!("{what} header cut short"))
}

/// The header at the start of an image file: its format, size and depth.
pub fn parse_header(b: &[u8]) -> Result<FrameHeader, HeaderError> {
    if b.len() >= 2 && b[0] == b'P' && (b'1'..=b'6').contains(&b[1]) {
        return parse_pnm(b);
    }
    if b.starts_with(b"\x89PNG\r\n\x1a\n") {
        if b.len() < 26 {
            return Err(cut("PNG"));
        }
        if &b[12..16] != b"IHDR" {
            return Err(HeaderError::Bad("PNG without its IHDR header first".into()));
        }
        let w = be32(b, 16).ok_or_else(|| cut("PNG"))?;
        let h = be32(b, 20).ok_or_else(|| cut("PNG"))?;
        return Ok(FrameHeader {
            format: FrameFormat::Png,
            width_px: w,
            height_px: h,
            bits_per_sample: u32::from(b[24]),
        });
    }
    if b.starts_with(&[0xFF, 0xD8]) {
        return parse_jpeg(b);
    }
    if b.starts_with(b"BM") {
        let w = le32(b, 18).ok_or_else(|| cut("BMP"))? as i32;
        let h = le32(b, 22).ok_or_else(|| cut("BMP"))? as i32;
        let bpp = le16(b, 28).ok_or_else(|| cut("BMP"))?;
        if w < 0 {
            return Err(HeaderError::Bad(format!("BMP of negative width {w}")));
        }
        return Ok(FrameHeader {
            format: FrameFormat::Bmp,
            width_px: w.unsigned_abs(),
            height_px: h.unsigned_abs(),
            bits_per_sample: if bpp >= 24 { 8 } else { bpp },
        });
    }
    if b.starts_with(b"II*\0") || b.starts_with(b"MM\0*") {
        return parse_tiff(b);
    }
    Err(HeaderError::NotAnImage)
}

/// PBM, PGM, PPM (plain or raw): the magic, then width, height and (but
/// for a bitmap) the largest sample value, as text with `#` comments.
fn parse_pnm(b: &[u8]) -> Result<FrameHeader, HeaderError> {
    let kind = b[1];
    let format = match kind {
        b'1' | b'4' => FrameFormat::Pbm,
        b'2' | b'5' => FrameFormat::Pgm,
        _ => FrameFormat::Ppm,
    };
    let name = format.name();
    let mut i = 2;
    let mut next = |what: &str| -> Result<u32, HeaderError> {
        loop {
            match b.get(i) {
                Some(c) if c.is_ascii_whitespace() => i += 1,
                Some(b'#') => {
                    while b.get(i).is_some_and(|c| *c != b'\n') {
                        i += 1;
                    }
                }
                Some(_) => break,
                None => return Err(cut(name)),
            }
        }
        let start = i;
        while b.get(i).is_some_and(u8::is_ascii_digit) {
            i += 1;
        }
        if i == start {
            return Err(HeaderError::Bad(format!(
                "{name} header: its {what} is not a number"
            )));
        }
        if i == b.len() {
            return Err(cut(name));
        }
        std::str::from_utf8(&b[start..i])
            .ok()
            .and_then(|s| s.parse::<u32>().ok())
            .ok_or_else(|| {
                HeaderError::Bad(format!(
                    "{name} header: its {what} {} is out of range",
                    crate::inputs::clip(&String::from_utf8_lossy(&b[start..i]))
                ))
            })
    };
    let w = next("width")?;
    let h = next("height")?;
    let bits = if format == FrameFormat::Pbm {
        1
    } else {
        let maxval = next("largest sample value")?;
        if !(1..=65_535).contains(&maxval) {
            return Err(HeaderError::Bad(format!(
                "{name} header: largest sample value {maxval} (1..65535)"
            )));
        }
        if maxval > 255 {
            16
        } else {
            8
        }
    };
    Ok(FrameHeader {
        format,
        width_px: w,
        height_px: h,
        bits_per_sample: bits,
    })
}

/// A JPEG's size from its frame header (SOFn), walking the segments
/// before it.
fn parse_jpeg(b: &[u8]) -> Result<FrameHeader, HeaderError> {
    let mut i = 2;
    loop {
        if i + 1 >= b.len() {
            return Err(HeaderError::Bad(format!(
                "JPEG without a frame header in its first {} bytes",
                b.len()
            )));
        }
        if b[i] != 0xFF {
            return Err(HeaderError::Bad(format!(
                "JPEG header: no segment marker at byte {i}"
            )));
        }
        let mut m = b[i + 1];
        i += 2;
        while m == 0xFF {
            m = *b.get(i).ok_or_else(|| cut("JPEG"))?;
            i += 1;
        }
        match m {
            0x01 | 0xD0..=0xD8 => continue,
            0xD9 | 0xDA => {
                return Err(HeaderError::Bad(
                    "JPEG without a frame header before its image data".into(),
                ))
            }
            _ => {}
        }
        let len = be16(b, i).ok_or_else(|| cut("JPEG"))? as usize;
        if len < 2 {
            return Err(HeaderError::Bad(format!(
                "JPEG header: a segment of length {len}"
            )));
        }
        let is_sof = matches!(m, 0xC0..=0xCF) && !matches!(m, 0xC4 | 0xC8 | 0xCC);
        if is_sof {
            let precision = *b.get(i + 2).ok_or_else(|| cut("JPEG"))?;
            let h = be16(b, i + 3).ok_or_else(|| cut("JPEG"))?;
            let w = be16(b, i + 5).ok_or_else(|| cut("JPEG"))?;
            return Ok(FrameHeader {
                format: FrameFormat::Jpeg,
                width_px: w,
                height_px: h,
                bits_per_sample: u32::from(precision),
            });
        }
        i += len;
    }
}

/// A TIFF's size from its first image directory (when it is within the
/// bytes read).
fn parse_tiff(b: &[u8]) -> Result<FrameHeader, HeaderError> {
    let little = b[0] == b'I';
    let u16_at = |i: usize| if little { le16(b, i) } else { be16(b, i) };
    let u32_at = |i: usize| if little { le32(b, i) } else { be32(b, i) };
    let ifd = u32_at(4).ok_or_else(|| cut("TIFF"))? as usize;
    let n = u16_at(ifd).ok_or_else(|| {
        HeaderError::Bad(format!(
            "TIFF whose image directory (at byte {ifd}) is beyond its first {} bytes",
            b.len()
        ))
    })? as usize;
    let (mut w, mut h, mut bits) = (None, None, 1);
    for k in 0..n {
        let e = ifd + 2 + 12 * k;
        let (Some(tag), Some(typ)) = (u16_at(e), u16_at(e + 2)) else {
            return Err(cut("TIFF"));
        };
        let value = match typ {
            3 => u16_at(e + 8),
            4 => u32_at(e + 8),
            _ => None,
        };
        match (tag, value) {
            (256, Some(v)) => w = Some(v),
            (257, Some(v)) => h = Some(v),
            // One sample's bits given in place; several point elsewhere (8 each, for a camera).
            (258, Some(v)) if u32_at(e + 4) == Some(1) => bits = v,
            (258, _) => bits = 8,
            _ => {}
        }
    }
    match (w, h) {
        (Some(w), Some(h)) => Ok(FrameHeader {
            format: FrameFormat::Tiff,
            width_px: w,
            height_px: h,
            bits_per_sample: bits,
        }),
        _ => Err(HeaderError::Bad("TIFF without its width and height".into())),
    }
}

/// What a frame must be to be read: its size (a live camera's profile
/// gives it; `None` for footage read offline), and 8-bit samples when the
/// camera's frames are (a live camera's are).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct FrameRule {
    pub size_px: Option<(u32, u32)>,
    pub eight_bit: bool,
}

impl FrameRule {
    /// A live camera's frames: the profile's size, 8-bit samples.
    pub fn for_camera(cam: &crate::profile::Camera) -> Self {
        Self {
            size_px: Some((cam.width_px, cam.height_px)),
            eight_bit: true,
        }
    }
}

fn refused(path: &Path, message: String) -> VisionError {
    VisionError::Frame {
        path: path.into(),
        message,
    }
}

/// Check a header against the rule (and against any frame's bounds).
pub fn check_header(h: &FrameHeader, rule: &FrameRule) -> Result<(), String> {
    let (w, h_px) = (h.width_px, h.height_px);
    let fmt = h.format.name();
    if w == 0 || h_px == 0 {
        return Err(format!("its {fmt} header says {w}×{h_px}: an empty frame"));
    }
    if let Some((ew, eh)) = rule.size_px {
        if (w, h_px) != (ew, eh) {
            return Err(format!(
                "a {w}×{h_px} frame ({fmt} header); the camera's profile says {ew}×{eh} (camera.width_px × camera.height_px)"
            ));
        }
    }
    if w > MAX_FRAME_SIDE_PX
        || h_px > MAX_FRAME_SIDE_PX
        || u64::from(w) * u64::from(h_px) > MAX_FRAME_PIXELS
    {
        return Err(format!(
            "its {fmt} header claims {w}×{h_px}: larger than any camera's frame (at most {MAX_FRAME_SIDE_PX} px a side, {} Mpx)",
            MAX_FRAME_PIXELS >> 20
        ));
    }
    if rule.eight_bit && h.bits_per_sample != 8 {
        return Err(format!(
            "{}-bit {fmt} samples; the camera's frames are 8-bit colour or grey",
            h.bits_per_sample
        ));
    }
    Ok(())
}

/// An image file's header alone (its format and size), nothing decoded.
pub fn read_header(path: &Path) -> Result<FrameHeader, VisionError> {
    let mut file = InputFile::open(path).map_err(|e| match e {
        PathError::NotFound { .. } => VisionError::NotFound { path: path.into() },
        other => refused(path, other.reason()),
    })?;
    let mut bytes = Vec::new();
    file.read_head(&mut bytes, HEAD_BYTES)
        .map_err(|e| refused(path, e.reason()))?;
    parse_header(&bytes).map_err(|e| {
        refused(
            path,
            match e {
                HeaderError::NotAnImage => "not an image".into(),
                HeaderError::Bad(m) => m,
            },
        )
    })
}

/// Read an image file as an 8-bit BGR frame under `rule`. Refused
/// ([`VisionError::Frame`], naming the file): what is not a regular file,
/// a header that cannot be right or breaks the rule, a file larger than
/// its header's size can take, pixels that decode to another size. Not an
/// image, or pixels that cannot be decoded (a file cut short): `Unreadable`.
pub fn read_frame(path: &Path, rule: &FrameRule) -> Result<Mat, VisionError> {
    read_image_file(path, rule, Pixels::Color)
}

/// [`read_frame`] with the pixels taken as `pixels` says
/// ([`Pixels::Unchanged`] for the 16-bit grey image a background keeps its
/// noise in).
pub fn read_image_file(path: &Path, rule: &FrameRule, pixels: Pixels) -> Result<Mat, VisionError> {
    let mut file = InputFile::open(path).map_err(|e| match e {
        PathError::NotFound { .. } => VisionError::NotFound { path: path.into() },
        PathError::Io { reason, .. } => VisionError::Unreadable {
            path: path.into(),
            reason,
        },
        other => refused(path, other.reason()),
    })?;
    let unreadable = |reason: String| VisionError::Unreadable {
        path: path.into(),
        reason,
    };
    let mut bytes = Vec::new();
    file.read_head(&mut bytes, HEAD_BYTES)
        .map_err(|e| unreadable(e.reason()))?;
    let mut parsed = parse_header(&bytes);
    // A TIFF keeps its image directory where its writer put it, often
    // after the pixels: a file of a bounded size is read whole for it.
    if parsed.is_err()
        && (bytes.starts_with(b"II*\0") || bytes.starts_with(b"MM\0*"))
        && file.len_bytes() <= MAX_TIFF_BYTES
    {
        file.read_rest(&mut bytes, MAX_TIFF_BYTES)
            .map_err(|e| unreadable(e.reason()))?;
        parsed = parse_header(&bytes);
    }
    let header = match parsed {
        Ok(h) => h,
        Err(HeaderError::NotAnImage) => {
            return Err(unreadable(
                "not an image (no PPM, PGM, PNG, JPEG, BMP or TIFF header)".into(),
            ))
        }
        Err(HeaderError::Bad(m)) => return Err(refused(path, m)),
    };
    check_header(&header, rule).map_err(|m| refused(path, m))?;
    // 16-bit samples of four channels at most, and the slack.
    let limit = u64::from(header.width_px) * u64::from(header.height_px) * 8 + SLACK_BYTES;
    file.read_rest(&mut bytes, limit).map_err(|e| match e {
        PathError::TooLarge { bytes, .. } => refused(
            path,
            format!(
                "{bytes} bytes is more than a {}×{} {} frame holds (at most {limit})",
                header.width_px,
                header.height_px,
                header.format.name()
            ),
        ),
        other => unreadable(other.reason()),
    })?;
    let img = super::image_io::decode(&bytes, pixels).map_err(|e| {
        unreadable(format!(
            "not a {} that can be decoded (cut short or damaged): {}",
            header.format.name(),
            crate::inputs::clip_to(&e, 200)
        ))
    })?;
    if (img.cols(), img.rows()) != (header.width_px as i32, header.height_px as i32) {
        return Err(refused(
            path,
            format!(
                "decodes to {}×{}, its {} header says {}×{}",
                img.cols(),
                img.rows(),
                header.format.name(),
                header.width_px,
                header.height_px
            ),
        ));
    }
    Ok(img)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ppm(w: u32, h: u32) -> Vec<u8> {
        let mut v = format!("P6\n# a comment\n{w} {h}\n255\n").into_bytes();
        v.resize(v.len() + (w * h * 3) as usize, 90);
        v
    }

    #[test]
    fn headers_give_format_and_size() {
        let h = parse_header(&ppm(6, 4)).unwrap();
        assert_eq!(
            (h.format, h.width_px, h.height_px),
            (FrameFormat::Ppm, 6, 4)
        );
        assert_eq!(h.bits_per_sample, 8);
        let big = parse_header(b"P6 30000 30000 255\n").unwrap();
        assert_eq!((big.width_px, big.height_px), (30000, 30000));
        assert_eq!(parse_header(b"P5 2 2 65535\n").unwrap().bits_per_sample, 16);
        assert!(matches!(
            parse_header(b"P6 99999999999 1 255\n"),
            Err(HeaderError::Bad(_))
        ));
        assert!(matches!(parse_header(b"P6 12"), Err(HeaderError::Bad(_))));
        assert_eq!(parse_header(b"not an image"), Err(HeaderError::NotAnImage));
        let mut png = b"\x89PNG\r\n\x1a\n\0\0\0\x0dIHDR".to_vec();
        png.extend_from_slice(&640u32.to_be_bytes());
        png.extend_from_slice(&480u32.to_be_bytes());
        png.extend_from_slice(&[8, 2, 0, 0, 0]);
        let h = parse_header(&png).unwrap();
        assert_eq!(
            (h.format, h.width_px, h.height_px),
            (FrameFormat::Png, 640, 480)
        );
        // A JPEG with an APP0 segment before its baseline frame header.
        let mut jpg = vec![0xFF, 0xD8, 0xFF, 0xE0, 0, 4, 0, 0, 0xFF, 0xC0, 0, 11, 8];
        jpg.extend_from_slice(&240u16.to_be_bytes());
        jpg.extend_from_slice(&320u16.to_be_bytes());
        jpg.extend_from_slice(&[3, 0, 0, 0]);
        let h = parse_header(&jpg).unwrap();
        assert_eq!(
            (h.format, h.width_px, h.height_px),
            (FrameFormat::Jpeg, 320, 240)
        );
        assert!(matches!(
            parse_header(&[0xFF, 0xD8, 0xFF, 0xDA, 0, 2]),
            Err(HeaderError::Bad(_))
        ));
    }

    #[test]
    fn sizes_are_checked_against_the_rule_before_decoding() {
        let rule = FrameRule {
            size_px: Some((640, 480)),
            eight_bit: true,
        };
        let h = |w, h| FrameHeader {
            format: FrameFormat::Ppm,
            width_px: w,
            height_px: h,
            bits_per_sample: 8,
        };
        assert!(check_header(&h(640, 480), &rule).is_ok());
        let e = check_header(&h(1, 1), &rule).unwrap_err();
        assert!(e.contains("1×1") && e.contains("640×480"), "{e}");
        let e = check_header(&h(30000, 30000), &FrameRule::default()).unwrap_err();
        assert!(e.contains("30000×30000"), "{e}");
        let deep = FrameHeader {
            bits_per_sample: 16,
            ..h(640, 480)
        };
        assert!(check_header(&deep, &rule).unwrap_err().contains("16-bit"));
        assert!(check_header(&deep, &FrameRule::default()).is_ok());
    }

    #[test]
    fn frames_are_read_checked_and_decoded() {
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("g0000000001.ppm");
        std::fs::write(&f, ppm(6, 4)).unwrap();
        let img = read_frame(&f, &FrameRule::default()).unwrap();
        assert_eq!((img.cols(), img.rows()), (6, 4));
        let rule = FrameRule {
            size_px: Some((640, 480)),
            eight_bit: true,
        };
        let e = read_frame(&f, &rule).unwrap_err();
        assert!(matches!(e, VisionError::Frame { .. }), "{e}");
        assert!(e.to_string().contains("g0000000001.ppm"), "{e}");
        // A header claiming 30000×30000 on a small file: refused from its header.
        std::fs::write(&f, b"P6\n30000 30000\n255\n\x01\x02\x03").unwrap();
        let t = std::time::Instant::now();
        let e = read_frame(&f, &FrameRule::default()).unwrap_err();
        assert!(e.to_string().contains("30000×30000"), "{e}");
        assert!(t.elapsed() < std::time::Duration::from_secs(1));
        // More bytes than the header's size holds.
        let mut long = ppm(6, 4);
        long.resize(long.len() + (2 << 20), 0);
        std::fs::write(&f, long).unwrap();
        let e = read_frame(&f, &FrameRule::default()).unwrap_err();
        assert!(e.to_string().contains("more than a 6×4 PPM"), "{e}");
        // Cut short: a lost frame, not a refusal.
        let mut short = ppm(6, 4);
        short.truncate(short.len() - 10);
        std::fs::write(&f, short).unwrap();
        let e = read_frame(&f, &FrameRule::default()).unwrap_err();
        assert!(matches!(e, VisionError::Unreadable { .. }), "{e}");
    }

    #[test]
    fn formats_opencv_writes_are_read_back_whatever_their_layout() {
        let dir = tempfile::tempdir().unwrap();
        let img = opencv::core::Mat::new_rows_cols_with_default(
            480,
            640,
            opencv::core::CV_8UC3,
            opencv::core::Scalar::all(77.0),
        )
        .unwrap();
        for ext in ["png", "jpg", "bmp", "tif", "ppm"] {
            let f = dir.path().join(format!("f.{ext}"));
            crate::vision::image_io::write(&f, &img).unwrap();
            let rule = FrameRule {
                size_px: Some((640, 480)),
                eight_bit: true,
            };
            let m = read_frame(&f, &rule).unwrap_or_else(|e| panic!("{ext}: {e}"));
            assert_eq!((m.cols(), m.rows()), (640, 480), "{ext}");
        }
    }

    #[cfg(unix)]
    #[test]
    fn fifos_and_devices_named_like_frames_are_refused_unopened() {
        let dir = tempfile::tempdir().unwrap();
        let fifo = dir.path().join("g0000000001.ppm");
        let c = std::ffi::CString::new(fifo.to_str().unwrap()).unwrap();
        // SAFETY: mkfifo reads a NUL-terminated path.
        assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o644) }, 0);
        let e = read_frame(&fifo, &FrameRule::default()).unwrap_err();
        assert!(matches!(e, VisionError::Frame { .. }), "{e}");
        assert!(e.to_string().contains("FIFO"), "{e}");
        let zero = dir.path().join("g0000000002.ppm");
        std::os::unix::fs::symlink("/dev/zero", &zero).unwrap();
        let e = read_frame(&zero, &FrameRule::default()).unwrap_err();
        assert!(e.to_string().contains("character device"), "{e}");
        assert!(e.to_string().contains("g0000000002.ppm"), "{e}");
    }
}
