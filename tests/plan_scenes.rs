//! `merlin plan` on the three paper scenes, checked from the outside: the JSON contract, the
//! density of the trajectory, the goal, and an independent collision check at a finer step that
//! implements the scene rule of `config/scenes/FORMAT.md` directly.

mod common;

use serde_json::Value;

struct Shape {
    rect: bool,
    cx: f64,
    cy: f64,
    w: f64,
    h: f64,
    angle: f64,
    r: f64,
}

/// Distance from a point to a scene obstacle, written from FORMAT.md (not merlin's code).
fn dist(s: &Shape, x: f64, y: f64) -> f64 {
    if s.rect {
        let (c, sn) = (s.angle.cos(), s.angle.sin());
        let (dx, dy) = (x - s.cx, y - s.cy);
        let u = ((c * dx + sn * dy).abs() - s.w / 2.0).max(0.0);
        let v = ((-sn * dx + c * dy).abs() - s.h / 2.0).max(0.0);
        (u * u + v * v).sqrt()
    } else {
        (((x - s.cx).powi(2) + (y - s.cy).powi(2)).sqrt() - s.r).max(0.0)
    }
}

fn load_scene(name: &str) -> (Value, Vec<Shape>) {
    let text = std::fs::read_to_string(common::root().join("config/scenes").join(format!("{name}.json"))).unwrap();
    let v: Value = serde_json::from_str(&text).unwrap();
    let shapes = v["obstacles"]
        .as_array()
        .unwrap()
        .iter()
        .map(|o| Shape {
            rect: o["type"] == "rect",
            cx: o["cx"].as_f64().unwrap(),
            cy: o["cy"].as_f64().unwrap(),
            w: o["w"].as_f64().unwrap_or(0.0),
            h: o["h"].as_f64().unwrap_or(0.0),
            angle: o["angle"].as_f64().unwrap_or(0.0),
            r: o["r"].as_f64().unwrap_or(0.0),
        })
        .collect();
    (v, shapes)
}

fn check_scene_plan(name: &str, preset: &str) {
    let path = format!("config/scenes/{name}.json");
    // an iteration budget and no practical time limit: the outcome does not depend on the
    // machine's speed or load
    let (code, rep) =
        common::plan_json(&["--map", &path, "--preset", preset, "--seed", "7", "--time-limit", "900", "--max-iterations", "200000"]);
    assert_eq!(code, 0, "{name}/{preset}: {}", rep["reason"]);
    assert_eq!(rep["found"], true);
    for k in ["l_t", "c_r", "a_s", "d_p", "d_s", "length", "cusps", "min_clearance", "nodes", "iterations"] {
        assert!(rep["metrics"][k].is_number(), "{name}: metrics.{k} missing: {}", rep["metrics"]);
    }
    assert!(rep["robot"]["wheelbase"].as_f64().unwrap() > 0.0);
    assert!(rep["robot"]["footprint"].as_array().unwrap().len() >= 3);
    let (scene, shapes) = load_scene(name);
    let r = scene["robot"]["radius"].as_f64().unwrap_or(0.25);
    let b = &scene["bounds"];
    let (x0, x1, y0, y1) =
        (b["xmin"].as_f64().unwrap(), b["xmax"].as_f64().unwrap(), b["ymin"].as_f64().unwrap(), b["ymax"].as_f64().unwrap());
    let dt = rep["dt"].as_f64().unwrap();
    let traj = rep["trajectory"].as_array().unwrap();
    assert!(traj.len() > 10);
    let f = |p: &Value, k: &str| p[k].as_f64().unwrap();
    let start = &scene["start"];
    assert!((f(&traj[0], "x") - f(start, "x")).abs() < 1e-9 && (f(&traj[0], "y") - f(start, "y")).abs() < 1e-9);
    let last = traj.last().unwrap();
    let g = &scene["goal"];
    let gd = ((f(last, "x") - f(g, "x")).powi(2) + (f(last, "y") - f(g, "y")).powi(2)).sqrt();
    assert!(gd <= f(g, "pos_tol") + 1e-9, "{name}: ends {gd} m from the goal");
    assert!((gd - rep["metrics"]["a_s"].as_f64().unwrap()).abs() < 1e-9);
    let robot = &scene["robot"];
    let (max_steer, max_rate, v_max) = (f(robot, "max_steer"), f(robot, "max_steer_rate"), f(robot, "v_max"));
    let mut worst = f64::INFINITY;
    for w in traj.windows(2) {
        let (a, c) = (&w[0], &w[1]);
        let step = f(c, "t") - f(a, "t");
        assert!(step <= dt + 1e-9, "{name}: samples {step} s apart, dt is {dt}");
        // drivable by the scene's robot: forward only, speed and steering within their limits,
        // steering continuous at no more than its rate limit
        assert!(f(c, "v") >= 0.0 && f(c, "v") <= v_max + 1e-9, "{name}: speed {} at t = {}", f(c, "v"), f(c, "t"));
        assert!(f(c, "phi").abs() <= max_steer + 1e-9, "{name}: steering {} beyond the limit", f(c, "phi"));
        let dphi = (f(c, "phi") - f(a, "phi")).abs();
        assert!(dphi <= max_rate * step + 1e-9, "{name}: steering jumps {dphi} rad in {step} s at t = {}", f(c, "t"));
        // independent check on a finer grid: 1 cm along the straight segment between samples
        let len = ((f(c, "x") - f(a, "x")).powi(2) + (f(c, "y") - f(a, "y")).powi(2)).sqrt();
        let n = (len / 0.01).ceil().max(1.0) as usize;
        for i in 0..=n {
            let s = i as f64 / n as f64;
            let (x, y) = (f(a, "x") + s * (f(c, "x") - f(a, "x")), f(a, "y") + s * (f(c, "y") - f(a, "y")));
            let clear = shapes.iter().map(|o| dist(o, x, y)).fold(f64::INFINITY, f64::min) - r;
            worst = worst.min(clear);
            assert!(x - r >= x0 && x + r <= x1 && y - r >= y0 && y + r <= y1, "{name}: ({x}, {y}) leaves the bounds");
        }
    }
    // The chord between two samples may cut an arc's inside by at most v*dt^2*kappa/8 (< 0.2 mm
    // here); the planner's own check at the samples is exact, so allow that much.
    assert!(worst > -2e-4, "{name}/{preset}: the re-check finds a penetration of {} m", -worst);
}

