"""A surface light field fitted per pixel: the reference of ``../shared/data/spot_glossy/README.md``
(33.67 dB there), with its angular width as a parameter, to compare against vdtex's fitted arrays
(``partition="fit"``; benches/README.md, "Sharper angular detail").

For every held-out pixel the mesh gives the surface point P (as in ``benches/ulr.py``). Every
training view that sees P gives its colour there (bilinear) and its direction; the colours are fitted
by weighted least squares in the degree-2 real spherical harmonics of the direction, view i weighted
by exp(−θᵢ² / (2 (w·θ₈)²)), θ₈ the angle of the eighth nearest view (``--neighbours``) and w
``--width``, with a ridge of 1e-4 × the total weight on the non-constant terms; the fit is read at the
held-out direction. Scored as ``vdtex eval`` scores (each held-out photo's gain fitted).

    python benches/slf.py                      # spot_glossy, w = 0.5 (vdtex's width)
    python benches/slf.py --width 1            # σ = θ₈

A reference in numpy, written for clarity, not speed (about a minute).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import numpy.typing as npt
from ulr import _bilinear, _points, _Training, score  # the same visibility and scoring

import vdtex

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
RIDGE = 1e-4


def harmonics(d: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """The degree-2 real spherical harmonics (up to constant factors) of unit vectors (..., 3)."""
    x, y, z = d[..., 0], d[..., 1], d[..., 2]
    return np.stack([np.ones_like(x), x, y, z, x * y, y * z, z * x, x * x - y * y, 3 * z * z - 1], -1)


def fitted(
    surface: vdtex.Surface, camera: vdtex.Camera, training: list[_Training], neighbours: int, width: float
) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.bool_]]:
    """The fitted image of ``camera`` (H, W, 3) and the pixels the mesh covers."""
    depth = vdtex.rasterize(surface, camera, supersample=1).depth
    covered = depth > 0
    p = _points(camera, depth)[covered]
    u = camera.position - p
    u /= np.linalg.norm(u, axis=1)[:, None]
    n, v = len(p), len(training)
    colour = np.zeros((n, v, 3), np.float32)
    dirs = np.zeros((n, v, 3))
    seen = np.zeros((n, v), bool)
    for j, t in enumerate(training):
        to = t.position - p
        dirs[:, j] = to / np.linalg.norm(to, axis=1)[:, None]
        uv, z = t.camera.project(p)
        w, h = t.camera.size
        inside = (z > 0) & (uv[:, 0] >= 0) & (uv[:, 1] >= 0) & (uv[:, 0] < w) & (uv[:, 1] < h)
        s = _bilinear(t.rgba, uv[inside, 0], uv[inside, 1])
        xi = np.clip(uv[inside, 0].astype(np.int64), 0, w - 1)
        yi = np.clip(uv[inside, 1].astype(np.int64), 0, h - 1)
        zb = t.depth[yi, xi]
        ok = (zb > 0) & (np.abs(z[inside] - zb) <= 0.01 * zb + 1e-9) & (s[:, 3] > 0.5)
        at = np.nonzero(inside)[0][ok]
        colour[at, j] = s[ok, :3] / s[ok, 3:]
        seen[at, j] = True
    angle = np.where(seen, np.arccos(np.clip(np.einsum("nvc,nc->nv", dirs, u), -1, 1)), np.inf)
    nth = np.sort(angle, axis=1)[:, min(neighbours, v) - 1]
    widest = np.max(np.where(np.isfinite(angle), angle, 0), axis=1)
    sigma = width * np.where(np.isfinite(nth), nth, widest) + 1e-6
    g = np.where(seen, np.exp(-(angle**2) / (2 * sigma[:, None] ** 2)), 0.0)
    b = harmonics(dirs)
    m = np.einsum("nv,nvi,nvj->nij", g, b, b)
    m[:, np.arange(1, 9), np.arange(1, 9)] += RIDGE * g.sum(1)[:, None]
    m[:, np.arange(9), np.arange(9)] += 1e-12
    coef = np.linalg.solve(m, np.einsum("nv,nvi,nvc->nic", g, b, colour))
    image = np.zeros((*depth.shape, 3), np.float32)
    image[covered] = np.einsum("ni,nic->nc", harmonics(u), coef)
    return image, covered


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("capture", nargs="?", default="spot_glossy", help="a capture with a heldout/ folder")
    p.add_argument("--neighbours", type=int, default=8, help="the view whose angle sets the width (8th)")
    p.add_argument("--width", type=float, default=0.5, help="sigma as a share of that angle (0.5)")
    args = p.parse_args()
    d = DATA / args.capture
    train = vdtex.io.read_colmap(d / "sparse", d / "images")
    test = vdtex.io.read_colmap(d / "heldout" / "sparse", d / "heldout" / "images")
    surface = vdtex.Surface.from_obj(DATA / "spot" / "spot_triangulated.obj", layers=0)
    training = [_Training(r, surface) for r in train]
    scores = []
    for rec in test:
        image, covered = fitted(surface, rec.camera, training, args.neighbours, args.width)
        scores.append(score(rec.image, image, covered, fit_gain=True))
        print(f"{rec.name:<16} {scores[-1][0]:6.2f} {scores[-1][1]:.4f}", flush=True)
    print(f"{'mean':<16} {np.mean([s[0] for s in scores]):6.2f} {np.mean([s[1] for s in scores]):.4f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
