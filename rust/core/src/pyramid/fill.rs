//! Views fill the cells they see (§6.1): each view adds its masked cell colours at its two
//! bracketing layers with its depth shares — to the independent pyramid, or, through its fade,
//! to every element of the cell's hemisphere array.

use super::{DependentLayer, IndependentLayer, cell_frame, concat, provenance};
use crate::error::Result;
use crate::fade::{FadeCurve, fade};
use crate::hemisphere::{self, Frame};
use crate::surface::Surface;
use crate::view::View;
use glam::{DVec3, Vec2, Vec3};
use rayon::prelude::*;

/// One view's weighted colours at one layer: (key, [w·m·r, w·m·g, w·m·b, w·m]) in key order.
pub type Entries = Vec<(u64, [f32; 4])>;

/// A view's entries at one layer: (layer, entries).
pub type IndependentPart = (u32, Entries);

/// One view's hemisphere contributions at one layer: keys and n² elements per key
/// ([w·m·f·r, w·m·f·g, w·m·f·b, w·m·f]).
pub struct DependentPart {
    pub layer: u32,
    pub keys: Vec<u64>,
    pub data: Vec<[f32; 4]>,
}

/// Independent contributions of a view at its bracketing layers (depth share 1 − f and f), from
/// one pass over its cache in parallel chunks.
pub fn independent_parts(view: &View) -> Result<Vec<IndependentPart>> {
    let shares: Vec<(u32, f32)> = view.depth_weights().into_iter().filter(|s| s.1 > 0.0).collect();
    let chunks = view.cell_chunks(&shares.iter().map(|s| s.0).collect::<Vec<_>>())?;
    let share_of: Vec<f32> =
        chunks.layers().iter().map(|k| shares.iter().find(|s| s.0 == *k).map_or(0.0, |s| s.1)).collect();
    let per_chunk: Vec<Vec<Entries>> = (0..chunks.len())
        .into_par_iter()
        .map(|c| {
            // Sized for the most cells the chunk can hold, so the lists never grow by copying.
            let mut out: Vec<Entries> =
                (0..share_of.len()).map(|l| Vec::with_capacity(chunks.max_cells(c, l))).collect();
            chunks.visit(c, |level, key, rgb, m| {
                if m > 0.0 {
                    out[level].push((key, entry(share_of[level], rgb, m)));
                }
            });
            out
        })
        .collect();
    let mut by_level: Vec<Vec<Entries>> = share_of.iter().map(|_| Vec::new()).collect();
    for lists in per_chunk {
        for (all, l) in by_level.iter_mut().zip(lists) {
            all.push(l);
        }
    }
    Ok(shares
        .iter()
        .map(|&(k, _)| {
            let level = chunks.layers().iter().position(|&x| x == k).expect("a layer asked for");
            (k, concat(by_level[level].iter().map(Vec::as_slice)))
        })
        .collect())
}

/// A view cell's contribution at a layer where the view's depth share is `w`: its colour and
/// mask `m` weighted by w·m.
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
    (0..=layers)
        .map(|k| {
            let lists: Vec<&[(u64, [f32; 4])]> =
                parts.iter().flat_map(|p| p.iter().filter(|(l, _)| *l == k).map(|(_, e)| e.as_slice())).collect();
            accumulate_layer(&lists)
        })
        .collect()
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
    Sums {
        keys: concat(chunks.iter().map(|c| c.keys.as_slice())),
        sums: concat(chunks.iter().map(|c| c.sums.as_slice())),
    }
}

/// Where a dependent view is valid: its extreme points (camera positions) and fade curve.
/// `None` means the whole visible hemisphere with fade 1.
pub struct Validity<'a> {
    pub extreme_points: Option<&'a [DVec3]>,
    pub curve: &'a FadeCurve,
}

/// Disk position of the direction from `p` towards `target`, in `frame`.
#[inline]
pub fn disk_towards(frame: &Frame, p: Vec3, target: DVec3) -> Vec2 {
    let d = (target - p.as_dvec3()).normalize_or_zero().as_vec3();
    hemisphere::to_disk(frame.to_local(d))
}

