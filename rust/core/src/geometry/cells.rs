//! Cell keys: the hierarchy of DESIGN.md §2 as integers.
//!
//! Cell (c, i, j) at layer k covers u ∈ [i, i+1)/2^k, v ∈ [j, j+1)/2^k of layer-0 cell c. Its key is
//! `c·4^k + morton(i, j)`, which is also its index in every per-layer array. Morton order makes the
//! parent a bit shift (`key >> 2`), so sorting fine keys groups every coarser layer into runs.

/// Highest supported layer: 2^12 cells per side keeps `morton` within 24 bits and keys within u64
/// for any realistic base-cell count.
pub const MAX_LAYERS: u32 = 12;

/// Spreads the low 16 bits of `x` to the even bit positions.
#[inline]
fn spread(x: u32) -> u64 {
    let mut x = x as u64 & 0xffff;
    x = (x | (x << 8)) & 0x00ff_00ff;
    x = (x | (x << 4)) & 0x0f0f_0f0f;
    x = (x | (x << 2)) & 0x3333_3333;
    x = (x | (x << 1)) & 0x5555_5555;
    x
}

/// Inverse of [`spread`].
#[inline]
fn compact(x: u64) -> u32 {
    let mut x = x & 0x5555_5555;
    x = (x | (x >> 1)) & 0x3333_3333;
    x = (x | (x >> 2)) & 0x0f0f_0f0f;
    x = (x | (x >> 4)) & 0x00ff_00ff;
    x = (x | (x >> 8)) & 0x0000_ffff;
    x as u32
}

/// Morton code of (i, j): i in the even bits, j in the odd bits.
#[inline]
pub fn morton(i: u32, j: u32) -> u64 {
    spread(i) | (spread(j) << 1)
}

/// (i, j) of a Morton code.
#[inline]
pub fn demorton(m: u64) -> (u32, u32) {
    (compact(m), compact(m >> 1))
}

/// Number of cells a layer-0 cell splits into at layer k.
#[inline]
pub fn cells_per_base(k: u32) -> u64 {
    1u64 << (2 * k)
}

/// Key of cell (c, i, j) at layer k.
#[inline]
pub fn key(c: u32, i: u32, j: u32, k: u32) -> u64 {
    ((c as u64) << (2 * k)) | morton(i, j)
}

/// (c, i, j) of a key at layer k.
#[inline]
pub fn unkey(key: u64, k: u32) -> (u32, u32, u32) {
    let (i, j) = demorton(key & (cells_per_base(k) - 1));
    ((key >> (2 * k)) as u32, i, j)
}

/// The ancestor at layer `k` of a key at layer `fine` (k ≤ fine).
#[inline]
pub fn ancestor(key: u64, fine: u32, k: u32) -> u64 {
    key >> (2 * (fine - k))
}

/// Index of the cell containing parameter `t` ∈ [0, 1] along one axis at layer k. The closed end
/// t = 1 belongs to the last cell, so every point of [0,1]² lies in exactly one cell.
#[inline]
pub fn cell_index(t: f32, k: u32) -> u32 {
    let n = 1u32 << k;
    let i = t * n as f32;
    // i ≥ 1: truncation is the floor, without a libm call on baseline x86-64 (NaN gives 0).
    if i >= 1.0 { (i as u32).min(n - 1) } else { 0 }
}

/// Key at layer k of the point (u, v) of layer-0 cell c.
#[inline]
pub fn key_at(c: u32, u: f32, v: f32, k: u32) -> u64 {
    key(c, cell_index(u, k), cell_index(v, k), k)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn morton_round_trips_and_orders_children_after_parent() {
        for i in 0..64 {
            for j in 0..64 {
                let m = morton(i, j);
                assert_eq!(demorton(m), (i, j));
                // The parent of (i, j) is (i/2, j/2), and it is the key shifted by 2.
                assert_eq!(m >> 2, morton(i / 2, j / 2));
            }
        }
    }

    #[test]
    fn keys_enumerate_each_layer_densely() {
        for k in 0..4 {
            let n = 1u32 << k;
            let mut seen = vec![false; (3 * cells_per_base(k)) as usize];
            for c in 0..3 {
                for i in 0..n {
                    for j in 0..n {
                        let key = key(c, i, j, k);
                        assert_eq!(unkey(key, k), (c, i, j));
                        assert!(!seen[key as usize]);
                        seen[key as usize] = true;
                    }
                }
            }
            assert!(seen.iter().all(|&s| s));
        }
    }

    #[test]
    fn every_point_lies_in_exactly_one_cell_per_layer() {
        // Points on cell borders (t = i/2^k) and at the closed end t = 1 included.
        let ts: Vec<f32> = (0..=64).map(|i| i as f32 / 64.0).chain([0.3337, 0.999_999]).collect();
        for k in 0..=6 {
            let n = 1u32 << k;
            for &u in &ts {
                for &v in &ts {
                    let (i, j) = (cell_index(u, k), cell_index(v, k));
                    let containing = (0..n)
                        .flat_map(|a| (0..n).map(move |b| (a, b)))
                        .filter(|&(a, b)| {
                            let inside = |t: f32, a: u32| {
                                let lo = a as f32 / n as f32;
                                let hi = (a + 1) as f32 / n as f32;
                                t >= lo && (t < hi || (a == n - 1 && t <= 1.0))
                            };
                            inside(u, a) && inside(v, b)
                        })
                        .collect::<Vec<_>>();
                    assert_eq!(containing, vec![(i, j)], "u={u} v={v} k={k}");
                    // The fine cell's ancestor is the coarse cell of the same point.
                    if k > 0 {
                        assert_eq!(ancestor(key_at(0, u, v, k), k, k - 1), key_at(0, u, v, k - 1));
                    }
                }
            }
        }
    }
}
