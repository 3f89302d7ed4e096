"""Paint templates (the report's §8, DESIGN.md §6): what an artist paints a view over.

A template is the object seen from the view's camera, either plain shaded (light grey, lit from
the camera, so its shape reads without any colour to copy) or in the model's current colours
(to touch up what is there). Paint over it in any program, keep the alpha as the mask of what
was painted, and load it back with ``view.image = painted``; the next build redoes only that
view's cells.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal, Protocol

import numpy as np
import numpy.typing as npt

from .camera import Camera
from .errors import InputError
from .raster import Raster, rasterize
from .surface import Surface


class Renders(Protocol):
    """What a template is made from: a :class:`vdtex.Model` (this module needs no more of it,
    and so does not import it)."""

    surface: Surface

    def render(
        self, camera: Camera, mode: Literal["full"], vertices: None = None, size: tuple[int, int] | None = None
    ) -> npt.NDArray[np.float32]: ...


Style = Literal["shaded", "current"]

#: Grey of a surface facing the light in a shaded template.
TEMPLATE_GREY = 0.85
#: Share of the grey a surface gets however it faces the light (ambient).
TEMPLATE_AMBIENT = 0.2


def shade(
    surface: Surface, raster: Raster, light: npt.ArrayLike, *, grey: float = TEMPLATE_GREY
) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.float32]]:
    """Two-sided Lambert shading of a raster, lit by a point light.

    Parameters
    ----------
    surface : Surface
        The surface ``raster`` was drawn from.
    raster : Raster
    light : (3,) float
        Position of the point light (the camera's position for a template).
    grey : float
        Brightness of a surface facing the light.

    Returns
    -------
    rgb : (H, W, 3) float32
        Grey ``grey · (a + (1 − a)·|n·l|)`` averaged over each image pixel's covered id pixels
        (a = ``TEMPLATE_AMBIENT``); 0 where none are covered.
    alpha : (H, W) float32
        Coverage: the fraction of each image pixel's id pixels that see the surface.
    """
    s = raster.supersample
    cell = raster.cell
    ok = cell >= 0
    lum = np.zeros(cell.shape, np.float32)
    if ok.any():
        p, n, _ = surface.evaluate(cell[ok], raster.uv[ok])
        to_light = np.asarray(light, np.float32).reshape(1, 3) - p
        to_light /= np.maximum(np.linalg.norm(to_light, axis=1, keepdims=True), np.float32(1e-12))
        cos = np.abs(np.einsum("ij,ij->i", n, to_light))
        lum[ok] = grey * (TEMPLATE_AMBIENT + (1.0 - TEMPLATE_AMBIENT) * cos)
    h, w = cell.shape[0] // s, cell.shape[1] // s
    alpha: npt.NDArray[np.float32] = ok.reshape(h, s, w, s).mean(axis=(1, 3), dtype=np.float32)
    total = lum.reshape(h, s, w, s).sum(axis=(1, 3), dtype=np.float32)
    mean = np.where(alpha > 0, total / np.maximum(alpha * np.float32(s * s), np.float32(1e-12)), 0.0)
    rgb = np.repeat(mean.astype(np.float32)[..., None], 3, axis=2)
    return rgb, alpha


def paint_template(
    model: Renders,
    camera: Camera,
    style: Style = "shaded",
    size: Sequence[int] | None = None,
    *,
    supersample: int = 2,
) -> npt.NDArray[np.float32]:
    """The image an artist paints over for a view from ``camera``.

    Parameters
    ----------
    model : Model
    camera : Camera
        The view's camera (paint at its size so the painted image can be loaded back as it is).
    style : {"shaded", "current"}
        "shaded": the object plain shaded, light grey, two-sided Lambert lit by a point light at
        the camera. "current": the model's current look, ``model.render(camera, "full")``
        (builds the model first if views changed).
    size : (width, height), optional
        Output size; default the camera's (the camera is scaled to it otherwise).
    supersample : int
        "shaded" only: id pixels per image pixel along each axis (1–4), for smooth edges.

    Returns
    -------
    (h, w, 4) float32
        RGBA in [0, 1], straight (not premultiplied) alpha. "shaded": alpha is the surface's
        coverage of each pixel, equal to ``rasterize(model.surface, camera,
        supersample=supersample).coverage()``; rgb is 0 where alpha is 0. "current": as
        :meth:`Model.render` returns it.

    Raises
    ------
    ValueError
        For an unknown style, a non-positive size or a supersample outside 1–4.
    """
    if style == "current":
        return model.render(camera, "full", size=None if size is None else (int(size[0]), int(size[1])))
    if style != "shaded":
        raise InputError(f'style must be "shaded" or "current", got {style!r}')
    cam = camera if size is None else camera.resized(size)
    raster = rasterize(model.surface, cam, supersample=supersample)
    rgb, alpha = shade(model.surface, raster, cam.position)
    out = np.empty((*alpha.shape, 4), np.float32)
    out[..., :3] = rgb
    out[..., 3] = alpha
    return out


__all__ = ["Style", "paint_template", "shade"]
