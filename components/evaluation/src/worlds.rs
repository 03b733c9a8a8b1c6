//! Worlds that differ from the map, from a seed: the simulation's ground truth for `merlin run
//! --world` while the planner keeps the plain map. Each variant moves one piece of furniture by
//! 0.4 m, turns one by 15-35°, removes one, and adds a 0.5 m box near the way planned on the map
//! (within 0.3 m of it, between a quarter and three quarters of its length). Furniture is, in a
//! scene, an obstacle tagged desk, table or cabinet; in an occupancy map (map_server YAML), a
//! blob of occupied cells at most 3 m across that touches neither the map's edge nor another blob.
//! A variant is kept only when MERLIN can still reach the goal in it with its margins (planned on
//! the true world); otherwise the next sub-seed is drawn. So every variant is solvable, and the
//! robot must find out how by itself.

use std::f64::consts::PI;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::{Context, Result, anyhow};
use merlin_planner::{Goal, Planner, Problem, Robot, State};
use merlin_world::{Cell, CollisionChecker, OccupancyGrid, World};

use crate::scene::Endpoints;
use rand::rngs::ChaCha8Rng;
use rand::{RngExt, SeedableRng};
use serde_json::{Value, json};

/// Tags of the scene obstacles that count as furniture.
const FURNITURE: &[&str] = &["desk", "table", "cabinet"];

/// The largest blob of an occupancy map that counts as furniture [m].
const BLOB_MAX: f64 = 3.0;

/// Sub-seeds tried for one variant before giving up.
const TRIES: u64 = 20;

/// A world that differs from its map.
#[derive(Debug, Clone)]
pub struct Variant {
    /// The world.
    pub world: VariantWorld,
    /// What differs, for a person.
    pub changes: Vec<String>,
}

/// A variant's world, in the map's own format.
#[derive(Debug, Clone, PartialEq)]
pub enum VariantWorld {
    /// A scene file's JSON.
    Scene(Value),
    /// An occupancy grid, written as map_server YAML + PGM.
    Grid(OccupancyGrid),
}

impl Variant {
    /// Writes the world to `dir` as `STEM.json` (a scene) or `STEM.yaml` + `STEM.pgm` (a map);
    /// returns the file `merlin run --world` takes.
    pub fn write(&self, dir: &Path, stem: &str) -> Result<PathBuf> {
        match &self.world {
            VariantWorld::Scene(v) => {
                let p = dir.join(format!("{stem}.json"));
                std::fs::write(&p, serde_json::to_string_pretty(v)?).with_context(|| format!("{}: cannot write", p.display()))?;
                Ok(p)
            }
            VariantWorld::Grid(g) => {
                let (yaml, pgm) = (dir.join(format!("{stem}.yaml")), dir.join(format!("{stem}.pgm")));
                let mut image = format!("P5\n{} {}\n255\n", g.width, g.height).into_bytes();
                // map_server rows run top down; the grid's row 0 is the bottom
                for r in (0..g.height).rev() {
                    image.extend(g.cells[r * g.width..(r + 1) * g.width].iter().map(|c| match c {
                        Cell::Free => 254u8,
                        Cell::Occupied => 0,
                        Cell::Unknown => 205,
                    }));
                }
                std::fs::write(&pgm, image).with_context(|| format!("{}: cannot write", pgm.display()))?;
                let text = format!(
                    "image: {stem}.pgm\nresolution: {}\norigin: [{}, {}, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n",
                    g.resolution, g.origin[0], g.origin[1]
                );
                std::fs::write(&yaml, text).with_context(|| format!("{}: cannot write", yaml.display()))?;
                Ok(yaml)
            }
        }
    }
}

/// The robot the variants must stay solvable for: MERLIN as the planning node plans for it (its
/// default extra margin and steering reserve).
fn robot() -> Robot {
    let mut r = Robot::merlin();
    r.safety_margin += merlin_planning::EXTRA_MARGIN;
    r.max_steer -= merlin_planning::STEER_RESERVE;
    r
}

