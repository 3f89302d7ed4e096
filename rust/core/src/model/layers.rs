//! Layers from the data (`layers="auto"`): the highest layer any view of a capture reaches, from
//! the cameras alone (before anything is rasterised), capped by memory.

use crate::atlas::Atlas;
use crate::camera::Camera;
use crate::cells::MAX_LAYERS;
use crate::error::{Error, Result};
use crate::memory::{available, human};
use crate::pyramid::dependent_bytes_per_cell;
use crate::recon::camera_depth_to;
use crate::surface::Surface;
use rayon::prelude::*;

/// The layers chosen for a capture and why.
#[derive(Clone, Debug, PartialEq)]
pub struct LayerChoice {
    pub layers: u32,
    /// Each camera's depth (its views' would be the same within a quarter layer), unclamped.
    pub depths: Vec<f64>,
    pub reason: String,
}

/// Bytes of a stored independent cell with what refills keep of it, as the build estimate counts.
const STORED: u64 = 46;

/// The highest layer views of `cameras` reach: ⌈max depth + lod_bias⌉ (views fill the independent
/// pyramid that far; dependent data stays at the depth itself), at least 1, at most
/// [`MAX_LAYERS`], lowered while the worst case of the pyramids (every cell of the layer-0 cells,
/// or three per id pixel, whichever is fewer) would take more than half the memory available
/// (or than `memory_limit`) next to the views' caches. `surface` is the mesh at any L.
pub fn auto_layers(
    surface: &Surface,
    cameras: &[Camera],
    supersample: u32,
    lod_bias: f32,
    hemisphere: u32,
    dependent: bool,
    memory_limit: Option<u64>,
) -> Result<LayerChoice> {
    if cameras.is_empty() {
        return Err(Error::Value("layers=\"auto\" needs at least one camera".into()));
    }
    // A small atlas: its texels sample the surface for the depth estimate.
    let atlas = Atlas::new(surface, Some(4))?;
    let geometry = atlas.geometry(surface, false);
    let depths: Vec<f64> = cameras
        .par_iter()
        .map(|c| camera_depth_to(&atlas, surface, &geometry, c, supersample, MAX_LAYERS).unwrap_or(0.0))
        .collect();
    let deepest = depths.iter().cloned().fold(0.0f64, f64::max);
    let want = ((deepest + lod_bias as f64).ceil() as i64).clamp(1, MAX_LAYERS as i64) as u32;
    let s2 = (supersample * supersample) as u64;
    let id_pixels: u64 = cameras.iter().map(|c| c.size().0 as u64 * c.size().1 as u64 * s2).sum();
    let caches = id_pixels * 8;
    let budget = memory_limit.or_else(|| available().map(|a| a / 2));
    let base = surface.num_base_cells() as u64;
    let dep_top = deepest.ceil().max(0.0) as u32;
    let per_dep = dependent_bytes_per_cell(hemisphere) as u64
        + ((hemisphere * hemisphere) as f64 * std::f64::consts::FRAC_PI_4) as u64 * 8;
    let worst = |l: u32| -> u64 {
        let cells = |k: u32| (base << (2 * k)).min(3 * id_pixels);
        let ind: u64 = (0..=l).map(|k| cells(k) * STORED).sum();
        let dep: u64 = if dependent { (0..=l.min(dep_top)).map(|k| cells(k) * per_dep).sum() } else { 0 };
        caches + ind + dep
    };
    let mut layers = want;
    while layers > 1 && budget.is_some_and(|b| worst(layers) > b) {
        layers -= 1;
    }
    let mut reason = format!(
        "layers 0..{layers}: the deepest view reaches depth {deepest:.2}; with lod_bias {lod_bias} views fill layers up \
         to {:.2}, rounded up to {want}",
        deepest + lod_bias as f64
    );
    if layers < want {
        reason.push_str(&format!(
            "; capped at {layers} by memory (L = {want} could need {}, {} allowed)",
            human(worst(want)),
            human(budget.unwrap_or(0))
        ));
    }
    Ok(LayerChoice { layers, depths, reason })
}
