"""Exceptions raised by vdtex.

Every error is a :class:`VdtexError`; wrong shapes and dtypes raise :class:`ValueError` or
:class:`TypeError`, missing files :class:`FileNotFoundError`. :class:`InputError` (an argument
out of its range or of the wrong value) is both a :class:`VdtexError` and a :class:`ValueError`.
"""

from __future__ import annotations

import operator
from typing import SupportsIndex

from ._vdtex import CameraError, FormatError, GpuError, InputError, MemoryLimitError, MeshError, VdtexError

__all__ = ["CameraError", "FormatError", "GpuError", "InputError", "MemoryLimitError", "MeshError", "VdtexError"]


def integer(value: SupportsIndex, name: str, lo: int, hi: int) -> int:
    """``value`` as an int in ``lo..=hi``: an :class:`InputError` naming the parameter and its
    range where it is not (Python ints are unbounded; the core's are not, and PyO3's own
    overflow message names neither), a :class:`TypeError` where it is not an integer."""
    try:
        if isinstance(value, bool):
            raise TypeError
        v = operator.index(value)
    except TypeError:
        raise TypeError(f"{name} must be an integer, got {value!r}") from None
    if not lo <= v <= hi:
        raise InputError(f"{name} must be in {lo}..={hi}, got {v}")
    return v


class MeshWarning(UserWarning):
    """A mesh was usable but had defects that vdtex repaired (zero-area faces dropped,
    non-manifold edges treated as boundaries)."""


class ViewWarning(UserWarning):
    """A view was added but adds nothing (its camera sees none of the surface)."""


__all__ += ["MeshWarning", "ViewWarning"]
