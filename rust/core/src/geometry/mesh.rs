//! Polygon meshes as they come in (OBJ through tobj, or arrays), validated and cleaned.
//!
//! Bad input is an error that names the face, vertex or file line; harmless defects of reconstructed
//! meshes (zero-area faces) are dropped and reported as warnings, never silently.

use crate::error::{Error, Result};
use glam::Vec3;
use std::collections::HashMap;
use std::path::Path;

/// A polygon mesh: positions and faces of any size in CSR form (`face_offsets` has one entry per
/// face plus one; face f is `face_indices[face_offsets[f]..face_offsets[f + 1]]`).
#[derive(Clone, Debug, Default)]
pub struct Mesh {
    pub positions: Vec<Vec3>,
    pub face_offsets: Vec<u32>,
    pub face_indices: Vec<u32>,
}

/// What cleaning a mesh changed; the Python layer turns each count into one warning.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct MeshReport {
    /// Faces dropped because their area is zero.
    pub zero_area_faces: usize,
    /// Edges shared by more than two faces; they become boundaries.
    pub non_manifold_edges: usize,
    /// OBJ statements vdtex does not know (and ignores): how many, and the first one's line
    /// number and keyword. Not saved with a model (it describes the file read).
    pub unknown_statements: Option<(usize, usize, String)>,
}

impl MeshReport {
    /// Human-readable warnings, one per non-zero count.
    pub fn warnings(&self, source: &str) -> Vec<String> {
        let mut w = Vec::new();
        if self.zero_area_faces > 0 {
            w.push(format!("{source}: dropped {} zero-area face(s)", self.zero_area_faces));
        }
        if self.non_manifold_edges > 0 {
            w.push(format!(
                "{source}: {} edge(s) are shared by more than two faces (non-manifold); they are treated as boundaries",
                self.non_manifold_edges
            ));
        }
        if let Some((count, line, keyword)) = &self.unknown_statements {
            w.push(format!(
                "{source}: ignored {count} unknown OBJ statement(s); the first, `{keyword}`, at line {line}"
            ));
        }
        w
    }
}

impl Mesh {
    pub fn num_faces(&self) -> usize {
        self.face_offsets.len().saturating_sub(1)
    }

    pub fn face(&self, f: usize) -> &[u32] {
        &self.face_indices[self.face_offsets[f] as usize..self.face_offsets[f + 1] as usize]
    }

    /// Builds a mesh from positions and CSR faces, validating everything. `source` names the input
    /// in messages ("mesh.obj", "faces array"). Zero-area faces are dropped and counted.
    pub fn new(
        positions: Vec<Vec3>,
        face_offsets: &[u32],
        face_indices: &[u32],
        source: &str,
    ) -> Result<(Mesh, MeshReport)> {
        if let Some((i, p)) = positions.iter().enumerate().find(|(_, p)| !p.is_finite()) {
            return Err(Error::Mesh(format!(
                "{source}: vertex {i} has a non-finite position ({}, {}, {}); expected finite coordinates",
                p.x, p.y, p.z
            )));
        }
        check_scale(&positions, source)?;
        if face_offsets.is_empty() || face_offsets[0] != 0 {
            return Err(Error::Value(format!("{source}: face offsets must start at 0")));
        }
        if *face_offsets.last().unwrap_or(&0) as usize != face_indices.len()
            || face_offsets.windows(2).any(|w| w[1] < w[0])
        {
            return Err(Error::Value(format!(
                "{source}: face offsets must be non-decreasing and end at the number of indices ({})",
                face_indices.len()
            )));
        }
        let n = positions.len();
        let mut mesh = Mesh { positions, face_offsets: vec![0], face_indices: Vec::with_capacity(face_indices.len()) };
        let mut report = MeshReport::default();
        let mut poly = Vec::new();
        for f in 0..face_offsets.len() - 1 {
            let face = &face_indices[face_offsets[f] as usize..face_offsets[f + 1] as usize];
            if let Some(&bad) = face.iter().find(|&&i| i as usize >= n) {
                return Err(Error::Mesh(format!(
                    "{source}: face {f} refers to vertex {bad} but the mesh has {n} vertices"
                )));
            }
            // Repeated consecutive corners (a, b, b, c) are a smaller polygon in disguise.
            poly.clear();
            for (k, &i) in face.iter().enumerate() {
                if face[(k + 1) % face.len()] != i {
                    poly.push(i);
                }
            }
            let mut distinct = poly.clone();
            distinct.sort_unstable();
            distinct.dedup();
            if distinct.len() < 3 {
                return Err(Error::Mesh(format!(
                    "{source}: face {f} has {} distinct vertices {:?}; a face needs at least 3",
                    distinct.len(),
                    face
                )));
            }
            if distinct.len() != poly.len() {
                return Err(Error::Mesh(format!(
                    "{source}: face {f} visits a vertex twice {face:?}; faces must be simple polygons"
                )));
            }
            if newell_normal(&mesh.positions, &poly).length_squared() == 0.0 {
                report.zero_area_faces += 1;
                continue;
            }
            mesh.face_indices.extend_from_slice(&poly);
            mesh.face_offsets.push(mesh.face_indices.len() as u32);
        }
        if mesh.num_faces() == 0 {
            return Err(Error::Mesh(format!("{source}: the mesh has no faces with non-zero area")));
        }
        report.non_manifold_edges = mesh.count_non_manifold_edges();
        Ok((mesh, report))
    }

