"""A save killed at any moment (``kill -9``) never costs the model file: the path loads, as the old
model or the new one, and the temporary a killed save leaves is removed by the next save into that
folder. 20 trials here; ``bash scripts/dev long`` runs 100 (``VDTEX_CRASH_TRIALS``)."""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import sphere_mesh

import vdtex

TRIALS = int(os.environ.get("VDTEX_CRASH_TRIALS", "20"))

# Saves the two models over `path` in turn, for ever, once it has said it is ready.
CHILD = """
import sys, vdtex
a, b = vdtex.Model.load(sys.argv[1]), vdtex.Model.load(sys.argv[2])
print("ready", flush=True)
while True:
    a.save(sys.argv[3])
    b.save(sys.argv[3])
"""


def temporaries(folder: Path, name: str) -> list[Path]:
    return sorted(p for p in folder.iterdir() if p.name.startswith(f".{name}.") and "tmp" in p.name)


@pytest.mark.skipif(sys.platform != "linux", reason="SIGKILL and /proc are Linux's")
def test_a_save_killed_at_any_moment_leaves_a_loadable_model_and_no_pile(tmp_path: Path) -> None:
    def model(colour: tuple[float, float, float], layers: int) -> vdtex.Model:
        m = vdtex.Model(vdtex.Surface(*sphere_mesh(16, 24), layers=layers), hemisphere=4)
        for az in (0.0, 2.1, 4.2):
            cam = vdtex.Camera.look_at((3 * np.sin(az), 0.5, 3 * np.cos(az)), (0, 0, 0), fov_y_deg=45, size=(128, 96))
            m.add_view(np.full((96, 128, 3), colour, np.float32), cam)
        return m.build()

    old, new = tmp_path / "old.vdt", tmp_path / "new.vdt"
    model((0.8, 0.2, 0.1), 5).save(old)
    model((0.1, 0.3, 0.9), 6).save(new)
    versions = {old.read_bytes(), new.read_bytes()}
    folder = tmp_path / "work"
    folder.mkdir()
    path = folder / "model.vdt"
    t0 = time.perf_counter()
    vdtex.Model.load(new).save(path)
    save_s = time.perf_counter() - t0  # about one save, load included
    rng = random.Random(7)
    left = 0
    for trial in range(TRIALS):
        path.write_bytes(old.read_bytes())
        child = subprocess.Popen(
            [sys.executable, "-c", CHILD, str(old), str(new), str(path)],
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
            stdin=subprocess.DEVNULL,
        )
        assert child.stdout is not None and child.stdout.readline().strip() == b"ready"
        time.sleep(rng.uniform(0.0, 4.0 * save_s))
        os.kill(child.pid, signal.SIGKILL)
        child.wait()
        child.stdout.close()
        assert path.read_bytes() in versions, f"trial {trial}: the file is neither model"
        vdtex.Model.load(path)  # and it loads
        left += bool(temporaries(folder, path.name))
        # The next save removes what the killed one left.
        vdtex.Model.load(old).save(path)
        assert temporaries(folder, path.name) == [], f"trial {trial}"
    # The kills landed inside saves (where a temporary was being written), not only between them.
    assert left >= max(1, TRIALS // 10), f"only {left} of {TRIALS} kills caught a save in the act"
    print(f"{TRIALS} kills, {left} in the act of saving")
