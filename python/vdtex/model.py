"""Models: views blended on the surface into the intermediate data of the report (§5, §6).

Every view's cell colours go into a view-independent colour pyramid (independent views), a
view-dependent pyramid of n×n hemisphere arrays (dependent views, limited by their extreme points
and fade curves), or both (``kind="both"``: a photo of a capture). A view at depth d adds 1 − f of
its colour to layer ⌊d⌋ and f to ⌊d⌋ + 1 (f = d − ⌊d⌋; the report's example sentence inverts this,
its formula does not). Gaps are filled top-down by flood fill (half a layer-0 cell at layer L, one
cell below) and filtering from the finer layer, then bottom-up by upsampling; only cells no view
reached at any layer are unseen.

Beyond the report, for captures (DESIGN.md §4, "Captures"; each an option, :data:`REPORT_RULES`
restores the report's): the independent pyramid is filled and read ``lod_bias`` layers finer than
the depth, each view's cells weighted by its footprint there; a dependent view shows at full
strength from its own camera at any depth; ``extreme_points="auto"`` makes the views' fades a
partition of unity over the directions each cell was seen from.

Storage is sparse: only cells that views, flood fill or filtering reached are stored, and of a
dependent cell only the elements that hold weight (8 bytes each, as f16) plus
``25 + 8·⌈hemisphere²/64⌉`` bytes.
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Callable, Collection, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from enum import IntEnum
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, NamedTuple

import numpy as np
import numpy.typing as npt

from . import _vdtex, distributed
from .arrays import core_array
from .blend import BlendPoint, blend_point
from .camera import MAX_SIZE, Camera
from .distributed import PER_TASK
from .errors import InputError, ViewWarning, integer
from .gpu import ensure_runtime_dir
from .paint import paint_template
from .progress import ProgressCallback, progress_callback
from .settings import Settings, settings_of
from .surface import Surface
from .view import Kind, View, reader

if TYPE_CHECKING:
    from .io import ViewRecord


#: The report's rules throughout, for ``Model(surface, **REPORT_RULES)`` (the fields in which
#: :meth:`Settings.report` differs from the defaults).
REPORT_RULES: dict[str, Any] = Settings.report().changed()

#: The default level-of-detail bias of the independent pyramid (layers); see benches/README.md.
DEFAULT_LOD_BIAS: float = Settings().lod_bias


class Provenance(IntEnum):
    """Where a cell's value came from (``Layer.provenance``)."""

    UNSEEN = 0  #: no view reached the cell at any layer; it holds ``unseen_color``
    VIEW = 1  #: a view saw it
    FLOOD = 2  #: flood fill from neighbouring cells
    FILTERED = 3  #: area-weighted mean of its children at the next finer layer
    UPSAMPLED = 4  #: hat-reconstructed from the next coarser layer


@dataclass(frozen=True, eq=False)
class Layer:
    """One layer of a built model.

    Attributes
    ----------
    k : int
    independent : (num_cells(k), 3) float32
        View-independent colour of every cell (by key), gaps filled.
    weight : (num_cells(k),) float32
        Total view weight behind it (Σ depth share × mask where views saw the cell).
    provenance : (num_cells(k),) uint8
        :class:`Provenance` of every cell.
    dependent_cells : (m,) int64
        Keys of the cells that hold hemisphere arrays.
    dependent : (m, n, n, 4) float32
        Their arrays: ``dependent[c, a, b]`` is RGB + weight of the element centred at
        (s, t) = (−1 + (2a+1)/n, −1 + (2b+1)/n) on the hemisphere disk. The weight is
        min(α, 1) for the views' total weight α there; the RGB is the colour shown: the
        dependent colour where α ≥ 1, else α·dependent + (1 − α)·independent (§6.1).
    dependent_provenance : (m,) uint8
    """

    k: int
    independent: npt.NDArray[np.float32]
    weight: npt.NDArray[np.float32]
    provenance: npt.NDArray[np.uint8]
    dependent_cells: npt.NDArray[np.int64]
    dependent: npt.NDArray[np.float32]
    dependent_provenance: npt.NDArray[np.uint8]


