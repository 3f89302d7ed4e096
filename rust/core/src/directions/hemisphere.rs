//! The hemisphere mapping of Appendix B and the n×n arrays over it (DESIGN.md §4).
//!
//! A direction ω towards the camera, in a cell's frame (normal n on +y, tangent x = ∂P/∂u on +x,
//! z = x × y), maps to (s, t) = −(x, z) / (1 + y): the upper hemisphere onto the unit disk, the
//! normal to (0, 0), the horizon to the unit circle. (The report's "pixel minus camera" would
//! divide by zero looking straight down; the direction towards the camera does not.)
//! An n×n array covers [−1, 1]²; element (a, b) has its centre at
//! (s, t) = (−1 + (2a + 1)/n, −1 + (2b + 1)/n) and is stored at index a·n + b. Element centres
//! outside the disk hold the value of the nearest disk point.

use glam::{Mat3, Vec2, Vec3};
use std::sync::OnceLock;

/// Hemisphere array sizes allowed (`hemisphere=n`, default 8).
pub const SIZE_RANGE: std::ops::RangeInclusive<u32> = 2..=32;
pub const DEFAULT_SIZE: u32 = 8;

/// A cell frame: normal and tangent, orthonormal.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Frame {
    pub normal: Vec3,
    pub tangent: Vec3,
}

impl Frame {
    /// World direction → local (x, y, z) with y along the normal.
    #[inline]
    pub fn to_local(&self, w: Vec3) -> Vec3 {
        Vec3::new(w.dot(self.tangent), w.dot(self.normal), w.dot(self.tangent.cross(self.normal)))
    }
    /// Local (x, y, z) → world direction.
    #[inline]
    pub fn to_world(&self, l: Vec3) -> Vec3 {
        l.x * self.tangent + l.y * self.normal + l.z * self.tangent.cross(self.normal)
    }
}

/// (s, t) of a unit local direction. Directions below the horizon (y ≤ 0) are moved onto it
/// first, so the result is always in the closed unit disk and finite.
#[inline]
pub fn to_disk(l: Vec3) -> Vec2 {
    let l = if l.y > 0.0 { l } else { horizon(l) };
    -Vec2::new(l.x, l.z) / (1.0 + l.y)
}

/// The horizon direction nearest to `l` (its tangential part, normalised).
fn horizon(l: Vec3) -> Vec3 {
    let h = Vec2::new(l.x, l.z);
    let h = if h.length_squared() > 0.0 { h.normalize() } else { Vec2::X };
    Vec3::new(h.x, 0.0, h.y)
}

/// Unit local direction of a disk point; points outside the disk go to the nearest disk point.
#[inline]
pub fn from_disk(p: Vec2) -> Vec3 {
    let p = clamp_to_disk(p);
    let r2 = p.length_squared();
    Vec3::new(-2.0 * p.x, 1.0 - r2, -2.0 * p.y) / (1.0 + r2)
}

#[inline]
pub fn clamp_to_disk(p: Vec2) -> Vec2 {
    let r2 = p.length_squared();
    if r2 > 1.0 { p / r2.sqrt() } else { p }
}

/// Centre of element (a, b) of an n×n array.
#[inline]
pub fn element_centre(n: u32, a: u32, b: u32) -> Vec2 {
    Vec2::new(-1.0 + (2 * a + 1) as f32 / n as f32, -1.0 + (2 * b + 1) as f32 / n as f32)
}

/// Bilinear weights of (s, t) in an n×n array, clamped at the borders: four (index, weight).
#[inline]
pub fn bilinear(n: u32, p: Vec2) -> [(usize, f32); 4] {
    Taps::new(n, p).weights(n)
}

/// The four taps of a bilinear lookup, kept compactly: the first tap's element, the step to
/// the next row and column (0 at a border) and the fractions, from which [`bilinear`]'s
/// weights follow with the same arithmetic.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Taps {
    pub first: u16,
    pub da: u8,
    pub db: u8,
    pub wa: f32,
    pub wb: f32,
}

impl Taps {
    /// No lookup (the element adds nothing).
    pub const NONE: Taps = Taps { first: 0, da: u8::MAX, db: 0, wa: 0.0, wb: 0.0 };

    #[inline]
    pub fn is_none(&self) -> bool {
        self.da == u8::MAX
    }

    #[inline]
    pub fn new(n: u32, p: Vec2) -> Taps {
        let f = |x: f32| ((x + 1.0) * 0.5 * n as f32 - 0.5).clamp(0.0, (n - 1) as f32);
        let (fa, fb) = (f(p.x), f(p.y));
        // fa, fb ≥ 0: truncation is the floor, without a libm call on baseline x86-64.
        let (a0, b0) = (fa as u32, fb as u32);
        let (a1, b1) = ((a0 + 1).min(n - 1), (b0 + 1).min(n - 1));
        Taps {
            first: (a0 * n + b0) as u16,
            da: (a1 - a0) as u8,
            db: (b1 - b0) as u8,
            wa: fa - a0 as f32,
            wb: fb - b0 as f32,
        }
    }

