"""``vdtex render``: render a model from COLMAP cameras or an orbit."""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import TYPE_CHECKING

from ..animation import save_animation, video_available
from ..errors import InputError
from ..eval import file_stem
from ..io import read_colmap_cameras
from .args import MODES, Command, direction_arg, finite, int_at_least, positive, size_arg
from .common import Say, bounds, views_up

if TYPE_CHECKING:
    from ..camera import Camera


def add(command: Command) -> None:
    """The ``vdtex render`` subcommand."""
    r = command(
        "render",
        "render a model from COLMAP cameras or an orbit",
        "Render a model to PNG images (RGBA, transparent off the surface).\n\n"
        "examples:\n"
        "  vdtex render scan.vdt --colmap scan/sparse -o renders/\n"
        "  vdtex render scan.vdt --orbit 36 --elevation 30 --size 800x600 -o orbit/   (+ orbit.gif)",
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
        type=int_at_least(1),
        metavar="N",
        help="render N cameras evenly around the surface's bounding-box centre, as orbit_000.png ..., "
        "orbit.gif and, with imageio-ffmpeg installed (vdtex[video]), orbit.mp4",
    )
    r.add_argument("--elevation", type=finite, default=20.0, metavar="DEG", help="orbit elevation (default 20)")
    r.add_argument(
        "--radius", type=positive, metavar="R", help="orbit radius (default 2.5 × the surface's bounding radius)"
    )
    r.add_argument(
        "--up",
        type=direction_arg,
        metavar="X,Y,Z",
        help="orbit up axis (default: the mean up direction of the cameras the model was built from, else 0,1,0)",
    )
    r.add_argument(
        "--fov", type=positive, default=50.0, metavar="DEG", help="orbit vertical field of view (default 50)"
    )
    r.add_argument("--fps", type=positive, default=12.0, help="frames per second of orbit.gif and .mp4 (default 12)")
    r.add_argument("-o", "--output", required=True, metavar="DIR", help="folder for the images")
    r.add_argument("--mode", choices=MODES, default="full", help="what to show (default full)")
    r.add_argument(
        "--size",
        type=size_arg,
        metavar="WxH",
        help="image size (default: each COLMAP camera's own; 640x480 for an orbit)",
    )
    r.set_defaults(func=run)


def run(args: argparse.Namespace) -> None:
    from ..camera import orbit
    from ..image import save_image
    from ..model import Model

    say = Say(args.quiet)
    out = Path(args.output)
    if args.colmap is None and args.orbit is None:
        raise InputError("give --colmap SPARSE or --orbit N: the cameras to render")
    jobs: list[tuple[str, Camera]] = []
    if args.colmap is not None:  # read before the model, so that a bad folder fails fast
        jobs = [(f"{file_stem(n)}.png", c) for n, c in read_colmap_cameras(args.colmap)]
        if args.size is not None:
            jobs = [(n, c.resized(args.size)) for n, c in jobs]
    model = Model.load(args.model)
    if args.orbit is not None:
        centre, r = bounds(model)
        radius = args.radius if args.radius is not None else 2.5 * r
        up = args.up if args.up is not None else views_up(model)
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
        written = [save_animation(out / "orbit.gif", frames, fps=args.fps)]
        if video_available():
            written.append(save_animation(out / "orbit.mp4", frames, fps=args.fps))
        say(f"wrote {', '.join(str(w) for w in written)}")
