//! Views fill the cells they see (§6.1): each view adds its masked cell colours at its two
//! bracketing layers with its depth shares — to the independent pyramid, or, through its fades,
//! to the hemisphere arrays of the dependent one ([`super::splat`]). Beyond the report, a view's
//! cells can also be weighted by how well it sees them ([`Weighting::Footprint`]).

use super::partial::{Partial, PartialLayer};
use super::{Cursor, Entries, IndependentLayer, concat_owned, provenance};
use crate::error::Result;
use crate::geometry::lod::Lod;
use crate::geometry::surface::Surface;
use crate::view::View;
use glam::Vec2;
use rayon::prelude::*;

/// A view's entries at one layer: (layer, entries).
pub type IndependentPart = (u32, Entries);

/// One dependent view's contribution at one layer: per cell [m·r, m·g, m·b, m], its colour and
/// mask (the weights of [`super::splat`] are applied there, per element), and the view's depth
/// share at the layer.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct DependentPart {
    pub layer: u32,
    pub share: f32,
    pub entries: Entries,
}

impl DependentPart {
    pub fn bytes(&self) -> usize {
        self.entries.len() * 24
    }
}

/// How a view's cells count against other views' (DESIGN.md §4, "Captures").
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Weighting {
    /// Every view alike: depth share × mask (the report).
    Uniform,
    /// Also by the view's pixels per unit of surface at the cell, cos θ · r / z³ · fx·fy
    /// (foreshortening and distance, as ULR and mvs-texturing weigh views): a sharper view of a
    /// cell counts more than a grazing or distant one.
    Footprint,
}

impl crate::names::Named for Weighting {
    const PARAMETER: &'static str = "weighting";
    const NAMES: &'static [(&'static str, Weighting)] =
        &[("footprint", Weighting::Footprint), ("uniform", Weighting::Uniform)];
}

/// Per layer-0 cell a view sees, the weight of its pixels there (1 for uniform weighting): the
/// footprint at the cell's centre, shared by all its descendants (the angle and distance change
/// little within a layer-0 cell, and a per-cell estimate at fine layers would be noisy).
pub struct BaseWeights {
    cells: Vec<u64>,
    weight: Vec<f32>,
}

impl BaseWeights {
    pub fn new(surface: &Surface, view: &View, weighting: Weighting) -> BaseWeights {
        if weighting == Weighting::Uniform {
            return BaseWeights { cells: Vec::new(), weight: Vec::new() };
        }
        let cells: Vec<u64> = view.base_cells().into_iter().map(u64::from).collect();
        let cam = view.camera();
        let eye = cam.position();
        let ffxy = cam.fx() * cam.fy();
        let weight = match weighting {
            Weighting::Uniform => vec![1.0; cells.len()],
            Weighting::Footprint => cells
                .par_iter()
                .map(|&c| {
                    let p = surface.point(c as u32, Vec2::splat(0.5)).as_dvec3();
                    let (normal, _) = surface.frame(c as u32, Vec2::splat(0.5));
                    let to_cam = eye - p;
                    let r = to_cam.length().max(1e-12);
                    // Cells the view sees with the smooth normal turned away still count a little.
                    let cos = (normal.as_dvec3().dot(to_cam) / r).max(0.05);
                    let z = cam.to_camera(p).z.max(1e-9 * r);
                    (cos * r / (z * z * z) * ffxy / 1e6) as f32
                })
                .collect(),
        };
        BaseWeights { cells, weight }
    }

    /// A cursor for looking up the weights of ascending cells of one layer.
    pub fn lookup(&self, k: u32) -> BaseLookup<'_> {
        BaseLookup { base: self, cursor: Cursor::new(&self.cells), shift: 2 * k }
    }
}

pub struct BaseLookup<'a> {
    base: &'a BaseWeights,
    cursor: Cursor<'a>,
    shift: u32,
}

impl BaseLookup<'_> {
    /// The weight of layer-k cell `key` (ascending between calls).
    #[inline]
    pub fn weight(&mut self, key: u64) -> f32 {
        if self.base.cells.is_empty() {
            return 1.0;
        }
        self.cursor.find(key >> self.shift).map_or(1.0, |i| self.base.weight[i])
    }
}

