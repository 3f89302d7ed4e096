"""Reading and writing images (PNG, JPEG, OpenEXR) and converting them to the RGBA float layout
views use."""

from __future__ import annotations

import os
import urllib.parse

import numpy as np
import numpy.typing as npt

from . import _vdtex
from .errors import InputError, InputTypeError
from .urls import fetch, is_url

_EXTENSIONS = (".png", ".exr")


def read_image(
    path: str | os.PathLike[str],
) -> npt.NDArray[np.uint8] | npt.NDArray[np.uint16] | npt.NDArray[np.float32]:
    """Decode a PNG, JPEG or OpenEXR file.

    Parameters
    ----------
    path : str or PathLike
        The file; one ending in ``.exr`` (any case) is read as OpenEXR, any other as PNG or JPEG.
        A URL (``https://…``, or ``s3://…`` and other schemes through fsspec: :mod:`vdtex.urls`)
        is fetched and decoded the same way.

    Returns
    -------
    (H, W) or (H, W, C) uint8 or uint16, or (H, W, 4) float32
        PNG and JPEG: gray images are 2-D; gray+alpha, RGB and RGBA have C = 2, 3, 4; 16-bit
        PNGs stay uint16. OpenEXR: the first RGB(A) layer as float32 RGBA, values as stored
        (not clipped); a missing alpha channel reads as 1.

    Raises
    ------
    FileNotFoundError
        If the file does not exist (a URL: the server has nothing there).
    vdtex.FileError
        A URL that cannot be read (refused, timed out, an HTTP error).
    FormatError
        If it is not a decodable PNG or JPEG, or (``.exr``) not a readable OpenEXR file with
        R, G and B channels.
    """
    p = os.fspath(path)
    if is_url(p):
        # A photo on a server or in an object store (vdtex.urls): fetched whole, then decoded.
        data = fetch(p)
        exr = urllib.parse.urlsplit(p).path.lower().endswith(".exr")
        return _vdtex.decode_exr(data, p) if exr else _vdtex.decode_image(data, p)
    if p.lower().endswith(".exr"):
        return _vdtex.read_exr(p)
    return _vdtex.read_image(p)


