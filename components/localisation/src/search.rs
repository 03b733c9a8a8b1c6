//! Global scan matching: every pose of a lattice over the map's free space (positions
//! `search_step` apart, headings `search_step_theta` apart) scored by how well one scan's beams
//! fit the wide likelihood field, and the best distinct poses kept as hypotheses. They seed a
//! global localisation and a lost filter's recovery particles: 5,000 particles spread at random
//! over an office's 150 m² of free space put one within 0.1 m and 0.1 rad of the robot about once
//! in 25 starts, the lattice has a pose within half a step of it in each axis every time (where the
//! map leaves room for the robot), and the scan says which lattice poses are worth particles.
//!
//! A branch-and-bound cut keeps it fast: a pose whose partial sum, with every remaining beam
//! counted at the best likelihood there is, cannot beat the worst candidate kept is dropped
//! before all its beams are looked up.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use crate::filter::Beam;
use crate::pose::{Se2, wrap};
use crate::{LikelihoodField, LocalisationConfig};

/// Candidates kept before the distinct ones are picked, per hypothesis asked for.
const CANDIDATES_PER_HYPOTHESIS: usize = 8;
/// Two hypotheses are distinct when this far apart in position [m] or heading [rad].
const DISTINCT: (f64, f64) = (0.5, 0.35);
/// Fewest beams the search scores with (`search_beams` may not ask for fewer).
pub const MIN_BEAMS: usize = 8;
/// Beams summed between two checks of the cut.
const CUT_EVERY: usize = 4;
/// A candidate's climb: this many halvings of its step...
const REFINE_LEVELS: usize = 3;
/// ... and at most this many moves at each.
const REFINE_MOVES: usize = 10;

/// A pose the scan fits well, with how well.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hypothesis {
    /// The lattice pose.
    pub pose: Se2,
    /// Mean ln p per beam of the scan taken there.
    pub score: f64,
}

/// A lattice pose and its summed ln p, ordered by that sum (a min-heap keeps the best).
#[derive(Debug, Clone, Copy)]
struct Candidate {
    sum: f32,
    x: f64,
    y: f64,
    heading: usize,
}

