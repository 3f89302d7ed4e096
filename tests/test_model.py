"""Models (DESIGN.md §4): depth shares, the independent and dependent pyramids, fades, the α rule,
gap filling and provenance, incremental rebuilds, bad input."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import sphere_mesh

import vdtex
from vdtex import Provenance

RED, GREEN, BLUE = (1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)
# The report's rules (these tests check them; the library's defaults go beyond the report).
REPORT = vdtex.REPORT_RULES


@pytest.fixture(scope="module")
def surface() -> vdtex.Surface:
    return vdtex.Surface(*sphere_mesh(16, 24), layers=5)


def flat(colour, size=(160, 120), alpha=None) -> np.ndarray:
    img = np.empty((size[1], size[0], 4 if alpha is not None else 3), np.float32)
    img[..., :3] = colour
    if alpha is not None:
        img[..., 3] = alpha
    return img


def cam(dist: float, azimuth: float = 0.0, size=(160, 120), fov=40.0) -> vdtex.Camera:
    a = np.radians(azimuth)
    return vdtex.Camera.look_at((dist * np.sin(a), 0.3, dist * np.cos(a)), (0, 0, 0), fov_y_deg=fov, size=size)


def shares(view: vdtex.View) -> dict[int, float]:
    i, j = view.bracketing_layers
    f = view.depth - i
    return {i: 1 - f, j: f}


def test_views_blend_by_depth_share_and_mask(surface) -> None:
    """The report's rule end to end: colour = Σ w·m·c / Σ w·m over the views bracketing a layer."""
    m = vdtex.Model(surface, **REPORT)
    a = m.add_view(flat(RED), cam(3.0))
    b = m.add_view(flat(GREEN), cam(3.6, azimuth=8))
    m.build()
    common = set(shares(a)) & set(shares(b))
    assert common, (a.depth, b.depth)
    for k in common:
        layer = m.layer(k)
        ka, _, ma = a.cell_colors(k)
        kb, _, mb = b.cell_colors(k)
        both, ia, ib = np.intersect1d(ka, kb, return_indices=True)
        wa, wb = shares(a)[k] * ma[ia], shares(b)[k] * mb[ib]
        keep = (wa > 0) & (wb > 0)
        want_g = wb[keep] / (wa[keep] + wb[keep])
        got = layer.independent[both[keep]]
        assert (layer.provenance[both[keep]] == Provenance.VIEW).all()
        assert np.allclose(got[:, 1], want_g, atol=1e-5) and np.allclose(got[:, 0], 1 - want_g, atol=1e-5)
        assert np.allclose(layer.weight[both[keep]], wa[keep] + wb[keep], rtol=1e-5)


def test_a_view_at_an_integer_depth_touches_one_layer(surface) -> None:
    close = vdtex.Model(surface, **REPORT)
    v = close.add_view(flat(RED, (640, 480)), cam(1.15, fov=90, size=(640, 480)))
    close.build()
    assert v.depth == surface.layers
    assert (close.layer(surface.layers).provenance == Provenance.VIEW).any()
    assert not (close.layer(surface.layers - 1).provenance == Provenance.VIEW).any()
    far = vdtex.Model(surface, **REPORT)
    v = far.add_view(flat(RED, (32, 24)), cam(300.0, fov=1, size=(32, 24)))
    far.build()
    assert v.depth == 0
    assert (far.layer(0).provenance == Provenance.VIEW).any()
    assert not (far.layer(1).provenance == Provenance.VIEW).any()


def test_alpha_below_one_blends_exactly_the_rest_of_the_independent_colour(surface) -> None:
    m = vdtex.Model(surface, hemisphere=4, **REPORT)
    c = cam(3.0)
    m.add_view(flat(BLUE), c)
    dep = m.add_view(flat(RED, alpha=0.5), c, kind="dependent")  # α = share × 0.5 < 1
    m.build()
    for k, w in shares(dep).items():
        if w == 0:
            continue
        layer = m.layer(k)
        keys, _, mask = dep.cell_colors(k)
        inner = keys[mask == 0.5]  # cells wholly inside the image: mask exactly 0.5
        rows = np.searchsorted(layer.dependent_cells, inner)
        assert (layer.dependent_cells[rows] == inner).all()
        arr = layer.dependent[rows]  # (m, n, n, 4), fade 1 everywhere (no extreme points)
        alpha = arr[..., 3]
        assert np.allclose(alpha, 0.5 * w, atol=2e-4)  # stored as f16
        indep = layer.independent[inner][:, None, None, :]
        want = alpha[..., None] * np.array(RED) + (1 - alpha[..., None]) * indep
        assert np.allclose(arr[..., :3], want, atol=1e-3)


