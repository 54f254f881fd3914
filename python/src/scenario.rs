//! The `Scenario` class (a validated `covgrid::scenario::Scenario`), the conversion of
//! Python values to TOML and back that its dict constructor, `to_dict` and `replace` use,
//! and [`scenario_arg`] for arguments given as a `Scenario` or a path.

use std::path::{Path, PathBuf};

use glam::DVec2;
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray2};
use pyo3::exceptions::{PyRuntimeError, PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};

use covgrid::scenario;
use covgrid::scenario::path::{self, Step};

use crate::errors::{to_py, to_py_in};

/// The path that scenarios given as text or as a dict are named by in messages.
const INLINE_PATH: &str = "inline.toml";

/// A validated scenario (the TOML schema of docs/SCENARIOS.md).
#[pyclass(frozen, module = "covgrid")]
pub(crate) struct Scenario {
    pub(crate) inner: scenario::Scenario,
}

/// A Python value as a TOML value (dicts, lists and tuples, str, bool, int, float).
fn toml_value(v: &Bound<'_, PyAny>, key: &str) -> PyResult<toml::Value> {
    if v.is_instance_of::<PyBool>() {
        return Ok(toml::Value::Boolean(v.extract()?));
    }
    if v.is_instance_of::<PyInt>() {
        return Ok(toml::Value::Integer(v.extract().map_err(|_| {
            PyValueError::new_err(format!("{key}: integer out of range"))
        })?));
    }
    if v.is_instance_of::<PyFloat>() {
        return Ok(toml::Value::Float(v.extract()?));
    }
    if v.is_instance_of::<PyString>() {
        return Ok(toml::Value::String(v.extract()?));
    }
    if let Ok(d) = v.cast::<PyDict>() {
        return toml_table(d, key).map(toml::Value::Table);
    }
    if v.is_instance_of::<PyList>() || v.is_instance_of::<PyTuple>() {
        let items: Vec<toml::Value> = v
            .try_iter()?
            .enumerate()
            .map(|(k, item)| toml_value(&item?, &format!("{key}[{k}]")))
            .collect::<PyResult<_>>()?;
        return Ok(toml::Value::Array(items));
    }
    // numpy arrays and scalars: through their Python equivalents.
    if v.hasattr("tolist")? {
        return toml_value(&v.call_method0("tolist")?, key);
    }
    Err(PyTypeError::new_err(format!(
        "{key}: cannot use a {} in a scenario",
        v.get_type().name()?
    )))
}

fn toml_table(d: &Bound<'_, PyDict>, prefix: &str) -> PyResult<toml::Table> {
    let mut table = toml::Table::new();
    for (k, v) in d.iter() {
        let k: String = k
            .extract()
            .map_err(|_| PyTypeError::new_err(format!("{prefix}: keys must be strings")))?;
        let path = if prefix.is_empty() {
            k.clone()
        } else {
            format!("{prefix}.{k}")
        };
        table.insert(k, toml_value(&v, &path)?);
    }
    Ok(table)
}

/// A TOML value as a Python value.
fn py_value<'py>(py: Python<'py>, v: &toml::Value) -> PyResult<Bound<'py, PyAny>> {
    Ok(match v {
        toml::Value::String(s) => s.into_pyobject(py)?.into_any(),
        toml::Value::Integer(i) => i.into_pyobject(py)?.into_any(),
        toml::Value::Float(f) => f.into_pyobject(py)?.into_any(),
        toml::Value::Boolean(b) => b.into_pyobject(py)?.to_owned().into_any(),
        toml::Value::Datetime(d) => d.to_string().into_pyobject(py)?.into_any(),
        toml::Value::Array(a) => {
            let list = PyList::empty(py);
            for item in a {
                list.append(py_value(py, item)?)?;
            }
            list.into_any()
        }
        toml::Value::Table(t) => {
            let dict = PyDict::new(py);
            for (k, item) in t {
                dict.set_item(k, py_value(py, item)?)?;
            }
            dict.into_any()
        }
    })
}

/// Parses generated TOML (from a table) as a scenario named by `path`.
fn parse_table(table: &toml::Table, path: &Path) -> PyResult<scenario::Scenario> {
    let text = toml::to_string(table)
        .map_err(|e| PyValueError::new_err(format!("cannot write the scenario as TOML: {e}")))?;
    scenario::parse(&text, path).map_err(|e| to_py_in(e, true))
}

#[pymethods]
impl Scenario {
    /// A scenario from nested dicts with the TOML file's keys
    /// (`{"domain": {"boundary": [...]}, "vehicles": {"count": 4}}`).
    #[new]
    fn new(table: &Bound<'_, PyDict>) -> PyResult<Self> {
        let table = toml_table(table, "")?;
        let inner = parse_table(&table, Path::new(INLINE_PATH))?;
        Ok(Scenario { inner })
    }

