//! Fades that are a partition of unity over the directions a cell was captured from (DESIGN.md
//! §4, "Captures"; `extreme_points="auto"`).
//!
//! Per cell, the directions to the cameras of the dependent views that see it map to points on
//! the hemisphere disk. Within the views' convex hull, every direction's weights sum to exactly 1,
//! shared by the views around it ([`Rule`]):
//!
//! * [`Rule::Nearest`] (the default): the three nearest views with Unstructured Lumigraph
//!   Rendering's weights (Buehler et al. 2001), 1 − d/d₄ with d₄ the distance to the fourth
//!   nearest, divided by d + ε·d₄ ([`EPIPOLE`]) and normalised. The division makes the weights
//!   epipole consistent, one of Buehler's goals that their formula only approaches: at its own
//!   direction a view has all but ≈ 1 % of the weight, where the plain formula leaves its
//!   neighbours 1 − d/d₄ each (a photo at 40–50 % strength from its own camera between two
//!   others). Smooth elsewhere, and the best held-out scores of the rules (benches/README.md).
//! * [`Rule::Ulr`]: Buehler's weights 1 − d/d₄ as they are (the default before epipole
//!   consistency; the weights of `benches/ulr.py`).
//! * [`Rule::Fit`]: a local least-squares fit of the views' colours in degree-2 spherical
//!   harmonics ([`super::fit`]): not interpolation but a fit, which averages the photos' noise
//!   that the three nearest pass on (the best held-out score on `spot_glossy`).
//! * [`Rule::Delaunay`]: the hat function of each view's star in the views' Delaunay
//!   triangulation (the stereographic map keeps circles, so it is the triangulation on the sphere
//!   of directions): 1 at its own direction, 0 at its neighbours' — in the report's terms, extreme
//!   points at the neighbouring views' directions with a linear fade. Exact at every view.
//!
//! Outside the hull the weights (of the nearest hull point, for Delaunay) hold for `reach` (about
//! one view spacing) and then run out linearly over another, so the data fades into the
//! independent colour instead of stopping at the hull or stretching to the horizon. A cell that
//! one view alone sees holds it for half of `reach` and runs out by `reach`: the other views'
//! directions there are ones from which the cell was not seen (it lies past their silhouette),
//! and a lone view's colour stretched over them bleeds into their renders at silhouettes. With
//! an infinite `reach` (a model of one view) the lone view covers the whole hemisphere.

use super::fit::{Fit, Terms};
use delaunator::{EMPTY, Point, Triangulation, triangulate};
use glam::Vec2;

/// A weight slot that holds no view.
pub const GHOST: u32 = u32::MAX;

/// How far from the nearest views ε·d₄ of [`Rule::Nearest`] keeps the weights finite: small,
/// so a view nearly owns its direction (held-out scores rose as ε fell from 0.2 to 0.01, the
/// smallest tried; benches/README.md).
pub const EPIPOLE: f32 = 0.01;

/// The share of `reach` a lone view holds in full (it runs out by `reach`).
const LONE: f32 = 0.5;

/// How the views around a direction share it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Rule {
    /// The three nearest views with ULR's weights, made epipole consistent.
    Nearest,
    /// The three nearest views with ULR's weights as Buehler et al. give them.
    Ulr,
    /// The hat functions of the Delaunay triangulation.
    Delaunay,
    /// A local least-squares fit of the views' colours in degree-2 spherical harmonics of the
    /// direction, Gaussian-weighted by angle ([`super::fit`]).
    Fit,
}

impl crate::names::Named for Rule {
    const PARAMETER: &'static str = "partition";
    const NAMES: &'static [(&'static str, Rule)] =
        &[("nearest", Rule::Nearest), ("ulr", Rule::Ulr), ("delaunay", Rule::Delaunay), ("fit", Rule::Fit)];
}

