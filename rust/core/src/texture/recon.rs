//! Per-texel reconstruction (DESIGN.md §5): for a camera, its depth d picks layers ⌊d⌋ and
//! ⌊d⌋ + 1; at every texel the hat functions of both layers reconstruct the independent colour
//! and, looking the direction to the camera up in each contributing cell's hemisphere array (in
//! that cell's own frame), the dependent colour; the blend function mixes the two.
//!
//! The cost per frame is a flat pass over the texels with ≤ 8 taps each: it depends on the atlas
//! size, not on how many views went into the pyramids. Everything camera-independent — the taps
//! ([`crate::geometry::atlas`]), the per-tap cell values and each texel's independent colour per layer
//! ([`Resolved`]) — is computed once. Per frame, only cells whose hemisphere array the camera can
//! reach are looked up ([`crate::directions::cull`] rules out whole groups of cells at once), and tiles that
//! tap none of them copy their independent colours: the cost follows how much of the surface
//! shows dependent data to this camera.

use crate::directions::cull::{self, Bound};
use crate::directions::hemisphere::{self, Frame};
use crate::error::{Error, Result};
use crate::geometry::atlas::{Atlas, TexelGeometry};
use crate::geometry::camera::Camera;
use crate::geometry::lod::Lod;
use crate::geometry::surface::Surface;
use crate::pyramid::{DependentLayer, Pyramid, cell_frame, upsample::independent_at_sorted};
use glam::Vec3;
use rayon::prelude::*;
use std::sync::OnceLock;

/// What the texture shows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    /// B·independent + (1 − B)·dependent, B from the blend function.
    Full,
    Independent,
    /// The dependent colour (the independent one where a cell has no dependent data).
    Dependent,
    /// Each independent view in its own colour, mixed by its contribution (the report's Fig. 6).
    Coverage,
}

impl crate::names::Named for Mode {
    const PARAMETER: &'static str = "mode";
    const NAMES: &'static [(&'static str, Mode)] = &[
        ("full", Mode::Full),
        ("independent", Mode::Independent),
        ("dependent", Mode::Dependent),
        ("coverage", Mode::Coverage),
    ];
}

const NO_DEPENDENT: u32 = u32::MAX;

/// The pyramid's values at one layer's tap cells: independent colour (stored, upsampled or
/// unseen) and, where the cell has a hemisphere array, its index and frame.
pub struct LayerValues {
    pub indep: Vec<[f32; 3]>,
    /// Per texel, the layer's reconstructed independent colour (camera-independent): the
    /// per-frame pass reads 12 bytes instead of its taps and their cells.
    texel_indep: Vec<[f32; 3]>,
    /// Per texel, a bit: does any of its taps have a hemisphere array?
    texel_dep: Vec<u64>,
    /// Per tap cell: index into `dep_cells`, or none.
    dep: Vec<u32>,
    /// (index in the pyramid's dependent layer, key) of the tap cells with arrays.
    dep_cells: Vec<(usize, u64)>,
    /// Tap-cell index of each of `dep_cells`.
    dep_cells_tap: Vec<usize>,
    /// Frames and centres of `dep_cells` on the undeformed surface.
    rest_frames: Vec<Frame>,
    rest_centres: Vec<Vec3>,
    /// Side of each of `dep_cells` (√ of its area at rest): how far the direction to a camera
    /// turns across it ([`FINE`]).
    rest_side: Vec<f32>,
    /// Per `dep_cells`, the element range [a0, a1] × [b0, b1] holding any weight: a camera
    /// direction whose bilinear taps all fall outside sees the independent colour, and the array
    /// is not read at all (a view's extreme points usually leave most of the disk empty).
    extent: Vec<[u8; 4]>,
    /// Per cell g of the group layer ([`group_layer`]), its descendants among `dep_cells` (a
    /// contiguous range: keys sort by their ancestors) and their cull bound on the undeformed
    /// surface.
    groups: Vec<(std::ops::Range<usize>, Option<Bound>)>,
    /// Per group, the largest side of its cells: a camera farther from its bound's sphere than
    /// [`FINE`]·n such sides sees none of them per texel.
    group_side: Vec<f32>,
    /// Per tile (layer-0 cell), the groups whose cells its texels tap (CSR: `tile_groups[
    /// tile_group_start[c]..tile_group_start[c + 1]]`): where none is reachable from a camera,
    /// the tile shows its camera-independent colours.
    tile_group_start: Vec<usize>,
    tile_groups: Vec<u32>,
}

