//! Filtering (§6.2, step 3): a cell still missing at layer k takes the area-weighted mean of its
//! children at layer k + 1 that have data. Dependent data is filtered only where the filtered
//! weight is positive (so independent colour is not copied down the dependent layers); the
//! remaining elements take the cell's independent colour, with weight 0.

use super::flood::{sort_dependent, sort_independent};
use super::{Arrays, DependentLayer, IndependentLayer, cell_area, cell_frame, provenance};
use crate::directions::hemisphere::{Taps, lookups, resample};
use crate::geometry::surface::Surface;
use glam::Vec4;
use half::f16;
use half::slice::{HalfBitsSliceExt, HalfFloatSliceExt};
use rayon::prelude::*;

/// Parents (at layer k) of `fine_keys` that `coarse` lacks.
fn missing_parents(fine_keys: &[u64], has: impl Fn(u64) -> bool) -> Vec<u64> {
    let mut p: Vec<u64> = fine_keys.iter().map(|k| k >> 2).collect();
    p.dedup(); // fine keys are sorted, so their parents are too
    p.retain(|&k| !has(k));
    p
}

/// The filtered value of cell `p` of layer k: the area-weighted mean colour of its children in
/// `fine` that have data, and their weight averaged over all four children's area.
pub fn filtered(surface: &Surface, fine: &IndependentLayer, p: u64, k: u32) -> ([f32; 3], f32) {
    filtered_at(surface, fine, p, k, [0, 1, 2, 3].map(|q| fine.find((p << 2) | q)))
}

/// [`filtered`] with the children's indices in `fine` known (`None` for a child without data).
pub fn filtered_at(
    surface: &Surface,
    fine: &IndependentLayer,
    p: u64,
    k: u32,
    children: [Option<usize>; 4],
) -> ([f32; 3], f32) {
    let (mut rgb, mut w, mut area_data, mut area_all) = ([0.0f32; 3], 0.0f32, 0.0f32, 0.0f32);
    for (q, at) in children.into_iter().enumerate() {
        let child = (p << 2) | q as u64;
        let a = cell_area(surface, child, k + 1);
        area_all += a;
        if let Some(i) = at {
            for c in 0..3 {
                rgb[c] += a * fine.rgb[i][c];
            }
            w += a * fine.weight[i];
            area_data += a;
        }
    }
    (rgb.map(|v| v / area_data.max(f32::MIN_POSITIVE)), w / area_all.max(f32::MIN_POSITIVE))
}

/// Replaces the colour of each cell of `coarse` (layer k) whose four children `fine` (layer
/// k + 1) all hold by their area-weighted mean, so the layers agree where both are seen.
pub fn agree_independent(surface: &Surface, fine: &IndependentLayer, coarse: &mut IndependentLayer, k: u32) {
    let vals: Vec<Option<[f32; 3]>> = coarse
        .keys
        .par_iter()
        .map(|&p| {
            let children = [0, 1, 2, 3].map(|q| fine.find((p << 2) | q));
            children.iter().all(Option::is_some).then(|| filtered_at(surface, fine, p, k, children).0)
        })
        .collect();
    for (rgb, v) in coarse.rgb.iter_mut().zip(vals) {
        if let Some(v) = v {
            *rgb = v;
        }
    }
}

/// Fills cells of `coarse` (layer k) that are missing from the children in `fine` (layer k + 1).
pub fn filter_independent(surface: &Surface, fine: &IndependentLayer, coarse: &mut IndependentLayer, k: u32) {
    let parents = missing_parents(&fine.keys, |p| coarse.find(p).is_some());
    let vals: Vec<([f32; 3], f32)> = parents.par_iter().map(|&p| filtered(surface, fine, p, k)).collect();
    let start = coarse.keys.len();
    for (p, (rgb, w)) in parents.into_iter().zip(vals) {
        coarse.keys.push(p);
        coarse.rgb.push(rgb);
        coarse.weight.push(w);
        coarse.provenance.push(provenance::FILTERED);
    }
    sort_independent(coarse, &[0, start]);
}

