//! Serial kinematic chains: forward kinematics, the geometric Jacobian, and inverse
//! kinematics by damped least squares (DLS) within joint limits.
//!
//! **Chain.** A chain is a list of joints from a base frame to a tip frame, as in URDF:
//! each joint has a fixed `origin` (the child's frame in the parent's frame at zero
//! displacement, [`rpy_quat`] for URDF's roll-pitch-yaw), an `axis` in the joint frame,
//! and limits. A revolute or continuous joint rotates its child by `q` radians about the
//! axis; a prismatic joint translates it by `q` metres along the axis; a fixed joint does
//! nothing. The tool pose is
//! `T(q) = origin₁ ∘ motion₁(q₁) ∘ … ∘ origin_k ∘ motion_k(q_k) ∘ tool`, with `tool` a
//! constant offset of the tool frame in the tip frame. Fixed joints are folded into the
//! neighbouring constant transforms once, when the chain is built. Continuous joints have
//! no limits (±∞).
//!
//! **Jacobian.** The geometric Jacobian `J` (6 × dof, row-major) maps joint velocities to
//! the tool's linear velocity (rows 0–2) and angular velocity (rows 3–5), both in the base
//! frame: for a rotating joint with world axis `z` through the point `p`,
//! `J_col = [z × (p_tool − p); z]`; for a prismatic joint `J_col = [z; 0]`.
//!
//! **Error.** Position error `e_p = p* − p(q)` (m); orientation error `e_o`, the rotation
//! vector of `R* R(q)ᵀ` (rad, base frame, the shorter way round). With an orientation
//! target the task vector is `e = [e_p; w e_o]` against the rows `[J_v; w J_ω]` (`w`, the
//! orientation weight, in metres per radian, says how much a radian matters against a
//! metre); without one, `e = e_p` against `J_v` only.
//!
//! **Iteration.** From the seed (clamped into the limits), each step solves
//! `Δq = Jᵀ (J Jᵀ + λ² I)⁻¹ e` (the damped least-squares step; `J Jᵀ + λ² I` is 3 × 3 or
//! 6 × 6, factored by Cholesky), scales it so that no joint moves more than
//! [`MAX_STEP`], and clamps `q + Δq` into the limits. The damping `λ` adapts in the
//! Levenberg–Marquardt way: it starts at `damping`; a step that lowers `|e|²` is accepted
//! and `λ` shrinks three-fold, down to `damping / 1000` (near the solution the step is
//! then almost Gauss–Newton, and converges fast even close to a singularity); a step that
//! does not is rejected and `λ` grows four-fold. The attempt succeeds when
//! `|e_p| ≤ tolerance` and (with an orientation target) `|e_o| ≤ orientation_tolerance`;
//! it stops unsuccessfully after `max_iter` steps (accepted or rejected), or when `λ` has
//! grown to a million times `damping` (no step helps: a local minimum), or when ten
//! accepted steps in a row each lowered `|e|²` by less than 0.1 %.
//!
//! **Limits.** Clamping alone wastes steps: a joint pinned at a limit keeps asking to go
//! further, its share of the step is cut off, and the rest of the chain does not make up
//! for it. So a joint at a limit whose step points out of the range is *frozen* for that
//! step (its column of `J` is dropped) and the step is solved again for the other joints,
//! until no frozen joint is left pushing outwards; a frozen joint is free again on the next
//! step, as soon as the step would move it back inside. When an attempt fails anyway (the
//! target is out of reach from this side of the limits), up to `restarts` further
//! attempts start from configurations drawn uniformly within the limits (±π for
//! continuous joints) by a generator seeded with `seed`; the first to succeed is returned,
//! otherwise the attempt that came closest (least `|e|²`).
//!
//! **Paths.** [`SerialChain::solve_path`] solves targets in order. The first is started
//! from the given seed; each later one from the solution of the last target that was
//! solved successfully (the seed while none was): consecutive targets close in space give
//! configurations close in joint space, and a target out of reach does not drag the next
//! ones after its failed attempt.

use crate::error::{Error, Result};
use crate::se3::{self, Quat, Transform};

/// The largest change of a joint in one step, in radians (or metres, prismatic).
pub const MAX_STEP: f64 = 0.5;
/// The adaptive damping's floor, as a factor of the configured damping.
const MIN_DAMPING_FACTOR: f64 = 1e-3;
/// The adaptive damping's ceiling, as a factor of the configured damping: beyond it the
/// attempt has stalled.
const MAX_DAMPING_FACTOR: f64 = 1e6;

/// What a joint does.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointKind {
    /// A rotation about the axis within limits.
    Revolute,
    /// A rotation about the axis without limits.
    Continuous,
    /// A translation along the axis within limits.
    Prismatic,
    /// No motion: a constant transform.
    Fixed,
}

impl std::str::FromStr for JointKind {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "revolute" => Ok(Self::Revolute),
            "continuous" => Ok(Self::Continuous),
            "prismatic" => Ok(Self::Prismatic),
            "fixed" => Ok(Self::Fixed),
            other => Err(Error::InvalidArgument(format!(
                "joint type must be 'revolute', 'continuous', 'prismatic' or 'fixed', got '{other}'"
            ))),
        }
    }
}

/// One joint of a chain, as URDF describes it.
#[derive(Debug, Clone, PartialEq)]
pub struct Joint {
    /// The joint's name.
    pub name: String,
    /// What it does.
    pub kind: JointKind,
    /// The child frame in the parent frame at zero displacement.
    pub origin: Transform,
    /// The axis in the joint (child) frame; any non-zero length, normalised here.
    /// Ignored for fixed joints.
    pub axis: [f64; 3],
    /// Lower limit (rad or m); ignored for fixed and continuous joints.
    pub lower: f64,
    /// Upper limit (rad or m); ignored for fixed and continuous joints.
    pub upper: f64,
}

