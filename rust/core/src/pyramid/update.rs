//! Incremental rebuild after a view is re-imaged (painting): the geometry did not change, so the
//! cells each view sees and the structure of the gap filling (which cells are flooded or filtered
//! from which) stay the same. Only the colours that depend on the changed cells are redone:
//! the view cells it sees, the flood cells next to them, and the filtered cells above them, layer
//! by layer down to 0.

use super::fill::{IndependentPart, Sums, colour};
use super::{IndependentLayer, provenance};
use crate::surface::Surface;
use rayon::prelude::*;
use std::ops::Range;

/// Where one view's part entries sit, layer by layer: the index of each entry's key in the
/// summed layer and in the pyramid's independent layer. Re-imaging keeps a view's keys, and
/// incremental builds keep both key sets, so a painted view finds them once and reuses them
/// until the next full build (no key searches per repaint).
pub struct Slots {
    layers: Vec<(Vec<u32>, Vec<u32>)>,
}

impl Slots {
    /// The slots of `part` in `sums` and `layers`; `None` if a key is missing from either.
    pub fn find(part: &[IndependentPart], sums: &[Sums], layers: &[IndependentLayer]) -> Option<Slots> {
        let mut out = Vec::with_capacity(part.len());
        for (k, entries) in part {
            let keys: Vec<u64> = entries.iter().map(|e| e.0).collect();
            let at = |within: &[u64]| -> Option<Vec<u32>> {
                positions(&keys, within).into_iter().map(|i| i.map(|i| i as u32)).collect()
            };
            out.push((at(&sums.get(*k as usize)?.keys)?, at(&layers.get(*k as usize)?.keys)?));
        }
        Some(Slots { layers: out })
    }
}

/// Replaces `old` by `new` (one view's parts, the same keys layer by layer, at `slots`) in `sums`.
/// Returns, per layer, (index in the sums, index in the independent layer) of the cells whose
/// sums changed, in key order; or `None` if the key sets differ (a mask went to or from zero
/// somewhere) and a full rebuild is needed.
pub fn swap_parts(
    sums: &mut [Sums],
    old: &[IndependentPart],
    new: &[IndependentPart],
    slots: &Slots,
) -> Option<Vec<Vec<(u32, u32)>>> {
    if old.len() != new.len() || old.len() != slots.layers.len() {
        return None;
    }
    for ((ko, eo), (kn, en)) in old.iter().zip(new) {
        if ko != kn || eo.len() != en.len() || eo.par_iter().zip(en).any(|(a, b)| a.0 != b.0) {
            return None;
        }
    }
    let mut changed = vec![Vec::new(); sums.len()];
    for (((k, eo), (_, en)), (in_sums, in_layer)) in old.iter().zip(new).zip(&slots.layers) {
        // Entries are in key order, so their slots increase: updated in parallel pieces.
        let pieces = split_sorted(&mut sums[*k as usize].sums, eo.len(), |i| in_sums[i] as usize);
        let found: Vec<Vec<(u32, u32)>> = pieces
            .into_par_iter()
            .map(|(items, offset, part)| {
                let mut out = Vec::new();
                for i in items {
                    let (o, n) = (eo[i].1, en[i].1);
                    if o != n {
                        let s = &mut part[in_sums[i] as usize - offset];
                        for c in 0..4 {
                            s[c] += n[c] as f64 - o[c] as f64;
                        }
                        out.push((in_sums[i], in_layer[i]));
                    }
                }
                out
            })
            .collect();
        changed[*k as usize].extend(found.into_iter().flatten());
    }
    Some(changed)
}

const NONE: u32 = u32::MAX;

/// Writes recomputed (index, colour, weight) values into a layer and records the indices. The
/// values come sorted by index (they are found in layer order), so they are written in parallel.
fn store(layer: &mut IndependentLayer, vals: Vec<(usize, [f32; 3], f32)>, dirty: &mut Vec<usize>) {
    if !vals.windows(2).all(|w| w[0].0 < w[1].0) {
        for &(i, rgb, w) in &vals {
            (layer.rgb[i], layer.weight[i]) = (rgb, w);
        }
    } else {
        let n = vals.len();
        split_sorted(&mut layer.rgb, n, |i| vals[i].0).into_par_iter().for_each(|(items, offset, part)| {
            for i in items {
                part[vals[i].0 - offset] = vals[i].1;
            }
        });
        split_sorted(&mut layer.weight, n, |i| vals[i].0).into_par_iter().for_each(|(items, offset, part)| {
            for i in items {
                part[vals[i].0 - offset] = vals[i].2;
            }
        });
    }
    dirty.extend(vals.iter().map(|v| v.0));
}