impl PartialEq for Candidate {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other) == Ordering::Equal
    }
}
impl Eq for Candidate {}
impl PartialOrd for Candidate {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Candidate {
    /// Reversed, so that `BinaryHeap` pops the worst.
    fn cmp(&self, other: &Self) -> Ordering {
        other.sum.total_cmp(&self.sum)
    }
}

/// The `search_hypotheses` best distinct lattice poses for `beams` on `field`, best first; empty
/// when the search is off (`search_step` 0), fewer than [`MIN_BEAMS`] beams returned (almost any
/// pose fits a few), or the map has no free space.
pub fn search(field: &LikelihoodField, beams: &[Beam], cfg: &LocalisationConfig) -> Vec<Hypothesis> {
    let used = used_beams(beams, cfg);
    if cfg.search_step <= 0.0 || used.len() < MIN_BEAMS {
        return Vec::new();
    }
    let candidates = lattice(field, &used, cfg);
    // the distinct best of the lattice, twice as many as asked for, each climb to the best pose
    // near it (a lattice pose is up to half a step off the robot, and at 5 m half of 5° moves a
    // beam end 0.2 m: the truth's lattice pose can score below a look-alike's), then the distinct
    // best of those are kept
    let score = |p: &Se2| summed(field, &used, p);
    let climbed = distinct(candidates, 2 * cfg.search_hypotheses).into_iter().map(|(p, _)| refine(p, score(&p), cfg, &score)).collect();
    distinct(climbed, cfg.search_hypotheses)
        .into_iter()
        .map(|(pose, sum)| Hypothesis { pose, score: sum as f64 / used.len() as f64 })
        .collect()
}

/// The best `n` of `poses` (with their summed ln p), best first, none within [`DISTINCT`] of a
/// better one.
fn distinct(mut poses: Vec<(Se2, f32)>, n: usize) -> Vec<(Se2, f32)> {
    poses.sort_by(|a, b| b.1.total_cmp(&a.1));
    let mut out: Vec<(Se2, f32)> = Vec::with_capacity(n);
    for (pose, sum) in poses {
        let apart =
            |(h, _): &(Se2, f32)| (h.x - pose.x).hypot(h.y - pose.y) >= DISTINCT.0 || wrap(h.theta - pose.theta).abs() >= DISTINCT.1;
        if out.len() == n {
            break;
        }
        if out.iter().all(apart) {
            out.push((pose, sum));
        }
    }
    out
}

/// How well `beams` fit `field` near `pose`, on the search's scale: the pose climbs as each
/// lattice candidate does, and the mean ln p per beam there is returned (None: fewer than
/// [`MIN_BEAMS`] beams). What a
/// hypothesis must beat the current estimate by before it gets particles: an estimate a few
/// centimetres and a hundredth of a radian off the scan's best fit scores far below it where beams
/// are long, so it is compared where it fits best, as the hypotheses are.
pub fn score_near(field: &LikelihoodField, beams: &[Beam], cfg: &LocalisationConfig, pose: &Se2) -> Option<f64> {
    let used = used_beams(beams, cfg);
    let score = |p: &Se2| summed(field, &used, p);
    (used.len() >= MIN_BEAMS).then(|| refine(*pose, score(pose), cfg, &score).1 as f64 / used.len() as f64)
}

/// At most `search_beams` of `beams`, spread evenly, in an order that spreads every prefix over
/// the whole scan too (bit-reversed), so that the cut's first checks see all of it, not one wall.
fn used_beams(beams: &[Beam], cfg: &LocalisationConfig) -> Vec<Beam> {
    let stride = (beams.len() as f64 / cfg.search_beams.max(1) as f64).max(1.0);
    let n = cfg.search_beams.min(beams.len());
    let width = n.next_power_of_two().trailing_zeros();
    let order: Vec<usize> = match width {
        0 => (0..n).collect(),
        w => (0..1usize << w).map(|k| k.reverse_bits() >> (usize::BITS - w)).filter(|&k| k < n).collect(),
    };
    order.into_iter().map(|k| beams[(k as f64 * stride) as usize]).collect()
}

/// The summed ln p of `used` taken at `p`.
fn summed(field: &LikelihoodField, used: &[Beam], p: &Se2) -> f32 {
    let (s, c) = p.theta.sin_cos();
    used.iter()
        .map(|b| (b.range * b.angle.cos(), b.range * b.angle.sin()))
        .map(|(ex, ey)| field.log_likelihood(p.x + c * ex - s * ey, p.y + s * ex + c * ey))
        .sum()
}

/// The best `search_hypotheses` × [`CANDIDATES_PER_HYPOTHESIS`] lattice poses for the beams
/// `used`, with their summed ln p, in no order.
fn lattice(field: &LikelihoodField, used: &[Beam], cfg: &LocalisationConfig) -> Vec<(Se2, f32)> {
    let headings = ((std::f64::consts::TAU / cfg.search_step_theta).round() as usize).max(1);
    let heading_of = |k: usize| wrap(-std::f64::consts::PI + k as f64 * std::f64::consts::TAU / headings as f64);
    // each heading's beam ends relative to the position, in whole cells: a lattice position is a
    // cell's centre, so the cell a beam ends in is the position's cell offset by these
    let res = field.resolution();
    let ends: Vec<Vec<(i64, i64)>> = (0..headings)
        .map(|k| {
            let (s, c) = heading_of(k).sin_cos();
            used.iter()
                .map(|b| (b.range * b.angle.cos(), b.range * b.angle.sin()))
                .map(|(ex, ey)| (((c * ex - s * ey) / res + 0.5).floor() as i64, ((s * ex + c * ey) / res + 0.5).floor() as i64))
                .collect()
        })
        .collect();
    let best_beam = field.best_log_likelihood();
    let keep = cfg.search_hypotheses * CANDIDATES_PER_HYPOTHESIS;
    let mut heap: BinaryHeap<Candidate> = BinaryHeap::with_capacity(keep + 1);
    let every = (cfg.search_step / res).round().max(1.0) as usize;
    for (col, row) in field.free_lattice_cells(every) {
        let (col, row) = (col as i64, row as i64);
        for (heading, e) in ends.iter().enumerate() {
            let floor = if heap.len() < keep { f32::NEG_INFINITY } else { heap.peek().map_or(f32::NEG_INFINITY, |c| c.sum) };
            let mut sum = 0.0f32;
            let mut cut = false;
            for (i, &(dc, dr)) in e.iter().enumerate() {
                sum += field.log_likelihood_cell(col + dc, row + dr);
                if (i + 1) % CUT_EVERY == 0 && sum + (e.len() - i - 1) as f32 * best_beam <= floor {
                    cut = true;
                    break;
                }
            }
            if cut || sum <= floor {
                continue;
            }
            let (x, y) = field.cell_centre(col as usize, row as usize);
            heap.push(Candidate { sum, x, y, heading });
            if heap.len() > keep {
                heap.pop();
            }
        }
    }
    heap.into_iter().map(|c| (Se2::new(c.x, c.y, heading_of(c.heading)), c.sum)).collect()
}

/// `pose` (scored `sum` by `score`) moved to the best pose `score` finds near it: to the best of
/// its 26 neighbours half a lattice step away in x, y and heading while one improves, then with
/// the step halved, [`REFINE_LEVELS`] times.
fn refine(pose: Se2, sum: f32, cfg: &LocalisationConfig, score: &dyn Fn(&Se2) -> f32) -> (Se2, f32) {
    let mut best = (pose, sum);
    let (mut dxy, mut dth) = (cfg.search_step / 2.0, cfg.search_step_theta / 2.0);
    for _ in 0..REFINE_LEVELS {
        for _ in 0..REFINE_MOVES {
            let p = best.0;
            // every neighbour, diagonals too: a turn and a shift together are what a pose off in
            // heading needs (turning about the robot moves the far beam ends sideways)
            let next = (0..27)
                .filter(|&k| k != 13)
                .map(|k| ((k % 3) as f64 - 1.0, ((k / 3) % 3) as f64 - 1.0, (k / 9) as f64 - 1.0))
                .map(|(i, j, t)| Se2::new(p.x + i * dxy, p.y + j * dxy, p.theta + t * dth))
                .map(|q| (q, score(&q)))
                .max_by(|a, b| a.1.total_cmp(&b.1));
            match next {
                Some(n) if n.1 > best.1 => best = n,
                _ => break,
            }
        }
        (dxy, dth) = (dxy / 2.0, dth / 2.0);
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;
    use merlin_world::{Cell, OccupancyGrid};

    /// An 8 × 6 m room at 5 cm with a box in one corner, so that only one pose fits a scan.
    fn room() -> OccupancyGrid {
        let (w, h) = (160, 120);
        let cells = (0..w * h)
            .map(|i| {
                let (c, r) = (i % w, i / w);
                let wall = c == 0 || r == 0 || c == w - 1 || r == h - 1;
                let boxed = (20..40).contains(&c) && (80..100).contains(&r);
                if wall || boxed { Cell::Occupied } else { Cell::Free }
            })
            .collect();
        OccupancyGrid::new(w, h, 0.05, [0.0, 0.0], cells).unwrap()
    }

    /// The ranges a perfect sensor at `at` measures in `grid` over a full turn (`n` beams).
    fn scan(grid: &OccupancyGrid, at: Se2, n: usize) -> Vec<Beam> {
        (0..n)
            .map(|k| {
                let angle = -std::f64::consts::PI + k as f64 * std::f64::consts::TAU / n as f64;
                let mut r = 0.0;
                loop {
                    r += 0.01;
                    let (x, y) = (at.x + r * (at.theta + angle).cos(), at.y + r * (at.theta + angle).sin());
                    let blocked = grid.cell_of(x, y).is_none_or(|(c, r)| grid.get(c, r) == Cell::Occupied);
                    if blocked || r > 8.0 {
                        break;
                    }
                }
                Beam { angle, range: r }
            })
            .collect()
    }

    #[test]
    fn the_best_hypothesis_is_where_the_scan_was_taken() {
        let cfg = LocalisationConfig::default();
        let grid = room();
        let field = LikelihoodField::new(&grid, &cfg, cfg.sigma_hit_global, 8.0);
        for truth in [Se2::new(5.3, 2.1, 0.7), Se2::new(2.6, 1.4, -2.5), Se2::new(6.9, 4.8, 3.0)] {
            let hyps = search(&field, &scan(&grid, truth, 180), &cfg);
            assert!((10..=cfg.search_hypotheses).contains(&hyps.len()), "{truth:?}: {} hypotheses", hyps.len());
            let best = hyps[0].pose;
            let (d, a) = ((best.x - truth.x).hypot(best.y - truth.y), wrap(best.theta - truth.theta).abs());
            assert!(d <= cfg.search_step && a <= cfg.search_step_theta, "{truth:?}: best {best:?}, {d:.3} m, {a:.3} rad");
            assert!(hyps.windows(2).all(|w| w[0].score >= w[1].score), "best first");
            for (i, h) in hyps.iter().enumerate() {
                for g in &hyps[..i] {
                    let apart = (h.pose.x - g.pose.x).hypot(h.pose.y - g.pose.y) >= DISTINCT.0
                        || wrap(h.pose.theta - g.pose.theta).abs() >= DISTINCT.1;
                    assert!(apart, "{h:?} and {g:?} are one hypothesis");
                }
            }
        }
    }

    #[test]
    fn the_cut_drops_nothing_an_exhaustive_search_keeps() {
        let cfg = LocalisationConfig { search_hypotheses: 5, ..Default::default() };
        let grid = room();
        let field = LikelihoodField::new(&grid, &cfg, cfg.sigma_hit_global, 8.0);
        let used = used_beams(&scan(&grid, Se2::new(4.1, 3.3, 1.2), 90), &cfg);
        let mut kept: Vec<f32> = lattice(&field, &used, &cfg).iter().map(|c| c.1).collect();
        assert_eq!(kept.len(), cfg.search_hypotheses * CANDIDATES_PER_HYPOTHESIS);
        // the same lattice scored beam by beam without the cut, from the beam ends' coordinates
        let every = (cfg.search_step / field.resolution()).round() as usize;
        let headings = (std::f64::consts::TAU / cfg.search_step_theta).round() as usize;
        let mut all = Vec::new();
        for (x, y) in field.free_lattice(every) {
            for k in 0..headings {
                let th = -std::f64::consts::PI + k as f64 * std::f64::consts::TAU / headings as f64;
                let end = |b: &Beam| field.log_likelihood_nearest(x + b.range * (th + b.angle).cos(), y + b.range * (th + b.angle).sin());
                all.push(used.iter().map(end).sum::<f32>());
            }
        }
        all.sort_by(|a, b| b.total_cmp(a));
        kept.sort_by(|a, b| b.total_cmp(a));
        for (i, (k, a)) in kept.iter().zip(&all).enumerate() {
            assert!((k - a).abs() < 1e-3, "the {i}th best: cut lattice {k} against exhaustive {a}");
        }
        let best = all[0] as f64 / used.len() as f64;
        assert!(search(&field, &scan(&grid, Se2::new(4.1, 3.3, 1.2), 90), &cfg)[0].score >= best - 0.05, "the climb keeps the best");
    }

    #[test]
    fn no_step_no_search() {
        let cfg = LocalisationConfig { search_step: 0.0, ..Default::default() };
        let grid = room();
        let field = LikelihoodField::new(&grid, &cfg, cfg.sigma_hit_global, 8.0);
        assert!(search(&field, &scan(&grid, Se2::new(4.0, 3.0, 0.0), 36), &cfg).is_empty());
        assert!(search(&field, &[], &LocalisationConfig::default()).is_empty());
    }
}