/// Fills cells of the dependent `coarse` layer (k) from `fine` (k + 1), each child's array
/// resampled into the parent's frame: the area-weighted mean of the (P, a) elements, missing
/// children counting as weightless, i.e. the mean of the colours the children show.
pub fn filter_dependent(surface: &Surface, fine: &DependentLayer, coarse: &mut DependentLayer, k: u32, n: u32) {
    let n2 = (n * n) as usize;
    let parents = missing_parents(&fine.keys, |p| coarse.find(p).is_some());
    // Compacted as they are made, in chunks (dense arrays of every parent would take 16 · n²
    // bytes each).
    let chunk = parents.len().div_ceil(4 * rayon::current_num_threads()).max(64);
    let parts: Vec<DependentLayer> = parents
        .par_chunks(chunk)
        .map(|ps| {
            let mut out = DependentLayer::new(n);
            let mut num = vec![[0.0f32; 4]; n2]; // Σ area·P, Σ area·a
            let mut tmp = vec![[0.0f32; 4]; n2];
            let mut src = vec![[0.0f32; 4]; n2];
            for &p in ps {
                filtered_dependent(surface, fine, p, k, (&mut num, &mut tmp, &mut src));
                out.push(p, &num, provenance::FILTERED);
            }
            out
        })
        .collect();
    let start = coarse.keys.len();
    coarse.append(DependentLayer::concat(n, &parts));
    sort_dependent(coarse, &[0, start]);
}

/// A dependent filtered cell `p` of layer k into `num` from its children in `fine` (`tmp`,
/// `src`: scratch n² arrays).
pub fn filtered_dependent(surface: &Surface, fine: &DependentLayer, p: u64, k: u32, (num, tmp, src): Arrays<'_>) {
    let n = fine.n;
    let to = cell_frame(surface, p, k);
    num.fill([0.0; 4]); // Σ area·P, Σ area·a
    let mut area_all = 0.0f32;
    for q in 0..4 {
        let child = (p << 2) | q;
        let a = cell_area(surface, child, k + 1);
        area_all += a;
        if let Some(i) = fine.find(child) {
            // (P, a) is premultiplied already: weightless elements add nothing.
            fine.array_into(i, src);
            resample(src, &cell_frame(surface, child, k + 1), &to, n, tmp);
            for (s, t) in num.iter_mut().zip(tmp.iter()) {
                for c in 0..4 {
                    s[c] += a * t[c];
                }
            }
        }
    }
    // Missing children count as weightless: where nothing is left (a = 0) the element shows the
    // cell's independent colour.
    let inv = 1.0 / area_all.max(f32::MIN_POSITIVE);
    num.iter_mut().for_each(|s| *s = s.map(|v| v * inv));
}

/// What refiltering the dependent cells `parents` of a layer needs besides their children's
/// elements, found once: for a view re-imaged again, whose children change colour only (their
/// weighted elements and strengths stay, and so do the parents'). Per parent its children's
/// indices and areas, and per stored element the disk point each child is looked up at: the
/// numbers [`filtered_dependent`] computes, so the colours it writes are bit for bit the same.
#[derive(Debug, Default)]
pub struct Refilter {
    /// Per parent: its index in the coarse layer and 1 / the children's total area.
    parents: Vec<(u32, f32)>,
    /// Per parent, each child's index in the fine layer (`u32::MAX`: none) and area.
    children: Vec<[(u32, f32); 4]>,
    /// Per parent, its first lookup (the lookup count appended).
    start: Vec<u32>,
    /// Per stored element of a parent, per child with data (in child order): the taps looked
    /// up, [`Taps::NONE`] where the child adds nothing there.
    points: Vec<Taps>,
}

const NO_CHILD: u32 = u32::MAX;

