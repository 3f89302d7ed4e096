"""The ``vdtex`` command line: build, render, export, evaluate and inspect models.

Every command takes ``--help`` and ``-q/--quiet`` (no progress bars or notes; results such as
``info``'s summary and ``eval``'s table still print). Progress goes to stderr, results to
stdout. Bad input ends the command with exit status 1 (2 for bad arguments) and one line on
stderr, ``vdtex <command>: error: <what is wrong>``; set ``VDTEX_DEBUG=1`` to get the Python
traceback of an unexpected error instead.
"""

from __future__ import annotations

import argparse
import io
import math
import os
import sys
import time
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any, NoReturn, TextIO

import numpy as np
import numpy.typing as npt

from . import _vdtex
from .errors import InputError, VdtexError

if TYPE_CHECKING:
    from .camera import Camera
    from .eval import DependentSpec
    from .io import ViewRecord
    from .model import Model

MODES = ("full", "independent", "dependent", "coverage")


class ProgressBar:
    """Progress bars on stderr, one line per stage: ``stage [#####     ] done/total  1.2s``.

    Call it as ``bar(stage, done, total)`` (the signature of :meth:`vdtex.Model.build`'s
    ``progress``). A new stage ends the previous one's line (shown complete), and the stage
    ``"done"`` ends the last. On a terminal the line is redrawn in place; elsewhere (a log
    file) each stage prints one line when it ends.
    """

    def __init__(self, stream: TextIO | None = None, width: int = 30) -> None:
        self.stream: TextIO = stream if stream is not None else sys.stderr
        isatty = getattr(self.stream, "isatty", None)
        self.tty = bool(isatty()) if callable(isatty) else False
        self.width = width
        self.stage: str | None = None
        self.total = 0
        self.t0 = time.perf_counter()

    def _line(self, done: int) -> str:
        frac = min(1.0, done / self.total) if self.total else 1.0
        bar = "#" * int(self.width * frac)
        secs = time.perf_counter() - self.t0
        return f"{self.stage:<14} [{bar:<{self.width}}] {done}/{self.total} {secs:6.1f}s"

    def __call__(self, stage: str, done: int, total: int) -> None:
        if stage == "done":
            self.close()
            return
        if stage != self.stage:
            self.close()
            self.stage, self.t0 = stage, time.perf_counter()
        self.total = total
        if self.tty:
            self.stream.write("\r" + self._line(done))
            self.stream.flush()

    def close(self) -> None:
        """End the current stage's line, showing it complete."""
        if self.stage is None:
            return
        self.stream.write(("\r" if self.tty else "") + self._line(self.total) + "\n")
        self.stream.flush()
        self.stage = None


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors: ``vdtex build: error: ... (see vdtex build --help)``."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


# ----- argument types ------------------------------------------------------------------------


def _int_at_least(lo: int, hi: int | None = None) -> Callable[[str], int]:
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


def _finite(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}")
    return value


