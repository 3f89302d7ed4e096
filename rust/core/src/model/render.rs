//! Render time for a model (DESIGN.md §5): its atlas, the pyramid values resolved at the atlas's
//! taps, the coverage pyramid (Fig. 6), the blend function — and the per-camera texture update
//! and textured render built on them. All of it is rebuilt lazily after each `build`.

use super::{Model, read};
use crate::error::{Error, Result};
use crate::files::export::{self, AtlasImage, TexturedMesh};
use crate::geometry::atlas::Atlas;
use crate::geometry::camera::Camera;
use crate::geometry::surface::{CORNER_UV, Surface};
use crate::geometry::visible::Visibility;
use crate::gpu::render::Scene;
use crate::pyramid::Pyramid;
use crate::pyramid::fill;
use crate::texture::blend::{BlendFunction, BlendPoint};
use crate::texture::recon::{self, Mode, Request, Resolved};
use glam::Vec3;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, OnceLock};

pub(super) struct RenderState {
    atlas: OnceLock<Arc<Atlas>>,
    resolved: Mutex<Option<Arc<Resolved>>>,
    coverage: Mutex<Option<(Arc<Pyramid>, Arc<Resolved>)>>,
    /// The atlas buffer [`Model::render`] refills frame after frame. Its lock is held from a
    /// refill to the upload (and the draw, in `render`): two refills never interleave.
    scratch: Mutex<Vec<[f32; 4]>>,
    /// Which cells a camera can see (made on first use).
    visibility: OnceLock<Visibility>,
    /// The GPU's copy of the surface and of the last texture refilled (made on first use), and
    /// which of its tiles that texture holds. A draw holds this lock alone, so it runs beside a
    /// refill's texture pass (the viewer's drag frames beside its refill thread).
    scene: Mutex<GpuCopy>,
    blend: BlendFunction,
    /// The c_v, c_p passed to `set_blend` (None: the default), kept for saving.
    falloff: (Option<f32>, Option<f32>),
    centre: Vec3,
}

impl RenderState {
    pub(super) fn new(surface: &Surface) -> RenderState {
        let (lo, hi) = surface
            .positions()
            .iter()
            .fold((Vec3::splat(f32::MAX), Vec3::splat(f32::MIN)), |(lo, hi), p| (lo.min(*p), hi.max(*p)));
        let centre = 0.5 * (lo + hi);
        let blend = BlendFunction::new(Vec::new(), None, None, centre).unwrap_or_else(|_| unreachable!());
        RenderState {
            atlas: OnceLock::new(),
            resolved: Mutex::new(None),
            coverage: Mutex::new(None),
            scratch: Mutex::new(Vec::new()),
            visibility: OnceLock::new(),
            scene: Mutex::new(GpuCopy::default()),
            blend,
            falloff: (None, None),
            centre,
        }
    }
    /// Installs a coverage pyramid made elsewhere (a loaded model has no views to make it from).
    pub(super) fn preset_coverage(&mut self, coverage: Arc<Pyramid>, layers: u32) {
        *self.coverage.get_mut().unwrap_or_else(|e| e.into_inner()) = Some((coverage, Arc::new(Resolved::new(layers))));
    }
    /// The centre of the surface's bounding box.
    pub(super) fn centre(&self) -> Vec3 {
        self.centre
    }
    pub(super) fn invalidate(&mut self) {
        *self.resolved.get_mut().unwrap_or_else(|e| e.into_inner()) = None;
        *self.coverage.get_mut().unwrap_or_else(|e| e.into_inner()) = None;
    }
}

/// The GPU's atlas as refilled (DESIGN.md §5, "Refilling what the frame shows"): a refill fills
/// the tiles its camera can see; a draw from another camera first fills, for the same refill,
/// the tiles that camera sees and the refill left out. What is drawn is always the texture of
/// the last refill's camera.
#[derive(Default)]
struct GpuCopy {
    scene: Option<Scene>,
    /// Per layer-0 cell: does the GPU's atlas hold its tile for `request`?
    filled: Vec<bool>,
    request: Option<Refill>,
    /// Where a draw computes the tiles it fills (only those texels are written and uploaded).
    fill: Vec<[f32; 4]>,
}

/// What the last refill was for.
struct Refill {
    camera: Camera,
    mode: Mode,
    vertices: Option<Vec<Vec3>>,
    threads: Option<usize>,
}

/// One texture update: the atlas texels, the camera depth and blend value used.
pub struct Texture {
    /// size² RGBA texels, row-major, top row first.
    pub rgba: Vec<[f32; 4]>,
    pub size: u32,
    pub depth: f64,
    pub blend: f32,
}

