"""Models: views blended on the surface into the intermediate data of the report (§5, §6).

Every view's cell colours go into a view-independent colour pyramid (independent views) or a
view-dependent pyramid of n×n hemisphere arrays (dependent views, limited by their extreme points
and fade curves). A view at depth d adds 1 − f of its colour to layer ⌊d⌋ and f to ⌊d⌋ + 1
(f = d − ⌊d⌋; the report's example sentence inverts this, its formula does not). Gaps are filled
top-down by flood fill (half a layer-0 cell at layer L, one cell below) and filtering from the
finer layer, then bottom-up by upsampling; only cells no view reached at any layer are unseen.

Storage is sparse: only cells that views, flood fill or filtering reached are stored; one stored
dependent cell takes ``hemisphere² · 16 + 9`` bytes (1033 bytes at the default n = 8).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from enum import IntEnum
from typing import Literal

import numpy as np
import numpy.typing as npt

from . import _vdtex
from .camera import Camera
from .surface import Surface
from .view import Kind, View

ProgressCallback = Callable[[str, int, int], None]


class Provenance(IntEnum):
    """Where a cell's value came from (``Layer.provenance``)."""

    UNSEEN = 0  #: no view reached the cell at any layer; it holds ``unseen_color``
    VIEW = 1  #: a view saw it
    FLOOD = 2  #: flood fill from neighbouring cells
    FILTERED = 3  #: area-weighted mean of its children at the next finer layer
    UPSAMPLED = 4  #: hat-reconstructed from the next coarser layer


@dataclass(frozen=True, eq=False)
class Layer:
    """One layer of a built model.

    Attributes
    ----------
    k : int
    independent : (num_cells(k), 3) float32
        View-independent colour of every cell (by key), gaps filled.
    weight : (num_cells(k),) float32
        Total view weight behind it (Σ depth share × mask where views saw the cell).
    provenance : (num_cells(k),) uint8
        :class:`Provenance` of every cell.
    dependent_cells : (m,) int64
        Keys of the cells that hold hemisphere arrays.
    dependent : (m, n, n, 4) float32
        Their arrays: ``dependent[c, a, b]`` is RGB + weight of the element centred at
        (s, t) = (−1 + (2a+1)/n, −1 + (2b+1)/n) on the hemisphere disk.
    dependent_provenance : (m,) uint8
    """

    k: int
    independent: npt.NDArray[np.float32]
    weight: npt.NDArray[np.float32]
    provenance: npt.NDArray[np.uint8]
    dependent_cells: npt.NDArray[np.int64]
    dependent: npt.NDArray[np.float32]
    dependent_provenance: npt.NDArray[np.uint8]


class _Bar:
    """A minimal progress bar on stderr (no dependency)."""

    def __init__(self) -> None:
        self.t0 = time.perf_counter()

    def __call__(self, stage: str, done: int, total: int) -> None:
        frac = done / total if total else 1.0
        bar = "#" * int(30 * frac)
        end = "\n" if stage == "done" else ""
        sys.stderr.write(f"\r{stage:<12} [{bar:<30}] {done}/{total} {time.perf_counter() - self.t0:6.1f}s{end}")
        sys.stderr.flush()


