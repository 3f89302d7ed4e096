"""GPU id rasterisation (DESIGN.md §3) against a CPU ray cast, projections and real masks."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import data_dir

import vdtex


def ray_cast(surface: vdtex.Surface, camera: vdtex.Camera, s: int) -> tuple[np.ndarray, np.ndarray]:
    """Closest hit of the ray through every id pixel centre with the cells' two triangles:
    (cell (H·s, W·s) int64, −1 for misses; t along the unit ray)."""
    w, h = camera.size
    ys, xs = np.mgrid[0 : h * s, 0 : w * s]
    px = np.stack([(xs.ravel() + 0.5) / s, (ys.ravel() + 0.5) / s], -1)
    k = camera.K
    d_cam = np.stack([(px[:, 0] - k[0, 2]) / k[0, 0], (px[:, 1] - k[1, 2]) / k[1, 1], np.ones(len(px))], -1)
    d = d_cam @ camera.R  # Rᵀ·d for each row
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    o = camera.position
    corners = surface.positions[surface.cells].astype(np.float64)  # (N, 4, 3): P00, P10, P11, P01
    best_t = np.full(len(px), np.inf)
    best_c = np.full(len(px), -1)
    for tri in ((0, 1, 2), (0, 2, 3)):
        a, b, c = corners[:, tri[0]], corners[:, tri[1]], corners[:, tri[2]]
        for cell in range(len(corners)):
            e1, e2 = b[cell] - a[cell], c[cell] - a[cell]
            q = np.cross(d, e2)
            det = q @ e1
            with np.errstate(divide="ignore", invalid="ignore"):
                sv = o - a[cell]
                u = (q @ sv) / det
                r = np.cross(sv, e1)
                v = (d @ r) / det
                t = (r @ e2) / det
            hit = (np.abs(det) > 1e-12) & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0) & (t < best_t)
            best_t[hit] = t[hit]
            best_c[hit] = cell
    return best_c.reshape(h * s, w * s), best_t.reshape(h * s, w * s)


@pytest.fixture(scope="module")
def small_sphere() -> vdtex.Surface:
    from conftest import sphere_mesh

    v, f = sphere_mesh(8, 12)
    return vdtex.Surface(v, f, layers=3)


@pytest.mark.parametrize("supersample", [1, 2])
def test_cells_agree_with_a_cpu_ray_cast(small_sphere: vdtex.Surface, supersample: int) -> None:
    cam = vdtex.Camera.look_at((0.6, 0.9, 2.8), (0.05, 0.0, 0.0), fov_y_deg=50, size=(64, 48))
    r = vdtex.rasterize(small_sphere, cam, supersample=supersample)
    assert r.cell.shape == (48 * supersample, 64 * supersample) and r.cell.dtype == np.int64
    assert r.uv.shape == (*r.cell.shape, 2) and r.uv.dtype == np.float32
    ref, t = ray_cast(small_sphere, cam, supersample)
    covered = (ref >= 0) | (r.cell >= 0)
    agree = (ref == r.cell) & covered
    assert covered.sum() > 1000
    assert agree.sum() / covered.sum() >= 0.995
    # Depth is camera z of the hit point.
    ys, xs = np.nonzero(agree)
    k = cam.K
    d_cam = np.stack(
        [
            ((xs + 0.5) / supersample - k[0, 2]) / k[0, 0],
            ((ys + 0.5) / supersample - k[1, 2]) / k[1, 1],
            np.ones(len(xs)),
        ],
        -1,
    )
    d = d_cam @ cam.R
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    pts = cam.position + t[ys, xs, None] * d
    _, z = cam.project(pts)
    assert np.allclose(r.depth[ys, xs], z, rtol=1e-3)
    # Interpolated (u, v) stay in the cell up to float32 interpolation error (keys clamp them).
    assert (r.uv[r.cell >= 0] >= -1e-3).all() and (r.uv[r.cell >= 0] <= 1 + 1e-3).all()


def test_projected_cell_centres_land_on_their_cells(sphere: vdtex.Surface) -> None:
    cam = vdtex.Camera.look_at((0.5, 0.8, 3.5), (0, 0, 0), fov_y_deg=40, size=(320, 240))
    s = 2
    r = vdtex.rasterize(sphere, cam, supersample=s)
    for k in (0, 1, 2):
        centres = sphere.cell_centers(k).astype(np.float64)
        normals = sphere.cell_normals(k)
        to_cam = cam.position - centres
        facing = np.einsum("ij,ij->i", normals, to_cam / np.linalg.norm(to_cam, axis=1)[:, None]) > 0.3
        px, _ = cam.project(centres[facing])
        xi, yi = np.floor(px * s).astype(int).T
        inside = (xi >= 0) & (xi < r.cell.shape[1]) & (yi >= 0) & (yi < r.cell.shape[0])
        assert inside.all()
        layer0 = np.nonzero(facing)[0] // 4**k
        hit = r.cell[yi, xi]
        assert (hit == layer0).mean() >= 0.995, f"layer {k}"
        # At layer k the id pixel's own (u, v) falls in the same layer-k cell.
        keys = sphere.cell_keys(k, hit, r.uv[yi, xi])
        assert (keys == np.nonzero(facing)[0]).mean() >= 0.99


def test_tiles_reproduce_the_whole_id_buffer(sphere: vdtex.Surface) -> None:
    cam = vdtex.Camera.look_at((1.0, 0.3, 2.5), (0, 0, 0), fov_y_deg=45, size=(150, 110))
    whole = vdtex.rasterize(sphere, cam, supersample=2)
    tiled = vdtex.rasterize(sphere, cam, supersample=2, max_tile=64)
    assert (whole.cell == tiled.cell).mean() >= 0.999
    same = (whole.cell == tiled.cell) & (whole.cell >= 0)
    assert np.abs(whole.uv[same] - tiled.uv[same]).max() < 1e-3


def test_coverage_and_background(sphere: vdtex.Surface) -> None:
    cam = vdtex.Camera.look_at((0, 0, 4), (0, 0, 0), fov_y_deg=40, size=(100, 80))
    r = vdtex.rasterize(sphere, cam, supersample=2)
    cov = r.coverage()
    assert cov.shape == (80, 100)
    assert cov[0, 0] == 0 and cov[40, 50] == 1
    assert (r.depth[r.cell < 0] == 0).all()
    # A camera looking away sees nothing.
    away = vdtex.Camera.look_at((0, 0, 4), (0, 0, 8), size=(32, 32))
    assert (vdtex.rasterize(sphere, away).cell == -1).all()


def test_bad_supersample(sphere: vdtex.Surface) -> None:
    cam = vdtex.Camera.look_at((0, 0, 4), (0, 0, 0), size=(16, 16))
    for s in (0, 5):
        with pytest.raises(ValueError, match="supersample must be in 1..=4"):
            vdtex.rasterize(sphere, cam, supersample=s)


def test_dtu_visual_hull_matches_every_mask() -> None:
    """The rasterised coverage of dtu_scan24/mesh.obj and each view's mask agree with IoU ≥ 0.9."""
    d = data_dir("dtu_scan24")
    surface = vdtex.Surface.from_obj(d / "mesh.obj", layers=0)
    records = vdtex.io.read_colmap(d / "sparse", d / "images", masks_dir=d / "masks")
    assert len(records) == 49
    ious = []
    for rec in records:
        mask = vdtex.read_image(rec.mask_path)
        mask = (mask if mask.ndim == 2 else mask[..., 0]) > 127
        cov = vdtex.rasterize(surface, rec.camera, supersample=1).coverage() > 0.5
        ious.append((cov & mask).sum() / (cov | mask).sum())
    print("IoU per view:", " ".join(f"{v:.3f}" for v in ious))
    assert min(ious) >= 0.9, ious