/// The view's layers and depth shares with the level-of-detail `bias`, layers above `cap`
/// moved down to it (their shares added), zero shares dropped; ascending.
pub fn shares(view: &View, bias: f64, cap: u32) -> Vec<(u32, f32)> {
    let mut out: Vec<(u32, f32)> = Vec::with_capacity(2);
    for (k, w) in view.depth_weights_at(bias) {
        if w <= 0.0 {
            continue;
        }
        let k = k.min(cap);
        match out.iter_mut().find(|s| s.0 == k) {
            Some(s) => s.1 += w,
            None => out.push((k, w)),
        }
    }
    out
}

/// The layers a view's independent colours go to, with their depth shares: those of its depth
/// at the level of detail `lod`.
pub fn independent_shares(view: &View, lod: Lod) -> Vec<(u32, f32)> {
    shares(view, lod.fill_bias_at(view.depth()), u32::MAX)
}

/// A view's entries at `shares` (layer, weight): per layer (ascending) each seen cell's colour
/// and mask weighted by the layer's weight × the cell's base weight — from one pass over its
/// cache in parallel chunks.
fn entries_at(view: &View, shares: &[(u32, f32)], base: &BaseWeights) -> Result<Vec<Entries>> {
    let chunks = view.cell_chunks(&shares.iter().map(|s| s.0).collect::<Vec<_>>())?;
    let levels = chunks.layers().to_vec();
    let share_of: Vec<f32> = levels.iter().map(|k| shares.iter().find(|s| s.0 == *k).map_or(0.0, |s| s.1)).collect();
    let per_chunk: Vec<Vec<Entries>> = (0..chunks.len())
        .into_par_iter()
        .map(|c| {
            // Sized for the most cells the chunk can hold, so the lists never grow by copying.
            let mut out: Vec<Entries> = (0..levels.len()).map(|l| Vec::with_capacity(chunks.max_cells(c, l))).collect();
            let mut looks: Vec<BaseLookup<'_>> = levels.iter().map(|&k| base.lookup(k)).collect();
            chunks.visit(c, |level, key, rgb, m| {
                if m > 0.0 {
                    let w = share_of[level] * looks[level].weight(key);
                    out[level].push((key, entry(w, rgb, m)));
                }
            });
            out
        })
        .collect();
    // Per level, the chunks' lists (moved, so each is freed once joined).
    let mut by_level: Vec<Vec<Entries>> = levels.iter().map(|_| Vec::with_capacity(per_chunk.len())).collect();
    for lists in per_chunk {
        for (all, l) in by_level.iter_mut().zip(lists) {
            all.push(l);
        }
    }
    let mut joined: Vec<Option<Entries>> = by_level.into_iter().map(|l| Some(concat_owned(l))).collect();
    Ok(shares
        .iter()
        .map(|&(k, _)| {
            let level = levels.iter().position(|&x| x == k).expect("a layer asked for");
            joined[level].take().unwrap_or_default()
        })
        .collect())
}

/// Independent contributions of a view at its bracketing layers (of its depth at the level of
/// detail `lod`; depth share 1 − f and f, times the base weights).
pub fn independent_parts(view: &View, lod: Lod, base: &BaseWeights) -> Result<Vec<IndependentPart>> {
    let s = independent_shares(view, lod);
    Ok(s.iter().map(|p| p.0).zip(entries_at(view, &s, base)?).collect())
}

/// Dependent contributions of a view at its bracketing layers (with `bias`), moved down to
/// `cap` where they lie above it.
pub fn dependent_parts(surface: &Surface, view: &View, bias: f64, cap: u32) -> Result<Vec<DependentPart>> {
    let s = shares(view, bias, cap);
    let unit: Vec<(u32, f32)> = s.iter().map(|p| (p.0, 1.0)).collect();
    let base = BaseWeights::new(surface, view, Weighting::Uniform);
    let eye = view.camera().position();
    Ok(s.iter()
        .zip(entries_at(view, &unit, &base)?)
        .map(|(&(layer, share), entries)| DependentPart {
            layer,
            share,
            entries: super::missed::add_missed(surface, eye, layer, entries),
        })
        .collect())
}

