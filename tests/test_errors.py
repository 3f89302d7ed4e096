"""Every error vdtex raises for bad input is a VdtexError, and also the Python class of its kind
(ValueError, TypeError, OSError, FileNotFoundError); the classes live in vdtex.errors and pickle."""

from __future__ import annotations

import inspect
import pickle
import re
from pathlib import Path

import numpy as np
import pytest
from conftest import sphere_mesh

import vdtex
from vdtex import errors

PACKAGE = Path(vdtex.__file__).parent

KINDS = {
    "InputError": ValueError,
    "InputTypeError": TypeError,
    "FileError": OSError,
    "MissingFileError": FileNotFoundError,
    "MissingExtraError": ImportError,
    "MeshError": Exception,
    "CameraError": Exception,
    "GpuError": Exception,
    "FormatError": Exception,
    "MemoryLimitError": Exception,
}


@pytest.mark.parametrize("name", list(KINDS))
def test_error_classes_are_vdtex_errors_of_their_kind_and_pickle(name: str) -> None:
    cls = getattr(errors, name)
    assert cls is getattr(vdtex, name) and cls.__module__ == "vdtex.errors"
    assert issubclass(cls, vdtex.VdtexError) and issubclass(cls, KINDS[name])
    e = cls("m.vdt: something is wrong")
    back = pickle.loads(pickle.dumps(e))
    assert type(back) is cls and str(back) == "m.vdt: something is wrong"


def test_the_core_raises_the_same_classes(tmp_path: Path) -> None:
    missing = tmp_path / "nothing.vdt"
    with pytest.raises(vdtex.MissingFileError, match="nothing.vdt") as info:
        vdtex.Model.load(missing)
    assert isinstance(info.value, FileNotFoundError) and type(info.value).__module__ == "vdtex.errors"
    (tmp_path / "folder.png").mkdir()
    with pytest.raises(vdtex.FileError, match="folder.png") as info:
        vdtex.save_image(tmp_path / "folder.png", np.zeros((2, 2, 3), np.uint8))  # a folder, not a file
    assert isinstance(info.value, OSError) and not isinstance(info.value, FileNotFoundError)
    with pytest.raises(vdtex.MeshError):
        vdtex.Surface(np.zeros((3, 3)), [[0, 1, 2]], layers=1)
    with pytest.raises(vdtex.InputError, match="hemisphere"):
        vdtex.Model(vdtex.Surface(*sphere_mesh(4, 4), layers=1), hemisphere=1)
    with pytest.raises(vdtex.InputTypeError, match="layers must be an int"):
        vdtex.Surface(*sphere_mesh(4, 4), layers="two")  # type: ignore[arg-type]


def test_the_python_layer_raises_no_bare_builtin_errors() -> None:
    """`raise ValueError(…)` in vdtex would escape `except vdtex.VdtexError`."""
    bare = re.compile(r"\braise (ValueError|TypeError|OSError|FileNotFoundError|RuntimeError)\(")
    found = [
        f"{p.relative_to(PACKAGE)}:{i}: {line.strip()}"
        for p in sorted(PACKAGE.rglob("*.py"))
        for i, line in enumerate(p.read_text(encoding="utf-8").splitlines(), 1)
        if bare.search(line)
    ]
    assert not found, "\n".join(found)


def test_every_public_error_is_documented() -> None:
    for name in errors.__all__:
        assert inspect.getdoc(getattr(errors, name)), name
