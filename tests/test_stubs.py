"""The native module's type stubs match it (``python -m mypy.stubtest vdtex._vdtex``)."""

from __future__ import annotations

import subprocess
import sys

import pytest


def test_stubs_match_the_native_module() -> None:
    pytest.importorskip("mypy")
    r = subprocess.run(
        [sys.executable, "-m", "mypy.stubtest", "vdtex._vdtex"], capture_output=True, text=True, timeout=300
    )
    assert r.returncode == 0, r.stdout + r.stderr
