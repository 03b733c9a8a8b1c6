//! RRT* for the car (the paper's announced next step, §4): an asymptotically optimal tree over
//! poses (x, y, θ) whose edges are Reeds-Shepp curves (Dubins when the robot cannot reverse) at
//! the smallest turning radius, with choose-parent and rewiring among the k nearest nodes,
//! k = ⌈k_RRT · ln n⌉, k_RRT = `rewire_factor` · e · (1 + 1/3) (Karaman and Frazzoli's bound
//! for a 3-D space). Anytime: the search runs until its budget is spent and keeps the shortest
//! path into the goal region found so far; each improvement is recorded as (time, length) in
//! [`PlanStats::progress`].
//!
//! An edge is checked exactly as the returned trajectory is: the curve is turned into controls
//! of the robot's control space ([`steer::curve_edges`], steering changed at standstill) and
//! every δt state is checked, so the tree never holds an edge the trajectory would not pass.
//! The neighbour sets come from the η k-d tree with weights (1, ρ, 0): a pose's distance plus
//! ρ times its heading difference, a cheap proxy of the curve length.

use std::time::Instant;

use rand::RngExt;
use rand::rngs::ChaCha8Rng;

use crate::config::Star;
use crate::metric::Metric;
use crate::nn::NearestNeighbors;
use crate::rrt::{Failure, PlanStats, Planner, Problem, TreeGrowth};
use crate::state::State;
use crate::steer::{self, Curve, Turn};
use crate::trajectory::{Edge, EdgeOrigin, Trajectory, run_edge};

const NO_PARENT: usize = usize::MAX;

/// When an RRT* search ends, and how its progress is timed.
pub(crate) struct Clock<'a> {
    /// The wall-clock deadline.
    pub deadline: Instant,
    /// Seconds since the call began, on the caller's clock.
    pub elapsed: &'a dyn Fn() -> f64,
}

struct Node {
    pose: (f64, f64, f64),
    parent: usize,
    /// The curve from the parent.
    curve: Option<Curve>,
    /// Length from the root [m].
    cost: f64,
    children: Vec<usize>,
}

/// A way into the goal region: a node inside it (`tail` none) or a node and the curve from it to
/// the exact goal pose.
struct GoalLink {
    node: usize,
    tail: Option<Curve>,
}

/// The curve cut to at most `max_len` metres.
pub fn truncate(curve: &Curve, max_len: f64) -> Curve {
    let mut left = max_len / curve.rho;
    let mut segments = Vec::with_capacity(curve.segments.len());
    for &(t, l) in &curve.segments {
        if left <= 0.0 {
            break;
        }
        let take = l.abs().min(left);
        segments.push((t, take.copysign(l)));
        left -= take;
    }
    Curve { segments, rho: curve.rho }
}

/// Where `curve` ends when driven from `from`.
pub fn curve_end(from: (f64, f64, f64), curve: &Curve) -> (f64, f64, f64) {
    steer::pose_after(from, &curve.segments, curve.rho)
}

fn state(p: (f64, f64, f64)) -> State {
    State::new(p.0, p.1, p.2, 0.0)
}

impl Planner {
    fn curve_edges_of(&self, curve: &Curve, phi0: f64) -> Vec<Edge> {
        steer::curve_edges(curve, phi0, None, self.robot(), self.config().control_space, EdgeOrigin::Steer)
    }

    /// Whether `curve` driven from `from` stays free at every δt state.
    pub(crate) fn curve_free(&self, from: (f64, f64, f64), curve: &Curve, stats: &mut PlanStats) -> bool {
        self.edges_valid(&state(from), &self.curve_edges_of(curve, 0.0), stats).is_some()
    }

    fn shortest(&self, from: (f64, f64, f64), to: (f64, f64, f64)) -> Option<Curve> {
        steer::curves(self.robot(), from, to).into_iter().next()
    }

