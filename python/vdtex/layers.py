"""Layers from the data (``layers="auto"``): the highest layer a capture's views reach, from the
cameras alone, capped by memory (rust/core/src/model/layers.rs)."""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, NamedTuple

from . import _vdtex
from .camera import Camera
from .settings import Settings, settings_of
from .surface import Surface

if TYPE_CHECKING:
    from .io import ViewRecord


class LayerChoice(NamedTuple):
    """What :func:`auto_layers` chose."""

    #: The highest layer L.
    layers: int
    #: The highest layer with hemisphere arrays: the one asked for, or ``dependent_layers="auto"``'s
    #: choice (:data:`DEPENDENT_LAYERS_BELOW_DEPTH` below the shallowest camera's depth).
    dependent_layers: int
    #: Each camera's depth (its view's would match within a quarter layer), not clamped to L.
    depths: list[float]
    #: Why, in one line: the deepest view, the level-of-detail bias, and any cap by memory.
    reason: str


def auto_layers(
    mesh: str | os.PathLike[str] | Surface,
    cameras: Sequence[Camera | ViewRecord],
    settings: Settings | None = None,
    *,
    dependent: bool = False,
    keep_raster: bool = True,
    **overrides: Any,
) -> LayerChoice:
    """The layers a model of these views needs.

    L = ⌈max depth + lod_bias⌉ (views fill the independent pyramid ``lod_bias`` layers finer than
    their depth, but no finer than the atlas's texels, log2 ``texels_per_cell``, where their depth
    is shallower), at least 1, lowered while the worst case of the pyramids would take more than
    half the memory available (or than ``memory_limit``).

    Parameters
    ----------
    mesh : str, PathLike or Surface
        The object (its layer-0 cells are what counts).
    cameras : sequence of Camera or ViewRecord
    settings : Settings, optional
        The model's settings (default ``Settings()``), with ``overrides``. What counts:
        ``supersample``, ``lod_bias``, ``hemisphere`` ("auto" counts as 8), ``memory_limit``,
        ``texels_per_cell`` (None: the default atlas's) and ``dependent_layers`` (None:
        ``dependent_layers="auto"``, ⌊min depth⌋ − :data:`DEPENDENT_LAYERS_BELOW_DEPTH`, at
        least 0).
    dependent : bool
        Whether the views are view-dependent (their hemisphere arrays count).
    keep_raster : bool
        Whether the views keep their rasters (``add_view``'s default: all of them count), or are
        streamed (``add_records``'s default, :func:`vdtex.capture_model`: two at a time count).
    """
    s = settings_of(settings, overrides)
    surface = mesh if isinstance(mesh, Surface) else Surface.from_obj(mesh, layers=0)
    cams = [c if isinstance(c, Camera) else c.camera for c in cameras]
    cores = [c._inner for c in cams]
    layers, top, depths, reason = _vdtex.auto_layers(
        surface._inner, cores, s._core(), bool(dependent), bool(keep_raster)
    )
    return LayerChoice(int(layers), int(top), [float(d) for d in depths], reason)


#: ``dependent_layers="auto"`` keeps hemisphere arrays this many layers coarser than the shallowest
#: view's depth: cells of a few pixels, so each view's colour there averages enough pixels that
#: neighbouring directions differ by their appearance, not by sampling noise.
DEPENDENT_LAYERS_BELOW_DEPTH: int = _vdtex.DEPENDENT_LAYERS_BELOW_DEPTH

__all__ = ["DEPENDENT_LAYERS_BELOW_DEPTH", "LayerChoice", "auto_layers"]
