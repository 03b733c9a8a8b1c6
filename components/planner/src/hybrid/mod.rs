//! Hybrid-A* (Dolgov, Thrun, Montemerlo and Diebel 2010; as Nav2's Smac Hybrid-A*): an A*
//! search over position and heading bins whose nodes hold exact continuous poses, expanded by
//! [`primitives`] of merlin's model, ordered by the [`heuristic`]'s larger of the obstacle-free
//! Reeds-Shepp/Dubins length and the 2-D geodesic distance, and closed by an analytic
//! Reeds-Shepp/Dubins expansion to the goal.
//!
//! A primitive costs its length, times `reverse_penalty` in reverse and `turn_penalty` when it
//! turns, plus `gear_change_penalty` at a change of direction and `steering_change_penalty` at a
//! change of steering; `max_reverse_length` caps a reverse stretch. The path found is one
//! curve of arcs and lines, turned into controls of the preset's control space like every curve
//! ([`crate::steer::curve_edges`]: steering changed at standstill, φ continuous within its rate)
//! and checked at every δt state as every trajectory is; a path that fails that check is dropped
//! and the search goes on.

pub mod heuristic;
pub mod primitives;

use std::cmp::Reverse;
use std::collections::{BinaryHeap, HashMap};
use std::time::Instant;

use crate::config::Hybrid;
use crate::guide::Guide;
use crate::rrt::{Failure, PlanStats, Planner, Problem};
use crate::state::State;
use crate::steer::{self, Curve, Turn};
use crate::trajectory::{EdgeOrigin, Trajectory};
use heuristic::Heuristic;
use primitives::Primitives;

const NO_PARENT: u32 = u32::MAX;

struct Node {
    pose: (f64, f64, f64),
    /// Cost from the start.
    g: f64,
    parent: u32,
    /// The primitive from the parent (none at the start).
    step: Option<(Turn, f64)>,
    /// Length of the reverse stretch this node ends [m].
    reversing: f64,
}

