//! The metric η of the paper (eq. 2, 3).

use serde::{Deserialize, Serialize};

use crate::state::{State, wrap_angle};
use crate::{ConfigError, non_negative};

/// η(a, b) = w_pos·d + w_heading·r + w_steer·p, where d is the Euclidean distance of (x, y), r the
/// cyclic heading distance in [0, π], and p = |φ_a − φ_b|.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Metric {
    /// Weight w1 of the position distance [1/m].
    pub w_pos: f64,
    /// Weight w2 of the heading distance [1/rad].
    pub w_heading: f64,
    /// Weight w3 of the steering distance [1/rad].
    pub w_steer: f64,
}

impl Default for Metric {
    /// The weights of the OMPL peer: 1, 0.5, 0.1.
    fn default() -> Self {
        Self { w_pos: 1.0, w_heading: 0.5, w_steer: 0.1 }
    }
}

impl Metric {
    /// η(a, b).
    #[inline]
    pub fn distance(&self, a: &State, b: &State) -> f64 {
        let (dx, dy) = (a.x - b.x, a.y - b.y);
        self.w_pos * (dx * dx + dy * dy).sqrt()
            + self.w_heading * wrap_angle(a.theta - b.theta).abs()
            + self.w_steer * (a.phi - b.phi).abs()
    }

    /// Checks that the weights are finite and non-negative and the position weight positive.
    pub fn validate(&self, prefix: &str) -> Result<(), ConfigError> {
        crate::positive(&format!("{prefix}.w_pos"), self.w_pos)?;
        for (n, v) in [("w_heading", self.w_heading), ("w_steer", self.w_steer)] {
            non_negative(&format!("{prefix}.{n}"), v)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn st() -> impl Strategy<Value = State> {
        (-10.0f64..10.0, -10.0f64..10.0, -10.0f64..10.0, -0.6f64..0.6).prop_map(|(x, y, t, p)| State::new(x, y, t, p))
    }

    proptest! {
        #[test]
        fn is_a_metric(a in st(), b in st(), c in st()) {
            let m = Metric::default();
            prop_assert!(m.distance(&a, &a).abs() < 1e-12);
            prop_assert!((m.distance(&a, &b) - m.distance(&b, &a)).abs() < 1e-9);
            prop_assert!(m.distance(&a, &b) >= 0.0);
            prop_assert!(m.distance(&a, &c) <= m.distance(&a, &b) + m.distance(&b, &c) + 1e-9);
        }

        #[test]
        fn heading_is_cyclic(a in st(), k in -3i32..3) {
            let m = Metric::default();
            let mut b = a;
            b.theta += k as f64 * std::f64::consts::TAU;
            prop_assert!(m.distance(&a, &b) < 1e-9);
            let mut c = a;
            c.theta += std::f64::consts::PI;
            prop_assert!((m.distance(&a, &c) - m.w_heading * std::f64::consts::PI).abs() < 1e-9);
        }
    }
}