    /// Loads an OBJ file (polygons of any size) through tobj. Parse errors name the line.
    pub fn from_obj(path: &Path) -> Result<(Mesh, MeshReport)> {
        let source = path.display().to_string();
        let bytes = std::fs::read(path).map_err(Error::io(path))?;
        // tobj reads lines as UTF-8 and fails on any other byte, naming no line; a Latin-1 byte
        // in a comment or a group name is no reason to refuse a mesh (one in a number still fails
        // to parse, with its line).
        let text = String::from_utf8_lossy(&bytes);
        let unknown = scan_obj(&source, &text)?;
        let opts =
            tobj::LoadOptions { triangulate: false, single_index: false, ignore_points: true, ignore_lines: true };
        let mut reader = std::io::BufReader::new(text.as_bytes());
        let (models, _) = tobj::load_obj_buf(&mut reader, &opts, |_| Err(tobj::LoadError::OpenFileFailed))
            .map_err(|e| Error::Mesh(locate_obj_error(&source, &bytes, e)))?;
        // tobj re-indexes vertices per model (group / object / material); weld what models share.
        let mut positions = Vec::new();
        let mut offsets = vec![0u32];
        let mut indices = Vec::new();
        let mut welded: HashMap<[u32; 3], u32> = HashMap::new();
        for (m, model) in models.iter().enumerate() {
            let mesh = &model.mesh;
            let remap: Vec<u32> = mesh
                .positions
                .chunks_exact(3)
                .map(|p| {
                    let v = Vec3::new(p[0], p[1], p[2]);
                    let bits = [v.x.to_bits(), v.y.to_bits(), v.z.to_bits()];
                    if models.len() > 1 {
                        if let Some(&i) = welded.get(&bits) {
                            if m > 0 {
                                return i;
                            }
                        }
                    }
                    let i = positions.len() as u32;
                    positions.push(v);
                    if models.len() > 1 {
                        welded.entry(bits).or_insert(i);
                    }
                    i
                })
                .collect();
            let mut start = 0usize;
            let arities: Vec<u32> =
                if mesh.face_arities.is_empty() { vec![3; mesh.indices.len() / 3] } else { mesh.face_arities.clone() };
            for a in arities {
                let a = a as usize;
                indices.extend(mesh.indices[start..start + a].iter().map(|&i| remap[i as usize]));
                offsets.push(indices.len() as u32);
                start += a;
            }
        }
        if indices.is_empty() {
            return Err(Error::Mesh(format!("{source}: the file has no faces (`f` lines)")));
        }
        let (mesh, mut report) = Mesh::new(positions, &offsets, &indices, &source)?;
        report.unknown_statements = unknown;
        Ok((mesh, report))
    }

    /// Counts undirected edges used by more than two faces.
    fn count_non_manifold_edges(&self) -> usize {
        let mut uses: HashMap<(u32, u32), u32> = HashMap::with_capacity(self.face_indices.len());
        for f in 0..self.num_faces() {
            let face = self.face(f);
            for k in 0..face.len() {
                let (a, b) = (face[k], face[(k + 1) % face.len()]);
                *uses.entry((a.min(b), a.max(b))).or_insert(0) += 1;
            }
        }
        uses.values().filter(|&&n| n > 2).count()
    }
}

/// The largest coordinate magnitude vdtex accepts: its maths is f32, whose products of up to
/// four coordinates (areas of projected cells, squared distances squared) overflow past about
/// 1e9.5. A sphere scaled by 1e10 measured another camera depth than at 1, and by 1e11 rendered
/// NaN pixels; at 1e9 it renders as at 1 (`tests/test_ranges.py`).
pub const MAX_COORDINATE: f32 = 1e9;

/// The smallest extent (the bounding box's largest side) of a mesh vdtex accepts: below it
/// the f32 products of its edges underflow and its faces lose their area (at 1e-12).
pub const MIN_EXTENT: f32 = 1e-8;