/// A plan in `world` with MERLIN: the way, or why there is none.
fn plan(world: World, e: &Endpoints, seed: u64) -> Result<Vec<(f64, f64)>> {
    plan_timed(world, e, seed).map(|(way, ..)| way)
}

/// A way's points, the time of each on the plan's timeline [s] and the heading there [rad].
type TimedWay = (Vec<(f64, f64)>, Vec<f64>, Vec<f64>);

/// [`plan`] with the time of each of its points on the plan's timeline.
fn plan_timed(world: World, e: &Endpoints, seed: u64) -> Result<TimedWay> {
    let r = robot();
    let mut cfg = merlin_presets::planner("default", None)?;
    cfg.time_limit = 600.0;
    cfg.max_iterations = 50_000;
    let planner = Planner::new(r.clone(), cfg, CollisionChecker::new(Arc::new(world), r.collision_footprint()))?;
    let g = e.goal;
    let problem = Problem {
        start: State::new(e.start.x, e.start.y, e.start.theta, 0.0),
        goal: Goal { pos_tol: g.pos_tol * 0.5, yaw_tol: g.yaw_tol.map(|t| t * 0.5), ..g },
    };
    let traj = planner.plan(&problem, seed).result.map_err(|f| anyhow!("{f}"))?;
    let samples = traj.samples(planner.robot(), planner.config().dt);
    Ok((samples.iter().map(|p| (p.x, p.y)).collect(), samples.iter().map(|p| p.t).collect(), samples.iter().map(|p| p.theta).collect()))
}

fn world_of(path: &Path, w: &VariantWorld) -> Result<World> {
    match w {
        VariantWorld::Scene(v) => {
            let file = merlin_maps::scene::parse(path, &serde_json::to_vec(v)?)?;
            World::from_scene(&file.scene(), None).map_err(|e| anyhow!("{}: {e}", path.display()))
        }
        VariantWorld::Grid(g) => World::from_grid(g.clone(), true).map_err(|e| anyhow!("{}: {e}", path.display())),
    }
}

/// The map at `path` as a variant's starting point.
fn base_of(path: &Path) -> Result<VariantWorld> {
    if path.extension().is_some_and(|e| e == "json") {
        let text = std::fs::read_to_string(path).with_context(|| format!("{}: cannot read", path.display()))?;
        return Ok(VariantWorld::Scene(serde_json::from_str(&text).with_context(|| format!("{}: not JSON", path.display()))?));
    }
    let loaded = merlin_maps::load(path, merlin_maps::LoadOptions { unknown_is_obstacle: true, cell_size: None })?;
    Ok(VariantWorld::Grid(loaded.world.to_grid(0.05).map_err(|e| anyhow!("{}: {e}", path.display()))?))
}

/// Variant `seed` of the map at `path` (a scene `.json` or a map_server `.yaml`), solvable from
/// `e.start` to `e.goal` (the planner aims at half the goal's tolerances, as the planning node does).
pub fn vary(path: &Path, e: &Endpoints, seed: u64) -> Result<Variant> {
    let base = base_of(path)?;
    let way = plan(world_of(path, &base)?, e, seed).with_context(|| format!("{}: no plan on the map itself", path.display()))?;
    let mut last = String::new();
    for k in 0..TRIES {
        let mut rng = ChaCha8Rng::seed_from_u64(seed.wrapping_mul(1000).wrapping_add(k));
        let (world, changes) = match &base {
            VariantWorld::Scene(v) => changed_scene(v, &way, &mut rng).map(|(s, c)| (VariantWorld::Scene(s), c))?,
            VariantWorld::Grid(g) => changed_grid(g, &way, &mut rng).map(|(g, c)| (VariantWorld::Grid(g), c))?,
        };
        match plan(world_of(path, &world)?, e, seed) {
            Ok(_) => return Ok(Variant { world, changes }),
            Err(err) => last = format!("{err} after {}", changes.join("; ")),
        }
    }
    Err(anyhow!("{}: seed {seed}: no solvable variant in {TRIES} tries (last: {last})", path.display()))
}

