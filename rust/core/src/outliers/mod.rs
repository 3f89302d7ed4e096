//! Transient occluders (`outliers="reject"`, DESIGN.md §4, "Occluders"): people, shadows and
//! clutter that stand in front of the object in some photos, and would be averaged into its
//! colours. Each photo's colour of a cell is checked against the photos that look at the cell
//! from the nearest directions: a colour that none of them comes near is the photo's own, not
//! the surface's, and its pixels count less ([`crate::view::View::set_rejected`]), in the base coat
//! and the hemisphere arrays alike.
//!
//! Per cell (at a layer where the median photo's cell covers about [`PIXELS_PER_CELL`] pixels)
//! and per photo that sees it, the disagreement is the smallest colour distance (largest
//! channel difference) to the [`NEIGHBOURS`] photos nearest in direction there, or to the
//! cell's median colour if that is nearer. The tolerance is the largest of: the cell's noise
//! ([`SCALE`] × the median disagreement of its photos, at least [`MIN_TOLERANCE`]); the
//! texture's contrast in the cell ([`CONTRAST`]); and [`SUPPORT`] × the colour's departure from
//! the median. It grows at grazing angles ([`MIN_COS`]). So:
//! * a highlight, which its neighbouring photos see too, a little dimmer, is supported however
//!   bright it is;
//! * a colour brighter than the median in every channel alike ([`WHITE`]), or clipped, is a
//!   highlight's light and always kept;
//! * an occluder, which its neighbours do not see, departs from them as far as from the median;
//! * where the mesh is off and every photo sees something else, the noise widens with the
//!   disagreement and nothing is rejected.
//!
//! A photo's weight at a cell is 1 up to one tolerance and falls to 0 at two ([`weight`]). The
//! weights go to the photo's pixels, rejected pixels grow over the connected pixels of their
//! colour ([`crate::view::trust::GROW`]: the occluder's outline, where cells are seen at grazing angles), and the
//! result is widened by [`crate::view::trust::WIDEN`] pixels. A highlight seen by one photo alone cannot be told
//! from an occluder.

mod bands;

pub use bands::{BAND_BYTES, Bands};

use crate::error::Result;
use crate::files::persist::{Decoder, Encoder};
use crate::geometry::surface::Surface;
use crate::view::trust::{Rejected, distance};
use crate::view::{CLIPPED, View};
use glam::{Vec2, Vec3};
use rayon::prelude::*;

/// Whether photos' colours that no neighbouring photo supports are rejected.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Outliers {
    /// Every photo's colours as they are (the report; painted views are never outliers).
    Keep,
    /// Colours that disagree with every photo near in direction count less ([`trust`]).
    Reject,
}

impl crate::names::Named for Outliers {
    const PARAMETER: &'static str = "outliers";
    const NAMES: &'static [(&'static str, Outliers)] = &[("keep", Outliers::Keep), ("reject", Outliers::Reject)];
}

/// Cells are compared at the layer where the median photo's cell covers about this many pixels.
pub const PIXELS_PER_CELL: f64 = 16.0;
/// A photo's colour is supported by the nearest of these photos in direction.
pub const NEIGHBOURS: usize = 4;
/// The tolerance is this many times the cell's median disagreement.
pub const SCALE: f32 = 3.0;
/// The tolerance is at least this (of 1): 8 of 255, above the noise of 8-bit photos.
pub const MIN_TOLERANCE: f32 = 0.03;
/// The tolerance is at least this many times the texture's contrast in the cell: where a cell
/// holds an edge of the texture, how much of each side a photo's cell mixes in depends on its
/// pixels' footprint, so photos near in direction disagree there by up to the contrast.
pub const CONTRAST: f32 = 1.0;
/// A colour brighter than the cell's median in every channel, by amounts within this share of
/// the largest, is a highlight's (white) light, never an occluder.
pub const WHITE: f32 = 0.25;
/// The tolerance grows as 1 / cos θ of the photo's direction to the surface's normal, up to
/// 1 / this: a grazing photo's cell mixes in what surrounds it.
pub const MIN_COS: f32 = 0.5;
/// A neighbour supports a colour it comes within this share of the colour's departure from the
/// cell's median: an occluder's nearest photos, which see the surface, are a whole departure
/// away (2.5 tolerances: weight 0).
pub const SUPPORT: f32 = 0.4;
/// A photo's cell counts as a neighbour's support where it sees this much of the cell (its mask).
pub const SEEN: f32 = 0.5;

