//! Criterion benchmark of the global search (`merlin_localisation::search`), what a global start
//! and a lost filter pay once a second: the AWS small warehouse (14 × 21 m at 5 cm, 85,000 free
//! cells: 5,300 lattice positions × 72 headings) and the office scene (14 × 17 m), each with a
//! 181-beam scan over 180° cast in the world at (about) bench-loc's start, beside one correction of 5,000
//! particles (a global start's first update) for scale.

use std::hint::black_box;
use std::path::Path;

use criterion::{Criterion, criterion_group, criterion_main};
use merlin_localisation::filter::Beam;
use merlin_localisation::{LikelihoodField, LocalisationConfig, ParticleFilter, search};
use merlin_world::World;

/// The world of a map file (relative to this crate).
fn world(path: &str) -> World {
    merlin_maps::load(Path::new(path), merlin_maps::LoadOptions { unknown_is_obstacle: true, cell_size: None }).unwrap().world
}

/// 181 beams over 180° from (x, y, θ), up to 6 m; those without a return left out, as the node does.
fn scan(world: &World, (x, y, theta): (f64, f64, f64)) -> Vec<Beam> {
    (0..181)
        .map(|i| -std::f64::consts::FRAC_PI_2 + std::f64::consts::PI * i as f64 / 180.0)
        .filter_map(|angle| merlin_bridge::sim::cast(world, x, y, theta + angle, 6.0).map(|range| Beam { angle, range }))
        .collect()
}

fn global_search(c: &mut Criterion) {
    let cfg = LocalisationConfig::default();
    let mut g = c.benchmark_group("global_search");
    g.sample_size(20);
    for (name, path, at) in [
        ("aws_warehouse", "../../config/maps/aws_small_warehouse/map.yaml", (1.58, -8.93, std::f64::consts::PI)),
        ("office", "../../config/scenes/office.json", (1.5, 2.2, 0.0)),
    ] {
        let w = world(path);
        let field = LikelihoodField::new(&w.to_grid(0.05).unwrap(), &cfg, cfg.sigma_hit_global, 6.0);
        let beams = scan(&w, at);
        g.bench_function(format!("{name}_search"), |b| b.iter(|| black_box(search(&field, black_box(&beams), &cfg))));
        g.bench_function(format!("{name}_correct_5000_particles"), |b| {
            let mut f = ParticleFilter::new(cfg);
            f.init_global(&field);
            b.iter(|| black_box(f.correct(&field, &field, black_box(&beams))))
        });
    }
    g.finish();
}

criterion_group!(benches, global_search);
criterion_main!(benches);
