//! The texture atlas of DESIGN.md §5: one T×T tile per layer-0 cell plus a 1-texel border filled
//! from the neighbouring cells (so bilinear filtering across a tile edge sees the neighbour), tiles
//! packed row-major into a square atlas. Everything here depends on the surface only, never on a
//! camera: each texel's surface site, and per layer the hat taps (cells and weights) that
//! reconstruct a value there — computed once per layer and reused for every frame.

use crate::error::{Error, Result};
use crate::geometry::cells;
use crate::geometry::surface::Surface;
use glam::{Vec2, Vec3};
use rayon::prelude::*;
use std::sync::OnceLock;

/// The default tile size keeps the atlas within about this many texels.
pub const DEFAULT_MAX_TEXELS: u64 = 4 << 20;
/// Largest atlas side accepted (the largest texture GPUs commonly take).
pub const MAX_SIZE: u32 = 16384;

/// Where a texel samples the surface: a layer-0 cell and (u, v) in it. Border texels sample the
/// neighbouring cell across the tile edge (their own cell where there is none).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Site {
    pub cell: u32,
    pub uv: Vec2,
}

/// Per texel, the ≤ 4 cells of one layer whose hat functions cover it and their weights (summing
/// to 1; unused taps have weight 0 and index 0). Indices point into `keys`.
pub struct Taps {
    pub keys: Vec<u64>,
    pub idx: Vec<[u32; 4]>,
    pub w: Vec<[f32; 4]>,
}

/// Per texel, a surface point and the smooth normal there.
pub struct TexelGeometry {
    pub point: Vec<Vec3>,
    pub normal: Vec<Vec3>,
}

pub struct Atlas {
    texels_per_cell: u32,
    cols: u32,
    size: u32,
    /// Texel t = c·tile² + y·tile + x is pixel (x, y) of cell c's tile.
    sites: Vec<Site>,
    taps: Vec<OnceLock<Taps>>,
    rest: OnceLock<TexelGeometry>,
}

/// The default tile size: 2^L (texels no coarser than the finest cells), capped so the atlas
/// holds about [`DEFAULT_MAX_TEXELS`].
pub fn default_texels_per_cell(surface: &Surface) -> u32 {
    default_texels_per_cell_at(surface.num_base_cells(), surface.layers())
}

/// [`default_texels_per_cell`] for `base_cells` layer-0 cells at L = `layers`.
pub fn default_texels_per_cell_at(base_cells: usize, layers: u32) -> u32 {
    let cap = ((DEFAULT_MAX_TEXELS as f64 / base_cells.max(1) as f64).sqrt() as u32).saturating_sub(2);
    (1u32 << layers.min(31)).min(cap).max(1)
}

/// Checks a tile size: (tiles per atlas row, atlas side) or an error when the atlas would exceed
/// [`MAX_SIZE`].
pub fn check_texels_per_cell(surface: &Surface, t: u32) -> Result<(u32, u32)> {
    if t == 0 {
        return Err(Error::Value("texels_per_cell must be at least 1, got 0".into()));
    }
    let c = surface.num_base_cells() as u64;
    let cols = (c as f64).sqrt().ceil() as u64;
    let size = cols * (t as u64 + 2);
    if size > MAX_SIZE as u64 {
        return Err(Error::Value(format!(
            "texels_per_cell = {t} makes a {size}×{size} atlas for {c} cells; at most {MAX_SIZE} per side \
             (use texels_per_cell ≤ {})",
            (MAX_SIZE as u64 / cols).saturating_sub(2)
        )));
    }
    Ok((cols as u32, size as u32))
}

