"""The ``vdtex`` command line: build, render, export, evaluate and inspect models.

Every command takes ``--help`` and ``-q/--quiet`` (no progress bars or notes; results such as
``info``'s summary and ``eval``'s table still print). Progress goes to stderr, results to
stdout. Bad input ends the command with exit status 1 (2 for bad arguments) and one line on
stderr, ``vdtex <command>: error: <what is wrong>``; set ``VDTEX_DEBUG=1`` to get the Python
traceback of an unexpected error instead.
"""

from __future__ import annotations

import os
import sys
import warnings
from collections.abc import Callable, Sequence
from typing import IO

from ..errors import VdtexError
from .parser import build_parser

__all__ = ["build_parser", "main"]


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
        args = build_parser().parse_args(argv)
    except SystemExit as e:  # --help, or an argument error already printed
        return e.code if isinstance(e.code, int) else (0 if e.code is None else 1)
    command = args.command
    from ..gpu import ensure_runtime_dir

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
