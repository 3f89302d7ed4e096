"""Captures (DESIGN.md §4, "Captures"): photos that feed both pyramids, full strength from a
view's own camera, the partition of unity of "auto" extreme points, re-imaging dependent views,
memory refusal, layers from the data."""

from __future__ import annotations

import time

import numpy as np
import numpy.typing as npt
import pytest
from conftest import around, data_dir, field_image, sphere_mesh

import vdtex
from vdtex import Provenance

SIZE = (160, 160)
GREY = 0.5


@pytest.fixture(scope="module")
def ball() -> vdtex.Surface:
    return vdtex.Surface(*sphere_mesh(16, 24), layers=5)


def smooth(points: np.ndarray, _cells: np.ndarray) -> np.ndarray:
    """A smooth colour field on the unit sphere, far from grey."""
    x, y, z = points.T
    return np.stack([0.55 + 0.35 * np.sin(2.0 * x + 1.0), 0.3 + 0.25 * y, 0.75 - 0.2 * np.cos(1.5 * z)], 1)


def grey_base(surface: vdtex.Surface, **kwargs) -> vdtex.Model:
    m = vdtex.Model(surface, **kwargs)
    for cam in around(size=SIZE):
        m.add_view(np.full((SIZE[1], SIZE[0], 3), GREY, np.float32), cam)
    return m


def camera_at_depth(surface: vdtex.Surface, depth: float, azimuth: float = 30.0, elevation: float = 20.0):
    """A camera looking at the sphere whose view has the given depth (bisection on the distance)."""
    blank = np.zeros((SIZE[1], SIZE[0], 3), np.float32)

    def cam(d: float) -> vdtex.Camera:
        return vdtex.camera.orbit(1, radius=d, elevation_deg=elevation, start_deg=azimuth, size=SIZE)[0]

    lo, hi = 2.0, 40.0  # depth falls as the camera moves away
    for _ in range(30):
        mid = (lo * hi) ** 0.5
        if vdtex.View(surface, blank, cam(mid)).depth > depth:
            lo = mid
        else:
            hi = mid
    c = cam((lo * hi) ** 0.5)
    assert abs(vdtex.View(surface, blank, c).depth - depth) < 0.3
    return c


def covered_psnr(out: np.ndarray, truth: np.ndarray) -> float:
    covered = (out[..., 3] > 0.999) & (truth[..., 3] > 0.999)
    assert covered.mean() > 0.2
    mse = float(((out[..., :3] - truth[..., :3])[covered] ** 2).mean())
    return 10 * np.log10(1.0 / max(mse, 1e-12))


def test_a_dependent_view_between_two_layers_shows_its_own_image_at_full_strength(ball) -> None:
    """A dependent view at depth 2.5 over a grey base reproduces its image from its camera (the
    report's rule shows it at about half strength there: its depth share on each layer). The
    photo's alpha is coverage, antialiased at the silhouette: over the id pixels' own coverage it
    is a full mask, so the silhouette shows the photo too, not the grey base. (From 20° of
    elevation the pole, a corner of 24 cells whose hat functions reach past the one ring of
    dependent flood beyond what the view sees, sits on the silhouette: 38.8 dB.)"""
    cam = camera_at_depth(ball, 2.5, elevation=45)
    img = field_image(ball, cam, smooth)
    scores = {}
    for strength in ("normalised", "report"):
        m = grey_base(ball, dependent_strength=strength)
        v = m.add_view(img, cam, kind="dependent")
        assert v.bracketing_layers == (2, 3)
        m.build()
        scores[strength] = covered_psnr(m.render(cam), img)
    assert scores["normalised"] >= 40.0, scores
    assert scores["report"] < 25.0, scores
    # A photo alone (kind "both") is its own base coat and shows itself just as well.
    m = vdtex.Model(ball)
    m.add_view(img, cam, kind="both")
    m.build()
    assert covered_psnr(m.render(cam), img) >= 40.0


def two_auto_views(partition: str, apart: int, hemisphere: int = 8) -> tuple[vdtex.Model, list[vdtex.Camera]]:
    """A grey base coat on the spot cow and two dependent views `apart` degrees apart with "auto"
    extreme points: red, then blue."""
    surface = vdtex.Surface.from_obj(data_dir("spot") / "spot_triangulated.obj", layers=4)
    target = (0.0, 0.1, 0.2)
    m = vdtex.Model(surface, partition=partition, hemisphere=hemisphere)
    for cam in around(radius=2.5, size=SIZE):
        m.add_view(np.full((SIZE[1], SIZE[0], 3), GREY, np.float32), cam)
    cams = [vdtex.camera.orbit(1, target, 2.2, elevation_deg=20, start_deg=a, size=SIZE)[0] for a in (40, 40 + apart)]
    for cam, rgb in zip(cams, (RED, BLUE)):
        m.add_view(np.broadcast_to(rgb, (SIZE[1], SIZE[0], 3)).copy(), cam, kind="dependent", extreme_points="auto")
    m.build()
    return m, cams


