//! One dependent view's terms in the arrays of its cells (DESIGN.md §4, "Captures"), kept so
//! that re-imaging that view again costs a few additions per element instead of a splat.
//!
//! A new image changes the view's colours m·rgb, not its cells, masks or fades, so in each
//! element it reaches only the view's colour term f·w·(m·rgb) changes; the sums W and A, and
//! with them the scale s = min(A, 1)/W of P = s·C, stay. Recorded while the view's cells are
//! splatted ([`splat::Tape`]), per element: the colour sum before the view's term, f·w, the
//! terms added after it (other views', in the splat's order) and s. Replaying them with new
//! colours adds the same numbers in the same order as the splat, so the elements are bit for
//! bit those of a build from scratch.
//!
//! They hold while every other view's contribution and the layer's cells are what they were:
//! the model drops them at any build that is not a re-image of this view alone.

use crate::directions::partition::Rule;
use crate::geometry::surface::Surface;
use crate::pyramid::DependentLayer;
use crate::pyramid::fill::DependentPart;
use crate::pyramid::filter::Refilter;
use crate::pyramid::provenance;
use crate::pyramid::splat::{self, SplatView, Strength, Tape};
use half::f16;
use half::slice::{HalfBitsSliceExt, HalfFloatSliceExt};
use rayon::prelude::*;

/// Cells splatted together while recording (their dense arrays and terms are held at once).
const BLOCK: usize = 4096;

/// One element the view reaches.
#[derive(Clone, Copy, Debug)]
struct Term {
    /// Where the element sits in the layer's `elements`.
    at: u32,
    /// The colour sum before the view's term.
    before: [f32; 3],
    /// The view's fade × colour weight there.
    fw: f32,
    /// P = s·C.
    s: f32,
}

/// The view's terms at one layer.
#[derive(Debug)]
struct LayerTerms {
    k: u32,
    /// The view's masks m as recorded (f32 bits), one per entry: another mask changes W and A.
    masks: Vec<u32>,
    /// Per entry, its first term, the term count appended.
    cells: Vec<u32>,
    terms: Vec<Term>,
    /// Per term, its first later product, the product count appended.
    after_start: Vec<u32>,
    /// The colour terms added after the view's, in order.
    after: Vec<[f32; 3]>,
}

/// One dependent view's terms at each layer where it has cells, and what else its re-image
/// redoes, per layer: the flood cells next to its cells and the filtered cells above them.
#[derive(Debug, Default)]
pub struct ViewTerms {
    layers: Vec<LayerTerms>,
    /// Per layer k (index), the flood cells to redo; `None` for a layer not recorded.
    flood: Vec<Option<Vec<u64>>>,
    /// Per layer k (index), the filtered cells to redo.
    refilter: Vec<Option<Refilter>>,
}

impl ViewTerms {
    /// Bytes held.
    pub fn bytes(&self) -> usize {
        let flood: usize = self.flood.iter().flatten().map(|f| f.len() * 8).sum();
        let refilter: usize = self.refilter.iter().flatten().map(Refilter::bytes).sum();
        flood
            + refilter
            + self
                .layers
                .iter()
                .map(|l| {
                    l.masks.len() * 4
                        + l.cells.len() * 4
                        + l.terms.len() * std::mem::size_of::<Term>()
                        + l.after_start.len() * 4
                        + l.after.len() * 12
                })
                .sum::<usize>()
    }

    /// Keeps the flood cells `keys` of layer k to redo.
    pub fn set_flood(&mut self, k: u32, keys: &[u64]) {
        let k = k as usize;
        if self.flood.len() <= k {
            self.flood.resize_with(k + 1, || None);
        }
        self.flood[k] = Some(keys.to_vec());
    }

    /// The flood cells of layer k to redo; `None` where not recorded.
    pub fn flood(&self, k: u32) -> Option<&[u64]> {
        self.flood.get(k as usize)?.as_deref()
    }

    /// Keeps the plan of the filtered cells of layer k to redo.
    pub fn set_refilter(&mut self, k: u32, plan: Refilter) {
        let k = k as usize;
        if self.refilter.len() <= k {
            self.refilter.resize_with(k + 1, || None);
        }
        self.refilter[k] = Some(plan);
    }

