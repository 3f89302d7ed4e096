//! One layer of hemisphere arrays, stored compactly (DESIGN.md §4, "Captures"): per cell, a
//! bitmask of the n² elements that hold weight and those elements alone, as four f16 each
//! ((P, a) of [`super::fill::normalise`]). An element without weight is (0, 0, 0, 0) — it shows
//! the cell's independent colour — so leaving it out loses nothing. A view's extreme points or a
//! capture's directions usually cover a fraction of the disk, and f16 keeps 11 bits (≈ 66 dB).

use half::f16;
use half::slice::{HalfBitsSliceExt, HalfFloatSliceExt};

/// One layer of hemisphere arrays, sparse in cells and in elements: cell `i` (key `keys[i]`)
/// stores the elements whose bits are set in `mask[i·words..(i+1)·words]` (element e = a·n + b
/// at bit e), in element order, at `elements[start[i]..start[i + 1]]`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct DependentLayer {
    pub keys: Vec<u64>,
    pub provenance: Vec<u8>,
    /// n² bits per cell, in words of 64.
    pub mask: Vec<u64>,
    /// Index of each cell's first stored element, the element count appended.
    pub start: Vec<u64>,
    /// (P, a) of the stored elements as f16 bits.
    pub elements: Vec<[u16; 4]>,
    /// n of the n×n arrays.
    pub n: u32,
}

/// Mask words per cell for n×n arrays.
#[inline]
pub fn words(n: u32) -> usize {
    ((n * n) as usize).div_ceil(64)
}

#[inline]
fn encode(e: [f32; 4]) -> [u16; 4] {
    e.map(|x| f16::from_f32(x).to_bits())
}

#[inline]
fn decode(e: [u16; 4]) -> [f32; 4] {
    [to_f32(e[0]), to_f32(e[1]), to_f32(e[2]), to_f32(e[3])]
}

/// One f16 as f32, exactly, inlined: `half`'s conversion of a single value checks the CPU and
/// calls an F16C function each time, a third of a frame's array lookups (benches/README.md,
/// "The texture update's regression since f9f428f"). Shifting the half's exponent and mantissa
/// into place and multiplying by 2^112 rebiases the exponent and normalises subnormals exactly;
/// infinities and NaNs (which a loaded layer never holds, see
/// [`DependentLayer::inconsistency`]) take `half`'s path.
#[inline(always)]
fn to_f32(h: u16) -> f32 {
    if h & 0x7c00 == 0x7c00 {
        return f16::from_bits(h).to_f32();
    }
    let magnitude = f32::from_bits(((h & 0x7fff) as u32) << 13) * f32::from_bits(0x7780_0000);
    f32::from_bits(magnitude.to_bits() | ((h & 0x8000) as u32) << 16)
}

/// The place of element `e` among a cell's stored ones (its mask `m`), if it is stored.
#[inline]
fn rank(m: &[u64], e: usize) -> Option<usize> {
    let (word, bit) = (e / 64, e % 64);
    (m[word] >> bit & 1 == 1).then(|| {
        (m[..word].iter().map(|x| x.count_ones()).sum::<u32>() + (m[word] & ((1 << bit) - 1)).count_ones()) as usize
    })
}

impl DependentLayer {
    pub fn new(n: u32) -> DependentLayer {
        DependentLayer { n, start: vec![0], ..Default::default() }
    }

    pub fn len(&self) -> usize {
        self.keys.len()
    }
    pub fn is_empty(&self) -> bool {
        self.keys.is_empty()
    }
    pub fn find(&self, key: u64) -> Option<usize> {
        self.keys.binary_search(&key).ok()
    }
    /// Stored elements of all cells.
    pub fn num_elements(&self) -> usize {
        self.elements.len()
    }

    /// Appends a cell from its dense n² array; elements with a ≤ 0 are left out (they are
    /// zero). Cells must be appended in key order.
    pub fn push(&mut self, key: u64, arr: &[[f32; 4]], provenance: u8) {
        let w = words(self.n);
        let base = self.mask.len();
        self.mask.resize(base + w, 0);
        for (e, v) in arr.iter().enumerate() {
            if v[3] > 0.0 {
                self.mask[base + e / 64] |= 1 << (e % 64);
                self.elements.push(encode(*v));
            }
        }
        self.keys.push(key);
        self.provenance.push(provenance);
        self.start.push(self.elements.len() as u64);
    }

    /// Overwrites cell `i` with a dense n² array whose weighted elements (a > 0) are those the
    /// cell stores; `false`, writing nothing, where they differ.
    pub fn set_array(&mut self, i: usize, arr: &[[f32; 4]]) -> bool {
        let m = self.cell_mask(i);
        if arr.iter().enumerate().any(|(e, v)| (v[3] > 0.0) != (m[e / 64] >> (e % 64) & 1 == 1)) {
            return false;
        }
        let first = self.start[i] as usize;
        for (at, v) in (first..).zip(arr.iter().filter(|v| v[3] > 0.0)) {
            self.elements[at] = encode(*v);
        }
        true
    }

