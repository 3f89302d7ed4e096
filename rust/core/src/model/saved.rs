//! A built model as a `.vdt` file (DESIGN.md §8): everything rendering needs, without the views'
//! images. The container (header, checksum, atomic write) is [`crate::files::persist`]; the payload is six
//! sections, in this order:
//!
//! * `SETT` settings: hemisphere n (u32), supersample (u32), unseen colour (3 f32), texels per
//!   cell (u32, 0 = the default), level-of-detail bias (f32), dependent strength (u8: 0
//!   normalised, 1 report), weighting (u8: 0 uniform, 1 footprint), highest dependent layer (u32,
//!   u32::MAX = L), partition rule (u8: 0 nearest, 1 delaunay, 2 ulr), from format version 4 the
//!   exposure (u32: 0 off, 1 auto), from format version 5 the outliers (u32: 0 keep, 1 reject),
//!   why the surface has its layers (u8 flag, then count + UTF-8
//!   bytes).
//! * `MESH` the cleaned input mesh and layers: layers (u32), the cleaning report (zero-area faces,
//!   non-manifold edges: u64 each), positions (count, 3 f32 each), CSR face offsets and indices
//!   (count, u32 each). `Surface::new` of it rebuilds the same cells, so keys stay valid.
//! * `PYRM` the pyramid: n (u32), unseen colour (3 f32); the independent layers (u32 count; per
//!   layer the cell count m, then m keys u64, m RGB 3 f32, m weights f32, m provenance u8); the
//!   highest dependent layer (u32); the dependent layers (u32 count; per layer m, m keys u64, m
//!   provenance u8, m·⌈n²/64⌉ element-mask words u64, m + 1 element offsets u64, then the stored
//!   elements: count, (P, a) 4 f16 each — see [`crate::pyramid::dependent`]).
//! * `COVR` the coverage pyramid (`mode="coverage"`), encoded like `PYRM` with no dependent layers.
//! * `BLND` the blend points and the c_v / c_p overrides (u8 flag + f32 each; points: count, then
//!   position 3 f32, unit direction 3 f32, value f32).
//! * `VIEW` a summary of each source view, for `vdtex info` and the viewer: kind (u8: 0
//!   independent, 1 dependent, 2 both), K and R (9 f64 each, row-major), t (3 f64), size (2 u32),
//!   depth (f64), name (u8 flag, then count + UTF-8 bytes), and from format version 3 the extreme
//!   points the build used (count, then 3 f64 each; 0 for views valid everywhere or partitioned),
//!   and from format version 4 the gain its colours were read with (3 f32), from format version
//!   5 the share of its pixels that counted less as outliers (f32).
//!
//! A loaded model is render-only: it has no views, `build` does nothing, adding or removing
//! views is an error.

use super::{Model, read};
use crate::directions::partition::Rule;
use crate::error::{Error, Result};
use crate::exposure::Exposure;
use crate::files::persist::{self, Decoder, Encoder};
use crate::geometry::camera::Camera;
use crate::geometry::mesh::{Mesh, MeshReport};
use crate::geometry::surface::Surface;
use crate::names::Named;
use crate::outliers::Outliers;
use crate::pyramid::fill::Weighting;
use crate::pyramid::splat::Strength;
use crate::pyramid::{DependentLayer, IndependentLayer, Pyramid, provenance};
use crate::settings::{HemisphereSize, Settings};
use crate::texture::blend::BlendPoint;
use crate::view::ViewKind;
use glam::{DVec3, Vec3};
use std::io;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// What a `.vdt` file keeps of a source view.
#[derive(Clone, Debug, PartialEq)]
pub struct SavedView {
    pub kind: ViewKind,
    pub camera: Camera,
    pub depth: f64,
    /// The image's name or label, if the caller gave one.
    pub name: Option<String>,
    /// Its colour in coverage images (independent views; not stored, it follows from their order).
    pub coverage_color: Option<[f32; 3]>,
    /// The polygon of extreme points where the view is valid (dependent views given points or
    /// `Nearest`; empty otherwise, and in files of format version 2).
    pub extreme: Vec<DVec3>,
    /// The per-channel gain its colours were read with (`exposure="auto"`; 1 otherwise, and in
    /// files before format version 4).
    pub gain: [f32; 3],
    /// The share of the pixels it sees that counted less as outliers (`outliers="reject"`; 0
    /// otherwise, and in files before format version 5).
    pub distrusted: f32,
}

