"""Animations of rendered frames (orbits): GIF through Pillow, MP4 through imageio-ffmpeg.

Frames are RGBA float images as :meth:`vdtex.Model.render` returns them; they are composited over
a background colour (transparent GIF and MP4 frames would show the codec's idea of black). Files
are written whole or not at all, like every vdtex writer.
"""

from __future__ import annotations

import importlib.util
import os
from collections.abc import Sequence
from io import BytesIO
from pathlib import Path

import numpy as np
import numpy.typing as npt

from . import _vdtex
from .errors import InputError, MissingExtraError
from .image import to_uint8_rgb

__all__ = ["save_animation", "video_available"]


def video_available() -> bool:
    """Whether MP4 can be written: imageio and its ffmpeg plugin (``pip install vdtex[video]``)."""
    return all(importlib.util.find_spec(m) is not None for m in ("imageio", "imageio_ffmpeg"))


def save_animation(
    path: str | os.PathLike[str],
    frames: Sequence[npt.ArrayLike],
    *,
    fps: float = 12.0,
    background: tuple[float, float, float] = (1.0, 1.0, 1.0),
) -> Path:
    """Write frames as an animation, the format chosen by the extension.

    Parameters
    ----------
    path : str or PathLike
        Ends in ``.gif`` (Pillow; loops forever) or ``.mp4`` (H.264 through imageio-ffmpeg).
    frames : sequence of (H, W, 4) or (H, W, 3) float arrays in [0, 1]
        All of one size.
    fps : float
        Frames per second.
    background : (r, g, b)
        What transparent pixels show.

    Returns
    -------
    pathlib.Path

    Raises
    ------
    vdtex.InputError
        No frames, frames of different sizes or shapes, a non-positive fps, another extension.
    vdtex.MissingExtraError
        ``.mp4`` without imageio-ffmpeg (the message names the extra to install).
    """
    p = Path(path)
    ext = p.suffix.lower()
    if ext not in (".gif", ".mp4"):
        raise InputError(f"{p}: unsupported animation extension; expected .gif or .mp4")
    if not fps > 0:
        raise InputError(f"fps must be positive, got {fps}")
    images = _composited(frames, background)
    if ext == ".gif":
        data = _gif(images, fps)
    else:
        data = _mp4(images, fps, p)
    _vdtex.write_bytes(p, data)
    return p


def _composited(frames: Sequence[npt.ArrayLike], background: tuple[float, float, float]) -> list[npt.NDArray[np.uint8]]:
    if len(frames) == 0:
        raise InputError("an animation needs at least one frame")
    out: list[npt.NDArray[np.uint8]] = []
    for i, f in enumerate(frames):
        a = np.asarray(f, np.float32)
        if a.ndim != 3 or a.shape[2] not in (3, 4):
            raise InputError(f"frame {i} must have shape (H, W, 3) or (H, W, 4), got {a.shape}")
        if out and a.shape[:2] != out[0].shape[:2]:
            raise InputError(f"frame {i} is {a.shape[1]}×{a.shape[0]}, frame 0 {out[0].shape[1]}×{out[0].shape[0]}")
        out.append(to_uint8_rgb(a, background))
    return out


def _gif(images: list[npt.NDArray[np.uint8]], fps: float) -> bytes:
    from PIL import Image

    pil = [Image.fromarray(im).convert("P", palette=Image.Palette.ADAPTIVE) for im in images]
    buf = BytesIO()
    pil[0].save(buf, format="GIF", save_all=True, append_images=pil[1:], duration=round(1000 / fps), loop=0)
    return buf.getvalue()


def _mp4(images: list[npt.NDArray[np.uint8]], fps: float, p: Path) -> bytes:
    if not video_available():
        raise MissingExtraError(f"{p}: writing MP4 needs imageio and imageio-ffmpeg: pip install 'vdtex[video]'")
    import imageio.v3 as iio

    # H.264 in yuv420p wants even sides: pad by one edge pixel where needed.
    h, w = images[0].shape[:2]
    pad = ((0, h % 2), (0, w % 2), (0, 0))
    even = np.stack([np.pad(im, pad, mode="edge") for im in images])
    # macro_block_size=1: keep the size (imageio would otherwise scale it to a multiple of 16).
    data: bytes = iio.imwrite(
        "<bytes>", even, extension=".mp4", fps=fps, codec="libx264", pixelformat="yuv420p", macro_block_size=1
    )
    return data