/// The independent sums of every layer from photos that keep no parts: one view at a
/// time, its entries at its layers added (one pass over its cache, [`add_into`]), in view order,
/// into a dense buffer per layer over the cells of the layer-0 cells the views see. The peak
/// holds those buffers, however many photos there are; the sums are f32, deterministic (view
/// order). `base` holds each view's base weights; `paint`, if given, one colour per view that
/// replaces its cells' colours (the coverage pyramid), their weights kept. `visit(i, view)` sees
/// each view with its raster first (what else a caller makes of a released view, made in the
/// same pass).
pub fn accumulate_streamed(
    views: &[&View],
    base: &[BaseWeights],
    paint: Option<&[[f32; 3]]>,
    lod: Lod,
    layers: u32,
    num_base: usize,
    mut visit: impl FnMut(usize, &View) -> Result<()>,
) -> Result<Partial> {
    let mut sums = StreamedSums::new(views, layers, num_base);
    // Released views are rasterised again one at a time (the next beside this one's sums).
    crate::view::for_each_restored(views, |i, v| {
        visit(i, v)?;
        sums.add(v, &independent_shares(v, lod), &base[i], paint.map(|p| p[i]))
    })?;
    Ok(sums.finish())
}

/// The dense sums of [`accumulate_streamed`], a view at a time.
pub struct StreamedSums {
    /// Per layer-0 cell, its place among the seen ones (`u32::MAX`: unseen).
    slot: Vec<u32>,
    seen: Vec<u32>,
    /// One dense buffer per layer some view fills, made when first needed.
    bufs: Vec<Vec<[f32; 4]>>,
    layers: u32,
}

impl StreamedSums {
    /// Sums over the cells the `views` see, of layers 0..=`layers`.
    pub fn new(views: &[&View], layers: u32, num_base: usize) -> StreamedSums {
        const UNSEEN: u32 = u32::MAX;
        let mut slot = vec![UNSEEN; num_base];
        for v in views {
            for c in v.base_cells() {
                slot[c as usize] = 0;
            }
        }
        let mut seen: Vec<u32> = Vec::new();
        for (c, s) in slot.iter_mut().enumerate() {
            if *s != UNSEEN {
                *s = seen.len() as u32;
                seen.push(c as u32);
            }
        }
        StreamedSums { slot, seen, bufs: (0..=layers).map(|_| Vec::new()).collect(), layers }
    }

    /// Adds a view (one of those it was made for, with its raster) at its `shares`.
    pub fn add(&mut self, v: &View, shares: &[(u32, f32)], base: &BaseWeights, paint: Option<[f32; 3]>) -> Result<()> {
        let s: Vec<(u32, f32)> = shares.iter().copied().filter(|p| p.0 <= self.layers).collect();
        for &(k, _) in &s {
            if self.bufs[k as usize].is_empty() {
                self.bufs[k as usize] = vec![[0.0; 4]; self.seen.len() << (2 * k)];
            }
        }
        add_into(v, &s, base, paint, &self.slot, &mut self.bufs)
    }

    /// The sums of the cells some view reached.
    pub fn finish(self) -> Partial {
        let mut out = Partial { layers: Vec::with_capacity(self.layers as usize + 1) };
        for (k, buf) in self.bufs.into_iter().enumerate() {
            let per = 1usize << (2 * k);
            let mut layer = PartialLayer::default();
            for (j, cells) in buf.chunks(per).enumerate() {
                let first = (self.seen[j] as u64) << (2 * k);
                for (local, s) in cells.iter().enumerate() {
                    if s[3] > 0.0 {
                        layer.keys.push(first + local as u64);
                        layer.sums.push(*s);
                    }
                }
            }
            out.layers.push(layer);
        }
        out
    }
}