/// Where a loaded model came from.
#[derive(Clone, Debug)]
pub struct Loaded {
    pub path: PathBuf,
    pub views: Vec<SavedView>,
}

impl Model {
    /// Writes the built model to `path` (atomically; an existing file is replaced whole).
    pub fn save(&self, path: &Path) -> Result<()> {
        self.save_with_names(path, &[])
    }

    /// [`Model::save`] with a name (image file name, label) per view, in model order; empty:
    /// no names (a loaded model keeps the ones it was saved with).
    pub fn save_with_names(&self, path: &Path, names: &[Option<String>]) -> Result<()> {
        let pyramid = match (&self.pyramid, self.is_built()?) {
            (Some(p), true) => p.clone(),
            _ => {
                return Err(Error::Value(
                    "the model changed since it was last built (or was never built); call model.build() before saving"
                        .into(),
                ));
            }
        };
        let (coverage, _) = self.coverage()?;
        let mut views = self.saved_views()?;
        if !names.is_empty() {
            if names.len() != views.len() {
                return Err(Error::Value(format!(
                    "names: expected one per view ({}), got {}",
                    views.len(),
                    names.len()
                )));
            }
            for (v, n) in views.iter_mut().zip(names) {
                v.name = n.clone();
            }
        }
        let (settings, surface, blend, note) = (&self.settings, &*self.surface, self.blend(), self.layers_note());
        let (c_v, c_p) = self.blend_overrides();
        persist::write_file(path, |e| {
            e.section(*b"SETT", |e| {
                write_settings(e, settings)?;
                e.u8(note.is_some() as u8)?;
                note.map_or(Ok(()), |n| e.str(n))
            })?;
            e.section(*b"MESH", |e| write_mesh(e, surface))?;
            e.section(*b"PYRM", |e| write_pyramid(e, &pyramid))?;
            e.section(*b"COVR", |e| write_pyramid(e, &coverage))?;
            e.section(*b"BLND", |e| {
                e.option_f32(c_v)?;
                e.option_f32(c_p)?;
                e.len(blend.points().len())?;
                for b in blend.points() {
                    e.slice(&b.position.to_array())?;
                    e.slice(&b.direction.to_array())?;
                    e.f32(b.value)?;
                }
                Ok(())
            })?;
            e.section(*b"VIEW", |e| write_views(e, &views))
        })
    }

    /// Reads a model written by [`Model::save`]. It renders like the model that was saved; it has
    /// no source views (see [`Model::loaded`]).
    pub fn load(path: &Path) -> Result<Model> {
        persist::read_file(path, |d| {
            let (settings, note) = d.section(*b"SETT", |d| {
                let s = read_settings(d)?;
                let note = match d.u8("layers note")? {
                    0 => None,
                    1 => Some(d.str("layers note")?),
                    x => return Err(d.corrupt(format!("settings: layers-note flag {x}, expected 0 or 1"))),
                };
                Ok((s, note))
            })?;
            let surface = Arc::new(d.section(*b"MESH", read_mesh)?);
            let layers = surface.layers();
            let mut model = Model::new(surface.clone(), settings).map_err(|e| d.corrupt(e))?;
            model.layers_note = note;
            // "auto" was resolved at the build: the pyramid says which n.
            let n = match settings.hemisphere {
                HemisphereSize::Fixed(n) => Some(n),
                HemisphereSize::Auto => None,
            };
            let pyramid = d.section(*b"PYRM", |d| read_pyramid(d, &surface, n, "pyramid"))?;
            let coverage =
                d.section(*b"COVR", |d| read_pyramid(d, &surface, Some(pyramid.hemisphere), "coverage pyramid"))?;
            if !coverage.dependent.is_empty() {
                return Err(d.corrupt("the coverage pyramid has dependent layers"));
            }
            let (points, c_v, c_p) = d.section(*b"BLND", read_blend)?;
            model.set_blend(points, c_v, c_p).map_err(|e| d.corrupt(format!("blend function: {e}")))?;
            let views = d.section(*b"VIEW", read_views)?;
            model.pyramid = Some(Arc::new(pyramid));
            model.render.preset_coverage(Arc::new(coverage), layers);
            model.loaded = Some(Loaded { path: path.to_path_buf(), views });
            Ok(model)
        })
    }

