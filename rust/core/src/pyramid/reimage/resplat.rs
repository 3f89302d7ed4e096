//! Re-imaging dependent views in place (DESIGN.md §4, "Captures"). A new image changes a view's
//! cell colours, not its cells, masks or fades, so every stored array keeps its weighted
//! elements and every cell its provenance: the view's own cells are splatted again from all
//! views' cached lists ([`splat::splat_cells`]), then, layer by layer down to 0, the flood cells
//! next to them and the filtered cells above any changed child are redone with the functions
//! of the full build, in its order — so the result equals a build from scratch. A view re-imaged
//! again replays its recorded terms instead of the splat ([`super::terms`]).

use super::terms::ViewTerms;
use crate::directions::partition::Rule;
use crate::geometry::surface::Surface;
use crate::pyramid::filter::{Refilter, filtered_dependent};
use crate::pyramid::flood::{flood_neighbours, flood_rings, flooded_dependent};
use crate::pyramid::splat::{self, SplatView, Strength};
use crate::pyramid::{Arrays, DependentLayer, provenance};
use rayon::prelude::*;

/// Keys splatted together (their dense arrays are held at once).
const BLOCK: usize = 4096;

/// What a re-image of one view does with its terms ([`ViewTerms`]).
pub enum Terms<'a> {
    /// Nothing: the views' cells are splatted.
    None,
    /// Splatted, and the view's terms recorded into it.
    Record(&'a mut ViewTerms),
    /// The view's terms, recorded against the layers as they are, replayed.
    Apply(&'a ViewTerms),
}

/// Updates `layers`, built from `views` by the full build, after the views `stale` (indices
/// into `views`) changed only their colours. `false` where that does not hold (a cell or
/// element with or without weight that was not, or the many-ring flood of layer L): `layers` is
/// then partly updated, and the caller builds them again. With one stale view, `terms` can
/// record its terms or replay them.
pub fn resplat(
    surface: &Surface,
    layers: &mut [DependentLayer],
    views: &[SplatView<'_>],
    stale: &[usize],
    top: u32,
    rules: (Strength, f32, Rule),
    terms: &mut Terms<'_>,
) -> bool {
    if let (Terms::Apply(t), &[v]) = (&*terms, stale) {
        return replay(surface, layers, views, v, top, t);
    }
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
        let mut flood: Vec<u64> = Vec::new();
        if !keys.is_empty() {
            if flood_rings(k, surface.layers()) > 1 && layers[kk].provenance.contains(&provenance::FLOOD) {
                return false;
            }
            let layer = &mut layers[kk];
            match (&mut *terms, stale) {
                // One view re-imaged the first time: splatted, its terms recorded.
                (Terms::Record(t), &[v]) => {
                    if !t.record(surface, layer, views, v, k, rules) {
                        return false;
                    }
                }
                _ => {
                    for block in keys.chunks(BLOCK) {
                        let arrays =
                            splat::splat_cells(surface, views, block, k, n, rules, || (), |_, _, arr, _| arr.to_vec());
                        for (key, arr) in block.iter().zip(arrays) {
                            let Some(i) = layer.find(*key) else { return false };
                            if layer.provenance[i] != provenance::VIEW || !layer.set_array(i, &arr) {
                                return false;
                            }
                        }
                    }
                }
            }
            // The flood cells next to them, from their (new) view neighbours.
            flood = keys
                .par_iter()
                .flat_map_iter(|&key| (0..4u8).filter_map(move |d| surface.step(key, k, d).map(|x| x.0)))
                .filter(|nk| layer.find(*nk).is_some_and(|i| layer.provenance[i] == provenance::FLOOD))
                .collect();
            flood.par_sort_unstable();
            flood.dedup();
            if !reflood(surface, layer, &flood, k) {
                return false;
            }
            changed.extend_from_slice(&flood);
        }
        // The filtered cells with a changed child.
        let mut parents: Vec<u64> = below.iter().map(|c| c >> 2).collect();
        parents.dedup(); // children of one parent are adjacent in sorted order
        if !parents.is_empty() {
            let (lo, hi) = layers.split_at_mut(kk + 1);
            let (layer, fine) = (&mut lo[kk], &hi[0]);
            parents.retain(|p| layer.find(*p).is_some_and(|i| layer.provenance[i] == provenance::FILTERED));
            if let Terms::Record(t) = terms {
                // The plan does what `filtered_dependent` does, less what stays.
                let Some(plan) = Refilter::new(surface, fine, layer, &parents, k) else { return false };
                plan.apply(fine, layer);
                t.set_refilter(k, plan);
            } else if !redo(layer, &parents, |_, p, out| filtered_dependent(surface, fine, p, k, out)) {
                return false;
            }
            changed.extend_from_slice(&parents);
        }
        if let Terms::Record(t) = terms {
            t.set_flood(k, &flood);
        }
        changed.par_sort_unstable();
        changed.dedup();
        below = changed;
    }
    true
}

/// Redoes the flood cells `keys` of layer k from their view neighbours.
fn reflood(surface: &Surface, layer: &mut DependentLayer, keys: &[u64], k: u32) -> bool {
    redo(layer, keys, |l, key, out| {
        let nb = flood_neighbours(surface, l, key, k);
        flooded_dependent(surface, l, key, &nb, k, out)
    })
}

/// [`resplat`] of view `v` alone from its terms: its elements' colours from the terms and its
/// new entries, then the flood and filtered cells the terms list, in the same order.
fn replay(
    surface: &Surface,
    layers: &mut [DependentLayer],
    views: &[SplatView<'_>],
    v: usize,
    top: u32,
    t: &ViewTerms,
) -> bool {
    for k in (0..=top).rev() {
        let kk = k as usize;
        let (Some(flood), Some(layer)) = (t.flood(k), layers.get_mut(kk)) else { return false };
        if let Some(part) = views[v].parts.iter().find(|p| p.layer == k && !p.entries.is_empty()) {
            if !t.apply(k, part, layer) || !reflood(surface, layer, flood, k) {
                return false;
            }
        }
        if let Some(plan) = t.refilter(k) {
            let (lo, hi) = layers.split_at_mut(kk + 1);
            let Some(fine) = hi.first() else { return false };
            plan.apply(fine, &mut lo[kk]);
        }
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::directions::fade::FadeCurve;
    use crate::geometry::surface::tests::cube;
    use crate::pyramid::fill::DependentPart;
    use crate::pyramid::splat::Validity;
    use crate::pyramid::{cell_frame, centre_uv};
    use glam::DVec3;

    /// A view's entries at layer k: the cells facing `eye`, coloured by `seed`, with mask 1 or
    /// (every seventh cell) 0.5.
    fn part(s: &Surface, k: u32, eye: DVec3, seed: f32) -> Vec<DependentPart> {
        let entries = (0..s.num_cells(k))
            .filter_map(|key| {
                let (c, i, j) = crate::geometry::cells::unkey(key, k);
                let p = s.point(c, centre_uv(k, i, j)).as_dvec3();
                let facing = (eye - p).dot(cell_frame(s, key, k).normal.as_dvec3()) > 0.0;
                let m = if key % 7 == 0 { 0.5 } else { 1.0 };
                let x = ((key as f32 + 1.0) * seed).sin().abs();
                facing.then_some((key, [m * x, m * (1.0 - x), m * 0.5 * x, m]))
            })
            .collect();
        vec![DependentPart { layer: k, share: 0.75, entries }]
    }

    #[test]
    fn a_view_re_imaged_again_replays_its_terms_bit_for_bit() {
        let s = cube();
        let (n, top, k) = (8, 2, 2);
        let eyes = [
            DVec3::new(3.0, 1.5, 0.8),
            DVec3::new(0.6, 1.8, 3.0),
            DVec3::new(2.5, 2.5, 2.2),
            DVec3::new(2.8, 0.2, 2.6),
        ];
        let polygon: Vec<DVec3> = [(0.4, 0.0), (0.0, 0.5), (-0.4, 0.0), (0.0, -0.5)]
            .iter()
            .map(|&(x, y)| eyes[3] + DVec3::new(x, y, -x))
            .collect();
        let curve = FadeCurve::Smoothstep;
        let rules = (Strength::Normalised, 0.9, Rule::Nearest);
        // Three views of a partition of unity and one with extreme points.
        fn splat_views<'a>(
            eyes: &[DVec3],
            polygon: &'a [DVec3],
            curve: &'a FadeCurve,
            parts: &'a [Vec<DependentPart>],
        ) -> Vec<SplatView<'a>> {
            let validity = |i: usize| if i == 3 { Validity::Polygon(polygon, curve) } else { Validity::Partition };
            (0..4).map(|i| SplatView { eye: eyes[i], validity: validity(i), parts: &parts[i] }).collect()
        }
        let mut parts: Vec<Vec<DependentPart>> = (0..4).map(|i| part(&s, k, eyes[i], 0.3 + i as f32)).collect();
        let mut layers =
            crate::pyramid::assemble::build_dependent(&s, &splat_views(&eyes, &polygon, &curve, &parts), n, top, rules);
        assert!(layers[k as usize].provenance.contains(&provenance::FLOOD));
        // Each tracked view: its first re-image records its terms, the next ones replay them.
        for v in [1usize, 3] {
            let mut terms = ViewTerms::default();
            for step in 0..3 {
                parts[v] = part(&s, k, eyes[v], 10.0 + step as f32 + v as f32);
                let views = splat_views(&eyes, &polygon, &curve, &parts);
                let mut mode = if step == 0 { Terms::Record(&mut terms) } else { Terms::Apply(&terms) };
                assert!(resplat(&s, &mut layers, &views, &[v], top, rules, &mut mode), "{v} {step}");
                let fresh = crate::pyramid::assemble::build_dependent(&s, &views, n, top, rules);
                for kk in 0..=top as usize {
                    assert_eq!(layers[kk], fresh[kk], "view {v}, step {step}, layer {kk}");
                }
            }
            assert!(terms.bytes() > 0 && terms.refilter(1).is_some_and(|r| !r.is_empty()));
            assert!(terms.flood(k).is_some_and(|f| !f.is_empty()));
            // A changed mask does not fit the terms: refused, for the caller to build again.
            parts[v][0].entries[1].1 = [0.1, 0.1, 0.1, 0.25];
            let views = splat_views(&eyes, &polygon, &curve, &parts);
            assert!(!resplat(&s, &mut layers, &views, &[v], top, rules, &mut Terms::Apply(&terms)));
            parts[v] = part(&s, k, eyes[v], 10.0 + v as f32);
            layers = crate::pyramid::assemble::build_dependent(
                &s,
                &splat_views(&eyes, &polygon, &curve, &parts),
                n,
                top,
                rules,
            );
        }
    }
}
