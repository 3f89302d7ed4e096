//! A view's id pixels in key order, from the raster's pieces: counted and placed by layer-0 cell
//! (the key's top bits) in parallel, then each cell's samples sorted on their own. Joining the
//! pieces and sorting the whole array by comparison was half of rasterising a photo.

use rayon::prelude::*;
use std::sync::atomic::{AtomicU64, Ordering};

/// The samples of `pieces`, ascending; `sample >> shift` is its layer-0 cell, below `buckets`.
pub fn sorted(pieces: Vec<Vec<u64>>, shift: u32, buckets: usize) -> Vec<u64> {
    let n: usize = pieces.iter().map(Vec::len).sum();
    // Per piece, its count of samples per cell (None: a key past the cells, never made by a view).
    let counts: Option<Vec<Vec<u32>>> = if n < (1 << 16) || buckets == 0 {
        None
    } else {
        pieces
            .par_iter()
            .map(|p| {
                let mut h = vec![0u32; buckets];
                for s in p {
                    *h.get_mut((s >> shift) as usize)? += 1;
                }
                Some(h)
            })
            .collect()
    };
    let Some(mut offsets) = counts else {
        let mut all = pieces.concat();
        all.par_sort_unstable();
        return all;
    };
    // Each piece's first place for each cell: cells in order, pieces in order within a cell.
    let mut starts = vec![0usize; buckets + 1];
    let mut at = 0u32;
    for b in 0..buckets {
        starts[b] = at as usize;
        for h in offsets.iter_mut() {
            let c = h[b];
            h[b] = at;
            at += c;
        }
    }
    starts[buckets] = n;
    let out: Vec<AtomicU64> = (0..n).into_par_iter().map(|_| AtomicU64::new(0)).collect();
    // The pieces write disjoint places (relaxed stores are plain stores).
    pieces.par_iter().zip(offsets.par_iter_mut()).for_each(|(p, off)| {
        for &s in p {
            let b = (s >> shift) as usize;
            out[off[b] as usize].store(s, Ordering::Relaxed);
            off[b] += 1;
        }
    });
    drop(pieces);
    let mut out: Vec<u64> = out.into_iter().map(AtomicU64::into_inner).collect();
    let mut cells = Vec::with_capacity(buckets);
    let mut rest = out.as_mut_slice();
    for w in starts.windows(2) {
        let (head, tail) = std::mem::take(&mut rest).split_at_mut(w[1] - w[0]);
        if head.len() > 1 {
            cells.push(head);
        }
        rest = tail;
    }
    cells.into_par_iter().for_each(|c| c.sort_unstable());
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sorts_like_the_plain_sort() {
        // Pseudo-random keys over 300 cells of 2^20, with repeats, in uneven pieces.
        let mut x = 12345u64;
        let mut a: Vec<u64> = (0..200_000)
            .map(|_| {
                x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                (x >> 11) % (300 << 20)
            })
            .collect();
        a.extend(a[..1000].to_vec());
        let pieces = vec![a[..7].to_vec(), a[7..150_000].to_vec(), Vec::new(), a[150_000..].to_vec()];
        let mut want = a.clone();
        want.sort_unstable();
        assert_eq!(sorted(pieces, 20, 300), want);
        // A key past the cells falls back to the plain sort.
        let mut b = vec![5u64 << 20; 70_000];
        b.push(400 << 20);
        b.push(1);
        let mut want = b.clone();
        want.sort_unstable();
        assert_eq!(sorted(vec![b], 20, 300), want);
    }
}
