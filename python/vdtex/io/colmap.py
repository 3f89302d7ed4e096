"""Reader of COLMAP models (``cameras`` + ``images``, text or binary) into calibrated views.

The formats are described at https://colmap.github.io/format.html; ``points3D`` is not read. A
model folder holds ``cameras.txt`` + ``images.txt`` or ``cameras.bin`` + ``images.bin``; when it
holds both, the binary files are read, as COLMAP itself does (``model_format`` chooses).

Camera models ``SIMPLE_PINHOLE`` and ``PINHOLE`` are read as they are. ``SIMPLE_RADIAL``,
``RADIAL`` and ``OPENCV`` photos are undistorted when decoded: the record's camera is the pinhole
camera with the same K and size, and :attr:`ViewRecord.image` resamples the photo (and its mask)
to it (see :mod:`vdtex.io.undistort`). The fisheye and other models are refused.

Every error names the file and the place: ``path:line: message`` for text files,
``path: byte N (camera k of n): message`` for binary ones.
"""

from __future__ import annotations

import math
import os
import struct
from pathlib import Path
from typing import Literal, NamedTuple

import numpy as np

from .. import urls
from ..camera import Camera
from ..errors import CameraError, FormatError, InputError, MissingFileError
from ..urls import is_url
from ._record import ViewRecord, find_mask
from ._text import read_text
from .undistort import Distortion

__all__ = ["ViewRecord", "read_colmap", "read_colmap_cameras"]

