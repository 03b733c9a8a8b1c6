//! Helpers shared by the integration tests: find (and if needed build) the real `merlin`
//! binary, run it, and read the files the repository ships.

#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output};
use std::sync::OnceLock;

/// The repository root.
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Path of binary `name` of package `package` in this build profile. The first call builds every
/// binary of the workspace with the same target selection as `cargo test --workspace` (tests
/// included), so the features match what is already built and nothing is compiled twice.
pub fn bin(package: &str, name: &str) -> PathBuf {
    static BUILT: OnceLock<()> = OnceLock::new();
    // the test executable lives in target/<profile>/deps/
    let exe = std::env::current_exe().expect("test executable path");
    let profile_dir = exe.parent().and_then(Path::parent).expect("target/<profile>").to_path_buf();
    BUILT.get_or_init(|| {
        let profile = profile_dir.file_name().and_then(|n| n.to_str()).unwrap_or("debug").to_string();
        let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
        let mut cmd = Command::new(cargo);
        cmd.current_dir(root()).args(["build", "-q", "--workspace", "--bins", "--tests"]);
        // without the variables cargo sets for a running test: build scripts that watch one
        // (ring's, CARGO_MANIFEST_DIR) would otherwise rebuild a tree of crates here, and again
        // at the next `cargo test` (about 4 minutes each way on this machine)
        for (k, _) in std::env::vars_os() {
            let k = k.to_string_lossy().into_owned();
            let set_for_tests =
                ["CARGO_PKG_", "CARGO_MANIFEST_", "CARGO_CRATE_", "CARGO_BIN_", "CARGO_PRIMARY_PACKAGE", "CARGO_TARGET_TMPDIR"];
            if set_for_tests.iter().any(|p| k.starts_with(p)) || k == "OUT_DIR" {
                cmd.env_remove(&k);
            }
        }
        if profile == "release" {
            cmd.arg("--release");
        }
        let status = cmd.status().expect("run cargo build");
        assert!(status.success(), "cargo build of the workspace's binaries failed");
    });
    let path = profile_dir.join(name);
    assert!(path.exists(), "{} (package {package}) missing after the build", path.display());
    path
}

/// Path of the `merlin` binary of this build profile, built on first use.
pub fn merlin_bin() -> &'static Path {
    static BIN: OnceLock<PathBuf> = OnceLock::new();
    BIN.get_or_init(|| bin("merlin", "merlin"))
}

/// Runs `merlin ARGS` from the repository root.
pub fn merlin(args: &[&str]) -> Output {
    Command::new(merlin_bin()).current_dir(root()).args(args).output().expect("run merlin")
}

/// Runs `merlin plan ... --json` and parses the one JSON object it prints.
pub fn plan_json(args: &[&str]) -> (i32, serde_json::Value) {
    let mut all = vec!["plan", "--json"];
    all.extend_from_slice(args);
    let out = merlin(&all);
    let code = out.status.code().expect("exit code");
    let text = String::from_utf8_lossy(&out.stdout);
    let v = serde_json::from_str(text.trim())
        .unwrap_or_else(|e| panic!("no JSON ({e}) from {all:?}: stdout {text} stderr {}", String::from_utf8_lossy(&out.stderr)));
    (code, v)
}

/// Points covering the (rectangular) footprint of a `merlin plan --json` report every centimetre,
/// edges included, in `base_link`: the bounding box of its `robot.footprint` polygon.
pub fn footprint_points(rep: &serde_json::Value) -> Vec<(f64, f64)> {
    let poly: Vec<(f64, f64)> =
        rep["robot"]["footprint"].as_array().unwrap().iter().map(|p| (p[0].as_f64().unwrap(), p[1].as_f64().unwrap())).collect();
    let (xs, ys): (Vec<f64>, Vec<f64>) = poly.iter().copied().unzip();
    let lo = |v: &[f64]| v.iter().cloned().fold(f64::INFINITY, f64::min);
    let hi = |v: &[f64]| v.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    let (xmin, xmax, ymin, ymax) = (lo(&xs), hi(&xs), lo(&ys), hi(&ys));
    let (nx, ny) = (((xmax - xmin) / 0.01).ceil() as usize, ((ymax - ymin) / 0.01).ceil() as usize);
    let mut pts = Vec::with_capacity((nx + 1) * (ny + 1));
    for i in 0..=nx {
        for j in 0..=ny {
            pts.push((xmin + (xmax - xmin) * i as f64 / nx as f64, ymin + (ymax - ymin) * j as f64 / ny as f64));
        }
    }
    pts
}

/// A child process killed (SIGKILL) and reaped on drop, so a failing test leaves nothing running.
pub struct Guard(pub Option<Child>);

impl Guard {
    /// The child, no longer guarded.
    pub fn take(&mut self) -> Child {
        self.0.take().unwrap()
    }
}

impl Drop for Guard {
    fn drop(&mut self) {
        if let Some(c) = self.0.as_mut() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}
