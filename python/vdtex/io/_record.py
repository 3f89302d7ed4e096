"""The calibrated-view record the readers return, and the mask/alpha handling they share."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from ..camera import Camera
from ..errors import FormatError, MissingFileError
from ..image import read_image
from .undistort import Distortion, undistort_image


@dataclass(frozen=True, eq=False)
class ViewRecord:
    """One calibrated photo of a model (COLMAP or transforms.json); pixels are decoded on access.

    Attributes
    ----------
    name : str
        The photo's name in the model: the NAME field of COLMAP's images, or the ``file_path``
        of a transforms.json frame as written there.
    camera : vdtex.Camera
        Pinhole intrinsics, world→camera pose and size (width, height) of the photo. For a
        distorted photo it is the camera of the *undistorted* image :attr:`image` returns
        (same K and size as the lens model, distortion removed).
    image_path : pathlib.Path or str
        The photo on disk (checked to exist when the model was read), or its URL (a str,
        ``https://…`` or any scheme of :mod:`vdtex.urls`; read, and so checked, when decoded).
    mask_path : pathlib.Path, str or None
        The mask on disk or its URL, or None when the model was read without a masks folder.
    distortion : vdtex.io.undistort.Distortion or None
        The lens distortion removed on decoding, None for a pinhole photo (also when every
        coefficient of the model is zero).
    image_alpha : bool
        Whether the photo's own alpha channel is its mask when there is no mask file (both
        readers set it when they are given no masks folder).
    """

    name: str
    camera: Camera
    image_path: Path | str
    mask_path: Path | str | None = None
    distortion: Distortion | None = None
    image_alpha: bool = False

    @property
    def image(self) -> npt.NDArray[np.uint8] | npt.NDArray[np.uint16] | npt.NDArray[np.float32]:
        """Decode the photo (and its mask) from disk, undistorting it if needed; not cached.

        Returns
        -------
        numpy.ndarray
            (H, W, 3) RGB, or (H, W, 4) RGBA when there is a mask, the mask being the alpha
            channel; dtype uint8 or uint16 (that of the photo; float32 for an OpenEXR photo,
            if the image reader decodes one). A grayscale photo is repeated
            into three channels. The mask is the mask file, else (when :attr:`image_alpha`)
            the photo's own alpha channel, which is otherwise dropped. An 8-bit mask is scaled
            by 257 for a 16-bit photo, a 16-bit mask rounded for an 8-bit photo.

            A distorted photo (:attr:`distortion` not None) is always (H, W, 4): it is
            resampled to :attr:`camera` bilinearly, its mask by nearest neighbour, and the
            pixels whose source lies outside the photo get colour 0 and alpha 0 (see
            :func:`vdtex.io.undistort.undistort_image`). Without a mask alpha is the
            maximum elsewhere.

        Raises
        ------
        FileNotFoundError
            The photo or mask was removed since the model was read (a URL: the server has
            nothing there).
        vdtex.FileError
            A URL that cannot be read.
        vdtex.FormatError
            A file cannot be decoded, the photo's size differs from the camera's, or the
            mask's size differs from the photo's.
        """
        photo = read_image(self.image_path)
        rgb = _to_rgb(photo)
        height, width = rgb.shape[:2]
        cam_w, cam_h = self.camera.size
        if (width, height) != (cam_w, cam_h):
            raise FormatError(
                f"{self.image_path}: image is {width}x{height} pixels but its camera in the "
                f"model is {cam_w}x{cam_h} (width x height)"
            )
        mask: np.ndarray | None = None
        if self.mask_path is not None:
            mask = read_image(self.mask_path)
            mask = mask if mask.ndim == 2 else mask[..., 0]
            if mask.shape != (height, width):
                raise FormatError(
                    f"{self.mask_path}: mask is {mask.shape[1]}x{mask.shape[0]} pixels but its image "
                    f"{self.image_path} is {width}x{height} (width x height)"
                )
        elif self.image_alpha and photo.ndim == 3 and photo.shape[2] in (2, 4):
            mask = photo[..., -1]
        if mask is not None:
            mask = _convert_depth(mask, rgb.dtype)
        if self.distortion is not None:
            return undistort_image(rgb, self.camera.K, self.distortion, mask)
        if mask is None:
            return rgb
        return np.dstack([rgb, mask])

    def __repr__(self) -> str:
        width, height = self.camera.size
        mask = None if self.mask_path is None else _name(self.mask_path)
        lens = "" if self.distortion is None else f", distortion={self.distortion.model}"
        return f"ViewRecord(name={self.name!r}, size={width}x{height}, mask={mask!r}{lens})"


def _name(location: Path | str) -> str:
    """The last part of a path or URL."""
    return location.name if isinstance(location, Path) else location.rstrip("/").rsplit("/", 1)[-1]


def find_mask(masks_dir: Path, names: list[str], where: str, image: str) -> Path:
    """First existing file ``masks_dir / n`` of `names` (duplicates dropped)."""
    tried = [masks_dir / n for n in dict.fromkeys(names)]
    for path in tried:
        if path.is_file():
            return path
    raise MissingFileError(f"{where}: no mask for image {image!r}; tried {', '.join(str(p) for p in tried)}")


def _to_rgb(image: np.ndarray) -> np.ndarray:
    """(H, W), (H, W, 1..4) → (H, W, 3), same dtype."""
    if image.ndim == 2:
        image = image[..., None]
    if image.shape[2] < 3:
        return np.repeat(image[..., :1], 3, axis=2)
    return np.ascontiguousarray(image[..., :3])


def _convert_depth(mask: np.ndarray, dtype: np.dtype) -> np.ndarray:
    """8/16-bit (or float) mask → alpha of `dtype` (uint8, uint16 or float32)."""
    if mask.dtype == dtype:
        return mask
    if mask.dtype.kind == "f":  # an OpenEXR mask, values in [0, 1]
        scaled = mask if dtype == np.float32 else np.rint(np.clip(mask, 0, 1) * np.iinfo(dtype).max)
        return scaled.astype(dtype)
    if dtype == np.float32:
        return mask.astype(np.float32) / np.float32(np.iinfo(mask.dtype).max)
    if dtype == np.uint16:
        return mask.astype(np.uint16) * np.uint16(257)
    return ((mask.astype(np.uint32) + 128) // 257).astype(np.uint8)
