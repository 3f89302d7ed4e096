"""``vdtex eval``: hold out photos, build from the rest and score renders of the held-out ones."""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .. import _vdtex
from ..errors import InputError
from .args import MODES, Command, add_capture_args, add_model_args, int_at_least, model_options
from .common import Say, dependent_spec, read_capture, some

if TYPE_CHECKING:
    from ..io import ViewRecord


def add(command: Command) -> None:
    """The ``vdtex eval`` subcommand."""
    v = command(
        "eval",
        "build from all but every K-th photo and score renders of those (PSNR, SSIM)",
        "Hold out every K-th view (index % K == 0), build from the rest, render the held-out views at their\n"
        "photos' size and print PSNR and SSIM over the covered pixels (rendered alpha > 0.5, and inside the\n"
        "photo's mask when there is one), per view and their mean. Writes photo | render | error side-by-sides\n"
        "and scores.csv to -o.\n\n"
        "example:\n"
        "  vdtex eval --colmap scan/sparse --images scan/images --masks scan/masks --mesh scan/mesh.obj",
    )
    add_capture_args(v)
    add_model_args(v)
    v.add_argument(
        "--holdout",
        type=int_at_least(2),
        default=8,
        metavar="K",
        help="hold out views 0, K, 2K, ... (default 8; unused with a separate held-out set)",
    )
    held = v.add_argument_group("a separate held-out set (instead of --holdout)")
    one_held = held.add_mutually_exclusive_group()
    one_held.add_argument("--heldout-colmap", metavar="SPARSE", help="COLMAP model of the held-out photos")
    one_held.add_argument("--heldout-transforms", metavar="FILE", help="transforms.json of the held-out photos")
    held.add_argument("--heldout-images", metavar="DIR", help="folder of the held-out photos")
    held.add_argument("--heldout-masks", metavar="DIR", help="folder of the held-out photos' masks")
    v.add_argument("--mode", choices=MODES, default="full", help="render mode of the held-out views (default full)")
    v.add_argument(
        "-o", "--output", default="vdtex-eval", metavar="DIR", help="folder for the side-by-sides (vdtex-eval/)"
    )
    v.set_defaults(func=run)


def _fmt_db(x: float) -> str:
    return "inf" if math.isinf(x) else ("n/a" if math.isnan(x) else f"{x:.2f}")


def _fmt_ssim(x: float) -> str:
    return "n/a" if math.isnan(x) else f"{x:.4f}"


def _read_heldout(args: argparse.Namespace) -> list[ViewRecord] | None:
    from ..io import read_colmap, read_transforms

    if args.heldout_colmap is not None:
        if args.heldout_images is None:
            raise InputError("--heldout-colmap needs --heldout-images DIR, the folder the held-out photos are in")
        records = read_colmap(args.heldout_colmap, args.heldout_images, masks_dir=args.heldout_masks)
        return some(records, args.heldout_colmap, None, "to score")
    if args.heldout_transforms is not None:
        records = read_transforms(args.heldout_transforms, images_dir=args.heldout_images, masks_dir=args.heldout_masks)
        return some(records, None, args.heldout_transforms, "to score")
    if args.heldout_images is not None or args.heldout_masks is not None:
        raise InputError("--heldout-images and --heldout-masks need --heldout-colmap or --heldout-transforms")
    return None


def run(args: argparse.Namespace) -> None:
    from ..eval import evaluate

    say = Say(args.quiet)
    t0 = time.perf_counter()
    records = read_capture(args)
    heldout = _read_heldout(args)
    out = Path(args.output)
    scores = evaluate(
        records,
        args.mesh,
        holdout=args.holdout,
        heldout=heldout,
        dependent=dependent_spec(args.dependent),
        mode=args.mode,
        out=out,
        progress=not args.quiet,
        **model_options(args),
    )
    width = max(4, *(len(s.name) for s in scores))
    fitted = any(s.gain != (1.0, 1.0, 1.0) for s in scores)
    gain_head = f"  {'gain (r, g, b)':>17}" if fitted else ""
    lines = [f"{'#':>4}  {'view':<{width}}  {'PSNR dB':>8}  {'SSIM':>6}  {'covered':>7}  {'time':>6}{gain_head}"]
    for s in scores:
        gain = "  " + " ".join(f"{g:5.3f}" for g in s.gain) if fitted else ""
        lines.append(
            f"{s.index:>4}  {s.name:<{width}}  {_fmt_db(s.psnr):>8}  {_fmt_ssim(s.ssim):>6}  "
            f"{s.coverage:>7.1%}  {s.seconds:>5.1f}s{gain}"
        )
    finite = [s for s in scores if not math.isnan(s.psnr)]
    mean_psnr = float(np.mean([s.psnr for s in finite])) if finite else math.nan
    mean_ssim = float(np.mean([s.ssim for s in finite])) if finite else math.nan
    lines.append(f"{'':>4}  {'mean':<{width}}  {_fmt_db(mean_psnr):>8}  {_fmt_ssim(mean_ssim):>6}")
    print("\n".join(lines))
    if fitted:
        say(
            "gain: each held-out photo's exposure and white balance (the model's colours are its median "
            "photo's), fitted on its render before scoring"
        )
    csv = ["index,name,psnr_db,ssim,covered_pixels,pixels,seconds,gain_r,gain_g,gain_b"]
    csv += [
        f"{s.index},{s.name},{s.psnr:.4f},{s.ssim:.6f},{s.covered},{s.pixels},{s.seconds:.3f},"
        + ",".join(f"{g:.6f}" for g in s.gain)
        for s in scores
    ]
    _vdtex.write_bytes(out / "scores.csv", ("\n".join(csv) + "\n").encode("utf-8"))
    built = len(records) if heldout is not None else len(records) - len(scores)
    say(
        f"{built} views built, {len(scores)} held out and scored in "
        f"{time.perf_counter() - t0:.1f} s; side-by-sides (photo | render | error) and scores.csv in {out}"
    )
