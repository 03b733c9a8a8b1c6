//! Exact Euclidean distance transform of a raster (Felzenszwalb and Huttenlocher, 2012).
//!
//! For each cell it stores the distance between its centre and the centre of the nearest blocked
//! cell. For a point `p` in a cell with stored value `d`, and a blocked set that covers the
//! obstacles cell-wise (see [`crate::World`]), the true distance from `p` to the obstacles lies in
//! `[d - res*sqrt 2, d + res*sqrt 2]`: the bounds the collision checker uses to skip exact tests.

/// Distances over a raster, row-major from the bottom row.
#[derive(Debug, Clone)]
pub struct DistanceField {
    /// Columns.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// Cell edge [m].
    pub resolution: f64,
    /// World (x, y) of the lower-left corner of cell (0, 0).
    pub origin: [f64; 2],
    /// Distance [m] from each cell centre to the nearest blocked cell centre (infinite if none).
    pub dist: Vec<f32>,
    /// Wall-clock seconds the computation took (a stage time `merlin plan` reports).
    pub seconds: f64,
}

impl DistanceField {
    /// Computes the field of `blocked` (`width * height` flags, row-major from the bottom).
    pub fn compute(width: usize, height: usize, resolution: f64, origin: [f64; 2], blocked: &[bool]) -> Self {
        assert_eq!(blocked.len(), width * height, "blocked mask size");
        let t0 = std::time::Instant::now();
        const INF: f64 = 1e20;
        let mut sq: Vec<f64> = blocked.iter().map(|&b| if b { 0.0 } else { INF }).collect();
        let n = width.max(height);
        let (mut f, mut d, mut v, mut z) = (vec![0.0; n], vec![0.0; n], vec![0usize; n], vec![0.0; n + 1]);
        // columns
        for col in 0..width {
            for row in 0..height {
                f[row] = sq[row * width + col];
            }
            dt_1d(&f[..height], &mut d[..height], &mut v, &mut z);
            for row in 0..height {
                sq[row * width + col] = d[row];
            }
        }
        // rows
        for row in 0..height {
            let line = &mut sq[row * width..(row + 1) * width];
            f[..width].copy_from_slice(line);
            dt_1d(&f[..width], &mut d[..width], &mut v, &mut z);
            line.copy_from_slice(&d[..width]);
        }
        let dist = sq.iter().map(|&s| if s >= INF / 2.0 { f32::INFINITY } else { (s.sqrt() * resolution) as f32 }).collect();
        Self { width, height, resolution, origin, dist, seconds: t0.elapsed().as_secs_f64() }
    }

    /// The index of the cell holding (x, y) and the point's position in cell units, or `None`
    /// outside the raster.
    #[inline]
    fn locate(&self, x: f64, y: f64) -> Option<(usize, f64, f64)> {
        let c = (x - self.origin[0]) / self.resolution;
        let r = (y - self.origin[1]) / self.resolution;
        (c >= 0.0 && r >= 0.0 && (c as usize) < self.width && (r as usize) < self.height)
            .then(|| (r as usize * self.width + c as usize, c, r))
    }

    /// Stored distance of the cell holding (x, y), or `None` outside the raster.
    #[inline]
    pub fn at(&self, x: f64, y: f64) -> Option<f64> {
        self.locate(x, y).map(|(i, _, _)| self.dist[i] as f64)
    }

    /// A lower bound [m] of the distance from (x, y) to the obstacles, or `None` outside the
    /// raster: the stored value of its cell, less the point's distance to the cell's centre, less
    /// half a cell diagonal (every obstacle point lies within half a diagonal of a blocked cell's
    /// centre). Tighter than `at - slack` wherever the point is near its cell's centre.
    #[inline]
    pub fn lower_bound(&self, x: f64, y: f64) -> Option<f64> {
        let (i, c, r) = self.locate(x, y)?;
        let (u, v) = (c - c.floor() - 0.5, r - r.floor() - 0.5);
        let off = (u * u + v * v).sqrt() * self.resolution;
        Some(self.dist[i] as f64 - off - self.resolution * std::f64::consts::FRAC_1_SQRT_2)
    }

