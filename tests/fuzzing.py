"""Mutation fuzzing of every reader of outside bytes (issue 14): the `.vdt` loader, COLMAP text and
binary models, ``transforms.json``, OBJ, and PNG/JPEG/EXR through ``read_image``.

Each target starts from small valid files (made here, so nothing outside the repository is needed),
mutates one of them per execution (bit flips, special bytes, inserted, deleted, repeated or cut
ranges, and for text files numbers swapped for NaN, infinities, huge or negative values, lines
dropped or repeated) and calls the reader. A finding is an exception that is not a vdtex error, an
``OSError`` or a ``ValueError`` (what the docs promise for bad input), a result holding a
non-finite number, or an execution slower than ``HANG_S``. Deterministic for a seed.

    python tests/fuzzing.py --execs 1000000     # the long run (bash scripts/dev fuzz)
    python tests/fuzzing.py --seconds 10 vdt    # one target for a while
"""

from __future__ import annotations

import argparse
import json
import math
import random
import re
import shutil
import struct
import sys
import tempfile
import time
import traceback
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from conftest import sphere_mesh
from test_eval import quaternion

import vdtex

HANG_S = 5.0
ALLOWED = (vdtex.VdtexError, OSError, ValueError)
SPECIAL_BYTES = (0, 1, 0x7F, 0x80, 0xFF)
SPECIAL_NUMBERS = ("nan", "inf", "-inf", "-1", "0", "-0", "1e308", "1e-320", "99999999999999999999", "1e39", "")
NUMBER = re.compile(rb"-?\d+(\.\d+)?(e-?\d+)?")
SIZE = (8, 6)


@dataclass
class Target:
    """Seed files (name → bytes) in a folder, which of them to mutate, and the read."""

    name: str
    files: dict[str, bytes]
    mutable: list[str]
    read: Callable[[Path], object]
    text: bool = False


@dataclass
class Report:
    execs: dict[str, int] = field(default_factory=dict)
    accepted: dict[str, int] = field(default_factory=dict)
    findings: list[str] = field(default_factory=list)
    slowest: float = 0.0


def finite(value: object) -> bool:
    """Whether every number in a reader's result is finite."""
    if isinstance(value, np.ndarray):
        return value.dtype.kind not in "fc" or bool(np.isfinite(value).all())
    if isinstance(value, float):
        return math.isfinite(value)
    if isinstance(value, (list, tuple)):
        return all(finite(v) for v in value)
    if isinstance(value, vdtex.Camera):
        return finite([value.K, value.R, value.t])
    if isinstance(value, vdtex.io.ViewRecord):
        return finite(value.camera)  # (its photo is read by the image targets)
    return True


def mutate(data: bytes, rng: random.Random, text: bool) -> bytes:
    b = bytearray(data)
    for _ in range(rng.choice((1, 1, 2, 3, 4))):
        op = rng.randrange(8 if text else 6)
        n = len(b)
        i = rng.randrange(n + 1) if n else 0
        if op == 0 and n:
            b[min(i, n - 1)] ^= 1 << rng.randrange(8)
        elif op == 1 and n:
            b[min(i, n - 1)] = rng.choice(SPECIAL_BYTES)
        elif op == 2:
            b[i:i] = bytes(rng.randrange(256) for _ in range(rng.choice((1, 2, 4, 8))))
        elif op == 3 and n:
            del b[i : i + rng.choice((1, 2, 4, 16, 64))]
        elif op == 4 and n:
            j = min(n, i + rng.choice((1, 4, 16, 64)))
            b[j:j] = b[i:j] * rng.choice((1, 2, 8))
        elif op == 5:
            del b[i:]
        elif op == 6:
            numbers = list(NUMBER.finditer(bytes(b)))
            if numbers:
                m = rng.choice(numbers)
                b[m.start() : m.end()] = rng.choice(SPECIAL_NUMBERS).encode()
        elif op == 7:
            lines = bytes(b).split(b"\n")
            k = rng.randrange(len(lines))
            if rng.random() < 0.5:
                del lines[k]
            else:
                lines.insert(k, lines[k])
            b = bytearray(b"\n".join(lines))
    return bytes(b)


