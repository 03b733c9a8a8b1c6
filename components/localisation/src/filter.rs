//! The particle filter (Monte Carlo localisation, *Probabilistic Robotics* ch. 8, as AMCL does
//! it): particles moved by the odometry motion model, weighed by the likelihood field, resampled
//! with a low-variance comb to as many particles as KLD sampling asks for (Fox 2003), with random
//! particles over the free space in proportion to how much worse the short-term likelihood is than
//! the long-term one (augmented MCL: what recovers a kidnapped robot).

use std::collections::HashSet;

use rand::rngs::ChaCha8Rng;
use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, Normal};

use crate::pose::{Se2, wrap};
use crate::search::Hypothesis;
use crate::{LikelihoodField, LocalisationConfig, OdomDelta};

/// Recovery particles drawn around the estimate: this share of them...
const LOCAL_SHARE: f64 = 0.7;
/// ... with this spread [m, rad]; the others over the whole free space (around the global
/// search's hypotheses where there are any).
const LOCAL_SIGMA: (f64, f64) = (0.6, 0.7);
/// Of a global start seeded by hypotheses, this share of the particles still goes anywhere in the
/// free space (the scan may fit a look-alike better than the truth's lattice pose).
const ANYWHERE_SHARE: f64 = 0.1;

/// The filter's estimate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// The weighted mean pose of the heaviest cluster.
    pub pose: Se2,
    /// Covariance of (x, y, θ) over that cluster, row-major [m², m·rad, rad²].
    pub covariance: [f64; 9],
    /// Share of the weight in that cluster (1: one hypothesis).
    pub share: f64,
}

impl Estimate {
    /// Standard deviation of the position (the root of the covariance's trace in x and y) [m].
    pub fn sigma_xy(&self) -> f64 {
        (self.covariance[0] + self.covariance[4]).max(0.0).sqrt()
    }

    /// Standard deviation of the heading [rad].
    pub fn sigma_theta(&self) -> f64 {
        self.covariance[8].max(0.0).sqrt()
    }
}

/// A beam of a scan in `base_link`: its direction [rad] and range [m].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Beam {
    /// Direction from the x axis of `base_link` [rad].
    pub angle: f64,
    /// Measured range [m].
    pub range: f64,
}

/// A Gaussian spread about a pose: one standard deviation in x and y, one in heading.
struct Spread {
    xy: Normal<f64>,
    theta: Normal<f64>,
}

impl Spread {
    /// Standard deviations [m, rad]; one that is not a finite positive number counts as 1e-6.
    fn new(sigma_xy: f64, sigma_theta: f64) -> Self {
        let sd = |s: f64| Normal::new(0.0, if s.is_finite() { s.max(1e-6) } else { 1e-6 }).expect("a finite positive sigma");
        Self { xy: sd(sigma_xy), theta: sd(sigma_theta) }
    }

    /// A pose drawn about `c`.
    fn draw(&self, c: Se2, rng: &mut ChaCha8Rng) -> Se2 {
        Se2::new(c.x + self.xy.sample(rng), c.y + self.xy.sample(rng), c.theta + self.theta.sample(rng))
    }
}

/// The particles and what the filter keeps between updates.
#[derive(Debug)]
pub struct ParticleFilter {
    cfg: LocalisationConfig,
    particles: Vec<Se2>,
    /// Normalised weights, one per particle.
    weights: Vec<f64>,
    rng: ChaCha8Rng,
    /// Long- and short-term averages of the per-beam likelihood (0: not yet seen).
    w_slow: f64,
    w_fast: f64,
    updates: usize,
    /// Corrections since the particles were last spread (an initial pose, a global start).
    since_init: usize,
    /// Random particles put in at the last resampling.
    pub injected: usize,
    /// The global search's hypotheses, moved with the odometry since: where the recovery's
    /// particles for the whole free space go.
    hypotheses: Vec<Se2>,
}

