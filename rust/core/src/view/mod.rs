//! A view: camera + RGBA image (alpha = mask) + kind, rasterised once into the per-view cache of
//! DESIGN.md §3: the covered id pixels sorted by their finest-layer cell key, each with the image
//! pixel under it. Every layer's cells are contiguous runs of that array, so cell colours at any
//! layer, the view's depth and a re-imaged view's colours all come from it without rasterising again.

use crate::error::{Error, Result};
use crate::geometry::camera::Camera;
use crate::geometry::cells;
use crate::geometry::surface::Surface;
use crate::gpu::raster::{DEFAULT_MAX_TILE, decode_compact};
use crate::gpu::{GpuMesh, rasterize_tiles};
use crate::gpu::{Ids, Output};
use rayon::prelude::*;

mod sort;
mod stream;
mod summary;
pub mod trust;
pub use stream::{ImageSource, Restored, fingerprint, for_each_restored, map_restored, visit_restored};
pub use summary::Summary;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ViewKind {
    /// Contributes to the view-independent colour pyramid.
    Independent,
    /// Contributes to the view-dependent hemisphere pyramid.
    Dependent,
    /// Both: a photo of a capture is a dependent view that also feeds the view-independent base
    /// coat (DESIGN.md §4, "Captures").
    Both,
}

impl crate::names::Named for ViewKind {
    const PARAMETER: &'static str = "kind";
    const NAMES: &'static [(&'static str, ViewKind)] =
        &[("independent", ViewKind::Independent), ("dependent", ViewKind::Dependent), ("both", ViewKind::Both)];
}

impl ViewKind {
    /// Whether the view feeds the independent pyramid.
    pub fn independent(self) -> bool {
        matches!(self, ViewKind::Independent | ViewKind::Both)
    }
    /// Whether the view feeds the dependent pyramid.
    pub fn dependent(self) -> bool {
        matches!(self, ViewKind::Dependent | ViewKind::Both)
    }
}

/// An RGBA image, row-major, top row first; alpha is the mask. 8-bit images stay 8-bit (a
/// quarter of the memory, and the per-sample gathers stay in cache); anything else is f32 in
/// [0, 1].
#[derive(Clone, Debug, PartialEq)]
pub struct Image {
    pub width: u32,
    pub height: u32,
    pub pixels: Pixels,
}

#[derive(Clone, Debug, PartialEq)]
pub enum Pixels {
    U8(Vec<[u8; 4]>),
    F32(Vec<[f32; 4]>),
}

impl Image {
    pub fn new(width: u32, height: u32, rgba: Vec<[f32; 4]>) -> Result<Image> {
        check_len(rgba.len(), width, height)?;
        if let Some(i) = rgba.iter().position(|p| p.iter().any(|c| !c.is_finite())) {
            return Err(Error::Value(format!(
                "image pixel ({}, {}) is not finite; expected finite colours",
                i % width as usize,
                i / width as usize
            )));
        }
        Ok(Image { width, height, pixels: Pixels::F32(rgba) })
    }

    pub fn from_u8(width: u32, height: u32, rgba: Vec<[u8; 4]>) -> Result<Image> {
        check_len(rgba.len(), width, height)?;
        Ok(Image { width, height, pixels: Pixels::U8(rgba) })
    }

    /// Pixel `i` as RGBA in [0, 1].
    #[inline]
    pub fn rgba(&self, i: usize) -> [f32; 4] {
        match &self.pixels {
            Pixels::U8(p) => p[i].map(|c| c as f32 * (1.0 / 255.0)),
            Pixels::F32(p) => p[i],
        }
    }