#[test]
fn default_preset_plans_on_the_three_scenes() {
    for s in ["office", "urban", "landscape"] {
        check_scene_plan(s, "default");
    }
}

#[test]
fn paper_preset_plans_on_the_landscape() {
    // the paper's algorithm needs 10^4-10^5 iterations on the other two scenes (see the README's
    // benchmarks); the landscape keeps the test short
    check_scene_plan("landscape", "paper");
}

#[test]
fn same_seed_same_trajectory_bit_for_bit() {
    // an iteration budget that ends the search long before the (huge) time limit
    let run = |seed: &str| -> Value {
        let out = common::merlin(&[
            "plan",
            "--json",
            "--map",
            "config/scenes/urban.json",
            "--seed",
            seed,
            "--max-iterations",
            "200000",
            "--time-limit",
            "1000",
        ]);
        serde_json::from_slice(&out.stdout).unwrap()
    };
    let (a, b, c) = (run("11"), run("11"), run("12"));
    assert_eq!(a["found"], true, "{}", a["reason"]);
    assert_eq!(a["trajectory"], b["trajectory"]);
    assert_eq!(a["edges"], b["edges"]);
    assert_eq!(a["metrics"]["iterations"], b["metrics"]["iterations"]);
    assert_eq!(c["found"], true, "{}", c["reason"]);
    assert_ne!(a["edges"], c["edges"], "another seed gives another tree");
}

