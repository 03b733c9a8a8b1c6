//! Criterion benchmark of the live map's update per scan, the target case: a 360-beam
//! scan into a 20 x 20 m grid at 5 cm (400 x 400 cells), the robot in the middle. Two scenes: an
//! open hall (every beam without return: each clears 8 m, 160 cells, the most work a scan can
//! be), and a ring of posts 3 m away (hits and short rays). Each iteration inserts the scan,
//! clears the footprint, takes the changed rectangle and builds its update message, as the node
//! does once per scan.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use merlin_interfaces::{Header, ScanHeader};
use merlin_mapping::{LiveMap, LiveMapConfig, region_to_message};
use merlin_world::{Cell, Footprint, OccupancyGrid};

const ROBOT: Footprint = Footprint::Rectangle { length: 0.45, width: 0.3, rear_overhang: 0.075 };

fn scan(ranges: Vec<f32>) -> (ScanHeader, Vec<f32>) {
    let info = ScanHeader {
        header: Header::default(),
        angle_min: -std::f32::consts::PI,
        angle_increment: std::f32::consts::TAU / 360.0,
        range_min: 0.05,
        range_max: 8.0,
    };
    (info, ranges)
}

fn per_scan(c: &mut Criterion) {
    let grid = OccupancyGrid::new(400, 400, 0.05, [0.0, 0.0], vec![Cell::Free; 400 * 400]).unwrap();
    let mut g = c.benchmark_group("live_map_scan_360_beams_20x20m_at_5cm");
    // every other beam of 20 ends on a post 3 m away, the rest see nothing
    let posts: Vec<f32> = (0..360).map(|i| if i % 20 < 10 { 3.0 } else { f32::INFINITY }).collect();
    for (name, ranges) in [("open_hall", vec![f32::INFINITY; 360]), ("posts_at_3m", posts)] {
        let (info, ranges) = scan(ranges);
        let mut map = LiveMap::new(grid.clone(), LiveMapConfig::default());
        let mut turn = 0.0f64;
        g.bench_function(name, |b| {
            b.iter(|| {
                // turning a little each scan, so the same cells are not the only ones touched
                turn += 0.01;
                map.insert(10.0, 10.0, turn, &info, black_box(&ranges));
                map.clear_footprint(&ROBOT, 10.0, 10.0, turn);
                if let Some(r) = map.take_changes() {
                    black_box(region_to_message(map.grid(), r, Header::default()));
                }
            })
        });
    }
    g.finish();
}

criterion_group!(benches, per_scan);
criterion_main!(benches);