    pub fn len(&self) -> usize {
        self.width as usize * self.height as usize
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

fn check_len(n: usize, width: u32, height: u32) -> Result<()> {
    if n != width as usize * height as usize {
        return Err(Error::Value(format!("image data has {n} pixels, expected {width}×{height}")));
    }
    Ok(())
}

/// Per-cell colours a view sees at one layer (only cells with at least one id pixel).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CellColors {
    /// Cell keys at the layer, ascending.
    pub keys: Vec<u64>,
    /// Σ α·rgb / Σ α per cell (0 where Σ α = 0).
    pub rgb: Vec<[f32; 3]>,
    /// Mean alpha of the cell's id pixels (each pixel's alpha over its coverage by the surface,
    /// at most 1): the masked fraction of the cell this view sees.
    pub mask: Vec<f32>,
}

pub struct View {
    camera: Camera,
    kind: ViewKind,
    supersample: u32,
    layers: u32,
    /// One u64 per covered id pixel, `key << pixel_bits | pixel`: its finest-layer cell key and
    /// the image pixel (y·W + x) under it, sorted (so by key). 8 bytes per id pixel.
    samples: Vec<u64>,
    pixel_bits: u32,
    depth: f64,
    /// Mean camera z of what the view sees.
    mean_z: f64,
    /// Incremented by every `set_image`, so a model knows which views to redo.
    generation: u64,
    image: Image,
    /// Per image pixel, how many of its id pixels hit the surface: a pixel's alpha over its
    /// coverage is its mask, so a photo's antialiased silhouette (alpha = coverage) masks
    /// nothing out — the id pixels already say which parts of the pixel hit the surface.
    hits: Vec<u8>,
    /// Per channel, what the view's colours are multiplied by as the model reads them: its
    /// photometric correction (`exposure="auto"`, [`crate::exposure`]); 1 otherwise.
    gain: [f32; 3],
    /// Per image pixel, how much the model trusts it, of 255 (`outliers="reject"`,
    /// [`crate::outliers`]): its alpha is scaled by it. Empty: every pixel trusted.
    trust: Vec<u8>,
    /// The cells its trust map comes from ([`View::set_rejected`]); a released view keeps these
    /// and makes its map again with its raster.
    rejected: Option<trust::Rejected>,
    /// The share of the pixels it sees that its trust map counts less than fully (f64 bits: a
    /// released view learns it when it is restored).
    distrusted: std::sync::atomic::AtomicU64,
    /// Set once the raster is released ([`View::release`]): the id pixels, hits and image are
    /// then empty, and what the view needs of them is kept here or made again.
    released: Option<Box<stream::Released>>,
}

/// [`View::hits`] from the samples.
fn hits_of(samples: &[u64], pixel_bits: u32, num_pixels: usize) -> Vec<u8> {
    let mut hits = vec![0u8; num_pixels];
    let mask = (1u64 << pixel_bits) - 1;
    for s in samples {
        hits[(s & mask) as usize] += 1;
    }
    hits
}

impl View {
    /// Rasterises `surface` (uploaded as `mesh`) from `camera` at `supersample`× and builds the
    /// cache. The image must have the camera's size.
    pub fn new(
        surface: &Surface,
        mesh: &GpuMesh,
        camera: Camera,
        image: Image,
        kind: ViewKind,
        supersample: u32,
    ) -> Result<View> {
        check_size(&camera, &image)?;
        let layers = surface.layers();
        let (w, s) = (camera.size().0, supersample);
        let num_pixels = camera.size().0 as u64 * camera.size().1 as u64;
        let pixel_bits = 64 - num_pixels.saturating_sub(1).leading_zeros();
        let key_bits = 64 - surface.num_cells(layers).saturating_sub(1).leading_zeros();
        if key_bits + pixel_bits > 64 {
            return Err(Error::Value(format!(
                "{} cells at layer {layers} and {num_pixels} image pixels need {} bits per sample, more than 64; \
                 use fewer layers or smaller images",
                surface.num_cells(layers),
                key_bits + pixel_bits
            )));
        }
        // Per tile, its rows in a few pieces decoded in parallel; the pieces are sorted together.
        let mut pieces: Vec<Vec<u64>> = Vec::new();
        rasterize_tiles(mesh, &camera, s, DEFAULT_MAX_TILE, Output::Compact, |t| {
            let rows: Vec<Ids<'_>> = (0..t.height).map(|y| t.row(y)).collect::<Result<_>>()?;
            let per = rows.len().div_ceil(4 * rayon::current_num_threads()).max(1);
            let part: Vec<Vec<u64>> = rows
                .par_chunks(per)
                .enumerate()
                .map(|(c, rows)| {
                    let mut out = Vec::new();
                    for (i, row) in rows.iter().enumerate() {
                        let Ids::Compact(row) = *row else { unreachable!("compact output") };
                        let yy = t.y0 + (c * per + i) as u32;
                        out.extend(row.iter().enumerate().filter_map(|(x, &id)| {
                            let (c, u, v) = decode_compact(id)?;
                            let xx = t.x0 + x as u32;
                            let pixel = ((yy / s) * w + xx / s) as u64;
                            Some((cells::key_at(c, u, v, layers) << pixel_bits) | pixel)
                        }));
                    }
                    out
                })
                .collect();
            pieces.extend(part);
            Ok(())
        })?;
        // Equal samples (id pixels of one image pixel in one cell) are interchangeable, so the
        // order is deterministic.
        let samples = sort::sorted(pieces, pixel_bits + 2 * layers, surface.num_base_cells());
        let depth = depth_of(&samples, pixel_bits, layers, supersample);
        let mean_z = mean_depth(surface, &camera, &samples, pixel_bits + 2 * layers);
        let hits = hits_of(&samples, pixel_bits, image.len());
        Ok(View {
            camera,
            kind,
            supersample,
            layers,
            samples,
            pixel_bits,
            depth,
            mean_z,
            generation: 0,
            image,
            hits,
            gain: [1.0; 3],
            trust: Vec::new(),
            rejected: None,
            distrusted: std::sync::atomic::AtomicU64::new(0),
            released: None,
        })
    }

