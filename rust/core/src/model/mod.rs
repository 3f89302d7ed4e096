//! A model: a surface, its views and the intermediate data built from them (DESIGN.md §4).
//!
//! Views are rasterised once, when added. `build` recomputes the contributions only of views that
//! are new, whose image changed (painting) or whose extreme points moved, then re-accumulates
//! the pyramids and fills their gaps — except when only independent views were re-imaged: then
//! the built pyramid is updated in place ([`crate::pyramid::repaint`], [`update`]).

use crate::error::{Error, Result};
use crate::fade::FadeCurve;
use crate::hemisphere::{self, Frame};
use crate::lod::Lod;
use crate::partition::Rule;
use crate::pyramid::fill::{self, BaseWeights, DependentPart, IndependentPart, Weighting};
use crate::pyramid::splat::{self, SplatView, Strength, Validity};
use crate::pyramid::terms::ViewTerms;
use crate::pyramid::{DependentLayer, IndependentLayer, Pyramid, filter, flood, repaint, resplat, update};
use crate::surface::Surface;
use crate::view::{View, ViewKind};
use glam::{DVec3, Vec2};
use rayon::prelude::*;
use std::collections::HashMap;
use std::sync::{Arc, RwLock};

mod estimate;
mod layers;
mod render;
mod saved;
pub use layers::{DEPENDENT_LAYERS_BELOW_DEPTH, LayerChoice, auto_dependent_layers, auto_layers};
pub use render::Texture;
pub use saved::{Loaded, SavedView};

/// Where a dependent view is valid.
#[derive(Clone, Debug, PartialEq)]
pub enum Extreme {
    /// The whole visible hemisphere, fade 1.
    None,
    /// The captured directions: per cell, the fades of all `Auto` views that see it are the
    /// partition of unity of their Delaunay triangulation ([`crate::partition`]).
    Auto,
    /// Eight camera positions around the view direction at the angle of the nearest other
    /// dependent view, with the view's fade curve (the rule before `Auto` became a partition).
    Nearest,
    /// Camera positions (≥ 3) around the view's own, in order.
    Points(Vec<DVec3>),
}

/// How a dependent view's extreme points resolve for a build.
#[derive(Clone, Debug, PartialEq)]
pub(super) enum Resolved {
    Whole,
    Partition,
    Polygon(Vec<DVec3>),
}

/// Extreme points placed by `Auto`.
pub const AUTO_POINTS: usize = 8;

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Settings {
    pub hemisphere: u32,
    pub supersample: u32,
    pub unseen_color: [f32; 3],
    /// Atlas tile size T (texels per layer-0 cell side); `None` = [`crate::atlas::default_texels_per_cell`].
    pub texels_per_cell: Option<u32>,
    /// Level-of-detail bias of the independent pyramid: views fill, and cameras read, its layers
    /// bracketing their depth plus this many (cells finer than a pixel, each the average of many
    /// views, keep the photos' detail through the resampling), no finer than the atlas's texels
    /// ([`crate::lod`]); 0 is the report's rule. Dependent data stays at the layers of the depth
    /// itself.
    pub lod_bias: f32,
    /// How strongly dependent views show (α of §6.1).
    pub strength: Strength,
    /// How views' cells count against each other's.
    pub weighting: Weighting,
    /// The highest layer that holds hemisphere arrays (`None`: L). Views at finer layers put
    /// their dependent colours there; cameras at finer layers show the independent colour of
    /// their layer plus the dependent offset of this one.
    pub dependent_layers: Option<u32>,
    /// Largest peak memory (bytes) a build may take; `None`: the memory available.
    pub memory_limit: Option<u64>,
    /// How `Auto` views share each direction ([`crate::partition`]).
    pub partition: Rule,
}

impl Default for Settings {
    /// The library's defaults: n = 8, supersample 2, mid-grey unseen cells, the default atlas,
    /// [`DEFAULT_LOD_BIAS`], normalised strength, footprint weighting.
    fn default() -> Settings {
        Settings {
            hemisphere: hemisphere::DEFAULT_SIZE,
            supersample: 2,
            unseen_color: [0.5; 3],
            texels_per_cell: None,
            lod_bias: DEFAULT_LOD_BIAS,
            strength: Strength::Normalised,
            weighting: Weighting::Footprint,
            dependent_layers: None,
            memory_limit: None,
            partition: Rule::Nearest,
        }
    }
}

