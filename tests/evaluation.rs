//! The paper's evaluation as commands, end to end on the real `merlin` binary:
//! - `merlin bench`: its OMPL benchmark logs go through OMPL's own parser
//!   (`ompl_benchmark_statistics`, from the `ompl` wheel on PyPI) into the SQLite database Planner
//!   Arena opens, and hold every trial the JSON holds; MovingAI scenario files run with failures
//!   kept in the counts; an anytime preset (RRT*) reports L_T over time;
//! - `merlin tune`: a short GA run on the landscape scene writes a preset that `merlin plan --config`
//!   reads, a convergence plot, a Rerun time series the Rerun CLI reads, and a history whose best
//!   never gets worse; bad settings name the file and field.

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

    // a problem for another map size is refused, naming the file and line
    let wrong = dir.path().join("w.scen");
    std::fs::write(&wrong, "version 1\n0\tBerlin_0_256.map\t255\t256\t1\t1\t2\t2\t1.4\n").unwrap();
    let out = common::merlin(&["bench", "--scen", wrong.to_str().unwrap(), "--cell-size", "1"]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("w.scen") && err.contains("line 2") && err.contains("255 x 256"), "{err}");
    let out = common::merlin(&["bench", "--scen", scen_path.to_str().unwrap(), "--cell-size", "1", "--problems", "0"]);
    assert!(String::from_utf8_lossy(&out.stderr).contains("--problems"), "{}", String::from_utf8_lossy(&out.stderr));
}

#[test]
fn anytime_rrt_star_reports_l_t_over_time_to_json_svg_and_planner_arena() {
    let dir = tempfile::tempdir().unwrap();
    let (json, out) = (dir.path().join("s.json"), dir.path().join("out"));
    let v = bench(&[
        "bench",
        "--scene",
        "config/scenes/urban.json",
        "--trials",
        "2",
        "--time-limit",
        "2",
        "--preset",
        "rrt-star",
        "--at",
        "0.05,0.2,0.5",
        "--json",
        json.to_str().unwrap(),
        "--progress-plot",
        out.to_str().unwrap(),
        "--ompl-log",
        out.to_str().unwrap(),
    ]);
    let rec = &v[0];
    let at: Vec<f64> = rec["l_t_at"].as_array().unwrap().iter().map(|p| p[1].as_f64().unwrap_or(f64::INFINITY)).collect();
    assert_eq!(at.len(), 3);
    assert!(at.windows(2).all(|w| w[1] <= w[0]), "L_T never grows with time: {at:?}");
    let mut points = 0;
    for t in rec["per_trial"].as_array().unwrap() {
        let p = t["progress"].as_array().unwrap();
        assert!(!p.is_empty(), "the urban scene is solved within 2 s (its first solution takes about 20 ms)");
        let last = p.last().unwrap()[1].as_f64().unwrap();
        assert!((last - t["metrics"]["length"].as_f64().unwrap()).abs() < 1e-6, "the returned path is the last improvement");
        points += p.len();
    }
    let svg = std::fs::read_to_string(out.join("urban-progress.svg")).unwrap();
    assert!(svg.contains("<polyline") && svg.contains("rrt-star"));
    let db = dir.path().join("s.db");
    let st =
        Command::new("python3").args(["-m", "ompl.ompl_benchmark_statistics", "-d"]).arg(&db).arg(out.join("urban.log")).output().unwrap();
    assert!(st.status.success(), "{}", String::from_utf8_lossy(&st.stderr));
    let rows = query(&db, "select count(*) from progress");
    assert_eq!(rows[0][0].as_u64().unwrap() as usize, points, "every improvement is a progress row");
}

#[test]
fn tune_writes_a_preset_a_plot_and_a_time_series() {
    let dir = tempfile::tempdir().unwrap();
    let p = |f: &str| dir.path().join(f).to_str().unwrap().to_string();
    let (preset, plot, rrd, json) = (p("t.toml"), p("t.svg"), p("t.rrd"), p("t.json"));
    let out = common::merlin(&[
        "tune",
        "--scene",
        "config/scenes/landscape.json",
        "--generations",
        "3",
        "--population",
        "6",
        "--seeds",
        "1",
        "--iterations",
        "6000",
        "--threads",
        "2",
        "--out",
        &preset,
        "--plot",
        &plot,
        "--rrd",
        &rrd,
        "--json",
        &json,
    ]);
    assert!(out.status.success(), "merlin tune: {}", String::from_utf8_lossy(&out.stderr));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(stderr.matches("generation ").count(), 3, "one progress line per generation: {stderr}");

    let rep: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let best: Vec<f64> = rep["history"].as_array().unwrap().iter().map(|g| g["best"].as_f64().unwrap()).collect();
    assert_eq!(best.len(), 3);
    assert!(best.windows(2).all(|w| w[1] <= w[0]), "the best never gets worse: {best:?}");
    // seeded, budgeted by iterations: a fact of this seed, not luck
    assert!(rep["best_cost"].as_f64().unwrap() < rep["base_cost"].as_f64().unwrap(), "the GA improved on `paper`: {rep}");
    assert!(rep["best_success_rate"].as_f64().unwrap() > 0.0);

    // the preset: a [planner] table merlin reads, with the paper's own budgets kept
    let text = std::fs::read_to_string(&preset).unwrap();
    assert!(text.starts_with("# Tuned by `merlin tune"), "{text}");
    assert!(text.contains("time_limit = 20.0"), "{text}");
    let plan = common::merlin(&["plan", "--map", "config/scenes/landscape.json", "--config", &preset, "--time-limit", "1", "--json"]);
    let code = plan.status.code().unwrap();
    assert!(code == 0 || code == 2, "merlin plan --config {preset}: {}", String::from_utf8_lossy(&plan.stderr));
    let v: serde_json::Value = serde_json::from_slice(&plan.stdout).unwrap();
    assert_eq!(v["preset"], "tuned-landscape", "{v}");

    let svg = std::fs::read_to_string(&plot).unwrap();
    assert_eq!(svg.matches("<polyline").count(), 3, "best, median and mean");

    let stats = Command::new("rerun")
        .args(["rrd", "stats", &rrd])
        .env("HOME", dir.path())
        .output()
        .expect("the rerun CLI (pip install rerun-sdk==0.36.3)");
    assert!(stats.status.success(), "{}", String::from_utf8_lossy(&stats.stderr));
    let text = String::from_utf8_lossy(&stats.stdout);
    for e in ["/tune/tuned-landscape/best", "/tune/tuned-landscape/median", "/tune/tuned-landscape/mean"] {
        assert!(text.contains(e), "{e} in {text}");
    }
}

#[test]
fn bad_tune_settings_name_the_file_and_field() {
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("tune.toml");
    let shipped = std::fs::read_to_string(common::root().join("config/tune.toml")).unwrap();
    std::fs::write(&f, shipped.replace("elite = 2 ", "elite = 16 ")).unwrap();
    let out = common::merlin(&["tune", "--scene", "config/scenes/office.json", "--tune-config", f.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("tune.toml") && err.contains("tune.ga.elite"), "{err}");
    std::fs::write(&f, shipped.replace("fail = 10.0", "fail = \"x\"")).unwrap();
    let out = common::merlin(&["tune", "--scene", "config/scenes/office.json", "--tune-config", f.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("tune.toml") && err.contains("objective.fail"), "{err}");
}
