//! Per-texel reconstruction (DESIGN.md §5): for a camera, its depth d picks layers ⌊d⌋ and
//! ⌊d⌋ + 1; at every texel the hat functions of both layers reconstruct the independent colour
//! and, looking the direction to the camera up in each contributing cell's hemisphere array (in
//! that cell's own frame), the dependent colour; the blend function mixes the two.
//!
//! The cost per frame is a flat pass over the texels with ≤ 8 taps each: it depends on the atlas
//! size, not on how many views went into the pyramids. Everything camera-independent — the taps
//! ([`crate::atlas`]) and the per-tap cell values ([`Resolved`]) — is computed once.

use crate::atlas::{Atlas, TexelGeometry};
use crate::camera::Camera;
use crate::error::{Error, Result};
use crate::hemisphere::{self, Frame};
use crate::pyramid::{Pyramid, cell_frame, upsample::independent_at_sorted};
use crate::surface::Surface;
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

impl std::str::FromStr for Mode {
    type Err = Error;
    fn from_str(s: &str) -> Result<Mode> {
        match s {
            "full" => Ok(Mode::Full),
            "independent" => Ok(Mode::Independent),
            "dependent" => Ok(Mode::Dependent),
            "coverage" => Ok(Mode::Coverage),
            _ => Err(Error::Value(format!(
                "mode must be \"full\", \"independent\", \"dependent\" or \"coverage\", got {s:?}"
            ))),
        }
    }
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
    /// Per `dep_cells`, the element range [a0, a1] × [b0, b1] holding any weight: a camera
    /// direction whose bilinear taps all fall outside sees the independent colour, and the array
    /// is not read at all (a view's extreme points usually leave most of the disk empty).
    extent: Vec<[u8; 4]>,
}

/// Frame and centre of a layer-k cell on `surface`.
fn frame_and_centre(surface: &Surface, key: u64, k: u32) -> (Frame, Vec3) {
    let (c, i, j) = crate::cells::unkey(key, k);
    (cell_frame(surface, key, k), surface.point(c, crate::pyramid::centre_uv(k, i, j)))
}

/// [a0, a1, b0, b1] of the elements with weight (element (a, b) at index a·n + b), or `None`.
fn weighted_extent(arr: &[[f32; 4]], n: u32) -> Option<[u8; 4]> {
    let mut x = [u8::MAX, 0, u8::MAX, 0];
    for (i, e) in arr.iter().enumerate() {
        if e[3] != 0.0 {
            let (a, b) = ((i as u32 / n) as u8, (i as u32 % n) as u8);
            x = [x[0].min(a), x[1].max(a), x[2].min(b), x[3].max(b)];
        }
    }
    (x[0] != u8::MAX).then_some(x)
}

/// Tap-cell values of one pyramid for one atlas, resolved per layer on first use.
pub struct Resolved {
    layers: Vec<OnceLock<LayerValues>>,
}

impl Resolved {
    pub fn new(layers: u32) -> Resolved {
        Resolved { layers: (0..=layers).map(|_| OnceLock::new()).collect() }
    }

