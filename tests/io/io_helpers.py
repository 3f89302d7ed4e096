"""Helpers of the tests of vdtex.io (test_colmap.py, test_undistort.py): a small COLMAP text
model written to disk, with its photos as PNG files, and its reading."""

from __future__ import annotations

import math
import struct
import zlib
from pathlib import Path

import numpy as np

from vdtex.io import read_colmap

CAMERAS_HEADER = (
    "# Camera list with one line of data per camera:\n"
    "#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n"
    "# Number of cameras: 2\n"
)  # data starts on line 4
IMAGES_HEADER = (
    "# Image list with two lines of data per image:\n"
    "#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n"
    "#   POINTS2D[] as (X, Y, POINT3D_ID)\n"
    "# Number of images: 2, mean observations per image: 1\n"
)  # data starts on line 5
CAMERAS = "1 PINHOLE 16 12 100 120 8 6\n2 SIMPLE_PINHOLE 16 12 50 8.5 6.5\n"
S = math.sqrt(0.5)  # cos 45° = sin 45°: the quaternion of 90° about y is (S, 0, S, 0)
IMAGES = f"7 1 0 0 0 0 0 5 2 b.png\n\n3 {S} 0 {S} 0 0.5 -1 6 1 a.png\n1.5 2.5 -1 10 11 4\n"


def write_png(path: Path, pixels: np.ndarray) -> None:
    """Write (H, W) gray or (H, W, 3) RGB, uint8 or uint16, as a PNG (stdlib only)."""
    a = np.asarray(pixels)
    color = {2: 0, 3: 2}[a.ndim]
    depth = 16 if a.dtype == np.uint16 else 8
    height, width = a.shape[:2]
    data = a.astype(">u2" if depth == 16 else "u1").reshape(height, -1)
    raw = b"".join(b"\x00" + row.tobytes() for row in data)

    def chunk(tag: bytes, body: bytes) -> bytes:
        crc = zlib.crc32(tag + body) & 0xFFFFFFFF
        return struct.pack(">I", len(body)) + tag + body + struct.pack(">I", crc)

    ihdr = struct.pack(">IIBBBBB", width, height, depth, color, 0, 0, 0)
    path.write_bytes(
        b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b"")
    )


def rgb(width: int = 16, height: int = 12, dtype: type = np.uint8) -> np.ndarray:
    """A deterministic (H, W, 3) test image."""
    values = np.arange(height * width * 3).reshape(height, width, 3) * 7 % 256
    return values.astype(dtype) * (257 if dtype == np.uint16 else 1)


def make_model(
    root: Path,
    cameras: str = CAMERAS,
    images: str = IMAGES,
    files: dict[str, np.ndarray] | None = None,
    masks: dict[str, np.ndarray] | None = None,
) -> Path:
    """Write sparse/{cameras,images}.txt, images/ and optionally masks/ under `root`."""
    (root / "sparse").mkdir()
    (root / "images").mkdir()
    # Bytes, not text: the line endings must be exactly those given (CRLF is tested).
    (root / "sparse" / "cameras.txt").write_bytes((CAMERAS_HEADER + cameras).encode())
    (root / "sparse" / "images.txt").write_bytes((IMAGES_HEADER + images).encode())
    if files is None:
        files = {"a.png": rgb(), "b.png": rgb()}
    for name, pixels in files.items():
        write_png(root / "images" / name, pixels)
    if masks is not None:
        (root / "masks").mkdir()
        for name, pixels in masks.items():
            write_png(root / "masks" / name, pixels)
    return root


def read(root: Path, masks: bool = False) -> list:
    return read_colmap(root / "sparse", root / "images", root / "masks" if masks else None)


# The distortion coefficients (k1 k2 p1 p2) of the OPENCV cameras of the distortion tests.
OPENCV = (0.1, 0.01, 0.002, -0.001)
