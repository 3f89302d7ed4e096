"""A calibrated photo capture (COLMAP) → a view-dependent texture model → renders and exports.

    python examples/colmap_capture.py ../shared/data/dtu_scan24 out/

The capture folder holds ``sparse/`` (COLMAP text or binary model), ``images/``, a mesh
(``mesh.obj`` or the one OBJ in the folder) and optionally ``masks/``.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

import vdtex
import vdtex.eval as vdtex_eval


def main(capture: Path, out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    masks = capture / "masks" if (capture / "masks").is_dir() else None
    records = vdtex.io.read_colmap(capture / "sparse", capture / "images", masks_dir=masks)
    mesh = capture / "mesh.obj" if (capture / "mesh.obj").exists() else next(capture.glob("*.obj"))
    surface = vdtex.Surface.from_obj(mesh, layers=5)
    print(f"{len(records)} photos, {surface}")

    # Every 8th photo is held out to judge the result; the rest build the model.
    train = [r for i, r in enumerate(records) if i % 8]
    test = [r for i, r in enumerate(records) if i % 8 == 0]
    model = vdtex.Model(surface)
    model.add_records(train, progress=None)
    t = time.perf_counter()
    model.build(progress=True)
    print(f"built in {time.perf_counter() - t:.1f} s, {model.nbytes / 2**20:.0f} MiB of intermediate data")
    model.save(out / "capture.vdt")

    for rec in test:
        img = model.render(rec.camera)  # (h, w, 4) float32, alpha 0 off the surface
        photo = rec.image[..., :3].astype(np.float32) / np.iinfo(rec.image.dtype).max
        covered = img[..., 3] > 0.5
        psnr = vdtex_eval.psnr(img[..., :3], photo, covered)
        print(f"held-out {rec.name}: PSNR {psnr:.2f} dB over {covered.mean():.0%} of the pixels")
        vdtex.save_image(out / f"render_{Path(rec.name).stem}.png", img)
        vdtex.save_image(out / f"coverage_{Path(rec.name).stem}.png", model.render(rec.camera, "coverage"))

    # A textured mesh for Blender / MeshLab, with the atlas seen from the first held-out camera.
    paths = model.export_obj(out / "obj", test[0].camera)
    model.export_glb(out / "capture.glb", test[0].camera)
    vdtex.save_image(out / "atlas.exr", model.texture(test[0].camera))  # float atlas
    print("wrote", out, [p.name for p in paths])


if __name__ == "__main__":
    main(Path(sys.argv[1]), Path(sys.argv[2] if len(sys.argv) > 2 else "capture-out"))
