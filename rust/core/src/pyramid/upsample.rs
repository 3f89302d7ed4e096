//! Bottom-up upsampling (the report's footnote 2, DESIGN.md §4): a cell no view, flood or filter
//! filled takes the hat-reconstructed (bilinear between cell centres) value of the layer below,
//! across chart edges, with weights normalised over the cells that have data. Only cells whose
//! layer-0 ancestor has no data at all are unseen.

use super::{Cursor, IndependentLayer, provenance};
use crate::geometry::surface::Surface;
use rayon::prelude::*;
use rustc_hash::FxHashMap as HashMap;

/// The (key, weight) cells of layer k − 1 whose hat functions cover the centre of layer-k cell
/// `key`: its parent 9/16, the two parents' neighbours towards the child 3/16 each, the diagonal
/// 1/16 (shared between the two candidates at irregular corners, dropped where it coincides with
/// a side neighbour, as at valence-3 corners).
pub fn hat_parents(surface: &Surface, key: u64, k: u32) -> HatParents {
    let (_, i, j) = crate::geometry::cells::unkey(key, k);
    let parent = key >> 2;
    let du = if i % 2 == 0 { 2u8 } else { 0 };
    let dv = if j % 2 == 0 { 3u8 } else { 1 };
    let mut out = HatParents { cells: [(0, 0.0); 5], len: 0 };
    out.push(parent, 9.0 / 16.0);
    let (mut diag, mut nd) = ([0u64; 2], 0);
    if let Some((ak, am)) = surface.step(parent, k - 1, du) {
        out.push(ak, 3.0 / 16.0);
        if let Some((dk, _)) = surface.step(ak, k - 1, am.apply(dv)) {
            (diag[nd], nd) = (dk, nd + 1);
        }
    }
    if let Some((bk, bm)) = surface.step(parent, k - 1, dv) {
        out.push(bk, 3.0 / 16.0);
        if let Some((dk, _)) = surface.step(bk, k - 1, bm.apply(du)) {
            (diag[nd], nd) = (dk, nd + 1);
        }
    }
    let diag = &mut diag[..nd];
    diag.sort_unstable();
    let mut kept = [0u64; 2];
    let mut nk = 0;
    for (x, &d) in diag.iter().enumerate() {
        if (x == 0 || diag[x - 1] != d) && !out.iter().any(|(o, _)| *o == d) {
            (kept[nk], nk) = (d, nk + 1);
        }
    }
    let share = 1.0 / 16.0 / nk.max(1) as f32;
    for &d in &kept[..nk] {
        out.push(d, share);
    }
    out
}

/// Up to five (key, weight) cells of [`hat_parents`], without a heap allocation (it runs for
/// every upsampled cell an atlas taps).
#[derive(Clone, Copy, Debug)]
pub struct HatParents {
    cells: [(u64, f32); 5],
    len: usize,
}

impl HatParents {
    fn push(&mut self, key: u64, w: f32) {
        self.cells[self.len] = (key, w);
        self.len += 1;
    }
}

impl std::ops::Deref for HatParents {
    type Target = [(u64, f32)];
    fn deref(&self) -> &[(u64, f32)] {
        &self.cells[..self.len]
    }
}

impl IntoIterator for HatParents {
    type Item = (u64, f32);
    type IntoIter = std::iter::Take<std::array::IntoIter<(u64, f32), 5>>;
    fn into_iter(self) -> Self::IntoIter {
        self.cells.into_iter().take(self.len)
    }
}

/// A dense layer: colour, weight and provenance of every cell, by key.
pub struct Dense {
    pub rgb: Vec<[f32; 3]>,
    pub weight: Vec<f32>,
    pub provenance: Vec<u8>,
}