/// Refuses positions that f32 maths cannot handle, naming the way out (scale the scene).
fn check_scale(positions: &[Vec3], source: &str) -> Result<()> {
    if let Some((i, p)) = positions.iter().enumerate().find(|(_, p)| p.abs().max_element() > MAX_COORDINATE) {
        return Err(Error::Mesh(format!(
            "{source}: vertex {i} has a coordinate of {:e}; vdtex computes in single precision, which \
             cannot handle coordinates beyond ±{MAX_COORDINATE:e}: scale the mesh and its cameras down",
            p.abs().max_element()
        )));
    }
    let (lo, hi) = positions.iter().fold((Vec3::MAX, Vec3::MIN), |(l, h), p| (l.min(*p), h.max(*p)));
    let extent = (hi - lo).max_element();
    if extent > 0.0 && extent < MIN_EXTENT {
        return Err(Error::Mesh(format!(
            "{source}: the mesh spans only {extent:e} (its bounding box's largest side); vdtex computes in \
             single precision, which loses faces smaller than about {MIN_EXTENT:e}: scale the mesh and its \
             cameras up"
        )));
    }
    Ok(())
}

/// Newell's normal of a polygon: its direction is the polygon normal, its length twice the area.
pub fn newell_normal(positions: &[Vec3], poly: &[u32]) -> Vec3 {
    let c = poly.iter().map(|&i| positions[i as usize]).sum::<Vec3>() / poly.len() as f32;
    let mut n = Vec3::ZERO;
    for k in 0..poly.len() {
        let a = positions[poly[k] as usize] - c;
        let b = positions[poly[(k + 1) % poly.len()] as usize] - c;
        n += a.cross(b);
    }
    n
}

/// The statements of the OBJ format (geometry, grouping, display and free-form ones); others are
/// counted and reported once.
const OBJ_STATEMENTS: &[&str] = &[
    "v",
    "vt",
    "vn",
    "vp",
    "f",
    "l",
    "p",
    "o",
    "g",
    "s",
    "mg",
    "mtllib",
    "usemtl",
    "maplib",
    "usemap",
    "cstype",
    "deg",
    "bmat",
    "step",
    "curv",
    "curv2",
    "surf",
    "parm",
    "trim",
    "hole",
    "scrv",
    "sp",
    "end",
    "con",
    "bevel",
    "c_interp",
    "d_interp",
    "lod",
    "shadow_obj",
    "trace_obj",
    "call",
    "csh",
];

/// What tobj passes over silently: a face with fewer than 3 corners is an error naming its line
/// (tobj would drop it, and the mesh would lose a face without a word); unknown statements are
/// returned as (count, first line, its keyword) for one warning.
fn scan_obj(source: &str, text: &str) -> Result<Option<(usize, usize, String)>> {
    let mut unknown: Option<(usize, usize, String)> = None;
    for (n, line) in text.lines().enumerate() {
        let mut words = line.split_whitespace();
        let Some(keyword) = words.next() else { continue };
        if keyword.starts_with('#') {
            continue;
        }
        if keyword == "f" {
            let corners = words.count();
            if corners < 3 {
                return Err(Error::Mesh(format!(
                    "{source} line {}: a face needs at least 3 vertices, found {corners} (`{}`)",
                    n + 1,
                    line.trim()
                )));
            }
        } else if !OBJ_STATEMENTS.contains(&keyword) {
            match &mut unknown {
                Some((count, _, _)) => *count += 1,
                None => unknown = Some((1, n + 1, keyword.chars().take(40).collect())),
            }
        }
    }
    Ok(unknown)
}

