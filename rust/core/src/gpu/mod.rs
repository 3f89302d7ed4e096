//! Everything that talks to the GPU through wgpu: one process-wide context, the id rasteriser, the
//! textured renderer and the readback helper.

pub mod context;
pub mod raster;
pub mod readback;
pub mod render;

pub use context::{Gpu, GpuInfo, gpu};
pub use raster::{GpuMesh, Ids, Output, Raster, Tile, decode_compact, rasterize, rasterize_tiles};
