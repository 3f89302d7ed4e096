//! The blend function of Appendix A (DESIGN.md §5): how much of the view-independent colour to
//! show for a camera at position p looking along v, from user blend points (p_i, v_i, b_i):
//!
//! s_i = max(0, (⟨v, v_i⟩ − c_v)/(1 − c_v)) · max(0, 1 − ‖p_i − p‖/c_p),
//! B = Σ b_i s_i / Σ s_i (0 where Σ s_i = 0); colour = B·C_indep + (1 − B)·C_dep.

use crate::error::{Error, Result};
use glam::Vec3;

/// One blend point: a camera position, its viewing direction (normalised on construction) and the
/// share of the independent colour wanted there.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BlendPoint {
    pub position: Vec3,
    pub direction: Vec3,
    pub value: f32,
}

impl BlendPoint {
    pub fn new(position: Vec3, direction: Vec3, value: f32) -> Result<BlendPoint> {
        if !position.is_finite() || !direction.is_finite() || !value.is_finite() {
            return Err(Error::Value(format!("blend point ({position}, {direction}, {value}) has non-finite entries")));
        }
        let d = direction.normalize_or_zero();
        if d == Vec3::ZERO {
            return Err(Error::Value("blend point direction is zero; expected a non-zero vector".into()));
        }
        if !(0.0..=1.0).contains(&value) {
            return Err(Error::Value(format!("blend point value must be in [0, 1], got {value}")));
        }
        Ok(BlendPoint { position, direction: d, value })
    }
}

/// Blend points with their falloffs c_v (direction) and c_p (distance).
#[derive(Clone, Debug, PartialEq)]
pub struct BlendFunction {
    points: Vec<BlendPoint>,
    c_v: f32,
    c_p: f32,
}

impl BlendFunction {
    /// `c_v`, `c_p` default to the report's "average minimum" (DESIGN.md §5): c_v = mean over i of
    /// the nearest other direction's cosine, c_p = mean over i of the nearest other position's
    /// distance; with one point c_v = 0 and c_p = its distance to `centre`.
    pub fn new(points: Vec<BlendPoint>, c_v: Option<f32>, c_p: Option<f32>, centre: Vec3) -> Result<BlendFunction> {
        let m = points.len();
        let c_v = match c_v {
            Some(c) => c,
            None if m <= 1 => 0.0,
            None => {
                let nearest = |i: usize| {
                    (0..m)
                        .filter(|&j| j != i)
                        .map(|j| points[i].direction.dot(points[j].direction))
                        .fold(f32::NEG_INFINITY, f32::max)
                };
                (0..m).map(nearest).sum::<f32>() / m as f32
            }
        };
        let c_p = match c_p {
            Some(c) => c,
            None if m == 0 => 1.0,
            None if m == 1 => points[0].position.distance(centre),
            None => {
                let nearest = |i: usize| {
                    (0..m)
                        .filter(|&j| j != i)
                        .map(|j| points[i].position.distance(points[j].position))
                        .fold(f32::INFINITY, f32::min)
                };
                (0..m).map(nearest).sum::<f32>() / m as f32
            }
        };
        if !c_v.is_finite() || !(-1.0..1.0).contains(&c_v) {
            return Err(Error::Value(format!(
                "c_v must be in [-1, 1) (a cosine below 1), got {c_v}{}",
                if c_v >= 1.0 && c_v.is_finite() { " — the blend points' directions coincide; pass c_v" } else { "" }
            )));
        }
        if !c_p.is_finite() || c_p <= 0.0 {
            return Err(Error::Value(format!(
                "c_p must be a positive distance, got {c_p}{}",
                if c_p == 0.0 { " — the blend points' positions coincide; pass c_p" } else { "" }
            )));
        }
        Ok(BlendFunction { points, c_v, c_p })
    }

    pub fn points(&self) -> &[BlendPoint] {
        &self.points
    }
    pub fn c_v(&self) -> f32 {
        self.c_v
    }
    pub fn c_p(&self) -> f32 {
        self.c_p
    }

    /// B(p, v): the independent share for a camera at `position` looking along `direction`
    /// (normalised here).
    pub fn eval(&self, position: Vec3, direction: Vec3) -> f32 {
        let v = direction.normalize_or_zero();
        let (mut num, mut den) = (0.0f32, 0.0f32);
        for b in &self.points {
            let sv = ((v.dot(b.direction) - self.c_v) / (1.0 - self.c_v)).max(0.0);
            let sp = (1.0 - b.position.distance(position) / self.c_p).max(0.0);
            let s = sv * sp;
            num += b.value * s;
            den += s;
        }
        if den > 0.0 { num / den } else { 0.0 }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bp(p: [f32; 3], d: [f32; 3], b: f32) -> BlendPoint {
        BlendPoint::new(Vec3::from(p), Vec3::from(d), b).unwrap()
    }

    #[test]
    fn hand_computed_values() {
        // Two points 2 apart with perpendicular directions: c_v = 0, c_p = 2.
        let f = BlendFunction::new(
            vec![bp([0., 0., 0.], [1., 0., 0.], 1.0), bp([2., 0., 0.], [0., 1., 0.], 0.0)],
            None,
            None,
            Vec3::ZERO,
        )
        .unwrap();
        assert_eq!((f.c_v(), f.c_p()), (0.0, 2.0));
        // At (0.5, 0, 0) looking along (1, 1, 0)/√2: s_0 = (1/√2)·0.75, s_1 = (1/√2)·0.25.
        let b = f.eval(Vec3::new(0.5, 0., 0.), Vec3::new(1., 1., 0.));
        assert!((b - 0.75).abs() < 1e-6, "{b}");
        // Looking away from both directions: Σ s = 0 → 0.
        assert_eq!(f.eval(Vec3::ZERO, Vec3::new(-1., -1., 0.)), 0.0);
        // At the first point along its own direction: only it counts.
        assert_eq!(f.eval(Vec3::ZERO, Vec3::X), 1.0);
    }

    #[test]
    fn one_point_uses_the_distance_to_the_centre() {
        let f = BlendFunction::new(vec![bp([0., 0., 4.], [0., 0., -1.], 0.6)], None, None, Vec3::ZERO).unwrap();
        assert_eq!((f.c_v(), f.c_p()), (0.0, 4.0));
        assert!((f.eval(Vec3::new(0., 0., 3.), Vec3::NEG_Z) - 0.6).abs() < 1e-6);
        assert_eq!(f.eval(Vec3::new(0., 0., -1.), Vec3::NEG_Z), 0.0);
    }

    #[test]
    fn bad_points_and_falloffs_are_errors() {
        assert!(BlendPoint::new(Vec3::ZERO, Vec3::ZERO, 0.5).is_err());
        assert!(BlendPoint::new(Vec3::ZERO, Vec3::X, 1.5).is_err());
        assert!(BlendPoint::new(Vec3::splat(f32::NAN), Vec3::X, 0.5).is_err());
        let same = vec![bp([0., 0., 0.], [1., 0., 0.], 1.0), bp([0., 0., 0.], [1., 0., 0.], 0.0)];
        let e = BlendFunction::new(same, None, None, Vec3::ZERO).unwrap_err().to_string();
        assert!(e.contains("c_v"), "{e}");
        let b = vec![bp([0., 0., 0.], [1., 0., 0.], 1.0)];
        assert!(BlendFunction::new(b, None, Some(0.0), Vec3::ONE).is_err());
    }
}
