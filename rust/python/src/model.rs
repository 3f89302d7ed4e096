//! `vdtex._vdtex.Model`: views and the pyramids built from them.

use crate::camera::PyCamera;
use crate::errors::IntoPy;
use crate::surface::PySurface;
use crate::view::{PySource, PyView};
use numpy::ndarray::{Array2, Array3, Array4};
use numpy::{
    IntoPyArray, PyArray1, PyArray2, PyArray3, PyArray4, PyArrayMethods, PyReadonlyArray2, PyUntypedArrayMethods,
};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::sync::{Arc, RwLock};
use vdtex_core::directions::fade::FadeCurve;
use vdtex_core::model::{Extreme, Model, Release};
use vdtex_core::names::Named;
use vdtex_core::pyramid::{Pyramid, upsample};
use vdtex_core::texture::recon::Mode;
use vdtex_core::view::ImageSource;

/// The layers a capture needs (`layers="auto"`) with `settings` (name → value; "auto"
/// hemisphere counts as the default n): (layers, highest dependent layer, each camera's depth,
/// why).
#[pyfunction]
pub fn auto_layers(
    py: Python<'_>,
    surface: &PySurface,
    cameras: Vec<PyRef<'_, PyCamera>>,
    settings: &Bound<'_, PyDict>,
    dependent: bool,
    keep_raster: bool,
) -> PyResult<(u32, u32, Vec<f64>, String)> {
    let cams: Vec<vdtex_core::Camera> = cameras.iter().map(|c| c.inner).collect();
    let settings = crate::settings::from_dict(settings)?;
    let s = surface.inner.clone();
    let c = py.detach(|| vdtex_core::model::auto_layers(&s, &cams, &settings, dependent, keep_raster)).py_err()?;
    Ok((c.layers, c.dependent_layers, c.depths, c.reason))
}

/// `dependent_layers="auto"` for views at `depths`.
#[pyfunction]
pub fn auto_dependent_layers(depths: Vec<f64>) -> u32 {
    vdtex_core::model::auto_dependent_layers(&depths)
}

#[pyclass(module = "vdtex._vdtex", name = "Model", frozen)]
pub struct PyModel {
    pub(crate) inner: RwLock<Model>,
}

impl PyModel {
    pub(crate) fn from_model(model: Model) -> PyModel {
        PyModel { inner: RwLock::new(model) }
    }
}

fn curve_of(fade: &Bound<'_, PyAny>) -> PyResult<FadeCurve> {
    if let Ok(s) = fade.extract::<String>() {
        return match s.as_str() {
            "linear" => Ok(FadeCurve::Linear),
            "smoothstep" => Ok(FadeCurve::Smoothstep),
            other => Err(crate::errors::input_err(format!(
                "fade must be \"linear\", \"smoothstep\" or control points (m, 2), got {other:?}"
            ))),
        };
    }
    let a: PyReadonlyArray2<'_, f32> = fade.extract()?;
    let a = a.as_array();
    if a.ncols() != 2 {
        return Err(crate::errors::input_err(format!(
            "fade control points must have shape (m, 2), got {:?}",
            a.shape()
        )));
    }
    FadeCurve::points(a.rows().into_iter().map(|r| glam::Vec2::new(r[0], r[1])).collect()).py_err()
}

fn extreme_of(e: &Bound<'_, PyAny>) -> PyResult<Extreme> {
    if e.is_none() {
        return Ok(Extreme::None);
    }
    if let Ok(s) = e.extract::<String>() {
        return match s.as_str() {
            "auto" => Ok(Extreme::Auto),
            "nearest" => Ok(Extreme::Nearest),
            other => Err(crate::errors::input_err(format!(
                "extreme_points must be None, \"auto\", \"nearest\" or (k, 3) positions, got {other:?}"
            ))),
        };
    }
    let a: PyReadonlyArray2<'_, f64> = e.extract()?;
    let a = a.as_array();
    if a.ncols() != 3 {
        return Err(crate::errors::input_err(format!("extreme_points must have shape (k, 3), got {:?}", a.shape())));
    }
    Ok(Extreme::Points(a.rows().into_iter().map(|r| glam::DVec3::new(r[0], r[1], r[2])).collect()))
}