/// The level of detail coverage images are summed at: each view's depth itself.
pub(super) fn coverage_lod() -> crate::geometry::lod::Lod {
    crate::geometry::lod::Lod::new(0.0, 1)
}

/// The coverage pyramid from its sums, gap-filled like the real one (no hemisphere arrays).
pub(super) fn coverage_pyramid(
    surface: &crate::geometry::surface::Surface,
    sums: crate::pyramid::partial::Partial,
    hemisphere: u32,
    unseen_color: [f32; 3],
) -> Pyramid {
    Pyramid {
        hemisphere,
        unseen_color,
        independent: crate::pyramid::assemble::fill_gaps(surface, sums.into_layers(), false),
        dependent: Default::default(),
        dependent_top: surface.layers(),
    }
}

/// A distinct colour per independent view (golden-ratio hues), for coverage images.
pub fn coverage_color(i: usize) -> [f32; 3] {
    let h = (i as f32 * 0.618_034 + 0.1).fract() * 6.0;
    let (s, v) = (0.8f32, 0.95f32);
    let f = h.fract();
    let (p, q, t) = (v * (1.0 - s), v * (1.0 - s * f), v * (1.0 - s * (1.0 - f)));
    match h as u32 {
        0 => [v, t, p],
        1 => [q, v, p],
        2 => [p, v, t],
        3 => [p, q, v],
        4 => [t, p, v],
        _ => [v, p, q],
    }
}

fn lock<T>(m: &Mutex<T>) -> Result<std::sync::MutexGuard<'_, T>> {
    m.lock().map_err(|_| Error::Value("a model lock is poisoned".into()))
}

impl Model {
    /// The texture atlas (made on first use).
    pub fn atlas(&self) -> Result<Arc<Atlas>> {
        if let Some(a) = self.render.atlas.get() {
            return Ok(a.clone());
        }
        let a = Arc::new(Atlas::new(&self.surface, self.settings.texels_per_cell)?);
        Ok(self.render.atlas.get_or_init(|| a).clone())
    }

    pub fn blend(&self) -> &BlendFunction {
        &self.render.blend
    }
    /// The (c_v, c_p) given to [`Model::set_blend`]; None where the default is in use.
    pub fn blend_overrides(&self) -> (Option<f32>, Option<f32>) {
        self.render.falloff
    }

    /// Sets the blend points and falloffs (`None`: the defaults of DESIGN.md §5; with one point c_p
    /// is its distance to the centre of the surface's bounding box).
    pub fn set_blend(&mut self, points: Vec<BlendPoint>, c_v: Option<f32>, c_p: Option<f32>) -> Result<()> {
        self.render.blend = BlendFunction::new(points, c_v, c_p, self.render.centre)?;
        self.render.falloff = (c_v, c_p);
        Ok(())
    }

    /// The coverage colour of every independent view, as (view id, RGB), in model order.
    pub fn coverage_colors(&self) -> Result<Vec<(u64, [f32; 3])>> {
        let mut out = Vec::new();
        for mv in &self.views {
            if read(&mv.view)?.kind().independent() {
                out.push((mv.id, coverage_color(out.len())));
            }
        }
        Ok(out)
    }

    fn current(&self) -> Result<Arc<Pyramid>> {
        match (&self.pyramid, self.is_built()?) {
            (Some(p), true) => Ok(p.clone()),
            _ => Err(Error::Value(
                "the model changed since it was last built (or was never built); call model.build()".into(),
            )),
        }
    }

    fn resolved(&self) -> Result<Arc<Resolved>> {
        let mut r = lock(&self.render.resolved)?;
        Ok(r.get_or_insert_with(|| Arc::new(Resolved::new(self.surface.layers()))).clone())
    }

