"""Memory and time of captures of many full-size photos (benches/README.md, "Scale: hundreds of
12-megapixel photos").

A synthetic capture of the spot cow, made once under --work and reused (not committed): 200
cameras evenly over the upper 80 % of a sphere at 2.5 object radii, each photo rendered at
4000 × 3000 (12 MP) from an independent model of ../shared/data/spot_diffuse (the mesh's real
texture as that capture sees it), saved as JPEG, with a COLMAP text model beside. Each run builds N
of them (spread evenly over the 200) with ``capture_model`` and its defaults, every photo
independent or every one ``"both"`` (``--dependent all``), in its own process so that its peak RSS
(from the OS) is its own. The process refuses to grow past --rss-limit (RLIMIT_AS is no use with the
GPU driver's mappings, so a thread polls the RSS and stops the run).

    python benches/scale_capture.py                          # N = 25, 50, 100, 200, independent
    python benches/scale_capture.py --dependent all --photos 200

Prints per N: the layers chosen, add and build seconds, seconds per photo, peak RSS, what the model
holds and its pyramid.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import resource
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
from capture_memory import cameras

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
MESH = DATA / "spot" / "spot_triangulated.obj"
TOTAL = 200
SIZE = (4000, 3000)


def make(work: Path) -> None:
    """The 200 photos and their COLMAP model under `work` (skipped when already there)."""
    import vdtex
    from vdtex.capture import capture_model

    if (work / "sparse" / "images.txt").is_file():
        return
    d = DATA / "spot_diffuse"
    source = capture_model(vdtex.io.read_colmap(d / "sparse", d / "images"), MESH, layers=3)
    lo, hi = source.surface.positions.min(0), source.surface.positions.max(0)
    cams = cameras(TOTAL, SIZE, 1.25 * float(np.linalg.norm(hi - lo)), (lo + hi) / 2)
    (work / "images").mkdir(parents=True, exist_ok=True)
    (work / "sparse").mkdir(exist_ok=True)
    from PIL import Image

    lines_c, lines_i = [], []
    for i, c in enumerate(cams):
        name = f"{i:03d}.jpg"
        img = source.render(c)
        rgb = np.clip(img[..., :3] * 255.0 + 0.5, 0, 255).astype(np.uint8)
        Image.fromarray(rgb).save(work / "images" / name, quality=92)
        fx, fy, cx, cy = (float(c.K[i, j]) for i, j in ((0, 0), (1, 1), (0, 2), (1, 2)))
        lines_c.append(f"{i + 1} PINHOLE {SIZE[0]} {SIZE[1]} {fx!r} {fy!r} {cx!r} {cy!r}")
        q = _quaternion(c.R)
        t = [float(x) for x in c.t]
        lines_i.append(f"{i + 1} {q[0]!r} {q[1]!r} {q[2]!r} {q[3]!r} {t[0]!r} {t[1]!r} {t[2]!r} {i + 1} {name}\n")
        print(f"photo {i + 1}/{TOTAL}", file=sys.stderr, flush=True)
    (work / "sparse" / "cameras.txt").write_text("\n".join(lines_c) + "\n")
    (work / "sparse" / "images.txt").write_text("\n".join(lines_i) + "\n")
    (work / "sparse" / "points3D.txt").write_text("")


def _quaternion(r: np.ndarray) -> tuple[float, float, float, float]:
    """(w, x, y, z) of a rotation matrix."""
    w = math.sqrt(max(0.0, 1.0 + r[0, 0] + r[1, 1] + r[2, 2])) / 2
    x = math.copysign(math.sqrt(max(0.0, 1.0 + r[0, 0] - r[1, 1] - r[2, 2])) / 2, r[2, 1] - r[1, 2])
    y = math.copysign(math.sqrt(max(0.0, 1.0 - r[0, 0] + r[1, 1] - r[2, 2])) / 2, r[0, 2] - r[2, 0])
    z = math.copysign(math.sqrt(max(0.0, 1.0 - r[0, 0] - r[1, 1] + r[2, 2])) / 2, r[1, 0] - r[0, 1])
    return float(w), float(x), float(y), float(z)


def _guard(limit: int) -> None:
    """Stops the process (exit 3) if its RSS passes `limit` bytes."""

    def poll() -> None:
        page = os.sysconf("SC_PAGE_SIZE")
        while True:
            with open("/proc/self/statm") as f:
                rss = int(f.read().split()[1]) * page
            if rss > limit:
                print(f"RSS {rss / 2**30:.1f} GiB passed the limit of {limit / 2**30:.1f} GiB", file=sys.stderr)
                os._exit(3)
            time.sleep(0.05)

    threading.Thread(target=poll, daemon=True).start()


def one(work: Path, n: int, dependent: str, keep: bool) -> dict:
    """Builds n of the photos; the figures as a dict."""
    import vdtex
    from vdtex.capture import capture_model

    records = vdtex.io.read_colmap(work / "sparse", work / "images")
    records = [records[(i * TOTAL) // n] for i in range(n)]
    dep = range(n) if dependent == "all" else ()
    t0 = time.perf_counter()
    model = capture_model(records, MESH, dependent=dep, build=False, keep_raster=keep)
    t_add = time.perf_counter() - t0
    t1 = time.perf_counter()
    model.build()
    t_build = time.perf_counter() - t1
    return {
        "photos": n,
        "layers": model.surface.layers,
        "dependent_layers": model.settings.dependent_layers,
        "add_s": t_add,
        "build_s": t_build,
        "peak_rss": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024,
        "resident": model.resident_bytes,
        "pyramid": model.nbytes,
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--photos", type=int, nargs="+", default=[25, 50, 100, 200])
    p.add_argument("--dependent", choices=("none", "all"), default="none")
    p.add_argument("--keep-raster", action="store_true", help="keep every photo's raster (the old behaviour)")
    p.add_argument("--work", type=Path, default=Path("/tmp/vdtex-scale"))
    p.add_argument("--rss-limit", type=float, default=14.0, help="GiB")
    p.add_argument("--one", type=int, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.one is not None:
        _guard(int(args.rss_limit * 2**30))
        print(json.dumps(one(args.work, args.one, args.dependent, args.keep_raster)))
        return 0
    make(args.work)
    print(
        f"{'photos':>6} {'L':>2} {'dep L':>5} {'add s':>6} {'build s':>7} {'s/photo':>7} {'peak RSS':>9} "
        f"{'held':>9} {'pyramid':>9}"
    )
    for n in args.photos:
        cmd = [sys.executable, __file__, "--one", str(n), "--dependent", args.dependent, "--work", str(args.work)]
        cmd += ["--rss-limit", str(args.rss_limit)] + (["--keep-raster"] if args.keep_raster else [])
        r = subprocess.run(cmd, capture_output=True, text=True)
        if r.returncode != 0:
            print(f"{n:>6} failed (exit {r.returncode}): {r.stderr.strip().splitlines()[-1:]}", flush=True)
            continue
        f = json.loads(r.stdout.strip().splitlines()[-1])
        mib = 1 << 20
        per = (f["add_s"] + f["build_s"]) / n
        print(
            f"{n:>6} {f['layers']:>2} {f['dependent_layers']!s:>5} {f['add_s']:>6.1f} {f['build_s']:>7.1f} "
            f"{per:>7.2f} {f['peak_rss'] / mib:>5.0f} MiB {f['resident'] / mib:>5.0f} MiB "
            f"{f['pyramid'] / mib:>5.0f} MiB",
            flush=True,
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
