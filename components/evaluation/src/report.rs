//! The JSON (and text) report of one plan: the contract other tools read.

use std::path::Path;

use merlin_planner::metrics::{PlanMetrics, plan_metrics};
use merlin_planner::trajectory::Edge;
use merlin_planner::{PlanOutcome, PlanStats, Planner, Problem, Sample, Trajectory};
use serde::Serialize;

/// A checker of the robot's real footprint (the planner's own one includes the safety margin),
/// so that `min_clearance` is the real distance to obstacles.
pub fn real_checker(planner: &Planner) -> merlin_world::CollisionChecker {
    merlin_world::CollisionChecker::new(planner.checker().world().clone(), planner.robot().footprint)
}

/// The robot as the report describes it.
#[derive(Debug, Serialize)]
pub struct RobotReport {
    /// Wheelbase [m].
    pub wheelbase: f64,
    /// Largest steering angle [rad].
    pub max_steer: f64,
    /// Largest steering rate [rad/s].
    pub max_steer_rate: f64,
    /// Fastest forward speed [m/s].
    pub v_max: f64,
    /// Fastest reverse speed magnitude [m/s] (0: no reverse gear).
    pub v_reverse_max: f64,
    /// Footprint polygon in base_link [[x, y], ...] [m] (a disc as a 32-gon around it).
    pub footprint: Vec<[f64; 2]>,
    /// Margin the planner keeps around the footprint [m].
    pub safety_margin: f64,
}

/// `merlin plan --json`.
#[derive(Debug, Serialize)]
pub struct PlanReport {
    /// Whether a trajectory was found.
    pub found: bool,
    /// "found", or why not.
    pub reason: String,
    /// Metrics of the trajectory (null when none).
    pub metrics: Option<PlanMetrics>,
    /// The robot.
    pub robot: RobotReport,
    /// Dense timed states, at most dt apart.
    pub trajectory: Vec<Sample>,
    /// Indices into `trajectory` where the driving direction reverses.
    pub cusps: Vec<usize>,
    /// Per edge: the control and its duration.
    pub edges: Vec<Edge>,
    /// Counters of the search.
    pub stats: PlanStats,
    /// Preset name.
    pub preset: String,
    /// Seed.
    pub seed: u64,
    /// The map file.
    pub map: String,
    /// Integration step dt [s].
    pub dt: f64,
}

impl PlanReport {
    /// Builds the report of `out`. D_S is the caller's clock (thread CPU time in `merlin`).
    pub fn new(planner: &Planner, problem: &Problem, out: &PlanOutcome, seed: u64, map: &Path) -> Self {
        let robot = planner.robot();
        let dt = planner.config().dt;
        let rr = RobotReport {
            wheelbase: robot.wheelbase,
            max_steer_rate: robot.max_steer_rate,
            v_max: robot.v_max,
            v_reverse_max: if robot.reverse { robot.reverse_speed() } else { 0.0 },
            max_steer: robot.max_steer,
            footprint: robot.footprint.polygon(),
            safety_margin: robot.safety_margin,
        };
        let (found, reason, traj) = match &out.result {
            Ok(t) => (true, "found".to_string(), Some(t)),
            Err(f) => (false, f.to_string(), None),
        };
        let (metrics, samples, cusps, edges) = match traj {
            Some(t) => {
                let samples = t.samples(robot, dt);
                let m = plan_metrics(
                    t,
                    &samples,
                    robot,
                    &real_checker(planner),
                    &problem.goal,
                    &out.stats,
                    out.stats.clock_total,
                    out.stats.clock_first.unwrap_or(f64::NAN),
                );
                let cusps = Trajectory::cusp_indices(&samples);
                (Some(m), samples, cusps, t.edges.clone())
            }
            None => (None, Vec::new(), Vec::new(), Vec::new()),
        };
        Self {
            found,
            reason,
            metrics,
            robot: rr,
            trajectory: samples,
            cusps,
            edges,
            stats: out.stats.clone(),
            preset: planner.config().name.clone(),
            seed,
            map: map.display().to_string(),
            dt,
        }
    }
}

/// Prints the report for a person.
pub fn print_text(r: &PlanReport) {
    if let Some(m) = &r.metrics {
        println!("found a trajectory on {} (preset {}, seed {})", r.map, r.preset, r.seed);
        println!(
            "  L_T {:.3}  C_R {:.3}  A_S {:.3} m  D_P {:.2} s  D_S {:.4} s (first {:.4} s)",
            m.l_t, m.c_r, m.a_s, m.d_p, m.d_s, m.d_s_first
        );
        println!(
            "  length {:.2} m  cusps {}  min clearance {:.3} m  nodes {}  iterations {}  edges {}  samples {}",
            m.length,
            m.cusps,
            m.min_clearance,
            m.nodes,
            m.iterations,
            r.edges.len(),
            r.trajectory.len()
        );
    } else {
        println!("no trajectory on {} (preset {}, seed {}): {}", r.map, r.preset, r.seed, r.reason);
    }
}
