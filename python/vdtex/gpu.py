"""The GPU context: one wgpu adapter and device per process, created on first use."""

from __future__ import annotations

import os
import tempfile
from typing import Any

from . import _vdtex


def ensure_runtime_dir() -> None:
    """Give the Vulkan loader a private ``XDG_RUNTIME_DIR`` when none is set.

    Without one, libwayland inside the loader prints "XDG_RUNTIME_DIR is invalid" on every
    process start; the warning is harmless but noisy. Called before the first GPU use.
    """
    d = os.environ.get("XDG_RUNTIME_DIR")
    if not d or not os.path.isdir(d):
        os.environ["XDG_RUNTIME_DIR"] = tempfile.mkdtemp(prefix="vdtex-xdg-")


def gpu_info() -> dict[str, Any]:
    """Describe the GPU adapter vdtex uses, creating the context if needed.

    A real GPU is preferred, else lavapipe (Mesa's software Vulkan driver). Set ``VDTEX_ADAPTER``
    to a substring of an adapter's name, or wgpu's ``WGPU_BACKEND`` (``vulkan``, ``metal``,
    ``dx12``), to choose another.

    Returns
    -------
    dict
        ``name``, ``backend`` (e.g. ``"vulkan"``), ``device_type`` (``"discretegpu"``,
        ``"integratedgpu"``, ``"cpu"``, …), ``driver`` and ``max_texture_size``.

    Raises
    ------
    GpuError
        When no adapter is found; the message says how to install lavapipe.
    """
    ensure_runtime_dir()
    return dict(_vdtex.gpu_info())