RED, BLUE = np.array([1.0, 0.1, 0.1], np.float32), np.array([0.1, 0.1, 1.0], np.float32)


@pytest.mark.parametrize("apart", [30, 60])
@pytest.mark.parametrize("partition", ["nearest", "delaunay"])
def test_two_auto_views_each_win_from_their_own_camera(apart: int, partition: str) -> None:
    """Two dependent views `apart` degrees apart on the spot cow, "auto" extreme points, grey base:
    from its own camera each shows its colour on ≥ 95 % of the covered pixels, and on ≥ 95 % of
    those that see the surface at a grazing angle."""
    m, cams = two_auto_views(partition, apart)
    surface = m.surface
    for cam, own, other in [(cams[0], RED, BLUE), (cams[1], BLUE, RED)]:
        img = m.render(cam)
        covered = img[..., 3] > 0.999
        r = vdtex.rasterize(surface, cam, supersample=1)
        hit = r.cell >= 0
        pts, normals, _ = surface.evaluate(r.cell[hit], r.uv[hit])
        to_cam = cam.position - pts
        cos = np.full(r.cell.shape, 1.0)
        cos[hit] = np.abs((normals * to_cam).sum(1)) / np.linalg.norm(to_cam, axis=1)
        px = img[..., :3]
        wins = np.linalg.norm(px - own, axis=-1) < np.linalg.norm(px - other, axis=-1)
        grazing = covered & (cos < 0.3)
        assert covered.sum() > 1000 and grazing.sum() > 50
        assert wins[covered].mean() >= 0.95, (apart, partition, wins[covered].mean())
        # Grazing pixels alone: 99.3-100 % at 60°, 97.4-99.9 % at 30° (89 % for blue before
        # views took the cells their id pixels missed at grazing angles: pyramid/missed.rs).
        assert wins[grazing].mean() >= 0.95, (apart, partition, wins[grazing].mean())


def own_share(m: vdtex.Model, cam: vdtex.Camera, own: npt.NDArray[np.float32]) -> float:
    """Median over the covered pixels of how much of `own` over the grey base the render shows."""
    img = m.render(cam)
    px = img[..., :3][img[..., 3] > 0.999]
    g = np.full(3, GREY, np.float32)
    return float(np.median((px - g) @ (own - g) / ((own - g) @ (own - g))))


def test_epipole_consistent_weights_let_each_view_own_its_direction() -> None:
    """partition="nearest" divides ULR's weights by the distance, so a view owns the directions
    near its own: from its camera each of two views 30° apart shows ≥ 80 % of its colour (82 and
    91 % in this run, n = 16); ULR's weights as published ("ulr") leave it 52 and 63 %."""
    shares = {}
    for partition in ("nearest", "ulr"):
        m, cams = two_auto_views(partition, 30, hemisphere=16)
        shares[partition] = [own_share(m, cams[0], RED), own_share(m, cams[1], BLUE)]
    assert min(shares["nearest"]) >= 0.8, shares
    assert max(shares["ulr"]) <= 0.7, shares
    assert all(a - b >= 0.2 for a, b in zip(shares["nearest"], shares["ulr"])), shares
    with pytest.raises(ValueError, match='partition must be "nearest", "ulr", "delaunay" or "fit"'):
        vdtex.Model(m.surface, partition="closest")  # type: ignore[arg-type]


def test_fitted_directions_beat_the_nearest_three_on_held_out_highlights() -> None:
    """partition="fit" (the capture default) against "nearest" on spot_glossy's moving highlights,
    scored on three of its held-out views: the fit is over 1 dB ahead (1.8 on all twelve,
    benches/README.md) and its SSIM no lower."""
    from vdtex.eval import evaluate

    d = data_dir("spot_glossy")
    records = vdtex.io.read_colmap(d / "sparse", d / "images")
    held = vdtex.io.read_colmap(d / "heldout" / "sparse", d / "heldout" / "images")[::4]
    mesh = data_dir("spot") / "spot_triangulated.obj"
    scores = {}
    for partition in ("nearest", "fit"):
        s = evaluate(records, mesh, heldout=held, dependent="all", partition=partition)
        scores[partition] = (np.mean([x.psnr for x in s]), np.mean([x.ssim for x in s]))
    assert scores["fit"][0] >= scores["nearest"][0] + 1.0, scores
    assert scores["fit"][1] >= scores["nearest"][1], scores


