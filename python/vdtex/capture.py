"""From a calibrated capture to a built model, with the settings chosen from the data where asked
(``layers="auto"``, ``dependent_layers="auto"``): what ``vdtex build``, ``vdtex eval`` and
:func:`vdtex.eval.evaluate` share."""

from __future__ import annotations

import math
import os
from collections.abc import Collection, Sequence
from typing import TYPE_CHECKING, Any, Callable, Literal, Union

from .layers import auto_layers
from .model import Model
from .surface import Surface

if TYPE_CHECKING:
    from .io import ViewRecord

ProgressCallback = Callable[[str, int, int], None]
Layers = Union[int, Literal["auto"]]

#: ``dependent_layers="auto"`` keeps hemisphere arrays this many layers coarser than the shallowest
#: view-dependent photo's depth: cells of a few pixels, so each view's colour there averages
#: enough pixels that neighbouring directions differ by their appearance, not by sampling noise
#: (benches/README.md, "Held-out scores").
DEPENDENT_LAYERS_BELOW_DEPTH = 1


def dependent_layers_for(depths: Sequence[float]) -> int:
    """``dependent_layers="auto"``: ⌊min depth⌋ − :data:`DEPENDENT_LAYERS_BELOW_DEPTH`, at least 0."""
    if not depths:
        return 0
    return max(0, math.floor(min(depths)) - DEPENDENT_LAYERS_BELOW_DEPTH)


def capture_model(
    records: Sequence[ViewRecord],
    mesh: str | os.PathLike[str] | Surface,
    *,
    layers: Layers = "auto",
    dependent: Collection[int] = (),
    kind: Literal["both", "dependent"] = "both",
    hemisphere: int | Literal["auto"] = 8,
    supersample: int = 2,
    texels_per_cell: int | None = None,
    lod_bias: float | None = None,
    dependent_strength: Literal["normalised", "report"] = "normalised",
    weighting: Literal["footprint", "uniform"] = "footprint",
    dependent_layers: Layers | None = "auto",
    memory_limit: int | None = None,
    progress: ProgressCallback | None = None,
    build: bool = True,
) -> Model:
    """A model of the photos ``records`` on ``mesh``, built.

    Parameters
    ----------
    records : sequence of ViewRecord
        The photos, decoded one at a time.
    mesh : str, PathLike or Surface
        An OBJ file, read with ``layers``, or a surface (its own layers are used).
    layers : int or "auto"
        Highest layer L; "auto": :func:`vdtex.auto_layers` from the cameras (the reason is kept
        in :attr:`Model.layers_note`).
    dependent : collection of int
        Indices into ``records`` of the view-dependent photos (``kind``, ``extreme_points="auto"``).
    dependent_layers : int, "auto" or None
        As for :class:`vdtex.Model`; "auto": :func:`dependent_layers_for` of the view-dependent
        photos' depths (None: L).
    hemisphere, supersample, texels_per_cell, lod_bias, dependent_strength, weighting, memory_limit
        As for :class:`vdtex.Model`.
    build : bool
        Build before returning.
    """
    dep = set(dependent)
    note = None
    depths: list[float] = []
    if isinstance(mesh, Surface):
        surface = mesh
        if dep and dependent_layers == "auto":
            depths = auto_layers(surface, [records[i] for i in sorted(dep)], supersample=supersample).depths
    else:
        if layers == "auto" or (dep and dependent_layers == "auto"):
            base = Surface.from_obj(mesh, layers=0)
            n = 8 if hemisphere == "auto" else int(hemisphere)
            choice = auto_layers(
                base,
                records,
                supersample=supersample,
                lod_bias=lod_bias,
                hemisphere=n,
                dependent=bool(dep),
                memory_limit=memory_limit,
            )
            depths = [choice.depths[i] for i in sorted(dep)]
            if layers == "auto":
                layers, note = choice.layers, choice.reason
        surface = Surface.from_obj(mesh, layers=int(layers))
    top: int | None
    if dependent_layers == "auto":
        top = dependent_layers_for(depths) if dep else None
        if top is not None:
            top = min(top, surface.layers)
            note = (note + "; " if note else "") + (
                f"hemisphere arrays up to layer {top}, {DEPENDENT_LAYERS_BELOW_DEPTH} below the shallowest "
                f"view-dependent photo's depth {min(depths):.2f}"
            )
    else:
        top = None if dependent_layers is None else int(dependent_layers)
    kwargs: dict[str, Any] = {
        "hemisphere": hemisphere,
        "supersample": supersample,
        "texels_per_cell": texels_per_cell,
        "lod_bias": lod_bias,
        "dependent_strength": dependent_strength,
        "weighting": weighting,
        "dependent_layers": top,
        "memory_limit": memory_limit,
    }
    model = Model(surface, **kwargs)
    model.layers_note = note
    model.add_records(records, dependent=dep, kind=kind, progress=progress)
    if build:
        model.build(progress=progress)
    return model


__all__ = ["DEPENDENT_LAYERS_BELOW_DEPTH", "capture_model", "dependent_layers_for"]
