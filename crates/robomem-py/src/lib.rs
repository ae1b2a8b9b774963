//! The private extension module `robomem._core`: PyO3 bindings of robomem-core, and
//! nothing else. numpy arrays in and out; the GIL is released around the kernels.

use pyo3::prelude::*;

mod average;
mod dtw;
mod errors;
mod kinematics;
mod recall;
mod tf;

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_class::<tf::PyRecords>()?;
    m.add_class::<tf::PyBuffer>()?;
    m.add_function(wrap_pyfunction!(tf::read_tfjson, m)?)?;
    m.add_function(wrap_pyfunction!(dtw::dtw_distance, m)?)?;
    m.add_function(wrap_pyfunction!(dtw::dtw_path, m)?)?;
    m.add_function(wrap_pyfunction!(dtw::dtw_lower_bounds, m)?)?;
    m.add_function(wrap_pyfunction!(dtw::cdist_dtw, m)?)?;
    m.add_function(wrap_pyfunction!(dtw::cdist_dtw_scalar, m)?)?;
    m.add_function(wrap_pyfunction!(dtw::dtw_neighbors, m)?)?;
    m.add_function(wrap_pyfunction!(dtw::dtw_neighbor_rows, m)?)?;
    m.add_function(wrap_pyfunction!(average::dba, m)?)?;
    m.add_function(wrap_pyfunction!(average::curve, m)?)?;
    m.add_class::<kinematics::PyChain>()?;
    m.add_function(wrap_pyfunction!(recall::recall_rank, m)?)?;
    m.add_function(wrap_pyfunction!(recall::recall_blend, m)?)?;
    m.add_function(wrap_pyfunction!(recall::ros_path_message, m)?)?;
    Ok(())
}
