//! Bindings of the transform records, the tf.json reader and the transform buffer.

use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use robomem_core::tf::{nanos, secs};
use robomem_core::{Error, OnError, SkipReport, TfRecords, TransformBuffer};

use crate::errors::IntoPy;

fn on_error(s: &str) -> PyResult<OnError> {
    s.parse::<OnError>().py()
}

fn skip_dict<'py>(py: Python<'py>, report: &SkipReport) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (reason, count, first) in report.entries() {
        d.set_item(reason, (count, first))?;
    }
    Ok(d)
}

/// Transforms read from one source, column by column, in stream order.
#[pyclass(module = "robomem._core", name = "TransformRecords", frozen)]
pub struct PyRecords {
    pub inner: TfRecords,
}

#[pymethods]
impl PyRecords {
    #[new]
    #[pyo3(signature = (source, stamps, parents, children, translations, rotations, is_static, locations, *, on_error = "raise", skipped = None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        source: &str,
        stamps: PyReadonlyArray1<'_, i64>,
        parents: Vec<String>,
        children: Vec<String>,
        translations: PyReadonlyArray2<'_, f64>,
        rotations: PyReadonlyArray2<'_, f64>,
        is_static: PyReadonlyArray1<'_, bool>,
        locations: Vec<String>,
        on_error: &str,
        skipped: Option<std::collections::BTreeMap<String, (u64, String)>>,
    ) -> PyResult<Self> {
        let policy = self::on_error(on_error)?;
        let n = stamps.len()?;
        let t = translations.as_array();
        let q = rotations.as_array();
        let shapes_ok = parents.len() == n
            && children.len() == n
            && locations.len() == n
            && is_static.len()? == n
            && t.shape() == [n, 3]
            && q.shape() == [n, 4];
        if !shapes_ok {
            return Err(Error::InvalidArgument(format!(
                "columns disagree in length: {n} stamps, {} parents, {} children, {} locations, translations {:?} (want ({n}, 3)), rotations {:?} (want ({n}, 4)), {} is_static",
                parents.len(),
                children.len(),
                locations.len(),
                t.shape(),
                q.shape(),
                is_static.len()?
            )))
            .py();
        }
        let stamps = stamps.as_array();
        let is_static = is_static.as_array();
        let mut records = TfRecords::by_label(source);
        // What the caller skipped before building rows (whole messages, say).
        for (reason, (count, first)) in skipped.unwrap_or_default() {
            records.skipped.add_count(&reason, count, &first);
        }
        for i in 0..n {
            let value = [
                t[[i, 0]],
                t[[i, 1]],
                t[[i, 2]],
                q[[i, 0]],
                q[[i, 1]],
                q[[i, 2]],
                q[[i, 3]],
            ];
            records
                .push_labelled(
                    &locations[i],
                    &parents[i],
                    &children[i],
                    stamps[i],
                    value,
                    is_static[i],
                    policy,
                )
                .py()?;
        }
        records.shrink_to_fit();
        Ok(Self { inner: records })
    }

    /// The source name (a file path).
    #[getter]
    fn source(&self) -> &str {
        self.inner.source()
    }

    /// Header stamps, integer nanoseconds, shape (n,).
    #[getter]
    fn stamps<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<i64>> {
        PyArray1::from_slice(py, &self.inner.stamp)
    }

    /// Parent frame of each row.
    #[getter]
    fn parents(&self) -> Vec<String> {
        let names = self.inner.names();
        self.inner
            .parent
            .iter()
            .map(|&p| names[p as usize].clone())
            .collect()
    }

    /// Child frame of each row.
    #[getter]
    fn children(&self) -> Vec<String> {
        let names = self.inner.names();
        self.inner
            .child
            .iter()
            .map(|&c| names[c as usize].clone())
            .collect()
    }

    /// Translations, shape (n, 3).
    #[getter]
    fn translations<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let rows: Vec<Vec<f64>> = self.inner.value.iter().map(|v| v[..3].to_vec()).collect();
        array2(py, &rows, 3)
    }

    /// Rotations as unit quaternions (x, y, z, w), shape (n, 4).
    #[getter]
    fn rotations<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let rows: Vec<Vec<f64>> = self.inner.value.iter().map(|v| v[3..].to_vec()).collect();
        array2(py, &rows, 4)
    }

    /// True for rows from /tf_static, shape (n,).
    #[getter]
    fn is_static<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<bool>> {
        PyArray1::from_slice(py, &self.inner.is_static)
    }

    /// Rows skipped while reading: reason → (count, first location).
    #[getter]
    fn skipped<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        skip_dict(py, &self.inner.skipped)
    }

    fn __len__(&self) -> usize {
        self.inner.len()
    }

    fn __repr__(&self) -> String {
        format!(
            "TransformRecords({:?}, {} transforms, {} frames, {} skipped)",
            self.inner.source(),
            self.inner.len(),
            self.inner.names().len(),
            self.inner.skipped.total()
        )
    }
}

fn array2<'py>(py: Python<'py>, rows: &[Vec<f64>], width: usize) -> Bound<'py, PyArray2<f64>> {
    let flat: Vec<f64> = rows.iter().flatten().copied().collect();
    PyArray1::from_vec(py, flat)
        .reshape([rows.len(), width])
        .expect("the flat length is rows × width")
}

/// Reads a tf.json file (plain or gzip), one mongoexport /tf document a line.
#[pyfunction]
#[pyo3(signature = (path, *, on_error = "raise"))]
pub fn read_tfjson(py: Python<'_>, path: &str, on_error: &str) -> PyResult<PyRecords> {
    let policy = self::on_error(on_error)?;
    let path = path.to_owned();
    let inner = py
        .detach(move || robomem_core::tfjson::read_tfjson(&path, policy))
        .py()?;
    Ok(PyRecords { inner })
}