    /// (element, weight) of the four taps, in the order (a0, b0), (a1, b0), (a0, b1), (a1, b1).
    #[inline]
    pub fn weights(self, n: u32) -> [(usize, f32); 4] {
        let (i, da, db) = (self.first as usize, self.da as usize * n as usize, self.db as usize);
        let (wa, wb) = (self.wa, self.wb);
        [(i, (1.0 - wa) * (1.0 - wb)), (i + da, wa * (1.0 - wb)), (i + db, (1.0 - wa) * wb), (i + da + db, wa * wb)]
    }
}

/// An n×n array expressed in `from`'s frame, resampled into `to`'s frame: each element of the
/// result looks up, bilinearly, the direction its centre stands for. Used where data moves
/// between cells (flood fill, filtering), whose frames differ, most of all across charts.
///
/// The hot loop of building a capture's dependent pyramid: the element centres' directions
/// come from a table, the two frames are one rotation, and elements whose four taps all fall
/// outside the source's weighted elements (a capture's directions cover part of the disk) are
/// zero without a gather.
pub fn resample(src: &[[f32; 4]], from: &Frame, to: &Frame, n: u32, out: &mut [[f32; 4]]) {
    for (o, p) in out.iter_mut().zip(lookups(src, from, to, n)) {
        *o = match p {
            Some(p) => lookup(src, n, p),
            None => [0.0; 4],
        };
    }
}

/// The bilinear lookup of disk point `p` in `src` (n×n), taps summed in [`bilinear`]'s order.
#[inline]
pub fn lookup(src: &[[f32; 4]], n: u32, p: Vec2) -> [f32; 4] {
    let mut v = [0.0f32; 4];
    for (i, wt) in bilinear(n, p) {
        for c in 0..4 {
            v[c] += wt * src[i][c];
        }
    }
    v
}

/// Per element of an array in `to`'s frame, the disk point of `src` (in `from`'s frame) that
/// [`resample`] looks up; `None` where all four taps fall outside `src`'s support (the
/// element is zero).
pub fn lookups<'a>(
    src: &[[f32; 4]],
    from: &Frame,
    to: &Frame,
    n: u32,
) -> impl ExactSizeIterator<Item = Option<Vec2>> + 'a {
    let support = support(src, n);
    let basis = |f: &Frame| Mat3::from_cols(f.tangent, f.normal, f.tangent.cross(f.normal));
    // `to`-local → world → `from`-local.
    let m = basis(from).transpose() * basis(to);
    let scale = 0.5 * n as f32;
    let last = (n - 1) as f32;
    centre_directions(n).iter().map(move |&d| {
        let (lo, hi) = support?;
        let p = to_disk(m * d);
        // Continuous element coordinates of p, clamped (as `bilinear` computes them): its taps
        // with weight lie less than one element from them.
        let at = |x: f32| ((x + 1.0) * scale - 0.5).clamp(0.0, last);
        let (fa, fb) = (at(p.x), at(p.y));
        let outside = fa <= lo.0 - 1.0 || fa >= hi.0 + 1.0 || fb <= lo.1 - 1.0 || fb >= hi.1 + 1.0;
        (!outside).then_some(p)
    })
}

/// The bounding box, in element coordinates (a, b), of the elements of `src` that hold weight
/// or colour; `None` where there are none.
fn support(src: &[[f32; 4]], n: u32) -> Option<((f32, f32), (f32, f32))> {
    let (mut lo, mut hi) = ((u32::MAX, u32::MAX), (0u32, 0u32));
    for a in 0..n {
        for b in 0..n {
            if src[(a * n + b) as usize] != [0.0; 4] {
                lo = (lo.0.min(a), lo.1.min(b));
                hi = (hi.0.max(a), hi.1.max(b));
            }
        }
    }
    (lo.0 != u32::MAX).then_some(((lo.0 as f32, lo.1 as f32), (hi.0 as f32, hi.1 as f32)))
}

