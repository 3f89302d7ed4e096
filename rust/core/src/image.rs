//! Reading images (PNG, JPEG) through the `image` crate, keeping their bit depth.

use crate::error::{Error, Result};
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
    let bytes = std::fs::read(path).map_err(|e| Error::Io { path: path.to_path_buf(), source: e })?;
    let img = image::ImageReader::new(std::io::Cursor::new(bytes))
        .with_guessed_format()
        .map_err(|e| Error::Format(format!("{}: {e}", path.display())))?
        .decode()
        .map_err(|e| Error::Format(format!("{}: not a readable PNG or JPEG image ({e})", path.display())))?;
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
    write_atomically(path, |tmp| {
        image::save_buffer_with_format(tmp, &bytes, width, height, color, image::ImageFormat::Png)
            .map_err(|e| Error::Format(format!("{}: could not write PNG ({e})", path.display())))
    })
}

/// Runs `write` on a temporary path in the target's folder and renames it over `path`.
pub fn write_atomically(path: &Path, write: impl FnOnce(&Path) -> Result<()>) -> Result<()> {
    let name = path.file_name().ok_or_else(|| Error::Value(format!("{}: not a file path", path.display())))?;
    let tmp = path.with_file_name(format!(".{}.tmp-{}", name.to_string_lossy(), std::process::id()));
    let out = write(&tmp)
        .and_then(|()| std::fs::rename(&tmp, path).map_err(|e| Error::Io { path: path.to_path_buf(), source: e }));
    if out.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    out
}
