"""The interactive viewer (vdtex view, vdtex.view): its server without a browser — frames equal
to Model.render, drag frames, dropped stale requests, bad requests and inputs, Ctrl-C — and the
page in a real headless Chromium: an orbit ends on the render of the camera the page reports,
the mode switch, snapping, the frusta, saving and copying."""

from __future__ import annotations

import base64
import io
import json
import math
import os
import signal
import socket
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request
from pathlib import Path

import numpy as np
import pytest
from conftest import around, field_image, sphere_mesh
from PIL import Image

import vdtex
from vdtex.image import to_uint8_rgb
from vdtex.viewer import frames as viewer_frames

BACKGROUND = viewer_frames.BACKGROUND


def field(p: np.ndarray, _cell: np.ndarray) -> np.ndarray:
    return np.clip(0.5 + 0.5 * np.stack([p[:, 0], p[:, 1], -p[:, 2]], 1), 0, 1)


@pytest.fixture(scope="module")
def model_file(tmp_path_factory) -> Path:
    """A sphere with independent views of a colour field and one red dependent view: every mode
    looks different."""
    surface = vdtex.Surface(*sphere_mesh(12, 16), layers=4)
    m = vdtex.Model(surface, hemisphere=4)
    for cam in around(6, radius=3.5, size=(128, 128)):
        m.add_view(field_image(surface, cam, field), cam)
    red = np.zeros((128, 128, 4), np.float32)
    red[..., 0] = red[..., 3] = 1.0
    m.add_view(red, around(6, radius=3.5, size=(128, 128))[0], kind="dependent")
    path = tmp_path_factory.mktemp("viewer") / "sphere.vdt"
    return m.save(path, names=[f"v{i}" for i in range(len(m.views))])


@pytest.fixture(scope="module")
def viewer(model_file):
    with vdtex.view(model_file, open_browser=False) as v:
        yield v


def get(url: str) -> tuple[int, dict[str, str], bytes]:
    try:
        with urllib.request.urlopen(url, timeout=60) as r:
            return r.status, dict(r.headers), r.read()
    except urllib.error.HTTPError as e:
        return e.code, dict(e.headers), e.read()


def page_camera(size=(320, 240), fov=40.0, eye=(0.4, 0.8, 3.2)) -> vdtex.Camera:
    return vdtex.Camera.look_at(eye, (0, 0, 0), fov_y_deg=fov, size=size)


def frame_query(camera: vdtex.Camera, seq: int = 1, mode: str = "full", scale: float | None = None) -> str:
    w, h = camera.size

    def numbers(a) -> str:
        return ",".join(repr(float(x)) for x in np.ravel(a))

    q = (
        f"client=test&seq={seq}&w={w}&h={h}&f={numbers(camera.K[0, 0])}&eye={numbers(camera.position)}"
        f"&rot={numbers(camera.R)}&mode={mode}"
    )
    return q if scale is None else q + f"&scale={scale}"


def covered_mad(shown: np.ndarray, model: vdtex.Model, camera: vdtex.Camera, mode: str = "full") -> float:
    """Mean absolute difference (0..1) between a shown 8-bit RGB frame and Model.render of the
    camera, over the pixels the surface covers."""
    ref = model.render(camera, mode)
    covered = ref[..., 3] >= 1.0
    assert covered.mean() > 0.05, "the surface must be in view"
    want = to_uint8_rgb(ref, BACKGROUND).astype(np.float64)
    return float(np.abs(shown[..., :3].astype(np.float64) - want)[covered].mean() / 255.0)


# ----- the server -------------------------------------------------------------------------------


