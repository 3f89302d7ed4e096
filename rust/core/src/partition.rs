//! Fades that are a partition of unity over the directions a cell was captured from (DESIGN.md
//! §4, "Captures"; `extreme_points="auto"`).
//!
//! Per cell, the directions to the cameras of the dependent views that see it map to points on
//! the hemisphere disk. Their Delaunay triangulation (the stereographic map keeps circles, so it
//! is the triangulation on the sphere of directions) gives each view the hat function of its
//! star: 1 at its own direction, falling linearly to 0 at its neighbours' — in the report's terms,
//! extreme points at the neighbouring views' directions with a linear fade. Within the views'
//! convex hull the fades sum to exactly 1, so every view wins its own direction and a held-out
//! direction blends the three views around it. Outside the hull the weights of the nearest hull
//! point run out linearly over `reach` (about one view spacing), so the data fades into the
//! independent colour instead of stopping at the hull or stretching to the horizon. One view
//! alone covers the whole hemisphere with weight 1.

use delaunator::{EMPTY, Point, Triangulation, triangulate};
use glam::Vec2;

/// A weight slot that holds no view.
pub const GHOST: u32 = u32::MAX;

/// The partition of unity of one cell.
pub struct Partition {
    points: Vec<Vec2>,
    tri: Triangulation,
    /// The views' convex hull, counter-clockwise (indices into `points`).
    hull: Vec<usize>,
    reach: f32,
    /// Triangle where the last lookup ended (lookups of neighbouring points walk from it).
    last: usize,
}

/// Signed double area of (a, b, c): positive when counter-clockwise.
#[inline]
fn orient(a: Vec2, b: Vec2, c: Vec2) -> f32 {
    (b - a).perp_dot(c - a)
}

/// Convex hull, counter-clockwise, without collinear points (Andrew's monotone chain). Indices
/// into `p`; one index for coincident points, two for collinear ones.
fn hull(p: &[Vec2]) -> Vec<usize> {
    let mut idx: Vec<usize> = (0..p.len()).collect();
    idx.sort_by(|&a, &b| p[a].x.total_cmp(&p[b].x).then(p[a].y.total_cmp(&p[b].y)));
    idx.dedup_by(|a, b| p[*a] == p[*b]);
    if idx.len() <= 2 {
        return idx;
    }
    let chain = |order: &mut dyn Iterator<Item = usize>| {
        let mut c: Vec<usize> = Vec::new();
        for i in order {
            while c.len() >= 2 && orient(p[c[c.len() - 2]], p[c[c.len() - 1]], p[i]) <= 0.0 {
                c.pop();
            }
            c.push(i);
        }
        c.pop(); // the last point starts the other chain
        c
    };
    let mut h = chain(&mut idx.iter().copied());
    h.extend(chain(&mut idx.iter().rev().copied()));
    h
}

impl Partition {
    /// The partition for views at disk points `views`, fading out `reach` beyond their hull.
    pub fn new(views: &[Vec2], reach: f32) -> Partition {
        let hull = hull(views);
        let tri = if hull.len() >= 3 {
            let pts: Vec<Point> = views.iter().map(|p| Point { x: p.x as f64, y: p.y as f64 }).collect();
            triangulate(&pts)
        } else {
            Triangulation { triangles: Vec::new(), halfedges: Vec::new(), hull: Vec::new() }
        };
        Partition { points: views.to_vec(), tri, hull, reach: reach.max(1e-6), last: 0 }
    }

    /// Whether one view covers the whole hemisphere (there are not two distinct directions).
    pub fn is_single(&self) -> bool {
        self.hull.len() <= 1
    }

    /// The views' weights at disk point `q`: up to three (view, weight), weights ≥ 0 summing to 1
    /// inside the views' hull, less within `reach` of it, nothing beyond.
    pub fn weights(&mut self, q: Vec2) -> [(u32, f32); 3] {
        let none = [(GHOST, 0.0); 3];
        match self.hull.len() {
            0 => return none,
            1 => return [(self.hull[0] as u32, 1.0), (GHOST, 0.0), (GHOST, 0.0)],
            _ => {}
        }
        if let Some(t) = self.locate(q) {
            let v = [0, 1, 2].map(|j| self.tri.triangles[3 * t + j]);
            let (a, b, c) = (self.points[v[0]], self.points[v[1]], self.points[v[2]]);
            let area = orient(a, b, c);
            if area.abs() > 1e-12 {
                let l =
                    [orient(q, b, c) / area, orient(a, q, c) / area, orient(a, b, q) / area].map(|x| x.clamp(0.0, 1.0));
                let s = (l[0] + l[1] + l[2]).max(1e-12);
                return [0, 1, 2].map(|j| (v[j] as u32, l[j] / s));
            }
        }
        // Outside the hull (or on a degenerate one): the nearest point of the hull's boundary,
        // its weights shared along its edge, faded by the distance.
        let m = self.hull.len();
        let edges = if m == 2 { 1 } else { m };
        let (mut best, mut at) = (f32::INFINITY, (0usize, 0usize, 0.0f32));
        for e in 0..edges {
            let (i, j) = (self.hull[e], self.hull[(e + 1) % m]);
            let (a, b) = (self.points[i], self.points[j]);
            let ab = b - a;
            let t = ((q - a).dot(ab) / ab.length_squared().max(1e-20)).clamp(0.0, 1.0);
            let d = q.distance_squared(a + t * ab);
            if d < best {
                (best, at) = (d, (i, j, t));
            }
        }
        let fade = (1.0 - best.sqrt() / self.reach).max(0.0);
        if fade <= 0.0 {
            return none;
        }
        let (i, j, t) = at;
        [(i as u32, fade * (1.0 - t)), (j as u32, fade * t), (GHOST, 0.0)]
    }

