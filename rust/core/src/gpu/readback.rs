//! Copies a texture into host memory. Owns the 256-byte row padding wgpu requires, and hands the
//! mapped rows to a closure, so large id buffers are not copied again on the host.

use super::context::Gpu;
use crate::error::{Error, Result};

/// A reusable staging buffer for textures up to its size.
pub struct Staging {
    buffer: wgpu::Buffer,
}

impl Staging {
    pub fn new(gpu: &Gpu, bytes: u64) -> Staging {
        Staging {
            buffer: gpu.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("vdtex readback"),
                size: bytes,
                usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
                mapped_at_creation: false,
            }),
        }
    }

    /// Bytes a texture needs here: rows padded to 256 bytes.
    pub fn bytes_for(texture: &wgpu::Texture, bytes_per_texel: u32) -> u64 {
        padded_row(texture.width(), bytes_per_texel) as u64 * texture.height() as u64
    }

    pub fn size(&self) -> u64 {
        self.buffer.size()
    }
}

fn padded_row(width: u32, bytes_per_texel: u32) -> u32 {
    wgpu::util::align_to(width * bytes_per_texel, wgpu::COPY_BYTES_PER_ROW_ALIGNMENT)
}

/// Copies `texture` into `staging` and calls `f(bytes, padded_row_bytes)` on the mapped data.
pub fn read_texture_with<R>(
    gpu: &Gpu,
    texture: &wgpu::Texture,
    bytes_per_texel: u32,
    staging: &Staging,
    f: impl FnOnce(&[u8], usize) -> R,
) -> Result<R> {
    let (w, h) = (texture.width(), texture.height());
    let padded = padded_row(w, bytes_per_texel);
    let len = padded as u64 * h as u64;
    if staging.size() < len {
        return Err(Error::Gpu(format!("readback: staging buffer of {} bytes is smaller than {len}", staging.size())));
    }
    let mut enc = gpu.device.create_command_encoder(&Default::default());
    enc.copy_texture_to_buffer(
        texture.as_image_copy(),
        wgpu::TexelCopyBufferInfo {
            buffer: &staging.buffer,
            layout: wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(padded), rows_per_image: Some(h) },
        },
        wgpu::Extent3d { width: w, height: h, depth_or_array_layers: 1 },
    );
    gpu.submit_and_wait(enc.finish())?;
    let slice = staging.buffer.slice(..len);
    map(gpu, &slice, wgpu::MapMode::Read, "readback")?;
    let data = slice.get_mapped_range().map_err(|e| Error::Gpu(format!("readback: {e}")))?;
    let out = f(&data, padded as usize);
    drop(data);
    staging.buffer.unmap();
    Ok(out)
}

/// Maps `slice` for `mode` and waits until it is mapped; `what` names the step in errors.
pub fn map(gpu: &Gpu, slice: &wgpu::BufferSlice<'_>, mode: wgpu::MapMode, what: &str) -> Result<()> {
    let (tx, rx) = std::sync::mpsc::channel();
    slice.map_async(mode, move |r| {
        let _ = tx.send(r);
    });
    gpu.wait(None)?;
    rx.recv()
        .map_err(|_| Error::Gpu(format!("{what}: the map callback never ran")))?
        .map_err(|e| Error::Gpu(format!("{what}: {e}")))
}

/// Reads back a whole 2-D texture of `bytes_per_texel`, returning tightly packed rows.
pub fn read_texture(gpu: &Gpu, texture: &wgpu::Texture, bytes_per_texel: u32) -> Result<Vec<u8>> {
    let staging = Staging::new(gpu, Staging::bytes_for(texture, bytes_per_texel));
    let row = (texture.width() * bytes_per_texel) as usize;
    read_texture_with(gpu, texture, bytes_per_texel, &staging, |data, padded| {
        let mut out = Vec::with_capacity(row * texture.height() as usize);
        for y in 0..texture.height() as usize {
            out.extend_from_slice(&data[y * padded..y * padded + row]);
        }
        out
    })
}