/// The quaternion `[x, y, z, w]` of URDF's `rpy`: roll about x, then pitch about y, then
/// yaw about z, all about the fixed parent axes (`R = R_z(yaw) R_y(pitch) R_x(roll)`).
pub fn rpy_quat(rpy: &[f64; 3]) -> Quat {
    let (sr, cr) = (rpy[0] / 2.0).sin_cos();
    let (sp, cp) = (rpy[1] / 2.0).sin_cos();
    let (sy, cy) = (rpy[2] / 2.0).sin_cos();
    se3::qmul(
        &se3::qmul(&[0.0, 0.0, sy, cy], &[0.0, sp, 0.0, cp]),
        &[sr, 0.0, 0.0, cr],
    )
}

/// The rotation vector of the unit quaternion `q` (angle times unit axis), for the
/// shorter of `q` and `−q`.
pub fn rotation_vector(q: &Quat) -> [f64; 3] {
    let (v, w) = if q[3] < 0.0 {
        ([-q[0], -q[1], -q[2]], -q[3])
    } else {
        ([q[0], q[1], q[2]], q[3])
    };
    let s = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    // angle = 2 atan2(s, w); for tiny s the factor angle / s tends to 2 / w.
    let k = if s < 1e-12 {
        2.0 / w
    } else {
        2.0 * s.atan2(w) / s
    };
    [v[0] * k, v[1] * k, v[2] * k]
}

/// The angle (rad, in `[0, π]`) of the rotation between the unit quaternions `a` and `b`.
pub fn angle_between(a: &Quat, b: &Quat) -> f64 {
    let r = rotation_vector(&se3::qmul(a, &se3::conj(b)));
    (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).sqrt()
}

/// A movable joint with the constant transform before it.
#[derive(Debug, Clone, PartialEq)]
struct Segment {
    /// Constant transform from the previous joint's moved frame (or the base) to this
    /// joint's frame: the fixed joints in between composed with this joint's origin.
    before: Transform,
    /// Unit axis in the joint frame.
    axis: [f64; 3],
    prismatic: bool,
    lower: f64,
    upper: f64,
}

impl Segment {
    /// The joint's motion at `q`.
    fn motion(&self, q: f64) -> Transform {
        if self.prismatic {
            Transform {
                t: [self.axis[0] * q, self.axis[1] * q, self.axis[2] * q],
                q: [0.0, 0.0, 0.0, 1.0],
            }
        } else {
            let (s, c) = (q / 2.0).sin_cos();
            Transform {
                t: [0.0; 3],
                q: [self.axis[0] * s, self.axis[1] * s, self.axis[2] * s, c],
            }
        }
    }
}

/// A serial chain of joints from a base frame to a tool frame.
#[derive(Debug, Clone, PartialEq)]
pub struct SerialChain {
    segments: Vec<Segment>,
    /// Fixed joints after the last movable one, then the tool offset.
    tail: Transform,
    names: Vec<String>,
}

/// A target of inverse kinematics: a position and, optionally, an orientation, of the
/// tool frame in the base frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Target {
    /// Position (m).
    pub position: [f64; 3],
    /// Orientation `[x, y, z, w]` (normalised by the solver), or `None` for
    /// position only.
    pub orientation: Option<Quat>,
}

/// Settings of inverse kinematics (see the module documentation).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkConfig {
    /// Largest position error of a solution (m), `> 0`.
    pub tolerance: f64,
    /// Largest orientation error of a solution (rad), `> 0`; unused without an
    /// orientation target.
    pub orientation_tolerance: f64,
    /// Metres per radian of orientation error in the task vector, `> 0`.
    pub orientation_weight: f64,
    /// The damping `λ` of the least-squares step (m), `> 0`.
    pub damping: f64,
    /// Steps per attempt.
    pub max_iter: usize,
    /// Attempts from random configurations after the seeded one fails.
    pub restarts: usize,
    /// Seed of the random restarts.
    pub seed: u64,
}

impl Default for IkConfig {
    fn default() -> Self {
        Self {
            tolerance: 1e-4,
            orientation_tolerance: 1e-3,
            orientation_weight: 0.5,
            damping: 1e-2,
            max_iter: 100,
            restarts: 10,
            seed: 0,
        }
    }
}

impl IkConfig {
    /// Checks the ranges of the settings.
    pub fn check(&self) -> Result<()> {
        for (name, value) in [
            ("tolerance", self.tolerance),
            ("orientation_tolerance", self.orientation_tolerance),
            ("orientation_weight", self.orientation_weight),
            ("damping", self.damping),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(Error::InvalidArgument(format!(
                    "{name} must be finite and > 0, got {value}"
                )));
            }
        }
        Ok(())
    }
}

/// The outcome of inverse kinematics for one target.
#[derive(Debug, Clone, PartialEq)]
pub struct IkSolution {
    /// The configuration (dof values), within the limits.
    pub q: Vec<f64>,
    /// Whether it meets the tolerances.
    pub success: bool,
    /// Its position error (m).
    pub position_error: f64,
    /// Its orientation error (rad); 0 without an orientation target.
    pub orientation_error: f64,
    /// Steps taken over all attempts.
    pub iterations: usize,
}

/// Scratch space of the solver, sized for one chain.
#[derive(Debug, Clone)]
struct Workspace {
    /// 6 × dof, row-major.
    jac: Vec<f64>,
    axes: Vec<[f64; 3]>,
    points: Vec<[f64; 3]>,
    free: Vec<bool>,
    dq: Vec<f64>,
    trial: Vec<f64>,
}

impl Workspace {
    fn new(dof: usize) -> Self {
        Self {
            jac: vec![0.0; 6 * dof],
            axes: vec![[0.0; 3]; dof],
            points: vec![[0.0; 3]; dof],
            free: vec![true; dof],
            dq: vec![0.0; dof],
            trial: vec![0.0; dof],
        }
    }
}

/// splitmix64: a small, good-enough generator for restart configurations.
#[derive(Debug, Clone)]
struct Rng(u64);

impl Rng {
    fn next_f64(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64
    }
}

fn finite3(v: &[f64; 3]) -> bool {
    v.iter().all(|x| x.is_finite())
}

