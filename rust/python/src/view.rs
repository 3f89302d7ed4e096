//! `vdtex._vdtex.View`: a rasterised view and its per-view cache.

use crate::camera::PyCamera;
use crate::errors::IntoPy;
use crate::surface::PySurface;
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1, PyArray2, PyReadonlyArray3};
use pyo3::prelude::*;
use std::sync::{Arc, RwLock};
use vdtex_core::names::Named;
use vdtex_core::view::{Image, ImageSource, View, ViewKind};

#[pyclass(module = "vdtex._vdtex", name = "View", frozen)]
pub struct PyView {
    /// Shared with the models the view was added to, so painting it reaches them.
    pub inner: Arc<RwLock<View>>,
    /// The surface it was rasterised against, uploaded: a model rasterises it again with it.
    pub mesh: Arc<vdtex_core::gpu::GpuMesh>,
}

/// (H, W, 4) uint8 or float32 RGBA (alpha = mask) → a core image; uint8 stays 8-bit.
fn image_of(a: &Bound<'_, PyAny>) -> PyResult<Image> {
    let shape_err =
        |shape: &[usize]| crate::errors::input_err(format!("image must have shape (H, W, 4), got {shape:?}"));
    if let Ok(a) = a.extract::<PyReadonlyArray3<'_, u8>>() {
        let v = a.as_array();
        if v.shape()[2] != 4 {
            return Err(shape_err(v.shape()));
        }
        let (h, w) = (v.shape()[0], v.shape()[1]);
        let rgba: Vec<[u8; 4]> = match v.as_slice() {
            Some(s) => s.chunks_exact(4).map(|p| [p[0], p[1], p[2], p[3]]).collect(),
            None => v.rows().into_iter().map(|p| [p[0], p[1], p[2], p[3]]).collect(),
        };
        return Image::from_u8(w as u32, h as u32, rgba).py_err();
    }
    let a: PyReadonlyArray3<'_, f32> = a.extract()?;
    let v = a.as_array();
    if v.shape()[2] != 4 {
        return Err(shape_err(v.shape()));
    }
    let (h, w) = (v.shape()[0], v.shape()[1]);
    let rgba: Vec<[f32; 4]> = match v.as_slice() {
        Some(s) => s.chunks_exact(4).map(|p| [p[0], p[1], p[2], p[3]]).collect(),
        None => v.rows().into_iter().map(|p| [p[0], p[1], p[2], p[3]]).collect(),
    };
    Image::new(w as u32, h as u32, rgba).py_err()
}

/// A released view's image from Python: `read()` gives the (H, W, 4) array the view was made
/// from (a photo decoded again); errors name `name`.
pub struct PySource {
    pub read: Py<PyAny>,
    pub name: String,
}

impl ImageSource for PySource {
    fn image(&self) -> vdtex_core::Result<Image> {
        Python::attach(|py| {
            let a = self.read.call0(py).map_err(|e| self.error(py, e))?;
            image_of(a.bind(py)).map_err(|e| self.error(py, e))
        })
    }
    fn name(&self) -> String {
        self.name.clone()
    }
}

impl PySource {
    /// A Python error as the core's: a missing file stays one, anything else names the photo.
    fn error(&self, py: Python<'_>, e: PyErr) -> vdtex_core::Error {
        let msg = e.value(py).to_string();
        if e.is_instance_of::<pyo3::exceptions::PyFileNotFoundError>(py) {
            let source = std::io::Error::new(std::io::ErrorKind::NotFound, msg);
            return vdtex_core::Error::Io { path: self.name.clone().into(), source };
        }
        vdtex_core::Error::Format(format!("{}: {msg}", self.name))
    }
}

fn kind_of(kind: &str) -> PyResult<ViewKind> {
    ViewKind::parse(kind).py_err()
}

impl PyView {
    fn read(&self) -> PyResult<std::sync::RwLockReadGuard<'_, View>> {
        self.inner.read().map_err(|_| crate::errors::input_err("view lock poisoned"))
    }
}