    /// The file and view summaries of a model made by [`Model::load`]; None for others.
    pub fn loaded(&self) -> Option<&Loaded> {
        self.loaded.as_ref()
    }

    /// What a `.vdt` file keeps of each view: the views' summaries (no names), or for a loaded
    /// model the ones it was saved with.
    pub fn saved_views(&self) -> Result<Vec<SavedView>> {
        if let Some(l) = &self.loaded {
            return Ok(l.views.clone());
        }
        let mut independent = 0;
        let extremes = self.resolve_extremes()?;
        self.views
            .iter()
            .zip(extremes)
            .map(|(mv, extreme)| {
                let v = read(&mv.view)?;
                let coverage_color = v.kind().independent().then(|| {
                    independent += 1;
                    super::render::coverage_color(independent - 1)
                });
                let extreme = match extreme {
                    Some(super::Resolved::Polygon(p)) => p,
                    _ => Vec::new(),
                };
                let (kind, camera, depth, gain) = (v.kind(), *v.camera(), v.depth(), v.gain());
                let distrusted = v.distrusted() as f32;
                Ok(SavedView { kind, camera, depth, name: None, coverage_color, extreme, gain, distrusted })
            })
            .collect()
    }

    /// Adding or removing views needs them: a loaded model refuses.
    pub(super) fn check_editable(&self) -> Result<()> {
        match &self.loaded {
            Some(l) => Err(Error::Value(format!(
                "a model loaded from {} has no source views; build a new model to add views",
                l.path.display()
            ))),
            None => Ok(()),
        }
    }

    /// The pyramid of a loaded model (always built).
    pub(super) fn loaded_pyramid(&self) -> Option<Arc<Pyramid>> {
        self.loaded.as_ref().and(self.pyramid.clone())
    }
}

fn inconsistent(what: &str) -> io::Error {
    io::Error::other(format!("{what}: parallel arrays of different lengths"))
}

pub(super) fn write_settings(e: &mut Encoder<'_>, s: &Settings) -> io::Result<()> {
    e.u32(match s.hemisphere {
        HemisphereSize::Auto => 0, // the file's "auto"
        HemisphereSize::Fixed(n) => n,
    })?;
    e.u32(s.supersample)?;
    e.slice(&s.unseen_color)?;
    e.u32(s.texels_per_cell.unwrap_or(0))?;
    e.f32(s.lod_bias)?;
    e.u8(match s.dependent_strength {
        Strength::Normalised => 0,
        Strength::Report => 1,
    })?;
    e.u8(match s.weighting {
        Weighting::Uniform => 0,
        Weighting::Footprint => 1,
    })?;
    e.u32(s.dependent_layers.unwrap_or(u32::MAX))?;
    e.u8(match s.partition {
        Rule::Nearest => 0,
        Rule::Delaunay => 1,
        Rule::Ulr => 2,
        Rule::Fit => 3,
    })?;
    // u32s, so what follows keeps the 4-byte alignment of the files before version 4.
    e.u32(code(s.exposure))?;
    e.u32(code(s.outliers))
}

/// A two-valued setting's code in the file: its place in [`Named::NAMES`] (0 off / keep, 1
/// auto / reject).
fn code<T: Named>(v: T) -> u32 {
    T::NAMES.iter().position(|(_, x)| *x == v).unwrap_or(0) as u32
}

/// The setting of `code` (see [`code`]), read from files of format version `since` on; the
/// first name before it.
fn decode<T: Named>(d: &mut Decoder<'_>, since: u32) -> Result<T> {
    let x = if d.version() >= since { d.u32(T::PARAMETER)? } else { 0 };
    match T::NAMES.get(x as usize) {
        Some((_, v)) => Ok(*v),
        None => Err(d.corrupt(format!("settings: {} {x}, expected 0 to {}", T::PARAMETER, T::NAMES.len() - 1))),
    }
}