impl Refilter {
    /// The plan of the (filtered) cells `parents` of `coarse` (layer k) from `fine`; `None`
    /// where it would not fit the u32 offsets.
    pub fn new(
        surface: &Surface,
        fine: &DependentLayer,
        coarse: &DependentLayer,
        parents: &[u64],
        k: u32,
    ) -> Option<Refilter> {
        let n = fine.n;
        let n2 = (n * n) as usize;
        // Runs of parents in parallel, each a plan of its own, joined in order.
        let made: Vec<Option<Refilter>> = parents
            .par_chunks(128)
            .map_init(
                || (vec![[0.0f32; 4]; n2], [(); 4].map(|()| Vec::with_capacity(n2))),
                |(src, per_child), ps| {
                    let mut out = Refilter { start: vec![0], ..Default::default() };
                    for &p in ps {
                        let i = coarse.find(p)?;
                        let to = cell_frame(surface, p, k);
                        let mut children = [(NO_CHILD, 0.0f32); 4];
                        let mut area_all = 0.0f32;
                        let mut have = 0;
                        for q in 0..4u64 {
                            let child = (p << 2) | q;
                            let a = cell_area(surface, child, k + 1);
                            area_all += a;
                            children[q as usize].1 = a;
                            if let Some(c) = fine.find(child) {
                                children[q as usize].0 = u32::try_from(c).ok()?;
                                fine.array_into(c, src);
                                per_child[have].clear();
                                per_child[have].extend(lookups(src, &cell_frame(surface, child, k + 1), &to, n));
                                have += 1;
                            }
                        }
                        let inv = 1.0 / area_all.max(f32::MIN_POSITIVE);
                        for e in stored(coarse, i) {
                            for l in &per_child[..have] {
                                out.points.push(l[e].map_or(Taps::NONE, |v| Taps::new(n, v)));
                            }
                        }
                        out.parents.push((u32::try_from(i).ok()?, inv));
                        out.children.push(children);
                        out.start.push(out.points.len() as u32);
                    }
                    Some(out)
                },
            )
            .collect();
        let mut out = Refilter { start: vec![0], ..Default::default() };
        for m in made {
            let m = m?;
            let offset = *out.start.last()?;
            out.parents.extend_from_slice(&m.parents);
            out.children.extend_from_slice(&m.children);
            out.points.extend_from_slice(&m.points);
            for &s in &m.start[1..] {
                out.start.push(offset.checked_add(s)?);
            }
        }
        Some(out)
    }

    /// Parents it redoes.
    pub fn len(&self) -> usize {
        self.parents.len()
    }
    pub fn is_empty(&self) -> bool {
        self.parents.is_empty()
    }

    pub fn bytes(&self) -> usize {
        self.parents.len() * (8 + 32 + 4) + self.points.len() * std::mem::size_of::<Taps>()
    }

