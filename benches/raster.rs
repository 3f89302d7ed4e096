//! Id rasterisation + readback of a ~100k-triangle mesh, against a plain wgpu draw + readback of
//! the same triangles with no per-pixel attributes (see benches/README.md for the figures).
//!
//! Run with `bash scripts/dev bench` or `cargo bench -p vdtex-core --bench raster`.

use criterion::{Criterion, SamplingMode, Throughput, criterion_group, criterion_main};
use glam::{Mat4, Vec3};
use std::hint::black_box;
use std::time::Duration;
use vdtex_core::gpu::{Gpu, GpuMesh, gpu, rasterize, readback::read_texture};
use vdtex_core::{Camera, Mesh, Surface};

/// UV sphere: 250 segments × 201 parallels gives 2 · 250 · 200 = 100,000 triangles.
const SEGMENTS: u32 = 250;
const PARALLELS: u32 = 201;
/// Camera distance from the unit sphere's centre; with f = 1.3 · width its silhouette has a radius
/// of 0.46 · width, about two thirds of the pixels.
const DISTANCE: f64 = 3.0;
const FOCAL: f64 = 1.3;
const NEAR: f32 = 0.01;

/// A unit UV sphere as positions and triangles (poles on ±y, consistently oriented).
fn sphere() -> (Vec<Vec3>, Vec<u32>) {
    let (n, m) = (SEGMENTS, PARALLELS);
    let mut pos = vec![Vec3::Y];
    for i in 1..m {
        let theta = std::f32::consts::PI * i as f32 / m as f32;
        for j in 0..n {
            let phi = std::f32::consts::TAU * j as f32 / n as f32;
            pos.push(Vec3::new(theta.sin() * phi.cos(), theta.cos(), theta.sin() * phi.sin()));
        }
    }
    pos.push(-Vec3::Y);
    let south = pos.len() as u32 - 1;
    let ring = |i: u32, j: u32| 1 + (i - 1) * n + j % n;
    let mut tris = Vec::with_capacity(6 * (n * m) as usize);
    for j in 0..n {
        tris.extend([0, ring(1, j + 1), ring(1, j)]);
        tris.extend([south, ring(m - 1, j), ring(m - 1, j + 1)]);
    }
    for i in 1..m - 1 {
        for j in 0..n {
            let (a, b, c, d) = (ring(i, j), ring(i, j + 1), ring(i + 1, j + 1), ring(i + 1, j));
            tris.extend([a, b, c, a, c, d]);
        }
    }
    (pos, tris)
}

/// Looks at the sphere from −z (R = I, t = (0, 0, d)), `size`² pixels.
fn camera(size: u32) -> Camera {
    let (f, c) = (FOCAL * size as f64, size as f64 / 2.0);
    let k = [[f, 0.0, c], [0.0, f, c], [0.0, 0.0, 1.0]];
    let r = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    Camera::new(k, r, [0.0, 0.0, DISTANCE], (size, size)).expect("camera")
}

/// The same projection vdtex uses (reversed z: depth = near / z), for a `size`² target.
fn clip_from_world(size: u32) -> Mat4 {
    let (f, c, s) = (FOCAL as f32 * size as f32, size as f32 / 2.0, size as f32);
    let rows = [
        [2.0 * f / s, 0.0, 2.0 * c / s - 1.0, 0.0],
        [0.0, -2.0 * f / s, 1.0 - 2.0 * c / s, 0.0],
        [0.0, 0.0, 0.0, NEAR],
        [0.0, 0.0, 1.0, 0.0],
    ];
    Mat4::from_cols_array_2d(&rows).transpose() * Mat4::from_translation(Vec3::new(0.0, 0.0, DISTANCE as f32))
}

const PLAIN_WGSL: &str = r"
@group(0) @binding(0) var<uniform> clip_from_world: mat4x4<f32>;

@vertex
fn vs_main(@location(0) p: vec3<f32>) -> @builtin(position) vec4<f32> {
    return clip_from_world * vec4(p, 1.0);
}

@fragment
fn fs_r32() -> @location(0) u32 {
    return 1u;
}

@fragment
fn fs_rgba32() -> @location(0) vec4<u32> {
    return vec4(1u);
}
";

/// A minimal indexed draw: positions in a vertex buffer, one uniform matrix, a constant colour,
/// Depth32Float test. Buffers, textures and the bind group are made once, outside the timing.
struct Plain {
    pipeline: wgpu::RenderPipeline,
    bind: wgpu::BindGroup,
    vertices: wgpu::Buffer,
    indices: wgpu::Buffer,
    num_indices: u32,
    color: wgpu::Texture,
    color_view: wgpu::TextureView,
    depth_view: wgpu::TextureView,
    bytes_per_texel: u32,
}

