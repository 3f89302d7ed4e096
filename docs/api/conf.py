"""Sphinx configuration of the API reference (``bash scripts/dev docs``; warnings are errors)."""

from __future__ import annotations

import vdtex

project = "vdtex"
release = vdtex.__version__
extensions = ["sphinx.ext.autodoc", "numpydoc"]
exclude_patterns = ["_build"]
html_theme = "alabaster"
autodoc_default_options = {"members": True, "undoc-members": False, "show-inheritance": True}
autodoc_typehints = "none"  # numpydoc's Parameters sections give the types
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
# Type names in docstrings ("float", "(H, W, 4) float32") are prose, not cross-references.
numpydoc_xref_param_type = False
nitpicky = False
