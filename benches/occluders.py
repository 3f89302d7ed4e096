"""Transient occluders (issue 27): a copy of a capture (default ``spot_glossy``) in which a fifth of
the training photos carry a foreign opaque shape over 5–15 % of the object (a random polygon of a
random colour; seeded, written to a temporary folder, never committed), scored on the capture's
held-out set with ``outliers="reject"`` and ``"keep"``, next to the clean capture
(benches/README.md, "Occluders").

    python benches/occluders.py                        # spot_glossy, --dependent all
    python benches/occluders.py spot_diffuse --dependent none --seed 3

The photos' alpha (the object's coverage) is left as it is: like a mask made without the
occluder, it does not know the shape is there.
"""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

import numpy as np
from exposure import DATA, parser, score_all  # benches/exposure.py: the same scoring of a changed copy
from PIL import Image, ImageDraw


def shape(rng: np.random.Generator, centre: np.ndarray, radius: float) -> list[tuple[float, float]]:
    """A random star-shaped polygon around ``centre`` of mean radius ``radius``."""
    n = int(rng.integers(5, 10))
    # Angles spread all round, so the polygon holds its centre and grows with its radius.
    angles = rng.uniform(0, 2 * np.pi) + 2 * np.pi * (np.arange(n) + rng.uniform(-0.3, 0.3, n)) / n
    r = radius * rng.uniform(0.6, 1.4, n)
    return [(float(centre[0] + a * np.cos(t)), float(centre[1] + a * np.sin(t))) for a, t in zip(r, angles)]


def occlude(img: np.ndarray, rng: np.random.Generator) -> float:
    """Paints one opaque shape over 5–15 % of the object (alpha > 0.5) in ``img`` (RGBA u8), in
    place; returns the fraction of the object it covers."""
    obj = img[..., 3] > 127
    want = rng.uniform(0.05, 0.15)
    ys, xs = np.nonzero(obj)
    i = int(rng.integers(len(xs)))
    centre = np.array([xs[i], ys[i]], np.float64)
    colour = tuple(int(c) for c in rng.integers(0, 256, 3))
    points = shape(rng, np.zeros(2), 1.0)
    # The scale that covers the fraction wanted, by bisection on the polygon's size.
    lo, hi = 1.0, float(max(img.shape[:2]))
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        mask = polygon_mask(img.shape[:2], [(centre[0] + mid * x, centre[1] + mid * y) for x, y in points])
        covered = (mask & obj).sum() / obj.sum()
        lo, hi = (mid, hi) if covered < want else (lo, mid)
    mask = polygon_mask(img.shape[:2], [(centre[0] + hi * x, centre[1] + hi * y) for x, y in points])
    img[mask, :3] = colour
    return float((mask & obj).sum() / obj.sum())


def polygon_mask(shape_hw: tuple[int, ...], points: list[tuple[float, float]]) -> np.ndarray:
    canvas = Image.new("L", (shape_hw[1], shape_hw[0]), 0)
    ImageDraw.Draw(canvas).polygon(points, fill=255)
    return np.asarray(canvas) > 127


def occluded_copy(capture: Path, out: Path, seed: int, share: float = 0.2) -> dict[str, float]:
    """The capture's training photos under ``out``, a fifth of them (``share``) with an occluder;
    returns the occluded photos' names and the fraction of the object each covers."""
    rng = np.random.default_rng(seed)
    shutil.copytree(capture / "sparse", out / "sparse")
    shutil.copytree(capture / "images", out / "images")
    names = sorted(p.name for p in (capture / "images").iterdir())
    chosen = sorted(rng.choice(len(names), max(1, round(share * len(names))), replace=False))
    covered = {}
    for i in chosen:
        img = np.array(Image.open(capture / "images" / names[i]).convert("RGBA"))
        covered[names[i]] = occlude(img, rng)
        Image.fromarray(img).save(out / "images" / names[i])
    return covered


def main() -> None:
    args = parser(__doc__, "spot_glossy", "all").parse_args()
    with tempfile.TemporaryDirectory(prefix="vdtex-occluders-") as tmp:
        covered = occluded_copy(DATA / args.capture, Path(tmp), args.seed)
        fractions = np.array(list(covered.values()))
        print(
            f"{len(covered)} training photos occluded over {fractions.min():.1%}..{fractions.max():.1%} "
            f"of the object (seed {args.seed})"
        )
        variants = [{"outliers": "keep"}, {"outliers": "reject"}]
        rows = score_all(args, [("clean", DATA / args.capture), ("occluded", Path(tmp))], variants)
    clean = {r[1]["outliers"]: r for r in rows if r[0] == "clean"}
    print("\n| training photos | outliers | PSNR | SSIM | against the clean capture, same setting |")
    print("|---|---|---:|---:|---:|")
    for name, options, psnr, ssim in rows:
        outliers = options["outliers"]
        c = clean[outliers]
        print(f"| {name} | {outliers} | {psnr:.2f} dB | {ssim:.4f} | {psnr - c[2]:+.2f} dB, SSIM {ssim - c[3]:+.4f} |")


if __name__ == "__main__":
    main()
