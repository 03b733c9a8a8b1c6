//! `merlin run --empty-map`'s judge of the map the robot made: its occupied cells against the
//! ground truth rasterised on the same cells, as intersection over union, counted only where the
//! robot's map knows something (the inside of a wall is never seen, so it is neither a hit nor
//! a miss), with the share of cells it came to know. IoU at the map's own cell size is strict:
//! a hit lands half a cell inside the obstacle's surface and the range noise spreads it, so the
//! share of the made map's obstacle cells that lie within one cell of a true obstacle is given
//! beside it.

use merlin_world::{Cell, OccupancyGrid};
use serde::Serialize;

/// The made map against the truth.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MapScore {
    /// Occupied in both / occupied in either, over the cells the made map knows.
    pub iou: f64,
    /// Share of all cells the made map knows (free or occupied).
    pub known: f64,
    /// Cells occupied in the made map.
    pub occupied: usize,
    /// Share of those within one cell (8-neighbourhood) of a true obstacle.
    pub occupied_true: f64,
}

/// Scores `made` against `truth`, which must cover the same cells.
pub fn score(made: &OccupancyGrid, truth: &OccupancyGrid) -> Result<MapScore, String> {
    let same = made.width == truth.width
        && made.height == truth.height
        && (made.resolution - truth.resolution).abs() < 1e-9
        && (made.origin[0] - truth.origin[0]).abs() < 1e-6
        && (made.origin[1] - truth.origin[1]).abs() < 1e-6;
    if !same {
        return Err(format!(
            "the made map ({} x {} of {} m at {:?}) and the truth ({} x {} of {} m at {:?}) are not the same cells",
            made.width, made.height, made.resolution, made.origin, truth.width, truth.height, truth.resolution, truth.origin
        ));
    }
    let (mut inter, mut union, mut known, mut occupied) = (0usize, 0usize, 0usize, 0usize);
    let (w, h) = (made.width as isize, made.height as isize);
    let near_truth = |k: usize| {
        let (c, r) = ((k % made.width) as isize, (k / made.width) as isize);
        (-1..=1).any(|dr| {
            (-1..=1).any(|dc| {
                let (cc, rr) = (c + dc, r + dr);
                cc >= 0 && rr >= 0 && cc < w && rr < h && truth.cells[(rr * w + cc) as usize] == Cell::Occupied
            })
        })
    };
    let mut true_ones = 0usize;
    for (k, (m, t)) in made.cells.iter().zip(&truth.cells).enumerate() {
        if *m == Cell::Unknown {
            continue;
        }
        known += 1;
        let (mo, to) = (*m == Cell::Occupied, *t == Cell::Occupied);
        occupied += usize::from(mo);
        true_ones += usize::from(mo && near_truth(k));
        inter += usize::from(mo && to);
        union += usize::from(mo || to);
    }
    let iou = if union == 0 { 0.0 } else { inter as f64 / union as f64 };
    let occupied_true = if occupied == 0 { 0.0 } else { true_ones as f64 / occupied as f64 };
    Ok(MapScore { iou, known: known as f64 / made.cells.len() as f64, occupied, occupied_true })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_known_cells_count_and_the_cells_must_match() {
        use Cell::{Free as F, Occupied as O, Unknown as U};
        let grid = |cells: Vec<Cell>| OccupancyGrid::new(4, 1, 0.5, [0.0, 0.0], cells).unwrap();
        let truth = grid(vec![F, O, O, O]);
        // the wall's surface seen, its inside not; one cell wrongly occupied
        let s = score(&grid(vec![O, O, U, U]), &truth).unwrap();
        assert_eq!((s.iou, s.known, s.occupied, s.occupied_true), (0.5, 0.5, 2, 1.0), "the wrong one is next to the wall");
        let far = score(&grid(vec![O, F, U, U]), &grid(vec![F, F, O, O])).unwrap();
        assert_eq!(far.occupied_true, 0.0, "two cells from the wall");
        assert_eq!(score(&grid(vec![F, O, O, U]), &truth).unwrap().iou, 1.0);
        let other = OccupancyGrid::new(4, 1, 0.25, [0.0, 0.0], vec![F; 4]).unwrap();
        assert!(score(&other, &truth).unwrap_err().contains("not the same cells"));
    }
}
