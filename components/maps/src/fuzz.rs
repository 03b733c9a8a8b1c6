//! Fuzzing entry points: each feeds arbitrary bytes to one loader, the whole way a file goes
//! (parse, then build the grid and the world the planner would use), and must return, never
//! panic, for any input. The cargo-fuzz targets in `components/fuzz` call them, and so does the
//! corpus replay in `tests/fuzz_replay.rs` that runs in CI.
//!
//! Inputs that would make a loader allocate without bound are refused by the loaders themselves
//! (e.g. [`crate::map_server::MAX_PIXELS`]); a world is only built for grids of at most
//! [`MAX_FUZZ_CELLS`] cells, so that one execution stays short.

use std::path::Path;

use merlin_world::World;

use crate::{map_server, movingai, scen, scene};

/// Largest grid the entry points turn into a world (its distance field is the slow part).
pub const MAX_FUZZ_CELLS: usize = 1 << 16;

fn path(name: &str) -> &Path {
    Path::new(name)
}

/// A merlin scene `.json`: parsed, its world and robot built.
pub fn scene_json(data: &[u8]) {
    if let Ok(f) = scene::parse(path("fuzz.json"), data) {
        let _ = World::from_scene(&f.scene(), None);
        if let Some(r) = f.robot {
            let robot = r.to_robot(&merlin_planner::Robot::merlin());
            let _ = robot.validate();
        }
    }
}

/// A map_server `.yaml`: parsed, then applied to a fixed 8 x 8 image (its thresholds, modes and
/// origin are what the YAML decides).
pub fn map_yaml(data: &[u8]) {
    if let Ok(meta) = map_server::parse_yaml(path("fuzz.yaml"), data) {
        let mut pgm = b"P5 8 8 255\n".to_vec();
        pgm.extend((0..64u32).map(|i| (i * 4) as u8));
        if let Ok(img) = map_server::decode_image(path("fuzz.pgm"), &pgm)
            && let Ok(grid) = map_server::to_grid(path("fuzz.yaml"), &meta, &img)
        {
            let _ = World::from_grid(grid, true);
        }
    }
}

/// A PGM or PNG map image: decoded, then turned into a grid with a fixed trinary YAML.
pub fn map_image(data: &[u8]) {
    if let Ok(img) = map_server::decode_image(path("fuzz.pgm"), data) {
        let yaml = b"image: fuzz.pgm\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n";
        if let Ok(meta) = map_server::parse_yaml(path("fuzz.yaml"), yaml)
            && let Ok(grid) = map_server::to_grid(path("fuzz.yaml"), &meta, &img)
            && grid.width * grid.height <= MAX_FUZZ_CELLS
        {
            let _ = World::from_grid(grid, true);
        }
    }
}

/// A MovingAI `.map` with 0.5 m cells.
pub fn movingai_map(data: &[u8]) {
    if let Ok(grid) = movingai::parse(path("fuzz.map"), data, 0.5)
        && grid.width * grid.height <= MAX_FUZZ_CELLS
    {
        let _ = World::from_grid(grid, true);
    }
}

/// A MovingAI `.scen`: parsed, a selection spread over it, every cell's centre computed.
pub fn movingai_scen(data: &[u8]) {
    if let Ok(problems) = scen::parse(path("fuzz.scen"), data) {
        for p in scen::spread(&problems, 7) {
            let _ = (p.start.centre(p.height, 0.5), p.goal.centre(p.height, 0.5));
        }
    }
}