    /// Writes the parents' colours in `coarse` from the children in `fine` as they are now.
    pub fn apply(&self, fine: &DependentLayer, coarse: &mut DependentLayer) {
        const RUN: usize = 128;
        let n = fine.n;
        let n2 = (n * n) as usize;
        // Runs of parents in parallel, each writing its own span of the coarse elements (the
        // parents ascend, and so do their elements).
        let mut runs: Vec<(usize, usize, &mut [[u16; 4]])> = Vec::new();
        let (mut rest, mut offset) = (&mut coarse.elements[..], 0usize);
        for first in (0..self.parents.len()).step_by(RUN) {
            let last = (first + RUN).min(self.parents.len());
            let lo = coarse.start[self.parents[first].0 as usize] as usize;
            let hi = coarse.start[self.parents[last - 1].0 as usize + 1] as usize;
            let (_, tail) = std::mem::take(&mut rest).split_at_mut(lo - offset);
            let (span, tail) = tail.split_at_mut(hi - lo);
            (rest, offset) = (tail, hi);
            runs.push((first, last, span));
        }
        let starts = &coarse.start;
        runs.into_par_iter().for_each_init(
            || (vec![vec![[0.0f32; 4]; n2]; 4], Vec::new(), Vec::new()),
            |(src, rgb, bits), (first, last, span)| {
                rgb.clear();
                // Other cells' elements lie between the parents': each parent's own place.
                let mut places: Vec<(usize, usize)> = Vec::with_capacity(last - first);
                let base = starts[self.parents[first].0 as usize] as usize;
                for j in first..last {
                    let (i, inv) = self.parents[j];
                    let mut have = 0;
                    let mut weight = [0.0f32; 4];
                    for &(c, a) in &self.children[j] {
                        if c != NO_CHILD {
                            fine.array_into(c as usize, &mut src[have]);
                            weight[have] = a;
                            have += 1;
                        }
                    }
                    let count = (starts[i as usize + 1] - starts[i as usize]) as usize;
                    places.push((starts[i as usize] as usize - base, count));
                    let points = &self.points[self.start[j] as usize..self.start[j + 1] as usize];
                    debug_assert_eq!(points.len(), count * have);
                    for e in points.chunks_exact(have.max(1)).take(count) {
                        // `filtered_dependent`'s sums, lane by lane (the strengths, lane 3, stay).
                        let mut num = Vec4::ZERO;
                        for (q, p) in e.iter().enumerate() {
                            if p.is_none() {
                                continue; // a zero element: adds nothing
                            }
                            let mut t = Vec4::ZERO;
                            for (at, wt) in p.weights(n) {
                                t += wt * Vec4::from_array(src[q][at]);
                            }
                            num += weight[q] * t;
                        }
                        rgb.extend_from_slice(&(num * inv).to_array()[..3]);
                    }
                }
                bits.clear();
                bits.resize(rgb.len(), 0u16);
                bits.reinterpret_cast_mut::<f16>().convert_from_f32_slice(rgb);
                let mut b = bits.chunks_exact(3);
                for (at, count) in places {
                    for (el, b) in span[at..at + count].iter_mut().zip(&mut b) {
                        el[..3].copy_from_slice(b);
                    }
                }
            },
        );
    }
}

