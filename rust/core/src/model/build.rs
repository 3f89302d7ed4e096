//! Building the pyramids from the views (DESIGN.md §4): each view's contributions (its parts) are
//! made once and cached; a build accumulates them into the independent pyramid, splats the
//! dependent views into hemisphere arrays and fills the gaps. Only views that are new or changed
//! are made again; when only images changed, [`super::reimage`] updates the last build instead.

use super::parts::{Cached, Parts};
use super::reimage::{Changes, Signature};
use super::remote::Workers;
use super::{Model, Resolved, read, spacing, write};
use crate::directions::partition::Rule;
use crate::error::Result;
use crate::exposure::{self, Exposure};
use crate::outliers::{self, Outliers};
use crate::pyramid::fill::{self, BaseWeights, IndependentPart};
use crate::pyramid::reimage::update;
use crate::pyramid::splat::{SplatView, Strength, Validity};
use crate::pyramid::{DependentLayer, IndependentLayer, Pyramid, assemble};
use crate::view::{View, ViewKind, map_restored};
use rayon::prelude::*;
use std::sync::Arc;

/// Build stages reported to a progress callback: (stage, done, total).
pub type Progress<'a> = &'a mut dyn FnMut(&str, usize, usize);

/// Where a build's passes over the photos run, and how many photos a task takes.
pub type Remote<'a> = (&'a mut dyn Workers, usize);

impl Model {
    /// Indices of the views whose contributions must be (re)computed: new or re-imaged.
    pub(super) fn stale(&self) -> Result<Vec<usize>> {
        let mut out = Vec::new();
        for (i, mv) in self.views.iter().enumerate() {
            let g = read(&mv.view)?.generation();
            if self.cache.get(&mv.id).is_none_or(|c| c.generation != g) {
                out.push(i);
            }
        }
        Ok(out)
    }

    /// One view's contributions with this model's settings, from its raster; `streamed`: the
    /// view does not keep its raster (its independent parts are then made at each build).
    pub(super) fn parts_of(&self, v: &View, streamed: bool) -> Result<Parts> {
        let lod = self.lod();
        // Dependent views fill the layers of their depth itself (see recon::texture).
        let dependent = |v: &View| fill::dependent_parts(&self.surface, v, 0.0, self.dependent_top());
        Ok(match v.kind() {
            ViewKind::Independent if streamed => Parts::Streamed(None, Vec::new()),
            ViewKind::Independent => {
                let base = BaseWeights::new(&self.surface, v, self.settings.weighting);
                Parts::Independent(fill::independent_parts(v, lod, &base)?)
            }
            ViewKind::Dependent => Parts::Dependent(dependent(v)?),
            // Made when a build needs them (see `build`).
            ViewKind::Both => Parts::Streamed(None, dependent(v)?),
        })
    }

    /// The contributions of the views at `stale` (indices), made again: in parallel over the
    /// views that keep their rasters (each also parallel inside), one at a time over released
    /// ones; the results do not depend on the order they finish in.
    pub(super) fn fresh_parts(&self, stale: &[usize]) -> Result<Vec<(u64, Cached)>> {
        let guards: Vec<_> = stale.iter().map(|&i| read(&self.views[i].view)).collect::<Result<_>>()?;
        let views: Vec<&View> = guards.iter().map(|g| &**g).collect();
        // A streamed independent view has nothing to cache: no raster is needed for it.
        let streams: Vec<bool> = stale.iter().zip(&views).map(|(&i, v)| self.views[i].streams(v)).collect();
        let need: Vec<usize> = (0..views.len()).filter(|&j| !streams[j] || views[j].kind().dependent()).collect();
        let some: Vec<&View> = need.iter().map(|&j| views[j]).collect();
        let made = map_restored(&some, |j, v| self.parts_of(v, streams[need[j]]))?;
        let mut parts: Vec<Option<Parts>> = (0..views.len()).map(|_| None).collect();
        for (j, p) in need.into_iter().zip(made) {
            parts[j] = Some(p);
        }
        Ok(stale
            .iter()
            .zip(&views)
            .zip(parts)
            .map(|((&i, v), p)| {
                let parts = p.unwrap_or(Parts::Streamed(None, Vec::new()));
                (self.views[i].id, Cached { generation: v.generation(), parts })
            })
            .collect())
    }

