//! The private extension module `robomem._core`: PyO3 bindings of robomem-core, and
//! nothing else. numpy arrays in and out; the GIL is released around the kernels.

use pyo3::prelude::*;

mod errors;
mod tf;

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_class::<tf::PyRecords>()?;
    m.add_class::<tf::PyBuffer>()?;
    m.add_function(wrap_pyfunction!(tf::read_tfjson, m)?)?;
    Ok(())
}
