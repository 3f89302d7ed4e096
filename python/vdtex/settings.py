"""The build settings of a model: :class:`Settings`, one frozen dataclass.

Its fields are the core's (``rust/core/src/settings.rs``): each field's range, default and
documentation are written there once and read here, by the command line's options
(:mod:`vdtex.cli.args`), ``vdtex info`` and the model file. Only each field's Python type is
written here. :class:`vdtex.Model`, :func:`vdtex.capture_model`, :func:`vdtex.eval.evaluate` and
:func:`vdtex.auto_layers` take a ``Settings`` and, as before, its fields as keyword arguments.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any, Literal

from . import _vdtex
from .errors import InputError, InputTypeError

#: Each field's description from the core: name, doc, more, unit, range, finite, optional,
#: names (of an enum's values; ["auto"] for the hemisphere), expected, default.
FIELDS: dict[str, dict[str, Any]] = {f["name"]: f for f in _vdtex.settings_fields()}

#: Fields a capture may leave to its photos (``"auto"``), resolved by :func:`vdtex.capture_model`:
#: ``supersample`` from the photos' size, ``dependent_layers`` from the view-dependent photos'
#: depths. A :class:`vdtex.Model` needs them as numbers.
CAPTURE_AUTO = ("supersample", "dependent_layers")


def _default(name: str) -> Any:
    return FIELDS[name]["default"]


def choices(name: str) -> list[str]:
    """The names an enum field takes (``["off", "auto"]``); empty for numbers, whose only name
    may be ``"auto"`` (:func:`takes_auto`)."""
    f = FIELDS[name]
    numeric = f["expected"].startswith(("an integer", "a number", "("))
    return [] if numeric else list(f["names"])


def takes_auto(name: str) -> bool:
    """Whether a number field also takes ``"auto"``: from the core (the hemisphere's n) or from a
    capture's photos (:data:`CAPTURE_AUTO`)."""
    return not choices(name) and ("auto" in FIELDS[name]["names"] or name in CAPTURE_AUTO)


@dataclass(frozen=True)
class Settings:
    # The docstring is made from the core's documentation of each field (below the class).
    hemisphere: int | Literal["auto"] = _default("hemisphere")
    supersample: int | Literal["auto"] = _default("supersample")
    unseen_color: tuple[float, float, float] = _default("unseen_color")
    texels_per_cell: int | None = _default("texels_per_cell")
    lod_bias: float = _default("lod_bias")
    dependent_strength: Literal["normalised", "report"] = _default("dependent_strength")
    weighting: Literal["footprint", "uniform"] = _default("weighting")
    dependent_layers: int | Literal["auto"] | None = _default("dependent_layers")
    memory_limit: int | None = _default("memory_limit")
    partition: Literal["nearest", "ulr", "delaunay", "fit"] = _default("partition")
    exposure: Literal["off", "auto"] = _default("exposure")
    outliers: Literal["keep", "reject"] = _default("outliers")

    def __post_init__(self) -> None:
        given = {}
        for name, value in self.items():
            if value is None and not FIELDS[name]["optional"]:
                value = _default(name)  # None asks for the default (``lod_bias=None`` did)
            if isinstance(value, str) and value == "auto" and name in CAPTURE_AUTO:
                object.__setattr__(self, name, value)
                continue
            given[name] = value
        # The core checks types and ranges and gives each value as it holds it (colours and
        # the bias as float32, numpy integers as ints), so that equal settings compare equal.
        checked = _vdtex.check_settings(given)
        for name in given:
            object.__setattr__(self, name, checked[name])

    @classmethod
    def report(cls) -> Settings:
        """The report's rules throughout: no level-of-detail bias, α = Σ depth share × mask ×
        fade, every view weighted alike."""
        return cls(**_vdtex.report_settings())

    @classmethod
    def capture(cls) -> Settings:
        """The defaults of a capture (:func:`vdtex.capture_model`, ``vdtex build``): the
        hemisphere's n, the supersampling and the highest dependent layer chosen from the
        photos ("auto"), their exposure corrected (``exposure="auto"``: held out, it loses
        nothing on captures of fixed exposure and recovers 8 dB where exposure varies;
        benches/README.md, "Exposure") and occluders rejected (``outliers="reject"``: held out,
        within 0.1 dB on the four clean captures, and it recovers 2.4 of the 2.6 dB that
        occluders in a fifth of the photos cost; benches/README.md, "Occluders"), and the
        photos' colours of a direction fitted rather than interpolated (``partition="fit"``:
        held out, +1.8 dB on ``spot_glossy``, the same or better on the others;
        benches/README.md, "Sharper angular detail")."""
        return cls(
            hemisphere="auto",
            supersample="auto",
            dependent_layers="auto",
            exposure="auto",
            outliers="reject",
            partition="fit",
        )

    def replace(self, **changes: Any) -> Settings:
        """A copy with ``changes`` (field names as keywords); an unknown name is an error."""
        unknown = sorted(set(changes) - set(FIELDS))
        if unknown:
            raise InputTypeError(f"there is no setting {unknown[0]!r}; the settings are {', '.join(FIELDS)}")
        return dataclasses.replace(self, **changes) if changes else self

    def items(self) -> Iterator[tuple[str, Any]]:
        """(name, value) of every field, in order."""
        for f in dataclasses.fields(self):
            yield f.name, getattr(self, f.name)

    def changed(self, base: Settings | None = None) -> dict[str, Any]:
        """The fields that differ from ``base`` (default: ``Settings()``), name → value."""
        other = dict((base or Settings()).items())
        return {name: value for name, value in self.items() if other[name] != value}

    def _core(self) -> dict[str, Any]:
        """Name → value for the core; ``"auto"`` where only a capture can resolve it is an error."""
        for name in CAPTURE_AUTO:
            if getattr(self, name) == "auto":
                raise InputError(
                    f'{name}="auto" is chosen from a capture\'s photos (vdtex.capture_model); '
                    f"a Model needs {FIELDS[name]['expected']}"
                )
        return dict(self.items())


def settings_of(settings: Settings | None, overrides: dict[str, Any], base: Settings | None = None) -> Settings:
    """``settings`` (or ``base``, or the defaults) with ``overrides``: what every entry point that
    takes ``settings=None, **overrides`` builds with."""
    if settings is not None and not isinstance(settings, Settings):
        raise InputTypeError(f"settings must be a vdtex.Settings, got {type(settings).__name__}")
    return (settings or base or Settings()).replace(**overrides)


def type_text(name: str) -> str:
    """A field's type as the documentation writes it: ``int or "auto"``, ``{"a", "b"}``."""
    f = FIELDS[name]
    if choices(name):
        text = "{" + ", ".join(f'"{n}"' for n in choices(name)) + "}"
    else:
        text = {"an integer": "int", "a number": "float", "(r, g, b)": "(3,) float"}.get(
            f["expected"].split(" or ")[0], f["expected"]
        )
    if takes_auto(name):
        text += ' or "auto"'
    return text + (", optional" if f["optional"] else "")


def _docstring() -> str:
    lines = [
        "The build settings of a model, each checked (type and range) when made.",
        "",
        "``Settings()`` are the library's defaults, :meth:`Settings.report` the report's rules and",
        ':meth:`Settings.capture` a capture\'s (n, supersampling, dependent layers and exposure "auto").',
        "",
        "Parameters",
        "----------",
    ]
    for name, f in FIELDS.items():
        lines.append(f"{name} : {type_text(name)}")
        # Rust docs quote code in single backticks, reST in double.
        doc = re.sub(r"(?<!`)`([^`]+)`(?!`)", r"``\1``", f["doc"] + (" " + f["more"] if f["more"] else ""))
        if f["range"] is not None:
            lo, hi = f["range"]
            unit = f" {f['unit']}" if f["unit"] else ""
            doc += f" Range {lo}..={hi}{unit}."
        default = f["default"]
        doc += f" Default {default!r}."
        if name in CAPTURE_AUTO:
            doc += ' "auto" (a capture only): chosen from the photos by :func:`vdtex.capture_model`.'
        lines.append("    " + doc)
    return "\n".join(lines) + "\n"


Settings.__doc__ = _docstring()

__all__ = ["CAPTURE_AUTO", "FIELDS", "Settings", "choices", "takes_auto"]