def _positive(text: str) -> float:
    value = _finite(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
    return value


def _size(text: str) -> tuple[int, int]:
    parts = text.lower().split("x")
    try:
        w, h = (int(p) for p in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT such as 640x480, got {text!r}") from None
    if w < 1 or h < 1 or w > 32768 or h > 32768:
        raise argparse.ArgumentTypeError(f"width and height must be in 1..32768, got {text!r}")
    return w, h


def _vec3(text: str, what: str = "X,Y,Z") -> tuple[float, float, float]:
    parts = text.split(",")
    values = []
    for p in parts:
        try:
            values.append(float(p))
        except ValueError:
            values.append(math.nan)
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise ValueError(f"expected three numbers {what}, got {text!r}")
    return values[0], values[1], values[2]


def _vec3_arg(text: str) -> tuple[float, float, float]:
    try:
        return _vec3(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def _direction_arg(text: str) -> tuple[float, float, float]:
    """A direction X,Y,Z: finite and not zero (an up axis of 0,0,0 has no direction)."""
    v = _vec3_arg(text)
    if not all(math.isfinite(x) for x in v) or math.hypot(*v) == 0.0:
        raise argparse.ArgumentTypeError(f"expected a non-zero direction X,Y,Z, got {text!r}")
    return v


# ----- shared helpers ------------------------------------------------------------------------


class _Say:
    """Chatter on stdout and progress on stderr, both silenced by ``-q``."""

    def __init__(self, quiet: bool) -> None:
        self.quiet = quiet

    def __call__(self, msg: str) -> None:
        if not self.quiet:
            print(msg, flush=True)

    def note(self, msg: str, command: str) -> None:
        if not self.quiet:
            print(f"vdtex {command}: note: {msg}", file=sys.stderr, flush=True)

    def bar(self) -> ProgressBar | None:
        return None if self.quiet else ProgressBar()


def _add_capture_args(p: argparse.ArgumentParser) -> None:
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


def _auto_or_int(lo: int, hi: int | None = None) -> Callable[[str], int | str]:
    whole = _int_at_least(lo, hi)

    def parse(text: str) -> int | str:
        return "auto" if text == "auto" else whole(text)

    return parse


def _bytes(text: str) -> int:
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


def _add_model_args(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--layers",
        type=_auto_or_int(0, 12),
        default="auto",
        metavar="N|auto",
        help="highest layer L (default auto: the deepest view's depth plus --lod-bias, rounded up, capped by memory)",
    )
    p.add_argument(
        "--hemisphere",
        type=_auto_or_int(2, 32),
        default="auto",
        metavar="N|auto",
        help="n of the n×n hemisphere arrays of view-dependent photos (default auto: about five elements "
        "per radian of the views' spacing, 4-32)",
    )
    p.add_argument(
        "--supersample",
        type=_auto_or_int(1, 4),
        default="auto",
        metavar="S|auto",
        help="id pixels per image pixel along each axis, 1-4 (default auto: 2-4, as many as keep the "
        "largest photo within about 2.5 M id pixels)",
    )
    p.add_argument(
        "--texels-per-cell",
        type=_int_at_least(1),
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
        type=_finite,
        default=None,
        metavar="B",
        help="layers finer than their depth that views fill and renders read in the independent pyramid "
        "(default 1.75; 0: the report's rule)",
    )
    p.add_argument(
        "--dependent-layers",
        type=_auto_or_int(0, 12),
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
        type=_bytes,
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


def _read_capture(args: argparse.Namespace) -> list[ViewRecord]:
    from .io import read_colmap, read_transforms

    if args.colmap is not None:
        if args.images is None:
            raise ValueError("--colmap needs --images DIR, the folder the photos' names are relative to")
        records = read_colmap(args.colmap, args.images, masks_dir=args.masks)
    else:
        records = read_transforms(args.transforms, images_dir=args.images, masks_dir=args.masks)
    return _some(records, args.colmap, args.transforms, "to build from")


def _some(records: list[ViewRecord], colmap: str | None, transforms: str | None, why: str) -> list[ViewRecord]:
    """`records`, or an InputError naming the model that lists no photos (before --holdout or the
    build could blame themselves)."""
    if not records:
        source = f"the COLMAP model {colmap}" if colmap is not None else str(transforms)
        raise InputError(f"{source} lists no photos: there are none {why}")
    return records


def _dependent_spec(text: str) -> DependentSpec:
    if text in ("none", "all"):
        return text
    items = [s.strip() for s in text.split(",") if s.strip()]
    if not items:
        raise ValueError(f"--dependent: expected all, none or a comma-separated list of names/indices, got {text!r}")
    return items


def _colmap_cameras(sparse: str | os.PathLike[str]) -> list[tuple[str, Camera]]:
    """(NAME, camera) of every image of a COLMAP model; the photos need not exist."""
    from .camera import Camera
    from .io import colmap

    folder = Path(sparse)
    if not folder.is_dir():
        raise FileNotFoundError(f"COLMAP model folder not found: {folder}")
    binary = colmap._binary_model(folder, "auto")
    ext = ".bin" if binary else ".txt"
    cams = (colmap._read_cameras_bin if binary else colmap._read_cameras)(folder / f"cameras{ext}")
    images = (colmap._read_images_bin if binary else colmap._read_images)(folder / f"images{ext}")
    out = []
    for im in images:
        intr = cams.get(im.camera_id)
        if intr is None:
            raise VdtexError(f"{im.where}: image {im.name!r} refers to CAMERA_ID {im.camera_id}, which is not defined")
        out.append((im.name, Camera(intr.K, im.R, im.t, size=intr.size)))
    return out


def _pick_camera(cameras: list[tuple[str, Camera]], which: str, where: str) -> tuple[str, Camera]:
    for name, cam in cameras:
        if name == which:
            return name, cam
    try:
        i = int(which)
    except ValueError:
        shown = ", ".join(n for n, _ in cameras[:5]) + (", …" if len(cameras) > 5 else "")
        raise ValueError(
            f"{where}: no image named {which!r} (the images are {shown}; or give a 0-based index)"
        ) from None
    if not 0 <= i < len(cameras):
        raise ValueError(f"{where}: image index {i} is out of range; there are {len(cameras)} images")
    return cameras[i]


def _scaled(camera: Camera, size: tuple[int, int]) -> Camera:
    """The camera with its image scaled to `size` (intrinsics scaled per axis)."""
    from .camera import Camera

    w0, h0 = camera.size
    sx, sy = size[0] / w0, size[1] / h0
    k = camera.K.copy()
    k[0] *= sx
    k[1] *= sy
    return Camera(k, camera.R, camera.t, size=size)


def _load_model(path: str) -> Model:
    from .model import Model

    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"model file not found: {p}" if not p.exists() else f"not a file: {p}")
    load = getattr(Model, "load", None)
    if load is None:
        raise VdtexError("this vdtex cannot read model files yet (vdtex.Model.load is missing)")
    model: Model = load(p)
    return model


def _save_model(model: Model, path: Path, names: list[str]) -> None:
    """``model.save(path)``, with the views' names where this vdtex can store them."""
    import inspect

    save = getattr(model, "save", None)
    if save is None:
        raise VdtexError("this vdtex cannot write model files yet (vdtex.Model.save is missing)")
    if "names" in inspect.signature(save).parameters:
        save(path, names=names)
    else:
        save(path)


def _bounds(model: Model) -> tuple[npt.NDArray[np.float64], float]:
    """Centre of the surface's bounding box and the radius of the sphere about it that holds it."""
    pts = np.asarray(model.surface.positions, np.float64)
    if pts.size == 0:
        raise VdtexError("the model's surface has no vertices")
    centre = (pts.min(axis=0) + pts.max(axis=0)) / 2
    radius = float(np.linalg.norm(pts - centre, axis=1).max())
    return centre, max(radius, 1e-9)


def _views_up(model: Model) -> tuple[float, float, float]:
    """The mean "up" (−y image axis, in world space) of the cameras the model was built from;
    (0, 1, 0) when the model does not know them."""
    ups = []
    for v in _view_summaries(model):
        cam = v.get("camera")
        if cam is not None:
            ups.append(-np.asarray(cam.R, np.float64)[1])
    if ups:
        u = np.mean(ups, axis=0)
        n = float(np.linalg.norm(u))
        if n > 1e-6:
            return float(u[0] / n), float(u[1] / n), float(u[2] / n)
    return 0.0, 1.0, 0.0


def _safe_name(name: str) -> str:
    """An image name as one file-name component without its extension (``a/b.jpg`` → ``a_b``)."""
    from .eval import _safe

    return _safe(name)


def _human_bytes(n: float) -> str:
    for unit in ("B", "KB", "MB", "GB"):
        if n < 1000 or unit == "GB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1000
    return f"{n:.1f} GB"


# ----- commands --------------------------------------------------------------------------------


def _demo(args: argparse.Namespace) -> None:
    from .demo import run

    run(Path(args.out), quiet=args.quiet)


def _gpu(args: argparse.Namespace) -> None:
    from .gpu import gpu_info

    for k, v in gpu_info().items():
        print(f"{k}: {v}")


def _build(args: argparse.Namespace) -> None:
    from .capture import capture_model
    from .eval import dependent_indices, held_out

    say = _Say(args.quiet)
    out = Path(args.output)
    if out.is_dir():
        raise IsADirectoryError(f"-o {out} is a folder; expected the model file to write, such as model.vdt")
    spec = _dependent_spec(args.dependent)
    t_start = time.perf_counter()
    records = _read_capture(args)
    names = [r.name for r in records]
    dep = dependent_indices(names, spec)
    held = set(held_out(len(records), args.holdout))
    use = [i for i in range(len(records)) if i not in held]
    if not use:
        raise ValueError(f"--holdout {args.holdout} leaves none of the {len(records)} views to build from")
    if held:
        shown = ", ".join(names[i] for i in sorted(held))
        print(f"held out {len(held)} of {len(records)} views (index % {args.holdout} == 0): {shown}")
    out.parent.mkdir(parents=True, exist_ok=True)
    bar = say.bar()
    model = capture_model(
        [records[i] for i in use],
        args.mesh,
        dependent={j for j, i in enumerate(use) if i in dep},
        progress=bar,
        **model_options(args),
    )
    surface = model.surface
    say(f"mesh {args.mesh}: {surface.num_base_cells} layer-0 cells, layers 0..{surface.layers}")
    if model.layers_note:
        say(model.layers_note)
    _save_model(model, out, [names[i] for i in use])
    n_dep = sum(1 for i in use if i in dep)
    say(
        f"wrote {out} ({_human_bytes(out.stat().st_size)}): {len(use)} views ({len(use) - n_dep} independent, "
        f"{n_dep} dependent), layers 0..{surface.layers}, {time.perf_counter() - t_start:.1f} s"
    )


def _write_gif(path: Path, frames: list[npt.NDArray[np.float32]], fps: float) -> bool:
    """An animated GIF of RGBA float frames over white; False when Pillow is not installed."""
    try:
        from PIL import Image
    except ImportError:
        return False
    images = []
    for f in frames:
        rgb = f[..., :3] * f[..., 3:4] + (1.0 - f[..., 3:4])
        u8 = (np.clip(rgb, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)
        images.append(Image.fromarray(u8).convert("P", palette=Image.Palette.ADAPTIVE))
    buf = io.BytesIO()
    images[0].save(buf, format="GIF", save_all=True, append_images=images[1:], duration=round(1000 / fps), loop=0)
    _vdtex.write_bytes(path, buf.getvalue())  # whole or not at all, like every vdtex writer
    return True


def _render(args: argparse.Namespace) -> None:
    from .camera import orbit
    from .image import save_image

    say = _Say(args.quiet)
    out = Path(args.output)
    if args.colmap is None and args.orbit is None:
        raise ValueError("give --colmap SPARSE or --orbit N: the cameras to render")
    jobs: list[tuple[str, Camera]] = []
    if args.colmap is not None:  # read before the model, so that a bad folder fails fast
        jobs = [(f"{_safe_name(n)}.png", c) for n, c in _colmap_cameras(args.colmap)]
        if args.size is not None:
            jobs = [(n, _scaled(c, args.size)) for n, c in jobs]
    model = _load_model(args.model)
    if args.orbit is not None:
        centre, r = _bounds(model)
        radius = args.radius if args.radius is not None else 2.5 * r
        up = args.up if args.up is not None else _views_up(model)
        cams = orbit(
            args.orbit,
            centre,
            radius,
            elevation_deg=args.elevation,
            up=up,
            fov_y_deg=args.fov,
            size=args.size or (640, 480),
        )
        jobs = [(f"orbit_{i:03d}.png", c) for i, c in enumerate(cams)]
    out.mkdir(parents=True, exist_ok=True)
    bar = say.bar()
    frames = []
    t0 = time.perf_counter()
    if bar:
        bar("rendering", 0, len(jobs))
    for j, (name, cam) in enumerate(jobs):
        rgba = model.render(cam, args.mode)
        save_image(out / name, rgba)
        if args.orbit is not None:
            frames.append(rgba)
        if bar:
            bar("rendering", j + 1, len(jobs))
    if bar:
        bar.close()
    say(f"wrote {len(jobs)} images ({args.mode}) to {out} in {time.perf_counter() - t0:.1f} s")
    if frames:
        gif = out / "orbit.gif"
        if _write_gif(gif, frames, args.fps):
            say(f"wrote {gif}")
        else:
            say.note("Pillow is not installed, so no orbit.gif was written (pip install pillow)", "render")


CAMERA_HELP = (
    "the camera whose view the texture shows: look_at:EX,EY,EZ[:TX,TY,TZ[:UX,UY,UZ]] (eye, target - default "
    "the centre of the surface's bounding box - and up, default 0,1,0; image size --size, field of view --fov) "
    "or colmap:SPARSE:NAME (image NAME, or a 0-based index, of the COLMAP model in folder SPARSE)"
)


def _camera_spec(spec: str, size: tuple[int, int] | None, fov: float) -> Callable[[Model], Camera]:
    """Parse ``--camera`` (before the model is loaded, so that a typo fails fast); the result
    makes the camera once the model (for look_at's default target) is there."""
    from .camera import Camera

    kind, _, rest = spec.partition(":")
    if kind == "look_at" and rest:
        parts = rest.split(":")
        if len(parts) > 3:
            raise ValueError(f"--camera look_at: expected EX,EY,EZ[:TX,TY,TZ[:UX,UY,UZ]], got {spec!r}")
        eye = _vec3(parts[0], "EX,EY,EZ in --camera look_at:EX,EY,EZ")
        target = _vec3(parts[1], "TX,TY,TZ in --camera look_at:E:TX,TY,TZ") if len(parts) > 1 else None
        up = _vec3(parts[2], "UX,UY,UZ in --camera look_at:E:T:UX,UY,UZ") if len(parts) > 2 else (0.0, 1.0, 0.0)

        def look_at(model: Model) -> Camera:
            at = target if target is not None else tuple(_bounds(model)[0])
            return Camera.look_at(eye, at, up, fov_y_deg=fov, size=size or (1024, 768))

        return look_at
    if kind == "colmap" and ":" in rest:
        sparse, _, name = rest.rpartition(":")
        _, cam = _pick_camera(_colmap_cameras(sparse), name, f"--camera {spec}")
        cam = cam if size is None else _scaled(cam, size)
        return lambda model: cam
    raise ValueError(f"--camera: expected look_at:EX,EY,EZ[:TX,TY,TZ[:UX,UY,UZ]] or colmap:SPARSE:NAME, got {spec!r}")


def _export(args: argparse.Namespace) -> None:
    say = _Say(args.quiet)
    out = Path(args.output)
    fmt = args.format or ("glb" if out.suffix.lower() == ".glb" else "obj")
    if fmt == "obj" and out.suffix.lower() == ".obj":
        raise ValueError(f"-o {out}: OBJ export writes a folder (NAME.obj, NAME.mtl, NAME.png); give a folder")
    make_camera = _camera_spec(args.camera, args.size, args.fov)
    model = _load_model(args.model)
    camera = make_camera(model)
    t0 = time.perf_counter()
    if fmt == "obj":
        paths = model.export_obj(out, camera, args.mode, name=args.name)
    else:
        path = out if out.suffix.lower() == ".glb" else out / f"{args.name}.glb"
        path.parent.mkdir(parents=True, exist_ok=True)
        paths = [model.export_glb(path, camera, args.mode)]
    say(f"wrote {', '.join(str(p) for p in paths)} ({args.mode}) in {time.perf_counter() - t0:.1f} s")


def _fmt_db(x: float) -> str:
    return "inf" if math.isinf(x) else ("n/a" if math.isnan(x) else f"{x:.2f}")


def _fmt_ssim(x: float) -> str:
    return "n/a" if math.isnan(x) else f"{x:.4f}"


def _read_heldout(args: argparse.Namespace) -> list[ViewRecord] | None:
    from .io import read_colmap, read_transforms

    if args.heldout_colmap is not None:
        if args.heldout_images is None:
            raise ValueError("--heldout-colmap needs --heldout-images DIR, the folder the held-out photos are in")
        records = read_colmap(args.heldout_colmap, args.heldout_images, masks_dir=args.heldout_masks)
        return _some(records, args.heldout_colmap, None, "to score")
    if args.heldout_transforms is not None:
        records = read_transforms(args.heldout_transforms, images_dir=args.heldout_images, masks_dir=args.heldout_masks)
        return _some(records, None, args.heldout_transforms, "to score")
    if args.heldout_images is not None or args.heldout_masks is not None:
        raise ValueError("--heldout-images and --heldout-masks need --heldout-colmap or --heldout-transforms")
    return None


def _eval(args: argparse.Namespace) -> None:
    from .eval import evaluate

    say = _Say(args.quiet)
    t0 = time.perf_counter()
    records = _read_capture(args)
    heldout = _read_heldout(args)
    out = Path(args.output)
    scores = evaluate(
        records,
        args.mesh,
        holdout=args.holdout,
        heldout=heldout,
        dependent=_dependent_spec(args.dependent),
        mode=args.mode,
        out=out,
        progress=not args.quiet,
        **model_options(args),
    )
    width = max(4, *(len(s.name) for s in scores))
    lines = [f"{'#':>4}  {'view':<{width}}  {'PSNR dB':>8}  {'SSIM':>6}  {'covered':>7}  {'time':>6}"]
    for s in scores:
        lines.append(
            f"{s.index:>4}  {s.name:<{width}}  {_fmt_db(s.psnr):>8}  {_fmt_ssim(s.ssim):>6}  "
            f"{s.coverage:>7.1%}  {s.seconds:>5.1f}s"
        )
    finite = [s for s in scores if not math.isnan(s.psnr)]
    mean_psnr = float(np.mean([s.psnr for s in finite])) if finite else math.nan
    mean_ssim = float(np.mean([s.ssim for s in finite])) if finite else math.nan
    lines.append(f"{'':>4}  {'mean':<{width}}  {_fmt_db(mean_psnr):>8}  {_fmt_ssim(mean_ssim):>6}")
    print("\n".join(lines))
    csv = ["index,name,psnr_db,ssim,covered_pixels,pixels,seconds"]
    csv += [f"{s.index},{s.name},{s.psnr:.4f},{s.ssim:.6f},{s.covered},{s.pixels},{s.seconds:.3f}" for s in scores]
    _vdtex.write_bytes(out / "scores.csv", ("\n".join(csv) + "\n").encode("utf-8"))
    built = len(records) if heldout is not None else len(records) - len(scores)
    say(
        f"{built} views built, {len(scores)} held out and scored in "
        f"{time.perf_counter() - t0:.1f} s; side-by-sides (photo | render | error) and scores.csv in {out}"
    )


def _view_summaries(model: Model) -> list[dict[str, Any]]:
    """Kind, depth and name of each view of a model (saved summaries of a loaded model, or its
    live views)."""
    items: Any = None
    for attr in ("saved_views", "view_summaries", "view_info"):
        items = getattr(model, attr, None)
        if items is not None:
            break
    if callable(items):
        items = items()
    if items is None:
        items = model.views
    out = []
    for v in items:
        out.append(
            {k: (v.get(k) if isinstance(v, dict) else getattr(v, k, None)) for k in ("kind", "depth", "name", "camera")}
        )
    return out


def _info(args: argparse.Namespace) -> None:
    from .model import Provenance

    model = _load_model(args.model)
    s = model.surface
    path = Path(args.model)
    lines = [
        f"model     {path} ({_human_bytes(path.stat().st_size)} on disk)",
        f"surface   {s.num_base_cells} layer-0 cells, layers 0..{s.layers}",
        f"memory    {_human_bytes(model.nbytes)} of intermediate data (model.nbytes)",
        f"settings  hemisphere {model.hemisphere}×{model.hemisphere}, supersample {model.supersample}, "
        f"atlas {model.atlas_size}² texels ({model.texels_per_cell}² per layer-0 cell)",
    ]
    if model.layers_note:
        lines.append(f"layers    {model.layers_note}")
    views = _view_summaries(model)
    kinds = [v["kind"] for v in views]
    by_kind = ", ".join(f"{kinds.count(k)} {k}" for k in ("independent", "dependent", "both") if k in kinds)
    lines.append(f"views     {len(views)} ({by_kind or 'none'})")
    for i, v in enumerate(views):
        depth = v["depth"]
        d = f"{float(depth):5.2f}" if depth is not None else "  n/a"
        lines.append(f"  {i:>4}  {v['kind'] or '?':<11}  depth {d}  {v['name'] or ''}")
    names = [p.name.lower() for p in Provenance]
    lines.append("cells by provenance (% of the layer's cells, independent data):")
    lines.append(f"  {'layer':>5}  {'cells':>12}  " + "  ".join(f"{n:>9}" for n in names))
    for k in range(s.layers + 1):
        counts = model.provenance_counts(k)
        total = s.num_cells(k)
        fr = "  ".join(f"{100.0 * counts.get(n, 0) / total:>8.1f}%" for n in names)
        lines.append(f"  {k:>5}  {total:>12}  {fr}")
    print("\n".join(lines))


# ----- parser and main -------------------------------------------------------------------------


def parser() -> argparse.ArgumentParser:
    """The ``vdtex`` argument parser."""
    p = _Parser(
        prog="vdtex",
        description="View-dependent texture maps (Grimm & Kowalski): build a model from photos with "
        "cameras and a mesh, then render, export, evaluate or inspect it.",
        epilog="Run 'vdtex COMMAND --help' for a command's options.",
    )
    quiet_help = "no progress bars or notes (results and errors still print)"
    p.add_argument("-q", "--quiet", action="store_true", help=quiet_help)
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def command(name: str, help: str, description: str | None = None) -> argparse.ArgumentParser:
        c: argparse.ArgumentParser = sub.add_parser(
            name,
            help=help,
            description=description or help,
            formatter_class=argparse.RawDescriptionHelpFormatter,
        )
        c.add_argument("-q", "--quiet", action="store_true", default=argparse.SUPPRESS, help=quiet_help)
        return c

    d = command("demo", "run the built-in demo (no input needed)")
    d.add_argument("--out", default="vdtex-demo", help="folder for the images (default: vdtex-demo/)")
    d.set_defaults(func=_demo)

    b = command(
        "build",
        "build a model file from calibrated photos and a mesh",
        "Build a model file (.vdt) from calibrated photos and a mesh.\n\n"
        "examples:\n"
        "  vdtex build --colmap scan/sparse --images scan/images --mesh scan/mesh.obj -o scan.vdt\n"
        "  vdtex build --transforms lego/transforms_train.json --mesh lego.obj --dependent all -o lego.vdt",
    )
    _add_capture_args(b)
    b.add_argument("-o", "--output", required=True, metavar="MODEL.vdt", help="model file to write")
    _add_model_args(b)
    b.add_argument(
        "--holdout",
        type=_int_at_least(0),
        default=0,
        metavar="K",
        help="leave out the views with index %% K == 0 (0, K, 2K, ...; 0-based, in the capture's order) and "
        "print their names, for evaluating elsewhere; 0 (default) uses every view",
    )
    b.set_defaults(func=_build)

    r = command(
        "render",
        "render a model from COLMAP cameras or an orbit",
        "Render a model to PNG images (RGBA, transparent off the surface).\n\n"
        "examples:\n"
        "  vdtex render scan.vdt --colmap scan/sparse -o renders/\n"
        "  vdtex render scan.vdt --orbit 36 --elevation 30 --size 800x600 -o orbit/   (+ orbit.gif with Pillow)",
    )
    r.add_argument("model", metavar="MODEL.vdt", help="model file (vdtex build)")
    cams = r.add_mutually_exclusive_group(required=True)
    cams.add_argument(
        "--colmap",
        metavar="SPARSE",
        help="render every image's camera of this COLMAP model (photos not needed), as NAME.png",
    )
    cams.add_argument(
        "--orbit",
        type=_int_at_least(1),
        metavar="N",
        help="render N cameras evenly around the surface's bounding-box centre, as orbit_000.png ... and "
        "orbit.gif (when Pillow is installed)",
    )
    r.add_argument("--elevation", type=_finite, default=20.0, metavar="DEG", help="orbit elevation (default 20)")
    r.add_argument(
        "--radius", type=_positive, metavar="R", help="orbit radius (default 2.5 × the surface's bounding radius)"
    )
    r.add_argument(
        "--up",
        type=_direction_arg,
        metavar="X,Y,Z",
        help="orbit up axis (default: the mean up direction of the cameras the model was built from, else 0,1,0)",
    )
    r.add_argument(
        "--fov", type=_positive, default=50.0, metavar="DEG", help="orbit vertical field of view (default 50)"
    )
    r.add_argument("--fps", type=_positive, default=12.0, help="frames per second of orbit.gif (default 12)")
    r.add_argument("-o", "--output", required=True, metavar="DIR", help="folder for the images")
    r.add_argument("--mode", choices=MODES, default="full", help="what to show (default full)")
    r.add_argument(
        "--size",
        type=_size,
        metavar="WxH",
        help="image size (default: each COLMAP camera's own; 640x480 for an orbit)",
    )
    r.set_defaults(func=_render)

    e = command(
        "export",
        "export the textured mesh for one camera (OBJ+MTL+PNG or GLB)",
        "Export the mesh with the texture atlas refilled for one camera.\n\n"
        "--camera takes one of\n"
        "  look_at:EX,EY,EZ[:TX,TY,TZ[:UX,UY,UZ]]  eye, target (default: the centre of the surface's bounding\n"
        "                                         box) and up (default 0,1,0); size --size, field of view --fov\n"
        "  colmap:SPARSE:NAME                     the camera of image NAME (or a 0-based index) in the\n"
        "                                         COLMAP model folder SPARSE\n\n"
        "examples:\n"
        "  vdtex export scan.vdt --camera look_at:0,1,5 -o export/            (export/model.obj, .mtl, .png)\n"
        "  vdtex export scan.vdt --camera colmap:scan/sparse:0003.jpg -o scan.glb",
    )
    e.add_argument("model", metavar="MODEL.vdt", help="model file (vdtex build)")
    e.add_argument("--camera", required=True, metavar="SPEC", help=CAMERA_HELP)
    e.add_argument(
        "-o",
        "--output",
        required=True,
        metavar="DIR",
        help="folder to write NAME.obj/.mtl/.png (obj) or NAME.glb (glb) into; a path ending in .glb is the "
        "GLB file itself",
    )
    e.add_argument("--format", choices=("obj", "glb"), help="default: glb when -o ends in .glb, else obj")
    e.add_argument("--mode", choices=MODES, default="full", help="what the texture shows (default full)")
    e.add_argument("--name", default="model", help="base name of the files written (default model)")
    e.add_argument(
        "--size", type=_size, metavar="WxH", help="camera image size (default the COLMAP camera's, or 1024x768)"
    )
    e.add_argument("--fov", type=_positive, default=45.0, metavar="DEG", help="look_at field of view (45)")
    e.set_defaults(func=_export)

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
    _add_capture_args(v)
    _add_model_args(v)
    v.add_argument(
        "--holdout",
        type=_int_at_least(2),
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
    v.set_defaults(func=_eval)

    i = command("info", "summarise a model file: layers, cells, views, memory, provenance")
    i.add_argument("model", metavar="MODEL.vdt", help="model file (vdtex build)")
    i.set_defaults(func=_info)

    g = command("gpu", "print the GPU adapter vdtex uses")
    g.set_defaults(func=_gpu)
    return p


def _message(e: BaseException) -> str:
    """One line saying what went wrong."""
    if isinstance(e, OSError) and e.filename is not None and e.strerror:
        msg = f"{e.filename}: {e.strerror}"
    else:
        msg = str(e) or type(e).__name__
    parts = [line.strip() for line in msg.splitlines() if line.strip()]
    return "; ".join(parts) or type(e).__name__


def _showwarning_to(command: str, quiet: bool) -> Callable[..., None]:
    def show(
        message: Warning | str,
        category: type[Warning],
        filename: str,
        lineno: int,
        file: IO[str] | None = None,
        line: str | None = None,
    ) -> None:
        if not quiet:
            print(f"vdtex {command}: warning: {_message(Exception(str(message)))}", file=sys.stderr, flush=True)

    return show


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status (0 success, 1 failure, 2 bad arguments)."""
    try:
        args = parser().parse_args(argv)
    except SystemExit as e:  # --help, or an argument error already printed
        return e.code if isinstance(e.code, int) else (0 if e.code is None else 1)
    command = args.command
    from .gpu import ensure_runtime_dir

    ensure_runtime_dir()  # before the first GPU use (a loaded model's render would be the first)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore" if args.quiet else "default")
        warnings.showwarning = _showwarning_to(command, args.quiet)
        try:
            args.func(args)
        except KeyboardInterrupt:
            print(f"vdtex {command}: interrupted", file=sys.stderr)
            return 130
        except (VdtexError, OSError, ValueError, TypeError) as e:
            print(f"vdtex {command}: error: {_message(e)}", file=sys.stderr)
            return 1
        except Exception as e:
            if os.environ.get("VDTEX_DEBUG"):
                raise
            print(
                f"vdtex {command}: error: unexpected {type(e).__name__}: {_message(e)} "
                "(set VDTEX_DEBUG=1 for a traceback)",
                file=sys.stderr,
            )
            return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
