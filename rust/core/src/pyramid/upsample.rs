//! Bottom-up upsampling (the report's footnote 2, DESIGN.md §4): a cell no view, flood or filter
//! filled takes the hat-reconstructed (bilinear between cell centres) value of the layer below,
//! across chart edges, with weights normalised over the cells that have data. Only cells whose
//! layer-0 ancestor has no data at all are unseen.

use super::{IndependentLayer, provenance};
use crate::surface::Surface;
use rayon::prelude::*;
use rustc_hash::FxHashMap as HashMap;

/// The (key, weight) cells of layer k − 1 whose hat functions cover the centre of layer-k cell
/// `key`: its parent 9/16, the two parents' neighbours towards the child 3/16 each, the diagonal
/// 1/16 (shared between the two candidates at irregular corners, dropped where it coincides with
/// a side neighbour, as at valence-3 corners).
pub fn hat_parents(surface: &Surface, key: u64, k: u32) -> Vec<(u64, f32)> {
    let (_, i, j) = crate::cells::unkey(key, k);
    let parent = key >> 2;
    let du = if i % 2 == 0 { 2u8 } else { 0 };
    let dv = if j % 2 == 0 { 3u8 } else { 1 };
    let mut out = vec![(parent, 9.0 / 16.0)];
    let a = surface.step(parent, k - 1, du);
    let b = surface.step(parent, k - 1, dv);
    let mut diag = Vec::new();
    if let Some((ak, am)) = a {
        out.push((ak, 3.0 / 16.0));
        if let Some((dk, _)) = surface.step(ak, k - 1, am.apply(dv)) {
            diag.push(dk);
        }
    }
    if let Some((bk, bm)) = b {
        out.push((bk, 3.0 / 16.0));
        if let Some((dk, _)) = surface.step(bk, k - 1, bm.apply(du)) {
            diag.push(dk);
        }
    }
    diag.sort_unstable();
    diag.dedup();
    diag.retain(|d| !out.iter().any(|(o, _)| o == d));
    let share = 1.0 / 16.0 / diag.len().max(1) as f32;
    out.extend(diag.into_iter().map(|d| (d, share)));
    out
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
