"""Exceptions raised by vdtex.

Every error vdtex raises for bad input is a :class:`VdtexError`, and where Python has a class for
the kind of error, also one of it: an argument of the wrong value or shape is an
:class:`InputError` (a :class:`ValueError`), of the wrong type an :class:`InputTypeError` (a
:class:`TypeError`), a file that cannot be read or written a :class:`FileError` (an
:class:`OSError`; :class:`MissingFileError` is also a :class:`FileNotFoundError`). So
``except ValueError`` and ``except OSError`` keep working, and ``except vdtex.VdtexError`` catches
everything vdtex refuses.

The classes are plain Python classes defined here (the Rust core raises them too), so they pickle
and name this module.
"""

from __future__ import annotations

import operator
from typing import SupportsIndex

__all__ = [
    "CameraError",
    "FileError",
    "FormatError",
    "GpuError",
    "InputError",
    "InputTypeError",
    "MemoryLimitError",
    "MeshError",
    "MeshWarning",
    "MissingExtraError",
    "MissingFileError",
    "VdtexError",
    "ViewWarning",
]


class VdtexError(Exception):
    """Base class of every vdtex error."""


class InputError(VdtexError, ValueError):
    """An argument has the wrong shape, size or value (a :class:`ValueError`)."""


class InputTypeError(VdtexError, TypeError):
    """An argument has the wrong type (a :class:`TypeError`)."""


class MeshError(VdtexError):
    """A mesh could not be read or is not a usable surface."""


class CameraError(VdtexError):
    """A camera's intrinsics, pose or size are invalid."""


class GpuError(VdtexError):
    """No usable GPU adapter, or the GPU reported an error."""


class FormatError(VdtexError):
    """A file is truncated, corrupt or not in the expected format."""


class MemoryLimitError(VdtexError):
    """A build, view or render would need more memory than is available or allowed
    (``memory_limit``)."""


class FileError(VdtexError, OSError):
    """A file or folder could not be read or written (an :class:`OSError`)."""


class MissingFileError(FileError, FileNotFoundError):
    """A file or folder does not exist (a :class:`FileNotFoundError`)."""


class MissingExtraError(VdtexError, ImportError):
    """An optional dependency is not installed (an :class:`ImportError`); the message names the
    extra that installs it, such as ``pip install 'vdtex[plot]'``."""


def integer(value: SupportsIndex, name: str, lo: int, hi: int) -> int:
    """``value`` as an int in ``lo..=hi``: an :class:`InputError` naming the parameter and its
    range where it is not (Python ints are unbounded; the core's are not, and PyO3's own
    overflow message names neither), an :class:`InputTypeError` where it is not an integer."""
    try:
        if isinstance(value, bool):
            raise TypeError
        v = operator.index(value)
    except TypeError:
        raise InputTypeError(f"{name} must be an integer, got {value!r}") from None
    if not lo <= v <= hi:
        raise InputError(f"{name} must be in {lo}..={hi}, got {v}")
    return v


class MeshWarning(UserWarning):
    """A mesh was usable but had defects that vdtex repaired (zero-area faces dropped,
    non-manifold edges treated as boundaries)."""


class ViewWarning(UserWarning):
    """A view was added but adds nothing (its camera sees none of the surface)."""
