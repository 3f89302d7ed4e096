//! Cells a dependent view sees but its id pixels missed (DESIGN.md §4, "Captures"). Where the
//! surface turns away from the camera, a cell's footprint narrows below the spacing of the id
//! pixels, and some cells between seen ones get no id pixel. In the independent pyramid the
//! other views and flood fill cover them; in the dependent one the view is then missing from
//! their partition, and from its own camera they show a neighbouring view's colour (two views
//! 30° apart on the spot cow: the second view's grazing flank lost 10 % of its pixels so).
//!
//! A missed cell lies between cells the view sees, on a line of at most [`REACH`] missed cells
//! along a cell axis, and faces the camera: it takes the view's entries at the two ends of the
//! line, interpolated linearly (averaged over both axes where both qualify). Only cells
//! between seen ones: at a silhouette or an occlusion the cells beyond have seen cells on one
//! side alone. One pass, from the view's own entries (no chains of filled cells).

use super::{Entries, cell_frame, centre_uv};
use crate::geometry::surface::Surface;
use glam::DVec3;
use rayon::prelude::*;

/// The longest run of missed cells filled: at grazing angles (cos θ ≈ 0.1 on the spot cow)
/// two in three cells of a row can go without an id pixel.
pub const REACH: u32 = 3;

/// `entries` (a view's, at layer k, ascending) with the cells it missed added.
pub fn add_missed(surface: &Surface, eye: DVec3, k: u32, entries: Entries) -> Entries {
    let has = |key: u64| entries.binary_search_by_key(&key, |e| e.0).ok();
    // The missed cells within REACH of a seen one along an axis.
    let mut candidates: Vec<u64> = entries
        .par_iter()
        .flat_map_iter(|e| {
            (0..4u8).flat_map(move |d| {
                let mut out = Vec::new();
                let (mut key, mut dir) = (e.0, d);
                for _ in 0..REACH {
                    let Some((next, map)) = surface.step(key, k, dir) else { break };
                    if has(next).is_some() {
                        break;
                    }
                    out.push(next);
                    (key, dir) = (next, map.apply(dir));
                }
                out
            })
        })
        .collect();
    candidates.par_sort_unstable();
    candidates.dedup();
    let seen_along = |key: u64, d: u8| -> Option<(u32, usize)> {
        let (mut key, mut dir) = (key, d);
        for steps in 1..=REACH {
            let (next, map) = surface.step(key, k, dir)?;
            if let Some(i) = has(next) {
                return Some((steps, i));
            }
            (key, dir) = (next, map.apply(dir));
        }
        None
    };
    let filled: Vec<(u64, [f32; 4])> = candidates
        .par_iter()
        .filter_map(|&key| {
            let (mut sum, mut count) = ([0.0f32; 4], 0.0f32);
            for axis in 0..2u8 {
                let (Some((a, i)), Some((b, j))) = (seen_along(key, axis), seen_along(key, axis + 2)) else {
                    continue;
                };
                if a + b > REACH + 1 {
                    continue;
                }
                // Linear along the line: the nearer end weighs more.
                let (wa, wb) = (b as f32 / (a + b) as f32, a as f32 / (a + b) as f32);
                for ((s, x), y) in sum.iter_mut().zip(entries[i].1).zip(entries[j].1) {
                    *s += wa * x + wb * y;
                }
                count += 1.0;
            }
            (count > 0.0 && faces(surface, key, k, eye)).then(|| (key, sum.map(|s| s / count)))
        })
        .collect();
    if filled.is_empty() {
        return entries;
    }
    merge(entries, filled)
}

/// Whether the cell's centre faces the camera at `eye`.
fn faces(surface: &Surface, key: u64, k: u32, eye: DVec3) -> bool {
    let (c, i, j) = crate::geometry::cells::unkey(key, k);
    let p = surface.point(c, centre_uv(k, i, j));
    let normal = cell_frame(surface, key, k).normal;
    normal.as_dvec3().dot(eye - p.as_dvec3()) > 0.0
}

/// Two ascending lists with distinct keys as one.
fn merge(a: Entries, b: Entries) -> Entries {
    let mut out = Vec::with_capacity(a.len() + b.len());
    let (mut a, mut b) = (a.into_iter().peekable(), b.into_iter().peekable());
    while let (Some(x), Some(y)) = (a.peek(), b.peek()) {
        out.push(if x.0 < y.0 { a.next() } else { b.next() }.expect("peeked"));
    }
    out.extend(a);
    out.extend(b);
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::surface::tests::cube;

    #[test]
    fn runs_of_missed_cells_between_seen_ones_are_filled_and_cells_beyond_are_not() {
        // Layer 3 of a unit cube's face (8 × 8 cells): a row seen at its ends with three cells
        // missed between, a row with four missed between (longer than REACH), a column with two
        // missed between, and cells beyond the seen ones. The camera faces the face from far away.
        let s = cube();
        let key = |i, j| crate::geometry::cells::key(0, i, j, 3);
        let e = |v: f32| [v, 0.0, 0.0, 1.0];
        let mut entries: Entries =
            vec![(key(0, 3), e(0.2)), (key(4, 3), e(0.6)), (key(0, 6), e(0.1)), (key(5, 6), e(0.9))];
        entries.sort_by_key(|x| x.0);
        let centre = s.point(0, glam::Vec2::splat(0.5)).as_dvec3();
        let normal = cell_frame(&s, key(2, 3), 3).normal.as_dvec3();
        let out = add_missed(&s, centre + 10.0 * normal, 3, entries.clone());
        let got = |i, j| out.iter().find(|x| x.0 == key(i, j)).map(|x| x.1);
        for (i, want) in [(1, 0.3), (2, 0.4), (3, 0.5)] {
            let v = got(i, 3).expect("between (0, 3) and (4, 3)");
            assert!((v[0] - want).abs() < 1e-6 && (v[3] - 1.0).abs() < 1e-6, "({i}, 3): {v:?}");
        }
        assert_eq!(got(2, 6), None, "four missed cells between: more than REACH");
        let v = got(0, 4).expect("between (0, 3) and (0, 6) along the other axis");
        assert!((v[0] - (2.0 * 0.2 + 0.1) / 3.0).abs() < 1e-6, "{v:?}");
        assert_eq!(got(0, 2), None, "seen on one side only");
        assert_eq!(got(5, 3), None, "beyond the row's end");
        assert!(out.windows(2).all(|w| w[0].0 < w[1].0));
        assert_eq!(out.len(), entries.len() + 5); // (1..=3, 3), (0, 4), (0, 5)
        // From behind the face, nothing is added.
        assert_eq!(add_missed(&s, centre - 10.0 * normal, 3, entries.clone()), entries);
    }
}