impl LayerValues {
    fn groups_of_tile(&self, c: usize) -> &[u32] {
        &self.tile_groups[self.tile_group_start[c]..self.tile_group_start[c + 1]]
    }
}

/// The layer whose cells group layer-k cells for culling: groups of up to 8×8 cells.
fn group_layer(k: u32) -> u32 {
    k.saturating_sub(GROUP_DEPTH)
}
const GROUP_DEPTH: u32 = 3;

/// Frame and centre of a layer-k cell on `surface`.
fn frame_and_centre(surface: &Surface, key: u64, k: u32) -> (Frame, Vec3) {
    let (c, i, j) = crate::geometry::cells::unkey(key, k);
    (cell_frame(surface, key, k), surface.point(c, crate::pyramid::centre_uv(k, i, j)))
}

/// [a0, a1, b0, b1] of the elements with weight (element (a, b) at index a·n + b: the stored
/// ones) and their [`cull::mask_of`], from the cell's element mask; `None` when none has weight.
fn weighted_extent(stored: &[u64], n: u32) -> Option<([u8; 4], u64)> {
    let (mut x, mut mask) = ([u8::MAX, 0, u8::MAX, 0], 0u64);
    for (w, &word) in stored.iter().enumerate() {
        let mut bits = word;
        while bits != 0 {
            let i = (w * 64) as u32 + bits.trailing_zeros();
            bits &= bits - 1;
            let (a, b) = (i / n, i % n);
            mask |= cull::mask_bit(a, b, n);
            let (a, b) = (a as u8, b as u8);
            x = [x[0].min(a), x[1].max(a), x[2].min(b), x[3].max(b)];
        }
    }
    (x[0] != u8::MAX).then_some((x, mask))
}

/// Tap-cell values of one pyramid for one atlas, resolved per layer on first use.
pub struct Resolved {
    layers: Vec<OnceLock<LayerValues>>,
    /// Per-frame buffers of dependent colours, kept for the next frame: refilling memory already
    /// mapped is cheaper than zeroing fresh pages (one per layer of a frame).
    scratch: std::sync::Mutex<Vec<Vec<[f32; 3]>>>,
}

impl Resolved {
    pub fn new(layers: u32) -> Resolved {
        Resolved { layers: (0..=layers).map(|_| OnceLock::new()).collect(), scratch: Default::default() }
    }

    /// A kept buffer for `len` values: the smallest that holds them (no reallocation), else any.
    fn take_scratch(&self, len: usize) -> Vec<[f32; 3]> {
        let Ok(mut kept) = self.scratch.lock() else { return Vec::new() };
        let fits = (0..kept.len()).filter(|&i| kept[i].capacity() >= len).min_by_key(|&i| kept[i].capacity());
        match fits.or(kept.len().checked_sub(1)) {
            Some(i) => kept.swap_remove(i),
            None => Vec::new(),
        }
    }
    fn give_scratch(&self, v: Vec<[f32; 3]>) {
        if let Ok(mut s) = self.scratch.lock()
            && s.len() < 4
        {
            s.push(v);
        }
    }