impl PyModel {
    // Readers share the model (a viewer refills a texture on one thread while it draws frames on
    // another); adding or removing views, building and setting the blend take it alone.
    fn lock(&self) -> PyResult<std::sync::RwLockReadGuard<'_, Model>> {
        self.inner.read().map_err(|_| crate::errors::input_err("model lock poisoned"))
    }
    fn lock_mut(&self) -> PyResult<std::sync::RwLockWriteGuard<'_, Model>> {
        self.inner.write().map_err(|_| crate::errors::input_err("model lock poisoned"))
    }
    fn lock_core_mut(&self) -> vdtex_core::Result<std::sync::RwLockWriteGuard<'_, Model>> {
        self.inner.write().map_err(|_| vdtex_core::Error::Value("model lock poisoned".into()))
    }
    /// The lock as a core error, for use inside `py.detach`.
    fn lock_core(&self) -> vdtex_core::Result<std::sync::RwLockReadGuard<'_, Model>> {
        self.inner.read().map_err(|_| vdtex_core::Error::Value("model lock poisoned".into()))
    }
    fn built(&self) -> PyResult<(Arc<Pyramid>, Arc<vdtex_core::Surface>)> {
        let m = self.lock()?;
        match (m.is_built().py_err()?, m.pyramid()) {
            (true, Some(p)) => Ok((p.clone(), m.surface().clone())),
            _ => Err(crate::errors::input_err(
                "the model changed since it was last built (or was never built); call model.build()",
            )),
        }
    }
}

