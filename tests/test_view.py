"""Views (DESIGN.md §3): image input, the per-view cache, depth, cell colours, re-imaging."""

from __future__ import annotations

import numpy as np
import pytest

import vdtex


def checker(w: int, h: int, period: int = 7) -> np.ndarray:
    yy, xx = np.mgrid[0:h, 0:w]
    return np.stack([(xx // period) % 2, (yy // period) % 2, (xx * 3 + yy) % 256 / 255.0], -1).astype(np.float32)


@pytest.fixture(scope="module")
def camera() -> vdtex.Camera:
    return vdtex.Camera.look_at((0.7, 0.5, 3.0), (0, 0, 0), fov_y_deg=45, size=(160, 120))


def test_constant_image_gives_that_colour_in_every_seen_cell(sphere: vdtex.Surface, camera) -> None:
    img = np.zeros((120, 160, 3), np.uint8)
    img[:] = (200, 100, 50)
    view = vdtex.View(sphere, img, camera)
    for k in range(sphere.layers + 1):
        keys, rgb, mask = view.cell_colors(k)
        assert keys.dtype == np.int64 and rgb.shape == (keys.size, 3) and mask.shape == (keys.size,)
        assert (np.diff(keys) > 0).all()
        assert np.allclose(rgb, np.array([200, 100, 50]) / 255, atol=1e-6)
        assert np.allclose(mask, 1.0)
        # Coarser layers see the parents of the finer layers' cells.
        if k:
            assert set(np.unique(keys >> 2)) == set(view.cell_colors(k - 1)[0])


def test_masks_weight_colours_and_give_the_seen_fraction(sphere: vdtex.Surface, camera) -> None:
    img = np.zeros((120, 160, 3), np.float32)
    img[:, :80] = (1, 0, 0)
    img[:, 80:] = (0, 0, 1)
    mask = np.zeros((120, 160), bool)
    mask[:, :80] = True  # only the red half is the object
    view = vdtex.View(sphere, img, camera, mask=mask)
    keys, rgb, m = view.cell_colors(0)
    seen = m > 0
    assert np.allclose(rgb[seen], (1, 0, 0), atol=1e-6)
    assert np.allclose(rgb[~seen], 0)
    assert (m[seen] <= 1).all() and ((m > 0) & (m < 1)).any()  # cells straddling the mask edge
    # The same through the alpha channel of an RGBA image.
    rgba = np.concatenate([img, mask[..., None].astype(np.float32)], -1)
    k2, rgb2, m2 = vdtex.View(sphere, rgba, camera).cell_colors(0)
    assert np.array_equal(keys, k2) and np.allclose(rgb, rgb2) and np.allclose(m, m2)


def test_image_dtypes_agree(sphere: vdtex.Surface, camera) -> None:
    base = (checker(160, 120) * 255).round().astype(np.uint8)
    a = vdtex.View(sphere, base, camera).cell_colors(2)
    b = vdtex.View(sphere, base.astype(np.uint16) * 257, camera).cell_colors(2)
    c = vdtex.View(sphere, base.astype(np.float32) / 255, camera).cell_colors(2)
    for other in (b, c):
        assert np.array_equal(a[0], other[0])
        assert np.allclose(a[1], other[1], atol=1e-6)


def test_setting_image_equals_a_view_built_from_scratch(sphere: vdtex.Surface, camera) -> None:
    view = vdtex.View(sphere, np.zeros((120, 160, 3), np.uint8), camera, kind="dependent")
    painted = (checker(160, 120, 5) * 255).astype(np.uint8)
    view.image = painted
    fresh = vdtex.View(sphere, painted, camera, kind="dependent")
    for k in range(sphere.layers + 1):
        a, b = view.cell_colors(k), fresh.cell_colors(k)
        for x, y in zip(a, b):
            assert np.array_equal(x, y)  # bit-identical: same cache, same arithmetic
    assert view.kind == "dependent" and view.image.shape == (120, 160, 4)
    with pytest.raises(ValueError, match="camera is 160×120"):
        view.image = np.zeros((10, 10, 3), np.uint8)


def test_halving_the_distance_raises_depth_by_one(sphere: vdtex.Surface) -> None:
    deep = vdtex.Surface(*_sphere_arrays(), layers=7)
    # A long lens keeps perspective foreshortening equal at both distances.
    far = vdtex.Camera.look_at((0, 0, 24), (0, 0, 0), fov_y_deg=12, size=(320, 240))
    near = vdtex.Camera.look_at((0, 0, 12), (0, 0, 0), fov_y_deg=12, size=(320, 240))  # whole sphere in frame
    img = np.full((240, 320, 3), 128, np.uint8)
    d_far = vdtex.View(deep, img, far).depth
    d_near = vdtex.View(deep, img, near).depth
    assert 0 < d_far < d_near < 7
    assert abs((d_near - d_far) - 1.0) <= 0.1
    v = vdtex.View(deep, img, near)
    assert v.bracketing_layers == (int(np.floor(v.depth)), int(np.floor(v.depth)) + 1)


def _sphere_arrays():
    from conftest import sphere_mesh

    return sphere_mesh(16, 24)


def test_depth_is_clamped_to_the_layers(sphere: vdtex.Surface) -> None:
    img = np.full((240, 320, 3), 128, np.uint8)
    close = vdtex.Camera.look_at((0, 0, 1.3), (0, 0, 0), fov_y_deg=90, size=(320, 240))
    far = vdtex.Camera.look_at((0, 0, 400), (0, 0, 0), fov_y_deg=1, size=(32, 24))
    v = vdtex.View(sphere, img, close)
    assert v.depth == sphere.layers and v.bracketing_layers == (sphere.layers - 1, sphere.layers)
    v = vdtex.View(sphere, img[:24, :32], far)
    assert v.depth == 0 and v.bracketing_layers == (0, 1)


def test_views_are_deterministic(sphere: vdtex.Surface, camera) -> None:
    img = checker(160, 120)
    a = vdtex.View(sphere, img, camera)
    b = vdtex.View(sphere, img, camera)
    assert a.depth == b.depth and a.num_samples == b.num_samples
    for x, y in zip(a.cell_colors(3), b.cell_colors(3)):
        assert np.array_equal(x, y)


def test_bad_view_input(sphere: vdtex.Surface, camera) -> None:
    img = np.zeros((120, 160, 3), np.uint8)
    with pytest.raises(ValueError, match="image is 100×120 but the camera is 160×120"):
        vdtex.View(sphere, img[:, :100], camera)
    with pytest.raises(ValueError, match=r"shape \(H, W, 3\) or \(H, W, 4\)"):
        vdtex.View(sphere, img[..., 0], camera)
    with pytest.raises(TypeError, match="uint8, uint16 or float32"):
        vdtex.View(sphere, img.astype(np.int32), camera)
    with pytest.raises(ValueError, match='kind must be "independent", "dependent" or "both"'):
        vdtex.View(sphere, img, camera, kind="photo")
    with pytest.raises(ValueError, match=r"mask must have shape \(120, 160\)"):
        vdtex.View(sphere, img, camera, mask=np.ones((10, 10)))
    with pytest.raises(ValueError, match="NaN"):
        vdtex.View(sphere, np.full((120, 160, 3), np.nan, np.float32), camera)
    with pytest.raises(ValueError, match="layer must be in 0..=4"):
        vdtex.View(sphere, img, camera).cell_colors(5)
    assert "View(independent, 160×120" in repr(vdtex.View(sphere, img, camera))
