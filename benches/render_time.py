"""Render time of a saved model from a capture's cameras: the first frame after loading, the warm
median, its halves (refill of the texture, draw), zoomed-in frames and the viewer's drag (a draw
from another camera than the last refill).

    python benches/render_time.py MODEL.vdt SPARSE [--size 1416x1064] [--repeats 2]

SPARSE is a COLMAP model folder whose cameras are rendered (the capture's own or held-out ones).
"Zoomed in" is each of the first four cameras with its focal length tripled. Run an older build
beside it (``PYTHONPATH=old/python``) in the same sitting to compare: this machine drifts.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

import vdtex
from vdtex.io import read_colmap_cameras


def ms(samples: list[float]) -> str:
    return f"{statistics.median(samples) * 1e3:.1f}"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("model")
    p.add_argument("sparse")
    p.add_argument("--size", default=None, help="WxH of the renders (default: the cameras' own)")
    p.add_argument("--repeats", type=int, default=2)
    a = p.parse_args()
    size = tuple(int(x) for x in a.size.split("x")) if a.size else None
    m = vdtex.Model.load(a.model)
    cams = [c for _, c in read_colmap_cameras(a.sparse)]
    t = time.perf_counter()
    m.render(cams[0], size=size)
    first = time.perf_counter() - t
    for c in cams[:3]:
        m.render(c, size=size)
    render, refill, draw = [], [], []
    for _ in range(a.repeats):
        for c in cams:
            t = time.perf_counter()
            m.render(c, size=size)
            render.append(time.perf_counter() - t)
            t = time.perf_counter()
            m.refill_texture(c)
            refill.append(time.perf_counter() - t)
            t = time.perf_counter()
            m.draw(c, size=size)
            draw.append(time.perf_counter() - t)
    zoom = []
    for c in cams[:4]:
        k = np.array(c.K)
        k[0, 0] *= 3
        k[1, 1] *= 3
        z = vdtex.Camera(k, c.R, c.t, size=c.size)
        m.render(z, size=size)
        t = time.perf_counter()
        m.render(z, size=size)
        zoom.append(time.perf_counter() - t)
    drag = []
    for i, c in enumerate(cams):
        m.refill_texture(cams[i - 1])
        t = time.perf_counter()
        m.draw(c, size=size)
        drag.append(time.perf_counter() - t)
    print(
        f"first {first * 1e3:.0f} ms; warm render {ms(render)} ms (refill {ms(refill)}, draw {ms(draw)}); "
        f"zoomed in {ms(zoom)} ms; drag draw {ms(drag)} ms"
    )


if __name__ == "__main__":
    main()
