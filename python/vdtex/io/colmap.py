"""Reader of COLMAP text models (``cameras.txt`` + ``images.txt``) into calibrated views.

The format is described at https://colmap.github.io/format.html. Only undistorted pinhole
models are accepted (``PINHOLE`` and ``SIMPLE_PINHOLE``); ``points3D.txt`` is not read.
Every error names the file and the line (``path:line: message``).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from ..camera import Camera
from ..errors import CameraError, FormatError
from ..image import read_image

__all__ = ["ViewRecord", "read_colmap"]

# Parameter names of the supported camera models, in the order of cameras.txt.
_MODELS: dict[str, tuple[str, ...]] = {
    "SIMPLE_PINHOLE": ("f", "cx", "cy"),
    "PINHOLE": ("fx", "fy", "cx", "cy"),
}
_IMAGE_FIELDS = "IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME"


@dataclass(frozen=True, eq=False)
class ViewRecord:
    """One calibrated photo of a COLMAP model; the pixels are decoded on each access.

    Attributes
    ----------
    name : str
        The NAME field of ``images.txt`` (the image path relative to the images folder).
    camera : vdtex.Camera
        Intrinsics, world→camera pose and size (width, height) of the photo.
    image_path : pathlib.Path
        The photo on disk (checked to exist when the model was read).
    mask_path : pathlib.Path or None
        The mask on disk, or None when the model was read without a masks folder.
    """

    name: str
    camera: Camera
    image_path: Path
    mask_path: Path | None = None

    @property
    def image(self) -> npt.NDArray[np.uint8] | npt.NDArray[np.uint16]:
        """Decode the photo (and its mask) from disk; nothing is cached.

        Returns
        -------
        numpy.ndarray
            (H, W, 3) RGB, or (H, W, 4) RGBA when a mask is present, the mask being the
            alpha channel; dtype uint8 or uint16 (that of the photo). A grayscale photo is
            repeated into three channels and an alpha channel of the photo itself is dropped.
            An 8-bit mask is scaled by 257 for a 16-bit photo, a 16-bit mask rounded for an
            8-bit photo.

        Raises
        ------
        FileNotFoundError
            The photo or mask was removed since the model was read.
        vdtex.FormatError
            A file cannot be decoded, the photo's size differs from the camera's, or the
            mask's size differs from the photo's.
        """
        rgb = _to_rgb(read_image(self.image_path))
        height, width = rgb.shape[:2]
        cam_w, cam_h = self.camera.size
        if (width, height) != (cam_w, cam_h):
            raise FormatError(
                f"{self.image_path}: image is {width}x{height} pixels but its camera in the "
                f"COLMAP model is {cam_w}x{cam_h} (width x height)"
            )
        if self.mask_path is None:
            return rgb
        mask = read_image(self.mask_path)
        mask = mask if mask.ndim == 2 else mask[..., 0]
        if mask.shape != (height, width):
            raise FormatError(
                f"{self.mask_path}: mask is {mask.shape[1]}x{mask.shape[0]} pixels but its image "
                f"{self.image_path} is {width}x{height} (width x height)"
            )
        return np.dstack([rgb, _convert_depth(mask, rgb.dtype)])

    def __repr__(self) -> str:
        width, height = self.camera.size
        mask = None if self.mask_path is None else self.mask_path.name
        return f"ViewRecord(name={self.name!r}, size={width}x{height}, mask={mask!r})"


def read_colmap(
    sparse_dir: str | os.PathLike[str],
    images_dir: str | os.PathLike[str],
    masks_dir: str | os.PathLike[str] | None = None,
) -> list[ViewRecord]:
    """Read the calibrated views of a COLMAP text model.

    Parameters
    ----------
    sparse_dir : str or pathlib.Path
        Folder holding ``cameras.txt`` and ``images.txt``.
    images_dir : str or pathlib.Path
        Folder the NAME fields of ``images.txt`` are relative to.
    masks_dir : str or pathlib.Path, optional
        Folder of grayscale masks (0 = background). For image NAME the mask is the first of
        ``stem(NAME).png``, ``NAME.png`` (COLMAP's convention) and ``NAME`` that exists.

    Returns
    -------
    list of ViewRecord
        One record per image, in the order of ``images.txt``. Files are checked to exist
        here but decoded only by ``ViewRecord.image``.

    Raises
    ------
    FileNotFoundError
        A folder, ``cameras.txt``, ``images.txt``, a photo or a mask is missing.
    vdtex.FormatError
        A line is malformed (wrong number of fields, unparsable number, duplicate or unknown
        id, zero quaternion, non-positive size or focal length) or a camera model other than
        PINHOLE / SIMPLE_PINHOLE is used.
    """
    sparse, images = Path(sparse_dir), Path(images_dir)
    masks = None if masks_dir is None else Path(masks_dir)
    for folder in (sparse, images, masks):
        if folder is not None and not folder.is_dir():
            raise FileNotFoundError(f"COLMAP reader: folder not found: {folder}")
    cameras_path, images_path = sparse / "cameras.txt", sparse / "images.txt"
    intrinsics = _read_cameras(cameras_path)
    records = []
    for entry in _read_images(images_path):
        where = f"{images_path}:{entry.line}"
        intr = intrinsics.get(entry.camera_id)
        if intr is None:
            known = ", ".join(str(i) for i in sorted(intrinsics)) or "none"
            raise FormatError(
                f"{where}: image {entry.name!r} refers to CAMERA_ID {entry.camera_id}, which is "
                f"not in {cameras_path} (camera ids there: {known})"
            )
        try:
            camera = Camera(intr.K, entry.R, entry.t, size=intr.size)
        except CameraError as err:
            raise FormatError(
                f"{where}: invalid camera for image {entry.name!r} (CAMERA_ID {entry.camera_id}, "
                f"{cameras_path}:{intr.line}): {err}"
            ) from err
        image_path = images / entry.name
        if not image_path.is_file():
            raise FileNotFoundError(f"{where}: image {entry.name!r} not found: {image_path}")
        mask_path = None if masks is None else _find_mask(masks, entry.name, where)
        records.append(ViewRecord(entry.name, camera, image_path, mask_path))
    return records


class _Intrinsics(NamedTuple):
    K: np.ndarray
    size: tuple[int, int]
    line: int


class _Image(NamedTuple):
    line: int
    R: np.ndarray
    t: np.ndarray
    camera_id: int
    name: str


def _read_cameras(path: Path) -> dict[int, _Intrinsics]:
    """Parse ``cameras.txt`` into {CAMERA_ID: intrinsics}."""
    cameras: dict[int, _Intrinsics] = {}
    for line, text in _lines(path):
        if not text or text.startswith("#"):
            continue
        where = f"{path}:{line}"
        fields = text.split()
        if len(fields) < 2:
            raise FormatError(f"{where}: expected CAMERA_ID MODEL WIDTH HEIGHT PARAMS[], got {len(fields)} field(s)")
        model = fields[1]
        params = _MODELS.get(model)
        if params is None:
            raise FormatError(
                f"{where}: camera model {model} is not supported; supported models: "
                f"{', '.join(sorted(_MODELS))} (undistort the images first, e.g. with "
                "`colmap image_undistorter`)"
            )
        expected = ("CAMERA_ID", "MODEL", "WIDTH", "HEIGHT", *params)
        if len(fields) != len(expected):
            raise FormatError(
                f"{where}: expected {len(expected)} fields for {model} ({' '.join(expected)}), got {len(fields)}"
            )
        camera_id = _int(fields[0], "CAMERA_ID", where)
        width, height = (_int(f, n, where) for f, n in zip(fields[2:4], ("WIDTH", "HEIGHT")))
        if not (0 < width < 2**32 and 0 < height < 2**32):
            raise FormatError(f"{where}: WIDTH and HEIGHT must be positive integers, got {width} x {height}")
        values = [_float(f, n, where) for f, n in zip(fields[4:], params)]
        if model == "SIMPLE_PINHOLE":
            values.insert(0, values[0])
        fx, fy, cx, cy = values
        if not (fx > 0 and fy > 0):
            raise FormatError(f"{where}: focal length must be positive, got {' '.join(fields[4:-2])}")
        if camera_id in cameras:
            raise FormatError(
                f"{where}: duplicate CAMERA_ID {camera_id} (first defined on line {cameras[camera_id].line})"
            )
        K = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
        cameras[camera_id] = _Intrinsics(K, (width, height), line)
    return cameras


def _read_images(path: Path) -> list[_Image]:
    """Parse ``images.txt``: an image line, then its POINTS2D line (possibly empty)."""
    lines = _lines(path)
    images: list[_Image] = []
    first_line: dict[int, int] = {}
    i = 0
    while i < len(lines):
        line, text = lines[i]
        i += 1
        if not text or text.startswith("#"):  # blank and comment lines between images
            continue
        where = f"{path}:{line}"
        fields = text.split()
        if len(fields) != 10:
            raise FormatError(f"{where}: expected 10 fields ({_IMAGE_FIELDS}), got {len(fields)}")
        image_id = _int(fields[0], "IMAGE_ID", where)
        q = [_float(f, n, where) for f, n in zip(fields[1:5], ("QW", "QX", "QY", "QZ"))]
        t = [_float(f, n, where) for f, n in zip(fields[5:8], ("TX", "TY", "TZ"))]
        camera_id = _int(fields[8], "CAMERA_ID", where)
        if image_id in first_line:
            raise FormatError(f"{where}: duplicate IMAGE_ID {image_id} (first used on line {first_line[image_id]})")
        first_line[image_id] = line
        R = _rotation(q, where)
        images.append(_Image(line, R, np.array(t), camera_id, fields[9]))
        # The next line is this image's POINTS2D, whatever it holds. It may be absent only at
        # the very end of the file (a trailing empty line dropped by an editor).
        if i < len(lines):
            _check_points2d(*lines[i], path, line)
            i += 1
    return images


def _check_points2d(line: int, text: str, path: Path, image_line: int) -> None:
    """Validate a POINTS2D line: (X Y POINT3D_ID) triples, or nothing."""
    fields = text.split()
    hint = (
        f"expected the POINTS2D line of the image on line {image_line}: X Y POINT3D_ID "
        "triples or an empty line (COLMAP writes two lines per image)"
    )
    if len(fields) % 3 != 0:
        raise FormatError(f"{path}:{line}: {hint}, got {len(fields)} fields")
    try:
        np.array(fields, dtype=np.float64)
    except ValueError:
        raise FormatError(f"{path}:{line}: {hint}, got unparsable numbers") from None


def _rotation(q: list[float], where: str) -> np.ndarray:
    """World→camera rotation, (3, 3) float64, of a Hamilton quaternion [w, x, y, z]."""
    norm = math.hypot(*q)
    if not norm > 0:
        raise FormatError(
            f"{where}: quaternion QW QX QY QZ = {' '.join(map(repr, q))} has zero length; expected a rotation"
        )
    w, x, y, z = (v / norm for v in q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def _find_mask(masks_dir: Path, name: str, where: str) -> Path:
    """First existing mask of image `name`: stem(NAME).png, NAME.png, NAME."""
    names = (str(Path(name).with_suffix(".png")), f"{name}.png", name)
    tried = [masks_dir / n for n in dict.fromkeys(names)]
    for path in tried:
        if path.is_file():
            return path
    raise FileNotFoundError(f"{where}: no mask for image {name!r}; tried {', '.join(str(p) for p in tried)}")


def _lines(path: Path) -> list[tuple[int, str]]:
    """(1-based line number, stripped text) of every line of a text file."""
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise FileNotFoundError(f"COLMAP model file not found: {path}") from None
    except UnicodeDecodeError as err:
        raise FormatError(f"{path}: not a UTF-8 text file ({err})") from None
    lines = text.split("\n")
    if lines[-1] == "":  # the newline ending the last line does not start another
        lines.pop()
    return [(n, s.strip()) for n, s in enumerate(lines, start=1)]


def _int(token: str, what: str, where: str) -> int:
    try:
        return int(token)
    except ValueError:
        raise FormatError(f"{where}: {what} must be an integer, got {token!r}") from None


def _float(token: str, what: str, where: str) -> float:
    try:
        value = float(token)
    except ValueError:
        value = math.nan
    if not math.isfinite(value):
        raise FormatError(f"{where}: {what} must be a finite number, got {token!r}")
    return value


def _to_rgb(image: np.ndarray) -> np.ndarray:
    """(H, W), (H, W, 1..4) → (H, W, 3), same dtype."""
    if image.ndim == 2:
        image = image[..., None]
    if image.shape[2] < 3:
        return np.repeat(image[..., :1], 3, axis=2)
    return np.ascontiguousarray(image[..., :3])


def _convert_depth(mask: np.ndarray, dtype: np.dtype) -> np.ndarray:
    """8/16-bit mask → alpha of `dtype` (uint8 or uint16)."""
    if mask.dtype == dtype:
        return mask
    if dtype == np.uint16:
        return mask.astype(np.uint16) * np.uint16(257)
    return ((mask.astype(np.uint32) + 128) // 257).astype(np.uint8)
