//! The genetic algorithm: a generational GA with elitism, tournament selection, blend crossover
//! (BLX-α) and Gaussian mutation on genomes in [0, 1]. The first generation holds the base
//! (hand-tuned) preset and random individuals; the elites carry over unevaluated, so the best
//! cost never rises from one generation to the next. Individuals are evaluated in parallel, each
//! trial a job of its own; results are put back by index, so a run is the same for a seed
//! whatever the number of threads.

use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use merlin_planner::{ConfigError, PlannerConfig};
use rand::rngs::ChaCha8Rng;
use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

use crate::genome::{GENES, Genome, decode, encode};
use crate::objective::{Trial, Weights};

/// The GA's operators (`[tune.ga]` in `config/tune.toml`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Operators {
    /// Individuals per generation.
    pub population: usize,
    /// Generations evaluated, the first included.
    pub generations: usize,
    /// Best individuals copied unchanged into the next generation.
    pub elite: usize,
    /// Individuals drawn per tournament (the cheapest becomes a parent).
    pub tournament: usize,
    /// Probability that a child is a blend of two parents (else a copy of one).
    pub crossover: f64,
    /// α of the blend crossover: how far beyond the parents' interval a gene may land.
    pub blend_alpha: f64,
    /// Probability that a gene mutates.
    pub mutation_rate: f64,
    /// Standard deviation of a mutation (genes live in [0, 1]).
    pub mutation_sigma: f64,
}

impl Operators {
    /// Checks every field, naming the first bad one under `field.`.
    pub fn validate(&self, field: &str) -> Result<(), ConfigError> {
        let err = |name: &str, why: String| Err(ConfigError::new(format!("{field}.{name}"), why));
        if self.population < 2 {
            return err("population", format!("must be at least 2, got {}", self.population));
        }
        if self.generations < 1 {
            return err("generations", "must be at least 1".into());
        }
        if self.elite == 0 {
            return err("elite", "must be at least 1: the best individual is kept, so the best cost never rises".into());
        }
        if self.elite >= self.population {
            return err("elite", format!("{} leaves no room for children in a population of {}", self.elite, self.population));
        }
        if self.tournament < 1 {
            return err("tournament", "must be at least 1".into());
        }
        for (name, v) in [("crossover", self.crossover), ("mutation_rate", self.mutation_rate)] {
            if !(0.0..=1.0).contains(&v) {
                return err(name, format!("must lie in [0, 1], got {v}"));
            }
        }
        for (name, v) in [("blend_alpha", self.blend_alpha), ("mutation_sigma", self.mutation_sigma)] {
            if !(v.is_finite() && v >= 0.0) {
                return err(name, format!("must be a finite number >= 0, got {v}"));
            }
        }
        Ok(())
    }
}

/// A tuning run.
#[derive(Debug, Clone)]
pub struct Tuning {
    /// The preset the genes modify; also an individual of the first generation.
    pub base: PlannerConfig,
    /// Name of the tuned preset.
    pub name: String,
    /// The operators.
    pub operators: Operators,
    /// The objective.
    pub weights: Weights,
    /// Number of cases (scenes) each individual is tried on.
    pub cases: usize,
    /// Planner seeds each individual is tried with on every case.
    pub seeds: Vec<u64>,
    /// Seed of the GA's own choices.
    pub seed: u64,
    /// Worker threads.
    pub threads: usize,
}

/// An evaluated individual.
#[derive(Debug, Clone)]
pub struct Scored {
    /// Its genes.
    pub genome: Genome,
    /// The preset they decode to.
    pub config: PlannerConfig,
    /// Mean trial cost.
    pub cost: f64,
    /// Its trials, case by case, seed by seed.
    pub trials: Vec<Trial>,
}

impl Scored {
    /// Solved trials over all trials.
    pub fn success_rate(&self) -> f64 {
        self.trials.iter().filter(|t| t.found).count() as f64 / self.trials.len().max(1) as f64
    }
}

/// One generation's figures.
#[derive(Debug, Clone, Serialize)]
pub struct Generation {
    /// 0 for the first.
    pub index: usize,
    /// Cost of the best individual so far.
    pub best: f64,
    /// Mean cost of the generation.
    pub mean: f64,
    /// Median cost of the generation.
    pub median: f64,
    /// Success rate of the best individual.
    pub best_success_rate: f64,
    /// Trials run in this generation (elites are not run again).
    pub trials: usize,
}

/// What a run found.
#[derive(Debug, Clone)]
pub struct Outcome {
    /// The cheapest individual.
    pub best: Scored,
    /// The base preset, as evaluated in the first generation.
    pub base: Scored,
    /// One entry per generation.
    pub history: Vec<Generation>,
}

/// Evaluates a preset on one case with one seed.
pub type Evaluate<'a> = dyn Fn(&PlannerConfig, usize, u64) -> Trial + Sync + 'a;

