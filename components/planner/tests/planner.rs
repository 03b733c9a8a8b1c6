//! The planner library on real scenes: the circle limitation on every sampled edge, the R_CR
//! control space on its grid, and reversing out of a dead end.

use std::path::Path;
use std::sync::Arc;

use merlin_planner::control::Control;
use merlin_planner::trajectory::EdgeOrigin;
use merlin_planner::{ControlSpaceKind, Goal, Planner, PlannerConfig, Problem, Robot, State};
use merlin_world::{Bounds, CollisionChecker, Obstacle, Scene, World};

fn preset(name: &str) -> PlannerConfig {
    #[derive(serde::Deserialize)]
    struct F {
        planner: PlannerConfig,
    }
    let text = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../../config/planner/{name}.toml"))).unwrap();
    toml::from_str::<F>(&text).unwrap().planner
}

fn scene_planner(name: &str, cfg: PlannerConfig) -> (Planner, Problem) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../../config/scenes/{name}.json"));
    let map = merlin_maps::load(&path, merlin_maps::LoadOptions::default()).unwrap();
    let sc = map.scene.clone().unwrap();
    let robot = sc.robot.unwrap().to_robot(&Robot::merlin());
    let checker = CollisionChecker::new(Arc::new(map.world), robot.collision_footprint());
    let problem = Problem {
        start: State::new(sc.start.x, sc.start.y, sc.start.theta, sc.start.phi),
        goal: Goal { x: sc.goal.x, y: sc.goal.y, theta: sc.goal.theta, pos_tol: sc.goal.pos_tol, yaw_tol: sc.goal.yaw_tol },
    };
    (Planner::new(robot, cfg, checker).unwrap(), problem)
}

/// Checks every sampled (tree) edge of `traj` against the circle limit, by the control and by the
/// heading its states really reach; other edges must be curve edges. Returns the sampled edges.
fn check_sampled_edges(planner: &Planner, traj: &merlin_planner::Trajectory, what: &str) -> usize {
    let limit = planner.config().max_heading_change.unwrap();
    let states = traj.edge_states(planner.robot(), planner.config().dt);
    let mut n = 0;
    for (i, e) in traj.edges.iter().enumerate() {
        let s = states[i];
        if e.origin != EdgeOrigin::Tree {
            assert!(matches!(e.origin, EdgeOrigin::Steer | EdgeOrigin::Connection), "{what}: {e:?}");
            continue;
        }
        let dtheta = e.control.heading_change(s.phi, e.duration, planner.robot());
        assert!(dtheta <= limit + 1e-12, "{what}: sampled edge {e:?} turns {dtheta} rad");
        let turned = merlin_planner::state::wrap_angle(states[i + 1].theta - s.theta).abs();
        assert!(turned <= limit + 1e-9, "{what}: heading moved {turned} rad on one edge");
        n += 1;
    }
    n
}

#[test]
fn circle_limit_holds_on_every_sampled_edge() {
    // the paper's planner in both control spaces, on all three scenes, two seeds each: every
    // edge is a sampled control and turns the heading by at most the limit
    for (space, scene, seed) in [
        (ControlSpaceKind::Rc, "landscape", 5),
        (ControlSpaceKind::Rc, "landscape", 6),
        (ControlSpaceKind::Rcr, "landscape", 5),
        (ControlSpaceKind::Rcr, "landscape", 6),
        (ControlSpaceKind::Rc, "office", 2),
        (ControlSpaceKind::Rc, "urban", 2),
    ] {
        let mut cfg = preset("paper");
        cfg.control_space = space;
        cfg.time_limit = 600.0;
        cfg.max_iterations = 1_000_000;
        let (planner, problem) = scene_planner(scene, cfg);
        let traj = planner.plan(&problem, seed).result.expect("found");
        let n = check_sampled_edges(&planner, &traj, &format!("{space:?} {scene}"));
        assert_eq!(n, traj.edges.len(), "the paper preset only has sampled edges");
        assert!(n > 5);
    }
}

#[test]
fn default_preset_keeps_the_circle_limit_on_its_sampled_edges() {
    // `default` adds curve edges (steering extensions, the goal connection, shortcuts), which
    // follow Reeds-Shepp/Dubins arcs and are not subject to the limit; its sampled controls are
    for scene in ["office", "urban", "landscape"] {
        let mut cfg = preset("default");
        cfg.shortcut = None;
        cfg.time_limit = 600.0;
        cfg.max_iterations = 1_000_000;
        let (planner, problem) = scene_planner(scene, cfg);
        let traj = planner.plan(&problem, 3).result.expect("found");
        check_sampled_edges(&planner, &traj, scene);
    }
}

#[test]
fn rcr_controls_lie_on_the_robot_grid() {
    let mut cfg = preset("paper");
    cfg.control_space = ControlSpaceKind::Rcr;
    cfg.time_limit = 600.0;
    cfg.max_iterations = 1_000_000;
    let (planner, problem) = scene_planner("landscape", cfg);
    let traj = planner.plan(&problem, 2).result.expect("found");
    let (speeds, steers) = (planner.robot().speed_grid(), planner.robot().steer_grid());
    for e in &traj.edges {
        let Control::Rcr { v, steer } = e.control else { panic!("R_C control in R_CR: {e:?}") };
        assert!(speeds.iter().any(|g| (g - v).abs() < 1e-12), "speed {v} off the grid");
        assert!(steers.iter().any(|g| (g - steer).abs() < 1e-12), "steer {steer} off the grid");
    }
}

