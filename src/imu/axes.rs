//! How the sensor sits on the boot: which sensor axis (and sign) is each boot axis.

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

/// `["x", "y", "z"]` (the identity), or e.g. `["-y", "x", "z"]`: boot x is the sensor's
/// -y, boot y its x, boot z its z. It must be a rotation (right-handed).
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(transparent)]
pub struct AxisMap(pub [String; 3]);

impl Default for AxisMap {
    fn default() -> Self {
        Self(["x".into(), "y".into(), "z".into()])
    }
}

impl AxisMap {
    /// The matrix taking sensor vectors to boot vectors.
    pub fn matrix(&self) -> Result<Matrix3<f64>, String> {
        let mut m: Matrix3<f64> = Matrix3::zeros();
        for (row, name) in self.0.iter().enumerate() {
            let (sign, axis) = match name.trim().strip_prefix('-') {
                Some(a) => (-1.0, a),
                None => (1.0, name.trim().trim_start_matches('+')),
            };
            let col = match axis {
                "x" => 0,
                "y" => 1,
                "z" => 2,
                _ => return Err(format!("{name:?} is not one of x, y, z, -x, -y, -z")),
            };
            m[(row, col)] = sign;
        }
        let det = m.determinant();
        if (det - 1.0).abs() > 1e-9 {
            return Err(format!(
                "{:?} is not a rotation (each axis once, right-handed)",
                self.0
            ));
        }
        Ok(m)
    }

    pub fn apply(m: &Matrix3<f64>, v: &Vector3<f64>) -> Vector3<f64> {
        m * v
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn maps_and_rejects() {
        let m = AxisMap(["-y".into(), "x".into(), "z".into()])
            .matrix()
            .unwrap();
        assert_eq!(
            m * Vector3::new(1.0, 2.0, 3.0),
            Vector3::new(-2.0, 1.0, 3.0)
        );
        assert!(
            AxisMap(["x".into(), "x".into(), "z".into()])
                .matrix()
                .is_err()
        );
        assert!(
            AxisMap(["x".into(), "y".into(), "-z".into()])
                .matrix()
                .is_err()
        );
        assert!(
            AxisMap(["x".into(), "w".into(), "z".into()])
                .matrix()
                .is_err()
        );
    }
}