    pub fn layer(&self, atlas: &Atlas, surface: &Surface, pyramid: &Pyramid, k: u32) -> &LayerValues {
        self.layers[k as usize].get_or_init(|| {
            let keys = &atlas.taps(surface, k).keys;
            let indep = independent_at_sorted(&pyramid.independent, surface, k, keys, pyramid.unseen_color);
            let (mut dep, mut dep_cells, mut dep_cells_tap) = (vec![NO_DEPENDENT; keys.len()], Vec::new(), Vec::new());
            let (mut extent, mut masks) = (Vec::new(), Vec::new());
            let n = pyramid.hemisphere;
            if let Some(layer) = pyramid.dependent.get(k as usize) {
                let found: Vec<Option<(usize, [u8; 4], u64)>> = keys
                    .par_iter()
                    .map(|&key| {
                        let i = layer.find(key)?;
                        weighted_extent(layer.cell_mask(i), n).map(|(x, m)| (i, x, m))
                    })
                    .collect();
                for (e, f) in found.into_iter().enumerate() {
                    // Arrays without any weight show the independent colour everywhere.
                    if let Some((i, x, m)) = f {
                        dep[e] = dep_cells.len() as u32;
                        dep_cells.push((i, keys[e]));
                        dep_cells_tap.push(e);
                        extent.push(x);
                        masks.push(m);
                    }
                }
            }
            let (rest_frames, rest_centres): (Vec<Frame>, Vec<Vec3>) =
                dep_cells.par_iter().map(|&(_, key)| frame_and_centre(surface, key, k)).unzip();
            let rest_side: Vec<f32> = dep_cells
                .par_iter()
                .map(|&(_, key)| crate::pyramid::cell_area(surface, key, k).max(0.0).sqrt())
                .collect();
            let taps = atlas.taps(surface, k);
            let base_cells = surface.num_base_cells();
            let g_layer = group_layer(k);
            let num_groups = base_cells << (2 * g_layer);
            let group_of = |key: u64| (key >> (2 * (k - g_layer))) as usize;
            let mut start = vec![0usize; num_groups + 1];
            for &(_, key) in &dep_cells {
                start[group_of(key) + 1] += 1;
            }
            for c in 0..num_groups {
                start[c + 1] += start[c];
            }
            let groups = (0..num_groups)
                .into_par_iter()
                .map(|c| {
                    let range = start[c]..start[c + 1];
                    let cells = range.clone().map(|d| (rest_centres[d], rest_frames[d], masks[d]));
                    let reference = cell_frame(surface, c as u64, g_layer);
                    (range, Bound::of(n, reference, cells))
                })
                .collect();
            let group_side = (0..num_groups)
                .into_par_iter()
                .map(|c| rest_side[start[c]..start[c + 1]].iter().copied().fold(0.0f32, f32::max))
                .collect();
            let per = (atlas.tile() * atlas.tile()) as usize;
            let tile_lists: Vec<Vec<u32>> = (0..base_cells)
                .into_par_iter()
                .map(|c| {
                    let mut g: Vec<u32> = Vec::new();
                    for t in c * per..(c + 1) * per {
                        for q in 0..4 {
                            let e = taps.idx[t][q] as usize;
                            if taps.w[t][q] > 0.0 && dep[e] != NO_DEPENDENT {
                                g.push(group_of(keys[e]) as u32);
                            }
                        }
                    }
                    g.sort_unstable();
                    g.dedup();
                    g
                })
                .collect();
            let mut tile_group_start = Vec::with_capacity(base_cells + 1);
            tile_group_start.push(0);
            for l in &tile_lists {
                tile_group_start.push(tile_group_start.last().copied().unwrap_or(0) + l.len());
            }
            let tile_groups = tile_lists.concat();
            let texel_indep = (0..taps.idx.len())
                .into_par_iter()
                .map(|t| {
                    let (idx, w) = (taps.idx[t], taps.w[t]);
                    let mut c = Vec3::ZERO;
                    for q in 0..4 {
                        c += w[q] * Vec3::from(indep[idx[q] as usize]);
                    }
                    c.to_array()
                })
                .collect();
            let texel_dep = (0..taps.idx.len().div_ceil(64))
                .into_par_iter()
                .map(|word| {
                    let mut bits = 0u64;
                    for b in 0..64 {
                        let t = word * 64 + b;
                        if t < taps.idx.len()
                            && (0..4).any(|q| taps.w[t][q] > 0.0 && dep[taps.idx[t][q] as usize] != NO_DEPENDENT)
                        {
                            bits |= 1 << b;
                        }
                    }
                    bits
                })
                .collect();
            LayerValues {
                indep,
                texel_indep,
                texel_dep,
                dep,
                dep_cells,
                dep_cells_tap,
                rest_frames,
                rest_centres,
                rest_side,
                extent,
                groups,
                group_side,
                tile_group_start,
                tile_groups,
            }
        })
    }
}

