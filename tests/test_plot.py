"""The views plot (cameras, frusta, extreme points over the object) and the contact sheet."""

from __future__ import annotations

import math

import numpy as np
import pytest

import vdtex
from vdtex import plot


def cam(azimuth: float, elevation: float = 15.0, dist: float = 3.0, size=(160, 120)) -> vdtex.Camera:
    a, e = np.radians(azimuth), np.radians(elevation)
    eye = dist * np.array([np.sin(a) * np.cos(e), np.sin(e), np.cos(a) * np.cos(e)])
    return vdtex.Camera.look_at(eye, (0, 0, 0), fov_y_deg=40, size=size)


def ring(azimuth: float, angle: float, dist: float = 3.0) -> np.ndarray:
    return np.array(
        [
            cam(azimuth + angle * math.cos(p), 15 + angle * math.sin(p), dist).position
            for p in np.arange(6) * math.pi / 3
        ]
    )


@pytest.fixture(scope="module")
def model(sphere) -> vdtex.Model:
    m = vdtex.Model(sphere, hemisphere=4)
    grey = np.full((120, 160, 3), 0.6, np.float32)
    for az in (0, 90, 180, 270):
        m.add_view(grey, cam(az))
    m.add_view(grey, cam(45, dist=3.5), kind="dependent", extreme_points=ring(45, 20, 3.5))
    return m


def is_background(px: np.ndarray) -> bool:
    return bool(np.abs(px.astype(np.float32) / 255 - np.float32(plot.BACKGROUND)).max() < 0.02)


def test_plot_views_draws_every_camera(model, tmp_path) -> None:
    path = tmp_path / "views.png"
    pc = vdtex.plot_views(model, path, size=(640, 480))
    img = vdtex.read_image(path)
    assert img.shape[:2] == (480, 640) and pc.size == (640, 480)
    px, z = pc.project(np.array([v.camera.position for v in model.views]))
    assert (z > 0).all()
    assert ((px >= 0) & (px < [640, 480])).all()  # every camera is in the picture
    for v, (x, y) in zip(model.views, px):
        dot = img[int(y), int(x), :3]
        assert not is_background(dot)
        want = plot.DEPENDENT_COLOR if v.kind == "dependent" else plot.INDEPENDENT_COLOR
        patch = img[int(y) - 1 : int(y) + 2, int(x) - 1 : int(x) + 2, :3] / 255
        if not (np.abs(patch - want).max(axis=2) < 0.15).any():
            pytest.fail(f"{v}: the dot at {x:.0f}, {y:.0f} is {dot}, not its kind's colour {want}")
    ext = model.extreme_points(model.views[-1])
    pe, _ = pc.project(ext)
    for x, y in pe:
        assert not is_background(img[int(y), int(x), :3])
    # The object is drawn shaded in the middle; most of the picture is background.
    centre, _ = pc.project(np.zeros((1, 3)))
    cx, cy = centre[0]
    assert not is_background(img[int(cy), int(cx), :3])
    bg = np.abs(img[..., :3].astype(np.float32) / 255 - np.float32(plot.BACKGROUND)).max(axis=2) < 0.02
    assert 0.5 < bg.mean() < 0.99


def test_plot_views_from_a_given_camera(model, tmp_path) -> None:
    c = cam(20, elevation=60, dist=9.0, size=(320, 240))
    pc = vdtex.plot_views(model, tmp_path / "v.png", size=(200, 150), camera=c, legend=False)
    assert pc.size == (200, 150)
    np.testing.assert_allclose(pc.position, c.position)
    img = vdtex.read_image(tmp_path / "v.png")
    assert img.shape[:2] == (150, 200)
    px, _ = pc.project(model.views[0].camera.position[None])
    x, y = px[0]
    assert not is_background(img[int(y), int(x), :3])
    with pytest.raises(ValueError, match="size"):
        vdtex.plot_views(model, tmp_path / "v.png", size=(0, 10))


def test_the_plot_camera_sees_everything(model) -> None:
    pc = plot.plot_camera(model, (400, 300))
    pts = [v.camera.position for v in model.views] + list(model.extreme_points(model.views[-1]))
    px, z = pc.project(np.array(pts))
    assert (z > 0).all() and ((px > 0) & (px < [400, 300])).all()


