"""Held-out view evaluation: build a model from most photos of a capture, render the others
and compare (PSNR, SSIM over the pixels both the render and the photo's mask cover).

Python users call :func:`evaluate`; the command line's ``vdtex eval`` prints its scores.
The metrics work on any pair of float images:

* :func:`psnr`: ``10 log10(peak² / MSE)`` over the masked pixels and all channels.
* :func:`ssim`: the SSIM of Wang et al. (2004), Gaussian window σ = 1.5 (11 × 11), K1 = 0.01,
  K2 = 0.03, per channel and averaged over the channels, computed in float64 with a separable
  convolution in numpy (reflected borders), then averaged over the masked pixels. Per pixel it is
  ``skimage.metrics.structural_similarity(gaussian_weights=True, sigma=1.5,
  use_sample_covariance=False, full=True)`` on float64 images within 1e-5 (tested); the mean
  differs from scikit-image's, which leaves out a border of 5 pixels.
* :func:`side_by_side`: photo | render | absolute-error heat map, for looking at the results.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Collection, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, Union

import numpy as np
import numpy.typing as npt

from .errors import InputError, InputTypeError
from .image import resize, save_image
from .model import Mode
from .progress import ProgressCallback, progress_callback
from .settings import Settings, settings_of
from .surface import Surface

if TYPE_CHECKING:
    from .io import ViewRecord

F32 = npt.NDArray[np.float32]
F64 = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]
DependentSpec = Union[Literal["none", "all"], Collection[Union[int, str]]]

__all__ = [
    "ViewScore",
    "dependent_indices",
    "evaluate",
    "gaussian_window",
    "held_out",
    "psnr",
    "side_by_side",
    "ssim",
    "to_float",
]

SSIM_K1 = 0.01
SSIM_K2 = 0.03


@dataclass(frozen=True)
class ViewScore:
    """The scores of one held-out view.

    Attributes
    ----------
    index : int
        0-based index of the view among the records.
    name : str
        The record's name.
    psnr : float
        dB over the covered pixels (inf for a perfect match, nan when no pixel is covered).
    ssim : float
        Mean SSIM over the covered pixels (nan when no pixel is covered).
    covered : int
        Pixels compared: rendered alpha > 0.5 and, where the photo has a mask, inside it.
    pixels : int
        Pixels of the photo (width × height).
    seconds : float
        Time to render and score the view.
    gain : (3,) float
        The held-out photo's own exposure and white balance, fitted as one gain per channel on
        the render before scoring (as NeRF-in-the-wild evaluations fit each image's appearance)
        where the model corrects its photos' exposure (``exposure="auto"``: its colours are the
        median photo's, and a held-out photo's exposure is not in the model); 1 otherwise.
    """

    index: int
    name: str
    psnr: float
    ssim: float
    covered: int
    pixels: int
    seconds: float
    gain: tuple[float, float, float] = (1.0, 1.0, 1.0)

    @property
    def coverage(self) -> float:
        """Fraction of the photo's pixels that were compared."""
        return self.covered / self.pixels if self.pixels else 0.0


# ----- metrics ---------------------------------------------------------------------------------


def to_float(image: npt.ArrayLike) -> F32:
    """An image as float32 in [0, 1] (uint8 ÷ 255, uint16 ÷ 65535, floats as they are).

    Parameters
    ----------
    image : (H, W) or (H, W, C) uint8, uint16 or float

    Returns
    -------
    (H, W) or (H, W, C) float32
    """
    a = np.asarray(image)
    if a.dtype == np.uint8:
        return a.astype(np.float32) / np.float32(255.0)
    if a.dtype == np.uint16:
        return a.astype(np.float32) / np.float32(65535.0)
    if np.issubdtype(a.dtype, np.floating) or a.dtype == np.bool_:
        return a.astype(np.float32, copy=False)
    raise InputTypeError(f"images must be uint8, uint16 or float, got dtype {a.dtype}")


def _pair(a: npt.ArrayLike, b: npt.ArrayLike, mask: npt.ArrayLike | None) -> tuple[F32, F32, BoolArray]:
    """Two images as (H, W, C) float32 of the same shape, and a (H, W) bool mask."""
    x, y = to_float(a), to_float(b)
    if x.shape != y.shape:
        raise InputError(f"images must have the same shape, got {x.shape} and {y.shape}")
    if x.ndim == 2:
        x, y = x[..., None], y[..., None]
    if x.ndim != 3 or x.shape[0] == 0 or x.shape[1] == 0:
        raise InputError(f"images must have shape (H, W) or (H, W, C) with H, W > 0, got {x.shape}")
    h, w = x.shape[:2]
    if mask is None:
        m = np.ones((h, w), np.bool_)
    else:
        m = np.asarray(mask)
        if m.shape != (h, w):
            raise InputError(f"mask must have shape (H, W) = {(h, w)}, got {m.shape}")
        m = m.astype(np.bool_, copy=False)
    return x, y, m


