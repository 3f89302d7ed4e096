"""Tests of the NeRF / instant-ngp transforms.json reader (vdtex.io.read_transforms), checked
against hand-made COLMAP text and binary models of the same cameras."""

from __future__ import annotations

import json
import math
import struct
import zlib
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import DATA

from vdtex import FormatError
from vdtex.image import read_image
from vdtex.io import Distortion, MissingImageWarning, ViewRecord, read_colmap, read_transforms
from vdtex.io.transforms import _image_size

S = math.sqrt(0.5)
R_A = np.array([[0.0, 0, 1], [0, 1, 0], [-1, 0, 0]])  # 90° about y: the quaternion (S, 0, S, 0)
T_A = np.array([0.5, -1, 6])


def write_png(path: Path, pixels: np.ndarray) -> None:
    """Write (H, W) gray, (H, W, 2) gray+alpha, (H, W, 3) RGB or (H, W, 4) RGBA uint8 (stdlib only)."""
    a = np.asarray(pixels, np.uint8)
    color = {2: 0} if a.ndim == 2 else {2: 4, 3: 2, 4: 6}
    kind = color[2] if a.ndim == 2 else color[a.shape[2]]
    height, width = a.shape[:2]
    raw = b"".join(b"\x00" + row.tobytes() for row in a.reshape(height, -1))

    def chunk(tag: bytes, body: bytes) -> bytes:
        return struct.pack(">I", len(body)) + tag + body + struct.pack(">I", zlib.crc32(tag + body) & 0xFFFFFFFF)

    ihdr = struct.pack(">IIBBBBB", width, height, 8, kind, 0, 0, 0)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(
        b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b"")
    )


def rgb(width: int = 16, height: int = 12, channels: int = 3) -> np.ndarray:
    return (np.arange(height * width * channels).reshape(height, width, channels) * 7 % 256).astype(np.uint8)


def c2w_opengl(R: np.ndarray, t: np.ndarray) -> list[list[float]]:
    """The NeRF transform_matrix of a world→camera (R, t) in OpenCV axes."""
    m = np.eye(4)
    m[:3, :3] = R.T @ np.diag([1.0, -1.0, -1.0])  # OpenCV → OpenGL camera axes
    m[:3, 3] = -R.T @ t
    return m.tolist()


# The COLMAP model of tests/io/io_helpers.py: a.png is PINHOLE (100, 120, 8, 6) seen from R_A,
# T_A; b.png SIMPLE_PINHOLE (50, 8.5, 6.5) at identity rotation, t = (0, 0, 5); both 16 x 12.
CAMERAS_TXT = "1 PINHOLE 16 12 100 120 8 6\n2 SIMPLE_PINHOLE 16 12 50 8.5 6.5\n"
IMAGES_TXT = f"7 1 0 0 0 0 0 5 2 b.png\n\n3 {S} 0 {S} 0 0.5 -1 6 1 a.png\n\n"


def colmap_binary(sparse: Path) -> None:
    """cameras.bin + images.bin of the same model (little-endian, as COLMAP writes them)."""
    cams = struct.pack("<Q", 2)
    cams += struct.pack("<IiQQ4d", 1, 1, 16, 12, 100, 120, 8, 6)
    cams += struct.pack("<IiQQ3d", 2, 0, 16, 12, 50, 8.5, 6.5)
    imgs = struct.pack("<Q", 2)
    imgs += struct.pack("<I4d3dI", 7, 1, 0, 0, 0, 0, 0, 5, 2) + b"b.png\0" + struct.pack("<Q", 0)
    imgs += struct.pack("<I4d3dI", 3, S, 0, S, 0, 0.5, -1, 6, 1) + b"a.png\0" + struct.pack("<Q", 1)
    imgs += struct.pack("<ddq", 1.5, 2.5, -1)
    (sparse / "cameras.bin").write_bytes(cams)
    (sparse / "images.bin").write_bytes(imgs)


def frame(file_path: str, R: np.ndarray | None = None, t: Any = (0, 0, 5), **keys: Any) -> dict[str, Any]:
    R = np.eye(3) if R is None else R
    return {"file_path": file_path, "transform_matrix": c2w_opengl(R, np.asarray(t, float)), **keys}


