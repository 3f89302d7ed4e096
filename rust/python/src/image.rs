//! `read_image()`: PNG/JPEG decoding through the `image` crate, keeping the bit depth.

use crate::errors::IntoPy;
use numpy::ndarray::{Array2, Array3};
use numpy::IntoPyArray;
use pyo3::prelude::*;
use vdtex_core::image::Pixels;

/// Decodes a PNG or JPEG: (H, W) for gray, else (H, W, C); uint8 or uint16.
#[pyfunction]
pub fn read_image(py: Python<'_>, path: std::path::PathBuf) -> PyResult<Py<PyAny>> {
    let d = py.detach(move || vdtex_core::image::read_image(&path)).py_err()?;
    let (h, w, c) = (d.height as usize, d.width as usize, d.channels as usize);
    Ok(match d.pixels {
        Pixels::U8(p) if c == 1 => Array2::from_shape_vec((h, w), p).expect("h×w").into_pyarray(py).into_any().unbind(),
        Pixels::U8(p) => Array3::from_shape_vec((h, w, c), p).expect("h×w×c").into_pyarray(py).into_any().unbind(),
        Pixels::U16(p) if c == 1 => Array2::from_shape_vec((h, w), p).expect("h×w").into_pyarray(py).into_any().unbind(),
        Pixels::U16(p) => Array3::from_shape_vec((h, w, c), p).expect("h×w×c").into_pyarray(py).into_any().unbind(),
    })
}
