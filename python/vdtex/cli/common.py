"""Helpers the commands share: chatter, reading a capture, picking and placing cameras."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from ..errors import InputError, VdtexError
from ..progress import StageBars

if TYPE_CHECKING:
    from ..camera import Camera
    from ..eval import DependentSpec
    from ..io import ViewRecord
    from ..model import Model

__all__ = ["Say", "bounds", "dependent_spec", "human_bytes", "pick_camera", "read_capture", "some"]


class Say:
    """Chatter on stdout and progress on stderr, both silenced by ``-q``."""

    def __init__(self, quiet: bool) -> None:
        self.quiet = quiet

    def __call__(self, msg: str) -> None:
        if not self.quiet:
            print(msg, flush=True)

    def note(self, msg: str, command: str) -> None:
        if not self.quiet:
            print(f"vdtex {command}: note: {msg}", file=sys.stderr, flush=True)

    def bar(self) -> StageBars | None:
        return None if self.quiet else StageBars()


def read_capture(args: argparse.Namespace) -> list[ViewRecord]:
    from ..io import read_colmap, read_transforms

    if args.colmap is not None:
        if args.images is None:
            raise InputError("--colmap needs --images DIR, the folder the photos' names are relative to")
        records = read_colmap(args.colmap, args.images, masks_dir=args.masks)
    else:
        records = read_transforms(args.transforms, images_dir=args.images, masks_dir=args.masks)
    return some(records, args.colmap, args.transforms, "to build from")


def some(records: list[ViewRecord], colmap: str | None, transforms: str | None, why: str) -> list[ViewRecord]:
    """`records`, or an InputError naming the model that lists no photos (before --holdout or the
    build could blame themselves)."""
    if not records:
        source = f"the COLMAP model {colmap}" if colmap is not None else str(transforms)
        raise InputError(f"{source} lists no photos: there are none {why}")
    return records


def dependent_spec(text: str) -> DependentSpec:
    if text in ("none", "all"):
        return text
    items = [s.strip() for s in text.split(",") if s.strip()]
    if not items:
        raise InputError(f"--dependent: expected all, none or a comma-separated list of names/indices, got {text!r}")
    return items


def pick_camera(cameras: list[tuple[str, Camera]], which: str, where: str) -> tuple[str, Camera]:
    for name, cam in cameras:
        if name == which:
            return name, cam
    try:
        i = int(which)
    except ValueError:
        shown = ", ".join(n for n, _ in cameras[:5]) + (", …" if len(cameras) > 5 else "")
        raise InputError(
            f"{where}: no image named {which!r} (the images are {shown}; or give a 0-based index)"
        ) from None
    if not 0 <= i < len(cameras):
        raise InputError(f"{where}: image index {i} is out of range; there are {len(cameras)} images")
    return cameras[i]


def bounds(model: Model) -> tuple[npt.NDArray[np.float64], float]:
    """Centre of the surface's bounding box and the radius of the sphere about it that holds it."""
    pts = np.asarray(model.surface.positions, np.float64)
    if pts.size == 0:
        raise VdtexError("the model's surface has no vertices")
    centre = (pts.min(axis=0) + pts.max(axis=0)) / 2
    radius = float(np.linalg.norm(pts - centre, axis=1).max())
    return centre, max(radius, 1e-9)


def views_up(model: Model) -> tuple[float, float, float]:
    """The mean "up" (−y image axis, in world space) of the cameras the model was built from;
    (0, 1, 0) when the model does not know them."""
    ups = []
    for v in model.saved_views:
        ups.append(-np.asarray(v.camera.R, np.float64)[1])
    if ups:
        u = np.mean(ups, axis=0)
        n = float(np.linalg.norm(u))
        if n > 1e-6:
            return float(u[0] / n), float(u[1] / n), float(u[2] / n)
    return 0.0, 1.0, 0.0


def human_bytes(n: float) -> str:
    for unit in ("B", "KB", "MB", "GB"):
        if n < 1000 or unit == "GB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1000
    return f"{n:.1f} GB"


def views_summary(kinds: Sequence[str]) -> str:
    """``49 views (49 both)``: how many views of each kind a model has, as every command says it."""
    by_kind = ", ".join(f"{kinds.count(k)} {k}" for k in ("independent", "dependent", "both") if k in kinds)
    return f"{len(kinds)} view{'' if len(kinds) == 1 else 's'} ({by_kind or 'none'})"


def settings_summary(model: Model) -> str:
    """Every field of the model's settings, ``name value``, the hemisphere with the n in use."""
    parts = []
    for name, value in model.settings.items():
        if name == "hemisphere" and value == "auto":
            shown = f"auto ({model.hemisphere}×{model.hemisphere})"
        elif name == "hemisphere":
            shown = f"{value}×{value}"
        elif value is None:
            shown = "none"
        elif isinstance(value, tuple):
            shown = ",".join(f"{x:g}" for x in value)
        elif isinstance(value, float):
            shown = f"{value:g}"
        else:
            shown = str(value)
        parts.append(f"{name} {shown}")
    return ", ".join(parts)