def test_extreme_points_are_kept_and_auto_ones_are_placed_as_the_model_does(sphere) -> None:
    m = vdtex.Model(sphere, hemisphere=4)
    grey = np.full((120, 160, 3), 0.6, np.float32)
    ind = m.add_view(grey, cam(0))
    given = ring(0, 25)
    a = m.add_view(grey, cam(0), kind="dependent", extreme_points=given)
    b = m.add_view(grey, cam(40), kind="dependent", extreme_points="auto")
    c = m.add_view(grey, cam(-30), kind="dependent")
    assert m.extreme_points(ind) is None and m.extreme_points(c) is None
    np.testing.assert_array_equal(m.extreme_points(a), given)
    m.extreme_points(a)[0] = 99  # a copy
    np.testing.assert_array_equal(m.extreme_points(a), given)
    assert m.extreme_points(b) == "auto"
    assert plot.extreme_positions(m, ind) is None and plot.extreme_positions(m, c) is None
    np.testing.assert_array_equal(plot.extreme_positions(m, a), given)
    auto = plot.extreme_positions(m, b)
    assert auto is not None and auto.shape == (8, 3)
    # On the sphere about the point b looks at (near the origin) through b's camera, at the
    # angle of the nearest other dependent view (c, 70° away, is further than a, 40° away).
    eye = b.camera.position
    r = np.linalg.norm(auto - np.zeros(3), axis=1)
    assert np.allclose(r, np.linalg.norm(eye), rtol=0.15)
    ang = np.degrees(np.arccos(np.clip((auto / r[:, None]) @ (eye / np.linalg.norm(eye)), -1, 1)))
    assert np.allclose(ang, 40, atol=5)
    m.remove_view(a)
    with pytest.raises(ValueError, match="not a view"):
        m.extreme_points(a)


def test_contact_sheet_and_text() -> None:
    a = np.zeros((30, 40, 4), np.float32)
    a[5:25, 10:30] = (1, 0, 0, 1)
    b = np.full((60, 40, 3), 200, np.uint8)
    sheet = vdtex.contact_sheet([a, b, a], ["red", "grey 200", "again"], columns=2, tile=(80, 60))
    assert sheet.shape == (2 * (60 + 22 + 4) + 4, 2 * (80 + 4) + 4, 3) and sheet.dtype == np.float32
    # The red square is scaled ×2 into the first tile, centred; the background shows around it.
    assert np.allclose(sheet[4 + 30, 4 + 40], (1, 0, 0))
    assert np.allclose(sheet[4 + 2, 4 + 2], plot.BACKGROUND)
    label = sheet[4 + 60 : 4 + 60 + 22, 4 : 4 + 80]
    assert (label.min(axis=2) < 0.5).any()  # the label's text is drawn
    blank = vdtex.contact_sheet([a, b])
    assert blank.shape[0] == 240 + 8
    with pytest.raises(ValueError, match="label"):
        vdtex.contact_sheet([a, b], ["one"])
    canvas = np.ones((20, 60, 3), np.float32)
    plot.draw_text(canvas, 1, 1, "Ab 1.5°", (0, 0, 0))
    w, h = plot.text_size("Ab 1.5°")
    assert (canvas[1 : 1 + h, 1 : 1 + w] < 0.5).any() and (canvas[:, 1 + w :] == 1).all()


def test_plot_of_a_loaded_model_shows_its_saved_cameras(model, tmp_path) -> None:
    if not hasattr(vdtex.Model, "load") or not hasattr(vdtex._vdtex, "save_model"):
        pytest.skip("this vdtex has no model files")
    model.save(tmp_path / "m.vdt")
    loaded = vdtex.Model.load(tmp_path / "m.vdt")
    pc = vdtex.plot_views(loaded, tmp_path / "loaded.png", size=(320, 240))
    img = vdtex.read_image(tmp_path / "loaded.png")
    px, _ = pc.project(np.array([v.camera.position for v in model.views]))
    for x, y in px:
        assert not is_background(img[int(y), int(x), :3])
