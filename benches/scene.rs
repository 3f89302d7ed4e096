//! Procedural scenes shared by the benches: a torus of quads, look-at cameras, smooth images.

#![allow(dead_code)]

use glam::{DMat3, DVec3, Vec3};
use std::sync::{Arc, RwLock};
use vdtex_core::directions::fade::FadeCurve;
use vdtex_core::gpu::GpuMesh;
use vdtex_core::model::{Extreme, Model};
use vdtex_core::settings::Settings;
use vdtex_core::view::Image;
use vdtex_core::{Camera, Mesh, Surface, View, ViewKind};

/// The vertices of [`torus`]`(n, m, _)`, in its input order.
pub fn torus_vertices(n: u32, m: u32) -> Vec<Vec3> {
    let mut pos = Vec::new();
    for i in 0..n {
        let a = std::f32::consts::TAU * i as f32 / n as f32;
        for j in 0..m {
            let b = std::f32::consts::TAU * j as f32 / m as f32;
            let r = 1.0 + 0.4 * b.cos();
            pos.push(Vec3::new(r * a.cos(), 0.4 * b.sin(), r * a.sin()));
        }
    }
    pos
}

/// A torus of `n × m` quads (major radius 1, minor 0.4): every corner regular, `n·m` cells.
pub fn torus(n: u32, m: u32, layers: u32) -> Surface {
    let pos = torus_vertices(n, m);
    let at = |i: u32, j: u32| (i % n) * m + j % m;
    let mut idx = Vec::new();
    for i in 0..n {
        for j in 0..m {
            idx.extend([at(i, j), at(i, j + 1), at(i + 1, j + 1), at(i + 1, j)]);
        }
    }
    let off: Vec<u32> = (0..=idx.len() as u32 / 4).map(|f| 4 * f).collect();
    let (mesh, report) = Mesh::new(pos, &off, &idx, "torus").expect("mesh");
    Surface::new(&mesh, report, layers).expect("surface")
}

/// A camera at `eye` looking at the origin with a horizontal field of view of about 45°.
pub fn look_at(eye: DVec3, size: (u32, u32)) -> Camera {
    let z = (-eye).normalize();
    let up = if z.y.abs() > 0.99 { DVec3::X } else { DVec3::Y };
    let x = z.cross(up).normalize();
    let y = z.cross(x);
    let r = DMat3::from_cols(x, y, z).transpose();
    let f = 1.2 * size.0 as f64;
    let k = [[f, 0.0, size.0 as f64 / 2.0], [0.0, f, size.1 as f64 / 2.0], [0.0, 0.0, 1.0]];
    Camera::new(k, [x.to_array(), y.to_array(), z.to_array()], (-(r * eye)).to_array(), size).expect("camera")
}

/// Camera `i` of `n` on a ring of radius `r`, alternating heights.
pub fn ring_camera(i: usize, n: usize, r: f64, size: (u32, u32)) -> Camera {
    let a = i as f64 * std::f64::consts::TAU / n as f64 + 0.1;
    look_at(DVec3::new(r * a.cos(), 0.5 + 0.4 * (i % 3) as f64, r * a.sin()), size)
}

/// A smooth gradient image, different per `i`.
pub fn image(i: usize, (w, h): (u32, u32)) -> Image {
    let px = (0..w * h)
        .map(|p| {
            let (x, y) = ((p % w) as f32 / w as f32, (p / w) as f32 / h as f32);
            [x, y, (i as f32 * 0.1) % 1.0, 1.0]
        })
        .collect();
    Image::new(w, h, px).expect("image")
}

/// A built model: `independent` + `dependent` views of `size` on a ring around the surface
/// (dependent views with "auto" extreme points).
pub fn model(
    surface: &Arc<Surface>,
    texels_per_cell: Option<u32>,
    independent: usize,
    dependent: usize,
    size: (u32, u32),
) -> Model {
    let mesh = GpuMesh::new(surface).expect("gpu mesh");
    let settings = Settings { texels_per_cell, ..Settings::default() };
    let mut m = Model::new(surface.clone(), settings).expect("model");
    let total = independent + dependent;
    for i in 0..total {
        let (kind, extreme) =
            if i < independent { (ViewKind::Independent, Extreme::None) } else { (ViewKind::Dependent, Extreme::Auto) };
        let cam = ring_camera(i * 7 % total, total, 3.5, size);
        let v = View::new(surface, &mesh, cam, image(i, size), kind, 2).expect("view");
        m.add_view(Arc::new(RwLock::new(v)), extreme, FadeCurve::Smoothstep, None).expect("add");
    }
    m.build(&mut |_, _, _| {}).expect("build");
    m
}
