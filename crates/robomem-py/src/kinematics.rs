//! Bindings of the serial-chain kinematics: forward kinematics, the Jacobian, and damped
//! least-squares inverse kinematics for one target or a path of them. robomem.kinematics
//! parses URDF and validates shapes; arrays arrive as float64. The GIL is released while
//! a path is solved.

use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;
use robomem_core::kinematics::{rpy_quat, IkConfig, Joint, JointKind, SerialChain, Target};
use robomem_core::{Error, Transform};

use crate::errors::IntoPy;

/// What `solve` returns: joints, success, position error, orientation error, steps.
type Solved<'py> = (Bound<'py, PyArray1<f64>>, bool, f64, f64, usize);

/// A serial chain of joints from a base frame to a tool frame.
#[pyclass(module = "robomem._core", name = "KinematicChain", frozen)]
pub struct PyChain {
    inner: SerialChain,
}

fn vector<const N: usize>(a: &PyReadonlyArray1<'_, f64>, what: &str) -> PyResult<[f64; N]> {
    let v = a.as_array();
    if v.len() != N {
        return Err(Error::InvalidArgument(format!(
            "{what}: {} values, want {N}",
            v.len()
        )))
        .py();
    }
    let mut out = [0.0; N];
    for (o, x) in out.iter_mut().zip(v.iter()) {
        *o = *x;
    }
    Ok(out)
}

fn rows<const N: usize>(
    a: &PyReadonlyArray2<'_, f64>,
    n: usize,
    what: &str,
) -> PyResult<Vec<[f64; N]>> {
    let v = a.as_array();
    if v.shape() != [n, N] {
        return Err(Error::InvalidArgument(format!(
            "{what}: shape {:?}, want ({n}, {N})",
            v.shape()
        )))
        .py();
    }
    Ok(v.outer_iter()
        .map(|r| {
            let mut out = [0.0; N];
            for (o, x) in out.iter_mut().zip(r.iter()) {
                *o = *x;
            }
            out
        })
        .collect())
}

#[allow(clippy::too_many_arguments)]
fn config(
    tolerance: f64,
    orientation_tolerance: f64,
    orientation_weight: f64,
    damping: f64,
    max_iter: usize,
    restarts: usize,
    rng_seed: u64,
) -> IkConfig {
    IkConfig {
        tolerance,
        orientation_tolerance,
        orientation_weight,
        damping,
        max_iter,
        restarts,
        seed: rng_seed,
    }
}

#[pymethods]
impl PyChain {
    /// `names`, `kinds` ('revolute', 'continuous', 'prismatic', 'fixed'), `origins`
    /// (n, 6: xyz then URDF rpy), `axes` (n, 3), `limits` (n, 2: lower, upper; ignored
    /// for fixed and continuous joints), base to tip; `tool` (7: xyz then quaternion
    /// xyzw), the tool frame in the tip frame.
    #[new]
    fn new(
        names: Vec<String>,
        kinds: Vec<String>,
        origins: PyReadonlyArray2<'_, f64>,
        axes: PyReadonlyArray2<'_, f64>,
        limits: PyReadonlyArray2<'_, f64>,
        tool: PyReadonlyArray1<'_, f64>,
    ) -> PyResult<Self> {
        let n = names.len();
        if kinds.len() != n {
            return Err(Error::InvalidArgument(format!(
                "{n} names but {} kinds",
                kinds.len()
            )))
            .py();
        }
        let origins = rows::<6>(&origins, n, "origins")?;
        let axes = rows::<3>(&axes, n, "axes")?;
        let limits = rows::<2>(&limits, n, "limits")?;
        let tool = vector::<7>(&tool, "tool")?;
        let mut joints = Vec::with_capacity(n);
        for k in 0..n {
            let o = origins[k];
            joints.push(Joint {
                name: names[k].clone(),
                kind: kinds[k].parse::<JointKind>().py()?,
                origin: Transform {
                    t: [o[0], o[1], o[2]],
                    q: rpy_quat(&[o[3], o[4], o[5]]),
                },
                axis: axes[k],
                lower: limits[k][0],
                upper: limits[k][1],
            });
        }
        let inner = SerialChain::new(&joints, Transform::from_array(&tool)).py()?;
        Ok(Self { inner })
    }

    /// The number of movable joints.
    #[getter]
    fn dof(&self) -> usize {
        self.inner.dof()
    }

    /// The movable joints, base to tip.
    #[getter]
    fn joint_names(&self) -> Vec<String> {
        self.inner.joint_names().to_vec()
    }