/// Refuses an atlas whose texels, with what the texture updates keep per texel, would not fit
/// the memory available, before any is made. Per texel: its site (12 bytes), point and normal
/// (24), the taps of the two layers a texture blends (32 each; renders at other depths add 32 a
/// layer) and the peak of resolving one (96, see [`taps`]), the texture (16), its copy on the
/// adapter (16) and in the caller's array (16). (DTU with texels_per_cell = 40 asked for about
/// 60 GiB and was killed.)
fn check_atlas_memory(surface: &Surface, t: u32, size: u32) -> Result<()> {
    let texels = surface.num_base_cells() as u64 * u64::from(t + 2).pow(2);
    let items = [
        ("sites, points and normals", texels * 36),
        ("taps of two layers", texels * (2 * 32 + 96)),
        ("texture, on the adapter and returned", texels * 48),
    ];
    let lower =
        format!("use a smaller texels_per_cell (the default for this surface is {})", default_texels_per_cell(surface));
    crate::memory::check_new(&format!("a {size}×{size} texture atlas (texels_per_cell = {t})"), &items, &lower)
}

impl Atlas {
    pub fn new(surface: &Surface, texels_per_cell: Option<u32>) -> Result<Atlas> {
        let t = texels_per_cell.unwrap_or_else(|| default_texels_per_cell(surface));
        let (cols, size) = check_texels_per_cell(surface, t)?;
        check_atlas_memory(surface, t, size)?;
        let tile = t + 2;
        let per = (tile * tile) as usize;
        let sites = (0..surface.num_base_cells() * per)
            .into_par_iter()
            .map(|i| {
                let (cell, r) = ((i / per) as u32, (i % per) as u32);
                let (x, y) = (r % tile, r / tile);
                let uv = Vec2::new((x as f32 - 0.5) / t as f32, (y as f32 - 0.5) / t as f32);
                site(surface, cell, uv)
            })
            .collect();
        let taps = (0..=surface.layers()).map(|_| OnceLock::new()).collect();
        Ok(Atlas { texels_per_cell: t, cols, size, sites, taps, rest: OnceLock::new() })
    }

    pub fn texels_per_cell(&self) -> u32 {
        self.texels_per_cell
    }
    pub fn tile(&self) -> u32 {
        self.texels_per_cell + 2
    }
    /// Side of the square atlas in texels.
    pub fn size(&self) -> u32 {
        self.size
    }
    pub fn num_texels(&self) -> usize {
        self.sites.len()
    }
    pub fn sites(&self) -> &[Site] {
        &self.sites
    }
    /// Top-left texel of cell c's tile.
    pub fn tile_origin(&self, c: u32) -> (u32, u32) {
        ((c % self.cols) * self.tile(), (c / self.cols) * self.tile())
    }
    /// Atlas coordinates (texel units, origin top-left, texel centres at +0.5) of (u, v) in cell c.
    pub fn atlas_uv(&self, c: u32, uv: Vec2) -> Vec2 {
        let (ox, oy) = self.tile_origin(c);
        Vec2::new(ox as f32 + 1.0, oy as f32 + 1.0) + uv * self.texels_per_cell as f32
    }
    /// Texel index → atlas pixel index (row-major).
    #[inline]
    pub fn pixel(&self, t: usize) -> usize {
        let per = (self.tile() * self.tile()) as usize;
        let (c, r) = (t / per, (t % per) as u32);
        let (ox, oy) = self.tile_origin(c as u32);
        (oy + r / self.tile()) as usize * self.size as usize + (ox + r % self.tile()) as usize
    }

    /// Texel points and normals on the surface the atlas was made for (cached) or on a deformed
    /// copy of it (computed).
    pub fn geometry(&self, surface: &Surface, deformed: bool) -> TexelGeometryRef<'_> {
        if deformed {
            TexelGeometryRef::Owned(geometry(surface, &self.sites))
        } else {
            TexelGeometryRef::Cached(self.rest.get_or_init(|| geometry(surface, &self.sites)))
        }
    }

    /// The hat taps of layer k (computed on first use, then cached).
    pub fn taps(&self, surface: &Surface, k: u32) -> &Taps {
        self.taps[k as usize].get_or_init(|| taps(surface, &self.sites, k))
    }
}

pub enum TexelGeometryRef<'a> {
    Cached(&'a TexelGeometry),
    Owned(TexelGeometry),
}

