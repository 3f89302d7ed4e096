"""The model file ``.vdt`` (DESIGN.md §8): a loaded model renders exactly like the saved one
without the source images; damaged, foreign and newer files are clear errors; writes are atomic."""

from __future__ import annotations

import hashlib
import importlib.util
import struct
import zlib
from pathlib import Path

import numpy as np
import pytest
from conftest import sphere_mesh

import vdtex

RED, GREEN, BLUE, WHITE = (1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0), (1.0, 1.0, 1.0)
MODES = ("full", "independent", "dependent", "coverage")
HEADER = 24  # magic, version, header CRC, payload length


def flat(colour, size=(96, 72)) -> np.ndarray:
    img = np.empty((size[1], size[0], 3), np.float32)
    img[...] = colour
    return img


def cam(azimuth: float, dist: float = 3.2, size=(96, 72)) -> vdtex.Camera:
    a = np.radians(azimuth)
    return vdtex.Camera.look_at((dist * np.sin(a), 0.4, dist * np.cos(a)), (0, 0, 0), fov_y_deg=45, size=size)


@pytest.fixture(scope="module")
def surface() -> vdtex.Surface:
    return vdtex.Surface(*sphere_mesh(12, 16), layers=4)


@pytest.fixture(scope="module")
def model(surface) -> vdtex.Model:
    """Independent and dependent views, a blend point and a falloff override."""
    m = vdtex.Model(surface, hemisphere=4, unseen_color=(0.1, 0.2, 0.3))
    for az, colour in [(0, RED), (120, GREEN), (240, BLUE)]:
        m.add_view(flat(colour), cam(az))
    m.add_view(flat(WHITE), cam(30), kind="dependent", extreme_points="auto")
    m.add_view(flat(GREEN), cam(-30), kind="dependent", extreme_points="auto")
    m.add_blend_point(cam(0).position, -cam(0).position, 0.6)
    m.blend_falloff = (None, 2.5)
    return m.build()