def test_the_page_and_the_models_description_are_served_offline(viewer) -> None:
    status, headers, body = get(viewer.url)
    assert status == 200 and headers["Content-Type"] == "text/html"
    assert b'<canvas id="frame"' in body and b'src="viewer.js"' in body
    for path in ("", "viewer.js", "viewer.css"):
        text = get(viewer.url + path)[2].decode()
        assert "http://" not in text and "https://" not in text, f"{path or 'index.html'} must not load anything remote"
    status, _, body = get(viewer.url + "model.json")
    d = json.loads(body)
    assert status == 200 and d["title"] == "sphere.vdt" and d["layers"] == 4
    assert [v["kind"] for v in d["views"]] == ["independent"] * 12 + ["dependent"]
    assert [v["name"] for v in d["views"]][:2] == ["v0", "v1"]
    assert np.allclose(np.linalg.norm(d["up"]), 1.0)


def test_a_frame_at_rest_is_the_render_of_its_camera(viewer) -> None:
    cam = page_camera()
    for mode in ("full", "independent", "coverage"):
        status, headers, body = get(viewer.url + "frame?" + frame_query(cam, mode=mode))
        assert status == 200 and headers["Content-Type"] == "image/png" and headers["X-Vdtex-Exact"] == "1"
        shown = np.asarray(Image.open(io.BytesIO(body)).convert("RGB"))
        want = to_uint8_rgb(viewer.model.render(cam, mode), BACKGROUND)
        np.testing.assert_array_equal(shown, want)
    depth = viewer.model.camera_depth(cam)
    assert float(headers["X-Vdtex-Depth"]) == pytest.approx(depth, abs=1e-4)
    lower = min(math.floor(depth), 4)
    assert headers["X-Vdtex-Layers"] == f"{lower},{min(lower + 1, 4)}"


def test_every_layer_is_prepared_in_the_background_after_the_first_frame(model_file) -> None:
    with vdtex.view(model_file, open_browser=False) as v:
        assert not v.wait_prepared(0.5)  # nothing before the first frame asks for it
        for mode in ("full", "coverage"):
            assert get(v.url + "frame?" + frame_query(page_camera(), mode=mode))[0] == 200
        assert v.wait_prepared(120)
        deadline = time.monotonic() + 120
        while "coverage" not in v._frames._prepared and time.monotonic() < deadline:
            time.sleep(0.05)
        assert "coverage" in v._frames._prepared


def test_a_drag_frame_is_the_last_texture_drawn_at_a_reduced_size(viewer) -> None:
    cam = page_camera((321, 241))
    get(viewer.url + "frame?" + frame_query(cam, seq=10))  # a texture to draw
    status, headers, body = get(viewer.url + "frame?" + frame_query(cam, seq=11, scale=0.5))
    assert status == 200 and headers["Content-Type"] == "image/jpeg" and headers["X-Vdtex-Exact"] == "0"
    shown = np.asarray(Image.open(io.BytesIO(body)).convert("RGB"))
    assert shown.shape == (120, 160, 3) and headers["X-Vdtex-Size"] == "160x120"
    want = to_uint8_rgb(viewer.model.render(cam, size=(160, 120)), BACKGROUND)
    assert np.abs(shown.astype(float) - want).mean() < 6.0  # JPEG


def test_a_request_overtaken_by_a_newer_one_is_dropped_not_rendered(model_file) -> None:
    model = vdtex.Model.load(model_file)
    frames = viewer_frames.Frames(model)
    try:
        cam = page_camera((64, 48))
        ask = lambda seq: viewer_frames.parse(frame_query(cam, seq=seq))  # noqa: E731
        out: dict[int, object] = {}
        with frames._render:  # a frame being rendered: the next requests wait
            threads = [threading.Thread(target=lambda s=s: out.update({s: frames.frame(ask(s))})) for s in (1, 2)]
            threads[0].start()
            time.sleep(0.2)
            threads[1].start()
            time.sleep(0.2)
        for t in threads:
            t.join(60)
        assert out[1] is None and out[2] is not None
        assert frames.frame(ask(1)) is None  # older than one already answered
        other = viewer_frames.parse(frame_query(cam, seq=1).replace("client=test", "client=other"))
        assert frames.frame(other) is not None  # each page counts its own frames
    finally:
        frames.close()