/// The partition of unity of one cell.
pub struct Partition {
    rule: Rule,
    points: Vec<Vec2>,
    tri: Triangulation,
    /// The views' convex hull, counter-clockwise (indices into `points`).
    hull: Vec<usize>,
    /// Its edges as inward normals and offsets: q is inside where normal · q ≥ offset for all.
    edges: Vec<(Vec2, f32)>,
    reach: f32,
    /// Triangle where the last lookup ended (lookups of neighbouring points walk from it).
    last: usize,
    /// [`Rule::Fit`]'s views: unit directions and masks.
    fit: Option<Fit>,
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
    pub fn new(views: &[Vec2], reach: f32, rule: Rule) -> Partition {
        let hull = hull(views);
        let tri = if hull.len() >= 3 && rule == Rule::Delaunay {
            let pts: Vec<Point> = views.iter().map(|p| Point { x: p.x as f64, y: p.y as f64 }).collect();
            triangulate(&pts)
        } else {
            Triangulation { triangles: Vec::new(), halfedges: Vec::new(), hull: Vec::new() }
        };
        let m = hull.len();
        let edges = if m >= 3 {
            (0..m)
                .map(|e| {
                    let (a, b) = (views[hull[e]], views[hull[(e + 1) % m]]);
                    let normal = (b - a).perp(); // orient(a, b, q) = normal · (q − a)
                    (normal, normal.dot(a))
                })
                .collect()
        } else {
            Vec::new()
        };
        let fit = (rule == Rule::Fit).then(|| Fit::new(views));
        Partition { rule, points: views.to_vec(), tri, hull, edges, reach: reach.max(1e-6), last: 0, fit }
    }

    /// The views' masks, for [`Rule::Fit`] (a view's weight in the fit; 1 each by default).
    pub fn set_masks(&mut self, masks: &[f32]) {
        if let Some(f) = &mut self.fit {
            f.set_masks(masks);
        }
    }

    /// The views' weights at disk point `q` into `out` (cleared): those of [`Partition::weights`],
    /// or for [`Rule::Fit`] the fit's, up to one per view, some negative, summing to the fade
    /// (1 inside the views' hull).
    pub fn weights_into(&mut self, q: Vec2, out: &mut Vec<(u32, f32)>) {
        out.clear();
        if self.rule == Rule::Fit && self.hull.len() >= 3 {
            // Beyond the hull the fit is linear: a quadratic extrapolated past its data swings
            // (held-out scores: benches/README.md, "Sharper angular detail").
            let (terms, fade) = if self.inside_hull(q) {
                (Terms::Quadratic, 1.0)
            } else {
                (Terms::Linear, self.fade(self.nearest_on_hull(q).0))
            };
            if fade > 0.0 {
                let fit = self.fit.as_mut().expect("a fit partition has its views");
                fit.weights(crate::directions::hemisphere::from_disk(q), terms, fade, out);
            }
            return;
        }
        out.extend(self.weights(q).into_iter().filter(|w| w.0 != GHOST && w.1 > 0.0));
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
            1 => return [(self.hull[0] as u32, self.lone(q)), (GHOST, 0.0), (GHOST, 0.0)],
            _ => {}
        }
        if self.rule != Rule::Delaunay {
            return self.nearest(q);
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
        let (d, (i, j, t)) = self.nearest_on_hull(q);
        let fade = self.fade(d);
        if fade <= 0.0 {
            return none;
        }
        [(i as u32, fade * (1.0 - t)), (j as u32, fade * t), (GHOST, 0.0)]
    }

    /// The distance from `q` to the hull's boundary and where on it: (distance, (i, j, t)) for
    /// the point (1 − t)·points[i] + t·points[j].
    fn nearest_on_hull(&self, q: Vec2) -> (f32, (usize, usize, f32)) {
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
        (best.sqrt(), at)
    }

    /// A lone view's weight at `q`: all of it within half of `reach` of its direction, none
    /// beyond `reach` (everywhere for an infinite `reach`).
    fn lone(&self, q: Vec2) -> f32 {
        if self.reach.is_infinite() {
            return 1.0;
        }
        let d = q.distance(self.points[self.hull[0]]);
        (2.0 - d / (LONE * self.reach)).clamp(0.0, 1.0)
    }

    /// The weight left at distance `d` outside the hull: all of it within `reach` (the data
    /// holds about a view spacing beyond the views), then running out over the next `reach`.
    fn fade(&self, d: f32) -> f32 {
        (2.0 - d / self.reach).clamp(0.0, 1.0)
    }

    /// Whether `q` is inside the (counter-clockwise) hull.
    fn inside_hull(&self, q: Vec2) -> bool {
        !self.edges.is_empty() && self.edges.iter().all(|&(normal, offset)| normal.dot(q) >= offset)
    }

