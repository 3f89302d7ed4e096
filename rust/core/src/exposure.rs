//! Photometric calibration of a capture (`exposure="auto"`, DESIGN.md §4, "Exposure"): hand-held
//! and phone photos change exposure and white balance from one to the next, and averaging them
//! as they are leaves seams and blotches. Each photo gets a per-channel gain (exposure × white
//! balance) from the photos' overlaps on the surface, estimated robustly and anchored to the
//! median photo; its colours are read with it ([`crate::view::View::set_gain`]) before they
//! are splatted.
//!
//! In the log domain a photo's colour of a cell is the cell's colour plus the photo's log gain:
//! y(v, c) = a(c) + b(v). Alternating weighted means solve for a and b, per channel; Cauchy
//! weights on the residuals (scale: 1.4826 × their median absolute value) leave out what
//! disagrees far beyond the noise — highlights seen by a few photos, occluders — so they move
//! neither the cells nor the gains; the median b is 0. Only cells that a photo sees whole (its
//! mask) and well exposed (every channel in [`LOW`]..[`HIGH`]) count, at a layer coarse enough
//! that a cell averages many pixels ([`PIXELS_PER_CELL`]).

use crate::error::Result;
use crate::view::View;
use rayon::prelude::*;

/// Whether a model corrects its photos' exposure and white balance.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Exposure {
    /// The photos as they are.
    Off,
    /// A gain per photo and channel from the photos' overlaps ([`gains`]).
    Auto,
}

impl crate::names::Named for Exposure {
    const PARAMETER: &'static str = "exposure";
    const NAMES: &'static [(&'static str, Exposure)] = &[("off", Exposure::Off), ("auto", Exposure::Auto)];
}

/// A channel below this (of 1) is too dark to tell its gain from noise.
pub const LOW: f32 = 0.02;
/// A channel above this may be clipped.
pub const HIGH: f32 = 0.98;
/// A cell counts where a photo sees this much of it (its mask).
pub const WHOLE: f32 = 0.95;
/// Cells are taken at the layer where a photo's cell covers about this many pixels (layers
/// below its depth: 4 per layer).
pub const PIXELS_PER_CELL: f64 = 64.0;
/// Rounds of alternating means; the gains move by less than 1e-4 after about ten.
const ROUNDS: usize = 16;
/// The residual scale is at least this (log units, 2 %), so exact data still weighs alike.
const MIN_SCALE: f64 = 0.02;

/// The layer the gains are estimated at: [`PIXELS_PER_CELL`] pixels a cell for the shallowest
/// photo, at most `layers`.
pub fn layer(views: &[&View], layers: u32) -> u32 {
    let shallowest = views.iter().map(|v| v.depth()).fold(f64::INFINITY, f64::min);
    if !shallowest.is_finite() {
        return 0;
    }
    let below = PIXELS_PER_CELL.log(4.0);
    ((shallowest - below).floor().max(0.0) as u32).min(layers)
}

/// Per view, the gain that makes its colours agree with the others' (the median view's: 1), per
/// channel, from the views' raw colours (whatever gains they have now). A view that shares no
/// well-exposed cell with another gets 1.
pub fn gains(views: &[&View], k: u32) -> Result<Vec<[f32; 3]>> {
    // Released views come back one at a time, for their cells at layer k alone.
    let mut overlaps = Overlaps::new(views.len());
    crate::view::visit_restored(
        views,
        |_, v| usable_cells(v, k),
        |i, c| {
            overlaps.add(i, c);
            Ok(())
        },
    )?;
    Ok(overlaps.gains())
}

