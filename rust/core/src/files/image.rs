//! Reading images (PNG, JPEG) through the `image` crate, keeping their bit depth; float32 RGBA
//! OpenEXR files through the `exr` crate.

use crate::error::{Error, Result};
use crate::files::safe_write::write_atomically;
use std::path::Path;

/// A decoded image: 8- or 16-bit samples, 1–4 channels, row-major, top row first.
pub enum Pixels {
    U8(Vec<u8>),
    U16(Vec<u16>),
}

pub struct Decoded {
    pub width: u32,
    pub height: u32,
    pub channels: u32,
    pub pixels: Pixels,
}

/// Decodes a PNG or JPEG file. Gray, gray+alpha, RGB and RGBA keep their channel count; 16-bit
/// PNGs stay 16-bit; float formats are converted to 16-bit.
pub fn read_image(path: &Path) -> Result<Decoded> {
    decode_image(&std::fs::read(path).map_err(Error::io(path))?, &path.display().to_string())
}

/// [`read_image`] of a file's bytes (fetched from a URL), `name` in the errors.
pub fn decode_image(bytes: &[u8], name: &str) -> Result<Decoded> {
    let reader = image::ImageReader::new(std::io::Cursor::new(bytes))
        .with_guessed_format()
        .map_err(|e| Error::Format(format!("{name}: {e}")))?;
    if reader.format() == Some(image::ImageFormat::Jpeg) && !jpeg_is_complete(bytes) {
        return Err(Error::Format(format!(
            "{name}: truncated JPEG: the file ends ({} bytes) before the image's end marker",
            bytes.len()
        )));
    }
    let img = reader.decode().map_err(|e| Error::Format(format!("{name}: not a readable PNG or JPEG image ({e})")))?;
    let (width, height) = (img.width(), img.height());
    use image::DynamicImage as D;
    let (channels, pixels) = match img {
        D::ImageLuma8(b) => (1, Pixels::U8(b.into_raw())),
        D::ImageLumaA8(b) => (2, Pixels::U8(b.into_raw())),
        D::ImageRgb8(b) => (3, Pixels::U8(b.into_raw())),
        D::ImageRgba8(b) => (4, Pixels::U8(b.into_raw())),
        D::ImageLuma16(b) => (1, Pixels::U16(b.into_raw())),
        D::ImageLumaA16(b) => (2, Pixels::U16(b.into_raw())),
        D::ImageRgb16(b) => (3, Pixels::U16(b.into_raw())),
        other if other.color().has_alpha() => (4, Pixels::U16(other.into_rgba16().into_raw())),
        other => (3, Pixels::U16(other.into_rgb16().into_raw())),
    };
    Ok(Decoded { width, height, channels, pixels })
}

/// Whether a JPEG file ends with its end-of-image marker (FF D9), past any zero padding. The
/// decoder fills the rows of a cut file with grey and reports nothing, so a third of a photo
/// would pass as a whole one; a cut file ends in the entropy-coded data, where FF is always
/// followed by 00 or a restart marker, never by D9.
fn jpeg_is_complete(bytes: &[u8]) -> bool {
    let end = bytes.iter().rposition(|&b| b != 0).map_or(0, |i| i + 1);
    bytes[..end].ends_with(&[0xff, 0xd9])
}

