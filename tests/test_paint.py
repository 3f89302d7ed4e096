"""Paint templates (DESIGN.md §6): plain shaded grey with coverage as alpha, or the current look."""

from __future__ import annotations

import numpy as np
import pytest

import vdtex
from vdtex.paint import TEMPLATE_AMBIENT, TEMPLATE_GREY, paint_template


def cam(size=(160, 120), azimuth: float = 0.0, dist: float = 3.0) -> vdtex.Camera:
    a = np.radians(azimuth)
    return vdtex.Camera.look_at((dist * np.sin(a), 0.4, dist * np.cos(a)), (0, 0, 0), fov_y_deg=40, size=size)


@pytest.fixture(scope="module")
def model(sphere) -> vdtex.Model:
    m = vdtex.Model(sphere, hemisphere=4)
    for az in (0, 120, 240):
        c = cam(azimuth=az)
        img = np.zeros((120, 160, 3), np.float32)
        img[:, :80] = (0.9, 0.2, 0.1)
        img[:, 80:] = (0.1, 0.3, 0.9)
        m.add_view(img, c)
    return m.build()


def test_shaded_template_is_grey_with_coverage_as_alpha(model) -> None:
    c = cam()
    t = model.paint_template(c, "shaded")
    assert t.shape == (120, 160, 4) and t.dtype == np.float32
    want = vdtex.rasterize(model.surface, c, supersample=2).coverage()
    np.testing.assert_array_equal(t[..., 3], want)
    covered = t[..., 3] > 0
    assert 0.1 < covered.mean() < 0.9
    rgb = t[..., :3]
    assert np.array_equal(rgb[..., 0], rgb[..., 1]) and np.array_equal(rgb[..., 1], rgb[..., 2])  # grey
    assert (rgb[~covered] == 0).all()
    lo, hi = TEMPLATE_GREY * TEMPLATE_AMBIENT, TEMPLATE_GREY
    assert (rgb[covered, 0] >= lo - 1e-5).all() and (rgb[covered, 0] <= hi + 1e-5).all()
    # Lit from the camera: the middle of the sphere faces it (brightest), the rim is darker.
    mid = t[60, 80, 0]
    assert mid > 0.95 * TEMPLATE_GREY
    inner = t[..., 3] == 1
    assert mid > np.quantile(t[inner, 0], 0.1) + 0.1


def test_template_at_another_size(model) -> None:
    c = cam()
    t = paint_template(model, c, "shaded", size=(80, 60))
    assert t.shape == (60, 80, 4)
    want = vdtex.rasterize(model.surface, c.resized((80, 60)), supersample=2).coverage()
    np.testing.assert_array_equal(t[..., 3], want)
    assert abs(float((t[..., 3] > 0).mean()) - float((model.paint_template(c)[..., 3] > 0).mean())) < 0.03
    one = paint_template(model, c, "shaded", supersample=1)
    assert set(np.unique(one[..., 3]).tolist()) <= {0.0, 1.0}


def test_current_template_is_the_full_render(model) -> None:
    c = cam(azimuth=30)
    t = model.paint_template(c, "current")
    np.testing.assert_array_equal(t, model.render(c, "full"))
    small = model.paint_template(c, "current", size=(80, 60))
    np.testing.assert_array_equal(small, model.render(c, "full", size=(80, 60)))
    assert small.shape == (60, 80, 4)


def test_method_and_function_agree(model) -> None:
    c = cam(azimuth=60)
    np.testing.assert_array_equal(model.paint_template(c), vdtex.paint_template(model, c))
    np.testing.assert_array_equal(
        model.paint_template(c, "shaded", (64, 48)), paint_template(model, c, "shaded", (64, 48))
    )


def test_paint_over_the_template_and_load_it_back(sphere) -> None:
    """The §8 loop: template → paint where alpha > 0 → view.image → incremental build."""
    m = vdtex.Model(sphere, hemisphere=4)
    c = cam()
    view = m.add_view(np.full((120, 160, 3), 0.5, np.float32), c)
    m.build()
    t = m.paint_template(c, "shaded")
    painted = t.copy()
    painted[..., :3] = np.where(t[..., 3:4] > 0, np.float32([0.9, 0.1, 0.1]), 0.0)
    view.image = painted
    assert not m.is_built
    out = m.render(c, "independent")
    seen = out[..., 3] > 0.99
    assert np.abs(out[seen, :3].mean(axis=0) - [0.9, 0.1, 0.1]).max() < 0.05


def test_bad_template_arguments(model) -> None:
    with pytest.raises(ValueError, match="style"):
        model.paint_template(cam(), "sketch")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="size"):
        model.paint_template(cam(), "shaded", size=(0, 10))
    with pytest.raises(ValueError, match="supersample"):
        paint_template(model, cam(), "shaded", supersample=5)
