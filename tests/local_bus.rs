//! Two real processes exchange 1 MiB occupancy grids over iceoryx2: the subscriber reads each
//! sample in place (its checksum runs over the shared-memory slice), the checksums match the
//! publisher's, and the bytes serialised on the local path stay at zero.

mod common;

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};

#[test]
fn one_mib_grids_cross_processes_without_serialisation() {
    let topic = common::bin("merlin-bus", "merlin-topic");
    // a prefix of this test's own, so parallel tests never share a service
    let prefix = format!("test-local-bus-{}", std::process::id());
    let mut echo = Command::new(&topic)
        .args(["--prefix", &prefix, "--robot-id", "r1", "echo-grid", "--count", "3", "--timeout", "60"])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(echo.stdout.take().unwrap()).lines();
    let ready: serde_json::Value = serde_json::from_str(&lines.next().unwrap().unwrap()).unwrap();
    assert_eq!(ready["ready"], true);
    let publisher = Command::new(&topic)
        .args(["--prefix", &prefix, "--robot-id", "r1", "pub-grid", "--cells", "1048576", "--count", "3"])
        .stderr(Stdio::null())
        .output()
        .unwrap();
    assert!(publisher.status.success());
    let sent: Vec<serde_json::Value> =
        String::from_utf8_lossy(&publisher.stdout).lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    let got: Vec<serde_json::Value> = lines.map(|l| serde_json::from_str(&l.unwrap()).unwrap()).collect();
    assert!(echo.wait().unwrap().success(), "the echo side received every grid");
    assert_eq!(sent.len(), 3);
    assert_eq!(got.len(), 3);
    for (s, g) in sent.iter().zip(&got) {
        assert_eq!(g["cells"], 1048576, "a full 1 MiB grid");
        assert_eq!(s["seq"], g["seq"]);
        assert_eq!(s["checksum"], g["checksum"], "the subscriber read the publisher's bytes");
        assert_eq!(g["valid"], true, "header and slice agree");
        assert_eq!(g["serialized_bytes"], 0, "nothing serialised on the local path");
    }
}
