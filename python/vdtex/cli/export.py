"""``vdtex export``: export the textured mesh for one camera (OBJ+MTL+PNG or GLB)."""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from ..errors import InputError
from ..io import read_colmap_cameras
from .args import MODES, Command, positive, size_arg, vec3
from .common import Say, bounds, pick_camera

if TYPE_CHECKING:
    from ..camera import Camera
    from ..model import Model


def add(command: Command) -> None:
    """The ``vdtex export`` subcommand."""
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
        "--size", type=size_arg, metavar="WxH", help="camera image size (default the COLMAP camera's, or 1024x768)"
    )
    e.add_argument("--fov", type=positive, default=45.0, metavar="DEG", help="look_at field of view (45)")
    e.set_defaults(func=run)


CAMERA_HELP = (
    "the camera whose view the texture shows: look_at:EX,EY,EZ[:TX,TY,TZ[:UX,UY,UZ]] (eye, target - default "
    "the centre of the surface's bounding box - and up, default 0,1,0; image size --size, field of view --fov) "
    "or colmap:SPARSE:NAME (image NAME, or a 0-based index, of the COLMAP model in folder SPARSE)"
)


def _camera_spec(spec: str, size: tuple[int, int] | None, fov: float) -> Callable[[Model], Camera]:
    """Parse ``--camera`` (before the model is loaded, so that a typo fails fast); the result
    makes the camera once the model (for look_at's default target) is there."""
    from ..camera import Camera

    kind, _, rest = spec.partition(":")
    if kind == "look_at" and rest:
        parts = rest.split(":")
        if len(parts) > 3:
            raise InputError(f"--camera look_at: expected EX,EY,EZ[:TX,TY,TZ[:UX,UY,UZ]], got {spec!r}")
        eye = vec3(parts[0], "EX,EY,EZ in --camera look_at:EX,EY,EZ")
        target = vec3(parts[1], "TX,TY,TZ in --camera look_at:E:TX,TY,TZ") if len(parts) > 1 else None
        up = vec3(parts[2], "UX,UY,UZ in --camera look_at:E:T:UX,UY,UZ") if len(parts) > 2 else (0.0, 1.0, 0.0)

        def look_at(model: Model) -> Camera:
            at = target if target is not None else tuple(bounds(model)[0])
            return Camera.look_at(eye, at, up, fov_y_deg=fov, size=size or (1024, 768))

        return look_at
    if kind == "colmap" and ":" in rest:
        sparse, _, name = rest.rpartition(":")
        _, cam = pick_camera(read_colmap_cameras(sparse), name, f"--camera {spec}")
        cam = cam if size is None else cam.resized(size)
        return lambda model: cam
    raise InputError(f"--camera: expected look_at:EX,EY,EZ[:TX,TY,TZ[:UX,UY,UZ]] or colmap:SPARSE:NAME, got {spec!r}")


def run(args: argparse.Namespace) -> None:
    from ..model import Model

    say = Say(args.quiet)
    out = Path(args.output)
    fmt = args.format or ("glb" if out.suffix.lower() == ".glb" else "obj")
    if fmt == "obj" and out.suffix.lower() == ".obj":
        raise InputError(f"-o {out}: OBJ export writes a folder (NAME.obj, NAME.mtl, NAME.png); give a folder")
    make_camera = _camera_spec(args.camera, args.size, args.fov)
    model = Model.load(args.model)
    camera = make_camera(model)
    t0 = time.perf_counter()
    if fmt == "obj":
        paths = model.export_obj(out, camera, args.mode, name=args.name)
    else:
        path = out if out.suffix.lower() == ".glb" else out / f"{args.name}.glb"
        path.parent.mkdir(parents=True, exist_ok=True)
        paths = [model.export_glb(path, camera, args.mode)]
    say(f"wrote {', '.join(str(p) for p in paths)} ({args.mode}) in {time.perf_counter() - t0:.1f} s")