/// Adds a view's entries at its `shares` (layer, weight × base weight) into the dense buffers of
/// [`accumulate_streamed`] straight from its cache, one pass over it for all its layers, in
/// parallel over its chunks: a cell's place in a buffer rises with its key, so each chunk (whole
/// cells, ascending) owns its own stretch of each, and no list of entries is made (on this
/// machine the fresh pages of such lists cost more than the sums).
fn add_into(
    view: &View,
    shares: &[(u32, f32)],
    base: &BaseWeights,
    paint: Option<[f32; 3]>,
    slot: &[u32],
    bufs: &mut [Vec<[f32; 4]>],
) -> Result<()> {
    if shares.is_empty() {
        return Ok(());
    }
    let chunks = view.cell_chunks(&shares.iter().map(|s| s.0).collect::<Vec<_>>())?;
    if chunks.is_empty() {
        return Ok(());
    }
    let levels = chunks.layers().to_vec();
    let at = |key: u64, k: u32| {
        let per = 1usize << (2 * k);
        slot[(key >> (2 * k)) as usize] as usize * per + (key as usize & (per - 1))
    };
    // Per chunk, per level: (offset of its piece, piece).
    type Pieces<'a> = Vec<(usize, &'a mut [[f32; 4]])>;
    let mut pieces: Vec<Pieces<'_>> = (0..chunks.len()).map(|_| Vec::new()).collect();
    let mut wanted: Vec<Option<&mut Vec<[f32; 4]>>> = bufs.iter_mut().map(Some).collect();
    for (l, &k) in levels.iter().enumerate() {
        let buf = wanted[k as usize].take().expect("each layer once");
        let mut cuts: Vec<usize> = (0..chunks.len()).map(|c| at(chunks.first_key(c, l), k)).collect();
        cuts[0] = 0;
        cuts.push(buf.len());
        for (c, piece) in super::split_at_cuts(buf, &cuts).into_iter().enumerate() {
            pieces[c].push((cuts[c], piece));
        }
    }
    let share_of: Vec<f32> = levels.iter().map(|k| shares.iter().find(|s| s.0 == *k).map_or(0.0, |s| s.1)).collect();
    pieces.into_par_iter().enumerate().for_each(|(c, mut mine)| {
        let mut looks: Vec<BaseLookup<'_>> = levels.iter().map(|&k| base.lookup(k)).collect();
        chunks.visit(c, |l, key, rgb, m| {
            if m > 0.0 {
                let e = entry(share_of[l] * looks[l].weight(key), paint.unwrap_or(rgb), m);
                let (offset, piece) = &mut mine[l];
                let b = &mut piece[at(key, levels[l]) - *offset];
                for ch in 0..4 {
                    b[ch] += e[ch];
                }
            }
        });
    });
    Ok(())
}

/// A view cell's contribution at a layer where the view's weight is `w` (depth share × base
/// weight): its colour and mask `m` weighted by w·m.
#[inline]
pub fn entry(w: f32, rgb: [f32; 3], m: f32) -> [f32; 4] {
    let wm = w * m;
    [wm * rgb[0], wm * rgb[1], wm * rgb[2], wm]
}

/// The views' summed contributions at one layer: per key (ascending) [Σ w·m·r, Σ w·m·g, Σ w·m·b,
/// Σ w·m], kept between builds so re-imaging a view only adds its change.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Sums {
    pub keys: Vec<u64>,
    pub sums: Vec<[f64; 4]>,
}

impl Sums {
    /// The layer's view cells: colour = Σ w·m·c / Σ w·m.
    pub fn to_layer(&self) -> IndependentLayer {
        IndependentLayer {
            keys: self.keys.clone(),
            rgb: self.sums.iter().map(colour).collect(),
            weight: self.sums.iter().map(|s| s[3] as f32).collect(),
            provenance: vec![provenance::VIEW; self.keys.len()],
        }
    }
}

#[inline]
pub fn colour(s: &[f64; 4]) -> [f32; 3] {
    [(s[0] / s[3]) as f32, (s[1] / s[3]) as f32, (s[2] / s[3]) as f32]
}

/// Sums the parts of all views per layer. Each part is sorted by key; the key range is cut into
/// chunks summed densely in parallel, each key's values added in view order, so the result is
/// deterministic. Cells with zero total weight are dropped.
pub fn accumulate_independent(parts: &[&[IndependentPart]], layers: u32) -> Vec<Sums> {
    (0..=layers).map(|k| accumulate_independent_at(parts, k)).collect()
}

