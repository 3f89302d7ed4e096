//! vdtex-core: view-dependent texture maps after Grimm & Kowalski, *Creating View-dependent
//! Texture Maps* (WUCS-2002-9). Pure Rust; the Python bindings live in `rust/python`.
//!
//! Data flow (DESIGN.md §1): [`mesh::Mesh`] → [`surface::Surface`] (layer-0 quad cells) →
//! [`view::View`] (camera + image, rasterised on the GPU into per-cell samples) → pyramids →
//! texture atlas → render.

pub mod atlas;
pub mod blend;
pub mod camera;
pub mod cells;
pub mod cull;
pub mod error;
pub mod export;
pub mod fade;
pub mod gpu;
pub mod hemisphere;
pub mod image;
pub mod lod;
pub mod memory;
pub mod mesh;
pub mod model;
pub mod partition;
pub mod persist;
pub mod pyramid;
pub mod recon;
pub mod safe_write;
pub mod surface;
pub mod threads;
pub mod view;

pub use camera::Camera;
pub use error::{Error, Result};
pub use mesh::{Mesh, MeshReport};
pub use surface::Surface;
pub use view::{View, ViewKind};
