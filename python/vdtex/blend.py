"""The blend function of Appendix A: how much view-independent colour a camera sees.

Blend points (p_i, v_i, b_i) are camera positions, viewing directions and the independent share
wanted there. For a camera at p looking along v::

    s_i = max(0, (⟨v, v_i⟩ − c_v) / (1 − c_v)) · max(0, 1 − ‖p_i − p‖ / c_p)
    B   = Σ b_i s_i / Σ s_i      (0 where Σ s_i = 0)
    colour = B · independent + (1 − B) · dependent

Defaults: c_v is the mean over the points of the cosine to the nearest other direction, c_p the
mean distance to the nearest other position; with one point c_v = 0 and c_p is its distance to
the object's centre (the origin for a BlendFunction used alone).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from . import _vdtex
from .errors import InputError

__all__ = ["BlendFunction", "BlendPoint"]


class BlendPoint(NamedTuple):
    """A blend point: camera position, viewing direction (unit) and independent share."""

    position: tuple[float, float, float]
    direction: tuple[float, float, float]
    value: float


def vec3(a: npt.ArrayLike, name: str) -> tuple[float, float, float]:
    """``a`` as three finite floats; an :class:`InputError` naming ``name`` otherwise."""
    v = np.asarray(a, dtype=np.float64).reshape(-1)
    if v.shape != (3,) or not np.isfinite(v).all():
        raise InputError(f"{name} must be 3 finite numbers, got {a!r}")
    return float(v[0]), float(v[1]), float(v[2])


def blend_point(p: tuple[npt.ArrayLike, npt.ArrayLike, float]) -> BlendPoint:
    """``(position, direction, value)`` checked as a :class:`BlendPoint`: the direction made unit,
    the value in [0, 1]."""
    try:
        position, direction, value = p
    except (TypeError, ValueError):
        raise InputError(f"a blend point is (position, direction, value), got {p!r}") from None
    d = np.asarray(vec3(direction, "blend point direction"))
    n = float(np.linalg.norm(d))
    if n == 0.0:
        raise InputError("blend point direction is zero; expected a non-zero vector")
    dx, dy, dz = (float(x) for x in d / n)
    v = float(value)
    if not 0.0 <= v <= 1.0:
        raise InputError(f"blend point value must be in [0, 1], got {value!r}")
    return BlendPoint(vec3(position, "blend point position"), (dx, dy, dz), v)


class BlendFunction:
    """B(position, direction) from blend points.

    Parameters
    ----------
    points : sequence of (position (3,), direction (3,), value in [0, 1])
    c_v : float, optional
        Direction falloff (a cosine in [−1, 1)); default as above.
    c_p : float, optional
        Distance falloff (> 0); default as above.
    """

    def __init__(
        self,
        points: Sequence[tuple[npt.ArrayLike, npt.ArrayLike, float]],
        c_v: float | None = None,
        c_p: float | None = None,
    ) -> None:
        self.points: list[BlendPoint] = [blend_point(p) for p in points]
        self._inner = _vdtex.BlendFunction(
            [(p.position, p.direction, p.value) for p in self.points],
            None if c_v is None else float(c_v),
            None if c_p is None else float(c_p),
        )

    @property
    def c_v(self) -> float:
        """The direction falloff in use: a blend point counts for cameras whose viewing
        direction has a cosine above c_v with its own."""
        return float(self._inner.c_v)

    @property
    def c_p(self) -> float:
        """The distance falloff in use: a blend point counts for cameras nearer than c_p."""
        return float(self._inner.c_p)

    def __call__(self, position: npt.ArrayLike, direction: npt.ArrayLike) -> float:
        """B for a camera at ``position`` (3,) looking along ``direction`` (3,), in [0, 1]."""
        return float(self._inner(vec3(position, "position"), vec3(direction, "direction")))

    def __repr__(self) -> str:
        return f"BlendFunction({len(self.points)} points, c_v={self.c_v:.4g}, c_p={self.c_p:.4g})"