def write(root: Path, doc: dict[str, Any] | str, files: dict[str, np.ndarray] | None = None) -> Path:
    """root/transforms.json (a dict is dumped as JSON) and the images `files` (relative to root)."""
    root.mkdir(parents=True, exist_ok=True)
    path = root / "transforms.json"
    path.write_text(doc if isinstance(doc, str) else json.dumps(doc), encoding="utf-8")
    for name, pixels in (files or {}).items():
        write_png(root / name, pixels)
    return path


# Shared intrinsics at the top level are b's; frame a has its own.
SAME_AS_COLMAP = {
    "fl_x": 50,
    "cx": 8.5,
    "cy": 6.5,
    "w": 16,
    "h": 12,
    "frames": [
        frame("images/b"),
        frame("images/a.png", R_A, T_A, fl_x=100, fl_y=120, cx=8, cy=6),
    ],
}
FILES = {"images/a.png": rgb(), "images/b.png": rgb()}


def test_transforms_colmap_text_and_binary_agree(tmp_path: Path) -> None:
    path = write(tmp_path, SAME_AS_COLMAP, FILES)
    sparse = tmp_path / "sparse"
    sparse.mkdir()
    (sparse / "cameras.txt").write_text(CAMERAS_TXT)
    (sparse / "images.txt").write_text(IMAGES_TXT)
    colmap_binary(sparse)
    text = read_colmap(sparse, tmp_path / "images", model_format="text")
    binary = read_colmap(sparse, tmp_path / "images", model_format="binary")
    nerf = read_transforms(path)
    assert [v.name for v in nerf] == ["images/b", "images/a.png"]
    assert [v.name for v in text] == [v.name for v in binary] == ["b.png", "a.png"]
    for t, b, n in zip(text, binary, nerf):
        assert isinstance(n, ViewRecord)
        assert t.camera == b.camera
        assert n.camera.size == t.camera.size == (16, 12)
        np.testing.assert_array_equal(n.camera.K, t.camera.K)
        np.testing.assert_allclose(n.camera.R, t.camera.R, atol=1e-15)
        np.testing.assert_allclose(n.camera.t, t.camera.t, atol=1e-14)
        assert n.image_path == t.image_path
    # a: x_cam = R_A (1, 2, 3) + T_A = (3.5, 1, 5) → (100·3.5/5 + 8, 120·1/5 + 6) = (78, 30).
    # b: x_cam = (0.1, 0.2, 1) + (0, 0, 5) → (50·0.1/6 + 8.5, 50·0.2/6 + 6.5).
    for records in (text, binary, nerf):
        pixels, depth = records[1].camera.project(np.array([[1.0, 2.0, 3.0]]))
        np.testing.assert_allclose(pixels, [[78.0, 30.0]], atol=1e-12)
        np.testing.assert_allclose(depth, [5.0], atol=1e-12)
        pixels, depth = records[0].camera.project(np.array([[0.1, 0.2, 1.0]]))
        np.testing.assert_allclose(pixels, [[8.5 + 5 / 6, 6.5 + 10 / 6]], atol=1e-12)
        np.testing.assert_allclose(depth, [6.0], atol=1e-12)
    np.testing.assert_array_equal(nerf[1].image, rgb())
    assert nerf[1].distortion is None and nerf[1].mask_path is None


def test_nerf_synthetic_layout(tmp_path: Path) -> None:
    # camera_angle_x only, no w/h (read from the PNG), file_path without extension, RGBA images.
    angle = 2 * math.atan(0.5)  # fl_x = w / 2 / tan(angle / 2) = w
    photo = rgb(channels=4)
    doc = {"camera_angle_x": angle, "frames": [frame("./train/r_0"), frame("./train/r_1", t=(0, 0, 4))]}
    path = write(tmp_path, doc, {"train/r_0.png": photo, "train/r_1.png": photo})
    views = read_transforms(path)
    assert [v.name for v in views] == ["./train/r_0", "./train/r_1"]
    assert views[0].image_path == tmp_path / "train" / "r_0.png"
    np.testing.assert_allclose(views[0].camera.K, [[16, 0, 8], [0, 16, 6], [0, 0, 1]], atol=1e-12)
    assert views[0].camera.size == (16, 12)
    np.testing.assert_allclose(views[1].camera.position, [0, 0, -4], atol=1e-12)
    image = views[0].image
    assert image.shape == (12, 16, 4)
    np.testing.assert_array_equal(image, photo)  # the PNG's own alpha is the mask
    assert views[0].image_alpha and views[0].mask_path is None


