"""Photos at URLs (DESIGN.md §4, "A distributed build"): a cluster's workers read each photo where
it is, from a shared folder or a server, and nothing passes through the client.

``http://`` and ``https://`` are read with the standard library; any other ``scheme://`` (``s3://``,
``gs://``, ``az://``, …) through `fsspec <https://filesystem-spec.readthedocs.io>`_ and its
back-end for the scheme, when they are installed. :func:`vdtex.read_image` and
:func:`vdtex.io.read_colmap` take URLs where they take paths.
"""

from __future__ import annotations

import re
import urllib.error
import urllib.parse
import urllib.request

from .errors import FileError, MissingExtraError, MissingFileError

__all__ = ["TIMEOUT", "fetch", "is_url", "join"]

#: Seconds a read from a server may stall before it fails.
TIMEOUT = 60.0

_SCHEME = re.compile(r"^[A-Za-z][A-Za-z0-9+.-]*://")


def is_url(location: object) -> bool:
    """Whether ``location`` is a URL (``scheme://…``) rather than a path."""
    return isinstance(location, str) and _SCHEME.match(location) is not None


def join(base: str, name: str) -> str:
    """The URL of ``name`` (a relative path, ``/``-separated) under the folder URL ``base``."""
    return base.rstrip("/") + "/" + urllib.parse.quote(name.replace("\\", "/"))


def fetch(url: str) -> bytes:
    """The bytes at ``url``.

    Raises
    ------
    vdtex.MissingFileError
        The server has nothing there (HTTP 404 or 410, or the object store has no such key).
    vdtex.FileError
        Any other failure: a refused connection, a timeout, an HTTP error.
    vdtex.MissingExtraError
        A scheme other than http(s) without fsspec (or its back-end for the scheme).
    """
    scheme = url.split("://", 1)[0].lower()
    if scheme in ("http", "https"):
        try:
            with urllib.request.urlopen(url, timeout=TIMEOUT) as r:
                data: bytes = r.read()
                return data
        except urllib.error.HTTPError as e:
            kind = MissingFileError if e.code in (404, 410) else FileError
            raise kind(f"{url}: HTTP {e.code} {e.reason}") from None
        except (urllib.error.URLError, OSError) as e:
            reason = getattr(e, "reason", e)
            raise FileError(f"{url}: cannot be read ({reason})") from None
    try:
        import fsspec  # type: ignore[import-untyped]
    except ImportError:
        raise MissingExtraError(f"{url}: reading {scheme}:// URLs needs fsspec: pip install fsspec") from None
    try:
        with fsspec.open(url, "rb") as f:
            out: bytes = f.read()
            return out
    except FileNotFoundError:
        raise MissingFileError(f"{url}: not found") from None
    except ImportError as e:
        raise MissingExtraError(f"{url}: fsspec has no back-end for {scheme}:// ({e})") from None
    except (OSError, ValueError) as e:
        raise FileError(f"{url}: cannot be read ({e})") from None
