//! The model file `.vdt`: `save_model`, `load_model` and what a saved model keeps (`saved_info`).

use crate::camera::PyCamera;
use crate::errors::IntoPy;
use crate::model::PyModel;
use crate::surface::PySurface;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::path::PathBuf;
use vdtex_core::model::Model;
use vdtex_core::names::Named;

fn locked(model: &PyModel) -> vdtex_core::Result<std::sync::RwLockReadGuard<'_, Model>> {
    model.inner.read().map_err(|_| vdtex_core::Error::Value("model lock poisoned".into()))
}

/// Writes a built model to `path` atomically; `names` (one per view, in model order, or None)
/// label the views in the file.
#[pyfunction]
#[pyo3(signature = (model, path, names=None))]
pub fn save_model(py: Python<'_>, model: &PyModel, path: PathBuf, names: Option<Vec<Option<String>>>) -> PyResult<()> {
    let names = names.unwrap_or_default();
    py.detach(|| locked(model)?.save_with_names(&path, &names)).py_err()
}

/// Reads a `.vdt` file: the render-only model and its surface (the same cells the model uses).
#[pyfunction]
pub fn load_model(py: Python<'_>, path: PathBuf) -> PyResult<(PyModel, PySurface)> {
    let model = py.detach(|| Model::load(&path)).py_err()?;
    let surface = PySurface::from_shared(model.surface().clone());
    Ok((PyModel::from_model(model), surface))
}

/// What a `.vdt` file keeps besides the pyramids, for a saved or a loaded model: `path` (the
/// file a model was loaded from, else None), `settings` (name → value), `blend_points`
/// [(position, direction, value)], `c_v`, `c_p` (the overrides, None = default) and `views`
/// [{kind, camera, depth, name, coverage_color, extreme, gain, distrusted}].
#[pyfunction]
pub fn saved_info<'py>(py: Python<'py>, model: &PyModel) -> PyResult<Bound<'py, PyDict>> {
    let m = locked(model).py_err()?;
    let d = PyDict::new(py);
    d.set_item("path", m.loaded().map(|l| l.path.clone()))?;
    d.set_item("settings", crate::settings::to_dict(py, m.settings())?)?;
    let points: Vec<_> =
        m.blend().points().iter().map(|b| (b.position.to_array(), b.direction.to_array(), b.value)).collect();
    d.set_item("blend_points", points)?;
    let (c_v, c_p) = m.blend_overrides();
    d.set_item("c_v", c_v)?;
    d.set_item("c_p", c_p)?;
    let views = pyo3::types::PyList::empty(py);
    for v in m.saved_views().py_err()? {
        let e = PyDict::new(py);
        e.set_item("kind", v.kind.as_str())?;
        e.set_item("camera", PyCamera { inner: v.camera })?;
        e.set_item("depth", v.depth)?;
        e.set_item("name", v.name)?;
        e.set_item("coverage_color", v.coverage_color.map(|c| (c[0], c[1], c[2])))?;
        e.set_item("extreme", v.extreme.iter().map(|p| p.to_array()).collect::<Vec<_>>())?;
        e.set_item("gain", (v.gain[0], v.gain[1], v.gain[2]))?;
        e.set_item("distrusted", v.distrusted)?;
        views.append(e)?;
    }
    d.set_item("views", views)?;
    Ok(d)
}
