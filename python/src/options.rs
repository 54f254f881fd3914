//! The arguments that several entry points share: the `backend=` name and the `threads=`
//! count, as a rayon pool that work runs in ([`in_pool`]).

use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;

use covgrid::backend::BackendChoice;

pub(crate) fn backend_choice(name: &str) -> PyResult<BackendChoice> {
    match name {
        "auto" => Ok(BackendChoice::Auto),
        "cpu" => Ok(BackendChoice::Cpu),
        "gpu" => Ok(BackendChoice::Gpu),
        other => Err(PyValueError::new_err(format!(
            "backend: expected \"auto\", \"cpu\" or \"gpu\", got {other:?}"
        ))),
    }
}

/// A rayon pool of `threads` threads (1 to 1024), or none for the global pool.
pub(crate) fn pool(threads: Option<usize>) -> PyResult<Option<rayon::ThreadPool>> {
    match threads {
        None => Ok(None),
        Some(t) if (1..=1024).contains(&t) => rayon::ThreadPoolBuilder::new()
            .num_threads(t)
            .build()
            .map(Some)
            .map_err(|e| PyRuntimeError::new_err(format!("threads: {e}"))),
        Some(t) => Err(PyValueError::new_err(format!(
            "threads: must be 1 to 1024, got {t}"
        ))),
    }
}

pub(crate) fn in_pool<R: Send>(
    pool: Option<&rayon::ThreadPool>,
    f: impl FnOnce() -> R + Send,
) -> R {
    match pool {
        Some(p) => p.install(f),
        None => f(),
    }
}
