//! `merlin tune` end to end: a short GA run on the office scene writes a preset that `merlin
//! plan --config` reads, a convergence plot, a Rerun time series the Rerun CLI reads, and a
//! history whose best never gets worse; bad settings name the file and field.

mod common;

use std::process::Command;

#[test]
fn tune_writes_a_preset_a_plot_and_a_time_series() {
    let dir = tempfile::tempdir().unwrap();
    let p = |f: &str| dir.path().join(f).to_str().unwrap().to_string();
    let (preset, plot, rrd, json) = (p("t.toml"), p("t.svg"), p("t.rrd"), p("t.json"));
    let out = common::merlin(&[
        "tune",
        "--scene",
        "config/scenes/office.json",
        "--generations",
        "3",
        "--population",
        "4",
        "--seeds",
        "1",
        "--iterations",
        "3000",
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
    assert!(rep["best_cost"].as_f64().unwrap() <= rep["base_cost"].as_f64().unwrap());

    // the preset: a [planner] table merlin reads, with the paper's own budgets kept
    let text = std::fs::read_to_string(&preset).unwrap();
    assert!(text.starts_with("# Tuned by `merlin tune"), "{text}");
    assert!(text.contains("time_limit = 20.0"), "{text}");
    let plan = common::merlin(&["plan", "--map", "config/scenes/office.json", "--config", &preset, "--time-limit", "1", "--json"]);
    let code = plan.status.code().unwrap();
    assert!(code == 0 || code == 2, "merlin plan --config {preset}: {}", String::from_utf8_lossy(&plan.stderr));
    let v: serde_json::Value = serde_json::from_slice(&plan.stdout).unwrap();
    assert_eq!(v["preset"], "tuned-office", "{v}");

    let svg = std::fs::read_to_string(&plot).unwrap();
    assert_eq!(svg.matches("<polyline").count(), 3, "best, median and mean");

    let stats = Command::new("rerun")
        .args(["rrd", "stats", &rrd])
        .env("HOME", dir.path())
        .output()
        .expect("the rerun CLI (pip install rerun-sdk==0.36.3)");
    assert!(stats.status.success(), "{}", String::from_utf8_lossy(&stats.stderr));
    let text = String::from_utf8_lossy(&stats.stdout);
    for e in ["/tune/tuned-office/best", "/tune/tuned-office/median", "/tune/tuned-office/mean"] {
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
