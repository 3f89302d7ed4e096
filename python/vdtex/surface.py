"""Surfaces: a mesh's layer-0 quad cells and the hierarchy of cells over them (DESIGN.md §2).

Quads are layer-0 cells as they are; in a mesh with any other polygon, every face (quads too,
so the cells stay conforming) is split into one quad per corner: corner, edge midpoint, face
centroid, edge midpoint. Layer k splits each layer-0 cell into 2^k × 2^k cells; the cell at
(c, i, j) has the key ``c·4^k + morton(i, j)``, which is also its index in every per-layer array.
"""

from __future__ import annotations

import os
import warnings
from typing import Any

import numpy as np
import numpy.typing as npt

from . import _vdtex
from .arrays import core_array
from .errors import InputError, InputTypeError, MeshError, MeshWarning, integer

F32 = npt.NDArray[np.float32]
I64 = npt.NDArray[np.int64]

DEFAULT_LAYERS = 4


def _polygons(faces: Any, source: str) -> tuple[I64, I64]:
    """Faces as (m, k) integers or a sequence of index sequences → CSR (offsets, indices)."""
    if isinstance(faces, np.ndarray) and faces.ndim == 2:
        a = faces
        if not np.issubdtype(a.dtype, np.integer):
            raise InputTypeError(f"{source}: faces must be an integer array, got dtype {a.dtype}")
        if a.shape[1] < 3:
            raise InputError(f"{source}: faces must have shape (m, 3) or (m, 4), got {a.shape}")
        idx = a.astype(np.int64, copy=False).reshape(-1)
        off = np.arange(0, idx.size + 1, a.shape[1], dtype=np.int64)
    else:
        polys = [np.asarray(f) for f in faces]
        for f, p in enumerate(polys):
            if p.ndim != 1 or (p.size and not np.issubdtype(p.dtype, np.integer)):
                raise InputTypeError(f"{source}: face {f} must be a sequence of integer indices, got {p.tolist()!r}")
            if p.size < 3:
                raise MeshError(f"{source}: face {f} has {p.size} vertices {p.tolist()}; a face needs at least 3")
        off = np.zeros(len(polys) + 1, np.int64)
        off[1:] = np.cumsum([p.size for p in polys])
        idx = np.concatenate(polys).astype(np.int64) if polys else np.zeros(0, np.int64)
    if idx.size and idx.min() < 0:
        f = int(np.searchsorted(off, int(np.argmax(idx < 0)), side="right")) - 1
        raise MeshError(f"{source}: face {f} refers to vertex {int(idx.min())}; indices must be ≥ 0")
    return off, idx


def _emit(inner: _vdtex.Surface, source: str) -> None:
    for w in inner.warnings(source):
        warnings.warn(w, MeshWarning, stacklevel=3)