    /// Makes again the independent parts of photos (kind `Both`) that the last build dropped.
    pub(super) fn restore_photo_parts(&mut self) -> Result<()> {
        let missing: Vec<usize> = (0..self.views.len())
            .filter(|&i| matches!(self.cache.get(&self.views[i].id).map(|c| &c.parts), Some(Parts::Streamed(None, _))))
            .collect();
        let lod = self.lod();
        let guards: Vec<_> = missing.iter().map(|&i| read(&self.views[i].view)).collect::<Result<_>>()?;
        let views: Vec<&View> = guards.iter().map(|g| &**g).collect();
        let parts = map_restored(&views, |_, v| {
            let base = BaseWeights::new(&self.surface, v, self.settings.weighting);
            fill::independent_parts(v, lod, &base)
        })?;
        drop(guards);
        let made: Vec<(u64, Vec<IndependentPart>)> = missing.iter().map(|&i| self.views[i].id).zip(parts).collect();
        for (id, p) in made {
            if let Some(Cached { parts: Parts::Streamed(slot, _), .. }) = self.cache.get_mut(&id) {
                *slot = Some(p);
            }
        }
        Ok(())
    }

    /// When views were added, removed or re-imaged since the last build: with
    /// `exposure="auto"`, every view's gain from the views' overlaps ([`exposure::gains`]); then
    /// with `outliers="reject"`, every view's trust map from its neighbours' agreement
    /// ([`outliers::trust`], with the gains). A view whose gain or trust changed is redone by
    /// this build.
    fn calibrate(&mut self, progress: Progress<'_>, mut workers: Option<Remote<'_>>) -> Result<()> {
        let (exposure, outliers) = (self.settings.exposure, self.settings.outliers);
        let ids: Vec<u64> = self.views.iter().map(|v| v.id).collect();
        if (exposure == Exposure::Off && outliers == Outliers::Keep)
            || (ids == self.reimage.built_views && self.stale()?.is_empty())
        {
            return Ok(());
        }
        if exposure == Exposure::Auto {
            progress("exposure", 0, 1);
            let gains = {
                let guards: Vec<_> = self.views.iter().map(|mv| read(&mv.view)).collect::<Result<_>>()?;
                let views: Vec<&View> = guards.iter().map(|g| &**g).collect();
                let k = exposure::layer(&views, self.surface.layers());
                match workers.as_mut() {
                    None => exposure::gains(&views, k)?,
                    Some((w, per)) => self.remote_cells(&mut **w, k, *per)?.gains(),
                }
            };
            for (mv, g) in self.views.iter().zip(gains) {
                write(&mv.view)?.set_gain(g)?;
            }
        }
        if outliers == Outliers::Reject {
            progress("outliers", 0, 1);
            let (rejected, maps) = {
                let guards: Vec<_> = self.views.iter().map(|mv| read(&mv.view)).collect::<Result<_>>()?;
                let views: Vec<&View> = guards.iter().map(|g| &**g).collect();
                let k = outliers::layer(&views, self.surface.layers());
                let rejected = match workers.as_mut() {
                    None => outliers::trust(&self.surface, &views, k)?,
                    Some((w, per)) => {
                        let base = self.surface.num_base_cells() as u32;
                        let mut bands = outliers::Bands::new(&views, k, base, outliers::BAND_BYTES)?;
                        self.remote_observations(&mut **w, k, *per, &mut bands)?;
                        bands.consensus()?
                    }
                };
                // The maps of the views that keep their rasters, in parallel; released ones make
                // theirs when a build restores them.
                let maps: Vec<Option<Vec<u8>>> = views
                    .par_iter()
                    .zip(&rejected)
                    .map(|(v, r)| v.keeps_raster().then(|| v.trust_map(r.as_ref())).transpose())
                    .collect::<Result<_>>()?;
                (rejected, maps)
            };
            for ((mv, r), map) in self.views.iter().zip(rejected).zip(maps) {
                write(&mv.view)?.set_rejected(r, map)?;
            }
        }
        Ok(())
    }

    /// Builds (or updates) the pyramids.
    pub fn build(&mut self, progress: Progress<'_>) -> Result<Arc<Pyramid>> {
        self.build_on(None, progress)
    }

