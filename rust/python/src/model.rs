//! `vdtex._vdtex.Model`: views and the pyramids built from them.

use crate::errors::IntoPy;
use crate::surface::PySurface;
use crate::view::PyView;
use numpy::ndarray::{Array2, Array4};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArray4, PyReadonlyArray2};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use std::sync::{Arc, Mutex};
use vdtex_core::fade::FadeCurve;
use vdtex_core::model::{Extreme, Model, Settings};
use vdtex_core::pyramid::{Pyramid, upsample};

#[pyclass(module = "vdtex._vdtex", name = "Model", frozen)]
pub struct PyModel {
    inner: Mutex<Model>,
}

fn curve_of(fade: &Bound<'_, PyAny>) -> PyResult<FadeCurve> {
    if let Ok(s) = fade.extract::<String>() {
        return match s.as_str() {
            "linear" => Ok(FadeCurve::Linear),
            "smoothstep" => Ok(FadeCurve::Smoothstep),
            other => Err(PyValueError::new_err(format!(
                "fade must be \"linear\", \"smoothstep\" or control points (m, 2), got {other:?}"
            ))),
        };
    }
    let a: PyReadonlyArray2<'_, f32> = fade.extract()?;
    let a = a.as_array();
    if a.ncols() != 2 {
        return Err(PyValueError::new_err(format!("fade control points must have shape (m, 2), got {:?}", a.shape())));
    }
    FadeCurve::points(a.rows().into_iter().map(|r| glam::Vec2::new(r[0], r[1])).collect()).py_err()
}

fn extreme_of(e: &Bound<'_, PyAny>) -> PyResult<Extreme> {
    if e.is_none() {
        return Ok(Extreme::None);
    }
    if let Ok(s) = e.extract::<String>() {
        return match s.as_str() {
            "auto" => Ok(Extreme::Auto),
            other => Err(PyValueError::new_err(format!(
                "extreme_points must be None, \"auto\" or (k, 3) positions, got {other:?}"
            ))),
        };
    }
    let a: PyReadonlyArray2<'_, f64> = e.extract()?;
    let a = a.as_array();
    if a.ncols() != 3 {
        return Err(PyValueError::new_err(format!("extreme_points must have shape (k, 3), got {:?}", a.shape())));
    }
    Ok(Extreme::Points(a.rows().into_iter().map(|r| glam::DVec3::new(r[0], r[1], r[2])).collect()))
}

impl PyModel {
    fn lock(&self) -> PyResult<std::sync::MutexGuard<'_, Model>> {
        self.inner.lock().map_err(|_| PyValueError::new_err("model lock poisoned"))
    }
    fn built(&self) -> PyResult<(Arc<Pyramid>, Arc<vdtex_core::Surface>)> {
        let m = self.lock()?;
        match (m.is_built().py_err()?, m.pyramid()) {
            (true, Some(p)) => Ok((p.clone(), m.surface().clone())),
            _ => Err(PyValueError::new_err(
                "the model changed since it was last built (or was never built); call model.build()",
            )),
        }
    }
}

#[pymethods]
impl PyModel {
    #[new]
    fn new(surface: &PySurface, hemisphere: u32, supersample: u32, unseen_color: (f32, f32, f32)) -> PyResult<Self> {
        let settings =
            Settings { hemisphere, supersample, unseen_color: [unseen_color.0, unseen_color.1, unseen_color.2] };
        Ok(PyModel { inner: Mutex::new(Model::new(surface.inner.clone(), settings).py_err()?) })
    }
    /// Adds a view; returns its id in this model.
    fn add_view(&self, view: &PyView, extreme_points: &Bound<'_, PyAny>, fade: &Bound<'_, PyAny>) -> PyResult<u64> {
        let (e, f) = (extreme_of(extreme_points)?, curve_of(fade)?);
        self.lock()?.add_view(view.inner.clone(), e, f).py_err()
    }
    fn remove_view(&self, id: u64) -> PyResult<()> {
        self.lock()?.remove_view(id).py_err()
    }
    fn is_built(&self) -> PyResult<bool> {
        self.lock()?.is_built().py_err()
    }
    /// Builds the pyramids; `progress(stage, done, total)` is called along the way.
    #[pyo3(signature = (progress=None))]
    fn build(&self, py: Python<'_>, progress: Option<Py<PyAny>>) -> PyResult<()> {
        let mut failed: Option<PyErr> = None;
        let r = py.detach(|| {
            let mut m = self.inner.lock().map_err(|_| vdtex_core::Error::Value("model lock poisoned".into()))?;
            let mut cb = |stage: &str, done: usize, total: usize| {
                if let (Some(p), None) = (&progress, &failed) {
                    Python::attach(|py| {
                        if let Err(e) = p.call1(py, (stage, done, total)) {
                            failed = Some(e);
                        }
                    });
                }
            };
            m.build(&mut cb).map(|_| ())
        });
        if let Some(e) = failed {
            return Err(e);
        }
        r.py_err()
    }
    /// Dense layer k: (rgb (N, 3) float32, weight (N,) float32, provenance (N,) uint8).
    fn layer<'py>(
        &self,
        py: Python<'py>,
        k: u32,
    ) -> PyResult<(Bound<'py, PyArray2<f32>>, Bound<'py, PyArray1<f32>>, Bound<'py, PyArray1<u8>>)> {
        let (p, s) = self.built()?;
        s.check_layer(k).py_err()?;
        let d = py.detach(|| upsample::materialise(&p.independent, &s, k, p.unseen_color));
        let n = d.rgb.len();
        Ok((
            Array2::from_shape_vec((n, 3), d.rgb.concat()).expect("n×3").into_pyarray(py),
            d.weight.into_pyarray(py),
            d.provenance.into_pyarray(py),
        ))
    }
    /// Stored dependent cells of layer k: (keys (m,) int64, arrays (m, n, n, 4) float32, provenance (m,) uint8).
    fn dependent<'py>(
        &self,
        py: Python<'py>,
        k: u32,
    ) -> PyResult<(Bound<'py, PyArray1<i64>>, Bound<'py, PyArray4<f32>>, Bound<'py, PyArray1<u8>>)> {
        let (p, s) = self.built()?;
        if k > s.layers() {
            return Err(PyValueError::new_err(format!("layer must be in 0..={}, got {k}", s.layers())));
        }
        let l = &p.dependent[k as usize];
        let n = p.hemisphere as usize;
        let keys: Vec<i64> = l.keys.iter().map(|&k| k as i64).collect();
        let data = Array4::from_shape_vec((l.keys.len(), n, n, 4), l.data.concat()).expect("m×n×n×4");
        Ok((keys.into_pyarray(py), data.into_pyarray(py), l.provenance.clone().into_pyarray(py)))
    }
    /// Cells of layer k by provenance [unseen, view, flood, filtered, upsampled], without materialising.
    fn provenance_counts(&self, k: u32) -> PyResult<Vec<u64>> {
        let (p, s) = self.built()?;
        s.check_layer(k).py_err()?;
        Ok(p.provenance_counts(&s, k).to_vec())
    }
    /// Bytes of stored intermediate data.
    fn nbytes(&self) -> PyResult<usize> {
        Ok(self.built()?.0.bytes())
    }
}
