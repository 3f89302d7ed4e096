//! What a model's build and its next view will take (see [`crate::memory`]), estimated from the
//! views' caches before anything big is allocated: the views' cell lists, the sums, the gap-filled
//! independent layers and the dependent arrays, as upper bounds from cell counts.

use super::{Model, read};
use crate::directions::hemisphere;
use crate::memory::{Estimate, human};
use crate::pyramid::{dependent_bytes_per_cell, fill};
use rayon::prelude::*;

/// Bytes of one entry of a view's cell lists, and of one summed cell.
const ENTRY: u64 = 24;
const SUMMED: u64 = 40;
/// Stored independent cell (key, RGB, weight, provenance) and what incremental refills keep of it.
const STORED: u64 = 25 + 21;

/// Per view: cells seen per layer by its independent and its dependent contributions, the layer-0
/// cells it sees, and whether it is dependent.
struct Counts {
    independent: Vec<u64>,
    dependent: Vec<u64>,
    base: Vec<u32>,
    is_dependent: bool,
    /// Its independent lists are made for each build and dropped (a photo, or a released view).
    streamed: bool,
}

impl Model {
    /// Bytes the views and their cached contributions hold now.
    pub fn resident_bytes(&self) -> Result<u64, crate::Error> {
        let mut views = 0u64;
        for mv in &self.views {
            views += read(&mv.view)?.bytes() as u64;
        }
        Ok(views + self.cache_bytes() as u64 + self.pyramid.as_ref().map_or(0, |p| p.bytes() as u64))
    }

    /// The peak a build from the current views would reach: (estimate, of it the bytes not yet
    /// allocated). `stale` are the views whose contributions it computes.
    pub(super) fn build_estimate(
        &self,
        stale: &[usize],
        dependent_fresh: bool,
    ) -> Result<(Estimate, u64), crate::Error> {
        let surface = &self.surface;
        let layers = surface.layers();
        let lod = self.lod();
        let top = self.dependent_top();
        let n = self.hemisphere()?;
        let mut e = Estimate::default();
        let mut views_bytes = 0u64;
        for mv in &self.views {
            views_bytes += read(&mv.view)?.bytes() as u64;
        }
        e.add("views' caches", views_bytes);
        let kept: u64 = self
            .views
            .iter()
            .enumerate()
            .filter(|(i, _)| !stale.contains(i))
            .filter_map(|(_, mv)| self.cache.get(&mv.id))
            .map(|c| c.parts.bytes() as u64)
            .sum();
        e.add("views' cell lists (kept)", kept);
        // Per view: cells seen per layer for its independent and dependent shares.
        let per_view: Vec<Counts> = self
            .views
            .par_iter()
            .map(|mv| {
                let v = read(&mv.view)?;
                let count = |shares: Vec<(u32, f32)>| -> Vec<u64> {
                    let mut c = vec![0u64; layers as usize + 1];
                    for (k, _) in shares {
                        c[k as usize] += v.cells_at(k) as u64;
                    }
                    c
                };
                let kind = v.kind();
                let ind = if kind.independent() { count(fill::independent_shares(&v, lod)) } else { Vec::new() };
                let dep = if kind.dependent() { count(fill::shares(&v, 0.0, top)) } else { Vec::new() };
                let streamed = mv.streams(&v);
                Ok(Counts {
                    independent: ind,
                    dependent: dep,
                    base: v.base_cells(),
                    is_dependent: kind.dependent(),
                    streamed,
                })
            })
            .collect::<Result<_, crate::Error>>()?;
        // New: the stale views' lists; photos' independent lists are made for the build and, in a
        // model of photos alone, stream through it one view at a time.
        let repaintable = per_view.iter().any(|c| !c.is_dependent && !c.streamed);
        let mut new_lists = 0u64;
        let mut one_photo = 0u64;
        for (i, c) in per_view.iter().enumerate() {
            let photo = c.streamed && !c.independent.is_empty();
            let own = c.dependent.iter().sum::<u64>() + if photo { 0 } else { c.independent.iter().sum::<u64>() };
            if stale.contains(&i) {
                new_lists += own * ENTRY;
            }
            if photo {
                if repaintable {
                    new_lists += c.independent.iter().sum::<u64>() * ENTRY;
                } else {
                    // Added straight into the dense buffers: no lists (a chunk's cut list at most).
                    one_photo = one_photo.max(c.independent.iter().max().copied().unwrap_or(0) / 64);
                }
            }
        }
        new_lists += one_photo;
        e.add("views' cell lists (new)", new_lists);
        // Cells of each layer inside the layer-0 cells the views see: a bound on any layer's size.
        let mut seen = vec![false; surface.num_base_cells()];
        let mut seen_dep = vec![false; surface.num_base_cells()];
        for v in &per_view {
            for &c in &v.base {
                seen[c as usize] = true;
                if v.is_dependent {
                    seen_dep[c as usize] = true;
                }
            }
        }
        let within = |flags: &[bool], k: u32| flags.iter().filter(|&&b| b).count() as u64 * (1u64 << (2 * k));
        let total_at = |dependent: bool, k: usize| -> u64 {
            let at = |c: &Counts| if dependent { &c.dependent } else { &c.independent }.get(k).copied().unwrap_or(0);
            per_view.iter().map(at).sum()
        };
        // Independent: the sums (a model of photos alone: a dense f32 buffer over the seen layer-0
        // cells for each layer the photos fill), then the stored layers after flood fill and
        // filtering.
        let (mut sums, mut stored, mut above) = (0u64, 0u64, 0u64);
        for k in (0..=layers).rev() {
            let cap = within(&seen, k);
            let summed = total_at(false, k as usize).min(cap);
            sums = if repaintable { sums + summed * SUMMED } else { sums + if summed > 0 { cap * 16 } else { 0 } };
            let flood = if k == layers { (3 * summed).min(cap) } else { summed };
            let s = (summed + flood + above).min(cap);
            stored += s * STORED;
            above = s;
        }
        e.add("independent sums", sums);
        e.add("independent layers", stored);
        if dependent_fresh {
            // Stored elements: the share of the n × n square the views' directions cover; flood
            // fill and filtering may double a layer, and joining its parts holds it twice for a
            // moment.
            let mut cameras = Vec::new();
            for mv in &self.views {
                let v = read(&mv.view)?;
                if v.kind().dependent() {
                    cameras.push(*v.camera());
                }
            }
            let share = super::layers::covered_share(surface, &cameras);
            let per_cell = dependent_bytes_per_cell(n) as u64 + ((n * n) as f64 * share) as u64 * 8;
            let (mut dep, mut largest) = (0u64, 0u64);
            for k in 0..=top.min(layers) {
                let cells = (2 * total_at(true, k as usize)).min(within(&seen_dep, k));
                dep += cells * per_cell;
                largest = largest.max(cells * per_cell);
            }
            e.add("hemisphere arrays", dep + largest);
        }
        let new = e.total() - views_bytes - kept;
        Ok((e, new))
    }

