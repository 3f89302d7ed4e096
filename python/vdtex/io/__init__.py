"""Readers of calibrated photo collections (camera models plus images).

* :func:`read_colmap`: COLMAP models, text or binary (:mod:`vdtex.io.colmap`);
  :func:`read_colmap_cameras` their cameras alone, without the photos.
* :func:`read_transforms`: NeRF / instant-ngp ``transforms.json`` (:mod:`vdtex.io.transforms`).

Both return :class:`ViewRecord` lists; distorted photos (COLMAP SIMPLE_RADIAL, RADIAL, OPENCV;
``k1 k2 p1 p2`` in transforms.json) are undistorted on decoding (:mod:`vdtex.io.undistort`).
"""

from ._record import ViewRecord
from .colmap import read_colmap, read_colmap_cameras
from .transforms import MissingImageWarning, read_transforms
from .undistort import Distortion, undistort_image

__all__ = [
    "Distortion",
    "MissingImageWarning",
    "ViewRecord",
    "read_colmap",
    "read_colmap_cameras",
    "read_transforms",
    "undistort_image",
]
