//! `read_image()`: PNG/JPEG decoding through the `image` crate, keeping the bit depth;
//! `write_png()`; `read_exr()` / `write_exr()`: float32 RGBA OpenEXR.

use crate::errors::IntoPy;
use numpy::ndarray::{Array2, Array3};
use numpy::{IntoPyArray, PyArray3, PyArrayDyn, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::prelude::*;
use vdtex_core::files::image::Pixels;

/// Decodes a PNG or JPEG: (H, W) for gray, else (H, W, C); uint8 or uint16.
#[pyfunction]
pub fn read_image(py: Python<'_>, path: std::path::PathBuf) -> PyResult<Py<PyAny>> {
    let d = py.detach(move || vdtex_core::files::image::read_image(&path)).py_err()?;
    Ok(decoded_array(py, d))
}

/// [`read_image`] of a file's bytes (fetched from a URL), `name` in the errors.
#[pyfunction]
pub fn decode_image(py: Python<'_>, data: Vec<u8>, name: String) -> PyResult<Py<PyAny>> {
    let d = py.detach(move || vdtex_core::files::image::decode_image(&data, &name)).py_err()?;
    Ok(decoded_array(py, d))
}

fn decoded_array(py: Python<'_>, d: vdtex_core::files::image::Decoded) -> Py<PyAny> {
    let (h, w, c) = (d.height as usize, d.width as usize, d.channels as usize);
    match d.pixels {
        Pixels::U8(p) if c == 1 => Array2::from_shape_vec((h, w), p).expect("h×w").into_pyarray(py).into_any().unbind(),
        Pixels::U8(p) => Array3::from_shape_vec((h, w, c), p).expect("h×w×c").into_pyarray(py).into_any().unbind(),
        Pixels::U16(p) if c == 1 => {
            Array2::from_shape_vec((h, w), p).expect("h×w").into_pyarray(py).into_any().unbind()
        }
        Pixels::U16(p) => Array3::from_shape_vec((h, w, c), p).expect("h×w×c").into_pyarray(py).into_any().unbind(),
    }
}

/// Writes a (H, W) or (H, W, C) uint8/uint16 array as PNG, atomically.
#[pyfunction]
pub fn write_png(py: Python<'_>, path: std::path::PathBuf, array: &Bound<'_, PyAny>) -> PyResult<()> {
    let shape_of = |shape: &[usize]| -> PyResult<(u32, u32, u32)> {
        match *shape {
            [h, w] => Ok((w as u32, h as u32, 1)),
            [h, w, c] if (1..=4).contains(&c) => Ok((w as u32, h as u32, c as u32)),
            _ => Err(crate::errors::input_err(format!(
                "a PNG image must have shape (H, W) or (H, W, 1..4), got {shape:?}"
            ))),
        }
    };
    let (dims, pixels) = if let Ok(a) = array.cast::<PyArrayDyn<u8>>() {
        (shape_of(a.shape())?, Pixels::U8(a.to_vec().map_err(|e| crate::errors::input_err(e.to_string()))?))
    } else if let Ok(a) = array.cast::<PyArrayDyn<u16>>() {
        (shape_of(a.shape())?, Pixels::U16(a.to_vec().map_err(|e| crate::errors::input_err(e.to_string()))?))
    } else {
        return Err(crate::errors::type_err("write_png takes a uint8 or uint16 numpy array"));
    };
    py.detach(move || vdtex_core::files::image::write_png(&path, dims.0, dims.1, dims.2, &pixels)).py_err()
}

/// Writes `data` to `path` as every vdtex writer does (`vdtex_core::files::safe_write`): the whole file
/// or nothing, through an exclusively created temporary, refusing anything but a regular file.
#[pyfunction]
pub fn write_bytes(py: Python<'_>, path: std::path::PathBuf, data: Vec<u8>) -> PyResult<()> {
    py.detach(move || {
        vdtex_core::files::safe_write::write_atomically(&path, |f| {
            std::io::Write::write_all(f, &data).map_err(vdtex_core::Error::io(&path))
        })
    })
    .py_err()
}

/// Writes a (H, W, 4) or (H, W, 3) float32 C-contiguous array as a float32 RGBA OpenEXR file,
/// atomically; a missing alpha channel is written as 1.
#[pyfunction]
pub fn write_exr(py: Python<'_>, path: std::path::PathBuf, array: &Bound<'_, PyAny>) -> PyResult<()> {
    let a = array
        .cast::<PyArrayDyn<f32>>()
        .map_err(|_| crate::errors::type_err("write_exr takes a float32 numpy array"))?;
    let (h, w, c) = match *a.shape() {
        [h, w, c @ (3 | 4)] => (h, w, c),
        ref shape => {
            return Err(crate::errors::input_err(format!(
                "an EXR image must have shape (H, W, 3) or (H, W, 4), got {shape:?}"
            )));
        }
    };
    let (Ok(width), Ok(height)) = (u32::try_from(w), u32::try_from(h)) else {
        return Err(crate::errors::input_err(format!("an EXR image of {w}×{h} is too large")));
    };
    let ro = a.readonly();
    let flat = ro.as_slice().map_err(|_| crate::errors::input_err("write_exr takes a C-contiguous array"))?;
    let rgba: Vec<[f32; 4]> = if c == 4 {
        flat.chunks_exact(4).map(|p| [p[0], p[1], p[2], p[3]]).collect()
    } else {
        flat.chunks_exact(3).map(|p| [p[0], p[1], p[2], 1.0]).collect()
    };
    py.detach(move || vdtex_core::files::image::write_exr(&path, width, height, &rgba)).py_err()
}

/// Reads an OpenEXR file's first RGB(A) layer as (H, W, 4) float32; a missing alpha reads as 1.
#[pyfunction]
pub fn read_exr(py: Python<'_>, path: std::path::PathBuf) -> PyResult<Bound<'_, PyArray3<f32>>> {
    let (w, h, rgba) = py.detach(move || vdtex_core::files::image::read_exr(&path)).py_err()?;
    Ok(exr_array(py, w, h, rgba))
}

/// [`read_exr`] of a file's bytes (fetched from a URL), `name` in the errors.
#[pyfunction]
pub fn decode_exr(py: Python<'_>, data: Vec<u8>, name: String) -> PyResult<Bound<'_, PyArray3<f32>>> {
    let (w, h, rgba) = py.detach(move || vdtex_core::files::image::decode_exr(data, &name)).py_err()?;
    Ok(exr_array(py, w, h, rgba))
}

fn exr_array(py: Python<'_>, w: u32, h: u32, rgba: Vec<[f32; 4]>) -> Bound<'_, PyArray3<f32>> {
    Array3::from_shape_vec((h as usize, w as usize, 4), rgba.into_flattened()).expect("h×w×4").into_pyarray(py)
}
