"""Numbers out of range name their parameter and its range (issue 14): an InputError, which is both
a ValueError and a VdtexError — not PyO3's "out of range integral type conversion attempted"."""

from __future__ import annotations

import pickle

import numpy as np
import pytest
from conftest import sphere_mesh

import vdtex
from vdtex.errors import InputError


@pytest.fixture(scope="module")
def built():
    s = vdtex.Surface(*sphere_mesh(8, 8), layers=2)
    cam = vdtex.Camera.look_at((0, 0, 3), (0, 0, 0), fov_y_deg=45, size=(32, 24))
    m = vdtex.Model(s)
    m.add_view(np.full((24, 32, 3), 0.5, np.float32), cam)
    return s, cam, m.build()


CASES = {
    "hemisphere 2**40": (lambda s, c, m: vdtex.Model(s, hemisphere=2**40), r"hemisphere must be in 2..=32, got 10995"),
    "hemisphere -1": (lambda s, c, m: vdtex.Model(s, hemisphere=-1), r"hemisphere must be in 2..=32, got -1"),
    "supersample": (lambda s, c, m: vdtex.Model(s, supersample=-1), r"supersample must be in 1..=4"),
    "texels_per_cell": (lambda s, c, m: vdtex.Model(s, texels_per_cell=2**40), r"texels_per_cell must be in 1..="),
    "memory_limit": (lambda s, c, m: vdtex.Model(s, memory_limit=-1), r"memory_limit \(bytes\) must be in 1..="),
    "dependent_layers": (
        lambda s, c, m: vdtex.Model(s, dependent_layers=-1),
        r"dependent_layers must be in 0..=12, got -1",
    ),
    "dependent_layers above L": (
        lambda s, c, m: vdtex.Model(s, dependent_layers=3),
        r"dependent_layers must be in 0..=2 \(the surface's layers\), got 3",
    ),
    "threads -1": (lambda s, c, m: m.render(c, threads=-1), r"threads must be in 1..=4096, got -1"),
    "threads 2**70": (lambda s, c, m: m.texture(c, threads=2**70), r"threads must be in 1..=4096"),
    "size": (lambda s, c, m: m.render(c, size=(2**33, 4)), r"size \(width\) must be in 1..=1048576, got 8589934592"),
    "layer": (lambda s, c, m: m.layer(-1), r"k \(layer\) must be in 0..=2, got -1"),
    "layer 2**70": (lambda s, c, m: m.provenance_counts(2**70), r"k \(layer\) must be in 0..=2"),
    "max_tile": (lambda s, c, m: vdtex.rasterize(s, c, max_tile=-5), r"max_tile must be in 1..=65536, got -5"),
    "rasterize supersample": (lambda s, c, m: vdtex.rasterize(s, c, supersample=2**40), r"supersample must be in"),
    "surface layers": (lambda s, c, m: vdtex.Surface(*sphere_mesh(8, 8), layers=-1), r"layers must be in 0..=12"),
    "cell_colors": (lambda s, c, m: m.views[0].cell_colors(-1), r"k \(layer\) must be in 0..="),
}


@pytest.mark.parametrize("case", list(CASES))
def test_out_of_range_numbers_name_their_parameter(built, case) -> None:
    call, match = CASES[case]
    with pytest.raises(InputError, match=match) as info:
        call(*built)
    assert isinstance(info.value, ValueError) and isinstance(info.value, vdtex.VdtexError)


def test_a_render_too_large_to_hold_is_refused_before_it_is_made(built) -> None:
    s, cam, m = built
    side = 1 << 20  # 16 TiB of float RGBA pixels
    with pytest.raises(vdtex.MemoryLimitError, match=rf"rendering {side}×{side} .*; render a smaller size"):
        m.render(cam, size=(side, side))
    assert m.render(cam, size=(64, 48)).shape == (48, 64, 4)
    huge = vdtex.Camera.look_at((0, 0, 3), (0, 0, 0), fov_y_deg=45, size=(side, side))
    with pytest.raises(vdtex.MemoryLimitError, match=rf"the {side}×{side} id buffer needs about .*a smaller camera"):
        vdtex.rasterize(s, huge, supersample=1)