/// Cuts `data` into the pieces that equal shares of `n` items own, where item i updates
/// `data[at(i)]` and `at` increases strictly: (items, offset of the piece in `data`, piece), for
/// writing in parallel without overlap.
fn split_sorted<T>(data: &mut [T], n: usize, at: impl Fn(usize) -> usize) -> Vec<(Range<usize>, usize, &mut [T])> {
    let pieces = (4 * rayon::current_num_threads()).min(n).max(1);
    let mut out = Vec::with_capacity(pieces);
    let (mut rest, mut offset) = (data, 0usize);
    for p in 0..pieces {
        let (lo, hi) = (p * n / pieces, (p + 1) * n / pieces);
        let end = if hi < n { at(hi) } else { offset + rest.len() };
        let (head, tail) = std::mem::take(&mut rest).split_at_mut(end - offset);
        out.push((lo..hi, offset, head));
        (rest, offset) = (tail, end);
    }
    out
}

/// Per layer (below the top), each flood cell's index and the indices of its view neighbours
/// (up to 4, `NONE` for fewer): what its flooded value is the mean of. The cells and their
/// provenance do not change between incremental rebuilds, so this is found once and kept until
/// the next full build.
#[derive(Default)]
pub struct FloodSources {
    layers: Vec<Option<Vec<FloodSource>>>,
}

/// A flood cell's index and its view neighbours' indices.
type FloodSource = (u32, [u32; 4]);

impl FloodSources {
    /// Finds them for every layer below the top (all of a one-layer pyramid) right after a full
    /// build, so the first re-image is as fast as the next.
    pub fn prepare(surface: &Surface, layers: &[IndependentLayer]) -> FloodSources {
        let top = layers.len() - 1;
        let mut f = FloodSources::default();
        for (k, l) in layers.iter().enumerate() {
            if k < top || top == 0 {
                f.layer(surface, l, k as u32);
            }
        }
        f
    }

    fn layer(&mut self, surface: &Surface, l: &IndependentLayer, k: u32) -> &[FloodSource] {
        if self.layers.len() <= k as usize {
            self.layers.resize(k as usize + 1, None);
        }
        self.layers[k as usize].get_or_insert_with(|| {
            (0..l.len())
                .into_par_iter()
                .filter(|&i| l.provenance[i] == provenance::FLOOD)
                .map(|i| {
                    let mut nb = [NONE; 4];
                    let mut n = 0;
                    for d in 0..4u8 {
                        if let Some(j) = surface.step(l.keys[i], k, d).and_then(|(nk, _)| l.find(nk)) {
                            if l.provenance[j] == provenance::VIEW {
                                nb[n] = j as u32;
                                n += 1;
                            }
                        }
                    }
                    (i as u32, nb)
                })
                .collect()
        })
    }
}

/// Where each of the sorted `queries` stands in the sorted `keys`: merge walks (galloping over
/// long stretches no query asks for) instead of a binary search per query, in parallel over
/// chunks of the queries.
fn positions(queries: &[u64], keys: &[u64]) -> Vec<Option<usize>> {
    let chunk = queries.len().div_ceil(4 * rayon::current_num_threads()).max(1024);
    queries
        .par_chunks(chunk)
        .flat_map_iter(|qs| {
            let mut out = Vec::with_capacity(qs.len());
            let mut j = qs.first().map_or(0, |&q| keys.partition_point(|&k| k < q));
            for &q in qs {
                let mut step = 1;
                while j + step < keys.len() && keys[j + step] < q {
                    j += step;
                    step *= 2;
                }
                while j < keys.len() && keys[j] < q {
                    j += 1;
                }
                out.push((j < keys.len() && keys[j] == q).then_some(j));
            }
            out
        })
        .collect()
}