def run(targets: list[Target], execs: int | None, seconds: float | None, seed: int = 1) -> Report:
    """Mutates and reads in turn over the targets until `execs` executions or `seconds` pass."""
    rng = random.Random(seed)
    report = Report(execs={t.name: 0 for t in targets}, accepted={t.name: 0 for t in targets})
    t_end = time.perf_counter() + seconds if seconds is not None else math.inf
    done = 0
    with tempfile.TemporaryDirectory(prefix="vdtex-fuzz-") as tmp, warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a reader's warnings about what it repaired are fine
        folders = {}
        for t in targets:
            folders[t.name] = Path(tmp) / t.name
            write(folders[t.name], t.files)
            t.read(folders[t.name])  # the seed itself reads
        while (execs is None or done < execs) and time.perf_counter() < t_end:
            t = targets[done % len(targets)]
            folder = folders[t.name]
            victim = rng.choice(t.mutable)
            data = mutate(t.files[victim], rng, t.text)
            (folder / victim).write_bytes(data)
            t0 = time.perf_counter()
            try:
                result = t.read(folder)
                if not finite(result):
                    report.findings.append(f"{t.name}: a non-finite result accepted from {victim} {data[:200]!r}")
                report.accepted[t.name] += 1
            except ALLOWED:
                pass
            except Exception as e:  # a finding: any other exception
                report.findings.append(
                    f"{t.name}: {type(e).__name__}: {e} from {victim} {data[:200]!r}\n"
                    + "".join(traceback.format_exc(limit=-3))
                )
            elapsed = time.perf_counter() - t0
            report.slowest = max(report.slowest, elapsed)
            if elapsed > HANG_S:
                report.findings.append(f"{t.name}: {elapsed:.1f} s on {victim} {data[:200]!r}")
            (folder / victim).write_bytes(t.files[victim])
            report.execs[t.name] += 1
            done += 1
    return report


def write(folder: Path, files: dict[str, bytes]) -> None:
    for name, data in files.items():
        (folder / name).parent.mkdir(parents=True, exist_ok=True)
        (folder / name).write_bytes(data)


