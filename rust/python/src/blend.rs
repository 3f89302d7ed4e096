//! `vdtex._vdtex.BlendFunction`: the blend function of Appendix A on its own.

use crate::errors::IntoPy;
use glam::Vec3;
use pyo3::prelude::*;
use vdtex_core::texture::blend::{BlendFunction, BlendPoint};

/// [(position, direction, value)] → checked blend points.
pub fn points_of(points: Vec<([f32; 3], [f32; 3], f32)>) -> PyResult<Vec<BlendPoint>> {
    points.into_iter().map(|(p, d, v)| BlendPoint::new(Vec3::from(p), Vec3::from(d), v).py_err()).collect()
}

#[pyclass(module = "vdtex._vdtex", name = "BlendFunction", frozen)]
pub struct PyBlendFunction {
    inner: BlendFunction,
}

#[pymethods]
impl PyBlendFunction {
    /// points: [(position, direction, value)]; c_v, c_p: falloffs (None = defaults; with one
    /// point c_p is its distance to the origin).
    #[new]
    #[pyo3(signature = (points, c_v=None, c_p=None))]
    fn new(points: Vec<([f32; 3], [f32; 3], f32)>, c_v: Option<f32>, c_p: Option<f32>) -> PyResult<Self> {
        Ok(PyBlendFunction { inner: BlendFunction::new(points_of(points)?, c_v, c_p, Vec3::ZERO).py_err()? })
    }
    fn __call__(&self, position: [f32; 3], direction: [f32; 3]) -> f32 {
        self.inner.eval(Vec3::from(position), Vec3::from(direction))
    }
    #[getter]
    fn c_v(&self) -> f32 {
        self.inner.c_v()
    }
    #[getter]
    fn c_p(&self) -> f32 {
        self.inner.c_p()
    }
}
