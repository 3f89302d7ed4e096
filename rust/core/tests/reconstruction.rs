//! The reconstruction and the model through the core's public API (DESIGN.md §4, §5): the
//! reference any other implementation of the texture refill (a GPU port) must match.

#[path = "../../../benches/scene.rs"]
mod scene;

use glam::{DVec3, Vec3};
use std::collections::HashSet;
use std::sync::{Arc, RwLock};
use vdtex_core::directions::fade::FadeCurve;
use vdtex_core::geometry::atlas::Atlas;
use vdtex_core::gpu::GpuMesh;
use vdtex_core::model::{Extreme, Model};
use vdtex_core::settings::Settings;
use vdtex_core::texture::recon::Mode;
use vdtex_core::view::Image;
use vdtex_core::{Camera, Surface, View, ViewKind};

const SIZE: (u32, u32) = (160, 120);
const LAYERS: u32 = 3;

fn plain(rgb: [f32; 3]) -> Image {
    Image::new(SIZE.0, SIZE.1, vec![[rgb[0], rgb[1], rgb[2], 1.0]; (SIZE.0 * SIZE.1) as usize]).expect("image")
}

/// Cameras on two rings around the torus and one above and one below it: together they see it all.
fn cameras() -> Vec<Camera> {
    let mut out: Vec<Camera> = (0..8).map(|i| scene::ring_camera(i, 8, 3.0, SIZE)).collect();
    for i in 0..6 {
        let a = i as f64 * std::f64::consts::TAU / 6.0;
        out.push(scene::look_at(DVec3::new(2.6 * a.cos(), -1.2, 2.6 * a.sin()), SIZE));
    }
    out.push(scene::look_at(DVec3::new(0.1, 3.2, 0.0), SIZE));
    out.push(scene::look_at(DVec3::new(0.0, -3.2, 0.1), SIZE));
    out
}

struct Scene {
    surface: Arc<Surface>,
    mesh: GpuMesh,
}

fn scene() -> Scene {
    let surface = Arc::new(scene::torus(24, 12, LAYERS));
    let mesh = GpuMesh::new(&surface).expect("gpu mesh");
    Scene { surface, mesh }
}

fn add(m: &mut Model, s: &Scene, camera: Camera, rgb: [f32; 3], kind: ViewKind, extreme: Extreme) -> Arc<RwLock<View>> {
    let v = Arc::new(RwLock::new(View::new(&s.surface, &s.mesh, camera, plain(rgb), kind, 2).expect("view")));
    m.add_view(v.clone(), extreme, FadeCurve::Smoothstep, None).expect("add view");
    v
}

/// Per atlas texel, whether every cell its hat reconstruction taps, at every layer, is a cell the
/// views saw (elsewhere gap filling, not the views, decides the colour).
fn tapping_only(surface: &Surface, atlas: &Atlas, seen: &[HashSet<u64>]) -> Vec<bool> {
    let mut ok = vec![true; atlas.num_texels()];
    for (k, keys) in seen.iter().enumerate() {
        let taps = atlas.taps(surface, k as u32);
        for (t, (idx, w)) in taps.idx.iter().zip(&taps.w).enumerate() {
            if idx.iter().zip(w).any(|(i, wi)| *wi > 0.0 && !keys.contains(&taps.keys[*i as usize])) {
                ok[t] = false;
            }
        }
    }
    ok
}

/// Per layer, the keys of the cells the views see.
fn seen_by(views: &[&Arc<RwLock<View>>]) -> Vec<HashSet<u64>> {
    (0..=LAYERS)
        .map(|k| views.iter().flat_map(|v| v.read().expect("view").cell_colors(k).expect("cells").keys).collect())
        .collect()
}

