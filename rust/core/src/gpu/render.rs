//! Textured rendering (DESIGN.md §5): the surface's layer-0 cells, each as the two triangles of
//! its parameterisation with atlas coordinates at the corners, drawn with a depth test and
//! bilinear filtering of the atlas into an RGBA float32 image with a transparent background.

use super::context::{Gpu, gpu};
use super::raster::clip_from_world;
use super::readback::{Staging, map, read_texture_with};
use crate::error::{Error, Result};
use crate::geometry::atlas::Atlas;
use crate::geometry::camera::Camera;
use crate::geometry::surface::{CORNER_UV, Surface};
use glam::DVec3;
use std::sync::OnceLock;

const COLOR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba32Float;
use super::{DEPTH_FORMAT, texture_2d};

struct Pipeline {
    pipeline: wgpu::RenderPipeline,
    layout: wgpu::BindGroupLayout,
}

static PIPELINE: OnceLock<Pipeline> = OnceLock::new();

fn pipeline(gpu: &Gpu) -> Result<&'static Pipeline> {
    if let Some(p) = PIPELINE.get() {
        return Ok(p);
    }
    let p = gpu.scoped("creating the render pipeline", || Ok(create_pipeline(gpu)))?;
    Ok(PIPELINE.get_or_init(|| p))
}

fn create_pipeline(gpu: &Gpu) -> Pipeline {
    let device = &gpu.device;
    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some("vdtex render"),
        source: wgpu::ShaderSource::Wgsl(include_str!("render.wgsl").into()),
    });
    let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some("vdtex render"),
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
            wgpu::BindGroupLayoutEntry {
                binding: 1,
                visibility: wgpu::ShaderStages::FRAGMENT,
                ty: wgpu::BindingType::Texture {
                    sample_type: wgpu::TextureSampleType::Float { filterable: false },
                    view_dimension: wgpu::TextureViewDimension::D2,
                    multisampled: false,
                },
                count: None,
            },
        ],
    });
    let pl = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some("vdtex render"),
        bind_group_layouts: &[Some(&layout)],
        immediate_size: 0,
    });
    let pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some("vdtex render"),
        layout: Some(&pl),
        vertex: wgpu::VertexState {
            module: &module,
            entry_point: Some("vs_main"),
            compilation_options: Default::default(),
            buffers: &[Some(wgpu::VertexBufferLayout {
                array_stride: 20,
                step_mode: wgpu::VertexStepMode::Vertex,
                attributes: &wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x2],
            })],
        },
        // No culling: open meshes are seen from both sides.
        primitive: wgpu::PrimitiveState { cull_mode: None, ..Default::default() },
        depth_stencil: Some(super::reversed_z_depth()),
        multisample: Default::default(),
        fragment: Some(wgpu::FragmentState {
            module: &module,
            entry_point: Some("fs_main"),
            compilation_options: Default::default(),
            targets: &[Some(wgpu::ColorTargetState {
                format: COLOR_FORMAT,
                blend: None,
                write_mask: wgpu::ColorWrites::ALL,
            })],
        }),
        multiview_mask: None,
        cache: None,
    });
    Pipeline { pipeline, layout }
}

/// Corner vertices (position relative to `origin`, atlas texel coordinates) of every layer-0
/// cell, in the order [`indices`] draws them.
fn vertices(surface: &Surface, atlas: &Atlas, origin: DVec3) -> Vec<[f32; 5]> {
    let mut v = Vec::with_capacity(surface.num_base_cells() * 4);
    for (c, corners) in surface.cells().iter().enumerate() {
        for (k, &vi) in corners.iter().enumerate() {
            let p = (surface.positions()[vi as usize].as_dvec3() - origin).as_vec3();
            let uv = atlas.atlas_uv(c as u32, CORNER_UV[k]);
            v.push([p.x, p.y, p.z, uv.x, uv.y]);
        }
    }
    v
}

