//! The view cells of the dependent pyramid (§6.1; DESIGN.md §4): every dependent view's cell
//! colours spread over each cell's n×n hemisphere array through its fade, one layer at a time.
//!
//! A view's cached contribution is its per-cell colour and mask lists ([`DependentPart`]),
//! whatever n is; the arrays exist only here, for the cells of one chunk of keys at a time, and
//! leave it compacted ([`DependentLayer`]). Per element, with f the view's fade there:
//!
//! * colour = Σ f·w·m·c / Σ f·w·m, with m the view's mask of the cell and w its depth share —
//!   or 1 for the views of a partition of unity, whose fades alone interpolate between them
//!   (weighing them by depth or footprint as well would skew the interpolation);
//! * α = Σ f·m ([`Strength::Normalised`]: a view shows at full strength from its own camera at
//!   any depth, its depth shares only weigh it against other views) or Σ f·share·m
//!   ([`Strength::Report`], the report's rule: a view between two layers shows at part strength
//!   on each);
//! * stored as (P, a) = (min(α, 1)·colour, min(α, 1)): shown as P + (1 − a)·independent
//!   ([`shown`]), exactly the report's "α ≥ 1 normalise, else add (1 − α) × the independent
//!   colour", and (P, a) average linearly under flood fill and filtering, so the dependent
//!   pyramid never depends on the independent one.

use super::dependent::DependentLayer;
use super::fill::DependentPart;
use super::{cell_frame, centre_uv, provenance};
use crate::directions::fade::{FadeCurve, fade};
use crate::directions::hemisphere::{self, Frame};
use crate::directions::partition::{Partition, Rule};
use crate::geometry::surface::Surface;
use glam::{DVec3, Vec2, Vec3};
use rayon::prelude::*;

/// How strongly dependent views show (DESIGN.md §4, "Captures").
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Strength {
    /// α from masks and fades: the depth shares are normalised across the two bracketing layers.
    Normalised,
    /// α = Σ depth share × mask × fade, as the report has it.
    Report,
}

impl crate::names::Named for Strength {
    const PARAMETER: &'static str = "dependent_strength";
    const NAMES: &'static [(&'static str, Strength)] =
        &[("normalised", Strength::Normalised), ("report", Strength::Report)];
    const ALIASES: &'static [(&'static str, Strength)] = &[("normalized", Strength::Normalised)];
}

/// Where a dependent view is valid.
#[derive(Clone, Copy, Debug)]
pub enum Validity<'a> {
    /// The whole visible hemisphere, fade 1.
    Whole,
    /// Extreme points (camera positions, in order) and a fade curve (§5, Fig. 2).
    Polygon(&'a [DVec3], &'a FadeCurve),
    /// One of the views whose fades are the partition of unity of [`crate::directions::partition`].
    Partition,
}

/// One dependent view as the splat needs it.
pub struct SplatView<'a> {
    pub eye: DVec3,
    pub validity: Validity<'a>,
    pub parts: &'a [DependentPart],
}

/// The colour a stored element (P, a) shows over the cell's independent colour.
#[inline]
pub fn shown(e: [f32; 4], indep: [f32; 3]) -> [f32; 3] {
    let rest = 1.0 - e[3];
    [e[0] + rest * indep[0], e[1] + rest * indep[1], e[2] + rest * indep[2]]
}

/// The stored element for sums over the views: colour C (Σ f·w·m·c), colour weight W (Σ f·w·m)
/// and strength A (Σ f·m or Σ f·share·m).
#[inline]
pub fn element(c: [f32; 3], w: f32, a: f32) -> [f32; 4] {
    match scale(w, a) {
        Some((s, a)) => [c[0] * s, c[1] * s, c[2] * s, a],
        None => [0.0; 4],
    }
}

/// The factor s that turns an element's colour sum C into P = s·C, and its stored strength
/// min(A, 1); `None` for an element without weight.
#[inline]
pub fn scale(w: f32, a: f32) -> Option<(f32, f32)> {
    if w <= 0.0 || a <= 0.0 {
        return None;
    }
    let a = a.min(1.0);
    Some((a / w, a))
}

/// What a cell's colour sums are made of, term by term, as [`splat_cells`] adds them (for
/// [`super::terms`]); `()` records nothing.
pub trait Tape {
    /// View `v`'s term `prod` = f·w·(m·rgb), with `fw` = f·w, is about to be added to the colour
    /// sum `acc` of element `e`.
    fn term(&mut self, e: usize, v: u32, fw: f32, prod: [f32; 3], acc: [f32; 3]);
}

impl Tape for () {
    #[inline(always)]
    fn term(&mut self, _: usize, _: u32, _: f32, _: [f32; 3], _: [f32; 3]) {}
}

