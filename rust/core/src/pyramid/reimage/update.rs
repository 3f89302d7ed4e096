//! Incremental rebuild after a view is re-imaged (painting): the geometry did not change, so the
//! cells each view sees and the structure of the gap filling (which cells are flooded or filtered
//! from which) stay the same. [`super::repaint`] updates the view cells and marks them; here the
//! colours that depend on marked cells are redone, layer by layer down to 0: the flood cells
//! next to them and the filtered cells above them, through lists of each one's sources found
//! once after a full build.

use crate::geometry::surface::Surface;
use crate::pyramid::{Cursor, IndependentLayer, provenance, split_at_cuts};
use rayon::prelude::*;
use std::ops::Range;

const NONE: u32 = u32::MAX;

/// A flood cell's index and its view neighbours' indices (up to 4, `NONE` for fewer), or a
/// filtered cell's index and its four children's indices at the next finer layer (`NONE` for
/// a missing child): what its value is computed from.
type Source = (u32, [u32; 4]);

/// What incremental refills keep between builds, found once after a full build (re-imaging
/// changes neither the cells nor their provenance): per layer, each flood cell's view neighbours
/// and each filtered cell's children, and one mark byte per cell for the cells changed by the
/// current rebuild (all clear between rebuilds).
#[derive(Default)]
pub struct Refill {
    flood: Vec<Vec<Source>>,
    filter: Vec<Vec<Source>>,
    pub marks: Vec<Vec<u8>>,
}

impl Refill {
    /// Finds the sources of every layer right after a full build, so the first re-image is as
    /// fast as the next.
    pub fn prepare(surface: &Surface, layers: &[IndependentLayer]) -> Refill {
        let top = layers.len().saturating_sub(1);
        let flood = (0..layers.len())
            .map(|k| if k < top || top == 0 { flood_sources(surface, &layers[k], k as u32) } else { Vec::new() })
            .collect();
        let filter = (0..layers.len())
            .map(|k| if k < top { filter_sources(&layers[k], &layers[k + 1]) } else { Vec::new() })
            .collect();
        let marks = layers.iter().map(|l| vec![0u8; l.len()]).collect();
        Refill { flood, filter, marks }
    }

    /// Whether this was prepared for layers of these sizes.
    pub fn fits(&self, layers: &[IndependentLayer]) -> bool {
        self.marks.len() == layers.len() && self.marks.iter().zip(layers).all(|(m, l)| m.len() == l.len())
    }
}

/// Each flood cell of layer k with the indices of its view neighbours.
fn flood_sources(surface: &Surface, l: &IndependentLayer, k: u32) -> Vec<Source> {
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
}

/// Each filtered cell of `l` with the indices of its four children in `fine`.
fn filter_sources(l: &IndependentLayer, fine: &IndependentLayer) -> Vec<Source> {
    let cells: Vec<u32> = (0..l.len() as u32).filter(|&i| l.provenance[i as usize] == provenance::FILTERED).collect();
    // Children of sorted parents are sorted.
    let children: Vec<u64> = cells.iter().flat_map(|&i| (0..4).map(move |q| (l.keys[i as usize] << 2) | q)).collect();
    let at = positions(&children, &fine.keys);
    cells
        .iter()
        .zip(at.chunks_exact(4))
        .map(|(&i, a)| (i, [0, 1, 2, 3].map(|q| a[q].map_or(NONE, |x| x as u32))))
        .collect()
}

/// Writes recomputed (index, colour, weight) values, sorted by index, into a layer in parallel
/// and marks them.
fn store(layer: &mut IndependentLayer, marks: &mut [u8], vals: &[(u32, [f32; 3], f32)]) {
    debug_assert!(vals.windows(2).all(|w| w[0].0 < w[1].0));
    let n = vals.len();
    let at = |i: usize| vals[i].0 as usize;
    let rgb = split_sorted(&mut layer.rgb, n, at);
    let weight = split_sorted(&mut layer.weight, n, at);
    let mark = split_sorted(marks, n, at);
    rgb.into_par_iter().zip(weight).zip(mark).for_each(|(((items, offset, rgb), (_, _, weight)), (_, _, mark))| {
        for (i, c, w) in &vals[items] {
            let j = *i as usize - offset;
            (rgb[j], weight[j], mark[j]) = (*c, *w, 1);
        }
    });
}