/// [`accumulate_independent`] of one layer.
pub fn accumulate_independent_at(parts: &[&[IndependentPart]], k: u32) -> Sums {
    let lists: Vec<&[(u64, [f32; 4])]> =
        parts.iter().flat_map(|p| p.iter().filter(|(l, _)| *l == k).map(|(_, e)| e.as_slice())).collect();
    accumulate_layer(&lists)
}

/// Largest key range summed densely by one task.
const CHUNK: u64 = 1 << 18;

fn accumulate_layer(lists: &[&[(u64, [f32; 4])]]) -> Sums {
    let Some(hi) = lists.iter().filter_map(|l| l.last().map(|e| e.0)).max() else {
        return Sums::default();
    };
    let lo = lists.iter().filter_map(|l| l.first().map(|e| e.0)).min().unwrap_or(0);
    let chunks: Vec<Sums> = (lo / CHUNK..=hi / CHUNK)
        .into_par_iter()
        // One dense buffer per worker, cleared as it is read out: fresh zeroed pages for every
        // chunk would cost more than the sums.
        .map_init(
            || vec![[0.0f64; 4]; CHUNK as usize],
            |sums, c| {
                let (a, b) = (c * CHUNK, (c + 1) * CHUNK);
                let slices: Vec<&[(u64, [f32; 4])]> = lists
                    .iter()
                    .map(|l| &l[l.partition_point(|e| e.0 < a)..l.partition_point(|e| e.0 < b)])
                    .filter(|s| !s.is_empty())
                    .collect();
                let cap = slices.iter().map(|s| s.len()).sum::<usize>().min(CHUNK as usize);
                let mut out = Sums { keys: Vec::with_capacity(cap), sums: Vec::with_capacity(cap) };
                if slices.is_empty() {
                    return out;
                }
                let (mut first, mut last) = (CHUNK as usize, 0);
                for s in &slices {
                    first = first.min((s[0].0 - a) as usize);
                    last = last.max((s[s.len() - 1].0 - a) as usize);
                    for (key, v) in s.iter() {
                        let d = &mut sums[(key - a) as usize];
                        for i in 0..4 {
                            d[i] += v[i] as f64;
                        }
                    }
                }
                for (i, s) in sums[first..=last].iter_mut().enumerate() {
                    if s[3] > 0.0 {
                        out.keys.push(a + (first + i) as u64);
                        out.sums.push(*s);
                    }
                    *s = [0.0; 4];
                }
                out
            },
        )
        .collect();
    let (keys, sums): (Vec<Vec<u64>>, Vec<Vec<[f64; 4]>>) = chunks.into_iter().map(|c| (c.keys, c.sums)).unzip();
    Sums { keys: concat_owned(keys), sums: concat_owned(sums) }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn worked_example_shares_of_the_report() {
        // Views at depths 2.3 and 2.9 both give to layer 3 with shares 0.3 and 0.9: the cell's
        // colour is 0.3/1.2 of the first and 0.9/1.2 of the second.
        let a: Vec<IndependentPart> = vec![(2, vec![(7, [0.7, 0.0, 0.0, 0.7])]), (3, vec![(7, [0.3, 0.0, 0.0, 0.3])])];
        let b: Vec<IndependentPart> = vec![(2, vec![(7, [0.0, 0.1, 0.0, 0.1])]), (3, vec![(7, [0.0, 0.9, 0.0, 0.9])])];
        let layers: Vec<IndependentLayer> = accumulate_independent(&[&a, &b], 3).iter().map(Sums::to_layer).collect();
        let l3 = &layers[3];
        assert_eq!(l3.keys, vec![7]);
        assert!((l3.rgb[0][0] - 0.3 / 1.2).abs() < 1e-6 && (l3.rgb[0][1] - 0.9 / 1.2).abs() < 1e-6);
        assert!((l3.weight[0] - 1.2).abs() < 1e-6);
        assert!(layers[0].keys.is_empty() && layers[1].keys.is_empty());
    }
}
