"""Argument types and the argument groups commands share (capture, model settings)."""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from typing import Any, NoReturn

from ..errors import InputError
from ..settings import FIELDS, Settings, choices, takes_auto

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
        help="folder of the photos: required with --colmap (there also a URL, https://… or s3://… with fsspec, for a "
        "cluster's workers to read); with --transforms it defaults to the JSON's folder",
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


def setting_arg(name: str) -> Callable[[str], Any]:
    """The parser of the option for setting ``name``, from the core's description of its type and
    range (``"auto"`` where the field or a capture allows it)."""
    f = FIELDS[name]
    if choices(name):
        return str  # argparse's choices check it
    auto = takes_auto(name)
    if f["unit"] == "bytes":
        number: Callable[[str], Any] = bytes_arg
    elif f["expected"].startswith("an integer"):
        lo, hi = f["range"]
        number = int_at_least(int(lo), int(hi))
    elif f["expected"] == "a number":
        lo, hi = f["range"]

        def number(text: str) -> float:
            value = finite(text)
            if not lo <= value <= hi:
                raise argparse.ArgumentTypeError(f"expected a number in {lo:g}..{hi:g}, got {text!r}")
            return value

    else:
        number = vec3_arg

    def parse(text: str) -> Any:
        return "auto" if auto and text == "auto" else number(text)

    return parse


def _metavar(name: str) -> str | None:
    f = FIELDS[name]
    if choices(name):
        return None  # choices are shown
    base = {"bytes": "SIZE"}.get(f["unit"] or "") or {"an integer": "N", "a number": "X", "(r, g, b)": "R,G,B"}.get(
        f["expected"].split(" or ")[0], "VALUE"
    )
    return base + ("|auto" if takes_auto(name) else "")


def _help(name: str, default: Any) -> str:
    f = FIELDS[name]
    span = ""
    if f["range"] is not None and f["unit"] != "bytes":
        lo, hi = f["range"]
        span = f"{lo:g}..{hi:g}" + (f" {f['unit']}" if f["unit"] else "")
    shown = (
        "none" if default is None else ",".join(f"{x:g}" for x in default) if isinstance(default, tuple) else default
    )
    extra = "; auto: chosen from the photos" if takes_auto(name) else ""
    text = f["doc"].rstrip(".").replace("%", "%%")
    return f"{text} ({span + '; ' if span else ''}default {shown}{extra})"


def add_model_args(p: argparse.ArgumentParser) -> None:
    """The capture's layers and view-dependent photos, and one option per field of
    :class:`vdtex.Settings` (``--lod-bias`` for ``lod_bias``), made from the fields, with a
    capture's defaults (:meth:`Settings.capture`)."""
    p.add_argument(
        "--layers",
        type=auto_or_int(0, 12),
        default="auto",
        metavar="N|auto",
        help="highest layer L (default auto: the deepest view's depth plus --lod-bias, rounded up, capped by memory)",
    )
    p.add_argument(
        "--dependent",
        default="none",
        metavar="all|none|LIST",
        help="which photos are view-dependent (specular surfaces): none (default; all independent), all, or a "
        "comma-separated list of image names and 0-based indices; they also feed the independent base coat",
    )
    base = Settings.capture()
    group = p.add_argument_group("model settings (the fields of vdtex.Settings)")
    for name in FIELDS:
        default = getattr(base, name)
        group.add_argument(
            "--" + name.replace("_", "-"),
            dest=name,
            type=setting_arg(name),
            choices=choices(name) or None,
            default=default,
            metavar=_metavar(name),
            help=_help(name, default),
        )


def model_options(args: argparse.Namespace) -> dict[str, Any]:
    """``layers`` and the :class:`vdtex.Settings` of parsed ``vdtex build`` / ``vdtex eval``
    arguments, as keyword arguments of :func:`vdtex.capture.capture_model` and
    :func:`vdtex.eval.evaluate`."""
    return {"layers": args.layers, "settings": Settings(**{name: getattr(args, name) for name in FIELDS})}
