"""The built-in demo (``vdtex demo``): a procedural vase with a view- and distance-dependent pattern.

A vase, a surface of revolution as in the report's Figure 10, is "painted" in code:

* **independent views** from 8 cameras around it: terracotta, Lambert-shaded by a fixed light
  (computed per image pixel from the rasterised surface points and normals), so they agree;
* **dependent views** from one side camera: blue and white spiral stripes, valid only within
  extreme points 40° around that camera (full weight out to 60% of the way to them, then
  fading to 0); two images of different resolution put the stripes into the two finest layers;
* **coarse-layer views** from a little further along the same side direction, with tiny images
  (depth just under 2 and just under 1): flat sage green. A far-away render camera reads the
  coarse layers, where this replaces the stripes — a distance-dependent effect.

It builds the model and writes, to ``out``: an orbit of 12 frames (``orbit_00.png`` … and
``orbit.gif`` when Pillow is installed), ``close.png`` and ``far.png`` (same direction as the
stripes, near and far), ``front.png`` (90° away: no stripes), ``coverage.png``, ``views.png``
(the cameras and extreme points), ``template.png`` (the paint template of the stripe view),
``ids.png`` (the id buffer: layer-0 cells in false colour) and ``contact_sheet.png`` of all.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import numpy.typing as npt

from .animation import save_animation
from .camera import Camera, orbit
from .errors import InputError, MissingExtraError
from .gpu import gpu_info
from .image import read_image, save_image
from .model import Model
from .plot import contact_sheet, plot_views
from .raster import rasterize
from .surface import Surface
from .view import View

F32 = npt.NDArray[np.float32]
F64 = npt.NDArray[np.float64]

LAYERS = 4
TARGET = (0.0, 0.8, 0.0)
#: Lights fixed in the world, (direction towards the light, strength): a key light above the
#: front and a weaker fill from the back, plus an ambient term.
LIGHTS = (((0.5, 0.8, -0.6), 0.6), ((-0.6, 0.4, 0.7), 0.3))
AMBIENT = 0.25
TERRACOTTA = (0.82, 0.47, 0.30)
BLUE, WHITE = (0.12, 0.25, 0.85), (0.96, 0.95, 0.90)
SAGE = (0.36, 0.66, 0.36)
SIDE_AZIMUTH, SIDE_ELEVATION = 0.0, 10.0  # the stripes' camera; azimuths as in camera.orbit
FRONT_AZIMUTH = 90.0
#: Angle of the extreme points around the stripes' camera. Wider than the ±25° one might pick:
#: an element of the default 8×8 hemisphere array is 0.25 wide on the disk (about 28° near the
#: pole), so a ±25° polygon spans under two elements and the fade, taken at element centres,
#: would seldom reach full weight.
EXTREME_ANGLE = 40.0
#: Fade control points: full weight over the inner 60% of the extreme points' polygon.
FADE = np.array([[0.0, 0.0], [0.4, 1.0], [1.0, 1.0]], np.float32)


def vase_mesh(around: int = 16, rows: int = 12) -> tuple[F64, list[list[int]]]:
    """A closed vase of revolution about +y, all quads (about 200 layer-0 cells, as the report's).

    The side is ``rows`` × ``around`` quads; the bottom and the top of the neck are closed by
    fans of quads (pole, three rim vertices), so no face is split.

    Returns
    -------
    vertices : (around·(rows + 1) + 2, 3) float64
    faces : list of 4-index lists, counter-clockwise seen from outside
    """
    if around < 4 or around % 2:
        raise InputError(f"around must be an even number ≥ 4, got {around}")
    t = np.linspace(0.0, 1.0, rows + 1)
    ys = 0.05 + 1.5 * t
    radius = 0.32 + 0.17 * np.sin(t * 5.0 + 0.3) - 0.05 * t
    phi = np.linspace(0.0, 2.0 * math.pi, around, endpoint=False)
    ring = np.stack(
        [np.outer(radius, np.cos(phi)), np.repeat(ys[:, None], around, 1), -np.outer(radius, np.sin(phi))], -1
    ).reshape(-1, 3)
    v = np.vstack([ring, [[0.0, 0.0, 0.0], [0.0, ys[-1], 0.0]]])
    bottom, top, top0 = len(ring), len(ring) + 1, rows * around
    faces: list[list[int]] = []
    for i in range(rows):
        for j in range(around):
            a, b = i * around + j, i * around + (j + 1) % around
            faces.append([a, b, b + around, a + around])
    for j in range(0, around, 2):
        faces.append([bottom, (j + 2) % around, j + 1, j])
        faces.append([top, top0 + j, top0 + j + 1, top0 + (j + 2) % around])
    return v, faces


def camera_at(azimuth: float, elevation: float, distance: float, size: tuple[int, int], fov: float = 40.0) -> Camera:
    """A camera looking at the vase from ``azimuth``/``elevation`` degrees at ``distance``."""
    return orbit(1, TARGET, distance, elevation_deg=elevation, fov_y_deg=fov, size=size, start_deg=azimuth)[0]


Painter = Callable[[F32], F32]


def terracotta(p: F32) -> F32:
    """The independent colour at surface points p (n, 3) → (n, 3)."""
    return np.broadcast_to(np.asarray(TERRACOTTA, np.float32), p.shape).astype(np.float32)


def stripes(p: F32) -> F32:
    """Blue and white spiral stripes at surface points p (n, 3) → (n, 3)."""
    phi = np.arctan2(-p[:, 2], p[:, 0])
    blue = np.sin(10.0 * phi + 14.0 * p[:, 1]) > 0
    out: F32 = np.where(blue[:, None], np.asarray(BLUE, np.float32), np.asarray(WHITE, np.float32)).astype(np.float32)
    return out


def sage(p: F32) -> F32:
    """The coarse-layer replacement colour at surface points p (n, 3) → (n, 3)."""
    return np.broadcast_to(np.asarray(SAGE, np.float32), p.shape).astype(np.float32)


def paint(surface: Surface, camera: Camera, colour: Painter, supersample: int = 2) -> F32:
    """An (H, W, 4) float32 image of the surface: ``colour`` of each point × Lambert shading by
    the fixed ``LIGHTS`` (plus ``AMBIENT``), averaged over ``supersample``² id pixels; alpha =
    coverage."""
    r = rasterize(surface, camera, supersample=supersample)
    ok = r.cell >= 0
    p, n, _ = surface.evaluate(r.cell[ok], r.uv[ok])
    lam = np.full(len(p), AMBIENT, np.float32)
    for direction, strength in LIGHTS:
        d = np.asarray(direction, np.float32) / np.float32(np.linalg.norm(direction))
        lam += strength * np.clip(n @ d, 0.0, None)
    fine = np.zeros((*r.cell.shape, 4), np.float32)
    fine[ok, :3] = colour(p) * lam[:, None]
    fine[ok, 3] = 1.0
    s = supersample
    h, w = r.cell.shape[0] // s, r.cell.shape[1] // s
    img = fine.reshape(h, s, w, s, 4).mean(axis=(1, 3))
    a = img[..., 3:4]
    img[..., :3] = np.where(a > 0, img[..., :3] / np.maximum(a, 1e-6), 0.0)
    out: F32 = img.astype(np.float32)
    return out


def _width_for(
    surface: Surface, make: Callable[[int], Camera], ok: Callable[[float], bool], lo: int, hi: int
) -> tuple[int, float]:
    """The largest width in [lo, hi] whose view depth passes ``ok`` (``ok`` true up to some width,
    false beyond), by bisection on the depth of a blank view. Returns (width, depth)."""
    blank: dict[int, float] = {}

    def depth(w: int) -> float:
        if w not in blank:
            c = make(w)
            ww, hh = c.size
            blank[w] = View(surface, np.ones((hh, ww, 3), np.float32), c).depth
        return blank[w]

    if not ok(depth(lo)):
        return lo, depth(lo)
    while hi - lo > 1:
        mid = (lo + hi) // 2
        lo, hi = (mid, hi) if ok(depth(mid)) else (lo, mid)
    return lo, depth(lo)


def _ids_image(cell: npt.NDArray[np.int64]) -> npt.NDArray[np.uint8]:
    """A stable false colour per cell id (black background)."""
    h = (cell.astype(np.uint64) * np.uint64(2654435761)) & np.uint64(0xFFFFFF)
    rgb = np.stack([(h >> np.uint64(s)) & np.uint64(255) for s in (0, 8, 16)], -1).astype(np.uint8)
    rgb[cell < 0] = 0
    return rgb


def colour_shares(image: npt.ArrayLike) -> dict[str, float]:
    """Shares of an RGBA render's covered pixels (alpha > 0.5) that are stripe blue, sage green
    or terracotta (by which channel leads), and the standard deviation of their luminance."""
    raw = np.asarray(image)
    a = raw.astype(np.float32) / np.float32(255.0) if raw.dtype == np.uint8 else raw.astype(np.float32)
    cov = a[..., 3] > 0.5
    r, g, b = (a[..., i][cov] for i in range(3))
    n = max(1, int(cov.sum()))
    lum = 0.3 * r + 0.59 * g + 0.11 * b
    return {
        "blue": float(((b > r + 0.15) & (b > g + 0.1)).sum() / n),
        "green": float(((g > r + 0.05) & (g > b + 0.05)).sum() / n),
        "terracotta": float(((r > g + 0.1) & (r > b + 0.15)).sum() / n),
        "luminance_std": float(lum.std()) if lum.size else 0.0,
    }


def _crop_zoom(image: F32, zoom: int) -> F32:
    """The covered part of an RGBA image, padded to the image's aspect and scaled up ×zoom
    (nearest), for showing a small far-away object."""
    cov = np.argwhere(image[..., 3] > 0)
    if cov.size == 0:
        return image
    h, w = image.shape[:2]
    ch, cw = max(1, h // zoom), max(1, w // zoom)
    cy, cx = (cov.min(axis=0) + cov.max(axis=0)) // 2
    y0, x0 = int(np.clip(cy - ch // 2, 0, h - ch)), int(np.clip(cx - cw // 2, 0, w - cw))
    crop = image[y0 : y0 + ch, x0 : x0 + cw]
    return np.repeat(np.repeat(crop, zoom, 0), zoom, 1)


def _close(figure: object) -> None:
    """Let pyplot forget a figure that has been saved (it keeps every figure it made)."""
    import matplotlib.pyplot as plt

    plt.close(figure)  # type: ignore[arg-type]


@dataclass
class DemoResult:
    """What :func:`run` made.

    Attributes
    ----------
    files : dict of str to Path
        Every file written, by name (``"orbit_00"`` … ``"orbit_11"``, ``"close"``, ``"far"``,
        ``"front"``, ``"coverage"``, ``"views"``, ``"template"``, ``"ids"``, ``"contact_sheet"``,
        and ``"orbit_gif"``).
    times : dict of str to float
        Seconds per step.
    depths : dict of str to float
        Depth of every view (``"independent_0"``, ``"stripes_fine"``, …) and render camera.
    shares : dict of str to dict
        :func:`colour_shares` of the close, far and front frames.
    """

    files: dict[str, Path] = field(default_factory=dict)
    times: dict[str, float] = field(default_factory=dict)
    depths: dict[str, float] = field(default_factory=dict)
    shares: dict[str, dict[str, float]] = field(default_factory=dict)


def demo_model(surface: Surface | None = None) -> tuple[Model, list[tuple[str, View]]]:
    """The demo's model, not yet built: 8 independent terracotta views around the vase and four
    dependent side views (painted stripes near, sage far), with their names.

    ``surface`` defaults to the demo's vase (:func:`vase_mesh`, layers 0..LAYERS).
    """
    if surface is None:
        surface = Surface(*vase_mesh(), layers=LAYERS)
    model = Model(surface, hemisphere=8)
    views: list[tuple[str, View]] = []
    for i, cam in enumerate(orbit(8, TARGET, 3.2, elevation_deg=25.0, fov_y_deg=40.0, size=(320, 240), start_deg=22.5)):
        views.append((f"independent_{i}", model.add_view(paint(surface, cam, terracotta), cam)))

    # Dependent views along the side direction, their sizes chosen for their depths: just
    # under a whole layer k puts nearly all of a view's weight into layer k (a depth just above
    # k would leave a quarter in layer k + 1), and a depth clamped at L puts all of it into L.
    def side(distance: float) -> Callable[[int], Camera]:
        return lambda w: camera_at(SIDE_AZIMUTH, SIDE_ELEVATION, distance, (w, max(1, w * 3 // 4)))

    def ring(distance: float) -> F64:
        """8 extreme points EXTREME_ANGLE around the side direction, at ``distance``."""
        d = camera_at(SIDE_AZIMUTH, SIDE_ELEVATION, 1.0, (8, 6)).position - np.asarray(TARGET)
        d /= np.linalg.norm(d)
        a = np.cross(d, [0.0, 1.0, 0.0])
        a /= np.linalg.norm(a)
        b = np.cross(a, d)
        g = math.radians(EXTREME_ANGLE)
        phis = np.arange(8) * (2 * math.pi / 8)
        dirs = math.cos(g) * d + math.sin(g) * (np.cos(phis)[:, None] * a + np.sin(phis)[:, None] * b)
        out_: F64 = np.asarray(TARGET) + distance * dirs
        return out_

    # (name, camera distance, colour, which widths are acceptable, search range)
    plan: list[tuple[str, float, Painter, Callable[[float], bool], int, int]] = [
        ("stripes_fine", 2.4, stripes, lambda d: d < LAYERS, 64, 2048),  # + 1 below: clamped at L
        ("stripes", 2.4, stripes, lambda d: d < LAYERS - 1, 16, 2048),
        ("coarse", 4.0, sage, lambda d: d < 2, 4, 512),
        ("coarse_far", 4.0, sage, lambda d: d < 1, 4, 512),
    ]
    for name, dist, colour, ok, lo, hi in plan:
        w, _ = _width_for(surface, side(dist), ok, lo, hi)
        cam = side(dist)(w + 1 if name == "stripes_fine" else w)
        view = model.add_view(paint(surface, cam, colour), cam, kind="dependent", extreme_points=ring(dist), fade=FADE)
        views.append((name, view))
    return model, views


def run(out: Path, *, quiet: bool = False, quick: bool = False) -> DemoResult:
    """Run the demo, writing its images to ``out`` (created if missing).

    Parameters
    ----------
    out : Path
    quiet : bool
        Print nothing.
    quick : bool
        Half-size renders and a smaller contact sheet (for tests); the model is the same.

    Returns
    -------
    DemoResult
    """
    out = Path(out)

    def say(msg: str) -> None:
        if not quiet:
            print(msg, flush=True)

    res = DemoResult()
    clock = [time.perf_counter()]

    def step(name: str) -> None:
        now = time.perf_counter()
        res.times[name] = now - clock[0]
        clock[0] = now

    def write(name: str, image: npt.ArrayLike) -> None:
        path = out / f"{name}.png"
        save_image(path, image)
        res.files[name] = path

    out.mkdir(parents=True, exist_ok=True)
    info = gpu_info()
    say(f"GPU adapter: {info['name']} ({info['backend']}, {info['device_type']})")
    step("gpu")

    v, f = vase_mesh()
    surface = Surface(v, f, layers=LAYERS)
    say(f"surface: vase of {surface.num_base_cells} layer-0 cells, layers 0..{LAYERS}")
    ids_cam = camera_at(30.0, 20.0, 3.0, (640, 480))
    ids = rasterize(surface, ids_cam, supersample=2)
    write("ids", _ids_image(ids.cell))
    say(f"rasterised {ids.cell.shape[1]}×{ids.cell.shape[0]} id pixels, {float((ids.cell >= 0).mean()):.1%} covered")
    step("surface")

    model, views = demo_model(surface)
    step("views")
    for name, view in views:
        res.depths[name] = view.depth
    dep = [(n, vw) for n, vw in views if vw.kind == "dependent"]
    say(
        "views: 8 independent (terracotta, depth "
        f"{res.depths['independent_0']:.2f}), dependent "
        + ", ".join(f"{n} {vw.camera.size[0]}×{vw.camera.size[1]} depth {vw.depth:.2f}" for n, vw in dep)
    )

    model.build()
    step("build")
    say(f"built: {model.nbytes / 1e6:.1f} MB of intermediate data, atlas {model.atlas_size}²")
    res.files["model"] = model.save(out / "demo.vdt", names=[n for n, _ in views])
    say(f"saved {res.files['model']} (orbit it in a browser: vdtex view {res.files['model']})")
    step("save")

    size = (200, 150) if quick else (400, 300)
    frames = []
    for i, cam in enumerate(orbit(12, TARGET, 3.2, elevation_deg=15.0, fov_y_deg=40.0, size=size)):
        frames.append(model.render(cam, "full"))
        write(f"orbit_{i:02d}", frames[-1])
    res.files["orbit_gif"] = save_animation(out / "orbit.gif", frames, fps=1000 / 150)
    gif_note = "orbit.gif"
    step("orbit renders")

    close = camera_at(SIDE_AZIMUTH, 12.0, 2.5, size)
    front = camera_at(FRONT_AZIMUTH, 12.0, 2.5, size)
    # The far camera: same direction, moved back until it reads the coarse layers (depth ≤ 1.6).
    dist = 2.5
    far = close
    while model.camera_depth(far) > 1.6 and dist < 200:
        dist *= 1.15
        far = camera_at(SIDE_AZIMUTH, 12.0, dist, size)
    renders = {}
    for name, cam in (("close", close), ("far", far), ("front", front)):
        renders[name] = model.render(cam, "full")
        write(name, renders[name])
        res.depths[name] = model.camera_depth(cam)
        res.shares[name] = colour_shares(renders[name])
    step("close/far/front")
    for name in ("close", "far", "front"):
        s = res.shares[name]
        say(
            f"{name:<6} depth {res.depths[name]:.2f}: {s['blue']:.0%} stripe blue, {s['green']:.0%} sage, "
            f"{s['terracotta']:.0%} terracotta"
        )

    cov_cam = camera_at(45.0, 25.0, 3.2, size)
    coverage = model.render(cov_cam, "coverage")
    write("coverage", coverage)
    step("coverage")

    try:
        ax = plot_views(model, path=out / "views.png", figsize=(4.0, 3.0) if quick else (8.0, 6.0))
    except MissingExtraError as e:
        say(f"no views.png: {e}")
    else:
        _close(ax.figure)
        res.files["views"] = out / "views.png"
    step("views plot")

    stripe_view = dict(views)["stripes"]
    template = model.paint_template(stripe_view.camera, "shaded", size)
    write("template", template)
    step("paint template")

    tiles: list[npt.NDArray[np.generic]] = [renders["close"], _crop_zoom(renders["far"], 3), renders["front"]]
    labels = [f"close d={res.depths['close']:.1f}", f"far d={res.depths['far']:.1f} (x3 crop)", "front: no stripes"]
    tiles += [coverage, template]
    labels += ["coverage", "paint template"]
    if "views" in res.files:
        tiles.append(read_image(res.files["views"]))
        labels.append("views and extreme points")
    tiles += frames
    labels += [f"orbit {30 * i}°" + (" side" if i == 0 else " front" if i == 3 else "") for i in range(12)]
    tile = (160, 120) if quick else (240, 180)
    write("contact_sheet", contact_sheet(tiles, labels, columns=6, tile=tile))
    step("contact sheet")

    total = sum(res.times.values())
    for name, secs in res.times.items():
        say(f"  {name:<18} {secs:7.2f} s")
    say(f"  {'total':<18} {total:7.2f} s")
    say(
        f"wrote {len(res.files)} files to {out}/: orbit_00..11.png, {gif_note}, close.png, far.png, front.png, "
        "coverage.png, template.png, ids.png, contact_sheet.png" + (", views.png" if "views" in res.files else "")
    )
    say(
        "contact sheet, left to right, top to bottom: close, far (x3 crop), front, coverage, paint template, "
        "views (with matplotlib); orbit 0°..330° (0° = the stripes' side, 90° = front)"
    )
    return res


__all__ = ["DemoResult", "colour_shares", "paint", "run", "vase_mesh"]
