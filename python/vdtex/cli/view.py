"""``vdtex view``: serve an interactive viewer of a model file as a local web page."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .args import Command

DEFAULT_PORT = 8765


def add(command: Command) -> None:
    """The ``vdtex view`` subcommand."""
    v = command(
        "view",
        "orbit a model in a web page and watch its view-dependent texture change",
        "Serve a page that shows the model rendered for its camera: drag to orbit, shift- or\n"
        "right-drag to pan, the wheel to dolly, double-click to recentre; switch modes, show the\n"
        "views as frusta, snap to a view, save a PNG, copy the camera as vdtex.Camera code.\n"
        "Over SSH: ssh -L 8765:127.0.0.1:8765 HOST, then open http://127.0.0.1:8765/ here.\n"
        "Ctrl-C stops it.",
    )
    v.add_argument("model", metavar="MODEL.vdt", help="model file (vdtex build)")
    v.add_argument("--port", type=int, default=DEFAULT_PORT, help=f"TCP port (default {DEFAULT_PORT}; 0: any free one)")
    v.add_argument(
        "--host",
        default="127.0.0.1",
        help="address to serve on (default 127.0.0.1, this machine only; anyone who can reach it sees the model)",
    )
    v.add_argument("--no-browser", action="store_true", help="do not open a browser")
    v.set_defaults(func=run)


def run(args: argparse.Namespace) -> None:
    from ..errors import InputError
    from ..model import Model
    from ..viewer import Viewer
    from ..viewer.server import launch_browser

    if not 0 <= args.port <= 65535:
        raise InputError(f"--port must be in 0..=65535, got {args.port}")
    model = Model.load(args.model)  # a bad file fails here, before anything is served
    viewer = Viewer(model, args.host, args.port, title=Path(args.model).name)
    print(f"vdtex view: serving {args.model} at {viewer.url} (Ctrl-C stops)", flush=True)
    if not args.no_browser:
        launch_browser(viewer.url)
    try:
        viewer.serve_forever()
    except KeyboardInterrupt:
        pass
    finally:
        viewer.close()
    print("vdtex view: stopped", file=sys.stderr, flush=True)
