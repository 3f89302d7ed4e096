"""Builds on a Dask cluster (DESIGN.md §4, "A distributed build"; the extra ``vdtex[distributed]``).

A build's cost is its passes over the photos: each decoded, rasterised and summed into cells. With
``client`` (a :class:`distributed.Client`), :meth:`vdtex.Model.add_records`,
:meth:`vdtex.Model.build`, :func:`vdtex.capture_model` and ``vdtex build --scheduler`` send those
passes to the cluster's workers, :data:`PER_TASK` photos a task:

* adding photos: a worker reads and rasterises each and sends back its summary (depth, the cells
  it sees, a fingerprint of its pixels); the client keeps the photos as released views;
* ``exposure="auto"`` and ``outliers="reject"``: each photo's cells at a coarse layer, from which
  the client computes the gains and the rejected cells;
* the sums: each task's photos summed into sparse per-cell sums, cut into shards by layer-0 cell
  (about 64 MB each) and added shard by shard in trees of tasks on the workers; the client joins
  the shards' totals, fills the pyramid's gaps and splats the photos' dependent lists.

Workers read the photos from the paths in the records (they must reach them); no pixel passes
through the client. Each worker process makes its own wgpu device. A worker that dies is replaced
by the cluster and its tasks run again, with the same result; an error in a task (a photo that
cannot be read) fails the build, naming the photo. The tasks and the tree's shape are fixed by the
photos' order and ``per_task``, so the model does not depend on the number of workers or on
retries; it equals a local build but for the order its sums are added in (float32: a relative
difference of a few 1e-7 in a cell's colour, DESIGN.md §4).
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any, ClassVar

from . import _vdtex
from .errors import InputError
from .gpu import ensure_runtime_dir
from .progress import ProgressCallback
from .surface import Surface
from .view import reader

if TYPE_CHECKING:
    from .io import ViewRecord

__all__ = ["PER_TASK", "Workers", "check_client", "summaries"]

#: Photos a task takes: enough that a task's cost is its photos (a raster each), few enough that
#: a cluster's workers share the photos of a capture evenly and a lost worker costs little.
PER_TASK = 4

# Per worker process, the surfaces of the builds it has served, by the hash of their bytes.
_SURFACES: dict[str, _vdtex.Surface] = {}


def check_client(client: Any) -> None:
    """Refuses what is not a :class:`distributed.Client`."""
    try:
        from distributed import Client
    except ImportError:  # pragma: no cover - the extra is installed with the tests
        raise InputError("a build on a cluster needs Dask's distributed: pip install 'vdtex[distributed]'") from None
    if not isinstance(client, Client):
        raise InputError(f"client must be a distributed.Client, got {type(client).__name__}")


def _surface(token: str, data: bytes) -> _vdtex.Surface:
    s = _SURFACES.get(token)
    if s is None:
        ensure_runtime_dir()
        s = _SURFACES[token] = _vdtex.surface_from_bytes(data)
    return s


def _summaries(token: str, data: bytes, records: list[ViewRecord], kinds: list[str], supersample: int) -> list[bytes]:
    """A worker's task of adding photos: each read, rasterised and summarised."""
    surface = _surface(token, data)
    out = []
    for rec, kind in zip(records, kinds):
        view = _vdtex.View(surface, rec.camera._inner, reader(rec)(), kind, supersample)
        out.append(_vdtex.view_summary(view))
        del view
    return out


def _answer(token: str, data: bytes, request: bytes, records: list[ViewRecord]) -> list[bytes]:
    """A worker's task of a build's pass (the core's answer to the request)."""
    sources = [(reader(r), str(r.image_path)) for r in records]
    return _vdtex.answer(_surface(token, data), request, sources)


def _add(token: str, data: bytes, a: bytes, b: bytes) -> bytes:
    return _vdtex.add_sums(_surface(token, data), a, b)


def _part(answer: list[bytes], i: int) -> bytes:
    return answer[i]


def _sizes(answer: list[bytes]) -> list[int]:
    return [len(a) for a in answer]


class _Cluster:
    """A client with a build's surface scattered to its workers."""

    def __init__(self, client: Any, surface: Surface) -> None:
        check_client(client)
        self.client = client
        data = bytes(_vdtex.surface_bytes(surface._inner))
        self.token = hashlib.sha256(data).hexdigest()
        self.data = client.scatter(data, broadcast=True, hash=False)

    def run(
        self,
        func: Callable[..., Any],
        groups: Sequence[Sequence[Any]],
        args: Sequence[tuple[Any, ...]],
        stage: str,
        progress: ProgressCallback | None,
    ) -> list[Any]:
        """``func(token, surface, *args[i])`` for each group, as tasks, in order; ``progress``
        counts the groups' photos as their tasks finish."""
        futures = [self.client.submit(func, self.token, self.data, *a, pure=False, retries=0) for a in args]
        self.watch(futures, groups, stage, progress)
        return list(self.client.gather(futures))

    @staticmethod
    def watch(
        futures: Sequence[Any], groups: Sequence[Sequence[Any]], stage: str, progress: ProgressCallback | None
    ) -> None:
        """Tells ``progress`` the photos of each group whose task has finished, until all have or
        one failed (gathering it then raises its error)."""
        from distributed import as_completed

        sizes = {f.key: len(g) for f, g in zip(futures, groups)}
        total, done = sum(sizes.values()), 0
        if progress:
            progress(stage, 0, total)
        for f in as_completed(futures):  # type: ignore[no-untyped-call]
            if f.status == "error":
                return
            done += sizes[f.key]
            if progress:
                progress(stage, done, total)


