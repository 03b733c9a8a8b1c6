//! Bad input gives exit status 1, a message naming the file or field, and no panic.

mod common;

use std::io::Write;

fn expect_error(args: &[&str], needles: &[&str]) {
    expect_failure("merlin", common::merlin(args), args, needles);
}

/// Exit status 1, no panic, and every needle in stderr.
fn expect_failure(name: &str, out: std::process::Output, args: &[&str], needles: &[&str]) {
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{name} {args:?}: stderr {err}");
    assert!(!err.contains("panicked"), "{name} {args:?} panicked: {err}");
    for n in needles {
        assert!(err.contains(n), "{name} {args:?}: {n:?} not in {err:?}");
    }
}

#[test]
fn malformed_yaml_names_the_file_and_field() {
    let dir = tempfile::tempdir().unwrap();
    let y = dir.path().join("bad.yaml");
    std::fs::write(&y, "image: m.pgm\nresolution: fine\norigin: [0, 0, 0]\noccupied_thresh: 0.65\nfree_thresh: 0.2\n").unwrap();
    expect_error(&["plan", "--map", y.to_str().unwrap(), "--start", "1,1,0", "--goal", "2,2,0"], &["bad.yaml", "resolution"]);
    std::fs::write(&y, "image: [m.pgm\n").unwrap();
    expect_error(&["plan", "--map", y.to_str().unwrap(), "--start", "1,1,0", "--goal", "2,2,0"], &["bad.yaml"]);
}

#[test]
fn pgm_with_a_wrong_size_names_the_image() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("m.yaml"),
        "image: m.pgm\nresolution: 0.1\norigin: [0, 0, 0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.2\n",
    )
    .unwrap();
    let mut f = std::fs::File::create(dir.path().join("m.pgm")).unwrap();
    f.write_all(b"P5\n10 10\n255\n").unwrap();
    f.write_all(&[255u8; 50]).unwrap();
    let y = dir.path().join("m.yaml");
    expect_error(&["plan", "--map", y.to_str().unwrap(), "--start", "0.5,0.5,0", "--goal", "0.8,0.8,0"], &["m.pgm", "10 x 10", "50 bytes"]);
}

#[test]
fn nan_pose_is_rejected() {
    expect_error(&["plan", "--map", "config/scenes/office.json", "--start", "NaN,2,0"], &["--start", "X"]);
    expect_error(&["plan", "--map", "config/scenes/office.json", "--goal", "1,inf,0"], &["--goal", "Y"]);
}

#[test]
fn start_in_collision_is_reported() {
    // (1.55, 7.4) is inside a wall of the office
    expect_error(&["plan", "--map", "config/scenes/office.json", "--start", "1.55,7.4,0"], &["office.json", "start", "collision"]);
    expect_error(&["plan", "--map", "config/scenes/office.json", "--goal", "30,30,0"], &["goal", "outside the map"]);
}

#[test]
fn unknown_preset_lists_the_presets() {
    expect_error(&["plan", "--map", "config/scenes/office.json", "--preset", "fastest"], &["unknown preset", "default", "paper"]);
}

#[test]
fn bad_config_file_names_file_and_field() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("my.toml");
    let text: String = std::fs::read_to_string(common::root().join("config/planner/default.toml"))
        .unwrap()
        .lines()
        .map(|l| if l.starts_with("k = ") { "k = 0\n".to_string() } else { format!("{l}\n") })
        .collect();
    std::fs::write(&p, text).unwrap();
    expect_error(&["plan", "--map", "config/scenes/office.json", "--config", p.to_str().unwrap()], &["my.toml", "planner.k"]);
    let text = std::fs::read_to_string(common::root().join("config/planner/default.toml")).unwrap().replace("goal_bias", "goal_bais");
    std::fs::write(&p, text).unwrap();
    expect_error(&["plan", "--map", "config/scenes/office.json", "--config", p.to_str().unwrap()], &["my.toml", "goal_bais"]);
}

#[test]
fn movingai_without_cell_size_says_so() {
    expect_error(
        &["plan", "--map", "config/maps/movingai/Berlin_0_256.map", "--start", "20,20,0", "--goal", "200,200,0"],
        &["Berlin_0_256.map", "--cell-size"],
    );
}