/// `Settings::hemisphere` value that picks n from the views' spacing at each build
/// ([`Model::hemisphere`]).
pub const AUTO_HEMISPHERE: u32 = 0;

/// The default level-of-detail bias (see `benches/README.md`, "Held-out scores").
pub const DEFAULT_LOD_BIAS: f32 = 1.75;

impl Settings {
    /// The report's rules throughout: no level-of-detail bias, α = Σ depth share × mask × fade,
    /// every view weighted alike.
    pub fn report() -> Settings {
        Settings { lod_bias: 0.0, strength: Strength::Report, weighting: Weighting::Uniform, ..Settings::default() }
    }

    pub fn check(&self) -> Result<()> {
        if !self.lod_bias.is_finite() || !(-4.0..=4.0).contains(&self.lod_bias) {
            return Err(Error::Value(format!("lod_bias must be in -4..=4 layers, got {}", self.lod_bias)));
        }
        if self.memory_limit == Some(0) {
            return Err(Error::Value("memory_limit must be positive (bytes), or None for the memory available".into()));
        }
        if self.hemisphere != AUTO_HEMISPHERE && !hemisphere::SIZE_RANGE.contains(&self.hemisphere) {
            return Err(Error::Value(format!("hemisphere must be in 2..=32 (or \"auto\"), got {}", self.hemisphere)));
        }
        if !crate::gpu::raster::SUPERSAMPLE_RANGE.contains(&self.supersample) {
            return Err(Error::Value(format!("supersample must be in 1..=4, got {}", self.supersample)));
        }
        if self.unseen_color.iter().any(|c| !c.is_finite()) {
            return Err(Error::Value("unseen_color must be finite".into()));
        }
        if self.texels_per_cell == Some(0) {
            return Err(Error::Value("texels_per_cell must be at least 1 (or None for the default), got 0".into()));
        }
        Ok(())
    }
}

pub struct ModelView {
    pub id: u64,
    pub view: Arc<RwLock<View>>,
    pub extreme: Extreme,
    pub fade: FadeCurve,
}

enum Parts {
    Independent(Vec<IndependentPart>),
    Dependent(Vec<DependentPart>),
    /// A capture photo: its independent parts (at its bracketing layers, biased) and its
    /// dependent ones (at its depth, moved down to the highest dependent layer). The independent
    /// ones, the larger by far, are made again for each build that needs them and dropped after
    /// it: a photo is not repainted in place, and its cache then costs its coarse dependent lists.
    Both(Option<Vec<IndependentPart>>, Vec<DependentPart>),
}

impl Parts {
    fn independent(&self) -> Option<&[IndependentPart]> {
        match self {
            Parts::Independent(p) | Parts::Both(Some(p), _) => Some(p),
            Parts::Both(None, _) => None,
            Parts::Dependent(_) => None,
        }
    }
    fn dependent(&self) -> Option<&[DependentPart]> {
        match self {
            Parts::Dependent(p) | Parts::Both(_, p) => Some(p),
            Parts::Independent(_) => None,
        }
    }
    fn bytes(&self) -> usize {
        let i: usize = self.independent().map_or(0, |p| p.iter().map(|(_, e)| e.len() * 24).sum());
        let d: usize = self.dependent().map_or(0, |p| p.iter().map(DependentPart::bytes).sum());
        i + d
    }
}

struct Cached {
    generation: u64,
    parts: Parts,
}

pub struct Model {
    surface: Arc<Surface>,
    settings: Settings,
    views: Vec<ModelView>,
    next_id: u64,
    cache: HashMap<u64, Cached>,
    pyramid: Option<Arc<Pyramid>>,
    /// The independent views' summed contributions and the view ids of the last build, for
    /// incremental rebuilds after re-imaging.
    sums: Vec<fill::Sums>,
    built_views: Vec<u64>,
    /// The dependent views of the last build, with their generations and validity.
    built_dependent: Vec<(u64, u64, Resolved, FadeCurve)>,
    /// What each flood and filtered cell is computed from, for incremental refills.
    refill: update::Refill,
    /// Where re-imaged views' part entries sit in the sums and layers (found on a view's first
    /// re-image, dropped at every full build, which may change both key sets).
    slots: HashMap<u64, repaint::Slots>,
    /// The terms of the dependent view re-imaged last (its id), recorded at its first re-image
    /// and replayed at the next ones; dropped at any other build.
    terms: Option<(u64, ViewTerms)>,
    /// Render-time state: atlas, resolved tap values, coverage pyramid, blend function.
    render: render::RenderState,
    /// Set for a model loaded from a `.vdt` file: render-only, no source views.
    loaded: Option<Loaded>,
    /// The memory estimate of the last full build.
    estimate: crate::memory::Estimate,
    /// Why the surface has the layers it has, when they were chosen from the data.
    layers_note: Option<String>,
}

