//! The surface of DESIGN.md §2: layer-0 quad cells over the input mesh, their (u, v)
//! parameterisation, edge adjacency across charts, corner valence and frames.
//!
//! Every layer-0 cell has corners P00, P10, P11, P01 (counter-clockwise like the input face) and is
//! two triangles split along its (0,0)–(1,1) diagonal with (u, v) linear on each; the rasteriser and
//! the texel→surface map use this same mapping, so they agree exactly.

use crate::error::{Error, Result};
use crate::geometry::cells;
use crate::geometry::mesh::{Mesh, MeshReport, newell_normal};
use glam::{Vec2, Vec3};
use rayon::prelude::*;
use std::collections::HashMap;
use std::sync::Arc;

/// The (u, v) of a cell's corners in order P00, P10, P11, P01. Edge e runs from corner e to
/// corner (e + 1) % 4: e0 is v = 0, e1 is u = 1, e2 is v = 1, e3 is u = 0.
pub const CORNER_UV: [Vec2; 4] = [Vec2::new(0.0, 0.0), Vec2::new(1.0, 0.0), Vec2::new(1.0, 1.0), Vec2::new(0.0, 1.0)];

/// Largest dense per-layer array handed out (cell centres, id meshes): beyond this a layer is too
/// big to materialise, and the call says so instead of exhausting memory.
pub const MAX_DENSE_CELLS: u64 = 1 << 28;

/// The cell across one edge of a layer-0 cell.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Neighbour {
    /// Neighbouring layer-0 cell.
    pub cell: u32,
    /// Its edge (0..4) that is shared.
    pub edge: u8,
    /// True when both cells traverse the shared edge in the same direction (the two charts have
    /// opposite orientation). Consistently oriented meshes always have `false`.
    pub same_direction: bool,
}

/// How step directions (0: +u, 1: +v, 2: −u, 3: −v) carry over into a neighbouring chart.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct DirMap {
    /// The charts have opposite orientation.
    pub mirror: bool,
    pub offset: u8,
}

impl DirMap {
    pub const IDENTITY: DirMap = DirMap { mirror: false, offset: 0 };

    #[inline]
    pub fn apply(&self, d: u8) -> u8 {
        if self.mirror { (self.offset + 4 - d) % 4 } else { (d + self.offset) % 4 }
    }
}

#[derive(Clone, Debug)]
pub struct Surface {
    layers: u32,
    /// How the cell-mesh vertices derive from the input vertices, for [`Surface::deformed`].
    recipe: Arc<Recipe>,
    /// Cell-mesh vertices: the input vertices, then edge midpoints, then face centroids.
    positions: Vec<Vec3>,
    /// Smooth normals at the cell-mesh vertices (area-weighted face normals, interpolated).
    normals: Vec<Vec3>,
    /// Layer-0 cells as corner vertex indices P00, P10, P11, P01.
    cells: Vec<[u32; 4]>,
    /// Per cell and edge, the neighbour across it, `None` on boundaries and non-manifold edges.
    neighbours: Vec<[Option<Neighbour>; 4]>,
    /// Per cell-mesh vertex, the number of cells around it.
    vertex_valence: Vec<u32>,
    /// Per cell-mesh vertex, whether it lies on a boundary (or non-manifold) edge.
    vertex_on_boundary: Vec<bool>,
    /// When every input face is a triangle: the triangles, whose corner k is cell 3·t + k.
    /// The rasteriser then draws these (a sixth of the cell triangles) and finds the cell and
    /// (u, v) per pixel from barycentrics.
    triangles: Option<Vec<[u32; 3]>>,
    report: MeshReport,
}

/// The input mesh and its derived vertices: enough to recompute positions and normals when the
/// input vertices move (same topology).
#[derive(Clone, Debug)]
struct Recipe {
    mesh: Mesh,
    derived_offsets: Vec<u32>,
    derived_indices: Vec<u32>,
}

