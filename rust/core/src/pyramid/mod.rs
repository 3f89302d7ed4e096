//! The intermediate data of §5–§6 (DESIGN.md §4): per layer, a view-independent colour per cell
//! and a view-dependent n×n hemisphere array per cell, stored sparsely — only cells that views,
//! flood fill or filtering reached. Cells above those (finer layers) read the hat-reconstructed
//! value of the layer below ("upsampled"), materialised only when asked.
//!
//! Build order (top-down, L → 0): views fill the cells they see ([`fill`]), flood fill reaches
//! missing neighbours within a distance limit ([`flood`]), filtering brings layer k + 1 down to
//! still-missing cells ([`filter`]); then bottom-up, cells still missing take the upsampled value
//! ([`upsample`]). Every cell records its [`provenance`].

pub mod assemble;
pub mod dependent;
pub mod fill;
pub mod filter;
pub mod flood;
pub mod missed;
pub mod partial;
pub mod reimage;
pub mod splat;
pub mod upsample;

use crate::directions::hemisphere::Frame;
use crate::geometry::surface::Surface;
use glam::Vec2;

/// One view's weighted colours at one layer: (key, [w·m·r, w·m·g, w·m·b, w·m]) in key order.
pub type Entries = Vec<(u64, [f32; 4])>;

/// Where a cell's value came from.
/// An output n² array and two scratch ones, for the per-cell functions of flood fill and
/// filtering.
pub type Arrays<'a> = (&'a mut [[f32; 4]], &'a mut [[f32; 4]], &'a mut [[f32; 4]]);

pub mod provenance {
    /// No view reached the cell at any layer: it holds `unseen_color`.
    pub const UNSEEN: u8 = 0;
    /// A view saw the cell.
    pub const VIEW: u8 = 1;
    /// Flood fill from neighbouring cells of the same layer.
    pub const FLOOD: u8 = 2;
    /// Filtered (area-weighted mean) from the four children at the next finer layer.
    pub const FILTERED: u8 = 3;
    /// Hat-reconstructed from the next coarser layer.
    pub const UPSAMPLED: u8 = 4;
    pub const NAMES: [&str; 5] = ["unseen", "view", "flood", "filtered", "upsampled"];
}

/// One layer of independent colours, sparse: `keys` ascending, values parallel to them.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct IndependentLayer {
    pub keys: Vec<u64>,
    pub rgb: Vec<[f32; 3]>,
    /// Total view weight behind the value (Σ depth share × mask for view cells; the same
    /// average as the colour for flood, filtered and upsampled cells).
    pub weight: Vec<f32>,
    pub provenance: Vec<u8>,
}

impl IndependentLayer {
    pub fn find(&self, key: u64) -> Option<usize> {
        self.keys.binary_search(&key).ok()
    }
    pub fn len(&self) -> usize {
        self.keys.len()
    }
    pub fn is_empty(&self) -> bool {
        self.keys.is_empty()
    }
}

pub use dependent::DependentLayer;

/// A set of cell keys of one layer: a bitmap where the layer is small enough (2^31 cells, a
/// 256 MiB bitmap at most, allocated lazily by the OS), a hash set beyond.
pub enum CellSet {
    Bits(Vec<u64>),
    Hash(rustc_hash::FxHashSet<u64>),
}

impl CellSet {
    pub fn new(num_cells: u64) -> CellSet {
        if num_cells <= 1 << 31 {
            CellSet::Bits(vec![0; num_cells.div_ceil(64) as usize])
        } else {
            CellSet::Hash(Default::default())
        }
    }
    #[inline]
    pub fn insert(&mut self, key: u64) {
        match self {
            CellSet::Bits(b) => b[(key >> 6) as usize] |= 1 << (key & 63),
            CellSet::Hash(h) => {
                h.insert(key);
            }
        }
    }
    #[inline]
    pub fn contains(&self, key: u64) -> bool {
        match self {
            CellSet::Bits(b) => b.get((key >> 6) as usize).is_some_and(|w| w & (1 << (key & 63)) != 0),
            CellSet::Hash(h) => h.contains(&key),
        }
    }
}

/// A forward search in sorted keys for non-decreasing queries: gallops from the last match, so a
/// pass over sorted queries costs about one merge walk, not a binary search per query.
pub(crate) struct Cursor<'a> {
    keys: &'a [u64],
    at: usize,
}

