//! The `merlin-scene/1` JSON format (`config/scenes/FORMAT.md`).

use std::path::Path;

use merlin_world::{Bounds, Mover, Obstacle, Scene};
use serde::{Deserialize, Serialize};

use crate::MapError;

/// The optional `robot` block: the robot the scene is meant for (disc footprint).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneRobot {
    /// Wheelbase [m].
    #[serde(default = "d_wheelbase")]
    pub wheelbase: f64,
    /// Collision disc radius [m].
    #[serde(default = "d_radius")]
    pub radius: f64,
    /// Largest steering angle [rad].
    #[serde(default = "d_max_steer")]
    pub max_steer: f64,
    /// Largest steering rate [rad/s].
    #[serde(default = "d_max_steer_rate")]
    pub max_steer_rate: f64,
    /// Slowest forward speed [m/s].
    #[serde(default = "d_v_min")]
    pub v_min: f64,
    /// Fastest forward speed [m/s].
    #[serde(default = "d_v_max")]
    pub v_max: f64,
    /// Whether reversing is allowed.
    #[serde(default)]
    pub reverse: bool,
}

impl SceneRobot {
    /// The robot this block describes: its geometry and limits, a disc footprint and no safety
    /// margin (the scene's validity rule is touch-exact, as the OMPL peer checks it), with the
    /// resolutions and servo of `base`.
    pub fn to_robot(&self, base: &merlin_planner::Robot) -> merlin_planner::Robot {
        merlin_planner::Robot {
            name: "scene".into(),
            wheelbase: self.wheelbase,
            max_steer: self.max_steer,
            max_steer_rate: self.max_steer_rate,
            v_min: self.v_min,
            v_max: self.v_max,
            reverse: self.reverse,
            v_reverse_max: None,
            footprint: merlin_world::Footprint::Disc { radius: self.radius },
            safety_margin: 0.0,
            ..base.clone()
        }
    }
}

fn d_wheelbase() -> f64 {
    0.3
}
fn d_radius() -> f64 {
    0.25
}
fn d_max_steer() -> f64 {
    std::f64::consts::FRAC_PI_6
}
fn d_max_steer_rate() -> f64 {
    1.0
}
fn d_v_min() -> f64 {
    0.1
}
fn d_v_max() -> f64 {
    1.0
}

/// The optional `planning` block (the OMPL peer's settings for this scene).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenePlanning {
    /// Time per trial [s].
    pub time_limit: Option<f64>,
    /// Integration and collision-check step [s].
    pub dt: Option<f64>,
    /// Shortest expansion [s].
    pub t_min: Option<f64>,
    /// Longest expansion [s].
    pub t_max: Option<f64>,
    /// Goal bias.
    pub goal_bias: Option<f64>,
}

/// A start pose.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenePose {
    /// x [m].
    pub x: f64,
    /// y [m].
    pub y: f64,
    /// Heading [rad].
    pub theta: f64,
    /// Steering angle [rad].
    #[serde(default)]
    pub phi: f64,
}

/// The goal region.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneGoal {
    /// x [m].
    pub x: f64,
    /// y [m].
    pub y: f64,
    /// Heading [rad].
    pub theta: f64,
    /// Position tolerance [m].
    #[serde(default = "d_pos_tol")]
    pub pos_tol: f64,
    /// Heading tolerance [rad]; null or missing ignores the heading.
    #[serde(default)]
    pub yaw_tol: Option<f64>,
}

fn d_pos_tol() -> f64 {
    0.5
}

/// One obstacle as written; a flat struct (not a tagged enum) so that errors carry the field path.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
struct JsonObstacle {
    #[serde(rename = "type")]
    kind: String,
    cx: f64,
    cy: f64,
    w: Option<f64>,
    h: Option<f64>,
    #[serde(default)]
    angle: f64,
    r: Option<f64>,
    #[serde(default)]
    #[allow(dead_code)]
    tag: Option<String>,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
struct JsonScene {
    schema: String,
    name: String,
    #[serde(default)]
    #[allow(dead_code)]
    description: Option<String>,
    #[serde(default)]
    #[allow(dead_code)]
    units: Option<String>,
    bounds: Bounds,
    #[serde(default)]
    robot: Option<SceneRobot>,
    #[serde(default)]
    planning: Option<ScenePlanning>,
    start: ScenePose,
    goal: SceneGoal,
    obstacles: Vec<JsonObstacle>,
    #[serde(default)]
    movers: Vec<Mover>,
}

/// A parsed scene file.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SceneFile {
    /// Scene name.
    pub name: String,
    /// The walls.
    pub bounds: Bounds,
    /// The robot block, if present.
    pub robot: Option<SceneRobot>,
    /// The planning block, if present.
    pub planning: Option<ScenePlanning>,
    /// The scene's start.
    pub start: ScenePose,
    /// The scene's goal.
    pub goal: SceneGoal,
    /// The obstacles.
    pub obstacles: Vec<Obstacle>,
    /// Discs that walk a path (the simulated world only; the map never holds them).
    pub movers: Vec<Mover>,
}

impl SceneFile {
    /// The geometry, for [`merlin_world::World::from_scene`].
    pub fn scene(&self) -> Scene {
        Scene { bounds: self.bounds, obstacles: self.obstacles.clone() }
    }
}