pub(super) fn read_settings(d: &mut Decoder<'_>) -> Result<Settings> {
    let hemisphere = d.u32("hemisphere")?;
    let supersample = d.u32("supersample")?;
    let unseen = d.slice::<f32>(3, "unseen colour")?;
    let t = d.u32("texels per cell")?;
    let lod_bias = d.f32("level-of-detail bias")?;
    let strength = match d.u8("dependent strength")? {
        0 => Strength::Normalised,
        1 => Strength::Report,
        x => return Err(d.corrupt(format!("settings: dependent strength {x}, expected 0 or 1"))),
    };
    let weighting = match d.u8("weighting")? {
        0 => Weighting::Uniform,
        1 => Weighting::Footprint,
        x => return Err(d.corrupt(format!("settings: weighting {x}, expected 0 or 1"))),
    };
    let top = d.u32("highest dependent layer")?;
    let partition = match d.u8("partition")? {
        0 => Rule::Nearest,
        1 => Rule::Delaunay,
        2 => Rule::Ulr,
        3 if d.version() >= 6 => Rule::Fit,
        x => {
            let top = if d.version() >= 6 { 3 } else { 2 };
            return Err(d.corrupt(format!("settings: partition {x}, expected 0 to {top}")));
        }
    };
    let exposure: Exposure = decode(d, 4)?;
    let outliers: Outliers = decode(d, 5)?;
    let s = Settings {
        hemisphere: if hemisphere == 0 { HemisphereSize::Auto } else { HemisphereSize::Fixed(hemisphere) },
        supersample,
        unseen_color: [unseen[0], unseen[1], unseen[2]],
        texels_per_cell: (t != 0).then_some(t),
        lod_bias,
        dependent_strength: strength,
        weighting,
        dependent_layers: (top != u32::MAX).then_some(top),
        memory_limit: None,
        partition,
        exposure,
        outliers,
    };
    s.check().map_err(|e| d.corrupt(format!("settings: {e}")))?;
    Ok(s)
}

pub(super) fn write_mesh(e: &mut Encoder<'_>, surface: &Surface) -> io::Result<()> {
    let (mesh, report) = (surface.input_mesh(), surface.report());
    e.u32(surface.layers())?;
    e.u64(report.zero_area_faces as u64)?;
    e.u64(report.non_manifold_edges as u64)?;
    e.vec::<[f32; 3]>(bytemuck::cast_slice(&mesh.positions))?;
    e.vec(&mesh.face_offsets)?;
    e.vec(&mesh.face_indices)
}

pub(super) fn read_mesh(d: &mut Decoder<'_>) -> Result<Surface> {
    let layers = d.u32("layers")?;
    let zero_area_faces = d.u64("mesh report")? as usize;
    let non_manifold_edges = d.u64("mesh report")? as usize;
    let positions: Vec<[f32; 3]> = d.vec("mesh positions")?;
    let offsets: Vec<u32> = d.vec("face offsets")?;
    let indices: Vec<u32> = d.vec("face indices")?;
    let positions: Vec<Vec3> = positions.into_iter().map(Vec3::from).collect();
    // The mesh was cleaned before it was saved: validating it again changes nothing.
    let (mesh, _) = Mesh::new(positions, &offsets, &indices, "saved mesh").map_err(|e| d.corrupt(e))?;
    if mesh.face_indices.len() != indices.len() {
        return Err(d.corrupt("saved mesh: it has faces that cleaning drops"));
    }
    let report = MeshReport { zero_area_faces, non_manifold_edges, unknown_statements: None };
    Surface::new(&mesh, report, layers).map_err(|e| d.corrupt(format!("saved mesh: {e}")))
}

