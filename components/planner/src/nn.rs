//! Exact nearest neighbour under η with a kiddo k-d tree.
//!
//! States are embedded in five dimensions as p = (w1·x, w1·y, w2·cos θ, w2·sin θ, w3·φ), so the
//! heading wraps around by construction. With the chord c = 2 sin(r/2) ≤ r of the heading
//! difference r, the Euclidean distance E of the embedding satisfies E ≤ w1·d + w2·c + w3·p ≤ η.
//! So the best node `c` under η among the [`START_CANDIDATES`] E-nearest ones bounds the answer,
//! every node with η ≤ η(c) lies within E-radius η(c), and an exact re-rank of that ball by η
//! gives the η-nearest node. Ties go to the smallest index, as in the brute-force scan.
//!
//! kiddo cannot split a full bucket whose points share the split coordinate (a zero weight, or
//! R_CR's quantised steering angles, make that common), so every stored coordinate carries a
//! deterministic jitter of at most [`JITTER`]; the ball radius grows to stay exact.

use kiddo::{MutableKdTree, SquaredEuclidean};

use crate::metric::Metric;
use crate::state::State;

/// How many embedding-nearest nodes bound the exact query's ball.
pub const START_CANDIDATES: usize = 4;

/// Largest jitter added to a stored coordinate.
pub const JITTER: f64 = 1e-8;