/// Build stages reported to a progress callback: (stage, done, total).
pub type Progress<'a> = &'a mut dyn FnMut(&str, usize, usize);

fn read(v: &RwLock<View>) -> Result<std::sync::RwLockReadGuard<'_, View>> {
    v.read().map_err(|_| Error::Value("a view's lock is poisoned".into()))
}

impl Model {
    pub fn new(surface: Arc<Surface>, settings: Settings) -> Result<Model> {
        settings.check()?;
        if let Some(t) = settings.texels_per_cell {
            crate::atlas::check_texels_per_cell(&surface, t)?;
        }
        Ok(Model {
            render: render::RenderState::new(&surface),
            surface,
            settings,
            views: Vec::new(),
            next_id: 0,
            cache: HashMap::new(),
            pyramid: None,
            sums: Vec::new(),
            built_views: Vec::new(),
            built_dependent: Vec::new(),
            refill: Default::default(),
            slots: HashMap::new(),
            terms: None,
            loaded: None,
            estimate: Default::default(),
            layers_note: None,
        })
    }

    pub fn surface(&self) -> &Arc<Surface> {
        &self.surface
    }
    pub fn settings(&self) -> &Settings {
        &self.settings
    }
    pub fn views(&self) -> &[ModelView] {
        &self.views
    }
    /// The last build, if any view or image changed since then it is stale.
    pub fn pyramid(&self) -> Option<&Arc<Pyramid>> {
        self.pyramid.as_ref()
    }

    /// Replaces the built pyramid; what was resolved from the old one is dropped.
    fn set_pyramid(&mut self, p: Option<Arc<Pyramid>>) {
        self.pyramid = p;
        self.render.invalidate();
    }

    /// Adds a rasterised view; returns its id. Explicit extreme points are checked here.
    pub fn add_view(&mut self, view: Arc<RwLock<View>>, extreme: Extreme, fade: FadeCurve) -> Result<u64> {
        self.check_editable()?;
        {
            let v = read(&view)?;
            if v.supersample() != self.settings.supersample {
                return Err(Error::Value(format!(
                    "the view was rasterised at supersample {} but the model uses {}",
                    v.supersample(),
                    self.settings.supersample
                )));
            }
            if !v.kind().dependent() && extreme != Extreme::None {
                return Err(Error::Value("extreme points apply to dependent views only".into()));
            }
            if let Extreme::Points(p) = &extreme {
                check_extreme_points(&v, p)?;
            }
        }
        let id = self.next_id;
        self.next_id += 1;
        self.views.push(ModelView { id, view, extreme, fade });
        self.set_pyramid(None);
        Ok(id)
    }

    pub fn remove_view(&mut self, id: u64) -> Result<()> {
        self.check_editable()?;
        let i = self
            .views
            .iter()
            .position(|v| v.id == id)
            .ok_or_else(|| Error::Value(format!("no view with id {id} in this model")))?;
        self.views.remove(i);
        self.cache.remove(&id);
        self.set_pyramid(None);
        Ok(())
    }

    /// Whether the last build is still current (no view added, removed or re-imaged since).
    pub fn is_built(&self) -> Result<bool> {
        if self.pyramid.is_none() {
            return Ok(false);
        }
        for mv in &self.views {
            let g = read(&mv.view)?.generation();
            if self.cache.get(&mv.id).is_none_or(|c| c.generation != g) {
                return Ok(false);
            }
        }
        Ok(true)
    }