    pub fn camera(&self) -> &Camera {
        &self.camera
    }
    pub fn kind(&self) -> ViewKind {
        self.kind
    }
    pub fn supersample(&self) -> u32 {
        self.supersample
    }
    pub fn generation(&self) -> u64 {
        self.generation
    }
    /// The image the view keeps; empty for a released view (see [`View::source_image`]).
    pub fn image(&self) -> &Image {
        &self.image
    }
    /// Number of covered id pixels.
    pub fn num_samples(&self) -> usize {
        self.released_summary().map_or(self.samples.len(), |s| s.0)
    }
    /// The layer whose cells each cover one image pixel (DESIGN.md §3), in [0, L].
    pub fn depth(&self) -> f64 {
        self.depth
    }
    /// The two layers the view contributes to, (i, i + 1) with i = ⌊d⌋, kept within 0..=L:
    /// a view at d = L gives (L − 1, L) with all its weight on L.
    pub fn bracketing_layers(&self) -> (u32, u32) {
        self.bracketing_layers_at(0.0)
    }

    /// [`View::bracketing_layers`] for the depth shifted by `bias` layers (the model's level-of-
    /// detail bias: views fill layers finer than their depth), clamped to [0, L].
    pub fn bracketing_layers_at(&self, bias: f64) -> (u32, u32) {
        if self.layers == 0 {
            return (0, 0);
        }
        let d = (self.depth + bias).clamp(0.0, self.layers as f64);
        let i = (d.floor() as u32).min(self.layers - 1);
        (i, i + 1)
    }

    /// Depth shares (§5, with the report's erratum): weight 1 − f to layer i and f to layer
    /// i + 1, where (i, i + 1) are the bracketing layers and f = d − i. An integer depth gives
    /// all its weight to one layer.
    pub fn depth_weights(&self) -> [(u32, f32); 2] {
        self.depth_weights_at(0.0)
    }

    /// [`View::depth_weights`] for the depth shifted by `bias` layers (clamped to [0, L]).
    pub fn depth_weights_at(&self, bias: f64) -> [(u32, f32); 2] {
        let (i, j) = self.bracketing_layers_at(bias);
        let d = (self.depth + bias).clamp(0.0, self.layers as f64);
        let f = (d - i as f64).clamp(0.0, 1.0) as f32;
        if i == j { [(i, 1.0), (j, 0.0)] } else { [(i, 1.0 - f), (j, f)] }
    }

    /// The point the view looks at: on its optical axis at the mean depth of what it sees
    /// (the centre of the extreme points' sphere, DESIGN.md §4).
    pub fn at_point(&self) -> glam::DVec3 {
        let axis = self.camera.rotation().transpose() * glam::DVec3::Z;
        self.camera.position() + self.mean_z * axis
    }

    /// Replaces the image (painting): colours are recomputed from the cache, without rasterising.
    pub fn set_image(&mut self, image: Image) -> Result<()> {
        check_size(&self.camera, &image)?;
        if let Some(image) = self.replace_released_image(image) {
            self.image = image;
        }
        self.generation += 1;
        Ok(())
    }

    /// The per-channel gain its colours are read with ([`View::set_gain`]).
    pub fn gain(&self) -> [f32; 3] {
        self.gain
    }

