"""Surface cells (DESIGN.md §2): mesh input, quad split, layers, keys, adjacency, valence, frames."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import cube_mesh, data_dir, sphere_mesh

import vdtex


def test_cell_counts_are_base_cells_times_four_to_the_k(sphere: vdtex.Surface) -> None:
    n_lat, n_lon = 16, 24
    # Mixed mesh: every face is split, one cell per corner: 2·24 triangles + 14·24 quads.
    assert sphere.num_base_cells == 3 * 2 * n_lon + 4 * (n_lat - 2) * n_lon
    for k in range(sphere.layers + 1):
        assert sphere.num_cells(k) == sphere.num_base_cells * 4**k
        assert sphere.cell_centers(k).shape == (sphere.num_cells(k), 3)
        assert sphere.cell_centers(k).dtype == np.float32
        assert sphere.cell_normals(k).shape == (sphere.num_cells(k), 3)


def test_quad_meshes_keep_their_quads_and_triangles_split_into_three() -> None:
    v, f = cube_mesh()
    assert vdtex.Surface(v, f, layers=2).num_base_cells == 6
    tri = np.array([[0, 1, 2], [0, 2, 3]])
    sq = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float)
    s = vdtex.Surface(sq, tri, layers=1)
    assert s.num_base_cells == 6
    # A pentagon alone: five cells; a list of polygons of mixed sizes works too.
    pent = np.array([[np.cos(a), np.sin(a), 0] for a in np.linspace(0, 2 * np.pi, 5, endpoint=False)])
    assert vdtex.Surface(pent, [[0, 1, 2, 3, 4]], layers=0).num_base_cells == 5
    assert vdtex.Surface(sq, [[0, 1, 2], [0, 2, 3]], layers=0).num_base_cells == 6


def test_every_surface_point_lies_in_exactly_one_cell_per_layer(cube: vdtex.Surface) -> None:
    rng = np.random.default_rng(1)
    n = 4000
    cells = rng.integers(0, cube.num_base_cells, n)
    uv = rng.random((n, 2)).astype(np.float32)
    uv[:200] = np.round(uv[:200] * 8) / 8  # points on cell borders
    uv[200:220] = 1.0  # the closed end
    points, _, _ = cube.evaluate(cells, uv)
    for k in range(cube.layers + 1):
        keys = cube.cell_keys(k, cells, uv)
        assert ((keys >= 0) & (keys < cube.num_cells(k))).all()
        # The key's cell is the one whose parameter square contains the point: decode it.
        side = 2**k
        c = keys // side**2
        m = keys % side**2
        i = np.zeros_like(m)
        j = np.zeros_like(m)
        for b in range(k):
            i |= ((m >> (2 * b)) & 1) << b
            j |= ((m >> (2 * b + 1)) & 1) << b
        assert (c == cells).all()
        lo_u, lo_v = i / side, j / side
        assert ((uv[:, 0] >= lo_u) & ((uv[:, 0] < lo_u + 1 / side) | ((i == side - 1) & (uv[:, 0] <= 1)))).all()
        assert ((uv[:, 1] >= lo_v) & ((uv[:, 1] < lo_v + 1 / side) | ((j == side - 1) & (uv[:, 1] <= 1)))).all()
        if k:
            assert (cube.cell_keys(k - 1, cells, uv) == keys >> 2).all()
    # The points are on the cube's surface: one coordinate at ±0.5.
    assert np.allclose(np.abs(points).max(axis=1), 0.5, atol=1e-6)


def test_adjacency_is_symmetric_and_cube_corners_have_valence_three(cube: vdtex.Surface) -> None:
    nb, edge, same = cube.adjacency()
    assert (nb >= 0).all(), "a closed cube has no boundary"
    for c in range(cube.num_base_cells):
        for e in range(4):
            assert nb[nb[c, e], edge[c, e]] == c
            assert edge[nb[c, e], edge[c, e]] == e
    assert not same.any()
    valence, boundary = cube.corner_valence()
    assert (valence == 3).all() and not boundary.any()


def test_adjacency_across_charts_matches_shared_edges(sphere: vdtex.Surface) -> None:
    nb, edge, same = sphere.adjacency()
    corners = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], np.float32)
    c = np.repeat(np.arange(sphere.num_base_cells), 4)
    e = np.tile(np.arange(4), sphere.num_base_cells)
    start, _, _ = sphere.evaluate(c, corners[e])
    end, _, _ = sphere.evaluate(c, corners[(e + 1) % 4])
    n, ne = nb[c, e], edge[c, e]
    assert (n >= 0).all()
    # Consistent orientation: the neighbour runs along the same edge in the opposite direction.
    n_start, _, _ = sphere.evaluate(n, corners[ne])
    n_end, _, _ = sphere.evaluate(n, corners[(ne + 1) % 4])
    assert np.allclose(start, n_end, atol=1e-6) and np.allclose(end, n_start, atol=1e-6)
    assert not same.any()
    valence, _ = sphere.corner_valence()
    assert set(np.unique(valence)) == {3, 4, 24}  # centroids of triangles, regular, the poles


def test_flipped_face_is_reported_as_same_direction() -> None:
    sq = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [2, 0, 0], [2, 1, 0]], float)
    s = vdtex.Surface(sq, np.array([[0, 1, 2, 3], [1, 2, 5, 4]]), layers=0)  # second quad flipped
    nb, _, same = s.adjacency()
    assert nb[0, 1] == 1 and same[0, 1]


def test_frames_are_orthonormal_and_normals_face_outwards(sphere: vdtex.Surface) -> None:
    centres = sphere.cell_centers(2)
    normals = sphere.cell_normals(2)
    assert np.allclose(np.linalg.norm(normals, axis=1), 1, atol=1e-5)
    assert (np.einsum("ij,ij->i", normals, centres / np.linalg.norm(centres, axis=1)[:, None]) > 0.95).all()
    rng = np.random.default_rng(0)
    cells = rng.integers(0, sphere.num_base_cells, 500)
    uv = rng.random((500, 2)).astype(np.float32)
    _, n, x = sphere.evaluate(cells, uv)
    assert np.allclose(np.einsum("ij,ij->i", n, x), 0, atol=1e-5)
    assert np.allclose(np.linalg.norm(x, axis=1), 1, atol=1e-5)


def test_id_mesh_has_one_quad_per_cell(cube: vdtex.Surface) -> None:
    v, q = cube.id_mesh(2)
    assert q.shape == (cube.num_cells(2), 4) and v.shape == (4 * cube.num_cells(2), 3)
    centres = cube.cell_centers(2)
    # Each planar cube cell's quad has its centre at the mean of its corners.
    assert np.allclose(v[q].mean(axis=1), centres, atol=1e-6)


def test_trimesh_objects_are_accepted() -> None:
    trimesh = pytest.importorskip("trimesh")
    m = trimesh.creation.icosphere(subdivisions=2)
    s = vdtex.Surface(m, layers=2)
    assert s.num_base_cells == 3 * len(m.faces)
    assert "Trimesh" in repr(s)


def test_obj_loading_matches_arrays(tmp_path) -> None:
    v, f = sphere_mesh(6, 8)
    lines = [f"v {x} {y} {z}" for x, y, z in v] + ["f " + " ".join(str(i + 1) for i in face) for face in f]
    p = tmp_path / "sphere.obj"
    p.write_text("\n".join(lines) + "\n")
    a = vdtex.Surface.from_obj(p, layers=2)
    b = vdtex.Surface(v, f, layers=2)
    assert a.num_base_cells == b.num_base_cells
    assert np.allclose(a.cell_centers(2), b.cell_centers(2), atol=1e-6)


def test_real_meshes_load() -> None:
    spot = data_dir("spot")
    s = vdtex.Surface.from_obj(spot / "spot_quadrangulated.obj", layers=3)
    assert s.num_base_cells == 2928
    c = vdtex.Surface.from_obj(spot / "spot_control_mesh.obj", layers=3)
    _, boundary = c.corner_valence()
    assert not boundary.any()  # closed, manifold, even after splitting mixed faces
    castle = vdtex.Surface.from_obj(data_dir("castle") / "mesh.obj", layers=2)
    assert castle.num_base_cells == 3 * 14709
    _, boundary = castle.corner_valence()
    assert boundary.any()  # the castle mesh is open


# --- bad input -------------------------------------------------------------------------------


def test_bad_arrays_raise_clear_errors() -> None:
    v, f = cube_mesh()
    with pytest.raises(vdtex.MeshError, match="face 2 refers to vertex 8 but the mesh has 8 vertices"):
        vdtex.Surface(v, np.array([[0, 1, 2], [0, 2, 3], [0, 1, 8]]))
    with pytest.raises(vdtex.MeshError, match="face 0 refers to vertex -1"):
        vdtex.Surface(v, np.array([[0, 1, -1]]))
    with pytest.raises(vdtex.MeshError, match="face 1 has 2 distinct vertices"):
        vdtex.Surface(v, np.array([[0, 1, 2], [3, 3, 4]]))
    with pytest.raises(vdtex.MeshError, match="face 0 has 2 vertices"):
        vdtex.Surface(v, [[0, 1]])
    bad = v.copy()
    bad[5, 1] = np.nan
    with pytest.raises(vdtex.MeshError, match="vertex 5 has a non-finite position"):
        vdtex.Surface(bad, f)
    bad[5, 1] = np.inf
    with pytest.raises(vdtex.MeshError, match="vertex 5"):
        vdtex.Surface(bad, f)
    with pytest.raises(ValueError, match=r"vertices must have shape \(n, 3\)"):
        vdtex.Surface(v[:, :2], f)
    with pytest.raises(TypeError, match="integer"):
        vdtex.Surface(v, f.astype(float))
    with pytest.raises(ValueError, match="layers must be in 0..=12"):
        vdtex.Surface(v, f, layers=13)
    with pytest.raises(ValueError, match="layer must be in 0..=3"):
        vdtex.Surface(v, f, layers=3).cell_centers(4)


def test_zero_area_faces_are_dropped_with_a_counting_warning() -> None:
    v = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [0, 1, 0]], float)
    with pytest.warns(vdtex.MeshWarning, match="dropped 2 zero-area face"):
        s = vdtex.Surface(v, np.array([[0, 1, 3], [0, 1, 2], [1, 2, 0]]), layers=1)
    assert s.num_base_cells == 3


def test_non_manifold_edges_become_boundaries_with_a_warning() -> None:
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1]], float)
    with pytest.warns(vdtex.MeshWarning, match="1 edge.*non-manifold"):
        s = vdtex.Surface(v, np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4]]), layers=1)
    nb, _, _ = s.adjacency()
    # Each triangle's 3 cells have 2 outer half-edges on the triangle's border, and the only
    # edge the triangles share is non-manifold: all 18 are boundaries, the 9 spokes are linked.
    assert (nb == -1).sum() == 18 and (nb >= 0).sum() == 18
    assert s.cell_centers(1).shape[0] == 9 * 4


def test_bad_obj_files_name_the_line(tmp_path) -> None:
    cases = {
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 7\n": r"line 4: face refers to vertex 7 but the file has 3 vertices",
        "v 0 0 0\nv 1 zero 0\nv 0 1 0\nf 1 2 3\n": r"line 2: expected a vertex",
        "v 0 0 0\nv 1 0 0\nv 0 1 0\n\nf 1 2 x\n": r"line 5: face corner `x`",
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 2\n": r"face 0 has 2 distinct vertices",
        "v 0 0 0\nv 1 0 0\n": r"no faces",
    }
    for i, (text, match) in enumerate(cases.items()):
        p = tmp_path / f"bad{i}.obj"
        p.write_text(text)
        with pytest.raises(vdtex.MeshError, match=match) as e:
            vdtex.Surface.from_obj(p)
        assert str(p) in str(e.value)
    with pytest.raises(FileNotFoundError, match="nowhere.obj"):
        vdtex.Surface.from_obj(tmp_path / "nowhere.obj")


def test_obj_files_are_read_as_they_are_written(tmp_path) -> None:
    """Faithful to the file (issue 14): a face of fewer than 3 vertices is an error naming its line
    (it used to be dropped), unknown statements give one warning naming the first, and a stray
    non-UTF-8 byte in a comment is no read error."""
    quad = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\n"
    p = tmp_path / "two.obj"
    p.write_text(quad + "f 1 2 3 4\nf 1 3\n")
    with pytest.raises(vdtex.MeshError, match=r"two.obj line 6: a face needs at least 3 vertices, found 2 \(`f 1 3`\)"):
        vdtex.Surface.from_obj(p)
    p = tmp_path / "odd.obj"
    p.write_text(quad + "frobnicate 1 2\nf 1 2 3 4\nwat\n")
    warning = r"ignored 2 unknown OBJ statement\(s\); the first, `frobnicate`, at line 5"
    with pytest.warns(vdtex.MeshWarning, match=warning):
        s = vdtex.Surface.from_obj(p)
    assert s.num_base_cells == 1
    p = tmp_path / "latin1.obj"
    p.write_bytes(b"# mod\xe8le de test\ng caf\xe9\n" + quad.encode() + b"f 1 2 3 4\n")
    assert vdtex.Surface.from_obj(p).num_base_cells == 1
    p.write_bytes(quad.encode().replace(b"v 1 1 0", b"v 1 \xe9 0") + b"f 1 2 3 4\n")
    with pytest.raises(vdtex.MeshError, match=r"line 3: expected a vertex"):
        vdtex.Surface.from_obj(p)
