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
    let robot = sc.robot.map_or_else(Robot::merlin, |r| r.to_robot(&Robot::merlin()));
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

/// Whether the segment a-b meets an occupied cell of `grid` (each blocked cell tested exactly as
/// a closed square; written here apart from the guide's own check).
fn crosses_occupied(grid: &merlin_world::OccupancyGrid, a: [f64; 2], b: [f64; 2]) -> Option<(usize, usize)> {
    let res = grid.resolution;
    let lo = |v: f64, o: f64| ((v - o) / res).floor() as isize - 1;
    let hi = |v: f64, o: f64| ((v - o) / res).floor() as isize + 1;
    for r in lo(a[1].min(b[1]), grid.origin[1]).max(0)..=hi(a[1].max(b[1]), grid.origin[1]).min(grid.height as isize - 1) {
        for c in lo(a[0].min(b[0]), grid.origin[0]).max(0)..=hi(a[0].max(b[0]), grid.origin[0]).min(grid.width as isize - 1) {
            let (c, r) = (c as usize, r as usize);
            if grid.get(c, r) != merlin_world::Cell::Occupied {
                continue;
            }
            let x0 = grid.origin[0] + c as f64 * res;
            let y0 = grid.origin[1] + r as f64 * res;
            // the segment's points a + t (b - a), t in [0, 1], inside [x0, x0+res] x [y0, y0+res]
            let (mut t0, mut t1) = (0.0f64, 1.0f64);
            let mut meets = true;
            for (p, d, lo, hi) in [(a[0], b[0] - a[0], x0, x0 + res), (a[1], b[1] - a[1], y0, y0 + res)] {
                if d == 0.0 {
                    meets &= p >= lo && p <= hi;
                } else {
                    let (u, v) = ((lo - p) / d, (hi - p) / d);
                    t0 = t0.max(u.min(v));
                    t1 = t1.min(u.max(v));
                }
            }
            if meets && t0 <= t1 {
                return Some((c, r));
            }
        }
    }
    None
}

fn guide_length(g: &merlin_planner::guide::Guide) -> f64 {
    g.path.windows(2).map(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1])).sum()
}

/// Every segment of the guide between `start` and `goal` stays off the grid's occupied cells.
fn assert_guide_off_walls(checker: &CollisionChecker, start: (f64, f64), goal: (f64, f64), what: &str) -> Option<f64> {
    let r = checker.footprint().inner_radius();
    let guide = merlin_planner::guide::Guide::new(checker, start, goal, r)?;
    let grid = checker.world().to_grid(0.1).unwrap();
    for w in guide.path.windows(2) {
        let (a, b) = ([w[0][0], w[0][1]], [w[1][0], w[1][1]]);
        assert!(
            crosses_occupied(&grid, a, b).is_none(),
            "{what}: guide segment {a:?} -> {b:?} crosses occupied cell {:?}",
            crosses_occupied(&grid, a, b)
        );
    }
    Some(guide_length(&guide))
}

#[test]
fn the_guide_never_crosses_a_wall_of_the_maze() {
    // MovingAI's maze at 0.1 m cells: corridors 32 cells wide, walls one cell thin, so a coarse
    // guide cell of 0.4 m may hold a wall between two free centres
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/maps/movingai");
    let map =
        merlin_maps::load(&dir.join("maze512-32-0.map"), merlin_maps::LoadOptions { cell_size: Some(0.1), ..Default::default() }).unwrap();
    let scen_path = dir.join("maze512-32-0.map.scen");
    let all = merlin_maps::scen::parse(&scen_path, &std::fs::read(&scen_path).unwrap()).unwrap();
    let robot = Robot::merlin();
    let checker = CollisionChecker::new(Arc::new(map.world), robot.collision_footprint());
    let mut guided = 0;
    for p in merlin_maps::scen::spread(&all, 20) {
        let (s, g) = (p.start.centre(p.height, 0.1), p.goal.centre(p.height, 0.1));
        let what = format!("maze line {}", p.line);
        if let Some(len) = assert_guide_off_walls(&checker, s, g, &what) {
            // a disc's path is no shorter than a point's 8-connected grid path, but for the
            // octile's detour over an any-angle line (at most 8 %)
            assert!(len >= 0.92 * p.optimal * 0.1, "{what}: guide {len:.1} m is shorter than the optimal {:.1} m", p.optimal * 0.1);
            guided += 1;
        }
    }
    assert!(guided >= 14, "only {guided} of 20 maze problems have a guide");
}