/// Where the box goes: near the way, between its first and last quarter, 0.3 m either side.
fn box_place(way: &[(f64, f64)], rng: &mut ChaCha8Rng) -> (f64, f64, f64) {
    let n = way.len();
    let i = rng.random_range(n / 4..(3 * n / 4).max(n / 4 + 1)).min(n - 1);
    let ((px, py), (qx, qy)) = (way[i], way[(i + 1).min(n - 1)]);
    let normal = (qy - py).atan2(qx - px) + PI / 2.0;
    let off = rng.random_range(-0.3..0.3);
    (px + off * normal.cos(), py + off * normal.sin(), rng.random_range(0.0..PI / 2.0))
}

fn turn_angle(rng: &mut ChaCha8Rng) -> f64 {
    rng.random_range(15f64..35.0).to_radians() * if rng.random_bool(0.5) { 1.0 } else { -1.0 }
}

/// Three different indices of `0..n`.
fn three(n: usize, rng: &mut ChaCha8Rng) -> [usize; 3] {
    let mut pick: Vec<usize> = (0..n).collect();
    [0, 1, 2].map(|_| pick.remove(rng.random_range(0..pick.len())))
}

fn num(o: &Value, k: &str) -> f64 {
    o[k].as_f64().unwrap_or(0.0)
}

fn changed_scene(base: &Value, way: &[(f64, f64)], rng: &mut ChaCha8Rng) -> Result<(Value, Vec<String>)> {
    let mut scene = base.clone();
    let obstacles = scene["obstacles"].as_array_mut().ok_or_else(|| anyhow!("obstacles: not a list"))?;
    let furniture: Vec<usize> = (0..obstacles.len())
        .filter(|&i| obstacles[i]["tag"].as_str().is_some_and(|t| FURNITURE.contains(&t)) && obstacles[i]["type"] == "rect")
        .collect();
    if furniture.len() < 3 {
        return Err(anyhow!("obstacles: {} pieces of furniture (tagged {FURNITURE:?}), 3 needed", furniture.len()));
    }
    let [m, t, r] = three(furniture.len(), rng).map(|i| furniture[i]);
    let describe = |o: &Value| format!("{} at ({:.1}, {:.1})", o["tag"].as_str().unwrap_or("?"), num(o, "cx"), num(o, "cy"));
    let mut changes = Vec::new();
    let a = rng.random_range(0.0..2.0 * PI);
    changes.push(format!("{} moved by 0.4 m towards {:.0}°", describe(&obstacles[m]), a.to_degrees()));
    obstacles[m]["cx"] = json!(num(&obstacles[m], "cx") + 0.4 * a.cos());
    obstacles[m]["cy"] = json!(num(&obstacles[m], "cy") + 0.4 * a.sin());
    let turn = turn_angle(rng);
    changes.push(format!("{} turned by {:.0}°", describe(&obstacles[t]), turn.to_degrees()));
    obstacles[t]["angle"] = json!(num(&obstacles[t], "angle") + turn);
    changes.push(format!("{} removed", describe(&obstacles[r])));
    obstacles.remove(r);
    let (bx, by, angle) = box_place(way, rng);
    changes.push(format!("a 0.5 m box added at ({bx:.2}, {by:.2})"));
    obstacles.push(json!({"type": "rect", "cx": bx, "cy": by, "w": 0.5, "h": 0.5, "angle": angle, "tag": "box (not on the map)"}));
    let name = scene["name"].as_str().unwrap_or("scene").to_string();
    scene["name"] = json!(format!("{name}-variant"));
    scene["description"] = json!(format!("{name} as the robot finds it: {}", changes.join("; ")));
    Ok((scene, changes))
}