fn norm3(v: &[f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

fn cross(a: &[f64; 3], b: &[f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// The (weighted) task error of `pose` against `target`: the vector (3 or 6 values),
/// the position error and the orientation error.
fn task_error(pose: &Transform, target: &Target, weight: f64) -> ([f64; 6], f64, f64) {
    let ep = [
        target.position[0] - pose.t[0],
        target.position[1] - pose.t[1],
        target.position[2] - pose.t[2],
    ];
    let mut e = [ep[0], ep[1], ep[2], 0.0, 0.0, 0.0];
    let mut angle = 0.0;
    if let Some(qt) = &target.orientation {
        let eo = rotation_vector(&se3::qmul(qt, &se3::conj(&pose.q)));
        angle = norm3(&eo);
        e[3] = weight * eo[0];
        e[4] = weight * eo[1];
        e[5] = weight * eo[2];
    }
    (e, norm3(&ep), angle)
}

/// Solves `A x = b` in place for the symmetric positive definite `m × m` matrix `A`
/// (row-major in `a`) by Cholesky; false if `A` is not positive definite.
fn cholesky_solve(a: &mut [f64; 36], b: &mut [f64; 6], m: usize) -> bool {
    for j in 0..m {
        let mut d = a[j * 6 + j];
        for k in 0..j {
            d -= a[j * 6 + k] * a[j * 6 + k];
        }
        if d.is_nan() || d <= 0.0 {
            return false;
        }
        let d = d.sqrt();
        a[j * 6 + j] = d;
        for i in j + 1..m {
            let mut s = a[i * 6 + j];
            for k in 0..j {
                s -= a[i * 6 + k] * a[j * 6 + k];
            }
            a[i * 6 + j] = s / d;
        }
    }
    for i in 0..m {
        let mut s = b[i];
        for k in 0..i {
            s -= a[i * 6 + k] * b[k];
        }
        b[i] = s / a[i * 6 + i];
    }
    for i in (0..m).rev() {
        let mut s = b[i];
        for k in i + 1..m {
            s -= a[k * 6 + i] * b[k];
        }
        b[i] = s / a[i * 6 + i];
    }
    true
}

impl SerialChain {
    /// A chain of `joints` (base to tip, movable and fixed) followed by the constant tool
    /// offset `tool`. Errors: a non-finite origin, axis or tool; a zero axis on a movable
    /// joint; non-finite limits or `lower > upper` on a revolute or prismatic joint.
    pub fn new(joints: &[Joint], tool: Transform) -> Result<Self> {
        let bad =
            |name: &str, what: String| Error::InvalidArgument(format!("joint '{name}': {what}"));
        let unit = |q: &Quat, what: &str| -> Result<Quat> {
            let n = se3::norm(q);
            if !(q.iter().all(|x| x.is_finite()) && n > 1e-9) {
                return Err(Error::InvalidArgument(format!(
                    "{what}: the rotation must be a finite non-zero quaternion, got {q:?}"
                )));
            }
            Ok(se3::normalize(q))
        };
        let mut segments = Vec::new();
        let mut names = Vec::new();
        let mut pending = Transform::IDENTITY;
        for j in joints {
            if !finite3(&j.origin.t) {
                return Err(bad(&j.name, format!("non-finite origin {:?}", j.origin.t)));
            }
            let origin = Transform {
                t: j.origin.t,
                q: unit(&j.origin.q, &format!("joint '{}'", j.name))?,
            };
            pending = pending.compose(&origin);
            if j.kind == JointKind::Fixed {
                continue;
            }
            let n = norm3(&j.axis);
            if !(finite3(&j.axis) && n > 1e-9) {
                return Err(bad(
                    &j.name,
                    format!("the axis must be non-zero, got {:?}", j.axis),
                ));
            }
            let (lower, upper) = if j.kind == JointKind::Continuous {
                (f64::NEG_INFINITY, f64::INFINITY)
            } else {
                if !(j.lower.is_finite() && j.upper.is_finite() && j.lower <= j.upper) {
                    return Err(bad(
                        &j.name,
                        format!(
                            "limits must be finite with lower <= upper, got [{}, {}]",
                            j.lower, j.upper
                        ),
                    ));
                }
                (j.lower, j.upper)
            };
            segments.push(Segment {
                before: pending,
                axis: [j.axis[0] / n, j.axis[1] / n, j.axis[2] / n],
                prismatic: j.kind == JointKind::Prismatic,
                lower,
                upper,
            });
            names.push(j.name.clone());
            pending = Transform::IDENTITY;
        }
        if !finite3(&tool.t) {
            return Err(Error::InvalidArgument(format!(
                "tool offset: non-finite translation {:?}",
                tool.t
            )));
        }
        let tool = Transform {
            t: tool.t,
            q: unit(&tool.q, "tool offset")?,
        };
        Ok(Self {
            segments,
            tail: pending.compose(&tool),
            names,
        })
    }

    /// The number of movable joints.
    pub fn dof(&self) -> usize {
        self.segments.len()
    }

    /// The names of the movable joints, base to tip.
    pub fn joint_names(&self) -> &[String] {
        &self.names
    }

    /// Lower limits of the movable joints (−∞ for continuous ones).
    pub fn lower(&self) -> Vec<f64> {
        self.segments.iter().map(|s| s.lower).collect()
    }

    /// Upper limits of the movable joints (+∞ for continuous ones).
    pub fn upper(&self) -> Vec<f64> {
        self.segments.iter().map(|s| s.upper).collect()
    }

    fn check_q(&self, q: &[f64], what: &str) -> Result<()> {
        if q.len() != self.dof() {
            return Err(Error::InvalidArgument(format!(
                "{what}: {} values for a chain of {} joints",
                q.len(),
                self.dof()
            )));
        }
        if let Some(i) = q.iter().position(|v| !v.is_finite()) {
            return Err(Error::InvalidArgument(format!(
                "{what}: non-finite value {} for joint '{}'",
                q[i], self.names[i]
            )));
        }
        Ok(())
    }

    /// The tool pose at `q` (dof values).
    pub fn fk(&self, q: &[f64]) -> Result<Transform> {
        self.check_q(q, "joints")?;
        Ok(self.pose(q))
    }

    /// The geometric Jacobian at `q`, 6 × dof row-major, and the tool pose.
    pub fn jacobian(&self, q: &[f64]) -> Result<(Vec<f64>, Transform)> {
        self.check_q(q, "joints")?;
        let mut ws = Workspace::new(self.dof());
        let pose = self.fill_jacobian(q, &mut ws, 1.0);
        Ok((ws.jac, pose))
    }

    fn pose(&self, q: &[f64]) -> Transform {
        let mut t = Transform::IDENTITY;
        for (s, &v) in self.segments.iter().zip(q) {
            t = t.compose(&s.before).compose(&s.motion(v));
        }
        t.compose(&self.tail)
    }

    /// Fills `ws.jac` with the Jacobian (angular rows times `w`) and returns the pose.
    fn fill_jacobian(&self, q: &[f64], ws: &mut Workspace, w: f64) -> Transform {
        let n = self.dof();
        let mut t = Transform::IDENTITY;
        for (i, (s, &v)) in self.segments.iter().zip(q).enumerate() {
            t = t.compose(&s.before);
            ws.axes[i] = se3::rotate(&t.q, &s.axis);
            ws.points[i] = t.t;
            t = t.compose(&s.motion(v));
        }
        let tool = t.compose(&self.tail);
        for (i, s) in self.segments.iter().enumerate() {
            let z = ws.axes[i];
            let (lin, ang) = if s.prismatic {
                (z, [0.0; 3])
            } else {
                let p = ws.points[i];
                let r = [tool.t[0] - p[0], tool.t[1] - p[1], tool.t[2] - p[2]];
                (cross(&z, &r), [w * z[0], w * z[1], w * z[2]])
            };
            for k in 0..3 {
                ws.jac[k * n + i] = lin[k];
                ws.jac[(k + 3) * n + i] = ang[k];
            }
        }
        tool
    }

    /// `q` clamped into the limits.
    fn clamp_into(&self, q: &mut [f64]) {
        for (v, s) in q.iter_mut().zip(&self.segments) {
            *v = v.clamp(s.lower, s.upper);
        }
    }

    /// The damped least-squares step for the task error `e` (first `m` rows of the
    /// Jacobian in `ws.jac`), over the joints in `ws.free`, into `ws.dq`.
    fn dls_step(&self, ws: &mut Workspace, e: &[f64; 6], m: usize, lambda: f64) {
        let n = self.dof();
        let mut a = [0.0; 36];
        for r in 0..m {
            for c in 0..=r {
                let mut s = 0.0;
                for i in 0..n {
                    if ws.free[i] {
                        s += ws.jac[r * n + i] * ws.jac[c * n + i];
                    }
                }
                a[r * 6 + c] = s;
                a[c * 6 + r] = s;
            }
            a[r * 6 + r] += lambda * lambda;
        }
        let mut y = *e;
        if !cholesky_solve(&mut a, &mut y, m) {
            ws.dq.fill(0.0);
            return;
        }
        for i in 0..n {
            ws.dq[i] = if ws.free[i] {
                (0..m).map(|r| ws.jac[r * n + i] * y[r]).sum()
            } else {
                0.0
            };
        }
    }

    /// One attempt from `q` (within the limits), in place; returns
    /// `(success, |e|², position error, orientation error, steps)`.
    fn attempt(
        &self,
        q: &mut [f64],
        target: &Target,
        cfg: &IkConfig,
        ws: &mut Workspace,
    ) -> (bool, f64, f64, f64, usize) {
        let n = self.dof();
        let m = if target.orientation.is_some() { 6 } else { 3 };
        let w = cfg.orientation_weight;
        let done = |pe: f64, oe: f64| {
            pe <= cfg.tolerance && (target.orientation.is_none() || oe <= cfg.orientation_tolerance)
        };
        let pose = self.fill_jacobian(q, ws, w);
        let (mut e, mut pe, mut oe) = task_error(&pose, target, w);
        let mut f: f64 = e[..m].iter().map(|x| x * x).sum();
        let mut mu = 1.0_f64;
        let mut slow = 0;
        let mut fresh = true; // ws.jac belongs to the current q
        for step in 0..cfg.max_iter {
            if done(pe, oe) {
                return (true, f, pe, oe, step);
            }
            if !fresh {
                self.fill_jacobian(q, ws, w);
                fresh = true;
            }
            // Freeze the joints at a limit that the step would push further out.
            ws.free.fill(true);
            for _ in 0..=n {
                self.dls_step(ws, &e, m, cfg.damping * mu);
                let mut changed = false;
                for (i, s) in self.segments.iter().enumerate() {
                    let dq = ws.dq[i];
                    if ws.free[i]
                        && ((q[i] <= s.lower && dq < 0.0) || (q[i] >= s.upper && dq > 0.0))
                    {
                        ws.free[i] = false;
                        changed = true;
                    }
                }
                if !changed {
                    break;
                }
            }
            let largest = ws.dq.iter().fold(0.0_f64, |acc, d| acc.max(d.abs()));
            let scale = if largest > MAX_STEP {
                MAX_STEP / largest
            } else {
                1.0
            };
            let mut trial = std::mem::take(&mut ws.trial);
            for ((t, &v), &d) in trial.iter_mut().zip(q.iter()).zip(&ws.dq) {
                *t = v + scale * d;
            }
            self.clamp_into(&mut trial);
            let pose = self.pose(&trial);
            let (e_new, pe_new, oe_new) = task_error(&pose, target, w);
            let f_new: f64 = e_new[..m].iter().map(|x| x * x).sum();
            if f_new < f {
                slow = if f_new > f * (1.0 - 1e-3) {
                    slow + 1
                } else {
                    0
                };
                q.copy_from_slice(&trial);
                (e, pe, oe, f) = (e_new, pe_new, oe_new, f_new);
                fresh = false;
                mu = (mu / 3.0).max(MIN_DAMPING_FACTOR);
                if slow >= 10 && !done(pe, oe) {
                    ws.trial = trial;
                    return (false, f, pe, oe, step + 1);
                }
            } else {
                mu *= 4.0;
                if mu > MAX_DAMPING_FACTOR {
                    ws.trial = trial;
                    return (false, f, pe, oe, step + 1);
                }
            }
            ws.trial = trial;
        }
        (done(pe, oe), f, pe, oe, cfg.max_iter)
    }

    fn check_target(&self, target: &Target) -> Result<Target> {
        if !finite3(&target.position) {
            return Err(Error::InvalidArgument(format!(
                "target position must be finite, got {:?}",
                target.position
            )));
        }
        let orientation = match target.orientation {
            None => None,
            Some(q) => {
                let n = se3::norm(&q);
                if !(q.iter().all(|x| x.is_finite()) && n > 1e-9) {
                    return Err(Error::InvalidArgument(format!(
                        "target orientation must be a finite non-zero quaternion, got {q:?}"
                    )));
                }
                Some(se3::normalize(&q))
            }
        };
        Ok(Target {
            position: target.position,
            orientation,
        })
    }

    fn solve_checked(
        &self,
        target: &Target,
        seed: &[f64],
        cfg: &IkConfig,
        rng_seed: u64,
        ws: &mut Workspace,
    ) -> IkSolution {
        let mut rng = Rng(rng_seed);
        let mut q = seed.to_vec();
        self.clamp_into(&mut q);
        let mut best: Option<IkSolution> = None;
        let mut best_f = f64::INFINITY;
        let mut iterations = 0;
        for attempt in 0..=cfg.restarts {
            if attempt > 0 {
                for (v, s) in q.iter_mut().zip(&self.segments) {
                    let u = rng.next_f64();
                    let (lo, hi) = if s.lower.is_finite() {
                        (s.lower, s.upper)
                    } else {
                        (-std::f64::consts::PI, std::f64::consts::PI)
                    };
                    *v = lo + u * (hi - lo);
                }
            }
            let (ok, f, pe, oe, steps) = self.attempt(&mut q, target, cfg, ws);
            iterations += steps;
            if ok || f < best_f {
                best_f = f;
                best = Some(IkSolution {
                    q: q.clone(),
                    success: ok,
                    position_error: pe,
                    orientation_error: oe,
                    iterations: 0,
                });
            }
            if ok {
                break;
            }
        }
        let mut best = best.unwrap_or_else(|| IkSolution {
            q: q.clone(),
            success: false,
            position_error: f64::INFINITY,
            orientation_error: f64::INFINITY,
            iterations: 0,
        });
        best.iterations = iterations;
        best
    }

    /// Inverse kinematics for one target from `seed` (dof values, clamped into the
    /// limits). Errors: a seed of the wrong length or with non-finite values, a
    /// non-finite target, a zero orientation, settings out of range.
    pub fn solve(&self, target: &Target, seed: &[f64], cfg: &IkConfig) -> Result<IkSolution> {
        cfg.check()?;
        self.check_q(seed, "seed")?;
        let target = self.check_target(target)?;
        let mut ws = Workspace::new(self.dof());
        Ok(self.solve_checked(&target, seed, cfg, cfg.seed, &mut ws))
    }

    /// Inverse kinematics for `targets` in order, warm-started as the module
    /// documentation says; one solution per target.
    pub fn solve_path(
        &self,
        targets: &[Target],
        seed: &[f64],
        cfg: &IkConfig,
    ) -> Result<Vec<IkSolution>> {
        cfg.check()?;
        self.check_q(seed, "seed")?;
        let targets = targets
            .iter()
            .enumerate()
            .map(|(k, t)| {
                self.check_target(t).map_err(|e| match e {
                    Error::InvalidArgument(m) => Error::InvalidArgument(format!("point {k}: {m}")),
                    other => other,
                })
            })
            .collect::<Result<Vec<_>>>()?;
        let mut ws = Workspace::new(self.dof());
        let mut warm = seed.to_vec();
        let mut out = Vec::with_capacity(targets.len());
        for (k, target) in targets.iter().enumerate() {
            let rng_seed = cfg
                .seed
                .wrapping_add((k as u64).wrapping_mul(0xD1B5_4A32_D192_ED03));
            let sol = self.solve_checked(target, &warm, cfg, rng_seed, &mut ws);
            if sol.success {
                warm.copy_from_slice(&sol.q);
            }
            out.push(sol);
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::{FRAC_PI_2, PI};

    fn joint(name: &str, kind: JointKind, xyz: [f64; 3], rpy: [f64; 3], axis: [f64; 3]) -> Joint {
        Joint {
            name: name.into(),
            kind,
            origin: Transform {
                t: xyz,
                q: rpy_quat(&rpy),
            },
            axis,
            lower: -PI,
            upper: PI,
        }
    }

    fn limited(mut j: Joint, lower: f64, upper: f64) -> Joint {
        j.lower = lower;
        j.upper = upper;
        j
    }

    /// Two links of 1.0 and 0.5 m in the xy plane, both joints about z, the tool at the
    /// end of the second link.
    fn planar() -> SerialChain {
        let z = [0.0, 0.0, 1.0];
        let joints = [
            joint("j1", JointKind::Revolute, [0.0; 3], [0.0; 3], z),
            joint("j2", JointKind::Revolute, [1.0, 0.0, 0.0], [0.0; 3], z),
            joint("tip", JointKind::Fixed, [0.5, 0.0, 0.0], [0.0; 3], [0.0; 3]),
        ];
        SerialChain::new(&joints, Transform::IDENTITY).unwrap()
    }

    /// The Franka Panda from panda_link0 to panda_hand (pybullet_data's panda.urdf).
    #[allow(clippy::approx_constant)] // −3.1416 is the URDF's limit of joint 4, not −π
    fn panda() -> SerialChain {
        let z = [0.0, 0.0, 1.0];
        let h = FRAC_PI_2;
        let r = JointKind::Revolute;
        let joints = [
            limited(
                joint("j1", r, [0.0, 0.0, 0.333], [0.0; 3], z),
                -2.9671,
                2.9671,
            ),
            limited(joint("j2", r, [0.0; 3], [-h, 0.0, 0.0], z), -1.8326, 1.8326),
            limited(
                joint("j3", r, [0.0, -0.316, 0.0], [h, 0.0, 0.0], z),
                -2.9671,
                2.9671,
            ),
            limited(
                joint("j4", r, [0.0825, 0.0, 0.0], [h, 0.0, 0.0], z),
                -3.1416,
                0.0,
            ),
            limited(
                joint("j5", r, [-0.0825, 0.384, 0.0], [-h, 0.0, 0.0], z),
                -2.9671,
                2.9671,
            ),
            limited(joint("j6", r, [0.0; 3], [h, 0.0, 0.0], z), -0.0873, 3.8223),
            limited(
                joint("j7", r, [0.088, 0.0, 0.0], [h, 0.0, 0.0], z),
                -2.9671,
                2.9671,
            ),
            joint("j8", JointKind::Fixed, [0.0, 0.0, 0.107], [0.0; 3], z),
            joint("hand", JointKind::Fixed, [0.0; 3], [0.0, 0.0, -PI / 4.0], z),
        ];
        SerialChain::new(&joints, Transform::IDENTITY).unwrap()
    }

    /// A chain with every kind of joint, axes off the coordinate axes, and a tool offset.
    fn mixed() -> SerialChain {
        let joints = [
            limited(
                joint(
                    "slide",
                    JointKind::Prismatic,
                    [0.1, 0.0, 0.2],
                    [0.1, 0.2, 0.3],
                    [0.0, 0.3, 1.0],
                ),
                -0.2,
                0.4,
            ),
            joint(
                "spin",
                JointKind::Continuous,
                [0.0, 0.05, 0.3],
                [0.0, -0.4, 0.0],
                [1.0, 0.0, 1.0],
            ),
            joint(
                "fix",
                JointKind::Fixed,
                [0.2, 0.0, 0.0],
                [0.3, 0.0, 0.7],
                [0.0; 3],
            ),
            joint(
                "bend",
                JointKind::Revolute,
                [0.0, 0.0, 0.25],
                [-0.6, 0.2, 0.0],
                [0.0, 1.0, 0.2],
            ),
            joint(
                "twist",
                JointKind::Revolute,
                [0.3, 0.0, 0.0],
                [0.0, 0.0, 1.1],
                [1.0, -0.5, 0.0],
            ),
        ];
        let tool = Transform {
            t: [0.05, -0.02, 0.1],
            q: rpy_quat(&[0.2, 0.0, -0.3]),
        };
        SerialChain::new(&joints, tool).unwrap()
    }

    fn random_q(chain: &SerialChain, rng: &mut Rng, margin: f64) -> Vec<f64> {
        chain
            .segments
            .iter()
            .map(|s| {
                let (lo, hi) = if s.lower.is_finite() {
                    (s.lower + margin, s.upper - margin)
                } else {
                    (-PI, PI)
                };
                lo + rng.next_f64() * (hi - lo)
            })
            .collect()
    }

    fn close(a: &[f64], b: &[f64], tol: f64) -> bool {
        a.iter().zip(b).all(|(x, y)| (x - y).abs() <= tol)
    }

    #[test]
    fn rpy_is_yaw_pitch_roll_about_fixed_axes() {
        // roll π/2 about x, then yaw π/2 about z: x → x → y; y → z → z; z → −y → x.
        let q = rpy_quat(&[FRAC_PI_2, 0.0, FRAC_PI_2]);
        assert!(close(
            &se3::rotate(&q, &[1.0, 0.0, 0.0]),
            &[0.0, 1.0, 0.0],
            1e-15
        ));
        assert!(close(
            &se3::rotate(&q, &[0.0, 1.0, 0.0]),
            &[0.0, 0.0, 1.0],
            1e-15
        ));
        assert!(close(
            &se3::rotate(&q, &[0.0, 0.0, 1.0]),
            &[1.0, 0.0, 0.0],
            1e-15
        ));
        // pitch alone turns z towards x.
        let p = rpy_quat(&[0.0, FRAC_PI_2, 0.0]);
        assert!(close(
            &se3::rotate(&p, &[0.0, 0.0, 1.0]),
            &[1.0, 0.0, 0.0],
            1e-15
        ));
    }

    #[test]
    fn rotation_vector_of_a_known_rotation() {
        let a = 0.7_f64;
        let q = [0.0, (a / 2.0).sin(), 0.0, (a / 2.0).cos()];
        assert!(close(&rotation_vector(&q), &[0.0, a, 0.0], 1e-15));
        let neg = [-q[0], -q[1], -q[2], -q[3]];
        assert!(close(&rotation_vector(&neg), &[0.0, a, 0.0], 1e-15));
        assert!(close(
            &rotation_vector(&[0.0, 0.0, 0.0, 1.0]),
            &[0.0; 3],
            0.0
        ));
        assert!((angle_between(&q, &[0.0, 0.0, 0.0, 1.0]) - a).abs() < 1e-15);
    }

    #[test]
    fn planar_fk_by_hand() {
        let c = planar();
        assert_eq!(c.dof(), 2);
        // q = (0, 0): stretched along x.
        let p = c.fk(&[0.0, 0.0]).unwrap();
        assert!(close(&p.t, &[1.5, 0.0, 0.0], 1e-15));
        // q = (90°, −90°): first link along y, second back along x: (0.5, 1.0), facing x.
        let p = c.fk(&[FRAC_PI_2, -FRAC_PI_2]).unwrap();
        assert!(close(&p.t, &[0.5, 1.0, 0.0], 1e-15));
        assert!(close(&p.q, &[0.0, 0.0, 0.0, 1.0], 1e-15));
        // q = (30°, 60°): (cos 30° + 0.5 cos 90°, sin 30° + 0.5 sin 90°) = (0.866…, 1.0),
        // turned 90° about z.
        let p = c.fk(&[PI / 6.0, PI / 3.0]).unwrap();
        assert!(close(&p.t, &[3f64.sqrt() / 2.0, 1.0, 0.0], 1e-15));
        assert!(close(
            &p.q,
            &[0.0, 0.0, (PI / 4.0).sin(), (PI / 4.0).cos()],
            1e-15
        ));
    }

    #[test]
    fn planar_jacobian_by_hand() {
        let c = planar();
        let (q1, q2) = (0.3_f64, 0.9_f64);
        let (jac, _) = c.jacobian(&[q1, q2]).unwrap();
        // x = cos q1 + 0.5 cos(q1 + q2), y = sin q1 + 0.5 sin(q1 + q2).
        let s1 = q1.sin();
        let c1 = q1.cos();
        let s12 = (q1 + q2).sin();
        let c12 = (q1 + q2).cos();
        let want = [
            -s1 - 0.5 * s12,
            -0.5 * s12,
            c1 + 0.5 * c12,
            0.5 * c12,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            1.0,
            1.0,
        ];
        assert!(close(&jac, &want, 1e-15), "{jac:?}");
    }

    #[test]
    fn planar_ik_by_hand() {
        // (x, y) = (1, 0.5): r² = 1.25 = 1 + 0.25 + cos q2, so q2 = ±acos(0); from
        // q1 + atan2(0.5 sin q2, 1 + 0.5 cos q2) = atan2(0.5, 1): elbow down (q2 = −90°)
        // gives q1 = atan2(0.5, 1) + atan2(0.5, 1) = 2 atan(0.5).
        let c = planar();
        let target = Target {
            position: [1.0, 0.5, 0.0],
            orientation: None,
        };
        let cfg = IkConfig {
            tolerance: 1e-10,
            restarts: 0,
            ..IkConfig::default()
        };
        let s = c.solve(&target, &[0.5, -1.0], &cfg).unwrap();
        assert!(s.success, "{s:?}");
        assert!(
            close(&s.q, &[2.0 * 0.5f64.atan(), -FRAC_PI_2], 1e-9),
            "{:?}",
            s.q
        );
        // Elbow up from a seed on that side: q2 = +90°, q1 = atan2(0.5, 1) − atan2(0.5, 1).
        let s = c.solve(&target, &[-0.2, 1.0], &cfg).unwrap();
        assert!(s.success);
        assert!(close(&s.q, &[0.0, FRAC_PI_2], 1e-9), "{:?}", s.q);
        // Full pose: the tool at (1, 0.5) turned by q1 + q2 = 90° about z is elbow up
        // only, even from an elbow-down seed.
        let target = Target {
            position: [1.0, 0.5, 0.0],
            orientation: Some([0.0, 0.0, (PI / 4.0).sin(), (PI / 4.0).cos()]),
        };
        let s = c.solve(&target, &[0.5, -1.0], &cfg).unwrap();
        assert!(s.success, "{s:?}");
        assert!(close(&s.q, &[0.0, FRAC_PI_2], 1e-9), "{:?}", s.q);
        // Out of reach (2 m away): fails, stretched towards it, within limits.
        let far = Target {
            position: [0.0, 2.0, 0.0],
            orientation: None,
        };
        let s = c.solve(&far, &[0.1, 0.1], &cfg).unwrap();
        assert!(!s.success);
        assert!((s.position_error - 0.5).abs() < 1e-6, "{s:?}");
        assert!(close(&s.q, &[FRAC_PI_2, 0.0], 1e-3), "{:?}", s.q);
    }

    #[test]
    fn planar_ik_respects_and_escapes_limits() {
        // The elbow may only bend one way (q2 ≥ 0.2): a seed on the other side must end
        // up elbow up, within the limits, by leaving the limit rather than sticking to it.
        let z = [0.0, 0.0, 1.0];
        let joints = [
            joint("j1", JointKind::Revolute, [0.0; 3], [0.0; 3], z),
            limited(
                joint("j2", JointKind::Revolute, [1.0, 0.0, 0.0], [0.0; 3], z),
                0.2,
                2.5,
            ),
            joint("tip", JointKind::Fixed, [0.5, 0.0, 0.0], [0.0; 3], [0.0; 3]),
        ];
        let c = SerialChain::new(&joints, Transform::IDENTITY).unwrap();
        let target = Target {
            position: [1.0, 0.5, 0.0],
            orientation: None,
        };
        let cfg = IkConfig {
            tolerance: 1e-10,
            restarts: 0,
            ..IkConfig::default()
        };
        let s = c.solve(&target, &[0.5, -1.0], &cfg).unwrap();
        assert!(s.success, "{s:?}");
        assert!(close(&s.q, &[0.0, FRAC_PI_2], 1e-9), "{:?}", s.q);
        // A target that needs q2 < 0.2 (almost stretched): the best within the limits.
        let near = c.fk(&[0.0, 0.05]).unwrap();
        let s = c
            .solve(
                &Target {
                    position: near.t,
                    orientation: None,
                },
                &[0.0, 1.0],
                &cfg,
            )
            .unwrap();
        assert!(!s.success);
        assert!(s.q[1] >= 0.2 && s.q[1] <= 2.5);
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let mut rng = Rng(7);
        for chain in [panda(), mixed(), planar()] {
            for _ in 0..20 {
                let q = random_q(&chain, &mut rng, 0.0);
                let (jac, pose) = chain.jacobian(&q).unwrap();
                let n = chain.dof();
                let h = 1e-6;
                for i in 0..n {
                    let mut qp = q.clone();
                    let mut qm = q.clone();
                    qp[i] += h;
                    qm[i] -= h;
                    let (a, b) = (chain.fk(&qp).unwrap(), chain.fk(&qm).unwrap());
                    for k in 0..3 {
                        let fd = (a.t[k] - b.t[k]) / (2.0 * h);
                        assert!((jac[k * n + i] - fd).abs() < 1e-8, "v{k} joint {i}");
                    }
                    // Angular velocity: the rotation vector of R(q + h) R(q − h)ᵀ over 2h.
                    let w = rotation_vector(&se3::qmul(&a.q, &se3::conj(&b.q)));
                    for k in 0..3 {
                        let fd = w[k] / (2.0 * h);
                        assert!((jac[(k + 3) * n + i] - fd).abs() < 1e-8, "w{k} joint {i}");
                    }
                }
                assert_eq!(pose, chain.fk(&q).unwrap());
            }
        }
    }

    #[test]
    fn panda_fk_at_zero() {
        // All joints at 0: link1..link7 stack to (0.088, 0, 0.333 + 0.316 + 0.384 − 0.107),
        // with the hand pointing down (z → −z) and turned −45° about its own z.
        let p = panda().fk(&[0.0; 7]).unwrap();
        assert!(close(&p.t, &[0.088, 0.0, 0.926], 1e-12), "{:?}", p.t);
        assert!(close(
            &se3::rotate(&p.q, &[0.0, 0.0, 1.0]),
            &[0.0, 0.0, -1.0],
            1e-12
        ));
    }

    fn round_trips(chain: &SerialChain, with_orientation: bool, seed: u64) {
        let mut rng = Rng(seed);
        let cfg = IkConfig {
            tolerance: 1e-6,
            orientation_tolerance: 1e-6,
            restarts: 0,
            ..IkConfig::default()
        };
        let mut failures = 0;
        for _ in 0..200 {
            let q = random_q(chain, &mut rng, 0.1);
            let pose = chain.fk(&q).unwrap();
            let near: Vec<f64> = q.iter().map(|v| v + 0.2 * (rng.next_f64() - 0.5)).collect();
            let target = Target {
                position: pose.t,
                orientation: with_orientation.then_some(pose.q),
            };
            let s = chain.solve(&target, &near, &cfg).unwrap();
            if !s.success {
                failures += 1;
                continue;
            }
            let got = chain.fk(&s.q).unwrap();
            assert!(close(&got.t, &pose.t, 1e-6));
            if with_orientation {
                assert!(angle_between(&got.q, &pose.q) <= 1e-6);
            }
            for (v, (lo, hi)) in s.q.iter().zip(chain.lower().into_iter().zip(chain.upper())) {
                assert!(lo <= *v && *v <= hi);
            }
        }
        assert!(failures == 0, "{failures} of 200 round trips failed");
    }

    #[test]
    fn round_trips_panda() {
        round_trips(&panda(), false, 1);
        round_trips(&panda(), true, 2);
    }

    #[test]
    fn round_trips_mixed_joints() {
        round_trips(&mixed(), false, 3);
        round_trips(&mixed(), true, 4);
    }

    #[test]
    fn restarts_find_far_solutions() {
        // From a poor seed (everything at its lower limit) with restarts allowed.
        let chain = panda();
        let mut rng = Rng(11);
        let mut solved = 0;
        for _ in 0..50 {
            let q = random_q(&chain, &mut rng, 0.1);
            let pose = chain.fk(&q).unwrap();
            let target = Target {
                position: pose.t,
                orientation: Some(pose.q),
            };
            let s = chain
                .solve(&target, &chain.lower(), &IkConfig::default())
                .unwrap();
            solved += usize::from(s.success);
        }
        assert!(solved >= 48, "{solved} of 50");
    }

    #[test]
    fn solve_path_warm_starts_and_stays_continuous() {
        let chain = panda();
        let start = [0.0, -0.5, 0.0, -2.2, 0.0, 1.8, 0.8];
        let home = chain.fk(&start).unwrap();
        let targets: Vec<Target> = (0..100)
            .map(|k| {
                let a = 2.0 * PI * k as f64 / 100.0;
                Target {
                    position: [
                        home.t[0],
                        home.t[1] + 0.15 * a.sin(),
                        home.t[2] + 0.1 * (1.0 - a.cos()),
                    ],
                    orientation: Some(home.q),
                }
            })
            .collect();
        let out = chain
            .solve_path(&targets, &start, &IkConfig::default())
            .unwrap();
        assert!(out.iter().all(|s| s.success));
        let mut prev = start.to_vec();
        for s in &out {
            let jump =
                s.q.iter()
                    .zip(&prev)
                    .fold(0.0_f64, |m, (a, b)| m.max((a - b).abs()));
            assert!(jump < 0.1, "joint jump {jump}");
            prev.clone_from(&s.q);
        }
        // The same targets one by one from the previous solution give the same answers.
        let mut warm = start.to_vec();
        for (t, s) in targets.iter().zip(&out) {
            let cfg = IkConfig {
                seed: 0,
                ..IkConfig::default()
            };
            let one = chain.solve(t, &warm, &cfg).unwrap();
            assert!(close(&one.q, &s.q, 1e-12));
            warm = one.q;
        }
    }

    #[test]
    fn bad_chains_and_arguments_are_refused() {
        let z = [0.0, 0.0, 1.0];
        let zero_axis = [joint(
            "a",
            JointKind::Revolute,
            [0.0; 3],
            [0.0; 3],
            [0.0; 3],
        )];
        assert!(SerialChain::new(&zero_axis, Transform::IDENTITY).is_err());
        let backwards = [limited(
            joint("a", JointKind::Prismatic, [0.0; 3], [0.0; 3], z),
            1.0,
            0.0,
        )];
        assert!(SerialChain::new(&backwards, Transform::IDENTITY).is_err());
        let c = planar();
        assert!(c.fk(&[0.0]).is_err());
        assert!(c.fk(&[0.0, f64::NAN]).is_err());
        let t = Target {
            position: [1.0, 0.0, 0.0],
            orientation: Some([0.0; 4]),
        };
        assert!(c.solve(&t, &[0.0, 0.0], &IkConfig::default()).is_err());
        let cfg = IkConfig {
            damping: 0.0,
            ..IkConfig::default()
        };
        let t = Target {
            position: [1.0, 0.0, 0.0],
            orientation: None,
        };
        assert!(c.solve(&t, &[0.0, 0.0], &cfg).is_err());
        assert!("floating".parse::<JointKind>().is_err());
    }
}