/// The layer the photos are compared at: [`PIXELS_PER_CELL`] pixels a cell for the median
/// photo, at most `layers`.
pub fn layer(views: &[&View], layers: u32) -> u32 {
    let mut depths: Vec<f64> = views.iter().map(|v| v.depth()).collect();
    if depths.is_empty() {
        return 0;
    }
    depths.sort_by(f64::total_cmp);
    let below = PIXELS_PER_CELL.log(4.0);
    ((depths[depths.len() / 2] - below).floor().max(0.0) as u32).min(layers)
}

/// A photo's weight for a disagreement of `t` tolerances: 1 up to 1, (1 − (t − 1)²)² between 1
/// and 2, 0 beyond.
pub fn weight(t: f32) -> f32 {
    if t <= 1.0 {
        1.0
    } else if t >= 2.0 {
        0.0
    } else {
        let u = 1.0 - (t - 1.0) * (t - 1.0);
        u * u
    }
}

/// One photo's colour of one cell.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Observation {
    key: u64,
    view: u32,
    rgb: [f32; 3],
    mask: f32,
    /// Unit direction from the cell to the photo's camera.
    dir: Vec3,
    /// The largest colour distance of the cell's children (layer k + 1) to the cell, as the
    /// photo sees them: the texture's contrast there.
    contrast: f32,
    /// The cosine of the angle between the direction and the surface's normal.
    cos: f32,
}

/// Per view, the cells whose colours its neighbours do not support, with their weights (None:
/// every cell trusted), from the views' colours at layer `k` with their gains. The pixels follow
/// from them where the view's raster is ([`View::set_rejected`], [`crate::view::trust`]):
/// released views are restored once here, for their cells at layers k and k + 1.
pub fn trust(surface: &Surface, views: &[&View], k: u32) -> Result<Vec<Option<Rejected>>> {
    let mut bands = Bands::new(views, k, surface.num_base_cells() as u32, BAND_BYTES)?;
    crate::view::visit_restored(views, |vi, v| observations(surface, v, vi as u32, k), |_, o| bands.add(o))?;
    bands.consensus()
}

/// [`trust`] from the observations of `n` views (made here or by a build's workers), in pieces.
pub fn consensus(per_view: Vec<Vec<Observation>>, n: usize, k: u32) -> Vec<Option<Rejected>> {
    // Of exactly the size: with hundreds of photos this is the calibration's memory.
    let mut all: Vec<Observation> = Vec::with_capacity(per_view.iter().map(Vec::len).sum());
    for v in per_view {
        all.extend(v);
    }
    all.par_sort_unstable_by_key(|o| (o.key, o.view));
    let groups = group_starts(&all);
    // Per observation its weight, cell by cell (independent: the same on any thread count).
    let weights: Vec<f32> = groups.par_windows(2).flat_map_iter(|g| cell_weights(&all[g[0]..g[1]])).collect();
    // Per view, the cells whose weight is below 1, ascending.
    let mut rejected: Vec<Option<Rejected>> = vec![None; n];
    for (o, w) in all.iter().zip(&weights) {
        if *w < 1.0 {
            let r = rejected[o.view as usize].get_or_insert_with(|| Rejected { layer: k, ..Default::default() });
            r.keys.push(o.key);
            r.weights.push(*w);
        }
    }
    rejected
}

/// Observations as bytes (a build's workers send them): per observation its key, view, colour,
/// mask, direction, contrast and cosine.
pub fn write_observations(e: &mut Encoder<'_>, obs: &[Observation]) -> std::io::Result<()> {
    e.vec(&obs.iter().map(|o| o.key).collect::<Vec<u64>>())?;
    e.slice(&obs.iter().map(|o| o.view).collect::<Vec<u32>>())?;
    let f: Vec<[f32; 9]> = obs
        .iter()
        .map(|o| [o.rgb[0], o.rgb[1], o.rgb[2], o.mask, o.dir.x, o.dir.y, o.dir.z, o.contrast, o.cos])
        .collect();
    e.slice(&f)
}

