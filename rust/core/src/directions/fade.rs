//! Extreme points and fade curves (§5, Fig. 2; DESIGN.md §4): where a dependent view is valid.
//!
//! Per cell, the view's own camera position projects to q0 on the hemisphere disk and its extreme
//! points to a polygon. An element at p gets r = 0 at q0 and r = 1 where the ray from q0 through
//! p leaves the polygon; fade = curve(1 − r) inside, 0 outside.

use crate::error::{Error, Result};
use glam::Vec2;

/// A monotone map [0, 1] → [0, 1] with curve(0) = 0 and curve(1) = 1.
#[derive(Clone, Debug, PartialEq)]
pub enum FadeCurve {
    Linear,
    Smoothstep,
    /// Piecewise linear through control points (x ascending from 0 to 1, y non-decreasing from
    /// 0 to 1).
    Points(Vec<Vec2>),
}

impl FadeCurve {
    pub fn points(points: Vec<Vec2>) -> Result<FadeCurve> {
        let bad = |m: String| Err(Error::Value(format!("fade control points: {m}")));
        if points.len() < 2 {
            return bad(format!("need at least 2 points (m, 2), got {}", points.len()));
        }
        if points.iter().any(|p| !p.is_finite()) {
            return bad("contain NaN or infinite values".into());
        }
        let (first, last) = (points[0], points[points.len() - 1]);
        if first != Vec2::ZERO || last != Vec2::ONE {
            return bad(format!("must start at (0, 0) and end at (1, 1), got {first} … {last}"));
        }
        if let Some(w) = points.windows(2).find(|w| w[1].x <= w[0].x || w[1].y < w[0].y) {
            return bad(format!("x must increase and y must not decrease, got {} then {}", w[0], w[1]));
        }
        Ok(FadeCurve::Points(points))
    }

    pub fn eval(&self, x: f32) -> f32 {
        let x = x.clamp(0.0, 1.0);
        match self {
            FadeCurve::Linear => x,
            FadeCurve::Smoothstep => x * x * (3.0 - 2.0 * x),
            FadeCurve::Points(p) => {
                let i = p.partition_point(|q| q.x <= x).clamp(1, p.len() - 1);
                let (a, b) = (p[i - 1], p[i]);
                a.y + (b.y - a.y) * (x - a.x) / (b.x - a.x)
            }
        }
    }
}

/// Whether p is inside the polygon (even–odd rule).
pub fn inside(poly: &[Vec2], p: Vec2) -> bool {
    let mut c = false;
    for k in 0..poly.len() {
        let (a, b) = (poly[k], poly[(k + 1) % poly.len()]);
        if (a.y > p.y) != (b.y > p.y) && p.x < a.x + (p.y - a.y) * (b.x - a.x) / (b.y - a.y) {
            c = !c;
        }
    }
    c
}

/// Smallest τ > 0 with q0 + τ·d on the polygon's boundary.
fn exit(poly: &[Vec2], q0: Vec2, d: Vec2) -> Option<f32> {
    let cross = |a: Vec2, b: Vec2| a.x * b.y - a.y * b.x;
    let mut best: Option<f32> = None;
    for k in 0..poly.len() {
        let (a, b) = (poly[k], poly[(k + 1) % poly.len()]);
        let e = b - a;
        let den = cross(d, e);
        if den.abs() < 1e-12 {
            continue;
        }
        let tau = cross(a - q0, e) / den;
        let s = cross(a - q0, d) / den;
        if tau > 1e-9 && (-1e-6..=1.0 + 1e-6).contains(&s) && best.is_none_or(|b| tau < b) {
            best = Some(tau);
        }
    }
    best
}

/// Fade at disk point p for a view at q0 with extreme-point polygon `poly`. When q0 falls
/// outside the polygon (a strongly distorted projection at some cell), the polygon's centroid
/// takes its place, so the fade stays in [0, 1] and finite.
pub fn fade(poly: &[Vec2], q0: Vec2, p: Vec2, curve: &FadeCurve) -> f32 {
    if !inside(poly, p) {
        return 0.0;
    }
    let centre = if inside(poly, q0) { q0 } else { poly.iter().copied().sum::<Vec2>() / poly.len() as f32 };
    let d = p - centre;
    if d.length_squared() < 1e-14 {
        return curve.eval(1.0);
    }
    let r = match exit(poly, centre, d) {
        Some(tau) => (1.0 / tau).min(1.0),
        None => 1.0,
    };
    curve.eval(1.0 - r)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square() -> Vec<Vec2> {
        vec![Vec2::new(-0.5, -0.5), Vec2::new(0.5, -0.5), Vec2::new(0.5, 0.5), Vec2::new(-0.5, 0.5)]
    }

    #[test]
    fn fade_is_one_at_the_view_zero_outside_and_follows_the_curve() {
        let poly = square();
        for curve in [FadeCurve::Linear, FadeCurve::Smoothstep] {
            assert_eq!(fade(&poly, Vec2::ZERO, Vec2::ZERO, &curve), 1.0);
            assert_eq!(fade(&poly, Vec2::ZERO, Vec2::new(0.6, 0.0), &curve), 0.0);
            assert_eq!(fade(&poly, Vec2::ZERO, Vec2::new(0.3, 0.9), &curve), 0.0);
            // Along +x, r = x / 0.5.
            for x in [0.1f32, 0.25, 0.4] {
                let want = curve.eval(1.0 - x / 0.5);
                assert!((fade(&poly, Vec2::ZERO, Vec2::new(x, 0.0), &curve) - want).abs() < 1e-6);
            }
        }
        // An off-centre view: r measured along the ray from q0.
        let q0 = Vec2::new(0.25, 0.0);
        let f = fade(&poly, q0, Vec2::new(0.375, 0.0), &FadeCurve::Linear);
        assert!((f - 0.5).abs() < 1e-6, "{f}");
        let f = fade(&poly, q0, Vec2::new(-0.125, 0.0), &FadeCurve::Linear);
        assert!((f - 0.5).abs() < 1e-6, "{f}");
    }

    #[test]
    fn q0_outside_the_polygon_uses_its_centroid() {
        let f = fade(&square(), Vec2::new(0.9, 0.0), Vec2::ZERO, &FadeCurve::Linear);
        assert_eq!(f, 1.0);
        assert!(fade(&square(), Vec2::new(0.9, 0.0), Vec2::new(0.2, 0.1), &FadeCurve::Linear).is_finite());
    }

    #[test]
    fn control_point_curves() {
        let c = FadeCurve::points(vec![Vec2::ZERO, Vec2::new(0.5, 0.8), Vec2::ONE]).unwrap();
        assert!((c.eval(0.25) - 0.4).abs() < 1e-6 && (c.eval(0.75) - 0.9).abs() < 1e-6);
        assert_eq!((c.eval(0.0), c.eval(1.0), c.eval(2.0)), (0.0, 1.0, 1.0));
        assert!(FadeCurve::points(vec![Vec2::ZERO, Vec2::new(0.5, 0.9), Vec2::new(0.4, 0.95), Vec2::ONE]).is_err());
        assert!(FadeCurve::points(vec![Vec2::new(0.0, 0.1), Vec2::ONE]).is_err());
        assert!(FadeCurve::points(vec![Vec2::ZERO, Vec2::new(0.5, 0.9), Vec2::new(0.7, 0.5), Vec2::ONE]).is_err());
    }
}
