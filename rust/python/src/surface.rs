//! `vdtex._vdtex.Surface`: the layer-0 cells of a mesh and the hierarchy over them.

use crate::errors::IntoPy;
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArray3, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;
use std::sync::{Arc, Mutex};
use vdtex_core::gpu::GpuMesh;
use vdtex_core::{Mesh, MeshReport};

#[pyclass(module = "vdtex._vdtex", name = "Surface", frozen)]
pub struct PySurface {
    pub inner: Arc<vdtex_core::Surface>,
    /// Uploaded on first rasterisation, then shared by every view of this surface.
    gpu: Mutex<Option<Arc<GpuMesh>>>,
}

impl PySurface {
    fn wrap(inner: vdtex_core::Surface) -> Self {
        PySurface { inner: Arc::new(inner), gpu: Mutex::new(None) }
    }

    /// Wraps a surface shared with a model (one loaded from a `.vdt` file).
    pub(crate) fn from_shared(inner: Arc<vdtex_core::Surface>) -> Self {
        PySurface { inner, gpu: Mutex::new(None) }
    }

    pub fn gpu_mesh(&self) -> PyResult<Arc<GpuMesh>> {
        let mut g = self.gpu.lock().map_err(|_| crate::errors::input_err("surface lock poisoned"))?;
        if let Some(m) = g.as_ref() {
            return Ok(m.clone());
        }
        let m = Arc::new(GpuMesh::new(&self.inner).py_err()?);
        *g = Some(m.clone());
        Ok(m)
    }
}

fn vec3s<'py>(py: Python<'py>, v: Vec<glam::Vec3>) -> Bound<'py, PyArray2<f32>> {
    let n = v.len();
    let flat: Vec<f32> = v.into_iter().flat_map(|p| p.to_array()).collect();
    Array2::from_shape_vec((n, 3), flat).expect("n×3").into_pyarray(py)
}

fn report_warnings(r: &MeshReport, source: &str) -> Vec<String> {
    r.warnings(source)
}

