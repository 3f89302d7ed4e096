"""Makes ``format3.vdt`` and ``format3_renders.npz``: a model file of format version 3 and what it
renders (each render, and the SHA-256 of each texture atlas), written by vdtex at ff35820 (the last
commit before the settings type), so that later builds can be checked to load and render
version-3 files bit for bit (tests/test_persist.py).

Run with that build installed: ``python tests/data/make_format3.py tests/data``.
"""

from __future__ import annotations

import hashlib
import sys
from pathlib import Path

import numpy as np

import vdtex

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
from conftest import sphere_mesh  # noqa: E402

MODES = ("full", "independent", "dependent", "coverage")


def cam(azimuth: float, dist: float = 3.2, size=(64, 48)) -> vdtex.Camera:
    a = np.radians(azimuth)
    return vdtex.Camera.look_at((dist * np.sin(a), 0.4, dist * np.cos(a)), (0, 0, 0), fov_y_deg=45, size=size)


def stripes(colour, phase: float, size=(64, 48)) -> np.ndarray:
    x = np.arange(size[0], dtype=np.float32)[None, :, None]
    img = np.empty((size[1], size[0], 3), np.float32)
    img[...] = np.float32(colour) * (0.6 + 0.4 * np.sin(x / 3.0 + phase))
    return img


def cameras() -> list[vdtex.Camera]:
    """Render cameras at three depths and two sides."""
    return [cam(15), cam(200, dist=6.0), cam(80, dist=1.9, size=(80, 40))]


def make(out: Path) -> None:
    surface = vdtex.Surface(*sphere_mesh(8, 12), layers=2)
    m = vdtex.Model(surface, hemisphere=4, unseen_color=(0.1, 0.2, 0.3), lod_bias=1.0, partition="delaunay")
    for az, colour in [(0, (1, 0.2, 0.1)), (120, (0.2, 1, 0.3)), (240, (0.1, 0.3, 1))]:
        m.add_view(stripes(colour, az / 60.0), cam(az))
    m.add_view(stripes((1, 1, 1), 0.5), cam(30), kind="dependent", extreme_points="auto")
    m.add_view(stripes((0.2, 1, 0.2), 1.5), cam(-30), kind="both", extreme_points="auto")
    m.add_view(stripes((1, 0.8, 0.2), 2.5), cam(170, dist=4.5), kind="dependent", extreme_points="nearest")
    m.add_blend_point(cam(0).position, -cam(0).position, 0.6)
    m.blend_falloff = (None, 2.5)
    m.build()
    m.save(out / "format3.vdt", names=["a.png", "b.png", "c.png", None, "e.png", "f.png"])
    loaded = vdtex.Model.load(out / "format3.vdt")
    arrays = {}
    for i, c in enumerate(cameras()):
        for mode in MODES:
            arrays[f"render_{i}_{mode}"] = loaded.render(c, mode)
            # The atlas is large; its digest says whether it is the same bit for bit.
            digest = hashlib.sha256(loaded.texture(c, mode, threads=2).tobytes()).hexdigest()
            arrays[f"texture_{i}_{mode}"] = np.frombuffer(bytes.fromhex(digest), np.uint8)
    np.savez_compressed(out / "format3_renders.npz", **arrays)


if __name__ == "__main__":
    make(Path(sys.argv[1]))
