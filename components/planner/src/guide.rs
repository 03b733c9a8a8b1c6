//! Geodesic guidance: the shortest path of a disc through the free space (Dijkstra on a coarse
//! grid over the world's distance field, with a cost that grows near obstacles so that the path
//! keeps to the middle of doors and corridors), used to bias sampling just ahead of the tree's
//! progress along it. A heuristic only: samples keep a uniform share, so the planner stays
//! probabilistically complete when the guide is wrong (e.g. a turn too tight for the car).

use merlin_world::{CollisionChecker, World};

/// Cells of the guide grid along the larger side of the map, first try.
const GUIDE_CELLS: f64 = 128.0;
/// The finest guide grid tried, in cells along the larger side (never finer than the field).
const MAX_GUIDE_CELLS: f64 = 1024.0;

/// How far [coarse cells] around a start or goal point the grid is entered from it.
const ATTACH_REACH: isize = 2;

/// How much dearer a step is at zero clearance than in open space.
const CENTERING: f64 = 3.0;
/// Clearance [m] from which a step costs its length alone.
const CENTER_REF: f64 = 1.0;

/// A guide path from the start to the goal, with the cost-to-go at each point.
#[derive(Debug, Clone)]
pub struct Guide {
    /// Points (x, y, cost-to-go [m]), from the start (largest cost) to the goal (0).
    pub path: Vec<[f64; 3]>,
    cost: Vec<f32>,
    room: Vec<f32>,
    cols: usize,
    rows: usize,
    cell: f64,
    origin: [f64; 2],
}

impl Guide {
    /// Computes the guide from `start` to `goal` (x, y) for a disc of radius `clearance` (the
    /// inscribed radius of the footprint the checker uses, margin included; where no path is
    /// certainly that wide, the widest the field cannot tell from it: a cell diagonal less);
    /// `None` when the start is not connected to the goal on the grid, down to the field's cells.
    pub fn new(checker: &CollisionChecker, start: (f64, f64), goal: (f64, f64), clearance: f64) -> Option<Self> {
        Self::refined(checker, start, goal, clearance, CENTERING)
    }

    /// [`Guide::new`] without the cost near obstacles: the cost-to-go is the grid path's length
    /// (Hybrid-A*'s 2-D heuristic).
    pub fn geodesic(checker: &CollisionChecker, start: (f64, f64), goal: (f64, f64), clearance: f64) -> Option<Self> {
        Self::refined(checker, start, goal, clearance, 0.0)
    }

    fn refined(checker: &CollisionChecker, start: (f64, f64), goal: (f64, f64), clearance: f64, centering: f64) -> Option<Self> {
        // coarse first; where a passage is too narrow for the coarse grid, finer, down to the
        // distance field's own cells
        let w = checker.world();
        let extent = w.bounds.width().max(w.bounds.height());
        let search = |clearance: f64| {
            let mut cells = GUIDE_CELLS;
            loop {
                let cell = (extent / cells).max(w.field.resolution);
                if let Some(g) = Self::on_grid(checker, start, goal, clearance, cell, centering) {
                    return Some(g);
                }
                if cell <= w.field.resolution || cells >= MAX_GUIDE_CELLS {
                    return None;
                }
                cells *= 2.0;
            }
        };
        // The field's lower bound is up to a cell diagonal below the true distance, so a passage
        // the footprint just fits may have no certainly-free cell centre. Then the guide takes the
        // corridors within that uncertainty band (still clear of every blocked cell): it only
        // guides, and the search checks every state exactly.
        search(clearance).or_else(|| search((clearance - w.field.resolution * std::f64::consts::SQRT_2).max(0.0)))
    }