/// The elements cell `i` of `layer` stores, in order.
fn stored(layer: &DependentLayer, i: usize) -> impl Iterator<Item = usize> + '_ {
    layer.cell_mask(i).iter().enumerate().flat_map(|(w, &word)| {
        let mut bits = word;
        std::iter::from_fn(move || {
            (bits != 0).then(|| {
                let b = bits.trailing_zeros() as usize;
                bits &= bits - 1;
                w * 64 + b
            })
        })
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::surface::tests::cube;

    #[test]
    fn filtering_a_fully_covered_layer_preserves_the_area_weighted_mean() {
        // A non-uniform quad mesh so cell areas differ.
        let p = [[0., 0., 0.], [3., 0., 0.], [2.5, 1.0, 0.], [0.0, 2.0, 0.]];
        let (m, r) =
            crate::Mesh::new(p.iter().map(|v| glam::Vec3::from(*v)).collect(), &[0, 4], &[0, 1, 2, 3], "q").unwrap();
        let s = Surface::new(&m, r, 3).unwrap();
        for k in 0..3u32 {
            let nf = s.num_cells(k + 1);
            let mut fine = IndependentLayer::default();
            for key in 0..nf {
                let x = (key as f32 * 0.37).sin().abs();
                fine.keys.push(key);
                fine.rgb.push([x, 1.0 - x, 0.5 * x]);
                fine.weight.push(1.0);
                fine.provenance.push(provenance::VIEW);
            }
            let mut coarse = IndependentLayer::default();
            filter_independent(&s, &fine, &mut coarse, k);
            assert_eq!(coarse.len() as u64, s.num_cells(k));
            let mean = |l: &IndependentLayer, k: u32| {
                let areas = s.cell_areas(k).unwrap();
                let mut acc = [0.0f64; 3];
                for (i, &key) in l.keys.iter().enumerate() {
                    for c in 0..3 {
                        acc[c] += areas[key as usize] as f64 * l.rgb[i][c] as f64;
                    }
                }
                acc
            };
            let (a, b) = (mean(&fine, k + 1), mean(&coarse, k));
            for c in 0..3 {
                assert!((a[c] - b[c]).abs() < 1e-4 * a[c].abs().max(1.0), "{a:?} vs {b:?}");
            }
            assert!(coarse.provenance.iter().all(|&p| p == provenance::FILTERED));
        }
    }

    #[test]
    fn agreeing_takes_the_childrens_mean_only_where_all_four_hold() {
        let s = cube();
        let (k, p) = (1u32, crate::geometry::cells::key(2, 1, 1, 1));
        let other = crate::geometry::cells::key(2, 0, 0, 1);
        let mut fine = IndependentLayer::default();
        for q in 0..4u64 {
            fine.keys.push((p << 2) | q);
            fine.rgb.push([0.25 * q as f32, 1.0, 0.0]);
            fine.weight.push(1.0);
            fine.provenance.push(provenance::VIEW);
        }
        // `other` has one child only.
        fine.keys.push(other << 2);
        fine.rgb.push([1.0, 1.0, 1.0]);
        fine.weight.push(1.0);
        fine.provenance.push(provenance::VIEW);
        let mut keys = vec![p, other];
        keys.sort_unstable();
        let mut order: Vec<usize> = (0..fine.keys.len()).collect();
        order.sort_by_key(|&i| fine.keys[i]);
        fine = IndependentLayer {
            keys: order.iter().map(|&i| fine.keys[i]).collect(),
            rgb: order.iter().map(|&i| fine.rgb[i]).collect(),
            weight: order.iter().map(|&i| fine.weight[i]).collect(),
            provenance: order.iter().map(|&i| fine.provenance[i]).collect(),
        };
        let mut coarse = IndependentLayer {
            rgb: vec![[0.0, 0.0, 1.0]; 2],
            weight: vec![1.0; 2],
            provenance: vec![provenance::VIEW; 2],
            keys,
        };
        agree_independent(&s, &fine, &mut coarse, k);
        let at = |key| coarse.rgb[coarse.find(key).unwrap()];
        // Cube cells are equal in area: the plain mean of 0, 0.25, 0.5, 0.75.
        let m = at(p);
        assert!((m[0] - 0.375).abs() < 1e-5 && (m[1] - 1.0).abs() < 1e-5 && m[2].abs() < 1e-6, "{m:?}");
        assert_eq!(at(other), [0.0, 0.0, 1.0]);
    }

    #[test]
    fn dependent_filtering_shows_independent_colour_where_no_child_has_weight() {
        let s = cube();
        let n = 2;
        let child = crate::geometry::cells::key(2, 1, 1, 2);
        // The child has weight only in element 0.
        let mut arr = vec![[0.0f32; 4]; 4];
        arr[0] = [1.0, 0.0, 0.0, 1.0];
        let mut fine = DependentLayer::new(n);
        fine.push(child, &arr, provenance::VIEW);
        let mut coarse = DependentLayer::new(n);
        filter_dependent(&s, &fine, &mut coarse, 1, n);
        assert_eq!(coarse.keys, vec![child >> 2]);
        let data = coarse.array(0);
        let has = data.iter().filter(|e| e[3] > 0.0).count();
        assert!(has >= 1);
        let blue = [0.0, 0.0, 1.0];
        for e in &data {
            let shown = crate::pyramid::splat::shown(*e, blue);
            if e[3] > 0.0 {
                // Red premultiplied by the weight that came down, the rest independent blue.
                assert!((e[0] - e[3]).abs() < 1e-3 && e[2].abs() < 1e-5);
                assert!(e[3] <= 0.25 + 1e-3); // one child of four by area, cube cells equal
                assert!((shown[0] - e[3]).abs() < 1e-5 && (shown[2] - (1.0 - e[3])).abs() < 1e-5);
            } else {
                assert_eq!(*e, [0.0; 4]);
                assert_eq!(shown, blue);
            }
        }
    }
}
