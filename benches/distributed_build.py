"""A capture built on a Dask LocalCluster of W worker processes, against the local build
(benches/README.md, "A distributed build").

    python benches/distributed_build.py --capture dtu_scan24 --workers 0 1 2

Each configuration runs in a process of its own (W = 0: the local build), so each peak is its own:
the time to add the photos and to build, each pass's time, the bytes sent to the workers and back
per photo, the client's peak RSS (the process's high-water mark) and the workers' peaks.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"


def records(capture: str):
    import vdtex

    d = DATA / capture
    masks = d / "masks" if (d / "masks").is_dir() else None
    return vdtex.io.read_colmap(d / "sparse", d / "images", masks), d / "mesh.obj"


def peak_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def one(capture: str, workers: int, dependent: str, per_task: int) -> dict:
    import vdtex

    recs, mesh = records(capture)
    dep = range(len(recs)) if dependent == "all" else ()
    stages: dict[str, float] = {}
    last = [time.perf_counter(), ""]

    def progress(stage: str, done: int, total: int) -> None:
        now = time.perf_counter()
        if last[1]:
            stages[last[1]] = stages.get(last[1], 0.0) + now - last[0]
        last[0], last[1] = now, stage

    out: dict = {"capture": capture, "photos": len(recs), "workers": workers, "dependent": dependent}
    if workers == 0:
        t = time.perf_counter()
        m = vdtex.capture_model(recs, mesh, dependent=dep, build=False)
        out["add_s"] = time.perf_counter() - t
        t = last[0] = time.perf_counter()
        m.build(progress=progress)
        out["build_s"] = time.perf_counter() - t
    else:
        from distributed import Client, LocalCluster

        with (
            LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None) as cl,
            Client(cl) as client,
        ):
            t = time.perf_counter()
            client.run(lambda: __import__("vdtex") and None)  # workers started and importing vdtex
            out["start_s"] = time.perf_counter() - t
            t = time.perf_counter()
            m = vdtex.capture_model(recs, mesh, dependent=dep, build=False, client=client)
            out["add_s"] = time.perf_counter() - t
            t = last[0] = time.perf_counter()
            m.build(progress=progress, client=client, per_task=per_task)
            out["build_s"] = time.perf_counter() - t
            progress("done", 1, 1)
            with tempfile.TemporaryDirectory() as d:
                t = time.perf_counter()
                m.save(Path(d) / "m.vdt")
                out["save_s"] = time.perf_counter() - t
            out["worker_peak_mib"] = sorted(
                v / 1024 for v in client.run(lambda: resource.getrusage(resource.RUSAGE_SELF).ru_maxrss).values()
            )
            out["bytes_per_photo"] = {k: (s / len(recs), b / len(recs)) for k, (s, b) in m.last_transfer.items()}
    if workers == 0:
        progress("done", 1, 1)
        # A local build makes the coverage pyramid when the model is saved (one more pass over
        # the photos); a build on a cluster made it with the sums.
        with tempfile.TemporaryDirectory() as d:
            t = time.perf_counter()
            m.save(Path(d) / "m.vdt")
            out["save_s"] = time.perf_counter() - t
    out["stages_s"] = stages
    out["client_peak_mib"] = peak_mib()
    out["model_mib"] = m.nbytes / 2**20
    out["layers"] = m.surface.layers
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--capture", default="dtu_scan24")
    p.add_argument("--workers", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--dependent", choices=("none", "all"), default="all")
    p.add_argument("--per-task", type=int, default=4)
    p.add_argument("--one", action="store_true", help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.one:
        print(json.dumps(one(args.capture, args.workers[0], args.dependent, args.per_task)))
        return
    for w in args.workers:
        cmd = [sys.executable, __file__, "--one", "--capture", args.capture, "--workers", str(w)]
        cmd += ["--dependent", args.dependent, "--per-task", str(args.per_task)]
        r = subprocess.run(cmd, capture_output=True, text=True, env=os.environ)
        lines = [line for line in r.stdout.splitlines() if line.startswith("{")]
        if r.returncode != 0 or not lines:
            print(r.stderr[-3000:], file=sys.stderr)
            sys.exit(r.returncode or 1)
        print(lines[-1], flush=True)


if __name__ == "__main__":
    main()