/// A view's usable cells at layer `k` for [`Overlaps`]: (key, ln rgb), ascending keys, of the
/// cells it sees whole and well exposed.
pub fn usable_cells(v: &View, k: u32) -> Result<Vec<(u64, [f64; 3])>> {
    let c = v.raw_cell_colors(k)?;
    Ok(c.keys
        .iter()
        .zip(&c.rgb)
        .zip(&c.mask)
        .filter(|((_, rgb), m)| **m >= WHOLE && rgb.iter().all(|x| (LOW..=HIGH).contains(x)))
        .map(|((key, rgb), _)| (*key, rgb.map(|x| (x as f64).ln())))
        .collect())
}

/// The most (photo, cell) observations the gains are estimated from: about 200 MB with the
/// solver's. A few hundred full-size photos see more (30,000 usable cells each at 12 MP).
pub const MAX_OBSERVATIONS: usize = 1 << 21;

/// The views' [`usable_cells`], gathered view by view, for [`Overlaps::gains`]. Past
/// [`MAX_OBSERVATIONS`] it keeps a sample of the cells, the same cells for every view (those whose
/// key hashes below a threshold, halved as often as needed), so that its memory is bounded
/// however many photos there are and what is kept still overlaps. The threshold it ends at
/// depends only on the observations, not on the order the views came in; below the limit every
/// cell counts. A few thousand cells a photo fix its three gains to well under 1 %.
pub struct Overlaps {
    cells: Vec<Vec<(u64, [f64; 3])>>,
    held: usize,
    /// Cells are kept whose key's hash has this many leading zero bits.
    level: u32,
    limit: usize,
}

impl Overlaps {
    pub fn new(views: usize) -> Overlaps {
        Overlaps::with_limit(views, MAX_OBSERVATIONS)
    }

    fn with_limit(views: usize, limit: usize) -> Overlaps {
        Overlaps { cells: vec![Vec::new(); views], held: 0, level: 0, limit }
    }

    /// View `view`'s usable cells (replacing any it had).
    pub fn add(&mut self, view: usize, mut cells: Vec<(u64, [f64; 3])>) {
        let level = self.level;
        cells.retain(|c| sampled(c.0, level));
        cells.shrink_to_fit();
        self.held += cells.len();
        self.held -= std::mem::replace(&mut self.cells[view], cells).len();
        while self.held > self.limit && self.level < 63 {
            self.level += 1;
            let level = self.level;
            for c in &mut self.cells {
                c.retain(|c| sampled(c.0, level));
                c.shrink_to_fit();
            }
            self.held = self.cells.iter().map(Vec::len).sum();
        }
    }

    /// The share of the cells kept (1 below [`MAX_OBSERVATIONS`]).
    pub fn share(&self) -> f64 {
        0.5f64.powi(self.level as i32)
    }

    /// [`gains`] from the views' cells.
    pub fn gains(self) -> Vec<[f32; 3]> {
        gains_of(self.cells)
    }
}

/// Whether a cell is in the sample of `level` (all at 0, half at 1, …): the top bits of a hash of
/// its key (splitmix64's finaliser: neighbouring keys spread evenly).
fn sampled(key: u64, level: u32) -> bool {
    if level == 0 {
        return true;
    }
    let mut z = key.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^= z >> 31;
    z >> (64 - level) == 0
}

/// The gains from each view's cells (dropped as they are read).
fn gains_of(cells: Vec<Vec<(u64, [f64; 3])>>) -> Vec<[f32; 3]> {
    let n_views = cells.len();
    // Observations grouped by cell: (cell index, view, ln rgb), cells seen by two views or more.
    let mut all: Vec<(u64, u32, [f64; 3])> = Vec::with_capacity(cells.iter().map(Vec::len).sum());
    for (v, c) in cells.into_iter().enumerate() {
        all.extend(c.into_iter().map(|(k, y)| (k, v as u32, y)));
    }
    all.sort_unstable_by_key(|o| (o.0, o.1));
    let mut obs: Vec<(u32, u32, [f64; 3])> = Vec::with_capacity(all.len());
    let mut n_cells = 0u32;
    let mut i = 0;
    while i < all.len() {
        let j = i + all[i..].iter().take_while(|o| o.0 == all[i].0).count();
        if j - i >= 2 {
            obs.extend(all[i..j].iter().map(|o| (n_cells, o.1, o.2)));
            n_cells += 1;
        }
        i = j;
    }
    drop(all);
    let mut out = vec![[1.0f32; 3]; n_views];
    // The channels are independent: solved side by side (the same result on any thread count).
    let solved: Vec<Vec<Option<f64>>> =
        (0..3).into_par_iter().map(|ch| solve(&obs, n_cells as usize, n_views, ch)).collect();
    for (ch, b) in solved.into_iter().enumerate() {
        for (v, bv) in b.into_iter().enumerate() {
            if let Some(bv) = bv {
                out[v][ch] = (-bv).exp() as f32;
            }
        }
    }
    out
}

