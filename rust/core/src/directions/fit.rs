//! The colour of a direction fitted, not interpolated, from the views around it ([`Rule::Fit`],
//! `partition="fit"`; DESIGN.md §4, "Captures").
//!
//! At a direction u, the views' colours are fitted by weighted least squares in the degree-2
//! real spherical harmonics of the direction, and the fit is read at u. View i weighs its mask
//! times exp(−θᵢ²/2σ²), θᵢ its angle (chord) to u and σ half that of the eighth nearest view: a
//! moving least-squares fit, as surface light fields are fitted per point (Wood et al. 2000;
//! `../shared/data/spot_glossy/README.md` gives such a fit's held-out score). Narrow enough to keep
//! a highlight between the views (σ = the eighth nearest's full angle scored 1.5 dB lower),
//! wide enough to average the photos' noise and resampling over a dozen views: on `spot_glossy`
//! +1.8 dB over the three nearest views (benches/README.md, "Sharper angular detail").
//!
//! The fit is linear in the colours: view i's weight is g·φᵢᵀ·M⁻¹·φ(u), with g its Gaussian,
//! φ the harmonics and M = Σ g·m·φφᵀ plus a small ridge on the non-constant terms. The constant
//! is fitted exactly, so the weights times the masks sum to 1 and a splat adds them like any
//! partition's: the stored arrays, their memory and the per-frame lookup do not change. Some
//! weights are negative (a fit may overshoot the nearest view, as a highlight's peak does).
//!
//! [`Rule::Fit`]: super::partition::Rule::Fit

use super::hemisphere;
use glam::{Vec2, Vec3};

/// The eighth nearest view's angle sets the fit's width.
const NEIGHBOURS: usize = 8;
/// σ as a share of the eighth nearest view's angle.
const WIDTH: f32 = 0.5;
/// Views beyond this many σ weigh nothing (e^−4.5 ≈ 1 %).
const CUT: f32 = 3.0;
/// The ridge on the non-constant terms, relative to the total weight: keeps M invertible where
/// the views lie on a curve or are fewer than the terms.
const RIDGE: f64 = 1e-4;
/// The degree-2 real spherical harmonics.
const TERMS: usize = 9;

/// Which harmonics a fit uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Terms {
    /// Degrees 0 to 2 (nine terms): within the views' directions.
    Quadratic,
    /// Degrees 0 and 1 (four terms): beyond them, where a quadratic extrapolated from one side
    /// swings (held-out: DTU 17.35 dB with the quadratic there, 17.53 linear, 17.54 holding
    /// the hull's value; the castle 18.33, 18.29, 18.14).
    Linear,
}

impl Terms {
    fn count(self) -> usize {
        match self {
            Terms::Quadratic => TERMS,
            Terms::Linear => 4,
        }
    }
}

/// The views of one cell, for fits at many directions.
pub struct Fit {
    dirs: Vec<Vec3>,
    basis: Vec<[f64; TERMS]>,
    masks: Vec<f32>,
    /// Scratch: per view the cosine to the direction fitted (and a copy to select in), then the
    /// views that weigh something with their Gaussians.
    cos: Vec<f32>,
    select: Vec<f32>,
    near: Vec<(u32, f64)>,
}

/// The degree-2 real spherical harmonics of unit `d`, up to constant factors (the fit needs
/// only their span, which no rotation changes, so the cell's frame serves as well as the world's).
#[inline]
fn harmonics(d: Vec3) -> [f64; TERMS] {
    let d = d.as_dvec3();
    [1.0, d.x, d.y, d.z, d.x * d.y, d.y * d.z, d.z * d.x, d.x * d.x - d.y * d.y, 3.0 * d.z * d.z - 1.0]
}

impl Fit {
    /// The views at disk points `views`, each of mask 1.
    pub fn new(views: &[Vec2]) -> Fit {
        let dirs: Vec<Vec3> = views.iter().map(|&p| hemisphere::from_disk(p)).collect();
        let basis = dirs.iter().map(|&d| harmonics(d)).collect();
        let v = views.len();
        Fit {
            dirs,
            basis,
            masks: vec![1.0; v],
            cos: Vec::with_capacity(v),
            select: Vec::with_capacity(v),
            near: Vec::with_capacity(v),
        }
    }

    /// The views' masks: a view's weight in the fit (0: left out).
    pub fn set_masks(&mut self, masks: &[f32]) {
        self.masks.clear();
        self.masks.extend_from_slice(masks);
        self.masks.resize(self.dirs.len(), 1.0);
    }