impl ParticleFilter {
    /// A filter of `cfg` with no particles yet (see [`ParticleFilter::init_pose`] and
    /// [`ParticleFilter::init_global`]).
    pub fn new(cfg: LocalisationConfig) -> Self {
        Self {
            rng: ChaCha8Rng::seed_from_u64(cfg.seed),
            cfg,
            particles: Vec::new(),
            weights: Vec::new(),
            w_slow: 0.0,
            w_fast: 0.0,
            updates: 0,
            since_init: 0,
            injected: 0,
            hypotheses: Vec::new(),
        }
    }

    /// The parameters.
    pub fn config(&self) -> &LocalisationConfig {
        &self.cfg
    }

    /// The particles and their weights.
    pub fn particles(&self) -> impl Iterator<Item = (&Se2, f64)> {
        self.particles.iter().zip(self.weights.iter().copied())
    }

    /// Number of particles.
    pub fn len(&self) -> usize {
        self.particles.len()
    }

    /// Whether there are none (not initialised).
    pub fn is_empty(&self) -> bool {
        self.particles.is_empty()
    }

    fn reset_weights(&mut self) {
        let n = self.particles.len().max(1);
        self.weights = vec![1.0 / n as f64; self.particles.len()];
        (self.w_slow, self.w_fast, self.since_init) = (0.0, 0.0, 0);
    }

    /// The weight of a beam's log-likelihood now: `beam_weight`, reached over the first
    /// `anneal_updates` corrections after the particles were spread, so that the first scans do
    /// not collapse a wide cloud onto a look-alike pose (a thick wall's far face) before the
    /// robot's motion has told the two apart.
    fn beam_weight(&self) -> f64 {
        let ramp = ((self.since_init + 1) as f64 / self.cfg.anneal_updates.max(1) as f64).min(1.0);
        self.cfg.beam_weight * ramp
    }

    /// Particles around `pose`, Gaussian with the standard deviations given.
    pub fn init_pose(&mut self, pose: Se2, sigma_xy: f64, sigma_theta: f64) {
        let spread = Spread::new(sigma_xy, sigma_theta);
        let n = self.cfg.max_particles.min(self.cfg.min_particles.max(1000));
        self.particles = (0..n).map(|_| spread.draw(pose, &mut self.rng)).collect();
        self.reset_weights();
    }

    /// `max_particles` particles spread over the free space of `field` (global localisation);
    /// false if the map has no free space.
    pub fn init_global(&mut self, field: &LikelihoodField) -> bool {
        let rng = &mut self.rng;
        self.particles = (0..self.cfg.max_particles).map_while(|_| field.random_pose(rng)).collect();
        self.reset_weights();
        !self.particles.is_empty()
    }

    /// `max_particles` particles around the global search's `hypotheses` (as many around each,
    /// spread over half a lattice step), [`ANYWHERE_SHARE`] of them anywhere in the free space of
    /// `field`; as [`Self::init_global`] where there are no hypotheses.
    pub fn init_hypotheses(&mut self, hypotheses: &[Hypothesis], field: &LikelihoodField) -> bool {
        if hypotheses.is_empty() {
            return self.init_global(field);
        }
        let n = self.cfg.max_particles;
        let anywhere = (ANYWHERE_SHARE * n as f64) as usize;
        let mut particles: Vec<Se2> = (0..anywhere).map_while(|_| field.random_pose(&mut self.rng)).collect();
        let around = n - particles.len();
        let spread = self.hypothesis_spread();
        particles.extend((0..around).map(|k| spread.draw(hypotheses[k % hypotheses.len()].pose, &mut self.rng)));
        self.particles = particles;
        self.hypotheses = hypotheses.iter().map(|h| h.pose).collect();
        self.reset_weights();
        true
    }

    /// The spread of the particles drawn about a hypothesis: half a lattice step.
    fn hypothesis_spread(&self) -> Spread {
        Spread::new(self.cfg.search_step / 2.0, self.cfg.search_step_theta / 2.0)
    }

    /// The global search's latest hypotheses (empty: none, the recovery draws at random).
    pub fn set_hypotheses(&mut self, hypotheses: &[Hypothesis]) {
        self.hypotheses = hypotheses.iter().map(|h| h.pose).collect();
    }