    /// Reads the view's colours multiplied by `gain` from now on (a photo's exposure and white
    /// balance corrected); a model redoes the view at its next build when the gain changed.
    pub fn set_gain(&mut self, gain: [f32; 3]) -> Result<()> {
        if gain.iter().any(|g| !g.is_finite() || *g <= 0.0) {
            return Err(Error::Value(format!("gain must be three positive finite numbers, got {gain:?}")));
        }
        if gain != self.gain {
            self.gain = gain;
            self.generation += 1;
        }
        Ok(())
    }

    /// The cells its trust map comes from ([`View::set_rejected`]).
    pub fn rejected(&self) -> Option<&trust::Rejected> {
        self.rejected.as_ref()
    }

    /// The share of the pixels it sees that count less than fully ([`View::set_rejected`]); a
    /// released view's is known once a build has restored it.
    pub fn distrusted(&self) -> f64 {
        f64::from_bits(self.distrusted.load(std::sync::atomic::Ordering::Relaxed))
    }

    /// [`View::distrusted`] of a trust map, from this view's raster (0 without one).
    fn distrusted_of(&self, trust: &[u8]) -> f64 {
        if trust.is_empty() || self.hits.is_empty() {
            return 0.0;
        }
        let seen = self.hits.iter().filter(|h| **h > 0).count().max(1);
        let low = self.hits.iter().zip(trust).filter(|(h, t)| **h > 0 && **t < 255).count();
        low as f64 / seen as f64
    }

    /// The trust map of `rejected` from this view's raster ([`trust::pixel_trust`]); empty for
    /// none. For a view that keeps its raster, to hand to [`View::set_rejected`].
    pub fn trust_map(&self, rejected: Option<&trust::Rejected>) -> Result<Vec<u8>> {
        let Some(r) = rejected else { return Ok(Vec::new()) };
        let t = trust::pixel_trust(self, r)?;
        Ok(if t.iter().all(|t| *t == 255) { Vec::new() } else { t })
    }

    /// Reads each pixel's alpha scaled by its trust (of 255) from now on: the pixels of the cells
    /// `rejected` by the other photos' agreement ([`crate::outliers`]) count less. `map` is
    /// [`View::trust_map`] of it, made beforehand (in parallel over views), or None to make it
    /// here; a released view makes it whenever it is restored. A model redoes the view at its
    /// next build when the cells changed.
    pub fn set_rejected(&mut self, rejected: Option<trust::Rejected>, map: Option<Vec<u8>>) -> Result<()> {
        if rejected == self.rejected {
            return Ok(());
        }
        if self.keeps_raster() {
            let t = match map {
                Some(t) => t,
                None => self.trust_map(rejected.as_ref())?,
            };
            self.set_distrusted(self.distrusted_of(&t));
            self.trust = t;
        } else {
            self.trust = Vec::new();
            self.set_distrusted(0.0);
        }
        self.rejected = rejected;
        self.generation += 1;
        Ok(())
    }

    fn set_distrusted(&self, d: f64) {
        self.distrusted.store(d.to_bits(), std::sync::atomic::Ordering::Relaxed);
    }

    /// Calls `f(key, pixel)` for each id pixel in key order, with its cell's key at layer `k`
    /// (at most L) and its image pixel (y·W + x).
    pub fn for_each_sample(&self, k: u32, mut f: impl FnMut(u64, usize)) -> Result<()> {
        self.check_raster()?;
        let shift = self.pixel_bits + 2 * (self.layers - k.min(self.layers));
        let mask = (1u64 << self.pixel_bits) - 1;
        for s in &self.samples {
            f(s >> shift, (s & mask) as usize);
        }
        Ok(())
    }

    /// Refuses a step that needs the raster on a released view (it must be [`View::restored`]).
    fn check_raster(&self) -> Result<()> {
        match self.keeps_raster() {
            true => Ok(()),
            false => Err(Error::Value("this view's raster was released; restore it first (View::restored)".into())),
        }
    }

    /// Bytes the view holds: its cache and its image.
    pub fn bytes(&self) -> usize {
        if !self.keeps_raster() {
            return self.released_bytes() + self.trust.len();
        }
        let px = match &self.image.pixels {
            Pixels::U8(_) => 4,
            Pixels::F32(_) => 16,
        };
        self.samples.len() * 8 + self.image.len() * (px + 1) + self.trust.len()
    }

