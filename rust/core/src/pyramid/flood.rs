//! Flood fill (§6.2, step 2): missing cells next to filled ones take the mean of their filled
//! 4-neighbours, ring by ring, across cell edges and charts, up to a distance limit — half a
//! layer-0 cell (2^(L−1) cells) at the finest layer, one cell below.

use super::{Arrays, CellSet, DependentLayer, IndependentLayer, cell_frame, provenance};
use crate::directions::hemisphere::resample;
use crate::geometry::surface::Surface;
use rayon::prelude::*;

/// How many rings flood fill reaches at layer k of L.
pub fn flood_rings(k: u32, layers: u32) -> u32 {
    if k == layers && layers > 0 { 1 << (layers - 1) } else { 1 }
}

/// Keys filled so far: the layer's own (sorted) and each ring's (sorted), for value lookups.
struct Filled {
    set: CellSet,
    /// (sorted keys, index of the first in the layer's arrays) per ring, ring 0 = the layer.
    rings: Vec<(Vec<u64>, usize)>,
}

impl Filled {
    fn new(keys: &[u64], num_cells: u64) -> Filled {
        let mut set = CellSet::new(num_cells);
        keys.iter().for_each(|&k| set.insert(k));
        Filled { set, rings: vec![(keys.to_vec(), 0)] }
    }
    /// Index in the layer's arrays of a filled key.
    fn index(&self, key: u64) -> Option<usize> {
        if !self.set.contains(key) {
            return None;
        }
        self.rings.iter().find_map(|(keys, start)| keys.binary_search(&key).ok().map(|i| start + i))
    }
    /// The next ring: unfilled neighbours of the last ring, sorted, each with the indices of its
    /// filled neighbours.
    fn next_ring(&self, surface: &Surface, k: u32) -> Vec<(u64, Vec<usize>)> {
        let frontier = &self.rings[self.rings.len() - 1].0;
        let mut cand: Vec<u64> = frontier
            .par_iter()
            .flat_map_iter(|&key| (0..4u8).filter_map(move |d| surface.step(key, k, d).map(|x| x.0)))
            .filter(|&nk| !self.set.contains(nk))
            .collect();
        cand.par_sort_unstable();
        cand.dedup();
        cand.into_par_iter()
            .map(|key| {
                let nbrs =
                    (0..4u8).filter_map(|d| surface.step(key, k, d)).filter_map(|(nk, _)| self.index(nk)).collect();
                (key, nbrs)
            })
            .collect()
    }
    fn add_ring(&mut self, keys: Vec<u64>, start: usize) {
        keys.iter().for_each(|&k| self.set.insert(k));
        self.rings.push((keys, start));
    }
}

/// Mean colour and weight of the cells `idx` of a layer (a flood cell's filled neighbours).
pub fn mean(layer: &IndependentLayer, idx: &[usize]) -> ([f32; 3], f32) {
    let (mut rgb, mut w) = ([0.0f32; 3], 0.0f32);
    for &i in idx {
        for c in 0..3 {
            rgb[c] += layer.rgb[i][c];
        }
        w += layer.weight[i];
    }
    let m = idx.len().max(1) as f32;
    (rgb.map(|v| v / m), w / m)
}

/// Floods an independent layer in place (its cells end sorted by key again).
pub fn flood_independent(surface: &Surface, layer: &mut IndependentLayer, k: u32, rings: u32) {
    let mut filled = Filled::new(&layer.keys, surface.num_cells(k));
    for _ in 0..rings {
        let next = filled.next_ring(surface, k);
        if next.is_empty() {
            break;
        }
        let vals: Vec<([f32; 3], f32)> = next.par_iter().map(|(_, nb)| mean(layer, nb)).collect();
        let start = layer.keys.len();
        let mut keys = Vec::with_capacity(next.len());
        for ((key, _), (rgb, w)) in next.into_iter().zip(vals) {
            layer.keys.push(key);
            layer.rgb.push(rgb);
            layer.weight.push(w);
            layer.provenance.push(provenance::FLOOD);
            keys.push(key);
        }
        filled.add_ring(keys, start);
    }
    let starts: Vec<usize> = filled.rings.iter().map(|r| r.1).collect();
    sort_independent(layer, &starts);
}