    /// Reads and validates a scenario file.
    #[staticmethod]
    fn from_toml(py: Python<'_>, path: PathBuf) -> PyResult<Self> {
        let inner = py.detach(|| scenario::load(&path)).map_err(to_py)?;
        Ok(Scenario { inner })
    }

    /// Validates scenario text; `path` names it in messages (and gives the default name, its
    /// stem, and the folder relative image paths are read from).
    #[staticmethod]
    #[pyo3(signature = (text, path = None))]
    fn from_str(py: Python<'_>, text: String, path: Option<PathBuf>) -> PyResult<Self> {
        let path = path.unwrap_or_else(|| PathBuf::from(INLINE_PATH));
        let inner = py.detach(|| scenario::parse(&text, &path)).map_err(to_py)?;
        Ok(Scenario { inner })
    }

    /// The scenario as TOML, defaults filled in (what `covgrid check` prints).
    fn to_toml(&self) -> String {
        scenario::to_toml(&self.inner.file)
    }

    /// The scenario as nested dicts, defaults filled in.
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let table: toml::Table = toml::from_str(&self.to_toml())
            .map_err(|e| PyRuntimeError::new_err(format!("cannot read back the TOML: {e}")))?;
        py_value(py, &toml::Value::Table(table))
    }

    /// A new scenario with the values of keys replaced, validated again. A key is a field
    /// path as errors name fields (`{"vehicles.count": 64, "density.components[0].sigma":
    /// 0.1, "vehicles.positions[2][1]": 0.5}`), read and set as sweep axes set theirs
    /// (`covgrid::scenario::path`): missing tables on the way are made, an index must be
    /// that of an element the scenario's array has. Setting `vehicles.count` drops
    /// `vehicles.positions` and setting `vehicles.positions` drops `count`, `init`, `center`
    /// and `radius`, since a scenario takes one or the other.
    fn replace(&self, changes: &Bound<'_, PyDict>) -> PyResult<Self> {
        let mut table: toml::Table = toml::from_str(&self.to_toml())
            .map_err(|e| PyRuntimeError::new_err(format!("cannot read back the TOML: {e}")))?;
        for (key, value) in changes.iter() {
            let key: String = key
                .extract()
                .map_err(|_| PyTypeError::new_err("replace: keys must be dotted strings"))?;
            let value = toml_value(&value, &key)?;
            let steps = path::steps(&key).ok_or_else(|| {
                PyValueError::new_err(format!(
                    "replace: {key:?} is not a field path such as \"vehicles.count\" or \"density.components[0].sigma\""
                ))
            })?;
            if let [Step::Key(table_key), Step::Key(last)] = steps.as_slice() {
                let drop: &[&str] = match last.as_str() {
                    "count" => &["positions"],
                    "positions" => &["count", "init", "center", "radius"],
                    _ => &[],
                };
                if table_key == "vehicles" {
                    if let Some(toml::Value::Table(vehicles)) = table.get_mut("vehicles") {
                        for k in drop {
                            vehicles.remove(*k);
                        }
                    }
                }
            }
            path::set(&mut table, &steps, value, "the scenario")
                .map_err(|message| PyValueError::new_err(format!("replace: {key:?}: {message}")))?;
        }
        let inner = parse_table(&table, &self.inner.path)?;
        Ok(Scenario { inner })
    }

    /// The scenario's name (names the output folder).
    #[getter]
    fn name(&self) -> String {
        self.inner.file.name.clone()
    }

    /// The number of vehicles.
    #[getter]
    fn vehicles(&self) -> usize {
        self.inner.positions.len()
    }

    /// The file (or the name given to text) the scenario came from.
    #[getter]
    fn path(&self) -> String {
        self.inner.path.display().to_string()
    }

    /// The start positions, on the lattice, as an `(n, 2)` float64 array.
    #[getter]
    fn positions<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        points(py, &self.inner.positions)
    }

    fn __repr__(&self) -> String {
        let g = &self.inner.problem.grid;
        format!(
            "Scenario(name={:?}, vehicles={}, grid={}x{})",
            self.inner.file.name,
            self.inner.positions.len(),
            g.width,
            g.height
        )
    }
}

pub(crate) fn points<'py>(py: Python<'py>, p: &[DVec2]) -> Bound<'py, PyArray2<f64>> {
    let flat: Vec<f64> = p.iter().flat_map(|q| [q.x, q.y]).collect();
    Array2::from_shape_vec((p.len(), 2), flat)
        .expect("n x 2")
        .into_pyarray(py)
}

/// A scenario given as a `Scenario` or a path.
pub(crate) fn scenario_arg(py: Python<'_>, v: &Bound<'_, PyAny>) -> PyResult<scenario::Scenario> {
    if let Ok(s) = v.cast::<Scenario>() {
        return Ok(s.get().inner.clone());
    }
    let path: PathBuf = v.extract().map_err(|_| {
        PyTypeError::new_err("expected a covgrid.Scenario or a path to a scenario file")
    })?;
    py.detach(|| scenario::load(&path)).map_err(to_py)
}