/// The views' log gains b of channel `ch` (None for a view with no observation), median 0.
fn solve(obs: &[(u32, u32, [f64; 3])], n_cells: usize, n_views: usize, ch: usize) -> Vec<Option<f64>> {
    let mut b = vec![0.0f64; n_views];
    let mut a = vec![0.0f64; n_cells];
    let mut w = vec![1.0f64; obs.len()];
    let mut seen = vec![false; n_views];
    for o in obs {
        seen[o.1 as usize] = true;
    }
    for round in 0..ROUNDS {
        // Cells from the views, then views from the cells.
        a = means(obs, &w, n_cells, |o| (o.0 as usize, o.2[ch] - b[o.1 as usize]));
        b = means(obs, &w, n_views, |o| (o.1 as usize, o.2[ch] - a[o.0 as usize]));
        // Anchored to the median view.
        let mut bs: Vec<f64> = b.iter().zip(&seen).filter(|(_, s)| **s).map(|(b, _)| *b).collect();
        if bs.is_empty() {
            break;
        }
        bs.sort_by(f64::total_cmp);
        let m = bs[bs.len() / 2];
        b.iter_mut().for_each(|x| *x -= m);
        a.iter_mut().for_each(|x| *x += m);
        if round + 1 < ROUNDS {
            let r: Vec<f64> = obs.iter().map(|o| o.2[ch] - a[o.0 as usize] - b[o.1 as usize]).collect();
            let mut abs: Vec<f64> = r.iter().map(|x| x.abs()).collect();
            let mid = abs.len() / 2;
            let (_, med, _) = abs.select_nth_unstable_by(mid, f64::total_cmp);
            // Cauchy weights at 2.385 × the robust scale: 95 % efficiency on Gaussian noise.
            let c = 2.385 * (1.4826 * *med).max(MIN_SCALE);
            w.iter_mut().zip(&r).for_each(|(w, r)| *w = 1.0 / (1.0 + (r / c) * (r / c)));
        }
    }
    b.into_iter().zip(seen).map(|(b, s)| s.then_some(b)).collect()
}

