"""Tests of the COLMAP model reader (vdtex.io.read_colmap): text and binary models, and the
undistortion of SIMPLE_RADIAL / RADIAL / OPENCV photos (vdtex.io.undistort)."""

from __future__ import annotations

import math
import re
import struct
import zlib
from pathlib import Path

import numpy as np
import pytest

import vdtex
from vdtex import Camera, CameraError, FormatError
from vdtex.io import Distortion, ViewRecord, read_colmap, undistort_image

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"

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


def test_pinhole_and_simple_pinhole_give_their_intrinsics(tmp_path: Path) -> None:
    views = read(make_model(tmp_path))
    by_name = {v.name: v for v in views}
    assert isinstance(by_name["a.png"].camera, Camera)
    np.testing.assert_array_equal(by_name["a.png"].camera.K, [[100, 0, 8], [0, 120, 6], [0, 0, 1]])
    np.testing.assert_array_equal(by_name["b.png"].camera.K, [[50, 0, 8.5], [0, 50, 6.5], [0, 0, 1]])
    assert by_name["a.png"].camera.size == (16, 12)


def test_records_follow_images_txt_order_not_ids(tmp_path: Path) -> None:
    views = read(make_model(tmp_path))
    assert [v.name for v in views] == ["b.png", "a.png"]
    assert all(isinstance(v, ViewRecord) for v in views)
    assert views[0].image_path == tmp_path / "images" / "b.png"
    assert views[0].mask_path is None
    assert repr(views[0]) == "ViewRecord(name='b.png', size=16x12, mask=None)"


def test_quaternion_of_90_degrees_about_y_and_projection(tmp_path: Path) -> None:
    camera = read(make_model(tmp_path))[1].camera
    np.testing.assert_allclose(camera.R, [[0, 0, 1], [0, 1, 0], [-1, 0, 0]], atol=1e-15)
    np.testing.assert_array_equal(camera.t, [0.5, -1, 6])
    # x_cam = R (1, 2, 3) + t = (3, 2, -1) + (0.5, -1, 6) = (3.5, 1, 5)
    # u = 100 * 3.5 / 5 + 8 = 78, v = 120 * 1 / 5 + 6 = 30, depth 5
    pixels, depth = camera.project(np.array([[1.0, 2.0, 3.0]]))
    np.testing.assert_allclose(pixels, [[78.0, 30.0]], atol=1e-12)
    np.testing.assert_allclose(depth, [5.0], atol=1e-12)
    np.testing.assert_allclose(camera.position, -camera.R.T @ camera.t, atol=1e-12)


def test_quaternion_is_normalised_and_its_sign_does_not_matter(tmp_path: Path) -> None:
    c = -2 * S
    images = f"1 {c} 0 {c} 0 0.5 -1 6 1 a.png\n\n"
    camera = read(make_model(tmp_path, images=images))[0].camera
    np.testing.assert_allclose(camera.R, [[0, 0, 1], [0, 1, 0], [-1, 0, 0]], atol=1e-15)


def test_general_quaternion_gives_a_rotation(tmp_path: Path) -> None:
    images = "1 0.3 -0.5 0.2 0.7 0 0 1 1 a.png\n\n"
    R = read(make_model(tmp_path, images=images))[0].camera.R
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-14)
    assert np.linalg.det(R) == pytest.approx(1.0)
    # The rotation axis (x, y, z) is left unchanged.
    axis = np.array([-0.5, 0.2, 0.7])
    np.testing.assert_allclose(R @ axis, axis, atol=1e-14)


@pytest.mark.parametrize(
    "images",
    [
        "1 1 0 0 0 0 0 5 1 a.png\n\n2 1 0 0 0 0 0 6 1 b.png\n\n",  # as COLMAP writes it
        "1 1 0 0 0 0 0 5 1 a.png\n1 2 3\n2 1 0 0 0 0 0 6 1 b.png\n4.5 5.5 -1 6 7 8\n",
        "1 1 0 0 0 0 0 5 1 a.png\n\n\n\n2 1 0 0 0 0 0 6 1 b.png\n\n",  # blank lines between
        "1 1 0 0 0 0 0 5 1 a.png\n   \n# comment\n2 1 0 0 0 0 0 6 1 b.png\n",  # no last line
        "1 1 0 0 0 0 0 5 1 a.png\r\n\r\n2 1 0 0 0 0 0 6 1 b.png\r\n\r\n",  # CRLF
    ],
    ids=["empty", "content", "extra-blank", "eof", "crlf"],
)
def test_points2d_lines_may_be_empty_or_hold_points(tmp_path: Path, images: str) -> None:
    views = read(make_model(tmp_path, images=images))
    assert [v.name for v in views] == ["a.png", "b.png"]
    assert [float(v.camera.t[2]) for v in views] == [5.0, 6.0]


def test_empty_images_txt_gives_no_views(tmp_path: Path) -> None:
    assert read(make_model(tmp_path, images="")) == []


def test_image_decodes_lazily_to_rgb(tmp_path: Path) -> None:
    gray = (np.arange(12 * 16).reshape(12, 16) % 256).astype(np.uint8)
    root = make_model(tmp_path, files={"a.png": rgb(), "b.png": gray})
    b, a = read(root)
    image = a.image
    assert image.shape == (12, 16, 3) and image.dtype == np.uint8
    np.testing.assert_array_equal(image, rgb())
    np.testing.assert_array_equal(b.image, np.repeat(gray[..., None], 3, axis=2))
    # Decoded on each access: a changed file is seen.
    write_png(root / "images" / "a.png", rgb()[::-1].copy())
    np.testing.assert_array_equal(a.image, rgb()[::-1])


@pytest.mark.parametrize("mask_name", ["a.png", "a.jpg.png", "a.jpg"])
def test_mask_becomes_alpha(tmp_path: Path, mask_name: str) -> None:
    mask = np.zeros((12, 16), np.uint8)
    mask[3:9, 4:12] = 255
    mask[0, 0] = 17
    images = "1 1 0 0 0 0 0 5 1 a.jpg\n\n"
    root = make_model(tmp_path, images=images, files={"a.jpg": rgb()}, masks={mask_name: mask})
    # a.jpg is a PNG in disguise (the decoder goes by content); masks are looked up as
    # stem(NAME).png = a.png, then NAME.png = a.jpg.png, then NAME = a.jpg.
    (view,) = read(root, masks=True)
    assert view.mask_path == root / "masks" / mask_name
    image = view.image
    assert image.shape == (12, 16, 4) and image.dtype == np.uint8
    np.testing.assert_array_equal(image[..., :3], rgb())
    np.testing.assert_array_equal(image[..., 3], mask)