#[test]
fn the_guide_goes_through_the_door_of_a_one_pixel_wall() {
    // a 64 m x 12 m room at 5 cm cells split by a wall one cell thin at x = 32 m, with a 1 m door
    // at its top: from the left half to the right half the guide must take the door (the first
    // guide grid has cells of 0.5 m, whose centres 0.25 m either side of the wall clear the disc)
    use merlin_world::{Cell, OccupancyGrid};
    let (w, h, res) = (1280usize, 240usize, 0.05);
    let mut cells = vec![Cell::Free; w * h];
    for r in 0..h {
        let y = (r as f64 + 0.5) * res;
        if !(10.0..=11.0).contains(&y) {
            cells[r * w + 640] = Cell::Occupied;
        }
    }
    let grid = OccupancyGrid::new(w, h, res, [0.0, 0.0], cells).unwrap();
    let world = World::from_grid(grid, true).unwrap();
    let checker = CollisionChecker::new(Arc::new(world), Robot::merlin().collision_footprint());
    for (s, g) in [((26.0, 2.0), (38.0, 2.0)), ((31.6, 6.0), (32.5, 6.0)), ((3.0, 11.0), (61.0, 1.0))] {
        let len = assert_guide_off_walls(&checker, s, g, &format!("{s:?} -> {g:?}")).expect("the door is 1 m wide");
        // through the door at y in [10, 11]: at least the way up to it and down again
        let via_door = (32.0 - s.0).hypot(10.5 - s.1) + (g.0 - 32.0).hypot(10.5 - g.1);
        assert!(len >= 0.98 * via_door, "{s:?} -> {g:?}: guide {len:.2} m, through the door {via_door:.2} m");
    }
}

#[test]
fn the_guide_finds_a_door_the_footprint_just_fits() {
    // a 10 m x 6 m room at 5 cm cells split at x = 5 m by a wall one cell thin, with a door 0.75 m
    // wide: a 0.35 m disc fits (0.05 m to spare), but no cell centre is certainly 0.35 m clear by
    // the field's bound (up to a cell diagonal conservative); the guide must still find the door
    // (the office's passages for the paper's disc with bench-track's margin were that case)
    use merlin_world::{Cell, Footprint, OccupancyGrid};
    let (w, h, res) = (200usize, 120usize, 0.05);
    let mut cells = vec![Cell::Free; w * h];
    for r in 0..h {
        let y = (r as f64 + 0.5) * res;
        if !(2.6..=3.35).contains(&y) {
            cells[r * w + 100] = Cell::Occupied;
        }
    }
    let grid = OccupancyGrid::new(w, h, res, [0.0, 0.0], cells).unwrap();
    let world = World::from_grid(grid, true).unwrap();
    let checker = CollisionChecker::new(Arc::new(world), Footprint::Disc { radius: 0.35 });
    assert!(checker.is_valid(5.025, 2.975, 0.0), "the disc fits the door");
    let len = assert_guide_off_walls(&checker, (1.0, 3.0), (9.0, 3.0), "through the tight door").expect("a guide through the door");
    assert!(len < 8.5, "straight through the door: {len:.2} m");
}