    /// The RRT* search ([`crate::star`]): runs until the clock's deadline or the iteration budget and
    /// returns the first and the best trajectory; `clock` ends it and times the progress; `on_edge` hears each edge of a node's curve as the node
    /// is added (rewiring later changes parents, which it does not hear).
    pub(crate) fn search_star(
        &self,
        problem: &Problem,
        star: Star,
        rng: &mut ChaCha8Rng,
        clock: Clock,
        stats: &mut PlanStats,
        on_edge: &mut dyn FnMut(&TreeGrowth),
    ) -> Result<(Trajectory, Trajectory), Failure> {
        let cfg = self.config();
        let goal = &problem.goal;
        let goal_pose = (goal.x, goal.y, goal.theta);
        let start = steer::pose(&problem.start);
        if goal.contains(&problem.start) {
            let t = Trajectory { start: problem.start, edges: Vec::new() };
            stats.clock_first = Some((clock.elapsed)());
            return Ok((t.clone(), t));
        }
        let rho = self.robot().min_turning_radius();
        let mut nn = NearestNeighbors::new(Metric { w_pos: 1.0, w_heading: rho, w_steer: 0.0 });
        nn.add(state(start));
        let mut nodes = vec![Node { pose: start, parent: NO_PARENT, curve: None, cost: 0.0, children: Vec::new() }];
        let bounds = self.checker().world().sampling_bounds;
        let range = star.range.unwrap_or(0.2 * bounds.width().hypot(bounds.height()));
        let k_rrt = star.rewire_factor * std::f64::consts::E * (1.0 + 1.0 / 3.0);
        let mut links: Vec<GoalLink> = Vec::new();
        let mut best: Option<(f64, usize)> = None; // (length, index into links)
        let mut first: Option<Trajectory> = None;
        let t0 = Instant::now();
        let mut iter = 0u64;
        while iter < cfg.max_iterations {
            if iter.is_multiple_of(16) && Instant::now() >= clock.deadline {
                break;
            }
            iter += 1;
            let q = if rng.random_bool(cfg.goal_bias) {
                goal_pose
            } else {
                (
                    rng.random_range(bounds.xmin..bounds.xmax),
                    rng.random_range(bounds.ymin..bounds.ymax),
                    rng.random_range(-std::f64::consts::PI..std::f64::consts::PI),
                )
            };
            let Some(near) = nn.nearest(&state(q)) else { continue };
            let from = nodes[near].pose;
            let Some(curve) = self.shortest(from, q) else { continue };
            let curve = truncate(&curve, range);
            if curve.length() < 1e-6 || !self.curve_free(from, &curve, stats) {
                continue;
            }
            let new_pose = curve_end(from, &curve);
            // choose the parent: the cheapest free curve among the k nearest
            let n = nodes.len() as f64;
            let k = ((k_rrt * (n + 1.0).ln()).ceil() as usize).max(1);
            let neighbours = nn.candidates(&state(new_pose), k);
            let mut options: Vec<(f64, usize, Curve)> = neighbours
                .iter()
                .filter(|&&i| i != near)
                .filter_map(|&i| {
                    let c = self.shortest(nodes[i].pose, new_pose)?;
                    Some((nodes[i].cost + c.length(), i, c))
                })
                .collect();
            options.push((nodes[near].cost + curve.length(), near, curve));
            options.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            let mut chosen = None;
            for (cost, i, c) in options {
                // the nearest's curve is already checked
                if i == near || self.curve_free(nodes[i].pose, &c, stats) {
                    chosen = Some((cost, i, c));
                    break;
                }
            }
            let Some((cost, parent, c)) = chosen else { continue };
            let id = nodes.len();
            nodes.push(Node { pose: new_pose, parent, curve: Some(c), cost, children: Vec::new() });
            nodes[parent].children.push(id);
            nn.add(state(new_pose));
            if let Some(c) = &nodes[id].curve {
                let (sample, mut at) = (state(q), state(nodes[parent].pose));
                for edge in self.curve_edges_of(c, 0.0) {
                    let end = run_edge(at, &edge, self.robot(), cfg.dt);
                    on_edge(&TreeGrowth { iteration: iter, sample: &sample, parent: &at, edge: &edge, child: &end });
                    at = end;
                }
            }
            // rewire: a neighbour reached more cheaply through the new node changes parent
            let mut rewired = false;
            for &i in &neighbours {
                if i == parent || i == 0 {
                    continue;
                }
                let Some(c) = self.shortest(new_pose, nodes[i].pose) else { continue };
                let through = cost + c.length();
                if through + 1e-9 < nodes[i].cost && self.curve_free(new_pose, &c, stats) {
                    let old = nodes[i].parent;
                    nodes[old].children.retain(|&ch| ch != i);
                    nodes[id].children.push(i);
                    nodes[i].parent = id;
                    nodes[i].curve = Some(c);
                    let delta = through - nodes[i].cost;
                    let mut stack = vec![i];
                    while let Some(j) = stack.pop() {
                        nodes[j].cost += delta;
                        stack.extend(nodes[j].children.iter().copied());
                    }
                    rewired = true;
                }
            }
            // the goal: the new node inside the region, or an exact curve to the goal pose that
            // beats the best so far
            let best_len = best.map_or(f64::INFINITY, |b| b.0);
            if goal.contains(&state(new_pose)) {
                links.push(GoalLink { node: id, tail: None });
            } else if let Some(c) = self.shortest(new_pose, goal_pose)
                && cost + c.length() < best_len
                && self.curve_free(new_pose, &c, stats)
            {
                links.push(GoalLink { node: id, tail: Some(c) });
            }
            let candidate = if rewired || links.last().is_some_and(|l| l.node == id) {
                links
                    .iter()
                    .enumerate()
                    .map(|(li, l)| (nodes[l.node].cost + l.tail.as_ref().map_or(0.0, Curve::length), li))
                    .min_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)))
            } else {
                None
            };
            if let Some((len, li)) = candidate
                && len + 1e-9 < best_len
            {
                best = Some((len, li));
                let now = (clock.elapsed)();
                stats.progress.push([now, len]);
                if first.is_none() {
                    stats.clock_first = Some(now);
                    stats.wall_first = Some(t0.elapsed().as_secs_f64());
                    first = Some(self.star_trajectory(problem, &nodes, &links[li]));
                }
            }
        }
        stats.iterations = iter;
        stats.nodes = nodes.len();
        match (first, best) {
            (Some(f), Some((_, li))) => Ok((f, self.star_trajectory(problem, &nodes, &links[li]))),
            _ => Err(Failure::BudgetExhausted {
                iterations: iter,
                seconds: t0.elapsed().as_secs_f64(),
                limit: if iter >= cfg.max_iterations { "iterations" } else { "time" },
            }),
        }
    }

    /// The trajectory along the tree from the root to `link`'s node, and its tail curve.
    fn star_trajectory(&self, problem: &Problem, nodes: &[Node], link: &GoalLink) -> Trajectory {
        let mut curves: Vec<&Curve> = link.tail.iter().collect();
        let mut i = link.node;
        while nodes[i].parent != NO_PARENT {
            if let Some(c) = &nodes[i].curve {
                curves.push(c);
            }
            i = nodes[i].parent;
        }
        curves.reverse();
        let mut edges = Vec::new();
        let mut phi = problem.start.phi;
        for c in curves {
            let e = self.curve_edges_of(c, phi);
            if let Some(last) = c.segments.iter().rev().find(|s| s.1.abs() * c.rho > 1e-9) {
                phi = match last.0 {
                    Turn::Left => self.robot().max_steer,
                    Turn::Straight => 0.0,
                    Turn::Right => -self.robot().max_steer,
                };
            }
            edges.extend(e);
        }
        Trajectory { start: problem.start, edges }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn truncation_keeps_the_start_of_the_curve() {
        let c = Curve { segments: vec![(Turn::Left, 1.0), (Turn::Straight, -2.0), (Turn::Right, 0.5)], rho: 0.5 };
        let t = truncate(&c, 1.0);
        assert_eq!(t.segments, vec![(Turn::Left, 1.0), (Turn::Straight, -1.0)]);
        assert!((t.length() - 1.0).abs() < 1e-12);
        assert_eq!(truncate(&c, 10.0), c);
        // a straight metre from (1, 2) heading +y ends at (1, 3)
        let e = curve_end((1.0, 2.0, std::f64::consts::FRAC_PI_2), &Curve { segments: vec![(Turn::Straight, 2.0)], rho: 0.5 });
        assert!((e.0 - 1.0).abs() < 1e-12 && (e.1 - 3.0).abs() < 1e-12);
    }
}
