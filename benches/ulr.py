"""Unstructured Lumigraph Rendering (Buehler et al. 2001): the image-space baseline vdtex is judged
against on held-out views.

For every held-out pixel the mesh (depth-tested, vdtex's own id rasteriser) gives the surface point
P. Every training view that sees P (P inside its image and its mask, not occluded: P's camera z within
a tolerance of that view's depth buffer) gets the angle penalty of the report: the angle at P between
the rays to that view's camera and to the held-out camera, plus a small resolution penalty when the
view is farther from P than the held-out camera. The k best views blend with Buehler's weights
w_i = 1 − p_i / p_(k+1) (normalised), colours sampled bilinearly. Pixels no training view sees take
the view with the best angle regardless of occlusion.

Scores are PSNR and SSIM (vdtex.eval's, the same as ``vdtex eval``) over the pixels the mesh covers
and the photo's mask holds. With ``--vdtex`` the same held-out views are also scored with vdtex
(``vdtex.eval.evaluate``) and both are printed side by side.

    python benches/ulr.py --colmap ../shared/data/spot_glossy/sparse --images ../shared/data/spot_glossy/images \
        --heldout-colmap ../shared/data/spot_glossy/heldout/sparse \
        --heldout-images ../shared/data/spot_glossy/heldout/images \
        --mesh ../shared/data/spot/spot_triangulated.obj --vdtex "--dependent all"
    python benches/ulr.py --colmap ../shared/data/dtu_scan24/sparse --images ../shared/data/dtu_scan24/images \
        --masks ../shared/data/dtu_scan24/masks --mesh ../shared/data/dtu_scan24/mesh.obj --holdout 8

This is a reference, written for clarity in numpy, not for speed.
"""

from __future__ import annotations

import argparse
import shlex
import sys
import time
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

import vdtex
from vdtex.eval import exposure_gain, psnr, ssim, to_float
from vdtex.io import ViewRecord

F32 = npt.NDArray[np.float32]
F64 = npt.NDArray[np.float64]


def _points(camera: vdtex.Camera, depth: F32) -> F64:
    """World points of a (H, W) camera-z buffer (pixel centres), NaN where z = 0."""
    h, w = depth.shape
    K = camera.K
    u, v = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
    z = depth.astype(np.float64)
    x = (u - K[0, 2]) / K[0, 0] * z
    y = (v - K[1, 2]) / K[1, 1] * z
    cam = np.stack([x, y, z], axis=-1)
    world = (cam - camera.t) @ camera.R  # R^T (x − t)
    world[z <= 0] = np.nan
    return world


def _bilinear(image: F32, u: F64, v: F64) -> F32:
    """Image (H, W, C) sampled at pixel coordinates (pixel centres at +0.5), edges clamped."""
    h, w = image.shape[:2]
    x = np.clip(u - 0.5, 0, w - 1)
    y = np.clip(v - 0.5, 0, h - 1)
    x0 = np.floor(x).astype(np.int64)
    y0 = np.floor(y).astype(np.int64)
    x1 = np.minimum(x0 + 1, w - 1)
    y1 = np.minimum(y0 + 1, h - 1)
    fx = (x - x0)[..., None].astype(np.float32)
    fy = (y - y0)[..., None].astype(np.float32)
    top = image[y0, x0] * (1 - fx) + image[y0, x1] * fx
    bottom = image[y1, x0] * (1 - fx) + image[y1, x1] * fx
    out: F32 = top * (1 - fy) + bottom * fy
    return out


class _Training:
    """One training view: camera, RGB, mask and depth buffer (decoded once, kept)."""

    def __init__(self, rec: ViewRecord, surface: vdtex.Surface) -> None:
        self.camera = rec.camera
        img = to_float(rec.image)
        self.mask: F32 | None = img[..., 3] if img.shape[2] == 4 else None
        # Colour premultiplied by the mask and the mask itself, so bilinear taps across a
        # silhouette average object pixels only.
        alpha = self.mask if self.mask is not None else np.ones(img.shape[:2], np.float32)
        self.rgba: F32 = np.ascontiguousarray(np.dstack([img[..., :3] * alpha[..., None], alpha]))
        self.depth: F32 = vdtex.rasterize(surface, rec.camera, supersample=1).depth
        self.position = rec.camera.position


