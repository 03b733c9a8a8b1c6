//! merlin's settings: the files shipped in `config/` (robot, planner presets, tracker gains,
//! simulator) are compiled in, so every program runs from anywhere; `--robot FILE`,
//! `--config FILE` and the like read others. Errors name the file and the field.

#![warn(missing_docs)]

pub mod state_file;

use std::path::Path;

use anyhow::{Context, Result, anyhow};
use merlin_planner::{PlannerConfig, Robot};
use serde::Deserialize;

/// The shipped presets, by name.
pub const PRESETS: &[(&str, &str)] = &[
    ("default", include_str!("../../../config/planner/default.toml")),
    ("paper", include_str!("../../../config/planner/paper.toml")),
    ("paper-adaptive", include_str!("../../../config/planner/paper-adaptive.toml")),
    ("paper-connect", include_str!("../../../config/planner/paper-connect.toml")),
    ("paper-shortcut", include_str!("../../../config/planner/paper-shortcut.toml")),
    ("paper-guided", include_str!("../../../config/planner/paper-guided.toml")),
    ("rrt-star", include_str!("../../../config/planner/rrt-star.toml")),
    ("hybrid-astar", include_str!("../../../config/planner/hybrid-astar.toml")),
    // made by `merlin tune` from `paper`, one per scene of the paper (README, "Table 1")
    ("tuned-office", include_str!("../../../config/planner/tuned-office.toml")),
    ("tuned-urban", include_str!("../../../config/planner/tuned-urban.toml")),
    ("tuned-landscape", include_str!("../../../config/planner/tuned-landscape.toml")),
];

/// The shipped settings of `merlin tune` (`config/tune.toml`).
pub const TUNE: &str = include_str!("../../../config/tune.toml");

/// The shipped robot.
const MERLIN: &str = include_str!("../../../config/robot/merlin.toml");

/// The office scene (`config/scenes/office.json`): `merlin run`'s map when none is given, and
/// the bus benchmarks' world.
pub const OFFICE_SCENE: &str = include_str!("../../../config/scenes/office.json");

/// A compiled-in node settings file: its path in the repository (for error messages) and its text.
pub type Shipped = (&'static str, &'static str);

/// The tracker's settings (`config/nodes/tracking.toml`, table `[tracking]`).
pub const TRACKING: Shipped = ("config/nodes/tracking.toml", include_str!("../../../config/nodes/tracking.toml"));

/// The planning node's recovery behaviours (`config/nodes/recovery.toml`, table `[recovery]`).
pub const RECOVERY: Shipped = ("config/nodes/recovery.toml", include_str!("../../../config/nodes/recovery.toml"));

/// The simulated rover's settings (`config/nodes/sim.toml`, table `[sim]`).
pub const SIM: Shipped = ("config/nodes/sim.toml", include_str!("../../../config/nodes/sim.toml"));

/// The localisation's particle filter (`config/nodes/localisation.toml`).
pub const LOCALISATION: Shipped = ("config/nodes/localisation.toml", include_str!("../../../config/nodes/localisation.toml"));

/// The process graph (`config/graph.toml`): the rover with the simulated bridge on the office
/// scene; `merlin run` and the benchmarks start from it.
pub const GRAPH: Shipped = ("config/graph.toml", include_str!("../../../config/graph.toml"));

/// Reads table `[table]` of `path`, or of the shipped file when no path is given.
pub fn node_table<T: serde::de::DeserializeOwned>(path: Option<&Path>, table_name: &str, shipped: Shipped) -> Result<T> {
    table(path, table_name, shipped.0, shipped.1)
}

