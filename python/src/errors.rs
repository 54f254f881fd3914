//! Library errors as Python exceptions: the `ScenarioError` (a `ValueError` with `file`,
//! `field`, `line` and `column`) and `NoAdapterError` types, and [`to_py`], which maps each
//! `covgrid::Error` to one of them or to `OSError`, `FileNotFoundError`, `ValueError` or
//! `RuntimeError`.

use std::path::Path;

use pyo3::exceptions::{PyFileNotFoundError, PyOSError, PyRuntimeError, PyValueError};
use pyo3::prelude::*;

pyo3::create_exception!(
    covgrid,
    ScenarioError,
    PyValueError,
    "A scenario that does not parse or validate; `file`, `field`, `line` and `column` say where (None where unknown)."
);
pyo3::create_exception!(
    covgrid,
    NoAdapterError,
    PyRuntimeError,
    "backend=\"gpu\" found no GPU adapter (or none matched WGPU_ADAPTER_NAME)."
);

fn scenario_error(
    py: Python<'_>,
    message: String,
    file: Option<&Path>,
    field: Option<&str>,
    location: Option<covgrid::error::Location>,
) -> PyErr {
    let err = ScenarioError::new_err(message);
    let value = err.value(py);
    let set = |name: &str, v: Bound<'_, PyAny>| {
        value
            .setattr(name, v)
            .expect("exception attributes are settable");
    };
    set(
        "file",
        file.map(|p| p.display().to_string())
            .into_pyobject(py)
            .expect("str")
            .into_any(),
    );
    set("field", field.into_pyobject(py).expect("str").into_any());
    set(
        "line",
        location
            .map(|l| l.line)
            .into_pyobject(py)
            .expect("int")
            .into_any(),
    );
    set(
        "column",
        location
            .map(|l| l.column)
            .into_pyobject(py)
            .expect("int")
            .into_any(),
    );
    err
}

/// A library error as a Python exception. `generated`: the scenario text was written by
/// the binding (from a dict or a `replace`), so its lines and columns name nothing the user
/// wrote and are dropped.
pub(crate) fn to_py_in(e: covgrid::Error, generated: bool) -> PyErr {
    use covgrid::Error as E;
    let message = chain(&e);
    Python::attach(|py| match e {
        E::Parse {
            path,
            location,
            message: text,
        } => scenario_error(
            py,
            message,
            Some(&path),
            parse_field(&text),
            location.filter(|_| !generated),
        ),
        E::Invalid {
            path,
            field,
            location,
            ..
        } => scenario_error(
            py,
            message,
            Some(&path),
            Some(&field),
            location.filter(|_| !generated),
        ),
        E::Expression { .. } => scenario_error(py, message, None, None, None),
        E::Density(_) => scenario_error(py, message, None, Some("density"), None),
        E::Cost(_) => scenario_error(py, message, None, Some("cost"), None),
        E::Read { source, .. } if source.kind() == std::io::ErrorKind::NotFound => {
            PyFileNotFoundError::new_err(message)
        }
        E::Read { .. } | E::Write { .. } => PyOSError::new_err(message),
        E::Corrupt { .. } | E::TooLarge(_) => PyValueError::new_err(message),
        E::NoAdapter(_) => NoAdapterError::new_err(message),
        E::Gpu(_) | E::NotFinite(_) => PyRuntimeError::new_err(message),
    })
}

/// The field a parse message starts with (`domain.boundary: invalid type ...`), if any.
fn parse_field(message: &str) -> Option<&str> {
    let (head, _) = message.split_once(": ")?;
    let plain = |c: char| c.is_ascii_alphanumeric() || "_-.[]".contains(c);
    (!head.is_empty() && head.chars().all(plain) && !head.starts_with(['.', '['])).then_some(head)
}

pub(crate) fn to_py(e: covgrid::Error) -> PyErr {
    to_py_in(e, false)
}

/// The error's message with its sources (`cannot read: No such file or directory`).
fn chain(e: &dyn std::error::Error) -> String {
    let mut text = e.to_string();
    let mut source = e.source();
    while let Some(s) = source {
        text.push_str(": ");
        text.push_str(&s.to_string());
        source = s.source();
    }
    text
}