    /// How many cells of layer `k` the view sees (at least one id pixel).
    pub fn cells_at(&self, k: u32) -> usize {
        if let Some((_, _, cells)) = self.released_summary() {
            return cells[k.min(self.layers) as usize];
        }
        let shift = self.pixel_bits + 2 * (self.layers - k.min(self.layers));
        if self.samples.is_empty() {
            return 0;
        }
        1 + self.samples.windows(2).filter(|w| w[0] >> shift != w[1] >> shift).count()
    }

    /// The layer-0 cells the view sees (at least one id pixel), ascending.
    pub fn base_cells(&self) -> Vec<u32> {
        if let Some((_, base, _)) = self.released_summary() {
            return base.to_vec();
        }
        let shift = self.pixel_bits + 2 * self.layers;
        let r = runs(&self.samples, shift);
        r[..r.len() - 1].iter().map(|&i| (self.samples[i] >> shift) as u32).collect()
    }

    /// Colour and mask of every cell the view sees at layer `k`.
    pub fn cell_colors(&self, k: u32) -> Result<CellColors> {
        Ok(self.cell_colors_at(&[k])?.remove(0))
    }

    /// Colour and mask of every cell the view sees at layer `k`, without its gain: the colours of
    /// its image.
    pub fn raw_cell_colors(&self, k: u32) -> Result<CellColors> {
        Ok(self.colors_with(&[k], [1.0; 3], false)?.remove(0))
    }

    /// Colour and mask of every cell the view sees at layers `ks`, with its gain and without its
    /// trust map: the photo's colours, exposure corrected, before any are rejected.
    pub fn untrusted_cell_colors_at(&self, ks: &[u32]) -> Result<Vec<CellColors>> {
        self.colors_with(ks, self.gain, false)
    }

    /// Cell colours at several layers from one pass over the cache, in parallel over its chunks
    /// (see [`View::cell_chunks`]); the same for any thread count.
    pub fn cell_colors_at(&self, ks: &[u32]) -> Result<Vec<CellColors>> {
        self.colors_with(ks, self.gain, true)
    }

    fn colors_with(&self, ks: &[u32], gain: [f32; 3], trusted: bool) -> Result<Vec<CellColors>> {
        let mut chunks = self.cell_chunks(ks)?;
        chunks.gain = gain;
        if !trusted {
            chunks.trust = &[];
        }
        let levels = chunks.layers().len();
        let parts: Vec<Vec<CellColors>> = (0..chunks.len())
            .into_par_iter()
            .map(|c| {
                // Sized for the most cells the chunk can hold, so the lists never grow by copying.
                let mut out: Vec<CellColors> = (0..levels)
                    .map(|l| {
                        let n = chunks.max_cells(c, l);
                        CellColors {
                            keys: Vec::with_capacity(n),
                            rgb: Vec::with_capacity(n),
                            mask: Vec::with_capacity(n),
                        }
                    })
                    .collect();
                chunks.visit(c, |level, key, rgb, mask| {
                    let o = &mut out[level];
                    o.keys.push(key);
                    o.rgb.push(rgb);
                    o.mask.push(mask);
                });
                out
            })
            .collect();
        let merged: Vec<CellColors> = (0..levels)
            .map(|l| {
                let n: usize = parts.iter().map(|p| p[l].keys.len()).sum();
                let mut m =
                    CellColors { keys: Vec::with_capacity(n), rgb: Vec::with_capacity(n), mask: Vec::with_capacity(n) };
                for p in &parts {
                    m.keys.extend_from_slice(&p[l].keys);
                    m.rgb.extend_from_slice(&p[l].rgb);
                    m.mask.extend_from_slice(&p[l].mask);
                }
                m
            })
            .collect();
        // Hand each layer's result out once; a layer asked for twice is cloned.
        let order = chunks.layers();
        let mut slots: Vec<Option<CellColors>> = merged.into_iter().map(Some).collect();
        Ok(ks
            .iter()
            .map(|k| {
                let i = order.iter().position(|o| o == k).unwrap_or(0);
                let again = ks.iter().filter(|x| *x == k).count() > 1;
                if again { slots[i].clone().unwrap_or_default() } else { slots[i].take().unwrap_or_default() }
            })
            .collect())
    }

