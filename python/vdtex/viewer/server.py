"""The viewer's HTTP server: the standard library's threading server, serving the page (package
data, read once at start), the model's description and its frames — nothing else: no part of a
request names a file."""

from __future__ import annotations

import errno
import ipaddress
import json
import os
import threading
import webbrowser
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from importlib import resources
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

from ..errors import InputError, VdtexError
from ..model import Model
from .frames import Frames, parse
from .scene import describe

#: The page's files, by the path that serves them.
_PAGE = {"/": ("index.html", "text/html"), "/viewer.js": ("viewer.js", "text/javascript"),
         "/viewer.css": ("viewer.css", "text/css")}  # fmt: skip


class Viewer:
    """A running viewer: the page at :attr:`url` shows ``model`` until :meth:`close`.

    Made by :func:`view`; a context manager (``with vdtex.view(model) as v: ...``).
    """

    def __init__(self, model: Model, host: str, port: int, title: str) -> None:
        self.model = model
        page = resources.files(__package__).joinpath("page")
        files = {path: (page.joinpath(name).read_bytes(), kind) for path, (name, kind) in _PAGE.items()}
        files["/model.json"] = (json.dumps(describe(model, title)).encode(), "application/json")
        self._frames = Frames(model)
        try:
            self._server = _Server(
                (host, port), _handler(files, self._frames, _is_loopback_ip(host) or host == "localhost")
            )
        except OSError as e:
            self._frames.close()
            if e.errno == errno.EADDRINUSE:
                raise InputError(
                    f"port {port} on {host} is in use; choose another port (--port N, or 0 for any free one)"
                ) from None
            raise InputError(f"cannot serve on {host}:{port}: {e.strerror or e}") from None
        self._thread: threading.Thread | None = None
        self._served = self._closed = False
        bound_host, bound_port = (str(a) for a in self._server.server_address[:2])
        shown = f"[{bound_host}]" if ":" in bound_host else bound_host
        #: The page's address.
        self.url = f"http://{shown}:{bound_port}/"

    def serve_forever(self) -> None:
        """Serve on this thread until :meth:`close` (from another thread) or Ctrl-C."""
        self._served = True
        self._server.serve_forever(poll_interval=0.2)

    def start(self) -> Viewer:
        """Serve on a background thread; returns self."""
        if self._thread is None:
            self._served = True
            self._thread = threading.Thread(target=self.serve_forever, name="vdtex viewer", daemon=True)
            self._thread.start()
        return self

    def close(self) -> None:
        """Stop serving and free the port (idempotent)."""
        if self._closed:
            return
        self._closed = True
        if self._served:
            self._server.shutdown()  # returns at once where serve_forever already ended (Ctrl-C)
        self._server.server_close()
        self._frames.close()
        if self._thread is not None:
            self._thread.join(timeout=10)

    def wait_prepared(self, timeout: float | None = None) -> bool:
        """Wait until the model's layers are all resolved (done in the background after the
        first frame; until then a dolly to a new depth waits for its layer). True when done."""
        return self._frames.prepared.wait(timeout)

    def __enter__(self) -> Viewer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"Viewer({self.url})"

    def _repr_html_(self) -> str:
        return f'<a href="{self.url}" target="_blank">vdtex viewer: {self.url}</a>'


def view(
    model_or_path: Model | str | os.PathLike[str],
    port: int | None = None,
    open_browser: bool = True,
    *,
    host: str = "127.0.0.1",
) -> Viewer:
    """Serve an interactive viewer of a model and return it, serving on a background thread.

    The page (plain HTML and JavaScript shipped in the package; no network access) shows
    :meth:`Model.render` of its camera: drag to orbit, shift- or right-drag to pan, the wheel to
    dolly, double-click to recentre; switch modes, show the views as frusta, snap to a view,
    save the frame as PNG or copy its camera as ``vdtex.Camera`` code.

    Parameters
    ----------
    model_or_path : Model or path of a ``.vdt`` file
        A path is loaded first (and its errors raised) before anything is served.
    port : int, optional
        The TCP port; default any free one.
    open_browser : bool
        Open the page in the default browser, where there is one.
    host : str
        The address to serve on; 127.0.0.1 (this machine only) by default. Anyone who can reach
        the address can see the model.

    Returns
    -------
    Viewer
        With :attr:`Viewer.url` and :meth:`Viewer.close`.

    Raises
    ------
    vdtex.InputError
        For a port in use or an address that cannot be served on.
    """
    if isinstance(model_or_path, Model):
        model, title = model_or_path, "model"
    else:
        model, title = Model.load(model_or_path), Path(model_or_path).name
    if port is not None and not (isinstance(port, int) and 0 <= port <= 65535):
        raise InputError(f"port must be an integer in 0..=65535, got {port!r}")
    v = Viewer(model, host, 0 if port is None else port, title).start()
    if open_browser:
        launch_browser(v.url)
    return v