/// Hemisphere contributions of a dependent view at its bracketing layers.
pub fn dependent_parts(surface: &Surface, view: &View, validity: &Validity<'_>, n: u32) -> Result<Vec<DependentPart>> {
    let n2 = (n * n) as usize;
    let eye = view.camera().position();
    let centres: Vec<Vec2> = (0..n)
        .flat_map(|a| (0..n).map(move |b| hemisphere::clamp_to_disk(hemisphere::element_centre(n, a, b))))
        .collect();
    let mut out = Vec::new();
    let shares: Vec<(u32, f32)> = view.depth_weights().into_iter().filter(|s| s.1 > 0.0).collect();
    let colours = view.cell_colors_at(&shares.iter().map(|s| s.0).collect::<Vec<_>>())?;
    for (&(k, w), c) in shares.iter().zip(colours) {
        let cells: Vec<(u64, Vec<[f32; 4]>)> = (0..c.keys.len())
            .into_par_iter()
            .filter(|&i| c.mask[i] > 0.0)
            .filter_map(|i| {
                let key = c.keys[i];
                let (cell, ci, cj) = crate::cells::unkey(key, k);
                let p = surface.point(cell, super::centre_uv(k, ci, cj));
                let frame = cell_frame(surface, key, k);
                let q0 = disk_towards(&frame, p, eye);
                let poly: Option<Vec<Vec2>> =
                    validity.extreme_points.map(|e| e.iter().map(|&x| disk_towards(&frame, p, x)).collect());
                let wm = w * c.mask[i];
                let rgb = c.rgb[i];
                let mut any = false;
                let arr: Vec<[f32; 4]> = centres
                    .iter()
                    .map(|&e| {
                        let f = match &poly {
                            Some(poly) => fade(poly, q0, e, validity.curve),
                            None => 1.0,
                        };
                        let a = wm * f;
                        any |= a > 0.0;
                        [a * rgb[0], a * rgb[1], a * rgb[2], a]
                    })
                    .collect();
                any.then_some((key, arr))
            })
            .collect();
        let mut part = DependentPart {
            layer: k,
            keys: Vec::with_capacity(cells.len()),
            data: Vec::with_capacity(cells.len() * n2),
        };
        for (key, arr) in cells {
            part.keys.push(key);
            part.data.extend(arr);
        }
        out.push(part);
    }
    Ok(out)
}

/// Sums dependent parts per layer (view order kept). Values are still sums: [`normalise`] turns
/// them into colours once the independent pyramid is complete.
pub fn accumulate_dependent(parts: &[&[DependentPart]], layers: u32, n: u32) -> Vec<DependentLayer> {
    let n2 = (n * n) as usize;
    (0..=layers)
        .into_par_iter()
        .map(|k| {
            // (key, view, index in that view's part), sorted by key then view.
            let mut refs: Vec<(u64, usize, usize, usize)> = Vec::new();
            for (v, vp) in parts.iter().enumerate() {
                for (pi, p) in vp.iter().enumerate().filter(|(_, p)| p.layer == k) {
                    refs.extend(p.keys.iter().enumerate().map(|(i, &key)| (key, v, pi, i)));
                }
            }
            refs.sort_unstable();
            let mut layer = DependentLayer::default();
            let mut i = 0;
            while i < refs.len() {
                let key = refs[i].0;
                let mut acc = vec![[0.0f32; 4]; n2];
                while i < refs.len() && refs[i].0 == key {
                    let (_, v, pi, idx) = refs[i];
                    let src = &parts[v][pi].data[idx * n2..(idx + 1) * n2];
                    for (a, s) in acc.iter_mut().zip(src) {
                        for c in 0..4 {
                            a[c] += s[c];
                        }
                    }
                    i += 1;
                }
                layer.keys.push(key);
                layer.data.extend(acc);
                layer.provenance.push(provenance::VIEW);
            }
            layer
        })
        .collect()
}

/// The α rule of §6.1, stored so that it needs no independent colour: each element becomes
/// (P, a) with a = min(α, 1) and P = the dependent colour × a — where α ≥ 1 the normalised colour
/// (a = 1), where α < 1 the weighted sum itself. The colour shown is P + (1 − a)·independent
/// ([`shown`]), exactly the report's rule, and (P, a) average linearly under flood fill and
/// filtering, so the dependent pyramid never depends on the independent one.
pub fn normalise(layer: &mut DependentLayer) {
    layer.data.par_iter_mut().for_each(|e| {
        let alpha = e[3];
        if alpha >= 1.0 {
            *e = [e[0] / alpha, e[1] / alpha, e[2] / alpha, 1.0];
        }
    });
}

/// The colour a stored element (P, a) shows over the cell's independent colour.
#[inline]
pub fn shown(e: [f32; 4], indep: [f32; 3]) -> [f32; 3] {
    let rest = 1.0 - e[3];
    [e[0] + rest * indep[0], e[1] + rest * indep[1], e[2] + rest * indep[2]]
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

    #[test]
    fn alpha_below_one_blends_in_the_rest_of_the_independent_colour() {
        // Two cells with 1×1 arrays: α = 0.4 and α = 3.
        let mut l = DependentLayer {
            keys: vec![3, 4],
            data: vec![[0.2, 0.0, 0.0, 0.4], [1.5, 0.0, 3.0, 3.0]],
            provenance: vec![1, 1],
        };
        normalise(&mut l);
        let indep = [0.0, 1.0, 0.5];
        // α = 0.4 with colour (0.5, 0, 0): 0.4·(0.5, 0, 0) + 0.6·(0, 1, 0.5).
        let e = shown(l.data[0], indep);
        assert!((e[0] - 0.2).abs() < 1e-6 && (e[1] - 0.6).abs() < 1e-6 && (e[2] - 0.3).abs() < 1e-6);
        assert_eq!(l.data[0][3], 0.4);
        // α ≥ 1: normalised, the independent colour plays no part.
        assert_eq!(l.data[1], [0.5, 0.0, 1.0, 1.0]);
        assert_eq!(shown(l.data[1], indep), [0.5, 0.0, 1.0]);
    }
}