class Model:
    """Views of one surface and the pyramids built from them.

    Parameters
    ----------
    surface : Surface
    settings : Settings, optional
        The build settings (:class:`vdtex.Settings`); default ``Settings()``.
    **overrides
        Fields of :class:`vdtex.Settings` to change, e.g. ``Model(surface, hemisphere=4)``:
        ``hemisphere``, ``supersample``, ``unseen_color``, ``texels_per_cell``, ``lod_bias``,
        ``dependent_strength``, ``weighting``, ``dependent_layers``, ``memory_limit``,
        ``partition``. Each is checked (type and range) here.

    Attributes
    ----------
    surface : Surface
    settings : Settings
        As given (``Model.load``: as saved).
    """

    def __init__(self, surface: Surface, settings: Settings | None = None, **overrides: Any) -> None:
        s = settings_of(settings, overrides)
        self.surface = surface
        self._inner = _vdtex.Model(surface._inner, s._core())
        self._settings = s
        self._blend_points: list[BlendPoint] = []
        self._blend_falloff: tuple[float | None, float | None] = (None, None)
        self._views: dict[int, View] = {}
        # The photo of each view added by add_records: a build on a cluster reads it there.
        self._records: dict[int, ViewRecord] = {}
        #: Of the last build on a cluster, per pass, the bytes sent to the workers and received
        #: back (:mod:`vdtex.distributed`; of "sums totals": the groups' sums the workers add in
        #: their trees, and the totals the client receives); empty otherwise.
        self.last_transfer: dict[str, tuple[int, int]] = {}
        self._extremes: dict[int, Literal["auto", "nearest"] | npt.NDArray[np.float64] | None] = {}
        self._ids: dict[int, int] = {}  # (Model.load sets this state without __init__: keep it in step)

    @property
    def settings(self) -> Settings:
        """The build settings (:class:`vdtex.Settings`)."""
        return self._settings

    def add_view(
        self,
        image: npt.ArrayLike,
        camera: Camera,
        *,
        kind: Kind = "independent",
        mask: npt.ArrayLike | None = None,
        extreme_points: Literal["auto", "nearest"] | npt.ArrayLike | None = None,
        fade: Literal["linear", "smoothstep"] | npt.ArrayLike = "smoothstep",
        keep_raster: bool = True,
    ) -> View:
        """Rasterise and add a view.

        Parameters
        ----------
        image : (H, W, 3|4) uint8, uint16 or float32
        camera : Camera
        kind : {"independent", "dependent", "both"}
            "both": a photo of a capture, a dependent view that also feeds the independent base
            coat.
        mask : (H, W), optional
        extreme_points : None, "auto", "nearest" or (k, 3) float, dependent views only
            Camera positions (k ≥ 3, in order around the view's own) bounding where the view is
            valid, with ``fade``. "auto": per cell, the fades of all "auto" views that see it are
            a partition of unity over their directions (the model's ``partition`` rule, fading
            out one view spacing beyond them; one view alone covers the hemisphere). "nearest": 8
            points at the angle of the nearest other dependent view (the rule before "auto"
            became a partition). None: the whole visible hemisphere with fade 1.
        fade : "linear", "smoothstep" or (m, 2) float control points from (0, 0) to (1, 1)
            How the view's weight falls from its own direction (1) to its polygon's edge (0)
            (explicit and "nearest" extreme points; "auto" fades are linear).
        keep_raster : bool
            True (default, for painting): the view keeps its id pixels (8 bytes each, four per
            image pixel at supersample 2) for the fastest repaint in place. False: its
            contributions are made now and it keeps only its image; each build rasterises it
            again (DESIGN.md §3, "Streaming photos"). :meth:`add_records` keeps not even the
            image.

        Returns
        -------
        View
            Setting its ``image`` later (painting) updates this model at the next build.
        """
        return self._add_view(image, camera, kind, mask, extreme_points, fade, keep_raster, None)

    def _add_view(
        self,
        image: npt.ArrayLike,
        camera: Camera,
        kind: Kind,
        mask: npt.ArrayLike | None,
        extreme_points: Literal["auto", "nearest"] | npt.ArrayLike | None,
        fade: Literal["linear", "smoothstep"] | npt.ArrayLike,
        keep_raster: bool,
        source: tuple[Callable[[], np.ndarray], str] | None,
        photo: bool = False,
    ) -> View:
        """:meth:`add_view`; a released view's image comes back from ``source`` (a reader of
        the array the view was made from, and the name errors give), else it is kept. A ``photo``
        (:meth:`add_records`) is never repainted in place, whether or not it keeps its raster."""
        self._check_editable()
        if not isinstance(keep_raster, (bool, np.bool_)):
            raise InputError(f"keep_raster must be True or False, got {keep_raster!r}")
        shape = np.shape(image)
        if len(shape) == 3 and shape[0] > 0 and shape[1] > 0:
            # The id-pixel cache and the kept image, refused before rasterising if too large.
            itemsize = 1 if np.asarray(image).dtype == np.uint8 else 4
            self._inner.check_view_memory(int(shape[1]), int(shape[0]), 4 * itemsize)
        if extreme_points is not None and not isinstance(extreme_points, str):
            extreme_points = core_array(extreme_points, np.float64)
        if not isinstance(fade, str):
            fade = core_array(fade, np.float32)
        view = View(self.surface, image, camera, kind=kind, mask=mask, supersample=int(self._settings.supersample))
        if view.num_samples == 0:
            pos = ", ".join(f"{x + 0.0:.4g}" for x in camera.position)  # + 0.0: no "-0"
            warnings.warn(
                f"the camera at ({pos}) sees none of the surface: this view adds nothing to the model",
                ViewWarning,
                stacklevel=2,
            )
        read, name = source if source is not None else (None, None)
        vid = self._inner.add_view(view._inner, extreme_points, fade, bool(keep_raster), read, name, photo)
        self._views[vid] = view
        self._extremes[vid] = extreme_points  # type: ignore[assignment]
        self._ids[id(view)] = vid
        return view

    def add_records(
        self,
        records: Sequence[ViewRecord],
        *,
        dependent: Collection[int] | Literal["all", "none"] = (),
        kind: Literal["both", "dependent"] = "both",
        progress: ProgressCallback | bool | None = None,
        keep_raster: bool = False,
        client: Any = None,
    ) -> list[View]:
        """Add calibrated photos (from :func:`vdtex.io.read_colmap` or :func:`vdtex.io.read_transforms`),
        decoding the next image while this one is rasterised (two at most in memory).

        Parameters
        ----------
        records : sequence of ViewRecord
        dependent : collection of int, "all" or "none"
            Indices into ``records`` of the photos that are view-dependent (``kind``, with
            ``extreme_points="auto"``); the others are independent views.
        kind : {"both", "dependent"}
            What the view-dependent photos are: "both" (default) also feeds them into the
            independent base coat.
        progress : callable(stage, done, total), True for a bar on stderr, or None
            See :mod:`vdtex.progress`.
        keep_raster : bool
            False (default): a photo keeps neither its id pixels nor its image once added; each
            build decodes it from its file again and rasterises it again, one photo at a time
            (the next decoded beside), so memory does not grow with the photos' pixels
            (DESIGN.md §3, "Streaming photos"). The files must stay as they were: a changed one
            fails the build, naming it. True: every photo keeps its raster, as
            :meth:`add_view` does: builds are faster, the model is the same (photos are never
            repainted in place either way).
        client : distributed.Client, optional
            Rasterise the photos on a Dask cluster's workers, which read them from the records'
            paths (:mod:`vdtex.distributed`); the model keeps each as a released view (not with
            ``keep_raster``).

        Returns
        -------
        list of View
            In the order of ``records``.
        """
        if isinstance(dependent, str):
            if dependent not in ("all", "none"):
                raise InputError(f'dependent must be "all", "none" or a collection of indices, got {dependent!r}')
            dependent = range(len(records)) if dependent == "all" else ()
        if kind not in ("both", "dependent"):
            raise InputError(f'kind must be "both" or "dependent", got {kind!r}')
        dependent = set(dependent)
        progress = progress_callback(progress)
        kinds: list[Kind] = [kind if i in dependent else "independent" for i in range(len(records))]
        if client is not None:
            return self._add_remote(records, kinds, progress, keep_raster, client)
        views = []
        if progress:
            progress("adding views", 0, len(records))
        # The next photo is decoded on a second thread while this one is rasterised (both
        # release the GIL): at most two decoded photos are held at a time.
        with ThreadPoolExecutor(max_workers=1, thread_name_prefix="vdtex-decode") as decoder:
            pending = decoder.submit(lambda r: r.image, records[0]) if records else None
            for i, rec in enumerate(records):
                assert pending is not None
                image = pending.result()
                pending = decoder.submit(lambda r: r.image, records[i + 1]) if i + 1 < len(records) else None
                source = None if keep_raster else (reader(rec), str(rec.image_path))
                extremes = "auto" if i in dependent else None
                v = self._add_view(image, rec.camera, kinds[i], None, extremes, "smoothstep", keep_raster, source, True)
                self._records[self._ids[id(v)]] = rec
                views.append(v)
                del image
                if progress:
                    progress("adding views", i + 1, len(records))
        return views

    def _add_remote(
        self,
        records: Sequence[ViewRecord],
        kinds: list[Kind],
        progress: ProgressCallback | None,
        keep_raster: bool,
        client: Any,
    ) -> list[View]:
        """:meth:`add_records` on a cluster: the photos rasterised there, kept here as summaries."""
        self._check_editable()
        if keep_raster:
            raise InputError("keep_raster=True keeps the photos' rasters here; with a client they stay on the workers")
        supersample = int(self._settings.supersample)
        summaries = distributed.summaries(client, self.surface, records, kinds, supersample, progress)
        views = []
        for rec, kind, summary in zip(records, kinds, summaries):
            view = View._from_summary(self.surface, rec.camera, kind, supersample, summary, rec)
            extremes = None if kind == "independent" else "auto"
            vid = self._inner.add_view(view._inner, extremes, "smoothstep", False, None, None, True)
            self._views[vid] = view
            self._extremes[vid] = extremes  # type: ignore[assignment]
            self._ids[id(view)] = vid
            self._records[vid] = rec
            views.append(view)
        return views

    def remove_view(self, view: View) -> None:
        """Remove a view added with :meth:`add_view`."""
        self._check_editable()
        vid = self._ids.pop(id(view), None)
        if vid is None:
            raise InputError(f"{view!r} is not a view of this model")
        self._inner.remove_view(vid)
        del self._views[vid]
        self._records.pop(vid, None)
        self._extremes.pop(vid, None)

    def extreme_points(self, view: View) -> Literal["auto", "nearest"] | npt.NDArray[np.float64] | None:
        """The extreme points ``view`` was added with: None, ``"auto"``, ``"nearest"`` or (k, 3)
        float64 positions."""
        vid = self._ids.get(id(view))
        if vid is None:
            raise InputError(f"{view!r} is not a view of this model")
        e = self._extremes[vid]
        return e if e is None or isinstance(e, str) else e.copy()

    def paint_template(
        self,
        camera: Camera,
        style: Literal["shaded", "current"] = "shaded",
        size: tuple[int, int] | None = None,
    ) -> npt.NDArray[np.float32]:
        """The (h, w, 4) float32 image to paint a view from ``camera`` over (DESIGN.md §6).

        "shaded": the object plain shaded in light grey, lit from the camera, alpha = coverage;
        "current": ``self.render(camera, "full")``. See :func:`vdtex.paint.paint_template`.
        """
        return paint_template(self, camera, style, size)

    @property
    def views(self) -> list[View]:
        """The views, in the order they were added."""
        return list(self._views.values())

    def build(
        self, progress: ProgressCallback | bool | None = None, *, client: Any = None, per_task: int = PER_TASK
    ) -> Model:
        """Build or update the pyramids (only views that changed are redone).

        Re-imaging independent views (the same cameras and masks, new colours) updates the built
        pyramids in place: tens of milliseconds for a megapixel view. Adding or removing a view,
        re-imaging a dependent one, or a painting whose alpha goes to or from zero somewhere
        rebuilds from the views' kept contributions (no view is rasterised again). With nothing
        changed it returns at once.

        Parameters
        ----------
        progress : callable(stage, done, total), True for a bar on stderr, or None
            See :mod:`vdtex.progress`.
        client : distributed.Client, optional
            Run the passes over the photos on a Dask cluster (:mod:`vdtex.distributed`): every
            view must be a photo added by :meth:`add_records` without its raster, whose file
            the workers can read.
        per_task : int
            With ``client``, photos a task takes. The model depends on it (the order its sums
            are added in), not on the number of workers.
        """
        callback = progress_callback(progress)
        if client is None or not self._views:
            self._inner.build(callback)
            return self
        distributed.check_client(client)
        per_task = integer(per_task, "per_task", 1, 1 << 20)
        missing = [i for i, vid in enumerate(self._views) if vid not in self._records]
        if missing:
            raise InputError(
                f"view {missing[0]} was not added by add_records: a build on a cluster reads every photo from its file"
            )
        records = [self._records[vid] for vid in self._views]
        workers = distributed.Workers(client, self.surface, records, callback, per_task)
        self._inner.build(callback, workers, per_task)
        self.last_transfer = dict(workers.sent)
        return self

    @property
    def is_built(self) -> bool:
        """Whether the last build reflects every view and image."""
        return self._inner.is_built()

    def layer(self, k: int) -> Layer:
        """Layer k of the built model (materialised: dense arrays over all num_cells(k) cells)."""
        k = integer(k, "k (layer)", 0, self.surface.layers)
        rgb, weight, prov = self._inner.layer(k)
        keys, dep, dprov = self._inner.dependent(k)
        return Layer(k, rgb, weight, prov, keys, dep, dprov)

    def provenance_counts(self, k: int) -> dict[str, int]:
        """Cells of layer k by provenance, without materialising the layer."""
        counts = self._inner.provenance_counts(integer(k, "k (layer)", 0, self.surface.layers))
        return {p.name.lower(): int(counts[p.value]) for p in Provenance}

    @property
    def nbytes(self) -> int:
        """Bytes of stored intermediate data."""
        return self._inner.nbytes()

    def memory_estimate(self) -> dict[str, int]:
        """What the last full build was estimated to hold at its peak, in bytes, by item (the
        views' caches and cell lists, the independent sums and layers, the hemisphere arrays);
        builds that would exceed the memory available or ``memory_limit`` are refused with it."""
        return dict(self._inner.memory_estimate())

    @property
    def hemisphere(self) -> int:
        """n of the n×n hemisphere arrays in use: ``settings.hemisphere``, or what "auto" picks
        from the views (a loaded model: what its build picked)."""
        return self._inner.hemisphere()

    @property
    def layers_note(self) -> str | None:
        """Why the surface has its layers, when a workflow chose them (:func:`vdtex.auto_layers`);
        kept in model files and shown by ``vdtex info``."""
        return self._inner.layers_note()

    @layers_note.setter
    def layers_note(self, note: str | None) -> None:
        self._inner.set_layers_note(None if note is None else str(note))

    @property
    def resident_bytes(self) -> int:
        """Bytes the views (id-pixel caches, images), their cached contributions and the built
        pyramids hold now."""
        return self._inner.resident_bytes()

    # ----- render time -------------------------------------------------------------------------

    @property
    def atlas_size(self) -> int:
        """Side A of the square texture atlas, in texels."""
        return int(self._inner.atlas_info()[0])

    @property
    def texels_per_cell(self) -> int:
        """Side T of each layer-0 cell's tile (without its 1-texel border)."""
        return int(self._inner.atlas_info()[1])

    @property
    def blend_points(self) -> list[BlendPoint]:
        """The blend points (Appendix A); set a list of ``(position, direction, value)``."""
        return list(self._blend_points)

    @blend_points.setter
    def blend_points(self, points: Sequence[tuple[npt.ArrayLike, npt.ArrayLike, float]]) -> None:
        self._set_blend([blend_point(p) for p in points], self._blend_falloff)

    def add_blend_point(self, position: npt.ArrayLike, direction: npt.ArrayLike, value: float) -> None:
        """Add a blend point: at a camera at ``position`` looking along ``direction``, show
        ``value`` (0–1) of the view-independent colour and the rest of the dependent one."""
        self._set_blend([*self._blend_points, blend_point((position, direction, value))], self._blend_falloff)

    @property
    def blend_falloff(self) -> tuple[float, float]:
        """(c_v, c_p) in use: the direction cosine and the distance at which a blend point's
        influence ends. Set ``(c_v, c_p)`` with None for either default (DESIGN.md §5)."""
        c_v, c_p = self._inner.blend_falloff()
        return float(c_v), float(c_p)

    @blend_falloff.setter
    def blend_falloff(self, value: tuple[float | None, float | None]) -> None:
        c_v, c_p = value
        self._set_blend(self._blend_points, (c_v, c_p))

    def _set_blend(self, points: list[BlendPoint], falloff: tuple[float | None, float | None]) -> None:
        c_v, c_p = (None if x is None else float(x) for x in falloff)
        self._inner.set_blend([(p.position, p.direction, p.value) for p in points], c_v, c_p)
        self._blend_points, self._blend_falloff = points, (c_v, c_p)

    def coverage_colors(self) -> dict[View, tuple[float, float, float]]:
        """The colour each independent view has in ``mode="coverage"`` images."""
        return {self._views[vid]: tuple(c) for vid, c in self._inner.coverage_colors()}  # type: ignore[misc]

    def camera_depth(self, camera: Camera, vertices: npt.ArrayLike | None = None) -> float:
        """The depth d of a render camera: layers ⌊d⌋ and ⌊d⌋ + 1 are blended for it."""
        return float(self._inner.camera_depth(camera._inner, _vertices(vertices)))

    def texture(
        self,
        camera: Camera,
        mode: Mode = "full",
        vertices: npt.ArrayLike | None = None,
        *,
        threads: int | None = None,
        out: npt.NDArray[np.float32] | None = None,
    ) -> npt.NDArray[np.float32]:
        """Refill the texture atlas for a camera (builds first if views changed).

        Parameters
        ----------
        camera : Camera
        mode : {"full", "independent", "dependent", "coverage"}
            "full" mixes B·independent + (1 − B)·dependent with B from the blend points
            (B = 0, all dependent, without them); "coverage" shows each independent view in
            its own colour (:meth:`coverage_colors`), mixed by its contribution.
        vertices : (num_input_vertices, 3) float, optional
            Moved input vertices (same topology): the texels' points and frames follow.
        threads : int, optional
            Thread count; default ``VDTEX_NUM_THREADS`` or all cores.
        out : (A, A, 4) float32 array, optional
            Written in place and returned: an animation loop that refills one atlas per frame
            skips allocating (and the system zeroing) a fresh one, which at 4 M texels is a third
            of the update. Must be C-contiguous and writable.

        Returns
        -------
        (A, A, 4) float32
            RGBA atlas, row 0 at the top; alpha 0 on texels no tile uses.
        """
        self._ensure_built()
        if out is not None:
            _check_out(out, self.atlas_size)
        rgba, _, _ = self._inner.texture(camera._inner, _mode(mode), _vertices(vertices), _threads(threads), out)
        return rgba

    def render(
        self,
        camera: Camera,
        mode: Mode = "full",
        vertices: npt.ArrayLike | None = None,
        size: tuple[int, int] | None = None,
        *,
        threads: int | None = None,
    ) -> npt.NDArray[np.float32]:
        """Render the textured surface from a camera (GPU, depth-tested, bilinear).

        Parameters
        ----------
        camera, mode, vertices, threads
            As for :meth:`texture`.
        size : (width, height), optional
            Output size; default the camera's (the camera is scaled to it otherwise).

        Returns
        -------
        (h, w, 4) float32
            RGBA, transparent (alpha 0) where the surface is not.
        """
        self._ensure_built()
        ensure_runtime_dir()  # the GPU may not have been used yet (a loaded model)
        return self._inner.render(camera._inner, _mode(mode), _vertices(vertices), _size(size), _threads(threads))

    def refill_texture(
        self,
        camera: Camera,
        mode: Mode = "full",
        vertices: npt.ArrayLike | None = None,
        *,
        threads: int | None = None,
    ) -> float:
        """Refill the texture for ``camera`` and keep it on the GPU for :meth:`draw`.

        :meth:`render` is ``refill_texture`` then ``draw``, and costs mostly the refill; an
        interactive viewer refills at its own pace (on another thread: the two share the model)
        and draws every frame of a moving camera with the last texture.

        Returns
        -------
        float
            The camera depth (:meth:`camera_depth`) the texture was refilled for.
        """
        self._ensure_built()
        ensure_runtime_dir()
        depth, _ = self._inner.refill(camera._inner, _mode(mode), _vertices(vertices), _threads(threads))
        return float(depth)

    def prepare(self, mode: Mode = "full", *, threads: int | None = None) -> None:
        """Do now what the first texture at each depth would: resolve the pyramid at the atlas's
        texels on every layer (for ``mode="coverage"`` the coverage pyramid, else the model's).

        A texture needs the two layers its camera's depth picks, and the first one for a layer
        resolves it (1.5–3 s for a 135,000-cell model on 2 cores): an interactive dolly or an
        animation that zooms would stall at each new layer. It holds every layer's values at
        once: about 1.8 GiB for the 135,000-cell DTU model (peak RSS 2.0 GiB, 9 s here).
        """
        self._ensure_built()
        self._inner.prepare(_mode(mode), _threads(threads))

    def draw(
        self,
        camera: Camera,
        vertices: npt.ArrayLike | None = None,
        size: tuple[int, int] | None = None,
    ) -> npt.NDArray[np.float32]:
        """Draw the surface from ``camera`` with the texture last refilled — by :meth:`render`
        or :meth:`refill_texture`, for whichever camera and mode — without refilling it.

        ``render(camera, mode)`` equals ``refill_texture(camera, mode)`` then ``draw(camera)``.
        Parameters and result as for :meth:`render`.

        Raises
        ------
        vdtex.InputError
            Before any texture was refilled.
        """
        self._ensure_built()
        ensure_runtime_dir()
        return self._inner.draw(camera._inner, _vertices(vertices), _size(size))

    def export_obj(
        self,
        folder: str | os.PathLike[str],
        camera: Camera,
        mode: Mode = "full",
        vertices: npt.ArrayLike | None = None,
        *,
        name: str = "model",
    ) -> list[Path]:
        """Write ``{name}.obj``, ``{name}.mtl`` and ``{name}.png`` (the atlas for ``camera``)
        into ``folder`` (created if missing), atomically. Opens in Blender, MeshLab, trimesh.

        Returns
        -------
        list of pathlib.Path
            The OBJ, MTL and PNG written.
        """
        self._ensure_built()
        paths = self._inner.export_obj(os.fspath(folder), name, camera._inner, _mode(mode), _vertices(vertices))
        return [Path(p) for p in paths]

    def export_glb(
        self,
        path: str | os.PathLike[str],
        camera: Camera,
        mode: Mode = "full",
        vertices: npt.ArrayLike | None = None,
    ) -> Path:
        """Write a binary glTF 2.0 file with the atlas for ``camera`` embedded as PNG."""
        self._ensure_built()
        self._inner.export_glb(os.fspath(path), camera._inner, _mode(mode), _vertices(vertices))
        return Path(path)

    # ----- files -------------------------------------------------------------------------------

    def save(self, path: str | os.PathLike[str], *, names: Sequence[str | None] | None = None) -> Path:
        """Write the model to a ``.vdt`` file (builds first if views changed).

        The file holds everything rendering needs — the surface, settings, pyramids, coverage
        pyramid, blend points — and a summary of each view (:attr:`saved_views`), not the images.
        It is versioned and checksummed, and written atomically: a failed save leaves no file
        behind and an existing file is replaced whole.

        Parameters
        ----------
        path : str or os.PathLike
        names : sequence of str or None, optional
            A name (image file, label) per view, in :attr:`views` order, kept in the summaries.

        Returns
        -------
        pathlib.Path
            ``path``.

        Raises
        ------
        FileNotFoundError
            If the folder does not exist.
        """
        self._ensure_built()
        labels = None if names is None else [None if n is None else str(n) for n in names]
        _vdtex.save_model(self._inner, os.fspath(path), labels)
        return Path(path)

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> Model:
        """Read a model written by :meth:`save`.

        The model renders, textures and exports exactly like the one saved, without the source
        images. It is render-only: it has no :attr:`views` (see :attr:`saved_views`), ``build``
        does nothing, ``add_view`` and ``remove_view`` raise ``ValueError``.

        Raises
        ------
        FileNotFoundError
            If the file does not exist.
        FormatError
            If the file is not a vdtex model, is truncated or corrupt, or has another format
            version; the message says which.
        """
        p = Path(path)
        inner, surface_inner = _vdtex.load_model(os.fspath(p))
        info: dict[str, Any] = _vdtex.saved_info(inner)
        surface = Surface.__new__(Surface)
        surface._inner = surface_inner
        surface.source = os.fspath(p)
        m = cls.__new__(cls)
        m.surface = surface
        m._inner = inner
        m._blend_points = [BlendPoint(tuple(q), tuple(d), float(v)) for q, d, v in info["blend_points"]]
        m._blend_falloff = (info["c_v"], info["c_p"])
        m._views, m._extremes, m._ids, m._records = {}, {}, {}, {}
        m.last_transfer = {}
        m._settings = Settings(**info["settings"])
        m._source = p
        m._saved_views = tuple(_saved_view(v) for v in info["views"])
        return m

    _source: Path | None = None
    _saved_views: tuple[SavedView, ...] = ()

    @property
    def source(self) -> Path | None:
        """The ``.vdt`` file this model was loaded from; None for a model built from views."""
        return self._source

    @property
    def saved_views(self) -> list[SavedView]:
        """What a ``.vdt`` file keeps of each view (kind, camera, depth, name): for a loaded model
        the views it was built from, otherwise the current :attr:`views` (without names)."""
        if self._source is not None:
            return list(self._saved_views)
        return [_saved_view(v) for v in _vdtex.saved_info(self._inner)["views"]]

    def _check_editable(self) -> None:
        if self._source is not None:
            raise InputError(f"a model loaded from {self._source} has no source views; build a new model to add views")

    def _ensure_built(self) -> None:
        if not self._inner.is_built():
            self.build()

    def __repr__(self) -> str:
        kinds = [v.kind for v in (self._saved_views if self._source else self._views.values())]
        state = "built" if self._inner.is_built() else "not built"
        if self._source is not None:
            state = f"loaded from {self._source}"
        return (
            f"Model({self.surface.num_base_cells} base cells, layers 0..{self.surface.layers}, "
            f"{kinds.count('independent')} independent + {kinds.count('dependent')} dependent views, {state})"
        )