fn write_pyramid(e: &mut Encoder<'_>, p: &Pyramid) -> io::Result<()> {
    e.u32(p.hemisphere)?;
    e.slice(&p.unseen_color)?;
    e.u32(p.independent.len() as u32)?;
    for l in &p.independent {
        let m = l.keys.len();
        if l.rgb.len() != m || l.weight.len() != m || l.provenance.len() != m {
            return Err(inconsistent("independent layer"));
        }
        e.vec(&l.keys)?;
        e.slice(&l.rgb)?;
        e.slice(&l.weight)?;
        e.slice(&l.provenance)?;
    }
    e.u32(p.dependent_top)?;
    e.u32(p.dependent.len() as u32)?;
    for l in p.dependent.iter() {
        if l.n != p.hemisphere || l.inconsistency().is_some() {
            return Err(inconsistent("dependent layer"));
        }
        e.vec(&l.keys)?;
        e.slice(&l.provenance)?;
        e.slice(&l.mask)?;
        e.slice(&l.start)?;
        e.vec(&l.elements)?;
    }
    Ok(())
}

/// Keys strictly ascending and inside layer k; provenance codes known.
fn check_cells(d: &Decoder<'_>, what: &str, keys: &[u64], prov: &[u8], num_cells: u64) -> Result<()> {
    if keys.windows(2).any(|w| w[0] >= w[1]) {
        return Err(d.corrupt(format!("{what}: cell keys are not ascending")));
    }
    if keys.last().is_some_and(|&k| k >= num_cells) {
        return Err(d.corrupt(format!("{what}: a cell key is beyond the layer's {num_cells} cells")));
    }
    if prov.iter().any(|&p| p as usize >= provenance::NAMES.len()) {
        return Err(d.corrupt(format!("{what}: unknown provenance code")));
    }
    Ok(())
}

fn read_pyramid(d: &mut Decoder<'_>, surface: &Surface, n: Option<u32>, what: &str) -> Result<Pyramid> {
    let hemisphere = d.u32(what)?;
    match n {
        Some(n) if hemisphere != n => {
            return Err(d.corrupt(format!("{what}: hemisphere {hemisphere}, the settings say {n}")));
        }
        _ if !crate::directions::hemisphere::SIZE_RANGE.contains(&hemisphere) => {
            return Err(d.corrupt(format!("{what}: hemisphere {hemisphere}, expected 2..=32")));
        }
        _ => {}
    }
    let n = hemisphere;
    let unseen = d.slice::<f32>(3, what)?;
    let layers = surface.layers();
    let count = d.u32(what)?;
    if count != layers + 1 {
        return Err(d.corrupt(format!("{what}: {count} independent layers, the surface has {}", layers + 1)));
    }
    let mut independent = Vec::with_capacity(count as usize);
    for k in 0..count {
        let w = format!("{what} independent layer {k}");
        let m = d.len(&w, 8 + 12 + 4 + 1)?;
        let keys: Vec<u64> = d.slice(m, &w)?;
        let rgb: Vec<[f32; 3]> = d.slice(m, &w)?;
        let weight: Vec<f32> = d.slice(m, &w)?;
        let provenance: Vec<u8> = d.slice(m, &w)?;
        check_cells(d, &w, &keys, &provenance, surface.num_cells(k))?;
        independent.push(IndependentLayer { keys, rgb, weight, provenance });
    }
    // Stored cells lie inside the layer-0 cells that are stored (what provenance counts and
    // upsampling rely on).
    let mut base = vec![false; surface.num_base_cells()];
    for &c in &independent[0].keys {
        base[c as usize] = true;
    }
    for (k, l) in independent.iter().enumerate().skip(1) {
        if l.keys.iter().any(|&key| !base[(key >> (2 * k)) as usize]) {
            return Err(d.corrupt(format!("{what} independent layer {k}: a cell outside the stored layer-0 cells")));
        }
    }
    let dependent_top = d.u32(what)?;
    if dependent_top > layers {
        return Err(d.corrupt(format!("{what}: highest dependent layer {dependent_top}, the surface has {layers}")));
    }
    let count = d.u32(what)?;
    if count != 0 && count != layers + 1 {
        return Err(d.corrupt(format!("{what}: {count} dependent layers, the surface has {}", layers + 1)));
    }
    let words = crate::pyramid::dependent::words(n);
    let mut dependent = Vec::with_capacity(count as usize);
    for k in 0..count {
        let w = format!("{what} dependent layer {k}");
        let m = d.len(&w, 8 + 1 + 8 * words as u64 + 8)?;
        let keys: Vec<u64> = d.slice(m, &w)?;
        let provenance: Vec<u8> = d.slice(m, &w)?;
        let mask: Vec<u64> = d.slice(m * words, &w)?;
        let start: Vec<u64> = d.slice(m + 1, &w)?;
        let elements: Vec<[u16; 4]> = d.vec(&w)?;
        // f16 bits: an all-ones exponent is an infinity or a NaN.
        if let Some(i) = elements.iter().position(|e| e.iter().any(|&x| x & 0x7c00 == 0x7c00)) {
            return Err(d.corrupt(format!("{w}: element {i} of {} is not finite", elements.len())));
        }
        check_cells(d, &w, &keys, &provenance, surface.num_cells(k))?;
        let layer = DependentLayer { keys, provenance, mask, start, elements, n };
        if let Some(e) = layer.inconsistency() {
            return Err(d.corrupt(format!("{w}: {e}")));
        }
        dependent.push(layer);
    }
    Ok(Pyramid {
        hemisphere,
        unseen_color: [unseen[0], unseen[1], unseen[2]],
        independent,
        dependent: dependent.into(),
        dependent_top,
    })
}