    /// Moves every particle by the odometry motion `delta`, each with its own noise, and the
    /// search's hypotheses with it exactly.
    pub fn predict(&mut self, delta: &OdomDelta) {
        let (cfg, rng) = (&self.cfg, &mut self.rng);
        for p in &mut self.particles {
            *p = delta.sample(*p, cfg, rng);
        }
        for h in &mut self.hypotheses {
            *h = delta.apply(*h);
        }
    }

    /// Weighs the particles by how well `beams` (taken at each particle's pose) fit `weigh`;
    /// `judge` (the fine field, whichever weighs) gives the mean per-beam likelihood that the
    /// recovery averages follow, so that the fit is measured on one scale throughout. Returns that
    /// mean, or `None` if no beam was usable (nothing changed then).
    pub fn correct(&mut self, weigh: &LikelihoodField, judge: &LikelihoodField, beams: &[Beam]) -> Option<f64> {
        if beams.is_empty() || self.particles.is_empty() {
            return None;
        }
        let ends: Vec<(f64, f64)> = beams.iter().map(|b| (b.range * b.angle.cos(), b.range * b.angle.sin())).collect();
        let n = ends.len() as f64;
        let score = |field: &LikelihoodField, p: &Se2| {
            let (s, c) = p.theta.sin_cos();
            ends.iter().map(|&(ex, ey)| field.log_likelihood(p.x + c * ex - s * ey, p.y + s * ex + c * ey) as f64).sum::<f64>()
        };
        let scores: Vec<f64> = self.particles.iter().map(|p| score(weigh, p)).collect();
        let judged: Vec<f64> =
            if std::ptr::eq(weigh, judge) { scores.clone() } else { self.particles.iter().map(|p| score(judge, p)).collect() };
        let best = scores.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let beam_weight = self.tempered(&scores, best);
        let mut total = 0.0;
        for (w, s) in self.weights.iter_mut().zip(&scores) {
            *w *= ((s - best) * beam_weight).exp();
            total += *w;
        }
        if !(total.is_finite() && total > 0.0) {
            self.reset_weights();
        } else {
            self.weights.iter_mut().for_each(|w| *w /= total);
        }
        // the fit of the particles as weighed: where the weight is, not an average over strays
        let mean_beam = judged.iter().zip(&self.weights).map(|(s, w)| w * (s / n).exp()).sum::<f64>();
        if self.w_slow == 0.0 {
            (self.w_slow, self.w_fast) = (mean_beam, mean_beam);
        } else {
            // the long-term average rises as fast as the short-term one and falls slowly: it
            // holds how well the scans fit where the filter was right, not the poor fits of a
            // global localisation's start
            let rate = if mean_beam > self.w_slow { self.cfg.recovery_alpha_fast } else { self.cfg.recovery_alpha_slow };
            self.w_slow += rate * (mean_beam - self.w_slow);
            self.w_fast += self.cfg.recovery_alpha_fast * (mean_beam - self.w_fast);
        }
        self.updates += 1;
        self.since_init += 1;
        Some(mean_beam)
    }

    /// The beam weight for `scores` (their best `best`): [`Self::beam_weight`], lowered where it
    /// would leave fewer than `min_ess` of the particles' weight effective (adaptive tempering):
    /// with 180 beams one lucky particle among a few thousand random ones could otherwise take
    /// all the weight on one scan.
    fn tempered(&self, scores: &[f64], best: f64) -> f64 {
        let full = self.beam_weight();
        let ess = |b: f64| {
            let (mut sum, mut sq) = (0.0, 0.0);
            for (w, s) in self.weights.iter().zip(scores) {
                let v = w * ((s - best) * b).exp();
                sum += v;
                sq += v * v;
            }
            if sq > 0.0 { sum * sum / sq / scores.len() as f64 } else { 0.0 }
        };
        if self.cfg.min_ess <= 0.0 || ess(full) >= self.cfg.min_ess {
            return full;
        }
        let (mut lo, mut hi) = (0.0, full);
        for _ in 0..12 {
            let mid = 0.5 * (lo + hi);
            if ess(mid) >= self.cfg.min_ess { lo = mid } else { hi = mid }
        }
        lo
    }