impl Recipe {
    /// Cell-mesh positions (input vertices, then the averages of the derived vertices) and smooth
    /// normals (area-weighted face normals at input vertices, averaged like the positions).
    fn geometry(&self, input: &[Vec3]) -> (Vec<Vec3>, Vec<Vec3>) {
        let mesh = &self.mesh;
        let nf = mesh.num_faces();
        let mut normals = vec![Vec3::ZERO; input.len()];
        for f in 0..nf {
            let face = mesh.face(f);
            let fnormal = newell_normal(input, face);
            for &i in face {
                normals[i as usize] += fnormal;
            }
        }
        for n in normals.iter_mut() {
            *n = n.normalize_or_zero();
        }
        let mut positions = input.to_vec();
        for w in self.derived_offsets.windows(2) {
            let of = &self.derived_indices[w[0] as usize..w[1] as usize];
            positions.push(of.iter().map(|&i| input[i as usize]).sum::<Vec3>() / of.len() as f32);
            let n = of.iter().map(|&i| normals[i as usize]).sum::<Vec3>().normalize_or_zero();
            // Opposite normals cancel at a fold: fall back to the polygon's own normal.
            normals.push(if n == Vec3::ZERO { newell_normal(input, of).normalize_or_zero() } else { n });
        }
        for n in normals.iter_mut() {
            if *n == Vec3::ZERO {
                *n = Vec3::Z;
            }
        }
        (positions, normals)
    }
}

impl Surface {
    /// The same cells on moved input vertices (same topology): positions, normals and so every
    /// point and frame follow; keys, adjacency and everything stored per cell stay valid.
    pub fn deformed(&self, vertices: &[Vec3]) -> Result<Surface> {
        let expected = self.recipe.mesh.positions.len();
        if vertices.len() != expected {
            return Err(Error::Value(format!(
                "vertices array: expected ({expected}, 3) — one position per input vertex — got ({}, 3)",
                vertices.len()
            )));
        }
        if let Some(i) = vertices.iter().position(|v| !v.is_finite()) {
            return Err(Error::Value(format!("vertices array: vertex {i} has a non-finite position")));
        }
        let (positions, normals) = self.recipe.geometry(vertices);
        Ok(Surface { positions, normals, ..self.clone() })
    }

    /// Number of input vertices (the length `vertices=` arrays must have).
    pub fn num_input_vertices(&self) -> usize {
        self.recipe.mesh.positions.len()
    }

    /// The cleaned input mesh the cells were built from (`Surface::new` of it rebuilds them).
    pub fn input_mesh(&self) -> &Mesh {
        &self.recipe.mesh
    }