    /// The filtered cells of layer k to redo; `None` where not recorded.
    pub fn refilter(&self, k: u32) -> Option<&Refilter> {
        self.refilter.get(k as usize)?.as_ref()
    }

    /// About the bytes recording a view's `part` would take in `layer`: every stored element of
    /// its cells with two later terms, and a lookup of it by its parent's refilter.
    pub fn estimate(layer: &DependentLayer, part: &DependentPart) -> u64 {
        let elements: u64 =
            part.entries.iter().filter_map(|e| layer.find(e.0)).map(|i| layer.start[i + 1] - layer.start[i]).sum();
        let lookup = std::mem::size_of::<crate::directions::hemisphere::Taps>() as u64;
        elements * (std::mem::size_of::<Term>() as u64 + 4 + 2 * 12 + lookup) + part.entries.len() as u64 * 8
    }

    /// Writes the colours of the view's elements at layer k of `layer` from its new entries
    /// `part`; `false` (having written nothing at this layer) where the terms do not fit them (a
    /// mask or a cell changed).
    pub fn apply(&self, k: u32, part: &DependentPart, layer: &mut DependentLayer) -> bool {
        let Some(t) = self.layers.iter().find(|l| l.k == k) else { return false };
        if part.entries.len() != t.masks.len()
            || part.entries.iter().zip(&t.masks).any(|(e, &m)| e.1[3].to_bits() != m)
            || t.terms.last().is_some_and(|x| x.at as usize >= layer.num_elements())
        {
            return false;
        }
        // Cells in parallel, in runs of whole cells, each run writing its own span of the
        // layer's elements (terms are in element order).
        const RUN: usize = 1024;
        let mut runs: Vec<(usize, &mut [[u16; 4]])> = Vec::new();
        let (mut rest, mut offset) = (&mut layer.elements[..], 0usize);
        for first in (0..part.entries.len()).step_by(RUN) {
            let last = (first + RUN).min(part.entries.len());
            let (a, b) = (t.cells[first] as usize, t.cells[last] as usize);
            if a == b {
                continue;
            }
            let (lo, hi) = (t.terms[a].at as usize, t.terms[b - 1].at as usize + 1);
            let (_, tail) = std::mem::take(&mut rest).split_at_mut(lo - offset);
            let (span, tail) = tail.split_at_mut(hi - lo);
            (rest, offset) = (tail, hi);
            runs.push((first, span));
        }
        runs.into_par_iter().for_each(|(first, span)| {
            let last = (first + RUN).min(part.entries.len());
            let base = t.terms[t.cells[first] as usize].at as usize;
            let mut rgb: Vec<f32> = Vec::with_capacity(3 * (t.cells[last] - t.cells[first]) as usize);
            for (j, e) in (first..last).zip(&part.entries[first..last]) {
                for x in t.cells[j] as usize..t.cells[j + 1] as usize {
                    let term = &t.terms[x];
                    let mut acc = [0.0f32; 3];
                    for ch in 0..3 {
                        acc[ch] = term.before[ch] + term.fw * e.1[ch];
                    }
                    for p in &t.after[t.after_start[x] as usize..t.after_start[x + 1] as usize] {
                        for ch in 0..3 {
                            acc[ch] += p[ch];
                        }
                    }
                    rgb.extend(acc.map(|v| v * term.s));
                }
            }
            let mut bits = vec![0u16; rgb.len()];
            bits.reinterpret_cast_mut::<f16>().convert_from_f32_slice(&rgb);
            let terms = &t.terms[t.cells[first] as usize..t.cells[last] as usize];
            for (term, b) in terms.iter().zip(bits.chunks_exact(3)) {
                let el = &mut span[term.at as usize - base];
                el[..3].copy_from_slice(b);
            }
        });
        true
    }