    fn on_grid(checker: &CollisionChecker, start: (f64, f64), goal: (f64, f64), clearance: f64, cell: f64, centering: f64) -> Option<Self> {
        let step_factor = |room: f64| step_factor(room, centering);
        let w = checker.world();
        let b = w.bounds;
        let cols = (b.width() / cell).ceil() as usize;
        let rows = (b.height() / cell).ceil() as usize;
        let grid = CoarseGrid { cols, rows, cell, origin: [b.xmin, b.ymin] };
        // a coarse cell is a node when the disc at its centre is free for certain (by the field's
        // lower bound of the distance); its room is what is left beyond the disc
        let room = grid.rooms(w, clearance);
        let free = |i: usize| room[i].is_some();
        // Dijkstra from the goal over every reachable free cell, so that every such cell carries
        // its cost-to-go; the goal enters the grid at the free cells it reaches in a clear line
        let mut cost = vec![f32::INFINITY; rows * cols];
        let mut parent = vec![u32::MAX; rows * cols];
        // Dial's buckets, one cell's step wide: every step costs at least that, so no cell can
        // lower the cost of another in its own bucket and the order within a bucket does not matter
        let width = cell * 0.999;
        let mut buckets: Vec<Vec<u32>> = Vec::new();
        let push = |buckets: &mut Vec<Vec<u32>>, c: f32, j: usize| {
            let b = (c as f64 / width) as usize;
            if b >= buckets.len() {
                buckets.resize_with(b + 1, Vec::new);
            }
            buckets[b].push(j as u32);
        };
        for (j, len) in grid.attachments(w, goal, clearance, &free) {
            let c = (len * step_factor(room[j].unwrap_or(0.0))) as f32;
            if c < cost[j] {
                cost[j] = c;
                push(&mut buckets, c, j);
            }
        }
        let diag = std::f64::consts::SQRT_2 * cell;
        let mut closed = vec![false; rows * cols];
        let mut bucket = 0;
        while bucket < buckets.len() {
            let Some(i) = buckets[bucket].pop() else {
                bucket += 1;
                continue;
            };
            let i = i as usize;
            if closed[i] {
                continue;
            }
            closed[i] = true;
            let room_i = room[i].unwrap_or(0.0);
            let (c, r) = ((i % cols) as isize, (i / cols) as isize);
            for (dc, dr) in [(-1, 0), (1, 0), (0, -1), (0, 1), (-1, -1), (-1, 1), (1, -1), (1, 1)] {
                let (nc, nr) = (c + dc, r + dr);
                if nc < 0 || nr < 0 || nc >= cols as isize || nr >= rows as isize {
                    continue;
                }
                let j = nr as usize * cols + nc as usize;
                // a closed cell's cost is final: no step to it needs checking
                if closed[j] {
                    continue;
                }
                let Some(room_j) = room[j] else { continue };
                let diagonal = dc != 0 && dr != 0;
                let base = if diagonal { diag } else { cell };
                let nd = cost[i] + (base * step_factor(room_j)) as f32;
                // the step itself: the disc stays free all along it (so no wall between two free
                // centres is crossed, nor a corner cut)
                if nd < cost[j] && grid.step_clear(w, i, j, clearance, room_i.min(room_j), base) {
                    cost[j] = nd;
                    parent[j] = i as u32;
                    push(&mut buckets, nd, j);
                }
            }
        }
        // the start leaves the grid's free space at the attachment with the least total cost
        let (first, start_cost) = grid
            .attachments(w, start, clearance, &free)
            .into_iter()
            .filter(|&(j, _)| cost[j].is_finite())
            .map(|(j, len)| (j, cost[j] as f64 + len * step_factor(room[j].unwrap_or(0.0))))
            .min_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)))?;
        let mut path = vec![[start.0, start.1, start_cost]];
        let mut i = first as u32;
        while i != u32::MAX {
            let p = grid.center(w, i as usize);
            path.push([p[0], p[1], cost[i as usize] as f64]);
            i = parent[i as usize];
        }
        path.push([goal.0, goal.1, 0.0]);
        let room = room.iter().map(|r| r.unwrap_or(0.0) as f32).collect();
        Some(Self { path, cost, room, cols, rows, cell, origin: [b.xmin, b.ymin] })
    }

    /// Index of the coarse cell holding (x, y), if inside the grid.
    fn index(&self, x: f64, y: f64) -> Option<usize> {
        let c = ((x - self.origin[0]) / self.cell).floor();
        let r = ((y - self.origin[1]) / self.cell).floor();
        (c >= 0.0 && r >= 0.0 && (c as usize) < self.cols && (r as usize) < self.rows).then(|| r as usize * self.cols + c as usize)
    }

    /// Cost-to-go [m] of the coarse cell holding (x, y) (infinite off the free space).
    pub fn cost_to_go(&self, x: f64, y: f64) -> f64 {
        self.index(x, y).map_or(f64::INFINITY, |i| self.cost[i] as f64)
    }

    /// [`Guide::cost_to_go`], or where the cell of (x, y) is off the grid's free space (a point
    /// near a wall whose cell centre is too close to it), the least of its neighbours' costs-to-go
    /// plus the distance to their centres.
    pub fn cost_to_go_near(&self, x: f64, y: f64) -> f64 {
        let own = self.cost_to_go(x, y);
        if own.is_finite() {
            return own;
        }
        let c = ((x - self.origin[0]) / self.cell).floor() as isize;
        let r = ((y - self.origin[1]) / self.cell).floor() as isize;
        let mut best = f64::INFINITY;
        for (dc, dr) in [(-1, 0), (1, 0), (0, -1), (0, 1), (-1, -1), (-1, 1), (1, -1), (1, 1)] {
            let (nc, nr) = (c + dc, r + dr);
            if nc < 0 || nr < 0 || nc >= self.cols as isize || nr >= self.rows as isize {
                continue;
            }
            let j = nr as usize * self.cols + nc as usize;
            let (cx, cy) = (self.origin[0] + (nc as f64 + 0.5) * self.cell, self.origin[1] + (nr as f64 + 0.5) * self.cell);
            best = best.min(self.cost[j] as f64 + (cx - x).hypot(cy - y));
        }
        best
    }

    /// Clearance [m] beyond the robot's disc at the coarse cell holding (x, y) (0 off the free space).
    pub fn room_at(&self, x: f64, y: f64) -> f64 {
        self.index(x, y).map_or(0.0, |i| self.room[i] as f64)
    }

    /// The path point whose cost-to-go is closest to `h`, and the path direction there.
    pub fn point_at(&self, h: f64) -> ([f64; 2], f64) {
        // path costs decrease from start to goal
        let i = self.path.partition_point(|p| p[2] > h).min(self.path.len() - 1);
        let j = (i + 3).min(self.path.len() - 1);
        let k = i.saturating_sub(3);
        let (a, b) = (self.path[k], self.path[j]);
        let dir = if j != k { (b[1] - a[1]).atan2(b[0] - a[0]) } else { 0.0 };
        ([self.path[i][0], self.path[i][1]], dir)
    }
}