fn max_error(texture: &[[f32; 4]], atlas: &Atlas, ok: &[bool], rgb: [f32; 3]) -> (f32, usize) {
    let mut worst = 0.0f32;
    let mut n = 0;
    for t in (0..atlas.num_texels()).filter(|&t| ok[t]) {
        let px = texture[atlas.pixel(t)];
        worst = worst.max((0..3).map(|c| (px[c] - rgb[c]).abs()).fold(0.0, f32::max));
        n += 1;
    }
    (worst, n)
}

#[test]
fn hat_weights_are_a_partition_of_unity_at_every_texel_and_layer() {
    let s = scene();
    let atlas = Atlas::new(&s.surface, None).expect("atlas");
    for k in 0..=LAYERS {
        let taps = atlas.taps(&s.surface, k);
        assert_eq!(taps.w.len(), atlas.num_texels());
        for (t, (w, idx)) in taps.w.iter().zip(&taps.idx).enumerate() {
            let sum: f32 = w.iter().sum();
            assert!((sum - 1.0).abs() < 1e-5, "layer {k}, texel {t}: weights {w:?} sum to {sum}");
            assert!(w.iter().all(|&x| (0.0..=1.0).contains(&x)), "layer {k}, texel {t}: {w:?}");
            assert!(idx.iter().all(|&i| (i as usize) < taps.keys.len()));
        }
    }
}

#[test]
fn a_plain_capture_textures_its_colour_wherever_it_was_seen() {
    let s = scene();
    let colour = [0.2, 0.55, 0.7];
    let mut m = Model::new(s.surface.clone(), Settings::default()).expect("model");
    let views: Vec<_> =
        cameras().into_iter().map(|c| add(&mut m, &s, c, colour, ViewKind::Independent, Extreme::None)).collect();
    m.build(&mut |_, _, _| {}).expect("build");
    let atlas = m.atlas().expect("atlas");
    let seen = seen_by(&views.iter().collect::<Vec<_>>());
    assert!(seen[0].len() > s.surface.num_base_cells() * 9 / 10, "the cameras see {} cells", seen[0].len());
    for camera in [scene::ring_camera(3, 7, 2.5, SIZE), scene::look_at(DVec3::new(0.5, 6.0, 0.5), SIZE)] {
        let tex = m.texture(&camera, Mode::Full, None, None).expect("texture");
        assert_eq!(tex.rgba.len(), (tex.size * tex.size) as usize);
        let ok = tapping_only(&s.surface, &atlas, &seen);
        let (worst, n) = max_error(&tex.rgba, &atlas, &ok, colour);
        assert!(n > atlas.num_texels() / 2, "{n} texels checked");
        assert!(worst < 2e-3, "depth {:.2}: a texel is off the captured colour by {worst}", tex.depth);
    }
}

#[test]
fn a_dependent_view_wins_from_its_own_camera() {
    let s = scene();
    let mut m = Model::new(
        s.surface.clone(),
        Settings { hemisphere: vdtex_core::settings::HemisphereSize::Fixed(8), ..Settings::default() },
    )
    .expect("model");
    for c in cameras() {
        add(&mut m, &s, c, [0.1, 0.1, 0.9], ViewKind::Independent, Extreme::None);
    }
    let (a, b) = (scene::ring_camera(0, 6, 3.0, SIZE), scene::ring_camera(1, 6, 3.0, SIZE));
    let red = add(&mut m, &s, a, [0.9, 0.1, 0.1], ViewKind::Dependent, Extreme::Auto);
    let green = add(&mut m, &s, b, [0.1, 0.9, 0.1], ViewKind::Dependent, Extreme::Auto);
    m.build(&mut |_, _, _| {}).expect("build");
    let atlas = m.atlas().expect("atlas");
    for (view, camera, rgb) in [(&red, a, [0.9, 0.1, 0.1]), (&green, b, [0.1, 0.9, 0.1])] {
        let tex = m.texture(&camera, Mode::Full, None, None).expect("texture");
        let seen = seen_by(&[view]);
        let ok = tapping_only(&s.surface, &atlas, &seen);
        // Texels facing the camera: those are the ones a render shows.
        let eye = camera.position().as_vec3();
        let front: Vec<bool> = (0..atlas.num_texels())
            .map(|t| {
                let site = atlas.sites()[t];
                let p = s.surface.point(site.cell, site.uv);
                ok[t] && s.surface.frame(site.cell, site.uv).0.dot((eye - p).normalize()) > 0.3
            })
            .collect();
        let errors: Vec<f32> = (0..atlas.num_texels())
            .filter(|&t| front[t])
            .map(|t| {
                let px = tex.rgba[atlas.pixel(t)];
                (0..3).map(|c| (px[c] - rgb[c]).abs()).fold(0.0, f32::max)
            })
            .collect();
        let mut sorted = errors.clone();
        sorted.sort_by(f32::total_cmp);
        let q = |f: f64| sorted[((sorted.len() - 1) as f64 * f) as usize];
        let n = errors.len();
        assert!(n > 1000, "{n} texels checked");
        // Most texels show the view's colour exactly; near its edges, where the other view's
        // directions begin, a little of the other colour mixes in — never the independent blue.
        assert!(q(0.5) < 0.01 && q(1.0) < 0.2, "{rgb:?}: errors median {}, max {}", q(0.5), q(1.0));
    }
}

