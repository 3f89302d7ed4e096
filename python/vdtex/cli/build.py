"""``vdtex build``: build a model file from calibrated photos and a mesh."""

from __future__ import annotations

import argparse
import contextlib
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from ..errors import FileError, InputError
from .args import Command, add_capture_args, add_model_args, int_at_least, model_options
from .common import Say, dependent_spec, human_bytes, read_capture, views_summary


def add(command: Command) -> None:
    """The ``vdtex build`` subcommand."""
    b = command(
        "build",
        "build a model file from calibrated photos and a mesh",
        "Build a model file (.vdt) from calibrated photos and a mesh.\n\n"
        "examples:\n"
        "  vdtex build --colmap scan/sparse --images scan/images --mesh scan/mesh.obj -o scan.vdt\n"
        "  vdtex build --transforms lego/transforms_train.json --mesh lego.obj --dependent all -o lego.vdt",
    )
    add_capture_args(b)
    b.add_argument("-o", "--output", required=True, metavar="MODEL.vdt", help="model file to write")
    add_model_args(b)
    b.add_argument(
        "--holdout",
        type=int_at_least(0),
        default=0,
        metavar="K",
        help="leave out the views with index %% K == 0 (0, K, 2K, ...; 0-based, in the capture's order) and "
        "print their names, for evaluating elsewhere; 0 (default) uses every view",
    )
    b.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="build on the Dask cluster of this scheduler (such as tcp://10.0.0.5:8786; needs "
        "'vdtex[distributed]'): its workers read and rasterise the photos from the paths given here, "
        "which they must reach",
    )
    b.set_defaults(func=run)


def run(args: argparse.Namespace) -> None:
    from ..capture import capture_model
    from ..eval import dependent_indices, held_out

    say = Say(args.quiet)
    out = Path(args.output)
    if out.is_dir():
        raise FileError(f"-o {out} is a folder; expected the model file to write, such as model.vdt")
    spec = dependent_spec(args.dependent)
    t_start = time.perf_counter()
    records = read_capture(args)
    names = [r.name for r in records]
    dep = dependent_indices(names, spec)
    held = set(held_out(len(records), args.holdout))
    use = [i for i in range(len(records)) if i not in held]
    if not use:
        raise InputError(f"--holdout {args.holdout} leaves none of the {len(records)} views to build from")
    if held:
        shown = ", ".join(names[i] for i in sorted(held))
        print(f"held out {len(held)} of {len(records)} views (index % {args.holdout} == 0): {shown}")
    out.parent.mkdir(parents=True, exist_ok=True)
    bar = say.bar()
    with _client(args.scheduler) as client:
        model = capture_model(
            [records[i] for i in use],
            args.mesh,
            dependent={j for j, i in enumerate(use) if i in dep},
            progress=bar,
            client=client,
            **model_options(args),
        )
    surface = model.surface
    say(f"mesh {args.mesh}: {surface.num_base_cells} layer-0 cells, layers 0..{surface.layers}")
    if model.layers_note:
        say(model.layers_note)
    model.save(out, names=[names[i] for i in use])
    kinds = [v.kind for v in model.saved_views]
    say(
        f"wrote {out} ({human_bytes(out.stat().st_size)}): {views_summary(kinds)}, layers 0..{surface.layers}, "
        f"{time.perf_counter() - t_start:.1f} s"
    )


@contextlib.contextmanager
def _client(address: str | None) -> Iterator[Any]:
    """A client of the scheduler at ``address`` (None: no cluster), closed after the build."""
    if address is None:
        yield None
        return
    try:
        from distributed import Client
    except ImportError:
        raise InputError("--scheduler needs Dask's distributed: pip install 'vdtex[distributed]'") from None
    try:
        client = Client(address, timeout="20s")  # type: ignore[no-untyped-call]
    except (OSError, ValueError, TimeoutError) as e:
        raise InputError(f"--scheduler {address}: cannot reach a Dask scheduler there ({e})") from None
    with client:
        yield client
