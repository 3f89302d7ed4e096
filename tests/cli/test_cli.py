"""The vdtex command line, end to end and in process (``vdtex.cli.main``), on a small capture
made here: a sphere mesh, a COLMAP text model of eight cameras, procedural photos and masks."""

from __future__ import annotations

import io
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from test_eval import SIZE, write_scene

import vdtex
from vdtex.cli import main
from vdtex.progress import StageBars, progress_callback

COMMANDS = ("demo", "build", "render", "export", "eval", "info", "gpu")


def run(capsys: pytest.CaptureFixture[str], *args: object) -> tuple[int, str, str]:
    code = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, err


def assert_one_line_error(code: int, err: str, command: str, *, status: int = 1, contains: str = "") -> None:
    assert code == status, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"vdtex {command}: error: "), err
    assert "Traceback" not in err
    assert contains in lines[0], err


@pytest.fixture(scope="module")
def scene(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    return write_scene(tmp_path_factory.mktemp("cli_scene"))


def capture_args(scene: dict[str, Path], masks: bool = True) -> list[str]:
    args = ["--colmap", str(scene["sparse"]), "--images", str(scene["images"]), "--mesh", str(scene["mesh.obj"])]
    return [*args, "--masks", str(scene["masks"])] if masks else args


@pytest.fixture(scope="module")
def model_file(scene: dict[str, Path], tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("cli_model") / "sub" / "sphere.vdt"
    code = main(["-q", "build", *capture_args(scene), "--layers", "3", "--dependent", "2,005.png", "-o", str(path)])
    assert code == 0
    return path


# ----- help and argument errors ----------------------------------------------------------------


def test_help_of_every_command(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, "--help")
    assert code == 0
    for c in COMMANDS:
        assert c in out
    for c in COMMANDS:
        code, out, _ = run(capsys, c, "--help")
        assert code == 0 and out.startswith(f"usage: vdtex {c}"), out
    _, out, _ = run(capsys, "export", "--help")
    assert "look_at:EX,EY,EZ[:TX,TY,TZ[:UX,UY,UZ]]" in out and "colmap:SPARSE:NAME" in out


def test_entry_point_runs_as_module() -> None:
    r = subprocess.run([sys.executable, "-m", "vdtex", "--help"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and "usage: vdtex" in r.stdout


def test_argument_errors_are_one_line(capsys: pytest.CaptureFixture[str], scene: dict[str, Path]) -> None:
    code, _, err = run(capsys, "nonsense")
    assert code == 2 and err.strip().startswith("vdtex: error: argument COMMAND: invalid choice"), err
    cases = [
        (["render", "m.vdt", "--orbit", "4", "--size", "64by48", "-o", "x"], "render", "--size"),
        (["render", "m.vdt", "--orbit", "4", "--size", "0x48", "-o", "x"], "render", "--size"),
        (["render", "m.vdt", "--orbit", "4", "--mode", "shiny", "-o", "x"], "render", "--mode"),
        (["render", "m.vdt", "-o", "x"], "render", "--colmap"),
        (["render", "m.vdt", "--orbit", "zero", "-o", "x"], "render", "--orbit"),
        (["render", "m.vdt", "--orbit", "4", "--up", "0,0,0", "-o", "x"], "render", "non-zero direction"),
        (["build", *capture_args(scene), "-o", "m.vdt", "--layers", "x"], "build", "--layers"),
        (["build", *capture_args(scene), "-o", "m.vdt", "--supersample", "9"], "build", "--supersample"),
        (["build", "--images", "i", "--mesh", "m.obj", "-o", "m.vdt"], "build", "--colmap"),
        (["eval", *capture_args(scene), "--holdout", "1"], "eval", "--holdout"),
        (["export", "m.vdt", "-o", "x"], "export", "--camera"),
    ]
    for args, command, contains in cases:
        code, out, err = run(capsys, *args)
        assert_one_line_error(code, err, command, status=2, contains=contains)
        assert out == ""


def test_input_errors_are_one_line(capsys: pytest.CaptureFixture[str], scene: dict[str, Path], tmp_path: Path) -> None:
    corrupt = tmp_path / "corrupt.vdt"
    corrupt.write_bytes(b"VDTEX\0" + bytes(range(256)) * 4)
    missing = tmp_path / "missing"
    cases = [
        (["build", *capture_args(scene)[:-4], "--mesh", missing / "mesh.obj", "-o", tmp_path / "m.vdt"], "build"),
        (["build", "--colmap", scene["sparse"], "--mesh", scene["mesh.obj"], "-o", tmp_path / "m.vdt"], "build"),
        (
            ["build", "--colmap", missing, "--images", scene["images"], "--mesh", scene["mesh.obj"], "-o", "m.vdt"],
            "build",
        ),
        (["build", *capture_args(scene), "--dependent", "nope.png", "-o", tmp_path / "m.vdt"], "build"),
        (["build", *capture_args(scene), "--dependent", "8", "-o", tmp_path / "m.vdt"], "build"),
        (["build", *capture_args(scene), "--holdout", "1", "-o", tmp_path / "m.vdt"], "build"),
        (["build", *capture_args(scene), "-o", tmp_path], "build"),
        (["build", "--transforms", missing / "t.json", "--mesh", scene["mesh.obj"], "-o", "m.vdt"], "build"),
        (["render", missing / "m.vdt", "--orbit", "3", "-o", tmp_path / "r"], "render"),
        (["render", corrupt, "--orbit", "3", "-o", tmp_path / "r"], "render"),
        (["render", corrupt, "--colmap", missing, "-o", tmp_path / "r"], "render"),
        (["info", missing / "m.vdt"], "info"),
        (["info", corrupt], "info"),
        (["info", tmp_path], "info"),
        (["export", corrupt, "--camera", "look_at:1,2", "-o", tmp_path / "e"], "export"),
        (["export", corrupt, "--camera", "orbit:3", "-o", tmp_path / "e"], "export"),
        (["export", corrupt, "--camera", f"colmap:{scene['sparse']}:nope.png", "-o", tmp_path / "e"], "export"),
        (["export", corrupt, "--camera", "look_at:0,0,3", "-o", tmp_path / "e"], "export"),
        (["eval", *capture_args(scene)[:4], "--mesh", scene["mesh.obj"], "--masks", missing], "eval"),
    ]
    for args, command in cases:
        code, out, err = run(capsys, *args)
        assert_one_line_error(code, err, command)
    # The quiet flag silences chatter, not errors; it goes before or after the command.
    for args in (["-q", "info", corrupt], ["info", "-q", corrupt]):
        code, out, err = run(capsys, *args)
        assert_one_line_error(code, err, "info")
        assert out == ""
    assert not (tmp_path / "m.vdt").exists()


def test_progress_bars_show_one_line_per_stage() -> None:
    s = io.StringIO()
    bar = StageBars(s)
    for i in range(3):
        bar("adding views", i + 1, 3)
    bar("independent", 0, 1)  # a stage that never reports its end is shown complete
    bar("done", 1, 1)
    bar.close()  # nothing more
    # tqdm redraws a line in place with \r; what stays on screen is each line's last drawing.
    lines = [line.split("\r")[-1] for line in s.getvalue().split("\n") if line.strip()]
    assert len(lines) == 2, lines
    assert lines[0].startswith("adding views") and "3/3" in lines[0] and "100%" in lines[0]
    assert lines[1].startswith("independent") and "1/1" in lines[1]
    assert progress_callback(True).__class__ is StageBars and progress_callback(False) is None


def test_a_capture_with_no_photos_says_so(
    capsys: pytest.CaptureFixture[str], scene: dict[str, Path], tmp_path: Path
) -> None:
    """A COLMAP model (or transforms.json) that lists no images names itself, rather than blaming
    --holdout or the build."""
    empty = tmp_path / "sparse"
    empty.mkdir()
    shutil.copy(scene["sparse"] / "cameras.txt", empty / "cameras.txt")
    (empty / "images.txt").write_text("# no images\n")
    frames = tmp_path / "transforms.json"
    frames.write_text(json.dumps({"fl_x": 50, "fl_y": 50, "cx": 32, "cy": 24, "w": 64, "h": 48, "frames": []}))
    capture = ["--colmap", empty, "--images", scene["images"], "--mesh", scene["mesh.obj"]]
    for command, args in [
        ("build", [*capture, "-o", tmp_path / "m.vdt"]),
        ("eval", [*capture, "-o", tmp_path / "ev"]),
        ("build", ["--transforms", frames, "--mesh", scene["mesh.obj"], "-o", tmp_path / "m.vdt"]),
        ("eval", [*capture_args(scene), "--heldout-colmap", empty, "--heldout-images", scene["images"]]),
    ]:
        code, _, err = run(capsys, command, *args)
        assert_one_line_error(code, err, command)
        # (transforms.json's reader refuses empty frames itself.)
        assert ("frames' is empty" if "--transforms" in args else "lists no photos") in err, err
        assert str(frames if "--transforms" in args else empty) in err and "holdout" not in err, err
    assert not (tmp_path / "m.vdt").exists()


def test_a_photo_that_cannot_be_read_fails_the_build_by_name_and_writes_no_file(
    capsys: pytest.CaptureFixture[str], scene: dict[str, Path], tmp_path: Path
) -> None:
    """`vdtex build` streams the photos (none kept in memory): one that cannot be decoded stops
    it with that photo's path, and no model file is left, not even a partial one."""
    images = tmp_path / "images"
    shutil.copytree(scene["images"], images)
    (images / "003.png").write_bytes(b"not a png at all")
    out = tmp_path / "m.vdt"
    args = ["--colmap", scene["sparse"], "--images", images, "--masks", scene["masks"], "--mesh", scene["mesh.obj"]]
    code, _, err = run(capsys, "build", "-q", *args, "--dependent", "all", "-o", out)
    assert_one_line_error(code, err, "build", contains=str(images / "003.png"))
    assert not out.exists() and [p.name for p in tmp_path.iterdir()] == ["images"]


# ----- commands ----------------------------------------------------------------------------------


def test_eval_prints_scores_and_writes_side_by_sides(
    capsys: pytest.CaptureFixture[str], scene: dict[str, Path], tmp_path: Path
) -> None:
    out_dir = tmp_path / "ev"
    code, out, err = run(capsys, "eval", *capture_args(scene), "--holdout", "4", "--layers", "3", "-o", out_dir)
    assert code == 0, err
    lines = out.splitlines()
    assert "PSNR dB" in lines[0] and "SSIM" in lines[0]
    rows = {t[1]: t[2:] for t in (line.split() for line in lines[1:3])}
    assert set(rows) == {"000.png", "004.png"}
    mean = lines[3].split()
    assert mean[0] == "mean"
    rows["mean"] = mean[1:]
    for name in ("000.png", "004.png", "mean"):
        assert float(rows[name][0]) > 22.0 and 0.8 < float(rows[name][1]) <= 1.0, out
    assert "adding views" in err and "rendering" in err  # progress on stderr
    assert sorted(p.name for p in out_dir.iterdir()) == ["000_000.png", "004_004.png", "scores.csv"]
    csv = (out_dir / "scores.csv").read_text().splitlines()
    assert csv[0].startswith("index,name,psnr_db,ssim") and len(csv) == 3
    # -q: the table still prints, the progress does not
    code, out, err = run(capsys, "-q", "eval", *capture_args(scene), "--holdout", "4", "--layers", "2", "-o", out_dir)
    assert code == 0 and err == "" and out.count("\n") == 4


def test_eval_on_a_separate_held_out_set_scores_what_holdout_scores(
    capsys: pytest.CaptureFixture[str], scene: dict[str, Path], tmp_path: Path
) -> None:
    """`--heldout-colmap/--heldout-images`: the capture's views 0 and 4 as a COLMAP model of their
    own, the others as the capture, score exactly what `--holdout 4` scores on the whole."""
    lines = (scene["sparse"] / "images.txt").read_text().splitlines()
    pairs = [lines[i : i + 2] for i in range(1, len(lines), 2)]
    held = ("000.png", "004.png")
    for name, want in (("train", False), ("held", True)):
        (tmp_path / name).mkdir()
        shutil.copy(scene["sparse"] / "cameras.txt", tmp_path / name / "cameras.txt")
        chosen = [line for pair in pairs if (pair[0].split()[-1] in held) == want for line in pair]
        (tmp_path / name / "images.txt").write_text("\n".join(["# subset", *chosen]) + "\n")
    common = ["--mesh", scene["mesh.obj"], "--masks", scene["masks"], "--layers", "3", "--dependent", "all"]

    def scores(*args: object) -> dict[str, tuple[str, str]]:
        code, out, err = run(capsys, "-q", "eval", *args, *common, "-o", tmp_path / "out")
        assert code == 0, err
        rows = [line.split() for line in out.splitlines()[1:]]  # "# view PSNR SSIM …", "mean PSNR SSIM"
        return {t[0]: (t[1], t[2]) for t in (r if r[0] == "mean" else r[1:] for r in rows)}

    whole = scores("--colmap", scene["sparse"], "--images", scene["images"], "--holdout", "4")
    apart = scores(
        "--colmap", tmp_path / "train", "--images", scene["images"],
        "--heldout-colmap", tmp_path / "held", "--heldout-images", scene["images"],
    )  # fmt: skip
    assert set(apart) == {"000.png", "004.png", "mean"} and apart == whole
    assert float(apart["mean"][0]) > 22.0
    # The held-out photos' folder is needed, and a held-out set without its model is an error.
    code, _, err = run(capsys, "-q", "eval", "--colmap", tmp_path / "train", "--images", scene["images"],
                       "--heldout-colmap", tmp_path / "held", *common)  # fmt: skip
    assert code != 0 and "--heldout-images" in err and err.count("\n") == 1, err


def test_eval_from_transforms_json(capsys: pytest.CaptureFixture[str], scene: dict[str, Path], tmp_path: Path) -> None:
    records = vdtex.io.read_colmap(scene["sparse"], scene["images"])
    frames = []
    for r in records:
        c2w = np.eye(4)
        c2w[:3, :3] = r.camera.R.T @ np.diag([1.0, -1.0, -1.0])  # OpenCV → OpenGL camera axes
        c2w[:3, 3] = r.camera.position
        frames.append({"file_path": f"images/{r.name}", "transform_matrix": c2w.tolist()})
    k = records[0].camera.K
    meta = {"fl_x": k[0, 0], "fl_y": k[1, 1], "cx": k[0, 2], "cy": k[1, 2], "w": SIZE[0], "h": SIZE[1]}
    path = scene["sparse"].parent / "transforms.json"
    path.write_text(json.dumps({**meta, "frames": frames}))
    args = ["--transforms", path, "--mesh", scene["mesh.obj"], "--holdout", "4", "--layers", "2", "-o", tmp_path]
    code, out, err = run(capsys, "-q", "eval", *args)
    assert code == 0, err
    assert "images/000.png" in out and "images/004.png" in out


def test_demo(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    code, out, err = run(capsys, "demo", "--out", tmp_path / "demo")
    assert code == 0, err
    assert any(p.suffix == ".png" for p in (tmp_path / "demo").iterdir())
    code, out, err = run(capsys, "-q", "demo", "--out", "/proc/forbidden")
    assert_one_line_error(code, err, "demo")
    assert out == ""


def test_gpu(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, "gpu")
    assert code == 0 and out.startswith("name: ")


def test_build_prints_held_out_views_and_is_quiet_with_q(
    capsys: pytest.CaptureFixture[str], scene: dict[str, Path], tmp_path: Path
) -> None:
    path = tmp_path / "held.vdt"
    code, out, err = run(capsys, "build", *capture_args(scene), "--layers", "2", "--holdout", "4", "-o", path)
    assert code == 0, err
    assert "held out 2 of 8 views (index % 4 == 0): 000.png, 004.png" in out
    assert f"wrote {path}" in out and "6 views (6 independent)" in out
    assert "adding views" in err and "6/6" in err and "100%" in err
    assert path.is_file()
    code, out, err = run(capsys, "-q", "build", *capture_args(scene, masks=False), "--layers", "2", "-o", path)
    assert code == 0 and out == "" and err == ""


def test_info(capsys: pytest.CaptureFixture[str], model_file: Path) -> None:
    code, out, err = run(capsys, "info", model_file)
    assert code == 0, err
    assert "layers 0..3" in out
    assert "views     8 views (6 independent, 2 both)" in out
    assert "layers    hemisphere arrays up to layer" in out  # why the layers are what they are
    assert "002.png" in out and "005.png" in out
    lines = out.splitlines()
    # A capture rejects occluders: each photo's share of outlier pixels.
    views = [line for line in lines if ".png" in line]
    assert len(views) == 8 and all(" outliers " in line and "%" in line for line in views), views
    table = lines[lines.index("cells by provenance (% of the layer's cells, independent data):") + 2 :]
    rows = [line.split() for line in table if line.strip()[:1].isdigit()]
    assert [int(r[0]) for r in rows] == [0, 1, 2, 3]
    for r in rows:  # the fractions of each layer add up to 100 %
        assert sum(float(x.rstrip("%")) for x in r[2:]) == pytest.approx(100.0, abs=0.5)


def test_render_orbit_and_colmap(
    capsys: pytest.CaptureFixture[str], scene: dict[str, Path], model_file: Path, tmp_path: Path, monkeypatch
) -> None:
    orbit_dir = tmp_path / "orbit"
    monkeypatch.setattr("vdtex.cli.render.video_available", lambda: False)  # as without imageio-ffmpeg
    code, out, err = run(capsys, "render", model_file, "--orbit", "4", "--size", "64x48", "-o", orbit_dir)
    assert code == 0, err
    assert "rendering" in err and "orbit.gif" in out
    names = sorted(p.name for p in orbit_dir.glob("*.png"))
    assert names == [f"orbit_{i:03d}.png" for i in range(4)]
    assert sorted(p.name for p in orbit_dir.iterdir() if p.suffix != ".png") == ["orbit.gif"]
    for n in names:
        img = vdtex.read_image(orbit_dir / n)
        assert img.shape == (48, 64, 4) and 0.05 < (img[..., 3] > 0).mean() < 0.9
    monkeypatch.undo()

    colmap_dir = tmp_path / "colmap"
    code, out, err = run(capsys, "-q", "render", model_file, "--colmap", scene["sparse"], "-o", colmap_dir)
    assert code == 0 and out == "" and err == ""
    assert sorted(p.name for p in colmap_dir.iterdir()) == [f"{i:03d}.png" for i in range(8)]
    photo = vdtex.read_image(scene["images"] / "001.png")
    render = vdtex.read_image(colmap_dir / "001.png")
    covered = render[..., 3] > 128
    assert vdtex.eval.psnr(photo, render[..., :3], covered) > 25.0

    code, _, err = run(capsys, "render", model_file, "--colmap", scene["sparse"], "--size", "48x36", "-o", colmap_dir)
    assert code == 0, err
    assert vdtex.read_image(colmap_dir / "003.png").shape == (36, 48, 4)


def test_render_orbit_gif(capsys: pytest.CaptureFixture[str], model_file: Path, tmp_path: Path) -> None:
    from PIL import Image as pil

    code, _, err = run(capsys, "-q", "render", model_file, "--orbit", "3", "--size", "32x24", "-o", tmp_path)
    assert code == 0, err
    with pil.open(tmp_path / "orbit.gif") as gif:
        assert gif.n_frames == 3 and gif.size == (32, 24)


def test_export_obj_and_glb(
    capsys: pytest.CaptureFixture[str], scene: dict[str, Path], model_file: Path, tmp_path: Path
) -> None:
    code, _, err = run(capsys, "export", model_file, "--camera", "look_at:0,0.5,3", "-o", tmp_path / "obj")
    assert code == 0, err
    assert sorted(p.name for p in (tmp_path / "obj").iterdir()) == ["model.mtl", "model.obj", "model.png"]
    glb = tmp_path / "sphere.glb"
    code, _, err = run(
        capsys, "-q", "export", model_file, "--camera", f"colmap:{scene['sparse']}:001.png", "--mode", "dependent",
        "-o", glb,
    )  # fmt: skip
    assert code == 0, err
    assert glb.read_bytes()[:4] == b"glTF"
    code, _, err = run(
        capsys, "-q", "export", model_file, "--camera", "look_at:3,0,0:0,0,0:0,1,0", "--format", "glb",
        "--name", "side", "--size", "256x256", "-o", tmp_path / "g",
    )  # fmt: skip
    assert code == 0, err
    assert (tmp_path / "g" / "side.glb").is_file()