impl std::ops::Deref for TexelGeometryRef<'_> {
    type Target = TexelGeometry;
    fn deref(&self) -> &TexelGeometry {
        match self {
            TexelGeometryRef::Cached(g) => g,
            TexelGeometryRef::Owned(g) => g,
        }
    }
}

fn geometry(surface: &Surface, sites: &[Site]) -> TexelGeometry {
    let (point, normal) =
        sites.par_iter().map(|s| (surface.point(s.cell, s.uv), surface.frame(s.cell, s.uv).0)).unzip();
    TexelGeometry { point, normal }
}

/// The site of (u, v) in cell c where (u, v) may lie half a texel outside [0, 1]²: across one edge
/// it is the mirror position inside the neighbour (through the adjacency, so across charts);
/// at tile corners, or where there is no neighbour, the nearest point of the cell itself.
pub fn site(surface: &Surface, cell: u32, uv: Vec2) -> Site {
    let out_u = !(0.0..=1.0).contains(&uv.x);
    let out_v = !(0.0..=1.0).contains(&uv.y);
    let clamped = Site { cell, uv: uv.clamp(Vec2::ZERO, Vec2::ONE) };
    if out_u == out_v {
        return clamped;
    }
    // Edge e (see surface::CORNER_UV), position p along it, distance d outside.
    let (edge, p, d) = if uv.y < 0.0 {
        (0u8, uv.x, -uv.y)
    } else if uv.x > 1.0 {
        (1, uv.y, uv.x - 1.0)
    } else if uv.y > 1.0 {
        (2, 1.0 - uv.x, uv.y - 1.0)
    } else {
        (3, 1.0 - uv.y, -uv.x)
    };
    let Some(nb) = surface.neighbour(cell, edge) else { return clamped };
    let q = if nb.same_direction { p } else { 1.0 - p };
    let uv2 = match nb.edge {
        0 => Vec2::new(q, d),
        1 => Vec2::new(1.0 - d, q),
        2 => Vec2::new(1.0 - q, 1.0 - d),
        _ => Vec2::new(d, 1.0 - q),
    };
    Site { cell: nb.cell, uv: uv2.clamp(Vec2::ZERO, Vec2::ONE) }
}

/// The hat reconstruction at a site, layer k: bilinear between the centres of the cell containing
/// it and its neighbours towards the site (across chart edges through the adjacency). The
/// diagonal neighbour is used only where both paths to it agree (a regular corner); elsewhere
/// (irregular corners, boundaries) the remaining weights are normalised.
pub fn hat_taps(surface: &Surface, site: Site, k: u32) -> [(u64, f32); 4] {
    let n = (1u32 << k) as f32;
    let (x, y) = (site.uv.x * n, site.uv.y * n);
    let (i, j) = (cells::cell_index(site.uv.x, k), cells::cell_index(site.uv.y, k));
    let (fx, fy) = (x - i as f32 - 0.5, y - j as f32 - 0.5);
    let (du, dv) = (if fx >= 0.0 { 0u8 } else { 2 }, if fy >= 0.0 { 1u8 } else { 3 });
    let (a, b) = (fx.abs(), fy.abs());
    let own = cells::key(site.cell, i, j, k);
    let side_u = surface.step(own, k, du);
    let side_v = surface.step(own, k, dv);
    let via_u = side_u.and_then(|(key, map)| surface.step(key, k, map.apply(dv))).map(|s| s.0);
    let via_v = side_v.and_then(|(key, map)| surface.step(key, k, map.apply(du))).map(|s| s.0);
    let diag = match (via_u, via_v) {
        (Some(p), Some(q)) if p == q => Some(p),
        _ => None,
    };
    let mut taps = [
        (own, (1.0 - a) * (1.0 - b)),
        side_u.map_or((own, 0.0), |s| (s.0, a * (1.0 - b))),
        side_v.map_or((own, 0.0), |s| (s.0, (1.0 - a) * b)),
        diag.map_or((own, 0.0), |d| (d, a * b)),
    ];
    let total: f32 = taps.iter().map(|t| t.1).sum();
    for t in taps.iter_mut() {
        t.1 /= total;
    }
    taps
}