    /// Re-splats view `view`'s cells at layer k into `layer` from every view's cached lists, as
    /// [`splat::splat_cells`] makes them, and records the view's terms there. `false` where a
    /// cell's weighted elements changed (`layer` is then partly updated).
    #[allow(clippy::too_many_arguments)]
    pub fn record(
        &mut self,
        surface: &Surface,
        layer: &mut DependentLayer,
        views: &[SplatView<'_>],
        view: usize,
        k: u32,
        rules: (Strength, f32, Rule),
    ) -> bool {
        let Some(part) = views[view].parts.iter().find(|p| p.layer == k && !p.entries.is_empty()) else {
            return true;
        };
        let n = layer.n;
        let n2 = (n * n) as usize;
        let mut out = LayerTerms {
            k,
            masks: part.entries.iter().map(|e| e.1[3].to_bits()).collect(),
            cells: Vec::with_capacity(part.entries.len() + 1),
            terms: Vec::new(),
            after_start: Vec::new(),
            after: Vec::new(),
        };
        out.cells.push(0);
        out.after_start.push(0);
        // At most every stored element of the view's cells (reserved: growing copies 100 MB).
        let most: u64 =
            part.entries.iter().filter_map(|e| layer.find(e.0)).map(|i| layer.start[i + 1] - layer.start[i]).sum();
        out.terms.reserve(most as usize);
        out.after_start.reserve(most as usize);
        let mut rank = vec![0u64; n2];
        let keys: Vec<u64> = part.entries.iter().map(|e| e.0).collect();
        for block in keys.chunks(BLOCK) {
            let made = splat::splat_cells(
                surface,
                views,
                block,
                k,
                n,
                rules,
                || Recorder::new(view as u32, n2),
                |_, tape, arr, sums| tape.take(arr, sums),
            );
            for (key, cell) in block.iter().zip(made) {
                let Some(i) = layer.find(*key) else { return false };
                if layer.provenance[i] != provenance::VIEW || !layer.set_array(i, &cell.arr) {
                    return false;
                }
                // Each weighted element's place among the cell's stored ones.
                let mut r = 0;
                for (e, v) in cell.arr.iter().enumerate() {
                    rank[e] = r;
                    r += u64::from(v[3] > 0.0);
                }
                for (x, &(e, before, fw, s)) in cell.terms.iter().enumerate() {
                    let Ok(at) = u32::try_from(layer.start[i] + rank[e]) else { return false };
                    out.terms.push(Term { at, before, fw, s });
                    let (a, b) = (cell.after_start[x] as usize, cell.after_start[x + 1] as usize);
                    out.after.extend_from_slice(&cell.after[a..b]);
                    let Ok(end) = u32::try_from(out.after.len()) else { return false };
                    out.after_start.push(end);
                }
                let Ok(end) = u32::try_from(out.terms.len()) else { return false };
                out.cells.push(end);
            }
        }
        self.layers.push(out);
        true
    }
}

/// One cell's recorded terms.
struct CellTerms {
    arr: Vec<[f32; 4]>,
    /// (element, colour sum before the view's term, f·w, s) of its weighted elements.
    terms: Vec<(usize, [f32; 3], f32, f32)>,
    after_start: Vec<u32>,
    after: Vec<[f32; 3]>,
}

/// The tape of one cell at a time.
struct Recorder {
    view: u32,
    /// Per element: the sum before the view's term and its f·w, once the view added it.
    own: Vec<Option<([f32; 3], f32)>>,
    /// Per element, the terms added after the view's.
    after: Vec<Vec<[f32; 3]>>,
}

impl Recorder {
    fn new(view: u32, n2: usize) -> Recorder {
        Recorder { view, own: vec![None; n2], after: vec![Vec::new(); n2] }
    }

    /// The cell just made (its array and sums), the tape cleared for the next.
    fn take(&mut self, arr: &[[f32; 4]], sums: &[([f32; 3], f32, f32)]) -> CellTerms {
        let mut cell = CellTerms { arr: arr.to_vec(), terms: Vec::new(), after_start: vec![0], after: Vec::new() };
        for (e, (own, after)) in self.own.iter_mut().zip(&mut self.after).enumerate() {
            if let Some((before, fw)) = own.take() {
                // The element holds weight (the view's mask may be 0: its term is then 0 too).
                if let Some((s, _)) = splat::scale(sums[e].1, sums[e].2) {
                    cell.terms.push((e, before, fw, s));
                    cell.after.extend_from_slice(after);
                    cell.after_start.push(cell.after.len() as u32);
                }
            }
            after.clear();
        }
        cell
    }
}

impl Tape for Recorder {
    #[inline]
    fn term(&mut self, e: usize, v: u32, fw: f32, prod: [f32; 3], acc: [f32; 3]) {
        if v == self.view {
            self.own[e] = Some((acc, fw));
        } else if self.own[e].is_some() {
            self.after[e].push(prod);
        }
    }
}