    /// Overwrites the colour P of stored element `at` (its strength a kept).
    #[inline]
    pub fn set_colour(&mut self, at: usize, rgb: [f32; 3]) {
        let e = &mut self.elements[at];
        for c in 0..3 {
            e[c] = f16::from_f32(rgb[c]).to_bits();
        }
    }

    /// Appends the layers one after another (their keys ascending across them).
    pub fn concat(n: u32, parts: &[DependentLayer]) -> DependentLayer {
        let cells: usize = parts.iter().map(DependentLayer::len).sum();
        let elements: usize = parts.iter().map(DependentLayer::num_elements).sum();
        let mut out = DependentLayer {
            keys: Vec::with_capacity(cells),
            provenance: Vec::with_capacity(cells),
            mask: Vec::with_capacity(cells * words(n)),
            start: Vec::with_capacity(cells + 1),
            elements: Vec::with_capacity(elements),
            n,
        };
        out.start.push(0);
        for p in parts {
            let offset = out.elements.len() as u64;
            out.keys.extend_from_slice(&p.keys);
            out.provenance.extend_from_slice(&p.provenance);
            out.mask.extend_from_slice(&p.mask);
            out.start.extend(p.start[1..].iter().map(|s| s + offset));
            out.elements.extend_from_slice(&p.elements);
        }
        out
    }

    /// Appends the cells of `other` (whose keys need not follow this layer's: callers sort).
    pub fn append(&mut self, other: DependentLayer) {
        let offset = self.elements.len() as u64;
        self.keys.extend_from_slice(&other.keys);
        self.provenance.extend_from_slice(&other.provenance);
        self.mask.extend_from_slice(&other.mask);
        self.start.extend(other.start[1..].iter().map(|s| s + offset));
        self.elements.extend_from_slice(&other.elements);
    }

    /// Cell `i`'s mask words.
    #[inline]
    pub fn cell_mask(&self, i: usize) -> &[u64] {
        let w = words(self.n);
        &self.mask[i * w..(i + 1) * w]
    }

    /// Element `e` of cell `i`: (P, a), zero where not stored.
    #[inline]
    pub fn element(&self, i: usize, e: usize) -> [f32; 4] {
        rank(self.cell_mask(i), e).map_or([0.0; 4], |r| decode(self.elements[self.start[i] as usize + r]))
    }

    /// Σ w·element of cell `i` over `taps` (element, weight), in their order: a frame's bilinear
    /// lookup of the cell's array, with its mask and first element read once.
    #[inline]
    pub fn weighted(&self, i: usize, taps: &[(usize, f32); 4]) -> [f32; 4] {
        let m = self.cell_mask(i);
        let first = self.start[i] as usize;
        let mut out = [0.0f32; 4];
        for &(e, w) in taps {
            if w > 0.0
                && let Some(r) = rank(m, e)
            {
                let v = decode(self.elements[first + r]);
                for (x, y) in out.iter_mut().zip(v) {
                    *x += w * y;
                }
            }
        }
        out
    }

    /// Cell `i` as a dense n² array (zeros where not stored).
    pub fn array_into(&self, i: usize, out: &mut [[f32; 4]]) {
        let (first, end) = (self.start[i] as usize, self.start[i + 1] as usize);
        let count = end - first;
        // Decoded at once (the f16 conversion is vectorised over a slice) into the front of
        // `out`, then moved out to the elements' places from the last: the r-th stored element
        // goes to an element e ≥ r, so nothing is overwritten before it is moved.
        let bits: &[u16] = bytemuck::cast_slice(&self.elements[first..end]);
        let floats: &mut [f32] = bytemuck::cast_slice_mut(&mut out[..count]);
        bits.reinterpret_cast::<f16>().convert_to_f32_slice(floats);
        let mut r = count;
        for (wi, &word) in self.cell_mask(i).iter().enumerate().rev() {
            let mut bits = word;
            while bits != 0 {
                let b = 63 - bits.leading_zeros() as usize;
                let e = wi * 64 + b;
                r -= 1;
                out[e] = out[r];
                bits &= !(1u64 << b);
            }
        }
        // Zero what is not stored (the front held the decoded values).
        let mask = self.cell_mask(i);
        for (e, o) in out.iter_mut().enumerate() {
            if mask[e / 64] >> (e % 64) & 1 == 0 {
                *o = [0.0; 4];
            }
        }
    }

    /// Cell `i` as a new dense n² array.
    pub fn array(&self, i: usize) -> Vec<[f32; 4]> {
        let mut out = vec![[0.0; 4]; (self.n * self.n) as usize];
        self.array_into(i, &mut out);
        out
    }