/// The occupied blobs (8-connected) of `g` that count as furniture: their cells.
fn blobs(g: &OccupancyGrid) -> Vec<Vec<(usize, usize)>> {
    let (w, h) = (g.width, g.height);
    let mut seen = vec![false; w * h];
    let mut out = Vec::new();
    let max_cells = (BLOB_MAX / g.resolution).ceil() as usize;
    for start in 0..w * h {
        if seen[start] || g.cells[start] != Cell::Occupied {
            continue;
        }
        let mut blob = Vec::new();
        let mut stack = vec![start];
        seen[start] = true;
        while let Some(k) = stack.pop() {
            let (c, r) = (k % w, k / w);
            blob.push((c, r));
            for dr in -1i64..=1 {
                for dc in -1i64..=1 {
                    let (cc, rr) = (c as i64 + dc, r as i64 + dr);
                    if cc >= 0 && rr >= 0 && (cc as usize) < w && (rr as usize) < h {
                        let n = rr as usize * w + cc as usize;
                        if !seen[n] && g.cells[n] == Cell::Occupied {
                            seen[n] = true;
                            stack.push(n);
                        }
                    }
                }
            }
        }
        let (c0, c1) = (blob.iter().map(|p| p.0).min().unwrap(), blob.iter().map(|p| p.0).max().unwrap());
        let (r0, r1) = (blob.iter().map(|p| p.1).min().unwrap(), blob.iter().map(|p| p.1).max().unwrap());
        let edge = c0 == 0 || r0 == 0 || c1 + 1 == w || r1 + 1 == h;
        if !edge && c1 - c0 < max_cells && r1 - r0 < max_cells {
            out.push(blob);
        }
    }
    out
}

/// Centre of a blob [m].
fn centre(g: &OccupancyGrid, blob: &[(usize, usize)]) -> (f64, f64) {
    let n = blob.len() as f64;
    let (sx, sy) = blob.iter().fold((0.0, 0.0), |(x, y), &(c, r)| {
        let [cx, cy] = g.cell_center(c, r);
        (x + cx, y + cy)
    });
    (sx / n, sy / n)
}

/// The cells of `blob` moved by (dx, dy) [m] and turned by `angle` about its centre.
fn transformed(g: &OccupancyGrid, blob: &[(usize, usize)], dx: f64, dy: f64, angle: f64) -> Vec<(usize, usize)> {
    let (ox, oy) = centre(g, blob);
    let inside: std::collections::HashSet<(usize, usize)> = blob.iter().copied().collect();
    let reach = blob.iter().map(|&(c, r)| {
        let [x, y] = g.cell_center(c, r);
        (x - ox).hypot(y - oy)
    });
    let reach = reach.fold(0.0, f64::max) + g.resolution;
    let (s, c) = angle.sin_cos();
    let mut out = Vec::new();
    let (Some((c0, r0)), Some((c1, r1))) =
        (g.clamped_cell_of(ox + dx - reach, oy + dy - reach), g.clamped_cell_of(ox + dx + reach, oy + dy + reach))
    else {
        return out;
    };
    // every target cell whose centre, turned and moved back, falls in the blob
    for r in r0..=r1 {
        for col in c0..=c1 {
            let [x, y] = g.cell_center(col, r);
            let (ux, uy) = (x - ox - dx, y - oy - dy);
            let (bx, by) = (ox + c * ux + s * uy, oy - s * ux + c * uy);
            if g.cell_of(bx, by).is_some_and(|k| inside.contains(&k)) {
                out.push((col, r));
            }
        }
    }
    out
}

