//! Conservative culling of hemisphere-array lookups (DESIGN.md §5). A cell's array matters to a
//! camera only when the direction to the camera lands where the array holds weight; most of a
//! dependent view's array is empty (its extreme points limit it), so for most cameras most cells
//! show their independent colour. Bounding a group of cells (those of one layer-0 cell) by a
//! sphere around their centres, their frames' largest rotation from a reference frame, and the
//! union of their weighted elements lets a frame rule the whole group out with one test, and the
//! texel pass use its camera-independent colours there.
//!
//! The bound is exact maths, not a heuristic: a group is ruled out only when no cell in it could
//! have its bilinear lookup touch a weighted element (see [`Bound::reachable_from`]).

use crate::directions::hemisphere::Frame;
use glam::{Vec2, Vec3};

/// Margin on angles (radians) and on element positions (elements), so that float rounding in
/// the per-cell lookup never escapes a bound.
const SLACK: f32 = 1e-3;
const ELEMENT_SLACK: f32 = 0.02;

/// Cells are looked up from directions down to asin(this) below their horizon (there at the rim
/// of the disk, at the direction's azimuth): at a silhouette the hat functions of the texels
/// just in front reach cells whose centres face slightly away, and those must show their arrays
/// too, not the independent colour.
pub const LOOKUP_BELOW: f32 = 0.25;

/// Weighted elements of an n×n array on an 8×8 grid of super-elements (element a → a·8/n), one
/// bit each at index A·8 + B: exact for n ≤ 8, conservative above.
pub fn mask_of(arr: &[[f32; 4]], n: u32) -> u64 {
    arr.iter().enumerate().filter(|(_, e)| e[3] != 0.0).fold(0, |m, (i, _)| m | mask_bit(i as u32 / n, i as u32 % n, n))
}

/// The bit of element (a, b) of an n×n array in a [`mask_of`].
#[inline]
pub fn mask_bit(a: u32, b: u32, n: u32) -> u64 {
    1 << (super_element(a, n) * 8 + super_element(b, n))
}

#[inline]
fn super_element(a: u32, n: u32) -> u32 {
    if n <= 8 { a } else { a * 8 / n }
}

/// The rotation angle between two frames: every direction, written in one frame and in the
/// other, differs by at most this.
fn rotation_angle(a: &Frame, b: &Frame) -> f32 {
    let trace =
        a.tangent.dot(b.tangent) + a.normal.dot(b.normal) + a.tangent.cross(a.normal).dot(b.tangent.cross(b.normal));
    ((trace - 1.0) * 0.5).clamp(-1.0, 1.0).acos()
}

/// A group of cells with hemisphere arrays.
#[derive(Clone, Copy, Debug)]
pub struct Bound {
    /// Sphere around the cells' centres.
    pub centre: Vec3,
    pub radius: f32,
    /// The reference frame and the largest rotation of a cell's frame from it.
    pub frame: Frame,
    pub spread: f32,
    /// Union of the cells' [`mask_of`].
    pub mask: u64,
    /// The arrays' size n.
    pub n: u32,
}

impl Bound {
    /// The bound of cells given as (centre, frame, mask) around the reference `frame`; `None`
    /// for no cells.
    pub fn of(n: u32, frame: Frame, cells: impl Iterator<Item = (Vec3, Frame, u64)> + Clone) -> Option<Bound> {
        let (sum, count) = cells.clone().fold((Vec3::ZERO, 0usize), |(s, c), (p, ..)| (s + p, c + 1));
        if count == 0 {
            return None;
        }
        let centre = sum / count as f32;
        let (mut radius, mut spread, mut mask) = (0.0f32, 0.0f32, 0u64);
        for (p, f, m) in cells {
            radius = radius.max(p.distance(centre));
            spread = spread.max(rotation_angle(&f, &frame));
            mask |= m;
        }
        Some(Bound { centre, radius: radius * (1.0 + 1e-5) + 1e-6, frame, spread, mask, n })
    }