/// The unit local directions of an n×n array's element centres (`from_disk`), made once per n.
fn centre_directions(n: u32) -> &'static [Vec3] {
    static TABLES: [OnceLock<Vec<Vec3>>; *SIZE_RANGE.end() as usize + 1] = [const { OnceLock::new() }; 33];
    TABLES[n as usize]
        .get_or_init(|| (0..n).flat_map(|a| (0..n).map(move |b| from_disk(element_centre(n, a, b)))).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normal_maps_to_the_centre_and_horizon_to_the_circle() {
        assert_eq!(to_disk(Vec3::Y), Vec2::ZERO);
        for k in 0..16 {
            let a = k as f32 * std::f32::consts::TAU / 16.0;
            let h = Vec3::new(a.cos(), 0.0, a.sin());
            assert!((to_disk(h).length() - 1.0).abs() < 1e-6);
            // Below the horizon clamps onto it rather than leaving the disk.
            let below = Vec3::new(a.cos(), -0.5, a.sin()).normalize();
            assert!((to_disk(below) - to_disk(h)).length() < 1e-6);
        }
        assert!(to_disk(-Vec3::Y).is_finite());
    }

    #[test]
    fn mapping_round_trips() {
        for i in 0..20 {
            for j in 0..20 {
                let p = Vec2::new(-1.0 + i as f32 / 9.5, -1.0 + j as f32 / 9.5);
                if p.length() <= 1.0 {
                    let l = from_disk(p);
                    assert!((l.length() - 1.0).abs() < 1e-5 && l.y >= -1e-6);
                    assert!((to_disk(l) - p).length() < 1e-5, "{p}");
                }
            }
        }
        let f = Frame { normal: Vec3::new(0.0, 0.0, 1.0), tangent: Vec3::X };
        let w = Vec3::new(0.3, -0.4, 0.866).normalize();
        assert!((f.to_world(f.to_local(w)) - w).length() < 1e-6);
    }

    #[test]
    fn resampling_into_a_rotated_frame_rotates_the_array() {
        let n = 8;
        let from = Frame { normal: Vec3::Y, tangent: Vec3::X };
        // The same hemisphere, tangent turned by 90° about the normal.
        let to = Frame { normal: Vec3::Y, tangent: Vec3::Z };
        let src: Vec<[f32; 4]> = (0..n * n).map(|i| [i as f32, 0.0, 0.0, 1.0]).collect();
        let mut out = vec![[0.0; 4]; (n * n) as usize];
        resample(&src, &from, &to, n, &mut out);
        // Same frame: identity (up to the disk clamp of corner elements).
        let mut same = vec![[0.0; 4]; (n * n) as usize];
        resample(&src, &from, &from, n, &mut same);
        for a in 0..n {
            for b in 0..n {
                let i = (a * n + b) as usize;
                if element_centre(n, a, b).length() < 0.95 {
                    assert!((same[i][0] - src[i][0]).abs() < 1e-3);
                    // A direction at (s, t) in `to` is at a 90° rotated (s, t) in `from`.
                    let w = to.to_world(from_disk(element_centre(n, a, b)));
                    let p = to_disk(from.to_local(w));
                    let want: f32 = bilinear(n, p).iter().map(|&(j, wt)| wt * src[j][0]).sum();
                    assert!((out[i][0] - want).abs() < 1e-4);
                }
            }
        }
    }

    #[test]
    fn skipping_elements_outside_the_support_changes_nothing() {
        // A blob of weight near the horizon and one at an edge element, frames tilted against
        // each other: the result equals looking every element up.
        let n = 16;
        let from = Frame { normal: Vec3::Y, tangent: Vec3::X };
        let normal = Vec3::new(0.3, 1.0, -0.2).normalize();
        let to = Frame { normal, tangent: Vec3::Z.cross(normal).normalize() };
        let mut src = vec![[0.0f32; 4]; (n * n) as usize];
        for (a, b) in [(12, 3), (13, 3), (12, 4), (0, 8), (15, 15)] {
            src[(a * n + b) as usize] = [0.5, 0.25 * a as f32, 1.0, 1.0];
        }
        for (f, t) in [(&from, &to), (&to, &from), (&from, &from)] {
            let mut out = vec![[9.0; 4]; (n * n) as usize];
            resample(&src, f, t, n, &mut out);
            for a in 0..n {
                for b in 0..n {
                    let p = to_disk(f.to_local(t.to_world(from_disk(element_centre(n, a, b)))));
                    let mut want = [0.0f32; 4];
                    for (j, wt) in bilinear(n, p) {
                        for c in 0..4 {
                            want[c] += wt * src[j][c];
                        }
                    }
                    let got = out[(a * n + b) as usize];
                    assert!((0..4).all(|c| (got[c] - want[c]).abs() < 1e-5), "({a}, {b}): {got:?} vs {want:?}");
                }
            }
        }
        let mut out = vec![[9.0; 4]; (n * n) as usize];
        resample(&vec![[0.0; 4]; (n * n) as usize], &from, &to, n, &mut out);
        assert!(out.iter().all(|e| *e == [0.0; 4]));
    }

    #[test]
    fn bilinear_hits_element_centres() {
        let n = 8;
        for a in 0..n {
            for b in 0..n {
                let w = bilinear(n, element_centre(n, a, b));
                let (idx, wt) = w.iter().copied().fold((0, 0.0), |m, x| if x.1 > m.1 { x } else { m });
                assert_eq!(idx, (a * n + b) as usize);
                assert!((wt - 1.0).abs() < 1e-5);
            }
        }
        let total: f32 = bilinear(n, Vec2::new(0.13, -0.71)).iter().map(|x| x.1).sum();
        assert!((total - 1.0).abs() < 1e-6);
    }
}