/// The depth of a render camera (DESIGN.md §3), analytically, mirroring the id-buffer estimate of
/// [`crate::view::depth_of`]: each front-facing texel inside the image stands for 1/T² of its
/// layer-0 cell and projects to p = cell area × fx·fy·cosθ·r / z³ image pixels per layer-0
/// cell there. With S = Σ p, a layer-k cell is counted visible with the chance that one of the
/// s×s id-pixel centres per pixel lands in it, min(1, s²·p/4^k), so N_k = S / Σ min(4^k, s²·p);
/// d = k + log4 N_k at the first layer where N_k < 1, clamped to [0, L]. Cells smaller than an
/// id pixel (grazing angles) are undercounted by the id buffer; this counts them the same way.
/// `None` when no texel faces the camera inside its image.
pub fn camera_depth(
    atlas: &Atlas,
    surface: &Surface,
    geometry: &TexelGeometry,
    camera: &Camera,
    supersample: u32,
) -> Option<f64> {
    camera_depth_to(atlas, surface, geometry, camera, supersample, surface.layers())
}

/// [`camera_depth`] clamped to [0, `layers`] instead of the surface's L (up to
/// [`crate::geometry::cells::MAX_LAYERS`]): what a view's depth would be on a surface with more layers.
pub fn camera_depth_to(
    atlas: &Atlas,
    surface: &Surface,
    geometry: &TexelGeometry,
    camera: &Camera,
    supersample: u32,
    layers: u32,
) -> Option<f64> {
    let layers = layers.min(crate::geometry::cells::MAX_LAYERS);
    // An even subsample of the texels (about 100 per layer-0 cell on small surfaces).
    let stride = (atlas.num_texels() / 16384).max(1);
    let c = camera.position();
    let (w, h) = camera.size();
    let ffxy = camera.fx() * camera.fy();
    let s2 = (supersample * supersample) as f64;
    // Partial sums over fixed runs of samples, added in order: the same result whatever the
    // threads (a fold/reduce splits where work stealing happens to, changing the last bits).
    const RUN: usize = 1024;
    let samples = atlas.num_texels().div_ceil(stride);
    let partial: Vec<(f64, [f64; crate::geometry::cells::MAX_LAYERS as usize + 1], usize)> = (0..samples.div_ceil(RUN))
        .into_par_iter()
        .map(|r| {
            let (mut sum, mut vis, mut n) = (0.0f64, [0.0f64; crate::geometry::cells::MAX_LAYERS as usize + 1], 0usize);
            for t in (r * RUN..((r + 1) * RUN).min(samples)).map(|i| i * stride) {
                let p = geometry.point[t].as_dvec3();
                let to_cam = c - p;
                let r = to_cam.length();
                let cos = geometry.normal[t].as_dvec3().dot(to_cam) / r;
                let (px, z) = camera.project(p);
                let inside = z > 0.0 && px.x >= 0.0 && px.y >= 0.0 && px.x <= w as f64 && px.y <= h as f64;
                if cos > 0.0 && inside {
                    let a0 = surface.cell_area(atlas.sites()[t].cell, 0, 0, 0) as f64;
                    let pixels = a0 * ffxy * cos * r / (z * z * z);
                    sum += pixels;
                    for (k, v) in vis.iter_mut().enumerate().take(layers as usize + 1) {
                        *v += (4f64.powi(k as i32)).min(s2 * pixels);
                    }
                    n += 1;
                }
            }
            (sum, vis, n)
        })
        .collect();
    let (mut sum, mut visible, mut count) = (0.0f64, [0.0f64; crate::geometry::cells::MAX_LAYERS as usize + 1], 0usize);
    for (s, v, n) in partial {
        sum += s;
        for (x, y) in visible.iter_mut().zip(v) {
            *x += y;
        }
        count += n;
    }
    if count == 0 || sum <= 0.0 {
        return None;
    }
    let mut d = layers as f64;
    for k in 0..=layers {
        let n_k = sum / visible[k as usize];
        if n_k < 1.0 || k == layers {
            d = k as f64 + n_k.log(4.0);
            break;
        }
    }
    Some(d.clamp(0.0, layers as f64))
}

/// Where the direction to the camera is taken per texel, not per cell. From a cell's centre to
/// its edge the direction turns by about side / (2·distance); per texel once that exceeds a
/// quarter of the smallest element angle (2/n, at the rim), i.e. where the camera is closer than
/// `FINE`·n cell sides. The camera depth picks layers whose cells cover about one image pixel,
/// so this holds only where the depth is clamped (at L, or at the highest dependent layer) for a
/// camera close to the surface: a highlight then moves across the cell instead of the whole cell
/// showing the colour of its centre's direction.
const FINE: f32 = 1.0;