Mode = Literal["full", "independent", "dependent", "coverage"]
_MODES = ("full", "independent", "dependent", "coverage")


class SavedView(NamedTuple):
    """What a ``.vdt`` file keeps of a view (:attr:`Model.saved_views`)."""

    kind: Kind
    camera: Camera
    depth: float
    name: str | None
    #: Its colour in ``mode="coverage"`` images (independent views), else None.
    coverage_color: tuple[float, float, float] | None
    #: (k, 3) float64 extreme points the build used (a dependent view given points or
    #: ``"nearest"``), else None; also None in files written before format version 3.
    extreme_points: npt.NDArray[np.float64] | None = None
    #: The per-channel gain its colours were read with: its exposure and white balance corrected
    #: (``exposure="auto"``); (1, 1, 1) otherwise and in files before format version 4.
    gain: tuple[float, float, float] = (1.0, 1.0, 1.0)
    #: The share of the pixels it sees that counted less as outliers, an occluder in front of
    #: the object (``outliers="reject"``); 0 otherwise and in files before format version 5.
    distrusted: float = 0.0


def _saved_view(v: dict[str, Any]) -> SavedView:
    c = v["coverage_color"]
    colour = None if c is None else (float(c[0]), float(c[1]), float(c[2]))
    e = np.asarray(v["extreme"], np.float64).reshape(-1, 3)
    gain = (float(v["gain"][0]), float(v["gain"][1]), float(v["gain"][2]))
    camera = Camera._wrap(v["camera"])
    extreme = e if len(e) else None
    return SavedView(v["kind"], camera, float(v["depth"]), v["name"], colour, extreme, gain, float(v["distrusted"]))


