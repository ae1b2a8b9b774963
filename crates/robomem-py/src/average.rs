//! Bindings of DTW barycenter averaging (robomem_core::dba). Series arrive as
//! C-contiguous float64 arrays of shape (len, dim), as for the DTW kernels; the GIL is
//! released while the iterations run.

use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1};
use pyo3::prelude::*;
use robomem_core::curve::{curve as core_curve, CurveOptions};
use robomem_core::dba::{dba as core_dba, DbaOptions};

use crate::dtw::{config, series, Array};
use crate::errors::IntoPy;

/// Member weights: a float64 array or a list of numbers.
#[derive(FromPyObject)]
pub enum Weights<'py> {
    Array(PyReadonlyArray1<'py, f64>),
    List(Vec<f64>),
}

impl Weights<'_> {
    fn into_vec(self) -> Vec<f64> {
        match self {
            Weights::Array(a) => a.as_array().to_vec(),
            Weights::List(v) => v,
        }
    }
}

/// The DTW barycenter of `members` from `init` (see robomem_core::dba): the barycenter
/// (L, d), the objective history, the number of updates, whether it converged, and each
/// member's final path as an (P_k, 2) array of (barycenter index, member index).
#[pyfunction]
#[pyo3(signature = (
    members, init, *, weights = None, band = None, dim_weights = None, max_iter = 30,
    tol = 1e-5, anchor_start = None, anchor_end = None, n_jobs = 0
))]
#[allow(clippy::too_many_arguments, clippy::type_complexity)]
pub fn dba<'py>(
    py: Python<'py>,
    members: Vec<Array<'py>>,
    init: Array<'py>,
    weights: Option<Weights<'py>>,
    band: Option<usize>,
    dim_weights: Option<Vec<f64>>,
    max_iter: usize,
    tol: f64,
    anchor_start: Option<Vec<f64>>,
    anchor_end: Option<Vec<f64>>,
    n_jobs: usize,
) -> PyResult<(
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray1<f64>>,
    usize,
    bool,
    Vec<Bound<'py, PyArray2<i64>>>,
)> {
    let cfg = config(band, dim_weights, true);
    let xs = series(&members, "members")?;
    let b0 = series(std::slice::from_ref(&init), "init")?[0];
    let weights = weights.map(Weights::into_vec);
    let opts = DbaOptions {
        max_iter,
        tol,
        anchor_start,
        anchor_end,
    };
    let r = py
        .detach(|| core_dba(&xs, weights.as_deref(), b0, &cfg, &opts, n_jobs))
        .py()?;
    let barycenter = PyArray1::from_vec(py, r.barycenter).reshape([b0.len, b0.dim])?;
    let paths = path_arrays(py, &r.paths)?;
    Ok((
        barycenter,
        PyArray1::from_vec(py, r.objective),
        r.iterations,
        r.converged,
        paths,
    ))
}

/// Each path as an (P_k, 2) int64 array of (average index, member index).
fn path_arrays<'py>(
    py: Python<'py>,
    paths: &[Vec<(usize, usize)>],
) -> PyResult<Vec<Bound<'py, PyArray2<i64>>>> {
    paths
        .iter()
        .map(|path| {
            let flat: Vec<i64> = path
                .iter()
                .flat_map(|&(p, i)| [p as i64, i as i64])
                .collect();
            PyArray1::from_vec(py, flat).reshape([path.len(), 2])
        })
        .collect()
}

/// The DTW curve of `members` from the vertices `init`, whose first and last are held
/// (see robomem_core::curve): its evenly spaced points (L, d), its vertices (L, d), the
/// objective history, the number of rounds, whether it converged, and each member's
/// path to the points as an (P_k, 2) array of (point index, member index).
#[pyfunction]
#[pyo3(signature = (
    members, init, *, weights = None, band = None, dim_weights = None, max_iter = 8,
    tol = 3e-3, step = 0.1, membrane_tries = 12, n_jobs = 0
))]
#[allow(clippy::too_many_arguments, clippy::type_complexity)]
pub fn curve<'py>(
    py: Python<'py>,
    members: Vec<Array<'py>>,
    init: Array<'py>,
    weights: Option<Weights<'py>>,
    band: Option<usize>,
    dim_weights: Option<Vec<f64>>,
    max_iter: usize,
    tol: f64,
    step: f64,
    membrane_tries: usize,
    n_jobs: usize,
) -> PyResult<(
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray1<f64>>,
    usize,
    bool,
    Vec<Bound<'py, PyArray2<i64>>>,
)> {
    let cfg = config(band, dim_weights, true);
    let xs = series(&members, "members")?;
    let v0 = series(std::slice::from_ref(&init), "init")?[0];
    let weights = weights.map(Weights::into_vec);
    let opts = CurveOptions {
        max_iter,
        tol,
        step,
        membrane_tries,
    };
    let r = py
        .detach(|| core_curve(&xs, weights.as_deref(), v0, &cfg, &opts, n_jobs))
        .py()?;
    let points = PyArray1::from_vec(py, r.points).reshape([v0.len, v0.dim])?;
    let vertices = PyArray1::from_vec(py, r.vertices).reshape([v0.len, v0.dim])?;
    let paths = path_arrays(py, &r.paths)?;
    Ok((
        points,
        vertices,
        PyArray1::from_vec(py, r.objective),
        r.iterations,
        r.converged,
        paths,
    ))
}