    /// Lower limits, shape (dof,); -inf for continuous joints.
    #[getter]
    fn lower<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, self.inner.lower())
    }

    /// Upper limits, shape (dof,); +inf for continuous joints.
    #[getter]
    fn upper<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, self.inner.upper())
    }

    /// The tool pose at `joints` as [x, y, z, qx, qy, qz, qw].
    fn fk<'py>(
        &self,
        py: Python<'py>,
        joints: PyReadonlyArray1<'_, f64>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let q = joints.as_array().to_vec();
        let pose = self.inner.fk(&q).py()?;
        Ok(PyArray1::from_slice(py, &pose.to_array()))
    }

    /// The geometric Jacobian at `joints`, shape (6, dof): linear rows, then angular.
    fn jacobian<'py>(
        &self,
        py: Python<'py>,
        joints: PyReadonlyArray1<'_, f64>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let q = joints.as_array().to_vec();
        let (jac, _) = self.inner.jacobian(&q).py()?;
        PyArray1::from_vec(py, jac).reshape([6, self.inner.dof()])
    }

    /// Inverse kinematics for one target: (joints, success, position error, orientation
    /// error, iterations).
    #[pyo3(signature = (position, orientation, seed, *, tolerance, orientation_tolerance, orientation_weight, damping, max_iter, restarts, rng_seed = 0))]
    #[allow(clippy::too_many_arguments)]
    fn solve<'py>(
        &self,
        py: Python<'py>,
        position: PyReadonlyArray1<'_, f64>,
        orientation: Option<PyReadonlyArray1<'_, f64>>,
        seed: PyReadonlyArray1<'_, f64>,
        tolerance: f64,
        orientation_tolerance: f64,
        orientation_weight: f64,
        damping: f64,
        max_iter: usize,
        restarts: usize,
        rng_seed: u64,
    ) -> PyResult<Solved<'py>> {
        let target = Target {
            position: vector::<3>(&position, "position")?,
            orientation: orientation
                .as_ref()
                .map(|o| vector::<4>(o, "orientation"))
                .transpose()?,
        };
        let seed = seed.as_array().to_vec();
        let cfg = config(
            tolerance,
            orientation_tolerance,
            orientation_weight,
            damping,
            max_iter,
            restarts,
            rng_seed,
        );
        let s = self.inner.solve(&target, &seed, &cfg).py()?;
        Ok((
            PyArray1::from_vec(py, s.q),
            s.success,
            s.position_error,
            s.orientation_error,
            s.iterations,
        ))
    }

    /// Inverse kinematics for a path of targets, warm-started in order: (joints (n, dof),
    /// success (n,), position errors (n,), orientation errors (n,)).
    #[pyo3(signature = (positions, orientations, seed, *, tolerance, orientation_tolerance, orientation_weight, damping, max_iter, restarts, rng_seed = 0))]
    #[allow(clippy::too_many_arguments, clippy::type_complexity)]
    fn solve_path<'py>(
        &self,
        py: Python<'py>,
        positions: PyReadonlyArray2<'_, f64>,
        orientations: Option<PyReadonlyArray2<'_, f64>>,
        seed: PyReadonlyArray1<'_, f64>,
        tolerance: f64,
        orientation_tolerance: f64,
        orientation_weight: f64,
        damping: f64,
        max_iter: usize,
        restarts: usize,
        rng_seed: u64,
    ) -> PyResult<(
        Bound<'py, PyArray2<f64>>,
        Bound<'py, PyArray1<bool>>,
        Bound<'py, PyArray1<f64>>,
        Bound<'py, PyArray1<f64>>,
    )> {
        let n = positions.as_array().shape()[0];
        let points = rows::<3>(&positions, n, "positions")?;
        let rotations = orientations
            .as_ref()
            .map(|o| rows::<4>(o, n, "orientations"))
            .transpose()?;
        let targets: Vec<Target> = points
            .iter()
            .enumerate()
            .map(|(k, p)| Target {
                position: *p,
                orientation: rotations.as_ref().map(|r| r[k]),
            })
            .collect();
        let seed = seed.as_array().to_vec();
        let cfg = config(
            tolerance,
            orientation_tolerance,
            orientation_weight,
            damping,
            max_iter,
            restarts,
            rng_seed,
        );
        let chain = &self.inner;
        let solutions = py.detach(|| chain.solve_path(&targets, &seed, &cfg)).py()?;
        let dof = chain.dof();
        let mut q = Vec::with_capacity(n * dof);
        let mut ok = Vec::with_capacity(n);
        let mut pe = Vec::with_capacity(n);
        let mut oe = Vec::with_capacity(n);
        for s in solutions {
            q.extend_from_slice(&s.q);
            ok.push(s.success);
            pe.push(s.position_error);
            oe.push(s.orientation_error);
        }
        Ok((
            PyArray1::from_vec(py, q).reshape([n, dof])?,
            PyArray1::from_vec(py, ok),
            PyArray1::from_vec(py, pe),
            PyArray1::from_vec(py, oe),
        ))
    }

    fn __repr__(&self) -> String {
        format!(
            "KinematicChain(dof={}, joints={:?})",
            self.inner.dof(),
            self.inner.joint_names()
        )
    }
}