impl Plain {
    fn new(gpu: &Gpu, positions: &[Vec3], indices: &[u32], size: u32, format: wgpu::TextureFormat) -> Plain {
        use wgpu::util::DeviceExt;
        let device = &gpu.device;
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("plain"),
            source: wgpu::ShaderSource::Wgsl(PLAIN_WGSL.into()),
        });
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("plain"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::VERTEX,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Uniform,
                    has_dynamic_offset: false,
                    min_binding_size: None,
                },
                count: None,
            }],
        });
        let pl = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("plain"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let (fs, bytes_per_texel) = match format {
            wgpu::TextureFormat::R32Uint => ("fs_r32", 4),
            wgpu::TextureFormat::Rgba32Uint => ("fs_rgba32", 16),
            _ => panic!("unsupported format {format:?}"),
        };
        let attributes = wgpu::vertex_attr_array![0 => Float32x3];
        let pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("plain"),
            layout: Some(&pl),
            vertex: wgpu::VertexState {
                module: &module,
                entry_point: Some("vs_main"),
                compilation_options: Default::default(),
                buffers: &[Some(wgpu::VertexBufferLayout {
                    array_stride: 12,
                    step_mode: wgpu::VertexStepMode::Vertex,
                    attributes: &attributes,
                })],
            },
            primitive: wgpu::PrimitiveState { cull_mode: None, ..Default::default() },
            depth_stencil: Some(wgpu::DepthStencilState {
                format: wgpu::TextureFormat::Depth32Float,
                depth_write_enabled: Some(true),
                depth_compare: Some(wgpu::CompareFunction::Greater),
                stencil: Default::default(),
                bias: Default::default(),
            }),
            multisample: Default::default(),
            fragment: Some(wgpu::FragmentState {
                module: &module,
                entry_point: Some(fs),
                compilation_options: Default::default(),
                targets: &[Some(wgpu::ColorTargetState { format, blend: None, write_mask: wgpu::ColorWrites::ALL })],
            }),
            multiview_mask: None,
            cache: None,
        });
        let uniforms = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("plain uniforms"),
            contents: bytemuck::cast_slice(&clip_from_world(size).to_cols_array()),
            usage: wgpu::BufferUsages::UNIFORM,
        });
        let bind = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("plain"),
            layout: &layout,
            entries: &[wgpu::BindGroupEntry { binding: 0, resource: uniforms.as_entire_binding() }],
        });
        let vertices = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("plain vertices"),
            contents: bytemuck::cast_slice(positions),
            usage: wgpu::BufferUsages::VERTEX,
        });
        let index_buffer = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("plain indices"),
            contents: bytemuck::cast_slice(indices),
            usage: wgpu::BufferUsages::INDEX,
        });
        let tex = |format, usage| {
            device.create_texture(&wgpu::TextureDescriptor {
                label: Some("plain target"),
                size: wgpu::Extent3d { width: size, height: size, depth_or_array_layers: 1 },
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format,
                usage,
                view_formats: &[],
            })
        };
        let color = tex(format, wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC);
        let depth = tex(wgpu::TextureFormat::Depth32Float, wgpu::TextureUsages::RENDER_ATTACHMENT);
        Plain {
            pipeline,
            bind,
            vertices,
            indices: index_buffer,
            num_indices: indices.len() as u32,
            color_view: color.create_view(&Default::default()),
            depth_view: depth.create_view(&Default::default()),
            color,
            bytes_per_texel,
        }
    }

    /// Draws and reads the colour target back (tightly packed rows).
    fn draw(&self, gpu: &Gpu) -> Vec<u8> {
        let mut enc = gpu.device.create_command_encoder(&Default::default());
        {
            let mut pass = enc.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("plain"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view: &self.color_view,
                    depth_slice: None,
                    resolve_target: None,
                    ops: wgpu::Operations {
                        load: wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT),
                        store: wgpu::StoreOp::Store,
                    },
                })],
                depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                    view: &self.depth_view,
                    depth_ops: Some(wgpu::Operations { load: wgpu::LoadOp::Clear(0.0), store: wgpu::StoreOp::Discard }),
                    stencil_ops: None,
                }),
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_pipeline(&self.pipeline);
            pass.set_bind_group(0, &self.bind, &[]);
            pass.set_vertex_buffer(0, self.vertices.slice(..));
            pass.set_index_buffer(self.indices.slice(..), wgpu::IndexFormat::Uint32);
            pass.draw_indexed(0..self.num_indices, 0, 0..1);
        }
        gpu.queue.submit([enc.finish()]);
        read_texture(gpu, &self.color, self.bytes_per_texel).expect("plain readback")
    }
}

