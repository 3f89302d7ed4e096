//! Re-imaging an independent view (painting) in one pass over its cache. The view's geometry did
//! not change, so it sees the same cells with the same masks and only their colours move: each
//! cell's new contribution replaces the old one in the view's part, the difference is added to
//! the layer's sums, and the cell's stored colour is recomputed from them — in place, in
//! parallel over chunks of whole cells ([`View::cell_chunks`]), with no intermediate lists.
//! What depends on those cells (flood and filtered cells) is redone by
//! [`super::update::refill_independent`] from the marks left here.

use crate::error::Result;
use crate::geometry::lod::Lod;
use crate::pyramid::fill::{BaseLookup, BaseWeights, IndependentPart, Sums, colour, entry};
use crate::pyramid::{Cursor, IndependentLayer, concat, split_at_cuts};
use crate::view::View;
use rayon::prelude::*;

/// Where one view's part entries sit, layer by layer: the index of each entry's key in the
/// summed layer and in the pyramid's independent layer. Re-imaging keeps a view's keys, and
/// incremental builds keep both key sets, so a painted view finds them once and reuses them
/// until the next full build (no key searches per repaint).
pub struct Slots {
    layers: Vec<(Vec<u32>, Vec<u32>)>,
}

impl Slots {
    /// The slots of `part` in `sums` and `layers`; `None` if a key is missing from either.
    pub fn find(part: &[IndependentPart], sums: &[Sums], layers: &[IndependentLayer]) -> Option<Slots> {
        let mut out = Vec::with_capacity(part.len());
        for (k, entries) in part {
            out.push((
                slots_in(entries, &sums.get(*k as usize)?.keys)?,
                slots_in(entries, &layers.get(*k as usize)?.keys)?,
            ));
        }
        Some(Slots { layers: out })
    }
}

/// Where each of the (sorted) entries' keys sits in the sorted `keys`: merge walks in parallel
/// chunks; `None` if one is missing.
fn slots_in(entries: &[(u64, [f32; 4])], keys: &[u64]) -> Option<Vec<u32>> {
    let chunk = entries.len().div_ceil(4 * rayon::current_num_threads()).max(1024);
    let parts: Vec<Option<Vec<u32>>> = entries
        .par_chunks(chunk)
        .map(|es| {
            let mut at = Cursor::new(keys);
            es.iter().map(|e| at.find(e.0).map(|i| i as u32)).collect()
        })
        .collect();
    let parts: Vec<Vec<u32>> = parts.into_iter().collect::<Option<_>>()?;
    Some(concat(parts.iter().map(Vec::as_slice)))
}

/// One chunk's share of one layer: the part's entries whose cells lie in the chunk, their slots,
/// and the pieces of the sums and of the layer those slots fall in (each at its offset).
struct Piece<'a> {
    share: f32,
    base: BaseLookup<'a>,
    entries: &'a mut [(u64, [f32; 4])],
    in_sums: &'a [u32],
    in_layer: &'a [u32],
    sums: &'a mut [[f64; 4]],
    sums_at: usize,
    rgb: &'a mut [[f32; 3]],
    weight: &'a mut [f32],
    marks: &'a mut [u8],
    layer_at: usize,
    /// The next entry, the cells whose contribution changed, and whether every cell seen so
    /// far matched the part (listed exactly when its mask is positive).
    next: usize,
    changed: usize,
    matches: bool,
}

impl Piece<'_> {
    fn visit(&mut self, key: u64, rgb: [f32; 3], mask: f32) {
        let i = self.next;
        let listed = i < self.entries.len() && self.entries[i].0 == key;
        if mask <= 0.0 || !listed {
            // A masked-out cell must not be listed, a seen one must.
            self.matches &= mask <= 0.0 && !listed;
            return;
        }
        self.next += 1;
        let new = entry(self.share * self.base.weight(key), rgb, mask);
        let old = &mut self.entries[i].1;
        if *old == new {
            return;
        }
        let s = &mut self.sums[self.in_sums[i] as usize - self.sums_at];
        for c in 0..4 {
            s[c] += new[c] as f64 - old[c] as f64;
        }
        *old = new;
        let li = self.in_layer[i] as usize - self.layer_at;
        (self.rgb[li], self.weight[li], self.marks[li]) = (colour(s), s[3] as f32, 1);
        self.changed += 1;
    }

    fn complete(&self) -> bool {
        self.matches && self.next == self.entries.len()
    }
}