/// `merlin plan` on a hard scene (MERLIN's rectangle, reverse allowed), checked from the outside:
/// the footprint (the JSON's polygon, margin included) sampled every centimetre at every state
/// and between states every 2 cm against the obstacles of FORMAT.md and the bounds; speed,
/// steering and its rate within MERLIN's limits; the end inside the goal region, heading too.
fn check_hard_scene(name: &str, preset: &str) -> Value {
    let path = format!("config/scenes/hard/{name}.json");
    let (code, rep) =
        common::plan_json(&["--map", &path, "--preset", preset, "--seed", "5", "--time-limit", "900", "--max-iterations", "300000"]);
    assert_eq!(code, 0, "{name}/{preset}: {}", rep["reason"]);
    let (scene, shapes) = load_scene(&format!("hard/{name}"));
    let pts = common::footprint_points(&rep);
    let b = &scene["bounds"];
    let (x0, x1, y0, y1) =
        (b["xmin"].as_f64().unwrap(), b["xmax"].as_f64().unwrap(), b["ymin"].as_f64().unwrap(), b["ymax"].as_f64().unwrap());
    let f = |p: &Value, k: &str| p[k].as_f64().unwrap();
    let robot = &rep["robot"];
    let traj = rep["trajectory"].as_array().unwrap();
    let wrap = |a: f64| (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
    let mut checked = 0;
    for w in traj.windows(2) {
        let (a, c) = (&w[0], &w[1]);
        let step = f(c, "t") - f(a, "t");
        assert!(
            f(c, "v") <= f(robot, "v_max") + 1e-9 && -f(c, "v") <= f(robot, "v_reverse_max") + 1e-9,
            "{name}/{preset}: speed {}",
            f(c, "v")
        );
        assert!(f(c, "phi").abs() <= f(robot, "max_steer") + 1e-9, "{name}/{preset}: steering {}", f(c, "phi"));
        if f(c, "v") != 0.0 {
            let dphi = (f(c, "phi") - f(a, "phi")).abs();
            assert!(dphi <= f(robot, "max_steer_rate") * step + 1e-9, "{name}/{preset}: steering jumps {dphi} rad while moving");
        }
        let dth = wrap(f(c, "theta") - f(a, "theta"));
        let len = (f(c, "x") - f(a, "x")).hypot(f(c, "y") - f(a, "y"));
        let n = ((len / 0.02).ceil() as usize).max(1);
        for i in 0..=n {
            let u = i as f64 / n as f64;
            let (sx, sy, th) = (f(a, "x") + u * (f(c, "x") - f(a, "x")), f(a, "y") + u * (f(c, "y") - f(a, "y")), f(a, "theta") + u * dth);
            let (sn, cs) = th.sin_cos();
            for &(px, py) in &pts {
                let (x, y) = (sx + cs * px - sn * py, sy + sn * px + cs * py);
                assert!(
                    x >= x0 - 1e-9 && x <= x1 + 1e-9 && y >= y0 - 1e-9 && y <= y1 + 1e-9,
                    "{name}/{preset}: footprint leaves the bounds at ({x}, {y})"
                );
                // dist is 0 inside an obstacle; the planner keeps its margin (5 cm) around the real
                // footprint, far more than the chord between two states cuts off an arc
                let clear = shapes.iter().map(|o| dist(o, x, y)).fold(f64::INFINITY, f64::min);
                assert!(clear > 0.0, "{name}/{preset}: footprint point ({x:.3}, {y:.3}) inside an obstacle");
            }
            checked += 1;
        }
    }
    assert!(checked > traj.len(), "{name}/{preset}: the re-check ran");
    let last = traj.last().unwrap();
    let g = &scene["goal"];
    assert!((f(last, "x") - f(g, "x")).hypot(f(last, "y") - f(g, "y")) <= f(g, "pos_tol") + 1e-9, "{name}/{preset}: misses the goal");
    assert!(wrap(f(last, "theta") - f(g, "theta")).abs() <= f(g, "yaw_tol") + 1e-9, "{name}/{preset}: misses the goal heading");
    rep
}

#[test]
fn hard_scenes_are_solved_by_the_default_rrt_and_hybrid_astar() {
    // parallel parking into twice the car's length, a K-turn in a corridor narrower than the
    // turning circle, a dead end to reverse out of, 0.85 m aisles, a zig-zag the guide's disc
    // passes more easily than the car
    for name in ["parking", "k-turn", "dead-end", "aisles", "guide-trap"] {
        for preset in ["default", "hybrid-astar"] {
            let rep = check_hard_scene(name, preset);
            if name == "k-turn" || name == "parking" {
                assert!(rep["metrics"]["cusps"].as_u64().unwrap() >= 1, "{name}/{preset}: no cusp: {}", rep["metrics"]);
            }
            // the stage times of a plan
            for k in ["load_seconds", "distance_field_seconds", "guide_seconds", "search_seconds", "shortcut_seconds"] {
                assert!(rep["stats"][k].as_f64().is_some_and(|v| v >= 0.0), "{name}/{preset}: stats.{k}: {}", rep["stats"]);
            }
        }
    }
}
