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

Workers read the photos from the paths or URLs in the records (they must reach them: a shared
file system, a server, an object store; :mod:`vdtex.urls`); no pixel passes through the client.
Each worker process makes its own wgpu device. A worker that dies is replaced by the cluster and
its tasks run again, with the same result; an error in a task (a photo that cannot be read) fails
the build, naming the photo. The tasks and the tree's shape are fixed by the photos' order and
``per_task``, so the model does not depend on the number of workers or on retries; it equals a
local build but for the order its sums are added in (float32: a relative difference of a few 1e-7
in a cell's colour, DESIGN.md §4).
"""

from __future__ import annotations

import hashlib
import uuid
from collections.abc import Callable, Iterator, Sequence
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


def _summaries(
    token: str, data: bytes, topic: str, group: int, records: list[ViewRecord], kinds: list[str], supersample: int
) -> list[bytes]:
    """A worker's task of adding photos: each read, rasterised and summarised."""
    surface = _surface(token, data)
    out = []
    for rec, kind in zip(records, kinds):
        view = _vdtex.View(surface, rec.camera._inner, _told(reader(rec), topic, group)(), kind, supersample)
        out.append(_vdtex.view_summary(view))
        del view
    return out


def _answer(token: str, data: bytes, topic: str, group: int, request: bytes, records: list[ViewRecord]) -> list[bytes]:
    """A worker's task of a build's pass (the core's answer to the request)."""
    sources = [(_told(reader(r), topic, group), str(r.image_path)) for r in records]
    return _vdtex.answer(_surface(token, data), request, sources)


def _told(read: Callable[[], Any], topic: str, group: int) -> Callable[[], Any]:
    """``read``, telling the client's progress (the event ``group`` under ``topic``) each time a
    photo has been read."""

    def told() -> Any:
        image = read()
        try:
            from distributed import get_worker

            get_worker().log_event(topic, group)
        except ValueError:  # pragma: no cover - not on a worker (the task run in the client)
            pass
        return image

    return told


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

    def submit(self, func: Callable[..., Any], args: Sequence[tuple[Any, ...]], topic: str) -> list[Any]:
        """``func(token, surface, topic, i, *args[i])`` for each group ``i``, as tasks."""
        c = self.client
        return [c.submit(func, self.token, self.data, topic, i, *a, pure=False, retries=0) for i, a in enumerate(args)]

    def run(
        self,
        func: Callable[..., Any],
        groups: Sequence[Sequence[Any]],
        args: Sequence[tuple[Any, ...]],
        stage: str,
        progress: ProgressCallback | None,
    ) -> Iterator[Any]:
        """The results of ``func`` on each group (:meth:`submit`), in order, each as soon as it
        and those before it are done, then dropped from the cluster: the client holds a few
        groups' answers, not a pass's."""
        topic = _topic()
        futures: list[Any] = self.submit(func, args, topic)
        done: set[int] = set()
        at = 0
        for i in self.follow(futures, groups, topic, stage, progress):
            done.add(i)
            while at in done:
                out, futures[at] = futures[at].result(), None
                yield out
                at += 1

    def follow(
        self,
        futures: Sequence[Any],
        groups: Sequence[Sequence[Any]],
        topic: str,
        stage: str,
        progress: ProgressCallback | None,
    ) -> Iterator[int]:
        """Yields the index of each future as it finishes (raising the first one's error), while
        ``progress`` counts photos: each as a worker has read it (the events under ``topic``),
        a group's all once its task is done."""
        import time

        from distributed import as_completed

        sizes = [len(g) for g in groups]
        total = sum(sizes)
        read = [0] * len(groups)
        index = {f.key: i for i, f in enumerate(futures)}

        def on_read(event: tuple[float, Any]) -> None:
            g = int(event[1])
            if 0 <= g < len(read):
                read[g] = min(sizes[g], read[g] + 1)

        self.client.subscribe_topic(topic, on_read)
        try:
            ready: Any = as_completed(futures)  # type: ignore[no-untyped-call]
            shown = -1
            while True:
                if progress and sum(read) != shown:
                    shown = sum(read)
                    progress(stage, shown, total)
                if ready.is_empty():
                    return
                finished = ready.next_batch(block=False)
                if not finished:
                    time.sleep(0.1)
                for f in sorted(finished, key=lambda f: index[f.key]):
                    if f.status == "error":
                        f.result()  # raises the task's error (the photo, named)
                    read[index[f.key]] = sizes[index[f.key]]
                    yield index[f.key]
        finally:
            self.client.unsubscribe_topic(topic)


def _topic() -> str:
    """A topic of events of its own for a pass's progress."""
    return f"vdtex-progress-{uuid.uuid4().hex}"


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
    return [s for group in cluster.run(_summaries, groups, args, "adding views", progress) for s in group]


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

    def _check(self, requests: list[bytes]) -> None:
        if len(requests) != len(self.groups):
            raise InputError(f"{len(requests)} requests for {len(self.groups)} groups of photos")

    def map(self, stage: str, requests: list[bytes]) -> Iterator[bytes]:
        """Each request's answer, in order, as the tasks finish."""
        self._check(requests)
        args = [(r, g) for r, g in zip(requests, self.groups)]
        back = 0
        for a in self.cluster.run(_answer, self.groups, args, self.STAGES[stage], self.progress):
            back += len(a[0])
            yield a[0]
        self.sent[stage] = (sum(len(r) for r in requests), back)

    def sums(self, requests: list[bytes], shards: int) -> tuple[list[bytes], list[bytes]]:
        c = self.cluster
        self._check(requests)
        topic = _topic()
        tasks = c.submit(_answer, [(r, g) for r, g in zip(requests, self.groups)], topic)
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
        for _ in c.follow(tasks, self.groups, topic, "independent", self.progress):
            pass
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
