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
