"""Export of the textured surface: OBJ + MTL + PNG and GLB, readable by trimesh."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from conftest import sphere_mesh

import vdtex


@pytest.fixture(scope="module")
def model() -> vdtex.Model:
    v, f = sphere_mesh(8, 12)
    m = vdtex.Model(vdtex.Surface(v, f, layers=3), texels_per_cell=6)
    for i, cam in enumerate(vdtex.camera.orbit(6, radius=4.0, elevation_deg=10, size=(96, 96))):
        m.add_view(np.full((96, 96, 3), 0.1 + 0.12 * i, np.float32), cam)
    return m


def cam() -> vdtex.Camera:
    return vdtex.camera.orbit(1, radius=4.0, elevation_deg=10, size=(96, 96))[0]


def test_obj_loads_in_trimesh_with_uvs_and_its_texture(model, tmp_path) -> None:
    paths = model.export_obj(tmp_path / "out", cam(), name="sphere")
    assert [p.name for p in paths] == ["sphere.obj", "sphere.mtl", "sphere.png"]
    mesh = trimesh.load(paths[0], force="mesh", process=False)
    n = model.surface.num_base_cells
    assert len(mesh.faces) == 2 * n
    uv = mesh.visual.uv
    assert uv.shape == (len(mesh.vertices), 2) and uv.min() >= 0 and uv.max() <= 1
    image = np.asarray(mesh.visual.material.image)
    assert image.shape[:2] == (model.atlas_size, model.atlas_size)
    # The texture trimesh loaded is the atlas for the camera, at 8 bits.
    atlas = model.texture(cam())
    np.testing.assert_allclose(image[..., :3] / 255.0, atlas[..., :3], atol=1 / 255 + 1e-6)
    # Each vertex's UV points (OBJ: origin bottom-left) into its cell's tile interior.
    tile = model.texels_per_cell + 2
    px = np.stack([uv[:, 0] * model.atlas_size, (1 - uv[:, 1]) * model.atlas_size], 1)
    inner = (px % tile >= 1 - 1e-3) & (px % tile <= tile - 1 + 1e-3)
    assert inner.all()


def test_glb_loads_in_trimesh(model, tmp_path) -> None:
    path = model.export_glb(tmp_path / "sphere.glb", cam(), mode="independent")
    scene = trimesh.load(path, process=False)
    mesh = next(iter(scene.geometry.values())) if isinstance(scene, trimesh.Scene) else scene
    assert len(mesh.faces) == 2 * model.surface.num_base_cells
    assert mesh.visual.uv.shape == (len(mesh.vertices), 2)
    np.testing.assert_allclose(mesh.vertices.min(0), model.surface.positions.min(0), atol=1e-5)


def test_atlas_as_float_exr(model, tmp_path) -> None:
    atlas = model.texture(cam())
    vdtex.save_image(tmp_path / "atlas.exr", atlas)
    np.testing.assert_array_equal(vdtex.read_image(tmp_path / "atlas.exr"), atlas)


def test_bad_exports_leave_nothing_behind(model, tmp_path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    with pytest.raises((OSError, vdtex.VdtexError)):
        model.export_obj(blocker, cam())
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]
    with pytest.raises(ValueError, match="name"):
        model.export_obj(tmp_path / "x", cam(), name="two words")
    with pytest.raises(ValueError, match="mode"):
        model.export_glb(tmp_path / "x.glb", cam(), mode="shiny")  # type: ignore[arg-type]
    assert not (tmp_path / "x.glb").exists()


EXPORT_UNDER_A_SIZE_LIMIT = """
import resource, signal, sys
import vdtex
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit fails with EFBIG, as on a full disk
resource.setrlimit(resource.RLIMIT_FSIZE, (4096, 4096))
m = vdtex.Model.load(sys.argv[1])
cam = vdtex.camera.orbit(1, radius=4.0, elevation_deg=10, size=(96, 96))[0]
try:
    m.export_obj(sys.argv[2], cam)
    print("wrote")
except OSError as e:
    print("failed:", e)
"""


def test_an_export_that_runs_out_of_space_leaves_no_folder(model, tmp_path) -> None:
    """Files may not grow past 4 KiB (RLIMIT_FSIZE, the way a full disk fails a write): the export
    fails, and the folders it made for it are gone again; one that was there stays."""
    import subprocess
    import sys

    saved = model.save(tmp_path / "m.vdt")
    target = tmp_path / "new" / "deeper"
    run = [sys.executable, "-c", EXPORT_UNDER_A_SIZE_LIMIT, str(saved), str(target)]
    out = subprocess.run(run, capture_output=True, text=True, timeout=120).stdout
    assert out.startswith("failed:") and "model.obj" in out, out
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.vdt"]
    (tmp_path / "kept").mkdir()
    run[-1] = str(tmp_path / "kept")
    assert subprocess.run(run, capture_output=True, text=True, timeout=120).stdout.startswith("failed:")
    assert (tmp_path / "kept").is_dir() and list((tmp_path / "kept").iterdir()) == []
