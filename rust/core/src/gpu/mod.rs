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
