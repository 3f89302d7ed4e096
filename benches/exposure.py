"""Exposure calibration on a capture whose photos changed exposure and white balance (issue 27):
a copy of a capture (default ``spot_diffuse``) with each training photo scaled by a random gain in
[0.6, 1.5] and per-channel white-balance factors in [0.85, 1.15] (seeded; written to a temporary
folder, never committed), scored on the capture's held-out set with ``exposure="auto"`` and
``"off"``, next to the unscaled capture (benches/README.md, "Exposure").

    python benches/exposure.py                     # spot_diffuse
    python benches/exposure.py spot_glossy --dependent all --seed 3

With ``exposure="auto"`` each held-out photo's own exposure is fitted as one gain before scoring
(:func:`vdtex.eval.exposure_gain`), as NeRF-in-the-wild evaluations do; "off" scores the render
as it is.
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image

import vdtex
from vdtex.eval import evaluate

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"


def scaled_copy(capture: Path, out: Path, seed: int) -> np.ndarray:
    """The capture's training photos, each scaled by a gain and white-balance factors, under
    ``out``; returns the (n, 3) factors in the order of the sorted file names."""
    rng = np.random.default_rng(seed)
    shutil.copytree(capture / "sparse", out / "sparse")
    (out / "images").mkdir(parents=True)
    names = sorted(p.name for p in (capture / "images").iterdir())
    factors = rng.uniform(0.6, 1.5, (len(names), 1)) * rng.uniform(0.85, 1.15, (len(names), 3))
    for name, f in zip(names, factors):
        img = np.asarray(Image.open(capture / "images" / name)).astype(np.float64)
        img[..., :3] = np.clip(np.round(img[..., :3] * f), 0, 255)
        Image.fromarray(img.astype(np.uint8)).save(out / "images" / name)
    return factors


def score(capture: Path, heldout: Path, mesh: Path, dependent: str, **options: Any) -> tuple[float, float, float]:
    """Mean held-out PSNR, SSIM and the seconds it took of a model of ``capture`` built with
    ``options`` (settings, ``fit_gain``), on the photos of ``heldout``."""
    records = vdtex.io.read_colmap(capture / "sparse", capture / "images")
    held = vdtex.io.read_colmap(heldout / "sparse", heldout / "images")
    t0 = time.perf_counter()
    scores = evaluate(records, mesh, heldout=held, dependent=dependent, **options)
    return (
        float(np.mean([s.psnr for s in scores])),
        float(np.mean([s.ssim for s in scores])),
        time.perf_counter() - t0,
    )


def parser(doc: str | None, capture: str, dependent: str) -> argparse.ArgumentParser:
    """The options of a bench that scores a changed copy of a capture."""
    p = argparse.ArgumentParser(description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("capture", nargs="?", default=capture, help="a capture in ../shared/data with heldout/")
    p.add_argument("--mesh", default=str(DATA / "spot" / "spot_triangulated.obj"))
    p.add_argument("--dependent", default=dependent, help="which photos are view-dependent (none, all)")
    p.add_argument("--seed", type=int, default=1)
    return p


def score_all(
    args: argparse.Namespace, copies: list[tuple[str, Path]], variants: list[dict[str, Any]]
) -> list[tuple[str, dict[str, Any], float, float]]:
    """Every copy of the capture scored with every variant of the options, each printed as it
    comes: (copy, options, PSNR, SSIM)."""
    held, mesh, rows = DATA / args.capture / "heldout", Path(args.mesh), []
    for name, folder in copies:
        for options in variants:
            psnr, ssim, seconds = score(folder, held, mesh, args.dependent, **options)
            rows.append((name, options, psnr, ssim))
            how = " ".join(f"{k}={v}" for k, v in options.items())
            print(f"{name:<9} {how:<32}  {psnr:6.2f} dB  SSIM {ssim:.4f}  ({seconds:.1f} s)")
    return rows


def main() -> None:
    args = parser(__doc__, "spot_diffuse", "none").parse_args()
    capture = DATA / args.capture
    with tempfile.TemporaryDirectory(prefix="vdtex-exposure-") as tmp:
        factors = scaled_copy(capture, Path(tmp), args.seed)
        print(f"{len(factors)} training photos scaled by {factors.min():.2f}..{factors.max():.2f} (seed {args.seed})")
        variants = [{"exposure": e, "fit_gain": f} for e, f in (("off", False), ("off", True), ("auto", True))]
        rows = score_all(args, [("unscaled", capture), ("scaled", Path(tmp))], variants)
    base = rows[0][2]
    print("\n| training photos | exposure | held-out photo's gain | PSNR | SSIM | against the unscaled capture, off |")
    print("|---|---|---|---:|---:|---:|")
    for name, options, psnr, ssim in rows:
        gain = "fitted" if options["fit_gain"] else "as is"
        print(f"| {name} | {options['exposure']} | {gain} | {psnr:.2f} dB | {ssim:.4f} | {psnr - base:+.2f} dB |")


if __name__ == "__main__":
    main()