impl Planner {
    /// The Hybrid-A* search ([`crate::hybrid`]) within the deadline and the iteration
    /// (expansion) budget.
    pub(crate) fn search_hybrid(
        &self,
        problem: &Problem,
        h: Hybrid,
        deadline: Instant,
        stats: &mut PlanStats,
    ) -> Result<Trajectory, Failure> {
        let t0 = Instant::now();
        let robot = self.robot();
        let goal = &problem.goal;
        let start = steer::pose(&problem.start);
        if goal.contains(&problem.start) {
            return Ok(Trajectory { start: problem.start, edges: Vec::new() });
        }
        let prims = Primitives::new(robot.min_turning_radius(), h.cell, h.heading_bins, robot.reverse);
        let off = self.checker().footprint().center_offset();
        let centre = |p: (f64, f64, f64)| (p.0 + off * p.2.cos(), p.1 + off * p.2.sin());
        let tg = Instant::now();
        let guide =
            Guide::geodesic(self.checker(), centre(start), centre((goal.x, goal.y, goal.theta)), self.checker().footprint().inner_radius());
        stats.guided = guide.is_some();
        stats.guide_seconds = tg.elapsed().as_secs_f64();
        let mut heur = Heuristic::new(robot, (goal.x, goal.y, goal.theta), guide, off);
        let bins = h.heading_bins as f64;
        let key = |p: (f64, f64, f64)| -> u64 {
            let ix = (p.0 / h.cell).floor() as i64 as u64 & 0x1f_ffff;
            let iy = (p.1 / h.cell).floor() as i64 as u64 & 0x1f_ffff;
            let it = ((p.2.rem_euclid(std::f64::consts::TAU) / std::f64::consts::TAU * bins).floor() as u64) % h.heading_bins as u64;
            (ix << 42) | (iy << 21) | it
        };
        let mut nodes = vec![Node { pose: start, g: 0.0, parent: NO_PARENT, step: None, reversing: 0.0 }];
        // per bin: the best cost reached and whether the bin is closed
        let mut best: HashMap<u64, (f64, bool)> = HashMap::new();
        best.insert(key(start), (0.0, false));
        let mut open = BinaryHeap::new();
        open.push(Reverse((heur.estimate(start, key(start)).to_bits(), 0u32)));
        let step = (self.config().dt * robot.v_max).min(self.checker().world().field.resolution).max(1e-3);
        let mut expansions = 0u64;
        while let Some(Reverse((_, id))) = open.pop() {
            let id = id as usize;
            let (pose, g) = (nodes[id].pose, nodes[id].g);
            let k = key(pose);
            match best.get_mut(&k) {
                Some(b) if b.1 || g > b.0 + 1e-12 => continue,
                Some(b) => b.1 = true,
                None => {}
            }
            expansions += 1;
            stats.iterations = expansions;
            if expansions >= self.config().max_iterations || (expansions.is_multiple_of(64) && Instant::now() >= deadline) {
                let limit = if expansions >= self.config().max_iterations { "iterations" } else { "time" };
                return Err(Failure::BudgetExhausted { iterations: expansions, seconds: t0.elapsed().as_secs_f64(), limit });
            }
            if goal.contains(&State::new(pose.0, pose.1, pose.2, 0.0))
                && let Some(t) = self.hybrid_trajectory(problem, &nodes, id, None, stats)
            {
                return Ok(t);
            }
            // the analytic expansion, every `analytic_every` expansions and whenever the goal is near
            let near = (pose.0 - goal.x).hypot(pose.1 - goal.y) <= heuristic::CURVE_REACH * prims.rho;
            if near || expansions.is_multiple_of(h.analytic_every as u64) {
                stats.connect_attempts += 1;
                for curve in steer::curves(robot, pose, (goal.x, goal.y, goal.theta)).into_iter().take(3) {
                    // the curve alone first: the whole path from the start is driven and checked
                    // only for a curve that is free itself
                    if !self.curve_free(pose, &curve, stats) {
                        continue;
                    }
                    if let Some(t) = self.hybrid_trajectory(problem, &nodes, id, Some(&curve), stats) {
                        return Ok(t);
                    }
                }
            }
            for p in &prims.all {
                let reversing = if p.length < 0.0 { nodes[id].reversing - p.length } else { 0.0 };
                if h.max_reverse_length.is_some_and(|m| reversing > m + 1e-9) {
                    continue;
                }
                let n = (p.length.abs() / step).ceil().max(1.0) as usize;
                let free = (1..=n).all(|i| {
                    let q = prims.pose_along(pose, p.turn, p.length * i as f64 / n as f64);
                    stats.collision_checks += 1;
                    self.checker().is_valid(q.0, q.1, q.2)
                });
                if !free {
                    continue;
                }
                let end = prims.pose_along(pose, p.turn, p.length);
                let mut cost = p.length.abs() * if p.length < 0.0 { h.reverse_penalty } else { 1.0 };
                if p.turn != Turn::Straight {
                    cost *= h.turn_penalty;
                }
                if let Some((turn, len)) = nodes[id].step {
                    if (len < 0.0) != (p.length < 0.0) {
                        cost += h.gear_change_penalty;
                    }
                    if turn != p.turn {
                        cost += h.steering_change_penalty;
                    }
                }
                let ng = g + cost;
                let nk = key(end);
                if best.get(&nk).is_some_and(|b| b.1 || b.0 <= ng) {
                    continue;
                }
                best.insert(nk, (ng, false));
                let f = ng + heur.estimate(end, nk);
                nodes.push(Node { pose: end, g: ng, parent: id as u32, step: Some((p.turn, p.length)), reversing });
                stats.nodes = nodes.len();
                open.push(Reverse((f.to_bits(), (nodes.len() - 1) as u32)));
            }
        }
        Err(Failure::SearchExhausted { iterations: expansions, seconds: t0.elapsed().as_secs_f64() })
    }

    /// The trajectory from the start along the primitives to node `id`, then `tail`, as controls
    /// checked at every δt state; `None` when a state fails the check or the end misses the goal.
    fn hybrid_trajectory(
        &self,
        problem: &Problem,
        nodes: &[Node],
        id: usize,
        tail: Option<&Curve>,
        stats: &mut PlanStats,
    ) -> Option<Trajectory> {
        let mut segments = Vec::new();
        let mut i = id;
        while let Some(s) = nodes[i].step {
            segments.push(s);
            i = nodes[i].parent as usize;
        }
        segments.reverse();
        let rho = self.robot().min_turning_radius();
        // the primitives in units of rho, consecutive equal steerings and directions merged
        let mut curve = Curve { segments: Vec::with_capacity(segments.len()), rho };
        for (turn, len) in segments.into_iter().map(|(t, l)| (t, l / rho)).chain(tail.into_iter().flat_map(|c| c.segments.iter().copied()))
        {
            match curve.segments.last_mut() {
                Some(last) if last.0 == turn && (last.1 < 0.0) == (len < 0.0) => last.1 += len,
                _ => curve.segments.push((turn, len)),
            }
        }
        let edges = steer::curve_edges(&curve, problem.start.phi, None, self.robot(), self.config().control_space, EdgeOrigin::Search);
        let end = self.edges_valid(&problem.start, &edges, stats)?;
        problem.goal.contains(&end).then_some(Trajectory { start: problem.start, edges })
    }
}
