//! `merlin bench` end to end: its OMPL benchmark logs go through OMPL's own parser
//! (`ompl_benchmark_statistics`, from the `ompl` wheel on PyPI) into the SQLite database Planner
//! Arena opens, and hold every trial the JSON holds; MovingAI scenario files run with failures
//! kept in the counts.

mod common;

use std::path::Path;
use std::process::Command;

use serde_json::Value;

fn bench(args: &[&str]) -> Value {
    let out = common::merlin(args);
    assert!(out.status.success(), "merlin {args:?}: {}", String::from_utf8_lossy(&out.stderr));
    let i = args.iter().position(|a| *a == "--json").expect("--json") + 1;
    serde_json::from_str(&std::fs::read_to_string(args[i]).expect("the JSON")).expect("JSON")
}

/// Runs a SQL query on `db` with Python's sqlite3 and returns its rows as JSON.
fn query(db: &Path, sql: &str) -> Value {
    let script = "import json, sqlite3, sys\nc = sqlite3.connect(sys.argv[1])\nprint(json.dumps(c.execute(sys.argv[2]).fetchall()))";
    let out = Command::new("python3").args(["-c", script]).arg(db).arg(sql).output().expect("python3");
    assert!(out.status.success(), "{sql}: {}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).expect("rows")
}

#[test]
fn ompl_log_opens_in_ompls_own_parser() {
    let dir = tempfile::tempdir().unwrap();
    let (json, logs) = (dir.path().join("b.json"), dir.path().join("logs"));
    let v = bench(&[
        "bench",
        "--scene",
        "config/scenes/office.json",
        "--trials",
        "3",
        "--time-limit",
        "0.3",
        "--preset",
        "default,paper",
        "--json",
        json.to_str().unwrap(),
        "--ompl-log",
        logs.to_str().unwrap(),
    ]);
    let db = dir.path().join("b.db");
    let out = Command::new("python3")
        .args(["-m", "ompl.ompl_benchmark_statistics", "-d"])
        .arg(&db)
        .arg(logs.join("office.log"))
        .output()
        .expect("python3 -m ompl.ompl_benchmark_statistics (pip install ompl==2.0.1)");
    assert!(out.status.success(), "OMPL's parser: {}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    let exp = query(&db, "select name, runcount, timelimit from experiments");
    assert_eq!(exp, serde_json::json!([["office", 3, 0.3]]));
    for rec in v.as_array().unwrap() {
        let name = format!("merlin_{}", rec["preset"].as_str().unwrap());
        let rows = query(
            &db,
            &format!(
                "select r.seed, r.solved, r.time, r.status, r.solution_length from runs r join plannerConfigs p on p.id = r.plannerid where p.name = '{name}' order by r.seed"
            ),
        );
        let trials = rec["per_trial"].as_array().unwrap();
        assert_eq!(rows.as_array().unwrap().len(), trials.len(), "{name}: every trial, failures included");
        for (row, t) in rows.as_array().unwrap().iter().zip(trials) {
            assert_eq!(row[0], t["seed"]);
            assert_eq!(row[1].as_i64().unwrap() == 1, t["found"].as_bool().unwrap(), "{name}: solved");
            assert!((row[2].as_f64().unwrap() - t["spent_s"].as_f64().unwrap()).abs() < 1e-9, "{name}: time");
            // OMPL's status enum: 6 exact solution, 4 timeout
            assert_eq!(row[3].as_i64().unwrap(), if t["found"].as_bool().unwrap() { 6 } else { 4 });
            match t["metrics"].get("length") {
                Some(l) => assert!((row[4].as_f64().unwrap() - l.as_f64().unwrap()).abs() < 1e-9),
                None => assert!(row[4].is_null(), "a failed run has no length"),
            }
        }
    }
    let settings = query(&db, "select settings from plannerConfigs where name = 'merlin_paper'");
    assert!(settings[0][0].as_str().unwrap().contains("k = 5"), "{settings}");
}

#[test]
fn movingai_scenarios_keep_their_failures() {
    let dir = tempfile::tempdir().unwrap();
    let maps = common::root().join("config/maps/movingai");
    std::fs::copy(maps.join("Berlin_0_256.map"), dir.path().join("Berlin_0_256.map")).unwrap();
    // two problems of the shipped file, and one whose goal is a building (cell 0,0 is one)
    let shipped = std::fs::read_to_string(maps.join("Berlin_0_256.map.scen")).unwrap();
    let lines: Vec<&str> = shipped.lines().collect();
    let scen = format!("version 1\n{}\n{}\n0\tBerlin_0_256.map\t256\t256\t248\t165\t0\t0\t300\n", lines[1], lines[500]);
    let scen_path = dir.path().join("b.scen");
    std::fs::write(&scen_path, scen).unwrap();
    let json = dir.path().join("s.json");
    let v =
        bench(&["bench", "--scen", scen_path.to_str().unwrap(), "--cell-size", "1", "--time-limit", "5", "--json", json.to_str().unwrap()]);
    let rec = &v[0];
    let trials = rec["per_trial"].as_array().unwrap();
    assert_eq!(trials.len(), 3, "every problem is a trial");
    assert_eq!(rec["trials"], 3);
    assert_eq!(rec["n_fail"], 1, "{rec}");
    assert!(!trials[2]["found"].as_bool().unwrap());
    assert!(trials[2]["reason"].as_str().unwrap().contains("no grid path"), "{}", trials[2]["reason"]);
    // the start is the centre of the scenario's cell: column 248, row 165 of 256 (rows from the top)
    let first = &trials[0]["problem"];
    let want: Vec<f64> = lines[1].split('\t').map(|f| f.parse().unwrap_or(0.0)).collect();
    let start = first["start"].as_array().unwrap();
    assert_eq!(start[0].as_f64().unwrap(), want[4] + 0.5);
    assert_eq!(start[1].as_f64().unwrap(), 256.0 - want[5] - 0.5);
    assert_eq!(first["optimal"].as_f64().unwrap(), want[8]);
    for t in &trials[..2] {
        assert!(t["found"].as_bool().unwrap(), "{t}");
        let r = t["over_optimal"].as_f64().unwrap();
        assert!((0.5..2.0).contains(&r), "length over the optimal grid path {r}");
    }
    // the median over all trials counts the failure: 2 of 3 solved, so it is the larger solved L_T
    let l_t: Vec<f64> = trials[..2].iter().map(|t| t["metrics"]["l_t"].as_f64().unwrap()).collect();
    assert_eq!(rec["l_t_all_median"].as_f64().unwrap(), l_t[0].max(l_t[1]));
}
