//! `merlin plan` on real maps (Nav2 map_server PGM, AWS RoboMaker PNG), with MERLIN's
//! rectangular footprint, re-checked independently: the footprint sampled every centimetre, at
//! every trajectory state and at poses interpolated every 2 cm between them, against the grid.

mod common;

use merlin_maps::LoadOptions;
use merlin_world::Cell;
use merlin_world::world::Geometry;
use serde_json::Value;

fn check_map_plan(map: &str, start: &str, goal: &str, extra: &[&str]) {
    let mut args = vec!["--map", map, "--start", start, "--goal", goal, "--seed", "3", "--time-limit", "900", "--max-iterations", "200000"];
    args.extend_from_slice(extra);
    let (code, rep) = common::plan_json(&args);
    assert_eq!(code, 0, "{map}: {}", rep["reason"]);
    let cell = extra.iter().position(|a| *a == "--cell-size").map(|i| extra[i + 1].parse().unwrap());
    let loaded = merlin_maps::load(&common::root().join(map), LoadOptions { unknown_is_obstacle: true, cell_size: cell }).unwrap();
    let Geometry::Grid { grid, .. } = &loaded.world.geometry else { panic!("a grid") };
    // points covering the (rectangular) footprint every 1 cm, edges included
    let pts = common::footprint_points(&rep);
    let traj = rep["trajectory"].as_array().unwrap();
    let f = |p: &Value, k: &str| p[k].as_f64().unwrap();
    // every state, and poses interpolated between consecutive states at most 2 cm apart
    let mut checked = 0;
    for w in traj.windows(2) {
        let (a, b) = (&w[0], &w[1]);
        let dth = (f(b, "theta") - f(a, "theta") + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
        let len = (f(b, "x") - f(a, "x")).hypot(f(b, "y") - f(a, "y"));
        let n = ((len / 0.02).ceil() as usize).max(1);
        for i in 0..=n {
            let u = i as f64 / n as f64;
            let (sx, sy, th) = (f(a, "x") + u * (f(b, "x") - f(a, "x")), f(a, "y") + u * (f(b, "y") - f(a, "y")), f(a, "theta") + u * dth);
            let (sn, cs) = th.sin_cos();
            for &(px, py) in &pts {
                let (x, y) = (sx + cs * px - sn * py, sy + sn * px + cs * py);
                let c = grid.cell_of(x, y).unwrap_or_else(|| panic!("{map}: footprint leaves the map at ({x}, {y})"));
                assert_eq!(grid.get(c.0, c.1), Cell::Free, "{map}: footprint point ({x:.3}, {y:.3}) in a non-free cell");
            }
            checked += 1;
        }
    }
    assert!(checked > traj.len(), "{map}: the re-check ran");
    let g: Vec<f64> = goal.split(',').map(|v| v.parse().unwrap()).collect();
    let last = traj.last().unwrap();
    assert!(((f(last, "x") - g[0]).powi(2) + (f(last, "y") - g[1]).powi(2)).sqrt() <= 0.5 + 1e-9);
}

#[test]
fn plans_on_nav2_smoothers_world() {
    check_map_plan("config/maps/nav2/smoothers_world.yaml", "13.58,1.43,1.57", "3.58,13.43,3.14", &[]);
}

#[test]
fn plans_on_aws_small_warehouse_png() {
    check_map_plan("config/maps/aws_small_warehouse/map.yaml", "1.58,-8.93,3.14", "-4.42,9.08,1.57", &[]);
}

#[test]
fn plans_on_movingai_berlin() {
    // bucket-60 problem of Berlin_0_256.map.scen: (46, 127) -> (243, 72) in MovingAI (column, row
    // from the top), i.e. cell centres (46.5, 128.5) -> (243.5, 183.5) at 1 m cells; heading free
    check_map_plan("config/maps/movingai/Berlin_0_256.map", "46.5,128.5,0", "243.5,183.5,0", &["--cell-size", "1.0", "--yaw-tol", "-1"]);
}

#[test]
fn plans_through_a_large_building_with_thin_walls_and_one_metre_doors() {
    // 120 m x 80 m at 5 cm (3.8 M cells), 15 cm walls, 1 m doors: config/maps/generated
    check_map_plan("config/maps/generated/building.yaml", "5,5,0", "115,75,0", &[]);
}
