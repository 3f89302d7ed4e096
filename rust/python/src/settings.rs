//! `vdtex.Settings` ⇄ `vdtex_core::settings::Settings`: settings cross as a dict of name → value,
//! converted field by field through [`Value`], so nothing here names a setting. `settings_fields`
//! tells the Python layer every field's name, doc, unit, range and default.

use crate::errors::IntoPy;
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};
use vdtex_core::settings::{FIELDS, Range, Settings, Value};

/// A Python value as a setting's [`Value`] (its type is the core's to judge).
fn value_of(name: &str, v: &Bound<'_, PyAny>) -> PyResult<Value> {
    Ok(if v.is_none() {
        Value::None
    } else if let Ok(b) = v.cast::<PyBool>() {
        Value::Bool(b.is_true())
    } else if v.is_instance_of::<PyString>() {
        Value::Name(v.extract()?)
    } else if v.is_instance_of::<PyFloat>() {
        Value::Float(v.extract()?)
    } else if v.is_instance_of::<PyInt>() || v.hasattr("__index__")? {
        // Out of i128 is out of every range: the saturated value says so.
        let i: PyResult<i128> = v.extract();
        Value::Int(i.unwrap_or_else(|_| if v.lt(0).unwrap_or(false) { i128::MIN } else { i128::MAX }))
    } else if let Ok(x) = v.extract::<f64>() {
        Value::Float(x)
    } else if let Ok(xs) = v.extract::<Vec<f64>>() {
        Value::List(xs)
    } else {
        return Err(crate::errors::type_err(format!("{name}: {} is not a setting's value", v.repr()?)));
    })
}

fn to_object<'py>(py: Python<'py>, v: &Value) -> PyResult<Bound<'py, PyAny>> {
    Ok(match v {
        Value::None => py.None().into_bound(py),
        Value::Bool(b) => PyBool::new(py, *b).to_owned().into_any(),
        Value::Int(i) => i.into_pyobject(py)?.into_any(),
        Value::Float(x) => x.into_pyobject(py)?.into_any(),
        Value::Name(s) => s.into_pyobject(py)?.into_any(),
        Value::List(xs) => PyTuple::new(py, xs)?.into_any(),
    })
}

/// The core's settings from a dict of name → value (missing names keep the defaults).
pub fn from_dict(values: &Bound<'_, PyDict>) -> PyResult<Settings> {
    let mut pairs: Vec<(String, Value)> = Vec::with_capacity(values.len());
    for (k, v) in values.iter() {
        let name: String = k.extract()?;
        let value = value_of(&name, &v)?;
        pairs.push((name, value));
    }
    Settings::from_values(pairs.iter().map(|(n, v)| (n.as_str(), v.clone()))).py_err()
}

/// Every setting's name → value.
pub fn to_dict<'py>(py: Python<'py>, s: &Settings) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (name, v) in s.values() {
        d.set_item(name, to_object(py, &v)?)?;
    }
    Ok(d)
}

/// Checks a dict of settings as `Model` would (types and ranges), returning them as the core
/// holds them (colours as float32, "normalized" as "normalised").
#[pyfunction]
pub fn check_settings<'py>(py: Python<'py>, values: &Bound<'py, PyDict>) -> PyResult<Bound<'py, PyDict>> {
    to_dict(py, &from_dict(values)?)
}

/// [{name, doc, more, unit, range: (lo, hi) or None, finite, optional, names, default}] in
/// declaration order.
#[pyfunction]
pub fn settings_fields(py: Python<'_>) -> PyResult<Bound<'_, PyList>> {
    let defaults = Settings::default();
    let out = PyList::empty(py);
    for f in FIELDS {
        let d = PyDict::new(py);
        d.set_item("name", f.name)?;
        d.set_item("doc", f.doc.trim())?;
        d.set_item("more", f.more.iter().map(|l| l.trim()).collect::<Vec<_>>().join(" "))?;
        d.set_item("unit", f.unit)?;
        match f.range {
            Range::Int(lo, hi) => d.set_item("range", (lo, hi))?,
            Range::Float(lo, hi) => d.set_item("range", (lo, hi))?,
            Range::Any | Range::Finite => d.set_item("range", py.None())?,
        }
        d.set_item("finite", matches!(f.range, Range::Float(..) | Range::Finite))?;
        d.set_item("optional", f.optional)?;
        d.set_item("names", (f.names)())?;
        d.set_item("expected", f.expected)?;
        d.set_item("default", to_object(py, &defaults.get(f.name).unwrap_or(Value::None))?)?;
        out.append(d)?;
    }
    Ok(out)
}

/// The report's rules throughout ([`Settings::report`]), name → value.
#[pyfunction]
pub fn report_settings(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    to_dict(py, &Settings::report())
}