/// Triangles (P00, P10, P11) and (P00, P11, P01) of each cell, as in the parameterisation.
fn indices(cells: usize) -> Vec<u32> {
    (0..cells as u32).flat_map(|c| [0, 1, 2, 0, 2, 3].map(|i| 4 * c + i)).collect()
}

/// Refuses a render whose image would not fit before anything is made for it: the float RGBA
/// target and its depth (system memory on a software adapter), the readback buffer, which the
/// adapter caps at `max_buffer`, and the returned pixels. Without it a 16384² render (4 GiB of
/// float pixels) failed as "Texture ... is invalid".
fn check_render_memory(w: u32, h: u32, max_buffer: u64) -> Result<()> {
    let pixels = u64::from(w) * u64::from(h);
    let readback = pixels * 16;
    if readback > max_buffer {
        return Err(Error::Memory(format!(
            "rendering {w}×{h} reads back {} of float RGBA pixels, more than the adapter's largest buffer ({}); \
             render a smaller size",
            crate::memory::human(readback),
            crate::memory::human(max_buffer)
        )));
    }
    let items = [("target and depth", pixels * 20), ("readback", readback), ("pixels", readback)];
    crate::memory::check_new(&format!("rendering {w}×{h}"), &items, "render a smaller size")
}

/// What the GPU keeps of a model between renders: the surface's corner vertices and triangles and
/// the atlas texture, refilled in place frame after frame. Building them for every frame (and
/// uploading the vertices again) cost 180 ms of a 220 ms render of a 135,000-cell model.
pub struct Scene {
    vertices: wgpu::Buffer,
    indices: wgpu::Buffer,
    count: u32,
    /// The triangles of the cells a draw's camera can see, rewritten per draw: lavapipe's vertex
    /// work for every triangle was most of a draw of a big mesh.
    visible: wgpu::Buffer,
    atlas: wgpu::Texture,
    atlas_view: wgpu::TextureView,
    /// Mapped and refilled for each upload: `write_texture` took a fresh staging buffer each
    /// time, and faulting in its 54 MiB (a 1840² atlas) cost more than the copies.
    upload: wgpu::Buffer,
    /// The vertices are relative to the bounding box's centre (f32 precision far from the origin).
    origin: DVec3,
    near: f64,
    /// Whether the atlas texture holds a texture yet.
    filled: bool,
    /// The colour and depth targets and the readback buffer of the last draw's size, kept for
    /// the next draw: fresh ones cost their pages' first touch every frame.
    targets: Option<Targets>,
}

/// What a draw of one size renders into and reads back through.
struct Targets {
    size: (u32, u32),
    color: wgpu::Texture,
    color_view: wgpu::TextureView,
    depth_view: wgpu::TextureView,
    staging: Staging,
}

impl Targets {
    fn new(gpu: &Gpu, size: (u32, u32)) -> Targets {
        let d = &gpu.device;
        let usage = wgpu::TextureUsages::RENDER_ATTACHMENT;
        let color = texture_2d(d, "vdtex render target", size, COLOR_FORMAT, usage | wgpu::TextureUsages::COPY_SRC);
        let depth = texture_2d(d, "vdtex render depth", size, DEPTH_FORMAT, usage);
        let staging = Staging::new(gpu, Staging::bytes_for(&color, 16));
        let (color_view, depth_view) = (color.create_view(&Default::default()), depth.create_view(&Default::default()));
        Targets { size, color, color_view, depth_view, staging }
    }
}