def test_fade_is_full_at_the_view_and_zero_outside_its_extreme_points(surface) -> None:
    m = vdtex.Model(surface, hemisphere=16, **REPORT)
    c = cam(3.0)
    m.add_view(flat(BLUE), c)
    at = np.zeros(3)
    eye = c.position
    # Four camera positions 25° around the view's own, on its sphere about the origin.
    r = np.linalg.norm(eye)
    d = eye / r
    u = np.cross(d, (0, 1, 0))
    u /= np.linalg.norm(u)
    v = np.cross(d, u)
    ang = np.radians(25)
    pts = [at + r * (np.cos(ang) * d + np.sin(ang) * (np.cos(p) * u + np.sin(p) * v)) for p in np.arange(4) * np.pi / 2]
    dep = m.add_view(flat(RED), c, kind="dependent", extreme_points=np.array(pts), fade="linear")
    m.build()
    k = max(shares(dep), key=shares(dep).get)
    layer = m.layer(k)
    keys, _, mask = dep.cell_colors(k)
    rows = np.searchsorted(layer.dependent_cells, keys[mask == 1])
    alpha = layer.dependent[rows][..., 3]
    w = shares(dep)[k]
    peak = alpha.reshape(len(rows), -1).max(axis=1)
    assert (peak <= w + 1e-6).all() and np.median(peak) > 0.8 * w  # ~1 next to the view's direction
    # The disk's corners lie at the horizon, far outside a 25° polygon: no weight there.
    assert (alpha[:, 0, 0] == 0).all() and (alpha[:, -1, -1] == 0).all()
    # Where the weight is zero the element holds the independent colour.
    zero = alpha == 0
    assert np.allclose(layer.dependent[rows][..., :3][zero], BLUE, atol=1e-5)


def test_far_views_fill_the_fine_layers_by_upsampling_not_grey(surface) -> None:
    m = vdtex.Model(surface, **REPORT)
    views = [m.add_view(flat(RED, (48, 36)), cam(12.0, az, size=(48, 36))) for az in (0, 120, 240)]
    m.build()
    assert all(v.depth < 2 for v in views)
    for k in (3, 4, 5):
        layer = m.layer(k)
        seen = layer.provenance != Provenance.UNSEEN
        assert seen.mean() > 0.5
        assert (layer.provenance[seen] == Provenance.UPSAMPLED).all()
        assert np.allclose(layer.independent[seen], RED, atol=1e-5)
        assert np.allclose(layer.independent[~seen], 0.5)


def test_cells_no_view_sees_are_unseen(surface) -> None:
    m = vdtex.Model(surface, unseen_color=(1.0, 0.0, 1.0))
    m.add_view(flat(GREEN), cam(3.0))
    m.build()
    for k in range(surface.layers + 1):
        layer = m.layer(k)
        normals = surface.cell_normals(k)
        back = normals[:, 2] < -0.5  # facing away from the camera on +z
        assert (layer.provenance[back] == Provenance.UNSEEN).all()
        assert np.allclose(layer.independent[back], (1, 0, 1))
        counts = m.provenance_counts(k)
        assert counts == {p.name.lower(): int((layer.provenance == p).sum()) for p in Provenance}
        assert sum(counts.values()) == surface.num_cells(k)