/// Writes an 8- or 16-bit image (1–4 channels) as PNG, atomically: to a temporary file beside
/// `path`, then renamed, so a failed write never leaves a half-written file.
pub fn write_png(path: &Path, width: u32, height: u32, channels: u32, pixels: &Pixels) -> Result<()> {
    use image::ExtendedColorType as C;
    let color = match (channels, pixels) {
        (1, Pixels::U8(_)) => C::L8,
        (2, Pixels::U8(_)) => C::La8,
        (3, Pixels::U8(_)) => C::Rgb8,
        (4, Pixels::U8(_)) => C::Rgba8,
        (1, Pixels::U16(_)) => C::L16,
        (2, Pixels::U16(_)) => C::La16,
        (3, Pixels::U16(_)) => C::Rgb16,
        (4, Pixels::U16(_)) => C::Rgba16,
        _ => return Err(Error::Value(format!("a PNG has 1 to 4 channels, got {channels}"))),
    };
    let bytes: Vec<u8> = match pixels {
        Pixels::U8(p) => p.clone(),
        // The encoder takes 16-bit samples in native byte order.
        Pixels::U16(p) => p.iter().flat_map(|v| v.to_ne_bytes()).collect(),
    };
    let expected =
        width as usize * height as usize * channels as usize * if matches!(pixels, Pixels::U8(_)) { 1 } else { 2 };
    if bytes.len() != expected {
        return Err(Error::Value(format!(
            "image data has {} bytes, expected {expected} for {width}×{height}×{channels}",
            bytes.len()
        )));
    }
    write_atomically(path, |file| {
        use image::ImageEncoder;
        let mut out = std::io::BufWriter::new(file);
        image::codecs::png::PngEncoder::new(&mut out).write_image(&bytes, width, height, color).map_err(
            |e| match e {
                image::ImageError::IoError(source) => Error::io(path)(source),
                e => Error::Format(format!("{}: could not write PNG ({e})", path.display())),
            },
        )?;
        std::io::Write::flush(&mut out).map_err(Error::io(path))
    })
}

/// Writes float32 RGBA pixels (row-major, top row first) as an OpenEXR file, atomically.
///
/// The channels are stored as 32-bit floats with lossless ZIP compression, so reading the file
/// back gives the same bits; infinities and NaNs are kept as they are.
pub fn write_exr(path: &Path, width: u32, height: u32, rgba: &[[f32; 4]]) -> Result<()> {
    let (w, h) = (width as usize, height as usize);
    if w == 0 || h == 0 {
        return Err(Error::Value(format!(
            "{}: an EXR image needs a positive size, got {width}×{height}",
            path.display()
        )));
    }
    if rgba.len() != w * h {
        return Err(Error::Value(format!(
            "rgba has {} pixels, expected {} for a {width}×{height} image",
            rgba.len(),
            w * h
        )));
    }
    use exr::prelude::{Encoding, Image, SpecificChannels, Vec2, WritableImage};
    let channels = SpecificChannels::rgba(|Vec2(x, y): Vec2<usize>| {
        let [r, g, b, a] = rgba[y * w + x];
        (r, g, b, a)
    });
    let image = Image::from_encoded_channels((w, h), Encoding::SMALL_LOSSLESS, channels);
    let mut bytes = std::io::Cursor::new(Vec::new());
    image
        .write()
        .to_buffered(&mut bytes)
        .map_err(|e| Error::Format(format!("{}: could not encode EXR ({e})", path.display())))?;
    write_atomically(path, |file| std::io::Write::write_all(file, bytes.get_ref()).map_err(Error::io(path)))
}

/// Reads the first RGB(A) layer of an OpenEXR file as float32 RGBA, row-major, top row first:
/// `(width, height, pixels)`. Half and uint samples are converted to float; a missing alpha
/// channel reads as 1.
pub fn read_exr(path: &Path) -> Result<(u32, u32, Vec<[f32; 4]>)> {
    decode_exr(std::fs::read(path).map_err(Error::io(path))?, &path.display().to_string())
}

