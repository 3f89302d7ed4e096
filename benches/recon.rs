//! Render time (DESIGN.md §5): the per-frame texture update for the report's fish configuration
//! (144 layer-0 cells, L = 4, 30×30 texels per cell, 9 independent + 4 dependent views,
//! hemisphere 8), for 1 and 4 megatexel atlases, its growth with texels and with views, and a
//! 1024² textured render. Figures in benches/README.md. Updates refill one atlas buffer kept
//! between frames (as a renderer does; `Model::texture_into`), except the lines marked "fresh
//! buffer" (`Model::texture`). The camera sits between the dependent views, as most cameras do;
//! "at a dependent view" puts it next to one, where most arrays are looked up (the upper end).
//!
//! Run with `cargo bench -p vdtex-core --bench recon`.

#[path = "scene.rs"]
mod scene;

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use std::hint::black_box;
use std::sync::Arc;
use std::time::Duration;
use vdtex_core::texture::recon::Mode;

fn benches(c: &mut Criterion) {
    let mut g = c.benchmark_group("texture update");
    g.sample_size(20).measurement_time(Duration::from_secs(5)).warm_up_time(Duration::from_secs(2));

    // The fish: a 12×12 torus of quads stands in for its 144 layer-0 cells.
    let fish = Arc::new(scene::torus(12, 12, 4));
    let m = scene::model(&fish, Some(30), 9, 4, (320, 240));
    let cam = scene::ring_camera(2, 13, 3.2, (640, 480));
    let atlas = m.atlas().expect("atlas");
    let t = m.texture(&cam, Mode::Full, None, None).expect("texture");
    eprintln!(
        "fish: {} cells, atlas {}² ({} texels in tiles), camera depth {:.2}, {} stored dependent cells",
        fish.num_base_cells(),
        atlas.size(),
        atlas.num_texels(),
        t.depth,
        m.pyramid().map_or(0, |p| p.dependent.iter().map(|l| l.keys.len()).sum::<usize>())
    );
    g.throughput(Throughput::Elements(atlas.num_texels() as u64));
    let mut buf = t.rgba.clone();
    let at_view = scene::ring_camera(11, 13, 3.2, (640, 480));
    for (name, cam, mode, threads) in [
        ("Full", &cam, Mode::Full, None),
        ("Independent", &cam, Mode::Independent, None),
        ("Full, 1 thread", &cam, Mode::Full, Some(1)),
        ("Full, at a dependent view", &at_view, Mode::Full, None),
    ] {
        g.bench_function(format!("fish 144 cells, T=30, 9+4 views, {name}"), |b| {
            b.iter(|| black_box(m.texture_into(cam, mode, None, threads, &mut buf).expect("texture")))
        });
    }
    g.bench_function("fish, Full, fresh buffer", |b| {
        b.iter(|| black_box(m.texture(&cam, Mode::Full, None, None).expect("t")))
    });

    // 1 and 4 megatexel atlases on a 64×64 torus (4096 cells): tiles of 16² and 32².
    let big = Arc::new(scene::torus(64, 64, 5));
    for t in [14u32, 30] {
        let m = scene::model(&big, Some(t), 9, 4, (512, 512));
        let atlas = m.atlas().expect("atlas");
        let mut buf = m.texture(&cam, Mode::Full, None, None).expect("warm").rgba;
        g.throughput(Throughput::Elements(atlas.num_texels() as u64));
        let mt = atlas.num_texels() as f64 / 1e6;
        for (name, cam, mode) in [
            ("Full", &cam, Mode::Full),
            ("Independent", &cam, Mode::Independent),
            ("Full, at a dependent view", &at_view, Mode::Full),
        ] {
            g.bench_function(format!("{mt:.1} megatexels (4096 cells, T={t}), 9+4 views, {name}"), |b| {
                b.iter(|| black_box(m.texture_into(cam, mode, None, None, &mut buf).expect("texture")))
            });
        }
        g.bench_function(format!("{mt:.1} megatexels, Full, fresh buffer"), |b| {
            b.iter(|| black_box(m.texture(&cam, Mode::Full, None, None).expect("texture")))
        });
    }
    g.finish();

    // Growth: with texels (fixed views) and with views (fixed texels).
    let mut g = c.benchmark_group("texture update growth");
    g.sample_size(15).measurement_time(Duration::from_secs(4)).warm_up_time(Duration::from_secs(1));
    let mid = Arc::new(scene::torus(32, 32, 5));
    for t in [8u32, 16, 32] {
        let m = scene::model(&mid, Some(t), 6, 2, (384, 384));
        let n = m.atlas().expect("atlas").num_texels();
        let mut buf = m.texture(&cam, Mode::Full, None, None).expect("warm").rgba;
        g.throughput(Throughput::Elements(n as u64));
        g.bench_with_input(BenchmarkId::new("texels", n), &m, |b, m| {
            b.iter(|| black_box(m.texture_into(&cam, Mode::Full, None, None, &mut buf).expect("texture")))
        });
    }
    for views in [4usize, 16, 64] {
        let m = scene::model(&mid, Some(16), views - views / 4, views / 4, (256, 256));
        let mut buf = m.texture(&cam, Mode::Full, None, None).expect("warm").rgba;
        g.bench_with_input(BenchmarkId::new("views", views), &m, |b, m| {
            b.iter(|| black_box(m.texture_into(&cam, Mode::Full, None, None, &mut buf).expect("texture")))
        });
    }
    g.finish();

    let mut g = c.benchmark_group("render");
    g.sample_size(10).measurement_time(Duration::from_secs(5));
    let m = scene::model(&big, Some(14), 9, 4, (512, 512));
    let out = scene::ring_camera(2, 13, 3.2, (1024, 1024));
    m.refill(&out, Mode::Full, None, None).expect("refill");
    g.bench_function("1024² draw of the last texture (1 MT atlas, 8192 triangles)", |b| {
        b.iter(|| black_box(m.draw(&out, None, None).expect("draw")))
    });
    g.bench_function("texture refill, uploaded (1 MT atlas)", |b| {
        b.iter(|| black_box(m.refill(&out, Mode::Full, None, None).expect("refill")))
    });
    g.bench_function("1024² texture update + render", |b| {
        b.iter(|| black_box(m.render(&out, Mode::Full, None, None, None).expect("render")))
    });
    g.finish();
}

criterion_group!(recon, benches);
criterion_main!(recon);