#[pymethods]
impl PySurface {
    /// Builds cells from positions (n, 3) float64 and CSR faces: `face_offsets` (m + 1,) and
    /// `face_indices` (k,), both int64. `source` names the input in messages.
    #[new]
    #[pyo3(signature = (vertices, face_offsets, face_indices, layers, source))]
    fn new(
        py: Python<'_>,
        vertices: PyReadonlyArray2<'_, f64>,
        face_offsets: PyReadonlyArray1<'_, i64>,
        face_indices: PyReadonlyArray1<'_, i64>,
        layers: u32,
        source: &str,
    ) -> PyResult<Self> {
        let v = vertices.as_array();
        if v.ncols() != 3 {
            return Err(crate::errors::input_err(format!("vertices must have shape (n, 3), got {:?}", v.shape())));
        }
        let positions: Vec<glam::Vec3> =
            v.rows().into_iter().map(|r| glam::DVec3::new(r[0], r[1], r[2]).as_vec3()).collect();
        let to_u32 = |a: &PyReadonlyArray1<'_, i64>, what: &str| -> PyResult<Vec<u32>> {
            a.as_array()
                .iter()
                .map(|&x| {
                    u32::try_from(x).map_err(|_| {
                        crate::errors::input_err(format!("{source}: {what} contains {x}; expected indices in 0..2^32"))
                    })
                })
                .collect()
        };
        let off = to_u32(&face_offsets, "face offsets")?;
        let idx = to_u32(&face_indices, "faces")?;
        let source = source.to_string();
        let s = py
            .detach(move || {
                let (mesh, report) = Mesh::new(positions, &off, &idx, &source)?;
                vdtex_core::Surface::new(&mesh, report, layers)
            })
            .py_err()?;
        Ok(Self::wrap(s))
    }

    /// Loads an OBJ file (polygons of any size).
    #[staticmethod]
    fn from_obj(py: Python<'_>, path: std::path::PathBuf, layers: u32) -> PyResult<Self> {
        let s = py.detach(move || vdtex_core::Surface::from_obj(&path, layers)).py_err()?;
        Ok(Self::wrap(s))
    }

    /// Warnings from cleaning the mesh (dropped faces, non-manifold edges), for the caller to emit.
    fn warnings(&self, source: &str) -> Vec<String> {
        report_warnings(self.inner.report(), source)
    }

    #[getter]
    fn layers(&self) -> u32 {
        self.inner.layers()
    }
    #[getter]
    fn num_base_cells(&self) -> usize {
        self.inner.num_base_cells()
    }
    fn num_cells(&self, k: u32) -> PyResult<u64> {
        if k > self.inner.layers() {
            return Err(crate::errors::input_err(format!("layer must be in 0..={}, got {k}", self.inner.layers())));
        }
        Ok(self.inner.num_cells(k))
    }
    fn cell_centers<'py>(&self, py: Python<'py>, k: u32) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let s = self.inner.clone();
        Ok(vec3s(py, py.detach(move || s.cell_centers(k)).py_err()?))
    }
    fn cell_normals<'py>(&self, py: Python<'py>, k: u32) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let s = self.inner.clone();
        Ok(vec3s(py, py.detach(move || s.cell_normals(k)).py_err()?))
    }
    fn id_mesh<'py>(
        &self,
        py: Python<'py>,
        k: u32,
    ) -> PyResult<(Bound<'py, PyArray2<f32>>, Bound<'py, PyArray2<i64>>)> {
        let s = self.inner.clone();
        let (v, q) = py.detach(move || s.id_mesh(k)).py_err()?;
        let n = q.len();
        let quads: Vec<i64> = q.into_iter().flat_map(|c| c.map(i64::from)).collect();
        Ok((vec3s(py, v), Array2::from_shape_vec((n, 4), quads).expect("n×4").into_pyarray(py)))
    }
    /// Cell-mesh vertices (input vertices, then edge midpoints, then face centroids), (n, 3) float32.
    #[getter]
    fn positions<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f32>> {
        vec3s(py, self.inner.positions().to_vec())
    }
    /// Layer-0 cells as corner indices P00, P10, P11, P01 into `positions`, (N, 4) int64.
    #[getter]
    fn cells<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<i64>> {
        let c = self.inner.cells();
        let flat: Vec<i64> = c.iter().flat_map(|q| q.map(i64::from)).collect();
        Array2::from_shape_vec((c.len(), 4), flat).expect("n×4").into_pyarray(py)
    }
    /// (neighbour (N, 4) int64, −1 on boundaries; neighbour_edge (N, 4) int8; same_direction (N, 4) bool).
    fn adjacency<'py>(
        &self,
        py: Python<'py>,
    ) -> (Bound<'py, PyArray2<i64>>, Bound<'py, PyArray2<i8>>, Bound<'py, PyArray2<bool>>) {
        let n = self.inner.num_base_cells();
        let (mut cell, mut edge, mut same) =
            (Vec::with_capacity(4 * n), Vec::with_capacity(4 * n), Vec::with_capacity(4 * n));
        for c in 0..n as u32 {
            for e in 0..4 {
                match self.inner.neighbour(c, e) {
                    Some(nb) => {
                        cell.push(nb.cell as i64);
                        edge.push(nb.edge as i8);
                        same.push(nb.same_direction);
                    }
                    None => {
                        cell.push(-1);
                        edge.push(-1);
                        same.push(false);
                    }
                }
            }
        }
        (
            Array2::from_shape_vec((n, 4), cell).expect("n×4").into_pyarray(py),
            Array2::from_shape_vec((n, 4), edge).expect("n×4").into_pyarray(py),
            Array2::from_shape_vec((n, 4), same).expect("n×4").into_pyarray(py),
        )
    }
    /// (valence (N, 4) int32, on_boundary (N, 4) bool) per cell corner.
    fn corner_valence<'py>(&self, py: Python<'py>) -> (Bound<'py, PyArray2<i32>>, Bound<'py, PyArray2<bool>>) {
        let n = self.inner.num_base_cells();
        let (mut val, mut bnd) = (Vec::with_capacity(4 * n), Vec::with_capacity(4 * n));
        for c in 0..n as u32 {
            for (v, b) in self.inner.corner_valence(c) {
                val.push(v as i32);
                bnd.push(b);
            }
        }
        (
            Array2::from_shape_vec((n, 4), val).expect("n×4").into_pyarray(py),
            Array2::from_shape_vec((n, 4), bnd).expect("n×4").into_pyarray(py),
        )
    }
    /// Surface points, normals and tangents at (cell, u, v): `cells` (n,) int64, `uv` (n, 2)
    /// float32. Returns (n, 3, 3) float32: [:, 0] points, [:, 1] normals, [:, 2] tangents.
    fn evaluate<'py>(
        &self,
        py: Python<'py>,
        cells: PyReadonlyArray1<'_, i64>,
        uv: PyReadonlyArray2<'_, f32>,
    ) -> PyResult<Bound<'py, PyArray3<f32>>> {
        let (c, uv) = (cells.as_array(), uv.as_array());
        if uv.ncols() != 2 || uv.nrows() != c.len() {
            return Err(crate::errors::input_err(format!(
                "uv must have shape ({}, 2) to match cells, got {:?}",
                c.len(),
                uv.shape()
            )));
        }
        let n = self.inner.num_base_cells() as i64;
        if let Some(bad) = c.iter().find(|&&x| x < 0 || x >= n) {
            return Err(crate::errors::input_err(format!(
                "cells contains {bad}; expected layer-0 cell indices in 0..{n}"
            )));
        }
        let mut out = Vec::with_capacity(c.len() * 9);
        for (i, &cell) in c.iter().enumerate() {
            let q = glam::Vec2::new(uv[[i, 0]].clamp(0.0, 1.0), uv[[i, 1]].clamp(0.0, 1.0));
            let p = self.inner.point(cell as u32, q);
            let (nrm, x) = self.inner.frame(cell as u32, q);
            out.extend(p.to_array());
            out.extend(nrm.to_array());
            out.extend(x.to_array());
        }
        Ok(numpy::ndarray::Array3::from_shape_vec((c.len(), 3, 3), out).expect("n×3×3").into_pyarray(py))
    }
    /// Layer-k keys of points (cell, u, v): `cells` (n,) int64, `uv` (n, 2) float32 → (n,) int64.
    fn cell_keys<'py>(
        &self,
        py: Python<'py>,
        k: u32,
        cells: PyReadonlyArray1<'_, i64>,
        uv: PyReadonlyArray2<'_, f32>,
    ) -> PyResult<Bound<'py, PyArray1<i64>>> {
        if k > self.inner.layers() {
            return Err(crate::errors::input_err(format!("layer must be in 0..={}, got {k}", self.inner.layers())));
        }
        let (c, uv) = (cells.as_array(), uv.as_array());
        if uv.ncols() != 2 || uv.nrows() != c.len() {
            return Err(crate::errors::input_err(format!("uv must have shape ({}, 2), got {:?}", c.len(), uv.shape())));
        }
        let keys: Vec<i64> = c
            .iter()
            .enumerate()
            .map(|(i, &cell)| vdtex_core::geometry::cells::key_at(cell as u32, uv[[i, 0]], uv[[i, 1]], k) as i64)
            .collect();
        Ok(keys.into_pyarray(py))
    }
}
