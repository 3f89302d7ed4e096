//! What a released view keeps, as bytes (DESIGN.md §4, "A distributed build"): a worker that
//! rasterised a photo sends it to the client, which makes the view from it and its camera
//! without rasterising it; the workers of later passes make the same view again from it.

use super::stream::{ImageSource, Released, fingerprint};
use super::{Image, Pixels, View, ViewKind};
use crate::error::{Error, Result};
use crate::files::persist::{Decoder, Encoder};
use crate::geometry::camera::Camera;
use crate::geometry::surface::Surface;
use crate::gpu::GpuMesh;
use std::io;
use std::sync::Arc;

/// A view without its raster: its depth, the cells it sees and what checks its image.
#[derive(Clone, Debug, PartialEq)]
pub struct Summary {
    pub layers: u32,
    pub pixel_bits: u32,
    pub depth: f64,
    pub mean_z: f64,
    pub fingerprint: u64,
    pub num_samples: u64,
    pub base_cells: Vec<u32>,
    pub cells_at: Vec<u64>,
}

impl Summary {
    pub fn write(&self, e: &mut Encoder<'_>) -> io::Result<()> {
        e.u32(self.layers)?;
        e.u32(self.pixel_bits)?;
        e.f64(self.depth)?;
        e.f64(self.mean_z)?;
        e.u64(self.fingerprint)?;
        e.u64(self.num_samples)?;
        e.vec(&self.base_cells)?;
        e.vec(&self.cells_at)
    }

    pub fn read(d: &mut Decoder<'_>) -> Result<Summary> {
        let s = Summary {
            layers: d.u32("summary layers")?,
            pixel_bits: d.u32("summary pixel bits")?,
            depth: d.f64("summary depth")?,
            mean_z: d.f64("summary mean z")?,
            fingerprint: d.u64("summary fingerprint")?,
            num_samples: d.u64("summary samples")?,
            base_cells: d.vec("summary base cells")?,
            cells_at: d.vec("summary cells per layer")?,
        };
        if s.cells_at.len() != s.layers as usize + 1 || s.pixel_bits > 64 {
            return Err(d.corrupt(format!(
                "a view summary of {} layers counts cells at {} layers, pixel bits {}",
                s.layers,
                s.cells_at.len(),
                s.pixel_bits
            )));
        }
        Ok(s)
    }
}

impl View {
    /// What the view keeps once released (made from its raster when it still has it).
    pub fn summary(&self) -> Summary {
        let (fp, num_samples, base_cells, cells_at) = match &self.released {
            Some(r) => (r.fingerprint, r.num_samples, r.base_cells.clone(), r.cells_at.clone()),
            None => (
                fingerprint(&self.image),
                self.samples.len(),
                self.base_cells(),
                (0..=self.layers).map(|k| self.cells_at(k)).collect(),
            ),
        };
        Summary {
            layers: self.layers,
            pixel_bits: self.pixel_bits,
            depth: self.depth,
            mean_z: self.mean_z,
            fingerprint: fp,
            num_samples: num_samples as u64,
            base_cells,
            cells_at: cells_at.into_iter().map(|c| c as u64).collect(),
        }
    }

    /// A released view made from its summary (a view of `surface`, rasterised elsewhere), its
    /// image coming back from `source`.
    pub fn from_summary(
        summary: Summary,
        camera: Camera,
        kind: ViewKind,
        supersample: u32,
        source: Arc<dyn ImageSource>,
        surface: Arc<Surface>,
        mesh: Arc<GpuMesh>,
    ) -> Result<View> {
        if summary.layers != surface.layers() {
            return Err(Error::Value(format!(
                "{}: its view was made on a surface of {} layers, not {}",
                source.name(),
                summary.layers,
                surface.layers()
            )));
        }
        if summary.base_cells.iter().any(|&c| c as usize >= surface.num_base_cells()) {
            return Err(Error::Value(format!("{}: its view sees cells the surface does not have", source.name())));
        }
        Ok(View {
            camera,
            kind,
            supersample,
            layers: summary.layers,
            samples: Vec::new(),
            pixel_bits: summary.pixel_bits,
            depth: summary.depth,
            mean_z: summary.mean_z,
            generation: 0,
            image: Image { width: 0, height: 0, pixels: Pixels::U8(Vec::new()) },
            hits: Vec::new(),
            gain: [1.0; 3],
            trust: Vec::new(),
            rejected: None,
            distrusted: std::sync::atomic::AtomicU64::new(0),
            released: Some(Box::new(Released {
                source,
                surface,
                mesh,
                fingerprint: summary.fingerprint,
                num_samples: summary.num_samples as usize,
                base_cells: summary.base_cells,
                cells_at: summary.cells_at.into_iter().map(|c| c as usize).collect(),
            })),
        })
    }
}
