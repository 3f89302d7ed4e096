"""Id rasterisation: which layer-0 cell, and where in it, every id pixel sees (DESIGN.md §3)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from . import _vdtex
from .camera import Camera
from .errors import integer
from .gpu import ensure_runtime_dir
from .surface import Surface

#: Largest tile side drawn at once; larger id buffers are drawn in tiles.
DEFAULT_MAX_TILE = 2048


@dataclass(frozen=True, eq=False)
class Raster:
    """An id buffer at ``supersample``× the camera's resolution.

    Attributes
    ----------
    cell : (H·s, W·s) int64
        Layer-0 cell seen at each id pixel centre, −1 for background.
    uv : (H·s, W·s, 2) float32
        (u, v) of that point in its cell.
    depth : (H·s, W·s) float32
        Camera-space z of that point (0 for background).
    supersample : int
        s; id pixel (x, y) has its centre at image pixel ((x + 0.5)/s, (y + 0.5)/s).
    """

    cell: npt.NDArray[np.int64]
    uv: npt.NDArray[np.float32]
    depth: npt.NDArray[np.float32]
    supersample: int

    def coverage(self) -> npt.NDArray[np.float32]:
        """(H, W) float32 fraction of each image pixel's s² id pixels that see the surface."""
        s = self.supersample
        h, w = self.cell.shape[0] // s, self.cell.shape[1] // s
        covered = (self.cell >= 0).reshape(h, s, w, s)
        out: npt.NDArray[np.float32] = covered.mean(axis=(1, 3), dtype=np.float32)
        return out

    def __repr__(self) -> str:
        h, w = self.cell.shape
        return f"Raster({w}×{h} id pixels, supersample={self.supersample}, {int((self.cell >= 0).sum())} covered)"


def rasterize(surface: Surface, camera: Camera, *, supersample: int = 2, max_tile: int = DEFAULT_MAX_TILE) -> Raster:
    """Draw the surface's cells from ``camera`` on the GPU, with a depth test.

    Parameters
    ----------
    surface : Surface
    camera : Camera
    supersample : int
        s in 1..4: the id buffer has (W·s) × (H·s) pixels.
    max_tile : int
        Largest tile side; id buffers wider or taller (or beyond the adapter's texture limit) are
        drawn in tiles and stitched, never refused.
    """
    supersample = integer(supersample, "supersample", 1, 4)
    max_tile = integer(max_tile, "max_tile", 1, 1 << 16)
    ensure_runtime_dir()
    cell, uv, depth = _vdtex.rasterize(surface._inner, camera._inner, supersample, max_tile)
    return Raster(cell, uv, depth, int(supersample))


__all__ = ["DEFAULT_MAX_TILE", "Raster", "rasterize"]