/// [`write_observations`]' bytes back, of views below `views`.
pub fn read_observations(d: &mut Decoder<'_>, views: usize) -> Result<Vec<Observation>> {
    let keys: Vec<u64> = d.vec("observation keys")?;
    let view: Vec<u32> = d.slice(keys.len(), "observation views")?;
    let f: Vec<[f32; 9]> = d.slice(keys.len(), "observations")?;
    if let Some(v) = view.iter().find(|&&v| v as usize >= views) {
        return Err(d.corrupt(format!("an observation of view {v}, of {views}")));
    }
    Ok(keys
        .into_iter()
        .zip(view)
        .zip(f)
        .map(|((key, view), f)| Observation {
            key,
            view,
            rgb: [f[0], f[1], f[2]],
            mask: f[3],
            dir: Vec3::new(f[4], f[5], f[6]),
            contrast: f[7],
            cos: f[8],
        })
        .collect())
}

/// The view's cells at layer `k` with their colours, masks, directions and contrasts (`vi`: its
/// index among the build's views).
pub fn observations(surface: &Surface, v: &View, vi: u32, k: u32) -> Result<Vec<Observation>> {
    let finer = k < surface.layers();
    let mut colours = if finer { v.untrusted_cell_colors_at(&[k, k + 1])? } else { v.untrusted_cell_colors_at(&[k])? };
    let children = if finer { colours.pop().unwrap_or_default() } else { Default::default() };
    let c = colours.pop().unwrap_or_default();
    let eye = v.camera().position().as_vec3();
    // A layer-0 cell's centre gives the direction for all its descendants (it changes little).
    let mut last: Option<(u64, Vec3, f32)> = None;
    let mut child = 0;
    Ok(c.keys
        .iter()
        .zip(&c.rgb)
        .zip(&c.mask)
        .filter(|(_, m)| **m > 0.0)
        .map(|((&key, &rgb), &mask)| {
            let base = key >> (2 * k);
            let (dir, cos) = match last {
                Some((b, d, c)) if b == base => (d, c),
                _ => {
                    let d = (eye - surface.point(base as u32, Vec2::splat(0.5))).normalize_or_zero();
                    let c = surface.frame(base as u32, Vec2::splat(0.5)).0.dot(d);
                    last = Some((base, d, c));
                    (d, c)
                }
            };
            // The children come in key order, after the parents' (both ascending).
            while child < children.keys.len() && children.keys[child] >> 2 < key {
                child += 1;
            }
            let mut contrast = 0.0f32;
            while child < children.keys.len() && children.keys[child] >> 2 == key {
                contrast = contrast.max(distance(&rgb, &children.rgb[child]));
                child += 1;
            }
            Observation { key, view: vi, rgb, mask, dir, contrast, cos }
        })
        .collect())
}

/// Start of each run of one cell in `all` (sorted by key), its length appended.
fn group_starts(all: &[Observation]) -> Vec<usize> {
    let mut s: Vec<usize> = (0..all.len()).filter(|&i| i == 0 || all[i].key != all[i - 1].key).collect();
    s.push(all.len());
    s
}

/// The weights of one cell's observations (see the module's doc).
fn cell_weights(obs: &[Observation]) -> Vec<f32> {
    let supporters: Vec<&Observation> = obs.iter().filter(|o| o.mask >= SEEN).collect();
    if supporters.len() < 3 {
        return vec![1.0; obs.len()];
    }
    let mut near: Vec<(f32, f32)> = Vec::with_capacity(supporters.len());
    let d: Vec<f32> = obs
        .iter()
        .map(|o| {
            // The nearest supporters in direction (not the observation itself), and the closest
            // colour among them.
            near.clear();
            near.extend(
                supporters.iter().filter(|s| s.view != o.view).map(|s| (-o.dir.dot(s.dir), distance(&o.rgb, &s.rgb))),
            );
            let n = NEIGHBOURS.min(near.len());
            if n < near.len() {
                near.select_nth_unstable_by(n - 1, |a, b| a.0.total_cmp(&b.0));
            }
            near[..n].iter().map(|x| x.1).fold(f32::INFINITY, f32::min)
        })
        .collect();
    let mut seen: Vec<f32> = obs.iter().zip(&d).filter(|(o, _)| o.mask >= SEEN).map(|(_, d)| *d).collect();
    let contrast = median(&mut supporters.iter().map(|s| s.contrast).collect::<Vec<_>>());
    let noise = (SCALE * median(&mut seen)).max(CONTRAST * contrast).max(MIN_TOLERANCE);
    let centre: [f32; 3] =
        std::array::from_fn(|c| median(&mut supporters.iter().map(|s| s.rgb[c]).collect::<Vec<_>>()));
    obs.iter()
        .zip(&d)
        .map(|(o, d)| {
            let e: [f32; 3] = std::array::from_fn(|c| o.rgb[c] - centre[c]);
            let (lo, hi) = (e.iter().copied().fold(f32::INFINITY, f32::min), e.iter().copied().fold(0.0, f32::max));
            let departure = hi.max(-lo);
            // Brighter in every channel alike, or up to white (a clipped channel, which no longer
            // rises with the others): a highlight's light.
            if lo > 0.0 && (hi - lo <= WHITE * hi || o.rgb.iter().any(|c| *c >= CLIPPED)) {
                return 1.0;
            }
            // Seen at a grazing angle a cell's pixels mix in its surroundings.
            let tolerance = noise.max(SUPPORT * departure) / o.cos.clamp(MIN_COS, 1.0);
            weight(d.min(departure) / tolerance)
        })
        .collect()
}

