//! Worlds that differ from the map, from a seed: the simulation's ground truth for `merlin run
//! --world` while the planner keeps the plain scene as its map. Each variant of a scene moves one
//! piece of furniture (an obstacle tagged desk, table or cabinet) by 0.4 m, turns one by 15-35°,
//! removes one, and adds a 0.5 m box near the way planned on the map (within 0.3 m of it, between
//! a quarter and three quarters of its length). A variant is kept only when MERLIN can still reach
//! the goal in it with its margins (planned on the true world); otherwise the next sub-seed is
//! drawn. So every variant is solvable, and the robot must find out how by itself.

use std::f64::consts::PI;
use std::path::Path;
use std::sync::Arc;

use anyhow::{Context, Result, anyhow};
use merlin_planner::{Goal, Planner, Problem, Robot, State};
use merlin_world::{CollisionChecker, World};
use rand::rngs::ChaCha8Rng;
use rand::{RngExt, SeedableRng};
use serde_json::{Value, json};

/// Tags of the obstacles that count as furniture.
const FURNITURE: &[&str] = &["desk", "table", "cabinet"];

/// Sub-seeds tried for one variant before giving up.
const TRIES: u64 = 20;

/// A world that differs from its map.
#[derive(Debug, Clone)]
pub struct Variant {
    /// The scene file's JSON.
    pub scene: Value,
    /// What differs, for a person.
    pub changes: Vec<String>,
}

/// The robot the variants must stay solvable for: MERLIN with the planning node's margins.
fn robot() -> Robot {
    let mut r = Robot::merlin();
    r.safety_margin += 0.05;
    r.max_steer -= 0.05;
    r
}

/// A plan on `scene` (its own start and goal) with MERLIN: the way, or why there is none.
fn plan(path: &Path, scene: &Value, seed: u64) -> Result<Vec<(f64, f64)>> {
    let text = serde_json::to_vec(scene)?;
    let file = merlin_maps::scene::parse(path, &text)?;
    let world = Arc::new(World::from_scene(&file.scene(), None).map_err(|e| anyhow!("{}: {e}", path.display()))?);
    let r = robot();
    let mut cfg = merlin_presets::planner("default", None)?;
    cfg.time_limit = 600.0;
    cfg.max_iterations = 200_000;
    let planner = Planner::new(r.clone(), cfg, CollisionChecker::new(world, r.collision_footprint()))?;
    let (s, g) = (file.start, file.goal);
    let problem = Problem {
        start: State::new(s.x, s.y, s.theta, 0.0),
        goal: Goal { x: g.x, y: g.y, theta: g.theta, pos_tol: g.pos_tol * 0.5, yaw_tol: g.yaw_tol.map(|t| t * 0.5) },
    };
    let traj = planner.plan(&problem, seed).result.map_err(|f| anyhow!("{f}"))?;
    Ok(traj.samples(planner.robot(), planner.config().dt).iter().map(|p| (p.x, p.y)).collect())
}

fn num(o: &Value, k: &str) -> f64 {
    o[k].as_f64().unwrap_or(0.0)
}

/// Variant `seed` of the scene at `path`.
pub fn vary(path: &Path, seed: u64) -> Result<Variant> {
    let text = std::fs::read_to_string(path).with_context(|| format!("{}: cannot read", path.display()))?;
    let base: Value = serde_json::from_str(&text).with_context(|| format!("{}: not JSON", path.display()))?;
    let way = plan(path, &base, seed).with_context(|| format!("{}: no plan on the map itself", path.display()))?;
    let mut last = String::new();
    for k in 0..TRIES {
        let mut rng = ChaCha8Rng::seed_from_u64(seed.wrapping_mul(1000).wrapping_add(k));
        let (scene, changes) = changed(&base, &way, &mut rng)?;
        match plan(path, &scene, seed) {
            Ok(_) => return Ok(Variant { scene, changes }),
            Err(e) => last = format!("{e} after {}", changes.join("; ")),
        }
    }
    Err(anyhow!("{}: seed {seed}: no solvable variant in {TRIES} tries (last: {last})", path.display()))
}

