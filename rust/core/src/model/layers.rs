//! Layers from the data (`layers="auto"`): the highest layer any view of a capture reaches, from
//! the cameras alone (before anything is rasterised), capped by memory.

use crate::error::{Error, Result};
use crate::geometry::atlas::{Atlas, default_texels_per_cell_at};
use crate::geometry::camera::Camera;
use crate::geometry::cells::MAX_LAYERS;
use crate::geometry::lod::Lod;
use crate::geometry::surface::Surface;
use crate::memory::{available, human};
use crate::pyramid::dependent_bytes_per_cell;
use crate::settings::{HemisphereSize, Settings};
use crate::texture::recon::camera_depth_to;
use rayon::prelude::*;

/// The layers chosen for a capture and why.
#[derive(Clone, Debug, PartialEq)]
pub struct LayerChoice {
    pub layers: u32,
    /// The highest layer with hemisphere arrays: the one given, or [`auto_dependent_layers`].
    pub dependent_layers: u32,
    /// Each camera's depth (its views' would be the same within a quarter layer), unclamped.
    pub depths: Vec<f64>,
    pub reason: String,
}

/// Bytes of a stored independent cell with what refills keep of it, as the build estimate counts.
const STORED: u64 = 46;

/// `dependent_layers="auto"` keeps hemisphere arrays this many layers coarser than the shallowest
/// view's depth: cells of a few pixels, so each view's colour there averages enough pixels that
/// neighbouring directions differ by their appearance, not by sampling noise (benches/README.md,
/// "Held-out scores").
pub const DEPENDENT_LAYERS_BELOW_DEPTH: u32 = 1;

/// `dependent_layers="auto"`: ⌊min depth⌋ − [`DEPENDENT_LAYERS_BELOW_DEPTH`], at least 0.
pub fn auto_dependent_layers(depths: &[f64]) -> u32 {
    let shallowest = depths.iter().cloned().fold(f64::INFINITY, f64::min);
    if !shallowest.is_finite() {
        return 0;
    }
    (shallowest.max(0.0).floor() as u32).saturating_sub(DEPENDENT_LAYERS_BELOW_DEPTH)
}

/// Views' shares below this at the layer above their depth are not worth a layer.
const SHARE_WORTH_A_LAYER: f64 = 0.25;

