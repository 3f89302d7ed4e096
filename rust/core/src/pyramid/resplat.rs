//! Re-imaging dependent views in place (DESIGN.md §4, "Captures"). A new image changes a view's
//! cell colours, not its cells, masks or fades, so every stored array keeps its weighted
//! elements and every cell its provenance: the view's own cells are splatted again from all
//! views' cached lists ([`splat::splat_cells`]), then, layer by layer down to 0, the flood cells
//! next to them and the filtered cells above any changed child are redone with the functions
//! of the full build, in its order — so the result equals a build from scratch.

use super::filter::filtered_dependent;
use super::flood::{flood_neighbours, flood_rings, flooded_dependent};
use super::splat::{self, SplatView, Strength};
use super::{Arrays, DependentLayer, provenance};
use crate::partition::Rule;
use crate::surface::Surface;
use rayon::prelude::*;

/// Keys splatted together (their dense arrays are held at once).
const BLOCK: usize = 4096;

/// Updates `layers`, built from `views` by the full build, after the views `stale` (indices
/// into `views`) changed only their colours. `false` where that does not hold (a cell or
/// element with or without weight that was not, or the many-ring flood of layer L): `layers` is
/// then partly updated, and the caller builds them again.
pub fn resplat(
    surface: &Surface,
    layers: &mut [DependentLayer],
    views: &[SplatView<'_>],
    stale: &[usize],
    top: u32,
    (strength, reach, rule): (Strength, f32, Rule),
) -> bool {
    let n = layers.first().map_or(0, |l| l.n);
    let mut below: Vec<u64> = Vec::new(); // cells changed at layer k + 1
    for k in (0..=top).rev() {
        let kk = k as usize;
        let mut keys: Vec<u64> = stale
            .iter()
            .flat_map(|&v| views[v].parts.iter().filter(|p| p.layer == k).flat_map(|p| p.entries.iter().map(|e| e.0)))
            .collect();
        keys.par_sort_unstable();
        keys.dedup();
        let mut changed = keys.clone();
        if !keys.is_empty() {
            if flood_rings(k, surface.layers()) > 1 && layers[kk].provenance.contains(&provenance::FLOOD) {
                return false;
            }
            let layer = &mut layers[kk];
            for block in keys.chunks(BLOCK) {
                let arrays = splat::splat_cells(surface, views, block, k, n, strength, reach, rule);
                for (key, arr) in block.iter().zip(arrays) {
                    let Some(i) = layer.find(*key) else { return false };
                    if layer.provenance[i] != provenance::VIEW || !layer.set_array(i, &arr) {
                        return false;
                    }
                }
            }
            // The flood cells next to them, from their (new) view neighbours.
            let mut flood: Vec<u64> = keys
                .par_iter()
                .flat_map_iter(|&key| (0..4u8).filter_map(move |d| surface.step(key, k, d).map(|x| x.0)))
                .filter(|nk| layer.find(*nk).is_some_and(|i| layer.provenance[i] == provenance::FLOOD))
                .collect();
            flood.par_sort_unstable();
            flood.dedup();
            if !redo(layer, &flood, |l, key, out| {
                let nb = flood_neighbours(surface, l, key, k);
                flooded_dependent(surface, l, key, &nb, k, out)
            }) {
                return false;
            }
            changed.extend(flood);
        }
        // The filtered cells with a changed child.
        if !below.is_empty() {
            let (lo, hi) = layers.split_at_mut(kk + 1);
            let (layer, fine) = (&mut lo[kk], &hi[0]);
            let mut parents: Vec<u64> = below.iter().map(|c| c >> 2).collect();
            parents.dedup(); // children of one parent are adjacent in sorted order
            parents.retain(|p| layer.find(*p).is_some_and(|i| layer.provenance[i] == provenance::FILTERED));
            if !redo(layer, &parents, |_, p, out| filtered_dependent(surface, fine, p, k, out)) {
                return false;
            }
            changed.extend(parents);
        }
        changed.par_sort_unstable();
        changed.dedup();
        below = changed;
    }
    true
}

/// Recomputes the cells `keys` of `layer` with `value(layer, key, (out, scratch, scratch))`
/// from the layer as it is (their sources are never among them), then writes them.
fn redo(layer: &mut DependentLayer, keys: &[u64], value: impl Fn(&DependentLayer, u64, Arrays<'_>) + Sync) -> bool {
    let n2 = (layer.n * layer.n) as usize;
    for block in keys.chunks(BLOCK) {
        let src: &DependentLayer = layer;
        let arrays: Vec<Vec<[f32; 4]>> = block
            .par_iter()
            .map_init(
                || (vec![[0.0f32; 4]; n2], vec![[0.0f32; 4]; n2]),
                |(tmp, arr), &key| {
                    let mut out = vec![[0.0f32; 4]; n2];
                    value(src, key, (&mut out, tmp, arr));
                    out
                },
            )
            .collect();
        for (key, arr) in block.iter().zip(arrays) {
            let Some(i) = layer.find(*key) else { return false };
            if !layer.set_array(i, &arr) {
                return false;
            }
        }
    }
    true
}