/// Per group of `n`, the weighted mean of the values `at(o)` gives: (group, value); 0 for a group
/// without weight.
fn means(
    obs: &[(u32, u32, [f64; 3])],
    w: &[f64],
    n: usize,
    at: impl Fn(&(u32, u32, [f64; 3])) -> (usize, f64),
) -> Vec<f64> {
    let mut sum = vec![(0.0f64, 0.0f64); n];
    for (o, wi) in obs.iter().zip(w) {
        let (g, y) = at(o);
        sum[g].0 += wi * y;
        sum[g].1 += wi;
    }
    sum.into_iter().map(|(s, w)| if w > 0.0 { s / w } else { 0.0 }).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Observations of `views` views of `cells` cells with true log gains `b` and colours that
    /// vary by cell, plus outliers where `bad(v, c)`.
    fn synthetic(b: &[f64], cells: u32, bad: impl Fn(u32, u32) -> bool) -> Vec<(u32, u32, [f64; 3])> {
        let mut obs = Vec::new();
        for c in 0..cells {
            let a = -1.5 + (c as f64 * 0.618).fract() * 1.2;
            for (v, bv) in b.iter().enumerate() {
                if (c + v as u32) % 3 == 0 {
                    continue; // not every view sees every cell
                }
                let y = a + bv + if bad(v as u32, c) { 0.8 } else { 0.0 };
                obs.push((c, v as u32, [y, y + 0.1, y - 0.1]));
            }
        }
        obs
    }

    #[test]
    fn exact_data_gives_the_gains_relative_to_the_median_view() {
        let b = [0.3, -0.2, 0.0, 0.5, -0.4];
        let obs = synthetic(&b, 200, |_, _| false);
        let got = solve(&obs, 200, b.len(), 1);
        for (g, want) in got.iter().zip(&b) {
            assert!((g.unwrap() - want).abs() < 1e-6, "{got:?}");
        }
    }

    #[test]
    fn highlights_seen_by_a_few_views_do_not_move_the_gains() {
        let b = [0.1, -0.3, 0.0, 0.2, -0.1];
        // A fifth of the cells are 0.8 brighter in two neighbouring views (a highlight).
        let obs = synthetic(&b, 500, |v, c| c % 5 == 0 && (v == 2 || v == 3));
        let got = solve(&obs, 500, b.len(), 0);
        for (g, want) in got.iter().zip(&b) {
            assert!((g.unwrap() - want).abs() < 0.01, "{got:?}");
        }
    }

    /// Per view, its usable cells of a capture of `views` views with log gains `b(v)` and noise.
    fn cells_of(views: usize, cells: u64, b: impl Fn(usize) -> f64) -> Vec<Vec<(u64, [f64; 3])>> {
        (0..views)
            .map(|v| {
                (0..cells)
                    .filter(|c| (c + v as u64) % 4 != 0)
                    .map(|c| {
                        let noise = ((c * 31 + v as u64 * 17) as f64 * 0.618).fract() * 0.02 - 0.01;
                        let a = -1.5 + (c as f64 * 0.377).fract();
                        (c * 16 + 3, [a + b(v) + noise, a + b(v) * 0.5 + noise, a - b(v) + noise])
                    })
                    .collect()
            })
            .collect()
    }

    #[test]
    fn a_sample_of_the_cells_gives_the_gains_whatever_the_order_of_the_views() {
        let b = |v: usize| ((v as f64 * 0.71).fract() - 0.5) * 0.8;
        let all = cells_of(30, 4000, b);
        let total: usize = all.iter().map(Vec::len).sum();
        let mut whole = Overlaps::with_limit(30, usize::MAX);
        let mut sampled = Overlaps::with_limit(30, total / 5);
        let mut reversed = Overlaps::with_limit(30, total / 5);
        for (v, c) in all.iter().enumerate() {
            whole.add(v, c.clone());
            sampled.add(v, c.clone());
        }
        for (v, c) in all.iter().enumerate().rev() {
            reversed.add(v, c.clone());
        }
        // Halved until it fits: an eighth of the cells (at most a fifth of the observations).
        assert_eq!((whole.share(), sampled.share(), reversed.share()), (1.0, 0.125, 0.125));
        assert!(sampled.held <= total / 5 && sampled.held > total / 16, "{} of {total}", sampled.held);
        let (g_whole, g_sampled) = (whole.gains(), sampled.gains());
        assert_eq!(g_sampled, reversed.gains());
        for (w, s) in g_whole.iter().zip(&g_sampled) {
            for c in 0..3 {
                assert!((w[c] / s[c] - 1.0).abs() < 2e-3, "{g_whole:?} {g_sampled:?}");
            }
        }
    }

    #[test]
    fn a_view_without_overlaps_has_no_estimate() {
        let obs = vec![(0, 0, [0.1; 3]), (0, 1, [0.2; 3])];
        assert_eq!(solve(&obs, 1, 3, 0)[2], None);
    }
}