    /// The cache cut into chunks at cell boundaries of the coarsest of layers `ks`, for passes
    /// over the view's cells in parallel: each chunk holds whole cells of every layer asked for.
    pub fn cell_chunks(&self, ks: &[u32]) -> Result<CellChunks<'_>> {
        self.check_raster()?;
        if let Some(&k) = ks.iter().find(|&&k| k > self.layers) {
            return Err(Error::Value(format!("layer must be in 0..={}, got {k}", self.layers)));
        }
        // Layers from finest to coarsest.
        let mut order: Vec<u32> = ks.to_vec();
        order.sort_unstable_by(|a, b| b.cmp(a));
        order.dedup();
        let shifts: Vec<u32> = order.iter().map(|&k| 2 * (self.layers - k) + self.pixel_bits).collect();
        let starts = match shifts.last() {
            Some(&coarsest) => chunk_starts(&self.samples, coarsest, 16 * rayon::current_num_threads()),
            None => vec![0],
        };
        Ok(CellChunks { view: self, order, shifts, starts, gain: self.gain, trust: &self.trust })
    }
}

/// A view's cache in chunks of whole cells (see [`View::cell_chunks`]).
pub struct CellChunks<'a> {
    view: &'a View,
    /// The layers, finest first, and the shift from a sample to its cell key at each.
    order: Vec<u32>,
    shifts: Vec<u32>,
    /// Sample index where each chunk starts, the sample count appended.
    starts: Vec<usize>,
    /// What the colours are multiplied by (the view's gain, or 1 for its raw colours).
    gain: [f32; 3],
    /// What the pixels' alphas are scaled by, of 255 (the view's trust map, or none).
    trust: &'a [u8],
}

impl CellChunks<'_> {
    /// Number of chunks.
    pub fn len(&self) -> usize {
        self.starts.len() - 1
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// An upper bound on the cells of chunk `c` at `level`: one per sample, and no more than the
    /// keys between its first and last cell there. For sizing lists without growing them.
    pub fn max_cells(&self, c: usize, level: usize) -> usize {
        let (a, b) = (self.starts[c], self.starts[c + 1]);
        let span = (self.view.samples[b - 1] >> self.shifts[level]) - (self.view.samples[a] >> self.shifts[level]);
        (b - a).min(span as usize + 1)
    }
    /// The layers, finest first: `visit` numbers them by position here ("level").
    pub fn layers(&self) -> &[u32] {
        &self.order
    }
    /// Key of chunk `c`'s first cell at `level`: the chunk holds the cells of that layer from it
    /// up to the next chunk's first cell.
    pub fn first_key(&self, c: usize, level: usize) -> u64 {
        self.view.samples[self.starts[c]] >> self.shifts[level]
    }
    /// Calls `f(level, key, rgb, mask)` for each cell of chunk `c` at every level, in key order
    /// within a level: rgb = Σ α·rgb / Σ α (0 where Σ α = 0), mask = Σ α / id pixels, with α a
    /// pixel's alpha over its coverage, at most 1 (see `View::hits`).
    pub fn visit(&self, c: usize, mut f: impl FnMut(usize, u64, [f32; 3], f32)) {
        let samples = &self.view.samples[self.starts[c]..self.starts[c + 1]];
        let g = self.gain;
        // The mean is linear in the pixels: scaling it is scaling every pixel (exactly 1 is skipped).
        let mut f = |level: usize, key: u64, rgb: [f32; 3], mask: f32| {
            if g == [1.0; 3] {
                f(level, key, rgb, mask)
            } else {
                f(level, key, [rgb[0] * g[0], rgb[1] * g[1], rgb[2] * g[2]], mask)
            }
        };
        let hits = &self.view.hits;
        // s² / hits for 0..=16 hits (the most there are at supersample 4).
        let full = (self.view.supersample * self.view.supersample) as f32;
        let gain: [f32; 17] = std::array::from_fn(|h| if h == 0 { 0.0 } else { full / h as f32 });
        // A photo brighter than the median one (its gain below 1) clipped what the others did
        // not: a clipped channel, scaled down, would darken its cell. Such pixels count for
        // nothing; where every photo clipped (a highlight), the others keep it.
        let clips = self.gain.map(|g| g < 1.0 - CLIP_MARGIN);
        let any_clips = clips.contains(&true);
        let trust = self.trust;
        let masked = |mut c: [f32; 4], i: usize| {
            c[3] = (c[3] * gain[hits[i] as usize]).min(1.0);
            if !trust.is_empty() {
                c[3] *= trust[i] as f32 * (1.0 / 255.0);
            }
            if any_clips && (0..3).any(|k| clips[k] && c[k] >= CLIPPED) {
                c[3] = 0.0;
            }
            c
        };
        match &self.view.image.pixels {
            Pixels::U8(p) => sum_cells(
                samples,
                self.view.pixel_bits,
                &self.shifts,
                |i| masked(p[i].map(|c| c as f32 * (1.0 / 255.0)), i),
                &mut f,
            ),
            Pixels::F32(p) => sum_cells(samples, self.view.pixel_bits, &self.shifts, |i| masked(p[i], i), &mut f),
        }
    }
}

