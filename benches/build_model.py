"""Build a model from every view of a real capture and report what the pyramids hold.

Run: ``.venv/bin/python benches/build_model.py dtu_scan24`` (or ``castle``; ``--layers``,
``--dependent N`` to make every N-th view dependent with automatic extreme points). Prints the
views' depths, per layer the fraction of cells by provenance, the time of each step and the peak
memory (max RSS) of the process.
"""

from __future__ import annotations

import argparse
import resource
import time
from pathlib import Path

import numpy as np

import vdtex

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("scene", choices=["dtu_scan24", "castle"])
    p.add_argument("--layers", type=int, default=5)
    p.add_argument("--dependent", type=int, default=0, help="make every N-th view dependent (0: none)")
    p.add_argument(
        "--kind",
        choices=["dependent", "both"],
        default="dependent",
        help="kind of those views (both: also part of the independent base coat, as `--dependent all`)",
    )
    p.add_argument("--supersample", type=int, default=2)
    args = p.parse_args()
    d = DATA / args.scene
    print(f"GPU: {vdtex.gpu_info()['name']}")
    t0 = time.perf_counter()
    surface = vdtex.Surface.from_obj(d / "mesh.obj", layers=args.layers)
    masks = d / "masks" if (d / "masks").is_dir() else None
    records = vdtex.io.read_colmap(d / "sparse", d / "images", masks_dir=masks)
    t_load = time.perf_counter() - t0
    print(f"{args.scene}: {surface.num_base_cells} layer-0 cells, L = {args.layers}, {len(records)} views")

    model = vdtex.Model(surface, supersample=args.supersample, hemisphere="auto")
    t0 = time.perf_counter()
    t_decode = 0.0
    for i, rec in enumerate(records):
        t1 = time.perf_counter()
        image = rec.image
        t_decode += time.perf_counter() - t1
        dep = args.dependent and i % args.dependent == 0
        kind, extreme = (args.kind, "auto") if dep else ("independent", None)
        model.add_view(image, rec.camera, kind=kind, extreme_points=extreme)
    t_views = time.perf_counter() - t0
    depths = np.array([v.depth for v in model.views])
    print(f"view depths: min {depths.min():.2f}, median {np.median(depths):.2f}, max {depths.max():.2f}")

    t0 = time.perf_counter()
    model.build()
    t_build = time.perf_counter() - t0

    names = [p.name.lower() for p in vdtex.Provenance]
    print(f"{'layer':>5} {'cells':>12} " + " ".join(f"{n:>9}" for n in names))
    for k in range(args.layers + 1):
        c = model.provenance_counts(k)
        total = sum(c.values())
        print(f"{k:>5} {total:>12} " + " ".join(f"{c[n] / total:9.4f}" for n in names))
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"load mesh + model files {t_load:.2f} s; decode images {t_decode:.2f} s")
    print(f"rasterise + cache {len(records)} views {t_views - t_decode:.2f} s")
    print(f"build pyramids {t_build:.2f} s; stored data {model.nbytes / 2**20:.1f} MiB; peak RSS {peak:.0f} MiB")

    # Re-image one view (painting) and rebuild: only that view's contributions are redone.
    # The first repaint of a view also finds where its entries sit (kept for the next ones).
    view = model.views[len(model.views) // 2]
    original = view.image.copy()
    painted = original.copy()
    painted[..., :3] = 1.0 - painted[..., :3]
    w, h = view.camera.size
    for which, image in [("first", painted), ("second", original), ("third", painted)]:
        t0 = time.perf_counter()
        view.image = image
        model.build()
        print(f"re-image one {w}×{h} view and rebuild ({which} time): {(time.perf_counter() - t0) * 1000:.0f} ms")


if __name__ == "__main__":
    main()