class Model:
    """Views of one surface and the pyramids built from them.

    Parameters
    ----------
    surface : Surface
    hemisphere : int
        n of the n×n hemisphere arrays (2–32).
    supersample : int
        Id pixels per image pixel along each axis for the views (1–4).
    unseen_color : (3,) float
        Colour of cells no view reached.
    """

    def __init__(
        self,
        surface: Surface,
        *,
        hemisphere: int = 8,
        supersample: int = 2,
        unseen_color: tuple[float, float, float] = (0.5, 0.5, 0.5),
    ) -> None:
        c = tuple(float(x) for x in unseen_color)
        if len(c) != 3:
            raise ValueError(f"unseen_color must be (r, g, b), got {unseen_color!r}")
        self.surface = surface
        self._inner = _vdtex.Model(surface._inner, int(hemisphere), int(supersample), c)
        self._views: dict[int, View] = {}
        self._ids: dict[int, int] = {}
        self.hemisphere = int(hemisphere)
        self.supersample = int(supersample)
        self.unseen_color = c

    def add_view(
        self,
        image: npt.ArrayLike,
        camera: Camera,
        *,
        kind: Kind = "independent",
        mask: npt.ArrayLike | None = None,
        extreme_points: Literal["auto"] | npt.ArrayLike | None = None,
        fade: Literal["linear", "smoothstep"] | npt.ArrayLike = "smoothstep",
    ) -> View:
        """Rasterise and add a view.

        Parameters
        ----------
        image : (H, W, 3|4) uint8, uint16 or float32
        camera : Camera
        kind : {"independent", "dependent"}
        mask : (H, W), optional
        extreme_points : None, "auto" or (k, 3) float, dependent views only
            Camera positions (k ≥ 3, in order around the view's own) bounding where the view is
            valid; "auto" places 8 at the angle of the nearest other dependent view; None means
            the whole visible hemisphere with fade 1.
        fade : "linear", "smoothstep" or (m, 2) float control points from (0, 0) to (1, 1)
            How the view's weight falls from its own direction (1) to its polygon's edge (0).

        Returns
        -------
        View
            Setting its ``image`` later (painting) updates this model at the next build.
        """
        if extreme_points is not None and not isinstance(extreme_points, str):
            extreme_points = np.ascontiguousarray(extreme_points, np.float64)
        if not isinstance(fade, str):
            fade = np.ascontiguousarray(fade, np.float32)
        view = View(self.surface, image, camera, kind=kind, mask=mask, supersample=self.supersample)
        vid = self._inner.add_view(view._inner, extreme_points, fade)
        self._views[vid] = view
        self._ids[id(view)] = vid
        return view

    def remove_view(self, view: View) -> None:
        """Remove a view added with :meth:`add_view`."""
        vid = self._ids.pop(id(view), None)
        if vid is None:
            raise ValueError(f"{view!r} is not a view of this model")
        self._inner.remove_view(vid)
        del self._views[vid]

    @property
    def views(self) -> list[View]:
        """The views, in the order they were added."""
        return list(self._views.values())

    def build(self, progress: ProgressCallback | bool | None = None) -> Model:
        """Build or update the pyramids (only views that changed are redone).

        Parameters
        ----------
        progress : callable(stage, done, total), True for a bar on stderr, or None
        """
        cb: ProgressCallback | None = _Bar() if progress is True else (progress or None)
        self._inner.build(cb)
        return self

    @property
    def is_built(self) -> bool:
        """Whether the last build reflects every view and image."""
        return self._inner.is_built()

    def layer(self, k: int) -> Layer:
        """Layer k of the built model (materialised: dense arrays over all num_cells(k) cells)."""
        rgb, weight, prov = self._inner.layer(k)
        keys, dep, dprov = self._inner.dependent(k)
        return Layer(k, rgb, weight, prov, keys, dep, dprov)

    def provenance_counts(self, k: int) -> dict[str, int]:
        """Cells of layer k by provenance, without materialising the layer."""
        counts = self._inner.provenance_counts(k)
        return {p.name.lower(): int(counts[p.value]) for p in Provenance}

    @property
    def nbytes(self) -> int:
        """Bytes of stored intermediate data."""
        return self._inner.nbytes()

    def __repr__(self) -> str:
        kinds = [v.kind for v in self._views.values()]
        state = "built" if self._inner.is_built() else "not built"
        return (
            f"Model({self.surface.num_base_cells} base cells, layers 0..{self.surface.layers}, "
            f"{kinds.count('independent')} independent + {kinds.count('dependent')} dependent views, {state})"
        )


__all__ = ["Layer", "Model", "Provenance"]
