//! Criterion benchmarks of the planner's inner loop: the exact nearest-neighbour query under η
//! (kiddo k-d tree against the brute-force scan, side by side) and one ExtendWhileValid expansion
//! on the office scene.

use std::path::Path;
use std::sync::Arc;

use std::hint::black_box;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use merlin_planner::control::Control;
use merlin_planner::nn::{NearestNeighbors, brute_force_nearest};
use merlin_planner::{Goal, Metric, Planner, PlannerConfig, Robot, State};
use merlin_world::{CollisionChecker, Footprint};
use rand::rngs::ChaCha8Rng;
use rand::{RngExt, SeedableRng};

fn random_state(rng: &mut ChaCha8Rng) -> State {
    State::new(
        rng.random_range(0.0..100.0),
        rng.random_range(0.0..100.0),
        rng.random_range(-std::f64::consts::PI..std::f64::consts::PI),
        rng.random_range(-0.52..0.52),
    )
}

fn nearest(c: &mut Criterion) {
    let mut g = c.benchmark_group("nearest");
    let metric = Metric::default();
    for n in [1_000usize, 10_000, 50_000] {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let states: Vec<State> = (0..n).map(|_| random_state(&mut rng)).collect();
        let mut nn = NearestNeighbors::new(metric);
        for s in &states {
            nn.add(*s);
        }
        let queries: Vec<State> = (0..256).map(|_| random_state(&mut rng)).collect();
        let mut i = 0;
        g.bench_with_input(BenchmarkId::new("kd_tree", n), &n, |b, _| {
            b.iter(|| {
                i = (i + 1) % queries.len();
                black_box(nn.nearest(&queries[i]))
            })
        });
        g.bench_with_input(BenchmarkId::new("brute_force", n), &n, |b, _| {
            b.iter(|| {
                i = (i + 1) % queries.len();
                black_box(brute_force_nearest(&states, &metric, &queries[i]))
            })
        });
    }
    g.finish();
}

/// The tree piled into a 3 × 3 m pocket of a 100 m map, queried from everywhere: the case where
/// the single embedding-nearest node bounds the exact ball badly.
fn nearest_pocket(c: &mut Criterion) {
    let mut g = c.benchmark_group("nearest_pocket");
    let metric = Metric::default();
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let states: Vec<State> = (0..5_000)
        .map(|_| {
            let s = random_state(&mut rng);
            State { x: 40.0 + s.x * 0.03, y: 40.0 + s.y * 0.03, ..s }
        })
        .collect();
    let mut nn = NearestNeighbors::new(metric);
    for s in &states {
        nn.add(*s);
    }
    let queries: Vec<State> = (0..256).map(|_| random_state(&mut rng)).collect();
    let mut i = 0;
    for start in [1usize, 4, 16] {
        g.bench_with_input(BenchmarkId::new("kd_tree_start", start), &start, |b, &start| {
            b.iter(|| {
                i = (i + 1) % queries.len();
                black_box(nn.nearest_from(&queries[i], start))
            })
        });
    }
    g.bench_function("brute_force", |b| {
        b.iter(|| {
            i = (i + 1) % queries.len();
            black_box(brute_force_nearest(&states, &metric, &queries[i]))
        })
    });
    g.finish();
}

fn extension(c: &mut Criterion) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let map = merlin_maps::load(&root.join("config/scenes/office.json"), merlin_maps::LoadOptions::default()).unwrap();
    #[derive(serde::Deserialize)]
    struct F {
        planner: PlannerConfig,
    }
    let cfg = toml::from_str::<F>(&std::fs::read_to_string(root.join("config/planner/paper.toml")).unwrap()).unwrap().planner;
    let robot = Robot { footprint: Footprint::Disc { radius: 0.25 }, reverse: false, safety_margin: 0.0, ..Robot::merlin() };
    let planner = Planner::new(robot, cfg, CollisionChecker::new(Arc::new(map.world), Footprint::Disc { radius: 0.25 })).unwrap();
    let from = State::new(1.5, 2.2, 0.0, 0.0);
    let goal = Goal { x: 11.2, y: 15.2, theta: 0.0, pos_tol: 0.5, yaw_tol: Some(0.785) };
    let mut stats = Default::default();
    let mut g = c.benchmark_group("extend_3s");
    g.bench_function("rc_ramp", |b| {
        b.iter(|| black_box(planner.extend(&from, Control::Rc { v: 0.8, vs: 0.3 }, 3.0, &goal, true, &mut stats)))
    });
    g.bench_function("rc_arc", |b| {
        b.iter(|| black_box(planner.extend(&from, Control::Rc { v: 0.8, vs: 0.0 }, 3.0, &goal, true, &mut stats)))
    });
    g.bench_function("rcr_servo", |b| {
        b.iter(|| black_box(planner.extend(&from, Control::Rcr { v: 0.8, steer: 0.2 }, 3.0, &goal, true, &mut stats)))
    });
    g.finish();
}

criterion_group!(benches, nearest, nearest_pocket, extension);
criterion_main!(benches);