    pub fn layer(&self, atlas: &Atlas, surface: &Surface, pyramid: &Pyramid, k: u32) -> &LayerValues {
        self.layers[k as usize].get_or_init(|| {
            let keys = &atlas.taps(surface, k).keys;
            let indep = independent_at_sorted(&pyramid.independent, surface, k, keys, pyramid.unseen_color);
            let (mut dep, mut dep_cells, mut dep_cells_tap) = (vec![NO_DEPENDENT; keys.len()], Vec::new(), Vec::new());
            let mut extent = Vec::new();
            let n = pyramid.hemisphere;
            if let Some(layer) = pyramid.dependent.get(k as usize) {
                let found: Vec<Option<(usize, [u8; 4])>> = keys
                    .par_iter()
                    .map(|&key| {
                        layer
                            .find(key)
                            .and_then(|i| weighted_extent(layer.array(i, (n * n) as usize), n).map(|x| (i, x)))
                    })
                    .collect();
                for (e, f) in found.into_iter().enumerate() {
                    // Arrays without any weight show the independent colour everywhere.
                    if let Some((i, x)) = f {
                        dep[e] = dep_cells.len() as u32;
                        dep_cells.push((i, keys[e]));
                        dep_cells_tap.push(e);
                        extent.push(x);
                    }
                }
            }
            let (rest_frames, rest_centres) =
                dep_cells.par_iter().map(|&(_, key)| frame_and_centre(surface, key, k)).unzip();
            let taps = atlas.taps(surface, k);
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
                extent,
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
    let layers = surface.layers();
    // An even subsample of the texels (about 100 per layer-0 cell on small surfaces).
    let stride = (atlas.num_texels() / 16384).max(1);
    let c = camera.position();
    let (w, h) = camera.size();
    let ffxy = camera.fx() * camera.fy();
    let s2 = (supersample * supersample) as f64;
    let zero = || (0.0f64, [0.0f64; crate::cells::MAX_LAYERS as usize + 1], 0usize);
    let (sum, visible, count) = (0..atlas.num_texels())
        .into_par_iter()
        .step_by(stride)
        .fold(zero, |(mut sum, mut vis, mut n), t| {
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
            (sum, vis, n)
        })
        .reduce(zero, |a, b| {
            let mut v = a.1;
            for (x, y) in v.iter_mut().zip(b.1) {
                *x += y;
            }
            (a.0 + b.0, v, a.2 + b.2)
        });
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

/// One layer's part of a frame: its share, taps, and per tap cell the colour to show — the
/// independent colour, or for cells with a hemisphere array `dep_col[dep[e]]`.
struct Plan<'a> {
    share: f32,
    taps: &'a crate::atlas::Taps,
    indep: &'a [[f32; 3]],
    texel_indep: &'a [[f32; 3]],
    texel_dep: &'a [u64],
    dep: &'a [u32],
    dep_col: Vec<[f32; 3]>,
}

/// The colour a cell with a hemisphere array shows to a camera at `cam`: its array looked up
/// bilinearly in the direction from the cell centre to the camera, in the cell's own frame, mixed
/// with the independent colour by the blend value. The direction is taken per cell, not per
/// texel: the camera depth picks layers whose cells cover about one image pixel, so across a
/// cell the direction changes by about one pixel's angle (more only when the depth is clamped
/// at L), far below the resolution of an n×n hemisphere array.
fn dependent_colour(
    arr: &[[f32; 4]],
    n: u32,
    extent: [u8; 4],
    frame: &Frame,
    centre: Vec3,
    cam: Vec3,
    indep: [f32; 3],
) -> Vec3 {
    let omega = (cam - centre).normalize_or_zero();
    let st = hemisphere::to_disk(frame.to_local(omega));
    let taps = hemisphere::bilinear(n, st);
    // Taps (a0, b0), (a1, b0), (a0, b1), (a1, b1): all outside the weighted extent → no weight.
    let (a0, b0) = ((taps[0].0 as u32 / n) as u8, (taps[0].0 as u32 % n) as u8);
    let (a1, b1) = ((taps[3].0 as u32 / n) as u8, (taps[3].0 as u32 % n) as u8);
    if a1 < extent[0] || a0 > extent[1] || b1 < extent[2] || b0 > extent[3] {
        return Vec3::from(indep);
    }
    // (P, a) interpolate linearly, and so does the colour they show, P + (1 − a)·independent.
    let mut e = [0.0f32; 4];
    for (ix, w) in taps {
        for (x, v) in e.iter_mut().zip(arr[ix]) {
            *x += w * v;
        }
    }
    Vec3::from(crate::pyramid::fill::shown(e, indep))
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
}

/// Refills the atlas for a camera: (size², RGBA) with alpha 1 on every tile texel (borders
/// included) and 0 on unused atlas texels, and the camera depth used. `rest` is the surface the
/// pyramid and atlas were made on.
pub fn texture(
    atlas: &Atlas,
    rest: &Surface,
    pyramid: &Pyramid,
    resolved: &Resolved,
    req: &Request<'_>,
) -> Result<(Vec<[f32; 4]>, f64)> {
    let surface = req.surface;
    let geometry = atlas.geometry(surface, req.deformed);
    let depth = camera_depth(atlas, surface, &geometry, req.camera, req.supersample).unwrap_or(0.0);
    let layers = rest.layers();
    let i = (depth.floor() as u32).min(layers);
    let f = (depth - i as f64) as f32;
    let mut shares = vec![(i, 1.0 - f)];
    if f > 0.0 && i < layers {
        shares.push((i + 1, f));
    }
    let n = pyramid.hemisphere;
    let n2 = (n * n) as usize;
    let cam = req.camera.position().as_vec3();
    // What a cell with dependent data shows: the dependent colour, or its mix with the
    // independent one; independent modes never look at the arrays.
    let mix = match req.mode {
        Mode::Dependent => Some(0.0),
        Mode::Full if req.blend < 1.0 => Some(req.blend),
        _ => None,
    };
    let plans: Vec<Plan<'_>> = shares
        .iter()
        .map(|&(k, share)| {
            let values = resolved.layer(atlas, rest, pyramid, k);
            let data = pyramid.dependent.get(k as usize).map_or(&[][..], |l| l.data.as_slice());
            let dep_col = match mix {
                None => Vec::new(),
                Some(b) => values
                    .dep_cells
                    .par_iter()
                    .enumerate()
                    .map(|(d, &(cell, key))| {
                        let (frame, centre) = if req.deformed {
                            frame_and_centre(surface, key, k)
                        } else {
                            (values.rest_frames[d], values.rest_centres[d])
                        };
                        let e = values.dep_cells_tap[d];
                        let ind = Vec3::from(values.indep[e]);
                        // Back-facing cells show their independent colour: no lookup.
                        let c = if frame.normal.dot(cam - centre) > 0.0 {
                            let dc = dependent_colour(
                                &data[cell * n2..(cell + 1) * n2],
                                n,
                                values.extent[d],
                                &frame,
                                centre,
                                cam,
                                values.indep[e],
                            );
                            b * ind + (1.0 - b) * dc
                        } else {
                            ind
                        };
                        c.to_array()
                    })
                    .collect(),
            };
            Plan {
                share,
                taps: atlas.taps(rest, k),
                indep: &values.indep,
                texel_indep: &values.texel_indep,
                texel_dep: &values.texel_dep,
                dep: &values.dep,
                dep_col,
            }
        })
        .collect();
    let texel = |t: usize| -> [f32; 4] {
        let mut c = Vec3::ZERO;
        for plan in &plans {
            if plan.dep_col.is_empty() || plan.texel_dep[t / 64] & (1 << (t % 64)) == 0 {
                c += plan.share * Vec3::from(plan.texel_indep[t]);
            } else {
                let (idx, w) = (plan.taps.idx[t], plan.taps.w[t]);
                for q in 0..4 {
                    let e = idx[q] as usize;
                    let d = plan.dep[e];
                    let v = if d == NO_DEPENDENT { plan.indep[e] } else { plan.dep_col[d as usize] };
                    c += (w[q] * plan.share) * Vec3::from(v);
                }
            }
        }
        [c.x, c.y, c.z, 1.0]
    };
    let size = atlas.size() as usize;
    let tile = atlas.tile() as usize;
    let per = tile * tile;
    let cells = rest.num_base_cells();
    let cols = size / tile;
    let mut out = vec![[0.0f32; 4]; size * size];
    // One slab of tile rows per task: contiguous in the atlas, so tasks write disjoint memory.
    out.par_chunks_mut(tile * size).enumerate().for_each(|(row, slab)| {
        for col in 0..cols {
            let c = row * cols + col;
            if c >= cells {
                break;
            }
            for r in 0..per {
                let (x, y) = (r % tile, r / tile);
                slab[y * size + col * tile + x] = texel(c * per + r);
            }
        }
    });
    Ok((out, depth))
}
