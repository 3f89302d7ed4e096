"""Painting a view-dependent effect (the report's §8): place a camera, get a paint template, paint
over it (here: a procedural stripe pattern stands in for the artist), load the painting back as a
dependent view valid only near that camera, repaint incrementally, and look at the result.

    python examples/painting.py out/
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

import vdtex
from vdtex.demo import vase_mesh


def main(out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    vertices, faces = vase_mesh()
    model = vdtex.Model(vdtex.Surface(vertices, faces, layers=4))

    # A base coat: plain independent views all around (flat terracotta).
    for cam in vdtex.camera.orbit(8, (0, 0.8, 0), 3.5, elevation_deg=15, size=(320, 240)):
        model.add_view(np.full((240, 320, 3), (0.72, 0.38, 0.25), np.float32), cam)

    # 1. Place the painting camera and export the template an artist would paint over.
    side = vdtex.Camera.look_at((3.5, 1.0, 0.0), (0, 0.8, 0), fov_y_deg=40, size=(320, 240))
    template = model.paint_template(side, style="shaded")  # (240, 320, 4) float32
    vdtex.save_image(out / "template.png", template)

    # 2. "Paint": stripes where the template shows the object, transparent elsewhere.
    h, w = template.shape[:2]
    y, x = np.mgrid[0:h, 0:w]
    stripes = ((x + y) // 12) % 2 == 0
    painting = np.zeros((h, w, 4), np.float32)
    painting[..., :3] = np.where(stripes[..., None], (0.1, 0.2, 0.9), (0.95, 0.95, 0.95))
    painting[..., 3] = template[..., 3]  # alpha is the mask

    # 3. Load it as a dependent view, valid within 35° of the painting camera.
    eye, at = np.array([3.5, 1.0, 0.0]), np.array([0.0, 0.8, 0.0])
    r, d = np.linalg.norm(eye - at), (eye - at) / np.linalg.norm(eye - at)
    u = np.cross(d, (0, 1, 0))
    u /= np.linalg.norm(u)
    v = np.cross(d, u)
    a = np.radians(35)
    extreme = [
        at + r * (np.cos(a) * d + np.sin(a) * (np.cos(p) * u + np.sin(p) * v))
        for p in np.linspace(0, 2 * np.pi, 8, endpoint=False)
    ]
    view = model.add_view(painting, side, kind="dependent", extreme_points=np.array(extreme))
    model.build()
    vdtex.plot_views(model, path=out / "views.png")  # needs matplotlib: pip install "vdtex[plot]"

    # 4. Look at it from the painting camera, from 20° away and from the front.
    for name, az in [("side", 0), ("near", 20), ("front", 90)]:
        t = np.radians(az)
        cam = vdtex.Camera.look_at(at + r * np.array([np.cos(t), 0.06, np.sin(t)]), at, fov_y_deg=40, size=(320, 240))
        vdtex.save_image(out / f"{name}.png", model.render(cam))

    # 5. Repaint (only the painting changes): the next build updates the model incrementally.
    painting[..., :3] = np.where(stripes[..., None], (0.9, 0.1, 0.1), (0.95, 0.95, 0.95))
    view.image = painting
    vdtex.save_image(out / "side_repainted.png", model.render(side))  # builds first
    print("wrote", sorted(p.name for p in out.iterdir()))


if __name__ == "__main__":
    main(Path(sys.argv[1] if len(sys.argv) > 1 else "painting-out"))