/// How much a step into a cell with `room` [m] beyond the disc costs per metre: up to
/// `centering` times dearer where the clearance is below [`CENTER_REF`].
fn step_factor(room: f64, centering: f64) -> f64 {
    1.0 + centering * (1.0 - room / CENTER_REF).max(0.0)
}

/// The geometry of one guide grid (cells clipped to the world's bounds).
struct CoarseGrid {
    cols: usize,
    rows: usize,
    cell: f64,
    origin: [f64; 2],
}

impl CoarseGrid {
    /// The box [x0, y0, x1, y1] of cell `i`, clipped to the bounds of `w`.
    fn cell_box(&self, w: &World, i: usize) -> [f64; 4] {
        let (c, r) = ((i % self.cols) as f64, (i / self.cols) as f64);
        let x0 = self.origin[0] + c * self.cell;
        let y0 = self.origin[1] + r * self.cell;
        [x0, y0, (x0 + self.cell).min(w.bounds.xmax), (y0 + self.cell).min(w.bounds.ymax)]
    }

    /// The centre of cell `i` (of its part inside the bounds).
    fn center(&self, w: &World, i: usize) -> [f64; 2] {
        let [x0, y0, x1, y1] = self.cell_box(w, i);
        [(x0 + x1) / 2.0, (y0 + y1) / 2.0]
    }

    /// Per cell, the room [m] beyond a disc of radius `clearance` at its centre (by the field's
    /// lower bound of the distance), or `None` when the disc there may touch an obstacle or the bounds.
    fn rooms(&self, w: &World, clearance: f64) -> Vec<Option<f64>> {
        let b = &w.bounds;
        let mut out = Vec::with_capacity(self.rows * self.cols);
        for i in 0..self.rows * self.cols {
            let [x, y] = self.center(w, i);
            let inside = x - clearance >= b.xmin && y - clearance >= b.ymin && x + clearance <= b.xmax && y + clearance <= b.ymax;
            out.push(if inside { w.field.lower_bound(x, y).map(|d| d - clearance).filter(|r| *r >= 0.0) } else { None });
        }
        out
    }