#[test]
fn a_deformed_surface_carries_its_texture_along() {
    let s = scene();
    let mut m = Model::new(s.surface.clone(), Settings::default()).expect("model");
    for (i, c) in cameras().into_iter().enumerate() {
        add(&mut m, &s, c, [0.1 * (i % 8) as f32, 0.5, 0.9 - 0.05 * i as f32], ViewKind::Independent, Extreme::None);
    }
    // Dependent views, so that the texture depends on the directions as well as on the surface.
    add(&mut m, &s, scene::ring_camera(0, 6, 3.0, SIZE), [0.9, 0.1, 0.1], ViewKind::Dependent, Extreme::Auto);
    add(&mut m, &s, scene::ring_camera(1, 6, 3.0, SIZE), [0.1, 0.9, 0.1], ViewKind::Dependent, Extreme::Auto);
    m.build(&mut |_, _, _| {}).expect("build");
    let camera = scene::ring_camera(2, 5, 2.8, SIZE);
    let rest = m.texture(&camera, Mode::Full, None, None).expect("texture");
    // The whole object moved by `shift` and the camera with it: every texel sees what it saw.
    let shift = Vec3::new(0.25, -0.1, 0.4);
    let moved: Vec<Vec3> = scene::torus_vertices(24, 12).into_iter().map(|p| p + shift).collect();
    let r = camera.r();
    let t = camera.t() - glam::DMat3::from_cols_array_2d(&r).transpose() * shift.as_dvec3();
    let follows = Camera::new(camera.k(), r, t.to_array(), camera.size()).expect("camera");
    let carried = m.texture(&follows, Mode::Full, Some(&moved), None).expect("texture");
    assert!((carried.depth - rest.depth).abs() < 1e-4, "depth {} then {}", rest.depth, carried.depth);
    let worst = rest
        .rgba
        .iter()
        .zip(&carried.rgba)
        .map(|(a, b)| (0..4).map(|c| (a[c] - b[c]).abs()).fold(0.0, f32::max))
        .fold(0.0, f32::max);
    assert!(worst < 1e-3, "a texel changed by {worst}");
    // Bent rather than moved: the directions to the camera turn, and with them the dependent colours.
    let bent: Vec<Vec3> =
        scene::torus_vertices(24, 12).into_iter().map(|p| p + Vec3::new(0.0, 0.3 * p.x * p.x, 0.0)).collect();
    let other = m.texture(&camera, Mode::Full, Some(&bent), None).expect("texture");
    assert!(other.rgba.iter().zip(&rest.rgba).any(|(a, b)| (a[0] - b[0]).abs() > 1e-3));
    assert!(m.texture(&camera, Mode::Full, Some(&moved[1..]), None).is_err(), "a wrong vertex count is an error");
}
