"""Views: an image of the surface with its camera, rasterised once into a per-view cache.

The cache holds every covered id pixel sorted by its finest-layer cell key, with the image pixel
under it, so colours at any layer (and after the image is repainted) come without rasterising
again. The view's **depth** d is the layer whose cells each cover about one image pixel:
with N_k the image pixels per visible layer-k cell, ``d = k + log4(N_k)`` at the first layer
where N_k < 1, clamped to [0, L] — the exact form of the report's linear approximation.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from . import _vdtex
from .camera import Camera
from .errors import InputError, integer
from .gpu import ensure_runtime_dir
from .image import to_view_rgba
from .surface import Surface

Kind = Literal["independent", "dependent", "both"]


class View:
    """An image of ``surface`` seen by ``camera``.

    Parameters
    ----------
    surface : Surface
    image : (H, W, 3) or (H, W, 4) uint8, uint16 or float32
        Colours; a fourth channel is the mask (alpha). Must match ``camera.size``.
    camera : Camera
    kind : {"independent", "dependent"}
        Whether the view feeds the view-independent or the view-dependent pyramid.
    mask : (H, W) bool, uint8, uint16 or float32, optional
        Overrides the image's alpha.
    supersample : int
        Id pixels per image pixel along each axis (1–4; the report uses 2).
    """

    __slots__ = ("_inner", "camera", "surface")

    def __init__(
        self,
        surface: Surface,
        image: npt.ArrayLike,
        camera: Camera,
        *,
        kind: Kind = "independent",
        mask: npt.ArrayLike | None = None,
        supersample: int = 2,
    ) -> None:
        if kind not in ("independent", "dependent", "both"):
            raise InputError(f'kind must be "independent", "dependent" or "both", got {kind!r}')
        rgba = self._checked(image, mask, camera)
        supersample = integer(supersample, "supersample", 1, 4)
        self.surface = surface
        self.camera = camera
        ensure_runtime_dir()
        self._inner = _vdtex.View(surface._inner, camera._inner, rgba, kind, int(supersample))

    @classmethod
    def _from_summary(
        cls, surface: Surface, camera: Camera, kind: str, supersample: int, summary: bytes, record: Any
    ) -> View:
        """A released view made from a worker's summary of ``record``'s photo
        (:mod:`vdtex.distributed`), read again from its file when a build needs it."""
        v = cls.__new__(cls)
        v.surface, v.camera = surface, camera
        v._inner = _vdtex.View.from_summary(
            surface._inner, camera._inner, kind, supersample, summary, reader(record), str(record.image_path)
        )
        return v

    @staticmethod
    def _checked(
        image: npt.ArrayLike, mask: npt.ArrayLike | None, camera: Camera
    ) -> npt.NDArray[np.uint8] | npt.NDArray[np.float32]:
        rgba = to_view_rgba(image, mask)
        w, h = camera.size
        if rgba.shape[:2] != (h, w):
            raise InputError(
                f"image is {rgba.shape[1]}×{rgba.shape[0]} but the camera is {w}×{h}; expected the camera's size"
            )
        return rgba

    @property
    def kind(self) -> Kind:
        """``"independent"`` or ``"dependent"``."""
        return self._inner.kind  # type: ignore[return-value]

    @property
    def supersample(self) -> int:
        """Id pixels per image pixel along each axis (1–4) the view was rasterised at."""
        return self._inner.supersample

    @property
    def depth(self) -> float:
        """The layer d ∈ [0, L] whose cells each cover one image pixel."""
        return self._inner.depth

    @property
    def bracketing_layers(self) -> tuple[int, int]:
        """(⌊d⌋, ⌊d⌋ + 1) kept within 0..L; the view adds 1 − f to the first and f to the second."""
        return self._inner.bracketing_layers

    @property
    def num_samples(self) -> int:
        """Covered id pixels in the cache."""
        return self._inner.num_samples

    @property
    def keeps_raster(self) -> bool:
        """Whether the view keeps its id pixels and image. A model's ``add_view(...,
        keep_raster=False)`` and ``add_records`` release them: builds rasterise the view again,
        its image from its photo on disk or kept by itself (DESIGN.md §3, "Streaming photos")."""
        return self._inner.keeps_raster

    @property
    def nbytes(self) -> int:
        """Bytes the view holds: its id pixels and image, or what a released view keeps."""
        return self._inner.nbytes

    @property
    def image(self) -> npt.NDArray[np.float32]:
        """(H, W, 4) float32 RGBA in [0, 1] (a copy of what the view holds; a released view's
        photo is decoded again). Setting it (painting) recomputes the cell colours from the cache
        without rasterising again (a released view: at the next build); the mask comes from the
        new image's alpha."""
        return self._inner.image

    @image.setter
    def image(self, image: npt.ArrayLike) -> None:
        self._inner.set_image(self._checked(image, None, self.camera))

    def cell_colors(self, k: int) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float32], npt.NDArray[np.float32]]:
        """Colours of the cells this view sees at layer k.

        Returns
        -------
        cell_keys : (m,) int64
            Layer-k keys, ascending.
        rgb : (m, 3) float32
            Σ α·rgb / Σ α over the cell's id pixels (0 where Σ α = 0).
        mask : (m,) float32
            Mean α of the cell's id pixels: how much of the cell the view sees inside its mask.
        """
        return self._inner.cell_colors(integer(k, "k (layer)", 0, 64))

    def __repr__(self) -> str:
        w, h = self.camera.size
        return f"View({self.kind}, {w}×{h}, depth {self.depth:.2f}, layers {self.bracketing_layers})"


__all__ = ["View"]


def reader(record: Any) -> Callable[[], np.ndarray]:
    """The array a record's (:class:`vdtex.io.ViewRecord`) view is made from, decoded again: a
    released view's source."""
    return lambda: View._checked(record.image, None, record.camera)
