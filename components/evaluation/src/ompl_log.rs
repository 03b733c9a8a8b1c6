//! OMPL's benchmark log format (what `ompl::tools::Benchmark::saveResultsToFile` writes), so that
//! merlin's trials go through OMPL's own `ompl_benchmark_statistics.py` into the SQLite database
//! Planner Arena (plannerarena.org) opens, beside OMPL's planners.
//!
//! One log is one experiment (one problem, or one MovingAI scenario file), with one block per
//! planner: its run properties (name and SQL type), one line per run (`v; v; …; `), and, for an
//! anytime planner, the progress of each run (`t,cost,;t,cost,;…`). Failures stay in: a run that
//! found nothing has `solved` 0, its status, and the time it spent.

use std::fmt::Write;

/// OMPL's `PlannerStatus` names, in its order: the `status` enum of every run.
pub const STATUS: [&str; 10] = [
    "Unknown status",
    "Invalid start",
    "Invalid goal",
    "Unrecognized goal type",
    "Timeout",
    "Approximate solution",
    "Exact solution",
    "Crash",
    "Abort",
    "Infeasible",
];

/// Index of "Exact solution" in [`STATUS`].
pub const EXACT: usize = 6;
/// Index of "Timeout" in [`STATUS`].
pub const TIMEOUT: usize = 4;
/// Index of "Invalid start" in [`STATUS`].
pub const INVALID_START: usize = 1;
/// Index of "Invalid goal" in [`STATUS`].
pub const INVALID_GOAL: usize = 2;
/// Index of "Infeasible" in [`STATUS`]: a complete search that ran out of states.
pub const INFEASIBLE: usize = 9;

/// SQL type of a run property.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// A floating-point number.
    Real,
    /// A whole number.
    Integer,
    /// 0 or 1.
    Boolean,
    /// An index into the `status` enum.
    Enum,
}

impl Kind {
    fn sql(self) -> &'static str {
        match self {
            Kind::Real => "REAL",
            Kind::Integer => "INTEGER",
            Kind::Boolean => "BOOLEAN",
            Kind::Enum => "ENUM",
        }
    }
}

/// One planner (configuration) of an experiment.
#[derive(Debug, Clone)]
pub struct PlannerBlock {
    /// Its name, e.g. `merlin_default` (OMPL's own read `geometric_RRTstar`).
    pub name: String,
    /// Its settings, one `key = value` line each (Planner Arena shows them).
    pub settings: Vec<String>,
    /// Run properties: name (spaces allowed, as OMPL's `solution length`) and type.
    pub properties: Vec<(String, Kind)>,
    /// One row per run, a value per property; NaN and infinity are written `nan`/`inf`, which the
    /// parser stores as NULL.
    pub runs: Vec<Vec<f64>>,
    /// Progress of each run: (time [s], best cost) points, empty for a planner that reports none.
    pub progress: Vec<Vec<(f64, f64)>>,
}

/// One experiment: a problem and the planners run on it.
#[derive(Debug, Clone)]
pub struct Experiment {
    /// Name, e.g. the scene's.
    pub name: String,
    /// The problem, in words (start, goal, robot, map): the log's setup block.
    pub setup: String,
    /// Host name.
    pub host: String,
    /// CPU model, the log's cpuinfo block.
    pub cpu: String,
    /// Start time, as text.
    pub date: String,
    /// First seed.
    pub seed: u64,
    /// Time limit per run [s].
    pub time_limit: f64,
    /// Runs per planner.
    pub runs: usize,
    /// Wall-clock seconds the whole experiment took.
    pub total_time: f64,
    /// The planners.
    pub planners: Vec<PlannerBlock>,
}

fn value(v: f64, kind: Kind) -> String {
    if v.is_nan() {
        "nan".into()
    } else if v.is_infinite() {
        "inf".into()
    } else {
        match kind {
            Kind::Real => format!("{v}"),
            _ => format!("{}", v.round() as i64),
        }
    }
}

/// One line of text: newlines would end a field of the format.
fn line(s: &str) -> String {
    s.replace(['\n', '\r'], " ")
}