#[pymethods]
impl PyModel {
    /// A model of `surface` with `settings` (name → value; missing names keep the defaults).
    #[new]
    fn new(surface: &PySurface, settings: &Bound<'_, PyDict>) -> PyResult<Self> {
        let settings = crate::settings::from_dict(settings)?;
        Ok(PyModel { inner: RwLock::new(Model::new(surface.inner.clone(), settings).py_err()?) })
    }
    /// The model's settings, name → value.
    fn settings<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        crate::settings::to_dict(py, self.lock()?.settings())
    }
    /// Adds a view; returns its id in this model. `photo` (or `keep_raster=False`): a photo, never
    /// repainted in place. `keep_raster=False` releases its raster once its contributions are
    /// made; builds rasterise it again, its image from `source()` (an (H, W, 4) array; errors
    /// name `source_name`), or kept when there is no source.
    #[pyo3(signature = (view, extreme_points, fade, keep_raster=true, source=None, source_name=None, photo=false))]
    #[allow(clippy::too_many_arguments)]
    fn add_view(
        &self,
        py: Python<'_>,
        view: &PyView,
        extreme_points: &Bound<'_, PyAny>,
        fade: &Bound<'_, PyAny>,
        keep_raster: bool,
        source: Option<Py<PyAny>>,
        source_name: Option<String>,
        photo: bool,
    ) -> PyResult<u64> {
        let (e, f) = (extreme_of(extreme_points)?, curve_of(fade)?);
        let release = if keep_raster && !photo {
            None
        } else {
            let source = source.map(|read| {
                let name = source_name.unwrap_or_else(|| "the view's image source".into());
                Arc::new(PySource { read, name }) as Arc<dyn ImageSource>
            });
            Some(Release { source, mesh: view.mesh.clone(), keep_raster })
        };
        let inner = view.inner.clone();
        py.detach(|| self.lock_core_mut()?.add_view(inner, e, f, release)).py_err()
    }
    fn remove_view(&self, id: u64) -> PyResult<()> {
        self.lock_mut()?.remove_view(id).py_err()
    }
    fn is_built(&self) -> PyResult<bool> {
        self.lock()?.is_built().py_err()
    }
    /// Builds the pyramids; `progress(stage, done, total)` is called along the way. With
    /// `workers` (`vdtex.distributed`), its passes over the photos run there, `per_task`
    /// photos a task.
    #[pyo3(signature = (progress=None, workers=None, per_task=4))]
    fn build(
        &self,
        py: Python<'_>,
        progress: Option<Py<PyAny>>,
        workers: Option<Py<PyAny>>,
        per_task: usize,
    ) -> PyResult<()> {
        let mut failed: Option<PyErr> = None;
        let mut remote = workers.map(|object| crate::remote::PyWorkers { object, failed: None });
        let r = py.detach(|| {
            let mut m = self.inner.write().map_err(|_| vdtex_core::Error::Value("model lock poisoned".into()))?;
            let mut cb = |stage: &str, done: usize, total: usize| {
                if let (Some(p), None) = (&progress, &failed) {
                    Python::attach(|py| {
                        if let Err(e) = p.call1(py, (stage, done, total)) {
                            failed = Some(e);
                        }
                    });
                }
            };
            match remote.as_mut() {
                None => m.build(&mut cb).map(|_| ()),
                Some(w) => m.build_on(Some((w, per_task)), &mut cb).map(|_| ()),
            }
        });
        if let Some(e) = failed.or_else(|| remote.and_then(|w| w.failed)) {
            return Err(e);
        }
        r.py_err()
    }
    /// Dense layer k: (rgb (N, 3) float32, weight (N,) float32, provenance (N,) uint8).
    fn layer<'py>(
        &self,
        py: Python<'py>,
        k: u32,
    ) -> PyResult<(Bound<'py, PyArray2<f32>>, Bound<'py, PyArray1<f32>>, Bound<'py, PyArray1<u8>>)> {
        let (p, s) = self.built()?;
        s.check_layer(k).py_err()?;
        let d = py.detach(|| upsample::materialise(&p.independent, &s, k, p.unseen_color));
        let n = d.rgb.len();
        Ok((
            Array2::from_shape_vec((n, 3), d.rgb.concat()).expect("n×3").into_pyarray(py),
            d.weight.into_pyarray(py),
            d.provenance.into_pyarray(py),
        ))
    }
    /// Stored dependent cells of layer k: (keys (m,) int64, arrays (m, n, n, 4) float32, provenance (m,) uint8).
    fn dependent<'py>(
        &self,
        py: Python<'py>,
        k: u32,
    ) -> PyResult<(Bound<'py, PyArray1<i64>>, Bound<'py, PyArray4<f32>>, Bound<'py, PyArray1<u8>>)> {
        let (p, s) = self.built()?;
        if k > s.layers() {
            return Err(crate::errors::input_err(format!("layer must be in 0..={}, got {k}", s.layers())));
        }
        let l = &p.dependent[k as usize];
        let n = p.hemisphere as usize;
        let keys: Vec<i64> = l.keys.iter().map(|&k| k as i64).collect();
        // The colours the elements show (the α rule applied against the independent colour).
        let shown: Vec<f32> = py.detach(|| {
            let indep = upsample::independent_at_sorted(&p.independent, &s, k, &l.keys, p.unseen_color);
            let mut out = Vec::with_capacity(l.len() * n * n * 4);
            let mut arr = vec![[0.0f32; 4]; n * n];
            for (i, &ic) in indep.iter().enumerate() {
                l.array_into(i, &mut arr);
                for &e in &arr {
                    let c = vdtex_core::pyramid::splat::shown(e, ic);
                    out.extend([c[0], c[1], c[2], e[3]]);
                }
            }
            out
        });
        let data = Array4::from_shape_vec((l.keys.len(), n, n, 4), shown).expect("m×n×n×4");
        Ok((keys.into_pyarray(py), data.into_pyarray(py), l.provenance.clone().into_pyarray(py)))
    }
    /// Cells of layer k by provenance [unseen, view, flood, filtered, upsampled], without materialising.
    fn provenance_counts(&self, k: u32) -> PyResult<Vec<u64>> {
        let (p, s) = self.built()?;
        s.check_layer(k).py_err()?;
        Ok(p.provenance_counts(&s, k).to_vec())
    }
    /// Bytes of stored intermediate data.
    fn nbytes(&self) -> PyResult<usize> {
        Ok(self.built()?.0.bytes())
    }
    /// The last full build's memory estimate: [(what, bytes)].
    fn memory_estimate(&self) -> PyResult<Vec<(String, u64)>> {
        Ok(self.lock()?.last_estimate().items.clone())
    }
    /// Bytes the views, their cached contributions and the pyramid hold.
    fn resident_bytes(&self) -> PyResult<u64> {
        self.lock()?.resident_bytes().py_err()
    }
    /// Raises MemoryLimitError when a width × height view would not fit.
    fn check_view_memory(&self, width: u32, height: u32, bytes_per_pixel: u64) -> PyResult<()> {
        self.lock()?.check_view_memory(width, height, bytes_per_pixel).py_err()
    }
    /// n of the hemisphere arrays (the next build's, for "auto").
    fn hemisphere(&self) -> PyResult<u32> {
        self.lock()?.hemisphere().py_err()
    }
    /// The highest layer with hemisphere arrays.
    fn dependent_top(&self) -> PyResult<u32> {
        Ok(self.lock()?.dependent_top())
    }
    /// Why the surface has its layers (kept in the model file), or None.
    fn layers_note(&self) -> PyResult<Option<String>> {
        Ok(self.lock()?.layers_note().map(str::to_owned))
    }
    fn set_layers_note(&self, note: Option<String>) -> PyResult<()> {
        self.lock_mut()?.set_layers_note(note);
        Ok(())
    }

    /// (atlas side A, texels per cell T).
    fn atlas_info(&self, py: Python<'_>) -> PyResult<(u32, u32)> {
        let a = py.detach(|| self.lock_core()?.atlas()).py_err()?;
        Ok((a.size(), a.texels_per_cell()))
    }
    /// Sets the blend points [(position, direction, value)] and falloffs (None = defaults).
    #[pyo3(signature = (points, c_v=None, c_p=None))]
    fn set_blend(&self, points: Vec<([f32; 3], [f32; 3], f32)>, c_v: Option<f32>, c_p: Option<f32>) -> PyResult<()> {
        let pts = crate::blend::points_of(points)?;
        self.lock_mut()?.set_blend(pts, c_v, c_p).py_err()
    }
    /// (c_v, c_p) in use.
    fn blend_falloff(&self) -> PyResult<(f32, f32)> {
        let m = self.lock()?;
        Ok((m.blend().c_v(), m.blend().c_p()))
    }
    /// [(view id, (r, g, b))] of the independent views in coverage images.
    fn coverage_colors(&self) -> PyResult<Vec<(u64, (f32, f32, f32))>> {
        Ok(self.lock()?.coverage_colors().py_err()?.into_iter().map(|(i, c)| (i, (c[0], c[1], c[2]))).collect())
    }
    /// The atlas for a camera: ((A, A, 4) float32, depth, blend value), written into `out` when
    /// given (a C-contiguous (A, A, 4) float32 array, reused frame after frame).
    #[pyo3(signature = (camera, mode, vertices=None, threads=None, out=None))]
    fn texture<'py>(
        &self,
        py: Python<'py>,
        camera: &PyCamera,
        mode: &str,
        vertices: Option<PyReadonlyArray2<'py, f32>>,
        threads: Option<usize>,
        out: Option<Bound<'py, PyArray3<f32>>>,
    ) -> PyResult<(Bound<'py, PyArray3<f32>>, f64, f32)> {
        let mode = Mode::parse(mode).py_err()?;
        let verts = vertices.map(|v| vec3s(&v, "vertices")).transpose()?;
        let cam = camera.inner;
        let a = py.detach(|| self.lock_core()?.atlas()).py_err()?.size() as usize;
        let arr = out.unwrap_or_else(|| PyArray3::<f32>::zeros(py, [a, a, 4], false));
        if arr.shape() != [a, a, 4] {
            return Err(crate::errors::input_err(format!("out must have shape ({a}, {a}, 4), got {:?}", arr.shape())));
        }
        let (depth, blend) = {
            let mut rw =
                arr.try_readwrite().map_err(|e| crate::errors::input_err(format!("out is not writable: {e}")))?;
            let flat = rw.as_slice_mut().map_err(|_| crate::errors::input_err("out must be C-contiguous"))?;
            let texels: &mut [[f32; 4]] = bytemuck::cast_slice_mut(flat);
            py.detach(|| self.lock_core()?.texture_into(&cam, mode, verts.as_deref(), threads, texels)).py_err()?
        };
        Ok((arr, depth, blend))
    }
    /// Writes {name}.obj/.mtl/.png into folder; returns their paths.
    #[pyo3(signature = (folder, name, camera, mode, vertices=None))]
    fn export_obj(
        &self,
        py: Python<'_>,
        folder: std::path::PathBuf,
        name: &str,
        camera: &PyCamera,
        mode: &str,
        vertices: Option<PyReadonlyArray2<'_, f32>>,
    ) -> PyResult<Vec<std::path::PathBuf>> {
        let mode = Mode::parse(mode).py_err()?;
        let verts = vertices.map(|v| vec3s(&v, "vertices")).transpose()?;
        let cam = camera.inner;
        py.detach(|| self.lock_core()?.export_obj(&folder, name, &cam, mode, verts.as_deref())).py_err()
    }
    /// Writes a GLB with the atlas for the camera embedded.
    #[pyo3(signature = (path, camera, mode, vertices=None))]
    fn export_glb(
        &self,
        py: Python<'_>,
        path: std::path::PathBuf,
        camera: &PyCamera,
        mode: &str,
        vertices: Option<PyReadonlyArray2<'_, f32>>,
    ) -> PyResult<()> {
        let mode = Mode::parse(mode).py_err()?;
        let verts = vertices.map(|v| vec3s(&v, "vertices")).transpose()?;
        let cam = camera.inner;
        py.detach(|| self.lock_core()?.export_glb(&path, &cam, mode, verts.as_deref())).py_err()
    }
    /// Depth of a render camera.
    #[pyo3(signature = (camera, vertices=None))]
    fn camera_depth(
        &self,
        py: Python<'_>,
        camera: &PyCamera,
        vertices: Option<PyReadonlyArray2<'_, f32>>,
    ) -> PyResult<f64> {
        let verts = vertices.map(|v| vec3s(&v, "vertices")).transpose()?;
        let cam = camera.inner;
        py.detach(|| self.lock_core()?.camera_depth(&cam, verts.as_deref())).py_err()
    }
    /// The textured surface from a camera: (h, w, 4) float32.
    #[pyo3(signature = (camera, mode, vertices=None, size=None, threads=None))]
    fn render<'py>(
        &self,
        py: Python<'py>,
        camera: &PyCamera,
        mode: &str,
        vertices: Option<PyReadonlyArray2<'py, f32>>,
        size: Option<(u32, u32)>,
        threads: Option<usize>,
    ) -> PyResult<Bound<'py, PyArray3<f32>>> {
        let mode = Mode::parse(mode).py_err()?;
        let verts = vertices.map(|v| vec3s(&v, "vertices")).transpose()?;
        let cam = camera.inner;
        let (w, h, rgba) =
            py.detach(|| self.lock_core()?.render(&cam, mode, verts.as_deref(), size, threads)).py_err()?;
        Ok(image(py, w, h, rgba))
    }
    /// Refills the texture for `camera` onto the GPU; returns (camera depth, blend value).
    #[pyo3(signature = (camera, mode, vertices=None, threads=None))]
    fn refill(
        &self,
        py: Python<'_>,
        camera: &PyCamera,
        mode: &str,
        vertices: Option<PyReadonlyArray2<'_, f32>>,
        threads: Option<usize>,
    ) -> PyResult<(f64, f32)> {
        let mode = Mode::parse(mode).py_err()?;
        let verts = vertices.map(|v| vec3s(&v, "vertices")).transpose()?;
        let cam = camera.inner;
        py.detach(|| self.lock_core()?.refill(&cam, mode, verts.as_deref(), threads)).py_err()
    }
    /// Resolves every layer for `mode` now.
    #[pyo3(signature = (mode, threads=None))]
    fn prepare(&self, py: Python<'_>, mode: &str, threads: Option<usize>) -> PyResult<()> {
        let mode = Mode::parse(mode).py_err()?;
        py.detach(|| self.lock_core()?.prepare(mode, threads)).py_err()
    }
    /// Draws the last texture refilled from `camera`.
    #[pyo3(signature = (camera, vertices=None, size=None))]
    fn draw<'py>(
        &self,
        py: Python<'py>,
        camera: &PyCamera,
        vertices: Option<PyReadonlyArray2<'py, f32>>,
        size: Option<(u32, u32)>,
    ) -> PyResult<Bound<'py, PyArray3<f32>>> {
        let verts = vertices.map(|v| vec3s(&v, "vertices")).transpose()?;
        let cam = camera.inner;
        let (w, h, rgba) = py.detach(|| self.lock_core()?.draw(&cam, verts.as_deref(), size)).py_err()?;
        Ok(image(py, w, h, rgba))
    }
}

fn image(py: Python<'_>, w: u32, h: u32, rgba: Vec<[f32; 4]>) -> Bound<'_, PyArray3<f32>> {
    let arr = Array3::from_shape_vec((h as usize, w as usize, 4), bytemuck_flat(rgba)).expect("h×w×4");
    arr.into_pyarray(py)
}

fn bytemuck_flat(v: Vec<[f32; 4]>) -> Vec<f32> {
    v.into_iter().flatten().collect()
}

/// (n, 3) float32 → Vec3s, with a shape error naming the array.
pub fn vec3s(a: &PyReadonlyArray2<'_, f32>, name: &str) -> PyResult<Vec<glam::Vec3>> {
    let a = a.as_array();
    if a.ncols() != 3 {
        return Err(crate::errors::input_err(format!("{name} must have shape (n, 3), got {:?}", a.shape())));
    }
    Ok(a.rows().into_iter().map(|r| glam::Vec3::new(r[0], r[1], r[2])).collect())
}
