//! Id rasterisation of a surface's layer-0 cells through wgpu (DESIGN.md §3).
//!
//! The real mesh is drawn at s× the image resolution with a depth test; each id pixel gets the
//! layer-0 cell and its (u, v), from which every layer's cell follows. Ids larger than the adapter's
//! texture limit (or `max_tile`) are drawn in tiles by offsetting the projection.

use super::context::{Gpu, gpu};
use super::readback::{Staging, read_texture_with};
use crate::error::{Error, Result};
use crate::geometry::camera::Camera;
use crate::geometry::surface::Surface;
use glam::{DMat4, DVec3, DVec4, Vec4};
use std::collections::HashMap;
use std::sync::{Arc, Mutex, OnceLock};

/// Supersampling factors allowed (the report uses 2).
pub const SUPERSAMPLE_RANGE: std::ops::RangeInclusive<u32> = 1..=4;

/// Largest tile drawn at once: 2048² Rgba32Uint is 64 MiB on the GPU and as much to read back.
pub const DEFAULT_MAX_TILE: u32 = 2048;

use super::DEPTH_FORMAT;

/// What each id pixel records.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Output {
    /// (cell + 1, u bits, v bits, camera z bits): 16 bytes per id pixel.
    Full,
    /// (cell + 1, u and v as 16-bit unorm): 8 bytes, all a view needs.
    Compact,
}

impl Output {
    fn format(self) -> wgpu::TextureFormat {
        match self {
            Output::Full => wgpu::TextureFormat::Rgba32Uint,
            Output::Compact => wgpu::TextureFormat::Rg32Uint,
        }
    }
    fn bytes(self) -> u32 {
        match self {
            Output::Full => 16,
            Output::Compact => 8,
        }
    }
    fn entry(self) -> &'static str {
        match self {
            Output::Full => "fs_full",
            Output::Compact => "fs_ids",
        }
    }
}

/// How the cells are drawn.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
enum Geometry {
    /// Each cell as its own two triangles (any mesh).
    Cells,
    /// The input triangles, cells found from barycentrics (triangle meshes).
    Triangles,
}

struct Pipeline {
    pipeline: wgpu::RenderPipeline,
    layout: wgpu::BindGroupLayout,
}

type PipelineCache = Mutex<HashMap<(Geometry, Output), Arc<Pipeline>>>;
static PIPELINES: OnceLock<PipelineCache> = OnceLock::new();

fn pipeline(gpu: &Gpu, geometry: Geometry, output: Output) -> Result<Arc<Pipeline>> {
    let cache = PIPELINES.get_or_init(|| Mutex::new(HashMap::new()));
    let mut cache = cache.lock().map_err(|_| Error::Gpu("pipeline cache lock poisoned".into()))?;
    if let Some(p) = cache.get(&(geometry, output)) {
        return Ok(p.clone());
    }
    let p = gpu.scoped("creating the id pipeline", || Ok(Arc::new(create_pipeline(gpu, geometry, output))))?;
    cache.insert((geometry, output), p.clone());
    Ok(p)
}

fn create_pipeline(gpu: &Gpu, geometry: Geometry, output: Output) -> Pipeline {
    let device = &gpu.device;
    let source = match geometry {
        Geometry::Cells => include_str!("raster.wgsl"),
        Geometry::Triangles => include_str!("raster_triangles.wgsl"),
    };
    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some("vdtex raster"),
        source: wgpu::ShaderSource::Wgsl(source.into()),
    });
    let storage = |binding| wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::VERTEX,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Storage { read_only: true },
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    };
    let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some("vdtex raster"),
        entries: &[
            wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::VERTEX,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Uniform,
                    has_dynamic_offset: false,
                    min_binding_size: None,
                },
                count: None,
            },
            storage(1),
            storage(2),
        ],
    });
    let pl = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some("vdtex raster"),
        bind_group_layouts: &[Some(&layout)],
        immediate_size: 0,
    });
    let pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some("vdtex raster"),
        layout: Some(&pl),
        vertex: wgpu::VertexState {
            module: &module,
            entry_point: Some("vs_main"),
            compilation_options: Default::default(),
            buffers: &[],
        },
        // No culling: open meshes are seen from both sides, and orientation may be inconsistent.
        primitive: wgpu::PrimitiveState { cull_mode: None, ..Default::default() },
        depth_stencil: Some(super::reversed_z_depth()),
        multisample: Default::default(),
        fragment: Some(wgpu::FragmentState {
            module: &module,
            entry_point: Some(output.entry()),
            compilation_options: Default::default(),
            targets: &[Some(wgpu::ColorTargetState {
                format: output.format(),
                blend: None,
                write_mask: wgpu::ColorWrites::ALL,
            })],
        }),
        multiview_mask: None,
        cache: None,
    });
    Pipeline { pipeline, layout }
}

