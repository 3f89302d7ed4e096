//! Everything that talks to the GPU through wgpu: one process-wide context, the id rasteriser, the
//! textured renderer and the readback helper.

pub mod context;
pub mod raster;
pub mod readback;
pub mod render;

pub use context::{Gpu, GpuInfo, gpu};
pub use raster::{GpuMesh, Ids, Output, Raster, Tile, decode_compact, rasterize, rasterize_tiles};

/// The depth buffer's format, shared by the rasteriser and the renderer.
pub(crate) const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;

/// The depth test of both pipelines: reversed z (depth = near / z), so larger is closer and
/// depth is precise at every distance.
pub(crate) fn reversed_z_depth() -> wgpu::DepthStencilState {
    wgpu::DepthStencilState {
        format: DEPTH_FORMAT,
        depth_write_enabled: Some(true),
        depth_compare: Some(wgpu::CompareFunction::Greater),
        stencil: Default::default(),
        bias: Default::default(),
    }
}

/// A 2-D texture of one mip level and sample.
pub(crate) fn texture_2d(
    device: &wgpu::Device,
    label: &str,
    (width, height): (u32, u32),
    format: wgpu::TextureFormat,
    usage: wgpu::TextureUsages,
) -> wgpu::Texture {
    device.create_texture(&wgpu::TextureDescriptor {
        label: Some(label),
        size: wgpu::Extent3d { width, height, depth_or_array_layers: 1 },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format,
        usage,
        view_formats: &[],
    })
}