/// A channel at least this bright (of 1) may have been clipped: 254.5 of 255.
pub const CLIPPED: f32 = 254.5 / 255.0;
/// Gains this far below 1 mark a photo as brighter than the median one ([`CellChunks::visit`]).
const CLIP_MARGIN: f32 = 0.1;

/// Chunk boundaries of sorted `samples` near `pieces` equal parts, each moved forward to where
/// `sample >> shift` changes, so no cell of that layer (or finer) spans two chunks.
fn chunk_starts(samples: &[u64], shift: u32, pieces: usize) -> Vec<usize> {
    let n = samples.len();
    let mut starts = vec![0];
    for c in 1..pieces {
        let mut i = (c * n / pieces).max(*starts.last().unwrap_or(&0));
        if i == 0 {
            continue;
        }
        let key = samples[i - 1] >> shift;
        // The run's end: gallop, then bisect.
        let rest = &samples[i..];
        i += rest.partition_point(|&x| x >> shift == key);
        if i < n && i > *starts.last().unwrap_or(&0) {
            starts.push(i);
        }
    }
    starts.push(n);
    starts.dedup();
    starts
}

/// Per-cell sums of one chunk at the layers of `shifts` (finest first), handed to `emit(level,
/// key, rgb, mask)`: the finest layer's from the samples, coarser ones merged from those as the
/// chunk goes (exact up to f64 rounding).
fn sum_cells(
    samples: &[u64],
    pixel_bits: u32,
    shifts: &[u32],
    px: impl Fn(usize) -> [f32; 4],
    mut emit: impl FnMut(usize, u64, [f32; 3], f32),
) {
    let mask = (1u64 << pixel_bits) - 1;
    let levels = shifts.len();
    // Running (key, Σ α, Σ α·rgb, id pixels) per level.
    let mut acc: Vec<(u64, f64, [f64; 3], usize)> = vec![(u64::MAX, 0.0, [0.0; 3], 0); levels];
    let mut flush = |level: usize, a: &(u64, f64, [f64; 3], usize)| {
        let rgb = if a.1 > 0.0 { a.2.map(|v| (v / a.1) as f32) } else { [0.0; 3] };
        emit(level, a.0, rgb, (a.1 / a.3 as f64) as f32);
    };
    let mut i = 0;
    while i < samples.len() {
        let key = samples[i] >> shifts[0];
        let (mut sa, mut rgb, start) = (0.0f64, [0.0f64; 3], i);
        while i < samples.len() && samples[i] >> shifts[0] == key {
            let c = px((samples[i] & mask) as usize);
            let al = c[3] as f64;
            sa += al;
            for ch in 0..3 {
                rgb[ch] += al * c[ch] as f64;
            }
            i += 1;
        }
        let run = (key, sa, rgb, i - start);
        // Into every level: finest directly, coarser ones through their running sums.
        flush(0, &run);
        for l in 1..levels {
            let k = samples[start] >> shifts[l];
            if acc[l].0 != k {
                if acc[l].3 > 0 {
                    let a = acc[l];
                    flush(l, &a);
                }
                acc[l] = (k, 0.0, [0.0; 3], 0);
            }
            acc[l].1 += run.1;
            for ch in 0..3 {
                acc[l].2[ch] += run.2[ch];
            }
            acc[l].3 += run.3;
        }
    }
    for l in 1..levels {
        if acc[l].3 > 0 {
            let a = acc[l];
            flush(l, &a);
        }
    }
}

fn check_size(camera: &Camera, image: &Image) -> Result<()> {
    if (image.width, image.height) != camera.size() {
        return Err(Error::Value(format!(
            "image is {}×{} but the camera is {}×{}; expected the camera's size",
            image.width,
            image.height,
            camera.size().0,
            camera.size().1
        )));
    }
    Ok(())
}