/// The highest layer views of `cameras` reach: ⌈max depth + lod_bias − 0.25⌉ (views fill the
/// independent pyramid that far, no finer than the atlas's texels — `texels_per_cell`, or the
/// default atlas's — where that is shallower than the bias takes them, see [`crate::geometry::lod`];
/// dependent data stays at the depth itself; a layer that would get
/// less than a quarter of the deepest view is left out), at least 1, at most [`MAX_LAYERS`],
/// lowered while the pyramids could take more than half the memory available (or than
/// `memory_limit`) next to the views' caches: every cell of the layer-0 cells some camera faces
/// at the top layer (flood fill reaches them), and below it those or two per id pixel, whichever
/// is fewer. `surface` is the mesh at any L.
pub fn auto_layers(
    surface: &Surface,
    cameras: &[Camera],
    settings: &Settings,
    dependent: bool,
    keep_raster: bool,
) -> Result<LayerChoice> {
    let Settings { supersample, lod_bias, texels_per_cell, dependent_layers, memory_limit, .. } = *settings;
    let hemisphere = match settings.hemisphere {
        HemisphereSize::Fixed(n) => n,
        HemisphereSize::Auto => crate::directions::hemisphere::DEFAULT_SIZE, // what "auto" picks without views
    };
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
    let t = texels_per_cell.unwrap_or_else(|| default_texels_per_cell_at(surface.num_base_cells(), MAX_LAYERS));
    let reach = deepest + Lod::new(lod_bias as f64, t).fill_bias_at(deepest);
    let want = ((reach - SHARE_WORTH_A_LAYER).ceil() as i64).clamp(1, MAX_LAYERS as i64) as u32;
    let s2 = (supersample * supersample) as u64;
    let id_pixels: u64 = cameras.iter().map(|c| c.size().0 as u64 * c.size().1 as u64 * s2).sum();
    // Views that keep their rasters hold them all; streamed ones (DESIGN.md §3) two at a time,
    // each twice while it is sorted.
    let largest = cameras.iter().map(|c| c.size().0 as u64 * c.size().1 as u64 * s2).max().unwrap_or(0);
    let caches = if keep_raster { id_pixels * 8 } else { 2 * largest * 16 };
    let budget = memory_limit.or_else(|| available().map(|a| a / 2));
    let base = faced_base_cells(surface, cameras);
    let cells = |k: u32| (base << (2 * k)).min(2 * id_pixels);
    // The independent pyramid: its top layer flood-filled within the faced layer-0 cells.
    let independent =
        |l: u32| -> u64 { caches + (0..l).map(|k| cells(k) * STORED).sum::<u64>() + (base << (2 * l)) * STORED };
    let mut layers = want;
    while layers > 1 && budget.is_some_and(|b| independent(layers) > b) {
        layers -= 1;
    }
    // The hemisphere arrays: per cell the share of the n × n elements the cameras' directions
    // (and one spacing around them) cover, up to the disk.
    let per_dep = dependent_bytes_per_cell(hemisphere) as u64
        + ((hemisphere * hemisphere) as f64 * covered_share(surface, cameras)) as u64 * 8;
    let arrays = |top: u32| -> u64 { (0..=top).map(|k| cells(k) * per_dep).sum() };
    let asked = dependent_layers.is_some();
    let mut dep_top = dependent_layers.unwrap_or_else(|| auto_dependent_layers(&depths)).min(layers);
    let dep_want = dep_top;
    if dependent && !asked {
        let left = budget.map(|b| b.saturating_sub(independent(layers)));
        while dep_top > 0 && left.is_some_and(|b| arrays(dep_top) > b) {
            dep_top -= 1;
        }
    }
    let mut reason = format!(
        "layers 0..{layers}: the deepest view reaches depth {deepest:.2}; with lod_bias {lod_bias} (up to the atlas's \
         {t} texels a cell) views fill layers up to {reach:.2}, which needs L = {want}"
    );
    if layers < want {
        reason.push_str(&format!(
            "; capped at {layers} by memory (L = {want} could need {}, {} allowed)",
            human(independent(want)),
            human(budget.unwrap_or(0))
        ));
    }
    if dependent && dep_top < dep_want {
        reason.push_str(&format!(
            "; hemisphere arrays capped at layer {dep_top} by memory (layer {dep_want} could need {})",
            human(arrays(dep_want))
        ));
    }
    Ok(LayerChoice { layers, dependent_layers: dep_top, depths, reason })
}

/// The share of an n × n hemisphere array that the cameras' directions cover: a cap from their
/// mean direction out to the farthest one plus one spacing, mapped to the disk (radius
/// tan(θ/2)), over the square; π/4 (the disk) at most.
pub(super) fn covered_share(surface: &Surface, cameras: &[Camera]) -> f64 {
    let (lo, hi) = surface
        .positions()
        .iter()
        .fold((glam::Vec3::splat(f32::MAX), glam::Vec3::splat(f32::MIN)), |(lo, hi), p| (lo.min(*p), hi.max(*p)));
    let centre = (0.5 * (lo + hi)).as_dvec3();
    let dirs: Vec<glam::DVec3> = cameras.iter().map(|c| (c.position() - centre).normalize_or_zero()).collect();
    let mean = dirs.iter().copied().sum::<glam::DVec3>().normalize_or_zero();
    if mean == glam::DVec3::ZERO {
        return std::f64::consts::FRAC_PI_4;
    }
    let spread = dirs.iter().map(|d| d.angle_between(mean)).fold(0.0f64, f64::max);
    let spacing = super::spacing(&cameras.iter().map(|c| c.position()).collect::<Vec<_>>(), centre) as f64;
    let r = ((spread + spacing).min(std::f64::consts::PI * 0.999) / 2.0).tan();
    (std::f64::consts::FRAC_PI_4 * r * r).min(std::f64::consts::FRAC_PI_4)
}

/// Layer-0 cells that some camera faces with its centre inside the image (occlusion ignored:
/// a bound on what the views can see).
fn faced_base_cells(surface: &Surface, cameras: &[Camera]) -> u64 {
    let centre = glam::Vec2::splat(0.5);
    (0..surface.num_base_cells() as u32)
        .into_par_iter()
        .filter(|&c| {
            let p = surface.point(c, centre).as_dvec3();
            let (n, _) = surface.frame(c, centre);
            cameras.iter().any(|cam| {
                let (px, z) = cam.project(p);
                let (w, h) = cam.size();
                z > 0.0
                    && n.as_dvec3().dot(cam.position() - p) > 0.0
                    && (0.0..=w as f64).contains(&px.x)
                    && (0.0..=h as f64).contains(&px.y)
            })
        })
        .count() as u64
}