/// Disk position of the direction from `p` towards `target`, in `frame`.
#[inline]
pub fn disk_towards(frame: &Frame, p: Vec3, target: DVec3) -> Vec2 {
    let d = (target - p.as_dvec3()).normalize_or_zero().as_vec3();
    hemisphere::to_disk(frame.to_local(d))
}

/// Largest key range splatted by one task (cells of one chunk are handled together).
const CHUNK: u64 = 1 << 12;

/// The view cells of dependent layer k from the views' parts there. `reach` is the angle (in
/// radians) over which the partition's weight runs out beyond the views' directions (about the
/// views' spacing), `rule` how its views share each direction. Deterministic: each cell's views
/// are summed in view order.
pub fn splat_layer(
    surface: &Surface,
    views: &[SplatView<'_>],
    k: u32,
    n: u32,
    strength: Strength,
    reach: f32,
    rule: Rule,
) -> DependentLayer {
    // Per view, its part at this layer.
    let lists: Vec<Option<&DependentPart>> =
        views.iter().map(|v| v.parts.iter().find(|p| p.layer == k && !p.entries.is_empty())).collect();
    let Some(hi) = lists.iter().flatten().filter_map(|p| p.entries.last().map(|e| e.0)).max() else {
        return DependentLayer::new(n);
    };
    let lo = lists.iter().flatten().filter_map(|p| p.entries.first().map(|e| e.0)).min().unwrap_or(0);
    let centres: Vec<Vec2> = (0..n)
        .flat_map(|a| (0..n).map(move |b| hemisphere::clamp_to_disk(hemisphere::element_centre(n, a, b))))
        .collect();
    let chunks: Vec<DependentLayer> = (lo / CHUNK..=hi / CHUNK)
        .into_par_iter()
        .map_init(
            || Scratch::new(n),
            |scratch, c| {
                let (a, b) = (c * CHUNK, (c + 1) * CHUNK);
                // Each view's entries in the chunk, then per key the (view, index) pairs (CSR).
                let ranges: Vec<(usize, usize)> = lists
                    .iter()
                    .map(|l| match l {
                        Some(p) => (p.entries.partition_point(|e| e.0 < a), p.entries.partition_point(|e| e.0 < b)),
                        None => (0, 0),
                    })
                    .collect();
                let mut out = DependentLayer::new(n);
                let span = (b - a) as usize;
                let mut count = std::mem::take(&mut scratch.count);
                let mut refs = std::mem::take(&mut scratch.refs);
                count.clear();
                count.resize(span + 1, 0);
                for (v, &(s, e)) in ranges.iter().enumerate() {
                    if let Some(p) = lists[v] {
                        for x in &p.entries[s..e] {
                            count[(x.0 - a) as usize + 1] += 1;
                        }
                    }
                }
                for i in 0..span {
                    count[i + 1] += count[i];
                }
                let total = count[span] as usize;
                refs.clear();
                refs.resize(total, (0, 0));
                let fill = &mut scratch.fill;
                fill.clear();
                fill.extend_from_slice(&count[..span]);
                for (v, &(s, e)) in ranges.iter().enumerate() {
                    if let Some(p) = lists[v] {
                        for (i, x) in p.entries[s..e].iter().enumerate() {
                            let slot = &mut fill[(x.0 - a) as usize];
                            refs[*slot as usize] = (v as u32, (s + i) as u32);
                            *slot += 1;
                        }
                    }
                }
                for off in 0..span {
                    let (s, e) = (count[off] as usize, count[off + 1] as usize);
                    if s == e {
                        continue;
                    }
                    let key = a + off as u64;
                    splat_cell(
                        surface,
                        views,
                        &lists,
                        &refs[s..e],
                        key,
                        k,
                        (strength, reach, rule),
                        &centres,
                        scratch,
                        &mut (),
                    );
                    out.push(key, &scratch.arr, provenance::VIEW);
                }
                (scratch.count, scratch.refs) = (count, refs);
                out
            },
        )
        .collect();
    DependentLayer::concat(n, &chunks)
}

/// The arrays of the cells `keys` (ascending, each with an entry of some view) of dependent
/// layer k, exactly as [`splat_layer`] makes them: for re-splatting the cells of re-imaged views
/// in place. Dense n² arrays, in the order of `keys`. `tape(i)` records the sums of cell
/// `keys[i]` as they are made, `done(i, tape, arr, sums)` sees each made array with its
/// per-element sums (C, W, A).
#[allow(clippy::too_many_arguments)]
pub fn splat_cells<T: Tape + Send, R: Send>(
    surface: &Surface,
    views: &[SplatView<'_>],
    keys: &[u64],
    k: u32,
    n: u32,
    (strength, reach, rule): (Strength, f32, Rule),
    tape: impl Fn() -> T + Sync + Send,
    done: impl Fn(usize, &mut T, &[[f32; 4]], &[([f32; 3], f32, f32)]) -> R + Sync + Send,
) -> Vec<R> {
    let lists: Vec<Option<&DependentPart>> =
        views.iter().map(|v| v.parts.iter().find(|p| p.layer == k && !p.entries.is_empty())).collect();
    let centres: Vec<Vec2> = (0..n)
        .flat_map(|a| (0..n).map(move |b| hemisphere::clamp_to_disk(hemisphere::element_centre(n, a, b))))
        .collect();
    const BATCH: usize = 64;
    keys.par_chunks(BATCH)
        .enumerate()
        .map_init(
            || (Scratch::new(n), tape(), vec![0usize; lists.len()]),
            |(scratch, tape, cursor), (c, ks)| {
                // Each view's first entry at or after the batch, then merge walks (the keys and
                // the entries ascend).
                for (at, l) in cursor.iter_mut().zip(&lists) {
                    *at = l.map_or(0, |p| p.entries.partition_point(|e| e.0 < ks[0]));
                }
                let mut refs: Vec<(u32, u32)> = Vec::with_capacity(lists.len());
                ks.iter()
                    .enumerate()
                    .map(|(i, &key)| {
                        // The cell's (view, entry) pairs in view order, as the CSR of splat_layer.
                        refs.clear();
                        for (v, (at, l)) in cursor.iter_mut().zip(&lists).enumerate() {
                            let Some(p) = l else { continue };
                            while *at < p.entries.len() && p.entries[*at].0 < key {
                                *at += 1;
                            }
                            if *at < p.entries.len() && p.entries[*at].0 == key {
                                refs.push((v as u32, *at as u32));
                            }
                        }
                        splat_cell(
                            surface,
                            views,
                            &lists,
                            &refs,
                            key,
                            k,
                            (strength, reach, rule),
                            &centres,
                            scratch,
                            tape,
                        );
                        done(c * BATCH + i, tape, &scratch.arr, &scratch.acc)
                    })
                    .collect::<Vec<_>>()
            },
        )
        .flatten_iter()
        .collect()
}

/// Per-task buffers.
struct Scratch {
    count: Vec<u32>,
    fill: Vec<u32>,
    refs: Vec<(u32, u32)>,
    /// Per element: Σ f·w·m·c, Σ f·w·m, Σ strength.
    acc: Vec<([f32; 3], f32, f32)>,
    arr: Vec<[f32; 4]>,
    disk: Vec<Vec2>,
    /// The partition's members: view, entry [m·rgb, m], colour weight and strength per unit
    /// of fade.
    members: Vec<(u32, [f32; 4], f32, f32)>,
    /// The members' masks and one element's weights.
    masks: Vec<f32>,
    weights: Vec<(u32, f32)>,
}

impl Scratch {
    fn new(n: u32) -> Scratch {
        let n2 = (n * n) as usize;
        Scratch {
            count: Vec::new(),
            fill: Vec::new(),
            refs: Vec::new(),
            acc: vec![([0.0; 3], 0.0, 0.0); n2],
            arr: vec![[0.0; 4]; n2],
            disk: Vec::new(),
            members: Vec::new(),
            masks: Vec::new(),
            weights: Vec::new(),
        }
    }
}

/// Adds view `v`'s entry `e` = [m·rgb, m] with fade `f`, colour weight `w` and strength `a`
/// to the sums of element `el`, telling `tape`.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn add(acc: &mut ([f32; 3], f32, f32), el: usize, v: u32, f: f32, e: &[f32; 4], w: f32, a: f32, tape: &mut impl Tape) {
    let fw = f * w;
    let prod = [fw * e[0], fw * e[1], fw * e[2]];
    tape.term(el, v, fw, prod, acc.0);
    for ch in 0..3 {
        acc.0[ch] += prod[ch];
    }
    acc.1 += fw * e[3];
    acc.2 += f * a * e[3];
}

/// One cell's array into `scratch.arr` from its views' entries `cell` ((view, entry index)).
#[allow(clippy::too_many_arguments)]
fn splat_cell(
    surface: &Surface,
    views: &[SplatView<'_>],
    lists: &[Option<&DependentPart>],
    cell: &[(u32, u32)],
    key: u64,
    k: u32,
    (strength, reach, rule): (Strength, f32, Rule),
    centres: &[Vec2],
    scratch: &mut Scratch,
    tape: &mut impl Tape,
) {
    let (c, ci, cj) = crate::geometry::cells::unkey(key, k);
    let p = surface.point(c, centre_uv(k, ci, cj));
    let frame = cell_frame(surface, key, k);
    scratch.acc.iter_mut().for_each(|a| *a = ([0.0; 3], 0.0, 0.0));
    // A view's colour weight and strength per unit of fade and mask.
    let weights = |v: u32, partition: bool| -> (f32, f32) {
        let share = lists[v as usize].expect("a view with an entry has a part").share;
        let w = if partition { 1.0 } else { share };
        match strength {
            Strength::Normalised => (w, 1.0),
            Strength::Report => (w, share),
        }
    };
    scratch.disk.clear();
    scratch.members.clear();
    for &(v, i) in cell {
        let view = &views[v as usize];
        let e = lists[v as usize].expect("a view with an entry has a part").entries[i as usize].1;
        let (w, a) = weights(v, false);
        match view.validity {
            Validity::Whole => {
                for (el, acc) in scratch.acc.iter_mut().enumerate() {
                    add(acc, el, v, 1.0, &e, w, a, tape);
                }
            }
            Validity::Polygon(points, curve) => {
                let q0 = disk_towards(&frame, p, view.eye);
                let poly: Vec<Vec2> = points.iter().map(|&x| disk_towards(&frame, p, x)).collect();
                for (el, (acc, &at)) in scratch.acc.iter_mut().zip(centres).enumerate() {
                    let f = fade(&poly, q0, at, curve);
                    if f > 0.0 {
                        add(acc, el, v, f, &e, w, a, tape);
                    }
                }
            }
            Validity::Partition => {
                scratch.disk.push(disk_towards(&frame, p, view.eye));
                let (w, a) = weights(v, true);
                scratch.members.push((v, e, w, a));
            }
        }
    }
    if !scratch.members.is_empty() {
        // The weight runs out about one view spacing beyond the views: the spacing angle in
        // disk units where the views are (the stereographic map stretches by (1 + |q|²)/2).
        let mean = scratch.disk.iter().copied().sum::<Vec2>() / scratch.disk.len() as f32;
        let reach_disk = 0.5 * reach * (1.0 + mean.length_squared().min(1.0));
        let mut part = Partition::new(&scratch.disk, reach_disk, rule);
        if rule == Rule::Fit {
            scratch.masks.clear();
            scratch.masks.extend(scratch.members.iter().map(|m| m.1[3]));
            part.set_masks(&scratch.masks);
        }
        // Elements beyond the views' box (plus the reach) get nothing: only those inside are
        // looked up (a capture's directions usually cover a small part of the disk).
        let (lo, hi) = if part.is_single() {
            (Vec2::splat(-2.0), Vec2::splat(2.0))
        } else {
            let (lo, hi) = scratch
                .disk
                .iter()
                .fold((Vec2::splat(f32::MAX), Vec2::splat(f32::MIN)), |(l, h), q| (l.min(*q), h.max(*q)));
            (lo - Vec2::splat(reach_disk), hi + Vec2::splat(reach_disk))
        };
        for (el, (acc, &at)) in scratch.acc.iter_mut().zip(centres).enumerate() {
            if at.x < lo.x || at.y < lo.y || at.x > hi.x || at.y > hi.y {
                continue;
            }
            part.weights_into(at, &mut scratch.weights);
            for &(owner, f) in &scratch.weights {
                let (v, e, w, a) = scratch.members[owner as usize];
                add(acc, el, v, f, &e, w, a, tape);
            }
        }
    }
    for (o, acc) in scratch.arr.iter_mut().zip(&scratch.acc) {
        *o = element(acc.0, acc.1, acc.2);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn report_strength_blends_in_the_rest_of_the_independent_colour() {
        // The report's rule: α = 0.4 (below 1) with colour (0.5, 0, 0) shows 0.4·(0.5, 0, 0) +
        // 0.6·independent; α = 3 is normalised and the independent colour plays no part.
        let e = element([0.2, 0.0, 0.0], 0.4, 0.4);
        assert!((e[0] - 0.2).abs() < 1e-6 && e[3] == 0.4);
        let indep = [0.0, 1.0, 0.5];
        let s = shown(e, indep);
        assert!((s[0] - 0.2).abs() < 1e-6 && (s[1] - 0.6).abs() < 1e-6 && (s[2] - 0.3).abs() < 1e-6);
        assert_eq!(element([1.5, 0.0, 3.0], 3.0, 3.0), [0.5, 0.0, 1.0, 1.0]);
        assert_eq!(shown([0.5, 0.0, 1.0, 1.0], indep), [0.5, 0.0, 1.0]);
        // Normalised strength: the colour weight (with depth shares) and α (without) differ; a
        // view at half share but full mask and fade shows at full strength.
        assert_eq!(element([0.25, 0.5, 0.0], 0.5, 1.0), [0.5, 1.0, 0.0, 1.0]);
        assert_eq!(element([0.0; 3], 0.0, 0.0), [0.0; 4]);
    }
}
