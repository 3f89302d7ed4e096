//! `gpu_info()` and `rasterize()`: the GPU context and the id rasteriser.

use crate::camera::PyCamera;
use crate::errors::IntoPy;
use crate::surface::PySurface;
use numpy::ndarray::{Array2, Array3};
use numpy::{IntoPyArray, PyArray2, PyArray3};
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// The adapter in use: {"name", "backend", "device_type", "driver"}.
#[pyfunction]
pub fn gpu_info<'py>(py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
    let g = py.detach(vdtex_core::gpu::gpu).py_err()?;
    let d = PyDict::new(py);
    d.set_item("name", &g.info.name)?;
    d.set_item("backend", &g.info.backend)?;
    d.set_item("device_type", &g.info.device_type)?;
    d.set_item("driver", &g.info.driver)?;
    d.set_item("max_texture_size", g.limits.max_texture_dimension_2d)?;
    Ok(d)
}

/// Rasterises the surface's cells: (cell (H·s, W·s) int64, −1 background; uv (H·s, W·s, 2) float32;
/// depth (H·s, W·s) float32 camera z).
#[pyfunction]
#[pyo3(signature = (surface, camera, supersample, max_tile))]
pub fn rasterize<'py>(
    py: Python<'py>,
    surface: &PySurface,
    camera: &PyCamera,
    supersample: u32,
    max_tile: u32,
) -> PyResult<(Bound<'py, PyArray2<i64>>, Bound<'py, PyArray3<f32>>, Bound<'py, PyArray2<f32>>)> {
    let mesh = py.detach(|| surface.gpu_mesh())?;
    let cam = camera.inner;
    let (cell, uv, depth, w, h) = py
        .detach(move || {
            let r = vdtex_core::gpu::rasterize(&mesh, &cam, supersample, max_tile)?;
            let n = r.ids.len();
            let mut cell = Vec::with_capacity(n);
            let mut uv = Vec::with_capacity(2 * n);
            let mut depth = Vec::with_capacity(n);
            for i in 0..n {
                cell.push(r.cell(i).map_or(-1, i64::from));
                uv.extend(r.uv(i));
                depth.push(r.depth(i));
            }
            Ok::<_, vdtex_core::Error>((cell, uv, depth, r.width as usize, r.height as usize))
        })
        .py_err()?;
    Ok((
        Array2::from_shape_vec((h, w), cell).expect("h×w").into_pyarray(py),
        Array3::from_shape_vec((h, w, 2), uv).expect("h×w×2").into_pyarray(py),
        Array2::from_shape_vec((h, w), depth).expect("h×w").into_pyarray(py),
    ))
}
