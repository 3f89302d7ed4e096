//! Thin PyO3 bindings of vdtex-core: each file converts arguments for one concept and delegates.
//! Users import `vdtex`, never this module.

// Functions returning several numpy arrays have long tuple types by nature.
#![allow(clippy::type_complexity)]

use pyo3::prelude::*;

mod blend;
mod camera;
mod errors;
mod gpu;
mod image;
mod model;
mod persist;
mod remote;
mod settings;
mod surface;
mod view;

#[pymodule]
fn _vdtex(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<surface::PySurface>()?;
    m.add_class::<camera::PyCamera>()?;
    m.add_class::<view::PyView>()?;
    m.add_class::<model::PyModel>()?;
    m.add_class::<blend::PyBlendFunction>()?;
    m.add_function(wrap_pyfunction!(gpu::gpu_info, m)?)?;
    m.add_function(wrap_pyfunction!(model::auto_layers, m)?)?;
    m.add_function(wrap_pyfunction!(model::auto_dependent_layers, m)?)?;
    m.add_function(wrap_pyfunction!(gpu::rasterize, m)?)?;
    m.add_function(wrap_pyfunction!(image::read_image, m)?)?;
    m.add_function(wrap_pyfunction!(image::write_png, m)?)?;
    m.add_function(wrap_pyfunction!(image::read_exr, m)?)?;
    m.add_function(wrap_pyfunction!(image::decode_image, m)?)?;
    m.add_function(wrap_pyfunction!(image::decode_exr, m)?)?;
    m.add_function(wrap_pyfunction!(image::write_exr, m)?)?;
    m.add_function(wrap_pyfunction!(image::write_bytes, m)?)?;
    m.add_function(wrap_pyfunction!(persist::save_model, m)?)?;
    m.add_function(wrap_pyfunction!(persist::load_model, m)?)?;
    m.add_function(wrap_pyfunction!(persist::saved_info, m)?)?;
    m.add_function(wrap_pyfunction!(settings::settings_fields, m)?)?;
    m.add_function(wrap_pyfunction!(settings::check_settings, m)?)?;
    m.add_function(wrap_pyfunction!(settings::report_settings, m)?)?;
    m.add_function(wrap_pyfunction!(remote::surface_bytes, m)?)?;
    m.add_function(wrap_pyfunction!(remote::surface_from_bytes, m)?)?;
    m.add_function(wrap_pyfunction!(remote::answer, m)?)?;
    m.add_function(wrap_pyfunction!(remote::add_sums, m)?)?;
    m.add_function(wrap_pyfunction!(remote::view_summary, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("DEPENDENT_LAYERS_BELOW_DEPTH", vdtex_core::model::DEPENDENT_LAYERS_BELOW_DEPTH)?;
    Ok(())
}
