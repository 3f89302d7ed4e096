"""``vdtex demo``: run the built-in demo."""

from __future__ import annotations

import argparse
from pathlib import Path

from .args import Command


def add(command: Command) -> None:
    """The ``vdtex demo`` subcommand."""
    d = command("demo", "run the built-in demo (no input needed)")
    d.add_argument("--out", default="vdtex-demo", help="folder for the images (default: vdtex-demo/)")
    d.set_defaults(func=run)


def run(args: argparse.Namespace) -> None:
    from ..demo import run

    run(Path(args.out), quiet=args.quiet)
