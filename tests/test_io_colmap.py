"""Tests of the COLMAP text model reader (vdtex.io.read_colmap)."""

from __future__ import annotations

import math
import re
import struct
import zlib
from pathlib import Path

import numpy as np
import pytest

from vdtex import Camera, CameraError, FormatError
from vdtex.io import ViewRecord, read_colmap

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
            "1 SIMPLE_RADIAL 16 12 100 8 6 0.1\n",
            r"cameras\.txt:4: camera model SIMPLE_RADIAL is not supported; "
            r"supported models: PINHOLE, SIMPLE_PINHOLE",
        ),
        (
            "1 OPENCV 16 12 100 100 8 6 0 0 0 0\n",
            r"cameras\.txt:4: camera model OPENCV is not supported.*PINHOLE, SIMPLE_PINHOLE",
        ),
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