    /// Where each view is valid for a build (`Nearest` resolved against the other dependent
    /// views); `None` for views that are not dependent.
    pub(super) fn resolve_extremes(&self) -> Result<Vec<Option<Resolved>>> {
        let mut dep: Vec<(DVec3, DVec3)> = Vec::new(); // (camera, at) of dependent views
        for mv in &self.views {
            let v = read(&mv.view)?;
            if v.kind().dependent() {
                dep.push((v.camera().position(), v.at_point()));
            }
        }
        self.views
            .iter()
            .map(|mv| {
                let v = read(&mv.view)?;
                if !v.kind().dependent() {
                    return Ok(None);
                }
                Ok(Some(match &mv.extreme {
                    Extreme::None => Resolved::Whole,
                    Extreme::Auto => Resolved::Partition,
                    Extreme::Points(p) => Resolved::Polygon(p.clone()),
                    Extreme::Nearest => match auto_extreme_points(v.camera().position(), v.at_point(), &dep) {
                        Some(p) => Resolved::Polygon(p),
                        None => Resolved::Whole,
                    },
                }))
            })
            .collect()
    }

    /// Indices of the views whose contributions must be (re)computed: new or re-imaged.
    fn stale(&self) -> Result<Vec<usize>> {
        let mut out = Vec::new();
        for (i, mv) in self.views.iter().enumerate() {
            let g = read(&mv.view)?.generation();
            if self.cache.get(&mv.id).is_none_or(|c| c.generation != g) {
                out.push(i);
            }
        }
        Ok(out)
    }

    /// n of the n×n hemisphere arrays the next build makes: the setting, or for "auto" about
    /// five elements per radian of the typical angle between neighbouring "auto" views (so
    /// neighbouring directions are a few elements apart), even, in 4..=32; 8 without such views.
    /// (Capped at 16, the castle's held-out score fell from 17.46 to 17.30 dB: benches/README.md.)
    pub fn hemisphere(&self) -> Result<u32> {
        if self.settings.hemisphere != AUTO_HEMISPHERE {
            return Ok(self.settings.hemisphere);
        }
        if let Some(p) = self.loaded_pyramid() {
            return Ok(p.hemisphere);
        }
        let eyes = self.partition_eyes()?;
        if eyes.len() < 2 {
            return Ok(hemisphere::DEFAULT_SIZE);
        }
        let angle = spacing(&eyes, self.render.centre().as_dvec3()) as f64;
        let n = (AUTO_ELEMENTS_PER_RADIAN / angle / 2.0).round() * 2.0;
        Ok(n.clamp(4.0, AUTO_HEMISPHERE_MAX) as u32)
    }

    /// Camera positions of the dependent views whose fades are the partition of unity.
    fn partition_eyes(&self) -> Result<Vec<DVec3>> {
        let mut out = Vec::new();
        for mv in &self.views {
            let v = read(&mv.view)?;
            if v.kind().dependent() && mv.extreme == Extreme::Auto {
                out.push(v.camera().position());
            }
        }
        Ok(out)
    }

    /// The level of detail views fill the independent pyramid at (and renders read it at).
    pub fn lod(&self) -> Lod {
        let t = self.settings.texels_per_cell.unwrap_or_else(|| crate::atlas::default_texels_per_cell(&self.surface));
        Lod::new(self.settings.lod_bias as f64, t)
    }

    /// The highest layer with hemisphere arrays.
    pub fn dependent_top(&self) -> u32 {
        let l = self.surface.layers();
        self.settings.dependent_layers.map_or(l, |d| d.min(l))
    }

    /// One view's contributions with this model's settings.
    fn parts_of(&self, v: &View) -> Result<Parts> {
        let lod = self.lod();
        // Dependent views fill the layers of their depth itself (see recon::texture).
        let dependent = |v: &View| fill::dependent_parts(&self.surface, v, 0.0, self.dependent_top());
        Ok(match v.kind() {
            ViewKind::Independent => {
                let base = BaseWeights::new(&self.surface, v, self.settings.weighting);
                Parts::Independent(fill::independent_parts(v, lod, &base)?)
            }
            ViewKind::Dependent => Parts::Dependent(dependent(v)?),
            // Made when a build needs them (see `build`).
            ViewKind::Both => Parts::Both(None, dependent(v)?),
        })
    }

    /// The contributions of the views at `stale` (indices), made again: in parallel over views
    /// (each also parallel inside); the results do not depend on the order they finish in.
    fn fresh_parts(&self, stale: &[usize]) -> Result<Vec<(u64, Cached)>> {
        stale
            .par_iter()
            .map(|&i| {
                let mv = &self.views[i];
                let v = read(&mv.view)?;
                Ok((mv.id, Cached { generation: v.generation(), parts: self.parts_of(&v)? }))
            })
            .collect()
    }

