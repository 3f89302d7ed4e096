//! `vdtex._vdtex`'s side of a build on workers (`vdtex.distributed`): the client's model calls
//! a Python object for its passes ([`PyWorkers`]); workers answer with [`answer`].

use crate::errors::IntoPy;
use crate::surface::PySurface;
use crate::view::{PySource, PyView};
use pyo3::prelude::*;
use pyo3::types::PyBytes;
use std::sync::Arc;
use vdtex_core::model::remote::{self, Answers, Stage, Workers};
use vdtex_core::names::Named;
use vdtex_core::view::ImageSource;

/// The core's [`Workers`] as a Python object with `map(stage, requests) -> list[bytes]` and
/// `sums(requests, shards) -> (list[bytes], list[bytes])`. A Python error is kept (the build fails with a
/// placeholder) and raised as it was once the build returns.
pub struct PyWorkers {
    pub object: Py<PyAny>,
    pub failed: Option<PyErr>,
}

impl PyWorkers {
    fn call<T>(&mut self, f: impl FnOnce(Python<'_>, &Bound<'_, PyAny>) -> PyResult<T>) -> vdtex_core::Result<T> {
        Python::attach(|py| f(py, self.object.bind(py))).map_err(|e| {
            let msg = Python::attach(|py| e.value(py).to_string());
            self.failed = Some(e);
            vdtex_core::Error::Value(format!("a worker failed: {msg}"))
        })
    }
}

fn bytes_list(requests: Vec<Vec<u8>>, py: Python<'_>) -> Vec<Bound<'_, PyBytes>> {
    requests.iter().map(|r| PyBytes::new(py, r)).collect()
}

impl Workers for PyWorkers {
    fn map(
        &mut self,
        stage: Stage,
        requests: Vec<Vec<u8>>,
        sink: &mut dyn FnMut(Vec<u8>) -> vdtex_core::Result<()>,
    ) -> vdtex_core::Result<()> {
        // Python's `map` yields the answers in order; each is taken without holding the GIL
        // (the Dask client's thread needs it to receive the next).
        let answers = self.call(|py, w| {
            Ok(w.call_method1("map", (stage.as_str(), bytes_list(requests, py)))?.try_iter()?.unbind())
        })?;
        loop {
            let next =
                self.call(|py, _| answers.bind(py).clone().next().map(|a| a?.extract::<Vec<u8>>()).transpose())?;
            match next {
                Some(a) => sink(a)?,
                None => return Ok(()),
            }
        }
    }
    fn sums(&mut self, requests: Vec<Vec<u8>>, shards: usize) -> vdtex_core::Result<Answers> {
        self.call(|py, w| w.call_method1("sums", (bytes_list(requests, py), shards))?.extract())
    }
}

/// The surface as workers get it.
#[pyfunction]
pub fn surface_bytes<'py>(py: Python<'py>, surface: &PySurface) -> Bound<'py, PyBytes> {
    PyBytes::new(py, &remote::surface_bytes(&surface.inner))
}

/// [`surface_bytes`] back, on a worker.
#[pyfunction]
pub fn surface_from_bytes(py: Python<'_>, data: Vec<u8>) -> PyResult<PySurface> {
    let s = py.detach(|| remote::surface_from_bytes(&data)).py_err()?;
    Ok(PySurface::from_shared(Arc::new(s)))
}

/// A worker's answer to `request`: its photos' images come from `sources`, (read, name) pairs
/// (`read()` gives the (H, W, 4) array, as `Model.add_view`'s `source`).
#[pyfunction]
pub fn answer<'py>(
    py: Python<'py>,
    surface: &PySurface,
    request: Vec<u8>,
    sources: Vec<(Py<PyAny>, String)>,
) -> PyResult<Vec<Bound<'py, PyBytes>>> {
    let mesh = py.detach(|| surface.gpu_mesh())?;
    let sources: Vec<Arc<dyn ImageSource>> =
        sources.into_iter().map(|(read, name)| Arc::new(PySource { read, name }) as Arc<dyn ImageSource>).collect();
    let s = surface.inner.clone();
    let out = py.detach(|| remote::answer(&s, &mesh, sources, &request)).py_err()?;
    Ok(bytes_list(out, py))
}

/// Two groups' sums added.
#[pyfunction]
pub fn add_sums<'py>(py: Python<'py>, surface: &PySurface, a: Vec<u8>, b: Vec<u8>) -> PyResult<Bound<'py, PyBytes>> {
    let s = surface.inner.clone();
    let c = py.detach(|| remote::add_sums(&s, &a, &b)).py_err()?;
    Ok(PyBytes::new(py, &c))
}

/// What a worker that rasterised `view` sends the client.
#[pyfunction]
pub fn view_summary<'py>(py: Python<'py>, view: &PyView) -> PyResult<Bound<'py, PyBytes>> {
    let v = view.inner.read().map_err(|_| crate::errors::input_err("view lock poisoned"))?;
    Ok(PyBytes::new(py, &remote::summary_bytes(&v)))
}