/// The schema string this parser reads.
pub const SCHEMA: &str = "merlin-scene/1";

/// Parses a scene file's bytes; `path` names it in errors.
pub fn parse(path: &Path, bytes: &[u8]) -> Result<SceneFile, MapError> {
    let de = &mut serde_json::Deserializer::from_slice(bytes);
    let raw: JsonScene = serde_path_to_error::deserialize(de).map_err(|e| {
        let field = e.path().to_string();
        let inner = e.into_inner();
        MapError::invalid(path, if field == "." { format!("line {}", inner.line()) } else { field }, inner.to_string())
    })?;
    if raw.schema != SCHEMA {
        return Err(MapError::invalid(path, "schema", format!("expected \"{SCHEMA}\", got \"{}\"", raw.schema)));
    }
    let mut obstacles = Vec::with_capacity(raw.obstacles.len());
    for (i, o) in raw.obstacles.iter().enumerate() {
        let need = |v: Option<f64>, f: &str| {
            v.ok_or_else(|| MapError::invalid(path, format!("obstacles[{i}].{f}"), format!("missing (required for type {:?})", o.kind)))
        };
        let extra = |v: Option<f64>, f: &str| match v {
            Some(_) => Err(MapError::invalid(path, format!("obstacles[{i}].{f}"), format!("not a field of type {:?}", o.kind))),
            None => Ok(()),
        };
        obstacles.push(match o.kind.as_str() {
            "rect" => {
                extra(o.r, "r")?;
                Obstacle::Rect { cx: o.cx, cy: o.cy, w: need(o.w, "w")?, h: need(o.h, "h")?, angle: o.angle }
            }
            "circle" => {
                extra(o.w, "w")?;
                extra(o.h, "h")?;
                Obstacle::Circle { cx: o.cx, cy: o.cy, r: need(o.r, "r")? }
            }
            other => {
                return Err(MapError::invalid(
                    path,
                    format!("obstacles[{i}].type"),
                    format!("expected \"rect\" or \"circle\", got {other:?}"),
                ));
            }
        });
    }
    let file = SceneFile {
        name: raw.name,
        bounds: raw.bounds,
        robot: raw.robot,
        planning: raw.planning,
        start: raw.start,
        goal: raw.goal,
        obstacles,
        movers: raw.movers,
    };
    file.scene().validate().map_err(|e| MapError::world(path, e))?;
    for (i, m) in file.movers.iter().enumerate() {
        m.validate(&format!("movers[{i}]")).map_err(|e| MapError::world(path, e))?;
    }
    for (f, v) in [
        ("start.x", file.start.x),
        ("start.y", file.start.y),
        ("start.theta", file.start.theta),
        ("start.phi", file.start.phi),
        ("goal.x", file.goal.x),
        ("goal.y", file.goal.y),
        ("goal.theta", file.goal.theta),
    ] {
        if !v.is_finite() {
            return Err(MapError::invalid(path, f, format!("must be a finite number, got {v}")));
        }
    }
    if !(file.goal.pos_tol.is_finite() && file.goal.pos_tol > 0.0) {
        return Err(MapError::invalid(path, "goal.pos_tol", format!("must be > 0, got {}", file.goal.pos_tol)));
    }
    if let Some(t) = file.goal.yaw_tol
        && !(t.is_finite() && t > 0.0)
    {
        return Err(MapError::invalid(path, "goal.yaw_tol", format!("must be > 0 or null, got {t}")));
    }
    Ok(file)
}

#[cfg(test)]
mod tests {
    use super::*;

    const OK: &str = r#"{"schema":"merlin-scene/1","name":"t","bounds":{"xmin":0,"xmax":10,"ymin":0,"ymax":5},
        "start":{"x":1,"y":1,"theta":0},"goal":{"x":9,"y":4,"theta":0,"yaw_tol":null},
        "obstacles":[{"type":"rect","cx":5,"cy":2,"w":1,"h":1,"tag":"box"},{"type":"circle","cx":2,"cy":4,"r":0.5}]}"#;

    #[test]
    fn parses_a_scene() {
        let s = parse(Path::new("t.json"), OK.as_bytes()).unwrap();
        assert_eq!(s.obstacles.len(), 2);
        assert_eq!(s.goal.pos_tol, 0.5);
        assert_eq!(s.goal.yaw_tol, None);
    }

    #[test]
    fn names_the_bad_field() {
        let bad = OK.replace(r#""r":0.5"#, r#""r":"big""#);
        let e = parse(Path::new("t.json"), bad.as_bytes()).unwrap_err().to_string();
        assert!(e.contains("t.json") && e.contains("obstacles[1].r"), "{e}");
        let bad = OK.replace(r#""w":1,"#, r#""w":-1,"#);
        let e = parse(Path::new("t.json"), bad.as_bytes()).unwrap_err().to_string();
        assert!(e.contains("obstacles[0].w"), "{e}");
        let bad = OK.replace("merlin-scene/1", "other/2");
        assert!(parse(Path::new("t.json"), bad.as_bytes()).unwrap_err().to_string().contains("schema"));
        let bad = OK.replace(r#""theta":0},"goal""#, r#""theta":0,"speed":3},"goal""#);
        let e = parse(Path::new("t.json"), bad.as_bytes()).unwrap_err().to_string();
        assert!(e.contains("start") && e.contains("speed"), "{e}");
    }
}
