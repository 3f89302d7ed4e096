//! `read_image()`: PNG/JPEG decoding through the `image` crate, keeping the bit depth.

use crate::errors::IntoPy;
use numpy::ndarray::{Array2, Array3};
use numpy::{IntoPyArray, PyArrayDyn, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::exceptions::{PyTypeError, PyValueError};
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
        Pixels::U16(p) if c == 1 => {
            Array2::from_shape_vec((h, w), p).expect("h×w").into_pyarray(py).into_any().unbind()
        }
        Pixels::U16(p) => Array3::from_shape_vec((h, w, c), p).expect("h×w×c").into_pyarray(py).into_any().unbind(),
    })
}

/// Writes a (H, W) or (H, W, C) uint8/uint16 array as PNG, atomically.
#[pyfunction]
pub fn write_png(py: Python<'_>, path: std::path::PathBuf, array: &Bound<'_, PyAny>) -> PyResult<()> {
    let shape_of = |shape: &[usize]| -> PyResult<(u32, u32, u32)> {
        match *shape {
            [h, w] => Ok((w as u32, h as u32, 1)),
            [h, w, c] if (1..=4).contains(&c) => Ok((w as u32, h as u32, c as u32)),
            _ => {
                Err(PyValueError::new_err(format!("a PNG image must have shape (H, W) or (H, W, 1..4), got {shape:?}")))
            }
        }
    };
    let (dims, pixels) = if let Ok(a) = array.cast::<PyArrayDyn<u8>>() {
        (shape_of(a.shape())?, Pixels::U8(a.to_vec().map_err(|e| PyValueError::new_err(e.to_string()))?))
    } else if let Ok(a) = array.cast::<PyArrayDyn<u16>>() {
        (shape_of(a.shape())?, Pixels::U16(a.to_vec().map_err(|e| PyValueError::new_err(e.to_string()))?))
    } else {
        return Err(PyTypeError::new_err("write_png takes a uint8 or uint16 numpy array"));
    };
    py.detach(move || vdtex_core::image::write_png(&path, dims.0, dims.1, dims.2, &pixels)).py_err()
}
