"""Reading images and converting them to the RGBA float layout views use."""

from __future__ import annotations

import os

import numpy as np
import numpy.typing as npt

from . import _vdtex


def read_image(path: str | os.PathLike[str]) -> npt.NDArray[np.uint8] | npt.NDArray[np.uint16]:
    """Decode a PNG or JPEG file.

    Returns
    -------
    (H, W) or (H, W, C) uint8 or uint16
        Gray images are 2-D; gray+alpha, RGB and RGBA have C = 2, 3, 4. 16-bit PNGs stay uint16.

    Raises
    ------
    FileNotFoundError
        If the file does not exist.
    FormatError
        If it is not a decodable PNG or JPEG.
    """
    return _vdtex.read_image(os.fspath(path))


def save_image(path: str | os.PathLike[str], array: npt.ArrayLike) -> None:
    """Write an image as PNG, atomically (temporary file, then rename).

    Parameters
    ----------
    path : str or PathLike
        Destination; must end in ``.png``.
    array : (H, W) or (H, W, 1..4) uint8, uint16 or float
        Floats are taken as [0, 1], clipped and stored as 8-bit.
    """
    p = os.fspath(path)
    if not p.lower().endswith(".png"):
        raise ValueError(f"{p}: unsupported image extension; expected .png")
    a = np.asarray(array)
    if np.issubdtype(a.dtype, np.floating):
        if not np.isfinite(a).all():
            raise ValueError(f"{p}: the image contains NaN or infinite values")
        a = (np.clip(a, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)
    elif a.dtype == np.bool_:
        a = a.astype(np.uint8) * 255
    elif a.dtype not in (np.uint8, np.uint16):
        raise TypeError(f"{p}: images are uint8, uint16 or float, got {a.dtype}")
    _vdtex.write_png(p, np.ascontiguousarray(a))


def _scale(dtype: np.dtype[np.generic], name: str) -> float:
    if dtype == np.uint8:
        return 1.0 / 255.0
    if dtype == np.uint16:
        return 1.0 / 65535.0
    if dtype == np.float32 or dtype == np.float64:
        return 1.0
    raise TypeError(f"{name} must be uint8, uint16 or float32, got {dtype}")


def to_view_rgba(
    image: npt.ArrayLike, mask: npt.ArrayLike | None = None, *, name: str = "image"
) -> npt.NDArray[np.uint8] | npt.NDArray[np.float32]:
    """Like :func:`to_rgba`, but 8-bit images (with an 8-bit or boolean mask, or none) stay
    (H, W, 4) uint8: a quarter of the memory for views of photos."""
    a = np.asarray(image)
    m = None if mask is None else np.asarray(mask)
    if a.dtype != np.uint8 or (m is not None and m.dtype not in (np.uint8, np.bool_)):
        return to_rgba(a, m, name=name)
    if a.ndim != 3 or a.shape[2] not in (3, 4):
        raise ValueError(f"{name} must have shape (H, W, 3) or (H, W, 4), got {a.shape}")
    out = np.empty((a.shape[0], a.shape[1], 4), np.uint8)
    out[..., :3] = a[..., :3]
    out[..., 3] = a[..., 3] if a.shape[2] == 4 else 255
    if m is not None:
        if m.shape != a.shape[:2]:
            raise ValueError(f"mask must have shape {a.shape[:2]} to match the {name}, got {m.shape}")
        out[..., 3] = m.astype(np.uint8) * 255 if m.dtype == np.bool_ else m
    return out


def to_rgba(image: npt.ArrayLike, mask: npt.ArrayLike | None = None, *, name: str = "image") -> npt.NDArray[np.float32]:
    """Convert an image (and optional mask) to (H, W, 4) float32 RGBA in [0, 1].

    Parameters
    ----------
    image : (H, W, 3) or (H, W, 4) uint8, uint16 or float32
        Colours; a fourth channel is the mask (alpha). Floats are taken as they are.
    mask : (H, W) bool, uint8, uint16 or float32, optional
        Overrides the alpha channel: 1 (or 255, 65535, True) where the object is.
    """
    a = np.asarray(image)
    if a.ndim != 3 or a.shape[2] not in (3, 4):
        raise ValueError(f"{name} must have shape (H, W, 3) or (H, W, 4), got {a.shape}")
    out = np.empty((a.shape[0], a.shape[1], 4), np.float32)
    out[..., :3] = a[..., :3] * np.float32(_scale(a.dtype, name))
    if a.shape[2] == 4:
        out[..., 3] = a[..., 3] * np.float32(_scale(a.dtype, name))
    else:
        out[..., 3] = 1.0
    if mask is not None:
        m = np.asarray(mask)
        if m.shape != a.shape[:2]:
            raise ValueError(f"mask must have shape {a.shape[:2]} to match the {name}, got {m.shape}")
        out[..., 3] = m if m.dtype == np.bool_ else m * np.float32(_scale(m.dtype, "mask"))
    if not np.isfinite(out).all():
        raise ValueError(f"{name} contains NaN or infinite values")
    return out