def launch_browser(url: str) -> bool:
    """Open ``url`` in a browser where there is one (none on a headless server: no error)."""
    try:
        return webbrowser.get().open(url)
    except webbrowser.Error:
        return False


class _Server(ThreadingHTTPServer):
    daemon_threads = True
    # A restarted viewer can take its port back at once, while connections of the last one wait
    # out TIME_WAIT; a second live viewer on the port still fails (Linux: no two listeners).
    allow_reuse_address = True


def _loopback_host(host: str) -> bool:
    """Whether a Host header names this machine's loopback (any port: SSH may forward another)."""
    name = host.rsplit(":", 1)[0] if host.count(":") <= 1 else host.rsplit("]", 1)[0] + "]"
    name = name.strip().lower()
    return name in ("localhost", "[::1]") or name.endswith(".localhost") or _is_loopback_ip(name)


def _is_loopback_ip(name: str) -> bool:
    try:
        return ipaddress.ip_address(name.strip("[]")).is_loopback
    except ValueError:
        return False


def _handler(files: dict[str, tuple[bytes, str]], frames: Frames, loopback_only: bool) -> type[BaseHTTPRequestHandler]:
    class Handler(BaseHTTPRequestHandler):
        server_version = "vdtex-viewer"
        protocol_version = "HTTP/1.1"
        timeout = 60  # an idle kept-alive connection is closed after a minute

        def do_GET(self) -> None:
            try:
                url = urlsplit(self.path)
            except ValueError:
                self._send_error(HTTPStatus.BAD_REQUEST, "malformed URL")
                return
            if loopback_only and not _loopback_host(self.headers.get("Host", "")):
                # A page elsewhere whose name was rebound to 127.0.0.1 must not read the model.
                self._send_error(HTTPStatus.FORBIDDEN, "this viewer answers requests for localhost only")
                return
            if url.path in files:
                body, kind = files[url.path]
                self._send(HTTPStatus.OK, body, kind, {"Cache-Control": "no-cache"})
            elif url.path == "/frame":
                self._frame(url.query)
            else:
                self._send_error(HTTPStatus.NOT_FOUND, "the viewer serves its page, /model.json and /frame only")

        def _frame(self, query: str) -> None:
            try:
                frame = frames.frame(parse(query))
            except InputError as e:
                self._send_error(HTTPStatus.BAD_REQUEST, str(e))
                return
            except VdtexError as e:
                self._send_error(HTTPStatus.INTERNAL_SERVER_ERROR, str(e))
                return
            if frame is None:
                self._send(HTTPStatus.NO_CONTENT, b"", "text/plain", {"X-Vdtex-Dropped": "stale"})
            else:
                self._send(
                    HTTPStatus.OK, frame.body, frame.content_type, {"Cache-Control": "no-store", **frame.headers}
                )

        def _send_error(self, status: HTTPStatus, message: str) -> None:
            self._send(status, (message + "\n").encode(), "text/plain; charset=utf-8", {})

        def _send(self, status: HTTPStatus, body: bytes, kind: str, headers: dict[str, str]) -> None:
            self.send_response(status)
            self.send_header("Content-Type", kind)
            self.send_header("Content-Length", str(len(body)))
            self.send_header("X-Content-Type-Options", "nosniff")
            for k, v in headers.items():
                self.send_header(k, v)
            self.end_headers()
            if body:
                self.wfile.write(body)

        def log_message(self, format: str, *args: Any) -> None:
            pass  # a frame every few milliseconds: no access log

    return Handler