/// A cell looked up per texel this frame: its index in the dependent layer, frame (on the
/// surface the texels lie on), weighted extent and independent colour.
struct FineCell {
    cell: usize,
    frame: Frame,
    extent: [u8; 4],
    indep: [f32; 3],
}

/// One dependent layer's part of a frame: its share and taps, and per tap cell with an array
/// the offset that array gives the independent colour for this camera.
struct Plan<'a> {
    share: f32,
    taps: &'a crate::geometry::atlas::Taps,
    /// Per texel a bit: does it tap a cell with an array? Per tap cell the index into `dep_off`.
    texel_dep: &'a [u64],
    dep: &'a [u32],
    dep_off: Vec<[f32; 3]>,
    /// Per tile: does it tap a cell whose array was looked up this frame?
    tile_live: Vec<bool>,
    /// The layer's arrays, and per entry of `dep_off` the index into `fine` of a cell looked up
    /// per texel (`NO_DEPENDENT` for per cell; empty when no cell is).
    layer: Option<&'a DependentLayer>,
    fine_of: Vec<u32>,
    fine: Vec<FineCell>,
    /// n, and 1 − b of the blend.
    n: u32,
    keep: f32,
}

impl Plan<'_> {
    /// What tap cell `d` (an index into `dep_off`) adds at a texel at `p`, where some cell of
    /// the layer is looked up per texel. Not inlined: the texel pass of every other frame
    /// stays as tight as it was without it (measured 7–17 % slower inlined).
    #[inline(never)]
    fn offset(&self, d: usize, p: Vec3, cam: Vec3) -> Vec3 {
        match self.fine_of[d] {
            f if f != NO_DEPENDENT => {
                let (fc, Some(layer)) = (&self.fine[f as usize], self.layer) else { return Vec3::ZERO };
                lookup(self.n, fc.extent, &fc.frame, p, cam)
                    .map_or(Vec3::ZERO, |taps| self.keep * offset_at(layer, fc.cell, &taps, fc.indep))
            }
            _ => Vec3::from(self.dep_off[d]),
        }
    }
}

/// The two layers bracketing depth `d` (clamped to [0, `top`]) and their shares: ⌊d⌋ with
/// 1 − f and ⌊d⌋ + 1 with f.
fn bracket(d: f64, top: u32) -> Vec<(u32, f32)> {
    let d = d.clamp(0.0, top as f64);
    let i = (d.floor() as u32).min(top);
    let f = (d - i as f64) as f32;
    let mut shares = vec![(i, 1.0 - f)];
    if f > 0.0 && i < top {
        shares.push((i + 1, f));
    }
    shares
}

/// Where a cell with a hemisphere array looks its array up for a camera at `cam`: the bilinear
/// taps of the direction from the cell centre to the camera, in the cell's own frame; `None`
/// when the cell faces away (by more than [`crate::directions::cull::LOOKUP_BELOW`]) or every tap lies outside the weighted extent (it then shows its
/// independent colour). `from` is the cell centre, or a texel's point where the direction is
/// taken per texel ([`FINE`]).
#[inline]
fn lookup(n: u32, extent: [u8; 4], frame: &Frame, from: Vec3, cam: Vec3) -> Option<[(usize, f32); 4]> {
    let to_cam = cam - from;
    if frame.normal.dot(to_cam) <= -crate::directions::cull::LOOKUP_BELOW * to_cam.length() {
        return None;
    }
    let st = hemisphere::to_disk(frame.to_local(to_cam.normalize_or_zero()));
    let taps = hemisphere::bilinear(n, st);
    // Taps (a0, b0), (a1, b0), (a0, b1), (a1, b1): all outside the weighted extent → no weight.
    let (a0, b0) = ((taps[0].0 as u32 / n) as u8, (taps[0].0 as u32 % n) as u8);
    let (a1, b1) = ((taps[3].0 as u32 / n) as u8, (taps[3].0 as u32 % n) as u8);
    let outside = a1 < extent[0] || a0 > extent[1] || b1 < extent[2] || b0 > extent[3];
    (!outside).then_some(taps)
}

