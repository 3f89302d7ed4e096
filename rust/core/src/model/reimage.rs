//! Re-imaging views in place (painting): when only views' images changed since the last build,
//! the built pyramid is updated for their cells alone rather than built again — independent
//! views by repainting their cells and what depends on them, dependent views by re-splatting
//! theirs, replaying the terms recorded at their first re-image. The result equals a build from
//! scratch bit for bit (ARCHITECTURE.md, "Invariants"). The pyramid code is
//! [`crate::pyramid::reimage`]; here is the state it needs between builds and when it applies.

use super::parts::{Cached, Parts};
use super::{Model, Resolved, read};
use crate::directions::fade::FadeCurve;
use crate::error::Result;
use crate::pyramid::fill::{self, BaseWeights};
use crate::pyramid::reimage::terms::ViewTerms;
use crate::pyramid::reimage::{repaint, resplat, update};
use crate::pyramid::splat::SplatView;
use crate::pyramid::{DependentLayer, Pyramid};
use crate::view::ViewKind;
use std::collections::HashMap;
use std::sync::Arc;

/// What a dependent view of a build was: its id, generation, validity and fade curve.
pub(super) type Signature = (u64, u64, Resolved, FadeCurve);

/// What changed since the last build, as `build` finds it.
#[derive(Clone, Copy)]
pub(super) struct Changes<'a> {
    /// Indices of the views that are new or whose images changed.
    pub(super) stale: &'a [usize],
    /// Where each view is valid now.
    pub(super) extremes: &'a [Option<Resolved>],
    /// The dependent views now.
    pub(super) signature: &'a [Signature],
}

/// What the last build leaves for re-imaging, reset by every full build.
#[derive(Default)]
pub(super) struct Reimage {
    /// The independent views' summed contributions and the view ids of the last build.
    pub(super) sums: Vec<fill::Sums>,
    pub(super) built_views: Vec<u64>,
    /// The dependent views of the last build.
    pub(super) built_dependent: Vec<Signature>,
    /// What each flood and filtered cell is computed from, for incremental refills.
    pub(super) refill: update::Refill,
    /// Where re-imaged views' part entries sit in the sums and layers (found on a view's first
    /// re-image, dropped at every full build, which may change both key sets).
    pub(super) slots: HashMap<u64, repaint::Slots>,
    /// The terms of the dependent view re-imaged last (its id), recorded at its first re-image
    /// and replayed at the next ones; dropped at any other build.
    pub(super) terms: Option<(u64, ViewTerms)>,
}

impl Model {
    /// Updates the last build in place when only views' images changed: `None` where that does
    /// not apply and the caller must build. `terms` are the re-imaged view's
    /// recorded terms, if any.
    pub(super) fn reimage(
        &mut self,
        changes: Changes<'_>,
        terms: Option<(u64, ViewTerms)>,
    ) -> Result<Option<Arc<Pyramid>>> {
        let Changes { stale, signature, .. } = changes;
        let ids: Vec<u64> = self.views.iter().map(|v| v.id).collect();
        if self.pyramid.is_none() || ids != self.reimage.built_views {
            return Ok(None);
        }
        if signature_kept(&self.reimage.built_dependent, signature) {
            if let Some(p) = self.repaint(stale)? {
                return Ok(Some(p));
            }
        }
        if self.pyramid.is_none() {
            return Ok(None); // a repaint that could not finish took it
        }
        self.resplat(changes, terms)
    }