/// Checks a returned trajectory against the vehicle model (eq. 1) by code of its own: every pair
/// of consecutive samples δt apart moves along the midpoint heading by v·δt and turns by
/// v·tan φ / l·δt; φ stays within its limit and, while moving, within its rate; speeds within
/// the robot's; the end lies in the goal region, heading tolerance included.
fn assert_obeys_the_model(planner: &Planner, problem: &Problem, traj: &merlin_planner::Trajectory, what: &str) {
    let robot = planner.robot();
    let samples = traj.samples(robot, planner.config().dt);
    let wrap = |a: f64| (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
    let mut moving = 0;
    for (i, w) in samples.windows(2).enumerate() {
        let (a, b) = (&w[0], &w[1]);
        let h = b.t - a.t;
        assert!(h >= -1e-12, "{what}: time runs back at sample {i}");
        assert!(b.phi.abs() <= robot.max_steer + 1e-9, "{what}: |φ| {} above the limit at sample {i}", b.phi);
        let v = b.v;
        assert!(v <= robot.v_max + 1e-9 && -v <= robot.reverse_speed() + 1e-9, "{what}: speed {v} at sample {i}");
        assert!(robot.reverse || v >= 0.0, "{what}: reverses at sample {i} without reverse gear");
        if h <= 1e-12 {
            // an instantaneous steering set (R_CR without servo time): the pose stays
            assert!((a.x - b.x).abs() < 1e-12 && (a.y - b.y).abs() < 1e-12, "{what}: jump at sample {i}");
            continue;
        }
        let theta_m = a.theta + wrap(b.theta - a.theta) / 2.0;
        // φ ramps linearly between samples: Simpson's rule on tan φ
        let phi_m = (a.phi + b.phi) / 2.0;
        let (ex, ey) = (v * h * theta_m.cos(), v * h * theta_m.sin());
        let eth = v / robot.wheelbase * h * (a.phi.tan() + 4.0 * phi_m.tan() + b.phi.tan()) / 6.0;
        let tol = 2e-4 + 2e-3 * v.abs() * h;
        assert!(
            (b.x - a.x - ex).abs() <= tol && (b.y - a.y - ey).abs() <= tol,
            "{what}: sample {i}: moved ({}, {}), model ({ex}, {ey})",
            b.x - a.x,
            b.y - a.y
        );
        let turned = wrap(b.theta - a.theta);
        if b.phi.abs() >= robot.max_steer - 1e-12 && (a.phi - b.phi).abs() > 1e-12 {
            // φ reached its limit inside the step (ramp, then hold): the turn lies between the
            // turns at the step's two steering angles, whatever the ramp's rate
            let (lo, hi) = (v / robot.wheelbase * h * a.phi.tan(), v / robot.wheelbase * h * b.phi.tan());
            assert!(
                turned >= lo.min(hi) - 1e-9 && turned <= lo.max(hi) + 1e-9,
                "{what}: sample {i}: turned {turned}, model in [{lo}, {hi}]"
            );
        } else {
            assert!((turned - eth).abs() <= 1e-7 + 1e-4 * eth.abs(), "{what}: sample {i}: turned {turned}, model {eth}");
        }
        if v != 0.0 {
            moving += 1;
            assert!(
                (b.phi - a.phi).abs() <= robot.max_steer_rate * h + 1e-9,
                "{what}: φ {} -> {} in {h} s while moving at sample {i}",
                a.phi,
                b.phi
            );
        }
    }
    assert!(moving > 10, "{what}: the trajectory hardly moves");
    let end = samples.last().unwrap();
    let g = &problem.goal;
    assert!((end.x - g.x).hypot(end.y - g.y) <= g.pos_tol + 1e-9, "{what}: ends outside the goal's position tolerance");
    if let Some(t) = g.yaw_tol {
        assert!(wrap(end.theta - g.theta).abs() <= t + 1e-9, "{what}: ends {} rad off the goal heading", wrap(end.theta - g.theta));
    }
}

#[test]
fn every_preset_obeys_the_vehicle_model_forward_and_reverse() {
    let mut checked = 0;
    for (preset_name, space) in [
        ("paper", ControlSpaceKind::Rc),
        ("paper", ControlSpaceKind::Rcr),
        ("default", ControlSpaceKind::Rc),
        ("rrt-star", ControlSpaceKind::Rc),
        ("hybrid-astar", ControlSpaceKind::Rc),
        ("hybrid-astar", ControlSpaceKind::Rcr),
    ] {
        for reverse in [false, true] {
            let mut cfg = preset(preset_name);
            cfg.control_space = space;
            // budgets in iterations, not seconds: a seeded search ends where it ends on any
            // machine (the paper's Rcr without reverse needs 75,527 on the office, 30-32 s here)
            cfg.time_limit = 600.0;
            cfg.max_iterations = 150_000;
            // RRT* on the urban scene, which it solves within a few thousand iterations
            let scene = if cfg.star.is_some() { "urban" } else { "office" };
            if cfg.star.is_some() {
                cfg.max_iterations = 6_000;
            }
            let (planner, problem) = scene_planner(scene, cfg.clone());
            let mut robot = planner.robot().clone();
            robot.reverse = reverse;
            let planner = Planner::new(robot, cfg, planner.checker().clone()).unwrap();
            let what = format!("{preset_name} {space:?} reverse={reverse} on {scene}");
            let out = planner.plan(&problem, 11);
            let traj = out.result.unwrap_or_else(|e| panic!("{what}: {e}"));
            assert_obeys_the_model(&planner, &problem, &traj, &what);
            checked += 1;
        }
    }
    // reversing out of the dead end: a trajectory with cusps
    let (planner, problem) = dead_end(true);
    let traj = planner.plan(&problem, 3).result.unwrap();
    assert!(traj.samples(planner.robot(), planner.config().dt).iter().any(|s| s.v < 0.0), "the dead end is left in reverse");
    assert_obeys_the_model(&planner, &problem, &traj, "dead end");
    // Hybrid-A* parks: arcs, lines and cusps
    let (planner, problem) = scene_planner("hard/parking", preset("hybrid-astar"));
    let traj = planner.plan(&problem, 1).result.unwrap();
    assert_obeys_the_model(&planner, &problem, &traj, "hybrid-astar parking");
    assert_eq!(checked, 12);
}

#[test]
fn reeds_shepp_and_dubins_lengths_equal_ompls() {
    // 10,000 random pose pairs, near and far, at two turning radii: merlin's shortest curve
    // against OMPL's ReedsSheppStateSpace / DubinsStateSpace distance (pip ompl), within 1e-6
    use merlin_planner::steer::{dubins, reeds_shepp};
    use rand::{RngExt, SeedableRng};
    let mut rng = rand::rngs::ChaCha8Rng::seed_from_u64(5);
    let mut lines = String::new();
    let mut ours = Vec::new();
    for i in 0..10_000 {
        let rho = if i % 2 == 0 { 0.52 } else { 1.5 };
        let reach = if i % 3 == 0 { 0.5 } else { 10.0 };
        let mut pose = || {
            (
                rng.random_range(-reach..reach),
                rng.random_range(-reach..reach),
                rng.random_range(-std::f64::consts::PI..std::f64::consts::PI),
            )
        };
        let (a, b) = (pose(), pose());
        let rs = reeds_shepp::paths(a, b, rho).first().map_or(f64::NAN, |c| c.length());
        let du = dubins::paths(a, b, rho).first().map_or(f64::NAN, |c| c.length());
        ours.push((rs, du, a, b, rho));
        lines.push_str(&format!("{rho:?} {:?} {:?} {:?} {:?} {:?} {:?}\n", a.0, a.1, a.2, b.0, b.1, b.2));
    }
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/ompl_curves.py");
    let mut child = std::process::Command::new("python3")
        .arg(&script)
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .spawn()
        .expect("python3 runs");
    use std::io::Write;
    child.stdin.take().unwrap().write_all(lines.as_bytes()).unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success(), "OMPL's script failed (pip install ompl==2.0.1)");
    let text = String::from_utf8(out.stdout).unwrap();
    let rows: Vec<&str> = text.lines().collect();
    assert_eq!(rows.len(), ours.len(), "one OMPL row per pair");
    let mut worst = (0.0f64, 0.0f64);
    for (row, (rs, du, a, b, rho)) in rows.iter().zip(&ours) {
        let v: Vec<f64> = row.split_whitespace().map(|x| x.parse().unwrap()).collect();
        for (name, mine, theirs, w) in [("Reeds-Shepp", *rs, v[0], &mut worst.0), ("Dubins", *du, v[1], &mut worst.1)] {
            let rel = (mine - theirs).abs() / theirs.max(1e-9);
            *w = w.max(rel);
            assert!(rel <= 1e-6, "{name} {a:?} -> {b:?} at rho {rho}: merlin {mine}, OMPL {theirs}");
        }
    }
    println!("largest relative difference to OMPL: Reeds-Shepp {:.1e}, Dubins {:.1e}", worst.0, worst.1);
}

