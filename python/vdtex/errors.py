"""Exceptions raised by vdtex.

Every error is a :class:`VdtexError`; wrong shapes and dtypes raise :class:`ValueError` or
:class:`TypeError`, missing files :class:`FileNotFoundError`.
"""

from ._vdtex import CameraError, FormatError, GpuError, MemoryLimitError, MeshError, VdtexError

__all__ = ["CameraError", "FormatError", "GpuError", "MemoryLimitError", "MeshError", "VdtexError"]


class MeshWarning(UserWarning):
    """A mesh was usable but had defects that vdtex repaired (zero-area faces dropped,
    non-manifold edges treated as boundaries)."""


__all__ += ["MeshWarning"]
