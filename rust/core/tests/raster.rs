//! The GPU id rasteriser against a CPU ray cast of the same cells, on lavapipe or a real GPU.
#![allow(clippy::unwrap_used)] // test code: a failed setup should panic

use glam::{DVec3, Vec2, Vec3};
use vdtex_core::geometry::camera::Camera;
use vdtex_core::gpu::{GpuMesh, gpu, rasterize};
use vdtex_core::{Mesh, Surface};

/// A UV sphere of quads (with triangle fans at the poles): a mixed mesh, so every face is split
/// and the cells are drawn as their own triangles. `triangulate` splits the quads, so the mesh is
/// all triangles and is drawn through its triangles and barycentrics.
fn sphere(n_lat: u32, n_lon: u32, triangulate: bool) -> Surface {
    let mut pos = vec![Vec3::new(0.0, 1.0, 0.0)];
    for i in 1..n_lat {
        let th = std::f32::consts::PI * i as f32 / n_lat as f32;
        for j in 0..n_lon {
            let ph = 2.0 * std::f32::consts::PI * j as f32 / n_lon as f32;
            pos.push(Vec3::new(th.sin() * ph.cos(), th.cos(), th.sin() * ph.sin()));
        }
    }
    pos.push(Vec3::new(0.0, -1.0, 0.0));
    let ring = |i: u32, j: u32| 1 + (i - 1) * n_lon + (j % n_lon);
    let mut off = vec![0u32];
    let mut idx = Vec::new();
    let mut push = |f: &[u32]| {
        idx.extend_from_slice(f);
        off.push(idx.len() as u32);
    };
    for j in 0..n_lon {
        push(&[0, ring(1, j + 1), ring(1, j)]);
    }
    for i in 1..n_lat - 1 {
        for j in 0..n_lon {
            let q = [ring(i, j), ring(i, j + 1), ring(i + 1, j + 1), ring(i + 1, j)];
            if triangulate {
                push(&[q[0], q[1], q[2]]);
                push(&[q[0], q[2], q[3]]);
            } else {
                push(&q);
            }
        }
    }
    let last = pos.len() as u32 - 1;
    for j in 0..n_lon {
        push(&[last, ring(n_lat - 1, j), ring(n_lat - 1, j + 1)]);
    }
    let (m, r) = Mesh::new(pos, &off, &idx, "sphere").unwrap();
    let s = Surface::new(&m, r, 3).unwrap();
    assert_eq!(s.triangles().is_some(), triangulate);
    s
}

fn look_at(eye: DVec3, size: (u32, u32), f: f64) -> Camera {
    let z = (-eye).normalize();
    let x = z.cross(DVec3::Y).normalize();
    let y = z.cross(x);
    let r = [x.to_array(), y.to_array(), z.to_array()];
    let rm = glam::DMat3::from_cols(x, y, z).transpose();
    let t = -(rm * eye);
    let k = [[f, 0.0, size.0 as f64 / 2.0 + 0.3], [0.0, f, size.1 as f64 / 2.0 - 0.2], [0.0, 0.0, 1.0]];
    Camera::new(k, r, t.to_array(), size).unwrap()
}

/// Closest hit of a ray with a cell's two triangles: (t, cell, u, v).
fn cast(s: &Surface, o: DVec3, d: DVec3) -> Option<(f64, u32, f64, f64)> {
    let mut best: Option<(f64, u32, f64, f64)> = None;
    for c in 0..s.num_base_cells() as u32 {
        let p = |u: f32, v: f32| s.point(c, Vec2::new(u, v)).as_dvec3();
        for tri in [[(0.0, 0.0), (1.0, 0.0), (1.0, 1.0)], [(0.0, 0.0), (1.0, 1.0), (0.0, 1.0)]] {
            let [a, b, cc] = tri.map(|(u, v)| (p(u, v), u as f64, v as f64));
            let (e1, e2) = (b.0 - a.0, cc.0 - a.0);
            let q = d.cross(e2);
            let det = e1.dot(q);
            if det.abs() < 1e-14 {
                continue;
            }
            let sv = o - a.0;
            let bu = sv.dot(q) / det;
            let r = sv.cross(e1);
            let bv = d.dot(r) / det;
            let t = e2.dot(r) / det;
            if bu < 0.0 || bv < 0.0 || bu + bv > 1.0 || t <= 0.0 {
                continue;
            }
            if best.is_none_or(|b| t < b.0) {
                let u = a.1 + bu * (b.1 - a.1) + bv * (cc.1 - a.1);
                let v = a.2 + bu * (b.2 - a.2) + bv * (cc.2 - a.2);
                best = Some((t, c, u, v));
            }
        }
    }
    best
}

#[test]
fn gpu_ids_agree_with_a_cpu_ray_cast() {
    println!("adapter: {:?}", gpu().unwrap().info);
    for (triangulate, s_factor, tile) in
        [(false, 1u32, 2048u32), (false, 2, 2048), (false, 2, 32), (true, 1, 2048), (true, 2, 32)]
    {
        let s = sphere(12, 16, triangulate);
        let mesh = GpuMesh::new(&s).unwrap();
        let cam = look_at(DVec3::new(0.4, 0.8, 3.0), (48, 40), 40.0);
        let r = rasterize(&mesh, &cam, s_factor, tile).unwrap();
        let (mut covered, mut agree, mut uv_err) = (0, 0, 0.0f64);
        let centre = cam.position();
        let rot = cam.rotation().transpose();
        for y in 0..r.height {
            for x in 0..r.width {
                let i = (y * r.width + x) as usize;
                let px = ((x as f64 + 0.5) / s_factor as f64, (y as f64 + 0.5) / s_factor as f64);
                let dir_cam = DVec3::new((px.0 - cam.cx()) / cam.fx(), (px.1 - cam.cy()) / cam.fy(), 1.0);
                let hit = cast(&s, centre, (rot * dir_cam).normalize());
                if hit.is_some() || r.cell(i).is_some() {
                    covered += 1;
                }
                if let (Some(h), Some(c)) = (hit, r.cell(i)) {
                    if h.1 == c {
                        agree += 1;
                        let uv = r.uv(i);
                        uv_err = uv_err.max((uv[0] as f64 - h.2).abs().max((uv[1] as f64 - h.3).abs()));
                        let z = (cam.to_camera(centre + h.0 * (rot * dir_cam).normalize())).z;
                        assert!((r.depth(i) as f64 - z).abs() < 1e-3 * z, "depth {} vs {z}", r.depth(i));
                    }
                }
            }
        }
        let frac = agree as f64 / covered as f64;
        println!(
            "triangles={triangulate} s={s_factor} tile={tile}: {agree}/{covered} agree ({frac:.4}), max uv error {uv_err:.2e}"
        );
        assert!(covered > 500);
        assert!(frac >= 0.995, "only {frac} of covered pixels agree");
        assert!(uv_err < 1e-3);
    }
}

#[test]
fn tiles_reproduce_the_untiled_id_buffer() {
    for triangulate in [false, true] {
        let s = sphere(8, 12, triangulate);
        let mesh = GpuMesh::new(&s).unwrap();
        let cam = look_at(DVec3::new(-1.0, 0.5, 2.5), (70, 50), 60.0);
        let whole = rasterize(&mesh, &cam, 2, 4096).unwrap();
        let tiled = rasterize(&mesh, &cam, 2, 24).unwrap();
        let same = whole.ids.iter().zip(&tiled.ids).filter(|(a, b)| a[0] == b[0]).count();
        assert!(same as f64 >= 0.999 * whole.ids.len() as f64, "{same} of {}", whole.ids.len());
    }
}
