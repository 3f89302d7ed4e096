"""The ``vdtex`` argument parser: one subcommand per module of this package."""

from __future__ import annotations

import argparse

from . import build, demo, eval, export, gpu, info, render, view
from .args import Parser

COMMANDS = (demo, build, render, export, eval, info, view, gpu)


def build_parser() -> argparse.ArgumentParser:
    """The ``vdtex`` argument parser."""
    p = Parser(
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

    for module in COMMANDS:
        module.add(command)
    return p