/// Mean camera z of what the view sees: each layer-0 cell's centre, weighted by its id pixels.
/// `samples >> shift` is the layer-0 cell.
fn mean_depth(surface: &Surface, camera: &Camera, samples: &[u64], shift: u32) -> f64 {
    let r = runs(samples, shift);
    let (mut sum, mut n) = (0.0f64, 0usize);
    for w in r.windows(2) {
        let c = (samples[w[0]] >> shift) as u32;
        let z = camera.to_camera(surface.point(c, glam::Vec2::splat(0.5)).as_dvec3()).z;
        sum += z * (w[1] - w[0]) as f64;
        n += w[1] - w[0];
    }
    if n == 0 { 0.0 } else { sum / n as f64 }
}

/// Start indices of the runs of equal `key >> shift` in sorted `keys`, with `keys.len()` appended.
fn runs(keys: &[u64], shift: u32) -> Vec<usize> {
    let mut out = Vec::new();
    for i in 0..keys.len() {
        if i == 0 || keys[i] >> shift != keys[i - 1] >> shift {
            out.push(i);
        }
    }
    out.push(keys.len());
    out
}

/// Depth of DESIGN.md §3: with N_k the image pixels per visible layer-k cell (id pixels / s²),
/// d = k + log4(N_k), measured at the first layer where N_k < 1 (coarse layers are biased by
/// partly hidden cells), clamped to [0, L]. The exact form of the report's linear approximation.
/// `samples >> pixel_bits` are the sorted finest-layer keys.
pub fn depth_of(samples: &[u64], pixel_bits: u32, layers: u32, supersample: u32) -> f64 {
    let keys = samples;
    if keys.is_empty() {
        return 0.0;
    }
    // One pass: two neighbouring keys that first differ at layer k (the highest differing bit
    // says where) are in different cells at layer k and every finer one.
    let mut first_differ = vec![0usize; layers as usize + 1];
    for w in keys.windows(2) {
        let x = (w[0] ^ w[1]) >> pixel_bits;
        if x != 0 {
            let msb = 63 - x.leading_zeros();
            first_differ[(layers.saturating_sub(msb / 2)) as usize] += 1;
        }
    }
    let pixels = keys.len() as f64 / (supersample * supersample) as f64;
    let mut visible = 1usize;
    let mut d = layers as f64;
    for k in 0..=layers {
        visible += first_differ[k as usize];
        let n_k = pixels / visible as f64;
        if n_k < 1.0 || k == layers {
            d = k as f64 + n_k.log(4.0);
            break;
        }
    }
    d.clamp(0.0, layers as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn depth_is_the_layer_where_a_cell_covers_one_pixel() {
        // L = 4, s = 2: 16 layer-0 cells, 4 id pixels (1 image pixel) on each of their 256 fine
        // cells: N_0 = 256, …, N_4 = 1, never below 1, so d = 4 + log4(1) = 4.
        let mut keys = Vec::new();
        for c in 0..16u64 {
            for f in 0..256u64 {
                keys.extend(std::iter::repeat_n(c * 256 + f, 4));
            }
        }
        assert!((depth_of(&keys, 0, 4, 2) - 4.0).abs() < 1e-12);
        // The same with image pixels packed below the keys.
        let packed: Vec<u64> = keys.iter().enumerate().map(|(i, k)| (k << 20) | i as u64).collect();
        assert!((depth_of(&packed, 20, 4, 2) - 4.0).abs() < 1e-12);
        // Keep one id pixel per fine cell: N_4 = 1/4 → d = 4 + log4(1/4) = 3.
        keys.dedup();
        assert!((depth_of(&keys, 0, 4, 2) - 3.0).abs() < 1e-12);
        assert_eq!(depth_of(&[], 0, 4, 2), 0.0);
    }

    #[test]
    fn runs_split_at_coarse_cell_changes() {
        let keys = [0, 1, 4, 5, 16, 17];
        assert_eq!(runs(&keys, 0), vec![0, 1, 2, 3, 4, 5, 6]);
        assert_eq!(runs(&keys, 2), vec![0, 2, 4, 6]);
        assert_eq!(runs(&keys, 4), vec![0, 4, 6]);
    }
}