type Blend = (Vec<BlendPoint>, Option<f32>, Option<f32>);

fn read_blend(d: &mut Decoder<'_>) -> Result<Blend> {
    let c_v = d.option_f32("c_v")?;
    let c_p = d.option_f32("c_p")?;
    let m = d.len("blend points", 28)?;
    let mut points = Vec::with_capacity(m);
    for _ in 0..m {
        let position = Vec3::from(d.slice::<[f32; 3]>(1, "blend point")?[0]);
        let direction = Vec3::from(d.slice::<[f32; 3]>(1, "blend point")?[0]);
        let value = d.f32("blend point")?;
        // Checked like a new point, but kept bit for bit (the direction is already unit).
        BlendPoint::new(position, direction, value).map_err(|e| d.corrupt(e))?;
        points.push(BlendPoint { position, direction, value });
    }
    Ok((points, c_v, c_p))
}

fn write_views(e: &mut Encoder<'_>, views: &[SavedView]) -> io::Result<()> {
    e.len(views.len())?;
    for v in views {
        e.u8(match v.kind {
            ViewKind::Independent => 0,
            ViewKind::Dependent => 1,
            ViewKind::Both => 2,
        })?;
        e.slice(v.camera.k().as_flattened())?;
        e.slice(v.camera.r().as_flattened())?;
        e.slice(&v.camera.t().to_array())?;
        e.u32(v.camera.size().0)?;
        e.u32(v.camera.size().1)?;
        e.f64(v.depth)?;
        e.u8(v.name.is_some() as u8)?;
        if let Some(n) = &v.name {
            e.str(n)?;
        }
        e.len(v.extreme.len())?;
        for p in &v.extreme {
            e.slice(&p.to_array())?;
        }
        e.slice(&v.gain)?;
        e.f32(v.distrusted)?;
    }
    Ok(())
}