def save_image(path: str | os.PathLike[str], array: npt.ArrayLike) -> None:
    """Write an image as PNG or OpenEXR, chosen by the extension, atomically (temporary file,
    then rename).

    Parameters
    ----------
    path : str or PathLike
        Destination; must end in ``.png`` or ``.exr`` (any case).
    array : (H, W) or (H, W, C) with C in 1..4; uint8, uint16, bool or float
        C = 1 is gray, 2 gray+alpha, 3 RGB, 4 RGBA.

        - ``.png``: uint8 and uint16 are stored as they are (channel count kept); bool as 0/255;
          floats are taken as [0, 1], clipped and stored as 8-bit, and must be finite.
        - ``.exr``: stored as float32 RGBA. uint8 and uint16 are scaled to [0, 1] (÷255,
          ÷65535), bool to 0/1, floats kept as they are (no clipping; infinities and NaN are
          kept). Gray is repeated into R, G, B; a missing alpha is 1.

    Raises
    ------
    ValueError
        If the extension is neither ``.png`` nor ``.exr``, the shape is not one of the above,
        or (PNG) a float image holds NaN or infinite values.
    TypeError
        If the dtype is none of the above.
    """
    p = os.fspath(path)
    ext = os.path.splitext(p)[1].lower()
    if ext not in _EXTENSIONS:
        raise InputError(f"{p}: unsupported image extension; expected .png or .exr")
    a = np.asarray(array)
    if ext == ".exr":
        _vdtex.write_exr(p, _to_exr_rgba(a, p))
        return
    if np.issubdtype(a.dtype, np.floating):
        if not np.isfinite(a).all():
            raise InputError(f"{p}: the image contains NaN or infinite values")
        a = (np.clip(a, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)
    elif a.dtype == np.bool_:
        a = a.astype(np.uint8) * 255
    elif a.dtype not in (np.uint8, np.uint16):
        raise InputTypeError(f"{p}: images are uint8, uint16 or float, got {a.dtype}")
    _vdtex.write_png(p, np.ascontiguousarray(a))


def _to_exr_rgba(a: npt.NDArray[np.generic], p: str) -> npt.NDArray[np.float32]:
    """(H, W) or (H, W, 1..4) of any image dtype → C-contiguous (H, W, 4) float32 RGBA."""
    if a.ndim == 2:
        a = a[..., np.newaxis]
    if a.ndim != 3 or not 1 <= a.shape[2] <= 4 or a.shape[0] == 0 or a.shape[1] == 0:
        raise InputError(f"{p}: an EXR image must have shape (H, W) or (H, W, 1..4) with H, W > 0, got {a.shape}")
    if a.dtype == np.uint8:
        f = a.astype(np.float32) / np.float32(255.0)
    elif a.dtype == np.uint16:
        f = a.astype(np.float32) / np.float32(65535.0)
    elif a.dtype == np.bool_ or np.issubdtype(a.dtype, np.floating):
        f = a.astype(np.float32)
    else:
        raise InputTypeError(f"{p}: images are uint8, uint16, bool or float, got {a.dtype}")
    c = f.shape[2]
    out = np.empty((f.shape[0], f.shape[1], 4), np.float32)
    out[..., :3] = f[..., :3] if c >= 3 else f[..., :1]
    out[..., 3] = f[..., c - 1] if c in (2, 4) else 1.0
    return out


def _scale(dtype: np.dtype[np.generic], name: str) -> float:
    if dtype == np.uint8:
        return 1.0 / 255.0
    if dtype == np.uint16:
        return 1.0 / 65535.0
    if dtype == np.float32 or dtype == np.float64:
        return 1.0
    raise InputTypeError(f"{name} must be uint8, uint16 or float32, got {dtype}")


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
        raise InputError(f"{name} must have shape (H, W, 3) or (H, W, 4), got {a.shape}")
    out = np.empty((a.shape[0], a.shape[1], 4), np.uint8)
    out[..., :3] = a[..., :3]
    out[..., 3] = a[..., 3] if a.shape[2] == 4 else 255
    if m is not None:
        if m.shape != a.shape[:2]:
            raise InputError(f"mask must have shape {a.shape[:2]} to match the {name}, got {m.shape}")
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
        raise InputError(f"{name} must have shape (H, W, 3) or (H, W, 4), got {a.shape}")
    out = np.empty((a.shape[0], a.shape[1], 4), np.float32)
    out[..., :3] = a[..., :3] * np.float32(_scale(a.dtype, name))
    if a.shape[2] == 4:
        out[..., 3] = a[..., 3] * np.float32(_scale(a.dtype, name))
    else:
        out[..., 3] = 1.0
    if mask is not None:
        m = np.asarray(mask)
        if m.shape != a.shape[:2]:
            raise InputError(f"mask must have shape {a.shape[:2]} to match the {name}, got {m.shape}")
        out[..., 3] = m if m.dtype == np.bool_ else m * np.float32(_scale(m.dtype, "mask"))
    if not np.isfinite(out).all():
        raise InputError(f"{name} contains NaN or infinite values")
    return out


def resize(image: npt.ArrayLike, size: tuple[int, int]) -> npt.NDArray[np.float32]:
    """An (H, W) or (H, W, C) float image resized to ``size`` = (width, height), with Pillow in
    float precision, one channel at a time: antialiased bilinear (each output pixel averages the
    input pixels its footprint covers when shrinking). vdtex's one image resizer.

    Raises
    ------
    vdtex.InputError
        For a size that is not two positive integers, or an image that is not 2- or 3-dimensional.
    """
    from PIL import Image

    w, h = (int(s) for s in size)
    if w < 1 or h < 1:
        raise InputError(f"size must be two positive integers (width, height), got {tuple(size)!r}")
    a = np.asarray(image, np.float32)
    if a.ndim not in (2, 3) or 0 in a.shape:
        raise InputError(f"image must have shape (H, W) or (H, W, C) with H, W > 0, got {a.shape}")
    if (a.shape[1], a.shape[0]) == (w, h):
        return a.copy()
    planes = a[..., None] if a.ndim == 2 else a
    bilinear = Image.Resampling.BILINEAR
    channels = [Image.fromarray(np.ascontiguousarray(planes[..., c]), mode="F") for c in range(planes.shape[2])]
    out = np.stack([np.asarray(c.resize((w, h), bilinear)) for c in channels], axis=-1).astype(np.float32)
    return out[..., 0] if a.ndim == 2 else out


def to_float_rgb(
    image: npt.ArrayLike, background: tuple[float, float, float] = (1.0, 1.0, 1.0)
) -> npt.NDArray[np.float32]:
    """(H, W, 3) float32 of an (H, W), (H, W, 3) or (H, W, 4) image (uint8, uint16 or float in
    [0, 1]), RGBA composited over ``background`` (straight alpha)."""
    a = np.asarray(image)
    f = a.astype(np.float32) * np.float32(_scale(a.dtype, "image")) if a.dtype.kind in "ui" else a.astype(np.float32)
    if f.ndim == 2:
        f = np.repeat(f[..., None], 3, axis=2)
    if f.ndim != 3 or f.shape[2] not in (3, 4):
        raise InputError(f"image must have shape (H, W), (H, W, 3) or (H, W, 4), got {a.shape}")
    if f.shape[2] == 4:
        al = np.clip(f[..., 3:4], 0.0, 1.0)
        return (f[..., :3] * al + np.asarray(background, np.float32) * (1.0 - al)).astype(np.float32)
    return np.ascontiguousarray(f[..., :3])


def to_uint8_rgb(
    image: npt.ArrayLike, background: tuple[float, float, float] = (1.0, 1.0, 1.0)
) -> npt.NDArray[np.uint8]:
    """(H, W, 3) uint8 of :func:`to_float_rgb`, rounded to nearest (NaN as 0): a frame to encode."""
    rgb = to_float_rgb(image, background)
    return (np.clip(np.nan_to_num(rgb), 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)