def test_camera_angle_y_and_default_fl_y(tmp_path: Path) -> None:
    angle_y = 2 * math.atan(0.25)  # fl_y = 6 / 0.25 = 24
    doc = {
        "fl_x": 30,
        "w": 16,
        "h": 12,
        "frames": [frame("a.png"), frame("a.png", camera_angle_y=angle_y), frame("a.png", camera_angle_x=angle_y)],
    }
    views = read_transforms(write(tmp_path, doc, {"a.png": rgb()}))
    np.testing.assert_allclose(views[0].camera.K, [[30, 0, 8], [0, 30, 6], [0, 0, 1]])
    np.testing.assert_allclose(views[1].camera.K, [[30, 0, 8], [0, 24, 6], [0, 0, 1]])
    # A frame's camera_angle_x wins over the top-level fl_x: fl_x = 8 / 0.25 = 32 = fl_y.
    np.testing.assert_allclose(views[2].camera.K, [[32, 0, 8], [0, 32, 6], [0, 0, 1]])


def test_extensions_images_dir_and_folder_argument(tmp_path: Path) -> None:
    doc = {"fl_x": 20, "w": 16, "h": 12, "frames": [frame("r_0"), frame("r_1"), frame("pic.jpg")]}
    write(tmp_path / "meta", doc)
    for name in ("r_0.png", "r_0.jpg", "r_1.jpeg", "pic.jpg"):
        write_png(tmp_path / "photos" / name, rgb())  # PNGs in disguise: decoded by content
    views = read_transforms(tmp_path / "meta", images_dir=tmp_path / "photos")
    assert [v.image_path.name for v in views] == ["r_0.png", "r_1.jpeg", "pic.jpg"]
    np.testing.assert_array_equal(views[2].image, rgb())


def test_missing_images_are_skipped_with_one_warning(tmp_path: Path) -> None:
    doc = {"fl_x": 20, "w": 16, "h": 12, "frames": [frame(f"f{i}") for i in range(9)]}
    path = write(tmp_path, doc, {"f2.png": rgb(), "f7.png": rgb()})
    with pytest.warns(MissingImageWarning) as caught:
        views = read_transforms(path)
    assert len(caught) == 1
    message = str(caught[0].message)
    assert message.startswith(f"{path}: 7 of 9 frames skipped because their image is missing: frames[0] 'f0', ")
    assert "frames[5] 'f5' and 2 more (for frames[0] tried " in message and "f0.jpeg)" in message
    assert [v.name for v in views] == ["f2", "f7"]
    assert issubclass(MissingImageWarning, UserWarning)


def test_all_images_missing(tmp_path: Path) -> None:
    path = write(tmp_path, {"fl_x": 20, "w": 16, "h": 12, "frames": [frame("x"), frame("y")]})
    match = r"transforms\.json: none of the 2 frames has its image \(frames\[0\] 'x': tried .*x, .*x\.png, .*x\.jpg"
    with pytest.raises(FormatError, match=match):
        read_transforms(path)


def test_masks_folder(tmp_path: Path) -> None:
    mask = np.zeros((12, 16), np.uint8)
    mask[2:9, 3:10] = 255
    doc = {"fl_x": 20, "w": 16, "h": 12, "frames": [frame("train/a"), frame("b.jpg")]}
    files = {"train/a.png": rgb(channels=4), "b.jpg": rgb(), "masks/train/a.png": mask, "masks/b.png": mask[::-1]}
    path = write(tmp_path, doc, files)
    a, b = read_transforms(path, masks_dir=tmp_path / "masks")
    assert a.mask_path == tmp_path / "masks" / "train" / "a.png"  # sub/name.png first
    assert b.mask_path == tmp_path / "masks" / "b.png"  # then name.png
    np.testing.assert_array_equal(a.image[..., 3], mask)  # the mask file, not the PNG's alpha
    np.testing.assert_array_equal(a.image[..., :3], rgb(channels=4)[..., :3])
    (tmp_path / "masks" / "b.png").unlink()
    match = r"transforms\.json: frames\[1\]: no mask for image 'b.jpg'; tried .*b\.png, .*masks.b\.jpg$"
    with pytest.raises(FileNotFoundError, match=match):
        read_transforms(path, masks_dir=tmp_path / "masks")
    with pytest.raises(FileNotFoundError, match="folder not found: .*nowhere"):
        read_transforms(path, masks_dir=tmp_path / "nowhere")


