//! Bindings of the DTW kernels: distances, paths, the full matrix, lower bounds and the
//! pruned ε-graph. Series arrive as C-contiguous, aligned float64 arrays of shape (len,
//! dim) (robomem.metrics validates and converts them); the GIL is released while kernels run.

use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use rayon::prelude::*;
use robomem_core::bounds::{lb_envelope, lb_kim};
use robomem_core::dtw::{dtw_cost, dtw_path as core_path, DtwConfig, Series};
use robomem_core::neighbors::{check_config, eps_graph, eps_rows, thread_pool, PruneStats};
use robomem_core::Error;

use crate::errors::IntoPy;

pub(crate) type Array<'py> = PyReadonlyArray2<'py, f64>;

/// A way of computing the full matrix, row-major.
type MatrixKernel =
    fn(&[Series<'_>], Option<&[Series<'_>]>, &DtwConfig, usize) -> Result<Vec<f64>, Error>;

pub(crate) fn config(band: Option<usize>, weights: Option<Vec<f64>>, squared: bool) -> DtwConfig {
    DtwConfig {
        band,
        weights,
        squared,
    }
}

/// The series of `arrays`, checked: contiguous, non-empty, one dimension throughout.
pub(crate) fn series<'a>(arrays: &'a [Array<'_>], what: &str) -> PyResult<Vec<Series<'a>>> {
    let mut out = Vec::with_capacity(arrays.len());
    for (i, a) in arrays.iter().enumerate() {
        let shape = a.shape();
        let (len, dim) = (shape[0], shape[1]);
        // `as_slice` also accepts a Fortran-ordered array, whose data is not row-major.
        let data = a
            .as_slice()
            .ok()
            .filter(|_| a.is_c_contiguous())
            .ok_or_else(|| {
                Error::InvalidArgument(format!(
                    "{what}[{i}]: the array must be C-contiguous and aligned"
                ))
            });
        let data = data.py()?;
        if len == 0 || dim == 0 {
            return Err(Error::InvalidArgument(format!(
                "{what}[{i}]: empty series, shape ({len}, {dim})"
            )))
            .py();
        }
        if let Some(first) = out.first().map(|s: &Series<'_>| s.dim) {
            if dim != first {
                return Err(Error::InvalidArgument(format!(
                    "{what}[{i}]: {dim} dimensions, but {what}[0] has {first}"
                )))
                .py();
            }
        }
        out.push(Series::new(data, dim));
    }
    if out.is_empty() {
        return Err(Error::InvalidArgument(format!("{what}: no series given"))).py();
    }
    Ok(out)
}

fn pair<'a>(x: &'a Array<'_>, y: &'a Array<'_>, cfg: &DtwConfig) -> PyResult<[Series<'a>; 2]> {
    let a = series(std::slice::from_ref(x), "x")?;
    let b = series(std::slice::from_ref(y), "y")?;
    if a[0].dim != b[0].dim {
        return Err(Error::InvalidArgument(format!(
            "x has {} dimensions but y has {}",
            a[0].dim, b[0].dim
        )))
        .py();
    }
    check_config(cfg, a[0].dim).py()?;
    Ok([a[0], b[0]])
}

/// The DTW distance of two series (see robomem.metrics.dtw).
#[pyfunction]
#[pyo3(signature = (x, y, *, band = None, weights = None, squared = false))]
pub fn dtw_distance(
    py: Python<'_>,
    x: Array<'_>,
    y: Array<'_>,
    band: Option<usize>,
    weights: Option<Vec<f64>>,
    squared: bool,
) -> PyResult<f64> {
    let cfg = config(band, weights, squared);
    let [a, b] = pair(&x, &y, &cfg)?;
    Ok(py.detach(|| cfg.finish(dtw_cost(a, b, &cfg, f64::INFINITY))))
}

/// An optimal warping path and the distance (see robomem.metrics.dtw_path).
#[pyfunction]
#[pyo3(signature = (x, y, *, band = None, weights = None, squared = false))]
pub fn dtw_path(
    py: Python<'_>,
    x: Array<'_>,
    y: Array<'_>,
    band: Option<usize>,
    weights: Option<Vec<f64>>,
    squared: bool,
) -> PyResult<(Vec<(usize, usize)>, f64)> {
    let cfg = config(band, weights, squared);
    let [a, b] = pair(&x, &y, &cfg)?;
    let (path, cost) = py.detach(|| core_path(a, b, &cfg));
    Ok((path, cfg.finish(cost)))
}

