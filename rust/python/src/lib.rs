use pyo3::prelude::*;
#[pymodule]
fn _vdtex(_m: &Bound<'_, PyModule>) -> PyResult<()> { Ok(()) }
