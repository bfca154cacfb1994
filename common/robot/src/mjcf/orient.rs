//! MJCF's five ways of writing an orientation: `quat`, `axisangle`, `euler`, `zaxis`, `xyaxes`.

use super::super::frame::{self, Quat};
use super::{MjcfError, Node, Parser};

const FORMS: [&str; 5] = ["quat", "axisangle", "euler", "zaxis", "xyaxes"];

impl<'a, 'i> Parser<'a, 'i> {
    /// The element's orientation (identity if none is given); more than one form is an error.
    pub(super) fn orientation(&self, node: Node<'a, 'i>) -> Result<Quat, MjcfError> {
        let given: Vec<&str> = FORMS
            .iter()
            .copied()
            .filter(|f| self.attr(node, f).is_some())
            .collect();
        let form = match given.as_slice() {
            [] => return Ok(frame::IDENTITY),
            [one] => *one,
            many => {
                return Err(self.err(
                    node,
                    format!("more than one orientation given ({})", many.join(", ")),
                ));
            }
        };
        let zero = || self.err(node, format!("attribute '{form}' must not be zero"));
        let unit = |v: [f64; 3]| {
            let n = frame::norm(v);
            (n > 1e-12).then(|| v.map(|c| c / n))
        };
        let angle = |a: f64| if self.degrees { a.to_radians() } else { a };
        match form {
            "quat" => {
                let q = self.floats::<4>(node, "quat")?.expect("given");
                frame::normalized(q).ok_or_else(zero)
            }
            "axisangle" => {
                let [x, y, z, a] = self.floats::<4>(node, "axisangle")?.expect("given");
                let axis = unit([x, y, z]).ok_or_else(zero)?;
                Ok(frame::axis_angle(axis, angle(a)))
            }
            "euler" => {
                let e = self.floats::<3>(node, "euler")?.expect("given");
                Ok(self.euler(e.map(angle)))
            }
            "zaxis" => {
                let z = self.floats::<3>(node, "zaxis")?.expect("given");
                let z = unit(z).ok_or_else(zero)?;
                Ok(frame::between([0.0, 0.0, 1.0], z))
            }
            _ => {
                let v = self.floats::<6>(node, "xyaxes")?.expect("given");
                let x = unit([v[0], v[1], v[2]]).ok_or_else(zero)?;
                let y = [v[3], v[4], v[5]];
                let d = frame::dot(x, y);
                let y = unit(frame::sub(y, x.map(|c| c * d))).ok_or_else(|| {
                    self.err(node, "attribute 'xyaxes': the axes must not be parallel")
                })?;
                Ok(frame::from_basis(x, y, frame::cross(x, y)))
            }
        }
    }

    /// MuJoCo's Euler rule: lower-case axes rotate with the frame (post-multiplied), upper-case
    /// axes stay fixed (pre-multiplied).
    fn euler(&self, angles: [f64; 3]) -> Quat {
        let mut q = frame::IDENTITY;
        for (c, a) in self.eulerseq.iter().zip(angles) {
            let axis = match c.to_ascii_lowercase() {
                b'x' => [1.0, 0.0, 0.0],
                b'y' => [0.0, 1.0, 0.0],
                _ => [0.0, 0.0, 1.0],
            };
            let r = frame::axis_angle(axis, a);
            q = if c.is_ascii_lowercase() {
                frame::mul(q, r)
            } else {
                frame::mul(r, q)
            };
        }
        q
    }
}