def summaries(
    client: Any,
    surface: Surface,
    records: Sequence[ViewRecord],
    kinds: Sequence[str],
    supersample: int,
    progress: ProgressCallback | None,
    per_task: int = PER_TASK,
) -> list[bytes]:
    """Per record, its photo's summary from the workers (the photo rasterised there)."""
    cluster = _Cluster(client, surface)
    idx = range(0, len(records), per_task)
    groups = [list(records[i : i + per_task]) for i in idx]
    args = [(g, list(kinds[i : i + per_task]), supersample) for g, i in zip(groups, idx)]
    out = cluster.run(_summaries, groups, args, "adding views", progress)
    return [s for group in out for s in group]


class Workers:
    """A model's build passes on a cluster, as the core asks for them (``map`` and ``sums``).

    Parameters
    ----------
    client : distributed.Client
    surface : Surface
        The model's surface.
    records : sequence of ViewRecord
        Each of the model's views' photo, in the model's order.
    progress : callable or None
        Told each pass's photos as their tasks finish.
    per_task : int
        Photos a task takes (the core groups the requests so).
    """

    #: The progress stage of each pass.
    STAGES: ClassVar[dict[str, str]] = {"exposure": "exposure", "outliers": "outliers", "sums": "independent"}

    def __init__(
        self,
        client: Any,
        surface: Surface,
        records: Sequence[ViewRecord],
        progress: ProgressCallback | None,
        per_task: int = PER_TASK,
    ) -> None:
        self.cluster = _Cluster(client, surface)
        self.groups = [list(records[i : i + per_task]) for i in range(0, len(records), per_task)]
        self.progress = progress
        #: Per pass, bytes (sent to the workers, received back): "sums" counts the dependent lists
        #: back, "sums totals" the groups' sums sent into the trees and the totals back.
        self.sent: dict[str, tuple[int, int]] = {}

    def _pass(self, stage: str, requests: list[bytes]) -> list[list[bytes]]:
        if len(requests) != len(self.groups):
            raise InputError(f"{len(requests)} requests for {len(self.groups)} groups of photos")
        args = [(r, g) for r, g in zip(requests, self.groups)]
        out = self.cluster.run(_answer, self.groups, args, self.STAGES[stage], self.progress)
        self.sent[stage] = (sum(len(r) for r in requests), sum(len(p) for a in out for p in a))
        return out

    def map(self, stage: str, requests: list[bytes]) -> list[bytes]:
        return [a[0] for a in self._pass(stage, requests)]

    def sums(self, requests: list[bytes], shards: int) -> tuple[list[bytes], list[bytes]]:
        c = self.cluster
        if len(requests) != len(self.groups):
            raise InputError(f"{len(requests)} requests for {len(self.groups)} groups of photos")
        tasks = [
            c.client.submit(_answer, c.token, c.data, r, g, pure=False, retries=0)
            for r, g in zip(requests, self.groups)
        ]
        lists = [c.client.submit(_part, t, shards, pure=False) for t in tasks]
        # What each group sends into the trees (bytes), told back without its data.
        sizes_in = [c.client.submit(_sizes, t, pure=False) for t in tasks]
        # Per shard (a range of layer-0 cells), the groups' sums added in a binary tree whose
        # shape the groups' order fixes: shards add in parallel, each addition holds one shard.
        totals = []
        for s in range(shards):
            level = [c.client.submit(_part, t, s, pure=False) for t in tasks]
            while len(level) > 1:
                pairs = [
                    c.client.submit(_add, c.token, c.data, level[i], level[i + 1], pure=False)
                    for i in range(0, len(level) - 1, 2)
                ]
                level = pairs + level[len(level) - len(level) % 2 :]
            totals.append(level[0])
        c.watch(tasks, self.groups, "independent", self.progress)
        # A group's whole answer is dropped from its worker once its shards went into the trees.
        del tasks
        # Each shard's total comes to the client as it is ready, one at a time.
        out_totals = [c.client.gather(t) for t in totals]
        del totals
        out = list(c.client.gather(lists))
        tree = sum(sum(x[:-1]) for x in c.client.gather(sizes_in))
        self.sent["sums"] = (sum(len(r) for r in requests), sum(map(len, out)))
        self.sent["sums totals"] = (tree, sum(map(len, out_totals)))
        return out_totals, out