fn taps(surface: &Surface, sites: &[Site], k: u32) -> Taps {
    // Exact-length collections throughout (a growing one peaks at twice its size), and the sorted
    // key copy shrunk to its distinct keys: per texel 96 bytes at the peak, 32 kept.
    let (near, w): (Vec<[u64; 4]>, Vec<[f32; 4]>) =
        sites.par_iter().map(|&s| hat_taps(surface, s, k)).map(|t| (t.map(|x| x.0), t.map(|x| x.1))).unzip();
    let mut keys: Vec<u64> = bytemuck::cast_slice::<[u64; 4], u64>(&near).to_vec();
    keys.par_sort_unstable();
    keys.dedup();
    keys.shrink_to_fit();
    let idx = near.par_iter().map(|t| t.map(|key| keys.binary_search(&key).unwrap_or(0) as u32)).collect();
    Taps { keys, idx, w }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::surface::tests::cube;

    #[test]
    fn hat_weights_are_a_partition_of_unity_and_bilinear_inside_a_chart() {
        let s = cube();
        let t = hat_taps(&s, Site { cell: 2, uv: Vec2::new(0.3, 0.6) }, 2);
        let total: f32 = t.iter().map(|x| x.1).sum();
        assert!((total - 1.0).abs() < 1e-6);
        // Layer 2: x = 1.2 → cell 1, fx = −0.3 (towards cell 0); y = 2.4 → cell 2, fy = −0.1.
        assert_eq!(t[0].0, cells::key(2, 1, 2, 2));
        assert!((t[0].1 - 0.7 * 0.9).abs() < 1e-6);
        assert_eq!(t[1].0, cells::key(2, 0, 2, 2));
        assert_eq!(t[3].0, cells::key(2, 0, 1, 2));
        assert!((t[3].1 - 0.3 * 0.1).abs() < 1e-6);
    }

    #[test]
    fn cube_corners_are_irregular_and_renormalised() {
        // Valence-3 corner: the diagonal neighbour does not exist; three taps share the weight.
        let s = cube();
        let t = hat_taps(&s, Site { cell: 0, uv: Vec2::new(0.0, 0.0) }, 0);
        let nonzero: Vec<_> = t.iter().filter(|x| x.1 > 0.0).collect();
        assert_eq!(nonzero.len(), 3);
        for x in nonzero {
            assert!((x.1 - 1.0 / 3.0).abs() < 1e-6);
        }
    }

    #[test]
    fn border_texels_sample_the_neighbouring_cell() {
        let s = cube();
        for c in 0..6u32 {
            for e in 0..4u8 {
                let uv =
                    [Vec2::new(0.5, -0.1), Vec2::new(1.1, 0.5), Vec2::new(0.5, 1.1), Vec2::new(-0.1, 0.5)][e as usize];
                let site = site(&s, c, uv);
                let nb = s.neighbour(c, e).unwrap();
                assert_eq!(site.cell, nb.cell);
                // The sampled point lies outside the cell by the same small distance as asked.
                let inner = s.point(c, uv.clamp(Vec2::ZERO, Vec2::ONE));
                let d = s.point(site.cell, site.uv).distance(inner);
                assert!((d - 0.1).abs() < 1e-5, "cell {c} edge {e}: {d}");
            }
        }
    }

    #[test]
    fn tiles_fill_a_square_atlas_without_overlap() {
        let s = cube();
        let a = Atlas::new(&s, Some(4)).unwrap();
        assert_eq!((a.tile(), a.size()), (6, 18));
        let mut seen = vec![false; (a.size() * a.size()) as usize];
        for t in 0..a.num_texels() {
            assert!(!std::mem::replace(&mut seen[a.pixel(t)], true));
        }
        assert!(Atlas::new(&s, Some(0)).is_err());
        assert!(Atlas::new(&s, Some(20000)).is_err());
    }
}
