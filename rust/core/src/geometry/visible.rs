//! Which layer-0 cells a camera can see, so a frame refills only their tiles (DESIGN.md §5,
//! "Refilling what the frame shows"). The test is on the quads the renderer draws (each cell's
//! four corners, two triangles), so it is exact where it says "hidden", never a guess:
//! * a quad whose corners all lie outside one plane of the camera's frustum (the image edges,
//!   widened by a pixel, or behind the camera) covers no pixel;
//! * on a closed, consistently oriented surface seen from outside, a quad whose two triangles
//!   both face away is behind the front of the surface: a ray from outside a closed surface
//!   enters it first through a face turned towards the ray's origin.
//!
//! Anything else counts as seen: a camera inside the surface (it sees the inside, which faces
//! away), an open or inconsistently oriented mesh (its back faces show), a quad on the frustum's
//! edge.

use crate::geometry::camera::Camera;
use crate::geometry::surface::Surface;
use glam::{DVec3, Vec3};
use rayon::prelude::*;
use rustc_hash::FxHashMap as HashMap;

/// Pixels the frustum is widened by: a quad just outside the image still covers no pixel centre,
/// but the test stays clear of rounding in the projection.
const MARGIN_PIXELS: f64 = 1.0;

/// What the visibility test knows of a surface independently of any camera.
#[derive(Clone, Debug)]
pub struct Visibility {
    /// Every quad edge shared by exactly two quads that run it in opposite directions.
    closed: bool,
    /// On the rest surface: ±1 by its volume's sign (normals outward or inward).
    orientation: f64,
}

impl Visibility {
    pub fn new(surface: &Surface) -> Visibility {
        let closed = closed_and_oriented(surface.cells());
        let orientation = if closed { orientation(surface.positions(), surface.cells()) } else { 0.0 };
        Visibility { closed, orientation }
    }

    /// Whether back-facing quads may be skipped on this topology.
    pub fn closed(&self) -> bool {
        self.closed
    }

    /// Per layer-0 cell of `surface` (the rest surface, or a deformation of it when `deformed`,
    /// as drawn): `false` where `camera` cannot see any of its quad.
    pub fn cells(&self, surface: &Surface, deformed: bool, camera: &Camera) -> Vec<bool> {
        let (pos, cells) = (surface.positions(), surface.cells());
        let eye = camera.position();
        // Facing away is "hidden" only from outside a closed surface.
        let facing = match self.closed && !inside(pos, cells, eye) {
            false => 0.0,
            true if deformed => orientation(pos, cells),
            true => self.orientation,
        };
        // Per vertex, the frustum planes it lies outside of (a bit each); a quad whose four
        // corners share a bit is outside. u·z and v·z against 0 and the image size times z hold
        // for corners behind the camera too.
        let (w, h) = camera.size();
        let k = camera.k();
        let m = MARGIN_PIXELS;
        let (w, h) = (w as f64 + m, h as f64 + m);
        let outcodes: Vec<u8> = pos
            .par_iter()
            .map(|p| {
                let q = camera.to_camera(p.as_dvec3());
                let (uz, vz) = (k[0][0] * q.x + k[0][1] * q.y + k[0][2] * q.z, k[1][1] * q.y + k[1][2] * q.z);
                u8::from(q.z <= 0.0)
                    | u8::from(uz < -m * q.z) << 1
                    | u8::from(uz > w * q.z) << 2
                    | u8::from(vz < -m * q.z) << 3
                    | u8::from(vz > h * q.z) << 4
            })
            .collect();
        cells
            .par_iter()
            .map(|quad| {
                if quad.iter().fold(u8::MAX, |all, &v| all & outcodes[v as usize]) != 0 {
                    return false;
                }
                let c = quad.map(|v| pos[v as usize].as_dvec3());
                facing == 0.0 || [[0, 1, 2], [0, 2, 3]].iter().any(|t| faces(c[t[0]], c[t[1]], c[t[2]], eye, facing))
            })
            .collect()
    }
}

/// Whether triangle (a, b, c) turns its front (by the surface's `orientation`, ±1) towards `eye`.
/// Degenerate and edge-on triangles count as facing: they cover no pixel either way.
#[inline]
fn faces(a: DVec3, b: DVec3, c: DVec3, eye: DVec3, orientation: f64) -> bool {
    let n = (b - a).cross(c - a);
    orientation * n.dot(eye - a) >= -1e-9 * n.length() * (eye - a).length()
}

/// +1 if the quads' triangles enclose a positive volume (normals outward), −1 if negative.
fn orientation(pos: &[Vec3], cells: &[[u32; 4]]) -> f64 {
    let centre = pos.iter().fold(DVec3::ZERO, |s, p| s + p.as_dvec3()) / pos.len().max(1) as f64;
    let volume: f64 = cells
        .par_iter()
        .map(|quad| {
            let c = quad.map(|v| pos[v as usize].as_dvec3() - centre);
            c[0].dot(c[1].cross(c[2])) + c[0].dot(c[2].cross(c[3]))
        })
        .sum();
    if volume >= 0.0 { 1.0 } else { -1.0 }
}