fn changed_grid(base: &OccupancyGrid, way: &[(f64, f64)], rng: &mut ChaCha8Rng) -> Result<(OccupancyGrid, Vec<String>)> {
    let mut g = base.clone();
    let found = blobs(&g);
    if found.len() < 3 {
        return Err(anyhow!("{} blobs of at most {BLOB_MAX} m that touch nothing (furniture), 3 needed", found.len()));
    }
    let [m, t, r] = three(found.len(), rng).map(|i| &found[i]);
    let w = g.width;
    let set = |g: &mut OccupancyGrid, cells: &[(usize, usize)], to: Cell| cells.iter().for_each(|&(c, r)| g.cells[r * w + c] = to);
    let mut changes = Vec::new();
    let describe = |b: &[(usize, usize)]| {
        let (x, y) = centre(base, b);
        format!("the object at ({x:.1}, {y:.1})")
    };
    let a = rng.random_range(0.0..2.0 * PI);
    let moved = transformed(&g, m, 0.4 * a.cos(), 0.4 * a.sin(), 0.0);
    set(&mut g, m, Cell::Free);
    set(&mut g, &moved, Cell::Occupied);
    changes.push(format!("{} moved by 0.4 m towards {:.0}°", describe(m), a.to_degrees()));
    let turn = turn_angle(rng);
    let turned = transformed(&g, t, 0.0, 0.0, turn);
    set(&mut g, t, Cell::Free);
    set(&mut g, &turned, Cell::Occupied);
    changes.push(format!("{} turned by {:.0}°", describe(t), turn.to_degrees()));
    set(&mut g, r, Cell::Free);
    changes.push(format!("{} removed", describe(r)));
    let (bx, by, angle) = box_place(way, rng);
    let (s, c) = angle.sin_cos();
    let (Some((c0, r0)), Some((c1, r1))) = (g.clamped_cell_of(bx - 0.4, by - 0.4), g.clamped_cell_of(bx + 0.4, by + 0.4)) else {
        return Err(anyhow!("the box at ({bx:.2}, {by:.2}) is not a place"));
    };
    for row in r0..=r1 {
        for col in c0..=c1 {
            let [x, y] = g.cell_center(col, row);
            let (u, v) = (c * (x - bx) + s * (y - by), -s * (x - bx) + c * (y - by));
            if u.abs() <= 0.25 && v.abs() <= 0.25 {
                g.cells[row * w + col] = Cell::Occupied;
            }
        }
    }
    changes.push(format!("a 0.5 m box added at ({bx:.2}, {by:.2})"));
    Ok((g, changes))
}

/// A place along the way with room for a crossing.
#[derive(Debug, Clone, Copy)]
struct Place {
    /// How far along the way [m].
    along: f64,
    /// Its index among the way's points.
    index: usize,
    /// The point of the way.
    at: (f64, f64),
    /// Where the person starts and ends.
    from: (f64, f64),
    to: (f64, f64),
}

/// The person of a crossing variant [m].
const PERSON_RADIUS: f64 = 0.25;
/// How far either side of the way a crossing starts and ends [m].
const CROSSING_HALF: f64 = 1.2;
/// A person starts walking within this of the robot's heading (the sensor sees ±90°) [rad].
const VIEW_HALF: f64 = 80.0 * PI / 180.0;

