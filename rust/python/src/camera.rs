//! `vdtex._vdtex.Camera`: a pinhole camera in the OpenCV/COLMAP convention.

use crate::errors::IntoPy;
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;

#[pyclass(module = "vdtex._vdtex", name = "Camera", frozen)]
#[derive(Clone)]
pub struct PyCamera {
    pub inner: vdtex_core::Camera,
}

fn mat3(a: &PyReadonlyArray2<'_, f64>, name: &str) -> PyResult<[[f64; 3]; 3]> {
    let a = a.as_array();
    if a.shape() != [3, 3] {
        return Err(crate::errors::input_err(format!("{name} must have shape (3, 3), got {:?}", a.shape())));
    }
    Ok([0, 1, 2].map(|i| [0, 1, 2].map(|j| a[[i, j]])))
}

#[pymethods]
impl PyCamera {
    /// K (3, 3), R (3, 3), t (3,) float64; size (width, height) in pixels.
    #[new]
    fn new(
        k: PyReadonlyArray2<'_, f64>,
        r: PyReadonlyArray2<'_, f64>,
        t: PyReadonlyArray1<'_, f64>,
        size: (u32, u32),
    ) -> PyResult<Self> {
        let t = t.as_array();
        if t.len() != 3 {
            return Err(crate::errors::input_err(format!("t must have shape (3,), got {:?}", t.shape())));
        }
        let inner = vdtex_core::Camera::new(mat3(&k, "K")?, mat3(&r, "R")?, [t[0], t[1], t[2]], size).py_err()?;
        Ok(PyCamera { inner })
    }
    #[getter(K)]
    fn k<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        Array2::from_shape_vec((3, 3), self.inner.k().concat()).expect("3×3").into_pyarray(py)
    }
    #[getter(R)]
    fn r<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        Array2::from_shape_vec((3, 3), self.inner.r().concat()).expect("3×3").into_pyarray(py)
    }
    #[getter]
    fn t<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.inner.t().to_array().to_vec().into_pyarray(py)
    }
    #[getter]
    fn size(&self) -> (u32, u32) {
        self.inner.size()
    }
    #[getter]
    fn position<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.inner.position().to_array().to_vec().into_pyarray(py)
    }
    /// The same camera for an image of `size`: K scaled per axis (`Camera::resized`).
    fn resized(&self, size: (u32, u32)) -> PyResult<PyCamera> {
        Ok(PyCamera { inner: self.inner.resized(size).py_err()? })
    }
    /// points (n, 3) float64 → (pixels (n, 2) float64, depth (n,) float64 camera z).
    fn project<'py>(
        &self,
        py: Python<'py>,
        points: PyReadonlyArray2<'_, f64>,
    ) -> PyResult<(Bound<'py, PyArray2<f64>>, Bound<'py, PyArray1<f64>>)> {
        let p = points.as_array();
        if p.ncols() != 3 {
            return Err(crate::errors::input_err(format!("points must have shape (n, 3), got {:?}", p.shape())));
        }
        let (mut px, mut z) = (Vec::with_capacity(2 * p.nrows()), Vec::with_capacity(p.nrows()));
        for row in p.rows() {
            let (q, d) = self.inner.project(glam::DVec3::new(row[0], row[1], row[2]));
            px.extend([q.x, q.y]);
            z.push(d);
        }
        Ok((Array2::from_shape_vec((p.nrows(), 2), px).expect("n×2").into_pyarray(py), z.into_pyarray(py)))
    }
}
