"""Arrays as the core reads them: C-contiguous, aligned and of its dtype.

``np.ascontiguousarray`` keeps an array that is contiguous but not aligned, and such arrays are
common: an array unpickled from a stream (as Dask sends a record to a worker) or made with
``np.frombuffer`` at an odd offset. The core reads its inputs in place and needs them aligned.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

__all__ = ["core_array"]


def core_array(a: Any, dtype: npt.DTypeLike) -> npt.NDArray[Any]:
    """``a`` as a C-contiguous, aligned array of ``dtype`` (a copy only where it is not one)."""
    return np.require(np.asarray(a, dtype), dtype, ("C_CONTIGUOUS", "ALIGNED"))