    /// The coverage pyramid: the independent views' contributions with each view's colours
    /// replaced by its coverage colour, gap-filled like the real one.
    pub(super) fn coverage(&self) -> Result<(Arc<Pyramid>, Arc<Resolved>)> {
        let pyramid = self.current()?;
        let mut c = lock(&self.render.coverage)?;
        if let Some(c) = c.as_ref() {
            return Ok(c.clone());
        }
        let colors = self.coverage_colors()?;
        // Each view's cells at its depth itself (no level-of-detail bias: a coverage image needs
        // no detail finer than a pixel, and this keeps it to a fraction of the pyramid's
        // memory), added one view at a time in its coverage colour into dense per-layer sums:
        // no view's cell list is held, so a save costs no second copy of the model.
        let (mut guards, mut paint) = (Vec::with_capacity(colors.len()), Vec::with_capacity(colors.len()));
        for (id, rgb) in &colors {
            if let Some(mv) = self.views.iter().find(|v| v.id == *id) {
                guards.push(read(&mv.view)?);
                paint.push(*rgb);
            }
        }
        let views: Vec<&crate::view::View> = guards.iter().map(|g| &**g).collect();
        let base: Vec<fill::BaseWeights> =
            views.iter().map(|v| fill::BaseWeights::new(&self.surface, v, self.settings.weighting)).collect();
        let layers = self.surface.layers();
        let summed = fill::accumulate_streamed(
            &views,
            &base,
            Some(&paint),
            coverage_lod(),
            layers,
            self.surface.num_base_cells(),
            |_, _| Ok(()),
        )?;
        drop(guards);
        let p = Arc::new(coverage_pyramid(&self.surface, summed, pyramid.hemisphere, pyramid.unseen_color));
        let out = (p, Arc::new(Resolved::new(self.surface.layers())));
        *c = Some(out.clone());
        Ok(out)
    }

    /// Refills the texture atlas for `camera` (DESIGN.md §5). `vertices` (one per input vertex)
    /// deform the surface: the texels' points and frames move, nothing else. `threads` sets the
    /// thread count (else `VDTEX_NUM_THREADS`, else all cores).
    pub fn texture(
        &self,
        camera: &Camera,
        mode: Mode,
        vertices: Option<&[Vec3]>,
        threads: Option<usize>,
    ) -> Result<Texture> {
        let size = self.atlas()?.size();
        let mut rgba = vec![[0.0f32; 4]; (size as usize).pow(2)];
        let (depth, blend) = self.texture_into(camera, mode, vertices, threads, &mut rgba)?;
        Ok(Texture { rgba, size, depth, blend })
    }

    /// [`Model::texture`] into a buffer of size² texels the caller keeps between frames (the
    /// per-frame update of an interactive renderer); returns the camera depth and blend value.
    pub fn texture_into(
        &self,
        camera: &Camera,
        mode: Mode,
        vertices: Option<&[Vec3]>,
        threads: Option<usize>,
        out: &mut [[f32; 4]],
    ) -> Result<(f64, f32)> {
        let deformed = vertices.map(|v| self.surface.deformed(v)).transpose()?;
        self.texture_tiles(camera, mode, deformed.as_ref(), threads, out, None)
    }

    /// [`Model::texture_into`] on the surface `deformed` (else at rest), refilling the tiles of
    /// the layer-0 cells that `tiles` marks (else all).
    fn texture_tiles(
        &self,
        camera: &Camera,
        mode: Mode,
        deformed: Option<&Surface>,
        threads: Option<usize>,
        out: &mut [[f32; 4]],
        tiles: Option<&[bool]>,
    ) -> Result<(f64, f32)> {
        let atlas = self.atlas()?;
        let (pyramid, resolved) = match mode {
            Mode::Coverage => self.coverage()?,
            _ => (self.current()?, self.resolved()?),
        };
        let surface = deformed.unwrap_or(&self.surface);
        let r = camera.rotation();
        let look = glam::DVec3::new(r.x_axis.z, r.y_axis.z, r.z_axis.z);
        let blend = self.render.blend.eval(camera.position().as_vec3(), look.as_vec3());
        let req = Request {
            camera,
            mode,
            blend,
            surface,
            deformed: deformed.is_some(),
            supersample: self.settings.supersample,
            lod_bias: self.settings.lod_bias,
            tiles,
        };
        let depth = crate::threads::install(threads, || {
            recon::texture(&atlas, &self.surface, &pyramid, &resolved, &req, out)
        })??;
        Ok((depth, blend))
    }

    /// Per layer-0 cell, whether `camera` can see its quad on the surface `deformed` (else at
    /// rest).
    pub fn visible_cells(&self, deformed: Option<&Surface>, camera: &Camera) -> Vec<bool> {
        let v = self.render.visibility.get_or_init(|| Visibility::new(&self.surface));
        v.cells(deformed.unwrap_or(&self.surface), deformed.is_some(), camera)
    }

    /// Resolves the pyramid at the atlas's texels on every layer now, for `mode`'s pyramid (the
    /// coverage pyramid, or the model's for the other modes). The first texture at each new
    /// depth otherwise pays for its layers: 1.5–3 s each for a 135,000-cell model here, a stall
    /// in the middle of an interactive dolly.
    pub fn prepare(&self, mode: Mode, threads: Option<usize>) -> Result<()> {
        let atlas = self.atlas()?;
        let (pyramid, resolved) = match mode {
            Mode::Coverage => self.coverage()?,
            _ => (self.current()?, self.resolved()?),
        };
        crate::threads::install(threads, || {
            for k in 0..=self.surface.layers() {
                resolved.layer(&atlas, &self.surface, &pyramid, k);
            }
        })
    }