fn evaluate_all(t: &Tuning, genomes: &[Genome], evaluate: &Evaluate, on_trial: &(dyn Fn() + Sync)) -> Vec<Scored> {
    let configs: Vec<PlannerConfig> = genomes.iter().map(|g| decode(&t.base, g, &t.name)).collect();
    let per = t.cases * t.seeds.len();
    let jobs = genomes.len() * per;
    let next = AtomicUsize::new(0);
    let results: Mutex<Vec<Option<Trial>>> = Mutex::new(vec![None; jobs]);
    std::thread::scope(|s| {
        for _ in 0..t.threads.max(1).min(jobs.max(1)) {
            s.spawn(|| {
                loop {
                    let j = next.fetch_add(1, Ordering::Relaxed);
                    if j >= jobs {
                        break;
                    }
                    let (i, k) = (j / per, j % per);
                    let (case, seed) = (k / t.seeds.len(), t.seeds[k % t.seeds.len()]);
                    let trial = evaluate(&configs[i], case, seed);
                    // a poisoned lock means another job panicked, which the scope re-raises
                    if let Ok(mut r) = results.lock() {
                        r[j] = Some(trial);
                    }
                    on_trial();
                }
            });
        }
    });
    let results = results.into_inner().unwrap_or_else(|p| p.into_inner());
    genomes
        .iter()
        .zip(configs)
        .enumerate()
        .map(|(i, (g, config))| {
            // every job ran: a worker that panicked made the scope above panic
            let trials: Vec<Trial> = (0..per).map(|k| results[i * per + k].expect("every job ran")).collect();
            let cost = trials.iter().map(|tr| tr.cost(&t.weights)).sum::<f64>() / per.max(1) as f64;
            Scored { genome: *g, config, cost, trials }
        })
        .collect()
}

fn tournament<'a>(pop: &'a [Scored], size: usize, rng: &mut ChaCha8Rng) -> &'a Scored {
    (0..size).map(|_| &pop[rng.random_range(0..pop.len())]).min_by(|a, b| a.cost.total_cmp(&b.cost)).unwrap_or(&pop[0])
}

fn child(a: &Genome, b: &Genome, op: &Operators, rng: &mut ChaCha8Rng) -> Genome {
    let mut g = *a;
    if rng.random_bool(op.crossover) {
        for i in 0..GENES.len() {
            let (lo, hi) = (a[i].min(b[i]), a[i].max(b[i]));
            let d = hi - lo;
            g[i] = rng.random_range(0.0..=1.0) * d * (1.0 + 2.0 * op.blend_alpha) + lo - op.blend_alpha * d;
        }
    }
    let normal = Normal::new(0.0, op.mutation_sigma.max(1e-12)).unwrap_or_else(|_| Normal::new(0.0, 1e-12).expect("a valid normal"));
    for v in g.iter_mut() {
        if rng.random_bool(op.mutation_rate) {
            *v += normal.sample(rng);
        }
        *v = v.clamp(0.0, 1.0);
    }
    g
}

fn by_cost(pop: &mut [Scored]) {
    pop.sort_by(|a, b| a.cost.total_cmp(&b.cost));
}

/// Runs the GA. `on_trial` is called after every trial (a progress bar), `on_generation` after
/// every generation.
pub fn run(t: &Tuning, evaluate: &Evaluate, on_trial: &(dyn Fn() + Sync), on_generation: &mut dyn FnMut(&Generation)) -> Outcome {
    let op = t.operators;
    let mut rng = ChaCha8Rng::seed_from_u64(t.seed);
    let mut genomes = vec![encode(&t.base)];
    while genomes.len() < op.population {
        let mut g = [0.0; GENES.len()];
        for v in g.iter_mut() {
            *v = rng.random_range(0.0..=1.0);
        }
        genomes.push(g);
    }
    let mut pop = evaluate_all(t, &genomes, evaluate, on_trial);
    let base = pop[0].clone();
    let mut history = Vec::with_capacity(op.generations);
    let mut trials = pop.len() * t.cases * t.seeds.len();
    for index in 0..op.generations {
        by_cost(&mut pop);
        let mut costs: Vec<f64> = pop.iter().map(|s| s.cost).collect();
        costs.sort_by(f64::total_cmp);
        let n = costs.len();
        let median = if n % 2 == 1 { costs[n / 2] } else { 0.5 * (costs[n / 2 - 1] + costs[n / 2]) };
        let g = Generation {
            index,
            best: pop[0].cost,
            mean: costs.iter().sum::<f64>() / n as f64,
            median,
            best_success_rate: pop[0].success_rate(),
            trials,
        };
        on_generation(&g);
        history.push(g);
        if index + 1 == op.generations {
            break;
        }
        let children: Vec<Genome> = (op.elite..op.population)
            .map(|_| {
                let a = tournament(&pop, op.tournament, &mut rng).genome;
                let b = tournament(&pop, op.tournament, &mut rng).genome;
                child(&a, &b, &op, &mut rng)
            })
            .collect();
        trials = children.len() * t.cases * t.seeds.len();
        let mut next: Vec<Scored> = pop[..op.elite].to_vec();
        next.extend(evaluate_all(t, &children, evaluate, on_trial));
        pop = next;
    }
    by_cost(&mut pop);
    Outcome { best: pop[0].clone(), base, history }
}
