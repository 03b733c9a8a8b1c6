//! The search tree as the bus carries it: each edge a short polyline along the driven curve, so
//! the viewer draws the tree the planner grew rather than straight chords.

use merlin_interfaces::{TREE_EDGE_POINTS, TreeEdge};
use merlin_planner::trajectory::{Edge, run_edge};
use merlin_planner::{Robot, State, TreeGrowth};

/// One edge the search added, kept while the search runs (cheap: a copy of four small values).
#[derive(Debug, Clone, Copy)]
pub struct Grown {
    /// The iteration that added it.
    pub iteration: u64,
    /// The sample it was grown toward.
    pub sample: State,
    /// Where it starts.
    pub parent: State,
    /// The control driven.
    pub edge: Edge,
}

impl From<&TreeGrowth<'_>> for Grown {
    fn from(g: &TreeGrowth<'_>) -> Self {
        Self { iteration: g.iteration, sample: *g.sample, parent: *g.parent, edge: *g.edge }
    }
}

/// The first `max_edges` grown edges as bus [`TreeEdge`]s (the sample included when
/// `with_samples`), integrating each edge with the planner's model at step `dt`.
pub fn tree_edges(grown: &[Grown], robot: &Robot, dt: f64, max_edges: usize, with_samples: bool) -> Vec<TreeEdge> {
    grown
        .iter()
        .take(max_edges)
        .map(|g| {
            let mut points = [[0f32; 2]; TREE_EDGE_POINTS];
            for (k, p) in points.iter_mut().enumerate() {
                let part = Edge { duration: g.edge.duration * k as f64 / (TREE_EDGE_POINTS - 1) as f64, ..g.edge };
                let s = if k == 0 { g.parent } else { run_edge(g.parent, &part, robot, dt) };
                *p = [s.x as f32, s.y as f32];
            }
            let sample = if with_samples { [g.sample.x as f32, g.sample.y as f32, g.sample.theta as f32] } else { [0.0; 3] };
            TreeEdge { iteration: g.iteration.min(u32::MAX as u64) as u32, points, sample }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use merlin_planner::control::Control;

    #[test]
    fn an_edge_is_drawn_along_its_curve() {
        let robot = Robot::merlin();
        let parent = State::new(1.0, 2.0, 0.0, 0.0);
        let edge = Edge { control: Control::Rc { v: 0.5, vs: 0.0 }, duration: 2.0, origin: merlin_planner::trajectory::EdgeOrigin::Tree };
        let g = Grown { iteration: 7, sample: State::new(3.0, 2.0, 0.0, 0.0), parent, edge };
        let e = tree_edges(&[g, g], &robot, 0.05, 1, true);
        assert_eq!(e.len(), 1, "cut at max_edges");
        assert_eq!(e[0].iteration, 7);
        assert_eq!(e[0].points[0], [1.0, 2.0]);
        // straight ahead at 0.5 m/s for 2 s: 1 m, in quarters
        for (k, p) in e[0].points.iter().enumerate() {
            assert!((p[0] - (1.0 + 0.25 * k as f32)).abs() < 1e-3 && (p[1] - 2.0).abs() < 1e-3, "{k}: {p:?}");
        }
        assert_eq!(e[0].sample, [3.0, 2.0, 0.0]);
        assert_eq!(tree_edges(&[g], &robot, 0.05, 10, false)[0].sample, [0.0; 3], "no sample unless asked");
    }
}
