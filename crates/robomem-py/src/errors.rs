//! Maps every core error variant to its own Python exception class in `robomem.errors`.
//! The match is exhaustive: a new variant does not compile until it is mapped here.

use pyo3::prelude::*;
use pyo3::types::PyDict;
use robomem_core::{Error, Origin};

fn build(py: Python<'_>, class: &str, message: String, origin: Option<&Origin>) -> PyErr {
    let attempt = || -> PyResult<PyErr> {
        let cls = py.import("robomem.errors")?.getattr(class)?;
        let kwargs = PyDict::new(py);
        let value = match origin {
            Some(o) => {
                kwargs.set_item("source", (!o.source.is_empty()).then_some(&o.source))?;
                kwargs.set_item("location", (!o.location.is_empty()).then_some(&o.location))?;
                cls.call((message.clone(),), Some(&kwargs))?
            }
            None => cls.call1((message.clone(),))?,
        };
        Ok(PyErr::from_value(value))
    };
    attempt().unwrap_or_else(|e| e)
}

/// The Python exception for a core error.
pub fn to_py(err: Error) -> PyErr {
    Python::attach(|py| match err {
        Error::NotFound { ref path } => {
            let o = Origin::new(path.clone(), "");
            build(py, "SourceNotFoundError", "no such file".into(), Some(&o))
        }
        Error::Io { path, message } => {
            let o = Origin::new(path, "");
            build(
                py,
                "InputError",
                format!("cannot read: {message}"),
                Some(&o),
            )
        }
        Error::Format { origin, message } => build(py, "FormatError", message, Some(&origin)),
        Error::Record { origin, message } => build(py, "RecordError", message, Some(&origin)),
        Error::TimeOrder { origin, message } => build(py, "TimeOrderError", message, Some(&origin)),
        Error::UnknownFrame { message, .. } => build(py, "UnknownFrameError", message, None),
        Error::NotConnected { message } => build(py, "ConnectivityError", message, None),
        Error::Extrapolation { message } => build(py, "ExtrapolationError", message, None),
        Error::Cycle { message } => build(py, "CycleError", message, None),
        Error::InvalidArgument(message) => build(py, "UsageError", message, None),
    })
}

/// `Result<T, Error>` into `PyResult<T>`.
pub trait IntoPy<T> {
    /// Converts the error, if any, to its Python exception.
    fn py(self) -> PyResult<T>;
}

impl<T> IntoPy<T> for Result<T, Error> {
    fn py(self) -> PyResult<T> {
        self.map_err(to_py)
    }
}