impl<'a> Cursor<'a> {
    pub(crate) fn new(keys: &'a [u64]) -> Cursor<'a> {
        Cursor { keys, at: usize::MAX }
    }
    pub(crate) fn find(&mut self, q: u64) -> Option<usize> {
        let keys = self.keys;
        if self.at == usize::MAX {
            self.at = keys.partition_point(|&k| k < q);
        }
        let mut step = 1;
        while self.at + step < keys.len() && keys[self.at + step] < q {
            self.at += step;
            step *= 2;
        }
        while self.at < keys.len() && keys[self.at] < q {
            self.at += 1;
        }
        (self.at < keys.len() && keys[self.at] == q).then_some(self.at)
    }
}

/// The lists one after another, in one allocation of the exact size (lists built in parallel
/// pieces are joined without growing by copying).
pub fn concat<'a, T: Copy + 'a, I>(lists: I) -> Vec<T>
where
    I: IntoIterator<Item = &'a [T]>,
    I::IntoIter: Clone,
{
    let lists = lists.into_iter();
    let mut out = Vec::with_capacity(lists.clone().map(<[T]>::len).sum());
    for l in lists {
        out.extend_from_slice(l);
    }
    out
}

/// [`concat`] of owned lists, each freed as soon as it is copied: the peak is the result plus one
/// list, not twice the result.
pub fn concat_owned<T: Copy>(lists: Vec<Vec<T>>) -> Vec<T> {
    let mut out = Vec::with_capacity(lists.iter().map(Vec::len).sum());
    for l in lists {
        out.extend_from_slice(&l);
    }
    out
}

/// Bytes one stored dependent cell takes besides its stored elements (8 bytes each, four f16):
/// its key, provenance, element offset and n² mask bits.
pub fn dependent_bytes_per_cell(n: u32) -> usize {
    8 + 1 + 8 + 8 * dependent::words(n)
}

/// The built intermediate data.
#[derive(Clone, Debug, PartialEq)]
pub struct Pyramid {
    pub hemisphere: u32,
    pub unseen_color: [f32; 3],
    pub independent: Vec<IndependentLayer>,
    /// Shared between builds that changed independent views only.
    pub dependent: std::sync::Arc<Vec<DependentLayer>>,
    /// The highest layer that holds hemisphere arrays: finer layers show their independent
    /// colour plus this layer's dependent offset (see [`crate::texture::recon`]).
    pub dependent_top: u32,
}

/// Centre (u, v) of a layer-k cell (i, j).
#[inline]
pub fn centre_uv(k: u32, i: u32, j: u32) -> Vec2 {
    let s = 1.0 / (1u32 << k) as f32;
    Vec2::new((i as f32 + 0.5) * s, (j as f32 + 0.5) * s)
}

/// The frame at the centre of a layer-k cell: the frame its hemisphere array is expressed in.
pub fn cell_frame(surface: &Surface, key: u64, k: u32) -> Frame {
    let (c, i, j) = crate::geometry::cells::unkey(key, k);
    let (normal, tangent) = surface.frame(c, centre_uv(k, i, j));
    Frame { normal, tangent }
}

/// Area of one layer-k cell (see [`Surface::cell_areas`]).
pub fn cell_area(surface: &Surface, key: u64, k: u32) -> f32 {
    let (c, i, j) = crate::geometry::cells::unkey(key, k);
    surface.cell_area(c, i, j, k)
}

impl Pyramid {
    pub fn layers(&self) -> u32 {
        self.independent.len() as u32 - 1
    }

    /// Stored cells at layer k by provenance, plus the upsampled and unseen counts implied by
    /// the layer-0 coverage, without materialising the layer: [unseen, view, flood, filtered,
    /// upsampled].
    pub fn provenance_counts(&self, surface: &Surface, k: u32) -> [u64; 5] {
        let mut out = [0u64; 5];
        for &p in &self.independent[k as usize].provenance {
            out[p as usize] += 1;
        }
        let reached = self.independent[0].len() as u64 * crate::geometry::cells::cells_per_base(k);
        let stored: u64 = out.iter().sum();
        out[provenance::UPSAMPLED as usize] = reached - stored;
        out[provenance::UNSEEN as usize] = surface.num_cells(k) - reached;
        out
    }

    /// Bytes held by the stored data.
    pub fn bytes(&self) -> usize {
        let i: usize = self.independent.iter().map(|l| l.len() * (8 + 12 + 4 + 1)).sum();
        let d: usize = self.dependent.iter().map(DependentLayer::bytes).sum();
        i + d
    }
}

/// Cuts `data` at `cuts` (non-decreasing, from 0 to `data.len()`): piece c is
/// `data[cuts[c]..cuts[c + 1]]`.
pub(crate) fn split_at_cuts<'a, T>(data: &'a mut [T], cuts: &[usize]) -> Vec<&'a mut [T]> {
    let mut out = Vec::with_capacity(cuts.len().saturating_sub(1));
    let mut rest = data;
    for w in cuts.windows(2) {
        let (head, tail) = std::mem::take(&mut rest).split_at_mut(w[1] - w[0]);
        out.push(head);
        rest = tail;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn split_at_cuts_gives_consecutive_pieces() {
        let mut data: Vec<u32> = (0..10).collect();
        let pieces = split_at_cuts(&mut data, &[0, 3, 3, 10]);
        let lens: Vec<usize> = pieces.iter().map(|p| p.len()).collect();
        assert_eq!(lens, vec![3, 0, 7]);
        assert_eq!(pieces[2][0], 3);
    }
}
