//! Image files encoded and decoded in Rust (the `image` crate), into and
//! out of OpenCV `Mat`s: 8-bit grey, BGR and BGRA, and 16-bit grey (a
//! background's noise image). OpenCV's own codecs are not linked: their
//! libraries (and the dozens each pulls in) cost every process that links
//! them a tenth of a second to start, and the formats a camera folder or a
//! report holds (PNG, JPEG, BMP, TIFF, PNM) are all here.

use image::{DynamicImage, ImageFormat};
use opencv::core::{Mat, Scalar, CV_16UC1, CV_16UC3, CV_8UC1, CV_8UC3, CV_8UC4};
use opencv::prelude::*;
use std::path::Path;

/// How an image's pixels are taken.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pixels {
    /// 8-bit BGR whatever the file holds (a deeper file is scaled to 8
    /// bits, grey is spread to three channels, alpha is dropped).
    Color,
    /// 8-bit grey (luma, ITU-R BT.601 weights as OpenCV's).
    Grey,
    /// As stored: 8- or 16-bit grey, BGR or BGRA.
    Unchanged,
}

/// A `Mat` of `rows`×`cols` and `typ`, its bytes copied from `bytes`.
pub fn mat_from_bytes(rows: u32, cols: u32, typ: i32, bytes: &[u8]) -> Result<Mat, String> {
    let mut m = Mat::new_rows_cols_with_default(rows as i32, cols as i32, typ, Scalar::all(0.0))
        .map_err(|e| e.message)?;
    let dst = m.data_bytes_mut().map_err(|e| e.message)?;
    if dst.len() != bytes.len() {
        return Err(format!(
            "{} bytes of pixels for a {cols}×{rows} image of {}",
            bytes.len(),
            dst.len()
        ));
    }
    dst.copy_from_slice(bytes);
    Ok(m)
}

/// RGB(A) samples to BGR(A), in place.
fn swap_red_blue<T>(samples: &mut [T], channels: usize) {
    for px in samples.chunks_exact_mut(channels) {
        px.swap(0, 2);
    }
}

fn bgr8(img: DynamicImage) -> Result<Mat, String> {
    let mut rgb = img.into_rgb8();
    let (w, h) = rgb.dimensions();
    swap_red_blue(&mut rgb, 3);
    mat_from_bytes(h, w, CV_8UC3, rgb.as_raw())
}

fn grey8(img: &DynamicImage) -> Result<Mat, String> {
    let rgb = img.to_rgb8();
    let (w, h) = rgb.dimensions();
    let grey: Vec<u8> = rgb
        .pixels()
        .map(|p| {
            let [r, g, b] = p.0;
            let y = 0.299 * f32::from(r) + 0.587 * f32::from(g) + 0.114 * f32::from(b);
            y.round().clamp(0.0, 255.0) as u8
        })
        .collect();
    mat_from_bytes(h, w, CV_8UC1, &grey)
}

/// A decoded image as a `Mat` under `pixels`.
pub fn to_mat(img: DynamicImage, pixels: Pixels) -> Result<Mat, String> {
    match pixels {
        Pixels::Color => bgr8(img),
        Pixels::Grey => match img {
            DynamicImage::ImageLuma8(g) => {
                let (w, h) = g.dimensions();
                mat_from_bytes(h, w, CV_8UC1, g.as_raw())
            }
            other => grey8(&other),
        },
        Pixels::Unchanged => match img {
            DynamicImage::ImageLuma8(g) => {
                let (w, h) = g.dimensions();
                mat_from_bytes(h, w, CV_8UC1, g.as_raw())
            }
            DynamicImage::ImageLuma16(g) => {
                let (w, h) = g.dimensions();
                let bytes: Vec<u8> = g.as_raw().iter().flat_map(|v| v.to_ne_bytes()).collect();
                mat_from_bytes(h, w, CV_16UC1, &bytes)
            }
            DynamicImage::ImageRgb16(c) => {
                let (w, h) = c.dimensions();
                let mut s = c.into_raw();
                swap_red_blue(&mut s, 3);
                let bytes: Vec<u8> = s.iter().flat_map(|v| v.to_ne_bytes()).collect();
                mat_from_bytes(h, w, CV_16UC3, &bytes)
            }
            DynamicImage::ImageRgba8(_) | DynamicImage::ImageLumaA8(_) => {
                let mut rgba = img.into_rgba8();
                let (w, h) = rgba.dimensions();
                swap_red_blue(&mut rgba, 4);
                mat_from_bytes(h, w, CV_8UC4, rgba.as_raw())
            }
            other => bgr8(other),
        },
    }
}

/// Decode an image file's bytes (its format from its signature).
pub fn decode(bytes: &[u8], pixels: Pixels) -> Result<Mat, String> {
    let img = image::load_from_memory(bytes).map_err(|e| e.to_string())?;
    to_mat(img, pixels)
}