/// Floods a dependent layer in place; each neighbour's array is resampled into the new cell's
/// frame before averaging. New cells are compacted as they are made (in chunks, in parallel):
/// dense n² arrays of a whole ring would take 16 bytes × n² per cell.
pub fn flood_dependent(surface: &Surface, layer: &mut DependentLayer, k: u32, rings: u32, n: u32) {
    let n2 = (n * n) as usize;
    let mut filled = Filled::new(&layer.keys, surface.num_cells(k));
    for _ in 0..rings {
        let next = filled.next_ring(surface, k);
        if next.is_empty() {
            break;
        }
        let chunk = next.len().div_ceil(4 * rayon::current_num_threads()).max(64);
        let src: &DependentLayer = layer;
        let parts: Vec<DependentLayer> = next
            .par_chunks(chunk)
            .map(|cells| {
                let mut out = DependentLayer::new(n);
                let (mut acc, mut tmp, mut arr) = (vec![[0.0f32; 4]; n2], vec![[0.0f32; 4]; n2], vec![[0.0f32; 4]; n2]);
                for (key, nb) in cells {
                    flooded_dependent(surface, src, *key, nb, k, (&mut acc, &mut tmp, &mut arr));
                    out.push(*key, &acc, provenance::FLOOD);
                }
                out
            })
            .collect();
        let start = layer.keys.len();
        let ring = DependentLayer::concat(n, &parts);
        drop(parts);
        let keys = ring.keys.clone();
        layer.append(ring);
        filled.add_ring(keys, start);
    }
    let starts: Vec<usize> = filled.rings.iter().map(|r| r.1).collect();
    sort_dependent(layer, &starts);
}

/// A dependent flood cell's array into `acc`: the mean of its filled neighbours `nb` (indices
/// into `src`), each resampled into the cell's frame (`tmp`, `arr`: scratch n² arrays).
pub fn flooded_dependent(
    surface: &Surface,
    src: &DependentLayer,
    key: u64,
    nb: &[usize],
    k: u32,
    (acc, tmp, arr): Arrays<'_>,
) {
    let n = src.n;
    let to = cell_frame(surface, key, k);
    acc.fill([0.0; 4]);
    for &i in nb {
        let from = cell_frame(surface, src.keys[i], k);
        src.array_into(i, arr);
        resample(arr, &from, &to, n, tmp);
        for (a, t) in acc.iter_mut().zip(tmp.iter()) {
            for c in 0..4 {
                a[c] += t[c] / nb.len() as f32;
            }
        }
    }
}

/// The filled neighbours of a one-ring flood cell `key` of layer k: the indices of its view
/// cells, in the order the flood visits them.
pub fn flood_neighbours(surface: &Surface, layer: &DependentLayer, key: u64, k: u32) -> Vec<usize> {
    (0..4u8)
        .filter_map(|d| surface.step(key, k, d))
        .filter_map(|(nk, _)| layer.find(nk).filter(|&i| layer.provenance[i] == provenance::VIEW))
        .collect()
}

/// The order that merges consecutive sorted runs of `keys` (starting at `starts`) into one
/// sorted sequence: one linear merge per run, instead of a full sort.
fn merged_order(keys: &[u64], starts: &[usize]) -> Vec<usize> {
    let mut order: Vec<usize> = (0..starts.get(1).copied().unwrap_or(keys.len())).collect();
    for (r, &a) in starts.iter().enumerate().skip(1) {
        let b = starts.get(r + 1).copied().unwrap_or(keys.len());
        let mut out = Vec::with_capacity(order.len() + b - a);
        let (mut i, mut j) = (0, a);
        while i < order.len() && j < b {
            if keys[order[i]] <= keys[j] {
                out.push(order[i]);
                i += 1;
            } else {
                out.push(j);
                j += 1;
            }
        }
        out.extend_from_slice(&order[i..]);
        out.extend(j..b);
        order = out;
    }
    order
}

