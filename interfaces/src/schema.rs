//! JSON Schemas of the messages as they appear in JSON (recordings, `merlin-topic echo`), so
//! standard MCAP tools (Foxglove, `mcap cat`) decode a recording without merlin's code.

use serde_json::{Value, json};

fn number(description: &str) -> Value {
    json!({ "type": "number", "description": description })
}

fn integer(description: &str) -> Value {
    json!({ "type": "integer", "minimum": 0, "description": description })
}

fn object(properties: Value) -> Value {
    let required: Vec<Value> = properties.as_object().map(|o| o.keys().map(|k| json!(k)).collect()).unwrap_or_default();
    json!({ "type": "object", "properties": properties, "required": required })
}

fn header() -> Value {
    object(json!({
        "stamp_ns": integer("time of the data [ns] on the robot's clock"),
        "seq": integer("sequence number per publisher, +1 per message"),
        "frame": { "type": "string", "enum": ["map", "odom", "base_link"], "description": "REP-105 frame" },
    }))
}

fn pose() -> Value {
    object(json!({ "x": number("x [m]"), "y": number("y [m]"), "theta": number("heading [rad], counter-clockwise from +x") }))
}

fn string(description: &str) -> Value {
    json!({ "type": "string", "description": description })
}

/// The JSON Schema (draft 2020-12) of payload type `payload` (a [`Topic::payload`](crate::Topic)),
/// or `None` for a type merlin does not know.
pub fn json_schema(payload: &str) -> Option<Value> {
    let body = match payload {
        "VehicleState" => object(json!({
            "header": header(), "pose": pose(), "v": number("speed [m/s], negative in reverse"), "phi": number("steering angle [rad]"),
        })),
        "Goal" => object(json!({
            "header": header(), "pose": pose(), "pos_tol": number("position tolerance [m]"),
            "yaw_tol": number("heading tolerance [rad]"), "heading_free": { "type": "boolean", "description": "any heading will do" },
        })),
        "ReplanRequest" => object(json!({
            "header": header(), "pose": pose(), "phi": number("steering angle [rad]"),
            "plan_id": integer("the trajectory given up"),
            "reason": { "type": "string", "enum": ["no_manoeuvre", "left_manoeuvre", "deviated_again", "stuck"] },
            "attempt": integer("1 for the first request, more for its repetitions"),
        })),
        "ClearRequest" => object(json!({
            "header": header(), "x": number("centre x [m]"), "y": number("centre y [m]"), "radius": number("radius [m]"),
        })),
        "DriveCommand" => object(json!({ "header": header(), "speed": number("speed [m/s]"), "steer": number("steering angle [rad]") })),
        "Status" => object(json!({
            "header": header(), "node": string("the reporting node"),
            "level": { "type": "string", "enum": ["ok", "warn", "error"] },
            "code": integer("node-specific state code"), "reason": string("why, for a person"),
        })),
        "TrackingState" => object(json!({
            "header": header(), "plan_id": integer("the trajectory followed"),
            "phase": { "type": "string", "enum": ["idle", "following", "correcting", "replanning", "holding", "reached"] },
            "stage": integer("stage of the position correction, 1-3 (0: not tracking)"),
            "cross_track": number("cross-track error, left positive [m]"), "heading": number("heading error [rad]"),
            "along": number("along-track error [m]"), "index": integer("reference point"),
            "corrections": integer("manoeuvres so far"), "replans": integer("replans asked so far"),
        })),
        "EStop" => object(json!({
            "header": header(), "engaged": { "type": "boolean", "description": "true: stop and stay stopped; false: release" },
            "source": string("who sent it"), "reason": string("why, for a person (required)"),
        })),
        "PoseEstimate" => object(json!({
            "header": header(), "pose": pose(),
            "covariance": { "type": "array", "items": { "type": "number" }, "minItems": 9, "maxItems": 9,
                            "description": "covariance of (x, y, theta), row-major [m^2, m rad, rad^2]" },
            "map_to_odom": pose(), "particles": integer("particles behind the estimate"),
        })),
        "Heartbeat" => object(json!({ "header": header(), "node": string("the node"), "pid": integer("its process id") })),
        "Grid" => object(json!({
            "info": object(json!({
                "header": header(), "width": integer("columns"), "height": integer("rows"),
                "resolution": number("cell edge [m]"), "origin": pose(),
            })),
            "cells": { "type": "array", "items": { "type": "integer", "minimum": -1, "maximum": 100 },
                       "description": "row-major from the bottom row: 0 free ... 100 occupied, -1 unknown" },
        })),
        "Trajectory" => object(json!({
            "info": object(json!({
                "header": header(), "plan_id": integer("the plan"), "goal": pose(), "seed": integer("the planner's seed"),
                "hold": { "type": "boolean", "description": "stand still: the planner is replanning (no points)" },
                "recovery": { "type": "boolean", "description": "a recovery manoeuvre, not a way to the goal" },
            })),
            "points": { "type": "array", "items": object(json!({
                "t": number("time since the start [s]"), "x": number("x [m]"), "y": number("y [m]"), "theta": number("heading [rad]"),
                "phi": number("steering angle [rad]"), "v": number("speed [m/s]"), "vs": number("steering rate [rad/s]"),
                "cusp": { "type": "boolean", "description": "the driving direction reverses here" },
            })) },
        })),
        "Scan" => object(json!({
            "info": object(json!({
                "header": header(), "angle_min": number("first beam [rad]"), "angle_increment": number("between beams [rad]"),
                "range_min": number("shortest valid range [m]"), "range_max": number("longest valid range [m]"),
            })),
            "ranges": { "type": "array", "items": { "type": ["number", "null"] }, "description": "[m]; null: no return" },
        })),
        "ParticleCloud" => object(json!({
            "info": object(json!({
                "header": header(), "total": integer("particles the filter holds, more than listed when thinned"),
            })),
            "particles": { "type": "array", "items": object(json!({
                "x": number("[m]"), "y": number("[m]"), "theta": number("heading [rad]"),
                "weight": number("the listed particles' weights sum to 1"),
            })) },
        })),
        "PlanTree" => object(json!({
            "info": object(json!({
                "header": header(), "plan_id": integer("the plan"), "iterations": integer("search iterations"),
                "edges_total": integer("edges of the tree, more than listed when cut"),
                "with_samples": { "type": "boolean", "description": "edges carry their samples" },
            })),
            "edges": { "type": "array", "items": object(json!({
                "iteration": integer("the iteration that added the edge"),
                "points": { "type": "array", "items": { "type": "array", "items": { "type": "number" }, "minItems": 2, "maxItems": 2 },
                            "description": "(x, y) [m] from parent to child" },
                "sample": { "type": "array", "items": { "type": "number" }, "minItems": 3, "maxItems": 3,
                            "description": "the sample (x, y, heading) grown toward" },
            })) },
        })),
        _ => return None,
    };
    let mut schema = body;
    schema["$schema"] = json!("https://json-schema.org/draft/2020-12/schema");
    schema["title"] = json!(format!("merlin.{payload}"));
    Some(schema)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::*;

    /// Checks `value` against the parts of JSON Schema that [`json_schema`] uses.
    fn conforms(schema: &Value, value: &Value, at: &str) -> Result<(), String> {
        let types: Vec<&str> = match &schema["type"] {
            Value::String(t) => vec![t.as_str()],
            Value::Array(ts) => ts.iter().filter_map(Value::as_str).collect(),
            _ => vec![],
        };
        let kind = match value {
            Value::Null => "null",
            Value::Bool(_) => "boolean",
            Value::Number(n) if n.is_i64() || n.is_u64() => "integer",
            Value::Number(_) => "number",
            Value::String(_) => "string",
            Value::Array(_) => "array",
            Value::Object(_) => "object",
        };
        let allowed = types.is_empty() || types.contains(&kind) || (kind == "integer" && types.contains(&"number"));
        if !allowed {
            return Err(format!("{at}: a {kind}, the schema says {types:?}"));
        }
        if let (Some(props), Value::Object(o)) = (schema["properties"].as_object(), value) {
            for k in o.keys() {
                props.get(k).ok_or(format!("{at}.{k}: not in the schema"))?;
            }
            for (k, s) in props {
                conforms(s, o.get(k).ok_or(format!("{at}.{k}: missing"))?, &format!("{at}.{k}"))?;
            }
        }
        if let (Some(items), Value::Array(a)) = (schema.get("items"), value) {
            for (i, v) in a.iter().enumerate() {
                conforms(items, v, &format!("{at}[{i}]"))?;
            }
        }
        Ok(())
    }

    fn check<M: serde::Serialize>(payload: &str, m: &M) {
        let schema = json_schema(payload).unwrap_or_else(|| panic!("no schema for {payload}"));
        let value = serde_json::to_value(m).unwrap();
        conforms(&schema, &value, payload).unwrap_or_else(|e| panic!("{e}\n{value}"));
    }

    #[test]
    fn every_topic_has_a_schema_its_messages_conform_to() {
        let h = Header { stamp_ns: 1, seq: 2, frame: Frame::Odom };
        for t in topics::ALL {
            assert!(json_schema(t.payload).is_some(), "{}: no schema for {}", t.name, t.payload);
        }
        check("VehicleState", &VehicleState { header: h, pose: Pose2 { x: 1.5, y: 2.0, theta: 0.1 }, v: 0.3, phi: -0.1 });
        check("Goal", &Goal { header: h, pose: Pose2::default(), pos_tol: 0.5, yaw_tol: 0.7, heading_free: false });
        check("DriveCommand", &DriveCommand { header: h, speed: 0.5, steer: 0.1 });
        check("ReplanRequest", &ReplanRequest { header: h, reason: ReplanReason::LeftManoeuvre, attempt: 2, ..Default::default() });
        check("ClearRequest", &ClearRequest { header: h, x: 1.0, y: 2.0, radius: 2.0 });
        check("Status", &Status { header: h, node: text("planning"), level: Level::Warn, code: 3, reason: text("why") });
        check("TrackingState", &TrackingState { header: h, phase: TrackingPhase::Correcting, stage: 2, ..Default::default() });
        check("EStop", &EStop { header: h, engaged: true, source: text("estop"), reason: text("a person in the way") });
        check(
            "PoseEstimate",
            &PoseEstimate { header: h, covariance: [0.01, 0.0, 0.0, 0.0, 0.01, 0.0, 0.0, 0.0, 0.001], ..Default::default() },
        );
        check("Heartbeat", &Heartbeat { header: h, node: text("bridge"), pid: 42 });
        check("Grid", &Grid { info: GridHeader { width: 2, height: 1, resolution: 0.1, ..Default::default() }, cells: vec![-1, 100] });
        check(
            "Trajectory",
            &Trajectory { info: TrajectoryHeader::default(), points: vec![TrajectoryPoint { cusp: true, ..Default::default() }] },
        );
        check("Scan", &Scan { info: ScanHeader::default(), ranges: vec![1.0, f32::INFINITY] });
        check("PlanTree", &PlanTree { info: PlanTreeHeader::default(), edges: vec![TreeEdge::default()] });
        check("ParticleCloud", &ParticleCloud { info: ParticlesHeader::default(), particles: vec![Particle::default()] });
        assert!(conforms(&json_schema("Goal").unwrap(), &serde_json::json!({"header": 1}), "Goal").is_err(), "the check can fail");
    }
}