def targets() -> list[Target]:
    """The seed files of every target, made once (a model is built and saved for `.vdt`)."""
    tmp = Path(tempfile.mkdtemp(prefix="vdtex-fuzz-seed-"))
    try:
        return _targets(tmp)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _targets(tmp: Path) -> list[Target]:
    cams = [
        vdtex.Camera.look_at((3 * math.sin(a), 0.4, 3 * math.cos(a)), (0, 0, 0), fov_y_deg=45.0, size=SIZE)
        for a in (0.0, 1.5)
    ]
    photo = (np.random.default_rng(0).random((SIZE[1], SIZE[0], 3)) * 255).astype(np.uint8)
    images: dict[str, bytes] = {}
    for ext in ("png", "jpg", "exr"):
        path = tmp / f"photo.{ext}"
        if ext == "jpg":
            from PIL import Image

            Image.fromarray(photo).save(path, quality=90)
        else:
            vdtex.save_image(path, photo if ext == "png" else photo.astype(np.float32) / 255)
        images[f"photo.{ext}"] = path.read_bytes()
    png = {f"images/{i:03d}.png": images["photo.png"] for i in range(2)}

    # COLMAP text and binary.
    k = cams[0].K
    intrinsics = (k[0, 0], k[1, 1], k[0, 2], k[1, 2])
    cameras_txt = f"1 PINHOLE {SIZE[0]} {SIZE[1]} " + " ".join(repr(float(x)) for x in intrinsics) + "\n"
    lines, bin_images = [], struct.pack("<Q", len(cams))
    for i, c in enumerate(cams):
        q = quaternion(c.R)
        pose = " ".join(repr(float(x)) for x in (*q, *c.t.tolist()))
        lines += [f"{i + 1} {pose} 1 {i:03d}.png", "1.0 2.0 -1"]
        bin_images += struct.pack("<I4d3dI", i + 1, *q, *c.t.tolist(), 1) + f"{i:03d}.png".encode() + b"\0"
        bin_images += struct.pack("<Q", 1) + struct.pack("<ddq", 1.0, 2.0, -1)
    bin_cameras = struct.pack("<Q", 1) + struct.pack("<IiQQ", 1, 1, *SIZE) + struct.pack("<4d", *intrinsics)

    # transforms.json (OpenGL camera axes).
    frames = []
    for i, c in enumerate(cams):
        c2w = np.eye(4)
        c2w[:3, :3] = c.R.T @ np.diag([1.0, -1.0, -1.0])
        c2w[:3, 3] = c.position
        frames.append({"file_path": f"images/{i:03d}.png", "transform_matrix": c2w.tolist()})
    meta = {"fl_x": k[0, 0], "fl_y": k[1, 1], "cx": k[0, 2], "cy": k[1, 2], "w": SIZE[0], "h": SIZE[1]}
    transforms = json.dumps({**meta, "frames": frames}, indent=1).encode()

    # OBJ and a saved model.
    v, f = sphere_mesh(6, 8)
    faces = ("f " + " ".join(str(i + 1) for i in face) for face in f)
    obj = "\n".join([*(f"v {x:.6g} {y:.6g} {z:.6g}" for x, y, z in v), *faces])
    model = vdtex.Model(vdtex.Surface(v, f, layers=2), hemisphere=2)
    model.add_view(photo, cams[0])
    model.add_view(photo, cams[1], kind="dependent", extreme_points="auto")
    model.build().save(tmp / "m.vdt")
    small = vdtex.Camera.look_at((0, 0, 3), (0, 0, 0), fov_y_deg=45.0, size=(16, 12))

    def load_model(d: Path) -> object:
        m = vdtex.Model.load(d / "m.vdt")
        return m.render(small)

    def surface(d: Path) -> object:
        s = vdtex.Surface.from_obj(d / "mesh.obj", layers=1)
        return s.evaluate(np.zeros(1, np.uint32), np.full((1, 2), 0.5))

    return [
        Target("vdt", {"m.vdt": (tmp / "m.vdt").read_bytes()}, ["m.vdt"], load_model),
        Target(
            "colmap-text",
            {"sparse/cameras.txt": cameras_txt.encode(), "sparse/images.txt": "\n".join([*lines, ""]).encode(), **png},
            ["sparse/cameras.txt", "sparse/images.txt"],
            lambda d: vdtex.io.read_colmap(d / "sparse", d / "images"),
            text=True,
        ),
        Target(
            "colmap-binary",
            {"sparse/cameras.bin": bin_cameras, "sparse/images.bin": bin_images, **png},
            ["sparse/cameras.bin", "sparse/images.bin"],
            lambda d: vdtex.io.read_colmap(d / "sparse", d / "images"),
        ),
        Target(
            "transforms",
            {"transforms.json": transforms, **png},
            ["transforms.json"],
            lambda d: vdtex.io.read_transforms(d / "transforms.json"),
            text=True,
        ),
        Target("obj", {"mesh.obj": obj.encode()}, ["mesh.obj"], surface, text=True),
        *(
            Target(
                f"image-{ext}",
                {f"photo.{ext}": images[f"photo.{ext}"]},
                [f"photo.{ext}"],
                lambda d, ext=ext: vdtex.read_image(d / f"photo.{ext}"),
            )
            for ext in ("png", "jpg", "exr")
        ),
    ]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("targets", nargs="*", help="target names (default: all)")
    p.add_argument("--execs", type=int, help="executions in all")
    p.add_argument("--seconds", type=float, help="stop after this long")
    p.add_argument("--seed", type=int, default=1)
    args = p.parse_args()
    chosen = [t for t in targets() if not args.targets or t.name in args.targets]
    t0 = time.perf_counter()
    r = run(chosen, args.execs, args.seconds if args.execs is None or args.seconds else None, args.seed)
    total = sum(r.execs.values())
    took = time.perf_counter() - t0
    print(f"{total} executions in {took:.0f} s, {len(r.findings)} findings, slowest {r.slowest:.3f} s")
    for name, n in r.execs.items():
        print(f"  {name:<14} {n:>9} executions, {r.accepted[name]:>7} accepted")
    for finding in r.findings[:20]:
        print(finding)
    sys.exit(1 if r.findings else 0)


if __name__ == "__main__":
    main()
