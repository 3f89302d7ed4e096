//! Building the intermediate data (DESIGN.md §4): fill (views' contributions and their sum),
//! gap filling (flood fill and filtering), the whole build, and the incremental re-image of one
//! view (painting). Figures in benches/README.md.
//!
//! Run with `bash scripts/dev bench` or `cargo bench -p vdtex-core --bench pyramid`.

#[path = "scene.rs"]
mod scene;

use criterion::{Criterion, criterion_group, criterion_main};
use glam::{DMat3, DVec3, Vec3};
use scene::image;
use std::hint::black_box;
use std::sync::{Arc, RwLock};
use std::time::Duration;
use vdtex_core::directions::fade::FadeCurve;
use vdtex_core::gpu::GpuMesh;
use vdtex_core::model::{Extreme, Model};
use vdtex_core::pyramid::{fill, filter, flood};
use vdtex_core::settings::Settings;
use vdtex_core::{Camera, Mesh, Surface, View, ViewKind};

const LAYERS: u32 = 5;
/// Independent views around the object, 1 megapixel each (the painting target), and one
/// smaller dependent view (the figures before compact dependent layers were measured with it).
const VIEWS: usize = 9;
/// The capture of the dependent re-image: 1 MP photos, every one dependent with "auto" extreme
/// points, over the independent views' base coat.
const CAPTURE_VIEWS: usize = 16;
const SIZE: (u32, u32) = (1024, 1024);
const DEPENDENT_SIZE: (u32, u32) = (384, 384);

/// A bumpy sphere of about 40k triangles.
fn surface() -> Surface {
    let (n, m) = (160u32, 126u32);
    let mut pos = vec![Vec3::Y];
    for i in 1..m {
        let th = std::f32::consts::PI * i as f32 / m as f32;
        for j in 0..n {
            let ph = std::f32::consts::TAU * j as f32 / n as f32;
            let r = 1.0 + 0.05 * (5.0 * th).sin() * (7.0 * ph).cos();
            pos.push(r * Vec3::new(th.sin() * ph.cos(), th.cos(), th.sin() * ph.sin()));
        }
    }
    pos.push(-Vec3::Y);
    let south = pos.len() as u32 - 1;
    let ring = |i: u32, j: u32| 1 + (i - 1) * n + j % n;
    let mut idx = Vec::new();
    for j in 0..n {
        idx.extend([0, ring(1, j + 1), ring(1, j)]);
        idx.extend([south, ring(m - 1, j), ring(m - 1, j + 1)]);
    }
    for i in 1..m - 1 {
        for j in 0..n {
            let (a, b, c, d) = (ring(i, j), ring(i, j + 1), ring(i + 1, j + 1), ring(i + 1, j));
            idx.extend([a, b, c, a, c, d]);
        }
    }
    let off: Vec<u32> = (0..=idx.len() as u32 / 3).map(|f| 3 * f).collect();
    let (mesh, report) = Mesh::new(pos, &off, &idx, "bench").expect("mesh");
    Surface::new(&mesh, report, LAYERS).expect("surface")
}

fn camera(i: usize, size: (u32, u32)) -> Camera {
    let a = i as f64 * std::f64::consts::TAU / VIEWS as f64;
    let eye = DVec3::new(3.0 * a.cos(), 0.6 * (i % 3) as f64 - 0.6, 3.0 * a.sin());
    let z = (-eye).normalize();
    let x = z.cross(DVec3::Y).normalize();
    let y = z.cross(x);
    // World → camera rotation: rows x, y, z.
    let r = DMat3::from_cols(x, y, z).transpose();
    let f = 1.2 * size.0 as f64;
    let k = [[f, 0.0, size.0 as f64 / 2.0], [0.0, f, size.1 as f64 / 2.0], [0.0, 0.0, 1.0]];
    Camera::new(k, [x.to_array(), y.to_array(), z.to_array()], (-(r * eye)).to_array(), size).expect("camera")
}

