//! Rigid transforms: a translation and a unit quaternion `(x, y, z, w)`, as ROS orders it.
//!
//! A transform `A2B` maps coordinates in frame A to frame B: `p_B = R p_A + t`.
//! Composition `B2C ∘ A2B` is `(R_bc R_ab, R_bc t_ab + t_bc)`; the inverse of `(R, t)` is
//! `(Rᵀ, −Rᵀ t)`. Interpolation is linear in translation and spherical (slerp, along the
//! shorter arc) in rotation.

/// A quaternion `[x, y, z, w]`.
pub type Quat = [f64; 4];

/// A rigid transform.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transform {
    /// Translation in metres.
    pub t: [f64; 3],
    /// Unit quaternion `[x, y, z, w]`.
    pub q: Quat,
}

impl Transform {
    /// The identity.
    pub const IDENTITY: Transform = Transform {
        t: [0.0; 3],
        q: [0.0, 0.0, 0.0, 1.0],
    };

    /// From `[x, y, z, qx, qy, qz, qw]`.
    pub fn from_array(v: &[f64; 7]) -> Self {
        Self {
            t: [v[0], v[1], v[2]],
            q: [v[3], v[4], v[5], v[6]],
        }
    }

    /// To `[x, y, z, qx, qy, qz, qw]`.
    pub fn to_array(&self) -> [f64; 7] {
        [
            self.t[0], self.t[1], self.t[2], self.q[0], self.q[1], self.q[2], self.q[3],
        ]
    }

    /// `self ∘ other`: apply `other` first, then `self`.
    pub fn compose(&self, other: &Transform) -> Transform {
        let r = rotate(&self.q, &other.t);
        Transform {
            t: [r[0] + self.t[0], r[1] + self.t[1], r[2] + self.t[2]],
            q: normalize(&qmul(&self.q, &other.q)),
        }
    }

    /// The inverse transform.
    pub fn inverse(&self) -> Transform {
        let qi = conj(&self.q);
        let r = rotate(&qi, &self.t);
        Transform {
            t: [-r[0], -r[1], -r[2]],
            q: qi,
        }
    }

    /// Transform a point.
    pub fn apply(&self, p: &[f64; 3]) -> [f64; 3] {
        let r = rotate(&self.q, p);
        [r[0] + self.t[0], r[1] + self.t[1], r[2] + self.t[2]]
    }

    /// Interpolates between `a` (at `alpha = 0`) and `b` (at `alpha = 1`).
    pub fn interpolate(a: &Transform, b: &Transform, alpha: f64) -> Transform {
        Transform {
            t: [
                a.t[0] + (b.t[0] - a.t[0]) * alpha,
                a.t[1] + (b.t[1] - a.t[1]) * alpha,
                a.t[2] + (b.t[2] - a.t[2]) * alpha,
            ],
            q: slerp(&a.q, &b.q, alpha),
        }
    }
}

/// Hamilton product `a ⊗ b`.
pub fn qmul(a: &Quat, b: &Quat) -> Quat {
    let [ax, ay, az, aw] = *a;
    let [bx, by, bz, bw] = *b;
    [
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    ]
}

/// The conjugate, which is the inverse of a unit quaternion.
pub fn conj(q: &Quat) -> Quat {
    [-q[0], -q[1], -q[2], q[3]]
}