/// [`read_exr`] of a file's bytes (fetched from a URL), `name` in the errors.
pub fn decode_exr(bytes: Vec<u8>, name: &str) -> Result<(u32, u32, Vec<[f32; 4]>)> {
    use exr::prelude::{ReadChannels, ReadLayers};
    check_exr_size(name, &bytes)?;
    let image = exr::prelude::read()
        .no_deep_data()
        .largest_resolution_level()
        .rgba_channels(
            |size, _| (size.width(), vec![[0.0, 0.0, 0.0, 1.0]; size.area()]),
            |(w, px): &mut (usize, Vec<[f32; 4]>), pos, (r, g, b, a): (f32, f32, f32, f32)| {
                px[pos.y() * *w + pos.x()] = [r, g, b, a];
            },
        )
        .first_valid_layer()
        .all_attributes()
        .from_buffered(std::io::Cursor::new(bytes))
        .map_err(|e| Error::Format(format!("{name}: not a readable OpenEXR RGB(A) image ({e})")))?;
    let size = image.layer_data.size;
    let (width, height) = (u32::try_from(size.width()), u32::try_from(size.height()));
    let (Ok(width), Ok(height)) = (width, height) else {
        return Err(Error::Format(format!("{name}: EXR image of {}×{} is too large", size.0, size.1)));
    };
    Ok((width, height, image.layer_data.channel_data.pixels.1))
}

/// The largest image side vdtex reads (a camera's, `vdtex.camera.MAX_SIZE`).
pub const MAX_SIDE: usize = 1 << 20;

/// Refuses an EXR whose header claims more pixels than can be held, before anything is
/// allocated for them: sides beyond [`MAX_SIDE`], or float RGBA pixels beyond
/// nine tenths of the memory available (a few mutated header bytes claimed 16 million columns,
/// and the decoder allocated 1.5 GB for an 8 × 6 file).
fn check_exr_size(name: &str, bytes: &[u8]) -> Result<()> {
    let meta = exr::meta::MetaData::read_from_buffered(std::io::Cursor::new(bytes), false)
        .map_err(|e| Error::Format(format!("{name}: not a readable OpenEXR RGB(A) image ({e})")))?;
    let max = MAX_SIDE;
    for h in &meta.headers {
        let (w, ht) = (h.layer_size.width(), h.layer_size.height());
        let need = (w as u128) * (ht as u128) * 16;
        let room = crate::memory::available().map_or(u128::MAX, |a| u128::from(a / 10 * 9));
        if w > max || ht > max || need > room {
            return Err(Error::Format(format!(
                "{name}: the EXR header claims {w}×{ht} pixels ({} as float RGBA), {}",
                crate::memory::human(u64::try_from(need).unwrap_or(u64::MAX)),
                if w > max || ht > max {
                    format!("beyond the largest side vdtex reads, {max}")
                } else {
                    "more than the memory available".to_string()
                }
            )));
        }
    }
    Ok(())
}