fn changed(base: &Value, way: &[(f64, f64)], rng: &mut ChaCha8Rng) -> Result<(Value, Vec<String>)> {
    let mut scene = base.clone();
    let obstacles = scene["obstacles"].as_array_mut().ok_or_else(|| anyhow!("obstacles: not a list"))?;
    let furniture: Vec<usize> = (0..obstacles.len())
        .filter(|&i| obstacles[i]["tag"].as_str().is_some_and(|t| FURNITURE.contains(&t)) && obstacles[i]["type"] == "rect")
        .collect();
    if furniture.len() < 3 {
        return Err(anyhow!("obstacles: {} pieces of furniture (tagged {FURNITURE:?}), 3 needed", furniture.len()));
    }
    // three different pieces: moved, turned, removed
    let mut pick = furniture.clone();
    let mut chosen = Vec::new();
    for _ in 0..3 {
        chosen.push(pick.remove(rng.random_range(0..pick.len())));
    }
    let mut changes = Vec::new();
    let describe = |o: &Value| format!("{} at ({:.1}, {:.1})", o["tag"].as_str().unwrap_or("?"), num(o, "cx"), num(o, "cy"));
    let a = rng.random_range(0.0..2.0 * PI);
    let moved = &mut obstacles[chosen[0]];
    changes.push(format!("{} moved by 0.4 m towards {:.0}°", describe(moved), a.to_degrees()));
    moved["cx"] = json!(num(moved, "cx") + 0.4 * a.cos());
    moved["cy"] = json!(num(moved, "cy") + 0.4 * a.sin());
    let turn = rng.random_range(15f64..35.0).to_radians() * if rng.random_bool(0.5) { 1.0 } else { -1.0 };
    let turned = &mut obstacles[chosen[1]];
    changes.push(format!("{} turned by {:.0}°", describe(turned), turn.to_degrees()));
    turned["angle"] = json!(num(turned, "angle") + turn);
    changes.push(format!("{} removed", describe(&obstacles[chosen[2]])));
    obstacles.remove(chosen[2]);
    // a box near the way planned on the map, away from the start and the goal
    let n = way.len();
    let i = rng.random_range(n / 4..(3 * n / 4).max(n / 4 + 1));
    let (px, py) = way[i.min(n - 1)];
    let (qx, qy) = way[(i + 1).min(n - 1)];
    let normal = (qy - py).atan2(qx - px) + PI / 2.0;
    let off = rng.random_range(-0.3..0.3);
    let (bx, by) = (px + off * normal.cos(), py + off * normal.sin());
    let angle = rng.random_range(0.0..PI / 2.0);
    changes.push(format!("a 0.5 m box added at ({bx:.2}, {by:.2})"));
    obstacles.push(json!({"type": "rect", "cx": bx, "cy": by, "w": 0.5, "h": 0.5, "angle": angle, "tag": "box (not on the map)"}));
    let name = scene["name"].as_str().unwrap_or("scene").to_string();
    scene["name"] = json!(format!("{name}-variant"));
    scene["description"] = json!(format!("{name} as the robot finds it: {}", changes.join("; ")));
    Ok((scene, changes))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn variants_differ_from_the_map_are_solvable_and_reproducible() {
        let office = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../../config/scenes/office.json"));
        let a = vary(office, 3).unwrap();
        let b = vary(office, 3).unwrap();
        assert_eq!(a.scene, b.scene, "the same seed, the same world");
        assert_eq!(a.changes.len(), 4, "{:?}", a.changes);
        let base: Value = serde_json::from_str(&std::fs::read_to_string(office).unwrap()).unwrap();
        let n = |s: &Value| s["obstacles"].as_array().unwrap().len();
        assert_eq!(n(&a.scene), n(&base), "one removed, one added");
        assert_ne!(vary(office, 4).unwrap().scene, a.scene, "another seed, another world");
        assert!(plan(office, &a.scene, 1).is_ok(), "solvable on the true world");
    }
}