@pytest.fixture(scope="module")
def saved(model, tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("vdt") / "sphere.vdt"
    assert model.save(path, names=["red.png", "green.png", "blue.png", None, "dep.png"]) == path
    return path


@pytest.fixture(scope="module")
def loaded(saved) -> vdtex.Model:
    return vdtex.Model.load(saved)


def damaged(saved: Path, tmp_path: Path, data: bytes, name: str = "bad.vdt") -> Path:
    p = tmp_path / name
    p.write_bytes(data)
    return p


# ----- round trip --------------------------------------------------------------------------------


@pytest.mark.parametrize("mode", MODES)
def test_a_loaded_model_renders_and_textures_identically(model, loaded, mode) -> None:
    for c in (cam(15), cam(200, dist=5.0), cam(-30)):
        assert np.array_equal(model.texture(c, mode), loaded.texture(c, mode))
        assert np.array_equal(model.render(c, mode), loaded.render(c, mode))
    # Deformed (same topology): the texels follow the moved vertices in both alike.
    v = np.asarray(sphere_mesh(12, 16)[0], np.float32) * np.float32(1.1)
    assert np.array_equal(model.texture(cam(15), mode, v), loaded.texture(cam(15), mode, v))


def test_layers_settings_and_blend_survive(model, loaded) -> None:
    s = model.surface
    assert loaded.surface.layers == s.layers and loaded.surface.num_base_cells == s.num_base_cells
    assert np.array_equal(loaded.surface.positions, s.positions) and np.array_equal(loaded.surface.cells, s.cells)
    for k in range(s.layers + 1):
        a, b = model.layer(k), loaded.layer(k)
        for field in ("independent", "weight", "provenance", "dependent_cells", "dependent", "dependent_provenance"):
            assert np.array_equal(getattr(a, field), getattr(b, field)), (k, field)
        assert model.provenance_counts(k) == loaded.provenance_counts(k)
    assert loaded.nbytes == model.nbytes
    assert (loaded.hemisphere, loaded.settings.supersample) == (4, 2)
    assert loaded.settings == model.settings  # every field, as the core holds it
    assert (loaded.atlas_size, loaded.texels_per_cell) == (model.atlas_size, model.texels_per_cell)
    assert loaded.blend_falloff == model.blend_falloff
    assert loaded._blend_falloff == (None, 2.5)
    assert [np.float32(p.value) for p in loaded.blend_points] == [np.float32(0.6)]
    assert np.allclose(loaded.blend_points[0].direction, model.blend_points[0].direction, atol=1e-6)
    c = cam(10)
    assert loaded.camera_depth(c) == model.camera_depth(c)


def test_a_loaded_model_is_render_only(model, loaded, saved, tmp_path) -> None:
    assert loaded.is_built and loaded.views == [] and loaded.source == saved
    assert loaded.build() is loaded and loaded.is_built
    assert f"loaded from {saved}" in repr(loaded) and "3 independent + 2 dependent" in repr(loaded)
    with pytest.raises(ValueError, match=r"a model loaded from .*sphere\.vdt has no source views; build a new model"):
        loaded.add_view(flat(RED), cam(0))
    with pytest.raises(ValueError, match="has no source views"):
        loaded.remove_view(model.views[0])
    # Exports work without the images.
    files = loaded.export_obj(tmp_path / "obj", cam(15))
    assert [f.suffix for f in files] == [".obj", ".mtl", ".png"]
    loaded.export_glb(tmp_path / "m.glb", cam(15), mode="coverage")
    assert (tmp_path / "m.glb").stat().st_size > 0


def test_saved_views_summarise_the_source_views(model, loaded) -> None:
    sv = loaded.saved_views
    assert [v.kind for v in sv] == [v.kind for v in model.views]
    assert [v.name for v in sv] == ["red.png", "green.png", "blue.png", None, "dep.png"]
    for s, v in zip(sv, model.views):
        assert s.depth == v.depth
        assert s.camera == v.camera and s.camera.size == v.camera.size
        assert np.array_equal(s.camera.K, v.camera.K) and np.array_equal(s.camera.t, v.camera.t)
    colours = model.coverage_colors()
    assert [s.coverage_color for s in sv] == [colours.get(v) for v in model.views]
    # A model built from views lists them too (without names).
    assert [(s.kind, s.depth, s.name) for s in model.saved_views] == [(v.kind, v.depth, None) for v in model.views]


def test_saving_a_loaded_model_writes_the_same_bytes(loaded, saved, tmp_path) -> None:
    again = loaded.save(tmp_path / "again.vdt")
    assert again.read_bytes() == saved.read_bytes()


def test_names_must_match_the_views(model, tmp_path) -> None:
    with pytest.raises(ValueError, match=r"names: expected one per view \(5\), got 2"):
        model.save(tmp_path / "m.vdt", names=["a", "b"])
    assert list(tmp_path.iterdir()) == []


def test_saving_builds_first(surface, tmp_path) -> None:
    m = vdtex.Model(surface, hemisphere=2)
    m.add_view(flat(RED), cam(0))
    assert not m.is_built
    back = vdtex.Model.load(m.save(tmp_path / "m.vdt"))
    assert m.is_built
    assert np.array_equal(back.render(cam(10), "independent"), m.render(cam(10), "independent"))


# ----- damaged and foreign files ----------------------------------------------------------------


def test_truncated_files_say_so(saved, tmp_path) -> None:
    data = saved.read_bytes()
    for cut in (1, 5, 8, 12, 20, HEADER - 1, HEADER, HEADER + 3, 100, len(data) // 2, len(data) - 4, len(data) - 1):
        p = damaged(saved, tmp_path, data[:cut])
        with pytest.raises(vdtex.FormatError, match="truncated: expected") as e:
            vdtex.Model.load(p)
        assert "bad.vdt" in str(e.value)
        if cut >= HEADER:
            assert f"expected {len(data)} bytes, found {cut}" in str(e.value)


def test_a_flipped_byte_is_a_checksum_mismatch(saved, tmp_path) -> None:
    data = saved.read_bytes()
    for i in (HEADER, HEADER + 9, len(data) // 3, len(data) // 2, len(data) - 5, len(data) - 1):
        b = bytearray(data)
        b[i] ^= 0x04
        with pytest.raises(vdtex.FormatError, match="corrupt: checksum mismatch"):
            vdtex.Model.load(damaged(saved, tmp_path, bytes(b)))
    for i in (9, 17, 23):  # version, length: the header has its own checksum
        b = bytearray(data)
        b[i] ^= 0x01
        with pytest.raises(vdtex.FormatError, match="corrupt: header checksum mismatch"):
            vdtex.Model.load(damaged(saved, tmp_path, bytes(b)))
    with pytest.raises(vdtex.FormatError, match=r"corrupt: expected \d+ bytes, found \d+ \(data after the end\)"):
        vdtex.Model.load(damaged(saved, tmp_path, data + b"\0"))


def test_another_format_version_says_which(saved, tmp_path) -> None:
    for version, says in (
        (7, "format version 7, this vdtex reads 2 to 6; upgrade vdtex"),
        (1, "format version 1, this vdtex reads 2 to 6$"),
    ):
        b = bytearray(saved.read_bytes())
        b[8:12] = struct.pack("<I", version)
        b[12:16] = struct.pack("<I", zlib.crc32(bytes(b[:12]) + bytes(b[16:24])))
        with pytest.raises(vdtex.FormatError, match=says):
            vdtex.Model.load(damaged(saved, tmp_path, bytes(b)))


def test_foreign_and_missing_files(saved, tmp_path) -> None:
    png = tmp_path / "image.vdt"
    vdtex.save_image(tmp_path / "image.png", np.zeros((4, 4, 3), np.uint8))
    (tmp_path / "image.png").rename(png)
    assert png.read_bytes()[:4] == b"\x89PNG"
    with pytest.raises(vdtex.FormatError, match=r"image\.vdt: not a vdtex model file \(it starts with b\"\\x89PNG"):
        vdtex.Model.load(png)
    with pytest.raises(vdtex.FormatError, match=r"not a vdtex model file \(the file is empty\)"):
        vdtex.Model.load(damaged(saved, tmp_path, b""))
    with pytest.raises(vdtex.FormatError, match="not a vdtex model file"):
        vdtex.Model.load(damaged(saved, tmp_path, b"# an OBJ file\nv 0 0 0\n"))
    with pytest.raises(vdtex.FormatError, match=r"not a vdtex model file \(it is a folder\)"):
        vdtex.Model.load(tmp_path)
    with pytest.raises(FileNotFoundError, match="missing.vdt"):
        vdtex.Model.load(tmp_path / "missing.vdt")


# ----- atomic writes ------------------------------------------------------------------------------


def test_saving_into_a_missing_folder_is_a_clear_error(model, tmp_path) -> None:
    target = tmp_path / "no" / "such" / "m.vdt"
    with pytest.raises(FileNotFoundError, match=r"the folder .*such does not exist; create it first"):
        model.save(target)
    assert list(tmp_path.iterdir()) == []


def test_a_failed_save_leaves_no_partial_file(model, tmp_path) -> None:
    # A folder at the path is refused before anything is written (a write that fails half-way
    # leaves the old file and no temporary: rust/core/src/safe_write.rs tests it).
    (tmp_path / "m.vdt").mkdir()
    with pytest.raises(OSError, match="m.vdt: is a folder"):
        model.save(tmp_path / "m.vdt")
    assert [p.name for p in tmp_path.iterdir()] == ["m.vdt"] and (tmp_path / "m.vdt").is_dir()


def test_an_existing_file_is_replaced_whole(model, surface, saved, tmp_path) -> None:
    path = tmp_path / "m.vdt"
    path.write_bytes(saved.read_bytes())
    before = path.stat().st_ino
    other = vdtex.Model(surface, hemisphere=2, unseen_color=(1.0, 0.0, 1.0))
    other.add_view(flat(BLUE), cam(90))
    other.save(path)
    assert path.stat().st_ino != before  # renamed over, not rewritten in place
    assert [p.name for p in tmp_path.iterdir()] == ["m.vdt"]
    back = vdtex.Model.load(path)
    assert back.hemisphere == 2 and len(back.saved_views) == 1
    assert np.array_equal(back.render(cam(80), "full"), other.render(cam(80), "full"))


def test_a_path_that_is_not_a_regular_file_is_refused(model, tmp_path) -> None:
    """Saving onto a device replaces nothing: the device node stays as it is."""
    full = Path("/dev/full")
    if not full.is_char_device():
        pytest.skip("no /dev/full here")
    with pytest.raises(OSError, match=r"/dev/full: is a character device, not a regular file"):
        model.save(full)
    assert full.is_char_device()
    with pytest.raises(OSError, match="a folder, not a regular file"):
        model.save(tmp_path)


def test_a_symlink_is_written_through(model, tmp_path) -> None:
    target = tmp_path / "real.vdt"
    target.write_bytes(b"old")
    link = tmp_path / "link.vdt"
    link.symlink_to(target)
    model.save(link)
    model.save(tmp_path / "plain.vdt")
    assert link.is_symlink() and target.read_bytes() == (tmp_path / "plain.vdt").read_bytes()
    (tmp_path / "dangling.vdt").symlink_to(tmp_path / "missing.vdt")
    with pytest.raises(OSError, match="a symlink to nothing"):
        model.save(tmp_path / "dangling.vdt")


def test_a_symlink_planted_where_the_temporary_went_is_not_followed(model, tmp_path) -> None:
    """The temporary used to be `.NAME.tmp-PID`: a symlink planted there (by another local user)
    made the save overwrite its target. Temporaries are now created exclusively under a random
    name."""
    import os

    victim = tmp_path / "victim.txt"
    victim.write_text("keep")
    (tmp_path / f".m.vdt.tmp-{os.getpid()}").symlink_to(victim)
    model.save(tmp_path / "m.vdt")
    assert victim.read_text() == "keep"
    assert vdtex.Model.load(tmp_path / "m.vdt").hemisphere == model.hemisphere


def test_temporaries_of_crashed_saves_are_removed_at_the_next_save(model, tmp_path) -> None:
    """A save killed half-way leaves its temporary; the next save into the folder removes those
    whose process is gone (Linux caps process ids below 4,000,000,000) and keeps a live one's."""
    import sys

    if not sys.platform.startswith("linux"):
        pytest.skip("process liveness is checked through /proc")
    dead = tmp_path / ".m.vdt.vdtex-tmp-4000000000-00112233445566ff"
    old = tmp_path / ".m.vdt.tmp-4000000000"
    live = tmp_path / ".m.vdt.vdtex-tmp-1-00112233445566ff"
    for p in (dead, old, live):
        p.write_bytes(b"x" * 1000)
    model.save(tmp_path / "m.vdt")
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["m.vdt", live.name])


def with_checksum(payload: bytes, header: bytes) -> bytes:
    """A model file from a header and a payload, with the payload's checksum recomputed (so a
    change to the payload passes the checksum and must be caught by what it means)."""
    return header + payload + struct.pack("<I", zlib.crc32(payload))


def test_non_finite_values_are_format_errors_even_with_a_valid_checksum(saved, tmp_path) -> None:
    """A NaN written over any float of the payload — settings, colours, weights, cameras, the f16
    hemisphere elements — with the checksum made to match: the load is a FormatError, or the
    model loads and renders finite colours (where the NaN bits fell on integers that stay valid)."""
    good = saved.read_bytes()
    header, payload = good[:HEADER], good[HEADER:-4]
    unseen = struct.pack("<3f", 0.1, 0.2, 0.3)
    at = payload.index(unseen) + 4  # the settings' unseen colour, green
    bad = damaged(saved, tmp_path, with_checksum(payload[:at] + struct.pack("<f", np.nan) + payload[at + 4 :], header))
    with pytest.raises(vdtex.FormatError, match=r"corrupt: unseen colour: item 1 of 3 is not finite \(NaN\)"):
        vdtex.Model.load(bad)
    rng = np.random.default_rng(7)
    refused = 0
    for at in sorted(rng.choice(len(payload) // 4, 150, replace=False) * 4):
        data = with_checksum(payload[:at] + struct.pack("<f", np.nan) + payload[at + 4 :], header)
        p = damaged(saved, tmp_path, data)
        try:
            m = vdtex.Model.load(p)
        except vdtex.FormatError:
            refused += 1
            continue
        img = m.render(cam(10, size=(32, 24)))
        assert np.isfinite(img).all(), at
    assert refused >= 100, refused


def as_version(data: bytes, version: int) -> bytes:
    """A file of this version (6) rewritten as version 2, 4 or 5 would have written it. Version 5:
    the same layout (6 added a partition code). Version 4: the settings without the outliers, the
    view summaries without outlier shares. Version 2 also without the exposure, extreme-point
    counts (every view here has none) and gains."""
    assert version in (2, 4, 5)
    payload, out, at = data[24:-4], b"", 0
    while at < len(payload):
        tag, n = payload[at : at + 4], struct.unpack_from("<Q", payload, at + 4)[0]
        body = payload[at + 12 : at + 12 + n]
        if tag == b"SETT" and version < 5:
            assert body[-1] == 0, "a layers note"  # exposure, outliers: the u32s before its flag
            body = body[: -1 - (8 if version == 2 else 4)] + body[-1:]
        if tag == b"VIEW" and version < 5:
            views, old, i = struct.unpack_from("<Q", body)[0], body[:8], 8
            for _ in range(views):
                start = i
                i += 1 + 21 * 8 + 8 + 8  # kind, K R t, size, depth
                has_name = body[i]
                i += 1 + (8 + struct.unpack_from("<Q", body, i + 1)[0] if has_name else 0)
                if version == 4:
                    i += 8 + 24 * struct.unpack_from("<Q", body, i)[0] + 12  # extreme points, gain
                old += body[start:i]
                if version == 2:
                    assert struct.unpack_from("<Q", body, i)[0] == 0, "a view with extreme points"
                    i += 8 + 12  # and its gain
                i += 4  # its outlier share
            body = old
        out += tag + struct.pack("<Q", len(body)) + body
        at += 12 + n
    header = bytearray(data[:24])
    header[8:12] = struct.pack("<I", version)
    header[16:24] = struct.pack("<Q", len(out))
    header[12:16] = struct.pack("<I", zlib.crc32(bytes(header[:12]) + bytes(header[16:24])))
    return bytes(header) + out + struct.pack("<I", zlib.crc32(out))


def test_extreme_points_are_kept_and_version_2_files_still_load(surface, model, loaded, saved, tmp_path) -> None:
    eye = cam(40).position
    d = eye / np.linalg.norm(eye)
    a = np.cross(d, [0.0, 1.0, 0.0])
    a /= np.linalg.norm(a)
    b = np.cross(d, a)
    phi = np.linspace(0, 2 * np.pi, 6)[:-1, None]
    ring = np.linalg.norm(eye) * (np.cos(0.4) * d + np.sin(0.4) * (np.cos(phi) * a + np.sin(phi) * b))
    m = vdtex.Model(surface, hemisphere=4)
    m.add_view(flat(RED), cam(0))
    m.add_view(flat(WHITE), cam(40), kind="dependent", extreme_points=ring)
    m.add_view(flat(BLUE), cam(80), kind="dependent", extreme_points="nearest")
    m.add_view(flat(GREEN), cam(120), kind="dependent")  # "auto": partitioned, no polygon
    back = vdtex.Model.load(m.save(tmp_path / "extremes.vdt"))
    kept = [v.extreme_points for v in back.saved_views]
    assert kept[0] is None and kept[3] is None
    np.testing.assert_array_equal(kept[1], ring)
    assert kept[2] is not None and kept[2].shape == (8, 3)
    for a, b in zip(kept, (v.extreme_points for v in m.saved_views)):
        assert (a is None and b is None) or np.array_equal(a, b)
    # A file of the previous format version: everything but the extreme points.
    v2 = damaged(saved, tmp_path, as_version(saved.read_bytes(), 2), "v2.vdt")
    old = vdtex.Model.load(v2)
    assert [(v.kind, v.name, v.depth) for v in old.saved_views] == [
        (v.kind, v.name, v.depth) for v in loaded.saved_views
    ]
    assert all(v.extreme_points is None for v in old.saved_views)
    c = cam(15)
    np.testing.assert_array_equal(old.render(c), loaded.render(c))


def test_version_4_files_load_without_the_outliers(loaded, saved, tmp_path) -> None:
    v4 = vdtex.Model.load(damaged(saved, tmp_path, as_version(saved.read_bytes(), 4), "v4.vdt"))
    assert v4.settings == loaded.settings.replace(outliers="keep")
    assert [v._replace(distrusted=0.0, camera=None) for v in loaded.saved_views] == [
        v._replace(camera=None) for v in v4.saved_views
    ]
    c = cam(15)
    np.testing.assert_array_equal(v4.render(c), loaded.render(c))


def test_a_fitted_partition_is_kept_and_refused_in_a_version_5_file(surface, tmp_path) -> None:
    m = vdtex.Model(surface, hemisphere=4, partition="fit")
    for az, colour in [(0, RED), (25, GREEN), (50, BLUE), (75, WHITE), (100, RED)]:
        m.add_view(flat(colour), cam(az), kind="dependent")
    path = m.save(tmp_path / "fit.vdt")
    back = vdtex.Model.load(path)
    assert back.settings.partition == "fit"
    c = cam(40)
    np.testing.assert_array_equal(back.render(c), m.render(c))
    # Version 5 had no code for it: such a file is corrupt, and says where.
    with pytest.raises(vdtex.FormatError, match=r"partition 3, expected 0 to 2"):
        vdtex.Model.load(damaged(path, tmp_path, as_version(path.read_bytes(), 5), "v5.vdt"))


# ----- files of earlier versions -------------------------------------------------------------

FIXTURES = Path(__file__).resolve().parent / "data"


def test_a_version_3_file_loads_and_renders_bit_for_bit() -> None:
    """``tests/data/format3.vdt`` was written by vdtex at ff35820, before the settings type and the
    core's regrouping, with its renders and its textures' SHA-256 (``tests/data/make_format3.py``):
    the same file renders the same pixels and refills the same atlas, bit for bit."""
    spec = importlib.util.spec_from_file_location("make_format3", FIXTURES / "make_format3.py")
    assert spec is not None and spec.loader is not None
    made = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(made)
    m = vdtex.Model.load(FIXTURES / "format3.vdt")
    assert m.settings == vdtex.Settings(hemisphere=4, unseen_color=(0.1, 0.2, 0.3), lod_bias=1.0, partition="delaunay")
    want = np.load(FIXTURES / "format3_renders.npz")
    # Renders were made on lavapipe; another GPU rasterises within a level of a byte.
    exact = vdtex.gpu_info()["device_type"] == "cpu"
    for i, c in enumerate(made.cameras()):
        for mode in made.MODES:
            digest = hashlib.sha256(m.texture(c, mode, threads=2).tobytes()).digest()
            assert digest == want[f"texture_{i}_{mode}"].tobytes(), (i, mode)
            got, ref = m.render(c, mode), want[f"render_{i}_{mode}"]
            if exact:
                assert np.array_equal(got, ref), (i, mode, float(np.abs(got - ref).max()))
            else:
                assert np.abs(got - ref).max() <= 1 / 255, (i, mode)