/// Float RGBA in [0, 1] → 8-bit RGBA: clipped to [0, 1], ×255, rounded; NaN gives 0.
pub fn to_rgba8(rgba: &[[f32; 4]]) -> Vec<u8> {
    use rayon::prelude::*;
    let mut out = vec![0u8; rgba.len() * 4];
    out.par_chunks_mut(4 * 4096).zip(rgba.par_chunks(4096)).for_each(|(o, p)| {
        for (o, p) in o.chunks_exact_mut(4).zip(p) {
            for c in 0..4 {
                // `as u8` saturates and maps NaN to 0.
                o[c] = (p[c].clamp(0.0, 1.0) * 255.0).round() as u8;
            }
        }
    });
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A fresh, empty folder for one test.
    fn scratch(name: &str) -> std::path::PathBuf {
        let dir = std::env::temp_dir().join(format!("vdtex-image-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    #[test]
    fn exr_round_trip_is_exact() {
        let dir = scratch("exr");
        let (w, h) = (7u32, 5u32);
        let mut px: Vec<[f32; 4]> = (0..w * h)
            .map(|i| {
                let f = i as f32;
                [f / 3.0, -f * 1e-7, f * 1234.567, 1.0 / (f + 0.3)]
            })
            .collect();
        px[3] = [f32::INFINITY, f32::NEG_INFINITY, f32::NAN, f32::MIN_POSITIVE / 4.0];
        let path = dir.join("a.exr");
        write_exr(&path, w, h, &px).unwrap();
        let (rw, rh, back) = read_exr(&path).unwrap();
        assert_eq!((rw, rh), (w, h));
        assert_eq!(back.len(), px.len());
        for (a, b) in px.iter().zip(&back) {
            for c in 0..4 {
                assert!(a[c].to_bits() == b[c].to_bits() || (a[c].is_nan() && b[c].is_nan()), "{a:?} vs {b:?}");
            }
        }
        // Only the file itself: no temporary left beside it.
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 1);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn exr_without_alpha_reads_alpha_one() {
        let dir = scratch("rgb");
        let path = dir.join("rgb.exr");
        exr::prelude::write_rgb_file(&path, 3, 2, |x, y| (x as f32, y as f32, 0.5f32)).unwrap();
        let (w, h, px) = read_exr(&path).unwrap();
        assert_eq!((w, h), (3, 2));
        assert_eq!(px[5], [2.0, 1.0, 0.5, 1.0]);
        assert!(px.iter().all(|p| p[3] == 1.0));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn an_exr_claiming_more_pixels_than_it_could_hold_is_refused_before_decoding() {
        let dir = scratch("exr-claim");
        let path = dir.join("claims.exr");
        write_exr(&path, 8, 6, &[[0.5; 4]; 48]).unwrap();
        let mut bytes = std::fs::read(&path).unwrap();
        // dataWindow (box2i: xMin, yMin, xMax, yMax) → 16,777,217 columns, as a fuzzed header had.
        let at = bytes.windows(17).position(|w| w == b"dataWindow\0box2i\0").unwrap() + 17 + 4;
        bytes[at + 8..at + 12].copy_from_slice(&(1i32 << 24).to_le_bytes());
        std::fs::write(&path, &bytes).unwrap();
        let e = read_exr(&path).unwrap_err().to_string();
        assert!(e.contains("claims.exr") && e.contains("claims 16777217×6 pixels"), "{e}");
    }

    #[test]
    fn exr_errors_name_the_file() {
        let dir = scratch("bad");
        let junk = dir.join("junk.exr");
        std::fs::write(&junk, b"v/1\x01 this is not an exr file").unwrap();
        let e = read_exr(&junk).unwrap_err();
        assert!(matches!(e, Error::Format(_)) && e.to_string().contains("junk.exr"), "{e}");
        let png = dir.join("p.png");
        write_png(&png, 1, 1, 1, &Pixels::U8(vec![7])).unwrap();
        assert!(matches!(read_exr(&png), Err(Error::Format(m)) if m.contains("p.png")));
        let missing = read_exr(&dir.join("missing.exr")).unwrap_err();
        assert!(matches!(&missing, Error::Io { source, .. } if source.kind() == std::io::ErrorKind::NotFound));

        let e = write_exr(&dir.join("x.exr"), 2, 2, &[[0.0; 4]; 3]).unwrap_err();
        assert!(matches!(&e, Error::Value(m) if m.contains("3 pixels, expected 4")), "{e}");
        assert!(matches!(write_exr(&dir.join("x.exr"), 0, 2, &[]), Err(Error::Value(_))));
        // A folder in the way of the rename: the error is reported, the temporary removed.
        std::fs::create_dir(dir.join("d.exr")).unwrap();
        assert!(write_exr(&dir.join("d.exr"), 1, 1, &[[1.0; 4]]).is_err());
        let mut left: Vec<_> = std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().file_name()).collect();
        left.sort();
        assert_eq!(left, ["d.exr", "junk.exr", "p.png"]);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn rgba8_clips_and_rounds() {
        let px = [[-1.0, 0.0, 0.5, 1.0], [2.0, f32::NAN, 0.1, f32::INFINITY], [0.998, 0.002, 1.0 / 255.0, 0.5 / 255.0]];
        assert_eq!(to_rgba8(&px), [0, 0, 128, 255, 255, 0, 26, 255, 254, 1, 1, 1]);
        let many = vec![[0.25f32; 4]; 10_000];
        assert!(to_rgba8(&many).iter().all(|&v| v == 64));
    }
}
