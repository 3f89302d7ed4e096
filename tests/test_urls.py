"""Photos at URLs (vdtex.urls): read_image and read_colmap take a server's or an object store's
URL where they take a path, for a cluster's workers to read the photos where they are."""

from __future__ import annotations

import socket
from pathlib import Path

import numpy as np
import pytest
from conftest import data_dir, served

import vdtex
from vdtex import urls
from vdtex.io import read_colmap

DTU = data_dir("dtu_scan24")


@pytest.fixture(scope="module")
def server():
    with served(DTU) as base:
        yield base


def test_a_photo_at_a_url_decodes_as_the_file_does(server) -> None:
    for name in ("images/000003.jpg", "masks/000003.png"):
        a, b = vdtex.read_image(f"{server}/{name}"), vdtex.read_image(DTU / name)
        assert a.dtype == b.dtype and a.shape == b.shape
        np.testing.assert_array_equal(a, b)


def test_colmap_photos_and_masks_at_urls_give_the_local_records_images(server) -> None:
    local = read_colmap(DTU / "sparse", DTU / "images", DTU / "masks")
    remote = read_colmap(DTU / "sparse", f"{server}/images/", f"{server}/masks")
    assert [r.name for r in remote] == [r.name for r in local]
    assert remote[5].image_path == f"{server}/images/000005.jpg"
    assert remote[5].mask_path == f"{server}/masks/000005.png"
    assert "mask='000005.png'" in repr(remote[5])
    for i in (0, 5):
        np.testing.assert_array_equal(remote[i].image, local[i].image)
        np.testing.assert_array_equal(remote[i].camera.K, local[i].camera.K)


def test_a_photo_the_server_does_not_have_names_its_url(server) -> None:
    # URLs are not checked when the model is read (one request a photo): the photo is, when read.
    records = read_colmap(DTU / "sparse", f"{server}/nothing-here")
    with pytest.raises(vdtex.MissingFileError, match=r"/nothing-here/000000\.jpg: HTTP 404"):
        _ = records[0].image


def test_a_server_that_cannot_be_reached_names_the_url() -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]  # closed again: nothing listens there
    url = f"http://127.0.0.1:{port}/images/000000.jpg"
    with pytest.raises(vdtex.FileError, match=rf"^{url}: cannot be read") as e:
        vdtex.read_image(url)
    assert not isinstance(e.value, FileNotFoundError)


def test_other_schemes_go_through_fsspec(tmp_path: Path) -> None:
    pytest.importorskip("fsspec")
    exr = np.random.default_rng(3).random((6, 8, 4)).astype(np.float32)
    vdtex.save_image(tmp_path / "a.exr", exr)
    np.testing.assert_array_equal(vdtex.read_image(f"file://{tmp_path}/a.exr"), exr)
    with pytest.raises(vdtex.MissingFileError, match=r"b\.png: not found"):
        vdtex.read_image(f"file://{tmp_path}/b.png")
    with pytest.raises(vdtex.VdtexError, match=r"^nosuch://host/a\.png: "):
        vdtex.read_image("nosuch://host/a.png")


def test_a_url_that_is_not_an_image_is_a_format_error_naming_it(server) -> None:
    with pytest.raises(vdtex.FormatError, match=r"/sparse/cameras\.txt: "):
        vdtex.read_image(f"{server}/sparse/cameras.txt")


def test_names_are_quoted_into_urls() -> None:
    assert urls.join("https://h/p/", "a b/c#1.jpg") == "https://h/p/a%20b/c%231.jpg"
    assert urls.is_url("s3://bucket/x") and not urls.is_url("/data/x") and not urls.is_url(Path("a"))