def test_repainting_a_view_equals_building_from_scratch(surface) -> None:
    rng = np.random.default_rng(0)
    paint = rng.random((120, 160, 3)).astype(np.float32)
    m = vdtex.Model(surface, hemisphere=4)
    m.add_view(flat(BLUE), cam(3.0))
    dep = m.add_view(flat(RED), cam(3.2, 20), kind="dependent", extreme_points="auto")
    m.add_view(flat(GREEN), cam(3.2, -20), kind="dependent", extreme_points="auto")
    m.build()
    assert m.is_built
    first = m.layer(2).independent
    m.build()  # nothing changed: the same pyramid
    assert m.is_built and np.array_equal(m.layer(2).independent, first)
    dep.image = paint
    assert not m.is_built
    with pytest.raises(ValueError, match=r"call model.build\(\)"):
        m.layer(2)
    m.build()
    fresh = vdtex.Model(surface, hemisphere=4)
    fresh.add_view(flat(BLUE), cam(3.0))
    fresh.add_view(paint, cam(3.2, 20), kind="dependent", extreme_points="auto")
    fresh.add_view(flat(GREEN), cam(3.2, -20), kind="dependent", extreme_points="auto")
    fresh.build()
    for k in range(surface.layers + 1):
        a, b = m.layer(k), fresh.layer(k)
        for name in ("independent", "weight", "provenance", "dependent_cells", "dependent"):
            assert np.array_equal(getattr(a, name), getattr(b, name)), (k, name)
    # Removing a view is the same as never adding it.
    m.remove_view(dep)
    m.build()
    fewer = vdtex.Model(surface, hemisphere=4)
    fewer.add_view(flat(BLUE), cam(3.0))
    fewer.add_view(flat(GREEN), cam(3.2, -20), kind="dependent", extreme_points="auto")
    fewer.build()
    assert np.array_equal(m.layer(3).dependent, fewer.layer(3).dependent)
    assert len(m.views) == 2 and "2 views" not in repr(m) and "1 dependent" in repr(m)


def test_progress_is_reported(surface) -> None:
    m = vdtex.Model(surface)
    m.add_view(flat(RED), cam(3.0))
    seen: list[tuple[str, int, int]] = []
    m.build(progress=lambda *a: seen.append(a))
    assert seen[0] == ("views", 0, 1) and ("views", 1, 1) in seen and seen[-1] == ("done", 1, 1)


def test_bad_model_input(surface) -> None:
    with pytest.raises(ValueError, match="hemisphere must be in 2..=32"):
        vdtex.Model(surface, hemisphere=1)
    with pytest.raises(ValueError, match="supersample must be in 1..=4"):
        vdtex.Model(surface, supersample=5)
    m = vdtex.Model(surface)
    c = cam(3.0)
    img = flat(RED)
    with pytest.raises(ValueError, match="dependent views only"):
        m.add_view(img, c, extreme_points="auto")
    with pytest.raises(ValueError, match="at least 3 camera positions"):
        m.add_view(img, c, kind="dependent", extreme_points=[[0, 0, 3], [1, 0, 3]])
    with pytest.raises(ValueError, match="do not surround the view's own camera"):
        m.add_view(img, c, kind="dependent", extreme_points=[[3, 0, 0], [3, 1, 0], [3, 1, 1]])
    with pytest.raises(ValueError, match="NaN"):
        m.add_view(img, c, kind="dependent", extreme_points=[[0, 0, 3], [1, 0, np.nan], [0, 1, 3]])
    with pytest.raises(ValueError, match='fade must be "linear", "smoothstep"'):
        m.add_view(img, c, kind="dependent", fade="cubic")
    with pytest.raises(ValueError, match="must start at"):
        m.add_view(img, c, kind="dependent", fade=[[0.1, 0.0], [1.0, 1.0]])
    with pytest.raises(ValueError, match="extreme_points must be None"):
        m.add_view(img, c, kind="dependent", extreme_points="everywhere")
    assert m.views == []  # nothing half-added
    with pytest.raises(ValueError, match="not a view of this model"):
        m.remove_view(vdtex.View(surface, img, c))
    with pytest.raises(ValueError, match=r"call model.build\(\)"):
        m.layer(0)


def assert_matches_a_fresh_build(m: vdtex.Model, surface, images, cams, step: object = None) -> None:
    """`m` (independent `images` from `cams` plus one red dependent view) equals a model built
    from scratch, up to float rounding."""
    fresh = vdtex.Model(surface, hemisphere=4)
    for img, c in zip(images, cams):
        fresh.add_view(img, c)
    fresh.add_view(flat(RED), cam(2.5, 10), kind="dependent")
    fresh.build()
    for k in range(surface.layers + 1):
        a, b = m.layer(k), fresh.layer(k)
        assert np.array_equal(a.provenance, b.provenance), (step, k)
        assert np.allclose(a.independent, b.independent, atol=1e-5), (step, k)
        assert np.allclose(a.weight, b.weight, rtol=1e-5, atol=1e-6), (step, k)
        assert np.array_equal(a.dependent_cells, b.dependent_cells)
        assert np.allclose(a.dependent, b.dependent, atol=1e-5), (step, k)