# COLMAP's camera models: model id → (name, parameter names in the order of cameras.txt/.bin).
_MODELS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("SIMPLE_PINHOLE", ("f", "cx", "cy")),
    ("PINHOLE", ("fx", "fy", "cx", "cy")),
    ("SIMPLE_RADIAL", ("f", "cx", "cy", "k")),
    ("RADIAL", ("f", "cx", "cy", "k1", "k2")),
    ("OPENCV", ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2")),
    ("OPENCV_FISHEYE", ("fx", "fy", "cx", "cy", "k1", "k2", "k3", "k4")),
    ("FULL_OPENCV", ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6")),
    ("FOV", ("fx", "fy", "cx", "cy", "omega")),
    ("SIMPLE_RADIAL_FISHEYE", ("f", "cx", "cy", "k")),
    ("RADIAL_FISHEYE", ("f", "cx", "cy", "k1", "k2")),
    ("THIN_PRISM_FISHEYE", ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3", "k4", "sx1", "sy1")),
    (
        "RAD_TAN_THIN_PRISM_FISHEYE",
        ("fx", "fy", "cx", "cy", "k0", "k1", "k2", "k3", "k4", "k5", "p0", "p1", "s0", "s1", "s2", "s3"),
    ),
)
_PARAMS = dict(_MODELS)
_SUPPORTED = ("SIMPLE_PINHOLE", "PINHOLE", "SIMPLE_RADIAL", "RADIAL", "OPENCV")
_IMAGE_FIELDS = "IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME"


def read_colmap(
    sparse_dir: str | os.PathLike[str],
    images_dir: str | os.PathLike[str],
    masks_dir: str | os.PathLike[str] | None = None,
    *,
    model_format: Literal["auto", "text", "binary"] = "auto",
) -> list[ViewRecord]:
    """Read the calibrated views of a COLMAP model (text or binary).

    Parameters
    ----------
    sparse_dir : str or pathlib.Path
        Folder holding ``cameras.txt`` and ``images.txt``, or ``cameras.bin`` and
        ``images.bin`` (COLMAP's mapper writes them to numbered subfolders, ``sparse/0``).
    images_dir : str or pathlib.Path
        Folder the NAME fields of the images are relative to, or its URL (``https://…``, or
        ``s3://…`` and other schemes through fsspec: :mod:`vdtex.urls`), for a cluster's
        workers to read the photos from; a URL's photos are read, and so checked, when decoded.
    masks_dir : str or pathlib.Path, optional
        Folder of grayscale masks (0 = background). For image NAME the mask is the first of
        ``stem(NAME).png``, ``NAME.png`` (COLMAP's convention) and ``NAME`` that exists; at a
        URL, ``stem(NAME).png``. Without it, a photo's own alpha channel (an RGBA PNG) is its
        mask.
    model_format : {"auto", "text", "binary"}, default "auto"
        Which files to read. ``"auto"`` takes the binary pair when both ``.bin`` files
        exist (COLMAP's own rule), else the text pair.

    Returns
    -------
    list of ViewRecord
        One record per image, in the order of the images file. Files (not URLs) are checked
        to exist here but decoded only by ``ViewRecord.image``. Records of SIMPLE_RADIAL, RADIAL and
        OPENCV cameras with a non-zero coefficient carry their ``distortion`` and decode to
        undistorted (H, W, 4) images; their ``camera`` is the pinhole camera of that image.

    Raises
    ------
    FileNotFoundError
        A folder, the model files, a photo or a mask is missing.
    vdtex.FormatError
        A line or binary record is malformed (wrong number of fields, unparsable or
        non-finite number, truncated file, wrong count, trailing bytes, duplicate or unknown
        id, zero quaternion, non-positive size or focal length), or a camera model other than
        SIMPLE_PINHOLE, PINHOLE, SIMPLE_RADIAL, RADIAL and OPENCV is used.
    """
    sparse = Path(sparse_dir)
    # A folder's URL stays a str (a Path would fold its "//").
    images: Path | str = str(images_dir) if is_url(images_dir) else Path(images_dir)
    masks: Path | str | None = None
    if masks_dir is not None:
        masks = str(masks_dir) if is_url(masks_dir) else Path(masks_dir)
    for folder in (sparse, images, masks):
        if isinstance(folder, Path) and not folder.is_dir():
            raise MissingFileError(f"COLMAP reader: folder not found: {folder}")
    records = []
    for entry, intr, camera in _posed(sparse, model_format):
        where = entry.where
        # NAME is relative to the images folder: one that leaves it (`../`, an absolute path)
        # would read any file the user can (symlinks inside the folder are the user's own).
        inside = os.path.normpath(entry.name)
        if os.path.isabs(inside) or inside == ".." or inside.startswith(".." + os.sep):
            raise FormatError(
                f"{where}: image name {entry.name!r} leaves the images folder {images}; COLMAP names are relative to it"
            )
        image_path: Path | str
        if isinstance(images, str):
            image_path = urls.join(images, entry.name)
        else:
            image_path = images / entry.name
            if not image_path.is_file():
                raise MissingFileError(f"{where}: image {entry.name!r} not found: {image_path}")
        mask_path: Path | str | None = None
        if isinstance(masks, str):
            mask_path = urls.join(masks, str(Path(entry.name).with_suffix(".png")))
        elif masks is not None:
            mask_path = _find_mask(masks, entry.name, where)
        records.append(
            ViewRecord(entry.name, camera, image_path, mask_path, intr.distortion, image_alpha=masks is None)
        )
    return records


def read_colmap_cameras(
    sparse_dir: str | os.PathLike[str], *, model_format: Literal["auto", "text", "binary"] = "auto"
) -> list[tuple[str, Camera]]:
    """The cameras of a COLMAP model without its photos: (NAME, camera) per image, in the order of
    the images file (for rendering a model from a capture's poses, or from held-out ones).

    The cameras are those :func:`read_colmap` gives its records: a distorted camera's is the
    pinhole camera of its undistorted image.

    Raises
    ------
    vdtex.MissingFileError
        The folder or its model files are missing.
    vdtex.FormatError
        As for :func:`read_colmap`.
    """
    sparse = Path(sparse_dir)
    if not sparse.is_dir():
        raise MissingFileError(f"COLMAP reader: folder not found: {sparse}")
    return [(entry.name, camera) for entry, _, camera in _posed(sparse, model_format)]


def _posed(sparse: Path, model_format: str) -> list[tuple[_Image, _Intrinsics, Camera]]:
    """Each image entry of the model in ``sparse`` with its intrinsics and pinhole camera."""
    binary = _binary_model(sparse, model_format)
    ext = ".bin" if binary else ".txt"
    cameras_path, images_path = sparse / f"cameras{ext}", sparse / f"images{ext}"
    intrinsics = _read_cameras_bin(cameras_path) if binary else _read_cameras(cameras_path)
    entries = _read_images_bin(images_path) if binary else _read_images(images_path)
    out = []
    for entry in entries:
        intr = intrinsics.get(entry.camera_id)
        if intr is None:
            known = ", ".join(str(i) for i in sorted(intrinsics)) or "none"
            raise FormatError(
                f"{entry.where}: image {entry.name!r} refers to CAMERA_ID {entry.camera_id}, which is "
                f"not in {cameras_path} (camera ids there: {known})"
            )
        try:
            camera = Camera(intr.K, entry.R, entry.t, size=intr.size)
        except CameraError as err:
            raise FormatError(
                f"{entry.where}: invalid camera for image {entry.name!r} (CAMERA_ID {entry.camera_id}, "
                f"{intr.where}): {err}"
            ) from err
        out.append((entry, intr, camera))
    return out


class _Intrinsics(NamedTuple):
    K: np.ndarray
    size: tuple[int, int]
    distortion: Distortion | None
    where: str  # "cameras.txt:line" or "cameras.bin: byte N (camera k of n)"


class _Image(NamedTuple):
    where: str  # "images.txt:line" or "images.bin: byte N (image k of n)"
    R: np.ndarray
    t: np.ndarray
    camera_id: int
    name: str


def _binary_model(sparse: Path, model_format: str) -> bool:
    """Whether to read the binary model of `sparse` (see read_colmap's ``model_format``)."""
    if model_format not in ("auto", "text", "binary"):
        raise InputError(f"model_format must be 'auto', 'text' or 'binary', got {model_format!r}")
    if model_format != "auto":
        return model_format == "binary"
    names = ("cameras.bin", "images.bin", "cameras.txt", "images.txt")
    found = [n for n in names if (sparse / n).is_file()]
    if {"cameras.bin", "images.bin"} <= set(found):
        return True
    if {"cameras.txt", "images.txt"} <= set(found):
        return False
    raise MissingFileError(
        f"COLMAP model not found in {sparse}: expected cameras.txt + images.txt or cameras.bin + "
        f"images.bin, found {', '.join(found) or 'none of them'} (the mapper writes models to "
        "numbered subfolders such as sparse/0)"
    )


def _intrinsics(model: str, values: list[float], size: tuple[int, int], where: str) -> _Intrinsics:
    """Pinhole K and distortion of a supported model's parameters (finite, in file order)."""
    if model not in _SUPPORTED:
        raise FormatError(
            f"{where}: camera model {model} is not supported; supported models: {', '.join(_SUPPORTED)} "
            "(undistort the images first, e.g. with `colmap image_undistorter`)"
        )
    width, height = size
    if not (0 < width < 2**32 and 0 < height < 2**32):
        raise FormatError(f"{where}: WIDTH and HEIGHT must be positive integers, got {width} x {height}")
    if model in ("PINHOLE", "OPENCV"):
        fx, fy, cx, cy = values[:4]
        coeffs = values[4:]
    else:
        fx, cx, cy = values[:3]
        fy = fx
        coeffs = values[3:]
    if not (fx > 0 and fy > 0):
        names = _PARAMS[model]
        got = ", ".join(f"{n} = {v!r}" for n, v in zip(names, values) if n in ("f", "fx", "fy"))
        raise FormatError(f"{where}: focal length must be positive, got {got}")
    distortion = None
    if coeffs and any(coeffs):
        distortion = Distortion(model, tuple(coeffs))
    K = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
    return _Intrinsics(K, size, distortion, where)


# --- text ------------------------------------------------------------------------------------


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
        params = _PARAMS.get(model)
        if params is None:
            raise FormatError(
                f"{where}: unknown camera model {model!r}; supported models: {', '.join(_SUPPORTED)} "
                f"(COLMAP's models: {', '.join(_PARAMS)})"
            )
        if model not in _SUPPORTED:
            _intrinsics(model, [], (0, 0), where)  # raises: not supported
        expected = ("CAMERA_ID", "MODEL", "WIDTH", "HEIGHT", *params)
        if len(fields) != len(expected):
            raise FormatError(
                f"{where}: expected {len(expected)} fields for {model} ({' '.join(expected)}), got {len(fields)}"
            )
        camera_id = _int(fields[0], "CAMERA_ID", where)
        width, height = (_int(f, n, where) for f, n in zip(fields[2:4], ("WIDTH", "HEIGHT")))
        values = [_float(f, n, where) for f, n in zip(fields[4:], params)]
        intr = _intrinsics(model, values, (width, height), where)
        if camera_id in cameras:
            raise FormatError(
                f"{where}: duplicate CAMERA_ID {camera_id} (first defined on line {_line_of(cameras[camera_id])})"
            )
        cameras[camera_id] = intr
    return cameras


def _line_of(intr: _Intrinsics) -> str:
    return intr.where.rsplit(":", 1)[-1]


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
        images.append(_Image(where, R, np.array(t), camera_id, fields[9]))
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


def _lines(path: Path) -> list[tuple[int, str]]:
    """(1-based line number, stripped text) of every line of a text file."""
    lines = read_text(path, "COLMAP model file").split("\n")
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


# --- binary ----------------------------------------------------------------------------------


class _Bytes:
    """Little-endian reader of a whole binary file that names the byte offset of every error."""

    def __init__(self, path: Path) -> None:
        try:
            self.data = path.read_bytes()
        except FileNotFoundError:
            raise MissingFileError(f"COLMAP model file not found: {path}") from None
        self.path = path
        self.offset = 0

    def take(self, fmt: str, what: str) -> tuple[float | int, ...]:
        """Unpack `fmt` (little-endian) at the current offset and move past it."""
        size = struct.calcsize("<" + fmt)
        if self.offset + size > len(self.data):
            raise FormatError(
                f"{self.path}: byte {self.offset}: truncated: expected {what} ({size} bytes) but the file "
                f"ends at byte {len(self.data)}"
            )
        values = struct.unpack_from("<" + fmt, self.data, self.offset)
        self.offset += size
        return values

    def skip(self, size: int, what: str) -> None:
        if self.offset + size > len(self.data):
            raise FormatError(
                f"{self.path}: byte {self.offset}: truncated: expected {what} ({size} bytes) but the file "
                f"ends at byte {len(self.data)}"
            )
        self.offset += size

    def cstring(self, what: str) -> str:
        """A NUL-terminated UTF-8 string."""
        end = self.data.find(b"\0", self.offset)
        if end < 0:
            raise FormatError(
                f"{self.path}: byte {self.offset}: truncated: expected {what} ending in a NUL byte but the "
                f"file ends at byte {len(self.data)} without one"
            )
        try:
            text = self.data[self.offset : end].decode("utf-8")
        except UnicodeDecodeError as err:
            raise FormatError(f"{self.path}: byte {self.offset}: {what} is not UTF-8 ({err})") from None
        if not text:
            raise FormatError(f"{self.path}: byte {self.offset}: {what} is empty")
        self.offset = end + 1
        return text

    def count(self, what: str) -> int:
        (n,) = self.take("Q", what)
        return int(n)

    def at_end(self, done: int, total: int, counter: str, noun: str) -> None:
        """Refuse a file that ends before record `done` + 1 of `total` (called before it)."""
        if self.offset == len(self.data) and done < total:
            raise FormatError(
                f"{self.path}: byte {self.offset}: truncated: the file ends after {done} {noun}(s) but "
                f"{counter} (byte 0) is {total}"
            )

    def finish(self, total: int, counter: str, noun: str) -> None:
        """Refuse trailing bytes after the last record."""
        extra = len(self.data) - self.offset
        if extra:
            raise FormatError(
                f"{self.path}: byte {self.offset}: {extra} trailing byte(s) after the last of the {total} "
                f"{noun}(s) that {counter} (byte 0) announces; wrong count or not a COLMAP {self.path.name}"
            )


def _read_cameras_bin(path: Path) -> dict[int, _Intrinsics]:
    """Parse ``cameras.bin`` into {CAMERA_ID: intrinsics}."""
    f = _Bytes(path)
    total = f.count("num_cameras (uint64)")
    cameras: dict[int, _Intrinsics] = {}
    for k in range(1, total + 1):
        f.at_end(k - 1, total, "num_cameras", "camera")
        start = f.offset
        where = f"{path}: byte {start} (camera {k} of {total})"
        camera_id, model_id = (int(v) for v in f.take("Ii", f"CAMERA_ID (uint32) and MODEL_ID (int32) of camera {k}"))
        if not 0 <= model_id < len(_MODELS):
            ids = ", ".join(f"{i} {name}" for i, (name, _) in enumerate(_MODELS))
            raise FormatError(
                f"{where}: unknown camera model id {model_id} of CAMERA_ID {camera_id}; COLMAP's ids are {ids}"
            )
        model, params = _MODELS[model_id]
        width, height = (int(v) for v in f.take("QQ", f"WIDTH and HEIGHT (uint64) of camera {k}"))
        values = f.take(f"{len(params)}d", f"the {len(params)} parameters of camera {k} ({model}: {' '.join(params)})")
        for name, value in zip(params, values):
            if not math.isfinite(value):
                raise FormatError(f"{where}: parameter {name} of CAMERA_ID {camera_id} ({model}) is {value}")
        intr = _intrinsics(model, [float(v) for v in values], (width, height), where)
        if camera_id in cameras:
            raise FormatError(f"{where}: duplicate CAMERA_ID {camera_id} (first defined at {cameras[camera_id].where})")
        cameras[camera_id] = intr
    f.finish(total, "num_cameras", "camera")
    return cameras


def _read_images_bin(path: Path) -> list[_Image]:
    """Parse ``images.bin`` (points2D are skipped)."""
    f = _Bytes(path)
    total = f.count("num_reg_images (uint64)")
    images: list[_Image] = []
    first: dict[int, str] = {}
    for k in range(1, total + 1):
        f.at_end(k - 1, total, "num_reg_images", "image")
        where = f"{path}: byte {f.offset} (image {k} of {total})"
        (image_id,) = (int(v) for v in f.take("I", f"IMAGE_ID (uint32) of image {k}"))
        q = [float(v) for v in f.take("4d", f"QW QX QY QZ (double) of image {k}")]
        t = [float(v) for v in f.take("3d", f"TX TY TZ (double) of image {k}")]
        (camera_id,) = (int(v) for v in f.take("I", f"CAMERA_ID (uint32) of image {k}"))
        name = f.cstring(f"the NAME of image {k}")
        n_points = f.count(f"num_points2D (uint64) of image {k}")
        f.skip(24 * n_points, f"the {n_points} POINTS2D (X, Y double, POINT3D_ID int64) of image {k}")
        for label, value in zip(("QW", "QX", "QY", "QZ", "TX", "TY", "TZ"), q + t):
            if not math.isfinite(value):
                raise FormatError(f"{where}: {label} of image {name!r} must be a finite number, got {value}")
        if image_id in first:
            raise FormatError(f"{where}: duplicate IMAGE_ID {image_id} (first used at {first[image_id]})")
        first[image_id] = where
        images.append(_Image(where, _rotation(q, where), np.array(t), camera_id, name))
    f.finish(total, "num_reg_images", "image")
    return images


# --- shared ----------------------------------------------------------------------------------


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
    return find_mask(masks_dir, [str(Path(name).with_suffix(".png")), f"{name}.png", name], where, name)
