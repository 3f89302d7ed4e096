// The vdtex viewer page: orbit a model and show Model.render of the page's camera.
//
// The camera is a pinhole with square pixels and the principal point at the canvas centre:
// eye (world), R (rows: the camera's x right, y down, z forward, in world coordinates, as in
// vdtex.Camera) and the vertical field of view. At most one frame is requested at a time, always
// for the newest camera; while the mouse drags, frames are drawn at a reduced size from the last
// texture (JPEG), and when it stops the exact render comes at full size (PNG).
"use strict";
(() => {
  const REST_DELAY_MS = 180; // no input for this long: the camera is at rest
  const $ = (id) => document.getElementById(id);
  const canvas = $("frame");
  const overlay = $("overlay");
  const ctx = canvas.getContext("2d");
  const octx = overlay.getContext("2d");
  const client = (Math.random().toString(36).slice(2) + Date.now().toString(36)).replace(/[^a-z0-9]/g, "").slice(0, 24);

  // ----- vectors (arrays of 3) and 3×3 matrices (arrays of rows) -----
  const add = (a, b) => [a[0] + b[0], a[1] + b[1], a[2] + b[2]];
  const sub = (a, b) => [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
  const mul = (a, s) => [a[0] * s, a[1] * s, a[2] * s];
  const dot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
  const cross = (a, b) => [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
  const norm = (a) => Math.sqrt(dot(a, a));
  const unit = (a) => mul(a, 1 / norm(a));
  const apply = (R, v) => [dot(R[0], v), dot(R[1], v), dot(R[2], v)];
  const rad = (deg) => (deg * Math.PI) / 180;
  // v rotated by `angle` radians about the unit `axis` (Rodrigues).
  const rotate = (v, axis, angle) => {
    const c = Math.cos(angle), s = Math.sin(angle);
    return add(add(mul(v, c), mul(cross(axis, v), s)), mul(axis, dot(axis, v) * (1 - c)));
  };
  // Rows made orthonormal again (z kept, then x), so vdtex.Camera accepts them after many drags.
  const orthonormal = (R) => {
    const z = unit(R[2]);
    const x = unit(sub(R[0], mul(z, dot(R[0], z))));
    return [x, cross(z, x), z];
  };

  // ----- state -----
  let scene = null;
  const cam = { eye: [0, 0, 3], R: [[1, 0, 0], [0, -1, 0], [0, 0, -1]], fov: 40, target: [0, 0, 0] };
  let mode = "full";
  let seq = 0;
  let inflight = 0; // requests sent and not answered: at most two while dragging, so the server
  // renders the next frame while this page decodes and draws the last one
  let latestShown = 0; // the seq of the frame on the canvas (answers may overtake each other)
  let dirty = true; // the camera or mode changed since the last request
  let exactShown = false; // the canvas shows the exact render of the current camera and mode
  let failed = false; // the last request failed: wait for the next input
  let dragging = null;
  let lastInput = -Infinity;
  let shown = null; // what the canvas shows: {camera, mode, exact, depth, layers, ...}
  let snapped = -1;
  const times = []; // when recent frames were shown, for the rate readout
  const stats = { drag: 0, rest: 0, dropped: 0 };
  const record = { render: [], server: [], gaps: [], last: null };

  const focal = (h) => (0.5 * h) / Math.tan(rad(cam.fov) / 2);
  const distance = () => norm(sub(cam.eye, cam.target));
  const interacting = () => dragging !== null || performance.now() - lastInput < REST_DELAY_MS;

  function changed(rest) {
    dirty = true;
    exactShown = false;
    failed = false;
    lastInput = rest ? -Infinity : performance.now();
    if (!rest) setTimeout(schedule, REST_DELAY_MS + 5);
    schedule();
  }

  // ----- camera moves -----
  function orbit(dx, dy) {
    const up = scene.up, yaw = -dx * 0.005, pitch = -dy * 0.005;
    let off = rotate(sub(cam.eye, cam.target), up, yaw);
    let R = cam.R.map((r) => rotate(r, up, yaw));
    const x = unit(R[0]);
    const tilted = rotate(off, x, pitch);
    if (Math.abs(dot(unit(tilted), up)) < 0.995) { // not over the pole
      off = tilted;
      R = R.map((r) => rotate(r, x, pitch));
    }
    cam.R = orthonormal(R);
    cam.eye = add(cam.target, off);
  }

  function pan(dx, dy) {
    const s = (2 * distance() * Math.tan(rad(cam.fov) / 2)) / canvas.height;
    const move = add(mul(cam.R[0], -dx * s), mul(cam.R[1], -dy * s));
    cam.eye = add(cam.eye, move);
    cam.target = add(cam.target, move);
  }

  function dolly(amount) {
    const r = scene.radius;
    const d = Math.min(Math.max(distance() * Math.exp(amount * 0.0015), r * 1e-3), r * 1e3);
    cam.eye = sub(cam.target, mul(cam.R[2], d));
  }

  function recentre() {
    cam.target = scene.centre.slice();
    const d = (1.1 * scene.radius) / Math.sin(rad(cam.fov) / 2);
    cam.eye = sub(cam.target, mul(cam.R[2], d));
    snapped = -1;
  }

  function snap(k) {
    const v = scene.views[k];
    cam.R = orthonormal(v.R);
    cam.eye = v.position.slice();
    cam.fov = 2 * (Math.atan((0.5 * v.size[1]) / v.K[1][1]) * 180) / Math.PI;
    const along = dot(sub(scene.centre, cam.eye), cam.R[2]);
    cam.target = add(cam.eye, mul(cam.R[2], along > 0 ? along : scene.radius));
    snapped = k;
  }

  // ----- frames -----
  function schedule() {
    if (!scene || failed) return;
    const moving = interacting();
    if (dirty && moving && inflight < 2) request(true);
    else if (inflight === 0 && (dirty || (!exactShown && !moving))) request(false);
  }

  function request(drag) {
    const w = canvas.width, h = canvas.height;
    if (w < 1 || h < 1) return;
    const camera = { eye: cam.eye.slice(), R: cam.R.map((r) => r.slice()), f: focal(h), w, h };
    const mine = ++seq;
    const q = new URLSearchParams({
      client, seq: String(mine), w: String(w), h: String(h), f: String(camera.f),
      eye: camera.eye.join(","), rot: camera.R.flat().join(","), mode,
    });
    if (drag) q.set("scale", $("dragScale").value);
    dirty = false;
    inflight++;
    const sent = performance.now();
    const asked = { camera, mode, drag };
    fetch("frame?" + q.toString(), { cache: "no-store" })
      .then(async (r) => {
        if (r.status === 204 || mine < latestShown) { stats.dropped++; return; }
        if (!r.ok) throw new Error(`${r.status}: ${(await r.text()).trim()}`);
        const bitmap = await createImageBitmap(await r.blob(), { premultiplyAlpha: "none", colorSpaceConversion: "none" });
        show(bitmap, asked, r.headers, performance.now() - sent, mine);
      })
      .catch((e) => {
        failed = true;
        status(String(e.message || e), true);
      })
      .finally(() => {
        inflight--;
        schedule();
      });
  }

  function show(bitmap, asked, headers, roundTrip, mine) {
    const exact = headers.get("X-Vdtex-Exact") === "1";
    ctx.imageSmoothingEnabled = true;
    ctx.imageSmoothingQuality = "low"; // bilinear: drag frames are scaled up (rest frames are 1:1)
    ctx.drawImage(bitmap, 0, 0, canvas.width, canvas.height);
    bitmap.close();
    latestShown = mine;
    if (exact) stats.rest++; else stats.drag++;
    exactShown = exact && !dirty && mine === seq;
    shown = {
      ...asked, exact, seq: mine,
      depth: Number(headers.get("X-Vdtex-Depth")),
      layers: headers.get("X-Vdtex-Layers"),
      renderMs: Number(headers.get("X-Vdtex-Render-Ms")),
      serverMs: Number(headers.get("X-Vdtex-Server-Ms")),
      refills: Number(headers.get("X-Vdtex-Refills")),
      size: headers.get("X-Vdtex-Size"),
      roundTrip,
    };
    const now = performance.now();
    times.push(now);
    if (record.render.length < 100000) {
      record.render.push(shown.renderMs);
      record.server.push(shown.serverMs);
      if (record.last !== null) record.gaps.push(now - record.last);
      record.last = now;
    }
    while (times.length && times[0] < now - 1000) times.shift();
    $("depth").textContent = shown.depth.toFixed(2);
    const [lo, hi] = shown.layers.split(",");
    $("layers").textContent = lo === hi ? `${lo} (the finest)` : `${lo} and ${hi}`;
    $("frametime").textContent =
      `${shown.renderMs.toFixed(0)} ms ${exact ? "render" : "draw"}, ${shown.serverMs.toFixed(0)} ms server, ` +
      `${roundTrip.toFixed(0)} ms in all`;
    $("fps").textContent = `${times.length} frames/s`;
    $("size").textContent = `${shown.size} ${exact ? "(exact)" : "(drag: last texture)"}`;
    status(exact ? "" : "drawing", false);
    drawOverlay();
  }

  function status(text, error) {
    const s = $("status");
    s.textContent = text;
    s.className = error ? "error" : "";
  }

  // ----- the views as frusta, drawn with the camera of the frame shown -----
  function drawOverlay() {
    octx.clearRect(0, 0, overlay.width, overlay.height);
    if (!$("frusta").checked || !shown || !scene) return;
    const c = shown.camera, sx = overlay.width / c.w, sy = overlay.height / c.h;
    const near = 1e-6 * scene.radius;
    const project = (p) => {
      const q = apply(c.R, sub(p, c.eye));
      if (q[2] <= near) return null;
      return [((c.f * q[0]) / q[2] + c.w / 2) * sx, ((c.f * q[1]) / q[2] + c.h / 2) * sy];
    };
    const line = (a, b) => {
      const p = project(a), q = project(b);
      if (!p || !q) return;
      octx.beginPath();
      octx.moveTo(p[0], p[1]);
      octx.lineTo(q[0], q[1]);
      octx.stroke();
    };
    const rgb = (x) => `rgb(${x.map((v) => Math.round(v * 255)).join(",")})`;
    const length = 0.25 * scene.radius;
    octx.font = "11px system-ui, sans-serif";
    for (const v of scene.views) {
      const fx = v.K[0][0], fy = v.K[1][1], cx = v.K[0][2], cy = v.K[1][2];
      const corners = [[0, 0], [v.size[0], 0], [v.size[0], v.size[1]], [0, v.size[1]]].map(([u, w]) => {
        const ray = [(u - cx) / fx, (w - cy) / fy, 1]; // camera space, z = 1
        const world = [0, 1, 2].map((i) => v.R[0][i] * ray[0] + v.R[1][i] * ray[1] + v.R[2][i] * ray[2]);
        return add(v.position, mul(world, length));
      });
      octx.strokeStyle = rgb(scene.kind_colors[v.kind] || [1, 1, 1]);
      octx.lineWidth = v.index === snapped ? 2.5 : 1.2;
      for (let i = 0; i < 4; i++) {
        line(v.position, corners[i]);
        line(corners[i], corners[(i + 1) % 4]);
      }
      const p = project(v.position);
      if (p) {
        octx.fillStyle = octx.strokeStyle;
        octx.fillText(String(v.index), p[0] + 3, p[1] - 3);
      }
      if (v.extreme) {
        octx.strokeStyle = octx.fillStyle = rgb(scene.extreme_color);
        octx.lineWidth = 1;
        v.extreme.forEach((e, i) => {
          line(e, v.extreme[(i + 1) % v.extreme.length]);
          const q = project(e);
          if (q) octx.fillRect(q[0] - 2, q[1] - 2, 4, 4);
        });
      }
    }
  }

  // ----- the camera as Python -----
  function cameraCode() {
    if (!shown) return "";
    const c = shown.camera;
    const n = (x) => String(x);
    const row = (r) => `[${r.map(n).join(", ")}]`;
    const t = apply(c.R, c.eye).map((x) => -x);
    return (
      "vdtex.Camera(\n" +
      `    K=[[${n(c.f)}, 0.0, ${n(c.w / 2)}], [0.0, ${n(c.f)}, ${n(c.h / 2)}], [0.0, 0.0, 1.0]],\n` +
      `    R=[${c.R.map(row).join(", ")}],\n` +
      `    t=${row(t)},\n` +
      `    size=(${c.w}, ${c.h}),\n)`
    );
  }

  // ----- input -----
  canvas.addEventListener("contextmenu", (e) => e.preventDefault());
  canvas.addEventListener("pointerdown", (e) => {
    if (!scene) return;
    canvas.setPointerCapture(e.pointerId);
    dragging = { x: e.clientX, y: e.clientY, pan: e.button === 2 || e.shiftKey };
  });
  canvas.addEventListener("pointermove", (e) => {
    if (!dragging) return;
    const dx = e.clientX - dragging.x, dy = e.clientY - dragging.y;
    if (dx === 0 && dy === 0) return;
    dragging.x = e.clientX;
    dragging.y = e.clientY;
    if (dragging.pan) pan(dx, dy); else orbit(dx, dy);
    snapped = -1;
    changed(false);
  });
  const release = () => {
    if (!dragging) return;
    dragging = null;
    lastInput = -Infinity;
    schedule();
  };
  canvas.addEventListener("pointerup", release);
  canvas.addEventListener("pointercancel", release);
  canvas.addEventListener("wheel", (e) => {
    if (!scene) return;
    e.preventDefault();
    dolly(e.deltaMode === 1 ? e.deltaY * 33 : e.deltaY);
    changed(false);
  }, { passive: false });
  canvas.addEventListener("dblclick", () => { if (scene) { recentre(); changed(true); } });
  $("recentre").addEventListener("click", () => { recentre(); changed(true); });
  $("mode").addEventListener("change", (e) => { mode = e.target.value; changed(true); });
  $("frusta").addEventListener("change", drawOverlay);
  $("snap").addEventListener("change", (e) => {
    if (e.target.value === "") return;
    snap(Number(e.target.value));
    changed(true);
  });
  $("save").addEventListener("click", () => {
    const out = document.createElement("canvas");
    out.width = canvas.width;
    out.height = canvas.height;
    const o = out.getContext("2d");
    o.drawImage(canvas, 0, 0);
    if ($("frusta").checked) o.drawImage(overlay, 0, 0);
    out.toBlob((blob) => {
      const a = document.createElement("a");
      a.href = URL.createObjectURL(blob);
      a.download = `${scene.title.replace(/\.vdt$/, "")}-frame.png`;
      a.click();
      setTimeout(() => URL.revokeObjectURL(a.href), 1000);
    }, "image/png");
  });
  $("copy").addEventListener("click", () => {
    const code = cameraCode();
    const box = $("code");
    box.textContent = code;
    box.hidden = false;
    const done = () => status("camera copied as Python", false);
    if (navigator.clipboard && window.isSecureContext) {
      navigator.clipboard.writeText(code).then(done, () => status("select the code below to copy it", false));
    } else {
      status("select the code below to copy it", false);
    }
  });

  function resize() {
    const stage = $("stage");
    const w = Math.max(1, Math.round(stage.clientWidth)), h = Math.max(1, Math.round(stage.clientHeight));
    if (w === canvas.width && h === canvas.height) return;
    canvas.width = overlay.width = w;
    canvas.height = overlay.height = h;
    changed(true);
  }
  new ResizeObserver(resize).observe($("stage"));

  // ----- start -----
  fetch("model.json", { cache: "no-store" })
    .then((r) => { if (!r.ok) throw new Error(`model.json: ${r.status}`); return r.json(); })
    .then((s) => {
      scene = s;
      document.title = `vdtex · ${s.title}`;
      $("title").textContent = s.title;
      cam.eye = s.start.eye;
      cam.R = orthonormal(s.start.R);
      cam.fov = s.start.fov;
      recentre(); // the first view's direction, the whole object in sight
      const select = $("snap");
      for (const v of s.views) {
        const o = document.createElement("option");
        o.value = String(v.index);
        o.textContent = `${v.index}: ${v.kind}, depth ${v.depth.toFixed(2)} — ${v.name}`;
        select.appendChild(o);
      }
      $("note").textContent = `${s.cells.toLocaleString()} layer-0 cells, layers 0..${s.layers}, ${s.views.length} views`;
      status("rendering the first frame…", false);
      resize();
      changed(true);
    })
    .catch((e) => status(String(e.message || e), true));

  // For scripts and tests: what the page shows, and whether it is settled.
  window.vdtexViewer = {
    state: () => ({ shown, mode, seq, inflight, dirty, exactShown, stats: { ...stats }, fps: times.length }),
    // Server render times and the gaps between frames shown since resetTimes (benchmarks).
    frameTimes: () => ({ render: record.render.slice(), server: record.server.slice(), gaps: record.gaps.slice() }),
    resetTimes: () => { for (const k of ["render", "server", "gaps"]) record[k].length = 0; record.last = null; },
    idle: () => !!shown && exactShown && inflight === 0 && !dirty && !interacting(),
    cameraCode,
  };
})();