/// Re-images `view` (the same camera and geometry, a new image) in `part`, its cached
/// contributions (made at the level of detail `lod` and base weights `base`), whose entries sit
/// at `slots`: updates `sums`, the view cells' colours and
/// weights in `layers`, and marks those cells in `marks` (one byte per cell of each layer).
/// Returns the number of changed cells per layer, or `None` if the view's cells or masks differ
/// from `part` (the image's alpha went to or from zero somewhere): then `part`, `sums`,
/// `layers` and `marks` are partly updated and the caller must build from scratch.
#[allow(clippy::too_many_arguments)]
pub fn repaint(
    view: &View,
    lod: Lod,
    base: &BaseWeights,
    part: &mut [IndependentPart],
    slots: &Slots,
    sums: &mut [Sums],
    layers: &mut [IndependentLayer],
    marks: &mut [Vec<u8>],
) -> Result<Option<Vec<usize>>> {
    let shares = crate::pyramid::fill::independent_shares(view, lod);
    let ks: Vec<u32> = shares.iter().map(|s| s.0).collect();
    let in_range = |k: u32| (k as usize) < sums.len().min(layers.len()).min(marks.len());
    if part.len() != ks.len() || slots.layers.len() != ks.len() || part.iter().zip(&ks).any(|(p, &k)| p.0 != k) {
        return Ok(None);
    }
    if !ks.iter().all(|&k| in_range(k)) || ks.windows(2).any(|w| w[0] >= w[1]) {
        return Ok(None);
    }
    let chunks = view.cell_chunks(&ks)?;
    let n = chunks.len();
    let num_layers = layers.len();
    if n == 0 {
        // No samples: nothing seen before either, or the part is not this view's.
        return Ok(part.iter().all(|p| p.1.is_empty()).then(|| vec![0; num_layers]));
    }
    // Each layer's arrays, borrowed once (the view's layers are distinct).
    let mut targets: Vec<Option<(&mut Sums, &mut IndependentLayer, &mut Vec<u8>)>> =
        sums.iter_mut().zip(layers.iter_mut()).zip(marks.iter_mut()).map(|((s, l), m)| Some((s, l, m))).collect();
    // Pieces per chunk, one per level (the chunks' order of layers, finest first).
    let mut per_chunk: Vec<Vec<Piece<'_>>> = (0..n).map(|_| Vec::with_capacity(ks.len())).collect();
    let mut parts: Vec<Option<&mut IndependentPart>> = part.iter_mut().map(Some).collect();
    for (level, &k) in chunks.layers().iter().enumerate() {
        let pi = ks.iter().position(|&x| x == k).expect("a layer of the view");
        let (_, entries) = parts[pi].take().expect("each layer once");
        let (in_sums, in_layer) = (&slots.layers[pi].0, &slots.layers[pi].1);
        let Some((s, l, m)) = targets[k as usize].take() else { return Ok(None) };
        if in_sums.len() != entries.len() || in_layer.len() != entries.len() || m.len() != l.len() {
            return Ok(None);
        }
        // Chunk c holds the entries from its first cell up to the next chunk's.
        let mut cuts: Vec<usize> =
            (0..n).map(|c| entries.partition_point(|e| e.0 < chunks.first_key(c, level))).collect();
        cuts[0] = 0;
        cuts.push(entries.len());
        let at = |slots: &[u32], len: usize| -> Vec<usize> {
            let mut out: Vec<usize> = cuts.iter().map(|&i| slots.get(i).map_or(len, |&x| x as usize)).collect();
            out[0] = 0;
            out
        };
        let (sums_cuts, layer_cuts) = (at(in_sums, s.sums.len()), at(in_layer, l.len()));
        let e_pieces = split_at_cuts(entries.as_mut_slice(), &cuts);
        let s_pieces = split_at_cuts(s.sums.as_mut_slice(), &sums_cuts);
        let r_pieces = split_at_cuts(l.rgb.as_mut_slice(), &layer_cuts);
        let w_pieces = split_at_cuts(l.weight.as_mut_slice(), &layer_cuts);
        let m_pieces = split_at_cuts(m.as_mut_slice(), &layer_cuts);
        let pieces = e_pieces.into_iter().zip(s_pieces).zip(r_pieces).zip(w_pieces).zip(m_pieces);
        for (c, ((((entries, sums), rgb), weight), marks)) in pieces.enumerate() {
            per_chunk[c].push(Piece {
                share: shares[pi].1,
                base: base.lookup(k),
                entries,
                in_sums: &in_sums[cuts[c]..cuts[c + 1]],
                in_layer: &in_layer[cuts[c]..cuts[c + 1]],
                sums,
                sums_at: sums_cuts[c],
                rgb,
                weight,
                marks,
                layer_at: layer_cuts[c],
                next: 0,
                changed: 0,
                matches: true,
            });
        }
    }
    let results: Vec<Vec<(bool, usize)>> = per_chunk
        .into_par_iter()
        .enumerate()
        .map(|(c, mut pieces)| {
            chunks.visit(c, |level, key, rgb, mask| pieces[level].visit(key, rgb, mask));
            pieces.iter().map(|p| (p.complete(), p.changed)).collect()
        })
        .collect();
    let mut changed = vec![0; num_layers];
    for r in results {
        for (level, (complete, count)) in r.into_iter().enumerate() {
            if !complete {
                return Ok(None);
            }
            changed[chunks.layers()[level] as usize] += count;
        }
    }
    Ok(Some(changed))
}
