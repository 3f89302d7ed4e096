//! Refilling what the frame shows (DESIGN.md §5): a render refills only the tiles of the cells
//! its camera can see, and a draw from another camera first fills what that one sees and the
//! refill left out. Either way the image equals the one drawn with the whole atlas refilled, in
//! every mode, deformed or not.

#[path = "../../../benches/scene.rs"]
mod scene;

use glam::{DVec3, Vec3};
use std::sync::Arc;
use vdtex_core::gpu::render::Scene;
use vdtex_core::model::Model;
use vdtex_core::texture::recon::Mode;
use vdtex_core::{Camera, Surface};

const SIZE: (u32, u32) = (200, 150);

/// The image of `model`'s whole atlas for `refill` in `mode` (and its deformation), drawn from
/// `draw`.
fn drawn_whole(model: &Model, mode: Mode, refill: &Camera, draw: &Camera, vertices: Option<&[Vec3]>) -> Vec<[f32; 4]> {
    let tex = model.texture(refill, mode, vertices, None).expect("texture");
    let atlas = model.atlas().expect("atlas");
    let mut scene = Scene::new(model.surface(), &atlas).expect("scene");
    scene.upload(&tex.rgba, None).expect("upload");
    let deformed = vertices.map(|v| model.surface().deformed(v).expect("deformed"));
    scene.draw(draw, None, deformed.as_ref().map(|d| (d, &*atlas)), None).expect("draw").2
}

fn max_difference(a: &[[f32; 4]], b: &[[f32; 4]]) -> f32 {
    a.iter().zip(b).flat_map(|(x, y)| (0..4).map(move |c| (x[c] - y[c]).abs())).fold(0.0, f32::max)
}

fn cameras() -> Vec<(&'static str, Camera)> {
    vec![
        ("ring", scene::ring_camera(2, 13, 3.0, SIZE)),
        ("above", scene::look_at(DVec3::new(0.2, 3.0, 0.3), SIZE)),
        // Close to the tube: most of the torus outside the frame.
        ("zoomed in", scene::look_at(DVec3::new(1.9, 0.35, 0.4), SIZE)),
        // Inside the tube (the solid): every face it sees faces away.
        ("inside", scene::look_at(DVec3::new(1.0, 0.05, 0.05), SIZE)),
    ]
}

#[test]
fn a_render_refills_what_its_camera_sees_and_draws_what_the_whole_atlas_would() {
    let surface = Arc::new(scene::torus(24, 12, 3));
    let model = scene::model(&surface, Some(8), 6, 4, (160, 120));
    let all = surface.num_base_cells();
    let moved: Vec<Vec3> =
        scene::torus_vertices(24, 12).iter().map(|p| Vec3::new(p.x * 1.1, p.y * 0.8 + 0.05 * p.x, p.z)).collect();
    for vertices in [None, Some(moved.as_slice())] {
        let deformed = vertices.map(|v| surface.deformed(v).expect("deformed"));
        for (name, cam) in cameras() {
            let seen = model.visible_cells(deformed.as_ref(), &cam).iter().filter(|&&s| s).count();
            match name {
                "inside" => assert!(seen > 0, "{name}"),
                "zoomed in" => assert!(seen < all / 3, "{name}: {seen} of {all}"),
                _ => assert!(seen < 2 * all / 3, "{name}: {seen} of {all}"),
            }
            for mode in [Mode::Full, Mode::Independent, Mode::Dependent, Mode::Coverage] {
                let (_, _, img) = model.render(&cam, mode, vertices, None, None).expect("render");
                let want = drawn_whole(&model, mode, &cam, &cam, vertices);
                let d = max_difference(&img, &want);
                assert!(d <= 1.0 / 255.0, "{name} {mode:?}: {d}");
                assert!(img.iter().filter(|p| p[3] > 0.0).count() > 500, "{name}: the torus is in the frame");
            }
        }
        // The viewer's drag: refilled for one camera, drawn from others (each first fills what it
        // sees that the refill left out, for the refill's camera).
        let cams = cameras();
        model.refill(&cams[2].1, Mode::Full, vertices, None).expect("refill");
        for (name, cam) in &cams {
            let (_, _, img) = model.draw(cam, vertices, None).expect("draw");
            let want = drawn_whole(&model, Mode::Full, &cams[2].1, cam, vertices);
            assert!(max_difference(&img, &want) <= 1.0 / 255.0, "drawn from {name} {}", max_difference(&img, &want));
        }
    }
}

#[test]
fn an_open_surface_hides_only_what_is_outside_the_frame() {
    // A single sheet of quads: its back faces show, so from behind it every quad in the frame is
    // seen.
    let pos: Vec<Vec3> = (0..25).map(|i| Vec3::new((i % 5) as f32 - 2.0, (i / 5) as f32 - 2.0, 0.0)).collect();
    let mut idx = Vec::new();
    for j in 0..4u32 {
        for i in 0..4u32 {
            idx.extend([j * 5 + i, j * 5 + i + 1, (j + 1) * 5 + i + 1, (j + 1) * 5 + i]);
        }
    }
    let off: Vec<u32> = (0..=16).map(|f| 4 * f).collect();
    let (mesh, report) = vdtex_core::Mesh::new(pos, &off, &idx, "sheet").expect("mesh");
    let surface = Arc::new(Surface::new(&mesh, report, 1).expect("surface"));
    let model = Model::new(surface.clone(), Default::default()).expect("model");
    for z in [6.0, -6.0] {
        let seen = model.visible_cells(None, &scene::look_at(DVec3::new(0.1, 0.2, z), SIZE));
        assert!(seen.iter().all(|&s| s), "from z = {z}");
    }
    // Looking along +z from z = 6: the sheet is behind the camera.
    let k = [[200.0, 0.0, 100.0], [0.0, 200.0, 75.0], [0.0, 0.0, 1.0]];
    let i3 = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    let away = Camera::new(k, i3, [0.0, 0.0, -6.0], SIZE).expect("camera");
    assert!(model.visible_cells(None, &away).iter().all(|&s| !s));
}