    /// The surface as an exportable mesh: four corners per layer-0 cell with smooth normals and
    /// atlas coordinates (origin top-left).
    pub fn textured_mesh(&self, vertices: Option<&[Vec3]>) -> Result<TexturedMesh> {
        let atlas = self.atlas()?;
        let deformed = vertices.map(|v| self.surface.deformed(v)).transpose()?;
        let surface = deformed.as_ref().unwrap_or(&self.surface);
        let n = surface.num_base_cells();
        let mut m = TexturedMesh {
            positions: Vec::with_capacity(4 * n),
            normals: Vec::with_capacity(4 * n),
            uvs: Vec::with_capacity(4 * n),
            quads: Vec::with_capacity(n),
        };
        let size = atlas.size() as f32;
        for (c, corners) in surface.cells().iter().enumerate() {
            let base = m.positions.len() as u32;
            for (k, &v) in corners.iter().enumerate() {
                m.positions.push(surface.positions()[v as usize]);
                m.normals.push(surface.vertex_normals()[v as usize]);
                m.uvs.push(atlas.atlas_uv(c as u32, CORNER_UV[k]) / size);
            }
            m.quads.push([base, base + 1, base + 2, base + 3]);
        }
        Ok(m)
    }

    /// Writes `{name}.obj`, `.mtl` and `.png` (the atlas for `camera`) into `folder`.
    pub fn export_obj(
        &self,
        folder: &Path,
        name: &str,
        camera: &Camera,
        mode: Mode,
        vertices: Option<&[Vec3]>,
    ) -> Result<Vec<PathBuf>> {
        let tex = self.texture(camera, mode, vertices, None)?;
        let mesh = self.textured_mesh(vertices)?;
        export::write_obj(folder, name, &mesh, &AtlasImage { width: tex.size, height: tex.size, rgba: &tex.rgba })
    }

    /// Writes a binary glTF with the atlas for `camera` embedded.
    pub fn export_glb(&self, path: &Path, camera: &Camera, mode: Mode, vertices: Option<&[Vec3]>) -> Result<()> {
        let tex = self.texture(camera, mode, vertices, None)?;
        let mesh = self.textured_mesh(vertices)?;
        export::write_glb(path, &mesh, &AtlasImage { width: tex.size, height: tex.size, rgba: &tex.rgba })
    }

    /// The depth of a render camera (DESIGN.md §3, analytic from projected texel areas).
    pub fn camera_depth(&self, camera: &Camera, vertices: Option<&[Vec3]>) -> Result<f64> {
        let atlas = self.atlas()?;
        let deformed = vertices.map(|v| self.surface.deformed(v)).transpose()?;
        let surface = deformed.as_ref().unwrap_or(&self.surface);
        let geometry = atlas.geometry(surface, deformed.is_some());
        Ok(recon::camera_depth(&atlas, surface, &geometry, camera, self.settings.supersample).unwrap_or(0.0))
    }

    /// Renders the textured surface from `camera` (see [`Model::texture`]) into a (w, h) RGBA
    /// float32 image, `size` defaulting to the camera's: [`Model::refill`] then [`Model::draw`],
    /// with no other refill in between.
    pub fn render(
        &self,
        camera: &Camera,
        mode: Mode,
        vertices: Option<&[Vec3]>,
        size: Option<(u32, u32)>,
        threads: Option<usize>,
    ) -> Result<(u32, u32, Vec<[f32; 4]>)> {
        let mut scratch = lock(&self.render.scratch)?;
        let deformed = vertices.map(|v| self.surface.deformed(v)).transpose()?;
        let (_, seen) = self.refill_locked(&mut scratch, camera, mode, (vertices, deformed.as_ref()), threads)?;
        // The refill filled what this camera sees: nothing is missing.
        self.draw_seen(camera, deformed.as_ref(), size, Some(seen))
    }

    /// Refills the texture for `camera` and puts it on the GPU, where [`Model::draw`] draws it
    /// (the slow half of a render: an interactive viewer refills at its own pace while it draws
    /// frames of a moving camera). Returns the camera depth and blend value.
    pub fn refill(
        &self,
        camera: &Camera,
        mode: Mode,
        vertices: Option<&[Vec3]>,
        threads: Option<usize>,
    ) -> Result<(f64, f32)> {
        let mut scratch = lock(&self.render.scratch)?;
        let deformed = vertices.map(|v| self.surface.deformed(v)).transpose()?;
        Ok(self.refill_locked(&mut scratch, camera, mode, (vertices, deformed.as_ref()), threads)?.0)
    }