    /// The views' weights in the fit's colour at unit direction `u`, times `fade`, into `out`
    /// (cleared; in view order, views of mask 0 left out): Σ weight·mask·colour is the fit's
    /// colour, and Σ weight·mask = `fade`. Empty when no view weighs anything there.
    ///
    /// Angles are taken as chords, 2·sin(θ/2) = √(2 − 2·cos θ) (within 2 % of θ below 40°):
    /// no arc cosine per view and element.
    pub fn weights(&mut self, u: Vec3, terms: Terms, fade: f32, out: &mut Vec<(u32, f32)>) {
        out.clear();
        if self.dirs.is_empty() {
            return;
        }
        self.cos.clear();
        self.cos.extend(self.dirs.iter().map(|d| d.dot(u).clamp(-1.0, 1.0)));
        // The eighth nearest of the views that see the cell (a masked view's neighbours widen
        // the fit to take its place).
        self.select.clear();
        self.select.extend(self.cos.iter().zip(&self.masks).filter(|(_, m)| **m > 0.0).map(|(c, _)| *c));
        if self.select.is_empty() {
            return;
        }
        let k = NEIGHBOURS.min(self.select.len()) - 1;
        let (_, nth, _) = self.select.select_nth_unstable_by(k, |a, b| b.total_cmp(a));
        // Squared chords: 2 − 2·cos.
        let sigma2 = (WIDTH * WIDTH * (2.0 - 2.0 * *nth)).max(1e-6);
        let (cut2, inv) = (CUT * CUT * sigma2, -0.5 / sigma2);
        let t = terms.count();
        let mut m = [[0.0f64; TERMS]; TERMS];
        let mut total = 0.0f64;
        self.near.clear();
        for (i, (&c, &mask)) in self.cos.iter().zip(&self.masks).enumerate() {
            let d2 = 2.0 - 2.0 * c;
            if d2 > cut2 || mask <= 0.0 {
                continue;
            }
            let g = (d2 * inv).exp() as f64;
            self.near.push((i as u32, g));
            let gm = g * mask as f64;
            total += gm;
            // The whole outer product, of fixed size (it vectorises; half of it is not needed).
            let b = &self.basis[i];
            for (row, &br) in m.iter_mut().zip(b) {
                let gr = gm * br;
                for (x, &bc) in row.iter_mut().zip(b) {
                    *x += gr * bc;
                }
            }
        }
        if total <= 0.0 {
            return;
        }
        let mut rhs = harmonics(u);
        for r in 0..TERMS {
            if r >= t {
                // A term left out: its coefficient is 0.
                m[r] = [0.0; TERMS];
                m[r][r] = 1.0;
                rhs[r] = 0.0;
            } else if r > 0 {
                m[r][r] += RIDGE * total;
            }
        }
        let Some(x) = solve(m, rhs) else { return };
        for &(i, g) in &self.near {
            let b = &self.basis[i as usize];
            let a: f64 = (0..t).map(|j| b[j] * x[j]).sum();
            let w = (g * a) as f32 * fade;
            if w != 0.0 {
                out.push((i, w));
            }
        }
    }
}