/// What a cell's array adds to its independent colour at `taps`: (P, a) interpolate linearly,
/// and so does the colour they show, P + (1 − a)·independent, so the offset from the independent
/// colour is P − a·independent.
#[inline]
fn offset_at(layer: &DependentLayer, cell: usize, taps: &[(usize, f32); 4], indep: [f32; 3]) -> Vec3 {
    let e = layer.weighted(cell, taps);
    Vec3::new(e[0], e[1], e[2]) - e[3] * Vec3::from(indep)
}

/// One texture update: the camera and what to show, on which surface.
pub struct Request<'a> {
    pub camera: &'a Camera,
    pub mode: Mode,
    /// B of the blend function for this camera.
    pub blend: f32,
    /// The surface the texels lie on (deformed or not) and whether it is deformed.
    pub surface: &'a Surface,
    pub deformed: bool,
    /// The views' id-buffer supersampling, whose depth estimate the camera depth mirrors.
    pub supersample: u32,
    /// Layers added to the camera depth (the model's level-of-detail bias).
    pub lod_bias: f32,
    /// Per layer-0 cell, whether to refill its tile ([`crate::geometry::visible`]); `None`:
    /// every tile. The texels of the others are left as `out` holds them.
    pub tiles: Option<&'a [bool]>,
}

/// Refills the atlas for a camera into `out` (size² RGBA, row-major): alpha 1 on every tile
/// texel (borders included), 0 on unused atlas texels. Returns the camera depth used. `rest` is
/// the surface the pyramid and atlas were made on. Writing into the caller's buffer lets a
/// renderer refill one texture frame after frame without touching fresh memory.
pub fn texture(
    atlas: &Atlas,
    rest: &Surface,
    pyramid: &Pyramid,
    resolved: &Resolved,
    req: &Request<'_>,
    out: &mut [[f32; 4]],
) -> Result<f64> {
    let size = atlas.size() as usize;
    if out.len() != size * size {
        return Err(Error::Value(format!(
            "texture buffer: expected {size}×{size} RGBA texels, got {} texels",
            out.len()
        )));
    }
    let surface = req.surface;
    let geometry = atlas.geometry(surface, req.deformed);
    let depth = camera_depth(atlas, surface, &geometry, req.camera, req.supersample).unwrap_or(0.0);
    let layers = rest.layers();
    // The independent colour comes from the layers of the biased depth (cells finer than a pixel
    // hold the average of many views); the dependent offsets from those of the depth itself
    // (views fill their dependent layers without the bias: few views share a direction, so a
    // cell must hold whole pixels of each), at most the pyramid's highest dependent layer.
    // Cells finer than the atlas's texels would alias (a texel point-samples them): the biased
    // layer stops at the atlas's own resolution, never below the depth itself — the layers the
    // views fill ([`Lod`]).
    let lod = Lod::new(req.lod_bias as f64, atlas.texels_per_cell());
    let indep_shares = bracket(depth + lod.bias_at(depth), layers);
    let dep_shares = bracket(depth, pyramid.dependent_top.min(layers));
    let texel_indep: Vec<(f32, &[[f32; 3]])> = indep_shares
        .iter()
        .map(|&(k, share)| (share, resolved.layer(atlas, rest, pyramid, k).texel_indep.as_slice()))
        .collect();
    let cam = req.camera.position().as_vec3();
    // How much of the dependent colour a cell with an array shows (the rest independent);
    // independent modes never look at the arrays.
    let mix = match req.mode {
        Mode::Dependent => Some(0.0),
        Mode::Full if req.blend < 1.0 => Some(req.blend),
        _ => None,
    };
    let plans: Vec<Plan<'_>> = match mix {
        None => Vec::new(),
        Some(b) => dep_shares
            .iter()
            .map(|&(k, share)| {
                let values = resolved.layer(atlas, rest, pyramid, k);
                let mut dep_off = resolved.take_scratch(values.dep_cells.len());
                let (tile_live, fine) =
                    dependent_offsets(values, pyramid, k, (surface, req.deformed, req.tiles), cam, b, &mut dep_off);
                let mut fine_of = Vec::new();
                if !fine.is_empty() {
                    fine_of = vec![NO_DEPENDENT; values.dep_cells.len()];
                    for (f, (d, _)) in fine.iter().enumerate() {
                        fine_of[*d] = f as u32;
                    }
                }
                Plan {
                    share,
                    taps: atlas.taps(rest, k),
                    texel_dep: &values.texel_dep,
                    dep: &values.dep,
                    dep_off,
                    tile_live,
                    layer: pyramid.dependent.get(k as usize),
                    fine_of,
                    fine: fine.into_iter().map(|(_, c)| c).collect(),
                    n: pyramid.hemisphere,
                    keep: 1.0 - b,
                }
            })
            .collect(),
    };
    let texel = |c: usize, t: usize| -> [f32; 4] {
        let mut col = Vec3::ZERO;
        for (share, ti) in &texel_indep {
            col += *share * Vec3::from(ti[t]);
        }
        for plan in &plans {
            if plan.tile_live[c] && plan.texel_dep[t / 64] & (1 << (t % 64)) != 0 {
                let (idx, w) = (plan.taps.idx[t], plan.taps.w[t]);
                if plan.fine.is_empty() {
                    for q in 0..4 {
                        let d = plan.dep[idx[q] as usize];
                        if d != NO_DEPENDENT {
                            col += (plan.share * w[q]) * Vec3::from(plan.dep_off[d as usize]);
                        }
                    }
                } else {
                    for q in 0..4 {
                        let d = plan.dep[idx[q] as usize];
                        if d != NO_DEPENDENT {
                            col += (plan.share * w[q]) * plan.offset(d as usize, geometry.point[t], cam);
                        }
                    }
                }
            }
        }
        [col.x, col.y, col.z, 1.0]
    };
    let tile = atlas.tile() as usize;
    let per = tile * tile;
    let cells = rest.num_base_cells();
    let cols = size / tile;
    // One slab of tile rows per task: contiguous in the atlas, so tasks write disjoint memory.
    out.par_chunks_mut(tile * size).enumerate().for_each(|(row, slab)| {
        for col in 0..cols {
            let c = row * cols + col;
            for y in 0..tile {
                let line = &mut slab[y * size + col * tile..][..tile];
                if c >= cells {
                    line.fill([0.0; 4]);
                    continue;
                }
                if req.tiles.is_some_and(|t| !t[c]) {
                    continue;
                }
                let first = c * per + y * tile;
                for (x, o) in line.iter_mut().enumerate() {
                    *o = texel(c, first + x);
                }
            }
        }
    });
    for plan in plans {
        resolved.give_scratch(plan.dep_off);
    }
    Ok(depth)
}