/// Materialises layer `k` of the independent pyramid: stored cells as they are, the others
/// upsampled layer by layer from layer 0, `unseen` where the layer-0 ancestor has no data.
pub fn materialise(layers: &[IndependentLayer], surface: &Surface, k: u32, unseen: [f32; 3]) -> Dense {
    let mut dense = dense_stored(&layers[0], surface.num_cells(0), unseen);
    for j in 1..=k {
        let stored = &layers[j as usize];
        let below = &dense;
        let cells: Vec<([f32; 3], f32, u8)> = (0..surface.num_cells(j))
            .into_par_iter()
            .map(|key| {
                if let Some(i) = stored.find(key) {
                    return (stored.rgb[i], stored.weight[i], stored.provenance[i]);
                }
                if below.provenance[(key >> 2) as usize] == provenance::UNSEEN {
                    return (unseen, 0.0, provenance::UNSEEN);
                }
                let (rgb, w) = hat(&hat_parents(surface, key, j), |p| {
                    let p = p as usize;
                    (below.provenance[p] != provenance::UNSEEN).then(|| (below.rgb[p], below.weight[p]))
                });
                (rgb, w, provenance::UPSAMPLED)
            })
            .collect();
        dense = Dense {
            rgb: cells.iter().map(|c| c.0).collect(),
            weight: cells.iter().map(|c| c.1).collect(),
            provenance: cells.iter().map(|c| c.2).collect(),
        };
    }
    dense
}

fn dense_stored(layer: &IndependentLayer, n: u64, unseen: [f32; 3]) -> Dense {
    let mut d = Dense {
        rgb: vec![unseen; n as usize],
        weight: vec![0.0; n as usize],
        provenance: vec![provenance::UNSEEN; n as usize],
    };
    for (i, &key) in layer.keys.iter().enumerate() {
        d.rgb[key as usize] = layer.rgb[i];
        d.weight[key as usize] = layer.weight[i];
        d.provenance[key as usize] = layer.provenance[i];
    }
    d
}

/// Normalised weighted mean of the values that exist.
fn hat(parents: &[(u64, f32)], value: impl Fn(u64) -> Option<([f32; 3], f32)>) -> ([f32; 3], f32) {
    let (mut rgb, mut w, mut total) = ([0.0f32; 3], 0.0f32, 0.0f32);
    for &(p, h) in parents {
        if let Some((c, cw)) = value(p) {
            for x in 0..3 {
                rgb[x] += h * c[x];
            }
            w += h * cw;
            total += h;
        }
    }
    if total > 0.0 { (rgb.map(|v| v / total), w / total) } else { ([0.0; 3], 0.0) }
}

/// Independent colours of selected cells of layer `k` (stored, upsampled or unseen), computed
/// through the layers below with memoisation instead of materialising whole layers.
pub fn independent_at(
    layers: &[IndependentLayer],
    surface: &Surface,
    k: u32,
    keys: &[u64],
    unseen: [f32; 3],
) -> HashMap<u64, [f32; 3]> {
    let mut memo: Vec<HashMap<u64, Option<[f32; 3]>>> = vec![HashMap::default(); k as usize + 1];
    fn value(
        layers: &[IndependentLayer],
        surface: &Surface,
        memo: &mut [HashMap<u64, Option<[f32; 3]>>],
        k: u32,
        key: u64,
    ) -> Option<[f32; 3]> {
        if let Some(v) = memo[k as usize].get(&key) {
            return *v;
        }
        let v = if let Some(i) = layers[k as usize].find(key) {
            Some(layers[k as usize].rgb[i])
        } else if k == 0 || layers[0].find(key >> (2 * k)).is_none() {
            None
        } else {
            let parents = hat_parents(surface, key, k);
            let vals: Vec<Option<[f32; 3]>> =
                parents.iter().map(|&(p, _)| value(layers, surface, memo, k - 1, p)).collect();
            let (rgb, _) = hat(&parents, |p| {
                let idx = parents.iter().position(|x| x.0 == p)?;
                vals[idx].map(|c| (c, 0.0))
            });
            Some(rgb)
        };
        memo[k as usize].insert(key, v);
        v
    }
    keys.iter().map(|&key| (key, value(layers, surface, &mut memo, k, key).unwrap_or(unseen))).collect()
}