def test_repainting_an_independent_view_updates_incrementally(surface) -> None:
    """Re-imaging an independent view redoes only what depends on its cells; the result matches a
    model built from scratch up to float rounding."""
    rng = np.random.default_rng(1)
    cams = [cam(1.6, 0), cam(1.8, 40), cam(2.0, -40), cam(5.0, 180)]
    images = [rng.random((120, 160, 3)).astype(np.float32) for _ in cams]
    m = vdtex.Model(surface, hemisphere=4)
    views = [m.add_view(img, c) for img, c in zip(images, cams)]
    m.add_view(flat(RED), cam(2.5, 10), kind="dependent")
    m.build()
    k1 = views[1].bracketing_layers[0]
    before = m.layer(k1).independent
    images[1] = rng.random((120, 160, 3)).astype(np.float32)
    views[1].image = images[1]
    m.build()
    assert_matches_a_fresh_build(m, surface, images, cams)
    # The painted colours reached the model: the cells view 1 sees changed, others did not.
    keys, _, mask = views[1].cell_colors(k1)
    after = m.layer(k1).independent
    moved = np.abs(after - before).max(axis=1) > 1e-4
    assert moved[keys[mask > 0]].mean() > 0.9
    seen_by_1 = np.zeros(len(after), bool)
    seen_by_1[keys] = True
    prov = m.layer(k1).provenance
    untouched = ~seen_by_1 & (prov == Provenance.VIEW)
    assert untouched.any() and not moved[untouched].any()
    # Painting again (the view's entry slots are kept from the first repaint), and two views at
    # once, still matches.
    for step, paint in enumerate([[1], [1, 2]]):
        for i in paint:
            images[i] = rng.random((120, 160, 3)).astype(np.float32)
            views[i].image = images[i]
        m.build()
        assert_matches_a_fresh_build(m, surface, images, cams, step)
    # A painting that masks part of the view out changes the cells it contributes to: found
    # partway through the in-place update, which then gives way to a full build; painting with
    # the same mask is incremental again; taking the mask away is another full build.
    for step in ("masked", "masked again", "unmasked"):
        rgba = np.concatenate([rng.random((120, 160, 3)), np.ones((120, 160, 1))], axis=2).astype(np.float32)
        if step != "unmasked":
            rgba[:, 90:, 3] = 0.0
        images[1] = rgba
        views[1].image = rgba
        m.build()
        assert_matches_a_fresh_build(m, surface, images, cams, step)


# ----- exposure ----------------------------------------------------------------------------------


def pattern(size=(160, 120)) -> np.ndarray:
    """Colours in 0.25..0.75 that vary across the image (and so across the surface): the brightest
    photos below clip them."""
    y, x = np.mgrid[0 : size[1], 0 : size[0]].astype(np.float32)
    img = np.empty((size[1], size[0], 3), np.float32)
    img[..., 0] = 0.5 + 0.25 * np.sin(x / 9.0)
    img[..., 1] = 0.5 + 0.25 * np.cos(y / 7.0)
    img[..., 2] = 0.5 + 0.25 * np.sin((x + y) / 13.0)
    return img


@pytest.fixture(scope="module")
def exposed(surface):
    """Photos of one object from eight cameras, each scaled by its own exposure and white balance
    and clipped at 1, as a camera does: (the gains, the cameras, the photos)."""
    truth = vdtex.Model(surface)
    for az in (0, 90, 180, 270):
        truth.add_view(pattern(), cam(3.0, az))
    truth.build()
    cams = [cam(3.2, az + 10) for az in range(0, 360, 45)]
    rng = np.random.default_rng(7)
    gains = rng.uniform(0.6, 1.5, (len(cams), 1)) * rng.uniform(0.85, 1.15, (len(cams), 3))
    photos = []
    for c, g in zip(cams, gains):
        p = truth.render(c)
        p[..., :3] = np.clip(p[..., :3] * g.astype(np.float32), 0, 1)
        photos.append(p)
    return gains, cams, photos


def exposure_model(surface, exposed, exposure: str) -> vdtex.Model:
    _, cams, photos = exposed
    m = vdtex.Model(surface, exposure=exposure)
    for p, c in zip(photos, cams):
        m.add_view(p, c)
    return m.build()