    /// Whether resampling is due (every `resample_interval` corrections).
    pub fn resample_due(&self) -> bool {
        self.updates > 0 && self.updates.is_multiple_of(self.cfg.resample_interval)
    }

    /// How well the scans fit the map lately against how well they fit in the long run:
    /// the short-term over the long-term per-beam likelihood (1: as usual; well below: the robot is
    /// not where the particles are, or the world changed).
    pub fn fit(&self) -> f64 {
        if self.w_slow > 0.0 { self.w_fast / self.w_slow } else { 1.0 }
    }

    /// The share of random particles the recovery asks for now (augmented MCL; AMCL resets its
    /// averages after injecting, which stops the injection before the random particles found the
    /// robot: here it goes on while the fit stays poor). Only a fit below `recovery_fit` asks for
    /// any: the fit varies from place to place by itself (long beams, few features).
    pub fn recovery_share(&self) -> f64 {
        if self.cfg.recovery_alpha_slow == 0.0 || self.cfg.recovery_fit == 0.0 || self.w_slow <= 0.0 {
            0.0
        } else {
            (1.0 - self.fit() / self.cfg.recovery_fit).clamp(0.0, 1.0)
        }
    }

    /// KLD sampling's particle count for `k` occupied histogram cells (Fox 2003, eq. 12).
    fn kld_count(&self, k: usize) -> usize {
        if k <= 1 {
            return self.cfg.min_particles;
        }
        let k1 = (k - 1) as f64;
        let a = 2.0 / (9.0 * k1);
        let n = k1 / (2.0 * self.cfg.kld_err) * (1.0 - a + a.sqrt() * self.cfg.kld_z).powi(3);
        (n.ceil() as usize).clamp(self.cfg.min_particles, self.cfg.max_particles)
    }

    /// The positions of a low-variance comb of `n` teeth over the weights.
    fn comb(&mut self, n: usize) -> Vec<usize> {
        let step = 1.0 / n as f64;
        let mut u = self.rng.random::<f64>() * step;
        let (mut i, mut c) = (0, self.weights[0]);
        let last = self.weights.len() - 1;
        (0..n)
            .map(|_| {
                while u > c && i < last {
                    i += 1;
                    c += self.weights[i];
                }
                u += step;
                i
            })
            .collect()
    }

    /// Resamples: a comb of `max_particles` teeth counts the histogram cells the weight covers,
    /// KLD sampling turns that into the number to keep (at least the recovery's share of
    /// `max_particles`), a comb of that many teeth draws them, and the recovery's share of them is
    /// replaced by random poses over `field`'s free space.
    pub fn resample(&mut self, field: &LikelihoodField) {
        if self.particles.is_empty() {
            return;
        }
        let (bxy, bth) = (self.cfg.bin_xy, self.cfg.bin_theta);
        let bin = |p: &Se2| ((p.x / bxy).floor() as i64, (p.y / bxy).floor() as i64, (p.theta / bth).floor() as i64);
        let probe = self.comb(self.cfg.max_particles);
        let cells: HashSet<_> = probe.iter().map(|&i| bin(&self.particles[i])).collect();
        let share = self.recovery_share();
        // a poor fit widens the search: as many particles as the share of max_particles asks
        let n = self.kld_count(cells.len()).max((share * self.cfg.max_particles as f64) as usize).min(self.cfg.max_particles);
        // most lost robots are near where they were (a slide, a bump, a shove): the random
        // particles go around the estimate first, a share of them over the whole free space
        let near = self.estimate().map(|e| e.pose);
        let picked = self.comb(n);
        let mut next: Vec<Se2> = picked.iter().map(|&i| self.particles[i]).collect();
        self.injected = 0;
        if share > 0.0 {
            let (local, around) = (Spread::new(LOCAL_SIGMA.0, LOCAL_SIGMA.1), self.hypothesis_spread());
            for p in &mut next {
                if self.rng.random::<f64>() >= share {
                    continue;
                }
                let drawn = match near {
                    Some(c) if self.rng.random::<f64>() < LOCAL_SHARE => Some(local.draw(c, &mut self.rng)),
                    _ if !self.hypotheses.is_empty() => {
                        let h = self.hypotheses[self.rng.random_range(0..self.hypotheses.len())];
                        Some(around.draw(h, &mut self.rng))
                    }
                    _ => None,
                };
                let local = drawn.filter(|r| field.is_free(r.x, r.y));
                if let Some(r) = local.or_else(|| field.random_pose(&mut self.rng)) {
                    *p = r;
                    self.injected += 1;
                }
            }
        }
        self.particles = next;
        self.weights = vec![1.0 / n as f64; n];
    }