/// x with M·x = b, M symmetric positive definite (its lower triangle read), by Cholesky;
/// `None` when M is not positive definite.
fn solve(mut m: [[f64; TERMS]; TERMS], mut b: [f64; TERMS]) -> Option<[f64; TERMS]> {
    for j in 0..TERMS {
        let d = m[j][j] - (0..j).map(|k| m[j][k] * m[j][k]).sum::<f64>();
        if d <= 1e-300 {
            return None;
        }
        let d = d.sqrt();
        m[j][j] = d;
        for i in j + 1..TERMS {
            m[i][j] = (m[i][j] - (0..j).map(|k| m[i][k] * m[j][k]).sum::<f64>()) / d;
        }
    }
    for i in 0..TERMS {
        b[i] = (b[i] - (0..i).map(|k| m[i][k] * b[k]).sum::<f64>()) / m[i][i];
    }
    for i in (0..TERMS).rev() {
        b[i] = (b[i] - (i + 1..TERMS).map(|k| m[k][i] * b[k]).sum::<f64>()) / m[i][i];
    }
    Some(b)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A ring of views around the pole and the pole itself, as disk points.
    fn views() -> Vec<Vec2> {
        let mut v = vec![Vec2::ZERO];
        for r in [0.15f32, 0.3, 0.45, 0.6] {
            for k in 0..8 {
                let a = k as f32 * std::f32::consts::TAU / 8.0 + r;
                v.push(r * Vec2::new(a.cos(), a.sin()));
            }
        }
        v
    }

    fn fitted(fit: &mut Fit, colours: &[f32], q: Vec2, terms: Terms) -> (f32, f32) {
        let mut out = Vec::new();
        fit.weights(hemisphere::from_disk(q), terms, 1.0, &mut out);
        let masks = fit.masks.clone();
        let value = out.iter().map(|&(i, w)| w * masks[i as usize] * colours[i as usize]).sum();
        let total = out.iter().map(|&(i, w)| w * masks[i as usize]).sum();
        (value, total)
    }

    #[test]
    fn the_weights_sum_to_one_and_reproduce_the_harmonics() {
        let v = views();
        let mut fit = Fit::new(&v);
        // A colour that is a degree-2 harmonic of the direction is fitted exactly (up to the
        // ridge), between the views as at them; a linear one also by the linear fit.
        let quad = |d: Vec3| 0.3 + 0.2 * d.x - 0.1 * d.z + 0.4 * d.x * d.z + 0.2 * (3.0 * d.y * d.y - 1.0);
        let lin = |d: Vec3| 0.5 + 0.3 * d.x - 0.2 * d.y + 0.1 * d.z;
        let cq: Vec<f32> = v.iter().map(|&p| quad(hemisphere::from_disk(p))).collect();
        let cl: Vec<f32> = v.iter().map(|&p| lin(hemisphere::from_disk(p))).collect();
        for q in [Vec2::new(0.1, 0.05), Vec2::new(-0.3, 0.2), Vec2::new(0.45, -0.1), v[5]] {
            let d = hemisphere::from_disk(q);
            let (value, total) = fitted(&mut fit, &cq, q, Terms::Quadratic);
            assert!((total - 1.0).abs() < 1e-4, "{q}: {total}");
            assert!((value - quad(d)).abs() < 5e-3, "{q}: {value} against {}", quad(d));
            let (value, total) = fitted(&mut fit, &cl, q, Terms::Linear);
            assert!((total - 1.0).abs() < 1e-4 && (value - lin(d)).abs() < 2e-3, "{q}: {value}");
        }
    }

    #[test]
    fn between_views_the_fit_averages_more_of_them_than_the_nearest_three_and_keeps_a_lobe() {
        // A view's colour of a cell carries noise: its pixels' share of the cell's texture, its
        // resampling, its sensor. Between the views the fit spreads its weight over more of
        // them than the nearest three do (the noise it passes on is Σ w² of the weights), and a
        // highlight's lobe still comes out within a tenth of its height.
        use crate::directions::partition::{GHOST, Partition, Rule};
        let v = views();
        let centre = hemisphere::from_disk(Vec2::new(0.1, 0.1));
        let lobe = |d: Vec3| (-(1.0 - d.dot(centre)) / 0.1).exp();
        let colours: Vec<f32> = v.iter().map(|&p| lobe(hemisphere::from_disk(p))).collect();
        let mut fit = Fit::new(&v);
        let mut nearest = Partition::new(&v, 0.2, Rule::Nearest);
        let (mut gain_fit, mut gain_nearest, mut worst) = (0.0, 0.0, 0.0f32);
        let mut out = Vec::new();
        for a in -3..=3 {
            for b in -3..=3 {
                let q = Vec2::new(a as f32 + 0.5, b as f32 + 0.5) * 0.1;
                fit.weights(hemisphere::from_disk(q), Terms::Quadratic, 1.0, &mut out);
                gain_fit += out.iter().map(|w| w.1 * w.1).sum::<f32>();
                gain_nearest += nearest.weights(q).iter().filter(|w| w.0 != GHOST).map(|w| w.1 * w.1).sum::<f32>();
                let value = fitted(&mut fit, &colours, q, Terms::Quadratic).0;
                worst = worst.max((value - lobe(hemisphere::from_disk(q))).abs());
            }
        }
        assert!(gain_fit < 0.8 * gain_nearest, "noise passed on: fit {gain_fit}, nearest three {gain_nearest}");
        assert!(worst < 0.1, "the lobe's worst error {worst}");
    }

    #[test]
    fn masked_views_are_left_out_and_few_views_still_give_a_finite_fit() {
        let v = views();
        let mut fit = Fit::new(&v);
        let mut masks = vec![1.0; v.len()];
        masks[0] = 0.0;
        masks[3] = 0.5;
        fit.set_masks(&masks);
        let mut out = Vec::new();
        fit.weights(hemisphere::from_disk(Vec2::ZERO), Terms::Quadratic, 0.5, &mut out);
        assert!(out.iter().all(|w| w.0 != 0), "{out:?}");
        let total: f32 = out.iter().map(|&(i, w)| w * masks[i as usize]).sum();
        assert!((total - 0.5).abs() < 1e-4, "the fade: {total}");
        assert!(out.windows(2).all(|w| w[0].0 < w[1].0), "view order");
        // Three views: fewer than the terms, the ridge keeps it finite and the constant exact.
        let mut three = Fit::new(&[Vec2::new(0.1, 0.0), Vec2::new(-0.1, 0.1), Vec2::new(0.0, -0.1)]);
        three.weights(hemisphere::from_disk(Vec2::new(0.02, 0.0)), Terms::Quadratic, 1.0, &mut out);
        let total: f32 = out.iter().map(|w| w.1).sum();
        assert!(out.iter().all(|w| w.1.is_finite()) && (total - 1.0).abs() < 1e-3, "{out:?}");
        // No view weighs anything: nothing.
        fit.set_masks(&vec![0.0; v.len()]);
        fit.weights(Vec3::Y, Terms::Quadratic, 1.0, &mut out);
        assert!(out.is_empty());
    }
}
