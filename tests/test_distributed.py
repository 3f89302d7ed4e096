"""Builds on a Dask cluster (vdtex.distributed): a LocalCluster of two worker processes, each
with its own wgpu device, builds `dtu_scan24` as the local build does."""

from __future__ import annotations

import os
import shutil
import signal
from pathlib import Path

import numpy as np
import pytest
from conftest import data_dir
from distributed import Client, LocalCluster

import vdtex
from vdtex.cli import main

DTU = data_dir("dtu_scan24")
# A third of the photos (16 of 49), half of them view-dependent: every pass of the capture
# defaults (exposure, outliers, both pyramids) in a CI-sized build.
PHOTOS = range(0, 48, 3)
DEPENDENT = range(0, len(PHOTOS), 2)

# The sums are added in another order than a local build's (groups of photos, then a tree):
# float32 rounding, a few units in the 7th digit.
COLOUR_TOL = 1e-5


@pytest.fixture(scope="module")
def client():
    with (
        LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster,
        Client(cluster) as c,
    ):
        yield c


@pytest.fixture(scope="module")
def records() -> list[vdtex.io.ViewRecord]:
    recs = vdtex.io.read_colmap(DTU / "sparse", DTU / "images", DTU / "masks")
    return [recs[i] for i in PHOTOS]


@pytest.fixture(scope="module")
def local(records) -> vdtex.Model:
    return vdtex.capture_model(records, DTU / "mesh.obj", dependent=DEPENDENT)


@pytest.fixture(scope="module")
def remote(records, client) -> vdtex.Model:
    return vdtex.capture_model(records, DTU / "mesh.obj", dependent=DEPENDENT, client=client)


def assert_same_layers(a: vdtex.Model, b: vdtex.Model, tol: float) -> None:
    assert a.surface.layers == b.surface.layers
    for k in range(a.surface.layers + 1):
        x, y = a.layer(k), b.layer(k)
        np.testing.assert_array_equal(x.provenance, y.provenance, err_msg=f"layer {k}")
        np.testing.assert_allclose(x.independent, y.independent, rtol=0, atol=tol, err_msg=f"layer {k}")
        np.testing.assert_allclose(x.weight, y.weight, rtol=tol, atol=0, err_msg=f"layer {k}")
        np.testing.assert_array_equal(x.dependent_cells, y.dependent_cells, err_msg=f"layer {k}")
        np.testing.assert_allclose(x.dependent, y.dependent, rtol=0, atol=tol, err_msg=f"layer {k}")


def test_a_capture_built_on_two_workers_equals_the_local_build(local, remote, records) -> None:
    """Every layer, the dependent arrays, a render and the coverage image agree within float32
    rounding; the workers read the photos themselves (nothing but summaries and sums comes back)."""
    assert remote.is_built and len(remote.views) == len(records)
    assert not any(v.keeps_raster for v in remote.views)
    assert [v.depth for v in remote.views] == [v.depth for v in local.views]
    assert remote.surface.layers >= 3 and any(remote.layer(k).dependent.size for k in range(remote.surface.layers))
    assert_same_layers(local, remote, COLOUR_TOL)
    cam = records[1].camera
    for mode in ("full", "coverage"):
        a, b = local.render(cam, mode=mode), remote.render(cam, mode=mode)
        assert (a[..., 3] > 0).mean() > 0.2
        assert np.abs(a - b).max() < 1e-4, mode
    # What went to the workers and back per photo: summaries and sums, never the photos.
    sent, _ = remote.last_transfer["sums"]
    photo_bytes = sum(r.camera.size[0] * r.camera.size[1] * 3 for r in records)
    assert 0 < sent < photo_bytes / 4


def test_a_build_does_not_depend_on_which_worker_ran_what(remote, records, client) -> None:
    """A worker killed in the middle of the sums: the cluster runs its tasks again elsewhere and
    the model is the same, bit for bit."""
    pids = list(client.run(os.getpid).values())
    killed: list[int] = []

    def progress(stage: str, done: int, total: int) -> None:
        if stage == "independent" and 0 < done < total and not killed:
            os.kill(pids[0], signal.SIGKILL)
            killed.append(pids[0])

    m = vdtex.Model(remote.surface, remote.settings)
    m.add_records(records, dependent=DEPENDENT, client=client)
    m.build(progress=progress, client=client)
    assert killed, "no worker was killed: the build finished before the sums were under way"
    client.wait_for_workers(2, timeout=60)
    assert_same_layers(remote, m, 0.0)


