"""Reader of NeRF / instant-ngp / nerfstudio ``transforms.json`` files into calibrated views.

The file is a JSON object with a ``frames`` list; each frame has a ``file_path`` and a
``transform_matrix``, the camera-to-world matrix with OpenGL camera axes (x right, y up, z
backwards; converted with :meth:`vdtex.Camera.from_c2w_opengl`). Intrinsics are keys of the
frame or, for those it lacks, of the top-level object:

* ``w``, ``h``: image size in pixels; read from the image file when missing.
* ``fl_x``, ``fl_y``: focal lengths in pixels. Without ``fl_x``, ``camera_angle_x`` (the horizontal
  field of view in radians) gives ``fl_x = w / 2 / tan(camera_angle_x / 2)``; without ``fl_y``,
  ``camera_angle_y`` likewise from ``h``, else ``fl_y = fl_x``. A frame's own ``fl_x`` or
  ``camera_angle_x`` wins over both top-level ones (the same for y).
* ``cx``, ``cy``: principal point in pixels, top-left pixel centre at (0.5, 0.5) as in COLMAP;
  ``w / 2`` and ``h / 2`` when missing.
* ``k1``, ``k2``, ``p1``, ``p2``: lens distortion of COLMAP's OPENCV model (0 when missing). A
  non-zero one makes the photo undistorted when decoded, like a COLMAP OPENCV camera (see
  :mod:`vdtex.io.undistort`). Non-zero ``k3``/``k4``, ``is_fisheye: true`` and a
  ``camera_model`` other than OPENCV, PINHOLE and SIMPLE_PINHOLE are refused.

Other keys (``aabb_scale``, ``scale``, ``offset``, …) are ignored: poses are taken as written.
Frames whose image file is missing are skipped with one :class:`MissingImageWarning` that counts
them; when all are missing the file is refused.
Every error names the file, the frame and the key (``path: frames[3]: 'fl_x': message``).
"""

from __future__ import annotations

import json
import math
import os
import struct
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from ..camera import Camera
from ..errors import CameraError, FormatError, MissingFileError
from ..image import read_image
from ._record import ViewRecord, find_mask
from ._text import read_text
from .undistort import Distortion

__all__ = ["MissingImageWarning", "read_transforms"]

_EXTENSIONS = (".png", ".jpg", ".jpeg")
_CAMERA_MODELS = ("OPENCV", "PINHOLE", "SIMPLE_PINHOLE")


class MissingImageWarning(UserWarning):
    """Frames of a transforms.json whose image file is missing were skipped (one warning per
    file read, counting them)."""


