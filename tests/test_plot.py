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


@pytest.fixture
def plt():
    plt = pytest.importorskip("matplotlib.pyplot")
    yield plt
    plt.close("all")


def frusta(ax) -> list:
    from mpl_toolkits.mplot3d.art3d import Line3DCollection

    return [c for c in ax.collections if isinstance(c, Line3DCollection)]


def segments(lc) -> np.ndarray:
    # A Line3DCollection keeps its 3D segments here; get_segments() gives them projected, after a draw.
    return np.asarray(lc._segments3d)


def test_plot_views_draws_every_camera_by_kind_and_the_extreme_polygon(model, plt, tmp_path) -> None:
    ax = vdtex.plot_views(model)
    assert ax.name == "3d" and ax.figure is not None
    lines = frusta(ax)
    assert len(lines) == len(model.views)
    for v, lc in zip(model.views, lines):
        segs = segments(lc)
        assert segs.shape == (8, 2, 3)  # eye to 4 corners, and the image rectangle
        np.testing.assert_allclose(segs[:4, 0], np.repeat(v.camera.position[None], 4, 0), atol=1e-9)
        np.testing.assert_allclose(lc.get_colors()[0][:3], plot.KIND_COLORS[v.kind])
    ext = model.extreme_points(model.views[-1])
    (ring,) = ax.lines
    x, y, z = ring.get_data_3d()
    np.testing.assert_allclose(np.stack([x, y, z], 1), np.vstack([ext, ext[:1]]))
    assert [t.get_text() for t in ax.get_legend().get_texts()] == [
        "independent view",
        "dependent view",
        "extreme points",
    ]
    # Equal axes that hold every camera and extreme point.
    lim = np.array([ax.get_xlim(), ax.get_ylim(), ax.get_zlim()])
    assert np.allclose(lim[:, 1] - lim[:, 0], lim[0, 1] - lim[0, 0])
    every = np.vstack([[v.camera.position for v in model.views], ext])
    assert ((every >= lim[:, 0]) & (every <= lim[:, 1])).all()


@pytest.mark.parametrize(("name", "magic"), [("v.png", b"\x89PNG"), ("v.svg", b"<?xml"), ("v.pdf", b"%PDF")])
def test_plot_views_saves_png_svg_and_pdf(model, plt, tmp_path, name: str, magic: bytes) -> None:
    vdtex.plot_views(model, path=tmp_path / name, max_faces=500, legend=False)
    assert (tmp_path / name).read_bytes()[: len(magic)] == magic


def test_plot_views_draws_into_a_given_axes(model, plt) -> None:
    fig = plt.figure()
    ax = fig.add_subplot(1, 2, 2, projection="3d")
    assert vdtex.plot_views(model, ax, legend=False) is ax and ax.get_legend() is None
    with pytest.raises(vdtex.InputError, match="max_faces"):
        vdtex.plot_views(model, max_faces=0)


def test_plot_views_without_matplotlib_names_the_extra(model, monkeypatch) -> None:
    import sys

    monkeypatch.setitem(sys.modules, "matplotlib.pyplot", None)
    with pytest.raises(vdtex.MissingExtraError, match=r"pip install 'vdtex\[plot\]'"):
        vdtex.plot_views(model)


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


def test_contact_sheet_tiles_and_labels_in_a_real_font() -> None:
    a = np.zeros((30, 40, 4), np.float32)
    a[5:25, 10:30] = (1, 0, 0, 1)
    b = np.full((60, 40, 3), 200, np.uint8)
    sheet = vdtex.contact_sheet([a, b, a], ["red", "grey 200", "again"], columns=2, tile=(80, 60))
    assert sheet.shape == (2 * (60 + 22 + 4) + 4, 2 * (80 + 4) + 4, 3) and sheet.dtype == np.float32
    # The red square is scaled ×2 into the first tile, centred; the background shows around it.
    np.testing.assert_allclose(sheet[4 + 30, 4 + 40], (1, 0, 0), atol=1 / 255)
    np.testing.assert_allclose(sheet[4 + 2, 4 + 2], plot.BACKGROUND, atol=1 / 255)
    label = sheet[4 + 60 : 4 + 60 + 22, 4 : 4 + 80]
    dark = label.min(axis=2) < 0.5
    assert dark.any()  # the label's text is drawn
    # Antialiased glyphs of a TrueType font have grey edges, a bitmap font's pixels have none.
    assert ((label.min(axis=2) > 0.2) & (label.min(axis=2) < 0.8)).any()
    blank = vdtex.contact_sheet([a, b])
    assert blank.shape[0] == 240 + 8
    with pytest.raises(ValueError, match="label"):
        vdtex.contact_sheet([a, b], ["one"])
    long = vdtex.contact_sheet([a], ["a label far too long for a tile eighty pixels wide"], tile=(80, 60))
    assert (long[4 + 60 :, 4 + 80 :] == 1).all()  # cut to the tile, nothing drawn beside it


def test_plot_of_a_loaded_model_shows_its_saved_cameras(model, plt, tmp_path) -> None:
    model.save(tmp_path / "m.vdt")
    loaded = vdtex.Model.load(tmp_path / "m.vdt")
    ax = vdtex.plot_views(loaded)
    eyes = [segments(lc)[0, 0] for lc in frusta(ax)]
    np.testing.assert_allclose(eyes, [v.camera.position for v in model.views], atol=1e-6)
    rings = [v.extreme_points for v in loaded.saved_views if v.extreme_points is not None]
    assert len(rings) >= 1 and len(ax.lines) == len(rings)  # a model file keeps its extreme points
    for line, ring in zip(ax.lines, rings):
        np.testing.assert_allclose(np.asarray(line.get_data_3d()).T[:-1], ring, atol=1e-6)
