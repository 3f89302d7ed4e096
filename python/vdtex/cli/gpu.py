"""``vdtex gpu``: print the GPU adapter vdtex uses."""

from __future__ import annotations

import argparse

from .args import Command


def add(command: Command) -> None:
    """The ``vdtex gpu`` subcommand."""
    g = command("gpu", "print the GPU adapter vdtex uses")
    g.set_defaults(func=run)


def run(args: argparse.Namespace) -> None:
    from ..gpu import gpu_info

    for k, v in gpu_info().items():
        print(f"{k}: {v}")
