"""Reading the text files of captures (COLMAP's ``.txt`` models, ``transforms.json``)."""

from __future__ import annotations

from pathlib import Path

from ..errors import FormatError, MissingFileError


def read_text(path: Path, what: str) -> str:
    """The UTF-8 text of ``path``: a :class:`MissingFileError` "``what`` not found: path" where
    it is missing, a :class:`FormatError` naming the file where it is not UTF-8."""
    try:
        return path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise MissingFileError(f"{what} not found: {path}") from None
    except UnicodeDecodeError as err:
        raise FormatError(f"{path}: not a UTF-8 text file ({err})") from None