    /// Why the surface has its layers ([`auto_layers`]), kept in the model file.
    pub fn layers_note(&self) -> Option<&str> {
        self.layers_note.as_deref()
    }
    pub fn set_layers_note(&mut self, note: Option<String>) {
        self.layers_note = note;
    }

    /// The memory estimate the last full build was checked against.
    pub fn last_estimate(&self) -> &crate::memory::Estimate {
        &self.estimate
    }

    /// Makes again the independent parts of photos (kind `Both`) that the last build dropped.
    fn restore_photo_parts(&mut self) -> Result<()> {
        let missing: Vec<usize> = (0..self.views.len())
            .filter(|&i| matches!(self.cache.get(&self.views[i].id).map(|c| &c.parts), Some(Parts::Both(None, _))))
            .collect();
        let lod = self.lod();
        let made: Vec<(u64, Vec<IndependentPart>)> = missing
            .par_iter()
            .map(|&i| {
                let v = read(&self.views[i].view)?;
                let base = BaseWeights::new(&self.surface, &v, self.settings.weighting);
                Ok((self.views[i].id, fill::independent_parts(&v, lod, &base)?))
            })
            .collect::<Result<_>>()?;
        for (id, p) in made {
            if let Some(Cached { parts: Parts::Both(slot, _), .. }) = self.cache.get_mut(&id) {
                *slot = Some(p);
            }
        }
        Ok(())
    }

    /// Bytes of the views' cached contributions (and of the re-imaged view's terms).
    pub fn cache_bytes(&self) -> usize {
        self.cache.values().map(|c| c.parts.bytes()).sum::<usize>() + self.terms.as_ref().map_or(0, |t| t.1.bytes())
    }

    /// Builds (or updates) the pyramids.
    pub fn build(&mut self, progress: Progress<'_>) -> Result<Arc<Pyramid>> {
        if let Some(p) = self.loaded_pyramid() {
            return Ok(p); // a loaded model is built and has nothing to rebuild from
        }
        // Valid only for a re-image of its view alone (put back where nothing changed).
        let terms = self.terms.take();
        let surface = self.surface.clone();
        let (n, layers) = (self.hemisphere()?, surface.layers());
        let extremes = self.resolve_extremes()?;
        let total = self.views.len();
        let ids: Vec<u64> = self.views.iter().map(|v| v.id).collect();
        let stale = self.stale()?;
        let signature = self.dependent_signature(&extremes)?;
        progress("views", total - stale.len(), total);
        if let Some(p) = self
            .pyramid
            .as_ref()
            .filter(|_| ids == self.built_views && stale.is_empty() && signature == self.built_dependent)
        {
            self.terms = terms;
            progress("done", 1, 1);
            return Ok(p.clone()); // nothing changed since the last build
        }
        if self.pyramid.is_some() && ids == self.built_views && signature_kept(&self.built_dependent, &signature) {
            if let Some(p) = self.repaint(&stale)? {
                progress("views", total, total);
                progress("done", 1, 1);
                return Ok(p);
            }
        }
        if self.pyramid.is_some() && ids == self.built_views {
            if let Some(p) = self.resplat(&stale, &extremes, &signature, terms)? {
                progress("views", total, total);
                progress("done", 1, 1);
                return Ok(p);
            }
        }
        // The dependent pyramid depends on the dependent views alone (see splat). (Taken after
        // the in-place updates, which must own it.)
        let kept_dependent = self.pyramid.as_ref().map(|p| p.dependent.clone());
        // A failed repaint leaves the views it could not finish stale.
        let stale = self.stale()?;
        let dependent_fresh = kept_dependent.is_none() || signature != self.built_dependent;
        let (estimate, new) = self.build_estimate(&stale, dependent_fresh)?;
        // Kept before the check, so a refused build can be looked into (`last_estimate`).
        let advice = self.lowering_advice(&estimate);
        self.estimate = estimate;
        self.estimate.check("this build", new, self.settings.memory_limit, &advice)?;
        let fresh = self.fresh_parts(&stale)?;
        progress("views", total, total);
        self.cache.extend(fresh);
        progress("independent", 0, 1);
        let unseen = self.settings.unseen_color;
        self.pyramid = None;
        self.slots.clear();
        // In-place repaints of independent views need the sums and every view's parts; a model
        // without such views (a capture of photos) keeps neither: its photos stream through
        // the accumulation one at a time, their independent parts made for it and dropped.
        let repaintable = self.views.iter().any(|mv| matches!(self.cache[&mv.id].parts, Parts::Independent(_)));
        let summed: Vec<IndependentLayer> = if repaintable {
            self.restore_photo_parts()?;
            let ind_parts: Vec<&[IndependentPart]> =
                self.views.iter().filter_map(|mv| self.cache[&mv.id].parts.independent()).collect();
            self.sums = fill::accumulate_independent(&ind_parts, layers);
            self.sums.iter().map(fill::Sums::to_layer).collect()
        } else {
            self.sums = Vec::new();
            let guards: Vec<_> = self
                .views
                .iter()
                .filter(|mv| matches!(self.cache[&mv.id].parts, Parts::Both(..)))
                .map(|mv| read(&mv.view))
                .collect::<Result<_>>()?;
            let views: Vec<&View> = guards.iter().map(|g| &**g).collect();
            let base: Vec<BaseWeights> =
                views.par_iter().map(|v| BaseWeights::new(&surface, v, self.settings.weighting)).collect();
            fill::accumulate_streamed(&views, &base, None, self.lod(), layers, surface.num_base_cells())?
        };
        for c in self.cache.values_mut() {
            if let Parts::Both(p, _) = &mut c.parts {
                *p = None;
            }
        }
        let independent = fill_gaps(&surface, summed, !repaintable);
        self.refill = if repaintable { update::Refill::prepare(&surface, &independent) } else { Default::default() };
        progress("dependent", 0, 1);
        let dependent = match kept_dependent.filter(|_| signature == self.built_dependent) {
            Some(d) => d,
            None => self.dependent_pyramid(&extremes)?,
        };
        progress("done", 1, 1);
        self.built_views = ids;
        self.built_dependent = signature;
        let dependent_top = self.dependent_top();
        let pyr = Arc::new(Pyramid { hemisphere: n, unseen_color: unseen, independent, dependent, dependent_top });
        self.set_pyramid(Some(pyr.clone()));
        Ok(pyr)
    }