    /// [`Rule::Nearest`] and [`Rule::Ulr`]: the three nearest views with weights 1 − d/d₄ (d₄:
    /// the fourth nearest, or the farthest plus `reach` when there are fewer), for `Nearest`
    /// (and `Fit` where its views are too few for a fit) divided by d + ε·d₄, normalised, faded
    /// outside the hull.
    fn nearest(&self, q: Vec2) -> [(u32, f32); 3] {
        // The four nearest, by squared distance, ascending.
        let mut best = [(f32::INFINITY, usize::MAX); 4];
        for (i, p) in self.points.iter().enumerate() {
            let d = p.distance_squared(q);
            if d < best[3].0 {
                best[3] = (d, i);
                let mut j = 3;
                while j > 0 && best[j].0 < best[j - 1].0 {
                    best.swap(j, j - 1);
                    j -= 1;
                }
            }
        }
        let found = best.iter().filter(|b| b.1 != usize::MAX).count();
        let dist = |k: usize| best[k].0.sqrt();
        let threshold = if found >= 4 { dist(3) } else { dist(found - 1) + self.reach };
        let mut w = [(GHOST, 0.0f32); 3];
        let mut total = 0.0;
        let t = threshold.max(1e-12);
        for k in 0..found.min(3) {
            let mut x = (1.0 - dist(k) / t).max(0.0);
            if self.rule != Rule::Ulr {
                x /= dist(k) + EPIPOLE * t;
            }
            w[k] = (best[k].1 as u32, x);
            total += x;
        }
        if total <= 0.0 {
            // Equidistant from the four: share alike.
            let share = 1.0 / found.min(3) as f32;
            for k in 0..found.min(3) {
                w[k] = (best[k].1 as u32, share);
            }
            total = 1.0;
        }
        let fade = if self.inside_hull(q) { 1.0 } else { self.fade(self.nearest_on_hull(q).0) };
        w.map(|(v, x)| (v, x / total * fade))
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
        let mut p = Partition::new(&views, 0.2, Rule::Delaunay);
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
        // Beyond the hull the weight holds for `reach`, runs out over the next; then none.
        assert!((total(&p.weights(Vec2::new(0.6, -0.2))) - 1.0).abs() < 1e-4);
        let w = p.weights(Vec2::new(0.8, -0.2));
        assert!((total(&w) - 0.5).abs() < 1e-4, "{w:?}");
        assert_eq!(total(&p.weights(Vec2::new(0.95, -0.2))), 0.0);
    }

    #[test]
    fn a_lone_view_holds_half_a_reach_and_two_views_share_the_segment() {
        // A model of one view: it covers everything.
        let mut one = Partition::new(&[Vec2::new(0.3, 0.1)], f32::INFINITY, Rule::Delaunay);
        assert_eq!(one.weights(Vec2::new(-0.9, 0.0))[0], (0, 1.0));
        // A cell one of several views sees: all within reach / 2, half at 3/4 reach, none beyond.
        for rule in [Rule::Nearest, Rule::Ulr, Rule::Delaunay] {
            let mut lone = Partition::new(&[Vec2::new(0.3, 0.1)], 0.2, rule);
            assert_eq!(lone.weights(Vec2::new(0.3, 0.1))[0], (0, 1.0));
            assert_eq!(lone.weights(Vec2::new(0.39, 0.1))[0], (0, 1.0));
            assert!((lone.weights(Vec2::new(0.45, 0.1))[0].1 - 0.5).abs() < 1e-4);
            assert_eq!(total(&lone.weights(Vec2::new(0.51, 0.1))), 0.0);
        }
        let two = [Vec2::new(-0.3, 0.0), Vec2::new(0.3, 0.0)];
        let mut p = Partition::new(&two, 0.2, Rule::Delaunay);
        let w = p.weights(Vec2::new(0.0, 0.0));
        assert!((total(&w) - 1.0).abs() < 1e-5);
        for i in 0..2u32 {
            let own: f32 = w.iter().filter(|x| x.0 == i).map(|x| x.1).sum();
            assert!((own - 0.5).abs() < 1e-5, "{w:?}");
        }
        let w = p.weights(two[1]);
        assert!(w.iter().any(|x| x.0 == 1 && (x.1 - 1.0).abs() < 1e-5), "{w:?}");
        // Off the segment: whole within `reach`, partial in the next; beyond: nothing.
        assert!((total(&p.weights(Vec2::new(0.0, 0.1))) - 1.0).abs() < 1e-4);
        let side = total(&p.weights(Vec2::new(0.0, 0.3)));
        assert!((side - 0.5).abs() < 1e-4, "{side}");
        assert_eq!(total(&p.weights(Vec2::new(0.8, 0.0))), 0.0);
    }

