//! Rigid frames in f64: a translation and a unit quaternion (w, x, y, z), as MJCF writes them.
//!
//! Composition with the identity rotation is exact (every rotated term is a product with 0), so
//! models without rotations get the same numbers as plain vector sums.

/// A unit quaternion (w, x, y, z).
pub type Quat = [f64; 4];

/// The identity rotation.
pub const IDENTITY: Quat = [1.0, 0.0, 0.0, 0.0];

/// A frame: `pos` in the parent, rotated by `rot`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Frame {
    pub pos: [f64; 3],
    pub rot: Quat,
}

impl Frame {
    pub const IDENTITY: Frame = Frame {
        pos: [0.0; 3],
        rot: IDENTITY,
    };

    pub fn new(pos: [f64; 3], rot: Quat) -> Self {
        Frame { pos, rot }
    }

    pub fn translation(pos: [f64; 3]) -> Self {
        Frame { pos, rot: IDENTITY }
    }

    /// Whether the rotation is exactly the identity.
    pub fn is_unrotated(&self) -> bool {
        self.rot == IDENTITY
    }

    /// `self ∘ child`: the child frame expressed in this frame's parent.
    pub fn compose(&self, child: &Frame) -> Frame {
        Frame {
            pos: add(self.pos, rotate(self.rot, child.pos)),
            rot: mul(self.rot, child.rot),
        }
    }

    /// A point of this frame in the parent.
    pub fn point(&self, p: [f64; 3]) -> [f64; 3] {
        add(self.pos, rotate(self.rot, p))
    }

    /// A direction of this frame in the parent.
    pub fn vector(&self, v: [f64; 3]) -> [f64; 3] {
        rotate(self.rot, v)
    }

    pub fn inverse(&self) -> Frame {
        let inv = conj(self.rot);
        let p = rotate(inv, self.pos);
        Frame {
            pos: [-p[0], -p[1], -p[2]],
            rot: inv,
        }
    }
}