    /// The dependent views as the splat needs them, with their ids.
    fn splat_views<'a>(&'a self, extremes: &'a [Option<Resolved>]) -> Result<Vec<(u64, SplatView<'a>)>> {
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
    fn splat_rules(&self) -> Result<(Strength, f32, Rule)> {
        let eyes = self.partition_eyes()?;
        let reach = if eyes.len() < 2 { f32::INFINITY } else { spacing(&eyes, self.render.centre().as_dvec3()) };
        Ok((self.settings.strength, reach, self.settings.partition))
    }

    /// The dependent pyramid splatted from the dependent views' cached parts.
    fn dependent_pyramid(&self, extremes: &[Option<Resolved>]) -> Result<Arc<Vec<DependentLayer>>> {
        let views: Vec<SplatView<'_>> = self.splat_views(extremes)?.into_iter().map(|(_, v)| v).collect();
        let (n, top) = (self.hemisphere()?, self.dependent_top());
        Ok(Arc::new(build_dependent(&self.surface, &views, n, top, self.splat_rules()?)))
    }

    /// Re-splats the cells of the views `stale` (ids) in `layers`, the last build's dependent
    /// pyramid, and what depends on them ([`resplat::resplat`]); `false` where that cannot be
    /// done (the caller builds them again). One view re-imaged replays `terms` (its terms,
    /// recorded against `layers`) or, without them, records its terms where memory allows;
    /// they are kept for its next re-image.
    fn resplat_in_place(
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
        self.terms = terms.filter(|_| done);
        Ok(done)
    }

    /// Whether recording the terms of view `v` (an index into `views`) fits in memory.
    fn terms_fit(&self, layers: &[DependentLayer], views: &[SplatView<'_>], v: usize) -> Result<bool> {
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
    fn resplat(
        &mut self,
        stale: &[usize],
        extremes: &[Option<Resolved>],
        signature: &[(u64, u64, Resolved, FadeCurve)],
        terms: Option<(u64, ViewTerms)>,
    ) -> Result<Option<Arc<Pyramid>>> {
        let same_validity = signature.len() == self.built_dependent.len()
            && signature.iter().zip(&self.built_dependent).all(|(a, b)| a.0 == b.0 && a.2 == b.2 && a.3 == b.3);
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
        self.built_dependent = signature.to_vec();
        self.set_pyramid(Some(pyr.clone()));
        Ok(Some(pyr))
    }

    /// What the dependent pyramid is made of: each dependent view's id, generation, validity
    /// and fade curve.
    fn dependent_signature(&self, extremes: &[Option<Resolved>]) -> Result<Vec<(u64, u64, Resolved, FadeCurve)>> {
        let mut out = Vec::new();
        for (mv, ext) in self.views.iter().zip(extremes) {
            if let Some(ext) = ext {
                out.push((mv.id, read(&mv.view)?.generation(), ext.clone(), mv.fade.clone()));
            }
        }
        Ok(out)
    }

    /// Updates the built pyramid in place when only the images of independent views changed
    /// (the views of the last build, `stale` among them): their cells' colours, then what
    /// depends on those. `None` where that cannot be done; the caller then builds from scratch,
    /// and a view this left half updated is still stale (its cache keeps the old generation).
    fn repaint(&mut self, stale: &[usize]) -> Result<Option<Arc<Pyramid>>> {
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
        if !self.refill.fits(&independent) {
            self.refill = update::Refill::prepare(&self.surface, &independent);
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
            let slots = match self.slots.entry(mv.id) {
                std::collections::hash_map::Entry::Occupied(e) => e.into_mut(),
                std::collections::hash_map::Entry::Vacant(e) => {
                    match repaint::Slots::find(part, &self.sums, &independent) {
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
                &mut self.sums,
                &mut independent,
                &mut self.refill.marks,
            )? {
                Some(c) => {
                    changed.iter_mut().zip(c).for_each(|(a, b)| *a += b);
                    *generation = v.generation();
                }
                None => return Ok(None),
            }
        }
        update::refill_independent(&self.surface, &mut independent, &changed, &mut self.refill);
        let pyr = Arc::new(Pyramid { hemisphere, unseen_color, independent, dependent, dependent_top });
        self.set_pyramid(Some(pyr.clone()));
        Ok(Some(pyr))
    }
}

/// Whether the dependent views of `now` are those of `built` with the same validity (the
/// in-place repaint of independent views leaves the dependent pyramid as it is).
fn signature_kept(built: &[(u64, u64, Resolved, FadeCurve)], now: &[(u64, u64, Resolved, FadeCurve)]) -> bool {
    built == now
}

/// Hemisphere elements per radian of view spacing for `hemisphere="auto"` (benches/README.md).
const AUTO_ELEMENTS_PER_RADIAN: f64 = 5.0;
/// The largest n `hemisphere="auto"` picks.
const AUTO_HEMISPHERE_MAX: f64 = 32.0;

/// The typical angle between neighbouring views at `eyes`: the median, over the views, of the
/// angle to the nearest other one, seen from `centre` (the middle of the surface). 0.5 rad when
/// there are fewer than two.
pub(super) fn spacing(eyes: &[DVec3], centre: DVec3) -> f32 {
    let dirs: Vec<DVec3> = eyes.iter().map(|e| (*e - centre).normalize_or_zero()).collect();
    if dirs.len() < 2 {
        return 0.5;
    }
    let mut nn: Vec<f64> = dirs
        .par_iter()
        .enumerate()
        .map(|(i, d)| {
            dirs.iter()
                .enumerate()
                .filter(|(j, e)| *j != i && e.distance_squared(*d) > 1e-18)
                .map(|(_, e)| d.angle_between(*e))
                .fold(f64::INFINITY, f64::min)
        })
        .filter(|a| a.is_finite())
        .collect();
    if nn.is_empty() {
        return 0.5;
    }
    nn.sort_by(f64::total_cmp);
    nn[nn.len() / 2].max(1e-3) as f32
}

/// Top-down gap filling of the independent pyramid: per layer, flood fill, then filtering of what
/// is still missing from the layer above (DESIGN.md §4 order).
///
/// With `agree` (a capture's photos, which no in-place repaint updates), a cell whose four
/// children hold takes their mean first, whatever views it has of its own: views fill different
/// layers (each its depth's), so with view-dependent photos each layer would average another
/// subset of them, and the dependent offsets (made against the coarse layers' colour) would not
/// fit the fine layers a render reads. Held out on spot_glossy: +0.06 dB at the default bias, and
/// no more swings of up to 3 dB between neighbouring biases (benches/README.md, "Captures").
pub(crate) fn fill_gaps(
    surface: &Surface,
    mut independent: Vec<IndependentLayer>,
    agree: bool,
) -> Vec<IndependentLayer> {
    let layers = surface.layers();
    for k in (0..=layers).rev() {
        let rings = flood::flood_rings(k, layers);
        if k < layers {
            let (lo, hi) = independent.split_at_mut(k as usize + 1);
            if agree {
                filter::agree_independent(surface, &hi[0], &mut lo[k as usize], k);
            }
            flood::flood_independent(surface, &mut lo[k as usize], k, rings);
            filter::filter_independent(surface, &hi[0], &mut lo[k as usize], k);
        } else {
            flood::flood_independent(surface, &mut independent[k as usize], k, rings);
        }
    }
    independent
}

/// The dependent pyramid from the dependent views' parts: their cells splatted into hemisphere
/// arrays at every layer up to `top` ([`splat`]), then flooded and filtered top-down. It needs
/// no independent colour. Layers above `top` stay empty.
pub(crate) fn build_dependent(
    surface: &Surface,
    views: &[SplatView<'_>],
    n: u32,
    top: u32,
    (strength, reach, rule): (Strength, f32, Rule),
) -> Vec<DependentLayer> {
    let layers = surface.layers();
    let splat = |k| splat::splat_layer(surface, views, k, n, strength, reach, rule);
    let mut dependent: Vec<DependentLayer> =
        (0..=layers).map(|k| if k <= top { splat(k) } else { DependentLayer::new(n) }).collect();
    for k in (0..=top).rev() {
        flood::flood_dependent(surface, &mut dependent[k as usize], k, flood::flood_rings(k, layers), n);
        if k < top {
            let (lo, hi) = dependent.split_at_mut(k as usize + 1);
            filter::filter_dependent(surface, &hi[0], &mut lo[k as usize], k, n);
        }
    }
    dependent
}

/// The view's own direction must lie inside its extreme points' polygon, seen from its at point.
fn check_extreme_points(view: &View, points: &[DVec3]) -> Result<()> {
    if points.len() < 3 {
        return Err(Error::Value(format!(
            "extreme_points needs at least 3 camera positions (k, 3), got {}",
            points.len()
        )));
    }
    if points.iter().any(|p| !p.is_finite()) {
        return Err(Error::Value("extreme_points contains NaN or infinite values".into()));
    }
    let (eye, at) = (view.camera().position(), view.at_point());
    let d = (eye - at).normalize_or_zero();
    let frame = Frame { normal: d.as_vec3(), tangent: d.any_orthonormal_vector().as_vec3() };
    let poly: Vec<Vec2> = points.iter().map(|&p| splat::disk_towards(&frame, at.as_vec3(), p)).collect();
    if !crate::fade::inside(&poly, Vec2::ZERO) {
        return Err(Error::Value(
            "extreme_points do not surround the view's own camera position (seen from the point it looks at); \
             give camera positions around it, in order"
                .into(),
        ));
    }
    Ok(())
}

/// `Nearest` extreme points: 8 positions on the sphere about `at` through `eye`, at the angle of the
/// nearest other dependent view, so neighbouring views' fades overlap. None when there is no
/// other dependent view (the whole hemisphere).
fn auto_extreme_points(eye: DVec3, at: DVec3, dependent: &[(DVec3, DVec3)]) -> Option<Vec<DVec3>> {
    let r = (eye - at).length();
    let d = (eye - at).normalize_or_zero();
    let angle = dependent
        .iter()
        .filter(|(e, _)| e.distance(eye) > 1e-9 * r.max(1.0))
        .map(|(e, _)| d.angle_between((*e - at).normalize_or_zero()))
        .filter(|a| *a > 1e-6)
        .fold(f64::INFINITY, f64::min);
    if !angle.is_finite() {
        return None;
    }
    let angle = angle.min(std::f64::consts::FRAC_PI_2 * 0.95);
    let a = d.any_orthonormal_vector();
    let b = d.cross(a);
    Some(
        (0..AUTO_POINTS)
            .map(|k| {
                let phi = k as f64 * std::f64::consts::TAU / AUTO_POINTS as f64;
                at + r * (angle.cos() * d + angle.sin() * (phi.cos() * a + phi.sin() * b))
            })
            .collect(),
    )
}
