"""Shared fixtures: small procedural meshes and the real test data in ../shared/data."""

from __future__ import annotations

import contextlib
import http.server
import math
import os
import threading
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

import vdtex

# Figures are drawn off screen, whatever the machine has.
os.environ.setdefault("MPLBACKEND", "Agg")

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"


def data_dir(name: str) -> Path:
    d = DATA / name
    if not d.is_dir():
        pytest.skip(f"test data {d} is not available")
    return d


@contextlib.contextmanager
def served(folder: Path) -> Iterator[str]:
    """A local HTTP server of `folder` in a thread, for photos at URLs: its base URL."""

    class Quiet(http.server.SimpleHTTPRequestHandler):
        def __init__(self, *args, **kwargs) -> None:
            super().__init__(*args, directory=str(folder), **kwargs)

        def log_message(self, *args) -> None:
            pass

    httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Quiet)
    thread = threading.Thread(target=httpd.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{httpd.server_address[1]}"
    finally:
        httpd.shutdown()
        httpd.server_close()
        thread.join()


def cube_mesh() -> tuple[np.ndarray, np.ndarray]:
    """A unit cube centred on the origin, 6 outward quads."""
    v = (
        np.array(
            [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]],
            np.float64,
        )
        - 0.5
    )
    f = np.array([[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [2, 3, 7, 6], [1, 2, 6, 5], [0, 4, 7, 3]])
    return v, f


def sphere_mesh(n_lat: int = 16, n_lon: int = 24) -> tuple[np.ndarray, list[list[int]]]:
    """A unit UV sphere: quads, with triangle fans at the poles (a mixed mesh)."""
    v = [[0.0, 1.0, 0.0]]
    for i in range(1, n_lat):
        th = math.pi * i / n_lat
        for j in range(n_lon):
            ph = 2 * math.pi * j / n_lon
            v.append([math.sin(th) * math.cos(ph), math.cos(th), math.sin(th) * math.sin(ph)])
    v.append([0.0, -1.0, 0.0])

    def ring(i: int, j: int) -> int:
        return 1 + (i - 1) * n_lon + j % n_lon

    f = [[0, ring(1, j + 1), ring(1, j)] for j in range(n_lon)]
    for i in range(1, n_lat - 1):
        f += [[ring(i, j), ring(i, j + 1), ring(i + 1, j + 1), ring(i + 1, j)] for j in range(n_lon)]
    last = len(v) - 1
    f += [[last, ring(n_lat - 1, j), ring(n_lat - 1, j + 1)] for j in range(n_lon)]
    return np.array(v), f


def around(n: int = 8, radius: float = 4.0, size=(160, 160)) -> list[vdtex.Camera]:
    """Cameras all around the origin: a ring plus views from above and below."""
    return (
        vdtex.camera.orbit(n, radius=radius, elevation_deg=15, size=size)
        + vdtex.camera.orbit(3, radius=radius, elevation_deg=70, size=size, start_deg=30)
        + vdtex.camera.orbit(3, radius=radius, elevation_deg=-70, size=size, start_deg=60)
    )


def field_image(surface: vdtex.Surface, camera: vdtex.Camera, field, s: int = 2) -> np.ndarray:
    """The image a camera sees of a colour field on the surface, antialiased over s×s id pixels."""
    r = vdtex.rasterize(surface, camera, supersample=s)
    cell = r.cell.reshape(-1)
    ok = cell >= 0
    pts, _, _ = surface.evaluate(cell[ok], r.uv.reshape(-1, 2)[ok])
    rgba = np.zeros((cell.size, 4), np.float32)
    rgba[ok, :3] = field(pts, cell[ok])
    rgba[ok, 3] = 1.0
    w, h = camera.size
    rgba = rgba.reshape(h, s, w, s, 4)
    a = rgba[..., 3:].mean(axis=(1, 3))
    c = (rgba[..., :3] * rgba[..., 3:]).mean(axis=(1, 3)) / np.maximum(a, 1e-9)
    return np.concatenate([c, a], -1).astype(np.float32)


@pytest.fixture(scope="session")
def sphere() -> vdtex.Surface:
    v, f = sphere_mesh()
    return vdtex.Surface(v, f, layers=4)


@pytest.fixture(scope="session")
def cube() -> vdtex.Surface:
    v, f = cube_mesh()
    return vdtex.Surface(v, f, layers=3)