def test_mask_lookup_prefers_the_stem(tmp_path: Path) -> None:
    images = "1 1 0 0 0 0 0 5 1 a.jpg\n\n"
    empty = np.zeros((12, 16), np.uint8)
    masks = {"a.jpg": empty, "a.jpg.png": empty, "a.png": empty}
    root = make_model(tmp_path, images=images, files={"a.jpg": rgb()}, masks=masks)
    assert read(root, masks=True)[0].mask_path == root / "masks" / "a.png"
    (root / "masks" / "a.png").unlink()
    assert read(root, masks=True)[0].mask_path == root / "masks" / "a.jpg.png"


def test_mask_with_the_image_name_and_channels_takes_the_first(tmp_path: Path) -> None:
    mask = np.zeros((12, 16, 3), np.uint8)
    mask[2:5, 2:5, 0] = 255
    mask[..., 1] = 9
    images = "1 1 0 0 0 0 0 5 1 a.png\n\n"
    root = make_model(tmp_path, images=images, masks={"a.png": mask})
    (view,) = read(root, masks=True)
    np.testing.assert_array_equal(view.image[..., 3], mask[..., 0])


def test_mask_is_scaled_for_16_bit_images(tmp_path: Path) -> None:
    mask = np.zeros((12, 16), np.uint8)
    mask[1:4, :] = 255
    mask[5, 5] = 2
    images = "1 1 0 0 0 0 0 5 1 a.png\n\n"
    photo = rgb(dtype=np.uint16)
    root = make_model(tmp_path, images=images, files={"a.png": photo}, masks={"a.png": mask})
    image = read(root, masks=True)[0].image
    assert image.dtype == np.uint16 and image.shape == (12, 16, 4)
    np.testing.assert_array_equal(image[..., :3], photo)
    np.testing.assert_array_equal(image[..., 3], mask.astype(np.uint16) * 257)


def test_records_are_frozen(tmp_path: Path) -> None:
    view = read(make_model(tmp_path))[0]
    with pytest.raises(AttributeError):
        view.name = "other"  # type: ignore[misc]


# --- errors -----------------------------------------------------------------------------


def test_missing_folders_and_files(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="nowhere"):
        read_colmap(tmp_path / "nowhere", tmp_path)
    root = make_model(tmp_path)
    with pytest.raises(FileNotFoundError, match="no-images"):
        read_colmap(root / "sparse", root / "no-images")
    with pytest.raises(FileNotFoundError, match="no-masks"):
        read_colmap(root / "sparse", root / "images", root / "no-masks")
    (root / "sparse" / "images.txt").unlink()
    with pytest.raises(FileNotFoundError, match=r"images\.txt"):
        read(root)
    (root / "sparse" / "cameras.txt").unlink()
    with pytest.raises(FileNotFoundError, match=r"cameras\.txt"):
        read(root)


ONE_IMAGE = "1 1 0 0 0 0 0 5 1 a.png\n\n"


@pytest.mark.parametrize(
    ("cameras", "match"),
    [
        ("1 PINHOLE 16 12 100 120 8\n", r"cameras\.txt:4: expected 8 fields for PINHOLE.* got 7"),
        ("1 SIMPLE_PINHOLE 16 12 50 8 6 0\n", r"cameras\.txt:4: expected 7 fields .* got 8"),
        ("1\n", r"cameras\.txt:4: expected CAMERA_ID MODEL"),
        ("1 PINHOLE 16 12 1OO 120 8 6\n", r"cameras\.txt:4: fx must be a finite number.*'1OO'"),
        ("1 PINHOLE 16 12 nan 120 8 6\n", r"cameras\.txt:4: fx must be a finite number"),
        ("x PINHOLE 16 12 100 120 8 6\n", r"cameras\.txt:4: CAMERA_ID must be an integer.*'x'"),
        ("1 PINHOLE 16.5 12 100 120 8 6\n", r"cameras\.txt:4: WIDTH must be an integer"),
        ("1 PINHOLE 0 12 100 120 8 6\n", r"cameras\.txt:4: WIDTH and HEIGHT must be positive"),
        ("1 PINHOLE 16 -12 100 120 8 6\n", r"cameras\.txt:4: WIDTH and HEIGHT must be positive"),
        ("1 PINHOLE 16 12 100 -120 8 6\n", r"cameras\.txt:4: focal length must be positive"),
        ("1 SIMPLE_PINHOLE 16 12 0 8 6\n", r"cameras\.txt:4: focal length must be positive"),
        (
            "1 OPENCV_FISHEYE 16 12 100 100 8 6 0 0 0 0\n",
            r"cameras\.txt:4: camera model OPENCV_FISHEYE is not supported; "
            r"supported models: SIMPLE_PINHOLE, PINHOLE, SIMPLE_RADIAL, RADIAL, OPENCV",
        ),
        ("1 FULL_OPENCV 16 12 100\n", r"cameras\.txt:4: camera model FULL_OPENCV is not supported"),
        ("1 FOV 16 12 100 100 8 6 0.1\n", r"cameras\.txt:4: camera model FOV is not supported"),
        ("1 FISHEYE 16 12 100 8 6\n", r"cameras\.txt:4: unknown camera model 'FISHEYE'; supported models: SIMPLE_"),
        ("1 SIMPLE_RADIAL 16 12 100 8 6\n", r"cameras\.txt:4: expected 8 fields for SIMPLE_RADIAL .*k\), got 7"),
        ("1 RADIAL 16 12 100 8 6 0.1\n", r"cameras\.txt:4: expected 9 fields for RADIAL .*k1 k2\), got 8"),
        ("1 OPENCV 16 12 100 100 8 6 0 0 0\n", r"cameras\.txt:4: expected 12 fields for OPENCV .* got 11"),
        ("1 OPENCV 16 12 100 100 8 6 0 nan 0 0\n", r"cameras\.txt:4: k2 must be a finite number, got 'nan'"),
        ("1 RADIAL 16 12 -1 8 6 0.1 0\n", r"cameras\.txt:4: focal length must be positive, got f = -1\.0"),
        (
            "1 PINHOLE 16 12 100 120 8 6\n1 PINHOLE 16 12 100 120 8 6\n",
            r"cameras\.txt:5: duplicate CAMERA_ID 1 \(first defined on line 4\)",
        ),
    ],
)
def test_bad_cameras_txt(tmp_path: Path, cameras: str, match: str) -> None:
    root = make_model(tmp_path, cameras=cameras, images=ONE_IMAGE)
    with pytest.raises(FormatError, match=match):
        read(root)