/// A surface's cells uploaded to the GPU. Positions are stored relative to `origin` so that f32
/// keeps its precision for meshes far from the world origin (DTU is in millimetres at z ≈ 640).
pub struct GpuMesh {
    positions: wgpu::Buffer,
    /// Cells (4 corner indices each), or triangles (3 indices and padding) for triangle meshes.
    primitives: wgpu::Buffer,
    geometry: Geometry,
    /// Vertices drawn: 6 per cell or 3 per triangle.
    vertices: u32,
    origin: DVec3,
    near: f64,
}

impl GpuMesh {
    pub fn new(surface: &Surface) -> Result<GpuMesh> {
        let gpu = gpu()?;
        let (lo, hi) =
            surface.positions().iter().fold((DVec3::splat(f64::MAX), DVec3::splat(f64::MIN)), |(lo, hi), p| {
                (lo.min(p.as_dvec3()), hi.max(p.as_dvec3()))
            });
        let origin = 0.5 * (lo + hi);
        let pos: Vec<Vec4> =
            surface.positions().iter().map(|p| (p.as_dvec3() - origin).as_vec3().extend(1.0)).collect();
        let (geometry, prims, vertices): (Geometry, Vec<[u32; 4]>, u32) = match surface.triangles() {
            Some(t) => (Geometry::Triangles, t.iter().map(|t| [t[0], t[1], t[2], 0]).collect(), 3 * t.len() as u32),
            None => (Geometry::Cells, surface.cells().to_vec(), 6 * surface.num_base_cells() as u32),
        };
        let max = gpu.limits.max_storage_buffer_binding_size as u64;
        let bytes = (pos.len().max(prims.len()) * 16) as u64;
        if bytes > max {
            return Err(Error::Gpu(format!(
                "the surface needs a {bytes}-byte GPU buffer but the adapter allows {max}"
            )));
        }
        gpu.scoped("uploading the surface", || {
            let make = |label, data: &[u8]| {
                let b = gpu.device.create_buffer(&wgpu::BufferDescriptor {
                    label: Some(label),
                    size: data.len() as u64,
                    usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
                    mapped_at_creation: false,
                });
                gpu.queue.write_buffer(&b, 0, data);
                b
            };
            Ok(GpuMesh {
                positions: make("vdtex positions", bytemuck::cast_slice(&pos)),
                primitives: make("vdtex cells", bytemuck::cast_slice(&prims)),
                geometry,
                vertices,
                origin,
                near: 1e-5 * (hi - lo).length().max(f64::MIN_POSITIVE),
            })
        })
    }
}

/// A whole id buffer of (W·s) × (H·s) id pixels, row-major, in the packing of [`Tile`].
pub struct Raster {
    pub width: u32,
    pub height: u32,
    pub ids: Vec<[u32; 4]>,
}

impl Raster {
    /// Layer-0 cell of id pixel `i`, `None` for background.
    #[inline]
    pub fn cell(&self, i: usize) -> Option<u32> {
        self.ids[i][0].checked_sub(1)
    }
    #[inline]
    pub fn uv(&self, i: usize) -> [f32; 2] {
        [f32::from_bits(self.ids[i][1]), f32::from_bits(self.ids[i][2])]
    }
    /// Camera-space z of id pixel `i` (0 for background).
    #[inline]
    pub fn depth(&self, i: usize) -> f32 {
        f32::from_bits(self.ids[i][3])
    }
}

/// clip = M · (p − origin, 1) for the id pixels [x0, x0 + tw) × [y0, y0 + th) at s× resolution:
/// id pixel (x, y) has its centre at image pixel ((x + 0.5)/s, (y + 0.5)/s). Depth is reversed
/// (near / z: larger is closer), precise at every distance.
pub(crate) fn clip_from_world(
    camera: &Camera,
    s: u32,
    (origin, near): (DVec3, f64),
    (x0, y0, tw, th): (u32, u32, u32, u32),
) -> DMat4 {
    let s = s as f64;
    let (tw, th) = (tw as f64, th as f64);
    let r = camera.rotation();
    let t = r * origin + camera.t();
    let view = DMat4::from_cols(r.x_axis.extend(0.0), r.y_axis.extend(0.0), r.z_axis.extend(0.0), t.extend(1.0));
    // Rows of the projection acting on camera coordinates (x, y, z, 1).
    let row0 = DVec4::new(
        2.0 * s * camera.fx() / tw,
        2.0 * s * camera.skew() / tw,
        2.0 * (s * camera.cx() - x0 as f64) / tw - 1.0,
        0.0,
    );
    let row1 = DVec4::new(0.0, -2.0 * s * camera.fy() / th, 1.0 - 2.0 * (s * camera.cy() - y0 as f64) / th, 0.0);
    let row2 = DVec4::new(0.0, 0.0, 0.0, near);
    let row3 = DVec4::new(0.0, 0.0, 1.0, 0.0);
    DMat4::from_cols(row0, row1, row2, row3).transpose() * view
}