def read_transforms(
    path: str | os.PathLike[str],
    images_dir: str | os.PathLike[str] | None = None,
    masks_dir: str | os.PathLike[str] | None = None,
) -> list[ViewRecord]:
    """Read the calibrated views of a NeRF-style ``transforms.json``.

    Parameters
    ----------
    path : str or pathlib.Path
        The JSON file (e.g. ``transforms_train.json``), or a folder holding ``transforms.json``.
    images_dir : str or pathlib.Path, optional
        Folder the frames' ``file_path`` are relative to; by default the JSON file's folder.
        A ``file_path`` is used as written if that file exists, else with ``.png``, ``.jpg``
        and ``.jpeg`` appended (NeRF synthetic writes ``./train/r_0`` for ``train/r_0.png``).
    masks_dir : str or pathlib.Path, optional
        Folder of grayscale masks (0 = background). For image ``sub/name.ext`` (relative to
        the images folder) the mask is the first of ``sub/name.png``, ``name.png`` and
        ``sub/name.ext`` that exists. Without it the image's own alpha channel, if any, is
        the mask (NeRF synthetic's RGBA PNGs).

    Returns
    -------
    list of ViewRecord
        One record per frame whose image exists, in the order of ``frames``; ``name`` is the
        ``file_path`` as written. Images are decoded only by ``ViewRecord.image``: (H, W, 4)
        when there is a mask or alpha channel or the frame is distorted, else (H, W, 3).

    Warns
    -----
    MissingImageWarning
        Once, when some frames were skipped because their image is missing; it counts them
        and names the first few.

    Raises
    ------
    FileNotFoundError
        The JSON file, the images or masks folder, or a mask is missing.
    vdtex.FormatError
        The file is not JSON; a key is missing, of the wrong type, non-finite or out of range;
        a ``transform_matrix`` is not (4, 4) or (3, 4) or its rotation part is not
        orthonormal; the frame list is empty or no frame's image exists; an unsupported lens
        model is used. The intrinsics of a frame whose image is missing are not checked.
    """
    json_path = Path(path)
    if json_path.is_dir():
        json_path = json_path / "transforms.json"
    base = json_path.parent if images_dir is None else Path(images_dir)
    masks = None if masks_dir is None else Path(masks_dir)
    for folder in (base, masks):
        if folder is not None and not folder.is_dir():
            raise MissingFileError(f"transforms.json reader: folder not found: {folder}")
    top = _load(json_path)
    frames = top.get("frames")
    if not isinstance(frames, list):
        got = "nothing" if frames is None else type(frames).__name__
        raise FormatError(f"{json_path}: 'frames': expected a list of frames, got {got}")
    if not frames:
        raise FormatError(f"{json_path}: 'frames' is empty; expected at least one frame")

    records: list[ViewRecord] = []
    missing: list[tuple[int, str, list[Path]]] = []
    for i, frame in enumerate(frames):
        if not isinstance(frame, dict):
            raise FormatError(f"{json_path}: frames[{i}]: expected an object, got {type(frame).__name__}")
        keys = _Keys(json_path, i, frame, top)
        file_path = frame.get("file_path")
        if not isinstance(file_path, str) or not file_path:
            raise FormatError(
                f"{keys.where('file_path')}: expected a non-empty string (the image path), got {file_path!r}"
            )
        c2w = _matrix(frame, keys)
        tried = [base / file_path] + [base / (file_path + ext) for ext in _EXTENSIONS]
        image_path = next((p for p in tried if p.is_file()), None)
        if image_path is None:
            missing.append((i, file_path, tried))
            continue
        size, K, distortion = _intrinsics(keys, image_path)
        try:
            camera = Camera.from_c2w_opengl(c2w, K[0], K[1], K[2], K[3], size)
        except CameraError as err:
            raise FormatError(f"{keys.where('transform_matrix')}: invalid camera: {err}") from err
        mask_path = None
        if masks is not None:
            mask_path = _find_mask(masks, base, image_path, f"{json_path}: frames[{i}]")
        records.append(ViewRecord(file_path, camera, image_path, mask_path, distortion, image_alpha=masks is None))

    if missing and not records:
        i, name, tried = missing[0]
        raise FormatError(
            f"{json_path}: none of the {len(frames)} frames has its image (frames[{i}] {name!r}: tried "
            f"{', '.join(str(p) for p in tried)})"
        )
    if missing:
        listed = ", ".join(f"frames[{i}] {name!r}" for i, name, _ in missing[:5])
        more = f" and {len(missing) - 5} more" if len(missing) > 5 else ""
        warnings.warn(
            MissingImageWarning(
                f"{json_path}: {len(missing)} of {len(frames)} frames skipped because their image is missing: "
                f"{listed}{more} (for frames[{missing[0][0]}] tried {', '.join(str(p) for p in missing[0][2])})"
            ),
            stacklevel=2,
        )
    return records


def _load(path: Path) -> dict[str, Any]:
    """The top-level JSON object of `path`."""
    text = read_text(path, "transforms.json")
    try:
        top = json.loads(text)
    except json.JSONDecodeError as err:
        raise FormatError(f"{path}:{err.lineno}:{err.colno}: not valid JSON: {err.msg}") from None
    except RecursionError:
        raise FormatError(f"{path}: nested too deeply to be a transforms.json (its arrays and objects)") from None
    if not isinstance(top, dict):
        raise FormatError(f"{path}: expected a JSON object with a 'frames' list, got a {type(top).__name__}")
    return top