def _size(size: tuple[int, int] | None) -> tuple[int, int] | None:
    if size is None:
        return None
    if len(size) != 2:
        raise InputError(f"size must be (width, height), got {size!r}")
    return (integer(size[0], "size (width)", 1, MAX_SIZE), integer(size[1], "size (height)", 1, MAX_SIZE))


def _threads(threads: int | None) -> int | None:
    """The thread count for the core: None (its default) or 1..=4096 (a pool per count is kept)."""
    return None if threads is None else integer(threads, "threads", 1, 4096)


def _mode(mode: str) -> str:
    if mode not in _MODES:
        raise InputError(f"mode must be one of {', '.join(map(repr, _MODES))}, got {mode!r}")
    return mode


def _check_out(out: object, size: int) -> None:
    """A clear error for an ``out=`` atlas buffer that cannot take the texture."""
    want = f"a writable C-contiguous ({size}, {size}, 4) float32 array"
    if not isinstance(out, np.ndarray):
        raise InputError(f"out: expected {want}, got {type(out).__name__}")
    if out.dtype != np.float32 or out.shape != (size, size, 4):
        raise InputError(f"out: expected {want}, got {out.dtype} with shape {out.shape}")
    if not out.flags.c_contiguous or not out.flags.writeable:
        raise InputError(f"out: expected {want}, got one that is not C-contiguous or not writable")


def _vertices(vertices: npt.ArrayLike | None) -> npt.NDArray[np.float32] | None:
    if vertices is None:
        return None
    try:
        v = core_array(vertices, np.float32)
    except (TypeError, ValueError) as e:
        raise InputError(f"vertices must be an array of numbers of shape (num_input_vertices, 3) ({e})") from None
    if v.ndim != 2 or v.shape[1] != 3:
        raise InputError(f"vertices must have shape (num_input_vertices, 3), got {v.shape}")
    return v


__all__ = ["DEFAULT_LOD_BIAS", "REPORT_RULES", "BlendPoint", "Layer", "Mode", "Model", "Provenance", "SavedView"]