    /// Builds the cells of a cleaned mesh with layers 0..=`layers`.
    pub fn new(mesh: &Mesh, report: MeshReport, layers: u32) -> Result<Surface> {
        if layers > cells::MAX_LAYERS {
            return Err(Error::Value(format!("layers must be in 0..={}, got {layers}", cells::MAX_LAYERS)));
        }
        let nf = mesh.num_faces();
        // Mixed meshes split every face (quads too): a quad kept whole beside a split triangle
        // would meet two half-edges along one edge (a T-junction) and break the adjacency.
        let all_quads = (0..nf).all(|f| mesh.face(f).len() == 4);
        let mut cells_out: Vec<[u32; 4]> = Vec::with_capacity(if all_quads { nf } else { mesh.face_indices.len() });
        // Derived vertices (edge midpoints, face centroids) as averages of input vertices (CSR).
        let (mut derived_offsets, mut derived_indices) = (vec![0u32], Vec::new());
        let num_input = mesh.positions.len() as u32;
        if all_quads {
            for f in 0..nf {
                let q = mesh.face(f);
                cells_out.push([q[0], q[1], q[2], q[3]]);
            }
        } else {
            let mut midpoint: HashMap<(u32, u32), u32> = HashMap::with_capacity(mesh.face_indices.len());
            let mut derive = |of: &[u32]| {
                derived_indices.extend_from_slice(of);
                derived_offsets.push(derived_indices.len() as u32);
                num_input + derived_offsets.len() as u32 - 2
            };
            for f in 0..nf {
                let face = mesh.face(f);
                let n = face.len();
                let mut mids = Vec::with_capacity(n);
                for k in 0..n {
                    let (a, b) = (face[k], face[(k + 1) % n]);
                    let m = *midpoint.entry((a.min(b), a.max(b))).or_insert_with(|| derive(&[a, b]));
                    mids.push(m);
                }
                let c = derive(face);
                for k in 0..n {
                    // Corner k: its vertex, the midpoint of the edge leaving it, the centroid,
                    // the midpoint of the edge arriving at it — counter-clockwise like the face.
                    cells_out.push([face[k], mids[k], c, mids[(k + n - 1) % n]]);
                }
            }
        }
        let recipe = Recipe { mesh: mesh.clone(), derived_offsets, derived_indices };
        let (positions, normals) = recipe.geometry(&mesh.positions);
        if cells_out.len() >= u32::MAX as usize - 1 {
            return Err(Error::Mesh(format!(
                "the mesh makes {} cells; at most 2^32 - 2 are supported",
                cells_out.len()
            )));
        }
        let all_triangles = (0..nf).all(|f| mesh.face(f).len() == 3);
        let triangles = all_triangles.then(|| {
            (0..nf)
                .map(|f| {
                    let t = mesh.face(f);
                    [t[0], t[1], t[2]]
                })
                .collect()
        });
        let (neighbours, vertex_on_boundary) = adjacency(&cells_out, positions.len());
        let mut vertex_valence = vec![0u32; positions.len()];
        for c in &cells_out {
            for &v in c {
                vertex_valence[v as usize] += 1;
            }
        }
        Ok(Surface {
            layers,
            recipe: Arc::new(recipe),
            positions,
            normals,
            cells: cells_out,
            neighbours,
            vertex_valence,
            vertex_on_boundary,
            triangles,
            report,
        })
    }

    /// Loads an OBJ and builds its cells.
    pub fn from_obj(path: &std::path::Path, layers: u32) -> Result<Surface> {
        let (mesh, report) = Mesh::from_obj(path)?;
        Surface::new(&mesh, report, layers)
    }

    pub fn layers(&self) -> u32 {
        self.layers
    }
    pub fn num_base_cells(&self) -> usize {
        self.cells.len()
    }
    pub fn num_cells(&self, k: u32) -> u64 {
        self.cells.len() as u64 * cells::cells_per_base(k)
    }
    pub fn positions(&self) -> &[Vec3] {
        &self.positions
    }
    pub fn vertex_normals(&self) -> &[Vec3] {
        &self.normals
    }
    pub fn cells(&self) -> &[[u32; 4]] {
        &self.cells
    }
    /// The input triangles when every face was one (cell 3·t + k is corner k of triangle t).
    pub fn triangles(&self) -> Option<&[[u32; 3]]> {
        self.triangles.as_deref()
    }
    pub fn report(&self) -> &MeshReport {
        &self.report
    }
    pub fn neighbour(&self, cell: u32, edge: u8) -> Option<Neighbour> {
        self.neighbours[cell as usize][edge as usize]
    }
    /// Valence of each corner of a cell (cells around that corner's vertex) and whether the corner
    /// lies on a boundary.
    pub fn corner_valence(&self, cell: u32) -> [(u32, bool); 4] {
        self.cells[cell as usize].map(|v| (self.vertex_valence[v as usize], self.vertex_on_boundary[v as usize]))
    }

    /// Checks a layer index and that its dense arrays fit in memory.
    pub fn check_layer(&self, k: u32) -> Result<()> {
        if k > self.layers {
            return Err(Error::Value(format!("layer must be in 0..={}, got {k}", self.layers)));
        }
        if self.num_cells(k) > MAX_DENSE_CELLS {
            return Err(Error::Value(format!(
                "layer {k} has {} cells, more than the {} a dense per-cell array may hold",
                self.num_cells(k),
                MAX_DENSE_CELLS
            )));
        }
        Ok(())
    }

    fn corners(&self, cell: u32) -> [Vec3; 4] {
        self.cells[cell as usize].map(|v| self.positions[v as usize])
    }