/// Puts a layer whose keys are sorted runs starting at `starts` back in key order.
pub(super) fn sort_independent(layer: &mut IndependentLayer, starts: &[usize]) {
    if starts.len() <= 1 {
        return;
    }
    let order = merged_order(&layer.keys, starts);
    layer.keys = order.iter().map(|&i| layer.keys[i]).collect();
    layer.rgb = order.iter().map(|&i| layer.rgb[i]).collect();
    layer.weight = order.iter().map(|&i| layer.weight[i]).collect();
    layer.provenance = order.iter().map(|&i| layer.provenance[i]).collect();
}

pub(super) fn sort_dependent(layer: &mut DependentLayer, starts: &[usize]) {
    if starts.len() <= 1 {
        return;
    }
    let order = merged_order(&layer.keys, starts);
    *layer = layer.permuted(&order);
}
#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::surface::tests::cube;
    use rustc_hash::FxHashMap as HashMap;

    /// BFS distance in cell steps from `seed` at layer k.
    fn distances(s: &Surface, seed: u64, k: u32) -> HashMap<u64, u32> {
        let mut d: HashMap<u64, u32> = HashMap::default();
        d.insert(seed, 0);
        let mut frontier = vec![seed];
        let mut r = 0;
        while !frontier.is_empty() {
            r += 1;
            let mut next = Vec::new();
            for &c in &frontier {
                for dir in 0..4 {
                    if let Some((n, _)) = s.step(c, k, dir) {
                        if let std::collections::hash_map::Entry::Vacant(e) = d.entry(n) {
                            e.insert(r);
                            next.push(n);
                        }
                    }
                }
            }
            frontier = next;
        }
        d
    }

    #[test]
    fn flood_fill_stops_at_its_distance_limit() {
        let s = cube(); // layers 0..=3
        let l = s.layers();
        let rings = flood_rings(l, l);
        assert_eq!(rings, 4);
        assert_eq!(flood_rings(1, l), 1);
        let seed = crate::geometry::cells::key(1, 3, 3, l);
        let mut layer = IndependentLayer {
            keys: vec![seed],
            rgb: vec![[1.0, 0.5, 0.25]],
            weight: vec![2.0],
            provenance: vec![provenance::VIEW],
        };
        flood_independent(&s, &mut layer, l, rings);
        let dist = distances(&s, seed, l);
        for (key, d) in &dist {
            assert_eq!(layer.find(*key).is_some(), *d <= rings, "cell {key} at distance {d}");
        }
        assert!(layer.keys.windows(2).all(|w| w[0] < w[1]));
        // Everything flooded from one cell carries its colour, and crossed onto other faces.
        assert!(layer.rgb.iter().all(|c| *c == [1.0, 0.5, 0.25]));
        assert!(layer.keys.iter().any(|&k| crate::geometry::cells::unkey(k, l).0 != 1));
        let i = layer.find(seed).unwrap();
        assert_eq!(layer.provenance[i], provenance::VIEW);
        assert_eq!(layer.provenance.iter().filter(|&&p| p == provenance::FLOOD).count(), layer.len() - 1);
    }

    #[test]
    fn dependent_flood_resamples_into_each_cells_frame() {
        let s = cube();
        let n = 4;
        let seed = crate::geometry::cells::key(0, 0, 0, 1);
        // A constant array stays constant whatever the frames.
        let mut layer = DependentLayer::new(n);
        layer.push(seed, &[[0.3, 0.6, 0.9, 1.0]; 16], provenance::VIEW);
        flood_dependent(&s, &mut layer, 1, 1, n);
        assert_eq!(layer.keys.len(), 5);
        for i in 0..layer.len() {
            assert!(layer.array(i).iter().all(|e| (e[0] - 0.3).abs() < 1e-3 && (e[3] - 1.0).abs() < 1e-3));
        }
    }
}