def psnr(a: npt.ArrayLike, b: npt.ArrayLike, mask: npt.ArrayLike | None = None, *, peak: float = 1.0) -> float:
    """Peak signal-to-noise ratio of two images over the masked pixels.

    Parameters
    ----------
    a, b : (H, W) or (H, W, C) uint8, uint16 or float
        The images; integers are scaled to [0, 1] first (:func:`to_float`).
    mask : (H, W) bool, optional
        Pixels to compare; default all.
    peak : float
        The largest possible value (1 for images in [0, 1]).

    Returns
    -------
    float
        ``10 log10(peak² / MSE)`` in dB, the MSE taken over the masked pixels and all channels;
        ``inf`` when the images agree there, ``nan`` when the mask is empty.
    """
    x, y, m = _pair(a, b, mask)
    if not m.any():
        return math.nan
    d = (x[m].astype(np.float64) - y[m].astype(np.float64)) ** 2
    mse = float(d.mean())
    if mse == 0.0:
        return math.inf
    return 10.0 * math.log10(peak * peak / mse)


def gaussian_window(sigma: float = 1.5, size: int = 11) -> npt.NDArray[np.float64]:
    """The 1-D Gaussian taps of SSIM's window (the 2-D window is their outer product).

    Returns
    -------
    (size,) float64
        ``exp(−x² / 2σ²)`` at x = −(size−1)/2 … (size−1)/2, summing to 1.
    """
    if size < 1 or size % 2 == 0:
        raise InputError(f"window size must be a positive odd number, got {size}")
    if not sigma > 0:
        raise InputError(f"sigma must be positive, got {sigma}")
    x = np.arange(size, dtype=np.float64) - (size - 1) / 2
    g: npt.NDArray[np.float64] = np.exp(-(x * x) / (2.0 * sigma * sigma))
    g /= g.sum()
    return g


def _blur(image: F64, taps: npt.NDArray[np.float64]) -> F64:
    """Separable convolution of a (H, W) image with `taps` along both axes, borders reflected
    about the edge pixels' outer edges (scipy.ndimage's "reflect", numpy's "symmetric")."""
    r = len(taps) // 2
    w = taps
    out = image
    for axis in (0, 1):
        n = out.shape[axis]
        if r > 0:
            pad = [(0, 0), (0, 0)]
            pad[axis] = (r, r)
            # "symmetric" repeats the edge pixel; for images narrower than the window, repeat
            # the reflection (np.pad does that itself).
            padded = np.pad(out, pad, mode="symmetric")
        else:
            padded = out
        acc = np.zeros_like(out)
        for k in range(len(taps)):
            sl = [slice(None), slice(None)]
            sl[axis] = slice(k, k + n)
            acc += w[k] * padded[tuple(sl)]
        out = acc
    return out


def ssim_map(
    a: npt.ArrayLike,
    b: npt.ArrayLike,
    *,
    sigma: float = 1.5,
    size: int = 11,
    data_range: float = 1.0,
) -> F32:
    """Per-pixel SSIM of two images, averaged over the channels.

    Parameters
    ----------
    a, b : (H, W) or (H, W, C) uint8, uint16 or float
        Integers are scaled to [0, 1] first.
    sigma, size : float, int
        The Gaussian window (σ = 1.5, 11 × 11 as in Wang et al.).
    data_range : float
        Value range of the images; C1 = (0.01·range)², C2 = (0.03·range)².

    Returns
    -------
    (H, W) float32
    """
    x, y, _ = _pair(a, b, None)
    taps = gaussian_window(sigma, size)
    c1 = (SSIM_K1 * data_range) ** 2
    c2 = (SSIM_K2 * data_range) ** 2
    # In float64: var = E[p²] − μ² cancels, and in float32 flat regions were off by 1.5e-4.
    total = np.zeros(x.shape[:2], np.float64)
    for c in range(x.shape[2]):
        p, q = x[..., c].astype(np.float64), y[..., c].astype(np.float64)
        mu_p, mu_q = _blur(p, taps), _blur(q, taps)
        var_p = _blur(p * p, taps) - mu_p * mu_p
        var_q = _blur(q * q, taps) - mu_q * mu_q
        cov = _blur(p * q, taps) - mu_p * mu_q
        num = (2 * mu_p * mu_q + c1) * (2 * cov + c2)
        den = (mu_p * mu_p + mu_q * mu_q + c1) * (var_p + var_q + c2)
        total += num / den
    out: F32 = (total / x.shape[2]).astype(np.float32)
    return out


