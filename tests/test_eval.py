"""Held-out evaluation (vdtex.eval): the metrics against their formulas, and evaluate() on a
small procedural capture (a sphere with a smooth colour field, seen by COLMAP cameras)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from conftest import data_dir, sphere_mesh

import vdtex
from vdtex.eval import (
    ViewScore,
    dependent_indices,
    evaluate,
    exposure_gain,
    gaussian_window,
    held_out,
    psnr,
    side_by_side,
    ssim,
    ssim_map,
)

# ----- a small capture: mesh OBJ, COLMAP text model, photos, masks ------------------------------

SIZE = (96, 72)


def quaternion(r: np.ndarray) -> tuple[float, float, float, float]:
    """Hamilton quaternion (w, x, y, z), w ≥ 0, of a rotation matrix."""
    w = math.sqrt(max(0.0, 1.0 + r[0, 0] + r[1, 1] + r[2, 2])) / 2
    x = math.copysign(math.sqrt(max(0.0, 1.0 + r[0, 0] - r[1, 1] - r[2, 2])) / 2, r[2, 1] - r[1, 2])
    y = math.copysign(math.sqrt(max(0.0, 1.0 - r[0, 0] + r[1, 1] - r[2, 2])) / 2, r[0, 2] - r[2, 0])
    z = math.copysign(math.sqrt(max(0.0, 1.0 - r[0, 0] - r[1, 1] + r[2, 2])) / 2, r[1, 0] - r[0, 1])
    return w, x, y, z


def sphere_photo(camera: vdtex.Camera) -> tuple[np.ndarray, np.ndarray]:
    """What `camera` sees of the unit sphere coloured 0.5 + 0.4·p: (H, W, 3) uint8 and its mask."""
    w, h = camera.size
    v, u = np.mgrid[0:h, 0:w] + 0.5
    rays = np.stack([u, v, np.ones_like(u)], -1) @ np.linalg.inv(camera.K).T @ camera.R
    rays /= np.linalg.norm(rays, axis=-1, keepdims=True)
    o = camera.position
    b = rays @ o
    disc = b * b - (o @ o - 1.0)
    hit = disc > 0
    s = -b - np.sqrt(np.where(hit, disc, 0.0))
    p = o + s[..., None] * rays
    rgb = np.where(hit[..., None], 0.5 + 0.4 * p, 0.15)
    return (rgb * 255 + 0.5).astype(np.uint8), hit


def write_scene(root: Path, n: int = 8, size: tuple[int, int] = SIZE) -> dict[str, Path]:
    """mesh.obj, sparse/{cameras,images}.txt, images/NNN.png, masks/NNN.png under `root`."""
    root.mkdir(parents=True, exist_ok=True)
    v, faces = sphere_mesh(10, 16)
    lines = [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in v]
    lines += ["f " + " ".join(str(i + 1) for i in f) for f in faces]
    (root / "mesh.obj").write_text("\n".join(lines) + "\n")
    for d in ("sparse", "images", "masks"):
        (root / d).mkdir(exist_ok=True)
    cams = []
    for i in range(n):
        az = 2 * math.pi * i / n
        el = math.radians(25.0 if i % 2 else -5.0)
        eye = 3.2 * np.array([math.cos(el) * math.cos(az), math.sin(el), math.cos(el) * math.sin(az)])
        cams.append(vdtex.Camera.look_at(eye, (0, 0, 0), fov_y_deg=50.0, size=size))
    k = cams[0].K
    params = " ".join(repr(float(x)) for x in (k[0, 0], k[1, 1], k[0, 2], k[1, 2]))
    (root / "sparse" / "cameras.txt").write_text(f"# one camera\n1 PINHOLE {size[0]} {size[1]} {params}\n")
    images = ["# two lines per image"]
    for i, cam in enumerate(cams):
        q = quaternion(cam.R)
        images.append(f"{i + 1} {' '.join(map(repr, q))} {' '.join(map(repr, cam.t.tolist()))} 1 {i:03d}.png")
        images.append("")
        rgb, hit = sphere_photo(cam)
        vdtex.save_image(root / "images" / f"{i:03d}.png", rgb)
        vdtex.save_image(root / "masks" / f"{i:03d}.png", hit.astype(np.uint8) * 255)
    (root / "sparse" / "images.txt").write_text("\n".join(images) + "\n")
    return {k: root / k for k in ("mesh.obj", "sparse", "images", "masks")}


@pytest.fixture(scope="module")
def scene(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    return write_scene(tmp_path_factory.mktemp("scene"))


def test_scene_cameras_round_trip(scene: dict[str, Path]) -> None:
    """The COLMAP model written by hand reads back to the cameras that made the photos."""
    records = vdtex.io.read_colmap(scene["sparse"], scene["images"], masks_dir=scene["masks"])
    assert [r.name for r in records] == [f"{i:03d}.png" for i in range(8)]
    rgb, hit = sphere_photo(records[3].camera)
    img = records[3].image
    assert img.shape == (SIZE[1], SIZE[0], 4)
    np.testing.assert_array_equal(img[..., :3], rgb)
    np.testing.assert_array_equal(img[..., 3] > 0, hit)


# ----- metrics -----------------------------------------------------------------------------------


def smooth(h: int = 48, w: int = 64, seed: int = 0) -> np.ndarray:
    """A smooth RGB float image in [0.25, 0.75]."""
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:h, 0:w] / np.array([h, w])[:, None, None]
    ph = rng.uniform(0, 6, 3)
    return (0.5 + 0.25 * np.sin(5 * x[..., None] + 3 * y[..., None] + ph)).astype(np.float32)


def test_psnr_identical_is_inf_and_noise_matches_formula() -> None:
    a = smooth()
    assert psnr(a, a) == math.inf
    rng = np.random.default_rng(1)
    sigma = 0.05
    noise = sigma * rng.choice([-1.0, 1.0], size=a.shape)  # exactly σ² per value
    assert psnr(a, a + noise) == pytest.approx(10 * math.log10(1 / sigma**2), abs=1e-4)
    assert psnr(a, a + noise, peak=2.0) == pytest.approx(10 * math.log10(4 / sigma**2), abs=1e-4)
    # uint8 images are compared in [0, 1]
    assert psnr((a * 255).astype(np.uint8), (a * 255).astype(np.uint8)) == math.inf


def test_psnr_mask_restricts_pixels() -> None:
    a = smooth()
    b = a.copy()
    b[:, 32:] += 0.2  # only the right half differs
    mask = np.zeros(a.shape[:2], bool)
    mask[:, :32] = True
    assert psnr(a, b, mask) == math.inf
    assert psnr(a, b, ~mask) == pytest.approx(10 * math.log10(1 / 0.04), abs=1e-3)
    assert math.isnan(psnr(a, b, np.zeros_like(mask)))
    with pytest.raises(ValueError, match="mask must have shape"):
        psnr(a, b, mask[:10])
    with pytest.raises(ValueError, match="same shape"):
        psnr(a, b[:10])


def test_gaussian_window() -> None:
    g = gaussian_window()
    assert g.shape == (11,) and g.sum() == pytest.approx(1.0)
    assert g[5] == g.max() and np.allclose(g, g[::-1])
    assert g[4] / g[5] == pytest.approx(math.exp(-1 / (2 * 1.5**2)))
    with pytest.raises(ValueError):
        gaussian_window(size=10)


def test_ssim_identical_constant_and_noise() -> None:
    a = smooth()
    assert ssim(a, a) == pytest.approx(1.0, abs=1e-5)
    # Constant images: the structure terms are C2/C2, so SSIM is the luminance term exactly.
    c1 = 0.01**2
    p, q = 0.3, 0.6
    expected = (2 * p * q + c1) / (p * p + q * q + c1)
    assert ssim(np.full((20, 30), p), np.full((20, 30), q)) == pytest.approx(expected, rel=1e-4)
    rng = np.random.default_rng(2)
    scores = [ssim(a, a + s * rng.standard_normal(a.shape).astype(np.float32)) for s in (0.01, 0.05, 0.2)]
    assert 1.0 > scores[0] > scores[1] > scores[2] > 0.0
    # Per channel and averaged: noise in one channel of three costs a third.
    b = a.copy()
    b[..., 0] += 0.05 * rng.standard_normal(a.shape[:2]).astype(np.float32)
    one = ssim(a[..., 0], b[..., 0])
    assert ssim(a, b) == pytest.approx((one + 2.0) / 3.0, abs=1e-5)


def test_ssim_mask_respected() -> None:
    a = smooth(48, 96)
    b = a.copy()
    rng = np.random.default_rng(3)
    b[:, 60:] += 0.2 * rng.standard_normal((48, 36, 3)).astype(np.float32)
    left = np.zeros(a.shape[:2], bool)
    left[:, :50] = True  # more than the window's radius (5) away from the noise
    assert ssim(a, b, left) == pytest.approx(1.0, abs=1e-5)
    assert ssim(a, b, ~left) < 0.9
    assert math.isnan(ssim(a, b, np.zeros_like(left)))
    m = ssim_map(a, b)
    assert m.shape == (48, 96) and m.dtype == np.float32
    assert ssim(a, b) == pytest.approx(float(m.mean()), abs=1e-6)


def test_ssim_equals_scikit_image_on_real_photos() -> None:
    """Per pixel, ssim_map is scikit-image's SSIM map (gaussian window σ = 1.5, population
    covariance, K1 = 0.01, K2 = 0.03, reflected borders) averaged over the channels, within 1e-5.
    Its mean is over every pixel; scikit-image's mean leaves out a border of 5 pixels. The reference
    is scikit-image in float64: in float32 it differs from itself in float64 by 1.5e-4."""
    skimage_metrics = pytest.importorskip("skimage.metrics")
    photos = sorted((data_dir("castle") / "images").iterdir())[:2]
    rng = np.random.default_rng(7)
    options = {"gaussian_weights": True, "sigma": 1.5, "use_sample_covariance": False, "data_range": 1.0}
    for path in photos:
        photo = vdtex.read_image(path)[300:600, 500:900, :3].astype(np.float32) / 255.0
        noisy = np.clip(photo + rng.normal(0.0, 0.05, photo.shape), 0.0, 1.0).astype(np.float32)
        shifted = np.roll(photo, (2, 3), axis=(0, 1))  # another real image: structure, not noise
        for other in (noisy, shifted):
            p64, o64 = photo.astype(np.float64), other.astype(np.float64)
            _, full = skimage_metrics.structural_similarity(p64, o64, channel_axis=-1, full=True, **options)
            ours = ssim_map(photo, other)
            assert np.abs(ours - full.mean(axis=-1)).max() < 1e-5, path.name
            inner = np.zeros(photo.shape[:2], bool)
            inner[5:-5, 5:-5] = True
            reference = skimage_metrics.structural_similarity(p64, o64, channel_axis=-1, **options)
            assert ssim(photo, other, inner) == pytest.approx(reference, abs=1e-5)


def test_ssim_small_and_gray_images() -> None:
    a = np.linspace(0, 1, 12, dtype=np.float32).reshape(3, 4)  # smaller than the window
    assert ssim(a, a) == pytest.approx(1.0, abs=1e-5)
    assert ssim(a, 1 - a) < 0.5


def test_side_by_side() -> None:
    photo = smooth(10, 12)
    render = np.dstack([photo, np.ones((10, 12), np.float32)])
    render[:, 6:, 3] = 0.0  # right half transparent → background
    mask = render[..., 3] > 0.5
    out = side_by_side(photo, render, mask)
    assert out.shape == (10, 36, 3) and out.dtype == np.float32
    np.testing.assert_allclose(out[:, :12], photo)
    np.testing.assert_allclose(out[:, 12:18], photo[:, :6])
    np.testing.assert_allclose(out[:, 18:24], 0.0)  # black background
    np.testing.assert_allclose(out[:, 24:30], 0.0)  # zero error → black
    np.testing.assert_allclose(out[:, 30:], np.broadcast_to([0.05, 0.05, 0.2], (10, 6, 3)))
    with pytest.raises(ValueError):
        side_by_side(photo, render[:5])


def test_held_out_and_dependent_indices() -> None:
    assert held_out(10, 8) == [0, 8]
    assert held_out(10, 3) == [0, 3, 6, 9]
    assert held_out(10, 0) == []
    with pytest.raises(ValueError, match="every view"):
        held_out(10, 1)
    names = ["a.png", "b.png", "7", "c.png"]
    assert dependent_indices(names, "none") == set()
    assert dependent_indices(names, "all") == {0, 1, 2, 3}
    assert dependent_indices(names, ["b.png", 0, "-1"]) == {0, 1, 3}
    assert dependent_indices(names, ["7"]) == {2}  # a name wins over an index
    with pytest.raises(ValueError, match="no view named 'x.png'"):
        dependent_indices(names, ["x.png"])
    with pytest.raises(ValueError, match="out of range"):
        dependent_indices(names, [4])


# ----- evaluate() --------------------------------------------------------------------------------


def test_evaluate_scores_held_out_views(scene: dict[str, Path], tmp_path: Path) -> None:
    records = vdtex.io.read_colmap(scene["sparse"], scene["images"], masks_dir=scene["masks"])
    calls: list[tuple[str, int, int]] = []
    scores = evaluate(
        records,
        scene["mesh.obj"],
        holdout=4,
        layers=3,
        out=tmp_path / "ev",
        progress=lambda s, d, t: calls.append((s, d, t)),
    )
    assert [s.index for s in scores] == [0, 4]
    assert all(isinstance(s, ViewScore) for s in scores)
    for s in scores:
        assert 0.25 < s.coverage < 0.9  # the sphere, inside its mask
        assert s.psnr > 22.0, s  # a smooth colour field is reconstructed well from six views
        assert 0.8 < s.ssim <= 1.0, s
        assert s.pixels == SIZE[0] * SIZE[1]
    assert ("adding views", 0, 6) in calls and ("adding views", 6, 6) in calls and ("rendering", 2, 2) in calls
    files = sorted(p.name for p in (tmp_path / "ev").iterdir())
    assert files == ["000_000.png", "004_004.png"]
    panel = vdtex.read_image(tmp_path / "ev" / "000_000.png")
    assert panel.shape == (SIZE[1], 3 * SIZE[0], 3)


def test_exposure_gain_is_the_least_squares_gain_per_channel() -> None:
    rng = np.random.default_rng(3)
    render = rng.uniform(0.1, 0.8, (20, 30, 3)).astype(np.float32)
    photo = render * np.float32([1.25, 0.9, 1.0])
    covered = np.ones((20, 30), bool)
    covered[:5] = False
    photo[:5] = 0.0  # outside the covered pixels: not counted
    np.testing.assert_allclose(exposure_gain(photo, render, covered), (1.25, 0.9, 1.0), rtol=1e-6)
    assert exposure_gain(photo, render, np.zeros((20, 30), bool)) == (1.0, 1.0, 1.0)
    assert exposure_gain(photo * 100, render, covered)[0] == 8.0  # a bound, not a blow-up


def test_evaluate_fits_each_held_out_photos_exposure_with_exposure_auto(scene: dict[str, Path]) -> None:
    records = vdtex.io.read_colmap(scene["sparse"], scene["images"], masks_dir=scene["masks"])
    auto = evaluate(records, scene["mesh.obj"], holdout=4, layers=3, exposure="auto")
    off = evaluate(records, scene["mesh.obj"], holdout=4, layers=3, exposure="off")
    assert all(s.gain == (1.0, 1.0, 1.0) for s in off)  # "off": the render as it is
    assert all(s.gain != (1.0, 1.0, 1.0) and all(0.8 < g < 1.25 for g in s.gain) for s in auto)
    assert [s.gain for s in evaluate(records, scene["mesh.obj"], holdout=4, layers=3)] == [s.gain for s in auto]
    fitted = evaluate(records, scene["mesh.obj"], holdout=4, layers=3, exposure="off", fit_gain=True)
    assert all(f.psnr >= o.psnr - 1e-9 for f, o in zip(fitted, off))  # a fitted gain never scores worse


def test_evaluate_dependent_and_errors(scene: dict[str, Path]) -> None:
    records = vdtex.io.read_colmap(scene["sparse"], scene["images"])  # no masks: render alpha only
    # Some dependent views over independent ones: the independent colour fills in where the
    # dependent views' hats do not reach.
    scores = evaluate(records, scene["mesh.obj"], holdout=8, layers=2, dependent=["002.png", 4, 6])
    assert len(scores) == 1 and scores[0].psnr > 22.0, scores
    # Every photo view-dependent: each also feeds the independent base coat (kind "both"), so the
    # held-out view, between the others' directions, is at least as good.
    alone = evaluate(records, scene["mesh.obj"], holdout=8, layers=2, dependent="all")
    assert alone[0].psnr > scores[0].psnr - 0.5, (alone, scores)
    with pytest.raises(ValueError, match="at least 2"):
        evaluate(records, scene["mesh.obj"], holdout=1)
    with pytest.raises(ValueError, match="no view named"):
        evaluate(records, scene["mesh.obj"], dependent=["nope.png"])