@pytest.mark.parametrize(
    ("change", "names"),
    [
        (lambda q: q.replace("client=test&", ""), "'client'"),
        (lambda q: q.replace("seq=1", "seq=-1"), "'seq'"),
        (lambda q: q.replace("w=320", "w=0"), "'w'"),
        (lambda q: q.replace("w=320", "w=100000"), "'w'"),
        (lambda q: q.replace("mode=full", "mode=shiny"), "'mode'"),
        (lambda q: q + "&scale=2", "'scale'"),
        (lambda q: q.replace("eye=", "eye=nan,"), "'eye'"),
        (lambda q: q.replace("rot=", "rot=2,"), "'rot'"),
        (lambda q: q.replace("rot=", "rot=7").replace("eye=", "eye=1"), "'rot'"),
        (lambda q: q + "&mode=full", "'mode' given 2 times"),
        (lambda q: q.replace("f=", "f=-"), "'f'"),
        (lambda q: "x=" + "&x=".join(["1"] * 40), "max"),
    ],
)
def test_a_malformed_frame_request_is_a_400_naming_the_parameter(viewer, change, names) -> None:
    status, _headers, body = get(viewer.url + "frame?" + change(frame_query(page_camera())))
    assert status == 400, body
    assert names in body.decode() or (names == "max" and "fields" in body.decode()), body
    assert get(viewer.url)[0] == 200  # still serving


def test_no_request_reaches_the_file_system_and_malformed_ones_are_400(viewer) -> None:
    for path in ("../../etc/passwd", "%2e%2e/%2e%2e/etc/passwd", "viewer.js/../../../etc/passwd", "frame/../x", "page"):
        status, _, body = get(viewer.url + path)
        assert status == 404 and b"root:" not in body, path
    host, port = viewer.url[len("http://") :].rstrip("/").split(":")
    for raw in (b"GARBAGE\r\n\r\n", b"GET / HTTP/9.9\r\n\r\n", b"GET /" + b"a" * 70000 + b" HTTP/1.1\r\n\r\n"):
        with socket.create_connection((host, int(port)), timeout=30) as s:
            s.sendall(raw)
            reply = s.recv(200)
        assert any(code in reply for code in (b" 400", b" 414", b" 505")), (raw[:20], reply)
    assert get(viewer.url)[0] == 200


def test_only_requests_for_localhost_are_answered(viewer) -> None:
    """A page elsewhere whose domain an attacker rebinds to 127.0.0.1 gets nothing (any port is
    fine: SSH may forward another)."""
    port = viewer.url.rstrip("/").rsplit(":", 1)[1]
    for host, status in [
        ("evil.example:" + port, 403),
        ("127.0.0.1.evil.example", 403),
        ("localhost:9000", 200),
        ("127.0.0.1", 200),
        ("[::1]:8765", 200),
        ("app.localhost", 200),
    ]:
        req = urllib.request.Request(viewer.url + "model.json", headers={"Host": host})
        try:
            with urllib.request.urlopen(req, timeout=30) as r:
                got = r.status
        except urllib.error.HTTPError as e:
            got = e.code
        assert got == status, host


def test_view_returns_a_handle_that_frees_its_port(model_file) -> None:
    model = vdtex.Model.load(model_file)
    v = vdtex.view(model, open_browser=False)
    assert v.url.startswith("http://127.0.0.1:") and repr(v) == f"Viewer({v.url})"
    assert get(v.url)[0] == 200
    port = int(v.url.rstrip("/").rsplit(":", 1)[1])
    v.close()
    v.close()  # idempotent
    again = vdtex.view(model, port=port, open_browser=False)  # a restart takes the port back at once
    assert again.url == v.url and get(again.url)[0] == 200
    again.close()
    with pytest.raises(vdtex.InputError, match="port must be an integer"):
        vdtex.view(model, port=-1, open_browser=False)
    with pytest.raises(vdtex.MissingFileError):
        vdtex.view(model_file.parent / "missing.vdt", open_browser=False)


