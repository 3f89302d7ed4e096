"""What the viewer's page is told about a model (``/model.json``): its bounds and up direction,
its layers, and each view's camera, kind, colour and the extreme points its build used (what a
``.vdt`` file keeps of them, :attr:`vdtex.Model.saved_views`), so the page can orbit the object,
draw the views as frusta and snap to one of them."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import numpy.typing as npt

from ..camera import Camera
from ..model import Model
from ..plot import EXTREME_COLOR, KIND_COLORS

F64 = npt.NDArray[np.float64]


def describe(model: Model, title: str) -> dict[str, Any]:
    """A JSON-ready description of ``model`` for the page."""
    p = np.asarray(model.surface.positions, np.float64)
    lo, hi = p.min(axis=0), p.max(axis=0)
    centre = 0.5 * (lo + hi)
    radius = max(0.5 * float(np.linalg.norm(hi - lo)), 1e-9)
    views = _views(model)
    up = _up([v["R"] for v in views])
    return {
        "title": title,
        "layers": model.surface.layers,
        "cells": model.surface.num_base_cells,
        "centre": centre.tolist(),
        "radius": radius,
        "up": up.tolist(),
        "views": views,
        "start": _start(views, centre, radius, up),
        "kind_colors": {k: list(c) for k, c in KIND_COLORS.items()},
        "extreme_color": list(EXTREME_COLOR),
    }


def _views(model: Model) -> list[dict[str, Any]]:
    """The views with their cameras and the extreme points their build used."""
    out: list[dict[str, Any]] = []
    for i, s in enumerate(model.saved_views):
        extreme = s.extreme_points
        c = s.camera
        out.append(
            {
                "index": i,
                "kind": s.kind,
                "name": s.name or f"view {i}",
                "depth": s.depth,
                "K": c.K.tolist(),
                "R": c.R.tolist(),
                "t": c.t.tolist(),
                "size": list(c.size),
                "position": c.position.tolist(),
                "coverage_color": None if s.coverage_color is None else list(s.coverage_color),
                "extreme": None if extreme is None else extreme.tolist(),
            }
        )
    return out


def _up(rotations: list[list[list[float]]]) -> F64:
    """The world direction the views hold up (their image's −y, averaged); +y without views."""
    if rotations:
        u = -np.mean([np.asarray(r, np.float64)[1] for r in rotations], axis=0)
        n = float(np.linalg.norm(u))
        if n > 1e-6:
            out: F64 = u / n
            return out
    return np.array([0.0, 1.0, 0.0])


def _start(views: list[dict[str, Any]], centre: F64, radius: float, up: F64) -> dict[str, Any]:
    """The first camera: the first view's pose and field of view, or a look at the centre."""
    if views:
        v = views[0]
        k = np.asarray(v["K"])
        fov = 2.0 * math.degrees(math.atan(0.5 * v["size"][1] / k[1, 1]))
        return {"eye": v["position"], "R": v["R"], "fov": fov}
    fov = 40.0
    side = np.cross(up, [1.0, 0.0, 0.0] if abs(up[0]) < 0.9 else [0.0, 0.0, 1.0])
    eye = centre + 1.2 * radius / math.sin(math.radians(fov / 2)) * side / np.linalg.norm(side)
    cam = Camera.look_at(eye, centre, up, fov_y_deg=fov, size=(64, 64))
    return {"eye": eye.tolist(), "R": cam.R.tolist(), "fov": fov}