fn model(surface: &Arc<Surface>, mesh: &GpuMesh) -> Model {
    let settings = Settings::default();
    let mut m = Model::new(surface.clone(), settings).expect("model");
    for i in 0..VIEWS {
        let v = View::new(surface, mesh, camera(i, SIZE), image(i, SIZE), ViewKind::Independent, 2).expect("view");
        m.add_view(Arc::new(RwLock::new(v)), Extreme::None, FadeCurve::Smoothstep, None).expect("add");
    }
    let d = DEPENDENT_SIZE;
    let v = View::new(surface, mesh, camera(VIEWS, d), image(VIEWS, d), ViewKind::Dependent, 2).expect("view");
    m.add_view(Arc::new(RwLock::new(v)), Extreme::None, FadeCurve::Smoothstep, None).expect("add");
    m
}

/// The independent views of [`model`] and [`CAPTURE_VIEWS`] dependent ones of 1 MP with "auto"
/// extreme points around and above the object.
fn capture(surface: &Arc<Surface>, mesh: &GpuMesh) -> Model {
    // Hemisphere arrays up to one layer below the photos' depth (2.4), as captures choose them.
    let settings = Settings { dependent_layers: Some(1), ..Settings::default() };
    let mut m = Model::new(surface.clone(), settings).expect("model");
    for i in 0..VIEWS {
        let v = View::new(surface, mesh, camera(i, SIZE), image(i, SIZE), ViewKind::Independent, 2).expect("view");
        m.add_view(Arc::new(RwLock::new(v)), Extreme::None, FadeCurve::Smoothstep, None).expect("add");
    }
    for i in 0..CAPTURE_VIEWS {
        let cam = scene::ring_camera(i, CAPTURE_VIEWS, 3.0, SIZE);
        let v = View::new(surface, mesh, cam, image(20 + i, SIZE), ViewKind::Dependent, 2).expect("view");
        m.add_view(Arc::new(RwLock::new(v)), Extreme::Auto, FadeCurve::Smoothstep, None).expect("add");
    }
    m
}

