"""The ``vdtex`` command line."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from .errors import VdtexError


def _demo(args: argparse.Namespace) -> None:
    from .demo import run

    run(Path(args.out), quiet=args.quiet)


def _info(args: argparse.Namespace) -> None:
    from .gpu import gpu_info

    for k, v in gpu_info().items():
        print(f"{k}: {v}")


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="vdtex", description="View-dependent texture maps (Grimm & Kowalski).")
    p.add_argument("-q", "--quiet", action="store_true", help="print nothing but errors")
    sub = p.add_subparsers(dest="command", required=True)
    d = sub.add_parser("demo", help="run the built-in demo (no input needed)")
    d.add_argument("--out", default="vdtex-demo", help="folder for the images (default: vdtex-demo/)")
    d.set_defaults(func=_demo)
    g = sub.add_parser("gpu", help="print the GPU adapter vdtex uses")
    g.set_defaults(func=_info)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = parser().parse_args(argv)
    try:
        args.func(args)
    except (VdtexError, OSError, ValueError, TypeError) as e:
        print(f"vdtex {args.command}: error: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