def test_gray_alpha_png_alpha_and_rgb_without_alpha(tmp_path: Path) -> None:
    ga = np.dstack([rgb()[..., 0], rgb()[..., 1]])
    doc = {"fl_x": 20, "frames": [frame("ga.png"), frame("c.png")]}
    ga_view, c_view = read_transforms(write(tmp_path, doc, {"ga.png": ga, "c.png": rgb()}))
    image = ga_view.image
    np.testing.assert_array_equal(image, np.dstack([ga[..., [0, 0, 0]], ga[..., 1]]))
    assert c_view.image.shape == (12, 16, 3)


def test_distortion_matches_a_colmap_opencv_camera(tmp_path: Path) -> None:
    coeffs = {"k1": 0.3, "k2": 0.02, "p1": 0.004, "p2": -0.003}
    doc = {"fl_x": 100, "fl_y": 110, "cx": 32, "cy": 24, "w": 64, "h": 48, **coeffs, "frames": [frame("a.png")]}
    photo = rgb(64, 48)
    (nerf,) = read_transforms(write(tmp_path, doc, {"a.png": photo}))
    assert nerf.distortion == Distortion("OPENCV", (0.3, 0.02, 0.004, -0.003))
    sparse = tmp_path / "sparse"
    sparse.mkdir()
    (sparse / "cameras.txt").write_text("1 OPENCV 64 48 100 110 32 24 0.3 0.02 0.004 -0.003\n")
    (sparse / "images.txt").write_text("1 1 0 0 0 0 0 5 1 a.png\n\n")
    (colmap,) = read_colmap(sparse, tmp_path)
    np.testing.assert_array_equal(nerf.camera.K, colmap.camera.K)
    np.testing.assert_allclose(nerf.camera.t, colmap.camera.t, atol=1e-14)
    assert nerf.distortion == colmap.distortion
    image = nerf.image
    assert image.shape == (48, 64, 4)
    np.testing.assert_array_equal(image, colmap.image)
    assert 0 < np.count_nonzero(image[..., 3] == 0) < image[..., 3].size / 2


def test_zero_distortion_keys_are_a_pinhole(tmp_path: Path) -> None:
    doc = {"fl_x": 20, "k1": 0, "k2": 0.0, "p1": 0, "p2": 0, "k3": 0, "is_fisheye": False, "frames": [frame("a.png")]}
    (view,) = read_transforms(write(tmp_path, doc, {"a.png": rgb()}))
    assert view.distortion is None and view.image.shape == (12, 16, 3)


def test_image_size_from_headers(tmp_path: Path) -> None:
    write_png(tmp_path / "a.png", rgb(5, 3))
    assert _image_size(tmp_path / "a.png") == (5, 3)
    # A JPEG's size is in its SOF segment (here after an APP0 segment and a fill byte).
    app0 = b"\xff\xe0" + struct.pack(">H", 16) + b"JFIF\0\x01\x01\0\0\x01\0\x01\0\0"
    sof0 = b"\xff\xc0" + struct.pack(">HBHHB", 17, 8, 600, 800, 3) + b"\x01\x22\x00\x02\x11\x01\x03\x11\x01"
    (tmp_path / "b.jpg").write_bytes(b"\xff\xd8" + app0 + b"\xff" + sof0 + b"\xff\xd9")
    assert _image_size(tmp_path / "b.jpg") == (800, 600)
    jpg = DATA / "dtu_scan24" / "images" / "000000.jpg"
    if jpg.is_file():
        assert _image_size(jpg) == (800, 600) == read_image(jpg).shape[1::-1]