    /// The surface point at (u, v) of a layer-0 cell, on the two-triangle parameterisation.
    pub fn point(&self, cell: u32, uv: Vec2) -> Vec3 {
        let [p00, p10, p11, p01] = self.corners(cell);
        if uv.x >= uv.y {
            p00 + uv.x * (p10 - p00) + uv.y * (p11 - p10)
        } else {
            p00 + uv.x * (p11 - p01) + uv.y * (p01 - p00)
        }
    }

    /// The frame at (u, v): smooth normal n (bilinear in the corner normals) and tangent x = ∂P/∂u
    /// made orthogonal to n (DESIGN.md §2; Appendix B puts n on +y and x on +x).
    pub fn frame(&self, cell: u32, uv: Vec2) -> (Vec3, Vec3) {
        let c = self.cells[cell as usize];
        let nrm = |i: usize| self.normals[c[i] as usize];
        let (u, v) = (uv.x, uv.y);
        let mut n = ((1.0 - u) * (1.0 - v) * nrm(0) + u * (1.0 - v) * nrm(1) + u * v * nrm(2) + (1.0 - u) * v * nrm(3))
            .normalize_or_zero();
        let [p00, p10, p11, p01] = self.corners(cell);
        let dpdu = if u >= v { p10 - p00 } else { p11 - p01 };
        if n == Vec3::ZERO {
            n = (p10 - p00).cross(p01 - p00).normalize_or_zero();
        }
        let x = (dpdu - dpdu.dot(n) * n).normalize_or_zero();
        let x = if x == Vec3::ZERO { n.any_orthonormal_vector() } else { x };
        (n, x)
    }

    /// `f(c, i, j)` for every layer-k cell, in key order, in parallel.
    fn for_each_cell<T: Send>(&self, k: u32, f: impl Fn(u32, u32, u32) -> T + Sync) -> Vec<T> {
        (0..self.num_cells(k))
            .into_par_iter()
            .map(|key| {
                let (c, i, j) = cells::unkey(key, k);
                f(c, i, j)
            })
            .collect()
    }

    fn centre_uv(k: u32, i: u32, j: u32) -> Vec2 {
        let s = 1.0 / (1u32 << k) as f32;
        Vec2::new((i as f32 + 0.5) * s, (j as f32 + 0.5) * s)
    }

    /// Surface point at the centre of every layer-k cell, indexed by key.
    pub fn cell_centers(&self, k: u32) -> Result<Vec<Vec3>> {
        self.check_layer(k)?;
        Ok(self.for_each_cell(k, |c, i, j| self.point(c, Self::centre_uv(k, i, j))))
    }

    /// Normal at the centre of every layer-k cell, indexed by key.
    pub fn cell_normals(&self, k: u32) -> Result<Vec<Vec3>> {
        self.check_layer(k)?;
        Ok(self.for_each_cell(k, |c, i, j| self.frame(c, Self::centre_uv(k, i, j)).0))
    }

    /// The report's Figure 1: one quad per layer-k cell (its (u, v) square's corners on the
    /// surface), four vertices of its own each. Returns (vertices, quads), quads in key order.
    pub fn id_mesh(&self, k: u32) -> Result<(Vec<Vec3>, Vec<[u32; 4]>)> {
        self.check_layer(k)?;
        let s = 1.0 / (1u32 << k) as f32;
        let verts: Vec<[Vec3; 4]> = self.for_each_cell(k, |c, i, j| {
            CORNER_UV.map(|d| self.point(c, Vec2::new((i as f32 + d.x) * s, (j as f32 + d.y) * s)))
        });
        let quads = (0..verts.len() as u32).map(|q| [4 * q, 4 * q + 1, 4 * q + 2, 4 * q + 3]).collect();
        Ok((verts.into_iter().flatten().collect(), quads))
    }