/// The middle value (the upper one of an even count); `v` is reordered. Not empty.
fn median(v: &mut [f32]) -> f32 {
    let mid = v.len() / 2;
    *v.select_nth_unstable_by(mid, f32::total_cmp).1
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Observations of one cell from views at azimuths `az` (degrees, on a ring), with colours.
    fn ring(az: &[f32], grey: &[f32]) -> Vec<Observation> {
        az.iter()
            .zip(grey)
            .enumerate()
            .map(|(i, (a, g))| {
                let r = a.to_radians();
                Observation {
                    key: 0,
                    view: i as u32,
                    rgb: [*g; 3],
                    mask: 1.0,
                    dir: Vec3::new(r.cos(), r.sin(), 0.5).normalize(),
                    contrast: 0.0,
                    cos: 1.0,
                }
            })
            .collect()
    }

    #[test]
    fn a_colour_no_neighbour_supports_is_rejected() {
        let az: Vec<f32> = (0..12).map(|i| i as f32 * 30.0).collect();
        let mut obs = ring(&az, &[0.5; 12]);
        obs[4].rgb = [0.9, 0.3, 0.6]; // an occluder in one photo
        obs[9].rgb = [0.1, 0.1, 0.1]; // a dark one in another
        let w = cell_weights(&obs);
        assert_eq!((w[4], w[9]), (0.0, 0.0));
        assert!(w.iter().enumerate().all(|(i, w)| i == 4 || i == 9 || *w == 1.0), "{w:?}");
    }

    #[test]
    fn a_highlight_seen_by_neighbouring_photos_stays() {
        let az: Vec<f32> = (0..12).map(|i| i as f32 * 30.0).collect();
        let mut obs = ring(&az, &[0.4; 12]);
        // Seen by three neighbouring photos, brightest in the middle one, in a light's colour
        // that is not white (so only the neighbours' support keeps it).
        for (i, a) in [(5, 0.3), (6, 0.5), (7, 0.35)] {
            obs[i].rgb = [0.4 + a, 0.4 + 0.6 * a, 0.4 + 0.2 * a];
        }
        assert_eq!(cell_weights(&obs), vec![1.0; 12]);
    }

    #[test]
    fn white_and_clipped_highlights_stay_even_in_one_photo() {
        let az: Vec<f32> = (0..12).map(|i| i as f32 * 30.0).collect();
        let mut obs = ring(&az, &[0.5; 12]);
        obs[2].rgb = [0.9, 0.88, 0.85]; // a white light's highlight
        obs[8].rgb = [1.0, 0.8, 0.7]; // clipped in red
        assert_eq!(cell_weights(&obs), vec![1.0; 12]);
    }

    #[test]
    fn where_every_photo_disagrees_nothing_is_rejected() {
        // A mesh far from the object: every photo sees something else at the cell.
        let az: Vec<f32> = (0..10).map(|i| i as f32 * 36.0).collect();
        let grey: Vec<f32> = (0..10).map(|i| (i as f32 * 0.37).fract()).collect();
        let w = cell_weights(&ring(&az, &grey));
        assert!(w.iter().filter(|w| **w < 1.0).count() <= 1, "{w:?}");
    }

    #[test]
    fn the_weight_falls_from_one_to_zero_between_one_and_two_tolerances() {
        assert_eq!(weight(0.5), 1.0);
        assert_eq!(weight(1.0), 1.0);
        assert!((weight(1.5) - 0.5625).abs() < 1e-6);
        assert_eq!(weight(2.0), 0.0);
        assert_eq!(weight(f32::INFINITY), 0.0);
    }
}