def ssim(
    a: npt.ArrayLike,
    b: npt.ArrayLike,
    mask: npt.ArrayLike | None = None,
    *,
    sigma: float = 1.5,
    size: int = 11,
    data_range: float = 1.0,
) -> float:
    """Structural similarity of two images, the mean of :func:`ssim_map` over the masked pixels.

    Pixels outside the mask still enter the windows of masked pixels within ``size // 2`` of
    the mask's edge; give them the same values in both images (as :func:`evaluate` does) so
    that they do not count against the score.

    Parameters
    ----------
    a, b : (H, W) or (H, W, C) uint8, uint16 or float
        Integers are scaled to [0, 1] first.
    mask : (H, W) bool, optional
        Pixels to average over; default all.
    sigma, size, data_range
        As for :func:`ssim_map`.

    Returns
    -------
    float
        1 for identical images, lower for less similar ones (down to −1); ``nan`` when the
        mask is empty.
    """
    x, y, m = _pair(a, b, mask)
    if not m.any():
        return math.nan
    s = ssim_map(x, y, sigma=sigma, size=size, data_range=data_range)
    return float(s[m].astype(np.float64).mean())


def _heat(t: F32) -> F32:
    """Black → red → yellow → white for t in [0, 1]: (…) → (…, 3) float32."""
    t = np.clip(t, 0.0, 1.0)
    return np.stack([np.clip(3 * t, 0, 1), np.clip(3 * t - 1, 0, 1), np.clip(3 * t - 2, 0, 1)], axis=-1).astype(
        np.float32
    )


