"""An interactive viewer: a local web page that orbits a model and shows its view-dependent
texture change (``vdtex view MODEL.vdt``, :func:`vdtex.view`).

The page is plain HTML and JavaScript shipped in the package (no build step, no network); the
server is the standard library's. Each frame the page shows is :meth:`vdtex.Model.render` of
its camera; while the mouse drags, frames are drawn from the last texture at a reduced size
while the texture is refilled for the newest camera beside them (:mod:`vdtex.viewer.frames`).
"""

from __future__ import annotations

from .server import Viewer, view

__all__ = ["Viewer", "view"]