    #[test]
    fn collinear_and_repeated_directions_do_not_break_it() {
        let line = [Vec2::new(-0.5, 0.0), Vec2::new(0.0, 0.0), Vec2::new(0.5, 0.0), Vec2::new(0.5, 0.0)];
        let mut p = Partition::new(&line, 0.1, Rule::Delaunay);
        let w = p.weights(Vec2::new(0.25, 0.0));
        assert!((total(&w) - 1.0).abs() < 1e-5, "{w:?}");
        // Coincident views act as one (a lone view).
        let mut q = Partition::new(&[Vec2::ZERO, Vec2::ZERO], 0.1, Rule::Delaunay);
        assert!((total(&q.weights(Vec2::new(0.03, 0.03))) - 1.0).abs() < 1e-6);
        let mut q = Partition::new(&[Vec2::ZERO, Vec2::ZERO], f32::INFINITY, Rule::Delaunay);
        assert!((total(&q.weights(Vec2::new(0.5, 0.5))) - 1.0).abs() < 1e-6);
    }

    #[test]
    fn nearest_views_share_each_direction_as_ulr_weighs_them() {
        let views = [Vec2::new(-0.4, -0.3), Vec2::new(0.5, -0.2), Vec2::new(0.1, 0.6), Vec2::new(0.0, 0.0)];
        for rule in [Rule::Ulr, Rule::Nearest] {
            let mut p = Partition::new(&views, 0.2, rule);
            for q in [Vec2::new(0.05, 0.1), Vec2::new(-0.2, -0.1), Vec2::new(0.3, 0.0), views[1]] {
                let w = p.weights(q);
                assert!((total(&w) - 1.0).abs() < 1e-5, "{q}: {w:?}");
                // Buehler's weights: 1 − d/d₄ over the three nearest (for Nearest divided by
                // d + ε·d₄), normalised.
                let mut d: Vec<(f32, usize)> = views.iter().enumerate().map(|(i, v)| (v.distance(q), i)).collect();
                d.sort_by(|a, b| a.0.total_cmp(&b.0));
                let d4 = d[3].0;
                let raw: Vec<f32> = d[..3]
                    .iter()
                    .map(|x| (1.0 - x.0 / d4) / if rule == Rule::Nearest { x.0 + EPIPOLE * d4 } else { 1.0 })
                    .collect();
                let sum: f32 = raw.iter().sum();
                for (k, x) in d[..3].iter().enumerate() {
                    let got = w.iter().find(|o| o.0 == x.1 as u32).map_or(0.0, |o| o.1);
                    assert!((got - raw[k] / sum).abs() < 1e-5, "{rule:?} {q}: {w:?}");
                }
            }
            // A view dominates its own direction; made epipole consistent, it all but owns it
            // (ULR's own weights leave the neighbours of view 3, at the centre, over a fifth).
            for (i, &v) in views.iter().enumerate() {
                let w = p.weights(v);
                let own = w.iter().find(|o| o.0 == i as u32).map_or(0.0, |o| o.1);
                assert!(w.iter().all(|o| o.0 == i as u32 || o.1 < own), "view {i}: {w:?}");
                match rule {
                    Rule::Nearest => assert!(own > 0.97, "view {i}: {w:?}"),
                    _ if i == 3 => assert!(own < 0.8, "view {i}: {w:?}"),
                    _ => {}
                }
            }
            // Outside the hull it holds for `reach`, fades over the next and ends.
            assert!((total(&p.weights(Vec2::new(0.6, -0.2))) - 1.0).abs() < 1e-4);
            assert!((total(&p.weights(Vec2::new(0.8, -0.2))) - 0.5).abs() < 1e-4);
            assert_eq!(total(&p.weights(Vec2::new(0.95, -0.2))), 0.0);
        }
    }
}