    /// The estimate: the weighted mean and covariance of the heaviest cluster, so a second
    /// hypothesis elsewhere does not drag the mean between the two (AMCL picks its heaviest
    /// cluster likewise): the particles are binned in 0.5 m × 0.5 m × 30° cells, the heaviest cell
    /// with its neighbours seeds the cluster, which is every particle within 0.5 m and 0.5 rad of
    /// that seed's mean. `None` before initialisation.
    pub fn estimate(&self) -> Option<Estimate> {
        if self.particles.is_empty() {
            return None;
        }
        let key =
            |p: &Se2| ((p.x / 0.5).floor() as i64, (p.y / 0.5).floor() as i64, (p.theta / std::f64::consts::FRAC_PI_6).floor() as i64);
        let mut cells: std::collections::HashMap<(i64, i64, i64), f64> = std::collections::HashMap::new();
        for (p, &w) in self.particles.iter().zip(&self.weights) {
            *cells.entry(key(p)).or_default() += w;
        }
        // a cell's weight with its neighbours', so a cluster on a cell border is not split
        let around = |k: &(i64, i64, i64)| {
            let mut sum = 0.0;
            for dx in -1..=1 {
                for dy in -1..=1 {
                    for dt in -1..=1 {
                        let t = (k.2 + dt).rem_euclid(12);
                        let t = if t >= 6 { t - 12 } else { t };
                        sum += cells.get(&(k.0 + dx, k.1 + dy, t)).copied().unwrap_or(0.0);
                    }
                }
            }
            sum
        };
        let seed_cell = *cells.keys().max_by(|a, b| around(a).total_cmp(&around(b)).then(a.cmp(b)))?;
        let in_seed = |p: &Se2| {
            let k = key(p);
            (k.0 - seed_cell.0).abs() <= 1 && (k.1 - seed_cell.1).abs() <= 1
        };
        let (mut ws, mut sx, mut sy, mut ss, mut sc) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for (p, &w) in self.particles.iter().zip(&self.weights).filter(|(p, _)| in_seed(p)) {
            ws += w;
            sx += w * p.x;
            sy += w * p.y;
            ss += w * p.theta.sin();
            sc += w * p.theta.cos();
        }
        let b = Se2::new(sx / ws, sy / ws, ss.atan2(sc));
        let near = |p: &Se2| (p.x - b.x).hypot(p.y - b.y) < 0.5 && wrap(p.theta - b.theta).abs() < 0.5;
        let (mut w_sum, mut x, mut y, mut s, mut c) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for (p, &w) in self.particles.iter().zip(&self.weights).filter(|(p, _)| near(p)) {
            w_sum += w;
            x += w * p.x;
            y += w * p.y;
            s += w * p.theta.sin();
            c += w * p.theta.cos();
        }
        if w_sum <= 0.0 {
            return None;
        }
        let mean = Se2::new(x / w_sum, y / w_sum, s.atan2(c));
        let mut cov = [0.0; 9];
        for (p, &w) in self.particles.iter().zip(&self.weights).filter(|(p, _)| near(p)) {
            let d = [p.x - mean.x, p.y - mean.y, wrap(p.theta - mean.theta)];
            for r in 0..3 {
                for k in 0..3 {
                    cov[r * 3 + k] += w * d[r] * d[k] / w_sum;
                }
            }
        }
        Some(Estimate { pose: mean, covariance: cov, share: w_sum })
    }
}