def side_by_side(
    photo: npt.ArrayLike,
    render: npt.ArrayLike,
    mask: npt.ArrayLike | None = None,
    *,
    error_scale: float = 0.25,
    background: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> F32:
    """Photo | render | absolute-error heat map, next to each other.

    Parameters
    ----------
    photo : (H, W, 3|4) uint8, uint16 or float
        The photo; a fourth channel (its mask) is ignored here (pass ``mask``).
    render : (H, W, 3|4) uint8, uint16 or float
        The render; a fourth channel is its alpha, over ``background``.
    mask : (H, W) bool, optional
        Pixels compared; the heat map shows dark blue elsewhere. Default all.
    error_scale : float
        Mean absolute error (over RGB) shown as white; smaller errors run black → red → yellow.
    background : (3,) float
        Colour behind the render's transparent pixels.

    Returns
    -------
    (H, 3·W, 3) float32
        In [0, 1]; write it with :func:`vdtex.save_image`.
    """
    p, r = to_float(photo), to_float(render)
    if p.ndim != 3 or r.ndim != 3 or p.shape[:2] != r.shape[:2] or p.shape[2] < 3 or r.shape[2] < 3:
        raise InputError(f"photo and render must be (H, W, 3|4) of the same size, got {p.shape} and {r.shape}")
    if not error_scale > 0:
        raise InputError(f"error_scale must be positive, got {error_scale}")
    rgb = r[..., :3]
    if r.shape[2] == 4:
        alpha = r[..., 3:4]
        rgb = rgb * alpha + np.asarray(background, np.float32) * (1 - alpha)
    err = np.abs(p[..., :3] - rgb).mean(axis=-1)
    heat = _heat(err / np.float32(error_scale))
    if mask is not None:
        m = np.asarray(mask, np.bool_)
        if m.shape != p.shape[:2]:
            raise InputError(f"mask must have shape {p.shape[:2]}, got {m.shape}")
        heat[~m] = (0.05, 0.05, 0.2)
    return np.concatenate([np.clip(p[..., :3], 0, 1), np.clip(rgb, 0, 1), heat], axis=1).astype(np.float32)


# ----- evaluation ------------------------------------------------------------------------------


def held_out(n: int, every: int) -> list[int]:
    """The views :func:`evaluate` and ``vdtex build --holdout`` leave out of n: indices
    0, K, 2K, … (those with ``index % K == 0``); none for K = 0.

    Raises
    ------
    ValueError
        K < 0, K = 1 (every view), or fewer than two views when K > 0.
    """
    if every < 0:
        raise InputError(f"holdout must be 0 (none) or at least 2, got {every}")
    if every == 0:
        return []
    if every == 1:
        raise InputError("holdout 1 would hold out every view; use 0 (none) or at least 2")
    if n < 2:
        raise InputError(f"holding out views needs at least 2 views, got {n}")
    return list(range(0, n, every))


def dependent_indices(names: Sequence[str], spec: DependentSpec) -> set[int]:
    """Which views are dependent: ``"none"``, ``"all"`` or names and 0-based indices.

    Parameters
    ----------
    names : sequence of str
        The views' names, in order.
    spec : "none", "all", or a collection of str and int
        A string that is one of the names selects that view; otherwise a string or int that
        is an integer is an index (negative counts from the end).

    Returns
    -------
    set of int
        The dependent views' indices.

    Raises
    ------
    ValueError
        For a name that is not among `names` or an index out of range.
    """
    if isinstance(spec, str):
        if spec == "none":
            return set()
        if spec == "all":
            return set(range(len(names)))
        spec = [spec]
    index = {n: i for i, n in enumerate(names)}
    out: set[int] = set()
    for item in spec:
        if isinstance(item, str) and item in index:
            out.add(index[item])
            continue
        try:
            i = int(item)
        except ValueError:
            shown = ", ".join(repr(n) for n in names[:5]) + (", …" if len(names) > 5 else "")
            raise InputError(f"no view named {item!r} (the views are {shown}; or give a 0-based index)") from None
        if not -len(names) <= i < len(names):
            raise InputError(f"view index {i} is out of range; there are {len(names)} views (0..{len(names) - 1})")
        out.add(i % len(names))
    return out


def _photo_and_mask(image: npt.ArrayLike) -> tuple[F32, BoolArray | None]:
    """A decoded photo → (H, W, 3) float32 RGB and its (H, W) mask (alpha > 0.5) if it has one."""
    p = to_float(image)
    if p.ndim == 2:
        p = np.repeat(p[..., None], 3, axis=2)
    if p.shape[2] == 4:
        return np.ascontiguousarray(p[..., :3]), p[..., 3] > 0.5
    return p[..., :3], None


def evaluate(
    records: Sequence[ViewRecord],
    mesh: str | os.PathLike[str] | Surface,
    holdout: int = 8,
    layers: int | Literal["auto"] = "auto",
    settings: Settings | None = None,
    *,
    heldout: Sequence[ViewRecord] | None = None,
    dependent: DependentSpec = "none",
    kind: Literal["both", "dependent"] = "both",
    mode: Mode = "full",
    out: str | os.PathLike[str] | None = None,
    preview_width: int = 1024,
    progress: ProgressCallback | bool | None = None,
    fit_gain: bool | None = None,
    **overrides: Any,
) -> list[ViewScore]:
    """Build a model from all views but every ``holdout``-th (or from all of them, scored on a
    separate ``heldout`` set), render the held-out views and score them.

    Parameters
    ----------
    records : sequence of ViewRecord
        The capture (:func:`vdtex.io.read_colmap`, :func:`vdtex.io.read_transforms`); photos
        are decoded one at a time.
    mesh : str, PathLike or Surface
        An OBJ file (read with ``layers``) or a surface (its own layers are used).
    holdout : int
        Views with ``index % holdout == 0`` (0, K, 2K, …) are held out (K ≥ 2); unused when
        ``heldout`` is given.
    layers : int or "auto"
        Highest layer L of the surface read from ``mesh``; "auto" (default) from the cameras
        (:func:`vdtex.auto_layers`).
    heldout : sequence of ViewRecord, optional
        A separate held-out set (as ``spot_glossy/heldout``): every record is built from and
        these are scored; a :class:`ViewScore`'s index is then its place in this list.
    settings : Settings, optional
        As for :func:`vdtex.capture_model` (default :meth:`Settings.capture`), with ``overrides``
        (fields of :class:`vdtex.Settings` as keywords).
    dependent : "none", "all" or a collection of names / indices
        Which of the views used for building are view-dependent (:func:`dependent_indices`;
        indices count among all records). They get ``kind`` and ``extreme_points="auto"``.
    kind : {"both", "dependent"}
        What the view-dependent photos are; "both" (default) also feeds them into the
        independent base coat.
    mode : {"full", "independent", "dependent", "coverage"}
        Render mode of the held-out views.
    out : str or PathLike, optional
        Folder for side-by-side PNGs (photo | render | error, :func:`side_by_side`), one
        ``{index:03d}_{name}.png`` per held-out view; none written when omitted.
    preview_width : int
        Each panel of a side-by-side is scaled down to at most this width (the scores use the
        full resolution).
    progress : callable(stage, done, total), True for bars on stderr, or None
    fit_gain : bool, optional
        Fit each held-out photo's exposure as one gain per channel on its render before scoring
        (:func:`exposure_gain`); None (default): where the model corrects its photos' exposure
        (``exposure="auto"``), whose colours are then the median photo's.

    Returns
    -------
    list of ViewScore
        One per held-out view, in order. A pixel counts where the render's alpha > 0.5 and,
        when the photo has a mask (alpha channel), the mask is > 0.5. Outside those pixels
        the render is replaced by the photo before SSIM, so that its windows at the edge of
        the covered region see the same values in both images.

    Raises
    ------
    ValueError
        For a bad ``holdout``, no views left to build from, or a bad ``dependent``.
    vdtex.MemoryLimitError
        When the build would not fit (the message says which setting lowers it).
    """
    from .capture import capture_model

    cb = progress_callback(progress)
    names = [r.name for r in records]
    if heldout is None:
        if holdout < 2:
            raise InputError(f"holdout must be at least 2 (hold out every K-th view), got {holdout}")
        test_idx = held_out(len(records), holdout)
        test_set = set(test_idx)
        train = [i for i in range(len(records)) if i not in test_set]
        tests = [(i, records[i]) for i in test_idx]
    else:
        train = list(range(len(records)))
        tests = list(enumerate(heldout))
        if not tests:
            raise InputError("heldout: the held-out set is empty")
    if not train:
        raise InputError(f"holdout {holdout} leaves no view of {len(records)} to build from")
    dep = dependent_indices(names, dependent)
    model = capture_model(
        [records[i] for i in train],
        mesh,
        layers=layers,
        dependent={j for j, i in enumerate(train) if i in dep},
        settings=settings_of(settings, overrides, base=Settings.capture()),
        kind=kind,
        progress=cb,
    )
    folder = None if out is None else Path(out)
    if folder is not None:
        folder.mkdir(parents=True, exist_ok=True)
    scores = []
    if cb:
        cb("rendering", 0, len(tests))
    for j, (i, rec) in enumerate(tests):
        t0 = time.perf_counter()
        photo, photo_mask = _photo_and_mask(rec.image)
        w, h = rec.camera.size
        render = model.render(rec.camera, mode, size=(w, h))
        covered = render[..., 3] > 0.5
        if photo_mask is not None:
            covered &= photo_mask
        gain = (1.0, 1.0, 1.0)
        if fit_gain or (fit_gain is None and model.settings.exposure == "auto"):
            gain = exposure_gain(photo, render[..., :3], covered)
            render[..., :3] *= np.asarray(gain, np.float32)
        rgb = np.where(covered[..., None], render[..., :3], photo)
        score_psnr = psnr(photo, rgb, covered)
        score_ssim = ssim(photo, rgb, covered)
        if folder is not None:
            panel = side_by_side(photo, render, covered)
            scale = min(1.0, preview_width / w)
            preview = resize(panel, (max(1, round(panel.shape[1] * scale)), max(1, round(panel.shape[0] * scale))))
            save_image(folder / f"{i:03d}_{file_stem(rec.name)}.png", preview)
        scores.append(
            ViewScore(i, rec.name, score_psnr, score_ssim, int(covered.sum()), w * h, time.perf_counter() - t0, gain)
        )
        if cb:
            cb("rendering", j + 1, len(tests))
    if cb:
        cb("done", 1, 1)
    return scores


def exposure_gain(photo: F32, render: F32, covered: BoolArray) -> tuple[float, float, float]:
    """Per channel, the gain s that brings ``render`` closest to ``photo`` over the covered pixels
    (least squares, s = Σ p·r / Σ r², in 1/8..8): the photo's exposure and white balance, which
    a model anchored to its median photo cannot know. 1 where nothing is covered."""
    p, r = photo[covered].astype(np.float64), render[covered].astype(np.float64)
    rr, pr = (r * r).sum(axis=0), (p * r).sum(axis=0)
    s = np.where(rr > 0, np.clip(pr / np.where(rr > 0, rr, 1.0), 0.125, 8.0), 1.0)
    return float(s[0]), float(s[1]), float(s[2])


def file_stem(name: str) -> str:
    """A view name as one file-name component without its extension (``a/b.jpg`` → ``a_b``)."""
    stem = str(Path(name).with_suffix("")) if Path(name).suffix else name
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in stem.replace(os.sep, "_").replace("/", "_"))