/// A corridor 1 m wide and closed at its right end: MERLIN (0.45 x 0.30 m, turning radius 0.52 m)
/// cannot turn in it, so getting from the closed end back out needs reverse.
fn dead_end(reverse: bool) -> (Planner, Problem) {
    let scene = Scene {
        bounds: Bounds { xmin: 0.0, xmax: 10.0, ymin: 0.0, ymax: 1.0 },
        obstacles: vec![Obstacle::Rect { cx: 9.9, cy: 0.5, w: 0.2, h: 1.0, angle: 0.0 }],
    };
    let world = Arc::new(World::from_scene(&scene, None).unwrap());
    let mut robot = Robot::merlin();
    robot.reverse = reverse;
    let checker = CollisionChecker::new(world, robot.collision_footprint());
    let mut cfg = preset("default");
    // an iteration budget, so the outcome does not depend on the machine's speed
    cfg.time_limit = 600.0;
    cfg.max_iterations = 3_000;
    let problem =
        Problem { start: State::new(9.0, 0.5, 0.0, 0.0), goal: Goal { x: 2.0, y: 0.5, theta: 0.0, pos_tol: 0.3, yaw_tol: Some(0.3) } };
    (Planner::new(robot, cfg, checker).unwrap(), problem)
}

#[test]
fn merlin_reverses_out_of_a_dead_end() {
    let (planner, problem) = dead_end(true);
    let traj = planner.plan(&problem, 1).result.expect("reverse gets out");
    let samples = traj.samples(planner.robot(), planner.config().dt);
    assert!(samples.iter().any(|s| s.v < 0.0), "the robot drove backwards");
    let (planner, problem) = dead_end(false);
    let out = planner.plan(&problem, 1);
    assert!(matches!(out.result, Err(merlin_planner::Failure::BudgetExhausted { .. })), "forward-only cannot: {:?}", out.result.err());
}

#[test]
fn goal_in_collision_and_outside_are_named() {
    let (planner, mut problem) = scene_planner("office", preset("default"));
    problem.goal.x = 1.55;
    problem.goal.y = 7.4;
    assert!(matches!(planner.plan(&problem, 1).result, Err(merlin_planner::Failure::GoalInCollision(..))));
    problem.goal.x = -3.0;
    assert!(matches!(planner.plan(&problem, 1).result, Err(merlin_planner::Failure::GoalOutsideMap(..))));
    problem.goal.x = f64::NAN;
    let e = planner.plan(&problem, 1).result.unwrap_err().to_string();
    assert!(e.contains("goal.x"), "{e}");
}

/// RRT* on a scene, budgeted by iterations (machine-independent).
fn star(scene: &str, iterations: u64) -> (Planner, Problem) {
    let mut cfg = preset("rrt-star");
    cfg.time_limit = 600.0;
    cfg.max_iterations = iterations;
    scene_planner(scene, cfg)
}

#[test]
fn rrt_star_keeps_improving_and_returns_a_drivable_trajectory() {
    let (short, problem) = star("urban", 1_500);
    let a = short.plan(&problem, 3);
    let (long, _) = star("urban", 6_000);
    let b = long.plan(&problem, 3);
    let (ta, tb) = (a.result.clone().expect("RRT* finds the goal in 1500 iterations"), b.result.clone().expect("and in 6000"));
    for (planner, out, t) in [(&short, &a, &ta), (&long, &b, &tb)] {
        let p = &out.stats.progress;
        assert!(!p.is_empty());
        assert!(p.windows(2).all(|w| w[1][1] < w[0][1] && w[1][0] >= w[0][0]), "each improvement is shorter and later: {p:?}");
        // the returned trajectory is the last improvement, re-checked at every dt state
        let samples = t.samples(planner.robot(), planner.config().dt);
        let length: f64 = samples.windows(2).map(|w| (w[1].t - w[0].t) * w[1].v.abs()).sum();
        assert!((length - p.last().unwrap()[1]).abs() < 1e-6, "{length} vs {:?}", p.last());
        let mut stats = Default::default();
        assert!(planner.edges_valid(&problem.start, &t.edges, &mut stats).is_some(), "every state free");
        assert!(problem.goal.contains(&t.end_state(planner.robot(), planner.config().dt)), "ends in the goal region");
        // forward only (the scene's robot), steering continuous: changes at standstill, within the rate
        assert!(samples.iter().all(|s| s.v >= 0.0));
        for w in samples.windows(2) {
            let rate = (w[1].phi - w[0].phi).abs() / (w[1].t - w[0].t).max(1e-12);
            assert!(rate <= planner.robot().max_steer_rate + 1e-6, "steering rate {rate}");
        }
    }
    // the same seed: the longer search passes through the shorter one's improvements (lengths;
    // their times are the machine's), then improves on them
    let lengths = |o: &merlin_planner::PlanOutcome| o.stats.progress.iter().map(|p| p[1]).collect::<Vec<f64>>();
    let (la, lb) = (lengths(&a), lengths(&b));
    assert_eq!(la[..], lb[..la.len()]);
    assert!(lb.last() <= la.last());
}
