//! Bindings of recall's kernels (robomem_core::recall): the ranking of a key's motions
//! for a move, and the blend of a motion onto a new start and goal. robomem.kb and
//! robomem.recall check their inputs; here only shapes and contiguity are.

use numpy::{PyArray1, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::prelude::*;
use robomem_core::recall::{blend as core_blend, rank as core_rank, KeyIndex};
use robomem_core::Error;

use crate::errors::IntoPy;

fn contiguous<'a, T: numpy::Element>(
    a: &'a numpy::PyReadonlyArray<'_, T, impl numpy::ndarray::Dimension>,
    what: &str,
) -> PyResult<&'a [T]> {
    a.as_slice()
        .ok()
        .filter(|_| a.is_c_contiguous())
        .ok_or_else(|| {
            Error::InvalidArgument(format!(
                "{what}: the array must be C-contiguous and aligned"
            ))
        })
        .py()
}

/// The at most `limit` motions of one key's index with `|Δ − given| ≤ eps`, best first:
/// a list of `(id, score, delta, delta_difference, start_distance, end_distance)`.
/// `delta` ascending, `ids` alike, `points` of shape (6, len(delta)).
#[pyfunction]
#[pyo3(signature = (delta, ids, points, start, goal, given, eps, limit))]
#[allow(clippy::too_many_arguments, clippy::type_complexity)]
pub fn recall_rank(
    delta: PyReadonlyArray1<'_, f64>,
    ids: PyReadonlyArray1<'_, i64>,
    points: PyReadonlyArray2<'_, f64>,
    start: [f64; 3],
    goal: [f64; 3],
    given: f64,
    eps: f64,
    limit: usize,
) -> PyResult<Vec<(i64, f64, f64, f64, f64, f64)>> {
    let d = contiguous(&delta, "delta")?;
    let i = contiguous(&ids, "ids")?;
    let p = contiguous(&points, "points")?;
    let k = d.len();
    if i.len() != k || points.shape() != [6, k] {
        return Err(Error::InvalidArgument(format!(
            "recall_rank: {k} deltas, {} ids and points of shape {:?} (expected (6, {k}))",
            i.len(),
            points.shape()
        )))
        .py();
    }
    let rows = [
        &p[..k],
        &p[k..2 * k],
        &p[2 * k..3 * k],
        &p[3 * k..4 * k],
        &p[4 * k..5 * k],
        &p[5 * k..],
    ];
    let index = KeyIndex {
        delta: d,
        ids: i,
        points: rows,
    };
    Ok(core_rank(&index, start, goal, given, eps, limit)
        .into_iter()
        .map(|r| {
            (
                r.id,
                r.score,
                r.delta,
                r.delta_difference,
                r.start_distance,
                r.end_distance,
            )
        })
        .collect())
}

/// `adapt`'s blend: `points` (n, 3) moved onto `start` and `goal`, and the farthest any
/// point ended from `original` (n, 3). Returns the new (n, 3) array and that distance.
#[pyfunction]
pub fn recall_blend<'py>(
    py: Python<'py>,
    points: PyReadonlyArray2<'py, f64>,
    original: PyReadonlyArray2<'py, f64>,
    start: [f64; 3],
    goal: [f64; 3],
) -> PyResult<(Bound<'py, numpy::PyArray2<f64>>, f64)> {
    let n = points.shape()[0];
    if points.shape() != [n, 3] || n == 0 || original.shape() != [n, 3] {
        return Err(Error::InvalidArgument(format!(
            "recall_blend: points of shape {:?} and original of shape {:?} (expected (n, 3), n ≥ 1)",
            points.shape(),
            original.shape()
        )))
        .py();
    }
    let (p, o) = (
        contiguous(&points, "points")?,
        contiguous(&original, "original")?,
    );
    let (out, shift) = core_blend(p, o, start, goal);
    Ok((PyArray1::from_vec(py, out).reshape([n, 3])?, shift))
}

/// The bytes of a `nav_msgs/Path` as genpy serialises it (robomem_core::rosmsg):
/// `frame`, stamped `now_ns`, one pose a row of `xyz` (n, 3) and `quat` (n, 4), pose
/// `i` stamped `times[i] − times[0]` seconds later.
#[pyfunction]
pub fn ros_path_message<'py>(
    py: Python<'py>,
    frame: &str,
    now_ns: i64,
    times: PyReadonlyArray1<'py, f64>,
    xyz: PyReadonlyArray2<'py, f64>,
    quat: PyReadonlyArray2<'py, f64>,
) -> PyResult<Bound<'py, pyo3::types::PyBytes>> {
    let n = times.len();
    if xyz.shape() != [n, 3] || quat.shape() != [n, 4] {
        return Err(Error::InvalidArgument(format!(
            "ros_path_message: {n} times, positions of shape {:?} and orientations of shape \
             {:?} (expected ({n}, 3) and ({n}, 4))",
            xyz.shape(),
            quat.shape()
        )))
        .py();
    }
    let (t, p, q) = (
        contiguous(&times, "times")?,
        contiguous(&xyz, "positions")?,
        contiguous(&quat, "orientations")?,
    );
    let bytes = robomem_core::rosmsg::path_message(frame.as_bytes(), now_ns, t, p, q);
    Ok(pyo3::types::PyBytes::new(py, &bytes))
}