/// Read and decode an image file (no header checks: for files this
/// program wrote; frames from elsewhere go through
/// [`super::frame_file::read_image_file`]).
pub fn read(path: &Path, pixels: Pixels) -> Result<Mat, String> {
    let bytes = std::fs::read(path).map_err(|e| e.to_string())?;
    decode(&bytes, pixels)
}

/// A `Mat`'s pixels as an image: 8-bit grey, BGR or BGRA, or 16-bit grey.
pub fn from_mat(m: &impl MatTraitConst) -> Result<DynamicImage, String> {
    let owned;
    let bytes = if m.is_continuous() {
        m.data_bytes()
    } else {
        owned = m.try_clone().map_err(|e| e.message)?;
        owned.data_bytes()
    }
    .map_err(|e| e.message)?;
    let (w, h) = (m.cols() as u32, m.rows() as u32);
    let size_err = || format!("{w}×{h} image of type {} has the wrong size", m.typ());
    let typ = m.typ();
    Ok(if typ == CV_8UC1 {
        DynamicImage::ImageLuma8(
            image::GrayImage::from_raw(w, h, bytes.to_vec()).ok_or_else(size_err)?,
        )
    } else if typ == CV_8UC3 {
        let mut v = bytes.to_vec();
        swap_red_blue(&mut v, 3);
        DynamicImage::ImageRgb8(image::RgbImage::from_raw(w, h, v).ok_or_else(size_err)?)
    } else if typ == CV_8UC4 {
        let mut v = bytes.to_vec();
        swap_red_blue(&mut v, 4);
        DynamicImage::ImageRgba8(image::RgbaImage::from_raw(w, h, v).ok_or_else(size_err)?)
    } else if typ == CV_16UC1 {
        let v: Vec<u16> = bytes
            .chunks_exact(2)
            .map(|b| u16::from_ne_bytes([b[0], b[1]]))
            .collect();
        DynamicImage::ImageLuma16(image::ImageBuffer::from_raw(w, h, v).ok_or_else(size_err)?)
    } else {
        return Err(format!(
            "an image of OpenCV type {typ} cannot be written (8-bit grey, BGR or BGRA, or 16-bit grey can)"
        ));
    })
}

/// The format a file's name asks for (png, jpg/jpeg, bmp, tif/tiff,
/// ppm/pgm/pbm/pnm).
pub fn format_for(path: &Path) -> Result<ImageFormat, String> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
        .unwrap_or_default();
    Ok(match ext.as_str() {
        "png" => ImageFormat::Png,
        "jpg" | "jpeg" => ImageFormat::Jpeg,
        "bmp" => ImageFormat::Bmp,
        "tif" | "tiff" => ImageFormat::Tiff,
        "ppm" | "pgm" | "pbm" | "pnm" => ImageFormat::Pnm,
        _ => {
            return Err(format!(
                "no image format for the name's extension '{ext}' (png, jpg, bmp, tif, ppm)"
            ))
        }
    })
}

/// Encode a `Mat` in `format`. PNGs use fast compression (a camera
/// folder's or a saved run's frames are many); a PNM of a colour image is
/// a binary PPM (P6), of a grey one a binary PGM (P5).
pub fn encode(m: &impl MatTraitConst, format: ImageFormat) -> Result<Vec<u8>, String> {
    let img = from_mat(m)?;
    let mut out = Vec::new();
    match format {
        ImageFormat::Png => {
            use image::codecs::png::{CompressionType, FilterType, PngEncoder};
            img.write_with_encoder(PngEncoder::new_with_quality(
                &mut out,
                CompressionType::Fast,
                FilterType::Adaptive,
            ))
            .map_err(|e| e.to_string())?;
        }
        ImageFormat::Jpeg => {
            // JPEG holds 8-bit grey or colour.
            let img = match img {
                DynamicImage::ImageRgba8(_) => DynamicImage::ImageRgb8(img.into_rgb8()),
                DynamicImage::ImageLuma16(_) => DynamicImage::ImageLuma8(img.into_luma8()),
                other => other,
            };
            img.write_with_encoder(image::codecs::jpeg::JpegEncoder::new_with_quality(
                &mut out, 95,
            ))
            .map_err(|e| e.to_string())?;
        }
        ImageFormat::Pnm => {
            use image::codecs::pnm::{PnmEncoder, PnmSubtype, SampleEncoding};
            let (img, subtype) = match img {
                DynamicImage::ImageLuma8(_) | DynamicImage::ImageLuma16(_) => {
                    (img, PnmSubtype::Graymap(SampleEncoding::Binary))
                }
                other => (
                    DynamicImage::ImageRgb8(other.into_rgb8()),
                    PnmSubtype::Pixmap(SampleEncoding::Binary),
                ),
            };
            img.write_with_encoder(PnmEncoder::new(&mut out).with_subtype(subtype))
                .map_err(|e| e.to_string())?;
        }
        other => {
            img.write_to(&mut std::io::Cursor::new(&mut out), other)
                .map_err(|e| e.to_string())?;
        }
    }
    Ok(out)
}

