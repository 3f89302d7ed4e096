"""Render time (DESIGN.md §5): atlas reconstruction, modes, camera depth, animation, rendering."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import around, cube_mesh, data_dir, field_image, sphere_mesh

import vdtex

SIZE = (160, 160)


def tiles(model: vdtex.Model, tex: np.ndarray):
    """(cell, tile (T+2, T+2, 4)) of an atlas."""
    tile = model.texels_per_cell + 2
    cols = model.atlas_size // tile
    for c in range(model.surface.num_base_cells):
        oy, ox = (c // cols) * tile, (c % cols) * tile
        yield c, tex[oy : oy + tile, ox : ox + tile]


@pytest.fixture(scope="module")
def sphere() -> vdtex.Surface:
    # Quads with triangle fans at the poles: every face is split, so corners of valence 3 (face
    # centroids of triangles), 4 and 24 (the poles) all occur.
    v, f = sphere_mesh(12, 16)
    return vdtex.Surface(v, f, layers=4)


@pytest.mark.parametrize("mesh", ["sphere", "cube"])
def test_a_constant_colour_reconstructs_exactly_everywhere(mesh, sphere) -> None:
    """Partition of unity: irregular corners and chart edges included, every texel and pixel."""
    surface = sphere if mesh == "sphere" else vdtex.Surface(*cube_mesh(), layers=3)
    colour = np.array([0.2, 0.55, 0.8], np.float32)
    m = vdtex.Model(surface, texels_per_cell=6)
    for cam in around():
        m.add_view(np.broadcast_to(colour, (SIZE[1], SIZE[0], 3)).copy(), cam)
    valence, _ = surface.corner_valence()
    assert set(np.unique(valence)) - {4}, "the mesh must have irregular corners"
    m.build()
    assert m.provenance_counts(m.surface.layers)["unseen"] == 0
    for mode in ["full", "independent", "dependent"]:
        for cam in around(3, radius=3.0)[:4]:
            tex = m.texture(cam, mode)
            used = tex[..., 3] > 0
            assert used.sum() == surface.num_base_cells * (m.texels_per_cell + 2) ** 2
            np.testing.assert_allclose(tex[used][:, :3], np.broadcast_to(colour, (used.sum(), 3)), atol=2e-6)
    img = m.render(around(3, radius=3.0)[1])
    covered = img[..., 3] > 0.999
    assert covered.mean() > 0.1
    np.testing.assert_allclose(img[covered][:, :3], np.broadcast_to(colour, (covered.sum(), 3)), atol=1e-5)
    assert np.all(img[img[..., 3] == 0][:, :3] == 0), "the background is transparent black"


def seams(model: vdtex.Model, tex: np.ndarray, cells) -> tuple[float, float]:
    """(max jump between a tile's edge texels and its border texels — which sample the neighbour
    across the chart edge — , max jump between neighbouring interior texels), over `cells`."""
    seam, inner = 0.0, 0.0
    for c, t in tiles(model, tex):
        if c not in cells:
            continue
        t = t[..., :3]
        for b, i in [
            (t[1:-1, 0], t[1:-1, 1]),
            (t[1:-1, -1], t[1:-1, -2]),
            (t[0, 1:-1], t[1, 1:-1]),
            (t[-1, 1:-1], t[-2, 1:-1]),
        ]:
            seam = max(seam, float(np.abs(b - i).max()))
        core = t[1:-1, 1:-1]
        inner = max(inner, float(np.abs(np.diff(core, axis=0)).max()), float(np.abs(np.diff(core, axis=1)).max()))
    return seam, inner


@pytest.mark.parametrize("mesh", ["sphere", "cube"])
def test_a_smooth_field_shows_no_seam_across_chart_edges(mesh, sphere) -> None:
    surface = sphere if mesh == "sphere" else vdtex.Surface(*cube_mesh(), layers=3)
    # Looking at a corner of the cube: three faces (charts) in view, all at cos ≈ 0.58.
    cam = vdtex.camera.orbit(1, radius=3.0, elevation_deg=35, start_deg=45, size=(400, 400))[0]
    m = vdtex.Model(surface)
    m.add_view(field_image(surface, cam, lambda p, c: 0.5 + 0.4 * p), cam)
    m.build()
    tex = m.texture(cam, "independent")
    # The cells facing the camera, whose data all comes from the one view.
    d = np.asarray(cam.position) / np.linalg.norm(cam.position)
    cells = set(np.flatnonzero(surface.cell_normals(0) @ d > 0.4).tolist())
    assert len(cells) >= 3
    seam, inner = seams(m, tex, cells)
    assert inner > 0.0
    assert seam <= 1.25 * inner + 1e-3, (seam, inner)


def test_each_dependent_view_wins_from_its_own_camera(sphere) -> None:
    m = vdtex.Model(sphere)
    for cam in around():
        m.add_view(np.full((SIZE[1], SIZE[0], 3), 0.5, np.float32), cam)
    a = vdtex.camera.orbit(1, radius=4.0, elevation_deg=15, start_deg=0, size=SIZE)[0]
    b = vdtex.camera.orbit(1, radius=4.0, elevation_deg=15, start_deg=90, size=SIZE)[0]
    red, blue = np.array([1.0, 0.1, 0.1], np.float32), np.array([0.1, 0.1, 1.0], np.float32)
    m.add_view(np.broadcast_to(red, (SIZE[1], SIZE[0], 3)).copy(), a, kind="dependent", extreme_points="auto")
    m.add_view(np.broadcast_to(blue, (SIZE[1], SIZE[0], 3)).copy(), b, kind="dependent", extreme_points="auto")
    m.build()
    for cam, own, other in [(a, red, blue), (b, blue, red)]:
        img = m.render(cam)
        px = img[img[..., 3] > 0.999][:, :3]
        assert len(px) > 1000
        wins = np.linalg.norm(px - own, axis=1) < np.linalg.norm(px - other, axis=1)
        assert wins.mean() >= 0.95, wins.mean()
    # From the front, between the two and outside both polygons, neither shows: grey.
    front = vdtex.camera.orbit(1, radius=4.0, elevation_deg=15, start_deg=225, size=SIZE)[0]
    img = m.render(front)
    px = img[img[..., 3] > 0.999][:, :3]
    assert np.abs(px - 0.5).max(axis=1).mean() < 0.05


def two_dependent_views(surface: vdtex.Surface) -> vdtex.Model:
    """Grey independent views all around, a red and a blue dependent view 90° apart ("auto")."""
    m = vdtex.Model(surface)
    for cam in around():
        m.add_view(np.full((SIZE[1], SIZE[0], 3), 0.5, np.float32), cam)
    for deg, rgb in [(0, (1.0, 0.1, 0.1)), (90, (0.1, 0.1, 1.0))]:
        cam = vdtex.camera.orbit(1, radius=4.0, elevation_deg=15, start_deg=deg, size=SIZE)[0]
        img = np.broadcast_to(np.array(rgb, np.float32), (SIZE[1], SIZE[0], 3)).copy()
        m.add_view(img, cam, kind="dependent", extreme_points="auto")
    m.build()
    return m


def test_skipped_lookups_change_no_texel(sphere) -> None:
    """Per frame, groups of cells whose arrays the camera cannot reach are not looked up
    (rust/core/src/cull.rs). With `vertices=` at rest every array is looked up: same atlas."""
    m = two_dependent_views(sphere)
    rest, _ = sphere_mesh(12, 16)
    cams = around(12) + around(6, radius=2.2) + around(6, radius=12.0)
    shows = 0
    for cam in cams:
        skipped = m.texture(cam, "dependent")
        np.testing.assert_allclose(skipped, m.texture(cam, "dependent", vertices=rest), atol=1e-5)
        shows += np.abs(skipped - m.texture(cam, "independent")).max() > 0.1
    # Both outcomes occur: cameras that see a dependent colour and cameras that see none.
    assert 0 < shows < len(cams), shows


def test_texture_into_a_kept_buffer(sphere) -> None:
    m = two_dependent_views(sphere)
    cam = around(2)[0]
    buf = np.full((m.atlas_size, m.atlas_size, 4), np.nan, np.float32)
    assert m.texture(cam, out=buf) is buf
    np.testing.assert_array_equal(buf, m.texture(cam))  # unused texels overwritten with 0
    other = around(2)[1]
    m.texture(other, out=buf)
    np.testing.assert_array_equal(buf, m.texture(other))
    a = m.atlas_size
    for bad, what in [
        (np.zeros((a, a, 4), np.float64), "float64"),
        (np.zeros((a, a - 1, 4), np.float32), "shape"),
        (np.zeros((a, a, 8), np.float32)[..., ::2], "C-contiguous"),
        ([[0.0]], "list"),
    ]:
        with pytest.raises(ValueError, match=f"out: expected .*{what}"):
            m.texture(cam, out=bad)
    frozen = np.zeros((a, a, 4), np.float32)
    frozen.flags.writeable = False
    with pytest.raises(ValueError, match="not writable"):
        m.texture(cam, out=frozen)


def test_blend_points_mix_independent_and_dependent(sphere) -> None:
    m = vdtex.Model(sphere)
    cams = around()
    for cam in cams:
        m.add_view(np.full((SIZE[1], SIZE[0], 3), 0.2, np.float32), cam)
        m.add_view(np.full((SIZE[1], SIZE[0], 3), 0.8, np.float32), cam, kind="dependent")
    m.build()
    cam = cams[0]
    ind, dep = m.texture(cam, "independent"), m.texture(cam, "dependent")
    np.testing.assert_array_equal(m.texture(cam), dep)  # no blend points: B = 0
    look = -np.asarray(cam.position)
    m.add_blend_point(cam.position, look, 1.0)
    assert m.blend_falloff[0] == 0.0 and m.blend_falloff[1] == pytest.approx(np.linalg.norm(cam.position), rel=1e-5)
    np.testing.assert_allclose(m.texture(cam), ind, atol=1e-6)  # at the blend point B = 1
    m.blend_points = [(cam.position, look, 0.25)]
    full = m.texture(cam)
    used = full[..., 3] > 0
    np.testing.assert_allclose(full[used], 0.25 * ind[used] + 0.75 * dep[used], atol=1e-5)
    with pytest.raises(ValueError, match="value must be in"):
        m.add_blend_point(cam.position, look, 2.0)
    with pytest.raises(ValueError, match="direction is zero"):
        m.blend_points = [(cam.position, (0, 0, 0), 0.5)]
    assert len(m.blend_points) == 1, "a refused change leaves the blend points as they were"


def test_the_blend_function_at_hand_computed_points() -> None:
    f = vdtex.BlendFunction([((0, 0, 0), (1, 0, 0), 1.0), ((2, 0, 0), (0, 1, 0), 0.0)])
    assert (f.c_v, f.c_p) == (0.0, 2.0)  # nearest other direction: cos 90° = 0; nearest position: 2
    # At (0.5, 0, 0) looking along (1, 1, 0): s_0 = cos45°·(1 − 0.5/2), s_1 = cos45°·(1 − 1.5/2).
    assert f((0.5, 0, 0), (1, 1, 0)) == pytest.approx(0.75, abs=1e-6)
    assert f((0, 0, 0), (-1, -1, 0)) == 0.0  # no point applies
    assert f((0, 0, 0), (1, 0, 0)) == 1.0
    # Three points: c_v = mean nearest cosine, c_p = mean nearest distance.
    g = vdtex.BlendFunction([((0, 0, 0), (1, 0, 0), 1.0), ((1, 0, 0), (1, 1, 0), 0.5), ((3, 0, 0), (0, 1, 0), 0.0)])
    assert g.c_v == pytest.approx(np.cos(np.pi / 4), abs=1e-6)
    assert g.c_p == pytest.approx((1 + 1 + 2) / 3, abs=1e-6)
    # Overrides: at (1, 0, 0) along +x with c_v = 0, c_p = 2: s = (1·0.5, cos45·1, 0·…) → B.
    h = vdtex.BlendFunction(g.points, c_v=0.0, c_p=2.0)
    s0, s1 = 1.0 * 0.5, np.cos(np.pi / 4) * 1.0
    assert h((1, 0, 0), (1, 0, 0)) == pytest.approx((1.0 * s0 + 0.5 * s1) / (s0 + s1), abs=1e-6)
    with pytest.raises(ValueError, match="c_p"):
        vdtex.BlendFunction([((0, 0, 0), (1, 0, 0), 1.0)], c_p=-1.0)


def test_camera_depth_agrees_with_the_id_buffer(sphere) -> None:
    m = vdtex.Model(sphere)
    for radius in [2.5, 4.0, 8.0, 20.0]:
        for size in [(120, 90), (400, 300)]:
            cam = vdtex.camera.orbit(1, radius=radius, elevation_deg=25, size=size)[0]
            view = vdtex.View(sphere, np.zeros((size[1], size[0], 3), np.float32), cam)
            assert m.camera_depth(cam) == pytest.approx(view.depth, abs=0.25), (radius, size)


def test_camera_depth_agrees_on_a_real_capture() -> None:
    d = data_dir("dtu_scan24")
    records = vdtex.io.read_colmap(d / "sparse", d / "images")[:4]
    surface = vdtex.Surface.from_obj(next(d.glob("*.obj")), layers=5)
    m = vdtex.Model(surface)
    for r in records:
        view = vdtex.View(surface, np.zeros((r.camera.size[1], r.camera.size[0], 3), np.float32), r.camera)
        assert m.camera_depth(r.camera) == pytest.approx(view.depth, abs=0.25), r.name


def test_a_bent_mesh_keeps_each_cells_colour_on_that_cell() -> None:
    # A strip of quads along x, bent into an arc: same topology, new vertex positions.
    nx, ny = 12, 3
    xs, ys = np.meshgrid(np.linspace(-1, 1, nx + 1), np.linspace(-0.25, 0.25, ny + 1))
    flat = np.stack([xs.ravel(), ys.ravel(), np.zeros(xs.size)], 1)
    faces = [
        [j * (nx + 1) + i, j * (nx + 1) + i + 1, (j + 1) * (nx + 1) + i + 1, (j + 1) * (nx + 1) + i]
        for j in range(ny)
        for i in range(nx)
    ]
    angle = flat[:, 0] * 0.9
    bent = np.stack([np.sin(angle) / 0.9, flat[:, 1], (np.cos(angle) - 1) / 0.9], 1)
    surface = vdtex.Surface(flat, faces, layers=0)  # one layer: the depth cannot change the layer mix
    palette = np.random.default_rng(3).uniform(0.1, 0.9, (surface.num_base_cells, 3)).astype(np.float32)
    cam = vdtex.Camera.look_at((0, 0, 3), (0, 0, 0), fov_y_deg=50, size=(240, 120))
    m = vdtex.Model(surface, texels_per_cell=8)
    m.add_view(field_image(surface, cam, lambda p, c: palette[c]), cam)
    m.build()
    rest = m.texture(cam, "independent")
    moved = m.texture(cam, "independent", vertices=bent)
    np.testing.assert_array_equal(moved, rest)  # the colours live on the cells, not in space
    # Render the bent strip; every pixel shows the atlas colour of the (cell, u, v) it sees.
    cam2 = vdtex.Camera.look_at((0.3, 0.5, 2.5), (0, 0, -0.4), fov_y_deg=50, size=(240, 160))
    img = m.render(cam2, "independent", vertices=bent)
    r = vdtex.rasterize(vdtex.Surface(bent, faces, layers=0), cam2, supersample=1)
    inside = (r.cell >= 0) & (img[..., 3] > 0.999)
    inside[1:-1, 1:-1] &= (r.cell[:-2, 1:-1] == r.cell[1:-1, 1:-1]) & (r.cell[2:, 1:-1] == r.cell[1:-1, 1:-1])
    assert inside.sum() > 2000
    tile, t = m.texels_per_cell + 2, m.texels_per_cell
    cols = m.atlas_size // tile
    c, uv = r.cell[inside], r.uv[inside]
    x = (c % cols) * tile + 1 + uv[:, 0] * t - 0.5
    y = (c // cols) * tile + 1 + uv[:, 1] * t - 0.5
    x0, y0 = np.floor(x).astype(int), np.floor(y).astype(int)
    fx, fy = (x - x0)[:, None], (y - y0)[:, None]
    a = rest[..., :3]
    expected = (a[y0, x0] * (1 - fx) + a[y0, x0 + 1] * fx) * (1 - fy) + (
        a[y0 + 1, x0] * (1 - fx) + a[y0 + 1, x0 + 1] * fx
    ) * fy
    assert np.abs(img[inside][:, :3] - expected).mean() < 2e-3
    with pytest.raises(ValueError, match="vertices"):
        m.texture(cam, vertices=bent[:-1])
    with pytest.raises(ValueError, match="non-finite"):
        m.texture(cam, vertices=np.where(np.arange(len(bent))[:, None] == 3, np.nan, bent))


def test_coverage_shows_each_independent_view_in_its_colour(sphere) -> None:
    m = vdtex.Model(sphere)
    a, b = vdtex.camera.orbit(2, radius=4.0, elevation_deg=0, size=SIZE)
    va = m.add_view(np.full((SIZE[1], SIZE[0], 3), 0.3, np.float32), a)
    vb = m.add_view(np.full((SIZE[1], SIZE[0], 3), 0.3, np.float32), b)
    colours = m.coverage_colors()
    assert set(colours) == {va, vb} and colours[va] != colours[vb]
    for cam, view in [(a, va), (b, vb)]:
        img = m.render(cam, "coverage")
        centre = img[SIZE[1] // 2 - 5 : SIZE[1] // 2 + 5, SIZE[0] // 2 - 5 : SIZE[0] // 2 + 5, :3]
        np.testing.assert_allclose(centre.reshape(-1, 3).mean(0), colours[view], atol=0.02)
    with pytest.raises(ValueError, match="mode must be"):
        m.texture(a, "shiny")  # type: ignore[arg-type]


def test_texture_is_deterministic_across_thread_counts(sphere) -> None:
    m = vdtex.Model(sphere)
    cams = around(4)
    for i, cam in enumerate(cams):
        m.add_view(
            np.full((SIZE[1], SIZE[0], 3), 0.1 + 0.1 * i, np.float32), cam, kind="dependent" if i % 2 else "independent"
        )
    m.build()
    one = m.texture(cams[1], threads=1)
    np.testing.assert_array_equal(one, m.texture(cams[1], threads=2))
    np.testing.assert_array_equal(one, m.texture(cams[1]))
    with pytest.raises(ValueError, match="thread"):
        m.texture(cams[1], threads=0)


def test_render_size_and_atlas_settings(sphere) -> None:
    m = vdtex.Model(sphere, texels_per_cell=4)
    cam = around(2)[0]
    m.add_view(np.full((SIZE[1], SIZE[0], 3), 0.4, np.float32), cam)
    tex = m.texture(cam)
    assert tex.dtype == np.float32 and tex.shape == (m.atlas_size, m.atlas_size, 4)
    cols = int(np.ceil(np.sqrt(sphere.num_base_cells)))
    assert m.atlas_size == cols * 6 and m.texels_per_cell == 4
    img = m.render(cam, size=(64, 48))
    assert img.shape == (48, 64, 4) and img.dtype == np.float32
    full = m.render(cam)
    assert full.shape == (SIZE[1], SIZE[0], 4)
    # The same camera at a quarter of the pixels covers the same fraction of the image.
    assert img[..., 3].mean() == pytest.approx(full[..., 3].mean(), abs=0.02)
    assert vdtex.Model(sphere).texels_per_cell == min(
        2**sphere.layers, int(np.sqrt(4 * 2**20 / sphere.num_base_cells)) - 2
    )
    with pytest.raises(ValueError, match="texels_per_cell"):
        vdtex.Model(sphere, texels_per_cell=0)
    with pytest.raises(ValueError, match="at most 16384"):
        vdtex.Model(sphere, texels_per_cell=10_000)
    with pytest.raises(vdtex.InputError, match=r"size \(width\) must be in 1..="):
        m.render(cam, size=(0, 10))


def test_a_render_is_a_refill_then_a_draw(sphere) -> None:
    """render = refill_texture + draw, bit for bit; draw keeps the last texture for any camera;
    a refill on one thread and draws on another share the model (the viewer's drag)."""
    import threading

    m = vdtex.Model(sphere, texels_per_cell=4)  # an atlas whose rows need padding for the upload
    assert (m.atlas_size * 16) % 256 != 0
    cams = around(4, radius=3.0)
    for i, cam in enumerate(cams):
        m.add_view(np.full((SIZE[1], SIZE[0], 3), 0.2 + 0.2 * i, np.float32), cam)
    m.add_view(np.full((SIZE[1], SIZE[0], 3), 0.9, np.float32), cams[1], kind="dependent")
    with pytest.raises(vdtex.InputError, match="no texture to draw yet"):
        m.draw(cams[0])
    for mode in ("full", "independent", "coverage"):
        depth = m.refill_texture(cams[1], mode)
        assert depth == pytest.approx(m.camera_depth(cams[1]))
        np.testing.assert_array_equal(m.draw(cams[1]), m.render(cams[1], mode))
    # Drawing from another camera keeps the last texture (camera 1's coverage colours): not
    # camera 2's render, but its shape.
    m.refill_texture(cams[1], "coverage")
    stale, fresh = m.draw(cams[2], size=(80, 60)), m.render(cams[2], size=(80, 60))
    np.testing.assert_array_equal(stale[..., 3], fresh[..., 3])
    assert np.abs(stale[..., :3] - fresh[..., :3]).max() > 0.05
    # A texture refilled on another thread while this one draws.
    errors: list[BaseException] = []

    def refills() -> None:
        try:
            for cam in cams * 3:
                m.refill_texture(cam)
        except BaseException as e:  # reported below
            errors.append(e)

    t = threading.Thread(target=refills)
    t.start()
    frames = [m.draw(cams[k % 4], size=(40, 40)) for k in range(12)]
    t.join()
    assert not errors and all(f.shape == (40, 40, 4) for f in frames)
    m.refill_texture(cams[3])
    np.testing.assert_array_equal(m.draw(cams[3]), m.render(cams[3]))


def test_a_training_view_of_spot_is_reproduced() -> None:
    """Independent views of the textured spot cow; rendering from a training camera gives its
    image back at PSNR ≥ 30 dB over covered pixels."""
    d = data_dir("spot")
    v, vt, f, ft = _read_obj_uv(d / "spot_triangulated.obj")
    texture = vdtex.read_image(d / "spot_texture.png").astype(np.float32) / 255.0
    surface = vdtex.Surface.from_obj(d / "spot_triangulated.obj", layers=5)
    target, size = (0.0, 0.1, 0.2), (320, 320)
    cams = (
        vdtex.camera.orbit(8, target, 2.2, elevation_deg=15, size=size)
        + vdtex.camera.orbit(4, target, 2.2, elevation_deg=60, size=size, start_deg=45)
        + vdtex.camera.orbit(4, target, 2.2, elevation_deg=-40, size=size, start_deg=20)
    )

    def colour(points: np.ndarray, cells: np.ndarray) -> np.ndarray:
        # Triangle t's corner k is cell 3t + k; barycentrics of the point give its texture (u, v).
        t = cells // 3
        a, b, c = v[f[t, 0]], v[f[t, 1]], v[f[t, 2]]
        e0, e1, e2 = b - a, c - a, points - a
        d00, d01, d11 = (e0 * e0).sum(1), (e0 * e1).sum(1), (e1 * e1).sum(1)
        d20, d21 = (e2 * e0).sum(1), (e2 * e1).sum(1)
        den = d00 * d11 - d01 * d01
        bv, bw = (d11 * d20 - d01 * d21) / den, (d00 * d21 - d01 * d20) / den
        uv = (1 - bv - bw)[:, None] * vt[ft[t, 0]] + bv[:, None] * vt[ft[t, 1]] + bw[:, None] * vt[ft[t, 2]]
        return _bilinear(texture, np.clip(uv[:, 0], 0, 1), 1 - np.clip(uv[:, 1], 0, 1))

    images = [field_image(surface, cam, colour) for cam in cams]
    m = vdtex.Model(surface)
    for cam, img in zip(cams, images, strict=True):
        m.add_view(img, cam)
    for i in [0, 5, 9]:
        out, truth = m.render(cams[i]), images[i]
        covered = (out[..., 3] > 0.999) & (truth[..., 3] > 0.999)
        assert covered.mean() > 0.3
        mse = float(((out[..., :3] - truth[..., :3])[covered] ** 2).mean())
        assert 10 * np.log10(1.0 / mse) >= 30.0, (i, 10 * np.log10(1.0 / mse))


def _read_obj_uv(path) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    v, vt, f, ft = [], [], [], []
    for line in path.read_text().splitlines():
        p = line.split()
        if p and p[0] == "v":
            v.append([float(x) for x in p[1:4]])
        elif p and p[0] == "vt":
            vt.append([float(x) for x in p[1:3]])
        elif p and p[0] == "f":
            f.append([int(c.split("/")[0]) - 1 for c in p[1:]])
            ft.append([int(c.split("/")[1]) - 1 for c in p[1:]])
    return np.array(v), np.array(vt), np.array(f), np.array(ft)


def _bilinear(img: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    h, w = img.shape[:2]
    x, y = u * w - 0.5, v * h - 0.5
    x0, y0 = np.floor(x).astype(int), np.floor(y).astype(int)
    fx, fy = (x - x0)[:, None], (y - y0)[:, None]

    def at(yy, xx):
        return img[np.clip(yy, 0, h - 1), np.clip(xx, 0, w - 1), :3]

    return (at(y0, x0) * (1 - fx) + at(y0, x0 + 1) * fx) * (1 - fy) + (
        at(y0 + 1, x0) * (1 - fx) + at(y0 + 1, x0 + 1) * fx
    ) * fy


def test_the_direction_to_a_close_camera_is_taken_per_texel() -> None:
    """One flat cell with hemisphere arrays (dependent_layers=0), red seen from the left at 45°,
    blue from the right. A camera 0.6 above its centre sees each texel from another direction:
    the texels on the left look up the direction towards the right (blue), those on the right the
    left (red), from +0.58 to −0.58 in blue − red across the cell in this run. One direction per
    cell (its centre's, straight up) would give one colour everywhere."""
    s = (128, 128)
    v = np.array([[-1, 0, -1], [-1, 0, 1], [1, 0, 1], [1, 0, -1]], np.float32)
    surface = vdtex.Surface(v, [[0, 1, 2, 3]], layers=3)
    m = vdtex.Model(surface, hemisphere=8, dependent_layers=0)
    for eye in [(0, 4, 0.01), (0.5, 4, 0.5), (-0.5, 4, -0.5)]:
        cam = vdtex.Camera.look_at(eye, (0, 0, 0), up=(0, 0, 1), size=s)
        m.add_view(np.full((s[1], s[0], 3), 0.5, np.float32), cam)
    red, blue = np.array([1, 0.1, 0.1], np.float32), np.array([0.1, 0.1, 1], np.float32)
    for eye, c in [((-3, 3, 0), red), ((3, 3, 0), blue)]:
        cam = vdtex.Camera.look_at(eye, (0, 0, 0), size=s)
        m.add_view(np.broadcast_to(c, (s[1], s[0], 3)).copy(), cam, kind="dependent", extreme_points="auto")
    m.build()
    cam = vdtex.Camera.look_at((0, 0.6, 0), (0, 0, 0), up=(0, 0, 1), fov_y_deg=120, size=s)
    img = m.render(cam)
    covered = img[..., 3] > 0.999
    r = vdtex.rasterize(surface, cam, supersample=1)
    hit = r.cell >= 0
    x = np.full(r.cell.shape, np.nan)
    x[hit] = surface.evaluate(r.cell[hit], r.uv[hit])[0][:, 0]
    blue_minus_red = img[..., 2] - img[..., 0]
    bands = [blue_minus_red[covered & (x >= lo) & (x < lo + 0.5)].mean() for lo in (-1.0, -0.5, 0.0, 0.5)]
    assert bands[0] > 0.4 and bands[3] < -0.4, bands
    assert bands[0] > bands[1] > bands[2] > bands[3], bands