#[pymethods]
impl PyView {
    /// image (H, W, 4) uint8, or float32 RGBA in [0, 1] (alpha = mask).
    #[new]
    #[pyo3(signature = (surface, camera, image, kind, supersample))]
    fn new(
        py: Python<'_>,
        surface: &PySurface,
        camera: &PyCamera,
        image: &Bound<'_, PyAny>,
        kind: &str,
        supersample: u32,
    ) -> PyResult<Self> {
        let kind = kind_of(kind)?;
        let image = image_of(image)?;
        let mesh = py.detach(|| surface.gpu_mesh())?;
        let s = surface.inner.clone();
        let cam = camera.inner;
        let m = mesh.clone();
        let v = py.detach(move || View::new(&s, &m, cam, image, kind, supersample)).py_err()?;
        Ok(PyView { inner: Arc::new(RwLock::new(v)), mesh })
    }
    /// A released view made from a worker's summary of it (`view_summary`) and its camera,
    /// its image coming back from `source()` (errors naming `source_name`).
    #[staticmethod]
    #[pyo3(signature = (surface, camera, kind, supersample, summary, source, source_name))]
    #[allow(clippy::too_many_arguments)]
    fn from_summary(
        py: Python<'_>,
        surface: &PySurface,
        camera: &PyCamera,
        kind: &str,
        supersample: u32,
        summary: Vec<u8>,
        source: Py<PyAny>,
        source_name: String,
    ) -> PyResult<Self> {
        let kind = kind_of(kind)?;
        let summary = vdtex_core::model::remote::summary_from_bytes(&summary).py_err()?;
        let mesh = py.detach(|| surface.gpu_mesh())?;
        let source = Arc::new(PySource { read: source, name: source_name }) as Arc<dyn ImageSource>;
        let v =
            View::from_summary(summary, camera.inner, kind, supersample, source, surface.inner.clone(), mesh.clone())
                .py_err()?;
        Ok(PyView { inner: Arc::new(RwLock::new(v)), mesh })
    }
    #[getter]
    fn depth(&self) -> PyResult<f64> {
        Ok(self.read()?.depth())
    }
    #[getter]
    fn bracketing_layers(&self) -> PyResult<(u32, u32)> {
        Ok(self.read()?.bracketing_layers())
    }
    #[getter]
    fn num_samples(&self) -> PyResult<usize> {
        Ok(self.read()?.num_samples())
    }
    /// Whether the view keeps its id pixels and image (a model's `add_view(keep_raster=False)`
    /// releases them).
    #[getter]
    fn keeps_raster(&self) -> PyResult<bool> {
        Ok(self.read()?.keeps_raster())
    }
    /// Bytes the view holds.
    #[getter]
    fn nbytes(&self) -> PyResult<usize> {
        Ok(self.read()?.bytes())
    }
    #[getter]
    fn kind(&self) -> PyResult<&'static str> {
        Ok(self.read()?.kind().as_str())
    }
    /// The point the view looks at (its optical axis at the mean depth it sees), (3,) float64.
    #[getter]
    fn at_point(&self) -> PyResult<(f64, f64, f64)> {
        Ok(self.read()?.at_point().into())
    }
    #[getter]
    fn supersample(&self) -> PyResult<u32> {
        Ok(self.read()?.supersample())
    }
    /// The view's image, (H, W, 4) float32 RGBA in [0, 1] (a copy).
    #[getter]
    fn image<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, numpy::PyArray3<f32>>> {
        let v = self.read()?;
        // A released view's image comes back from its source (a photo decoded again).
        let img = v.source_image().py_err()?;
        let data: Vec<f32> = (0..img.len()).flat_map(|i| img.rgba(i)).collect();
        let a = numpy::ndarray::Array3::from_shape_vec((img.height as usize, img.width as usize, 4), data)
            .map_err(|e| crate::errors::input_err(e.to_string()))?;
        Ok(a.into_pyarray(py))
    }
    /// Replaces the image; colours come from the cache without rasterising again.
    fn set_image(&self, py: Python<'_>, image: &Bound<'_, PyAny>) -> PyResult<()> {
        let image = image_of(image)?;
        py.detach(|| {
            self.inner.write().map_err(|_| crate::errors::input_err("view lock poisoned"))?.set_image(image).py_err()
        })
    }
    /// (cell_keys (m,) int64, rgb (m, 3) float32, mask (m,) float32) of the cells seen at layer k.
    fn cell_colors<'py>(
        &self,
        py: Python<'py>,
        k: u32,
    ) -> PyResult<(Bound<'py, PyArray1<i64>>, Bound<'py, PyArray2<f32>>, Bound<'py, PyArray1<f32>>)> {
        let c = py.detach(|| {
            let v = self.read()?;
            v.restored().and_then(|v| v.cell_colors(k)).py_err()
        })?;
        let m = c.keys.len();
        let keys: Vec<i64> = c.keys.into_iter().map(|k| k as i64).collect();
        Ok((
            keys.into_pyarray(py),
            Array2::from_shape_vec((m, 3), c.rgb.concat()).expect("m×3").into_pyarray(py),
            c.mask.into_pyarray(py),
        ))
    }
}