/// Independent colours of the sorted cells `keys` of layer `k` (stored, upsampled or unseen),
/// as [`independent_at`] but layer by layer over sorted key lists: the cells each layer needs are
/// gathered top-down, their values computed bottom-up in parallel. For the millions of cells an
/// atlas refers to at fine layers.
pub fn independent_at_sorted(
    layers: &[IndependentLayer],
    surface: &Surface,
    k: u32,
    keys: &[u64],
    unseen: [f32; 3],
) -> Vec<[f32; 3]> {
    let mut needed: Vec<Vec<u64>> = vec![Vec::new(); k as usize + 1];
    let mut class: Vec<Vec<u32>> = vec![Vec::new(); k as usize + 1];
    needed[k as usize] = keys.to_vec();
    for j in (0..=k).rev() {
        class[j as usize] = classify(&needed[j as usize], &layers[j as usize].keys, &layers[0].keys, j);
        if j == 0 {
            break;
        }
        let (need, cls) = (&needed[j as usize], &class[j as usize]);
        // Neighbouring cells share most hat parents: each chunk's are deduplicated before the
        // global sort, which then sees about a quarter of them.
        let chunk = need.len().div_ceil(16 * rayon::current_num_threads()).max(4096);
        let local: Vec<Vec<u64>> = need
            .par_chunks(chunk)
            .zip(cls.par_chunks(chunk))
            .map(|(ks, cs)| {
                let mut p: Vec<u64> = ks
                    .iter()
                    .zip(cs)
                    .filter(|(_, c)| **c == UPSAMPLE)
                    .flat_map(|(&key, _)| hat_parents(surface, key, j).into_iter().map(|p| p.0))
                    .collect();
                p.sort_unstable();
                p.dedup();
                p
            })
            .collect();
        let mut parents = super::concat(local.iter().map(Vec::as_slice));
        drop(local);
        parents.par_sort_unstable();
        parents.dedup();
        needed[j as usize - 1] = parents;
    }
    let stored_at = |j: u32, c: u32| match c {
        UNSEEN => None,
        UPSAMPLE => unreachable!("resolved below"),
        i => Some(layers[j as usize].rgb[i as usize]),
    };
    // Layer 0 has no layer below: its classes are stored or unseen.
    let mut below: Vec<Option<[f32; 3]>> = class[0].par_iter().map(|&c| stored_at(0, c)).collect();
    for j in 1..=k {
        let prev = &needed[j as usize - 1];
        let per_base = crate::geometry::cells::cells_per_base(j - 1);
        let chunk = needed[j as usize].len().div_ceil(16 * rayon::current_num_threads()).max(4096);
        let values: Vec<Option<[f32; 3]>> = needed[j as usize]
            .par_chunks(chunk)
            .zip(class[j as usize].par_chunks(chunk))
            .flat_map_iter(|(ks, cs)| {
                // Most hat parents lie in the cell's own base cell: searched among that base
                // cell's few entries of `prev` (found once per base cell), the rest in all of it.
                let mut base = (u64::MAX, 0..0);
                let below = &below;
                ks.iter().zip(cs).map(move |(&key, &c)| {
                    if c != UPSAMPLE {
                        return stored_at(j, c);
                    }
                    let b = (key >> 2) / per_base;
                    if b != base.0 {
                        let lo = prev.partition_point(|&p| p < b * per_base);
                        let hi = lo + prev[lo..].partition_point(|&p| p < (b + 1) * per_base);
                        base = (b, lo..hi);
                    }
                    let (rgb, _) = hat(&hat_parents(surface, key, j), |p| {
                        let i = if p / per_base == b {
                            prev[base.1.clone()].binary_search(&p).ok().map(|i| i + base.1.start)
                        } else {
                            prev.binary_search(&p).ok()
                        };
                        i.and_then(|i| below[i]).map(|c| (c, 0.0))
                    });
                    Some(rgb)
                })
            })
            .collect();
        below = values;
    }
    below.into_iter().map(|v| v.unwrap_or(unseen)).collect()
}