/// LB_Kim, LB(x, y) and LB(y, x) of the accumulated (squared) cost, for tests.
#[pyfunction]
#[pyo3(signature = (x, y, *, band = None, weights = None))]
pub fn dtw_lower_bounds(
    x: Array<'_>,
    y: Array<'_>,
    band: Option<usize>,
    weights: Option<Vec<f64>>,
) -> PyResult<(f64, f64, f64)> {
    let cfg = config(band, weights, true);
    let [a, b] = pair(&x, &y, &cfg)?;
    Ok((
        lb_kim(a, b, &cfg),
        lb_envelope(a, b, &cfg),
        lb_envelope(b, a, &cfg),
    ))
}

/// The straightforward parallel matrix: the scalar kernel per pair, rayon over rows,
/// the upper triangle only when `y` is `None`.
fn scalar_matrix(
    x: &[Series<'_>],
    y: Option<&[Series<'_>]>,
    cfg: &DtwConfig,
    threads: usize,
) -> Result<Vec<f64>, Error> {
    let pool = thread_pool(threads)?;
    let ys = y.unwrap_or(x);
    let (n, m) = (x.len(), ys.len());
    let rows: Vec<Vec<f64>> = pool.install(|| {
        (0..n)
            .into_par_iter()
            .map(|i| {
                let from = if y.is_none() { i + 1 } else { 0 };
                (from..m)
                    .map(|j| cfg.finish(dtw_cost(x[i], ys[j], cfg, f64::INFINITY)))
                    .collect()
            })
            .collect()
    });
    let mut out = vec![0.0; n * m];
    for (i, row) in rows.iter().enumerate() {
        let from = m - row.len();
        out[i * m + from..(i + 1) * m].copy_from_slice(row);
        if y.is_none() {
            for (k, &v) in row.iter().enumerate() {
                out[(from + k) * m + i] = v;
            }
        }
    }
    Ok(out)
}

/// The full matrix, by the lane kernels of robomem_core::cdist.
fn matrix(
    x: &[Series<'_>],
    y: Option<&[Series<'_>]>,
    cfg: &DtwConfig,
    threads: usize,
) -> Result<Vec<f64>, Error> {
    Ok(robomem_core::cdist::cdist(x, y, cfg, threads))
}

/// The full matrix in single precision (robomem_core::cdist::cdist_f32).
fn matrix_f32(
    x: &[Series<'_>],
    y: Option<&[Series<'_>]>,
    cfg: &DtwConfig,
    threads: usize,
) -> Result<Vec<f64>, Error> {
    let sets = [("X", x), ("Y", y.unwrap_or(&[]))];
    for (what, set) in sets {
        if let Some(k) = set.iter().position(|s| s.len >= 1 << 24) {
            return Err(Error::InvalidArgument(format!(
                "{what}[{k}]: {} points; precision \"f32\" takes series of fewer than 2^24",
                set[k].len
            )));
        }
    }
    robomem_core::cdist::cdist_f32(x, y, cfg, threads)
}

#[allow(clippy::too_many_arguments)]
fn cdist_with<'py>(
    py: Python<'py>,
    xs: Vec<Array<'py>>,
    ys: Option<Vec<Array<'py>>>,
    band: Option<usize>,
    weights: Option<Vec<f64>>,
    squared: bool,
    threads: usize,
    kernel: MatrixKernel,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let cfg = config(band, weights, squared);
    let x = series(&xs, "X")?;
    let y = ys.as_deref().map(|ys| series(ys, "Y")).transpose()?;
    if let Some(y) = &y {
        if y[0].dim != x[0].dim {
            return Err(Error::InvalidArgument(format!(
                "X has {} dimensions but Y has {}",
                x[0].dim, y[0].dim
            )))
            .py();
        }
    }
    check_config(&cfg, x[0].dim).py()?;
    let (n, m) = (x.len(), y.as_ref().map_or(x.len(), Vec::len));
    let out = py.detach(|| kernel(&x, y.as_deref(), &cfg, threads)).py()?;
    PyArray1::from_vec(py, out).reshape([n, m])
}

/// The matrix of DTW distances (see robomem.metrics.cdist_dtw); `threads = 0` for one
/// per core; `precision` "f64" (exact, the default) or "f32" (the single-precision lane
/// kernels, within the bound of robomem_core::dtw_lanes; float64 results either way).
#[pyfunction]
#[pyo3(signature = (xs, ys = None, *, band = None, weights = None, squared = false, threads = 0, precision = "f64"))]
#[allow(clippy::too_many_arguments)]
pub fn cdist_dtw<'py>(
    py: Python<'py>,
    xs: Vec<Array<'py>>,
    ys: Option<Vec<Array<'py>>>,
    band: Option<usize>,
    weights: Option<Vec<f64>>,
    squared: bool,
    threads: usize,
    precision: &str,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let kernel: MatrixKernel = match precision {
        "f64" => matrix,
        "f32" => matrix_f32,
        other => {
            return Err(Error::InvalidArgument(format!(
                "precision must be \"f64\" or \"f32\", not {other:?}"
            )))
            .py()
        }
    };
    cdist_with(py, xs, ys, band, weights, squared, threads, kernel)
}

/// cdist_dtw by the scalar kernel alone, to check the lane kernels against.
#[pyfunction]
#[pyo3(signature = (xs, ys = None, *, band = None, weights = None, squared = false, threads = 0))]
pub fn cdist_dtw_scalar<'py>(
    py: Python<'py>,
    xs: Vec<Array<'py>>,
    ys: Option<Vec<Array<'py>>>,
    band: Option<usize>,
    weights: Option<Vec<f64>>,
    squared: bool,
    threads: usize,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    cdist_with(py, xs, ys, band, weights, squared, threads, scalar_matrix)
}

/// The ε-graph (see robomem.metrics.dtw_neighbors) as CSR arrays and the pruning
/// statistics.
#[pyfunction]
#[pyo3(signature = (xs, eps, *, band = None, weights = None, squared = false, threads = 0, symmetric = true))]
#[allow(clippy::too_many_arguments, clippy::type_complexity)]
pub fn dtw_neighbors<'py>(
    py: Python<'py>,
    xs: Vec<Array<'py>>,
    eps: f64,
    band: Option<usize>,
    weights: Option<Vec<f64>>,
    squared: bool,
    threads: usize,
    symmetric: bool,
) -> PyResult<(
    Bound<'py, PyArray1<i64>>,
    Bound<'py, PyArray1<i64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyDict>,
)> {
    let cfg = config(band, weights, squared);
    let x = series(&xs, "X")?;
    let g = py
        .detach(|| eps_graph(&x, eps, &cfg, symmetric, threads))
        .py()?;
    let to_i64 = |v: &[usize]| v.iter().map(|&k| k as i64).collect::<Vec<i64>>();
    Ok((
        PyArray1::from_vec(py, to_i64(&g.indptr)),
        PyArray1::from_vec(py, to_i64(&g.indices)),
        PyArray1::from_vec(py, g.distances),
        stats_dict(py, &g.stats)?,
    ))
}

fn stats_dict<'py>(py: Python<'py>, s: &PruneStats) -> PyResult<Bound<'py, PyDict>> {
    let stats = PyDict::new(py);
    for (key, value) in [
        ("pairs", s.pairs),
        ("kim", s.kim),
        ("envelope", s.envelope),
        ("envelope_reverse", s.envelope_reverse),
        ("abandoned", s.abandoned),
        ("rejected", s.rejected),
        ("accepted", s.accepted),
    ] {
        stats.set_item(key, value)?;
    }
    Ok(stats)
}

