"""``vdtex info``: summarise a model file."""

from __future__ import annotations

import argparse
from pathlib import Path

from .args import Command
from .common import human_bytes, settings_summary, views_summary


def add(command: Command) -> None:
    """The ``vdtex info`` subcommand."""
    i = command("info", "summarise a model file: layers, cells, views, memory, provenance")
    i.add_argument("model", metavar="MODEL.vdt", help="model file (vdtex build)")
    i.set_defaults(func=run)


def run(args: argparse.Namespace) -> None:
    from ..model import Model, Provenance

    model = Model.load(args.model)
    s = model.surface
    path = Path(args.model)
    lines = [
        f"model     {path} ({human_bytes(path.stat().st_size)} on disk)",
        f"surface   {s.num_base_cells} layer-0 cells, layers 0..{s.layers}",
        f"memory    {human_bytes(model.nbytes)} of intermediate data (model.nbytes)",
        f"settings  {settings_summary(model)}",
        f"atlas     {model.atlas_size}² texels ({model.texels_per_cell}² per layer-0 cell)",
    ]
    if model.layers_note:
        lines.append(f"layers    {model.layers_note}")
    views = model.saved_views
    lines.append(f"views     {views_summary([v.kind for v in views])}")
    gains = any(v.gain != (1.0, 1.0, 1.0) for v in views)
    outliers = model.settings.outliers == "reject"
    for i, v in enumerate(views):
        gain = "  gain " + " ".join(f"{g:.3f}" for g in v.gain) if gains else ""
        rejected = f"  outliers {v.distrusted:6.1%}" if outliers else ""
        lines.append(f"  {i:>4}  {v.kind:<11}  depth {v.depth:5.2f}{gain}{rejected}  {v.name or ''}")
    names = [p.name.lower() for p in Provenance]
    lines.append("cells by provenance (% of the layer's cells, independent data):")
    lines.append(f"  {'layer':>5}  {'cells':>12}  " + "  ".join(f"{n:>9}" for n in names))
    for k in range(s.layers + 1):
        counts = model.provenance_counts(k)
        total = s.num_cells(k)
        fr = "  ".join(f"{100.0 * counts.get(n, 0) / total:>8.1f}%" for n in names)
        lines.append(f"  {k:>5}  {total:>12}  {fr}")
    print("\n".join(lines))