    /// The layer-k cell next to `key` in direction `dir` (0: +u, 1: +v, 2: −u, 3: −v), crossing
    /// into the neighbouring chart where the step leaves the layer-0 cell. Returns the key and how
    /// directions map into the new cell's chart (identity inside a chart).
    pub fn step(&self, key: u64, k: u32, dir: u8) -> Option<(u64, DirMap)> {
        // Inside the layer-0 cell: step the interleaved Morton bits directly.
        let per = cells::cells_per_base(k);
        let m = key & (per - 1);
        let (xs, ys) = (0x5555_5555_5555_5555 & (per - 1), 0xAAAA_AAAA_AAAA_AAAA & (per - 1));
        let stepped = match dir {
            0 => (m & xs != xs).then(|| (((m | !xs).wrapping_add(1)) & xs) | (m & ys)),
            1 => (m & ys != ys).then(|| (((m | !ys).wrapping_add(1)) & ys) | (m & xs)),
            2 => (m & xs != 0).then(|| (((m & xs) - 1) & xs) | (m & ys)),
            _ => (m & ys != 0).then(|| (((m & ys) - 1) & ys) | (m & xs)),
        };
        if let Some(m2) = stepped {
            return Some((key - m + m2, DirMap::IDENTITY));
        }
        let (c, i, j) = cells::unkey(key, k);
        let n = 1u32 << k;
        let inside = match dir {
            0 => (i + 1 < n).then(|| (i + 1, j)),
            1 => (j + 1 < n).then(|| (i, j + 1)),
            2 => (i > 0).then(|| (i - 1, j)),
            _ => (j > 0).then(|| (i, j - 1)),
        };
        if let Some((i2, j2)) = inside {
            return Some((cells::key(c, i2, j2, k), DirMap::IDENTITY));
        }
        // Leaving through edge e at position p along the edge's own direction.
        let (edge, p) = match dir {
            0 => (1u8, j),
            1 => (2, n - 1 - i),
            2 => (3, n - 1 - j),
            _ => (0, i),
        };
        let nb = self.neighbour(c, edge)?;
        let p2 = if nb.same_direction { p } else { n - 1 - p };
        let (i2, j2) = match nb.edge {
            0 => (p2, 0),
            1 => (n - 1, p2),
            2 => (n - 1 - p2, n - 1),
            _ => (0, n - 1 - p2),
        };
        // Travelling inwards from edge e': e0 → +v, e1 → −u, e2 → −v, e3 → +u.
        let arrived = [1u8, 2, 3, 0][nb.edge as usize];
        let map = if nb.same_direction {
            DirMap { mirror: true, offset: (dir + arrived) % 4 }
        } else {
            DirMap { mirror: false, offset: (arrived + 4 - dir) % 4 }
        };
        Some((cells::key(nb.cell, i2, j2, k), map))
    }

    /// Area of every layer-k cell, by key.
    pub fn cell_areas(&self, k: u32) -> Result<Vec<f32>> {
        self.check_layer(k)?;
        Ok(self.for_each_cell(k, |c, i, j| self.cell_area(c, i, j, k)))
    }

    /// Area of cell (c, i, j) at layer k, exact on the two-triangle parameterisation: a cell off
    /// the diagonal lies in one triangle (constant Jacobian); a diagonal cell is half in each.
    pub fn cell_area(&self, c: u32, i: u32, j: u32, k: u32) -> f32 {
        let [p00, p10, p11, p01] = self.corners(c);
        let scale = 1.0 / cells::cells_per_base(k) as f32;
        let a = (p10 - p00).cross(p11 - p10).length();
        let b = (p11 - p01).cross(p01 - p00).length();
        let jacobian = match i.cmp(&j) {
            std::cmp::Ordering::Greater => a,
            std::cmp::Ordering::Less => b,
            std::cmp::Ordering::Equal => 0.5 * (a + b),
        };
        scale * jacobian
    }
}

