"""The GPU context: adapter choice, overrides, and the error without a driver."""

from __future__ import annotations

import os
import subprocess
import sys

import vdtex


def run(code: str, **env: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-c", code], env={**os.environ, **env}, capture_output=True, text=True, timeout=120
    )


def test_gpu_info_describes_the_adapter() -> None:
    info = vdtex.gpu_info()
    assert {"name", "backend", "device_type", "driver", "max_texture_size"} <= set(info)
    assert info["max_texture_size"] >= 2048
    if info["device_type"] == "cpu":
        assert "llvmpipe" in info["name"]  # lavapipe on machines without a GPU
    assert vdtex.gpu_info() == info  # one context per process


def test_vdtex_adapter_selects_by_name() -> None:
    name = vdtex.gpu_info()["name"]
    r = run("import vdtex; print(vdtex.gpu_info()['name'])", VDTEX_ADAPTER=name[:6].upper())
    assert r.returncode == 0 and r.stdout.strip() == name
    r = run("import vdtex; vdtex.gpu_info()", VDTEX_ADAPTER="no-such-adapter")
    assert r.returncode != 0
    assert "GpuError" in r.stderr and "no GPU adapter matches" in r.stderr and name in r.stderr


def test_no_driver_gives_a_gpu_error_that_says_how_to_install_lavapipe() -> None:
    code = "import vdtex\ntry:\n    vdtex.gpu_info()\nexcept vdtex.GpuError as e:\n    print('GpuError:', e)\n"
    r = run(code, VK_ICD_FILENAMES="/nonexistent.json", VK_DRIVER_FILES="/nonexistent.json", WGPU_BACKEND="vulkan")
    assert r.returncode == 0, r.stderr
    assert "GpuError: no GPU adapter found" in r.stdout and "mesa-vulkan-drivers" in r.stdout