pub fn add(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

pub fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

pub fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

pub fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

pub fn norm(a: [f64; 3]) -> f64 {
    dot(a, a).sqrt()
}

pub fn conj(q: Quat) -> Quat {
    [q[0], -q[1], -q[2], -q[3]]
}

/// Hamilton product `a · b` (rotate by `b`, then by `a`).
pub fn mul(a: Quat, b: Quat) -> Quat {
    let [aw, ax, ay, az] = a;
    let [bw, bx, by, bz] = b;
    [
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ]
}

/// Rotates `v` by unit quaternion `q`: v + 2w(u × v) + 2u × (u × v).
pub fn rotate(q: Quat, v: [f64; 3]) -> [f64; 3] {
    let u = [q[1], q[2], q[3]];
    let c1 = cross(u, v);
    let c2 = cross(u, c1);
    [
        v[0] + 2.0 * (q[0] * c1[0] + c2[0]),
        v[1] + 2.0 * (q[0] * c1[1] + c2[1]),
        v[2] + 2.0 * (q[0] * c1[2] + c2[2]),
    ]
}

/// The rotation by `angle` radians about unit `axis`.
pub fn axis_angle(axis: [f64; 3], angle: f64) -> Quat {
    let (s, c) = (angle / 2.0).sin_cos();
    [c, axis[0] * s, axis[1] * s, axis[2] * s]
}

/// Normalises `q`; `None` for a zero quaternion.
pub fn normalized(q: Quat) -> Option<Quat> {
    let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    (n > 1e-12 && n.is_finite()).then(|| q.map(|c| c / n))
}

/// The smallest rotation taking unit `from` to unit `to` (MuJoCo's `mju_quatZ2Vec` for
/// `from` = z).
pub fn between(from: [f64; 3], to: [f64; 3]) -> Quat {
    let c = dot(from, to);
    let axis = cross(from, to);
    let s = norm(axis);
    if s < 1e-12 {
        if c > 0.0 {
            return IDENTITY;
        }
        // Opposite: any axis perpendicular to `from`.
        let perp = if from[0].abs() < 0.9 {
            [1.0, 0.0, 0.0]
        } else {
            [0.0, 1.0, 0.0]
        };
        let a = cross(from, perp);
        let n = norm(a);
        return axis_angle([a[0] / n, a[1] / n, a[2] / n], std::f64::consts::PI);
    }
    axis_angle([axis[0] / s, axis[1] / s, axis[2] / s], s.atan2(c))
}

/// The rotation whose columns are the unit vectors `x`, `y`, `z` (a right-handed basis).
pub fn from_basis(x: [f64; 3], y: [f64; 3], z: [f64; 3]) -> Quat {
    // Shepperd's method on the matrix [x y z].
    let m = [[x[0], y[0], z[0]], [x[1], y[1], z[1]], [x[2], y[2], z[2]]];
    let tr = m[0][0] + m[1][1] + m[2][2];
    let q = if tr > 0.0 {
        let s = (tr + 1.0).sqrt() * 2.0;
        [
            0.25 * s,
            (m[2][1] - m[1][2]) / s,
            (m[0][2] - m[2][0]) / s,
            (m[1][0] - m[0][1]) / s,
        ]
    } else if m[0][0] > m[1][1] && m[0][0] > m[2][2] {
        let s = (1.0 + m[0][0] - m[1][1] - m[2][2]).sqrt() * 2.0;
        [
            (m[2][1] - m[1][2]) / s,
            0.25 * s,
            (m[0][1] + m[1][0]) / s,
            (m[0][2] + m[2][0]) / s,
        ]
    } else if m[1][1] > m[2][2] {
        let s = (1.0 + m[1][1] - m[0][0] - m[2][2]).sqrt() * 2.0;
        [
            (m[0][2] - m[2][0]) / s,
            (m[0][1] + m[1][0]) / s,
            0.25 * s,
            (m[1][2] + m[2][1]) / s,
        ]
    } else {
        let s = (1.0 + m[2][2] - m[0][0] - m[1][1]).sqrt() * 2.0;
        [
            (m[1][0] - m[0][1]) / s,
            (m[0][2] + m[2][0]) / s,
            (m[1][2] + m[2][1]) / s,
            0.25 * s,
        ]
    };
    normalized(q).unwrap_or(IDENTITY)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: [f64; 3], b: [f64; 3]) -> bool {
        (0..3).all(|i| (a[i] - b[i]).abs() < 1e-12)
    }

    #[test]
    fn between_takes_from_to_to() {
        for (f, t) in [
            ([0.0, 0.0, 1.0], [1.0, 0.0, 0.0]),
            ([0.0, 0.0, 1.0], [0.0, 0.0, -1.0]),
            ([1.0, 0.0, 0.0], [0.0, 0.6, 0.8]),
        ] {
            assert!(close(rotate(between(f, t), f), t), "{f:?} -> {t:?}");
        }
    }

    #[test]
    fn basis_and_inverse_round_trip() {
        let q = from_basis([0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]);
        assert!(close(rotate(q, [1.0, 0.0, 0.0]), [0.0, 1.0, 0.0]));
        assert!(close(rotate(q, [0.0, 0.0, 1.0]), [1.0, 0.0, 0.0]));
        let f = Frame::new([1.0, 2.0, 3.0], q);
        let g = f.compose(&f.inverse());
        assert!(close(g.pos, [0.0; 3]));
        assert!(close(g.point([0.3, -0.2, 0.5]), [0.3, -0.2, 0.5]));
    }

    #[test]
    fn identity_composition_is_exact() {
        let a = Frame::translation([0.1, 0.2, 0.3]);
        let b = Frame::translation([0.7, -0.28, 1e-17]);
        assert_eq!(a.compose(&b).pos, add(a.pos, b.pos));
    }
}