/// Recomputes, top-down, every stored independent colour that depends on the view cells in
/// `changed` (per layer, (index in the sums, index in the layer) sorted by the latter, as
/// [`swap_parts`] gives them), from the updated `sums`.
pub fn refill_independent(
    surface: &Surface,
    layers: &mut [IndependentLayer],
    sums: &[Sums],
    changed: &[Vec<(u32, u32)>],
    sources: &mut FloodSources,
) {
    let top = layers.len() - 1;
    let mut below: Vec<usize> = Vec::new(); // indices of changed cells at layer k + 1
    for k in (0..=top).rev() {
        let kk = k as u32;
        let layer = &mut layers[k];
        let mut dirty: Vec<usize> = Vec::new();
        // View cells: colour from the sums.
        let updates: Vec<(usize, [f32; 3], f32)> = changed[k]
            .par_iter()
            .map(|&(si, li)| {
                let s = &sums[k].sums[si as usize];
                (li as usize, colour(s), s[3] as f32)
            })
            .collect();
        store(layer, updates, &mut dirty);
        // `dirty` is a concatenation of sorted runs (view, flood, filtered cells): their ends.
        let mut runs = vec![dirty.len()];
        // Flood cells next to changed view cells (one ring below the top layer; several at the
        // top, where the whole flood is redone in the order it was built).
        // (layer index, position in the flood sources) of the flood cells to redo.
        let flooded: Vec<(usize, usize)> = if k == top && top > 0 {
            (0..layer.len()).filter(|&i| layer.provenance[i] == provenance::FLOOD).map(|i| (i, 0)).collect()
        } else {
            // Flood cells (one ring) with a changed view neighbour, through the cached lists of
            // each flood cell's view neighbours: no cell steps or key searches per rebuild.
            let l: &IndependentLayer = layer;
            let src = sources.layer(surface, l, kk);
            let mut mark = vec![false; l.len()];
            for &i in &dirty {
                mark[i] = true;
            }
            src.par_iter()
                .enumerate()
                .filter(|(_, (_, nb))| nb.iter().any(|&j| j != NONE && mark[j as usize]))
                .map(|(at, (i, _))| (*i as usize, at))
                .collect()
        };
        if k == top && top > 0 && !flooded.is_empty() && !changed[k].is_empty() {
            // Redo the top layer's flood from its view cells.
            let mut view_only = IndependentLayer::default();
            for i in 0..layer.len() {
                if layer.provenance[i] == provenance::VIEW {
                    view_only.keys.push(layer.keys[i]);
                    view_only.rgb.push(layer.rgb[i]);
                    view_only.weight.push(layer.weight[i]);
                    view_only.provenance.push(provenance::VIEW);
                }
            }
            super::flood::flood_independent(surface, &mut view_only, kk, super::flood::flood_rings(kk, top as u32));
            *layer = view_only;
            dirty = (0..layer.len()).collect();
            runs = vec![dirty.len()];
        } else if k < top || top == 0 {
            let l: &IndependentLayer = layer;
            let src = sources.layer(surface, l, kk);
            let vals: Vec<(usize, [f32; 3], f32)> = flooded
                .par_iter()
                .map(|&(i, at)| {
                    // Flood values came from the view cells around (one ring, before filtering).
                    let nb: Vec<usize> = src[at].1.iter().filter(|&&j| j != NONE).map(|&j| j as usize).collect();
                    let (rgb, w) = super::flood::mean(l, &nb);
                    (i, rgb, w)
                })
                .collect();
            store(layer, vals, &mut dirty);
            runs.push(dirty.len());
        }
        // Filtered cells above changed cells of layer k + 1.
        if k < top {
            let (lo, hi) = layers.split_at_mut(k + 1);
            let (layer, fine) = (&mut lo[k], &hi[0]);
            // `below` is sorted, so the parents' keys are too.
            let mut keys: Vec<u64> = below.iter().map(|&i| fine.keys[i] >> 2).collect();
            keys.dedup();
            let parents: Vec<usize> = positions(&keys, &layer.keys)
                .into_iter()
                .flatten()
                .filter(|&i| layer.provenance[i] == provenance::FILTERED)
                .collect();
            let vals: Vec<(usize, [f32; 3], f32)> = parents
                .par_iter()
                .map(|&i| {
                    let (rgb, w) = super::filter::filtered(surface, fine, layer.keys[i], kk);
                    (i, rgb, w)
                })
                .collect();
            store(layer, vals, &mut dirty);
            runs.push(dirty.len());
        }
        below = sorted_union(&dirty, runs);
    }
}

/// The sorted, duplicate-free union of the sorted runs `v[0..ends[0]]`, `v[ends[0]..ends[1]]`, …
fn sorted_union(v: &[usize], ends: Vec<usize>) -> Vec<usize> {
    let mut out: Vec<usize> = Vec::new();
    let mut start = 0;
    for end in ends {
        let run = &v[start..end];
        start = end;
        if run.is_empty() {
            continue;
        }
        if out.is_empty() {
            out = run.to_vec();
            continue;
        }
        let mut merged = Vec::with_capacity(out.len() + run.len());
        let (mut a, mut b) = (0, 0);
        while a < out.len() && b < run.len() {
            let (x, y) = (out[a], run[b]);
            merged.push(x.min(y));
            a += usize::from(x <= y);
            b += usize::from(y <= x);
        }
        merged.extend_from_slice(&out[a..]);
        merged.extend_from_slice(&run[b..]);
        out = merged;
    }
    out.dedup();
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sorted_union_merges_runs_without_duplicates() {
        let v = [1, 4, 9, 2, 4, 10, 0, 9];
        assert_eq!(sorted_union(&v, vec![3, 6, 8]), vec![0, 1, 2, 4, 9, 10]);
        assert_eq!(sorted_union(&v[..3], vec![3, 3]), vec![1, 4, 9]);
        assert!(sorted_union(&[], vec![0]).is_empty());
    }

    #[test]
    fn split_sorted_gives_every_item_its_own_element() {
        let at: Vec<usize> = (0..1000).map(|i| 3 * i + 1).collect();
        let mut data = vec![0usize; 3001];
        let pieces = split_sorted(&mut data, at.len(), |i| at[i]);
        assert!(pieces.len() > 1);
        pieces.into_par_iter().for_each(|(items, offset, part)| {
            for i in items {
                part[at[i] - offset] = i + 1;
            }
        });
        for (i, &a) in at.iter().enumerate() {
            assert_eq!(data[a], i + 1);
        }
        assert_eq!(data.iter().filter(|&&x| x != 0).count(), 1000);
    }
}