/// Rows `lo..hi` of the ε-graph (robomem_core::neighbors::eps_rows): each row's pairs
/// with later series, as CSR arrays of those rows (`indptr` of `hi − lo + 1` entries,
/// columns increasing within a row), and the pruning statistics of those rows.
#[pyfunction]
#[pyo3(signature = (xs, eps, lo, hi, *, band = None, weights = None, squared = false, threads = 0, symmetric = true))]
#[allow(clippy::too_many_arguments, clippy::type_complexity)]
pub fn dtw_neighbor_rows<'py>(
    py: Python<'py>,
    xs: Vec<Array<'py>>,
    eps: f64,
    lo: usize,
    hi: usize,
    band: Option<usize>,
    weights: Option<Vec<f64>>,
    squared: bool,
    threads: usize,
    symmetric: bool,
) -> PyResult<(
    Bound<'py, PyArray1<i64>>,
    Bound<'py, PyArray1<i64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyDict>,
)> {
    let cfg = config(band, weights, squared);
    let x = series(&xs, "X")?;
    let rows = py
        .detach(|| eps_rows(&x, eps, &cfg, symmetric, threads, lo..hi))
        .py()?;
    let mut indptr = Vec::with_capacity(rows.len() + 1);
    let (mut indices, mut distances) = (Vec::new(), Vec::new());
    let mut stats = PruneStats::default();
    indptr.push(0i64);
    for (found, st) in &rows {
        stats.add(st);
        for &(j, d) in found {
            indices.push(j as i64);
            distances.push(d);
        }
        indptr.push(indices.len() as i64);
    }
    Ok((
        PyArray1::from_vec(py, indptr),
        PyArray1::from_vec(py, indices),
        PyArray1::from_vec(py, distances),
        stats_dict(py, &stats)?,
    ))
}