/// Two rooms joined by a door 0.5 m wide (MERLIN's width plus 0.2 m) in a wall at x = 5..5.2,
/// MERLIN with a 0.1 m margin (its own plus the planning node's extra margin), standing in the
/// door a little off its middle, as a localised pose would put it.
fn in_the_door() -> (Planner, Problem) {
    let scene = Scene {
        bounds: Bounds { xmin: 0.0, xmax: 10.0, ymin: 0.0, ymax: 6.0 },
        obstacles: vec![
            Obstacle::Rect { cx: 5.1, cy: 1.375, w: 0.2, h: 2.75, angle: 0.0 },
            Obstacle::Rect { cx: 5.1, cy: 4.625, w: 0.2, h: 2.75, angle: 0.0 },
        ],
    };
    let world = Arc::new(World::from_scene(&scene, Some(0.025)).unwrap());
    let mut robot = Robot::merlin();
    robot.safety_margin = 0.1;
    let checker = CollisionChecker::new(world, robot.collision_footprint());
    let mut cfg = preset("default");
    cfg.time_limit = 600.0;
    cfg.max_iterations = 20_000;
    let problem =
        Problem { start: State::new(4.95, 3.03, 0.06, 0.0), goal: Goal { x: 8.0, y: 4.0, theta: 0.0, pos_tol: 0.3, yaw_tol: Some(0.3) } };
    (Planner::new(robot, cfg, checker).unwrap(), problem)
}