/// The Euclidean norm.
pub fn norm(q: &Quat) -> f64 {
    (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt()
}

/// `q / |q|`.
pub fn normalize(q: &Quat) -> Quat {
    let n = norm(q);
    [q[0] / n, q[1] / n, q[2] / n, q[3] / n]
}

/// Rotates `v` by the unit quaternion `q` (`v' = q v q*`, in the form
/// `v + 2w (u × v) + 2 u × (u × v)` with `u` the vector part).
pub fn rotate(q: &Quat, v: &[f64; 3]) -> [f64; 3] {
    let (ux, uy, uz, w) = (q[0], q[1], q[2], q[3]);
    // c = u × v
    let cx = uy * v[2] - uz * v[1];
    let cy = uz * v[0] - ux * v[2];
    let cz = ux * v[1] - uy * v[0];
    // d = u × c
    let dx = uy * cz - uz * cy;
    let dy = uz * cx - ux * cz;
    let dz = ux * cy - uy * cx;
    [
        v[0] + 2.0 * (w * cx + dx),
        v[1] + 2.0 * (w * cy + dy),
        v[2] + 2.0 * (w * cz + dz),
    ]
}

/// Spherical linear interpolation along the shorter arc; `alpha` in `[0, 1]`.
pub fn slerp(a: &Quat, b: &Quat, alpha: f64) -> Quat {
    let dot = a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3];
    let mut b = *b;
    if dot < 0.0 {
        // q and −q are the same rotation; take the shorter way round.
        b = [-b[0], -b[1], -b[2], -b[3]];
    }
    // The angle Ω between a and b on the unit 4-sphere, from the chord lengths
    // |a − b| and |a + b|: accurate for tiny angles, where acos(dot) is not.
    let diff = norm(&[a[0] - b[0], a[1] - b[1], a[2] - b[2], a[3] - b[3]]);
    let sum = norm(&[a[0] + b[0], a[1] + b[1], a[2] + b[2], a[3] + b[3]]);
    let omega = 2.0 * diff.atan2(sum);
    let (wa, wb) = if omega < 1e-12 {
        // sin(kΩ)/sin Ω = k to within Ω²: linear weights are exact in f64.
        (1.0 - alpha, alpha)
    } else {
        let s = omega.sin();
        (((1.0 - alpha) * omega).sin() / s, (alpha * omega).sin() / s)
    };
    normalize(&[
        wa * a[0] + wb * b[0],
        wa * a[1] + wb * b[1],
        wa * a[2] + wb * b[2],
        wa * a[3] + wb * b[3],
    ])
}

#[cfg(test)]
mod tests {
    use super::*;

    fn about_z(angle: f64) -> Quat {
        [0.0, 0.0, (angle / 2.0).sin(), (angle / 2.0).cos()]
    }

    fn close(a: &[f64], b: &[f64], tol: f64) -> bool {
        a.iter().zip(b).all(|(x, y)| (x - y).abs() <= tol)
    }

    #[test]
    fn rotation_about_z_turns_x_into_y() {
        let q = about_z(std::f64::consts::FRAC_PI_2);
        assert!(close(
            &rotate(&q, &[1.0, 0.0, 0.0]),
            &[0.0, 1.0, 0.0],
            1e-15
        ));
    }

    #[test]
    fn composition_applies_child_translation_in_parent_rotation() {
        // Parent turned 90° about z, child 1 m along the parent's x: the child sits at +y.
        let parent = Transform {
            t: [1.0, 0.0, 0.0],
            q: about_z(std::f64::consts::FRAC_PI_2),
        };
        let child = Transform {
            t: [1.0, 0.0, 0.0],
            q: about_z(std::f64::consts::FRAC_PI_2),
        };
        let c = parent.compose(&child);
        assert!(close(&c.t, &[1.0, 1.0, 0.0], 1e-15));
        assert!(close(&c.q, &about_z(std::f64::consts::PI), 1e-15));
    }

    #[test]
    fn inverse_undoes() {
        let a = Transform {
            t: [0.3, -2.0, 1.5],
            q: normalize(&[0.1, 0.7, -0.2, 0.6]),
        };
        let i = a.compose(&a.inverse());
        assert!(close(&i.t, &[0.0; 3], 1e-15));
        assert!(close(&i.q, &[0.0, 0.0, 0.0, 1.0], 1e-15));
    }

    #[test]
    fn slerp_is_exact_for_small_angles() {
        // Interpolated angles must be proportional even for steps of a millidegree.
        for &angle in &[1e-3, 1e-5, 1e-8] {
            let q = slerp(&about_z(0.0), &about_z(angle), 0.3);
            let got = 2.0 * q[2].atan2(q[3]);
            assert!(
                (got - 0.3 * angle).abs() <= 1e-18 + 1e-13 * angle,
                "{angle}: {got}"
            );
        }
    }

    #[test]
    fn slerp_halfway_is_half_the_angle_and_takes_the_short_arc() {
        let a = about_z(0.0);
        let b = about_z(1.0);
        assert!(close(&slerp(&a, &b, 0.5), &about_z(0.5), 1e-15));
        let neg_b = [-b[0], -b[1], -b[2], -b[3]];
        assert!(close(&slerp(&a, &neg_b, 0.5), &about_z(0.5), 1e-15));
    }
}
