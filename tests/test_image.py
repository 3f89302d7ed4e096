"""Image reading and writing through the Rust image crate."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import data_dir

import vdtex


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16])
@pytest.mark.parametrize("channels", [1, 3, 4])
def test_png_round_trip(tmp_path, dtype, channels) -> None:
    rng = np.random.default_rng(channels)
    a = rng.integers(0, np.iinfo(dtype).max, (13, 17, channels), dtype=dtype)
    if channels == 1:
        a = a[..., 0]
    vdtex.save_image(tmp_path / "x.png", a)
    b = vdtex.read_image(tmp_path / "x.png")
    assert b.dtype == dtype and np.array_equal(a, b)


def test_float_images_are_clipped_to_8_bit(tmp_path) -> None:
    vdtex.save_image(tmp_path / "f.png", np.array([[[-1.0, 0.5, 2.0]]], np.float32))
    assert vdtex.read_image(tmp_path / "f.png").tolist() == [[[0, 128, 255]]]


def test_bad_images(tmp_path) -> None:
    with pytest.raises(FileNotFoundError, match="missing.png"):
        vdtex.read_image(tmp_path / "missing.png")
    (tmp_path / "junk.png").write_bytes(b"\x89PNG\r\n\x1a\n" + b"\x00" * 20)
    with pytest.raises(vdtex.FormatError, match="junk.png"):
        vdtex.read_image(tmp_path / "junk.png")
    with pytest.raises(ValueError, match="expected .png"):
        vdtex.save_image(tmp_path / "x.bmp", np.zeros((2, 2), np.uint8))
    with pytest.raises(ValueError, match="NaN"):
        vdtex.save_image(tmp_path / "x.png", np.full((2, 2), np.nan))
    with pytest.raises(ValueError, match=r"shape \(H, W\) or \(H, W, 1..4\)"):
        vdtex.save_image(tmp_path / "x.png", np.zeros((2, 2, 5), np.uint8))
    assert not list(tmp_path.glob("*.tmp*")) and not (tmp_path / "x.png").exists()


def test_real_jpeg_decodes() -> None:
    img = vdtex.read_image(data_dir("dtu_scan24") / "images" / "000000.jpg")
    assert img.shape == (600, 800, 3) and img.dtype == np.uint8