impl Experiment {
    /// The log's text.
    pub fn to_log(&self) -> String {
        let mut s = String::new();
        // `writeln!` into a String cannot fail
        let _ = writeln!(s, "merlin version {}", env!("CARGO_PKG_VERSION"));
        let _ = writeln!(s, "Experiment {}", line(&self.name));
        let _ = writeln!(s, "0 experiment properties");
        let _ = writeln!(s, "Running on {}", line(&self.host));
        let _ = writeln!(s, "Starting at {}", line(&self.date));
        let _ = writeln!(s, "<<<|\n{}\n|>>>", self.setup.trim_end());
        let _ = writeln!(s, "<<<|\n{}\n|>>>", self.cpu.trim_end());
        let _ = writeln!(s, "{} is the random seed", self.seed);
        let _ = writeln!(s, "{} seconds per run", self.time_limit);
        let _ = writeln!(s, "0 MB per run");
        let _ = writeln!(s, "{} runs per planner", self.runs);
        let _ = writeln!(s, "{} seconds spent to collect the data", self.total_time);
        let _ = writeln!(s, "1 enum types");
        let _ = writeln!(s, "status|{}", STATUS.join("|"));
        let _ = writeln!(s, "{} planners", self.planners.len());
        for p in &self.planners {
            let _ = writeln!(s, "{}", line(&p.name));
            let _ = writeln!(s, "{} common properties", p.settings.len());
            for set in &p.settings {
                let _ = writeln!(s, "{}", line(set));
            }
            let _ = writeln!(s, "{} properties for each run", p.properties.len());
            for (name, kind) in &p.properties {
                let _ = writeln!(s, "{} {}", line(name), kind.sql());
            }
            let _ = writeln!(s, "{} runs", p.runs.len());
            for r in &p.runs {
                for (v, (_, kind)) in r.iter().zip(&p.properties) {
                    let _ = write!(s, "{}; ", value(*v, *kind));
                }
                s.push('\n');
            }
            if p.progress.iter().any(|r| !r.is_empty()) {
                let _ = writeln!(s, "2 progress properties for each run\ntime REAL\nbest cost REAL");
                let _ = writeln!(s, "{} runs", p.progress.len());
                for r in &p.progress {
                    for (t, c) in r {
                        let _ = write!(s, "{},{},;", value(*t, Kind::Real), value(*c, Kind::Real));
                    }
                    s.push('\n');
                }
            }
            s.push_str(".\n");
        }
        s
    }
}

/// This machine's host name and CPU model (from /proc), for the log's header; `unknown` where
/// /proc does not say.
pub fn machine() -> (String, String) {
    let host = std::fs::read_to_string("/proc/sys/kernel/hostname").map(|s| s.trim().to_string()).unwrap_or_else(|_| "unknown".into());
    let cpus = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
    let model = cpus.lines().find_map(|l| l.strip_prefix("model name").map(|r| r.trim_start_matches([' ', '\t', ':']).to_string()));
    let n = cpus.lines().filter(|l| l.starts_with("processor")).count();
    (host, format!("{} x {}", n, model.unwrap_or_else(|| "unknown".into())))
}

/// The current UTC time, RFC 3339 to the second (`2026-12-13T19:00:00Z`).
pub fn now_utc() -> String {
    humantime::format_rfc3339_seconds(std::time::SystemTime::now()).to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_the_blocks_the_parser_reads() {
        let e = Experiment {
            name: "office".into(),
            setup: "start (1, 1, 0)\ngoal (5, 5, 0)".into(),
            host: "h".into(),
            cpu: "2 x cpu".into(),
            date: "2026-12-13 19:00:00".into(),
            seed: 1,
            time_limit: 1.0,
            runs: 2,
            total_time: 0.5,
            planners: vec![PlannerBlock {
                name: "merlin_default".into(),
                settings: vec!["k = 5".into()],
                properties: vec![("time".into(), Kind::Real), ("solved".into(), Kind::Boolean), ("status".into(), Kind::Enum)],
                runs: vec![vec![0.25, 1.0, EXACT as f64], vec![1.0, 0.0, TIMEOUT as f64]],
                progress: vec![vec![(0.1, 3.0), (0.2, 2.5)], vec![]],
            }],
        };
        let log = e.to_log();
        assert!(log.starts_with("merlin version "));
        assert!(log.contains("\n1 is the random seed\n1 seconds per run\n0 MB per run\n2 runs per planner\n"));
        assert!(log.contains("\n3 properties for each run\ntime REAL\nsolved BOOLEAN\nstatus ENUM\n2 runs\n0.25; 1; 6; \n1; 0; 4; \n"));
        assert!(log.contains("2 progress properties for each run\ntime REAL\nbest cost REAL\n2 runs\n0.1,3,;0.2,2.5,;\n\n.\n"));
    }

    #[test]
    fn civil_date() {
        let d = now_utc();
        assert_eq!(d.len(), 20);
        assert!(d.starts_with("20"), "{d}");
    }
}