/// Edge adjacency of quad cells: pairs each cell edge with the one other cell edge on the same
/// undirected vertex pair. Edges used once (boundary) or more than twice (non-manifold) get no
/// neighbour; their vertices are marked as boundary vertices.
fn adjacency(cells: &[[u32; 4]], num_vertices: usize) -> (Vec<[Option<Neighbour>; 4]>, Vec<bool>) {
    // Undirected edge → its uses as (cell, edge, runs from the smaller vertex).
    type Uses = Vec<(u32, u8, bool)>;
    let mut edges: HashMap<(u32, u32), Uses> = HashMap::with_capacity(cells.len() * 2);
    for (c, q) in cells.iter().enumerate() {
        for e in 0..4u8 {
            let (a, b) = (q[e as usize], q[(e as usize + 1) % 4]);
            edges.entry((a.min(b), a.max(b))).or_default().push((c as u32, e, a < b));
        }
    }
    let mut out = vec![[None; 4]; cells.len()];
    let mut boundary = vec![false; num_vertices];
    for (&(a, b), uses) in &edges {
        if let [(c0, e0, d0), (c1, e1, d1)] = uses[..] {
            let same_direction = d0 == d1;
            out[c0 as usize][e0 as usize] = Some(Neighbour { cell: c1, edge: e1, same_direction });
            out[c1 as usize][e1 as usize] = Some(Neighbour { cell: c0, edge: e0, same_direction });
        } else {
            boundary[a as usize] = true;
            boundary[b as usize] = true;
        }
    }
    (out, boundary)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A unit cube of 6 quads, outward-facing.
    pub fn cube() -> Surface {
        let p = [
            [0., 0., 0.],
            [1., 0., 0.],
            [1., 1., 0.],
            [0., 1., 0.],
            [0., 0., 1.],
            [1., 0., 1.],
            [1., 1., 1.],
            [0., 1., 1.],
        ];
        let faces: [[u32; 4]; 6] = [[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [2, 3, 7, 6], [1, 2, 6, 5], [0, 4, 7, 3]];
        let off: Vec<u32> = (0..=6).map(|i| 4 * i).collect();
        let idx: Vec<u32> = faces.iter().flatten().copied().collect();
        let (m, r) = Mesh::new(p.iter().map(|v| Vec3::from(*v)).collect(), &off, &idx, "cube").unwrap();
        Surface::new(&m, r, 3).unwrap()
    }

    fn tetra() -> Surface {
        let p = [[0., 0., 0.], [1., 0., 0.], [0., 1., 0.], [0., 0., 1.]];
        let idx = [0, 2, 1, 0, 1, 3, 1, 2, 3, 0, 3, 2];
        let (m, r) = Mesh::new(p.iter().map(|v| Vec3::from(*v)).collect(), &[0, 3, 6, 9, 12], &idx, "t").unwrap();
        Surface::new(&m, r, 2).unwrap()
    }

    #[test]
    fn cube_corners_have_valence_three_and_adjacency_is_symmetric() {
        for s in [cube(), tetra()] {
            for c in 0..s.num_base_cells() as u32 {
                for e in 0..4u8 {
                    let n = s.neighbour(c, e).expect("closed mesh has no boundary");
                    let back = s.neighbour(n.cell, n.edge).unwrap();
                    assert_eq!((back.cell, back.edge), (c, e));
                    assert!(!n.same_direction, "consistently oriented");
                    // The shared edge's endpoints coincide (reversed traversal).
                    let a0 = s.point(c, CORNER_UV[e as usize]);
                    let b1 = s.point(n.cell, CORNER_UV[(n.edge as usize + 1) % 4]);
                    assert!(a0.distance(b1) < 1e-6);
                }
            }
        }
        let s = cube();
        assert_eq!(s.num_base_cells(), 6);
        for c in 0..6 {
            assert!(s.corner_valence(c).iter().all(|&(v, b)| v == 3 && !b));
        }
        // A tetrahedron splits into 12 quads: original corners valence 3, midpoints 4, centroids 3.
        let t = tetra();
        assert_eq!(t.num_base_cells(), 12);
        assert_eq!(t.num_cells(2), 12 * 16);
        assert_eq!(t.corner_valence(0).map(|c| c.0), [3, 4, 3, 4]);
    }

    #[test]
    fn parameterisation_hits_corners_and_frames_are_orthonormal() {
        let s = tetra();
        for c in 0..12u32 {
            for (k, uv) in CORNER_UV.iter().enumerate() {
                let p = s.point(c, *uv);
                assert!(p.distance(s.positions[s.cells[c as usize][k] as usize]) < 1e-6);
            }
            let (n, x) = s.frame(c, Vec2::new(0.3, 0.6));
            assert!((n.length() - 1.0).abs() < 1e-5 && (x.length() - 1.0).abs() < 1e-5 && n.dot(x).abs() < 1e-5);
        }
        let cube = cube();
        // Face 1 (z = 1) has outward normal +z at its centre and ∂P/∂u along +x.
        let (n, x) = cube.frame(1, Vec2::splat(0.5));
        assert!(n.distance(Vec3::new(0.577, 0.577, 0.577)) < 0.01 || n.z > 0.5);
        assert!(x.x > 0.5);
        let centres = cube.cell_centers(1).unwrap();
        assert_eq!(centres.len(), 24);
        assert!(centres[cells::key(1, 0, 0, 1) as usize].distance(Vec3::new(0.25, 0.25, 1.0)) < 1e-6);
    }

    #[test]
    fn steps_cross_charts_and_come_back() {
        for s in [cube(), tetra()] {
            for k in 0..3 {
                let cell_size = 1.0 / (1u32 << k) as f32;
                for key in 0..s.num_cells(k) {
                    let (c, i, j) = cells::unkey(key, k);
                    let centre = s.point(c, Vec2::new((i as f32 + 0.5) * cell_size, (j as f32 + 0.5) * cell_size));
                    for d in 0..4u8 {
                        let (nk, map) = s.step(key, k, d).expect("closed mesh");
                        // Stepping back (the opposite direction, mapped) returns to the cell.
                        let back = map.apply((d + 2) % 4);
                        assert_eq!(s.step(nk, k, back).map(|x| x.0), Some(key), "k={k} key={key} d={d}");
                        // The neighbour is adjacent on the surface: its centre is about a cell away.
                        let (c2, i2, j2) = cells::unkey(nk, k);
                        let nc = s.point(c2, Vec2::new((i2 as f32 + 0.5) * cell_size, (j2 as f32 + 0.5) * cell_size));
                        assert!(centre.distance(nc) < 1.5 * cell_size, "{centre} {nc}");
                    }
                }
            }
        }
    }

    #[test]
    fn cell_areas_sum_to_the_surface_area() {
        let s = cube();
        for k in 0..3 {
            let total: f32 = s.cell_areas(k).unwrap().iter().sum();
            assert!((total - 6.0).abs() < 1e-4, "{total}");
        }
        let t = tetra();
        let want = 1.5 + 0.75f32.sqrt();
        assert!((t.cell_areas(2).unwrap().iter().sum::<f32>() - want).abs() < 1e-4);
    }

    #[test]
    fn boundaries_and_non_manifold_edges_have_no_neighbour() {
        // Three triangles on one edge (0, 1), plus a fourth closing nothing.
        let p = [[0., 0., 0.], [1., 0., 0.], [0., 1., 0.], [0., -1., 0.], [0., 0., 1.]];
        let idx = [0, 1, 2, 1, 0, 3, 0, 1, 4];
        let (m, r) = Mesh::new(p.iter().map(|v| Vec3::from(*v)).collect(), &[0, 3, 6, 9], &idx, "nm").unwrap();
        assert_eq!(r.non_manifold_edges, 1);
        let s = Surface::new(&m, r, 1).unwrap();
        let mut linked = 0;
        for c in 0..s.num_base_cells() as u32 {
            for e in 0..4 {
                if let Some(n) = s.neighbour(c, e) {
                    linked += 1;
                    assert_eq!(s.neighbour(n.cell, n.edge).map(|b| b.cell), Some(c));
                }
            }
        }
        // Inside each triangle: 3 spokes to the centroid, linked both ways = 6 per triangle.
        assert_eq!(linked, 18);
    }
}
