//! The one mapping from `vdtex_core::Error` to Python exceptions.
//!
//! To add an error: add a variant to `vdtex_core::Error`, declare its exception here with
//! `create_exception!` (a subclass of `VdtexError`), map it in `to_py`, register it in `register`
//! and re-export it from `python/vdtex/errors.py`.

use pyo3::create_exception;
use pyo3::exceptions::{PyException, PyFileNotFoundError, PyOSError, PyValueError};
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyDict, PyTuple, PyType};
use vdtex_core::Error;

create_exception!(_vdtex, VdtexError, PyException, "Base class of every vdtex error.");
create_exception!(_vdtex, MeshError, VdtexError, "A mesh could not be read or is not a usable surface.");
create_exception!(_vdtex, CameraError, VdtexError, "A camera's intrinsics, pose or size are invalid.");
create_exception!(_vdtex, GpuError, VdtexError, "No usable GPU adapter, or the GPU reported an error.");
create_exception!(_vdtex, FormatError, VdtexError, "A file is truncated, corrupt or not in the expected format.");
create_exception!(
    _vdtex,
    MemoryLimitError,
    VdtexError,
    "A build or view would need more memory than is available or allowed (memory_limit)."
);

/// `InputError(VdtexError, ValueError)`: an argument has the wrong shape, size or value. Two
/// bases, so both `except ValueError` and `except VdtexError` catch it; `create_exception!`
/// takes one, so the class is made by `type()` once.
static INPUT_ERROR: PyOnceLock<Py<PyType>> = PyOnceLock::new();

pub fn input_error(py: Python<'_>) -> PyResult<&Bound<'_, PyType>> {
    let ty = INPUT_ERROR.get_or_try_init(py, || -> PyResult<Py<PyType>> {
        let bases = PyTuple::new(py, [py.get_type::<VdtexError>(), py.get_type::<PyValueError>()])?;
        let dict = PyDict::new(py);
        dict.set_item("__module__", "vdtex.errors")?;
        dict.set_item("__doc__", "An argument has the wrong shape, size or value (a ValueError).")?;
        let t = py.get_type::<PyType>().call1(("InputError", bases, dict))?;
        Ok(t.cast_into::<PyType>()?.unbind())
    })?;
    Ok(ty.bind(py))
}

pub fn to_py(e: Error) -> PyErr {
    let msg = e.to_string();
    match e {
        Error::Value(_) => Python::attach(|py| match input_error(py) {
            Ok(t) => PyErr::from_type(t.clone(), msg),
            Err(e) => e,
        }),
        Error::Mesh(_) => MeshError::new_err(msg),
        Error::Camera(_) => CameraError::new_err(msg),
        Error::Gpu(_) => GpuError::new_err(msg),
        Error::Format(_) => FormatError::new_err(msg),
        Error::Memory(_) => MemoryLimitError::new_err(msg),
        Error::Io { source, .. } if source.kind() == std::io::ErrorKind::NotFound => PyFileNotFoundError::new_err(msg),
        Error::Io { .. } => PyOSError::new_err(msg),
    }
}

/// `Result` → `PyResult` with the mapping above.
pub trait IntoPy<T> {
    fn py_err(self) -> PyResult<T>;
}

impl<T> IntoPy<T> for vdtex_core::Result<T> {
    fn py_err(self) -> PyResult<T> {
        self.map_err(to_py)
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("VdtexError", py.get_type::<VdtexError>())?;
    m.add("MeshError", py.get_type::<MeshError>())?;
    m.add("CameraError", py.get_type::<CameraError>())?;
    m.add("GpuError", py.get_type::<GpuError>())?;
    m.add("FormatError", py.get_type::<FormatError>())?;
    m.add("MemoryLimitError", py.get_type::<MemoryLimitError>())?;
    m.add("InputError", input_error(py)?)?;
    Ok(())
}
