"""Tests of the undistortion of SIMPLE_RADIAL / RADIAL / OPENCV photos (vdtex.io.undistort):
distorted COLMAP cameras read by vdtex.io.read_colmap, Distortion and undistort_image."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from io_helpers import OPENCV, make_model, read, rgb

from vdtex.io import Distortion, ViewRecord, undistort_image

# A 64 x 48 photo, f = 100 (x), 110 (y), principal point (32, 24); pincushion distortion (OPENCV)
# so that the corners of the undistorted image come from outside the photo.
W, H = 64, 48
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
