//! A fleet through a real Zenoh router on loopback: `merlin fleet` starts `merlin router` with
//! the fleet's TLS certificates and access rules, three simulated robots (each its own graph, its
//! gateway a client of the router), a monitor and each robot's operator. While the robots drive,
//! every kind of intruder tries the router; each is refused, the refusal is in the router's log,
//! and the allowed sessions get what they should; every robot is drawn in one Rerun recording, under
//! its id, received by a real Rerun server (`rerun --save`). One graph (the fleet) for the whole
//! file.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use serde_json::{Value, json};

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

/// The fleet, stopped as a user would (SIGTERM: it stops its robots and router) if the test fails.
struct Fleet(Option<std::process::Child>);

impl Drop for Fleet {
    fn drop(&mut self) {
        if let Some(c) = self.0.as_mut() {
            // SAFETY: kill(2) on our own child, not yet reaped
            unsafe { libc::kill(c.id() as i32, libc::SIGTERM) };
            let _ = c.wait();
        }
    }
}

/// `merlin-topic echo state` for robot `robot` with Zenoh configuration `config`.
fn echo_state(config: &Path, robot: &str) -> Output {
    let topic = common::bin("merlin-bus", "merlin-topic");
    let zenoh = ["--transport", "zenoh", "--zenoh-config", config.to_str().unwrap(), "--robot-id", robot];
    Command::new(topic).args(zenoh).args(["echo", "state", "--count", "1", "--timeout", "4"]).output().unwrap()
}

/// `merlin goal` to robot `robot` with Zenoh configuration `config`.
fn goal(config: &Path, robot: &str, pose: &str) -> Output {
    let zenoh = ["--transport", "zenoh", "--zenoh-config", config.to_str().unwrap(), "--robot-id", robot];
    Command::new(common::merlin_bin()).args(["goal", pose, "--wait", "4"]).args(zenoh).output().unwrap()
}

/// A client configuration made from `base` (a client's JSON) by `change`.
fn variant(base: &Path, out: &Path, change: impl Fn(&mut Value)) -> PathBuf {
    let mut c: Value = serde_json::from_str(&std::fs::read_to_string(base).unwrap()).unwrap();
    change(&mut c);
    std::fs::write(out, c.to_string()).unwrap();
    out.to_path_buf()
}

