//! vdtex-core: view-dependent texture maps after Grimm & Kowalski, *Creating View-dependent
//! Texture Maps* (WUCS-2002-9). Pure Rust; the Python bindings live in `rust/python`.
//!
//! Data flow (DESIGN.md §1): [`geometry::mesh::Mesh`] → [`geometry::surface::Surface`] (layer-0 quad cells) →
//! [`view::View`] (camera + image, rasterised on the GPU into per-cell samples) → pyramids →
//! texture atlas → render.

pub mod directions;
pub mod error;
pub mod exposure;
pub mod files;
pub mod geometry;
pub mod gpu;
pub mod memory;
pub mod model;
pub mod names;
pub mod outliers;
pub mod pyramid;
pub mod settings;
pub mod texture;
pub mod threads;
pub mod view;

pub use error::{Error, Result};
pub use geometry::camera::Camera;
pub use geometry::mesh::{Mesh, MeshReport};
pub use geometry::surface::Surface;
pub use view::{View, ViewKind};