class _Keys:
    """A frame's keys, falling back to the top-level object; errors name where a key was."""

    def __init__(self, path: Path, index: int, frame: dict[str, Any], top: dict[str, Any]) -> None:
        self.path, self.index, self.frame, self.top = path, index, frame, top

    def where(self, key: str, in_frame: bool = True) -> str:
        if in_frame:
            return f"{self.path}: frames[{self.index}]: {key!r}"
        return f"{self.path}: {key!r} (top level, used by frames[{self.index}])"

    def find(self, key: str) -> tuple[Any, str] | None:
        """(value, where) of `key` in the frame, else in the top level, else None."""
        if key in self.frame:
            return self.frame[key], self.where(key)
        if key in self.top:
            return self.top[key], self.where(key, in_frame=False)
        return None

    def number(self, key: str) -> tuple[float, str] | None:
        """A finite number (not a bool), or None when absent."""
        found = self.find(key)
        if found is None:
            return None
        value, where = found
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise FormatError(f"{where}: expected a number, got {value!r}")
        if not math.isfinite(value):
            raise FormatError(f"{where}: expected a finite number, got {value!r}")
        return float(value), where


def _matrix(frame: dict[str, Any], keys: _Keys) -> np.ndarray:
    """The frame's transform_matrix: (4, 4) or (3, 4) finite numbers."""
    where = keys.where("transform_matrix")
    if "transform_matrix" not in frame:
        raise FormatError(f"{where}: missing; expected the 4x4 camera-to-world matrix (OpenGL axes)")
    value = frame["transform_matrix"]
    rows = value if isinstance(value, list) else None
    if rows is None or not all(isinstance(r, list) for r in rows):
        raise FormatError(f"{where}: expected a 4x4 list of lists of numbers, got {type(value).__name__}")
    shape = (len(rows), *sorted({len(r) for r in rows}))
    if shape not in ((4, 4), (3, 4)):
        raise FormatError(f"{where}: expected shape 4x4 (or 3x4), got rows of lengths {[len(r) for r in rows]}")
    for r, row in enumerate(rows):
        for c, v in enumerate(row):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise FormatError(f"{where}: element [{r}][{c}] must be a finite number, got {v!r}")
    return np.array(rows, np.float64)