def test_exposure_auto_undoes_each_photos_gain_relative_to_the_median_photo(surface, exposed) -> None:
    gains = exposed[0]
    m = exposure_model(surface, exposed, "auto")
    got = np.array([v.gain for v in m.saved_views])
    # Corrected, every photo has the same gain per channel: the median photo's.
    ratio = got * gains
    np.testing.assert_allclose(ratio / np.median(ratio, axis=0), 1.0, atol=0.01)
    middle = np.sort(got, axis=0)[(len(got) - 1) // 2 : len(got) // 2 + 1]
    assert (middle == 1.0).any(axis=0).all()  # anchored to a median photo: its gain is 1
    off = exposure_model(surface, exposed, "off")
    assert all(v.gain == (1.0, 1.0, 1.0) for v in off.saved_views)
    # Seen from a photo's camera, the corrected model divided by that photo's gain is the photo
    # (where it did not clip); the uncorrected model blends the photos' exposures. A clipped
    # channel of a photo brighter than the median one counts for nothing, so it does not darken
    # the others.
    _, cams, photos = exposed
    fitted, unfitted = [], []
    for i, c in enumerate(cams):
        r, q, p = m.render(c), off.render(c), photos[i]
        cover = (r[..., 3] > 0.5) & (p[..., 3] > 0.5) & (p[..., :3] < 1).all(axis=-1)
        fitted.append(float(np.abs(r[..., :3] / got[i].astype(np.float32) - p[..., :3])[cover].mean()))
        unfitted.append(float(np.abs(q[..., :3] - p[..., :3])[cover].mean()))
    assert max(fitted) < 0.02 and np.mean(fitted) < np.mean(unfitted) / 4, (fitted, unfitted)


def test_exposure_gains_are_kept_in_the_file_and_a_rebuild_without_changes_keeps_them(
    surface, exposed, tmp_path
) -> None:
    m = exposure_model(surface, exposed, "auto")
    before = [v.gain for v in m.saved_views]
    m.build()
    assert m.is_built and [v.gain for v in m.saved_views] == before
    back = vdtex.Model.load(m.save(tmp_path / "exposed.vdt"))
    assert [v.gain for v in back.saved_views] == before and back.settings.exposure == "auto"
    c = exposed[1][3]
    np.testing.assert_array_equal(back.render(c), m.render(c))


# ----- outliers ----------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def occluded(surface):
    """Twelve photos of one object around it: photo 3 with an opaque magenta square in front of
    the object, photos 5, 6 and 7 with a warm highlight at one point of the surface, brightest in
    photo 6 (the views' directions bracket the point's normal). Returns (the cameras, the
    photos, the clean photos, the occluder's pixels in photo 3, the highlight's pixel in photo 6)."""
    truth = vdtex.Model(surface)
    for az in (0, 90, 180, 270):
        truth.add_view(pattern(), cam(3.0, az))
    truth.build()
    cams = [cam(3.2, az) for az in range(0, 360, 30)]
    clean = [truth.render(c) for c in cams]
    photos = [p.copy() for p in clean]
    occluder = np.zeros((120, 160), bool)
    occluder[45:75, 65:95] = True
    photos[3][occluder, :3] = (1.0, 0.0, 1.0)
    a = np.radians(180.0)
    point = np.array([[np.sin(a) * 0.95, 0.3, np.cos(a) * 0.95]])
    point /= np.linalg.norm(point)
    y, x = np.mgrid[0:120, 0:160] + 0.5
    for i, strength in ((5, 0.25), (6, 0.4), (7, 0.25)):
        (px,), _ = cams[i].project(point)
        g = strength * np.exp(-((x - px[0]) ** 2 + (y - px[1]) ** 2) / (2 * 5.0**2))
        photos[i][..., :3] = np.clip(photos[i][..., :3] + g[..., None] * np.float32([1.0, 0.6, 0.3]), 0, 1)
    (peak,), _ = cams[6].project(point)
    return cams, photos, clean, occluder, (int(peak[1]), int(peak[0]))


def outlier_model(surface, occluded, outliers: str, kind: str = "independent") -> vdtex.Model:
    cams, photos = occluded[:2]
    m = vdtex.Model(surface, outliers=outliers)
    for p, c in zip(photos, cams):
        m.add_view(p, c, kind=kind)
    return m.build()


def test_outliers_reject_drops_an_occluder_and_keeps_the_rest(surface, occluded) -> None:
    cams, _, clean, occluder, _ = occluded
    keep, reject = outlier_model(surface, occluded, "keep"), outlier_model(surface, occluded, "reject")
    share = [v.distrusted for v in reject.saved_views]
    # The occluder covers 900 of photo 3's pixels; the others lose a few near the outline.
    assert share[3] > 0.8 * occluder.sum() / (clean[3][..., 3] > 0.5).sum(), share
    assert max(share[:3] + share[4:]) < 0.03, share
    assert all(v.distrusted == 0.0 for v in keep.saved_views)
    # Seen from the occluded photo's camera, the model shows the surface, not the occluder.
    covered = occluder & (clean[3][..., 3] > 0.5)
    err = {
        m: float(np.abs(model.render(cams[3])[..., :3] - clean[3][..., :3])[covered].mean())
        for m, model in (("keep", keep), ("reject", reject))
    }
    assert err["reject"] < 0.02 and err["keep"] > 0.05, err


def test_a_highlight_seen_by_neighbouring_photos_survives_outliers_reject(surface, occluded) -> None:
    cams, _, clean, _, (py, px) = occluded
    keep = outlier_model(surface, occluded, "keep", kind="both")
    reject = outlier_model(surface, occluded, "reject", kind="both")
    share = [v.distrusted for v in reject.saved_views]
    # The highlight's photos lose no more than the photos without it (a few outline pixels).
    assert max(share[5:8]) <= max(share[:3] + share[8:]) + 1e-3, share
    window = (slice(py - 3, py + 4), slice(px - 3, px + 4))
    shown = {
        m: float(model.render(cams[6])[window][..., 0].mean()) for m, model in (("keep", keep), ("reject", reject))
    }
    base = float(clean[6][window][..., 0].mean())
    # The model shows the highlight (the photo's lifts red by 0.2 over the window, at most 0.38),
    # and rejecting outliers keeps all of it.
    assert shown["keep"] - base > 0.1, (shown, base)
    assert abs(shown["reject"] - shown["keep"]) < 0.01, (shown, base)


def test_outliers_are_kept_in_the_file(surface, occluded, tmp_path) -> None:
    m = outlier_model(surface, occluded, "reject")
    back = vdtex.Model.load(m.save(tmp_path / "occluded.vdt"))
    assert back.settings.outliers == "reject"
    assert [v.distrusted for v in back.saved_views] == pytest.approx([v.distrusted for v in m.saved_views])
    c = occluded[0][3]
    np.testing.assert_array_equal(back.render(c), m.render(c))


def test_add_records_decodes_ahead_in_order_and_names_a_photo_it_cannot_read(surface, tmp_path) -> None:
    """add_records decodes the next photo while it rasterises this one: the views come in the
    records' order with their own images, as add_view one at a time gives; a photo that cannot
    be decoded fails with its path, after the views before it were added."""
    from vdtex.io import ViewRecord

    cams = [cam(3.0, a) for a in (0, 60, 120, 180)]
    records = []
    for i, c in enumerate(cams):
        path = tmp_path / f"p{i}.png"
        vdtex.save_image(path, flat((0.2 * i, 0.5, 0.8 - 0.2 * i)))
        records.append(ViewRecord(name=path.name, camera=c, image_path=path))
    m = vdtex.Model(surface)
    views = m.add_records(records, dependent=[1])
    assert [v.kind for v in views] == ["independent", "both", "independent", "independent"]
    one = vdtex.Model(surface)
    for i, rec in enumerate(records):
        one.add_view(
            rec.image, rec.camera, kind="both" if i == 1 else "independent", extreme_points="auto" if i == 1 else None
        )
    m.build()
    one.build()
    # The photos stream (their rasters released); as photos, never repainted in place, they make a
    # model of photos alone, as add_view(keep_raster=False) does, whether or not they keep their
    # rasters. add_view's views, kept for painting, make add_view's model.
    assert not any(v.keeps_raster for v in m.views) and all(v.keeps_raster for v in one.views)
    kept = vdtex.Model(surface)
    kept.add_records(records, dependent=[1], keep_raster=True)
    kept.build()
    released = vdtex.Model(surface)
    for i, rec in enumerate(records):
        both = i == 1
        released.add_view(
            rec.image,
            rec.camera,
            kind="both" if both else "independent",
            extreme_points="auto" if both else None,
            keep_raster=False,
        )
    released.build()
    for c in cams:
        assert np.array_equal(m.render(c), released.render(c))
        assert np.array_equal(kept.render(c), m.render(c))
    assert all(v.keeps_raster for v in kept.views)
    assert not np.array_equal(one.render(cams[0]), m.render(cams[0]))  # the capture's gap rule
    (tmp_path / "p2.png").write_bytes(b"not a png")
    m = vdtex.Model(surface)
    with pytest.raises(vdtex.FormatError, match="p2.png"):
        m.add_records(records)
    assert len(m.views) == 2


def every_layer_equal(a: vdtex.Model, b: vdtex.Model) -> None:
    for k in range(a.surface.layers + 1):
        la, lb = a.layer(k), b.layer(k)
        assert np.array_equal(la.independent, lb.independent), k
        assert np.array_equal(la.weight, lb.weight), k
        assert np.array_equal(la.provenance, lb.provenance), k
        assert np.array_equal(la.dependent_cells, lb.dependent_cells), k
        assert np.array_equal(la.dependent, lb.dependent), k


def test_views_that_release_their_rasters_build_the_same_model(surface, exposed) -> None:
    """keep_raster=False drops a view's id pixels: each build rasterises it again (exposure
    "auto" and outliers "reject" too), and the model equals one whose views keep theirs, bit for
    bit, before and after a view is repainted; the views hold a fraction of the memory."""
    _, cams, photos = exposed
    models = []
    seen: list[tuple[str, int, int]] = []
    for keep in (True, False):
        m = vdtex.Model(surface, exposure="auto", outliers="reject")
        for p, c in zip(photos, cams):
            m.add_view(p, c, kind="both", extreme_points="auto", keep_raster=keep)
        models.append(m.build(progress=None if keep else lambda *a: seen.append(a)))
    kept, released = models
    # The calibration's stages, then one step per photo as it is rasterised again and summed.
    stages = [s for s, _, _ in seen]
    assert stages.index("exposure") < stages.index("outliers") < stages.index("independent")
    assert [d for s, d, _ in seen if s == "independent"][-len(photos) :] == list(range(1, len(photos) + 1))
    assert all(v.keeps_raster for v in kept.views) and not any(v.keeps_raster for v in released.views)
    every_layer_equal(kept, released)
    assert np.array_equal(kept.render(cams[1]), released.render(cams[1]))
    assert np.array_equal(kept.views[2].image, released.views[2].image)
    assert released.views[2].num_samples == kept.views[2].num_samples
    # These float photos keep 16 bytes a pixel; their id pixels were 8 bytes each, four a covered
    # pixel (half the image).
    assert sum(v.nbytes for v in released.views) < sum(v.nbytes for v in kept.views) * 0.6
    for m in models:
        m.views[3].image = np.ascontiguousarray(photos[3][::-1])
        m.build()
    every_layer_equal(kept, released)
    assert np.array_equal(kept.views[3].image, released.views[3].image)


def test_a_photo_that_changed_or_went_missing_since_it_was_added_fails_the_build_by_name(surface, tmp_path) -> None:
    """add_records keeps no photo in memory: a build decodes each again, and one whose pixels
    changed since it was added, or that is gone, fails the build with its path; the model stays
    unbuilt and builds once the photo is back."""
    from vdtex.io import ViewRecord

    records = []
    for i, a in enumerate((0, 90, 180, 270)):
        path = tmp_path / f"p{i}.png"
        vdtex.save_image(path, pattern() * (0.8 + 0.1 * i))
        records.append(ViewRecord(name=path.name, camera=cam(3.0, a), image_path=path))
    m = vdtex.Model(surface)
    m.add_records(records, dependent="all")
    original = (tmp_path / "p2.png").read_bytes()
    vdtex.save_image(tmp_path / "p2.png", pattern() * 0.5)
    with pytest.raises(vdtex.VdtexError, match=r"p2\.png.*not the one its view was made from"):
        m.build()
    assert not m.is_built
    (tmp_path / "p2.png").unlink()
    with pytest.raises(FileNotFoundError, match=r"p2\.png"):
        m.build()
    (tmp_path / "p2.png").write_bytes(original)
    m.build()
    kept = vdtex.Model(surface)
    kept.add_records(records, dependent="all", keep_raster=True)
    every_layer_equal(kept.build(), m)
