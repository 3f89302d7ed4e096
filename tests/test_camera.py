"""Cameras: the OpenCV/COLMAP convention, conversions at the edge, and bad input."""

from __future__ import annotations

import numpy as np
import pytest

import vdtex

K = np.array([[500.0, 0.0, 320.0], [0.0, 510.0, 240.0], [0.0, 0.0, 1.0]])


def rot_y(deg: float) -> np.ndarray:
    a = np.radians(deg)
    return np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])


def test_projection_follows_the_opencv_convention() -> None:
    R = rot_y(30)
    t = np.array([0.1, -0.2, 4.0])
    cam = vdtex.Camera(K, R, t, size=(640, 480))
    X = np.array([[0.3, 0.4, -0.5], [0.0, 0.0, 0.0]])
    px, z = cam.project(X)
    xc = X @ R.T + t
    assert np.allclose(z, xc[:, 2])
    assert np.allclose(px[:, 0], 500 * xc[:, 0] / xc[:, 2] + 320)
    assert np.allclose(px[:, 1], 510 * xc[:, 1] / xc[:, 2] + 240)
    assert np.allclose(cam.position, -R.T @ t)
    assert np.allclose(cam.K, K) and np.allclose(cam.R, R) and np.allclose(cam.t, t)
    assert cam.size == (640, 480)
    assert "Camera(size=(640, 480)" in repr(cam)


def test_look_at_centres_the_target_with_up_towards_the_top() -> None:
    cam = vdtex.Camera.look_at((3, 2, 5), (0.5, 0.2, -0.1), up=(0, 1, 0), fov_y_deg=60, size=(400, 300))
    px, z = cam.project(np.array([[0.5, 0.2, -0.1], [0.5, 1.2, -0.1]]))
    assert np.allclose(px[0], (200, 150)) and z[0] > 0
    assert px[1, 1] < px[0, 1]  # a point above the target is higher in the image (smaller y)
    assert np.allclose(cam.position, (3, 2, 5))
    assert np.isclose(cam.K[1, 1], 150 / np.tan(np.radians(30)))
    with pytest.raises(vdtex.CameraError, match="parallel"):
        vdtex.Camera.look_at((0, 5, 0), (0, 0, 0), up=(0, 1, 0))
    with pytest.raises(vdtex.CameraError, match="distinct"):
        vdtex.Camera.look_at((1, 1, 1), (1, 1, 1))


def test_from_c2w_opengl_matches_look_at() -> None:
    eye = np.array([1.0, 2.0, 3.0])
    ref = vdtex.Camera.look_at(eye, (0, 0, 0), size=(200, 100), fov_y_deg=50)
    # OpenGL camera-to-world: columns x right, y up, z backwards.
    R = ref.R
    c2w = np.eye(4)
    c2w[:3, 0], c2w[:3, 1], c2w[:3, 2], c2w[:3, 3] = R[0], -R[1], -R[2], eye
    k = ref.K
    cam = vdtex.Camera.from_c2w_opengl(c2w, k[0, 0], k[1, 1], k[0, 2], k[1, 2], (200, 100))
    pts = np.random.default_rng(0).normal(size=(10, 3))
    assert np.allclose(cam.project(pts)[0], ref.project(pts)[0])
    assert cam == ref or np.allclose(cam.R, ref.R)


@pytest.mark.parametrize(
    ("k", "r", "t", "size", "match"),
    [
        ([[0, 0, 320], [0, 510, 240], [0, 0, 1]], np.eye(3), np.zeros(3), (640, 480), "singular"),
        ([[500, 0, 320], [0, 510, 240], [0, 0, 0]], np.eye(3), np.zeros(3), (640, 480), "K must be"),
        (K, [[1, 0.2, 0], [0, 1, 0], [0, 0, 1]], np.zeros(3), (640, 480), "not orthonormal"),
        (K, np.diag([1.0, 1.0, -1.0]), np.zeros(3), (640, 480), "reflection"),
        (K, np.eye(3), [0, np.nan, 0], (640, 480), "non-finite"),
        ([[np.inf, 0, 320], [0, 510, 240], [0, 0, 1]], np.eye(3), np.zeros(3), (640, 480), "non-finite"),
        (K, np.eye(3), np.zeros(3), (0, 480), "size must be"),
        (K, np.eye(3), np.zeros(3), (640, -1), "size must be"),
    ],
)
def test_bad_cameras_are_rejected(k, r, t, size, match) -> None:
    with pytest.raises(vdtex.CameraError, match=match):
        vdtex.Camera(k, r, t, size=size)


def test_wrong_shapes_are_value_errors() -> None:
    with pytest.raises(ValueError, match=r"K must have shape \(3, 3\)"):
        vdtex.Camera(np.eye(2), np.eye(3), np.zeros(3), size=(4, 4))
    with pytest.raises(ValueError, match=r"t must have shape \(3,\)"):
        vdtex.Camera(K, np.eye(3), np.zeros(4), size=(4, 4))
    cam = vdtex.Camera(K, np.eye(3), np.zeros(3), size=(4, 4))
    with pytest.raises(ValueError, match=r"points must have shape \(n, 3\)"):
        cam.project(np.zeros((3, 2)))


def test_resized_scales_the_intrinsics_so_pixels_see_the_same_points() -> None:
    cam = vdtex.Camera.look_at((0.3, 0.2, 3.0), (0, 0, 0), fov_y_deg=50, size=(640, 480))
    half = cam.resized((320, 240))
    assert half.size == (320, 240)
    np.testing.assert_allclose(half.R, cam.R)
    np.testing.assert_allclose(half.t, cam.t)
    pts = np.array([[0.1, -0.2, 0.3], [0.5, 0.4, -0.1]])
    (full_px, z), (half_px, hz) = cam.project(pts), half.project(pts)
    np.testing.assert_allclose(half_px, full_px / 2, rtol=1e-12)
    np.testing.assert_allclose(hz, z)
    wide = cam.resized((1280, 480))  # per axis
    np.testing.assert_allclose(wide.project(pts)[0], full_px * [2, 1], rtol=1e-12)
    for bad in ((0, 10), (10, 2**21), (1.5, 10)):
        with pytest.raises(vdtex.InputError, match=r"size must be two integers in 1\.\.="):
            cam.resized(bad)  # type: ignore[arg-type]


def test_a_camera_pickles_and_takes_arrays_that_are_not_aligned() -> None:
    """Records travel to a cluster's workers pickled, and unpickled (or np.frombuffer) arrays may
    sit at odd addresses: the camera copies them into aligned ones rather than reading them so."""
    import pickle

    cam = vdtex.Camera.look_at((0.3, 0.2, 3.0), size=(64, 48))
    back = pickle.loads(pickle.dumps(cam, protocol=5))
    np.testing.assert_array_equal(back.K, cam.K)
    np.testing.assert_array_equal(back.R, cam.R)
    np.testing.assert_array_equal(back.t, cam.t)
    assert back.size == cam.size
    raw = bytearray(1 + 8 * 9)
    k = np.frombuffer(raw, np.float64, count=9, offset=1).reshape(3, 3)
    assert not k.flags.aligned
    k_w = k.copy()
    k_w[:] = cam.K
    raw[1:] = k_w.tobytes()
    odd = vdtex.Camera(k, cam.R, cam.t, size=cam.size)
    np.testing.assert_array_equal(odd.K, cam.K)
