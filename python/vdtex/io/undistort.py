"""Lens distortion of COLMAP's perspective camera models, and undistortion of images in numpy.

Three models are supported, with COLMAP's formulas (https://colmap.github.io/cameras.html,
``src/colmap/sensor/models.h``). A point ``(x, y)`` in normalised camera coordinates (``x = X/Z``,
``y = Y/Z``, OpenCV axes) with ``r² = x² + y²`` is moved to

* ``SIMPLE_RADIAL`` (k): ``(x, y) · (1 + k r²)``;
* ``RADIAL`` (k1, k2): ``(x, y) · (1 + k1 r² + k2 r⁴)``;
* ``OPENCV`` (k1, k2, p1, p2): the ``RADIAL`` term plus the tangential one,
  ``x += 2 p1 x y + p2 (r² + 2 x²)``, ``y += 2 p2 x y + p1 (r² + 2 y²)``,

and then to pixels by the pinhole intrinsics, ``u = fx·x + cx``, ``v = fy·y + cy`` (top-left pixel
centre at (0.5, 0.5), as in :class:`vdtex.Camera` and COLMAP).

:func:`undistort_image` resamples a photo to the *pinhole* camera with the same K and size: for each
output pixel centre the distortion gives the source position, sampled bilinearly (clamped at the
border). Output pixels whose source lies outside the photo, or beyond the radius where the lens
model folds back on itself, get colour 0 and alpha 0. A mask (or the photo's own alpha channel) is
resampled with the same map by *nearest neighbour*, so a binary mask stays binary. The maps are
computed once per (K, size, distortion) and cached (the last 4; 13 bytes a pixel).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from ..errors import InputError, InputTypeError

__all__ = ["SUPPORTED_MODELS", "Distortion", "undistort_image"]

#: Distortion models :class:`Distortion` accepts, with the names of their coefficients.
SUPPORTED_MODELS: dict[str, tuple[str, ...]] = {
    "SIMPLE_RADIAL": ("k",),
    "RADIAL": ("k1", "k2"),
    "OPENCV": ("k1", "k2", "p1", "p2"),
}

ArrayF = npt.NDArray[np.float64]


@dataclass(frozen=True)
class Distortion:
    """Lens distortion of one of COLMAP's perspective models (hashable, comparable).

    Parameters
    ----------
    model : str
        ``"SIMPLE_RADIAL"``, ``"RADIAL"`` or ``"OPENCV"``.
    coeffs : tuple of float
        The model's distortion coefficients in COLMAP's order (the parameters after the
        focal length and principal point): ``(k,)``, ``(k1, k2)`` or ``(k1, k2, p1, p2)``.

    Raises
    ------
    ValueError
        For another model, the wrong number of coefficients or non-finite ones.
    """

    model: str
    coeffs: tuple[float, ...]

    def __post_init__(self) -> None:
        names = SUPPORTED_MODELS.get(self.model)
        if names is None:
            raise InputError(
                f"distortion model {self.model!r} is not supported; supported: {', '.join(SUPPORTED_MODELS)}"
            )
        coeffs = tuple(float(c) for c in self.coeffs)
        if len(coeffs) != len(names):
            raise InputError(
                f"{self.model} has {len(names)} distortion coefficient(s) ({', '.join(names)}), got {len(coeffs)}"
            )
        if not all(math.isfinite(c) for c in coeffs):
            raise InputError(f"{self.model} distortion coefficients must be finite, got {coeffs}")
        object.__setattr__(self, "coeffs", coeffs)

    @property
    def is_identity(self) -> bool:
        """True when every coefficient is zero (the lens is a pinhole)."""
        return not any(self.coeffs)

    def _opencv(self) -> tuple[float, float, float, float]:
        """(k1, k2, p1, p2) of the equivalent OPENCV model."""
        c = self.coeffs + (0.0,) * (4 - len(self.coeffs))
        return c[0], c[1], c[2], c[3]

    def distort(self, xy: npt.ArrayLike) -> ArrayF:
        """Distort normalised camera coordinates.

        Parameters
        ----------
        xy : (..., 2) float
            Undistorted ``(X/Z, Y/Z)``.

        Returns
        -------
        (..., 2) float64
            The distorted normalised coordinates.
        """
        p = np.asarray(xy, np.float64)
        if p.shape[-1:] != (2,):
            raise InputError(f"xy must have shape (..., 2), got {p.shape}")
        xd, yd = _distort(p[..., 0], p[..., 1], *self._opencv())
        return np.stack([xd, yd], axis=-1)

    def distort_pixels(self, K: npt.ArrayLike, pixels: npt.ArrayLike) -> ArrayF:
        """Map pixels of the pinhole camera ``K`` to pixels of the distorted photo.

        Parameters
        ----------
        K : (3, 3) float
            ``[[fx, 0, cx], [0, fy, cy], [0, 0, 1]]`` (skew must be zero).
        pixels : (..., 2) float
            Pixel coordinates ``(u, v)`` of the pinhole (undistorted) image, top-left pixel
            centre at (0.5, 0.5): e.g. what :meth:`vdtex.Camera.project` gives.

        Returns
        -------
        (..., 2) float64
            Where the same ray meets the distorted photo, in the same pixel convention.
        """
        fx, fy, cx, cy = _pinhole(K)
        p = np.asarray(pixels, np.float64)
        if p.shape[-1:] != (2,):
            raise InputError(f"pixels must have shape (..., 2), got {p.shape}")
        xd, yd = _distort((p[..., 0] - cx) / fx, (p[..., 1] - cy) / fy, *self._opencv())
        return np.stack([fx * xd + cx, fy * yd + cy], axis=-1)

    def __repr__(self) -> str:
        names = SUPPORTED_MODELS[self.model]
        return f"Distortion({self.model}, {', '.join(f'{n}={c:.6g}' for n, c in zip(names, self.coeffs))})"


def undistort_image(
    image: npt.ArrayLike,
    K: npt.ArrayLike,
    distortion: Distortion,
    mask: npt.ArrayLike | None = None,
) -> npt.NDArray[np.uint8] | npt.NDArray[np.uint16] | npt.NDArray[np.float32]:
    """Resample a distorted photo to the pinhole camera with the same ``K`` and size.

    Parameters
    ----------
    image : (H, W, 3) or (H, W, 4) uint8, uint16 or float32
        The photo as taken (distorted). A fourth channel is its mask (alpha).
    K : (3, 3) float
        Pinhole intrinsics of the photo, zero skew.
    distortion : Distortion
        The lens distortion of the photo.
    mask : (H, W) bool or the image's dtype, optional
        Replaces the photo's alpha channel (0 = background); resampled by nearest neighbour.

    Returns
    -------
    (H, W, 4) array of the image's dtype (bool masks become 0 / max)
        Colours sampled bilinearly; alpha is the nearest mask value (or the dtype's maximum,
        1.0 for floats, without a mask) where the source lies inside the photo, and 0 with
        colour 0 elsewhere.

    Raises
    ------
    ValueError
        For wrong shapes, or a K with skew or a non-positive focal length.
    TypeError
        For an image dtype other than uint8, uint16 and float32, or a mask of another dtype
        than bool and the image's.
    """
    a = np.asarray(image)
    if a.ndim != 3 or a.shape[2] not in (3, 4):
        raise InputError(f"image must have shape (H, W, 3) or (H, W, 4), got {a.shape}")
    if a.dtype not in (np.uint8, np.uint16, np.float32):
        raise InputTypeError(f"image must be uint8, uint16 or float32, got {a.dtype}")
    height, width = a.shape[:2]
    k = np.asarray(K, np.float64)
    _pinhole(k)
    alpha_src: np.ndarray | None = a[..., 3] if a.shape[2] == 4 else None
    if mask is not None:
        alpha_src = np.asarray(mask)
        if alpha_src.shape != (height, width):
            raise InputError(f"mask must have shape {(height, width)} to match the image, got {alpha_src.shape}")
        if alpha_src.dtype not in (np.bool_, a.dtype):
            raise InputTypeError(f"mask must be bool or {a.dtype} like the image, got {alpha_src.dtype}")
    m = _map(tuple(float(v) for v in k.ravel()), (width, height), distortion)
    full = 1.0 if a.dtype == np.float32 else float(np.iinfo(a.dtype).max)
    src = np.ascontiguousarray(a).reshape(height * width, a.shape[2])
    alpha_flat = None if alpha_src is None else np.ascontiguousarray(alpha_src).reshape(-1)
    out = np.empty((height * width, 4), a.dtype)
    dx, dy = (1 if width > 1 else 0), (width if height > 1 else 0)
    for start in range(0, height * width, _CHUNK):  # in chunks that stay in the CPU caches
        end = min(start + _CHUNK, height * width)
        i = m.tap[start:end]
        wx, wy = m.wx[start:end, None], m.wy[start:end, None]
        c00, c01 = src[i, :3].astype(np.float32), src[i + dx, :3].astype(np.float32)
        c10, c11 = src[i + dy, :3].astype(np.float32), src[i + (dy + dx), :3].astype(np.float32)
        top = c00 + (c01 - c00) * wx
        colour = top + (c10 + (c11 - c10) * wx - top) * wy
        block = out[start:end]
        block[:, :3] = colour if a.dtype == np.float32 else np.clip(np.rint(colour), 0, full)
        if alpha_flat is None:
            block[:, 3] = full
        else:
            nearest = i + dx * (m.wx[start:end] >= 0.5) + dy * (m.wy[start:end] >= 0.5)
            alpha = alpha_flat[nearest]
            block[:, 3] = alpha * full if alpha.dtype == np.bool_ else alpha
        block[~m.inside[start:end]] = 0
    return out.reshape(height, width, 4)


_CHUNK = 1 << 15  # output pixels per block of the map and of the resampling


class _Map(NamedTuple):
    """Bilinear taps of every output pixel (row-major, flat): the flat source index ``tap`` of the
    top-left tap (the others are +1 column and +1 row) and the weights of the right and bottom
    taps; ``inside`` is False where the source is outside the photo or past the lens fold."""

    tap: npt.NDArray[np.int32]
    wx: npt.NDArray[np.float32]
    wy: npt.NDArray[np.float32]
    inside: npt.NDArray[np.bool_]


@functools.lru_cache(maxsize=4)
def _map(k: tuple[float, ...], size: tuple[int, int], distortion: Distortion) -> _Map:
    """The undistortion map of a (K, size, distortion); cached, arrays read-only (13 bytes a pixel)."""
    fx, fy, cx, cy = k[0], k[4], k[2], k[5]
    width, height = size
    if width * height >= 2**31:
        raise InputError(f"image of {width}x{height} pixels is too large to undistort")
    k1, k2, p1, p2 = distortion._opencv()
    u = (np.arange(width, dtype=np.float64) + 0.5 - cx) / fx
    v = (np.arange(height, dtype=np.float64) + 0.5 - cy) / fy
    tap = np.empty(width * height, np.int32)
    wx = np.empty(width * height, np.float32)
    wy = np.empty(width * height, np.float32)
    inside = np.empty(width * height, np.bool_)
    rows = max(1, _CHUNK // width)
    for r0 in range(0, height, rows):
        r1 = min(r0 + rows, height)
        x, y = np.broadcast_arrays(u[None, :], v[r0:r1, None])
        with np.errstate(invalid="ignore", over="ignore"):
            xd, yd = _distort(x, y, k1, k2, p1, p2)
            su, sv = fx * xd + cx, fy * yd + cy  # source pixel coordinates (pixel-centre convention)
            ok = (su >= 0) & (su <= width) & (sv >= 0) & (sv <= height)
        ok &= _unfolded(x, y, k1, k2, p1, p2)
        # Array-index coordinates of the source, clamped at the border; the top-left tap is
        # kept one pixel from the last column / row so that its neighbours exist.
        ix = np.clip(np.where(ok, su, 0.5) - 0.5, 0, width - 1)
        iy = np.clip(np.where(ok, sv, 0.5) - 0.5, 0, height - 1)
        x0 = np.minimum(ix.astype(np.int32), max(width - 2, 0))
        y0 = np.minimum(iy.astype(np.int32), max(height - 2, 0))
        block = slice(r0 * width, r1 * width)
        tap[block] = (y0 * width + x0).ravel()
        wx[block] = (ix - x0).ravel() if width > 1 else 0.0
        wy[block] = (iy - y0).ravel() if height > 1 else 0.0
        inside[block] = ok.ravel()
    for arr in (tap, wx, wy, inside):
        arr.flags.writeable = False
    return _Map(tap, wx, wy, inside)


def _distort(x: ArrayF, y: ArrayF, k1: float, k2: float, p1: float, p2: float) -> tuple[ArrayF, ArrayF]:
    """COLMAP's OPENCV distortion (RADIAL and SIMPLE_RADIAL are special cases)."""
    x2, y2, xy = x * x, y * y, x * y
    r2 = x2 + y2
    radial = k1 * r2 + k2 * r2 * r2
    xd = x + x * radial + 2 * p1 * xy + p2 * (r2 + 2 * x2)
    yd = y + y * radial + 2 * p2 * xy + p1 * (r2 + 2 * y2)
    return xd, yd