    /// [`Model::build`], its passes over the photos run by `workers` in groups of a given
    /// number of photos ([`super::remote`]); then every view must be a released photo.
    pub fn build_on(&mut self, mut workers: Option<Remote<'_>>, progress: Progress<'_>) -> Result<Arc<Pyramid>> {
        if let Some(p) = self.loaded_pyramid() {
            return Ok(p); // a loaded model is built and has nothing to rebuild from
        }
        if workers.is_some() {
            self.check_remote()?;
        }
        self.calibrate(progress, workers.as_mut().map(|(w, n)| (&mut **w as &mut dyn Workers, *n)))?;
        // Valid only for a re-image of its view alone (put back where nothing changed).
        let terms = self.reimage.terms.take();
        let surface = self.surface.clone();
        let (n, layers) = (self.hemisphere()?, surface.layers());
        let extremes = self.resolve_extremes()?;
        let total = self.views.len();
        let ids: Vec<u64> = self.views.iter().map(|v| v.id).collect();
        let stale = self.stale()?;
        let signature = self.dependent_signature(&extremes)?;
        progress("views", total - stale.len(), total);
        if let Some(p) = self.pyramid.as_ref().filter(|_| {
            ids == self.reimage.built_views && stale.is_empty() && signature == self.reimage.built_dependent
        }) {
            self.reimage.terms = terms;
            progress("done", 1, 1);
            return Ok(p.clone()); // nothing changed since the last build
        }
        let changes = Changes { stale: &stale, extremes: &extremes, signature: &signature };
        // Re-imaging in place is for views that keep their rasters; a build on workers has none.
        let reimaged = if workers.is_none() { self.reimage(changes, terms)? } else { None };
        if let Some(p) = reimaged {
            progress("views", total, total);
            progress("done", 1, 1);
            return Ok(p);
        }
        // The dependent pyramid depends on the dependent views alone (see splat). (Taken after
        // the in-place updates, which must own it.)
        let kept_dependent = self.pyramid.as_ref().map(|p| p.dependent.clone());
        // A failed repaint leaves the views it could not finish stale.
        let stale = self.stale()?;
        let dependent_fresh = kept_dependent.is_none() || signature != self.reimage.built_dependent;
        let (estimate, new) = self.build_estimate(&stale, dependent_fresh)?;
        // Kept before the check, so a refused build can be looked into (`last_estimate`).
        let advice = self.lowering_advice(&estimate);
        self.estimate = estimate;
        self.estimate.check("this build", new, self.settings.memory_limit, &advice)?;
        // In-place repaints of independent views need the sums and every view's parts; a model
        // without such views (a capture of photos) keeps neither: its photos stream through
        // the accumulation one at a time, their independent parts made for it and dropped.
        let mut repaintable = false;
        for mv in &self.views {
            let v = read(&mv.view)?;
            repaintable |= v.kind() == ViewKind::Independent && !mv.streams(&v);
        }
        // There, photos that released their rasters get their new parts in the accumulation's
        // own pass over them: one raster per photo, not two.
        let mut deferred = Vec::new();
        for &i in stale.iter().filter(|_| !repaintable) {
            let v = read(&self.views[i].view)?;
            // On workers, dependent-only photos too: no photo is rasterised here.
            let remote = workers.is_some() && v.kind() == ViewKind::Dependent;
            if (v.kind() == ViewKind::Both || remote) && !v.keeps_raster() {
                deferred.push(i);
            }
        }
        let now: Vec<usize> = stale.iter().copied().filter(|i| !deferred.contains(i)).collect();
        let fresh = self.fresh_parts(&now)?;
        progress("views", total, total);
        self.cache.extend(fresh);
        progress("independent", 0, 1);
        let unseen = self.settings.unseen_color;
        self.pyramid = None;
        self.reimage.slots.clear();
        // A build on workers makes the coverage pyramid's sums in the same pass (none of its
        // photos is rasterised here, also not to save it).
        let mut coverage_sums = None;
        let summed: Vec<IndependentLayer> = if repaintable {
            self.restore_photo_parts()?;
            let ind_parts: Vec<&[IndependentPart]> =
                self.views.iter().filter_map(|mv| self.cache[&mv.id].parts.independent()).collect();
            self.reimage.sums = fill::accumulate_independent(&ind_parts, layers);
            self.reimage.sums.iter().map(fill::Sums::to_layer).collect()
        } else {
            self.reimage.sums = Vec::new();
            let mut members = Vec::new();
            for (i, mv) in self.views.iter().enumerate() {
                let v = read(&mv.view)?;
                if mv.streams(&v) {
                    members.push(i);
                }
            }
            if let Some((w, per)) = workers.as_mut() {
                let wants: Vec<bool> = (0..self.views.len()).map(|i| deferred.contains(&i)).collect();
                let (sums, coverage, made) = self.remote_sums(&mut **w, *per, &wants)?;
                progress("independent", members.len(), members.len());
                self.cache.extend(made);
                coverage_sums = Some(coverage);
                sums.into_layers()
            } else {
                let guards: Vec<_> = members.iter().map(|&i| read(&self.views[i].view)).collect::<Result<_>>()?;
                let views: Vec<&View> = guards.iter().map(|g| &**g).collect();
                let base: Vec<BaseWeights> =
                    views.par_iter().map(|v| BaseWeights::new(&surface, v, self.settings.weighting)).collect();
                let mut made = Vec::with_capacity(deferred.len());
                let summed = fill::accumulate_streamed(
                    &views,
                    &base,
                    None,
                    self.lod(),
                    layers,
                    surface.num_base_cells(),
                    |j, v| {
                        if deferred.contains(&members[j]) {
                            let parts = self.parts_of(v, true)?;
                            made.push((self.views[members[j]].id, Cached { generation: v.generation(), parts }));
                        }
                        // Per photo: streamed ones are decoded and rasterised again here.
                        progress("independent", j + 1, members.len());
                        Ok(())
                    },
                )?;
                drop(guards);
                self.cache.extend(made);
                summed.into_layers()
            }
        };
        for c in self.cache.values_mut() {
            if let Parts::Streamed(p, _) = &mut c.parts {
                *p = None;
            }
        }
        let independent = assemble::fill_gaps(&surface, summed, !repaintable);
        self.reimage.refill =
            if repaintable { update::Refill::prepare(&surface, &independent) } else { Default::default() };
        progress("dependent", 0, 1);
        let dependent = match kept_dependent.filter(|_| signature == self.reimage.built_dependent) {
            Some(d) => d,
            None => self.dependent_pyramid(&extremes)?,
        };
        progress("done", 1, 1);
        self.reimage.built_views = ids;
        self.reimage.built_dependent = signature;
        let dependent_top = self.dependent_top();
        let pyr = Arc::new(Pyramid { hemisphere: n, unseen_color: unseen, independent, dependent, dependent_top });
        self.set_pyramid(Some(pyr.clone()));
        if let Some(c) = coverage_sums {
            let coverage = super::render::coverage_pyramid(&surface, c, n, unseen);
            self.render.preset_coverage(Arc::new(coverage), surface.layers());
        }
        Ok(pyr)
    }