fn check_supersample(s: u32) -> Result<()> {
    if !SUPERSAMPLE_RANGE.contains(&s) {
        return Err(Error::Value(format!("supersample must be in 1..=4, got {s}")));
    }
    Ok(())
}

/// Id pixels of one tile row (or a whole tile) in one of the [`Output`] packings.
#[derive(Clone, Copy)]
pub enum Ids<'a> {
    /// (cell + 1 or 0, u bits, v bits, camera z bits).
    Full(&'a [[u32; 4]]),
    /// (cell + 1 or 0, u | v << 16 as 16-bit unorm).
    Compact(&'a [[u32; 2]]),
}

/// Decodes a compact id pixel into (cell, u, v).
#[inline]
pub fn decode_compact(id: [u32; 2]) -> Option<(u32, f32, f32)> {
    let c = id[0].checked_sub(1)?;
    Some((c, (id[1] & 0xffff) as f32 / 65535.0, (id[1] >> 16) as f32 / 65535.0))
}

/// One rendered tile, borrowed from the mapped readback: id pixel (x0 + x, y0 + y) is element x
/// of `row(y)`.
pub struct Tile<'a> {
    pub x0: u32,
    pub y0: u32,
    pub width: u32,
    pub height: u32,
    bytes: &'a [u8],
    pitch: usize,
    output: Output,
}

impl<'a> Tile<'a> {
    /// Row y (0..height) of the tile, `width` elements.
    pub fn row(&self, y: u32) -> Result<Ids<'a>> {
        let start = y as usize * self.pitch;
        let row = &self.bytes[start..start + (self.width * self.output.bytes()) as usize];
        let bad = |_| Error::Gpu("readback: misaligned id buffer".into());
        Ok(match self.output {
            Output::Full => Ids::Full(bytemuck::try_cast_slice(row).map_err(bad)?),
            Output::Compact => Ids::Compact(bytemuck::try_cast_slice(row).map_err(bad)?),
        })
    }
}

/// The textures and staging buffer of one tile size, reused across calls (allocating 64 MiB
/// buffers per call costs page faults on every use).
struct Target {
    key: (Output, u32, u32),
    id_view: wgpu::TextureView,
    id_tex: wgpu::Texture,
    depth_view: wgpu::TextureView,
    uniforms: wgpu::Buffer,
    staging: Staging,
}

/// Idle targets; one in use is taken out, so concurrent calls never share one.
static TARGETS: Mutex<Vec<Target>> = Mutex::new(Vec::new());
const KEEP_TARGETS: usize = 2;

fn take_target(gpu: &Gpu, key: (Output, u32, u32)) -> Result<Target> {
    if let Ok(mut t) = TARGETS.lock() {
        if let Some(i) = t.iter().position(|t| t.key == key) {
            return Ok(t.swap_remove(i));
        }
    }
    let (output, tw, th) = key;
    gpu.scoped("creating the id buffer", || {
        let tex = |label, format, usage| super::texture_2d(&gpu.device, label, (tw, th), format, usage);
        let id_tex =
            tex("vdtex ids", output.format(), wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC);
        let depth_tex = tex("vdtex depth", DEPTH_FORMAT, wgpu::TextureUsages::RENDER_ATTACHMENT);
        let uniforms = gpu.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("vdtex raster uniforms"),
            size: 64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let staging = Staging::new(gpu, Staging::bytes_for(&id_tex, output.bytes()));
        Ok(Target {
            key,
            id_view: id_tex.create_view(&Default::default()),
            id_tex,
            depth_view: depth_tex.create_view(&Default::default()),
            uniforms,
            staging,
        })
    })
}

fn give_back(target: Target) {
    if let Ok(mut t) = TARGETS.lock() {
        t.push(target);
        if t.len() > KEEP_TARGETS {
            t.remove(0);
        }
    }
}

/// The camera's image size × the supersample `s`, refused where a side passes u32.
fn id_buffer_size(camera: &Camera, s: u32) -> Result<(u32, u32)> {
    let (w, h) = camera.size();
    let (w, h) = (u64::from(w) * u64::from(s), u64::from(h) * u64::from(s));
    match (u32::try_from(w), u32::try_from(h)) {
        (Ok(w), Ok(h)) => Ok((w, h)),
        _ => Err(Error::Value(format!("the id buffer ({w}×{h}) is too large"))),
    }
}