def test_a_photo_feeds_both_pyramids(ball) -> None:
    cam = camera_at_depth(ball, 3.0)
    img = field_image(ball, cam, smooth)
    m = vdtex.Model(ball)
    v = m.add_view(img, cam, kind="both")
    assert v.kind == "both"
    m.build()
    # The base coat at the layers of its depth plus the level-of-detail bias, the hemisphere
    # arrays at those of the depth itself.
    fine = min(int(np.floor(v.depth + vdtex.DEFAULT_LOD_BIAS)), ball.layers)
    keys, _, mask = v.cell_colors(fine)
    assert (m.layer(fine).provenance[keys[mask > 0]] == Provenance.VIEW).all()
    keys, _, mask = v.cell_colors(v.bracketing_layers[0])
    assert np.isin(keys[mask > 0], m.layer(v.bracketing_layers[0]).dependent_cells).mean() > 0.99
    with pytest.raises(ValueError, match='kind must be "independent", "dependent" or "both"'):
        m.add_view(img, cam, kind="photo")


@pytest.mark.parametrize(("dependent_layers", "partition"), [(2, "nearest"), (None, "nearest"), (2, "fit")])
def test_re_imaging_a_dependent_view_equals_a_build_from_scratch(ball, dependent_layers, partition) -> None:
    """Re-imaging dependent views (with and without a mask) re-splats their cells from the cached
    lists, or replays the terms of a view re-imaged again, and redoes what depends on them (with
    arrays up to layer 2; up to L, whose flood reaches many rings, the dependent pyramid is
    splatted again whole); the result equals a model built from scratch with the new images, bit
    for bit."""
    rng = np.random.default_rng(3)
    cams = [vdtex.camera.orbit(1, radius=3.0, elevation_deg=15, start_deg=a, size=SIZE)[0] for a in (0, 35, 70)]
    images = [field_image(ball, c, smooth) for c in cams]

    def model(imgs) -> tuple[vdtex.Model, list[vdtex.View]]:
        m = grey_base(ball, dependent_layers=dependent_layers, partition=partition)
        return m, [m.add_view(i, c, kind="dependent", extreme_points="auto") for i, c in zip(imgs, cams)]

    m, views = model(images)
    m.build()
    # A view re-imaged again replays the terms recorded at its first re-image; a new mask, or
    # another view, records them again.
    steps = [(1, False), (1, False), (1, False), (1, True), (1, True), (2, False), (2, False), (1, False)]
    for step, (i, masked) in enumerate(steps):
        img = rng.random((SIZE[1], SIZE[0], 4)).astype(np.float32)
        img[..., 3] = 1.0
        if masked:
            img[:, : SIZE[0] // 2, 3] = 0.0
        images[i] = img
        views[i].image = img
        assert not m.is_built
        m.build()
        fresh, _ = model(images)
        fresh.build()
        for k in range(ball.layers + 1):
            a, b = m.layer(k), fresh.layer(k)
            for name in ("independent", "weight", "provenance", "dependent_cells", "dependent"):
                assert np.array_equal(getattr(a, name), getattr(b, name)), (step, k, name)
        assert np.array_equal(m.render(cams[i]), fresh.render(cams[i])), step


def test_a_build_that_cannot_fit_is_refused_at_once(ball) -> None:
    m = grey_base(ball, memory_limit=40 << 20)  # the views fit, the build (about 100 MiB) does not
    cam = camera_at_depth(ball, 3.0)
    m.add_view(field_image(ball, cam, smooth), cam, kind="both")
    before = m.resident_bytes
    t0 = time.perf_counter()
    with pytest.raises(vdtex.MemoryLimitError) as e:
        m.build()
    assert time.perf_counter() - t0 < 1.0
    msg = str(e.value)
    assert "needs about" in msg and "memory_limit" in msg and "layers" in msg, msg
    assert isinstance(e.value, vdtex.VdtexError)
    assert m.resident_bytes - before < 64 << 20  # nothing big was allocated
    assert not m.is_built
    est = m.memory_estimate()
    assert sum(est.values()) > 40 << 20, est


def test_layers_from_the_data_follow_the_deepest_view() -> None:
    """`layers="auto"`: the highest layer any view reaches (with the level-of-detail bias), capped
    by memory, with the reason in one line."""
    d = data_dir("spot_diffuse")
    records = vdtex.io.read_colmap(d / "sparse", d / "images")[:12]
    mesh = data_dir("spot") / "spot_triangulated.obj"
    choice = vdtex.auto_layers(mesh, records)
    deepest = max(choice.depths)
    assert choice.layers == int(np.ceil(deepest + vdtex.DEFAULT_LOD_BIAS - 0.25))
    assert f"{deepest:.2f}" in choice.reason
    small = vdtex.auto_layers(mesh, records, memory_limit=64 << 20)
    assert small.layers < choice.layers and "memory" in small.reason
    # Streamed photos hold two rasters at a time, not every one: many photos need no lower layers.
    many = records * 20
    kept = vdtex.auto_layers(mesh, many, memory_limit=256 << 20)
    streamed = vdtex.auto_layers(mesh, many, memory_limit=256 << 20, keep_raster=False)
    assert kept.layers < streamed.layers == choice.layers and "memory" in kept.reason
    m = vdtex.capture_model(records[:4], mesh, layers="auto", dependent=[0, 1], build=False)
    assert m.surface.layers == choice.layers or m.layers_note
    assert m.layers_note and "hemisphere arrays up to layer" in m.layers_note


def test_the_level_of_detail_bias_stops_at_the_atlas_resolution(ball) -> None:
    """Cells finer than the atlas's texels would alias: with 4 texels per layer-0 cell (layer 2)
    a bias past layer 2 reads layer 2, which filtering averaged from the finer cells, so a pattern
    too fine for the atlas comes out as its mean, not as aliased stripes."""
    cam = camera_at_depth(ball, 1.0)

    def checker(points: np.ndarray, _cells: np.ndarray) -> np.ndarray:
        s = np.sign(np.sin(60 * points[:, 0]) * np.sin(60 * points[:, 1]) * np.sin(60 * points[:, 2]))
        return np.repeat((0.5 + 0.4 * s)[:, None], 3, 1)

    img = field_image(ball, cam, checker, s=4)
    spread = {}
    for bias in (1.0, 4.0):
        m = vdtex.Model(ball, lod_bias=bias, texels_per_cell=4)
        m.add_view(img, cam)
        m.build()
        tex = m.texture(cam, mode="independent")
        seen = tex[..., 3] > 0
        spread[bias] = float(tex[seen][:, 0].std())
    assert spread[4.0] < 1.25 * spread[1.0], spread


def test_views_fill_one_layer_finer_than_the_atlas_and_no_finer(ball) -> None:
    """The level-of-detail bias takes a view no further than one layer finer than the atlas's
    texels (`vdtex.lod`): finer cells would only be filtered away, and on a capture whose
    atlas is coarse for its layers they were most of the build."""
    cam = camera_at_depth(ball, 1.0)
    img = field_image(ball, cam, smooth, s=2)

    def finest_view_layer(texels_per_cell: int) -> int:
        m = vdtex.Model(ball, lod_bias=2.0, texels_per_cell=texels_per_cell)
        m.add_view(img, cam, kind="both")
        m.build()
        return max(k for k in range(ball.layers + 1) if m.provenance_counts(k).get("view", 0) > 0)

    # Atlas layer 1 (2 texels a cell): the depth 1.0 + 2.0 stops at 1 + 1 = 2.
    assert finest_view_layer(2) == 2
    # Atlas layer 5 (32 texels): the bias is not cut, the view's layers bracket its depth + 2.
    depth = vdtex.View(ball, img, cam).depth
    assert finest_view_layer(32) == int(np.ceil(depth + 2.0))


def test_supersample_auto_gives_small_photos_finer_id_pixels() -> None:
    """`supersample="auto"` (captures' default): 4 id pixels a side for 384² photos, 2 for DTU's
    800 × 600 and anything larger, always within about 2.5 M id pixels a photo above the minimum."""
    spot = vdtex.io.read_colmap(data_dir("spot_diffuse") / "sparse", data_dir("spot_diffuse") / "images")
    dtu = vdtex.io.read_colmap(data_dir("dtu_scan24") / "sparse", data_dir("dtu_scan24") / "images")
    assert vdtex.capture.auto_supersample(spot) == 4
    assert vdtex.capture.auto_supersample(dtu) == 2
    for records in (spot, dtu):
        s = vdtex.capture.auto_supersample(records)
        w, h = records[0].camera.size
        assert s == 2 or w * h * s * s <= vdtex.capture.AUTO_ID_PIXELS
    mesh = data_dir("spot") / "spot_triangulated.obj"
    m = vdtex.capture_model(spot[:2], mesh, layers=2, build=False)
    assert m.settings.supersample == 4
    assert vdtex.capture_model(spot[:2], mesh, layers=2, supersample=1, build=False).settings.supersample == 1
