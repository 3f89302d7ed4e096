//! The one mapping from `vdtex_core::Error` to Python exceptions. The classes are defined in
//! `python/vdtex/errors.py` (plain Python classes: picklable, `__module__` "vdtex.errors") and
//! imported from there on first use.
//!
//! To add an error: add a variant to `vdtex_core::Error`, define its class in `errors.py` (a
//! subclass of `VdtexError`), import it here and map it in `to_py`.

use pyo3::import_exception;
use pyo3::prelude::*;
use vdtex_core::Error;

import_exception!(vdtex.errors, MeshError);
import_exception!(vdtex.errors, CameraError);
import_exception!(vdtex.errors, GpuError);
import_exception!(vdtex.errors, FormatError);
import_exception!(vdtex.errors, MemoryLimitError);
import_exception!(vdtex.errors, InputError);
import_exception!(vdtex.errors, InputTypeError);
import_exception!(vdtex.errors, FileError);
import_exception!(vdtex.errors, MissingFileError);

/// An argument with the wrong shape, size or value: `InputError` (a `ValueError`).
pub fn input_err(msg: impl Into<String>) -> PyErr {
    InputError::new_err(msg.into())
}

/// An argument of the wrong type: `InputTypeError` (a `TypeError`).
pub fn type_err(msg: impl Into<String>) -> PyErr {
    InputTypeError::new_err(msg.into())
}

pub fn to_py(e: Error) -> PyErr {
    let msg = e.to_string();
    match e {
        Error::Value(_) => InputError::new_err(msg),
        Error::Type(_) => InputTypeError::new_err(msg),
        Error::Mesh(_) => MeshError::new_err(msg),
        Error::Camera(_) => CameraError::new_err(msg),
        Error::Gpu(_) => GpuError::new_err(msg),
        Error::Format(_) => FormatError::new_err(msg),
        Error::Memory(_) => MemoryLimitError::new_err(msg),
        Error::Io { source, .. } if source.kind() == std::io::ErrorKind::NotFound => MissingFileError::new_err(msg),
        Error::Io { .. } => FileError::new_err(msg),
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