/// Whether `eye` is inside the closed surface: outside its bounding box it is not; within, by the
/// generalised winding number (the triangles' solid angles, 4π inside and 0 outside).
fn inside(pos: &[Vec3], cells: &[[u32; 4]], eye: DVec3) -> bool {
    let (lo, hi) = pos.iter().fold((DVec3::splat(f64::MAX), DVec3::splat(f64::MIN)), |(lo, hi), p| {
        (lo.min(p.as_dvec3()), hi.max(p.as_dvec3()))
    });
    if eye.cmplt(lo).any() || eye.cmpgt(hi).any() {
        return false;
    }
    let solid = |a: DVec3, b: DVec3, c: DVec3| {
        let (a, b, c) = (a - eye, b - eye, c - eye);
        let (la, lb, lc) = (a.length(), b.length(), c.length());
        let num = a.dot(b.cross(c));
        let den = la * lb * lc + a.dot(b) * lc + b.dot(c) * la + c.dot(a) * lb;
        2.0 * num.atan2(den)
    };
    let total: f64 = cells
        .par_iter()
        .map(|quad| {
            let c = quad.map(|v| pos[v as usize].as_dvec3());
            solid(c[0], c[1], c[2]) + solid(c[0], c[2], c[3])
        })
        .sum();
    (total / (4.0 * std::f64::consts::PI)).abs() > 0.5
}

/// Whether every directed quad edge (a → b) has exactly one twin (b → a) and no repeat: a closed
/// surface whose quads all wind the same way.
fn closed_and_oriented(cells: &[[u32; 4]]) -> bool {
    let mut edges: HashMap<(u32, u32), u32> = HashMap::default();
    for quad in cells {
        for i in 0..4 {
            *edges.entry((quad[i], quad[(i + 1) % 4])).or_default() += 1;
        }
    }
    !edges.is_empty() && edges.iter().all(|(&(a, b), &count)| count == 1 && edges.get(&(b, a)) == Some(&1))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::surface::tests::cube;
    use glam::DMat3;

    fn look_at(eye: DVec3, target: DVec3, size: (u32, u32)) -> Camera {
        let z = (target - eye).normalize();
        let up = if z.y.abs() > 0.99 { DVec3::X } else { DVec3::Y };
        let x = z.cross(up).normalize();
        let y = z.cross(x);
        let r = DMat3::from_cols(x, y, z).transpose();
        let f = size.0 as f64;
        let k = [[f, 0.0, size.0 as f64 / 2.0], [0.0, f, size.1 as f64 / 2.0], [0.0, 0.0, 1.0]];
        Camera::new(k, [x.to_array(), y.to_array(), z.to_array()], (-(r * eye)).to_array(), size).unwrap()
    }

    /// Whether any sample point of cell `c`'s quad projects into the image in front of the camera.
    fn in_image(surface: &Surface, c: usize, cam: &Camera) -> bool {
        let q = surface.cells()[c].map(|v| surface.positions()[v as usize].as_dvec3());
        let (w, h) = cam.size();
        (0..=8).any(|i| {
            (0..=8).any(|j| {
                let (s, t) = (i as f64 / 8.0, j as f64 / 8.0);
                let p = q[0].lerp(q[1], s).lerp(q[3].lerp(q[2], s), t);
                let (uv, z) = cam.project(p);
                z > 0.0 && uv.x >= 0.0 && uv.y >= 0.0 && uv.x <= w as f64 && uv.y <= h as f64
            })
        })
    }

    #[test]
    fn a_closed_cube_hides_its_back_and_what_is_outside_the_frame() {
        let cube = cube();
        let vis = Visibility::new(&cube);
        assert!(vis.closed());
        let facing_eye = |c: usize, cam: &Camera| {
            let q = cube.cells()[c].map(|v| cube.positions()[v as usize].as_dvec3());
            let n = (q[1] - q[0]).cross(q[2] - q[0]);
            n.dot(cam.position() - q[0]) > 0.0
        };
        let centre = DVec3::splat(0.5);
        // From a corner direction three faces face the camera, from along an axis one; the test
        // never hides a cell in the image that faces the camera.
        for (eye, want) in [(DVec3::new(4.0, 4.5, 5.0), 3), (DVec3::new(0.6, 0.55, 6.0), 1)] {
            let cam = look_at(eye, centre, (64, 48));
            let seen = vis.cells(&cube, false, &cam);
            for c in 0..cube.num_base_cells() {
                if facing_eye(c, &cam) && in_image(&cube, c, &cam) {
                    assert!(seen[c], "cell {c}");
                }
            }
            assert_eq!(seen.iter().filter(|&&s| s).count(), want, "{eye} {seen:?}");
        }
        // Looking away: nothing is in the frame.
        let away = look_at(DVec3::new(0.5, 0.5, 3.0), DVec3::new(0.5, 0.6, 6.0), (64, 48));
        assert!(vis.cells(&cube, false, &away).iter().all(|&s| !s));
        // Inside the cube every face in the frame may be seen (its inside faces away).
        let inner = look_at(centre, DVec3::new(0.5, 0.5, 1.0), (64, 48));
        let seen = vis.cells(&cube, false, &inner);
        for c in 0..cube.num_base_cells() {
            if in_image(&cube, c, &inner) {
                assert!(seen[c], "cell {c}");
            }
        }
        assert!(seen.iter().any(|&s| s));
    }

    #[test]
    fn an_open_or_flipped_surface_shows_its_back_faces() {
        let cube = cube();
        let mut cells = cube.cells().to_vec();
        assert!(closed_and_oriented(&cells));
        let last = cells.len() - 1;
        cells[last].reverse();
        assert!(!closed_and_oriented(&cells));
        cells.pop();
        assert!(!closed_and_oriented(&cells));
        // An inward-wound closed surface is still closed; its orientation is negative.
        let flipped: Vec<[u32; 4]> = cube.cells().iter().map(|q| [q[0], q[3], q[2], q[1]]).collect();
        assert!(closed_and_oriented(&flipped));
        assert_eq!(orientation(cube.positions(), &flipped), -orientation(cube.positions(), cube.cells()));
        assert!(inside(cube.positions(), cube.cells(), DVec3::splat(0.5)));
        assert!(!inside(cube.positions(), cube.cells(), DVec3::new(0.5, 0.5, 1.5)));
    }
}