    /// Re-splats the cells of the views `stale` (ids) in `layers`, the last build's dependent
    /// pyramid, and what depends on them ([`resplat::resplat`]); `false` where that cannot be
    /// done (the caller builds them again). One view re-imaged replays `terms` (its terms,
    /// recorded against `layers`) or, without them, records its terms where memory allows;
    /// they are kept for its next re-image.
    pub(super) fn resplat_in_place(
        &mut self,
        layers: &mut [DependentLayer],
        extremes: &[Option<Resolved>],
        stale: &[u64],
        terms: Option<(u64, ViewTerms)>,
    ) -> Result<bool> {
        if layers.first().is_none_or(|l| l.n != self.hemisphere().unwrap_or(0)) {
            return Ok(false);
        }
        let rules = self.splat_rules()?;
        let top = self.dependent_top();
        let views = self.splat_views(extremes)?;
        let at: Vec<usize> =
            views.iter().enumerate().filter(|(_, (id, _))| stale.contains(id)).map(|(i, _)| i).collect();
        let views: Vec<SplatView<'_>> = views.into_iter().map(|(_, v)| v).collect();
        let kept = terms.filter(|(id, _)| stale == [*id]);
        let (done, terms) = match kept {
            Some((id, t)) => {
                let done =
                    resplat::resplat(&self.surface, layers, &views, &at, top, rules, &mut resplat::Terms::Apply(&t));
                (done, Some((id, t)))
            }
            None if at.len() == 1 && self.terms_fit(layers, &views, at[0])? => {
                let mut t = ViewTerms::default();
                let done = resplat::resplat(
                    &self.surface,
                    layers,
                    &views,
                    &at,
                    top,
                    rules,
                    &mut resplat::Terms::Record(&mut t),
                );
                (done, Some((stale[0], t)))
            }
            None => (resplat::resplat(&self.surface, layers, &views, &at, top, rules, &mut resplat::Terms::None), None),
        };
        self.reimage.terms = terms.filter(|_| done);
        Ok(done)
    }