    /// The triangle holding `q`, walking from the last one found; `None` outside the hull.
    fn locate(&mut self, q: Vec2) -> Option<usize> {
        let n = self.tri.len();
        if n == 0 {
            return None;
        }
        let mut t = self.last.min(n - 1);
        // A walk in a Delaunay triangulation reaches its target; the cap guards against
        // rounding at near-degenerate triangles, after which every triangle is tried.
        // delaunator's triangles turn clockwise with y up: q is beyond edge (a, b) when
        // (a, b, q) turns counter-clockwise.
        'walk: for _ in 0..4 * n + 8 {
            for j in 0..3 {
                let (e0, e1) = (3 * t + j, 3 * t + (j + 1) % 3);
                let (a, b) = (self.points[self.tri.triangles[e0]], self.points[self.tri.triangles[e1]]);
                if orient(a, b, q) > 1e-7 {
                    let twin = self.tri.halfedges[e0];
                    if twin == EMPTY {
                        return None;
                    }
                    t = twin / 3;
                    continue 'walk;
                }
            }
            self.last = t;
            return Some(t);
        }
        (0..n).find(|&t| {
            (0..3).all(|j| {
                let a = self.points[self.tri.triangles[3 * t + j]];
                let b = self.points[self.tri.triangles[3 * t + (j + 1) % 3]];
                orient(a, b, q) <= 1e-6
            })
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn total(w: &[(u32, f32); 3]) -> f32 {
        w.iter().filter(|x| x.0 != GHOST).map(|x| x.1).sum()
    }

    #[test]
    fn weights_are_a_partition_of_unity_inside_the_views_hull() {
        let views = [Vec2::new(-0.4, -0.3), Vec2::new(0.5, -0.2), Vec2::new(0.1, 0.6), Vec2::new(0.0, 0.0)];
        let mut p = Partition::new(&views, 0.2);
        // Each view wins its own direction outright.
        for (i, &v) in views.iter().enumerate() {
            let w = p.weights(v);
            let own: f32 = w.iter().filter(|x| x.0 == i as u32).map(|x| x.1).sum();
            assert!((own - 1.0).abs() < 1e-5, "view {i}: {w:?}");
        }
        // Inside the hull: sum 1, and the weights interpolate the position (linear precision).
        for q in [Vec2::new(0.05, 0.1), Vec2::new(-0.2, -0.1), Vec2::new(0.3, 0.0)] {
            let w = p.weights(q);
            assert!((total(&w) - 1.0).abs() < 1e-5, "{q}: {w:?}");
            let at: Vec2 = w.iter().filter(|x| x.0 != GHOST).map(|x| x.1 * views[x.0 as usize]).sum();
            assert!((at - q).length() < 1e-5);
        }
        // Beyond the hull the weight runs out over `reach`; further out there is none.
        let w = p.weights(Vec2::new(0.6, -0.2));
        assert!((total(&w) - 0.5).abs() < 1e-4, "{w:?}");
        assert_eq!(total(&p.weights(Vec2::new(0.95, -0.2))), 0.0);
    }

    #[test]
    fn one_view_covers_everything_and_two_views_share_the_segment() {
        let mut one = Partition::new(&[Vec2::new(0.3, 0.1)], 0.2);
        assert_eq!(one.weights(Vec2::new(-0.9, 0.0))[0], (0, 1.0));
        let two = [Vec2::new(-0.3, 0.0), Vec2::new(0.3, 0.0)];
        let mut p = Partition::new(&two, 0.2);
        let w = p.weights(Vec2::new(0.0, 0.0));
        assert!((total(&w) - 1.0).abs() < 1e-5);
        for i in 0..2u32 {
            let own: f32 = w.iter().filter(|x| x.0 == i).map(|x| x.1).sum();
            assert!((own - 0.5).abs() < 1e-5, "{w:?}");
        }
        let w = p.weights(two[1]);
        assert!(w.iter().any(|x| x.0 == 1 && (x.1 - 1.0).abs() < 1e-5), "{w:?}");
        // Off the segment, within `reach`: partial; beyond: nothing.
        let side = total(&p.weights(Vec2::new(0.0, 0.1)));
        assert!((side - 0.5).abs() < 1e-4, "{side}");
        assert_eq!(total(&p.weights(Vec2::new(0.8, 0.0))), 0.0);
    }

    #[test]
    fn collinear_and_repeated_directions_do_not_break_it() {
        let line = [Vec2::new(-0.5, 0.0), Vec2::new(0.0, 0.0), Vec2::new(0.5, 0.0), Vec2::new(0.5, 0.0)];
        let mut p = Partition::new(&line, 0.1);
        let w = p.weights(Vec2::new(0.25, 0.0));
        assert!((total(&w) - 1.0).abs() < 1e-5, "{w:?}");
        let mut q = Partition::new(&[Vec2::ZERO, Vec2::ZERO], 0.1);
        assert!((total(&q.weights(Vec2::new(0.5, 0.5))) - 1.0).abs() < 1e-6);
    }
}