@pytest.mark.parametrize(
    ("images", "match"),
    [
        ("1 1 0 0 0 0 0 5 1\n\n", r"images\.txt:5: expected 10 fields \(IMAGE_ID QW .* got 9"),
        ("1 1 0 0 0 0 0 5 1 a b.png\n\n", r"images\.txt:5: expected 10 fields .* got 11"),
        ("1 1 x 0 0 0 0 5 1 a.png\n\n", r"images\.txt:5: QX must be a finite number.*'x'"),
        ("1 1 0 0 0 0 0 inf 1 a.png\n\n", r"images\.txt:5: TZ must be a finite number"),
        ("1.0 1 0 0 0 0 0 5 1 a.png\n\n", r"images\.txt:5: IMAGE_ID must be an integer"),
        ("1 1 0 0 0 0 0 5 c a.png\n\n", r"images\.txt:5: CAMERA_ID must be an integer"),
        (
            "1 0 0 0 0 0 0 5 1 a.png\n\n",
            r"images\.txt:5: quaternion QW QX QY QZ = 0.0 0.0 0.0 0.0 has zero length",
        ),
        (
            "1 1 0 0 0 0 0 5 7 a.png\n\n",
            r"images\.txt:5: image 'a.png' refers to CAMERA_ID 7, which is not in .*cameras\.txt"
            r" \(camera ids there: 1, 2\)",
        ),
        (
            ONE_IMAGE + "1 1 0 0 0 0 0 6 1 b.png\n\n",
            r"images\.txt:7: duplicate IMAGE_ID 1 \(first used on line 5\)",
        ),
        (  # POINTS2D line missing: the next image line is taken as POINTS2D and refused
            "1 1 0 0 0 0 0 5 1 a.png\n2 1 0 0 0 0 0 6 1 b.png\n",
            r"images\.txt:6: expected the POINTS2D line of the image on line 5.* got 10 fields",
        ),
        ("1 1 0 0 0 0 0 5 1 a.png\n1 2\n", r"images\.txt:6: expected the POINTS2D line"),
        ("1 1 0 0 0 0 0 5 1 a.png\n1 2 z\n", r"images\.txt:6: .*POINTS2D.*unparsable"),
    ],
)
def test_bad_images_txt(tmp_path: Path, images: str, match: str) -> None:
    root = make_model(tmp_path, images=images)
    with pytest.raises(FormatError, match=match):
        read(root)


def test_tiny_quaternion_still_normalises(tmp_path: Path) -> None:
    images = "1 1e-300 0 0 0 0 0 5 1 a.png\n\n"
    (view,) = read(make_model(tmp_path, images=images))
    np.testing.assert_allclose(view.camera.R, np.eye(3), atol=1e-15)