    /// Refills the tiles `camera` sees into `rgba` and uploads them, on the surface the moved
    /// `vertices` make (`deformed`, made from them once by the caller); returns the camera depth
    /// and blend value, and the cells seen.
    fn refill_locked(
        &self,
        rgba: &mut Vec<[f32; 4]>,
        camera: &Camera,
        mode: Mode,
        (vertices, deformed): (Option<&[Vec3]>, Option<&Surface>),
        threads: Option<usize>,
    ) -> Result<((f64, f32), Vec<bool>)> {
        let atlas = self.atlas()?;
        rgba.resize((atlas.size() as usize).pow(2), [0.0; 4]);
        let seen = self.visible_cells(deformed, camera);
        let out = self.texture_tiles(camera, mode, deformed, threads, rgba, Some(&seen))?;
        let mut gpu = lock(&self.render.scene)?;
        if gpu.scene.is_none() {
            gpu.scene = Some(Scene::new(&self.surface, &atlas)?);
        }
        gpu.scene.as_mut().map_or(Ok(()), |s| s.upload(rgba, Some((&seen, &atlas))))?;
        gpu.filled.clone_from(&seen);
        gpu.request = Some(Refill { camera: *camera, mode, vertices: vertices.map(<[Vec3]>::to_vec), threads });
        Ok((out, seen))
    }

    /// Fills, for the last refill, the tiles of the cells in `seen` that it left out.
    fn fill_missing(&self, gpu: &mut GpuCopy, seen: &[bool]) -> Result<()> {
        let Some(req) = gpu.request.as_ref() else { return Ok(()) };
        if gpu.filled.len() != seen.len() || !self.is_built()? {
            return Ok(()); // rebuilt since (or its views changed): nothing to fill it from
        }
        let missing: Vec<bool> = seen.iter().zip(&gpu.filled).map(|(s, f)| *s && !*f).collect();
        if !missing.contains(&true) {
            return Ok(());
        }
        let atlas = self.atlas()?;
        let deformed = req.vertices.as_deref().map(|v| self.surface.deformed(v)).transpose()?;
        let (camera, mode, threads) = (req.camera, req.mode, req.threads);
        let texels = (atlas.size() as usize).pow(2);
        if gpu.fill.len() != texels {
            let items = [("a second atlas buffer", texels as u64 * 16)];
            crate::memory::check_new("filling the tiles a draw reveals", &items, "use a smaller texels_per_cell")?;
        }
        let mut fill = std::mem::take(&mut gpu.fill);
        fill.resize(texels, [0.0; 4]);
        let done = self.texture_tiles(&camera, mode, deformed.as_ref(), threads, &mut fill, Some(&missing));
        let uploaded =
            done.and_then(|_| gpu.scene.as_mut().map_or(Ok(()), |s| s.upload(&fill, Some((&missing, &atlas)))));
        gpu.fill = fill;
        uploaded?;
        for (f, m) in gpu.filled.iter_mut().zip(&missing) {
            *f |= *m;
        }
        Ok(())
    }

    /// Draws the surface from `camera` with the texture last refilled — by [`Model::render`] or
    /// [`Model::refill`], for whichever camera and mode — into a (w, h) RGBA float32 image.
    /// `vertices` move the surface as for [`Model::texture`].
    pub fn draw(
        &self,
        camera: &Camera,
        vertices: Option<&[Vec3]>,
        size: Option<(u32, u32)>,
    ) -> Result<(u32, u32, Vec<[f32; 4]>)> {
        let deformed = vertices.map(|v| self.surface.deformed(v)).transpose()?;
        self.draw_seen(camera, deformed.as_ref(), size, None)
    }

    /// [`Model::draw`] on the surface `deformed` (else at rest) of the cells `seen` (given where a
    /// refill for this camera just found them).
    fn draw_seen(
        &self,
        camera: &Camera,
        deformed: Option<&Surface>,
        size: Option<(u32, u32)>,
        seen: Option<Vec<bool>>,
    ) -> Result<(u32, u32, Vec<[f32; 4]>)> {
        let seen = seen.unwrap_or_else(|| self.visible_cells(deformed, camera));
        let mut gpu = lock(&self.render.scene)?;
        self.fill_missing(&mut gpu, &seen)?;
        let atlas = self.atlas()?;
        match gpu.scene.as_mut() {
            Some(s) if s.is_filled() => s.draw(camera, size, deformed.map(|d| (d, &*atlas)), Some(&seen)),
            _ => Err(Error::Value("no texture to draw yet: refill one first (or render)".into())),
        }
    }
}