/// Deterministic jitter in [-JITTER, JITTER] for coordinate `axis` of point `i` (splitmix64).
fn jitter(i: usize, axis: usize) -> f64 {
    let mut z = (i as u64).wrapping_mul(4).wrapping_add(axis as u64).wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    ((z >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0) * JITTER
}

/// Nearest-neighbour index over the tree's states.
pub struct NearestNeighbors {
    tree: MutableKdTree<f64, 5>,
    states: Vec<State>,
    metric: Metric,
    origin: [f64; 2],
}

impl NearestNeighbors {
    /// An empty index under `metric`.
    pub fn new(metric: Metric) -> Self {
        Self { tree: MutableKdTree::default(), states: Vec::new(), metric, origin: [0.0, 0.0] }
    }

    fn embed(&self, s: &State) -> [f64; 5] {
        let m = &self.metric;
        let (sn, cs) = s.theta.sin_cos();
        [m.w_pos * (s.x - self.origin[0]), m.w_pos * (s.y - self.origin[1]), m.w_heading * cs, m.w_heading * sn, m.w_steer * s.phi]
    }

    /// Adds a state; returns its index (0, 1, 2, ...).
    pub fn add(&mut self, s: State) -> usize {
        let i = self.states.len();
        if i == 0 {
            self.origin = [s.x, s.y];
        }
        let mut p = self.embed(&s);
        for (axis, c) in p.iter_mut().enumerate() {
            *c += jitter(i, axis);
        }
        self.tree.add(&p, i as u32).expect("jittered points always split");
        self.states.push(s);
        i
    }

    /// Number of states.
    pub fn len(&self) -> usize {
        self.states.len()
    }

    /// Whether the index is empty.
    pub fn is_empty(&self) -> bool {
        self.states.is_empty()
    }

    /// Index of the state nearest to `q` under η; `None` when empty.
    pub fn nearest(&self, q: &State) -> Option<usize> {
        self.nearest_from(q, START_CANDIDATES)
    }

    /// [`NearestNeighbors::nearest`] with the ball bounded by the best of `start` embedding-nearest
    /// nodes (1: the single embedding-nearest node; for the benchmark of the two schemes).
    pub fn nearest_from(&self, q: &State, start: usize) -> Option<usize> {
        if self.states.is_empty() {
            return None;
        }
        let p = self.embed(q);
        // the best under η of the few embedding-nearest nodes bounds the answer far tighter than
        // the single embedding-nearest one (on a tree piled into a pocket the embedding
        // undershoots η by up to a metre)
        let n = std::num::NonZeroUsize::new(start.clamp(1, self.states.len())).expect("not empty");
        let mut best = (f64::INFINITY, usize::MAX);
        for r in self.tree.query(&p).nearest_n::<SquaredEuclidean<f64>>(n).execute() {
            let i = r.item as usize;
            let d = self.metric.distance(&self.states[i], q);
            if d < best.0 || (d == best.0 && i < best.1) {
                best = (d, i);
            }
        }
        let slack = 3.0 * JITTER + 1e-9;
        // jitter moves a stored point by at most sqrt(5)·JITTER
        let r = best.0 * (1.0 + 1e-12) + slack;
        let ball = self.tree.query(&p).within::<SquaredEuclidean<f64>>(r * r).unsorted().execute();
        for r in ball {
            let i = r.item as usize;
            let d = self.metric.distance(&self.states[i], q);
            if d < best.0 || (d == best.0 && i < best.1) {
                best = (d, i);
            }
        }
        Some(best.1)
    }
}

impl NearestNeighbors {
    /// Indices of about the `n` states nearest to `q` in the embedding (a heuristic candidate
    /// set, not exact under η; nearest first).
    pub fn candidates(&self, q: &State, n: usize) -> Vec<usize> {
        let Some(n) = std::num::NonZeroUsize::new(n.min(self.states.len())) else { return Vec::new() };
        let p = self.embed(q);
        self.tree.query(&p).nearest_n::<SquaredEuclidean<f64>>(n).execute().into_iter().map(|r| r.item as usize).collect()
    }

    /// The state with index `i`.
    pub fn state(&self, i: usize) -> &State {
        &self.states[i]
    }
}

/// The reference: index of the state nearest to `q` under η by a full scan (smallest index on ties).
pub fn brute_force_nearest(states: &[State], metric: &Metric, q: &State) -> Option<usize> {
    let mut best: Option<(f64, usize)> = None;
    for (i, s) in states.iter().enumerate() {
        let d = metric.distance(s, q);
        if best.is_none_or(|(bd, _)| d < bd) {
            best = Some((d, i));
        }
    }
    best.map(|b| b.1)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn st() -> impl Strategy<Value = State> {
        // phi on a coarse grid, as R_CR produces, and some repeated positions
        (-50.0f64..50.0, -50.0f64..50.0, -7.0f64..7.0, -6i32..=6, any::<bool>()).prop_map(|(x, y, t, p, snap)| {
            if snap { State::new(x.round(), y.round(), t, p as f64 * 0.1) } else { State::new(x, y, t, p as f64 * 0.1) }
        })
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(200))]
        #[test]
        fn kd_tree_equals_brute_force(states in prop::collection::vec(st(), 1..400), queries in prop::collection::vec(st(), 1..30),
                                      w2 in prop_oneof![Just(0.0), 0.01f64..20.0], w3 in 0.0f64..5.0, w1 in 0.05f64..5.0) {
            let m = Metric { w_pos: w1, w_heading: w2, w_steer: w3 };
            let mut nn = NearestNeighbors::new(m);
            for s in &states { nn.add(*s); }
            for q in &queries {
                prop_assert_eq!(nn.nearest_from(q, 1), nn.nearest(q));
                let a = nn.nearest(q).unwrap();
                let b = brute_force_nearest(&states, &m, q).unwrap();
                // same node, or a node at exactly the same distance (duplicates)
                prop_assert!(a == b || m.distance(&states[a], q) == m.distance(&states[b], q), "kd {a} vs brute {b}");
                prop_assert_eq!(a, b);
            }
        }

        #[test]
        fn heading_wraps_across_pi(x in -1.0f64..1.0, eps in 0.001f64..0.2) {
            // a node just below +pi is nearest to a query just above -pi
            let m = Metric { w_pos: 1.0, w_heading: 10.0, w_steer: 0.1 };
            let mut nn = NearestNeighbors::new(m);
            nn.add(State::new(x, 0.0, 0.0, 0.0));
            nn.add(State::new(x, 0.0, std::f64::consts::PI - eps, 0.0));
            prop_assert_eq!(nn.nearest(&State::new(x, 0.0, -std::f64::consts::PI + eps, 0.0)), Some(1));
        }
    }
}