/// tobj reports what failed but not where: find the first line that fails the same check.
fn locate_obj_error(source: &str, bytes: &[u8], err: tobj::LoadError) -> String {
    let text = String::from_utf8_lossy(bytes);
    let total_v = text.lines().filter(|l| l.split_whitespace().next() == Some("v")).count();
    let mut v_so_far = 0usize;
    for (n, line) in text.lines().enumerate() {
        let mut words = line.split_whitespace();
        let what = match words.next() {
            Some("v") => {
                v_so_far += 1;
                let coords: Vec<&str> = words.collect();
                if coords.len() < 3 || coords.iter().take(3).any(|w| w.parse::<f32>().is_err()) {
                    Some(format!("expected a vertex `v x y z` with 3 numbers, found `{}`", line.trim()))
                } else {
                    None
                }
            }
            Some("f") => words.find_map(|w| {
                let idx = w.split('/').next().unwrap_or("");
                match idx.parse::<i64>() {
                    Err(_) => Some(format!("face corner `{w}` is not a vertex index")),
                    Ok(0) => Some("face refers to vertex 0; OBJ indices start at 1".to_string()),
                    Ok(i) if i > 0 && i as usize > total_v => {
                        Some(format!("face refers to vertex {i} but the file has {total_v} vertices"))
                    }
                    Ok(i) if i < 0 && (-i) as usize > v_so_far => {
                        Some(format!("face refers to relative vertex {i} but only {v_so_far} vertices precede it"))
                    }
                    _ => None,
                }
            }),
            _ => None,
        };
        if let Some(what) = what {
            return format!("{source} line {}: {what}", n + 1);
        }
    }
    format!("{source}: could not parse the OBJ file ({err})")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tri_mesh(pos: &[[f32; 3]], faces: &[&[u32]]) -> Result<(Mesh, MeshReport)> {
        let mut off = vec![0];
        let mut idx = Vec::new();
        for f in faces {
            idx.extend_from_slice(f);
            off.push(idx.len() as u32);
        }
        Mesh::new(pos.iter().map(|p| Vec3::from(*p)).collect(), &off, &idx, "test")
    }

    const SQUARE: [[f32; 3]; 4] = [[0., 0., 0.], [1., 0., 0.], [1., 1., 0.], [0., 1., 0.]];

    #[test]
    fn scales_f32_cannot_handle_are_refused_with_the_way_out() {
        let scaled = |s: f32| SQUARE.map(|p| p.map(|x| x * s));
        for s in [1e-7, 1.0, 1e6, 1e9] {
            assert!(tri_mesh(&scaled(s), &[&[0, 1, 2, 3]]).is_ok(), "{s}");
        }
        let e = tri_mesh(&scaled(1e25), &[&[0, 1, 2, 3]]).unwrap_err().to_string();
        assert!(
            e.contains("vertex 1 has a coordinate of 1e25") && e.contains("scale the mesh and its cameras down"),
            "{e}"
        );
        let e = tri_mesh(&scaled(1e-12), &[&[0, 1, 2, 3]]).unwrap_err().to_string();
        assert!(e.contains("spans only 1e-12") && e.contains("scale the mesh and its cameras up"), "{e}");
        // A mesh of one point is not a scale problem: its faces have no area.
        let e = tri_mesh(&[[2.0; 3]; 3], &[&[0, 1, 2]]).unwrap_err().to_string();
        assert!(e.contains("no faces with non-zero area"), "{e}");
    }

    #[test]
    fn rejects_out_of_range_and_degenerate_faces() {
        let e = tri_mesh(&SQUARE, &[&[0, 1, 9]]).unwrap_err().to_string();
        assert!(e.contains("face 0 refers to vertex 9") && e.contains("4 vertices"), "{e}");
        let e = tri_mesh(&SQUARE, &[&[0, 1, 1]]).unwrap_err().to_string();
        assert!(e.contains("2 distinct vertices"), "{e}");
        let mut p = SQUARE;
        p[2][1] = f32::NAN;
        let e = tri_mesh(&p, &[&[0, 1, 2]]).unwrap_err().to_string();
        assert!(e.contains("vertex 2") && e.contains("non-finite"), "{e}");
    }

    #[test]
    fn drops_zero_area_faces_and_counts_non_manifold_edges() {
        let pos = [[0., 0., 0.], [1., 0., 0.], [2., 0., 0.], [0., 1., 0.], [0., -1., 0.], [0., 0., 1.]];
        // Face 1 is collinear (zero area); faces 0, 2, 3 share edge (0, 1).
        let (m, r) = tri_mesh(&pos, &[&[0, 1, 3], &[0, 1, 2], &[1, 0, 4], &[0, 1, 5]]).unwrap();
        assert_eq!(m.num_faces(), 3);
        assert_eq!(r, MeshReport { zero_area_faces: 1, non_manifold_edges: 1, unknown_statements: None });
        assert_eq!(r.warnings("m").len(), 2);
    }

    #[test]
    fn obj_errors_name_the_line() {
        let dir = std::env::temp_dir().join(format!("vdtex-mesh-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let cases = [
            ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n", "line 4", "vertex 4"),
            ("v 0 0 0\nv 1 0 x\nv 0 1 0\nf 1 2 3\n", "line 2", "3 numbers"),
            ("v 0 0 0\nv 1 0 0\nv 0 1 0\n# c\nf 1 2 a\n", "line 5", "not a vertex index"),
        ];
        for (k, (text, line, what)) in cases.iter().enumerate() {
            let p = dir.join(format!("bad{k}.obj"));
            std::fs::write(&p, text).unwrap();
            let e = Mesh::from_obj(&p).unwrap_err().to_string();
            assert!(e.contains(line) && e.contains(what), "{e}");
        }
        let e = Mesh::from_obj(&dir.join("missing.obj")).unwrap_err().to_string();
        assert!(e.contains("missing.obj"), "{e}");
        let p = dir.join("quad.obj");
        std::fs::write(&p, "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 2 0 0\nf 1 2 3 4\nf 2 5 3\n").unwrap();
        let (m, _) = Mesh::from_obj(&p).unwrap();
        assert_eq!((m.positions.len(), m.num_faces(), m.face(0).len(), m.face(1).len()), (5, 2, 4, 3));
    }
}
