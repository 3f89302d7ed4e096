"""The one settings type, ``vdtex.Settings`` (issue 24): its fields are the core's, each checked when
made, and every entry point, the command line, ``vdtex info`` and the model file take or show all
of them without naming them one by one."""

from __future__ import annotations

import dataclasses
import io
import re
import tokenize
import typing
from pathlib import Path

import numpy as np
import pytest
from conftest import sphere_mesh

import vdtex
from vdtex import _vdtex
from vdtex.cli import main
from vdtex.cli.parser import build_parser
from vdtex.errors import InputError, InputTypeError
from vdtex.settings import CAPTURE_AUTO, FIELDS, Settings

ROOT = Path(__file__).resolve().parents[1]

#: A value other than the default for every field (as the core holds it).
OTHER = {
    "hemisphere": 4,
    "supersample": 1,
    "unseen_color": (0.25, 0.5, 1.0),
    "texels_per_cell": 3,
    "lod_bias": -0.5,
    "dependent_strength": "report",
    "weighting": "uniform",
    "dependent_layers": 1,
    "memory_limit": 1 << 36,
    "partition": "delaunay",
    "exposure": "auto",
    "outliers": "reject",
}


@pytest.fixture(scope="module")
def surface() -> vdtex.Surface:
    return vdtex.Surface(*sphere_mesh(8, 8), layers=2)


def cam(azimuth: float) -> vdtex.Camera:
    a = np.radians(azimuth)
    return vdtex.Camera.look_at((3 * np.sin(a), 0.3, 3 * np.cos(a)), (0, 0, 0), fov_y_deg=45, size=(48, 36))


def strings_in(hint: object) -> set[str]:
    """The strings of every Literal in a type hint."""
    if isinstance(hint, str):
        return {hint}
    return {s for a in typing.get_args(hint) for s in strings_in(a)}


def test_the_python_fields_are_the_cores() -> None:
    names = [f.name for f in dataclasses.fields(Settings)]
    assert names == list(FIELDS) == [f["name"] for f in _vdtex.settings_fields()]
    assert set(OTHER) == set(FIELDS)
    hints = typing.get_type_hints(Settings)
    for name, f in FIELDS.items():
        assert getattr(Settings(), name) == f["default"], name
        literals = strings_in(hints[name])
        # An enum's names are its Literal; "auto" where the core or a capture allows it.
        want = set(f["names"]) | ({"auto"} if name in CAPTURE_AUTO else set())
        assert literals == want, name
        assert f["doc"] and "\n" not in f["doc"], name
        assert name in (Settings.__doc__ or "")


def test_the_report_and_capture_defaults() -> None:
    assert (
        Settings.report().changed()
        == vdtex.REPORT_RULES
        == {
            "lod_bias": 0.0,
            "dependent_strength": "report",
            "weighting": "uniform",
        }
    )
    assert Settings.capture().changed() == {
        "hemisphere": "auto",
        "supersample": "auto",
        "dependent_layers": "auto",
        "exposure": "auto",
        "outliers": "reject",
        "partition": "fit",
    }
    assert vdtex.DEFAULT_LOD_BIAS == Settings().lod_bias == 1.75


