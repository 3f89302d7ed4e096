"""The built-in demo: a procedural vase (a surface of revolution, as in the report's Figure 10),
rasterised on the GPU into cells, with a view's depth and cell colours. Needs no input.

This is the foundation's demo; the full demo (pyramids, view-dependent pattern, orbit renders)
grows with the library.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
import numpy.typing as npt

from .camera import Camera
from .gpu import gpu_info
from .image import save_image
from .raster import rasterize
from .surface import Surface
from .view import View


def vase_mesh(around: int = 48, up: int = 32) -> tuple[npt.NDArray[np.float64], list[list[int]]]:
    """A vase of revolution about +y: quads on the side, one n-gon closing the bottom.

    Returns
    -------
    vertices : (around·(up + 1), 3) float64
    faces : list of index lists (quads and one ``around``-gon)
    """
    ys = np.linspace(0.0, 1.6, up + 1)
    radius = 0.35 + 0.18 * np.sin(ys * 3.3 + 0.4) - 0.08 * ys
    phi = np.linspace(0.0, 2.0 * math.pi, around, endpoint=False)
    v = np.stack(
        [np.outer(radius, np.cos(phi)), np.repeat(ys[:, None], around, 1), -np.outer(radius, np.sin(phi))], -1
    ).reshape(-1, 3)
    faces: list[list[int]] = []
    for i in range(up):
        for j in range(around):
            a, b = i * around + j, i * around + (j + 1) % around
            faces.append([a, b, b + around, a + around])
    faces.append(list(range(around))[::-1])  # the bottom, facing down
    return v, faces


def _id_colors(cell: npt.NDArray[np.int64]) -> npt.NDArray[np.uint8]:
    """A stable false colour per cell id (black background)."""
    h = (cell.astype(np.uint64) * np.uint64(2654435761)) & np.uint64(0xFFFFFF)
    rgb = np.stack([(h >> np.uint64(s)) & np.uint64(255) for s in (0, 8, 16)], -1).astype(np.uint8)
    rgb[cell < 0] = 0
    return rgb


def run(out: Path, *, quiet: bool = False) -> dict[str, float]:
    """Run the demo, writing images to ``out``. Returns the timings in seconds."""

    def say(msg: str) -> None:
        if not quiet:
            print(msg)

    out.mkdir(parents=True, exist_ok=True)
    times: dict[str, float] = {}
    t0 = time.perf_counter()
    info = gpu_info()
    times["gpu"] = time.perf_counter() - t0
    say(f"GPU adapter: {info['name']} ({info['backend']}, {info['device_type']})")

    t0 = time.perf_counter()
    v, f = vase_mesh()
    surface = Surface(v, f, layers=5)
    times["surface"] = time.perf_counter() - t0
    say(f"surface: {surface.num_base_cells} layer-0 cells, {surface.num_cells(5)} at layer 5")

    camera = Camera.look_at((1.6, 1.5, 2.2), (0.0, 0.75, 0.0), fov_y_deg=40.0, size=(640, 480))
    t0 = time.perf_counter()
    ids = rasterize(surface, camera, supersample=2)
    times["rasterize"] = time.perf_counter() - t0
    covered = float((ids.cell >= 0).mean())
    say(f"rasterised {ids.cell.shape[1]}×{ids.cell.shape[0]} id pixels, {covered:.1%} covered")
    save_image(out / "ids.png", _id_colors(ids.cell))
    z = ids.depth
    zn = np.where(ids.cell >= 0, 1.0 - (z - z[ids.cell >= 0].min()) / max(np.ptp(z[ids.cell >= 0]), 1e-9), 0.0)
    save_image(out / "depth.png", zn.astype(np.float32))

    # A view whose image is a procedural stripe pattern; its cells pick up the colours.
    h, w = camera.size[1], camera.size[0]
    yy, xx = np.mgrid[0:h, 0:w]
    image = np.stack([(xx // 16) % 2, (yy // 16) % 2, np.full_like(xx, 1)], -1).astype(np.float32) * 0.8 + 0.1
    t0 = time.perf_counter()
    view = View(surface, image, camera, kind="independent")
    times["view"] = time.perf_counter() - t0
    k = view.bracketing_layers[0]
    keys, rgb, mask = view.cell_colors(k)
    say(
        f"view: depth {view.depth:.2f} → layers {view.bracketing_layers}; sees {keys.size} cells at layer {k}, "
        f"mean colour {rgb.mean(axis=0).round(3).tolist()}, "
        f"{float((mask > 0.99).mean()):.0%} of them wholly in the image"
    )
    for name, secs in times.items():
        say(f"  {name:<10} {secs * 1000:8.1f} ms")
    say(f"wrote {out / 'ids.png'} and {out / 'depth.png'}")
    return times