/// Fraction of pixels whose first 32-bit word is non-zero.
fn coverage(bytes: &[u8], bytes_per_texel: usize) -> f64 {
    let covered = bytes.chunks_exact(bytes_per_texel).filter(|t| t[..4] != [0; 4]).count();
    covered as f64 / (bytes.len() / bytes_per_texel) as f64
}

fn bench_raster(c: &mut Criterion) {
    let gpu = gpu().expect("no GPU adapter (install lavapipe: apt-get install mesa-vulkan-drivers libvulkan1)");
    eprintln!("adapter: {:?}", gpu.info);

    let (positions, tris) = sphere();
    let offsets: Vec<u32> = (0..=tris.len() as u32 / 3).map(|f| 3 * f).collect();
    let (mesh, report) = Mesh::new(positions.clone(), &offsets, &tris, "bench").expect("mesh");
    let surface = Surface::new(&mesh, report, 4).expect("surface");
    let gpu_mesh = GpuMesh::new(&surface).expect("GpuMesh");
    // The triangles vdtex draws: every cell (P00, P10, P11, P01) as (P00, P10, P11) + (P00, P11, P01).
    let split: Vec<u32> = surface.cells().iter().flat_map(|q| [q[0], q[1], q[2], q[0], q[2], q[3]]).collect();
    let (n_tris, n_split) = (tris.len() as u64 / 3, split.len() as u64 / 3);
    eprintln!("mesh: {n_tris} triangles, {} cells, {n_split} triangles drawn by vdtex", surface.cells().len());

    for size in [1024u32, 2048] {
        let mut group = c.benchmark_group(format!("raster_{size}"));
        group.sampling_mode(SamplingMode::Flat).throughput(Throughput::Elements(size as u64 * size as u64));

        let cam = camera(size);
        let r = rasterize(&gpu_mesh, &cam, 1, 4096).expect("rasterize");
        let covered = r.ids.iter().filter(|p| p[0] != 0).count() as f64 / r.ids.len() as f64;
        eprintln!("{size}²: vdtex covers {:.1} % of the id pixels", 100.0 * covered);
        group.bench_function("vdtex_s1", |b| {
            b.iter(|| black_box(rasterize(&gpu_mesh, &cam, 1, 4096).expect("rasterize")))
        });
        if size == 2048 {
            let half = camera(1024);
            group.bench_function("vdtex_s2_from_1024", |b| {
                b.iter(|| black_box(rasterize(&gpu_mesh, &half, 2, 4096).expect("rasterize")))
            });
        }

        let cases = [
            ("plain_100k_r32", mesh.positions.as_slice(), tris.as_slice(), wgpu::TextureFormat::R32Uint),
            ("plain_600k_r32", surface.positions(), split.as_slice(), wgpu::TextureFormat::R32Uint),
            ("plain_600k_rgba32", surface.positions(), split.as_slice(), wgpu::TextureFormat::Rgba32Uint),
        ];
        for (name, pos, idx, format) in cases {
            let plain = Plain::new(gpu, pos, idx, size, format);
            let out = plain.draw(gpu);
            eprintln!(
                "{size}²: {name} covers {:.1} % of the pixels",
                100.0 * coverage(&out, plain.bytes_per_texel as usize)
            );
            group.bench_function(name, |b| b.iter(|| black_box(plain.draw(gpu))));
        }
        group.finish();
    }

    // Readback alone: the 4-byte target of the plain draw against vdtex's 16-byte id texels.
    let mut group = c.benchmark_group("readback");
    group.sampling_mode(SamplingMode::Flat);
    for size in [1024u32, 2048] {
        for (name, format, bpt) in
            [("r32", wgpu::TextureFormat::R32Uint, 4), ("rgba32", wgpu::TextureFormat::Rgba32Uint, 16)]
        {
            let tex = gpu.device.create_texture(&wgpu::TextureDescriptor {
                label: Some("readback"),
                size: wgpu::Extent3d { width: size, height: size, depth_or_array_layers: 1 },
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format,
                usage: wgpu::TextureUsages::COPY_SRC,
                view_formats: &[],
            });
            group.throughput(Throughput::Bytes(size as u64 * size as u64 * bpt as u64));
            group.bench_function(format!("{name}_{size}"), |b| {
                b.iter(|| black_box(read_texture(gpu, &tex, bpt).expect("readback")))
            });
        }
    }
    group.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default()
        .sample_size(10)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(3));
    targets = bench_raster
}
criterion_main!(benches);
