"""Pinhole cameras in the OpenCV/COLMAP convention.

World → camera is ``x_cam = R @ X + t``; camera axes are x right, y down, z forward; pixel
``(u, v) = (fx·x/z + s·y/z + cx, fy·y/z + cy)`` with the top-left pixel's centre at (0.5, 0.5).
Look-at cameras and NeRF's OpenGL camera-to-world matrices are converted here, at the edge.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from . import _vdtex
from .arrays import core_array
from .errors import CameraError, InputError

ArrayF = npt.NDArray[np.float64]


# The largest image side: 2²⁰ pixels (the core's pixel indices and tiles stay well within range).
MAX_SIZE = 1 << 20


def _size(size: Sequence[int], error: type[Exception] = CameraError) -> tuple[int, int]:
    if len(size) != 2:
        raise InputError(f"size must be (width, height), got {size!r}")
    w, h = (int(s) for s in size)
    if not (0 < w <= MAX_SIZE and 0 < h <= MAX_SIZE) or w != size[0] or h != size[1]:
        raise error(f"size must be two integers in 1..={MAX_SIZE} (width, height), got {tuple(size)!r}")
    return w, h


class Camera:
    """A pinhole camera: intrinsics ``K``, pose ``R``, ``t`` (world → camera) and image size.

    Parameters
    ----------
    K : (3, 3) float
        ``[[fx, s, cx], [0, fy, cy], [0, 0, 1]]`` in pixels, fx, fy > 0.
    R : (3, 3) float
        World → camera rotation (orthonormal, determinant +1).
    t : (3,) float
        World → camera translation; the camera centre is ``-R.T @ t``.
    size : (int, int)
        Image (width, height) in pixels.

    Raises
    ------
    CameraError
        For a singular or malformed K, a non-orthonormal R, non-finite values or a zero size.
    """

    __slots__ = ("_inner",)

    def __init__(self, K: npt.ArrayLike, R: npt.ArrayLike, t: npt.ArrayLike, *, size: Sequence[int]) -> None:
        k, r, tt = (core_array(a, np.float64) for a in (K, R, t))
        if k.shape != (3, 3):
            raise InputError(f"K must have shape (3, 3), got {k.shape}")
        if r.shape != (3, 3):
            raise InputError(f"R must have shape (3, 3), got {r.shape}")
        if tt.shape != (3,):
            raise InputError(f"t must have shape (3,), got {tt.shape}")
        self._inner = _vdtex.Camera(k, r, tt, _size(size))

    def __reduce__(self) -> tuple[Any, tuple[Any, ...]]:
        # Records travel to a cluster's workers (vdtex.distributed).
        return (_camera, (self.K.tolist(), self.R.tolist(), self.t.tolist(), self.size))

    @classmethod
    def _wrap(cls, inner: _vdtex.Camera) -> Camera:
        c = cls.__new__(cls)
        c._inner = inner
        return c

    @classmethod
    def look_at(
        cls,
        eye: npt.ArrayLike,
        target: npt.ArrayLike = (0.0, 0.0, 0.0),
        up: npt.ArrayLike = (0.0, 1.0, 0.0),
        *,
        fov_y_deg: float = 45.0,
        size: Sequence[int] = (640, 480),
    ) -> Camera:
        """A camera at ``eye`` looking at ``target`` with ``up`` towards the top of the image.

        The principal point is the image centre and pixels are square; ``fov_y_deg`` is the
        vertical field of view in degrees (0 < fov < 180).
        """
        e, g, u = (np.asarray(a, np.float64).reshape(3) for a in (eye, target, up))
        if not 0.0 < fov_y_deg < 180.0:
            raise CameraError(f"fov_y_deg must be in (0, 180), got {fov_y_deg}")
        z = g - e
        if not np.isfinite(z).all() or np.linalg.norm(z) == 0.0:
            raise CameraError(f"eye {e.tolist()} and target {g.tolist()} must be distinct finite points")
        z /= np.linalg.norm(z)
        x = np.cross(z, u)
        if float(np.linalg.norm(x)) < 1e-9 * max(float(np.linalg.norm(u)), 1e-300):
            raise CameraError(f"up {u.tolist()} is parallel to the viewing direction; choose another up")
        x /= np.linalg.norm(x)
        y = np.cross(z, x)
        r = np.stack([x, y, z])
        w, h = _size(size)
        f = 0.5 * h / math.tan(math.radians(fov_y_deg) / 2.0)
        k = np.array([[f, 0.0, 0.5 * w], [0.0, f, 0.5 * h], [0.0, 0.0, 1.0]])
        return cls(k, r, -r @ e, size=(w, h))

    @classmethod
    def from_c2w_opengl(
        cls, c2w: npt.ArrayLike, fx: float, fy: float, cx: float, cy: float, size: Sequence[int]
    ) -> Camera:
        """From a NeRF / instant-ngp ``transform_matrix``: camera-to-world with OpenGL axes
        (x right, y up, z backwards), (4, 4) or (3, 4). Intrinsics in pixels."""
        m = np.asarray(c2w, np.float64)
        if m.shape not in ((4, 4), (3, 4)):
            raise InputError(f"c2w must have shape (4, 4) or (3, 4), got {m.shape}")
        rot_c2w = m[:3, :3] @ np.diag([1.0, -1.0, -1.0])  # OpenGL → OpenCV camera axes
        r = rot_c2w.T
        k = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
        return cls(k, r, -r @ m[:3, 3], size=size)

    @property
    def K(self) -> ArrayF:
        """(3, 3) float64 intrinsics."""
        return self._inner.K

    @property
    def R(self) -> ArrayF:
        """(3, 3) float64 world → camera rotation."""
        return self._inner.R

    @property
    def t(self) -> ArrayF:
        """(3,) float64 world → camera translation."""
        return self._inner.t

    @property
    def size(self) -> tuple[int, int]:
        """Image (width, height) in pixels."""
        return self._inner.size

    @property
    def position(self) -> ArrayF:
        """(3,) float64 camera centre in world coordinates."""
        return self._inner.position

    def resized(self, size: Sequence[int]) -> Camera:
        """The same camera for an image of ``size`` (width, height): K scaled per axis, so every
        pixel keeps seeing the same part of the scene (a downscaled photo's camera).

        Raises
        ------
        vdtex.InputError
            For a size that is not two integers in 1..=2²⁰.
        """
        return Camera._wrap(self._inner.resized(_size(size, InputError)))

    def project(self, points: npt.ArrayLike) -> tuple[ArrayF, ArrayF]:
        """Project world points.

        Parameters
        ----------
        points : (n, 3) float

        Returns
        -------
        pixels : (n, 2) float64
            Pixel coordinates, top-left pixel centre at (0.5, 0.5).
        depth : (n,) float64
            Camera-space z (positive in front of the camera).
        """
        p = core_array(points, np.float64)
        if p.ndim != 2 or p.shape[1] != 3:
            raise InputError(f"points must have shape (n, 3), got {p.shape}")
        return self._inner.project(p)

    def __repr__(self) -> str:
        k = self.K
        pos = ", ".join(f"{v:.4g}" for v in self.position)
        return f"Camera(size={self.size}, fx={k[0, 0]:.6g}, fy={k[1, 1]:.6g}, position=({pos}))"

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Camera):
            return NotImplemented
        return (
            self.size == other.size
            and np.array_equal(self.K, other.K)
            and np.array_equal(self.R, other.R)
            and np.array_equal(self.t, other.t)
        )

    __hash__ = None  # type: ignore[assignment]


def orbit(
    n: int,
    target: npt.ArrayLike = (0.0, 0.0, 0.0),
    radius: float = 3.0,
    *,
    elevation_deg: float = 20.0,
    up: npt.ArrayLike = (0.0, 1.0, 0.0),
    fov_y_deg: float = 40.0,
    size: Sequence[int] = (640, 480),
    start_deg: float = 0.0,
) -> list[Camera]:
    """``n`` cameras evenly spaced around ``target`` at ``radius``, ``elevation_deg`` above the
    plane perpendicular to ``up``, all looking at ``target``.

    Returns
    -------
    list of Camera
        Camera i at azimuth ``start_deg + 360·i/n`` degrees.
    """
    if int(n) < 1:
        raise InputError(f"an orbit needs at least 1 camera, got n={n}")
    if not (math.isfinite(radius) and radius > 0):
        raise InputError(f"radius must be a positive distance, got {radius}")
    g = np.asarray(target, np.float64).reshape(3)
    u = np.asarray(up, np.float64).reshape(3)
    u = u / np.linalg.norm(u)
    a = np.cross(u, [1.0, 0.0, 0.0] if abs(u[0]) < 0.9 else [0.0, 0.0, 1.0])
    a /= np.linalg.norm(a)
    b = np.cross(a, u)
    el = math.radians(elevation_deg)
    out = []
    for i in range(int(n)):
        az = math.radians(start_deg + 360.0 * i / int(n))
        d = math.cos(el) * (math.cos(az) * b + math.sin(az) * a) + math.sin(el) * u
        out.append(Camera.look_at(g + radius * d, g, u, fov_y_deg=fov_y_deg, size=size))
    return out


def _camera(K: ArrayF, R: ArrayF, t: ArrayF, size: tuple[int, int]) -> Camera:
    """A pickled camera back."""
    return Camera(K, R, t, size=size)