    /// Whether the disc stays free along the step from the centre of cell `i` to that of its
    /// neighbour `j`, `len` apart, both centres with at least `room` beyond the disc. The distance
    /// to the obstacles changes by at most the distance moved, so the step is sphere-traced on the
    /// field's lower bound: from a point with margin m the next m metres are free; where the margin
    /// is short, every quarter of a field cell is looked up (a disc of `clearance` less an eighth of
    /// a cell is then free all along, so no blocked cell is touched).
    fn step_clear(&self, w: &World, i: usize, j: usize, clearance: f64, room: f64, len: f64) -> bool {
        if room >= len / 2.0 {
            return true;
        }
        let (a, b) = (self.center(w, i), self.center(w, j));
        let f = &w.field;
        let quarter = f.resolution / 4.0;
        let mut s = 0.0;
        while s < len {
            let t = s / len;
            let Some(d) = f.lower_bound(a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])) else { return false };
            let margin = d - clearance;
            if margin < 0.0 {
                return false;
            }
            s += margin.max(quarter);
        }
        true
    }

    /// The free cells within [`ATTACH_REACH`] cells of point `p` that a straight line from `p`
    /// reaches without crossing a blocked cell of the field, with the line's length.
    fn attachments(&self, w: &World, p: (f64, f64), clearance: f64, free: &dyn Fn(usize) -> bool) -> Vec<(usize, f64)> {
        let c = ((p.0 - self.origin[0]) / self.cell).floor() as isize;
        let r = ((p.1 - self.origin[1]) / self.cell).floor() as isize;
        let mut out = Vec::new();
        for dr in -ATTACH_REACH..=ATTACH_REACH {
            for dc in -ATTACH_REACH..=ATTACH_REACH {
                let (nc, nr) = (c + dc, r + dr);
                if nc < 0 || nr < 0 || nc >= self.cols as isize || nr >= self.rows as isize {
                    continue;
                }
                let j = nr as usize * self.cols + nc as usize;
                if !free(j) {
                    continue;
                }
                let q = self.center(w, j);
                if segment_clear(w, [p.0, p.1], q, clearance) {
                    out.push((j, (q[0] - p.0).hypot(q[1] - p.1)));
                }
            }
        }
        out
    }
}

/// Whether the segment a-b crosses no blocked cell of the world's distance field (exactly: every
/// blocked cell near it is tested as a square) and a disc of radius `clearance` may fit along it
/// (the field's value plus its uncertainty band reaches `clearance` every quarter cell).
fn segment_clear(w: &World, a: [f64; 2], b: [f64; 2], clearance: f64) -> bool {
    let f = &w.field;
    let res = f.resolution;
    let len = (b[0] - a[0]).hypot(b[1] - a[1]);
    let steps = (len / (res / 4.0)).ceil().max(1.0) as usize;
    for k in 0..=steps {
        let t = k as f64 / steps as f64;
        let (x, y) = (a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]));
        match f.at(x, y) {
            Some(d) if d + f.slack() >= clearance => {}
            _ => return false,
        }
    }
    let cell = |v: f64, o: f64, n: usize| (((v - o) / res).floor().max(0.0) as usize).min(n.saturating_sub(1));
    let (c0, c1) = (cell(a[0].min(b[0]), f.origin[0], f.width), cell(a[0].max(b[0]), f.origin[0], f.width));
    let (r0, r1) = (cell(a[1].min(b[1]), f.origin[1], f.height), cell(a[1].max(b[1]), f.origin[1], f.height));
    for r in r0..=r1 {
        for c in c0..=c1 {
            if f.dist[r * f.width + c] <= 0.0 {
                let x0 = f.origin[0] + c as f64 * res;
                let y0 = f.origin[1] + r as f64 * res;
                if segment_meets_box(a, b, [x0, y0, x0 + res, y0 + res]) {
                    return false;
                }
            }
        }
    }
    true
}

/// Whether the segment a-b meets the closed box [x0, y0, x1, y1] (slab test).
fn segment_meets_box(a: [f64; 2], b: [f64; 2], bx: [f64; 4]) -> bool {
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for axis in 0..2 {
        let d = b[axis] - a[axis];
        let (lo, hi) = (bx[axis], bx[axis + 2]);
        if d.abs() < 1e-15 {
            if a[axis] < lo || a[axis] > hi {
                return false;
            }
        } else {
            let (mut ta, mut tb) = ((lo - a[axis]) / d, (hi - a[axis]) / d);
            if ta > tb {
                std::mem::swap(&mut ta, &mut tb);
            }
            t0 = t0.max(ta);
            t1 = t1.min(tb);
            if t0 > t1 {
                return false;
            }
        }
    }
    true
}