def test_dtu_images_through_transforms(tmp_path: Path) -> None:
    root = DATA / "dtu_scan24"
    if not (root / "sparse" / "images.txt").is_file():
        pytest.skip(f"test data {root} not present")
    colmap = read_colmap(root / "sparse", root / "images", root / "masks")[:3]
    frames = []
    for view in colmap:
        K = view.camera.K
        c2w = c2w_opengl(view.camera.R, view.camera.t)
        frames.append({"file_path": Path(view.name).stem, "transform_matrix": c2w, "fl_x": K[0, 0], "fl_y": K[1, 1]})
        frames[-1].update(cx=K[0, 2], cy=K[1, 2])
    path = write(tmp_path, {"frames": frames})
    nerf = read_transforms(path, images_dir=root / "images", masks_dir=root / "masks")
    for a, b in zip(colmap, nerf):
        assert b.image_path == a.image_path and b.mask_path == a.mask_path
        assert b.camera.size == a.camera.size == (800, 600)  # from the JPEG header
        np.testing.assert_array_equal(b.camera.K, a.camera.K)
        np.testing.assert_allclose(b.camera.R, a.camera.R, atol=1e-12)
        np.testing.assert_allclose(b.camera.t, a.camera.t, atol=1e-9)
    np.testing.assert_array_equal(nerf[0].image, colmap[0].image)


# --- errors -----------------------------------------------------------------------------

M = np.eye(4).tolist()


def doc_with(top: dict[str, Any] | None = None, **keys: Any) -> str:
    """A one-frame document of a.png with extra frame `keys` and `top` keys (``...`` removes a key)."""
    base: dict[str, Any] = {"file_path": "a.png", "transform_matrix": M, **keys}
    doc: dict[str, Any] = {"fl_x": 20, "w": 16, "h": 12, **(top or {})}
    doc["frames"] = [{k: v for k, v in base.items() if v is not ...}]
    return json.dumps({k: v for k, v in doc.items() if v is not ...})


def rows(*lengths: int) -> list[list[float]]:
    return [[0.0] * n for n in lengths]