/// Per frame, for one layer: what each cell with a hemisphere array adds to its independent
/// colour, (1 − b)·(shown − independent) with its array looked up (see [`lookup`]), into
/// `dep_off`; and per tile whether any cell it taps adds anything. Only groups the cull bound
/// cannot rule out are looked up; the others add nothing, and are zeroed only where a live tile
/// reads them. On a deformed surface the bounds (made at rest) do not hold, and every group is
/// looked up. Cells the camera is close to ([`FINE`]) are looked up per texel instead: they are
/// returned (index into `dep_off`, cell), their `dep_off` left 0, and make their tiles live.
/// Groups that no tile `wanted` marks taps are not looked up.
fn dependent_offsets(
    values: &LayerValues,
    pyramid: &Pyramid,
    k: u32,
    (surface, deformed, wanted): (&Surface, bool, Option<&[bool]>),
    cam: Vec3,
    b: f32,
    dep_off: &mut Vec<[f32; 3]>,
) -> (Vec<bool>, Vec<(usize, FineCell)>) {
    let n = pyramid.hemisphere;
    let empty = DependentLayer::new(n);
    let layer = pyramid.dependent.get(k as usize).unwrap_or(&empty);
    let groups = values.groups.len();
    let tiles = values.tile_group_start.len() - 1;
    let reachable = |g: usize| values.groups[g].1.is_some_and(|b| deformed || b.reachable_from(cam));
    // The groups looked up this frame, ascending: the reachable ones, of those the wanted tiles'
    // texels tap where only some tiles are refilled (their borders and hat taps reach into the
    // neighbouring cells' groups). The passes below visit these alone: a refill of a few tiles
    // costs what they need, not a pass over every group of the layer.
    let active: Vec<usize> = match wanted {
        Some(t) => {
            let mut a: Vec<usize> = (0..tiles)
                .into_par_iter()
                .filter(|&c| t[c])
                .flat_map_iter(|c| values.groups_of_tile(c).iter().map(|&g| g as usize))
                .collect();
            a.par_sort_unstable();
            a.dedup();
            a.into_par_iter().filter(|&g| reachable(g)).collect()
        }
        None => (0..groups).into_par_iter().filter(|&g| reachable(g)).collect(),
    };
    let mut reach = vec![false; groups];
    for &g in &active {
        reach[g] = true;
    }
    // Stale values from an earlier frame are never read: every cell a live tile reads is written.
    dep_off.resize(values.dep_cells.len(), [0.0; 3]);
    let mut slices: Vec<(usize, &mut [[f32; 3]])> = Vec::with_capacity(active.len());
    let (mut rest, mut at) = (dep_off.as_mut_slice(), 0usize);
    for &g in &active {
        let range = values.groups[g].0.clone();
        let (_, tail) = rest.split_at_mut(range.start - at);
        let (head, tail) = tail.split_at_mut(range.len());
        slices.push((g, head));
        (rest, at) = (tail, range.end);
    }
    // Groups with a cell close enough to be looked up per texel (deformed: their bounds do not
    // hold, every cell is checked); usually none, and then the pass below is the per-cell one.
    let near = |g: usize| match &values.groups[g].1 {
        Some(bound) if !deformed => {
            values.group_side[g] * n as f32 > FINE * ((cam - bound.centre).length() - bound.radius)
        }
        _ => true,
    };
    let fine_at = |d: usize, centre: Vec3| values.rest_side[d] * n as f32 > FINE * (cam - centre).length();
    let frame_centre = |d: usize| {
        if deformed {
            frame_and_centre(surface, values.dep_cells[d].1, k)
        } else {
            (values.rest_frames[d], values.rest_centres[d])
        }
    };
    // Reachable groups, in two passes per group: first every cell's taps, then the array reads,
    // independent of each other so that many cache misses into the (large) dependent layer are
    // in flight at once. A group changes when any cell's lookup runs, or a cell is per texel.
    let looked_up: Vec<(usize, bool, bool)> = slices
        .par_iter_mut()
        .map_init(Vec::new, |looked, (g, slice)| {
            let g = *g;
            looked.clear();
            let (is_near, mut any_fine) = (near(g), false);
            for (j, d) in values.groups[g].0.clone().enumerate() {
                let (frame, centre) = frame_centre(d);
                slice[j] = [0.0; 3];
                if is_near && fine_at(d, centre) {
                    any_fine = true;
                } else if let Some(taps) = lookup(n, values.extent[d], &frame, centre, cam) {
                    looked.push((j, d, taps));
                }
            }
            for (j, d, taps) in looked.iter() {
                let indep = values.indep[values.dep_cells_tap[*d]];
                let off = offset_at(layer, values.dep_cells[*d].0, taps, indep);
                slice[*j] = ((1.0 - b) * off).to_array();
            }
            (g, !looked.is_empty() || any_fine, is_near)
        })
        .collect();
    drop(slices);
    let mut changed = vec![false; groups];
    for &(g, c, _) in &looked_up {
        changed[g] = c;
    }
    let fine: Vec<(usize, FineCell)> = looked_up
        .par_iter()
        .filter(|x| x.2)
        .flat_map_iter(|&(g, _, _)| {
            values.groups[g].0.clone().filter_map(move |d| {
                let (frame, centre) = frame_centre(d);
                fine_at(d, centre).then(|| {
                    let (cell, extent) = (values.dep_cells[d].0, values.extent[d]);
                    (d, FineCell { cell, frame, extent, indep: values.indep[values.dep_cells_tap[d]] })
                })
            })
        })
        .collect();
    let tile_live: Vec<bool> = (0..tiles)
        .into_par_iter()
        .map(|c| wanted.is_none_or(|t| t[c]) && values.groups_of_tile(c).iter().any(|&g| changed[g as usize]))
        .collect();
    // Groups that were not looked up but that a live tile reads add nothing.
    let mut zero: Vec<usize> = (0..tiles)
        .filter(|&c| tile_live[c])
        .flat_map(|c| values.groups_of_tile(c).iter().map(|&g| g as usize))
        .filter(|&g| !reach[g])
        .collect();
    zero.sort_unstable();
    zero.dedup();
    for g in zero {
        dep_off[values.groups[g].0.clone()].fill([0.0; 3]);
    }
    (tile_live, fine)
}