impl Scene {
    /// Uploads the (undeformed) surface's vertices and makes an empty atlas texture.
    pub fn new(surface: &Surface, atlas: &Atlas) -> Result<Scene> {
        let gpu = gpu()?;
        let a = atlas.size();
        let max = gpu.limits.max_texture_dimension_2d;
        if a > max {
            return Err(Error::Gpu(format!("a {a}×{a} atlas: the adapter allows textures up to {max}×{max}")));
        }
        let cells = surface.num_base_cells() as u64;
        let items = [
            ("atlas texture", u64::from(a).pow(2) * 16),
            ("atlas upload", u64::from(a).pow(2) * 16),
            ("vertices", cells * 80),
            ("triangles", cells * 24),
            ("visible triangles", cells * 24),
        ];
        crate::memory::check_new("the render's GPU copy of the model", &items, "use a smaller texels_per_cell")?;
        let (lo, hi) =
            surface.positions().iter().fold((DVec3::splat(f64::MAX), DVec3::splat(f64::MIN)), |(lo, hi), p| {
                (lo.min(p.as_dvec3()), hi.max(p.as_dvec3()))
            });
        let origin = 0.5 * (lo + hi);
        let near = 1e-5 * (hi - lo).length().max(f64::MIN_POSITIVE);
        let idx = indices(surface.num_base_cells());
        gpu.scoped("uploading the model for rendering", || {
            use wgpu::util::DeviceExt;
            let d = &gpu.device;
            let vertices = d.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("vdtex render vertices"),
                contents: bytemuck::cast_slice(&vertices(surface, atlas, origin)),
                usage: wgpu::BufferUsages::VERTEX,
            });
            let indices = d.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("vdtex render indices"),
                contents: bytemuck::cast_slice(&idx),
                usage: wgpu::BufferUsages::INDEX,
            });
            let atlas = texture_2d(
                d,
                "vdtex atlas",
                (a, a),
                COLOR_FORMAT,
                wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
            );
            let atlas_view = atlas.create_view(&Default::default());
            let upload = d.create_buffer(&wgpu::BufferDescriptor {
                label: Some("vdtex atlas upload"),
                size: u64::from(wgpu::util::align_to(a * 16, wgpu::COPY_BYTES_PER_ROW_ALIGNMENT)) * u64::from(a),
                usage: wgpu::BufferUsages::MAP_WRITE | wgpu::BufferUsages::COPY_SRC,
                mapped_at_creation: false,
            });
            let count = idx.len() as u32;
            let visible = d.create_buffer(&wgpu::BufferDescriptor {
                label: Some("vdtex render visible indices"),
                size: (idx.len() as u64 * 4).max(4),
                usage: wgpu::BufferUsages::INDEX | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            Ok(Scene {
                vertices,
                indices,
                count,
                visible,
                atlas,
                atlas_view,
                upload,
                origin,
                near,
                filled: false,
                targets: None,
            })
        })
    }

    /// Replaces the atlas texture's texels with `rgba` (size², row-major): all of them, or with
    /// `tiles` those of the layer-0 cells it marks (the staging buffer keeps the others' bytes
    /// from earlier uploads, and only the rows of tiles holding a changed one are copied).
    pub fn upload(&mut self, rgba: &[[f32; 4]], tiles: Option<(&[bool], &Atlas)>) -> Result<()> {
        let a = self.atlas.width();
        if rgba.len() != (a * a) as usize {
            return Err(Error::Value(format!("atlas has {} texels, expected {a}×{a}", rgba.len())));
        }
        let gpu = gpu()?;
        let padded = wgpu::util::align_to(a * 16, wgpu::COPY_BYTES_PER_ROW_ALIGNMENT);
        // Bands of atlas rows to copy: (first row, rows).
        let bands: Vec<(u32, u32)> = match tiles {
            None => vec![(0, a)],
            Some((t, atlas)) => {
                let side = atlas.tile();
                let mut rows: Vec<u32> =
                    (0..t.len() as u32).filter(|&c| t[c as usize]).map(|c| atlas.tile_origin(c).1).collect();
                rows.dedup(); // cells in order: a tile row's cells are consecutive
                rows.into_iter().map(|y| (y, side.min(a - y))).collect()
            }
        };
        if bands.is_empty() {
            self.filled = true;
            return Ok(());
        }
        gpu.scoped("uploading the texture", || {
            let slice = self.upload.slice(..);
            map(gpu, &slice, wgpu::MapMode::Write, "upload")?;
            {
                let mut mapped = slice.get_mapped_range_mut().map_err(|e| Error::Gpu(format!("upload: {e}")))?;
                let bytes = bytemuck::cast_slice::<_, u8>(rgba);
                let (row, padded) = (a as usize * 16, padded as usize);
                match tiles {
                    None => {
                        for (y, src) in bytes.chunks_exact(row).enumerate() {
                            mapped.slice(y * padded..y * padded + row).copy_from_slice(src);
                        }
                    }
                    Some((t, atlas)) => {
                        let side = atlas.tile() as usize;
                        for c in (0..t.len()).filter(|&c| t[c]) {
                            let (x0, y0) = atlas.tile_origin(c as u32);
                            let (x0, y0) = (x0 as usize * 16, y0 as usize);
                            for y in y0..y0 + side {
                                let src = &bytes[y * row + x0..y * row + x0 + side * 16];
                                mapped.slice(y * padded + x0..y * padded + x0 + side * 16).copy_from_slice(src);
                            }
                        }
                    }
                }
            }
            self.upload.unmap();
            let mut enc = gpu.device.create_command_encoder(&Default::default());
            for &(y, rows) in &bands {
                enc.copy_buffer_to_texture(
                    wgpu::TexelCopyBufferInfo {
                        buffer: &self.upload,
                        layout: wgpu::TexelCopyBufferLayout {
                            offset: u64::from(y) * u64::from(padded),
                            bytes_per_row: Some(padded),
                            rows_per_image: Some(rows),
                        },
                    },
                    wgpu::TexelCopyTextureInfo {
                        texture: &self.atlas,
                        mip_level: 0,
                        origin: wgpu::Origin3d { x: 0, y, z: 0 },
                        aspect: wgpu::TextureAspect::All,
                    },
                    wgpu::Extent3d { width: a, height: rows, depth_or_array_layers: 1 },
                );
            }
            gpu.submit_and_wait(enc.finish())
        })?;
        self.filled = true;
        Ok(())
    }

    /// Whether [`Scene::upload`] has put a texture into the atlas yet.
    pub fn is_filled(&self) -> bool {
        self.filled
    }

    /// Draws the surface with the atlas texture from `camera` into a (w, h) RGBA float32 image,
    /// `size` defaulting to the camera's (the camera is scaled to it otherwise). `deformed`
    /// (the same cells, moved) is drawn instead of the uploaded vertices. With `cells`, only the
    /// layer-0 cells it marks are drawn (those the camera can see: the image is the same).
    pub fn draw(
        &mut self,
        camera: &Camera,
        size: Option<(u32, u32)>,
        deformed: Option<(&Surface, &Atlas)>,
        cells: Option<&[bool]>,
    ) -> Result<(u32, u32, Vec<[f32; 4]>)> {
        let camera = match size {
            Some(s) => camera.resized(s)?,
            None => *camera,
        };
        let (w, h) = camera.size();
        let gpu = gpu()?;
        check_render_memory(w, h, gpu.limits.max_buffer_size)?;
        let max = gpu.limits.max_texture_dimension_2d;
        if w > max || h > max {
            return Err(Error::Gpu(format!("rendering {w}×{h}: the adapter allows textures up to {max}×{max}")));
        }
        let p = pipeline(gpu)?;
        let moved = deformed.map(|(s, a)| vertices(s, a, self.origin));
        let m = clip_from_world(&camera, 1, (self.origin, self.near), (0, 0, w, h)).as_mat4();
        let targets = match self.targets.take() {
            Some(t) if t.size == (w, h) => t,
            _ => gpu.scoped("making the render targets", || Ok(Targets::new(gpu, (w, h))))?,
        };
        let out = gpu.scoped("rendering", || {
            use wgpu::util::DeviceExt;
            let d = &gpu.device;
            let moved = moved.as_ref().map(|v| {
                d.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                    label: Some("vdtex render moved vertices"),
                    contents: bytemuck::cast_slice(v),
                    usage: wgpu::BufferUsages::VERTEX,
                })
            });
            let ub = d.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("vdtex render uniforms"),
                contents: bytemuck::cast_slice(&m.to_cols_array()),
                usage: wgpu::BufferUsages::UNIFORM,
            });
            let bind = d.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("vdtex render"),
                layout: &p.layout,
                entries: &[
                    wgpu::BindGroupEntry { binding: 0, resource: ub.as_entire_binding() },
                    wgpu::BindGroupEntry { binding: 1, resource: wgpu::BindingResource::TextureView(&self.atlas_view) },
                ],
            });
            let (color_view, depth_view) = (&targets.color_view, &targets.depth_view);
            let (indices, count) = match cells {
                Some(c) => {
                    let idx: Vec<u32> = (0..c.len() as u32)
                        .filter(|&i| c[i as usize])
                        .flat_map(|i| [0, 1, 2, 0, 2, 3].map(|q| 4 * i + q))
                        .collect();
                    if !idx.is_empty() {
                        gpu.queue.write_buffer(&self.visible, 0, bytemuck::cast_slice(&idx));
                    }
                    (&self.visible, idx.len() as u32)
                }
                None => (&self.indices, self.count),
            };
            let mut enc = d.create_command_encoder(&Default::default());
            {
                let mut pass = enc.begin_render_pass(&wgpu::RenderPassDescriptor {
                    label: Some("vdtex render"),
                    color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                        view: color_view,
                        depth_slice: None,
                        resolve_target: None,
                        ops: wgpu::Operations {
                            load: wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT),
                            store: wgpu::StoreOp::Store,
                        },
                    })],
                    depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                        view: depth_view,
                        depth_ops: Some(wgpu::Operations {
                            load: wgpu::LoadOp::Clear(0.0),
                            store: wgpu::StoreOp::Discard,
                        }),
                        stencil_ops: None,
                    }),
                    timestamp_writes: None,
                    occlusion_query_set: None,
                    multiview_mask: None,
                });
                pass.set_pipeline(&p.pipeline);
                pass.set_bind_group(0, &bind, &[]);
                pass.set_vertex_buffer(0, moved.as_ref().unwrap_or(&self.vertices).slice(..));
                if count > 0 {
                    pass.set_index_buffer(indices.slice(..), wgpu::IndexFormat::Uint32);
                    pass.draw_indexed(0..count, 0, 0..1);
                }
            }
            gpu.submit_and_wait(enc.finish())?;
            // Rows straight into the image (one copy, no intermediate byte vector).
            read_texture_with(gpu, &targets.color, 16, &targets.staging, |data, padded| {
                let row = w as usize * 16;
                let mut out = vec![[0.0f32; 4]; (w * h) as usize];
                let bytes: &mut [u8] = bytemuck::cast_slice_mut(&mut out);
                for y in 0..h as usize {
                    bytes[y * row..(y + 1) * row].copy_from_slice(&data[y * padded..y * padded + row]);
                }
                out
            })
        });
        self.targets = Some(targets);
        Ok((w, h, out?))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_render_that_would_not_fit_is_refused_with_its_size() {
        assert!(check_render_memory(640, 480, 1 << 30).is_ok());
        let e = check_render_memory(16384, 16384, 1 << 30).unwrap_err().to_string();
        assert!(
            e.contains("rendering 16384×16384 reads back 4.0 GiB") && e.contains("largest buffer (1.0 GiB)"),
            "{e}"
        );
        if crate::memory::available().is_some() {
            let e = check_render_memory(1 << 20, 1 << 20, u64::MAX).unwrap_err().to_string();
            assert!(e.contains("rendering 1048576×1048576 needs about") && e.contains("render a smaller size"), "{e}");
        }
    }
}
