"""Pictures of a model's setup and contact sheets of images.

* :func:`plot_views`: the object and every view's camera in 3D, with matplotlib (an optional
  extra: ``pip install 'vdtex[plot]'``) — a frustum per camera coloured by its kind, and each
  dependent view's extreme points joined into the polygon that bounds where the view is valid, as
  the report's painting interface shows them (§8, DESIGN.md §6). It returns matplotlib's Axes, so
  the figure goes into a notebook, or to PNG, SVG or PDF with ``ax.figure.savefig``.
* :func:`contact_sheet`: images tiled with their labels, with Pillow (real fonts).
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
import numpy.typing as npt

from .camera import Camera
from .errors import InputError, MissingExtraError
from .image import resize, to_float_rgb
from .raster import rasterize

if TYPE_CHECKING:
    from .model import Model
    from .view import View

F32 = npt.NDArray[np.float32]
F64 = npt.NDArray[np.float64]
RGB = tuple[float, float, float]

#: Colours of the cameras by kind, and of the extreme points.
KIND_COLORS: dict[str, RGB] = {
    "independent": (0.12, 0.38, 0.85),
    "dependent": (0.90, 0.40, 0.05),
    "both": (0.10, 0.60, 0.30),
}
EXTREME_COLOR: RGB = (0.80, 0.10, 0.45)
OBJECT_COLOR: RGB = (0.78, 0.78, 0.76)
#: What transparent pixels of contact-sheet tiles show.
BACKGROUND: RGB = (0.97, 0.97, 0.97)

__all__ = ["BACKGROUND", "EXTREME_COLOR", "KIND_COLORS", "contact_sheet", "extreme_positions", "plot_views"]


# ----- the views plot ---------------------------------------------------------------------------


def _unit(v: npt.ArrayLike) -> F64:
    a = np.asarray(v, np.float64)
    n = float(np.linalg.norm(a))
    return a / n if n > 0 else a


def extreme_positions(model: Model, view: View) -> F64 | None:
    """(k, 3) float64 extreme points of a dependent view, None where it has none.

    Explicit points are returned as given. For ``"auto"`` they are placed as the model does:
    8 points on the sphere about the point the view looks at (on its optical axis at the mean
    depth of what it sees, estimated here from a small id buffer), at the angle of the nearest
    other dependent view (capped at 85.5°); None when there is no other dependent view.
    """
    ext = model.extreme_points(view)
    if view.kind != "dependent" or ext is None:
        return None
    if not isinstance(ext, str):
        return np.asarray(ext, np.float64)

    def at_point(v: View) -> F64:
        cam = v.camera
        w, h = cam.size
        f = min(1.0, 128.0 / max(w, h))
        small = Camera(np.diag([f, f, 1.0]) @ cam.K, cam.R, cam.t, size=(max(1, round(w * f)), max(1, round(h * f))))
        r = rasterize(model.surface, small, supersample=1)
        z = r.depth[r.cell >= 0]
        axis = cam.R[2]
        mean_z = float(z.mean()) if z.size else float(np.linalg.norm(cam.position))
        return np.asarray(cam.position + mean_z * axis, np.float64)

    eye = view.camera.position
    at = at_point(view)
    radius = float(np.linalg.norm(eye - at))
    d = _unit(eye - at)
    angles = []
    for other in model.views:
        if other is view or other.kind != "dependent":
            continue
        e = other.camera.position
        if float(np.linalg.norm(e - eye)) <= 1e-9 * max(radius, 1.0):
            continue
        a = math.acos(float(np.clip(d @ _unit(e - at), -1.0, 1.0)))
        if a > 1e-6:
            angles.append(a)
    if not angles:
        return None
    angle = min(min(angles), math.pi / 2 * 0.95)
    a_ = _unit(np.cross(d, [1.0, 0.0, 0.0] if abs(d[0]) < 0.9 else [0.0, 1.0, 0.0]))
    b_ = np.cross(d, a_)
    phis = np.arange(8) * (2 * math.pi / 8)
    ring = np.cos(phis)[:, None] * a_ + np.sin(phis)[:, None] * b_
    out: F64 = at + radius * (math.cos(angle) * d + math.sin(angle) * ring)
    return out


class _Shown(NamedTuple):
    kind: str
    camera: Camera
    extreme: F64 | None


def _shown(model: Model) -> list[_Shown]:
    """The views to draw: the model's views, or for a model loaded from a file (which has none)
    the cameras and extreme points of its saved view summaries."""
    if model.views:
        return [_Shown(v.kind, v.camera, extreme_positions(model, v)) for v in model.views]
    return [_Shown(v.kind, v.camera, v.extreme_points) for v in model.saved_views]


def _frustum(camera: Camera, length: float) -> F64:
    """(4, 3) world points of the image corners at distance ``length`` along the optical axis."""
    w, h = camera.size
    corners = np.array([[0.0, 0.0, 1.0], [w, 0.0, 1.0], [w, h, 1.0], [0.0, h, 1.0]])
    rays = (np.linalg.inv(camera.K) @ corners.T).T  # camera space, z = 1
    out: F64 = camera.position + (rays * length) @ camera.R
    return out


def _pyplot() -> Any:
    try:
        import matplotlib.pyplot as plt
    except ImportError:
        raise MissingExtraError("plot_views draws with matplotlib: pip install 'vdtex[plot]'") from None
    return plt


def plot_views(
    model: Model,
    ax: Any = None,
    *,
    path: str | os.PathLike[str] | None = None,
    figsize: tuple[float, float] = (8.0, 6.0),
    max_faces: int = 200_000,
    legend: bool = True,
) -> Any:
    """Draw the object and where its views' cameras and extreme points are, in 3D (matplotlib).

    The object is its layer-0 cells, shaded by a light from the viewer (at most ``max_faces`` of
    them, evenly chosen, so a big mesh stays quick). Each view's camera is a dot and its frustum
    (lines to the image corners), coloured by kind (:data:`KIND_COLORS`); a dependent view's
    extreme points are dots joined in their order into a closed polygon (``"auto"`` points placed
    as the model places them). A model loaded from a file shows the cameras and extreme points
    of its saved views (none for files before format version 3). The axes are equal, and the
    vertical axis is the one the
    views' image-up directions share most.

    Parameters
    ----------
    model : Model
    ax : matplotlib 3D Axes, optional
        Where to draw; default a new figure's (``plt.figure``, so a notebook shows it).
    path : str or PathLike, optional
        Also save the figure there; the extension picks the format (``.png``, ``.svg``, ``.pdf``),
        at 100 dots per inch.
    figsize : (width, height)
        Of a new figure, in inches.
    max_faces : int
        Most cells of the object drawn.
    legend : bool
        Say what the colours mean.

    Returns
    -------
    matplotlib.axes.Axes
        The 3D axes drawn on (``ax.figure`` is its Figure).

    Raises
    ------
    vdtex.MissingExtraError
        When matplotlib is not installed.
    """
    if max_faces < 1:
        raise InputError(f"max_faces must be at least 1, got {max_faces}")
    plt = _pyplot()
    from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection

    views = _shown(model)
    if ax is None:
        ax = plt.figure(figsize=figsize, layout="constrained").add_subplot(projection="3d")
    surface = model.surface
    pts = np.asarray(surface.positions, np.float64)
    quads = np.asarray(surface.cells)
    quads = quads[:: max(1, math.ceil(len(quads) / max_faces))]
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    centre, extent = (lo + hi) / 2, max(float(np.linalg.norm(hi - lo)) / 2, 1e-9)
    up = _up(views)
    # Lambert shading by a light above the views' mean position.
    eyes = np.array([v.camera.position for v in views]) if views else centre + np.eye(3)[up]
    light = _unit(eyes.mean(axis=0) - centre + 0.5 * extent * np.eye(3)[up])
    poly = pts[quads]
    normal = np.cross(poly[:, 2] - poly[:, 0], poly[:, 3] - poly[:, 1])
    lit = 0.45 + 0.55 * np.abs(normal @ light) / np.maximum(np.linalg.norm(normal, axis=1), 1e-30)
    ax.add_collection3d(
        Poly3DCollection(poly, facecolors=np.asarray(OBJECT_COLOR) * lit[:, None], edgecolors="none", shade=False)
    )
    every = [lo[None], hi[None]]
    length = 0.35 * extent
    for v in views:
        color = KIND_COLORS.get(v.kind, KIND_COLORS["independent"])
        eye = v.camera.position
        corners = _frustum(v.camera, min(length, 0.3 * float(np.linalg.norm(eye - centre))))
        segments = [(eye, c) for c in corners] + [(corners[i], corners[(i + 1) % 4]) for i in range(4)]
        ax.add_collection3d(Line3DCollection(segments, colors=[color], linewidths=1.0))
        ax.scatter(*eye, color=color, s=18, depthshade=False)
        every += [eye[None], corners]
        if v.extreme is not None:
            ring = np.vstack([v.extreme, v.extreme[:1]])
            ax.plot(*ring.T, color=EXTREME_COLOR, linewidth=1.0)
            ax.scatter(*v.extreme.T, color=EXTREME_COLOR, s=8, depthshade=False)
            every.append(v.extreme)
    allp = np.concatenate(every)
    mid, half = (allp.min(axis=0) + allp.max(axis=0)) / 2, float((allp.max(axis=0) - allp.min(axis=0)).max()) / 2
    for axis, m in zip("xyz", mid):
        getattr(ax, f"set_{axis}lim")(m - half, m + half)
        getattr(ax, f"set_{axis}label")(axis)
    ax.set_box_aspect((1, 1, 1))
    ax.view_init(elev=25, azim=-60, vertical_axis="xyz"[up])
    if legend:
        from matplotlib.lines import Line2D

        kinds = [k for k in KIND_COLORS if any(v.kind == k for v in views)]
        handles = [Line2D([], [], color=KIND_COLORS[k], marker="o", label=f"{k} view") for k in kinds]
        if any(v.extreme is not None for v in views):
            handles.append(Line2D([], [], color=EXTREME_COLOR, marker="o", markersize=4, label="extreme points"))
        if handles:
            ax.legend(handles=handles, loc="upper left")
    if path is not None:
        ax.figure.savefig(path, dpi=100)
    return ax


def _up(views: list[_Shown]) -> int:
    """0, 1 or 2: the world axis the views' image-up directions (−y of each camera) share most."""
    if not views:
        return 1
    up = np.sum([-v.camera.R[1] for v in views], axis=0)
    return int(np.argmax(np.abs(up)))


