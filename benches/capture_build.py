"""Time and peak memory of building a real capture with every photo view-dependent, as
``vdtex build --dependent all`` builds it (benches/README.md, "Captures: memory and time"), and
optionally saves it.

    python benches/capture_build.py dtu_scan24 --layers 5
    python benches/capture_build.py castle            # layers auto
    python benches/capture_build.py castle --save /tmp/castle.vdt
    python benches/capture_build.py dtu_scan24 --partition nearest   # the capture default is "fit"

Prints the time to decode and rasterise the photos, to build, the whole, and the peak RSS of the
process (from the OS); with ``--save``, the time of the save and the peak RSS after it.
"""

from __future__ import annotations

import argparse
import resource
import time
from pathlib import Path

import vdtex

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("scene", choices=["dtu_scan24", "castle"])
    p.add_argument("--layers", default="auto", help="L or auto (default)")
    p.add_argument("--save", type=Path, help="also write the model to this .vdt file")
    p.add_argument("--partition", choices=vdtex.settings.choices("partition"), help="instead of the capture default")
    args = p.parse_args()
    d = DATA / args.scene
    t0 = time.perf_counter()
    masks = d / "masks" if (d / "masks").is_dir() else None
    records = vdtex.io.read_colmap(d / "sparse", d / "images", masks_dir=masks)
    layers = args.layers if args.layers == "auto" else int(args.layers)
    settings = vdtex.Settings.capture()
    if args.partition:
        settings = settings.replace(partition=args.partition)
    model = vdtex.capture_model(
        records, d / "mesh.obj", layers=layers, dependent=range(len(records)), settings=settings, build=False
    )
    t_views = time.perf_counter() - t0
    t1 = time.perf_counter()
    model.build()
    t_build = time.perf_counter() - t1
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(
        f"{args.scene}: {len(records)} photos, every one view-dependent (kind both), layers 0..{model.surface.layers}, "
        f"hemisphere {model.hemisphere}×{model.hemisphere}; {model.layers_note}"
    )
    print(f"decode + rasterise {t_views:.1f} s, build {t_build:.1f} s, in all {t_views + t_build:.1f} s")
    print(f"stored {model.nbytes / 2**20:.0f} MiB; peak RSS {peak:.0f} MiB")
    if args.save is not None:
        t2 = time.perf_counter()
        model.save(args.save)
        t_save = time.perf_counter() - t2
        after = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        size = args.save.stat().st_size / 2**20
        print(f"save {t_save:.1f} s ({size:.0f} MiB file)")
        print(f"peak RSS of build + save {after:.0f} MiB (+{after - peak:.0f})")


if __name__ == "__main__":
    main()
