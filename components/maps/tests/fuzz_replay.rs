//! CI's short fuzzing run of the map loaders, on the stable toolchain: each cargo-fuzz target's
//! corpus (`components/fuzz/corpus/<target>`) replayed through its entry point in
//! `merlin_maps::fuzz`, then seeded mutations and random bytes. The long runs are
//! `cargo +nightly fuzz run --fuzz-dir components/fuzz <target>` (README, "Reliability").

use std::path::PathBuf;

use merlin_maps::fuzz;
use proptest::prelude::*;

type Target = fn(&[u8]);

const TARGETS: [(&str, Target); 5] = [
    ("scene_json", fuzz::scene_json),
    ("map_yaml", fuzz::map_yaml),
    ("map_image", fuzz::map_image),
    ("movingai_map", fuzz::movingai_map),
    ("movingai_scen", fuzz::movingai_scen),
];

fn corpus(target: &str) -> Vec<Vec<u8>> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../fuzz/corpus").join(target);
    let mut files: Vec<PathBuf> =
        std::fs::read_dir(&dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display())).map(|e| e.unwrap().path()).collect();
    files.sort();
    assert!(!files.is_empty(), "{}: no seeds", dir.display());
    files.iter().map(|f| std::fs::read(f).unwrap()).collect()
}

#[test]
fn every_corpus_replays() {
    for (name, target) in TARGETS {
        for input in corpus(name) {
            target(&input);
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 3000, ..ProptestConfig::default() })]

    /// A seed of one target with up to 8 bytes flipped, inserted or removed, and perhaps cut short.
    #[test]
    fn mutated_files_never_panic(
        target in 0..TARGETS.len(),
        which in any::<prop::sample::Index>(),
        edits in prop::collection::vec((0.0..1.0f64, any::<u8>(), 0..3u8), 0..8),
        cut in prop::option::of(0.0..1.0f64),
    ) {
        let (name, run) = TARGETS[target];
        let seeds = corpus(name);
        let data = merlin_interfaces::fuzz::mutate(&seeds[which.index(seeds.len())], &edits, cut);
        run(&data);
    }

    #[test]
    fn random_bytes_never_panic(target in 0..TARGETS.len(), data in prop::collection::vec(any::<u8>(), 0..512)) {
        (TARGETS[target].1)(&data);
    }
}
