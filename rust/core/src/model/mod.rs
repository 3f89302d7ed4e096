//! A model: a surface, its views and the intermediate data built from them (DESIGN.md §4).
//!
//! Views are rasterised once, when added. `build` recomputes the contributions only of views that
//! are new, whose image changed (painting) or whose extreme points moved, then re-accumulates
//! the pyramids and fills their gaps — except when only independent views were re-imaged: then
//! the built pyramid is updated in place ([`crate::pyramid::repaint`], [`update`]).

use crate::error::{Error, Result};
use crate::fade::FadeCurve;
use crate::hemisphere::{self, Frame};
use crate::pyramid::fill::{self, DependentPart, IndependentPart, Validity};
use crate::pyramid::{DependentLayer, IndependentLayer, Pyramid, filter, flood, repaint, update};
use crate::surface::Surface;
use crate::view::{View, ViewKind};
use glam::{DVec3, Vec2};
use rayon::prelude::*;
use std::collections::HashMap;
use std::sync::{Arc, RwLock};

mod render;
mod saved;
pub use render::Texture;
pub use saved::{Loaded, SavedView};

/// Where a dependent view is valid.
#[derive(Clone, Debug, PartialEq)]
pub enum Extreme {
    /// The whole visible hemisphere, fade 1.
    None,
    /// Around the view direction at the angle of the nearest other dependent view.
    Auto,
    /// Camera positions (≥ 3) around the view's own, in order.
    Points(Vec<DVec3>),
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
}