def test_camera_error_is_wrapped_with_both_lines(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # COLMAP input that passes the reader's own checks always makes a valid Camera, so make
    # Camera refuse to check the wrapping.
    import vdtex.io.colmap as colmap

    def refuse(*args: object, **kwargs: object) -> Camera:
        raise CameraError("refused for the test")

    monkeypatch.setattr(colmap, "Camera", refuse)
    root = make_model(tmp_path, images=ONE_IMAGE)
    match = r"images\.txt:5: invalid camera for image 'a.png' \(CAMERA_ID 1, .*cameras\.txt:4\)"
    with pytest.raises(FormatError, match=match + ": refused for the test"):
        read(root)


def test_missing_image_file(tmp_path: Path) -> None:
    root = make_model(tmp_path, files={"a.png": rgb()})
    with pytest.raises(FileNotFoundError, match=r"images\.txt:5: image 'b.png' not found: .*b\.png"):
        read(root)


def test_missing_mask_names_the_image_and_the_paths_tried(tmp_path: Path) -> None:
    images = "1 1 0 0 0 0 0 5 1 a.jpg\n\n"
    root = make_model(tmp_path, images=images, files={"a.jpg": rgb()}, masks={})
    match = r"images\.txt:5: no mask for image 'a.jpg'; tried .*a\.png, .*a\.jpg\.png, .*a\.jpg$"
    with pytest.raises(FileNotFoundError, match=match):
        read(root, masks=True)


def test_image_size_differs_from_camera(tmp_path: Path) -> None:
    root = make_model(tmp_path, images=ONE_IMAGE, files={"a.png": rgb(width=20)})
    (view,) = read(root)  # checked at decode time only
    with pytest.raises(FormatError, match=r"a\.png: image is 20x12 pixels .* camera .* is 16x12"):
        _ = view.image


def test_mask_size_differs_from_image(tmp_path: Path) -> None:
    root = make_model(tmp_path, images=ONE_IMAGE, masks={"a.png": np.zeros((12, 15), np.uint8)})
    (view,) = read(root, masks=True)
    match = r"masks.a\.png: mask is 15x12 pixels but its image .*a\.png is 16x12"
    with pytest.raises(FormatError, match=match):
        _ = view.image


# --- binary models ----------------------------------------------------------------------

MODEL_IDS = {"SIMPLE_PINHOLE": 0, "PINHOLE": 1, "SIMPLE_RADIAL": 2, "RADIAL": 3, "OPENCV": 4, "OPENCV_FISHEYE": 5}
BinCamera = tuple[int, int, int, int, list[float]]  # CAMERA_ID, MODEL_ID, WIDTH, HEIGHT, PARAMS
BinImage = tuple[int, list[float], list[float], int, bytes, list[tuple[float, float, int]]]


def cameras_bin(cameras: list[BinCamera], count: int | None = None) -> bytes:
    """cameras.bin as COLMAP writes it (little-endian; `count` overrides num_cameras)."""
    out = struct.pack("<Q", len(cameras) if count is None else count)
    for camera_id, model_id, width, height, params in cameras:
        out += struct.pack("<IiQQ", camera_id, model_id, width, height)
        out += struct.pack(f"<{len(params)}d", *params)
    return out


def images_bin(images: list[BinImage], count: int | None = None) -> bytes:
    """images.bin as COLMAP writes it (`count` overrides num_reg_images)."""
    out = struct.pack("<Q", len(images) if count is None else count)
    for image_id, q, t, camera_id, name, points in images:
        out += struct.pack("<I4d3dI", image_id, *q, *t, camera_id) + name + b"\0"
        out += struct.pack("<Q", len(points)) + b"".join(struct.pack("<ddq", *p) for p in points)
    return out


# The model of CAMERAS / IMAGES above, in binary.
BIN_CAMERAS: list[BinCamera] = [(1, 1, 16, 12, [100, 120, 8, 6]), (2, 0, 16, 12, [50, 8.5, 6.5])]
BIN_IMAGES: list[BinImage] = [
    (7, [1, 0, 0, 0], [0, 0, 5], 2, b"b.png", []),
    (3, [S, 0, S, 0], [0.5, -1, 6], 1, b"a.png", [(1.5, 2.5, -1), (10, 11, 4)]),
]


def make_bin_model(root: Path, cameras: bytes | None = None, images: bytes | None = None, text: bool = False) -> Path:
    """make_model, plus sparse/{cameras,images}.bin; the .txt files are removed unless `text`."""
    make_model(root)
    sparse = root / "sparse"
    (sparse / "cameras.bin").write_bytes(cameras_bin(BIN_CAMERAS) if cameras is None else cameras)
    (sparse / "images.bin").write_bytes(images_bin(BIN_IMAGES) if images is None else images)
    if not text:
        (sparse / "cameras.txt").unlink()
        (sparse / "images.txt").unlink()
    return root


def assert_same_views(a: list[ViewRecord], b: list[ViewRecord]) -> None:
    assert [v.name for v in a] == [v.name for v in b]
    for x, y in zip(a, b):
        assert x.camera == y.camera  # K, R, t and size exactly
        assert x.image_path == y.image_path and x.mask_path == y.mask_path


def test_binary_model_gives_the_same_views_as_text(tmp_path: Path) -> None:
    root = make_bin_model(tmp_path, text=True)
    text = read_colmap(root / "sparse", root / "images", model_format="text")
    binary = read_colmap(root / "sparse", root / "images", model_format="binary")
    assert_same_views(text, binary)
    assert [v.name for v in binary] == ["b.png", "a.png"]
    pixels, depth = binary[1].camera.project(np.array([[1.0, 2.0, 3.0]]))
    np.testing.assert_allclose(pixels, [[78.0, 30.0]], atol=1e-12)  # as computed by hand above
    np.testing.assert_allclose(depth, [5.0], atol=1e-12)
    np.testing.assert_array_equal(binary[0].camera.K, [[50, 0, 8.5], [0, 50, 6.5], [0, 0, 1]])


def test_auto_prefers_the_binary_model(tmp_path: Path) -> None:
    images = [(7, [1, 0, 0, 0], [0, 0, 9], 2, b"b.png", [])]
    root = make_bin_model(tmp_path, images=images_bin(images), text=True)
    (view,) = read(root)
    assert view.camera.t[2] == 9.0
    assert [v.camera.t[2] for v in read_colmap(root / "sparse", root / "images", model_format="text")] == [5, 6]
    (root / "sparse" / "images.bin").unlink()  # an incomplete binary pair: the text one is read
    assert len(read(root)) == 2


def test_incomplete_model_pairs(tmp_path: Path) -> None:
    root = make_bin_model(tmp_path)
    (root / "sparse" / "images.bin").rename(root / "sparse" / "images.txt")
    with pytest.raises(
        FileNotFoundError, match=r"expected cameras\.txt \+ images\.txt or .* found cameras\.bin, images\.txt"
    ):
        read(root)
    with pytest.raises(FileNotFoundError, match=r"COLMAP model file not found: .*images\.bin"):
        read_colmap(root / "sparse", root / "images", model_format="binary")
    with pytest.raises(FileNotFoundError, match=r"COLMAP model file not found: .*cameras\.txt"):
        read_colmap(root / "sparse", root / "images", model_format="text")
    with pytest.raises(ValueError, match="model_format must be"):
        read_colmap(root / "sparse", root / "images", model_format="bin")  # type: ignore[arg-type]


def test_binary_ids_points2d_and_masks(tmp_path: Path) -> None:
    points = [(0.5, 0.5, 2**63 - 1)] * 1000
    images = [(2**32 - 1, [1, 0, 0, 0], [0, 0, 5], 2**31 + 5, "é.png".encode(), points)]
    cameras = [(2**31 + 5, 1, 16, 12, [100, 120, 8, 6])]
    root = make_bin_model(tmp_path, cameras_bin(cameras), images_bin(images))
    write_png(root / "images" / "é.png", rgb())
    (root / "masks").mkdir()
    write_png(root / "masks" / "é.png", np.full((12, 16), 255, np.uint8))
    (view,) = read(root, masks=True)
    assert view.name == "é.png" and view.mask_path == root / "masks" / "é.png"
    assert view.image.shape == (12, 16, 4)


A_IMAGE = (1, [1.0, 0, 0, 0], [0, 0, 5.0], 1, b"a.png", [])
CAM_BYTES = cameras_bin(BIN_CAMERAS)  # 8 + 56 + 48 bytes: camera 2 starts at byte 64
IMG_BYTES = images_bin(BIN_IMAGES)  # image 1: bytes 8-86 (64 + 6 NAME + 8), image 2: 86-212


@pytest.mark.parametrize(
    ("data", "match"),
    [
        (
            b"",
            r"cameras\.bin: byte 0: truncated: expected num_cameras \(uint64\) \(8 bytes\) but the file ends at byte 0",
        ),
        (CAM_BYTES[:5], r"cameras\.bin: byte 0: truncated: expected num_cameras"),
        (CAM_BYTES[:8], r"cameras\.bin: byte 8: truncated: the file ends after 0 camera\(s\) but num_cameras .* is 2"),
        (
            CAM_BYTES[:64],
            r"cameras\.bin: byte 64: truncated: the file ends after 1 camera\(s\) but num_cameras .* is 2",
        ),
        (CAM_BYTES[:70], r"cameras\.bin: byte 64: truncated: expected CAMERA_ID \(uint32\) and MODEL_ID .*camera 2"),
        (
            CAM_BYTES[:74],
            r"cameras\.bin: byte 72: truncated: expected WIDTH and HEIGHT \(uint64\) of camera 2 \(16 bytes\) "
            r"but the file ends at byte 74",
        ),
        (
            CAM_BYTES[:-1],
            r"cameras\.bin: byte 88: truncated: expected the 3 parameters of camera 2 \(SIMPLE_PINHOLE: f cx cy\) "
            r"\(24 bytes\) but the file ends at byte 111",
        ),
        (
            cameras_bin(BIN_CAMERAS, count=3),
            r"cameras\.bin: byte 112: truncated: the file ends after 2 camera\(s\) but num_cameras \(byte 0\) is 3",
        ),
        (
            cameras_bin(BIN_CAMERAS, count=1),
            r"cameras\.bin: byte 64: 48 trailing byte\(s\) after the last of the 1 camera\(s\) that num_cameras",
        ),
        (CAM_BYTES + b"\0", r"cameras\.bin: byte 112: 1 trailing byte\(s\) after the last of the 2 camera\(s\)"),
        (
            cameras_bin([(1, 11 + 1, 16, 12, [])]),
            r"cameras\.bin: byte 8 \(camera 1 of 1\): unknown camera model id 12 of CAMERA_ID 1; "
            r"COLMAP's ids are 0 SIMPLE_PINHOLE, 1 PINHOLE, 2 SIMPLE_RADIAL, .*10 THIN_PRISM_FISHEYE",
        ),
        (cameras_bin([(1, -1, 16, 12, [])]), r"cameras\.bin: byte 8 \(camera 1 of 1\): unknown camera model id -1"),
        (
            cameras_bin([(1, 5, 16, 12, [100, 100, 8, 6, 0, 0, 0, 0])]),
            r"cameras\.bin: byte 8 \(camera 1 of 1\): camera model OPENCV_FISHEYE is not supported; "
            r"supported models: SIMPLE_PINHOLE, PINHOLE, SIMPLE_RADIAL, RADIAL, OPENCV",
        ),
        (
            cameras_bin([(1, 10, 16, 12, [100.0] * 12)]),
            r"camera 1 of 1\): camera model THIN_PRISM_FISHEYE is not supported",
        ),
        (
            cameras_bin([(1, 10, 16, 12, [100.0] * 11)]),
            r"byte 32: truncated: expected the 12 parameters of camera 1 \(THIN_PRISM_FISHEYE: fx fy",
        ),
        (
            cameras_bin([(1, 1, 16, 12, [100, math.inf, 8, 6])]),
            r"cameras\.bin: byte 8 \(camera 1 of 1\): parameter fy of CAMERA_ID 1 \(PINHOLE\) is inf",
        ),
        (
            cameras_bin([(1, 1, 0, 12, [100, 100, 8, 6])]),
            r"byte 8 \(camera 1 of 1\): WIDTH and HEIGHT must be positive",
        ),
        (cameras_bin([(1, 1, 16, 2**32, [100, 100, 8, 6])]), r"WIDTH and HEIGHT must be positive integers, got 16 x"),
        (
            cameras_bin([(1, 0, 16, 12, [0, 8, 6])]),
            r"byte 8 \(camera 1 of 1\): focal length must be positive, got f = 0",
        ),
        (
            cameras_bin([(1, 0, 16, 12, [50, 8, 6]), (1, 0, 16, 12, [50, 8, 6])]),
            r"cameras\.bin: byte 56 \(camera 2 of 2\): duplicate CAMERA_ID 1 \(first defined at .*cameras\.bin: "
            r"byte 8 \(camera 1 of 2\)\)",
        ),
    ],
    ids=lambda v: None if isinstance(v, bytes) else "",
)
def test_bad_cameras_bin(tmp_path: Path, data: bytes, match: str) -> None:
    root = make_bin_model(tmp_path, cameras=data, images=images_bin([A_IMAGE]))
    with pytest.raises(FormatError, match=match):
        read(root)


@pytest.mark.parametrize(
    ("data", "match"),
    [
        (IMG_BYTES[:7], r"images\.bin: byte 0: truncated: expected num_reg_images \(uint64\)"),
        (IMG_BYTES[:8], r"images\.bin: byte 8: truncated: the file ends after 0 image\(s\) but num_reg_images .* is 2"),
        (IMG_BYTES[:10], r"images\.bin: byte 8: truncated: expected IMAGE_ID \(uint32\) of image 1 \(4 bytes\)"),
        (IMG_BYTES[:30], r"images\.bin: byte 12: truncated: expected QW QX QY QZ \(double\) of image 1 \(32 bytes\)"),
        (IMG_BYTES[:60], r"images\.bin: byte 44: truncated: expected TX TY TZ \(double\) of image 1"),
        (IMG_BYTES[:70], r"images\.bin: byte 68: truncated: expected CAMERA_ID \(uint32\) of image 1"),
        (
            IMG_BYTES[:75],
            r"images\.bin: byte 72: truncated: expected the NAME of image 1 ending in a NUL byte but the file ends "
            r"at byte 75 without one",
        ),
        (IMG_BYTES[:86], r"images\.bin: byte 86: truncated: the file ends after 1 image\(s\) but num_reg_images"),
        (
            IMG_BYTES[:-10],
            r"images\.bin: byte 164: truncated: expected the 2 POINTS2D \(X, Y double, POINT3D_ID int64\) of image 2 "
            r"\(48 bytes\) but the file ends at byte 202",
        ),
        (
            images_bin(BIN_IMAGES, count=1),
            r"images\.bin: byte 86: 126 trailing byte\(s\) after the last of the 1 image",
        ),
        (images_bin(BIN_IMAGES, count=2**64 - 1), r"images\.bin: byte 212: truncated: the file ends after 2 image"),
        (images_bin([(1, [1, 0, 0, 0], [0, 0, 5], 1, b"", [])]), r"images\.bin: byte 72: the NAME of image 1 is empty"),
        (images_bin([(1, [1, 0, 0, 0], [0, 0, 5], 1, b"\xff.png", [])]), r"byte 72: the NAME of image 1 is not UTF-8"),
        (
            images_bin([(1, [1, 0, 0, 0], [0, math.nan, 5], 1, b"a.png", [])]),
            r"images\.bin: byte 8 \(image 1 of 1\): TY of image 'a\.png' must be a finite number, got nan",
        ),
        (
            images_bin([(1, [0, 0, 0, 0], [0, 0, 5], 1, b"a.png", [])]),
            r"images\.bin: byte 8 \(image 1 of 1\): quaternion QW QX QY QZ = 0\.0 0\.0 0\.0 0\.0 has zero length",
        ),
        (
            images_bin([(1, [1, 0, 0, 0], [0, 0, 5], 9, b"a.png", [])]),
            r"images\.bin: byte 8 \(image 1 of 1\): image 'a\.png' refers to CAMERA_ID 9, which is not in "
            r".*cameras\.bin \(camera ids there: 1, 2\)",
        ),
        (
            images_bin([A_IMAGE, A_IMAGE]),
            r"images\.bin: byte 86 \(image 2 of 2\): duplicate IMAGE_ID 1 \(first used at .*images\.bin: byte 8 "
            r"\(image 1 of 2\)\)",
        ),
    ],
    ids=lambda v: None if isinstance(v, bytes) else "",
)
def test_bad_images_bin(tmp_path: Path, data: bytes, match: str) -> None:
    root = make_bin_model(tmp_path, images=data)
    with pytest.raises(FormatError, match=match):
        read(root)


def test_missing_image_of_binary_model(tmp_path: Path) -> None:
    root = make_bin_model(tmp_path)
    (root / "images" / "a.png").unlink()
    with pytest.raises(FileNotFoundError, match=r"images\.bin: byte 86 \(image 2 of 2\): image 'a.png' not found"):
        read(root)


# --- distortion -------------------------------------------------------------------------

# A 64 x 48 photo, f = 100 (x), 110 (y), principal point (32, 24); pincushion distortion so that
# the corners of the undistorted image come from outside the photo.
W, H = 64, 48
OPENCV = (0.1, 0.01, 0.002, -0.001)  # k1 k2 p1 p2
K_DIST = np.array([[100.0, 0, 32], [0, 110, 24], [0, 0, 1]])


def distorted_model(root: Path, cameras: str, pixels: np.ndarray, mask: np.ndarray | None = None) -> ViewRecord:
    """A one-image text model, camera at the origin looking down +z."""
    images = "1 1 0 0 0 0 0 0 1 a.png\n\n"
    masks = None if mask is None else {"a.png": mask}
    root = make_model(root, cameras=cameras, images=images, files={"a.png": pixels}, masks=masks)
    (view,) = read(root, masks=mask is not None)
    return view


def undistort_points(xd: np.ndarray, yd: np.ndarray, k1: float, k2: float, p1: float, p2: float) -> tuple:
    """Inverse of COLMAP's OPENCV distortion by fixed-point iteration (independent of vdtex)."""
    x, y = xd.copy(), yd.copy()
    for _ in range(100):
        r2 = x * x + y * y
        radial = 1 + k1 * r2 + k2 * r2 * r2
        tx = 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
        ty = 2 * p2 * x * y + p1 * (r2 + 2 * y * y)
        x, y = (xd - tx) / radial, (yd - ty) / radial
    return x, y


def pattern(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """A smooth colour pattern of normalised camera coordinates, values in [20, 235]."""
    r = 128 + 100 * np.sin(5 * x + 1) * np.cos(4 * y)
    g = 128 + 100 * np.cos(6 * x - 3 * y)
    b = 128 + 100 * np.sin(4 * (x + y) ** 2)
    return np.stack([r, g, b], axis=-1)


def grid(width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """Pixel-centre coordinates (u, v), (H, W) each."""
    return np.meshgrid(np.arange(width) + 0.5, np.arange(height) + 0.5)


@pytest.mark.parametrize(
    ("line", "coeffs", "K"),
    [
        ("SIMPLE_RADIAL 64 48 100 32 24 0.4", (0.4, 0, 0, 0), [[100, 0, 32], [0, 100, 24], [0, 0, 1]]),
        ("RADIAL 64 48 100 32 24 0.4 0.05", (0.4, 0.05, 0, 0), [[100, 0, 32], [0, 100, 24], [0, 0, 1]]),
        ("OPENCV 64 48 100 110 32 24 0.4 0.05 0.004 -0.003", (0.4, 0.05, 0.004, -0.003), K_DIST),
    ],
    ids=["SIMPLE_RADIAL", "RADIAL", "OPENCV"],
)
def test_undistortion_recovers_an_analytically_distorted_image(
    tmp_path: Path, line: str, coeffs: tuple, K: list
) -> None:
    fx, fy, cx, cy = K[0][0], K[1][1], K[0][2], K[1][2]
    # The photo: at each distorted pixel centre, the pattern at the undistorted ray.
    ud, vd = grid(W, H)
    x, y = undistort_points((ud - cx) / fx, (vd - cy) / fy, *coeffs)
    photo = np.clip(np.rint(pattern(x, y)), 0, 255).astype(np.uint8)
    view = distorted_model(tmp_path, f"1 {line}\n", photo)
    model = line.split()[0]
    assert view.distortion == Distortion(model, coeffs[: {"SIMPLE_RADIAL": 1, "RADIAL": 2}.get(model, 4)])
    assert repr(view) == f"ViewRecord(name='a.png', size=64x48, mask=None, distortion={model})"
    np.testing.assert_array_equal(view.camera.K, K)
    assert view.camera.size == (W, H)

    image = view.image
    assert image.shape == (H, W, 4) and image.dtype == np.uint8
    # Expected: the pattern at each pinhole pixel centre's ray, where its source is in the photo.
    u, v = grid(W, H)
    xn, yn = (u - cx) / fx, (v - cy) / fy
    r2 = xn * xn + yn * yn
    k1, k2, p1, p2 = coeffs
    su = fx * (xn * (1 + k1 * r2 + k2 * r2 * r2) + 2 * p1 * xn * yn + p2 * (r2 + 2 * xn * xn)) + cx
    sv = fy * (yn * (1 + k1 * r2 + k2 * r2 * r2) + 2 * p2 * xn * yn + p1 * (r2 + 2 * yn * yn)) + cy
    inside = (su >= 0) & (su <= W) & (sv >= 0) & (sv <= H)
    assert 0.5 < inside.mean() < 0.99  # pincushion: the corners come from outside the photo
    np.testing.assert_array_equal(image[..., 3], np.where(inside, 255, 0))
    assert not image[~inside].any()
    # Away from the border (where the sample is clamped) bilinear interpolation of the 8-bit
    # photo is within 1.5 levels of the pattern.
    interior = (su >= 1) & (su <= W - 1) & (sv >= 1) & (sv <= H - 1)
    error = np.abs(image[..., :3].astype(float) - pattern(xn, yn))[interior]
    assert error.max() < 1.5, error.max()
    # Without undistortion the photo differs from the pattern by far more.
    assert np.abs(photo.astype(float) - pattern(xn, yn))[interior].max() > 5


def test_projection_through_the_distortion(tmp_path: Path) -> None:
    # X = (0.2, -0.1, 1) seen by the OPENCV camera at the origin. By hand: x = 0.2, y = -0.1,
    # r² = 0.05, radial = k1 r² + k2 r⁴ = 0.005025, xy = -0.02;
    # xd = 0.2 + 0.2·0.005025 + 2·0.002·(-0.02) - 0.001·(0.05 + 2·0.04) = 0.200795
    # yd = -0.1 - 0.1·0.005025 + 2·(-0.001)·(-0.02) + 0.002·(0.05 + 2·0.01) = -0.1003225
    # distorted pixel (100·xd + 32, 110·yd + 24) = (52.0795, 12.964525); pinhole pixel (52, 13).
    point, distorted = np.array([[0.2, -0.1, 1.0]]), np.array([52.0795, 12.964525])
    # The photo: a small Gaussian spot at the distorted pixel.
    ud, vd = grid(W, H)
    spot = 250 * np.exp(-((ud - distorted[0]) ** 2 + (vd - distorted[1]) ** 2) / (2 * 1.2**2))
    photo = np.repeat(np.rint(spot)[..., None], 3, axis=2).astype(np.uint8)
    view = distorted_model(tmp_path, "1 OPENCV 64 48 100 110 32 24 0.1 0.01 0.002 -0.001\n", photo)
    pixels, depth = view.camera.project(point)
    np.testing.assert_allclose(pixels, [[52.0, 13.0]], atol=1e-12)
    np.testing.assert_allclose(depth, [1.0])
    assert view.distortion is not None
    np.testing.assert_allclose(view.distortion.distort_pixels(view.camera.K, pixels), [distorted], atol=1e-12)
    np.testing.assert_allclose(view.distortion.distort(point[:, :2]), [[0.200795, -0.1003225]], atol=1e-15)
    # The spot's centroid in the undistorted image is at the pinhole projection.
    weight = view.image[..., 0].astype(float)
    u, v = grid(W, H)
    centroid = [(weight * u).sum() / weight.sum(), (weight * v).sum() / weight.sum()]
    np.testing.assert_allclose(centroid, pixels[0], atol=0.05)


def test_distorted_mask_is_resampled_by_nearest_neighbour(tmp_path: Path) -> None:
    mask = np.zeros((H, W), np.uint8)
    mask[10:40, 5:30] = 255
    mask[20, 20] = 17  # not binary: kept as it is
    photo = np.full((H, W, 3), 200, np.uint8)
    view = distorted_model(tmp_path, "1 RADIAL 64 48 100 32 24 0.1 0.01\n", photo, mask)
    image = view.image
    u, v = grid(W, H)
    xn, yn = (u - 32) / 100, (v - 24) / 100
    r2 = xn * xn + yn * yn
    su, sv = (xn * (1 + 0.1 * r2 + 0.01 * r2 * r2)) * 100 + 32, (yn * (1 + 0.1 * r2 + 0.01 * r2 * r2)) * 100 + 24
    inside = (su >= 0) & (su <= W) & (sv >= 0) & (sv <= H)
    nearest = mask[np.clip(sv.astype(int), 0, H - 1), np.clip(su.astype(int), 0, W - 1)]
    np.testing.assert_array_equal(image[..., 3], np.where(inside, nearest, 0))
    assert set(np.unique(image[..., 3])) == {0, 17, 255}
    assert (image[..., :3][inside] == 200).all()


def test_sixteen_bit_distorted_photo(tmp_path: Path) -> None:
    photo = np.full((H, W, 3), 40000, np.uint16)
    view = distorted_model(tmp_path, "1 SIMPLE_RADIAL 64 48 100 32 24 -0.05\n", photo)
    image = view.image
    assert image.dtype == np.uint16 and image.shape == (H, W, 4)
    assert (image[..., :3] == 40000).all() and (image[..., 3] == 65535).all()  # barrel: all inside


def test_zero_coefficients_are_a_pinhole(tmp_path: Path) -> None:
    cameras = "1 OPENCV 16 12 100 120 8 6 0 0 0 0\n2 SIMPLE_RADIAL 16 12 50 8.5 6.5 0\n"
    views = read(make_model(tmp_path, cameras=cameras))
    assert [v.distortion for v in views] == [None, None]
    np.testing.assert_array_equal(views[1].camera.K, [[100, 0, 8], [0, 120, 6], [0, 0, 1]])
    assert views[1].image.shape == (12, 16, 3)


def test_binary_distorted_model_matches_text(tmp_path: Path) -> None:
    cameras = "1 OPENCV 16 12 100 120 8 6 0.1 0.01 0.002 -0.001\n2 RADIAL 16 12 50 8.5 6.5 -0.2 0.05\n"
    (tmp_path / "t").mkdir()
    text_root = make_model(tmp_path / "t", cameras=cameras)
    bin_cameras = [(1, 4, 16, 12, [100, 120, 8, 6, *OPENCV]), (2, 3, 16, 12, [50, 8.5, 6.5, -0.2, 0.05])]
    (tmp_path / "b").mkdir()
    bin_root = make_bin_model(tmp_path / "b", cameras=cameras_bin(bin_cameras))
    text, binary = read(text_root), read(bin_root)
    assert [v.name for v in text] == [v.name for v in binary]
    for a, b in zip(text, binary):
        assert a.camera == b.camera and a.distortion == b.distortion
        np.testing.assert_array_equal(a.image, b.image)
    assert binary[0].distortion == Distortion("RADIAL", (-0.2, 0.05))


def test_undistortion_map_is_cached_per_intrinsics(tmp_path: Path) -> None:
    from vdtex.io import undistort

    undistort._map.cache_clear()
    view = distorted_model(tmp_path, "1 OPENCV 64 48 100 110 32 24 0.1 0.01 0.002 -0.001\n", rgb(W, H))
    first = view.image
    np.testing.assert_array_equal(view.image, first)
    info = undistort._map.cache_info()
    assert (info.misses, info.hits) == (1, 1)


def test_undistort_image_directly() -> None:
    distortion = Distortion("OPENCV", OPENCV)
    photo = np.zeros((H, W, 4), np.float32)
    photo[..., :3] = 0.25
    photo[..., 3] = 1.0
    photo[:, :10, 3] = 0.0
    out = undistort_image(photo, K_DIST, distortion)
    assert out.dtype == np.float32 and out.shape == (H, W, 4)
    assert set(np.unique(out[..., 3])) == {0.0, 1.0}
    np.testing.assert_allclose(out[..., :3][out[..., 3] > 0], 0.25, rtol=1e-6)
    boolean = undistort_image(photo[..., :3], K_DIST, distortion, mask=np.ones((H, W), bool))
    assert set(np.unique(boolean[..., 3])) == {0.0, 1.0}
    with pytest.raises(ValueError, match=r"image must have shape \(H, W, 3\) or \(H, W, 4\)"):
        undistort_image(photo[..., 0], K_DIST, distortion)
    with pytest.raises(TypeError, match="image must be uint8, uint16 or float32"):
        undistort_image(photo.astype(np.float64), K_DIST, distortion)
    with pytest.raises(ValueError, match=r"mask must have shape \(48, 64\)"):
        undistort_image(photo, K_DIST, distortion, mask=np.ones((48, 63), bool))
    with pytest.raises(TypeError, match="mask must be bool or float32 like the image, got uint8"):
        undistort_image(photo, K_DIST, distortion, mask=np.ones((48, 64), np.uint8))
    with pytest.raises(ValueError, match=r"K must be \[\[fx, 0, cx\]"):
        undistort_image(photo, [[100, 1, 32], [0, 110, 24], [0, 0, 1]], distortion)


def test_strong_barrel_distortion_is_cut_where_the_lens_folds() -> None:
    # r_d = r (1 - 0.5 r²) stops increasing at r² = 2/3: beyond, rays would fold back inside.
    distortion = Distortion("SIMPLE_RADIAL", (-0.5,))
    K = [[20.0, 0, 32], [0, 20, 24], [0, 0, 1]]
    out = undistort_image(np.full((H, W, 3), 9, np.uint8), K, distortion)
    u, v = grid(W, H)
    r2 = ((u - 32) / 20) ** 2 + ((v - 24) / 20) ** 2
    np.testing.assert_array_equal(out[..., 3] > 0, r2 < 2 / 3)


@pytest.mark.parametrize(
    ("model", "coeffs", "match"),
    [
        ("OPENCV_FISHEYE", (0, 0, 0, 0), r"distortion model 'OPENCV_FISHEYE' is not supported; supported: SIMPLE_RAD"),
        ("RADIAL", (0.1,), r"RADIAL has 2 distortion coefficient\(s\) \(k1, k2\), got 1"),
        ("SIMPLE_RADIAL", (math.nan,), "coefficients must be finite"),
    ],
)
def test_bad_distortion(model: str, coeffs: tuple, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        Distortion(model, coeffs)


def test_distortion_api() -> None:
    d = Distortion("RADIAL", (0.1, 0))
    assert d == Distortion("RADIAL", (0.1, 0.0)) and hash(d) == hash(Distortion("RADIAL", (0.1, 0.0)))
    assert not d.is_identity and Distortion("OPENCV", (0, 0, 0, 0)).is_identity
    assert repr(d) == "Distortion(RADIAL, k1=0.1, k2=0)"
    np.testing.assert_allclose(d.distort([[0.5, 0.0], [0.0, 1.0]]), [[0.5125, 0], [0, 1.1]])
    with pytest.raises(ValueError, match=r"xy must have shape \(\.\.\., 2\)"):
        d.distort([1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match=r"pixels must have shape"):
        d.distort_pixels(K_DIST, [[1.0, 2.0, 3.0]])


# --- real data ------------------------------------------------------------------------------


def data_dir(name: str) -> Path:
    path = DATA / name
    if not (path / "sparse" / "images.txt").is_file():
        pytest.skip(f"test data {path} not present")
    return path


def test_dtu_scan24(tmp_path: Path) -> None:
    root = data_dir("dtu_scan24")
    views = read_colmap(root / "sparse", root / "images", root / "masks")
    assert len(views) == 49
    assert [v.name for v in views] == [f"{i:06d}.jpg" for i in range(49)]
    assert all(v.mask_path == root / "masks" / f"{i:06d}.png" for i, v in enumerate(views))
    # README: fx = 1446.165317, fy = 1441.587710, cx = 411.852648, cy = 309.785015, 800 x 600.
    K = [[1446.165317, 0, 411.852648], [0, 1441.587710, 309.785015], [0, 0, 1]]
    for view in views:
        np.testing.assert_allclose(view.camera.K, K, rtol=0, atol=1e-6)
        assert view.camera.size == (800, 600)
        R = view.camera.R
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    image = views[0].image
    assert image.shape == (600, 800, 4) and image.dtype == np.uint8
    alpha = image[..., 3]
    assert set(np.unique(alpha)) <= {0, 255} and 0 < np.count_nonzero(alpha) < alpha.size
    assert re.fullmatch(r"ViewRecord\(name='000000\.jpg', size=800x600, mask='000000\.png'\)", repr(views[0]))


def test_castle() -> None:
    root = data_dir("castle")
    views = read_colmap(root / "sparse", root / "images")
    assert [v.name for v in views] == [f"{i:05d}.jpg" for i in range(10)]
    # README: fx = fy = 2985.328343, cx = 1452.635863, cy = 1125.533939, 2832 x 2128.
    K = [[2985.328343, 0, 1452.635863], [0, 2985.328343, 1125.533939], [0, 0, 1]]
    for view in views:
        np.testing.assert_allclose(view.camera.K, K, rtol=0, atol=1e-6)
        assert view.camera.size == (2832, 2128)
        assert view.mask_path is None
    image = views[0].image
    assert image.shape == (2128, 2832, 3) and image.dtype == np.uint8


def text_model_to_binary(sparse: Path, out: Path) -> None:
    """Convert a PINHOLE text model to cameras.bin + images.bin (as `colmap model_converter`)."""
    cameras = []
    for line in (sparse / "cameras.txt").read_text().splitlines():
        if line and not line.startswith("#"):
            f = line.split()
            cameras.append((int(f[0]), MODEL_IDS[f[1]], int(f[2]), int(f[3]), [float(v) for v in f[4:]]))
    images = []
    lines = [s for s in (sparse / "images.txt").read_text().split("\n") if not s.startswith("#")]
    for header in lines[0::2]:
        if header.strip():
            f = header.split()
            q, t = [float(v) for v in f[1:5]], [float(v) for v in f[5:8]]
            images.append((int(f[0]), q, t, int(f[8]), f[9].encode(), []))
    out.mkdir()
    (out / "cameras.bin").write_bytes(cameras_bin(cameras))
    (out / "images.bin").write_bytes(images_bin(images))


@pytest.mark.parametrize("name", ["castle", "dtu_scan24"])
def test_real_model_converted_to_binary_reads_the_same(tmp_path: Path, name: str) -> None:
    root = data_dir(name)
    text_model_to_binary(root / "sparse", tmp_path / "sparse")
    text = read_colmap(root / "sparse", root / "images")
    binary = read_colmap(tmp_path / "sparse", root / "images")
    assert len(text) == len(binary) > 0
    assert_same_views(text, binary)


@pytest.mark.parametrize("name", ["../secret.png", "sub/../../secret.png", "/tmp/secret.png"])
def test_an_image_name_that_leaves_the_images_folder_is_refused(tmp_path: Path, name: str) -> None:
    """NAME is relative to --images: `../` or an absolute path would read files from elsewhere."""
    root = make_model(tmp_path, images=f"7 1 0 0 0 0 0 5 2 {name}\n\n")
    write_png(tmp_path / "secret.png", rgb())
    with pytest.raises(FormatError, match=r"images.txt:\d+: image name .* leaves the images folder"):
        read(root)
    # Inside the folder, through a subfolder and back, is fine.
    (tmp_path / "ok").mkdir()
    root2 = make_model(tmp_path / "ok", images="7 1 0 0 0 0 0 5 2 sub/../b.png\n\n")
    (root2 / "images" / "sub").mkdir()
    assert [v.name for v in read(root2)] == ["sub/../b.png"]


def test_the_cameras_of_a_model_are_read_without_its_photos(tmp_path: Path) -> None:
    root = make_model(tmp_path)
    with_photos = read(root)
    for f in (root / "images").iterdir():
        f.unlink()  # the cameras need no photos
    cameras = vdtex.io.read_colmap_cameras(root / "sparse")
    assert [n for n, _ in cameras] == [r.name for r in with_photos]
    for (_, cam), rec in zip(cameras, with_photos):
        assert cam == rec.camera
    with pytest.raises(vdtex.MissingFileError, match="folder not found"):
        vdtex.io.read_colmap_cameras(tmp_path / "nowhere")
    (tmp_path / "bad").mkdir()
    bad = make_model(tmp_path / "bad", images="7 1 0 0 0 0 0 5 9 a.png\n\n")
    with pytest.raises(vdtex.FormatError, match=r"images\.txt:\d+: image 'a\.png' refers to CAMERA_ID 9"):
        vdtex.io.read_colmap_cameras(bad / "sparse")