#[test]
fn a_start_within_the_margin_is_planned_from_with_the_margin_growing_back() {
    let (planner, problem) = in_the_door();
    assert!(matches!(planner.validate_problem(&problem), Err(merlin_planner::Failure::StartInCollision(..))), "in the margin");
    let length = 1.0;
    let relieved = planner.relieved(&problem, length).expect("the real footprint is free");
    let m = relieved.start_margin.expect("relief at the start");
    assert!((0.0..0.1).contains(&m), "free with {m} m of the 0.1 m margin");
    assert_eq!(relieved.goal_margin, None);
    let traj = relieved.planner.plan(&problem, 1).result.expect("planned out of the door");
    let samples = traj.samples(planner.robot(), planner.config().dt);
    let (s0, start) = (samples[0], problem.start);
    assert!((s0.x - start.x).abs() < 1e-9 && (s0.y - start.y).abs() < 1e-9, "the plan starts where the robot stands");
    let real = CollisionChecker::new(planner.checker().world().clone(), planner.robot().footprint);
    let full = planner.checker();
    let mut beyond = 0;
    for s in &samples {
        assert!(real.is_valid(s.x, s.y, s.theta), "the real footprint never touches: {s:?}");
        if (s.x - start.x).hypot(s.y - start.y) > length {
            assert!(full.is_valid(s.x, s.y, s.theta), "the full margin beyond {length} m of the start: {s:?}");
            beyond += 1;
        }
    }
    assert!(beyond > samples.len() / 3, "the way beyond the zone is checked: {beyond} of {} samples", samples.len());
    // beside the wall 1.6 m from the start, 9 cm short of it: free for the real footprint and any
    // smaller margin, refused with the full margin that applies beyond the zone (seen failing with
    // a zone ten times as long)
    let (x, y) = (5.0 - 0.375 - 0.09, 1.5);
    assert!(real.is_valid(x, y, 0.0) && !full.is_valid(x, y, 0.0));
    assert!(!relieved.planner.checker().is_valid(x, y, 0.0), "the relief ends {length} m from the start");
    // the real footprint in the wall: refused, whatever the margins
    let stuck = Problem { start: State::new(4.95, 2.8, 0.0, 0.0), ..problem };
    assert!(matches!(planner.relieved(&stuck, length), Err(merlin_planner::Failure::StartInCollision(..))));
}