/// A time-indexed tree of transforms.
#[pyclass(module = "robomem._core", name = "TransformBuffer")]
#[derive(Default)]
pub struct PyBuffer {
    inner: TransformBuffer,
}

fn hold_ns(hold: f64) -> PyResult<i64> {
    if !(hold.is_finite() && hold >= 0.0) {
        return Err(Error::InvalidArgument(format!(
            "hold must be finite seconds ≥ 0, got {hold}"
        )))
        .py();
    }
    nanos(hold).py()
}

#[pymethods]
impl PyBuffer {
    #[new]
    fn new() -> Self {
        Self::default()
    }

    /// Adds records in stream order; returns what was skipped.
    #[pyo3(signature = (records, *, on_error = "raise"))]
    fn extend<'py>(
        &mut self,
        py: Python<'py>,
        records: &Bound<'py, PyRecords>,
        on_error: &str,
    ) -> PyResult<Bound<'py, PyDict>> {
        let policy = self::on_error(on_error)?;
        let recs = records.get();
        let inner = &mut self.inner;
        let report = py.detach(|| inner.extend(&recs.inner, policy)).py()?;
        skip_dict(py, &report)
    }

    fn __len__(&self) -> usize {
        self.inner.len()
    }

    /// Frame names, in the order first seen.
    #[getter]
    fn frames(&self) -> Vec<String> {
        self.inner.frames().to_vec()
    }

    /// The parent of a frame, or None for a root.
    fn parent(&self, frame: &str) -> PyResult<Option<String>> {
        Ok(self.inner.parent(frame).py()?.map(str::to_owned))
    }

    /// True when the frame's edge to its parent is static.
    fn is_static(&self, frame: &str) -> PyResult<bool> {
        self.inner.is_static(frame).py()
    }

    /// (first, last) stamp of the non-static edges, float seconds, or None.
    fn time_range(&self) -> Option<(f64, f64)> {
        self.inner.time_range().map(|(a, b)| (secs(a), secs(b)))
    }

    /// Heap bytes held by the stored transforms.
    fn memory_bytes(&self) -> usize {
        self.inner.memory_bytes()
    }

    /// The edges (parent, child) linking frame and reference.
    fn chain(&self, frame: &str, reference: &str) -> PyResult<Vec<(String, String)>> {
        let c = self.inner.chain(frame, reference).py()?;
        Ok(c.edges(&self.inner)
            .into_iter()
            .map(|(p, c)| (p.to_owned(), c.to_owned()))
            .collect())
    }

    /// The pose of `frame` in `reference` at `time` seconds: [x, y, z, qx, qy, qz, qw].
    #[pyo3(signature = (frame, reference, time, *, hold = 0.0))]
    fn lookup<'py>(
        &self,
        py: Python<'py>,
        frame: &str,
        reference: &str,
        time: f64,
        hold: f64,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let t = nanos(time).py()?;
        let p = self
            .inner
            .lookup(frame, reference, t, hold_ns(hold)?)
            .py()?;
        Ok(PyArray1::from_slice(py, &p.to_array()))
    }

    /// Poses at many times (float seconds), shape (n, 7).
    #[pyo3(signature = (frame, reference, times, *, hold = 0.0))]
    fn lookup_many<'py>(
        &self,
        py: Python<'py>,
        frame: &str,
        reference: &str,
        times: PyReadonlyArray1<'py, f64>,
        hold: f64,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let stamps = times
            .as_array()
            .iter()
            .map(|&t| nanos(t))
            .collect::<Result<Vec<_>, _>>()
            .py()?;
        self.poses(py, frame, reference, &stamps, hold)
    }

    /// Poses at many stamps (integer nanoseconds), shape (n, 7).
    #[pyo3(signature = (frame, reference, stamps, *, hold = 0.0))]
    fn lookup_many_ns<'py>(
        &self,
        py: Python<'py>,
        frame: &str,
        reference: &str,
        stamps: PyReadonlyArray1<'py, i64>,
        hold: f64,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let stamps = stamps.as_array().to_vec();
        self.poses(py, frame, reference, &stamps, hold)
    }

    /// Stamps (integer nanoseconds) in [start_ns, end_ns] at which the chain changed.
    fn chain_stamps<'py>(
        &self,
        py: Python<'py>,
        frame: &str,
        reference: &str,
        start_ns: i64,
        end_ns: i64,
    ) -> PyResult<Bound<'py, PyArray1<i64>>> {
        let c = self.inner.chain(frame, reference).py()?;
        Ok(PyArray1::from_vec(
            py,
            self.inner.chain_stamps(&c, start_ns, end_ns),
        ))
    }

    fn __repr__(&self) -> String {
        format!(
            "TransformBuffer({} frames, {} transforms)",
            self.inner.frames().len(),
            self.inner.len()
        )
    }
}

impl PyBuffer {
    fn poses<'py>(
        &self,
        py: Python<'py>,
        frame: &str,
        reference: &str,
        stamps: &[i64],
        hold: f64,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let hold = hold_ns(hold)?;
        let inner = &self.inner;
        let rows = py
            .detach(|| -> Result<Vec<Vec<f64>>, Error> {
                let chain = inner.chain(frame, reference)?;
                stamps
                    .iter()
                    .map(|&t| Ok(inner.lookup_chain(&chain, t, hold)?.to_array().to_vec()))
                    .collect()
            })
            .py()?;
        Ok(array2(py, &rows, 7))
    }
}