#[test]
fn malformed_arguments_exit_with_1() {
    expect_error(&["plan", "--map", "config/scenes/office.json", "--seed", "abc"], &["--seed"]);
    expect_error(&["plan", "--map", "config/scenes/office.json", "--time-limit", "1e20"], &["planner.time_limit"]);
    expect_error(&["plan"], &["--map"]);
    // a robot id that would widen its Zenoh keys (merlin/rover/*/...) is refused at the door
    expect_error(&["run", "--robot-id", "rover/*"], &["--robot-id", "robot id \"rover/*\"", "'/'"]);
}

#[test]
fn huge_image_headers_are_refused_before_allocating() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("m.yaml"),
        "image: m.pgm\nresolution: 0.1\norigin: [0, 0, 0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.2\n",
    )
    .unwrap();
    std::fs::write(dir.path().join("m.pgm"), b"P5\n100000 100000\n255\n\x00").unwrap();
    let y = dir.path().join("m.yaml");
    expect_error(&["plan", "--map", y.to_str().unwrap(), "--start", "0.5,0.5,0", "--goal", "0.8,0.8,0"], &["m.pgm", "exceeds"]);
    let m = dir.path().join("big.map");
    std::fs::write(&m, "type octile\nheight 4000000000\nwidth 4000000000\nmap\n").unwrap();
    expect_error(
        &["plan", "--map", m.to_str().unwrap(), "--cell-size", "1", "--start", "0.5,0.5,0", "--goal", "0.8,0.8,0"],
        &["big.map", "exceeds"],
    );
}

/// Runs a node binary that must refuse its settings before it joins the bus.
fn expect_node_error(package: &str, name: &str, args: &[&str], needles: &[&str]) {
    let out = std::process::Command::new(common::bin(package, name)).args(args).output().unwrap();
    expect_failure(name, out, args, needles);
}

#[test]
fn node_settings_files_name_the_file_and_field() {
    let dir = tempfile::tempdir().unwrap();
    let shipped = std::fs::read_to_string(common::root().join("config/nodes/tracking.toml")).unwrap();
    let t = dir.path().join("tracking.toml");
    std::fs::write(&t, shipped.replace("k_y = 6.25", "k_y = \"stiff\"")).unwrap();
    expect_node_error(
        "merlin-tracking",
        "merlin-tracking",
        &["--prefix", "bad-in", "--config", t.to_str().unwrap()],
        &["tracking.toml", "k_y"],
    );
    std::fs::write(&t, shipped.replace("rate_hz = 50.0", "rate_hz = -50.0")).unwrap();
    expect_node_error(
        "merlin-tracking",
        "merlin-tracking",
        &["--prefix", "bad-in", "--config", t.to_str().unwrap()],
        &["tracking.toml", "tracking.rate_hz"],
    );
    let shipped = std::fs::read_to_string(common::root().join("config/nodes/sim.toml")).unwrap();
    let s = dir.path().join("sim.toml");
    std::fs::write(&s, shipped.replace("slip = 0.05", "slip = 0.05\ngrip = 1.0")).unwrap();
    let world = common::root().join("config/scenes/office.json");
    expect_node_error(
        "merlin-bridge",
        "merlin-bridge",
        &["--prefix", "bad-in", "--world", world.to_str().unwrap(), "--sim-config", s.to_str().unwrap()],
        &["sim.toml", "grip"],
    );
    let g = dir.path().join("graph.toml");
    std::fs::write(&g, "[graph]\nprefix = 'x'\nrobot = 'y'\n[[node]]\nname = 'a'\nbinary = 'b'\nrestart = 'sometimes'\n").unwrap();
    expect_error(&["launch", g.to_str().unwrap()], &["graph.toml", "restart"]);
    // a node that says it publishes another node's topic: refused before anything starts
    std::fs::write(
        &g,
        "[graph]\nprefix = 'x'\nrobot = 'y'\n[[node]]\nname = 'mapping'\nbinary = 'merlin-mapping'\noutputs = { drive = 'DriveCommand' }\n",
    )
    .unwrap();
    expect_error(&["launch", g.to_str().unwrap()], &["graph.toml", "node[0].outputs.drive", "published by tracking"]);
    expect_error(&["goal", "1,nope,0"], &["--goal", "Y"]);
}
