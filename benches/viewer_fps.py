"""Frame rate of the viewer with a browser in the loop: headless Chromium orbits a model with
real mouse input, and the page counts the frames it shows, at reduced and at full size.

    python benches/viewer_fps.py MODEL.vdt [--seconds 8] [--screenshot docs/viewer.png]
    python benches/viewer_fps.py demo            # the built-in demo's model

Prints frames per second while dragging (drag frames: the last texture drawn at the size asked,
refilled beside them), the server's render time per frame, and the time from releasing the
mouse to the exact full-size frame. Needs Debian's chromium and websocket-client.
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests" / "viewer"))

from browser import Chromium

import vdtex


def demo_model(folder: Path) -> Path:
    from vdtex.demo import demo_model

    model, views = demo_model()
    return model.save(folder / "demo.vdt", names=[n for n, _ in views])


def orbit(b: Chromium, seconds: float, centre: tuple[float, float], radius: float) -> None:
    """Hold the left button and move in a circle for ``seconds`` (events at about 60 Hz)."""
    b.mouse("mousePressed", centre[0] + radius, centre[1])
    start = time.perf_counter()
    while (t := time.perf_counter() - start) < seconds:
        a = 2 * math.pi * t / 4.0
        b.mouse("mouseMoved", centre[0] + radius * math.cos(a), centre[1] + radius * math.sin(a))
        time.sleep(1 / 60)
    b.mouse("mouseReleased", centre[0] + radius * math.cos(a), centre[1] + radius * math.sin(a))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("model", help="a .vdt file, or 'demo'")
    p.add_argument("--seconds", type=float, default=8.0, help="orbit this long per size")
    p.add_argument("--window", default="1100x760", help="browser window, WxH")
    p.add_argument("--screenshot", help="save a screenshot of the page at rest (views shown) here")
    p.add_argument("--mode", default="full")
    p.add_argument("--snap", type=int, help="snap to this view before the screenshot")
    p.add_argument("--dolly", type=float, default=0.0, help="wheel this far (pixels; > 0 out) before the screenshot")
    args = p.parse_args()
    width, height = (int(x) for x in args.window.split("x"))
    with tempfile.TemporaryDirectory() as tmp:
        path = demo_model(Path(tmp)) if args.model == "demo" else Path(args.model)
        with vdtex.view(path, open_browser=False) as viewer, Chromium(width, height) as b:
            t0 = time.perf_counter()
            b.open(viewer.url)
            b.wait_for("window.vdtexViewer && window.vdtexViewer.idle()", 600)
            first = time.perf_counter() - t0
            viewer.wait_prepared(1200)
            prepared = time.perf_counter() - t0
            canvas = b.eval("[document.getElementById('frame').width, document.getElementById('frame').height]")
            print(
                f"{path.name}: canvas {canvas[0]}×{canvas[1]}, first frame {first:.1f} s, layers ready {prepared:.1f} s"
            )
            if args.mode != "full":
                b.eval(f"(() => {{ const s = document.getElementById('mode'); s.value = '{args.mode}'; "
                       "s.dispatchEvent(new Event('change')); })()")  # fmt: skip
                b.wait_for("window.vdtexViewer.idle()", 600)
            centre = (canvas[0] / 2, canvas[1] / 2)
            for scale in ("0.5", "1"):
                b.eval(f"(() => {{ const s = document.getElementById('dragScale'); s.value = '{scale}'; }})()")
                before = b.eval("window.vdtexViewer.state().stats")
                refills = b.eval("window.vdtexViewer.state().shown.refills")
                b.eval("window.vdtexViewer.resetTimes()")
                t = time.perf_counter()
                orbit(b, args.seconds, centre, 0.25 * min(canvas))
                elapsed = time.perf_counter() - t
                after = b.eval("window.vdtexViewer.state().stats")
                record = b.eval("window.vdtexViewer.frameTimes()")
                t = time.perf_counter()
                b.wait_for("window.vdtexViewer.idle()", 600)
                settle = time.perf_counter() - t
                frames = after["drag"] - before["drag"]
                refills = b.eval("window.vdtexViewer.state().shown.refills") - refills
                render = sorted(record["render"]) or [float("nan")]
                server = sorted(record["server"]) or [float("nan")]
                gap = max(record["gaps"], default=float("nan"))
                size = "½" if scale == "0.5" else "full"
                print(
                    f"  drag at {size} size: {frames / elapsed:5.1f} frames/s over {elapsed:.1f} s "
                    f"(median draw {render[len(render) // 2]:.0f} ms, server {server[len(server) // 2]:.0f} ms; "
                    f"longest gap {gap:.0f} ms; {refills / elapsed:.1f} texture refills/s); "
                    f"exact frame {settle * 1e3:.0f} ms after release"
                )
            if args.screenshot:
                b.eval("document.getElementById('dragScale').value = '0.5'")
                if args.snap is not None:
                    b.eval(f"(() => {{ const s = document.getElementById('snap'); s.value = '{args.snap}'; "
                           "s.dispatchEvent(new Event('change')); })()")  # fmt: skip
                    b.wait_for("window.vdtexViewer.idle()", 600)
                b.eval("document.getElementById('frusta').click()")
                if args.dolly:
                    b.call(
                        "Input.dispatchMouseEvent",
                        type="mouseWheel",
                        x=centre[0],
                        y=centre[1],
                        deltaX=0,
                        deltaY=args.dolly,
                    )
                b.wait_for("window.vdtexViewer.idle()", 600)
                time.sleep(0.3)
                b.screenshot(args.screenshot)
                print(f"  screenshot {args.screenshot}")


if __name__ == "__main__":
    main()