    /// Half-width of the uncertainty band of a lookup: `res * sqrt 2` (see the module docs).
    pub fn slack(&self) -> f64 {
        self.resolution * std::f64::consts::SQRT_2
    }
}

/// One-dimensional squared distance transform of sampled function `f` into `d` (lower envelope of
/// parabolas); `v` and `z` are scratch buffers of at least `f.len()` and `f.len() + 1`.
fn dt_1d(f: &[f64], d: &mut [f64], v: &mut [usize], z: &mut [f64]) {
    let n = f.len();
    if n == 0 {
        return;
    }
    let sect = |q: usize, p: usize| ((f[q] + (q * q) as f64) - (f[p] + (p * p) as f64)) / (2.0 * (q as f64 - p as f64));
    let mut k = 0usize;
    v[0] = 0;
    z[0] = f64::NEG_INFINITY;
    z[1] = f64::INFINITY;
    for q in 1..n {
        let mut s = sect(q, v[k]);
        // z[0] is -inf, so k never goes below 0
        while s <= z[k] {
            k -= 1;
            s = sect(q, v[k]);
        }
        k += 1;
        v[k] = q;
        z[k] = s;
        z[k + 1] = f64::INFINITY;
    }
    k = 0;
    for (q, out) in d.iter_mut().enumerate().take(n) {
        while z[k + 1] < q as f64 {
            k += 1;
        }
        let p = v[k];
        let dq = q as f64 - p as f64;
        *out = dq * dq + f[p];
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn equals_brute_force(w in 1usize..12, h in 1usize..12, seed in any::<u64>()) {
            let mut s = seed;
            let blocked: Vec<bool> = (0..w * h).map(|_| { s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407); (s >> 60) < 3 }).collect();
            let df = DistanceField::compute(w, h, 0.5, [0.0, 0.0], &blocked);
            for r in 0..h { for c in 0..w {
                let mut best = f64::INFINITY;
                for r2 in 0..h { for c2 in 0..w { if blocked[r2 * w + c2] {
                    best = best.min(((c as f64 - c2 as f64).powi(2) + (r as f64 - r2 as f64).powi(2)).sqrt() * 0.5);
                }}}
                let got = df.dist[r * w + c] as f64;
                if best.is_infinite() { prop_assert!(got.is_infinite()); } else { prop_assert!((got - best).abs() < 1e-5, "cell ({c},{r}) {got} vs {best}"); }
            }}
        }

        #[test]
        fn lower_bound_never_exceeds_the_distance_to_a_blocked_square(w in 1usize..12, h in 1usize..12, seed in any::<u64>(),
                                                                     pts in prop::collection::vec((0.0f64..1.0, 0.0f64..1.0), 20)) {
            let mut s = seed;
            let blocked: Vec<bool> = (0..w * h).map(|_| { s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407); (s >> 60) < 3 }).collect();
            let res = 0.5;
            let df = DistanceField::compute(w, h, res, [1.0, -2.0], &blocked);
            for (u, v) in pts {
                let (x, y) = (1.0 + u * w as f64 * res, -2.0 + v * h as f64 * res);
                let Some(lb) = df.lower_bound(x, y) else { continue };
                // the exact distance from (x, y) to the nearest blocked cell, as a square
                let mut exact = f64::INFINITY;
                for r in 0..h { for c in 0..w { if blocked[r * w + c] {
                    let (x0, y0) = (1.0 + c as f64 * res, -2.0 + r as f64 * res);
                    let dx = (x0 - x).max(0.0).max(x - x0 - res);
                    let dy = (y0 - y).max(0.0).max(y - y0 - res);
                    exact = exact.min(dx.hypot(dy));
                }}}
                prop_assert!(lb <= exact + 1e-9, "({x}, {y}): bound {lb} above the distance {exact}");
            }
        }
    }
}