/// Cuts `data` into the pieces that equal shares of `n` items own, where item i updates
/// `data[at(i)]` and `at` increases strictly: (items, offset of the piece in `data`, piece), for
/// writing in parallel without overlap.
fn split_sorted<T>(data: &mut [T], n: usize, at: impl Fn(usize) -> usize) -> Vec<(Range<usize>, usize, &mut [T])> {
    let pieces = (4 * rayon::current_num_threads()).min(n).max(1);
    let items: Vec<Range<usize>> = (0..pieces).map(|p| p * n / pieces..(p + 1) * n / pieces).collect();
    let mut cuts: Vec<usize> = items.iter().map(|r| if r.start == 0 { 0 } else { at(r.start) }).collect();
    cuts.push(data.len());
    let offsets = cuts.clone();
    items.into_iter().zip(offsets).zip(split_at_cuts(data, &cuts)).map(|((r, o), p)| (r, o, p)).collect()
}

/// Where each of the sorted `queries` stands in the sorted `keys`: merge walks (galloping over
/// long stretches no query asks for) instead of a binary search per query, in parallel over
/// chunks of the queries.
pub(super) fn positions(queries: &[u64], keys: &[u64]) -> Vec<Option<usize>> {
    let chunk = queries.len().div_ceil(4 * rayon::current_num_threads()).max(1024);
    queries
        .par_chunks(chunk)
        .flat_map_iter(|qs| {
            let mut at = Cursor::new(keys);
            qs.iter().map(move |&q| at.find(q))
        })
        .collect()
}

/// Recomputes, top-down, every stored independent colour that depends on the view cells marked
/// in `refill.marks` (by [`super::repaint::repaint`], which wrote them; `changed` counts them per
/// layer), then clears the marks.
pub fn refill_independent(surface: &Surface, layers: &mut [IndependentLayer], changed: &[usize], refill: &mut Refill) {
    let top = layers.len() - 1;
    for k in (0..=top).rev() {
        let kk = k as u32;
        let (lo, hi) = layers.split_at_mut(k + 1);
        let (layer, fine) = (&mut lo[k], hi.first());
        let (mlo, mhi) = refill.marks.split_at_mut(k + 1);
        let (marks, fine_marks) = (&mut mlo[k], mhi.first());
        if k == top && top > 0 {
            // The top layer's flood reaches several rings: redo it from its view cells, in the
            // order it was built.
            if changed[k] > 0 && layer.provenance.contains(&provenance::FLOOD) {
                let mut view_only = IndependentLayer::default();
                for i in 0..layer.len() {
                    if layer.provenance[i] == provenance::VIEW {
                        view_only.keys.push(layer.keys[i]);
                        view_only.rgb.push(layer.rgb[i]);
                        view_only.weight.push(layer.weight[i]);
                        view_only.provenance.push(provenance::VIEW);
                    }
                }
                crate::pyramid::flood::flood_independent(
                    surface,
                    &mut view_only,
                    kk,
                    crate::pyramid::flood::flood_rings(kk, kk),
                );
                *layer = view_only;
                marks.clear();
                marks.resize(layer.len(), 1);
            }
        } else {
            // Flood cells (one ring) with a changed view neighbour: the mean of those neighbours.
            let l: &IndependentLayer = layer;
            let m: &[u8] = marks;
            let vals: Vec<(u32, [f32; 3], f32)> = refill.flood[k]
                .par_iter()
                .filter(|(_, nb)| nb.iter().any(|&j| j != NONE && m[j as usize] != 0))
                .map(|(i, nb)| {
                    let (mut idx, mut n) = ([0usize; 4], 0);
                    for &j in nb.iter().filter(|&&j| j != NONE) {
                        (idx[n], n) = (j as usize, n + 1);
                    }
                    let (rgb, w) = crate::pyramid::flood::mean(l, &idx[..n]);
                    (*i, rgb, w)
                })
                .collect();
            store(layer, marks, &vals);
        }
        // Filtered cells with a changed child.
        if let (Some(fine), Some(fm)) = (fine, fine_marks) {
            let l: &IndependentLayer = layer;
            let vals: Vec<(u32, [f32; 3], f32)> = refill.filter[k]
                .par_iter()
                .filter(|(_, ch)| ch.iter().any(|&j| j != NONE && fm[j as usize] != 0))
                .map(|(i, ch)| {
                    let children = ch.map(|j| (j != NONE).then_some(j as usize));
                    let (rgb, w) =
                        crate::pyramid::filter::filtered_at(surface, fine, l.keys[*i as usize], kk, children);
                    (*i, rgb, w)
                })
                .collect();
            store(layer, marks, &vals);
        }
    }
    refill.marks.par_iter_mut().for_each(|m| m.fill(0));
}

#[cfg(test)]
mod tests {
    use super::*;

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