/// [`classify`]: a cell's value is upsampled from the layer below, or it is unseen (no data at
/// its layer-0 ancestor); otherwise the class is its index among the layer's stored cells.
const UPSAMPLE: u32 = u32::MAX - 1;
const UNSEEN: u32 = u32::MAX;

/// The class of each of the sorted layer-j `keys`: merge walks over the sorted `stored` keys and
/// the layer-0 keys `seen` (no binary search per cell), in parallel chunks.
fn classify(keys: &[u64], stored: &[u64], seen: &[u64], j: u32) -> Vec<u32> {
    let chunk = keys.len().div_ceil(4 * rayon::current_num_threads()).max(4096);
    keys.par_chunks(chunk)
        .flat_map_iter(|ks| {
            let (mut s, mut z) = (Cursor::new(stored), Cursor::new(seen));
            ks.iter().map(move |&key| match s.find(key) {
                Some(i) => i as u32,
                None if j > 0 && z.find(key >> (2 * j)).is_some() => UPSAMPLE,
                None => UNSEEN,
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::surface::tests::cube;

    #[test]
    fn sorted_resolution_matches_the_memoised_one() {
        // Cube at L = 3: five faces seen at layer 0, scattered cells stored at layers 1 and 3.
        let s = cube();
        let layer = |keys: Vec<u64>| IndependentLayer {
            rgb: keys.iter().map(|&k| [(k % 7) as f32 / 7.0, (k % 5) as f32 / 5.0, 0.5]).collect(),
            weight: vec![1.0; keys.len()],
            provenance: vec![provenance::VIEW; keys.len()],
            keys,
        };
        let layers = vec![
            layer(vec![0, 1, 2, 3, 4]),
            layer((0..20).step_by(3).collect()),
            layer(Vec::new()),
            layer((0..320).step_by(7).collect()),
        ];
        let keys: Vec<u64> = (0..s.num_cells(3)).collect();
        let memo = independent_at(&layers, &s, 3, &keys, [0.5; 3]);
        let sorted = independent_at_sorted(&layers, &s, 3, &keys, [0.5; 3]);
        for (i, key) in keys.iter().enumerate() {
            assert_eq!(memo[key], sorted[i], "key {key}");
        }
        // Deeper, so the sorted resolution works in several chunks and most hat parents are
        // found within their base cell: every other layer-5 cell, stored cells at layers 2 and 4.
        let (m, r) = crate::Mesh::from_obj(std::path::Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../../shared/data/spot/spot_control_mesh.obj"
        )))
        .expect("spot control mesh");
        let s = Surface::new(&m, r, 5).expect("surface");
        let mut layers = vec![layer((0..s.num_cells(0)).filter(|k| k % 5 != 0).collect()), layer(Vec::new())];
        layers.push(layer((0..s.num_cells(2)).step_by(3).collect()));
        layers.push(layer(Vec::new()));
        layers.push(layer((0..s.num_cells(4)).step_by(11).collect()));
        layers.push(layer(Vec::new()));
        let keys: Vec<u64> = (0..s.num_cells(5)).step_by(2).collect();
        assert!(keys.len() > 2 * 4096 * 16);
        let memo = independent_at(&layers, &s, 5, &keys, [0.5; 3]);
        let sorted = independent_at_sorted(&layers, &s, 5, &keys, [0.5; 3]);
        for (i, key) in keys.iter().enumerate() {
            assert_eq!(memo[key], sorted[i], "key {key}");
        }
    }
}