/// Crossing variant `seed` of the scene at `path`: the scene itself with a person (a disc of
/// 0.25 m) walking at 0.3-0.7 m/s across the way planned on it, square to it, from up to 1.2 m on
/// one side (at least 0.5 m) to 1.2 m on the other, at a point between 1 m along the way and 40 % of it; both ends
/// and the walk clear of the scene's obstacles, the end at least 0.75 m from every part of the
/// way. It is timed to reach the way 1-3 s before the robot would on the plan's own timeline
/// (the movers' clock and the plan's both start at the robot's first motion, and the robot is
/// never ahead of its plan), so it crosses ahead of the robot instead of walking into its side.
pub fn crossing(path: &Path, e: &Endpoints, seed: u64) -> Result<Variant> {
    let VariantWorld::Scene(base) = base_of(path)? else {
        return Err(anyhow!("{}: crossings are written into scenes (.json) only", path.display()));
    };
    let world = world_of(path, &VariantWorld::Scene(base.clone()))?;
    let (way, times, headings) =
        plan_timed(world.clone(), e, seed).with_context(|| format!("{}: no plan on the map itself", path.display()))?;
    let along: Vec<f64> = std::iter::once(0.0)
        .chain(way.windows(2).scan(0.0, |s, w| {
            *s += (w[1].0 - w[0].0).hypot(w[1].1 - w[0].1);
            Some(*s)
        }))
        .collect();
    let total = along.last().copied().unwrap_or(0.0);
    let clear =
        |x: f64, y: f64, room: f64| world.field.at(x, y).is_some_and(|d| d - world.field.slack() > room) && !world.point_blocked(x, y);
    // every place along the way with room for a crossing (every 0.1 m, from either side)
    let mut places: Vec<Place> = Vec::new();
    for (i, w) in way.windows(2).enumerate() {
        let (p, q) = (w[0], w[1]);
        let len = (q.0 - p.0).hypot(q.1 - p.1);
        let s = along[i + 1];
        if len < 1e-9 || s < 1.0f64.min(total * 0.4) || s > total * 0.4 || places.last().is_some_and(|pl| s - pl.along < 0.1) {
            continue;
        }
        let (nx, ny) = (-(q.1 - p.1) / len, (q.0 - p.0) / len);
        for side in [1.0, -1.0] {
            let from = (q.0 + side * CROSSING_HALF * nx, q.1 + side * CROSSING_HALF * ny);
            let to = (q.0 - side * CROSSING_HALF * nx, q.1 - side * CROSSING_HALF * ny);
            let walk_clear = (0..=30).all(|j| {
                let f = j as f64 / 30.0;
                clear(from.0 + f * (to.0 - from.0), from.1 + f * (to.1 - from.1), PERSON_RADIUS + 0.05)
            });
            let end_aside = way.iter().all(|w| (w.0 - to.0).hypot(w.1 - to.1) > PERSON_RADIUS + 0.5);
            if walk_clear && end_aside {
                places.push(Place { along: s, index: i + 1, at: q, from, to });
            }
        }
    }
    if places.is_empty() {
        return Err(anyhow!("{}: no place along the way has room for a crossing", path.display()));
    }
    // a place the person can reach in time: it starts walking at or after the robot's first
    // motion (a crossing the robot would meet sooner is drawn again), where the robot's range
    // sensor sees it then by the plan's timeline (one stepping out behind the robot's shoulder
    // and walking into its side is not a crossing of its way: nothing on the robot sees it)
    let seen = |at: f64, p: (f64, f64)| {
        let i = times.partition_point(|&t| t < at).min(way.len() - 1);
        let bearing = (p.1 - way[i].1).atan2(p.0 - way[i].0);
        merlin_planner::state::wrap_angle(bearing - headings[i]).abs() <= VIEW_HALF
    };
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let drawn = (0..200).find_map(|_| {
        let pl = places[rng.random_range(0..places.len())];
        let speed = rng.random_range(0.3..=0.7);
        let ahead = rng.random_range(1.0..=3.0);
        // at the way `ahead` seconds before the robot would be; when it could not have walked the
        // whole 1.2 m by then, it starts nearer (at least 0.5 m off the way) at the first motion
        let reach = times[pl.index] - ahead;
        let approach = (reach * speed).min(CROSSING_HALF);
        let f = approach / CROSSING_HALF;
        let from = (pl.at.0 + f * (pl.from.0 - pl.at.0), pl.at.1 + f * (pl.from.1 - pl.at.1));
        let start = reach - approach / speed;
        (approach >= 0.5 && seen(start, from)).then_some((pl, from, speed, ahead, start))
    });
    let Some((Place { along: s, at: q, to, .. }, from, speed, ahead, start)) = drawn else {
        return Err(anyhow!("{}: seed {seed}: no place along the way the person reaches ahead of the robot", path.display()));
    };
    let mut scene = base.clone();
    let mover = json!({ "radius": PERSON_RADIUS, "speed": speed, "path": [[from.0, from.1], [to.0, to.1]], "start": start });
    scene["movers"] = json!([mover]);
    let change = format!(
        "a person crosses the way {s:.1} m along it at ({:.2}, {:.2}), {speed:.2} m/s, starting {start:.1} s after the robot first moves ({ahead:.1} s ahead of the plan; {} places had room)",
        q.0,
        q.1,
        places.len()
    );
    Ok(Variant { world: VariantWorld::Scene(scene), changes: vec![change] })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn office() -> (PathBuf, Endpoints) {
        let p = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../config/scenes/office.json"));
        let goal = Goal { x: 11.2, y: 15.2, theta: 0.0, pos_tol: 0.5, yaw_tol: Some(std::f64::consts::FRAC_PI_4) };
        (p, Endpoints { start: State::new(1.5, 2.2, 0.0, 0.0), goal })
    }

    #[test]
    fn scene_variants_differ_from_the_map_are_solvable_and_reproducible() {
        let (p, e) = office();
        let a = vary(&p, &e, 3).unwrap();
        assert_eq!(a.world, vary(&p, &e, 3).unwrap().world, "the same seed, the same world");
        assert_eq!(a.changes.len(), 4, "{:?}", a.changes);
        let VariantWorld::Scene(s) = &a.world else { panic!() };
        let base: Value = serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
        let n = |s: &Value| s["obstacles"].as_array().unwrap().len();
        assert_eq!(n(s), n(&base), "one removed, one added");
        assert_ne!(vary(&p, &e, 4).unwrap().world, a.world, "another seed, another world");
        assert!(plan(world_of(&p, &a.world).unwrap(), &e, 1).is_ok(), "solvable on the true world");
    }

    #[test]
    fn a_crossing_is_the_scene_with_a_person_walking_across_the_way_and_reads_back() {
        let (p, e) = office();
        let a = crossing(&p, &e, 3).unwrap();
        assert_eq!(a.world, crossing(&p, &e, 3).unwrap().world, "the same seed, the same crossing");
        assert_ne!(crossing(&p, &e, 4).unwrap().world, a.world);
        let VariantWorld::Scene(s) = &a.world else { panic!() };
        let dir = tempfile::tempdir().unwrap();
        let file = merlin_maps::scene::parse(&p, serde_json::to_string(s).unwrap().as_bytes()).unwrap();
        let m = &file.movers[0];
        assert!((0.3..=0.7).contains(&m.speed) && m.radius == PERSON_RADIUS, "{m:?}");
        let [a0, a1] = [m.path[0], m.path[1]];
        let walk = (a1[0] - a0[0]).hypot(a1[1] - a0[1]);
        assert!((CROSSING_HALF + 0.5 - 1e-9..=2.0 * CROSSING_HALF + 1e-9).contains(&walk), "{walk}");
        let base: Value = serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
        assert_eq!(s["obstacles"], base["obstacles"], "the furniture as on the map");
        assert!(a.write(dir.path(), "x").is_ok());
        assert!(crossing(Path::new("config/maps/nav2/smoothers_world.yaml"), &e, 1).is_err(), "scenes only");
    }

    #[test]
    fn map_variants_move_turn_and_remove_blobs_and_read_back() {
        let p = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../config/maps/nav2/smoothers_world.yaml"));
        let goal = Goal { x: 3.58, y: 13.43, theta: std::f64::consts::PI, pos_tol: 0.5, yaw_tol: Some(std::f64::consts::FRAC_PI_4) };
        let e = Endpoints { start: State::new(13.58, 1.43, 1.57, 0.0), goal };
        let VariantWorld::Grid(base) = base_of(&p).unwrap() else { panic!() };
        assert_eq!(blobs(&base).len(), 3, "a cross, the ellipse, the x (the other cross touches the outer wall)");
        let v = vary(&p, &e, 1).unwrap();
        let VariantWorld::Grid(g) = &v.world else { panic!() };
        assert_eq!(blobs(g).len(), 3 - 1 + 1, "one removed, the box added: {:?}", v.changes);
        assert_ne!(g.cells, base.cells);
        let dir = tempfile::tempdir().unwrap();
        let file = v.write(dir.path(), "world-1").unwrap();
        let back = merlin_maps::load(&file, merlin_maps::LoadOptions { unknown_is_obstacle: true, cell_size: None }).unwrap();
        assert_eq!(back.world.to_grid(0.05).unwrap().cells, g.cells, "written and read back alike");
    }
}
