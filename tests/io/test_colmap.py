"""Tests of the COLMAP model reader (vdtex.io.read_colmap): text and binary models, their
distorted cameras, and the real models of the test data."""

from __future__ import annotations

import math
import re
import struct
from pathlib import Path

import numpy as np
import pytest
from conftest import DATA
from io_helpers import OPENCV, S, make_model, read, rgb, write_png

import vdtex
from vdtex import Camera, CameraError, FormatError
from vdtex.io import Distortion, ViewRecord, read_colmap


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


# The model of io_helpers' CAMERAS / IMAGES, in binary.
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


# --- distorted cameras ------------------------------------------------------------------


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
