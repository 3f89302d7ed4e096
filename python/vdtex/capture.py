"""From a calibrated capture to a built model, with the settings chosen from the data where asked
(``layers="auto"``, ``dependent_layers="auto"``): what ``vdtex build``, ``vdtex eval`` and
:func:`vdtex.eval.evaluate` share."""

from __future__ import annotations

import os
from collections.abc import Collection, Sequence
from typing import TYPE_CHECKING, Any, Literal, Union

from . import _vdtex
from .layers import DEPENDENT_LAYERS_BELOW_DEPTH, auto_layers
from .model import Model
from .progress import ProgressCallback, progress_callback
from .settings import Settings, settings_of
from .surface import Surface

if TYPE_CHECKING:
    from .io import ViewRecord

Layers = Union[int, Literal["auto"]]

#: ``supersample="auto"`` gives a capture's largest photo about this many id pixels.
AUTO_ID_PIXELS = 2_500_000


def auto_supersample(records: Sequence[ViewRecord]) -> int:
    """``supersample="auto"``: the most id pixels per photo pixel (2–4 along each axis) that keep
    the capture's largest photo within :data:`AUTO_ID_PIXELS` id pixels (about 20 MB of cache).

    A cell's colour from a photo averages the id pixels that land in it, so finer id pixels split
    each photo pixel among the cells it covers more exactly; on small photos that is worth the
    memory (held-out scores in benches/README.md, "Captures")."""
    pixels = max((r.camera.size[0] * r.camera.size[1] for r in records), default=1)
    return int(min(4, max(2, int((AUTO_ID_PIXELS / pixels) ** 0.5))))


def capture_model(
    records: Sequence[ViewRecord],
    mesh: str | os.PathLike[str] | Surface,
    settings: Settings | None = None,
    *,
    layers: Layers = "auto",
    dependent: Collection[int] = (),
    kind: Literal["both", "dependent"] = "both",
    progress: ProgressCallback | bool | None = None,
    build: bool = True,
    keep_raster: bool = False,
    client: Any = None,
    **overrides: Any,
) -> Model:
    """A model of the photos ``records`` on ``mesh``, built.

    Parameters
    ----------
    records : sequence of ViewRecord
        The photos, the next decoded while one is rasterised (two in memory at most).
    mesh : str, PathLike or Surface
        An OBJ file, read with ``layers``, or a surface (its own layers are used).
    settings : Settings, optional
        Default :meth:`Settings.capture`: as ``Settings()`` but with the hemisphere's n,
        ``supersample`` and ``dependent_layers`` "auto" (below), the photos' exposure
        corrected (``exposure="auto"``) and occluders in them rejected (``outliers="reject"``).
    layers : int or "auto"
        Highest layer L; "auto": :func:`vdtex.auto_layers` from the cameras (the reason is kept
        in :attr:`Model.layers_note`).
    dependent : collection of int
        Indices into ``records`` of the view-dependent photos (``kind``, ``extreme_points="auto"``).
    kind : {"both", "dependent"}
        What the view-dependent photos are; "both" also feeds them into the independent base coat.
    progress : callable(stage, done, total), True for bars on stderr, or None
        See :mod:`vdtex.progress`.
    build : bool
        Build before returning.
    keep_raster : bool
        See :meth:`Model.add_records`: False (default), the photos keep neither id pixels nor
        images, and each build decodes and rasterises them again one at a time.
    client : distributed.Client, optional
        Add and build on a Dask cluster (:mod:`vdtex.distributed`): the workers read and
        rasterise the photos from the records' paths, none of their pixels reach this process.
    **overrides
        Fields of :class:`vdtex.Settings` to change. ``supersample="auto"``:
        :func:`auto_supersample` from the photos' size; ``dependent_layers="auto"``:
        :data:`vdtex.layers.DEPENDENT_LAYERS_BELOW_DEPTH` layers below the shallowest
        view-dependent photo's depth (None: L).
    """
    s = settings_of(settings, overrides, base=Settings.capture())
    dep = set(dependent)
    if s.supersample == "auto":
        s = s.replace(supersample=auto_supersample(records))
    auto_top = s.dependent_layers == "auto" and bool(dep)
    if s.dependent_layers == "auto":
        s = s.replace(dependent_layers=None)
    note = None
    if isinstance(mesh, Surface):
        surface: Surface | None = mesh
    else:
        surface = None if layers == "auto" else Surface.from_obj(mesh, layers=int(layers))
    if surface is None or auto_top:
        choice = auto_layers(
            surface if surface is not None else Surface.from_obj(mesh, layers=0),  # type: ignore[arg-type]
            records,
            s,
            dependent=bool(dep),
            keep_raster=keep_raster,
        )
        if surface is None:
            surface = Surface.from_obj(mesh, layers=choice.layers)  # type: ignore[arg-type]
            note = choice.reason
        if auto_top:
            depths = [choice.depths[i] for i in sorted(dep)]
            # The rule for the view-dependent photos, and no higher than memory allows.
            top = min(surface.layers, choice.dependent_layers, _vdtex.auto_dependent_layers(depths))
            s = s.replace(dependent_layers=top)
            note = (note + "; " if note else "") + (
                f"hemisphere arrays up to layer {top}, {DEPENDENT_LAYERS_BELOW_DEPTH} below the shallowest "
                f"view-dependent photo's depth {min(depths):.2f}"
            )
    model = Model(surface, s)
    model.layers_note = note
    bars = progress_callback(progress)
    model.add_records(records, dependent=dep, kind=kind, progress=bars, keep_raster=keep_raster, client=client)
    if build:
        model.build(progress=bars, client=client)
    return model


__all__ = ["AUTO_ID_PIXELS", "auto_supersample", "capture_model"]
