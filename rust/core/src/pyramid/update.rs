//! Incremental rebuild after a view is re-imaged (painting): the geometry did not change, so the
//! cells each view sees and the structure of the gap filling (which cells are flooded or filtered
//! from which) stay the same. Only the colours that depend on the changed cells are redone:
//! the view cells it sees, the flood cells next to them, and the filtered cells above them, layer
//! by layer down to 0.

use super::fill::{IndependentPart, Sums, colour};
use super::{IndependentLayer, provenance};
use crate::surface::Surface;
use rayon::prelude::*;

/// Replaces `old` by `new` (one view's parts, the same keys layer by layer) in `sums`. Returns,
/// per layer, the keys whose sums changed, or `None` if the key sets differ (a mask went to or
/// from zero somewhere) and a full rebuild is needed.
pub fn swap_parts(sums: &mut [Sums], old: &[IndependentPart], new: &[IndependentPart]) -> Option<Vec<Vec<u64>>> {
    if old.len() != new.len() {
        return None;
    }
    for ((ko, eo), (kn, en)) in old.iter().zip(new) {
        if ko != kn || eo.len() != en.len() || eo.iter().zip(en).any(|(a, b)| a.0 != b.0) {
            return None;
        }
    }
    let mut changed = vec![Vec::new(); sums.len()];
    for ((k, eo), (_, en)) in old.iter().zip(new) {
        let layer = &mut sums[*k as usize];
        // Both sorted by key: where each entry sits (parallel merge walks), then the updates.
        let keys: Vec<u64> = eo.iter().map(|e| e.0).collect();
        let at = positions(&keys, &layer.keys);
        if at.iter().any(Option::is_none) {
            return None;
        }
        for ((o, n), i) in eo.iter().zip(en).zip(at) {
            if o.1 != n.1 {
                let i = i?;
                for c in 0..4 {
                    layer.sums[i][c] += n.1[c] as f64 - o.1[c] as f64;
                }
                changed[*k as usize].push(o.0);
            }
        }
    }
    Some(changed)
}

const NONE: u32 = u32::MAX;

/// Writes recomputed (index, colour, weight) values into a layer and records the indices.
fn store(layer: &mut IndependentLayer, vals: Vec<(usize, [f32; 3], f32)>, dirty: &mut Vec<usize>) {
    for (i, rgb, w) in vals {
        layer.rgb[i] = rgb;
        layer.weight[i] = w;
        dirty.push(i);
    }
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
/// `changed` (per layer, sorted), from the updated `sums`.
pub fn refill_independent(
    surface: &Surface,
    layers: &mut [IndependentLayer],
    sums: &[Sums],
    changed: &[Vec<u64>],
    sources: &mut FloodSources,
) {
    let top = layers.len() - 1;
    let mut below: Vec<usize> = Vec::new(); // indices of changed cells at layer k + 1
    for k in (0..=top).rev() {
        let kk = k as u32;
        let layer = &mut layers[k];
        let mut dirty: Vec<usize> = Vec::new();
        // View cells: colour from the sums.
        let in_sums = positions(&changed[k], &sums[k].keys);
        let updates: Vec<(usize, [f32; 3], f32)> = positions(&changed[k], &layer.keys)
            .into_par_iter()
            .zip(in_sums)
            .filter_map(|(i, j)| Some((i?, colour(&sums[k].sums[j?]), sums[k].sums[j?][3] as f32)))
            .collect();
        store(layer, updates, &mut dirty);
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
        }
        // Sorted and unique without a sort: mark, then collect in order.
        let mut mark = vec![false; layers[k].len()];
        for &i in &dirty {
            mark[i] = true;
        }
        let dirty: Vec<usize> = (0..mark.len()).filter(|&i| mark[i]).collect();
        below = dirty;
    }
}
