//! CI's short fuzzing run of the network decoder, on the stable toolchain: the cargo-fuzz
//! corpus (`components/fuzz/corpus/cbor_message`) replayed through
//! `merlin_interfaces::fuzz::cbor_message`, then seeded mutations and random bytes. The long runs
//! are `cargo +nightly fuzz run --fuzz-dir components/fuzz cbor_message` (README, "Reliability").

use std::path::PathBuf;

use merlin_interfaces::fuzz::cbor_message;
use merlin_interfaces::*;
use proptest::prelude::*;

fn corpus_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../components/fuzz/corpus/cbor_message")
}

fn cbor<T: serde::Serialize>(m: &T) -> Vec<u8> {
    let mut out = Vec::new();
    ciborium::into_writer(m, &mut out).unwrap();
    out
}

/// Valid messages of every type with fields set, as CBOR: the seeds of the mutations.
fn seeds() -> Vec<Vec<u8>> {
    let header = Header { stamp_ns: 1_700_000_000_000_000_000, seq: 7, ..Default::default() };
    let goal = Goal { header, pose: Pose2 { x: 11.2, y: 15.2, theta: 0.5 }, pos_tol: 0.5, yaw_tol: 0.785, ..Default::default() };
    let state = VehicleState { header, v: 0.4, phi: -0.1, ..Default::default() };
    let drive = DriveCommand { header, speed: 0.5, steer: 0.2 };
    let grid = Grid { info: GridHeader { width: 3, height: 2, resolution: 0.05, ..Default::default() }, cells: vec![0, 100, -1, 0, 0, 50] };
    let scan = Scan {
        info: ScanHeader { angle_min: -1.0, angle_increment: 0.5, range_min: 0.1, range_max: 8.0, ..Default::default() },
        ranges: vec![1.0, 2.5, 8.0, f32::INFINITY, 0.3],
    };
    let traj = Trajectory {
        info: TrajectoryHeader { header, ..Default::default() },
        points: vec![TrajectoryPoint { t: 0.5, x: 1.0, ..Default::default() }; 3],
    };
    let tracking = TrackingState { header, stage: 2, cross_track: 0.1, ..Default::default() };
    let replan = ReplanRequest { header, plan_id: 3, reason: ReplanReason::LeftManoeuvre, attempt: 2, ..Default::default() };
    let hold = Trajectory { info: TrajectoryHeader { header, hold: true, ..Default::default() }, points: Vec::new() };
    vec![cbor(&goal), cbor(&state), cbor(&drive), cbor(&grid), cbor(&scan), cbor(&traj), cbor(&tracking), cbor(&replan), cbor(&hold)]
}

fn corpus() -> Vec<Vec<u8>> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(corpus_dir()).unwrap().map(|e| e.unwrap().path()).collect();
    files.sort();
    files.iter().map(|f| std::fs::read(f).unwrap()).collect()
}

#[test]
fn the_corpus_holds_the_seeds_and_replays() {
    let corpus = corpus();
    for s in seeds() {
        assert!(corpus.contains(&s), "a seed is missing from {}: run the ignored test write_seeds", corpus_dir().display());
    }
    for c in &corpus {
        cbor_message(c);
    }
}

/// Writes the seeds into the corpus folder (run once when a message changes:
/// `cargo test -p merlin-interfaces --test fuzz_replay -- --ignored write_seeds`).
#[test]
#[ignore]
fn write_seeds() {
    for (i, s) in seeds().iter().enumerate() {
        std::fs::write(corpus_dir().join(format!("seed-{i}.cbor")), s).unwrap();
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 5000, ..ProptestConfig::default() })]

    /// A seed with up to 8 bytes flipped, inserted or removed, and perhaps cut short.
    #[test]
    fn mutated_messages_never_panic(
        which in any::<prop::sample::Index>(),
        edits in prop::collection::vec((0.0..1.0f64, any::<u8>(), 0..3u8), 0..8),
        cut in prop::option::of(0.0..1.0f64),
    ) {
        let seeds = seeds();
        let data = merlin_interfaces::fuzz::mutate(&seeds[which.index(seeds.len())], &edits, cut);
        cbor_message(&data);
    }

    #[test]
    fn random_bytes_never_panic(data in prop::collection::vec(any::<u8>(), 0..256)) {
        cbor_message(&data);
    }
}