def _intrinsics(
    keys: _Keys, image_path: Path
) -> tuple[tuple[int, int], tuple[float, float, float, float], Distortion | None]:
    """(size, (fx, fy, cx, cy), distortion) of a frame."""
    file_size: tuple[int, int] | None = None
    dims = []
    for axis, key in enumerate(("w", "h")):
        found = keys.number(key)
        if found is None:
            if file_size is None:
                file_size = _image_size(image_path)
            dims.append(file_size[axis])
            continue
        value, where = found
        if not (value > 0 and value == int(value) and value < 2**32):
            raise FormatError(f"{where}: expected a positive integer (pixels), got {value!r}")
        dims.append(int(value))
    width, height = dims

    def focal(fl_key: str, angle_key: str, extent: int) -> float | None:
        for in_frame in (True, False):
            source = keys.frame if in_frame else keys.top
            if fl_key in source:
                value, where = _check(keys, fl_key, in_frame)
                if not value > 0:
                    raise FormatError(f"{where}: expected a positive focal length in pixels, got {value!r}")
                return value
            if angle_key in source:
                value, where = _check(keys, angle_key, in_frame)
                if not 0 < value < math.pi:
                    raise FormatError(f"{where}: expected a field of view in radians in (0, pi), got {value!r}")
                return 0.5 * extent / math.tan(0.5 * value)
        return None

    fx = focal("fl_x", "camera_angle_x", width)
    if fx is None:
        raise FormatError(
            f"{keys.path}: frames[{keys.index}]: missing 'fl_x' and 'camera_angle_x' (in the frame and at the "
            "top level); expected the focal length in pixels or the horizontal field of view in radians"
        )
    fy = focal("fl_y", "camera_angle_y", height)
    cx = _value_or(keys, "cx", 0.5 * width)
    cy = _value_or(keys, "cy", 0.5 * height)

    model = keys.find("camera_model")
    if model is not None and model[0] not in _CAMERA_MODELS:
        raise FormatError(
            f"{model[1]}: camera model {model[0]!r} is not supported; supported: {', '.join(_CAMERA_MODELS)}"
        )
    fisheye = keys.find("is_fisheye")
    if fisheye is not None and fisheye[0]:
        raise FormatError(f"{fisheye[1]}: fisheye cameras are not supported; supported: OPENCV-style k1, k2, p1, p2")
    for key in ("k3", "k4"):
        found = keys.number(key)
        if found is not None and found[0] != 0:
            raise FormatError(
                f"{found[1]}: non-zero {key} = {found[0]!r} is not supported; only COLMAP's OPENCV "
                "distortion (k1, k2, p1, p2) is"
            )
    coeffs = tuple(_value_or(keys, key, 0.0) for key in ("k1", "k2", "p1", "p2"))
    distortion = Distortion("OPENCV", coeffs) if any(coeffs) else None
    return (width, height), (fx, fx if fy is None else fy, cx, cy), distortion


def _check(keys: _Keys, key: str, in_frame: bool) -> tuple[float, str]:
    """The number at `key` of the frame (or the top level)."""
    source = keys.frame if in_frame else keys.top
    value, where = source[key], keys.where(key, in_frame)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise FormatError(f"{where}: expected a finite number, got {value!r}")
    return float(value), where


def _value_or(keys: _Keys, key: str, default: float) -> float:
    found = keys.number(key)
    return default if found is None else found[0]


def _find_mask(masks_dir: Path, base: Path, image_path: Path, where: str) -> Path:
    """Mask of `image_path`: sub/name.png, name.png, sub/name.ext (sub relative to `base`)."""
    try:
        rel = image_path.relative_to(base)
    except ValueError:
        rel = Path(image_path.name)
    names = [str(rel.with_suffix(".png")), f"{image_path.stem}.png", str(rel)]
    return find_mask(masks_dir, names, where, str(rel))


def _image_size(path: Path) -> tuple[int, int]:
    """(width, height) of a PNG or JPEG from its header, else by decoding it."""
    with open(path, "rb") as f:
        head = f.read(24)
        if head[:8] == b"\x89PNG\r\n\x1a\n" and head[12:16] == b"IHDR":
            width, height = struct.unpack(">II", head[16:24])
            if width and height:
                return int(width), int(height)
        elif head[:2] == b"\xff\xd8":
            size = _jpeg_size(head + f.read())
            if size is not None:
                return size
    shape = read_image(path).shape
    return int(shape[1]), int(shape[0])


def _jpeg_size(data: bytes) -> tuple[int, int] | None:
    """(width, height) from a JPEG's first SOF segment, None if it cannot be found."""
    i = 2
    while i + 4 <= len(data):
        if data[i] != 0xFF:
            return None
        marker = data[i + 1]
        if marker == 0xFF:  # fill byte
            i += 1
            continue
        if marker == 0x01 or 0xD0 <= marker <= 0xD8:  # segments without a length
            i += 2
            continue
        if 0xC0 <= marker <= 0xCF and marker not in (0xC4, 0xC8, 0xCC):
            if i + 9 > len(data):
                return None
            height, width = struct.unpack(">HH", data[i + 5 : i + 9])
            return (int(width), int(height)) if width and height else None
        i += 2 + int.from_bytes(data[i + 2 : i + 4], "big")
    return None
