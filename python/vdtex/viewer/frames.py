"""The viewer's frames: a request's camera, the render or draw for it, and the encoded image.

A frame at rest is ``Model.render`` of the page's camera, exactly (PNG). While the mouse drags,
a frame is ``Model.draw`` of the last texture at a reduced size (JPEG): drawing costs a fraction
of refilling the texture, which a thread refills for the newest camera at its own pace, on one
core, while the other draws. A request older than the newest one from its page is dropped
without rendering (HTTP 204): frames are never queued behind a moving camera.
"""

from __future__ import annotations

import io
import math
import threading
import time
from dataclasses import dataclass
from typing import NamedTuple, cast
from urllib.parse import parse_qs

import numpy as np

from ..camera import Camera
from ..errors import InputError, VdtexError
from ..image import to_uint8_rgb
from ..model import Mode, Model

MODES = ("full", "independent", "dependent", "coverage")
#: What uncovered pixels show: the page's own background.
BACKGROUND = (0.118, 0.125, 0.141)
MAX_SIDE = 4096
#: The share of one core that refilling the texture during a drag may take.
REFILL_SHARE = 0.3


class Request(NamedTuple):
    """One ``/frame`` request: the page's camera at the canvas size, and how to render it."""

    client: str
    seq: int
    camera: Camera
    mode: str
    #: None at rest; the fraction of the canvas's size a drag frame is drawn at.
    drag_scale: float | None


@dataclass
class Frame:
    body: bytes
    content_type: str
    headers: dict[str, str]


def parse(query: str) -> Request:
    """The request in a ``/frame`` query string; InputError naming the parameter otherwise.

    Parameters: ``client`` (the page's id), ``seq`` (its frame counter), ``w`` and ``h`` (canvas
    pixels), ``f`` (focal length in pixels; square pixels, principal point at the centre),
    ``eye`` (3 numbers), ``rot`` (9 numbers, world → camera rows), ``mode``, and ``scale``
    (0 < scale ≤ 1) for a drag frame.
    """
    try:
        q = parse_qs(query, keep_blank_values=True, max_num_fields=16, strict_parsing=False)
    except ValueError:
        raise InputError("too many parameters (at most 16 fields)") from None

    def one(name: str) -> str:
        v = q.get(name)
        if not v:
            raise InputError(f"missing parameter {name!r}")
        if len(v) > 1:
            raise InputError(f"parameter {name!r} given {len(v)} times")
        return v[0]

    def numbers(name: str, n: int) -> list[float]:
        parts = one(name).split(",")
        try:
            out = [float(x) for x in parts]
        except ValueError:
            raise InputError(f"parameter {name!r} must be {n} comma-separated numbers") from None
        if len(out) != n or not all(math.isfinite(x) for x in out):
            raise InputError(f"parameter {name!r} must be {n} finite comma-separated numbers, got {len(out)}")
        return out

    def integer(name: str, lo: int, hi: int) -> int:
        s = one(name)
        if not s.isdigit() or not lo <= int(s) <= hi:
            raise InputError(f"parameter {name!r} must be an integer in {lo}..={hi}, got {s[:20]!r}")
        return int(s)

    client = one("client")
    if not (0 < len(client) <= 32 and client.isalnum()):
        raise InputError("parameter 'client' must be 1 to 32 letters or digits")
    seq = integer("seq", 0, 2**53)
    w, h = integer("w", 1, MAX_SIDE), integer("h", 1, MAX_SIDE)
    (f,) = numbers("f", 1)
    if not f > 0:
        raise InputError(f"parameter 'f' must be positive, got {f}")
    eye = np.array(numbers("eye", 3))
    rot = np.array(numbers("rot", 9)).reshape(3, 3)
    mode = one("mode")
    if mode not in MODES:
        raise InputError(f"parameter 'mode' must be one of {', '.join(MODES)}, got {mode[:20]!r}")
    scale = None
    if "scale" in q:
        (scale,) = numbers("scale", 1)
        if not 0 < scale <= 1:
            raise InputError(f"parameter 'scale' must be in (0, 1], got {scale}")
    k = np.array([[f, 0.0, 0.5 * w], [0.0, f, 0.5 * h], [0.0, 0.0, 1.0]])
    try:
        camera = Camera(k, rot, -rot @ eye, size=(w, h))
    except VdtexError as e:
        raise InputError(f"parameters 'f', 'eye', 'rot': {e}") from None
    return Request(client, seq, camera, mode, scale)