def test_the_page_opens_in_the_browser_where_there_is_one(model_file, monkeypatch) -> None:
    import webbrowser

    opened: list[str] = []

    class Browser(webbrowser.BaseBrowser):
        def open(self, url: str, new: int = 0, autoraise: bool = True) -> bool:
            opened.append(url)
            return True

    monkeypatch.setattr(webbrowser, "get", lambda using=None: Browser())
    with vdtex.view(model_file) as v:
        assert opened == [v.url]

    def none(using=None):
        raise webbrowser.Error("could not locate runnable browser")

    monkeypatch.setattr(webbrowser, "get", none)
    with vdtex.view(model_file) as v:  # a headless server: no browser, no error
        assert get(v.url)[0] == 200


def test_a_port_in_use_says_so_and_suggests_another(model_file) -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        with pytest.raises(
            vdtex.InputError, match=rf"port {port} on 127.0.0.1 is in use; choose another port \(--port"
        ):
            vdtex.view(model_file, port=port, open_browser=False)
        r = cli("view", str(model_file), "--port", str(port), "--no-browser")
    assert r.returncode == 1 and r.stdout == ""
    assert r.stderr.strip().splitlines() == [
        f"vdtex view: error: port {port} on 127.0.0.1 is in use; choose another port (--port N, or 0 for any free one)"
    ]
    with pytest.raises(vdtex.InputError, match=r"cannot serve on 256\.1\.1\.1:0"):
        vdtex.view(model_file, port=0, open_browser=False, host="256.1.1.1")
    r = cli("view", str(model_file), "--port", "70000", "--no-browser")
    assert r.returncode == 1 and "--port must be in 0..=65535, got 70000" in r.stderr


def cli(*args: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "vdtex", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        stdin=subprocess.DEVNULL,
    )