/// Write a `Mat` to `path` in the format its name asks for. Not atomic:
/// a caller that needs the file whole writes beside it and renames.
pub fn write(path: &Path, m: &impl MatTraitConst) -> Result<(), String> {
    let bytes = encode(m, format_for(path)?)?;
    std::fs::write(path, bytes).map_err(|e| e.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pattern(typ: i32, channels: usize) -> Mat {
        let (w, h) = (7u32, 5u32);
        let depth16 = typ == CV_16UC1;
        let n = (w * h) as usize * channels;
        let bytes: Vec<u8> = if depth16 {
            (0..n)
                .flat_map(|i| ((i as u16).wrapping_mul(977)).to_ne_bytes())
                .collect()
        } else {
            (0..n).map(|i| (i * 37 % 251) as u8).collect()
        };
        mat_from_bytes(h, w, typ, &bytes).unwrap()
    }

    fn same(a: &Mat, b: &Mat) -> bool {
        a.typ() == b.typ()
            && (a.cols(), a.rows()) == (b.cols(), b.rows())
            && a.data_bytes().unwrap() == b.data_bytes().unwrap()
    }

    #[test]
    fn lossless_formats_give_back_what_they_were_given() {
        let dir = tempfile::tempdir().unwrap();
        for (typ, ch) in [(CV_8UC1, 1), (CV_8UC3, 3), (CV_8UC4, 4), (CV_16UC1, 1)] {
            let m = pattern(typ, ch);
            let exts: &[&str] = match typ {
                t if t == CV_8UC4 => &["png", "tif"],
                t if t == CV_16UC1 => &["png", "tif"],
                _ => &["png", "bmp", "tif", "ppm"],
            };
            for ext in exts {
                let p = dir.path().join(format!("a{typ}.{ext}"));
                write(&p, &m).unwrap_or_else(|e| panic!("type {typ} as {ext}: {e}"));
                let back = read(&p, Pixels::Unchanged).unwrap();
                // A BMP or PNM of grey is read back as what it holds.
                let back = if typ == CV_8UC1 && back.typ() == CV_8UC3 {
                    read(&p, Pixels::Grey).unwrap()
                } else {
                    back
                };
                assert!(same(&m, &back), "type {typ} through {ext}");
            }
        }
    }

    #[test]
    fn colour_is_bgr_and_grey_is_bt601_luma() {
        // One pure red pixel, in BGR.
        let red = mat_from_bytes(1, 1, CV_8UC3, &[0, 0, 255]).unwrap();
        let png = encode(&red, ImageFormat::Png).unwrap();
        let img = image::load_from_memory(&png).unwrap().into_rgb8();
        assert_eq!(img.get_pixel(0, 0).0, [255, 0, 0]);
        let back = decode(&png, Pixels::Color).unwrap();
        assert_eq!(back.data_bytes().unwrap(), &[0, 0, 255]);
        // PNM: a binary PPM of colour, a binary PGM of grey.
        assert!(encode(&red, ImageFormat::Pnm).unwrap().starts_with(b"P6\n"));
        let g = mat_from_bytes(1, 1, CV_8UC1, &[9]).unwrap();
        assert!(encode(&g, ImageFormat::Pnm).unwrap().starts_with(b"P5\n"));
        let grey = decode(&png, Pixels::Grey).unwrap();
        assert_eq!(grey.data_bytes().unwrap(), &[76]);
        // A 16-bit grey image read as colour is scaled to 8 bits.
        let deep = mat_from_bytes(1, 1, CV_16UC1, &0x8000u16.to_ne_bytes()).unwrap();
        let c = decode(&encode(&deep, ImageFormat::Png).unwrap(), Pixels::Color).unwrap();
        assert_eq!(c.data_bytes().unwrap(), &[128, 128, 128]);
    }

    #[test]
    fn a_jpeg_is_close_and_a_roi_is_written_as_its_own_pixels() {
        let m = mat_from_bytes(8, 8, CV_8UC3, &[120u8; 8 * 8 * 3]).unwrap();
        let back = decode(&encode(&m, ImageFormat::Jpeg).unwrap(), Pixels::Color).unwrap();
        assert!(back
            .data_bytes()
            .unwrap()
            .iter()
            .all(|&v| (i32::from(v) - 120).abs() <= 2));
        let big = pattern(CV_8UC3, 3);
        let roi = Mat::roi(&big, opencv::core::Rect::new(1, 1, 3, 2)).unwrap();
        let back = decode(&encode(&roi, ImageFormat::Png).unwrap(), Pixels::Unchanged).unwrap();
        assert!(same(&roi.try_clone().unwrap(), &back));
    }

    #[test]
    fn what_cannot_be_written_or_read_says_why() {
        let f = mat_from_bytes(1, 1, opencv::core::CV_32FC1, &[0; 4]).unwrap();
        assert!(encode(&f, ImageFormat::Png)
            .unwrap_err()
            .contains("cannot be written"));
        assert!(format_for(Path::new("x.gif"))
            .unwrap_err()
            .contains("'gif'"));
        assert!(decode(b"not an image", Pixels::Color).is_err());
    }
}