#[test]
fn a_goal_within_the_margin_is_planned_to_with_the_real_footprint_near_it() {
    let (planner, _) = in_the_door();
    // the other way round: from the right room into the door
    let problem = Problem {
        start: State::new(8.0, 4.0, std::f64::consts::PI, 0.0),
        goal: Goal { x: 4.95, y: 3.03, theta: std::f64::consts::PI, pos_tol: 0.05, yaw_tol: Some(0.1) },
    };
    assert!(matches!(planner.validate_problem(&problem), Err(merlin_planner::Failure::GoalInCollision(..))));
    let relieved = planner.relieved(&problem, 1.0).expect("the real footprint is free at the goal");
    assert!(relieved.goal_margin.is_some() && relieved.start_margin.is_none());
    let traj = relieved.planner.plan(&problem, 2).result.expect("planned into the door");
    let end = *traj.samples(planner.robot(), planner.config().dt).last().unwrap();
    assert!((end.x - 4.95).hypot(end.y - 3.03) <= 0.05 + 1e-9, "ends in the goal region: {end:?}");
    // a goal inside the wall stays refused
    let walled = Problem { goal: Goal { x: 5.1, y: 1.0, ..problem.goal }, ..problem };
    assert!(matches!(planner.relieved(&walled, 1.0), Err(merlin_planner::Failure::GoalInCollision(..))));
}

#[test]
fn with_the_approach_a_plan_ends_on_the_goal_pose_itself() {
    // the office's goal region is 0.5 m and 45 degrees wide: found plans end anywhere in it;
    // with the approach, on the pose, every state free and the model obeyed, forward and reverse
    let (mut off_without, mut straight) = (0, 0);
    for (preset_name, reverse, seeds) in
        [("default", false, 1..6), ("default", true, 1..4), ("hybrid-astar", true, 1..2), ("paper", false, 1..3)]
    {
        for seed in seeds {
            let mut cfg = preset(preset_name);
            cfg.time_limit = 600.0;
            cfg.max_iterations = 150_000;
            let (planner, problem) = scene_planner("office", cfg.clone());
            let mut robot = planner.robot().clone();
            robot.reverse = reverse;
            let plain = Planner::new(robot.clone(), cfg.clone(), planner.checker().clone()).unwrap();
            cfg.finish = Some(merlin_planner::config::Finish::new(5.0, 1.2));
            let planner = Planner::new(robot, cfg, planner.checker().clone()).unwrap();
            let what = format!("{preset_name} reverse={reverse} seed {seed}");
            let (dt, g) = (planner.config().dt, problem.goal);
            let before = plain.plan(&problem, seed).result.unwrap_or_else(|e| panic!("{what}: {e}")).end_state(plain.robot(), dt);
            let off =
                (before.x - g.x).hypot(before.y - g.y) > 0.01 || merlin_planner::state::wrap_angle(before.theta - g.theta).abs() > 0.01;
            off_without += usize::from(off);
            let out = planner.plan(&problem, seed);
            let traj = out.result.unwrap_or_else(|e| panic!("{what}: {e}"));
            let end = traj.end_state(planner.robot(), dt);
            let turned = merlin_planner::state::wrap_angle(end.theta - g.theta);
            assert!(out.stats.finished, "{what}: not made to end on the pose");
            assert!((end.x - g.x).hypot(end.y - g.y) < 1e-3 && turned.abs() < 1e-3, "{what}: ends at {end:?}, {turned} rad off");
            assert_obeys_the_model(&planner, &problem, &traj, &what);
            let samples = traj.samples(planner.robot(), dt);
            for s in &samples {
                assert!(planner.checker().is_valid(s.x, s.y, s.theta), "{what}: state {s:?} collides");
            }
            // straight into the pose: 1.2 m where there is room, at least 0.4 m
            let into = |l: f64| {
                let last = samples.iter().rev().take_while(|s| (s.x - g.x).hypot(s.y - g.y) < l - 1e-6).collect::<Vec<_>>();
                last.len() > 3
                    && last.iter().all(|s| s.phi.abs() < 1e-9 && merlin_planner::state::wrap_angle(s.theta - g.theta).abs() < 1e-9)
            };
            assert!(into(0.4), "{what}: not straight into the pose");
            straight += usize::from(into(0.8));
        }
    }
    println!("of 11 plans, {straight} end with 0.8 m or more straight into the pose, {off_without} end off the pose without the approach");
    assert!(straight >= 9, "{straight} of 11 plans end with 0.8 m straight into the pose");
    assert!(off_without >= 8, "without the approach the plans end off the pose ({off_without} of 11)");
}