/// Parses a pose option `X,Y,THETA` [m, m, rad]; errors name the option `--{what}`.
pub fn parse_pose(what: &str, s: &str) -> Result<(f64, f64, f64)> {
    let v: Vec<&str> = s.split(',').map(str::trim).collect();
    if v.len() != 3 {
        return Err(anyhow!("--{what}: expected X,Y,THETA, got {s:?}"));
    }
    let mut out = [0.0; 3];
    for (i, (t, name)) in v.iter().zip(["X", "Y", "THETA"]).enumerate() {
        out[i] = t.parse::<f64>().map_err(|_| anyhow!("--{what}: {name} is not a number: {t:?}"))?;
        if !out[i].is_finite() {
            return Err(anyhow!("--{what}: {name} must be finite, got {t}"));
        }
    }
    Ok((out[0], out[1], out[2]))
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct PlannerFile {
    planner: PlannerConfig,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RobotFile {
    robot: Robot,
}

fn parse_planner(name: &str, text: &str) -> Result<PlannerConfig> {
    let f: PlannerFile = toml::from_str(text).map_err(|e| anyhow!("{name}: {e}"))?;
    f.planner.validate().map_err(|e| anyhow!("{name}: {e}"))?;
    Ok(f.planner)
}

/// The planner preset: `--config FILE` if given, else the shipped preset `name`.
pub fn planner(name: &str, file: Option<&Path>) -> Result<PlannerConfig> {
    if let Some(p) = file {
        let text = std::fs::read_to_string(p).with_context(|| format!("{}: cannot read", p.display()))?;
        return parse_planner(&p.display().to_string(), &text);
    }
    let (_, text) = PRESETS.iter().find(|(n, _)| *n == name).ok_or_else(|| {
        anyhow!("unknown preset {name:?}; the presets are: {}", PRESETS.iter().map(|p| p.0).collect::<Vec<_>>().join(", "))
    })?;
    parse_planner(&format!("config/planner/{name}.toml"), text)
}

/// Reads table `[table]` of TOML file `path` as a `T` (unknown fields refused), or the shipped
/// `default_text` (named `default_name` in errors) when no file is given.
pub fn table<T: serde::de::DeserializeOwned>(path: Option<&Path>, table: &str, default_name: &str, default_text: &str) -> Result<T> {
    let (name, text) = match path {
        Some(p) => (p.display().to_string(), std::fs::read_to_string(p).with_context(|| format!("{}: cannot read", p.display()))?),
        None => (default_name.to_string(), default_text.to_string()),
    };
    let mut doc: toml::Table = toml::from_str(&text).map_err(|e| anyhow!("{name}: {e}"))?;
    if let Some(other) = doc.keys().find(|k| k.as_str() != table) {
        return Err(anyhow!("{name}: unknown table [{other}] (expected [{table}])"));
    }
    let value = doc.remove(table).ok_or_else(|| anyhow!("{name}: missing table [{table}]"))?;
    serde_path_to_error::deserialize(value).map_err(|e| anyhow!("{name}: {table}.{}: {}", e.path(), e.inner()))
}

/// The robot: `--robot FILE` if given, else MERLIN.
pub fn robot(file: Option<&Path>) -> Result<Robot> {
    let (name, text) = match file {
        Some(p) => (p.display().to_string(), std::fs::read_to_string(p).with_context(|| format!("{}: cannot read", p.display()))?),
        None => ("config/robot/merlin.toml".to_string(), MERLIN.to_string()),
    };
    let f: RobotFile = toml::from_str(&text).map_err(|e| anyhow!("{name}: {e}"))?;
    f.robot.validate().map_err(|e| anyhow!("{name}: {e}"))?;
    Ok(f.robot)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shipped_files_parse() {
        for (n, _) in PRESETS {
            planner(n, None).unwrap();
        }
        robot(None).unwrap();
        assert!(planner("nope", None).unwrap_err().to_string().contains("unknown preset"));
    }

    #[test]
    fn poses_parse_and_errors_name_the_option() {
        assert_eq!(parse_pose("goal", "1, -2.5,0.3").unwrap(), (1.0, -2.5, 0.3));
        assert!(parse_pose("goal", "1,2").unwrap_err().to_string().contains("--goal"));
        assert!(parse_pose("start", "1,x,0").unwrap_err().to_string().contains("Y is not a number"));
        assert!(parse_pose("start", "1,inf,0").unwrap_err().to_string().contains("finite"));
    }

    #[test]
    fn errors_name_file_and_field() {
        let text: String =
            PRESETS[0].1.lines().map(|l| if l.starts_with("k = ") { "k = \"five\"\n".to_string() } else { format!("{l}\n") }).collect();
        let e = parse_planner("x.toml", &text).unwrap_err().to_string();
        assert!(e.contains("x.toml") && e.contains("k"), "{e}");
        let text = PRESETS[0].1.replace("t_min = 0.5", "t_min = -0.5");
        let e = parse_planner("x.toml", &text).unwrap_err().to_string();
        assert!(e.contains("x.toml") && e.contains("planner.t_min"), "{e}");
    }
}