fn benches(c: &mut Criterion) {
    let surface = Arc::new(surface());
    let mesh = GpuMesh::new(&surface).expect("gpu mesh");
    let mut m = model(&surface, &mesh);
    let pyr = m.build(&mut |_, _, _| {}).expect("build");
    let views: Vec<_> = m.views().iter().map(|v| v.view.clone()).collect();
    let depths: Vec<f64> = views.iter().map(|v| v.read().expect("lock").depth()).collect();
    eprintln!(
        "{} base cells, L = {LAYERS}, {VIEWS} independent views of {}×{} and one dependent of {}×{} \
         (depths {:.2}–{:.2}), stored {:.1} MiB",
        surface.num_base_cells(),
        SIZE.0,
        SIZE.1,
        DEPENDENT_SIZE.0,
        DEPENDENT_SIZE.1,
        depths.iter().cloned().fold(f64::MAX, f64::min),
        depths.iter().cloned().fold(f64::MIN, f64::max),
        pyr.bytes() as f64 / (1 << 20) as f64
    );

    let mut g = c.benchmark_group("pyramid");
    g.sample_size(10).measurement_time(Duration::from_secs(8));
    let (lod, weighting) = (m.lod(), m.settings().weighting);
    let parts = |v: &View| {
        let base = fill::BaseWeights::new(&surface, v, weighting);
        fill::independent_parts(v, lod, &base).expect("parts")
    };
    let independent: Vec<_> = views
        .iter()
        .filter(|v| v.read().expect("lock").kind() == ViewKind::Independent)
        .map(|v| parts(&v.read().expect("lock")))
        .collect();
    g.bench_function("fill: one 1 MP view's contributions", |b| {
        let v = views[1].read().expect("lock");
        b.iter(|| black_box(parts(&v)))
    });
    let refs: Vec<&[fill::IndependentPart]> = independent.iter().map(|p| p.as_slice()).collect();
    g.bench_function(format!("fill: sum {} independent views", refs.len()), |b| {
        b.iter(|| black_box(fill::accumulate_independent(&refs, LAYERS)))
    });
    let summed: Vec<_> = fill::accumulate_independent(&refs, LAYERS).iter().map(fill::Sums::to_layer).collect();
    let k = (0..=LAYERS).max_by_key(|&k| summed[k as usize].len()).unwrap_or(0);
    g.bench_function(format!("flood: layer {k} ({} cells)", summed[k as usize].len()), |b| {
        b.iter(|| {
            let mut l = summed[k as usize].clone();
            flood::flood_independent(&surface, &mut l, k, flood::flood_rings(k, LAYERS));
            black_box(l)
        })
    });
    if k > 0 {
        g.bench_function(format!("filter: layer {k} to {}", k - 1), |b| {
            b.iter(|| {
                let mut l = summed[k as usize - 1].clone();
                filter::filter_independent(&surface, &summed[k as usize], &mut l, k - 1);
                black_box(l)
            })
        });
    }
    g.bench_function("build: whole model from cached views", |b| {
        b.iter(|| {
            let mut fresh = Model::new(surface.clone(), *m.settings()).expect("model");
            for mv in m.views() {
                fresh.add_view(mv.view.clone(), mv.extreme.clone(), mv.fade.clone(), None).expect("add");
            }
            black_box(fresh.build(&mut |_, _, _| {}).expect("build"))
        })
    });
    // Two paintings in turn: every iteration changes every pixel the view sees (repainting the
    // same image again would change nothing and measure only the bookkeeping).
    let paintings = [image(99, SIZE), image(98, SIZE)];
    let mut turn = 0;
    g.bench_function("re-image one 1 MP view and rebuild", |b| {
        b.iter_batched(
            || {
                turn += 1;
                paintings[turn % 2].clone()
            },
            |painted| {
                views[1].write().expect("lock").set_image(painted).expect("image");
                black_box(m.build(&mut |_, _, _| {}).expect("build"))
            },
            criterion::BatchSize::LargeInput,
        )
    });
    let mut cap = capture(&surface, &mesh);
    let pyr = cap.build(&mut |_, _, _| {}).expect("build");
    eprintln!(
        "capture: {VIEWS} independent and {CAPTURE_VIEWS} dependent views of {}×{}, n = {}, dependent layers 0..={}, \
         stored {:.1} MiB",
        SIZE.0,
        SIZE.1,
        pyr.hemisphere,
        pyr.dependent_top,
        pyr.bytes() as f64 / (1 << 20) as f64
    );
    // Held, the pyramid would be copied by the first re-image (it updates the model's in place).
    drop(pyr);
    let photo = cap.views()[VIEWS + 3].view.clone();
    let photos = [image(97, SIZE), image(96, SIZE)];
    // The first re-image of the view also records its terms (pyramid/terms.rs); the bench times
    // the ones after it.
    let cached = cap.cache_bytes();
    let t0 = std::time::Instant::now();
    photo.write().expect("lock").set_image(image(95, SIZE)).expect("image");
    cap.build(&mut |_, _, _| {}).expect("build");
    eprintln!(
        "first re-image of the view {:.2} s; its terms {:.1} MiB (the views' cached lists {:.1} MiB)",
        t0.elapsed().as_secs_f64(),
        (cap.cache_bytes() - cached) as f64 / (1 << 20) as f64,
        cached as f64 / (1 << 20) as f64
    );
    g.bench_function("re-image one 1 MP dependent view of a capture and rebuild", |b| {
        b.iter_batched(
            || {
                turn += 1;
                photos[turn % 2].clone()
            },
            |painted| {
                photo.write().expect("lock").set_image(painted).expect("image");
                black_box(cap.build(&mut |_, _, _| {}).expect("build"))
            },
            criterion::BatchSize::LargeInput,
        )
    });
    g.finish();
}

criterion_group!(pyramid, benches);
criterion_main!(pyramid);