@pytest.mark.parametrize(
    ("doc", "match"),
    [
        ("{", r"transforms\.json:1:2: not valid JSON: Expecting property name"),
        ('{"frames": [\n  {"file_path": "a.png",}\n]}', r"transforms\.json:2:25: not valid JSON"),
        ("[]", r"transforms\.json: expected a JSON object with a 'frames' list, got a list"),
        ("{}", r"transforms\.json: 'frames': expected a list of frames, got nothing"),
        ('{"frames": {}}', r"'frames': expected a list of frames, got dict"),
        ('{"frames": []}', r"transforms\.json: 'frames' is empty; expected at least one frame"),
        ('{"frames": [1]}', r"transforms\.json: frames\[0\]: expected an object, got int"),
        (
            doc_with(file_path=...),
            r"frames\[0\]: 'file_path': expected a non-empty string \(the image path\), got None",
        ),
        (doc_with(file_path=3), r"frames\[0\]: 'file_path': expected a non-empty string .* got 3"),
        (doc_with(transform_matrix=...), r"frames\[0\]: 'transform_matrix': missing; expected the 4x4 camera-to-world"),
        (doc_with(transform_matrix="I"), r"frames\[0\]: 'transform_matrix': expected a 4x4 list of lists .* got str"),
        (doc_with(transform_matrix=[1, 2]), r"'transform_matrix': expected a 4x4 list of lists of numbers, got list"),
        (
            doc_with(transform_matrix=rows(3, 3, 3)),
            r"'transform_matrix': expected shape 4x4 \(or 3x4\), got .*\[3, 3, 3\]",
        ),
        (
            doc_with(transform_matrix=rows(4, 4, 3, 4)),
            r"expected shape 4x4 \(or 3x4\), got rows of lengths \[4, 4, 3, 4\]",
        ),
        (doc_with(transform_matrix=rows(4, 4, 4, 4, 4)), r"expected shape 4x4"),
        (
            doc_with(transform_matrix=[[1, 0, 0, float("nan")], *M[1:]]),
            r"frames\[0\]: 'transform_matrix': element \[0\]\[3\] must be a finite number, got nan",
        ),
        (
            doc_with(transform_matrix=[M[0], [0, "1", 0, 0], *M[2:]]),
            r"element \[1\]\[1\] must be a finite number, got '1'",
        ),
        (doc_with(transform_matrix=[M[0], M[1], [0, 0, True, 0], M[3]]), r"element \[2\]\[2\] .* got True"),
        (
            doc_with(transform_matrix=[[2, 0, 0, 0], *M[1:]]),
            r"frames\[0\]: 'transform_matrix': invalid camera: R is not orthonormal",
        ),
        (
            json.dumps({"frames": [{"file_path": "a.png", "transform_matrix": M}]}),
            r"frames\[0\]: missing 'fl_x' and 'camera_angle_x' \(in the frame and at the top level\)",
        ),
        (doc_with(fl_x=-5), r"frames\[0\]: 'fl_x': expected a positive focal length in pixels, got -5"),
        (doc_with({"fl_x": "50"}), r"'fl_x' \(top level, used by frames\[0\]\): expected a finite number, got '50'"),
        (doc_with(fl_y=float("inf")), r"frames\[0\]: 'fl_y': expected a finite number, got inf"),
        (doc_with({"fl_x": ...}, camera_angle_x=4), r"frames\[0\]: 'camera_angle_x': expected a field of view .*got 4"),
        (
            doc_with(camera_angle_y=0),
            r"frames\[0\]: 'camera_angle_y': expected a field of view in radians in \(0, pi\)",
        ),
        (doc_with(w=16.5), r"frames\[0\]: 'w': expected a positive integer \(pixels\), got 16\.5"),
        (doc_with({"h": 0}), r"'h' \(top level, used by frames\[0\]\): expected a positive integer"),
        (doc_with(w=True), r"frames\[0\]: 'w': expected a number, got True"),
        (doc_with(cx=None), r"frames\[0\]: 'cx': expected a number, got None"),
        (doc_with({"k1": "x"}), r"'k1' \(top level, used by frames\[0\]\): expected a number, got 'x'"),
        (doc_with(p2=float("-inf")), r"frames\[0\]: 'p2': expected a finite number, got -inf"),
        (doc_with(k3=0.1), r"frames\[0\]: 'k3': non-zero k3 = 0\.1 is not supported; only COLMAP's OPENCV"),
        (doc_with({"is_fisheye": True}), r"'is_fisheye' \(top level, used by frames\[0\]\): fisheye cameras are not"),
        (
            doc_with({"camera_model": "OPENCV_FISHEYE"}),
            r"'camera_model' \(top level, .*\): camera model 'OPENCV_FISHEYE' is not supported; supported: OPENCV, "
            r"PINHOLE, SIMPLE_PINHOLE",
        ),
    ],
)
def test_bad_transforms(tmp_path: Path, doc: str, match: str) -> None:
    path = write(tmp_path, doc, {"a.png": rgb()})
    with pytest.raises(FormatError, match=match):
        read_transforms(path)


def test_missing_files_and_bad_encoding(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match=r"transforms\.json not found: .*transforms\.json"):
        read_transforms(tmp_path)
    with pytest.raises(FileNotFoundError, match=r"transforms\.json not found: .*nope\.json"):
        read_transforms(tmp_path / "nope.json")
    with pytest.raises(FileNotFoundError, match="folder not found: .*no-images"):
        read_transforms(tmp_path / "nope.json", images_dir=tmp_path / "no-images")
    (tmp_path / "transforms.json").write_bytes(b'{"frames": "\xff"}')
    with pytest.raises(FormatError, match=r"transforms\.json: not a UTF-8 text file"):
        read_transforms(tmp_path / "transforms.json")


def test_supported_camera_models_are_accepted(tmp_path: Path) -> None:
    for i, model in enumerate(("OPENCV", "PINHOLE", "SIMPLE_PINHOLE")):
        path = write(tmp_path / str(i), doc_with({"camera_model": model}), {"a.png": rgb()})
        assert len(read_transforms(path)) == 1


def test_image_size_differs_from_w_h(tmp_path: Path) -> None:
    (view,) = read_transforms(write(tmp_path, doc_with(w=20), {"a.png": rgb()}))
    with pytest.raises(FormatError, match=r"a\.png: image is 16x12 pixels but its camera in the model is 20x12"):
        _ = view.image


def test_a_deeply_nested_file_is_a_format_error_naming_it(tmp_path: Path) -> None:
    path = write(tmp_path, "[" * 100_000 + "]" * 100_000)
    with pytest.raises(FormatError, match=r"transforms.json: nested too deeply"):
        read_transforms(path)
