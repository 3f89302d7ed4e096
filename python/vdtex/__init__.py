"""vdtex: view-dependent texture maps from many images, blended on the surface.

After Grimm & Kowalski, *Creating View-dependent Texture Maps* (WUCS-2002-9). Images of a known
object, each with its camera, become per-cell data on a hierarchy of surface cells; per camera a
texture map is refilled from that data at a nearly fixed cost.
"""

from __future__ import annotations

from . import io
from ._vdtex import __version__
from .animation import save_animation
from .blend import BlendFunction, BlendPoint
from .camera import Camera
from .capture import capture_model
from .errors import (
    CameraError,
    FileError,
    FormatError,
    GpuError,
    InputError,
    InputTypeError,
    MemoryLimitError,
    MeshError,
    MeshWarning,
    MissingExtraError,
    MissingFileError,
    VdtexError,
    ViewWarning,
)
from .gpu import gpu_info
from .image import read_image, save_image
from .layers import LayerChoice, auto_layers
from .model import DEFAULT_LOD_BIAS, REPORT_RULES, Layer, Model, Provenance
from .paint import paint_template
from .plot import contact_sheet, plot_views
from .raster import Raster, rasterize
from .settings import Settings
from .surface import Surface
from .view import View
from .viewer import Viewer, view

__all__ = [
    "DEFAULT_LOD_BIAS",
    "REPORT_RULES",
    "BlendFunction",
    "BlendPoint",
    "Camera",
    "CameraError",
    "FileError",
    "FormatError",
    "GpuError",
    "InputError",
    "InputTypeError",
    "Layer",
    "LayerChoice",
    "MemoryLimitError",
    "MeshError",
    "MeshWarning",
    "MissingExtraError",
    "MissingFileError",
    "Model",
    "Provenance",
    "Raster",
    "Settings",
    "Surface",
    "VdtexError",
    "View",
    "ViewWarning",
    "Viewer",
    "__version__",
    "auto_layers",
    "capture_model",
    "contact_sheet",
    "gpu_info",
    "io",
    "paint_template",
    "plot_views",
    "rasterize",
    "read_image",
    "save_animation",
    "save_image",
    "view",
]