/// Rasterises `mesh` from `camera` at `s`× resolution, tile by tile, handing each tile to `sink`
/// in row-major tile order. `max_tile` bounds the tile side (clamped to the adapter's limit).
pub fn rasterize_tiles(
    mesh: &GpuMesh,
    camera: &Camera,
    s: u32,
    max_tile: u32,
    output: Output,
    mut sink: impl FnMut(&Tile<'_>) -> Result<()>,
) -> Result<()> {
    check_supersample(s)?;
    let gpu = gpu()?;
    let p = pipeline(gpu, mesh.geometry, output)?;
    let (w, h) = id_buffer_size(camera, s)?;
    let tile = max_tile.clamp(16, gpu.limits.max_texture_dimension_2d);
    let (tw, th) = (w.min(tile), h.min(tile));
    let target = take_target(gpu, (output, tw, th))?;
    let bind = gpu.device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("vdtex raster"),
        layout: &p.layout,
        entries: &[
            wgpu::BindGroupEntry { binding: 0, resource: target.uniforms.as_entire_binding() },
            wgpu::BindGroupEntry { binding: 1, resource: mesh.positions.as_entire_binding() },
            wgpu::BindGroupEntry { binding: 2, resource: mesh.primitives.as_entire_binding() },
        ],
    });
    let result = (|| {
        for y0 in (0..h).step_by(th as usize) {
            for x0 in (0..w).step_by(tw as usize) {
                let m = clip_from_world(camera, s, (mesh.origin, mesh.near), (x0, y0, tw, th)).as_mat4();
                // Crop the tile where it runs past the id buffer's right or bottom edge.
                let (cw, ch) = ((w - x0).min(tw), (h - y0).min(th));
                gpu.scoped("rasterising", || {
                    gpu.queue.write_buffer(&target.uniforms, 0, bytemuck::cast_slice(&m.to_cols_array()));
                    let mut enc = gpu.device.create_command_encoder(&Default::default());
                    draw(&mut enc, &target, &p.pipeline, &bind, mesh.vertices);
                    gpu.queue.submit([enc.finish()]);
                    read_texture_with(gpu, &target.id_tex, output.bytes(), &target.staging, |bytes, pitch| {
                        sink(&Tile { x0, y0, width: cw, height: ch, bytes, pitch, output })
                    })?
                })?;
            }
        }
        Ok(())
    })();
    give_back(target);
    result
}

fn draw(
    enc: &mut wgpu::CommandEncoder,
    t: &Target,
    pipeline: &wgpu::RenderPipeline,
    bind: &wgpu::BindGroup,
    vertices: u32,
) {
    let mut pass = enc.begin_render_pass(&wgpu::RenderPassDescriptor {
        label: Some("vdtex ids"),
        color_attachments: &[Some(wgpu::RenderPassColorAttachment {
            view: &t.id_view,
            depth_slice: None,
            resolve_target: None,
            ops: wgpu::Operations { load: wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT), store: wgpu::StoreOp::Store },
        })],
        depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
            view: &t.depth_view,
            depth_ops: Some(wgpu::Operations { load: wgpu::LoadOp::Clear(0.0), store: wgpu::StoreOp::Discard }),
            stencil_ops: None,
        }),
        timestamp_writes: None,
        occlusion_query_set: None,
        multiview_mask: None,
    });
    pass.set_pipeline(pipeline);
    pass.set_bind_group(0, bind, &[]);
    pass.draw(0..vertices, 0..1);
}

/// Rasterises into one id buffer of (W·s) × (H·s) pixels.
pub fn rasterize(mesh: &GpuMesh, camera: &Camera, s: u32, max_tile: u32) -> Result<Raster> {
    check_supersample(s)?;
    let (w, h) = id_buffer_size(camera, s)?;
    // The id pixels, and the caller's copy of them (an array for Python).
    let bytes = u64::from(w) * u64::from(h) * 16;
    crate::memory::check_new(
        &format!("the {w}×{h} id buffer"),
        &[("id pixels", bytes), ("their copy", bytes)],
        "rasterise a smaller camera or a lower supersample",
    )?;
    let mut ids = vec![[0u32; 4]; w as usize * h as usize];
    rasterize_tiles(mesh, camera, s, max_tile, Output::Full, |t| {
        for y in 0..t.height {
            let Ids::Full(row) = t.row(y)? else { return Err(Error::Gpu("expected full id pixels".into())) };
            let dst = (t.y0 + y) as usize * w as usize + t.x0 as usize;
            ids[dst..dst + row.len()].copy_from_slice(row);
        }
        Ok(())
    })?;
    Ok(Raster { width: w, height: h, ids })
}