def ulr(
    surface: vdtex.Surface, camera: vdtex.Camera, training: Sequence[_Training], k: int = 4, resolution: float = 0.1
) -> tuple[F32, npt.NDArray[np.bool_]]:
    """The ULR image of ``camera`` (H, W, 3) float32 and the pixels the mesh covers."""
    depth = vdtex.rasterize(surface, camera, supersample=1).depth
    covered = depth > 0
    P = _points(camera, depth)[covered]  # (N, 3)
    n = P.shape[0]
    eye = camera.position
    to_new = eye - P
    d_new = np.linalg.norm(to_new, axis=1)
    to_new /= d_new[:, None]
    # The k + 1 smallest penalties (the last is the threshold) and their colours, streamed.
    best_p = np.full((n, k + 1), np.inf)
    best_c = np.zeros((n, k + 1, 3), np.float32)
    fallback_p = np.full(n, np.inf)
    fallback_c = np.zeros((n, 3), np.float32)
    for t in training:
        to_i = t.position - P
        d_i = np.linalg.norm(to_i, axis=1)
        cos = np.einsum("ij,ij->i", to_i, to_new) / d_i
        angle = np.arccos(np.clip(cos, -1.0, 1.0))
        penalty = angle + resolution * np.maximum(0.0, d_i - d_new) / d_new
        uv, z = t.camera.project(P)
        w, h = t.camera.size
        inside = (z > 0) & (uv[:, 0] >= 0) & (uv[:, 1] >= 0) & (uv[:, 0] < w) & (uv[:, 1] < h)
        colour = np.zeros((n, 3), np.float32)
        s = _bilinear(t.rgba, uv[inside, 0], uv[inside, 1])
        colour[inside] = s[:, :3] / np.maximum(s[:, 3:], 1e-6)
        # Fallback for pixels no view sees: the best angle among views P projects into.
        better = inside & (penalty < fallback_p)
        fallback_p[better], fallback_c[better] = penalty[better], colour[better]
        visible = inside.copy()
        xi = np.clip(uv[inside, 0].astype(np.int64), 0, w - 1)
        yi = np.clip(uv[inside, 1].astype(np.int64), 0, h - 1)
        zb = t.depth[yi, xi]
        ok = (zb > 0) & (np.abs(z[inside] - zb) <= 0.01 * zb + 1e-9)
        ok &= s[:, 3] > 0.5
        visible[inside] = ok
        p = np.where(visible, penalty, np.inf)
        # Insert into the sorted k + 1 best.
        allp = np.concatenate([best_p, p[:, None]], axis=1)
        allc = np.concatenate([best_c, colour[:, None]], axis=1)
        order = np.argsort(allp, axis=1, kind="stable")[:, : k + 1]
        best_p = np.take_along_axis(allp, order, axis=1)
        best_c = np.take_along_axis(allc, order[..., None], axis=1)
    thresh = best_p[:, k]
    top = best_p[:, :k]
    finite_thresh = np.where(np.isfinite(thresh), thresh, np.nanmax(np.where(np.isfinite(top), top, 0), axis=1) + 1e-6)
    wt = np.where(np.isfinite(top), 1.0 - top / finite_thresh[:, None], 0.0)
    wt = np.maximum(wt, 0.0)
    # A view at exactly the threshold would get 0: where all weights vanish use the best one.
    total = wt.sum(axis=1)
    only_best = (total <= 0) & np.isfinite(top[:, 0])
    wt[only_best, 0], total[only_best] = 1.0, 1.0
    col = np.einsum("nk,nkc->nc", wt, best_c[:, :k]) / np.maximum(total, 1e-12)[:, None]
    unseen = ~np.isfinite(top[:, 0])
    col[unseen] = fallback_c[unseen]
    image = np.zeros((*depth.shape, 3), np.float32)
    image[covered] = col
    return image, covered


def score(
    photo: npt.ArrayLike, image: F32, covered: npt.NDArray[np.bool_], fit_gain: bool = False
) -> tuple[float, float, int]:
    """PSNR, SSIM and pixel count over the covered pixels inside the photo's mask; with
    ``fit_gain``, after the photo's exposure is fitted as one gain per channel on the image, as
    ``vdtex eval`` does for a model with ``exposure="auto"`` (:func:`vdtex.eval.exposure_gain`)."""
    p = to_float(photo)
    rgb = p[..., :3]
    mask = covered.copy()
    if p.shape[2] == 4:
        mask &= p[..., 3] > 0.5
    if fit_gain:
        image = image * np.asarray(exposure_gain(rgb, image, mask), np.float32)
    filled = np.where(mask[..., None], image, rgb)
    return psnr(rgb, filled, mask), ssim(rgb, filled, mask), int(mask.sum())


