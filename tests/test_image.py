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


def test_exr_round_trip_is_exact(tmp_path) -> None:
    rng = np.random.default_rng(7)
    a = rng.normal(0.0, 100.0, (9, 11, 4)).astype(np.float32)
    a[0, 0] = [np.inf, -np.inf, np.nan, 1e-42]
    vdtex.save_image(tmp_path / "x.exr", a)
    b = vdtex.read_image(tmp_path / "x.exr")
    assert b.dtype == np.float32 and b.shape == (9, 11, 4)
    assert np.array_equal(a, b, equal_nan=True)
    assert list(tmp_path.iterdir()) == [tmp_path / "x.exr"]


@pytest.mark.parametrize(
    ("array", "expected"),
    [
        (np.array([[0.25, 0.5]], np.float64), [[[0.25] * 3 + [1.0], [0.5] * 3 + [1.0]]]),
        (np.array([[[0.25]]], np.float32), [[[0.25, 0.25, 0.25, 1.0]]]),
        (np.array([[[0.25, 0.5]]], np.float32), [[[0.25, 0.25, 0.25, 0.5]]]),
        (np.array([[[0.1, 0.2, 0.3]]], np.float32), [[[0.1, 0.2, 0.3, 1.0]]]),
        (np.array([[[0, 51, 255, 102]]], np.uint8), [[[0.0, 0.2, 1.0, 0.4]]]),
        (np.array([[[65535, 0, 13107]]], np.uint16), [[[1.0, 0.0, 0.2, 1.0]]]),
        (np.array([[True, False]]), [[[1.0, 1.0, 1.0, 1.0], [0.0, 0.0, 0.0, 1.0]]]),
    ],
)
def test_exr_inputs_are_expanded_to_float_rgba(tmp_path, array, expected) -> None:
    vdtex.save_image(tmp_path / "x.EXR", array)
    b = vdtex.read_image(tmp_path / "x.EXR")
    assert b.dtype == np.float32
    np.testing.assert_allclose(b, np.array(expected, np.float32), rtol=1e-6)


def test_exr_of_a_strided_view(tmp_path) -> None:
    a = np.arange(6 * 8 * 4, dtype=np.float32).reshape(6, 8, 4)[::2, ::-1, :3]
    vdtex.save_image(tmp_path / "v.exr", a)
    b = vdtex.read_image(tmp_path / "v.exr")
    assert np.array_equal(b[..., :3], a) and (b[..., 3] == 1.0).all()


def test_bad_exr_images(tmp_path) -> None:
    with pytest.raises(FileNotFoundError, match="missing.exr"):
        vdtex.read_image(tmp_path / "missing.exr")
    vdtex.save_image(tmp_path / "p.png", np.zeros((2, 2), np.uint8))
    (tmp_path / "p.exr").write_bytes((tmp_path / "p.png").read_bytes())
    with pytest.raises(vdtex.FormatError, match="p.exr"):
        vdtex.read_image(tmp_path / "p.exr")
    with pytest.raises(ValueError, match=r"x\.tiff: unsupported image extension; expected \.png or \.exr"):
        vdtex.save_image(tmp_path / "x.tiff", np.zeros((2, 2), np.float32))
    with pytest.raises(ValueError, match="unsupported image extension"):
        vdtex.save_image(tmp_path / "exr", np.zeros((2, 2), np.float32))
    for shape in [(2, 2, 5), (2, 2, 0), (2,), (2, 2, 2, 2), (0, 3)]:
        with pytest.raises(ValueError, match=r"x\.exr: an EXR image must have shape \(H, W\) or \(H, W, 1..4\)"):
            vdtex.save_image(tmp_path / "x.exr", np.zeros(shape, np.float32))
    with pytest.raises(TypeError, match="int32"):
        vdtex.save_image(tmp_path / "x.exr", np.zeros((2, 2), np.int32))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p.exr", "p.png"]


def test_native_exr_writer_checks_its_array(tmp_path) -> None:
    from vdtex import _vdtex

    with pytest.raises(TypeError, match="float32"):
        _vdtex.write_exr(str(tmp_path / "x.exr"), np.zeros((2, 2, 4), np.float64))
    with pytest.raises(ValueError, match=r"\(H, W, 3\) or \(H, W, 4\), got \[2, 2, 2\]"):
        _vdtex.write_exr(str(tmp_path / "x.exr"), np.zeros((2, 2, 2), np.float32))
    with pytest.raises(ValueError, match="C-contiguous"):
        _vdtex.write_exr(str(tmp_path / "x.exr"), np.zeros((2, 4, 4), np.float32)[:, ::2])
    _vdtex.write_exr(str(tmp_path / "x.exr"), np.full((2, 3, 3), 0.5, np.float32))
    b = _vdtex.read_exr(str(tmp_path / "x.exr"))
    assert b.shape == (2, 3, 4) and (b[..., :3] == 0.5).all() and (b[..., 3] == 1.0).all()


@pytest.mark.parametrize("name", ["00001.jpg", "cut.png"])
def test_a_truncated_image_is_a_format_error(tmp_path, name) -> None:
    """A photo cut to a third used to decode with its missing rows grey: it must be refused,
    naming the file (PNG and JPEG alike), wherever images are read."""
    if name.endswith(".jpg"):
        whole = (data_dir("castle") / "images" / name).read_bytes()
    else:
        rng = np.random.default_rng(1)
        vdtex.save_image(tmp_path / "whole.png", rng.integers(0, 255, (64, 64, 3), dtype=np.uint8))
        whole = (tmp_path / "whole.png").read_bytes()
    cut = tmp_path / name
    cut.write_bytes(whole[: len(whole) // 3])
    with pytest.raises(vdtex.FormatError, match=name):
        vdtex.read_image(cut)
    # Zero padding after the end marker is not truncation.
    if name.endswith(".jpg"):
        (tmp_path / "padded.jpg").write_bytes(whole + b"\x00" * 16)
        assert vdtex.read_image(tmp_path / "padded.jpg").shape[2] == 3


@pytest.mark.parametrize("name", ["x.png", "x.exr"])
def test_a_file_system_that_refuses_the_write_is_an_os_error(name) -> None:
    # sysfs refuses new files even to root, as a read-only file system does.
    pixels = np.zeros((4, 4, 3), np.uint8) if name.endswith("png") else np.zeros((4, 4, 4), np.float32)
    with pytest.raises(OSError, match=rf"/sys/{name}: ") as info:
        vdtex.save_image(f"/sys/{name}", pixels)
    assert not isinstance(info.value, vdtex.FormatError)
