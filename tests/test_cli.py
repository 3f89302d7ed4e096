"""The vdtex command line, end to end."""

from __future__ import annotations

import subprocess
import sys

import vdtex


def vdtex_cmd(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "vdtex", *args], capture_output=True, text=True, timeout=300)


def test_demo_writes_its_images(tmp_path) -> None:
    r = vdtex_cmd("demo", "--out", str(tmp_path / "out"))
    assert r.returncode == 0, r.stderr
    assert "GPU adapter:" in r.stdout and "rasterised" in r.stdout
    ids = vdtex.read_image(tmp_path / "out" / "ids.png")
    assert ids.shape == (960, 1280, 3)
    assert 0.05 < (ids.sum(-1) > 0).mean() < 0.9  # the vase covers part of the frame


def test_help_and_errors() -> None:
    r = vdtex_cmd("--help")
    assert r.returncode == 0 and "demo" in r.stdout
    r = vdtex_cmd("demo", "--help")
    assert r.returncode == 0 and "--out" in r.stdout
    r = vdtex_cmd("nonsense")
    assert r.returncode != 0
    r = vdtex_cmd("-q", "demo", "--out", "/proc/forbidden")
    assert r.returncode == 1 and r.stderr.startswith("vdtex demo: error:") and r.stdout == ""
