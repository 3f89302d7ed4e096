//! A model: a surface, its views and the intermediate data built from them (DESIGN.md §4).
//!
//! Views are rasterised once, when added. Building them into the pyramids is [`build`];
//! re-imaging views (painting), which updates the last build in place where it can, is
//! [`reimage`]; what a render needs at run time is [`render`]; the `.vdt` file is [`saved`].

use crate::directions::fade::FadeCurve;
use crate::directions::hemisphere::{self, Frame};
use crate::error::{Error, Result};
use crate::geometry::lod::Lod;
use crate::geometry::surface::Surface;
use crate::pyramid::Pyramid;
use crate::pyramid::splat;
use crate::settings::{HemisphereSize, Settings};
use crate::view::{ImageSource, View};
use glam::{DVec3, Vec2};
use rayon::prelude::*;
use std::collections::HashMap;
use std::sync::{Arc, RwLock};

mod build;
mod estimate;
mod layers;
mod parts;
mod reimage;
pub mod remote;
mod render;
mod saved;
pub use build::Progress;
pub use layers::{DEPENDENT_LAYERS_BELOW_DEPTH, LayerChoice, auto_dependent_layers, auto_layers};
use parts::Cached;
pub use render::Texture;
pub use saved::{Loaded, SavedView};

/// Where a dependent view is valid.
#[derive(Clone, Debug, PartialEq)]
pub enum Extreme {
    /// The whole visible hemisphere, fade 1.
    None,
    /// The captured directions: per cell, the fades of all `Auto` views that see it are the
    /// partition of unity of their Delaunay triangulation ([`crate::directions::partition`]).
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

/// A photo added to a model: never repainted in place (its independent contributions are made
/// for each build, DESIGN.md §4), and, unless `keep_raster`, its raster released: where its
/// image comes back from (none: the view keeps its image) and the surface uploaded for
/// rasterising it again.
pub struct Release {
    pub source: Option<Arc<dyn ImageSource>>,
    pub mesh: Arc<crate::gpu::GpuMesh>,
    pub keep_raster: bool,
}

/// Extreme points placed by `Auto`.
pub const AUTO_POINTS: usize = 8;

pub struct ModelView {
    pub id: u64,
    pub view: Arc<RwLock<View>>,
    pub extreme: Extreme,
    pub fade: FadeCurve,
    /// Added as a photo ([`Release`]): its independent parts are made for each build.
    pub photo: bool,
}

pub struct Model {
    surface: Arc<Surface>,
    settings: Settings,
    views: Vec<ModelView>,
    next_id: u64,
    cache: HashMap<u64, Cached>,
    pyramid: Option<Arc<Pyramid>>,
    /// What the last build leaves for re-imaging views in place.
    reimage: reimage::Reimage,
    /// Render-time state: atlas, resolved tap values, coverage pyramid, blend function.
    render: render::RenderState,
    /// Set for a model loaded from a `.vdt` file: render-only, no source views.
    loaded: Option<Loaded>,
    /// The memory estimate of the last full build.
    estimate: crate::memory::Estimate,
    /// Why the surface has the layers it has, when they were chosen from the data.
    layers_note: Option<String>,
}

fn read(v: &RwLock<View>) -> Result<std::sync::RwLockReadGuard<'_, View>> {
    v.read().map_err(|_| Error::Value("a view's lock is poisoned".into()))
}

fn write(v: &RwLock<View>) -> Result<std::sync::RwLockWriteGuard<'_, View>> {
    v.write().map_err(|_| Error::Value("a view's lock is poisoned".into()))
}

impl ModelView {
    /// Whether its independent contributions are made for each build and dropped (a capture's
    /// photo, or a view without its raster), rather than kept for repainting in place.
    pub(super) fn streams(&self, v: &View) -> bool {
        use crate::view::ViewKind;
        v.kind() == ViewKind::Both || (v.kind() == ViewKind::Independent && (self.photo || !v.keeps_raster()))
    }
}

impl Model {
    pub fn new(surface: Arc<Surface>, settings: Settings) -> Result<Model> {
        settings.check()?;
        if let Some(d) = settings.dependent_layers.filter(|&d| d > surface.layers()) {
            let l = surface.layers();
            return Err(Error::Value(format!("dependent_layers must be in 0..={l} (the surface's layers), got {d}")));
        }
        if let Some(t) = settings.texels_per_cell {
            crate::geometry::atlas::check_texels_per_cell(&surface, t)?;
        }
        Ok(Model {
            render: render::RenderState::new(&surface),
            surface,
            settings,
            views: Vec::new(),
            next_id: 0,
            cache: HashMap::new(),
            pyramid: None,
            reimage: Default::default(),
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

    /// Adds a rasterised view; returns its id. Explicit extreme points are checked here. With
    /// `release` the view is a photo; unless it keeps its raster, its contributions are made now
    /// and its raster is released ([`View::release`]): builds rasterise it again from
    /// `release`'s source.
    pub fn add_view(
        &mut self,
        view: Arc<RwLock<View>>,
        extreme: Extreme,
        fade: FadeCurve,
        release: Option<Release>,
    ) -> Result<u64> {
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
        let photo = release.is_some();
        if let Some(r) = release.filter(|r| !r.keep_raster) {
            let made = {
                let v = read(&view)?;
                match v.keeps_raster() {
                    true => Some((v.generation(), self.parts_of(&v, true)?)),
                    false => None,
                }
            };
            if let Some((generation, parts)) = made {
                self.cache.insert(id, Cached { generation, parts });
            }
            write(&view)?.release(r.source, self.surface.clone(), r.mesh);
        }
        self.next_id += 1;
        self.views.push(ModelView { id, view, extreme, fade, photo });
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

    /// n of the n×n hemisphere arrays the next build makes: the setting, or for "auto" about
    /// five elements per radian of the typical angle between neighbouring "auto" views (so
    /// neighbouring directions are a few elements apart), even, in 4..=32; 8 without such views.
    /// (Capped at 16, the castle's held-out score fell from 17.46 to 17.30 dB: benches/README.md.)
    pub fn hemisphere(&self) -> Result<u32> {
        if let HemisphereSize::Fixed(n) = self.settings.hemisphere {
            return Ok(n);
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
        let t = self
            .settings
            .texels_per_cell
            .unwrap_or_else(|| crate::geometry::atlas::default_texels_per_cell(&self.surface));
        Lod::new(self.settings.lod_bias as f64, t)
    }

    /// The highest layer with hemisphere arrays.
    pub fn dependent_top(&self) -> u32 {
        let l = self.surface.layers();
        self.settings.dependent_layers.map_or(l, |d| d.min(l))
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

    /// Bytes of the views' cached contributions (and of the re-imaged view's terms).
    pub fn cache_bytes(&self) -> usize {
        self.cache.values().map(|c| c.parts.bytes()).sum::<usize>()
            + self.reimage.terms.as_ref().map_or(0, |t| t.1.bytes())
    }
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
    if !crate::directions::fade::inside(&poly, Vec2::ZERO) {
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