def test_a_photo_that_cannot_be_read_fails_the_cluster_build_by_name_and_writes_no_file(
    capsys: pytest.CaptureFixture[str], client: Client, tmp_path: Path
) -> None:
    sparse, images = tmp_path / "sparse", tmp_path / "images"
    sparse.mkdir()
    shutil.copy(DTU / "sparse" / "cameras.txt", sparse)
    lines = (DTU / "sparse" / "images.txt").read_text().splitlines()
    header = [line for line in lines if line.startswith("#")]
    body = [line for line in lines if not line.startswith("#")][: 2 * 6]  # six photos
    (sparse / "images.txt").write_text("\n".join(header + body) + "\n")
    images.mkdir()
    for name in ("000000", "000001", "000002", "000003", "000004", "000005"):
        shutil.copy(DTU / "images" / f"{name}.jpg", images)
    (images / "000004.jpg").write_bytes(b"not a jpeg at all")
    out = tmp_path / "m.vdt"
    args = ["--colmap", sparse, "--images", images, "--masks", DTU / "masks", "--mesh", DTU / "mesh.obj"]
    code = main([str(a) for a in ["build", "-q", *args, "-o", out, "--scheduler", client.scheduler.address]])
    err = capsys.readouterr().err
    assert code == 1, err
    assert err.startswith("vdtex build: error: ") and str(images / "000004.jpg") in err, err
    assert "Traceback" not in err
    assert not out.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["images", "sparse"]


def test_a_photo_removed_after_it_was_added_fails_the_build_with_its_path(records, client, tmp_path) -> None:
    moved = [vdtex.io.ViewRecord(r.name, r.camera, tmp_path / r.image_path.name, r.mask_path) for r in records[:6]]
    for r, m in zip(records, moved):
        shutil.copy(r.image_path, m.image_path)
    model = vdtex.Model(vdtex.Surface.from_obj(DTU / "mesh.obj", layers=3))
    model.add_records(moved, client=client)
    moved[2].image_path.unlink()
    with pytest.raises(FileNotFoundError, match=str(moved[2].image_path)):
        model.build(client=client)
    assert not model.is_built


def test_a_cluster_build_refuses_views_it_cannot_read_and_what_is_not_a_client(records, client) -> None:
    surface = vdtex.Surface.from_obj(DTU / "mesh.obj", layers=2)
    m = vdtex.Model(surface)
    r = records[0]
    m.add_view(r.image, r.camera)
    with pytest.raises(vdtex.InputError, match="view 0 was not added by add_records"):
        m.build(client=client)
    with pytest.raises(vdtex.InputError, match="client must be a distributed.Client"):
        m.build(client="tcp://127.0.0.1:8786")
    with pytest.raises(vdtex.InputError, match="keep_raster=True"):
        m.add_records(records[:2], keep_raster=True, client=client)
    with pytest.raises(vdtex.InputError, match="per_task"):
        m.build(client=client, per_task=0)


def test_progress_counts_each_photo_as_a_worker_reads_it(records, monkeypatch) -> None:
    """Per photo, not per task: with one task of 4 photos the client hears of 1, 2 and 3 photos
    before the task ends (each read slowed so that the client's polls, 0.1 s apart, see each)."""
    import time

    import vdtex.distributed as dist

    real = dist.reader

    def slow(rec):
        read = real(rec)

        def r():
            time.sleep(0.6)
            return read()

        return r

    # An in-process worker, so that the slowed reader is the one it runs (its HTTP server on a
    # port of its own: the module's cluster has the default).
    monkeypatch.setattr(dist, "reader", slow)
    seen: list[tuple[str, int, int]] = []
    surface = vdtex.Surface.from_obj(DTU / "mesh.obj", layers=2)
    with (
        LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=":0") as cluster,
        Client(cluster) as c,
    ):
        out = dist.summaries(c, surface, records[:4], ["independent"] * 4, 1, lambda *a: seen.append(a), per_task=4)
    assert len(out) == 4
    counts = [done for stage, done, total in seen if stage == "adding views" and total == 4]
    assert counts[0] == 0 and counts[-1] == 4 and counts == sorted(counts), seen
    assert {1, 2, 3} <= set(counts), seen


def test_workers_read_photos_from_a_url(records, client) -> None:
    """Photos on a server (here a local one): the workers fetch them, the client reads only the
    COLMAP model, and the model is the one of the same photos on disk, bit for bit."""
    from conftest import served

    with served(DTU) as base:
        at_url = vdtex.io.read_colmap(DTU / "sparse", f"{base}/images", f"{base}/masks")
        at_url = [at_url[i] for i in PHOTOS][:6]
        a = vdtex.capture_model(at_url, DTU / "mesh.obj", layers=2, client=client)
    b = vdtex.capture_model(records[:6], DTU / "mesh.obj", layers=2, client=client)
    assert all(isinstance(r.image_path, str) for r in at_url)
    assert_same_layers(a, b, 0.0)