fn read_views(d: &mut Decoder<'_>) -> Result<Vec<SavedView>> {
    let m = d.len("views", 1 + 8 * 21 + 8 + 8 + 1)?;
    let mut views = Vec::with_capacity(m);
    let mut independent = 0;
    for i in 0..m {
        let w = format!("view {i}");
        let kind = match d.u8(&w)? {
            0 => ViewKind::Independent,
            1 => ViewKind::Dependent,
            2 => ViewKind::Both,
            x => return Err(d.corrupt(format!("{w}: kind {x}, expected 0, 1 or 2"))),
        };
        let mat = |d: &mut Decoder<'_>| -> Result<[[f64; 3]; 3]> {
            let a = d.slice::<f64>(9, &w)?;
            Ok([[a[0], a[1], a[2]], [a[3], a[4], a[5]], [a[6], a[7], a[8]]])
        };
        let (k, r) = (mat(d)?, mat(d)?);
        let t = d.slice::<f64>(3, &w)?;
        let size = (d.u32(&w)?, d.u32(&w)?);
        let camera = Camera::new(k, r, [t[0], t[1], t[2]], size).map_err(|e| d.corrupt(format!("{w}: {e}")))?;
        let depth = d.f64(&w)?;
        let name = match d.u8(&w)? {
            0 => None,
            1 => Some(d.str(&w)?),
            x => return Err(d.corrupt(format!("{w}: name flag {x}, expected 0 or 1"))),
        };
        let coverage_color = kind.independent().then(|| {
            independent += 1;
            super::render::coverage_color(independent - 1)
        });
        let mut extreme = Vec::new();
        if d.version() >= 3 {
            let n = d.len(&w, 24)?;
            let xyz = d.slice::<f64>(3 * n, &w)?;
            extreme = xyz.chunks_exact(3).map(|p| DVec3::new(p[0], p[1], p[2])).collect();
        }
        let mut gain = [1.0; 3];
        if d.version() >= 4 {
            let g = d.slice::<f32>(3, &w)?;
            gain = [g[0], g[1], g[2]];
            if gain.iter().any(|g| *g <= 0.0) {
                return Err(d.corrupt(format!("{w}: gain {gain:?}, expected positive")));
            }
        }
        let mut distrusted = 0.0;
        if d.version() >= 5 {
            distrusted = d.f32(&w)?;
            if !(0.0..=1.0).contains(&distrusted) {
                return Err(d.corrupt(format!("{w}: outlier share {distrusted}, expected 0..=1")));
            }
        }
        views.push(SavedView { kind, camera, depth, name, coverage_color, extreme, gain, distrusted });
    }
    Ok(views)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::texture::recon::Mode;

    #[test]
    fn a_model_without_views_round_trips_and_is_render_only() {
        let dir = std::env::temp_dir().join(format!("vdtex-saved-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("m.vdt");
        let settings = Settings {
            hemisphere: crate::settings::HemisphereSize::Fixed(4),
            unseen_color: [0.2, 0.3, 0.4],
            texels_per_cell: Some(4),
            lod_bias: 0.5,
            dependent_layers: Some(2),
            ..Settings::default()
        };
        let mut m = Model::new(Arc::new(crate::geometry::surface::tests::cube()), settings).unwrap();
        assert!(matches!(m.save(&path), Err(Error::Value(e)) if e.contains("call model.build()")));
        m.build(&mut |_, _, _| {}).unwrap();
        let bp = BlendPoint::new(Vec3::new(0.0, 0.0, 3.0), Vec3::new(0.0, 0.1, -1.0), 0.7).unwrap();
        m.set_blend(vec![bp], None, Some(2.5)).unwrap();
        m.save_with_names(&path, &[]).unwrap();
        let mut back = Model::load(&path).unwrap();
        assert_eq!(back.settings(), m.settings());
        assert_eq!(back.pyramid().map(|p| &**p), m.pyramid().map(|p| &**p));
        assert_eq!(back.blend(), m.blend());
        assert_eq!(back.blend_overrides(), (None, Some(2.5)));
        assert_eq!(back.surface().cells(), m.surface().cells());
        assert!(back.is_built().unwrap() && back.saved_views().unwrap().is_empty());
        let cam = Camera::new(
            [[50.0, 0.0, 16.0], [0.0, 50.0, 12.0], [0.0, 0.0, 1.0]],
            [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]],
            [-0.5, 0.5, 3.0],
            (32, 24),
        )
        .unwrap();
        for mode in [Mode::Full, Mode::Independent, Mode::Dependent, Mode::Coverage] {
            let (a, b) =
                (m.texture(&cam, mode, None, Some(1)).unwrap(), back.texture(&cam, mode, None, Some(1)).unwrap());
            assert_eq!((a.rgba, a.depth, a.blend), (b.rgba, b.depth, b.blend), "{mode:?}");
        }
        let e = back.remove_view(0).unwrap_err().to_string();
        assert!(e.contains("has no source views; build a new model to add views"), "{e}");
        assert!(back.build(&mut |_, _, _| {}).is_ok());
        // Saving the loaded model writes the same bytes.
        let again = dir.join("again.vdt");
        back.save(&again).unwrap();
        assert_eq!(std::fs::read(&again).unwrap(), std::fs::read(&path).unwrap());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
