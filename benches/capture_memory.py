"""Memory and time of view-dependent captures against the number of views (benches/README.md,
"Captures: memory and time").

A synthetic capture of the spot cow: N cameras evenly over the upper 80 % of a sphere at 2.5 object
radii, each image rendered at SIZE² from an independent model of ../shared/data/spot_diffuse (real
content and coverage, alpha = coverage). Every view is added with ``kind="both"`` and
``extreme_points="auto"``, as ``vdtex build --dependent all`` does; each N runs in its own process
so that its peak RSS (from the OS) is its own.

    python benches/capture_memory.py                 # N = 10, 40, 160 at 512²
    python benches/capture_memory.py --views 160 --size 512

Prints per N: the layers chosen, add and build seconds, peak RSS, what the model holds, and the
mean texture update and render time of five cameras between the views.
"""

from __future__ import annotations

import argparse
import json
import math
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
MESH = DATA / "spot" / "spot_triangulated.obj"


def cameras(n: int, size: int | tuple[int, int], radius: float, centre: np.ndarray, start: float = 0.0) -> list:
    """n cameras on a golden spiral over the upper 80 % of a sphere about `centre`, of `size`
    pixels (an int: square)."""
    import vdtex

    out = []
    for i in range(n):
        y = 1.0 - 1.6 * (i + 0.5) / n  # from +1 down to -0.6: the upper 80 %
        r = math.sqrt(max(0.0, 1.0 - y * y))
        a = (i + start) * math.pi * (3.0 - math.sqrt(5.0))
        eye = centre + radius * np.array([r * math.cos(a), y, r * math.sin(a)])
        up = (0.0, 0.0, 1.0) if abs(y) > 0.99 else (0.0, 1.0, 0.0)
        out.append(
            vdtex.Camera.look_at(
                eye, centre, fov_y_deg=40.0, size=(size, size) if isinstance(size, int) else size, up=up
            )
        )
    return out


def one(n: int, size: int) -> dict:
    """Build one capture of n views; the figures as a dict."""
    import vdtex
    from vdtex.capture import capture_model

    d = DATA / "spot_diffuse"
    source = capture_model(vdtex.io.read_colmap(d / "sparse", d / "images"), MESH, layers=3)
    lo, hi = source.surface.positions.min(0), source.surface.positions.max(0)
    centre, radius = (lo + hi) / 2, float(np.linalg.norm(hi - lo)) / 2
    cams = cameras(n, size, 2.5 * radius, centre)
    images = [source.render(c) for c in cams]
    del source
    t0 = time.perf_counter()
    choice = vdtex.auto_layers(MESH, cams, dependent=True)
    surface = vdtex.Surface.from_obj(MESH, layers=choice.layers)
    model = vdtex.Model(surface, dependent_layers=choice.dependent_layers)
    for img, c in zip(images, cams):
        model.add_view(img, c, kind="both", extreme_points="auto")
    t_add = time.perf_counter() - t0
    del images
    t1 = time.perf_counter()
    model.build()
    t_build = time.perf_counter() - t1
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    between = cameras(5, size, 2.5 * radius, centre, start=0.5)
    model.render(between[0])  # first use resolves the atlas and taps
    t2 = time.perf_counter()
    for c in between:
        model.texture(c)
    t_texture = (time.perf_counter() - t2) / len(between)
    t3 = time.perf_counter()
    for c in between:
        model.render(c)
    t_render = (time.perf_counter() - t3) / len(between)
    return {
        "views": n,
        "layers": surface.layers,
        "dependent_layers": model.settings.dependent_layers,
        "add_s": t_add,
        "build_s": t_build,
        "peak_rss": peak,
        "resident": model.resident_bytes,
        "pyramid": model.nbytes,
        "texture_ms": 1000 * t_texture,
        "render_ms": 1000 * t_render,
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--views", type=int, nargs="+", default=[10, 40, 160])
    p.add_argument("--size", type=int, default=512)
    p.add_argument("--one", type=int, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.one is not None:
        print(json.dumps(one(args.one, args.size)))
        return 0
    print(
        f"{'views':>5} {'L':>2} {'dep L':>5} {'add s':>6} {'build s':>7} {'peak RSS':>9} {'held':>8} "
        f"{'pyramid':>8} {'texture ms':>10} {'render ms':>9}"
    )
    for n in args.views:
        r = subprocess.run(
            [sys.executable, __file__, "--one", str(n), "--size", str(args.size)],
            check=True,
            capture_output=True,
            text=True,
        )
        f = json.loads(r.stdout.strip().splitlines()[-1])
        mib = 1 << 20
        print(
            f"{f['views']:>5} {f['layers']:>2} {f['dependent_layers']:>5} {f['add_s']:>6.1f} {f['build_s']:>7.1f} "
            f"{f['peak_rss'] / mib:>6.0f} MiB {f['resident'] / mib:>4.0f} MiB {f['pyramid'] / mib:>4.0f} MiB "
            f"{f['texture_ms']:>10.1f} {f['render_ms']:>9.1f}",
            flush=True,
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
