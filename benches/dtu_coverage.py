"""Rasterised coverage of the DTU scan 24 visual hull against each view's mask.

Run: ``.venv/bin/python benches/dtu_coverage.py [--data ../shared/data/dtu_scan24]``. Prints, per
view, IoU, coverage (|hull ∩ mask| / |mask|) and precision (|hull ∩ mask| / |hull|), then min and
mean, and the time per rasterisation. The test suite asserts IoU ≥ 0.9 for every view
(tests/test_raster.py::test_dtu_visual_hull_matches_every_mask).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

import vdtex


def main() -> None:
    here = Path(__file__).resolve().parents[1]
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--data", type=Path, default=here.parent / "shared" / "data" / "dtu_scan24")
    p.add_argument("--supersample", type=int, default=1)
    args = p.parse_args()
    d = args.data
    print(f"GPU: {vdtex.gpu_info()['name']}")
    surface = vdtex.Surface.from_obj(d / "mesh.obj", layers=0)
    print(f"{d / 'mesh.obj'}: {surface.num_base_cells} layer-0 cells")
    records = vdtex.io.read_colmap(d / "sparse", d / "images", masks_dir=d / "masks")
    rows, times = [], []
    print(f"{'view':>8} {'IoU':>6} {'cover':>6} {'prec':>6}")
    for rec in records:
        mask = vdtex.read_image(rec.mask_path)
        mask = (mask if mask.ndim == 2 else mask[..., 0]) > 127
        t0 = time.perf_counter()
        raster = vdtex.rasterize(surface, rec.camera, supersample=args.supersample)
        times.append(time.perf_counter() - t0)
        hull = raster.coverage() > 0.5
        inter = (hull & mask).sum()
        row = (inter / (hull | mask).sum(), inter / mask.sum(), inter / hull.sum())
        rows.append(row)
        print(f"{Path(rec.name).stem:>8} {row[0]:6.3f} {row[1]:6.3f} {row[2]:6.3f}")
    a = np.array(rows)
    print(f"{'min':>8} {a[:, 0].min():6.3f} {a[:, 1].min():6.3f} {a[:, 2].min():6.3f}")
    print(f"{'mean':>8} {a[:, 0].mean():6.3f} {a[:, 1].mean():6.3f} {a[:, 2].mean():6.3f}")
    w, h = records[0].camera.size
    s = args.supersample
    print(f"rasterise {w * s}×{h * s}: median {np.median(times) * 1000:.1f} ms per view")


if __name__ == "__main__":
    main()
