"""Pictures of a model's setup, drawn with numpy alone (no plotting library).

:func:`plot_views` draws the object and every view's camera, as the report's painting interface
shows them (§8, DESIGN.md §6): a dot at each camera, its frustum, and for dependent views their
extreme points joined into the polygon that bounds where the view is valid. :func:`contact_sheet`
tiles images with labels into one. Both use the small raster drawing helpers here: antialiased
lines and disks, and a built-in 5×7 pixel font.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
import numpy.typing as npt

from .camera import Camera
from .image import save_image
from .paint import shade
from .raster import rasterize

if TYPE_CHECKING:
    from .model import Model
    from .view import View

F32 = npt.NDArray[np.float32]
F64 = npt.NDArray[np.float64]
RGB = tuple[float, float, float]

#: Colours of the cameras by kind, and of the extreme points.
INDEPENDENT_COLOR: RGB = (0.12, 0.38, 0.85)
DEPENDENT_COLOR: RGB = (0.90, 0.40, 0.05)
EXTREME_COLOR: RGB = (0.80, 0.10, 0.45)
BACKGROUND: RGB = (0.97, 0.97, 0.97)

# ----- drawing ----------------------------------------------------------------------------------


def _blend(canvas: F32, y0: int, x0: int, cover: F32, color: RGB) -> None:
    """Composite ``color`` with coverage ``cover`` into ``canvas[y0:, x0:]`` (in place)."""
    h, w = cover.shape
    region = canvas[y0 : y0 + h, x0 : x0 + w, :3]
    a = cover[..., None]
    region *= 1.0 - a
    region += a * np.asarray(color, np.float32)


def _window(canvas: F32, lo: F64, hi: F64) -> tuple[int, int, int, int] | None:
    h, w = canvas.shape[:2]
    x0, y0 = max(0, math.floor(lo[0])), max(0, math.floor(lo[1]))
    x1, y1 = min(w, math.ceil(hi[0]) + 1), min(h, math.ceil(hi[1]) + 1)
    return None if x0 >= x1 or y0 >= y1 else (x0, y0, x1, y1)


def draw_line(
    canvas: F32, p0: npt.ArrayLike, p1: npt.ArrayLike, color: RGB, width: float = 1.5, alpha: float = 1.0
) -> None:
    """Draw an antialiased segment between pixel coordinates ``p0`` and ``p1`` (x, y; the
    top-left pixel's centre is (0.5, 0.5)) into an (H, W, 3|4) float32 canvas, in place."""
    a, b = np.asarray(p0, np.float64)[:2], np.asarray(p1, np.float64)[:2]
    if not (np.isfinite(a).all() and np.isfinite(b).all()):
        return
    r = width / 2.0 + 1.0
    win = _window(canvas, np.minimum(a, b) - r, np.maximum(a, b) + r)
    if win is None:
        return
    x0, y0, x1, y1 = win
    ys, xs = np.mgrid[y0:y1, x0:x1]
    px, py = xs + 0.5 - a[0], ys + 0.5 - a[1]
    d = b - a
    ll = float(d @ d)
    t = np.clip((px * d[0] + py * d[1]) / ll, 0.0, 1.0) if ll > 0 else np.zeros_like(px, np.float64)
    dist = np.hypot(px - t * d[0], py - t * d[1])
    cover = (np.clip(width / 2.0 + 0.5 - dist, 0.0, 1.0) * alpha).astype(np.float32)
    _blend(canvas, y0, x0, cover, color)


def draw_disk(canvas: F32, center: npt.ArrayLike, radius: float, color: RGB, alpha: float = 1.0) -> None:
    """Draw an antialiased filled disk at pixel coordinates ``center`` (x, y), in place."""
    c = np.asarray(center, np.float64)[:2]
    if not np.isfinite(c).all():
        return
    win = _window(canvas, c - radius - 1.0, c + radius + 1.0)
    if win is None:
        return
    x0, y0, x1, y1 = win
    ys, xs = np.mgrid[y0:y1, x0:x1]
    dist = np.hypot(xs + 0.5 - c[0], ys + 0.5 - c[1])
    cover = (np.clip(radius + 0.5 - dist, 0.0, 1.0) * alpha).astype(np.float32)
    _blend(canvas, y0, x0, cover, color)


# A 5×7 pixel font: 35 bits per glyph, row by row from the top, most significant bit on the left.
_GLYPHS = {
    "A": "01110100011000111111100011000110001",
    "B": "11110100011000111110100011000111110",
    "C": "01110100011000010000100001000101110",
    "D": "11110100011000110001100011000111110",
    "E": "11111100001000011110100001000011111",
    "F": "11111100001000011110100001000010000",
    "G": "01110100011000010111100011000101111",
    "H": "10001100011000111111100011000110001",
    "I": "01110001000010000100001000010001110",
    "J": "00111000100001000010000101001001100",
    "K": "10001100101010011000101001001010001",
    "L": "10000100001000010000100001000011111",
    "M": "10001110111010110101100011000110001",
    "N": "10001100011100110101100111000110001",
    "O": "01110100011000110001100011000101110",
    "P": "11110100011000111110100001000010000",
    "Q": "01110100011000110001101011001001101",
    "R": "11110100011000111110101001001010001",
    "S": "01111100001000001110000010000111110",
    "T": "11111001000010000100001000010000100",
    "U": "10001100011000110001100011000101110",
    "V": "10001100011000110001100010101000100",
    "W": "10001100011000110101101011010101010",
    "X": "10001100010101000100010101000110001",
    "Y": "10001100011000101010001000010000100",
    "Z": "11111000010001000100010001000011111",
    "0": "01110100011001110101110011000101110",
    "1": "00100011000010000100001000010001110",
    "2": "01110100010000100010001000100011111",
    "3": "11111000100010000010000011000101110",
    "4": "00010001100101010010111110001000010",
    "5": "11111100001111000001000011000101110",
    "6": "00110010001000011110100011000101110",
    "7": "11111000010001000100010000100001000",
    "8": "01110100011000101110100011000101110",
    "9": "01110100011000101111000010001001100",
    ".": "00000000000000000000000000110001100",
    ",": "00000000000000000000011000010001000",
    "-": "00000000000000011111000000000000000",
    "+": "00000001000010011111001000010000000",
    "=": "00000000001111100000111110000000000",
    "(": "00010001000100001000010000010000010",
    ")": "01000001000001000010000100010001000",
    ":": "00000011000110000000011000110000000",
    "/": "00000000010001000100010001000000000",
    "°": "01100100101001001100000000000000000",
    "×": "00000100010101000100010101000100000",
    "#": "01010010101111101010111110101001010",
    "%": "11000110010001000100010001001100011",
}


def text_size(text: str, scale: int = 2) -> tuple[int, int]:
    """(width, height) in pixels of ``text`` drawn by :func:`draw_text`."""
    return max(0, 6 * len(text) - 1) * scale, 7 * scale


def draw_text(canvas: F32, x: int, y: int, text: str, color: RGB = (0.0, 0.0, 0.0), scale: int = 2) -> None:
    """Draw ``text`` with its top-left corner at pixel (x, y), in the built-in 5×7 font scaled by
    ``scale`` (lower case is drawn as upper case; characters it lacks are blank), in place."""
    h, w = canvas.shape[:2]
    for i, ch in enumerate(text.upper()):
        bits = _GLYPHS.get(ch)
        if bits is None:
            continue
        glyph = np.array([b == "1" for b in bits], np.float32).reshape(7, 5)
        glyph = np.repeat(np.repeat(glyph, scale, 0), scale, 1)
        gx, gy = x + 6 * scale * i, y
        xa, ya, xb, yb = max(0, gx), max(0, gy), min(w, gx + 5 * scale), min(h, gy + 7 * scale)
        if xa < xb and ya < yb:
            _blend(canvas, ya, xa, glyph[ya - gy : yb - gy, xa - gx : xb - gx], color)


# ----- images -----------------------------------------------------------------------------------


def over(image: npt.ArrayLike, background: RGB = BACKGROUND) -> F32:
    """(H, W, 3) float32: an (H, W, 3|4) image (float in [0, 1] or uint8) composited over a
    plain background (straight alpha)."""
    a = np.asarray(image)
    f = a.astype(np.float32) / np.float32(255.0) if a.dtype == np.uint8 else a.astype(np.float32)
    if f.ndim == 2:
        f = np.repeat(f[..., None], 3, axis=2)
    if f.shape[2] == 4:
        al = np.clip(f[..., 3:4], 0.0, 1.0)
        return (f[..., :3] * al + np.asarray(background, np.float32) * (1.0 - al)).astype(np.float32)
    return np.ascontiguousarray(f[..., :3])


def resize(image: F32, size: tuple[int, int]) -> F32:
    """Resize an (H, W, C) float32 image to ``size`` = (width, height): box-filtered by the
    integer part of the reduction, then bilinear."""
    w, h = size
    f = image
    k = int(min(f.shape[0] / h, f.shape[1] / w))
    if k >= 2:
        hh, ww = f.shape[0] // k * k, f.shape[1] // k * k
        f = f[:hh, :ww].reshape(hh // k, k, ww // k, k, -1).mean(axis=(1, 3))
    ys = np.clip((np.arange(h) + 0.5) * f.shape[0] / h - 0.5, 0, f.shape[0] - 1)
    xs = np.clip((np.arange(w) + 0.5) * f.shape[1] / w - 0.5, 0, f.shape[1] - 1)
    y0, x0 = np.floor(ys).astype(int), np.floor(xs).astype(int)
    y1, x1 = np.minimum(y0 + 1, f.shape[0] - 1), np.minimum(x0 + 1, f.shape[1] - 1)
    fy, fx = (ys - y0)[:, None, None], (xs - x0)[None, :, None]
    top = f[y0][:, x0] * (1 - fx) + f[y0][:, x1] * fx
    bottom = f[y1][:, x0] * (1 - fx) + f[y1][:, x1] * fx
    out: F32 = (top * (1 - fy) + bottom * fy).astype(np.float32)
    return out


def contact_sheet(
    images: Sequence[npt.ArrayLike],
    labels: Sequence[str] | None = None,
    *,
    columns: int = 4,
    tile: tuple[int, int] = (320, 240),
    background: RGB = BACKGROUND,
) -> F32:
    """Tile images into one, each scaled to fit ``tile`` (aspect kept) with its label below.

    Parameters
    ----------
    images : sequence of (H, W, 3|4) float32 in [0, 1] or uint8
        RGBA images are composited over ``background``.
    labels : sequence of str, optional
        One per image, drawn in the built-in font (characters it lacks are blank).
    columns : int
    tile : (width, height)

    Returns
    -------
    (rows · (tile_h + label strip), columns · tile_w, 3) float32
    """
    n = len(images)
    if labels is not None and len(labels) != n:
        raise ValueError(f"{n} images but {len(labels)} labels; expected one label per image")
    tw, th = tile
    strip = 22 if labels is not None else 0
    pad = 4
    cols = max(1, min(columns, n))
    rows = max(1, -(-n // cols))
    sheet = np.empty((rows * (th + strip + pad) + pad, cols * (tw + pad) + pad, 3), np.float32)
    sheet[:] = np.asarray((1.0, 1.0, 1.0), np.float32)
    for i, img in enumerate(images):
        f = over(img, background)
        s = min(tw / f.shape[1], th / f.shape[0])
        w, h = max(1, round(f.shape[1] * s)), max(1, round(f.shape[0] * s))
        r, c = divmod(i, cols)
        x0, y0 = pad + c * (tw + pad), pad + r * (th + strip + pad)
        sheet[y0 : y0 + th, x0 : x0 + tw] = np.asarray(background, np.float32)
        ox, oy = x0 + (tw - w) // 2, y0 + (th - h) // 2
        sheet[oy : oy + h, ox : ox + w] = resize(f, (w, h))
        if labels is not None:
            label = labels[i]
            while label and text_size(label)[0] > tw:
                label = label[:-1]
            draw_text(sheet, x0 + 2, y0 + th + 4, label, (0.1, 0.1, 0.1))
    return sheet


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
    the cameras of its saved view summaries (without extreme points)."""
    views = model.views
    if views:
        return [_Shown(v.kind, v.camera, extreme_positions(model, v)) for v in views]
    saved: Any = getattr(model, "saved_views", None) or []
    out = []
    for v in saved:
        cam = getattr(v, "camera", None)
        if isinstance(cam, Camera):
            out.append(_Shown(str(getattr(v, "kind", "independent")), cam, None))
    return out


def _frustum(camera: Camera, length: float) -> F64:
    """(4, 3) world points of the image corners at distance ``length`` along the optical axis."""
    w, h = camera.size
    corners = np.array([[0.0, 0.0, 1.0], [w, 0.0, 1.0], [w, h, 1.0], [0.0, h, 1.0]])
    rays = (np.linalg.inv(camera.K) @ corners.T).T  # camera space, z = 1
    out: F64 = camera.position + (rays * length) @ camera.R
    return out


def plot_camera(
    model: Model,
    size: tuple[int, int] = (800, 600),
    *,
    elevation_deg: float = 50.0,
    azimuth_deg: float = 30.0,
    fov_y_deg: float = 35.0,
) -> Camera:
    """The camera :func:`plot_views` draws from: above and outside the object and its views,
    far enough for all of them (cameras, frusta, extreme points, the object's box) to fit.

    "Up" is the mean of the views' image-up directions (+y without views); the camera looks at
    the object's bounding-box centre from ``elevation_deg`` above the horizontal, turned
    ``azimuth_deg`` from the first view's side.
    """
    return _plot_camera(model, _shown(model), size, elevation_deg, azimuth_deg, fov_y_deg)


def _plot_camera(
    model: Model,
    views: list[_Shown],
    size: tuple[int, int],
    elevation_deg: float = 50.0,
    azimuth_deg: float = 30.0,
    fov_y_deg: float = 35.0,
) -> Camera:
    pts = np.asarray(model.surface.positions, np.float64)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    centre = (lo + hi) / 2
    extent = max(float(np.linalg.norm(hi - lo)) / 2, 1e-9)
    up = _unit(sum((-v.camera.R[1] for v in views), np.zeros(3))) if views else np.array([0.0, 1.0, 0.0])
    if float(np.linalg.norm(up)) == 0.0:
        up = np.array([0.0, 1.0, 0.0])
    ref = views[0].camera.position - centre if views else np.array([0.0, 0.0, 1.0])
    h = ref - (ref @ up) * up
    if float(np.linalg.norm(h)) < 1e-9 * max(1.0, float(np.linalg.norm(ref))):
        h = np.cross(up, [1.0, 0.0, 0.0] if abs(up[0]) < 0.9 else [0.0, 0.0, 1.0])
    h = _unit(h)
    az, el = math.radians(azimuth_deg), math.radians(elevation_deg)
    side = np.cross(up, h)
    d = math.cos(el) * (math.cos(az) * h + math.sin(az) * side) + math.sin(el) * up
    probe = Camera.look_at(centre + d, centre, up, fov_y_deg=fov_y_deg, size=size)
    box = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    every = [box]
    for v in views:
        every += [v.camera.position[None], _frustum(v.camera, _frustum_length(model, v.camera))]
        if v.extreme is not None:
            every.append(v.extreme)
    allp = np.concatenate(every)
    rel = allp - centre
    cam_x, cam_y, fwd = probe.R[0], probe.R[1], probe.R[2]
    margin = 0.88
    tx = margin * (size[0] / 2) / probe.K[0, 0]
    ty = margin * (size[1] / 2) / probe.K[1, 1]
    z0 = rel @ fwd
    need = np.maximum(np.abs(rel @ cam_x) / tx, np.abs(rel @ cam_y) / ty) - z0
    dist = max(float(need.max()), float((-z0).max()) + 0.05 * extent, 1.5 * extent)
    return Camera.look_at(centre - dist * fwd, centre, up, fov_y_deg=fov_y_deg, size=size)


def _frustum_length(model: Model, camera: Camera) -> float:
    pts = np.asarray(model.surface.positions, np.float64)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    extent = float(np.linalg.norm(hi - lo)) / 2
    to_obj = float(np.linalg.norm(camera.position - (lo + hi) / 2))
    return max(1e-6, min(0.35 * extent, 0.3 * to_obj))


def plot_views(
    model: Model,
    path: str | os.PathLike[str],
    size: tuple[int, int] = (800, 600),
    *,
    camera: Camera | None = None,
    legend: bool = True,
) -> Camera:
    """Draw the object and where its views' cameras and extreme points are, as a PNG (or EXR).

    The object is drawn plain shaded (as :func:`vdtex.paint.paint_template` shades it), seen
    from above and outside (:func:`plot_camera`) unless ``camera`` is given. Each view's camera
    is a dot with its frustum (lines to the image corners), blue for independent views and orange
    for dependent ones; a dependent view's extreme points are magenta dots joined in their order
    into a closed polygon (``"auto"`` points are placed as the model places them). What lies
    behind the object is drawn faint. A model loaded from a file shows the cameras of its saved
    views (it keeps no extreme points).

    Parameters
    ----------
    model : Model
    path : str or PathLike
        Output image, ``.png`` or ``.exr``.
    size : (width, height)
    camera : Camera, optional
        The viewpoint; its image is scaled to ``size``.
    legend : bool
        Write what the colours mean in the top-left corner.

    Returns
    -------
    Camera
        The camera the picture was drawn with (size ``size``): ``camera.project`` gives where a
        point is in the image.
    """
    w, h = (int(s) for s in size)
    if w <= 0 or h <= 0:
        raise ValueError(f"size must be two positive integers (width, height), got {tuple(size)!r}")
    views = _shown(model)
    if camera is None:
        cam = _plot_camera(model, views, (w, h))
    else:
        from .paint import resized

        cam = resized(camera, (w, h))
    canvas = np.empty((h, w, 3), np.float32)
    canvas[:] = np.asarray(BACKGROUND, np.float32)
    raster = rasterize(model.surface, cam, supersample=2)
    rgb, alpha = shade(model.surface, raster, cam.position, grey=0.8)
    canvas[:] = rgb * alpha[..., None] + canvas * (1.0 - alpha[..., None])
    # Depth of the nearest surface per image pixel, to draw what is behind it faint.
    s = raster.supersample
    zbuf = np.where(raster.cell >= 0, raster.depth, np.inf).reshape(h, s, w, s).min(axis=(1, 3))

    def faint(points: F64) -> npt.NDArray[np.bool_]:
        px, z = cam.project(points)
        xi = np.clip(np.floor(px[:, 0]).astype(int), 0, w - 1)
        yi = np.clip(np.floor(px[:, 1]).astype(int), 0, h - 1)
        inside = (px[:, 0] >= 0) & (px[:, 0] < w) & (px[:, 1] >= 0) & (px[:, 1] < h)
        result: npt.NDArray[np.bool_] = inside & (z > zbuf[yi, xi] * 1.001)
        return result

    def project(points: F64) -> F64:
        px, z = cam.project(points)
        px[z <= 0] = np.nan
        return px

    for v in views:
        color = DEPENDENT_COLOR if v.kind == "dependent" else INDEPENDENT_COLOR
        e = v.extreme
        if e is not None:
            pe, fe = project(e), faint(e)
            for i in range(len(e)):
                j = (i + 1) % len(e)
                draw_line(canvas, pe[i], pe[j], EXTREME_COLOR, 1.2, 0.35 if fe[i] and fe[j] else 0.8)
            for i in range(len(e)):
                draw_disk(canvas, pe[i], 3.0, EXTREME_COLOR, 0.35 if fe[i] else 1.0)
        eye = v.camera.position[None]
        corners = _frustum(v.camera, _frustum_length(model, v.camera))
        pc, pk = project(eye)[0], project(corners)
        a = 0.35 if faint(eye)[0] else 1.0
        for i in range(4):
            draw_line(canvas, pc, pk[i], color, 1.3, a)
            draw_line(canvas, pk[i], pk[(i + 1) % 4], color, 1.3, a)
        draw_disk(canvas, pc, 5.0, color, a)
    if legend:
        y = 8
        for label, color in (
            ("independent view", INDEPENDENT_COLOR),
            ("dependent view", DEPENDENT_COLOR),
            ("extreme points", EXTREME_COLOR),
        ):
            draw_disk(canvas, (14.0, y + 7.0), 5.0, color)
            draw_text(canvas, 26, y, label, (0.15, 0.15, 0.15))
            y += 20
    save_image(path, canvas)
    return cam


__all__ = [
    "contact_sheet",
    "draw_disk",
    "draw_line",
    "draw_text",
    "extreme_positions",
    "over",
    "plot_camera",
    "plot_views",
    "resize",
    "text_size",
]