def _records(args: argparse.Namespace) -> tuple[list[ViewRecord], list[ViewRecord]]:
    """(training, held-out) records from the arguments."""
    from vdtex.eval import held_out

    if args.colmap:
        records = vdtex.io.read_colmap(args.colmap, args.images, masks_dir=args.masks)
    else:
        records = vdtex.io.read_transforms(args.transforms, masks_dir=args.masks)
    if args.heldout_colmap or args.heldout_transforms:
        if args.heldout_colmap:
            test = vdtex.io.read_colmap(args.heldout_colmap, args.heldout_images, masks_dir=args.heldout_masks)
        else:
            test = vdtex.io.read_transforms(args.heldout_transforms, masks_dir=args.heldout_masks)
        return list(records), list(test)
    held = set(held_out(len(records), args.holdout))
    return [r for i, r in enumerate(records) if i not in held], [r for i, r in enumerate(records) if i in held]


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawTextHelpFormatter)
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--colmap", metavar="SPARSE")
    src.add_argument("--transforms", metavar="FILE")
    p.add_argument("--images", metavar="DIR")
    p.add_argument("--masks", metavar="DIR")
    p.add_argument("--mesh", required=True)
    held = p.add_mutually_exclusive_group()
    held.add_argument("--holdout", type=int, default=8, metavar="K", help="hold out views 0, K, 2K, ... (default 8)")
    held.add_argument("--heldout-colmap", metavar="SPARSE", help="a separate held-out COLMAP model")
    held.add_argument("--heldout-transforms", metavar="FILE", help="a separate held-out transforms.json")
    p.add_argument("--heldout-images", metavar="DIR")
    p.add_argument("--heldout-masks", metavar="DIR")
    p.add_argument("-k", type=int, default=4, help="views blended per pixel (default 4)")
    p.add_argument(
        "--fit-gain",
        action="store_true",
        help="fit each held-out photo's exposure as one gain per channel before scoring, as vdtex eval "
        "does with --exposure auto",
    )
    p.add_argument(
        "--vdtex",
        metavar="ARGS",
        help='also score vdtex on the same views with these `vdtex eval` options, e.g. "--dependent all"',
    )
    args = p.parse_args(argv)
    t0 = time.perf_counter()
    train, test = _records(args)
    surface = vdtex.Surface.from_obj(args.mesh, layers=0)
    training = [_Training(r, surface) for r in train]
    print(f"{len(train)} training views, {len(test)} held out; decoded in {time.perf_counter() - t0:.1f} s")
    ulr_scores = []
    for rec in test:
        image, covered = ulr(surface, rec.camera, training, args.k)
        ulr_scores.append(score(rec.image, image, covered, args.fit_gain))
    vd_scores: list[tuple[float, float]] = []
    if args.vdtex is not None:
        vd_scores = _vdtex_scores(args, train, test)
    header = f"{'view':<24} {'ULR PSNR':>9} {'SSIM':>6}"
    if vd_scores:
        header += f" {'vdtex PSNR':>11} {'SSIM':>6}"
    print(header)
    for i, rec in enumerate(test):
        line = f"{rec.name:<24} {ulr_scores[i][0]:>9.2f} {ulr_scores[i][1]:>6.3f}"
        if vd_scores:
            line += f" {vd_scores[i][0]:>11.2f} {vd_scores[i][1]:>6.3f}"
        print(line)
    mean = f"{'mean':<24} {np.mean([s[0] for s in ulr_scores]):>9.2f} {np.mean([s[1] for s in ulr_scores]):>6.3f}"
    if vd_scores:
        mean += f" {np.mean([s[0] for s in vd_scores]):>11.2f} {np.mean([s[1] for s in vd_scores]):>6.3f}"
    print(mean)
    print(f"total {time.perf_counter() - t0:.1f} s")
    return 0


def _vdtex_scores(
    args: argparse.Namespace, train: list[ViewRecord], test: list[ViewRecord]
) -> list[tuple[float, float]]:
    """vdtex's held-out scores on `test` built from `train`, with `vdtex eval` options."""
    from vdtex.cli import build_parser
    from vdtex.cli.args import model_options
    from vdtex.cli.common import dependent_spec
    from vdtex.eval import evaluate

    opts = build_parser().parse_args(["eval", "--mesh", args.mesh, "--colmap", "-", *shlex.split(args.vdtex)])
    scores = evaluate(
        train, args.mesh, heldout=test, dependent=dependent_spec(opts.dependent), mode=opts.mode, **model_options(opts)
    )
    return [(s.psnr, s.ssim) for s in scores]


if __name__ == "__main__":
    sys.exit(main())