impl Settings {
    pub fn check(&self) -> Result<()> {
        if !hemisphere::SIZE_RANGE.contains(&self.hemisphere) {
            return Err(Error::Value(format!("hemisphere must be in 2..=32, got {}", self.hemisphere)));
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
}

struct Cached {
    generation: u64,
    extreme: Option<Vec<DVec3>>,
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
    /// The dependent views of the last build.
    built_dependent: Vec<u64>,
    /// What each flood and filtered cell is computed from, for incremental refills.
    refill: update::Refill,
    /// Where re-imaged views' part entries sit in the sums and layers (found on a view's first
    /// re-image, dropped at every full build, which may change both key sets).
    slots: HashMap<u64, repaint::Slots>,
    /// Render-time state: atlas, resolved tap values, coverage pyramid, blend function.
    render: render::RenderState,
    /// Set for a model loaded from a `.vdt` file: render-only, no source views.
    loaded: Option<Loaded>,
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
            loaded: None,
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
            if v.kind() == ViewKind::Independent && extreme != Extreme::None {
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

    /// Extreme points each dependent view uses (Auto resolved against the other dependent views).
    fn resolve_extremes(&self) -> Result<Vec<Option<Vec<DVec3>>>> {
        let mut dep: Vec<(DVec3, DVec3)> = Vec::new(); // (camera, at) of dependent views
        for mv in &self.views {
            let v = read(&mv.view)?;
            if v.kind() == ViewKind::Dependent {
                dep.push((v.camera().position(), v.at_point()));
            }
        }
        self.views
            .iter()
            .map(|mv| {
                Ok(match &mv.extreme {
                    Extreme::None => None,
                    Extreme::Points(p) => Some(p.clone()),
                    Extreme::Auto => {
                        let v = read(&mv.view)?;
                        auto_extreme_points(v.camera().position(), v.at_point(), &dep)
                    }
                })
            })
            .collect()
    }

    /// Indices of the views whose contributions must be (re)computed: new, re-imaged, or whose
    /// extreme points moved.
    fn stale(&self, extremes: &[Option<Vec<DVec3>>]) -> Result<Vec<usize>> {
        let mut out = Vec::new();
        for (i, (mv, ext)) in self.views.iter().zip(extremes).enumerate() {
            let g = read(&mv.view)?.generation();
            if !self.cache.get(&mv.id).is_some_and(|c| c.generation == g && &c.extreme == ext) {
                out.push(i);
            }
        }
        Ok(out)
    }

    /// Builds (or updates) the pyramids.
    pub fn build(&mut self, progress: Progress<'_>) -> Result<Arc<Pyramid>> {
        if let Some(p) = self.loaded_pyramid() {
            return Ok(p); // a loaded model is built and has nothing to rebuild from
        }
        let surface = self.surface.clone();
        let (n, layers) = (self.settings.hemisphere, surface.layers());
        let extremes = self.resolve_extremes()?;
        let total = self.views.len();
        let ids: Vec<u64> = self.views.iter().map(|v| v.id).collect();
        // The dependent pyramid depends on the dependent views alone (see fill::normalise).
        let kept_dependent = self.pyramid.as_ref().map(|p| p.dependent.clone());
        let stale = self.stale(&extremes)?;
        progress("views", total - stale.len(), total);
        if let Some(p) = self.pyramid.as_ref().filter(|_| ids == self.built_views && stale.is_empty()) {
            progress("done", 1, 1);
            return Ok(p.clone()); // nothing changed since the last build
        }
        if self.pyramid.is_some() && ids == self.built_views {
            if let Some(p) = self.repaint(&stale, &extremes)? {
                progress("views", total, total);
                progress("done", 1, 1);
                return Ok(p);
            }
        }
        // A failed repaint leaves the views it could not finish stale.
        let stale = self.stale(&extremes)?;
        // In parallel over views (each also parallel inside); the results do not depend on the
        // order they finish in.
        let fresh: Vec<(u64, Cached)> = stale
            .par_iter()
            .map(|&i| {
                let (mv, ext) = (&self.views[i], &extremes[i]);
                let v = read(&mv.view)?;
                let parts = match v.kind() {
                    ViewKind::Independent => Parts::Independent(fill::independent_parts(&v)?),
                    ViewKind::Dependent => {
                        let validity = Validity { extreme_points: ext.as_deref(), curve: &mv.fade };
                        Parts::Dependent(fill::dependent_parts(&surface, &v, &validity, n)?)
                    }
                };
                Ok((mv.id, Cached { generation: v.generation(), extreme: ext.clone(), parts }))
            })
            .collect::<Result<_>>()?;
        progress("views", total, total);
        let fresh_dependent = fresh.iter().any(|(_, c)| matches!(c.parts, Parts::Dependent(_)));
        self.cache.extend(fresh);
        let (mut ind_parts, mut dep_parts): (Vec<&[IndependentPart]>, Vec<&[DependentPart]>) = (Vec::new(), Vec::new());
        for mv in &self.views {
            match &self.cache[&mv.id].parts {
                Parts::Independent(p) => ind_parts.push(p),
                Parts::Dependent(p) => dep_parts.push(p),
            }
        }
        progress("independent", 0, 1);
        let unseen = self.settings.unseen_color;
        self.pyramid = None;
        let dep_ids: Vec<u64> = self
            .views
            .iter()
            .filter(|mv| matches!(self.cache[&mv.id].parts, Parts::Dependent(_)))
            .map(|mv| mv.id)
            .collect();
        let dep_fresh = fresh_dependent || dep_ids != self.built_dependent;
        self.sums = fill::accumulate_independent(&ind_parts, layers);
        self.slots.clear();
        let independent = fill_gaps(&surface, self.sums.iter().map(fill::Sums::to_layer).collect());
        self.refill = update::Refill::prepare(&surface, &independent);
        progress("dependent", 0, 1);
        let dependent = match kept_dependent.filter(|_| !dep_fresh) {
            Some(d) => d,
            None => Arc::new(build_dependent(&surface, &dep_parts, n)),
        };
        progress("done", 1, 1);
        self.built_views = ids;
        self.built_dependent = dep_ids;
        let pyr = Arc::new(Pyramid { hemisphere: n, unseen_color: unseen, independent, dependent });
        self.set_pyramid(Some(pyr.clone()));
        Ok(pyr)
    }

    /// Updates the built pyramid in place when only the images of independent views changed
    /// (the views of the last build, `stale` among them): their cells' colours, then what
    /// depends on those. `None` where that cannot be done; the caller then builds from scratch,
    /// and a view this left half updated is still stale (its cache keeps the old generation).
    fn repaint(&mut self, stale: &[usize], extremes: &[Option<Vec<DVec3>>]) -> Result<Option<Arc<Pyramid>>> {
        for &i in stale {
            let mv = &self.views[i];
            let cached = self.cache.get(&mv.id);
            if read(&mv.view)?.kind() != ViewKind::Independent
                || !cached.is_some_and(|c| matches!(c.parts, Parts::Independent(_)) && c.extreme == extremes[i])
            {
                return Ok(None);
            }
        }
        let Some(prev) = self.pyramid.take() else { return Ok(None) };
        let (hemisphere, unseen_color, dependent) = (prev.hemisphere, prev.unseen_color, prev.dependent.clone());
        let mut independent = Arc::try_unwrap(prev).map(|p| p.independent).unwrap_or_else(|p| p.independent.clone());
        if !self.refill.fits(&independent) {
            self.refill = update::Refill::prepare(&self.surface, &independent);
        }
        let mut changed = vec![0usize; independent.len()];
        for &i in stale {
            let mv = &self.views[i];
            let v = read(&mv.view)?;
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
            match repaint::repaint(&v, part, slots, &mut self.sums, &mut independent, &mut self.refill.marks)? {
                Some(c) => {
                    changed.iter_mut().zip(c).for_each(|(a, b)| *a += b);
                    *generation = v.generation();
                }
                None => return Ok(None),
            }
        }
        update::refill_independent(&self.surface, &mut independent, &changed, &mut self.refill);
        let pyr = Arc::new(Pyramid { hemisphere, unseen_color, independent, dependent });
        self.set_pyramid(Some(pyr.clone()));
        Ok(Some(pyr))
    }
}

/// Top-down gap filling of the independent pyramid: per layer, flood fill, then filtering of what
/// is still missing from the layer above (DESIGN.md §4 order).
pub(crate) fn fill_gaps(surface: &Surface, mut independent: Vec<IndependentLayer>) -> Vec<IndependentLayer> {
    let layers = surface.layers();
    for k in (0..=layers).rev() {
        let rings = flood::flood_rings(k, layers);
        if k < layers {
            let (lo, hi) = independent.split_at_mut(k as usize + 1);
            flood::flood_independent(surface, &mut lo[k as usize], k, rings);
            filter::filter_independent(surface, &hi[0], &mut lo[k as usize], k);
        } else {
            flood::flood_independent(surface, &mut independent[k as usize], k, rings);
        }
    }
    independent
}

/// The dependent pyramid from the views' parts: summed, turned into (P, a) elements by the α rule
/// (fill::normalise), then flooded and filtered top-down. It needs no independent colour.
fn build_dependent(surface: &Surface, parts: &[&[DependentPart]], n: u32) -> Vec<DependentLayer> {
    let layers = surface.layers();
    let mut dependent = fill::accumulate_dependent(parts, layers, n);
    for layer in dependent.iter_mut() {
        fill::normalise(layer);
    }
    for k in (0..=layers).rev() {
        flood::flood_dependent(surface, &mut dependent[k as usize], k, flood::flood_rings(k, layers), n);
        if k < layers {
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
    let poly: Vec<Vec2> = points.iter().map(|&p| fill::disk_towards(&frame, at.as_vec3(), p)).collect();
    if !crate::fade::inside(&poly, Vec2::ZERO) {
        return Err(Error::Value(
            "extreme_points do not surround the view's own camera position (seen from the point it looks at); \
             give camera positions around it, in order"
                .into(),
        ));
    }
    Ok(())
}

/// `Auto` extreme points: 8 positions on the sphere about `at` through `eye`, at the angle of the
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