    /// The dependent views as the splat needs them, with their ids.
    pub(super) fn splat_views<'a>(&'a self, extremes: &'a [Option<Resolved>]) -> Result<Vec<(u64, SplatView<'a>)>> {
        let mut views = Vec::new();
        for (mv, ext) in self.views.iter().zip(extremes) {
            let (Some(ext), Some(parts)) = (ext, self.cache[&mv.id].parts.dependent()) else { continue };
            let validity = match ext {
                Resolved::Whole => Validity::Whole,
                Resolved::Partition => Validity::Partition,
                Resolved::Polygon(p) => Validity::Polygon(p, &mv.fade),
            };
            views.push((mv.id, SplatView { eye: read(&mv.view)?.camera().position(), validity, parts }));
        }
        Ok(views)
    }

    /// The splat's rules: strength, the partition's reach (infinite for a model of one such
    /// view, which then covers the hemisphere), its rule.
    pub(super) fn splat_rules(&self) -> Result<(Strength, f32, Rule)> {
        let eyes = self.partition_eyes()?;
        let reach = if eyes.len() < 2 { f32::INFINITY } else { spacing(&eyes, self.render.centre().as_dvec3()) };
        Ok((self.settings.dependent_strength, reach, self.settings.partition))
    }

    /// The dependent pyramid splatted from the dependent views' cached parts.
    pub(super) fn dependent_pyramid(&self, extremes: &[Option<Resolved>]) -> Result<Arc<Vec<DependentLayer>>> {
        let views: Vec<SplatView<'_>> = self.splat_views(extremes)?.into_iter().map(|(_, v)| v).collect();
        let (n, top) = (self.hemisphere()?, self.dependent_top());
        Ok(Arc::new(assemble::build_dependent(&self.surface, &views, n, top, self.splat_rules()?)))
    }

    /// What the dependent pyramid is made of: each dependent view's id, generation, validity
    /// and fade curve.
    pub(super) fn dependent_signature(&self, extremes: &[Option<Resolved>]) -> Result<Vec<Signature>> {
        let mut out = Vec::new();
        for (mv, ext) in self.views.iter().zip(extremes) {
            if let Some(ext) = ext {
                out.push((mv.id, read(&mv.view)?.generation(), ext.clone(), mv.fade.clone()));
            }
        }
        Ok(out)
    }
}