/// Waits until the router's log has a line containing every one of `parts`; the log if not.
fn logged(log: &Path, parts: &[&str]) -> Result<(), String> {
    let deadline = Instant::now() + Duration::from_secs(5);
    loop {
        let text = std::fs::read_to_string(log).unwrap_or_default();
        if text.lines().any(|l| parts.iter().all(|p| l.contains(p))) {
            return Ok(());
        }
        if Instant::now() > deadline {
            return Err(text);
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}

#[test]
fn a_fleet_through_a_router_reaches_every_goal_and_every_intruder_is_refused_and_logged() {
    let port = free_port();
    let endpoint = format!("tls/127.0.0.1:{port}");
    let tmp = tempfile::tempdir().unwrap();
    let fleet = tmp.path().join("fleet");
    let made = common::merlin(&[
        "certs",
        "--router",
        "--robots",
        "r1,r2,r3",
        "--endpoint",
        &endpoint,
        "--extra",
        "stranger",
        "--expired",
        "old",
        "--out",
        fleet.to_str().unwrap(),
    ]);
    assert!(made.status.success(), "{}", String::from_utf8_lossy(&made.stderr));
    let other = tmp.path().join("other");
    assert!(common::merlin(&["certs", "--out", other.to_str().unwrap(), "--endpoint", &endpoint]).status.success());
    let logs = tmp.path().join("logs");
    // a Rerun server (pip rerun-sdk 0.36.3, as .ci/run installs) saving what every robot streams
    let (viewer_port, rrd) = (free_port(), tmp.path().join("fleet.rrd"));
    let xdg = tmp.path().join("xdg");
    let viewer = Command::new("rerun")
        .args(["--port", &viewer_port.to_string(), "--save", rrd.to_str().unwrap()])
        .env("XDG_CONFIG_HOME", &xdg)
        .env("XDG_DATA_HOME", &xdg)
        .env("RERUN_ANALYTICS", "0")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("the rerun CLI: pip install rerun-sdk==0.36.3");
    let mut viewer = Fleet(Some(viewer));
    std::thread::sleep(Duration::from_secs(2));
    let mut run = Fleet(Some(
        Command::new(common::merlin_bin())
            .current_dir(common::root())
            .args(["fleet", "--robots", "3", "--json", "--port", &port.to_string(), "--time-limit", "200"])
            .args(["--certs", fleet.to_str().unwrap(), "--log-dir", logs.to_str().unwrap()])
            .args(["--", "--rerun-connect", &format!("127.0.0.1:{viewer_port}")])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
    ));
    let router_log = logs.join("router.log");
    // the fleet is up once robot r1's own operator reads its state through the router: the
    // operator's certificate works, so what the same client is refused below is the rules' doing
    let t0 = Instant::now();
    let deadline = Instant::now() + Duration::from_secs(90);
    while !echo_state(&fleet.join("operator-r1.json5"), "r1").status.success() {
        assert!(
            Instant::now() < deadline,
            "operator r1 never read r1's state; router log:\n{}",
            std::fs::read_to_string(&router_log).unwrap_or_default()
        );
    }
    eprintln!("[{:6.2} s] operator r1 reads r1", t0.elapsed().as_secs_f64());
    // by then the robots have published and answered the monitor's query for every map: none
    // of the fleet's own traffic was denied (the probe's status queryable may be)
    let before = std::fs::read_to_string(&router_log).unwrap();
    let denied: Vec<&str> = before
        .lines()
        .filter(|l| l.contains("denied") && ["Put", "Reply", "Subscriber", "Query ("].iter().any(|m| l.contains(m)))
        .collect();
    assert!(denied.is_empty(), "the fleet's own traffic was denied: {denied:?}");

    // robot r1's operator can neither read nor command robot r2
    assert!(!echo_state(&fleet.join("operator-r1.json5"), "r2").status.success(), "operator r1 read r2's state");
    assert!(!goal(&fleet.join("operator-r1.json5"), "r2", "5.0,3.0,0").status.success(), "operator r1's goal for r2 was acknowledged");
    logged(&router_log, &["denied", "Put (ingress) on merlin/r2/goal"]).unwrap();
    logged(&router_log, &["denied", "Declare Subscriber (ingress) on merlin/r2/state"]).unwrap();
    // the monitor reads every robot but commands none (r2 may come up a little after r1: its
    // state flows once its localisation has the first scan; refused, it never would)
    let deadline = Instant::now() + Duration::from_secs(30);
    while !echo_state(&fleet.join("monitor.json5"), "r2").status.success() {
        assert!(Instant::now() < deadline, "the monitor never read r2's state");
    }
    assert!(!goal(&fleet.join("monitor.json5"), "r1", "5.5,3.5,0").status.success(), "the monitor's goal was acknowledged");
    logged(&router_log, &["denied", "Put (ingress) on merlin/r1/goal"]).unwrap();
    // a valid certificate of the fleet's authority whose name has no role: nothing
    assert!(!echo_state(&fleet.join("stranger.json5"), "r1").status.success(), "a stranger read r1's state");
    logged(&router_log, &["no role", "did not match any configured ACL subject"]).unwrap();

    // refused at the door, each for its own reason (so each attempt reached the router)
    let op = fleet.join("operator-r1.json5");
    let tls = |c: &mut Value| c["transport"]["link"]["tls"].as_object_mut().unwrap().clone();
    let own_certificate = variant(&op, &tmp.path().join("own.json5"), |c| {
        let mut t = tls(c);
        for (k, f) in [("connect", "operator"), ("listen", "operator")] {
            t.insert(format!("{k}_certificate"), json!(other.join(format!("{f}.pem"))));
            t.insert(format!("{k}_private_key"), json!(other.join(format!("{f}-key.pem"))));
        }
        c["transport"]["link"]["tls"] = json!(t);
    });
    let no_certificate = variant(&op, &tmp.path().join("none.json5"), |c| {
        let mut t = tls(c);
        t.retain(|k, _| k == "root_ca_certificate" || k == "verify_name_on_connect");
        t.insert("enable_mtls".into(), json!(false));
        c["transport"]["link"]["tls"] = json!(t);
    });
    let plain_tcp = variant(&op, &tmp.path().join("plain.json5"), |c| {
        c["connect"]["endpoints"] = json!([format!("tcp/127.0.0.1:{port}")]);
        c.as_object_mut().unwrap().remove("transport");
    });
    let doors: [(&str, PathBuf, &str); 5] = [
        ("an expired certificate", fleet.join("old.json5"), "certificate expired"),
        ("another authority's client (it refuses the router)", other.join("operator.json5"), "received fatal alert"),
        ("the right authority trusted, its own certificate shown", own_certificate, "BadSignature"),
        ("no certificate", no_certificate, "peer sent no certificates"),
        ("plain TCP to the TLS port", plain_tcp, "corrupt message"),
    ];
    for (who, config, why) in &doors {
        let out = echo_state(config, "r1");
        assert!(!out.status.success(), "{who}: read r1's state");
        if let Err(log) = logged(&router_log, &["refused a TLS connection", why]) {
            panic!("{who}: no refusal for {why:?} in the router's log:\n{log}");
        }
    }

    eprintln!("[{:6.2} s] every intruder refused", t0.elapsed().as_secs_f64());
    let out = run.0.take().unwrap().wait_with_output().unwrap();
    eprintln!("[{:6.2} s] the fleet ended", t0.elapsed().as_secs_f64());
    let stderr = String::from_utf8_lossy(&out.stderr);
    let v: Value = serde_json::from_str(String::from_utf8_lossy(&out.stdout).trim()).unwrap_or_else(|e| panic!("{e}\n{stderr}"));
    eprintln!("{stderr}");
    assert_eq!(out.status.code(), Some(0), "{v}\n{stderr}");
    assert_eq!(v["reached_all"], true);
    for id in ["r1", "r2", "r3"] {
        let r = &v["robots"][id];
        assert_eq!(r["reached"], true, "{id}: {r}");
        assert_eq!(r["run"]["collisions"], 0, "{id}");
        assert!(r["states_heard"].as_u64().unwrap() > 10 && r["maps_heard"].as_u64().unwrap() >= 1, "{id}: the monitor heard it: {r}");
        assert_eq!(r["map_answered"], true, "{id} answered the monitor's late query for merlin/*/map");
    }
    // the denied goals never reached a robot
    for id in ["r1", "r2", "r3"] {
        let log = std::fs::read_to_string(logs.join(id).join("run.log")).unwrap();
        assert!(!log.contains("(5.00, 3.00") && !log.contains("(5.50, 3.50"), "{id} got a denied goal:\n{log}");
    }
    // one recording, every robot under its id
    drop(viewer.0.take().map(|mut v| {
        // SAFETY: kill(2) on our own child, not yet reaped; SIGINT: the server closes the file
        unsafe { libc::kill(v.id() as i32, libc::SIGINT) };
        v.wait()
    }));
    let stats =
        Command::new("rerun").args(["rrd", "stats"]).arg(&rrd).env("XDG_CONFIG_HOME", &xdg).env("RERUN_ANALYTICS", "0").output().unwrap();
    let text = String::from_utf8_lossy(&stats.stdout);
    assert!(stats.status.success(), "rerun rrd stats: {}", String::from_utf8_lossy(&stats.stderr));
    for id in ["r1", "r2", "r3"] {
        let pose = format!("/robots/{id}/world/map/odom/base_link");
        assert!(text.lines().any(|l| l.trim().starts_with(&pose)), "no {pose} in the fleet's recording:\n{text}");
    }
    assert!(!text.lines().any(|l| l.trim().starts_with("/world")), "a robot drew outside its root");
    let print =
        Command::new("rerun").args(["rrd", "print"]).arg(&rrd).env("XDG_CONFIG_HOME", &xdg).env("RERUN_ANALYTICS", "0").output().unwrap();
    let printed = String::from_utf8_lossy(&print.stdout);
    let ids: std::collections::BTreeSet<&str> = printed.split('"').filter(|w| w.starts_with("fleet-")).collect();
    assert_eq!(ids.len(), 1, "one recording id for the whole fleet: {ids:?}");
}