class Frames:
    """Renders the frames of one model for any number of pages, one frame at a time."""

    def __init__(self, model: Model, *, background: tuple[float, float, float] = BACKGROUND) -> None:
        self.model = model
        self.background = background
        self._render = threading.Lock()  # one frame at a time: the GPU serialises them anyway
        self._state = threading.Condition()
        self._newest: dict[str, int] = {}
        self._wanted: tuple[Camera, str] | None = None  # the texture a drag wants refilled
        # Pyramids whose layers are resolved (or under way): "full" after the first frame, the
        # coverage pyramid once a page first shows it.
        self._prepared: set[str] = set()
        self._to_prepare: list[str] = ["full"]
        self._textured = False
        self._closed = False
        self.refill_error: BaseException | None = None
        #: Textures refilled for drag frames so far.
        self.refills = 0
        #: Set once every layer is resolved (after the first frame) and refills begin.
        self.prepared = threading.Event()
        self._refiller = threading.Thread(target=self._refills, name="vdtex viewer refills", daemon=True)
        self._refiller.start()

    def frame(self, r: Request) -> Frame | None:
        """The encoded frame for ``r``, or None where a newer request from its page came first."""
        arrived = time.perf_counter()
        with self._state:
            if len(self._newest) > 1024 and r.client not in self._newest:
                self._newest.clear()  # pages that went away
            self._newest[r.client] = max(self._newest.get(r.client, -1), r.seq)
        with self._render:
            with self._state:
                if r.seq < self._newest[r.client]:
                    return None
            failed, self.refill_error = self.refill_error, None
            if failed is not None:
                raise failed
            start = time.perf_counter()
            if r.drag_scale is not None and self._textured:
                w, h = r.camera.size
                size = (max(1, round(w * r.drag_scale)), max(1, round(h * r.drag_scale)))
                image = self.model.draw(r.camera, size=size)
                with self._state:
                    self._wanted = (r.camera, r.mode)
                    self._state.notify_all()
                exact = False
            else:
                with self._state:
                    self._wanted = None  # the mouse stopped: no refill for an older camera now
                image = self.model.render(r.camera, cast(Mode, r.mode))
                exact = True
                pyramid = "coverage" if r.mode == "coverage" else "full"
                with self._state:
                    self._textured = True
                    if pyramid not in self._prepared and pyramid not in self._to_prepare:
                        self._to_prepare.append(pyramid)
                    self._state.notify_all()
            ms = 1e3 * (time.perf_counter() - start)
            depth = self.model.camera_depth(r.camera)
        rgb = to_uint8_rgb(image, self.background)
        body, kind = _encode(rgb, lossless=exact)
        top = self.model.surface.layers
        lower = min(math.floor(depth), top)
        headers = {
            "X-Vdtex-Seq": str(r.seq),
            "X-Vdtex-Depth": f"{depth:.4f}",
            "X-Vdtex-Layers": f"{lower},{min(lower + 1, top)}",
            "X-Vdtex-Render-Ms": f"{ms:.1f}",
            "X-Vdtex-Exact": "1" if exact else "0",
            "X-Vdtex-Size": f"{rgb.shape[1]}x{rgb.shape[0]}",
            "X-Vdtex-Server-Ms": f"{1e3 * (time.perf_counter() - arrived):.1f}",
            "X-Vdtex-Refills": str(self.refills),
        }
        return Frame(body, kind, headers)

    def _refills(self) -> None:
        """After the first frame, resolve every layer (a dolly then never stalls at a new one),
        and the coverage pyramid's once it is shown; refill the texture for the newest drag camera
        whenever it moved on; all on one thread."""
        with self._state:
            self._state.wait_for(lambda: self._textured or self._closed, timeout=30)
        while True:
            with self._state:
                self._state.wait_for(lambda: self._wanted is not None or self._to_prepare or self._closed)
                if self._closed:
                    return
                pyramid = self._to_prepare.pop(0) if self._to_prepare else None
                if pyramid is not None:
                    self._prepared.add(pyramid)
            if pyramid is not None:
                try:
                    self.model.prepare(cast(Mode, pyramid), threads=1)
                except BaseException as e:
                    self.refill_error = e
                if pyramid == "full":
                    self.prepared.set()
                continue
            with self._state:
                if self._wanted is None:
                    continue
                camera, mode = self._wanted
                self._wanted = None
            start = time.perf_counter()
            try:
                self.model.refill_texture(camera, cast(Mode, mode), threads=1)
                self.refills += 1
            except BaseException as e:  # kept for the page's next frame to report
                self.refill_error = e
            # Leave most of the machine to the frames: on 2 cores, refilling back to back took
            # DTU's drag from 14.8 frames/s to 9.
            pause = (time.perf_counter() - start) * (1.0 / REFILL_SHARE - 1.0)
            with self._state:
                self._state.wait_for(lambda: self._closed, timeout=pause)

    def close(self) -> None:
        """Stop the refill thread. A refill or the preparation under way (seconds for a big
        model) finishes on its own: waiting for it would hold up Ctrl-C."""
        with self._state:
            self._closed = True
            self._state.notify_all()
        self._refiller.join(timeout=1.0)


def _encode(rgb: np.ndarray, *, lossless: bool) -> tuple[bytes, str]:
    from PIL import Image

    buf = io.BytesIO()
    im = Image.fromarray(rgb, "RGB")
    if lossless:
        im.save(buf, format="PNG", compress_level=1)
        return buf.getvalue(), "image/png"
    im.save(buf, format="JPEG", quality=88)
    return buf.getvalue(), "image/jpeg"