def test_a_texture_atlas_too_large_to_hold_is_refused_before_it_is_made(built) -> None:
    s, cam, _ = built
    # 240 cells of 1024² texels: 252 million texels, about 57 GiB with what textures keep per texel.
    if _available_bytes() > 64 << 30:
        pytest.skip("this machine could hold the atlas")
    m = vdtex.Model(s, texels_per_cell=1022)
    m.add_view(np.full((24, 32, 3), 0.5, np.float32), cam)
    m.build()
    match = r"16384×16384 texture atlas \(texels_per_cell = 1022\) needs about .*use a smaller texels_per_cell"
    with pytest.raises(vdtex.MemoryLimitError, match=match):
        m.render(cam)


def _available_bytes() -> int:
    with open("/proc/meminfo") as f:
        for line in f:
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024
    return 0


def test_input_errors_from_the_core_are_the_same_class_and_pickle(built) -> None:
    s, cam, m = built
    with pytest.raises(InputError, match="mode must be one of"):
        m.render(cam, "everything")  # type: ignore[arg-type]
    with pytest.raises(InputError, match='partition must be "nearest", "ulr", "delaunay" or "fit"') as info:
        vdtex.Model(s, partition="closest")  # type: ignore[arg-type]  # checked by the core
    e = info.value
    assert type(e) is vdtex.InputError and e.__module__ == "vdtex.errors"
    back = pickle.loads(pickle.dumps(e))
    assert type(back) is InputError and str(back) == str(e)


def test_integers_must_be_integers(built) -> None:
    s, cam, m = built
    with pytest.raises(TypeError, match="threads must be an integer, got 1.5"):
        m.render(cam, threads=1.5)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="supersample must be an integer, got True"):
        vdtex.Model(s, supersample=True)
    assert vdtex.Model(s, hemisphere=np.int64(4)).hemisphere == 4


def test_string_vertices_say_vertices(built) -> None:
    _, cam, m = built
    with pytest.raises(InputError, match=r"vertices must be an array of numbers .*could not convert string"):
        m.render(cam, vertices=[["a", "b", "c"]])


def test_nan_uv_is_refused_where_it_cannot_be_clamped(built) -> None:
    s, _, _ = built
    with pytest.raises(InputError, match=r"uv must be finite .* at row 1"):
        s.evaluate([0, 0], [[0.5, 0.5], [np.nan, 0.5]])
    with pytest.raises(InputError, match=r"uv must be finite"):
        s.cell_keys(1, [0], [[0.5, np.inf]])
    p, _, _ = s.evaluate([0], [[2.0, -1.0]])  # finite values outside [0, 1]² are clamped
    assert np.isfinite(p).all()


def test_a_camera_that_sees_nothing_warns(built) -> None:
    s, _, _ = built
    away = vdtex.Camera.look_at((0, 0, 3), (0, 0, 6), fov_y_deg=45, size=(32, 24))
    m = vdtex.Model(s)
    with pytest.warns(vdtex.ViewWarning, match=r"the camera at \(0, 0, 3\) sees none of the surface"):
        v = m.add_view(np.full((24, 32, 3), 0.5, np.float32), away)
    assert v.num_samples == 0


@pytest.mark.parametrize(
    ("scale", "says"), [(1e25, "its cameras down"), (1e11, "coordinate of 1e11"), (1e-12, "spans only 2e-12")]
)
def test_scales_single_precision_cannot_handle_are_mesh_errors(scale: float, says: str) -> None:
    """Coordinates of 1e25 rendered every pixel NaN, 1e11 some, and at 1e10 the camera depth drifted; a
    mesh 1e-12 across lost its faces with a message about zero areas. Each says what is wrong and what
    to do."""
    v, f = sphere_mesh(8, 8)
    with pytest.raises(vdtex.MeshError, match=says):
        vdtex.Surface(np.asarray(v) * scale, f, layers=2)


def test_scales_that_are_accepted_render_as_at_unit_scale() -> None:
    v, f = sphere_mesh(8, 8)

    def seen(scale: float) -> tuple[float, np.ndarray]:
        m = vdtex.Model(vdtex.Surface(np.asarray(v) * scale, f, layers=2))
        cam = vdtex.Camera.look_at((0, 0, 3 * scale), (0, 0, 0), fov_y_deg=45, size=(32, 24))
        m.add_view(np.full((24, 32, 3), 0.5, np.float32), cam)
        return m.build().camera_depth(cam), m.render(cam)

    depth, image = seen(1.0)
    for scale in (1e9, 1e-7):
        d, im = seen(scale)
        assert abs(d - depth) < 1e-5, (scale, d, depth)
        assert np.isfinite(im).all() and np.abs(im - image).max() < 1e-3, scale