    /// The cells in the order `order` gives (indices into this layer).
    pub fn permuted(&self, order: &[usize]) -> DependentLayer {
        let w = words(self.n);
        let mut out = DependentLayer {
            keys: order.iter().map(|&i| self.keys[i]).collect(),
            provenance: order.iter().map(|&i| self.provenance[i]).collect(),
            mask: Vec::with_capacity(order.len() * w),
            start: Vec::with_capacity(order.len() + 1),
            elements: Vec::with_capacity(self.elements.len()),
            n: self.n,
        };
        out.start.push(0);
        for &i in order {
            out.mask.extend_from_slice(self.cell_mask(i));
            out.elements.extend_from_slice(&self.elements[self.start[i] as usize..self.start[i + 1] as usize]);
            out.start.push(out.elements.len() as u64);
        }
        out
    }

    /// Bytes held.
    pub fn bytes(&self) -> usize {
        self.keys.len() * (8 + 1 + 8) + self.mask.len() * 8 + self.elements.len() * 8
    }

    /// Whether the parts agree with each other (for a layer read from a file): `None` if they
    /// do, else what is wrong.
    pub fn inconsistency(&self) -> Option<String> {
        let (m, w) = (self.keys.len(), words(self.n));
        if self.provenance.len() != m || self.mask.len() != m * w || self.start.len() != m + 1 {
            return Some("its cell lists have different lengths".into());
        }
        if self.start[0] != 0 || self.start.windows(2).any(|s| s[1] < s[0]) {
            return Some("its element offsets are not ascending from 0".into());
        }
        if self.start[m] != self.elements.len() as u64 {
            return Some("its element offsets do not end at the element count".into());
        }
        let n2 = (self.n * self.n) as usize;
        for i in 0..m {
            let mask = self.cell_mask(i);
            let set: u64 = mask.iter().map(|x| x.count_ones() as u64).sum();
            if set != self.start[i + 1] - self.start[i] {
                return Some(format!("cell {i}: {set} mask bits but {} elements", self.start[i + 1] - self.start[i]));
            }
            if n2 % 64 != 0 && mask[w - 1] >> (n2 % 64) != 0 {
                return Some(format!("cell {i}: mask bits beyond the n² elements"));
            }
        }
        if self.elements.iter().any(|e| decode(*e).iter().any(|x| !x.is_finite())) {
            return Some("an element is not finite".into());
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_inlined_conversion_equals_halfs_for_every_half() {
        for h in 0..=u16::MAX {
            let (want, got) = (f16::from_bits(h).to_f32(), to_f32(h));
            assert!(want.to_bits() == got.to_bits() || (want.is_nan() && got.is_nan()), "{h:#06x}: {want} {got}");
        }
    }

    #[test]
    fn cells_round_trip_and_leave_weightless_elements_out() {
        for n in [2u32, 8, 9, 16] {
            let n2 = (n * n) as usize;
            let mut l = DependentLayer::new(n);
            let a: Vec<[f32; 4]> =
                (0..n2).map(|e| if e % 3 == 0 { [0.25, 0.5, e as f32 / n2 as f32, 0.75] } else { [0.0; 4] }).collect();
            let b: Vec<[f32; 4]> = (0..n2).map(|e| [1.0, 0.0, 0.0, if e == n2 - 1 { 1.0 } else { 0.0 }]).collect();
            l.push(3, &a, 1);
            l.push(9, &b, 2);
            assert_eq!(l.num_elements(), n2.div_ceil(3) + 1);
            assert!(l.inconsistency().is_none());
            for e in 0..n2 {
                let want = a[e];
                let got = l.element(0, e);
                assert!(want.iter().zip(got).all(|(x, y)| (x - y).abs() < 1e-3), "{n} {e}: {want:?} {got:?}");
            }
            assert_eq!(l.element(1, n2 - 1), [1.0, 0.0, 0.0, 1.0]);
            // A lookup's weighted taps: Σ w·element in tap order, unstored and weightless taps adding nothing.
            let taps = [(0, 0.25), (1, 0.5), (3, 0.0), (n2 - 1, 0.25)];
            let mut want = [0.0f32; 4];
            for &(e, w) in &taps {
                for (x, y) in want.iter_mut().zip(l.element(0, e)) {
                    *x += w * y;
                }
            }
            assert_eq!(l.weighted(0, &taps), want);
            assert_eq!(l.weighted(1, &taps), [0.25, 0.0, 0.0, 0.25]);
            assert_eq!(l.element(1, 0), [0.0; 4]);
            let dense = l.array(1);
            assert_eq!(dense[n2 - 1], [1.0, 0.0, 0.0, 1.0]);
            // Reordering and joining keep every cell's elements.
            let p = l.permuted(&[1, 0]);
            assert_eq!(p.keys, vec![9, 3]);
            assert_eq!(p.array(1), l.array(0));
            let j = DependentLayer::concat(
                n,
                &[l.clone(), {
                    let mut c = DependentLayer::new(n);
                    c.push(12, &a, 3);
                    c
                }],
            );
            assert_eq!(j.keys, vec![3, 9, 12]);
            assert_eq!(j.array(2), l.array(0));
            assert!(j.inconsistency().is_none());
        }
    }
}
