"""Argument types and the argument groups commands share (capture, model settings)."""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from typing import Any, NoReturn

from ..errors import InputError

#: A function making one subcommand's parser: ``command(name, help, description=None)``.
Command = Callable[..., argparse.ArgumentParser]


MODES = ("full", "independent", "dependent", "coverage")


class Parser(argparse.ArgumentParser):
    """argparse with one-line errors: ``vdtex build: error: ... (see vdtex build --help)``."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


def int_at_least(lo: int, hi: int | None = None) -> Callable[[str], int]:
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if value < lo or (hi is not None and value > hi):
            span = f"at least {lo}" if hi is None else f"in {lo}..{hi}"
            raise argparse.ArgumentTypeError(f"expected an integer {span}, got {value}")
        return value

    return parse


def finite(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}")
    return value


def positive(text: str) -> float:
    value = finite(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
    return value


def size_arg(text: str) -> tuple[int, int]:
    parts = text.lower().split("x")
    try:
        w, h = (int(p) for p in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT such as 640x480, got {text!r}") from None
    if w < 1 or h < 1 or w > 32768 or h > 32768:
        raise argparse.ArgumentTypeError(f"width and height must be in 1..32768, got {text!r}")
    return w, h


def vec3(text: str, what: str = "X,Y,Z") -> tuple[float, float, float]:
    parts = text.split(",")
    values = []
    for p in parts:
        try:
            values.append(float(p))
        except ValueError:
            values.append(math.nan)
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise InputError(f"expected three numbers {what}, got {text!r}")
    return values[0], values[1], values[2]


def vec3_arg(text: str) -> tuple[float, float, float]:
    try:
        return vec3(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def direction_arg(text: str) -> tuple[float, float, float]:
    """A direction X,Y,Z: finite and not zero (an up axis of 0,0,0 has no direction)."""
    v = vec3_arg(text)
    if not all(math.isfinite(x) for x in v) or math.hypot(*v) == 0.0:
        raise argparse.ArgumentTypeError(f"expected a non-zero direction X,Y,Z, got {text!r}")
    return v


def add_capture_args(p: argparse.ArgumentParser) -> None:
    src = p.add_argument_group("capture (one of --colmap or --transforms)")
    one = src.add_mutually_exclusive_group(required=True)
    one.add_argument("--colmap", metavar="SPARSE", help="COLMAP model folder (cameras.txt/.bin + images.txt/.bin)")
    one.add_argument("--transforms", metavar="FILE", help="NeRF-style transforms.json (or the folder holding it)")
    src.add_argument(
        "--images",
        metavar="DIR",
        help="folder of the photos: required with --colmap; with --transforms it defaults to the JSON's folder",
    )
    src.add_argument(
        "--masks", metavar="DIR", help="folder of grayscale masks (0 = background), named after the photos"
    )
    p.add_argument("--mesh", metavar="MESH", required=True, help="the object's mesh (Wavefront OBJ)")


def auto_or_int(lo: int, hi: int | None = None) -> Callable[[str], int | str]:
    whole = int_at_least(lo, hi)

    def parse(text: str) -> int | str:
        return "auto" if text == "auto" else whole(text)

    return parse


def bytes_arg(text: str) -> int:
    """A size such as 8G, 512M or 1000000 (bytes)."""
    units = {"k": 1 << 10, "m": 1 << 20, "g": 1 << 30, "t": 1 << 40}
    t = text.strip().lower().removesuffix("ib").removesuffix("b")
    scale = units.get(t[-1:], 1)
    number = t[:-1] if t[-1:] in units else t
    try:
        value = float(number) * scale
    except ValueError:
        value = math.nan
    if not math.isfinite(value) or value < 1:
        raise argparse.ArgumentTypeError(f"expected a size such as 8G, 512M or a number of bytes, got {text!r}")
    return int(value)


def add_model_args(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--layers",
        type=auto_or_int(0, 12),
        default="auto",
        metavar="N|auto",
        help="highest layer L (default auto: the deepest view's depth plus --lod-bias, rounded up, capped by memory)",
    )
    p.add_argument(
        "--hemisphere",
        type=auto_or_int(2, 32),
        default="auto",
        metavar="N|auto",
        help="n of the n×n hemisphere arrays of view-dependent photos (default auto: about five elements "
        "per radian of the views' spacing, 4-32)",
    )
    p.add_argument(
        "--supersample",
        type=auto_or_int(1, 4),
        default="auto",
        metavar="S|auto",
        help="id pixels per image pixel along each axis, 1-4 (default auto: 2-4, as many as keep the "
        "largest photo within about 2.5 M id pixels)",
    )
    p.add_argument(
        "--texels-per-cell",
        type=int_at_least(1),
        default=None,
        metavar="T",
        help="side of each layer-0 cell's atlas tile (default 2^L, capped near 4 M atlas texels)",
    )
    p.add_argument(
        "--dependent",
        default="none",
        metavar="all|none|LIST",
        help="which photos are view-dependent (specular surfaces): none (default; all independent), all, or a "
        "comma-separated list of image names and 0-based indices; they also feed the independent base coat",
    )
    p.add_argument(
        "--lod-bias",
        type=finite,
        default=None,
        metavar="B",
        help="layers finer than their depth that views fill and renders read in the independent pyramid "
        "(default 1.75; 0: the report's rule)",
    )
    p.add_argument(
        "--dependent-layers",
        type=auto_or_int(0, 12),
        default="auto",
        metavar="N|auto",
        help="highest layer with hemisphere arrays (default auto: one below the shallowest view-dependent "
        "photo's depth)",
    )
    p.add_argument(
        "--dependent-strength",
        choices=("normalised", "report"),
        default="normalised",
        help="α of view-dependent photos: normalised (default; full strength from their own cameras) or the "
        "report's depth-share rule",
    )
    p.add_argument(
        "--weighting",
        choices=("footprint", "uniform"),
        default="footprint",
        help="how photos count against each other in the independent pyramid (default footprint)",
    )
    p.add_argument(
        "--partition",
        choices=("nearest", "ulr", "delaunay"),
        default="nearest",
        help="how view-dependent photos share each direction: nearest (default; the three nearest with "
        "ULR's weights, made epipole consistent so a photo owns its own direction), ulr (ULR's weights as "
        "published) or delaunay (hat functions of their directions' triangulation)",
    )
    p.add_argument(
        "--memory-limit",
        type=bytes_arg,
        default=None,
        metavar="SIZE",
        help="refuse builds that would need more than this (8G, 512M; default: the memory available)",
    )


def model_options(args: argparse.Namespace) -> dict[str, Any]:
    """The model settings of parsed ``vdtex build`` / ``vdtex eval`` arguments, as keyword
    arguments of :func:`vdtex.capture.capture_model` and :func:`vdtex.eval.evaluate`."""
    return {
        "layers": args.layers,
        "hemisphere": args.hemisphere,
        "supersample": args.supersample,
        "texels_per_cell": args.texels_per_cell,
        "lod_bias": args.lod_bias,
        "dependent_layers": args.dependent_layers,
        "dependent_strength": args.dependent_strength,
        "weighting": args.weighting,
        "memory_limit": args.memory_limit,
        "partition": args.partition,
    }