def _unfolded(x: ArrayF, y: ArrayF, k1: float, k2: float, p1: float, p2: float) -> npt.NDArray[np.bool_]:
    """Where the distortion is one-to-one: inside the first radius where ``r (1 + k1 r² + k2 r⁴)``
    stops increasing, and where the Jacobian of the full map is positive."""
    r2 = x * x + y * y
    # d/dr [r + k1 r³ + k2 r⁵] = 1 + 3 k1 s + 5 k2 s² with s = r²: its smallest positive root.
    roots = np.roots([5 * k2, 3 * k1, 1.0]) if (k1 or k2) else np.empty(0)
    limit = min((float(s.real) for s in roots if abs(s.imag) < 1e-12 and s.real > 0), default=math.inf)
    with np.errstate(invalid="ignore", over="ignore"):
        g = k1 + 2 * k2 * r2
        radial = k1 * r2 + k2 * r2 * r2
        dxdx = 1 + radial + 2 * x * x * g + 2 * p1 * y + 6 * p2 * x
        dydy = 1 + radial + 2 * y * y * g + 2 * p2 * x + 6 * p1 * y
        dxdy = 2 * x * y * g + 2 * p1 * x + 2 * p2 * y
        dydx = 2 * x * y * g + 2 * p2 * y + 2 * p1 * x
        ok: npt.NDArray[np.bool_] = (r2 < limit) & (dxdx * dydy - dxdy * dydx > 0)
    return ok


def _pinhole(K: npt.ArrayLike) -> tuple[float, float, float, float]:
    """(fx, fy, cx, cy) of a zero-skew pinhole K."""
    k = np.asarray(K, np.float64)
    if k.shape != (3, 3):
        raise InputError(f"K must have shape (3, 3), got {k.shape}")
    if k[0, 1] != 0 or k[1, 0] != 0 or k[2, 0] != 0 or k[2, 1] != 0 or k[2, 2] != 1:
        raise InputError(f"K must be [[fx, 0, cx], [0, fy, cy], [0, 0, 1]], got {k.tolist()}")
    if not (k[0, 0] > 0 and k[1, 1] > 0):
        raise InputError(f"K must have positive focal lengths, got fx = {k[0, 0]}, fy = {k[1, 1]}")
    return float(k[0, 0]), float(k[1, 1]), float(k[0, 2]), float(k[1, 2])