    /// Could a camera at `cam` see weight in any of the cells?
    ///
    /// The direction from a cell centre to `cam` is within asin(radius / distance) of the one
    /// from the sphere's centre, and a cell's frame within `spread` of the reference frame, so in
    /// its own frame it lies in a cap of half-angle δ (their sum) around the reference direction
    /// l. The hemisphere map (an inverse stereographic projection) sends the cap's boundary to a
    /// circle in the disk, through the points of polar angle φ ± δ on the radial line towards l
    /// (polar angle φ is disk radius tan φ/2): the group is reachable only if a lookup inside the
    /// circle's bounding box reads a weighted element. Directions below the horizon are looked up
    /// at the rim ([`LOOKUP_BELOW`]): the rim points at the azimuths of the cap, within
    /// asin(sin δ / sin φ) of l's, join the box; a cap entirely further below is unreachable.
    pub fn reachable_from(&self, cam: Vec3) -> bool {
        if self.mask == 0 {
            return false;
        }
        let to = cam - self.centre;
        let d = to.length();
        if d <= self.radius {
            return true;
        }
        let delta = (self.radius / d).asin() + self.spread + SLACK;
        let l = self.frame.to_local(to / d);
        let phi = l.y.clamp(-1.0, 1.0).acos();
        let half = std::f32::consts::FRAC_PI_2;
        if phi - delta >= half + LOOKUP_BELOW.asin() + SLACK {
            return false;
        }
        let whole = (Vec2::splat(-1.0), Vec2::splat(1.0));
        let (lo, hi) = if phi + delta >= std::f32::consts::PI - 1e-3 {
            whole
        } else {
            // The radial line towards l: disk points are −(x, z)/(1 + y), so along −(x, z).
            let u = Vec2::new(l.x, l.z);
            let u = if u.length_squared() > 1e-12 { -u.normalize() } else { Vec2::X };
            let (r0, r1) = (((phi - delta).min(half) * 0.5).tan(), ((phi + delta).min(half) * 0.5).tan());
            let (m, h) = (u * 0.5 * (r0 + r1), 0.5 * (r1 - r0));
            let (mut lo, mut hi) = (m - Vec2::splat(h), m + Vec2::splat(h));
            if phi + delta > half - SLACK {
                // Rim points u rotated by at most α lie within 2 sin(α/2) of u.
                let (sd, sp) = (delta.sin(), phi.sin());
                let (rlo, rhi) = if phi <= delta || sd >= sp {
                    whole
                } else {
                    let e = 2.0 * ((sd / sp).asin() * 0.5).sin() + SLACK;
                    (u - Vec2::splat(e), u + Vec2::splat(e))
                };
                (lo, hi) = (lo.min(rlo), hi.max(rhi));
            }
            (lo.max(Vec2::splat(-1.0)), hi.min(Vec2::splat(1.0)))
        };
        // The lookup at s reads elements ⌊f⌋ and ⌊f⌋ + 1 (within the array), f = (s + 1)·n/2 − 0.5
        // clamped to [0, n − 1]: over [lo, hi] that is ⌊f(lo)⌋ ..= ⌊f(hi)⌋ + 1.
        let n = self.n as f32;
        let f = |s: f32| ((s + 1.0) * 0.5 * n - 0.5).clamp(0.0, n - 1.0);
        let range = |lo: f32, hi: f32| {
            let a0 = f(lo - 2.0 * ELEMENT_SLACK / n).floor() as u32;
            let a1 = (f(hi + 2.0 * ELEMENT_SLACK / n).floor() as u32 + 1).min(self.n - 1);
            (super_element(a0, self.n), super_element(a1, self.n))
        };
        let ((a0, a1), (b0, b1)) = (range(lo.x, hi.x), range(lo.y, hi.y));
        if a0 > a1 || b0 > b1 {
            return false;
        }
        let row = (((1u32 << (b1 - b0 + 1)) - 1) << b0) as u64;
        (a0..=a1).any(|a| self.mask & (row << (8 * a)) != 0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::directions::hemisphere::{bilinear, to_disk};

    /// Do the four taps of the per-cell lookup in `recon` read an element of `mask` (n ≤ 8)?
    /// (Only then can its colour differ from the independent one.)
    fn touches(n: u32, mask: u64, local: Vec3) -> bool {
        bilinear(n, to_disk(local)).iter().any(|&(i, _)| mask & (1 << (i as u32 / n * 8 + i as u32 % n)) != 0)
    }

    /// A small deterministic generator (no dependency for tests).
    struct Lcg(u64);
    impl Lcg {
        fn next(&mut self) -> f32 {
            self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (self.0 >> 40) as f32 / (1u64 << 24) as f32
        }
        fn dir(&mut self) -> Vec3 {
            loop {
                let v = Vec3::new(2.0 * self.next() - 1.0, 2.0 * self.next() - 1.0, 2.0 * self.next() - 1.0);
                if v.length_squared() > 1e-4 && v.length_squared() <= 1.0 {
                    return v.normalize();
                }
            }
        }
    }

    fn frame_near(rng: &mut Lcg, f: &Frame, jitter: f32) -> Frame {
        let normal = (f.normal + jitter * rng.dir()).normalize();
        let tangent = (f.tangent + jitter * rng.dir()).cross(normal).cross(-normal).normalize();
        Frame { normal, tangent }
    }

    #[test]
    fn a_group_is_reachable_whenever_one_of_its_cells_is() {
        let mut rng = Lcg(11);
        let (mut culled, mut tried) = (0, 0);
        for round in 0..400 {
            let n = [2u32, 3, 8, 8][round % 4];
            let base = rng.dir() * 2.0;
            let seed = Frame { normal: rng.dir(), tangent: rng.dir() };
            let reference = frame_near(&mut rng, &seed, 0.0);
            let cells: Vec<(Vec3, Frame, u64)> = (0..6)
                .map(|_| {
                    let (a, b) = ((rng.next() * n as f32) as u32, (rng.next() * n as f32) as u32);
                    let mask = 1u64 << (a * 8 + b);
                    (base + 0.1 * rng.dir(), frame_near(&mut rng, &reference, 0.15), mask)
                })
                .collect();
            let bound = Bound::of(n, reference, cells.iter().copied()).expect("cells");
            for _ in 0..100 {
                let cam = base + rng.dir() * (0.15 + 3.0 * rng.next());
                let any = cells.iter().any(|(p, f, m)| {
                    let local = f.to_local((cam - *p).normalize());
                    local.y > -LOOKUP_BELOW && touches(n, *m, local)
                });
                tried += 1;
                if !bound.reachable_from(cam) {
                    culled += 1;
                    assert!(!any, "n={n}: a group with a reachable cell was culled");
                }
            }
        }
        // The test must exercise both outcomes, and the bound must rule out most far cameras.
        assert!(culled > tried / 4 && culled < tried, "{culled} of {tried} culled");
    }

    #[test]
    fn masks_of_large_arrays_are_conservative() {
        let n = 16;
        let mut arr = vec![[0.0f32; 4]; 256];
        arr[5 * 16 + 15] = [0.1, 0.1, 0.1, 0.5];
        assert_eq!(mask_of(&arr, n), 1 << (2 * 8 + 7));
        assert_eq!(mask_of(&vec![[0.0f32; 4]; 64], 8), 0);
    }

    #[test]
    fn an_empty_or_back_facing_group_is_unreachable() {
        let f = Frame { normal: Vec3::Y, tangent: Vec3::X };
        let b = Bound::of(8, f, [(Vec3::ZERO, f, u64::MAX)].into_iter()).expect("one cell");
        assert!(b.reachable_from(Vec3::new(0.0, 5.0, 0.0)));
        assert!(!b.reachable_from(Vec3::new(0.3, -5.0, 0.0)));
        // Slightly below the horizon the rim is looked up.
        assert!(b.reachable_from(Vec3::new(5.0, -0.5, 0.0)));
        assert!(!b.reachable_from(Vec3::new(5.0, -3.0, 0.0)));
        let empty = Bound { mask: 0, ..b };
        assert!(!empty.reachable_from(Vec3::new(0.0, 5.0, 0.0)));
    }
}