    /// What lowers a build's memory, for its refusal.
    pub(super) fn lowering_advice(&self, e: &Estimate) -> String {
        let biggest = e.items.iter().max_by_key(|i| i.1).map(|i| i.0.as_str()).unwrap_or("");
        let l = self.surface.layers();
        let top = self.dependent_top();
        let n = self.hemisphere().unwrap_or(hemisphere::DEFAULT_SIZE);
        let general = format!(
            "fewer layers (now {l}; each layer less quarters the finest), a smaller lod_bias (now {}) or \
             supersample (now {}; views' caches grow with its square)",
            self.settings.lod_bias, self.settings.supersample
        );
        match biggest {
            "hemisphere arrays" => format!(
                "lower it with dependent_layers (now {top}; each layer less quarters the arrays), a smaller \
                 hemisphere (now {n}: n² elements per cell), or {general}"
            ),
            _ => format!("lower it with {general}"),
        }
    }

    /// Refuses a view of `width` × `height` pixels whose cache (8 bytes per covered id pixel at
    /// most) and image would not fit next to what the model holds.
    pub fn check_view_memory(&self, width: u32, height: u32, image_bytes_per_pixel: u64) -> Result<(), crate::Error> {
        let s = self.settings.supersample as u64;
        let px = width as u64 * height as u64;
        let mut e = Estimate::default();
        e.add("the model", self.resident_bytes()?);
        let new = px * s * s * 8 + px * (image_bytes_per_pixel + 1); // + its coverage counts
        e.add("the new view", new);
        e.check(
            &format!("adding a {width}×{height} view"),
            new,
            self.settings.memory_limit,
            &format!(
                "lower it with supersample (now {s}: 8 bytes per id pixel, {} for this view) or smaller images",
                human(px * s * s * 8)
            ),
        )
    }
}