# ----- contact sheets --------------------------------------------------------------------------


def contact_sheet(
    images: Sequence[npt.ArrayLike],
    labels: Sequence[str] | None = None,
    *,
    columns: int = 4,
    tile: tuple[int, int] = (320, 240),
    background: RGB = BACKGROUND,
    font_size: int = 14,
) -> F32:
    """Tile images into one, each scaled to fit ``tile`` (aspect kept) with its label below.

    Parameters
    ----------
    images : sequence of (H, W, 3|4) float in [0, 1], or uint8
        RGBA images are composited over ``background``.
    labels : sequence of str, optional
        One per image, in Pillow's default TrueType font; cut with "…" to the tile's width.
    columns : int
    tile : (width, height)
    font_size : int
        Of the labels, in pixels.

    Returns
    -------
    (rows · (tile_h + label strip), columns · tile_w, 3) float32
    """
    from PIL import Image, ImageDraw, ImageFont

    n = len(images)
    if labels is not None and len(labels) != n:
        raise InputError(f"{n} images but {len(labels)} labels; expected one label per image")
    tw, th = (int(t) for t in tile)
    if tw < 1 or th < 1:
        raise InputError(f"tile must be two positive integers (width, height), got {tuple(tile)!r}")
    font = ImageFont.load_default(size=font_size)
    strip = font_size + 8 if labels is not None else 0
    pad = 4
    cols = max(1, min(columns, n))
    rows = max(1, -(-n // cols))
    sheet = np.ones((rows * (th + strip + pad) + pad, cols * (tw + pad) + pad, 3), np.float32)
    for i, img in enumerate(images):
        f = to_float_rgb(img, background)
        s = min(tw / f.shape[1], th / f.shape[0])
        w, h = max(1, round(f.shape[1] * s)), max(1, round(f.shape[0] * s))
        r, c = divmod(i, cols)
        x0, y0 = pad + c * (tw + pad), pad + r * (th + strip + pad)
        sheet[y0 : y0 + th, x0 : x0 + tw] = np.asarray(background, np.float32)
        ox, oy = x0 + (tw - w) // 2, y0 + (th - h) // 2
        sheet[oy : oy + h, ox : ox + w] = resize(f, (w, h))
    page = Image.fromarray((np.clip(sheet, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8))
    if labels is not None:
        draw = ImageDraw.Draw(page)
        for i, label in enumerate(labels):
            r, c = divmod(i, cols)
            x0, y0 = pad + c * (tw + pad), pad + r * (th + strip + pad)
            text = _fit(draw, str(label), font, tw - 4)
            draw.text((x0 + 2, y0 + th + 3), text, fill=(26, 26, 26), font=font)
    out: F32 = np.asarray(page, np.float32) / np.float32(255.0)
    return out


def _fit(draw: Any, text: str, font: Any, width: int) -> str:
    """``text``, cut and ended with "…" where it is wider than ``width`` pixels."""
    if draw.textlength(text, font=font) <= width:
        return text
    while text and draw.textlength(text + "…", font=font) > width:
        text = text[:-1]
    return text + "…"
