"""The built-in demo (vdtex.demo.run): its files, and that its images show what it claims —
stripes from the side and close, none from the front, the coarse-layer replacement far away."""

from __future__ import annotations

import numpy as np
import pytest

import vdtex
from vdtex import demo

NAMES = [f"orbit_{i:02d}" for i in range(12)] + [
    "close",
    "far",
    "front",
    "coverage",
    "views",
    "template",
    "ids",
    "contact_sheet",
]


@pytest.fixture(scope="module")
def result(tmp_path_factory) -> demo.DemoResult:
    return demo.run(tmp_path_factory.mktemp("demo"), quiet=True)


def image(result: demo.DemoResult, name: str) -> np.ndarray:
    return np.asarray(vdtex.read_image(result.files[name]), np.float32) / 255.0


def stripe_energy(rgba: np.ndarray) -> float:
    """Mean absolute luminance step between neighbouring covered pixels."""
    cov = rgba[..., 3] > 0.5
    lum = rgba[..., :3] @ np.float32([0.3, 0.59, 0.11])
    gx = np.abs(np.diff(lum, axis=1))[cov[:, 1:] & cov[:, :-1]]
    gy = np.abs(np.diff(lum, axis=0))[cov[1:] & cov[:-1]]
    return float(np.concatenate([gx, gy]).mean())


def test_demo_writes_every_file(result) -> None:
    for name in NAMES:
        path = result.files[name]
        assert path.is_file() and path.stat().st_size > 0, name
        assert path.parent == result.files["close"].parent
    for name in [f"orbit_{i:02d}" for i in range(12)] + ["close", "far", "front", "coverage", "template"]:
        img = vdtex.read_image(result.files[name])
        assert img.shape == (300, 400, 4), name
        assert 0.002 < (img[..., 3] > 0).mean() < 0.9, name  # the vase is in the frame, not all of it
    assert vdtex.read_image(result.files["views"]).shape[:2] == (600, 800)
    assert vdtex.read_image(result.files["ids"]).shape == (960, 1280, 3)
    sheet = vdtex.read_image(result.files["contact_sheet"])
    assert sheet.shape[0] > 400 and sheet.shape[1] > 1000
    assert result.files["orbit_gif"].read_bytes()[:6] in (b"GIF87a", b"GIF89a")
    assert set(result.times) >= {"build", "orbit renders", "views plot"}
    assert all(t >= 0 for t in result.times.values())


def test_views_sit_at_the_depths_the_demo_asks_for(result) -> None:
    d = result.depths
    assert d["stripes_fine"] == vdtex.demo.LAYERS  # clamped at L: all its weight in layer L
    assert 2.8 < d["stripes"] < 3.0
    assert 1.8 < d["coarse"] < 2.0
    assert 0.8 < d["coarse_far"] < 1.0
    assert d["close"] >= 3.5 and d["front"] >= 3.5  # close cameras read the stripes' layers
    assert d["far"] <= 1.6  # the far camera reads the coarse layers


def test_stripes_show_from_the_side_close_and_nowhere_else(result) -> None:
    close, front, far = (image(result, n) for n in ("close", "front", "far"))
    sc, sf, sr = (demo.colour_shares(x) for x in (close, front, far))
    # Close from the side: blue stripes over much of the vase, with strong light-dark steps.
    assert sc["blue"] > 0.3 and sc["terracotta"] < 0.05
    # From the front (90° away, outside the extreme points): plain terracotta, no stripes.
    assert sf["blue"] < 0.01 and sf["terracotta"] > 0.8
    # Far away in the stripes' direction: the coarse-layer views' sage replaces the stripes.
    assert sr["green"] > 0.6 and sr["blue"] < 0.02
    assert stripe_energy(close) > 4 * stripe_energy(front)
    assert sc["luminance_std"] > 1.5 * max(sf["luminance_std"], sr["luminance_std"])
    # The shares the demo printed are those of the images it wrote (up to 8-bit rounding).
    for name, img in (("close", close), ("front", front), ("far", far)):
        assert demo.colour_shares(img)["blue"] == pytest.approx(result.shares[name]["blue"], abs=0.02)


def test_the_orbit_fades_the_stripes_in_and_out(result) -> None:
    def blueness(i: int) -> float:  # mean (blue − red) over the vase: −0.2 or so for terracotta
        a = image(result, f"orbit_{i:02d}")
        cov = a[..., 3] > 0.5
        return float((a[..., 2] - a[..., 0])[cov].mean())

    b = [blueness(i) for i in range(12)]
    assert demo.colour_shares(image(result, "orbit_00"))["blue"] > 0.3  # 0°: the stripes' own side
    plain = max(b[2:11])  # 60° and beyond: outside the extreme points
    assert plain < -0.15
    assert plain + 0.1 < b[1] < b[0] - 0.1 and plain + 0.1 < b[11] < b[0] - 0.1  # ±30°: inside the fade
    assert max(demo.colour_shares(image(result, f"orbit_{i:02d}"))["blue"] for i in range(2, 11)) < 0.01


def test_template_is_plain_grey_and_coverage_is_coloured(result) -> None:
    t = image(result, "template")
    cov = t[..., 3] > 0.99
    assert cov.any()
    assert np.abs(t[cov, 0] - t[cov, 1]).max() < 2 / 255 and np.abs(t[cov, 1] - t[cov, 2]).max() < 2 / 255
    c = image(result, "coverage")
    inside = c[..., 3] > 0.99
    assert np.ptp(c[inside, :3], axis=0).max() > 0.2  # several views' colours


def test_quick_mode_is_smaller(tmp_path, capsys) -> None:
    r = demo.run(tmp_path, quick=True)
    assert vdtex.read_image(r.files["close"]).shape == (150, 200, 4)
    assert vdtex.read_image(r.files["views"]).shape[:2] == (300, 400)
    shown = capsys.readouterr().out
    assert "GPU adapter:" in shown and "total" in shown and str(tmp_path) in shown
    assert demo.colour_shares(vdtex.read_image(r.files["close"]))["blue"] > 0.3


def test_vase_mesh() -> None:
    v, f = demo.vase_mesh()
    assert v.shape == (16 * 13 + 2, 3) and all(len(q) == 4 for q in f)
    s = vdtex.Surface(v, f, layers=1)
    assert s.num_base_cells == len(f)  # all quads: no face is split
    n = s.cell_normals(0)
    c = s.cell_centers(0)
    outward = np.einsum("ij,ij->i", n, c - np.array([0.0, 0.8, 0.0]))
    assert (outward > 0).mean() > 0.95  # counter-clockwise seen from outside
    with pytest.raises(ValueError, match="even"):
        demo.vase_mesh(around=7)