def test_a_missing_corrupt_or_foreign_model_fails_before_serving(model_file, tmp_path) -> None:
    corrupt = tmp_path / "corrupt.vdt"
    data = bytearray(model_file.read_bytes())
    data[len(data) // 2] ^= 0xFF
    corrupt.write_bytes(bytes(data))
    foreign = tmp_path / "photo.vdt"
    Image.new("RGB", (8, 8)).save(foreign, format="PNG")
    cases = {tmp_path / "missing.vdt": "No such file", corrupt: "checksum", foreign: "not a vdtex model"}
    for path, says in cases.items():
        r = cli("view", str(path), "--port", "0", "--no-browser")
        assert r.returncode == 1 and r.stdout == "", (path, r.stdout)
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("vdtex view: error: ") and says in lines[0], lines


def test_ctrl_c_stops_the_command_cleanly(model_file) -> None:
    p = subprocess.Popen(
        [sys.executable, "-m", "vdtex", "view", str(model_file), "--port", "0", "--no-browser"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        stdin=subprocess.DEVNULL,
        text=True,
    )
    try:
        assert p.stdout is not None
        line = p.stdout.readline()
        assert line.startswith(f"vdtex view: serving {model_file} at http://127.0.0.1:"), line
        url = line.split(" at ")[1].split(" ")[0]
        assert get(url)[0] == 200
        p.send_signal(signal.SIGINT)
        _out, err = p.communicate(timeout=60)
    finally:
        p.kill()
    assert p.returncode == 0, err
    assert err.strip().splitlines() == ["vdtex view: stopped"]
    with pytest.raises(OSError):
        urllib.request.urlopen(url, timeout=5)


# ----- the page in a browser --------------------------------------------------------------------


def chromium_or_skip():
    from browser import find_chromium

    if find_chromium() is None:
        if os.environ.get("VDTEX_REQUIRE_BROWSER"):
            pytest.fail("chromium is required (VDTEX_REQUIRE_BROWSER is set) but not installed")
        pytest.skip("chromium is not installed (apt-get install chromium)")
    pytest.importorskip("websocket", reason="websocket-client drives the browser")
    from browser import Chromium

    return Chromium


@pytest.fixture(scope="module")
def page(viewer):
    Chromium = chromium_or_skip()
    with Chromium(900, 640) as b:
        b.open(viewer.url)
        b.wait_for("window.vdtexViewer && window.vdtexViewer.idle()", 180)
        yield b
        assert not [c for c in b.console if c.startswith("exception")], b.console


def canvas_pixels(b, element: str = "frame") -> np.ndarray:
    url = b.eval(f"document.getElementById('{element}').toDataURL('image/png')")
    return np.asarray(Image.open(io.BytesIO(base64.b64decode(url.split(",", 1)[1]))).convert("RGBA"))


def reported_camera(b) -> vdtex.Camera:
    code = b.eval("window.vdtexViewer.cameraCode()")
    assert code.startswith("vdtex.Camera(")
    cam = eval(code, {"vdtex": vdtex})
    assert isinstance(cam, vdtex.Camera)
    return cam


def set_select(b, element: str, value: str) -> None:
    b.eval(
        f"(() => {{ const s = document.getElementById('{element}'); s.value = '{value}';"
        " s.dispatchEvent(new Event('change')); })()"
    )


def test_in_a_browser_an_orbit_ends_on_the_render_of_the_camera_the_page_reports(page, viewer) -> None:
    before = reported_camera(page)
    w, h = page.eval("[document.getElementById('frame').width, document.getElementById('frame').height]")
    assert before.size == (w, h)
    assert covered_mad(canvas_pixels(page), viewer.model, before) < 1 / 255
    drags = page.eval("window.vdtexViewer.state().stats.drag")
    page.drag((w / 2 - 80, h / 2), (w / 2 + 60, h / 2 + 30), steps=25)
    page.wait_for("window.vdtexViewer.idle()", 120)
    assert page.eval("window.vdtexViewer.state().stats.drag") > drags, "frames while dragging"
    after = reported_camera(page)
    turned = math.degrees(math.acos(np.clip((np.trace(before.R.T @ after.R) - 1) / 2, -1, 1)))
    assert turned > 20, "the drag orbits the camera"
    assert np.linalg.norm(after.position) == pytest.approx(np.linalg.norm(before.position), rel=1e-6)
    assert covered_mad(canvas_pixels(page), viewer.model, after) < 1 / 255
    depth = viewer.model.camera_depth(after)
    assert page.eval("document.getElementById('depth').textContent") == f"{depth:.2f}"


def test_in_a_browser_the_wheel_pan_and_double_click_move_the_camera(page, viewer) -> None:
    w, h = page.eval("[document.getElementById('frame').width, document.getElementById('frame').height]")
    start = reported_camera(page)
    page.call("Input.dispatchMouseEvent", type="mouseWheel", x=w / 2, y=h / 2, deltaX=0, deltaY=400)
    page.wait_for("window.vdtexViewer.idle()", 120)
    out = reported_camera(page)
    assert np.linalg.norm(out.position) > 1.5 * np.linalg.norm(start.position), "the wheel dollies out"
    assert viewer.model.camera_depth(out) < viewer.model.camera_depth(start)
    page.mouse("mousePressed", w / 2, h / 2, modifiers=8)  # shift: pan
    for i in range(1, 11):
        page.mouse("mouseMoved", w / 2 + 6 * i, h / 2, modifiers=8)
    page.mouse("mouseReleased", w / 2 + 60, h / 2, modifiers=8)
    page.wait_for("window.vdtexViewer.idle()", 120)
    panned = reported_camera(page)
    np.testing.assert_allclose(panned.R, out.R, atol=1e-12)  # a pan turns nothing
    assert np.linalg.norm(panned.position - out.position) > 0.05
    page.mouse("mousePressed", w / 2, h / 2, button="right")  # the right button pans too
    for i in range(1, 11):
        page.mouse("mouseMoved", w / 2, h / 2 + 5 * i, button="right")
    page.mouse("mouseReleased", w / 2, h / 2 + 50, button="right")
    page.wait_for("window.vdtexViewer.idle()", 120)
    lowered = reported_camera(page)
    np.testing.assert_allclose(lowered.R, out.R, atol=1e-12)
    moved = lowered.position - panned.position
    assert moved @ lowered.R[1] < -0.05 and abs(moved @ lowered.R[0]) < 1e-9  # dragged down: the camera rises
    page.call("Input.dispatchMouseEvent", type="mousePressed", x=w / 2, y=h / 2, button="left", clickCount=2)
    page.call("Input.dispatchMouseEvent", type="mouseReleased", x=w / 2, y=h / 2, button="left", clickCount=2)
    page.wait_for("window.vdtexViewer.idle()", 120)
    centred = reported_camera(page)
    # Recentred: the optical axis passes through the object's centre again.
    ray = centred.R[2]
    off = -centred.position - ray * float(-centred.position @ ray)
    assert np.linalg.norm(off) < 1e-6 * np.linalg.norm(centred.position) + 1e-6
    assert covered_mad(canvas_pixels(page), viewer.model, centred) < 1 / 255


def test_in_a_browser_the_mode_switch_changes_the_image_to_that_modes_render(page, viewer) -> None:
    cam = reported_camera(page)
    covered = viewer.model.render(cam)[..., 3] >= 1
    full = canvas_pixels(page).astype(float)
    try:
        for mode in ("coverage", "independent", "full"):
            show_mode(page, mode)
            shown = canvas_pixels(page)
            assert covered_mad(shown, viewer.model, cam, mode) < 1 / 255
            if mode != "full":
                assert np.abs(shown[..., :3].astype(float) - full[..., :3])[covered].mean() > 5, (
                    f"{mode} looks like full"
                )
    finally:
        show_mode(page, "full")


def show_mode(page, mode: str) -> None:
    set_select(page, "mode", mode)
    page.wait_for(f"window.vdtexViewer.idle() && window.vdtexViewer.state().shown.mode === '{mode}'", 120)


def test_in_a_browser_snapping_to_a_view_takes_its_pose(page, viewer) -> None:
    set_select(page, "snap", "3")
    page.wait_for("window.vdtexViewer.idle()", 120)
    cam = reported_camera(page)
    view = viewer.model.saved_views[3].camera
    np.testing.assert_allclose(cam.R, view.R, atol=1e-9)
    np.testing.assert_allclose(cam.position, view.position, atol=1e-9)
    fov = lambda c: 2 * math.atan(0.5 * c.size[1] / c.K[1, 1])  # noqa: E731
    assert fov(cam) == pytest.approx(fov(view), rel=1e-9)
    assert covered_mad(canvas_pixels(page), viewer.model, cam) < 1 / 255


def test_in_a_browser_the_views_show_as_frusta_and_the_frame_saves_and_copies(page, viewer, tmp_path) -> None:
    page.call("Input.dispatchMouseEvent", type="mouseWheel", x=100, y=100, deltaX=0, deltaY=900)  # see the cameras
    page.wait_for("window.vdtexViewer.idle()", 120)
    assert canvas_pixels(page, "overlay")[..., 3].max() == 0
    page.eval("document.getElementById('frusta').click()")
    drawn = canvas_pixels(page, "overlay")[..., 3]
    assert (drawn > 0).mean() > 0.001, "frusta drawn"
    page.eval("document.getElementById('frusta').click()")
    assert canvas_pixels(page, "overlay")[..., 3].max() == 0
    page.call("Browser.setDownloadBehavior", behavior="allow", downloadPath=str(tmp_path))
    page.eval("document.getElementById('save').click()")
    deadline = time.monotonic() + 30
    while not (tmp_path / "sphere-frame.png").exists() and time.monotonic() < deadline:
        time.sleep(0.1)
    saved = np.asarray(Image.open(tmp_path / "sphere-frame.png").convert("RGBA"))
    np.testing.assert_array_equal(saved, canvas_pixels(page))
    page.eval("document.getElementById('copy').click()")
    code = page.eval("document.getElementById('code').textContent")
    assert code == page.eval("window.vdtexViewer.cameraCode()")
    assert not page.eval("document.getElementById('code').hidden")