    /// Whether recording the terms of view `v` (an index into `views`) fits in memory.
    pub(super) fn terms_fit(&self, layers: &[DependentLayer], views: &[SplatView<'_>], v: usize) -> Result<bool> {
        let need: u64 =
            views[v].parts.iter().filter_map(|p| layers.get(p.layer as usize).map(|l| ViewTerms::estimate(l, p))).sum();
        let mut e = crate::memory::Estimate::default();
        e.add("the model", self.resident_bytes()?);
        e.add("the re-imaged view's terms", need);
        Ok(e.check("recording the terms", need, self.settings.memory_limit, "").is_ok())
    }

    /// Updates the built pyramid when only the images of dependent views changed (the views
    /// of the last build, `stale` among them, with the same validity): their parts are made
    /// again and the dependent pyramid re-splatted from every view's cached lists, as a build
    /// from scratch would; the independent pyramid, which they do not feed, is kept. `None`
    /// where that does not apply (a stale view that feeds the independent pyramid too).
    pub(super) fn resplat(
        &mut self,
        changes: Changes<'_>,
        terms: Option<(u64, ViewTerms)>,
    ) -> Result<Option<Arc<Pyramid>>> {
        let Changes { stale, extremes, signature } = changes;
        let same_validity = signature.len() == self.reimage.built_dependent.len()
            && signature.iter().zip(&self.reimage.built_dependent).all(|(a, b)| a.0 == b.0 && a.2 == b.2 && a.3 == b.3);
        if !same_validity || stale.is_empty() {
            return Ok(None);
        }
        for &i in stale {
            let mv = &self.views[i];
            if read(&mv.view)?.kind() != ViewKind::Dependent
                || !self.cache.get(&mv.id).is_some_and(|c| matches!(c.parts, Parts::Dependent(_)))
            {
                return Ok(None);
            }
        }
        let Some(prev) = self.pyramid.take() else { return Ok(None) };
        self.render.invalidate();
        let fresh = self.fresh_parts(stale)?;
        // The same cells as before (a mask that moved to or from zero changes them)?
        let same_cells = fresh.iter().all(|(id, c)| {
            let (Some(new), Some(old)) = (c.parts.dependent(), self.cache.get(id).and_then(|o| o.parts.dependent()))
            else {
                return false;
            };
            new.len() == old.len()
                && new.iter().zip(old).all(|(a, b)| {
                    a.layer == b.layer
                        && a.entries.len() == b.entries.len()
                        && a.entries.iter().zip(&b.entries).all(|(x, y)| x.0 == y.0)
                })
        });
        let stale_ids: Vec<u64> = fresh.iter().map(|(id, _)| *id).collect();
        self.cache.extend(fresh);
        let (independent, kept) = match Arc::try_unwrap(prev) {
            Ok(p) => (p.independent, p.dependent),
            Err(p) => (p.independent.clone(), p.dependent.clone()),
        };
        let dependent = if same_cells {
            let mut layers = Arc::try_unwrap(kept).unwrap_or_else(|a| (*a).clone());
            if self.resplat_in_place(&mut layers, extremes, &stale_ids, terms)? {
                Arc::new(layers)
            } else {
                self.dependent_pyramid(extremes)?
            }
        } else {
            self.dependent_pyramid(extremes)?
        };
        let pyr = Arc::new(Pyramid {
            hemisphere: self.hemisphere()?,
            unseen_color: self.settings.unseen_color,
            independent,
            dependent,
            dependent_top: self.dependent_top(),
        });
        self.reimage.built_dependent = signature.to_vec();
        self.set_pyramid(Some(pyr.clone()));
        Ok(Some(pyr))
    }

    /// Updates the built pyramid in place when only the images of independent views changed
    /// (the views of the last build, `stale` among them): their cells' colours, then what
    /// depends on those. `None` where that cannot be done; the caller then builds from scratch,
    /// and a view this left half updated is still stale (its cache keeps the old generation).
    pub(super) fn repaint(&mut self, stale: &[usize]) -> Result<Option<Arc<Pyramid>>> {
        for &i in stale {
            let mv = &self.views[i];
            let cached = self.cache.get(&mv.id);
            if read(&mv.view)?.kind() != ViewKind::Independent
                || !cached.is_some_and(|c| matches!(c.parts, Parts::Independent(_)))
            {
                return Ok(None);
            }
        }
        let Some(prev) = self.pyramid.take() else { return Ok(None) };
        let (hemisphere, unseen_color, dependent, dependent_top) =
            (prev.hemisphere, prev.unseen_color, prev.dependent.clone(), prev.dependent_top);
        let mut independent = Arc::try_unwrap(prev).map(|p| p.independent).unwrap_or_else(|p| p.independent.clone());
        if !self.reimage.refill.fits(&independent) {
            self.reimage.refill = update::Refill::prepare(&self.surface, &independent);
        }
        let mut changed = vec![0usize; independent.len()];
        let lod = self.lod();
        for &i in stale {
            let mv = &self.views[i];
            let v = read(&mv.view)?;
            let base = BaseWeights::new(&self.surface, &v, self.settings.weighting);
            let Some(Cached { parts: Parts::Independent(part), generation, .. }) = self.cache.get_mut(&mv.id) else {
                return Ok(None);
            };
            let slots = match self.reimage.slots.entry(mv.id) {
                std::collections::hash_map::Entry::Occupied(e) => e.into_mut(),
                std::collections::hash_map::Entry::Vacant(e) => {
                    match repaint::Slots::find(part, &self.reimage.sums, &independent) {
                        Some(s) => e.insert(s),
                        None => return Ok(None),
                    }
                }
            };
            match repaint::repaint(
                &v,
                lod,
                &base,
                part,
                slots,
                &mut self.reimage.sums,
                &mut independent,
                &mut self.reimage.refill.marks,
            )? {
                Some(c) => {
                    changed.iter_mut().zip(c).for_each(|(a, b)| *a += b);
                    *generation = v.generation();
                }
                None => return Ok(None),
            }
        }
        update::refill_independent(&self.surface, &mut independent, &changed, &mut self.reimage.refill);
        let pyr = Arc::new(Pyramid { hemisphere, unseen_color, independent, dependent, dependent_top });
        self.set_pyramid(Some(pyr.clone()));
        Ok(Some(pyr))
    }
}

/// Whether the dependent views of `now` are those of `built` with the same validity (the
/// in-place repaint of independent views leaves the dependent pyramid as it is).
pub(super) fn signature_kept(built: &[Signature], now: &[Signature]) -> bool {
    built == now
}