class Surface:
    """The cells of a mesh, layers 0..``layers``.

    Parameters
    ----------
    vertices : (n, 3) float, or an object with ``.vertices`` and ``.faces`` (a trimesh.Trimesh)
        Vertex positions.
    faces : (m, 3) or (m, 4) int, or a sequence of index sequences (polygons of any size)
        Faces, counter-clockwise seen from outside. Omit when ``vertices`` is a mesh object.
    layers : int
        Highest layer L (0–12). Layer k has ``num_base_cells · 4^k`` cells.

    Raises
    ------
    MeshError
        Out-of-range indices, faces with fewer than 3 distinct vertices, NaN/inf positions.

    Warns
    -----
    MeshWarning
        Zero-area faces were dropped; edges shared by more than two faces became boundaries.
    """

    __slots__ = ("_inner", "source")

    def __init__(self, vertices: Any, faces: Any = None, *, layers: int = DEFAULT_LAYERS) -> None:
        source = "faces array"
        if faces is None:
            if not (hasattr(vertices, "vertices") and hasattr(vertices, "faces")):
                raise InputTypeError("Surface(vertices, faces): pass faces, or a mesh object with .vertices and .faces")
            source = f"{type(vertices).__name__} mesh"
            vertices, faces = vertices.vertices, vertices.faces
        v = core_array(vertices, np.float64)
        if v.ndim != 2 or v.shape[1] != 3:
            raise InputError(f"vertices must have shape (n, 3), got {v.shape}")
        off, idx = _polygons(faces, source)
        self._inner = _vdtex.Surface(v, off, idx, _layers(layers), source)
        self.source = source
        _emit(self._inner, source)

    @classmethod
    def from_obj(cls, path: str | os.PathLike[str], *, layers: int = DEFAULT_LAYERS) -> Surface:
        """Load a Wavefront OBJ (polygons of any size; groups are welded where they share vertices).

        Raises
        ------
        FileNotFoundError
            If the file does not exist.
        MeshError
            For parse errors (the message names the line) and invalid faces.
        """
        s = cls.__new__(cls)
        s.source = os.fspath(path)
        s._inner = _vdtex.Surface.from_obj(s.source, _layers(layers))
        _emit(s._inner, s.source)
        return s

    @property
    def layers(self) -> int:
        """Highest layer L."""
        return self._inner.layers

    @property
    def num_base_cells(self) -> int:
        """Number of layer-0 cells."""
        return self._inner.num_base_cells

    def num_cells(self, k: int) -> int:
        """Number of cells at layer k: ``num_base_cells · 4^k``."""
        return self._inner.num_cells(k)

    def cell_centers(self, k: int) -> F32:
        """(num_cells(k), 3) float32 surface point at each layer-k cell's (u, v) centre, by key."""
        return self._inner.cell_centers(k)

    def cell_normals(self, k: int) -> F32:
        """(num_cells(k), 3) float32 unit normal at each layer-k cell's centre, by key."""
        return self._inner.cell_normals(k)

    def id_mesh(self, k: int) -> tuple[F32, I64]:
        """One quad per layer-k cell (the report's Figure 1).

        Returns
        -------
        vertices : (4·num_cells(k), 3) float32
        quads : (num_cells(k), 4) int64
            Quad q is cell key q; its corners are (u, v) = (0,0), (1,0), (1,1), (0,1) of the cell.
        """
        return self._inner.id_mesh(k)

    @property
    def positions(self) -> F32:
        """(n, 3) float32 cell-mesh vertices: the input vertices, edge midpoints, face centroids."""
        return self._inner.positions

    @property
    def cells(self) -> I64:
        """(num_base_cells, 4) int64 corners P00, P10, P11, P01 of each layer-0 cell."""
        return self._inner.cells

    def adjacency(self) -> tuple[I64, npt.NDArray[np.int8], npt.NDArray[np.bool_]]:
        """Neighbours across each layer-0 cell edge.

        Edge e runs from corner e to corner e+1 (e0: v = 0, e1: u = 1, e2: v = 1, e3: u = 0).

        Returns
        -------
        neighbour : (N, 4) int64
            Cell across each edge, −1 on boundaries and non-manifold edges.
        neighbour_edge : (N, 4) int8
            That cell's edge index, −1 on boundaries.
        same_direction : (N, 4) bool
            True where both cells run along the edge the same way (charts of opposite orientation).
        """
        return self._inner.adjacency()

    def corner_valence(self) -> tuple[npt.NDArray[np.int32], npt.NDArray[np.bool_]]:
        """Per layer-0 cell corner: (valence (N, 4) int32, on_boundary (N, 4) bool).

        Valence ≠ 4 marks an irregular corner, where reconstruction normalises its weights.
        """
        return self._inner.corner_valence()

    def evaluate(self, cells: npt.ArrayLike, uv: npt.ArrayLike) -> tuple[F32, F32, F32]:
        """Surface points and frames at (cell, u, v).

        Parameters
        ----------
        cells : (n,) int
            Layer-0 cell indices.
        uv : (n, 2) float
            Parameters in [0, 1]² (clamped).

        Returns
        -------
        points, normals, tangents : (n, 3) float32
            Tangent is ∂P/∂u made orthogonal to the normal.
        """
        c = core_array(np.reshape(cells, -1), np.int64)
        q = _uv(uv)
        out = self._inner.evaluate(c, q)
        return out[:, 0], out[:, 1], out[:, 2]

    def cell_keys(self, k: int, cells: npt.ArrayLike, uv: npt.ArrayLike) -> I64:
        """(n,) int64 layer-k keys of the points (cell, u, v); u = 1 and v = 1 belong to the last cell."""
        c = core_array(np.reshape(cells, -1), np.int64)
        return self._inner.cell_keys(k, c, _uv(uv))

    def __repr__(self) -> str:
        return f"Surface({self.num_base_cells} base cells, layers 0..{self.layers}, from {self.source})"


def _uv(uv: npt.ArrayLike) -> npt.NDArray[np.float32]:
    """(n, 2) float32 parameters; finite, since a NaN cannot be clamped into [0, 1]²."""
    q = core_array(np.reshape(uv, (-1, 2)), np.float32) if np.size(uv) else np.zeros((0, 2), np.float32)
    bad = ~np.isfinite(q).all(axis=1)
    if bad.any():
        i = int(np.argmax(bad))
        raise InputError(f"uv must be finite (it is clamped to [0, 1]²), got {q[i].tolist()} at row {i}")
    return q


def _layers(layers: int) -> int:
    if isinstance(layers, bool) or not isinstance(layers, (int, np.integer)):
        raise InputTypeError(f"layers must be an int, got {type(layers).__name__}")
    return integer(layers, "layers", 0, 12)


__all__ = ["Surface"]