BAD = {
    "hemisphere 1": ({"hemisphere": 1}, InputError, r"hemisphere must be in 2..=32, got 1"),
    "hemisphere name": ({"hemisphere": "many"}, InputError, r'hemisphere must be an integer or "auto", got "many"'),
    "supersample bool": ({"supersample": True}, InputTypeError, r"supersample must be an integer, got True"),
    "supersample float": ({"supersample": 1.5}, InputTypeError, r"supersample must be an integer, got 1.5"),
    "lod_bias": ({"lod_bias": 9}, InputError, r"lod_bias \(layers\) must be in -4..=4, got 9"),
    "lod_bias nan": ({"lod_bias": float("nan")}, InputError, r"lod_bias \(layers\) must be in -4..=4, got NaN"),
    "colour": ({"unseen_color": (1, 2)}, InputTypeError, r"unseen_color must be \(r, g, b\), got \(1, 2\)"),
    "colour inf": ({"unseen_color": (1, 1e39, 0)}, InputError, r"unseen_color must be finite"),
    "strength": ({"dependent_strength": "strong"}, InputError, r'dependent_strength must be "normalised" or "report"'),
    "weighting": ({"weighting": 1}, InputTypeError, r'weighting must be "footprint" or "uniform", got 1'),
    "memory_limit": ({"memory_limit": 0}, InputError, r"memory_limit \(bytes\) must be in 1..="),
    "texels_per_cell": ({"texels_per_cell": 2**20}, InputError, r"texels_per_cell must be in 1..=65536"),
    "dependent_layers": ({"dependent_layers": 13}, InputError, r"dependent_layers must be in 0..=12, got 13"),
    "partition": ({"partition": "closest"}, InputError, r'partition must be "nearest", "ulr", "delaunay" or "fit"'),
    "exposure": ({"exposure": True}, InputTypeError, r'exposure must be "off" or "auto", got True'),
    "outliers": ({"outliers": "drop"}, InputError, r'outliers must be "keep" or "reject", got "drop"'),
    "unknown": ({"hemi": 4}, InputTypeError, r"there is no setting 'hemi'; the settings are hemisphere, "),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_settings_are_refused_when_made_naming_the_field(surface, case) -> None:
    values, error, says = BAD[case]
    for make in (lambda: Settings().replace(**values), lambda: vdtex.Model(surface, **values)):
        with pytest.raises(error, match=says):
            make()


def test_values_are_held_as_the_core_holds_them() -> None:
    s = Settings(hemisphere=np.int64(4), unseen_color=[0.1, 0.2, 0.3], lod_bias=None)
    assert s.hemisphere == 4 and type(s.hemisphere) is int
    assert s.unseen_color == tuple(float(np.float32(x)) for x in (0.1, 0.2, 0.3))
    assert s.lod_bias == 1.75  # None asks for the default
    assert Settings(dependent_strength="normalized").dependent_strength == "normalised"
    assert hash(s) == hash(Settings(**dict(s.items())))  # frozen, usable as a key


def test_keywords_fill_a_settings_and_override_one(surface) -> None:
    assert vdtex.Model(surface, hemisphere=4, weighting="uniform").settings == Settings(
        hemisphere=4, weighting="uniform"
    )
    m = vdtex.Model(surface, Settings.report(), hemisphere=4)
    assert m.settings == Settings.report().replace(hemisphere=4)
    assert m.hemisphere == 4
    with pytest.raises(InputTypeError, match="settings must be a vdtex.Settings, got dict"):
        vdtex.Model(surface, {"hemisphere": 4})  # type: ignore[arg-type]


def test_a_models_auto_fields_need_a_capture(surface) -> None:
    with pytest.raises(InputError, match=r'supersample="auto" is chosen from a capture\'s photos'):
        vdtex.Model(surface, Settings.capture())
    m = vdtex.Model(surface, hemisphere="auto")  # the core chooses n at each build
    assert m.settings.hemisphere == "auto" and m.hemisphere == 8


def test_every_field_survives_save_and_load(surface, tmp_path) -> None:
    s = Settings(**OTHER)
    m = vdtex.Model(surface, s)
    m.add_view(np.full((36, 48, 3), 0.6, np.float32), cam(0))
    m.add_view(np.full((36, 48, 3), 0.3, np.float32), cam(40), kind="dependent", extreme_points="auto")
    m.save(tmp_path / "m.vdt")
    # memory_limit is a limit of this process's builds, not of the model: a file does not keep it.
    assert vdtex.Model.load(tmp_path / "m.vdt").settings == s.replace(memory_limit=None)


def test_the_command_line_has_an_option_per_field_with_a_captures_defaults() -> None:
    parser = build_parser()
    for command in ("build", "eval"):
        sub = parser._subparsers._group_actions[0].choices[command]  # type: ignore[union-attr]
        dests = {a.dest: a for a in sub._actions}
        for name in FIELDS:
            option = "--" + name.replace("_", "-")
            assert dests[name].option_strings == [option], (command, name)
            assert dests[name].default == getattr(Settings.capture(), name)
            assert dests[name].help and FIELDS[name]["doc"][:20] in dests[name].help.replace("%%", "%")
    from vdtex.cli.args import model_options

    args = parser.parse_args(
        [
            "build", "--colmap", "s", "--images", "i", "--mesh", "m.obj", "-o", "o.vdt",
            "--hemisphere", "6", "--supersample", "auto", "--unseen-color", "1,0,0.5", "--lod-bias", "-1",
            "--dependent-strength", "report", "--weighting", "uniform", "--memory-limit", "8G",
            "--partition", "ulr", "--texels-per-cell", "5", "--dependent-layers", "2", "--exposure", "auto",
            "--outliers", "keep",
        ]
    )  # fmt: skip
    assert model_options(args) == {
        "layers": "auto",
        "settings": Settings(
            hemisphere=6, supersample="auto", unseen_color=(1, 0, 0.5), lod_bias=-1, dependent_strength="report",
            weighting="uniform", memory_limit=8 << 30, partition="ulr", texels_per_cell=5, dependent_layers=2,
            exposure="auto",
        ),
    }  # fmt: skip


@pytest.mark.parametrize(
    ("option", "value", "says"),
    [
        ("--hemisphere", "40", "expected an integer in 2..32, got 40"),
        ("--lod-bias", "5", "expected a number in -4..4, got '5'"),
        ("--weighting", "heavy", "invalid choice: 'heavy'"),
        ("--exposure", "on", "invalid choice: 'on'"),
        ("--unseen-color", "1,2", "expected three numbers X,Y,Z, got '1,2'"),
        ("--memory-limit", "lots", "expected a size such as 8G"),
    ],
)
def test_bad_options_are_one_line_errors(capsys, option, value, says) -> None:
    code = main(["build", "--colmap", "s", "--images", "i", "--mesh", "m.obj", "-o", "o.vdt", option, value])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1 and says in err and option in err, err


def test_info_shows_every_field_and_the_n_in_use(surface, tmp_path, capsys) -> None:
    m = vdtex.Model(surface, hemisphere="auto", lod_bias=0.5, partition="ulr")
    for az in (0, 50, 100):
        m.add_view(np.full((36, 48, 3), 0.5, np.float32), cam(az), kind="both", extreme_points="auto")
    m.save(tmp_path / "m.vdt")
    assert main(["info", str(tmp_path / "m.vdt")]) == 0
    out = capsys.readouterr().out
    line = next(x for x in out.splitlines() if x.startswith("settings  "))
    for name in FIELDS:
        assert f" {name} " in line, name
    n = vdtex.Model.load(tmp_path / "m.vdt").hemisphere
    assert f"hemisphere auto ({n}×{n})" in line and "lod_bias 0.5," in line and "partition ulr" in line
    assert "views     3 views (3 both)" in out


# ----- where the settings are named ----------------------------------------------------------

#: Files outside the core that name a field for a use of their own, not to pass it on. A field
#: that is only passed on (every entry point, the command line, info, the model file) is named in
#: python/vdtex/settings.py alone: adding one touches that file and the core.
USES = {
    "hemisphere": {"python/vdtex/model.py", "python/vdtex/cli/common.py", "python/vdtex/demo.py",
                   "python/vdtex/_vdtex.pyi", "rust/python/src/model.rs"},  # Model.hemisphere: the n in use
    "supersample": {"python/vdtex/capture.py", "python/vdtex/model.py", "python/vdtex/view.py",
                    "python/vdtex/raster.py", "python/vdtex/paint.py", "python/vdtex/plot.py",
                    "python/vdtex/demo.py", "python/vdtex/_vdtex.pyi", "rust/python/src/view.rs",
                    "rust/python/src/gpu.rs", "python/vdtex/distributed.py"},
    # "auto" resolved by a capture; a view's and a raster's own (on a cluster's workers too)
    "unseen_color": {"rust/python/src/model.rs"},  # the pyramid's, for materialised layers
    "texels_per_cell": {"python/vdtex/model.py", "rust/python/src/model.rs"},  # Model.texels_per_cell: the T in use
    "lod_bias": {"python/vdtex/model.py"},  # DEFAULT_LOD_BIAS
    "dependent_layers": {"python/vdtex/capture.py", "python/vdtex/layers.py",
                         "rust/python/src/model.rs"},  # "auto" resolved by a capture; LayerChoice
    "partition": {"python/vdtex/cli/export.py"},  # str.partition
    # a held-out photo's own exposure fitted when scoring; the pass a build on a cluster runs for it
    "exposure": {"python/vdtex/eval.py", "python/vdtex/distributed.py"},
    # each photo's share of outlier pixels, when rejected; the pass a build on a cluster runs for it
    "outliers": {"python/vdtex/cli/info.py", "python/vdtex/distributed.py"},
}  # fmt: skip


def names_in_python(path: Path) -> set[str]:
    """Identifiers, and strings that are one name (``"weighting"``, ``"--lod-bias"``); prose,
    docstrings and comments are not code that names a field."""
    out: set[str] = set()
    for t in tokenize.generate_tokens(io.StringIO(path.read_text(encoding="utf-8")).readline):
        if t.type == tokenize.NAME:
            out.add(t.string)
        elif t.type == tokenize.STRING:
            word = re.fullmatch(r"[rbuRBU]?(['\"])-{0,2}([A-Za-z_][A-Za-z_-]*)\1", t.string)
            if word:
                out.add(word.group(2).replace("-", "_"))
    return out


def names_in_rust(path: Path) -> set[str]:
    return set(re.findall(r"[A-Za-z_]\w*", re.sub(r"//[^\n]*", "", path.read_text(encoding="utf-8"))))


def test_a_setting_is_named_in_one_file_outside_the_core_plus_its_own_uses() -> None:
    files = [*sorted((ROOT / "python/vdtex").rglob("*.py")), ROOT / "python/vdtex/_vdtex.pyi"]
    scanned = {p: names_in_python(p) for p in files}
    scanned.update({p: names_in_rust(p) for p in sorted((ROOT / "rust/python/src").glob("*.rs"))})
    where = {name: {str(p.relative_to(ROOT)) for p, ns in scanned.items() if name in ns} for name in FIELDS}
    for name, found in where.items():
        assert "python/vdtex/settings.py" in found, name  # the scan sees the field's own line
        assert found - {"python/vdtex/settings.py"} == USES.get(name, set()), name
    # Settings that are only passed on, from the model to the file: one file outside the core.
    assert [n for n, found in where.items() if len(found) == 1] == ["dependent_strength", "weighting", "memory_limit"]
